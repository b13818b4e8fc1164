"""Scaling benchmark: one pull-off map on loky (1 and 2 workers) and on a Dask LocalCluster.

What it measures, on the study parameters (docs/model.md §2: k=0.0774 ζ=0.0317 ṽ0=9.168e-4 α=0.531
F̃_c0=-6.547) with fast unloading (r̃=-1, t̃_on=5, t̃_u=20; a run is tens to hundreds of ms),
over amplitude linspace(0.5, 10, N) × frequency linspace(8, 30, N), solver defaults
(method "auto", error_estimate on unless ``--no-error-estimate``):

  1. serial compute cost: a subsample (``--subsample``, default 200 points spread over the
     grid) solved one by one in this process: wall time and Σ PointResult.wall_time, so the
     per-point cost and the in-process overhead around ``solve``;
  2. ``iter_results`` over the full grid under ``execution_backend(ExecutionOptions("loky", j))``
     for j = 1 and ``--workers`` (2). NB: ``iter_results`` with jobs = 1 runs in this process
     (no worker), so the 1-worker row is the serial baseline; the j-worker row includes the
     start of the loky workers (the first loky use of this process) and their loading of the
     compiled kernel from numba's cache;
  3. the same under ``ExecutionOptions("dask", j)``: a LocalCluster of j single-threaded worker
     processes; wall time including the cluster's start-up, and excluding it (from the first
     submission: ``iter_results`` called with the client up);
  4. the store: ``vibrosweep run`` on a ``--cli-size``² (30 × 30) config with -j 2 as a
     subprocess, against the same map through the library only (also a subprocess), and the
     CLI once more in this process with ResultStore.write_points timed, so the write cost per
     point that the one writing process pays.

Columns of the table:
  wall s              from the call to the last result (dask "incl.": from before the cluster
                      is started; "excl.": from the first submission)
  start-up s          dask incl.: LocalCluster + Client start; loky j>1 and dask excl.: the
                      first result's latency minus the compute of the first chunk (worker
                      start, imports, numba cache load) — an estimate
  Σ compute s         Σ PointResult.wall_time of the run's points (measured in the workers)
  overhead / pt ms    (workers × wall − Σ compute) / points: worker time not spent in solve
  overhead %          that over the mean compute per point (the issue: below 5 % on the
                      default map)
  speed-up            wall(1 worker) / wall
Below the table, per run: the chunks ``iter_results`` made, the first result's latency, the CPU
time of this (the collecting) process per point, overall and after the first result (with
dask it includes the LocalCluster's scheduler, which runs here), and Σ compute relative to the
serial run (above 1: the workers were slowed, e.g. by sharing the cores). The extrapolation
to 1000 × 1000 points on 64 workers: per-point cost (serial wall / points) × 10^6 / 64, plus
the measured per-point overhead × 10^6 / 64 and the start-up; and, against it, the time the
one collecting and writing process needs: (its CPU per point + write_point's CPU per point)
× 10^6 (CPU, not wall: with 2 workers on 2 cores the writer is itself descheduled).
Results are checked bit for bit against the serial run (pull_off, pull_off_error, status,
n_steps). Before timing the script waits until the 1-minute load average is below
``--load-threshold`` (polling every 10 s, at most ``--load-wait`` s), then goes on and says so.
The package's source is hashed at start and end: a change under the run is reported.

Run:  /work/venv/bin/python scripts/bench_scale.py [--size 100] [--workers 2]
          [--no-error-estimate] [--subsample 200] [--cli-size 30] [--cli-repeats 1]
          [--skip serial,loky,dask] [--load-threshold 1.0] [--load-wait 600] [--json PATH]
(``--skip serial,loky,dask --cli-repeats 3``: the store timing alone, best of 3.)
Default JSON: bench-cache/bench_scale.json. Progress on stderr. Run time: about twice the
serial compute (serial, then loky and Dask at ~half of it each) plus ~3 min for the store: at
60–90 ms per point, 60 × 60 takes ~10–15 min and 100 × 100 ~25–35 min on a quiet 2-core
machine, much longer on a busy one (the load is printed; a busy machine ruins the speed-up).
``iter_results`` with jobs = 1 runs in the calling process: the 1-worker row has no worker.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from vibrosweep.parameters import DimensionlessParameters, Protocol
from vibrosweep.solvers import HistoryOptions, SolverOptions, solve
from vibrosweep.sweep import (ExecutionOptions, chunked, compile_kernel, execution_backend,
                              iter_results, plan_sweep)

ROOT = Path(__file__).resolve().parent.parent
PARAMS = dict(k=0.0774, zeta=0.0317, v0=9.168e-4, alpha=0.531, preload=-6.547, rate=-1.0)
PROTOCOL = dict(vibration_on=5.0, unloading_start=20.0)
AMPLITUDE = (0.5, 10.0)
FREQUENCY = (8.0, 30.0)
#: The issue's bar: per-task overhead below this fraction of compute on the default map.
OVERHEAD_BAR = 0.05
#: Extrapolation target.
TARGET_POINTS, TARGET_WORKERS = 1000 * 1000, 64
COMPARED = ("pull_off", "pull_off_error", "status", "n_steps")


def log(message: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {message}", file=sys.stderr, flush=True)


def load() -> float:
    return os.getloadavg()[0]


def wait_for_quiet(threshold: float, max_wait: float, poll: float = 10.0) -> dict:
    """Wait until the 1-minute load average is below ``threshold`` (at most ``max_wait`` s)."""
    start, first = time.monotonic(), load()
    while load() >= threshold and time.monotonic() - start < max_wait:
        log(f"load average {load():.2f} >= {threshold}: waiting "
            f"({time.monotonic() - start:.0f} of {max_wait:.0f} s)")
        time.sleep(poll)
    waited, now = time.monotonic() - start, load()
    quiet = now < threshold
    if not quiet:
        log(f"load average still {now:.2f} after {waited:.0f} s: going on (numbers below are "
            "taken on a busy machine)")
    return {"threshold": threshold, "load_at_start": first, "waited_s": waited,
            "load_when_timing_began": now, "quiet": quiet}


def source_files() -> dict:
    """{path: short sha256} of the package's Python files."""
    return {str(path.relative_to(ROOT)): hashlib.sha256(path.read_bytes()).hexdigest()[:12]
            for path in sorted((ROOT / "vibrosweep").rglob("*.py"))}


