"""The finite layer (vibrosweep.layer, config [contact]): its relations against quadrature, the
compliance form of the energy release rate, the Maxwell relation of its elastic energy and the
half-space limit; the kernel's right-hand side and Jacobian on a layer against the plain-Python
model and finite differences; the compiled kernel against its NUMBA_DISABLE_JIT twin; the
config section's errors and fingerprint."""
import json
import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import quad

from vibrosweep import kernel as K
from vibrosweep import layer as L
from vibrosweep import physics as ph
from vibrosweep.config import ConfigError, config_fingerprint, load_config
from vibrosweep.parameters import DimensionlessParameters, Protocol, Vibration
from vibrosweep.solvers import SolverOptions, contact_resonance, solve
from vibrosweep.solvers.dopri5 import model_array

STUDY = DimensionlessParameters(k=0.0774, zeta=0.0317, v0=9.168e-4, alpha=0.531,
                                preload=-6.547, rate=-1.0)
#: the reference rig's h = 3 mm in its a_r = 0.689 mm
RIG_LAYER = 0.2298
PROTOCOL = Protocol(vibration_on=1.0, unloading_start=3.0)
VIB = Vibration(8.0, 16.62)
RIG = "configs/reference_rig.toml"


def _g(x):
    return 1.0 + L.COMPLIANCE_LINEAR * x + L.COMPLIANCE_CUBIC * x ** 3


# ---- the relations ---------------------------------------------------------------------------
@pytest.mark.parametrize("a,lam", [(1.0, 1e-3), (2.0, 0.2), (4.0, RIG_LAYER), (3.0, 1.0),
                                   (5.0, 3.0), (10.0, 5.0)])  # the last: y = 1.8 x > 40
def test_hertz_load_is_the_integral_of_the_punch_stiffness_times_dhertz(a, lam):
    """F̃_H(ã) = (3/2) ∫ ã g(λã) dδ̃_H: the closed form against adaptive quadrature."""
    def integrand(s):
        return 1.5 * s * _g(lam * s) * L.hertz_indentation(s, lam)[1]
    ref = quad(integrand, 0.0, a, epsabs=0.0, epsrel=1e-13, limit=200)[0]
    assert L.hertz_force(a, lam) == pytest.approx(ref, rel=1e-12)


@pytest.mark.parametrize("a,lam,gap", [(3.0, RIG_LAYER, 0.7), (1.2, 0.1, 0.3), (2.0, 1.5, 2.0)])
def test_energy_release_rate_is_the_compliance_formula(a, lam, gap):
    """G = −(δ − δ_H)²/(2C²) dC/dA with C = f_c(a/h)/(2E*a) (Shull 2002), in the model's units
    G = −(3/2) s²/(2 C̃²) (dC̃/dã)/(2ã) with C̃ = f_c(λã)/ã; dC̃/dã by central differences."""
    dh, _ = L.hertz_indentation(a, lam)
    s, work = L.layer_contact(a, dh - gap, lam)[:2]
    assert s == pytest.approx(gap, rel=1e-12)
    def comp(r):
        return L.compliance_factor(lam * r) / r
    h = 1e-5 * a
    dc = (comp(a + h) - comp(a - h)) / (2 * h)
    assert work == pytest.approx(-1.5 * s * s / (2 * comp(a) ** 2) * dc / (2 * a), rel=1e-8)


@pytest.mark.parametrize("a,lam,gap", [(3.0, RIG_LAYER, 0.7), (1.2, 0.1, 0.3), (6.0, 0.8, 4.0)])
def test_force_and_work_ratio_come_from_one_elastic_energy(a, lam, gap):
    """Maxwell relation ∂F̃_c/∂ã = −2ã ∂G/∂δ̃ (from P = ∂U/∂δ, G = −∂U/∂A in the units of
    docs/model.md §2), by central differences of the values; and the partial derivatives the
    kernel uses against central differences."""
    delta = L.hertz_indentation(a, lam)[0] - gap
    terms = L.layer_contact(a, delta, lam)
    h = 1e-6
    pa, ma = L.layer_contact(a + h, delta, lam), L.layer_contact(a - h, delta, lam)
    pd, md = L.layer_contact(a, delta + h, lam), L.layer_contact(a, delta - h, lam)
    df_da, df_dd = (pa[2] - ma[2]) / (2 * h), (pd[2] - md[2]) / (2 * h)
    dg_da, dg_dd = (pa[1] - ma[1]) / (2 * h), (pd[1] - md[1]) / (2 * h)
    assert df_da == pytest.approx(-2 * a * dg_dd, rel=1e-7)
    np.testing.assert_allclose(terms[3:7], [df_da, df_dd, dg_da, dg_dd], rtol=1e-7)


