"""The compiled kernel against its plain-Python counterparts: the right-hand side against
physics.full_model_rhs, the Jacobian against finite differences, the integrator against scipy's
DOP853 at tight tolerance and against itself run as plain Python (NUMBA_DISABLE_JIT=1)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from vibrosweep import kernel as K
from vibrosweep import physics as ph
from vibrosweep.parameters import DimensionlessParameters, Protocol, Vibration
from vibrosweep.solvers import HistoryOptions, SolverOptions, solve
from vibrosweep.solvers.dopri5 import model_array

STUDY = DimensionlessParameters(k=0.0774, zeta=0.0317, v0=9.168e-4, alpha=0.531,
                                preload=-6.547, rate=-1.0)
PROTOCOL = Protocol(vibration_on=1.0, unloading_start=3.0)
VIB = Vibration(8.0, 16.62)


def _model():
    init = ph.initial_state(STUDY)
    return model_array(STUDY, PROTOCOL, VIB, init.spring_top), init


@settings(max_examples=200)
@given(t=st.floats(0.0, 10.0), x=st.floats(-5, 20), v=st.floats(-50, 50),
       a=st.floats(0.01, 10.0), gap=st.floats(1e-6, 30.0))
def test_rhs_matches_the_plain_python_model(t, x, v, a, gap):
    m, init = _model()
    delta = x + float(ph.base_position(t, VIB, PROTOCOL))
    a = np.sqrt(delta + gap) if delta + gap > 0 else a  # a state in the domain a² − δ > 0
    if not (a * a - delta > 0):
        return
    y = np.array([x, v, a, 0.0, 0.0])
    out = np.empty(5)
    ok = K.rhs(t, y, m, out)
    ref = ph.full_model_rhs(t, y[:3], STUDY, VIB, PROTOCOL, init.spring_top)
    if not np.all(np.isfinite(ref)):
        assert not ok
        return
    assert ok
    np.testing.assert_allclose(out[:3], ref, rtol=1e-12, atol=1e-300)
    xk = float(ph.spring_top_position(t, init.spring_top, STUDY, PROTOCOL))
    assert out[3] == pytest.approx(float(ph.spring_reaction(x, xk, STUDY.k)), rel=1e-12, abs=1e-12)
    assert out[4] == a


@pytest.mark.parametrize("a,delta", [(1.0, 1.0), (1.0, 2.0), (0.0, -1.0), (-0.5, -1.0)])
def test_rhs_refuses_states_outside_the_physical_domain(a, delta):
    # a² − δ ≤ 0 would make G positive again (a flipped closing crack); a ≤ 0 has no contact
    m, _ = _model()
    y = np.array([delta, 0.0, a, 0.0, 0.0])  # t = 0 < t_on: no base motion, δ = x
    assert not K.rhs(0.0, y, m, np.empty(5))


@pytest.mark.parametrize("a,gap", [(3.0, 0.5), (2.0, 3.0), (4.0, 0.05), (5.0, 8.0)])
def test_jacobian_matches_central_differences(a, gap,
                                             assert_jacobian_matches_central_differences):
    m, _ = _model()
    t = 2.0 + 0.013  # vibrating, before unloading
    xb, _, _, _ = K.drive(t, m)
    y = np.array([a * a - gap - xb, 0.3, a, 0.0, 0.0])
    assert_jacobian_matches_central_differences(t, y, m)


def test_hermite_interpolation_is_exact_for_cubics():
    p = np.poly1d([0.7, -2.0, 0.3, 5.0])
    d = p.deriv()
    for t in (0.1, 0.5, 1.3):
        assert K.hermite(0.0, 1.5, p(0.0), p(1.5), d(0.0), d(1.5), t) == pytest.approx(p(t), rel=1e-13)


def test_solve3_solves_a_pivoting_system():
    mat = np.array([[1e-12, 2.0, 1.0], [3.0, -1.0, 0.5], [0.2, 0.4, -2.0]])
    b = np.array([1.0, 2.0, 3.0])
    out = np.empty(3)
    assert K.solve3(mat.copy(), b, out)
    np.testing.assert_allclose(mat @ out, b, rtol=1e-13)
    assert not K.solve3(np.zeros((3, 3)), b, out)


# ---- the integrator --------------------------------------------------------------------------
SHORT = Protocol(vibration_on=1.0, unloading_start=3.0, t_end=5.0)  # ends with time_limit


def _final_state(result):
    h = result.history
    return np.array([h["position"][-1], h["velocity"][-1], h["radius"][-1]]), h["time"][-1]


def test_dopri5_agrees_with_scipy_dop853_at_tight_tolerance():
    """Through vibration onset and the unloading kink: both solutions at rtol 1e-11."""
    res = solve(STUDY, SHORT, VIB, SolverOptions(method="dopri5", rtol=1e-11, atol=1e-14),
                HistoryOptions("raw", raw_stride=1, raw_max_samples=10 ** 6))
    y_ours, t_final = _final_state(res)
    assert t_final == SHORT.t_end and res.status.label == "time_limit"
    init = ph.initial_state(STUDY)
    y = init.y
    for t0, t1 in ((SHORT.vibration_on, SHORT.unloading_start),
                   (SHORT.unloading_start, SHORT.t_end)):
        sol = solve_ivp(ph.full_model_rhs, (t0, t1), y, method="DOP853", rtol=1e-12, atol=1e-15,
                        args=(STUDY, VIB, SHORT, init.spring_top))
        assert sol.success
        y = sol.y[:, -1]
    np.testing.assert_allclose(y_ours, y, rtol=2e-8)


def test_rosenbrock_converges_to_the_same_solution_at_second_order():
    ref = solve(STUDY, SHORT, VIB, SolverOptions(method="dopri5", rtol=1e-11, atol=1e-14),
                HistoryOptions("raw", raw_stride=1, raw_max_samples=10 ** 6))
    y_ref, _ = _final_state(ref)
    errors = []
    for rtol in (1e-5, 1e-7):
        res = solve(STUDY, SHORT, VIB, SolverOptions(method="rosenbrock", rtol=rtol, atol=rtol * 1e-3),
                    HistoryOptions("raw", raw_stride=1, raw_max_samples=10 ** 6))
        assert res.n_stiff_steps == res.n_steps
        y, _ = _final_state(res)
        errors.append(np.max(np.abs(y - y_ref) / np.abs(y_ref)))
    # tolerance-proportional: 100x tighter rtol, error at least 10x smaller, and small
    assert errors[1] < errors[0] / 10 and errors[1] < 1e-4


TWIN_SCRIPT = r"""
import json, sys
from vibrosweep.parameters import DimensionlessParameters, Protocol, Vibration
from vibrosweep.solvers import SolverOptions, HistoryOptions, solve
p = DimensionlessParameters(k=0.0774, zeta=0.0317, v0=9.168e-4, alpha=0.531, preload=-6.547, rate=-1.0)
out = {}
for method in ("dopri5", "rosenbrock"):
    r = solve(p, Protocol(1.0, 2.0, t_end=2.6), Vibration(8.0, 16.62),
              SolverOptions(method=method, rtol=1e-6, atol=1e-9), HistoryOptions("averaged"))
    out[method] = dict(steps=r.n_steps, rejected=r.n_rejected, peak=r.peak_mean_force,
                       abar=r.abar_before_unload, t=r.t_final,
                       hist=[list(map(float, v)) for v in r.history.values()])