def source_hash() -> str:
    return hashlib.sha256(json.dumps(source_files(), sort_keys=True).encode()).hexdigest()[:16]


def git_state() -> dict:
    def git(*args):
        try:
            return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True,
                                  timeout=10).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return ""
    return {"commit": git("rev-parse", "HEAD"),
            "dirty": [line for line in git("status", "--porcelain").splitlines()
                      if line[3:].startswith("vibrosweep")]}


class Maps:
    """The compared outputs of one run as (N, N) arrays."""

    def __init__(self, n: int):
        self.arrays = {"pull_off": np.full((n, n), np.nan),
                       "pull_off_error": np.full((n, n), np.nan),
                       "status": np.zeros((n, n), np.int64),
                       "n_steps": np.zeros((n, n), np.int64)}
        self.filled = np.zeros((n, n), bool)

    def add(self, task, result) -> None:
        i, j = task.i, task.j
        self.arrays["pull_off"][i, j] = result.pull_off
        self.arrays["pull_off_error"][i, j] = result.pull_off_error
        self.arrays["status"][i, j] = int(result.status)
        self.arrays["n_steps"][i, j] = result.n_steps
        self.filled[i, j] = True

    def differences(self, other: "Maps") -> dict:
        """Number of differing points per output, bit for bit, where both runs have a value."""
        both = self.filled & other.filled
        out = {}
        for name in COMPARED:
            a, b = self.arrays[name][both], other.arrays[name][both]
            if a.dtype.kind == "f":
                a, b = a.view(np.int64), b.view(np.int64)
            out[name] = int((a != b).sum())
        out["points_compared"] = int(both.sum())
        a, b = self.arrays["pull_off"], other.arrays["pull_off"]
        differ = both & (a.view(np.int64) != b.view(np.int64))
        out["pull_off_differs_at"] = [(int(i), int(j), float(a[i, j]), float(b[i, j]))
                                      for i, j in zip(*np.nonzero(differ))][:20]
        return out


