"""Which body seen at a stamp is the suit's operator (hdtfusion.association).

The suit, not the tracker, says which body is the operator: a bystander in view, wherever they
stand in the tracker's message and whatever id it gives them, never moves the estimate.
"""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import hdtfusion as hf
from hdtfusion.app.sim import ScenarioConfig, simulate
from hdtfusion.association import MIN_SUPPORT
from hdtfusion.rotations import rotation_angle
from tests.helpers import pair

AMBIGUOUS, NOT_THERE = "bodies too close to tell apart", "no body where the suit is"


@pytest.fixture(scope="module")
def session():
    s = simulate(ScenarioConfig(duration_s=150.0, seed=3))
    return s, list(s.markerless_skeletons()), list(s.inertial_skeletons())


def _operator(s, k, sid=1):
    return hf.Skeleton(
        s.markerless_ids, s.markerless_positions[k], float(s.markerless_stamps[k]), "depth_camera_link",
        s.markerless_confidences[k], skeleton_id=sid, system="kinect",
    )  # fmt: skip


def _bystander(s, k, lag_s, shift_m, sid):
    """The operator's own pose of ``lag_s`` earlier, ``shift_m`` nearer the camera (negative: farther)."""
    src = k - round(lag_s * s.config.markerless_hz)
    if src < 0 or not s.markerless_has_body[src]:
        return None
    p = s.markerless_positions[src]
    c = np.nanmean(p, axis=0)
    p = p - shift_m * c / np.linalg.norm(c)
    stamp = float(s.markerless_stamps[k])
    return hf.Skeleton(s.markerless_ids, p, stamp, "depth_camera_link", s.markerless_confidences[src],
                       skeleton_id=sid, system="kinect")  # fmt: skip


def _with_bystander(s, *, first, shift_m, swap_ids, lag_s=30.0, span=(40.0, 130.0)):
    """The reference rows with a bystander at every stamp of ``span`` (seconds from the start)."""
    t0 = float(s.markerless_stamps[0])
    lo, hi = t0 + span[0], t0 + span[1]
    rows, sets, where = [], [], []
    for k in np.flatnonzero(s.markerless_has_body):
        stamp = float(s.markerless_stamps[k])
        half = swap_ids and stamp >= (lo + hi) / 2
        op = _operator(s, k, sid=2 if half else 1)
        b = _bystander(s, k, lag_s, shift_m, sid=1 if half else 2) if lo <= stamp < hi else None
        frame = [op] if b is None else ([b, op] if first else [op, b])
        rows += frame
        sets.append(frame)
        where.append(frame.index(op))
    return rows, sets, np.array(where)


def _stream(config, sets, movs):
    steps = []
    aligner = hf.SkeletonAligner(config, on_step=steps.append)
    events = sorted([(m.stamp, 0, m) for m in movs] + [(f[0].stamp, 1, f) for f in sets], key=lambda e: (e[0], e[1]))
    for _, kind, item in events:
        (aligner.push_reference if kind else aligner.push_moving)(item)
    aligner.flush()
    return steps


def _assert_same_estimates(a, b, tol_m):
    assert len(a) == len(b)
    np.testing.assert_array_equal(np.isnan(a.translation[:, 0]), np.isnan(b.translation[:, 0]))
    have = ~np.isnan(a.translation[:, 0])
    d = np.linalg.norm(a.translation[have] - b.translation[have], axis=1)
    assert d.max() < tol_m
    assert rotation_angle(a.rotation[have], b.rotation[have]).max() < math.radians(0.1)


