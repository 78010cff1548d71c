r"""Ergonomics from a skeleton: joint angles, RULA and REBA scores, ISO 11226 posture zones.

Every function works on whole series at once (numpy arrays over frames ``T``); one frame is a
series of one.

**Joint angles** (degrees, NaN where a needed joint is missing), from positions in metres:

- the *body frame*: ``up`` (default ``+z``); lateral :math:`\hat l` = the hip line (left minus
  right) made horizontal; forward :math:`\hat f = \hat l \times \hat u`;
- the *trunk axis* :math:`\vec t` = pelvis to neck base; ``trunk_flexion`` =
  :math:`\operatorname{atan2}(\vec t\cdot\hat f, \vec t\cdot\hat u)` (+ forward),
  ``trunk_lateral_bend`` = the angle of :math:`\vec t` out of the sagittal plane (+ to the left),
  ``trunk_twist`` = the signed angle about :math:`\vec t` from the hip line to the shoulder line
  (+ to the left: the left shoulder goes back);
- the *trunk frame*: :math:`\hat u_t = \vec t/\lVert\vec t\rVert`, forward :math:`\hat f_t` = the body's
  forward made perpendicular to :math:`\hat u_t`, :math:`\hat l_t = \hat u_t\times\hat f_t`;
  ``neck_flexion`` = the head axis (neck to head) from :math:`\hat u_t` in the trunk's sagittal
  plane (+ forward, - extension), ``neck_lateral_bend`` its angle out of that plane (+ left),
  ``neck_twist`` the signed angle about the head axis from the shoulder line to the ear line
  (Azure Kinect only: MVN positions give no head orientation);
- ``upper_arm_flexion`` = the upper arm (shoulder joint to elbow) from :math:`-\hat u_t` in the
  trunk's sagittal plane (+ forward, - backward); ``upper_arm_abduction`` = its angle out of that
  plane, away from the body;
- ``elbow_flexion`` = 180° minus the shoulder-elbow-wrist angle (0 = straight);
  ``knee_flexion`` = 180° minus the hip-knee-ankle angle; ``wrist_flexion`` = the angle between
  the forearm and the hand (Azure Kinect, wrist to hand tip; its magnitude, the wrist's bands
  being symmetric), NaN for MVN.

All are invariant to where the person stands and which way they face.

**RULA** (McAtamney & Corlett 1993) and **REBA** (Hignett & McAtamney 2000) follow the original
tables exactly (:func:`rula_table_a` ... :func:`reba_table_c`). The trackers' noise is a few degrees,
so a band whose lower edge is 0° ("upright", "neutral") means under :data:`NEUTRAL_DEG` either way;
twist and side-bend adjustments apply above :data:`TWIST_DEG`, abduction above
:data:`ABDUCTION_DEG`. What positions cannot tell (load, force, coupling, arm support, shoulder
raise, wrist twist, the wrist angle without a hand direction) are parameters with documented
defaults, never guessed. See docs/ergonomics.md.
"""

from __future__ import annotations

from ._common import MIN_POSTURE_S, NOT_SCORED, RAPID_CHANGE_DEG, RAPID_CHANGE_S, trailing_span
from ._tables import ABDUCTION_DEG, NEUTRAL_DEG, TWIST_DEG
from .angles import JointAngles, joint_angles
from .iso11226 import ZONES, posture_zones
from .levels import scores_to_dict, time_in_levels, unscored_seconds
from .reba import RebaScores, reba, reba_table_a, reba_table_b, reba_table_c
from .rula import RulaScores, rula, rula_table_a, rula_table_b, rula_table_c

__all__ = [
    "ABDUCTION_DEG",
    "MIN_POSTURE_S",
    "NEUTRAL_DEG",
    "NOT_SCORED",
    "RAPID_CHANGE_DEG",
    "RAPID_CHANGE_S",
    "TWIST_DEG",
    "ZONES",
    "JointAngles",
    "RebaScores",
    "RulaScores",
    "joint_angles",
    "posture_zones",
    "reba",
    "reba_table_a",
    "reba_table_b",
    "reba_table_c",
    "rula",
    "rula_table_a",
    "rula_table_b",
    "rula_table_c",
    "scores_to_dict",
    "time_in_levels",
    "trailing_span",
    "unscored_seconds",
]
