"""The one document reader (vibrosweep.documents) and the two loaders that use it: the same
file gives the same data or the same one-line error, whether it is a run config or a campaign."""
from __future__ import annotations

import pytest

from vibrosweep.characterisation.campaign import CampaignError, load_campaign
from vibrosweep.config import ConfigError, load_config
from vibrosweep.documents import SUFFIXES, DocumentError, read_document

TOML = """\
[parameters]
units = "dimensionless"
k = 0.0774
list = [1, 2.5, "x"]
[grid.amplitude]
start = 0.0
num = 3
"""
YAML = """\
parameters:
  units: dimensionless
  k: 0.0774
  list: [1, 2.5, x]
grid:
  amplitude: {start: 0.0, num: 3}
"""
DATA = {"parameters": {"units": "dimensionless", "k": 0.0774, "list": [1, 2.5, "x"]},
        "grid": {"amplitude": {"start": 0.0, "num": 3}}}


@pytest.mark.parametrize("name, text", [("a.toml", TOML), ("a.yaml", YAML), ("a.yml", YAML),
                                        ("A.YAML", YAML), ("a.TOML", TOML)])
def test_toml_and_yaml_give_the_same_data(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    assert read_document(path) == DATA


def test_a_utf8_byte_order_mark_is_accepted(tmp_path):
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + TOML.encode("utf-8"))
    assert read_document(path) == DATA


@pytest.mark.parametrize("text, line, column, key, first", [
    ("x: 1\ny: 2\nx: 3\n", 3, 1, "'x'", 1),
    ("a:\n  k: 1\n  j: 2\n  k: 3\n", 4, 3, "'k'", 2),
    ("- {p: 1, q: 2, p: 3}\n", 1, 16, "'p'", 1),
    ("1: a\n1: b\n", 2, 1, "1", 1),
])
def test_a_yaml_key_given_twice_is_refused_with_its_line_and_the_first_line(
        tmp_path, text, line, column, key, first):
    path = tmp_path / "dup.yaml"
    path.write_text(text)
    with pytest.raises(DocumentError) as info:
        read_document(path)
    assert str(info.value) == (f"{path}: YAML error at line {line}, column {column}: "
                               f"duplicate key {key} (first at line {first})")


def test_a_yaml_merge_key_may_override_a_merged_value_but_not_repeat_its_own(tmp_path):
    # what yaml.safe_load does (the campaign loader used it), duplicates aside
    path = tmp_path / "merge.yaml"
    path.write_text("base: &b {x: 1, y: 2}\nderived:\n  <<: *b\n  x: 3\n")
    assert read_document(path)["derived"] == {"x": 3, "y": 2}
    path.write_text("base: &b {x: 1, y: 2}\nderived:\n  <<: *b\n  x: 3\n  x: 4\n")
    with pytest.raises(DocumentError, match=r"line 5, column 3: duplicate key 'x' \(first at "
                                            r"line 4\)"):
        read_document(path)


def test_yaml_tags_for_python_objects_are_refused(tmp_path):
    path = tmp_path / "tag.yaml"
    path.write_text("x: !!python/object/apply:os.system ['true']\n")
    with pytest.raises(DocumentError, match=r"tag.yaml: YAML error at line 1, column 4: "):
        read_document(path)


@pytest.mark.parametrize("name, content, message", [
    ("c.json", b"{}", "unsupported file type '.json': use .toml, .yaml, .yml"),
    ("c", b"x = 1", "unsupported file type '(no suffix)': use .toml, .yaml, .yml"),
    ("c.toml", b"x = 1\n\xff\n", "not UTF-8 text (bad byte at offset 6): save the file as UTF-8"),
    ("c.yaml", b"  \n\n", "the file is empty: expected sections a, b"),
    ("c.toml", b"x = 1\nx = 2\n", "TOML syntax error: Cannot overwrite a value (at line 2, "
                                  "column 6)"),
    ("c.yaml", b"x: [1, 2\n", "YAML error at line 2, column 1: "),
    ("c.yaml", b"[" * 5000 + b"]" * 5000, "the file is nested too deeply"),
])
def test_each_failure_is_one_line_naming_the_file(tmp_path, name, content, message):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(DocumentError) as info:
        read_document(path, expected="sections a, b")
    text = str(info.value)
    assert "\n" not in text
    if "nested" in message:  # the C and the Python parser stop in different places
        assert text.startswith(f"{path}: ") and "nest" in text
    elif message.startswith("YAML"):  # libyaml and PyYAML word the problem differently
        assert text.startswith(f"{path}: {message}") and "expected ',' or ']'" in text
    else:
        assert text == f"{path}: {message}"


def test_a_missing_file_and_the_source_name(tmp_path):
    with pytest.raises(DocumentError, match=r"^shown\.toml: cannot read the file: No such file"):
        read_document(tmp_path / "missing.toml", "shown.toml")
    assert SUFFIXES == (".toml", ".yaml", ".yml")


def test_document_errors_are_value_errors_on_one_line():
    assert issubclass(DocumentError, ValueError)
    assert str(DocumentError("a.toml: first\nsecond")) == "a.toml: first second"


# ------------------------------------------------------------------ the loaders that use it
def test_a_run_config_with_a_duplicate_key_raises_config_error_with_the_readers_line(tmp_path):
    path = tmp_path / "run.yaml"
    path.write_text("parameters:\n  units: dimensionless\n  k: 0.1\n  k: 0.2\n")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert str(info.value) == (f"{path}: YAML error at line 4, column 3: duplicate key 'k' "
                               "(first at line 3)")


def test_a_campaign_with_a_duplicate_key_raises_campaign_error_with_the_readers_line(tmp_path):
    path = tmp_path / "campaign.yaml"
    path.write_text("campaign:\n  radius_mm: 51.5\n  radius_mm: 50.0\ntests: []\n")
    with pytest.raises(CampaignError) as info:
        load_campaign(path)
    assert str(info.value) == (f"{path}: YAML error at line 3, column 3: duplicate key "
                               "'radius_mm' (first at line 2)")


@pytest.mark.parametrize("loader, error, expected", [
    (load_config, ConfigError, "expected sections parameters, protocol, grid"),
    (load_campaign, CampaignError, "expected sections [campaign] and [[tests]]"),
])
def test_both_loaders_report_the_readers_errors_as_their_own_type(tmp_path, loader, error,
                                                                  expected):
    empty = tmp_path / "empty.toml"
    empty.write_text("# nothing\n" * 0)
    with pytest.raises(error) as info:
        loader(empty)
    assert str(info.value) == f"{empty}: the file is empty: {expected}"
    bad = tmp_path / "bad.yml"
    bad.write_bytes(b"a: \xfe\n")
    with pytest.raises(error) as info:
        loader(bad)
    assert str(info.value) == (f"{bad}: not UTF-8 text (bad byte at offset 3): save the file "
                               "as UTF-8")
