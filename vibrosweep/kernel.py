"""Compiled kernel: the full model's right-hand side and an adaptive integrator for it.

Why our own integrator, and not scipy's or CyRK's (measured in ``scripts/bench_integrators.py``):
the model needs (1) every Runge–Kutta stage, the end-point (FSAL) stage included, to be checked
against the physical domain ã > 0, ã² − δ̃ > 0 and the step rejected when one leaves it (docs/model.md
§3: projecting back makes ã' enormous; neither library lets a stage veto a step); (2) the one-period
moving average of the spring reaction and its maximum accumulated on the fly, over 10^5 periods,
without storing the trajectory; (3) a fallback to a linearly implicit (Rosenbrock) step where an
explicit step size collapses in a stiff stretch, inside the same run.

Method
------
Explicit Dormand–Prince 5(4) with FSAL and the usual error control (Hairer, Nørsett & Wanner,
*Solving ODEs I*, II.4 and II.5; coefficients as in scipy's RK45). The error norm covers the
three physical states (x̃, x̃', ã); two quadrature states ∫F̃_k dt̃ and ∫ã dt̃ ride along at
5th order (they do not feed back, and are excluded from the norm).

Fallback: the L-stable Rosenbrock pair of Shampine & Reichelt (1997) ("ode23s", order 2 with a
3rd-order error estimate), with the analytic Jacobian and ∂f/∂t̃. It is switched on when an
explicit step keeps being rejected (:data:`MAX_REJECTS`) or the step size falls below
:data:`H_MIN_EXPLICIT` × τ, runs for :data:`ROSENBROCK_SPAN` × τ of simulated time, and hands
back. Its stages are checked against the same domain. The time scale of these thresholds (and of
:data:`VANISH_TIME`) is τ = min(T̃, 1) (:func:`threshold_time_scale`): the vibration period where
it is the fast scale, the model's own unit 1/ω_n otherwise — a period far longer than the run
(f̃ → 0) must not stretch them, or a slowly shrinking contact counts as vanished and a step of
0.06 time units as a collapse.

Averages on the fly
-------------------
Accepted step ends are nodes (t̃, I_F, F̃_k, I_a, ã) in a buffer covering the last period. The
moving average over one period is M(t̃) = (I(t̃) − I(t̃ − T̃))/T̃, with I(t̃ − T̃) from cubic
Hermite interpolation between nodes (I' = F̃_k is known exactly at nodes, so it is 4th order).
Within the first period after onset the window reaches back into the rest before onset, which
the driver seeds as a node at t̃_on − T̃ (constant F̃_k = F̃_c0, ã = ã0 there).
The pull-off force is max M over the run, refined by a parabola through the three nodes around
the maximum. Phase-aligned period averages (for histories) use the same Hermite interpolant on
the step that crosses a period boundary t̃_on + nT̃.

Crack speeds on the fly: each node also keeps ã' (the rhs's Gent–Schultz rate at the step end)
and Q = ∫ã'² dt̃, integrated exactly over the cubic Hermite interpolant of ã on each step
(:func:`hermite_slope_square_integral`), and the running maxima of −ã' and ã' and the unloading
time (beyond the calibrated speed) up to it (:func:`_record_speeds`). With each new maximum of
the moving average they are recorded, with the RMS of ã' over its window,
sqrt((Q(t̃) − Q(t̃ − T̃))/T̃): at the end they are those at the pull-off. The approach to
detachment after it, where ã' diverges as ã → 0, is left out by construction.

The truncated law's cap
-----------------------
On the cap G = G_C the crack runs as fast as holding G there needs: a Filippov sliding mode,
integrated as a mode of the run (free: the law's ã'(G); capped: the index-reduced constraint
dG/dt̃ = −κ (G − G_C), :func:`capped_rate_gradient`), fixed within a step for all its stages
and switched at step ends located to η = rtol (:func:`_cap_event`); on the cap the contact
vanishes at the fold (:func:`_fold_time`). The period map (:func:`one_period`) has no capped
mode and hands a period that reaches the cap over (OP_COLLAPSE). docs/models.md ("The
truncated law's cap, exactly").

Interface
---------
:func:`advance` works in place on a workspace (see :func:`new_workspace` in
:mod:`vibrosweep.solvers.dopri5`) and returns a reason code; it integrates at most
``max_steps`` steps per call, so that the Python driver can check the wall clock and grow
buffers between calls. Without numba (``NUMBA_DISABLE_JIT=1``) the same code runs as plain
Python: that is the twin the tests compare the compiled kernel with.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import layer, physics

# ---- model array layout ---------------------------------------------------------------------
M_K, M_ZETA, M_V0, M_INV_ALPHA, M_XB, M_FREQ, M_TON, M_TU, M_XK0, M_RATE, M_TEND, M_PERIOD = range(12)
# interface law (physics.LAW_CODES; its ṽ_C; the G of its pole, inf for Gent–Schultz) and the
# strength criterion's mean tensile stress σ̃_max [F_r/a_r²] (inf: instability only)
M_LAW, M_CRIT_SPEED, M_MAX_TOUGH, M_MAX_STRESS = range(12, 16)
#: λ = a_r/h of a bonded layer (:mod:`vibrosweep.layer`); 0: the half-space's own expressions
M_LAYER = 16
MODEL_SIZE = 18

# ---- options array layout -------------------------------------------------------------------
O_RTOL, O_ATOL, O_HIST_MODE, O_RAW_MAX, O_IMPLICIT_ONLY, O_SPEED_HI = range(6)
#: relative gap g of the drop record W_TABOVE (0: not kept; see _record_moving_average)
O_DROP_GAP = 6
OPTIONS_SIZE = 7
HIST_NONE, HIST_AVERAGED, HIST_RAW = 0, 1, 2

# ---- float workspace layout -----------------------------------------------------------------
(W_T, W_H, W_MAXM, W_TMAXM, W_AMAXM, W_M1, W_M2, W_TM1, W_TM2, W_A1, W_A2, W_BLOCK_T,
 W_BLOCK_IF, W_BLOCK_IA, W_ABAR_U, W_FBAR_U, W_TDET, W_ROS_UNTIL, W_HLAST, W_TSTOP,
 W_WSTART) = range(21)
# crack-speed diagnostics at the pull-off (the maximum of the moving average; see
# _record_moving_average): max opening (−ã') and closing (ã') speed up to it, the RMS of ã' over
# its window, the unloading time up to it at opening speeds above opts[O_SPEED_HI] and the
# unloading time observed up to it
W_VOPEN, W_VCLOSE, W_RMS_PO, W_TBEYOND, W_TOBS = range(21, 26)
#: time at which the strength criterion was met (NaN while it is not)
W_TSTRENGTH = 27
#: with opts[O_DROP_GAP] = g > 0: the last node times at which the moving average was within
#: g_k |max| of its maximum so far, g_k = g · DROP_TIER_RATIO^k for k = 0 … DROP_TIERS − 1 in
#: work[W_TABOVE + k] (after each, every node is more than that below the maximum): the drop
#: record of _record_moving_average, from g down to g/100 in steps of 10^(1/3)
W_TABOVE = 28
DROP_TIERS = 7
DROP_TIER_RATIO = 10.0 ** (-1.0 / 3.0)
WORK_SIZE = W_TABOVE + DROP_TIERS
# ---- integer workspace layout ---------------------------------------------------------------
(I_STEPS, I_REJECTED, I_RHS, I_STIFF, I_JAC, I_RING_N, I_RING_LO, I_HIST_N, I_RAW_N,
 I_RAW_STRIDE, I_RAW_COUNT, I_MODE, I_NREJ_ROW, I_FSAL_OK, I_NM, I_BLOCKS, I_FALLBACKS) = range(17)
#: the truncated law's mode (docs/models.md): 0 free (the law's v(G)), 1 capped (G held at G_C,
#: :func:`capped_rate_gradient`); fixed within a step, switched at located step ends
I_CAPPED = 17
#: the truncated law's switches made (either way) and steps retried shorter to locate one
I_CAP_SWITCHES, I_CAP_RETRIES = 18, 19
#: the step record (``steps_record`` of :func:`advance`): accepted steps written so far, and
#: the record's entry the next step is looked up from (see :func:`_step_limit`)
I_STEP_N, I_STEP_NEXT = 20, 21
IWORK_SIZE = 22
#: entries (step start t̃, step size, error norm) of the step record: one period's accepted
#: steps and more
STEP_RECORD = 512
# ring columns: t̃, ∫F̃_k, F̃_k, ∫ã, ã, ã', ∫ã'² dt̃, and the running crack-speed diagnostics
# up to the node: max −ã', max ã', unloading time beyond the calibrated speed, unloading time
R_T, R_IF, R_F, R_IA, R_A, R_DA, R_Q, R_VOPEN, R_VCLOSE, R_TBEYOND, R_TOBS = range(11)
RING_COLS = 11
# history columns: averaged (t_mid, abar, Fbar); raw (t, x, v, a, delta, F_k)
HIST_AVG_COLS, HIST_RAW_COLS = 3, 6

# ---- reason codes returned by advance ---------------------------------------------------------
R_CHUNK = 0          # max_steps steps taken; call again
R_DETACHED = 1       # ã reached A_DETACH
R_TIME_LIMIT = 2     # t̃_end reached in contact
R_FAILURE = 3        # step size collapsed in the fallback too, or state not finite
R_NEED_RING = 4      # the moving-average buffer is full: grow it and call again
R_NEED_HIST = 5      # the history buffer is full: grow it and call again
R_REACHED = 6        # work[W_TSTOP] reached (a stop the driver asked for)
R_STRENGTH = 7       # the period-averaged mean tensile stress reached m[M_MAX_STRESS]

#: State length with the variational equations: (x̃, x̃', ã, ∫F̃_k, ∫ã) and a 3×3 sensitivity.
VARIATIONAL_SIZE = 14

#: Contact radius [a_r] below which the sphere counts as detached (ã → 0 in finite time).
A_DETACH = 1e-3
#: A contact that would vanish at its present rate within this fraction of τ = min(T̃, 1) (see
#: :func:`threshold_time_scale`) counts as detached, since ã → 0 in finite time once G grows.
VANISH_TIME = 1e-6
#: Consecutive rejected explicit steps that switch to the Rosenbrock fallback.
MAX_REJECTS = 40
#: Explicit step sizes below this fraction of τ = min(T̃, 1) switch too.
H_MIN_EXPLICIT = 1e-9
#: Rosenbrock steps below this fraction of τ = min(T̃, 1) mean failure.
H_MIN_IMPLICIT = 1e-14
#: The truncated law's switches between its free and capped modes are located at step ends to
#: η = CAP_EVENT_TOL × rtol, relative (G within G_C (1 ± η) entering the cap, −ã' within
#: [ṽ_C (1 − η), ṽ_C) leaving it); a step that crosses farther is retried shorter
#: (:func:`_cap_event`). η = rtol: the step ends' own accuracy (at 0.01 rtol their noise made
#: the location retry ~7 times per switch on the rig).
CAP_EVENT_TOL = 1.0
#: A retried step is shortened to at most this fraction of itself (so that it shrinks).
CAP_SECANT_MAX = 1.0 - 1e-9
#: Rate κ τ of the capped mode's drift correction dG/dt̃ = −κ (G − G_C) (Baumgarte), in units
#: of 1/τ, τ = min(T̃, 1): the drift (the steps' local error, and the location's η) decays
#: e-fold within a period, and κ h ≤ 1 stays far inside the explicit steps' stability region.
CAP_RELAXATION = 1.0
#: Simulated time, in units of τ = min(T̃, 1), that the fallback runs before handing back.
ROSENBROCK_SPAN = 0.25

_SQRT2 = math.sqrt(2.0)
ROS_D = 1.0 / (2.0 + _SQRT2)
ROS_E32 = 6.0 + _SQRT2

#: The Gent–Schultz law dã/dt̃(G) and its slope d(dã/dt̃)/dG, compiled from their one
#: definition in :mod:`vibrosweep.physics`. numba's cache of the functions below that call
#: them is invalidated by edits of this file only, not of physics.py: after editing those two
#: functions, touch this file (tests/unit/test_kernel.py compares the kernel with physics).
gent_schultz_rate = njit(cache=True)(physics.gent_schultz_rate)
gent_schultz_slope = njit(cache=True)(physics.gent_schultz_slope)
#: The layer's contact relations, compiled likewise from :func:`vibrosweep.layer.layer_contact`
#: (after editing it, touch this file too).
layer_contact = njit(cache=True)(layer.layer_contact)


@njit(cache=True)
def contact(a, delta, m):
    """(s, G, F̃_c, ∂F̃_c/∂ã, ∂F̃_c/∂δ̃, ∂G/∂ã, ∂G/∂δ̃) at (ã, δ̃): the half-space's expressions
    (docs/model.md §3, s = ã² − δ̃) when m[M_LAYER] is 0, else the layer's."""
    if m[M_LAYER] == 0.0:
        s = a * a - delta
        return (s, 3.0 * s * s / (8.0 * a), -a * a * a + 1.5 * a * s, 1.5 * s, -1.5 * a,
                0.375 * (4.0 * s - s * s / (a * a)), -0.75 * s / a)
    r = layer_contact(a, delta, m[M_LAYER])
    return r[0], r[1], r[2], r[3], r[4], r[5], r[6]


