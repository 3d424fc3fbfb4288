"""ISO 286-1/286-2 limits and fits for nominal sizes above 0 up to and including 500 mm.

All deviations are in micrometres (``_um``), sizes in millimetres (``_mm``).  Tables are the
published (rounded) values of ISO 286-1:2010 Table 1 (standard tolerances), Tables 2 and 3
(fundamental deviations of shafts and holes, including the delta values) and the J/j columns
as listed in ISO 286-2; nothing is computed from the IT formulae.

Size ranges are "above ... up to and including": 50 mm lies in 30-50 mm, 50.001 mm in
50-65 mm.  Any input the standard does not define raises :class:`screwerr.errors.FitError`
with a one-line message; no value is ever invented.

Rules and choices (everything the standard leaves to the user is fixed here):

* IT14 to IT18 are not to be used for nominal sizes up to and including 1 mm (ISO 286-1
  Table 1, note): they raise there.  So do letters a, b, A, B (and N above IT8) up to 1 mm.
* Blank table cells raise: cd, ef, fg (CD, EF, FG) above 10 mm, t/T up to 24 mm, v/V up to
  14 mm, y/Y up to 18 mm, j8 above 3 mm.
* Shafts a-h (and cd, ef, fg): es from the table, ei = es - IT.  Shafts k-zc: ei from the
  table, es = ei + IT; k has ei = table value for IT4 to IT7 and ei = 0 for IT3 and below and
  IT8 and above.  Shaft j: ei from the table for j5-j8 only (j8 only up to 3 mm).
* Holes A-H (and CD, EF, FG): EI = -es of the same shaft letter (general rule),
  ES = EI + IT.  Holes J6-J8: ES from the table.  Holes K, M, N up to IT8 and P-ZC up to IT7:
  ES = -ei + delta, delta = IT_n - IT_(n-1) from the published delta table (delta = 0 up to
  3 mm, i.e. the special rule does not apply there).  K above IT8: ES = 0; M above IT8:
  ES = -ei; N above IT8: ES = 0 above 3 mm and -4 up to 3 mm; P-ZC above IT7: ES = -ei.
  Special case of Table 3: M6 for 250-315 mm has ES = -9 (not -11).  EI = ES - IT.
  The delta values exist for IT3 to IT8 only, so K, M, N, P-ZC holes of grades IT01 to IT2
  raise.
* js/JS: deviations exactly +/- IT/2 by default, half micrometres kept (js7 at 30-50 mm,
  IT7 = 25, is +/-12.5; js6 at 6-10 mm is +/-4.5), so ES - EI = IT always.  This is what most
  reproductions of the ISO 286-2 / JIS B 0401-2 limit tables print (some round).  ISO 286-1 (note to Tables 2 and 3) says that
  for grades 7 to 11 an odd IT *may* be replaced by the even number immediately below so the
  deviations are whole micrometres; pass ``js_round_even=True`` to get that variant (then
  js7 at 30-50 mm is +/-12 and ES - EI = IT - 1 for those classes).  The option only ever
  changes js/JS of grades 7 to 11 with an odd IT.
"""

from __future__ import annotations

import math
import numbers
import re
from bisect import bisect_left
from dataclasses import dataclass

from screwerr.errors import FitError

__all__ = [
    "Fit",
    "MAX_NOMINAL_MM",
    "HOLE_LETTERS",
    "SHAFT_LETTERS",
    "GRADES",
    "it_tolerance_um",
    "hole_deviations_um",
    "shaft_deviations_um",
    "make_fit",
    "parse_fit",
    "fit_kind",
    "FIT_KINDS",
]

MAX_NOMINAL_MM = 500.0

# --------------------------------------------------------------------------------------
# Size steps ("above previous, up to and including this one"), in mm.
# --------------------------------------------------------------------------------------
_MAIN_UPPER_MM = (3, 6, 10, 18, 30, 50, 80, 120, 180, 250, 315, 400, 500)
_FINE_UPPER_MM = (3, 6, 10, 14, 18, 24, 30, 40, 50, 65, 80, 100, 120, 140, 160, 180,
                  200, 225, 250, 280, 315, 355, 400, 450, 500)

