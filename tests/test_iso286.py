"""Tests of screwerr.maths.iso286 against published ISO 286-1/286-2 table values."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from screwerr.maths import iso286
from screwerr.errors import FitError, ScrewerrError
from screwerr.maths.iso286 import (
    GRADES,
    HOLE_LETTERS,
    SHAFT_LETTERS,
    Fit,
    hole_deviations_um,
    it_tolerance_um,
    make_fit,
    parse_fit,
    shaft_deviations_um,
)

# One size inside every fine size step, plus every step's upper bound (inclusive limit).
_FINE = iso286._FINE_UPPER_MM
SIZES_MM = sorted({0.5, 1.0, 1.5}
                  | {float(u) for u in _FINE}
                  | {(lo + hi) / 2.0 for lo, hi in zip((0,) + _FINE[:-1], _FINE)})


# --------------------------------------------------------------------------------------
# IT grades (ISO 286-1 Table 1)
# --------------------------------------------------------------------------------------
IT_ROW_30_50 = {"01": 0.6, "0": 1, "1": 1.5, "2": 2.5, "3": 4, "4": 7, "5": 11, "6": 16,
                "7": 25, "8": 39, "9": 62, "10": 100, "11": 160, "12": 250, "13": 390,
                "14": 620, "15": 1000, "16": 1600, "17": 2500, "18": 3900}
IT_ROW_250_315 = {"01": 2.5, "0": 4, "1": 6, "2": 8, "3": 12, "4": 16, "5": 23, "6": 32,
                  "7": 52, "8": 81, "9": 130, "10": 210, "11": 320, "12": 520, "13": 810,
                  "14": 1300, "15": 2100, "16": 3200, "17": 5200, "18": 8100}


@pytest.mark.parametrize("grade,value", sorted(IT_ROW_30_50.items()))
def test_it_row_30_50(grade, value):
    assert it_tolerance_um(40, grade) == value
    assert it_tolerance_um(50, grade) == value  # 50 mm is in "above 30 up to 50"


@pytest.mark.parametrize("grade,value", sorted(IT_ROW_250_315.items()))
def test_it_row_250_315(grade, value):
    assert it_tolerance_um(300, grade) == value


def test_it01_and_it18_columns():
    it01 = [0.3, 0.4, 0.4, 0.5, 0.6, 0.6, 0.8, 1, 1.2, 2, 2.5, 3, 4]
    it18 = [1400, 1800, 2200, 2700, 3300, 3900, 4600, 5400, 6300, 7200, 8100, 8900, 9700]
    for upper, v01, v18 in zip(iso286._MAIN_UPPER_MM, it01, it18):
        assert it_tolerance_um(upper, "01") == v01
        assert it_tolerance_um(upper, "IT01") == v01
        assert it_tolerance_um(upper, 18) == v18


def test_it_other_published_values():
    assert it_tolerance_um(2, 7) == 10
    assert it_tolerance_um(3, 6) == 6
    assert it_tolerance_um(3.0001, 6) == 8
    assert it_tolerance_um(8, 9) == 36
    assert it_tolerance_um(100, 7) == 35
    assert it_tolerance_um(150, 8) == 63
    assert it_tolerance_um(200, 11) == 290
    assert it_tolerance_um(350, 10) == 230
    assert it_tolerance_um(500, 6) == 40
    assert it_tolerance_um(20, 0) == 1
    assert it_tolerance_um(20, "0") == 1


@pytest.mark.parametrize("grade", [7, "7", "IT7", "it7", " IT7 "])
def test_it_grade_spellings(grade):
    assert it_tolerance_um(40, grade) == 25


def test_it14_to_18_not_up_to_1mm():
    assert it_tolerance_um(1.0001, 14) == 250
    assert it_tolerance_um(1, 13) == 140
    for g in range(14, 19):
        with pytest.raises(FitError, match=r"IT14 to IT18 only above 1 mm"):
            it_tolerance_um(1, g)


@pytest.mark.parametrize("grade", [19, -1, "IT19", "00", "07", "1.5", "x", None, True, 7.0])
def test_it_bad_grade(grade):
    with pytest.raises(FitError, match=r"unknown IT grade .*expected 01, 0 or 1 to 18"):
        it_tolerance_um(40, grade)


@pytest.mark.parametrize("nominal", [0, -1, 500.0001, 600, math.nan, math.inf])
def test_it_bad_nominal(nominal):
    with pytest.raises(FitError, match=r"expected a nominal size above 0 and up to 500 mm"):
        it_tolerance_um(nominal, 7)


def test_delta_table_is_it_difference():
    # The published delta table (Table 3) equals IT_n - IT_(n-1) above 3 mm, 0 up to 3 mm.
    for n, row in iso286._DELTA_UM.items():
        assert row[0] == 0
        for i in range(1, len(row)):
            upper = iso286._MAIN_UPPER_MM[i]
            assert row[i] == pytest.approx(
                it_tolerance_um(upper, n) - it_tolerance_um(upper, n - 1), abs=1e-9)


def test_it_grows_with_grade_and_size():
    for upper in iso286._MAIN_UPPER_MM:
        values = [it_tolerance_um(upper, g) for g in GRADES]
        assert values == sorted(values) and len(set(values)) == len(values)
    for g in GRADES:
        values = [it_tolerance_um(u, g) for u in iso286._MAIN_UPPER_MM]
        assert values == sorted(values)


# --------------------------------------------------------------------------------------
# Limit deviations of published classes (ISO 286-2 values)
# --------------------------------------------------------------------------------------
SHAFT_CASES = [
    (40, "g6", (-25, -9)),
    (25, "p6", (22, 35)),
    (50, "k6", (2, 18)),
    (100, "js6", (-11, 11)),
    (18, "f7", (-34, -16)),       # 18 lies in 10-18
    (18.001, "f7", (-41, -20)),   # just above: 18-30
    (65, "s6", (53, 72)),         # 50-65
    (66, "s6", (59, 78)),         # 65-80
    (160, "h9", (-100, 0)),
    (8, "g6", (-14, -5)),
    (5, "g6", (-12, -4)),
    (5, "c9", (-100, -70)),
    (5, "b9", (-170, -140)),
    (12, "d9", (-93, -50)),
    (40, "e8", (-89, -50)),
    (35, "c11", (-280, -120)),
    (45, "c11", (-290, -130)),
    (45, "b9", (-242, -180)),
    (90, "b9", (-307, -220)),
    (40, "a11", (-470, -310)),
    (110, "f7", (-71, -36)),
    (2, "h6", (-6, 0)),
    (20, "u6", (41, 54)),         # 18-24
    (27, "u6", (48, 61)),         # 24-30
    (27, "t6", (41, 54)),
    (12, "x6", (40, 51)),         # 10-14
    (16, "x6", (45, 56)),         # 14-18
    (16, "v6", (39, 50)),
    (60, "r6", (41, 60)),
    (70, "r6", (43, 62)),
    (12, "k6", (1, 12)),
    (12, "m6", (7, 18)),
    (12, "n6", (12, 23)),
    (12, "p6", (18, 29)),
    (40, "k5", (2, 13)),
    (40, "k8", (0, 39)),          # k above IT7: ei = 0
    (40, "k3", (0, 4)),           # k up to IT3: ei = 0
    (40, "m6", (9, 25)),
    (40, "n6", (17, 33)),
    (40, "j5", (-5, 6)),
    (40, "j6", (-5, 11)),
    (40, "j7", (-10, 15)),
    (2, "j8", (-6, 8)),
    (300, "j7", (-26, 26)),
    (110, "y6", (254, 276)),
    (45, "z6", (136, 152)),
    (45, "zc9", (325, 387)),
    (8, "js6", (-4.5, 4.5)),
    (40, "js7", (-12.5, 12.5)),
    (5, "cd7", (-58, -46)),
    (5, "ef7", (-26, -14)),
    (5, "fg7", (-18, -6)),
    (420, "s6", (232, 272)),
    (480, "s6", (252, 292)),
    (2, "h01", (-0.3, 0)),
]

HOLE_CASES = [
    (40, "H7", (0, 25)),
    (30, "K7", (-15, 6)),         # ES = -2 + delta(8)
    (30, "M7", (-21, 0)),
    (30, "N7", (-28, -7)),
    (10, "F8", (13, 35)),
    (12, "K6", (-9, 2)),
    (12, "K7", (-12, 6)),
    (12, "M6", (-15, -4)),
    (12, "M7", (-18, 0)),
    (12, "N6", (-20, -9)),
    (12, "N7", (-23, -5)),
    (12, "P6", (-26, -15)),
    (12, "P7", (-29, -11)),
    (12, "R7", (-34, -16)),
    (12, "S7", (-39, -21)),
    (12, "U7", (-44, -26)),
    (12, "X7", (-51, -33)),
    (16, "X7", (-56, -38)),
    (12, "JS6", (-5.5, 5.5)),
    (12, "JS7", (-9, 9)),
    (12, "G7", (6, 24)),
    (12, "D8", (50, 77)),
    (12, "C9", (95, 138)),
    (45, "K7", (-18, 7)),
    (45, "M6", (-20, -4)),
    (45, "N6", (-28, -12)),
    (45, "P7", (-42, -17)),
    (45, "R7", (-50, -25)),
    (45, "S7", (-59, -34)),
    (45, "T7", (-70, -45)),
    (45, "U7", (-86, -61)),
    (45, "A11", (320, 480)),
    (45, "C11", (130, 290)),
    (45, "D9", (80, 142)),
    (45, "E9", (50, 112)),
    (45, "F7", (25, 50)),
    (45, "G7", (9, 34)),
    (20, "U7", (-54, -33)),
    (60, "S7", (-72, -42)),
    (60, "R7", (-60, -30)),
    (5, "X7", (-36, -24)),
    (300, "M6", (-41, -9)),       # Table 3 special case (not -11)
    (300, "M7", (-52, 0)),
    (2, "K7", (-10, 0)),          # up to 3 mm the special rule does not apply
    (2, "M7", (-12, -2)),
    (2, "N7", (-14, -4)),
    (2, "P7", (-16, -6)),
    (2, "S7", (-24, -14)),
    (2, "N9", (-29, -4)),         # N above IT8 up to 3 mm: ES = -4
    (5, "N9", (-30, 0)),          # N above IT8 above 3 mm: ES = 0
    (40, "K9", (-62, 0)),
    (40, "M9", (-71, -9)),        # M above IT8: ES = -ei
    (40, "P8", (-65, -26)),       # P above IT7: ES = -ei
    (40, "J6", (-6, 10)),
    (40, "J7", (-11, 14)),
    (40, "J8", (-15, 24)),
    (2, "J7", (-6, 4)),
    (450, "J8", (-31, 66)),
    (5, "CD8", (46, 64)),
]


@pytest.mark.parametrize("nominal,cls,expected", SHAFT_CASES)
def test_shaft_published(nominal, cls, expected):
    assert shaft_deviations_um(nominal, cls) == pytest.approx(expected, abs=1e-9)


@pytest.mark.parametrize("nominal,cls,expected", HOLE_CASES)
def test_hole_published(nominal, cls, expected):
    assert hole_deviations_um(nominal, cls) == pytest.approx(expected, abs=1e-9)


def test_return_types_are_float_tuples():
    for value in hole_deviations_um(40, "H7") + shaft_deviations_um(40, "g6"):
        assert type(value) is float
    assert math.copysign(1.0, hole_deviations_um(40, "H7")[0]) == 1.0  # no -0.0


def test_js_round_even_option():
    # Default: exactly +/- IT/2.  Option: odd IT of grades 7..11 rounded down to even first.
    assert shaft_deviations_um(40, "js7", js_round_even=True) == (-12.0, 12.0)
    assert hole_deviations_um(20, "JS7", js_round_even=True) == (-10.0, 10.0)
    assert hole_deviations_um(20, "JS8", js_round_even=True) == (-16.0, 16.0)
    assert shaft_deviations_um(5, "js11", js_round_even=True) == (-37.0, 37.0)
    assert shaft_deviations_um(200, "js10", js_round_even=True) == (-92.0, 92.0)
    assert shaft_deviations_um(40, "js8", js_round_even=True) == (-19.0, 19.0)
    # unaffected: even IT, or grades outside 7..11
    assert shaft_deviations_um(40, "js9", js_round_even=True) == (-31.0, 31.0)
    assert shaft_deviations_um(8, "js6", js_round_even=True) == (-4.5, 4.5)
    assert shaft_deviations_um(40, "js12", js_round_even=True) == (-125.0, 125.0)
    assert parse_fit("40 JS7/h6", js_round_even=True).hole_ES_um == 12.0
    assert make_fit(40, "H7", "js7", js_round_even=True).shaft_es_um == 12.0


# --------------------------------------------------------------------------------------
# Fits
# --------------------------------------------------------------------------------------
def test_fit_40_H7_g6():
    fit = parse_fit("40 H7/g6")
    assert fit == Fit(40.0, "H7", "g6", 0.0, 25.0, -25.0, -9.0)
    assert fit.clearance_min_um == 9
    assert fit.clearance_max_um == 50
    assert fit.kind == "clearance"
    assert fit.to_json_dict() == {
        "nominal_mm": 40.0,
        "hole": {"designation": "H7", "EI_um": 0.0, "ES_um": 25.0},
        "shaft": {"designation": "g6", "ei_um": -25.0, "es_um": -9.0},
        "clearance_min_um": 9.0,
        "clearance_max_um": 50.0,
        "kind": "clearance",
        "fit_kind": "clearance",
    }


def test_fit_kinds():
    p6 = parse_fit("25 H7/p6")          # H7 0/+21, p6 +22/+35
    assert (p6.clearance_min_um, p6.clearance_max_um, p6.kind) == (-35, -1, "interference")
    k6 = parse_fit("40 H7/k6")          # H7 0/+25, k6 +2/+18
    assert (k6.clearance_min_um, k6.clearance_max_um, k6.kind) == (-18, 23, "transition")
    h6 = parse_fit("40 H7/h6")          # zero minimum clearance counts as clearance
    assert (h6.clearance_min_um, h6.kind) == (0, "clearance")
    assert parse_fit("40 H7/s6").kind == "interference"
    assert parse_fit("40 G7/h6").kind == "clearance"
    assert parse_fit("40 N7/h6").kind == "transition"
    assert parse_fit("40 S7/h6").kind == "interference"


@pytest.mark.parametrize("text", [
    "40 H7/g6", "40H7/g6", "40 H7 / g6", "Ø40 H7/g6", "ø40 H7/g6", "⌀40 H7/g6",
    "40 mm H7/g6", "40mm H7/g6", "40 H7 g6", "  40 H7/g6  ", "40.0 H7/g6", "Ø 40 mm H7 / g6",
])
def test_parse_fit_forms(text):
    assert parse_fit(text) == make_fit(40, "H7", "g6")


def test_parse_fit_fractional_and_two_letter_classes():
    fit = parse_fit("12.5 H7/g6")
    assert fit.nominal_mm == 12.5
    assert (fit.hole_EI_um, fit.hole_ES_um, fit.shaft_ei_um, fit.shaft_es_um) == (0, 18, -17, -6)
    fit = parse_fit("40 JS7/js6")
    assert (fit.hole, fit.shaft) == ("JS7", "js6")
    fit = parse_fit("110 H8/zc8")   # 100-120 mm
    assert fit.shaft_ei_um == 690 and fit.kind == "interference"
    fit = parse_fit("5 H01/h01")
    assert fit.hole_ES_um == pytest.approx(0.4)


# --------------------------------------------------------------------------------------
# Errors
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("text,pattern", [
    ("40 H7/q6", r"^fit '40 H7/q6': unknown shaft letter 'q'; expected one of a, b, c, cd, "),
    ("40 Q7/g6", r"unknown hole letter 'Q'; expected one of A, B, C, CD, "),
    ("600 H7/g6", r"^fit '600 H7/g6': .*expected a nominal size above 0 and up to 500 mm"),
    ("0 H7/g6", r"expected a nominal size above 0 and up to 500 mm"),
    ("500.5 H7/g6", r"expected a nominal size above 0 and up to 500 mm"),
    ("40 H7/j4", r"j4 does not exist; j is defined for grades 5 to 8"),
    ("40 J5/h6", r"J5 does not exist; J is defined for grades 6 to 8"),
    ("40 H7/j8", r"j8 is not defined by ISO 286 at 40 mm; it exists only for nominal sizes "
                 r"up to 3 mm"),
    ("40 H7", r"expected '<nominal> <hole>/<shaft>' like '40 H7/g6'"),
    ("H7/g6", r"expected '<nominal> <hole>/<shaft>' like '40 H7/g6'"),
    ("40 H7/g6/f7", r"expected '<nominal> <hole>/<shaft>' like '40 H7/g6'"),
    ("forty H7/g6", r"expected '<nominal> <hole>/<shaft>' like '40 H7/g6'"),
    ("", r"expected '<nominal> <hole>/<shaft>' like '40 H7/g6'"),
    ("40 h7/g6", r"hole classes are upper case \(H7\), shaft classes lower case \(g6\)"),
    ("40 H7/G6", r"hole classes are upper case \(H7\), shaft classes lower case \(g6\)"),
    ("40 g6/H7", r"hole classes are upper case \(H7\), shaft classes lower case \(g6\)"),
    ("40 Js7/h6", r"hole classes are upper case \(H7\), shaft classes lower case \(g6\)"),
    ("40 H19/g6", r"H19 has no IT grade '19'"),
    ("40 H7/g00", r"g00 has no IT grade '00'"),
    ("20 H7/cd7", r"cd7 is not defined by ISO 286 at 20 mm; it exists only for nominal sizes "
                  r"up to 10 mm"),
    ("20 CD7/h6", r"CD7 is not defined"),
    ("12 H7/ef7", r"ef7 is not defined"),
    ("12 FG7/h6", r"FG7 is not defined"),
    ("20 H7/t6", r"t6 is not defined by ISO 286 at 20 mm; it exists only for nominal sizes "
                 r"above 24 up to 500 mm"),
    ("24 T7/h6", r"T7 is not defined"),
    ("10 H7/v6", r"v6 is not defined .* above 14 up to 500 mm"),
    ("18 Y7/h6", r"Y7 is not defined .* above 18 up to 500 mm"),
    ("1 H11/a11", r"a11 is not used for nominal sizes up to and including 1 mm"),
    ("0.5 B11/h11", r"B11 is not used for nominal sizes up to and including 1 mm"),
    ("1 N9/h9", r"N9 is not used for nominal sizes up to and including 1 mm"),
    ("1 H14/h14", r"IT14 is not used for nominal sizes up to and including 1 mm"),
    ("40 K2/h1", r"K2 does not exist; K is defined for grades 3 to 18"),
    ("40 P01/h01", r"P01 does not exist; P is defined for grades 3 to 18"),
])
def test_parse_fit_errors(text, pattern):
    with pytest.raises(FitError, match=pattern) as info:
        parse_fit(text)
    assert "\n" not in str(info.value)
    assert str(info.value).startswith(f"fit {text!r}: ")


def test_fit_error_is_screwerr_error_and_non_text():
    assert issubclass(FitError, ScrewerrError)
    with pytest.raises(FitError, match=r"expected '<nominal> <hole>/<shaft>'"):
        parse_fit(40)  # type: ignore[arg-type]


@pytest.mark.parametrize("cls,pattern", [
    ("g6", r"hole classes are upper case \(H7\), shaft classes lower case \(g6\)"),
    ("H", r"malformed hole class 'H'; expected a letter and an IT grade like 'H7'"),
    ("H7x", r"malformed hole class"),
    ("W7", r"unknown hole letter 'W'"),
    ("I7", r"unknown hole letter 'I'"),
    (7, r"is not text"),
])
def test_hole_class_errors(cls, pattern):
    with pytest.raises(FitError, match=r"^hole class .* at 40 mm: .*" + pattern):
        hole_deviations_um(40, cls)


@pytest.mark.parametrize("cls,pattern", [
    ("H7", r"hole classes are upper case \(H7\), shaft classes lower case \(g6\)"),
    ("g", r"malformed shaft class 'g'; expected a letter and an IT grade like 'g6'"),
    ("l6", r"unknown shaft letter 'l'; expected one of a, b, c, cd, d, e, ef, f, fg, g, h, "
           r"js, j, k, m, n, p, r, s, t, u, v, x, y, z, za, zb, zc$"),
    ("j9", r"j9 does not exist; j is defined for grades 5 to 8"),
])
def test_shaft_class_errors(cls, pattern):
    with pytest.raises(FitError, match=r"^shaft class .* at 40 mm: .*" + pattern):
        shaft_deviations_um(40, cls)


@pytest.mark.parametrize("nominal", [0, -5, 501, math.nan, "40", None, True])
def test_deviation_bad_nominal(nominal):
    with pytest.raises(FitError, match=r"expected a nominal size above 0 and up to 500 mm"):
        hole_deviations_um(nominal, "H7")
    with pytest.raises(FitError, match=r"expected a nominal size above 0 and up to 500 mm"):
        shaft_deviations_um(nominal, "g6")


def test_make_fit_errors():
    with pytest.raises(FitError, match=r"^fit 40 'H7'/'q6': unknown shaft letter 'q'"):
        make_fit(40, "H7", "q6")


# --------------------------------------------------------------------------------------
# Properties over every letter, grade and size step
# --------------------------------------------------------------------------------------
def _defined(func, nominal, cls):
    try:
        return func(nominal, cls)
    except FitError:
        return None


@pytest.mark.parametrize("letter", SHAFT_LETTERS)
def test_shaft_width_is_it(letter):
    count = 0
    for nominal in SIZES_MM:
        for grade in GRADES:
            dev = _defined(shaft_deviations_um, nominal, f"{letter}{grade}")
            if dev is None:
                continue
            count += 1
            ei, es = dev
            assert es - ei == pytest.approx(it_tolerance_um(nominal, grade), abs=1e-9)
    assert count > 0


@pytest.mark.parametrize("letter", HOLE_LETTERS)
def test_hole_width_is_it(letter):
    count = 0
    for nominal in SIZES_MM:
        for grade in GRADES:
            dev = _defined(hole_deviations_um, nominal, f"{letter}{grade}")
            if dev is None:
                continue
            count += 1
            EI, ES = dev
            assert ES - EI == pytest.approx(it_tolerance_um(nominal, grade), abs=1e-9)
    assert count > 0


@pytest.mark.parametrize("letter", ["a", "b", "c", "cd", "d", "e", "ef", "f", "fg", "g", "h"])
def test_holes_a_to_h_mirror_shafts(letter):
    for nominal in SIZES_MM:
        for grade in GRADES:
            shaft = _defined(shaft_deviations_um, nominal, f"{letter}{grade}")
            hole = _defined(hole_deviations_um, nominal, f"{letter.upper()}{grade}")
            assert (shaft is None) == (hole is None)
            if shaft is not None:
                assert hole[0] == -shaft[1]   # EI = -es
                assert hole[1] == -shaft[0]   # and so ES = -ei


def test_js_symmetric_and_equal_for_holes_and_shafts():
    for nominal in SIZES_MM:
        for grade in GRADES:
            js = _defined(shaft_deviations_um, nominal, f"js{grade}")
            JS = _defined(hole_deviations_um, nominal, f"JS{grade}")
            assert js == JS
            if js is not None:
                assert js[0] == -js[1]


@pytest.mark.parametrize("letter,grades", [
    ("K", range(5, 9)),      # k of grade n-1 in 4..7 uses the tabulated column
    ("M", range(3, 9)),
    ("N", range(3, 9)),
] + [(letter, range(3, 8)) for letter in HOLE_LETTERS[HOLE_LETTERS.index("P"):]])
def test_special_rule_makes_hole_and_shaft_basis_fits_equal(letter, grades):
    # Purpose of ES = -ei + delta: H_n/x_(n-1) and X_n/h_(n-1) give the same clearances.
    checked = 0
    for nominal in SIZES_MM:
        if nominal <= 3:
            continue  # the special rule does not apply up to 3 mm
        for n in grades:
            if letter == "M" and n == 6 and 250 < nominal <= 315:
                continue  # published special case M6, 250-315 mm
            try:
                hole_basis = make_fit(nominal, f"H{n}", f"{letter.lower()}{n - 1}")
                shaft_basis = make_fit(nominal, f"{letter}{n}", f"h{n - 1}")
            except FitError:
                continue
            checked += 1
            assert hole_basis.clearance_min_um == pytest.approx(shaft_basis.clearance_min_um)
            assert hole_basis.clearance_max_um == pytest.approx(shaft_basis.clearance_max_um)
    assert checked > 0


def test_undefined_regions_raise_everywhere():
    for nominal in SIZES_MM:
        assert (_defined(shaft_deviations_um, nominal, "cd7") is None) == (nominal > 10)
        assert (_defined(hole_deviations_um, nominal, "EF7") is None) == (nominal > 10)
        assert (_defined(shaft_deviations_um, nominal, "t6") is None) == (nominal <= 24)
        assert (_defined(hole_deviations_um, nominal, "V7") is None) == (nominal <= 14)
        assert (_defined(shaft_deviations_um, nominal, "y6") is None) == (nominal <= 18)
        assert (_defined(shaft_deviations_um, nominal, "j8") is None) == (nominal > 3)
        assert (_defined(hole_deviations_um, nominal, "ZC7") is None) is False


@settings(max_examples=300, deadline=None)
@given(
    nominal=st.floats(min_value=1e-3, max_value=500.0, allow_nan=False),
    letter=st.sampled_from(SHAFT_LETTERS),
    grade=st.sampled_from(GRADES),
)
def test_random_classes_are_consistent(nominal, letter, grade):
    it = it_tolerance_um(nominal, grade) if not (int(grade) >= 14 and nominal <= 1) else None
    for func, cls in ((shaft_deviations_um, f"{letter}{grade}"),
                      (hole_deviations_um, f"{letter.upper()}{grade}")):
        try:
            low, high = func(nominal, cls)
        except FitError as exc:
            assert "\n" not in str(exc)
            continue
        assert it is not None
        assert high - low == pytest.approx(it, abs=1e-9)