@pytest.mark.parametrize("first", [True, False], ids=["bystander_first", "bystander_after"])
@pytest.mark.parametrize("shift_m", [0.8, -0.8], ids=["nearer", "farther"])
@pytest.mark.parametrize("swap_ids", [False, True], ids=["same_ids", "ids_swapped"])
def test_a_bystander_never_moves_the_estimate(session, first, shift_m, swap_ids):
    """A co-worker in the operator's pose of 30 s earlier, 0.8 m nearer or farther, before or after
    the operator in every stamp for 90 s, ids swapped halfway: every step's estimate equals the
    one-person run's within 1 cm (it is the same to the bit: the bystander never enters a fit)."""
    s, refs, movs = session
    alone = hf.align_sequence(refs, movs)
    rows, sets, where = _with_bystander(s, first=first, shift_m=shift_m, swap_ids=swap_ids)
    both = hf.align_sequence(rows, movs)
    _assert_same_estimates(both, alone, 0.01)
    aligned = both.aligned
    assert (both.body[aligned] == where[aligned]).all()  # no wrong body ever entered a fit
    assert both.n_bodies.max() == 2 and (both.n_bodies == 2).sum() > 2000
    assert both.skip_counts() == alone.skip_counts()


def test_streaming_takes_the_same_bodies_as_batch(session):
    s, _, movs = session
    _, sets, _ = _with_bystander(s, first=True, shift_m=0.8, swap_ids=True)
    rows = [b for f in sets for b in f]
    batch = hf.align_sequence(rows, movs)
    steps = _stream(hf.AlignerConfig(), sets, movs)
    assert [st.body for st in steps] == batch.body.tolist()
    assert [st.n_bodies for st in steps] == batch.n_bodies.tolist()
    assert [st.skipped for st in steps] == batch.skipped
    have = np.flatnonzero(batch.aligned)
    np.testing.assert_allclose([steps[i].transform.translation for i in have], batch.translation[have], atol=1e-9)


def _crowd(rng, refs, n_max):
    """Every reference frame with 0..n_max more bodies: near copies (ambiguous), far copies, strangers."""
    sets = []
    for r in refs:
        bodies = [r]
        for _ in range(int(rng.integers(0, n_max + 1))):
            kind = rng.integers(3)
            p = r.positions.copy()
            if kind == 0:  # the operator's pose a few cm away: too close to tell apart
                p = p + rng.normal(scale=0.02, size=3)
            elif kind == 1:  # the same pose far away
                p = p + rng.uniform(-2, 2, size=3)
            else:  # someone else, somewhere near
                p = np.flip(p, axis=0) + rng.normal(scale=0.3, size=3)
            bodies.insert(int(rng.integers(len(bodies) + 1)), hf.Skeleton(r.ids, p, r.stamp, r.frame_id))
        sets.append(bodies)
    return sets


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**32 - 1), n_max=st.integers(1, 3))
def test_one_rule_for_streaming_and_batch_in_any_crowd(seed, n_max):
    """Random crowds (near copies, far copies, others, in random order): streaming and batch make
    the same choice at every stamp and the same estimates."""
    s = simulate(ScenarioConfig(duration_s=20.0, seed=seed % 1000, flips_per_min=6.0, outlier_rate=0.02))
    refs, movs = list(s.markerless_skeletons()), list(s.inertial_skeletons())
    sets = _crowd(np.random.default_rng(seed), refs, n_max)
    batch = hf.align_sequence([b for f in sets for b in f], movs)
    steps = _stream(hf.AlignerConfig(), sets, movs)
    assert [st.skipped for st in steps] == batch.skipped
    assert [st.body for st in steps] == batch.body.tolist()
    assert [st.flipped for st in steps] == batch.flipped.tolist()
    assert [st.n_clusters for st in steps] == batch.n_clusters.tolist()
    for i, st_ in enumerate(steps):
        if st_.transform is not None:
            np.testing.assert_allclose(st_.transform.translation, batch.translation[i], atol=1e-9)
    assert AMBIGUOUS in batch.skipped  # the near copies are refused, not guessed


