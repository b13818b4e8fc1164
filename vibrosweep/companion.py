"""Companion models of the vibroadhesion model (docs/model.md §4), as plain NumPy/SciPy functions.

Every quantity is dimensionless (docs/model.md §2) and marked ``[-]``: radius ã = a/a_r,
indentation δ̃ = δ/δ_r, force F̃ = F/(π R Δγ0), time t̃ = ω_n t, frequency f̃ = 2π f/ω_n,
spring stiffness k̃ = k/((4/3) E* a_r). Forces are positive when adhesive.

The models, each there to be compared with the full model of :mod:`vibrosweep.solvers`:

1. :func:`solve_high_frequency` — the high-frequency model: the oscillator is ignored and the
   indentation is imposed, δ̃ = δ̄(t̃) + x̃_b(t̃) with δ̄ = δ̃0 + r̃ (t̃ − t̃_u)⁺ (docs/model.md §4.1).
2. :func:`resonance_frequency`, :func:`indentation_amplitude_ratio` — the linearised contact
   resonance (docs/model.md §4.2).
3. :func:`shui_mean_force`, :func:`shui_pull_off`, :func:`shui_large_amplitude_estimate` — the
   force-controlled approximation of Shui et al. (2020) (docs/model.md §4.3).
4. :func:`jkr_curve`, :func:`hertz_curve` — quasi-static reference curves (docs/model.md §4.4).

No files, no printing, no config objects: this module sits beside :mod:`vibrosweep.physics`.

Reference for §4.3: L. Shui, L. Jia, H. Li, J. Guo, Z. Guo, Y. Liu, Z. Liu, X. Chen, "Rapid and
continuous regulating adhesion strength by mechanical micro-vibration", Nat. Commun. 11 (2020),
doi:10.1038/s41467-020-15447-x.
"""
from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from scipy.integrate import LSODA, OdeSolution, Radau
from scipy.interpolate import CubicSpline
from scipy.optimize import brentq, minimize_scalar

from .parameters import DimensionlessParameters, Protocol, Vibration, default_end_time
from .physics import (JKR_PULL_OFF_RADIUS, equilibrium_radius, gent_schultz_rate,
                      gent_schultz_slope, hertz_force, initial_state, jkr_contact_stiffness,
                      jkr_force, jkr_indentation)
from .status import Status

#: The high-frequency run counts as detached when the contact radius falls to this [-]
#: (ã → 0 in finite time once the crack runs away, docs/model.md §3).
DETACHED_RADIUS = 1e-3

#: A contact that would vanish within this fraction of a period (of one time unit without
#: vibration) at its present opening rate counts as detached, as in the full model.
VANISH_FRACTION = 1e-6

#: The message of a high-frequency run stopped by its wall-clock limit.
WALL_LIMIT_MESSAGE = "max_wall_seconds reached"

#: Methods :func:`solve_high_frequency` accepts (scipy.integrate.solve_ivp names).
HIGH_FREQUENCY_METHODS = ("LSODA", "Radau")


# ============================================================================ 1. high frequency
@dataclass(frozen=True)
class HighFrequencyResult:
    """Outcome of one run of the high-frequency model (:func:`solve_high_frequency`); all
    values dimensionless, named as in :class:`vibrosweep.solvers.PointResult`.

    Attributes
    ----------
    status : Status                 DETACHED, DETACHED_AT_ONSET (ã reached 1e-3 before t̃_u),
                                    TIME_LIMIT, WALL_TIME_LIMIT or SOLVER_FAILURE
    message : str                   what happened, one line
    pull_off : float  [-]           max of the one-period moving average F̄_c (NaN unless
                                    DETACHED)
    t_pull_off : float  [-]         t̃ at the end of the window of that maximum
    abar_at_pull_off : float  [-]   ā over that window
    peak_mean_force : float  [-]    max of F̄_c whatever the status
    abar_before_unload, fbar_before_unload : float  [-]
                                    ā and F̄_c over the last period before t̃_u
    t_detach : float  [-]           t̃ when ã reached 1e-3 (NaN if it did not)
    t_final : float  [-]            t̃ where the run ended
    method : str                    "LSODA" or "Radau", the method that produced the result
    n_rhs, n_jac, n_steps : int     work, summed over the attempts
    wall_time : float  [s]          of the whole call
    dense : scipy.integrate.OdeSolution or None   y(t̃) = (ã, ∫F̃_c dt̃, ∫ã dt̃)
    """

    status: Status
    message: str
    pull_off: float = math.nan
    t_pull_off: float = math.nan
    abar_at_pull_off: float = math.nan
    peak_mean_force: float = math.nan
    abar_before_unload: float = math.nan
    fbar_before_unload: float = math.nan
    t_detach: float = math.nan
    t_final: float = math.nan
    method: str = ""
    n_rhs: int = 0
    n_jac: int = 0
    n_steps: int = 0
    wall_time: float = 0.0
    dense: OdeSolution | None = field(default=None, compare=False, repr=False)


def unloading_indentation(t, delta0: float, params: DimensionlessParameters,
                          protocol: Protocol):
    """Mean indentation of the high-frequency model, δ̄(t̃) = δ̃0 + r̃ (t̃ − t̃_u)⁺ [-].

    The indentation itself is imposed (docs/model.md §4.1): unloading moves it at the rate r̃ of
    the spring's upper end, as if the spring were rigid.
    """
    t = np.asarray(t, dtype=float)
    return delta0 + params.rate * np.maximum(t - protocol.unloading_start, 0.0)


