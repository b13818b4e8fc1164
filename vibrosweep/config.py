"""Run configuration: load a TOML or YAML file, validate it, resolve it to dimensionless form.

Pure loading and validation, no printing. Every problem raises :class:`ConfigError` with one
line ``<file>: <section.key> = <value>: <what is allowed>``. One schema serves ``.toml``
(:mod:`tomllib`) and ``.yaml``/``.yml`` (a safe loader that refuses duplicate keys), both read
by :func:`vibrosweep.documents.read_document`::

    [parameters]                  # required
    units = "dimensionless"       # required: "dimensionless" | "physical"
    k = 0.0774                    # dimensionless: k, zeta, v0, alpha, preload, rate (all required)
    [protocol]                    # required
    vibration_on = 50.0           # t̃_on
    unloading_start = 100.0       # t̃_u
    # t_end = 5000.0              # optional (default: parameters.default_end_time)
    [grid]                        # required; order is kept, values must be unique
    amplitude = { start = 0.0, stop = 10.0, num = 11 }   # X̃_b >= 0
    frequency = [1.0, 2.0, 5.0]                          # f̃ > 0
    [solver]                      # optional: method, rtol, atol, max_wall_seconds, max_steps
    [output]                      # optional: histories, raw_stride, raw_max_samples

A grid axis is a number, a non-empty list of numbers, or ``{start, stop, num, spacing}`` with
``spacing = "linear"`` (default) or ``"log"``; the grid has at most :data:`MAX_GRID_POINTS`.

A physical config (``units = "physical"``) names the units in its keys: ``preset`` (optional,
a key of :data:`vibrosweep.parameters.PRESETS`; given keys override it), ``radius_mm``,
``natural_frequency_rad_per_s``, ``damping_ratio``, ``stiffness_N_per_m``, ``modulus_MPa``,
``work_of_adhesion_mJ_per_m2``, ``v0_um_per_s``, ``alpha``, ``preload_mN``, ``rate_um_per_s``;
``protocol.vibration_on_s``, ``unloading_start_s``, ``t_end_s``; ``grid.amplitude_um``,
``grid.frequency_Hz``. It is converted once (MODEL.md §2): t̃ = ω_n t, X̃_b = X_b/δ_r,
f̃ = 2π f/ω_n.

Overrides (``--set section.key=value``, deeper for grid tables: ``grid.amplitude.num=5``) are
applied to the raw data before validation; the value is read as a TOML value, else as text.
"""
from __future__ import annotations

import copy
import dataclasses
import difflib
import hashlib
import json
import math
import re
import reprlib
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from decimal import Decimal

import numpy as np

from .documents import SUFFIXES  # noqa: F401  (the config file types, kept importable here)
from .documents import DocumentError, read_document
from .solvers.result import HistoryOptions as OutputOptions
from .solvers.result import SolverOptions
from .models import ModelOptions, StudyOptions
from .sweep import ExecutionOptions
from .parameters import (JKR_PULL_OFF, MAX_AMPLITUDE, MAX_FREQUENCY, MIN_FREQUENCY, PRESETS,
                         DimensionlessParameters, Protocol, RigParameters, Scales,
                         reference_scales, to_dimensionless)

UNITS = ("dimensionless", "physical")  #: parameters.units choices
SPACINGS = ("linear", "log")           #: grid axis table spacing choices
MAX_GRID_POINTS = 1_000_000            #: largest len(amplitudes) * len(frequencies)

_SECTIONS = ("parameters", "protocol", "grid", "model", "study", "solver", "output",
             "execution")
#: Sections that do not change results: left out of the fingerprint (a sweep may resume
#: on another backend).
_EXECUTION_SECTIONS = ("execution",)
_REQUIRED_SECTIONS = ("parameters", "protocol", "grid")
_DIMENSIONLESS_PARAMETERS = ("k", "zeta", "v0", "alpha", "preload", "rate")
#: physical file key -> (RigParameters field, power of ten from the key's unit to SI)
_PHYSICAL_PARAMETERS = {
    "radius_mm": ("radius", -3), "natural_frequency_rad_per_s": ("natural_frequency", 0),
    "damping_ratio": ("damping_ratio", 0), "stiffness_N_per_m": ("stiffness", 0),
    "modulus_MPa": ("modulus", 6), "work_of_adhesion_mJ_per_m2": ("work_of_adhesion", -3),
    "v0_um_per_s": ("v0", -6), "alpha": ("alpha", 0), "preload_mN": ("preload", -3),
    "rate_um_per_s": ("rate", -6),
}
_PROTOCOL_KEYS = {"dimensionless": ("vibration_on", "unloading_start", "t_end"),
                  "physical": ("vibration_on_s", "unloading_start_s", "t_end_s")}
