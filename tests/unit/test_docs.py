"""The documentation against the code and the physics contract, where that can be checked
mechanically.

- docs/model.md's reference-rig table equals ``vibrosweep.parameters.PRESETS`` (through the
  config loader, keys and units included), the shipped ``configs/reference_rig.toml`` and the
  contract's table in ../shared/spec/MODEL.md (that part is skipped without the shared folder);
- its derived scales and dimensionless values are the code's, to the digits printed;
- its numbered sections are the contract's (same numbers, same subjects), and every "§N" the
  code, the configs or the docs cite is a heading of docs/model.md;
- relative links in README.md and docs/*.md point to files (and headings) that exist;
- README.md stays under 10 KB and holds the CI's test command verbatim.
"""
from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path

import pytest

from vibrosweep.parameters import (PRESETS, REFERENCE_RIG_RELAXED_MODULUS, reference_scales,
                                   to_dimensionless)

ROOT = Path(__file__).resolve().parents[2]
#: The shared folder beside the repository, as in tests/conftest.py (not imported: `pytest`
#: run as a command does not put the repository on sys.path).
SHARED = ROOT.parent / "shared"
MODEL_DOC = ROOT / "docs" / "model.md"
CONTRACT = SHARED / "spec" / "MODEL.md"
README = ROOT / "README.md"
DOCS = sorted((ROOT / "docs").glob("*.md"))

#: Links to documents another branch is writing (the lead's docs/python.md): tolerated while
#: absent, checked like every other link once they exist. Empty this after the merge.
PENDING_LINK_TARGETS = {ROOT / "docs" / "python.md"}

#: Unit of the reference-rig table -> factor to SI.
UNIT_TO_SI = {"mm": 1e-3, "rad/s": 1.0, "": 1.0, "N/m": 1.0, "MPa": 1e6, "mJ/m²": 1e-3,
              "µm/s": 1e-6, "mN": 1e-3, "µm": 1e-6, "Hz": 1.0}
#: Physical [parameters] key -> RigParameters field.
RIG_FIELDS = {"radius_mm": "radius", "natural_frequency_rad_per_s": "natural_frequency",
              "damping_ratio": "damping_ratio", "stiffness_N_per_m": "stiffness",
              "modulus_MPa": "modulus", "work_of_adhesion_mJ_per_m2": "work_of_adhesion",
              "v0_um_per_s": "v0", "alpha": "alpha", "preload_mN": "preload",
              "rate_um_per_s": "rate"}

_NUMBER = r"-?\d+(?:\.\d+)?(?:e-?\d+)?"


def _text(path: Path) -> str:
    return path.read_text(encoding="utf-8").replace("−", "-")


def _table_after(text: str, marker: str) -> list[list[str]]:
    """Rows (cells stripped, header and rule dropped) of the first table after ``marker``."""
    start = text.index(marker)
    rows, started = [], False
    for line in text[start:].splitlines()[1:]:
        if line.startswith("|"):
            started = True
            rows.append([c.strip() for c in line.strip().strip("|").split("|")])
        elif started:
            break
    return [r for r in rows[1:] if not set("".join(r)) <= set("-: ")]


def _numbers(cell: str) -> list[float]:
    return [float(x) for x in re.findall(_NUMBER, cell)]


def _unit(cell: str) -> str:
    unit = re.sub(_NUMBER, "", cell).replace(",", "").strip()
    return "" if unit in ("-", "–") else unit


def _rig_rows() -> dict[str, dict]:
    """docs/model.md's reference rig by symbol: values, unit, config key."""
    rows = _table_after(_text(MODEL_DOC), "### Reference rig")
    assert rows, "docs/model.md: no reference-rig table under '### Reference rig'"
    out = {}
    for quantity, symbol, value, unit, key in rows:
        out[symbol] = dict(values=_numbers(value), unit=_unit(unit), key=key.strip("`"))
    return out


