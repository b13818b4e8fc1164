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
    [calibration]                 # optional: speed_range = [low, high], the opening crack
                                  # speeds the rate law was fitted over (written by `fit`)
    [interface]                   # optional: law, critical_speed, max_toughening
    [detachment]                  # optional: criterion, max_mean_stress

A grid axis is a number, a non-empty list of numbers, or ``{start, stop, num, spacing}`` with
``spacing = "linear"`` (default) or ``"log"``; the grid has at most :data:`MAX_GRID_POINTS`.
``[grid] adaptive = {amplitude = [lo, hi], frequency = [lo, hi], points, loss}`` instead is a
list of ``points`` points that an active learner chooses as the run goes
(:mod:`vibrosweep.adaptive_grid`; ``RunConfig.adaptive``).

A physical config (``units = "physical"``) names the units in its keys: ``preset`` (optional,
a key of :data:`vibrosweep.parameters.PRESETS`; given keys override it), ``radius_mm``,
``natural_frequency_rad_per_s``, ``damping_ratio``, ``stiffness_N_per_m``, ``modulus_MPa``,
``work_of_adhesion_mJ_per_m2``, ``v0_um_per_s``, ``alpha``, ``preload_mN``, ``rate_um_per_s``;
``protocol.vibration_on_s``, ``unloading_start_s``, ``t_end_s``; ``grid.amplitude_um``,
``grid.frequency_Hz``; ``calibration.speed_range_um_per_s``; ``interface.critical_speed_um_per_s``,
``detachment.max_mean_stress_MPa``. It is converted once (docs/model.md §2): t̃ = ω_n t,
X̃_b = X_b/δ_r, f̃ = 2π f/ω_n.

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
from pathlib import Path

import numpy as np

from .documents import SUFFIXES  # noqa: F401  (the config file types, kept importable here)
from .documents import DocumentError, read_document
from .errors import VibrosweepError
from .grid import Combo, Grid, GridAxis
from .options import ExecutionOptions, ModelOptions, SolverOptions, StudyOptions
from .options import HistoryOptions as OutputOptions
from .parameters import (INTERFACE_LAWS, JKR_PULL_OFF, MAX_AMPLITUDE, MAX_FREQUENCY, MIN_FREQUENCY, PRESETS,
                         DimensionlessParameters, Protocol, RigParameters, Scales,
                         reference_scales, to_dimensionless)
from .physics import equilibrium_radius

UNITS = ("dimensionless", "physical")  #: parameters.units choices
SPACINGS = ("linear", "log")           #: grid axis table spacing choices
MAX_GRID_POINTS = 1_000_000            #: largest len(amplitudes) * len(frequencies)

_SECTIONS = ("parameters", "protocol", "grid", "model", "study", "solver", "output",
             "execution", "contact", "ensemble", "calibration", "interface", "detachment")
#: [ensemble] keys (physical configs; docs/ensembles.md) and the defaults of the optional ones
_ENSEMBLE_KEYS = ("from", "samples", "seed", "draw", "fingerprint")
ENSEMBLE_DEFAULTS = {"samples": 64, "seed": 0, "draw": "bootstrap"}
#: the largest [ensemble] samples
MAX_SAMPLES = 100_000
#: name of the ensemble's dimension (the first of the grid)
SAMPLE_DIM = "sample"
#: ``[calibration]`` key per units: the opening crack speeds the rate law was fitted over
_CALIBRATION_KEYS = {"dimensionless": "speed_range", "physical": "speed_range_um_per_s"}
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
#: ``[contact]``: the thickness of a bonded incompressible layer (absent: the half-space)
_CONTACT_KEYS = {"dimensionless": ("layer_thickness",), "physical": ("layer_thickness_mm",)}
_GRID_KEYS = {"dimensionless": ("amplitude", "frequency"),
              "physical": ("amplitude_um", "frequency_Hz")}
#: dimensionless key -> (the physical key to use instead, its unit), for mix-up hints
_COUNTERPARTS = {
    "k": ("stiffness_N_per_m", "N/m"), "zeta": ("damping_ratio", "-"),
    "v0": ("v0_um_per_s", "µm/s"), "preload": ("preload_mN", "mN"),
    "rate": ("rate_um_per_s", "µm/s"), "vibration_on": ("vibration_on_s", "s"),
    "unloading_start": ("unloading_start_s", "s"), "t_end": ("t_end_s", "s"),
    "amplitude": ("amplitude_um", "µm"), "frequency": ("frequency_Hz", "Hz"),
    "layer_thickness": ("layer_thickness_mm", "mm"),
    "speed_range": ("speed_range_um_per_s", "µm/s"),
    "critical_speed": ("critical_speed_um_per_s", "µm/s"),
    "max_mean_stress": ("max_mean_stress_MPa", "MPa"),
}
#: [interface] and [detachment] keys (docs/models.md): section -> units -> (choice key, its
#: default, {value key: (the law/criterion it belongs to, power of ten to SI or None)})
_LAW_SECTIONS = {
    "interface": {
        "dimensionless": ("law", "gent_schultz", {"critical_speed": ("truncated", None),
                                                  "max_toughening": ("bounded", None)}),
        "physical": ("law", "gent_schultz", {"critical_speed_um_per_s": ("truncated", -6),
                                             "max_toughening": ("bounded", None)}),
    },
    "detachment": {
        "dimensionless": ("criterion", "instability", {"max_mean_stress": ("strength", None)}),
        "physical": ("criterion", "instability", {"max_mean_stress_MPa": ("strength", 6)}),
    },
}
_CHOICES = {"law": INTERFACE_LAWS, "criterion": ("instability", "strength")}
_MISSING = object()


