"""YAML loading that remembers where every key came from, and uniform config errors.

Every config problem is reported as ``FILE:LINE: key.path: what was wrong (expected ...)``,
one line per problem. Duplicate keys (which PyYAML would silently collapse) are errors.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ValidationError

KeyPath = tuple[str | int, ...]
M = TypeVar("M", bound=BaseModel)


class ConfigError(ValueError):
    """One or more config problems; ``str()`` is the full, human message."""

    def __init__(self, problems: Iterable[str]) -> None:
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))


@dataclass
class SourceMap:
    """Where each key path was written: file name and 1-based line."""

    path: str
    lines: dict[KeyPath, int] = field(default_factory=dict)

    def line_of(self, keypath: KeyPath) -> int | None:
        """Line of the deepest recorded prefix of ``keypath`` (a missing key -> its parent)."""
        for n in range(len(keypath), -1, -1):
            line = self.lines.get(tuple(keypath[:n]))
            if line is not None:
                return line
        return None

    def where(self, keypath: KeyPath) -> str:
        line = self.line_of(keypath)
        return f"{self.path}:{line}" if line is not None else self.path


def dotted(keypath: KeyPath) -> str:
    out = ""
    for part in keypath:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "(top level)"


def _construct(node: yaml.Node, keypath: KeyPath, smap: SourceMap, loader: yaml.SafeLoader) -> Any:
    if isinstance(node, yaml.MappingNode):
        out: dict[Any, Any] = {}
        for key_node, value_node in node.value:
            key = loader.construct_object(key_node, deep=True)
            if not isinstance(key, str | int):
                raise ConfigError(
                    [
                        f"{smap.path}:{key_node.start_mark.line + 1}: {dotted(keypath)}: "
                        f"key {key!r} is not a string"
                    ]
                )
            if key in out:
                raise ConfigError(
                    [
                        f"{smap.path}:{key_node.start_mark.line + 1}: {dotted((*keypath, key))}: "
                        "duplicate key (expected each key once)"
                    ]
                )
            child = (*keypath, key)
            smap.lines[child] = key_node.start_mark.line + 1
            out[key] = _construct(value_node, child, smap, loader)
        return out
    if isinstance(node, yaml.SequenceNode):
        items = []
        for i, item in enumerate(node.value):
            child = (*keypath, i)
            smap.lines[child] = item.start_mark.line + 1
            items.append(_construct(item, child, smap, loader))
        return items
    return loader.construct_object(node, deep=True)


def load_yaml(text: str, path: str) -> tuple[Any, SourceMap]:
    """Parse ``text`` (named ``path`` in messages) into plain data plus its source map."""
    smap = SourceMap(path)
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return {}, smap
        smap.lines[()] = node.start_mark.line + 1
        return _construct(node, (), smap, loader), smap
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark
        line = f":{mark.line + 1}" if mark is not None else ""
        raise ConfigError([f"{path}{line}: YAML syntax error: {exc.problem}"]) from exc
    except yaml.YAMLError as exc:
        raise ConfigError([f"{path}: YAML error: {exc}"]) from exc
    finally:
        loader.dispose()


def load_yaml_file(path: str | Path) -> tuple[Any, SourceMap]:
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError([f"{p}: cannot read config file: {exc.strerror or exc}"]) from exc
    except UnicodeDecodeError as exc:
        raise ConfigError([f"{p}: not UTF-8 text ({exc.reason})"]) from exc
    return load_yaml(text, str(p))


def _describe(err: dict[str, Any]) -> str:
    kind = err.get("type", "")
    msg = str(err.get("msg", "invalid"))
    if kind == "extra_forbidden":
        return "unknown key (not a valid option here)"
    if kind == "missing":
        return "required key is missing"
    got = err.get("input")
    if isinstance(got, dict | list):
        return f"{msg}"
    return f"{msg} (got {got!r})"


def validate(model: type[M], data: Any, smap: SourceMap, prefix: KeyPath = ()) -> M:
    """Validate ``data`` against ``model``; raise one ConfigError naming file, line and key."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        problems = []
        for err in exc.errors():
            loc = tuple(p for p in err["loc"] if isinstance(p, str | int))
            # pydantic appends the union member / tag name; keep only real key parts
            keypath = (*prefix, *_strip_union_tags(loc, data))
            problems.append(f"{smap.where(keypath)}: {dotted(keypath)}: {_describe(dict(err))}")
        raise ConfigError(problems) from None


def _strip_union_tags(loc: tuple[str | int, ...], data: Any) -> tuple[str | int, ...]:
    """Drop loc parts that are not keys of the data (pydantic's union/function tags)."""
    out: list[str | int] = []
    node = data
    for part in loc:
        is_key = isinstance(node, dict) and part in node
        is_index = isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node)
        if is_key or is_index:
            out.append(part)
            node = node[part]
        elif isinstance(node, dict | list):
            # a missing or extra key: keep it (it names the problem), stop descending
            if isinstance(node, dict) and isinstance(part, str) and not part[:1].isupper():
                out.append(part)
            node = None
        # else: a tag like 'function-after[...]' below a scalar; skip it
    return tuple(out)
