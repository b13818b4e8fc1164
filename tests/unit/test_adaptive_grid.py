"""The adaptive grid form: config, the ask/tell loop, the file, resume, the map figure."""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

pytest.importorskip("adaptive")

from scenes import study_toml

from vibrosweep import adaptive_grid
from vibrosweep.adaptive_grid import AdaptiveGrid, learner_value, make_learner, sample
from vibrosweep.config import ConfigError, config_fingerprint, config_from_dict
from vibrosweep.errors import RunInterrupted
from vibrosweep.status import Status

ROOT = Path(__file__).resolve().parents[2]

STUDY = {
    "parameters": {"units": "dimensionless", "k": 0.0774, "zeta": 0.0317, "v0": 9.168e-4,
                   "alpha": 0.531, "preload": -6.547, "rate": -0.1},
    "protocol": {"vibration_on": 50.0, "unloading_start": 100.0},
    "grid": {"adaptive": {"amplitude": [0.0, 10.0], "frequency": [1.0, 30.0], "points": 8}},
}
RIG = {
    "parameters": {"units": "physical", "preset": "reference_rig"},
    "protocol": {"vibration_on_s": 0.0, "unloading_start_s": 2.0},
    "grid": {"adaptive": {"amplitude_um": [20.0, 160.0], "frequency_Hz": [200.0, 400.0],
                          "points": 6, "loss": "uniform"}},
}


def with_grid(base: dict, **adaptive) -> dict:
    data = json.loads(json.dumps(base))
    data["grid"]["adaptive"].update(adaptive)
    return data


# ------------------------------------------------------------------------------ config
def test_an_adaptive_table_resolves_to_a_points_grid_with_its_table_in_the_fingerprint():
    cfg = config_from_dict(STUDY, "s.toml")
    assert cfg.adaptive == AdaptiveGrid("amplitude", "frequency", (0.0, 10.0), (1.0, 30.0), 8,
                                        "curvature")
    assert cfg.grid.kind == "points" and cfg.grid.size == 8
    assert np.isnan(cfg.grid.amplitude).all()  # chosen as the run goes
    assert cfg.resolved["grid"] == {"adaptive": {"amplitude": [0.0, 10.0],
                                                 "frequency": [1.0, 30.0], "points": 8,
                                                 "loss": "curvature"}}
    other = config_from_dict(with_grid(STUDY, points=9), "s.toml")
    assert config_fingerprint(other) != config_fingerprint(cfg)
    # the config round-trips through its resolved form (what the file stores)
    again = config_from_dict(cfg.resolved, "s.toml")
    assert again == cfg and config_fingerprint(again) == config_fingerprint(cfg)


def test_a_product_config_has_no_adaptive_table_in_its_resolved_form():
    data = json.loads(json.dumps(STUDY))
    data["grid"] = {"amplitude": [0.0, 1.0], "frequency": [2.0]}
    cfg = config_from_dict(data, "s.toml")
    assert cfg.adaptive is None
    assert cfg.resolved["grid"] == {"amplitude": [0.0, 1.0], "frequency": [2.0]}


