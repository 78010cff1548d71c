"""One frame of joint angles, RULA and REBA on plain Python floats: the live path.

For a single frame numpy's per-call overhead (about a microsecond an operation, some 1,200 of them
for angles and both scores) is the whole cost. These kernels do the same arithmetic, in the same
order, on floats; :mod:`hdtfusion.ergonomics` calls them for ``T == 1``, and the tests check them
against the vectorised functions on random frames. The definitions are documented there.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from ._ergo_tables import ABDUCTION_DEG, NEUTRAL_DEG, REBA_A, REBA_B, REBA_C, RULA_A, RULA_B, RULA_C, TWIST_DEG

Vec = Sequence[float]
NAN = math.nan
#: A squared length under this is a zero vector (see ``hdtfusion.ergonomics._TINY``).
TINY = 1e-24
_NAN3: Vec = (NAN, NAN, NAN)
_RA, _RB, _RC = RULA_A.tolist(), RULA_B.tolist(), RULA_C.tolist()
_BA, _BB, _BC = REBA_A.tolist(), REBA_B.tolist(), REBA_C.tolist()


def _sub(a: Vec, b: Vec) -> Vec:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _dot(a: Vec, b: Vec) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a: Vec, b: Vec) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _unit(a: Vec) -> Vec:
    n = math.sqrt(_dot(a, a))
    if not n > 1e-12:  # also NaN
        return _NAN3
    return (a[0] / n, a[1] / n, a[2] / n)


def _off(a: Vec, axis: Vec) -> Vec:
    """``a`` minus its component along the unit ``axis``."""
    d = _dot(a, axis)
    return (a[0] - d * axis[0], a[1] - d * axis[1], a[2] - d * axis[2])


def _angle(a: Vec, b: Vec) -> float:
    c = _cross(a, b)
    c2, d = _dot(c, c), _dot(a, b)
    return math.degrees(math.atan2(math.sqrt(c2), d)) if c2 + d * d > TINY else NAN


def _signed_about(a: Vec, b: Vec, axis: Vec) -> float:
    pa, pb = _off(a, axis), _off(b, axis)
    y, x = _dot(_cross(pa, pb), axis), _dot(pa, pb)
    return math.degrees(math.atan2(y, x)) if y * y + x * x > TINY else NAN


def _in_and_out(f: float, u: float, side: float) -> tuple[float, float]:
    """A vector's (f, u, side) components: its angle from ``u`` towards ``f`` in the (u, f) plane and
    its angle out of that plane (degrees, 0 for a vector square to the plane); NaN for a zero vector."""
    if f * f + u * u + side * side > TINY:
        return math.degrees(math.atan2(f + 0.0, u + 0.0)), math.degrees(math.atan2(side, math.hypot(f, u)))
    return NAN, NAN


def angles(p: dict[str, Vec], u: Vec, kinect: bool) -> list[float]:
    """The 16 angles of :class:`hdtfusion.ergonomics.JointAngles`, in field order, from the joints
    by name (``pelvis``, ``neck``, ``head``, ``shoulder_l``, ... NaN vectors for missing ones) and the
    unit ``up``."""
    hip_line = _sub(p["hip_l"], p["hip_r"])
    lat = _unit(_off(hip_line, u))
    fwd = _cross(lat, u)
    trunk = _sub(p["neck"], p["pelvis"])
    tu, tf, tl = _dot(trunk, u), _dot(trunk, fwd), _dot(trunk, lat)
    trunk_flex, trunk_side = _in_and_out(tf, tu, tl)
    ut = _unit(trunk)
    shoulder_line = _sub(p["shoulder_l"], p["shoulder_r"])
    trunk_twist = _signed_about(hip_line, shoulder_line, ut)
    ft = _unit(_off(fwd, ut))
    lt = _cross(ut, ft)
    head_axis = _sub(p["head"], p["neck"])
    hf, hu, hl = _dot(head_axis, ft), _dot(head_axis, ut), _dot(head_axis, lt)
    neck_flex, neck_side = _in_and_out(hf, hu, hl)
    neck_twist = _signed_about(shoulder_line, _sub(p["ear_l"], p["ear_r"]), _unit(head_axis)) if kinect else NAN
    out = [trunk_flex, trunk_side, trunk_twist, neck_flex, neck_side, neck_twist]
    arms = []
    for side, sign in (("l", 1.0), ("r", -1.0)):
        v = _sub(p["elbow_" + side], p["shoulder_" + side])
        vf, vu, vl = _dot(v, ft), _dot(v, ut), _dot(v, lt)
        arms.append(_in_and_out(vf, -vu, sign * vl))
    out += [arms[0][0], arms[1][0], arms[0][1], arms[1][1]]
    for a, b, c in (("shoulder", "elbow", "wrist"), ("hip", "knee", "ankle")):
        for side in ("l", "r"):
            mid = p[b + "_" + side]
            out.append(180.0 - _angle(_sub(p[a + "_" + side], mid), _sub(p[c + "_" + side], mid)))
    for side in ("l", "r"):
        if kinect:
            w = p["wrist_" + side]
            out.append(_angle(_sub(w, p["elbow_" + side]), _sub(p["handtip_" + side], w)))
        else:
            out.append(NAN)
    return out


def _finite(*xs: float) -> bool:
    return all(math.isfinite(x) for x in xs)


def _sided(right: bool, ok: bool, ok_l: bool, ok_r: bool, left_part: int, right_part: int) -> list[int]:
    """A sided part as its fields are ordered: the worse side's, left, right (0 where not computable)."""
    return [(right_part if right else left_part) if ok else 0, left_part if ok_l else 0, right_part if ok_r else 0]


