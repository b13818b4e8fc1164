"""Each hazard of docs/model.md §3 has a defined outcome: a status, never a crash or a silent NaN."""
import math

import numpy as np
import pytest

from vibrosweep import physics as ph
from vibrosweep.kernel import A_DETACH
from vibrosweep.parameters import DimensionlessParameters, Protocol, Vibration
from vibrosweep.solvers import HistoryOptions, SolverOptions, solve
from vibrosweep.status import Status

STUDY = DimensionlessParameters(k=0.0774, zeta=0.0317, v0=9.168e-4, alpha=0.531,
                                preload=-6.547, rate=-1.0)
FAST = Protocol(vibration_on=5.0, unloading_start=20.0)


@pytest.mark.parametrize("method", ["dopri5", "rosenbrock"])
def test_no_accepted_state_leaves_the_physical_domain_in_the_stiff_closing_phase(method):
    """G → 0 as ã² → δ̃: every accepted state keeps ã² − δ̃ > 0, and the crack closes where
    G < 1 (a stage that lands outside is rejected, never projected back)."""
    res = solve(STUDY, Protocol(5.0, 15.0, t_end=18.0), Vibration(8.0, 16.62),
                SolverOptions(method=method, rtol=1e-6 if method == "dopri5" else 1e-5),
                HistoryOptions("raw", raw_stride=1, raw_max_samples=10 ** 6))
    h = res.history
    gap = h["radius"] ** 2 - h["indentation"]
    g = 3 * gap ** 2 / (8 * h["radius"])
    assert res.status == Status.TIME_LIMIT
    assert np.all(gap > 0)
    assert g.min() < 0.05  # the scene does reach the stiff closing phase
    assert res.n_rejected > 0


def test_detachment_ends_the_run_cleanly_with_a_vanishing_contact(reference_cases):
    case = reference_cases["short"]
    res = solve(DimensionlessParameters(**case["params"]), Protocol(**case["protocol"]),
                Vibration(**case["vibration"]),
                history=HistoryOptions("raw", raw_stride=1, raw_max_samples=10 ** 6))
    assert res.status == Status.DETACHED
    assert res.history["radius"][-1] <= 10 * A_DETACH
    assert res.t_detach == pytest.approx(case["t_detach"], abs=0.01)
    assert res.t_pull_off < res.t_detach and math.isfinite(res.pull_off)


def test_large_amplitude_detaches_at_vibration_onset_as_a_result():
    res = solve(STUDY, FAST, Vibration(30.0, 16.62))
    assert res.status == Status.DETACHED_AT_ONSET
    assert FAST.vibration_on < res.t_detach < FAST.unloading_start
    assert math.isnan(res.pull_off) and "before unloading" in res.message


def test_steep_rate_law_detaches_at_onset_instead_of_failing():
    """α = 0.15 makes ã' ~ (G − 1)^6.7: the contact vanishes in ~1e-13 time units. The step
    collapse there is the detachment, not a solver failure."""
    steep = DimensionlessParameters(k=0.0774, zeta=0.0317, v0=1e-2, alpha=0.15, preload=-6.547,
                                    rate=-1.0)
    res = solve(steep, Protocol(0.0, 20.0), Vibration(8.0, 16.6))
    assert res.status == Status.DETACHED_AT_ONSET


def test_time_limit_is_a_status_with_no_pull_off():
    res = solve(STUDY, Protocol(5.0, 20.0, t_end=30.0), Vibration(8.0, 16.62))
    assert res.status == Status.TIME_LIMIT and res.t_final == 30.0
    assert math.isnan(res.pull_off) and math.isfinite(res.peak_mean_force)


def test_wall_clock_limit_is_a_status():
    slow = DimensionlessParameters(k=0.0774, zeta=0.0317, v0=9.168e-4, alpha=0.531,
                                   preload=-6.547, rate=-1e-3)
    res = solve(slow, Protocol(0.0, 1.0), Vibration(8.0, 16.62),
                SolverOptions(method="dopri5", max_wall_seconds=0.05))
    assert res.status == Status.WALL_TIME_LIMIT and math.isnan(res.pull_off)
    assert res.wall_time < 5.0


def test_step_budget_is_a_status():
    res = solve(STUDY, FAST, Vibration(8.0, 16.62), SolverOptions(method="dopri5", max_steps=500))
    assert res.status == Status.STEP_LIMIT and res.n_steps == 500 and math.isnan(res.pull_off)


def test_without_vibration_the_averages_are_instantaneous_values():
    res = solve(STUDY, FAST, Vibration(0.0, 16.62))
    init = ph.initial_state(STUDY)
    assert res.status == Status.DETACHED
    assert res.abar_before_unload == init.radius and res.periods_resolved == 0


def test_slow_unloading_without_vibration_approaches_the_jkr_pull_off():
    """Zero vibration, slower and slower unloading: the rate-dependent toughening fades and the
    pull-off tends to the quasi-static JKR value 3/2 (as a power of the rate)."""
    excess = []
    rates = (-1e-1, -1e-2, -1e-3)
    for rate in rates:
        p = DimensionlessParameters(k=0.0774, zeta=0.0317, v0=0.1, alpha=0.531, preload=-6.547,
                                    rate=rate)
        res = solve(p, Protocol(0.0, 0.0), Vibration(0.0, 1.0))
        assert res.status == Status.DETACHED
        excess.append(res.pull_off - 1.5)
    excess = np.array(excess)
    assert np.all(excess > 0) and np.all(np.diff(excess) < 0)
    slopes = np.diff(np.log(excess)) / np.diff(np.log(np.abs(rates)))
    assert 0.2 < slopes.min() and slopes.max() < 1.0
    # both decades give the same power law within 25 %: it extrapolates to 3/2 at rate → 0
    assert slopes.max() / slopes.min() < 1.25
