"""Reference solution of the exact elasticity problem behind vibrosweep.layer's fits.

A rigid axisymmetric indenter on an incompressible (ν = 1/2) elastic layer of thickness h bonded
to a rigid base: the flat punch (stiffness S, compliance C = 1/S) and the non-adhesive
("Hertzian") paraboloid of radius R (indentation δ_H at contact radius a), each with a
frictionless or a no-slip ("full friction", bonded) contact. Outputs, against the half-space:

    1/f_c(x) = S/(2E* a),      f_δ(x) = δ_H R/a²,      x = a/h.

It is a test/benchmark-side oracle (tests/unit/test_layer_exact.py, scripts/layer_exact.py),
not part of the model. No data are cached. Units: h = 1, E* = 4μ = π (so that the integral
equations below have unit coefficients), lengths in units of h.

Surface Green's functions (derived for this module; checked in the tests). With the Hankel
transforms p̃ = H0[p], q̃ = H1[q] of the surface pressure p (compressive > 0) and the radial
shear traction q (outward > 0), and ũ_z = H0[u_z] (into the layer > 0), ũ_r = H1[u_r]
(outward > 0), the layer's incompressible Navier (Stokes-type) equations, u = 0 at the base,
give, with t = ξh and D(t) = cosh 2t + 1 + 2t²::

    [ũ_z, ũ_r] = 2/(E* ξ) · M(t) [p̃, q̃],
    M11 = (sinh 2t − 2t)/D,   M22 = (sinh 2t + 2t)/D,   M12 = M21 = 2t²/D.

M → identity for t → ∞ (the ν = 1/2 half-space: Boussinesq, no normal–tangential coupling);
for t → 0, M11 ≈ 2t³/3, M12 ≈ t², M22 ≈ 2t. M11 is the classical frictionless factor L(t).
The decaying parts are evaluated as M − I = O(t² e^{−2t}) (:func:`green_correction`).

Integral equations (Abel/Copson representation, as Lebedev–Ufliand for the normal problem):
p̃(ξ) = ∫_0^a φ(s) cos ξs ds, q̃(ξ) = ∫_0^a χ(s) sin ξs ds make p, q vanish for r > a.
Applying the Abel operators A0[u](t) = (2/π) d/dt ∫_0^t r u dr/√(t² − r²) and
A1[u](t) = (2/(π t)) d/dt ∫_0^t r² u dr/√(t² − r²) (which map J0(ξr) → (2/π) cos ξt,
J1(ξr) → (2/π) sin ξt) to u_z = δ − r²/(2R) and u_r = 0 on r < a gives, for 0 < t < a,
Fredholm equations of the second kind with smooth kernels (the half-space part is the
identity, subtracted analytically)::

    φ(t) + ∫_0^a [K11(t,s) φ(s) + K12(t,s) χ(s)] ds = (E*/π) (δ − t²/R)
    χ(t) + ∫_0^a [K21(t,s) φ(s) + K22(t,s) χ(s)] ds = 0          (no-slip; χ ≡ 0 frictionless)

    K11 = (2/π) ∫ (M11 − 1) cos ξt cos ξs dξ,   K12 = (2/π) ∫ M12 cos ξt sin ξs dξ,
    K21 = (2/π) ∫ M12 sin ξt cos ξs dξ,         K22 = (2/π) ∫ (M22 − 1) sin ξt sin ξs dξ.

Load P = 2π p̃(0) = 2π ∫_0^a φ ds; the half-space (K = 0) gives φ = E*δ/π, P = 2E* a δ. The
kernels are sums over a composite Gauss–Legendre rule in ξ on [0, XI_MAX] (|M − I| < 1e-27
beyond), the equations are solved by Nyström's method on Gauss–Legendre nodes in s.

The Hertzian contact. Frictionless: the problem is path independent; a smooth edge (bounded
pressure) is φ(a) = 0, which fixes δ_H (:func:`hertz_frictionless`). No-slip: a growing
contact with full stick is history dependent — a point keeps the radial displacement it had
when the edge reached it — so it is built up incrementally (Spence's build-up, the same
superposition vibrosweep.layer uses, P_H' = S δ_H'): the field at radius a is the sum of
no-slip punches of radius a' ≤ a with increments dδ(a'), and the profile condition at the
edge, reached when the radius was a, is the Volterra equation::

    ∫_0^a [1 − w(a; a')] δ'(a') da' = a²/(2R),

with w(r; a') the normal surface displacement at r ≥ a' of a unit no-slip punch of radius a'
(:func:`hertz_incremental`; with the frictionless punch it reproduces the direct solution,
a test of the build-up). δ'(a') = (2a'/R) F(a') with F a Chebyshev series, collocated in
least squares; the edge behaviour 1 − w ∝ √(a − a') is integrated with a' = a(1 − v²).

Closed-form checks (tests/unit/test_layer_exact.py): to first order in x, K11 ≈ (2/π)∫(M11 − 1)
and the coupling enters at O(x³), so for both contacts 1/f_c = 1/(1 − β1 x) + O(x³)
= 1 + β1 x + β1² x² + O(x³) and f_δ = 1 − (2/3) β1 x + O(x²), with
β1 = −(2/π)∫_0^∞ (M11(t) − 1) dt = 1.12695… (:func:`linear_coefficient`); for x → ∞ the
lubrication limits 1/f_c → (3π/16) x³ (no-slip) and (3π/64) x³ (frictionless: a free-slip
surface passes 4× the flux). The frictionless f_δ → 1/4 (the thin-film pressure
p = c − (3μ/h³)(δ r²/4 − r⁴/(32R)) with p(a) = p'(a) = 0) is approached slowly (0.284 at
x = 20) and not tested.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.polynomial import chebyshev as cheb
from numpy.polynomial.legendre import leggauss
from scipy.integrate import quad
from scipy.special import j0

#: Upper limit of the ξ integrals [1/h]: |M − I| ≈ 4 t² e^{−2t} < 1e-27 beyond it.
XI_MAX = 36.0


def green_correction(t):
    """(M11 − 1, M12, M22 − 1) of the layer at t = ξh [-], evaluated without overflow:
    with e = e^{−2t}, den = 1 + e² + 2e(1 + 2t²),
    M11 − 1 = −2e (1 + 2t + 2t² + e)/den, M12 = 4t² e/den, M22 − 1 = −2e (1 − 2t + 2t² + e)/den.
    """
    t = np.asarray(t, dtype=float)
    e = np.exp(-2.0 * t)
    den = 1.0 + e * e + 2.0 * e * (1.0 + 2.0 * t * t)
    return (-2.0 * e * (1.0 + 2.0 * t + 2.0 * t * t + e) / den,
            4.0 * t * t * e / den,
            -2.0 * e * (1.0 - 2.0 * t + 2.0 * t * t + e) / den)


def green_matrix(t):
    """M(t) from the closed forms (sinh 2t ∓ 2t)/D, 2t²/D [-] (moderate t only: no overflow
    guard). The tests compare it with a direct solution of the layer's ODE system."""
    t = np.asarray(t, dtype=float)
    d = np.cosh(2.0 * t) + 1.0 + 2.0 * t * t
    return (np.sinh(2.0 * t) - 2.0 * t) / d, 2.0 * t * t / d, (np.sinh(2.0 * t) + 2.0 * t) / d


