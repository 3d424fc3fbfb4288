"""Reading a config file: YAML with line numbers, ``--set`` overrides, validation.

Every problem becomes one :class:`~screwerr.errors.ConfigError` naming the file, the key
path (dotted, as ``--set`` writes it), the YAML line where known, what was expected and
what came, e.g.::

    configs/puma.yaml, key 'tolerances.0.params.a', line 14: expected a length like
    '0.05 mm' (units: mm, um, m, cm, in), got '0.1 deg' (an angle)
"""

from __future__ import annotations

import copy
import re
from pathlib import Path
from typing import Any, Mapping, Sequence

import yaml
from pydantic import ValidationError

from screwerr.errors import ConfigError, ScrewerrError
from screwerr.maths.units import describe
from screwerr.config._fields import ERROR_TYPE, did_you_mean
from screwerr.config.schema import Config

__all__ = ["load_config", "validate_config", "parse_override", "apply_overrides",
           "config_json_schema", "read_yaml"]

_MAX_EXTRA = 4          # further problems listed after the first one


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
        return Config.model_validate(data, context=context)
    except ValidationError as exc:
        raise _translate(exc, data, file, lines or {}, overridden or {}) from None
    except ConfigError as exc:
        raise exc.located(file=file) from None
    except ScrewerrError as exc:
        raise ConfigError(str(exc), file=file) from None


def config_json_schema() -> dict:
    """JSON Schema (draft 2020-12) of the config file as written (the input form)."""
    schema = Config.model_json_schema(mode="validation")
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
    """The top-level mapping of a YAML file and the line of every key and list item."""
    file = str(path)
    p = Path(path)
    if not p.exists():
        raise ConfigError(f"config file not found: {p.absolute()}", file=file)
    if p.is_dir():
        raise ConfigError("is a directory, not a config file", file=file)
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ConfigError("not a text file (expected UTF-8 YAML)", file=file) from None
    except OSError as exc:
        raise ConfigError(f"cannot read the file: {exc.strerror or exc}", file=file) from None
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
        data = loader.construct_document(node) if node is not None else None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        what = exc.problem or "syntax error"
        if exc.context:
            where = (f", from line {exc.context_mark.line + 1}"
                     if exc.context_mark and mark and exc.context_mark.line != mark.line
                     else "")
            what += f" ({exc.context}{where})"
        raise ConfigError(f"not valid YAML: {what}", file=file,
                          line=mark.line + 1 if mark else None) from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"not valid YAML: {exc}", file=file) from None
    finally:
        loader.dispose()
    if node is None or data is None:
        raise ConfigError("the file is empty; expected a mapping with at least mechanism: "
                          "and trajectory:", file=file)
    if not isinstance(data, dict):
        raise ConfigError(f"expected a mapping of keys at the top (name:, units:, "
                          f"mechanism:, ...), got {describe(data)}", file=file,
                          line=node.start_mark.line + 1)
    lines: dict[tuple, int] = {}
    _walk(node, (), lines, file, set())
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
        value = yaml.safe_load(value_text) if value_text.strip() else None
    except yaml.YAMLError as exc:
        problem = getattr(exc, "problem", None) or str(exc)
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


# -- YAML lines ---------------------------------------------------------------------------------
def _walk(node: yaml.Node, path: tuple, lines: dict, file: str, stack: set) -> None:
    if id(node) in stack:
        return
    stack = stack | {id(node)}
    if isinstance(node, yaml.MappingNode):
        seen: dict[str, int] = {}
        for key_node, value_node in node.value:
            if not isinstance(key_node, yaml.ScalarNode):
                continue
            key = key_node.value
            line = key_node.start_mark.line + 1
            if key == "<<":
                continue
            if key in seen:
                raise ConfigError(f"duplicate key '{key}' (first at line {seen[key]})",
                                  file=file, path=_dotted(path + (key,)), line=line)
            seen[key] = line
            lines.setdefault(path + (key,), line)
            _walk(value_node, path + (key,), lines, file, stack)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            lines.setdefault(path + (i,), item.start_mark.line + 1)
            _walk(item, path + (i,), lines, file, stack)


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
