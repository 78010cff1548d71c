"""The long fuzz run: every parser's seeded mutator with many more inputs than the test suite's.

``python benchmarks/fuzz.py [N] [--seed K]`` prints, per target, the inputs tried, the foreign
exceptions (the goal is 0), the slowest input and the process's peak memory. ``python
benchmarks/fuzz.py --sweeps [N] [--seed K]`` runs the hypothesis sweeps of the indicator, workcell
and alignment functions and of the recorder with N cases each (default 5,000), every case held to
5 s. Without ``--seed`` both runs are the same every time (the mutator's seed 1, the sweeps
derandomised as in the suite); another seed explores other inputs.
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.fuzzing import fuzz  # noqa: E402
from tests.test_fuzz import _targets  # noqa: E402

#: The seeded hypothesis sweeps: indicators, workcell, the alignment core and the recorder.
SWEEPS = (
    "tests/test_physio.py::test_the_physiology_functions_raise_only_their_own_errors",
    "tests/test_physio.py::test_the_pipelines_nonlinear_hrv_quality_and_windows_raise_only_their_own_errors",
    "tests/test_ergonomics.py::test_the_ergonomics_functions_raise_only_their_own_errors",
    "tests/test_workcell.py::test_the_workcell_functions_raise_only_their_own_errors",
    "tests/test_core_sweep.py::test_the_core_functions_raise_only_their_own_errors",
    "tests/test_recorder_sweep.py::test_any_write_is_a_message_or_our_error_and_the_file_stays_whole",
    "tests/test_streams.py::test_the_live_windows_behind_a_stamp_guard_take_any_stamps",
)


def sweeps(n: int, seed: int | None = None) -> int:
    """The indicator sweeps with ``n`` cases each, every case held to 5 s (hypothesis' deadline), in
    a child process whose peak memory is printed; the exit code is pytest's. With ``seed``, the
    cases are hypothesis' draws from that seed instead of the suite's derandomised ones."""
    import os
    import subprocess

    env = {**os.environ, "HDTFUSION_SWEEP_EXAMPLES": str(n), "HDTFUSION_SWEEP_DEADLINE_MS": "5000"}
    extra = []
    if seed is not None:
        env["HDTFUSION_SWEEP_RANDOM"] = "1"
        extra = [f"--hypothesis-seed={seed}"]
    code = 0
    for test in SWEEPS:
        t0 = time.perf_counter()
        done = subprocess.run(
            [sys.executable, "-m", "pytest", "-q", "-n0", "-p", "no:warnings", *extra, test],
            cwd=ROOT, env=env, capture_output=True, text=True,
        )  # fmt: skip
        took = time.perf_counter() - t0
        peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
        tail = (done.stdout.strip().splitlines() or ["?"])[-1]
        print(f"{test.split('::')[1]}: {n:,} cases, {took:.0f} s, peak memory {peak:.0f} MiB: {tail}")
        code = code or done.returncode
    return code


def main(argv: list[str] | None = None) -> int:
    """Run the mutation fuzz of the parsers, or the sweeps (``--sweeps``)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("n", nargs="?", type=int, help="inputs per parser (20,000), or cases per sweep (5,000)")
    ap.add_argument("--sweeps", action="store_true", help="run the hypothesis sweeps instead of the parsers' fuzz")
    ap.add_argument("--seed", type=int, help="another seed: other inputs than the reproducible default run")
    args = ap.parse_args(argv)
    if args.sweeps:
        return sweeps(args.n or 5000, args.seed)
    n = args.n or 20000
    warnings.simplefilter("ignore")
    import logging

    logging.disable(logging.WARNING)  # the parsers log what they skip; here only the outcome counts
    targets = _targets(Path(tempfile.mkdtemp()))
    print(f"{'target':<16}{'inputs':>9}{'foreign':>9}{'slowest ms':>12}{'seconds':>9}")
    total = foreign = 0
    slowest = 0.0
    for name, (parse, seeds) in targets.items():
        t0 = time.perf_counter()
        rep = fuzz(parse, seeds, n=n, seed=1 if args.seed is None else args.seed, budget_s=600)
        total += rep.tried
        foreign += len(rep.foreign)
        slowest = max(slowest, rep.slowest_s)
        took = time.perf_counter() - t0
        print(f"{name:<16}{rep.tried:>9,}{len(rep.foreign):>9}{1e3 * rep.slowest_s:>12.1f}{took:>9.1f}")
        for text, _data, _tb in rep.foreign[:3]:
            print(f"    {text}")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"{'all':<16}{total:>9,}{foreign:>9}{1e3 * slowest:>12.1f}   peak memory {peak:.0f} MiB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
