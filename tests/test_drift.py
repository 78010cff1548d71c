"""The drift of a series of transforms: its rate, robust to wild estimates and missing steps."""

import warnings

import numpy as np

from hdtfusion.drift import estimate_drift


def test_a_known_drift_is_recovered_through_missing_and_absurd_estimates():
    t = np.arange(600.0)
    yaw = 1e-4 * t  # 0.1 mrad/s
    R = np.zeros((t.size, 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = np.cos(yaw), -np.sin(yaw), np.sin(yaw), np.cos(yaw), 1
    tr = np.c_[0.003 * t, np.zeros_like(t), np.zeros_like(t)]  # 3 mm/s
    tr[50] = np.nan  # a step without an estimate
    tr[51] = [1e200, 0.0, 0.0]  # bytes read as an absurd estimate: left out too
    tr[52] = [5.0, 0.0, 0.0]  # a wild but finite one: outvoted
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow on the absurd one
        d = estimate_drift(t, R, tr)
    assert d.n == t.size - 2
    np.testing.assert_allclose([d.translation_mm_s, d.rotation_mrad_s], [3.0, 0.1], rtol=0.02)


def test_a_matrix_that_is_no_rotation_is_named():
    import pytest

    import hdtfusion as hf

    R = np.broadcast_to(np.eye(3), (10, 3, 3)).copy()
    R[3] *= 1e300  # its angle overflowed
    with pytest.raises(hf.InputError, match=r"`rotations` to hold rotations; entry \(3, 0, 0\)"):
        estimate_drift(np.arange(10.0), R, np.zeros((10, 3)))