def scene(error_estimate: bool):
    params = DimensionlessParameters(**PARAMS)
    protocol = Protocol(**PROTOCOL)
    return params, protocol, SolverOptions(error_estimate=error_estimate), HistoryOptions()


def grid(n: int):
    return np.linspace(*AMPLITUDE, n), np.linspace(*FREQUENCY, n)


def run_subsample(tasks, count: int, n: int, error_estimate: bool) -> dict:
    """``count`` points spread over the grid, solved one by one in this process."""
    params, protocol, options, history = scene(error_estimate)
    picks = sorted(set(np.linspace(0, len(tasks) - 1, min(count, len(tasks))).round()
                       .astype(int).tolist()))
    maps, compute, load0, hash0 = Maps(n), 0.0, load(), source_hash()
    t0 = time.perf_counter()
    for index in picks:
        task = tasks[index]
        result = solve(params, protocol, task.vibration, options, history)
        compute += result.wall_time
        maps.add(task, result)
    wall = time.perf_counter() - t0
    return {"points": len(picks), "wall_s": wall, "compute_s": compute,
            "per_point_ms": 1e3 * wall / len(picks),
            "overhead_per_point_ms": 1e3 * (wall - compute) / len(picks),
            "load": [load0, load()], "source_hash": [hash0, source_hash()], "maps": maps}


def run_map(label: str, backend: str, jobs: int, tasks, n: int, error_estimate: bool) -> dict:
    """The full grid through ``iter_results`` under ``execution_backend``."""
    params, protocol, options, history = scene(error_estimate)
    maps, compute, count, load0 = Maps(n), 0.0, 0, load()
    first, hash0 = None, source_hash()
    cpu0 = time.process_time()
    t0 = time.perf_counter()
    with execution_backend(ExecutionOptions(backend, jobs)) as n_jobs:
        t_up = time.perf_counter()
        chunks = chunked(tasks, n_jobs)
        first_chunk = len(chunks[0])
        first_compute = 0.0
        for task, result in iter_results(tasks, params, protocol, options, history, jobs=n_jobs):
            if first is None:
                first, cpu_first = time.perf_counter(), time.process_time()
            if count < first_chunk:
                first_compute += result.wall_time
            count += 1
            compute += result.wall_time
            maps.add(task, result)
        t_end = time.perf_counter()
    t_closed = time.perf_counter()
    cpu_last = time.process_time()
    cpu = cpu_last - cpu0
    steady = count - first_chunk  # results that arrived after the first one's chunk
    if count != len(tasks):
        raise RuntimeError(f"{label}: {count} results for {len(tasks)} tasks")
    out = {"label": label, "backend": backend, "workers": n_jobs, "points": count,
           "chunks": len(chunks), "chunk_size": first_chunk,
           "wall_incl_s": t_end - t0, "wall_excl_s": t_end - t_up,
           "cluster_startup_s": t_up - t0, "teardown_s": t_closed - t_end,
           "first_result_latency_s": first - t_up,
           "first_result_minus_chunk_compute_s": (first - t_up) - first_compute,
           "compute_s": compute, "parent_cpu_s": cpu,
           "parent_cpu_per_point_ms": 1e3 * cpu / count,
           "parent_cpu_steady_per_point_ms": (1e3 * (cpu_last - cpu_first) / steady
                                              if steady > 0 else math.nan),
           "load": [load0, load()], "source_hash": [hash0, source_hash()], "maps": maps}
    log(f"{label}: {count} points in {t_end - t0:.1f} s (start-up {t_up - t0:.1f} s), "
        f"Σ compute {compute:.1f} s, load {load():.2f}")
    return out


