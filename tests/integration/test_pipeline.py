"""What shell pipelines rely on: --dry-run, info, --fail-on and exit codes, and the Dask
backend giving the same bits as loky."""
import json

import h5py
import numpy as np
import pytest
from click.testing import CliRunner
from scenes import study_toml

from vibrosweep.cli import main

CONFIG = study_toml({"amplitude": [0.0, 8.0], "frequency": [6.0, 16.62]})


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


@pytest.fixture
def config(tmp_path):
    path = tmp_path / "pipe.toml"
    path.write_text(CONFIG)
    return path


def test_dry_run_prints_the_resolved_grid_and_writes_nothing(tmp_path, config):
    result = invoke("run", config, "--dry-run", "--json", "-o", tmp_path / "x.h5")
    assert result.exit_code == 0
    summary = json.loads(result.stdout)
    assert summary["grid"] == {"amplitude": [0.0, 8.0], "frequency": [6.0, 16.62]}
    assert summary["points"] == 4 and summary["runs"] == 3  # the amplitude-0 row is shared
    assert summary["dimensionless_parameters"]["k"] == 0.0774
    assert not (tmp_path / "x.h5").exists()
    text = invoke("run", config, "--dry-run")
    assert text.exit_code == 0 and "4 grid points, 3 runs" in text.stdout


def test_info_reports_counts_per_status(tmp_path, config):
    out = tmp_path / "pipe.h5"
    assert invoke("run", config, "-o", out, "-q", "-j", "1").exit_code == 0
    result = invoke("info", out, "--json")
    assert result.exit_code == 0
    info = json.loads(result.stdout)
    assert info["points"] == 4 and info["done"] == 4
    assert info["status_counts"]["detached"] == 4
    assert info["grid"]["frequency"] == [6.0, 16.62]
    human = invoke("info", out)
    assert "4 of 4 points done: 4 detached" in human.stdout


def test_info_of_a_file_that_is_not_a_result_is_one_line_and_exit_2(tmp_path):
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"not hdf5")
    result = invoke("info", junk)
    assert result.exit_code == 2 and "is not an HDF5 file" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("fail_on,expected", [("failed", 1), ("never", 0)])
def test_fail_on_decides_whether_numerical_failures_exit_1(tmp_path, config, fail_on, expected):
    result = invoke("run", config, "-o", tmp_path / "f.h5", "-q", "-j", "1", "--json",
                    "--set", "solver.max_steps=300", "--fail-on", fail_on)
    assert result.exit_code == expected
    rows = [json.loads(line) for line in result.stdout.splitlines()]
    assert len(rows) == 4 and {r["status"] for r in rows} == {"step_limit"}
    assert all(r["pull_off"] is None for r in rows)  # valid JSON lines although points failed


def test_fail_on_ill_conditioned(tmp_path):
    # the study map at f = 6, below the contact resonance: the pull-off moves by ~1 % with the
    # tolerance (23.60, 23.53, 23.31 at rtol 1e-6, 1e-7, 1e-8)
    path = tmp_path / "ill.toml"
    path.write_text(CONFIG.replace("rate = -1.0", "rate = -0.1")
                    .replace("vibration_on = 5.0", "vibration_on = 50.0")
                    .replace("unloading_start = 20.0", "unloading_start = 100.0")
                    .replace("amplitude = [0.0, 8.0]", "amplitude = [8.0]")
                    .replace("frequency = [6.0, 16.62]", "frequency = [6.0]"))
    out = tmp_path / "ill.h5"
    result = invoke("run", path, "-o", out, "-j", "1", "--fail-on", "ill_conditioned")
    assert result.exit_code == 1 and "1 point(s) are ill-conditioned" in result.stderr
    with h5py.File(out) as f:
        assert f["ill_conditioned"][()].tolist() == [[1]] and f["status"][()].tolist() == [[1]]
    assert invoke("run", path, "-o", out, "-q", "--fail-on", "failed").exit_code == 0


def test_dask_local_cluster_gives_the_same_bits_as_loky(tmp_path, config):
    pytest.importorskip("dask.distributed")
    loky, dask = tmp_path / "loky.h5", tmp_path / "dask.h5"
    assert invoke("run", config, "-o", loky, "-q", "-j", "2").exit_code == 0
    assert invoke("run", config, "-o", dask, "-q", "-j", "2", "--backend", "dask").exit_code == 0
    with h5py.File(loky) as a, h5py.File(dask) as b:
        for name in ("pull_off", "t_detach", "n_steps", "status", "pull_off_error"):
            np.testing.assert_array_equal(a[name][()], b[name][()], err_msg=name)


def test_an_unreachable_scheduler_is_a_clear_error_and_leaves_no_file(tmp_path, config):
    pytest.importorskip("dask.distributed")
    out = tmp_path / "never.h5"
    result = invoke("run", config, "-o", out, "--backend", "dask",
                    "--scheduler", "tcp://127.0.0.1:9")
    assert result.exit_code == 2
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:9" in result.stderr
    assert not out.exists()


def test_backend_from_the_environment_and_from_the_config(tmp_path, config):
    text = config.read_text() + '\n[execution]\nbackend = "dask"\njobs = 3\n'
    config.write_text(text)
    summary = json.loads(invoke("run", config, "--dry-run", "--json").stdout)
    assert summary["execution"] == {"backend": "dask", "jobs": 3, "scheduler": None,
                                    "small_run": "in_process"}
    env = CliRunner(env={"VIBROSWEEP_BACKEND": "loky"})
    summary = json.loads(env.invoke(main, ["run", str(config), "--dry-run", "--json"]).stdout)
    assert summary["execution"]["backend"] == "loky"