# Grades in order; "01" is IT01.  Index into this tuple orders them.
GRADES = ("01", "0", "1", "2", "3", "4", "5", "6", "7", "8", "9", "10", "11", "12", "13",
          "14", "15", "16", "17", "18")

# --------------------------------------------------------------------------------------
# ISO 286-1 Table 1: standard tolerances IT (um), one value per main step.
# --------------------------------------------------------------------------------------
_IT_UM: dict[str, tuple[float, ...]] = {
    "01": (0.3, 0.4, 0.4, 0.5, 0.6, 0.6, 0.8, 1, 1.2, 2, 2.5, 3, 4),
    "0": (0.5, 0.6, 0.6, 0.8, 1, 1, 1.2, 1.5, 2, 3, 4, 5, 6),
    "1": (0.8, 1, 1, 1.2, 1.5, 1.5, 2, 2.5, 3.5, 4.5, 6, 7, 8),
    "2": (1.2, 1.5, 1.5, 2, 2.5, 2.5, 3, 4, 5, 7, 8, 9, 10),
    "3": (2, 2.5, 2.5, 3, 4, 4, 5, 6, 8, 10, 12, 13, 15),
    "4": (3, 4, 4, 5, 6, 7, 8, 10, 12, 14, 16, 18, 20),
    "5": (4, 5, 6, 8, 9, 11, 13, 15, 18, 20, 23, 25, 27),
    "6": (6, 8, 9, 11, 13, 16, 19, 22, 25, 29, 32, 36, 40),
    "7": (10, 12, 15, 18, 21, 25, 30, 35, 40, 46, 52, 57, 63),
    "8": (14, 18, 22, 27, 33, 39, 46, 54, 63, 72, 81, 89, 97),
    "9": (25, 30, 36, 43, 52, 62, 74, 87, 100, 115, 130, 140, 155),
    "10": (40, 48, 58, 70, 84, 100, 120, 140, 160, 185, 210, 230, 250),
    "11": (60, 75, 90, 110, 130, 160, 190, 220, 250, 290, 320, 360, 400),
    "12": (100, 120, 150, 180, 210, 250, 300, 350, 400, 460, 520, 570, 630),
    "13": (140, 180, 220, 270, 330, 390, 460, 540, 630, 720, 810, 890, 970),
    "14": (250, 300, 360, 430, 520, 620, 740, 870, 1000, 1150, 1300, 1400, 1550),
    "15": (400, 480, 580, 700, 840, 1000, 1200, 1400, 1600, 1850, 2100, 2300, 2500),
    "16": (600, 750, 900, 1100, 1300, 1600, 1900, 2200, 2500, 2900, 3200, 3600, 4000),
    "17": (1000, 1200, 1500, 1800, 2100, 2500, 3000, 3500, 4000, 4600, 5200, 5700, 6300),
    "18": (1400, 1800, 2200, 2700, 3300, 3900, 4600, 5400, 6300, 7200, 8100, 8900, 9700),
}

# ISO 286-1 Table 3, right-hand columns: delta = IT_n - IT_(n-1) (um), main steps.
_DELTA_UM: dict[int, tuple[float, ...]] = {
    3: (0, 1, 1, 1, 1.5, 1.5, 2, 2, 3, 3, 4, 4, 5),
    4: (0, 1.5, 1.5, 2, 2, 3, 3, 4, 4, 4, 4, 5, 5),
    5: (0, 1, 2, 3, 3, 4, 5, 5, 6, 6, 7, 7, 7),
    6: (0, 3, 3, 3, 4, 5, 6, 7, 7, 9, 9, 11, 13),
    7: (0, 4, 6, 7, 8, 9, 11, 13, 15, 17, 20, 21, 23),
    8: (0, 6, 7, 9, 12, 14, 16, 19, 23, 26, 29, 32, 34),
}

_NA = None  # "not defined by the standard at this size" in the tables below

