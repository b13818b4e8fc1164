"""Make the paper-style figure set from nothing: run every figure config, then plot it.

    python scripts/make_figures.py [--out figures] [-j 2] [--format png|pdf]

Runs ``vibrosweep run`` on each config below (resuming if its result file is already there)
and ``vibrosweep plot`` on each result, as a user would from the shell, and prints a table:
config, grid points, models, run time, figures written. Measured on 2 cores: 52.5 s in all
from a fresh venv on a quiet machine (the rig map, 99 points of three models, is 23 s of it);
2 min 6 s under a load of 3-4. Needs matplotlib: ``pip install ".[plot]"``.

The set (configs under ``configs/``):

- ``figures/rig_map.toml``        enhancement map of the reference rig over amplitude ×
                                  frequency, with the linear resonance (full, shui2020, linear)
- ``figures/rig_pull_off.toml``   pull-off vs amplitude at 200/300/400 Hz with Shui et al.'s
                                  approximation and estimate; radius–force and time figures
- ``figures/high_frequency.toml`` the imposed-indentation model beside the full model
- ``figures/raw_trace.toml``      the oscillating contact radius under its period average
- ``preload_study.toml``          resonance curves of the preload study on the rig
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

import h5py

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = [ROOT / "configs" / "figures" / name for name in
           ("rig_map.toml", "rig_pull_off.toml", "high_frequency.toml", "raw_trace.toml")]
CONFIGS.append(ROOT / "configs" / "preload_study.toml")


def vibrosweep(*args: str) -> subprocess.CompletedProcess:
    """The CLI of the interpreter running this script."""
    code = "import sys; from vibrosweep.cli import main; sys.exit(main())"
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("figures"),
                        help="folder for the result files and figures [figures]")
    parser.add_argument("-j", "--jobs", type=int, default=2, help="worker processes [2]")
    parser.add_argument("--format", choices=("png", "pdf"), default="png")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    start = time.perf_counter()
    for config in CONFIGS:
        result = args.out / (config.stem + ".h5")
        t0 = time.perf_counter()
        run = vibrosweep("run", str(config), "-o", str(result), "-j", str(args.jobs), "-q")
        elapsed = time.perf_counter() - t0
        if run.returncode not in (0, 1):  # 1: some point failed numerically, still plotted
            print(f"{config}: run failed (exit {run.returncode}): {run.stderr.strip()}",
                  file=sys.stderr)
            return run.returncode
        plot = vibrosweep("plot", str(result), "-o", str(args.out), "--format", args.format,
                          "-q")
        if plot.returncode != 0:
            print(f"{result}: plot failed: {plot.stderr.strip()}", file=sys.stderr)
            return plot.returncode
        with h5py.File(result, "r") as file:
            points = file["status"].size
            models = str(file.attrs.get("models", "full"))
        figures = [Path(p).name for p in plot.stdout.split()]
        rows.append((config.relative_to(ROOT).as_posix(), points, models, elapsed, figures))
    print(f"{'config':34s} {'points':>6s} {'models':28s} {'run [s]':>8s}  figures")
    for name, points, models, elapsed, figures in rows:
        print(f"{name:34s} {points:6d} {models:28s} {elapsed:8.1f}  {', '.join(figures)}")
    print(f"total {time.perf_counter() - start:.1f} s; figures in {args.out}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
