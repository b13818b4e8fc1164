"""The cycle-skipping method against independent values: the shared references, the brute-force
method at the same tolerance, finite differences of the period map, and the true error for the
error estimate."""
from dataclasses import replace
import math

import numpy as np
import pytest

from vibrosweep import kernel as K
from vibrosweep.parameters import DimensionlessParameters, Protocol, Vibration
from vibrosweep.physics import initial_state
from vibrosweep.solvers import (HistoryOptions, SolverOptions, contact_resonance, select_method,
                                solve)
from vibrosweep.solvers.dopri5 import Workspace
from vibrosweep.solvers.envelope import SKIPPING_STOPS
from vibrosweep.solvers.periodic import PeriodMap
from vibrosweep.status import Status

STUDY = DimensionlessParameters(k=0.0774, zeta=0.0317, v0=9.168e-4, alpha=0.531,
                                preload=-6.547, rate=-0.1)
NAMES = ["short", "map-4-16.6", "map-6-25"]


def _case(case):
    return (DimensionlessParameters(**case["params"]), Protocol(**case["protocol"]),
            Vibration(**case["vibration"]))


@pytest.mark.parametrize("name", NAMES)
def test_envelope_matches_the_references_and_skips_most_periods(reference_cases, name):
    case = reference_cases[name]
    params, protocol, vibration = _case(case)
    res = solve(params, protocol, vibration, SolverOptions(method="envelope"))
    assert res.status == Status.DETACHED and res.method == "envelope"
    assert res.pull_off == pytest.approx(case["pull_off"], rel=1e-4)
    total = (res.t_detach - protocol.vibration_on) / vibration.period
    # every period is skipped or integrated; corrector iterations integrate some periods again
    covered = res.periods_resolved + res.periods_skipped
    assert total - 1 <= covered <= total + 8 * (res.macro_steps + 10)
    if name != "short":  # the short case is only ~1000 periods
        assert res.periods_resolved < 0.2 * total


@pytest.mark.parametrize("name", NAMES)
def test_envelope_converges_with_the_tolerance(reference_cases, name):
    case = reference_cases[name]
    res = solve(*_case(case), SolverOptions(method="envelope", rtol=1e-8, atol=1e-11,
                                            error_estimate=False))
    assert res.pull_off == pytest.approx(case["pull_off"], rel=1e-6)


@pytest.mark.parametrize("name", NAMES)
def test_error_estimate_is_within_a_factor_ten_of_the_true_error(reference_cases, name):
    case = reference_cases[name]
    res = solve(*_case(case), SolverOptions(method="envelope", rtol=1e-5, atol=1e-8))
    true_error = abs(res.pull_off - case["pull_off"])
    assert true_error / 10 <= res.pull_off_error <= true_error * 10
    assert not res.ill_conditioned


#: Scenes for the cheap ("tail") estimate beyond the shared references: the short ζ = 1 scene
#: whose error sits in the macro-steps before the tail (a tail redo alone is 200-500x too
#: small there), and random draw 8 of scripts/bench_estimate.py (seed 13). Pull-offs: dopri5
#: converged to 5e-8 (rtol 1e-10 agrees with 1e-9), measured by that script.
TAIL_SCENES = {
    "zeta 1, amplitude 0.01": (dict(k=0.0774, zeta=1.0, v0=9.168e-4, alpha=1.0, preload=-6.547,
                                    rate=-5.0), Protocol(5.0, 20.0), Vibration(0.01, 16.62),
                               32.63330533612819),
}


def _tail_cases(reference_cases):
    cases = {name: (*_case(reference_cases[name]), reference_cases[name]["pull_off"])
             for name in NAMES}
    cases.update({name: (DimensionlessParameters(**p), pr, vb, ref)
                  for name, (p, pr, vb, ref) in TAIL_SCENES.items()})
    return cases


