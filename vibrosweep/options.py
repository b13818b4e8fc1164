"""The option dataclasses of a run config, one per section that is not physics.

``[solver]`` → :class:`SolverOptions`, ``[output]`` → :class:`HistoryOptions`, ``[model]`` →
:class:`ModelOptions`, ``[study]`` → :class:`StudyOptions`, ``[execution]`` →
:class:`ExecutionOptions`. They live apart from the code that uses them so that loading a config
imports neither the solvers (numba) nor joblib. Each validates itself when built and raises
``ValueError("name = value: must be ...")``; the config loader names the file and the key.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from .validation import is_finite_number as _is_number
from .validation import is_integer as _is_integer
from .validation import require as _check

#: Default number of worker processes.
DEFAULT_JOBS = 2
#: Execution backends: joblib's loky processes on this machine, or a Dask cluster.
BACKENDS = ("loky", "dask")
#: ``ExecutionOptions.small_run``: a small run in the sweep's process, or always on workers.
SMALL_RUNS = ("in_process", "workers")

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
    error_estimate : bool or "tail"
        True: solve a detached run a second time at rtol/10 and atol/10: the difference is the
        pull-off error estimate. A difference beyond max(100 rtol, 1e-4) is refined at rtol/100
        and rtol/1000 before the point is judged (see :func:`vibrosweep.solvers.solve`): it
        is flagged ``ill_conditioned`` only when the pull-off keeps moving (or the second solve
        does not detach). When the second solve runs out of wall time or steps, the estimate
        is missing (NaN, not flagged).

        ``"tail"`` (the default, a cheaper estimate): for a run the cycle-skipping method
        ends in its resolved tail, only the stretch of the tail that decides the pull-off is
        solved again, at rtol/10: from a checkpoint before the fold (or the node the tail
        started at, corrected by the macro-steps' propagated local error estimates) to where
        the moving average has dropped; ``pull_off_error`` is the pull-off's change
        (docs/methods-envelope.md, "A cheap error estimate" and "Speed, second round").
        Either way no estimate is reported below 0.1 rtol |P|. Where it is beyond max(100 rtol, 1e-4), the tail does not detach, or the
        run is brute force (dopri5, rosenbrock, the envelope's fallback), the second solve is
        made as with true and refinement follows as there. (A value of this field rather
        than a field of its own: a new field would change the resolved [solver] table, and so
        the fingerprint, of every existing config.)
    """

    method: str = "auto"
    rtol: float = 1e-6
    atol: float = 1e-9
    max_wall_seconds: float = 600.0
    max_steps: int = 2_000_000_000
    error_estimate: bool | str = "tail"

    def __post_init__(self):
        _check(isinstance(self.error_estimate, bool) or self.error_estimate == "tail",
               "error_estimate", self.error_estimate, 'true, false or "tail"')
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

    speed_range, speed_range_um_per_s : (low, high) or None — the opening crack speeds the
    rate law was calibrated over (``vibrosweep fit``), from the config's ``[calibration]``
    section (not ``[output]``: :data:`CALIBRATION_FIELDS`): dimensionless [a_r ω_n], which the
    kernel uses, and, for physical configs, [µm/s], which each point converts to
    ``speed_range`` with its own scales. None: the run reports no time beyond the range.
    """

    histories: str = "none"
    raw_stride: int = 10
    raw_max_samples: int = 200_000
    speed_range: tuple | None = field(default=None, metadata={"section": "calibration"})
    speed_range_um_per_s: tuple | None = field(default=None,
                                               metadata={"section": "calibration"})

    def __post_init__(self):
        _check(isinstance(self.histories, str) and self.histories in HISTORY_MODES, "histories",
               self.histories, "one of " + ", ".join(map(repr, HISTORY_MODES)))
        _check(_is_integer(self.raw_stride) and self.raw_stride >= 1, "raw_stride",
               self.raw_stride, "an integer >= 1")
        _check(_is_integer(self.raw_max_samples) and 100 <= self.raw_max_samples <= 10 ** 7,
               "raw_max_samples", self.raw_max_samples,
               "an integer in [100, 10^7] (rows are allocated up front: 48 bytes each)")
        for name in CALIBRATION_FIELDS:
            value = getattr(self, name)
            _check(value is None or (isinstance(value, tuple) and len(value) == 2
                                     and all(_is_number(v) and v > 0 for v in value)
                                     and value[0] <= value[1]), name, value,
                   "[low, high] with 0 < low <= high")


#: HistoryOptions fields read from the ``[calibration]`` section (docs/config.md).
CALIBRATION_FIELDS = ("speed_range", "speed_range_um_per_s")



#: ``[model] kind`` values.
MODEL_KINDS = ("full", "high_frequency", "shui2020", "linear")
#: ``[study] kind`` values.
STUDY_KINDS = ("pull_off_map", "preload")


@dataclass(frozen=True)
class ModelOptions:
    """The ``[model]`` section: which models a run computes (the first at the file's root)."""

    kind: tuple[str, ...] = ("full",)

    def __post_init__(self):
        kinds = (self.kind,) if isinstance(self.kind, str) else self.kind
        if not (isinstance(kinds, (tuple, list)) and kinds
                and all(isinstance(k, str) for k in kinds)):
            raise ValueError(f"kind = {self.kind!r}: must be one of {', '.join(MODEL_KINDS)} "
                             "or a non-empty list of them")
        unknown = [k for k in kinds if k not in MODEL_KINDS]
        if unknown:
            raise ValueError(f"kind = {unknown[0]!r}: must be one of {', '.join(MODEL_KINDS)}")
        if len(set(kinds)) != len(kinds):
            raise ValueError(f"kind = {list(kinds)!r}: a model is listed twice")
        object.__setattr__(self, "kind", tuple(kinds))


@dataclass(frozen=True)
class StudyOptions:
    """The ``[study]`` section.

    kind : "pull_off_map" (load, vibrate, unload to pull-off) or "preload" (vibrate at the
        preload, no unloading: the steady oscillation amplitudes, :mod:`vibrosweep.preload_study`).
    max_periods : preload study only: periods integrated at most before a point counts as not
        settled (status ``time_limit``).
    """

    kind: str = "pull_off_map"
    max_periods: int = 4000

    def __post_init__(self):
        if self.kind not in STUDY_KINDS:
            raise ValueError(f"kind = {self.kind!r}: must be one of {', '.join(STUDY_KINDS)}")
        if isinstance(self.max_periods, bool) or not (isinstance(self.max_periods, int)
                                                      and 100 <= self.max_periods <= 10**7):
            raise ValueError(f"max_periods = {self.max_periods!r}: must be an integer in "
                             "[100, 10000000]")



@dataclass(frozen=True)
class ExecutionOptions:
    """Where the runs go (the ``[execution]`` section of a config). Results do not depend on it.

    backend : "loky" (worker processes on this machine) or "dask" (a ``dask.distributed``
        cluster: the one at ``scheduler``, or a LocalCluster of ``jobs`` processes).
    jobs : worker processes for loky and for a LocalCluster.
    scheduler : address of a running Dask scheduler, e.g. "tcp://10.0.0.5:8786".
    small_run : "in_process" (a loky run whose estimated work is below what starting its
        workers would cost runs in the sweep's own process: vibrosweep.sweep.workers_for) or
        "workers" (always the ``jobs`` workers).
    """

    backend: str = "loky"
    jobs: int = DEFAULT_JOBS
    scheduler: str | None = None
    small_run: str = "in_process"

    def __post_init__(self):
        if self.backend not in BACKENDS:
            raise ValueError(f"backend = {self.backend!r}: must be one of "
                             + ", ".join(map(repr, BACKENDS)))
        if isinstance(self.jobs, bool) or not isinstance(self.jobs, int) or self.jobs < 1:
            raise ValueError(f"jobs = {self.jobs!r}: must be an integer >= 1")
        if self.small_run not in SMALL_RUNS:
            raise ValueError(f"small_run = {self.small_run!r}: must be one of "
                             + ", ".join(map(repr, SMALL_RUNS)))
        if self.scheduler is not None and not (isinstance(self.scheduler, str) and self.scheduler):
            raise ValueError(f"scheduler = {self.scheduler!r}: must be an address such as "
                             "'tcp://host:8786'")