def green_matrix_from_ode(t: float):
    """M(t) by solving the layer's boundary-value problem directly (h = 1, μ = 1), an
    independent check of :func:`green_matrix`.

    In Hankel space u_z = ∫ ξ A(z) J0(ξr) dξ, u_r = ∫ ξ B(z) J1(ξr) dξ, pressure Π(z) J0;
    ∇·u = 0 gives B = −A'/ξ, the r-equation Π = (A''' − ξ² A')/ξ², the z-equation
    A'''' − 2ξ² A'' + ξ⁴ A = 0 (basis e^{−ξz}, ξz e^{−ξz}, e^{−ξ(h−z)}, ξ(h−z) e^{−ξ(h−z)}).
    Surface z = 0: σ_zz = 3A' − A'''/ξ² = −p̃, σ_rz = −(A'' + ξ² A)/ξ = −q̃; base z = h:
    A = A' = 0. Returns the 2×2 matrix 2ξ [ũ_z, ũ_r] per unit (p̃, q̃).
    """
    xi = float(t)

    def derivs(z):
        e1, e3, w = math.exp(-xi * z), math.exp(-xi * (1.0 - z)), 1.0 - z
        rows = []
        for n in range(4):
            f1 = e1 * (-xi) ** n
            f2 = xi * (z * (-xi) ** n + (n * (-xi) ** (n - 1) if n else 0.0)) * e1
            f3 = e3 * xi ** n
            f4 = xi * (w * xi ** n - (n * xi ** (n - 1) if n else 0.0)) * e3
            rows.append([f1, f2, f3, f4])
        return np.array(rows)

    d0, d1 = derivs(0.0), derivs(1.0)
    mat = np.array([3.0 * d0[1] - d0[3] / xi ** 2, -(d0[2] + xi ** 2 * d0[0]) / xi, d1[0], d1[1]])
    out = np.empty((2, 2))
    for j, load in enumerate(([-1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.0])):
        c = np.linalg.solve(mat, load)
        out[0, j] = 2.0 * xi * (d0[0] @ c)
        out[1, j] = 2.0 * xi * (-(d0[1] @ c) / xi)
    return out