def high_frequency_indentation(t: float, params: DimensionlessParameters, vibration: Vibration,
                               protocol: Protocol, delta0: float,
                               mean_indentation: Callable[[float], float] | None = None) -> float:
    """Imposed indentation of the high-frequency model [-] (docs/model.md §4.1)::

        δ̃(t̃) = δ̄(t̃) + x̃_b(t̃),   δ̄(t̃) = δ̃0 + r̃ (t̃ − t̃_u)⁺,
        x̃_b(t̃) = X̃_b sin(f̃ (t̃ − t̃_on)) for t̃ ≥ t̃_on, else 0.

    ``mean_indentation`` (a function of t̃) replaces δ̄, e.g. with the period-averaged position
    of a full-model run (:func:`mean_indentation_from_history`); ``delta0`` is then unused.
    """
    mean = (mean_indentation(t) if mean_indentation is not None
            else delta0 + params.rate * max(t - protocol.unloading_start, 0.0))
    if t >= protocol.vibration_on:
        mean += vibration.amplitude * math.sin(vibration.frequency * (t - protocol.vibration_on))
    return mean


def high_frequency_rhs(t: float, a, params: DimensionlessParameters, vibration: Vibration,
                       protocol: Protocol, delta0: float,
                       mean_indentation: Callable[[float], float] | None = None) -> np.ndarray:
    """Right-hand side of the high-frequency model, dã/dt̃ [-] (docs/model.md §4.1).

    With the imposed δ̃(t̃) of :func:`high_frequency_indentation`,
    G = 3/(8 ã) (ã² − δ̃)² and the Gent–Schultz law of the full model::

        dã/dt̃ = −ṽ0 (G − 1)^(1/α)   if G > 1,      dã/dt̃ = +ṽ0 (1/G − 1)^(1/α)   if G < 1.

    Outside the physical domain (ã ≤ 0 or ã² − δ̃ ≤ 0) it returns NaN, on purpose. The exact
    solution never goes there: the closing speed diverges as G → 0 and keeps ã² − δ̃ > 0. A
    trial state that lands there means the step is too long; a NaN makes the implicit solvers
    reject it (Radau's Newton iteration stops on a non-finite stage and the step is shortened),
    whereas a large finite closing rate would be accepted as if it were physics and make the
    step size collapse (docs/model.md §3, hazards). LSODA does not reject a NaN:
    :func:`solve_high_frequency` watches for it and re-solves with Radau.

    Parameters
    ----------
    t : float  [-]                 t̃
    a : float or array of shape (1,)  [-]   ã
    params : DimensionlessParameters         ṽ0, α, r̃ (k̃ and ζ do not enter)
    vibration, protocol : the base motion and the times t̃_on, t̃_u
    delta0 : float  [-]            δ̃0, the indentation at rest at the preload
    mean_indentation : callable or None      replaces δ̄(t̃) (see above)

    Returns
    -------
    ndarray of shape (1,)  [-]     dã/dt̃
    """
    a = float(np.asarray(a, dtype=float).reshape(-1)[0])
    delta = high_frequency_indentation(t, params, vibration, protocol, delta0, mean_indentation)
    s = a * a - delta
    if not (a > 0.0 and s > 0.0):
        return np.array([math.nan])
    return np.array([gent_schultz_rate(3.0 * s * s / (8.0 * a), params.v0, 1.0 / params.alpha)])


def _augmented_system(params, vibration, protocol, delta0, mean_indentation):
    """RHS and Jacobian of y = (ã, ∫F̃_c dt̃, ∫ã dt̃): the two quadratures give exact
    period averages from the dense output (as the full model's kernel does)."""
    v0, inv_alpha = params.v0, 1.0 / params.alpha

    def delta_of(t):
        return high_frequency_indentation(t, params, vibration, protocol, delta0,
                                          mean_indentation)

    def rhs(t, y):
        a = y[0]
        d = delta_of(t)
        s = a * a - d
        if not (a > 0.0 and s > 0.0):
            return np.array([math.nan, math.nan, math.nan])
        g = 3.0 * s * s / (8.0 * a)
        return np.array([gent_schultz_rate(g, v0, inv_alpha), -a ** 3 + 1.5 * a * s, a])

    def jac(t, y):
        a = y[0]
        d = delta_of(t)
        s = a * a - d
        if not (a > 0.0 and s > 0.0):
            return np.full((3, 3), math.nan)
        g = 3.0 * s * s / (8.0 * a)
        dg_da = 3.0 * s * (3.0 * a * a + d) / (8.0 * a * a)
        return np.array([[gent_schultz_slope(g, v0, inv_alpha) * dg_da, 0.0, 0.0],
                         [1.5 * s, 0.0, 0.0],  # dF̃_c/dã = 1.5 (ã² − δ̃) at fixed δ̃
                         [1.0, 0.0, 0.0]])

    return rhs, jac


@dataclass(frozen=True)
class _Segment:
    """What :func:`_integrate` returns for one protocol segment: the step ends ``ts`` [-] and
    the dense output of each step, where and how it ended, and the work done."""

    ts: list
    interpolants: list
    t_final: float
    y_final: np.ndarray
    detached: bool
    ok: bool
    message: str
    n_rhs: int
    n_jac: int
    n_steps: int


