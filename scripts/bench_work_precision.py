"""Work–precision benchmark: cycle skipping ("envelope") vs brute force ("dopri5") vs scipy.

What it measures, per scene (docs/model.md §3, full model):
  * a converged reference: brute-force ``dopri5`` at rtol 1e-9, 1e-10, 1e-11, ... until two
    successive pull-offs agree to 7 significant digits (|ΔP|/P < 5e-8), with averaged
    histories (period averages ā(t), F̄_k(t)) kept for the envelope errors. Cached as JSON
    (``--ref-cache``, default bench-cache/work_precision_refs.json; ``--regenerate`` recomputes)
    with the history decimated when long (a stride plus the full rows after t̃_u and before
    detachment); the full history goes to a side file <cache>.<scene>.npz and is what the
    errors are measured against when present, because on the rig scene linear interpolation of
    the decimated history alone is off by ~3e-6 in ā (printed), as large as the errors at 1e-8;
  * ``dopri5`` and ``envelope`` at rtol 1e-4 … 1e-9 (atol = 1e-3 rtol), each the best wall time
    of N repeats (N = 3, or 1 when a run takes more than 5 s), with ``error_estimate`` off so
    that a row is the cost of ONE solve at that rtol; compile/cache-load time excluded (every
    method is warmed up on a tiny scene first; that time is printed separately). When
    SolverOptions has ``error_estimate`` (the default of ``solve``: a second solve at rtol/10),
    one more call with it on gives the ``pull_off_error`` and ``ill_conditioned`` the package
    reports (``--no-estimate`` skips that call);
  * scipy ``solve_ivp`` with the plain-Python RHS ``physics.full_model_rhs`` (RK45, LSODA,
    Radau at rtol 1e-6), from t̃_on in segments of 10 periods with a terminal event ã = 1e-3,
    capped at ``--cap`` seconds; a capped run's wall time is extrapolated linearly in periods
    to the whole run (marked "~"). Pull-off only where the run completed; a run that "detaches"
    before unloading starts (the reference does not) is marked WRONG and has no pull-off.

Scenes (dimensionless, docs/model.md §2):
  a "study"          k=0.0774 ζ=0.0317 ṽ0=9.168e-4 α=0.531 F̃_c0=-6.547 r̃=-0.1,
                     t̃_on=50, t̃_u=100, X̃_b=8, f̃=16.62
  b "rig"            REFERENCE_RIG via to_dimensionless, 100 µm, 300 Hz, t̃_on=0, t̃_u=60 s·ω_n
  c "resonance"      as a, f̃=10
  d "high-frequency" as a, f̃=60 (if it detached at onset the amplitude would be lowered
                     until it does not, and the table would say so)

Columns of the table:
  wall s            best-of-N wall time of one solve (histories "averaged", ~3 % overhead);
                    "~" = capped scipy run extrapolated to the whole run
  s/1000 per        wall s per 1000 simulated vibration periods: for our methods over the
                    whole run (t̃_on → reference detachment), for scipy over the periods it
                    actually integrated (capped: the early part of the run, mostly the dwell)
  rhs evals         right-hand-side evaluations (scipy: at the cap, if capped)
  per resolved      vibration periods integrated at full resolution (PointResult.periods_resolved;
                    scipy: periods reached)
  rel.err P         (P − P_ref)/P_ref of the pull-off force
  err ā(t), err F̄k  max |Δ| of the method's period-averaged history vs the reference history
                    (np.interp at the method's history times) over t̃_u ≤ t̃ ≤ t̃_pull-off,ref,
                    relative to max |value| of the reference there
  est.err           package's pull_off_error / P (the rtol vs rtol/10 estimate), if available
  ill               package's ill_conditioned flag, if available
  skip %            envelope: periods skipped / periods of the run (dwell and macro-steps)
  stopped           envelope: the phase that stopped skipping early (PointResult.skipping_stopped:
                    dwell, start-up, macro-steps, multiplier, tail; "fallback" when the whole run
                    fell back to brute force), "-" when none did; the test is in the notes
  est. s            wall s of the solve() with the error estimate (both solves)
Then per scene: the envelope at rtol 1e-6 against the dopri5 row whose pull-off error is closest
(log scale) to the envelope's, as a time ratio; and envelope vs scipy per unit simulated time.

Run:  /work/venv/bin/python scripts/bench_work_precision.py [--quick] [--scenes a,b,c,d]
          [--cap 30] [--regenerate] [--ref-cache PATH] [--json PATH] [--no-estimate]
          [--rtols 1e-4,...] [--methods dopri5,envelope] [--no-scipy]
      or  ... scripts/bench_work_precision.py --corners   (the slow corners of issue 16 only)
--quick: scenes a and c, rtol 1e-6 and 1e-8, cap 10 s. The full run takes ~15–25 minutes on
first use (the rig reference is most of it), a few minutes less with the cache. Writes
bench-cache/work_precision.json and, if matplotlib is importable, bench-cache/work_precision.png
(wall time vs pull-off error, one panel per scene). Progress goes to stderr.
"""
from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicHermiteSpline

from vibrosweep import physics
from vibrosweep.parameters import (REFERENCE_RIG, DimensionlessParameters, Protocol, Vibration,
                                   to_dimensionless)
