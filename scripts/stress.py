"""Numerical stress sweep of the solvers: random scenes over the whole parameter space.

The larger version of ``tests/stress/test_numerical_stability.py``: each draw is a scene with
every dimensionless group drawn over the ranges of issue #6 (k̃ 0.01–1, ζ 0–0.3 with ζ = 0
included, α 0.15–0.95, ṽ0 1e-6–1, f̃ 0.1–300, X̃_b from 0 to past detachment at onset, r̃ −1e-4
to −3, preload −50 to just below the JKR pull-off 3/2), a short protocol bounded by ``t_end``,
and a method among auto / envelope / dopri5 (envelope only with vibration). Every result is
checked against the contract of a sweep point (:func:`violations`): a documented status, a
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
import math
import sys
import time
from collections import Counter
from dataclasses import asdict, fields

import numpy as np

from vibrosweep.output import point_values
from vibrosweep.parameters import DimensionlessParameters, Protocol, Vibration, default_end_time
from vibrosweep.physics import initial_state
from vibrosweep.solvers import PointResult, SolverOptions, solve
from vibrosweep.status import Status

METHODS = ("auto", "envelope", "dopri5")
#: Accepted steps one draw may take by the time-limit design (~1e5 steps ≈ 0.3 s): t_end is cut
#: so that a brute-force run at ~(1.6 f̃ + 25) steps per unit time stays near it.
STEP_DESIGN = 1e5
#: Slack over ``max_wall_seconds`` a point may take: the limit (one deadline for all of a
#: point's solves) is checked between kernel calls of 50 000 steps and between macro-steps.
WALL_SLACK = 2.0


def draw_scene(rng: np.random.Generator):
    """(params, protocol, vibration, method, error_estimate) of one random draw."""
    k = 10 ** rng.uniform(-2, 0)
    zeta = 0.0 if rng.random() < 0.15 else rng.uniform(0.0, 0.3)
    alpha = rng.uniform(0.15, 0.95)
    v0 = 10 ** rng.uniform(-6, 0)
    frequency = 10 ** rng.uniform(-1, math.log10(300))
    rate = -(10 ** rng.uniform(-4, math.log10(3)))
    preload = 1.49 if rng.random() < 0.08 else rng.uniform(-50.0, 1.49)
    params = DimensionlessParameters(k=k, zeta=zeta, v0=v0, alpha=alpha, preload=preload,
                                     rate=rate)
    indentation0 = initial_state(params).indentation
    amplitude = 0.0 if rng.random() < 0.12 else rng.uniform(0, 2.5 * (abs(indentation0) + 2))
    vibration_on = rng.uniform(0, 2)
    unloading_start = vibration_on + rng.uniform(0, 5)
    protocol = Protocol(vibration_on, unloading_start,
                        bounded_end(params, unloading_start, frequency))
    method = str(rng.choice(METHODS if amplitude > 0 else ("auto", "dopri5")))
    return params, protocol, Vibration(amplitude, frequency), method, bool(rng.random() < 0.2)


def bounded_end(params: DimensionlessParameters, unloading_start: float,
                frequency: float) -> float:
    """t_end: past the expected detachment (1.5× the time the spring needs to pull 2 above
    the JKR pull-off) when that fits the step design, else cut (status time_limit)."""
    needed = (3.5 - params.preload) / (params.k * abs(params.rate))
    cap = STEP_DESIGN / (1.6 * frequency + 25.0)
    return unloading_start + max(min(1.5 * needed, cap), 1e-3)


def violations(result: PointResult, protocol: Protocol, options: SolverOptions,
               elapsed: float | None = None,
               params: DimensionlessParameters | None = None) -> list[str]:
    """What is wrong with one result, as short texts (empty: it keeps the contract).

    ``elapsed`` is the wall time measured around the call; ``params`` is needed only when
    ``protocol.t_end`` is None (to derive the default time limit)."""
    bad = []
    t_end = protocol.t_end
    if t_end is None and params is not None:
        t_end = default_end_time(params, protocol)
    status = result.status
    if not isinstance(status, Status) or status == Status.PENDING:
        return [f"status {status!r} is not a final documented status"]
    if not (isinstance(result.message, str) and result.message.strip()):
        bad.append("no message")
    if not result.method:
        bad.append("no method name")
    detached = status == Status.DETACHED
    for name in ("pull_off", "t_pull_off", "abar_at_pull_off"):
        value = getattr(result, name)
        if math.isfinite(value) != detached:
            bad.append(f"{name} = {value!r} with status {status.label}")
    lost = status in (Status.DETACHED, Status.DETACHED_AT_ONSET)
    if math.isfinite(result.t_detach) != lost:
        bad.append(f"t_detach = {result.t_detach!r} with status {status.label}")
    estimate_missing = "no error estimate" in result.message
    if options.error_estimate and detached and not result.ill_conditioned and not (
            math.isfinite(result.pull_off_error) and result.pull_off_error >= 0) and not (
            estimate_missing and math.isnan(result.pull_off_error)):
        bad.append(f"pull_off_error = {result.pull_off_error!r} after an error estimate")
    if estimate_missing and (result.ill_conditioned or not math.isnan(result.pull_off_error)):
        bad.append("the message says the error estimate is missing, the numbers do not")
    for f in fields(PointResult):
        value = getattr(result, f.name)
        if isinstance(value, float) and math.isinf(value):
            bad.append(f"{f.name} is infinite")
    values = point_values(result, None, protocol.vibration_on)
    for name, value in values.items():
        if isinstance(value, float) and math.isinf(value):
            bad.append(f"written {name} is infinite")
    if not math.isfinite(result.t_final):
        bad.append(f"t_final = {result.t_final!r}")
    elif t_end is not None and result.t_final > t_end * (1 + 1e-12) + 1e-12:
        bad.append(f"t_final {result.t_final!r} beyond t_end {t_end!r}")
    if status == Status.TIME_LIMIT and t_end is not None and not math.isclose(
            result.t_final, t_end, rel_tol=1e-9, abs_tol=1e-9):
        bad.append(f"time_limit at t_final {result.t_final!r} != t_end {t_end!r}")
    if detached:
        if result.t_detach < protocol.unloading_start:
            bad.append(f"detached at {result.t_detach!r} before unloading")
        if result.t_pull_off > result.t_detach + 1e-9:
            bad.append(f"pull-off at {result.t_pull_off!r} after detachment {result.t_detach!r}")
        if not math.isfinite(result.abar_before_unload):
            bad.append("detached but abar_before_unload is NaN")
    if status == Status.DETACHED_AT_ONSET and not (
            protocol.vibration_on <= result.t_detach <= protocol.unloading_start):
        bad.append(f"detached_at_onset at {result.t_detach!r} outside "
                   f"[{protocol.vibration_on!r}, {protocol.unloading_start!r}]")
    limit = options.max_wall_seconds + WALL_SLACK
    if result.wall_time > limit:
        bad.append(f"wall_time {result.wall_time:.2f} s > {limit:.2f} s")
    if elapsed is not None and elapsed > limit + 0.5:
        bad.append(f"returned after {elapsed:.2f} s > {limit:.2f} s")
    if result.n_steps < 0 or result.n_rejected < 0 or result.n_fallbacks < 0:
        bad.append("negative counter")
    if result.n_stiff_steps > 0 and result.n_fallbacks == 0 and result.method != "rosenbrock":
        bad.append(f"{result.n_stiff_steps} stiff steps without a fallback")
    return bad


#: Relative pull-off difference between cycle skipping and brute force beyond which an
#: unflagged envelope result counts as a silent error (the study map agrees to ~1e-5).
ENVELOPE_AGREEMENT = 1e-3


def compare_with_brute_force(result, params, protocol, vibration, options) -> float | None:
    """Relative pull-off difference of an envelope result to dopri5 at rtol/100 (None when
    brute force does not detach within its limit, or the envelope flagged the point)."""
    if result.ill_conditioned:
        return None
    brute = solve(params, protocol, vibration,
                  SolverOptions(method="dopri5", rtol=max(options.rtol / 100, 1e-12),
                                atol=max(options.atol / 100, 1e-15),
                                max_wall_seconds=4 * options.max_wall_seconds,
                                error_estimate=False))
    if brute.status != Status.DETACHED:
        return None
    return abs(result.pull_off - brute.pull_off) / max(abs(brute.pull_off), 1e-12)


def scene_dict(params, protocol, vibration, method, error_estimate) -> dict:
    return {**asdict(params), "vibration_on": protocol.vibration_on,
            "unloading_start": protocol.unloading_start, "t_end": protocol.t_end,
            "amplitude": vibration.amplitude, "frequency": vibration.frequency,
            "method": method, "error_estimate": error_estimate}


def warm_up() -> None:
    """Load the compiled kernels once, so the first draw's wall time is not the compile's."""
    from vibrosweep.sweep import compile_kernel
    compile_kernel()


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
