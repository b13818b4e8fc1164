"""The preload study (:mod:`vibrosweep.preload_study`) against independent values: the
small-amplitude closed form of the linearised full model, a long brute-force integration,
and a scene whose oscillation never becomes periodic."""
from __future__ import annotations

import math

import numpy as np
import pytest

from vibrosweep.companion import indentation_amplitude_ratio_with_spring
from vibrosweep.parameters import DimensionlessParameters, Protocol, Vibration
from vibrosweep.preload_study import steady_oscillation
from vibrosweep.solvers import HistoryOptions, SolverOptions, solve
from vibrosweep.status import Status

STUDY = DimensionlessParameters(k=0.0774, zeta=0.0317, v0=9.168e-4, alpha=0.531,
                                preload=-6.547, rate=-1.0)


@pytest.mark.parametrize("frequency", [1.0, 3.0, 12.0, 30.0])
def test_small_amplitudes_reach_the_linearised_closed_form(frequency):
    """X̃_b = 0.05: the crack barely moves within a period (ã_A/ā ~ 1e-7), so the contact is
    a flat punch and δ̃_A/X̃_b is the two-spring linear value. It spans 0.0013 (f̃ = 1: the
    sphere rides with the base on its own spring resonance) to 1.5 (above the contact
    resonance). Tolerance 1e-3: the nonlinear corrections are O(X̃_b ã_A) and the sampled
    extrema are good to ~(2π/256)³ ≈ 1.5e-5."""
    s = steady_oscillation(STUDY, Vibration(0.05, frequency))
    assert s.status == Status.STEADY, s.message
    assert s.radius_amplitude_ratio < 1e-5
    expected = float(indentation_amplitude_ratio_with_spring(frequency, s.mean_radius, STUDY.k,
                                                             STUDY.zeta))
    assert s.indentation_amplitude / 0.05 == pytest.approx(expected, rel=1e-3)
    assert 0.0 < s.floquet_multiplier < 1.0


def test_the_periodic_state_is_where_a_long_integration_goes():
    """X̃_b = 0.5 just above the contact resonance (f̃ = 6.5): the vibration stiffens the
    contact, ā grows from 2.546 to 2.683. The study solves for the orbit after a few hundred
    periods; brute force at rtol 1e-8 over 1500 periods (its last period average) is the
    reference. The transient has decayed by then (multiplier 0.972, 0.972^1000 ~ 1e-12)."""
    s = steady_oscillation(STUDY, Vibration(0.5, 6.5))
    assert s.status == Status.STEADY, s.message
    period = 2 * math.pi / 6.5
    n = 1500
    brute = solve(STUDY, Protocol(0.0, n * period, (n + 1) * period), Vibration(0.5, 6.5),
                  SolverOptions(method="dopri5", rtol=1e-8, atol=1e-11),
                  HistoryOptions(histories="averaged"))
    hist = brute.history
    last = np.argmin(np.abs(hist["time"] - (n - 0.5) * period))
    assert s.mean_radius == pytest.approx(hist["mean_radius"][last], rel=1e-5)
    assert s.mean_spring_force == pytest.approx(hist["mean_spring_force"][last], rel=1e-5)
    assert s.mean_radius > 2.6  # it did move: the test is not of the rest state
    assert s.periods_integrated < 1000


def test_a_modulated_oscillation_is_not_reported_as_periodic():
    """X̃_b = 2 at f̃ = 6.5: the period-averaged radius keeps oscillating slowly (measured by
    brute force: ā wanders between 3.13 and 3.17 over 6000 periods); Newton finds only an
    unstable orbit. The point must end as time_limit with NaN amplitudes, not a number."""
    s = steady_oscillation(STUDY, Vibration(2.0, 6.5), max_periods=400)
    assert s.status == Status.TIME_LIMIT
    assert "no periodic state" in s.message
    assert math.isnan(s.mean_radius) and math.isnan(s.indentation_amplitude)


def test_a_vibration_that_detaches_the_sphere_says_so():
    s = steady_oscillation(STUDY, Vibration(60.0, 8.0))
    assert s.status == Status.DETACHED_AT_ONSET
    assert math.isnan(s.radius_amplitude)
