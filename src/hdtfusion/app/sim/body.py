r"""A kinematic body model of a ~1.75 m adult, vectorised over time.

Poses are given per sample by a few angles (gait, arm work, torso lean, sitting) and placed in the
world by the pelvis ground position and heading. Both trackers' joints come from this one model:
the Xsens MVN segment origins and the Azure Kinect joints are named anatomical points of it, so the
two skeletons are consistent by construction (the trackers' differing joint definitions are added
later as constant per-joint offsets).

Body frame: x forward, y left, z up, origin on the floor under the pelvis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Segment lengths (metres) of a 1.75 m adult (anthropometric proportions of stature).
PELVIS_TO_HIP_DOWN = 0.07
HIP_HALF_WIDTH = 0.09
THIGH = 0.43
SHANK = 0.42
ANKLE_HEIGHT = 0.08
FOOT_LENGTH = 0.15
STANDING_PELVIS_HEIGHT = PELVIS_TO_HIP_DOWN + THIGH + SHANK + ANKLE_HEIGHT  # 1.00 m
SEATED_PELVIS_HEIGHT = PELVIS_TO_HIP_DOWN + SHANK + ANKLE_HEIGHT  # thighs horizontal: 0.57 m
SPINE = {"L5": 0.10, "L3": 0.20, "T12": 0.30, "T8": 0.42, "NECK": 0.55, "HEAD": 0.63}
SHOULDER_HALF_WIDTH = 0.19
SHOULDER_BELOW_NECK = 0.04
CLAVICLE_HALF_WIDTH = 0.04
UPPER_ARM = 0.30
FOREARM = 0.27
HAND = 0.08  # wrist to hand centre
HAND_TIP = 0.17
STATURE = STANDING_PELVIS_HEIGHT + SPINE["HEAD"] + 0.12


@dataclass
class Pose:
    """Per-sample pose parameters, each an array of shape (T,) (angles in radians)."""

    x: np.ndarray  # pelvis ground position, world (m)
    y: np.ndarray
    heading: np.ndarray  # yaw of the body's forward axis in world
    pelvis_height: np.ndarray
    lean: np.ndarray  # trunk forward flexion about the pelvis
    hip_flex_r: np.ndarray
    hip_flex_l: np.ndarray
    knee_flex_r: np.ndarray
    knee_flex_l: np.ndarray
    shoulder_flex_r: np.ndarray
    shoulder_flex_l: np.ndarray
    shoulder_abd_r: np.ndarray
    shoulder_abd_l: np.ndarray
    elbow_flex_r: np.ndarray
    elbow_flex_l: np.ndarray
    twist: np.ndarray  # upper body (shoulders, arms, head) turned about the trunk axis, + to the left
    neck_flex: np.ndarray  # head bent forward about the neck in the trunk's sagittal plane (- back)


def _limb(origin, d1, l1, d2, l2):
    mid = origin + l1 * d1
    return mid, mid + l2 * d2


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def points_body(p: Pose) -> dict[str, np.ndarray]:
    """Named anatomical points in the body frame, each (T, 3)."""
    T = p.x.shape[0]
    zeros = np.zeros(T)
    pts: dict[str, np.ndarray] = {}
    pelvis = np.stack([zeros, zeros, p.pelvis_height], axis=-1)
    pts["pelvis"] = pelvis
    # Trunk: a straight chain leaning forward by `lean` about the pelvis.
    up = np.stack([np.sin(p.lean), zeros, np.cos(p.lean)], axis=-1)
    fwd = np.stack([np.cos(p.lean), zeros, -np.sin(p.lean)], axis=-1)
    lat0 = np.broadcast_to(np.array([0.0, 1.0, 0.0]), up.shape)
    # the twist turns the shoulder line about the trunk axis: lat' = cos(tw) lat - sin(tw) fwd
    c, sn = np.cos(p.twist)[:, None], np.sin(p.twist)[:, None]
    lat, fwd = c * lat0 - sn * fwd, c * fwd + sn * lat0
    for name, h in SPINE.items():
        if name != "HEAD":
            pts[name.lower()] = pelvis + h * up
    neck = pts["neck"]
    # the head: bent about the neck by neck_flex, towards the (twisted) forward
    cn, sn_ = np.cos(p.neck_flex)[:, None], np.sin(p.neck_flex)[:, None]
    head_up, head_fwd = cn * up + sn_ * fwd, cn * fwd - sn_ * up
    pts["head"] = neck + (SPINE["HEAD"] - SPINE["NECK"]) * head_up
    pts["nose"] = pts["head"] + 0.05 * head_up + 0.11 * head_fwd
    for side, s in (("r", -1.0), ("l", 1.0)):
        pts[f"eye_{side}"] = pts["head"] + 0.08 * head_up + 0.09 * head_fwd + s * 0.035 * lat
        pts[f"ear_{side}"] = pts["head"] + 0.07 * head_up + s * 0.075 * lat
        pts[f"clavicle_{side}"] = neck - 0.03 * up + s * CLAVICLE_HALF_WIDTH * lat + 0.03 * fwd
        shoulder = neck - SHOULDER_BELOW_NECK * up + s * SHOULDER_HALF_WIDTH * lat
        pts[f"shoulder_{side}"] = shoulder
        flex = getattr(p, f"shoulder_flex_{side}")
        abd = getattr(p, f"shoulder_abd_{side}")
        elbow_flex = getattr(p, f"elbow_flex_{side}")
        # Upper arm: hanging (-z) rotated forward by flexion and outward by abduction (body axes
        # turned by the twist about the vertical; trunk lean ignored for the arms: the worker keeps
        # the arms where the task is).
        ax, ay = np.sin(flex) * np.cos(abd), s * np.sin(abd)
        cz, sz = c[:, 0], sn[:, 0]
        d1 = _unit(np.stack([cz * ax - sz * ay, sz * ax + cz * ay, -np.cos(flex) * np.cos(abd)], axis=-1))
        # Forearm: bent from the upper arm towards forward/up by the elbow flexion.
        ref = np.stack([cz, sz, np.full_like(cz, 0.2)], axis=-1)
        perp = _unit(ref - (ref * d1).sum(-1, keepdims=True) * d1)
        d2 = np.cos(elbow_flex)[:, None] * d1 + np.sin(elbow_flex)[:, None] * perp
        elbow, wrist = _limb(shoulder, d1, UPPER_ARM, d2, FOREARM)
        pts[f"elbow_{side}"] = elbow
        pts[f"wrist_{side}"] = wrist
        pts[f"hand_{side}"] = wrist + HAND * d2
        pts[f"handtip_{side}"] = wrist + HAND_TIP * d2
        pts[f"thumb_{side}"] = wrist + 0.07 * d2 - s * 0.03 * lat + 0.02 * np.array([0.0, 0.0, 1.0])
        # Legs in the sagittal plane.
        hip = pelvis + np.array([0.0, s * HIP_HALF_WIDTH, -PELVIS_TO_HIP_DOWN])
        hf = getattr(p, f"hip_flex_{side}")
        kf = getattr(p, f"knee_flex_{side}")
        dt = np.stack([np.sin(hf), zeros, -np.cos(hf)], axis=-1)
        ds = np.stack([np.sin(hf - kf), zeros, -np.cos(hf - kf)], axis=-1)
        knee, ankle = _limb(hip, dt, THIGH, ds, SHANK)
        pts[f"hip_{side}"] = hip
        pts[f"knee_{side}"] = knee
        pts[f"ankle_{side}"] = ankle
        pts[f"foot_{side}"] = ankle + np.array([FOOT_LENGTH * 0.8, 0.0, -ANKLE_HEIGHT + 0.02])
        pts[f"toe_{side}"] = ankle + np.array([FOOT_LENGTH, 0.0, -ANKLE_HEIGHT + 0.02])
    return pts


def to_world(points: dict[str, np.ndarray], p: Pose) -> dict[str, np.ndarray]:
    """Rotate each (T, 3) body-frame point by the heading and place it at (x, y)."""
    c, s = np.cos(p.heading), np.sin(p.heading)
    out = {}
    for name, v in points.items():
        wx = c * v[:, 0] - s * v[:, 1] + p.x
        wy = s * v[:, 0] + c * v[:, 1] + p.y
        out[name] = np.stack([wx, wy, v[:, 2]], axis=-1)
    return out


#: Xsens MVN segment id -> body point (segment origin = proximal joint).
XSENS_POINTS = {
    1: "pelvis", 2: "l5", 3: "l3", 4: "t12", 5: "t8", 6: "neck", 7: "head",
    8: "clavicle_r", 9: "shoulder_r", 10: "elbow_r", 11: "wrist_r",
    12: "clavicle_l", 13: "shoulder_l", 14: "elbow_l", 15: "wrist_l",
    16: "hip_r", 17: "knee_r", 18: "ankle_r", 19: "toe_r",
    20: "hip_l", 21: "knee_l", 22: "ankle_l", 23: "toe_l",
}  # fmt: skip

#: Azure Kinect joint index -> body point.
KINECT_POINTS = {
    0: "pelvis", 1: "l3", 2: "t8", 3: "neck", 4: "clavicle_l", 5: "shoulder_l", 6: "elbow_l", 7: "wrist_l",
    8: "hand_l", 9: "handtip_l", 10: "thumb_l", 11: "clavicle_r", 12: "shoulder_r", 13: "elbow_r",
    14: "wrist_r", 15: "hand_r", 16: "handtip_r", 17: "thumb_r", 18: "hip_l", 19: "knee_l", 20: "ankle_l",
    21: "foot_l", 22: "hip_r", 23: "knee_r", 24: "ankle_r", 25: "foot_r", 26: "head", 27: "nose",
    28: "eye_l", 29: "ear_l", 30: "eye_r", 31: "ear_r",
}  # fmt: skip


def stack(points: dict[str, np.ndarray], mapping: dict[int, str]) -> np.ndarray:
    """(T, J, 3) array of the mapped points, in id order."""
    return np.stack([points[mapping[j]] for j in sorted(mapping)], axis=1)
