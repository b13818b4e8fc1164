"""Shull's layer fits (vibrosweep.layer) against an exact, numerically converged solution of the
elasticity problem (tests/reference/layer_exact.py: a rigid indenter on a bonded incompressible
layer, no-slip or frictionless contact), and that reference against independent limits: its
Green's functions against a direct solution of the layer's ODEs, the half-space, the closed-form
first- and second-order coefficients of the stiffness in a/h, the thin-layer (lubrication)
limits, the frictionless paraboloid built up from punches against its direct solution, and its
convergence with resolution. docs/models.md, "Finite layer thickness", quotes the numbers."""
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from vibrosweep import layer as L

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "reference"))
import layer_exact as LE  # a test-side oracle, not part of the package

#: a/h from the half-space to beyond the rig's a/h ≈ 1.3 under vibration
GRID = np.linspace(0.0, 1.5, 31)


@pytest.fixture(scope="module")
def beta1():
    return LE.linear_coefficient()


@pytest.fixture(scope="module")
def exact():
    """f_c and f_δ (no-slip) on GRID at the reference's default resolution."""
    build = LE.hertz_incremental(1.5, bonded=True)
    fc = np.array([1.0 / LE.inverse_compliance_factor(x, True) for x in GRID])
    return fc, build.displacement_factor(GRID), build


def _deviations(fc, fd):
    """Relative deviations fit/exact − 1 of layer.compliance_factor, displacement_factor."""
    sfc = np.array([L.compliance_factor(x) for x in GRID])
    sfd = np.array([L.displacement_factor(x) for x in GRID])
    return sfc / fc - 1.0, sfd / fd - 1.0


# ---- the reference against independent values ------------------------------------------------
@pytest.mark.parametrize("t", [1e-3, 0.05, 0.7, 3.0, 12.0])
def test_green_functions_are_the_layers_boundary_value_problem(t):
    """The closed forms M11 = (sinh 2t − 2t)/D, M12 = 2t²/D, M22 = (sinh 2t + 2t)/D against a
    4×4 solve of the incompressible layer's ODEs (rounding: 1e-12 absolute of O(1) entries),
    and the overflow-free M − I of the kernels against the closed forms."""
    ode = LE.green_matrix_from_ode(t)
    m11, m12, m22 = LE.green_matrix(t)
    np.testing.assert_allclose(ode, [[m11, m12], [m12, m22]], rtol=1e-9, atol=1e-13)
    c11, c12, c22 = LE.green_correction(t)
    np.testing.assert_allclose([c11, c12, c22], [m11 - 1.0, m12, m22 - 1.0], rtol=1e-12,
                               atol=1e-15)


def test_green_functions_limits():
    """t → ∞: the ν = 1/2 half-space (M = I, no coupling); t → 0: M11 ≈ 2t³/3, M12 ≈ t²,
    M22 ≈ 2t (relative corrections O(t²)), the thin-layer flux factors."""
    c = LE.green_correction(40.0)
    assert max(abs(v) for v in c) < 1e-30
    t = 1e-3
    m11, m12, m22 = LE.green_matrix(t)
    assert m11 == pytest.approx(2 * t ** 3 / 3, rel=1e-5)
    assert m12 == pytest.approx(t * t, rel=1e-5)
    assert m22 == pytest.approx(2 * t, rel=1e-5)


def test_half_space_limit(beta1):
    """h → ∞ (a/h = 1e-7): every factor is the half-space's, 1 + O(a/h), with the slopes of
    the next test (the reference has no half-space special case)."""
    x = 1e-7
    for bonded in (True, False):
        assert LE.inverse_compliance_factor(x, bonded) == pytest.approx(1.0 + beta1 * x,
                                                                        abs=1e-13)
    assert LE.hertz_frictionless(x) == pytest.approx(1.0 - 2.0 / 3.0 * beta1 * x, abs=1e-12)


def test_small_thickness_ratio_coefficients(beta1, exact):
    """To first order K11 is the constant −(2/π)β1 and the shear coupling enters at O(x³), so
    for both contacts 1/f_c = 1/(1 − β1 x) + O(x³) = 1 + β1 x + β1² x² + …, and the smooth
    paraboloid has f_δ = 1 − (2/3) β1 x + O(x²), with β1 = −(2/π)∫_0^∞ (M11 − 1) dt = 1.12695
    (adaptive quadrature). The O(x³) term bounds the x² coefficient's error at x = 1e-4 by
    ≈ 1e-4 (relative 2e-4 here); f_δ's slope at x = 0.01 has its O(x) term, 1.3e-4 relative."""
    assert beta1 == pytest.approx(1.1269549993, abs=1e-9)
    x = 1e-4
    for bonded in (True, False):
        second = (LE.inverse_compliance_factor(x, bonded) - 1.0 - beta1 * x) / x ** 2
        assert second == pytest.approx(beta1 ** 2, rel=2e-4)
    x = 0.01
    build = exact[2]
    assert (LE.hertz_frictionless(x) - 1.0) / x == pytest.approx(-2 / 3 * beta1, rel=5e-4)
    assert (build.displacement_factor(x)[0] - 1.0) / x == pytest.approx(-2 / 3 * beta1,
                                                                        rel=5e-4)