@pytest.mark.parametrize("rtol", [1e-5, 1e-7])
@pytest.mark.parametrize("name", NAMES + list(TAIL_SCENES))
def test_tail_estimate_is_within_a_factor_ten_of_the_true_error(reference_cases, name, rtol):
    """error_estimate = "tail": the tail again at rtol/10 from the start node corrected by the
    macro-steps' propagated local error. Measured qualities (estimate / true error) 0.7-1.3
    on these scenes (docs/methods-envelope.md); a factor 10 is the issue's
    bound and leaves room for the step sequence's noise. On the ζ = 1 scene at rtol 1e-5 the
    node's correction is what passes: the tail redo from the uncorrected node is 0.002 of the
    true error. Where it is beyond the refinement
    bound the full solves decide (then the estimate is theirs), so the bound holds either way."""
    params, protocol, vibration, ref = _tail_cases(reference_cases)[name]
    options = SolverOptions(method="envelope", rtol=rtol, atol=rtol * 1e-3)
    first = solve(params, protocol, vibration, replace(options, error_estimate=False))
    res = solve(params, protocol, vibration, replace(options, error_estimate="tail"))
    assert res.status == Status.DETACHED and not res.ill_conditioned
    assert res.pull_off == first.pull_off
    true_error = abs(res.pull_off - ref)
    if true_error < 1e-7 * ref:  # below the reference's own accuracy: only an upper bound
        assert res.pull_off_error <= 10 * max(true_error, 1e-7 * ref)
    else:
        assert true_error / 10 <= res.pull_off_error <= true_error * 10


def test_tail_estimate_beyond_the_bound_is_refined_with_full_solves():
    """The reference rig's 20 µm / 300 Hz point at rtol 2e-6: its first solve is off by
    3.3e-4 (the tolerance's error on this slow-mode point; at the default 1e-6 it is 1.8e-6
    off since the steps are limited by the period before, 1.9e-4 before that), so its tail
    estimate (1.1e-3) is beyond max(100 rtol, 1e-4) P: the second solve at rtol/10 is made,
    and decides as with error_estimate = true (here: refined)."""
    from pathlib import Path

    from vibrosweep.config import load_config
    cfg = load_config(Path(__file__).resolve().parents[2] / "configs" / "reference_rig.toml",
                      ["grid.amplitude_um=[20.0]", "grid.frequency_Hz=[300.0]"])
    params, protocol = cfg.params, cfg.protocol
    vibration = Vibration(cfg.amplitudes[0], cfg.frequencies[0])
    options = replace(cfg.solver, method="envelope", rtol=2e-6, error_estimate=True)
    full = solve(params, protocol, vibration, options)
    cheap = solve(params, protocol, vibration, replace(options, error_estimate="tail"))
    assert "solved again at rtol/10" in cheap.message
    assert cheap.pull_off == full.pull_off and cheap.pull_off_error == full.pull_off_error
    assert cheap.ill_conditioned == full.ill_conditioned
    assert cheap.n_escalations == full.n_escalations


def test_tail_estimate_of_a_brute_force_run_is_the_second_solve():
    """Below the contact resonance "auto" picks brute force: no tail to redo, the estimate is
    the second solve's."""
    params = DimensionlessParameters(k=0.0774, zeta=0.0317, v0=9.168e-4, alpha=0.531,
                                     preload=-6.547, rate=-3.0)
    protocol, vibration = Protocol(5.0, 20.0), Vibration(8.0, 6.0)
    full = solve(params, protocol, vibration, SolverOptions())
    cheap = solve(params, protocol, vibration, SolverOptions(error_estimate="tail"))
    assert cheap.method == full.method == "dopri5"
    assert cheap.pull_off_error == full.pull_off_error


def test_error_estimate_accepts_true_false_or_tail():
    for bad in ("second_solve", 1, None):
        with pytest.raises(ValueError, match="error_estimate"):
            SolverOptions(error_estimate=bad)


def test_a_scene_below_the_contact_resonance_is_flagged_ill_conditioned():
    """At f = 6 the study map's pull-off moves by ~1 % between tolerances (measured with
    the brute-force method: 23.60, 23.53, 23.31, 23.67 at rtol 1e-6 ... 1e-9)."""
    res = solve(STUDY, Protocol(50.0, 100.0), Vibration(8.0, 6.0))
    assert res.status == Status.DETACHED and res.ill_conditioned
    assert res.pull_off_error > 1e-3 * res.pull_off and "ill-conditioned" in res.message


