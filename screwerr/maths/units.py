"""Quantities with units, as a config file writes them, into library units.

Library units are millimetres, radians and seconds; this module (used by the config
layer only) is the one place where ``"0.05 mm"``, ``"12 um"``, ``"30 arcsec"``,
``"10 deg/s"`` or ``"+0.02/-0.05 mm"`` become plain floats in those units.

A bare number (or a string holding only a number) takes the caller's ``default_unit``
(the config's ``units:`` section).  Every bad value raises :class:`UnitError` with a
message saying what was expected and what came::

    expected a length like '0.05 mm' (units: mm, um, m, cm, in), got '0.1 deg' (an angle)
"""

from __future__ import annotations

import math
import re
from typing import Any

from screwerr.errors import UnitError

__all__ = [
    "KINDS", "LENGTH_UNITS", "ANGLE_UNITS", "TIME_UNITS", "UNITS", "UNIT_SPELLINGS",
    "LIMITS", "unit_names", "canonical_unit", "check_magnitude", "to_library",
    "from_library", "parse_quantity", "parse_band",
]

KINDS = ("length", "angle", "time")

# unit -> (multiplier, divisor) into the library unit: value * mul / div.  Dividing by
# an exact integer keeps "12 um" == 0.012 and "30 arcsec" == 30 / 3600 * pi / 180 bit
# for bit, which multiplying by a rounded factor would not.
_PI = math.pi
LENGTH_UNITS: dict[str, tuple[float, float]] = {
    "mm": (1.0, 1.0), "um": (1.0, 1000.0), "m": (1000.0, 1.0), "cm": (10.0, 1.0),
    "in": (25.4, 1.0),
}
ANGLE_UNITS: dict[str, tuple[float, float]] = {
    "deg": (_PI, 180.0), "rad": (1.0, 1.0), "mrad": (1.0, 1000.0),
    "urad": (1.0, 1_000_000.0), "arcmin": (_PI, 180.0 * 60.0),
    "arcsec": (_PI, 180.0 * 3600.0),
}
TIME_UNITS: dict[str, tuple[float, float]] = {
    "s": (1.0, 1.0), "ms": (1.0, 1000.0), "us": (1.0, 1_000_000.0), "min": (60.0, 1.0),
}
UNITS: dict[str, dict[str, tuple[float, float]]] = {
    "length": LENGTH_UNITS, "angle": ANGLE_UNITS, "time": TIME_UNITS,
}

# Every spelling accepted for a unit -> its canonical name: the one table for value
# strings ("12 µm", "12 micron") and the ``units:`` section (``length: micron``), so the
# two take the same words.  None: refused as ambiguous.  Lookups try the text as written,
# then in lower case ("12 MM", "Deg").
_ALIASES: dict[str, str | None] = {
    "µm": "um", "μm": "um", "micron": "um", "microns": "um", "micrometre": "um",
    "micrometres": "um", "micrometer": "um", "micrometers": "um",
    "millimetre": "mm", "millimetres": "mm", "millimeter": "mm", "millimeters": "mm",
    "centimetre": "cm", "centimetres": "cm", "centimeter": "cm", "centimeters": "cm",
    "metre": "m", "metres": "m", "meter": "m", "meters": "m",
    "inch": "in", "inches": "in", '"': "in",
    "°": "deg", "degree": "deg", "degrees": "deg", "radian": "rad", "radians": "rad",
    "milliradian": "mrad", "milliradians": "mrad", "microradian": "urad",
    "microradians": "urad", "µrad": "urad", "μrad": "urad",
    "arcminute": "arcmin", "arcminutes": "arcmin", "arcsecond": "arcsec",
    "arcseconds": "arcsec", "'": None,  # ambiguous (arcmin or feet): refused
    "sec": "s", "second": "s", "seconds": "s", "msec": "ms", "µs": "us", "μs": "us",
}
UNIT_SPELLINGS: dict[str, dict[str, str]] = {
    kind: {**{u: u for u in table},
           **{a: u for a, u in _ALIASES.items() if u is not None and u in table}}
    for kind, table in {"length": LENGTH_UNITS, "angle": ANGLE_UNITS,
                        "time": TIME_UNITS}.items()
}
"""Per quantity kind: every accepted spelling -> the canonical unit name."""