_GRID_KEYS = {"dimensionless": ("amplitude", "frequency"),
              "physical": ("amplitude_um", "frequency_Hz")}
#: dimensionless key -> (the physical key to use instead, its unit), for mix-up hints
_COUNTERPARTS = {
    "k": ("stiffness_N_per_m", "N/m"), "zeta": ("damping_ratio", "-"),
    "v0": ("v0_um_per_s", "µm/s"), "preload": ("preload_mN", "mN"),
    "rate": ("rate_um_per_s", "µm/s"), "vibration_on": ("vibration_on_s", "s"),
    "unloading_start": ("unloading_start_s", "s"), "t_end": ("t_end_s", "s"),
    "amplitude": ("amplitude_um", "µm"), "frequency": ("frequency_Hz", "Hz"),
}
_MISSING = object()


class ConfigError(ValueError):
    """One-line, actionable message: '<file>: <section.key> = <value!r>: <what is wrong / allowed>'."""

    def __init__(self, message: str):
        super().__init__(" ".join(str(message).splitlines()))


@dataclass(frozen=True)
class RunConfig:
    """A validated run: everything the solver needs, in dimensionless form.

    ``amplitudes`` are X̃_b and ``frequencies`` f̃ (for physical configs converted from
    ``amplitudes_physical`` [µm] and ``frequencies_physical`` [Hz] as given); ``protocol`` is in
    t̃. ``rig`` [SI] and ``scales`` are set for physical configs only. ``resolved`` is the full
    config in file key names, defaults filled in and overrides applied; it loads back to an
    equal RunConfig with :func:`config_from_dict`.
    """

    source: str
    units: str
    params: DimensionlessParameters
    protocol: Protocol
    amplitudes: tuple[float, ...]
    frequencies: tuple[float, ...]
    solver: SolverOptions
    output: OutputOptions
    execution: ExecutionOptions = field(default_factory=ExecutionOptions)
    model: ModelOptions = field(default_factory=ModelOptions)
    study: StudyOptions = field(default_factory=StudyOptions)
    rig: RigParameters | None = None
    scales: Scales | None = None
    amplitudes_physical: tuple[float, ...] | None = None
    frequencies_physical: tuple[float, ...] | None = None
    resolved: dict = field(default_factory=dict, compare=False)


#: Bounded repr for messages: an alias bomb must not be expanded to print it.
_SHORT_REPR = reprlib.Repr()  # keyword arguments need Python 3.12
for _name, _limit in (("maxlevel", 2), ("maxtuple", 4), ("maxlist", 4), ("maxdict", 4),
                      ("maxset", 4), ("maxstring", 60), ("maxother", 60), ("maxlong", 40)):
    setattr(_SHORT_REPR, _name, _limit)


def _show(value) -> str:
    text = _SHORT_REPR.repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _join(where: str, name) -> str:
    return f"{where}.{name}" if where else str(name)


def _shift(value: float, exponent: int) -> float:
    """value · 10**exponent, rounded once from the shortest decimal of value: 51.5 mm gives
    exactly the float 0.0515 m, and back."""
    return float(Decimal(repr(float(value))).scaleb(exponent))