@dataclass(frozen=True)
class _Run:
    """What :func:`_run_high_frequency` returns: the dense output over all segments (None
    without a step), whether it detached, and the work done."""

    dense: OdeSolution | None
    ok: bool
    message: str
    detached: bool
    t_start: float
    t_final: float
    n_rhs: int
    n_jac: int
    n_steps: int


@dataclass(frozen=True)
class _PeriodAverages:
    """What :func:`_period_averages` returns [-]."""

    peak_mean_force: float
    t_pull_off: float
    abar_at_pull_off: float
    abar_before_unload: float
    fbar_before_unload: float


class _LeftDomain(Exception):
    """LSODA asked for the right-hand side outside the physical domain (see
    :func:`high_frequency_rhs`): it would accept the NaN, so the attempt is abandoned."""


_SOLVERS = {"LSODA": LSODA, "Radau": Radau}


def _integrate(rhs, jac, t0, t1, y0, method, rtol, atol, vanish_time, deadline=math.inf):
    """One segment, stepping scipy's solver object with a terminal event at ã = 1e-3.

    The same loop as ``solve_ivp(..., dense_output=True, events=...)``, written out because
    solve_ivp's event location (brentq on the step's interpolant) can raise near the
    finite-time collapse of ã: LSODA's interpolant is its Nordsieck polynomial extrapolated
    back from the step's end and may put ã(t_old) on the wrong side of the threshold. Here the
    crossing is located on the interpolant when it brackets one, else taken at the step's end.
    As in the full model, a contact that would vanish within ``vanish_time`` at its present
    rate (ã/|dã/dt̃| < vanish_time, checked once ã < 0.05) counts as detached there: near
    ã → 0 the opening speed diverges and Radau's step size can collapse before ã reaches 1e-3.

    Past ``deadline`` (a ``time.perf_counter()`` value) the segment stops with ok False and
    the message :data:`WALL_LIMIT_MESSAGE`.

    Returns a :class:`_Segment`.
    """
    if method == "LSODA":
        def fun(t, y):
            value = rhs(t, y)
            if value[0] != value[0]:  # NaN: outside the physical domain
                raise _LeftDomain(f"LSODA evaluated the state outside the physical domain "
                                  f"(a^2 - delta <= 0) at t = {t:.6g}")
            return value
    else:
        fun = rhs
    ts, interpolants = [t0], []
    solver = _SOLVERS[method](fun, t0, np.asarray(y0, dtype=float), t1, rtol=rtol, atol=atol,
                              jac=jac)
    detached, ok, message = False, True, ""
    t_final, y_final = t0, np.asarray(y0, dtype=float)
    try:
        while solver.status == "running":
            if _time.perf_counter() > deadline:
                ok, message = False, WALL_LIMIT_MESSAGE
                break
            t_old = solver.t
            step_message = solver.step()
            if solver.status == "failed":
                ok, message = False, f"{method}: {step_message}"
                break
            if not np.all(np.isfinite(solver.y)):
                ok, message = False, f"the state turned non-finite at t = {solver.t:.6g}"
                break
            interpolant = solver.dense_output()
            t_final, y_final = solver.t, solver.y
            if DETACHED_RADIUS < y_final[0] < 0.05:
                rate = rhs(t_final, y_final)[0]
                if rate < 0 and y_final[0] < -rate * vanish_time:
                    detached = True
            if y_final[0] <= DETACHED_RADIUS:
                detached = True
                if interpolant(t_old)[0] > DETACHED_RADIUS:
                    t_final = brentq(lambda t: interpolant(t)[0] - DETACHED_RADIUS, t_old,
                                     solver.t, xtol=1e-14 * max(1.0, abs(t_old)))
                    y_final = interpolant(t_final)
            ts.append(t_final)
            interpolants.append(interpolant)
            if detached:
                break
    except _LeftDomain as exc:
        ok, message = False, str(exc)
    return _Segment(ts=ts, interpolants=interpolants, t_final=t_final, y_final=y_final,
                    detached=detached, ok=ok, message=message, n_rhs=int(solver.nfev),
                    n_jac=int(solver.njev), n_steps=len(interpolants))


def _run_high_frequency(params, protocol, vibration, rtol, atol, method, mean_indentation,
                        t_end, a0, delta0, deadline=math.inf):
    """Integrate through the protocol's segments (kinks at t̃_on and t̃_u) with one method."""
    rhs, jac = _augmented_system(params, vibration, protocol, delta0, mean_indentation)
    vibrating = vibration.amplitude > 0
    # nothing moves before the first change: the vibration, or without it the unloading
    t_start = protocol.vibration_on if vibrating else protocol.unloading_start
    bounds = [t_start, protocol.unloading_start, t_end] if vibrating else [t_start, t_end]
    bounds = [b for i, b in enumerate(bounds) if i == 0 or b > bounds[i - 1]]
    y = np.array([a0, 0.0, 0.0])
    vanish_time = VANISH_FRACTION * (vibration.period if vibrating else 1.0)
    ts, interpolants = [], []
    n_rhs = n_jac = n_steps = 0
    detached = False
    ok, message = True, ""
    for t0, t1 in zip(bounds[:-1], bounds[1:]):
        segment = _integrate(rhs, jac, t0, t1, y, method, rtol, atol, vanish_time, deadline)
        y, detached, ok, message = (segment.y_final, segment.detached, segment.ok,
                                    segment.message)
        n_rhs, n_jac, n_steps = (n_rhs + segment.n_rhs, n_jac + segment.n_jac,
                                 n_steps + segment.n_steps)
        if segment.interpolants:
            ts.append(np.asarray(segment.ts if not ts else segment.ts[1:]))
            interpolants.extend(segment.interpolants)
        if not ok or detached:
            break
    dense = OdeSolution(np.concatenate(ts), interpolants) if interpolants else None
    t_final = float(dense.t_max) if dense is not None else t_start
    return _Run(dense=dense, ok=ok, message=message, detached=detached, t_start=t_start,
                t_final=t_final, n_rhs=n_rhs, n_jac=n_jac, n_steps=n_steps)


