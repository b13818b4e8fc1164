"""The one writing process: points per second it stores, fed a synthetic result stream.

    python scripts/bench_writer.py [--points 100000] [--json PATH]

The run's own path (`vibrosweep.runner.run_config` on a study config of ``--points`` points,
amplitude > 0 so nothing is copied) with the computation replaced by a stream of ready
outcomes in the chunks the runner asks for (the sweep's chunk size for that many points on
``--workers`` workers), so that what is timed is planning the tasks, storing each chunk and
the bookkeeping around it — what bounds a 10^6-point map on many workers. Prints a table
(chunk size, points, wall s, writer CPU s, CPU ms per point, points per second) and writes
JSON. The target (issue "fast and accurate, second round"): >= 10^4 points/s, <= 0.1 ms of
writer CPU per point.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def synthetic_outcome():
    from vibrosweep.models import PointOutcome
    from vibrosweep.output import variables_for
    from vibrosweep.status import Status
    values = {v.name: (1 if v.dtype.startswith("i") else 1.25) for v in variables_for(False)}
    values.update(status=int(Status.DETACHED), shared=0, ill_conditioned=0, method=3,
                  skipping_stopped=0)
    return PointOutcome(values, Status.DETACHED, "synthetic", "envelope")


def measure(points: int, workers: int, folder: Path, chunk: int | None) -> dict:
    import vibrosweep.runner as runner
    import vibrosweep.sweep as sweep
    from vibrosweep.config import config_from_dict
    n_freq = 1000
    cfg = config_from_dict({
        "parameters": {"units": "dimensionless", "k": 0.0774, "zeta": 0.0317, "v0": 9.168e-4,
                       "alpha": 0.531, "preload": -6.547, "rate": -1.0},
        "protocol": {"vibration_on": 5.0, "unloading_start": 20.0},
        "grid": {"amplitude": {"start": 1.0, "stop": 10.0, "num": points // n_freq},
                 "frequency": {"start": 1.0, "stop": 100.0, "num": n_freq}}})
    outcome = synthetic_outcome()
    sizes = []

    def stream(tasks, specs, options, history, study, jobs, needs_kernel, size):
        size = chunk or size or sweep.chunk_size(len(tasks), jobs)
        sizes.append(size)
        for chunk_tasks in sweep.iter_chunks(tasks, jobs, size):
            yield [(task, outcome) for task in chunk_tasks]

    original = sweep.iter_point_chunks
    sweep.iter_point_chunks = stream
    output = folder / f"writer-{chunk}.h5"
    try:
        cpu, wall = time.process_time(), time.perf_counter()
        summary = runner.run_config(cfg, output, jobs=workers)
        cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
    finally:
        sweep.iter_point_chunks = original
        output.unlink(missing_ok=True)
    assert summary.computed == points, summary
    return {"chunk": sizes[0], "points": points, "wall_s": wall, "cpu_s": cpu,
            "cpu_ms_per_point": cpu / points * 1e3, "points_per_s": points / wall}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=100_000)
    ap.add_argument("--workers", type=int, default=64,
                    help="workers the chunk size is chosen for [64]")
    ap.add_argument("--json", type=Path, default=ROOT / "bench-cache" / "bench_writer.json")
    args = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory(prefix="vibrosweep-writer-") as tmp:
        for chunk in (8, None):  # the former cap, then the sweep's own choice
            rows.append(measure(args.points, args.workers, Path(tmp), chunk))
    print(f"{'chunk':>5} | {'points':>7} | {'wall s':>7} | {'writer CPU s':>12} | "
          f"{'CPU ms/pt':>9} | {'points/s':>8}")
    print("-" * 6 + "+" + "-" * 9 + "+" + "-" * 9 + "+" + "-" * 14 + "+" + "-" * 11 + "+" + "-" * 9)
    for r in rows:
        print(f"{r['chunk']:>5} | {r['points']:>7} | {r['wall_s']:>7.2f} | {r['cpu_s']:>12.2f} | "
              f"{r['cpu_ms_per_point']:>9.3f} | {r['points_per_s']:>8.0f}")
    load = os.getloadavg()[0]
    print(f"{time.strftime('%Y-%m-%d %H:%M')}, 1-min load {load:.2f}; chunk size for "
          f"{args.workers} workers; target >= 10^4 points/s, <= 0.1 ms writer CPU per point")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"rows": rows, "load": load}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