class _Reader:
    """Type checks that know the file name and the overridden keys, for the error messages."""

    def __init__(self, source: str, overridden: Sequence[str] = ()):
        self.source, self.overridden = source, tuple(overridden)

    def error(self, key: str, what: str, value=_MISSING, sep: str = ": ") -> ConfigError:
        where = key if value is _MISSING else f"{key} = {_show(value)}"
        by_set = any(key == k or key.startswith((k + ".", k + "[")) for k in self.overridden)
        return ConfigError(f"{self.source}: {where}{sep}{what}" + (" (from --set)" * by_set))

    def wrap(self, exc: ValueError, section: str, values: dict, keys: dict | None = None):
        """ConfigError from a dataclass's ``name = value: must be ...``, naming the file key
        (``keys`` maps field names to file keys) and the value as given (``values`` by key)."""
        keys = keys or {}
        name, _, rest = str(exc).partition(" = ")
        what = rest.partition(": ")[2]
        key = keys.get(name, name)
        if not what or key not in values:
            return ConfigError(f"{self.source}: {section}: {exc}")
        for field_name, file_key in keys.items():
            what = re.sub(rf"\b{field_name}\b", file_key, what)
        return self.error(f"{section}.{key}", what, values[key])

    def table(self, key: str, value) -> dict:
        if value is None:  # an empty YAML section
            return {}
        if not isinstance(value, dict):
            raise self.error(key, f"must be a table of keys, not {type(value).__name__}", value)
        return value

    def keys(self, where: str, table: dict, allowed: Sequence[str], required: Sequence[str] = (),
             other: Sequence[str] = (), kind: str = "key", missing: str = "") -> None:
        """Reject unknown keys (with a suggestion; ``other`` are the section's keys in the other
        unit system) and report missing required ones (``missing``: what else to do)."""
        for name, value in table.items():
            if name in allowed:
                continue
            hint = _mixup_hint(name) if name in other else None
            if hint is None:
                close = difflib.get_close_matches(str(name), allowed, n=1)
                hint = (f"unknown {kind}; did you mean {close[0]!r}?" if close else
                        f"unknown {kind}; allowed: {', '.join(allowed)}")
            raise self.error(_join(where, name), hint, value)
        for name in required:
            if name not in table:
                raise self.error(_join(where, name), f"missing required {kind}{missing}")

    def number(self, key: str, value) -> float:
        """A finite int or float (not bool), as float."""
        if isinstance(value, str):
            raise self.error(key, _string_hint(value), value, sep=" ")
        if value is None:
            raise self.error(key, "is empty: must be a number")
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(key, f"must be a number, not {type(value).__name__}", value)
        try:
            number = float(value)
        except OverflowError:
            number = math.inf
        if not math.isfinite(number):
            raise self.error(key, "must be finite", value)
        return number

    def integer(self, key: str, value) -> int:
        """An int, or a whole float (1e6 in TOML); not bool."""
        number = self.number(key, value)
        if not number.is_integer():
            raise self.error(key, "must be an integer", value)
        return value if isinstance(value, int) else int(number)

    def choice(self, key: str, value, allowed: Sequence[str]) -> str:
        if not isinstance(value, str) or value not in allowed:
            close = difflib.get_close_matches(value, allowed, n=1) if isinstance(value, str) else []
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise self.error(key, "must be one of " + ", ".join(map(repr, allowed)) + hint, value)
        return value


def _string_hint(text: str) -> str:
    """Message for a string found where a number belongs (follows ``key = 'text'``)."""
    match = re.fullmatch(r"\s*([-+]?[\d.]+)[eE]([-+]?)(\d+)\s*", text)
    if match and re.fullmatch(r"[-+]?(\d+\.?\d*|\.\d+)", match[1]):
        # YAML 1.1 floats need a dot and a signed exponent: 1e-3 and 1.0e3 are strings
        mantissa = match[1] if "." in match[1] else match[1] + ".0"
        return (f"is a string (YAML 1.1 reads {text.strip()} as text): "
                f"write {mantissa}e{match[2] or '+'}{match[3]}")
    try:
        number = float(text)
    except ValueError:
        return "is a string: must be a number"
    if not math.isfinite(number):
        return "is a string: must be a finite number"
    return "is a string: write the number without quotes"


def _mixup_hint(name: str) -> str:
    """What to write instead of a key that belongs to the other unit system."""
    if name in _COUNTERPARTS:
        physical, unit = _COUNTERPARTS[name]
        return f"{name} is dimensionless; in a physical config use {physical} [{unit}]"
    for dimensionless, (physical, _) in _COUNTERPARTS.items():
        if physical == name:
            return f"{name} is physical; in a dimensionless config use {dimensionless}"
    return (f"{name} is a physical key: set parameters.units = 'physical', or give the "
            f"dimensionless {', '.join(_DIMENSIONLESS_PARAMETERS)}")


def _other(units: str) -> str:
    return "physical" if units == "dimensionless" else "dimensionless"


