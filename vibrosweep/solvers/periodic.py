"""Periodic-orbit tools of the full model under base vibration: the period map, a scaled norm
of the state, and the fixed point of the period map.

All quantities are dimensionless (docs/model.md §2). The state is y = (x̃, x̃', ã); the vibration
period is T̃ = 2π/f̃, and period n runs from t̃_n = t̃_on + n T̃ to t̃_{n+1}.

* :class:`PeriodMap` — Φ(y, n) = y(t̃_{n+1}) for y(t̃_n) = y, with the monodromy matrix
  ∂Φ/∂y (variational equations integrated with the same steps) and the period averages
  ā = (1/T̃) ∫ ã dt̃ and F̄_k = (1/T̃) ∫ F̃_k dt̃ over the period.
* :class:`StateNorm` — a weighted RMS norm ‖v‖ = sqrt(mean((v_i / s_i)²)) of a state
  difference v, with s_i = atol + rtol · size_i; the sizes are those of the oscillation
  (below), so that a stroboscopic x̃ or x̃' passing through zero is not weighed against zero.
* :func:`fixed_point` — Newton's method for a periodic state Z = Φ(Z, n) while the spring is
  fixed (Φ then does not depend on n): Z ← Z − (M − I)⁻¹ (Φ(Z) − Z), M the monodromy matrix.
  Its Floquet multipliers are the eigenvalues μ of M at Z; the orbit is stable when
  ρ = max |μ| < 1, and a state near Z then approaches it as ρ^n.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import kernel as K
from .dopri5 import Workspace
from .result import SolverOptions

#: Loosest inner tolerance of the period map [-]: requested tolerances looser than this apply
#: to the brute-force stretches only.
PERIOD_MAP_MAX_RTOL = 1e-6


#: The 3×3 identity, flattened: the variational part of the state at a period's start.
_IDENTITY = np.eye(3).ravel()


class PeriodMap:
    """Φ: the state one vibration period later, with its monodromy matrix and period averages.

    ws : Workspace        the run's model (kernel layout ``kernel.M_*``) and period T̃ [-]
    options : SolverOptions
        inner tolerances: rtol = min(options.rtol, :data:`PERIOD_MAP_MAX_RTOL`),
        atol = min(options.atol, 1e-3 · PERIOD_MAP_MAX_RTOL); ``opts`` may be changed after.
    multiple : int
        m: the map covers m vibration periods, Φ^m (a subharmonic response, whose states
        repeat every m periods, is a fixed point of it); "period" below is then m T̃.

    ``evaluations`` counts the calls, ``stats`` the inner steps (``kernel.P_*``).
    """

    def __init__(self, ws: Workspace, options: SolverOptions, multiple: int = 1):
        self.m = ws.m
        self.opts = ws.opts.copy()
        self.opts[K.O_RTOL] = min(options.rtol, PERIOD_MAP_MAX_RTOL)
        self.opts[K.O_ATOL] = min(options.atol, PERIOD_MAP_MAX_RTOL * 1e-3)
        self.period = multiple * ws.period
        self.t_on = ws.m[K.M_TON]
        self.stats = np.zeros(K.P_SIZE)
        self.stats[K.P_H] = self.period / 50.0
        self.y = np.empty(K.VARIATIONAL_SIZE)
        self.steps = np.empty(4096)
        self.evaluations = 0

    def time(self, n: float) -> float:
        """t̃_n = t̃_on + n T̃ [-]."""
        return self.t_on + n * self.period

    def __call__(self, y3, n: int, replay: bool = False):
        """(code, Φ(y3), monodromy 3×3, ā, F̄_k) over period n → n + 1.

        code is ``kernel.OP_OK`` or the kernel's reason to stop (left the domain, step
        collapse, detachment). ``replay`` retakes the step sequence of the previous adaptive
        call (same n), which makes Φ a fixed Runge–Kutta map, smooth in y3, for a Newton
        iteration; where those steps leave the domain from this y3, steps are chosen afresh.
        """
        y = self.y
        y[:3] = y3
        y[3:5] = 0.0
        y[5:] = _IDENTITY
        code = K.one_period(y, self.time(n), self.time(n + 1), self.m, self.opts, self.stats,
                            self.steps, replay)
        self.evaluations += 1
        if replay and code != K.OP_OK:
            return self(y3, n, replay=False)
        return (code, y[:3].copy(), y[5:].reshape(3, 3).copy(), y[4] / self.period,
                y[3] / self.period)


class StateNorm:
    """Weighted RMS norm of a difference of states (x̃, x̃', ã), relative to a state ``ref``.

    ‖v‖ = sqrt(mean((v_i / s_i)²)),  s = atol + rtol · (S, f̃ S, |ã_ref|),
    S = max(|x̃_ref|, |x̃'_ref| / f̃, X̃_b): the size of the oscillation in x̃ (and f̃ S in x̃').

    rtol, atol : float      [-]
    amplitude : float       X̃_b [-]
    frequency : float       f̃ [-]
    """

    def __init__(self, rtol, atol, amplitude, frequency):
        self.rtol, self.atol = rtol, atol
        self.amplitude, self.frequency = amplitude, frequency

    def packed(self) -> np.ndarray:
        """(rtol, atol, X̃_b, f̃): the form the compiled :func:`vibrosweep.kernel.state_norm`
        takes (layout ``kernel.N_*``)."""
        return np.array([self.rtol, self.atol, self.amplitude, self.frequency])

    def __call__(self, vec, ref) -> float:
        # in Python floats, the operations of the NumPy form (s = atol + rtol · size per
        # component, sqrt(((q0² + q1²) + q2²) / 3)) in its order: the same bits, ~10x faster
        # on 3-vectors (this runs several times per macro-step)
        v0, v1, v2 = vec.tolist() if isinstance(vec, np.ndarray) else map(float, vec)
        r0, r1, r2 = ref.tolist() if isinstance(ref, np.ndarray) else map(float, ref)
        rtol, atol, f = self.rtol, self.atol, self.frequency
        size = max(abs(r0), abs(r1) / f, self.amplitude)
        q0 = v0 / (atol + rtol * size)
        q1 = v1 / (atol + rtol * (size * f))
        q2 = v2 / (atol + rtol * abs(r2))
        return math.sqrt((q0 * q0 + q1 * q1 + q2 * q2) / 3.0)


@dataclass(frozen=True)
class FixedPoint:
    """Outcome of :func:`fixed_point`.

    outcome : "converged" | "not_converged" (the iterations ran out: retrying from a state
        closer to the orbit may succeed) | "failed" (the period map stopped, or M − I is
        singular: the orbit is not reachable by this Newton iteration).
    z : state (x̃, x̃', ã) at period n [-], the last iterate (None when failed).
    monodromy : M at z (3×3) [-], None when failed.
    multiplier : ρ = max |eig M| [-] when converged, else NaN.
    residual : ‖Φ(z) − z‖ in the given norm at the last evaluation that succeeded [-] (NaN
        when the first one failed).
    code : the period map's code of the last evaluation.
    iterations : period-map evaluations made.
    """

    outcome: str
    z: np.ndarray | None
    monodromy: np.ndarray | None
    multiplier: float
    residual: float
    code: int
    iterations: int

    @property
    def converged(self) -> bool:
        return self.outcome == "converged"


def fixed_point(phi: PeriodMap, y_start, n: int, norm: StateNorm, tolerance: float,
                max_iterations: int) -> FixedPoint:
    """Newton's method for Z = Φ(Z, n) from y_start, with the spring fixed.

    Iterates Z ← Z − (M − I)⁻¹ (Φ(Z) − Z) until norm(Φ(Z) − Z, Z) < ``tolerance``, at most
    ``max_iterations`` evaluations of Φ (the first chooses the inner steps, the others replay
    them, so that Φ is smooth in Z). The converged Z is the last iterate at which the residual
    was evaluated (its monodromy and multiplier belong to it).

    phi : PeriodMap; y_start : (x̃, x̃', ã) [-] at period n; norm : StateNorm;
    tolerance : float [-] in units of ``norm``; max_iterations : int.
    """
    z = np.array(y_start, dtype=float, copy=True)
    residual_norm = math.nan
    for it in range(max_iterations):
        code, y1, mono, _, _ = phi(z, n, replay=it > 0)
        if code != K.OP_OK:  # the residual of the previous iterate, NaN at the first
            return FixedPoint("failed", None, None, math.nan, residual_norm, code, it + 1)
        residual = y1 - z
        residual_norm = norm(residual, z)
        if residual_norm < tolerance:
            rho = float(np.max(np.abs(np.linalg.eigvals(mono))))
            return FixedPoint("converged", z, mono, rho, residual_norm, code, it + 1)
        try:
            z = z + np.linalg.solve(mono - np.eye(3), -residual)
        except np.linalg.LinAlgError:
            return FixedPoint("failed", None, None, math.nan, residual_norm, code, it + 1)
    return FixedPoint("not_converged", z, mono, math.nan, residual_norm, K.OP_OK,
                      max_iterations)


#: What a period-map code other than OP_OK means, for messages.
PERIOD_MAP_CODES = {K.OP_LEFT_DOMAIN: "the period map left the contact's domain",
                    K.OP_COLLAPSE: ("the period map handed over to brute force (its explicit "
                                    "step collapsed, or the truncated law's cap was reached)"),
                    K.OP_DETACHED: "the contact vanished within the period"}


def describe_failure(fp: FixedPoint) -> str:
    """Why :func:`fixed_point` did not converge, in words: the outcome, the period map's code
    when it stopped, and the last residual evaluated."""
    what = fp.outcome.replace("_", " ")
    if fp.outcome == "failed" and fp.code in PERIOD_MAP_CODES:
        what += f": {PERIOD_MAP_CODES[fp.code]} at Newton's iterate {fp.iterations}"
    elif fp.outcome == "failed":
        what += ": M − I is singular"
    if math.isfinite(fp.residual):
        what += f" (last residual {fp.residual:.3g} x tolerance)"
    return what


__all__ = ["PeriodMap", "StateNorm", "FixedPoint", "fixed_point", "describe_failure",
           "PERIOD_MAP_MAX_RTOL"]
