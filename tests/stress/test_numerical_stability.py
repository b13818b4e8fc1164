"""Numerical stability over the whole parameter space (issue #6): every run ends, in time, with a
documented status that explains its numbers.

Three parts:

* property-based draws (hypothesis) over k̃ 0.01–1, ζ 0–0.3 (0 included), α 0.15–0.95,
  ṽ0 1e-6–1, f̃ 0.1–300, X̃_b from 0 to past detachment at onset, r̃ −1e-4 to −3, preload −50
  to just below the JKR pull-off, for each of the methods auto / envelope / dopri5, checked by
  the contract of a sweep point (:func:`vibrosweep.stress_contract.violations`, which
  ``scripts/stress.py`` uses too, so that the suite and the script check the same thing); a
  larger version is marked ``slow``;
* the hazards of docs/model.md §3 as named regression cases, each solved by every method;
* bitwise independence of the results from the number of workers and the chunking, through
  the real CLI and its HDF5 file.

Each draw has a short protocol whose ``t_end`` is bounded (``stress.bounded_end``): a slow
unloading rate then ends in ``time_limit``, which is a documented outcome.
"""
from __future__ import annotations

import math
import os
import subprocess
import sys
import time
import warnings
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from vibrosweep import stress_contract as stress
from vibrosweep.parameters import (REFERENCE_RIG, DimensionlessParameters, Protocol, Vibration,
                                   to_dimensionless)
from vibrosweep.physics import initial_state
from vibrosweep.solvers import SolverOptions, select_method, solve
from vibrosweep.status import Status

ROOT = Path(__file__).resolve().parents[2]

#: Wall-clock limit of one draw [s]; the contract allows stress.WALL_SLACK on top.
MAX_WALL = 4.0
STUDY = dict(k=0.0774, zeta=0.0317, v0=9.168e-4, alpha=0.531, preload=-6.547, rate=-1.0)
FAST = Protocol(vibration_on=5.0, unloading_start=20.0)


@pytest.fixture(scope="module", autouse=True)
def compiled_kernel():
    """Load the compiled kernels once, so no draw's wall time is numba's loading time."""
    stress.warm_up()


def assert_contract(result, params, protocol, vibration, options, elapsed):
    bad = stress.violations(result, protocol, options, elapsed, params)
    assert not bad, f"{bad}\nresult: {result}"


# ------------------------------------------------------------------------ property-based draws
def _log_uniform(low_exp: float, high_exp: float):
    return st.floats(low_exp, high_exp).map(lambda e: 10.0 ** e)


@st.composite
def scenes(draw, method: str):
    """(params, protocol, vibration, error_estimate) over the ranges of issue #6."""
    k = min(draw(_log_uniform(-2, 0)), 1.0)
    zeta = draw(st.one_of(st.just(0.0), st.floats(0.0, 0.3)))
    alpha = draw(st.floats(0.15, 0.95))
    v0 = min(draw(_log_uniform(-6, 0)), 1.0)
    frequency = min(draw(_log_uniform(-1, math.log10(300))), 300.0)
    rate = -min(draw(_log_uniform(-4, math.log10(3))), 3.0)
    preload = draw(st.one_of(st.floats(-50.0, 1.49),
                             st.sampled_from([-50.0, 0.0, 1.49, 1.4999])))
    params = DimensionlessParameters(k=k, zeta=zeta, v0=v0, alpha=alpha, preload=preload,
                                     rate=rate)
    # amplitudes up to 2.5 x (|δ̃0| + 2): well past detachment at vibration onset
    scale = abs(initial_state(params).indentation) + 2.0
    fraction = draw(st.floats(0.01, 2.5) if method == "envelope"
                    else st.one_of(st.just(0.0), st.floats(0.0, 2.5)))
    vibration = Vibration(fraction * scale, frequency)
    vibration_on = draw(st.floats(0.0, 2.0))
    unloading_start = vibration_on + draw(st.floats(0.0, 5.0))
    protocol = Protocol(vibration_on, unloading_start,
                        stress.bounded_end(params, unloading_start, frequency))
    error_estimate = draw(st.sampled_from([False, False, False, True]))
    return params, protocol, vibration, error_estimate


