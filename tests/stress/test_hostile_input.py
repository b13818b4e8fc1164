"""Hostile input (issue #6): every bad config or output path is refused before any work, with
one clear line on stderr and exit code 2; none executes code, hangs, eats memory, or leaves a
partial output file behind.

Most cases call the click command in this process (``CliRunner``, which also turns an
unhandled exception into a test failure with its traceback). The cases that could hang or eat
memory (an alias bomb, a huge or deeply nested file) run the CLI in a child process with a
wall-clock alarm and an address-space limit, both set after the imports, so that they measure
the config handling only.
"""
from __future__ import annotations

import json
import random
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import yaml
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vibrosweep.cli import main

BASE = {
    "parameters": {"units": "dimensionless", "k": 0.0774, "zeta": 0.0317, "v0": 9.168e-4,
                   "alpha": 0.531, "preload": -6.547, "rate": -1.0},
    "protocol": {"vibration_on": 0.0, "unloading_start": 2.0},
    "grid": {"amplitude": [0.0, 4.0], "frequency": [16.62]},
}


def toml_text(changes: dict | None = None) -> str:
    """The base config as TOML; ``changes`` maps "section.key" to TOML value text (None drops
    the key)."""
    sections = {name: {k: repr(v) if not isinstance(v, str) else json.dumps(v)
                       for k, v in table.items()} for name, table in BASE.items()}
    for dotted, text in (changes or {}).items():
        section, key = dotted.split(".", 1)
        table = sections.setdefault(section, {})
        if text is None:
            table.pop(key, None)
        else:
            table[key] = text
    return "\n".join(f"[{name}]\n" + "\n".join(f"{k} = {v}" for k, v in table.items()) + "\n"
                     for name, table in sections.items())


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def assert_refused(result, output: Path | None = None, config: Path | None = None):
    """Exit 2, nothing on stdout, exactly one line on stderr starting with 'Error:', no
    traceback; the output file not created."""
    assert result.exit_code == 2, result.output
    assert result.stdout == ""
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("Error: "), lines[0]
    assert "Traceback" not in result.output
    if config is not None:
        assert str(config) in lines[0]
    if output is not None:
        assert not output.exists()
        assert not list(output.parent.glob(f".{output.name}.tmp*"))  # no half-made file


def refuse_file(tmp_path: Path, name: str, content, *extra):
    config = tmp_path / name
    if isinstance(content, bytes):
        config.write_bytes(content)
    else:
        config.write_text(content, encoding="utf-8")
    output = tmp_path / "out.h5"
    result = invoke("run", config, "-o", output, "-j", "1", *extra)
    assert_refused(result, output, config)
    return result.stderr.strip()


# ---------------------------------------------------------------------- empty files and junk
@pytest.mark.parametrize("name", ["run.toml", "run.yaml", "run.yml"])
@pytest.mark.parametrize("content", [b"", b"   \n\t\n", "\ufeff".encode()],
                         ids=["empty", "whitespace", "bom only"])
def test_an_empty_config_is_refused(tmp_path, name, content):
    assert "empty" in refuse_file(tmp_path, name, content)


@pytest.mark.parametrize("name", ["junk.toml", "junk.yaml"])
@pytest.mark.parametrize("seed", range(4))
def test_binary_junk_is_refused(tmp_path, name, seed):
    junk = random.Random(seed).randbytes(4096)
    refuse_file(tmp_path, name, junk)


@pytest.mark.parametrize("name", ["junk.toml", "junk.yaml"])
@pytest.mark.parametrize("seed", range(4))
def test_utf8_junk_with_control_characters_is_refused(tmp_path, name, seed):
    rng = random.Random(seed)
    alphabet = "\x00\x01\x1b\x7f\t\r\n :[]{}-&*!|>'\"#%@`,=.\u2028\ufeff\U0001F4A5ab01"
    refuse_file(tmp_path, name, "".join(rng.choice(alphabet) for _ in range(2000)))


