"""Validate the aligner on a real take of the UNIPD-BPE dataset (Xsens MVN BVH + Azure Kinect CSV).

Usage: ``python examples/real_data_unipd_bpe.py DIR [--out OUT]`` with DIR the folder that holds
``sbj01_bend1.bvh`` and ``sbj01_bend1KinectPos.csv``.

Steps: read both streams (both starting at t = 0: Kinect row 0, BVH frame 1), estimate their time
offset from the head-to-ankles distance, align with the lab mapping under
``AlignerConfig.original()`` and ``AlignerConfig.lab_default()``, print the per-frame residuals, the
two groups of per-frame rotations (the Kinect flips its front/back interpretation of the person),
and how the buffer's output behaves; plot it all when matplotlib is installed.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from hdtfusion.adapters import kinect, xsens

import hdtfusion as hf
from hdtfusion.rotations import project_to_so3, rotation_angle


@dataclass
class Validation:
    lag_s: float
    correlation: float
    results: dict  # config name -> hf.SequenceAlignment
    group_a: np.ndarray  # per-frame rotations of each group (K, 3, 3)
    group_b: np.ndarray
    median_rms_m: float


def load(folder: Path):
    bvh = xsens.read_bvh(folder / "sbj01_bend1.bvh", start_time=0.0)
    rows = kinect.read_csv(folder / "sbj01_bend1KinectPos.csv")
    t0 = next(s.stamp for s in rows if s is not None) if rows[0] is None else rows[0].stamp
    kin = [None if s is None else hf.Skeleton(s.ids, s.positions, s.stamp - t0, s.frame_id) for s in rows]
    return kin, bvh


def angles_to(R_ref: np.ndarray, R: np.ndarray) -> np.ndarray:
    return np.degrees(rotation_angle(np.broadcast_to(R_ref, R.shape), R))


def validate(folder: Path) -> Validation:
    kin, bvh = load(folder)
    lag, corr = hf.estimate_time_offset(kin, bvh, max_lag=1.0)
    bvh = [hf.Skeleton(s.ids, s.positions, s.stamp + lag, s.frame_id) for s in bvh]
    configs = {
        "original()": hf.AlignerConfig.original(),
        "lab_default() without flip detection": hf.AlignerConfig.lab_default().replace(detect_flips=False),
        "lab_default()": hf.AlignerConfig.lab_default(),
    }
    results = {name: hf.align_sequence(kin, bvh, cfg) for name, cfg in configs.items()}
    plain = results["lab_default() without flip detection"]
    R = plain.frame_rotation[~np.isnan(plain.frame_rotation[:, 0, 0])]
    in_a = angles_to(R[0], R) < 90.0
    return Validation(lag, corr, results, R[in_a], R[~in_a], float(np.nanmedian(plain.rms)))


def report(v: Validation, out: Path | None = None) -> None:
    print(f"time offset: lag_s = {v.lag_s:+.4f} s (correlation {v.correlation:.3f})")
    print(f"per-frame Kabsch residual: median {100 * v.median_rms_m:.1f} cm")
    mean_a, mean_b = project_to_so3(v.group_a.mean(0)), project_to_so3(v.group_b.mean(0))
    print(
        f"per-frame rotations: two groups of {len(v.group_a)} and {len(v.group_b)} frames, "
        f"{angles_to(mean_a, mean_b[None])[0]:.0f} deg apart"
    )
    for name, r in v.results.items():
        out_R = r.rotation[~np.isnan(r.rotation[:, 0, 0])]
        out_t = r.translation[~np.isnan(r.translation[:, 0])]
        near = np.minimum(angles_to(mean_a, out_R), angles_to(mean_b, out_R))
        late = r.stamps[~np.isnan(r.rotation[:, 0, 0])] > r.stamps[0] + 2.0
        med_R = project_to_so3(np.median(out_R[late], axis=0))
        spread_r = angles_to(med_R, out_R[late]).max()
        spread_t = np.linalg.norm(out_t[late] - np.median(out_t[late], axis=0), axis=1).max()
        print(
            f"{name:<40} flagged flips {int(r.flipped.sum()):>4}  output: max {near.max():6.1f} deg from the nearer "
            f"group; after 2 s within {spread_r:6.2f} deg and {100 * spread_t:5.2f} cm of its median"
        )
    if out is None:
        return
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: no plot (python -m pip install 'hdtfusion[plots]')")
        return
    fig, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
    plain = v.results["lab_default() without flip detection"]
    axes[0].plot(plain.stamps, 100 * plain.rms, ".", ms=3)
    axes[0].set_ylabel("residual RMS (cm)")
    fr = plain.frame_rotation
    ok = ~np.isnan(fr[:, 0, 0])
    axes[1].plot(plain.stamps[ok], angles_to(mean_a, fr[ok]), ".", ms=3, label="per-frame rotation")
    axes[1].set_ylabel("angle from group A (deg)")
    for name, r in v.results.items():
        okr = ~np.isnan(r.rotation[:, 0, 0])
        axes[2].plot(r.stamps[okr], angles_to(mean_a, r.rotation[okr]), label=name)
    axes[2].set_ylabel("buffer output from group A (deg)")
    axes[2].set_xlabel("time (s)")
    axes[2].legend(fontsize=8)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "unipd_bpe_validation.png", dpi=110)
    print(f"plot: {out / 'unipd_bpe_validation.png'}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folder", type=Path, help="the folder with sbj01_bend1.bvh and sbj01_bend1KinectPos.csv")
    parser.add_argument("--out", type=Path, default=Path("hdtfusion-unipd"), help="where to write the plot")
    args = parser.parse_args()
    report(validate(args.folder), args.out)


if __name__ == "__main__":
    main()