def linear_coefficient() -> float:
    """β1 = −(2/π) ∫_0^∞ (M11(t) − 1) dt [-], the exact first-order coefficient of 1/f_c
    (frictionless and no-slip alike) by adaptive quadrature."""
    val = quad(lambda t: float(green_correction(t)[0]), 0.0, np.inf, epsabs=0.0, epsrel=1e-13,
               limit=200)[0]
    return -2.0 / math.pi * val


def xi_rule(size: float, panels_per_unit: float = 1.0, order: int = 16):
    """Composite Gauss–Legendre rule on [0, XI_MAX] for integrands cos/sin(ξ u), u ≤ 2 size:
    panels of width min(1, 1/size)/panels_per_unit, `order` nodes each. (nodes, weights)."""
    width = min(1.0, 1.0 / max(size, 1e-300)) / panels_per_unit
    n = math.ceil(XI_MAX / width)
    edges = np.linspace(0.0, XI_MAX, n + 1)
    g, gw = leggauss(order)
    half = 0.5 * (edges[1:] - edges[:-1])
    mid = 0.5 * (edges[1:] + edges[:-1])
    return (mid[:, None] + half[:, None] * g).ravel(), (half[:, None] * gw).ravel()


@dataclass(frozen=True)
class Punch:
    """Nyström solution of the Fredholm system at contact radius a [h] for the right-hand
    side φ-equation b(t) = 1 (flat punch, δ = 1 with E* = π) and, for the frictionless
    Hertz problem, b(t) = t² (both columns of `phi`, `chi`)."""

    radius: float
    bonded: bool
    nodes: np.ndarray
    weights: np.ndarray
    phi: np.ndarray      # (n, 2): columns b = 1, b = t²
    chi: np.ndarray      # (n, 2), zero if not bonded
    xi: np.ndarray
    xi_weights: np.ndarray
    m11: np.ndarray      # M11 − 1 at xi
    m12: np.ndarray
    m22: np.ndarray      # M22 − 1 at xi

    @property
    def inverse_compliance_factor(self) -> float:
        """1/f_c = S/(2E* a) = (1/a) ∫_0^a φ ds for δ = 1 [-]."""
        return float(self.weights @ self.phi[:, 0]) / self.radius

    def _kernels_at(self, t, derivative=False):
        """K11(t, s_n), K12(t, s_n) (or their t-derivatives) at points t [-]."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        arg = np.outer(t, self.xi)
        if derivative:
            ct, fac = -np.sin(arg) * self.xi, 2.0 / math.pi
        else:
            ct, fac = np.cos(arg), 2.0 / math.pi
        cs, ss = np.cos(np.outer(self.xi, self.nodes)), np.sin(np.outer(self.xi, self.nodes))
        wq = self.xi_weights
        k11 = fac * (ct * (wq * self.m11)) @ cs
        k12 = fac * (ct * (wq * self.m12)) @ ss
        return k11, k12

    def phi_at(self, t, column=0):
        """φ(t) by Nyström interpolation, φ = b − ∫ (K11 φ + K12 χ) ds [-]."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        k11, k12 = self._kernels_at(t)
        b = np.ones_like(t) if column == 0 else t * t
        return b - k11 @ (self.weights * self.phi[:, column]) - k12 @ (self.weights
                                                                        * self.chi[:, column])

    def dphi_at(self, t, column=0):
        """φ'(t) from the differentiated Nyström formula [-]."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        k11, k12 = self._kernels_at(t, derivative=True)
        b = np.zeros_like(t) if column == 0 else 2.0 * t
        return b - k11 @ (self.weights * self.phi[:, column]) - k12 @ (self.weights
                                                                        * self.chi[:, column])

    def surface_uz(self, r, column=0, theta_nodes: int = 48):
        """Normal surface displacement u_z(r) at r ≥ a [h], for E* = π:
        u_z = (2/π)[∫_0^a φ ds/√(r² − s²) + ∫_0^∞ ((M11 − 1) p̃ + M12 q̃) J0(ξr) dξ]. The first
        integral with φ(a) and φ'(a)(s − a) subtracted in closed form, the rest with
        s = a sin θ."""
        r = np.atleast_1d(np.asarray(r, dtype=float))
        a = self.radius
        pa, dpa = self.phi_at(a, column)[0], self.dphi_at(a, column)[0]
        g, gw = leggauss(theta_nodes)
        th = 0.25 * math.pi * (g + 1.0)
        s = a * np.sin(th)
        rem = self.phi_at(s, column) - pa - dpa * (s - a)
        out = np.empty_like(r)
        for i, ri in enumerate(r):
            asn = math.asin(min(a / ri, 1.0))
            root = math.sqrt(max(ri * ri - a * a, 0.0))
            half = pa * asn + dpa * (ri - root - a * asn)
            half += 0.25 * math.pi * np.sum(gw * rem * a * np.cos(th)
                                            / np.sqrt(ri * ri - s * s))
            out[i] = half
        pt = np.cos(np.outer(self.xi, self.nodes)) @ (self.weights * self.phi[:, column])
        qt = np.sin(np.outer(self.xi, self.nodes)) @ (self.weights * self.chi[:, column])
        corr = j0(np.outer(r, self.xi)) @ (self.xi_weights * (self.m11 * pt + self.m12 * qt))
        return 2.0 / math.pi * (out + corr)


def punch(radius: float, bonded: bool = True, nodes: int = 24, panels_per_unit: float = 1.0,
          xi_order: int = 16) -> Punch:
    """Solve the punch problem at contact radius a = radius [h] (a/h = radius), frictionless
    or no-slip, with `nodes` Gauss–Legendre nodes on [0, a] and the ξ rule of :func:`xi_rule`."""
    a = float(radius)
    xi, xw = xi_rule(a, panels_per_unit, xi_order)
    m11, m12, m22 = green_correction(xi)
    g, gw = leggauss(nodes)
    s, w = 0.5 * a * (g + 1.0), 0.5 * a * gw
    c, sn = np.cos(np.outer(xi, s)), np.sin(np.outer(xi, s))
    fac = 2.0 / math.pi
    k11 = fac * (c.T * (xw * m11)) @ c
    eye = np.eye(nodes)
    rhs = np.column_stack([np.ones(nodes), s * s])
    if bonded:
        k12 = fac * (c.T * (xw * m12)) @ sn
        k21 = fac * (sn.T * (xw * m12)) @ c
        k22 = fac * (sn.T * (xw * m22)) @ sn
        big = np.block([[eye + k11 * w, k12 * w], [k21 * w, eye + k22 * w]])
        sol = np.linalg.solve(big, np.vstack([rhs, np.zeros_like(rhs)]))
        phi, chi = sol[:nodes], sol[nodes:]
    else:
        phi = np.linalg.solve(eye + k11 * w, rhs)
        chi = np.zeros_like(phi)
    return Punch(a, bonded, s, w, phi, chi, xi, xw, m11, m12, m22)


def inverse_compliance_factor(x: float, bonded: bool = True, **kw) -> float:
    """1/f_c(x) = S/(2E* a) of the flat punch at x = a/h [-]."""
    if x == 0.0:
        return 1.0
    return punch(x, bonded, **kw).inverse_compliance_factor


def hertz_frictionless(x: float, **kw) -> float:
    """f_δ(x) = δ_H R/a² of the frictionless paraboloid at x = a/h [-]: with
    φ = δ φ_1 − φ_2/R (columns b = 1, t²), the smooth edge φ(a) = 0 gives δ = φ_2(a)/(R φ_1(a))."""
    if x == 0.0:
        return 1.0
    p = punch(x, bonded=False, **kw)
    return float(p.phi_at(x, 1)[0] / (x * x * p.phi_at(x, 0)[0]))


@dataclass(frozen=True)
class BuildUp:
    """The incremental paraboloid on [0, xmax]: δ'(a) = (2a/R) F(a), F = Σ c_j T_j(2a/xmax − 1)
    [-], and the relative least-squares residual of the Volterra equation."""

    xmax: float
    coef: np.ndarray
    residual: float

    def build_up_rate(self, x):
        """F(x) = δ_H'(a) R/(2a) [-] (1 on the half-space)."""
        return cheb.chebval(2.0 * np.asarray(x, dtype=float) / self.xmax - 1.0, self.coef)

    def displacement_factor(self, x):
        """f_δ(x) = δ_H R/a² = (2/x²) ∫_0^x u F(u) du [-] (32-point Gauss–Legendre)."""
        g, gw = leggauss(32)
        x = np.atleast_1d(np.asarray(x, dtype=float))
        out = np.empty_like(x)
        for j, xj in enumerate(x):
            u = 0.5 * xj * (g + 1.0)
            out[j] = (self.build_up_rate(0.0) if xj == 0.0
                      else np.sum(gw * u * self.build_up_rate(u)) / xj)
        return out


