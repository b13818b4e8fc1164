"""The reference rig's speed targets, as a user meets them: one point, the shipped grid, start-up.

    python scripts/bench_rig.py [--repeats 5] [--grid-repeats 2]

Prints one table (what, tolerance, wall time, error vs reference):

- one point of ``configs/reference_rig.toml`` (100 µm, 300 Hz, 60 s dwell) through
  ``vibrosweep.solvers.solve`` at the default settings, with and without the error estimate
  (best and median of ``--repeats`` solves, the kernel compiled first). The reference is the
  same scene at rtol 1e-9 (cycle skipping; its own estimate is printed with it);
- the 21-point grid of that config through the CLI, ``vibrosweep run ... -j 2 -q`` as a
  subprocess, with and without the estimate (wall time of the whole command, best and median
  of ``--grid-repeats``). No error column there: 21 references at rtol 1e-9 would dominate
  the run, and its points are solved as the one-point row is;
- ``vibrosweep run --help``: the interpreter start and the CLI's imports.

The issue's targets: one point ≤ 0.1 s and the grid ≤ 5 s on 2 workers, defaults. This host
is shared: the same code has measured 2× apart within an hour at an equal load average, so
the load and the time of day are printed with the table.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "reference_rig.toml"
CLI = [sys.executable, "-c", "import sys; from vibrosweep.cli import main; sys.exit(main())"]


def point_rows(repeats: int) -> list[tuple]:
    from vibrosweep.config import load_config
    from vibrosweep.parameters import Vibration
    from vibrosweep.solvers import SolverOptions, solve
    from vibrosweep.sweep import compile_kernel

    cfg = load_config(CONFIG, ["grid.amplitude_um=[100.0]", "grid.frequency_Hz=[300.0]"])
    vib = Vibration(cfg.amplitudes[0], cfg.frequencies[0])
    compile_kernel()
    ref = solve(cfg.params, cfg.protocol, vib,
                SolverOptions(rtol=1e-9, atol=1e-12, error_estimate=True))
    rows = [("point, reference (rtol 1e-9)", 1e-9, ref.wall_time, None, ref.pull_off,
             f"estimate {ref.pull_off_error:.1e}")]
    for estimate in ("tail", True, False):  # the default, the second solve, none
        options = replace(cfg.solver, error_estimate=estimate)
        walls, result = [], None
        for _ in range(repeats):
            t = time.perf_counter()
            result = solve(cfg.params, cfg.protocol, vib, options)
            walls.append(time.perf_counter() - t)
        label = {"tail": "tail (default)", True: "second solve", False: "off"}[estimate]
        rows.append((f"point, {result.method}, estimate {label}",
                     options.rtol, min(walls), statistics.median(walls), result.pull_off,
                     f"err {(result.pull_off - ref.pull_off) / ref.pull_off:+.1e}"))
    return rows


def grid_rows(repeats: int) -> list[tuple]:
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "rig.h5"
        for estimate in ('"tail"', "true", "false"):
            walls = []
            for _ in range(repeats):
                t = time.perf_counter()
                done = subprocess.run([*CLI, "run", str(CONFIG), "-o", str(out), "-j", "2", "-q",
                                       "--overwrite", "--set", f"solver.error_estimate={estimate}"],
                                      capture_output=True, text=True)
                walls.append(time.perf_counter() - t)
                if done.returncode != 0:
                    raise SystemExit(f"vibrosweep run failed: {done.stderr.strip()}")
            label = {'"tail"': "tail (default)", "true": "second solve",
                     "false": "off"}[estimate]
            rows.append((f"21-point grid, -j 2, estimate {label}",
                         1e-6, min(walls), statistics.median(walls), None, "whole command"))
        walls = []
        for _ in range(repeats):
            t = time.perf_counter()
            subprocess.run([*CLI, "run", "--help"], capture_output=True, check=True)
            walls.append(time.perf_counter() - t)
        rows.append(("vibrosweep run --help", None, min(walls), statistics.median(walls), None,
                     "start-up and imports"))
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="solves per point row [5]")
    parser.add_argument("--grid-repeats", type=int, default=2, help="runs per grid row [2]")
    args = parser.parse_args()
    load0 = os.getloadavg()[0]
    started = time.strftime("%H:%M:%S")
    rows = point_rows(args.repeats) + grid_rows(args.grid_repeats)
    print(f"{'what':46s} | {'rtol':>6s} | {'best s':>7s} | {'median s':>8s} | "
          f"{'pull-off':>11s} | error vs reference")
    print("-" * 46 + "-+-" + "-+-".join("-" * n for n in (6, 7, 8, 11)) + "-+-" + "-" * 18)
    for what, rtol, best, median, pull_off, note in rows:
        print(f"{what:46s} | {'' if rtol is None else f'{rtol:.0e}':>6s} | {best:7.3f} | "
              f"{'' if median is None else f'{median:.3f}':>8s} | "
              f"{'' if pull_off is None else f'{pull_off:.7g}':>11s} | {note}")
    print(f"started {started}, 1-min load {load0:.2f} -> {os.getloadavg()[0]:.2f} on "
          f"{os.cpu_count()} CPUs; targets: point <= 0.1 s, grid <= 5 s (defaults, 2 workers)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