def solve_high_frequency(params: DimensionlessParameters, protocol: Protocol,
                         vibration: Vibration, rtol: float = 1e-8, *, atol: float | None = None,
                         method: str = "LSODA",
                         mean_indentation: Callable[[float], float] | None = None,
                         points_per_period: int = 64, t_end: float | None = None,
                         max_wall_seconds: float = math.inf) -> HighFrequencyResult:
    """Run the high-frequency model (docs/model.md §4.1) through the protocol to detachment.

    The oscillator is ignored and the indentation imposed,
    δ̃(t̃) = δ̃0 + r̃ (t̃ − t̃_u)⁺ + x̃_b(t̃) (:func:`high_frequency_indentation`); ã follows the
    Gent–Schultz law (:func:`high_frequency_rhs`) and the contact force is
    F̃_c = −ã³ + sqrt(6 ã³ G) = −ã³ + (3/2) ã (ã² − δ̃). The pull-off is the maximum over the
    run of the one-period moving average F̄_c(t̃) = (1/T̃) ∫_{t̃−T̃}^{t̃} F̃_c dt̃, T̃ = 2π/f̃
    (without vibration, of F̃_c itself). It starts at rest on the JKR curve at the preload:
    ã0 = :func:`vibrosweep.physics.equilibrium_radius` (F̃_c0), δ̃0 = ã0² − sqrt(8 ã0/3).

    Numerics: scipy's LSODA or Radau (the solver objects behind ``solve_ivp``, stepped here
    so that the event is located robustly, see :func:`_integrate`) on
    y = (ã, ∫F̃_c dt̃, ∫ã dt̃), with an analytic Jacobian, dense output, one segment per
    protocol phase (the kinks at t̃_on and t̃_u are segment ends) and a terminal event at
    ã = :data:`DETACHED_RADIUS`. The moving averages are differences of the dense quadratures
    on a uniform grid of ``points_per_period`` points per period; the largest is refined by a
    bounded scalar search on the dense output. ``method="LSODA"`` (default) switches between
    Adams and BDF by itself and is several times faster than Radau here, but it would accept a
    NaN from a state outside the physical domain instead of rejecting the step: the first such
    evaluation abandons the LSODA attempt and the run is repeated with Radau (whose Newton
    iteration rejects such steps); ``message`` says so.

    The closing phase of every cycle is stiff, so each vibration period takes tens to hundreds
    of steps: the run is far slower per period than the full model's compiled kernel (timings
    in docs/measurements.md); speed is secondary here.

    What it is the limit of: the sphere stops oscillating as f̃ grows, but the mean indentation
    δ̃0 + r̃ (t̃ − t̃_u) is that of a rigid spring (displacement control). On the study rig the
    spring is soft (k̃ ≪ k̃_c ≈ 3, force control), so the model as written is NOT the
    high-frequency limit of the full model there: it unloads far faster in force and its
    pull-off converges in f̃ to a value well above the full model's. Driven with the full
    model's own mean path (``mean_indentation``, :func:`mean_indentation_from_history`) it
    converges to the full model's period-averaged contact force as ~1/f̃²
    (tests/unit/test_companion.py; the numbers are in docs/models.md and
    docs/measurements.md).

    Parameters
    ----------
    params : DimensionlessParameters  ṽ0, α, F̃_c0 (preload) and r̃ enter; k̃ and ζ do not
    protocol : Protocol               t̃_on, t̃_u, t̃_end
    vibration : Vibration             X̃_b [-], f̃ [-]
    rtol : float  [-]                 relative tolerance of solve_ivp
    atol : float or None  [-]         absolute tolerance [default: 1e-3 rtol]
    method : "LSODA" or "Radau"
    mean_indentation : callable t̃ → δ̄ [-], or None
        Replaces δ̃0 + r̃ (t̃ − t̃_u)⁺, e.g. with the period-averaged position of a full-model
        run (:func:`mean_indentation_from_history`); it must equal δ̃0 up to t̃_on.
    points_per_period : int           grid of the moving average (≥ 50)
    t_end : float or None  [-]        time limit [default: protocol.t_end, else
                                      :func:`vibrosweep.parameters.default_end_time`]
    max_wall_seconds : float  [s]     wall-clock limit of the whole call (both attempts)

    Returns
    -------
    HighFrequencyResult
        status, message, the pull-off and the averages around it, t̃_detach, the work done
        and the dense output (see :class:`HighFrequencyResult`).

    References
    ----------
    docs/model.md §4.1 (the model), §3 (the hazard of a state with ã² − δ̃ ≤ 0).
    """
    if method not in HIGH_FREQUENCY_METHODS:
        raise ValueError(f"method = {method!r}: must be one of {HIGH_FREQUENCY_METHODS}")
    if not (isinstance(points_per_period, int) and points_per_period >= 50):
        raise ValueError(f"points_per_period = {points_per_period!r}: must be an integer >= 50")
    if not (0 < rtol < 1):
        raise ValueError(f"rtol = {rtol!r}: must be in (0, 1)")
    atol = 1e-3 * rtol if atol is None else atol
    t_end = default_end_time(params, protocol) if t_end is None else t_end
    start = _time.perf_counter()
    deadline = start + max_wall_seconds
    state = initial_state(params)
    a0, delta0 = state.radius, state.indentation
    run = _run_high_frequency(params, protocol, vibration, rtol, atol, method, mean_indentation,
                              t_end, a0, delta0, deadline)
    messages = []
    used = method
    n_rhs, n_jac, n_steps = run.n_rhs, run.n_jac, run.n_steps
    if not run.ok and method == "LSODA" and run.message != WALL_LIMIT_MESSAGE:
        messages.append(f"LSODA: {run.message}; solved again with Radau")
        used = "Radau"
        run = _run_high_frequency(params, protocol, vibration, rtol, atol, "Radau",
                                  mean_indentation, t_end, a0, delta0, deadline)
        n_rhs, n_jac, n_steps = n_rhs + run.n_rhs, n_jac + run.n_jac, n_steps + run.n_steps
    common = dict(t_final=run.t_final, method=used, dense=run.dense, n_rhs=n_rhs, n_jac=n_jac,
                  n_steps=n_steps)
    if not run.ok or run.dense is None:
        messages.append(f"{used}: {run.message or 'no solution'}")
        status = (Status.WALL_TIME_LIMIT if run.message == WALL_LIMIT_MESSAGE
                  else Status.SOLVER_FAILURE)
        return HighFrequencyResult(status=status, message="; ".join(messages),
                                   wall_time=_time.perf_counter() - start, **common)
    averages = _period_averages(run.dense, run.t_start, run.t_final, params, vibration,
                                protocol, delta0, mean_indentation, points_per_period)
    pull_off, t_detach = math.nan, math.nan
    t_pull_off, abar_at_pull_off = averages.t_pull_off, averages.abar_at_pull_off
    if run.detached:
        t_detach = run.t_final
        if run.t_final <= protocol.unloading_start and vibration.amplitude > 0:
            status = Status.DETACHED_AT_ONSET
            messages.append(f"contact lost at t = {run.t_final:.6g}, before unloading")
        else:
            status = Status.DETACHED
            pull_off = averages.peak_mean_force
            if math.isnan(pull_off):
                messages.append(f"detached at t = {run.t_final:.6g}, within the first "
                                "vibration period: no complete period average, no pull-off")
            else:
                messages.append(f"detached at t = {run.t_final:.6g}; pull-off "
                                f"{pull_off:.7g} at t = {t_pull_off:.6g}")
    else:
        status = Status.TIME_LIMIT
        t_pull_off = abar_at_pull_off = math.nan
        messages.append(f"still in contact at t_end = {t_end:.6g}")
    return HighFrequencyResult(status=status, message="; ".join(messages), pull_off=pull_off,
                               t_pull_off=t_pull_off, abar_at_pull_off=abar_at_pull_off,
                               peak_mean_force=averages.peak_mean_force,
                               abar_before_unload=averages.abar_before_unload,
                               fbar_before_unload=averages.fbar_before_unload,
                               t_detach=t_detach, wall_time=_time.perf_counter() - start,
                               **common)