def test_a_converged_dwell_is_skipped_and_changes_nothing():
    """A long dwell (about 800 periods) settles onto its periodic orbit: the fixed point of the
    period map replaces it, and the pull-off agrees with integrating every period."""
    params = DimensionlessParameters(k=0.0774, zeta=0.0317, v0=9.168e-4, alpha=0.531,
                                     preload=-6.547, rate=-1.0)
    protocol = Protocol(0.0, 300.0)
    vibration = Vibration(8.0, 16.62)
    skipping = solve(params, protocol, vibration,
                     SolverOptions(method="envelope", rtol=1e-8, atol=1e-11, error_estimate=False))
    brute = solve(params, protocol, vibration,
                  SolverOptions(method="dopri5", rtol=1e-8, atol=1e-11, error_estimate=False))
    assert skipping.dwell_skipped > 600
    assert skipping.pull_off == pytest.approx(brute.pull_off, rel=1e-6)
    assert skipping.abar_before_unload == pytest.approx(brute.abar_before_unload, rel=1e-6)


def test_averaged_history_follows_the_brute_force_envelope():
    protocol = Protocol(50.0, 100.0)
    vibration = Vibration(6.0, 25.0)
    options = dict(rtol=1e-7, atol=1e-10, error_estimate=False)
    env = solve(STUDY, protocol, vibration, SolverOptions(method="envelope", **options),
                HistoryOptions("averaged"))
    ref = solve(STUDY, protocol, vibration, SolverOptions(method="dopri5", **options),
                HistoryOptions("averaged"))
    t, f = env.history["time"], env.history["mean_spring_force"]
    assert np.all(np.diff(t) > 0)
    assert len(t) < 0.5 * len(ref.history["time"])
    mask = (t > protocol.unloading_start) & (t < env.t_pull_off)
    f_ref = np.interp(t[mask], ref.history["time"], ref.history["mean_spring_force"])
    assert np.max(np.abs(f[mask] - f_ref)) < 1e-4 * np.max(np.abs(f_ref))


def test_auto_skips_cycles_only_above_the_contact_resonance():
    f_nc = contact_resonance(STUDY)
    assert 5.0 < f_nc < 8.0  # sqrt(k_c/k) at the preload radius 2.546
    auto = SolverOptions()
    assert select_method(auto, STUDY, Vibration(8.0, 2.0 * f_nc)) == "envelope"
    assert select_method(auto, STUDY, Vibration(8.0, 0.9 * f_nc)) == "dopri5"
    assert select_method(auto, STUDY, Vibration(0.0, 2.0 * f_nc)) == "dopri5"
    assert select_method(SolverOptions(method="rosenbrock"), STUDY, Vibration(8, 20)) == "rosenbrock"


def _period_map(rtol=1e-7):
    protocol = Protocol(0.0, 1e6)
    vibration = Vibration(8.0, 16.62)
    ws = Workspace(STUDY, protocol, vibration, SolverOptions(rtol=rtol, atol=rtol * 1e-3),
                   HistoryOptions())
    return PeriodMap(ws, SolverOptions()), initial_state(STUDY).y


def test_replayed_period_map_is_smooth_and_its_monodromy_is_the_jacobian():
    phi, y0 = _period_map()
    for n in range(40):  # onto the orbit
        code, y0, _, _, _ = phi(y0, n)
        assert code == K.OP_OK
    code, y1, mono, _, _ = phi(y0, 40)
    fd = np.empty((3, 3))
    for j in range(3):
        h = 1e-6 * max(1.0, abs(y0[j]))
        e = np.zeros(3)
        e[j] = h
        plus = phi(y0 + e, 40, replay=True)[1]
        minus = phi(y0 - e, 40, replay=True)[1]
        fd[:, j] = (plus - minus) / (2 * h)
    # the replayed map is a fixed RK map: central differences match its variational matrix
    np.testing.assert_allclose(mono, fd, rtol=1e-5, atol=1e-7 * np.abs(mono).max())
    # the dominant multiplier of the study scene is about -0.85 (measured in the feasibility study of cycle skipping)
    mu = np.linalg.eigvals(mono)
    assert np.abs(mu).max() == pytest.approx(0.85, abs=0.03)


