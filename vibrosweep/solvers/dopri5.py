"""Brute-force methods: every vibration period integrated at full resolution by the compiled
Dormand–Prince 5(4) kernel (with its Rosenbrock fallback), from vibration onset to detachment.

The rest before vibration onset is skipped: the initial state is an exact equilibrium of the
model (G = 1, x̃'' = 0), so nothing happens until t̃_on (or until t̃_u without vibration).
"""
from __future__ import annotations

import math
import time

import numpy as np

from .. import kernel as K
from ..parameters import DimensionlessParameters, Protocol, Vibration, default_end_time
from ..physics import LAW_CODES, initial_state, law_pole
from ..status import PULL_OFF_STATUSES, Status
from .result import HISTORY_COLUMNS, HistoryOptions, PointResult, SolverOptions

#: Accepted steps per kernel call; between calls the driver checks the wall clock.
CHUNK_STEPS = 50_000
_HIST_MODES = {"none": K.HIST_NONE, "averaged": K.HIST_AVERAGED, "raw": K.HIST_RAW}


def model_array(params: DimensionlessParameters, protocol: Protocol, vibration: Vibration,
                spring_top0: float) -> np.ndarray:
    """Pack the model for the kernel (layout ``kernel.M_*``)."""
    m = np.zeros(K.MODEL_SIZE)
    m[K.M_K] = params.k
    m[K.M_ZETA] = params.zeta
    m[K.M_V0] = params.v0
    m[K.M_INV_ALPHA] = 1.0 / params.alpha
    m[K.M_XB] = vibration.amplitude
    m[K.M_FREQ] = vibration.frequency
    m[K.M_TON] = protocol.vibration_on
    m[K.M_TU] = protocol.unloading_start
    m[K.M_XK0] = spring_top0
    m[K.M_RATE] = params.rate
    m[K.M_TEND] = default_end_time(params, protocol)
    m[K.M_PERIOD] = vibration.period if vibration.amplitude > 0 else 0.0
    m[K.M_LAYER] = params.inverse_layer_thickness
    m[K.M_LAW] = LAW_CODES[params.law]
    m[K.M_CRIT_SPEED] = math.inf if params.critical_speed is None else params.critical_speed
    m[K.M_MAX_TOUGH] = law_pole(params.law, params.v0, params.alpha, params.critical_speed,
                                params.max_toughening)
    m[K.M_MAX_STRESS] = math.inf if params.max_mean_stress is None else params.max_mean_stress
    return m


