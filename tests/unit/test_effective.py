"""The effective JKR fit (vibrosweep.effective) and its figures, on synthetic curves whose
answer is known: exact JKR curves, noisy ones (interval coverage), the window rule, the
refusals of sparse data, and the plotted data of both figures."""
from __future__ import annotations

import math

import numpy as np
import pytest

from vibrosweep import effective as eff
from vibrosweep.characterisation.fit import jkr_force  # an independent JKR implementation

R = 0.0515          # m, the rig's sphere
E_TRUE = 2.8e6      # Pa
G_TRUE = 0.236      # J/m²


def jkr_record(modulus=E_TRUE, gamma=G_TRUE, frame=0.1, duration=200.0, tail=5.0):
    """A 10 fps record of a quasi-static JKR unloading: the radius falls linearly in time from
    3 a* to a* (the pull-off, the force maximum of the stable branch), then on along the
    unstable branch for ``tail`` seconds; F from characterisation.fit.jkr_force."""
    a_star = (9 * math.pi * gamma * R ** 2 / (8 * modulus)) ** (1 / 3)   # dF/da = 0
    t = np.arange(0.0, duration + tail, frame)
    a = 3 * a_star - 2 * a_star * t / duration
    return t, a, jkr_force(a, modulus, gamma, R), a_star


def test_exact_quasi_static_jkr_curve_recovered_to_1e_6():
    """A noise-free JKR curve of known E*, Δγ through the measured-test path (window from the
    kink's end to the pull-off): both values to 1e-6 (the fit is linear least squares: it is
    exact up to rounding), the window ends at the pull-off frame."""
    t, a, f, a_star = jkr_record()
    w = eff.fit_measured(t, a, f, R, frequency=300.0)
    assert w.fit.modulus == pytest.approx(E_TRUE, rel=1e-6)
    assert w.fit.work_of_adhesion == pytest.approx(G_TRUE, rel=1e-6)
    assert w.fit.residual_rms < 1e-9 * np.abs(f).max()
    assert w.start == pytest.approx(eff.KINK_SECONDS)
    assert w.end == pytest.approx(t[np.argmax(f)])
    assert w.radius_range[1] == pytest.approx(a_star, rel=2e-3)   # the last frame before a*


def test_exact_dimensionless_curve_recovered_to_1e_6():
    """F̃ = −e ã³ + sqrt(6 e g ã³) with e = 1.3, g = 4.2: the ratios back to 1e-6."""
    a = np.linspace(4.0, 1.6, 300)
    e, g = 1.3, 4.2
    f = -e * a ** 3 + np.sqrt(6 * e * g * a ** 3)
    fit = eff.effective_jkr_fit_dimensionless(a, f)
    assert (fit.modulus, fit.work_of_adhesion) == (pytest.approx(e, rel=1e-6),
                                                   pytest.approx(g, rel=1e-6))
    assert fit.dimensionless


def test_dimensionless_and_si_forms_agree():
    """The SI fit of a curve and the dimensionless fit of the same curve in a_r and π R Δγ0
    (docs/model.md §2) give E*_eff/E* and Δγ_eff/Δγ0 alike (1e-9)."""
    e_star, g0 = 4.5e6, 0.236
    a_r = (3 * math.pi * g0 * R ** 2 / (4 * e_star)) ** (1 / 3)
    t, a, f, _ = jkr_record(modulus=5.1e6, gamma=0.9)
    si = eff.effective_jkr_fit(a, f, R)
    nd = eff.effective_jkr_fit_dimensionless(a / a_r, f / (math.pi * R * g0))
    assert nd.modulus == pytest.approx(si.modulus / e_star, rel=1e-9)
    assert nd.work_of_adhesion == pytest.approx(si.work_of_adhesion / g0, rel=1e-9)