PERIOD_TWIN = r"""
import json
import math
import numpy as np
from vibrosweep.parameters import DimensionlessParameters, Protocol, Vibration
from vibrosweep.physics import initial_state
from vibrosweep.solvers import SolverOptions, HistoryOptions
from vibrosweep.solvers.dopri5 import Workspace
from vibrosweep.solvers.periodic import PeriodMap
p = DimensionlessParameters(k=0.0774, zeta=0.0317, v0=9.168e-4, alpha=0.531, preload=-6.547, rate=-0.1)
ws = Workspace(p, Protocol(0.0, 1.0), Vibration(8.0, 16.62), SolverOptions(rtol=1e-6, atol=1e-9), HistoryOptions())
phi = PeriodMap(ws, SolverOptions())
y = initial_state(p).y
out = []
for n in range(4):
    code, y, mono, abar, fbar = phi(y, n)
    out.append([code, *y.tolist(), *mono.ravel().tolist(), abar, fbar])
code, y2, mono, abar, fbar = phi(y + 1e-3, 3, replay=True)
out.append([code, *y2.tolist(), *mono.ravel().tolist(), abar, fbar])
print(json.dumps(out))
"""


def test_period_map_kernel_matches_its_plain_python_twin(run_twin):
    runs = [np.array(run_twin(PERIOD_TWIN, disable)) for disable in (False, True)]
    np.testing.assert_allclose(runs[0], runs[1], rtol=1e-12, atol=1e-14)


# ---- one wall-clock deadline per point ---------------------------------------------------------
#: A dwell of 1e5 time units at f = 16.62 (2.6e5 periods): cycle skipping takes ~0.05 s, brute
#: force ~30 s, so a brute-force stretch that ignored the point's deadline would overrun it.
LONG_DWELL = (DimensionlessParameters(k=0.0774, zeta=0.0317, v0=9.168e-4, alpha=0.531,
                                      preload=-6.547, rate=-1.0),
              Protocol(0.0, 1e5), Vibration(8.0, 16.62))
BUDGET = 1.0
#: The kernel checks the clock between calls of 50 000 steps (~0.05 s here, measured) and the
#: envelope between macro-steps; 0.3 s is six such calls.
WALL_SLACK = 0.3


def _give_up_on(monkeypatch, calls, delay=0.0):
    """Make the cycle-skipping method give up (forcing its brute-force fallback) on the given
    call numbers, after ``delay`` seconds of wall time."""
    import time

    from vibrosweep.solvers import envelope
    real = envelope._EnvelopeRun.solve
    count = []

    def solve_or_give_up(self):
        count.append(1)
        if len(count) in calls:
            time.sleep(delay)
            return None
        return real(self)
    monkeypatch.setattr(envelope._EnvelopeRun, "solve", solve_or_give_up)


def _timed_solve(options):
    import time
    start = time.perf_counter()
    res = solve(*LONG_DWELL, options)
    return res, time.perf_counter() - start


def test_the_brute_force_fallback_keeps_the_points_deadline(monkeypatch):
    """The cycle-skipping method gives up after 0.6 s: its brute-force fallback gets the rest
    of the budget, not a new one (before: 0.6 s + a full 1.0 s)."""
    _give_up_on(monkeypatch, {1}, delay=0.6 * BUDGET)
    res, elapsed = _timed_solve(SolverOptions(method="envelope", max_wall_seconds=BUDGET))
    assert res.status == Status.WALL_TIME_LIMIT and res.method == "envelope(fallback: dopri5)"
    assert res.wall_time <= elapsed <= BUDGET + WALL_SLACK
    assert res.wall_time >= BUDGET  # it did run to the deadline


