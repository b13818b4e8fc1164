"""The crack-speed diagnostics (docs/output.md, "Crack speeds") against independent values: the
kernel's quadrature and peak formulas against exact polynomials; its maxima, RMS and time beyond
a speed against the same quantities computed in numpy from a raw history (every accepted step,
ã' recomputed from the stored state with physics.gent_schultz_rate); the cycle-skipping method
against a brute-force run of the same rig scene; the compiled kernel against its plain-Python
twin; the [calibration] section of a config and its fingerprint."""
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from vibrosweep import kernel as K
from vibrosweep import physics as ph
from vibrosweep.config import (
    ConfigError,
    config_fingerprint,
    config_from_dict,
    load_config,
)
from vibrosweep.models import point_history
from vibrosweep.output import point_values, speed_scale_um_per_s
from vibrosweep.parameters import DimensionlessParameters, Protocol, Vibration
from vibrosweep.solvers import HistoryOptions, SolverOptions, solve
from vibrosweep.status import Status

ROOT = Path(__file__).resolve().parents[2]
RIG = ROOT / "configs" / "reference_rig.toml"
STUDY = DimensionlessParameters(k=0.0774, zeta=0.0317, v0=9.168e-4, alpha=0.531,
                                preload=-6.547, rate=-1.0)
PROTOCOL = Protocol(vibration_on=1.0, unloading_start=3.0)
VIB = Vibration(8.0, 16.62)
RAW = HistoryOptions("raw", raw_stride=1, raw_max_samples=2_000_000)


def _brute(vibration=VIB, rtol=1e-10, history=RAW, params=STUDY, protocol=PROTOCOL):
    return solve(params, protocol, vibration,
                 SolverOptions(method="dopri5", rtol=rtol, atol=rtol * 1e-3,
                               error_estimate=False), history)


def _node_speeds(result, params=STUDY):
    """(t, ã') at every accepted step end, ã' from the stored state (a, δ) by the rate law."""
    h = result.history
    a, d = h["radius"], h["indentation"]
    g = 3.0 * (a * a - d) ** 2 / (8.0 * a)
    da = np.array([ph.gent_schultz_rate(x, params.v0, 1.0 / params.alpha) for x in g])
    return h["time"], da


# ---- the formulas -------------------------------------------------------------------------
@pytest.mark.parametrize("seed", range(5))
def test_the_slope_square_integral_is_exact_for_a_cubic(seed):
    rng = np.random.default_rng(seed)
    p = np.polynomial.Polynomial(rng.normal(size=4))
    t0, t1 = sorted(rng.uniform(-2, 2, size=2))
    dp = p.deriv()
    exact = (dp * dp).integ()(t1) - (dp * dp).integ()(t0)
    got = K.hermite_slope_square_integral(t0, t1, p(t0), p(t1), dp(t0), dp(t1))
    assert got == pytest.approx(exact, rel=1e-11)


@pytest.mark.parametrize("ta,tm,tc", [(0.0, 0.3, 1.0), (-1.0, 0.2, 0.25), (0.0, 0.9, 1.0)])
def test_the_parabola_peak_is_the_vertex_of_the_parabola(ta, tm, tc):
    peak, where, curv = 3.5, 0.27, 2.0

    def f(t):
        return peak - curv * (t - where) ** 2
    got = K.parabola_peak(ta, tm, tc, f(ta), f(tm), f(tc))
    inside = ta < where < tc
    assert got == pytest.approx(peak if inside else f(tm), rel=1e-12)
    # a minimum (closing speeds are maxima of +ã', opening ones of −ã'): the same, mirrored
    assert -K.parabola_peak(ta, tm, tc, -f(ta), -f(tm), -f(tc)) == pytest.approx(got, rel=1e-12)


# ---- against a raw history of the same run ------------------------------------------------
@pytest.fixture(scope="module")
def raw_run():
    result = _brute()
    assert result.status == Status.DETACHED
    return result