def _period_averages(dense, t_start, t_final, params, vibration, protocol, delta0,
                     mean_indentation, n):
    """Maximum of the one-period moving average of F̃_c (refined) and the averages before
    unloading, from the dense output of (ã, ∫F̃_c, ∫ã)."""
    tu = protocol.unloading_start
    if vibration.amplitude > 0:
        period = vibration.period
        h = period / n
        m = int(math.floor((t_final - t_start) / h + 1e-9))
        grid = t_start + h * np.arange(m + 1)
        y = dense(grid)
        if m < n:  # not one full period before detachment
            return _PeriodAverages(peak_mean_force=math.nan, t_pull_off=math.nan,
                                   abar_at_pull_off=math.nan, abar_before_unload=math.nan,
                                   fbar_before_unload=math.nan)
        mean_f = (y[1, n:] - y[1, :-n]) / period
        ends = grid[n:]

        def mean_at(t, row):
            return (dense(t)[row] - dense(t - period)[row]) / period
    else:
        period = 0.0
        sample = np.union1d(dense.ts, np.linspace(t_start, t_final, 4001))
        y = dense(sample)
        delta = np.array([high_frequency_indentation(t, params, vibration, protocol, delta0,
                                                     mean_indentation) for t in sample])
        mean_f = -y[0] ** 3 + 1.5 * y[0] * (y[0] ** 2 - delta)
        ends = sample

        def mean_at(t, row):
            a = dense(t)[0]
            if row == 2:
                return a
            d = high_frequency_indentation(t, params, vibration, protocol, delta0,
                                           mean_indentation)
            return -a ** 3 + 1.5 * a * (a * a - d)
    k = int(np.argmax(mean_f))
    best_t, best_f = float(ends[k]), float(mean_f[k])
    lo, hi = ends[max(k - 1, 0)], ends[min(k + 1, ends.size - 1)]
    if hi > lo:
        res = minimize_scalar(lambda t: -mean_at(t, 1), bounds=(lo, hi), method="bounded",
                              options={"xatol": 1e-12 * max(1.0, abs(best_t))})
        if res.success and -res.fun > best_f:
            best_t, best_f = float(res.x), float(-res.fun)
    out = dict(peak_mean_force=best_f, t_pull_off=best_t,
               abar_at_pull_off=float(mean_at(best_t, 2)))
    if period > 0 and tu - period >= t_start - 1e-12 and tu <= t_final:
        out["abar_before_unload"] = float(mean_at(tu, 2))
        out["fbar_before_unload"] = float(mean_at(tu, 1))
    elif tu <= t_final and tu >= t_start:
        a = float(dense(tu)[0])
        d = high_frequency_indentation(tu, params, vibration, protocol, delta0, mean_indentation)
        out["abar_before_unload"] = a
        out["fbar_before_unload"] = -a ** 3 + 1.5 * a * (a * a - d)
    else:
        out["abar_before_unload"] = out["fbar_before_unload"] = math.nan
    return _PeriodAverages(**out)


