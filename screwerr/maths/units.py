"""Quantities with units, as a config file writes them, into library units.

Library units are millimetres, radians and seconds; this module (used by the config
layer only) is the one place where ``"0.05 mm"``, ``"12 um"``, ``"30 arcsec"``,
``"10 deg/s"`` or ``"+0.02/-0.05 mm"`` become plain floats in those units.

The loads and compliance quantities (:data:`ELASTIC_KINDS`) follow from them: force N,
mass kg, torque N*mm, modulus N/mm^2 (= MPa), linear stiffness N/mm, rotational
stiffness N*mm/rad, area mm^2, second moment of area mm^4, acceleration mm/s^2 and
inertia kg*mm^2.  Their units are compound (``"N*m/rad"``, ``"kg*m^2"``); a unit is
matched after normalising its spelling (``"N m/rad"``, ``"N·m/rad"``, ``"Nm/rad"``,
``"kg m²"``, ``"mm4"`` alike), and case-sensitively (``mN`` is not ``MN``).  Their bare
numbers take :data:`DEFAULT_UNITS` (a config has no ``units:`` key for them).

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
    "from_library", "parse_quantity", "parse_band", "ELASTIC_KINDS", "DEFAULT_UNITS",
    "COMPOUND_SPELLINGS", "kind_of_unit",
]

ELASTIC_KINDS = ("force", "mass", "torque", "modulus", "linear_stiffness",
                 "rotational_stiffness", "area", "second_moment", "acceleration", "inertia")
KINDS = ("length", "angle", "time") + ELASTIC_KINDS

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
# loads and compliance (library units N, kg, N*mm, N/mm^2, N/mm, N*mm/rad, mm^2, mm^4,
# mm/s^2, kg*mm^2: the entries (1.0, 1.0)); the first unit of a table is the default
# unit of a bare number (DEFAULT_UNITS), named first in messages
FORCE_UNITS: dict[str, tuple[float, float]] = {
    "N": (1.0, 1.0), "kN": (1000.0, 1.0), "mN": (1.0, 1000.0),
}
MASS_UNITS: dict[str, tuple[float, float]] = {"kg": (1.0, 1.0), "g": (1.0, 1000.0)}
TORQUE_UNITS: dict[str, tuple[float, float]] = {
    "N*mm": (1.0, 1.0), "N*m": (1000.0, 1.0), "N*cm": (10.0, 1.0),
    "kN*m": (1_000_000.0, 1.0),
}
MODULUS_UNITS: dict[str, tuple[float, float]] = {
    "GPa": (1000.0, 1.0), "MPa": (1.0, 1.0), "N/mm^2": (1.0, 1.0), "kPa": (1.0, 1000.0),
    "Pa": (1.0, 1_000_000.0),
}
LINEAR_STIFFNESS_UNITS: dict[str, tuple[float, float]] = {
    "N/mm": (1.0, 1.0), "N/m": (1.0, 1000.0), "N/um": (1000.0, 1.0), "kN/mm": (1000.0, 1.0),
    "kN/m": (1.0, 1.0),
}
ROTATIONAL_STIFFNESS_UNITS: dict[str, tuple[float, float]] = {
    "N*mm/rad": (1.0, 1.0), "N*m/rad": (1000.0, 1.0), "kN*m/rad": (1_000_000.0, 1.0),
    "N*mm/deg": (180.0, _PI), "N*m/deg": (180_000.0, _PI),
    "N*m/arcmin": (180_000.0 * 60.0, _PI),
}
AREA_UNITS: dict[str, tuple[float, float]] = {
    "mm^2": (1.0, 1.0), "cm^2": (100.0, 1.0), "m^2": (1_000_000.0, 1.0),
}
SECOND_MOMENT_UNITS: dict[str, tuple[float, float]] = {
    "mm^4": (1.0, 1.0), "cm^4": (10_000.0, 1.0), "m^4": (1e12, 1.0),
}
ACCELERATION_UNITS: dict[str, tuple[float, float]] = {
    "m/s^2": (1000.0, 1.0), "mm/s^2": (1.0, 1.0),
    "g": (9806.65, 1.0),         # standard gravity, 9.80665 m/s^2 (also "gn", "g0")
}
INERTIA_UNITS: dict[str, tuple[float, float]] = {
    "kg*mm^2": (1.0, 1.0), "kg*cm^2": (100.0, 1.0), "kg*m^2": (1_000_000.0, 1.0),
    "g*mm^2": (1.0, 1000.0), "g*cm^2": (1.0, 10.0),
}
UNITS: dict[str, dict[str, tuple[float, float]]] = {
    "length": LENGTH_UNITS, "angle": ANGLE_UNITS, "time": TIME_UNITS,
    "force": FORCE_UNITS, "mass": MASS_UNITS, "torque": TORQUE_UNITS,
    "modulus": MODULUS_UNITS, "linear_stiffness": LINEAR_STIFFNESS_UNITS,
    "rotational_stiffness": ROTATIONAL_STIFFNESS_UNITS, "area": AREA_UNITS,
    "second_moment": SECOND_MOMENT_UNITS, "acceleration": ACCELERATION_UNITS,
    "inertia": INERTIA_UNITS,
}

#: the unit of a bare number where the config's ``units:`` has no say (SPEC.md, "Loads
#: and compliance"): moduli in GPa, accelerations in m/s^2, the rest in library units
DEFAULT_UNITS: dict[str, str] = {
    "length": "mm", "angle": "deg", "time": "s",
    "force": "N", "mass": "kg", "torque": "N*mm", "modulus": "GPa",
    "linear_stiffness": "N/mm", "rotational_stiffness": "N*mm/rad", "area": "mm^2",
    "second_moment": "mm^4", "acceleration": "m/s^2", "inertia": "kg*mm^2",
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
# compound units (ELASTIC_KINDS): spellings after _compound() normalisation -> canonical,
# per kind (a spelling may mean different units of different kinds: g)
_COMPOUND_ALIASES: dict[str, dict[str, str]] = {
    "force": {},
    "mass": {},
    "torque": {"Nmm": "N*mm", "Nm": "N*m", "Ncm": "N*cm", "kNm": "kN*m"},
    "modulus": {"N/mm^2": "N/mm^2", "kN/mm^2": "GPa", "N/m^2": "Pa"},
    "linear_stiffness": {},
    "rotational_stiffness": {"Nmm/rad": "N*mm/rad", "Nm/rad": "N*m/rad",
                             "kNm/rad": "kN*m/rad", "Nmm/deg": "N*mm/deg",
                             "Nm/deg": "N*m/deg", "Nm/arcmin": "N*m/arcmin",
                             "N*mm/°": "N*mm/deg", "N*m/°": "N*m/deg"},
    "area": {},
    "second_moment": {},
    "acceleration": {"m/s/s": "m/s^2", "mm/s/s": "mm/s^2", "gn": "g", "g0": "g"},
    "inertia": {"kgmm^2": "kg*mm^2", "kgcm^2": "kg*cm^2", "kgm^2": "kg*m^2",
                "gmm^2": "g*mm^2", "gcm^2": "g*cm^2"},
}

UNIT_SPELLINGS: dict[str, dict[str, str]] = {
    kind: {**{u: u for u in table},
           **{a: u for a, u in _ALIASES.items() if u is not None and u in table}}
    for kind, table in {"length": LENGTH_UNITS, "angle": ANGLE_UNITS,
                        "time": TIME_UNITS}.items()
}
"""Per quantity kind of the ``units:`` section (and time): every accepted spelling -> the
canonical unit name."""
COMPOUND_SPELLINGS: dict[str, dict[str, str]] = {
    kind: {**{u: u for u in UNITS[kind]}, **_COMPOUND_ALIASES[kind]}
    for kind in ELASTIC_KINDS
}
"""Per loads/compliance kind (:data:`ELASTIC_KINDS`): every accepted spelling, after
normalisation (``"N m/rad"`` is looked up as ``"N*m/rad"``), -> the canonical unit."""

# The largest magnitude accepted per kind, in library units (mm, rad, s; the same per
# second for rates): anything beyond is a typo or hostile input, and would overflow the
# squares of the kinematics into inf and nan.
LIMITS: dict[str, float] = {"length": 1e6, "angle": 1e6 * _PI / 180.0, "time": 1e9,
                            "force": 1e9, "mass": 1e6, "torque": 1e12, "modulus": 1e7,
                            "linear_stiffness": 1e12, "rotational_stiffness": 1e16,
                            "area": 1e12, "second_moment": 1e20, "acceleration": 1e9,
                            "inertia": 1e16}
_LIMIT_TEXT = {"length": "1e6 mm (1 km)", "angle": "1e6 deg", "time": "1e9 s",
               "force": "1e9 N", "mass": "1e6 kg", "torque": "1e12 N*mm",
               "modulus": "1e7 N/mm^2 (10000 GPa)", "linear_stiffness": "1e12 N/mm",
               "rotational_stiffness": "1e16 N*mm/rad", "area": "1e12 mm^2",
               "second_moment": "1e20 mm^4", "acceleration": "1e9 mm/s^2",
               "inertia": "1e16 kg*mm^2"}
_LIMIT_TEXT_RATE = {"length": "1e6 mm/s", "angle": "1e6 deg/s", "time": "1e9 s/s"}

_UNIT_KIND = {u: k for k in ("length", "angle", "time") for u in UNITS[k]}
# compound spellings -> the kind they belong to (the first kind wins: g is a mass)
_COMPOUND_KIND: dict[str, str] = {}
for _k in ELASTIC_KINDS:
    for _s in COMPOUND_SPELLINGS[_k]:
        _COMPOUND_KIND.setdefault(_s, _k)
_SPELLING_EXAMPLES = {"length": ("µm", "micron", "inch"), "angle": ("°", "degrees"),
                      "time": ("sec", "msec"), "force": ("N", "kN"), "mass": ("kg", "g"),
                      "torque": ("N m", "Nm"), "modulus": ("GPa", "N/mm²"),
                      "linear_stiffness": ("N/mm", "kN/mm"),
                      "rotational_stiffness": ("N m/rad", "Nm/rad"),
                      "area": ("mm2", "mm²"), "second_moment": ("mm4", "mm⁴"),
                      "acceleration": ("m/s²", "g"), "inertia": ("kg m²", "kg*mm^2")}
_EXAMPLE = {"length": "0.05 mm", "angle": "0.1 deg", "time": "0.1 s", "force": "50 N",
            "mass": "5 kg", "torque": "500 N*mm", "modulus": "207 GPa",
            "linear_stiffness": "5e4 N/mm", "rotational_stiffness": "2e8 N*mm/rad",
            "area": "700 mm^2", "second_moment": "4e4 mm^4", "acceleration": "9.81 m/s^2",
            "inertia": "2e4 kg*mm^2"}
_EXAMPLE_RATE = {"length": "5 mm/s", "angle": "10 deg/s", "time": "1 s/s"}
_ARTICLE = {"length": "a length", "angle": "an angle", "time": "a time", "force": "a force",
            "mass": "a mass", "torque": "a torque (moment)", "modulus": "a modulus",
            "linear_stiffness": "a linear stiffness",
            "rotational_stiffness": "a rotational stiffness", "area": "an area",
            "second_moment": "a second moment of area", "acceleration": "an acceleration",
            "inertia": "a moment of inertia"}
_ARTICLE_RATE = {"length": "a speed", "angle": "an angular speed", "time": "a rate"}
_PER = {"s": 1.0, "min": 60.0}   # rate denominators: seconds per unit

_NUMBER = r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?"
_QUANTITY_RE = re.compile(rf"^\s*({_NUMBER})\s*(.*?)\s*$")


def unit_names(kind: str) -> list[str]:
    """The canonical unit names of a quantity kind (``"length"`` -> mm, um, m, cm, in)."""
    return list(_table(kind))


def kind_of_unit(unit_text: Any) -> str | None:
    """The quantity kind a unit spelling belongs to (``"N/mm"`` -> ``"linear_stiffness"``,
    ``"deg"`` -> ``"angle"``; ``"g"`` -> ``"mass"``), or None."""
    try:
        u = _spelling(unit_text)
    except _Bad:
        return None
    if u is not None:
        return _UNIT_KIND[u]
    if isinstance(unit_text, str):
        return _COMPOUND_KIND.get(_compound(unit_text))
    return None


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


def _compound(unit_text: str) -> str:
    """A compound unit's spelling normalised: products as ``*``, powers as ``^n``
    (``"N m / rad"``, ``"N·m/rad"`` -> ``"N*m/rad"``; ``"kg m²"`` -> ``"kg*m^2"``;
    ``"mm4"`` -> ``"mm^4"``; ``"µm"`` -> ``"um"``)."""
    t = unit_text.strip()
    for a, b in (("\u00b7", "*"), ("\u22c5", "*"), ("\u00d7", "*"), ("\u2219", "*"),
                 ("**", "^"), ("\u00b2", "^2"), ("\u00b3", "^3"), ("\u2074", "^4"),
                 ("\u00b5", "u"), ("\u03bc", "u")):
        t = t.replace(a, b)
    t = re.sub(r"\s*([*/^])\s*", r"\1", t)
    t = re.sub(r"\s+", "*", t)
    t = re.sub(r"(?<=[A-Za-z])\.(?=[A-Za-z])", "*", t)       # N.m
    t = re.sub(r"(?<=[A-Za-z])([234])(?!\d)", r"^\1", t)     # mm4, m/s2
    return t


def _compound_lookup(unit_text: Any, kind: str) -> str | None:
    if not isinstance(unit_text, str):
        return None
    return COMPOUND_SPELLINGS[kind].get(_compound(unit_text))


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
    if kind in ELASTIC_KINDS:
        u = _compound_lookup(unit, kind)
        if u is not None:
            return u
    try:
        u = _spelling(unit)
    except _Bad:
        u = None
    if u not in table:
        shown = f"'{unit}'" if isinstance(unit, str) else describe(unit)
        other = _UNIT_KIND.get(u) or kind_of_unit(unit)
        found = f" ({_ARTICLE[other]} unit)" if other else ""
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
                 "time": "'±0.1 s' or '+0.1/-0.05 s'",
                 "mass": "'±0.5 kg' or '+0.5/-0.2 kg'"}


def _expected_band(kind: str) -> str:
    example = _EXAMPLE_BAND.get(kind) or f"'±{_EXAMPLE[kind]}'"
    return (f"expected a tolerance like {example} "
            f"(units: {', '.join(_table(kind))})")


def _normalise(text: str) -> str:
    # unicode minus and plus-minus spellings; NBSP and thin spaces
    return (text.replace("\u2212", "-").replace("\u2213", "±")
            .replace("\u00a0", " ").replace("\u2009", " ").replace("\u202f", " "))


def _looks_like_band(text: str) -> bool:
    t = text.strip()
    return t.startswith(("±", "+-", "+/-"))


def _lookup(unit_text: str, kind: str) -> str:
    if kind in ELASTIC_KINDS:
        u = _compound_lookup(unit_text, kind)
        if u is not None:
            return u
    u = _spelling(unit_text)
    if u is None:
        found = _COMPOUND_KIND.get(_compound(unit_text))
        if found is None:
            raise _Bad(f"unknown unit '{unit_text}'", True)
        raise _Bad(_ARTICLE[found], True)
    found = _UNIT_KIND[u]
    if found != kind:
        raise _Bad(_ARTICLE[found], True)
    return u


def _short(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."