# a detachment within the first period after onset (the window completed by the rest state)
first = DimensionlessParameters(k=1.0, zeta=0.0317, v0=9.168e-4, alpha=0.531, preload=-6.547,
                                rate=-3.0)
for method in ("dopri5", "envelope"):
    r = solve(first, Protocol(0.0, 0.5), Vibration(0.5, 0.3),
              SolverOptions(method=method, rtol=1e-6, atol=1e-9, error_estimate=False),
              HistoryOptions("averaged"))
    out["first period " + method] = dict(
        steps=r.n_steps, rejected=r.n_rejected, peak=r.peak_mean_force, pull_off=r.pull_off,
        abar=r.abar_before_unload, t=r.t_final, hist=[list(map(float, v)) for v in r.history.values()])
print(json.dumps(out))
"""


def test_compiled_kernel_matches_its_plain_python_twin(run_twin):
    compiled = run_twin(TWIN_SCRIPT, False)
    python = run_twin(TWIN_SCRIPT, True)
    vibration = Vibration(0.5, 0.3)
    ref = window_reference(FIRST_PERIOD, FIRST_PROTOCOL, vibration, vibration.period)
    for method in ("first period dopri5", "first period envelope"):
        for run in (compiled, python):
            assert run[method]["pull_off"] == pytest.approx(ref["pull_off"], rel=WINDOW_RTOL)
    for method in ("dopri5", "rosenbrock", "first period dopri5", "first period envelope"):
        c, p = compiled[method], python[method]
        assert c["steps"] == p["steps"] and c["rejected"] == p["rejected"]
        assert c["peak"] == pytest.approx(p["peak"], rel=1e-12)
        assert c["abar"] == pytest.approx(p["abar"], rel=1e-12)
        for hc, hp in zip(c["hist"], p["hist"]):
            np.testing.assert_allclose(hc, hp, rtol=1e-12)


# ---- the moving average within the first period after onset --------------------------------
# The one-period window of the pull-off reaches back before vibration onset, where the sphere
# sits at rest at the preload (the relaxed start): M(t) = (1/T) ∫_{t−T}^{t} F_k dt with
# F_k = F_c0 and a = a0 for t < t_on. The references below compute that from scipy's DOP853
# (rtol 1e-12) with ∫F_k and ∫a as extra states, on a dense grid, independently of the kernel.
FIRST_PERIOD = DimensionlessParameters(k=1.0, zeta=0.0317, v0=9.168e-4, alpha=0.531,
                                       preload=-6.547, rate=-3.0)  # detaches ~15.7 after onset
FIRST_PROTOCOL = Protocol(vibration_on=0.0, unloading_start=0.5)


def window_reference(params, protocol, vibration, period):
    """Max over the run of the ``period``-window average of F_k (rest before onset), with its
    time, the detachment time (ã = 1e-3) and the averages of ã and F_k at unloading start."""
    init = ph.initial_state(params)
    f0, a0, t_on = params.preload, init.radius, protocol.vibration_on

    def rhs(t, y):
        xk = float(ph.spring_top_position(t, init.spring_top, params, protocol))
        return np.array([*ph.full_model_rhs(t, y[:3], params, vibration, protocol,
                                            init.spring_top),
                         float(ph.spring_reaction(y[0], xk, params.k)), y[2]])

    def gone(t, y):
        return y[2] - K.A_DETACH
    gone.terminal = True
    y = np.array([*init.y, 0.0, 0.0])
    pieces = []
    for t0, t1, events in ((t_on, protocol.unloading_start, None),
                           (protocol.unloading_start, 1e4, gone)):
        sol = solve_ivp(rhs, (t0, t1), y, method="DOP853", rtol=1e-12, atol=1e-14,
                        dense_output=True, events=events)
        assert sol.status >= 0, sol.message
        pieces.append(sol)
        y = sol.y[:, -1]
    assert pieces[-1].status == 1  # detached

    def integrals(t):
        if t <= t_on:
            return np.array([(t - t_on) * f0, (t - t_on) * a0])
        return next(s for s in pieces if t <= s.t[-1]).sol(t)[3:5]

    def average(t):
        return (integrals(t) - integrals(t - period)) / period

    t_det = pieces[-1].t[-1]
    grid = np.unique(np.concatenate([np.linspace(t_on, t_det, 20001)] + [s.t for s in pieces]))
    forces = np.array([average(t)[0] for t in grid[grid <= t_det]])
    j = int(np.argmax(forces))
    abar_u, fbar_u = average(protocol.unloading_start)[::-1]
    return dict(pull_off=forces[j], t_pull_off=grid[j], t_detach=t_det, abar_u=abar_u,
                fbar_u=fbar_u)


#: The pull-off window ends at detachment, which the kernel finds by A_DETACH or by the vanish
#: rule (ã < |ã'| 1e-6): the two ends differ by ~3e-7 time units, ~1e-7 of the window's
#: integral (measured 0.7-1.6e-7 at rtol 1e-9 and 1e-6). 1e-6 leaves a factor of 6.
WINDOW_RTOL = 1e-6


@pytest.mark.parametrize("method", ["dopri5", "envelope"])
@pytest.mark.parametrize("frequency", [0.1, 0.3])
def test_a_detachment_within_the_first_period_has_the_rest_completed_window_average(
        method, frequency):
    vibration = Vibration(0.5, frequency)
    ref = window_reference(FIRST_PERIOD, FIRST_PROTOCOL, vibration, vibration.period)
    assert ref["t_detach"] < vibration.period  # the scene is what it claims
    res = solve(FIRST_PERIOD, FIRST_PROTOCOL, vibration,
                SolverOptions(method=method, rtol=1e-8, atol=1e-11, error_estimate=False))
    assert res.status.label == "detached" and res.method == method
    assert res.pull_off == pytest.approx(ref["pull_off"], rel=WINDOW_RTOL)
    assert res.t_pull_off == pytest.approx(ref["t_pull_off"], abs=1e-3)
    assert res.t_detach == pytest.approx(ref["t_detach"], rel=1e-6)
    # the averages over the (rest-completed) period before unloading at t = 0.5
    assert res.fbar_before_unload == pytest.approx(ref["fbar_u"], rel=1e-9)
    assert res.abar_before_unload == pytest.approx(ref["abar_u"], rel=1e-9)


@pytest.mark.parametrize("frequency", [0.3, 2.0, 1e-8])
def test_at_vanishing_amplitude_the_pull_off_is_the_window_average_without_vibration(frequency):
    """X_b = 1e-9 against the trajectory without vibration averaged over the same window
    (T = 21 and 1e8 reach back before onset, T = 3.1 does not, at the maximum): the two
    differ by O(X_b)."""
    vibration = Vibration(1e-9, frequency)
    ref = window_reference(FIRST_PERIOD, FIRST_PROTOCOL, Vibration(0.0, frequency),
                           vibration.period)
    res = solve(FIRST_PERIOD, FIRST_PROTOCOL, vibration,
                SolverOptions(method="dopri5", rtol=1e-8, atol=1e-11, error_estimate=False))
    assert res.status.label == "detached"
    f0 = FIRST_PERIOD.preload
    # measured against the rest value: at T = 6e8 the pull-off is F_c0 + ~1e-7
    assert res.pull_off - f0 == pytest.approx(ref["pull_off"] - f0, rel=WINDOW_RTOL * 10)
    assert res.fbar_before_unload == pytest.approx(f0, rel=1e-9)  # a constant signal: F_c0
    assert res.abar_before_unload == pytest.approx(ph.initial_state(FIRST_PERIOD).radius,
                                                   rel=1e-9)


# ---- steps limited by the period before ---------------------------------------------------
def _record(entries):
    steps = np.zeros((K.STEP_RECORD, 3))
    for i, entry in enumerate(entries):
        steps[i] = entry
    iwork = np.zeros(K.IWORK_SIZE, dtype=np.int64)
    iwork[K.I_STEP_N] = len(entries)
    return steps, iwork


def test_the_step_is_limited_by_the_errors_of_the_period_before():
    """A step from t is no longer than each step k a period earlier overlapping [t, t + h]
    (shifted by T) predicts for the error PERIOD_STEP_ERROR, h_k (0.8/e_k)^(1/5), or ends
    where a later such step began; steps a period ago outside the window, and a t − T
    before the record, do not limit it."""
    period = 1.0
    # a period ago: an easy step, then a hard one (error 0.9 at 0.01), then an easy one
    steps, iwork = _record([(0.0, 0.5, 0.1), (0.5, 0.01, 0.9), (0.51, 0.2, 0.01),
                            (0.71, 0.29, 0.5)])
    # from 0.45: to the hard step's start (0.05), not into it
    assert K._step_limit(period + 0.45, 0.2, period, steps, iwork) == pytest.approx(0.05)
    # from its start: the hard step's own prediction
    assert K._step_limit(period + 0.5, 0.2, period, steps, iwork) == pytest.approx(
        0.01 * (K.PERIOD_STEP_ERROR / 0.9) ** 0.2, rel=1e-12)
    # a window ending before the hard step: the easy covering step's own limit only
    steps, iwork = _record([(0.0, 0.5, 0.1), (0.5, 0.01, 0.9)])
    assert K._step_limit(period + 0.1, 0.3, period, steps, iwork) == 0.3
    # a long guess: the easy step's prediction (0.76) would enter the hard one: end at 0.5
    assert K._step_limit(period + 0.1, 5.0, period, steps, iwork) == pytest.approx(0.4)
    steps, iwork = _record([(0.0, 0.5, 0.1), (0.5, 0.5, 0.1)])
    assert K._step_limit(period + 0.1, 5.0, period, steps, iwork) == pytest.approx(
        0.5 * (K.PERIOD_STEP_ERROR / 0.1) ** 0.2, rel=1e-12)
    # t − T before the record's first entry: the controller's step stands
    steps, iwork = _record([(0.3, 0.5, 0.9), (0.8, 0.5, 0.9)])
    assert K._step_limit(period + 0.1, 0.7, period, steps, iwork) == 0.7


def test_the_brute_force_tail_rejects_few_steps():
    """The study scene's whole run by brute force (dopri5): with steps limited by the
    period before, under 3 % of the steps are rejected (the controller alone: 18 %, each
    period on entering the closing phase), at the same accuracy against rtol 1e-11 (within
    2 rtol, measured 3.5e-6 at rtol 1e-6)."""
    from vibrosweep.solvers import solve
    params = DimensionlessParameters(k=0.0774, zeta=0.0317, v0=9.168e-4, alpha=0.531,
                                     preload=-6.547, rate=-1.0)
    protocol, vibration = Protocol(5.0, 20.0), Vibration(8.0, 16.62)
    result = solve(params, protocol, vibration,
                   SolverOptions(method="dopri5", rtol=1e-6, error_estimate=False))
    reference = solve(params, protocol, vibration, SolverOptions(
        method="dopri5", rtol=1e-11, atol=1e-14, error_estimate=False))
    assert result.n_rejected < 0.03 * result.n_steps
    assert abs(result.pull_off - reference.pull_off) < 1e-5 * reference.pull_off
