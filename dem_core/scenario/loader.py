"""Safe YAML loading that remembers where every key is (for error messages).

Only YAML's safe subset is accepted (no tags that construct objects): nothing in a
scenario can execute code.  :func:`load_text` returns the mapping and a table from key
path (a tuple of keys and list indices) to the 1-based line it was written on.
"""

from __future__ import annotations

from pathlib import Path

import yaml


class ScenarioError(ValueError):
    """A scenario cannot be used; the message names the file, line, key path and fix."""


_PLAIN_TAGS = {"tag:yaml.org,2002:map", "tag:yaml.org,2002:seq"}


def _construct(node, path, lines, loader):
    lines[path] = node.start_mark.line + 1
    if isinstance(node, yaml.MappingNode | yaml.SequenceNode) and node.tag not in _PLAIN_TAGS:
        raise ScenarioError(f"line {node.start_mark.line + 1}: tag {node.tag!r} is not allowed: "
                            "scenarios are plain YAML (mappings, lists, numbers, text)")
    if isinstance(node, yaml.MappingNode):
        out = {}
        for knode, vnode in node.value:
            key = loader.construct_object(knode, deep=True)
            if not isinstance(key, str | int) or isinstance(key, bool):
                raise ScenarioError(f"line {knode.start_mark.line + 1}: keys must be text (or an "
                                    f"index, as in contact_params), got {key!r}")
            if key in out:
                raise ScenarioError(f"line {knode.start_mark.line + 1}: key {'.'.join(map(str, path + (key,)))!r} "
                                    "appears twice")
            out[key] = _construct(vnode, path + (key,), lines, loader)
        return out
    if isinstance(node, yaml.SequenceNode):
        return [_construct(v, path + (k,), lines, loader) for k, v in enumerate(node.value)]
    return loader.construct_object(node, deep=True)


def load_text(text: str, source: str = "<string>") -> tuple[dict, dict]:
    """Parse scenario text; returns (mapping, {key path: line})."""
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            raise ScenarioError(f"{source}: the file is empty; a scenario is a YAML mapping "
                                "with at least 'particles', 'contacts' and 'stages'")
        lines: dict = {}
        data = _construct(node, (), lines, loader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{source}:{mark.line + 1}" if mark else source
        raise ScenarioError(f"{where}: not valid YAML ({getattr(exc, 'problem', exc)})") from None
    except ScenarioError as exc:
        raise ScenarioError(f"{source}: {exc}") from None
    finally:
        loader.dispose()
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: a scenario must be a YAML mapping of keys, got "
                            f"{type(data).__name__}")
    return data, lines


def load_file(path: str | Path) -> tuple[dict, dict]:
    p = Path(path)
    if not p.is_file():
        raise ScenarioError(f"{p}: no such scenario file")
    return load_text(p.read_text(encoding="utf-8"), str(p))


def parse_override(item: str) -> tuple[list, object]:
    """``a.b.0.c=value`` -> (['a', 'b', 0, 'c'], value parsed as YAML)."""
    if "=" not in item:
        raise ScenarioError(f"--set {item!r}: write KEY.PATH=VALUE, e.g. stages.0.steps=1000")
    key, value = item.split("=", 1)
    parts: list = [int(k) if k.isdigit() else k for k in key.strip().split(".")]
    if any(p == "" for p in parts):
        raise ScenarioError(f"--set {item!r}: empty key in the path")
    try:
        parsed = yaml.safe_load(value)
    except yaml.YAMLError:
        parsed = value
    return parts, parsed


def apply_overrides(data: dict, overrides: list[str]) -> dict:
    """Apply ``--set`` overrides to the mapping (before validation, so they get the same
    checks as the file)."""
    for item in overrides:
        parts, value = parse_override(item)
        node = data
        for depth, k in enumerate(parts[:-1]):
            where = ".".join(map(str, parts[: depth + 1]))
            if isinstance(node, list):
                if not isinstance(k, int) or k >= len(node):
                    raise ScenarioError(f"--set {item!r}: {where!r} is not an index of a list "
                                        f"of {len(node)}")
                node = node[k]
            elif isinstance(node, dict):
                node = node.setdefault(k, {})
            else:
                raise ScenarioError(f"--set {item!r}: {where!r} is a value, not a mapping or list")
        last = parts[-1]
        if isinstance(node, list):
            if not isinstance(last, int) or last >= len(node):
                raise ScenarioError(f"--set {item!r}: index {last} is out of range")
            node[last] = value
        elif isinstance(node, dict):
            node[last] = value
        else:
            raise ScenarioError(f"--set {item!r}: cannot set a key inside a value")
    return data