# --------------------------------------------------------------------------------------
# ISO 286-1 Table 2: fundamental deviations of shafts (um).
# a-h: upper deviation es;  j, k-zc: lower deviation ei.
# --------------------------------------------------------------------------------------
# Letters constant over each main step: 13 values.
_SHAFT_MAIN_UM: dict[str, tuple[float | None, ...]] = {
    "cd": (-34, -46, -56, _NA, _NA, _NA, _NA, _NA, _NA, _NA, _NA, _NA, _NA),
    "d": (-20, -30, -40, -50, -65, -80, -100, -120, -145, -170, -190, -210, -230),
    "e": (-14, -20, -25, -32, -40, -50, -60, -72, -85, -100, -110, -125, -135),
    "ef": (-10, -14, -18, _NA, _NA, _NA, _NA, _NA, _NA, _NA, _NA, _NA, _NA),
    "f": (-6, -10, -13, -16, -20, -25, -30, -36, -43, -50, -56, -62, -68),
    "fg": (-4, -6, -8, _NA, _NA, _NA, _NA, _NA, _NA, _NA, _NA, _NA, _NA),
    "g": (-2, -4, -5, -6, -7, -9, -10, -12, -14, -15, -17, -18, -20),
    "h": (0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0),
    "k": (0, 1, 1, 1, 2, 2, 2, 3, 3, 4, 4, 4, 5),  # column IT4 to IT7
    "m": (2, 4, 6, 7, 8, 9, 11, 13, 15, 17, 20, 21, 23),
    "n": (4, 8, 10, 12, 15, 17, 20, 23, 27, 31, 34, 37, 40),
    "p": (6, 12, 15, 18, 22, 26, 32, 37, 43, 50, 56, 62, 68),
}

# j: ei per grade (columns "IT5 and IT6", "IT7", "IT8").
_SHAFT_J_EI_UM: dict[int, tuple[float | None, ...]] = {
    5: (-2, -2, -2, -3, -4, -5, -7, -9, -11, -13, -16, -18, -20),
    6: (-2, -2, -2, -3, -4, -5, -7, -9, -11, -13, -16, -18, -20),
    7: (-4, -4, -5, -6, -8, -10, -12, -15, -18, -21, -26, -28, -32),
    8: (-6, _NA, _NA, _NA, _NA, _NA, _NA, _NA, _NA, _NA, _NA, _NA, _NA),
}

# Letters that change inside main steps: 25 values on the fine steps.
_SHAFT_FINE_UM: dict[str, tuple[float | None, ...]] = {
    "a": (-270, -270, -280, -290, -290, -300, -300, -310, -320, -340, -360, -380, -410,
          -460, -520, -580, -660, -740, -820, -920, -1050, -1200, -1350, -1500, -1650),
    "b": (-140, -140, -150, -150, -150, -160, -160, -170, -180, -190, -200, -220, -240,
          -260, -280, -310, -340, -380, -420, -480, -540, -600, -680, -760, -840),
    "c": (-60, -70, -80, -95, -95, -110, -110, -120, -130, -140, -150, -170, -180,
          -200, -210, -230, -240, -260, -280, -300, -330, -360, -400, -440, -480),
    "r": (10, 15, 19, 23, 23, 28, 28, 34, 34, 41, 43, 51, 54,
          63, 65, 68, 77, 80, 84, 94, 98, 108, 114, 126, 132),
    "s": (14, 19, 23, 28, 28, 35, 35, 43, 43, 53, 59, 71, 79,
          92, 100, 108, 122, 130, 140, 158, 170, 190, 208, 232, 252),
    "t": (_NA, _NA, _NA, _NA, _NA, _NA, 41, 48, 54, 66, 75, 91, 104,
          122, 134, 146, 166, 180, 196, 218, 240, 268, 294, 330, 360),
    "u": (18, 23, 28, 33, 33, 41, 48, 60, 70, 87, 102, 124, 144,
          170, 190, 210, 236, 258, 284, 315, 350, 390, 435, 490, 540),
    "v": (_NA, _NA, _NA, _NA, 39, 47, 55, 68, 81, 102, 120, 146, 172,
          202, 228, 252, 284, 310, 340, 385, 425, 475, 530, 595, 660),
    "x": (20, 28, 34, 40, 45, 54, 64, 80, 97, 122, 146, 178, 210,
          248, 280, 310, 350, 385, 425, 475, 525, 590, 660, 740, 820),
    "y": (_NA, _NA, _NA, _NA, _NA, 63, 75, 94, 114, 144, 174, 214, 254,
          300, 340, 380, 425, 470, 520, 580, 650, 730, 820, 920, 1000),
    "z": (26, 35, 42, 50, 60, 73, 88, 112, 136, 172, 210, 258, 310,
          365, 415, 465, 520, 575, 640, 710, 790, 900, 1000, 1100, 1250),
    "za": (32, 42, 52, 64, 77, 98, 118, 148, 180, 226, 274, 335, 400,
           470, 535, 600, 670, 740, 820, 920, 1000, 1150, 1300, 1450, 1600),
    "zb": (40, 50, 67, 90, 108, 136, 160, 200, 242, 300, 360, 445, 525,
           620, 700, 780, 880, 960, 1050, 1200, 1300, 1500, 1650, 1850, 2100),
    "zc": (60, 80, 97, 130, 150, 188, 218, 274, 325, 405, 480, 585, 690,
           800, 900, 1000, 1150, 1250, 1350, 1550, 1700, 1900, 2100, 2400, 2600),
}

