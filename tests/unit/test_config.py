"""Tests of vibrosweep.config: loading, conversion, every error path, overrides, round trips."""
import copy
import dataclasses
import json
import math
import tomllib

import pytest
import yaml

from vibrosweep.config import (MAX_GRID_POINTS, ConfigError, OutputOptions, RunConfig,
                               SolverOptions, config_fingerprint, config_from_dict, load_config,
                               resolved_json)
from vibrosweep.parameters import REFERENCE_RIG, DimensionlessParameters, Protocol

DIMENSIONLESS_TOML = """\
[parameters]
units = "dimensionless"
k = 0.0774        # all six required
zeta = 0.0317
v0 = 9.168e-4
alpha = 0.531
preload = -6.547
rate = -0.1
[protocol]
vibration_on = 50.0
unloading_start = 100.0
[grid]
amplitude = { start = 0.0, stop = 10.0, num = 11 }
frequency = { start = 1.0, stop = 30.0, num = 30 }
"""

DIMENSIONLESS_YAML = """\
parameters:
  units: dimensionless
  k: 0.0774
  zeta: 0.0317
  v0: 9.168e-4
  alpha: 0.531
  preload: -6.547
  rate: -0.1
protocol:
  vibration_on: 50.0
  unloading_start: 100.0
grid:
  amplitude: {start: 0.0, stop: 10.0, num: 11}
  frequency: {start: 1.0, stop: 30.0, num: 30}
"""

PHYSICAL_TOML = """\
[parameters]
units = "physical"
preset = "reference_rig"
[protocol]
vibration_on_s = 1.0
unloading_start_s = 2.0
[grid]
amplitude_um = 100.0
frequency_Hz = [200.0, 300.0, 400.0]
"""

#: The reference rig written out key by key, in the file's units.
REFERENCE_RIG_KEYS = {
    "radius_mm": 51.5, "natural_frequency_rad_per_s": 70.4, "damping_ratio": 0.0317,
    "stiffness_N_per_m": 320.0, "modulus_MPa": 4.5, "work_of_adhesion_mJ_per_m2": 236.0,
    "v0_um_per_s": 44.5, "alpha": 0.531, "preload_mN": -250.0, "rate_um_per_s": -5.0,
}

DIMENSIONLESS = tomllib.loads(DIMENSIONLESS_TOML)
PHYSICAL = tomllib.loads(PHYSICAL_TOML)
DELETE = object()  # marker for modified(): remove the key


