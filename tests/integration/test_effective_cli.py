"""``vibrosweep effective`` end to end: the model's own histories (the Gent–Schultz check
without vibration), measured campaigns written from those histories as a 10 fps camera and a
load cell would record them, the figures, the output file, and one test per exit code."""
from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
from click.testing import CliRunner
from scipy.interpolate import PchipInterpolator

import vibrosweep
from vibrosweep import effective as eff
from vibrosweep.cli import main

RIG = {"parameters": {"units": "physical", "preset": "reference_rig"},
       "protocol": {"vibration_on_s": 0.0, "unloading_start_s": 60.0},
       "grid": {"amplitude_um": [0.0, 40.0], "frequency_Hz": [300.0]},
       "output": {"histories": "averaged"}}
STUDY = {"parameters": {"units": "dimensionless", "k": 0.0774, "zeta": 0.0317, "v0": 9.168e-4,
                        "alpha": 0.531, "preload": -6.547, "rate": -0.1},
         "protocol": {"vibration_on": 5.0, "unloading_start": 55.0},
         "grid": {"amplitude": [2.0], "frequency": [20.0]},
         "output": {"histories": "averaged"}}


def invoke(*args):
    return CliRunner().invoke(main, ["effective", *[str(a) for a in args]])


@pytest.fixture(scope="module")
def rig_file(tmp_path_factory):
    """The rig at 300 Hz, amplitudes 0 and 40 µm, averaged histories (about 2 s)."""
    path = tmp_path_factory.mktemp("effective") / "rig.h5"
    vibrosweep.run(RIG, output=path, jobs=1)
    return path


@pytest.fixture(scope="module")
def study_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("effective") / "study.h5"
    vibrosweep.run(STUDY, output=path, jobs=1)
    return path


def history(path, amplitude_index):
    with h5py.File(path, "r") as f:
        for g in f["histories"].values():
            if int(g.attrs["amplitude_um_index"]) == amplitude_index:
                return ({k: g[k][()] for k in ("time", "mean_radius", "mean_spring_force")},
                        dict(f.attrs))
    raise LookupError(amplitude_index)


def test_no_vibration_dgamma_eff_is_gent_schultz_at_the_tests_crack_speed(rig_file):
    """Without vibration the model's unloading is quasi-static JKR with the Gent–Schultz work
    of adhesion at the crack's speed. The check: take the crack speed v = −dā/dt of the
    model's own history at each fitted sample (a derivative of the radius alone), put it into
    Gent–Schultz, G = 1 + (v/ṽ0)^α, and build the JKR force at the model's modulus,
    F̃ = −ã³ + sqrt(6 ã³ G); the same two-parameter fit of that curve must give the command's
    Δγ_eff/Δγ0 and E*_eff/E*. Tolerance 2e-5 relative: the spring reaction F̄_k differs from
    the contact force by the sphere's damping and inertia (≤ 5e-5 π R Δγ0 here), which moves the
    fit by ~1e-6. The crack speed varies along the curve (G from 1.006 to 2.76), so a single
    Δγ_eff is a weighted mean of Gent–Schultz over the window, and the constant-Δγ form
    shifts E*_eff by +15 % (it is 1.155 E*): checked as what the numbers are."""
    fitted = eff.fit_result_file(rig_file)
    point = next(p for p in fitted.points if p.axes["amplitude_um"] == 0)
    w = point.fit
    h, attrs = history(rig_file, 0)
    t, a = h["time"], h["mean_radius"]
    interval = eff.FRAME_INTERVAL_S / attrs["scale_time_s"]
    times, a_s, _ = eff.uniform_samples(t, a, h["mean_spring_force"], w.start, w.end,
                                        interval)
    keep = np.r_[np.diff(t) > 0, True]
    speed = -PchipInterpolator(t[keep], a[keep]).derivative()(times)
    g = 1 + (np.maximum(speed, 0) / attrs["dimensionless_v0"]) ** attrs["dimensionless_alpha"]
    gent_schultz = eff.effective_jkr_fit_dimensionless(a_s, -a_s ** 3 + np.sqrt(6 * a_s ** 3 * g))
    assert w.fit.work_of_adhesion == pytest.approx(gent_schultz.work_of_adhesion, rel=2e-5)
    assert w.fit.modulus == pytest.approx(gent_schultz.modulus, rel=2e-5)
    assert g.min() < w.fit.work_of_adhesion < g.max()
    assert w.fit.modulus == pytest.approx(1.155, abs=0.01)


