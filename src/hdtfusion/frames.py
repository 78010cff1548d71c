r"""Static transforms between named frames, and the root transform between two skeletons' frames.

A tree of static transforms between named frames, and the root transform between two skeletons'
frames (docs/conventions.md).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .errors import ConfigError, HdtfusionError, InputError
from .transform import Transform

__all__ = ["FrameTree", "read_static_transforms", "root_transform"]


def read_static_transforms(
    value: Any, key: str = "static_transforms", path: str | None = None
) -> list[tuple[str, str, Transform]]:
    """Read a ``static_transforms`` list: ``{parent, child, translation, rotation}`` entries.

    ``rotation`` is a quaternion ``[x, y, z, w]``, ``translation`` metres; each entry is
    ``T_parent_child`` (``hdtfusion calibrate`` writes them).

    Parameters
    ----------
    value : list of mapping
        The list.
    key : str
        Its key, named by an error.
    path : str, optional
        The file it came from, named by an error.

    Returns
    -------
    list of (str, str, Transform)
        ``(parent, child, T_parent_child)`` of each entry.

    Examples
    --------
    >>> import hdtfusion as hf
    >>> [(p, c) for p, c, _ in hf.frames.read_static_transforms(
    ...     [{"parent": "world", "child": "cam", "translation": [1, 0, 2], "rotation": [0, 0, 0, 1]}])]
    [('world', 'cam')]
    """
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, (list, tuple)):
        raise ConfigError("expected a list of {parent, child, translation, rotation}", key=key, path=path)
    out = []
    for k, item in enumerate(value):
        where = f"{key}[{k}]"
        if not isinstance(item, Mapping) or set(item) != {"parent", "child", "translation", "rotation"}:
            raise ConfigError("expected the keys parent, child, translation, rotation", key=where, path=path)
        try:
            t = Transform.from_quaternion(item["rotation"], item["translation"])
        except (HdtfusionError, TypeError, ValueError) as exc:
            raise ConfigError(f"not a transform: {exc}", key=where, path=path) from exc
        out.append((str(item["parent"]), str(item["child"]), t))
    return out


class FrameTree:
    r"""Static transforms between named frames (like ROS ``/tf_static``), as a forest.

    ``set(parent, child, T_parent_child)`` adds an edge; ``lookup(target, source)`` returns
    ``T_target_source``, so that :math:`p_{target} = T\,p_{source}`.

    Examples
    --------
    >>> import hdtfusion as hf
    >>> tree = hf.FrameTree()
    >>> tree.set("world", "camera", hf.Transform.from_quaternion([0, 0, 0, 1], [1.0, 0, 0]))
    >>> tree.set("camera", "depth", hf.Transform.from_quaternion([0, 0, 0, 1], [0, 2.0, 0]))
    >>> tree.lookup("world", "depth").translation.tolist(), tree.root("depth")
    ([1.0, 2.0, 0.0], 'world')
    """

    def __init__(self) -> None:
        self._parent: dict[str, tuple[str, Transform]] = {}
        self._frames: set[str] = set()

    def set(self, parent: str, child: str, transform: Transform) -> None:
        """Add or replace the transform ``T_parent_child``.

        Parameters
        ----------
        parent, child : str
            The frames the transform joins.
        transform : Transform
            ``T_parent_child``: maps points in ``child`` into ``parent``.
        """
        if not isinstance(transform, Transform):
            raise InputError(f"Expected an hdtfusion.Transform, got {type(transform).__name__}.")
        parent, child = str(parent), str(child)
        if not parent or not child or parent == child:
            raise InputError(f"Expected two different, non-empty frame names, got {parent!r} and {child!r}.")
        if child in self._parent and self._parent[child][0] != parent:
            raise InputError(f"Frame {child!r} already has parent {self._parent[child][0]!r}; a frame has one parent.")
        if self._frames and parent in self._frames and self._chain_root(parent)[0] == child:
            raise InputError(f"Adding {parent!r} -> {child!r} would close a cycle.")
        self._parent[child] = (parent, transform)
        self._frames.update((parent, child))

    @property
    def frames(self) -> frozenset[str]:
        """All frame names known to the tree."""
        return frozenset(self._frames)

    def edges(self) -> list[tuple[str, str, Transform]]:
        """Every ``(parent, child, T_parent_child)``.

        Returns
        -------
        list of (str, str, Transform)
            Every ``(parent, child, T_parent_child)``, in the order they were set.
        """
        return [(p, c, T) for c, (p, T) in self._parent.items()]

    def __contains__(self, frame: object) -> bool:
        """Tell whether the tree knows ``frame``."""
        return frame in self._frames

    def _chain_root(self, frame: str) -> tuple[str, Transform]:
        """Root of ``frame`` and ``T_root_frame``."""
        T = Transform.identity()
        seen = set()
        while frame in self._parent:
            if frame in seen:  # pragma: no cover - set() refuses cycles
                raise InputError(f"cycle in the frame tree at {frame!r}")
            seen.add(frame)
            parent, T_pc = self._parent[frame]
            T = T_pc @ T
            frame = parent
        return frame, T

    def root(self, frame: str) -> str:
        """Return the root of the tree that holds ``frame`` (the frame itself if it has no parent).

        Parameters
        ----------
        frame : str
            Any frame name.

        Returns
        -------
        str
            The root of its tree.
        """
        return self._chain_root(str(frame))[0]

    def to_root(self, frame: str) -> tuple[str, Transform]:
        """Return the root of ``frame``'s tree and the transform from the frame to it.

        ``(root, T_root_frame)``: the root of ``frame``'s tree and the transform from the frame to
        it (a frame unknown to the tree is its own root, with the identity).

        Parameters
        ----------
        frame : str
            Any frame name.

        Returns
        -------
        root : str
            The root of its tree.
        T_root_frame : Transform
            Maps points in ``frame`` into ``root``.
        """
        return self._chain_root(str(frame))

    def lookup(self, target: str, source: str) -> Transform:
        """``T_target_source``; raises :class:`InputError` if the frames are not connected.

        Parameters
        ----------
        target, source : str
            The frames.

        Returns
        -------
        Transform
            ``T_target_source``: maps points in ``source`` into ``target``.
        """
        target, source = str(target), str(source)
        if target == source:
            return Transform.identity()
        for f in (target, source):
            if f not in self._frames:
                raise InputError(f"Unknown frame {f!r}; the tree has {sorted(self._frames)}.")
        rt, T_rt = self._chain_root(target)
        rs, T_rs = self._chain_root(source)
        if rt != rs:
            raise InputError(f"Frames {target!r} (root {rt!r}) and {source!r} (root {rs!r}) are not connected.")
        return T_rt.inverse() @ T_rs


def root_transform(
    tree: FrameTree, T_ref_mov: Transform, reference_frame: str, moving_frame: str
) -> tuple[str, str, Transform]:
    r"""Return the transform between the roots of two skeletons' frame trees.

    The transform between the roots of the two skeletons' frame trees (docs/conventions.md,
    "Frames and transforms").

    .. math:: T_{refroot,movroot} = T_{refroot,refskel}\; T_{ref,mov}\; T_{movroot,movskel}^{-1}

    A frame unknown to the tree is its own root (identity).

    Parameters
    ----------
    tree : FrameTree
        The static transforms of both skeletons' frames.
    T_ref_mov : Transform
        The estimate between the skeletons' own frames.
    reference_frame, moving_frame : str
        The skeletons' frames.

    Returns
    -------
    (reference_root, moving_root, T_refroot_movroot)
    """
    if not isinstance(tree, FrameTree):
        raise InputError(f"Expected an hdtfusion.FrameTree, got {type(tree).__name__}.")
    if not isinstance(T_ref_mov, Transform):
        raise InputError(f"Expected `T_ref_mov` to be an hdtfusion.Transform, got {type(T_ref_mov).__name__}.")
    ref_root, T_rr = tree.to_root(reference_frame)
    mov_root, T_mm = tree.to_root(moving_frame)
    return ref_root, mov_root, T_rr @ T_ref_mov @ T_mm.inverse()