def test_intervals_cover_the_truth_95_percent_of_the_time():
    """1 mN Gaussian load-cell noise on the exact curve, 400 seeds: each 95 % interval covers
    the truth in 0.92–0.98 of them (binomial sd 0.011 at n = 400: ±2.7 sd)."""
    t, a, f, _ = jkr_record(duration=60.0, tail=0.0)
    rng = np.random.default_rng(0)
    hits = np.zeros(2)
    n = 400
    for _ in range(n):
        fit = eff.effective_jkr_fit(a, f + rng.normal(0, 1e-3, f.size), R)
        hits += [fit.modulus_ci[0] <= E_TRUE <= fit.modulus_ci[1],
                 fit.work_of_adhesion_ci[0] <= G_TRUE <= fit.work_of_adhesion_ci[1]]
    assert np.all((0.92 <= hits / n) & (hits / n <= 0.98)), hits / n


def test_window_rule():
    """The window starts ``kink`` after the unloading start and ends at the force maximum
    after it (not at a larger force before the start)."""
    t = np.arange(0.0, 100.0, 1.0)
    f = np.where(t < 10, 50.0, np.minimum(t, 80.0) - np.maximum(t - 80, 0) * 2)
    start, end = eff.unloading_window(t, f, unloading_start=10.0, kink=5.0)
    assert (start, end) == (15.0, 80.0)
    with pytest.raises(eff.EffectiveDataError, match="nothing recorded after"):
        eff.unloading_window(t, f, unloading_start=200.0, kink=5.0)


def test_uniform_samples_are_even_in_time_and_follow_the_curve():
    """Resampled instants are a frame apart (the last one the window's end) and a smooth
    curve is reproduced by the monotone cubics to 1e-6 between uneven nodes."""
    t = np.sort(np.r_[np.linspace(0, 10, 40), np.linspace(9, 10, 200)])
    t = np.unique(t)
    times, a, f = eff.uniform_samples(t, np.cos(t / 10), np.sin(t / 10), 1.0, 9.95, 0.5)
    assert np.allclose(np.diff(times[:-1]), 0.5) and times[-1] == 9.95
    assert np.allclose(a, np.cos(times / 10), atol=1e-6)
    assert np.allclose(f, np.sin(times / 10), atol=1e-6)


def test_sparse_data_refused():
    """Fewer than MIN_WINDOW_SAMPLES frames in the window, radii changing by less than
    MIN_RADIUS_RATIO, and frames resolving the vibration are refused with the reason."""
    t, a, f, _ = jkr_record(frame=10.0)                  # 20 frames to pull-off... minus kink
    with pytest.raises(eff.EffectiveDataError, match=r"samples between the kink's end and "
                       r"the pull-off: the fit needs at least 20"):
        eff.fit_measured(t, a, f, R, frequency=300.0, kink=15.0)
    t, a, f, _ = jkr_record()
    narrow = (t > 150) & (t < 160)
    with pytest.raises(eff.EffectiveDataError, match="changes by a factor"):
        eff.fit_measured(t[narrow], a[narrow], f[narrow], R, frequency=300.0,
                         unloading_start=150.0, kink=0.0)
    with pytest.raises(eff.EffectiveDataError, match="resolve the 300 Hz vibration"):
        eff.fit_measured(np.arange(0, 1, 1e-3), np.linspace(2e-3, 1e-3, 1000),
                         np.linspace(0, 1, 1000), R, frequency=300.0)


def test_non_jkr_curve_is_an_error():
    """A force that falls as the radius falls (the other sign convention) gives a negative
    adhesion coefficient: refused, not reported."""
    t, a, f, _ = jkr_record(tail=0.0)
    with pytest.raises(eff.EffectiveDataError, match="not JKR-like"):
        eff.effective_jkr_fit(a, -f - 1.0, R)


# ------------------------------------------------------------------------------ figures
def _map_of(fits):
    """An EffectiveMap on amplitude_um × frequency_Hz from {(amp, freq): (e, g)}."""
    amps = sorted({k[0] for k in fits})
    freqs = sorted({k[1] for k in fits})
    points = []
    for i, x in enumerate(amps):
        for j, fr in enumerate(freqs):
            e, g = fits[(x, fr)]
            fit = eff.EffectiveFit(e, g, (e * 0.99, e * 1.01), (g * 0.98, g * 1.02), 0.1, 50,
                                   True)
            points.append(eff.PointFit((i, j), {"amplitude_um": x, "frequency_Hz": fr},
                                       eff.WindowFit(fit, 50.0, 900.0, (3.0, 1.5)), "fitted",
                                       0.0, 4.5e6, 0.236, 0.038, 0.0142, 6.9e-4))
    return eff.EffectiveMap("m.h5", True, ("amplitude_um", "frequency_Hz"),
                            {"amplitude_um": np.array(amps), "frequency_Hz": np.array(freqs)},
                            tuple(points), {"amplitude_um": "amplitude",
                                            "frequency_Hz": "frequency"})


