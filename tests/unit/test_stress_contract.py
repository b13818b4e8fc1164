"""The sweep-point contract (vibrosweep.stress_contract) on hand-made results: it passes a
result that keeps it and names each broken clause; the scene draws stay in their ranges."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from vibrosweep import stress_contract as sc
from vibrosweep.parameters import DimensionlessParameters, Protocol
from vibrosweep.solvers import PointResult, SolverOptions
from vibrosweep.status import Status

PROTOCOL = Protocol(vibration_on=1.0, unloading_start=3.0, t_end=50.0)
OPTIONS = SolverOptions(method="dopri5", max_wall_seconds=4.0, error_estimate=False)
GOOD = PointResult(status=Status.DETACHED, message="detached", pull_off=7.4, t_pull_off=20.0,
                   abar_at_pull_off=2.8, abar_before_unload=2.9, fbar_before_unload=-6.5,
                   t_detach=21.0, t_final=21.0, peak_mean_force=7.4, n_steps=100,
                   wall_time=0.1, method="dopri5")


def test_a_result_that_keeps_the_contract_has_no_violations():
    assert sc.violations(GOOD, PROTOCOL, OPTIONS, elapsed=0.2) == []
    limit = replace(GOOD, status=Status.TIME_LIMIT, message="still in contact",
                    pull_off=math.nan, t_pull_off=math.nan, abar_at_pull_off=math.nan,
                    t_detach=math.nan, t_final=50.0)
    assert sc.violations(limit, PROTOCOL, OPTIONS) == []


@pytest.mark.parametrize("change, expected", [
    (dict(status=Status.PENDING), "is not a final documented status"),
    (dict(message=" "), "no message"),
    (dict(method=""), "no method name"),
    (dict(pull_off=math.nan), "pull_off = nan with status detached"),
    (dict(t_detach=math.nan), "t_detach = nan with status detached"),
    (dict(peak_mean_force=math.inf), "peak_mean_force is infinite"),
    (dict(t_final=60.0, t_detach=60.0), "beyond t_end"),
    (dict(t_detach=2.0, t_pull_off=1.5), "before unloading"),
    (dict(t_pull_off=30.0), "after detachment"),
    (dict(abar_before_unload=math.nan), "abar_before_unload is NaN"),
    (dict(wall_time=4.0 + sc.WALL_SLACK + 0.1), "wall_time"),
    (dict(n_steps=-1), "negative counter"),
    (dict(n_stiff_steps=3), "3 stiff steps without a fallback"),
])
def test_each_broken_clause_is_named(change, expected):
    bad = sc.violations(replace(GOOD, **change), PROTOCOL, OPTIONS)
    assert any(expected in text for text in bad), bad


def test_a_time_limit_must_end_at_t_end_derived_from_the_parameters_when_not_given():
    params = DimensionlessParameters(k=0.0774, zeta=0.0317, v0=9.168e-4, alpha=0.531,
                                     preload=-6.547, rate=-1.0)
    open_end = Protocol(vibration_on=1.0, unloading_start=3.0)
    early = replace(GOOD, status=Status.TIME_LIMIT, message="stopped", pull_off=math.nan,
                    t_pull_off=math.nan, abar_at_pull_off=math.nan, t_detach=math.nan,
                    t_final=10.0)
    assert any("!= t_end" in text for text in sc.violations(early, open_end, OPTIONS,
                                                            params=params))


def test_bounded_end_is_past_the_expected_detachment_unless_the_step_design_cuts_it():
    params = DimensionlessParameters(k=0.1, zeta=0.03, v0=1e-3, alpha=0.5, preload=-1.5,
                                     rate=-1.0)
    # the spring needs (3.5 + 1.5)/(0.1 · 1) = 50 time units; 1.5 × 50 = 75 fits at f̃ = 1
    assert sc.bounded_end(params, 2.0, 1.0) == pytest.approx(2.0 + 75.0, rel=1e-15)
    # r̃ = −1e-3 needs 50 000; at f̃ = 300 the design allows 1e5/(1.6 · 300 + 25) time units
    slow = replace(params, rate=-1e-3)
    assert sc.bounded_end(slow, 2.0, 300.0) == pytest.approx(2.0 + 1e5 / 505.0, rel=1e-15)


def test_draws_are_reproducible_and_within_the_ranges_of_issue_6():
    a, b = np.random.default_rng(4), np.random.default_rng(4)
    for _ in range(200):
        scene = sc.draw_scene(a)
        assert sc.scene_dict(*scene) == sc.scene_dict(*sc.draw_scene(b))
        params, protocol, vibration, method, _ = scene
        assert 0.01 <= params.k <= 1.0 and 0.0 <= params.zeta <= 0.3
        assert 0.15 <= params.alpha <= 0.95 and 1e-6 <= params.v0 <= 1.0
        assert 0.1 <= vibration.frequency <= 300.0 and -3.0 <= params.rate <= -1e-4
        assert -50.0 <= params.preload <= 1.49
        assert protocol.vibration_on <= protocol.unloading_start < protocol.t_end
        assert method in sc.METHODS and (vibration.amplitude > 0 or method != "envelope")