def _check_draw(method, scene):
    params, protocol, vibration, error_estimate = scene
    options = SolverOptions(method=method, max_wall_seconds=MAX_WALL,
                            error_estimate=error_estimate)
    start = time.perf_counter()
    result = solve(params, protocol, vibration, options)
    elapsed = time.perf_counter() - start
    assert_contract(result, params, protocol, vibration, options, elapsed)
    event(f"status {result.status.label}")
    if method != "auto":
        assert result.method.split("(")[0] == method
    return result


_SETTINGS = dict(deadline=None, derandomize=True, database=None,
                 suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@pytest.mark.parametrize("method", ["auto", "envelope", "dopri5"])
@settings(max_examples=60, **_SETTINGS)
@given(data=st.data())
def test_every_draw_ends_in_time_with_a_status_that_explains_its_numbers(method, data):
    _check_draw(method, data.draw(scenes(method)))


@pytest.mark.slow
@pytest.mark.parametrize("method", ["auto", "envelope", "dopri5"])
@settings(max_examples=500, **_SETTINGS)
@given(data=st.data())
def test_every_draw_ends_in_time_with_a_status_that_explains_its_numbers_long(method, data):
    _check_draw(method, data.draw(scenes(method)))


def test_the_stress_script_runs_and_prints_its_table():
    # run as a user runs it, against this tree's package (tests import nothing from scripts/)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "stress.py"), "--draws", "6",
                          "--seed", "3", "--max-wall", "3"], capture_output=True, text=True,
                         timeout=600, env=env)
    assert out.returncode in (0, 1), out.stderr
    table = out.stdout
    for row in ("draws", "status detached", "failures (contract violations)", "slowest point",
                "total wall"):
        assert row in table


def test_a_draw_gives_the_same_bits_when_solved_again():
    """Determinism in one process: nothing of a run leaks into the next (wall time aside)."""
    rng = np.random.default_rng(11)
    for _ in range(6):
        params, protocol, vibration, method, _ = stress.draw_scene(rng)
        options = SolverOptions(method=method, max_wall_seconds=MAX_WALL, error_estimate=False)
        first, second = (solve(params, protocol, vibration, options) for _ in range(2))
        if Status.WALL_TIME_LIMIT in (first.status, second.status):
            continue  # where the wall clock stops a run is not deterministic
        assert replace(first, wall_time=0.0) == replace(second, wall_time=0.0)


# --------------------------------------------------------------------- named regression cases
RIG, RIG_SCALES = to_dimensionless(REFERENCE_RIG)
RIG_160UM_200HZ = Vibration(160e-6 / RIG_SCALES.indentation,
                            2 * math.pi * 200.0 / REFERENCE_RIG.natural_frequency)

#: name -> (params, protocol, vibration, the status every method must give)
HAZARDS = {
    # docs/model.md §3: G → 0 in the closing phase of each cycle (stiff, domain-limited steps)
    "G->0 closing phase": (STUDY, FAST, Vibration(8.0, 16.62), Status.DETACHED),
    # large X̃_b: contact lost at vibration onset, a result, not a crash
    "detachment at onset": (STUDY, FAST, Vibration(30.0, 16.62), Status.DETACHED_AT_ONSET),
    # α = 0.15: ã' ~ (G - 1)^6.7, the contact vanishes in ~1e-13 time units
    "steep rate law, vibrated": ({**STUDY, "alpha": 0.15, "v0": 1e-2}, Protocol(0.0, 5.0),
                                 Vibration(8.0, 16.62), Status.DETACHED_AT_ONSET),
    "steep rate law, slow crack": ({**STUDY, "alpha": 0.15, "v0": 1e-6}, Protocol(0.0, 5.0),
                                   Vibration(8.0, 16.62), Status.DETACHED_AT_ONSET),
    "steep rate law, no vibration": ({**STUDY, "alpha": 0.15, "v0": 1e-2}, Protocol(0.0, 5.0),
                                     Vibration(0.0, 1.0), Status.DETACHED),
    # no damping: the onset transient never decays
    "zeta = 0": ({**STUDY, "zeta": 0.0}, FAST, Vibration(8.0, 16.62), Status.DETACHED),
    "v0 = 1": ({**STUDY, "v0": 1.0}, FAST, Vibration(8.0, 16.62), Status.DETACHED_AT_ONSET),
    "preload -50": ({**STUDY, "preload": -50.0, "rate": -3.0}, FAST, Vibration(8.0, 16.62),
                    Status.DETACHED),
    "preload 1.49": ({**STUDY, "preload": 1.49}, FAST, Vibration(0.5, 16.62), Status.DETACHED),
    "preload 1.49, no vibration": ({**STUDY, "preload": 1.49}, FAST, Vibration(0.0, 16.62),
                                   Status.DETACHED),
    "slowest rate, bounded": ({**STUDY, "rate": -1e-4}, Protocol(0.0, 1.0, 30.0),
                              Vibration(8.0, 16.62), Status.TIME_LIMIT),
    # the reference rig at 160 µm, 200 Hz, unloading sped up to r̃ = -1 (the explicit method's
    # hardest scene the issue names)
    "rig 160 um 200 Hz": ({**asdict(RIG), "rate": -1.0}, Protocol(0.0, 10.0), RIG_160UM_200HZ,
                          Status.DETACHED),
}
METHODS = ("auto", "envelope", "dopri5", "rosenbrock")