from vibrosweep.solvers import HistoryOptions, SolverOptions, solve
from vibrosweep.status import Status
from _moving_average import spring_force_average_peak  # scripts/: shared by the benchmarks

REPO = Path(__file__).resolve().parents[1]
DEFAULT_REF_CACHE = REPO / "bench-cache" / "work_precision_refs.json"
DEFAULT_JSON = REPO / "bench-cache" / "work_precision.json"

METHODS = ("dopri5", "envelope")
RTOLS = (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9)
QUICK_RTOLS = (1e-6, 1e-8)
ENVELOPE_DEFAULT_RTOL = 1e-6
SCIPY_RUNS = (("RK45", 1e-6), ("LSODA", 1e-6), ("Radau", 1e-6))
REF_LADDER = (1e-9, 1e-10, 1e-11, 1e-12, 1e-13)
REF_AGREEMENT = 5e-8          # |ΔP|/P of two successive reference tolerances
REF_MIN_ROWS = 2000           # reference history kept: at least this many rows ...
REF_TARGET_ROWS = 5000        # ... about this many by a fixed stride ...
REF_TAIL_ROWS = 1000          # ... plus the full last rows before detachment (≥ 500 asked)
REF_KINK_PERIODS = 100        # ... plus the full rows of this many periods after t̃_u
REPEAT_LONG = 5.0             # a run longer than this [s] is not repeated
A_DETACH = 1e-3               # scipy terminal event (same detachment radius as the kernel)
SEG_PERIODS = 10              # scipy: periods per solve_ivp call
HAS_ESTIMATE_OPTION = "error_estimate" in {f.name for f in dataclasses.fields(SolverOptions)}