#: The interface laws (physics.interface_rate / interface_slope; law 0 is the two above).
interface_rate = njit(cache=True)(physics.interface_rate)
interface_slope = njit(cache=True)(physics.interface_slope)

_LAYER_A, _LAYER_B = layer.DISPLACEMENT_FLOOR, layer.DISPLACEMENT_DROP
_LAYER_C, _LAYER_B3 = layer.DISPLACEMENT_DECAY, layer.COMPLIANCE_CUBIC


@njit(cache=True)
def contact_curvature(a, delta, m):
    """(∂²G/∂ã², ∂²G/∂ã∂δ̃, ∂²G/∂δ̃²) at (ã, δ̃) [-], for the capped mode's Jacobian.

    Half-space (s = ã² − δ̃, G = 3s²/(8ã))::

        G_ãã = (3/8)(8ã − 4s/ã + 2s²/ã³)   G_ãδ̃ = −(3/4)(2 − s/ã²)   G_δ̃δ̃ = 3/(4ã)

    Layer (G = 3 q s²/(8ã), s = δ̃_H(ã) − δ̃, :mod:`vibrosweep.layer`; ' = d/dã)::

        G_ãã = (3/8)[(q'' s² + 4 q' s δ̃_H' + 2 q δ̃_H'² + 2 q s δ̃_H'')/ã
                     − (2 q' s² + 4 q s δ̃_H')/ã² + 2 q s²/ã³]
        G_ãδ̃ = −(3/4)[(q' s + q δ̃_H')/ã − q s/ã²]      G_δ̃δ̃ = 3q/(4ã)

    with q'' = 24 β3 λ² x, δ̃_H'' = 2A + B e^{−y}(2 − 4y + y²), x = λã, y = c x."""
    if m[M_LAYER] == 0.0:
        s = a * a - delta
        return (0.375 * (8.0 * a - 4.0 * s / a + 2.0 * s * s / (a * a * a)),
                -0.75 * (2.0 - s / (a * a)), 0.75 / a)
    lam = m[M_LAYER]
    r = layer_contact(a, delta, lam)
    s, ddh, q, dq = r[0], r[8], r[10], r[11]
    x = lam * a
    y = _LAYER_C * x
    d2h = 2.0 * _LAYER_A + _LAYER_B * math.exp(-y) * (2.0 - 4.0 * y + y * y)
    d2q = 24.0 * _LAYER_B3 * lam * lam * x
    g_aa = 0.375 * ((d2q * s * s + 4.0 * dq * s * ddh + 2.0 * q * ddh * ddh + 2.0 * q * s * d2h) / a
                    - (2.0 * dq * s * s + 4.0 * q * s * ddh) / (a * a)
                    + 2.0 * q * s * s / (a * a * a))
    g_ad = -0.75 * ((dq * s + q * ddh) / a - q * s / (a * a))
    return g_aa, g_ad, 0.75 * q / a


@njit(cache=True)
def capped_rate_gradient(t, y, m):
    """The capped mode's crack rate and its gradient: (ã', ∂ã'/∂x̃, ∂ã'/∂x̃', ∂ã'/∂ã, ∂ã'/∂t̃).

    On the truncated law's cap the crack runs as fast as holding G = G_C (m[M_MAX_TOUGH])
    needs: dG/dt̃ = G_ã ã' + G_δ̃ δ̃' = −κ (G − G_C), the index-reduced constraint with the
    drift correction κ = CAP_RELAXATION/τ, so

        ã' = −φ/G_ã,   φ = G_δ̃ δ̃' + κ (G − G_C),   δ̃' = x̃' + x̃_b'(t̃)

    (the crack speed −ã' is G_δ̃ δ̃'/G_ã on the cap; G_ã > 0 before the fold). With
    ∂(−φ/G_ã) = (−∂φ − ã' ∂G_ã)/G_ã and x̃_b'' = −f̃² x̃_b."""
    x = y[0]
    v = y[1]
    a = y[2]
    xb, dxb, _xk, _dxk = drive(t, m)
    delta = x + xb
    _s, g, _fc, _fc_da, _fc_dd, g_da, g_dd = contact(a, delta, m)
    g_aa, g_ad, g_d2 = contact_curvature(a, delta, m)
    ddxb = -m[M_FREQ] * m[M_FREQ] * xb
    dd = v + dxb
    kappa = CAP_RELAXATION / threshold_time_scale(m[M_PERIOD])
    da = -(g_dd * dd + kappa * (g - m[M_MAX_TOUGH])) / g_da
    ph_x = g_d2 * dd + kappa * g_dd
    ph_a = g_ad * dd + kappa * g_da
    ph_t = g_d2 * dxb * dd + g_dd * ddxb + kappa * g_dd * dxb
    return (da, (-ph_x - da * g_ad) / g_da, -g_dd / g_da, (-ph_a - da * g_aa) / g_da,
            (-ph_t - da * g_ad * dxb) / g_da)


@njit(cache=True)
def threshold_time_scale(period):
    """τ = min(T̃, 1) [-], the time unit of VANISH_TIME, H_MIN_* and ROSENBROCK_SPAN.

    The fastest time scale the model has besides its stiff stretches: the vibration period when
    it is shorter than 1/ω_n (the unit of t̃), else 1 (also without vibration, period 0)."""
    if period > 0.0 and period < 1.0:
        return period
    return 1.0


@njit(cache=True)
def drive(t, m):
    """Base position, its rate, spring-top position and its rate at t̃: (x̃_b, x̃_b', x̃_k, x̃_k')."""
    xb = 0.0
    dxb = 0.0
    if t >= m[M_TON] and m[M_XB] != 0.0:
        ph = m[M_FREQ] * (t - m[M_TON])
        xb = m[M_XB] * math.sin(ph)
        dxb = m[M_XB] * m[M_FREQ] * math.cos(ph)
    xk = m[M_XK0]
    dxk = 0.0
    if t >= m[M_TU]:
        xk += m[M_RATE] * (t - m[M_TU])
        dxk = m[M_RATE]
    return xb, dxb, xk, dxk


@njit(cache=True)
def rhs(t, y, m, out, capped=0):
    """Full model right-hand side (docs/model.md §3) for y = (x̃, x̃', ã, ∫F̃_k, ∫ã) into ``out``.

    Returns False, leaving ``out`` undefined, when the state is outside the physical domain
    (ã ≤ 0 or ã² − δ̃ ≤ 0) or a rate is not finite: the caller must reject the step.
    ``capped`` 1: the truncated law's capped mode (ã' from :func:`capped_rate_gradient`,
    False also at and beyond the fold, ∂G/∂ã ≤ 0); 0 the law's free ã'(G).
    """
    x = y[0]
    v = y[1]
    a = y[2]
    xb, dxb, xk, dxk = drive(t, m)
    delta = x + xb
    if not a > 0.0:
        return False
    s, g, fc, fc_da, fc_dd, g_da, g_dd = contact(a, delta, m)
    if not s > 0.0:
        return False
    acc = (fc - 4.0 / 3.0) / m[M_K] - 2.0 * m[M_ZETA] * v - (x - xk)
    if capped == 0:
        da = interface_rate(g, m[M_V0], m[M_INV_ALPHA], m[M_LAW], m[M_CRIT_SPEED],
                            m[M_MAX_TOUGH])
    else:
        if not g_da > 0.0:
            return False
        kappa = CAP_RELAXATION / threshold_time_scale(m[M_PERIOD])
        da = -(g_dd * (v + dxb) + kappa * (g - m[M_MAX_TOUGH])) / g_da
    if not (math.isfinite(acc) and math.isfinite(da)):
        return False
    out[0] = v
    out[1] = acc
    out[2] = da
    out[3] = m[M_K] * (x - xk) + 4.0 / 3.0
    out[4] = a
    if y.shape[0] == VARIATIONAL_SIZE:
        # variational equations S' = J S for the 3×3 sensitivity S = ∂y(t)/∂y(t0), row-major;
        # J as in :func:`jacobian`, whose zero entries are skipped here
        j10 = fc_dd / m[M_K] - 1.0
        j11 = -2.0 * m[M_ZETA]
        j12 = fc_da / m[M_K]
        if capped != 0:  # the capped mode's ã row depends on x̃' too
            _da, j20, j21, j22, _dt = capped_rate_gradient(t, y, m)
        else:
            dda_dg = interface_slope(g, m[M_V0], m[M_INV_ALPHA], m[M_LAW], m[M_CRIT_SPEED],
                                     m[M_MAX_TOUGH])
            j20 = dda_dg * g_dd
            j21 = 0.0
            if m[M_LAYER] == 0.0:  # as before the layer, to the last bit
                j22 = dda_dg * 0.375 * (4.0 * s - s * s / (a * a))
            else:
                j22 = dda_dg * g_da
        for c in range(3):
            s0 = y[5 + c]
            s1 = y[8 + c]
            s2 = y[11 + c]
            out[5 + c] = s1
            out[8 + c] = j10 * s0 + j11 * s1 + j12 * s2
            out[11 + c] = j20 * s0 + j21 * s1 + j22 * s2
    return True


@njit(cache=True)
def jacobian(t, y, m, jac, dfdt, capped=0):
    """Analytic Jacobian ∂f/∂(x̃, x̃', ã) (3×3) and ∂f/∂t̃ (3) of the physical states (of the
    truncated law's capped mode with ``capped`` 1: :func:`capped_rate_gradient`)."""
    x = y[0]
    a = y[2]
    xb, dxb, xk, dxk = drive(t, m)
    delta = x + xb
    _s, g, _fc, fc_da, fc_dd, dg_da, dg_dd = contact(a, delta, m)
    k = m[M_K]
    dda_dg = interface_slope(g, m[M_V0], m[M_INV_ALPHA], m[M_LAW], m[M_CRIT_SPEED],
                             m[M_MAX_TOUGH])
    jac[0, 0] = 0.0
    jac[0, 1] = 1.0
    jac[0, 2] = 0.0
    jac[1, 0] = fc_dd / k - 1.0
    jac[1, 1] = -2.0 * m[M_ZETA]
    jac[1, 2] = fc_da / k
    jac[2, 0] = dda_dg * dg_dd
    jac[2, 1] = 0.0
    jac[2, 2] = dda_dg * dg_da
    dfdt[0] = 0.0
    dfdt[1] = fc_dd * dxb / k + dxk
    dfdt[2] = dda_dg * dg_dd * dxb
    if capped != 0:
        _da, jac[2, 0], jac[2, 1], jac[2, 2], dfdt[2] = capped_rate_gradient(t, y, m)