class ConfigError(VibrosweepError, ValueError):
    """One-line, actionable message: '<file>: <section.key> = <value!r>: <what is wrong / allowed>'."""

    def __init__(self, message: str):
        super().__init__(" ".join(str(message).splitlines()))


@dataclass(frozen=True)
class RunConfig:
    """A validated run: everything the solver needs, in dimensionless form.

    ``grid`` holds the axes (any number key of ``[parameters]``/``[protocol]`` besides the
    vibration's amplitude and frequency) and the resolved scene of every point
    (:class:`vibrosweep.grid.Grid`). ``params``, ``protocol``, ``rig`` and ``scales`` are those
    of the grid's first combination of axis values (the only one when no parameter is
    swept); ``rig`` [SI] and ``scales`` are set for physical configs only. ``resolved`` is the
    full config in file key names, defaults filled in and overrides applied; it loads back to
    an equal RunConfig with :func:`config_from_dict`.
    """

    source: str
    units: str
    params: DimensionlessParameters
    protocol: Protocol
    grid: Grid = field(compare=False)
    solver: SolverOptions = field(default_factory=SolverOptions)
    output: OutputOptions = field(default_factory=OutputOptions)
    execution: ExecutionOptions = field(default_factory=ExecutionOptions)
    model: ModelOptions = field(default_factory=ModelOptions)
    study: StudyOptions = field(default_factory=StudyOptions)
    rig: RigParameters | None = None
    scales: Scales | None = None
    resolved: dict = field(default_factory=dict, compare=False)
    base_dir: str = field(default=".", compare=False)
    #: the resolved [ensemble] section (vibrosweep.ensemble.EnsembleRun), or None
    ensemble: object = field(default=None, compare=False, repr=False)
    #: the ``[grid] adaptive`` table (:class:`vibrosweep.adaptive_grid.AdaptiveGrid`), or None
    adaptive: object = None
    #: SHA-256 of the resolved config as canonical JSON: what equality and hashing compare
    canonical: str = field(default="", repr=False)

    @property
    def physical(self) -> bool:
        return self.units == "physical"

    # the amplitude x frequency view of the grid, at its first combination of the other axes
    @property
    def amplitudes(self) -> tuple[float, ...]:
        """X̃_b of the amplitude axis (at the first combination of the other axes)."""
        g = self.grid
        return tuple(float(x) for x in (g.amplitude[0] if g.kind == "product" else g.amplitude))

    @property
    def frequencies(self) -> tuple[float, ...]:
        """f̃ of the frequency axis (at the first combination of the other axes)."""
        g = self.grid
        return tuple(float(x) for x in (g.frequency[0] if g.kind == "product" else g.frequency))

    @property
    def amplitudes_physical(self) -> tuple[float, ...] | None:
        """The amplitude axis as given [µm] (physical configs)."""
        return tuple(self.grid.axis("amplitude").values.tolist()) if self.physical else None

    @property
    def frequencies_physical(self) -> tuple[float, ...] | None:
        """The frequency axis as given [Hz] (physical configs)."""
        return tuple(self.grid.axis("frequency").values.tolist()) if self.physical else None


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


def _parameters(r: _Reader, table: dict, layer: tuple[str, float] | None = None):
    """(units, params, rig, scales, resolved section) from the ``parameters`` table.

    ``layer`` is the ``[contact]`` key and its value (:func:`_contact`), or None."""
    units, params, rig, scales, resolved = _parameters_alone(r, table)
    if layer is not None:
        key, thickness = layer
        ratio = scales.radius / (thickness * 1e-3) if scales is not None else 1.0 / thickness
        try:
            params = dataclasses.replace(params, inverse_layer_thickness=ratio)
            equilibrium_radius(params.preload, ratio)
        except ValueError as exc:
            raise r.error(f"contact.{key}", f"the preload has no rest state on this layer "
                          f"({exc}): use a thicker layer or a larger compressive preload",
                          thickness) from None
    return units, params, rig, scales, resolved


def _contact(r: _Reader, table: dict, units: str) -> tuple[str, float] | None:
    """The ``[contact]`` key and its thickness (mm or a_r), or None when it is absent."""
    keys = _CONTACT_KEYS[units]
    r.keys("contact", table, keys, (), _CONTACT_KEYS[_other(units)])
    if not table:
        return None
    key = keys[0]
    value = r.number(f"contact.{key}", table[key])
    if not value > 0:
        raise r.error(f"contact.{key}", "must be a number > 0 (the layer's thickness"
                      + (" in mm" if units == "physical" else " in units of a_r")
                      + "; leave [contact] out for a half-space)", table[key])
    return key, value


def _parameters_alone(r: _Reader, table: dict):
    """:func:`_parameters` without a layer."""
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


def _law_section(r: _Reader, section: str, table: dict, units: str) -> tuple[str, dict]:
    """(the law or criterion, {value key: number as given}) of an [interface] or
    [detachment] table. Left out, the choice is the one its given value key belongs to
    (``critical_speed*`` → truncated, ``max_toughening`` → bounded, ``max_mean_stress*`` →
    strength), else the default; a value key of another choice is refused."""
    choice_key, default, keys = _LAW_SECTIONS[section][units]
    other = [k for k in _LAW_SECTIONS[section][_other(units)][2] if k not in keys]
    r.keys(section, table, (choice_key, *keys), other=other)
    given = {k: r.number(f"{section}.{k}", table[k]) for k in keys if k in table}
    if choice_key in table:
        choice = r.choice(f"{section}.{choice_key}", table[choice_key], _CHOICES[choice_key])
    else:
        implied = {keys[k][0] for k in given}
        if len(implied) > 1:
            raise r.error(section, f"gives {' and '.join(sorted(given))}, which belong to "
                          f"different {choice_key}s: set {section}.{choice_key}")
        choice = implied.pop() if implied else default
    for key, (owner, _) in keys.items():
        if key in given and owner != choice:
            raise r.error(f"{section}.{key}", f"applies to {choice_key} {owner!r} only, not "
                          f"{choice!r}: remove it or set {section}.{choice_key} = {owner!r}",
                          given[key])
        if key not in given and owner == choice:
            raise r.error(f"{section}.{key}", f"missing required key for {choice_key} "
                          f"{choice!r}")
    return choice, given


