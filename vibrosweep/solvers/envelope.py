"""Cycle-skipping ("envelope-following") method: run time follows the envelope, not the cycles.

The idea (Petzold 1981, "An efficient numerical method for highly oscillatory ODEs"; the
circuit simulators' "simulate and skip" with a shooting correction; related to stroboscopic
averaging, Calvo, Chartier, Murua & Sanz-Serna 2011): sample the state once per vibration
period, Y_n = y(t_on + n T̃). After the onset transient the sequence is smooth in n and drifts
slowly with the unloading; integrate *it* with large macro-steps, and integrate single periods
at full resolution only to evaluate the period map Φ and where the envelope changes fast.

Phases of one run (each decision is counted in the result):

1. **Onset** — :data:`N_ONSET` periods at full resolution from vibration onset (the brute-force
   kernel, with its moving averages and implicit fallback).
2. **Dwell** — with the spring fixed, Φ does not depend on n and the periodic state is a fixed
   point Z = Φ(Z), found by Newton with the monodromy matrix from the variational equations.
   It is used (the dwell skipped to one period before unloading) only when Newton converged,
   the state is already close to Z (Newton from far away can find another periodic orbit than
   the one the sphere approaches: the resonance has coexisting branches), and the transient,
   decaying like ρ^n with ρ the largest Floquet multiplier modulus, is below the tolerance by the
   end of the dwell: detected, not assumed. Otherwise more of the dwell is integrated and the
   test repeated (:data:`DWELL_TRIES` times, over doubling stretches).
3. **Kink** — unloading starts: full resolution through t̃_u and :data:`N_KINK` more periods.
4. **Macro-steps** — an implicit, BDF-like corrector of order 2: the new node Z at n + H must
   satisfy Φ(Z) = P(n + H + 1), with P the quadratic through the two previous nodes and Z;
   solved by Newton with J = ∂Φ/∂Y − ℓ I (ℓ the Lagrange weight of Z), compiled
   (:func:`vibrosweep.kernel.corrector_newton`), stopping after one update when the run's
   observed quadratic convergence allows (:meth:`_EnvelopeRun.first_update_bound`). The
   predictor is the quadratic through the last three nodes; the predictor–corrector
   difference is the local error estimate that sets H (as in variable-step BDF codes; a
   rejected step is cut by its error's factor, the accepted ones follow Gustafsson's
   predictive controller). An explicit macro-step would be unstable: the dominant multiplier is about −0.85, an envelope eigenvalue near −1.85/T̃.
   The first two steps from the resolved anchor are backward-Euler start-up steps; their
   error does not steer H. When they fail their error test even at two periods, the anchor
   still carries the kink's transient: more periods are resolved and the start-up retried
   (:data:`KINK_EXTENSIONS` times). Φ is evaluated at inner rtol ≤
   :data:`~vibrosweep.solvers.periodic.PERIOD_MAP_MAX_RTOL`, where its monodromy is right.
5. **Tail** — pull-off is a fold of the periodic orbit (a real multiplier → +1). Past
   :data:`MU_SWITCH` the gap follows the fold's square-root law (1 − μ)² ∝ n_f − n, which
   predicts the fold and how much an error at a node is damped before it
   (:meth:`_EnvelopeRun.fold_ahead`); the macro-steps go on while the next node's estimated
   error, so damped, stays below :data:`FOLD_NODE_ERROR` rtol (:meth:`_EnvelopeRun.fold_step`).
   When the largest real multiplier starts above MU_SWITCH (a slow mode), the switch comes once
   its gap to 1 has shrunk by :data:`FOLD_GAP_RATIO`. Then, or when Newton fails, everything
   to detachment is integrated at full resolution, where the maximum of the moving average is found exactly
   as by the brute-force method. If that maximum lies at the very start of the tail, the switch
   came too late: the tail is redone from an earlier node (at most :data:`MAX_REDOS` times),
   then the whole run falls back to brute force.

Where fewer than :data:`SKIP_TARGET` of the periods were skipped, or a phase could not skip
(the dwell's fixed point not captured, the start-up failing, the tail's maximum at its start),
the message says which phase stopped skipping and on what test, and ``skipping_stopped`` of the
result names the phase (:data:`SKIPPING_STOPS`). Why skipping used to switch itself off at
some tolerances, with the measurements: ``docs/methods-envelope.md``.

Limits: the method assumes the pull-off maximum occurs in the fully resolved tail (true on
every scene measured: docs/methods-envelope.md and ``scripts/bench_work_precision.py``); the macro-steps'
own error control is tied to ``rtol`` by :data:`MACRO_RTOL_FACTOR`, which the benchmark
calibrates rather than assumes. Without vibration there is no period and the run is brute
force.
"""
from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from .. import kernel as K
from ..parameters import DimensionlessParameters, Protocol, Vibration
from ..status import PULL_OFF_STATUSES, Status
from .dopri5 import Workspace, result_from_workspace, run_kernel, solve_dopri5, wall_deadline
from .periodic import PeriodMap, StateNorm, describe_failure, fixed_point
from .result import HistoryOptions, PointResult, SolverOptions