def test_the_maxima_are_those_of_the_steps_up_to_the_pull_off(raw_run):
    """The kernel's maxima are node values up to the pull-off's node, each peak raised to
    the vertex of the parabola through its node and the neighbours: they lie between the
    largest node value and that plus the largest change of ã' over one step at the peak
    (a peak between two nodes exceeds them by less than that)."""
    t, da = _node_speeds(raw_run)
    upto = t <= raw_run.t_pull_off + 1e-12
    for got, speeds in ((raw_run.max_opening_speed, -da), (raw_run.max_closing_speed, da)):
        k = int(np.argmax(np.where(upto, speeds, -np.inf)))
        node_max = speeds[k]
        slack = max(abs(speeds[k] - speeds[k - 1]), abs(speeds[k + 1] - speeds[k]))
        assert node_max * (1 - 1e-12) <= got <= node_max + slack
        assert slack < 1e-2 * node_max  # the bound itself is tight at this tolerance


def test_the_rms_at_pull_off_is_the_window_integral_of_the_history(raw_run):
    """RMS over [t_po − T, t_po] by the trapezoid rule on the raw nodes, the window's ends
    interpolated linearly; the trapezoid's own error is bounded by its change when every
    second node is dropped (Richardson: error ≈ that change / 3)."""
    t, da = _node_speeds(raw_run)
    T = VIB.period
    lo, hi = raw_run.t_pull_off - T, raw_run.t_pull_off

    def window_integral(tt, vv):
        grid = np.concatenate([[lo], tt[(tt > lo) & (tt < hi)], [hi]])
        return np.trapezoid(np.interp(grid, tt, vv), grid)

    fine = window_integral(t, da ** 2)
    coarse = window_integral(t[::2], da[::2] ** 2)
    ref = math.sqrt(fine / T)
    tol = abs(fine - coarse) / fine + 1e-9
    assert tol < 1e-2
    assert raw_run.rms_speed_at_pull_off == pytest.approx(ref, rel=tol)


def test_the_default_tolerance_agrees_with_the_tight_run(raw_run):
    """At rtol 1e-6 the step sequence is ~5x coarser: the maxima move by the sampling of the
    peak (parabola-refined: its error is third order, bounded here by 1 %; node values
    alone are 2 % low on this scene), the RMS, an integral, by the states' error."""
    loose = _brute(rtol=1e-6, history=HistoryOptions())
    assert loose.max_opening_speed == pytest.approx(raw_run.max_opening_speed, rel=1e-2)
    assert loose.max_closing_speed == pytest.approx(raw_run.max_closing_speed, rel=1e-2)
    assert loose.rms_speed_at_pull_off == pytest.approx(raw_run.rms_speed_at_pull_off, rel=1e-3)


def _time_beyond(t, da, hi, t_from, t_to):
    """Unloading time in [t_from, t_to] at opening speeds −ã' > hi, ã' linear per step."""
    total = 0.0
    for k in np.flatnonzero((t[:-1] >= t_from) & (t[1:] <= t_to)):
        s0, s1, dt = -da[k], -da[k + 1], t[k + 1] - t[k]
        if s0 > hi and s1 > hi:
            total += dt
        elif s0 > hi or s1 > hi:
            total += dt * (max(s0, s1) - hi) / abs(s1 - s0)
    return total


