"""Pass/fail checks of a run: ``"<column>.<stat> <op> <number>"``.

A check compares the trajectory's extreme of one per-pose statistic with a limit
(SPEC.md): ``dpos_mm.p99 < 0.8`` holds when the largest per-pose 99th percentile of the
position error along the whole trajectory is below 0.8 mm; for ``min`` the smallest
per-pose value is taken.  Columns carry their unit in the name, so the limit is a plain
number in that unit.  ``_lin`` columns (``dpos_mm_lin.p99``) are those of the
first-order model, present when the run used ``model: linear`` or ``both``.
"""

from __future__ import annotations

import difflib
import math
import operator
import re
from dataclasses import dataclass
from typing import Any, Iterable, Mapping

__all__ = ["COLUMNS", "STATS", "OPS", "Check", "parse_check", "evaluate_checks"]

COLUMNS = ("dx_mm", "dy_mm", "dz_mm", "dpos_mm", "rx_rad", "ry_rad", "rz_rad", "drot_rad")
# the elastic deflection alone, with loads and compliance (no first-order twin)
ELASTIC_COLUMNS = ("dx_el_mm", "dy_el_mm", "dz_el_mm", "dpos_el_mm", "rx_el_rad",
                   "ry_el_rad", "rz_el_rad", "drot_el_rad")
LINEAR_SUFFIX = "_lin"
STATS = ("mean", "std", "min", "max", "p50", "p95", "p99")
OPS = {"<": operator.lt, "<=": operator.le, ">": operator.gt, ">=": operator.ge}

_GRAMMAR = ("'<column>.<stat> <op> <number>', e.g. 'dpos_mm.p99 < 0.8'; column one of "
            + ", ".join(COLUMNS) + f" (or with '{LINEAR_SUFFIX}' for the first-order model), "
            "stat one of " + ", ".join(STATS) + ", op one of " + ", ".join(OPS))
_CHECK_RE = re.compile(
    r"^\s*(?P<column>[A-Za-z_][A-Za-z0-9_]*)\s*\.\s*(?P<stat>[A-Za-z0-9_]+)\s*"
    r"(?P<op><=|>=|<|>|==|=|!=|≤|≥)\s*"
    r"(?P<limit>[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?)\s*(?P<rest>.*?)\s*$")


@dataclass(frozen=True)
class Check:
    """One parsed check: ``column.stat op limit``; ``text`` is the check as written."""

    column: str
    stat: str
    op: str
    limit: float
    text: str

    @property
    def linear(self) -> bool:
        """Whether the check reads a first-order (``_lin``) column."""
        return self.column.endswith(LINEAR_SUFFIX)

    def holds(self, value: float) -> bool:
        """``value op limit`` (False for NaN)."""
        return bool(OPS[self.op](value, self.limit))


def parse_check(text: str) -> Check:
    """Parse ``"<column>.<stat> <op> <number>"``; raises ``ValueError`` saying what is expected."""
    if not isinstance(text, str):
        raise ValueError(f"expected a check like {_GRAMMAR}; got {text!r}")
    m = _CHECK_RE.match(text)
    if not m:
        raise ValueError(f"cannot read check '{text}': expected {_GRAMMAR}")
    column, stat, op, limit, rest = m.group("column", "stat", "op", "limit", "rest")
    base = column[: -len(LINEAR_SUFFIX)] if column.endswith(LINEAR_SUFFIX) else column
    if base not in COLUMNS and column not in ELASTIC_COLUMNS:
        choices = list(COLUMNS) + [c + LINEAR_SUFFIX for c in COLUMNS] + list(
            ELASTIC_COLUMNS)
        raise ValueError(f"check '{text}': unknown column '{column}'"
                         f"{_did_you_mean(column, choices)} expected one of "
                         f"{', '.join(COLUMNS)} (or with '{LINEAR_SUFFIX}' for the "
                         f"first-order model), or with loads and compliance the elastic "
                         f"part alone, {', '.join(ELASTIC_COLUMNS)}")
    if stat not in STATS:
        raise ValueError(f"check '{text}': unknown statistic '{stat}'{_did_you_mean(stat, STATS)}"
                         f" expected one of {', '.join(STATS)}")
    if op not in OPS:
        hint = {"≤": "<=", "≥": ">="}.get(op)
        raise ValueError(f"check '{text}': operator '{op}' is not supported"
                         + (f"; write '{hint}'" if hint else "")
                         + f"; expected one of {', '.join(OPS)}")
    if rest:
        raise ValueError(f"check '{text}': unexpected '{rest}' after the limit; the limit is "
                         f"a plain number in the unit of the column name")
    value = float(limit)
    if not math.isfinite(value):
        raise ValueError(f"check '{text}': the limit must be a finite number")
    return Check(column=column, stat=stat, op=op, limit=value, text=text.strip())


def evaluate_checks(checks: Iterable[Check | str],
                    trajectory_max: Mapping[str, Mapping[str, Mapping[str, Any]]]) -> list[dict]:
    """Evaluate checks against ``trajectory_max[column][stat] = {"value", "pose", "t_s"}``.

    Returns one dict per check: ``check`` (its text), ``column``, ``stat``, ``op``,
    ``limit``, ``value``, ``pose``, ``t_s``, ``passed``; a check whose column or statistic
    is absent (a ``_lin`` column when the first-order model was not run) fails with
    ``value`` None and a ``reason``.
    """
    results = []
    for check in checks:
        if isinstance(check, str):
            check = parse_check(check)
        row: dict[str, Any] = {"check": check.text, "column": check.column,
                               "stat": check.stat, "op": check.op, "limit": check.limit,
                               "value": None, "pose": None, "t_s": None, "passed": False}
        entry = (trajectory_max.get(check.column) or {}).get(check.stat)
        if entry is None:
            if check.column not in trajectory_max:
                if check.linear:
                    row["reason"] = (f"column '{check.column}' was not computed: the "
                                     f"first-order model runs with model: linear or both")
                else:
                    row["reason"] = f"column '{check.column}' was not computed in this run"
            else:
                row["reason"] = (f"statistic '{check.stat}' of '{check.column}' was not "
                                 f"computed in this run")
            results.append(row)
            continue
        if entry.get("value") is None:             # NaN at every pose
            row["reason"] = "the statistic has no value (no valid samples at any pose)"
            results.append(row)
            continue
        value = float(entry["value"])
        row["value"] = value
        row["pose"] = None if entry.get("pose") is None else int(entry["pose"])
        row["t_s"] = None if entry.get("t_s") is None else float(entry["t_s"])
        if math.isnan(value):
            row["reason"] = "the statistic is NaN (no valid samples)"
        else:
            row["passed"] = check.holds(value)
        results.append(row)
    return results


def _did_you_mean(word: str, choices: Iterable[str]) -> str:
    close = difflib.get_close_matches(word, list(choices), n=1)
    return f"; did you mean '{close[0]}'?" if close else ";"
