"""Align an inertial skeleton to a markerless one and print the recovered transform.

Run: ``python examples/align_two_skeletons.py`` (takes well under a second).

A random transform ``T_camera_xsens`` is drawn; the markerless skeleton sees the inertial joints
through it with 2 cm of noise and a few occluded joints. The aligner recovers the transform from
30 frames, and the script prints it next to the truth.
"""

from __future__ import annotations

import numpy as np

import hdtfusion as hf

rng = np.random.default_rng(42)
config = hf.AlignerConfig.lab_default()
kin_ids = np.array(config.rotation_ids["kinect"])
xs_ids = np.array(config.rotation_ids["xsens"])

angle = rng.uniform(-np.pi, np.pi)
truth = hf.Transform.from_quaternion([0, 0, np.sin(angle / 2), np.cos(angle / 2)], rng.uniform(-3, 3, size=3))
aligner = hf.SkeletonAligner(config)

for k in range(30):
    stamp = k / 30.0
    inertial = rng.normal(scale=0.4, size=(23, 3)) + [0.0, 0.0, 1.0]  # 23 Xsens segment origins
    markerless = np.full((32, 3), np.nan)  # 32 Azure Kinect joints, NaN = not seen
    markerless[kin_ids] = truth.apply(inertial[xs_ids - 1]) + rng.normal(scale=0.02, size=(13, 3))
    markerless[rng.choice(kin_ids[1:], size=3, replace=False)] = np.nan  # occluded joints
    aligner.push_moving(hf.Skeleton(np.arange(1, 24), inertial, stamp, frame_id="xsens"))
    aligner.push_reference(hf.Skeleton(np.arange(32), markerless, stamp, frame_id="camera"))
aligner.flush()

estimate = aligner.transform
step = aligner.last_step
print(f"truth     {truth}")
print(f"estimate  {estimate}")
print(
    f"translation error {1000 * hf.translation_distance(truth, estimate):.1f} mm, "
    f"rotation error {np.degrees(hf.rotation_distance(truth, estimate)):.3f} deg"
)
print(
    f"last frame: {step.n_rotation_pairs} rotation pairs, residual {100 * step.rms:.1f} cm RMS, "
    f"{step.n_clusters} cluster(s)"
)