#: Periods resolved after vibration onset before the dwell's fixed point is sought.
N_ONSET = 30
#: Dwells shorter than this many periods after the onset are simply integrated.
DWELL_MIN = 20
#: The dwell's fixed point is used only once the state is within this scaled distance of it.
DWELL_CAPTURE = 10.0
#: Periods resolved between attempts to capture the fixed point (doubling each time) ...
DWELL_CHUNK = 30
#: ... and the number of attempts.
DWELL_TRIES = 5
#: Further attempts when those ran out with the state still outside the capture distance:
#: each resolves the periods the transient needs, by Newton's multiplier ρ, to decay to
#: half the capture distance, ln(DWELL_CAPTURE / (2 distance)) / ln ρ (a slow ρ ≈ 0.99 at
#: small amplitudes needs ~700 periods at rtol 1e-9, more than the doubling stretches give).
DWELL_PREDICTED_TRIES = 2
#: Where the dwell's fixed point is not found, responses that repeat every m periods for
#: these m are looked for (_EnvelopeRun.subharmonic) and skipped in cycles of m periods ...
SUBHARMONIC_MULTIPLES = (2, 3, 4)
#: ... when the period-boundary states m periods apart agree within this many macro
#: tolerances (a period-4 orbit on a 3 mm layer: 0.6-2; the one-period difference there
#: is ~10^4).
SUBHARMONIC_MATCH = 10.0
#: Checks for such a response over the dwell (the next ones after DWELL_CHUNK, then doubling
#: stretches of the dwell, which is integrated then anyway).
SUBHARMONIC_TRIES = 4
#: Periods resolved after the unloading kink before macro-steps start.
N_KINK = 15
#: Largest real Floquet multiplier beyond which the rest is resolved (the fold is at +1).
MU_SWITCH = 0.9
#: Past MU_SWITCH the macro-steps go on towards the fold (_EnvelopeRun.fold_step) while the
#: node's estimated error, damped by the fold, stays below this fraction of the inner
#: tolerance ...
FOLD_NODE_ERROR = 0.3
#: ... the fold is at least this many periods ahead, the next macro-step can be at least
#: FOLD_MIN_STEP periods long, and μ is below MU_SWITCH_MAX.
FOLD_MIN_PERIODS = 40.0
FOLD_MIN_STEP = 8.0
#: Nodes before the current one in the square-root law's fit (_EnvelopeRun.fold_ahead).
FOLD_FIT_NODES = 3
MU_SWITCH_MAX = 0.98
#: The error estimate's tail (tail_error_estimate) starts from a checkpoint this many
#: periods before the predicted fold that an error made before it decays by this factor
#: by the fold (_EnvelopeRun.checkpoint_time) ...
CHECKPOINT_DAMPING = 0.1
#: ... at least this many periods before the fold ...
CHECKPOINT_MIN_PERIODS = 20.0
#: ... when the tail's start node carries an estimated error, damped by the fold, below this
#: fraction of the inner tolerance (else from the node, corrected by its error).
CHECKPOINT_NODE_ERROR = FOLD_NODE_ERROR
#: With a multiplier μ0 already above MU_SWITCH at the first node, switch once 1 − μ has
#: shrunk to this fraction of 1 − μ0.
FOLD_GAP_RATIO = 0.5
#: Macro-steps only follow stable orbits whose ringing multipliers (negative or complex: period
#: doubling, slow ringing) lie inside this radius.
MU_ABS_MAX = 0.998
#: Macro-step error tolerance relative to the inner ``rtol`` (30: with the error-based cut of a
#: rejected step and the predictive controller the accepted steps sit closer to the
#: tolerance than with the former cut by 4 at 100; 30 gives back that controller's errors on
#: the bench scenes, at 20–40 % fewer right-hand sides: docs/methods-envelope.md) ...
MACRO_RTOL_FACTOR = 30.0
#: The two start-up (backward-Euler) steps after the kink pass their error test up to this
#: many rtol (the macro tolerance before it became 30 rtol: the kink's transient in their
#: first-order error does not shrink with a tighter test, it only makes the start-up fail, as
#: on the high-frequency scene at rtol 1e-5) ...
STARTUP_RTOL_FACTOR = 100.0
#: ... and the macro tolerance's smallest value: the period map's noise floor (its adaptive step sequence
#: changes from node to node) is ~1e-8 relative; below it the start-up fails at any step.
MACRO_RTOL_MIN = 1e-7
#: Macro-step, in periods, of the two start-up (backward-Euler) steps after the kink.
H_START = 8
#: Largest growth of the macro-step from one step to the next.
MAX_GROWTH = 3.0
#: Newton iterations of the corrector before the macro-step is cut.
NEWTON_ITERATIONS = 6
#: The corrector stops after one update once this many two-update iterations showed their
#: quadratic convergence constant κ ...
KAPPA_OBSERVATIONS = 3
#: ... with this safety factor on the largest κ seen, and iterates fully on every
#: KAPPA_REFRESH-th corrector (_EnvelopeRun.first_update_bound).
KAPPA_SAFETY = 4.0
KAPPA_REFRESH = 6
#: Tail restarts from an earlier node before falling back to brute force.
MAX_REDOS = 2
#: Phases that can stop skipping early (``PointResult.skipping_stopped``; "" when none did).
SKIPPING_STOPS = ("dwell", "start-up", "macro-steps", "multiplier", "tail")
#: A macro-step stop while ringing (complex or negative multipliers) at least this slowly
#: decaying dominates is taken for the ringing's, not the fold's: periods are resolved until
#: it has decayed tenfold, and the macro-steps start again (at most MAX_REANCHORS times).
RINGING_SLOW = 0.98
MAX_REANCHORS = 8
#: Fewer skipped periods than this fraction of the run: the message says why.
SKIP_TARGET = 0.9
#: Times the start-up after the kink is retried from a later anchor (N_KINK · 2^j periods on).
KINK_EXTENSIONS = 4
#: Further retries when those ran out: each resolves the periods the anchor's transient needs,
#: decaying as ρ^n (ρ the largest multiplier modulus of the failed start-up's corrector), to
#: fall to a quarter of the tolerance from the failed test's error, ln(0.25 / error) / ln ρ.
KINK_PREDICTED_EXTENSIONS = 2


def warm_up() -> None:
    """Compile (or load from numba's cache) the period-map kernel with one tiny evaluation."""
    from ..physics import initial_state
    params = DimensionlessParameters(k=0.0774, zeta=0.0317, v0=9.168e-4, alpha=0.531,
                                     preload=-6.547, rate=-1.0)
    ws = Workspace(params, Protocol(0.0, 1.0), Vibration(1.0, 16.0), SolverOptions(),
                   HistoryOptions())
    phi = PeriodMap(ws, SolverOptions())
    y = initial_state(params).y
    phi(y, 0)
    phi(y, 0, replay=True)


_EYE = np.eye(3)


def _lagrange_weights(nodes, x):
    """Weights w_k with P(x) = Σ w_k y_k for the polynomial through (nodes_k, y_k), as a list
    of floats (Python scalars: for the two or three nodes of a macro-step cheaper than an
    array, with the same products in the same order)."""
    weights = []
    for k, nk in enumerate(nodes):
        w = 1.0
        for j, nj in enumerate(nodes):
            if j != k:
                w *= (x - nj) / (nk - nj)
        weights.append(w)
    return weights


def solve_envelope(params: DimensionlessParameters, protocol: Protocol, vibration: Vibration,
                   options: SolverOptions = SolverOptions(),
                   history: HistoryOptions = HistoryOptions(),
                   deadline: float | None = None, tail_record: dict | None = None,
                   drop_gap: float = 0.0) -> PointResult:
    """Cycle-skipping solve of one run (see the module docstring).

    ``deadline`` (a ``time.perf_counter()`` value; default max_wall_seconds from now) is the
    wall-clock limit of the whole run, the brute-force fallback included. ``tail_record``, a
    dict, receives what :func:`tail_error_estimate` needs (the tail's start node and the
    macro-steps' propagated local error there, the tail's checkpoint and drop record) when the
    run detached in its resolved tail; it stays empty when the run fell back to brute force.
    ``drop_gap`` (relative, > 0 with ``tail_record``) is the gap of the tail's drop record:
    the last time the moving average was within drop_gap |P| of its maximum, after which the
    estimate's tail need not run (:func:`tail_error_estimate`)."""
    deadline = wall_deadline(options, deadline)
    if vibration.amplitude == 0.0:
        return replace(solve_dopri5(params, protocol, vibration, options, history, deadline),
                       method="envelope(no vibration: dopri5)")
    wall0 = time.perf_counter()
    run = _EnvelopeRun(params, protocol, vibration, options, history, wall0, deadline,
                       drop_gap if tail_record is not None else 0.0)
    result = run.solve()
    if isinstance(result, _Subharmonic):
        # the response repeats every m periods, not every one: skip cycles of m periods
        note = (f"the response repeats every {result.multiple} periods (a subharmonic): "
                f"cycles of {result.multiple} periods skipped, and the period numbers and "
                f"counts below are of such cycles")
        run = _EnvelopeRun(params, protocol, vibration, options, history, wall0, deadline,
                           drop_gap if tail_record is not None else 0.0, result.multiple)
        run.notes.append(note)
        result = run.solve()
    if tail_record is not None and result is not None and run.tail_start is not None:
        tail_record.update(run.tail_start)
    if result is None:  # the method gave up: brute force within the same deadline, and say so
        res = solve_dopri5(params, protocol, vibration, options, history, deadline)
        return replace(res, method="envelope(fallback: dopri5)",
                       wall_time=time.perf_counter() - wall0,
                       message="; ".join([res.message] + run.notes),
                       skipping_stopped=run.stopped)
    return result