def _interface(r: _Reader, sections: dict, units: str, params: DimensionlessParameters,
               rig: RigParameters | None, scales: Scales | None):
    """``params`` with the [interface] law and the [detachment] criterion, and the resolved
    sections ({} for a section at its default: left out of the resolved config). Physical
    values are converted with the rig's scales (docs/model.md §2): ṽ_C = v_C/(ω_n a_r),
    σ̃_max = σ_max a_r²/F_r (the units of mean_stress_at_pull_off)."""
    law, law_given = _law_section(r, "interface", sections["interface"], units)
    criterion, stress_given = _law_section(r, "detachment", sections["detachment"], units)
    fields: dict = {"law": law}
    for key, value in law_given.items():
        if key == "max_toughening":
            fields["max_toughening"] = value
        elif rig is None:
            fields["critical_speed"] = value
        else:
            fields["critical_speed"] = _shift(value, -6) / (rig.natural_frequency * scales.radius)
    for key, value in stress_given.items():
        fields["max_mean_stress"] = (value if rig is None else
                                     _shift(value, 6) * scales.radius ** 2 / scales.force)
    try:
        params = dataclasses.replace(params, **fields)
    except ValueError as exc:
        name = str(exc).partition(" = ")[0]
        section = "detachment" if name == "max_mean_stress" else "interface"
        given = {**law_given, **stress_given}
        key = next((k for k in given if k.startswith(name)), name)
        what = str(exc).partition(": ")[2].replace(" with law 'truncated', None otherwise", "")
        what = what.replace(" with law 'bounded', None otherwise", "").replace(", or None", "")
        raise r.error(f"{section}.{key}", what, given.get(key, _MISSING)) from None
    resolved_law = {"law": law, **law_given} if law != "gent_schultz" else {}
    resolved_criterion = ({"criterion": criterion, **stress_given}
                          if criterion != "instability" else {})
    return params, resolved_law, resolved_criterion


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


def _axis(r: _Reader, key: str, value, name: str, units: str) -> list[float]:
    """Grid axis values as given: a number, a non-empty list, or {start, stop, num, spacing}.
    ``key`` is where it is in the file (``grid.<name>``); the vibration's amplitude must be
    >= 0 and its frequency > 0 here, every other key is checked by its own section's rules."""

    def checked(k, v):
        number = r.number(k, v)
        _check_vibration_value(r, k, name, number, units, v)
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


#: Units and long names of the keys a grid can sweep: key -> (quantity, units, long_name).
_AXIS_INFO = {
    "amplitude": ("amplitude", "1", "vibration amplitude X_b / delta_r"),
    "frequency": ("frequency", "1", "vibration angular frequency 2 pi f / omega_n"),
    "k": ("k", "1", "spring stiffness k / ((4/3) E* a_r)"),
    "zeta": ("zeta", "1", "damping ratio of the free oscillator"),
    "v0": ("v0", "1", "Gent-Schultz reference crack speed v0 / (omega_n a_r)"),
    "alpha": ("alpha", "1", "Gent-Schultz exponent"),
    "preload": ("preload", "1", "preload F_c0 / (pi R dgamma0) (negative: compressive)"),
    "rate": ("rate", "1", "unloading rate r / (omega_n delta_r)"),
    "vibration_on": ("vibration_on", "1", "vibration onset omega_n t_on"),
    "unloading_start": ("unloading_start", "1", "start of unloading omega_n t_u"),
    "t_end": ("t_end", "1", "simulated-time limit omega_n t_end"),
    "amplitude_um": ("amplitude", "um", "vibration amplitude"),
    "frequency_Hz": ("frequency", "Hz", "vibration frequency"),
    "radius_mm": ("radius_mm", "mm", "sphere radius of curvature"),
    "natural_frequency_rad_per_s": ("natural_frequency_rad_per_s", "rad/s",
                                    "natural angular frequency of the free oscillator"),
    "damping_ratio": ("zeta", "1", "damping ratio of the free oscillator"),
    "stiffness_N_per_m": ("k", "N/m", "spring stiffness"),
    "modulus_MPa": ("modulus_MPa", "MPa", "effective contact modulus under vibration"),
    "work_of_adhesion_mJ_per_m2": ("work_of_adhesion_mJ_per_m2", "mJ/m2",
                                   "thermodynamic work of adhesion"),
    "v0_um_per_s": ("v0", "um/s", "Gent-Schultz reference crack speed"),
    "alpha_physical": ("alpha", "1", "Gent-Schultz exponent"),
    "preload_mN": ("preload", "mN", "preload (negative: compressive)"),
    "rate_um_per_s": ("rate", "um/s", "unloading rate of the spring's upper end"),
    "vibration_on_s": ("vibration_on", "s", "vibration onset"),
    "unloading_start_s": ("unloading_start", "s", "start of unloading"),
    "t_end_s": ("t_end", "s", "simulated-time limit"),
    SAMPLE_DIM: (SAMPLE_DIM, "1", "ensemble sample: index of the parameter set drawn from "
                 "the fit file"),
    "critical_speed": ("critical_speed", "1",
                       "critical crack speed of the truncated law v_C / (omega_n a_r)"),
    "critical_speed_um_per_s": ("critical_speed", "um/s",
                                "critical crack speed of the truncated law"),
    "max_toughening": ("max_toughening", "1", "saturation of the bounded law's toughening"),
    "max_mean_stress": ("max_mean_stress", "1",
                        "strength: mean tensile stress limit / (pi R dgamma0 / a_r^2)"),
    "max_mean_stress_MPa": ("max_mean_stress", "MPa",
                            "strength: limit of the period-averaged mean tensile stress"),
}