@njit(cache=True)
def solve3(mat, b, out):
    """Solve the 3×3 system mat·out = b by Gaussian elimination with partial pivoting.

    ``mat`` is overwritten. Returns False when it is singular or not finite."""
    rhs_ = np.empty(3)
    for i in range(3):
        rhs_[i] = b[i]
    for col in range(3):
        piv = col
        for r in range(col + 1, 3):
            if abs(mat[r, col]) > abs(mat[piv, col]):
                piv = r
        if not (abs(mat[piv, col]) > 0.0) or not math.isfinite(mat[piv, col]):
            return False
        if piv != col:
            for c in range(3):
                tmp = mat[col, c]
                mat[col, c] = mat[piv, c]
                mat[piv, c] = tmp
            tmp = rhs_[col]
            rhs_[col] = rhs_[piv]
            rhs_[piv] = tmp
        for r in range(col + 1, 3):
            f = mat[r, col] / mat[col, col]
            for c in range(col, 3):
                mat[r, c] -= f * mat[col, c]
            rhs_[r] -= f * rhs_[col]
    for i in range(2, -1, -1):
        acc = rhs_[i]
        for c in range(i + 1, 3):
            acc -= mat[i, c] * out[c]
        out[i] = acc / mat[i, i]
    return True


@njit(cache=True)
def hermite(t0, t1, y0, y1, d0, d1, t):
    """Cubic Hermite interpolant through (t0, y0, y0'=d0) and (t1, y1, y1'=d1), at t."""
    h = t1 - t0
    if h <= 0.0:
        return y1
    s = (t - t0) / h
    s2 = s * s
    s3 = s2 * s
    return ((2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + s) * h * d0
            + (-2 * s3 + 3 * s2) * y1 + (s3 - s2) * h * d1)


@njit(cache=True)
def error_norm(err, y0, y1, rtol, atol):
    """RMS of the error over the three physical states, scaled by atol + rtol·max|y|."""
    acc = 0.0
    for i in range(3):
        sc = atol + rtol * max(abs(y0[i]), abs(y1[i]))
        e = err[i] / sc
        acc += e * e
    return math.sqrt(acc / 3.0)


@njit(cache=True)
def step_error(nst, err, y, ynew, rtol, atol):
    """Error norm of a step (inf when a stage left the domain, nst < 0) and its verdict."""
    if nst <= 0:
        return math.inf, False
    en = error_norm(err, y, ynew, rtol, atol)
    return en, en <= 1.0 and math.isfinite(en)


@njit(cache=True)
def step_factor(en, order_exp, accepted, after_reject):
    """Factor for the next step size: 0.9 en^(−1/(p+1)) within [0.2, 5] (not above 1 right
    after a rejection); a quarter when the error is not finite (a stage left the domain)."""
    if not math.isfinite(en):
        return 0.25
    cap = 1.0 if (after_reject or not accepted) else 5.0
    fac = 0.9 * en ** (-order_exp) if en > 0.0 else cap
    return max(0.2, min(cap, fac))


@njit(cache=True)
def dopri5_step(t, y, h, k, m, ynew, err, ytmp, capped=0):
    """One Dormand–Prince 5(4) step from (t, y) with FSAL stage k[0] = f(t, y) already set
    (every stage in the truncated law's mode ``capped``, see :func:`rhs`).

    Writes y(t+h) to ``ynew``, the embedded error to ``err`` and f(t+h, ynew) to k[6].
    Returns the number of stages evaluated, negated when a stage left the domain."""
    c2, c3, c4, c5 = 0.2, 0.3, 0.8, 8.0 / 9.0
    a21 = 0.2
    a31, a32 = 3.0 / 40.0, 9.0 / 40.0
    a41, a42, a43 = 44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0
    a51, a52, a53, a54 = 19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0
    a61, a62, a63, a64, a65 = (9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0,
                               -5103.0 / 18656.0)
    b1, b3, b4, b5, b6 = 35.0 / 384.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0
    e1, e3, e4, e5, e6, e7 = (-71.0 / 57600.0, 71.0 / 16695.0, -71.0 / 1920.0, 17253.0 / 339200.0,
                              -22.0 / 525.0, 1.0 / 40.0)
    n = y.shape[0]
    for i in range(n):
        ytmp[i] = y[i] + h * a21 * k[0, i]
    if not rhs(t + c2 * h, ytmp, m, k[1], capped):
        return -1
    for i in range(n):
        ytmp[i] = y[i] + h * (a31 * k[0, i] + a32 * k[1, i])
    if not rhs(t + c3 * h, ytmp, m, k[2], capped):
        return -2
    for i in range(n):
        ytmp[i] = y[i] + h * (a41 * k[0, i] + a42 * k[1, i] + a43 * k[2, i])
    if not rhs(t + c4 * h, ytmp, m, k[3], capped):
        return -3
    for i in range(n):
        ytmp[i] = y[i] + h * (a51 * k[0, i] + a52 * k[1, i] + a53 * k[2, i] + a54 * k[3, i])
    if not rhs(t + c5 * h, ytmp, m, k[4], capped):
        return -4
    for i in range(n):
        ytmp[i] = y[i] + h * (a61 * k[0, i] + a62 * k[1, i] + a63 * k[2, i] + a64 * k[3, i]
                              + a65 * k[4, i])
    if not rhs(t + h, ytmp, m, k[5], capped):
        return -5
    for i in range(n):
        ynew[i] = y[i] + h * (b1 * k[0, i] + b3 * k[2, i] + b4 * k[3, i] + b5 * k[4, i]
                              + b6 * k[5, i])
    if not rhs(t + h, ynew, m, k[6], capped):
        return -6
    for i in range(n):
        err[i] = h * (e1 * k[0, i] + e3 * k[2, i] + e4 * k[3, i] + e5 * k[4, i] + e6 * k[5, i]
                      + e7 * k[6, i])
    return 6


@njit(cache=True)
def rosenbrock_step(t, y, h, k, m, ynew, err, ytmp, jac, dfdt, wmat, capped=0):
    """One Rosenbrock step (Shampine & Reichelt 1997, "ode23s") with f(t, y) in k[0].

    W = I − h d J; k1 = W⁻¹(F0 + h d T); F1 = f(t + h/2, y + h/2 k1); k2 = W⁻¹(F1 − k1) + k1;
    y1 = y + h k2; F2 = f(t + h, y1); k3 = W⁻¹(F2 − e32 (k2 − F1) − 2 (k1 − F0) + h d T);
    err = h/6 (k1 − 2 k2 + k3). Quadrature states (no feedback) take the same stage formulas
    with their exact rows of W. f(t + h, y1) is left in k[6]. Returns the number of function
    evaluations, negated when a stage left the domain or W was singular. ``capped``: the
    truncated law's mode, as for :func:`dopri5_step`."""
    d = ROS_D
    jacobian(t, y, m, jac, dfdt, capped)
    kq = m[M_K]
    xb, dxb, xk, dxk = drive(t, m)
    # rows 3, 4 of J (quadratures): dF_k/dx = k, dF_k/dt = -k xk'; d(a)/da = 1
    hd = h * d
    b = np.empty(3)
    k1 = np.empty(5)
    k2 = np.empty(5)
    k3 = np.empty(5)
    sol = np.empty(3)
    # --- k1
    for r in range(3):
        for c in range(3):
            wmat[r, c] = -hd * jac[r, c]
        wmat[r, r] += 1.0
        b[r] = k[0, r] + hd * dfdt[r]
    if not solve3(wmat, b, sol):
        return -1
    for r in range(3):
        k1[r] = sol[r]
    k1[3] = k[0, 3] + hd * (-kq * dxk) + hd * kq * k1[0]
    k1[4] = k[0, 4] + hd * k1[2]
    # --- F1
    for i in range(5):
        ytmp[i] = y[i] + 0.5 * h * k1[i]
    if not rhs(t + 0.5 * h, ytmp, m, k[1], capped):
        return -1
    # --- k2 = W^-1 (F1 - k1) + k1
    for r in range(3):
        for c in range(3):
            wmat[r, c] = -hd * jac[r, c]
        wmat[r, r] += 1.0
        b[r] = k[1, r] - k1[r]
    if not solve3(wmat, b, sol):
        return -2
    for r in range(3):
        k2[r] = sol[r] + k1[r]
    k2[3] = (k[1, 3] - k1[3]) + hd * kq * sol[0] + k1[3]
    k2[4] = (k[1, 4] - k1[4]) + hd * sol[2] + k1[4]
    for i in range(5):
        ynew[i] = y[i] + h * k2[i]
    if not rhs(t + h, ynew, m, k[6], capped):
        return -2
    # --- k3
    for r in range(3):
        for c in range(3):
            wmat[r, c] = -hd * jac[r, c]
        wmat[r, r] += 1.0
        b[r] = (k[6, r] - ROS_E32 * (k2[r] - k[1, r]) - 2.0 * (k1[r] - k[0, r])
                + hd * dfdt[r])
    if not solve3(wmat, b, sol):
        return -3
    for r in range(3):
        k3[r] = sol[r]
    b3 = (k[6, 3] - ROS_E32 * (k2[3] - k[1, 3]) - 2.0 * (k1[3] - k[0, 3]) + hd * (-kq * dxk))
    k3[3] = b3 + hd * kq * k3[0]
    b4 = (k[6, 4] - ROS_E32 * (k2[4] - k[1, 4]) - 2.0 * (k1[4] - k[0, 4]))
    k3[4] = b4 + hd * k3[2]
    for i in range(5):
        err[i] = h / 6.0 * (k1[i] - 2.0 * k2[i] + k3[i])
    return 3


@njit(cache=True)
def _ring_has_room(iwork, ring):
    """Make room for one more node, compacting the buffer if possible; False when full."""
    n = iwork[I_RING_N]
    if n < ring.shape[0]:
        return True
    lo = iwork[I_RING_LO]
    if lo == 0:
        return False
    # drop the nodes older than the interval that holds t̃ − T̃
    for r in range(lo, n):
        for c in range(RING_COLS):
            ring[r - lo, c] = ring[r, c]
    iwork[I_RING_LO] = 0
    iwork[I_RING_N] = n - lo
    return True


@njit(cache=True)
def hermite_slope_square_integral(t0, t1, y0, y1, d0, d1):
    """∫_{t0}^{t1} p'(t)² dt of the cubic Hermite interpolant p of :func:`hermite`.

    With h = t1 − t0, D = y1 − y0, m_i = h d_i (exact for a cubic; 0 when h ≤ 0)::

        ∫ p'² dt = [6/5 D² + 2/15 (m0² + m1²) − 1/5 D (m0 + m1) − 1/15 m0 m1] / h
    """
    h = t1 - t0
    if h <= 0.0:
        return 0.0
    dd = y1 - y0
    m0 = h * d0
    m1 = h * d1
    return (1.2 * dd * dd + (2.0 / 15.0) * (m0 * m0 + m1 * m1) - 0.2 * dd * (m0 + m1)
            - m0 * m1 / 15.0) / h


