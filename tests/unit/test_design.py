"""Inverse design (vibrosweep.design): the root find and the maximum search on functions with
known roots, maxima, dips and jumps (a fake evaluator), then on the rig: the design answer,
run again, gives the target within its error estimate and lies between the bracketing grid
values; the maximiser is a maximum of its neighbourhood; the ensemble quantile reaches the
target in that fraction of the draws."""
import math
from pathlib import Path

import numpy as np
import pytest

import vibrosweep
from vibrosweep.config import ConfigError
from vibrosweep.design import (
    XTOL,
    Target,
    _Case,
    _solve_maximum,
    _solve_target,
    design,
    parse_target,
    write_design,
)
from vibrosweep.probes import ensemble_parameter_rows, evaluate_points

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


class Fake:
    """An evaluator of f(x) with error estimate ``error``; ``bad`` x values do not detach."""

    def __init__(self, f, error=1e-9, bad=()):
        self.f, self.error, self.bad, self.calls = f, error, bad, 0

    def __call__(self, cases, requests):
        self.calls += 1
        for c, x in requests:
            ok = not any(abs(x - b) < 1e-12 for b in self.bad)
            cases[c].add(x, self.f(x) if ok else math.nan, self.error, ok, False)


def solve_target(f, grid, target, **kw):
    case = _Case({})
    _solve_target([case], Fake(f, **kw), np.asarray(grid, dtype=float), target)
    return case


def solve_maximum(f, grid, **kw):
    case = _Case({})
    _solve_maximum([case], Fake(f, **kw), np.asarray(grid, dtype=float))
    return case


def test_the_root_of_a_monotone_function_is_found_within_the_error_estimate():
    case = solve_target(lambda x: x ** 3, [0.0, 1.0, 2.0, 3.0, 4.0], Target("f", 10.0),
                        error=1e-8)
    root = 10.0 ** (1 / 3)
    assert case.flag == "ok"
    assert abs(case.value - 10.0) <= 1e-8
    assert abs(case.answer - root) <= 1e-8 / (3 * root ** 2) * 1.01
    assert case.bracket[0] <= case.answer <= case.bracket[1]
    assert 2.0 <= case.bracket[0] and case.bracket[1] <= 3.0  # inside the grid's bracket


def test_at_most_targets_lower_bound_and_not_reached():
    down = solve_target(lambda x: 10 - x, [0.0, 5.0, 10.0], Target("f", 2.5, above=False))
    assert down.flag == "ok" and down.answer == pytest.approx(7.5, abs=1e-8)
    low = solve_target(lambda x: x, [1.0, 2.0], Target("f", 0.5))
    assert low.flag == "at_lower_bound" and low.answer == 1.0
    never = solve_target(lambda x: x, [1.0, 2.0], Target("f", 3.0))
    assert never.flag == "not_reached" and math.isnan(never.answer)


def test_a_dip_before_the_answer_is_reported_not_crossed_silently():
    values = {0.0: 0.0, 1.0: 2.0, 2.0: 1.0, 3.0: 3.0, 4.0: 5.0}
    f = lambda x: np.interp(x, list(values), list(values.values()))
    case = solve_target(f, list(values), Target("f", 4.0))
    assert case.flag == "non_monotone"
    assert case.answer == pytest.approx(3.5, abs=1e-8)


def test_a_jump_across_the_target_is_ill_conditioned_at_the_jump():
    case = solve_target(lambda x: 0.0 if x < 2.5 else 10.0, [0.0, 1.0, 2.0, 3.0, 4.0],
                        Target("f", 5.0))
    assert case.flag == "ill_conditioned"
    assert case.answer == pytest.approx(2.5, abs=2 * XTOL * 4.0)


def test_a_point_that_does_not_detach_before_the_crossing_stops_the_case():
    case = solve_target(lambda x: x, [0.0, 1.0, 2.0, 3.0], Target("f", 2.5), bad=(1.0,))
    assert case.flag == "not_detached" and math.isnan(case.answer)


