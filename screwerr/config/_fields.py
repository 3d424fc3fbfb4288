"""Building blocks of the config models: validation context, problems, quantity fields.

Validators report a problem with :func:`fail`, which raises a pydantic custom error whose
context carries the message and a *sub-path* below the place pydantic validates; the
loader appends the sub-path to pydantic's location, so a problem found while validating
a whole tolerance entry still points at ``tolerances.2.params.a``.

Quantities are converted with the units of the config being validated.  Those live in a
:class:`contextvars.ContextVar` that :class:`~screwerr.config.schema.Config` sets for the
duration of its own validation (together with the directory of the config file and the
validated mechanism, which tolerance and trajectory entries need); a model validated on
its own sees the defaults (mm, deg, no mechanism).
"""

from __future__ import annotations

import difflib
import math
import re
from contextvars import ContextVar
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Iterable, NoReturn, Union

from pydantic import (BaseModel, ConfigDict, Field, PlainSerializer, PlainValidator, conlist,
                      model_validator)
from pydantic_core import PydanticCustomError

from screwerr.errors import UnitError
from screwerr.maths.units import DEFAULT_UNITS, describe, parse_band, parse_quantity

ERROR_TYPE = "screwerr"


# -- validation context ------------------------------------------------------------------
@dataclass
class Context:
    length: str = "mm"
    angle: str = "deg"
    base_dir: Path | None = None
    source_path: Path | None = None
    mechanism: Any = None          # the validated SerialMechanism, once known

    def unit(self, kind: str) -> str:
        """The unit of a bare number of ``kind``: ``units.length`` / ``units.angle``, or
        the fixed default of the other kinds (:data:`~screwerr.maths.units.DEFAULT_UNITS`:
        s, N, kg, GPa, N/mm ...)."""
        if kind == "length":
            return self.length
        if kind == "angle":
            return self.angle
        return DEFAULT_UNITS[kind]


CONTEXT: ContextVar[Context | None] = ContextVar("screwerr_config_context", default=None)
_DEFAULT = Context()


def context() -> Context:
    return CONTEXT.get() or _DEFAULT


# -- problems ------------------------------------------------------------------------------
class Problem(Exception):
    """A problem at ``sub`` (a path below the current place); see :func:`fail`."""

    def __init__(self, message: str, *sub: str | int) -> None:
        super().__init__(message)
        self.message = message
        self.sub: tuple[str | int, ...] = tuple(sub)

    def within(self, *prefix: str | int) -> "Problem":
        return Problem(self.message, *prefix, *self.sub)


def fail(message: str, *sub: str | int) -> NoReturn:
    """Raise a validation problem at ``sub`` below the field or model being validated."""
    raise PydanticCustomError(ERROR_TYPE, "{message}", {"message": message, "sub": list(sub)})


def raise_problem(problem: Problem, *prefix: str | int) -> NoReturn:
    fail(problem.message, *prefix, *problem.sub)


def did_you_mean(word: Any, choices: Iterable[str]) -> str:
    """``"; did you mean 'tolerances'?"`` or ``""``."""
    if not isinstance(word, str):
        return ""
    choices = [c for c in choices]
    for c in choices:
        if c.lower() == word.lower():
            return f"; did you mean '{c}'?"
    lowered = {c.lower(): c for c in choices}
    close = difflib.get_close_matches(word.lower(), list(lowered), n=1, cutoff=0.6)
    return f"; did you mean '{lowered[close[0]]}'?" if close else ""


def unknown(what: str, value: Any, choices: Iterable[str], *, colon: bool = False) -> str:
    """``unknown source 'dhh'; did you mean 'dh'? expected one of dh, twist, ...``."""
    choices = list(choices)
    dym = did_you_mean(value, choices)
    shown = describe(value) if isinstance(value, str) else repr(value)
    return (f"unknown {what} {shown}{dym}{' ' if dym else '; '}"
            f"expected one of{':' if colon else ''} {', '.join(choices)}")


def unknown_key_message(key: Any, allowed: Iterable[str]) -> str:
    """``unknown key 'tolerence'; did you mean 'tolerances'? expected one of: ...``."""
    return unknown("key", key, allowed, colon=True)


def _key(key: Any) -> str:
    return f"'{key}'" if isinstance(key, str) else repr(key)


def names_short(names: list[str]) -> str:
    """``"j1, …, j6"`` for long lists, all names for up to three."""
    if len(names) <= 3:
        return ", ".join(names)
    return f"{names[0]}, …, {names[-1]}"


# -- scalar validators -----------------------------------------------------------------------
def quantity(value: Any, kind: str, *, rate: bool = False) -> float:
    """``value`` in library units, with the config's default unit; raises :class:`Problem`."""
    try:
        return parse_quantity(value, kind, context().unit(kind), rate=rate)
    except UnitError as exc:
        raise Problem(str(exc)) from None


def band(value: Any, kind: str) -> tuple[float, float]:
    try:
        return parse_band(value, kind, context().unit(kind))
    except UnitError as exc:
        raise Problem(str(exc)) from None


