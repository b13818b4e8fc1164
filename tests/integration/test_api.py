"""The Python API against the CLI and against single points: N-D grids, points lists,
per-point scales, alignment of physical files, errors, reading format 1 and 2 files."""
import json

import h5py
import numpy as np
import pytest
import xarray as xr
from click.testing import CliRunner

import vibrosweep
from vibrosweep.cli import main

STUDY = {"units": "dimensionless", "k": 0.0774, "zeta": 0.0317, "v0": 9.168e-4,
         "alpha": 0.531, "preload": -6.547, "rate": -3.0}
PROTOCOL = {"vibration_on": 5.0, "unloading_start": 20.0}
RIG = {"units": "physical", "preset": "reference_rig"}
RIG_PROTOCOL = {"vibration_on_s": 0.0, "unloading_start_s": 60.0}
#: variables that must agree bit for bit between two computations of one scene
COMPARED = ("pull_off", "pull_off_error", "t_detach", "abar_at_pull_off", "status")


def without(table, *keys):
    return {k: v for k, v in table.items() if k not in keys}


def toml(data) -> str:
    lines = []
    for section, table in data.items():
        lines.append(f"[{section}]")
        for key, value in table.items():
            lines.append(f"{key} = {json.dumps(value)}")
    return "\n".join(lines) + "\n"


def cli_run(tmp_path, name, data, *extra):
    path = tmp_path / f"{name}.toml"
    path.write_text(toml(data))
    out = tmp_path / f"{name}.h5"
    result = CliRunner().invoke(main, ["run", str(path), "-o", str(out), "-q", "-j", "1",
                                       *extra])
    assert result.exit_code == 0, result.output
    return vibrosweep.open_result(out)


def test_a_3d_grid_equals_three_2d_cli_runs(tmp_path):
    v0s = [9.168e-4, 2e-3, 5e-3]
    grid = {"amplitude": [2.0, 4.0], "frequency": [25.0], "v0": v0s}
    ds = vibrosweep.run({"parameters": without(STUDY, "v0"), "protocol": PROTOCOL,
                         "grid": grid}, jobs=1)
    assert ds.pull_off.dims == ("amplitude", "frequency", "v0")
    for v0 in v0s:
        one = cli_run(tmp_path, f"v0-{v0}", {"parameters": {**STUDY, "v0": v0},
                                             "protocol": PROTOCOL,
                                             "grid": {"amplitude": [2.0, 4.0],
                                                      "frequency": [25.0]}})
        for name in COMPARED:
            np.testing.assert_array_equal(ds[name].sel(v0=v0).values, one[name].values)


def test_two_physical_files_on_one_grid_align(tmp_path):
    grid = {"amplitude_um": [20.0, 40.0], "frequency_Hz": [200.0, 300.0]}
    a = cli_run(tmp_path, "a", {"parameters": RIG, "protocol": RIG_PROTOCOL, "grid": grid})
    b = cli_run(tmp_path, "b", {"parameters": {**RIG, "v0_um_per_s": 60.0},
                                "protocol": RIG_PROTOCOL, "grid": grid})
    ratio = a.pull_off_N / b.pull_off_N
    assert ratio.dims == ("amplitude_um", "frequency_Hz") and ratio.shape == (2, 2)
    assert np.isfinite(ratio.values).all()
    assert (ratio.values != 1.0).all()  # another v0, other pull-offs
    # the dimensionless values ride along as auxiliary coordinates
    assert a.amplitude.dims == ("amplitude_um",) and a.attrs["format_version"] == 2
    assert a.amplitude_um.attrs["units"] == "um" and a.amplitude_um.attrs["quantity"] == "amplitude"