@pytest.mark.parametrize("bonded,limit", [(True, 3 * math.pi / 16), (False, 3 * math.pi / 64)])
def test_thin_layer_limit_is_lubrication(bonded, limit):
    """a/h → ∞: the thin-film limit 1/f_c → (3π/16)(a/h)³ for the no-slip punch (the value of
    layer.THIN_LAYER_CUBIC, confirmed) and (3π/64)(a/h)³ frictionless (a free-slip surface
    passes 4× the flux). The ratio at x = 10, 20, 40 (1.194, 1.090, 1.043 no-slip) is
    extrapolated to 1/x → 0 (two Richardson steps for c1/x + c2/x²): 1.0002 (no-slip),
    1.0007 (frictionless); tolerance 2e-3, the size of the next, O(1/x³), term."""
    if bonded:
        assert L.THIN_LAYER_CUBIC == pytest.approx(limit, rel=1e-15)
    r = [LE.inverse_compliance_factor(x, bonded, nodes=int(6 * x), xi_order=12) / x ** 3 / limit
         for x in (10.0, 20.0, 40.0)]
    assert r[0] > r[1] > r[2] > 1.0
    r1 = [2 * r[1] - r[0], 2 * r[2] - r[1]]
    assert (4 * r1[1] - r1[0]) / 3 == pytest.approx(1.0, abs=2e-3)


def test_build_up_reproduces_the_frictionless_paraboloid():
    """The frictionless contact is path independent, so the build-up from frictionless punches
    (the Volterra equation of the reference) must give the direct solution (smooth edge,
    φ(a) = 0): measured 6.4e-6 at the default resolution on [0, 1.5], tolerance 2e-5, as
    for the no-slip build-up's resolution (next test)."""
    build = LE.hertz_incremental(1.5, bonded=False)
    xs = GRID[1::3]
    direct = np.array([LE.hertz_frictionless(x) for x in xs])
    np.testing.assert_allclose(build.displacement_factor(xs), direct, rtol=2e-5)


def test_reference_is_converged(exact):
    """Resolution: 1/f_c at a/h = 1.5 is the same to 1e-12 with 12 or 48 nodes and a 2×
    finer ξ rule; f_δ (no-slip build-up, F of degree 10 on 20 points) against degree 14 on 28
    points: measured 6.8e-6 on [0, 1.5] (2.3e-5 from degree 8), tolerance 2e-5: the
    reference's error is < 1e-3 of the 10 % deviations the fits are tested to below."""
    coarse = LE.inverse_compliance_factor(1.5, True, nodes=12, xi_order=12)
    fine = LE.inverse_compliance_factor(1.5, True, nodes=48, panels_per_unit=2.0, xi_order=24)
    assert coarse == pytest.approx(fine, rel=1e-12)
    fd = exact[1]
    finer = LE.hertz_incremental(1.5, True, degree=14, points=28, v_nodes=28)
    np.testing.assert_allclose(finer.displacement_factor(GRID), fd, rtol=2e-5)
    assert exact[2].residual < 1e-5


# ---- Shull's fits against the reference ------------------------------------------------------
#: the fits' measured accuracy on a/h ∈ [0, 1.5] against the exact no-slip contact
FIT_TOLERANCE = 0.10


def test_shulls_fits_against_the_exact_no_slip_contact(exact):
    """layer.compliance_factor and layer.displacement_factor (β1 = β3 = 1.33, f_δ = 0.4 +
    0.6 e^{−1.8x}) against the exact no-slip layer on a/h ∈ [0, 1.5] (31 points). Measured:
    f_c fit/exact − 1 from −2.4 % (a/h = 1.5) to +9.06 % (a/h = 0.8), f_δ from −9.66 %
    (a/h = 1.1) to 0 (a/h = 0): the fits are 10 % fits, tolerance FIT_TOLERANCE = 10 %
    (the reference's own error is < 2e-5). The signs are checked too: the fitted compliance
    is too large on (0.2, 1.35) and the fitted Hertz indentation too small everywhere."""
    fc, fd, _ = exact
    dev_c, dev_d = _deviations(fc, fd)
    assert np.max(np.abs(dev_c)) == pytest.approx(0.0906, abs=0.001)
    assert np.max(np.abs(dev_d)) == pytest.approx(0.0966, abs=0.001)
    assert np.max(np.abs(dev_c)) < FIT_TOLERANCE and np.max(np.abs(dev_d)) < FIT_TOLERANCE
    assert np.all(dev_c[(GRID > 0.2) & (GRID < 1.35)] > 0) and np.all(dev_d[1:] < 0)


@pytest.mark.parametrize("name,value", [("COMPLIANCE_LINEAR", 0.33), ("COMPLIANCE_CUBIC", 0.33),
                                        ("COMPLIANCE_CUBIC", 3 * math.pi / 16),
                                        ("DISPLACEMENT_DECAY", 2.5), ("DISPLACEMENT_FLOOR", 0.25),
                                        ("DISPLACEMENT_DROP", 0.5)])
def test_a_wrong_constant_fails_the_tolerance(exact, monkeypatch, name, value):
    """The comparison can fail: a constant of the fits changed (1.33 → 0.33, the cubic set to
    its thin-layer value 3π/16, or f_δ's constants off) puts a deviation beyond 10 %
    (measured 13 % to 78 %)."""
    monkeypatch.setattr(L, name, value)
    dev_c, dev_d = _deviations(*exact[:2])
    assert max(np.max(np.abs(dev_c)), np.max(np.abs(dev_d))) > FIT_TOLERANCE