def test_the_maximum_of_a_parabola_and_the_local_maxima_of_the_scan():
    case = solve_maximum(lambda x: 5.0 - (x - 1.3) ** 2, [0.0, 1.0, 2.0, 3.0], error=1e-10)
    assert case.flag == "ok" and case.local_maxima == 1
    # flat within the noise: |x - 1.3| <= sqrt(2 * noise)
    assert abs(case.answer - 1.3) <= math.sqrt(2e-10) * 2
    f = lambda x: math.sin(3 * x) + 0.3 * x
    two = solve_maximum(f, np.linspace(0.0, 3.0, 13), error=1e-10)
    assert two.local_maxima == 2
    from scipy.optimize import minimize_scalar
    best = minimize_scalar(lambda x: -f(x), bounds=(2.0, 3.0), method="bounded",
                           options={"xatol": 1e-10})
    assert two.answer == pytest.approx(best.x, abs=1e-4)
    edge = solve_maximum(lambda x: x, [0.0, 1.0, 2.0])
    assert edge.flag == "at_bound" and edge.answer == 2.0




def test_the_design_amplitude_run_again_gives_the_target_within_its_error(short_rig, tmp_path):
    grid = [60.0, 100.0, 160.0]  # 20 um resolves every period: slow
    data = short_rig({"amplitude_um": grid, "frequency_Hz": [200.0, 300.0]})
    result = design(data, vary="amplitude_um", target="pull_off_mN=800")
    coarse = vibrosweep.run(data, jobs=1)
    for row in result.rows:
        assert row["flag"] == "ok"
        f = coarse.pull_off_N.sel(frequency_Hz=row["frequency_Hz"]).values * 1e3
        assert (np.diff(f) > 0).all()  # monotone on this grid: the bracket is known
        k = int(np.searchsorted(f, 800.0))
        assert grid[k - 1] < row["amplitude_um"] < grid[k]
        again = vibrosweep.run(short_rig({"amplitude_um": [row["amplitude_um"]],
                                          "frequency_Hz": [row["frequency_Hz"]]}), jobs=1)
        value = float(again.pull_off_N.values.item()) * 1e3
        error = float(again.pull_off_error.values.item() * again.pull_off_N.values.item()
                      / again.pull_off.values.item()) * 1e3
        assert abs(value - 800.0) <= error
    path = write_design(result, tmp_path / "d.h5")
    back = vibrosweep.open_result(path)
    assert back.amplitude_um.dims == ("frequency_Hz",)
    assert back.amplitude_um.attrs["units"] == "um"
    np.testing.assert_allclose(back.amplitude_um.values, [r["amplitude_um"] for r in result.rows])
    assert back.status.attrs["flag_meanings"].split()[0] == "ok"


def test_the_maximiser_is_a_maximum_of_its_neighbourhood(short_rig):
    data = short_rig({"amplitude_um": [100.0], "frequency_Hz": [100.0, 200.0, 300.0]})
    (row,) = design(data, vary="frequency_Hz", maximize="enhancement").rows
    assert row["flag"] == "ok"
    x = row["frequency_Hz"]
    coarse = vibrosweep.run(data, jobs=1).enhancement.values.ravel()
    assert row["enhancement"] >= coarse.max()
    cfg = vibrosweep.load_config(data)
    ev = evaluate_points(cfg, [{"amplitude_um": 100.0, "frequency_Hz": x + d}
                               for d in (-0.5, 0.0, 0.5)])
    e = ev.value("enhancement")
    assert e[1] == pytest.approx(row["enhancement"], rel=1e-12)
    assert (e[[0, 2]] <= e[1] + ev.error("enhancement")[[0, 2]] + ev.error("enhancement")[1]).all()