def test_json_rows_of_a_physical_file(rig_file):
    """One row per point with the axes, MPa and mJ/m² with intervals, the ratios to the
    model's 4.5 MPa and 236 mJ/m², the window in seconds after unloading starts."""
    r = invoke(rig_file, "--json")
    assert r.exit_code == 0, r.output
    rows = [json.loads(line) for line in r.stdout.splitlines()]
    assert [(x["amplitude_um"], x["frequency_Hz"]) for x in rows] == [(0.0, 300.0),
                                                                       (40.0, 300.0)]
    for x in rows:
        assert x["status"] == "fitted"
        assert x["modulus_MPa"] == pytest.approx(4.5 * x["modulus_ratio"], rel=1e-9)
        assert x["work_of_adhesion_mJ_per_m2"] == pytest.approx(
            236 * x["work_of_adhesion_ratio"], rel=1e-9)
        lo, hi = x["modulus_MPa_ci95"]
        assert lo < x["modulus_MPa"] < hi
        assert x["window_start_s"] == pytest.approx(50 * 0.0142045454, rel=1e-6)
        assert x["samples"] > eff.MIN_WINDOW_SAMPLES
    # vibration raises the effective work of adhesion (the point of the paper)
    assert rows[1]["work_of_adhesion_mJ_per_m2"] > 2 * rows[0]["work_of_adhesion_mJ_per_m2"]


def test_table_and_output_file(rig_file, tmp_path):
    out = tmp_path / "eff.h5"
    r = invoke(rig_file, "-o", out)
    assert r.exit_code == 0, r.output
    assert "E*_eff MPa" in r.stdout and "amplitude_um=40 frequency_Hz=300" in r.stdout
    import xarray as xr
    rows = [json.loads(x) for x in invoke(rig_file, "--json").stdout.splitlines()]
    with xr.open_dataset(out, engine="h5netcdf") as ds:
        assert ds.modulus_MPa.dims == ("amplitude_um", "frequency_Hz")
        assert ds.modulus_MPa.sel(amplitude_um=40, frequency_Hz=300).item() == \
            pytest.approx(rows[1]["modulus_MPa"], rel=1e-12)
        assert ds.work_of_adhesion_mJ_per_m2_ci95_high.attrs["units"] == "mJ/m2"
    r = invoke(rig_file, "-o", out)
    assert r.exit_code == 2 and "exists: give --overwrite" in r.stderr


def test_dimensionless_file_reports_ratios(study_file):
    r = invoke(study_file, "--json")
    assert r.exit_code == 0, r.output
    assert "dimensionless file: E*_eff/E* and dgamma_eff/dgamma0" in r.stderr
    row = json.loads(r.stdout.splitlines()[0])
    assert "modulus_MPa" not in row and row["modulus_ratio"] > 0
    assert row["work_of_adhesion_ratio"] > 1


def test_file_without_histories_exit_2(tmp_path):
    path = tmp_path / "plain.h5"
    vibrosweep.run({**RIG, "grid": {"amplitude_um": [0.0], "frequency_Hz": [300.0]},
                    "output": {}}, output=path, jobs=1)
    r = invoke(path)
    assert r.exit_code == 2
    assert r.stderr.strip().count("\n") == 0 and "Traceback" not in r.output
    assert "--set output.histories=averaged" in r.stderr and str(path) in r.stderr