# The largest magnitude accepted per kind, in library units (mm, rad, s; the same per
# second for rates): anything beyond is a typo or hostile input, and would overflow the
# squares of the kinematics into inf and nan.
LIMITS: dict[str, float] = {"length": 1e6, "angle": 1e6 * _PI / 180.0, "time": 1e9}
_LIMIT_TEXT = {"length": "1e6 mm (1 km)", "angle": "1e6 deg", "time": "1e9 s"}
_LIMIT_TEXT_RATE = {"length": "1e6 mm/s", "angle": "1e6 deg/s", "time": "1e9 s/s"}

_UNIT_KIND = {u: k for k, table in UNITS.items() for u in table}
_SPELLING_EXAMPLES = {"length": ("µm", "micron", "inch"), "angle": ("°", "degrees"),
                      "time": ("sec", "msec")}
_EXAMPLE = {"length": "0.05 mm", "angle": "0.1 deg", "time": "0.1 s"}
_EXAMPLE_RATE = {"length": "5 mm/s", "angle": "10 deg/s", "time": "1 s/s"}
_ARTICLE = {"length": "a length", "angle": "an angle", "time": "a time"}
_ARTICLE_RATE = {"length": "a speed", "angle": "an angular speed", "time": "a rate"}
_PER = {"s": 1.0, "min": 60.0}   # rate denominators: seconds per unit

_NUMBER = r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?"
_QUANTITY_RE = re.compile(rf"^\s*({_NUMBER})\s*(.*?)\s*$")


def unit_names(kind: str) -> list[str]:
    """The canonical unit names of a quantity kind (``"length"`` -> mm, um, m, cm, in)."""
    return list(_table(kind))


def canonical_unit(unit: Any, kind: str) -> str:
    """The canonical name of a spelling of a unit of ``kind`` (``"micron"`` -> ``"um"``,
    ``"°"`` -> ``"deg"``), as :data:`UNIT_SPELLINGS` has it; raises :class:`UnitError`."""
    return _canonical_unit(unit, kind)


def check_magnitude(value: float, kind: str, *, rate: bool = False) -> str | None:
    """``None`` if ``value`` (library units) is finite and within :data:`LIMITS`, else what
    is wrong with it (``"not a finite number"``, ``"beyond ±1e6 mm (1 km), ..."``)."""
    if not math.isfinite(value):
        return "not a finite number"
    if abs(value) > LIMITS[kind]:
        limit = (_LIMIT_TEXT_RATE if rate else _LIMIT_TEXT)[kind]
        return f"beyond ±{limit}, the largest {'rate' if rate else kind} accepted"
    return None


def to_library(value: float, unit: str, kind: str) -> float:
    """``value`` in ``unit`` (a unit of ``kind``) converted to mm / rad / s."""
    mul, div = _table(kind)[_canonical_unit(unit, kind)]
    return value * mul / div


def from_library(value: float, unit: str, kind: str) -> float:
    """``value`` in mm / rad / s converted to ``unit`` (for rendering)."""
    mul, div = _table(kind)[_canonical_unit(unit, kind)]
    return value * div / mul


def parse_quantity(value: Any, kind: str, default_unit: str, *, rate: bool = False) -> float:
    """One quantity in library units (mm, rad, s; per second if ``rate``).

    ``value``: an int or float (in ``default_unit``), or a string ``"<number> [unit]"``:
    ``"0.05 mm"``, ``"12 um"``, ``"0.1°"``, ``"30 arcsec"``, ``"500 ms"``; with
    ``rate=True`` also ``"10 deg/s"``, ``"5 mm/s"`` (a bare number is then
    ``default_unit`` per second).  Raises :class:`UnitError`.
    """
    default = _canonical_unit(default_unit, kind)
    try:
        return _parse(value, kind, default, rate)
    except _Bad as bad:
        raise UnitError(_message(_expected(kind, rate), value, bad.detail)) from None