def test_the_ensemble_quantile_reaches_the_target_in_that_fraction_of_the_draws(short_rig,
                                                                             synthetic_ensemble):
    ens = synthetic_ensemble(se=(0.03, 0.1, 0.03))
    data = short_rig({"amplitude_um": [60.0, 100.0], "frequency_Hz": [300.0]})
    n, q = 10, 0.9
    (row,) = design(data, vary="amplitude_um", target="pull_off_mN=800", ensemble=ens,
                    samples=n, quantile=q, draw="covariance", seed=1).rows
    assert row["samples"] == n and row["fraction_reached"] == 1.0
    x_q = row["amplitude_um_quantile"]
    assert row["amplitude_um_median"] <= x_q
    cfg = vibrosweep.load_config(data)
    sets = ensemble_parameter_rows(ens, n, seed=1, draw="covariance")
    ev = evaluate_points(cfg, [{"amplitude_um": x_q, "frequency_Hz": 300.0, **s} for s in sets])
    reached = ev.value("pull_off_mN") >= 800.0 - ev.error("pull_off_mN")
    assert reached.mean() >= q
    below = evaluate_points(cfg, [{"amplitude_um": x_q * 0.97, "frequency_Hz": 300.0, **s}
                                  for s in sets])
    assert (below.value("pull_off_mN") >= 800.0).mean() < q  # and not much less would do


def test_bad_targets_and_keys_are_one_line(short_rig, study_config):
    cfg = vibrosweep.load_config(short_rig({"amplitude_um": [20.0, 60.0],
                                            "frequency_Hz": [300.0]}))
    for text, message in (("pull_off_mN", "must be VARIABLE=VALUE"),
                          ("pull_of_mN=3", "did you mean 'pull_off_mN'"),
                          ("pull_off_mN=abc", "not a finite number")):
        with pytest.raises(ConfigError, match=message):
            parse_target(text, cfg)
    with pytest.raises(ConfigError, match="did you mean 'amplitude_um'"):
        design(cfg, vary="amplitude_mu", target="pull_off_mN=3")
    with pytest.raises(ConfigError, match="grid.frequency_Hz: --vary frequency_Hz needs it"):
        design(cfg, vary="frequency_Hz", target="pull_off_mN=3")
    with pytest.raises(ConfigError, match="exactly one of"):
        design(cfg, vary="amplitude_um")
    with pytest.raises(ConfigError, match="design solves the pull-off map study"):
        design(vibrosweep.load_config(CONFIGS / "preload_study.toml"), vary="amplitude_um",
               maximize="enhancement")
    dimensionless = study_config({"amplitude": [0.0, 8.0], "frequency": [16.62]})
    with pytest.raises(ConfigError, match="use a physical config"):
        design(dimensionless, vary="amplitude", target="pull_off=3", ensemble="x.json")


def test_the_band_of_an_ensemble_counts_draws_that_never_reach_as_beyond_the_range():
    from vibrosweep.design import _rows

    def case(answer, value=1.0, flag="ok"):
        c = _Case({"f": 1.0})
        c.answer, c.value, c.flag = answer, value, flag
        return c

    nominal = case(4.5)
    draws = [case(float(x)) for x in range(1, 10)] + [case(math.nan, math.nan, "not_reached")]
    target = Target("y", 1.0)
    (row,) = _rows([nominal, *draws], {"f": [1.0]}, 11, "x", "y", target, 0.9, True)
    assert row["x"] == 4.5 and row["samples"] == 10 and row["samples_flagged"] == 0
    assert row["fraction_reached"] == 0.9
    assert row["x_quantile"] == 9.0   # 9 of 10 draws reach the target at x = 9
    assert row["x_median"] == 5.0
    (strict,) = _rows([nominal, *draws], {"f": [1.0]}, 11, "x", "y", target, 0.95, True)
    assert strict["x_quantile"] is None  # only 90 % ever reach it
    values = [case(float(x), value=10.0 + x) for x in range(1, 10)]
    (best,) = _rows([nominal, *values], {"f": [1.0]}, 10, "x", "y", None, 0.5, True)
    assert best["x_band"] == [float(np.quantile(range(1, 10), 0.25)),
                              float(np.quantile(range(1, 10), 0.75))]
    assert best["y_median"] == 15.0
