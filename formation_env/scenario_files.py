"""Reading scenario YAML files strictly: UTF-8 (or UTF-16/32 with a byte-order mark), no duplicate
keys, bounded nesting, and every failure a :class:`~formation_env.errors.ScenarioFileError` that
names the file (and the line where one is known)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from formation_env.errors import ScenarioFileError
from formation_env.scenario_checks import MAX_NESTING


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader that rejects duplicate mapping keys (PyYAML silently keeps the last one)."""


def _construct_mapping(loader: _StrictLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    seen: dict[Any, Any] = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            mark = key_node.start_mark
            raise ScenarioFileError(
                f"duplicate key {key!r} in {mark.name} at line {mark.line + 1}, column {mark.column + 1}"
            )
        seen[key] = True
    return loader.construct_mapping(node, deep=deep)


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


_BOMS = ((b"\x00\x00\xfe\xff", "utf-32-be"), (b"\xff\xfe\x00\x00", "utf-32-le"), (b"\xef\xbb\xbf", "utf-8-sig"),
         (b"\xfe\xff", "utf-16-be"), (b"\xff\xfe", "utf-16-le"))


def _decode(raw: bytes, path: Path) -> str:
    """Text of a YAML file: UTF-8, or UTF-16/32 with a byte-order mark (the encodings YAML allows)."""
    encoding = next((enc for bom, enc in _BOMS if raw.startswith(bom)), "utf-8")
    body = raw[3:] if encoding == "utf-8-sig" else raw[2:] if encoding.startswith("utf-16") else raw
    body = raw[4:] if encoding.startswith("utf-32") else body
    try:
        return body.decode(encoding.replace("-sig", ""))
    except UnicodeDecodeError as exc:
        line = body[: exc.start].count(b"\n") + 1
        raise ScenarioFileError(
            f"scenario file {str(path)!r} is not valid {encoding.replace('-sig', '').upper()} text (byte "
            f"{body[exc.start:exc.start + 1]!r} at line {line}, byte offset {exc.start}); save it as UTF-8"
        ) from None


def read_yaml(path: str | Path) -> dict[str, Any]:
    """Read a scenario YAML file into a mapping (strict: duplicate keys and empty files are errors).

    The file must be UTF-8 (UTF-16/32 with a byte-order mark are read too) and nest at most
    :data:`~formation_env.MAX_NESTING` levels deep.
    """
    if str(path) == "":
        raise ScenarioFileError("scenario path is empty")
    path = Path(path)
    if path.is_dir():
        raise ScenarioFileError(f"scenario path {str(path)!r} is a directory, not a YAML file")
    if not path.is_file():
        raise ScenarioFileError(f"scenario file {str(path)!r} does not exist")
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ScenarioFileError(f"cannot read scenario file {str(path)!r}: {exc.strerror or exc}") from None
    text = _decode(raw, path)
    loader = _StrictLoader(text)
    loader.name = str(path)  # marks (syntax errors, duplicate keys) name the file
    try:
        data = loader.get_single_data()
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        raise ScenarioFileError(f"YAML syntax error in {str(path)!r}{at}: {exc}") from exc
    except RecursionError:
        raise ScenarioFileError(
            f"scenario file {str(path)!r} nests too deeply (at most {MAX_NESTING} levels)"
        ) from None
    finally:
        loader.dispose()
    if not isinstance(data, dict):
        raise ScenarioFileError(
            f"scenario file {str(path)!r} must hold a mapping at top level, got {type(data).__name__}"
        )
    return data