def _parameters(r: _Reader, table: dict):
    """(units, params, rig, scales, resolved section) from the ``parameters`` table."""
    if "units" not in table:
        raise r.error("parameters.units", "missing required key: 'dimensionless' or 'physical'")
    units = r.choice("parameters.units", table["units"], UNITS)
    if units == "dimensionless":
        r.keys("parameters", table, ("units", *_DIMENSIONLESS_PARAMETERS),
               _DIMENSIONLESS_PARAMETERS, other=("preset", *_PHYSICAL_PARAMETERS))
        values = {k: r.number(f"parameters.{k}", table[k]) for k in _DIMENSIONLESS_PARAMETERS}
        try:
            params = DimensionlessParameters(**values)
        except ValueError as exc:
            raise r.wrap(exc, "parameters", values) from None
        return units, params, None, None, {"units": units, **values}

    preset = None
    r.keys("parameters", table, ("units", "preset", *_PHYSICAL_PARAMETERS),
           () if "preset" in table else _PHYSICAL_PARAMETERS, other=_DIMENSIONLESS_PARAMETERS,
           missing=f" (or start from a preset: {', '.join(map(repr, PRESETS))})")
    if "preset" in table:
        preset = PRESETS[r.choice("parameters.preset", table["preset"], tuple(PRESETS))]
    given, si = {}, {}
    for key, (name, exponent) in _PHYSICAL_PARAMETERS.items():
        if key in table:
            given[key] = r.number(f"parameters.{key}", table[key])
            si[name] = _shift(given[key], exponent)
        else:
            si[name] = getattr(preset, name)
            given[key] = _shift(si[name], -exponent)
    names = {name: key for key, (name, _) in _PHYSICAL_PARAMETERS.items()}
    try:
        rig = RigParameters(**si)
    except ValueError as exc:
        raise r.wrap(exc, "parameters", given, names) from None
    force = reference_scales(rig).force
    if not rig.preload / force < JKR_PULL_OFF:
        raise r.error("parameters.preload_mN", f"must be < {JKR_PULL_OFF * force * 1e3:.6g} mN "
                      "(the JKR pull-off 1.5 π R Δγ0 of this rig; negative is compressive)",
                      given["preload_mN"])
    try:
        params, scales = to_dimensionless(rig)
    except ValueError as exc:
        raise ConfigError(f"{r.source}: parameters: derived dimensionless {exc}") from None
    return units, params, rig, scales, {"units": units, **given}


def _protocol(r: _Reader, table: dict, units: str, rig: RigParameters | None):
    """(Protocol in t̃, resolved section). Physical times are checked in seconds first."""
    keys, other = _PROTOCOL_KEYS[units], _PROTOCOL_KEYS[_other(units)]
    r.keys("protocol", table, keys, keys[:2], other)
    given = {k: (None if table.get(k) is None else r.number(f"protocol.{k}", table[k]))
             for k in keys}
    names = dict(zip(_PROTOCOL_KEYS["dimensionless"], keys))
    try:
        protocol = Protocol(*given.values())
        if rig is not None:
            scaled = [None if t is None else t * rig.natural_frequency for t in given.values()]
            protocol = Protocol(*scaled)
    except ValueError as exc:
        raise r.wrap(exc, "protocol", given, names) from None
    return protocol, given


def _axis(r: _Reader, key: str, value, positive: bool) -> list[float]:
    """Grid axis values as given: a number, a non-empty list, or {start, stop, num, spacing}."""
    bound = "must be > 0" if positive else "must be >= 0"

    def checked(k, v):
        number = r.number(k, v)
        if not (number > 0 if positive else number >= 0):
            raise r.error(k, bound, v)
        return number

    if isinstance(value, dict):
        r.keys(key, value, ("start", "stop", "num", "spacing"), ("start", "stop", "num"))
        start, stop = checked(f"{key}.start", value["start"]), checked(f"{key}.stop", value["stop"])
        num = r.integer(f"{key}.num", value["num"])
        if not 1 <= num <= MAX_GRID_POINTS:
            raise r.error(f"{key}.num", f"must be an integer >= 1 and <= {MAX_GRID_POINTS}", num)
        spacing = r.choice(f"{key}.spacing", value.get("spacing", "linear"), SPACINGS)
        if spacing == "log":
            for end, v in (("start", start), ("stop", stop)):
                if v <= 0:
                    raise r.error(f"{key}.{end}", "must be > 0 for spacing = 'log'", value[end])
        with np.errstate(all="ignore"):
            values = (np.geomspace if spacing == "log" else np.linspace)(start, stop, num).tolist()
        if not all(map(math.isfinite, values)):
            raise r.error(key, "gives values that are not finite: narrow start..stop", value)
    elif isinstance(value, (list, tuple)):
        if not value:
            raise r.error(key, "must be a non-empty list of numbers, or {start, stop, num}", value)
        values = [checked(f"{key}[{i}]", v) for i, v in enumerate(value)]
    else:
        values = [checked(key, value)]
    seen = {}
    for i, v in enumerate(values):
        if v in seen:
            raise r.error(key, f"{v!r} appears twice (positions {seen[v]} and {i}): "
                          "grid values must be unique", value)
        seen[v] = i
    return values