@pytest.mark.parametrize("args, message", [
    ((), "give a RESULT file, --campaign, or both"),
    (("x.h5", "--parity", "p.png"), "--parity needs a RESULT file and --pull-offs"),
    (("x.h5", "--plot", "fig.jpg"), "unsupported figure type '.jpg'"),
    (("missing.h5",), "missing.h5: not a readable HDF5 result file"),
])
def test_usage_errors_exit_2(args, message, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    r = invoke(*args)
    assert r.exit_code == 2 and message in r.stderr and "Traceback" not in r.output


def test_help():
    r = invoke("--help")
    assert r.exit_code == 0 and "averaged" in r.stdout


# ------------------------------------------------------------------------ measured tests
def write_recording(path, h, attrs, unloading_s=5.0, frame=0.1):
    """The model's averaged history as a 10 fps camera and load cell record it: from
    ``unloading_s`` before unloading starts to detachment, radius in mm, the load cell's
    compressive-positive force in mN, time in s from the record's start."""
    ts, ar, fr = attrs["scale_time_s"], attrs["scale_radius_m"], attrs["scale_force_N"]
    tu = attrs["dimensionless_unloading_start"] * ts
    t = h["time"] * ts
    keep = np.r_[np.diff(t) > 0, True]
    frames = np.arange(tu - unloading_s, t[keep][-1], frame)
    a = PchipInterpolator(t[keep], h["mean_radius"][keep])(frames) * ar
    f = PchipInterpolator(t[keep], h["mean_spring_force"][keep])(frames) * fr
    rows = "\n".join(f"{x - frames[0]:.10g},{y * 1e3:.10g},{-z * 1e3:.10g}"
                     for x, y, z in zip(frames, a, f))
    path.write_text("time_s,radius_mm,force_mN\n" + rows + "\n")
    return frames - frames[0], a, f


def campaign_text(tests, extra=""):
    body = "".join(
        f'[[tests]]\nid = "{i}"\nfile = "{name}"\namplitude_um = {amp}\nfrequency_Hz = 300\n'
        f"unloading_start_s = 5.0\n{more}\n" for i, (name, amp, more) in enumerate(tests))
    return f'[campaign]\nname = "model as measured"\nradius_mm = 51.5\n{extra}\n' + body


def test_measured_campaign_matches_direct_fit_and_the_model(rig_file, tmp_path):
    """The campaign path (CSV in mm, mN compressive-positive, s) gives the fit of the same
    frames done directly to 1e-6 (the CSV's 10 digits), and agrees with the model's own fit of
    that point to 1e-2 (the same curve, a frame interval apart, the window starting at the
    measured default 1 s instead of 0.71 s)."""
    h, attrs = history(rig_file, 1)
    t, a, f = write_recording(tmp_path / "a40.csv", h, attrs)
    (tmp_path / "c.toml").write_text(campaign_text([("a40.csv", 40, "")]))
    r = invoke("--campaign", tmp_path / "c.toml", "--json")
    assert r.exit_code == 0, r.output
    row = json.loads(r.stdout)
    assert row["source"] == "measured" and row["amplitude_um"] == 40
    direct = eff.fit_measured(t, a, f, 0.0515, 300.0, unloading_start=5.0)
    assert row["modulus_MPa"] == pytest.approx(direct.fit.modulus * 1e-6, rel=1e-6)
    assert row["work_of_adhesion_mJ_per_m2"] == pytest.approx(
        direct.fit.work_of_adhesion * 1e3, rel=1e-6)
    model = json.loads(invoke(rig_file, "--json").stdout.splitlines()[1])
    assert row["modulus_MPa"] == pytest.approx(model["modulus_MPa"], rel=1e-2)
    assert row["work_of_adhesion_mJ_per_m2"] == pytest.approx(
        model["work_of_adhesion_mJ_per_m2"], rel=1e-2)


def test_measured_and_model_figure(rig_file, tmp_path):
    pytest.importorskip("matplotlib")
    h, attrs = history(rig_file, 1)
    write_recording(tmp_path / "a40.csv", h, attrs)
    (tmp_path / "c.toml").write_text(campaign_text([("a40.csv", 40, "")]))
    fig = tmp_path / "eff.png"
    r = invoke(rig_file, "--campaign", tmp_path / "c.toml", "--plot", fig, "-o",
               tmp_path / "e.h5")
    assert r.exit_code == 0, r.output
    assert fig.stat().st_size > 10_000 and "measured (" in r.stdout
    import xarray as xr
    with xr.open_dataset(tmp_path / "e.h5", engine="h5netcdf", group="measured") as ds:
        assert ds.modulus_MPa.dims == ("test",) and ds.amplitude_um.values.tolist() == [40.0]


@pytest.mark.parametrize("extra_test, message", [
    ("amplitude_mu = 3", "tests[0].amplitude_mu: unknown key; did you mean 'amplitude_um'?"),
    ("rate_um_per_s = '5'", "rate_um_per_s"),
])
def test_campaign_key_errors(rig_file, tmp_path, extra_test, message):
    h, attrs = history(rig_file, 1)
    write_recording(tmp_path / "a40.csv", h, attrs)
    (tmp_path / "c.toml").write_text(campaign_text([("a40.csv", 40, extra_test)]))
    r = invoke("--campaign", tmp_path / "c.toml")
    assert r.exit_code == 2 and message in r.stderr and "Traceback" not in r.output
    assert str(tmp_path / "c.toml") in r.stderr


def test_campaign_missing_frequency(tmp_path):
    (tmp_path / "c.toml").write_text('[campaign]\nradius_mm = 51.5\n[[tests]]\nid = "x"\n'
                                     'file = "x.csv"\namplitude_um = 20\n')
    r = invoke("--campaign", tmp_path / "c.toml")
    assert r.exit_code == 2 and "tests[0].frequency_Hz: missing required key" in r.stderr


def test_sparse_recording_refused(rig_file, tmp_path):
    """A 0.2 fps record (a frame every 5 s) leaves fewer than 20 frames between the kink's
    end and the pull-off: exit 2 naming the data file and what would help."""
    h, attrs = history(rig_file, 1)
    write_recording(tmp_path / "slow.csv", h, attrs, frame=20.0, unloading_s=5.0)
    (tmp_path / "c.toml").write_text(campaign_text([("slow.csv", 40, "")]))
    r = invoke("--campaign", tmp_path / "c.toml")
    assert r.exit_code == 2, r.output
    assert "slow.csv" in r.stderr and "the fit needs at least 20" in r.stderr


def test_parity_plot_and_off_grid_pull_off(rig_file, tmp_path):
    pytest.importorskip("matplotlib")
    csv = tmp_path / "po.csv"
    csv.write_text("amplitude_um,frequency_Hz,pull_off_mN,pull_off_sd_mN\n"
                   "0,300,110,5\n40,300,300,20\n")
    r = invoke(rig_file, "--pull-offs", csv, "--parity", tmp_path / "p.png")
    assert r.exit_code == 0, r.output
    c = eff.read_pull_offs(csv, rig_file)
    import xarray as xr
    with xr.open_dataset(rig_file, engine="h5netcdf") as ds:
        assert c.predicted_mN[1] == pytest.approx(
            ds.pull_off_N.sel(amplitude_um=40, frequency_Hz=300).item() * 1e3, rel=1e-12)
    csv.write_text("amplitude_um,frequency_Hz,pull_off_mN\n50,300,300\n")
    r = invoke(rig_file, "--pull-offs", csv, "--parity", tmp_path / "p.png")
    assert r.exit_code == 2
    assert "line 2: amplitude 50 µm, frequency 300 Hz is not on the grid" in r.stderr


def test_points_file_equals_the_product_grid(rig_file, tmp_path):
    """A points grid (one dimension 'point', the keys as coordinates along it) of the same two
    scenes gives the product grid's fits (the same solves: 1e-12) and rows that name the
    points' amplitude and frequency."""
    (tmp_path / "pts.csv").write_text("amplitude_um,frequency_Hz\n40,300\n0,300\n")
    cfg = {**RIG, "grid": {"points": str(tmp_path / "pts.csv")}}
    path = tmp_path / "pts.h5"
    vibrosweep.run(cfg, output=path, jobs=1)
    rows = [json.loads(x) for x in invoke(path, "--json").stdout.splitlines()]
    grid = {r["amplitude_um"]: r for r in
            (json.loads(x) for x in invoke(rig_file, "--json").stdout.splitlines())}
    assert [(r["point"], r["amplitude_um"], r["frequency_Hz"]) for r in rows] == \
        [(0, 40.0, 300.0), (1, 0.0, 300.0)]
    for r in rows:
        g = grid[r["amplitude_um"]]
        assert r["modulus_MPa"] == pytest.approx(g["modulus_MPa"], rel=1e-12)
        assert r["work_of_adhesion_mJ_per_m2"] == pytest.approx(
            g["work_of_adhesion_mJ_per_m2"], rel=1e-12)
