"""Dimensionless physics of the vibroadhesion model (docs/model.md §3), as plain NumPy functions.

Every quantity here is dimensionless (docs/model.md §2): radius ã = a/a_r, indentation δ̃ = δ/δ_r,
force F̃ = F/(π R Δγ0), time t̃ = ω_n t. Forces are positive when adhesive (pulling the sphere
into the substrate) and negative when compressive.

These functions are the reference implementation: the compiled kernel (:mod:`vibrosweep.kernel`)
repeats the right-hand side in numba and is tested against :func:`full_model_rhs`; the
Gent–Schultz law itself (:func:`gent_schultz_rate`, :func:`gent_schultz_slope`) is written
once, here, and compiled by the kernel as it is.

The contact relations take an optional ``inv_thickness`` λ = a_r/h [-]: 0 (the default) is the
half-space of docs/model.md §3, computed exactly as before; λ > 0 a bonded incompressible layer
of thickness h̃ = 1/λ, whose relations live in :mod:`vibrosweep.layer`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import layer as _layer
from .parameters import DimensionlessParameters, Protocol, Vibration

#: JKR force at zero indentation; the equation of motion is written about that position.
ZERO_INDENTATION_FORCE = 4.0 / 3.0

#: Radius at the maximum of the quasi-static JKR force curve, ã* = (sqrt(6)/2)^(2/3).
JKR_PULL_OFF_RADIUS = (np.sqrt(6.0) / 2.0) ** (2.0 / 3.0)


def _on_layer(function, *args):
    """``function`` (a scalar function of :mod:`vibrosweep.layer`) element by element."""
    return np.vectorize(function, otypes=[float])(*args)


def work_of_adhesion_ratio(radius, indentation, inv_thickness=0.0):
    """Work of adhesion that JKR needs at (ã, δ̃), G = Δγ_eff/Δγ0 [-].

    G = 3/(8 ã) · (ã² − δ̃)²   (docs/model.md §3). The physical branch has ã² − δ̃ > 0.
    On a layer λ = a_r/h > 0: G = 3 q(λã) (δ̃_H(ã) − δ̃)²/(8 ã) (:mod:`vibrosweep.layer`).
    """
    if inv_thickness:
        return _on_layer(lambda a, d: _layer.layer_contact(a, d, inv_thickness)[1],
                         radius, indentation)
    radius = np.asarray(radius, dtype=float)
    return 3.0 / (8.0 * radius) * (radius ** 2 - indentation) ** 2


def contact_force(radius, indentation, inv_thickness=0.0):
    """JKR contact force F̃_c = −ã³ + (3/2) ã (ã² − δ̃) [-], positive when adhesive.

    On a layer λ > 0: F̃_c = −F̃_H(ã) + (3/2) ã g(λã) (δ̃_H(ã) − δ̃) (:mod:`vibrosweep.layer`).
    """
    if inv_thickness:
        return _on_layer(lambda a, d: _layer.layer_contact(a, d, inv_thickness)[2],
                         radius, indentation)
    radius = np.asarray(radius, dtype=float)
    return -radius ** 3 + 1.5 * radius * (radius ** 2 - indentation)


def jkr_force(radius, work_ratio=1.0, inv_thickness=0.0):
    """Contact force on the JKR curve at work ratio G: F̃ = −ã³ + sqrt(6 ã³ G) [-]
    (on a layer λ > 0: :func:`vibrosweep.layer.jkr_point`)."""
    if inv_thickness:
        return _on_layer(lambda a, g: _layer.jkr_point(a, g, inv_thickness)[1],
                         radius, work_ratio)
    radius = np.asarray(radius, dtype=float)
    return -radius ** 3 + np.sqrt(6.0 * radius ** 3 * work_ratio)


def jkr_indentation(radius, work_ratio=1.0, inv_thickness=0.0):
    """Indentation on the JKR curve at work ratio G: δ̃ = ã² − sqrt(8 ã G / 3) [-].

    With G = 1 this is docs/model.md's δ̃0 = ã² − (2/3) sqrt(6 ã). On a layer λ > 0:
    δ̃ = δ̃_H(ã) − sqrt(8 ã G/(3 q(λã))) (:func:`vibrosweep.layer.jkr_point`).
    """
    if inv_thickness:
        return _on_layer(lambda a, g: _layer.jkr_point(a, g, inv_thickness)[0],
                         radius, work_ratio)
    radius = np.asarray(radius, dtype=float)
    return radius ** 2 - np.sqrt(8.0 * radius * work_ratio / 3.0)


def hertz_force(radius):
    """Hertz contact force F̃ = −ã³ (δ̃ = ã²) [-]."""
    return -np.asarray(radius, dtype=float) ** 3


def jkr_contact_stiffness(radius, inv_thickness=0.0):
    """Contact stiffness along the quasi-static JKR curve, k̃_c = −dF̃_c/dδ̃ at G = 1 [-].

    On G = 1, F̃ = −ã³ + sqrt(6) ã^(3/2) and δ̃ = ã² − sqrt(8/3) ã^(1/2), so
    k̃_c = −(dF̃/dã)/(dδ̃/dã) = (3ã² − (3/2) sqrt(6) ã^(1/2)) / (2ã − sqrt(2/3) ã^(−1/2)).
    Positive (a restoring stiffness) on the stable branch ã > ã*; for large ã it tends to the
    flat-punch value (3/2) ã of docs/model.md §4.2. On a layer λ > 0 the same ratio of the
    slopes along G = 1 (:func:`vibrosweep.layer.jkr_slopes`).
    """
    if inv_thickness:
        def stiffness(a):
            dd, df = _layer.jkr_slopes(a, 1.0, inv_thickness)
            return -df / dd
        return _on_layer(stiffness, radius)
    a = np.asarray(radius, dtype=float)
    dF = -3.0 * a ** 2 + 1.5 * np.sqrt(6.0) * np.sqrt(a)
    dd = 2.0 * a - np.sqrt(2.0 / 3.0) / np.sqrt(a)
    return -dF / dd


def gent_schultz_rate(work_ratio: float, v0: float, inv_alpha: float) -> float:
    """Rate of change of the contact radius from the Gent–Schultz law, dã/dt̃ [-], at one G.

    The effective work of adhesion is Δγ_eff = Δγ0 (1 + |v/ṽ0|^α) for an opening crack and
    Δγ0 / (1 + |v/ṽ0|^α) for a closing one, with crack speed v = −dã/dt̃ (docs/model.md §3).
    Solved for the speed, with G = Δγ_eff/Δγ0::

        dã/dt̃ = −ṽ0 (G − 1)^(1/α)     if G > 1   (crack opens, contact shrinks)
        dã/dt̃ = +ṽ0 (1/G − 1)^(1/α)   if G < 1   (crack closes, contact grows)
        dã/dt̃ = 0                     if G = 1 (and for G = NaN)

    Plain scalar arithmetic, so that the compiled kernel wraps this very function with
    ``numba.njit`` (:data:`vibrosweep.kernel.gent_schultz_rate`) and the companion models
    call it as it is: the law is written here once. ``1/α`` is passed, not α, because the
    kernel stores it so.

    Parameters
    ----------
    work_ratio : float  [-]   G = Δγ_eff/Δγ0 > 0 (G = 0 divides by zero)
    v0 : float  [-]           ṽ0 = v0 / (a_r ω_n), the crack-speed scale
    inv_alpha : float  [-]    1/α, with α in (0, 1] the Gent–Schultz exponent

    References
    ----------
    A. N. Gent, J. Schultz, "Effect of wetting liquids on the strength of adhesion of
    viscoelastic material", J. Adhesion 3 (1972) 281–294; docs/model.md §3.
    """
    if work_ratio > 1.0:
        return -v0 * (work_ratio - 1.0) ** inv_alpha
    if work_ratio < 1.0:
        return v0 * (1.0 / work_ratio - 1.0) ** inv_alpha
    return 0.0


def gent_schultz_slope(work_ratio: float, v0: float, inv_alpha: float) -> float:
    """Derivative of :func:`gent_schultz_rate` with respect to G, d(dã/dt̃)/dG [-].

    ::

        d(dã/dt̃)/dG = −(ṽ0/α) (G − 1)^(1/α − 1)             if G > 1
        d(dã/dt̃)/dG = −(ṽ0/α) (1/G − 1)^(1/α − 1) / G²      if G < 1

    Both branches are negative (a larger G opens the crack faster). At G = 1 the slope is
    continuous only for α = 1, where it is −ṽ0 from both sides; for α < 1 it tends to 0 and
    0 is returned (the Jacobian of the kernel's Rosenbrock step and its variational
    equations, and of the companion high-frequency model, use it). Arguments as for
    :func:`gent_schultz_rate`.
    """
    if work_ratio > 1.0:
        return -v0 * inv_alpha * (work_ratio - 1.0) ** (inv_alpha - 1.0)
    if work_ratio < 1.0:
        return (-v0 * inv_alpha * (1.0 / work_ratio - 1.0) ** (inv_alpha - 1.0)
                / (work_ratio * work_ratio))
    return -v0 * inv_alpha if inv_alpha == 1.0 else 0.0


#: Interface law codes, as the kernel's model array stores them (``kernel.M_LAW``).
LAW_CODES = {"gent_schultz": 0, "truncated": 1, "bounded": 2}
#: Kernel code (not a config law) of the truncated law's former regularisation, kept to compare
#: the exact cap with (docs/models.md; ``scripts/interface_laws.py --regularised``, the tests):
#: above G_C the opening speed rises from ṽ_C to a pole at G_pole = G_C (1 + ε), ``kernel.M_MAX_TOUGH``
#: holding G_pole (:func:`law_pole` with ``width`` ε). Law code 1 is the exact cap.
REGULARISED_TRUNCATED_CODE = 3


def truncated_toughening(speed, v0: float, alpha: float, critical_speed: float):
    """Opening-crack toughening of the truncated law, G(v) = Δγ_eff/Δγ0 [-] (Shui et al. 2020).

    G = 1 + (min(v, v_C)/v0)^α: Gent–Schultz up to the critical crack speed v_C, constant
    G_C = 1 + (v_C/v0)^α above it (the interface cannot toughen further). ``speed`` v ≥ 0
    and the speeds v0, v_C in one unit (e.g. ṽ = v/(ω_n a_r)); ``alpha`` α in (0, 1].
    """
    v = np.minimum(np.asarray(speed, dtype=float), critical_speed)
    return 1.0 + (v / v0) ** alpha


def bounded_toughening(speed, v0: float, alpha: float, max_toughening: float):
    """Opening-crack toughening of the bounded law, G(v) = Δγ_eff/Δγ0 [-].

    1/(G − 1) = 1/(v/v0)^α + 1/(Λ − 1), i.e. G = 1 + (Λ − 1) x / (Λ − 1 + x) with
    x = (v/v0)^α: the Gent–Schultz excess x and a ceiling Λ − 1 in series. At low speed
    (x ≪ Λ − 1) G = 1 + x − x²/(Λ − 1) + … (Gent–Schultz); as v → ∞, G → Λ = ``max_toughening``,
    the viscoelastic bound E∞/E0 of the toughening of a crack in a standard linear solid
    (Greenwood 2004; de Gennes 1996; Persson & Brener 2005). Λ → ∞ is Gent–Schultz.
    """
    x = (np.asarray(speed, dtype=float) / v0) ** alpha
    return 1.0 + (max_toughening - 1.0) * x / (max_toughening - 1.0 + x)


def interface_rate(work_ratio: float, v0: float, inv_alpha: float, law: float,
                   critical_speed: float, max_toughening: float) -> float:
    """dã/dt̃ [-] at one G under the interface law ``law`` (a :data:`LAW_CODES` value).

    The closing branch (G < 1) is Gent–Schultz under every law; the opening branch (G > 1)
    inverts the law's toughening G(v) for the crack speed v = −dã/dt̃:

    - 0, Gent–Schultz: :func:`gent_schultz_rate`, exactly (the default law, bit for bit).
    - 1, truncated (:func:`truncated_toughening`): v = ṽ0 (G − 1)^(1/α) up to the cap
      G_C = ``max_toughening`` = 1 + (ṽ_C/ṽ0)^α. At G_C the law gives no speed (any v ≥ ṽ_C
      has G = G_C): the crack runs as fast as the motion needs to hold G at G_C, which the
      kernel's *capped mode* imposes (``kernel.rhs``: dG/dt̃ = 0, docs/models.md). This
      function is the *free mode*: above G_C it returns −ṽ_C, the law's value at the cap,
      which a free step may see between the kernel's locations of the crossing.
    - 2, bounded (:func:`bounded_toughening`): v = ṽ0 ((G − 1)(Λ − 1)/(Λ − G))^(1/α) for
      1 < G < Λ = ``max_toughening``, a pole at Λ.
    - 3, :data:`REGULARISED_TRUNCATED_CODE` (for comparison only): the truncated law up to
      G_C = 1 + (ṽ_C/ṽ0)^α, and on G_C < G < G_pole = ``max_toughening`` the former
      regularisation v = ṽ_C (G_pole − G_C)/(G_pole − G), continuous at G_C, a pole at G_pole.

    At and above a pole (G ≥ Λ, G ≥ G_pole) no speed holds the crack: −inf is returned.
    The exact solution never gets there while shrinking the contact lowers G (the diverging
    speed keeps it out, like ã² − δ̃ → 0 on the closing side); the kernel rejects a stage
    that does, and where shrinking no longer lowers G (the fold ∂G/∂ã ≤ 0) the contact
    vanishes in finite time: detachment.

    Parameters
    ----------
    work_ratio : float  [-]      G > 0
    v0 : float  [-]              ṽ0
    inv_alpha : float  [-]       1/α
    law : float  [-]             0, 1, 2 or 3 (float: the kernel's model array holds it)
    critical_speed : float  [-]  ṽ_C = v_C/(ω_n a_r) (truncated law; else unused)
    max_toughening : float  [-]  the cap G_C (truncated), the pole Λ (bounded), G_pole (3)
    """
    # Gent–Schultz's branches are :func:`gent_schultz_rate`'s expressions, repeated (numba
    # compiles this function alone; a test checks law 0 against it bit for bit)
    if work_ratio < 1.0:
        return v0 * (1.0 / work_ratio - 1.0) ** inv_alpha
    if law == 0.0:
        if work_ratio > 1.0:
            return -v0 * (work_ratio - 1.0) ** inv_alpha
        return 0.0
    if work_ratio == 1.0 or math.isnan(work_ratio):
        return 0.0
    if law == 1.0:
        if work_ratio <= max_toughening:
            return -v0 * (work_ratio - 1.0) ** inv_alpha
        return -critical_speed
    if work_ratio >= max_toughening:
        return -np.inf
    if law == 3.0:
        g_c = 1.0 + (critical_speed / v0) ** (1.0 / inv_alpha)
        if work_ratio <= g_c:
            return -v0 * (work_ratio - 1.0) ** inv_alpha
        return -critical_speed * (max_toughening - g_c) / (max_toughening - work_ratio)
    q = (work_ratio - 1.0) * (max_toughening - 1.0) / (max_toughening - work_ratio)
    return -v0 * q ** inv_alpha


def interface_slope(work_ratio: float, v0: float, inv_alpha: float, law: float,
                    critical_speed: float, max_toughening: float) -> float:
    """d(dã/dt̃)/dG [-] of :func:`interface_rate` (same arguments)::

        truncated, G > G_C:                0 (the free mode's constant −ṽ_C)
        regularised, G_C < G < G_pole:     −ṽ_C (G_pole − G_C) / (G_pole − G)²
        bounded, 1 < G < Λ:                −(ṽ0/α) q^(1/α − 1) (Λ − 1)² / (Λ − G)²,
                                           q = (G − 1)(Λ − 1)/(Λ − G)

    Gent–Schultz's :func:`gent_schultz_slope` elsewhere below the pole; −inf at and above it.
    """
    if work_ratio < 1.0:  # gent_schultz_slope's expressions, repeated as in interface_rate
        return (-v0 * inv_alpha * (1.0 / work_ratio - 1.0) ** (inv_alpha - 1.0)
                / (work_ratio * work_ratio))
    if work_ratio == 1.0 or math.isnan(work_ratio):
        return -v0 * inv_alpha if inv_alpha == 1.0 else 0.0
    if law == 0.0:
        return -v0 * inv_alpha * (work_ratio - 1.0) ** (inv_alpha - 1.0)
    if law == 1.0:
        if work_ratio <= max_toughening:
            return -v0 * inv_alpha * (work_ratio - 1.0) ** (inv_alpha - 1.0)
        return 0.0
    if work_ratio >= max_toughening:
        return -np.inf
    if law == 3.0:
        g_c = 1.0 + (critical_speed / v0) ** (1.0 / inv_alpha)
        if work_ratio <= g_c:
            return -v0 * inv_alpha * (work_ratio - 1.0) ** (inv_alpha - 1.0)
        gap = max_toughening - work_ratio
        return -critical_speed * (max_toughening - g_c) / (gap * gap)
    gap = max_toughening - work_ratio
    q = (work_ratio - 1.0) * (max_toughening - 1.0) / gap
    return (-v0 * inv_alpha * q ** (inv_alpha - 1.0) * (max_toughening - 1.0) ** 2
            / (gap * gap))


def law_pole(law: str, v0: float, alpha: float, critical_speed: float | None,
             max_toughening: float | None, width: float = 0.0) -> float:
    """The largest G the opening toughening of ``law`` reaches [-] (the ``max_toughening``
    argument of :func:`interface_rate`): inf for Gent–Schultz, the cap G_C = 1 + (ṽ_C/ṽ0)^α
    for the truncated law, the pole Λ for the bounded law. With ``width`` ε > 0 the truncated
    law's former regularisation's pole G_C (1 + ε) (law code :data:`REGULARISED_TRUNCATED_CODE`)."""
    if law == "truncated":
        return (1.0 + (critical_speed / v0) ** alpha) * (1.0 + width)
    if law == "bounded":
        return float(max_toughening)
    return math.inf


def crack_growth_rate(work_ratio, v0, alpha):
    """:func:`gent_schultz_rate` element by element, for arrays of G: dã/dt̃ [-].

    Parameters
    ----------
    work_ratio : array_like  [-]   G = Δγ_eff/Δγ0 > 0 (G = 0 gives ±inf, not an error)
    v0 : float  [-]                ṽ0
    alpha : float  [-]             α (not 1/α)

    Returns
    -------
    ndarray of the shape of ``work_ratio``  [-]
    """
    g = np.asarray(work_ratio, dtype=float)
    inv_alpha = 1.0 / alpha
    # elements are NumPy scalars: G = 0 and overflow give inf (silenced) as NumPy would
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        rates = [gent_schultz_rate(value, v0, inv_alpha) for value in g.reshape(-1)]
    return np.array(rates, dtype=float).reshape(g.shape)


def equilibrium_radius(force: float, inv_thickness: float = 0.0) -> float:
    """Larger root ã0 of F̃ = −ã³ + sqrt(6 ã³): the contact radius at rest on the quasi-static
    JKR curve (G = 1) under a contact force F̃ < 3/2 [-].

    On a layer λ > 0 (:func:`layer_equilibrium_radius`) the root on the branch above the
    maximum of F̃ along G = 1."""
    if inv_thickness:
        return layer_equilibrium_radius(force, inv_thickness)
    if not force < 1.5:
        raise ValueError(f"force {force!r} has no JKR equilibrium: must be < 1.5")
    # F̃ = −u² + √6 u with u = ã^(3/2): the larger root of u² − √6 u + F̃ = 0. No
    # cancellation on this branch (both terms positive); F̃ → 3/2 merges the two roots.
    u = 0.5 * (math.sqrt(6.0) + math.sqrt(6.0 - 4.0 * force))
    return u ** (2.0 / 3.0)


def layer_pull_off_radius(inv_thickness: float) -> float:
    """Radius ã* of the maximum of F̃_c along G = 1 on a layer λ = a_r/h > 0 [-]: the root of
    dF̃/dã = 0 (:func:`vibrosweep.layer.jkr_slopes`), the stable branch's lower end."""
    from scipy.optimize import brentq
    slope = lambda a: _layer.jkr_slopes(a, 1.0, inv_thickness)[1]
    lo = 1e-3 * JKR_PULL_OFF_RADIUS
    hi = JKR_PULL_OFF_RADIUS
    while slope(hi) > 0.0:
        lo, hi = hi, 2.0 * hi
    return brentq(slope, lo, hi, xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200)


def layer_equilibrium_radius(force: float, inv_thickness: float) -> float:
    """Contact radius at rest on the layer's quasi-static JKR curve (G = 1) under a contact
    force F̃ [-]: the root above :func:`layer_pull_off_radius`. Raises ValueError when F̃ is
    not below the layer's quasi-static pull-off (the curve's maximum)."""
    from scipy.optimize import brentq
    force_at = lambda a: _layer.jkr_point(a, 1.0, inv_thickness)[1] - force
    a_star = layer_pull_off_radius(inv_thickness)
    if not force_at(a_star) > 0.0:
        raise ValueError(f"force {force!r} has no JKR equilibrium on this layer: must be < "
                         f"{force_at(a_star) + force:.6g}")
    hi = 2.0 * a_star
    while force_at(hi) > 0.0:
        hi *= 2.0
    return brentq(force_at, a_star, hi, xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200)


@dataclass(frozen=True)
class InitialState:
    """Rest on the quasi-static JKR curve at the preload (docs/model.md §3).

    Attributes
    ----------
    radius : float  [-]          ã0
    indentation : float  [-]     δ̃0 = x̃0
    spring_top : float  [-]      x̃_k0 = x̃0 − (F̃_c0 − 4/3)/k̃
    """

    radius: float
    indentation: float
    spring_top: float

    @property
    def y(self) -> np.ndarray:
        """State vector (x̃, x̃', ã) at rest."""
        return np.array([self.indentation, 0.0, self.radius])


def initial_state(params: DimensionlessParameters) -> InitialState:
    """Initial state at rest on the JKR curve (G = 1) at the preload F̃_c0 (on the layer
    λ = ``params.inverse_layer_thickness`` when it is > 0)."""
    lam = params.inverse_layer_thickness
    a0 = equilibrium_radius(params.preload, lam)
    d0 = float(jkr_indentation(a0, 1.0, lam))
    return InitialState(radius=a0, indentation=d0,
                        spring_top=d0 - (params.preload - ZERO_INDENTATION_FORCE) / params.k)


def base_position(t, vibration: Vibration, protocol: Protocol):
    """x̃_b(t̃) = X̃_b sin(f̃ (t̃ − t̃_on)) for t̃ ≥ t̃_on, else 0 [-]."""
    t = np.asarray(t, dtype=float)
    return np.where(t >= protocol.vibration_on,
                    vibration.amplitude * np.sin(vibration.frequency * (t - protocol.vibration_on)),
                    0.0)


def spring_top_position(t, spring_top0: float, params: DimensionlessParameters,
                        protocol: Protocol):
    """x̃_k(t̃) = x̃_k0 + r̃ (t̃ − t̃_u) for t̃ ≥ t̃_u, else x̃_k0 [-]."""
    t = np.asarray(t, dtype=float)
    return spring_top0 + params.rate * np.maximum(t - protocol.unloading_start, 0.0)


def spring_reaction(x, spring_top, k):
    """What a load cell above the spring reads, F̃_k = k̃ (x̃ − x̃_k) + 4/3 [-], + tensile."""
    return k * (np.asarray(x, dtype=float) - spring_top) + ZERO_INDENTATION_FORCE


def full_model_rhs(t: float, y, params: DimensionlessParameters, vibration: Vibration,
                   protocol: Protocol, spring_top0: float) -> np.ndarray:
    """Right-hand side of the full three-state model, d(x̃, x̃', ã)/dt̃ (docs/model.md §3).

    x̃'' + 2ζ x̃' + (x̃ − x̃_k) = (F̃_c − 4/3)/k̃ and the Gent–Schultz law for ã'.
    Plain Python, for reference and for scipy; the solver uses the compiled twin.
    """
    x, v, a = y
    delta = x + float(base_position(t, vibration, protocol))
    xk = float(spring_top_position(t, spring_top0, params, protocol))
    fc = float(contact_force(a, delta, params.inverse_layer_thickness))
    g = float(work_ratio_scalar(a, delta, params.inverse_layer_thickness))
    acc = (fc - ZERO_INDENTATION_FORCE) / params.k - 2.0 * params.zeta * v - (x - xk)
    return np.array([v, acc, gent_schultz_rate(g, params.v0, 1.0 / params.alpha)])


def work_ratio_scalar(radius: float, indentation: float, inv_thickness: float = 0.0) -> float:
    """Scalar :func:`work_of_adhesion_ratio` without array overhead."""
    if inv_thickness:
        return _layer.layer_contact(radius, indentation, inv_thickness)[1]
    return 3.0 / (8.0 * radius) * (radius * radius - indentation) ** 2