def row(name: str, workers: int, points: int, wall: float, startup: float, compute: float,
        base_wall: float | None) -> dict:
    overhead = (workers * wall - compute) / points
    return {"backend": name, "workers": workers, "points": points, "wall_s": wall,
            "startup_s": startup, "compute_s": compute, "overhead_per_point_ms": 1e3 * overhead,
            "overhead_pct": 100 * overhead / (compute / points),
            "speedup": (base_wall / wall) if base_wall else None}


def print_table(rows) -> None:
    header = ("backend", "workers", "points", "wall s", "start-up s", "Σ compute s",
              "overhead/pt ms", "overhead %", "speed-up")
    lines = [header]
    for r in rows:
        lines.append((r["backend"], str(r["workers"]), str(r["points"]), f"{r['wall_s']:.1f}",
                      f"{r['startup_s']:.2f}", f"{r['compute_s']:.1f}",
                      f"{r['overhead_per_point_ms']:.2f}", f"{r['overhead_pct']:.1f}",
                      "" if r["speedup"] is None else f"{r['speedup']:.2f}"))
    widths = [max(len(line[k]) for line in lines) for k in range(len(header))]
    for number, line in enumerate(lines):
        print(" | ".join(cell.ljust(w) if k == 0 else cell.rjust(w)
                         for k, (cell, w) in enumerate(zip(line, widths))))
        if number == 0:
            print("-+-".join("-" * w for w in widths))


# ------------------------------------------------------------------ the store via the CLI
CONFIG = """# written by scripts/bench_scale.py
[parameters]
units = "dimensionless"
k = {k!r}
zeta = {zeta!r}
v0 = {v0!r}
alpha = {alpha!r}
preload = {preload!r}
rate = {rate!r}

[protocol]
vibration_on = {vibration_on!r}
unloading_start = {unloading_start!r}

[grid]
amplitude = {{ start = {a0!r}, stop = {a1!r}, num = {n} }}
frequency = {{ start = {f0!r}, stop = {f1!r}, num = {n} }}

[solver]
error_estimate = {estimate}
"""

LIBRARY_ONLY = """
import sys
from vibrosweep.config import load_config
from vibrosweep.sweep import ExecutionOptions, execution_backend, iter_results, plan_sweep
cfg = load_config(sys.argv[1])
plan = plan_sweep(cfg.amplitudes, cfg.frequencies)
with execution_backend(ExecutionOptions("loky", int(sys.argv[2]))) as n_jobs:
    for _ in iter_results(plan.tasks, cfg.params, cfg.protocol, cfg.solver, cfg.output,
                          jobs=n_jobs):
        pass
"""


def timed(command) -> float:
    t0 = time.perf_counter()
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise RuntimeError(f"{command[:3]} exited with {done.returncode}: {done.stderr[-2000:]}")
    return wall