@njit(cache=True)
def parabola_peak(ta, tm, tc, fa, fm, fc):
    """Extreme value of the parabola through (ta, fa), (tm, fm), (tc, fc), ta < tm < tc, for a
    middle node that is an extreme (fm ≥ both neighbours or ≤ both): the vertex value when
    the vertex lies in (ta, tc), else fm. With Δa = fa − fm, Δc = fc − fm, ha = ta − tm,
    hc = tc − tm the parabola is fm + b s + c s² (s = t − tm), c = (Δa/ha − Δc/hc)/(ha − hc),
    b = Δa/ha − c ha, and its vertex value fm − b²/(4c)."""
    ha = ta - tm
    hc = tc - tm
    if not (ha < 0.0 < hc):
        return fm
    c = ((fa - fm) / ha - (fc - fm) / hc) / (ha - hc)
    if c == 0.0:
        return fm
    b = (fa - fm) / ha - c * ha
    sv = -b / (2.0 * c)
    if not (ha < sv < hc):
        return fm
    return fm - b * b / (4.0 * c)


@njit(cache=True)
def _record_speeds(ring, n, t1, a1, da1, m, opts):
    """Crack-speed columns of the new ring node n at t1 from node n − 1: ã' = da1, Q += the
    step's ∫ã'² dt̃ over the Hermite interpolant of ã, the running maxima of −ã' and ã' (over
    nodes, a peak at node n − 1 refined by :func:`parabola_peak`: node values alone miss the
    peak between them by ~(h/τ)², 2 % at rtol 1e-6 on a fast scene), and, for a step in the
    unloading (it starts at or after t̃_u), its duration and the part of it at opening speeds
    −ã' above opts[O_SPEED_HI] (ã' linear over the step)."""
    p = n - 1
    t0 = ring[p, R_T]
    ring[n, R_DA] = da1
    ring[n, R_Q] = ring[p, R_Q] + hermite_slope_square_integral(t0, t1, ring[p, R_A], a1,
                                                                ring[p, R_DA], da1)
    vopen = max(ring[p, R_VOPEN], -da1)
    vclose = max(ring[p, R_VCLOSE], da1)
    if p >= 1:
        # a peak of ã' at node p: the vertex of the parabola through nodes p − 1, p, n
        ta, tm = ring[p - 1, R_T], t0
        da_a, da_m = ring[p - 1, R_DA], ring[p, R_DA]
        if -da_m >= -da_a and -da_m >= -da1:
            vopen = max(vopen, -parabola_peak(ta, tm, t1, da_a, da_m, da1))
        if da_m >= da_a and da_m >= da1:
            vclose = max(vclose, parabola_peak(ta, tm, t1, da_a, da_m, da1))
    ring[n, R_VOPEN] = vopen
    ring[n, R_VCLOSE] = vclose
    ring[n, R_TBEYOND] = ring[p, R_TBEYOND]
    ring[n, R_TOBS] = ring[p, R_TOBS]
    if t0 >= m[M_TU]:
        dt = t1 - t0
        ring[n, R_TOBS] += dt
        hi = opts[O_SPEED_HI]
        s0 = -ring[p, R_DA]
        s1 = -da1
        if s0 > hi and s1 > hi:
            ring[n, R_TBEYOND] += dt
        elif s0 > hi or s1 > hi:
            ring[n, R_TBEYOND] += dt * (max(s0, s1) - hi) / abs(s1 - s0)


@njit(cache=True)
def _record_moving_average(t1, y1, f1, a1, da1, m, opts, work, iwork, ring):
    """Push the node at t1 (room must have been made) and update the one-period moving
    averages, their maximum and the averages at the start of unloading. Windows that start
    before work[W_WSTART], the earliest time the ring's nodes cover, are not complete and are
    left out. At the start of a run the ring holds a node one period before vibration onset
    (the rest state before onset completes the first windows, see
    :class:`vibrosweep.solvers.dopri5.Workspace`), so no window is left out; only after the
    cycle-skipping method re-entered full resolution (no rest state before that) are the
    windows of the first period left out."""
    n = iwork[I_RING_N]
    ring[n, R_T] = t1
    ring[n, R_IF] = y1[3]
    ring[n, R_F] = f1
    ring[n, R_IA] = y1[4]
    ring[n, R_A] = a1
    _record_speeds(ring, n, t1, a1, da1, m, opts)
    n += 1
    iwork[I_RING_N] = n
    period = m[M_PERIOD]
    if period > 0.0:
        tb = t1 - period
        if tb < work[W_WSTART]:
            # the window is not full yet (less than a period of vibration)
            if t1 == m[M_TU]:
                work[W_ABAR_U] = a1
                work[W_FBAR_U] = f1
            return
        lo = iwork[I_RING_LO]
        while lo + 1 < n - 1 and ring[lo + 1, R_T] <= tb:
            lo += 1
        iwork[I_RING_LO] = lo
        t0 = ring[lo, R_T]
        tt = ring[lo + 1, R_T]
        if_b = hermite(t0, tt, ring[lo, R_IF], ring[lo + 1, R_IF], ring[lo, R_F],
                       ring[lo + 1, R_F], tb)
        ia_b = hermite(t0, tt, ring[lo, R_IA], ring[lo + 1, R_IA], ring[lo, R_A],
                       ring[lo + 1, R_A], tb)
        mf = (y1[3] - if_b) / period
        ma = (y1[4] - ia_b) / period
    else:
        # no vibration: the averages are the instantaneous values
        iwork[I_RING_LO] = n - 1
        mf = f1
        ma = a1
        lo, t0, tt, tb = 0, 0.0, 0.0, 0.0
    if t1 == m[M_TU]:
        work[W_ABAR_U] = ma
        work[W_FBAR_U] = mf
    if mf > 0.0 and mf >= m[M_MAX_STRESS] * math.pi * ma * ma and _strength_reached(
            t1, mf, ma, m, work, iwork):
        return
    # maximum of M over nodes, refined by a parabola through the three nodes around it
    nm = iwork[I_NM]
    if nm >= 2 and work[W_M1] >= work[W_M2] and work[W_M1] >= mf and work[W_M1] >= work[W_MAXM]:
        ta, tm, tc = work[W_TM2], work[W_TM1], t1
        fa, fm, fc = work[W_M2], work[W_M1], mf
        den = (tm - ta) * (fm - fc) - (tm - tc) * (fm - fa)
        if den != 0.0 and ta < tm < tc:
            tv = tm - 0.5 * ((tm - ta) ** 2 * (fm - fc) - (tm - tc) ** 2 * (fm - fa)) / den
            if ta < tv < tc:
                pv = (fa * (tv - tm) * (tv - tc) / ((ta - tm) * (ta - tc))
                      + fm * (tv - ta) * (tv - tc) / ((tm - ta) * (tm - tc))
                      + fc * (tv - ta) * (tv - tm) / ((tc - ta) * (tc - tm)))
                if pv > work[W_MAXM]:
                    work[W_MAXM] = pv
                    work[W_TMAXM] = tv
                    work[W_AMAXM] = work[W_A1]
                    # the speed diagnostics stay those recorded at the middle node
    if mf > work[W_MAXM]:
        work[W_MAXM] = mf
        work[W_TMAXM] = t1
        work[W_AMAXM] = ma
        if period > 0.0:  # the RMS of ã' over the window, as the averages above
            q_b = hermite(t0, tt, ring[lo, R_Q], ring[lo + 1, R_Q], ring[lo, R_DA] ** 2,
                          ring[lo + 1, R_DA] ** 2, tb)
            work[W_RMS_PO] = math.sqrt(max(ring[n - 1, R_Q] - q_b, 0.0) / period)
        else:
            work[W_RMS_PO] = abs(da1)
        work[W_VOPEN] = ring[n - 1, R_VOPEN]
        work[W_VCLOSE] = ring[n - 1, R_VCLOSE]
        work[W_TBEYOND] = ring[n - 1, R_TBEYOND]
        work[W_TOBS] = ring[n - 1, R_TOBS]
    gap = opts[O_DROP_GAP]
    if gap > 0.0:
        below = work[W_MAXM] - mf
        size = abs(work[W_MAXM])
        bound = gap * size
        for k in range(DROP_TIERS):
            if not below <= bound:
                break
            work[W_TABOVE + k] = t1
            bound *= DROP_TIER_RATIO
    work[W_M2] = work[W_M1]
    work[W_TM2] = work[W_TM1]
    work[W_A2] = work[W_A1]
    work[W_M1] = mf
    work[W_TM1] = t1
    work[W_A1] = ma
    iwork[I_NM] = nm + 1


@njit(cache=True)
def _beyond_fold(t, y, m):
    """True beyond the fold of the JKR curve at fixed δ̃, where ∂G/∂ã ≤ 0 (shrinking the
    contact no longer lowers G): on the half-space s = ã² − δ̃ ≥ 4ã², as
    ∂G/∂ã = (3s/8)(4 − s/ã²); on a layer the sign of its ∂G/∂ã (:func:`contact`)."""
    a = y[2]
    if m[M_LAYER] == 0.0:
        s = a * a - (y[0] + drive(t, m)[0])
        return s >= 4.0 * a * a
    return contact(a, y[0] + drive(t, m)[0], m)[5] <= 0.0


CAP_STAY, CAP_SWITCH, CAP_RETRY, CAP_FOLD = range(4)


@njit(cache=True)
def _cap_mode_at(t, y, m, eta):
    """The truncated law's mode a run (re)starting at (t̃, y) is in: 1 (capped) where G is at
    the cap, G ≥ G_C (1 − η), before the fold (∂G/∂ã > 0) and the motion needs a speed of at
    least ṽ_C there to hold it (:func:`capped_rate_gradient`), else 0 (free)."""
    if m[M_LAW] != 1.0 or not y[2] > 0.0:
        return 0
    xb = drive(t, m)[0]
    s, g, _fc, _fa, _fd, g_da, _gd = contact(y[2], y[0] + xb, m)
    if not (s > 0.0 and g >= m[M_MAX_TOUGH] * (1.0 - eta) and g_da > 0.0):
        return 0
    return 1 if -capped_rate_gradient(t, y, m)[0] >= m[M_CRIT_SPEED] else 0


@njit(cache=True)
def _crossing_fraction(f0, d0, f1, h):
    """θ in (0, 1) where a function of time with f(0) = f0 < 0, f'(0) = d0 and f(h) = f1 > 0
    crosses 0, from the quadratic through these (its first root in (0, h]; the secant's θ
    = f0/(f0 − f1) where the quadratic has none there)."""
    secant = f0 / (f0 - f1)
    c = (f1 - f0 - d0 * h) / (h * h)
    if c == 0.0:
        root = -f0 / d0 if d0 > 0.0 else -1.0
    else:
        disc = d0 * d0 - 4.0 * c * f0
        if not disc >= 0.0:
            return min(secant, CAP_SECANT_MAX)
        sq = math.sqrt(disc)
        # the roots (−d0 ± sq)/(2c), the smaller positive one, without cancellation
        q = -0.5 * (d0 + sq) if d0 >= 0.0 else -0.5 * (d0 - sq)
        r1 = q / c
        r2 = f0 / q if q != 0.0 else -1.0
        root = -1.0
        for r in (r1, r2):
            if 0.0 < r <= h and (root < 0.0 or r < root):
                root = r
    if not (0.0 < root <= h):
        return min(secant, CAP_SECANT_MAX)
    return min(root / h, CAP_SECANT_MAX)


