"""Interface laws ([interface] law) and the strength criterion ([detachment] criterion):
the laws against their closed forms and inversions, the limits that give back the default
law's pull-off, the truncated law's exact cap (its capped mode against the constraint it
holds, its Jacobian against differences, its pull-off against a tight solve and against the
former regularisation's ε → 0 limit), the abrupt detachment, the strength criterion's
crossing, the config keys and the compiled kernel against its plain-Python twin."""
import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scenes import study_toml

import vibrosweep
from vibrosweep import kernel as K
from vibrosweep import physics as ph
from vibrosweep.config import ConfigError, config_fingerprint, config_from_dict
from vibrosweep.output import mean_stress, point_values
from vibrosweep.parameters import DimensionlessParameters, Protocol, Vibration
from vibrosweep.solvers import HistoryOptions, SolverOptions, solve
from vibrosweep.solvers.dopri5 import Workspace, result_from_workspace, run_kernel
from vibrosweep.status import PULL_OFF_STATUSES, Status
from vibrosweep.stress_contract import violations

STUDY = DimensionlessParameters(k=0.0774, zeta=0.0317, v0=9.168e-4, alpha=0.531,
                                preload=-6.547, rate=-1.0)
PROTOCOL = Protocol(vibration_on=1.0, unloading_start=20.0)
#: a small scene where the vibration sets crack speeds beyond v_C = 0.3 (G_C ≈ 17)
SCENE = Vibration(4.0, 16.62)
V0, INV_ALPHA = STUDY.v0, 1.0 / STUDY.alpha
TRUNCATED, BOUNDED = float(ph.LAW_CODES["truncated"]), float(ph.LAW_CODES["bounded"])
REGULARISED = float(ph.REGULARISED_TRUNCATED_CODE)


def _run(params, vibration=SCENE, method="dopri5", **options):
    return solve(params, PROTOCOL, vibration, SolverOptions(method=method, **options))


# ---- the laws and their inversions ------------------------------------------------------------
@given(g=st.floats(1e-6, 1e6))
def test_the_default_law_is_gent_schultz_bit_for_bit(g):
    for law in (0.0,):
        assert ph.interface_rate(g, V0, INV_ALPHA, law, math.inf, math.inf) == \
            ph.gent_schultz_rate(g, V0, INV_ALPHA)
        assert ph.interface_slope(g, V0, INV_ALPHA, law, math.inf, math.inf) == \
            ph.gent_schultz_slope(g, V0, INV_ALPHA)


@given(g=st.floats(1e-6, 1.0))
def test_the_closing_branch_is_gent_schultz_under_every_law(g):
    ref = ph.gent_schultz_rate(g, V0, INV_ALPHA)
    assert ph.interface_rate(g, V0, INV_ALPHA, TRUNCATED, 0.3, 20.0) == ref
    assert ph.interface_rate(g, V0, INV_ALPHA, BOUNDED, math.inf, 5.0) == ref


@pytest.mark.parametrize("speed", [1e-6, 1e-3, 0.01, 0.1, 0.29])
def test_truncated_law_inverts_its_toughening_below_the_critical_speed(speed):
    v_c = 0.3
    g = float(ph.truncated_toughening(speed, V0, STUDY.alpha, v_c))
    pole = ph.law_pole("truncated", V0, STUDY.alpha, v_c, None)
    assert g == pytest.approx(1.0 + (speed / V0) ** STUDY.alpha, rel=1e-15)
    assert -ph.interface_rate(g, V0, INV_ALPHA, TRUNCATED, v_c, pole) == pytest.approx(speed,
                                                                                        rel=1e-12)


def test_truncated_law_is_capped_at_the_critical_speed():
    v_c = 0.3
    g_c = 1.0 + (v_c / V0) ** STUDY.alpha
    assert float(ph.truncated_toughening(10 * v_c, V0, STUDY.alpha, v_c)) == pytest.approx(g_c)
    cap = ph.law_pole("truncated", V0, STUDY.alpha, v_c, None)
    assert cap == pytest.approx(g_c, rel=1e-15)

    def speed(g):
        return -ph.interface_rate(g, V0, INV_ALPHA, TRUNCATED, v_c, cap)
    # the free mode: the law up to G_C, continuous there, and its value v_C above (the kernel's
    # capped mode holds G at G_C instead)
    assert speed(g_c * (1 - 1e-13)) == pytest.approx(v_c, rel=1e-9)
    assert speed(cap) == pytest.approx(v_c, rel=1e-12)
    assert speed(g_c * (1 + 1e-13)) == speed(2 * g_c) == v_c