def _grid(r: _Reader, table: dict, units: str):
    """(amplitudes, frequencies) as given, in the config's units."""
    amp_key, freq_key = _GRID_KEYS[units]
    r.keys("grid", table, (amp_key, freq_key), (amp_key, freq_key), _GRID_KEYS[_other(units)])
    amplitudes = _axis(r, f"grid.{amp_key}", table[amp_key], positive=False)
    frequencies = _axis(r, f"grid.{freq_key}", table[freq_key], positive=True)
    size = len(amplitudes) * len(frequencies)
    if size > MAX_GRID_POINTS:
        raise r.error("grid", f"{len(amplitudes)} values of grid.{amp_key} x {len(frequencies)} "
                      f"of grid.{freq_key} = {size} points: must be at most {MAX_GRID_POINTS}")
    return amplitudes, frequencies


def _options(r: _Reader, section: str, table: dict, cls):
    """SolverOptions or OutputOptions from a table; defaults from the dataclass."""
    fields = dataclasses.fields(cls)
    r.keys(section, table, [f.name for f in fields])
    values = {}
    for f in fields:
        key, value = f"{section}.{f.name}", table.get(f.name, f.default)
        if f.type == "int":
            values[f.name] = r.integer(key, value)
        elif f.type == "float":
            values[f.name] = r.number(key, value)
        else:
            values[f.name] = value
    try:
        options = cls(**values)
    except ValueError as exc:
        raise r.wrap(exc, section, values) from None
    return options, dataclasses.asdict(options)


def _parse_override_value(text: str):
    try:
        document = tomllib.loads(f"v = {text}")
    except (tomllib.TOMLDecodeError, RecursionError):
        return text.strip()
    return document["v"] if len(document) == 1 else text.strip()


def _apply_overrides(data: dict, overrides: Sequence[str]) -> list[str]:
    """Apply ``section.key[.sub]=value`` strings to data in place; return the dotted keys set."""
    done = []
    for item in (overrides,) if isinstance(overrides, str) else overrides:
        path, equals, text = str(item).partition("=")
        parts = [p.strip() for p in path.split(".")]
        if not equals or len(parts) < 2 or not all(parts):
            raise ConfigError(f"--set {item!r}: expected section.key=value, e.g. solver.rtol=1e-8")
        node = data
        for depth, part in enumerate(parts[:-1]):
            if node.get(part) is None:
                node[part] = {}
            node = node[part]
            if not isinstance(node, dict):
                where = ".".join(parts[:depth + 1])
                raise ConfigError(f"--set {item}: {where} is a {type(node).__name__}, not a "
                                  f"table: set it whole, e.g. --set {where}=...")
        node[parts[-1]] = _parse_override_value(text)
        done.append(".".join(parts))
    return done


