"""The N-D grid: axes from any parameter key, scenes per point, and which points share a
result (vibrosweep.grid, built by vibrosweep.config)."""
import math

import numpy as np
import pytest

from vibrosweep.config import ConfigError, config_from_dict
from vibrosweep.grid import boxes, representatives
from vibrosweep.parameters import PRESETS, to_dimensionless

STUDY = {"units": "dimensionless", "k": 0.0774, "zeta": 0.0317, "v0": 9.168e-4,
         "alpha": 0.531, "preload": -6.547, "rate": -1.0}
PROTOCOL = {"vibration_on": 5.0, "unloading_start": 20.0}


def study(grid, **parameters):
    params = {k: v for k, v in {**STUDY, **parameters}.items() if k not in grid}
    return config_from_dict({"parameters": params, "protocol": dict(PROTOCOL), "grid": grid})


def test_axes_keep_the_config_order_and_scenes_follow_them():
    cfg = study({"v0": [1e-3, 2e-3, 4e-3], "amplitude": [0.0, 4.0], "frequency": [10.0, 25.0]})
    grid = cfg.grid
    assert grid.dims == ("v0", "amplitude", "frequency")
    assert grid.shape == (3, 2, 2)
    for flat in range(grid.size):
        i, j, m = np.unravel_index(flat, grid.shape)
        scene = grid.scene(flat)
        assert scene.params.v0 == [1e-3, 2e-3, 4e-3][i]
        assert scene.vibration.amplitude == [0.0, 4.0][j]
        assert scene.vibration.frequency == [10.0, 25.0][m]
        assert scene.params.k == STUDY["k"]
        assert grid.coordinates(flat) == {"v0": [1e-3, 2e-3, 4e-3][i],
                                          "amplitude": [0.0, 4.0][j],
                                          "frequency": [10.0, 25.0][m]}


def test_amplitude_zero_points_share_per_combination_only():
    cfg = study({"amplitude": [0.0, 4.0], "frequency": [10.0, 16.6, 25.0], "v0": [1e-3, 2e-3]})
    rep = representatives(cfg.grid, shares_zero_amplitude=True)
    index = np.array(np.unravel_index(rep, cfg.grid.shape)).T.reshape(2, 3, 2, 3)
    # amplitude 0: every frequency takes frequency index 0 of the same v0
    for j in range(3):
        for m in range(2):
            assert tuple(index[0, j, m]) == (0, 0, m)
    # amplitude 4: every point is its own
    flat = np.arange(cfg.grid.size).reshape(cfg.grid.shape)
    assert (rep.reshape(cfg.grid.shape)[1] == flat[1]).all()
    # a model whose result depends on frequency at amplitude 0 shares nothing
    assert (representatives(cfg.grid, False) == np.arange(cfg.grid.size)).all()


def test_combinations_share_only_when_their_scenes_are_identical():
    """Two rates: different scenes, nothing shared. The same scene reached twice (a points
    grid listing one condition twice) is computed once."""
    cfg = study({"amplitude": [4.0], "frequency": [10.0], "rate": [-1.0, -2.0]})
    assert representatives(cfg.grid, True).tolist() == [0, 1]
    twice = study({"points": {"amplitude": [4.0, 4.0, 2.0], "frequency": [10.0, 10.0, 10.0]}})
    assert representatives(twice.grid, True).tolist() == [0, 0, 2]


def test_physical_scales_follow_a_swept_modulus():
    base = {"units": "physical", "preset": "reference_rig"}
    cfg = config_from_dict({"parameters": base,
                            "protocol": {"vibration_on_s": 0.0, "unloading_start_s": 60.0},
                            "grid": {"amplitude_um": [20.0, 40.0], "frequency_Hz": [300.0],
                                     "modulus_MPa": [4.5, 6.0]}})
    rig = PRESETS["reference_rig"]
    for flat in range(cfg.grid.size):
        i, j, m = np.unravel_index(flat, cfg.grid.shape)
        modulus = [4.5e6, 6.0e6][m]
        params, scales = to_dimensionless(type(rig)(**{**rig.__dict__, "modulus": modulus}))
        scene = cfg.grid.scene(flat)
        assert scene.scales == scales
        assert scene.params == params
        assert scene.vibration.amplitude == pytest.approx([20e-6, 40e-6][i] / scales.indentation,
                                                          rel=1e-15)
        assert scene.vibration.frequency == pytest.approx(
            2 * math.pi * 300.0 / rig.natural_frequency, rel=1e-15)


def test_points_grid_reads_a_csv_and_shares_identical_scenes(tmp_path):
    (tmp_path / "conditions.csv").write_text(
        "amplitude,frequency,v0\n0,10,1e-3\n4,10,1e-3\n0,25,1e-3\n4,25,2e-3\n")
    params = {k: v for k, v in STUDY.items() if k != "v0"}
    cfg = config_from_dict({"parameters": params, "protocol": dict(PROTOCOL),
                            "grid": {"points": "conditions.csv"}}, base_dir=tmp_path)
    assert cfg.grid.kind == "points" and cfg.grid.dims == ("point",)
    assert cfg.grid.scene(3).params.v0 == 2e-3
    assert cfg.grid.scene(3).vibration.amplitude == 4.0
    # point 2 (amplitude 0, same v0) takes point 0's result
    assert representatives(cfg.grid, True).tolist() == [0, 1, 0, 3]


@pytest.mark.parametrize("grid, needle", [
    ({"amplitude": [1.0], "frequency": [10.0], "k": [0.1, -1.0]}, "grid.k = -1.0"),
    ({"amplitude": [1.0], "frequency": [10.0], "alpha": 2.0}, "grid.alpha = 2.0"),
    ({"amplitude": [1.0], "frequency": [10.0], "preload": [2.0]}, "grid.preload = 2.0"),
    ({"amplitude": [1.0], "frequency": [10.0], "amplitude_um": [1.0]},
     "amplitude_um is physical"),
    ({"amplitude": [1.0], "frequency": [10.0], "points": "x.csv"}, "grid.amplitude"),
])
def test_bad_axes_get_one_line_naming_the_grid_key(grid, needle):
    with pytest.raises(ConfigError) as info:
        study(grid)
    assert needle in str(info.value) and "\n" not in str(info.value)


def test_a_key_in_the_grid_and_in_its_section_is_refused():
    with pytest.raises(ConfigError, match="grid.v0: is also given as parameters.v0"):
        config_from_dict({"parameters": dict(STUDY), "protocol": dict(PROTOCOL),
                          "grid": {"amplitude": [1.0], "frequency": [10.0], "v0": [1e-3]}})


def test_the_point_cap_applies_to_the_product():
    with pytest.raises(ConfigError, match="= 1200000 points: must be at most 1000000"):
        study({"amplitude": {"start": 1, "stop": 2, "num": 1000},
               "frequency": {"start": 1, "stop": 2, "num": 400}, "v0": [1e-3, 2e-3, 3e-3]})


def test_boxes_cover_exactly_the_points():
    shape = (4, 5, 3)
    rng = np.random.default_rng(0)
    for _ in range(50):
        flat = np.sort(rng.choice(np.prod(shape), size=rng.integers(1, 40), replace=False))
        covered = []
        for box, members in boxes(flat, shape):
            mask = np.zeros(shape, bool)
            mask[box] = True
            assert sorted(np.flatnonzero(mask).tolist()) == sorted(members.tolist())
            covered.extend(members.tolist())
        assert sorted(covered) == flat.tolist()
    line = np.arange(1, 10**6)  # the amplitude-0 row of a 1 x 10^6 grid: one box
    assert len(boxes(line, (1, 10**6))) == 1
