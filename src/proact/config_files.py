"""Reading the files users write (workspaces, cohorts, study configs): YAML or JSON.

Every such file is read by :func:`read_mapping_file`. A key given twice in one mapping is an
error naming the file, the line and the key (YAML and JSON parsers otherwise keep the last value
silently, so a typo'd copy-and-paste would override a setting without anyone noticing).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import yaml

from proact.errors import ConfigError

__all__ = ["DuplicateKeyError", "loads_json_strict", "loads_yaml_strict", "read_mapping_file"]


class DuplicateKeyError(ConfigError):
    """A mapping in a YAML/JSON file has the same key twice."""


class _StrictSafeLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses duplicate mapping keys (merge keys ``<<`` excepted)."""


def _construct_mapping(
    loader: _StrictSafeLoader, node: yaml.MappingNode, deep: bool = False
) -> dict:
    seen: dict[Any, int] = {}
    for key_node, _ in node.value:  # the keys written in this mapping (before `<<` merges)
        if key_node.tag == "tag:yaml.org,2002:merge":
            continue  # `<<: *anchor`: explicit keys may override merged ones, as YAML intends
        key = loader.construct_object(key_node, deep=True)
        try:
            hash(key)
        except TypeError:
            continue  # SafeLoader reports unhashable keys itself
        line = key_node.start_mark.line + 1
        if key in seen:
            raise DuplicateKeyError(
                f"line {line}: duplicate key {key!r} (first given on line {seen[key]}); "
                "each key may appear once per mapping"
            )
        seen[key] = line
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


_StrictSafeLoader.add_constructor(
    yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping
)


def loads_yaml_strict(text: str) -> Any:
    """``yaml.safe_load`` that raises :class:`DuplicateKeyError` on a repeated key."""
    return yaml.load(text, Loader=_StrictSafeLoader)


def _pairs_hook(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise DuplicateKeyError(f"duplicate key {key!r}; each key may appear once per object")
        out[key] = value
    return out


def loads_json_strict(text: str) -> Any:
    """``json.loads`` that raises :class:`DuplicateKeyError` on a repeated key."""
    return json.loads(text, object_pairs_hook=_pairs_hook)


def read_mapping_file(path: str | Path, kind: str) -> Any:
    """The parsed content of a YAML (``.yaml``/``.yml``) or JSON (``.json``) file.

    Errors name the file and the `kind` of file expected (e.g. "workspace file"); a duplicate key
    is an error naming the file, the key (and for YAML the line); validating the content is the
    caller's job.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: {kind} not found")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: {kind} is not UTF-8 text ({exc})") from None
    try:
        if path.suffix.lower() == ".json":
            return loads_json_strict(text)
        return loads_yaml_strict(text)  # YAML is a superset of JSON, so other suffixes parse either
    except DuplicateKeyError as exc:
        raise ConfigError(f"{path}: {kind}: {exc}") from None
    except json.JSONDecodeError as exc:
        raise ConfigError(
            f"{path}: line {exc.lineno}, column {exc.colno}: not valid JSON, "
            f"cannot parse: {exc.msg}"
        ) from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        what = "; ".join(x for x in (exc.context, exc.problem) if x)
        raise ConfigError(f"{path}: {where}not valid YAML/JSON, cannot parse: {what}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(
            f"{path}: not valid YAML/JSON, cannot parse: {' '.join(str(exc).split())}"
        ) from None