def test_the_former_regularisation_has_its_pole_above_the_cap():
    v_c, width = 0.3, 1e-4
    g_c = 1.0 + (v_c / V0) ** STUDY.alpha
    pole = ph.law_pole("truncated", V0, STUDY.alpha, v_c, None, width=width)
    assert pole == pytest.approx(g_c * (1 + width), rel=1e-15)

    def speed(g):
        return -ph.interface_rate(g, V0, INV_ALPHA, REGULARISED, v_c, pole)
    # continuous at G_C, v_C (G_pole − G_C)/(G_pole − G) above it, no speed at the pole
    assert speed(g_c * (1 - 1e-13)) == pytest.approx(v_c, rel=1e-9)
    assert speed(g_c * (1 + 1e-13)) == pytest.approx(v_c, rel=1e-9)
    mid = 0.5 * (g_c + pole)
    assert speed(mid) == pytest.approx(2 * v_c, rel=1e-12)
    assert speed(pole) == math.inf and speed(2 * pole) == math.inf


@pytest.mark.parametrize("speed", [1e-6, 1e-3, 0.1, 10.0, 1e4])
@pytest.mark.parametrize("cap", [1.6, 5.0, 100.0])
def test_bounded_law_inverts_its_closed_form(speed, cap):
    g = float(ph.bounded_toughening(speed, V0, STUDY.alpha, cap))
    x = (speed / V0) ** STUDY.alpha
    assert 1.0 / (g - 1.0) == pytest.approx(1.0 / x + 1.0 / (cap - 1.0), rel=1e-12)
    assert 1.0 < g < cap
    rate = ph.interface_rate(g, V0, INV_ALPHA, BOUNDED, math.inf, cap)
    assert -rate == pytest.approx(speed, rel=1e-8)


def test_bounded_law_is_gent_schultz_at_low_speed_and_saturates_at_its_cap():
    cap = 5.0
    x = 1e-4  # (v/v0)^α
    speed = V0 * x ** (1 / STUDY.alpha)
    g = float(ph.bounded_toughening(speed, V0, STUDY.alpha, cap))
    assert g - 1.0 == pytest.approx(x - x * x / (cap - 1.0), rel=1e-8)
    assert float(ph.bounded_toughening(1e300, V0, STUDY.alpha, cap)) == pytest.approx(cap)
    assert ph.interface_rate(cap, V0, INV_ALPHA, BOUNDED, math.inf, cap) == -math.inf


@pytest.mark.parametrize("law,v_c,cap,g", [
    (TRUNCATED, 0.3, None, 5.0), (TRUNCATED, 0.3, None, 17.1), (TRUNCATED, 0.3, None, 30.0),
    (REGULARISED, 0.3, None, 22.6474), (BOUNDED, math.inf, 5.0, 1.5),
    (BOUNDED, math.inf, 5.0, 4.9), (BOUNDED, math.inf, 1.6, 1.1)])
def test_slopes_match_central_differences(law, v_c, cap, g):
    # G_C = 22.6463 at v_C = 0.3: 30 is above the cap (slope 0), 22.6474 inside the former
    # regularisation's ε = 1e-4 (its pole at 22.6486)
    width = 1e-4 if law == REGULARISED else 0.0
    pole = cap if law == BOUNDED else ph.law_pole("truncated", V0, STUDY.alpha, v_c, None,
                                                  width=width)
    h = 1e-7 * g
    numeric = (ph.interface_rate(g + h, V0, INV_ALPHA, law, v_c, pole)
               - ph.interface_rate(g - h, V0, INV_ALPHA, law, v_c, pole)) / (2 * h)
    assert ph.interface_slope(g, V0, INV_ALPHA, law, v_c, pole) == pytest.approx(numeric,
                                                                                  rel=1e-5)


def test_the_kernel_rejects_a_state_at_or_beyond_the_pole():
    params = replace(STUDY, law="bounded", max_toughening=5.0)
    ws = Workspace(params, PROTOCOL, SCENE, SolverOptions(), HistoryOptions())
    a = 1.0
    for g, ok in ((4.9, True), (5.0, False), (6.0, False)):
        delta = a * a - math.sqrt(8.0 * a * g / 3.0)  # G(ã, δ̃) = g, at t < t_on (x̃_b = 0)
        y = np.array([delta, 0.0, a, 0.0, 0.0])
        assert K.rhs(0.0, y, ws.m, np.empty(5)) is ok


