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
from ..status import PULL_OFF_STATUSES, Status
from .dopri5 import solve_dopri5, solve_rosenbrock
from .envelope import solve_envelope, tail_error_estimate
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
    """Linear contact resonance f̃_nc = sqrt(k̃_c / k̃) at the preload's radius (docs/model.md §4.2)."""
    lam = params.inverse_layer_thickness
    return math.sqrt(float(jkr_contact_stiffness(equilibrium_radius(params.preload, lam), lam))
                     / params.k)


#: ... and below it too when a run is at least this many vibration periods long (by the
#: lower bound of :func:`estimated_periods`).
AUTO_LONG_RUN_PERIODS = 1e5


def estimated_periods(params: DimensionlessParameters, protocol: Protocol,
                      vibration: Vibration) -> float:
    """A lower bound of a run's vibration periods [-]: the dwell t̃_u − t̃_on plus the
    unloading until the spring's pull has risen from the preload to the quasi-static JKR
    pull-off 3/2, (3/2 − F̃_c0) / (k̃ |r̃|), divided by the period 2π/f̃."""
    if not vibration.amplitude > 0:
        return 0.0
    dwell = max(protocol.unloading_start - protocol.vibration_on, 0.0)
    unloading = (1.5 - params.preload) / (params.k * abs(params.rate))
    return (dwell + unloading) / vibration.period


def select_method(options: SolverOptions, params: DimensionlessParameters,
                  vibration: Vibration, protocol: Protocol | None = None) -> str:
    """The concrete method "auto" stands for in this scene.

    Cycle skipping where the motion settles onto a periodic orbit: with vibration above the
    contact resonance. Below it (f̃ ≤ 1.2 f̃_nc at the preload) the response is often not
    period-1 (period doubling, slow ringing; on the study map the pull-off there moves by
    up to 2 % with the tolerance), and periods are long, so brute force is both the safer and
    the cheap choice — unless the run is long (``protocol`` given and at least
    :data:`AUTO_LONG_RUN_PERIODS` periods by :func:`estimated_periods`): brute force then
    costs minutes, and the cycle-skipping method's own tests (the dwell's capture, the orbit's
    multipliers, the corrector's error) resolve the periods where the orbit is not period-1.
    Without vibration there is no period to skip.
    """
    if options.method != "auto":
        return options.method
    if not vibration.amplitude > 0:
        return "dopri5"
    if vibration.frequency > AUTO_RESONANCE_MARGIN * contact_resonance(params):
        return "envelope"
    if protocol is not None and (estimated_periods(params, protocol, vibration)
                                 >= AUTO_LONG_RUN_PERIODS):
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


#: Further solves, each at a tenth of the previous tolerance, that a point whose first two
#: solves disagree may get before it is judged.
MAX_ESCALATIONS = 2
#: Tightest tolerance an escalation asks for.
ESCALATION_MIN_RTOL = 1e-12


#: The smallest error estimate reported, relative to rtol |P| of the reported solve: two
#: solves (or a tail and its redo) that agree better than a tenth of the tolerance have not
#: resolved the error, which the difference of their pull-offs can then miss by far (random
#: scene 2 of scripts/bench_estimate.py: rtol 1e-6 and 1e-7 agree to 1.5e-8 while both are
#: 7.3e-7 off, the maximum's sampling by the step sequence). With the floor the estimate is
#: within a factor 10 of every true error up to rtol |P|, and over-estimates only errors below
#: 0.01 rtol |P|.
ESTIMATE_FLOOR = 0.1


def tail_drop_gap(rtol: float) -> float:
    """The relative gap of the tail's drop record for a solve at ``rtol``: ten times the bound
    max(100 rtol, :data:`ILL_CONDITIONED_FLOOR`) beyond which the tail estimate is refused
    (:func:`~vibrosweep.solvers.envelope.tail_error_estimate`)."""
    return 10 * max(100 * rtol, ILL_CONDITIONED_FLOOR)


def _estimate(difference: float, rtol: float, pull_off: float) -> float:
    """The reported ``pull_off_error``: the difference of two solves, not below
    :data:`ESTIMATE_FLOOR` rtol |P|."""
    return max(difference, ESTIMATE_FLOOR * rtol * abs(pull_off))