@pytest.mark.parametrize("base, change, message", [
    (STUDY, {"points": 3}, "s.toml: grid.adaptive.points = 3: must be an integer >= 4"),
    (STUDY, {"points": 2.5}, "s.toml: grid.adaptive.points = 2.5: must be an integer"),
    (STUDY, {"loss": "curv"}, ("s.toml: grid.adaptive.loss = 'curv': must be one of "
                               "'curvature', 'uniform', 'surface'; did you mean 'curvature'?")),
    (STUDY, {"amplitude": [1.0]}, ("s.toml: grid.adaptive.amplitude = [1.0]: must be [low, "
                                   "high], two numbers")),
    (STUDY, {"amplitude": [2.0, 1.0]}, ("s.toml: grid.adaptive.amplitude = [2.0, 1.0]: must be "
                                        "[low, high] with low < high")),
    (STUDY, {"amplitude": [-1.0, 1.0]}, ("s.toml: grid.adaptive.amplitude[0] = -1.0: must be "
                                         ">= 0")),
    (STUDY, {"frequency": [0.0, 1.0]}, "s.toml: grid.adaptive.frequency[0] = 0.0: must be > 0"),
    (STUDY, {"frequency": ["1", 2.0]}, "s.toml: grid.adaptive.frequency[0] = '1' is a string"),
    (STUDY, {"spacing": "log"}, ("s.toml: grid.adaptive.spacing = 'log': unknown key; allowed: "
                                 "amplitude, frequency, points, loss")),
    (RIG, {"amplitude": [0.0, 1.0]}, ("s.toml: grid.adaptive.amplitude = [0.0, 1.0]: amplitude "
                                      "is dimensionless; in a physical config use amplitude_um")),
])
def test_a_bad_adaptive_table_is_one_line_naming_the_key(base, change, message):
    with pytest.raises(ConfigError) as info:
        config_from_dict(with_grid(base, **change), "s.toml")
    assert str(info.value).startswith(message), str(info.value)
    assert "\n" not in str(info.value)


def test_adaptive_beside_other_grid_keys_or_a_preload_study_is_refused():
    data = with_grid(STUDY)
    data["grid"]["amplitude"] = [1.0]
    with pytest.raises(ConfigError, match=r"^s.toml: grid.amplitude = \[1.0\]: with "
                                          "grid.adaptive the grid is the adaptive table alone"):
        config_from_dict(data, "s.toml")
    data = with_grid(STUDY)
    data["study"] = {"kind": "preload"}
    with pytest.raises(ConfigError, match="^s.toml: study.kind = 'preload': an adaptive grid "
                                          "learns the pull-off map"):
        config_from_dict(data, "s.toml")
    with pytest.raises(ConfigError, match="^s.toml: grid.adaptive.points = 3: .* \\(from --set\\)"):
        config_from_dict(STUDY, "s.toml", ["grid.adaptive.points=3"])


# ------------------------------------------------------------------------------ the loop
def step(x, y):
    """A map that is flat but for a steep step along x = 0.5 (width 0.02)."""
    return math.tanh((x - 0.5) / 0.02) + 0.1 * y


def run_loop(spec, function, known=(), free=None, jobs=1):
    calls = []

    def evaluate(batch):
        calls.extend(batch)
        return [(slot, function(x, y), Status.DETACHED) for slot, x, y in batch]
    asked = sample(spec, evaluate, known, free, jobs)
    return calls, asked


@pytest.mark.parametrize("loss, least, most", [("curvature", 0.5, 1.0), ("uniform", 0.0, 0.35)])
def test_the_curvature_loss_puts_the_points_where_the_map_bends(loss, least, most):
    spec = AdaptiveGrid("amplitude", "frequency", (0.0, 1.0), (0.0, 1.0), 150, loss)
    calls, asked = run_loop(spec, step)
    assert asked == len(calls) == 150
    x = np.array([c[1] for c in calls])
    assert len({(c[1], c[2]) for c in calls}) == 150  # distinct points, slots 0..149 once
    assert sorted(c[0] for c in calls) == list(range(150))
    # the band |x - 0.5| < 0.1 is a fifth of the square: uniform sampling puts ~20% there
    near = float(np.mean(np.abs(x - 0.5) < 0.1))
    assert least <= near <= most, near


def test_resuming_tells_the_stored_points_and_computes_only_the_missing_ones():
    spec = AdaptiveGrid("amplitude", "frequency", (0.0, 1.0), (0.0, 1.0), 150)
    first, _ = run_loop(spec, step, free=range(100))  # a run stopped after 100 points
    known = [(x, y, step(x, y), Status.DETACHED) for _, x, y in first]
    calls, asked = run_loop(spec, step, known=known, free=range(100, 150))
    assert asked == len(calls) == 50  # none of the stored 100 again
    assert [c[0] for c in calls] == list(range(100, 150))
    stored = {(x, y) for _, x, y in first}
    assert not stored & {(x, y) for _, x, y in calls}
    # the continued learner refines the step (a fifth of the square), not the flat parts
    assert np.mean([abs(x - 0.5) < 0.1 for _, x, _ in calls]) >= 0.5