def test_two_bodies_too_close_to_tell_apart_give_no_body():
    rng = np.random.default_rng(5)
    T = hf.Transform.from_quaternion([0, 0, math.sin(0.3), math.cos(0.3)], [1.0, 0.5, 0.0])
    aligner = hf.SkeletonAligner()
    for k in range(MIN_SUPPORT):  # an estimate with the support to say where the suit is
        assert aligner.align_pair(*pair(rng, T, 0.1 * k, noise=0.01)).skipped is None
    ref, mov = pair(rng, T, 1.0, noise=0.01)
    twin = hf.Skeleton(ref.ids, ref.positions + [0.01, 0.0, 0.0], ref.stamp, ref.frame_id)
    step = aligner.align_pair([ref, twin], mov)
    assert step.skipped == AMBIGUOUS and step.body == -1 and step.n_bodies == 2
    assert step.transform.allclose(aligner.transform) and len(aligner.buffer) == 1
    far = hf.Skeleton(ref.ids, ref.positions + [1.5, 0.0, 0.0], ref.stamp, ref.frame_id)
    step = aligner.align_pair([far, ref], mov)  # the same pose 1.5 m away: not where the suit is
    assert step.skipped is None and step.body == 1 and step.n_bodies == 2


def test_before_any_estimate_the_pose_decides():
    """No estimate yet, so no place to compare with: the body whose pose fits the suit is taken,
    and two bodies of the suit's pose are refused, wherever they stand."""
    rng = np.random.default_rng(6)
    T = hf.Transform.from_quaternion([0, 0, math.sin(-0.2), math.cos(-0.2)], [0.3, 1.0, 0.0])
    ref, mov = pair(rng, T, 0.0, noise=0.005)
    other, _ = pair(rng, T, 0.0, noise=0.005)  # another person, another pose, the same place
    for bodies, expected in (([other, ref], 1), ([ref, other], 0)):
        step = hf.SkeletonAligner().align_pair(bodies, mov)
        assert step.skipped is None and step.body == expected
        assert step.transform.allclose(T, atol=0.02)
    far = hf.Skeleton(ref.ids, ref.positions + [3.0, 0.0, 0.0], 0.0, ref.frame_id)
    step = hf.SkeletonAligner().align_pair([ref, far], mov)
    assert step.skipped == AMBIGUOUS and hf.SkeletonAligner().align_pair(ref, mov).skipped is None


def test_a_lone_body_far_from_the_suit_waits_for_the_gate():
    """After a suit's frame jumps by 1.2 m, the lone body is not where the suit says: it is refused
    until the gate, widening at body_gate_rate over the refusals, reaches it ((1.2 - 0.5) / 0.02 =
    35 s after the first refusal), then taken."""
    rng = np.random.default_rng(7)
    T = hf.Transform.from_quaternion([0, 0, 0, 1], [0.0, 0.0, 0.0])
    cfg = hf.AlignerConfig()
    aligner = hf.SkeletonAligner(cfg)
    for k in range(20):
        assert aligner.align_pair(*pair(rng, T, 0.1 * k)).skipped is None
    last = 0.1 * 19
    jumped = hf.Transform.from_quaternion([0, 0, 0, 1], [1.2, 0.0, 0.0])
    taken = None
    for k in range(1, 500):
        stamp = last + 0.1 * k
        step = aligner.align_pair(*pair(rng, jumped, stamp))
        if step.skipped is None:
            taken = stamp
            break
        assert step.skipped == NOT_THERE and step.body == -1
    expected = last + 0.1 + (1.2 - cfg.body_gate) / cfg.body_gate_rate
    assert taken == pytest.approx(expected, abs=0.11)


def test_a_silence_or_a_passer_by_hardly_widens_the_gate():
    """Nobody in view for 60 s does not widen the gate (the refusals' clock runs only while bodies
    are seen): a stranger 1 m from the suit, in view for 3 s after it, is refused throughout."""
    rng = np.random.default_rng(10)
    T = hf.Transform.identity()
    aligner = hf.SkeletonAligner()
    for k in range(20):
        aligner.align_pair(*pair(rng, T, 0.1 * k))
    stranger = hf.Transform.from_quaternion([0, 0, 0, 1], [1.0, 0.0, 0.0])
    steps = [aligner.align_pair(*pair(rng, stranger, 62.0 + 0.1 * k)) for k in range(30)]
    assert {s.skipped for s in steps} == {NOT_THERE}
    assert aligner.gate.refused_s == pytest.approx(2.9) and aligner.gate.width < 0.6


