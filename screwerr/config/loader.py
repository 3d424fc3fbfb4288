"""Reading a config file: YAML with line numbers, ``--set`` overrides, validation.

Every problem becomes one :class:`~screwerr.errors.ConfigError` naming the file, the key
path (dotted, as ``--set`` writes it), the YAML line where known, what was expected and
what came, e.g.::

    configs/puma.yaml, key 'tolerances.0.params.a', line 14: expected a length like
    '0.05 mm' (units: mm, um, m, cm, in), got '0.1 deg' (an angle)
"""

from __future__ import annotations

import copy
import os
import re
import stat
from pathlib import Path
from typing import Any, Mapping, Sequence

import yaml
from pydantic import ValidationError

from screwerr.errors import ConfigError, ScrewerrError
from screwerr.maths.units import describe
from screwerr.config._fields import ERROR_TYPE, did_you_mean
from screwerr.config.schema import Config

__all__ = ["load_config", "validate_config", "parse_override", "apply_overrides",
           "config_json_schema", "read_yaml", "MAX_CONFIG_BYTES", "MAX_NODES", "MAX_DEPTH"]

_MAX_EXTRA = 4          # further problems listed after the first one
# parts of a config validated against its mechanism: not reported when the mechanism fails
_AFTER_MECHANISM = {("tolerances",), ("trajectory",)}


# -- public -----------------------------------------------------------------------------------
def load_config(path: str | Path, overrides: Sequence[str] = ()) -> Config:
    """Read, override and validate a config file; raises :class:`ConfigError`.

    ``overrides``: ``KEY=VALUE`` strings as given to ``--set``; KEY is a dotted path with
    integer list indices (``tolerances.0.value``), VALUE is parsed as YAML.
    """
    file = str(path)
    data, lines = read_yaml(path)
    data, overridden = apply_overrides(data, overrides, file=file)
    return validate_config(data, source_path=Path(path), file=file, lines=lines,
                           overridden=overridden)


def validate_config(data: Mapping[str, Any], *, source_path: str | Path | None = None,
                    base_dir: str | Path | None = None, file: str | None = None,
                    lines: Mapping[tuple, int] | None = None,
                    overridden: Mapping[tuple, str] | None = None) -> Config:
    """Validate config data (a mapping, e.g. a sweep point); raises :class:`ConfigError`.

    ``source_path`` names the file (default name, base of relative paths) and ``lines``
    maps key paths to YAML lines; ``overridden`` maps key paths set by ``--set`` to the
    override text (their lines in the file no longer apply).
    """
    file = file if file is not None else (str(source_path) if source_path else None)
    if not isinstance(data, dict):
        raise ConfigError(f"expected a mapping of keys at the top (name:, units:, "
                          f"mechanism:, ...), got {describe(data)}", file=file)
    context = {"source_path": Path(source_path) if source_path is not None else None,
               "base_dir": Path(base_dir) if base_dir is not None else None}
    try:
        cfg = Config.model_validate(data, context=context)
        cfg._lines = {k: v for k, v in (lines or {}).items()
                      if k not in (overridden or {})}
        return cfg
    except ValidationError as exc:
        raise _translate(exc, data, file, lines or {}, overridden or {}) from None
    except ConfigError as exc:
        raise exc.located(file=file) from None
    except ScrewerrError as exc:
        raise ConfigError(str(exc), file=file) from None


def config_json_schema() -> dict:
    """JSON Schema (draft 2020-12) of the config file as written (the input form), with
    the loader's constraints (minimums, enums, the fit and check patterns) and plain
    descriptions in the config's units (:mod:`screwerr.config.json_schema`)."""
    from screwerr.config.json_schema import annotate

    schema = annotate(Config.model_json_schema(mode="validation"))
    out = {"$schema": "https://json-schema.org/draft/2020-12/schema",
           "$id": "https://screwerr.invalid/config.schema.json",
           "title": "screwerr config",
           "description": "A screwerr Monte Carlo tolerance analysis config (YAML). Bare "
                          "numbers take the units under units:; any quantity may carry its "
                          "own unit as a string, like '0.05 mm' or '30 arcsec'."}
    schema.pop("title", None)
    schema.pop("description", None)
    out.update(schema)
    return out