def upper_arm(flex: float, abd: float, shoulder_raised: bool, supported: bool) -> int:
    s = 4 if flex > 90 else (3 if flex > 45 else (2 if (flex > 20 or flex < -20) else 1))
    s += (abd > ABDUCTION_DEG) + int(shoulder_raised) - int(supported)
    return min(max(s, 1), 6)


def lower_arm(elbow: float) -> int:
    return 1 if 60 <= elbow <= 100 else 2


def rula(
    a: Sequence[float],
    wrist: tuple[float, float] | None,
    *,
    force_score: int,
    arm_supported: bool,
    shoulder_raised: bool,
    legs_supported: bool,
    wrist_twist: int,
    muscle_use: int,
) -> list[int]:
    """The 19 fields of :class:`hdtfusion.ergonomics.RulaScores`, in order, for one frame's angles ``a``
    (field order of ``JointAngles``); ``wrist`` overrides the wrist angles (left, right)."""
    tf, ts, tt, nf, ns, nt, ufl, ufr, ual, uar, el, er = a[:12]
    w_l, w_r = (a[14], a[15]) if wrist is None else wrist
    ua_l = upper_arm(ufl, ual, shoulder_raised, arm_supported)
    ua_r = upper_arm(ufr, uar, shoulder_raised, arm_supported)
    la_l, la_r = lower_arm(el), lower_arm(er)
    wr_l = 3 if w_l > 15 else (2 if w_l > NEUTRAL_DEG else 1)  # 1 for NaN: comparisons with NaN are false
    wr_r = 3 if w_r > 15 else (2 if w_r > NEUTRAL_DEG else 1)
    neck = 4 if nf < -NEUTRAL_DEG else (3 if nf > 20 else (2 if nf > 10 else 1))
    neck += (abs(nt) > TWIST_DEG) + (abs(ns) > TWIST_DEG)
    trunk = 4 if tf > 60 else (3 if tf > 20 else (2 if abs(tf) > NEUTRAL_DEG else 1))
    trunk += (abs(tt) > TWIST_DEG) + (abs(ts) > TWIST_DEG)
    legs = 1 if legs_supported else 2
    ok_l, ok_r = _finite(ufl, el), _finite(ufr, er)
    ok_b = _finite(nf, ns, tf, ts, tt)
    ua_l, la_l = (min(ua_l, 6), min(la_l, 3)) if ok_l else (1, 1)
    ua_r, la_r = (min(ua_r, 6), min(la_r, 3)) if ok_r else (1, 1)
    neck_c, trunk_c = (min(neck, 6), min(trunk, 6)) if ok_b else (1, 1)
    sa_l = _RA[ua_l - 1][la_l - 1][min(wr_l, 4) - 1][wrist_twist - 1]
    sa_r = _RA[ua_r - 1][la_r - 1][min(wr_r, 4) - 1][wrist_twist - 1]
    right = sa_r > sa_l if (ok_l and ok_r) else ok_r
    sa = sa_r if right else sa_l
    ok_a = ok_l or ok_r
    sb = _RB[neck_c - 1][trunk_c - 1][legs - 1]
    sc, sd = sa + muscle_use + force_score, sb + muscle_use + force_score
    grand = _RC[min(sc, 8) - 1][min(sd, 7) - 1]
    level = 4 if grand >= 7 else (3 if grand >= 5 else (2 if grand >= 3 else 1))
    ok = ok_a and ok_b
    return [
        *_sided(right, ok_a, ok_l, ok_r, ua_l, ua_r),
        *_sided(right, ok_a, ok_l, ok_r, la_l, la_r),
        *_sided(right, ok_a, ok_l, ok_r, wr_l, wr_r),
        wrist_twist if ok_a else 0,
        *((neck_c, trunk_c, legs) if ok_b else (0, 0, 0)),
        sa if ok_a else 0,
        sb if ok_b else 0,
        *((sc, sd, grand, level) if ok else (0, 0, 0, 0)),
    ]


