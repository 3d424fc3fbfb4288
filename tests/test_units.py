"""Quantities and tolerance bands with units -> library units (mm, rad, s)."""

from __future__ import annotations

import math

import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from screwerr.errors import UnitError
from screwerr.maths.units import (ANGLE_UNITS, LENGTH_UNITS, LIMITS, UNIT_SPELLINGS,
                            canonical_unit, from_library, parse_band, parse_quantity,
                            to_library, unit_names)

DEG = math.pi / 180


@pytest.mark.parametrize("text, kind, expected", [
    ("0.05 mm", "length", 0.05),
    ("12 um", "length", 0.012),
    ("12 µm", "length", 0.012),
    ("12µm", "length", 0.012),
    ("1 m", "length", 1000.0),
    ("0.5 cm", "length", 5.0),
    ("0.01 in", "length", 0.254),
    ("0.1 deg", "angle", 0.1 * math.pi / 180),
    ("0.1°", "angle", 0.1 * math.pi / 180),
    ("30 arcsec", "angle", 30 / 3600 * math.pi / 180),
    ("2 arcmin", "angle", 2 / 60 * math.pi / 180),
    ("0.002 rad", "angle", 0.002),
    ("3 mrad", "angle", 0.003),
    ("5 urad", "angle", 5e-6),
    ("2 s", "time", 2.0),
    ("500 ms", "time", 0.5),
    ("+0.05 mm", "length", 0.05),
    ("-0.05 mm", "length", -0.05),
    ("\u22120.05 mm", "length", -0.05),
    (".5 mm", "length", 0.5),
    ("1e-3 mm", "length", 1e-3),
])
def test_quantity_strings(text, kind, expected):
    assert parse_quantity(text, kind, {"length": "mm", "angle": "deg", "time": "s"}[kind]) \
        == pytest.approx(expected, rel=1e-15, abs=0)


def test_exact_conversions():
    assert parse_quantity("30 arcsec", "angle", "deg") == 30 / 3600 * math.pi / 180
    assert parse_quantity("12 um", "length", "mm") == 0.012
    assert parse_quantity("0.1 deg", "angle", "rad") == 0.1 * math.pi / 180


def test_bare_numbers_take_the_default_unit():
    assert parse_quantity(2, "angle", "deg") == pytest.approx(2 * DEG, rel=1e-15)
    assert parse_quantity(2.5, "length", "um") == pytest.approx(0.0025, rel=1e-15)
    assert parse_quantity("2.5", "length", "cm") == 25.0
    assert parse_quantity(3, "angle", "rad") == 3.0


def test_rates():
    assert parse_quantity("10 deg/s", "angle", "deg", rate=True) == pytest.approx(10 * DEG)
    assert parse_quantity("5 mm/s", "length", "mm", rate=True) == 5.0
    assert parse_quantity("60 mm/min", "length", "mm", rate=True) == 1.0
    assert parse_quantity(4, "angle", "deg", rate=True) == pytest.approx(4 * DEG)
    with pytest.raises(UnitError, match=r"expected an angular speed like '10 deg/s'.*"
                                        r"got '10 deg' \(an angle, not per second\)"):
        parse_quantity("10 deg", "angle", "deg", rate=True)
    with pytest.raises(UnitError, match=r"got '10 deg/h'"):
        parse_quantity("10 deg/h", "angle", "deg", rate=True)


def test_wrong_quantity_message():
    with pytest.raises(UnitError) as info:
        parse_quantity("0.1 deg", "length", "mm")
    assert str(info.value) == ("expected a length like '0.05 mm' (units: mm, um, m, cm, in), "
                               "got '0.1 deg' (an angle)")
    with pytest.raises(UnitError, match=r"expected an angle like '0.1 deg' \(units: deg, rad, "
                                        r"mrad, urad, arcmin, arcsec\), got '3 mm' \(a length\)"):
        parse_quantity("3 mm", "angle", "deg")
    with pytest.raises(UnitError, match=r"expected a time .* got '3 deg' \(an angle\)"):
        parse_quantity("3 deg", "time", "s")


