"""Solvers of the full model: one front door, :func:`solve`, and a name → method table.

Each method takes (params, protocol, vibration, options, history) and returns a
:class:`PointResult`; none raises for a physical outcome (detachment at onset, time limit,
step collapse): those are statuses.
"""
from __future__ import annotations

import math
import time
from dataclasses import replace

from ..parameters import DimensionlessParameters, Protocol, Vibration
from ..physics import equilibrium_radius, jkr_contact_stiffness
from ..status import Status
from .dopri5 import solve_dopri5, solve_rosenbrock
from .envelope import solve_envelope
from .result import HISTORY_COLUMNS, METHOD_NAMES, HistoryOptions, PointResult, SolverOptions

#: Method name → solver function. "auto" picks per scene.
METHODS = {
    "dopri5": solve_dopri5,
    "rosenbrock": solve_rosenbrock,
    "envelope": solve_envelope,
}


#: "auto" skips cycles only above this multiple of the contact resonance at the preload.
AUTO_RESONANCE_MARGIN = 1.2


def contact_resonance(params: DimensionlessParameters) -> float:
    """Linear contact resonance f̃_nc = sqrt(k̃_c / k̃) at the preload's radius (MODEL.md §4.2)."""
    return math.sqrt(float(jkr_contact_stiffness(equilibrium_radius(params.preload))) / params.k)


def select_method(options: SolverOptions, params: DimensionlessParameters,
                  vibration: Vibration) -> str:
    """The concrete method "auto" stands for in this scene.

    Cycle skipping where the motion settles onto a periodic orbit: with vibration above the
    contact resonance. Below it (f̃ ≤ 1.2 f̃_nc at the preload) the response is often not
    period-1 (period doubling, slow ringing; on the study map the pull-off there moves by
    up to 2 % with the tolerance), and periods are long, so brute force is both the safer and
    the cheap choice. Without vibration there is no period to skip.
    """
    if options.method != "auto":
        return options.method
    if vibration.amplitude > 0 and (
            vibration.frequency > AUTO_RESONANCE_MARGIN * contact_resonance(params)):
        return "envelope"
    return "dopri5"


#: A tolerance change that moves the pull-off by more than this (or 100 rtol), relative,
#: flags the point ill-conditioned.
ILL_CONDITIONED_FLOOR = 1e-4


def _pull_off_cycle(result: PointResult, protocol: Protocol, vibration: Vibration) -> int:
    """Index of the vibration period in which the pull-off maximum lies."""
    if vibration.amplitude == 0:
        return 0
    return math.floor((result.t_pull_off - protocol.vibration_on) / vibration.period)


#: Statuses of the second solve (at rtol/10) that say only that its budget ran out: the error
#: estimate is then missing, which says nothing about the conditioning of the point.
_OUT_OF_BUDGET = (Status.WALL_TIME_LIMIT, Status.STEP_LIMIT)


def solve(params: DimensionlessParameters, protocol: Protocol, vibration: Vibration,
          options: SolverOptions = SolverOptions(),
          history: HistoryOptions = HistoryOptions()) -> PointResult:
    """Run the full model for one (amplitude, frequency) point with the chosen method.

    With ``options.error_estimate`` a detached run is solved again at a tenth of the
    tolerances (no histories): ``pull_off_error`` = |P(rtol) − P(rtol/10)| estimates the error
    of the reported P(rtol), and ``ill_conditioned`` is set when the second solve does not
    detach or the two differ by more than max(100 rtol, 1e-4) relative.

    ``options.max_wall_seconds`` is one deadline for the whole point: the first solve, the
    cycle-skipping method's fallback to brute force and the second solve all stop at it
    (``wall_time`` is the point's total). When the second solve runs out of its budget (the
    deadline or ``max_steps``) the estimate is missing: ``pull_off_error`` stays NaN,
    ``ill_conditioned`` False, the first solve's status and pull-off are kept and the message
    says so.
    """
    name = select_method(options, params, vibration)
    try:
        method = METHODS[name]
    except KeyError:
        raise ValueError(f"unknown solver method {name!r}: choose one of {METHOD_NAMES}") from None
    start = time.perf_counter()
    deadline = start + options.max_wall_seconds
    result = method(params, protocol, vibration, options, history, deadline=deadline)
    if not (options.error_estimate and result.status == Status.DETACHED):
        return result
    if time.perf_counter() >= deadline:
        return replace(result, wall_time=time.perf_counter() - start,
                       message=result.message + "; no error estimate: no wall time left for "
                       "the solve at rtol/10")
    tight = replace(options, rtol=max(options.rtol / 10, 1e-14),
                    atol=max(options.atol / 10, 1e-16), error_estimate=False)
    second = method(params, protocol, vibration, tight, HistoryOptions(), deadline=deadline)
    wall = time.perf_counter() - start
    if second.status in _OUT_OF_BUDGET:
        return replace(result, wall_time=wall,
                       message=result.message + f"; no error estimate: the solve at rtol/10 "
                       f"stopped ({second.status.label}: {second.message})")
    if second.status != Status.DETACHED:
        return replace(result, ill_conditioned=True, wall_time=wall,
                       message=result.message + f"; at rtol/10: {second.message}")
    error = abs(result.pull_off - second.pull_off)
    ill = error > max(100 * options.rtol, ILL_CONDITIONED_FLOOR) * abs(result.pull_off)
    message = result.message
    if ill:
        cycles = (_pull_off_cycle(result, protocol, vibration),
                  _pull_off_cycle(second, protocol, vibration))
        message += (f"; ill-conditioned: pull-off {second.pull_off:.7g} at rtol/10"
                    + (f" (cycle {cycles[1]} instead of {cycles[0]})"
                       if cycles[0] != cycles[1] else ""))
    return replace(result, pull_off_error=error, ill_conditioned=ill, wall_time=wall,
                   message=message)


__all__ = ["solve", "METHODS", "METHOD_NAMES", "SolverOptions", "HistoryOptions", "PointResult",
           "HISTORY_COLUMNS", "select_method"]