def number(value: Any, what: str = "a number") -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise Problem(f"expected {what}, got {describe(value)}")
    try:
        out = float(value)
    except ValueError:
        raise Problem(f"expected {what}, got {describe(value)}") from None
    if not math.isfinite(out):
        raise Problem(f"expected {what}, got {describe(value)} (not a finite number)")
    if abs(out) > MAX_NUMBER:
        raise Problem(f"expected {what}, got {describe(value)} (beyond ±{MAX_NUMBER:g}, the "
                      f"largest plain number accepted)")
    return out


MAX_NUMBER = 1e12         # plain numbers without a unit (axis directions, rates in Hz)
_INT_TEXT = re.compile(r"\s*[+-]?\d{1,300}(?:_\d+)*\s*")


def integer(value: Any, minimum: int) -> int:
    what = f"an integer ≥ {minimum}"
    if isinstance(value, bool):
        raise Problem(f"expected {what}, got {describe(value)}")
    if isinstance(value, int):
        out = value
    elif isinstance(value, str) and _INT_TEXT.fullmatch(value):
        out = int(value.replace("_", ""))               # exact, however long
    elif isinstance(value, (float, str)):
        try:
            f = float(value.replace("_", "") if isinstance(value, str) else value)
        except ValueError:
            raise Problem(f"expected {what}, got {describe(value)}") from None
        if not math.isfinite(f) or f != int(f):
            raise Problem(f"expected {what}, got {describe(value)}")
        out = int(f)
    else:
        raise Problem(f"expected {what}, got {describe(value)}")
    if out < minimum:
        raise Problem(f"expected {what}, got {describe(value)}")
    return out


def text(value: Any, what: str = "a text string") -> str:
    if not isinstance(value, str):
        raise Problem(f"expected {what}, got {describe(value)}")
    return value


def vector(value: Any, n: int, parse, what: str) -> tuple[float, ...]:
    """A list of exactly ``n`` values, each through ``parse`` (problems at their index)."""
    if not isinstance(value, (list, tuple)):
        raise Problem(f"expected {what}, got {describe(value)}")
    if len(value) != n:
        raise Problem(f"expected {what}, got {len(value)} value{'s' if len(value) != 1 else ''}")
    out = []
    for i, v in enumerate(value):
        try:
            out.append(parse(v))
        except Problem as p:
            raise p.within(i) from None
    return tuple(out)


def _plain(func):
    """A pydantic plain validator calling ``func``, turning :class:`Problem` into errors."""
    def run(value):
        try:
            return func(value)
        except Problem as p:
            raise_problem(p)
    return run


NumOrStr = Union[float, str]


def _length(v):
    return quantity(v, "length")


def _angle(v):
    return quantity(v, "angle")


def _nonneg_length(v):
    x = quantity(v, "length")
    if x < 0:
        raise Problem(f"expected a length ≥ 0, got {describe(v)}")
    return x


def _positive_time(v):
    x = quantity(v, "time")
    if not x > 0:
        raise Problem(f"expected a time > 0 like '0.1 s', got {describe(v)}")
    return x


def _frequency(v):
    """Hz: a number, or ``"100 Hz"`` / ``"1 kHz"``."""
    shown = describe(v)
    what = "a rate > 0 in Hz like 100 or '100 Hz'"
    if isinstance(v, str):
        s = v.strip()
        scale = 1.0
        for suffix, f in (("khz", 1000.0), ("hz", 1.0)):
            if s.lower().endswith(suffix):
                s, scale = s[: -len(suffix)].strip(), f
                break
        try:
            x = float(s) * scale
        except ValueError:
            raise Problem(f"expected {what}, got {shown}") from None
    else:
        x = number(v, what)
    if not (math.isfinite(x) and x > 0):
        raise Problem(f"expected {what}, got {shown}")
    return x


def _vec3(v):
    return vector(v, 3, lambda x: number(x), "3 numbers [x, y, z]")


def _vec3_length(v):
    return vector(v, 3, _length, "3 lengths [x, y, z]")


def _vec3_angle(v):
    return vector(v, 3, _angle, "3 angles [roll, pitch, yaw]")


def _screw(v):
    if not isinstance(v, (list, tuple)) or len(v) != 6:
        raise Problem("expected a screw of 6 values [sx, sy, sz, s0x, s0y, s0z] (direction, "
                      "then moment in length units), got "
                      + (f"{len(v)} values" if isinstance(v, (list, tuple)) else describe(v)))
    out = []
    for i, x in enumerate(v):
        try:
            out.append(number(x) if i < 3 else quantity(x, "length"))
        except Problem as p:
            raise p.within(i) from None
    return tuple(out)


def _int_at_least(minimum: int):
    return lambda v: integer(v, minimum)


def _name(v):
    return text(v, "a text string")


_AS_FLOAT = PlainSerializer(float, return_type=float)
_AS_LIST = PlainSerializer(lambda v: [float(x) for x in v], return_type=list[float])
_AS_INT = PlainSerializer(int, return_type=int)
_AS_STR = PlainSerializer(str, return_type=str)