def test_a_points_csv_equals_its_scenes_one_by_one(tmp_path):
    rows = [(0.0, 25.0, -6.547), (2.0, 25.0, -6.547), (4.0, 16.62, -6.547),
            (2.0, 25.0, -3.0), (0.0, 10.0, -6.547)]
    (tmp_path / "conditions.csv").write_text(
        "amplitude,frequency,preload\n" + "".join(f"{a},{f},{p}\n" for a, f, p in rows))
    data = {"parameters": without(STUDY, "preload"), "protocol": PROTOCOL,
            "grid": {"points": "conditions.csv"}}
    (tmp_path / "points.toml").write_text(toml(data))
    ds = vibrosweep.run(tmp_path / "points.toml", tmp_path / "points.h5", jobs=1)
    assert ds.pull_off.dims == ("point",) and ds.sizes["point"] == 5
    assert ds.preload.dims == ("point",)
    # the last row is the first's scene without vibration: copied, not computed
    assert ds.shared.values.tolist() == [0, 0, 0, 0, 1]
    for n, (a, f, p) in enumerate(rows):
        single = vibrosweep.pull_off({"parameters": {**STUDY, "preload": p},
                                      "protocol": PROTOCOL,
                                      "grid": {"amplitude": [a], "frequency": [f]}})
        for name in ("pull_off", "t_detach", "status"):
            assert ds[name].values[n] == single.values[name], (n, name)


@pytest.mark.parametrize("key, values", [("preload_mN", [-250.0, -100.0]),
                                         ("modulus_MPa", [4.5, 6.0])])
def test_a_physical_sweep_matches_single_points(key, values):
    data = {"parameters": without(RIG, key), "protocol": RIG_PROTOCOL,
            "grid": {"amplitude_um": [40.0], "frequency_Hz": [300.0], key: values}}
    ds = vibrosweep.run(data, jobs=1)
    for value in values:
        single = vibrosweep.run({"parameters": {**RIG, key: value}, "protocol": RIG_PROTOCOL,
                                 "grid": {"amplitude_um": [40.0], "frequency_Hz": [300.0]}},
                                jobs=1)
        for name in ("pull_off", "pull_off_N", "t_detach_s", "status"):
            assert ds[name].sel({key: value}).item() == single[name].item(), name
        point = vibrosweep.pull_off(data, amplitude_um=40.0, frequency_Hz=300.0,
                                    **{key: value})
        assert point.pull_off_N == single.pull_off_N.item()
    if key == "modulus_MPa":  # the scales differ per point: stored along the swept axis
        assert ds.scale_radius_m.dims == ("modulus_MPa",)
        assert ds.scale_radius_m.values[1] < ds.scale_radius_m.values[0]


@pytest.mark.parametrize("override", ["solver.rtol=2", "grid.amplitude=-1",
                                      "parameters.k=0", "grid.v0=[1e-3]"])
def test_load_config_errors_equal_the_cli_messages(tmp_path, override):
    path = tmp_path / "study.toml"
    path.write_text(toml({"parameters": STUDY, "protocol": PROTOCOL,
                          "grid": {"amplitude": [1.0], "frequency": [10.0]}}))
    with pytest.raises(vibrosweep.ConfigError) as info:
        vibrosweep.load_config(path, overrides=[override])
    result = CliRunner().invoke(main, ["run", str(path), "--set", override])
    assert result.exit_code == 2
    assert result.output.strip() == f"Error: {info.value}"


def test_run_writes_and_resumes_like_the_cli(tmp_path):
    data = {"parameters": STUDY, "protocol": PROTOCOL,
            "grid": {"amplitude": [0.0, 4.0], "frequency": [16.62, 25.0]}}
    first = vibrosweep.run(data, tmp_path / "out.h5", jobs=1)
    assert int((first.status != 0).sum()) == 4
    again = vibrosweep.run(data, tmp_path / "out.h5", jobs=1)  # nothing left to compute
    xr.testing.assert_identical(first, again)
    with pytest.raises(vibrosweep.OutputError, match="different config"):
        vibrosweep.run({**data, "solver": {"rtol": 1e-7}}, tmp_path / "out.h5", jobs=1)