def reba(a: Sequence[float], *, load: int, coupling: int, arm_supported: bool, activity: int) -> list[int]:
    """The 17 fields of :class:`hdtfusion.ergonomics.RebaScores`, in order, for one frame's angles."""
    tf, ts, tt, nf, ns, nt, ufl, ufr, ual, uar, el, er, kl, kr, wl, wr = a
    trunk = 4 if tf > 60 else (3 if (tf > 20 or tf < -20) else (2 if abs(tf) > NEUTRAL_DEG else 1))
    trunk += abs(tt) > TWIST_DEG or abs(ts) > TWIST_DEG
    neck = 2 if (nf > 20 or nf < -NEUTRAL_DEG) else 1
    neck += abs(nt) > TWIST_DEG or abs(ns) > TWIST_DEG
    knee = kr if math.isnan(kl) else (kl if math.isnan(kr) else max(kl, kr))
    legs = 1 + (2 if knee > 60 else (1 if knee > 30 else 0))
    ua_l = upper_arm(ufl, ual, False, arm_supported)
    ua_r = upper_arm(ufr, uar, False, arm_supported)
    la_l, la_r = lower_arm(el), lower_arm(er)
    w_l, w_r = 2 if wl > 15 else 1, 2 if wr > 15 else 1
    ok_a = _finite(tf, tt, ts, nf, ns, knee)
    ok_l, ok_r = _finite(ufl, el), _finite(ufr, er)
    trunk_c, neck_c, legs_c = (min(trunk, 5), min(neck, 3), min(legs, 4)) if ok_a else (1, 1, 1)
    pa = _BA[trunk_c - 1][neck_c - 1][legs_c - 1]
    pb_l = _BB[(ua_l if ok_l else 1) - 1][(la_l if ok_l else 1) - 1][w_l - 1]
    pb_r = _BB[(ua_r if ok_r else 1) - 1][(la_r if ok_r else 1) - 1][w_r - 1]
    right = pb_r > pb_l if (ok_l and ok_r) else ok_r
    ok_b = ok_l or ok_r
    sa = min(pa + load, 12)
    sb = min((pb_r if right else pb_l) + coupling, 12)
    sc = _BC[sa - 1][sb - 1]
    final = sc + activity
    risk = 4 if final >= 11 else (3 if final >= 8 else (2 if final >= 4 else (1 if final >= 2 else 0)))
    ok = ok_a and ok_b
    return [
        *((trunk_c, neck_c, legs_c) if ok_a else (0, 0, 0)),
        *_sided(right, ok_b, ok_l, ok_r, ua_l, ua_r),
        *_sided(right, ok_b, ok_l, ok_r, la_l, la_r),
        *_sided(right, ok_b, ok_l, ok_r, w_l, w_r),
        sa if ok_a else 0,
        sb if ok_b else 0,
        *((sc, final, risk) if ok else (0, 0, 0)),
    ]