def test_the_original_configuration_takes_any_body():
    rng = np.random.default_rng(8)
    T = hf.Transform.identity()
    aligner = hf.SkeletonAligner(hf.AlignerConfig.original())
    aligner.align_pair(*pair(rng, T, 0.0))
    step = aligner.align_pair(*pair(rng, hf.Transform.from_quaternion([0, 0, 0, 1], [5.0, 0, 0]), 0.1))
    assert step.skipped is None and step.n_clusters == 2


@pytest.mark.parametrize(
    "bad, match",
    [
        ([], "non-empty sequence"),
        ("body", "non-empty sequence"),
        ([None], "every body"),
        ("mixed", "share a stamp"),
    ],
)
def test_a_frame_set_is_checked(bad, match):
    rng = np.random.default_rng(9)
    ref, mov = pair(rng, hf.Transform.identity(), 0.0)
    if bad == "mixed":
        bad = [ref, hf.Skeleton(ref.ids, ref.positions, 1.0, ref.frame_id)]
    with pytest.raises(hf.InputError, match=match):
        hf.SkeletonAligner().push_reference(bad)
    with pytest.raises(hf.InputError, match=match):
        hf.SkeletonAligner().align_pair(bad, mov)


@pytest.mark.parametrize("key, value", [("body_gate", 0.0), ("body_gate_rate", -1.0), ("body_margin", float("nan"))])
def test_the_association_settings_are_checked(key, value):
    with pytest.raises(hf.ConfigError, match=key):
        hf.AlignerConfig(**{key: value})


def _write(path, s, sets, movs, latency=0.1):
    """A recording of the session whose markerless topic holds every body of each set, one message
    each, logged ``latency`` seconds after its stamp (a camera's: the inertial stream runs ahead)."""
    from hdtfusion.adapters.mcap_io import Recorder

    events = sorted(
        [(m.stamp, 0, m) for m in movs] + [(f[0].stamp + latency, 1, f) for f in sets], key=lambda e: (e[0], e[1])
    )
    with Recorder(path) as rec:
        rec.write_transforms([("world", "depth_camera_link", s.T_world_camera)], s.inertial_stamps[0], static=True)
        for at, kind, item in events:
            if kind:
                for body in item:
                    rec.write_skeleton("/markerless/skeleton", body, log_time=at)
            else:
                rec.write_skeleton("/xsens/skeleton", item)


def _tf(path):
    from hdtfusion.adapters.mcap_io.reader import iter_transforms

    got = [(stamp, T) for stamp, _, _, T, topic in iter_transforms(path, ("/tf",))]
    return np.array([g[0] for g in got]), np.array([g[1].translation for g in got])


@pytest.mark.parametrize("batch", [True, False], ids=["batch", "streaming"])
def test_align_of_a_recording_with_a_bystander_writes_the_one_person_tf(session, tmp_path, batch, monkeypatch):
    """The recording holds a second StampedSkeleton at each stamp of 90 s, listed first, ids swapped
    halfway: `hdtfusion align`'s /tf equals the one-person recording's within 1 cm at every step
    (the batch path in windows of 777 messages, which end between the bodies of one stamp)."""
    from hdtfusion.app import align_job
    from hdtfusion.app.align_job import align_recording

    monkeypatch.setattr(align_job._AlignJob, "WINDOW_MESSAGES", 777)

    s, refs, movs = session
    _, crowded, _ = _with_bystander(s, first=True, shift_m=0.8, swap_ids=True)
    out = {}
    for name, sets in (("alone", [[r] for r in refs]), ("crowded", crowded)):
        _write(tmp_path / f"{name}.mcap", s, sets, movs)
        summary = align_recording(
            tmp_path / f"{name}.mcap", tmp_path / f"{name}_aligned.mcap", batch=batch, progress=False
        )
        out[name] = _tf(tmp_path / f"{name}_aligned.mcap"), summary
    (st_a, t_a), alone = out["alone"]
    (st_c, t_c), crowded_summary = out["crowded"]
    assert st_a.size > 4000 and np.array_equal(st_a, st_c)
    assert np.linalg.norm(t_a - t_c, axis=1).max() < 0.01
    assert crowded_summary.steps == alone.steps  # one step per stamp, whatever the bodies