# ISO 286-1 Table 3 (as ISO 286-2 lists it): ES of holes J6, J7, J8 (um), main steps.
_HOLE_J_ES_UM: dict[int, tuple[float, ...]] = {
    6: (2, 5, 5, 6, 8, 10, 13, 16, 18, 22, 25, 29, 33),
    7: (4, 6, 8, 10, 12, 14, 18, 22, 26, 30, 36, 39, 43),
    8: (6, 10, 12, 15, 20, 24, 28, 34, 41, 47, 55, 60, 66),
}

SHAFT_LETTERS = ("a", "b", "c", "cd", "d", "e", "ef", "f", "fg", "g", "h", "js", "j", "k",
                 "m", "n", "p", "r", "s", "t", "u", "v", "x", "y", "z", "za", "zb", "zc")
HOLE_LETTERS = tuple(letter.upper() for letter in SHAFT_LETTERS)

_UPPER_DEV_SHAFTS = ("a", "b", "c", "cd", "d", "e", "ef", "f", "fg", "g", "h")
_NOT_UP_TO_1MM = ("a", "b")

_CASE_HINT = "hole classes are upper case (H7), shaft classes lower case (g6)"
_RANGE_HINT = f"expected a nominal size above 0 and up to {MAX_NOMINAL_MM:g} mm"
_FIT_FORMAT_HINT = "expected '<nominal> <hole>/<shaft>' like '40 H7/g6'"


class _Bad(Exception):
    """Internal: a problem message without the context prefix."""


# --------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------
def _fmt(x: float) -> str:
    return f"{x:g}"


def _clean(x: float) -> float:
    """Round away float noise (table values are multiples of 0.05 um) and -0.0."""
    return float(round(x, 6)) + 0.0


def _check_nominal(nominal_mm: object) -> float:
    if isinstance(nominal_mm, bool) or not isinstance(nominal_mm, numbers.Real):
        raise _Bad(f"nominal size {nominal_mm!r} is not a number; {_RANGE_HINT}")
    value = float(nominal_mm)
    if not math.isfinite(value) or value <= 0.0 or value > MAX_NOMINAL_MM:
        raise _Bad(f"nominal size {_fmt(value)} mm is out of range; {_RANGE_HINT}")
    return value


def _main_index(nominal_mm: float) -> int:
    return bisect_left(_MAIN_UPPER_MM, nominal_mm)


def _fine_index(nominal_mm: float) -> int:
    return bisect_left(_FINE_UPPER_MM, nominal_mm)


def _step_text(upper: tuple[int, ...], index: int) -> str:
    lower = 0 if index == 0 else upper[index - 1]
    return f"{lower}-{upper[index]} mm"


def _grade_key(grade: object) -> str:
    """Normalise 7, "7", "IT7", "it7", "01", "IT01", 0, "0" to a key of GRADES."""
    expected = "expected 01, 0 or 1 to 18 (optionally written IT7)"
    if isinstance(grade, bool):
        raise _Bad(f"unknown IT grade {grade!r}; {expected}")
    if isinstance(grade, int):
        key = str(grade)
    elif isinstance(grade, str):
        text = grade.strip()
        if text[:2].upper() == "IT":
            text = text[2:]
        key = text
    else:
        raise _Bad(f"unknown IT grade {grade!r}; {expected}")
    if key not in GRADES:
        raise _Bad(f"unknown IT grade {grade!r}; {expected}")
    return key