@njit(cache=True)
def _hermite_excursion(f0, d0, f1, d1, h, margin):
    """θ in (0, 1) of the first crossing of 0 by the cubic Hermite interpolant through
    (0, f0, f'(0) = d0) and (h, f1, f'(h) = d1) where that cubic exceeds ``margin`` > 0
    inside the step though both ends are below it (a switch crossed and crossed back within
    one step), else −1. With m_i = h d_i, p'(s) = A s² + B s + m0,
    A = 6 f0 + 3 m0 − 6 f1 + 3 m1, B = −6 f0 − 4 m0 + 6 f1 − 2 m1; the crossing by bisection
    on [0, s*] to 1e-12, s* the first interior maximum above ``margin``."""
    if not (f0 < 0.0 and f1 <= margin):
        return -1.0
    m0 = h * d0
    m1 = h * d1
    qa = 6.0 * f0 + 3.0 * m0 - 6.0 * f1 + 3.0 * m1
    qb = -6.0 * f0 - 4.0 * m0 + 6.0 * f1 - 2.0 * m1
    # the interior critical points, in increasing order
    s1 = -1.0
    s2 = -1.0
    if qa == 0.0:
        if qb != 0.0:
            s1 = -m0 / qb
    else:
        disc = qb * qb - 4.0 * qa * m0
        if disc >= 0.0:
            sq = math.sqrt(disc)
            r1 = (-qb - sq) / (2.0 * qa)
            r2 = (-qb + sq) / (2.0 * qa)
            s1 = min(r1, r2)
            s2 = max(r1, r2)
    for sc in (s1, s2):
        if 0.0 < sc < 1.0 and hermite(0.0, 1.0, f0, f1, m0, m1, sc) > margin:
            lo = 0.0
            hi = sc
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                if hermite(0.0, 1.0, f0, f1, m0, m1, mid) > 0.0:
                    hi = mid
                else:
                    lo = mid
                if hi - lo < 1e-12:
                    break
            return hi
    return -1.0


@njit(cache=True)
def _work_ratio_rate(t, y, da, m):
    """(G, dG/dt̃) at (t̃, y) for the crack rate ã' = da: G_ã ã' + G_δ̃ (x̃' + x̃_b')."""
    xb, dxb, _xk, _dxk = drive(t, m)
    c = contact(y[2], y[0] + xb, m)
    return c[1], c[5] * da + c[6] * (y[1] + dxb)


@njit(cache=True)
def _capped_speed_rate(t, y, da, m):
    """d(−ã')/dt̃ along the capped flow at (t̃, y) with ã' = da there: −(∇ã' · y' + ∂ã'/∂t̃)
    (:func:`capped_rate_gradient`), y' = (x̃', x̃'', ã')."""
    _da, d_x, d_v, d_a, d_t = capped_rate_gradient(t, y, m)
    xb, _dxb, xk, _dxk = drive(t, m)
    acc = ((contact(y[2], y[0] + xb, m)[2] - 4.0 / 3.0) / m[M_K] - 2.0 * m[M_ZETA] * y[1]
           - (y[0] - xk))
    return -(d_x * y[1] + d_v * acc + d_a * da + d_t)


@njit(cache=True)
def _cap_event(t0, y0, da0, t1, y1, da1, capped, m, eta):
    """The truncated law's switch at the end of an accepted step (t̃0, y0, ã'0) → (t̃1, y1, ã'1)
    in mode ``capped``: (CAP_STAY, 1, 0), (CAP_SWITCH, 1, 0) to the other mode, (CAP_FOLD, 1, 0)
    at the cap beyond the fold (the abrupt detachment), or (CAP_RETRY, θ, f): the step crossed
    the switch by more than η (relative), ending at f of its switching function (G − G_C
    entering, ṽ_C (1 − η/2) + ã' leaving; 0 when it crossed and crossed back); retry it with
    h θ, θ the crossing of the quadratic through the switching function's value and slope at
    the start and f (:func:`_crossing_fraction`), or of the cubic through its values and
    slopes at both ends when the switch lies inside the step (:func:`_hermite_excursion`).

    Free → capped where the step ends at G within G_C (1 ± η) (or above, when it started
    there) while opening and the motion needs at least ṽ_C to hold G there (else G falls
    back: stays free); capped → free where the speed −ã' that holds G falls to
    [ṽ_C (1 − η), ṽ_C), where it meets the law's ṽ_C at G_C (ã' is continuous there;
    entering the cap it jumps from −ṽ_C to the holding speed)."""
    gc = m[M_MAX_TOUGH]
    vc = m[M_CRIT_SPEED]
    h = t1 - t0
    if capped == 0:
        g1, dg1 = _work_ratio_rate(t1, y1, da1, m)
        if g1 < gc * (1.0 - eta):
            # below the cap at both ends: did G cross it inside the step?
            g0, dg0 = _work_ratio_rate(t0, y0, da0, m)
            theta = _hermite_excursion(g0 - gc, dg0, g1 - gc, dg1, h, gc * eta)
            if theta > 0.0:
                return CAP_RETRY, theta, 0.0
            return CAP_STAY, 1.0, 0.0
        if not da1 < 0.0:
            return CAP_STAY, 1.0, 0.0
        if g1 > gc * (1.0 + eta):
            g0, dg0 = _work_ratio_rate(t0, y0, da0, m)
            if g0 < gc * (1.0 - eta):  # crossed from below: locate the crossing
                return CAP_RETRY, _crossing_fraction(g0 - gc, dg0, g1 - gc, h), g1 - gc
        if _beyond_fold(t1, y1, m):
            return CAP_FOLD, 1.0, 0.0
        if -capped_rate_gradient(t1, y1, m)[0] >= vc:
            return CAP_SWITCH, 1.0, 0.0
        return CAP_STAY, 1.0, 0.0
    v1 = -da1
    v0 = -da0
    target = vc * (1.0 - 0.5 * eta)
    if v1 >= vc:
        # on the cap at both ends: did the holding speed fall below ṽ_C inside the step?
        if v0 >= vc:
            theta = _hermite_excursion(target - v0, -_capped_speed_rate(t0, y0, da0, m),
                                       target - v1, -_capped_speed_rate(t1, y1, da1, m), h,
                                       0.5 * vc * eta)
            if theta > 0.0:
                return CAP_RETRY, theta, 0.0
        return CAP_STAY, 1.0, 0.0
    if v1 >= vc * (1.0 - eta):
        return CAP_SWITCH, 1.0, 0.0
    if not v0 >= vc:  # the step started below ṽ_C (just after entering): leave the cap
        return CAP_SWITCH, 1.0, 0.0
    dv0 = _capped_speed_rate(t0, y0, da0, m)
    return CAP_RETRY, _crossing_fraction(target - v0, -dv0, target - v1, h), target - v1


@njit(cache=True)
def _fold_time(t, y, m):
    """Time [-] the capped mode at (t̃, y) has left to the fold, estimated as G_ã/(−2 dG_ã/dt̃)
    (along the cap G_ã vanishes like the square root of the time left); 0 at or beyond the
    fold, inf while G_ã grows."""
    xb, dxb, _xk, _dxk = drive(t, m)
    delta = y[0] + xb
    g_da = contact(y[2], delta, m)[5]
    if not g_da > 0.0:
        return 0.0
    g_aa, g_ad, _g_d2 = contact_curvature(y[2], delta, m)
    rate = g_aa * capped_rate_gradient(t, y, m)[0] + g_ad * (y[1] + dxb)
    if not rate < 0.0:
        return math.inf
    return g_da / (-2.0 * rate)


@njit(cache=True)
def _strength_reached(t1, mf, ma, m, work, iwork):
    """The strength criterion: the mean tensile stress M/(π ā²) of the one-period averages
    reached σ̃_max between the previous node and this one. The crossing is found on the
    straight line between the two nodes' (M, ā) (at this node when there is no previous
    one). When M there is at least the maximum so far, it becomes the pull-off, the run ends
    there (work[W_TSTRENGTH] = work[W_TDET] is its time) and True is returned. Below the
    maximum the run was already detaching (ā → 0 sends M/(π ā²) to infinity at the end of
    every run): the instability set the pull-off, False is returned and the run goes on."""
    sigma = m[M_MAX_STRESS] * math.pi
    theta = 1.0
    if iwork[I_NM] >= 1:
        g1 = work[W_M1] - sigma * work[W_A1] * work[W_A1]
        g2 = mf - sigma * ma * ma
        if g1 < 0.0 and g2 > g1:
            theta = g1 / (g1 - g2)
        mc = work[W_M1] + theta * (mf - work[W_M1])
        ac = work[W_A1] + theta * (ma - work[W_A1])
        tc = work[W_TM1] + theta * (t1 - work[W_TM1])
    else:
        mc, ac, tc = mf, ma, t1
    if mc < work[W_MAXM]:
        return False
    work[W_MAXM] = mc
    work[W_TMAXM] = tc
    work[W_AMAXM] = ac
    work[W_TSTRENGTH] = tc
    work[W_TDET] = tc
    return True


@njit(cache=True)
def _record_history(t0, y0, f0, t1, y1, f1, m, opts, work, iwork, hist):
    """Append history rows for the accepted step (t0 → t1); room was checked before it."""
    mode = int(opts[O_HIST_MODE])
    if mode == HIST_AVERAGED:
        period = m[M_PERIOD]
        if period > 0.0:
            while work[W_BLOCK_T] + period <= t1:
                te = work[W_BLOCK_T] + period
                if_e = hermite(t0, t1, y0[3], y1[3], f0, f1, te)
                ia_e = hermite(t0, t1, y0[4], y1[4], y0[2], y1[2], te)
                row = iwork[I_HIST_N]
                hist[row, 0] = te - 0.5 * period
                hist[row, 1] = (ia_e - work[W_BLOCK_IA]) / period
                hist[row, 2] = (if_e - work[W_BLOCK_IF]) / period
                iwork[I_HIST_N] = row + 1
                iwork[I_BLOCKS] += 1
                work[W_BLOCK_T] = te
                work[W_BLOCK_IF] = if_e
                work[W_BLOCK_IA] = ia_e
        else:
            row = iwork[I_HIST_N]
            hist[row, 0] = t1
            hist[row, 1] = y1[2]
            hist[row, 2] = f1
            iwork[I_HIST_N] = row + 1
    elif mode == HIST_RAW:
        iwork[I_RAW_COUNT] += 1
        if iwork[I_RAW_COUNT] >= iwork[I_RAW_STRIDE]:
            iwork[I_RAW_COUNT] = 0
            row = iwork[I_HIST_N]
            if row >= int(opts[O_RAW_MAX]):
                # progressive decimation: keep every second sample, double the stride
                half = 0
                for r in range(0, row, 2):
                    for c in range(HIST_RAW_COLS):
                        hist[half, c] = hist[r, c]
                    half += 1
                row = half
                iwork[I_RAW_STRIDE] *= 2
            xb, dxb, xk, dxk = drive(t1, m)
            hist[row, 0] = t1
            hist[row, 1] = y1[0]
            hist[row, 2] = y1[1]
            hist[row, 3] = y1[2]
            hist[row, 4] = y1[0] + xb
            hist[row, 5] = f1
            iwork[I_HIST_N] = row + 1


@njit(cache=True)
def _history_room_needed(h, m, opts):
    """Rows a step of size h may append to the history (0 when none is kept)."""
    mode = int(opts[O_HIST_MODE])
    if mode == HIST_AVERAGED and m[M_PERIOD] > 0.0:
        return int(h / m[M_PERIOD]) + 2
    if mode == HIST_NONE:
        return 0
    return 1


#: the error a step may expect by the steps a period earlier (_step_limit), in tolerances:
#: the controller's own aim, its safety factor 0.9 to the fifth power
PERIOD_STEP_ERROR = 0.9 ** 5