def test_the_round_size_keeps_every_worker_busy_twice():
    assert [adaptive_grid.round_size(j) for j in (1, 2, 3, 8)] == [4, 4, 6, 16]
    spec = AdaptiveGrid("amplitude", "frequency", (0.0, 1.0), (0.0, 1.0), 11)
    sizes = []

    def evaluate(batch):
        sizes.append(len(batch))
        return [(slot, step(x, y), Status.DETACHED) for slot, x, y in batch]
    sample(spec, evaluate, jobs=3)
    assert sizes == [6, 5]


def test_a_point_without_a_pull_off_is_told_zero_or_the_interpolant():
    spec = AdaptiveGrid("amplitude", "frequency", (0.0, 2.0), (0.0, 1.0), 10)
    learner = make_learner(spec)
    assert learner_value(learner, (1.0, 0.5), 2.5, Status.DETACHED) == 2.5
    assert learner_value(learner, (1.0, 0.5), math.nan, Status.TIME_LIMIT) == 0.0  # no data
    for point in [(0.0, 0.0), (0.0, 1.0), (2.0, 0.0), (2.0, 1.0), (1.0, 0.2)]:
        learner.tell(point, 2 * point[0] + 3 * point[1])
    # the linear interpolant reproduces a linear map exactly: 2 x + 3 y at (0.5, 0.7)
    assert learner_value(learner, (0.5, 0.7), math.nan, Status.SOLVER_FAILURE) == \
        pytest.approx(2 * 0.5 + 3 * 0.7, rel=1e-12)
    assert learner_value(learner, (0.5, 0.7), math.nan, Status.DETACHED_AT_ONSET) == 0.0


# ------------------------------------------------------------------------------ real runs
def test_an_adaptive_run_stores_its_points_and_a_resume_continues_from_them(tmp_path):
    import vibrosweep
    from vibrosweep.parameters import Vibration
    from vibrosweep.runner import Reporter, run_config
    from vibrosweep.solvers import solve
    cfg = vibrosweep.load_config(STUDY)
    out = tmp_path / "a.h5"
    advanced = []

    def advance(n):  # stop the run after its first 5 points
        advanced.append(n)
        if sum(advanced) >= 5:
            raise KeyboardInterrupt
    with pytest.raises(RunInterrupted, match="5 of 8 points are stored"):
        run_config(cfg, out, jobs=1, reporter=Reporter(advance=advance))
    with h5py.File(out, "r") as f:
        status = f["status"][()]
        first = {k: f[k][()] for k in ("amplitude", "frequency", "enhancement")}
    done = status != 0
    assert done.sum() == 5 and np.isfinite(first["amplitude"][done]).all()
    from click.testing import CliRunner

    from vibrosweep.cli import main
    info = CliRunner().invoke(main, ["info", str(out), "--json"])
    listed = json.loads(info.stdout)  # valid JSON: the unchosen coordinates are null
    assert listed["grid_form"] == "adaptive" and listed["done"] == 5
    chosen = [v is not None for v in listed["grid"]["amplitude"]]
    assert chosen == np.isfinite(first["amplitude"]).tolist() and sum(chosen) >= 5
    summary = run_config(cfg, out, jobs=1)
    assert summary.computed + summary.copied == 3  # the 5 stored points are not recomputed
    ds = vibrosweep.open_result(out)
    assert (ds.status.values != 0).all()
    for name, before in first.items():  # and left as they were
        np.testing.assert_array_equal(ds[name].values[done], before[done])
    xy = np.column_stack([ds.amplitude.values, ds.frequency.values])
    assert len({tuple(p) for p in xy}) == 8
    assert {(0.0, 1.0), (0.0, 30.0), (10.0, 1.0), (10.0, 30.0)} <= {tuple(p) for p in xy}
    assert ((xy >= [0.0, 1.0]) & (xy <= [10.0, 30.0])).all()
    # amplitude 0: the frequency does not enter, one corner is a copy of the other
    zero = np.flatnonzero(ds.amplitude.values == 0.0)
    assert ds.shared.values[zero].sum() == zero.size - 1
    assert np.unique(ds.pull_off.values[zero]).size == 1
    # a stored point is the solve of its scene (independent of the learner's bookkeeping)
    k = int(np.flatnonzero((ds.amplitude.values == 10.0) & (ds.frequency.values == 30.0))[0])
    direct = solve(cfg.params, cfg.protocol, Vibration(10.0, 30.0), cfg.solver)
    assert ds.pull_off.values[k] == direct.pull_off
    # the gain is over the amplitude-0 point of the same scene
    np.testing.assert_allclose(ds.vibration_gain.values,
                               ds.pull_off.values / ds.pull_off.values[zero[0]], rtol=1e-15)