@pytest.mark.parametrize("a", [0.5, 1.0, 3.0])
def test_the_fold_test_is_the_sign_of_dG_da(a):
    # beyond the fold a smaller contact needs a larger G: ∂G/∂ã ≤ 0 at fixed δ̃
    m = Workspace(STUDY, PROTOCOL, SCENE, SolverOptions(), HistoryOptions()).m
    for factor in (0.5, 1 - 1e-3, 1 + 1e-3, 2.0):  # s = factor · 4ã²
        delta = a * a - 4 * a * a * factor  # at t = 0 < t_on, δ̃ = x̃
        y = np.array([delta, 0.0, a, 0.0, 0.0])

        def g(r, delta=delta):
            return 3 * (r * r - delta) ** 2 / (8 * r)
        slope = (g(a * (1 + 1e-7)) - g(a * (1 - 1e-7))) / (2e-7 * a)
        assert K._beyond_fold(0.0, y, m) is (slope < 0) is (factor > 1)


# ---- limits: the default law's pull-off -------------------------------------------------------
@pytest.fixture(scope="module")
def default_result():
    return _run(STUDY)


def test_huge_critical_speed_and_cap_reproduce_the_default_pull_off(default_result):
    # at rtol 1e-10 (the solves' own error ~1e-9, measured against each other), so that 1e-6
    # tests the law's limit and not the step sequence: at the default rtol 1e-6 a change of
    # the rate by 1e-12 moves a brute-force pull-off by up to ~1e-5 (solver noise)
    assert default_result.status == Status.DETACHED
    tight = {"rtol": 1e-10, "atol": 1e-13}
    reference = _run(STUDY, **tight)
    for params in (replace(STUDY, law="truncated", critical_speed=1e12),
                   replace(STUDY, law="bounded", max_toughening=1e12)):
        result = _run(params, **tight)
        assert result.status == Status.DETACHED
        assert result.pull_off == pytest.approx(reference.pull_off, rel=1e-6)
    # ... and the finite values of the tests below change it (so the limit is a limit)
    truncated = _run(replace(STUDY, law="truncated", critical_speed=0.3))
    bounded = _run(replace(STUDY, law="bounded", max_toughening=20.0))
    assert truncated.pull_off < default_result.pull_off * (1 - 1e-2)
    assert bounded.pull_off < default_result.pull_off * (1 - 1e-1)


def test_huge_strength_equals_the_default(default_result):
    result = _run(replace(STUDY, max_mean_stress=1e12))
    assert result.status == Status.DETACHED
    assert result.pull_off == default_result.pull_off
    assert result.n_steps == default_result.n_steps


# ---- the truncated law's exact cap: the capped mode ------------------------------------------
def _cap_state(lam, a, t=2.013, v=-0.4, excess=0.0):
    """A state (x̃, x̃', ã) at t̃ (after onset) on the study scene's cap G = G_C (1 + excess) at
    v_C = 0.3, on the half-space (lam 0) or a layer λ = lam; and its model array."""
    params = replace(STUDY, law="truncated", critical_speed=0.3, inverse_layer_thickness=lam)
    m = Workspace(params, PROTOCOL, SCENE, SolverOptions(), HistoryOptions()).m
    g = m[K.M_MAX_TOUGH] * (1.0 + excess)
    delta = float(ph.jkr_indentation(a, g, lam))
    return np.array([delta - K.drive(t, m)[0], v, a, 0.0, 0.0]), m, t


def _work_ratio(t, y, m):
    return K.contact(y[2], y[0] + K.drive(t, m)[0], m)[1]