def read_yaml(path: str | Path) -> tuple[dict, dict[tuple, int]]:
    """The top-level mapping of a YAML file and the line of every key and list item.

    Hostile input is refused before it costs time or memory: a file that is not a
    regular file (a directory, ``/dev/zero``, a FIFO) or larger than
    :data:`MAX_CONFIG_BYTES`, control characters (NUL), nesting deeper than
    :data:`MAX_DEPTH`, more than :data:`MAX_NODES` values (counting what aliases
    repeat: a "billion laughs" alias bomb), recursive aliases, duplicate keys and two
    ``<<`` merge keys in one mapping.
    """
    file = str(path)
    text = _read_text(Path(path), file)
    try:
        node, data, lines = _load(text)
    except _Refused as exc:
        raise ConfigError(exc.message, file=file, path=_dotted(exc.path) or None,
                          line=exc.line) from None
    if node is None or data is None:
        raise ConfigError("the file is empty; expected a mapping with at least mechanism: "
                          "and trajectory:", file=file)
    if not isinstance(data, dict):
        raise ConfigError(f"expected a mapping of keys at the top (name:, units:, "
                          f"mechanism:, ...), got {describe(data)}", file=file,
                          line=node.start_mark.line + 1)
    return data, lines


def parse_override(text: str, *, file: str | None = None) -> tuple[tuple, Any]:
    """``"a.b.0=VALUE"`` -> (``("a", "b", "0")``, the YAML value)."""
    if not isinstance(text, str) or "=" not in text:
        raise ConfigError(f"bad --set {text!r}: expected KEY=VALUE, like "
                          f"sampling.samples=2000", file=file)
    key, _, value_text = text.partition("=")
    key = key.strip()
    parts = tuple(key.split("."))
    if not key or any(not p for p in parts):
        raise ConfigError(f"bad --set '{text}': expected KEY=VALUE with a dotted KEY like "
                          f"tolerances.0.value", file=file)
    try:
        value = _load(value_text)[1] if value_text.strip() else None
    except _Refused as exc:
        problem = exc.message.removeprefix("not valid YAML: ")
        raise ConfigError(f"bad --set '{text}': the value is not valid YAML ({problem})",
                          file=file, path=key) from None
    return parts, value


def apply_overrides(data: dict, overrides: Sequence[str], *,
                    file: str | None = None) -> tuple[dict, dict[tuple, str]]:
    """A copy of ``data`` with ``--set`` overrides applied, and the paths they set.

    A missing intermediate mapping is created; a list index must exist; a path through
    a scalar is an error.  The paths use ints for list indices.
    """
    data = copy.deepcopy(data)
    done: dict[tuple, str] = {}
    for text in overrides:
        parts, value = parse_override(text, file=file)
        key = ".".join(parts)
        node: Any = data
        path: list = []
        for i, part in enumerate(parts):
            last = i == len(parts) - 1
            where = ".".join(str(p) for p in path) or "the top level"
            if isinstance(node, dict):
                k: Any = part
                if k not in node and _int(part) is not None and _int(part) in node:
                    k = _int(part)
                path.append(k)
                if last:
                    node[k] = value
                else:
                    if k not in node or node[k] is None:
                        node[k] = {}
                    node = node[k]
            elif isinstance(node, list):
                idx = _int(part)
                if idx is None:
                    raise ConfigError(f"bad --set '{text}': '{where}' is a list; expected "
                                      f"an index 0..{len(node) - 1}, got '{part}'",
                                      file=file, path=key)
                if not 0 <= idx < len(node):
                    raise ConfigError(f"bad --set '{text}': list index {idx} is out of "
                                      f"range ('{where}' has {len(node)} "
                                      f"entr{'y' if len(node) == 1 else 'ies'})",
                                      file=file, path=key)
                path.append(idx)
                if last:
                    node[idx] = value
                else:
                    if node[idx] is None:
                        node[idx] = {}
                    node = node[idx]
            else:
                raise ConfigError(f"bad --set '{text}': '{where}' is {describe(node)}, not a "
                                  f"mapping or a list, so it has no key '{part}'",
                                  file=file, path=key)
        done[tuple(path)] = text
    return data, done


