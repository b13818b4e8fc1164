"""Numerical stress sweep of the solvers: random scenes over the whole parameter space.

The larger version of ``tests/stress/test_numerical_stability.py``: each draw is a scene with
every dimensionless group drawn over the ranges of issue #6 (k̃ 0.01–1, ζ 0–0.3 with ζ = 0
included, α 0.15–0.95, ṽ0 1e-6–1, f̃ 0.1–300, X̃_b from 0 to past detachment at onset, r̃ −1e-4
to −3, preload −50 to just below the JKR pull-off 3/2), a short protocol bounded by ``t_end``,
and a method among auto / envelope / dopri5 (envelope only with vibration). Every result is
checked against the contract of a sweep point
(:func:`vibrosweep.stress_contract.violations`): a documented status, a
message, a finite pull-off exactly when detached, no infinity, the run back within its wall
limit; a detached cycle-skipping (envelope) result is also solved by brute force at rtol/100,
and a difference beyond 1e-3 that the point does not flag as ill-conditioned is a failure.
It runs in this process, one draw after another, and prints a table::

    python scripts/stress.py                  # 300 draws, seed 0
    python scripts/stress.py --draws 2000 --seed 7 --json

Exit code 1 when some draw broke the contract, else 0.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter

import numpy as np

from vibrosweep.solvers import SolverOptions, solve
from vibrosweep.status import Status
from vibrosweep.stress_contract import (ENVELOPE_AGREEMENT, compare_with_brute_force,
                                        draw_scene, scene_dict, violations, warm_up)


def run(draws: int, seed: int, max_wall: float) -> dict:
    rng = np.random.default_rng(seed)
    warm_up()
    records = []
    start = time.perf_counter()
    for n in range(draws):
        scene = draw_scene(rng)
        params, protocol, vibration, method, error_estimate = scene
        options = SolverOptions(method=method, max_wall_seconds=max_wall,
                                error_estimate=error_estimate)
        t0 = time.perf_counter()
        try:
            result = solve(params, protocol, vibration, options)
        except Exception as exc:  # a raise is a contract violation too
            elapsed = time.perf_counter() - t0
            records.append({"draw": n, "scene": scene_dict(*scene), "status": "exception",
                            "method": method, "elapsed": elapsed,
                            "violations": [f"raised {type(exc).__name__}: {exc}"]})
            continue
        elapsed = time.perf_counter() - t0
        bad = violations(result, protocol, options, elapsed, params)
        compared = None
        if result.status == Status.DETACHED and result.method == "envelope":
            compared = compare_with_brute_force(result, params, protocol, vibration, options)
            if compared is not None and compared > ENVELOPE_AGREEMENT:
                bad.append(f"envelope pull-off {compared:.2e} (relative) from brute force, "
                           "not flagged ill_conditioned")
        records.append({"draw": n, "scene": scene_dict(*scene), "status": result.status.label,
                        "method": result.method, "elapsed": elapsed,
                        "n_steps": result.n_steps, "n_stiff_steps": result.n_stiff_steps,
                        "n_fallbacks": result.n_fallbacks, "message": result.message,
                        "envelope_vs_dopri5": compared, "violations": bad})
    total = time.perf_counter() - start
    slowest = max(records, key=lambda r: r["elapsed"]) if records else None
    return {
        "draws": draws, "seed": seed, "max_wall_seconds": max_wall,
        "statuses": dict(Counter(r["status"] for r in records)),
        "methods": dict(Counter(r["method"].split("(")[0] for r in records)),
        "with_fallback": sum(1 for r in records if r.get("n_fallbacks", 0) > 0),
        "envelope_compared": [r["envelope_vs_dopri5"] for r in records
                              if r.get("envelope_vs_dopri5") is not None],
        "failures": [r for r in records if r["violations"]],
        "slowest": slowest, "total_wall": total,
    }


def print_table(summary: dict, out=None) -> None:
    out = out or sys.stdout
    rows = [("draws", str(summary["draws"])), ("seed", str(summary["seed"]))]
    for s in Status:
        if s != Status.PENDING:
            rows.append((f"status {s.label}", str(summary["statuses"].get(s.label, 0))))
    if "exception" in summary["statuses"]:
        rows.append(("raised an exception", str(summary["statuses"]["exception"])))
    rows.append(("methods used", ", ".join(f"{k} {v}" for k, v in
                                           sorted(summary["methods"].items()))))
    rows.append(("runs with a Rosenbrock fallback", str(summary["with_fallback"])))
    compared = summary["envelope_compared"]
    rows.append(("envelope vs dopri5 (detached)",
                 f"{len(compared)} compared, max relative difference "
                 f"{max(compared):.1e}" if compared else "none compared"))
    rows.append(("failures (contract violations)", str(len(summary["failures"]))))
    slow = summary["slowest"]
    if slow:
        s = slow["scene"]
        rows.append(("slowest point", f"{slow['elapsed']:.3f} s, {slow['status']} by "
                     f"{slow['method']}"))
        rows.append(("  its scene", ", ".join(
            f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in s.items())))
    rows.append(("total wall", f"{summary['total_wall']:.1f} s"))
    width = max(len(r[0]) for r in rows)
    print(f"| {'what':<{width}} | value", file=out)
    print(f"|{'-' * (width + 2)}|{'-' * 7}", file=out)
    for what, value in rows:
        print(f"| {what:<{width}} | {value}", file=out)
    for failure in summary["failures"][:20]:
        print(f"FAILURE draw {failure['draw']}: {'; '.join(failure['violations'])}\n"
              f"  scene {json.dumps(failure['scene'])}", file=out)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--draws", type=int, default=300, help="number of random scenes [300]")
    parser.add_argument("--seed", type=int, default=0, help="random seed [0]")
    parser.add_argument("--max-wall", type=float, default=5.0,
                        help="solver.max_wall_seconds of each run [5]")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    args = parser.parse_args(argv)
    summary = run(args.draws, args.seed, args.max_wall)
    if args.json:
        print(json.dumps(summary, default=str))
    else:
        print_table(summary)
    return 1 if summary["failures"] else 0


if __name__ == "__main__":
    sys.exit(main())