def config_from_dict(data: dict, source: str = "<dict>", overrides: Sequence[str] = ()) -> RunConfig:
    """Validate already-parsed config data (as from a TOML/YAML file) into a RunConfig.

    ``data`` is not modified. Raises ConfigError for every problem.
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: the top level must be a mapping of sections "
                          f"({', '.join(_REQUIRED_SECTIONS)}, ...), not {type(data).__name__}")
    try:
        data = copy.deepcopy(data)
        r = _Reader(source, _apply_overrides(data, overrides))
        r.keys("", data, _SECTIONS, _REQUIRED_SECTIONS, kind="section")
        sections = {name: r.table(name, data.get(name)) for name in _SECTIONS}
        units, params, rig, scales, resolved_parameters = _parameters(r, sections["parameters"])
        protocol, resolved_protocol = _protocol(r, sections["protocol"], units, rig)
        amplitudes, frequencies = _grid(r, sections["grid"], units)
        model, resolved_model = _options(r, "model", sections["model"], ModelOptions)
        resolved_model["kind"] = list(model.kind)
        study, resolved_study = _options(r, "study", sections["study"], StudyOptions)
        if study.kind == "preload" and model.kind != ("full",):
            raise r.error("model.kind", "the preload study runs the full model only: "
                          "leave model.kind out or set it to \"full\"", list(model.kind))
        solver, resolved_solver = _options(r, "solver", sections["solver"], SolverOptions)
        output, resolved_output = _options(r, "output", sections["output"], OutputOptions)
        execution, resolved_execution = _options(r, "execution", sections["execution"],
                                                 ExecutionOptions)
    except RecursionError:
        raise ConfigError(f"{source}: the data is nested too deeply") from None
    amp_key, freq_key = _GRID_KEYS[units]
    resolved = {"parameters": resolved_parameters, "protocol": resolved_protocol,
                "grid": {amp_key: amplitudes, freq_key: frequencies},
                "model": resolved_model, "study": resolved_study,
                "solver": resolved_solver, "output": resolved_output,
                "execution": resolved_execution}
    physical = {}
    if rig is not None:
        physical = dict(rig=rig, scales=scales, amplitudes_physical=tuple(amplitudes),
                        frequencies_physical=tuple(frequencies))
        amplitudes = [_shift(a, -6) / scales.indentation for a in amplitudes]  # µm -> m -> X̃_b
        frequencies = [2.0 * math.pi * f / rig.natural_frequency for f in frequencies]
        for key, values in ((amp_key, amplitudes), (freq_key, frequencies)):
            if not all(map(math.isfinite, values)):
                raise r.error(f"grid.{key}", "is too large: the dimensionless values overflow")
    for key, values, limit in ((amp_key, amplitudes, MAX_AMPLITUDE),
                               (freq_key, frequencies, MAX_FREQUENCY)):
        if max(values) > limit:
            raise r.error(f"grid.{key}", f"reaches {max(values):.6g} in dimensionless units: "
                          f"must be at most {limit:g}", max(values))
    if min(frequencies) < MIN_FREQUENCY:
        raise r.error(f"grid.{freq_key}", f"reaches {min(frequencies):.6g} in dimensionless "
                      f"units: must be at least {MIN_FREQUENCY:g}", min(frequencies))
    return RunConfig(source=source, units=units, params=params, protocol=protocol,
                     amplitudes=tuple(amplitudes), frequencies=tuple(frequencies), solver=solver,
                     output=output, execution=execution, model=model, study=study,
                     resolved=resolved, **physical)


def load_config(path, overrides: Sequence[str] = ()) -> RunConfig:
    """Load, override and validate a ``.toml``/``.yaml``/``.yml`` run config.

    ``overrides`` are ``section.key=value`` strings (the CLI's ``--set``). Raises only
    ConfigError, with a one-line message naming the file, the key, the value and the fix;
    a file that cannot be parsed gives the message of
    :class:`vibrosweep.documents.DocumentError` (suffix, encoding, syntax, duplicate YAML key).
    """
    source = str(path)
    try:
        data = read_document(path, source,
                             expected=f"sections {', '.join(_REQUIRED_SECTIONS)}")
    except DocumentError as exc:  # the reader's one line, as the type load_config documents
        raise ConfigError(str(exc)) from None
    return config_from_dict(data, source, overrides)


def resolved_json(cfg: RunConfig) -> str:
    """The fully resolved config as canonical JSON (sorted keys), e.g. for an HDF5 attribute."""
    return json.dumps(cfg.resolved, sort_keys=True)


def config_fingerprint(cfg: RunConfig) -> str:
    """SHA-256 hex digest of the resolved config without its execution section: equal for
    configs that give equal results."""
    relevant = {k: v for k, v in cfg.resolved.items() if k not in _EXECUTION_SECTIONS}
    # sections added later count only when they differ from their defaults, so that files of
    # a full-model pull-off map written before them resume
    for section, default in (("model", ModelOptions()), ("study", StudyOptions())):
        if getattr(cfg, section) == default:
            relevant.pop(section, None)
    return hashlib.sha256(json.dumps(relevant, sort_keys=True).encode("utf-8")).hexdigest()