def hertz_incremental(xmax: float, bonded: bool = True, degree: int = 10, points: int = 20,
                      v_nodes: int = 20, **kw) -> BuildUp:
    """The paraboloid built up incrementally from punches (frictionless or no-slip) on
    [0, xmax] [h]: the Volterra equation ∫_0^a [1 − w(a; a')] 2a' F(a') da' = a²/2 collocated
    at `points` Chebyshev points a_i ∈ (0, xmax], the integral with a' = a(1 − v²) on
    `v_nodes` Gauss–Legendre nodes in v, F of degree `degree`, least squares; `kw` go to
    :func:`punch` (one punch solve per node a')."""
    k = np.arange(1, points + 1)
    a_pts = np.sort(0.5 * xmax * (1.0 - np.cos(math.pi * (k - 0.5) / points)))
    g, gw = leggauss(v_nodes)
    v, vw = 0.5 * (g + 1.0), 0.5 * gw
    mat = np.zeros((points, degree + 1))
    for i, a in enumerate(a_pts):
        ap = a * (1.0 - v * v)
        one_minus_w = np.array([1.0 - punch(r, bonded, **kw).surface_uz(a)[0] for r in ap])
        weight = vw * one_minus_w * 2.0 * ap * 2.0 * a * v   # da' = 2 a v dv
        mat[i] = weight @ cheb.chebvander(2.0 * ap / xmax - 1.0, degree)
    rhs = 0.5 * a_pts ** 2
    scale = 1.0 / rhs
    coef = np.linalg.lstsq(mat * scale[:, None], np.ones(points), rcond=None)[0]
    resid = float(np.max(np.abs((mat @ coef) * scale - 1.0)))
    return BuildUp(float(xmax), coef, resid)


def hertz_load_factor(x: float, build_up: BuildUp, bonded: bool = True, nodes: int = 24,
                      **kw) -> float:
    """P_H/(4E* a³/(3R)) = (3/x³) ∫_0^x u² g(u) F(u) du [-], from P_H' = S δ_H' with
    S = 2E* a g, g = 1/f_c of the punch (:func:`inverse_compliance_factor`)."""
    g, gw = leggauss(nodes)
    u, uw = 0.5 * x * (g + 1.0), 0.5 * x * gw
    gs = np.array([inverse_compliance_factor(ui, bonded, **kw) for ui in u])
    return float(3.0 / x ** 3 * np.sum(uw * u * u * gs * build_up.build_up_rate(u)))
