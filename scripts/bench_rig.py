"""The reference rig's speed targets, as a user meets them: one point, the shipped grid, start-up.

    python scripts/bench_rig.py [--repeats 5] [--grid-repeats 2]

Prints one table (what, tolerance, wall time, error vs reference):

- one point of ``configs/reference_rig.toml`` (100 µm, 300 Hz, 60 s dwell) through
  ``vibrosweep.solvers.solve`` at the default settings, with and without the error estimate
  (best and median of ``--repeats`` solves, the kernel compiled first; with the best CPU
  time, ``time.process_time``, which a loaded host disturbs less). The reference is the
  same scene at rtol 1e-9 (cycle skipping; its own estimate is printed with it);
- the 21-point grid of that config through the CLI, ``vibrosweep run ... -j 2 -q`` as a
  subprocess, with and without the estimate (wall time of the whole command, best and median
  of ``--grid-repeats``). No error column there: 21 references at rtol 1e-9 would dominate
  the run, and its points are solved as the one-point row is;
- ``vibrosweep run --help``: the interpreter start and the CLI's imports;
- the study scene (X̃_b = 8, f̃ = 16.62, r̃ = −0.1) at the defaults, its estimate included;
- two fresh loky workers from the call to their first results (imports, numba's cache, one
  small point): what a run that goes to workers pays before its first point.

``--breakdown`` prints instead where one rig point's time goes, phase by phase.

Issue 13's targets: the rig point ≤ 20 ms with the tail estimate (≤ 12 ms without), the
study scene ≤ 30 ms, the 21-point grid ≤ 2 s with -j 2, start-up included. This host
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
        walls, cpus, result = [], [], None
        for _ in range(repeats):
            t, c = time.perf_counter(), time.process_time()
            result = solve(cfg.params, cfg.protocol, vib, options)
            walls.append(time.perf_counter() - t)
            cpus.append(time.process_time() - c)
        label = {"tail": "tail (default)", True: "second solve", False: "off"}[estimate]
        rows.append((f"point, {result.method}, estimate {label}",
                     options.rtol, min(walls), statistics.median(walls), result.pull_off,
                     f"err {(result.pull_off - ref.pull_off) / ref.pull_off:+.1e}, "
                     f"CPU best {1e3 * min(cpus):.1f} ms"))
    rows.append(study_row(repeats))
    return rows


def study_row(repeats: int) -> tuple:
    """The study scene of docs/model.md §2 (X̃_b = 8, f̃ = 16.62, r̃ = −0.1, t̃_on = 50, t̃_u =
    100) at the default settings, the tail estimate included."""
    from vibrosweep.parameters import DimensionlessParameters, Protocol, Vibration
    from vibrosweep.solvers import solve

    params = DimensionlessParameters(k=0.0774, zeta=0.0317, v0=9.168e-4, alpha=0.531,
                                     preload=-6.547, rate=-0.1)
    walls, cpus, result = [], [], None
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        result = solve(params, Protocol(50.0, 100.0), Vibration(8.0, 16.62))
        walls.append(time.perf_counter() - t)
        cpus.append(time.process_time() - c)
    return ("study scene (8, 16.62, r -0.1), defaults", 1e-6, min(walls),
            statistics.median(walls), result.pull_off,
            f"estimate {result.pull_off_error:.1e}, CPU best {1e3 * min(cpus):.1f} ms")


def _worker_start() -> float:
    """In a worker: import the sweep and load the kernel a cycle-skipping point uses."""
    t = time.perf_counter()
    from vibrosweep.parameters import DimensionlessParameters, Protocol, Vibration
    from vibrosweep.solvers import solve
    params = DimensionlessParameters(k=0.0774, zeta=0.0317, v0=9.168e-4, alpha=0.531,
                                     preload=-6.547, rate=-1.0)
    solve(params, Protocol(5.0, 20.0), Vibration(2.0, 16.62))
    return time.perf_counter() - t


def worker_rows(repeats: int) -> list[tuple]:
    """Two fresh loky workers, from the call to the first result of each (the interpreter, the
    imports, numba's cache of the functions one small point uses, the point itself)."""
    from joblib import Parallel, delayed
    from joblib.externals.loky import get_reusable_executor

    walls, inside = [], []
    for _ in range(repeats):
        get_reusable_executor().shutdown(wait=True, kill_workers=True)
        t = time.perf_counter()
        out = Parallel(n_jobs=2, backend="loky")(delayed(_worker_start)() for _ in range(2))
        walls.append(time.perf_counter() - t)
        inside.append(max(out))
    get_reusable_executor().shutdown(wait=True, kill_workers=True)
    return [("2 loky workers, start to first results", None, min(walls),
             statistics.median(walls), None, f"in-worker imports+point {min(inside):.2f} s")]


def breakdown(repeats: int) -> tuple[list[tuple], float]:
    """Where one rig point's time goes (the default settings, the tail estimate): the best of
    ``repeats`` solves, each phase timed with time.perf_counter around the cycle-skipping
    method's own steps (wrapped here, not changed). Returns (rows, total) with rows
    (phase, seconds, count)."""
    from vibrosweep import solvers as S
    from vibrosweep.config import load_config
    from vibrosweep.parameters import Vibration
    from vibrosweep.solvers import envelope as E
    from vibrosweep.sweep import compile_kernel

    cfg = load_config(CONFIG, ["grid.amplitude_um=[100.0]", "grid.frequency_Hz=[300.0]"])
    vib = Vibration(cfg.amplitudes[0], cfg.frequencies[0])
    compile_kernel()
    spent: dict = {}
    counts: dict = {}
    where = ["solve"]

    def add(phase, seconds):
        spent[phase] = spent.get(phase, 0.0) + seconds
        counts[phase] = counts.get(phase, 0) + 1

    run_cls = E._EnvelopeRun
    originals = {name: getattr(run_cls, name)
                 for name in ("resolve_to", "dwell_fixed_point", "macro_and_tail", "tail")}
    original_estimate = S.tail_error_estimate

    def resolve_to(self, t_stop):
        t = time.perf_counter()
        try:
            return originals["resolve_to"](self, t_stop)
        finally:
            if where[-1] == "solve":  # inside the macro-steps or the tail: counted there
                n = (t_stop - self.t_on) / self.T
                phase = ("onset" if n <= E.N_ONSET + 1e-9 else
                         "dwell, resolved periods" if t_stop < self.t_u - self.T else
                         "kink")
                add(phase, time.perf_counter() - t)

    def timed(name, phase):
        def call(self, *args):
            where.append(phase)
            t = time.perf_counter()
            try:
                return originals[name](self, *args)
            finally:
                where.pop()
                seconds = time.perf_counter() - t
                if phase == "macro-steps":  # the tail inside it is counted on its own
                    seconds -= spent.pop("_tail_inner", 0.0)
                elif phase == "tail":
                    spent["_tail_inner"] = spent.get("_tail_inner", 0.0) + seconds
                add(phase, seconds)
        return call

    def estimate(*args):
        t = time.perf_counter()
        try:
            return original_estimate(*args)
        finally:
            add("estimate (tail at rtol/10)", time.perf_counter() - t)

    best = None
    try:
        run_cls.resolve_to = resolve_to
        run_cls.dwell_fixed_point = timed("dwell_fixed_point", "dwell fixed point (Newton)")
        run_cls.macro_and_tail = timed("macro_and_tail", "macro-steps")
        run_cls.tail = timed("tail", "tail")
        S.tail_error_estimate = estimate
        for _ in range(repeats):
            spent.clear()
            counts.clear()
            t = time.perf_counter()
            solve_result = S.solve(cfg.params, cfg.protocol, vib, cfg.solver)
            total = time.perf_counter() - t
            if best is None or total < best[0]:
                best = (total, dict(spent), dict(counts), solve_result)
    finally:
        for name, fn in originals.items():
            setattr(run_cls, name, fn)
        S.tail_error_estimate = original_estimate
    total, spent, counts, result = best
    spent.pop("_tail_inner", None)
    order = ["onset", "dwell fixed point (Newton)", "dwell, resolved periods", "kink",
             "macro-steps", "tail", "estimate (tail at rtol/10)"]
    rows = [(phase, spent[phase], counts.get(phase, 0)) for phase in order if phase in spent]
    rows.append(("set-up and the rest", total - sum(spent.values()), 0))
    what = (f"total ({result.macro_steps} macro-steps, "
            f"{result.periods_resolved:.0f} periods resolved)")
    rows.append((what, total, 0))
    return rows, total


def grid_rows(repeats: int) -> list[tuple]:
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "rig.h5"
        for estimate in ('"tail"', "true", "false"):
            walls = []
            for _ in range(repeats):
                t = time.perf_counter()
                # cwd: not the tree's root, whose vibrosweep ``python -c`` would import first
                # (sys.path[0] = ''), whatever PYTHONPATH says
                done = subprocess.run([*CLI, "run", str(CONFIG), "-o", str(out), "-j", "2", "-q",
                                       "--overwrite", "--set", f"solver.error_estimate={estimate}"],
                                      capture_output=True, text=True, cwd=folder)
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
            subprocess.run([*CLI, "run", "--help"], capture_output=True, check=True, cwd=folder)
            walls.append(time.perf_counter() - t)
        rows.append(("vibrosweep run --help", None, min(walls), statistics.median(walls), None,
                     "start-up and imports"))
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="solves per point row [5]")
    parser.add_argument("--grid-repeats", type=int, default=2, help="runs per grid row [2]")
    parser.add_argument("--breakdown", action="store_true",
                        help="only the table of where one point's time goes (best of --repeats)")
    args = parser.parse_args()
    if args.breakdown:
        rows, total = breakdown(args.repeats)
        print(f"{'phase (rig point, defaults, tail estimate)':52s} | {'ms':>7s} | {'share':>6s}")
        print("-" * 52 + "-+-" + "-" * 7 + "-+-" + "-" * 6)
        for phase, seconds, _ in rows:
            print(f"{phase:52s} | {1e3 * seconds:7.2f} | {100 * seconds / total:5.1f}%")
        print(f"{time.strftime('%H:%M:%S')}, 1-min load {os.getloadavg()[0]:.2f}")
        return 0
    load0 = os.getloadavg()[0]
    started = time.strftime("%H:%M:%S")
    rows = point_rows(args.repeats) + grid_rows(args.grid_repeats) + worker_rows(2)
    print(f"{'what':46s} | {'rtol':>6s} | {'best s':>7s} | {'median s':>8s} | "
          f"{'pull-off':>11s} | error vs reference")
    print("-" * 46 + "-+-" + "-+-".join("-" * n for n in (6, 7, 8, 11)) + "-+-" + "-" * 18)
    for what, rtol, best, median, pull_off, note in rows:
        print(f"{what:46s} | {'' if rtol is None else f'{rtol:.0e}':>6s} | {best:7.3f} | "
              f"{'' if median is None else f'{median:.3f}':>8s} | "
              f"{'' if pull_off is None else f'{pull_off:.7g}':>11s} | {note}")
    print(f"started {started}, 1-min load {load0:.2f} -> {os.getloadavg()[0]:.2f} on "
          f"{os.cpu_count()} CPUs; targets (issue 13): point <= 20 ms with the tail estimate, "
          "<= 12 ms without; study scene <= 30 ms; grid <= 2 s (-j 2, start-up included)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