def sweepable_keys(units: str) -> dict:
    """key -> section ("vibration", "parameters", "protocol", "interface", "detachment") of
    every key a ``[grid]`` of this unit system ("dimensionless" or "physical") may sweep."""
    params = _DIMENSIONLESS_PARAMETERS if units == "dimensionless" else tuple(_PHYSICAL_PARAMETERS)
    out = dict.fromkeys(_GRID_KEYS[units], "vibration")
    out.update(dict.fromkeys(params, "parameters"))
    out.update(dict.fromkeys(_PROTOCOL_KEYS[units], "protocol"))
    for section, by_units in _LAW_SECTIONS.items():
        out.update(dict.fromkeys(by_units[units][2], section))
    return out


def _check_law_models(r: _Reader, grid: Grid, model: ModelOptions, study: StudyOptions):
    """A law or criterion that is not the default is implemented in the full model only:
    refuse it, in one line, for the companion models and the strength criterion for the
    preload study (no unloading), rather than ignore it there."""
    laws = {c.params.law for c in grid.combos} - {"gent_schultz"}
    strength = any(c.params.max_mean_stress is not None for c in grid.combos)
    others = [k for k in model.kind if k != "full"]
    if (laws or strength) and others:
        what = (f"interface.law = {min(laws)!r}" if laws
                else "detachment.criterion = 'strength'")
        raise r.error("model.kind", f"{', '.join(others)} cannot apply {what} (the full model "
                      "only does): leave them out of model.kind or the law/criterion out",
                      list(model.kind))
    if strength and study.kind == "preload":
        raise r.error("detachment.criterion", "the preload study does not unload: the "
                      "strength criterion does not apply; leave [detachment] out", "strength")


def _axis_info(key: str, units: str) -> tuple[str, str, str]:
    if key == "alpha" and units == "physical":
        return _AXIS_INFO["alpha_physical"]
    return _AXIS_INFO[key]


def _grid_tables(r: _Reader, table: dict, units: str, base_dir: Path):
    """The grid's {key: [values]} in the config's order, and its kind ("product"/"points")."""
    sweepable = sweepable_keys(units)
    other = sweepable_keys(_other(units))
    allowed = (*sweepable, "points", "adaptive")
    amp_key, freq_key = _GRID_KEYS[units]
    r.keys("grid", table, allowed, () if {"points", "adaptive"} & set(table) else
           (amp_key, freq_key), tuple(k for k in other if k not in sweepable))
    if "adaptive" in table:
        return _adaptive_table(r, table, units), "adaptive"
    if "points" in table:
        extra = [k for k in table if k != "points"]
        if extra:
            raise r.error(f"grid.{extra[0]}", "with grid.points every key is a column of the "
                          "points: move it there", table[extra[0]])
        columns = _points_table(r, table["points"], base_dir)
        r.keys("grid.points", columns, sweepable, (amp_key, freq_key),
               tuple(k for k in other if k not in sweepable), kind="column")
        values = {}
        for key, column in columns.items():
            checked = []
            for i, v in enumerate(column):
                number = r.number(f"grid.points.{key}[{i}]", v)
                _check_vibration_value(r, f"grid.points.{key}[{i}]", key, number, units, v)
                checked.append(number)
            values[key] = checked
        n = len(next(iter(values.values())))
        if n > MAX_GRID_POINTS:
            raise r.error("grid.points", f"has {n} points: must be at most {MAX_GRID_POINTS}")
        return values, "points"
    values = {}
    for key, value in table.items():
        values[key] = _axis(r, f"grid.{key}", value, key, units)
    size = math.prod(len(v) for v in values.values())
    if size > MAX_GRID_POINTS:
        product = " x ".join(f"{len(v)}{' values' * (n == 0)} of grid.{k}"
                             for n, (k, v) in enumerate(values.items()))
        raise r.error("grid", f"{product} = {size} points: must be at most {MAX_GRID_POINTS}")
    return values, "product"


def _adaptive_table(r: _Reader, table: dict, units: str):
    """grid.adaptive as an :class:`vibrosweep.adaptive_grid.AdaptiveGrid`: the bounds of the
    amplitude and frequency keys of ``units`` ([low, high] each), ``points`` and ``loss``."""
    from .adaptive_grid import (
        DEFAULT_LOSS,
        LOSSES,
        MAX_POINTS,
        MIN_POINTS,
        AdaptiveGrid,
    )
    extra = [k for k in table if k != "adaptive"]
    if extra:
        raise r.error(f"grid.{extra[0]}", "with grid.adaptive the grid is the adaptive "
                      "table alone: fix other keys in [parameters]/[protocol]", table[extra[0]])
    value = r.table("grid.adaptive", table["adaptive"])
    amp_key, freq_key = _GRID_KEYS[units]
    other = _GRID_KEYS[_other(units)]
    r.keys("grid.adaptive", value, (amp_key, freq_key, "points", "loss"),
           (amp_key, freq_key, "points"), other)
    bounds = {}
    for key in (amp_key, freq_key):
        where, given = f"grid.adaptive.{key}", value[key]
        if not isinstance(given, (list, tuple)) or len(given) != 2:
            raise r.error(where, "must be [low, high], two numbers", given)
        lo, hi = (r.number(f"{where}[{i}]", v) for i, v in enumerate(given))
        for i, number in enumerate((lo, hi)):
            _check_vibration_value(r, f"{where}[{i}]", key, number, units, given[i])
        if not lo < hi:
            raise r.error(where, "must be [low, high] with low < high", given)
        bounds[key] = (lo, hi)
    points = r.integer("grid.adaptive.points", value["points"])
    if not MIN_POINTS <= points <= MAX_POINTS:
        raise r.error("grid.adaptive.points", f"must be an integer >= {MIN_POINTS} (the "
                      f"bounds' corners) and <= {MAX_POINTS}", value["points"])
    loss = r.choice("grid.adaptive.loss", value.get("loss", DEFAULT_LOSS), tuple(LOSSES))
    return AdaptiveGrid(amp_key, freq_key, bounds[amp_key], bounds[freq_key], points, loss)