# -- reading YAML safely -------------------------------------------------------------------------
MAX_CONFIG_BYTES = 8 * 1024 * 1024
"""The largest config file read (8 MiB): configs are kilobytes; long trajectories belong
in a CSV or Parquet file (``trajectory: {kind: file}``)."""
MAX_NODES = 100_000
"""The most values (scalars, lists, mappings) a config may hold, counting every repeat
an alias (``*name``) makes: an alias bomb is refused before it is expanded."""
MAX_DEPTH = 64
"""The deepest nesting of lists and mappings (through aliases too)."""

# what PyYAML refuses in a stream (its Reader's NON_PRINTABLE), found here first so
# the message names the line and column
_NON_PRINTABLE = re.compile("[^\x09\x0A\x0D\x20-\x7E\x85\xA0-\uD7FF\uE000-\uFFFD"
                            "\U00010000-\U0010ffff]")
_FILE_TYPES = ((stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISCHR, "a character device"),
               (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


class _Refused(Exception):
    """A problem of the YAML text: message, key path (tuple) and 1-based line."""

    def __init__(self, message: str, path: Sequence = (), line: int | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.path = tuple(path)
        self.line = line


def _read_text(p: Path, file: str) -> str:
    """The file's text: a regular file of at most MAX_CONFIG_BYTES in UTF-8 (checked
    with ``stat`` first, then on the open file; at most that many bytes are read)."""
    try:
        st = os.stat(p)
    except (FileNotFoundError, NotADirectoryError):
        raise ConfigError(f"config file not found: {p.absolute()}", file=file) from None
    except OSError as exc:
        raise ConfigError(f"cannot read the file: {exc.strerror or exc}", file=file) from None
    _check_file_type(st, file)
    try:
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
    except IsADirectoryError:
        raise ConfigError("is a directory, not a config file", file=file) from None
    except OSError as exc:
        raise ConfigError(f"cannot read the file: {exc.strerror or exc}", file=file) from None
    with os.fdopen(fd, "rb") as f:
        _check_file_type(os.fstat(f.fileno()), file)          # the file opened is one too
        try:
            raw = f.read(MAX_CONFIG_BYTES + 1)
        except OSError as exc:
            raise ConfigError(f"cannot read the file: {exc.strerror or exc}",
                              file=file) from None
    if len(raw) > MAX_CONFIG_BYTES:
        raise ConfigError(_too_large(None), file=file)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise ConfigError(f"not a text file (expected UTF-8 YAML; byte "
                          f"0x{raw[exc.start]:02x} is not UTF-8)", file=file,
                          line=line) from None
    m = _NON_PRINTABLE.search(text)
    if m:
        line = text.count("\n", 0, m.start()) + 1
        column = m.start() - (text.rfind("\n", 0, m.start()) + 1) + 1
        code = ord(m.group())
        what = "a NUL byte (U+0000)" if code == 0 else f"the control character U+{code:04X}"
        raise ConfigError(f"not valid YAML: {what} at column {column}; expected UTF-8 text "
                          f"without control characters (is this a binary file?)",
                          file=file, line=line)
    return text


def _check_file_type(st: os.stat_result, file: str) -> None:
    if stat.S_ISDIR(st.st_mode):
        raise ConfigError("is a directory, not a config file", file=file)
    if not stat.S_ISREG(st.st_mode):
        what = next((name for test, name in _FILE_TYPES if test(st.st_mode)),
                    "not a regular file")
        raise ConfigError(f"is {what}, not a regular file; expected a YAML config file",
                          file=file)
    if st.st_size > MAX_CONFIG_BYTES:
        raise ConfigError(_too_large(st.st_size), file=file)


def _too_large(size: int | None) -> str:
    got = f"{size:,} bytes" if size is not None else "more than that"
    return (f"the file is too large for a config: at most {MAX_CONFIG_BYTES:,} bytes "
            f"({MAX_CONFIG_BYTES // 2**20} MiB) are read, got {got}; put long trajectories "
            f"in a CSV or Parquet file (trajectory: {{kind: file, path: ...}})")


try:                    # libyaml's parser (the same events, several times faster)
    from yaml._yaml import CParser as _CParser
except ImportError:     # pragma: no cover - PyYAML built without libyaml
    _CParser = None
_BASES = ((yaml.composer.Composer, _CParser, yaml.constructor.SafeConstructor,
           yaml.resolver.Resolver) if _CParser is not None else (yaml.SafeLoader,))


class _Loader(*_BASES):  # type: ignore[misc]
    """PyYAML's safe loader (its composer, constructor and resolver; libyaml's parser
    where present), counting nodes and depth as it composes (refused early), the key path
    of each node kept for messages, and constructor errors with their line."""

    def __init__(self, stream: str) -> None:
        if _CParser is not None:
            _CParser.__init__(self, stream)
            yaml.composer.Composer.__init__(self)
            yaml.constructor.SafeConstructor.__init__(self)
            yaml.resolver.Resolver.__init__(self)
        else:                                           # pragma: no cover
            yaml.SafeLoader.__init__(self, stream)
        self.n_nodes = 0
        self.depth = 0
        self.path: list = []
        self.aliases: list[tuple[tuple, str, int]] = []   # (path, anchor, line)

    def compose_node(self, parent, index):
        self.n_nodes += 1
        step = (index.value if isinstance(index, yaml.ScalarNode) else
                "?" if isinstance(index, yaml.Node) else index)      # None: a mapping key
        if step is not None:
            self.path.append(step)
        try:
            if self.n_nodes > MAX_NODES or self.depth >= MAX_DEPTH:
                line = self.peek_event().start_mark.line + 1
                if self.depth >= MAX_DEPTH:
                    raise _Refused(f"nested more than {MAX_DEPTH} levels deep; expected a "
                                   f"config of a few levels of mappings and lists",
                                   self.path[:8] + (["..."] if len(self.path) > 8 else []),
                                   line)
                raise _Refused(_too_many(), self.path, line)
            if self.check_event(yaml.AliasEvent):
                event = self.peek_event()
                self.aliases.append((tuple(self.path), event.anchor,
                                     event.start_mark.line + 1))
            self.depth += 1
            try:
                return super().compose_node(parent, index)
            finally:
                self.depth -= 1
        finally:
            if step is not None:
                self.path.pop()

    def construct_object(self, node, deep=False):
        try:
            return super().construct_object(node, deep)
        except (ValueError, OverflowError, TypeError, AttributeError, IndexError,
                KeyError) as exc:   # a bad date, an int too long, '!!int ""' ...
            why = f" as {node.tag.rsplit(':', 1)[-1]}" if node.tag.startswith(
                "tag:yaml.org,2002:") else ""
            raise yaml.constructor.ConstructorError(
                None, None, f"cannot read the value {_short(node)}{why}"
                            f"{f' ({exc})' if isinstance(exc, ValueError) else ''}",
                node.start_mark) from None


def _short(node) -> str:
    if isinstance(node, yaml.ScalarNode):
        v = node.value
        return repr(v if len(v) <= 40 else v[:37] + "...")
    return "here"


def _too_many() -> str:
    return (f"holds more than {MAX_NODES:,} values; expected a config (long trajectories "
            f"belong in a CSV or Parquet file)")


def _load(text: str) -> tuple[Any, Any, dict[tuple, int]]:
    """``(root node, data, lines)`` of a YAML text; raises :class:`_Refused`."""
    try:
        loader = _Loader(text)
    except yaml.YAMLError as exc:                      # the reader: bad characters
        raise _Refused(f"not valid YAML: {getattr(exc, 'reason', None) or exc}") from None
    try:
        node = loader.get_single_node()
        if node is None:
            return None, None, {}
        _check_expansion(node, loader.aliases)
        lines: dict[tuple, int] = {}
        _walk(loader, node, (), lines, set())
        data = loader.construct_document(node)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        what = exc.problem or "syntax error"
        if "maximum nesting depth" in what:             # libyaml's own limit, met first
            raise _Refused(f"nested more than {MAX_DEPTH} levels deep; expected a config of "
                           f"a few levels of mappings and lists",
                           line=mark.line + 1 if mark else None) from None
        if exc.context:
            where = (f", from line {exc.context_mark.line + 1}"
                     if exc.context_mark and mark and exc.context_mark.line != mark.line
                     else "")
            what += f" ({exc.context}{where})"
        raise _Refused(f"not valid YAML: {what}",
                       line=mark.line + 1 if mark else None) from None
    except yaml.YAMLError as exc:
        raise _Refused(f"not valid YAML: {exc}") from None
    finally:
        loader.dispose()
    return node, data, lines


def _children(node) -> list:
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    return []


def _check_expansion(root, aliases: list[tuple[tuple, str, int]]) -> None:
    """Refuse what aliases would expand too far: more than MAX_NODES values, more than
    MAX_DEPTH levels, or a node that contains itself.  Each node is visited once (the
    node graph is shared where aliases point), so a bomb costs no more than its text."""
    if not aliases:
        return                          # no sharing: the composer's counts are the truth
    cap = MAX_NODES + 1
    size: dict[int, int] = {}           # id -> expanded values (capped), -1 while open
    depth: dict[int, int] = {}
    stack: list = [(root, False)]
    while stack:
        node, done = stack.pop()
        nid = id(node)
        kids = _children(node)
        if done:
            size[nid] = min(cap, 1 + sum(size[id(k)] for k in kids))
            depth[nid] = 1 + max((depth[id(k)] for k in kids), default=0) if kids else 0
            continue
        if nid in size:
            if size[nid] < 0:
                _refuse_recursive(root, node, aliases)
            continue
        size[nid] = -1
        stack.append((node, True))
        for k in kids:
            if size.get(id(k)) == -1:
                _refuse_recursive(root, k, aliases)
            if id(k) not in size:
                stack.append((k, False))
    if size[id(root)] >= cap:
        path, line = _blame(root, size, lambda n: size[id(n)] >= cap)
        raise _Refused(f"YAML aliases (*name) expand this to more than {MAX_NODES:,} values "
                       f"({_alias_note(aliases, path)}); expected aliases that repeat small "
                       f"parts (an alias bomb is refused)", path, line)
    if depth[id(root)] > MAX_DEPTH:
        path, line = _blame(root, size, None, by_depth=depth)
        raise _Refused(f"YAML aliases (*name) nest this more than {MAX_DEPTH} levels deep "
                       f"({_alias_note(aliases, path)}); expected a config of a few levels "
                       f"of mappings and lists", path, line)


def _blame(root, size: dict, too_big, by_depth: dict | None = None) -> tuple[tuple, int]:
    """The key path and line of the outermost part that holds the excess itself: walk
    down from the root along the child that exceeds (the deepest child for depth) while
    that child is written out, not shared through an alias."""
    refs: dict[int, int] = {}
    for n in _all_nodes(root):
        for k in _children(n):
            refs[id(k)] = refs.get(id(k), 0) + 1
    path: tuple = ()
    node, line = root, root.start_mark.line + 1
    while True:
        steps = _steps(node)
        if by_depth is not None:
            best = max(steps, key=lambda sk: by_depth[id(sk[1])], default=None)
        else:
            best = next((sk for sk in steps if too_big(sk[1])), None)
        if best is None:
            return path, line
        step, node, line = best
        path += (step,)
        if refs.get(id(node), 0) > 1 or not _children(node) or len(path) >= 8:
            return path, line


def _steps(node) -> list[tuple[Any, Any, int]]:
    """``(key or index, child node, line)`` of a mapping's values or a list's items."""
    if isinstance(node, yaml.MappingNode):
        return [(k.value if isinstance(k, yaml.ScalarNode) else "?", v, k.start_mark.line + 1)
                for k, v in node.value]
    if isinstance(node, yaml.SequenceNode):
        return [(i, v, v.start_mark.line + 1) for i, v in enumerate(node.value)]
    return []


def _all_nodes(root) -> list:
    seen: set[int] = set()
    out, stack = [], [root]
    while stack:
        n = stack.pop()
        if id(n) in seen:
            continue
        seen.add(id(n))
        out.append(n)
        stack.extend(_children(n))
    return out


def _alias_note(aliases: list[tuple[tuple, str, int]], path: tuple) -> str:
    inside = [a for a in aliases if a[0][: len(path)] == path] or aliases
    p, anchor, line = inside[0]
    return (f"{len(aliases):,} alias{'es' if len(aliases) != 1 else ''} in the file, the "
            f"first here *{anchor} at line {line}")


def _refuse_recursive(root, node, aliases) -> None:
    line = node.start_mark.line + 1
    anchors = [a for a in aliases if a[2] >= line] or aliases
    p, anchor, at = anchors[0]
    raise _Refused(f"the alias *{anchor} at line {at} refers to a list or mapping that "
                   f"contains it (a recursive structure); expected plain values", p, at)


# -- YAML lines ---------------------------------------------------------------------------------
def _walk(loader: _Loader, node: yaml.Node, path: tuple, lines: dict, done: set) -> None:
    """Record the line of every key and list item (first place wins) and refuse duplicate
    keys and a second ``<<`` merge key in one mapping.  Runs before the constructor
    (which merges ``<<`` into the mapping, and keeps the last of duplicate keys)."""
    if isinstance(node, yaml.MappingNode):
        check = id(node) not in done
        done.add(id(node))
        seen: dict[Any, int] = {}
        merges: list = []
        merge_line = None
        for key_node, value_node in node.value:
            if not isinstance(key_node, yaml.ScalarNode):
                continue
            key = key_node.value
            line = key_node.start_mark.line + 1
            if key == "<<" and key_node.tag == "tag:yaml.org,2002:merge":
                if check and merge_line is not None:
                    raise _Refused(f"a second merge key '<<' in one mapping (the first at "
                                   f"line {merge_line}); YAML would keep one of them "
                                   f"silently. Merge several mappings with one key: "
                                   f"<<: [*first, *second]", path + ("<<",), line)
                merge_line = line
                merges.append(value_node)
                continue
            ident = _key_identity(loader, key_node)
            if check and ident in seen:
                raise _Refused(f"duplicate key '{key}' (first at line {seen[ident]})",
                               path + (key,), line)
            seen[ident] = line
            lines.setdefault(path + (key,), line)
            _walk(loader, value_node, path + (key,), lines, done)
        for value_node in merges:       # merged keys: lines of their definition
            sources = (value_node.value if isinstance(value_node, yaml.SequenceNode)
                       else [value_node])
            for src in sources:
                if isinstance(src, yaml.MappingNode):
                    _walk_merged(loader, src, path, lines, done)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            lines.setdefault(path + (i,), item.start_mark.line + 1)
            _walk(loader, item, path + (i,), lines, done)


def _walk_merged(loader: _Loader, src: yaml.MappingNode, path: tuple, lines: dict,
                 done: set) -> None:
    for key_node, value_node in src.value:
        if isinstance(key_node, yaml.ScalarNode) and key_node.value != "<<":
            key = key_node.value
            if path + (key,) not in lines:
                lines[path + (key,)] = key_node.start_mark.line + 1
                _walk(loader, value_node, path + (key,), lines, done)


def _key_identity(loader: _Loader, key_node: yaml.ScalarNode) -> Any:
    """What the constructor makes of a key: keys equal as dict keys are one key (``1``,
    ``01`` and ``1.0``; ``true`` and ``1``); else its text."""
    try:
        key = loader.construct_object(key_node)
        hash(key)
        return ("key", key)
    except Exception:
        return ("text", key_node.value)


# -- pydantic errors -> ConfigError ---------------------------------------------------------------
def _translate(exc: ValidationError, data: dict, file: str | None,
               lines: Mapping[tuple, int], overridden: Mapping[tuple, str]) -> ConfigError:
    problems = []
    seen = set()
    for err in exc.errors(include_url=False):
        path, message = _problem(err, data)
        if (path, message) in seen:
            continue
        seen.add((path, message))
        line, note = _line(path, lines, overridden)
        problems.append((path, line, message + note))
    if any(p[:1] == ("mechanism",) for p, _, _ in problems):
        # entries checked against a mechanism that failed would report false follow-on
        # errors (against no mechanism, or another kind): the mechanism's own come alone
        problems = [pr for pr in problems if pr[0][:1] not in _AFTER_MECHANISM]
    path, line, message = problems[0]
    rest = problems[1:]
    if rest:
        shown = []
        for p, ln, m in rest[:_MAX_EXTRA]:
            where = ", ".join(x for x in (f"key '{_dotted(p)}'" if p else "",
                                          f"line {ln}" if ln else "") if x)
            shown.append(f"{where}: {m}" if where else m)
        more = len(rest) - _MAX_EXTRA
        sep = " " if message.endswith((".", "!", "?")) else ". "
        message += (f"{sep}Also: {'; '.join(shown)}"
                    + (f"; and {more} more problem{'s' if more > 1 else ''}" if more > 0
                       else "") + ".")
    return ConfigError(message, file=file, path=_dotted(path) or None, line=line)


def _problem(err: dict, data: dict) -> tuple[tuple, str]:
    typ = err["type"]
    ctx = err.get("ctx") or {}
    loc = list(err["loc"])
    if typ == ERROR_TYPE:
        loc += list(ctx.get("sub") or [])
        message = ctx.get("message", err["msg"])
    else:
        message = _message(err, loc)
    return _clean(loc, data, typ), message


_JUNK = re.compile(r"^(function-\w+\[.*\]|literal\[.*\]|list\[.*\]|dict\[.*\]|tuple\[.*\]|"
                   r"union\[.*\]|nullable\[.*\]|lax-or-strict\[.*\]|json-or-python\[.*\]|"
                   r"int|float|str|bool|none|chain\[.*\]|model\[.*\])$", re.IGNORECASE)


def _clean(loc: list, data: Any, typ: str) -> tuple:
    """pydantic's location -> the key path in the data (union tags and the like dropped)."""
    out: list = []
    node: Any = data
    for i, el in enumerate(loc):
        if node is not _GONE:
            if isinstance(node, dict):
                key = el if el in node else (str(el) if str(el) in node else None)
                if key is not None:
                    out.append(key)
                    node = node[key]
                    continue
                if isinstance(el, str) and el in (node.get("source"), node.get("kind")):
                    continue                       # a discriminated union's tag
            elif isinstance(node, list) and isinstance(el, int) and 0 <= el < len(node):
                out.append(el)
                node = node[el]
                continue
            elif isinstance(node, list) and isinstance(el, str) and _int(el) is not None \
                    and 0 <= _int(el) < len(node):
                out.append(_int(el))
                node = node[_int(el)]
                continue
        if isinstance(el, str) and _JUNK.match(el):
            continue
        out.append(el)
        node = _GONE
    return tuple(out)


_GONE = object()


def _message(err: dict, loc: list) -> str:
    typ = err["type"]
    ctx = err.get("ctx") or {}
    got = describe(err.get("input"))
    if typ == "missing":
        return f"missing required key '{loc[-1]}'" if loc else "missing required key"
    if typ == "extra_forbidden":
        return f"unknown key '{loc[-1]}'" if loc else "unknown key"
    if typ == "literal_error":
        choices = re.findall(r"'([^']*)'", str(ctx.get("expected", "")))
        value = err.get("input")
        dym = did_you_mean(value, choices) if choices else ""
        return f"expected one of {', '.join(choices)}, got {got}{dym}"
    if typ in ("string_type", "string_sub_type"):
        return f"expected a text string, got {got}"
    if typ in ("list_type", "tuple_type"):
        return f"expected a list, got {got}"
    if typ in ("dict_type", "model_type", "model_attributes_type", "dataclass_type"):
        return f"expected a mapping of keys, got {got}"
    if typ in ("int_type", "int_parsing", "int_from_float"):
        return f"expected an integer, got {got}"
    if typ in ("float_type", "float_parsing"):
        return f"expected a number, got {got}"
    if typ in ("bool_type", "bool_parsing"):
        return f"expected true or false, got {got}"
    if typ == "too_short":
        return (f"expected at least {ctx.get('min_length')} entr"
                f"{'y' if ctx.get('min_length') == 1 else 'ies'}, got "
                f"{ctx.get('actual_length')}")
    if typ == "too_long":
        return (f"expected at most {ctx.get('max_length')} entries, got "
                f"{ctx.get('actual_length')}")
    if typ == "union_tag_invalid":
        tags = re.findall(r"'([^']*)'", str(ctx.get("expected_tags", "")))
        return (f"unknown {str(ctx.get('discriminator', 'kind')).strip(chr(39))} "
                f"'{ctx.get('tag')}'{did_you_mean(ctx.get('tag'), tags)}; expected one of "
                f"{', '.join(tags)}")
    if typ == "union_tag_not_found":
        return f"missing key {ctx.get('discriminator')}"
    msg = str(err.get("msg", "invalid value"))
    msg = re.sub(r"^(Value error|Assertion failed), ", "", msg)
    msg = msg[:1].lower() + msg[1:]
    return f"{msg}, got {got}"


def _line(path: tuple, lines: Mapping[tuple, int],
          overridden: Mapping[tuple, str]) -> tuple[int | None, str]:
    for p, text in overridden.items():
        if path[: len(p)] == p:
            return None, f" (from --set {text})"
    for n in range(len(path), -1, -1):
        if path[:n] in lines:
            return lines[path[:n]], ""
    return None, ""


# -- helpers -----------------------------------------------------------------------------------
def _dotted(path: tuple) -> str:
    return ".".join(str(p) for p in path)


def _int(text: Any) -> int | None:
    if isinstance(text, int) and not isinstance(text, bool):
        return text
    if isinstance(text, str) and re.fullmatch(r"\d+", text):
        return int(text)
    return None


def line_of(cfg, path: str) -> int | None:
    """The YAML line of a dotted key path of a loaded config (``compliance.beams.0``),
    or of its nearest enclosing key that has one; None when not known (a config built
    from a mapping, a key set by ``--set``)."""
    lines = getattr(cfg, "_lines", None) or {}
    keys = tuple(int(k) if k.isdigit() else k for k in path.split("."))
    while keys:
        if keys in lines:
            return lines[keys]
        keys = keys[:-1]
    return None
