"""Cost and quality of the pull-off error estimate (issue 13): error_estimate = true (the
second solve at rtol/10) vs "tail".

For each scene and rtol (atol = 1e-3 rtol), the cycle-skipping method ("envelope") is timed
without the estimate (one solve), and each estimate's own solves alone: the second solve at
rtol/10; the tail at rtol/10 from its checkpoint or corrected start node, to where the drop
record lets it stop, as ``solve`` makes it (plus the second solve where the
tail estimate falls back to full solves); refinement solves (issue 16) counted at the second
solve's cost. Ratio = estimate s / solve s, best of ``--repeat`` runs each (more, up to 20,
for runs of a few ms). Its quality is
estimated error / true error, the true error |P(rtol) − P_ref| against a brute-force
reference converged to 7 digits (dopri5 at rtol 1e-9, 1e-10, ... until two pull-offs agree to
5e-8 relative). Quality is not judged where the true error is below 1e-7 relative (the
reference's own accuracy): marked "ref".

Scenes: the four of scripts/bench_work_precision.py (their references from its cache,
bench-cache/work_precision_refs.json, computed there if missing), the short ζ = 1 scene of
docs/methods-envelope.md, and ``--random`` scenes drawn with ``--seed`` (cached references in
bench-cache/estimate_refs.json): k, ζ log-uniform in [0.03, 1], α in [0.3, 1], F̃_c0 in
[−10, −2], r̃ log-uniform in −[0.3, 5], t̃_on 5, t̃_u in [10, 30], X̃_b log-uniform in
[0.01, 8], f̃ log-uniform in [1.5, 6] × the contact resonance (where cycle skipping is what
"auto" picks); a draw that detaches at onset, or whose envelope run does not end in its tail,
is drawn again.

A second family (``--long N``, seed + 1) draws k in [0.03, 0.2] and r̃ in −[0.03, 0.3]
(log-uniform): runs of 10^3-10^5 periods, where cycle skipping pays.

Run:  .venv/bin/python scripts/bench_estimate.py [--rtols 1e-5,1e-6,1e-7] [--random 12]
          [--long 0] [--seed 13] [--scenes study,rig,...]
          [--json bench-cache/bench_estimate.json] [--repeat 3]
Prints one table (scene, rtol, solve s, estimate s and ratio, estimated and true error,
quality, full solves made for the estimate) per estimate method, then the worst ratio and
the quality range of each. The measured tables: docs/methods-envelope.md. ~5 min with
--long 12 (the references are cached).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "scripts"))

import bench_work_precision as bwp

from vibrosweep.parameters import DimensionlessParameters, Protocol, Vibration
from vibrosweep.solvers import (HistoryOptions, SolverOptions, contact_resonance, solve,
                                tail_drop_gap)
from vibrosweep.solvers.envelope import solve_envelope, tail_error_estimate
from vibrosweep.status import Status

REF_LADDER = (1e-9, 1e-10, 1e-11, 1e-12)
REF_AGREEMENT = 5e-8
REF_FLOOR = 1e-7
ZETA1 = ("zeta1-short", DimensionlessParameters(k=0.0774, zeta=1.0, v0=9.168e-4, alpha=1.0,
                                                  preload=-6.547, rate=-5.0),
         Protocol(5.0, 20.0), Vibration(0.01, 16.62))


def log(msg):
    print(msg, file=sys.stderr, flush=True)


def reference(p, pr, vb):
    last = None
    for rtol in REF_LADDER:
        r = solve(p, pr, vb, SolverOptions(method="dopri5", rtol=rtol, atol=rtol * 1e-3,
                                           error_estimate=False, max_wall_seconds=1800))
        if r.status != Status.DETACHED:
            return dict(status=r.status.label, pull_off=math.nan)
        if last is not None and abs(r.pull_off - last) <= REF_AGREEMENT * abs(r.pull_off):
            return dict(status="detached", pull_off=r.pull_off, rtol=rtol)
        last = r.pull_off
    return dict(status="not converged", pull_off=last, rtol=rtol)


def key(p, pr, vb):
    return json.dumps([p.k, p.zeta, p.v0, p.alpha, p.preload, p.rate, pr.vibration_on,
                       pr.unloading_start, vb.amplitude, vb.frequency])


def draw(rng, long=False):
    """One random scene; ``long``: slower unloading on softer springs (runs of ~10^3-10^5
    periods, where cycle skipping pays)."""
    lu = lambda a, b: float(np.exp(rng.uniform(np.log(a), np.log(b))))
    k, rate = (lu(0.03, 0.2), -lu(0.03, 0.3)) if long else (lu(0.03, 1.0), -lu(0.3, 5.0))
    p = DimensionlessParameters(k=k, zeta=lu(0.03, 1.0), v0=9.168e-4,
                                alpha=float(rng.uniform(0.3, 1.0)),
                                preload=float(rng.uniform(-10, -2)), rate=rate)
    pr = Protocol(5.0, float(rng.uniform(10, 30)))
    vb = Vibration(lu(0.01, 8.0), lu(1.5, 6.0) * contact_resonance(p))
    return p, pr, vb


def opts(rtol, estimate, how="second_solve"):
    if estimate and how == "tail":
        estimate = "tail"
    return SolverOptions(method="envelope", rtol=rtol, atol=rtol * 1e-3, error_estimate=estimate,
                         max_wall_seconds=1800)


def best(fn, repeat, least=0.3):
    """Best wall time of at least ``repeat`` calls (more, up to 20, while they total less
    than ``least`` seconds), and the last call's value."""
    walls, out = [], None
    while len(walls) < repeat or (sum(walls) < least and len(walls) < 20):
        t = time.perf_counter()
        out = fn()
        walls.append(time.perf_counter() - t)
    return min(walls), out


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--rtols", default="1e-5,1e-6,1e-7")
    ap.add_argument("--random", type=int, default=12)
    ap.add_argument("--seed", type=int, default=13)
    ap.add_argument("--long", type=int, default=0,
                    help="this many more random scenes of the long family (seed + 1)")
    ap.add_argument("--scenes", default="")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--ref-cache", default=str(REPO / "bench-cache" / "estimate_refs.json"))
    ap.add_argument("--json", default=str(REPO / "bench-cache" / "bench_estimate.json"))
    a = ap.parse_args(argv)
    rtols = [float(x) for x in a.rtols.split(",")]
    cache_path = Path(a.ref_cache)
    cache_path.parent.mkdir(parents=True, exist_ok=True)
    cache = json.loads(cache_path.read_text()) if cache_path.exists() else {}

    def ref_of(name, p, pr, vb):
        k = key(p, pr, vb)
        if k not in cache:
            log(f"[{name}] reference ...")
            t = time.perf_counter()
            cache[k] = reference(p, pr, vb)
            log(f"[{name}]   {cache[k]} ({time.perf_counter() - t:.1f} s)")
            cache_path.write_text(json.dumps(cache, indent=1))
        return cache[k]

    scenes = []
    for _, (name, p, pr, vb) in bwp.scene_definitions().items():
        scenes.append((name, p, pr, vb))
    scenes.append(ZETA1)
    rng = np.random.default_rng(a.seed)
    drawn = 0
    while drawn < a.random:
        p, pr, vb = draw(rng)
        r = solve(p, pr, vb, opts(1e-6, False))
        if r.status != Status.DETACHED or "fallback" in r.method:
            continue
        drawn += 1
        scenes.append((f"random-{drawn}", p, pr, vb))
    rng = np.random.default_rng(a.seed + 1)
    drawn = 0
    while drawn < a.long:
        p, pr, vb = draw(rng, long=True)
        r = solve(p, pr, vb, opts(1e-6, False))
        if r.status != Status.DETACHED or "fallback" in r.method:
            continue
        drawn += 1
        scenes.append((f"long-{drawn}", p, pr, vb))
    if a.scenes:
        keep = set(a.scenes.split(","))
        scenes = [s for s in scenes if s[0] in keep]
    # warm up
    for how in ("second_solve", "tail"):
        solve(*ZETA1[1:], opts(1e-6, True, how))
    rows = []
    for name, p, pr, vb in scenes:
        ref = ref_of(name, p, pr, vb)
        if ref["status"] != "detached":
            log(f"[{name}] no reference: {ref}")
            continue
        for rtol in rtols:
            # the cost of each estimate's own solves, timed alone (a difference of two noisy
            # wall times is not): the second solve at rtol/10, or the tail from its node
            w0, r0 = best(lambda: solve(p, pr, vb, opts(rtol, False)), a.repeat)
            w_second, _ = best(lambda: solve(p, pr, vb, opts(rtol / 10, False)), a.repeat)
            record = {}  # as solve() makes it: with the checkpoint and the drop record
            solve_envelope(p, pr, vb, opts(rtol, False), HistoryOptions(), tail_record=record,
                           drop_gap=tail_drop_gap(rtol))
            w_tail = (best(lambda: tail_error_estimate(p, pr, vb, opts(rtol, False), record,
                                                       math.inf), a.repeat)[0]
                      if record else math.nan)
            for how in ("second_solve", "tail"):
                r1 = solve(p, pr, vb, opts(rtol, True, how))
                fell_back = how == "tail" and (not record or "solved again" in r1.message)
                full = int(how == "second_solve" or fell_back) + r1.n_escalations
                # the estimate's cost: its own solves (the tail, plus the second solve where
                # it fell back; escalations counted at the second solve's cost)
                cost = ((0.0 if how == "second_solve" or not record else w_tail)
                        + full * w_second)
                est = r1.pull_off_error
                true = abs(r1.pull_off - ref["pull_off"])  # of the reported pull-off
                judged = true > REF_FLOOR * abs(ref["pull_off"])
                row = dict(scene=name, rtol=rtol, how=how, solve_s=w0, est_s=cost,
                           ratio=cost / w0, est=est, true=true,
                           quality=est / true if judged else math.nan,
                           rel_true=true / abs(ref["pull_off"]), full_solves=full,
                           skipped=r0.periods_skipped / max(r0.periods_skipped
                                                            + r0.periods_resolved, 1))
                rows.append(row)
                log(f"{name:16s} {rtol:.0e} {how:12s} solve {w0:.4f} est {cost:.4f} "
                    f"ratio {row['ratio']:.2f} est {est:.3g} true {true:.3g} "
                    f"q {row['quality']:.3g} full {full}")
    for how in ("second_solve", "tail"):
        print(f"\nerror_estimate_method = {how!r}")
        print(f"{'scene':16s} {'rtol':>6s} {'solve s':>8s} {'est. s':>8s} {'ratio':>6s} "
              f"{'est. err':>9s} {'true err':>9s} {'rel true':>9s} {'quality':>8s} {'full':>4s}")
        sel = [r for r in rows if r["how"] == how]
        for r in sel:
            q = "ref" if math.isnan(r["quality"]) else f"{r['quality']:.3g}"
            print(f"{r['scene']:16s} {r['rtol']:6.0e} {r['solve_s']:8.4f} {r['est_s']:8.4f} "
                  f"{r['ratio']:6.2f} {r['est']:9.3g} {r['true']:9.3g} {r['rel_true']:9.2g} "
                  f"{q:>8s} {r['full_solves']:4d}")
        qs = [r["quality"] for r in sel if not math.isnan(r["quality"])]
        print(f"worst ratio {max(r['ratio'] for r in sel):.2f}; quality "
              f"{min(qs):.3g} … {max(qs):.3g} over {len(qs)} judged rows; "
              f"rows beyond 0.5x: {sum(r['ratio'] > 0.5 for r in sel)} of {len(sel)}")
    Path(a.json).write_text(json.dumps(dict(rows=rows, scenes=[
        dict(name=n, params=p.__dict__, protocol=pr.__dict__, vibration=vb.__dict__)
        for n, p, pr, vb in scenes]), indent=1, default=float))


if __name__ == "__main__":
    main()
