"""Safe YAML loading that remembers where every key is (for error messages).

Only YAML's safe subset is accepted (no tags that construct objects): nothing in a
scenario can execute code.  :func:`load_text` returns the mapping and a table from key
path (a tuple of keys and list indices) to the 1-based line it was written on.

What a file may be, checked before it is parsed (each refusal names the file and, where
there is one, the line): UTF-8 text (a UTF-8 byte-order mark is accepted; UTF-16/32,
Latin-1 and binary files are refused with the fix), at most :data:`MAX_BYTES`; at most
:data:`MAX_VALUES` values added by YAML aliases (``*name``), so an "alias bomb"
is refused at once instead of expanding for ever; nested at most :data:`MAX_DEPTH`
levels.
"""

from __future__ import annotations

import codecs
from pathlib import Path

import yaml

from dem_core.errors import InputError


class ScenarioError(InputError):
    """A scenario cannot be used; the message names the file, line, key path and fix."""


#: largest scenario, calibration or parameter file [bytes]
MAX_BYTES = 16 * 1024 * 1024
#: most values (mappings, lists and scalars) that YAML aliases may add to a file
MAX_VALUES = 200_000
#: most values of a file written out (the 16 MiB size cap comes first in practice)
MAX_PLAIN_VALUES = 5_000_000
#: deepest nesting of mappings and lists
MAX_DEPTH = 64

_PLAIN_TAGS = {"tag:yaml.org,2002:map", "tag:yaml.org,2002:seq"}


def decode_text(data: bytes, source: str, what: str = "scenario", content: str = "YAML text") -> str:
    """The text of a file's bytes, or :class:`ScenarioError` saying what the file is and
    how to save it instead (UTF-8)."""
    for bom, name in ((codecs.BOM_UTF32_LE, "UTF-32"), (codecs.BOM_UTF32_BE, "UTF-32"),
                      (codecs.BOM_UTF16_LE, "UTF-16"), (codecs.BOM_UTF16_BE, "UTF-16")):
        if data.startswith(bom):
            raise ScenarioError(f"{source}: the {what} file is saved as {name}; save it as "
                                "UTF-8 text (in most editors: Save As, encoding UTF-8)")
    if b"\x00" in data[:65536]:
        raise ScenarioError(f"{source}: this is a binary file, not a {what} file ({content})")
    if data.startswith(codecs.BOM_UTF8):
        data = data[len(codecs.BOM_UTF8):]
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise ScenarioError(
            f"{source}:{line}: the {what} file is not UTF-8 text (byte 0x{data[exc.start]:02x} "
            f"on line {line}; it may be Latin-1 or Windows-1252); save it as UTF-8") from None


def check_regular_file(p: Path, what: str, kind: str = "") -> None:
    """:class:`ScenarioError` unless ``p`` is a regular file (a folder, a device, a broken
    or looping link, or nothing, each said as it is)."""
    import os

    if p.is_dir():
        raise ScenarioError(f"{p}: is a folder; give the {what} file{f' ({kind})' if kind else ''} itself")
    try:
        exists = p.exists()
    except OSError:
        exists = False
    if not exists:
        if os.path.lexists(p):
            raise ScenarioError(f"{p}: a link that leads nowhere (broken, or a loop of links); "
                                f"give the {what} file itself")
        raise ScenarioError(f"{p}: no such {what} file")
    if not p.is_file():
        raise ScenarioError(f"{p}: not a regular file (a device or a pipe); give the {what} "
                            "file itself")


def read_text_file(path: str | Path, what: str = "scenario") -> str:
    """Read a YAML text file with the checks of the module doc."""
    p = Path(path)
    check_regular_file(p, what, "YAML")
    try:
        size = p.stat().st_size
        if size > MAX_BYTES:
            raise ScenarioError(f"{p}: the {what} file is {size / 1e6:.1f} MB; a {what} is a "
                                f"short YAML text (at most {MAX_BYTES // 2**20} MiB): large "
                                "particle data belong in a particle file (kind: file)")
        data = p.read_bytes()
    except OSError as exc:
        raise ScenarioError(f"{p}: cannot read the {what} file ({exc.strerror or exc})") from None
    return decode_text(data, str(p), what)


class _Budget:
    """Counts the values built from one document: all of them, and those built again
    through an alias (a node met a second time, or inside one)."""

    def __init__(self):
        self.values = 0
        self.aliased = 0
        self.seen: set[int] = set()


def _where(path) -> str:
    return ".".join(map(str, path)) or "(top level)"