@pytest.mark.parametrize("lam", [0.0, 0.3])
@pytest.mark.parametrize("a,v", [(2.5, -0.4), (4.0, -3.0), (2.0, 1.5)])
@pytest.mark.parametrize("excess", [0.0, 1e-3])
def test_the_capped_mode_holds_G_at_the_cap(lam, a, v, excess):
    # along the capped flow dG/dt̃ = −κ (G − G_C): 0 on the cap, the drift correction off it;
    # dG/dt̃ by central differences of G along the flow (independent of the mode's algebra)
    y, m, t = _cap_state(lam, a, v=v, excess=excess)
    assert K.contact(y[2], y[0] + K.drive(t, m)[0], m)[5] > 0.0  # before the fold
    f = np.empty(5)
    assert K.rhs(t, y, m, f, 1)
    h = 1e-6
    rate = (_work_ratio(t + h, y + h * f, m) - _work_ratio(t - h, y - h * f, m)) / (2 * h)
    g_c = m[K.M_MAX_TOUGH]
    kappa = K.CAP_RELAXATION / K.threshold_time_scale(m[K.M_PERIOD])
    # the scale of dG/dt̃'s terms, G_δ δ̃': differences of G ~ 20 over 2e-6 carry ~1e-9 of it
    scale = abs(K.contact(y[2], y[0] + K.drive(t, m)[0], m)[6] * (v + K.drive(t, m)[1]))
    assert rate == pytest.approx(-kappa * (_work_ratio(t, y, m) - g_c), abs=1e-6 * scale)


@pytest.mark.parametrize("lam", [0.0, 0.3])
@pytest.mark.parametrize("a,v,excess", [(2.5, -0.4, 0.0), (4.0, -3.0, 1e-3), (2.0, 1.5, -1e-3)])
def test_the_capped_mode_jacobian_matches_central_differences(
        lam, a, v, excess, assert_jacobian_matches_central_differences):
    """Jacobian, ∂f/∂t̃ and the variational equations of the capped mode (its ã row depends
    on x̃' too) against central differences of its rhs."""
    y, m, t = _cap_state(lam, a, v=v, excess=excess)
    jac = assert_jacobian_matches_central_differences(t, y, m, capped=1)
    assert jac[2, 1] != 0.0
    yv = np.concatenate([y, np.eye(3).ravel()])
    outv = np.empty(K.VARIATIONAL_SIZE)
    assert K.rhs(t, yv, m, outv, 1)
    np.testing.assert_allclose(outv[5:].reshape(3, 3), jac, rtol=1e-13, atol=1e-300)


def test_the_capped_mode_refuses_a_state_at_or_beyond_the_fold():
    # G_ã ≤ 0: no crack speed holds G at G_C (the contact vanishes at once)
    fold = (_cap_state(0.0, 2.0)[1][K.M_MAX_TOUGH] / 6.0) ** (1.0 / 3.0)  # ã³ = G_C/6 there
    for factor, ok in ((1.01, True), (1.0 + 1e-9, True), (1.0 - 1e-9, False), (0.99, False)):
        y, m, t = _cap_state(0.0, fold * factor)
        assert K.rhs(t, y, m, np.empty(5), 1) is ok
        assert K._beyond_fold(t, y, m) is not ok


@pytest.mark.parametrize("lam", [0.3, 1.0])
@pytest.mark.parametrize("a", [0.8, 2.0, 4.0])
def test_the_fold_on_a_layer_is_the_sign_of_its_dG_da(lam, a):
    params = replace(STUDY, inverse_layer_thickness=lam)
    m = Workspace(params, PROTOCOL, SCENE, SolverOptions(), HistoryOptions()).m
    dh = float(ph.jkr_indentation(a, 0.0, lam))  # the layer's Hertz indentation δ̃_H(ã)
    for s in (0.5 * a * a, 2 * a * a, 4 * a * a, 6 * a * a, 12 * a * a):
        y = np.array([dh - s, 0.0, a, 0.0, 0.0])  # t = 0 < t_on: δ̃ = x̃

        def g(r, delta=dh - s):
            return float(ph.work_of_adhesion_ratio(r, delta, lam))
        slope = (g(a * (1 + 1e-7)) - g(a * (1 - 1e-7))) / (2e-7 * a)
        assert K._beyond_fold(0.0, y, m) is (slope <= 0), (s, slope)


# ---- the truncated law's pull-off: tight solve, the former regularisation, abrupt detachment -
def _run_workspace(params, vibration=SCENE, width=0.0, rtol=1e-6):
    """A dopri5 run under the truncated law's exact cap (width 0) or its former regularisation
    of width ε (law code 3), returned with its workspace."""
    options = SolverOptions(method="dopri5", error_estimate=False, rtol=rtol, atol=1e-3 * rtol)
    ws = Workspace(params, PROTOCOL, vibration, options, HistoryOptions())
    if width:
        ws.m[K.M_LAW] = REGULARISED
        ws.m[K.M_MAX_TOUGH] = ph.law_pole(params.law, params.v0, params.alpha,
                                          params.critical_speed, params.max_toughening,
                                          width=width)
    status = run_kernel(ws, options, math.inf)
    return result_from_workspace(ws, status, 0.0, "dopri5"), ws