def measure_store(n: int, jobs: int, error_estimate: bool, repeats: int = 1) -> dict:
    """CLI (with the HDF5 store) against library-only, on an n × n map with ``jobs`` workers."""
    from vibrosweep import cli, store

    vibrosweep = Path(sys.executable).with_name("vibrosweep")
    with tempfile.TemporaryDirectory(prefix="bench_scale_") as tmp:
        cfg = Path(tmp) / "scale.toml"
        cfg.write_text(CONFIG.format(**PARAMS, **PROTOCOL, a0=AMPLITUDE[0], a1=AMPLITUDE[1],
                                     f0=FREQUENCY[0], f1=FREQUENCY[1], n=n,
                                     estimate="true" if error_estimate else "false"))
        out = Path(tmp) / "scale.h5"
        args = ["run", str(cfg), "-o", str(out), "-j", str(jobs), "-q", "--overwrite",
                "--fail-on", "never", "--backend", "loky"]
        loads = [load()]
        lib_walls, cli_walls = [], []
        for _ in range(repeats):  # alternating, the best of each
            lib_walls.append(timed([sys.executable, "-c", LIBRARY_ONLY, str(cfg), str(jobs)]))
            log(f"store: library-only {n}x{n} subprocess {lib_walls[-1]:.1f} s")
            cli_walls.append(timed([str(vibrosweep), *args]))
            log(f"store: vibrosweep run {n}x{n} subprocess {cli_walls[-1]:.1f} s")
            loads.append(load())
        lib_wall, cli_wall = min(lib_walls), min(cli_walls)

        # in this process, with the store's writes timed
        spent = {"write_point_s": 0.0, "write_point_cpu_s": 0.0, "writes": 0, "open_s": 0.0}
        # the CLI stores each chunk with one write_points call: time it, count its points
        write_points, open_ = store.ResultStore.write_points, store.ResultStore.open.__func__

        def timed_write(self, points, *a, **kw):
            t, c = time.perf_counter(), time.thread_time()
            try:
                return write_points(self, points, *a, **kw)
            finally:
                spent["write_point_s"] += time.perf_counter() - t
                spent["write_point_cpu_s"] += time.thread_time() - c
                spent["writes"] += len(points)

        def timed_open(cls, *a, **kw):
            t = time.perf_counter()
            try:
                return open_(cls, *a, **kw)
            finally:
                spent["open_s"] += time.perf_counter() - t

        store.ResultStore.write_points = timed_write
        store.ResultStore.open = classmethod(timed_open)
        try:
            cpu0, t0 = time.process_time(), time.perf_counter()
            cli.main.main(args=args, standalone_mode=False)
            in_wall, in_cpu = time.perf_counter() - t0, time.process_time() - cpu0
        finally:
            store.ResultStore.write_points = write_points
            store.ResultStore.open = classmethod(open_)
        loads.append(load())
        size = out.stat().st_size
    points = n * n
    result = {"size": n, "points": points, "workers": jobs,
              "library_subprocess_wall_s": lib_wall, "cli_subprocess_wall_s": cli_wall,
              "library_subprocess_walls_s": lib_walls, "cli_subprocess_walls_s": cli_walls,
              "cli_minus_library_per_point_ms": 1e3 * (cli_wall - lib_wall) / points,
              "cli_in_process_wall_s": in_wall, "cli_in_process_parent_cpu_s": in_cpu,
              "write_point_total_s": spent["write_point_s"], "writes": spent["writes"],
              "write_point_per_point_ms": 1e3 * spent["write_point_s"] / max(1, spent["writes"]),
              "write_point_cpu_per_point_ms": (1e3 * spent["write_point_cpu_s"]
                                               / max(1, spent["writes"])),
              "store_open_s": spent["open_s"], "output_bytes": size, "load": loads}
    log(f"store: write_point {result['write_point_per_point_ms']:.2f} ms per point "
        f"({result['write_point_cpu_per_point_ms']:.2f} ms CPU) "
        f"({spent['writes']} writes), CLI − library {result['cli_minus_library_per_point_ms']:.2f}"
        " ms per point")
    return result