def _construct(node, path, lines, loader, budget: _Budget, above=(), again=False):
    budget.values += 1
    if isinstance(node, yaml.MappingNode | yaml.SequenceNode):
        if id(node) in above:
            raise ScenarioError(f"line {node.start_mark.line + 1}: {_where(path[:4])}: an alias "
                                "refers to a block that contains it (a recursive alias): write "
                                "the values out")
        above = above + (id(node),)
        again = again or id(node) in budget.seen
        budget.seen.add(id(node))
    if again:
        budget.aliased += 1
    if budget.aliased > MAX_VALUES:
        raise ScenarioError(f"line {node.start_mark.line + 1}: YAML aliases (*name) expand the "
                            f"document by more than {MAX_VALUES} values (an alias bomb?): write "
                            "the values out")
    if budget.values > MAX_PLAIN_VALUES:
        raise ScenarioError(f"line {node.start_mark.line + 1}: the document holds more than "
                            f"{MAX_PLAIN_VALUES} values: large particle data belong in a "
                            "particle file (kind: file)")
    if len(path) > MAX_DEPTH:
        raise ScenarioError(f"line {node.start_mark.line + 1}: {_where(path[:4])}...: nested "
                            f"deeper than {MAX_DEPTH} levels")
    lines.setdefault(path, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode | yaml.SequenceNode) and node.tag not in _PLAIN_TAGS:
        raise ScenarioError(f"line {node.start_mark.line + 1}: not valid YAML here: tag "
                            f"{node.tag!r} is not allowed (plain YAML only: mappings, lists, "
                            "numbers, text)")
    if isinstance(node, yaml.MappingNode):
        out = {}
        for knode, vnode in node.value:
            if not isinstance(knode, yaml.ScalarNode):
                raise ScenarioError(f"line {knode.start_mark.line + 1}: {_where(path)}: a key "
                                    "must be a word or an index, not a mapping or a list")
            key = loader.construct_object(knode, deep=True)
            if not isinstance(key, str | int) or isinstance(key, bool):
                raise ScenarioError(f"line {knode.start_mark.line + 1}: keys must be text (or an "
                                    f"index, as in contact_params), got {key!r}")
            if key in out:
                raise ScenarioError(f"line {knode.start_mark.line + 1}: key {_where(path + (key,))!r} "
                                    "appears twice")
            out[key] = _construct(vnode, path + (key,), lines, loader, budget, above, again)
        return out
    if isinstance(node, yaml.SequenceNode):
        return [_construct(v, path + (k,), lines, loader, budget, above, again)
                for k, v in enumerate(node.value)]
    return loader.construct_object(node, deep=True)


def _parse(text: str, source: str):
    """(value, lines) of one YAML document; ``None`` for an empty one."""
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None, {}
        lines: dict = {}
        return _construct(node, (), lines, loader, _Budget()), lines
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{source}:{mark.line + 1}" if mark else source
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ScenarioError(f"{where}: not valid YAML ({problem})") from None
    except RecursionError:
        raise ScenarioError(f"{source}: nested too deeply to be a scenario (at most "
                            f"{MAX_DEPTH} levels)") from None
    except ScenarioError as exc:
        msg = str(exc)
        if msg.startswith("line "):  # "line N: ..." from _construct
            n, rest = msg[5:].split(":", 1)
            raise ScenarioError(f"{source}:{n}:{rest}") from None
        raise ScenarioError(f"{source}: {msg}") from None
    finally:
        loader.dispose()


def load_text(text: str, source: str = "<string>", what: str = "scenario") -> tuple[dict, dict]:
    """Parse scenario text; returns (mapping, {key path: line})."""
    data, lines = _parse(text, source)
    if data is None:
        raise ScenarioError(f"{source}: the file is empty; a {what} is a YAML mapping of keys"
                            + (" with at least 'particles', 'contacts' and 'stages'"
                               if what == "scenario" else ""))
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: a {what} must be a YAML mapping of keys (key: value "
                            f"lines), got {type(data).__name__}")
    return data, lines


def load_file(path: str | Path, what: str = "scenario") -> tuple[dict, dict]:
    p = Path(path)
    return load_text(read_text_file(p, what), str(p), what)


def parse_override(item: str) -> tuple[list, object]:
    """``a.b.0.c=value`` -> (['a', 'b', 0, 'c'], value parsed as YAML)."""
    if "=" not in item:
        raise ScenarioError(f"--set {item!r}: write KEY.PATH=VALUE, e.g. stages.0.steps=1000")
    key, value = item.split("=", 1)
    if "[" in key or "]" in key:
        dotted = key.replace("[", ".").replace("]", "").strip(".")
        raise ScenarioError(f"--set {item!r}: list indices are dotted, not bracketed: write "
                            f"{dotted}={value}")
    parts: list = [int(k) if k.isdigit() else k for k in key.strip().split(".")]
    if any(p == "" for p in parts):
        raise ScenarioError(f"--set {item!r}: empty key in the path; write KEY.PATH=VALUE, "
                            "e.g. stages.0.steps=1000")
    try:
        parsed, _ = _parse(value, f"--set {item!r}")
    except ScenarioError as exc:
        if "not valid YAML" not in str(exc):
            raise
        parsed = value  # plain text that YAML cannot read (kept as text)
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
                                        f"of {len(node)} (indices 0..{len(node) - 1})")
                node = node[k]
            elif isinstance(node, dict):
                if node.get(k) is None:
                    node[k] = {}
                node = node[k]
            else:
                raise ScenarioError(f"--set {item!r}: {where!r} is a value, not a mapping or list")
        last = parts[-1]
        if isinstance(node, list):
            if not isinstance(last, int) or last >= len(node):
                raise ScenarioError(f"--set {item!r}: index {last} is out of range (the list "
                                    f"has {len(node)} entries)")
            node[last] = value
        elif isinstance(node, dict):
            node[last] = value
        else:
            raise ScenarioError(f"--set {item!r}: {'.'.join(map(str, parts[:-1]))!r} is a value, "
                                "not a mapping or list: a key cannot be set inside it")
    return data