def test_effective_figure_plots_the_fitted_values():
    """Each frequency's model line carries the fitted E*_eff [MPa] and Δγ_eff [mJ/m²] at its
    amplitudes (ratios × the model's 4.5 MPa and 236 mJ/m²); measured tests are their own
    series; the model's input E* is the dashed reference."""
    pytest.importorskip("matplotlib")
    from vibrosweep.effective_plots import effective_figure
    fits = {(0.0, 200.0): (1.1, 1.5), (40.0, 200.0): (1.2, 5.0),
            (0.0, 300.0): (1.1, 1.5), (40.0, 300.0): (1.3, 4.0)}
    spec = type("S", (), {"id": "m1"})()
    test = eff.VibratingTest(spec, 40e-6, 300.0, 0.0, None)
    mfit = eff.EffectiveFit(5.5e6, 1.0, (5.4e6, 5.6e6), (0.9, 1.1), 1e-3, 100)
    measured = [eff.MeasuredFit(test, eff.WindowFit(mfit, 1.0, 200.0, (3e-3, 1e-3)))]
    fig = effective_figure(_map_of(fits), measured)
    lines = {ln.get_gid(): ln for ax in fig.axes for ln in ax.lines if ln.get_gid()}
    m300 = lines["model:modulus_MPa:300"]
    assert list(m300.get_xdata()) == [0.0, 40.0]
    assert np.allclose(m300.get_ydata(), [1.1 * 4.5, 1.3 * 4.5])
    assert np.allclose(lines["model:work_of_adhesion_mJ_per_m2:200"].get_ydata(),
                       [1.5 * 236, 5.0 * 236])
    assert np.allclose(lines["measured:modulus_MPa:300"].get_ydata(), [5.5])
    assert np.allclose(lines["measured:work_of_adhesion_mJ_per_m2:300"].get_ydata(), [1000.0])
    # same colour for the same frequency, model and measured
    assert m300.get_color() == lines["measured:modulus_MPa:300"].get_color()
    refs = [ln for ln in fig.axes[0].lines if ln.get_linestyle() == "--"]
    assert refs and np.allclose(refs[0].get_ydata(), 4.5)


def test_parity_figure_plots_measured_against_predicted():
    """One point per condition at (predicted, measured), a 1:1 line through the axes' corners,
    colour by frequency and marker by amplitude."""
    pytest.importorskip("matplotlib")
    from vibrosweep.effective_plots import parity_figure
    c = eff.PullOffComparison(np.array([20.0, 40.0, 20.0]), np.array([200.0, 200.0, 300.0]),
                              np.array([140.0, 300.0, 120.0]), np.array([10.0, np.nan, 8.0]),
                              np.array([132.0, 312.0, 126.0]), "po.csv")
    fig = parity_figure(c)
    ax = fig.axes[0]
    pts = {ln.get_gid(): ln for ln in ax.lines if (ln.get_gid() or "").startswith("parity:")}
    for a, f, x, y in zip(c.amplitude_um, c.frequency_Hz, c.predicted_mN, c.measured_mN):
        ln = pts[f"parity:{a:g}:{f:g}"]
        assert (ln.get_xdata()[0], ln.get_ydata()[0]) == (x, y)
    assert pts["parity:20:200"].get_color() == pts["parity:40:200"].get_color()
    assert pts["parity:20:200"].get_color() != pts["parity:20:300"].get_color()
    assert pts["parity:20:200"].get_marker() == pts["parity:20:300"].get_marker()
    assert pts["parity:20:200"].get_marker() != pts["parity:40:200"].get_marker()
    one = pts["parity:1:1"]
    assert np.allclose(one.get_xdata(), one.get_ydata())
    assert one.get_xdata()[0] <= 120.0 and one.get_xdata()[1] >= 312.0
