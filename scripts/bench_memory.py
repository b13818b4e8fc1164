"""Memory and time of the parent process on 10^6-point grids (the one process that plans and
writes the file), as a user's command meets them.

    python scripts/bench_memory.py [--points 1000000] [--json PATH]

Three cases, each a `vibrosweep run` subprocess on the study parameters (docs/model.md §2):

1. ``shared``: a 1 × N grid at amplitude 0: one point computed, N − 1 copied from it (the
   frequency does not enter without vibration) — the copies are written as slabs;
2. ``dry-run``: ``--dry-run`` of a 1000 × (N/1000) grid: load, validate, plan;
3. ``resume 90 %``: a 10 × (N/10) grid whose file has 90 % of its points marked done (set
   with h5py on the file the run created): the time from the command's start until it starts
   computing (its "… to compute on …" line), then it is stopped with SIGINT.

Peak RSS is the process's VmHWM from /proc (Linux), read just before it ends; the run's own
workers are separate processes and not counted. Prints one table (case, points, wall s, peak
RSS MB, per point) and writes JSON.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-c", "import sys; from vibrosweep.cli import entry; entry()"]
STUDY = """[parameters]
units = "dimensionless"
k = 0.0774
zeta = 0.0317
v0 = 9.168e-4
alpha = 0.531
preload = -6.547
rate = -1.0

[protocol]
vibration_on = 5.0
unloading_start = 20.0

[grid]
amplitude = {amplitude}
frequency = {{ start = 1.0, stop = 100.0, num = {num} }}
"""


def peak_rss_mb(pid: int) -> float:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return float("nan")


def watched(command, until: str | None = None, timeout: float = 600.0):
    """Run ``command``; return (wall s, peak RSS MB, stderr). With ``until``: stop it with
    SIGINT once a stderr line contains that text (the wall time is up to that line). The
    peak is the process's VmHWM, sampled every 5 ms while it lives (it only grows)."""
    import threading
    start = time.perf_counter()
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    peak = [float("nan")]

    def sample():
        while proc.poll() is None:
            value = peak_rss_mb(proc.pid)
            if value == value:
                peak[0] = value
            time.sleep(0.005)
    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    lines, wall = [], None
    try:
        for line in proc.stderr:
            lines.append(line)
            if until and until in line:
                wall = time.perf_counter() - start
                peak[0] = max(peak[0], peak_rss_mb(proc.pid))
                proc.send_signal(signal.SIGINT)
                break
        proc.wait(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stderr.close()
        sampler.join()
    return (wall if wall is not None else time.perf_counter() - start), peak[0], "".join(lines)


def write_config(folder: Path, name: str, amplitude: str, num: int) -> Path:
    path = folder / f"{name}.toml"
    path.write_text(STUDY.format(amplitude=amplitude, num=num))
    return path


def mark_done(path: Path, fraction: float) -> int:
    """Mark the first ``fraction`` of the points of a new file done (status 1, a pull-off)."""
    import h5py
    with h5py.File(path, "r+") as f:
        status = f["status"][()]
        n = int(fraction * status.size)
        flat = status.reshape(-1)
        flat[:n] = 1
        f["status"][...] = flat.reshape(status.shape)
        pull = f["pull_off"][()].reshape(-1)
        pull[:n] = 10.0
        f["pull_off"][...] = pull.reshape(status.shape)
    return n


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=1_000_000)
    ap.add_argument("--json", type=Path, default=ROOT / "bench-cache" / "bench_memory.json")
    args = ap.parse_args(argv)
    n = args.points
    rows = []
    with tempfile.TemporaryDirectory(prefix="vibrosweep-memory-") as tmp:
        folder = Path(tmp)
        shared = write_config(folder, "shared", "0.0", n)
        wall, peak, err = watched([*CLI, "run", str(shared), "-o", str(folder / "shared.h5"),
                                   "-q"])
        rows.append(("1 x N at amplitude 0 (1 computed, N-1 copied)", n, wall, peak))
        dry = write_config(folder, "dry", "{ start = 0.0, stop = 10.0, num = 1000 }",
                           n // 1000)
        wall, peak, err = watched([*CLI, "run", str(dry), "--dry-run"])
        rows.append(("--dry-run of 1000 x N/1000", n, wall, peak))
        resume = write_config(folder, "resume", "{ start = 1.0, stop = 10.0, num = 10 }",
                              n // 10)
        out = folder / "resume.h5"
        watched([*CLI, "run", str(resume), "-o", str(out)], until="to compute")
        done = mark_done(out, 0.9)
        wall, peak, err = watched([*CLI, "run", str(resume), "-o", str(out)],
                                  until="to compute")
        assert f"{done} already done" in err, err
        rows.append(("resume of 10 x N/10, 90 % done: until computing starts", n, wall, peak))
    print(f"{'case':<55} | {'points':>8} | {'wall s':>7} | {'peak RSS MB':>11} | "
          f"{'B / point':>9}")
    print("-" * 56 + "+" + "-" * 10 + "+" + "-" * 9 + "+" + "-" * 13 + "+" + "-" * 10)
    for name, points, wall, peak in rows:
        print(f"{name:<55} | {points:>8} | {wall:>7.2f} | {peak:>11.0f} | "
              f"{peak * 2**20 / points:>9.0f}")
    load = os.getloadavg()[0]
    print(f"{time.strftime('%Y-%m-%d %H:%M')}, 1-min load {load:.2f} on {os.cpu_count()} CPUs; "
          "targets: peak <= 500 MB, shared <= 10 s, resume starts computing <= 5 s")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"rows": [dict(case=r[0], points=r[1], wall_s=r[2],
                                                   peak_rss_mb=r[3]) for r in rows],
                                     "load": load, "date": time.strftime("%Y-%m-%d %H:%M")},
                                    indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