class Workspace:
    """The kernel's in-place state for one run: state vector, stages, counters, buffers.

    The one-period moving average M(t̃) = (1/T̃) ∫_{t̃−T̃}^{t̃} F̃_k dt̃ (and that of ã) is defined
    at every t̃ ≥ t̃_on, also within the first period of vibration: before vibration onset the
    sphere sits at rest at the preload (docs/model.md §3: the run starts from the fully relaxed
    state, an exact equilibrium; the protocol holds it there during the relaxation wait), so
    a window that reaches back before t̃_on is completed with that constant rest state,
    F̃_k = F̃_c0 and ã = ã0. This is what a load cell read through a one-period moving average
    shows. It is seeded as a ring node at t̃_on − T̃ with the quadratures' values −F̃_c0 T̃ and
    −ã0 T̃: between two nodes with equal slopes the kernel's cubic Hermite interpolant is exactly
    the constant rest state's linear integral. (After a jump of the cycle-skipping method
    there is no such rest state: :meth:`jump` restarts the window empty.)
    """

    def __init__(self, params, protocol, vibration, options: SolverOptions,
                 history: HistoryOptions, implicit_only: bool = False):
        init = initial_state(params)
        self.init = init
        self.m = model_array(params, protocol, vibration, init.spring_top)
        self.period = self.m[K.M_PERIOD]
        vibrating = self.period > 0
        t0 = protocol.vibration_on if vibrating else protocol.unloading_start
        f0 = params.preload  # spring reaction at rest equals the contact force
        self.y = np.array([init.indentation, 0.0, init.radius, 0.0, 0.0])
        self.k = np.zeros((7, 5))
        self.opts = np.zeros(K.OPTIONS_SIZE)
        self.opts[K.O_RTOL] = options.rtol
        self.opts[K.O_ATOL] = options.atol
        self.opts[K.O_HIST_MODE] = _HIST_MODES[history.histories]
        self.opts[K.O_RAW_MAX] = history.raw_max_samples
        self.opts[K.O_IMPLICIT_ONLY] = 1.0 if implicit_only else 0.0
        speed_range = history.speed_range  # calibrated opening speeds [a_r omega_n]
        self.opts[K.O_SPEED_HI] = math.inf if speed_range is None else speed_range[1]
        self.work = np.full(K.WORK_SIZE, math.nan)
        self.work[K.W_T] = t0
        self.work[K.W_H] = self.period / 100.0 if vibrating else 1e-2
        self.work[K.W_MAXM] = -math.inf
        self.work[K.W_TSTOP] = math.inf
        # the moving-average window may reach back to t0 − T̃: the rest before onset
        self.work[K.W_WSTART] = t0 - self.period
        self.work[K.W_BLOCK_T] = t0
        self.work[K.W_BLOCK_IF] = 0.0
        self.work[K.W_BLOCK_IA] = 0.0
        if t0 == protocol.unloading_start:
            self.work[K.W_ABAR_U] = init.radius
            self.work[K.W_FBAR_U] = f0
        self.iwork = np.zeros(K.IWORK_SIZE, dtype=np.int64)
        self.iwork[K.I_RAW_STRIDE] = history.raw_stride
        self.ring = np.empty((1024, K.RING_COLS))
        self.steps = np.empty((K.STEP_RECORD, 3))  # the kernel's record of accepted steps
        if vibrating:
            # rest node one period before onset (see the class docstring); the integrals are 0
            # at t0, so ∫_{t0−T̃}^{t0} F̃_k dt̃ = F̃_c0 T̃ puts the node at −F̃_c0 T̃; at rest
            # ã' = 0, so ∫ã'² dt̃ is 0 at both nodes
            period = float(self.period)  # Python floats: a period beyond ~1e300 overflows
            rest = (0.0,) * (K.RING_COLS - 5)  # ã' = 0: no crack motion, nothing observed
            self.ring[0] = (t0 - period, -f0 * period, f0, -init.radius * period, init.radius,
                            *rest)
            self.ring[1] = (t0, 0.0, f0, 0.0, init.radius, *rest)
            self.iwork[K.I_RING_N] = 2
        else:
            self.ring[0] = (t0, 0.0, f0, 0.0, init.radius, *(0.0,) * (K.RING_COLS - 5))
            self.iwork[K.I_RING_N] = 1
        self.history_mode = history.histories
        if history.histories == "raw":
            self.hist = np.empty((history.raw_max_samples + 1, K.HIST_RAW_COLS))
        elif history.histories == "averaged":
            self.hist = np.empty((4096, K.HIST_AVG_COLS))
        else:
            self.hist = np.empty((0, 1))
        self.t_start = t0

    def jump(self, t: float, y3, unseen=None) -> None:
        """Restart full resolution at (t, y3) after skipped periods: the moving-average window
        and the history blocks start afresh at t; maxima found so far are kept. The running
        crack-speed diagnostics carry over from the newest node, with ``unseen`` (time beyond
        the calibrated speed, unloading time, max opening, max closing speed: the skipped
        periods' estimate; None: none) added, or, after detachment (a tail restart), from the
        last pull-off maximum (which holds the skipped periods' estimate already)."""
        if math.isfinite(self.work[K.W_TDET]):
            running = [self.work[s] for s in (K.W_VOPEN, K.W_VCLOSE, K.W_TBEYOND, K.W_TOBS)]
        else:
            last = self.ring[int(self.iwork[K.I_RING_N]) - 1]
            running = [last[c] for c in (K.R_VOPEN, K.R_VCLOSE, K.R_TBEYOND, K.R_TOBS)]
            if unseen is not None:
                running = [max(running[0], unseen[2]), max(running[1], unseen[3]),
                           running[2] + unseen[0], running[3] + unseen[1]]
        self.y[:3] = y3
        self.y[3:] = 0.0
        self.work[K.W_T] = t
        self.work[K.W_WSTART] = t
        self.work[K.W_BLOCK_T] = t
        self.work[K.W_BLOCK_IF] = 0.0
        self.work[K.W_BLOCK_IA] = 0.0
        self.iwork[K.I_FSAL_OK] = 0
        self.iwork[K.I_NM] = 0
        self.work[K.W_TSTRENGTH] = math.nan
        self.iwork[K.I_MODE] = 0
        self.iwork[K.I_NREJ_ROW] = 0
        self.iwork[K.I_STEP_N] = 0  # the steps before the jump are of another state
        self.iwork[K.I_STEP_NEXT] = 0
        xk = self.m[K.M_XK0] + self.m[K.M_RATE] * max(t - self.m[K.M_TU], 0.0)
        f = np.empty(5)
        da = f[2] if K.rhs(t, self.y, self.m, f) else 0.0
        self.ring[0] = (t, 0.0, self.m[K.M_K] * (y3[0] - xk) + 4.0 / 3.0, 0.0, y3[2], da, 0.0,
                        *running)
        self.iwork[K.I_RING_N] = 1
        self.iwork[K.I_RING_LO] = 0

    def snapshot(self) -> tuple:
        """Copies of the integrator's whole state (state, stages, work arrays, the ring's
        nodes, the record of accepted steps): what :meth:`restore` needs to continue this run
        from here in another workspace of the same model (e.g. at tighter tolerances).
        Histories are not kept."""
        n = int(self.iwork[K.I_RING_N])
        return (self.y.copy(), self.k.copy(), self.work.copy(), self.iwork.copy(),
                self.ring[:n].copy(), self.steps.copy())

    def restore(self, snapshot: tuple) -> None:
        """Continue from a :meth:`snapshot` of a workspace of the same model; this
        workspace's tolerances and history options stay its own (no history is recorded
        from the snapshot's past). The record of accepted steps carries over: its error norms
        are of the snapshot's tolerances, so at tighter ones it limits the first period's
        steps less than it would (``kernel._step_limit``), never more."""
        y, k, work, iwork, ring, steps = snapshot
        self.y[:] = y
        self.steps[:] = steps
        self.k[:] = k
        self.work[:] = work
        self.iwork[:] = iwork
        self.iwork[K.I_HIST_N] = 0
        self.iwork[K.I_RAW_N] = 0
        self.iwork[K.I_RAW_COUNT] = 0
        while self.ring.shape[0] < ring.shape[0] + 1:
            self.grow_ring()
        self.ring[:ring.shape[0]] = ring

    def grow_ring(self):
        self.ring = np.concatenate([self.ring, np.empty_like(self.ring)])

    def grow_history(self):
        self.hist = np.concatenate([self.hist, np.empty_like(self.hist)])

    def history(self) -> dict | None:
        if self.history_mode == "none":
            return None
        n = int(self.iwork[K.I_HIST_N])
        cols = HISTORY_COLUMNS[self.history_mode]
        return {name: self.hist[:n, c].copy() for c, (name, _, _) in enumerate(cols)}