def test_the_exact_cap_pull_off_equals_a_tight_solve_and_the_regularisations_limit():
    params = replace(STUDY, law="truncated", critical_speed=0.3)
    result = _run(params, error_estimate=False)
    tight = _run_workspace(params, rtol=1e-9)[0]
    assert result.status == tight.status == Status.DETACHED
    assert result.pull_off == _run_workspace(params)[0].pull_off
    # measured 1.5e-6 at the default rtol 1e-6; 1e-5 is the brute-force pull-off's solver
    # noise at that rtol (see the limits above)
    assert result.pull_off == pytest.approx(tight.pull_off, rel=1e-5)
    # the former regularisation at ε = 1e-3, 1e-4, 1e-5, solved as tightly: its differences
    # shrink tenfold per decade (2.3e-6, 2.2e-7 relative), so its ε → 0 limit is the last
    # value minus the geometric rest of the series. The exact cap is that limit, well within
    # a tenth of the last difference (measured: 4e-10 relative, that difference 2.3e-7)
    reg = [_run_workspace(params, width=w, rtol=1e-9)[0] for w in (1e-3, 1e-4, 1e-5)]
    assert all(r.status == Status.DETACHED for r in reg)
    p3, p4, p5 = (r.pull_off for r in reg)
    ratio = (p4 - p5) / (p3 - p4)
    assert 0.05 < ratio < 0.2  # the geometric convergence the extrapolation assumes
    limit = p5 - (p4 - p5) * ratio / (1 - ratio)
    assert abs(tight.pull_off - limit) < 0.1 * abs(p4 - p5)
    assert abs(tight.pull_off - p5) < abs(tight.pull_off - p4) < abs(tight.pull_off - p3)


def test_on_a_layer_the_exact_cap_is_the_regularisations_limit():
    """A layer (λ = 0.3) at X̃_b = 2, ṽ_C = 0.3: the crack rides the cap into the layer's fold
    within the first periods (detached at onset, at a finite radius). Regression: a free
    step that crossed the cap and came back below it within itself went unseen (the cap
    was skipped, and the detachment came at 1.6253 instead of 1.6270)."""
    params = replace(STUDY, law="truncated", critical_speed=0.3, inverse_layer_thickness=0.3)
    vibration = Vibration(2.0, 16.62)
    exact = _run_workspace(params, vibration, rtol=1e-9)[0]
    default = _run_workspace(params, vibration)[0]
    assert exact.status == default.status == Status.DETACHED_AT_ONSET
    assert "abrupt" in exact.message
    # the former regularisation at ε = 1e-2, 1e-3, 1e-4 (rtol 1e-9): detachment times
    # 1.62877, 1.627206, 1.627027, differences shrinking by 0.11 per decade; extrapolated to
    # ε → 0 as above, 1.6270039, and the exact cap is within 1e-7 of it (measured)
    reg = [_run_workspace(params, vibration, width=w, rtol=1e-9)[0] for w in (1e-2, 1e-3, 1e-4)]
    assert all(r.status == Status.DETACHED_AT_ONSET for r in reg)
    t2, t3, t4 = (r.t_detach for r in reg)
    ratio = (t3 - t4) / (t2 - t3)
    assert 0.05 < ratio < 0.2
    limit = t4 - (t3 - t4) * ratio / (1 - ratio)
    assert abs(exact.t_detach - limit) < 0.1 * abs(t3 - t4)
    # the default rtol against the tight solve: measured 5.5e-7 relative
    assert default.t_detach == pytest.approx(exact.t_detach, rel=1e-5)