def _adaptive_grid(r: _Reader, units: str, spec, parameter_table: dict, protocol_table: dict,
                   law_tables: dict | None = None, layer: tuple[str, float] | None = None):
    """The Grid of an adaptive config: a points grid of ``spec.points`` points whose
    coordinates are NaN until the learner chooses them, and the first combination's
    resolved sections. The bounds' corners are validated as a points grid would be."""
    corners = {spec.amplitude_key: [spec.amplitude[0], spec.amplitude[0], spec.amplitude[1],
                                    spec.amplitude[1]],
               spec.frequency_key: [spec.frequency[0], spec.frequency[1], spec.frequency[0],
                                    spec.frequency[1]]}
    try:
        checked, first = _build_grid(r, units, corners, "points", parameter_table,
                                     protocol_table, law_tables, layer)
    except ConfigError as exc:  # said of the adaptive table
        text = str(exc)
        for key in corners:
            text = text.replace(f"grid.{key} ", f"grid.adaptive.{key} ")
        raise ConfigError(text) from None
    n = spec.points
    unknown = np.full(n, np.nan)
    unknown.flags.writeable = False
    axes = tuple(dataclasses.replace(a, values=unknown) for a in checked.axes)
    grid = Grid("points", axes, (checked.combos[0],) * n, unknown, unknown, None)
    return grid, first


def dimensionless_vibration(combo: Combo, amplitude: float, frequency: float):
    """The dimensionless (X̃_b, f̃) of an amplitude and a frequency in the config's units
    (µm and Hz in a physical config), as a grid's points are converted."""
    return _dimensionless_amplitude(amplitude, combo), _dimensionless_frequency(frequency, combo)


def _check_vibration_value(r, where, key, number, units, given):
    if key == _GRID_KEYS[units][0] and not number >= 0:
        raise r.error(where, "must be >= 0", given)
    if key == _GRID_KEYS[units][1] and not number > 0:
        raise r.error(where, "must be > 0", given)


def _points_table(r: _Reader, value, base_dir: Path) -> dict:
    """grid.points as {column: [values]}: a CSV file (relative to the config), a list of
    tables (one per point) or a table of equal-length lists."""
    if isinstance(value, str):
        return _read_points_csv(r, base_dir / value, value)
    if isinstance(value, list):
        if not value or not all(isinstance(row, dict) for row in value):
            raise r.error("grid.points", "must be a CSV file name, a non-empty list of tables "
                          "(one per point) or a table of equal-length lists", value)
        keys = list(value[0])
        for i, row in enumerate(value):
            if list(row) != keys:
                raise r.error(f"grid.points[{i}]", f"has keys {sorted(row)}: every point "
                              f"needs the keys of the first, {sorted(keys)}")
        return {k: [row[k] for row in value] for k in keys}
    if isinstance(value, dict):
        lengths = {k: len(v) if isinstance(v, list) else -1 for k, v in value.items()}
        if not value or -1 in lengths.values() or len(set(lengths.values())) != 1 or \
                0 in lengths.values():
            raise r.error("grid.points", "a table of points must hold non-empty lists of one "
                          f"length per key, got lengths {lengths}")
        return dict(value)
    raise r.error("grid.points", "must be a CSV file name, a list of tables or a table of "
                  "lists", value)


def _read_points_csv(r: _Reader, path: Path, given: str) -> dict:
    import csv
    where = f"grid.points = {given!r}"
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except OSError as exc:
        raise ConfigError(f"{r.source}: {where}: cannot read {path}: "
                          f"{exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{r.source}: {where}: {path} is not UTF-8 text") from None
    rows = [row for row in csv.reader(line for line in text.splitlines()
                                      if line.strip() and not line.lstrip().startswith("#"))]
    if len(rows) < 2:
        raise ConfigError(f"{r.source}: {where}: {path} needs a header line of keys and at "
                          "least one row of values")
    header = [h.strip() for h in rows[0]]
    if len(set(header)) != len(header):
        raise ConfigError(f"{r.source}: {where}: {path}: a column name appears twice: {header}")
    columns = {h: [] for h in header}
    for line, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise ConfigError(f"{r.source}: {where}: {path} line {line}: {len(row)} values for "
                              f"{len(header)} columns")
        for h, cell in zip(header, row):
            try:
                columns[h].append(float(cell))
            except ValueError:
                raise ConfigError(f"{r.source}: {where}: {path} line {line}: {h} = "
                                  f"{cell.strip()!r}: must be a number") from None
    return columns


def _substituted(table: dict, section: str, values: dict, sections: dict) -> dict:
    """A copy of ``table`` with the swept keys of ``section`` set to ``values``."""
    out = dict(table)
    out.update({k: v for k, v in values.items() if sections[k] == section})
    return out


def _as_grid_error(exc: ConfigError, keys, point: str = "") -> ConfigError:
    """A section's error about a swept key, said of the grid key."""
    text = str(exc)
    for key in keys:
        for section in ("parameters", "protocol", *_LAW_SECTIONS):
            text = text.replace(f"{section}.{key} ", f"grid.{key}{point} ")
    return ConfigError(text)