def test_the_cli_runs_plots_and_lists_a_small_physical_adaptive_map(tmp_path):
    config = tmp_path / "rig.toml"
    config.write_text("""
[parameters]
units = "physical"
preset = "reference_rig"
[protocol]
vibration_on_s = 0.0
unloading_start_s = 2.0
[grid]
adaptive = { amplitude_um = [20.0, 160.0], frequency_Hz = [200.0, 400.0], points = 6 }
""")
    out = tmp_path / "rig.h5"
    cli = [sys.executable, "-m", "vibrosweep.cli"]
    run = subprocess.run([*cli, "run", str(config), "-o", str(out), "-j", "1", "--json"],
                         capture_output=True, text=True, check=False, timeout=300, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    rows = [json.loads(line) for line in run.stdout.splitlines()]
    assert sorted(r["point"] for r in rows) == list(range(6))
    assert "adaptive map of 6 points (curvature loss)" in run.stderr
    with h5py.File(out, "r") as f:
        assert f.attrs["grid_form"] == "adaptive" and f.attrs["grid_kind"] == "points"
        hz, um = f["frequency_Hz"][()], f["amplitude_um"][()]
        omega_n, delta_r = 70.4, f.attrs["scale_indentation_m"]
        # the dimensionless coordinates are the physical ones converted: 2 pi f / omega_n
        np.testing.assert_allclose(f["frequency"][()], 2 * np.pi * hz / omega_n, rtol=1e-14)
        np.testing.assert_allclose(f["amplitude"][()], um * 1e-6 / delta_r, rtol=1e-14)
        assert (f["status"][()] == Status.DETACHED).all()
    for row in rows:
        k = row["point"]
        assert (row["amplitude_um"], row["frequency_Hz"]) == (um[k], hz[k])
    plot = subprocess.run([*cli, "plot", str(out), "-o", str(tmp_path), "--kind", "map"],
                          capture_output=True, text=True, check=False, timeout=300, cwd=tmp_path)
    assert plot.returncode == 0, plot.stderr
    assert plot.stdout.split() == [str(tmp_path / "rig_map.png")]
    listed = subprocess.run([*cli, "info", str(out), "--points", "--json"],
                            capture_output=True, text=True, check=False, timeout=120, cwd=tmp_path)
    stored = [json.loads(line) for line in listed.stdout.splitlines()]
    assert [(r["point"], r["amplitude_um"], r["frequency_Hz"]) for r in stored] == \
        [(k, um[k], hz[k]) for k in range(6)]


# ------------------------------------------------------------------------------ the figure
def test_the_map_of_a_points_file_is_linear_on_its_scaled_delaunay_triangles(tmp_path):
    pytest.importorskip("matplotlib")
    from scipy.spatial import Delaunay

    import vibrosweep
    from vibrosweep import plotting
    cfg = vibrosweep.load_config(with_grid(STUDY, points=12))
    out = tmp_path / "m.h5"
    vibrosweep.run(cfg, out, jobs=1)
    with h5py.File(out, "a") as f:  # one point without a pull-off: its triangles are blank
        f["status"][5] = Status.TIME_LIMIT
        f["enhancement"][5] = np.nan
        x, y = f["amplitude"][()], f["frequency"][()]
    ax = plotting.make_figure("map", plotting.load_result(out)).axes[0]
    mesh = next(c for c in ax.collections if type(c).__name__ == "TriMesh")
    triangulation = mesh._triangulation
    expected = Delaunay(np.column_stack([x / 10.0, (y - 1.0) / 29.0])).simplices
    assert {frozenset(t) for t in triangulation.triangles} == {frozenset(t) for t in expected}
    masked = {frozenset(t) for t, m in zip(triangulation.triangles, triangulation.mask) if m}
    assert masked == {frozenset(t) for t in expected if 5 in t}
    assert "12 adaptive points" in ax.get_title()


def test_without_python_adaptive_the_run_is_exit_2_in_one_line_and_makes_no_file(
        tmp_path, monkeypatch):
    from click.testing import CliRunner

    from vibrosweep.cli import main
    toml = tmp_path / "s.toml"
    toml.write_text(study_toml(
        {"adaptive": {"amplitude": [0.0, 10.0], "frequency": [1.0, 30.0], "points": 8}},
        rate=-0.1, vibration_on=50.0, unloading_start=100.0))
    monkeypatch.setitem(sys.modules, "adaptive", None)  # import adaptive: ImportError
    monkeypatch.setitem(sys.modules, "adaptive.learner", None)
    out = tmp_path / "s.h5"
    result = CliRunner().invoke(main, ["run", str(toml), "-o", str(out), "-j", "1"])
    assert result.exit_code == 2, result.output
    assert result.output.strip().splitlines()[-1] == (
        f"Error: {toml}: grid.adaptive: an adaptive grid needs python-adaptive: pip install "
        "'vibrosweep[adaptive]' (python-adaptive)")
    assert not out.exists()
    # a dry run needs no learner
    dry = CliRunner().invoke(main, ["run", str(toml), "--dry-run"])
    assert dry.exit_code == 0 and "adaptive: 8 points over amplitude 0..10 x frequency 1..30, " \
        "loss curvature" in dry.output


def test_write_coordinates_sets_only_the_given_points_of_a_one_dimensional_store(tmp_path):
    from vibrosweep.store import Axis, ResultStore, Variable
    layout = {"axes": [Axis("point", np.arange(6.0), "1", "index")],
              "variables": [Variable("status", "i1", "1", "outcome")], "fingerprint": "f",
              "attrs": {}, "extra_coords": [("x", "point", np.full(6, np.nan), "1", "x")]}
    with ResultStore.open(tmp_path / "p.h5", **layout) as store:
        store.write_coordinates([4, 2], {"x": [40.0, 20.0]})
        np.testing.assert_array_equal(store.read_variable("x"),
                                      [np.nan, np.nan, 20.0, np.nan, 40.0, np.nan])
        with pytest.raises(IndexError, match="outside the grid of 6"):
            store.write_coordinates([6], {"x": [1.0]})
        with pytest.raises(ValueError, match="status is not a coordinate along the points"):
            store.write_coordinates([1], {"status": [1.0]})
    layout2 = {**layout, "axes": [Axis("a", np.arange(2.0), "1", "a"),
                                  Axis("b", np.arange(3.0), "1", "b")], "extra_coords": []}
    with ResultStore.open(tmp_path / "q.h5", **layout2) as store, \
            pytest.raises(ValueError, match="on a 1-D grid only"):
        store.write_coordinates([0], {})
