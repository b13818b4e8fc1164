"""What a solve returns: a result object with a status, a message and the numbers."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..status import Status
from ..validation import is_finite_number as _is_number
from ..validation import is_integer as _is_integer
from ..validation import require as _check

#: Names ``SolverOptions.method`` accepts ("auto" picks per scene); kept in step with
#: :data:`vibrosweep.solvers.METHODS` by a test.
METHOD_NAMES = ("auto", "dopri5", "rosenbrock", "envelope")
HISTORY_MODES = ("none", "averaged", "raw")




@dataclass(frozen=True)
class SolverOptions:
    """How to integrate one run.

    Parameters
    ----------
    method : str
        A name from :data:`vibrosweep.solvers.METHODS`.
    rtol, atol : float  [-]
        Relative and absolute local error tolerances on (x̃, x̃', ã).
    max_wall_seconds : float  [s]
        Wall-clock limit of one point, all its solves together (the error estimate's second
        solve and the cycle-skipping method's brute-force fallback included): status
        ``wall_time_limit`` past it, or a missing error estimate when only the second solve
        is cut.
    max_steps : int
        Accepted-step budget of one run (status ``step_limit`` past it).
    error_estimate : bool
        Solve a detached run a second time at rtol/10 and atol/10: the difference is the
        pull-off error estimate. A difference beyond max(100 rtol, 1e-4) is refined at rtol/100
        and rtol/1000 before the point is judged (see :func:`vibrosweep.solvers.solve`): it
        is flagged ``ill_conditioned`` only when the pull-off keeps moving (or the second solve
        does not detach). When the second solve runs out of wall time or steps, the estimate
        is missing (NaN, not flagged).
    """

    method: str = "auto"
    rtol: float = 1e-6
    atol: float = 1e-9
    max_wall_seconds: float = 600.0
    max_steps: int = 2_000_000_000
    error_estimate: bool = True

    def __post_init__(self):
        _check(isinstance(self.error_estimate, bool), "error_estimate", self.error_estimate,
               "true or false")
        _check(isinstance(self.method, str) and self.method in METHOD_NAMES, "method",
               self.method, "one of " + ", ".join(map(repr, METHOD_NAMES)))
        _check(_is_number(self.rtol) and 1e-14 <= self.rtol <= 1e-1, "rtol", self.rtol,
               "a number in [1e-14, 0.1]")
        _check(_is_number(self.atol) and 1e-16 <= self.atol <= 1e-1, "atol", self.atol,
               "a number in [1e-16, 0.1]")
        _check(_is_number(self.max_wall_seconds) and self.max_wall_seconds > 0,
               "max_wall_seconds", self.max_wall_seconds, "a finite number > 0 [s]")
        _check(_is_integer(self.max_steps) and self.max_steps >= 1, "max_steps", self.max_steps,
               "an integer >= 1")


@dataclass(frozen=True)
class HistoryOptions:
    """Which time histories a run keeps (the ``[output]`` section of a config).

    histories : "none" | "averaged" (phase-aligned period averages t̃, ā, F̄_k) | "raw" (every
    ``raw_stride``-th accepted step: t̃, x̃, x̃', ã, δ̃, F̃_k; once ``raw_max_samples`` rows are
    kept, every second one is dropped and the stride doubled, so the whole run stays covered).
    """

    histories: str = "none"
    raw_stride: int = 10
    raw_max_samples: int = 200_000

    def __post_init__(self):
        _check(isinstance(self.histories, str) and self.histories in HISTORY_MODES, "histories",
               self.histories, "one of " + ", ".join(map(repr, HISTORY_MODES)))
        _check(_is_integer(self.raw_stride) and self.raw_stride >= 1, "raw_stride",
               self.raw_stride, "an integer >= 1")
        _check(_is_integer(self.raw_max_samples) and 100 <= self.raw_max_samples <= 10 ** 7,
               "raw_max_samples", self.raw_max_samples,
               "an integer in [100, 10^7] (rows are allocated up front: 48 bytes each)")


#: Columns of the history arrays, with units and long names, per mode.
HISTORY_COLUMNS = {
    "averaged": (("time", "1", "dimensionless time (period centre)"),
                 ("mean_radius", "1", "period-averaged contact radius"),
                 ("mean_spring_force", "1", "period-averaged spring reaction")),
    "raw": (("time", "1", "dimensionless time"),
            ("position", "1", "sphere position x"),
            ("velocity", "1", "sphere velocity dx/dt"),
            ("radius", "1", "contact radius a"),
            ("indentation", "1", "indentation delta = x + x_b"),
            ("spring_force", "1", "spring reaction F_k")),
}


@dataclass(frozen=True)
class PointResult:
    """Outcome of one run of the full model (all values dimensionless).

    pull_off is the maximum over the run of the one-period moving average of the spring
    reaction F̃_k, the window completed with the rest state (F̃_k = F̃_c0) where it reaches back
    before vibration onset (see :class:`vibrosweep.solvers.dopri5.Workspace`); it is finite
    when ``status`` is ``DETACHED`` and NaN otherwise. pull_off_error is the absolute
    error estimate (NaN when no second solve was made or it ran out of its budget, which the
    message then says); ill_conditioned says the pull-off kept moving between tolerances.
    periods_skipped counts the vibration periods the cycle-skipping method did not integrate,
    dwell_skipped those of them in the dwell before unloading; skipping_stopped names the
    phase of that method which stopped skipping early ("" when none did;
    :data:`vibrosweep.solvers.envelope.SKIPPING_STOPS`), the message says on what test.
    n_escalations counts the solves beyond the error estimate's second one that
    :func:`vibrosweep.solvers.solve` made before judging the point.
    """

    status: Status
    message: str
    pull_off: float = math.nan
    t_pull_off: float = math.nan
    abar_at_pull_off: float = math.nan
    abar_before_unload: float = math.nan
    fbar_before_unload: float = math.nan
    t_detach: float = math.nan
    t_final: float = math.nan
    peak_mean_force: float = math.nan
    n_steps: int = 0
    n_rejected: int = 0
    n_rhs: int = 0
    n_stiff_steps: int = 0
    n_fallbacks: int = 0
    pull_off_error: float = math.nan
    ill_conditioned: bool = False
    periods_resolved: float = 0.0
    periods_skipped: float = 0.0
    dwell_skipped: float = 0.0
    macro_steps: int = 0
    skipping_stopped: str = ""
    n_escalations: int = 0
    wall_time: float = 0.0
    method: str = ""
    history: dict | None = field(default=None, compare=False, repr=False)