def _build_grid(r: _Reader, units: str, values: dict, kind: str, parameter_table: dict,
                protocol_table: dict, law_tables: dict | None = None,
                layer: tuple[str, float] | None = None, drawn=None):
    """The Grid, and the first combination's resolved (parameters, protocol, interface,
    detachment) sections. ``law_tables``: the [interface] and [detachment] tables; ``layer``:
    the [contact] layer; ``drawn``: {[parameters] key: one value per sample} of an ensemble
    run, whose ``values`` then hold the ``sample`` axis."""
    sweepable = sweepable_keys(units)
    if drawn:
        sweepable[SAMPLE_DIM] = "ensemble"
    amp_key, freq_key = _GRID_KEYS[units]
    law_tables = law_tables or {name: {} for name in _LAW_SECTIONS}
    tables = {"parameters": parameter_table, "protocol": protocol_table, **law_tables}
    for key in values:
        section = sweepable[key]
        own = tables.get(section, {})
        if section != "vibration" and key in own:
            where = f"grid.points column {key}" if kind == "points" else f"grid.{key}"
            raise r.error(where, f"is also given as {section}.{key}: a key is either a value "
                          f"in [{section}] or swept in [grid]; remove one")
    swept = [k for k in values if sweepable[k] != "vibration"]

    def resolve(point_values: dict, label: str = ""):
        try:
            p_table = _substituted(parameter_table, "parameters", point_values, sweepable)
            if SAMPLE_DIM in point_values:
                s = int(point_values[SAMPLE_DIM])
                p_table.update({k: v[s] for k, v in drawn.items()})
            _, params, rig, scales, res_p = _parameters(r, p_table, layer)
            t_table = _substituted(protocol_table, "protocol", point_values, sweepable)
            protocol, res_t = _protocol(r, t_table, units, rig)
            params, res_i, res_d = _interface(
                r, {name: _substituted(t, name, point_values, sweepable)
                    for name, t in law_tables.items()}, units, params, rig, scales)
        except ConfigError as exc:
            if SAMPLE_DIM in point_values:
                raise ConfigError(f"{exc} (with the parameters of ensemble sample "
                                  f"{int(point_values[SAMPLE_DIM])}: "
                                  + ", ".join(f"{k} = {v[int(point_values[SAMPLE_DIM])]!r}"
                                              for k, v in drawn.items()) + ")") from None
            raise _as_grid_error(exc, swept, label) from None
        return Combo(params, protocol, scales, rig), (res_p, res_t, res_i, res_d)

    if kind == "points":
        n = len(values[amp_key])
        combos, first = [], None
        for i in range(n):
            combo, res = resolve({k: values[k][i] for k in swept}, f"[{i}]")
            combos.append(combo)
            first = first or res
        amplitude = np.array([_dimensionless_amplitude(values[amp_key][i], combos[i])
                              for i in range(n)])
        frequency = np.array([_dimensionless_frequency(values[freq_key][i], combos[i])
                              for i in range(n)])
        combo_source = None
    else:
        swept_values = [values[k] for k in swept]
        shape = [len(v) for v in swept_values]
        n_combos = math.prod(shape)
        combos, first = [], None
        keyed: dict = {}
        source = np.empty(n_combos, np.int64)
        for c, index in enumerate(np.ndindex(*shape)):
            combo, res = resolve({k: vv[i] for k, vv, i in zip(swept, swept_values, index)})
            combos.append(combo)
            first = first or res
            source[c] = keyed.setdefault(combo.key(), c)
        amplitude = np.array([_dimensionless_amplitudes(values[amp_key], combo)
                              for combo in combos])
        frequency = np.array([_dimensionless_frequencies(values[freq_key], combo)
                              for combo in combos])
        combo_source = source
    for key, dimless, limit in ((amp_key, amplitude, MAX_AMPLITUDE),
                                (freq_key, frequency, MAX_FREQUENCY)):
        if not np.isfinite(dimless).all():
            raise r.error(f"grid.{key}", "is too large: the dimensionless values overflow")
        if dimless.max() > limit:
            raise r.error(f"grid.{key}", f"reaches {dimless.max():.6g} in dimensionless units: "
                          f"must be at most {limit:g}", float(dimless.max()))
    if frequency.min() < MIN_FREQUENCY:
        raise r.error(f"grid.{freq_key}", f"reaches {frequency.min():.6g} in dimensionless "
                      f"units: must be at least {MIN_FREQUENCY:g}", float(frequency.min()))
    axes = []
    for key, vals in values.items():
        quantity, axis_units, long_name = _axis_info(key, units)
        array = np.asarray(vals, float)
        array.flags.writeable = False
        axes.append(GridAxis(key, sweepable[key], quantity, array, axis_units, long_name))
    if kind == "points":  # amplitude and frequency first, as in a product grid's usual order
        axes.sort(key=lambda a: {"amplitude": 0, "frequency": 1}.get(a.quantity, 2))
    grid = Grid(kind, tuple(axes), tuple(combos), amplitude, frequency, combo_source)
    return grid, first