def code_version():
    """git commit of the repo, and whether vibrosweep/ has uncommitted changes."""
    try:
        head = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"],
                              capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(REPO), "status", "--porcelain", "vibrosweep"],
                               capture_output=True, text=True, check=True).stdout.split("\n")
        dirty = [line[3:] for line in dirty if line.strip()]
        return head + (f" + uncommitted changes in {', '.join(dirty)}" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def log(msg):
    print(msg, file=sys.stderr, flush=True)


# ---- scenes ----------------------------------------------------------------------------------
STUDY = dict(k=0.0774, zeta=0.0317, v0=9.168e-4, alpha=0.531, preload=-6.547, rate=-0.1)


def scene_definitions():
    rig_p, scales = to_dimensionless(REFERENCE_RIG)
    wn = REFERENCE_RIG.natural_frequency
    study_p, study_pr = DimensionlessParameters(**STUDY), Protocol(50.0, 100.0)
    return {
        "a": ("study", study_p, study_pr, Vibration(8.0, 16.62)),
        "b": ("rig", rig_p, Protocol(0.0, 60.0 * wn),
              Vibration(100e-6 / scales.indentation, 2 * math.pi * 300.0 / wn)),
        "c": ("resonance", study_p, study_pr, Vibration(8.0, 10.0)),
        "d": ("high-frequency", study_p, study_pr, Vibration(8.0, 60.0)),
    }


def signature(p, pr, vb):
    """Everything that defines a scene (the cache key)."""
    return dict(params=dataclasses.asdict(p), protocol=dataclasses.asdict(pr),
                vibration=dataclasses.asdict(vb))


def options(method, rtol, estimate=False, wall=3600.0):
    kw = dict(method=method, rtol=rtol, atol=rtol * 1e-3, max_wall_seconds=wall)
    if HAS_ESTIMATE_OPTION:
        kw["error_estimate"] = estimate
    return SolverOptions(**kw)


# ---- reference -------------------------------------------------------------------------------
def decimate(hist, t_u, period):
    """Rows kept of a long averaged history: a fixed stride (≥ REF_MIN_ROWS rows), the full
    rows of REF_KINK_PERIODS periods after t̃_u and the full last REF_TAIL_ROWS rows."""
    t = hist["time"]
    n = t.size
    keep = np.zeros(n, dtype=bool)
    if n <= REF_TARGET_ROWS + REF_TAIL_ROWS:
        keep[:] = True
    else:
        keep[::max(1, n // REF_TARGET_ROWS)] = True
        keep[-REF_TAIL_ROWS:] = True
        keep[(t >= t_u - 2 * period) & (t <= t_u + REF_KINK_PERIODS * period)] = True
        keep[0] = True
    assert keep.sum() >= min(n, REF_MIN_ROWS)
    return {k: v[keep] for k, v in hist.items()}


def envelope_errors(hist, ref_hist, t_u, t_po):
    """Max |Δā|, |ΔF̄_k| over t̃_u ≤ t̃ ≤ t_po, relative to max |reference value| there."""
    out = {}
    if not hist or len(hist.get("time", ())) == 0:
        return {"mean_radius": math.nan, "mean_spring_force": math.nan}
    t = np.asarray(hist["time"])
    rt = np.asarray(ref_hist["time"])
    sel, rsel = (t >= t_u) & (t <= t_po), (rt >= t_u) & (rt <= t_po)
    for key in ("mean_radius", "mean_spring_force"):
        rv = np.asarray(ref_hist[key])
        if not sel.any() or not rsel.any():
            out[key] = math.nan
            continue
        d = np.interp(t[sel], rt, rv) - np.asarray(hist[key])[sel]
        out[key] = float(np.max(np.abs(d)) / np.max(np.abs(rv[rsel])))
    return out


def compute_reference(name, p, pr, vb, budget):
    """dopri5 down the REF_LADDER until two pull-offs agree to REF_AGREEMENT."""
    t_start = time.perf_counter()
    ladder, last, converged, note = [], None, False, ""
    for rtol in REF_LADDER:
        spent = time.perf_counter() - t_start
        guess = 1.8 * ladder[-1]["wall_s"] if ladder else None
        if guess is not None and spent + guess > budget:
            note = (f"ladder stopped before rtol {rtol:.0e}: predicted {guess:.0f} s exceeds "
                    f"the budget ({budget:.0f} s, {spent:.0f} s spent)")
            log(f"  [{name}] {note}")
            break
        log(f"  [{name}] reference dopri5 rtol {rtol:.0e} ..."
            + (f" (expect ~{guess:.0f} s)" if guess else ""))
        w0 = time.perf_counter()
        r = solve(p, pr, vb, options("dopri5", rtol, wall=max(budget - spent, 60.0)),
                  HistoryOptions(histories="averaged"))
        wall = time.perf_counter() - w0
        step = dict(rtol=rtol, status=r.status.label, pull_off=r.pull_off,
                    t_pull_off=r.t_pull_off, t_detach=r.t_detach, wall_s=wall, n_rhs=r.n_rhs)
        if ladder and math.isfinite(r.pull_off):
            step["rel_change"] = abs(r.pull_off - ladder[-1]["pull_off"]) / abs(r.pull_off)
        ladder.append(step)
        log(f"  [{name}]   {r.status.label}: P = {r.pull_off:.10g}, t_detach = "
            f"{r.t_detach:.6g}, {wall:.1f} s"
            + (f", |dP|/P = {step['rel_change']:.1e}" if "rel_change" in step else ""))
        if r.status != Status.DETACHED:
            note = f"rtol {rtol:.0e}: {r.status.label} ({r.message})"
            if r.status == Status.DETACHED_AT_ONSET:
                return None, dict(status=r.status.label, ladder=ladder, note=note)
            break
        last = r
        if step.get("rel_change", math.inf) < REF_AGREEMENT:
            converged = True
            break
    if last is None:
        return None, dict(status="failed", ladder=ladder, note=note)
    full = {k: np.asarray(v) for k, v in last.history.items()}
    kept = decimate(full, pr.unloading_start, vb.period)
    # what the decimation itself costs in the envelope error (interpolation of kept rows)
    dec_err = envelope_errors(full, kept, pr.unloading_start, last.t_pull_off)
    return full, dict(
        status="detached", converged=converged, note=note, ladder=ladder,
        rtol=ladder[-1]["rtol"], pull_off=last.pull_off, t_pull_off=last.t_pull_off,
        t_detach=last.t_detach, history_rows_full=int(full["time"].size),
        history_rows_kept=int(kept["time"].size), decimation_error=dec_err,
        history={k: v.tolist() for k, v in kept.items()},
        computed=datetime.datetime.now().isoformat(timespec="seconds"))


def full_history_path(cache_path, name):
    return cache_path.with_name(f"{cache_path.stem}.{name}.npz")


def load_full_history(entry, cache_path, name):
    """The full reference history from the side file, or None (missing or not matching)."""
    path = full_history_path(cache_path, name)
    if entry.get("status") != "detached" or not path.exists():
        return None
    with np.load(path) as z:
        hist = {k: z[k] for k in z.files}
    if hist["time"].size != entry["history_rows_full"] or not math.isclose(
            float(hist["time"][-1]), entry["history"]["time"][-1], rel_tol=1e-15):
        return None
    return hist


def get_reference(key, name, p, pr, vb, cache, regenerate, budget, cache_path):
    """The cached reference of a scene, or a new one (for "high-frequency": the amplitude is
    lowered by 1 until it no longer detaches at onset). Returns (entry, full history or None)."""
    sig = signature(p, pr, vb)
    entry = cache.get(name)
    if entry and not regenerate and entry.get("requested") == sig:
        log(f"[{name}] reference from cache: P = {entry.get('pull_off', math.nan):.10g} (rtol "
            f"{entry.get('rtol', math.nan):.0e}, converged {entry.get('converged')})")
        return entry, load_full_history(entry, cache_path, name)
    requested, amp = sig, vb.amplitude
    t0 = time.perf_counter()
    while True:
        log(f"[{name}] computing reference (amplitude {amp:g}, frequency {vb.frequency:g})")
        full, ref = compute_reference(name, p, pr, Vibration(amp, vb.frequency), budget)
        if ref["status"] == Status.DETACHED_AT_ONSET.label and key == "d" and amp > 1.0:
            amp -= 1.0
            continue
        break
    ref["requested"] = requested
    ref["used"] = signature(p, pr, Vibration(amp, vb.frequency))
    ref["amplitude_note"] = ("" if amp == vb.amplitude else
                             f"amplitude {vb.amplitude:g} detached at onset: lowered to {amp:g}")
    ref["total_wall_s"] = time.perf_counter() - t0
    cache[name] = ref
    if full is not None:
        np.savez_compressed(full_history_path(cache_path, name), **full)
    return ref, full


# ---- our methods -----------------------------------------------------------------------------
TINY = (DimensionlessParameters(**{**STUDY, "rate": -1.0}), Protocol(5.0, 40.0),
        Vibration(8.0, 16.62))


def warm_up(methods):
    """First and second call of each method on a tiny scene (with a dwell, macro-steps and a
    tail): the difference is numba compile or cache load, excluded from every timing."""
    out = {}
    for m in methods:
        walls = []
        for _ in range(2):
            w0 = time.perf_counter()
            solve(*TINY, options(m, 1e-6), HistoryOptions(histories="averaged"))
            walls.append(time.perf_counter() - w0)
        if HAS_ESTIMATE_OPTION:
            solve(*TINY, options(m, 1e-6, estimate=True))
        out[m] = dict(first_s=walls[0], second_s=walls[1], compile_s=walls[0] - walls[1])
    return out


def rel(x, ref):
    return (x - ref) / ref if math.isfinite(x) else math.nan


def base_row(s, method, rtol, wall, **kw):
    per1000 = wall / s["periods"] * 1000.0 if math.isfinite(wall) else math.nan
    return dict(scene=s["name"], method=method, rtol=rtol, wall_s=wall,
                s_per_1000_periods=per1000, load1=os.getloadavg()[0], **kw)


def bench_method(s, method, rtol, estimate):
    ref, p, pr, vb = s["ref"], s["p"], s["pr"], s["vb"]
    walls, r = [], None
    for _ in range(3):
        w0 = time.perf_counter()
        r = solve(p, pr, vb, options(method, rtol), HistoryOptions(histories="averaged"))
        walls.append(time.perf_counter() - w0)
        if walls[-1] > REPEAT_LONG:
            break
    wall = min(walls)
    env = envelope_errors(r.history, s["ref_hist"], pr.unloading_start, ref["t_pull_off"])
    po_err, ill, est_wall, est_msg = (getattr(r, "pull_off_error", None),
                                      getattr(r, "ill_conditioned", None), None, "")
    if estimate and HAS_ESTIMATE_OPTION:
        e = solve(p, pr, vb, options(method, rtol, estimate=True))
        po_err, ill = getattr(e, "pull_off_error", None), getattr(e, "ill_conditioned", None)
        est_wall, est_msg = e.wall_time, e.message
    if po_err is not None and not math.isfinite(po_err):
        po_err = None
    notes = []
    if r.status != Status.DETACHED:
        notes.append(r.status.label)
    if r.method != method:
        notes.append(r.method)
    if method == "envelope":
        notes.append(f"skipped {r.periods_skipped:.0f} per (dwell {r.dwell_skipped:.0f}), "
                     f"{r.macro_steps} macro")
    if r.n_fallbacks:
        notes.append(f"{r.n_fallbacks} fallbacks")
    notes.extend(part.strip() for part in r.message.split(";")[1:])
    if est_wall is not None:
        notes.append(f"solve() with estimate {est_wall:.3g} s")
        if ill:
            notes.extend(part.strip() for part in est_msg.split(";")[1:]
                         if "ill" in part or "rtol/10" in part)
    notes.append(f"N={len(walls)}")
    stopped = getattr(r, "skipping_stopped", None)
    if method == "envelope" and r.method.startswith("envelope(fallback"):
        stopped = "fallback" + (f" ({stopped})" if stopped else "")
    return base_row(
        s, method, rtol, wall, walls=walls, rhs_evals=r.n_rhs, steps=r.n_steps,
        periods_resolved=r.periods_resolved, periods_skipped=r.periods_skipped,
        status=r.status.label, pull_off=r.pull_off, t_detach=r.t_detach,
        rel_error=rel(r.pull_off, ref["pull_off"]), err_abar=env["mean_radius"],
        err_fbar=env["mean_spring_force"], history_rows=len(r.history["time"]) if r.history
        else 0, pull_off_error=po_err,
        est_rel=(po_err / abs(r.pull_off) if po_err is not None and math.isfinite(r.pull_off)
                 else None),
        ill_conditioned=ill, estimate_wall_s=est_wall, method_used=r.method,
        skipping_stopped=stopped if method == "envelope" else None,
        skip_fraction=(r.periods_skipped / s["periods"] if method == "envelope" else None),
        notes="; ".join(n for n in notes if n))


# ---- scipy baseline --------------------------------------------------------------------------
def pull_off_from_samples(ts, xs, vs, s, ppp):
    """Max of the one-period moving average of F̃_k from samples (t̃, x̃, x̃') on a grid of ppp
    points per period."""
    T, p = s["vb"].period, s["p"]
    anti = CubicHermiteSpline(ts, xs, vs).antiderivative()
    return spring_force_average_peak(ts, anti(ts), T, ppp, p.k, p.rate, s["init"].spring_top,
                                     s["pr"].unloading_start)


def bench_scipy(s, method, rtol, cap, ppp):
    p, pr, vb, xk0 = s["p"], s["pr"], s["vb"], s["init"].spring_top
    calls, ood = [0], [0]
    amp, freq, t_on = vb.amplitude, vb.frequency, pr.vibration_on

    def rhs(t, y):
        calls[0] += 1
        xb = amp * math.sin(freq * (t - t_on)) if t >= t_on else 0.0
        if y[2] <= 0 or y[2] * y[2] - (y[0] + xb) <= 0:      # outside the physical domain
            ood[0] += 1
        try:
            return physics.full_model_rhs(t, y, p, vb, pr, xk0)
        except (ZeroDivisionError, FloatingPointError, ValueError):
            return np.full(3, np.nan)

    def detach(t, y):
        return y[2] - A_DETACH
    detach.terminal, detach.direction = True, -1

    T, t, y = vb.period, pr.vibration_on, physics.initial_state(p).y
    t_det_ref = s["ref"]["t_detach"]
    t_bound = t_det_ref + 20 * T
    dt_grid = T / ppp
    ts, xs, vs = [], [], []
    i_next, steps, first_step, state = 0, 0, None, "time_limit"
    wall0 = time.perf_counter()
    while t < t_bound:
        with np.errstate(all="ignore"):
            sol = solve_ivp(rhs, (t, min(t + SEG_PERIODS * T, t_bound)), y, method=method,
                            rtol=rtol, atol=rtol * 1e-3, dense_output=True, events=detach,
                            first_step=first_step)
        steps += len(sol.t) - 1
        if sol.status < 0:
            state = f"failed: {sol.message}"
            break
        i_end = int(math.floor((sol.t[-1] - pr.vibration_on) / dt_grid)) + 1
        if i_end > i_next:
            g = pr.vibration_on + np.arange(i_next, i_end) * dt_grid
            g = g[g <= sol.t[-1]]
            xv = sol.sol(g)
            ts.append(g)
            xs.append(xv[0])
            vs.append(xv[1])
            i_next += g.size
        t, y = sol.t[-1], sol.y[:, -1]
        if len(sol.t) > 2:
            first_step = sol.t[-2] - sol.t[-3]
        if sol.status == 1:
            state = "detached"
            break
        if time.perf_counter() - wall0 > cap:
            state = "capped"
            break
    raw = time.perf_counter() - wall0
    frac = (t - pr.vibration_on) / (t_det_ref - pr.vibration_on)
    reached = (t - pr.vibration_on) / T
    po, wall, extrap = math.nan, raw, False
    if state == "detached" and t < pr.unloading_start:
        state = "detached_at_onset"
        wall = raw
        notes = (f"WRONG: detached at t={t:.6g}, before unloading (reference: t="
                 f"{t_det_ref:.6g}); no pull-off; s/1000 per over the {reached:.0f} periods run")
    elif state == "detached":
        po = pull_off_from_samples(np.concatenate(ts), np.concatenate(xs), np.concatenate(vs),
                                   s, ppp)
        notes = f"completed, detached t={t:.6g}"
    elif state == "capped":
        wall, extrap = raw / frac, True
        notes = (f"CAPPED at {raw:.1f} s, t={t:.1f} ({100 * frac:.2f}% of run), wall "
                 f"extrapolated; rhs at cap")
    else:
        notes = f"{state} at t={t:.1f}"
    notes += (f"; {ood[0]} rhs calls out of domain; {1e6 * raw / max(calls[0], 1):.0f} us/rhs "
              "call")
    row = base_row(
        s, f"scipy {method}", rtol, wall, rhs_evals=calls[0], steps=steps, rhs_out_of_domain=ood[0],
        periods_resolved=reached, status=state, extrapolated=extrap, raw_wall_s=raw,
        pull_off=po, rel_error=rel(po, s["ref"]["pull_off"]), err_abar=math.nan,
        err_fbar=math.nan, pull_off_error=None, est_rel=None, ill_conditioned=None,
        notes=notes)
    # speed per unit simulated time: over the periods actually integrated
    row["s_per_1000_periods"] = raw / max(reached, 1e-300) * 1000.0
    return row


# ---- slow corners (issue 16) -----------------------------------------------------------------
#: Scenes of the parameter box's corners that were slow at default settings; study parameters,
#: t̃_on = 5, t̃_u = 20, unless changed. Each is run through ``solve`` at default settings
#: (auto, rtol 1e-6, with the error estimate) and its pull-off compared with the same method at
#: rtol 1e-9 (for the resonance corner brute force at rtol 1e-6, 77 s, agrees with that to 4.4e-6).
CORNERS = {
    "corner: zeta 1, preload -30, rate -1e-3, f = f_nc 7.81":
        (dict(zeta=1.0, preload=-30.0, rate=-1e-3), Vibration(8.0, 7.81)),
    "corner: amplitude 100, f 300, rate -1":
        (dict(rate=-1.0), Vibration(100.0, 300.0)),
}


def bench_corners(wall_limit):
    """One row per corner: wall s (with the estimate), status, method, periods skipped, the
    pull-off against rtol 1e-9 and the message."""
    print(f"\n{'corner':<52}| {'wall s':>7} | {'status':<10}| {'method':<9}| {'skip %':>6} | "
          f"{'rel.err P':>9} | message")
    out = []
    for name, (changes, vb) in CORNERS.items():
        p = DimensionlessParameters(**{**STUDY, **changes})
        pr = Protocol(5.0, 20.0)
        log(f"[{name}] default settings ...")
        w0 = time.perf_counter()
        r = solve(p, pr, vb, SolverOptions(max_wall_seconds=wall_limit))
        wall = time.perf_counter() - w0
        ref = math.nan
        if r.status == Status.DETACHED:
            log(f"[{name}] rtol 1e-9 ...")
            ref = solve(p, pr, vb, SolverOptions(method=r.method.split("(")[0], rtol=1e-9,
                                                 atol=1e-12, error_estimate=False,
                                                 max_wall_seconds=wall_limit)).pull_off
        total = ((r.t_final - pr.vibration_on) / vb.period)
        row = dict(scene=name, wall_s=wall, status=r.status.label, method=r.method,
                   skip_fraction=r.periods_skipped / total if total > 0 else math.nan,
                   pull_off=r.pull_off, reference=ref, rel_error=rel(r.pull_off, ref),
                   message=r.message, load1=os.getloadavg()[0])
        out.append(row)
        print(f"{name:<52}| {wall:>7.3g} | {row['status']:<10}| {r.method:<9}| "
              f"{g(100 * row['skip_fraction'], '.1f'):>6} | {g(row['rel_error'], '+.1e'):>9} | "
              f"{r.message}", flush=True)
    return out


# ---- output ----------------------------------------------------------------------------------
HEADER = (f"{'scene':<14}| {'method':<12}| {'rtol':<6}| {'wall s':>9} | {'s/1000 per':>10} | "
          f"{'rhs evals':>10} | {'per resolv':>10} | {'rel.err P':>9} | {'err ā(t)':>8} | "
          f"{'err F̄k(t)':>9} | {'est.err':>7} | {'ill':<5}| {'est. s':>7} | {'skip %':>6} | "
          f"{'stopped':<11}| notes")


def g(x, fmt):
    return format(x, fmt) if x is not None and isinstance(x, (int, float)) and \
        math.isfinite(x) else "-"


def fmt_row(r):
    wall = ("~" if r.get("extrapolated") else "") + g(r["wall_s"], ".3g")
    per = ("~" if r.get("extrapolated") else "") + g(r["s_per_1000_periods"], ".3g")
    ill = "-" if r.get("ill_conditioned") is None else ("YES" if r["ill_conditioned"] else "no")
    envelope = r.get("skip_fraction") is not None
    skip = g(100 * r["skip_fraction"], ".1f") if envelope else ""
    stopped = (r.get("skipping_stopped") or "-") if envelope else ""
    return (f"{r['scene']:<14}| {r['method']:<12}| {r['rtol']:<6.0e}| {wall:>9} | {per:>10} | "
            f"{r['rhs_evals']:>10} | {g(r['periods_resolved'], '.0f'):>10} | "
            f"{g(r['rel_error'], '+.1e'):>9} | {g(r['err_abar'], '.1e'):>8} | "
            f"{g(r['err_fbar'], '.1e'):>9} | {g(r.get('est_rel'), '.1e'):>7} | {ill:<5}| "
            f"{g(r.get('estimate_wall_s'), '.3g'):>7} | {skip:>6} | {stopped:<11}| "
            f"{r['notes']}")


def ratios(scene, rows):
    """(i) envelope at rtol 1e-6 vs the dopri5 row of closest pull-off error; (ii) envelope vs
    each scipy row per unit simulated time; (iii) envelope vs dopri5 at equal rtol."""
    mine = [r for r in rows if r["scene"] == scene]
    env = next((r for r in mine if r["method"] == "envelope"
                and r["rtol"] == ENVELOPE_DEFAULT_RTOL), None)
    out = dict(scene=scene)
    lines = [f"--- ratios, {scene}:"]
    if env is None or not math.isfinite(env["rel_error"]):
        lines.append("  no detached envelope row at rtol 1e-6")
        return out, lines
    le = math.log10(max(abs(env["rel_error"]), 1e-17))
    dop = [r for r in mine if r["method"] == "dopri5" and math.isfinite(r["rel_error"])]
    if dop:
        best = min(dop, key=lambda r: abs(math.log10(max(abs(r["rel_error"]), 1e-17)) - le))
        ratio = best["wall_s"] / env["wall_s"]
        out.update(envelope_wall_s=env["wall_s"], envelope_rel_error=env["rel_error"],
                   dopri5_rtol=best["rtol"], dopri5_wall_s=best["wall_s"],
                   dopri5_rel_error=best["rel_error"], time_ratio_equal_error=ratio)
        lines.append(f"  (i)  envelope rtol 1e-6: {env['wall_s']:.3g} s, err "
                     f"{env['rel_error']:+.1e}; closest-error dopri5 is rtol {best['rtol']:.0e}: "
                     f"{best['wall_s']:.3g} s, err {best['rel_error']:+.1e}  ->  dopri5/envelope "
                     f"= {ratio:.3g}x")
        same = next((r for r in dop if r["rtol"] == ENVELOPE_DEFAULT_RTOL), None)
        if same:
            out["time_ratio_same_rtol"] = same["wall_s"] / env["wall_s"]
            lines.append(f"  (iii) at equal rtol 1e-6: dopri5/envelope = "
                         f"{same['wall_s'] / env['wall_s']:.3g}x (dopri5 err "
                         f"{same['rel_error']:+.1e})")
    sc = {}
    for r in mine:
        if r["method"].startswith("scipy") and math.isfinite(r["s_per_1000_periods"]):
            q = r["s_per_1000_periods"] / env["s_per_1000_periods"]
            sc[f"{r['method']} {r['rtol']:.0e}"] = q
            bad = "  [run FAILED: detached at onset]" if r["status"] == "detached_at_onset" else ""
            lines.append(f"  (ii) {r['method']} rtol {r['rtol']:.0e}: "
                         f"{'~' if r.get('extrapolated') else ''}{r['s_per_1000_periods']:.3g} "
                         f"s/1000 periods vs envelope {env['s_per_1000_periods']:.3g}  ->  "
                         f"scipy/envelope = {'~' if r.get('extrapolated') else ''}{q:.3g}x{bad}")
    out["scipy_over_envelope_per_period"] = sc
    return out, lines


def clean(obj):
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [clean(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer)):
        return clean(obj.item())
    return obj


def plot(rows, scenes, path):
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        log("matplotlib not importable: no plot")
        return None
    n = len(scenes)
    ncol = 2 if n > 1 else 1
    nrow = math.ceil(n / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(6.2 * ncol, 4.6 * nrow), squeeze=False)
    styles = {"dopri5": ("o-", "C0"), "envelope": ("s-", "C3")}
    for ax, scene in zip(axes.flat, scenes):
        mine = [r for r in rows if r["scene"] == scene]
        for m, (st, c) in styles.items():
            rr = sorted((r for r in mine if r["method"] == m and math.isfinite(r["rel_error"])),
                        key=lambda r: r["rtol"])
            if not rr:
                continue
            x = [max(abs(r["rel_error"]), 1e-16) for r in rr]
            y = [r["wall_s"] for r in rr]
            ax.loglog(x, y, st, color=c, label=m)
            for xi, yi, r in zip(x, y, rr):
                ax.annotate(f"{r['rtol']:.0e}", (xi, yi), textcoords="offset points",
                            xytext=(4, 4), fontsize=7, color=c)
        wrong = []
        for i, r in enumerate(r for r in mine if r["method"].startswith("scipy")):
            lab = f"{r['method']} {r['rtol']:.0e}" + (" (extrap., no P)" if
                                                       r.get("extrapolated") else "")
            if r["status"] == "detached_at_onset":     # a short wrong run: no line to compare
                wrong.append(r["method"])
            elif math.isfinite(r["rel_error"]):
                ax.loglog([max(abs(r["rel_error"]), 1e-16)], [r["wall_s"]], "^",
                          color=f"C{i + 4}", label=lab)
            else:
                ax.axhline(r["wall_s"], ls=":", color=f"C{i + 4}", label=lab)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_title(scene + (f"  ({', '.join(wrong)}: WRONG, detached at onset)"
                              if wrong else ""), fontsize=10)
        ax.set_xlabel("|relative pull-off error|")
        ax.set_ylabel("wall time [s]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    fig.suptitle("vibrosweep work–precision (one solve, compile excluded)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# ---- main ------------------------------------------------------------------------------------
def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default=None, help="subset, e.g. a,c (default a,b,c,d)")
    ap.add_argument("--quick", action="store_true", help="scenes a,c; rtol 1e-6, 1e-8; cap 10 s")
    ap.add_argument("--cap", type=float, default=None, help="wall cap per scipy run [s] (30)")
    ap.add_argument("--ppp", type=int, default=100, help="scipy grid points per period (pull-off)")
    ap.add_argument("--regenerate", action="store_true", help="recompute the references")
    ap.add_argument("--ref-cache", type=Path, default=DEFAULT_REF_CACHE)
    ap.add_argument("--ref-budget", type=float, default=1500.0,
                    help="wall budget of one scene's reference ladder [s]")
    ap.add_argument("--json", type=Path, default=DEFAULT_JSON)
    ap.add_argument("--rtols", default=None,
                    help="comma-separated tolerances, e.g. 1e-4,1e-5,1e-6 (default 1e-5..1e-8)")
    ap.add_argument("--no-scipy", action="store_true", help="skip the scipy baselines")
    ap.add_argument("--corners", action="store_true",
                    help="only the slow corners of issue 16 (default settings, with estimate)")
    ap.add_argument("--corner-wall", type=float, default=120.0,
                    help="wall limit of one corner point [s]")
    ap.add_argument("--methods", default=",".join(METHODS),
                    help="comma-separated, from dopri5,envelope (default both)")
    ap.add_argument("--no-estimate", action="store_true",
                    help="skip the extra solve() with error_estimate for pull_off_error")
    a = ap.parse_args(argv)
    if a.corners:
        print(f"code: {code_version()}; load average at start: {os.getloadavg()[0]:.2f}")
        solve(*TINY, options("envelope", 1e-6))  # compile / load the kernels
        rows = bench_corners(a.corner_wall)
        a.json.parent.mkdir(parents=True, exist_ok=True)
        path = a.json.with_name(a.json.stem + "_corners.json")
        path.write_text(json.dumps(clean(dict(
            date=datetime.datetime.now().isoformat(timespec="seconds"), rows=rows)), indent=1))
        print(f"wrote {path}")
        return
    cap = a.cap if a.cap is not None else (10.0 if a.quick else 30.0)
    keys = (a.scenes.split(",") if a.scenes else (["a", "c"] if a.quick else ["a", "b", "c", "d"]))
    rtols = QUICK_RTOLS if a.quick else RTOLS
    if a.rtols:
        rtols = tuple(float(r) for r in a.rtols.split(","))
    defs = scene_definitions()
    bad = [k for k in keys if k not in defs]
    if bad:
        ap.error(f"--scenes {a.scenes}: unknown {bad}; choose from a,b,c,d")

    a.ref_cache.parent.mkdir(parents=True, exist_ok=True)
    a.json.parent.mkdir(parents=True, exist_ok=True)
    cache = json.loads(a.ref_cache.read_text()) if a.ref_cache.exists() else {}
    print(f"reference cache: {a.ref_cache} (full histories: "
          f"{full_history_path(a.ref_cache, '<scene>')})")
    code = code_version()       # at start, as the package was imported
    print(f"code: {code}")
    print(f"load average at start: {os.getloadavg()[0]:.2f} (2 cores, shared machine); "
          f"scipy cap {cap:g} s; rtols {', '.join(f'{r:.0e}' for r in rtols)}; "
          f"error_estimate option: {HAS_ESTIMATE_OPTION}")

    log("warm-up on a tiny scene ...")
    warm = warm_up(tuple(m for m in a.methods.split(",") if m))
    for m, w in warm.items():
        print(f"warm-up {m:<9}: first call {w['first_s']:.2f} s, second {w['second_s']:.3f} s "
              f"-> compile/cache load ~{w['compile_s']:.2f} s (excluded from all timings)")

    scenes = []
    for k in keys:
        name, p, pr, vb = defs[k]
        ref, full = get_reference(k, name, p, pr, vb, cache, a.regenerate, a.ref_budget,
                                  a.ref_cache)
        a.ref_cache.write_text(json.dumps(clean(cache)))
        if ref["status"] != "detached":
            print(f"[{name}] no reference ({ref['status']}: {ref.get('note')}): scene skipped")
            continue
        vb_used = Vibration(**ref["used"]["vibration"])
        scenes.append(dict(
            key=k, name=name, p=p, pr=pr, vb=vb_used, ref=ref, init=physics.initial_state(p),
            ref_hist=(full if full is not None else
                      {kk: np.asarray(v) for kk, v in ref["history"].items()}),
            ref_hist_kind=("full" if full is not None else "decimated"),
            periods=(ref["t_detach"] - pr.vibration_on) / vb_used.period))

    print()
    for s in scenes:
        ref, vb = s["ref"], s["vb"]
        lad = ", ".join(f"{st['rtol']:.0e}: {st['pull_off']:.10g}" for st in ref["ladder"])
        print(f"[{s['name']}] X={vb.amplitude:.6g} f={vb.frequency:.6g} T={vb.period:.5g}; "
              f"t_on={s['pr'].vibration_on:g} t_u={s['pr'].unloading_start:.6g}; reference P = "
              f"{ref['pull_off']:.10g} at t={ref['t_pull_off']:.6g}, detach t="
              f"{ref['t_detach']:.6g}, {s['periods']:.0f} periods; "
              f"{'converged' if ref['converged'] else 'NOT converged'} (ladder {lad})"
              + (f"; {ref['note']}" if ref.get("note") else "")
              + (f"; {ref['amplitude_note']}" if ref.get("amplitude_note") else "")
              + f"; history {ref['history_rows_kept']}/{ref['history_rows_full']} rows in "
              f"the JSON (its interp. error ā {ref['decimation_error']['mean_radius']:.1e}, "
              f"F̄k {ref['decimation_error']['mean_spring_force']:.1e}); errors measured against "
              f"the {s['ref_hist_kind']} history")

    rows = []
    print()
    print(HEADER, flush=True)

    def emit(r):
        rows.append(r)
        print(fmt_row(r), flush=True)

    methods = tuple(m for m in a.methods.split(",") if m)
    for s in scenes:
        for m in methods:
            for rtol in rtols:
                log(f"[{s['name']}] {m} rtol {rtol:.0e} ...")
                emit(bench_method(s, m, rtol, estimate=not a.no_estimate))
        for m, rtol in (() if a.no_scipy else SCIPY_RUNS):
            log(f"[{s['name']}] scipy {m} rtol {rtol:.0e} (cap {cap:g} s) ...")
            emit(bench_scipy(s, m, rtol, cap, a.ppp))

    ratio_out = []
    print()
    for s in scenes:
        out, lines = ratios(s["name"], rows)
        ratio_out.append(out)
        print("\n".join(lines))
    loads = [r["load1"] for r in rows]
    print(f"\nload average at end: {os.getloadavg()[0]:.2f}; 1-min load during the rows: "
          f"{min(loads, default=math.nan):.1f}-{max(loads, default=math.nan):.1f} "
          "(2 cores: above ~1 the timings are inflated by other processes)")

    meta = dict(date=datetime.datetime.now().isoformat(timespec="seconds"), cap_s=cap,
                quick=a.quick, rtols=list(rtols), load_avg=os.getloadavg(),
                python=sys.version.split()[0], warm_up=warm, code=code,
                ref_cache=str(a.ref_cache),
                error_estimate_option=HAS_ESTIMATE_OPTION)
    refs = {s["name"]: {k: v for k, v in s["ref"].items() if k != "history"} for s in scenes}
    a.json.write_text(json.dumps(clean(dict(meta=meta, references=refs, rows=rows,
                                             ratios=ratio_out)), indent=1))
    print(f"wrote {a.json}")
    png = plot(rows, [s["name"] for s in scenes], a.json.with_suffix(".png"))
    if png:
        print(f"wrote {png}")


if __name__ == "__main__":
    main()