def wall_deadline(options: SolverOptions, deadline: float | None) -> float:
    """The ``time.perf_counter()`` value at which a run stops with ``wall_time_limit``: the
    one given (a point's single deadline, shared by all its solves), or max_wall_seconds
    from now."""
    return time.perf_counter() + options.max_wall_seconds if deadline is None else deadline


def run_kernel(ws: Workspace, options: SolverOptions, deadline: float,
               t_stop: float = math.inf) -> Status | None:
    """Call the kernel until the run ends (returns its status) or reaches ``t_stop``
    (returns None; the workspace is then at exactly ``t_stop``). The wall clock is checked
    against ``deadline`` (a ``time.perf_counter()`` value) before and between kernel calls."""
    ws.work[K.W_TSTOP] = t_stop
    if time.perf_counter() > deadline:
        return Status.WALL_TIME_LIMIT
    while True:
        budget = min(CHUNK_STEPS, options.max_steps - int(ws.iwork[K.I_STEPS]))
        if budget <= 0:
            return Status.STEP_LIMIT
        code = K.advance(ws.y, ws.k, ws.m, ws.opts, ws.work, ws.iwork, ws.ring, ws.hist,
                         ws.steps, budget)
        if code == K.R_REACHED:
            return None
        if code == K.R_DETACHED:
            return (Status.DETACHED if ws.work[K.W_TDET] >= ws.m[K.M_TU]
                    else Status.DETACHED_AT_ONSET)
        if code == K.R_STRENGTH:
            return (Status.STRENGTH_LIMIT if ws.work[K.W_TDET] >= ws.m[K.M_TU]
                    else Status.DETACHED_AT_ONSET)
        if code == K.R_TIME_LIMIT:
            return Status.TIME_LIMIT
        if code == K.R_FAILURE:
            return Status.SOLVER_FAILURE
        if code == K.R_NEED_RING:
            ws.grow_ring()
        elif code == K.R_NEED_HIST:
            ws.grow_history()
        if time.perf_counter() > deadline:
            return Status.WALL_TIME_LIMIT


