"""Checks: ``<column>.<stat> <op> <number>`` against the trajectory extremes."""

from __future__ import annotations

import math

import pytest

from screwerr.products.checks import COLUMNS, STATS, Check, evaluate_checks, parse_check


def test_parse():
    c = parse_check("dpos_mm.p99 < 0.8")
    assert c == Check(column="dpos_mm", stat="p99", op="<", limit=0.8,
                      text="dpos_mm.p99 < 0.8")
    assert not c.linear
    c = parse_check("  drot_rad.max<=2e-3 ")
    assert (c.column, c.stat, c.op, c.limit, c.text) == ("drot_rad", "max", "<=", 0.002,
                                                         "drot_rad.max<=2e-3")
    c = parse_check("dpos_mm_lin.p99 < 0.5")
    assert c.column == "dpos_mm_lin" and c.linear
    assert parse_check("dz_mm.min > -0.3").limit == -0.3
    assert parse_check("rx_rad.std >= .001").op == ">="


@pytest.mark.parametrize("column", COLUMNS)
@pytest.mark.parametrize("stat", STATS)
def test_every_column_and_stat(column, stat):
    assert parse_check(f"{column}.{stat} < 1").stat == stat
    assert parse_check(f"{column}_lin.{stat} < 1").column == column + "_lin"


def test_frozen():
    c = parse_check("dpos_mm.p99 < 0.8")
    with pytest.raises(Exception):
        c.limit = 1.0  # type: ignore[misc]


@pytest.mark.parametrize("text, match", [
    ("dpos.p99 < 0.8", r"unknown column 'dpos'; did you mean 'dpos_mm'\? expected one of "
                       r"dx_mm, .*drot_rad \(or with '_lin'"),
    ("dpos_mm.p98 < 0.8", r"unknown statistic 'p98'; did you mean 'p9[59]'\? expected one of "
                          r"mean, std, min, max, p50, p95, p99"),
    ("dpos_mm.p99 == 0.8", r"operator '==' is not supported; expected one of <, <=, >, >="),
    ("dpos_mm.p99 ≤ 0.8", r"operator '≤' is not supported; write '<='"),
    ("dpos_mm.p99 < 0.8 mm", r"unexpected 'mm' after the limit"),
    ("dpos_mm < 0.8", r"cannot read check 'dpos_mm < 0.8': expected '<column>.<stat> <op> "
                      r"<number>'"),
    ("dpos_mm.p99 < lots", r"cannot read check"),
    ("", r"cannot read check"),
])
def test_parse_errors(text, match):
    with pytest.raises(ValueError, match=match):
        parse_check(text)


def test_parse_not_a_string():
    with pytest.raises(ValueError, match="expected a check like"):
        parse_check(3)  # type: ignore[arg-type]


TMAX = {
    "dpos_mm": {"p99": {"value": 0.7, "pose": 12, "t_s": 1.2},
                "max": {"value": 0.9, "pose": 13, "t_s": 1.3}},
    "dz_mm": {"min": {"value": -0.4, "pose": 3, "t_s": 0.3}},
    "drot_rad": {"max": {"value": float("nan"), "pose": 0, "t_s": 0.0}},
}


def test_evaluate():
    res = evaluate_checks([parse_check("dpos_mm.p99 < 0.8"), "dpos_mm.max < 0.8",
                           "dz_mm.min >= -0.5", "dpos_mm.p99 >= 0.7"], TMAX)
    assert [r["passed"] for r in res] == [True, False, True, True]
    assert res[0] == {"check": "dpos_mm.p99 < 0.8", "column": "dpos_mm", "stat": "p99",
                      "op": "<", "limit": 0.8, "value": 0.7, "pose": 12, "t_s": 1.2,
                      "passed": True}
    assert res[1]["pose"] == 13 and res[1]["value"] == 0.9
    assert res[2]["value"] == -0.4
    assert all(type(r["passed"]) is bool for r in res)


def test_evaluate_missing_columns():
    res = evaluate_checks(["dpos_mm_lin.p99 < 0.8", "dx_mm.max < 1", "dpos_mm.mean < 1"], TMAX)
    assert [r["passed"] for r in res] == [False, False, False]
    assert all(r["value"] is None and r["pose"] is None for r in res)
    assert "model: linear or both" in res[0]["reason"]
    assert "'dx_mm' was not computed" in res[1]["reason"]
    assert "statistic 'mean'" in res[2]["reason"]


def test_evaluate_nan_fails():
    (r,) = evaluate_checks(["drot_rad.max < 1"], TMAX)
    assert r["passed"] is False and math.isnan(r["value"]) and "NaN" in r["reason"]


def test_evaluate_empty():
    assert evaluate_checks([], TMAX) == []
