"""Companion models (docs/model.md §4) against closed forms, limits and the full model.

The high-frequency model is checked against the quasi-static JKR limit (no vibration, slow
unloading: pull-off → 3/2 with the Gent–Schultz scaling |r̃|^α), LSODA against Radau, and
against the full model (:func:`vibrosweep.solvers.solve`) as the frequency grows — see
``test_high_frequency_model_converges_to_the_full_model`` for what converges and what does not.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from vibrosweep import companion as cm
from vibrosweep import physics as ph
from vibrosweep.parameters import DimensionlessParameters, Protocol, Vibration
from vibrosweep.solvers import HistoryOptions, SolverOptions, solve
from vibrosweep.status import Status

STUDY = DimensionlessParameters(k=0.0774, zeta=0.0317, v0=9.168e-4, alpha=0.531,
                                preload=-6.547, rate=-1.0)
PROTOCOL = Protocol(vibration_on=5.0, unloading_start=20.0)


# ============================================================================ Shui et al.
@pytest.mark.parametrize("frequency", [1.0, 16.62, 60.0])
def test_shui_without_vibration_is_the_jkr_pull_off_three_halves(frequency):
    value, radius = cm.shui_pull_off(0.0, frequency, 0.0774, 0.0317, full_output=True)
    assert value == pytest.approx(1.5, abs=1e-12)
    assert radius == pytest.approx(ph.JKR_PULL_OFF_RADIUS, rel=1e-6)
    assert cm.shui_mean_force(radius, 0.0, frequency, 0.0774, 0.0317) == pytest.approx(
        float(ph.jkr_force(radius)), rel=1e-14)


@pytest.mark.parametrize("amplitude, frequency, k, zeta", [
    (2.0, 30.0, 0.0774, 0.0317), (8.0, 16.62, 0.0774, 0.0317), (0.5, 6.0, 0.0774, 0.0317),
    (4.0, 25.0, 0.5, 0.2), (1e-3, 60.0, 0.0774, 0.0317),
])
def test_shui_pull_off_is_the_brute_force_maximum(amplitude, frequency, k, zeta):
    value, radius = cm.shui_pull_off(amplitude, frequency, k, zeta, full_output=True)
    # brute force: 2e6 radii, half of them across the resonance peak
    a_hi = max(3.0, (2 * cm.shui_large_amplitude_estimate(amplitude, frequency, k, zeta)
                     + 3) ** (1 / 3))
    res = 2 * k / 3 * frequency ** 2
    grid = np.concatenate([np.linspace(1e-6, a_hi, 1_000_001),
                           np.linspace(res * 0.98, min(res * 1.02, a_hi), 1_000_001)])
    brute = cm.shui_mean_force(grid, amplitude, frequency, k, zeta)
    assert value >= brute.max() - 1e-12 * abs(value)
    assert value == pytest.approx(brute.max(), rel=1e-7)
    assert cm.shui_mean_force(radius, amplitude, frequency, k, zeta) == pytest.approx(value,
                                                                                     rel=1e-14)


@pytest.mark.parametrize("frequency, k, zeta", [(30.0, 0.0774, 0.0317), (6.0, 0.3, 0.1),
                                                (120.0, 0.0774, 0.0317)])
def test_large_amplitude_estimate_is_the_maximum_of_the_vibration_term(frequency, k, zeta):
    # the formula as written equals max over ā of the vibration term, found directly
    amplitude = 3.0
    res = 2 * k / 3 * (frequency ** 2 + 4 * zeta ** 2)  # where d/dā of the term vanishes
    a = np.linspace(res * 0.9, res * 1.1, 2_000_001)
    direct = cm.shui_vibration_term(a, amplitude, frequency, k, zeta).max()
    estimate = cm.shui_large_amplitude_estimate(amplitude, frequency, k, zeta)
    assert estimate == pytest.approx(
        amplitude * k * frequency ** 2 * math.sqrt(1 + (frequency / (2 * zeta)) ** 2), rel=1e-14)
    assert estimate == pytest.approx(direct, rel=1e-9)
    assert float(cm.shui_vibration_term(res, amplitude, frequency, k, zeta)) == pytest.approx(
        estimate, rel=1e-12)


def test_shui_pull_off_tends_to_the_large_amplitude_estimate():
    k, zeta, f = 0.0774, 0.0317, 30.0
    amplitudes = np.array([1.0, 10.0, 100.0, 1000.0])
    gaps = np.array([1 - cm.shui_pull_off(x, f, k, zeta)
                     / cm.shui_large_amplitude_estimate(x, f, k, zeta) for x in amplitudes])
    assert np.all(gaps > 0) and np.all(np.diff(gaps) < 0)
    # what is left is the Hertz term at the resonance radius, ā_res³ / estimate ∝ 1/X̃_b
    a_res = 2 * k / 3 * f ** 2
    np.testing.assert_allclose(gaps[2:], a_res ** 3 / cm.shui_large_amplitude_estimate(
        amplitudes[2:], f, k, zeta), rtol=0.05)


def test_shui_without_damping_is_unbounded_and_refuses_bad_input():
    assert cm.shui_pull_off(1.0, 30.0, 0.0774, 0.0) == math.inf
    assert cm.shui_pull_off(0.0, 30.0, 0.0774, 0.0) == pytest.approx(1.5, abs=1e-12)
    with pytest.raises(ValueError, match="amplitude >= 0"):
        cm.shui_pull_off(-1.0, 30.0, 0.0774, 0.0317)


# ============================================================================ linear resonance
def test_amplitude_ratio_limits_and_resonance_peak():
    abar, k, zeta = 2.5, 0.0774, 0.0317
    fnc = float(cm.resonance_frequency(abar, k))
    zc = zeta / fnc
    ratio = lambda q: float(cm.indentation_amplitude_ratio(q * fnc, abar, k, zeta))
    assert ratio(1e4) == pytest.approx(1.0, abs=1e-7)  # far above: the sphere stands still
    assert ratio(1e-3) == pytest.approx(1e-6, rel=1e-5)  # far below: ~q², rides with the base
    assert ratio(1.0) == pytest.approx(1 / (2 * zc), rel=1e-12)
    q = np.linspace(0.9, 1.1, 200_001)
    r = cm.indentation_amplitude_ratio(q * fnc, abar, k, zeta)
    # closed forms of base excitation: peak at q = 1/sqrt(1 − 2ζ_c²), 1/(2ζ_c sqrt(1 − ζ_c²))
    assert q[r.argmax()] == pytest.approx(1 / math.sqrt(1 - 2 * zc ** 2), abs=2e-6)
    assert r.max() == pytest.approx(1 / (2 * zc * math.sqrt(1 - zc ** 2)), rel=1e-9)


def test_resonance_frequency_uses_the_jkr_or_flat_punch_stiffness():
    abar, k = np.array([1.5, 2.5, 10.0]), 0.0774
    np.testing.assert_allclose(cm.resonance_frequency(abar, k),
                               np.sqrt(ph.jkr_contact_stiffness(abar) / k), rtol=1e-14)
    np.testing.assert_allclose(cm.resonance_frequency(abar, k, flat_punch=True),
                               np.sqrt(1.5 * abar / k), rtol=1e-14)
    # the study's preload radius: the 6.19 the solvers' "auto" rule uses
    from vibrosweep.solvers import contact_resonance
    a0 = ph.equilibrium_radius(STUDY.preload)
    assert float(cm.resonance_frequency(a0, STUDY.k)) == pytest.approx(
        contact_resonance(STUDY), rel=1e-14)
    # the branch unstable under force control (ā ≤ ã*) has no resonance
    assert np.all(np.isnan(cm.resonance_frequency([0.3, 0.8, ph.JKR_PULL_OFF_RADIUS], k)))
    assert np.isfinite(cm.resonance_frequency(0.3, k, flat_punch=True))


def test_flat_punch_and_jkr_stiffness_converge_for_large_radii():
    a = np.array([10.0, 100.0, 1e4])
    err = np.abs(cm.contact_stiffness_flat_punch(a) / ph.jkr_contact_stiffness(a) - 1)
    assert np.all(np.diff(err) < 0)
    # the JKR correction is O(ā^(-3/2)): k̃_c = (3/2) ā (1 − (3/4)sqrt(6) ā^(-3/2)) / (1 − ...)
    np.testing.assert_allclose(err * a ** 1.5, err[-1] * a[-1] ** 1.5, rtol=0.05)
    assert err[-1] < 1e-5


def test_reference_curves_are_jkr_and_hertz():
    a = np.linspace(0.2, 4.0, 50)
    d, f = cm.jkr_curve(a)
    np.testing.assert_allclose(ph.work_of_adhesion_ratio(a, d), 1.0, rtol=1e-12)
    assert f.max() <= 1.5
    dh, fh = cm.hertz_curve(a)
    np.testing.assert_allclose(dh, a ** 2)
    np.testing.assert_allclose(fh, -a ** 3)


# ============================================================================ high frequency
def test_high_frequency_rhs_is_the_gent_schultz_law_and_nan_outside_the_domain():
    vib, delta0 = Vibration(2.0, 30.0), 1.0
    for t, a in [(1.0, 2.0), (7.3, 2.5), (25.0, 1.2)]:
        d = cm.high_frequency_indentation(t, STUDY, vib, PROTOCOL, delta0)
        expect = ph.crack_growth_rate(ph.work_of_adhesion_ratio(a, d), STUDY.v0, STUDY.alpha)
        assert cm.high_frequency_rhs(t, [a], STUDY, vib, PROTOCOL, delta0)[0] == pytest.approx(
            float(expect), rel=1e-13)
    # the indentation of docs/model.md §4.1 at a few times
    assert cm.high_frequency_indentation(4.0, STUDY, vib, PROTOCOL, delta0) == delta0
    assert cm.high_frequency_indentation(25.0, STUDY, vib, PROTOCOL, delta0) == pytest.approx(
        delta0 + STUDY.rate * 5.0 + 2.0 * math.sin(30.0 * 20.0), rel=1e-14)
    # a² − δ ≤ 0 and ã ≤ 0 are outside the physical branch: NaN, never a projected rate
    assert math.isnan(cm.high_frequency_rhs(1.0, [1.0], STUDY, vib, PROTOCOL, 1.0)[0])
    assert math.isnan(cm.high_frequency_rhs(1.0, [0.5], STUDY, vib, PROTOCOL, 1.0)[0])
    assert math.isnan(cm.high_frequency_rhs(1.0, [-0.1], STUDY, vib, PROTOCOL, -1.0)[0])


def test_high_frequency_jacobian_matches_finite_differences():
    vib = Vibration(2.0, 30.0)
    rhs, jac = cm._augmented_system(STUDY, vib, PROTOCOL, 3.87, None)
    for t, a in [(6.0, 2.6), (6.05, 2.4), (21.0, 2.0), (22.0, 3.5)]:
        y = np.array([a, 0.0, 0.0])
        h = 1e-7 * a
        fd = (rhs(t, y + [h, 0, 0]) - rhs(t, y - [h, 0, 0])) / (2 * h)
        np.testing.assert_allclose(jac(t, y)[:, 0], fd, rtol=1e-6, atol=1e-12)


def test_high_frequency_without_vibration_tends_to_the_jkr_pull_off():
    """Large ṽ0, slower and slower unloading: G → 1, the pull-off → 3/2 (the displacement-
    controlled JKR curve has the same force maximum) and P − 3/2 ∝ |r̃|^α (Gent–Schultz)."""
    excess = []
    for rate in (-1e-1, -1e-2, -1e-3):
        params = DimensionlessParameters(k=0.0774, zeta=0.0317, v0=100.0, alpha=0.531,
                                         preload=-6.547, rate=rate)
        res = cm.solve_high_frequency(params, Protocol(0.0, 1.0), Vibration(0.0, 1.0))
        assert res.status == Status.DETACHED, res.message
        assert res.abar_at_pull_off == pytest.approx(ph.JKR_PULL_OFF_RADIUS, rel=5e-3)
        excess.append(res.pull_off - 1.5)
    print("pull-off - 3/2 at rates 1e-1, 1e-2, 1e-3:", excess)
    assert 0 < excess[-1] < 3e-3
    slopes = np.diff(np.log10(excess)) / -1.0
    np.testing.assert_allclose(slopes, 0.531, rtol=0.01)


def test_high_frequency_lsoda_agrees_with_radau():
    params = DimensionlessParameters(**{**STUDY.__dict__, "rate": -3.0})
    protocol = Protocol(0.0, 0.5)
    lsoda = cm.solve_high_frequency(params, protocol, Vibration(2.0, 10.0))
    radau = cm.solve_high_frequency(params, protocol, Vibration(2.0, 10.0), method="Radau")
    assert lsoda.status == radau.status == Status.DETACHED
    assert (lsoda.method, radau.method) == ("LSODA", "Radau")
    assert lsoda.pull_off == pytest.approx(radau.pull_off, rel=1e-6)
    assert lsoda.t_detach == pytest.approx(radau.t_detach, rel=1e-6)
    # the moving average on the grid agrees with the dense quadrature of F_c
    dense, period = lsoda.dense, 2 * math.pi / 10.0
    t = lsoda.t_pull_off
    s = np.linspace(t - period, t, 20001)
    a = dense(s)[0]
    d = np.array([cm.high_frequency_indentation(x, params, Vibration(2.0, 10.0), protocol,
                                                ph.initial_state(params).indentation)
                  for x in s])
    fc = ph.contact_force(a, d)
    assert np.trapezoid(fc, s) / period == pytest.approx(lsoda.pull_off, rel=1e-6)


def test_high_frequency_statuses_onset_time_limit_and_fallback():
    onset = cm.solve_high_frequency(STUDY, PROTOCOL, Vibration(100.0, 30.0))
    assert onset.status == Status.DETACHED_AT_ONSET
    assert math.isnan(onset.pull_off) and onset.t_detach < PROTOCOL.unloading_start
    limit = cm.solve_high_frequency(STUDY, Protocol(0.0, 2.0, t_end=3.0), Vibration(2.0, 30.0))
    assert limit.status == Status.TIME_LIMIT and math.isnan(limit.pull_off)
    assert "still in contact" in limit.message
    with pytest.raises(ValueError, match="points_per_period"):
        cm.solve_high_frequency(STUDY, PROTOCOL, Vibration(2.0, 30.0), points_per_period=10)
    with pytest.raises(ValueError, match="method"):
        cm.solve_high_frequency(STUDY, PROTOCOL, Vibration(2.0, 30.0), method="RK45")


def test_a_state_outside_the_domain_is_rejected_by_radau_and_abandons_lsoda(monkeypatch):
    """A trial state with a² − δ ≤ 0 (simulated: one NaN from the 200th evaluation of each
    attempt) ends the LSODA attempt, which would accept it, and Radau rejects that step and
    carries on to the same answer."""
    original = cm._augmented_system

    def one_nan(*args):
        rhs, jac = original(*args)
        calls = [0]

        def rhs_with_a_nan(t, y):
            calls[0] += 1
            return np.full(3, np.nan) if calls[0] == 200 else rhs(t, y)

        return rhs_with_a_nan, jac

    fast = DimensionlessParameters(**{**STUDY.__dict__, "rate": -3.0})
    protocol, vib = Protocol(0.0, 0.5), Vibration(2.0, 10.0)
    clean = cm.solve_high_frequency(fast, protocol, vib)
    monkeypatch.setattr(cm, "_augmented_system", one_nan)
    res = cm.solve_high_frequency(fast, protocol, vib)
    assert res.method == "Radau"
    assert "LSODA evaluated the state outside the physical domain" in res.message
    assert "solved again with Radau" in res.message
    assert res.status == Status.DETACHED
    assert res.pull_off == pytest.approx(clean.pull_off, rel=1e-6)


def test_period_moving_average_of_a_known_signal():
    t = np.linspace(0.0, 10.0, 100001)
    y = 3.0 + np.sin(2 * math.pi * t) + 0.5 * t
    ends = np.array([2.0, 5.5, 9.0])
    np.testing.assert_allclose(cm.period_moving_average(t, y, 1.0, ends), 3.0 + 0.5 * (ends - 0.5),
                               rtol=1e-8)


@pytest.mark.slow
def test_high_frequency_model_converges_to_the_full_model():
    """As f̃ grows the sphere stops oscillating, which is the one assumption of the high-
    frequency model (δ̃ = mean path + x̃_b). The study rig is force-controlled through a soft
    spring (k̃ = 0.0774 ≪ k̃_c ≈ 3), so its mean indentation is not δ̃0 + r̃ (t̃ − t̃_u): the
    model is driven with the full model's own mean path (period-averaged x̃ of a raw history)
    and compared on the pull-off of the period-averaged CONTACT force (the spring's average
    differs from it by k̃·mean(x̃'' + 2ζx̃') near detachment, about 0.5 % here, at any f̃).

    Measured (X̃_b = 2, rtol 1e-6): relative differences 3.5e-2, 7.9e-3, 1.6e-3 at
    f̃ = 30, 60, 120 — a factor 4.4 and 4.9 per doubling, the 1/f̃² of the sphere's residual
    oscillation. Asserted: monotone, at least a factor 3 per doubling, below 3e-3 at 120.

    The model as docs/model.md §4.1 writes it (mean indentation moved at r̃, as if the spring were
    rigid) unloads about 40× faster in force and is printed for the record: 21.26 at every
    f̃ against the full model's 7.7–7.8 — it converges in f̃, to a different (displacement-
    controlled) test.
    """
    d0 = ph.initial_state(STUDY).indentation
    rel, literal = [], []
    for f in (30.0, 60.0, 120.0):
        vib = Vibration(2.0, f)
        full = solve(STUDY, PROTOCOL, vib, SolverOptions(method="dopri5", rtol=1e-9, atol=1e-12,
                                                         error_estimate=False),
                     HistoryOptions("raw", raw_stride=1, raw_max_samples=10 ** 7))
        assert full.status == Status.DETACHED
        h = full.history
        ends = np.arange(PROTOCOL.vibration_on + vib.period, h["time"][-1], vib.period / 64)
        full_fc = cm.period_moving_average(h["time"], ph.contact_force(h["radius"],
                                                                       h["indentation"]),
                                           vib.period, ends).max()
        driven = cm.solve_high_frequency(
            STUDY, PROTOCOL, vib, rtol=1e-6,
            mean_indentation=cm.mean_indentation_from_history(h["time"], h["position"], vib,
                                                              PROTOCOL, d0))
        assert driven.status == Status.DETACHED
        rel.append(abs(driven.pull_off - full_fc) / full_fc)
        lit = cm.solve_high_frequency(STUDY, PROTOCOL, vib, rtol=1e-6)
        literal.append(lit.pull_off)
        print(f"f={f:g}: full <F_k> {full.pull_off:.6f}, full <F_c> {full_fc:.6f}, "
              f"driven high-frequency {driven.pull_off:.6f} (rel {rel[-1]:.2e}), "
              f"literal high-frequency {lit.pull_off:.6f}")
    assert rel[0] > rel[1] > rel[2]
    assert rel[0] / rel[1] > 3 and rel[1] / rel[2] > 3
    assert rel[2] < 3e-3
    # the literal model: converged in f̃, but displacement-controlled, not this rig's limit
    assert abs(literal[2] / literal[1] - 1) < 1e-3
    assert literal[2] > 2 * full.pull_off


def test_a_high_frequency_result_is_a_frozen_dataclass_with_the_point_result_names():
    import dataclasses

    from vibrosweep.solvers import PointResult
    res = cm.solve_high_frequency(STUDY, Protocol(0.0, 1.0), Vibration(0.0, 1.0))
    assert isinstance(res, cm.HighFrequencyResult) and dataclasses.is_dataclass(res)
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.pull_off = 0.0
    shared = {f.name for f in dataclasses.fields(PointResult)} & {
        f.name for f in dataclasses.fields(res)}
    assert {"status", "message", "pull_off", "t_pull_off", "abar_at_pull_off", "t_detach",
            "abar_before_unload", "fbar_before_unload", "n_rhs", "n_steps"} <= shared
    assert res.status == Status.DETACHED and res.pull_off == res.peak_mean_force
    # detached: ã reached 1e-3, or would vanish within VANISH_FRACTION once below 0.05
    assert res.dense is not None and res.dense(res.t_detach)[0] < 0.05