@njit(cache=True)
def _step_limit(t, h, period, steps, iwork):
    """The step from t, ``h`` the controller's, shortened to what the steps accepted one
    vibration period earlier over the same stretch of phase predict: a step k of size h_k
    with error norm e_k then has error e_k (h/h_k)^5 now (order 5 over a motion that changes
    little from one period to the next), so h ≤ h_k (PERIOD_STEP_ERROR/e_k)^(1/5) for each
    step k a period ago that overlaps [t, t + h] (shifted by T̃) — or the step ends where a
    later such step k began.

    The controller alone, after the easy opening phase has let it grow the step up to 5x,
    overshoots on entering the closing phase, where the error rises by orders of magnitude
    within a step: on the rig's tail about 7 of 43 attempts a period were rejected. The step
    record (``steps``: start t̃, size, error norm of each accepted step) keeps the period
    before; the entry looked up moves forward with the steps (iwork[I_STEP_NEXT])."""
    n = iwork[I_STEP_N]
    size = steps.shape[0]
    oldest = max(n - size, 0)
    j = max(iwork[I_STEP_NEXT], oldest)
    target = t - period
    # the entry covering t − T̃: the last one starting at or before it
    while j + 1 < n and steps[(j + 1) % size, 0] <= target:
        j += 1
    iwork[I_STEP_NEXT] = j
    if j >= n or steps[j % size, 0] > target:
        return h  # t − T̃ lies outside the record
    while j < n and steps[j % size, 0] < target + h:
        error = steps[j % size, 2]
        if error > 0.0:
            longest = steps[j % size, 1] * (PERIOD_STEP_ERROR / error) ** 0.2
            # a step k that starts later may also be reached, not entered: end where it began
            h = min(h, max(longest, steps[j % size, 0] - target))
        j += 1
    return h


@njit(cache=True)
def advance(y, k, m, opts, work, iwork, ring, hist, steps_record, max_steps):
    """Integrate the full model in place for at most ``max_steps`` steps.

    Parameters
    ----------
    y : float64[5]      state (x̃, x̃', ã, ∫F̃_k dt̃, ∫ã dt̃) at work[W_T]; updated
    k : float64[7, 5]   stage buffer; k[0] holds f(t, y) when iwork[I_FSAL_OK] is 1
    m : float64[18]     model (see M_*), opts : float64[OPTIONS_SIZE] options (see O_*); with
                        opts[O_IMPLICIT_ONLY] = 1 every step is a Rosenbrock step
    work, iwork         float and integer workspace (see W_*, I_*)
    ring : float64[n, RING_COLS]  moving-average node buffer (columns R_*)
    hist : float64[n, cols]  history buffer
    steps_record : float64[STEP_RECORD, 3]  the accepted steps (start t̃, size, error
                        norm), a ring (iwork[I_STEP_N] written): an explicit step after an
                        accepted one is no longer than the steps of a period earlier over the
                        same phase predict (:func:`_step_limit`)

    Returns a reason code R_*.
    """
    rtol = opts[O_RTOL]
    atol = opts[O_ATOL]
    ynew = np.empty(5)
    err = np.empty(5)
    ytmp = np.empty(5)
    jac = np.empty((3, 3))
    dfdt = np.empty(3)
    wmat = np.empty((3, 3))
    scale_t = threshold_time_scale(m[M_PERIOD])
    t = work[W_T]
    h = work[W_H]
    # the truncated law's exact cap: its mode switches at located step ends (_cap_event)
    law_cap = m[M_LAW] == 1.0
    eta = CAP_EVENT_TOL * rtol
    period = m[M_PERIOD]
    # steps limited by the errors of the steps a period earlier (_step_limit), in vibrating
    # runs of the explicit method outside the truncated law's located switches
    limit_steps = (period > 0.0 and math.isfinite(period) and not law_cap
                   and opts[O_IMPLICIT_ONLY] == 0.0)
    if iwork[I_FSAL_OK] == 0:
        if law_cap:
            iwork[I_CAPPED] = _cap_mode_at(t, y, m, eta)
        if not rhs(t, y, m, k[0], iwork[I_CAPPED]):
            return R_FAILURE
        iwork[I_RHS] += 1
        iwork[I_FSAL_OK] = 1
    steps = 0
    retry_h = 0.0  # the last retried step size from this start and its overshoot
    retry_f = 0.0
    retry_h0 = 0.0  # the step size the controller chose before the retries from this start
    while steps < max_steps:
        capped = iwork[I_CAPPED]
        # the next kink: unloading start, then the end of simulated time
        t_next = m[M_TU] if t < m[M_TU] else m[M_TEND]
        if work[W_TSTOP] < t_next:
            t_next = work[W_TSTOP]
        if (limit_steps and iwork[I_NREJ_ROW] == 0 and iwork[I_MODE] == 0
                and t >= m[M_TON] + period):
            h = _step_limit(t, h, period, steps_record, iwork)
        last = False
        if t + h >= t_next - 1e-12 * max(1.0, abs(t_next)):
            h = t_next - t
            last = True
        if not t + h > t:
            # the step is below the resolution of t (the fallback's H_MIN_IMPLICIT × τ can be,
            # late in a long run): no step advances, which is the step size's collapse
            work[W_T] = t
            work[W_H] = h
            if m[M_LAW] != 0.0 and k[0, 2] < 0.0 and (
                    _beyond_fold(t, y, m) or (capped == 1 and _fold_time(t, y, m) < h)):
                work[W_TDET] = t
                return R_DETACHED
            return R_FAILURE
        if not _ring_has_room(iwork, ring):
            work[W_T] = t
            work[W_H] = h
            return R_NEED_RING
        if hist.shape[0] - iwork[I_HIST_N] < _history_room_needed(h, m, opts):
            work[W_T] = t
            work[W_H] = h
            return R_NEED_HIST
        mode = 1 if opts[O_IMPLICIT_ONLY] != 0.0 else iwork[I_MODE]
        if mode == 0:
            nst = dopri5_step(t, y, h, k, m, ynew, err, ytmp, capped)
            iwork[I_RHS] += nst if nst > 0 else -nst
            order_exp = 0.2
        else:
            nst = rosenbrock_step(t, y, h, k, m, ynew, err, ytmp, jac, dfdt, wmat, capped)
            iwork[I_RHS] += 2 if nst > 0 else -nst
            iwork[I_JAC] += 1
            order_exp = 1.0 / 3.0
        en, ok = step_error(nst, err, y, ynew, rtol, atol)
        switch = CAP_STAY
        if ok and law_cap:
            switch, theta, f_end = _cap_event(t, y, k[0, 2], t_next if last else t + h, ynew,
                                              k[6, 2], capped, m, eta)
            if switch == CAP_RETRY:
                # the step crossed the switch: retried shorter (not an error rejection, so it
                # does not count towards the fallback) or, where the crossing lies within
                # H_MIN_EXPLICIT τ of the step's start, switched there. A second overshoot
                # from the same start refines by the secant through the two (the end value
                # is smooth in h beyond the crossing; the quadratic's error is not)
                if retry_h > h and retry_f > f_end > 0.0:
                    h_secant = h - f_end * (h - retry_h) / (f_end - retry_f)
                    if 0.0 < h_secant < h:
                        theta = h_secant / h
                if retry_h == 0.0:
                    retry_h0 = h
                retry_h = h
                retry_f = f_end
                iwork[I_REJECTED] += 1
                iwork[I_CAP_RETRIES] += 1
                if h * theta >= H_MIN_EXPLICIT * scale_t:
                    h *= theta
                    continue
                iwork[I_CAP_SWITCHES] += 1
                iwork[I_CAPPED] = 1 - capped
                iwork[I_RHS] += 1
                if not rhs(t, y, m, k[0], iwork[I_CAPPED]):
                    work[W_T] = t
                    work[W_H] = h
                    work[W_TDET] = t
                    return R_DETACHED
                continue
        if not ok and capped == 1 and _fold_time(t, y, m) < VANISH_TIME * scale_t:
            # on the cap the contact vanishes at once at the fold (G_ã → 0): within a
            # millionth of τ of it, the step collapse is the abrupt detachment
            iwork[I_REJECTED] += 1
            work[W_T] = t
            work[W_H] = h
            work[W_TDET] = t
            return R_DETACHED
        retry_h = 0.0
        if not ok:
            retry_h0 = 0.0
            iwork[I_REJECTED] += 1
            iwork[I_NREJ_ROW] += 1
            h *= step_factor(en, order_exp, False, True)
            # ã → 0 in finite time: when the contact would vanish at the present rate within
            # a millionth of τ, the step collapse is the detachment itself
            if k[0, 2] < 0.0 and y[2] < -k[0, 2] * VANISH_TIME * scale_t:
                work[W_T] = t
                work[W_H] = h
                work[W_TDET] = t
                return R_DETACHED
            if mode == 0 and (iwork[I_NREJ_ROW] > MAX_REJECTS or h < H_MIN_EXPLICIT * scale_t):
                iwork[I_MODE] = 1
                iwork[I_FALLBACKS] += 1
                work[W_ROS_UNTIL] = t + ROSENBROCK_SPAN * scale_t
                iwork[I_NREJ_ROW] = 0
                h = max(h, H_MIN_EXPLICIT * scale_t)
            elif mode == 1 and h < H_MIN_IMPLICIT * scale_t:
                work[W_T] = t
                work[W_H] = h
                if m[M_LAW] != 0.0 and k[0, 2] < 0.0 and _beyond_fold(t, y, m):
                    # a law with a pole (truncated, bounded): the opening crack runs away at
                    # the pole beyond the fold of the capped JKR curve, where a smaller
                    # contact needs a larger G: the abrupt detachment (docs/models.md)
                    work[W_TDET] = t
                    return R_DETACHED
                return R_FAILURE
            continue
        # accepted
        t0 = t
        f0 = k[0, 3]
        t1 = t_next if last else t + h
        _record_moving_average(t1, ynew, k[6, 3], ynew[2], k[6, 2], m, opts, work, iwork, ring)
        if int(opts[O_HIST_MODE]) != HIST_NONE:
            _record_history(t0, y, f0, t1, ynew, k[6, 3], m, opts, work, iwork, hist)
        for i in range(5):
            y[i] = ynew[i]
            k[0, i] = k[6, i]
        t = t1
        steps += 1
        iwork[I_STEPS] += 1
        written = iwork[I_STEP_N] % steps_record.shape[0]
        steps_record[written, 0] = t0
        steps_record[written, 1] = t1 - t0
        steps_record[written, 2] = en
        iwork[I_STEP_N] += 1
        if switch == CAP_SWITCH:
            # the other mode's vector field at the step end (entering the cap, ã' jumps)
            iwork[I_CAPPED] = 1 - capped
            iwork[I_CAP_SWITCHES] += 1
            iwork[I_RHS] += 1
            if not rhs(t, y, m, k[0], iwork[I_CAPPED]):
                switch = CAP_FOLD
        if switch == CAP_FOLD or (iwork[I_CAPPED] == 1
                                  and _fold_time(t, y, m) < VANISH_TIME * scale_t):
            # the cap reached beyond the fold, or the fold within a millionth of τ: the
            # contact vanishes at once (the abrupt detachment)
            work[W_T] = t
            work[W_H] = h
            work[W_TDET] = t
            return R_DETACHED
        after_reject = iwork[I_NREJ_ROW] > 0
        iwork[I_NREJ_ROW] = 0
        if mode == 1:
            iwork[I_STIFF] += 1
        work[W_HLAST] = h
        h_new = h * step_factor(en, order_exp, True, after_reject)
        if mode == 1 and t >= work[W_ROS_UNTIL]:
            iwork[I_MODE] = 0
        if not last:
            h = h_new
        else:
            h = max(h_new, h)
        if retry_h0 > 0.0:
            # a step shortened to a switch: on from there at the step size chosen before
            h = max(h, retry_h0)
            retry_h0 = 0.0
        if y[2] <= A_DETACH:
            work[W_T] = t
            work[W_H] = h
            work[W_TDET] = t
            return R_DETACHED
        if work[W_TSTRENGTH] == work[W_TSTRENGTH]:
            work[W_T] = t
            work[W_H] = h
            return R_STRENGTH
        if last and t >= m[M_TEND]:
            work[W_T] = t
            work[W_H] = h
            return R_TIME_LIMIT
        if last and t >= work[W_TSTOP]:
            work[W_T] = t
            work[W_H] = h
            return R_REACHED
    work[W_T] = t
    work[W_H] = h
    return R_CHUNK