def parse_band(value: Any, kind: str, default_unit: str) -> tuple[float, float]:
    """A tolerance band ``(low, high)`` in library units.

    ``"±0.05 mm"``, ``"+-0.05 mm"``, ``"± 0.05"``, a bare magnitude ``0.05`` or
    ``"0.05 mm"`` (read as ``±x``), or an asymmetric ``"+0.02/-0.05 mm"`` (band
    ``[-0.05, +0.02]``; the order of the two parts does not matter, and a unit written
    once at the end applies to both).  A negative magnitude raises :class:`UnitError`.
    """
    default = _canonical_unit(default_unit, kind)
    try:
        low, high = _parse_band(value, kind, default)
    except _Bad as bad:
        expected = _expected(kind) if bad.unit_problem else _expected_band(kind)
        raise UnitError(_message(expected, value, bad.detail)) from None
    except _Negative:
        raise UnitError(f"a tolerance must not be negative, got {describe(value)}") from None
    return low, high


class _Bad(Exception):
    def __init__(self, detail: str | None, unit_problem: bool = False) -> None:
        self.detail = detail
        self.unit_problem = unit_problem


class _Negative(Exception):
    pass


def _message(expected: str, value: Any, detail: str | None) -> str:
    got = describe(value)
    if detail and not got.endswith(")"):
        return f"{expected}, got {got} ({detail})"
    return f"{expected}, got {got}"


def _parse(value: Any, kind: str, default: str, rate: bool) -> float:
    table = _table(kind)
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise _Bad(None)
    per = None
    if not isinstance(value, str):
        number, unit = float(value), default
    else:
        text = _normalise(value)
        if _looks_like_band(text):
            raise _Bad("a tolerance band; one value is expected here")
        m = _QUANTITY_RE.match(text)
        if not m:
            raise _Bad("not a number")
        number = float(m.group(1))
        unit_text = m.group(2)
        if rate and "/" in unit_text:
            unit_text, _, per = unit_text.partition("/")
            unit_text, per = unit_text.strip(), per.strip()
            if per not in _PER:
                raise _Bad(f"per '{per}'; expected per s or per min", True)
            if not unit_text:
                raise _Bad("no unit before '/'", True)
        if not unit_text:
            unit = default
        else:
            unit = _lookup(unit_text, kind)
            if rate and per is None:
                raise _Bad(f"{_ARTICLE[kind]}, not per second", True)
    if not math.isfinite(number):
        raise _Bad("not a finite number")
    mul, div = table[unit]
    out = number * mul / div
    if per is not None:
        out = out / _PER[per]
    problem = check_magnitude(out, kind, rate=rate)
    if problem:
        raise _Bad(problem)
    return out


def _parse_band(value: Any, kind: str, default: str) -> tuple[float, float]:
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise _Bad(None)
    if not isinstance(value, str):
        x = _parse(value, kind, default, False)
        if x < 0:
            raise _Negative
        return (-x, x)
    text = _normalise(value).strip()
    for prefix in ("±", "+/-", "+-"):
        if text.startswith(prefix):
            x = _parse(text[len(prefix):].strip(), kind, default, False)
            if x < 0:
                raise _Negative
            return (-x, x)
    if "/" in text:
        parts = [p.strip() for p in text.split("/")]
        if len(parts) != 2 or not all(parts):
            raise _Bad("expected two parts, '+upper/-lower'")
        first, second = parts
        m1, m2 = _QUANTITY_RE.match(first), _QUANTITY_RE.match(second)
        if not (m1 and m2):
            raise _Bad("not a number")
        if not m1.group(2) and m2.group(2):
            first = f"{first} {m2.group(2)}"
        a = _parse(first, kind, default, False)
        b = _parse(second, kind, default, False)
        return (min(a, b), max(a, b))
    x = _parse(text, kind, default, False)
    if x < 0:
        raise _Negative
    return (-x, x)