@pytest.mark.parametrize("method", ["dopri5", "envelope"])
def test_a_capped_toughness_detaches_abruptly_as_a_result(method):
    # X̃_b = 8 with v_C = 0.3: the vibration drives the crack past the fold of the capped
    # JKR curve at onset; Λ = 20 likewise. A status, no failure, no pull-off.
    for params in (replace(STUDY, law="truncated", critical_speed=0.3),
                   replace(STUDY, law="bounded", max_toughening=20.0)):
        result = _run(params, Vibration(8.0, 16.62), method)
        assert result.status == Status.DETACHED_AT_ONSET, result.message
        assert math.isnan(result.pull_off) and PROTOCOL.vibration_on < result.t_detach < 2.0
    # during unloading the runaway is a detachment with a pull-off
    params = replace(STUDY, law="truncated", critical_speed=1.0)
    ws_result, ws = _run_workspace(params, SCENE)
    assert ws_result.status == Status.DETACHED and "abrupt" in ws_result.message
    x, _, a = ws.y[:3]
    gap = a * a - (x + K.drive(ws.work[K.W_T], ws.m)[0])
    # at a finite radius, at the pole, beyond the fold of the JKR curve at fixed δ̃ (measured
    # s/(4ã²) = 2.8 here)
    assert a > 0.5 and gap / (4 * a * a) >= 1.0
    assert 3 * gap * gap / (8 * a) == pytest.approx(ws.m[K.M_MAX_TOUGH], rel=1e-3)
    result = _run(replace(STUDY, law="truncated", critical_speed=1.0), SCENE, method)
    assert result.status == Status.DETACHED, result.message
    assert violations(result, PROTOCOL, SolverOptions(method=method), params=STUDY) == []


def test_dopri5_and_envelope_agree_under_each_law():
    for params in (replace(STUDY, law="truncated", critical_speed=0.3),
                   replace(STUDY, law="bounded", max_toughening=20.0)):
        brute, skipped = _run(params), _run(params, method="envelope")
        assert brute.status == skipped.status == Status.DETACHED
        assert skipped.pull_off == pytest.approx(brute.pull_off, rel=1e-4)


# ---- the strength criterion -------------------------------------------------------------------
@pytest.mark.parametrize("method", ["dopri5", "envelope"])
def test_strength_criterion_ends_the_run_at_the_mean_stress_limit(method, default_result):
    sigma = 0.05
    result = _run(replace(STUDY, max_mean_stress=sigma), method=method)
    assert result.status == Status.STRENGTH_LIMIT and result.status in PULL_OFF_STATUSES
    assert "strength criterion" in result.message
    # the crossing: F̄/(π ā²) = σ̃_max there, interpolated between two nodes
    assert mean_stress(result.pull_off, result.abar_at_pull_off) == pytest.approx(sigma,
                                                                                  rel=1e-6)
    assert result.pull_off < default_result.pull_off
    assert result.t_pull_off == result.t_detach < default_result.t_detach
    assert math.isfinite(result.pull_off_error)
    assert violations(result, PROTOCOL, SolverOptions(method=method), params=STUDY) == []
    values = point_values(result)
    assert values["status"] == 10 and math.isfinite(values["pull_off"])


def test_a_strength_met_only_in_the_final_collapse_leaves_the_run_to_the_instability(
        default_result):
    # ā → 0 at the end of every run sends F̄/(π ā²) to infinity: a strength above the mean
    # stress at the default pull-off is met only after the maximum, and does not end the run
    at_pull_off = mean_stress(default_result.pull_off, default_result.abar_at_pull_off)
    result = _run(replace(STUDY, max_mean_stress=1.5 * at_pull_off))
    assert result.status == Status.DETACHED
    assert result.pull_off == default_result.pull_off
    assert result.t_detach == default_result.t_detach


def test_strength_ended_runs_agree_between_methods():
    params = replace(STUDY, max_mean_stress=0.05)
    assert _run(params, method="envelope").pull_off == pytest.approx(_run(params).pull_off,
                                                                     rel=1e-5)


# ---- config ------------------------------------------------------------------------------------
def _config(study_config, **sections):
    data = study_config({"amplitude": 4.0, "frequency": 16.62})
    data.update(sections)
    return data


def test_absent_or_default_sections_keep_the_fingerprint(study_config):
    base = config_fingerprint(config_from_dict(_config(study_config)))
    for sections in ({"interface": {}}, {"interface": {"law": "gent_schultz"}},
                     {"detachment": {"criterion": "instability"}}):
        cfg = config_from_dict(_config(study_config, **sections))
        assert config_fingerprint(cfg) == base and "interface" not in cfg.resolved
    cfg = config_from_dict(_config(study_config, interface={"max_toughening": 5.0}))
    assert config_fingerprint(cfg) != base
    assert cfg.resolved["interface"] == {"law": "bounded", "max_toughening": 5.0}
    assert config_from_dict(cfg.resolved).params == cfg.params