def _q_field(func):
    return PlainValidator(_plain(func), json_schema_input_type=NumOrStr)


Length = Annotated[float, _q_field(_length), _AS_FLOAT]
Angle = Annotated[float, _q_field(_angle), _AS_FLOAT]
NonNegLength = Annotated[float, _q_field(_nonneg_length), _AS_FLOAT]
PositiveTime = Annotated[float, _q_field(_positive_time), _AS_FLOAT]
Frequency = Annotated[float, _q_field(_frequency), _AS_FLOAT]
_List3 = conlist(NumOrStr, min_length=3, max_length=3)
_List6 = conlist(NumOrStr, min_length=6, max_length=6)
Vec3 = Annotated[tuple[float, float, float],
                 PlainValidator(_plain(_vec3),
                                json_schema_input_type=conlist(float, min_length=3, max_length=3)),
                 _AS_LIST]
Vec3Length = Annotated[tuple[float, float, float],
                       PlainValidator(_plain(_vec3_length), json_schema_input_type=_List3),
                       _AS_LIST]
Vec3Angle = Annotated[tuple[float, float, float],
                      PlainValidator(_plain(_vec3_angle), json_schema_input_type=_List3),
                      _AS_LIST]
Screw = Annotated[tuple[float, float, float, float, float, float],
                  PlainValidator(_plain(_screw), json_schema_input_type=_List6), _AS_LIST]
PosInt = Annotated[int, PlainValidator(_plain(_int_at_least(1)),
                                       json_schema_input_type=Annotated[int, Field(ge=1)]),
                   _AS_INT]
NonNegInt = Annotated[int, PlainValidator(_plain(_int_at_least(0)),
                                          json_schema_input_type=Annotated[int, Field(ge=0)]),
                      _AS_INT]
Text = Annotated[str, PlainValidator(_plain(_name), json_schema_input_type=str), _AS_STR]

SCHEDULER_PATTERN = (r"^(local|inproc://.+|((tcp|tls|ws|wss|ucx)://)?"
                     r"(\[[0-9A-Fa-f:.]+\]|[^\s:/\[\]]+):[0-9]{1,5})$")


def scheduler_problem(value: Any) -> str | None:
    """Why ``value`` is not ``local`` or a Dask scheduler address (``tcp://host:8786``,
    ``tls://...``, ``host:port``); None when it is one."""
    a = value.strip() if isinstance(value, str) else None
    if a and re.match(SCHEDULER_PATTERN, a):
        port = a.rpartition(":")[2]
        if a == "local" or a.startswith("inproc://") or 0 < int(port) < 65536:
            return None
    return (f"expected 'local' or a Dask scheduler address like tcp://host:8786, got "
            f"{describe(value)}")


def _scheduler(v: Any) -> str:
    problem = scheduler_problem(v)
    if problem:
        raise Problem(problem)
    return v.strip()


Scheduler = Annotated[str, PlainValidator(_plain(_scheduler), json_schema_input_type=str),
                      _AS_STR]


class Model(BaseModel):
    """Common settings: unknown keys are errors, with a did-you-mean."""

    model_config = ConfigDict(extra="forbid", arbitrary_types_allowed=True,
                              validate_default=False)

    @model_validator(mode="before")
    @classmethod
    def _known_keys(cls, data: Any) -> Any:
        if isinstance(data, dict):
            allowed = list(cls.model_fields)
            for key in data:
                if key not in allowed:
                    fail(unknown_key_message(key, allowed), key if isinstance(key, str)
                         else str(key))
        elif not isinstance(data, BaseModel):
            fail(f"expected a mapping of keys ({', '.join(cls.model_fields)}), "
                 f"got {describe(data)}")
        return data


class Placement(Model):
    """A rigid placement: translation ``xyz`` (mm) and roll-pitch-yaw ``rpy`` (rad) about
    the fixed x, y, z axes, ``R = Rz(yaw) Ry(pitch) Rx(roll)``."""

    xyz: Vec3Length = (0.0, 0.0, 0.0)
    rpy: Vec3Angle = (0.0, 0.0, 0.0)

    def matrix(self):
        """The placement as a transform, (4, 4)."""
        from screwerr.model.mechanisms.serial import _placement
        return _placement(self)


def names_spec(v: Any, noun: str, example: str = "") -> Any:
    """``all``, one name, or a list of distinct names (of joints, links ...): ``"all"``
    or the list; raises :class:`Problem` naming the bad entry."""
    if v == "all":
        return "all"
    what = f"'all' or a list of {noun} names" + (f" like {example}" if example else "")
    if isinstance(v, str) and v:
        return [v]          # one named on its own
    if not isinstance(v, list) or not v:
        raise Problem(f"expected {what}, got {describe(v)}")
    seen = set()
    for k, name in enumerate(v):
        if not isinstance(name, str) or not name:
            raise Problem(f"expected a {noun} name, got {describe(name)}", k)
        if name in seen:
            raise Problem(f"{noun} '{name}' is listed twice", k)
        seen.add(name)
    return list(v)
