"""Skeleton: validation, lookup by joint id, immutability, the fast constructor."""

import numpy as np
import pytest

import hdtfusion as hf


def test_positions_by_joint_id_with_missing_ids():
    s = hf.Skeleton([4, 0, 9], [[0, 0, 1], [1, 0, 0], [0, 1, 0]], stamp=1.5, frame_id="cam")
    assert s.index_of([0, 9, 5]).tolist() == [1, 2, -1]
    np.testing.assert_array_equal(s.position_of([9, 4])[0], [0, 1, 0])
    assert np.isnan(s.position_of([5])).all()
    assert len(s) == 3 and "known=3" in repr(s)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"ids": [0, 0], "positions": np.zeros((2, 3))}, "unique"),
        ({"ids": [0.5, 1], "positions": np.zeros((2, 3))}, "integers"),
        ({"ids": [0, 1], "positions": np.zeros((3, 3))}, "rows"),
        ({"ids": [0, 1], "positions": np.zeros((2, 2))}, "shape"),
        ({"ids": [0, 1], "positions": [[0, 0, np.inf], [0, 0, 0]]}, "finite|inf"),
        ({"ids": [0, 1], "positions": np.zeros((2, 3)), "stamp": np.nan}, "stamp"),
        ({"ids": [0, 1], "positions": np.zeros((2, 3)), "confidences": [1.0]}, "confidences"),
    ],
)
def test_bad_input_is_refused_naming_what_was_wrong(kwargs, match):
    kwargs = {"stamp": 0.0, **kwargs}
    with pytest.raises(hf.InputError, match=match):
        hf.Skeleton(**kwargs)


def test_nan_marks_an_unknown_joint():
    s = hf.Skeleton([0, 1], [[np.nan, np.nan, np.nan], [0, 0, 1]], 0.0)
    assert "known=1" in repr(s)


def test_a_skeleton_is_a_value():
    s = hf.Skeleton([0, 1], np.zeros((2, 3)), 0.0, "cam")
    for name in ("positions", "stamp", "frame_id", "ids", "new_field"):
        with pytest.raises(AttributeError, match="immutable"):
            setattr(s, name, 1)


def test_transformed_maps_positions_and_keeps_the_rest():
    s = hf.Skeleton([3, 1], [[1.0, 0, 0], [0, 1.0, 0]], 2.0, "xsens", confidences=[2.0, 3.0], skeleton_id=4)
    T = hf.Transform.from_quaternion([0, 0, np.sin(np.pi / 4), np.cos(np.pi / 4)], [0, 0, 1.0])
    out = s.transformed(T, "world")
    np.testing.assert_allclose(out.positions, [[0, 1, 1], [-1, 0, 1]], atol=1e-12)
    assert (out.frame_id, out.stamp, out.skeleton_id) == ("world", 2.0, 4)
    assert out.confidences is s.confidences and out.ids is s.ids
    assert s.transformed(T).frame_id == "xsens"
    np.testing.assert_array_equal(s.positions, [[1.0, 0, 0], [0, 1.0, 0]])  # the original is unchanged


def test_the_fast_constructor_checks_only_what_decoded_data_can_get_wrong():
    ids = np.array([0, 1], dtype=np.int64)
    s = hf.Skeleton(ids, np.zeros((2, 3)), 1.0, "cam", check=False)
    assert s.ids is ids and s.stamp == 1.0
    with pytest.raises(hf.InputError, match="unique"):
        hf.Skeleton(np.array([1, 1]), np.zeros((2, 3)), 1.0, check=False)
    with pytest.raises(hf.InputError, match="stamp"):
        hf.Skeleton(ids, np.zeros((2, 3)), float("nan"), check=False)


# --- the joint system a skeleton says it has ---------------------------------------------------------
def test_a_skeleton_carries_its_joint_system_through_transforms():
    s = hf.Skeleton([1, 2], [[0, 0, 1], [0, 0, 2]], 1.0, "xsens", system="xsens")
    assert s.system == "xsens"
    assert s.transformed(hf.Transform(np.eye(3), [1, 0, 0]), "world").system == "xsens"
    assert "system='xsens'" in repr(s)
    assert hf.Skeleton([1, 2], np.zeros((2, 3)), 1.0).system is None  # not said: a foreign recording
    fast = hf.Skeleton(np.array([0, 1]), np.zeros((2, 3)), 1.0, system="kinect", check=False)
    assert fast.system == "kinect"