def test_a_truncated_law_config_has_a_new_fingerprint(study_config):
    # its results changed with the exact cap: written before it, the fingerprint was the
    # digest of the resolved config alone (as it still is for the other laws)
    import hashlib
    import json

    def digest(cfg):  # the rule before: the resolved config less its execution, default
        # model and study sections (these configs have the defaults)
        relevant = {k: v for k, v in cfg.resolved.items()
                    if k not in ("execution", "model", "study")}
        return hashlib.sha256(json.dumps(relevant, sort_keys=True).encode()).hexdigest()
    truncated = config_from_dict(_config(study_config, interface={"critical_speed": 0.3}))
    bounded = config_from_dict(_config(study_config, interface={"max_toughening": 5.0}))
    assert truncated.resolved["interface"] == {"law": "truncated", "critical_speed": 0.3}
    assert config_fingerprint(truncated) != digest(truncated)
    assert config_fingerprint(bounded) == digest(bounded)


def test_physical_keys_convert_with_the_rig_scales(rig_config):
    data = rig_config({"amplitude_um": 20.0, "frequency_Hz": 300.0})
    cfg = config_from_dict(data, overrides=["interface.critical_speed_um_per_s=3000",
                                            "detachment.max_mean_stress_MPa=0.1"])
    s, rig = cfg.scales, cfg.rig
    assert cfg.params.law == "truncated"
    assert cfg.params.critical_speed == pytest.approx(3e-3 / (rig.natural_frequency * s.radius),
                                                      rel=1e-15)
    # σ̃ in F_r/a_r², the units of mean_stress_at_pull_off
    assert cfg.params.max_mean_stress * s.force / s.radius ** 2 == pytest.approx(1e5, rel=1e-15)


@pytest.mark.parametrize("overrides,needles", [
    (["interface.law=bounded"], ["interface.max_toughening", "missing required key"]),
    (["interface.max_toughening=1.0"], ["interface.max_toughening = 1.0", "> 1"]),
    (["interface.law=gent_schultz", "interface.critical_speed=1.0"],
     ["interface.critical_speed", "'truncated' only"]),
    (["interface.critical_speed=1.0", "interface.max_toughening=3.0"], ["set interface.law"]),
    (["interface.law=viscous"], ["interface.law", "'gent_schultz'"]),
    (["interface.critical_speed_um_per_s=3.0"], ["critical_speed_um_per_s is physical"]),
    (["detachment.max_mean_stress=-1"], ["detachment.max_mean_stress = -1", "> 0"]),
    (["detachment.criterion=strength"], ["detachment.max_mean_stress", "missing"]),
    (["detachment.max_mean_stress=1.0", "model.kind=['full', 'high_frequency']"],
     ["model.kind", "high_frequency cannot apply detachment.criterion"]),
    (["interface.max_toughening=3.0", "model.kind=['shui2020']"], ["model.kind", "shui2020"]),
])
def test_config_errors_are_one_line(study_config, overrides, needles):
    with pytest.raises(ConfigError) as info:
        config_from_dict(_config(study_config), overrides=overrides)
    message = str(info.value)
    assert "\n" not in message
    for needle in needles:
        assert needle in message, message


def test_the_law_keys_are_grid_axes(study_config):
    data = study_config({"amplitude": 4.0, "frequency": 16.62, "critical_speed": [0.3, 1e12],
                         "max_mean_stress": [0.05]})
    data["interface"] = {"law": "truncated"}
    cfg = config_from_dict(data)
    assert [c.params.critical_speed for c in cfg.grid.combos] == [0.3, 1e12]
    assert all(c.params.max_mean_stress == 0.05 for c in cfg.grid.combos)
    assert cfg.resolved["interface"] == {"law": "truncated"}
    assert config_from_dict(cfg.resolved).grid.combos == cfg.grid.combos


# ---- compiled kernel against its plain-Python twin ---------------------------------------------
TWIN_SCRIPT = r"""
import json
from dataclasses import replace
from vibrosweep.parameters import DimensionlessParameters, Protocol, Vibration
from vibrosweep.solvers import SolverOptions, solve
p = DimensionlessParameters(k=0.0774, zeta=0.0317, v0=9.168e-4, alpha=0.531, preload=-6.547,
                            rate=-3.0)
out = {}
for name, params in (("truncated", replace(p, law="truncated", critical_speed=0.3)),
                     ("capped", replace(p, law="truncated", critical_speed=0.1)),
                     ("bounded", replace(p, law="bounded", max_toughening=20.0)),
                     ("strength", replace(p, max_mean_stress=0.05))):
    for method in ("dopri5", "rosenbrock"):
        r = solve(params, Protocol(1.0, 3.0), Vibration(4.0, 16.62),
                  SolverOptions(method=method, error_estimate=False))
        out[name + " " + method] = dict(status=int(r.status), steps=r.n_steps,
                                        rejected=r.n_rejected, peak=r.peak_mean_force)
print(json.dumps(out))
"""




