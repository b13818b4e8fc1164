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
    solves at rtol 1e-6 and 1e-7 disagree beyond 1e-4; the one at 1e-8 agrees with the one at
    1e-7, and is reported. Its error estimate is the 1e-7/1e-8 difference, an upper estimate
    of its error (measured 4-12x here)."""
    changes, vibration, converged, method = SMOOTH_SCENES[scene]
    res = solve(_params(changes), PROTOCOL, vibration)
    assert res.status == Status.DETACHED and res.method == method
    assert not res.ill_conditioned and res.n_escalations == 1, res.message
    assert res.pull_off == pytest.approx(converged, rel=2e-5)
    true_error = abs(res.pull_off - converged)
    assert true_error <= res.pull_off_error <= 1e-4 * converged
    assert "refined:" in res.message and "reported from the solve at rtol 1e-08" in res.message


def test_a_smooth_scene_the_envelope_method_gets_within_1e4_is_reported_unrefined():
    """ζ = 1, α = 1, X̃_b = 0.01: the envelope method is off by 1.0e-4 (brute force at the
    same rtol by 2e-7): a 325-period run whose tail starts from a macro-step node carrying the
    macro tolerance (100 rtol) in the slow crack mode. Its two solves differ by 0.998e-4
    relative, inside the threshold: not refined, not flagged, and the estimate is the true
    error to 2 %."""
    converged = 32.633305
    res = solve(_params(dict(zeta=1.0, alpha=1.0, rate=-5.0)), PROTOCOL, Vibration(0.01, 16.62))
    assert res.method == "envelope" and not res.ill_conditioned and res.n_escalations == 0
    assert res.pull_off == pytest.approx(converged, rel=1.1e-4)
    assert res.pull_off_error == pytest.approx(abs(res.pull_off - converged), rel=0.02)


def test_a_pull_off_that_keeps_moving_stays_ill_conditioned():
    """k̃ = 0.005, r̃ = −1: detachment hops between cycles (17.66, 17.71, 18.04, 17.60 at
    rtol 1e-6 ... 1e-9; the converged value itself moves 2.6 % between 1e-10 and 1e-11)."""
    res = solve(_params(dict(k=0.005, rate=-1.0)), PROTOCOL, Vibration(8.0, 16.62))
    assert res.status == Status.DETACHED and res.ill_conditioned
    assert res.n_escalations == solvers.MAX_ESCALATIONS
    assert "ill-conditioned" in res.message and "cycles" in res.message
    first = solve(_params(dict(k=0.005, rate=-1.0)), PROTOCOL, Vibration(8.0, 16.62),
                  SolverOptions(error_estimate=False))
    assert res.pull_off == first.pull_off  # the first solve is reported
    assert res.pull_off_error > 1e-2 * res.pull_off  # the spread seen under refinement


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