def _ensemble(r: _Reader, table: dict, units: str, kind: str, grid_values: dict,
              parameter_table: dict, base_dir: Path):
    """The [ensemble] section: (vibrosweep.ensemble.EnsembleRun, resolved section).

    The fit file is read and drawn from here; a key the draws set may be neither given in
    [parameters] nor swept in [grid]."""
    from .ensemble import DRAWN_KEYS, DRAWS, EnsembleError, ensemble_run, load_ensemble
    if units != "physical":
        raise r.error("ensemble", "needs a physical config (parameters.units = 'physical'): "
                      "the draws are physical parameters of the fit file")
    if kind != "product":
        raise r.error("ensemble", "needs a product grid: [ensemble] with grid.points is not "
                      "supported")
    r.keys("ensemble", table, _ENSEMBLE_KEYS, ("from",))
    given = table["from"]
    if not isinstance(given, str) or not given.strip():
        raise r.error("ensemble.from", "must be the name of a fit file (vibrosweep fit "
                      "--write-ensemble FIT.json), relative to the config", given)
    path = (base_dir / given).resolve()
    samples = r.integer("ensemble.samples", table.get("samples", ENSEMBLE_DEFAULTS["samples"]))
    if not 1 <= samples <= MAX_SAMPLES:
        raise r.error("ensemble.samples", f"must be an integer >= 1 and <= {MAX_SAMPLES}",
                      samples)
    size = samples * math.prod(len(v) for v in grid_values.values())
    if size > MAX_GRID_POINTS:
        raise r.error("ensemble.samples", f"x the grid's points = {size}: must be at most "
                      f"{MAX_GRID_POINTS}", samples)
    seed = r.integer("ensemble.seed", table.get("seed", ENSEMBLE_DEFAULTS["seed"]))
    if seed < 0:
        raise r.error("ensemble.seed", "must be an integer >= 0", seed)
    method = r.choice("ensemble.draw", table.get("draw", ENSEMBLE_DEFAULTS["draw"]), DRAWS)
    for key in DRAWN_KEYS:
        if key in parameter_table:
            raise r.error(f"parameters.{key}", f"is also drawn from the ensemble "
                          f"(ensemble.from = {given!r}): a drawn key is not given in "
                          "[parameters]; remove one", parameter_table[key])
        if key in grid_values:
            raise r.error(f"grid.{key}", f"is also drawn from the ensemble (ensemble.from = "
                          f"{given!r}): a drawn key is not swept in [grid]; remove one")
    try:
        run = ensemble_run(load_ensemble(path), str(path), samples, seed, method)
    except EnsembleError as exc:
        raise ConfigError(f"{r.source}: ensemble.from = {given!r}: {exc}") from None
    if "fingerprint" in table and table["fingerprint"] != run.fingerprint:
        raise r.error("ensemble.fingerprint", f"the fit file {path} is not the one the "
                      f"result was made with (its fingerprint is {run.fingerprint[:23]}...): "
                      "leave ensemble.fingerprint out, or use the fit file of the result",
                      table["fingerprint"])
    resolved = {"from": str(path), "fingerprint": run.fingerprint, "samples": samples,
                "seed": seed, "draw": method}
    return run, resolved


def _dimensionless_amplitudes(values, combo: Combo) -> np.ndarray:
    """X̃_b of every grid value (an array of float64)."""
    if combo.scales is None:
        return np.asarray(values, float)
    return np.array([_dimensionless_amplitude(v, combo) for v in values])


def _dimensionless_frequencies(values, combo: Combo) -> np.ndarray:
    """f̃ of every grid value, as :func:`_dimensionless_frequency` (same operations, same
    rounding)."""
    if combo.rig is None:
        return np.asarray(values, float)
    with np.errstate(over="ignore"):  # an overflow is reported by the caller's check
        return 2.0 * math.pi * np.asarray(values, float) / combo.rig.natural_frequency


def _dimensionless_amplitude(value: float, combo: Combo) -> float:
    """X̃_b from the grid value: µm → m → / δ_r in a physical config."""
    if combo.scales is None:
        return float(value)
    return _shift(value, -6) / combo.scales.indentation


def _dimensionless_frequency(value: float, combo: Combo) -> float:
    """f̃ = 2π f / ω_n from Hz in a physical config."""
    if combo.rig is None:
        return float(value)
    return 2.0 * math.pi * value / combo.rig.natural_frequency


def _options(r: _Reader, section: str, table: dict, cls):
    """SolverOptions or OutputOptions from a table; defaults from the dataclass."""
    fields = [f for f in dataclasses.fields(cls) if "section" not in f.metadata]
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
    return options, {f.name: getattr(options, f.name) for f in fields}


def _calibration(r: _Reader, table: dict, units: str, output: OutputOptions):
    """The output options with the ``[calibration]`` section's speed range, and the resolved
    section (None when the section is absent: the fingerprint stays that of older files)."""
    if not table:
        return output, None
    key = _CALIBRATION_KEYS[units]
    r.keys("calibration", table, (key,), (key,), other=(_CALIBRATION_KEYS[_other(units)],))
    value = table[key]
    if not isinstance(value, list) or len(value) != 2:
        raise r.error(f"calibration.{key}", "must be [low, high] (the opening crack speeds "
                      "the rate law was fitted over)", value)
    pair = tuple(r.number(f"calibration.{key}[{i}]", v) for i, v in enumerate(value))
    if not 0 < pair[0] <= pair[1]:
        raise r.error(f"calibration.{key}", "must be [low, high] with 0 < low <= high", value)
    return dataclasses.replace(output, **{key: pair}), {key: list(pair)}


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