def test_the_capped_mode_agrees_between_the_explicit_and_the_implicit_method():
    """The twin's "capped" scene (ṽ_C = 0.1: 259 switches of the mode in the run):
    the Rosenbrock method (the capped mode's Jacobian in its stages) against dopri5, both
    against a tight dopri5 solve (measured 1.3e-6 and 0.9e-6; the cap lowers the pull-off to
    0.43 of Gent–Schultz's)."""
    params = replace(STUDY, law="truncated", critical_speed=0.1, rate=-3.0)
    protocol = Protocol(1.0, 3.0)
    runs = {method: solve(params, protocol, SCENE, SolverOptions(method=method,
                                                                 error_estimate=False))
            for method in ("dopri5", "rosenbrock")}
    tight = solve(params, protocol, SCENE, SolverOptions(method="dopri5", error_estimate=False,
                                                         rtol=1e-10, atol=1e-13))
    for result in (*runs.values(), tight):
        assert result.status == Status.DETACHED, result.message
    for result in runs.values():
        assert result.pull_off == pytest.approx(tight.pull_off, rel=1e-5)
    # ... and the cap matters there: ṽ_C → ∞ (Gent–Schultz) gives a far larger pull-off
    free = solve(replace(params, critical_speed=1e12), protocol, SCENE,
                 SolverOptions(method="dopri5", error_estimate=False))
    assert tight.pull_off < 0.5 * free.pull_off


@pytest.mark.slow
def test_compiled_law_kernel_matches_its_plain_python_twin(run_twin):
    compiled = run_twin(TWIN_SCRIPT, False, timeout=600)
    python = run_twin(TWIN_SCRIPT, True, timeout=600)
    assert compiled.keys() == python.keys()
    for name, c in compiled.items():
        p = python[name]
        assert c["status"] == p["status"] and c["status"] in (1, 10), name
        assert c["steps"] == p["steps"] and c["rejected"] == p["rejected"], name
        assert c["peak"] == pytest.approx(p["peak"], rel=1e-12), name


def test_the_notebook_call_takes_a_law_key(tmp_path):
    from vibrosweep import pull_off
    path = tmp_path / "run.toml"
    path.write_text(study_toml({"amplitude": 4.0, "frequency": 16.62}, vibration_on=1.0,
                               interface={"law": "truncated", "critical_speed": 1.0}))
    point = pull_off(path, critical_speed=0.3)
    expected = solve(replace(STUDY, law="truncated", critical_speed=0.3), PROTOCOL, SCENE)
    assert point.status == Status.DETACHED and point.pull_off == expected.pull_off


def test_a_fallback_step_below_the_resolution_of_t_ends_the_run_with_a_status():
    """Regression: on the truncated law at ṽ_C = 0.538… (a value `compare --fit` tried), the
    Rosenbrock fallback's step fell below the resolution of t̃ ≈ 219 (H_MIN_IMPLICIT × τ is
    3.8e-15, ulp(219) 2.8e-14) before its own limit: two nodes at one time, and the moving
    average's parabola divided by zero (ZeroDivisionError out of the compiled kernel, a
    traceback). Such a step is now the step size's collapse: here beyond the fold, the abrupt
    detachment, with a pull-off."""
    cfg = {"parameters": {"units": "dimensionless", "k": 0.0774, "zeta": 0.0317,
                          "v0": 9.168e-4, "alpha": 0.531, "preload": -6.547, "rate": -1.0},
           "protocol": {"vibration_on": 1.0, "unloading_start": 20.0},
           "grid": {"amplitude": [4.0], "frequency": [16.62]},
           "interface": {"law": "truncated", "critical_speed": 0.5381884571241646}}
    point = vibrosweep.pull_off(cfg, amplitude=4.0, frequency=16.62)
    assert point.status == Status.DETACHED and "abrupt" in point.message
    # between its neighbours' pull-offs (v_C 0.5 and 0.6: 8.2099 and 8.2183)
    assert 8.20 < point.values["pull_off"] < 8.23