# ---- one period with its sensitivity, for the cycle-skipping method -------------------------
@njit(cache=True)
def variational_error_norm(err, y0, y1, rtol):
    """RMS of the error of the sensitivity entries y[5:14] (the 3×3 matrix S = ∂y/∂y(t0)),
    scaled by rtol·max(|S0|, |S1|, 1): S starts as the identity, so its entries are weighed
    against 1 or their own size, whichever is larger."""
    acc = 0.0
    for i in range(5, 14):
        sc = rtol * max(abs(y0[i]), abs(y1[i]), 1.0)
        e = err[i] / sc
        acc += e * e
    return math.sqrt(acc / 9.0)


P_STEPS, P_REJECTED, P_RHS, P_H, P_NREC = range(5)
# crack speeds of the last call (see _period_speeds): its time at opening speeds above
# opts[O_SPEED_HI] and its max opening and closing speeds over step ends
P_TBEYOND, P_VOPEN, P_VCLOSE = range(5, 8)
P_SIZE = 8
# one_period return codes
OP_OK, OP_LEFT_DOMAIN, OP_COLLAPSE, OP_DETACHED = range(4)


@njit(cache=True)
def _period_speeds(stats, h, da0, da1, hi):
    """Fold an accepted step of :func:`one_period` (ã' = da0 → da1 over h) into the call's
    crack speeds, as :func:`_record_speeds` does for the brute-force kernel (node values)."""
    stats[P_VOPEN] = max(stats[P_VOPEN], -da1)
    stats[P_VCLOSE] = max(stats[P_VCLOSE], da1)
    s0 = -da0
    s1 = -da1
    if s0 > hi and s1 > hi:
        stats[P_TBEYOND] += h
    elif s0 > hi or s1 > hi:
        stats[P_TBEYOND] += h * (max(s0, s1) - hi) / abs(s1 - s0)


@njit(cache=True)
def _at_cap(t, y, m, eta):
    """True where the truncated law's cap is reached, G ≥ G_C (1 − η) (law 1 only): the
    period map (:func:`one_period`) has no capped mode and hands such a period over."""
    if m[M_LAW] != 1.0:
        return False
    return contact(y[2], y[0] + drive(t, m)[0], m)[1] >= m[M_MAX_TOUGH] * (1.0 - eta)


@njit(cache=True)
def one_period(y, t0, t1, m, opts, stats, steps, replay):
    """Integrate y = (x̃, x̃', ã, ∫F̃_k, ∫ã, S) from t0 to t1 with Dormand–Prince 5(4).

    With ``replay`` False the step sizes are chosen by error control and recorded in
    ``steps`` (their number in ``stats[P_NREC]``; recording stops when the buffer is full and
    replay is then refused); the previous call's recorded steps are tried first, one by one,
    until one fails its error test (the orbit drifts slowly from call to call, so its steps
    fit: on the rig point the period maps' rejected steps fell from 1024 to 237, their
    right-hand sides by 15 %). With ``replay`` True the recorded steps are taken again without
    error control: the map y(t0) → y(t1) is then a fixed Runge–Kutta map, smooth in y(t0), so
    a Newton iteration on it converges below the ~rtol noise of the adaptive map.

    S (9 entries, row-major) carries the variational equations, so that with S(t0) = I it ends
    as the monodromy matrix ∂y(t1)/∂y(t0) of the physical states, consistent with the step
    sequence taken. ``stats[P_TBEYOND]``, ``stats[P_VOPEN]``, ``stats[P_VCLOSE]`` receive the
    call's crack speeds (:func:`_period_speeds`). Error control covers the three physical
    states and S (each entry against
    rtol · max(|S|, 1)), not the two quadratures. Steps land on t̃_u
    when it lies inside (t0, t1). ``stats`` holds step counters and, in ``stats[P_H]``, the
    step size to start with (updated for the next call).

    Returns OP_OK, OP_DETACHED (ã fell below A_DETACH or is vanishing), or OP_COLLAPSE (the
    explicit step size collapsed, or a step end reached the truncated law's cap,
    :func:`_at_cap`: the caller hands over to the brute-force kernel, which has the implicit
    fallback and the capped mode).
    """
    n = y.shape[0]
    k = np.empty((7, n))
    ynew = np.empty(n)
    err = np.empty(n)
    ytmp = np.empty(n)
    rtol = opts[O_RTOL]
    atol = opts[O_ATOL]
    period = t1 - t0
    scale_t = threshold_time_scale(period)
    t = t0
    h = min(stats[P_H], period)
    cap_eta = CAP_EVENT_TOL * rtol
    if _at_cap(t, y, m, cap_eta):
        return OP_COLLAPSE
    if not rhs(t, y, m, k[0]):
        return OP_LEFT_DOMAIN
    stats[P_RHS] += 1
    stats[P_TBEYOND] = 0.0
    stats[P_VOPEN] = max(-k[0, 2], 0.0)
    stats[P_VCLOSE] = max(k[0, 2], 0.0)
    if replay:
        nrec = int(stats[P_NREC])
        if nrec <= 0 or nrec > steps.shape[0]:
            return OP_COLLAPSE
        for j in range(nrec):
            h = steps[j]
            nst = dopri5_step(t, y, h, k, m, ynew, err, ytmp)
            stats[P_RHS] += nst if nst > 0 else -nst
            if nst < 0:
                return OP_LEFT_DOMAIN
            t = t1 if j == nrec - 1 else t + h
            _period_speeds(stats, h, k[0, 2], k[6, 2], opts[O_SPEED_HI])
            for i in range(n):
                y[i] = ynew[i]
                k[0, i] = k[6, i]
            stats[P_STEPS] += 1
            if _at_cap(t, y, m, cap_eta):
                return OP_COLLAPSE
        if y[2] <= A_DETACH:
            return OP_DETACHED
        return OP_OK
    nrec = 0
    rejects_in_row = 0
    # the previous call's recorded steps, proposed one by one until a step fails its error
    # test (the orbit a period map is called at drifts slowly: its step sequence fits the
    # next call's, whose first steps are then not rejected); from there on error control alone
    proposals = int(stats[P_NREC]) if 0 < stats[P_NREC] <= steps.shape[0] else 0
    if proposals > 0:
        h = steps[0]
    while t < t1:
        t_next = t1
        if t < m[M_TU] < t1:
            t_next = m[M_TU]
        last = False
        if t + h >= t_next - 1e-12 * max(1.0, abs(t_next)):
            h = t_next - t
            last = True
        nst = dopri5_step(t, y, h, k, m, ynew, err, ytmp)
        stats[P_RHS] += nst if nst > 0 else -nst
        en, ok = step_error(nst, err, y, ynew, rtol, atol)
        if ok and n == VARIATIONAL_SIZE:
            # the monodromy matrix is part of the result: its error is controlled too (at
            # steps on the stability limit of the stiff closing phase the state stays
            # accurate while S does not)
            en = max(en, variational_error_norm(err, y, ynew, rtol))
            ok = en <= 1.0 and math.isfinite(en)
        if not ok:
            stats[P_REJECTED] += 1
            rejects_in_row += 1
            proposals = 0
            h *= step_factor(en, 0.2, False, True)
            if k[0, 2] < 0.0 and y[2] < -k[0, 2] * VANISH_TIME * scale_t:
                return OP_DETACHED
            if rejects_in_row > MAX_REJECTS or h < H_MIN_EXPLICIT * scale_t:
                return OP_COLLAPSE
            continue
        t = t_next if last else t + h
        _period_speeds(stats, h, k[0, 2], k[6, 2], opts[O_SPEED_HI])
        for i in range(n):
            y[i] = ynew[i]
            k[0, i] = k[6, i]
        stats[P_STEPS] += 1
        if _at_cap(t, y, m, cap_eta):
            return OP_COLLAPSE
        if nrec < steps.shape[0]:
            steps[nrec] = h
        nrec += 1
        h_new = h * step_factor(en, 0.2, True, rejects_in_row > 0)
        rejects_in_row = 0
        h = h_new if not last else max(h, h_new)
        if nrec < proposals:
            h = steps[nrec]
        if y[2] <= A_DETACH:
            return OP_DETACHED
    stats[P_H] = h
    stats[P_NREC] = nrec if nrec <= steps.shape[0] else -1
    return OP_OK


# ---- the cycle-skipping method's corrector, compiled -----------------------------------------
#: Layout of the ``norm`` argument of :func:`corrector_newton`: the scaled norm of
#: :class:`vibrosweep.solvers.periodic.StateNorm` (its rtol, atol, X̃_b, f̃).
N_RTOL, N_ATOL, N_AMPLITUDE, N_FREQUENCY = range(4)
#: Return codes of :func:`corrector_newton`.
CN_CONVERGED, CN_MAP_FAILED, CN_SINGULAR, CN_NOT_CONVERGED = range(4)


@njit(cache=True)
def state_norm(vec, ref, norm):
    """:class:`vibrosweep.solvers.periodic.StateNorm` of ``vec`` relative to ``ref`` (same
    operations in the same order): sqrt(mean((v_i/s_i)²)), s = atol + rtol (S, f̃ S, |ã_ref|),
    S = max(|x̃_ref|, |x̃'_ref|/f̃, X̃_b)."""
    rtol = norm[N_RTOL]
    atol = norm[N_ATOL]
    f = norm[N_FREQUENCY]
    size = max(max(abs(ref[0]), abs(ref[1]) / f), norm[N_AMPLITUDE])
    q0 = vec[0] / (atol + rtol * size)
    q1 = vec[1] / (atol + rtol * (size * f))
    q2 = vec[2] / (atol + rtol * abs(ref[2]))
    return math.sqrt((q0 * q0 + q1 * q1 + q2 * q2) / 3.0)


@njit(cache=True)
def _period_map(z, y, t0, t1, m, opts, stats, steps, replay):
    """One period from the physical state z with the sensitivity starting as the identity
    (:class:`vibrosweep.solvers.periodic.PeriodMap`): :func:`one_period` on y."""
    for i in range(3):
        y[i] = z[i]
    y[3] = 0.0
    y[4] = 0.0
    for i in range(9):
        y[5 + i] = 1.0 if i % 4 == 0 else 0.0
    return one_period(y, t0, t1, m, opts, stats, steps, replay)


