"""The front door's judgement of a point (:func:`vibrosweep.solvers.solve`): a point whose
first two solves disagree is refined at tighter tolerances before it is called ill-conditioned.

The converged values are those of issue 16, each a reference converged to 1e-8 (the tool
itself at rtol 1e-9 agrees: 18.548004, 17.830292, 19.671791, 32.633305, measured here)."""
import math
from dataclasses import replace

import pytest

from vibrosweep import solvers
from vibrosweep.parameters import DimensionlessParameters, Protocol, Vibration
from vibrosweep.solvers import SolverOptions, solve
from vibrosweep.status import Status

BASE = dict(k=0.0774, zeta=0.0317, v0=9.168e-4, alpha=0.531, preload=-6.547)
PROTOCOL = Protocol(5.0, 20.0)
#: scene: (parameters changed from BASE, vibration, converged pull-off, method auto picks)
SMOOTH_SCENES = {
    "stiff spring, 300": (dict(k=5.0, rate=-1.0), Vibration(8.0, 300.0), 18.548003,
                          "envelope"),
    "soft spring, fast unloading": (dict(k=0.005, rate=-20.0), Vibration(8.0, 16.62),
                                    17.830292, "dopri5"),
    "300, fast unloading": (dict(rate=-20.0), Vibration(8.0, 300.0), 19.671792, "envelope"),
}


def _params(changes):
    return DimensionlessParameters(**{**BASE, **changes})


@pytest.mark.parametrize("scene", list(SMOOTH_SCENES))
def test_a_smooth_scene_is_refined_not_flagged(scene):
    """Before: off by 1.4e-4 ... 7.8e-4 and flagged ill_conditioned at default settings. The
    solves at rtol 1e-6 and 1e-7 disagree beyond 1e-4; those at 1e-8 and 1e-9 agree with the
    one before, and the one at 1e-9 is reported. Its error estimate is the 1e-8/1e-9
    difference, an upper estimate of its error. Since the steps are limited by the period
    before (kernel._step_limit) the "300, fast unloading" scene's first solve is within the
    bound (3.8e-5 off, its estimate 4.0e-5): it is reported unrefined, and then its estimate
    must be its true error to a factor 2, within the bound."""
    changes, vibration, converged, method = SMOOTH_SCENES[scene]
    res = solve(_params(changes), PROTOCOL, vibration)
    assert res.status == Status.DETACHED and res.method == method
    assert not res.ill_conditioned, res.message
    true_error = abs(res.pull_off - converged)
    if res.n_escalations == 0:
        assert "refined:" not in res.message
        assert true_error <= res.pull_off_error <= min(2 * true_error, 1e-4 * converged)
        return
    assert res.n_escalations == 2, res.message
    assert res.pull_off == pytest.approx(converged, rel=2e-6)
    assert true_error <= res.pull_off_error <= 1e-4 * converged
    assert "refined:" in res.message and "reported from the solve at rtol 1e-09" in res.message


def test_a_smooth_scene_the_envelope_method_gets_within_1e4_is_reported_honestly():
    """ζ = 1, α = 1, X̃_b = 0.01: the envelope method's first solve is off by ~1e-4 (brute
    force at the same rtol by 2e-7): a 325-period run whose tail starts from a macro-step node
    carrying the macro tolerance (100 rtol) in the slow crack mode, which the short tail does
    not damp. That is at the refinement bound max(100 rtol, 1e-4): the first two solves
    differed by 0.998e-4 with the macro-step controller of 8c84a55 (reported unrefined, the
    estimate the true error to 2 %) and by 0.87e-4 with the present one (macro tolerance
    30 rtol: unrefined, the estimate the true error to 6 %, the second solve carrying 30 ×
    1e-7 of its own in the slow mode, ~3 % of the first's error). Either branch must be
    honest: unrefined, the estimate is the true error to 10 %; refined, the reported value
    is converged within its estimate; never flagged."""
    converged = 32.633305
    res = solve(_params(dict(zeta=1.0, alpha=1.0, rate=-5.0)), PROTOCOL, Vibration(0.01, 16.62))
    assert res.method == "envelope" and not res.ill_conditioned
    true_error = abs(res.pull_off - converged)
    if res.n_escalations == 0:
        assert res.pull_off == pytest.approx(converged, rel=1.1e-4)
        assert res.pull_off_error == pytest.approx(true_error, rel=0.1)
    else:
        assert "refined:" in res.message
        assert true_error <= max(res.pull_off_error, 1e-7 * converged)
        assert res.pull_off == pytest.approx(converged, rel=1e-6)


def test_a_pull_off_that_keeps_moving_stays_ill_conditioned():
    """k̃ = 0.005, r̃ = −1: detachment hops between cycles (17.66, 17.71, 18.04, 17.60 at
    rtol 1e-6 ... 1e-9; the converged value itself moves 2.6 % between 1e-10 and 1e-11).
    The second disagreement in a row (at rtol 1e-8) ends the refinement."""
    res = solve(_params(dict(k=0.005, rate=-1.0)), PROTOCOL, Vibration(8.0, 16.62))
    assert res.status == Status.DETACHED and res.ill_conditioned
    assert res.n_escalations == 1
    assert "ill-conditioned" in res.message and "cycles" in res.message
    first = solve(_params(dict(k=0.005, rate=-1.0)), PROTOCOL, Vibration(8.0, 16.62),
                  SolverOptions(error_estimate=False))
    assert res.pull_off == first.pull_off  # the first solve is reported
    assert res.pull_off_error > 1e-2 * res.pull_off  # the spread seen under refinement