def _grade_number(key: str) -> int:
    """IT01 -> -1, IT0 -> 0, ITn -> n."""
    return -1 if key == "01" else int(key)


def _it(nominal_mm: float, key: str) -> float:
    n = _grade_number(key)
    if n >= 14 and nominal_mm <= 1.0:
        raise _Bad(f"IT{key} is not used for nominal sizes up to and including 1 mm "
                   f"(ISO 286-1: IT14 to IT18 only above 1 mm); got {_fmt(nominal_mm)} mm")
    return float(_IT_UM[key][_main_index(nominal_mm)])


def _delta(nominal_mm: float, n: int) -> float:
    return float(_DELTA_UM[n][_main_index(nominal_mm)])


_CLASS_RE = re.compile(r"([A-Za-z]{1,2})(\d{1,2})")


def _split_class(tolerance_class: object, side: str) -> tuple[str, str]:
    """Split "H7" into ("H", "7"), checking the letter exists and has the case of ``side``."""
    example = "H7" if side == "hole" else "g6"
    if not isinstance(tolerance_class, str):
        raise _Bad(f"{side} class {tolerance_class!r} is not text; expected a class like "
                   f"'{example}'")
    m = _CLASS_RE.fullmatch(tolerance_class.strip())
    if m is None:
        raise _Bad(f"malformed {side} class {tolerance_class!r}; expected a letter and an IT "
                   f"grade like '{example}'")
    letters, digits = m.groups()
    if side == "hole":
        known, shown = HOLE_LETTERS, letters.upper()
        case_ok = letters == letters.upper()
    else:
        known, shown = SHAFT_LETTERS, letters.lower()
        case_ok = letters == letters.lower()
    if shown not in known:
        raise _Bad(f"unknown {side} letter {letters!r}; expected one of {', '.join(known)}")
    if not case_ok:
        raise _Bad(f"{side} class {tolerance_class!r} has the wrong case; {_CASE_HINT}")
    if digits not in GRADES:
        raise _Bad(f"{tolerance_class.strip()} has no IT grade {digits!r}; expected "
                   f"01, 0 or 1 to 18")
    return letters, digits


def _table_value(letter: str, nominal_mm: float, cls: str) -> float:
    """Fundamental deviation of a shaft letter (k: the IT4-IT7 column); raise if undefined."""
    if letter in _SHAFT_FINE_UM:
        table, upper, index = _SHAFT_FINE_UM[letter], _FINE_UPPER_MM, _fine_index(nominal_mm)
    else:
        table, upper, index = _SHAFT_MAIN_UM[letter], _MAIN_UPPER_MM, _main_index(nominal_mm)
    value = table[index]
    if value is None:
        raise _Bad(_undefined_message(cls, nominal_mm, table, upper))
    return float(value)


def _undefined_message(cls: str, nominal_mm: float, table: tuple, upper: tuple) -> str:
    defined = [i for i, v in enumerate(table) if v is not None]
    lo = 0 if defined[0] == 0 else upper[defined[0] - 1]
    hi = upper[defined[-1]]
    where = f"above {lo} up to {hi} mm" if lo else f"up to {hi} mm"
    return (f"{cls} is not defined by ISO 286 at {_fmt(nominal_mm)} mm; it exists only "
            f"for nominal sizes {where}")


def _check_not_up_to_1mm(cls: str, nominal_mm: float, what: str) -> None:
    if nominal_mm <= 1.0:
        raise _Bad(f"{cls} is not used for nominal sizes up to and including 1 mm "
                   f"(ISO 286-1: {what}); got {_fmt(nominal_mm)} mm")


def _js_half(it_um: float, n: int, round_even: bool) -> float:
    if round_even and 7 <= n <= 11 and it_um == int(it_um) and int(it_um) % 2 == 1:
        return (it_um - 1.0) / 2.0
    return it_um / 2.0


