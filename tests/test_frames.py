import numpy as np
import pytest
from hypothesis import given

import hdtfusion as hf

from .strategies import transforms


@given(transforms(), transforms(), transforms())
def test_lookup_follows_the_chain(a, b, c):
    tree = hf.FrameTree()
    tree.set("world", "camera", a)
    tree.set("camera", "depth", b)
    tree.set("world", "xsens_origin", c)
    assert tree.lookup("world", "depth").allclose(a @ b, atol=1e-9)
    assert tree.lookup("depth", "world").allclose((a @ b).inverse(), atol=1e-9)
    assert tree.lookup("depth", "xsens_origin").allclose((a @ b).inverse() @ c, atol=1e-9)
    assert tree.root("depth") == "world"


@given(transforms(), transforms(), transforms())
def test_root_transform_is_spec_formula(T_ref_mov, T_world_cam, T_inroot_inskel):
    tree = hf.FrameTree()
    tree.set("world", "camera", T_world_cam)
    tree.set("inertial", "xsens", T_inroot_inskel)
    ref_root, mov_root, T = hf.root_transform(tree, T_ref_mov, "camera", "xsens")
    assert (ref_root, mov_root) == ("world", "inertial")
    assert T.allclose(T_world_cam @ T_ref_mov @ T_inroot_inskel.inverse(), atol=1e-9)
    # an inertial joint expressed in world
    p = np.array([0.1, 0.2, 0.3])
    np.testing.assert_allclose(T.apply(T_inroot_inskel.apply(p)), T_world_cam.apply(T_ref_mov.apply(p)), atol=1e-9)


def test_errors():
    tree = hf.FrameTree()
    I = hf.Transform.identity()
    tree.set("a", "b", I)
    tree.set("c", "d", I)
    with pytest.raises(hf.InputError, match="not connected"):
        tree.lookup("a", "d")
    with pytest.raises(hf.InputError, match="Unknown frame 'z'"):
        tree.lookup("a", "z")
    with pytest.raises(hf.InputError, match="one parent"):
        tree.set("c", "b", I)
    with pytest.raises(hf.InputError, match="cycle"):
        tree.set("b", "a", I)
    with pytest.raises(hf.InputError, match="Transform"):
        tree.set("a", "e", np.eye(4))


def test_edges_and_skeleton_transformed():
    tree = hf.FrameTree()
    T = hf.Transform.from_quaternion([0, 0, 0, 1], [1.0, 0, 0])
    tree.set("world", "camera", T)
    assert tree.edges() == [("world", "camera", T)]
    s = hf.Skeleton([0, 1], [[0, 0, 0], [np.nan, np.nan, np.nan]], 3.0, "camera")
    w = s.transformed(tree.lookup("world", "camera"), "world")
    assert w.frame_id == "world" and w.stamp == 3.0
    np.testing.assert_array_equal(w.positions[0], [1.0, 0, 0])
    assert np.isnan(w.positions[1]).all()