# ---------------------------------------------------- fuzzed values in an otherwise good config
LEAVES = (st.none() | st.booleans() | st.integers(-10 ** 30, 10 ** 30)
          | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=12))
VALUES = st.recursive(LEAVES, lambda inner: st.lists(inner, max_size=4)
                      | st.dictionaries(st.text(max_size=6), inner, max_size=3), max_leaves=10)
KEYS = ["parameters.units", "parameters.k", "parameters.zeta", "parameters.v0",
        "parameters.alpha", "parameters.preload", "parameters.rate", "protocol.vibration_on",
        "protocol.unloading_start", "protocol.t_end", "grid.amplitude", "grid.frequency",
        "solver.method", "solver.rtol", "solver.max_steps", "solver.max_wall_seconds",
        "output.histories", "output.raw_stride", "execution.backend", "execution.jobs",
        "parameters", "protocol", "grid", "solver", "unknown"]


@settings(max_examples=150, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(key=st.sampled_from(KEYS), value=VALUES)
def test_any_value_anywhere_is_validated_or_refused_in_one_line(tmp_path_factory, key, value):
    """A YAML config with one value replaced by anything (nested lists and tables, NaN, inf,
    huge integers, strings, null): ``--dry-run`` (validate only) accepts it or refuses it in
    one line, never with a traceback."""
    data = json.loads(json.dumps(BASE))
    section, _, name = key.partition(".")
    if name:
        data.setdefault(section, {})[name] = value
    else:
        data[section] = value
    folder = tmp_path_factory.mktemp("fuzz")
    config = folder / "fuzz.yaml"
    config.write_text(yaml.safe_dump(data), encoding="utf-8")
    result = invoke("run", config, "--dry-run", "-o", folder / "out.h5")
    assert result.exit_code in (0, 2), result.output
    if result.exit_code == 2:
        assert_refused(result, folder / "out.h5")
    assert not (folder / "out.h5").exists()  # a dry run writes nothing


# --------------------------------------------------------- YAML tags, duplicates, aliases
@pytest.mark.parametrize("tag", [
    "!!python/object/apply:os.system [\"touch {marker}\"]",
    "!!python/object/new:os.system [\"touch {marker}\"]",
    "!!python/object/apply:subprocess.call [[\"touch\", \"{marker}\"]]",
    "!!python/name:os.system",
    "!!python/module:os",
])
def test_python_yaml_tags_are_refused_and_never_executed(tmp_path, tag):
    marker = tmp_path / "EXECUTED"
    text = ("parameters:\n  units: dimensionless\n  k: " + tag.format(marker=marker) + "\n"
            "protocol: {vibration_on: 0.0, unloading_start: 2.0}\n"
            "grid: {amplitude: [0.0], frequency: [1.0]}\n")
    message = refuse_file(tmp_path, "tags.yaml", text)
    assert "YAML error" in message and "python/" in message
    assert not marker.exists()


def test_duplicated_toml_keys_are_refused(tmp_path):
    text = toml_text().replace("k = 0.0774", "k = 0.0774\nk = 0.5")
    assert "TOML syntax error" in refuse_file(tmp_path, "dup.toml", text)


@pytest.mark.parametrize("where", ["key", "section"])
def test_duplicated_yaml_keys_are_refused(tmp_path, where):
    text = yaml.safe_dump(BASE, default_flow_style=False)
    if where == "key":
        text = text.replace("  k: 0.0774\n", "  k: 0.0774\n  k: 0.5\n")
    else:
        text += "grid:\n  amplitude: [8.0]\n  frequency: [25.0]\n"
    message = refuse_file(tmp_path, "dup.yaml", text)
    assert "duplicate" in message.lower()


CHILD = textwrap.dedent("""
    import resource, signal, sys, time
    from vibrosweep.cli import main        # imports first: the limits measure the config only
    budget, memory = float(sys.argv[1]), int(sys.argv[2])
    resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
    signal.setitimer(signal.ITIMER_REAL, budget)   # SIGALRM: the default action kills
    print("start", flush=True)
    start = time.perf_counter()
    try:
        main(sys.argv[3:], prog_name="vibrosweep")
    finally:
        print(f"elapsed {time.perf_counter() - start:.3f}", flush=True)
""")
#: Address space the config handling may add to the imported CLI (~0.5 GB of virtual memory).
MEMORY_LIMIT = 2 * 1024 ** 3


def run_limited(tmp_path: Path, config: Path, budget: float):
    """The CLI on ``config`` in a child process with ``budget`` seconds and MEMORY_LIMIT bytes
    of address space from the moment the imports are done."""
    output = tmp_path / "out.h5"
    proc = subprocess.run([sys.executable, "-c", CHILD, str(budget), str(MEMORY_LIMIT),
                           "run", str(config), "-o", str(output), "-j", "1"],
                          capture_output=True, text=True, timeout=budget + 300)
    return proc, output


def assert_refused_in_time(proc, output, budget):
    assert proc.returncode != -14, f"still busy after {budget} s (killed by SIGALRM)"
    assert "MemoryError" not in proc.stderr, "ran out of the address-space limit"
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: "), proc.stderr
    assert not output.exists()


def alias_bomb(levels: int = 9, indent: str = "  ") -> str:
    """Billion laughs: each level 9 aliases of the previous one; 9^9 strings when expanded."""
    lines = [f'{indent}l0: &l0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    lines += [f"{indent}l{n}: &l{n} [" + ", ".join([f"*l{n - 1}"] * 9) + "]"
              for n in range(1, levels)]
    return "\n".join(lines) + "\n"


def test_a_small_alias_bomb_placed_after_the_error_is_refused_quickly(tmp_path):
    """A bomb the first error does not reach (the unknown section 'a' comes first): the YAML
    loader itself shares aliased nodes, so loading is cheap."""
    config = tmp_path / "bomb.yaml"
    config.write_text("a: 1\nbomb:\n" + alias_bomb(9))
    proc, output = run_limited(tmp_path, config, budget=5.0)
    assert_refused_in_time(proc, output, 5.0)


@pytest.mark.parametrize("where", ["unknown section", "grid axis"])
def test_an_alias_bomb_is_refused_quickly_and_in_little_memory(tmp_path, where):
    if where == "unknown section":
        text = "bomb:\n" + alias_bomb(9)
    else:  # a config valid up to its amplitude axis, whose first value is the bomb
        levels = alias_bomb(9, indent="").splitlines()
        bomb = "[" + ", ".join(line.split(": ", 1)[1] for line in levels) + "]"
        text = (yaml.safe_dump({k: v for k, v in BASE.items() if k != "grid"})
                + f"grid:\n  frequency: [1.0]\n  amplitude: [{bomb}]\n")
    config = tmp_path / "bomb.yaml"
    config.write_text(text)
    assert len(text) < 2000  # a small file
    proc, output = run_limited(tmp_path, config, budget=5.0)
    assert_refused_in_time(proc, output, 5.0)


@pytest.mark.parametrize("name,text", [
    ("deep.yaml", "grid: " + "[" * 100_000 + "]" * 100_000 + "\n"),
    ("deep_map.yaml", "grid: " + "{a: " * 50_000 + "1" + "}" * 50_000 + "\n"),
    ("deep.toml", "x = " + "[" * 100_000 + "]" * 100_000 + "\n"),
])
def test_a_deeply_nested_config_is_refused_quickly(tmp_path, name, text):
    config = tmp_path / name
    config.write_text(text)
    proc, output = run_limited(tmp_path, config, budget=10.0)
    assert_refused_in_time(proc, output, 10.0)
    assert "nest" in proc.stderr  # "nested too deeply" / "exceeded maximum nesting depth"


def test_a_huge_yaml_config_is_refused_quickly(tmp_path):
    amplitudes = ", ".join(f"{i * 1e-3:.6f}" for i in range(400_000))
    config = tmp_path / "huge.yaml"
    config.write_text(yaml.safe_dump({k: v for k, v in BASE.items() if k != "grid"})
                      + f"grid:\n  frequency: [1.0, 2.0, 3.0]\n  amplitude: [{amplitudes}]\n")
    assert config.stat().st_size > 3e6
    # pure-Python yaml.safe_load took 13.5 s of CPU here (found by this suite); the C parser
    # of d59375d 3.4 s; the budget leaves room for a loaded machine
    proc, output = run_limited(tmp_path, config, budget=20.0)
    assert_refused_in_time(proc, output, 20.0)


# ---------------------------------------------------- values the physics or the tool forbids
FORBIDDEN = {
    "k nan": ("parameters.k", "nan"), "k inf": ("parameters.k", "inf"),
    "k negative": ("parameters.k", "-0.1"), "k zero": ("parameters.k", "0.0"),
    "zeta -inf": ("parameters.zeta", "-inf"), "zeta negative": ("parameters.zeta", "-0.01"),
    "v0 zero": ("parameters.v0", "0.0"), "v0 nan": ("parameters.v0", "nan"),
    "alpha zero": ("parameters.alpha", "0.0"), "alpha above 1": ("parameters.alpha", "1.5"),
    "preload at pull-off": ("parameters.preload", "1.5"),
    "preload -inf": ("parameters.preload", "-inf"),
    "rate positive": ("parameters.rate", "1.0"), "rate zero": ("parameters.rate", "0.0"),
    "rate nan": ("parameters.rate", "nan"), "huge integer": ("parameters.k", "1" + "0" * 400),
    "onset negative": ("protocol.vibration_on", "-1.0"),
    "unloading before onset": ("protocol.unloading_start", "-1.0"),
    "t_end inf": ("protocol.t_end", "inf"), "t_end before unloading": ("protocol.t_end", "1.0"),
    "amplitude negative": ("grid.amplitude", "[0.0, -4.0]"),
    "amplitude nan": ("grid.amplitude", "[nan]"),
    "frequency zero": ("grid.frequency", "[0.0]"), "frequency inf": ("grid.frequency", "[inf]"),
    "frequency log from 0": ("grid.frequency", '{start = 0.0, stop = 10.0, num = 5, '
                             'spacing = "log"}'),
    "duplicate grid value": ("grid.frequency", "[16.62, 16.62]"),
    "rtol negative": ("solver.rtol", "-1e-6"), "rtol nan": ("solver.rtol", "nan"),
    "wall limit zero": ("solver.max_wall_seconds", "0.0"),
    "wall limit inf": ("solver.max_wall_seconds", "inf"),
    "max_steps zero": ("solver.max_steps", "0"), "max_steps fraction": ("solver.max_steps", "1.5"),
    "raw stride zero": ("output.raw_stride", "0"),
    "jobs zero": ("execution.jobs", "0"), "jobs negative": ("execution.jobs", "-2"),
}


@pytest.mark.parametrize("case", list(FORBIDDEN))
def test_a_forbidden_value_is_refused_naming_its_key(tmp_path, case):
    key, text = FORBIDDEN[case]
    message = refuse_file(tmp_path, "bad.toml", toml_text({key: text}))
    assert key.split(".")[-1] in message


@pytest.mark.parametrize("value", [".nan", ".inf", "-.inf", ".NaN"])
def test_yaml_nan_and_inf_are_refused(tmp_path, value):
    text = yaml.safe_dump(BASE).replace("k: 0.0774", f"k: {value}")
    assert "parameters.k" in refuse_file(tmp_path, "bad.yaml", text)


PHYSICAL = """\
[parameters]
units = "physical"
preset = "reference_rig"
{extra}
[protocol]
vibration_on_s = 0.0
unloading_start_s = 1.0

[grid]
amplitude_um = [20.0]
frequency_Hz = [200.0]
"""


@pytest.mark.parametrize("extra", ["radius_mm = -51.5", "modulus_MPa = nan",
                                   "stiffness_N_per_m = inf", "preload_mN = 1000.0",
                                   "damping_ratio = -0.1"])
def test_forbidden_physical_values_are_refused(tmp_path, extra):
    message = refuse_file(tmp_path, "rig.toml", PHYSICAL.format(extra=extra))
    assert extra.split(" = ")[0] in message


@pytest.mark.parametrize("grid", [
    'amplitude = { start = 0.0, stop = 10.0, num = 10000 }\n'
    'frequency = { start = 1.0, stop = 10.0, num = 10000 }',
    'amplitude = { start = 0.0, stop = 10.0, num = 100000000 }\nfrequency = [1.0]',
    'amplitude = { start = 0.0, stop = 10.0, num = 1000000000000 }\nfrequency = [1.0]',
], ids=["1e4 x 1e4", "1e8 x 1", "1e12 x 1"])
def test_a_grid_of_10_to_the_8_points_is_refused_at_once(tmp_path, grid):
    text = toml_text({"grid.amplitude": None, "grid.frequency": None}).replace(
        "[grid]\n", "[grid]\n" + grid + "\n")
    message = refuse_file(tmp_path, "big.toml", text)
    assert "1000000" in message


# ----------------------------------------------- finite but absurd values: a status, not a crash
ABSURD = {
    "k = 1e-310": {"parameters.k": "1e-310"},
    "v0 = 1e300": {"parameters.v0": "1e300"},
    "preload = -1e300": {"parameters.preload": "-1e300"},
    # found by this suite: grid values beyond parameters.MAX_AMPLITUDE / MAX_FREQUENCY are now
    # refused when the config is loaded
    "amplitude = 1e300": {"grid.amplitude": "[1e300]"},
    "frequency = 1e-300": {"grid.frequency": "[1e-300]"},
    # found by this suite: ZeroDivisionError in kernel.advance, now refused at load time
    "frequency = 1e300": {"grid.frequency": "[1e300]"},
    # found by this suite: a 4 TiB allocation up front (now capped at 10^7 rows)
    "raw_max_samples = 1e11": {"output.histories": '"raw"',
                               "output.raw_max_samples": "100000000000"},
    # found by this suite: OverflowError in multiprocessing (now capped to the work)
    "jobs = 1e21": {"execution.jobs": "1" + "0" * 21},
}


@pytest.mark.parametrize("changes", list(ABSURD.values()), ids=list(ABSURD))
def test_finite_but_absurd_values_are_refused_or_end_with_a_documented_status(tmp_path,
                                                                             changes):
    """Values no rig has but the validation lets through: the run is refused (exit 2, one
    line) or every point ends with a documented status (exit 0 or 1, the file complete),
    never with a traceback."""
    config = tmp_path / "absurd.toml"
    config.write_text(toml_text({"solver.max_wall_seconds": "3.0", **changes}))
    output = tmp_path / "out.h5"
    runner = CliRunner()
    jobs = [] if "execution.jobs" in changes else ["-j", "1"]
    result = runner.invoke(main, ["run", str(config), "-o", str(output), "-q", *jobs])
    assert result.exception is None or isinstance(result.exception, SystemExit), (
        f"{type(result.exception).__name__}: {result.exception}")
    assert "Traceback" not in result.output
    if result.exit_code == 2:
        assert_refused(result, output)
        return
    assert result.exit_code in (0, 1), result.output
    import h5py
    with h5py.File(output, "r") as f:
        assert (f["status"][()] != 0).all()


# --------------------------------------------------------------------------------- outputs
@pytest.fixture
def config(tmp_path):
    path = tmp_path / "ok.toml"
    path.write_text(toml_text())
    return path


def test_an_output_in_a_read_only_folder_is_refused(tmp_path, config):
    folder = tmp_path / "locked"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        probe = folder / "probe"
        try:
            probe.write_text("x")
        except PermissionError:
            pass
        else:
            probe.unlink()
            pytest.skip("this user (root?) can write into a folder with mode 555")
        result = invoke("run", config, "-o", folder / "out.h5", "-j", "1")
        assert_refused(result, folder / "out.h5")
        assert "not writable" in result.stderr
    finally:
        folder.chmod(0o755)


def test_an_output_that_is_a_folder_is_refused(tmp_path, config):
    folder = tmp_path / "out.h5"
    folder.mkdir()
    result = invoke("run", config, "-o", folder, "-j", "1")
    assert result.exit_code == 2
    assert "Traceback" not in result.output and "is a directory" in result.stderr
    assert list(folder.iterdir()) == []


@pytest.mark.parametrize("content", [b"my notes, not a result\n",
                                     b"\x89HDF\r\n\x1a\n" + b"\0" * 64],
                         ids=["text", "fake HDF5 signature"])
def test_an_existing_file_that_is_not_a_result_is_left_untouched(tmp_path, config, content):
    output = tmp_path / "precious.h5"
    output.write_bytes(content)
    result = invoke("run", config, "-o", output, "-j", "1")
    assert result.exit_code == 2, result.output
    [line] = result.stderr.splitlines()
    assert line.startswith(f"Error: {output}:") and "--overwrite" in line
    assert output.read_bytes() == content


def test_the_config_file_itself_as_output_is_refused_and_kept(tmp_path, config):
    before = config.read_bytes()
    result = invoke("run", config, "-o", config, "-j", "1")
    assert result.exit_code == 2, result.output
    assert len(result.stderr.splitlines()) == 1
    assert config.read_bytes() == before


def test_an_hdf5_file_of_another_program_is_refused_unless_overwrite(tmp_path, config):
    import h5py
    output = tmp_path / "other.h5"
    with h5py.File(output, "w") as f:
        f["data"] = [1, 2, 3]
    before = output.read_bytes()
    result = invoke("run", config, "-o", output, "-j", "1")
    assert result.exit_code == 2
    [line] = result.stderr.splitlines()
    assert "not a vibrosweep result file" in line and "--overwrite" in line
    assert output.read_bytes() == before
    assert invoke("run", config, "-o", output, "-j", "1", "-q", "--overwrite").exit_code == 0
    with h5py.File(output, "r") as f:
        assert "fingerprint" in f.attrs and "data" not in f


def test_a_result_of_a_config_that_differs_in_one_tolerance_is_refused(tmp_path, config):
    """The fingerprint covers everything that changes results (here solver.rtol by --set) but
    not where the runs go (execution.jobs): the first is refused, the second resumes."""
    output = tmp_path / "out.h5"
    assert invoke("run", config, "-o", output, "-j", "1", "-q").exit_code == 0
    before = output.read_bytes()
    result = invoke("run", config, "-o", output, "-j", "1", "--set", "solver.rtol=1e-8")
    assert result.exit_code == 2
    [line] = result.stderr.splitlines()
    assert "different config" in line
    assert output.read_bytes() == before
    again = invoke("run", config, "-o", output, "-j", "1", "--set", "execution.jobs=3")
    assert again.exit_code == 0, again.output
    assert "2 already done, 0 to compute" in again.stderr


# ------------------------------------------------------------- -j far beyond the work to do
def _loky_children(pid: int) -> set[int]:
    found = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            children = (task / "children").read_text().split()
        except OSError:
            continue
        for child in map(int, children):
            try:
                cmdline = Path(f"/proc/{child}/cmdline").read_bytes()
            except OSError:
                continue
            if b"LokyProcess" in cmdline or b"popen_loky" in cmdline:
                found.add(child)
    return found


VIBROSWEEP = Path(sys.executable).with_name("vibrosweep")


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="needs /proc")
def test_many_more_jobs_than_points_start_no_more_workers_than_points(tmp_path, config):
    output = tmp_path / "out.h5"
    proc = subprocess.Popen([str(VIBROSWEEP), "run", str(config), "-o", str(output), "-j", "8",
                             "-q"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    seen: set[int] = set()
    try:
        while proc.poll() is None:
            seen |= _loky_children(proc.pid)
            time.sleep(0.05)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate()
    assert proc.returncode == 0
    assert len(seen) <= 2, f"{len(seen)} workers for 2 grid points"