@pytest.mark.parametrize("share", [0.0, 0.3, 1.0])
def test_the_fraction_beyond_a_speed_on_a_constructed_case(raw_run, share):
    """Thresholds set from the run itself: above its largest opening speed (fraction 0
    exactly), at 30 % of it, and below every opening speed (the fraction of the unloading
    in which the crack opens at all); the reference counts the steps from t_u to the
    pull-off's node in numpy."""
    t, da = _node_speeds(raw_run)
    top = raw_run.max_opening_speed
    hi = {0.0: top * 1.001, 0.3: 0.3 * top, 1.0: 1e-300}[share]
    result = _brute(history=replace(RAW, speed_range=(hi * 1e-3 if hi > 1e-200 else hi, hi)))
    assert result.pull_off == raw_run.pull_off  # the range does not touch the solution
    end = t[np.searchsorted(t, result.t_pull_off - 1e-12)]  # the node the values are taken at
    ref = _time_beyond(t, da, hi, PROTOCOL.unloading_start, end)
    ref /= end - PROTOCOL.unloading_start
    if share == 0.0:
        assert result.beyond_speed_range == 0.0
    else:
        # the pull-off's node is that of the moving average's maximum or one step after
        step = np.max(np.diff(t[t <= end][-3:])) / (end - PROTOCOL.unloading_start)
        assert result.beyond_speed_range == pytest.approx(ref, abs=2 * step + 1e-12)
        assert 0.05 < result.beyond_speed_range < 1.0


def test_without_vibration_the_speed_up_to_the_pull_off_is_the_quasi_static_one():
    """Amplitude 0: the contact only opens during unloading, so the closing speed is 0 and the
    opening speed grows monotonically to the pull-off (the largest spring force): its maximum
    is the value at the pull-off's node (the node before or after the parabola-refined time
    of the maximum), and the RMS (no window: the instantaneous value) is that speed."""
    result = _brute(vibration=Vibration(0.0, 16.62))
    t, da = _node_speeds(result)
    assert result.max_closing_speed == 0.0
    k = np.searchsorted(t, result.t_pull_off - 1e-12)
    assert np.all(np.diff(-da[(t >= PROTOCOL.unloading_start) & (t <= t[k])]) >= -1e-15)
    node = min((k - 1, k), key=lambda j: abs(-da[j] - result.max_opening_speed))
    assert result.max_opening_speed == pytest.approx(-da[node], rel=1e-12)
    assert result.rms_speed_at_pull_off == pytest.approx(-da[node], rel=1e-12)


def test_no_speeds_where_there_is_no_pull_off():
    cut = replace(PROTOCOL, t_end=PROTOCOL.unloading_start + 1.0)
    result = _brute(protocol=cut, history=replace(RAW, speed_range=(1e-3, 1.0)))
    assert result.status == Status.TIME_LIMIT
    assert math.isnan(result.max_opening_speed) and math.isnan(result.rms_speed_at_pull_off)
    assert math.isnan(result.beyond_speed_range)


# ---- cycle skipping against brute force on the rig ------------------------------------------
def test_cycle_skipping_reports_the_speeds_of_brute_force_on_the_rig():
    """Reference rig, 20 µm at 300 Hz, calibrated to the shipped campaign's 0.5 .. 289 µm/s:
    the envelope method skips > 95 % of the periods. The closing maximum is in the onset
    transient, which both resolve with the same steps (equal to rounding); the opening
    maximum and the pull-off window lie in the resolved tail: they agree as the pull-offs
    do, up to the sampling of the peak by each run's own steps (1e-3); the fraction beyond
    289 µm/s over the skipped periods is estimated from the period-map evaluations at the
    nodes (docs/output.md): 2 % relative."""
    cfg = load_config(RIG, ["grid.amplitude_um=[20.0]", "grid.frequency_Hz=[300.0]",
                            "calibration.speed_range_um_per_s=[0.5, 289.0]"])
    scene = cfg.grid.scene(0)
    history = point_history(cfg.output, scene.scales)
    runs = {m: solve(scene.params, scene.protocol, scene.vibration,
                     replace(cfg.solver, method=m, error_estimate=False), history)
            for m in ("envelope", "dopri5")}
    env, brute = runs["envelope"], runs["dopri5"]
    assert env.method == "envelope" and env.periods_skipped > 0.95 * brute.periods_resolved
    assert env.pull_off == pytest.approx(brute.pull_off, rel=1e-6)
    assert env.max_closing_speed == pytest.approx(brute.max_closing_speed, rel=1e-12)
    assert env.max_opening_speed == pytest.approx(brute.max_opening_speed, rel=1e-3)
    assert env.rms_speed_at_pull_off == pytest.approx(brute.rms_speed_at_pull_off, rel=1e-4)
    assert env.beyond_speed_range == pytest.approx(brute.beyond_speed_range, rel=2e-2)
    assert 0.1 < brute.beyond_speed_range < 0.9  # the threshold cuts the unloading


