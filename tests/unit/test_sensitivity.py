"""Sensitivities (vibrosweep.sensitivity): the elasticities against finite differences of runs
made by hand, the step rule and the noise flag on constructed numbers, the file's layout, and
the linearised variance against an ensemble run with the same draws."""
import math

import numpy as np
import pytest

import vibrosweep
from vibrosweep.config import ConfigError
from vibrosweep.ensemble import to_fitted_scale
from vibrosweep.probes import ensemble_parameter_rows, evaluate_points
from vibrosweep.sensitivity import (
    FLAGS,
    MAX_STEP,
    MIN_STEP,
    NOISE_FACTOR,
    _difference,
    centred_on,
    linearised_variance,
    sensitivities,
    step_for,
    write_sensitivities,
)

#: a short rig scene: 2 s of vibration before unloading




def test_step_rule_is_the_cube_root_of_the_relative_error_within_its_bounds():
    assert step_for(1.0, 1e-6, 1e-9) == pytest.approx(1e-2, rel=1e-12)
    assert step_for(-2.0, 2e-5, 1e-9) == pytest.approx((1e-5) ** (1 / 3))
    assert step_for(1.0, 1e-15, 1e-12) == MIN_STEP          # tiny error: the floor
    assert step_for(1.0, 0.5, 1e-6) == MAX_STEP             # huge error: the ceiling
    assert step_for(1.0, math.nan, 1e-6) == pytest.approx(1e-2)  # not estimated: rtol


def test_a_difference_inside_the_noise_is_flagged_and_a_kink_is_told_apart():
    # F = 10, ε = 1e-3 at each run: noise 2e-3; a difference of 1e-3 is inside it
    inside = _difference(0.01, 10.0, 1e-3, 10.0005, 1e-3, 9.9995, 1e-3, True, False)
    assert FLAGS[inside.flag] == "step_in_noise"
    assert inside.value == pytest.approx(1e-3 / (2 * 0.01 * 10.0))
    assert inside.error == pytest.approx(2e-3 / (2 * 0.01 * 10.0))
    smooth = _difference(0.01, 10.0, 1e-6, 10.1, 1e-6, 9.9, 1e-6, True, False)
    assert FLAGS[smooth.flag] == "ok" and smooth.value == pytest.approx(1.0)
    kink = _difference(0.01, 10.0, 1e-6, 10.1, 1e-6, 10.1, 1e-6, True, False)  # |x| at 0
    assert FLAGS[kink.flag] == "nonsmooth"
    assert FLAGS[_difference(0.01, 10.0, 1e-6, 10.1, 1e-6, 9.9, 1e-6, False, False).flag] \
        == "not_detached"
    assert NOISE_FACTOR >= 2


def test_elasticities_equal_finite_differences_of_two_runs_by_hand(short_rig):
    """Three points; for each of three parameters: F(p(1+h)) and F(p(1-h)) from two
    single-point runs (vibrosweep.pull_off in this process, not the points grids through
    run that the sensitivities use), h the step the file reports."""
    amplitudes = [40.0, 100.0, 160.0]
    data = short_rig({"amplitude_um": amplitudes, "frequency_Hz": [300.0]})
    names = {"work_of_adhesion": "work_of_adhesion_mJ_per_m2", "alpha": "alpha",
             "stiffness": "stiffness_N_per_m"}
    ds = sensitivities(data, list(names), jobs=1)
    params = vibrosweep.load_config(data).resolved["parameters"]
    for name, key in names.items():
        assert (ds[f"sensitivity_{name}_flag"].values == 0).all()
        for i, amplitude in enumerate(amplitudes):
            h = float(ds[f"sensitivity_{name}_step"].values.ravel()[i])
            p = params[key]
            point = {"amplitude_um": amplitude, "frequency_Hz": 300.0}
            f0 = vibrosweep.pull_off(data, **point).pull_off_N
            fp = vibrosweep.pull_off(data, **point, **{key: p * (1 + h)}).pull_off_N
            fm = vibrosweep.pull_off(data, **point, **{key: p * (1 - h)}).pull_off_N
            assert float(ds.pull_off_N.values.ravel()[i]) == pytest.approx(f0, rel=1e-12)
            by_hand = (fp - fm) / (2 * h * f0)
            assert ds[f"sensitivity_{name}"].values.ravel()[i] == pytest.approx(by_hand,
                                                                               rel=1e-3)


def test_a_parameter_that_does_not_move_the_pull_off_is_retried_and_flagged(short_rig):
    """The preload is forgotten by the end of the dwell on the rig (|e| ~ 1e-6 at h = 1 %):
    retried at MAX_STEP, still inside 10x the noise, flagged step_in_noise."""
    ds = sensitivities(short_rig({"amplitude_um": [100.0], "frequency_Hz": [300.0]}),
                       ["preload", "modulus"], jobs=1)
    one = {name: ds[name].values.item() for name in ds.data_vars}
    assert FLAGS[one["sensitivity_preload_flag"]] == "step_in_noise"
    assert one["sensitivity_preload_step"] == MAX_STEP
    assert abs(one["sensitivity_preload"]) < NOISE_FACTOR * one["sensitivity_preload_error"]
    assert FLAGS[one["sensitivity_modulus_flag"]] == "ok"
    assert MIN_STEP <= one["sensitivity_modulus_step"] < MAX_STEP