def _unseen_speeds(before, speeds0, speeds1, periods, period):
    """Crack speeds over the ``periods`` periods of a macro-step (node n0 → n1) that no
    resolved period observes, added to those up to n0 (``before``; None: none): the maxima
    of the opening and closing speed are those of the period-map evaluations at the two
    nodes, the time at opening speeds beyond the calibrated range the trapezoid of theirs
    (``speeds0`` None at the resolved anchor: that of n1), the unloading time periods · T̃.
    The orbit drifts slowly between nodes (that is what the macro-step's error test checks),
    so the per-period values are smooth in n. Returns (time beyond, time, max opening,
    max closing), a tuple of floats (cheaper than an array once per macro-step)."""
    tb0, tb1 = (speeds1[0] if speeds0 is None else speeds0[0]), speeds1[0]
    step = (0.5 * (tb0 + tb1) * periods, periods * period,
            max(speeds1[1], -math.inf if speeds0 is None else speeds0[1]),
            max(speeds1[2], -math.inf if speeds0 is None else speeds0[2]))
    if before is None:
        return step
    return (before[0] + step[0], before[1] + step[1], max(before[2], step[2]),
            max(before[3], step[3]))


class _Subharmonic:
    """What :meth:`_EnvelopeRun.solve` returns when the dwell's response repeats every
    ``multiple`` periods: the run is to be made again with that map."""

    def __init__(self, multiple: int):
        self.multiple = multiple