# ---- the compiled kernel against its plain-Python twin ----------------------------------------
TWIN_SCRIPT = r"""
import json
from vibrosweep.parameters import DimensionlessParameters, Protocol, Vibration
from vibrosweep.solvers import HistoryOptions, SolverOptions, solve
p = DimensionlessParameters(k=0.0774, zeta=0.0317, v0=9.168e-4, alpha=0.531, preload=-6.547,
                            rate=-20.0)
out = {}
for name, vib in (("vibrating", Vibration(4.0, 16.62)), ("still", Vibration(0.0, 16.62))):
    r = solve(p, Protocol(0.5, 1.0), vib, SolverOptions(method="dopri5", error_estimate=False),
              HistoryOptions(speed_range=(0.01, 0.5)))
    out[name] = [r.n_steps, r.pull_off, r.max_opening_speed, r.max_closing_speed,
                 r.rms_speed_at_pull_off, r.beyond_speed_range]
print(json.dumps(out))
"""


def test_compiled_kernel_matches_its_plain_python_twin(run_twin):
    compiled, python = run_twin(TWIN_SCRIPT, False), run_twin(TWIN_SCRIPT, True)
    for name in ("vibrating", "still"):
        c, p = compiled[name], python[name]
        assert c[0] == p[0]  # the same steps
        np.testing.assert_allclose(c[1:], p[1:], rtol=1e-12)
        assert all(math.isfinite(v) for v in c[1:])
        assert 0.0 < c[5] < 1.0


# ---- configs ---------------------------------------------------------------------------------
def _rig_dict(**calibration):
    import tomllib
    data = tomllib.loads(RIG.read_text())
    if calibration:
        data["calibration"] = calibration
    return data


def test_an_absent_calibration_leaves_the_config_as_it_was():
    plain = config_from_dict(_rig_dict())
    assert "calibration" not in plain.resolved and "speed_range" not in plain.resolved["output"]
    assert plain.output.speed_range_um_per_s is None and plain.output.speed_range is None
    calibrated = config_from_dict(_rig_dict(speed_range_um_per_s=[0.5, 289.0]))
    assert calibrated.output.speed_range_um_per_s == (0.5, 289.0)
    assert config_fingerprint(calibrated) != config_fingerprint(plain)
    again = config_from_dict(calibrated.resolved)  # resolved loads back equal
    assert again == calibrated and config_fingerprint(again) == config_fingerprint(calibrated)


@pytest.mark.parametrize("calibration,match", [
    ({"speed_range_um_per_s": [289.0, 0.5]}, r"calibration.speed_range_um_per_s = .*low <= high"),
    ({"speed_range_um_per_s": 289.0}, r"calibration.speed_range_um_per_s = .*\[low, high\]"),
    ({"speed_range_um_per_s": [0.5, "fast"]}, r"calibration.speed_range_um_per_s\[1\]"),
    ({"speed_range": [0.5, 289.0]},
     r"calibration.speed_range = .*physical config use speed_range_um_per_s"),
    ({"range": [0.5, 289.0]}, r"calibration.range = .*unknown key"),
])
def test_a_bad_calibration_is_one_config_error(calibration, match):
    with pytest.raises(ConfigError, match=match):
        config_from_dict(_rig_dict(**calibration), "rig.toml")


def test_the_calibration_is_not_an_output_key():
    data = _rig_dict()
    data["output"] = {"speed_range": [0.1, 1.0]}
    with pytest.raises(ConfigError, match="output.speed_range = .*unknown key"):
        config_from_dict(data)