@pytest.mark.parametrize(
    "ids, system, match",
    [
        ([0, 1], "mocap", "Unknown joint system 'mocap'"),
        ([0, 24], "xsens", r"Unknown xsens joint id\(s\) \[0, 24\]"),
        ([31, 32], "kinect", r"Unknown kinect joint id\(s\) \[32\]"),
    ],
)
def test_a_system_the_ids_do_not_fit_is_refused(ids, system, match):
    with pytest.raises(hf.InputError, match=match):
        hf.Skeleton(ids, np.zeros((len(ids), 3)), 1.0, system=system)


def test_system_of_prefers_what_the_skeleton_says_and_warns_when_it_must_guess_between_two():
    from hdtfusion.errors import JointSystemWarning
    from hdtfusion.joints import system_of

    some = np.arange(1, 12)  # within 1..23, fewer than 23: an Xsens subset, or Azure Kinect joints 1..11
    assert system_of(hf.Skeleton(some, np.zeros((11, 3)), 0.0, system="kinect")) == "kinect"
    with pytest.warns(JointSystemWarning, match="taken as xsens"):
        assert system_of(hf.Skeleton(some, np.zeros((11, 3)), 0.0)) == "xsens"
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the whole Xsens set, or any set with 0 or an id above 23: no doubt
        assert system_of(hf.Skeleton(np.arange(1, 24), np.zeros((23, 3)), 0.0)) == "xsens"
        assert system_of(hf.Skeleton(np.arange(0, 5), np.zeros((5, 3)), 0.0)) == "kinect"


def test_a_registered_joint_system_is_one_a_skeleton_can_say():
    from hdtfusion.joints import JOINT_BONES, joint_id, register_joint_system, system_of

    register_joint_system("test_glove", {10: "wrist", 11: "thumb_tip", 12: "index_tip"}, bones=[(10, 11), (10, 12)])
    s = hf.Skeleton([10, 12], np.zeros((2, 3)), 0.0, system="test_glove")
    assert system_of(s) == "test_glove" and joint_id("test_glove", "Index_Tip") == 12
    assert JOINT_BONES["test_glove"] == ((10, 11), (10, 12))
    with pytest.raises(hf.InputError, match="test_glove joint id"):
        hf.Skeleton([10, 13], np.zeros((2, 3)), 0.0, system="test_glove")
    for bad, match in (("xsens", "built in|not kinect or xsens"), ("g2", "distinct joint names")):
        with pytest.raises(hf.InputError, match=match):
            register_joint_system(bad, {1: "a", 2: "A"})
    with pytest.raises(hf.InputError, match="joins a joint"):
        register_joint_system("g3", {1: "a"}, bones=[(1, 2)])


@pytest.mark.parametrize(
    ("call", "says"),
    [
        (lambda J: J.joint_name(None, None), "Unknown joint system None"),
        (lambda J: J.joint_name("xsens", None), "joint id or name"),
        (lambda J: J.joint_id([1, 2], 3), r"Unknown joint system \[1, 2\]"),
        (lambda J: J.joint_system(None), "joint ids"),
        (lambda J: J.joint_system([1.5, 2]), "integer joint ids"),
        (lambda J: J.guess_system(["x"]), "joint ids"),
        (lambda J: J.system_of(None), "Expected a skeleton"),
        (lambda J: J.register_joint_system("g4", None), "as a mapping of id to name"),
        (lambda J: J.register_joint_system("g5", {1: "a"}, bones=[1]), r"\(parent, child\) pairs"),
    ],
)
def test_the_joint_lookups_name_what_is_wrong(call, says):
    """Each of them raised TypeError, KeyError or AttributeError for these."""
    from hdtfusion import joints

    with pytest.raises(hf.InputError, match=says):
        call(joints)


def test_a_skeleton_pickles_whole():
    """A skeleton goes to a worker process (dask, multiprocessing) and comes back equal."""
    import pickle

    s = hf.Skeleton([1, 2], [[0, 0, 1], [0, np.nan, 2]], 3.5, "xsens", [0.5, 1.0], 7, system="xsens")
    back = pickle.loads(pickle.dumps(s))
    np.testing.assert_array_equal(back.positions, s.positions)
    np.testing.assert_array_equal(back.confidences, s.confidences)
    assert (back.stamp, back.frame_id, back.skeleton_id, back.system) == (3.5, "xsens", 7, "xsens")
    np.testing.assert_array_equal(back.position_of([2, 1]), s.position_of([2, 1]))  # the id lookup works
