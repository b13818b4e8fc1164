"""Benchmark: our compiled kernel vs maintained integrators on the full model (docs/model.md §3).

Measures the two claims of ``vibrosweep/kernel.py``:
  (1) a maintained integrator cannot simply be used: scipy's and CyRK's solvers evaluate the
      right-hand side at stages outside the physical domain (ã <= 0 or ã² − δ̃ <= 0, where G
      turns positive again) and cannot reject a step for it; CyRK has no events and stores the
      whole trajectory (memory grows with the number of periods);
  (2) the cost of what a user would otherwise write: scipy ``solve_ivp`` with the plain-Python
      RHS ``physics.full_model_rhs`` (RK45, DOP853, LSODA, Radau), and CyRK ``nbsolve_ivp``
      with a numba RHS, against ``vibrosweep.solvers.solve(method="dopri5")``.

Scenes are the reference cases "short" and "map-4-16.6" of shared/reference/cases.json. Every
run starts at t̃_on from rest (``physics.initial_state``; nothing moves before t̃_on). scipy
runs have a terminal event ã = 1e-3 and a wall-time cap: they integrate in segments of
SEG_PERIODS vibration periods and stop once the cap is exceeded; then the wall time per period
is extrapolated linearly to the whole run ("extrap."). CyRK runs over [t̃_on, t̃_detach,ref − 0.5]
(no events). Pull-off for scipy/CyRK is computed afterwards as in the kernel: x̃, x̃' sampled
(scipy: dense output on a grid of --ppp points per period; CyRK: its step points), cubic Hermite
interpolant of x̃, its exact antiderivative, one-period moving average of
F̃_k = k̃(x̃ − x̃_k) + 4/3 (∫x̃_k analytic), maximum refined by a parabola.

Run:  /work/venv/bin/python scripts/bench_integrators.py [--quick] [--cap 60] [--ppp 200]
                                                          [--json out.json]
--quick: scene "short" only, rtol 1e-6 only, cap 20 s. The full run takes ~10–15 minutes.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicHermiteSpline

from vibrosweep import physics
from vibrosweep.parameters import DimensionlessParameters, Protocol, Vibration
from vibrosweep.solvers import SolverOptions, solve
from _moving_average import spring_force_average_peak  # scripts/: shared by the benchmarks

try:
    from numba import njit
    from CyRK import nbsolve_ivp
except ImportError as exc:  # CyRK is optional
    nbsolve_ivp, CYRK_MISSING = None, str(exc)

CASES_FILE = Path("/work/shared/reference/cases.json")
SCENES = ("short", "map-4-16.6")
A_DETACH = 1e-3          # same detachment radius as the kernel
SEG_PERIODS = 10         # scipy: simulated time per solve_ivp call, in vibration periods
MAX_NB_STEPS = 5_000_000  # CyRK guard against a step-size collapse


def load_scene(case):
    p = DimensionlessParameters(**case["params"])
    pr, vb = Protocol(**case["protocol"]), Vibration(**case["vibration"])
    init = physics.initial_state(p)
    periods = (case["t_detach"] - pr.vibration_on) * vb.frequency / (2 * math.pi)
    return dict(name=case["name"], p=p, pr=pr, vb=vb, init=init, T=vb.period, periods=periods,
                ref=case["pull_off"], t_det=case["t_detach"])


def out_of_domain(t, x, a, s):
    """True where (ã <= 0 or ã² − δ̃ <= 0); works on scalars and arrays."""
    xb = np.where(t >= s["pr"].vibration_on,
                  s["vb"].amplitude * np.sin(s["vb"].frequency * (t - s["pr"].vibration_on)), 0.0)
    return (a <= 0) | (a * a - (x + xb) <= 0)


def pull_off_from_samples(ts, xs, vs, s, ppp):
    """Max of the one-period moving average of F̃_k from samples (t̃, x̃, x̃') of a trajectory."""
    T, p = s["T"], s["p"]
    anti = CubicHermiteSpline(ts, xs, vs).antiderivative()
    n = int((ts[-1] - ts[0]) / T * ppp)
    g = ts[0] + np.arange(n + 1) * (T / ppp)
    g = g[g <= ts[-1]]
    return spring_force_average_peak(g, anti(g), T, ppp, p.k, p.rate, s["init"].spring_top,
                                     s["pr"].unloading_start)


def row(s, method, rtol, wall, rhs, steps, po, notes, **extra):
    err = (po - s["ref"]) / s["ref"] if np.isfinite(po) else math.nan
    return dict(scene=s["name"], method=method, rtol=rtol, wall_s=wall, rhs_evals=rhs,
                steps=steps, pull_off=po, rel_error=err, notes=notes, **extra)


# ---- 1. ours ---------------------------------------------------------------------------------
def cold_compile_seconds(case):
    """First-call minus second-call time of the kernel in a fresh process with an empty numba
    cache (a temporary NUMBA_CACHE_DIR, so the project's cache is not touched)."""
    code = ("import json,sys,time\nfrom vibrosweep.parameters import *\n"
            "from vibrosweep.solvers import solve,SolverOptions\nc=json.loads(sys.argv[1])\n"
            "p=DimensionlessParameters(**c['params']);v=Vibration(**c['vibration'])\n"
            "pr=Protocol(c['protocol']['vibration_on'],c['protocol']['unloading_start'],"
            "c['protocol']['unloading_start']+1.0)\nw=[]\nfor _ in range(2):\n"
            " t=time.perf_counter();solve(p,pr,v,SolverOptions(method='dopri5'))\n"
            " w.append(time.perf_counter()-t)\nprint(w[0]-w[1])")
    with tempfile.TemporaryDirectory() as tmp:
        out = subprocess.run([sys.executable, "-c", code, json.dumps(case)], capture_output=True,
                             text=True, env={**os.environ, "NUMBA_CACHE_DIR": tmp})
    return float(out.stdout.strip()) if out.returncode == 0 else math.nan


def bench_ours(s, rtol, first_call):
    opts = SolverOptions(method="dopri5", rtol=rtol, atol=rtol * 1e-3)
    t0 = time.perf_counter()
    solve(s["p"], s["pr"], s["vb"], opts)                       # warm-up
    warm = time.perf_counter() - t0
    t0 = time.perf_counter()
    r = solve(s["p"], s["pr"], s["vb"], opts)
    wall = time.perf_counter() - t0
    notes = (f"{r.status.label}; {r.n_rejected} rejected (stages checked, out-of-domain steps "
             f"rejected); {r.n_fallbacks} fallbacks; no trajectory stored")
    if first_call:
        notes += f"; first call in process {warm:.2f} s (cache load)"
    return row(s, "ours dopri5", rtol, wall, r.n_rhs, r.n_steps, r.pull_off, notes,
               status=r.status.label, t_detach=r.t_detach)


# ---- 2. scipy solve_ivp with the plain-Python RHS --------------------------------------------
def bench_scipy(s, method, rtol, cap, ppp):
    p, pr, vb, xk0 = s["p"], s["pr"], s["vb"], s["init"].spring_top
    cnt = dict(calls=0, out=0, errors=0, nonfinite=0)

    def rhs(t, y):
        cnt["calls"] += 1
        if out_of_domain(t, y[0], y[2], s):
            cnt["out"] += 1
        try:
            f = physics.full_model_rhs(t, y, p, vb, pr, xk0)
        except (ZeroDivisionError, FloatingPointError, ValueError):
            cnt["errors"] += 1                                  # e.g. ã == 0 exactly
            f = np.full(3, np.nan)
        if not np.isfinite(f).all():
            cnt["nonfinite"] += 1
        return f

    def detach(t, y):
        return y[2] - A_DETACH
    detach.terminal, detach.direction = True, -1

    T, t, y = s["T"], pr.vibration_on, s["init"].y
    t_bound = s["t_det"] + 20 * T
    grid = pr.vibration_on + np.arange(int((t_bound - t) / T * ppp) + 2) * (T / ppp)
    xs, vs = np.full(grid.size, np.nan), np.full(grid.size, np.nan)
    i_next, steps, nfev, first_step, state, t_det = 0, 0, 0, None, "time_limit", math.nan
    wall0 = time.perf_counter()
    while t < t_bound:
        with np.errstate(all="ignore"):       # overflowing trial stages are counted, not shown
            sol = solve_ivp(rhs, (t, min(t + SEG_PERIODS * T, t_bound)), y, method=method,
                            rtol=rtol, atol=rtol * 1e-3, dense_output=True, events=detach,
                            first_step=first_step)
        steps, nfev = steps + len(sol.t) - 1, nfev + sol.nfev
        if sol.status < 0:
            state = f"failed: {sol.message}"
            break
        i_end = int(np.searchsorted(grid, sol.t[-1], side="right"))
        if i_end > i_next:
            xs[i_next:i_end], vs[i_next:i_end] = sol.sol(grid[i_next:i_end])[:2]
            i_next = i_end
        t, y = sol.t[-1], sol.y[:, -1]
        if len(sol.t) > 2:
            first_step = sol.t[-2] - sol.t[-3]                  # last untruncated step
        if sol.status == 1:
            state, t_det = "detached", sol.t_events[0][0]
            break
        if time.perf_counter() - wall0 > cap:
            state = "capped"
            break
    wall = raw_wall = time.perf_counter() - wall0
    frac = (t - pr.vibration_on) / (s["t_det"] - pr.vibration_on)
    ood = f"{cnt['out']} RHS calls out of domain, {cnt['nonfinite']} non-finite" + (
        f", {cnt['errors']} raised" if cnt["errors"] else "")
    po, extrap = math.nan, False
    if state == "detached":
        po = pull_off_from_samples(grid[:i_next], xs[:i_next], vs[:i_next], s, ppp)
        notes = f"detached t={t_det:.3f}; {ood}"
    elif state == "capped":
        wall, extrap = wall / frac, True                        # linear in periods
        notes = (f"CAPPED at t={t:.1f} ({100 * frac:.1f}% of run), wall extrapolated; "
                 f"rhs/steps at cap; {ood}")
    else:
        notes = f"{state} at t={t:.1f}; {ood}"
    notes += f"; {1e6 * raw_wall / max(cnt['calls'], 1):.0f} us/rhs call"
    return row(s, f"scipy {method}", rtol, wall, cnt["calls"], steps, po, notes,
               status=state, extrapolated=extrap, t_reached=t, t_detach=t_det,
               rhs_out_of_domain=cnt["out"], rhs_nonfinite=cnt["nonfinite"],
               rhs_errors=cnt["errors"], scipy_nfev=nfev)


# ---- 3. CyRK nbsolve_ivp with a numba RHS ----------------------------------------------------
if nbsolve_ivp is not None:
    @njit(error_model="numpy")
    def rhs_nb(t, y, k, zeta, v0, inv_alpha, xb, freq, ton, tu, xk0, rate, counter):
        """Full model RHS as a user would write it; counter[0] calls, counter[1] out of domain
        (a numba RHS can count through an array argument, but cannot make the solver reject)."""
        x, v, a = y[0], y[1], y[2]
        delta = x + (xb * math.sin(freq * (t - ton)) if t >= ton else 0.0)
        xk = xk0 + rate * max(t - tu, 0.0)
        s = a * a - delta
        counter[0] += 1
        if a <= 0.0 or s <= 0.0:
            counter[1] += 1
        fc = -a ** 3 + 1.5 * a * s
        g = 3.0 / (8.0 * a) * s * s
        if g > 1.0:
            da = -v0 * (g - 1.0) ** inv_alpha
        elif g < 1.0:
            da = v0 * (1.0 / g - 1.0) ** inv_alpha
        else:
            da = 0.0
        acc = (fc - 4.0 / 3.0) / k - 2.0 * zeta * v - (x - xk)
        return np.array([v, acc, da])


def bench_cyrk(s, rk_method, rtol, ppp, warm_done):
    p, pr, vb = s["p"], s["pr"], s["vb"]
    counter = np.zeros(2, dtype=np.int64)
    args = (p.k, p.zeta, p.v0, 1.0 / p.alpha, vb.amplitude, vb.frequency, pr.vibration_on,
            pr.unloading_start, s["init"].spring_top, p.rate, counter)
    y0, t0 = s["init"].y, pr.vibration_on
    span = (t0, s["t_det"] - 0.5)
    notes = ""
    if not warm_done:                                            # compile for this rk_method
        w0 = time.perf_counter()
        nbsolve_ivp(rhs_nb, (t0, t0 + 1.0), y0, args, rtol=rtol, atol=rtol * 1e-3,
                    rk_method=rk_method, max_num_steps=MAX_NB_STEPS, warnings=False)
        notes = f"; first CyRK call {time.perf_counter() - w0:.1f} s (compile, excluded)"
        counter[:] = 0
    w0 = time.perf_counter()
    res = nbsolve_ivp(rhs_nb, span, y0, args, rtol=rtol, atol=rtol * 1e-3, rk_method=rk_method,
                      max_num_steps=MAX_NB_STEPS, warnings=False)
    wall = time.perf_counter() - w0
    tt, yy = res.t, res.y
    nbytes = tt.nbytes + yy.nbytes
    n_ood_steps = int(np.count_nonzero(out_of_domain(tt, yy[0], yy[2], s)))
    po = math.nan
    if res.success and np.all(np.isfinite(yy)):
        po = pull_off_from_samples(tt, yy[0], yy[1], s, ppp)
    per_period = nbytes / s["periods"]
    notes = (f"{'ok' if res.success else 'FAILED: ' + res.message}; no events (run to "
             f"t_det_ref-0.5); {int(counter[1])} RHS calls out of domain, {n_ood_steps} stored "
             f"steps out of domain; trajectory {nbytes / 1e6:.1f} MB "
             f"(~{per_period * 5.6e5 / 1e9:.1f} GB at 5.6e5 periods)") + notes
    name = {1: "CyRK RK45", 2: "CyRK DOP853"}[rk_method]
    return row(s, name, rtol, wall, int(counter[0]), len(tt) - 1, po, notes,
               rhs_out_of_domain=int(counter[1]), steps_out_of_domain=n_ood_steps,
               trajectory_bytes=nbytes, success=bool(res.success))


# ---- table -----------------------------------------------------------------------------------
def fmt(r):
    wall = f"{'~' if r.get('extrapolated') else ''}{r['wall_s']:.3g}"
    po = f"{r['pull_off']:.7f}" if np.isfinite(r["pull_off"]) else "-"
    err = f"{r['rel_error']:+.1e}" if np.isfinite(r["rel_error"]) else "-"
    return (f"{r['scene']:<11}| {r['method']:<13}| {r['rtol']:<6.0e}| {wall:>8} | "
            f"{r['rhs_evals']:>10} | {r['steps']:>9} | {po:>11} | {err:>8} | {r['notes']}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cap", type=float, default=None, help="wall-time cap per scipy run [s]")
    ap.add_argument("--quick", action="store_true", help="scene short, rtol 1e-6, cap 20 s")
    ap.add_argument("--ppp", type=int, default=200, help="grid points per period (pull-off)")
    ap.add_argument("--json", type=Path, default=None, help="also write the rows as JSON here")
    a = ap.parse_args(argv)
    cap = a.cap if a.cap is not None else (20.0 if a.quick else 60.0)
    cases = {c["name"]: c for c in json.loads(CASES_FILE.read_text())["cases"]}
    scenes = SCENES[:1] if a.quick else SCENES
    rtols = (1e-6,) if a.quick else (1e-6, 1e-8)
    print(f"cap {cap:g} s per scipy run, {a.ppp} points/period; cold numba compile of our "
          f"kernel: {cold_compile_seconds(cases['short']):.1f} s (excluded from wall times)")
    if nbsolve_ivp is None:
        print(f"CyRK not importable ({CYRK_MISSING}): CyRK rows skipped")
    print(f"{'scene':<11}| {'method':<13}| {'rtol':<6}| {'wall s':>8} | {'rhs evals':>10} | "
          f"{'steps':>9} | {'pull-off':>11} | {'rel.err':>8} | notes")
    rows, warm = [], set()

    def emit(r):
        rows.append(r)
        print(fmt(r), flush=True)

    for name in scenes:
        s = load_scene(cases[name])
        print(f"--- {name}: reference pull-off {s['ref']}, t_detach {s['t_det']}, "
              f"{s['periods']:.0f} periods from t_on", flush=True)
        for i, rtol in enumerate(rtols if a.quick else (1e-6, 1e-8, 1e-10)):
            emit(bench_ours(s, rtol, first_call=(not rows and i == 0)))
        if nbsolve_ivp is not None:
            for rk in (1, 2):
                for rtol in rtols:
                    emit(bench_cyrk(s, rk, rtol, a.ppp, warm_done=bool(warm)))
                    warm.add(rk)                        # rk_method is a runtime argument
        for method in ("RK45", "DOP853", "LSODA", "Radau"):
            emit(bench_scipy(s, method, 1e-6, cap, a.ppp))
        if not a.quick:
            emit(bench_scipy(s, "RK45", 1e-8, cap, a.ppp))
    if a.json:
        clean = [{k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                  for k, v in r.items()} for r in rows]             # NaN -> null
        a.json.write_text(json.dumps(clean, indent=1))
        print(f"wrote {a.json}")


if __name__ == "__main__":
    main()
