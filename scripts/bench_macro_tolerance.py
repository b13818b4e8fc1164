"""The cycle-skipping method's macro-step tolerance: pull-off error against work.

    python scripts/bench_macro_tolerance.py [--factors 30,50,100] [--rtols 1e-6,1e-7,1e-8]

For each scene (the study parameters of docs/model.md, X̃_b = 8, r̃ = −0.1, t̃_on = 50,
t̃_u = 100, at f̃ = 60 "high-frequency", 16.62 "study", 10 "resonance") and each rtol
(atol = 1e-3 rtol), the method "envelope" without error estimate at each macro tolerance
factor (``envelope.MACRO_RTOL_FACTOR``, set for the run: the macro-steps' tolerance is
factor × rtol, at least ``MACRO_RTOL_MIN``). Prints one table: scene, rtol, factor, the
pull-off's error relative to dopri5 at rtol 1e-11 (computed once, cached in
bench-cache/macro_tolerance_refs.json), the right-hand sides (``n_rhs``: brute force and
period maps), the periods resolved, the macro-steps and the wall time of one solve (best of
``--repeat``). The default is 30 (docs/methods-envelope.md, "Speed, second round").
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CACHE = ROOT / "bench-cache" / "macro_tolerance_refs.json"
FREQUENCIES = {"high-frequency": 60.0, "study": 16.62, "resonance": 10.0}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--factors", default="30,50,100")
    parser.add_argument("--rtols", default="1e-6,1e-7,1e-8")
    parser.add_argument("--repeat", type=int, default=1)
    args = parser.parse_args()
    sys.path.insert(0, str(ROOT))
    from vibrosweep.parameters import DimensionlessParameters, Protocol, Vibration
    from vibrosweep.solvers import SolverOptions, envelope, solve
    from vibrosweep.sweep import compile_kernel

    params = DimensionlessParameters(k=0.0774, zeta=0.0317, v0=9.168e-4, alpha=0.531,
                                     preload=-6.547, rate=-0.1)
    protocol = Protocol(50.0, 100.0)
    compile_kernel()
    refs = json.loads(CACHE.read_text()) if CACHE.exists() else {}
    for name, f in FREQUENCIES.items():
        if name not in refs:
            r = solve(params, protocol, Vibration(8.0, f),
                      SolverOptions(method="dopri5", rtol=1e-11, atol=1e-14,
                                    error_estimate=False, max_wall_seconds=1800))
            refs[name] = r.pull_off
            CACHE.parent.mkdir(exist_ok=True)
            CACHE.write_text(json.dumps(refs, indent=1))
    default = envelope.MACRO_RTOL_FACTOR
    print(f"{'scene':15s} | {'rtol':>6s} | {'factor':>6s} | {'error':>9s} | {'rhs':>9s} | "
          f"{'resolved':>8s} | {'macro':>5s} | {'wall s':>7s}")
    print("-" * 84)
    try:
        for name, f in FREQUENCIES.items():
            for rtol in map(float, args.rtols.split(",")):
                for factor in map(float, args.factors.split(",")):
                    envelope.MACRO_RTOL_FACTOR = factor
                    options = SolverOptions(method="envelope", rtol=rtol, atol=1e-3 * rtol,
                                            error_estimate=False)
                    best, r = float("inf"), None
                    for _ in range(args.repeat):
                        t = time.perf_counter()
                        r = solve(params, protocol, Vibration(8.0, f), options)
                        best = min(best, time.perf_counter() - t)
                    error = (r.pull_off - refs[name]) / refs[name]
                    print(f"{name:15s} | {rtol:6.0e} | {factor:6.0f} | {error:+9.2e} | "
                          f"{r.n_rhs:9d} | {r.periods_resolved:8.0f} | {r.macro_steps:5d} | "
                          f"{best:7.3f}")
    finally:
        envelope.MACRO_RTOL_FACTOR = default
    print(f"{time.strftime('%H:%M:%S')}; resolved: the periods integrated at full resolution "
          "(brute-force stretches and the period maps evaluated)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