def _version_1_file(path, physical: bool):
    """A format-1 file as vibrosweep 0.1.0 wrote it before format_version existed."""
    with h5py.File(path, "w") as f:
        f.attrs["fingerprint"] = "0" * 64
        f.attrs["units_of_config"] = "physical" if physical else "dimensionless"
        amp = f.create_dataset("amplitude", data=[0.0, 2.0])
        amp.make_scale("amplitude")
        freq = f.create_dataset("frequency", data=[10.0, 20.0])
        freq.make_scale("frequency")
        for d in (amp, freq):
            d.attrs["units"], d.attrs["long_name"] = "1", d.name
        names = ["status", "pull_off"]
        if physical:
            for name, dim, values, units in (("amplitude_um", amp, [0.0, 20.0], "um"),
                                             ("frequency_Hz", freq, [110.0, 220.0], "Hz")):
                c = f.create_dataset(name, data=values)
                c.dims[0].attach_scale(dim)
                c.attrs["units"], c.attrs["long_name"] = units, name
        for name in names:
            v = f.create_dataset(name, data=np.arange(4.0).reshape(2, 2) + 1)
            v.dims[0].attach_scale(amp)
            v.dims[1].attach_scale(freq)
            v.attrs["units"], v.attrs["long_name"] = "1", name
            if physical:
                v.attrs["coordinates"] = "amplitude_um frequency_Hz"


def test_open_result_reads_format_1_and_refuses_unknown_versions(tmp_path):
    _version_1_file(tmp_path / "old.h5", physical=True)
    ds = vibrosweep.open_result(tmp_path / "old.h5")
    assert ds.pull_off.dims == ("amplitude_um", "frequency_Hz")
    assert ds.pull_off.sel(amplitude_um=20.0, frequency_Hz=110.0).item() == 3.0
    _version_1_file(tmp_path / "old-d.h5", physical=False)
    assert vibrosweep.open_result(tmp_path / "old-d.h5").pull_off.dims == ("amplitude",
                                                                           "frequency")
    with h5py.File(tmp_path / "old-d.h5", "a") as f:
        f.attrs["format_version"] = 7
    with pytest.raises(vibrosweep.OutputError, match="format version 7.*upgrade"):
        vibrosweep.open_result(tmp_path / "old-d.h5")
    with pytest.raises(vibrosweep.OutputError, match="no such file"):
        vibrosweep.open_result(tmp_path / "missing.h5")


def test_a_format_1_file_is_not_resumed(tmp_path):
    _version_1_file(tmp_path / "old.h5", physical=False)
    data = {"parameters": STUDY, "protocol": PROTOCOL,
            "grid": {"amplitude": [0.0, 2.0], "frequency": [10.0, 20.0]}}
    with pytest.raises(vibrosweep.OutputError, match="format version 1"):
        vibrosweep.run(data, tmp_path / "old.h5", jobs=1)


def test_info_and_json_rows_of_an_nd_file_name_every_axis(tmp_path):
    data = {"parameters": without(STUDY, "v0"), "protocol": PROTOCOL,
            "grid": {"v0": [9.168e-4, 2e-3], "amplitude": [4.0], "frequency": [25.0]}}
    (tmp_path / "nd.toml").write_text(toml(data))
    out = tmp_path / "nd.h5"
    result = CliRunner().invoke(main, ["run", str(tmp_path / "nd.toml"), "-o", str(out), "-q",
                                       "-j", "1", "--json"])
    assert result.exit_code == 0, result.output
    rows = [json.loads(line) for line in result.output.splitlines()]
    assert sorted(r["v0"] for r in rows) == [9.168e-4, 2e-3]
    info = CliRunner().invoke(main, ["info", str(out), "--json"])
    summary = json.loads(info.output)
    assert summary["dims"] == ["v0", "amplitude", "frequency"] and summary["shape"] == [2, 1, 1]
    assert summary["done"] == 2 and summary["format_version"] == 2
    assert summary["grid"]["v0"] == [9.168e-4, 2e-3]