def test_a_live_session_takes_the_operator_among_the_bodies_of_each_stamp(session, monkeypatch):
    """A live source delivers every body of a stamp as its own item (as the ROS 2 source does with a
    MarkerArray), the bystander first, the camera 0.1 s behind the suit: the session's steps equal
    the one-person session's, and each took the operator."""
    import asyncio

    from hdtfusion.app import live

    s, refs, movs = session
    t_end = float(s.markerless_stamps[0]) + 60.0
    _, crowded, where = _with_bystander(s, first=True, shift_m=0.8, swap_ids=True, span=(10.0, 50.0))
    keep = [k for k, f in enumerate(crowded) if f[0].stamp < t_end]
    movs = [m for m in movs if m.stamp < t_end]

    on_step = live.Session._on_step

    def run(sets):
        got = []
        monkeypatch.setattr(live.Session, "_on_step", lambda self, step: (got.append(step), on_step(self, step)))
        events = sorted(
            [(m.stamp, 0, m) for m in movs] + [(f[0].stamp + 0.1, 1, f) for f in sets], key=lambda e: (e[0], e[1])
        )

        async def source(options):
            for n, (_, kind, item) in enumerate(events):
                if kind:
                    for body in item:
                        yield live.Item("markerless", "skeleton", body.stamp, body, "reference")
                else:
                    yield live.Item("inertial", "skeleton", item.stamp, item, "moving")
                if n % 200 == 0:
                    await asyncio.sleep(0)

        live.register_source("crowd", source)

        async def main():
            cfg = {"session": {"status": False}, "sources": [{"kind": "crowd"}]}
            async with live.Session(cfg) as ses:
                await ses.wait(duration=60.0)

        asyncio.run(asyncio.wait_for(main(), 120))
        return got

    alone = run([[refs[k]] for k in range(len(refs)) if refs[k].stamp < t_end])
    both = run([crowded[k] for k in keep])
    assert len(both) == len(alone) > 1500
    assert max(b.n_bodies for b in both) == 2
    taken = [(b.body, where[k]) for b, k in zip(both, keep) if b.skipped is None]
    assert all(b == w for b, w in taken)
    for a, b in zip(alone, both):
        assert a.skipped == b.skipped
        if a.transform is not None:
            assert np.linalg.norm(a.transform.translation - b.transform.translation) < 0.01


def _stream_cell(names, sets, moving):
    """Stream frame sets and each suit's skeletons, merged by stamp, through a CellAligner."""
    steps = {n: [] for n in names}
    cell = hf.CellAligner(names, on_step=lambda n, st: steps[n].append(st))
    events = [(m.stamp, 0, n, m) for n in names for m in moving[n]] + [(f[0].stamp, 1, None, f) for f in sets]
    for _, kind, n, item in sorted(events, key=lambda e: (e[0], e[1])):
        if kind:
            cell.push_reference(item)
        else:
            cell.push_moving(n, item)
    cell.flush()
    return cell, steps