@njit(cache=True)
def corrector_newton(z, known, weight, t0, t1, m, opts, stats, steps, y, mono, norm,
                     iterations, first_update_bound, updates):
    """Newton's method for the cycle-skipping corrector Φ(Z) = known + weight · Z
    (:meth:`vibrosweep.solvers.envelope._EnvelopeRun.corrector`), Φ the period map over
    [t0, t1] (:func:`one_period` with the sensitivity): Z ← Z + dZ with
    (M − weight I) dZ = −(Φ(Z) − known − weight Z), M the monodromy matrix at Z, until
    ‖dZ‖ < 0.05 in :func:`state_norm`, or after the first update already when
    ‖dZ‖ ≤ ``first_update_bound`` (the caller's bound from the iteration's observed
    quadratic convergence: the next update would be below 0.05; 0 never). The first
    evaluation chooses the inner steps, the others replay them (a replay that fails chooses
    afresh, as PeriodMap does). ``updates`` (``iterations``) receives ‖dZ‖ of each update.

    z (3) is updated in place; y (VARIATIONAL_SIZE) is scratch; mono (3×3) receives M at the
    last evaluation. Returns (code, ā, F̄_k, evaluations): code :data:`CN_CONVERGED` (then ā,
    F̄_k are the period averages at that evaluation, as M), :data:`CN_MAP_FAILED`,
    :data:`CN_SINGULAR` or :data:`CN_NOT_CONVERGED`."""
    period = t1 - t0
    mat = np.empty((3, 3))
    res = np.empty(3)
    dz = np.empty(3)
    evaluations = 0
    for it in range(iterations):
        replay = it > 0
        code = _period_map(z, y, t0, t1, m, opts, stats, steps, replay)
        evaluations += 1
        if replay and code != OP_OK:
            code = _period_map(z, y, t0, t1, m, opts, stats, steps, False)
            evaluations += 1
        if code != OP_OK:
            return CN_MAP_FAILED, math.nan, math.nan, evaluations
        for i in range(3):
            res[i] = -(y[i] - (known[i] + weight * z[i]))
            for j in range(3):
                mono[i, j] = y[5 + 3 * i + j]
                mat[i, j] = mono[i, j] - weight if i == j else mono[i, j]
        if not solve3(mat, res, dz):
            return CN_SINGULAR, math.nan, math.nan, evaluations
        for i in range(3):
            z[i] += dz[i]
        size = state_norm(dz, z, norm)
        updates[it] = size
        if size < 0.05 or (it == 0 and size <= first_update_bound):
            return CN_CONVERGED, y[4] / period, y[3] / period, evaluations
    return CN_NOT_CONVERGED, math.nan, math.nan, evaluations


@njit(cache=True)
def macro_corrector(pred, count, n_a, y_a, n_b, y_b, n_new, divisor, t0, t1, m, opts, stats,
                    steps, y, mono, norm, iterations, first_update_bound, updates, z, local):
    """One macro-step's corrector and its error, compiled
    (:meth:`vibrosweep.solvers.envelope._EnvelopeRun.corrector`): the polynomial P through the
    ``count`` (1 or 2) past nodes (n_a, y_a), (n_b, y_b) and (n_new, Z), its Lagrange weights
    at n_new + 1 (the products of :func:`vibrosweep.solvers.envelope._lagrange_weights`, in
    its order); Newton for Φ(Z) = P(n_new + 1) from the predictor ``pred``
    (:func:`corrector_newton`, Z in ``z``); then the local error estimate
    (Z − pred)/``divisor`` into ``local``, its :func:`state_norm` and the
    :func:`multipliers` of the monodromy matrix (in ``mono``).

    Returns (code, ā, F̄_k, evaluations, error, largest |μ|, ringing |μ|, largest real μ),
    the last four NaN unless code is :data:`CN_CONVERGED`."""
    known = np.empty(3)
    x = n_new + 1.0
    if count == 1:
        w_a = 1.0 * ((x - n_new) / (n_a - n_new))
        w_new = 1.0 * ((x - n_a) / (n_new - n_a))
        for i in range(3):
            known[i] = w_a * y_a[i]
    else:
        w_a = 1.0 * ((x - n_b) / (n_a - n_b)) * ((x - n_new) / (n_a - n_new))
        w_b = 1.0 * ((x - n_a) / (n_b - n_a)) * ((x - n_new) / (n_b - n_new))
        w_new = 1.0 * ((x - n_a) / (n_new - n_a)) * ((x - n_b) / (n_new - n_b))
        for i in range(3):
            known[i] = w_a * y_a[i] + w_b * y_b[i]
    for i in range(3):
        z[i] = pred[i]
    code, abar, fbar, evaluations = corrector_newton(
        z, known, w_new, t0, t1, m, opts, stats, steps, y, mono, norm, iterations,
        first_update_bound, updates)
    if code != CN_CONVERGED:
        return code, abar, fbar, evaluations, math.nan, math.nan, math.nan, math.nan
    diff = np.empty(3)
    for i in range(3):
        diff[i] = z[i] - pred[i]
        local[i] = diff[i] / divisor
    error = state_norm(diff, z, norm) / divisor
    top, ring, real = multipliers(mono)
    return code, abar, fbar, evaluations, error, top, ring, real


@njit(cache=True)
def propagate_error(mono, power, error, local, out):
    """out = mono^power · error + local (3×3 mono, power ≥ 0, by repeated squaring): a node's
    estimated state error carried over a macro-step of ``power`` periods, plus the step's own
    local error estimate."""
    base = mono.copy()
    acc = np.eye(3)
    tmp = np.empty((3, 3))
    p = power
    while p > 0:
        if p & 1:
            for i in range(3):
                for j in range(3):
                    tmp[i, j] = (acc[i, 0] * base[0, j] + acc[i, 1] * base[1, j]
                                 + acc[i, 2] * base[2, j])
            acc[:, :] = tmp
        p >>= 1
        if p:
            for i in range(3):
                for j in range(3):
                    tmp[i, j] = (base[i, 0] * base[0, j] + base[i, 1] * base[1, j]
                                 + base[i, 2] * base[2, j])
            base[:, :] = tmp
    for i in range(3):
        out[i] = acc[i, 0] * error[0] + acc[i, 1] * error[1] + acc[i, 2] * error[2] + local[i]


# ---- the Floquet multipliers of a monodromy matrix ------------------------------------------
@njit(cache=True)
def _cubic_newton(t, m, d, x):
    """One Newton step on p(λ) = λ³ − t λ² + m λ − d from the real or complex x, kept only
    where it lowers |p| (a root found by deflation is polished on the cubic itself)."""
    p = ((x - t) * x + m) * x - d
    dp = (3.0 * x - 2.0 * t) * x + m
    if dp == 0.0:
        return x
    x1 = x - p / dp
    p1 = ((x1 - t) * x1 + m) * x1 - d
    return x1 if abs(p1) < abs(p) else x


@njit(cache=True)
def eigenvalues3(mat, re, im):
    """The eigenvalues of the real 3×3 ``mat`` into (re, im), the roots of the characteristic
    polynomial λ³ − t λ² + m λ − d (t the trace, m the sum of the principal 2×2 minors, d the
    determinant) of the matrix scaled to its largest entry and shifted by the mean of its
    eigenvalues (t/3 before the shift): one real root by safeguarded
    Newton (bisection where Newton leaves the bracket [−b, b], b = 1 + max(|t|, |m|, |d|)
    Cauchy's bound), the quadratic left by deflation, each root then polished by Newton on
    the cubic. Returns False when the matrix is not finite.

    Why not LAPACK: numba's ``np.linalg.eigvals`` loads scipy's LAPACK bindings (0.2 s per
    worker process at import, more than a rig point's whole solve), and numpy's call costs
    9 µs of Python per 3×3 matrix, once per macro-step. Against ``numpy.linalg.eigvals``
    (tests/unit/test_multipliers.py): within 1e-12 of the largest entry where the
    eigenvalues are 1e-2 of it apart (7e-15 on the rig grid's monodromy matrices), within
    the ~sqrt(eps) both are limited to at a double root."""
    scale = 0.0
    for i in range(3):
        for j in range(3):
            if not math.isfinite(mat[i, j]):
                return False
            scale = max(scale, abs(mat[i, j]))
    if scale == 0.0:
        for i in range(3):
            re[i] = 0.0
            im[i] = 0.0
        return True
    # B = mat/scale − s I with s the mean of the eigenvalues (a third of the trace): the roots
    # of a cluster are then small, and the coefficients below are computed from small entries
    shift = (mat[0, 0] + mat[1, 1] + mat[2, 2]) / (3.0 * scale)
    b00, b01, b02 = mat[0, 0] / scale - shift, mat[0, 1] / scale, mat[0, 2] / scale
    b10, b11, b12 = mat[1, 0] / scale, mat[1, 1] / scale - shift, mat[1, 2] / scale
    b20, b21, b22 = mat[2, 0] / scale, mat[2, 1] / scale, mat[2, 2] / scale - shift
    t = b00 + b11 + b22
    m = (b00 * b11 - b01 * b10) + (b00 * b22 - b02 * b20) + (b11 * b22 - b12 * b21)
    d = (b00 * (b11 * b22 - b12 * b21) - b01 * (b10 * b22 - b12 * b20)
         + b02 * (b10 * b21 - b11 * b20))
    # one real root: p(−bound) < 0 < p(bound)
    bound = 1.0 + max(abs(t), max(abs(m), abs(d)))
    lo, hi = -bound, bound
    x = 0.0
    for _ in range(200):
        p = ((x - t) * x + m) * x - d
        if p == 0.0:
            break
        if p < 0.0:
            lo = x
        else:
            hi = x
        dp = (3.0 * x - 2.0 * t) * x + m
        step_ok = dp != 0.0
        if step_ok:
            x1 = x - p / dp
            step_ok = lo < x1 < hi
        if not step_ok:
            x1 = 0.5 * (lo + hi)
        if abs(x1 - x) <= 4e-16 * max(abs(x1), 1e-300) or hi - lo <= 4e-16 * max(abs(x), 1e-300):
            x = x1
            break
        x = x1
    r = x
    # deflation: λ³ − t λ² + m λ − d = (λ − r)(λ² + p λ + q)
    pq = r - t
    q = m + r * pq
    half = -0.5 * pq
    disc = half * half - q
    if disc >= 0.0:
        root = math.sqrt(disc)
        r1 = half + root if half >= 0.0 else half - root  # the larger in magnitude
        r2 = q / r1 if r1 != 0.0 else 0.0
        r1 = _cubic_newton(t, m, d, _cubic_newton(t, m, d, r1))
        r2 = _cubic_newton(t, m, d, _cubic_newton(t, m, d, r2))
        re[1], im[1] = (r1 + shift) * scale, 0.0
        re[2], im[2] = (r2 + shift) * scale, 0.0
    else:
        z = complex(half, math.sqrt(-disc))
        z = _cubic_newton(t, m, d, _cubic_newton(t, m, d, z))
        re[1], im[1] = (z.real + shift) * scale, abs(z.imag) * scale
        re[2], im[2] = (z.real + shift) * scale, -abs(z.imag) * scale
    re[0], im[0] = (r + shift) * scale, 0.0
    return True


@njit(cache=True)
def multipliers(mono):
    """(largest |μ|, largest |μ| of the ringing multipliers — complex, |Im μ| ≥ 1e-9, or
    negative — or 0 without any, largest real μ or −1 without any) of the 3×3 monodromy
    matrix (:func:`eigenvalues3`); NaN (three) when it is not finite."""
    re = np.empty(3)
    im = np.empty(3)
    if not eigenvalues3(mono, re, im):
        return math.nan, math.nan, math.nan
    top, ring, real = 0.0, 0.0, -1.0
    seen_real = False
    for i in range(3):
        size = math.hypot(re[i], im[i])
        top = max(top, size)
        if abs(im[i]) >= 1e-9 or re[i] < 0.0:
            ring = max(ring, size)
        if abs(im[i]) < 1e-9:
            real = re[i] if not seen_real else max(real, re[i])
            seen_real = True
    return top, ring, real