def config_from_dict(data: dict, source: str = "<dict>", overrides: Sequence[str] = (),
                     base_dir=None) -> RunConfig:
    """Validate already-parsed config data (as from a TOML/YAML file) into a RunConfig.

    ``data`` is not modified. ``base_dir`` is where relative file names of the config (a
    ``grid.points`` CSV) are looked up [default: the current folder]. Raises ConfigError for
    every problem.
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: the top level must be a mapping of sections "
                          f"({', '.join(_REQUIRED_SECTIONS)}, ...), not {type(data).__name__}")
    base = Path(base_dir) if base_dir is not None else Path(".")
    try:
        data = copy.deepcopy(data)
        r = _Reader(source, _apply_overrides(data, overrides))
        r.keys("", data, _SECTIONS, _REQUIRED_SECTIONS, kind="section")
        sections = {name: r.table(name, data.get(name)) for name in _SECTIONS}
        parameter_table = sections["parameters"]
        if "units" not in parameter_table:
            raise r.error("parameters.units",
                          "missing required key: 'dimensionless' or 'physical'")
        units = r.choice("parameters.units", parameter_table["units"], UNITS)
        values, kind = _grid_tables(r, sections["grid"], units, base)
        layer = _contact(r, sections["contact"], units)
        ensemble, resolved_ensemble = None, None
        if "ensemble" in data:
            ensemble, resolved_ensemble = _ensemble(r, sections["ensemble"], units, kind,
                                                    values, parameter_table, base)
            values = {SAMPLE_DIM: list(range(ensemble.samples)), **values}
        law_tables = {name: sections[name] for name in _LAW_SECTIONS}
        adaptive = values if kind == "adaptive" else None
        if adaptive is not None:
            grid, (resolved_parameters, resolved_protocol, resolved_interface,
                   resolved_detachment) = _adaptive_grid(
                r, units, adaptive, parameter_table, sections["protocol"], law_tables, layer)
            values = {}
        else:
            grid, (resolved_parameters, resolved_protocol, resolved_interface,
                   resolved_detachment) = _build_grid(
                r, units, values, kind, parameter_table, sections["protocol"], law_tables,
                layer, ensemble.keys if ensemble is not None else None)
        values.pop(SAMPLE_DIM, None)
        for key in (ensemble.keys if ensemble is not None else ()):  # per sample, not one value
            resolved_parameters.pop(key, None)
        for key, section in sweepable_keys(units).items():  # swept keys live in the grid only
            if key in values:
                {"parameters": resolved_parameters, "protocol": resolved_protocol,
                 "interface": resolved_interface, "detachment": resolved_detachment,
                 "vibration": {}}[section].pop(key, None)
        model, resolved_model = _options(r, "model", sections["model"], ModelOptions)
        resolved_model["kind"] = list(model.kind)
        study, resolved_study = _options(r, "study", sections["study"], StudyOptions)
        if adaptive is not None and study.kind != StudyOptions().kind:
            raise r.error("study.kind", "an adaptive grid learns the pull-off map: leave "
                          "study.kind out with grid.adaptive", study.kind)
        if study.kind == "preload" and model.kind != ("full",):
            raise r.error("model.kind", "the preload study runs the full model only: "
                          "leave model.kind out or set it to \"full\"", list(model.kind))
        if layer is not None and model.kind != ("full",):
            raise r.error("model.kind", "the finite layer of [contact] is part of the full "
                          "model only: leave model.kind out or set it to \"full\"",
                          list(model.kind))
        if layer is not None and study.kind != "pull_off_map":  # its linear estimates are
            raise r.error("study.kind", "the finite layer of [contact] is part of the pull-off "
                          "map only (the preload study's linear estimates are the "
                          "half-space's): leave study.kind out", study.kind)
        _check_law_models(r, grid, model, study)
        solver, resolved_solver = _options(r, "solver", sections["solver"], SolverOptions)
        output, resolved_output = _options(r, "output", sections["output"], OutputOptions)
        output, resolved_calibration = _calibration(r, sections["calibration"], units, output)
        execution, resolved_execution = _options(r, "execution", sections["execution"],
                                                 ExecutionOptions)
    except RecursionError:
        raise ConfigError(f"{source}: the data is nested too deeply") from None
    resolved_grid = ({"points": {k: list(v) for k, v in values.items()}} if kind == "points"
                     else {"adaptive": adaptive.resolved()} if adaptive is not None
                     else {k: list(v) for k, v in values.items()})
    resolved = {"parameters": resolved_parameters, "protocol": resolved_protocol,
                "grid": resolved_grid, "model": resolved_model, "study": resolved_study,
                "solver": resolved_solver, "output": resolved_output,
                "execution": resolved_execution}
    if layer is not None:  # absent: left out, so that the fingerprint stays the half-space's
        resolved["contact"] = {layer[0]: layer[1]}
    if resolved_ensemble is not None:  # absent: the resolved config (and fingerprint) of before
        resolved["ensemble"] = resolved_ensemble
    if resolved_calibration is not None:
        resolved["calibration"] = resolved_calibration
    # a section at its default stays out: the fingerprint of a config without it is kept
    for name, section in (("interface", resolved_interface),
                          ("detachment", resolved_detachment)):
        if section:
            resolved[name] = section
    first = grid.combos[0]
    return RunConfig(source=source, units=units, params=first.params, protocol=first.protocol,
                     grid=grid, solver=solver, output=output, execution=execution, model=model,
                     study=study, rig=first.rig, scales=first.scales, resolved=resolved,
                     base_dir=str(base), ensemble=ensemble, adaptive=adaptive,
                     canonical=hashlib.sha256(
                         json.dumps(resolved, sort_keys=True).encode()).hexdigest())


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
    return config_from_dict(data, source, overrides, base_dir=Path(path).parent)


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
    if "ensemble" in relevant:  # the draws, not where the fit file lies
        relevant["ensemble"] = {k: v for k, v in relevant["ensemble"].items() if k != "from"}
    if relevant.get("interface", {}).get("law") == "truncated":
        # the truncated law's cap is exact since issue 15 (docs/models.md), no longer
        # regularised: its results changed, so files written before do not resume
        relevant["interface"] = {**relevant["interface"], "cap": "exact"}
    return hashlib.sha256(json.dumps(relevant, sort_keys=True).encode("utf-8")).hexdigest()