class _EnvelopeRun:
    def __init__(self, params, protocol, vibration, options, history, wall0, deadline,
                 drop_gap=0.0, multiple=1):
        self.params, self.protocol, self.vibration = params, protocol, vibration
        self.options, self.history = options, history
        self.wall0 = wall0
        self.deadline = deadline
        self.ws = Workspace(params, protocol, vibration, options, history)
        # cycles of `multiple` vibration periods (1; m for a period-m response): self.T and
        # the node numbers n below are in those cycles
        self.multiple = multiple
        self.phi = PeriodMap(self.ws, options, multiple)
        self.T = multiple * float(self.ws.period)  # a Python float: n T may overflow, silently
        self.t_on = protocol.vibration_on
        self.t_u = protocol.unloading_start
        self.t_end = self.ws.m[K.M_TEND]
        macro = max(MACRO_RTOL_FACTOR, MACRO_RTOL_MIN / options.rtol)
        self.macro_factor = macro  # the macro tolerance in units of the inner one
        # the start-up's (backward-Euler) steps pass their test up to STARTUP_RTOL_FACTOR
        # rtol, in units of the macro tolerance
        self.startup_limit = max(STARTUP_RTOL_FACTOR, MACRO_RTOL_MIN / options.rtol) / macro
        self.fold = None  # the fold ahead of the tail's start node (fold_ahead), if known
        self.drop_gap = drop_gap  # relative gap of the tail's drop record (kernel.W_TABOVE)
        self.scale = StateNorm(macro * options.rtol, macro * options.atol,
                               vibration.amplitude, vibration.frequency)
        # the corrector's Newton: correctors made, the largest observed ‖dZ2‖/‖dZ1‖² and the
        # number of such observations (first_update_bound)
        self.correctors = 0
        self.updates = np.empty(NEWTON_ITERATIONS)  # ‖dZ‖ of each update (corrector_newton)
        self.kappa = 0.0
        self.kappa_seen = 0
        self.norm = self.scale.packed()  # the same norm, for the compiled corrector
        self.resolved_time = 0.0
        self.skipped_periods = 0.0
        self.macro_steps = 0
        self.macro_rejected = 0
        self.dwell_skipped = 0.0
        self.envelope_rows = []  # (t_mid, abar, Fbar) of period-map evaluations at nodes
        self.notes = []
        self.stopped = ""  # the phase that stopped skipping before the fold ("" if none)
        self.pending_stop = None  # (phase, test, period) where the macro-steps ended early
        self.skipped_at = {}  # node period -> periods skipped by the macro-steps up to it
        # node period -> crack speeds over the macro-steps' periods from the anchor up to it,
        # estimated from the period-map evaluations at the nodes (see _unseen_speeds)
        self.unseen_at = {}
        self.node_speeds = {}  # node period -> (time beyond, max opening, max closing) of Φ
        self.n_kink = 0
        # node period -> estimated state error there (the macro-steps' local error estimates,
        # propagated from node to node by the monodromy matrix raised to the step)
        self.node_error = {}
        self.tail_start = None  # (node, state, maxima before it, error) of the last tail

    # ---------------------------------------------------------------- helpers
    def t(self, n):
        return self.t_on + n * self.T

    def resolve_to(self, t_stop):
        """Full resolution up to t_stop; returns a final Status or None."""
        t_from = self.ws.work[K.W_T]
        if t_stop <= t_from:
            return None
        # the step budget covers the period-map evaluations too
        budget = replace(self.options,
                         max_steps=max(1, self.options.max_steps - int(self.phi.stats[K.P_STEPS])))
        status = run_kernel(self.ws, budget, self.deadline, t_stop)
        self.resolved_time += self.ws.work[K.W_T] - t_from
        return status

    def finish(self, status):
        ws = self.ws
        res = result_from_workspace(ws, status, time.perf_counter() - self.wall0, "envelope")
        periods = (self.resolved_time / self.T + self.phi.evaluations) * self.multiple
        hist = res.history
        if hist is not None and self.history.histories == "averaged" and self.envelope_rows:
            rows = np.array(self.envelope_rows)
            keys = list(hist)
            merged = np.concatenate([np.column_stack([hist[k] for k in keys]), rows])
            merged = merged[np.argsort(merged[:, 0], kind="stable")]
            hist = {k: merged[:, c].copy() for c, k in enumerate(keys)}
        message = res.message
        if self.notes:
            message += "; " + "; ".join(self.notes)
        return replace(res, periods_resolved=periods, history=hist, message=message,
                       n_steps=res.n_steps + int(self.phi.stats[K.P_STEPS]),
                       n_rejected=res.n_rejected + int(self.phi.stats[K.P_REJECTED]),
                       n_rhs=res.n_rhs + int(self.phi.stats[K.P_RHS]),
                       periods_skipped=(self.skipped_periods + self.dwell_skipped)
                       * self.multiple,
                       dwell_skipped=self.dwell_skipped * self.multiple,
                       macro_steps=self.macro_steps,
                       skipping_stopped=self.stopped)

    def over_budget(self):
        """WALL_TIME_LIMIT or STEP_LIMIT when a limit of the run is used up, else None."""
        if time.perf_counter() > self.deadline:
            return Status.WALL_TIME_LIMIT
        if self.phi.stats[K.P_STEPS] + self.ws.iwork[K.I_STEPS] >= self.options.max_steps:
            return Status.STEP_LIMIT
        return None

    # ---------------------------------------------------------------- phases
    def solve(self):
        T, t_on, t_u = self.T, self.t_on, self.t_u
        n_u = math.floor((t_u - t_on) / T)  # last period boundary at or before t_u
        # 1. onset
        n_onset = min(N_ONSET, max(n_u - 1, 0))
        status = self.resolve_to(self.t(n_onset)) if n_onset > 0 else None
        if status is not None:
            return self.finish(status)
        # 2. dwell: try the fixed point, resolving ever longer stretches until it is captured
        n = n_onset
        chunk = DWELL_CHUNK
        reason = None
        n_test = n
        last_try = DWELL_TRIES + DWELL_PREDICTED_TRIES - 1
        for attempt in range(last_try + 1):
            if n_u - 1 - n < DWELL_MIN:
                reason = None  # the rest of the dwell is short: integrating it is cheap
                break
            z, captured, reason, needed = self.dwell_fixed_point(n, n_u - 1)
            n_test = n
            if z is None and not captured and self.multiple == 1:
                # no one-period orbit near the state: a response repeating every m periods?
                # Looked for over the dwell's next stretches, which are integrated anyway
                gap = DWELL_CHUNK
                for _ in range(SUBHARMONIC_TRIES):
                    multiple = self.subharmonic(self.n_resolved(), n_u - 1)
                    if multiple:
                        return _Subharmonic(multiple)
                    n_next = min(self.n_resolved() + gap, n_u - 1)
                    if n_next + 2 * max(SUBHARMONIC_MULTIPLES) > n_u - 1:
                        break
                    status = self.resolve_to(self.t(n_next))
                    if status is not None:
                        return self.finish(status)
                    gap *= 2
            if z is not None:
                self.dwell_skipped = float(n_u - 1 - n)
                self.ws.jump(self.t(n_u - 1), z)
                n = n_u - 1
                break
            if not captured:
                break
            if attempt < DWELL_TRIES:  # the doubling stretches
                step = chunk
            elif needed is not None and attempt < last_try:
                # ... then the predicted ones, when capture is only a question of time
                step = max(needed, DWELL_CHUNK)
                if n + step > n_u - 1 - DWELL_MIN:
                    break  # captured too late to skip anything: the dwell is integrated
            else:
                break
            n_next = min(n + step, n_u - 1)
            status = self.resolve_to(self.t(n_next))
            if status is not None:
                return self.finish(status)
            n, chunk = n_next, 2 * chunk
            if attempt == DWELL_TRIES - 1 and needed is None:
                break  # no predicted tries: the orbit was not found near the state
        if reason is not None and n < n_u - 1:
            self.record_stop("dwell", f"{reason} (at period {n_test}); "
                             f"{n_u - 1 - n} dwell periods integrated")
        # 3. kink: through t_u and N_KINK periods, the last three boundaries kept as nodes
        n_kink = max(n_u + 1 + N_KINK, n + 3)
        self.n_kink = n_kink
        nodes = []
        for m in (n_kink - 2, n_kink - 1, n_kink):
            status = self.resolve_to(self.t(m))
            if status is not None:
                return self.finish(status)
            nodes.append((m, self.ws.y[:3].copy()))
        # 4. macro-steps, 5. tail
        return self.macro_and_tail(nodes)

    def dwell_fixed_point(self, n, n_last):
        """Newton for Z = Φ(Z) with the spring fixed, from the state at period n.

        Returns (Z, True, None, None) when the trajectory has provably converged onto Z by period
        n_last: it is within :data:`DWELL_CAPTURE` of Z (so the linearisation holds: Newton from
        far away may find another periodic orbit than the one the sphere approaches) and the
        transient, decaying as ρ^n with ρ the largest multiplier modulus, is below a tenth of
        the macro tolerance by n_last. Otherwise (None, worth_retrying, the test that failed,
        periods needed): with a stable orbit found but the state still outside the capture
        distance d, the periods ln(DWELL_CAPTURE / (2 d)) / ln ρ until the transient should be
        at half of it, else None."""
        y_start = self.ws.y[:3].copy()
        fp = fixed_point(self.phi, y_start, n, self.scale, 1e-3, NEWTON_ITERATIONS + 2)
        if not fp.converged:
            return None, fp.outcome == "not_converged", (
                f"Newton for the fixed point {describe_failure(fp)}"), None
        z, rho = fp.z, fp.multiplier
        if not rho < 1.0:
            return None, False, f"the periodic orbit is unstable (multiplier {rho:.4g})", None
        distance = self.scale(y_start - z, z)
        if distance > DWELL_CAPTURE:
            needed = (math.ceil(math.log(0.5 * DWELL_CAPTURE / distance) / math.log(rho))
                      if rho > 0 else 1)
            return None, True, (f"the state is not yet captured by the orbit (distance "
                                f"{distance:.3g} > {DWELL_CAPTURE:g} x tolerance)"), needed
        if distance * rho ** (n_last - n) > 0.1:
            return None, False, (f"the transient decays as {rho:.4f}^n, too slowly to be "
                                 "below the tolerance by the end of the dwell"), None
        return z, True, None, None

    def n_resolved(self):
        """The period boundary the full resolution has reached (the workspace's time)."""
        return round((self.ws.work[K.W_T] - self.t_on) / self.T)

    def subharmonic(self, n, n_last):
        """After the dwell's fixed point was not found from period n: the m in
        :data:`SUBHARMONIC_MULTIPLES` with which the state at the period boundaries repeats
        (2 m periods resolved one by one from n, each of the last m states within
        :data:`SUBHARMONIC_MATCH` macro tolerances of the one m periods before it, the
        one-period difference not), or 0. The resolved periods are kept (the run restarts
        from its onset, so they are the restart's to redo)."""
        longest = max(SUBHARMONIC_MULTIPLES)
        if n + 2 * longest > n_last:
            return 0
        states = []
        for k in range(1, 2 * longest + 1):
            if self.resolve_to(self.t(n + k)) is not None:
                return 0
            states.append(self.ws.y[:3].copy())
        last = states[-1]
        if self.scale(last - states[-2], last) <= SUBHARMONIC_MATCH:
            return 0  # a one-period response after all
        for m in SUBHARMONIC_MULTIPLES:
            if all(self.scale(states[-1 - j] - states[-1 - j - m], states[-1 - j])
                   <= SUBHARMONIC_MATCH for j in range(m)):
                return m
        return 0

    def corrector(self, past, n_new, pred, divisor):
        """Newton for Z with Φ(Z) = P(n_new + 1), P through the ``past`` nodes (one or two)
        and (n_new, Z), from the predictor ``pred``; the local error estimate
        (Z − pred)/``divisor`` (compiled: :func:`vibrosweep.kernel.macro_corrector` around
        :func:`vibrosweep.kernel.corrector_newton`; the first evaluation chooses the inner
        steps, the iterations replay them).

        Returns (converged, Z, monodromy, mean ā, mean F̄_k, error in macro tolerances, local
        error estimate, (largest |μ|, ringing |μ|, largest real μ) of
        :func:`vibrosweep.kernel.multipliers`)."""
        phi = self.phi
        z = np.empty(3)
        local = np.empty(3)
        mono = np.empty((3, 3))
        updates = self.updates
        updates.fill(np.nan)
        (n_a, y_a), (n_b, y_b) = past[0], past[-1]
        code, abar, fbar, evaluations, err, top, ring, real = K.macro_corrector(
            pred, len(past), n_a, y_a, n_b, y_b, n_new, divisor, phi.time(n_new),
            phi.time(n_new + 1), phi.m, phi.opts, phi.stats, phi.steps, phi.y, mono,
            self.norm, NEWTON_ITERATIONS, self.first_update_bound(), updates, z, local)
        phi.evaluations += evaluations
        self.correctors += 1
        if code != K.CN_CONVERGED:
            return False, z, None, None, None, 0.0, None, None
        if updates[0] > 0.0 and updates[1] == updates[1]:  # two updates: κ = ‖dZ2‖/‖dZ1‖²
            self.kappa = max(self.kappa, updates[1] / updates[0] ** 2)
            self.kappa_seen += 1
        return True, z, mono, abar, fbar, err, local, (top, ring, real)

    def first_update_bound(self):
        """The ‖dZ‖ up to which the corrector may stop after its first update: Newton on the
        replayed (fixed Runge–Kutta) period map converges quadratically, ‖dZ2‖ ≤ κ ‖dZ1‖², so
        with κ the largest ratio observed in this run (times :data:`KAPPA_SAFETY`) the second
        update would be below the 0.05 of the convergence test when ‖dZ1‖ ≤ sqrt(0.05 / κ).
        0 (the full iteration) until :data:`KAPPA_OBSERVATIONS` such ratios were seen, and on
        every :data:`KAPPA_REFRESH`-th corrector, which keeps κ up to date. Measured on the rig
        grid and the study scene: κ ≤ 5e-3, ‖dZ2‖ ≤ 0.037 with ‖dZ1‖ up to 9; nearly every
        corrector converged in two evaluations, of which the second only confirmed."""
        if self.kappa_seen < KAPPA_OBSERVATIONS or self.correctors % KAPPA_REFRESH == 0:
            return 0.0
        return math.sqrt(0.05 / (KAPPA_SAFETY * max(self.kappa, 1e-12)))

    def macro_and_tail(self, nodes):
        """Macro-steps from the last resolved node, then the tail.

        The resolved node still rings (period-2 or slow complex ringing, |μ| up to ~0.92), so
        it serves only as the anchor of two backward-Euler steps of :data:`H_START` periods,
        whose corrector projects onto the slow manifold (the ringing enters the slope divided
        by H). From then on the corrector is of order 2 over smooth nodes, with the
        predictor–corrector difference as error estimate (a linear predictor while only two
        smooth nodes exist). Where the start-up steps fail the error test even at two
        periods, the anchor's transient is above the tolerance: more periods are resolved
        (:data:`N_KINK` · 2^j, at most :data:`KINK_EXTENSIONS` times) and the start-up is
        retried from the new anchor."""
        ws = self.ws
        best_before_tail = (ws.work[K.W_MAXM], ws.work[K.W_TMAXM], ws.work[K.W_AMAXM])
        anchor = nodes[-1]
        self.skipped_at[anchor[0]] = self.skipped_periods
        self.unseen_at[anchor[0]] = None
        self.node_error[anchor[0]] = np.zeros(3)
        rows_at_anchor = len(self.envelope_rows)
        smooth: list = []
        h = float(H_START)
        mu_first = None
        extensions = 0
        predicted_extensions = 0
        startup_fail = None  # (error, ρ) of the last start-up step that failed at 2 periods
        extended = 0  # periods resolved by the start-up's retries
        reanchors = 0
        ring_last = 0.0  # the slowest ringing multiplier |μ| at the last node, if it dominates
        stop = None  # why the macro-steps ended before the fold, if they did
        rejected_last = False  # the last macro-step attempt failed its error test
        fold_prev = []  # (node, largest real multiplier) of the accepted nodes
        fold_cap = math.inf  # the longest macro-step towards the fold (fold_step)
        accepted_last = None  # (step, error) of the last accepted order-2 step
        while True:
            limit = self.over_budget()
            if limit is not None:
                n_last, y_last = (smooth or [anchor])[-1]
                ws.jump(self.t(n_last), y_last)
                return self.finish(limit)
            n0 = (smooth or [anchor])[-1][0]
            room = math.floor((self.t_end - self.t(n0)) / self.T) - 2
            if room < 2:
                break
            h = min(h, room)
            if stop is not None and len(smooth) >= 2:
                # mid-run stop while a slowly decaying ringing dominates (the fold is a real
                # multiplier): resolve until it has decayed tenfold, then start again
                n_last, y_last = smooth[-1]
                ws.jump(self.t(n_last), y_last, self.unseen_at.get(n_last))
                more = max(N_KINK, math.ceil(math.log(0.1) / math.log(ring_last)))
                reanchors += 1
                nodes = []
                for m in (n_last + more - 2, n_last + more - 1, n_last + more):
                    status = self.resolve_to(self.t(m))
                    if status is not None:
                        return self.finish(status)
                    nodes.append((m, ws.y[:3].copy()))
                self.skipped_at[nodes[-1][0]] = self.skipped_periods
                self.unseen_at[nodes[-1][0]] = None
                # the error of the last node, carried through the resolved periods undamped
                self.node_error[nodes[-1][0]] = self.node_error.get(n_last, np.zeros(3))
                anchor, smooth, h, stop = nodes[-1], [], float(H_START), None
                rows_at_anchor = len(self.envelope_rows)
                best_before_tail = (ws.work[K.W_MAXM], ws.work[K.W_TMAXM], ws.work[K.W_AMAXM])
                continue
            if stop is not None:
                if extensions < KINK_EXTENSIONS:
                    more = N_KINK * 2 ** extensions
                elif (predicted_extensions < KINK_PREDICTED_EXTENSIONS
                      and startup_fail is not None and 1.0 < startup_fail[0]
                      and 0.0 < startup_fail[1] < 1.0):
                    # the doubling stretches ran out: as many periods as the transient, at
                    # the failed test's error and decaying as ρ^n, needs to fall below it
                    predicted_extensions += 1
                    more = max(N_KINK, math.ceil(math.log(0.25 / startup_fail[0])
                                                 / math.log(startup_fail[1])))
                else:
                    break
                # start-up failed: the anchor's transient is above the tolerance; resolve
                # more periods from the anchor (ws is still there) and start again
                startup_fail = None
                extensions += 1
                extended += more
                nodes = []
                for m in (anchor[0] + more - 2, anchor[0] + more - 1, anchor[0] + more):
                    status = self.resolve_to(self.t(m))
                    if status is not None:
                        return self.finish(status)
                    nodes.append((m, ws.y[:3].copy()))
                # a smooth node of the failed start-up is dropped: its periods are resolved
                self.skipped_periods = self.skipped_at[anchor[0]]
                del self.envelope_rows[rows_at_anchor:]
                e_anchor = self.node_error.get(anchor[0], np.zeros(3))
                anchor, smooth, h, mu_first, stop = nodes[-1], [], float(H_START), None, None
                self.skipped_at[anchor[0]] = self.skipped_periods
                self.unseen_at[anchor[0]] = None
                self.node_error[anchor[0]] = e_anchor
                best_before_tail = (ws.work[K.W_MAXM], ws.work[K.W_TMAXM], ws.work[K.W_AMAXM])
                continue
            n_new = n0 + int(round(h))
            if len(smooth) < 2:
                # start-up: backward Euler from the anchor (or the first smooth node); the
                # predictor extrapolates the two-period difference of the resolved nodes,
                # which cancels most of the period-2 ringing
                past = (smooth or [anchor])[-1:]
                (n_a, y_a), (n_b, y_b) = nodes[-3], nodes[-1]
                slope = (y_b - y_a) / (n_b - n_a)
                pred = past[-1][1] + (n_new - past[-1][0]) * slope
            else:
                past = smooth[-2:]
                basis = smooth[-3:]
                pred = (np.array(_lagrange_weights([n for n, _ in basis], n_new))
                        @ np.array([y for _, y in basis]))
            divisor = len(basis) if len(smooth) >= 2 else 2
            ok, z, mono, abar, fbar, err, local, mults = self.corrector(past, n_new, pred,
                                                                        divisor)
            if ok:
                # the start-up's first-order steps are held to the former macro tolerance
                ok = err <= (self.startup_limit if len(smooth) < 2 else 1.0)
            if not ok:
                test = (f"predictor-corrector error {err:.3g} x tolerance" if mono is not None
                        else "Newton of the corrector did not converge")
                self.macro_rejected += 1
                if len(smooth) < 2:  # start-up: down to a 2-period step, then re-anchor
                    if h <= 2.0:
                        stop = ("start-up", f"{test} at a 2-period step")
                        if mono is not None and err > 1.0:
                            startup_fail = (err, float(np.abs(np.linalg.eigvals(mono)).max()))
                    h = max(h / 4.0, 2.0)
                    continue
                # cut by the error's own factor when the corrector converged (order 2: the
                # local error scales as h³), by 4 when Newton failed
                cut = (max(0.2, 0.9 * err ** (-1.0 / 3.0)) if err > 1.0 else 0.25)
                h *= cut
                rejected_last = True
                if h < 2:
                    stop = ("macro-steps", f"{test}; the step cut to {h:.2g} periods")
                    if ring_last > RINGING_SLOW and reanchors < MAX_REANCHORS:
                        continue
                    break
                continue
            mu_abs, ring_abs, mu_top = mults
            if ring_abs > MU_ABS_MAX or mu_abs >= 1:
                # the corrector found an orbit that is (nearly) unstable: a step too long may
                # have landed on another branch; if short steps find it too, the motion the
                # sphere follows is not this period-1 orbit (period doubling, slow ringing)
                self.macro_rejected += 1
                if h <= 2.0 or len(smooth) < 2:
                    self.pending_stop = ("multiplier", f"orbit multiplier |mu| = "
                                         f"{mu_abs:.3f} (limit {MU_ABS_MAX})", n0)
                    break
                h = max(h / 4.0, 2.0)
                continue
            sigma = self.params.max_mean_stress
            if sigma is not None and fbar > 0 and fbar >= sigma * math.pi * abar * abar:
                break  # the strength criterion is met within this step: the tail resolves it
            startup = len(smooth) < 2
            self.macro_steps += 1
            self.skipped_periods += n_new - n0 - 1
            self.skipped_at[n_new] = self.skipped_periods
            stats = self.phi.stats
            speeds = (float(stats[K.P_TBEYOND]), float(stats[K.P_VOPEN]),
                      float(stats[K.P_VCLOSE]))
            self.unseen_at[n_new] = _unseen_speeds(self.unseen_at.get(n0),
                                                   self.node_speeds.get(n0), speeds,
                                                   n_new - n0, self.T)
            self.node_speeds[n_new] = speeds
            smooth.append((n_new, z))
            e_old = self.node_error.get(n0, np.zeros(3))
            e_new = np.empty(3)
            K.propagate_error(mono, n_new - n0, e_old, local, e_new)
            self.node_error[n_new] = e_new
            self.envelope_rows.append((self.t(n_new) + 0.5 * self.T, abar, fbar))
            ring_last = ring_abs
            if ring_last <= max(mu_top, 0.0):
                ring_last = 0.0  # a real multiplier dominates: the stop may be the fold's
            if mu_first is None:
                mu_first = mu_top
            # the fold: a real multiplier on its way to +1. A slow mode that starts near 1
            # (small amplitudes: the radius relaxes over ~100 periods) is followed until the
            # gap 1 − μ has halved.
            if mu_first > MU_SWITCH:
                if mu_top > 1.0 - FOLD_GAP_RATIO * (1.0 - mu_first):
                    break
            elif mu_top > MU_SWITCH:
                fold = self.fold_ahead(fold_prev[-FOLD_FIT_NODES:], n_new, mu_top)
                fold_cap = self.fold_step(fold, n_new, z, mu_top)
                if fold_cap < FOLD_MIN_STEP:
                    self.fold = fold
                    break
            fold_prev.append((n_new, mu_top))
            if not startup:  # the start-up's first-order error does not steer h
                fac = 0.9 * err ** (-1.0 / 3.0) if err > 0 else MAX_GROWTH
                if accepted_last is not None and err > 0:
                    # predictive controller (Gustafsson 1994; Hairer & Wanner II, IV.8): the
                    # error's trend over the last two accepted steps (it grows steadily as the
                    # fold nears, which the plain controller lags behind)
                    h_prev, err_prev = accepted_last
                    fac *= (h / h_prev) * (err_prev / err) ** (1.0 / 3.0)
                accepted_last = (h, err) if err > 0 else None
                # no growth right after a rejection (Hairer, Nørsett & Wanner I, II.4)
                h = h * min(1.0 if rejected_last else MAX_GROWTH, max(0.25, fac))
                h = min(h, fold_cap)
                if h < 2:
                    stop = ("macro-steps", f"the step-size controller asks for {h:.2g} "
                            f"periods (error {err:.3g} x tolerance)")
                    if ring_last > RINGING_SLOW and reanchors < MAX_REANCHORS:
                        continue
                    break
            rejected_last = False
        if reanchors:
            self.notes.append(f"macro-steps restarted {reanchors}x after resolving a slowly "
                              "decaying ringing")
        if extensions:
            self.notes.append(f"start-up after the kink retried {extensions}x, "
                              f"{extended} more periods resolved")
        if stop is not None:
            self.pending_stop = (stop[0], stop[1], n0)
        if len(smooth) < 2:
            # a start-up node carries the first-order step's error (up to the macro tolerance,
            # 100 rtol): with no order-2 node the tail starts from the resolved anchor (ws is
            # still there), and its periods count as resolved
            self.skipped_periods = self.skipped_at[anchor[0]]
            del self.envelope_rows[rows_at_anchor:]
            smooth = []
        return self.tail([anchor] + smooth, best_before_tail)

    def fold_ahead(self, previous, n, mu):
        """The fold ahead of node n by the square-root law, or None.

        Near the fold the largest real multiplier follows (1 − μ)² = c² (n_f − n) (a
        saddle-node of the period map drifting slowly with the unloading). A least-squares
        line through (m, (1 − μ_m)²) of the ``previous`` nodes (m, μ_m) and node n gives the
        slope c² and the fold Δ = (1 − μ)²/c² periods ahead of n. A state error e at node n
        then decays by Π μ = exp(−∫ c sqrt(n_f − m) dm) = exp(−(2/3)(1 − μ) Δ) before the
        fold, and one made Κ periods before the fold by exp(−(2/3) c Κ^(3/2)).

        Returns dict(n, ahead=Δ, c, damping=(2/3)(1 − μ)Δ) or None when fewer than two nodes
        or no falling gap (slope ≤ 0) show such a law."""
        points = [(m, (1.0 - mu_m) ** 2) for m, mu_m in previous if m < n] + [(n, (1.0 - mu) ** 2)]
        if len(points) < 2:
            return None
        xs = np.array([p[0] - n for p in points], dtype=float)
        gs = np.array([p[1] for p in points])
        xm, gm = xs.mean(), gs.mean()
        denominator = float(((xs - xm) ** 2).sum())
        slope = -float(((xs - xm) * (gs - gm)).sum()) / denominator if denominator > 0 else 0.0
        if not slope > 0.0:
            return None
        ahead = (1.0 - mu) ** 2 / slope
        return dict(n=n, ahead=ahead, c=math.sqrt(slope), damping=(2.0 / 3.0) * (1.0 - mu) * ahead)

    def checkpoint_time(self, n_start, y_start):
        """Where the estimate's tail may start instead of the tail's start node n_start: Κ
        periods before the fold the square-root law predicts (:meth:`fold_ahead`), Κ such that
        an error made before it decays by :data:`CHECKPOINT_DAMPING` by the fold,
        Κ = (ln(1/CHECKPOINT_DAMPING) · 3/(2c))^(2/3), at least :data:`CHECKPOINT_MIN_PERIODS`.
        None (the estimate starts at the node) without a fold prediction for n_start, when the
        node's own estimated error (the macro-steps' propagated local errors, in units of the
        inner tolerance) is not damped below :data:`CHECKPOINT_NODE_ERROR` by the fold (the
        estimate must then see it), or when the checkpoint would be less than a period after
        the node."""
        fold = self.fold
        if self.drop_gap <= 0.0 or fold is None or fold["n"] != n_start:
            return None
        error = self.scale(self.node_error.get(n_start, np.zeros(3)), y_start)
        if error * self.macro_factor * math.exp(-fold["damping"]) > CHECKPOINT_NODE_ERROR:
            return None
        lead = max(CHECKPOINT_MIN_PERIODS,
                   (math.log(1.0 / CHECKPOINT_DAMPING) * 1.5 / fold["c"]) ** (2.0 / 3.0))
        periods = fold["ahead"] - lead
        if periods < 1.0:
            return None
        return self.t(n_start) + math.floor(periods) * self.T

    def fold_step(self, fold, n, z, mu):
        """The longest macro-step from node n (state z), whose largest real multiplier μ is
        past :data:`MU_SWITCH`, towards the fold; below :data:`FOLD_MIN_STEP` the macro-steps
        hand over to the resolved tail here.

        The next node must keep the damping of its error by the fold: its estimated error
        e (the macro-steps' propagated local errors, in units of the inner tolerance; each
        step's is about the last's, the macro tolerance) decays by exp(−(2/3) c Δ^(3/2)) over
        the Δ periods to the fold (:meth:`fold_ahead`), which must take it below
        :data:`FOLD_NODE_ERROR`: Δ ≥ (1.5 ln(e / FOLD_NODE_ERROR) / c)^(2/3), and at least
        :data:`FOLD_MIN_PERIODS`. 0 without a square-root law (``fold`` None) or with μ past
        :data:`MU_SWITCH_MAX`."""
        if fold is None or mu >= MU_SWITCH_MAX:
            return 0.0
        error = self.scale(self.node_error.get(n, np.zeros(3)), z) * self.macro_factor
        needed = FOLD_MIN_PERIODS
        if error > FOLD_NODE_ERROR:
            needed = max(needed, (1.5 * math.log(error / FOLD_NODE_ERROR) / fold["c"]) ** (2 / 3))
        return fold["ahead"] - needed

    def tail(self, node_list, best_before_tail):
        ws = self.ws
        for redo in range(MAX_REDOS + 1):
            index = max(len(node_list) - 1 - 2 * redo, 0)
            n_start, y_start = node_list[index]
            t_start = self.t(n_start)
            if t_start > ws.work[K.W_T] or redo > 0:
                ws.work[K.W_MAXM], ws.work[K.W_TMAXM], ws.work[K.W_AMAXM] = best_before_tail
                ws.jump(t_start, y_start, self.unseen_at.get(n_start))
                # the periods after the restart node are resolved now, not skipped
                self.skipped_periods = self.skipped_at.get(n_start, self.skipped_periods)
            # what the estimate's tail (tail_error_estimate) may skip: a checkpoint of the
            # integration shortly before the fold, and the last time the moving average was
            # within drop_gap of its maximum
            ws.opts[K.O_DROP_GAP] = self.drop_gap
            ws.work[K.W_TABOVE:K.W_TABOVE + K.DROP_TIERS] = math.nan
            t_check = self.checkpoint_time(n_start, y_start) if redo == 0 else None
            snapshot = None
            status = None
            if t_check is not None:
                status = self.resolve_to(t_check)
                if status is None:
                    snapshot = ws.snapshot()
            if status is None:
                status = self.resolve_to(math.inf)
            if status == Status.TIME_LIMIT:
                self.judge_stop()
            if status not in PULL_OFF_STATUSES:
                return self.finish(status)
            if ws.work[K.W_TMAXM] > t_start + 2.0 * self.T:
                if snapshot is not None and not ws.work[K.W_TMAXM] > t_check + 2.0 * self.T:
                    snapshot = None  # the maximum came before the checkpoint's window
                self.tail_start = dict(n=n_start, t=t_start, y=np.array(y_start, dtype=float),
                                       best=tuple(best_before_tail),
                                       error=np.array(self.node_error.get(n_start,
                                                                          np.zeros(3))),
                                       snapshot=snapshot, status=status,
                                       drop_gap=self.drop_gap,
                                       pull_off=float(ws.work[K.W_MAXM]),
                                       t_above=[float(t) for t in ws.work[
                                           K.W_TABOVE:K.W_TABOVE + K.DROP_TIERS][::-1]],
                                       t_detach=float(ws.work[K.W_TDET]))
                if redo:
                    self.notes.append(f"tail restarted {redo}x from an earlier node")
                self.judge_stop()
                return self.finish(status)
        self.record_stop("tail", f"the pull-off maximum lies at the start of the resolved tail "
                         f"after {MAX_REDOS} restarts from earlier nodes: brute force")
        return None

    def record_stop(self, phase, test):
        """Say in the message which phase stopped skipping early and on what test; the first
        such phase is the result's ``skipping_stopped``."""
        self.notes.append(f"skipping stopped in the {phase}: {test}")
        if not self.stopped:
            self.stopped = phase

    def judge_stop(self):
        """After detachment: when fewer than :data:`SKIP_TARGET` of the run's periods were
        skipped, say why (message, ``skipping_stopped``): the early end of the macro-steps
        and its test, or, without one, where the resolved periods went."""
        ws = self.ws
        t_det = ws.work[K.W_TDET] if math.isfinite(ws.work[K.W_TDET]) else ws.work[K.W_T]
        total = (t_det - self.t_on) / self.T
        skipped = self.skipped_periods + self.dwell_skipped
        if not (total > 0 and skipped < SKIP_TARGET * total):
            return
        share = f"{100 * skipped / total:.1f} % of {total:.0f} periods skipped"
        if self.pending_stop is not None:
            phase, test, n_stop = self.pending_stop
            after = (t_det - self.t(n_stop)) / self.T
            self.record_stop(phase, f"{test} at period {n_stop}, {after:.0f} periods before "
                             f"the end; resolved from there ({share})")
        elif not self.stopped:
            self.record_stop("macro-steps", f"{share}: {self.macro_steps} macro-steps, the "
                             "rest resolved (onset, dwell, kink, tail)")