def write(tmp_path, text, name="run.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def write_yaml(tmp_path, data, name="run.yaml"):
    return write(tmp_path, yaml.safe_dump(data), name)


def expect_error(call, *needles):
    """Assert call() raises a one-line ConfigError containing every needle; return the text."""
    with pytest.raises(ConfigError) as info:
        call()
    message = str(info.value)
    assert "\n" not in message and "\r" not in message, message
    for needle in needles:
        assert needle in message, f"{needle!r} not in {message!r}"
    return message


def modified(base, path, value):
    """Copy of base with base[path[0]][path[1]]... set to value (or deleted for DELETE)."""
    data = copy.deepcopy(base)
    node = data
    for part in path[:-1]:
        node = node.setdefault(part, {})
    if value is DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return data


def same_apart_from_source(a: RunConfig, b: RunConfig) -> bool:
    return dataclasses.replace(a, source=b.source) == b


# --- loading ---------------------------------------------------------------------------------

@pytest.mark.parametrize("name,text", [("run.toml", DIMENSIONLESS_TOML),
                                       ("run.yaml", DIMENSIONLESS_YAML),
                                       ("run.yml", DIMENSIONLESS_YAML)])
def test_dimensionless_config_loads(tmp_path, name, text):
    path = write(tmp_path, text, name)
    cfg = load_config(path)
    assert cfg.source == str(path)
    assert cfg.units == "dimensionless"
    assert cfg.params == DimensionlessParameters(k=0.0774, zeta=0.0317, v0=9.168e-4, alpha=0.531,
                                                 preload=-6.547, rate=-0.1)
    assert cfg.protocol == Protocol(vibration_on=50.0, unloading_start=100.0, t_end=None)
    assert cfg.amplitudes == tuple(float(i) for i in range(11))
    assert cfg.frequencies == tuple(float(i) for i in range(1, 31))
    assert cfg.solver == SolverOptions() and cfg.output == OutputOptions()
    assert cfg.rig is None and cfg.scales is None
    assert cfg.amplitudes_physical is None and cfg.frequencies_physical is None


def test_toml_and_yaml_give_the_same_config_and_fingerprint(tmp_path):
    a = load_config(write(tmp_path, DIMENSIONLESS_TOML, "a.toml"))
    b = load_config(write(tmp_path, DIMENSIONLESS_YAML, "b.yaml"))
    assert same_apart_from_source(a, b)
    assert config_fingerprint(a) == config_fingerprint(b)
    assert len(config_fingerprint(a)) == 64


def test_resolved_has_every_default(tmp_path):
    cfg = load_config(write(tmp_path, DIMENSIONLESS_TOML))
    assert cfg.resolved["solver"] == {"method": "auto", "rtol": 1e-6, "atol": 1e-9,
                                      "max_wall_seconds": 600.0, "max_steps": 2_000_000_000,
                                      "error_estimate": "tail"}
    assert cfg.resolved["output"] == {"histories": "none", "raw_stride": 10,
                                      "raw_max_samples": 200_000}
    assert cfg.resolved["protocol"] == {"vibration_on": 50.0, "unloading_start": 100.0,
                                        "t_end": None}
    assert cfg.resolved["parameters"]["units"] == "dimensionless"
    assert cfg.resolved["grid"]["amplitude"] == list(cfg.amplitudes)
    assert json.loads(resolved_json(cfg)) == cfg.resolved


def independent_reference_rig():
    """docs/model.md §2 scales of the reference rig, computed here from the formulas."""
    R, E, dg, k, wn = 51.5e-3, 4.5e6, 236e-3, 320.0, 70.4
    a_r = (3 * math.pi * dg * R ** 2 / (4 * E)) ** (1 / 3)
    delta_r = a_r ** 2 / R
    F_r = math.pi * R * dg
    return dict(a_r=a_r, delta_r=delta_r, F_r=F_r, wn=wn, k=k * delta_r / F_r,
                preload=-250e-3 / F_r, rate=-5e-6 / (wn * delta_r), v0=44.5e-6 / (wn * a_r))


@pytest.mark.parametrize("parameters", [{"units": "physical", "preset": "reference_rig"},
                                        {"units": "physical", **REFERENCE_RIG_KEYS}],
                         ids=["preset", "explicit"])
def test_physical_reference_rig(tmp_path, parameters):
    cfg = load_config(write_yaml(tmp_path, modified(PHYSICAL, ("parameters",), parameters)))
    ref = independent_reference_rig()
    assert cfg.units == "physical"
    assert cfg.rig == REFERENCE_RIG
    assert cfg.params.k == pytest.approx(0.07736, rel=1e-4)
    assert cfg.params.k == pytest.approx(ref["k"], rel=1e-12)
    assert cfg.params.preload == pytest.approx(-6.5474, rel=1e-5)
    assert cfg.params.preload == pytest.approx(ref["preload"], rel=1e-12)
    assert cfg.params.rate == pytest.approx(-0.0076946, rel=1e-5)
    assert cfg.params.rate == pytest.approx(ref["rate"], rel=1e-12)
    assert cfg.params.v0 == pytest.approx(ref["v0"], rel=1e-12)
    assert cfg.params.zeta == 0.0317 and cfg.params.alpha == 0.531
    assert cfg.scales.indentation == pytest.approx(ref["delta_r"], rel=1e-12)
    assert cfg.frequencies == pytest.approx([2 * math.pi * f / 70.4 for f in (200, 300, 400)],
                                            rel=1e-12)
    assert cfg.amplitudes == pytest.approx([100e-6 / ref["delta_r"]], rel=1e-12)
    assert cfg.amplitudes_physical == (100.0,)
    assert cfg.frequencies_physical == (200.0, 300.0, 400.0)
    assert cfg.protocol == Protocol(vibration_on=70.4, unloading_start=140.8)
    assert cfg.resolved["parameters"] == {"units": "physical", **REFERENCE_RIG_KEYS}
    assert cfg.resolved["grid"] == {"amplitude_um": [100.0], "frequency_Hz": [200.0, 300.0, 400.0]}


def test_physical_key_overrides_preset(tmp_path):
    data = modified(PHYSICAL, ("parameters", "modulus_MPa"), 2.8)
    cfg = load_config(write_yaml(tmp_path, data))
    assert cfg.rig == dataclasses.replace(REFERENCE_RIG, modulus=2.8e6)
    assert cfg.resolved["parameters"]["modulus_MPa"] == 2.8
    assert cfg.resolved["parameters"]["radius_mm"] == 51.5


def test_physical_t_end(tmp_path):
    cfg = load_config(write_yaml(tmp_path, modified(PHYSICAL, ("protocol", "t_end_s"), 10.0)))
    assert cfg.protocol.t_end == pytest.approx(704.0)


@pytest.mark.parametrize("axis,expected", [
    ({"start": 1.0, "stop": 1000.0, "num": 4, "spacing": "log"}, [1.0, 10.0, 100.0, 1000.0]),
    ({"start": 0.0, "stop": 1.0, "num": 3, "spacing": "linear"}, [0.0, 0.5, 1.0]),
    ({"start": 2.5, "stop": 7.0, "num": 1}, [2.5]),
    ({"start": 3.0, "stop": 1.0, "num": 3}, [3.0, 2.0, 1.0]),
    ({"start": 0, "stop": 4, "num": 5.0}, [0.0, 1.0, 2.0, 3.0, 4.0]),  # whole float num
    (4.0, [4.0]),
    (3, [3.0]),
    ([3.0, 1.0, 2.0], [3.0, 1.0, 2.0]),  # order kept
    ([0, 5], [0.0, 5.0]),
])
def test_amplitude_axis_forms(tmp_path, axis, expected):
    cfg = load_config(write_yaml(tmp_path, modified(DIMENSIONLESS, ("grid", "amplitude"), axis)))
    assert cfg.amplitudes == pytest.approx(expected, rel=1e-12)
    assert cfg.resolved["grid"]["amplitude"] == list(cfg.amplitudes)


def test_log_frequency_axis_endpoints_exact(tmp_path):
    axis = {"start": 0.5, "stop": 50.0, "num": 7, "spacing": "log"}
    cfg = load_config(write_yaml(tmp_path, modified(DIMENSIONLESS, ("grid", "frequency"), axis)))
    assert cfg.frequencies[0] == 0.5 and cfg.frequencies[-1] == 50.0
    ratios = [b / a for a, b in zip(cfg.frequencies, cfg.frequencies[1:])]
    assert ratios == pytest.approx([10 ** (2 / 6)] * 6, rel=1e-12)


def test_options_sections(tmp_path):
    text = DIMENSIONLESS_TOML + """
[solver]
method = "dopri5"
rtol = 1e-8
max_steps = 1e6
[output]
histories = "raw"
raw_stride = 3
"""
    cfg = load_config(write(tmp_path, text))
    assert cfg.solver == SolverOptions(method="dopri5", rtol=1e-8, max_steps=1_000_000)
    assert isinstance(cfg.solver.max_steps, int)
    assert cfg.output == OutputOptions(histories="raw", raw_stride=3)


def test_empty_yaml_section_is_empty_table(tmp_path):
    text = DIMENSIONLESS_YAML + "solver:\noutput:\n"
    assert load_config(write(tmp_path, text, "run.yaml")).solver == SolverOptions()


# --- errors in values and keys ---------------------------------------------------------------

D, P = DIMENSIONLESS, PHYSICAL

VALUE_ERRORS = [
    # (base, path, value, needles)
    (D, ("paramters",), {}, ["paramters", "unknown section", "did you mean 'parameters'?"]),
    (D, ("grid", "frequncy"), [1.0], ["grid.frequncy", "unknown key", "did you mean 'frequency'?"]),
    (D, ("solver", "rtoll"), 1e-6, ["solver.rtoll", "did you mean 'rtol'?"]),
    (D, ("solver", "zzz"), 1, ["solver.zzz", "unknown key; allowed: method, rtol"]),
    (D, ("grid", "amplitude", "nmu"), 3, ["grid.amplitude.nmu", "did you mean 'num'?"]),
    (D, ("parameters", "k"), DELETE, ["parameters.k", "missing required key"]),
    (D, ("parameters", "units"), DELETE, ["parameters.units", "missing required key"]),
    (D, ("protocol", "unloading_start"), DELETE, ["protocol.unloading_start", "missing"]),
    (D, ("grid", "amplitude", "num"), DELETE, ["grid.amplitude.num", "missing required key"]),
    (D, ("grid",), DELETE, ["grid", "missing required section"]),
    (D, ("solver",), 3, ["solver = 3", "must be a table"]),
    (D, ("parameters", "units"), "SI", ["parameters.units = 'SI'", "'dimensionless', 'physical'"]),
    (D, ("parameters", "units"), "physicl", ["parameters.units", "did you mean 'physical'?"]),
    # types
    (D, ("parameters", "k"), "abc", ["parameters.k = 'abc' is a string: must be a number"]),
    (D, ("parameters", "k"), "0.0774", ["parameters.k", "without quotes"]),
    (D, ("parameters", "k"), [0.0774], ["parameters.k", "must be a number, not list"]),
    (D, ("parameters", "k"), None, ["parameters.k", "is empty"]),
    (D, ("solver", "rtol"), True, ["solver.rtol = True", "must be a number, not bool"]),
    (D, ("grid", "amplitude", "num"), True, ["grid.amplitude.num = True", "not bool"]),
    (D, ("grid", "amplitude", "num"), 2.5, ["grid.amplitude.num = 2.5", "must be an integer"]),
    (D, ("solver", "max_steps"), 1.5, ["solver.max_steps = 1.5", "must be an integer"]),
    (D, ("output", "raw_stride"), False, ["output.raw_stride = False", "not bool"]),
    (D, ("solver", "method"), 5, ["solver.method = 5", "must be one of 'auto', 'dopri5'"]),
    # not finite
    (D, ("parameters", "zeta"), math.nan, ["parameters.zeta = nan", "must be finite"]),
    (D, ("protocol", "t_end"), math.inf, ["protocol.t_end = inf", "must be finite"]),
    (D, ("grid", "amplitude"), [0.0, math.inf], ["grid.amplitude[1] = inf", "must be finite"]),
    (D, ("grid", "frequency", "stop"), math.nan, ["grid.frequency.stop = nan", "finite"]),
    (D, ("solver", "atol"), -math.inf, ["solver.atol = -inf", "finite"]),
    # ranges: DimensionlessParameters
    (D, ("parameters", "k"), 0.0, ["parameters.k = 0.0: must be a finite number > 0"]),
    (D, ("parameters", "zeta"), -0.1, ["parameters.zeta = -0.1: must be a finite number >= 0"]),
    (D, ("parameters", "v0"), 0, ["parameters.v0", "> 0"]),
    (D, ("parameters", "alpha"), 1.5, ["parameters.alpha = 1.5: must be a number in (0, 1]"]),
    (D, ("parameters", "preload"), 2.0, ["parameters.preload = 2.0: must be a finite number < 1.5"]),
    (D, ("parameters", "rate"), 0.1, ["parameters.rate = 0.1", "< 0"]),
    # ranges: Protocol
    (D, ("protocol", "vibration_on"), -1.0, ["protocol.vibration_on = -1.0", ">= 0"]),
    (D, ("protocol", "unloading_start"), 10.0, ["protocol.unloading_start = 10.0",
                                                ">= vibration_on (50.0)"]),
    (D, ("protocol", "t_end"), 100.0, ["protocol.t_end = 100.0", "> unloading_start"]),
    # ranges: SolverOptions / OutputOptions
    (D, ("solver", "method"), "rk4", ["solver.method = 'rk4'", "'auto', 'dopri5'"]),
    (D, ("solver", "rtol"), 0.5, ["solver.rtol = 0.5", "[1e-14, 0.1]"]),
    (D, ("solver", "rtol"), 1e-15, ["solver.rtol = 1e-15"]),
    (D, ("solver", "atol"), 1e-20, ["solver.atol = 1e-20", "[1e-16, 0.1]"]),
    (D, ("solver", "max_wall_seconds"), 0, ["solver.max_wall_seconds = 0", "> 0"]),
    (D, ("solver", "max_steps"), 0, ["solver.max_steps = 0", "integer >= 1"]),
    (D, ("output", "histories"), "all", ["output.histories = 'all'", "'none', 'averaged', 'raw'"]),
    (D, ("output", "raw_stride"), 0, ["output.raw_stride = 0", ">= 1"]),
    (D, ("output", "raw_max_samples"), 99, ["output.raw_max_samples = 99", "[100, 10^7]"]),
    # grid
    (D, ("grid", "amplitude"), [1.0, 2.0, 1.0], ["grid.amplitude", "appears twice", "unique"]),
    (D, ("grid", "frequency"), {"start": 2.0, "stop": 2.0, "num": 3},
     ["grid.frequency", "appears twice"]),
    (D, ("grid", "amplitude"), [], ["grid.amplitude = []", "non-empty list"]),
    (D, ("grid", "amplitude"), "abc", ["grid.amplitude = 'abc'", "must be a number"]),
    (D, ("grid", "amplitude"), [0.0, -1.0], ["grid.amplitude[1] = -1.0", ">= 0"]),
    (D, ("grid", "frequency"), [0.0, 1.0], ["grid.frequency[0] = 0.0", "> 0"]),
    (D, ("grid", "frequency", "start"), 0.0, ["grid.frequency.start = 0.0", "> 0"]),
    (D, ("grid", "amplitude", "num"), 0, ["grid.amplitude.num = 0", "integer >= 1"]),
    (D, ("grid", "amplitude", "spacing"), "lin", ["grid.amplitude.spacing = 'lin'",
                                                  "'linear', 'log'"]),
    (D, ("grid", "amplitude", "spacing"), "log", ["grid.amplitude.start = 0.0",
                                                  "must be > 0 for spacing = 'log'"]),
    (D, ("grid", "amplitude"), {"start": 1.0, "stop": 2.0, "num": MAX_GRID_POINTS + 1},
     ["grid.amplitude.num", f"<= {MAX_GRID_POINTS}"]),
    (D, ("grid", "amplitude"), {"start": 1.0, "stop": 2.0, "num": 40_000},
     ["grid", "40000 values of grid.amplitude x 30 of grid.frequency = 1200000 points",
      f"at most {MAX_GRID_POINTS}"]),
    # dimensionless / physical mix-ups
    (D, ("parameters", "radius_mm"), 50.0, ["parameters.radius_mm", "units = 'physical'"]),
    (D, ("parameters", "preset"), "reference_rig", ["parameters.preset", "units = 'physical'"]),
    (D, ("parameters", "preload_mN"), -1.0, ["parameters.preload_mN",
                                            "in a dimensionless config use preload"]),
    (D, ("protocol", "vibration_on_s"), 1.0, ["protocol.vibration_on_s",
                                              "in a dimensionless config use vibration_on"]),
    (D, ("grid", "frequency_Hz"), [1.0], ["grid.frequency_Hz",
                                          "in a dimensionless config use frequency"]),
    (P, ("grid", "amplitude"), [1.0], ["grid.amplitude",
                                       "in a physical config use amplitude_um [µm]"]),
    (P, ("parameters", "k"), 0.07, ["parameters.k", "in a physical config use stiffness_N_per_m"]),
    (P, ("protocol", "t_end"), 9.0, ["protocol.t_end", "use t_end_s [s]"]),
    # physical values
    (P, ("parameters", "preset"), "reference", ["parameters.preset = 'reference'",
                                                "did you mean 'reference_rig'?"]),
    (P, ("parameters", "preset"), DELETE, ["parameters.radius_mm", "missing required key",
                                           "preset: 'reference_rig'"]),
    (P, ("parameters", "radius_mm"), 0.0, ["parameters.radius_mm = 0.0", "> 0"]),
    (P, ("parameters", "natural_frequency_rad_per_s"), -1.0,
     ["parameters.natural_frequency_rad_per_s = -1.0", "> 0"]),
    (P, ("parameters", "damping_ratio"), -0.1, ["parameters.damping_ratio = -0.1", ">= 0"]),
    (P, ("parameters", "stiffness_N_per_m"), 0.0, ["parameters.stiffness_N_per_m", "> 0"]),
    (P, ("parameters", "modulus_MPa"), -4.5, ["parameters.modulus_MPa = -4.5", "> 0"]),
    (P, ("parameters", "work_of_adhesion_mJ_per_m2"), 0.0,
     ["parameters.work_of_adhesion_mJ_per_m2", "> 0"]),
    (P, ("parameters", "v0_um_per_s"), 0.0, ["parameters.v0_um_per_s", "> 0"]),
    (P, ("parameters", "alpha"), 0.0, ["parameters.alpha = 0.0", "(0, 1]"]),
    (P, ("parameters", "rate_um_per_s"), 5.0, ["parameters.rate_um_per_s = 5.0", "< 0"]),
    (P, ("parameters", "preload_mN"), math.nan, ["parameters.preload_mN = nan", "finite"]),
    (P, ("parameters", "preload_mN"), 60.0, ["parameters.preload_mN = 60.0",
                                            "must be < 57.2744 mN", "JKR pull-off"]),
    (P, ("protocol", "unloading_start_s"), 0.5, ["protocol.unloading_start_s = 0.5",
                                                 ">= vibration_on_s (1.0)"]),
    (P, ("grid", "frequency_Hz"), [200.0, 0.0], ["grid.frequency_Hz[1] = 0.0", "> 0"]),
    (P, ("grid", "amplitude_um"), [5.0, 5.0], ["grid.amplitude_um", "appears twice"]),
    (P, ("grid", "frequency_Hz"), 1e308, ["grid.frequency_Hz", "overflow"]),
]


@pytest.mark.parametrize("base,path,value,needles", VALUE_ERRORS,
                         ids=[".".join(map(str, e[1])) + f"={e[2]!r}"[:30] for e in VALUE_ERRORS])
def test_value_errors(tmp_path, base, path, value, needles):
    path_ = write_yaml(tmp_path, modified(base, path, value), "bad-config.yaml")
    message = expect_error(lambda: load_config(path_), str(path_) + ": ", *needles)
    assert message.startswith(str(path_))


def test_value_errors_from_toml_name_the_file(tmp_path):
    path = write(tmp_path, DIMENSIONLESS_TOML.replace("preload = -6.547", "preload = 2.0"),
                 "configs.toml")
    expect_error(lambda: load_config(path), f"{path}: parameters.preload = 2.0: must be a finite "
                 "number < 1.5")


@pytest.mark.parametrize("text,value,fix", [("1e-3", "'1e-3'", "1.0e-3"),
                                            ("1.0e-3", None, None),
                                            ("1.0e5", "'1.0e5'", "1.0e+5")])
def test_yaml_1_1_exponent_strings(tmp_path, text, value, fix):
    path = write(tmp_path, DIMENSIONLESS_YAML + f"solver:\n  max_wall_seconds: {text}\n",
                 "run.yaml")
    if value is None:
        assert load_config(path).solver.max_wall_seconds == 1e-3
        return
    expect_error(lambda: load_config(path),
                 f"{path}: solver.max_wall_seconds = {value} is a string "
                 f"(YAML 1.1 reads {text} as text): write {fix}")


# --- errors in files -------------------------------------------------------------------------

def test_bad_suffix(tmp_path):
    path = write(tmp_path, "{}", "run.json")
    expect_error(lambda: load_config(path), str(path), "'.json'", ".toml, .yaml, .yml")


def test_missing_file(tmp_path):
    path = tmp_path / "nope.toml"
    expect_error(lambda: load_config(path), str(path), "cannot read")


def test_directory(tmp_path):
    (tmp_path / "dir.toml").mkdir()
    expect_error(lambda: load_config(tmp_path / "dir.toml"), "dir.toml", "cannot read")


def test_undecodable_file(tmp_path):
    path = tmp_path / "run.toml"
    path.write_bytes(b"[parameters]\nunits = \"\xff\xfe\"\n")
    expect_error(lambda: load_config(path), str(path), "UTF-8")


def test_toml_syntax_error(tmp_path):
    path = write(tmp_path, "[parameters]\nunits = \n")
    expect_error(lambda: load_config(path), str(path), "TOML syntax error", "line 2")


def test_yaml_syntax_error(tmp_path):
    path = write(tmp_path, "parameters:\n  units: [physical\ngrid: 3\n", "run.yaml")
    expect_error(lambda: load_config(path), str(path), "YAML error at line 3")


def test_yaml_tab_indentation(tmp_path):
    path = write(tmp_path, "parameters:\n\tunits: physical\n", "run.yml")
    expect_error(lambda: load_config(path), str(path), "YAML error", "line 2")


def test_yaml_python_tags_are_refused(tmp_path):
    path = write(tmp_path, "parameters: !!python/object/apply:os.system ['true']\n", "run.yaml")
    expect_error(lambda: load_config(path), str(path), "YAML error")


@pytest.mark.parametrize("text", ["- 1\n- 2\n", "just text\n", "# only a comment\n"])
def test_yaml_top_level_not_a_mapping(tmp_path, text):
    path = write(tmp_path, text, "run.yaml")
    expect_error(lambda: load_config(path), str(path), "top level must be a mapping")


@pytest.mark.parametrize("name", ["run.toml", "run.yaml"])
def test_empty_file(tmp_path, name):
    path = write(tmp_path, " \n\n", name)
    expect_error(lambda: load_config(path), str(path), "empty", "parameters, protocol, grid")


def test_deeply_nested_file(tmp_path):
    path = write(tmp_path, "x = " + "[" * 5000 + "]" * 5000 + "\n")
    expect_error(lambda: load_config(path), str(path))


def test_config_from_dict_rejects_non_mapping():
    expect_error(lambda: config_from_dict([1, 2], source="mem.toml"), "mem.toml", "mapping")


# --- overrides -------------------------------------------------------------------------------

@pytest.mark.parametrize("override,check", [
    ("solver.rtol=1e-8", lambda c: c.solver.rtol == 1e-8),
    ("solver.max_steps=1000", lambda c: c.solver.max_steps == 1000),
    ("solver.method=dopri5", lambda c: c.solver.method == "dopri5"),
    ("solver.method='dopri5'", lambda c: c.solver.method == "dopri5"),
    ('output.histories="raw"', lambda c: c.output.histories == "raw"),
    ("parameters.preload=-3", lambda c: c.params.preload == -3.0),
    ("protocol.t_end=5000.0", lambda c: c.protocol.t_end == 5000.0),
    ("grid.frequency=[2.0, 1.0]", lambda c: c.frequencies == (2.0, 1.0)),
    ("grid.amplitude.num=5", lambda c: c.amplitudes == (0.0, 2.5, 5.0, 7.5, 10.0)),
    ("grid.amplitude={start=1, stop=100, num=3, spacing='log'}",
     lambda c: c.amplitudes == pytest.approx((1.0, 10.0, 100.0))),
    (" grid . amplitude . stop = 20 ", lambda c: c.amplitudes[-1] == 20.0),
])
def test_override_values(tmp_path, override, check):
    path = write(tmp_path, DIMENSIONLESS_TOML)
    cfg = load_config(path, [override])
    assert check(cfg)
    assert cfg.resolved == load_config(path, [override]).resolved


def test_override_changes_resolved_and_fingerprint(tmp_path):
    path = write(tmp_path, DIMENSIONLESS_TOML)
    plain, changed = load_config(path), load_config(path, ["solver.rtol=1e-8"])
    assert changed.resolved["solver"]["rtol"] == 1e-8
    assert config_fingerprint(plain) != config_fingerprint(changed)
    assert config_fingerprint(plain) == config_fingerprint(load_config(path))


def test_overrides_apply_in_order_and_single_string_accepted(tmp_path):
    path = write(tmp_path, DIMENSIONLESS_TOML)
    assert load_config(path, ["solver.rtol=1e-8", "solver.rtol=1e-7"]).solver.rtol == 1e-7
    assert load_config(path, "solver.rtol=1e-8").solver.rtol == 1e-8


def test_override_physical(tmp_path):
    path = write(tmp_path, PHYSICAL_TOML)
    cfg = load_config(path, ["parameters.modulus_MPa=2.8", "grid.frequency_Hz=250"])
    assert cfg.rig.modulus == 2.8e6
    assert cfg.frequencies_physical == (250.0,)


@pytest.mark.parametrize("override,needles", [
    ("solver.rtol", ["--set 'solver.rtol'", "section.key=value"]),
    ("rtol=1e-8", ["--set 'rtol=1e-8'", "section.key=value"]),
    ("solver..rtol=1", ["--set 'solver..rtol=1'"]),
    ("=1", ["--set '=1'"]),
    ("grid.frequency.num=5", ["--set grid.frequency.num=5", "grid.frequency is a list"]),
])
def test_malformed_overrides(tmp_path, override, needles):
    path = write(tmp_path, DIMENSIONLESS_TOML.replace(
        "frequency = { start = 1.0, stop = 30.0, num = 30 }", "frequency = [1.0, 2.0]"))
    message = expect_error(lambda: load_config(path, [override]), *needles)
    assert message.startswith("--set")


@pytest.mark.parametrize("override,needles", [
    ("solver.rtol=2", ["solver.rtol = 2", "[1e-14, 0.1]", "(from --set)"]),
    ("solver.rtol=true", ["solver.rtol = True", "not bool"]),
    ("grid.amplitude.num=0", ["grid.amplitude.num = 0", "(from --set)"]),
    ("grid.amplitude.spacing=log", ["grid.amplitude.start = 0.0", "spacing = 'log'"]),
    ("sovler.rtol=1e-8", ["sovler", "did you mean 'solver'?"]),
    ("solver.rtool=1e-8", ["solver.rtool", "did you mean 'rtol'?"]),
    ("solver.method=rk45", ["solver.method = 'rk45'", "'auto', 'dopri5'"]),
    ("parameters.k=abc", ["parameters.k = 'abc' is a string"]),
])
def test_bad_override_values_name_file_and_key(tmp_path, override, needles):
    path = write(tmp_path, DIMENSIONLESS_TOML)
    expect_error(lambda: load_config(path, [override]), f"{path}: ", *needles)


def test_config_from_dict_does_not_modify_its_input():
    data = copy.deepcopy(DIMENSIONLESS)
    config_from_dict(data, overrides=["grid.amplitude.num=3", "solver.rtol=1e-8"])
    assert data == DIMENSIONLESS


# --- round trips -----------------------------------------------------------------------------

@pytest.mark.parametrize("text,overrides", [
    (DIMENSIONLESS_TOML, ()),
    (DIMENSIONLESS_TOML, ("protocol.t_end=5000", "grid.frequency={start=1, stop=30, num=7, "
                          "spacing='log'}", "solver.method=dopri5", "output.histories=raw")),
    (PHYSICAL_TOML, ()),
    (PHYSICAL_TOML, ("parameters.modulus_MPa=2.8", "protocol.t_end_s=3.3",
                     "grid.amplitude_um={start=0, stop=123.4, num=9}")),
])
def test_resolved_round_trip(tmp_path, text, overrides):
    cfg = load_config(write(tmp_path, text), overrides)
    again = config_from_dict(json.loads(resolved_json(cfg)), source=cfg.source)
    assert again == cfg
    assert again.resolved == cfg.resolved
    assert config_fingerprint(again) == config_fingerprint(cfg)
    # and through a YAML file, as a user would save it
    saved = config_from_dict(yaml.safe_load(yaml.safe_dump(cfg.resolved)), source=cfg.source)
    assert saved == cfg


def test_run_config_is_hashable_and_frozen(tmp_path):
    cfg = load_config(write(tmp_path, DIMENSIONLESS_TOML))
    hash(cfg)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.units = "physical"
