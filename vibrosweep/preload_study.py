"""Preload study: the steady oscillation of the full model at the preload (the resonance picture).

The sphere rests on the JKR curve at the preload F̃_c0; the base vibration is switched on at
t̃ = 0 and the spring's upper end never moves (no unloading). After the start-up transient
the motion settles onto a periodic orbit of period T̃ = 2π/f̃. This module finds that orbit
and measures it:

    ā        = (1/T̃) ∫ ã dt̃ over one steady period            mean contact radius [-]
    ã_A      = (max ã − min ã) / 2                             radius amplitude [-]
    δ̃_A      = (max δ̃ − min δ̃) / 2,  δ̃ = x̃ + x̃_b(t̃)          indentation amplitude [-]
    F̄_k      = (1/T̃) ∫ F̃_k dt̃                                  mean spring reaction [-]

and reports ã_A/ā and δ̃_A/X̃_b, the quantities of the linearised estimate
(:func:`vibrosweep.companion.indentation_amplitude_ratio`, docs/model.md §4.2), beside which they
are plotted.

Method (the periodic-orbit tools of :mod:`vibrosweep.solvers.periodic`, as in the dwell of
:mod:`vibrosweep.solvers.envelope`):

1. :data:`N_START` periods at full resolution from rest (the brute-force kernel, which
   detects a contact lost at vibration onset);
2. Newton on the stroboscopic fixed point Z = Φ(Z), Φ the period map with its monodromy
   matrix from the variational equations, at the requested tolerance. The orbit is accepted
   only when it is stable (ρ < 1, ρ the largest Floquet multiplier modulus) and the sphere's
   state is already within :data:`CAPTURE_RTOL` of Z, where the linearisation holds and the
   state converges onto Z as ρ^n: near the resonance several periodic orbits can coexist,
   and the one reported is the one the sphere reaches from rest, as in an experiment. The
   slow mode is the crack's (ρ can be 0.9999: the mean radius creeps for thousands of
   periods), which is why the limit is solved for rather than integrated to. Otherwise
   twice as many periods are integrated and the test repeated, up to ``max_periods``;
3. one period from Z sampled at :data:`SAMPLES` equally spaced instants (the kernel stops
   exactly at each); the extrema are refined by a parabola through the three samples around
   each (error O((T̃/SAMPLES)³) relative to the amplitude), the means are the kernel's
   quadratures over the period.

A run that never captures the orbit within ``max_periods`` ends with ``time_limit``.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from . import kernel as K
from .parameters import DimensionlessParameters, Protocol, Vibration
from .solvers.dopri5 import Workspace, run_kernel
from .solvers.periodic import PeriodMap, StateNorm, fixed_point
from .solvers.result import HistoryOptions, SolverOptions
from .status import Status

#: Periods integrated from rest before the first fixed-point attempt.
N_START = 30
#: The state must lie within this relative distance of the fixed point to be captured.
CAPTURE_RTOL = 1e-2
#: Samples of the steady period for the extrema.
SAMPLES = 256
#: Newton iterations on the fixed point.
NEWTON_ITERATIONS = 8
#: Default limit of the periods integrated before the orbit counts as not reached.
MAX_PERIODS = 4000


@dataclass(frozen=True)
class SteadyOscillation:
    """The periodic state of the full model at the preload (all values dimensionless).

    Every amplitude and mean is NaN unless ``status`` is ``STEADY``.
    """

    status: Status
    message: str
    mean_radius: float = math.nan             # ā
    radius_amplitude: float = math.nan        # ã_A
    mean_indentation: float = math.nan        # δ̄
    indentation_amplitude: float = math.nan   # δ̃_A
    mean_spring_force: float = math.nan       # F̄_k
    floquet_multiplier: float = math.nan      # ρ = max |μ| of the monodromy matrix
    periods_integrated: float = 0.0           # periods at full resolution before capture
    wall_time: float = 0.0                    # s
    n_steps: int = 0
    n_rhs: int = 0

    @property
    def radius_amplitude_ratio(self) -> float:
        """ã_A / ā [-]."""
        return self.radius_amplitude / self.mean_radius


def _extremum(samples: np.ndarray, largest: bool) -> float:
    """Max (or min) of a periodic signal from equally spaced samples, refined by the parabola
    through the extreme sample and its two (periodic) neighbours."""
    s = samples if largest else -samples
    i = int(np.argmax(s))
    y0, y1, y2 = s[i - 1], s[i], s[(i + 1) % s.size]
    curvature = y0 - 2.0 * y1 + y2
    peak = y1 if curvature >= 0 else y1 - 0.125 * (y2 - y0) ** 2 / curvature
    return float(peak if largest else -peak)


def steady_oscillation(params: DimensionlessParameters, vibration: Vibration,
                       options: SolverOptions = SolverOptions(),
                       max_periods: int = MAX_PERIODS) -> SteadyOscillation:
    """Steady oscillation of the full model at the preload under base vibration (module doc).

    params : DimensionlessParameters  k̃, ζ, ṽ0, α, F̃_c0 enter (the rate r̃ does not)
    vibration : Vibration             X̃_b > 0, f̃ > 0 [-]
    options : SolverOptions           rtol, atol, max_steps, max_wall_seconds of the run
    max_periods : int                 periods integrated at most before ``time_limit``

    Returns a :class:`SteadyOscillation` with status ``STEADY``, ``DETACHED_AT_ONSET`` (the
    vibration alone detached the sphere), ``TIME_LIMIT`` (no periodic state captured within
    ``max_periods``), ``WALL_TIME_LIMIT``, ``STEP_LIMIT`` or ``SOLVER_FAILURE``.
    """
    if not vibration.amplitude > 0:
        raise ValueError("the preload study needs a vibration amplitude > 0")
    if not (isinstance(max_periods, int) and max_periods > N_START):
        raise ValueError(f"max_periods = {max_periods!r}: must be an integer > {N_START}")
    wall0 = time.perf_counter()
    deadline = wall0 + options.max_wall_seconds
    period = vibration.period
    # no unloading within the run: it starts after the last period the study may integrate
    protocol = Protocol(vibration_on=0.0, unloading_start=(max_periods + 2) * period,
                        t_end=(max_periods + 3) * period)
    ws = Workspace(params, protocol, vibration, options, HistoryOptions())
    phi = PeriodMap(ws, options)
    phi.opts[K.O_RTOL], phi.opts[K.O_ATOL] = options.rtol, options.atol

    def work():
        return (int(ws.iwork[K.I_STEPS] + phi.stats[K.P_STEPS]),
                int(ws.iwork[K.I_RHS] + phi.stats[K.P_RHS]))

    def ended(status, message, **values):
        steps, nrhs = work()
        return SteadyOscillation(status, message, wall_time=time.perf_counter() - wall0,
                                 n_steps=steps, n_rhs=nrhs,
                                 periods_integrated=ws.work[K.W_T] / period, **values)

    n, chunk = 0, N_START
    rho = math.nan
    while True:
        n_next = min(n + chunk, max_periods)
        status = run_kernel(ws, options, deadline, n_next * period)
        if status is not None:
            return ended(status, _STATUS_NOTE.get(status, status.label))
        n = n_next
        z, rho, captured = _fixed_point(phi, ws.y[:3].copy(), n, options, vibration)
        if z is not None:
            break
        if n >= max_periods:
            return ended(Status.TIME_LIMIT,
                         f"no periodic state within {max_periods} periods"
                         + (f" (multiplier {rho:.4g})" if math.isfinite(rho) else ""))
        if time.perf_counter() > deadline:
            return ended(Status.WALL_TIME_LIMIT, "solver.max_wall_seconds reached")
        chunk = 2 * chunk if captured else chunk
    n_resolved = ws.work[K.W_T] / period
    sampled = _sample_period(ws, options, deadline, z, n, period, vibration)
    if isinstance(sampled, Status):
        return ended(sampled, _STATUS_NOTE.get(sampled, sampled.label))
    steps, nrhs = work()
    return SteadyOscillation(
        Status.STEADY, f"periodic state after {n_resolved:.0f} periods (multiplier {rho:.4g})",
        floquet_multiplier=rho, periods_integrated=n_resolved,
        wall_time=time.perf_counter() - wall0, n_steps=steps, n_rhs=nrhs, **sampled)


_STATUS_NOTE = {
    Status.DETACHED_AT_ONSET: "the vibration alone detached the sphere at the preload",
    Status.SOLVER_FAILURE: "step size collapsed or state not finite",
    Status.WALL_TIME_LIMIT: "solver.max_wall_seconds reached",
    Status.STEP_LIMIT: "solver.max_steps used up",
}


def _fixed_point(phi: PeriodMap, y_start, n: int, options, vibration):
    """(Z, ρ, worth_retrying): the periodic state at period n, if the sphere is reaching it.

    Z is None unless Newton (:func:`vibrosweep.solvers.periodic.fixed_point`, residual below
    a hundredth of the requested tolerance) converged to a stable orbit (ρ < 1) and the
    present state lies within :data:`CAPTURE_RTOL` of it: there the linearisation holds, so
    the sphere converges onto Z (as ρ^n) — it is the orbit reached from rest, not another one
    Newton found."""
    amp, freq = vibration.amplitude, vibration.frequency
    tolerance = StateNorm(options.rtol, options.atol, amp, freq)
    capture = StateNorm(CAPTURE_RTOL, CAPTURE_RTOL * options.atol / options.rtol, amp, freq)
    fp = fixed_point(phi, y_start, n, tolerance, 1e-2, NEWTON_ITERATIONS)
    if not fp.converged:
        return None, math.nan, fp.outcome == "not_converged"
    z, rho = fp.z, fp.multiplier
    if not rho < 1.0:
        return None, rho, True  # an unstable orbit is not where the sphere goes
    if capture(y_start - z, z) > 1.0:
        return None, rho, True
    return z, rho, True


def _sample_period(ws: Workspace, options, deadline: float, z, n: int, period: float,
                   vibration: Vibration):
    """Integrate one period from the orbit's state Z at period n, sampling it."""
    t0 = n * period
    ws.jump(t0, z)
    m = ws.m
    times = t0 + period * np.arange(1, SAMPLES + 1) / SAMPLES
    radius = np.empty(SAMPLES)
    indentation = np.empty(SAMPLES)
    for s, t in enumerate(times):
        status = run_kernel(ws, options, deadline, t)
        if status is not None:
            return status
        xb = vibration.amplitude * math.sin(vibration.frequency * (t - m[K.M_TON]))
        radius[s] = ws.y[2]
        indentation[s] = ws.y[0] + xb
    # y[3], y[4] hold ∫F̃_k and ∫ã since the jump (ws.jump zeroes them)
    return dict(mean_radius=ws.y[4] / period,
                radius_amplitude=0.5 * (_extremum(radius, True) - _extremum(radius, False)),
                mean_indentation=float(np.mean(indentation)),
                indentation_amplitude=0.5 * (_extremum(indentation, True)
                                             - _extremum(indentation, False)),
                mean_spring_force=ws.y[3] / period)


__all__ = ["SteadyOscillation", "steady_oscillation", "N_START", "CAPTURE_RTOL", "SAMPLES",
           "MAX_PERIODS"]