@pytest.mark.parametrize("name", list(HAZARDS))
def test_each_hazard_ends_with_its_status_by_every_method(name):
    params, protocol, vibration, expected = HAZARDS[name]
    params = DimensionlessParameters(**params)
    pull_offs = {}
    for method in METHODS:
        options = SolverOptions(method=method, max_wall_seconds=20.0, error_estimate=False)
        start = time.perf_counter()
        result = solve(params, protocol, vibration, options)
        assert_contract(result, params, protocol, vibration, options, time.perf_counter() - start)
        assert result.status == expected, (method, result.message)
        if expected == Status.DETACHED:
            pull_offs[method] = result.pull_off
        if expected == Status.DETACHED_AT_ONSET:
            assert protocol.vibration_on < result.t_detach < protocol.unloading_start
            assert "before unloading" in result.message
    if pull_offs:  # the methods agree where they all resolve the scene (rosenbrock: order 2)
        reference = pull_offs["dopri5"]
        for method, value in pull_offs.items():
            assert value == pytest.approx(reference, rel=1e-4), method


def test_amplitudes_up_to_and_past_detachment_at_onset_all_end_with_a_result():
    """X̃_b from 0 across the onset-detachment threshold in small steps: every point is
    detached (with a pull-off) or detached at onset, and both occur."""
    params = DimensionlessParameters(**STUDY)
    statuses = []
    for amplitude in np.linspace(0.0, 34.0, 18):
        vibration = Vibration(float(amplitude), 16.62)
        options = SolverOptions(max_wall_seconds=MAX_WALL, error_estimate=False)
        start = time.perf_counter()
        result = solve(params, FAST, vibration, options)
        assert_contract(result, params, FAST, vibration, options, time.perf_counter() - start)
        statuses.append(result.status)
    assert set(statuses) == {Status.DETACHED, Status.DETACHED_AT_ONSET}
    assert statuses[0] == Status.DETACHED and statuses[-1] == Status.DETACHED_AT_ONSET


def test_the_explicit_method_on_the_rig_at_160um_200Hz_needs_no_fallback():
    """On the reference rig the explicit steps never collapse (no Rosenbrock step), even at
    160 µm and 200 Hz: measured here, because the issue expected a collapse there (a random
    search of ~3000 scenes over the issue's ranges found no scene with a fallback either;
    the fallback itself is exercised by the next test)."""
    params = DimensionlessParameters(**{**asdict(RIG), "rate": -1.0})
    result = solve(params, Protocol(0.0, 10.0), RIG_160UM_200HZ,
                   SolverOptions(method="dopri5", error_estimate=False))
    assert result.status == Status.DETACHED
    assert result.n_fallbacks == 0 and result.n_stiff_steps == 0
    assert result.n_rejected < 0.2 * result.n_steps


FALLBACK_CHILD = """
import json, sys
import vibrosweep.kernel as K
from vibrosweep.parameters import DimensionlessParameters, Protocol, Vibration
from vibrosweep.solvers import SolverOptions, solve
# the explicit step "collapses" as soon as it falls below this fraction of a period
K.H_MIN_EXPLICIT = float(sys.argv[1])
# the step-size controller alone (no limit by the period before, kernel._step_limit): its
# rejection on entering each closing phase is where the collapse is detected
K.PERIOD_STEP_ERROR = float("inf")
params = DimensionlessParameters(**json.loads(sys.argv[2]))
r = solve(params, Protocol(0.0, 1.0), Vibration(8.0, 16.62),
          SolverOptions(method="dopri5", error_estimate=False))
print(json.dumps(dict(status=int(r.status), pull_off=r.pull_off, n_fallbacks=r.n_fallbacks,
                      n_stiff_steps=r.n_stiff_steps, n_steps=r.n_steps)))
"""