def _half_space(a, delta):
    s = a * a - delta
    return np.array([s, 3 * s * s / (8 * a), -a ** 3 + 1.5 * a * s, 1.5 * s, -1.5 * a,
                     0.375 * (4 * s - s * s / (a * a)), -0.75 * s / a, a ** 3, 2 * a])


@pytest.mark.parametrize("lam", [1e-10, 1e-9])
def test_thick_layer_gives_the_half_space(lam):
    """h → ∞: every relation is the half-space's of docs/model.md §3, to 1e-6 here, with an
    error of first order in λ (tenfold thinner layers, tenfold larger deviation)."""
    for a, delta in ((0.8, 0.1), (3.0, 8.5), (5.0, 20.0)):
        half = _half_space(a, delta)
        np.testing.assert_allclose(L.layer_contact(a, delta, lam)[:9], half, rtol=1e-6)
        dev = [np.max(np.abs(np.array(L.layer_contact(a, delta, 10 * k * lam)[:9]) / half - 1))
               for k in (1, 10)]
        assert dev[1] / dev[0] == pytest.approx(10.0, rel=0.01)
    a_star = ph.layer_pull_off_radius(lam)
    assert a_star == pytest.approx(ph.JKR_PULL_OFF_RADIUS, rel=1e-6)
    assert float(ph.jkr_force(a_star, 1.0, lam)) == pytest.approx(1.5, rel=1e-6)
    assert ph.equilibrium_radius(-6.547, lam) == pytest.approx(ph.equilibrium_radius(-6.547),
                                                               rel=1e-6)


def test_published_fit_values_and_the_thin_layer_limit():
    """The source's table could not be retrieved (docs/models.md says so); what is checked:
    the fits' exact a/h → 0 limits, f_δ → 0.4 for a/h → ∞, and the thin-layer (lubrication)
    limit of the bonded punch on a bonded incompressible layer, computed here independently by
    a finite-difference solution of the thin-film pressure equation
    (1/r)(r p')' = −12 μ δ/h³, p(a) = 0, P = ∫ p 2πr dr, against THIN_LAYER_CUBIC = 3π/16, and
    the ratio of the fit's cubic coefficient to it that docs/models.md quotes (2.26)."""
    assert L.compliance_factor(0.0) == 1.0 and L.displacement_factor(0.0) == 1.0
    assert L.displacement_factor(50.0) == pytest.approx(0.4, abs=1e-30)
    # thin film: p'' + p'/r = −c on (0, a), p'(0) = 0, p(a) = 0; units μ = δ = h = a = 1
    n = 4000
    r = np.linspace(0.0, 1.0, n + 1)
    dr = r[1]
    mat = np.zeros((n, n))
    rhs = np.full(n, -12.0)
    mat[0, 0], mat[0, 1] = -4.0 / dr ** 2, 4.0 / dr ** 2  # the axis: p'' + p'/r → 2p''
    for i in range(1, n):
        mat[i, i - 1] = 1 / dr ** 2 - 1 / (2 * r[i] * dr)
        mat[i, i] = -2 / dr ** 2
        if i + 1 < n:
            mat[i, i + 1] = 1 / dr ** 2 + 1 / (2 * r[i] * dr)
    p = np.append(np.linalg.solve(mat, rhs), 0.0)
    load = np.trapezoid(p * 2 * np.pi * r, r)  # = (3π/2) μ δ a⁴/h³
    # stiffness over the half-space punch's 2 E* a with E* = 4μ (ν = 1/2): (3π/16) (a/h)³
    assert load / 8.0 == pytest.approx(L.THIN_LAYER_CUBIC, rel=1e-5)
    x = 1e4
    assert (1.0 / L.compliance_factor(x)) / x ** 3 / L.THIN_LAYER_CUBIC == pytest.approx(
        2.26, abs=0.005)


def test_contact_resonance_on_the_layer_is_the_slope_of_its_jkr_curve():
    p = replace(STUDY, inverse_layer_thickness=RIG_LAYER)
    a0 = ph.equilibrium_radius(p.preload, RIG_LAYER)
    h = 1e-6 * a0
    d1, f1 = L.jkr_point(a0 + h, 1.0, RIG_LAYER)
    d0, f0 = L.jkr_point(a0 - h, 1.0, RIG_LAYER)
    kc = -(f1 - f0) / (d1 - d0)
    assert contact_resonance(p) == pytest.approx(math.sqrt(kc / p.k), rel=1e-7)
    assert contact_resonance(p) > contact_resonance(STUDY)  # the bonded layer is stiffer