def tail_error_estimate(params: DimensionlessParameters, protocol: Protocol,
                        vibration: Vibration, options: SolverOptions, record: dict,
                        deadline: float) -> tuple:
    """The cheap error estimate's solve (``error_estimate = "tail"``): the stretch of the
    resolved tail that decides the pull-off again, at rtol/10 and atol/10 (``record``, filled
    by :func:`solve_envelope`).

    Where it starts:

    - at the tail's checkpoint (``record["snapshot"]``: the whole integrator state Κ periods
      before the fold the square-root law predicts, :meth:`_EnvelopeRun.checkpoint_time`),
      continued at the tighter tolerances. An error the first solve made before the
      checkpoint decays by at least :data:`CHECKPOINT_DAMPING` by the fold, so the
      estimate sees most of the error that reaches the pull-off (measured on the rig: 0.69–0.81
      of the true error at Κ = 40, 0.85–0.91 at 80, the full tail 0.87–0.92;
      docs/methods-envelope.md). Only where the node's own error is damped to below
      :data:`CHECKPOINT_NODE_ERROR` × rtol by the fold;
    - else at the tail's start node, corrected by the estimated state error there: the
      macro-steps' predictor–corrector local error estimates (z − predictor)/(order + 1), each
      carried to the next node by the monodromy matrix raised to the step (the linearised
      period map over the skipped periods). That estimate is of the computed minus the exact
      node: the tail starts from node − error. Its pull-off estimates the exact one, so
      |P − P_tail| sees both the tail's error and the error the node carries into the tail (a
      tail redo from the uncorrected node sees only the first: 200-500x too small on a short
      ζ = 1 scene; docs/methods-envelope.md).

    Where it ends: at detachment, or earlier by the first solve's drop record
    (``record["t_above"]``): the last times t_g its moving average was within g |P| of its
    maximum P, for g from drop_gap/100 to drop_gap in steps of 10^(1/3)
    (:data:`vibrosweep.kernel.DROP_TIERS`). After t_g the first solve's moving
    average stays more than g |P| below P up to detachment. The tighter solve runs to
    t_g + T̃ for the smallest g first; its maximum P' cannot lie later when the two solves'
    moving averages differ there by less than g |P| / 2, which is taken to hold when
    |P − P'| ≤ g |P| / 10 (their difference at the maximum, with a margin of 5 for its growth
    over the stretch after it). Otherwise the run goes on to the next g, and to detachment
    after the last. drop_gap is ten times the bound beyond which an estimate is refused.

    Returns (status, pull-off) of that tail (the first solve's status where it stopped
    before detachment)."""
    tight = replace(options, rtol=max(options.rtol / 10, 1e-14),
                    atol=max(options.atol / 10, 1e-16), error_estimate=False)
    ws = Workspace(params, protocol, vibration, tight, HistoryOptions())
    snapshot = record.get("snapshot")
    if snapshot is not None:
        ws.restore(snapshot)
        ws.opts[K.O_DROP_GAP] = 0.0
    else:
        ws.jump(record["t"], record["y"] - record["error"])
        ws.work[K.W_MAXM], ws.work[K.W_TMAXM], ws.work[K.W_AMAXM] = record["best"]
    period = float(ws.period)
    stops = []  # (t_g + T̃, g) for the drop record's gaps, smallest first
    if record.get("status") == Status.DETACHED:
        tiers = len(record["t_above"])
        for k, t_above in enumerate(record["t_above"]):  # the smallest gap first
            if math.isfinite(t_above) and t_above + period < record["t_detach"]:
                gap = record["drop_gap"] * K.DROP_TIER_RATIO ** (tiers - 1 - k)
                stops.append((t_above + period, gap))
    pull_off = record["pull_off"]
    status = None
    for t_stop, gap in stops:
        if t_stop <= ws.work[K.W_T]:
            continue
        status = run_kernel(ws, tight, deadline, t_stop)
        if status is not None:  # detached (or out of budget) before the stop
            break
        if abs(ws.work[K.W_MAXM] - pull_off) <= 0.1 * gap * abs(pull_off):
            return record["status"], float(ws.work[K.W_MAXM])
    if status is None:
        status = run_kernel(ws, tight, deadline, math.inf)
    peak = float(ws.work[K.W_MAXM])
    return status, (peak if status in PULL_OFF_STATUSES else math.nan)