@pytest.mark.parametrize("value, detail", [
    ("0.05 mmm", r"'0.05 mmm' \(unknown unit 'mmm'\)"),
    ("abc", r"'abc' \(not a number\)"),
    ("", r"'' \(not a number\)"),
    (True, r"True \(a yes/no value\)"),
    (None, r"nothing \(null\)"),
    ([1, 2], r"\[1, 2\] \(a list\)"),
    ({"a": 1}, r"\{'a': 1\} \(a mapping\)"),
    (float("nan"), r"nan \(not a finite number\)"),
    ("inf mm", r"'inf mm' \(not a number\)"),
    ("±0.05 mm", r"'±0.05 mm' \(a tolerance band; one value is expected here\)"),
])
def test_bad_quantities(value, detail):
    with pytest.raises(UnitError, match=r"^expected a length like '0.05 mm' \(units: mm, um, "
                                        r"m, cm, in\), got " + detail + "$"):
        parse_quantity(value, "length", "mm")


def test_bad_default_unit():
    with pytest.raises(UnitError, match="unknown length unit 'deg'"):
        parse_quantity(1, "length", "deg")


@pytest.mark.parametrize("value, expected", [
    ("±0.05 mm", (-0.05, 0.05)),
    ("+-0.05 mm", (-0.05, 0.05)),
    ("+/-0.05 mm", (-0.05, 0.05)),
    ("± 0.05", (-0.05, 0.05)),
    (0.05, (-0.05, 0.05)),
    ("0.05 mm", (-0.05, 0.05)),
    ("0.05", (-0.05, 0.05)),
    ("±50 um", (-0.05, 0.05)),
    ("+0.02/-0.05 mm", (-0.05, 0.02)),
    ("-0.05/+0.02 mm", (-0.05, 0.02)),
    ("-0.05/+0.02", (-0.05, 0.02)),
    ("+20 um/-0.05 mm", (-0.05, 0.02)),
    ("0/-25 um", (-0.025, 0.0)),
    ("+25/+10 um", (0.01, 0.025)),
    (0, (0.0, 0.0)),
])
def test_bands(value, expected):
    low, high = parse_band(value, "length", "mm")
    assert low == pytest.approx(expected[0], rel=1e-15, abs=1e-18)
    assert high == pytest.approx(expected[1], rel=1e-15, abs=1e-18)


def test_band_default_and_angle_units():
    assert parse_band("±30 arcsec", "angle", "deg") == (-30 / 3600 * math.pi / 180,
                                                       30 / 3600 * math.pi / 180)
    low, high = parse_band(0.01, "angle", "deg")
    assert high == pytest.approx(0.01 * DEG, rel=1e-15) and low == -high
    assert parse_band("+0.02/-0.05", "length", "um") == pytest.approx((-5e-5, 2e-5))


@pytest.mark.parametrize("value, shown", [
    ("-0.05 mm", "'-0.05 mm'"), (-0.05, "-0.05"), ("±-0.05", "'±-0.05'"),
])
def test_negative_tolerance(value, shown):
    with pytest.raises(UnitError, match=r"^a tolerance must not be negative, got "
                                        + shown.replace("+", r"\+") + "$"):
        parse_band(value, "length", "mm")


def test_bad_bands():
    with pytest.raises(UnitError, match=r"expected a length like '0.05 mm'.*got '±0.1 deg' "
                                        r"\(an angle\)"):
        parse_band("±0.1 deg", "length", "mm")
    with pytest.raises(UnitError, match=r"expected a tolerance like '±0.05 mm' or "
                                        r"'\+0.02/-0.05 mm'.*got 'wide'"):
        parse_band("wide", "length", "mm")
    with pytest.raises(UnitError, match=r"got '1/2/3'"):
        parse_band("1/2/3", "length", "mm")
    with pytest.raises(UnitError, match=r"got nothing \(null\)"):
        parse_band(None, "length", "mm")
    with pytest.raises(UnitError, match=r"got True"):
        parse_band(True, "length", "mm")