def test_the_file_opens_with_the_grid_dims_flags_and_units(study_config, tmp_path):
    data = study_config({"amplitude": [0.0, 8.0], "frequency": [16.62]}, rate=-1.0)
    ds = sensitivities(data, ["v0", "k"], jobs=1)
    path = write_sensitivities(ds, tmp_path / "s.h5")
    back = vibrosweep.open_result(path)
    assert back.sensitivity_v0.dims == ("amplitude", "frequency")
    assert back.attrs["study_kind"] == "sensitivity" and back.attrs["format_version"] == 2
    assert back.sensitivity_k_flag.dtype == np.int8
    assert back.sensitivity_k_flag.attrs["flag_meanings"].split() == list(FLAGS)
    assert back.sensitivity_k.attrs["units"] == "1"
    np.testing.assert_array_equal(back.sensitivity_v0.values, ds.sensitivity_v0.values)
    with pytest.raises(vibrosweep.OutputError, match="exists"):
        write_sensitivities(ds, path)
    from vibrosweep.sensitivity_plots import is_sensitivity_file, sensitivity_figure
    assert is_sensitivity_file(path)
    bars = sensitivity_figure(back).axes[0].patches
    assert len(bars) == 4  # 2 points x 2 parameters, bars per point
    assert sorted(b.get_height() for b in bars) == pytest.approx(
        sorted(np.concatenate([back.sensitivity_v0.values.ravel(),
                               back.sensitivity_k.values.ravel()])))


def test_unknown_parameter_is_one_line_naming_the_allowed(study_config):
    with pytest.raises(ConfigError, match="not one of a dimensionless config's: k, zeta"):
        sensitivities(study_config({"amplitude": [8.0], "frequency": [16.62]}), ["modulus"])


def test_linearised_variance_agrees_with_the_ensemble_where_the_band_is_narrow(short_rig,
                                                                            synthetic_ensemble):
    """At two points of the rig: 48 covariance draws of a narrow ensemble run one by one.
    (1) With the same draws, the variance of the linear prediction gᵀΔθ equals the variance
    of the runs to 5 % (what is left is the curvature, O(Δθ²)). (2) The linearised variance
    gᵀΣg lies within the 99.9 % chi-square band of the sample variance of 48 draws."""
    from scipy.stats import chi2
    ens = synthetic_ensemble()
    cfg = centred_on(vibrosweep.load_config(
        short_rig({"amplitude_um": [60.0, 120.0], "frequency_Hz": [300.0]})), ens)
    ds = sensitivities(cfg, ["work_of_adhesion", "v0", "alpha"], jobs=1)
    assert (ds.sensitivity_v0_flag.values == 0).all()
    var_lin, used = linearised_variance(ds, ens)
    assert used == ["work_of_adhesion", "v0", "alpha"]
    n = 48
    sets = ensemble_parameter_rows(ens, n, seed=3, draw="covariance")
    points = [{"amplitude_um": a, "frequency_Hz": 300.0} for a in (60.0, 120.0)]
    ev = evaluate_points(cfg, [{**p, **s} for p in points for s in sets])
    f = ev.value("pull_off_N").reshape(2, n)
    assert ev.ok.all()
    theta = np.array([[to_fitted_scale("work_of_adhesion", s["work_of_adhesion_mJ_per_m2"]),
                       to_fitted_scale("v0", s["v0_um_per_s"]), s["alpha"]] for s in sets])
    centre = np.array([math.log(236.0), math.log(44.5), 0.531])
    dtheta = theta - centre
    lo, hi = chi2.ppf([0.0005, 0.9995], n - 1) / (n - 1)
    for i in range(2):
        f0 = float(ds.pull_off_N.values.ravel()[i])
        e = [float(ds[f"sensitivity_{p}"].values.ravel()[i]) for p in used]
        g = np.array([f0 * e[0], f0 * e[1], f0 * e[2] / 0.531])
        predicted = dtheta @ g
        assert np.var(predicted, ddof=1) == pytest.approx(np.var(f[i], ddof=1), rel=0.05)
        ratio = np.var(f[i], ddof=1) / float(var_lin.values.ravel()[i])
        assert lo < ratio < hi


def test_alpha_next_to_its_bound_gets_a_backward_difference(study_config):
    """α = 0.995: α (1 + h) > 1 is not a model the run accepts; the elasticity is the
    backward difference (F(α) − F(α (1 − h)))/(h F(α)), flagged one_sided."""
    data = study_config({"amplitude": [8.0], "frequency": [16.62]}, rate=-1.0, alpha=0.995)
    ds = sensitivities(data, ["alpha", "v0"], jobs=1)
    one = {name: ds[name].values.item() for name in ds.data_vars}
    assert FLAGS[one["sensitivity_alpha_flag"]] == "one_sided"
    assert FLAGS[one["sensitivity_v0_flag"]] == "ok"
    h = one["sensitivity_alpha_step"]
    f0 = vibrosweep.pull_off(data).pull_off
    fm = vibrosweep.pull_off(data, alpha=0.995 * (1 - h)).pull_off
    assert one["sensitivity_alpha"] == pytest.approx((f0 - fm) / (h * f0), rel=1e-3)


def test_a_parameter_at_zero_has_no_elasticity(study_config):
    ds = sensitivities(study_config({"amplitude": [8.0], "frequency": [16.62]}, rate=-1.0,
                                    zeta=0.0), ["zeta"], jobs=1)
    assert FLAGS[ds.sensitivity_zeta_flag.values.item()] == "zero"
    assert math.isnan(ds.sensitivity_zeta.values.item())