# --------------------------------------------------------------------------------------
# Core computations (raise _Bad)
# --------------------------------------------------------------------------------------
def _shaft(nominal_mm: float, letter: str, key: str,
           js_round_even: bool = False) -> tuple[float, float]:
    n = _grade_number(key)
    cls = f"{letter}{key}"
    if letter == "j" and n not in _SHAFT_J_EI_UM:
        raise _Bad(f"{cls} does not exist; j is defined for grades 5 to 8")
    if letter in _NOT_UP_TO_1MM:
        _check_not_up_to_1mm(cls, nominal_mm, "a and b only above 1 mm")
    it = _it(nominal_mm, key)
    if letter == "js":
        half = _js_half(it, n, js_round_even)
        return _clean(-half), _clean(half)
    if letter in _UPPER_DEV_SHAFTS:
        es = _table_value(letter, nominal_mm, cls)
        return _clean(es - it), _clean(es)
    if letter == "j":
        table = _SHAFT_J_EI_UM[n]
        ei = table[_main_index(nominal_mm)]
        if ei is None:
            raise _Bad(_undefined_message(cls, nominal_mm, table, _MAIN_UPPER_MM))
        return _clean(ei), _clean(ei + it)
    if letter == "k":
        ei = _table_value("k", nominal_mm, cls) if 4 <= n <= 7 else 0.0
        return _clean(ei), _clean(ei + it)
    ei = _table_value(letter, nominal_mm, cls)
    return _clean(ei), _clean(ei + it)


def _hole(nominal_mm: float, letter: str, key: str,
          js_round_even: bool = False) -> tuple[float, float]:
    n = _grade_number(key)
    cls = f"{letter}{key}"
    low = letter.lower()
    if letter == "J" and n not in _HOLE_J_ES_UM:
        raise _Bad(f"{cls} does not exist; J is defined for grades 6 to 8")
    if letter not in ("JS", "J") and low not in _UPPER_DEV_SHAFTS and n < 3:
        raise _Bad(f"{cls} does not exist; {letter} is defined for grades 3 to 18 "
                   f"(the delta values of ISO 286-1 exist for IT3 to IT8 only)")
    if letter in ("A", "B"):
        _check_not_up_to_1mm(cls, nominal_mm, "A and B only above 1 mm")
    if letter == "N" and n > 8:
        _check_not_up_to_1mm(cls, nominal_mm, "N above IT8 only above 1 mm")
    it = _it(nominal_mm, key)
    if letter == "JS":
        half = _js_half(it, n, js_round_even)
        return _clean(-half), _clean(half)
    if low in _UPPER_DEV_SHAFTS:
        ei = -_table_value(low, nominal_mm, cls)
        return _clean(ei), _clean(ei + it)
    if letter == "J":
        es = float(_HOLE_J_ES_UM[n][_main_index(nominal_mm)])
        return _clean(es - it), _clean(es)
    if letter in ("K", "M", "N"):
        ei_shaft = _table_value(low, nominal_mm, cls)  # k: IT4-IT7 column
        if n <= 8:
            es = -ei_shaft + _delta(nominal_mm, n)
            if letter == "M" and n == 6 and _main_index(nominal_mm) == _MAIN_UPPER_MM.index(315):
                es = -9.0  # ISO 286-1 Table 3 special case: M6, 250-315 mm
        elif letter == "M" or (letter == "N" and nominal_mm <= 3.0):
            es = -ei_shaft
        else:
            es = 0.0
        return _clean(es - it), _clean(es)
    # P to ZC
    ei_shaft = _table_value(low, nominal_mm, cls)
    es = -ei_shaft + (_delta(nominal_mm, n) if n <= 7 else 0.0)
    return _clean(es - it), _clean(es)


# --------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------
def it_tolerance_um(nominal_mm: float, grade: int | str) -> float:
    """Standard tolerance IT of ISO 286-1 Table 1.

    Parameters
    ----------
    nominal_mm : float
        Nominal size, above 0 and up to and including 500 mm.
    grade : int or str
        ``7``, ``"7"``, ``"IT7"``, ``"01"``/``"IT01"`` (IT01), ``0``/``"0"`` (IT0).

    Returns
    -------
    float
        The published tolerance in micrometres.

    Raises
    ------
    FitError
        Unknown grade, size out of range, or IT14-IT18 at a size up to 1 mm.
    """
    try:
        key = _grade_key(grade)
        nominal = _check_nominal(nominal_mm)
        return _it(nominal, key)
    except _Bad as exc:
        raise FitError(f"IT grade {grade!r} at {nominal_mm!r} mm: {exc}") from None