def test_initial_state_rests_on_the_layers_jkr_curve():
    p = replace(STUDY, inverse_layer_thickness=RIG_LAYER)
    init = ph.initial_state(p)
    _, work, force = L.layer_contact(init.radius, init.indentation, RIG_LAYER)[:3]
    assert work == pytest.approx(1.0, rel=1e-13)
    assert force == pytest.approx(p.preload, rel=1e-12)
    m = model_array(p, PROTOCOL, VIB, init.spring_top)
    out = np.empty(5)
    assert K.rhs(0.0, np.array([init.indentation, 0.0, init.radius, 0.0, 0.0]), m, out)
    assert abs(out[1]) < 1e-12 and abs(out[2]) < 1e-20


# ---- the kernel on a layer -------------------------------------------------------------------
def _layer_model(lam):
    p = replace(STUDY, inverse_layer_thickness=lam)
    init = ph.initial_state(p)
    return p, model_array(p, PROTOCOL, VIB, init.spring_top), init


@pytest.mark.parametrize("lam", [RIG_LAYER, 1.0])
@pytest.mark.parametrize("a,gap", [(3.0, 0.5), (2.0, 3.0), (5.0, 8.0)])
def test_kernel_rhs_and_jacobian_on_a_layer(lam, a, gap,
                                           assert_jacobian_matches_central_differences):
    """rhs against physics.full_model_rhs; the analytic Jacobian, ∂f/∂t̃ and the variational
    equations' J against central differences of rhs."""
    p, m, init = _layer_model(lam)
    assert m[K.M_LAYER] == lam
    t = 2.0 + 0.013
    xb, _, _, _ = K.drive(t, m)
    y = np.array([L.hertz_indentation(a, lam)[0] - gap - xb, 0.3, a, 0.0, 0.0])
    out = np.empty(5)
    assert K.rhs(t, y, m, out)
    ref = ph.full_model_rhs(t, y[:3], p, VIB, PROTOCOL, init.spring_top)
    np.testing.assert_allclose(out[:3], ref, rtol=1e-12)
    jac = assert_jacobian_matches_central_differences(t, y, m)
    yv = np.concatenate([y, np.eye(3).ravel()])
    outv = np.empty(K.VARIATIONAL_SIZE)
    assert K.rhs(t, yv, m, outv)
    np.testing.assert_allclose(outv[5:].reshape(3, 3), jac, rtol=1e-13, atol=1e-300)


def test_kernel_refuses_states_beyond_the_layers_hertz_indentation():
    _, m, _ = _layer_model(RIG_LAYER)
    a = 3.0
    dh = L.hertz_indentation(a, RIG_LAYER)[0]
    assert dh < a * a  # on the layer δ_H < ã²: the half-space's domain would be too wide
    y = np.array([0.5 * (dh + a * a), 0.0, a, 0.0, 0.0])  # t = 0: δ = x
    assert not K.rhs(0.0, y, m, np.empty(5))


# a detachment within the first period after onset: a full run in well under a second
FIRST = DimensionlessParameters(k=1.0, zeta=0.0317, v0=9.168e-4, alpha=0.531, preload=-6.547,
                                rate=-3.0)
FIRST_PROTOCOL = Protocol(0.0, 0.5)
FIRST_VIB = Vibration(0.5, 0.3)


@pytest.mark.parametrize("method", ["dopri5", "envelope"])
def test_thick_layer_reproduces_the_half_space_pull_off(method):
    opts = SolverOptions(method=method, rtol=1e-8, atol=1e-11, error_estimate=False)
    half = solve(FIRST, FIRST_PROTOCOL, FIRST_VIB, opts)
    thick = solve(replace(FIRST, inverse_layer_thickness=1e-9), FIRST_PROTOCOL, FIRST_VIB, opts)
    assert half.status.label == thick.status.label == "detached"
    assert thick.pull_off == pytest.approx(half.pull_off, rel=1e-6)
    thin = solve(replace(FIRST, inverse_layer_thickness=0.3), FIRST_PROTOCOL, FIRST_VIB, opts)
    assert thin.status.label == "detached"
    assert abs(thin.pull_off / half.pull_off - 1) > 1e-3  # the layer does change the result


