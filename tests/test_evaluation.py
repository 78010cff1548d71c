import math

import numpy as np
import pytest

import hdtfusion as hf
from hdtfusion import evaluation as ev


def test_summary_and_errors_on_known_values():
    s = ev.summary(np.arange(101.0))
    assert s == {"p50": 50.0, "p95": 95.0, "max": 100.0}
    assert math.isnan(ev.summary([math.nan])["p50"])
    np.testing.assert_allclose(ev.position_error([[0, 0, 0], [1, 1, 1]], [[3, 4, 0], [1, 1, 1]]), [5.0, 0.0])
    with pytest.raises(hf.InputError):
        ev.position_error(np.zeros((2, 3)), np.zeros((3, 3)))


def test_heading_and_angle_difference():
    # facing +y: the left hip is at -x
    assert ev.heading([-0.1, 0, 1], [0.1, 0, 1]) == pytest.approx(math.pi / 2)
    assert ev.angle_difference(math.pi - 0.1, -math.pi + 0.1) == pytest.approx(-0.2)
    assert ev.angle_difference(0.3, 0.1) == pytest.approx(0.2)


def test_distance_from_identity_and_linear_rate():
    t = np.linspace(0, 100, 11)
    yaw = 1e-3 * t
    R = np.stack([hf.Transform.from_quaternion([0, 0, math.sin(a / 2), math.cos(a / 2)]).rotation for a in yaw])
    tr = np.stack([1.5e-3 * t, np.zeros_like(t), np.zeros_like(t)], axis=1)
    d_t, d_r = ev.distance_from_identity(R, tr)
    assert ev.linear_rate(t, d_t)[0] == pytest.approx(1.5e-3)
    assert ev.linear_rate(t, d_r)[0] == pytest.approx(1e-3)
    assert math.isnan(ev.linear_rate([0.0], [1.0])[0])


def test_aligned_positions_apply_the_estimate_in_force():
    class Fake:
        stamps = np.array([1.0, 2.0])
        rotation = np.stack([np.eye(3), np.eye(3)])
        translation = np.array([[1.0, 0, 0], [2.0, 0, 0]])

        def transform_at(self, times):
            return hf.SequenceAlignment.transform_at(self, times)

    pts = np.zeros((3, 1, 3))
    out, _, _ = ev.aligned_positions(
        Fake(), np.array([0.5, 1.5, 2.5]), pts, hf.Transform.from_quaternion([0, 0, 0, 1], [0, 10, 0])
    )
    assert np.isnan(out[0]).all()
    np.testing.assert_allclose(out[1, 0], [1, 10, 0])
    np.testing.assert_allclose(out[2, 0], [2, 10, 0])


def test_ergonomics_of_a_simulated_session_against_its_truth():
    from hdtfusion.app import evaluation as app_ev
    from hdtfusion.app.demo import demo_aligner_config
    from hdtfusion.app.sim import ScenarioConfig, simulate

    session = simulate(ScenarioConfig(duration_s=240.0, seed=2))
    _, series = app_ev.evaluate_session(session, session.align(demo_aligner_config()))
    m, out = app_ev.evaluate_ergonomics(session, series)
    assert m["rula_agreement_fused"] > 0.9 > m["rula_agreement_markerless"]
    assert m["trunk_flexion_error_p95_deg"] < min(3.0, m["trunk_flexion_error_p95_deg_markerless"])
    assert out["rula_fused"].shape == session.inertial_stamps.shape
    total = sum(sum(v["truth"].values()) for v in m["rula_levels_by_activity"].values())
    assert total == pytest.approx(session.inertial_stamps.size / session.config.inertial_hz, rel=0.01)
    # a skeleton tilted by 20 degrees (a wrong vertical) is told apart
    c, s = math.cos(math.radians(20.0)), math.sin(math.radians(20.0))
    tilt = hf.Transform(np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]), [0.0, 0.0, 0.0])
    bad = dict(series, aligned=tilt.apply(series["aligned"].reshape(-1, 3)).reshape(series["aligned"].shape))
    worse, _ = app_ev.evaluate_ergonomics(session, bad)
    assert worse["trunk_flexion_error_p95_deg"] > 15.0
    assert worse["reba_agreement_fused"] < m["reba_agreement_fused"] - 0.2


def test_smooth_positions_is_a_nan_aware_moving_average():
    stamps = np.arange(7) * 0.1
    x = np.arange(7.0).reshape(7, 1, 1) * np.ones((7, 1, 3))
    x[3] = np.nan
    y = ev.smooth_positions(x, stamps, 0.3)
    assert np.isnan(y[3]).all() and y[1, 0, 0] == pytest.approx(1.0) and y[2, 0, 0] == pytest.approx(1.5)
    assert ev.smooth_positions(x, stamps, 0.0) is x