def period_moving_average(time, values, period: float, t_eval):
    """One-period moving average of sampled values, (1/T) ∫_{t−T}^{t} y dt, at the window
    ends ``t_eval`` [units of ``values``].

    Trapezoidal cumulative integral of (time, values) interpolated linearly; ``t_eval`` must
    lie in [time[0] + T, time[-1]]. For uneven samples such as a raw history of the full model.
    """
    time = np.asarray(time, dtype=float)
    values = np.asarray(values, dtype=float)
    cumulative = np.concatenate([[0.0], np.cumsum(0.5 * (values[1:] + values[:-1])
                                                  * np.diff(time))])
    t_eval = np.asarray(t_eval, dtype=float)
    return (np.interp(t_eval, time, cumulative) - np.interp(t_eval - period, time, cumulative)) \
        / period


def mean_indentation_from_history(time, position, vibration: Vibration, protocol: Protocol,
                                  delta0: float, samples_per_period: int = 16):
    """The slow part of a full-model run's indentation, to drive :func:`solve_high_frequency`.

    In the full model δ̃ = x̃ + x̃_b; the sphere's position x̃ is a slow mean path plus an
    oscillation that vanishes as f̃ grows (the mass cannot follow). Imposing
    δ̃ = x̄(t̃) + x̃_b(t̃), with x̄ the centred one-period moving average of x̃, isolates the one
    assumption of the high-frequency model: that the sphere does not oscillate.

    Parameters
    ----------
    time, position : arrays  [-]   a raw history of the full model (columns ``time``,
                                   ``position``), best with ``raw_stride = 1``
    vibration, protocol            of that run
    delta0 : float  [-]            x̃ at rest, used before the first full period

    Returns
    -------
    callable t̃ → x̄(t̃) [-]: a cubic spline through the centred averages, δ̃0 before t̃_on,
    held at the last value after the last window.
    """
    period = vibration.period
    time = np.asarray(time, dtype=float)
    ends = np.arange(protocol.vibration_on + period, time[-1], period / samples_per_period)
    mean = period_moving_average(time, position, period, ends)
    centres = np.concatenate([[protocol.vibration_on], ends - period / 2])
    spline = CubicSpline(centres, np.concatenate([[delta0], mean]))
    t_first, t_last, last = centres[0], centres[-1], float(mean[-1])

    def mean_indentation(t: float) -> float:
        if t <= t_first:
            return delta0
        if t >= t_last:
            return last
        return float(spline(t))

    return mean_indentation


# ============================================================================ 2. linear resonance
def contact_stiffness_flat_punch(abar):
    """Flat-punch approximation of the contact stiffness, k̃_c ≈ (3/2) ā [-] (docs/model.md §4.2).

    dF/dδ of a flat punch of radius a is 2 E* a; in the units of docs/model.md §2
    (k̃ = k / ((4/3) E* a_r)) that is (3/2) ā. The large-ā limit of
    :func:`vibrosweep.physics.jkr_contact_stiffness`.

    abar : array_like  [-]   mean contact radius ā
    """
    return 1.5 * np.asarray(abar, dtype=float)


def contact_stiffness(abar, flat_punch: bool = False):
    """Contact stiffness k̃_c at the mean radius ā [-]: along the quasi-static JKR curve
    (:func:`vibrosweep.physics.jkr_contact_stiffness`, negative on the unstable branch
    ā < ã*) or its flat-punch approximation (3/2) ā."""
    return contact_stiffness_flat_punch(abar) if flat_punch else jkr_contact_stiffness(abar)


def resonance_frequency(abar, k: float, flat_punch: bool = False):
    """Linear contact resonance f̃_nc = sqrt(k̃_c / k̃) [-] (docs/model.md §2, §4.2).

    The sphere of mass m on the contact stiffness k_c resonates at sqrt(k_c/m) =
    ω_n sqrt(k_c/k); in units of ω_n that is sqrt(k̃_c/k̃) (the spring k ≪ k_c is neglected,
    as in docs/model.md). NaN on the JKR curve's branch ā ≤ ã* = (sqrt(6)/2)^(2/3), unstable under
    force control (there k̃_c < 0, and below ã ≈ 0.55 the formula turns positive again without
    describing an equilibrium), and wherever k̃_c ≤ 0.

    abar : array_like  [-]   mean contact radius ā
    k : float  [-]           spring stiffness k̃
    flat_punch : bool        k̃_c = (3/2) ā instead of the JKR curve's
    """
    abar = np.asarray(abar, dtype=float)
    kc = np.asarray(contact_stiffness(abar, flat_punch), dtype=float)
    stable = (kc > 0) & (flat_punch | (abar > JKR_PULL_OFF_RADIUS))
    return np.where(stable, np.sqrt(np.where(stable, kc, 1.0) / k), np.nan)


