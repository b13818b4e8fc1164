"""The periodic-orbit tools (:mod:`vibrosweep.solvers.periodic`) against independent values:
the norm's closed form and a long brute-force integration onto the dwell's periodic orbit."""
import math

import numpy as np
import pytest

from vibrosweep import kernel as K
from vibrosweep.parameters import DimensionlessParameters, Protocol, Vibration
from vibrosweep.solvers import HistoryOptions, SolverOptions
from vibrosweep.solvers.dopri5 import Workspace, run_kernel
from vibrosweep.solvers.periodic import PeriodMap, StateNorm, fixed_point

STUDY = DimensionlessParameters(k=0.0774, zeta=0.0317, v0=9.168e-4, alpha=0.531,
                                preload=-6.547, rate=-1.0)


def test_state_norm_is_the_weighted_rms_of_its_definition():
    norm = StateNorm(1e-3, 1e-6, amplitude=2.0, frequency=10.0)
    ref = np.array([0.5, 30.0, 2.5])        # size = max(0.5, 30/10, 2) = 3
    vec = np.array([3e-3, -3e-2, 2.5e-3])
    scale = 1e-6 + 1e-3 * np.array([3.0, 30.0, 2.5])
    assert norm(vec, ref) == pytest.approx(np.sqrt(np.mean((vec / scale) ** 2)), rel=1e-14)


def test_the_fixed_point_is_where_a_long_integration_goes():
    """Study parameters, X̃_b = 8, f̃ = 16.62, spring fixed: Newton from the state after 30
    periods, against brute force at rtol 1e-9 after 600 periods (the transient decays as
    0.85^n, 0.85^570 ~ 1e-40)."""
    vibration = Vibration(8.0, 16.62)
    period = vibration.period
    protocol = Protocol(0.0, 1e6)
    tight = SolverOptions(rtol=1e-9, atol=1e-12)
    ws = Workspace(STUDY, protocol, vibration, tight, HistoryOptions())
    assert run_kernel(ws, tight, float("inf"), 30 * period) is None
    phi = PeriodMap(ws, tight)
    phi.opts[K.O_RTOL], phi.opts[K.O_ATOL] = 1e-9, 1e-12
    norm = StateNorm(1e-9, 1e-12, vibration.amplitude, vibration.frequency)
    fp = fixed_point(phi, ws.y[:3].copy(), 30, norm, 1.0, 8)
    assert fp.converged and 0.8 < fp.multiplier < 0.9
    assert run_kernel(ws, tight, float("inf"), 600 * period) is None
    np.testing.assert_allclose(fp.z, ws.y[:3], rtol=1e-6, atol=1e-6 * vibration.amplitude)


def test_a_period_map_that_stops_is_reported_as_failed():
    """A vibration that detaches the sphere within one period: no fixed point, no state."""
    vibration = Vibration(60.0, 8.0)
    ws = Workspace(STUDY, Protocol(0.0, 1e6), vibration, SolverOptions(), HistoryOptions())
    phi = PeriodMap(ws, SolverOptions())
    norm = StateNorm(1e-6, 1e-9, vibration.amplitude, vibration.frequency)
    fp = fixed_point(phi, ws.y[:3].copy(), 0, norm, 1.0, 8)
    assert fp.outcome == "failed" and fp.z is None and fp.code != K.OP_OK


def test_a_failed_fixed_point_search_says_why_and_keeps_the_last_residual():
    """The message of a dwell whose Newton iteration stopped names the period map's reason
    and the last residual evaluated, not NaN (a user met "residual nan x tolerance" on a
    layer point whose Newton step left the contact's domain)."""
    from vibrosweep.solvers.periodic import FixedPoint, describe_failure

    left = FixedPoint("failed", None, None, math.nan, 12.5, K.OP_LEFT_DOMAIN, 2)
    assert describe_failure(left) == ("failed: the period map left the contact's domain at "
                                      "Newton's iterate 2 (last residual 12.5 x tolerance)")
    first = FixedPoint("failed", None, None, math.nan, math.nan, K.OP_COLLAPSE, 1)
    assert "nan" not in describe_failure(first) and "handed over" in describe_failure(first)
    singular = FixedPoint("failed", None, None, math.nan, 3.0, K.OP_OK, 4)
    assert "singular" in describe_failure(singular)


def _study_map(options, periods=30):
    vibration = Vibration(8.0, 16.62)
    ws = Workspace(STUDY, Protocol(0.0, 1e6), vibration, options, HistoryOptions())
    assert run_kernel(ws, options, float("inf"), periods * vibration.period) is None
    return ws, PeriodMap(ws, options)


def test_a_period_map_retakes_the_previous_calls_steps_where_they_pass():
    """The adaptive period map proposes the previous call's recorded steps: called again at
    the same state it takes exactly the accepted steps of the first call (none rejected), so
    its result is the first call's and the replay's, to the bit."""
    ws, phi = _study_map(SolverOptions())
    y0 = ws.y[:3].copy()
    first = phi(y0, 30)
    rejected, steps = phi.stats[K.P_REJECTED], phi.stats[K.P_STEPS]
    replay = phi(y0, 30, replay=True)
    again = phi(y0, 30)
    assert phi.stats[K.P_REJECTED] == rejected
    assert phi.stats[K.P_STEPS] == 3 * steps
    for a, b, c in zip(first[1:], replay[1:], again[1:]):
        assert np.array_equal(a, b) and np.array_equal(b, c)


def test_proposed_steps_keep_the_period_map_within_its_tolerance():
    """Period maps along 40 periods of the dwell, each proposing the last call's steps from
    a state that has moved on (the transient decays as 0.85^n), against the same maps at
    rtol 1e-11: the state within 1e-5 of its size (10 rtol), the monodromy matrix within
    1e-4 (its entries are controlled against rtol max(|S|, 1)); and fewer steps rejected
    than by maps that choose every step afresh."""
    options = SolverOptions(rtol=1e-6, atol=1e-9)
    ws, phi = _study_map(options, periods=5)
    _, reference = _study_map(SolverOptions(rtol=1e-11, atol=1e-14), periods=5)
    reference.opts[K.O_RTOL], reference.opts[K.O_ATOL] = 1e-11, 1e-14
    fresh_rejected = 0
    for n in range(5, 45):
        if n > 5:
            assert run_kernel(ws, options, float("inf"), phi.time(n)) is None
        y = ws.y[:3].copy()
        code, z, mono, _, _ = phi(y, n)
        assert code == K.OP_OK
        fresh = PeriodMap(ws, options)  # no record: every step chosen by error control
        fresh(y, n)
        fresh_rejected += fresh.stats[K.P_REJECTED]
        _, z_ref, mono_ref, _, _ = reference(y, n)
        assert np.max(np.abs(z - z_ref) / np.maximum(np.abs(z_ref), 1.0)) < 1e-5
        assert np.max(np.abs(mono - mono_ref)) < 1e-4
    assert phi.stats[K.P_REJECTED] < 0.5 * fresh_rejected
