"""The one reader of the files a person writes: run configs and campaign files, TOML or YAML.

:func:`read_document` parses a ``.toml`` file with :mod:`tomllib` and a ``.yaml``/``.yml`` file
with PyYAML's safe loader (no object tags), refusing a key given twice in one YAML mapping as
TOML does (PyYAML would silently keep the last). It returns plain Python data (dicts, lists,
numbers, strings); what the keys mean is checked by the callers, :mod:`vibrosweep.config` and
:mod:`vibrosweep.characterisation.campaign`, so that both accept and refuse the same files.

Every failure raises :class:`DocumentError` with one line naming the file::

    conf.yaml: YAML error at line 7, column 3: duplicate key 'k' (first at line 4)
    conf.toml: TOML syntax error: Cannot overwrite a value (at line 2, column 6)
    conf.json: unsupported file type '.json': use .toml, .yaml, .yml

:func:`vibrosweep.config.load_config` re-raises it as :class:`vibrosweep.config.ConfigError`
and :func:`vibrosweep.characterisation.load_campaign` as
:class:`~vibrosweep.characterisation.campaign.CampaignError` (both subclasses of ValueError,
with the same message), so that each loader raises one documented type.
"""
from __future__ import annotations

import tomllib
from pathlib import Path

import yaml

SUFFIXES = (".toml", ".yaml", ".yml")  #: file types :func:`read_document` reads


class DocumentError(ValueError):
    """A file that cannot be read as a TOML or YAML document: ``<file>: <what is wrong>``,
    on one line."""

    def __init__(self, message: str):
        super().__init__(" ".join(str(message).splitlines()))


class _UniqueKeySafeLoader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
    """``yaml.safe_load`` that refuses a key given twice in one mapping (PyYAML keeps the
    last silently; TOML refuses it too)."""


_MERGE_TAG = "tag:yaml.org,2002:merge"


def _construct_unique_mapping(loader, node, deep=False):
    seen = {}
    for key_node, _ in node.value:
        if key_node.tag == _MERGE_TAG:  # ``<<: *base``: construct_mapping merges it, and a
            continue                    # key given beside it overrides the merged one
        key = loader.construct_object(key_node, deep=deep)
        try:
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    "while reading a mapping", node.start_mark,
                    f"duplicate key {key!r} (first at line {seen[key] + 1})", key_node.start_mark)
        except TypeError:  # an unhashable key: let the constructor report it
            break
        seen[key] = key_node.start_mark.line
    return loader.construct_mapping(node, deep=deep)


_UniqueKeySafeLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG,
                                     _construct_unique_mapping)


def read_document(path, source: str | None = None, *, expected: str = "some content"):
    """Parse a ``.toml``, ``.yaml`` or ``.yml`` file into Python data.

    Parameters
    ----------
    path : str or os.PathLike   the file; its suffix (any case) picks the parser
    source : str or None        how messages name the file [default: ``str(path)``]
    expected : str              completes the message for an empty file,
                                ``<file>: the file is empty: expected <expected>``

    Returns
    -------
    The document: a dict for TOML; for YAML whatever the top level is (a dict, a list, a
    scalar, or None for a file of comments only).

    Raises
    ------
    DocumentError
        for an unsupported suffix, an unreadable or non-UTF-8 file (a UTF-8 byte-order mark
        is accepted), an empty file, a TOML or YAML syntax error (YAML with its line and
        column), a duplicate YAML key, or nesting too deep for the parser.
    """
    path = Path(path)
    source = str(path) if source is None else source
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise DocumentError(f"{source}: unsupported file type {suffix or '(no suffix)'!r}: "
                            f"use {', '.join(SUFFIXES)}")
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except OSError as exc:
        raise DocumentError(f"{source}: cannot read the file: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise DocumentError(f"{source}: not UTF-8 text (bad byte at offset {exc.start}): "
                            "save the file as UTF-8") from None
    if not text.strip():
        raise DocumentError(f"{source}: the file is empty: expected {expected}")
    try:
        if suffix == ".toml":
            return tomllib.loads(text)
        return yaml.load(text, Loader=_UniqueKeySafeLoader)  # a SafeLoader: no object tags
    except tomllib.TOMLDecodeError as exc:
        raise DocumentError(f"{source}: TOML syntax error: {exc}") from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise DocumentError(f"{source}: YAML error{where}: "
                            f"{exc.problem or exc.context or exc}") from None
    except yaml.YAMLError as exc:
        raise DocumentError(f"{source}: YAML error: {exc}") from None
    except RecursionError:
        raise DocumentError(f"{source}: the file is nested too deeply") from None


__all__ = ["SUFFIXES", "DocumentError", "read_document"]