def _agree(a: PointResult, b: PointResult, rtol: float) -> bool:
    """Two detached solves agree when their pull-offs differ by at most
    max(100 rtol, :data:`ILL_CONDITIONED_FLOOR`) relative, rtol the looser of their
    tolerances."""
    return abs(a.pull_off - b.pull_off) <= max(100 * rtol, ILL_CONDITIONED_FLOOR) * abs(a.pull_off)


def solve(params: DimensionlessParameters, protocol: Protocol, vibration: Vibration,
          options: SolverOptions = SolverOptions(),
          history: HistoryOptions = HistoryOptions()) -> PointResult:
    """Run the full model for one (amplitude, frequency) point with the chosen method.

    With ``options.error_estimate`` a detached run is solved again at a tenth of the
    tolerances (no histories): ``pull_off_error`` = |P(rtol) − P(rtol/10)| estimates the error
    of the reported P(rtol), not below :data:`ESTIMATE_FLOOR` rtol |P| (every estimate below
    is floored so). When the two differ by more than max(100 rtol, 1e-4) relative,
    the point is refined before it is judged: solved again at rtol/100, then rtol/1000
    (:data:`MAX_ESCALATIONS`). It is cleared when two refinements in a row agree to that bound
    (three successive solves, each pair at the looser one's rtol): the most accurate solve is
    reported (its pull-off and the values of that run; the histories stay those of the first
    solve), ``pull_off_error`` is the difference of the last two (an upper estimate: it is the
    error of the less accurate one) and ``n_escalations`` says how many further solves were
    made. It is flagged ``ill_conditioned`` when two differences in a row are beyond the bound
    (the pull-off keeps moving: detachment hopping between cycles), when the refinements run
    out (:data:`MAX_ESCALATIONS`, the deadline, ``max_steps``: the message says which), or
    when the solve at rtol/10 does not detach; the first solve is then reported, with
    ``pull_off_error`` the largest difference seen.

    With ``options.error_estimate == "tail"`` and a run the cycle-skipping method ended in its
    resolved tail, the second solve is replaced by the tail alone
    (:func:`~vibrosweep.solvers.envelope.tail_error_estimate`), at rtol/10 from the tail's
    start node corrected by the macro-steps' propagated local error estimate;
    ``pull_off_error`` is the pull-off's change. Only when it is within the bound above (and
    the tail detached) is it reported; otherwise the second solve is made and the point is
    judged and refined exactly as with ``error_estimate = True`` (the message says so). A
    brute-force run (dopri5, rosenbrock, the envelope's fallback) gets the second solve.

    ``options.max_wall_seconds`` is one deadline for the whole point: the first solve, the
    cycle-skipping method's fallback to brute force, the second solve and the escalations all
    stop at it (``wall_time`` is the point's total). When the second solve runs out of its
    budget (the deadline or ``max_steps``) the estimate is missing: ``pull_off_error`` stays
    NaN, ``ill_conditioned`` False, the first solve's status and pull-off are kept and the
    message says so.
    """
    name = select_method(options, params, vibration, protocol)
    try:
        method = METHODS[name]
    except KeyError:
        raise ValueError(f"unknown solver method {name!r}: choose one of {METHOD_NAMES}") from None
    start = time.perf_counter()
    deadline = start + options.max_wall_seconds
    cheap = options.error_estimate == "tail"
    record: dict = {}
    if cheap and method is solve_envelope:
        result = method(params, protocol, vibration, options, history, deadline=deadline,
                        tail_record=record, drop_gap=tail_drop_gap(options.rtol))
    else:
        result = method(params, protocol, vibration, options, history, deadline=deadline)
    if not (options.error_estimate and result.status in PULL_OFF_STATUSES):
        return result
    cheap_note = ""
    if cheap and record and time.perf_counter() < deadline:
        s_tail, p_tail = tail_error_estimate(params, protocol, vibration, options, record,
                                             deadline)
        estimate = abs(p_tail - result.pull_off)
        bound = max(100 * options.rtol, ILL_CONDITIONED_FLOOR) * abs(result.pull_off)
        if s_tail in PULL_OFF_STATUSES and estimate <= bound:
            return replace(result, pull_off_error=_estimate(estimate, options.rtol,
                                                            result.pull_off),
                           wall_time=time.perf_counter() - start)
        # beyond the bound (or a tail that did not detach): full solves decide, as below
        cheap_note = (f"; the tail estimate ({estimate:.3g}) was beyond the bound or the tail "
                      "did not detach: solved again at rtol/10")
        result = replace(result, message=result.message + cheap_note)
    if time.perf_counter() >= deadline:
        return replace(result, wall_time=time.perf_counter() - start,
                       message=result.message + "; no error estimate: no wall time left for "
                       "the solve at rtol/10")

    def tighter(rtol: float, atol: float) -> SolverOptions:
        return replace(options, rtol=max(rtol / 10, 1e-14), atol=max(atol / 10, 1e-16),
                       error_estimate=False)

    tight = tighter(options.rtol, options.atol)
    # no histories in the further solves; the calibrated speed range, for a reported one
    quiet = HistoryOptions(speed_range=history.speed_range)
    second = method(params, protocol, vibration, tight, quiet, deadline=deadline)
    wall = time.perf_counter() - start
    if second.status in _OUT_OF_BUDGET:
        return replace(result, wall_time=wall,
                       message=result.message + f"; no error estimate: the solve at rtol/10 "
                       f"stopped ({second.status.label}: {second.message})")
    if second.status not in PULL_OFF_STATUSES:
        return replace(result, ill_conditioned=True, wall_time=wall,
                       message=result.message + f"; at rtol/10: {second.message}")
    if _agree(result, second, options.rtol):
        return replace(result, pull_off_error=_estimate(abs(result.pull_off - second.pull_off),
                                                        options.rtol, result.pull_off),
                       wall_time=wall)
    # refine before judging: a point is cleared when two refinements in a row agree (three
    # successive solves within the bound), flagged when two differences in a row are beyond
    # it: the pull-off keeps moving. One agreement alone is not enough: where detachment hops
    # between cycles two successive solves can agree by chance (study map, amplitude 7,
    # frequency 4: 11.3518, 11.3474, 11.3474, 11.3519 at rtol 1e-6 ... 1e-9).
    solves = [(options, result), (tight, second)]
    agreements = 0
    note = ""
    while len(solves) - 2 < MAX_ESCALATIONS:
        previous = solves[-1][0]
        if previous.rtol / 10 < ESCALATION_MIN_RTOL:
            note = f"escalation stopped at rtol {previous.rtol:.0e}"
            break
        if time.perf_counter() >= deadline:
            note = "escalation stopped: no wall time left"
            break
        refined_options = tighter(previous.rtol, previous.atol)
        refined = method(params, protocol, vibration, refined_options, quiet,
                         deadline=deadline)
        if refined.status in _OUT_OF_BUDGET:
            note = (f"escalation to rtol {refined_options.rtol:.0e} stopped "
                    f"({refined.status.label})")
            break
        if refined.status not in PULL_OFF_STATUSES:
            note = f"at rtol {refined_options.rtol:.0e}: {refined.message}"
            break
        solves.append((refined_options, refined))
        if _agree(solves[-2][1], refined, previous.rtol):
            agreements += 1
            if agreements == 2:
                break
        elif agreements == 0:
            break  # a second disagreement in a row: it keeps moving
        else:
            agreements = 0
    wall = time.perf_counter() - start
    escalations = len(solves) - 2
    ladder = ", ".join(f"{r.pull_off:.7g} at rtol {o.rtol:.0e}" for o, r in solves)
    (o_last, last), (_, prev) = solves[-1], solves[-2]
    if agreements == 2:
        message = (last.message + cheap_note + f"; refined: {ladder}; reported from the solve "
                   f"at rtol {o_last.rtol:.0e}")
        return replace(last, pull_off_error=_estimate(abs(last.pull_off - prev.pull_off),
                                                      o_last.rtol, last.pull_off),
                       ill_conditioned=False, wall_time=wall, n_escalations=escalations,
                       history=result.history, message=message)
    pulls = [r.pull_off for _, r in solves]
    cycles = [_pull_off_cycle(r, protocol, vibration) for _, r in solves]
    message = (result.message + f"; ill-conditioned: pull-off {ladder}"
               + (f" (cycles {', '.join(map(str, cycles))})" if len(set(cycles)) > 1 else "")
               + (f"; {note}" if note else ""))
    return replace(result, pull_off_error=max(pulls) - min(pulls), ill_conditioned=True,
                   wall_time=wall, n_escalations=escalations, message=message)


__all__ = ["solve", "METHODS", "METHOD_NAMES", "SolverOptions", "HistoryOptions", "PointResult",
           "HISTORY_COLUMNS", "select_method", "estimated_periods", "tail_drop_gap"]