def test_unit_tables():
    assert unit_names("length") == ["mm", "um", "m", "cm", "in"]
    assert unit_names("angle") == ["deg", "rad", "mrad", "urad", "arcmin", "arcsec"]
    assert set(LENGTH_UNITS) == {"mm", "um", "m", "cm", "in"}
    assert set(ANGLE_UNITS) == {"deg", "rad", "mrad", "urad", "arcmin", "arcsec"}
    with pytest.raises(ValueError, match="unknown quantity kind"):
        unit_names("luminosity")


@given(x=st.floats(-1e6, 1e6, allow_nan=False),
       unit=st.sampled_from(["mm", "um", "m", "cm", "in"]))
def test_length_round_trip(x, unit):
    assert from_library(to_library(x, unit, "length"), unit, "length") == \
        pytest.approx(x, rel=1e-12, abs=1e-300)
    assume(abs(to_library(x, unit, "length")) <= LIMITS["length"])
    assert parse_quantity(f"{x!r} {unit}", "length", "mm") == to_library(x, unit, "length")


@given(x=st.floats(-1e6, 1e6, allow_nan=False),
       unit=st.sampled_from(["deg", "rad", "mrad", "urad", "arcmin", "arcsec"]))
def test_angle_round_trip(x, unit):
    assert from_library(to_library(x, unit, "angle"), unit, "angle") == \
        pytest.approx(x, rel=1e-12, abs=1e-300)
    assume(abs(to_library(x, unit, "angle")) <= LIMITS["angle"])
    assert parse_quantity(x, "angle", unit) == to_library(x, unit, "angle")


@pytest.mark.parametrize("value, kind, default", [
    ("1e200", "length", "mm"), (1e200, "length", "mm"), ("2e6 mm", "length", "mm"),
    ("1001 m", "length", "mm"), (2e6, "angle", "deg"), ("1e10 s", "time", "s"),
    ("2e6 mm/s", "length", "mm"),
])
def test_absurd_magnitudes_are_refused(value, kind, default):
    with pytest.raises(UnitError, match=r"\(beyond ±1e\d [a-z/]+.*, the largest \w+ "
                                        r"accepted\)$"):
        parse_quantity(value, kind, default, rate=str(value).endswith("/s"))
    with pytest.raises(UnitError, match="not a finite number"):
        parse_quantity("1e400 mm", "length", "mm")
    assert parse_quantity("1e6 mm", "length", "mm") == 1e6          # the limit itself
    with pytest.raises(UnitError, match=r"the largest length accepted"):
        parse_band("±1e200 mm", "length", "mm")


@pytest.mark.parametrize("spelling, kind, canonical", [
    ("um", "length", "um"), ("µm", "length", "um"), ("μm", "length", "um"),
    ("micron", "length", "um"), ("microns", "length", "um"), ("micrometre", "length", "um"),
    ("MM", "length", "mm"), ("inch", "length", "in"), ("°", "angle", "deg"),
    ("degrees", "angle", "deg"), ("Deg", "angle", "deg"), ("arcseconds", "angle", "arcsec"),
    ("µrad", "angle", "urad"),
])
def test_one_spelling_table_for_values_and_defaults(spelling, kind, canonical):
    """A spelling is accepted alike as a value's unit and as the default unit."""
    assert UNIT_SPELLINGS[kind].get(spelling, canonical) == canonical
    assert canonical_unit(spelling, kind) == canonical
    one = to_library(1.0, canonical, kind)
    assert parse_quantity(f"12 {spelling}", kind, "mm" if kind == "length" else "deg") \
        == pytest.approx(12 * one, rel=1e-15)
    assert parse_quantity(12, kind, spelling) == pytest.approx(12 * one, rel=1e-15)


def test_unknown_default_unit_names_the_choices():
    with pytest.raises(UnitError, match=r"unknown length unit 'deg' \(an angle unit\); "
                                        r"expected one of mm, um, m, cm, in"):
        canonical_unit("deg", "length")
    with pytest.raises(UnitError, match="is ambiguous"):
        parse_quantity("3 '", "angle", "deg")
