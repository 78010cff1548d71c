"""Joint and segment definitions of the supported body trackers (see docs/joints.md).

Ids are those of the trackers themselves: Azure Kinect Body Tracking joint indices are 0-based,
Xsens MVN segment ids are 1-based (a segment's origin is its proximal joint).
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable, Mapping
from types import MappingProxyType
from typing import Any

import numpy as np

__all__ = [
    "BVH_JOINTS",
    "CONFIDENCE_HIGH",
    "CONFIDENCE_LOW",
    "CONFIDENCE_MEDIUM",
    "CONFIDENCE_NONE",
    "JOINT_BONES",
    "JOINT_SETS",
    "KINECT_BONES",
    "KINECT_JOINTS",
    "LAB_ROTATION_IDS",
    "LAB_TRANSLATION_IDS",
    "XSENS_BONES",
    "XSENS_SEGMENTS",
    "guess_system",
    "joint_id",
    "joint_ids",
    "joint_name",
    "joint_system",
    "register_joint_system",
    "system_of",
]

_KINECT = (
    "PELVIS SPINE_NAVEL SPINE_CHEST NECK CLAVICLE_LEFT SHOULDER_LEFT ELBOW_LEFT WRIST_LEFT HAND_LEFT "
    "HANDTIP_LEFT THUMB_LEFT CLAVICLE_RIGHT SHOULDER_RIGHT ELBOW_RIGHT WRIST_RIGHT HAND_RIGHT HANDTIP_RIGHT "
    "THUMB_RIGHT HIP_LEFT KNEE_LEFT ANKLE_LEFT FOOT_LEFT HIP_RIGHT KNEE_RIGHT ANKLE_RIGHT FOOT_RIGHT HEAD "
    "NOSE EYE_LEFT EAR_LEFT EYE_RIGHT EAR_RIGHT"
).split()

_XSENS = (
    "Pelvis L5 L3 T12 T8 Neck Head RightShoulder RightUpperArm RightForeArm RightHand LeftShoulder "
    "LeftUpperArm LeftForeArm LeftHand RightUpperLeg RightLowerLeg RightFoot RightToe LeftUpperLeg "
    "LeftLowerLeg LeftFoot LeftToe"
).split()

# The joint names an MVN BVH export uses for the same 23 segments, in segment-id order.
_BVH = (
    "Hips Chest Chest2 Chest3 Chest4 Neck Head RightCollar RightShoulder RightElbow RightWrist LeftCollar "
    "LeftShoulder LeftElbow LeftWrist RightHip RightKnee RightAnkle RightToe LeftHip LeftKnee LeftAnkle LeftToe"
).split()

#: Azure Kinect joint index -> name (``"PELVIS"``...).
KINECT_JOINTS = MappingProxyType(dict(enumerate(_KINECT)))
#: Xsens MVN segment id -> name (``"Pelvis"``...).
XSENS_SEGMENTS = MappingProxyType({i + 1: n for i, n in enumerate(_XSENS)})
#: Xsens MVN segment id -> joint name in an MVN BVH export (``"Hips"``...).
BVH_JOINTS = MappingProxyType({i + 1: n for i, n in enumerate(_BVH)})

#: Bones (parent, child) of the Azure Kinect skeleton.
KINECT_BONES = (
    (0, 1), (1, 2), (2, 3), (3, 26), (26, 27), (27, 28), (28, 29), (27, 30), (30, 31),
    (2, 4), (4, 5), (5, 6), (6, 7), (7, 8), (8, 9), (7, 10),
    (2, 11), (11, 12), (12, 13), (13, 14), (14, 15), (15, 16), (14, 17),
    (0, 18), (18, 19), (19, 20), (20, 21), (0, 22), (22, 23), (23, 24), (24, 25),
)  # fmt: skip
#: Bones (parent, child) of the Xsens MVN skeleton.
XSENS_BONES = (
    (1, 2), (2, 3), (3, 4), (4, 5), (5, 6), (6, 7), (5, 8), (8, 9), (9, 10), (10, 11),
    (5, 12), (12, 13), (13, 14), (14, 15), (1, 16), (16, 17), (17, 18), (18, 19),
    (1, 20), (20, 21), (21, 22), (22, 23),
)  # fmt: skip

_JOINT_SETS: dict[str, Mapping[int, str]] = {"kinect": KINECT_JOINTS, "xsens": XSENS_SEGMENTS}
#: Known joint sets by system name: ``"kinect"``, ``"xsens"`` and those :func:`register_joint_system` adds.
JOINT_SETS = MappingProxyType(_JOINT_SETS)
_BONES: dict[str, tuple[tuple[int, int], ...]] = {"kinect": KINECT_BONES, "xsens": XSENS_BONES}
#: The bones (parent, child) of each known joint system.
JOINT_BONES = MappingProxyType(_BONES)

#: The lab's default mapping (docs/joints.md): system -> joint ids, pairwise.
LAB_ROTATION_IDS = MappingProxyType(
    {
        "kinect": (0, 12, 13, 14, 5, 6, 7, 22, 23, 24, 18, 19, 20),
        "xsens": (1, 9, 10, 11, 13, 14, 15, 16, 17, 18, 20, 21, 22),
    }
)
LAB_TRANSLATION_IDS = MappingProxyType({"kinect": (0,), "xsens": (1,)})

CONFIDENCE_NONE, CONFIDENCE_LOW, CONFIDENCE_MEDIUM, CONFIDENCE_HIGH = 0, 1, 2, 3

_BY_NAME = {
    "kinect": {n.lower(): i for i, n in KINECT_JOINTS.items()}
    | {n.replace("_", "").lower(): i for i, n in KINECT_JOINTS.items()}
    | {"spinenaval": 1},  # the spelling some body-tracking exporters use for SPINE_NAVEL
    "xsens": {n.lower(): i for i, n in XSENS_SEGMENTS.items()} | {n.lower(): i for i, n in BVH_JOINTS.items()},
}


def joint_ids(system: str) -> np.ndarray:
    """Return the joint ids of a system, ascending (the one place a system's id range is written).

    Parameters
    ----------
    system : str
        A key of :data:`JOINT_SETS`.

    Returns
    -------
    ndarray of int64
        The ids (a new array).

    Examples
    --------
    >>> joint_ids("xsens")[[0, -1]].tolist(), joint_ids("kinect").size
    ([1, 23], 32)
    """
    if not isinstance(system, str) or system not in JOINT_SETS:
        from .errors import InputError

        raise InputError(f"Unknown joint system {system!r}; expected one of {sorted(JOINT_SETS)}.")
    return np.array(sorted(JOINT_SETS[system]), dtype=np.int64)


def joint_id(system: str, name_or_id: str | int) -> int:
    """Return the id of a joint given by id or by name.

    Id of a joint given by id or by name (case-insensitive; Kinect ``ShoulderRight`` or
    ``SHOULDER_RIGHT``; Xsens MVN segment ``RightUpperArm`` or its BVH name ``RightShoulder``).

    Parameters
    ----------
    system : str
        A known joint system.
    name_or_id : str or int
        The joint's name or id.

    Returns
    -------
    int
        Its id.

    Examples
    --------
    >>> joint_id("kinect", "ShoulderRight"), joint_id("xsens", "RightShoulder"), joint_id("xsens", 9)
    (12, 9, 9)
    """
    from .errors import InputError

    if not isinstance(system, str) or system not in JOINT_SETS:
        raise InputError(f"Unknown joint system {system!r}; expected one of {sorted(JOINT_SETS)}.")
    if isinstance(name_or_id, str):
        key = name_or_id.strip().lower()
        # Kinect CSV names put the side last without an underscore ("ShoulderRight").
        if key in _BY_NAME[system]:
            return _BY_NAME[system][key]
        raise InputError(f"Unknown {system} joint name {name_or_id!r}.")
    try:
        i = int(name_or_id)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InputError(f"Expected a {system} joint id or name, got {name_or_id!r}.") from exc
    if i != name_or_id or i not in JOINT_SETS[system]:
        lo, hi = min(JOINT_SETS[system]), max(JOINT_SETS[system])
        raise InputError(f"Unknown {system} joint id {name_or_id!r}; expected an integer in {lo}..{hi}.")
    return i


def joint_name(system: str, joint: int) -> str:
    """Name of a joint id in ``system``.

    Parameters
    ----------
    system : str
        A known joint system.
    joint : int
        A joint id of it.

    Returns
    -------
    str
        The joint's name.
    """
    i = joint_id(system, joint)  # first: it names what is wrong with either
    return JOINT_SETS[system][i]


def joint_system(ids: Iterable[int]) -> str | None:
    """Which tracker a set of joint ids comes from.

    ``"kinect"`` when it holds 0, an id above 23 or more than 23 ids; ``"xsens"`` when every id lies in
    1..23; None otherwise (no ids, negative ids).

    Parameters
    ----------
    ids : iterable of int
        Joint ids.

    Returns
    -------
    str or None
        As above.

    Examples
    --------
    >>> joint_system(range(32)), joint_system(range(1, 24)), joint_system([])
    ('kinect', 'xsens', None)
    """
    ids = set(_int_ids(ids))
    if 0 in ids or max(ids, default=0) > 23 or len(ids) > 23:
        return "kinect"
    return "xsens" if ids and min(ids) >= 1 else None


def register_joint_system(name: str, joints: Mapping[int, str], bones: Iterable[tuple[int, int]] = ()) -> None:
    """Make a tracker's joint set known, so that skeletons can say ``system=name``.

    Parameters
    ----------
    name : str
        The system's name (not ``"kinect"`` or ``"xsens"``, which are built in).
    joints : mapping of int to str
        Joint id -> name; names are looked up case-insensitively by :func:`joint_id`.
    bones : iterable of (int, int), optional
        (parent, child) pairs of joint ids, for drawing.

    Raises
    ------
    InputError
        For a built-in name, a non-integer id, a repeated name or a bone between unknown joints.

    Examples
    --------
    >>> register_joint_system("demo3", {0: "root", 1: "tip", 2: "side"}, bones=[(0, 1), (0, 2)])
    >>> joint_id("demo3", "TIP"), JOINT_BONES["demo3"]
    (1, ((0, 1), (0, 2)))
    """
    from .errors import InputError

    if not isinstance(name, str) or not name or name in ("kinect", "xsens"):
        raise InputError(f"Expected a new joint system name (not kinect or xsens), got {name!r}.")
    if not isinstance(joints, Mapping):
        raise InputError(f"Expected the joints of {name!r} as a mapping of id to name, got {type(joints).__name__}.")
    table: dict[int, str] = {}
    for j, n in dict(joints).items():
        if isinstance(j, bool) or not isinstance(j, int):
            raise InputError(f"Expected integer joint ids for {name!r}, got {j!r}.")
        table[j] = str(n)
    by_name = {n.lower(): j for j, n in table.items()}
    if len(by_name) != len(table):
        raise InputError(f"Expected distinct joint names for {name!r} (case-insensitively).")
    try:
        links = tuple((int(a), int(b)) for a, b in bones)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"Expected the bones of {name!r} as (parent, child) pairs of joint ids.") from None
    for a, b in links:
        if a not in table or b not in table:
            raise InputError(f"Bone ({a}, {b}) of {name!r} joins a joint the system does not have.")
    _JOINT_SETS[name] = MappingProxyType(table)
    _BY_NAME[name] = by_name
    _BONES[name] = links


def system_of(skeleton: Any) -> str | None:
    """Return the joint system of a skeleton: its own :attr:`~hdtfusion.Skeleton.system`, else a guess.

    The guess (:func:`joint_system`) is for foreign recordings that do not say. When the ids fit
    both built-in trackers and are not the whole Xsens set (ids within 1..23, fewer than 23), it
    warns with :class:`~hdtfusion.errors.JointSystemWarning` and guesses Xsens.

    Parameters
    ----------
    skeleton : Skeleton
        Any object with ``ids`` and ``system`` attributes.

    Returns
    -------
    str or None
        The system's name, None when not said and not guessed.

    Examples
    --------
    >>> import hdtfusion as hf
    >>> system_of(hf.Skeleton([0, 1], [[0, 0, 1], [0, 0, 2]], 0.0, system="kinect"))
    'kinect'
    >>> system_of(hf.Skeleton(range(32), [[0, 0, 1]] * 32, 0.0))
    'kinect'
    """
    system = getattr(skeleton, "system", None)
    if system is not None:
        return system
    if not hasattr(skeleton, "ids"):
        from .errors import InputError

        raise InputError(f"Expected a skeleton (with ids and system), got {type(skeleton).__name__}.")
    return guess_system(skeleton.ids)


def guess_system(ids: Iterable[int]) -> str | None:
    """Guess the joint system of ids, warning when the guess is ambiguous.

    :func:`joint_system` of the ids, with a :class:`~hdtfusion.errors.JointSystemWarning` when
    the guess is ambiguous: ids within 1..23 but fewer than Xsens MVN's 23 fit the Azure Kinect too.

    Parameters
    ----------
    ids : iterable of int
        The joint ids of a skeleton or a series that does not say its system.

    Returns
    -------
    str or None
        ``"kinect"``, ``"xsens"`` or None, as :func:`joint_system` says.
    """
    ids = _int_ids(ids)
    guess = joint_system(ids)
    if guess == "xsens" and len(set(ids)) < len(XSENS_SEGMENTS):
        from .errors import JointSystemWarning

        warnings.warn(
            f"a skeleton with joint ids {sorted(set(ids))[:6]}... does not say its system; they fit the Azure "
            "Kinect and Xsens MVN alike, taken as xsens (set Skeleton.system, or name it to the reader)",
            JointSystemWarning,
            stacklevel=2,
        )
    return guess


def _int_ids(ids: Any) -> list[int]:
    """Return joint ids as a list of ints; an InputError for what is not an iterable of integers."""
    from .errors import InputError

    out, whole = [], True
    try:
        for i in ids:  # one pass: an iterator is read once
            out.append(int(i))
            whole = whole and out[-1] == i
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"Expected joint ids (integers), got {ids!r}.") from None
    if not whole:
        raise InputError(f"Expected integer joint ids, got {ids!r}.")
    return out