def indentation_amplitude_ratio(frequency, abar, k: float, zeta: float,
                                flat_punch: bool = False):
    """Linear indentation amplitude |δ_A / X_b| of the oscillator on the contact stiffness
    [-] (docs/model.md §4.2)::

        |δ_A/X_b| = q² / sqrt((1 − q²)² + (2 ζ_c q)²),   q = f̃/f̃_nc,   ζ_c = ζ/f̃_nc.

    Base excitation of a mass on the contact spring: δ = x + x_b, so the relative motion
    has the q² numerator — 0 far below the resonance (the sphere rides with the base), 1 far
    above (the sphere stands still and the base indents it), 1/(2 ζ_c) at q = 1.

    frequency : array_like  [-]   f̃
    abar : array_like  [-]        mean contact radius ā, for f̃_nc = :func:`resonance_frequency`
    k : float  [-]                k̃
    zeta : float  [-]             ζ of the free oscillator
    """
    fnc = resonance_frequency(abar, k, flat_punch)
    q = np.asarray(frequency, dtype=float) / fnc
    zc = zeta / fnc
    return q ** 2 / np.sqrt((1.0 - q ** 2) ** 2 + (2.0 * zc * q) ** 2)


def indentation_amplitude_ratio_with_spring(frequency, abar, k: float, zeta: float):
    """Small-amplitude |δ_A / X_b| of the full model itself at a frozen contact radius [-]::

        |δ_A/X_b| = |1 − f̃² + 2iζ f̃| / |1 + κ − f̃² + 2iζ f̃|,   κ = k̃_c/k̃ = (3/2) ā / k̃.

    Not a formula of docs/model.md: the linearisation of its equation of motion (§3) about the
    rest state when the crack does not move within a period (ã_A/ā ≪ 1, true once f̃ ≫ ṽ0),
    so that the contact is a flat punch of stiffness ∂F̃_c/∂δ̃ = −(3/2) ā. The sphere sits
    between the spring (top fixed) and the vibrating contact, x̃'' + 2ζ x̃' + x̃ =
    −κ (x̃ + x̃_b). Unlike :func:`indentation_amplitude_ratio` it keeps the spring: it
    resonates near f̃ = sqrt(1 + κ), is 2ζ/κ at f̃ = 1 (the sphere rides with the base on its
    own spring resonance) and tends to the same limit 1 as f̃ → ∞. It is the limit the
    preload study (:mod:`vibrosweep.preload_study`) must reach as X̃_b → 0.

    frequency : array_like  [-]   f̃
    abar : array_like  [-]        mean contact radius ā
    k : float  [-]                k̃
    zeta : float  [-]             ζ
    """
    f = np.asarray(frequency, dtype=float)
    kappa = contact_stiffness_flat_punch(abar) / k
    damping = 2j * zeta * f
    return np.abs((1.0 - f * f + damping) / (1.0 + kappa - f * f + damping))


# ============================================================================ 3. Shui et al.
def shui_vibration_term(abar, amplitude: float, frequency: float, k: float, zeta: float):
    """The vibration term of the Shui et al. (2020) mean force [-]::

        V(ā) = (3/2) f̃² X̃_b ā / sqrt((3ā/(2k̃) − f̃²)² + (2 ζ f̃)²).

    Its maximum over ā is exactly :func:`shui_large_amplitude_estimate` (at
    3ā/(2k̃) = f̃² + 4ζ²); for ā → ∞ it tends to X̃_b k̃ f̃².
    """
    a = np.asarray(abar, dtype=float)
    f = float(frequency)
    return 1.5 * f * f * amplitude * a / np.sqrt((1.5 * a / k - f * f) ** 2
                                                 + (2.0 * zeta * f) ** 2)


def shui_mean_force(abar, amplitude: float, frequency: float, k: float, zeta: float):
    """Mean contact force of the force-controlled approximation of Shui et al. (2020) [-]::

        F̄(ā) = −ā³ + sqrt(6 ā³) + (3/2) f̃² X̃_b ā / sqrt((3ā/(2k̃) − f̃²)² + (2 ζ f̃)²)

    (docs/model.md §4.3, in the units of §2). The first two terms are the quasi-static JKR curve;
    the last, :func:`shui_vibration_term`, the mean adhesive force a linear oscillator on the
    flat-punch contact stiffness adds.

    abar : array_like  [-]   mean contact radius ā > 0
    amplitude : float  [-]   X̃_b
    frequency : float  [-]   f̃
    k : float  [-]           k̃
    zeta : float  [-]        ζ
    """
    a = np.asarray(abar, dtype=float)
    return -a ** 3 + np.sqrt(6.0 * a ** 3) + shui_vibration_term(a, amplitude, frequency, k,
                                                                  zeta)