def test_when_the_explicit_step_collapses_mid_run_the_rosenbrock_fallback_carries_it():
    """No natural scene makes the explicit step collapse (see above), so the collapse is
    forced: in the pure-Python twin of the kernel (NUMBA_DISABLE_JIT=1) the collapse threshold
    H_MIN_EXPLICIT is raised from 1e-9 to 3e-3 periods, which every closing phase of the cycle
    crosses, and the steps are not limited by the period before (a collapse is detected at a
    rejection, which that limit makes rare). The run must switch to Rosenbrock and back many
    times and still detach with the compiled, fallback-free pull-off."""
    params = {**STUDY, "rate": -3.0}
    reference = solve(DimensionlessParameters(**params), Protocol(0.0, 1.0),
                      Vibration(8.0, 16.62), SolverOptions(method="dopri5", error_estimate=False))
    assert reference.status == Status.DETACHED and reference.n_fallbacks == 0
    import json
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    out = subprocess.run([sys.executable, "-c", FALLBACK_CHILD, "3e-3", json.dumps(params)],
                         capture_output=True, text=True, timeout=300, env=env)
    assert out.returncode == 0, out.stderr
    forced = json.loads(out.stdout)
    assert forced["status"] == Status.DETACHED
    assert forced["n_fallbacks"] > 10 and forced["n_stiff_steps"] > 100
    assert forced["pull_off"] == pytest.approx(reference.pull_off, rel=1e-4)


@pytest.mark.parametrize("method", ["auto", "dopri5", "envelope"])
@pytest.mark.parametrize("frequency", [0.1, 0.3])
def test_a_detachment_within_the_first_vibration_period_has_a_pull_off(frequency, method):
    """Inside the issue's ranges: k̃ = 1, r̃ = -3 detach ~15 time units after onset, shorter
    than the period 2π/f̃ = 63 (f̃ = 0.1) or 21 (f̃ = 0.3). The window of the moving average
    then reaches back into the rest before onset (its value is checked against an independent
    one in tests/unit/test_kernel.py)."""
    params = DimensionlessParameters(**{**STUDY, "k": 1.0, "rate": -3.0})
    protocol = Protocol(0.0, 0.5)
    vibration = Vibration(0.5, frequency)
    options = SolverOptions(method=method, max_wall_seconds=MAX_WALL)
    start = time.perf_counter()
    result = solve(params, protocol, vibration, options)
    assert_contract(result, params, protocol, vibration, options, time.perf_counter() - start)
    assert result.status == Status.DETACHED
    assert result.t_detach < vibration.period  # the scene is what it claims
    assert math.isfinite(result.pull_off), result
    assert math.isfinite(result.pull_off_error) and not result.ill_conditioned


#: Vibrations far slower than the run (periods 6e4 to 6e12 time units; the run lasts ~220).
#: X̃_b sin(f̃ t) stays below 2e-2 X̃_b over the run, so at X̃_b = 1e-9 the trajectory is the one
#: without vibration to ~1e-9: the detachment time must agree to far better than 1e-3.
CRAWLING = (1e-4, 1e-8, 1e-12)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("frequency", CRAWLING)
def test_a_vibration_much_slower_than_the_run_leaves_the_detachment_as_without_vibration(
        frequency, method):
    """The kernel's vanish time and minimum steps are measured in τ = min(T̃, 1), not in
    periods: measured in periods, f̃ = 1e-8 detached at t = 119 instead of 219 and f̃ = 1e-12
    ended in solver_failure."""
    params = DimensionlessParameters(**STUDY)
    options = SolverOptions(method=method, error_estimate=False, max_wall_seconds=20.0)
    still = solve(params, Protocol(0.0, 2.0), Vibration(0.0, 1.0), options)
    crawling = solve(params, Protocol(0.0, 2.0), Vibration(1e-9, frequency), options)
    assert still.status == crawling.status == Status.DETACHED, crawling.message
    # measured: within 2e-13 (dopri5); the 1e-9 vibration and the tolerance allow far less
    # than this 1e-8 (the vanish rule alone moves detachment by ~1e-6 time units in 220)
    assert crawling.t_detach == pytest.approx(still.t_detach, rel=1e-8)
    assert crawling.n_fallbacks == still.n_fallbacks