def test_the_second_solve_keeps_the_points_deadline_and_leaves_the_estimate_missing(
        monkeypatch):
    """The first solve detaches in ~0.05 s; the second (rtol/10) is forced into brute force,
    which would take ~30 s: it stops at the point's deadline, and the point keeps its status
    and pull-off with the error estimate missing, not flagged ill-conditioned."""
    _give_up_on(monkeypatch, {2})
    res, elapsed = _timed_solve(SolverOptions(method="envelope", max_wall_seconds=BUDGET,
                                              error_estimate=True))  # the second-solve path
    assert res.status == Status.DETACHED and res.method == "envelope"
    assert math.isfinite(res.pull_off)
    assert math.isnan(res.pull_off_error) and not res.ill_conditioned
    assert "no error estimate" in res.message and "wall_time_limit" in res.message
    assert BUDGET <= res.wall_time <= elapsed <= BUDGET + WALL_SLACK


def test_a_second_solve_out_of_steps_leaves_the_estimate_missing(reference_cases):
    """max_steps between the two solves' needs (32 258 steps at rtol 1e-6 on "short", more
    at 1e-7): the estimate is missing, the first solve's result stands."""
    case = reference_cases["short"]
    first = solve(*_case(case), SolverOptions(method="dopri5", error_estimate=False))
    steps = int(first.n_steps * 1.2)
    res = solve(*_case(case), SolverOptions(method="dopri5", max_steps=steps))
    assert res.status == Status.DETACHED and res.pull_off == first.pull_off
    assert math.isnan(res.pull_off_error) and not res.ill_conditioned
    assert "no error estimate" in res.message and "step_limit" in res.message


# ---- cycle skipping at every tolerance (issue 18) ------------------------------------------------
#: The benchmark scenes of scripts/bench_work_precision.py on the study parameters (r̃ = −0.1,
#: t̃_on = 50, t̃_u = 100, X̃_b = 8) and their converged pull-offs: brute force at rtol 1e-10
#: and 1e-11 agree to 5e-8 (the benchmark's reference ladder).
SKIP_SCENES = {"study": (16.62, 20.58688418), "resonance": (10.0, None),
               "high-frequency": (60.0, None)}


@pytest.mark.parametrize("rtol", [1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9])
@pytest.mark.parametrize("scene", list(SKIP_SCENES))
def test_cycle_skipping_skips_most_periods_at_every_tolerance(scene, rtol):
    """Before: 0 of 9333 periods skipped at the resonance for rtol 1e-4 and 1e-5 (the period
    map's monodromy at inner rtol 1e-5 had multipliers ~-1e3 instead of 0.41, so Newton
    diverged), ~1 % on the high-frequency scene at 1e-5 (the step controller proposed 1.98
    periods, below the 2-period floor) and at 1e-8 and 1e-9, and on the study at 1e-9 (the
    start-up steps after the kink failed their error test on the kink's transient)."""
    frequency, converged = SKIP_SCENES[scene]
    protocol, vibration = Protocol(50.0, 100.0), Vibration(8.0, frequency)
    res = solve(STUDY, protocol, vibration, SolverOptions(method="envelope", rtol=rtol,
                                                          atol=rtol * 1e-3,
                                                          error_estimate=False))
    assert res.status == Status.DETACHED and res.method == "envelope", res.message
    total = (res.t_detach - protocol.vibration_on) / vibration.period
    # at least 90 % skipped, or the result says which phase stopped and on what test
    if res.periods_skipped < 0.9 * total:
        assert res.skipping_stopped in SKIPPING_STOPS and "skipping stopped in the" in \
            res.message
        assert res.periods_skipped >= 0.85 * total, res.message
    else:
        assert res.skipping_stopped == "", res.message
    if converged is not None:
        # the tail is resolved at rtol: the error is that of brute force at this rtol
        # (measured: within 1.1x of dopri5's at 1e-4 ... 1e-6), well inside 100 rtol
        assert res.pull_off == pytest.approx(converged, rel=max(100 * rtol, 2e-8))