TWIN_SCRIPT = r"""
import json
from vibrosweep.parameters import DimensionlessParameters, Protocol, Vibration
from vibrosweep.solvers import SolverOptions, HistoryOptions, solve
p = DimensionlessParameters(k=0.0774, zeta=0.0317, v0=9.168e-4, alpha=0.531, preload=-6.547,
                            rate=-1.0, inverse_layer_thickness=0.2298)
out = {}
for method in ("dopri5", "rosenbrock"):
    r = solve(p, Protocol(1.0, 2.0, t_end=2.6), Vibration(8.0, 16.62),
              SolverOptions(method=method, rtol=1e-6, atol=1e-9), HistoryOptions("averaged"))
    out[method] = dict(steps=r.n_steps, rejected=r.n_rejected, peak=r.peak_mean_force,
                       abar=r.abar_before_unload)
print(json.dumps(out))
"""


def test_compiled_kernel_on_a_layer_matches_its_plain_python_twin(run_twin):
    compiled, python = run_twin(TWIN_SCRIPT, False), run_twin(TWIN_SCRIPT, True)
    for method in ("dopri5", "rosenbrock"):
        c, p = compiled[method], python[method]
        assert c["steps"] == p["steps"] and c["rejected"] == p["rejected"]
        assert c["peak"] == pytest.approx(p["peak"], rel=1e-12)
        assert c["abar"] == pytest.approx(p["abar"], rel=1e-12)


# ---- the config section ----------------------------------------------------------------------
def test_absent_section_keeps_the_fingerprint_and_a_layer_changes_it():
    half = load_config(RIG)
    assert "contact" not in half.resolved and half.params.inverse_layer_thickness == 0.0
    layer = load_config(RIG, ["contact.layer_thickness_mm=3.0"])
    assert layer.resolved["contact"] == {"layer_thickness_mm": 3.0}
    assert layer.params.inverse_layer_thickness == pytest.approx(
        half.scales.radius / 3e-3, rel=1e-15)
    assert config_fingerprint(layer) != config_fingerprint(half)
    assert config_fingerprint(load_config(RIG, ["contact.layer_thickness_mm=3.0"])) == \
        config_fingerprint(layer)


def test_dimensionless_layer_thickness_is_in_units_of_a_r():
    cfg = load_config("configs/quickstart.toml", ["contact.layer_thickness=4.0"])
    assert cfg.params.inverse_layer_thickness == 0.25


@pytest.mark.parametrize("override,message", [
    ("contact.layer_thickness_mm=0", "contact.layer_thickness_mm = 0: must be a number > 0"),
    ("contact.layer_thickness_mm=-3.0", "must be a number > 0 (the layer's thickness in mm"),
    ("contact.layer_thickness_mm='3'", "contact.layer_thickness_mm = '3'"),
    ("contact.layer_thickness=3.0", ("layer_thickness is dimensionless; in a physical config "
                                     "use layer_thickness_mm [mm]")),
    ("contact.thickness_mm=3.0", "unknown key; did you mean 'layer_thickness_mm'?"),
])
def test_config_errors_name_the_key(override, message):
    with pytest.raises(ConfigError) as err:
        load_config(RIG, [override])
    assert message in str(err.value) and "\n" not in str(err.value)
    assert str(err.value).startswith(f"{RIG}: ")


@pytest.mark.parametrize("kind", ["shui2020", "linear", "high_frequency", ["full", "linear"]])
def test_companion_models_refuse_the_layer(kind):
    value = json.dumps(kind)
    with pytest.raises(ConfigError, match=r"model.kind = .*the finite layer of \[contact\] is "
                                          r"part of the full model only"):
        load_config(RIG, ["contact.layer_thickness_mm=3.0", f"model.kind={value}"])


def test_the_preload_study_refuses_the_layer():
    with pytest.raises(ConfigError, match=r"study.kind = 'preload': the finite layer of "
                                          r"\[contact\] is part of the pull-off map only"):
        load_config(RIG, ["contact.layer_thickness_mm=3.0", "study.kind=preload"])


@pytest.mark.parametrize("lam", [0.1, RIG_LAYER, 1.0, 2.0])
def test_quasi_static_pull_off_on_the_layer_is_the_maximum_of_its_jkr_curve(lam):
    """layer_pull_off_radius against the maximum over a dense grid of the G = 1 curve; the
    bonded layer raises the quasi-static pull-off above the half-space's 3/2."""
    a_star = ph.layer_pull_off_radius(lam)
    grid = np.linspace(0.5 * a_star, 1.5 * a_star, 20001)
    forces = ph.jkr_force(grid, 1.0, lam)
    assert grid[np.argmax(forces)] == pytest.approx(a_star, abs=2 * (grid[1] - grid[0]))
    peak = float(ph.jkr_force(a_star, 1.0, lam))
    assert peak >= forces.max() - 1e-12 and peak > 1.5