def test_reference_rig_table_is_the_preset():
    rig = PRESETS["reference_rig"]
    rows = _rig_rows()
    by_key = {r["key"]: r for r in rows.values()}
    assert set(RIG_FIELDS) <= set(by_key), set(RIG_FIELDS) - set(by_key)
    for key, field in RIG_FIELDS.items():
        row = by_key[key]
        assert len(row["values"]) == 1, (key, row)
        si = row["values"][0] * UNIT_TO_SI[row["unit"]]
        assert math.isclose(si, getattr(rig, field), rel_tol=1e-12), (key, si, getattr(rig, field))
    assert math.isclose(rows["E*_0"]["values"][0] * UNIT_TO_SI[rows["E*_0"]["unit"]],
                        REFERENCE_RIG_RELAXED_MODULUS, rel_tol=1e-12)


def test_reference_rig_table_loads_as_the_preset_through_the_config():
    """The table's keys and units are the config's: a config written from it alone (no preset)
    gives exactly the preset's rig, and its grid is configs/reference_rig.toml's."""
    from vibrosweep.config import config_from_dict
    rows = _rig_rows()
    parameters = {"units": "physical"}
    for row in rows.values():
        if row["key"] in RIG_FIELDS:
            parameters[row["key"]] = row["values"][0]
    grid = {"amplitude_um": rows["X_b"]["values"], "frequency_Hz": rows["f"]["values"]}
    cfg = config_from_dict({"parameters": parameters, "grid": grid,
                            "protocol": {"vibration_on_s": 0.0, "unloading_start_s": 60.0}},
                           "docs/model.md")
    assert cfg.rig == PRESETS["reference_rig"]
    shipped = tomllib.loads((ROOT / "configs" / "reference_rig.toml").read_text())
    assert grid == shipped["grid"]
    assert rows["X_b"]["unit"] == "µm" and rows["f"]["unit"] == "Hz"


def test_reference_rig_table_is_the_contracts():
    if not CONTRACT.exists():
        pytest.skip(f"{CONTRACT} not found (the shared folder sits beside the repository)")
    contract = {}
    for quantity, symbol, value in _table_after(_text(CONTRACT), "### Reference rig"):
        value = value.split("(")[0]
        contract[symbol] = dict(values=_numbers(value), unit=_unit(value))
    ours = _rig_rows()
    assert set(ours) == set(contract), set(ours) ^ set(contract)
    for symbol, row in contract.items():
        assert ours[symbol]["values"] == row["values"], symbol
        assert ours[symbol]["unit"] == row["unit"], symbol


def _close_to_printed(printed: str, true: float) -> bool:
    """``printed`` is ``true`` rounded to the significant digits it shows."""
    value = float(printed)
    digits = len(re.sub(r"^0+", "", printed.lstrip("-").replace(".", "").split("e")[0]))
    if value == 0:
        return true == 0
    half_ulp = 0.5 * 10 ** (math.floor(math.log10(abs(value))) - digits + 1)
    return abs(value - true) <= half_ulp * (1 + 1e-9)


def test_derived_values_are_the_codes():
    rig = PRESETS["reference_rig"]
    params, scales = to_dimensionless(rig)
    assert reference_scales(rig) == scales
    text = _text(MODEL_DOC)
    expected_scales = {"contact radius": scales.radius * 1e3, "indentation": scales.indentation * 1e6,
                       "force": scales.force * 1e3, "time": scales.time * 1e3}
    rows = {r[0]: r[2] for r in _table_after(text, "The reference scales are")}
    assert set(rows) == set(expected_scales)
    for name, true in expected_scales.items():
        printed = re.findall(_NUMBER, rows[name])[0]
        assert _close_to_printed(printed, true), (name, printed, true)
    expected = {"k̃": params.k, "ζ": params.zeta, "ṽ0": params.v0, "α": params.alpha,
                "F̃_c0": params.preload, "r̃": params.rate,
                "X̃_b": 100e-6 / scales.indentation,
                "f̃": 2 * math.pi * 300.0 / rig.natural_frequency,
                "t̃_u - t̃_on": 60.0 * rig.natural_frequency}
    rows = {r[1]: r[2] for r in _table_after(text, "The reference rig in dimensionless form")}
    assert set(rows) == set(expected)
    for symbol, true in expected.items():
        assert _close_to_printed(rows[symbol], true), (symbol, rows[symbol], true)


