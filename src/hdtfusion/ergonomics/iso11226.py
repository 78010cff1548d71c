"""ISO 11226 / EN 1005-4 posture zones per frame (the definitions are in :mod:`hdtfusion.ergonomics`)."""

from __future__ import annotations

import numpy as np

from ._common import NOT_SCORED, all_finite
from ._tables import NEUTRAL_DEG
from .angles import JointAngles, check_angles

__all__ = ["ZONES", "posture_zones"]

# --- ISO 11226 / EN 1005-4 posture zones -------------------------------------------------------------
#: Zone codes: 1 acceptable, 2 conditionally acceptable (depends on duration), 3 not recommended.
ZONES = {1: "acceptable", 2: "conditional", 3: "not recommended"}


def posture_zones(angles: JointAngles) -> dict[str, np.ndarray]:
    """Return the ISO 11226 / EN 1005-4 zone of each posture, per frame.

    Per frame, the ISO 11226 / EN 1005-4 zone (1 acceptable, 2 conditional, 3 not recommended;
    :data:`~hdtfusion.ergonomics.NOT_SCORED` where not computable) of the trunk, the head and each
    upper arm.

    Trunk: forward inclination up to 20° acceptable, 20-60° conditional, over 60°, backward
    (beyond :data:`NEUTRAL_DEG`) or a side bend over 10° not recommended. Head (neck flexion
    relative to the trunk): up to 25° acceptable, 25-85° conditional, over 85° or in extension not
    recommended. Upper arm elevation (the larger of flexion and abduction): up to 20° acceptable,
    20-60° conditional, over 60° not recommended.

    Parameters
    ----------
    angles : JointAngles
        The joint angles per frame.

    Returns
    -------
    dict of str to ndarray of int
        ``trunk``, ``head``, ``upper_arm_left``, ``upper_arm_right``: the zone per frame.
    """
    a = check_angles(angles)
    tf, ts = a.trunk_flexion, a.trunk_lateral_bend
    trunk = np.where((tf > 60) | (tf < -NEUTRAL_DEG) | (np.abs(ts) > 10), 3, np.where(tf > 20, 2, 1))
    nf = a.neck_flexion
    head = np.where((nf > 85) | (nf < -NEUTRAL_DEG), 3, np.where(nf > 25, 2, 1))

    def arm(flex: np.ndarray, abd: np.ndarray) -> np.ndarray:
        elev = np.fmax(flex, abd)
        return np.where(np.isfinite(flex), np.where(elev > 60, 3, np.where(elev > 20, 2, 1)), NOT_SCORED)

    return {
        "trunk": np.where(all_finite(tf, ts), trunk, NOT_SCORED),
        "head": np.where(np.isfinite(nf), head, NOT_SCORED),
        "upper_arm_left": arm(a.upper_arm_flexion_left, a.upper_arm_abduction_left),
        "upper_arm_right": arm(a.upper_arm_flexion_right, a.upper_arm_abduction_right),
    }