def test_the_solve_at_a_tenth_of_rtol_1e9_skips_too():
    """The error estimate of a point at rtol 1e-9 solves at 1e-10. There the macro tolerance
    (100 rtol = 1e-8) was below the period map's noise (~1e-8 relative: its step sequence
    changes from node to node): the resonance scene's start-up failed at every anchor and
    0.5 % of the periods were skipped (11 s instead of ~1 s). The macro tolerance has a floor
    (MACRO_RTOL_MIN); the pull-off is that of brute force at 1e-10 (37.79653100, the
    benchmark's reference ladder) to 1e-9."""
    protocol, vibration = Protocol(50.0, 100.0), Vibration(8.0, 10.0)
    res = solve(STUDY, protocol, vibration, SolverOptions(method="envelope", rtol=1e-10,
                                                          atol=1e-13, error_estimate=False))
    total = (res.t_detach - protocol.vibration_on) / vibration.period
    assert res.periods_skipped >= 0.85 * total, res.message
    assert res.pull_off == pytest.approx(37.796530997, rel=1e-9)


def test_the_period_map_monodromy_is_right_at_loose_tolerances():
    """At the contact resonance (f̃ = 10) the closing phase is stiff: with inner rtol 1e-5
    the explicit steps sit at their stability limit, and the monodromy from the variational
    equations had multipliers of -1e3 ... -1e4 (1e9 at 1e-4) against 0.4085 at rtol 1e-10.
    The period map never runs looser than PERIOD_MAP_MAX_RTOL (1e-6), where it is right to
    3e-4."""
    vibration = Vibration(8.0, 10.0)
    tight = SolverOptions(rtol=1e-10, atol=1e-13)
    ws = Workspace(STUDY, Protocol(0.0, 1e6), vibration, tight, HistoryOptions())
    from vibrosweep.solvers.dopri5 import run_kernel
    assert run_kernel(ws, tight, math.inf, 30 * vibration.period) is None
    y = ws.y[:3].copy()
    reference = PeriodMap(ws, tight)
    reference.opts[K.O_RTOL], reference.opts[K.O_ATOL] = 1e-10, 1e-13
    mu_ref = np.sort(np.linalg.eigvals(reference(y, 30)[2]).real)
    for rtol in (1e-3, 1e-4, 1e-5):
        phi = PeriodMap(ws, SolverOptions(rtol=rtol, atol=rtol * 1e-3))
        for _ in range(3):  # the step sequence changes from call to call
            mu = np.sort(np.linalg.eigvals(phi(y, 30)[2]).real)
            np.testing.assert_allclose(mu, mu_ref, atol=3e-3)


def test_the_monodromy_is_under_error_control_at_a_large_amplitude():
    """X̃_b = 100, f̃ = 300, 30 and 480 periods after onset: at inner rtol 1e-6 without error
    control on the variational equations the multipliers were 7e17 and 3e21 on some calls
    (the state itself right); against inner rtol 1e-10 they now agree to 1e-3."""
    params = DimensionlessParameters(k=0.0774, zeta=0.0317, v0=9.168e-4, alpha=0.531,
                                     preload=-6.547, rate=-1.0)
    vibration = Vibration(100.0, 300.0)
    tight = SolverOptions(rtol=1e-9, atol=1e-12)
    ws = Workspace(params, Protocol(0.0, 1e6), vibration, tight, HistoryOptions())
    from vibrosweep.solvers.dopri5 import run_kernel
    for n in (30, 480):
        assert run_kernel(ws, tight, math.inf, n * vibration.period) is None
        y = ws.y[:3].copy()
        reference = PeriodMap(ws, tight)
        reference.opts[K.O_RTOL], reference.opts[K.O_ATOL] = 1e-10, 1e-13
        mu_ref = np.sort(np.abs(np.linalg.eigvals(reference(y, n)[2])))
        phi = PeriodMap(ws, SolverOptions())
        for _ in range(3):
            mu = np.sort(np.abs(np.linalg.eigvals(phi(y, n)[2])))
            np.testing.assert_allclose(mu, mu_ref, atol=1e-3)