def test_a_point_converts_the_physical_range_and_speeds_with_its_own_scales():
    """a_r ω_n from the rig's own numbers: v0 [µm/s] over the dimensionless ṽ0."""
    cfg = config_from_dict(_rig_dict(speed_range_um_per_s=[0.5, 289.0]))
    scene = cfg.grid.scene(0)
    unit = cfg.rig.v0 * 1e6 / scene.params.v0
    assert speed_scale_um_per_s(scene.scales) == pytest.approx(unit, rel=1e-12)
    history = point_history(cfg.output, scene.scales)
    np.testing.assert_allclose(history.speed_range, (0.5 / unit, 289.0 / unit), rtol=1e-12)
    assert point_history(cfg.output, None) is cfg.output
    result = replace(_brute(rtol=1e-6, history=HistoryOptions()))
    values = point_values(result, scene.scales)
    assert values["max_crack_speed_um_per_s"] == pytest.approx(
        result.max_opening_speed * unit, rel=1e-12)
    assert values["rms_crack_speed_at_pull_off_um_per_s"] == pytest.approx(
        result.rms_speed_at_pull_off * unit, rel=1e-12)


def test_a_refined_solve_reports_the_fraction_too(monkeypatch):
    """A point refined before it is judged reports its most accurate solve: that solve must
    have had the calibrated range too (the further solves keep no histories, but the range).
    The agreement test is made to fail once and pass twice, forcing two escalations."""
    from vibrosweep import solvers
    verdicts = iter([False, True, True])
    monkeypatch.setattr(solvers, "_agree", lambda *_: next(verdicts))
    fast = replace(STUDY, rate=-20.0)
    result = solve(fast, Protocol(0.5, 1.0), Vibration(4.0, 16.62),
                   SolverOptions(method="dopri5", error_estimate=True),
                   HistoryOptions(speed_range=(0.01, 0.5)))
    assert result.n_escalations == 2 and "reported from the solve at rtol 1e-09" in result.message
    assert 0.0 < result.beyond_speed_range < 1.0


def test_the_extrapolation_flag_follows_the_fraction(raw_run):
    """Thresholds set from the tight run's largest opening speed: above it (within: 1), at
    30 % of it (extrapolated: 2), none (unknown: 0); and no pull-off (unknown: 0)."""
    top = raw_run.max_opening_speed
    codes = []
    for speed_range in ((top * 1e-3, top * 1.001), (top * 1e-3, top * 0.3), None):
        result = _brute(rtol=1e-6, history=HistoryOptions(speed_range=speed_range))
        codes.append(point_values(result)["rate_law_extrapolated"])
    assert codes == [1, 2, 0]
    no_pull_off = _brute(protocol=replace(PROTOCOL, t_end=PROTOCOL.unloading_start + 1.0),
                         history=HistoryOptions(speed_range=(1e-3, 1.0)))
    assert point_values(no_pull_off)["rate_law_extrapolated"] == 0


def test_a_dimensionless_config_gives_the_range_in_a_r_omega_n():
    data = {"parameters": {"units": "dimensionless", **{k: getattr(STUDY, k) for k in (
                "k", "zeta", "v0", "alpha", "preload", "rate")}},
            "protocol": {"vibration_on": 1.0, "unloading_start": 3.0},
            "grid": {"amplitude": [8.0], "frequency": [16.62]},
            "calibration": {"speed_range": [0.01, 0.5]}}
    cfg = config_from_dict(data)
    assert cfg.output.speed_range == (0.01, 0.5) and cfg.output.speed_range_um_per_s is None
    assert point_history(cfg.output, None).speed_range == (0.01, 0.5)
    data["calibration"] = {"speed_range_um_per_s": [0.5, 289.0]}
    with pytest.raises(ConfigError, match="dimensionless config use speed_range"):
        config_from_dict(data)