def shui_pull_off(amplitude: float, frequency: float, k: float, zeta: float,
                  full_output: bool = False):
    """Pull-off of the Shui et al. (2020) approximation, max over ā of :func:`shui_mean_force`
    [-] (docs/model.md §4.3). Without vibration it is the JKR value 3/2.

    Search: F̄(ā) ≤ −ā³ + sqrt(6 ā³) + V_max (V_max = :func:`shui_large_amplitude_estimate`),
    so the maximum lies below ā_hi = max(3, (2 V_max + 3)^(1/3)) (there ā³ − sqrt(6 ā³) ≥ ā³/2);
    F̄ is evaluated on 4001 log-spaced radii in [1e-6 ā_hi, ā_hi] plus 801 radii across the
    resonance peak at 3ā/(2k̃) = f̃² + 4ζ² (its relative width is about 2ζ/f̃, narrower than
    the log grid), and the best point is refined by a bounded scalar search between its
    neighbours. With ζ = 0 and X̃_b > 0 the resonance term is unbounded: returns inf.

    amplitude : float  [-]   X̃_b ≥ 0
    frequency : float  [-]   f̃ > 0
    k : float  [-]           k̃ > 0
    zeta : float  [-]        ζ ≥ 0
    full_output : bool       also return the radius ā of the maximum

    Returns
    -------
    float  [-], or (pull-off, ā) with ``full_output``
    """
    if amplitude < 0 or frequency <= 0 or k <= 0 or zeta < 0:
        raise ValueError(f"shui_pull_off: need amplitude >= 0, frequency > 0, k > 0, zeta >= 0; "
                         f"got {amplitude!r}, {frequency!r}, {k!r}, {zeta!r}")
    resonance = 2.0 * k / 3.0 * (frequency ** 2 + 4.0 * zeta ** 2)
    if amplitude > 0 and zeta == 0:
        return (math.inf, resonance) if full_output else math.inf
    vmax = shui_large_amplitude_estimate(amplitude, frequency, k, zeta)
    a_hi = max(3.0, (2.0 * vmax + 3.0) ** (1.0 / 3.0))
    grid = np.geomspace(1e-6 * a_hi, a_hi, 4001)
    if amplitude > 0 and resonance < a_hi:
        width = 2.0 * k / 3.0 * 2.0 * zeta * frequency  # ā-width where the denominator doubles
        peak = np.linspace(max(resonance - 40 * width, grid[0]),
                           min(resonance + 40 * width, a_hi), 801)
        grid = np.union1d(grid, peak)

    def force(a):
        return shui_mean_force(a, amplitude, frequency, k, zeta)

    values = force(grid)
    i = int(np.argmax(values))
    best_a, best_f = float(grid[i]), float(values[i])
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    res = minimize_scalar(lambda a: -float(force(a)), bounds=(lo, hi), method="bounded",
                          options={"xatol": 1e-14 * max(1.0, best_a)})
    if res.success and -res.fun > best_f:
        best_a, best_f = float(res.x), float(-res.fun)
    return (best_f, best_a) if full_output else best_f


def shui_large_amplitude_estimate(amplitude: float, frequency: float, k: float, zeta: float):
    """Large-amplitude pull-off estimate of Shui et al. (2020), as docs/model.md §4.3 writes it [-]::

        F̄_po ≈ X̃_b k̃ f̃² sqrt(1 + (f̃/(2ζ))²).

    This is the exact maximum over ā of the vibration term alone (:func:`shui_vibration_term`)
    — the JKR terms are neglected — so it grows linearly with X̃_b, vanishes at X̃_b = 0 (it is
    the full :func:`shui_pull_off` that gives 3/2 there) and shui_pull_off/estimate → 1 as
    X̃_b → ∞. Infinite for ζ = 0.

    amplitude : float or array  [-]  X̃_b
    frequency : float or array  [-]  f̃
    k : float  [-]                   k̃
    zeta : float  [-]                ζ
    """
    amplitude = np.asarray(amplitude, dtype=float)
    f = np.asarray(frequency, dtype=float)
    if zeta > 0:
        value = amplitude * k * f ** 2 * np.sqrt(1.0 + (f / (2.0 * zeta)) ** 2)
    else:
        value = np.where(amplitude > 0, math.inf, 0.0) * np.ones_like(f)
    return float(value) if np.ndim(value) == 0 else value


# ============================================================================ 4. reference curves
def jkr_curve(radius, work_ratio: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Quasi-static JKR curve at work ratio G (docs/model.md §4.4): (δ̃, F̃) at the radii ã [-].

    δ̃ = ã² − sqrt(8 ã G/3), F̃ = −ã³ + sqrt(6 ã³ G) (:mod:`vibrosweep.physics`); its maximum
    force is (3/2) G at ã = ã* G^(1/3).
    """
    radius = np.asarray(radius, dtype=float)
    return jkr_indentation(radius, work_ratio), jkr_force(radius, work_ratio)


def hertz_curve(radius) -> tuple[np.ndarray, np.ndarray]:
    """Hertz curve, no adhesion (docs/model.md §4.4): (δ̃ = ã², F̃ = −ã³) at the radii ã [-]."""
    radius = np.asarray(radius, dtype=float)
    return radius ** 2, hertz_force(radius)


def preload_radius(preload: float) -> float:
    """Contact radius at rest on the JKR curve under the preload F̃_c0 [-]
    (:func:`vibrosweep.physics.equilibrium_radius`)."""
    return equilibrium_radius(preload)


__all__ = [
    "DETACHED_RADIUS", "VANISH_FRACTION", "HIGH_FREQUENCY_METHODS", "HighFrequencyResult",
    "unloading_indentation",
    "high_frequency_indentation", "high_frequency_rhs", "solve_high_frequency",
    "period_moving_average", "mean_indentation_from_history",
    "contact_stiffness_flat_punch", "contact_stiffness", "resonance_frequency",
    "indentation_amplitude_ratio", "indentation_amplitude_ratio_with_spring",
    "shui_vibration_term", "shui_mean_force", "shui_pull_off",
    "shui_large_amplitude_estimate", "jkr_curve", "hertz_curve", "preload_radius",
]