def describe(value: Any) -> str:
    """How an unexpected input is named in a message: ``'abc'``, ``True (a yes/no value)``."""
    if value is None:
        return "nothing (null)"
    if isinstance(value, bool):
        return f"{value} (a yes/no value)"
    if isinstance(value, str):
        return f"'{value}'"
    if isinstance(value, (list, tuple)):
        return f"{_short(value)} (a list)"
    if isinstance(value, dict):
        return f"{_short(value)} (a mapping)"
    return _short(value)


# -- internals ---------------------------------------------------------------------------
def _table(kind: str) -> dict[str, tuple[float, float]]:
    try:
        return UNITS[kind]
    except KeyError:
        raise ValueError(f"unknown quantity kind {kind!r}; expected one of {KINDS}") from None


def _spelling(unit_text: Any) -> str | None:
    """The canonical unit of any kind that ``unit_text`` spells (None: not a unit; raises
    _Bad for an ambiguous spelling)."""
    if not isinstance(unit_text, str):
        return None
    for t in (unit_text, unit_text.strip(), unit_text.strip().lower()):
        if t in _ALIASES:
            u = _ALIASES[t]
            if u is None:
                raise _Bad(f"unit '{unit_text}' is ambiguous", True)
            return u
        if t in _UNIT_KIND:
            return t
    return None


def _canonical_unit(unit: Any, kind: str) -> str:
    table = _table(kind)
    try:
        u = _spelling(unit)
    except _Bad:
        u = None
    if u not in table:
        shown = f"'{unit}'" if isinstance(unit, str) else describe(unit)
        found = f" ({_ARTICLE[_UNIT_KIND[u]]} unit)" if u in _UNIT_KIND else ""
        raise UnitError(f"unknown {kind} unit {shown}{found}; expected one of "
                        f"{', '.join(table)} (or a spelling like "
                        f"{', '.join(_SPELLING_EXAMPLES[kind])})")
    return u


def _expected(kind: str, rate: bool = False) -> str:
    if rate:
        units = ", ".join(f"{u}/s" for u in _table(kind))
        return f"expected {_ARTICLE_RATE[kind]} like '{_EXAMPLE_RATE[kind]}' (units: {units})"
    return (f"expected {_ARTICLE[kind]} like '{_EXAMPLE[kind]}' "
            f"(units: {', '.join(_table(kind))})")


_EXAMPLE_BAND = {"length": "'±0.05 mm' or '+0.02/-0.05 mm'",
                 "angle": "'±0.1 deg' or '+0.1/-0.05 deg'",
                 "time": "'±0.1 s' or '+0.1/-0.05 s'"}


def _expected_band(kind: str) -> str:
    return (f"expected a tolerance like {_EXAMPLE_BAND[kind]} "
            f"(units: {', '.join(_table(kind))})")


def _normalise(text: str) -> str:
    # unicode minus and plus-minus spellings; NBSP and thin spaces
    return (text.replace("\u2212", "-").replace("\u2213", "±")
            .replace("\u00a0", " ").replace("\u2009", " ").replace("\u202f", " "))


def _looks_like_band(text: str) -> bool:
    t = text.strip()
    return t.startswith(("±", "+-", "+/-"))


def _lookup(unit_text: str, kind: str) -> str:
    u = _spelling(unit_text)
    if u is None:
        raise _Bad(f"unknown unit '{unit_text}'", True)
    found = _UNIT_KIND[u]
    if found != kind:
        raise _Bad(_ARTICLE[found], True)
    return u


def _short(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."
