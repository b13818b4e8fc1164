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