# ------------------------------------------------------------------ extrapolation
def extrapolate(per_point_s: float, overhead_s: float, startup_s: float,
                parent_per_point_s: float, write_per_point_s: float | None) -> dict:
    """Wall time of TARGET_POINTS on TARGET_WORKERS, from the measured per-point numbers."""
    compute = per_point_s * TARGET_POINTS / TARGET_WORKERS
    overhead = overhead_s * TARGET_POINTS / TARGET_WORKERS
    workers_bound = compute + overhead + startup_s
    writer = ((parent_per_point_s + (write_per_point_s or 0.0)) * TARGET_POINTS)
    arrival = (per_point_s + overhead_s) / TARGET_WORKERS
    return {"points": TARGET_POINTS, "workers": TARGET_WORKERS,
            "per_point_s": per_point_s, "overhead_per_point_s": overhead_s,
            "startup_s": startup_s, "compute_s": compute, "overhead_s": overhead,
            "workers_bound_s": workers_bound,
            "parent_per_point_s": parent_per_point_s, "write_per_point_s": write_per_point_s,
            "result_arrival_interval_s": arrival, "writer_bound_s": writer,
            "estimate_s": max(workers_bound, writer + startup_s),
            "writer_limits": writer > compute + overhead}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", type=int, default=100, help="N of the N × N map [100]")
    ap.add_argument("--workers", type=int, default=2, help="workers of the parallel runs [2]")
    ap.add_argument("--no-error-estimate", action="store_true",
                    help="solver.error_estimate = false (one solve per point)")
    ap.add_argument("--subsample", type=int, default=200,
                    help="points of the serial in-process subsample [200]")
    ap.add_argument("--cli-size", type=int, default=30,
                    help="N of the N × N map for the store (CLI) timing; 0 skips it [30]")
    ap.add_argument("--cli-repeats", type=int, default=1,
                    help="subprocess pairs (library only, CLI) of the store timing, best of each")
    ap.add_argument("--skip", default="",
                    help="comma-separated runs to skip: serial, loky, dask")
    ap.add_argument("--load-threshold", type=float, default=1.0)
    ap.add_argument("--load-wait", type=float, default=600.0,
                    help="longest wait for a quiet machine before timing, s [600]")
    ap.add_argument("--json", type=Path, default=ROOT / "bench-cache" / "bench_scale.json")
    args = ap.parse_args(argv)
    skip = {s for s in args.skip.split(",") if s}
    estimate = not args.no_error_estimate
    n, jobs = args.size, args.workers

    amplitudes, frequencies = grid(n)
    tasks = plan_sweep(amplitudes, frequencies).tasks
    meta = {"size": n, "points": len(tasks), "workers": jobs, "error_estimate": estimate,
            "params": PARAMS, "protocol": PROTOCOL, "amplitude": AMPLITUDE,
            "frequency": FREQUENCY, "cpu_count": os.cpu_count(),
            "python": platform.python_version(), "machine": platform.machine(),
            "git": git_state(), "source_hash_start": source_hash()}
    files_start = source_files()
    try:
        import dask, distributed, joblib, numba
        meta["versions"] = {"dask": dask.__version__, "distributed": distributed.__version__,
                            "joblib": joblib.__version__, "numba": numba.__version__}
    except ImportError:
        pass

    t = time.perf_counter()
    compile_kernel()
    meta["parent_compile_s"] = time.perf_counter() - t
    log(f"kernel compiled/loaded in {meta['parent_compile_s']:.1f} s; {len(tasks)} points, "
        f"error_estimate={estimate}")
    meta["load_wait"] = wait_for_quiet(args.load_threshold, args.load_wait)
    t_start = time.perf_counter()

    sub = run_subsample(tasks, args.subsample, n, estimate)
    log(f"subsample: {sub['points']} points, {sub['per_point_ms']:.1f} ms per point")
    runs = {}
    if "serial" not in skip:
        runs["loky1"] = run_map("loky, 1 (in-process)", "loky", 1, tasks, n, estimate)
    if "loky" not in skip:
        runs["loky"] = run_map(f"loky, {jobs}", "loky", jobs, tasks, n, estimate)
    if "dask" not in skip:
        runs["dask"] = run_map(f"dask, {jobs}", "dask", jobs, tasks, n, estimate)
    store = (measure_store(args.cli_size, jobs, estimate, args.cli_repeats)
             if args.cli_size > 0 else None)
    total = time.perf_counter() - t_start

    base = runs.get("loky1")
    base_wall = base["wall_incl_s"] if base else None
    rows = []
    if base:
        rows.append(row("loky (in-process)", 1, base["points"], base["wall_incl_s"], 0.0,
                        base["compute_s"], base_wall))
    if "loky" in runs:
        r = runs["loky"]
        rows.append(row("loky", r["workers"], r["points"], r["wall_incl_s"],
                        r["first_result_minus_chunk_compute_s"], r["compute_s"], base_wall))
    if "dask" in runs:
        r = runs["dask"]
        rows.append(row("dask LocalCluster incl. start-up", r["workers"], r["points"],
                        r["wall_incl_s"], r["cluster_startup_s"], r["compute_s"], base_wall))
        rows.append(row("dask LocalCluster excl. start-up", r["workers"], r["points"],
                        r["wall_excl_s"], r["first_result_minus_chunk_compute_s"],
                        r["compute_s"], base_wall))

    # identical results?
    reference = base["maps"] if base else None
    identity = {}
    if reference is not None:
        identity["subsample"] = reference.differences(sub["maps"])
        for key in ("loky", "dask"):
            if key in runs:
                identity[key] = reference.differences(runs[key]["maps"])
    elif "loky" in runs and "dask" in runs:
        identity["dask_vs_loky"] = runs["loky"]["maps"].differences(runs["dask"]["maps"])
    for d in identity.values():
        d["differing"] = {k: v for k, v in d.items() if k in COMPARED and v}
    identical = not any(d["differing"] for d in identity.values())
    hashes = {r["source_hash"][0] for r in (sub, *runs.values())} | {
        r["source_hash"][1] for r in (sub, *runs.values())}

    # per-point cost and extrapolation: compute and overhead from the Dask run without its
    # start-up (the scheduler of a real cluster runs elsewhere), the collecting process's cost
    # from the loky run (its CPU per point has no in-process scheduler in it)
    per_point = (base["wall_incl_s"] / base["points"]) if base else sub["wall_s"] / sub["points"]
    par = runs.get("dask") or runs.get("loky")
    collector = runs.get("loky") or par
    extra = None
    if par is not None:
        overhead = max(0.0, (par["workers"] * par["wall_excl_s"] - par["compute_s"])
                       / par["points"])
        extra = extrapolate(per_point, overhead, par["cluster_startup_s"]
                            + par["first_result_minus_chunk_compute_s"],
                            collector["parent_cpu_steady_per_point_ms"] / 1e3,
                            store["write_point_cpu_per_point_ms"] / 1e3 if store else None)
        extra["from"] = par["label"]
        extra["collector_from"] = collector["label"]

    meta["source_hash_end"] = source_hash()
    meta["source_changed_during_run"] = meta["source_hash_end"] != meta["source_hash_start"]
    files_end = source_files()
    meta["source_files_changed"] = sorted(f for f in files_start.keys() | files_end.keys()
                                          if files_start.get(f) != files_end.get(f))
    meta["total_benchmark_s"] = total

    # ---------------------------------------------------------------- report
    busy = "" if meta["load_wait"]["quiet"] else " (machine busy: see load)"
    print(f"\n{n} x {n} map ({len(tasks)} points), error_estimate={estimate}, "
          f"{os.cpu_count()} CPUs, load average {meta['load_wait']['load_when_timing_began']:.2f}"
          f" when timing began{busy}; benchmark {total / 60:.1f} min")
    print(f"serial subsample: {sub['points']} points in {sub['wall_s']:.2f} s = "
          f"{sub['per_point_ms']:.1f} ms per point (Σ compute {sub['compute_s']:.2f} s, "
          f"{sub['overhead_per_point_ms']:.3f} ms per point around solve)")
    if base:
        print(f"serial full grid: {1e3 * per_point:.1f} ms per point (wall / points)")
    print()
    print_table(rows)
    print()
    for key, r in runs.items():
        print(f"{r['label']}: {r['chunks']} chunks of {r['chunk_size']}, first result after "
              f"{r['first_result_latency_s']:.2f} s, parent CPU {r['parent_cpu_per_point_ms']:.2f}"
              f" ms per point ({r['parent_cpu_steady_per_point_ms']:.2f} after the first "
              f"result), teardown {r['teardown_s']:.2f} s, Σ compute "
              + (f"{r['compute_s'] / base['compute_s']:.2f} × the serial run's" if base else
                 f"{r['compute_s']:.1f} s")
              + f", load {r['load'][0]:.2f} → {r['load'][1]:.2f}")
    worst = max((r["overhead_pct"] for r in rows if r["workers"] > 1
                 and "incl." not in r["backend"]), default=None)
    if worst is not None:
        print(f"per-task overhead (parallel rows, start-up of a cluster excluded): worst "
              f"{worst:.1f} % of compute: {'below' if worst < 100 * OVERHEAD_BAR else 'ABOVE'}"
              f" the {100 * OVERHEAD_BAR:.0f} % bar")
    if identity:
        print("results bit-identical to the serial run: " + ("yes" if identical else "NO")
              + " (" + "; ".join(
                  f"{k}: {d['points_compared']} points, "
                  + (", ".join(f"{v} differ in {name}" for name, v in d["differing"].items())
                     if d["differing"] else "all equal")
                  for k, d in identity.items()) + ")")
        for k, d in identity.items():
            for i, j, a, b in d["pull_off_differs_at"][:5]:
                print(f"  {k}: point ({i}, {j}) A={amplitudes[i]:.6g} f={frequencies[j]:.6g}: "
                      f"pull_off {a!r} (serial) vs {b!r}")
        if not identical and len(hashes) > 1:
            print("  the package's source changed between these runs (workers started later "
                  "import the new code): the differences may come from that; run again")
    if store:
        print(f"store ({store['size']} x {store['size']}, -j {store['workers']}, best of "
              f"{len(store['cli_subprocess_walls_s'])}): vibrosweep run "
              f"{store['cli_subprocess_wall_s']:.1f} s vs library only "
              f"{store['library_subprocess_wall_s']:.1f} s = "
              f"{store['cli_minus_library_per_point_ms']:+.2f} ms per point; write_point "
              f"{store['write_point_per_point_ms']:.2f} ms wall, "
              f"{store['write_point_cpu_per_point_ms']:.2f} ms CPU per point in the writing process "
              f"(file open {store['store_open_s']:.2f} s, {store['output_bytes'] / 1e3:.0f} kB)")
    if extra:
        print(f"extrapolation to {TARGET_POINTS:.0e} points on {TARGET_WORKERS} workers (from "
              f"{extra['from']}): {1e3 * per_point:.1f} ms × 1e6 / 64 = "
              f"{extra['compute_s'] / 60:.1f} min compute + {extra['overhead_s']:.0f} s "
              f"overhead + {extra['startup_s']:.0f} s start-up = "
              f"{extra['workers_bound_s'] / 60:.1f} min; the writing process needs "
              f"{extra['writer_bound_s'] / 60:.1f} min ({1e3 * extra['parent_per_point_s']:.2f}"
              f" ms collect [{extra['collector_from']}] + "
              f"{1e3 * (extra['write_per_point_s'] or 0):.2f} ms write CPU per point, "
              f"one result every {1e3 * extra['result_arrival_interval_s']:.2f} ms) → "
              f"≈ {extra['estimate_s'] / 60:.0f} min"
              + (" (writer-bound)" if extra["writer_limits"] else ""))
    if meta["source_changed_during_run"]:
        print("WARNING: the package's source changed during the run "
              f"({meta['source_hash_start']} → {meta['source_hash_end']}): "
              + ", ".join(meta["source_files_changed"]))
    if meta["git"]["dirty"]:
        print("package files modified against the commit: " + ", ".join(
            line[3:] for line in meta["git"]["dirty"]))
    sys.stdout.flush()

    for r in runs.values():
        r.pop("maps")
    sub.pop("maps")
    report = {"meta": meta, "subsample": sub, "runs": runs, "rows": rows,
              "identity": identity, "identical": identical, "store": store,
              "extrapolation": extra, "serial_per_point_s": per_point}
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(report, indent=1, default=float))
    log(f"wrote {args.json}")
    return 0 if identical else 1


if __name__ == "__main__":
    sys.exit(main())