_HEADING = re.compile(r"^#{2,4}\s+(\d+(?:\.\d+)?)\.?\s+(.*)$", re.M)


def _sections(text: str) -> dict[str, str]:
    return {number: title for number, title in _HEADING.findall(text)}


def _words(title: str) -> set[str]:
    return {w for w in re.findall(r"[a-z]+", title.lower()) if len(w) >= 4}


def test_sections_are_the_contracts():
    ours = _sections(_text(MODEL_DOC))
    assert {"1", "2", "3", "4", "4.1", "4.2", "4.3", "4.4", "5"} <= set(ours), sorted(ours)
    if not CONTRACT.exists():
        pytest.skip(f"{CONTRACT} not found (the shared folder sits beside the repository)")
    text = _text(CONTRACT)
    contract = _sections(text)
    # the contract numbers its companion models as a list under §4: "1. High-frequency model"
    companions = text[text.index("## 4."):text.index("## 5.")]
    for n, title in re.findall(r"^(\d+)\.\s+(.*)$", companions, re.M):
        contract[f"4.{n}"] = title
    assert set(contract) <= set(ours), set(contract) - set(ours)
    for number, title in contract.items():
        assert _words(ours[number]) & _words(title), (number, ours[number], title)


_CITATION = re.compile(r"§\s?(\d+(?:\.\d+)?)(?:\s?[–-]\s?(\d+(?:\.\d+)?))?"
                       r"|MODEL\.md,?\s+(?:section\s+)?(\d+(?:\.\d+)?)\b")


def _cited_sections() -> dict[str, set[str]]:
    """Section numbers cited anywhere in the package, scripts, tests, configs and docs."""
    files = [*(ROOT / "vibrosweep").rglob("*.py"), *(ROOT / "scripts").glob("*.py"),
             *(ROOT / "tests").rglob("*.py"), *(ROOT / "configs").rglob("*.toml"),
             *(ROOT / "configs").rglob("*.yaml"), README, *DOCS]
    cited: dict[str, set[str]] = {}
    for path in files:
        for match in _CITATION.finditer(path.read_text(encoding="utf-8")):
            for number in filter(None, match.groups()):
                cited.setdefault(number, set()).add(str(path.relative_to(ROOT)))
    return cited


def test_every_cited_section_is_a_heading_of_docs_model():
    cited = _cited_sections()
    assert "4.2" in cited and "3" in cited  # the scan finds the code's citations
    ours = _sections(_text(MODEL_DOC))
    missing = {n: sorted(files) for n, files in cited.items() if n not in ours}
    assert not missing, f"cited but not a heading of docs/model.md: {missing}"


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading."""
    text = re.sub(r"[`*_]", "", heading.strip().lower())
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    text = re.sub(r"^```.*?^```", "", path.read_text(encoding="utf-8"), flags=re.M | re.S)
    return {_slug(h) for h in re.findall(r"^#+\s+(.*)$", text, re.M)}


@pytest.mark.parametrize("doc", [README, *DOCS], ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_point_to_files_that_exist(doc):
    text = re.sub(r"^```.*?^```", "", doc.read_text(encoding="utf-8"), flags=re.M | re.S)
    text = re.sub(r"`[^`\n]*`", "", text)
    broken = []
    for target in re.findall(r"\[[^\]\n]*\]\(([^)\s]+)\)", text):
        if re.match(r"[a-z]+:", target):
            continue  # http:, https:, mailto:
        name, _, anchor = target.partition("#")
        path = (doc.parent / name).resolve() if name else doc
        if not path.exists():
            if path not in PENDING_LINK_TARGETS:
                broken.append(target)
            continue
        if anchor and path.suffix == ".md" and anchor not in _anchors(path):
            broken.append(target)
    assert not broken, f"{doc.name}: broken links {broken}"


def test_readme_is_short_and_holds_the_ci_command():
    assert len(README.read_bytes()) <= 10240
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    command = next(line for line in ci if line.rstrip().endswith("pytest"))
    assert command in README.read_text(encoding="utf-8")