def hole_deviations_um(nominal_mm: float, tolerance_class: str, *,
                       js_round_even: bool = False) -> tuple[float, float]:
    """Limit deviations of a hole tolerance class.

    Parameters
    ----------
    nominal_mm : float
        Nominal size, above 0 and up to and including 500 mm.
    tolerance_class : str
        Upper-case letter(s) and grade, e.g. ``"H7"``, ``"JS6"``, ``"ZC11"``.
    js_round_even : bool, optional
        JS7 to JS11 only: round an odd IT down to even first (module docstring).

    Returns
    -------
    tuple of float
        ``(EI_um, ES_um)``: lower and upper deviation in micrometres.

    Raises
    ------
    FitError
        Malformed or lower-case class, unknown letter or grade, or a class the standard
        does not define at that size.
    """
    try:
        nominal = _check_nominal(nominal_mm)
        letter, key = _split_class(tolerance_class, "hole")
        return _hole(nominal, letter, key, js_round_even)
    except _Bad as exc:
        raise FitError(f"hole class {tolerance_class!r} at {nominal_mm!r} mm: {exc}") from None


def shaft_deviations_um(nominal_mm: float, tolerance_class: str, *,
                        js_round_even: bool = False) -> tuple[float, float]:
    """Limit deviations of a shaft tolerance class.

    Parameters
    ----------
    nominal_mm : float
        Nominal size, above 0 and up to and including 500 mm.
    tolerance_class : str
        Lower-case letter(s) and grade, e.g. ``"g6"``, ``"js7"``, ``"zc11"``.
    js_round_even : bool, optional
        js7 to js11 only: round an odd IT down to even first (module docstring).

    Returns
    -------
    tuple of float
        ``(ei_um, es_um)``: lower and upper deviation in micrometres.

    Raises
    ------
    FitError
        Malformed or upper-case class, unknown letter or grade, or a class the standard
        does not define at that size.
    """
    try:
        nominal = _check_nominal(nominal_mm)
        letter, key = _split_class(tolerance_class, "shaft")
        return _shaft(nominal, letter, key, js_round_even)
    except _Bad as exc:
        raise FitError(f"shaft class {tolerance_class!r} at {nominal_mm!r} mm: {exc}") from None


@dataclass(frozen=True)
class Fit:
    """A hole/shaft fit with its limit deviations in micrometres.

    Attributes
    ----------
    nominal_mm : float
        Nominal size.
    hole, shaft : str
        Tolerance classes, e.g. ``"H7"`` and ``"g6"``.
    hole_EI_um, hole_ES_um : float
        Lower and upper deviation of the hole.
    shaft_ei_um, shaft_es_um : float
        Lower and upper deviation of the shaft.
    """

    nominal_mm: float
    hole: str
    shaft: str
    hole_EI_um: float
    hole_ES_um: float
    shaft_ei_um: float
    shaft_es_um: float

    @property
    def clearance_min_um(self) -> float:
        """Smallest clearance EI - es (negative: largest interference)."""
        return _clean(self.hole_EI_um - self.shaft_es_um)

    @property
    def clearance_max_um(self) -> float:
        """Largest clearance ES - ei (negative: smallest interference)."""
        return _clean(self.hole_ES_um - self.shaft_ei_um)

    @property
    def kind(self) -> str:
        """``"clearance"`` (min >= 0), ``"interference"`` (max <= 0) or ``"transition"``."""
        return fit_kind(self.clearance_min_um, self.clearance_max_um)

    @property
    def fit_kind(self) -> str:
        """The same as :attr:`kind` (the name ``screwerr fit --json`` gives it)."""
        return self.kind

    def to_json_dict(self) -> dict:
        """Plain-JSON form: nominal, hole and shaft with deviations, clearances and kind
        (``kind`` and ``fit_kind`` alike: clearance, transition or interference)."""
        return {
            "nominal_mm": self.nominal_mm,
            "hole": {"designation": self.hole, "EI_um": self.hole_EI_um,
                     "ES_um": self.hole_ES_um},
            "shaft": {"designation": self.shaft, "ei_um": self.shaft_ei_um,
                      "es_um": self.shaft_es_um},
            "clearance_min_um": self.clearance_min_um,
            "clearance_max_um": self.clearance_max_um,
            "kind": self.kind,
            "fit_kind": self.kind,
        }