@pytest.mark.parametrize("frequency", [5e-324, 1e-307, 9.9e-13])
def test_a_period_beyond_double_precision_is_refused(frequency):
    """f̃ = 5e-324 has the period inf, f̃ = 1e-307 overflows the rest window's integral
    F̃_c0 T̃ (found while fixing the slow-vibration bug: before, detached with a NaN pull-off
    and an infinite abar_before_unload). Frequencies below parameters.MIN_FREQUENCY = 1e-12,
    the smallest measured to agree with no vibration, are refused with the allowed range
    (the solver also ends such a run in solver_failure, should one be built by hand)."""
    with pytest.raises(ValueError, match=r"frequency = .*: must be a number in \[1e-12, 100000\]"):
        Vibration(1.0, frequency)


#: Scenes where the cycle-skipping method ("auto" picks it) ended 0.3-9 % from brute force while
#: its error estimate claimed a few 1e-6 (the two start-up macro-steps after the unloading kink
#: had no error control; found by this suite, fixed in b2e2512): name -> (params, protocol,
#: vibration)
ENVELOPE_MISSES = {
    "study with k = 1": ({**STUDY, "k": 1.0}, FAST, Vibration(4.0, 16.62)),
    "fast unloading, stiff spring": (dict(k=0.84, zeta=0.14, v0=0.24, alpha=0.19, preload=-7.9,
                                          rate=-2.7), Protocol(0.7, 3.9, 11.5),
                                     Vibration(4.1, 80.6)),
}


@pytest.mark.parametrize("name", list(ENVELOPE_MISSES))
def test_auto_agrees_with_brute_force_or_says_it_is_unsure(name):
    params, protocol, vibration = ENVELOPE_MISSES[name]
    params = DimensionlessParameters(**params)
    assert select_method(SolverOptions(), params, vibration) == "envelope"
    brute = solve(params, protocol, vibration, SolverOptions(method="dopri5", rtol=1e-8,
                                                              atol=1e-11))
    auto = solve(params, protocol, vibration, SolverOptions(method="auto"))
    assert brute.status == auto.status == Status.DETACHED
    difference = abs(auto.pull_off - brute.pull_off)
    assert auto.ill_conditioned or difference <= max(10 * auto.pull_off_error,
                                                     1e-4 * abs(brute.pull_off)), (
        f"auto {auto.pull_off!r} ± {auto.pull_off_error:.1g} vs brute force {brute.pull_off!r}")


# ----------------------------------------------------------- workers and chunking, bit for bit
WORKER_GRID = """\
[parameters]
units = "dimensionless"
k = 0.5
zeta = 0.0
v0 = 0.2
alpha = 0.2
preload = -20.0
rate = -2.5

[protocol]
vibration_on = 0.5
unloading_start = 3.0
t_end = 60.0

[grid]
amplitude = [0.0, 3.0, 12.0]
frequency = [2.0, 80.0]
"""


def test_results_are_the_same_bits_for_any_number_of_workers_and_chunks(tmp_path):
    """A stress-like 3 x 2 grid (ζ = 0, α = 0.2, fast crack, steep preload; brute force below
    the contact resonance, cycle skipping above, a shared amplitude-0 row, detachments at
    onset) through the CLI with -j 1 (in process, chunks of 2 points) and -j 2 (two loky
    workers, chunks of 1, in completion order): every stored variable but the wall time is
    bitwise equal."""
    import xarray as xr
    from click.testing import CliRunner

    from vibrosweep.cli import main

    config = tmp_path / "grid.toml"
    config.write_text(WORKER_GRID)
    maps = {}
    for jobs in (1, 2):
        output = tmp_path / f"j{jobs}.h5"
        result = CliRunner().invoke(main, ["run", str(config), "-o", str(output), "-j",
                                           str(jobs), "-q", "--set",
                                           'execution.small_run="workers"'],
                                    catch_exceptions=False)
        assert result.exit_code == 0, result.output
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            with xr.open_dataset(output, engine="h5netcdf") as ds:
                maps[jobs] = ds.load()
    statuses = set(maps[1].status.values.ravel())
    assert {Status.DETACHED, Status.DETACHED_AT_ONSET} <= statuses
    for jobs in (2,):
        for name in maps[1].data_vars:
            if name == "wall_time":
                continue
            np.testing.assert_array_equal(maps[1][name].values, maps[jobs][name].values,
                                          err_msg=f"{name} with -j {jobs}")