_MESSAGES = {
    Status.DETACHED: "detached at t = {t:.6g}",
    Status.DETACHED_AT_ONSET: "contact lost at t = {t:.6g}, before unloading started",
    Status.TIME_LIMIT: "still in contact at t_end = {t:.6g}",
    Status.WALL_TIME_LIMIT: "wall-clock limit reached at t = {t:.6g}",
    Status.SOLVER_FAILURE: "step size collapsed at t = {t:.6g} (state {state})",
    Status.STEP_LIMIT: "step budget used up at t = {t:.6g}",
    Status.STRENGTH_LIMIT: "detached by the strength criterion at t = {t:.6g}",
}


def _finite_or_nan(value) -> float:
    return float(value) if math.isfinite(value) else math.nan


#: A detachment under a law with a pole that ends at a larger radius [a_r] than this is the
#: abrupt one (a vanishing contact ends at ã ≤ A_DETACH, or within VANISH_TIME at ~1e-2).
ABRUPT_RADIUS = 0.1


def abrupt_detachment_note(ws: Workspace) -> str:
    """What a detachment at a finite radius under a law with a pole was (the opening crack's
    runaway at the pole, docs/models.md): the state's G/G_pole and s/(4ã²), s = ã² − δ̃,
    which is ≥ 1 beyond the fold of the JKR curve at fixed δ̃ (∂G/∂ã ≤ 0); on a layer, whose
    fold is elsewhere, ∂G/∂ã itself (and the layer's G)."""
    t = float(ws.work[K.W_T])
    x, _, a = ws.y[:3]
    xb = K.drive(t, ws.m)[0]
    if ws.m[K.M_LAYER] == 0.0:
        gap = a * a - (x + xb)
        g = 3.0 * gap * gap / (8.0 * a)
        note = f" (abrupt: a = {a:.4g}, s/(4a^2) = {gap / (4 * a * a):.3g}"
    else:
        contact = K.contact(a, x + xb, ws.m)
        g = contact[1]
        note = f" (abrupt: a = {a:.4g}, dG/da = {contact[5]:.3g}"
    pole = ws.m[K.M_MAX_TOUGH]
    return note + (f", G/G_pole = {g / pole:.6g})" if math.isfinite(pole) else f", G = {g:.4g})")