FIT_KINDS = ("clearance", "transition", "interference")


def fit_kind(clearance_min: float, clearance_max: float) -> str:
    """The kind of a fit by the signs of its smallest and largest (diametral) clearance:
    ``"clearance"`` (the smallest is >= 0: always play), ``"interference"`` (the largest is
    <= 0: the pin is always pressed in) or ``"transition"`` (either, by the actual sizes).
    Any unit, as long as both are in the same one."""
    if clearance_min >= 0.0:
        return "clearance"
    if clearance_max <= 0.0:
        return "interference"
    return "transition"


def _make_fit(nominal_mm: object, hole: object, shaft: object, js_round_even: bool) -> Fit:
    nominal = _check_nominal(nominal_mm)
    hole_letter, hole_key = _split_class(hole, "hole")
    shaft_letter, shaft_key = _split_class(shaft, "shaft")
    ei_hole, es_hole = _hole(nominal, hole_letter, hole_key, js_round_even)
    ei_shaft, es_shaft = _shaft(nominal, shaft_letter, shaft_key, js_round_even)
    return Fit(nominal, f"{hole_letter}{hole_key}", f"{shaft_letter}{shaft_key}",
               ei_hole, es_hole, ei_shaft, es_shaft)


def make_fit(nominal_mm: float, hole: str, shaft: str, *, js_round_even: bool = False) -> Fit:
    """The fit of a hole class and a shaft class at one nominal size.

    Parameters
    ----------
    nominal_mm : float
        Nominal size, above 0 and up to and including 500 mm.
    hole, shaft : str
        Tolerance classes such as ``"H7"`` and ``"g6"``.
    js_round_even : bool, optional
        As for :func:`shaft_deviations_um`.

    Raises
    ------
    FitError
        As :func:`hole_deviations_um` and :func:`shaft_deviations_um`.
    """
    try:
        return _make_fit(nominal_mm, hole, shaft, js_round_even)
    except _Bad as exc:
        raise FitError(f"fit {nominal_mm!r} {hole!r}/{shaft!r}: {exc}") from None


_FIT_RE = re.compile(
    r"\s*(?:[\u00d8\u00f8\u2300\u2205]\s*)?"      # optional diameter sign
    r"(?P<nominal>\d+(?:\.\d+)?|\.\d+)\s*"
    r"(?:mm\s*)?"                                # optional unit
    r"(?P<hole>[A-Za-z]{1,2}\d{1,2})"
    r"(?:\s*/\s*|\s+)"
    r"(?P<shaft>[A-Za-z]{1,2}\d{1,2})\s*"
)


def parse_fit(text: str, *, js_round_even: bool = False) -> Fit:
    """Parse a fit designation such as ``"40 H7/g6"``.

    Accepted forms: ``"40 H7/g6"``, ``"40H7/g6"``, ``"40 H7 / g6"``, ``"Ø40 H7/g6"``,
    ``"40 mm H7/g6"``, ``"40 H7 g6"`` and fractional nominals (``"12.5 H7/g6"``).

    Parameters
    ----------
    text : str
        The designation: nominal size in mm, hole class (upper case), shaft class (lower
        case).
    js_round_even : bool, optional
        As for :func:`shaft_deviations_um`.

    Returns
    -------
    Fit

    Raises
    ------
    FitError
        One-line message naming the text and what was expected.
    """
    if not isinstance(text, str):
        raise FitError(f"fit {text!r}: not text; {_FIT_FORMAT_HINT}")
    m = _FIT_RE.fullmatch(text)
    if m is None:
        raise FitError(f"fit {text!r}: malformed; {_FIT_FORMAT_HINT}")
    try:
        return _make_fit(float(m.group("nominal")), m.group("hole"), m.group("shaft"),
                         js_round_even)
    except _Bad as exc:
        raise FitError(f"fit {text!r}: {exc}") from None
