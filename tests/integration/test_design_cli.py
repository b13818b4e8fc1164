"""``vibrosweep design`` and ``vibrosweep sensitivity`` as real processes: exit codes, JSON
rows through a pipe, the HDF5 files, one-line errors for a bad --target or --vary.

The processes run ``python -m vibrosweep.cli`` with this tree first on PYTHONPATH (the
console script may belong to another checkout). Scenes: the rig with a 2 s dwell (design) and
the study's dimensionless parameters with fast unloading (sensitivity), seconds each.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from scenes import study_toml

import vibrosweep

ROOT = Path(vibrosweep.__file__).resolve().parents[1]
RIG = """[parameters]
units = "physical"
preset = "reference_rig"

[protocol]
vibration_on_s = 0.0
unloading_start_s = 2.0

[grid]
amplitude_um = [60.0, 100.0, 160.0]
frequency_Hz = [200.0, 300.0]
"""
STUDY = study_toml({"amplitude": [8.0], "frequency": [16.62, 25.0]})


def cli(*args, timeout=300):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "vibrosweep.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, env=env,
                          check=False)


@pytest.fixture
def rig(tmp_path):
    path = tmp_path / "rig.toml"
    path.write_text(RIG)
    return path


def test_design_prints_json_rows_through_a_pipe_and_writes_the_file(rig, tmp_path):
    out = tmp_path / "design.h5"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    command = [sys.executable, "-m", "vibrosweep.cli", "design", str(rig), "--vary",
               "amplitude_um", "--target", "pull_off_mN=800", "--json", "-j", "1", "-o",
               str(out)]
    with subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                          text=True, env=env) as proc:  # stdout is a pipe, read as it comes
        rows = [json.loads(line) for line in proc.stdout]
        err = proc.stderr.read()
    assert proc.returncode == 0, err
    assert [r["frequency_Hz"] for r in rows] == [200.0, 300.0]
    for r in rows:
        assert r["flag"] == "ok" and 60.0 < r["amplitude_um"] < 100.0
        assert abs(r["pull_off_mN"] - 800.0) <= r["pull_off_mN_error"]
    back = vibrosweep.open_result(out)
    assert list(back.amplitude_um.values) == [r["amplitude_um"] for r in rows]
    again = cli("design", rig, "--vary", "amplitude_um", "--target", "pull_off_mN=800",
                "-o", out)
    assert again.returncode == 2 and "exists" in again.stderr


def test_design_maximum_table_exits_0(rig):
    proc = cli("design", rig, "--vary", "frequency_Hz", "--maximize", "enhancement",
               "--set", "grid.amplitude_um=[100.0]", "--set",
               "grid.frequency_Hz=[100.0, 200.0, 300.0]", "-j", "1")
    assert proc.returncode == 0, proc.stderr
    header, row = proc.stdout.splitlines()
    assert header.split()[:3] == ["amplitude_um", "frequency_Hz", "enhancement"]
    assert row.split()[-1] == "ok"


@pytest.mark.parametrize("args, message", [
    (["--vary", "amplitude_um", "--target", "pull_of_mN=800"], "did you mean 'pull_off_mN'"),
    (["--vary", "amplitude_um", "--target", "pull_off_mN"], "must be VARIABLE=VALUE"),
    (["--vary", "amplitude_um", "--target", "pull_off_mN=lots"], "not a finite number"),
    (["--vary", "amplitud_um", "--target", "pull_off_mN=800"], "did you mean 'amplitude_um'"),
    (["--vary", "radius_mm", "--target", "pull_off_mN=800"], "grid.radius_mm"),
    (["--vary", "amplitude_um"], "exactly one of --target and --maximize"),
    (["--vary", "amplitude_um", "--maximize", "pull_off_mN", "--quantile", "1.5"],
     "--quantile"),
    (["--vary", "amplitude_um", "--maximize", "pull_off_mN", "--ensemble", "missing.json"],
     "missing.json"),
])
def test_bad_design_options_are_one_line_and_exit_2(rig, args, message):
    proc = cli("design", rig, *args)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr


def test_design_without_vary_is_a_usage_error(rig):
    proc = cli("design", rig, "--target", "pull_off_mN=800")
    assert proc.returncode == 2 and "--vary" in proc.stderr


def test_sensitivity_writes_the_file_and_prints_rows(tmp_path):
    config = tmp_path / "study.toml"
    config.write_text(STUDY)
    out = tmp_path / "s.h5"
    proc = cli("sensitivity", config, "-p", "v0", "-p", "alpha", "--json", "-j", "1",
               "-o", out)
    assert proc.returncode == 0, proc.stderr
    rows = [json.loads(line) for line in proc.stdout.splitlines()]
    assert [r["frequency"] for r in rows] == [16.62, 25.0]
    ds = vibrosweep.open_result(out)
    for r, e in zip(rows, ds.sensitivity_v0.values.ravel()):
        assert r["sensitivity_v0"] == e and r["sensitivity_v0_flag"] == "ok"
    plot = cli("plot", out, "-o", tmp_path / "figures")
    assert plot.returncode == 0, plot.stderr
    assert plot.stdout.strip() == str(tmp_path / "figures" / "s_sensitivity.png")
    assert (tmp_path / "figures" / "s_sensitivity.png").stat().st_size > 0
    bad = cli("sensitivity", config, "-p", "modulus", "-o", tmp_path / "t.h5")
    assert bad.returncode == 2 and "not one of a dimensionless config's" in bad.stderr
    assert not (tmp_path / "t.h5").exists()


@pytest.mark.parametrize("command", ["design", "sensitivity"])
def test_help(command):
    proc = cli(command, "--help")
    assert proc.returncode == 0 and "Usage:" in proc.stdout


def _fit_file(path):
    """A fit file (docs/fit.md) with Δγ0, v0, α free, a narrow covariance, no bootstrap."""
    se = [0.02, 0.05, 0.02]
    cov = [[se[i] * se[j] * (1.0 if i == j else 0.3) for j in range(3)] for i in range(3)]
    names = ["modulus", "work_of_adhesion", "v0", "alpha"]
    values = [2.8e6, 0.236, 44.5e-6, 0.531]
    path.write_text(json.dumps({
        "schema": "vibrosweep-fit", "schema_version": 1, "vibrosweep_version": "9.9",
        "campaign": "c.toml", "name": "", "fingerprint": "sha256:" + "ab" * 32,
        "method": "joint",
        "parameters": {n: {"value_si": v, "fixed": n == "modulus"}
                       for n, v in zip(names, values)},
        "covariance": {"parameters": names[1:], "scales": ["log", "log", "linear"],
                       "matrix": cov},
        "bootstrap": {"requested": 0, "ok": 0, "seed": 0, "parameters": names,
                      "replicates": []},
        "speed_range_m_per_s": [5e-7, 3e-4]}))
    return path


def test_design_with_an_ensemble_gives_the_band(rig, tmp_path):
    fit = _fit_file(tmp_path / "fit.json")
    proc = cli("design", rig, "--vary", "amplitude_um", "--target", "pull_off_mN=800",
               "--set", "grid.frequency_Hz=[300.0]", "--set", "grid.amplitude_um=[60.0, 100.0]",
               "--ensemble", fit, "--samples", "3", "--draw", "covariance", "--quantile", "0.9",
               "--json", "-j", "1")
    assert proc.returncode == 0, proc.stderr
    (row,) = [json.loads(line) for line in proc.stdout.splitlines()]
    assert row["samples"] == 3 and row["fraction_reached"] == 1.0
    assert 60.0 < row["amplitude_um_median"] <= row["amplitude_um_quantile"] < 100.0
    no_bootstrap = cli("design", rig, "--vary", "amplitude_um", "--target", "pull_off_mN=800",
                       "--ensemble", fit)
    assert no_bootstrap.returncode == 2
    assert len(no_bootstrap.stderr.strip().splitlines()) == 1
    assert "draw from the covariance instead" in no_bootstrap.stderr
