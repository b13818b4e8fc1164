"""``[model] kind`` and ``[study] kind`` through ``vibrosweep run``: each model's group holds
what its closed form or solver gives when called directly, resumes like the root, and bad
choices are refused in one line."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from click.testing import CliRunner

from vibrosweep import companion
from vibrosweep.cli import main
from vibrosweep.parameters import DimensionlessParameters, Protocol, Vibration
from vibrosweep.physics import equilibrium_radius
from vibrosweep.status import Status

STUDY = dict(k=0.0774, zeta=0.0317, v0=9.168e-4, alpha=0.531, preload=-6.547, rate=-1.0)
PARAMS = DimensionlessParameters(**STUDY)


def write_config(path: Path, *, models=None, study=None, amplitudes="[0.0, 4.0, 8.0]",
                 frequencies="[16.62, 25.0]") -> Path:
    lines = ["[parameters]", 'units = "dimensionless"']
    lines += [f"{k} = {v!r}" for k, v in STUDY.items()]
    lines += ["", "[protocol]", "vibration_on = 5.0", "unloading_start = 20.0", ""]
    if models is not None:
        lines += ["[model]", f"kind = {json.dumps(models)}", ""]
    if study is not None:
        lines += ["[study]"] + [f"{k} = {json.dumps(v)}" for k, v in study.items()] + [""]
    lines += ["[grid]", f"amplitude = {amplitudes}", f"frequency = {frequencies}", ""]
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


def run(*args):
    return CliRunner().invoke(main, ["run", *map(str, args), "-j", "1"], catch_exceptions=False)


@pytest.fixture(scope="module")
def multi(tmp_path_factory):
    folder = tmp_path_factory.mktemp("models")
    config = write_config(folder / "multi.toml", models=["full", "shui2020", "linear"])
    out = folder / "multi.h5"
    result = run(config, "-o", out, "-q", "--json")
    assert result.exit_code == 0, result.output
    rows = [json.loads(line) for line in result.stdout.splitlines()]
    return config, out, rows


def test_every_model_gets_its_group_with_named_dimensions(multi):
    _, out, rows = multi
    root = xr.open_dataset(out, engine="h5netcdf")
    assert root.attrs["model_kind"] == "full"
    assert root.attrs["models"].split() == ["full", "shui2020", "linear"]
    for name in ("shui2020", "linear"):
        group = xr.open_dataset(out, engine="h5netcdf", group=name)
        assert group.status.dims == ("amplitude", "frequency")
        np.testing.assert_array_equal(group.amplitude, root.amplitude)
        assert (group.status == int(Status.EVALUATED)).all()
    assert {row.get("model", "full") for row in rows} == {"full", "shui2020", "linear"}
    assert len(rows) == 3 * 6


def test_the_shui_group_holds_the_closed_form(multi):
    """Independent value: companion.shui_pull_off called directly, and 3/2 exactly without
    vibration (the quasi-static JKR pull-off)."""
    _, out, _ = multi
    shui = xr.open_dataset(out, engine="h5netcdf", group="shui2020")
    for i, amp in enumerate(shui.amplitude.values):
        for j, freq in enumerate(shui.frequency.values):
            want = companion.shui_pull_off(float(amp), float(freq), PARAMS.k, PARAMS.zeta)
            assert float(shui.pull_off[i, j]) == want
    assert np.allclose(shui.pull_off[0], 1.5, rtol=1e-12)


def test_the_linear_group_is_the_resonance_estimate_at_the_preload_radius(multi):
    _, out, _ = multi
    lin = xr.open_dataset(out, engine="h5netcdf", group="linear")
    abar = equilibrium_radius(PARAMS.preload)
    kc = 1.5 * abar  # flat punch
    assert np.allclose(lin.resonance_frequency_flat_punch, math.sqrt(kc / PARAMS.k), rtol=1e-12)
    q = lin.frequency.values / float(lin.resonance_frequency[0, 0])
    zc = PARAMS.zeta / float(lin.resonance_frequency[0, 0])
    want = q ** 2 / np.sqrt((1 - q ** 2) ** 2 + (2 * zc * q) ** 2)
    assert np.allclose(lin.indentation_amplitude_ratio[0], want, rtol=1e-12)


def test_a_second_run_computes_nothing_and_another_model_list_is_refused(multi, tmp_path):
    config, out, _ = multi
    again = run(config, "-o", out)
    assert again.exit_code == 0
    assert "0 to compute" in again.stderr
    other = write_config(tmp_path / "other.toml", models=["full", "shui2020"])
    refused = run(other, "-o", out, "-q")
    assert refused.exit_code == 2
    assert "different config" in refused.output


def test_the_high_frequency_group_is_the_companion_solver(tmp_path):
    config = write_config(tmp_path / "hf.toml", models=["high_frequency"], amplitudes="[2.0]",
                          frequencies="[60.0]")
    out = tmp_path / "hf.h5"
    result = run(config, "-o", out, "-q", "--set", "solver.rtol=1e-7")
    assert result.exit_code == 0, result.output
    ds = xr.open_dataset(out, engine="h5netcdf")
    assert ds.attrs["model_kind"] == "high_frequency"
    direct = companion.solve_high_frequency(PARAMS, Protocol(5.0, 20.0), Vibration(2.0, 60.0),
                                            rtol=1e-7)
    assert int(ds.status[0, 0]) == int(direct.status) == int(Status.DETACHED)
    assert float(ds.pull_off[0, 0]) == pytest.approx(direct.pull_off, rel=1e-12)


def test_the_preload_study_runs_as_its_own_kind(tmp_path):
    config = write_config(tmp_path / "pre.toml", study={"kind": "preload", "max_periods": 500},
                          amplitudes="[0.0, 0.05]", frequencies="[3.0, 12.0]")
    out = tmp_path / "pre.h5"
    result = run(config, "-o", out, "-q")
    assert result.exit_code == 0, result.output
    ds = xr.open_dataset(out, engine="h5netcdf")
    assert ds.attrs["study_kind"] == "preload"
    assert (ds.status[0] == int(Status.NO_SOLUTION)).all()  # no vibration, nothing oscillates
    assert (ds.status[1] == int(Status.STEADY)).all()
    assert np.allclose(ds.indentation_amplitude_ratio[1],
                       ds.linear_indentation_amplitude_ratio_with_spring[1], rtol=1e-3)


@pytest.mark.parametrize("models, study, needle", [
    (["full", "bogus"], None, "model.kind = "),
    (["full", "full"], None, "listed twice"),
    ([], None, "model.kind = "),
    (["shui2020"], {"kind": "preload"}, "the preload study runs the full model only"),
    (None, {"kind": "resonance"}, "study.kind = "),
    (None, {"kind": "preload", "max_periods": 5}, "study.max_periods = 5"),
])
def test_bad_model_or_study_choices_are_one_line_errors(tmp_path, models, study, needle):
    config = write_config(tmp_path / "bad.toml", models=models, study=study)
    result = run(config, "-o", tmp_path / "bad.h5")
    assert result.exit_code == 2
    message = result.output.strip()
    assert needle in message and "\n" not in message and str(config) in message
    assert not (tmp_path / "bad.h5").exists()


def test_info_counts_the_points_of_every_model(multi):
    _, out, _ = multi
    result = CliRunner().invoke(main, ["info", str(out), "--json"], catch_exceptions=False)
    assert result.exit_code == 0
    summary = json.loads(result.stdout)
    assert summary["models"]["full"]["detached"] == 6
    assert summary["models"]["shui2020"]["evaluated"] == 6
    assert summary["models"]["linear"]["evaluated"] == 6
    text = CliRunner().invoke(main, ["info", str(out)], catch_exceptions=False).stdout
    assert "model shui2020: 6 evaluated" in text


def test_the_high_frequency_model_on_the_rig_warns_and_keeps_its_wall_limit(tmp_path):
    """The rig's 60 s dwell is ~10^5 vibration periods, which the scipy-stepped companion
    model takes minutes to hours for: the run says so, and a 1 s budget ends the point with
    wall_time_limit (exit 1) well within a few seconds."""
    config = tmp_path / "hf_rig.toml"
    config.write_text("\n".join([
        "[parameters]", 'units = "physical"', 'preset = "reference_rig"', "",
        "[protocol]", "vibration_on_s = 0.0", "unloading_start_s = 60.0", "",
        "[model]", 'kind = ["high_frequency"]', "", "[solver]", "max_wall_seconds = 1.0", "",
        "[grid]", "amplitude_um = [20.0]", "frequency_Hz = [300.0]", ""]))
    out = tmp_path / "hf_rig.h5"
    result = run(config, "-o", out)
    assert result.exit_code == 1
    assert "note: the high_frequency model integrates every vibration period" in result.stderr
    ds = xr.open_dataset(out, engine="h5netcdf")
    assert int(ds.status[0, 0]) == int(Status.WALL_TIME_LIMIT)
    assert float(ds.wall_time[0, 0]) < 3.0
    assert math.isnan(float(ds.pull_off[0, 0]))