STUDY_MAP = DimensionlessParameters(**BASE, rate=-0.1)


def test_two_solves_agreeing_by_chance_do_not_clear_a_hopping_point():
    """Study map, amplitude 7, frequency 4 (below the contact resonance): brute force gives
    11.35181, 11.34744, 11.34744, 11.35186, 11.35186, 11.35186 at rtol 1e-6 ... 1e-11
    (measured): the 1e-7 and 1e-8 solves agree, the 1e-9 one does not. One agreement would
    have cleared the point with 11.34744; it stays flagged."""
    res = solve(STUDY_MAP, Protocol(50.0, 100.0), Vibration(7.0, 4.0))
    assert res.method == "dopri5" and res.ill_conditioned, res.message
    assert res.n_escalations == 2


def test_an_escalation_out_of_budget_leaves_the_point_flagged(monkeypatch):
    """The third solve of a disagreeing point hits the point's deadline: the point is judged
    on the two solves made (they disagree: flagged) and the message says why."""
    changes, vibration, _, _ = SMOOTH_SCENES["soft spring, fast unloading"]
    real = solvers.METHODS["dopri5"]
    calls = []

    def third_runs_out(*args, **kwargs):
        calls.append(1)
        res = real(*args, **kwargs)
        return replace(res, status=Status.WALL_TIME_LIMIT) if len(calls) == 3 else res
    monkeypatch.setitem(solvers.METHODS, "dopri5", third_runs_out)
    res = solve(_params(changes), PROTOCOL, vibration)
    assert len(calls) == 3
    assert res.ill_conditioned and res.n_escalations == 0
    assert "escalation to rtol 1e-08 stopped (wall_time_limit)" in res.message
    assert math.isfinite(res.pull_off_error)


# ---- slow corners (issue 16, part 2) -------------------------------------------------------------
def test_the_slow_resonance_corner_is_skipped_by_auto():
    """ζ = 1, F̃_c0 = −30, r̃ = −1e-3, X̃_b = 8 at the contact resonance f̃ = 7.81: ~10^6
    periods. auto picked brute force (below 1.2 f̃_nc): 77 s at rtol 1e-6 (measured, giving
    32.5716779). The run is long (≥ 10^5 periods by the lower bound), so auto now skips
    cycles. Reference: the envelope method at rtol 1e-8 and 1e-9, 32.5718204 and
    32.5718210 (brute force at 1e-6 agrees with them to 4.4e-6)."""
    params = _params(dict(zeta=1.0, preload=-30.0, rate=-1e-3))
    vibration = Vibration(8.0, 7.81)
    assert solvers.estimated_periods(params, PROTOCOL, vibration) > 1e5
    res = solve(params, PROTOCOL, vibration, SolverOptions(max_wall_seconds=20.0))
    assert res.status == Status.DETACHED and res.method == "envelope", res.message
    assert res.pull_off == pytest.approx(32.571821, rel=2e-5)
    assert res.pull_off_error < 1e-4 * res.pull_off and not res.ill_conditioned
    total = (res.t_detach - PROTOCOL.vibration_on) / vibration.period
    assert res.periods_skipped > 0.99 * total


def test_auto_keeps_brute_force_below_the_resonance_for_short_runs():
    """The study map below the resonance (~900 periods) stays with brute force."""
    params = DimensionlessParameters(**BASE, rate=-0.1)
    vibration = Vibration(7.0, 4.0)
    assert solvers.estimated_periods(params, Protocol(50.0, 100.0), vibration) < 1e4
    assert solvers.select_method(SolverOptions(), params, vibration,
                                 Protocol(50.0, 100.0)) == "dopri5"


def test_a_scene_in_contact_to_t_end_skips_its_cycles():
    """Amplitude 100 at f̃ = 300 (study parameters, r̃ = −1) stays in contact to t̃_end
    (66 443 periods): brute force took 25-30 s to say so (measured, status time_limit). The
    envelope method's dwell found an 'unstable' orbit (multiplier 4e13: at inner rtol 1e-6 the
    steps of the stiff closing phase sat on the stability limit, and the monodromy matrix
    was garbage), and its macro-steps stopped on the slowly decaying ringing (|μ| = 0.994)
    after the kink. With the monodromy under error control and the ringing resolved before
    the macro-steps restart, it ends at t̃_end after skipping most periods."""
    params = _params(dict(rate=-1.0))
    vibration = Vibration(100.0, 300.0)
    res = solve(params, PROTOCOL, vibration, SolverOptions(max_wall_seconds=10.0))
    assert res.status == Status.TIME_LIMIT and res.method == "envelope", res.message
    total = (res.t_final - PROTOCOL.vibration_on) / vibration.period
    assert res.periods_skipped > 0.9 * total, res.message