def result_from_workspace(ws: Workspace, status: Status, wall: float, method: str) -> PointResult:
    w, iw = ws.work, ws.iwork
    t = float(w[K.W_T])
    strength = math.isfinite(w[K.W_TSTRENGTH])
    # a strength-ended run: the crossing's time, not the step end after it
    template = _MESSAGES[status]
    # the state is formatted only where the message shows it (array2string costs ~50 µs)
    message = template.format(t=float(w[K.W_TSTRENGTH]) if strength else t,
                              state=(np.array2string(ws.y[:3], precision=6)
                                     if "{state" in template else ""))
    if strength and status == Status.DETACHED_AT_ONSET:
        message += " (by the strength criterion)"
    elif (status in (Status.DETACHED, Status.DETACHED_AT_ONSET) and ws.m[K.M_LAW] != 0.0
          and ws.y[2] > ABRUPT_RADIUS):
        message += abrupt_detachment_note(ws)
    if status in PULL_OFF_STATUSES and not math.isfinite(w[K.W_MAXM]):
        # only where the period is beyond double precision (f̃ below ~1e-300: the rest
        # window's integral F̃_c0 T̃ overflows): a detachment without a pull-off is no result
        status = Status.SOLVER_FAILURE
        message = (f"detached at t = {t:.6g}, but the one-period average is not representable "
                   f"(period {ws.period:.3g}): no pull-off")
    detached = status in PULL_OFF_STATUSES
    periods = (t - ws.t_start) / ws.period if ws.period > 0 else 0.0
    peak = float(w[K.W_MAXM]) if math.isfinite(w[K.W_MAXM]) else math.nan
    return PointResult(
        status=status, message=message,
        pull_off=peak if detached else math.nan,
        t_pull_off=float(w[K.W_TMAXM]) if detached else math.nan,
        abar_at_pull_off=float(w[K.W_AMAXM]) if detached else math.nan,
        abar_before_unload=_finite_or_nan(w[K.W_ABAR_U]),
        fbar_before_unload=_finite_or_nan(w[K.W_FBAR_U]),
        t_detach=float(w[K.W_TDET]) if status in (*PULL_OFF_STATUSES, Status.DETACHED_AT_ONSET)
        else math.nan,
        t_final=t, peak_mean_force=peak,
        n_steps=int(iw[K.I_STEPS]), n_rejected=int(iw[K.I_REJECTED]), n_rhs=int(iw[K.I_RHS]),
        n_stiff_steps=int(iw[K.I_STIFF]), n_fallbacks=int(iw[K.I_FALLBACKS]),
        periods_resolved=periods, wall_time=wall, method=method, history=ws.history(),
        **crack_speeds(ws, detached))


def crack_speeds(ws: Workspace, detached: bool) -> dict:
    """The crack-speed fields of :class:`PointResult` from the kernel's values at the pull-off
    (see :func:`vibrosweep.kernel._record_speeds`): the maxima of the opening and closing
    speed up to it, the RMS over its window and the fraction of the observed unloading up to
    it at opening speeds above the calibrated range. NaN where the pull-off is (the run did
    not detach), and the fraction also without a range or when no unloading came before the
    pull-off."""
    w = ws.work
    if not detached:
        return {}
    beyond = math.nan
    if ws.opts[K.O_SPEED_HI] < math.inf and w[K.W_TOBS] > 0:
        beyond = float(w[K.W_TBEYOND] / w[K.W_TOBS])
    return {"max_opening_speed": _finite_or_nan(w[K.W_VOPEN]),
            "max_closing_speed": _finite_or_nan(w[K.W_VCLOSE]),
            "rms_speed_at_pull_off": _finite_or_nan(w[K.W_RMS_PO]),
            "beyond_speed_range": beyond}


def solve_dopri5(params: DimensionlessParameters, protocol: Protocol, vibration: Vibration,
                 options: SolverOptions = SolverOptions(),
                 history: HistoryOptions = HistoryOptions(),
                 deadline: float | None = None) -> PointResult:
    """Integrate one run period by period at full resolution (brute force).

    ``deadline`` (a ``time.perf_counter()`` value) replaces ``options.max_wall_seconds``
    from now as the wall-clock limit: the front door passes one deadline for a whole point."""
    t0 = time.perf_counter()
    deadline = wall_deadline(options, deadline)
    ws = Workspace(params, protocol, vibration, options, history)
    status = run_kernel(ws, options, deadline)
    return result_from_workspace(ws, status, time.perf_counter() - t0, "dopri5")


def solve_rosenbrock(params: DimensionlessParameters, protocol: Protocol, vibration: Vibration,
                     options: SolverOptions = SolverOptions(),
                     history: HistoryOptions = HistoryOptions(),
                     deadline: float | None = None) -> PointResult:
    """Integrate one run with the kernel's linearly implicit Rosenbrock pair only (order 2).

    Slower than ``dopri5`` on this model at equal error; it is there as an independent check
    of the explicit method and for stiffer parameter ranges. ``deadline`` as in
    :func:`solve_dopri5`."""
    t0 = time.perf_counter()
    deadline = wall_deadline(options, deadline)
    ws = Workspace(params, protocol, vibration, options, history, implicit_only=True)
    status = run_kernel(ws, options, deadline)
    return result_from_workspace(ws, status, time.perf_counter() - t0, "rosenbrock")
