"""``vibrosweep compare`` in a real process: the table, ``--json`` rows through a pipe, the
figure, and one test per exit code (0, 1, 2), each error one line without a traceback."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner
from scenes import study_toml

from vibrosweep.cli import main

ROOT = Path(__file__).resolve().parents[2]
STUDY = study_toml({"amplitude": [0.0], "frequency": [25.0]})
#: Four measured points (numbers near the model's with v0 = 2e-3; their values only feed χ²).
MEASURED = """\
# hand-written test data
amplitude,frequency,pull_off,pull_off_sd
0,25,7.52,0.23
2,25,5.70,0.17
4,25,7.24,0.22
8,25,16.95,0.53
"""


@pytest.fixture
def files(tmp_path):
    config = tmp_path / "study.toml"
    config.write_text(STUDY)
    measured = tmp_path / "measured.csv"
    measured.write_text(MEASURED)
    return config, measured


def cli(*args, cwd=None):
    """`python -m vibrosweep.cli compare ...` on this tree, stdout and stderr piped."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "vibrosweep.cli", "compare",
                           *map(str, args)], check=False, capture_output=True, text=True,
                          env=env, timeout=300, cwd=cwd)


def assert_one_line_error(proc, *expected):
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    for text in expected:
        assert text in lines[0], lines[0]


def test_help_and_the_group_lists_compare():
    runner = CliRunner()
    assert "compare" in runner.invoke(main, ["--help"]).output
    result = runner.invoke(main, ["compare", "--help"])
    assert result.exit_code == 0
    for option in ("--hypothesis", "--fit", "--set", "--json", "--plot", "--quiet"):
        assert option in result.output


def test_json_rows_through_a_pipe_and_the_figure(files, tmp_path):
    pytest.importorskip("matplotlib")
    config, measured = files
    figure = tmp_path / "compare.png"
    proc = cli(measured, config, "--hypothesis", "fast:v0=2e-3", "--hypothesis",
               "short:protocol.t_end=300", "--json", "--plot", figure)
    assert proc.returncode == 0, proc.stderr
    rows = [json.loads(line) for line in proc.stdout.splitlines()]  # every line is JSON
    points = [r for r in rows if r["row"] == "point"]
    summaries = {r["hypothesis"]: r for r in rows if r["row"] == "summary"}
    assert len(points) == 3 * 4 and list(summaries) == ["config", "fast", "short"]
    for name, summary in summaries.items():  # χ² is the sum of the rows' z², used rows only
        z = [r["z"] for r in points if r["hypothesis"] == name and r["used"]]
        assert summary["used"] == len(z)
        assert summary["chi2"] == pytest.approx(sum(v * v for v in z), rel=1e-12)
        assert summary["dof"] == len(z) and summary["fit"] is None
    assert summaries["short"]["excluded"] == 1
    assert summaries["short"]["status_counts"] == {"detached": 3, "time_limit": 1}
    assert summaries["short"]["rank"] == 3
    assert "warning: hypothesis short: 1 of 4 points did not detach (1 time_limit)" in proc.stderr
    assert f"wrote {figure}" in proc.stderr
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_table_with_a_fit_and_quiet(files):
    config, measured = files
    proc = cli(measured, config, "--hypothesis", "alpha_0.7:alpha=0.7", "--fit",
               "alpha_0.7:v0=1e-4..1e-2", "-q")
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    out = proc.stdout
    assert "rank  hypothesis" in out and "parameters.v0 = " in out
    header = out.splitlines()[2]
    assert header.split()[:2] == ["rank", "hypothesis"]
    # the fitted alpha_0.7 (chi2/dof ~2) beats the config's v0, 2.2x too small (~50)
    ranked = [line.split()[:2] for line in out.splitlines()[3:5]]
    assert ranked == [["1", "alpha_0.7"], ["2", "config"]]


@pytest.mark.parametrize("args, expected", [
    (["--fit", "v0=1e-4-1e-2"], "the range must be LOW..HIGH"),
    (["--hypothesis", "alpha=0.7"], "expected NAME:section.key=value"),
    (["--hypothesis", "a:parameters.alpah=0.7"], "parameters.alpah"),
    (["--fit", "nobody:v0=1e-4..1e-2"], "no hypothesis 'nobody'"),
    (["--plot", "figure.gif"], "unsupported figure type '.gif'"),
    (["--set", "solver.rtol=2"], "solver.rtol = 2"),
])
def test_bad_usage_exits_2_with_one_line(files, args, expected):
    config, measured = files
    proc = cli(measured, config, *args)
    assert proc.returncode == 2
    assert_one_line_error(proc, expected)
    assert proc.stdout == ""


def test_a_bad_measured_file_exits_2(files, tmp_path):
    config, _ = files
    bad = tmp_path / "bad.csv"
    bad.write_text("amplitude,frequency,pull_off\n2,25,5.7\n")
    proc = cli(bad, config)
    assert proc.returncode == 2
    assert_one_line_error(proc, str(bad), "'pull_off_sd'")


def test_a_hypothesis_without_a_detached_point_exits_1(files):
    """t_end = 30 ends every run in contact: no χ² for that hypothesis."""
    config, measured = files
    proc = cli(measured, config, "--hypothesis", "never:protocol.t_end=30", "--json")
    assert proc.returncode == 1
    rows = [json.loads(line) for line in proc.stdout.splitlines()]
    never = next(r for r in rows if r["row"] == "summary" and r["hypothesis"] == "never")
    assert never["chi2"] is None and never["used"] == 0
    assert never["status_counts"] == {"time_limit": 4}
    assert "no point detached for hypothesis never: no chi2" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_a_closed_stdout_exits_141_quietly(files):
    """The reader goes away before the rows are printed (`--json | head -0`)."""
    config, measured = files
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "vibrosweep.cli", "compare", str(measured),
                             str(config), "--json"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env=env)
    proc.stdout.close()  # before any row: the runs take a second at least
    try:
        err = proc.communicate(timeout=300)[1].decode()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 141, err
    assert "Traceback" not in err and "Error" not in err


def test_a_hypotheses_file_with_options(files, tmp_path):
    """Hypotheses from a file and from --hypothesis together; a name in both is refused."""
    config, measured = files
    hypotheses = tmp_path / "hypotheses.toml"
    hypotheses.write_text('[fast]\nset = ["v0=2e-3"]\n')
    proc = cli(measured, config, "--hypotheses", hypotheses, "--hypothesis", "slow:v0=5e-4",
               "--json", "-q")
    assert proc.returncode == 0, proc.stderr
    summaries = [json.loads(line) for line in proc.stdout.splitlines()][-3:]
    assert [(r["hypothesis"], r["overrides"]) for r in summaries] == [
        ("config", []), ("fast", ["parameters.v0=2e-3"]), ("slow", ["parameters.v0=5e-4"])]
    proc = cli(measured, config, "--hypotheses", hypotheses, "--hypothesis", "fast:v0=1e-3")
    assert proc.returncode == 2
    assert_one_line_error(proc, "hypothesis 'fast': given twice")