@settings(max_examples=4, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_a_cell_of_one_suit_is_the_streaming_aligner(seed):
    """CellAligner with one suit takes the same body, with the same outcome, at every stamp."""
    s = simulate(ScenarioConfig(duration_s=15.0, seed=seed % 1000, flips_per_min=6.0, outlier_rate=0.02))
    refs, movs = list(s.markerless_skeletons()), list(s.inertial_skeletons())
    sets = _crowd(np.random.default_rng(seed), refs, 2)
    alone = _stream(hf.AlignerConfig(), sets, movs)
    _, steps = _stream_cell(["suit"], sets, {"suit": movs})
    assert steps["suit"] == alone


def test_two_operators_each_get_their_own_body_and_twin():
    """Two operators with suits and a bystander in one camera, bodies in random order with the
    tracker's ids: no body is given to the wrong suit, the steps refused while the two could not
    be told apart all lie in the first 20 s, each suit's estimate equals its run alone within
    1 cm from 60 s on (once the frames of the refused start have left its buffer), and the bodies
    given to none are counted as bystanders."""
    a = simulate(ScenarioConfig(duration_s=120.0, seed=1, bystanders=1))
    # operator b does another task meanwhile (half a cycle ahead in the line's schedule)
    b = simulate(ScenarioConfig(duration_s=120.0, seed=2, outage_s=0.0, operators=2, worker=1))
    shift = np.array([0.0, 0.0, 1.5])  # operator b works 1.5 m deeper in the camera's view
    rng = np.random.default_rng(3)
    sets, truth = [], []
    a_frames = {f[0].stamp: f for f in a.markerless_frames()}
    for k, stamp in enumerate(a.markerless_stamps.tolist()):  # the two share the camera's stamps
        op_id = a.markerless_body_ids[k]
        bodies = [(sk, "a" if sk.skeleton_id == op_id else None) for sk in a_frames.get(stamp, [])]
        if b.markerless_has_body[k]:
            pos = b.markerless_positions[k] + shift
            bodies.append(
                (hf.Skeleton(b.markerless_ids, pos, stamp, "depth_camera_link", b.markerless_confidences[k], 99), "b")
            )
        if not bodies:
            continue
        order = rng.permutation(len(bodies))
        sets.append([bodies[i][0] for i in order])
        truth.append([bodies[i][1] for i in order])
    moving = {"a": list(a.inertial_skeletons()), "b": list(b.inertial_skeletons())}
    cell, steps = _stream_cell(["a", "b"], sets, moving)
    for name, session, shifted in (("a", a, np.zeros(3)), ("b", b, shift)):
        own = [[sk] for sk in session.markerless_skeletons()]
        own = [[hf.Skeleton(f[0].ids, f[0].positions + shifted, f[0].stamp, f[0].frame_id, f[0].confidences)]
               for f in own]  # fmt: skip
        alone = {st.stamp: st for st in _stream(hf.AlignerConfig(), own, moving[name])}
        t0 = session.markerless_stamps[0]
        refused = [st.stamp - t0 for st in steps[name] if st.skipped == AMBIGUOUS]
        assert max(refused, default=0.0) < 20.0, name  # refused while the two cannot be told apart
        got = [st for st in steps[name] if st.stamp in alone and st.stamp > t0 + 60.0]
        assert len(got) > 1500
        d = [np.linalg.norm(st.transform.translation - alone[st.stamp].transform.translation) for st in got]
        assert max(d) < 0.01, name
        wrong = [st for st, who in zip(steps[name], truth) if st.body >= 0 and who[st.body] != name]
        assert not wrong, name
    passers_by = sum(who.count(None) for who in truth)
    assert passers_by > 300 and passers_by <= cell.bystanders <= passers_by + 100


def test_two_suits_whose_bodies_could_be_swapped_take_neither():
    """Two operators in the same pose before any estimate: the assignment could go either way, so
    neither suit takes a body; once the poses differ, each takes its own."""
    rng = np.random.default_rng(11)
    T = hf.Transform.identity()
    ref, mov = pair(rng, T, 0.0)
    other = hf.Skeleton(ref.ids, ref.positions + [2.0, 0.0, 0.0], 0.0, ref.frame_id)
    mov_b = hf.Skeleton(mov.ids, mov.positions, 0.0, mov.frame_id)
    cell = hf.CellAligner(["a", "b"])
    cell.push_moving("a", mov)
    cell.push_moving("b", mov_b)
    steps = cell.push_reference([ref, other])
    assert {st.skipped for st in steps.values()} == {AMBIGUOUS}
    ref2, mov2 = pair(rng, T, 0.1)
    other2, mov2b = pair(rng, hf.Transform.from_quaternion([0, 0, 0, 1], [2.0, 0.0, 0.0]), 0.1)
    cell.push_moving("a", mov2)
    cell.push_moving("b", mov2b)
    steps = cell.push_reference([other2, ref2])
    assert (steps["a"].body, steps["b"].body) == (1, 0) and cell.bystanders == 2


def test_a_first_estimate_of_one_bad_frame_does_not_lock_the_operator_out():
    """The first frame is a gross outlier (2 m off): until the estimate has MIN_SUPPORT frames
    behind it, pose alone decides, so the operator's next frames enter the buffer and outvote it
    (with the gate applied at once, 1,909 of 8,898 frames of a 300 s demo were refused)."""
    rng = np.random.default_rng(12)
    T = hf.Transform.identity()
    aligner = hf.SkeletonAligner()
    assert aligner.align_pair(*pair(rng, hf.Transform.from_quaternion([0, 0, 0, 1], [2.0, 0, 0]), 0.0)).skipped is None
    steps = [aligner.align_pair(*pair(rng, T, 0.1 * (k + 1), noise=0.01)) for k in range(40)]
    assert all(s.skipped is None for s in steps)
    assert np.linalg.norm(aligner.transform.translation) < 0.05


def test_a_body_without_the_suits_pose_is_never_taken():
    rng = np.random.default_rng(12)
    T = hf.Transform.identity()
    ref, mov = pair(rng, T, 0.0, noise=0.2)  # 20 cm per axis: a residual of about 0.3 m
    step = hf.SkeletonAligner().align_pair(ref, mov)
    assert step.skipped == NOT_THERE and step.rms > 0.2
    assert hf.SkeletonAligner(hf.AlignerConfig(body_residual=math.inf)).align_pair(ref, mov).skipped is None
    batch = hf.align_sequence([ref], [mov])
    assert batch.skipped == [NOT_THERE]
    with pytest.raises(hf.ConfigError, match="body_residual"):
        hf.AlignerConfig(body_residual=0.0)
    assert math.isinf(hf.AlignerConfig.original().body_residual)


def test_a_mirrored_operator_at_the_suits_place_blocks_a_stranger_there():
    """The operator's body is where the suit is but its labels are swapped; a stranger 20 cm away
    would pass the gate. The step is skipped as mirrored, and the stranger is not taken."""
    from hdtfusion.fit import mirror_permutation

    rng = np.random.default_rng(13)
    T = hf.Transform.identity()
    aligner = hf.SkeletonAligner()
    for k in range(MIN_SUPPORT + 5):
        assert aligner.align_pair(*pair(rng, T, 0.1 * k, noise=0.005)).skipped is None
    ref, mov = pair(rng, T, 2.0, noise=0.005)
    perm = np.array(mirror_permutation("kinect", tuple(range(32))))
    flipped = hf.Skeleton(ref.ids, ref.positions[perm], ref.stamp, ref.frame_id)
    stranger = hf.Skeleton(ref.ids, ref.positions + [0.2, 0.0, 0.0], ref.stamp, ref.frame_id)
    alone = hf.SkeletonAligner()
    for k in range(MIN_SUPPORT + 5):
        alone.align_pair(*pair(np.random.default_rng(k), T, 0.1 * k, noise=0.005))
    if alone.align_pair(flipped, mov).skipped != "mirrored reference skeleton":
        pytest.fail("the flip test should find the swapped labels on their own")
    step = aligner.align_pair([stranger, flipped], mov)
    assert step.skipped == "mirrored reference skeleton" and step.body == -1 and step.flipped
