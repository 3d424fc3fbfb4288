"""screwerr sweep: grid expansion, one row per point, JUnit, exit codes."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from screwerr.cli.main import app
from screwerr.config.schema import Sweep

ROOT = Path(__file__).resolve().parents[1]
CFG = ROOT / "configs" / "fits-sweep.yaml"


def invoke(*args):
    return CliRunner().invoke(app, [str(a) for a in args], catch_exceptions=False)


def test_grid_expansion():
    s = Sweep.model_validate({"keys": {"a": [1, 2], "b": ["x", "y", "z"]}})
    assert len(s.points()) == 6 and s.points()[1] == {"a": 1, "b": "y"}
    z = Sweep.model_validate({"mode": "zip", "keys": {"a": [1, 2], "b": ["x", "y"]}})
    assert z.points() == [{"a": 1, "b": "x"}, {"a": 2, "b": "y"}]
    r = Sweep.model_validate({"keys": {"a": {"start": 0.01, "stop": 0.05, "num": 5}}})
    assert [p["a"] for p in r.points()] == pytest.approx([0.01, 0.02, 0.03, 0.04, 0.05])
    st = Sweep.model_validate({"keys": {"a": {"start": 1, "stop": 2, "step": 0.5}}})
    assert [p["a"] for p in st.points()] == pytest.approx([1, 1.5, 2])
    with pytest.raises(Exception, match="zip needs lists of one length"):
        Sweep.model_validate({"mode": "zip", "keys": {"a": [1, 2], "b": [1]}})


def test_sweep_rows_junit_and_exit_code(tmp_path):
    out, junit = tmp_path / "sw", tmp_path / "report.xml"
    r = invoke("sweep", CFG, "--out", out, "--samples", 800, "--junit", junit)
    assert r.exit_code == 1, r.output                 # the g6 and f7 points miss 30 um
    df = pd.read_parquet(out / "sweep.parquet")
    assert len(df) == 6 and list(df["point"]) == list(range(6))
    assert set(df["tolerances.1.fit"]) == {"40 H7/k6", "40 H7/g6", "40 H8/f7"}
    csv = pd.read_csv(out / "sweep.csv")
    assert list(csv.columns) == list(df.columns)
    for _, row in df.iterrows():
        rec = json.loads((Path(row["dir"]) / "run.json").read_text())
        assert row["dpos_mm_p99"] == rec["trajectory_max"]["dpos_mm"]["p99"]["value"]
        assert row["checks_passed"] == rec["checks_passed"]
        assert rec["overrides"][0].startswith("tolerances.1.fit=")
    # the looser the shoulder fit, the larger the error
    p99 = df.groupby("tolerances.1.fit")["dpos_mm_p99"].mean()
    assert p99["40 H7/k6"] < p99["40 H7/g6"] < p99["40 H8/f7"]
    suite = ET.parse(junit).getroot().find("testsuite")
    cases = suite.findall("testcase")
    assert len(cases) == 6 and int(suite.get("failures")) == (~df["checks_passed"]).sum()
    failed = [c for c in cases if c.find("failure") is not None]
    assert all("dpos_mm.p99 < 0.03" in c.get("name") for c in failed)


def test_sweep_passes_with_exit_0(tmp_path):
    r = invoke("sweep", CFG, "--out", tmp_path / "o", "--samples", 300,
               "--set", 'checks=["dpos_mm.max < 1"]')
    assert r.exit_code == 0, r.output
    assert "PASS" in r.output and "FAIL" not in r.output


def test_bad_sweep_point_writes_nothing(tmp_path):
    text = CFG.read_text().replace('"40 H8/f7"', '"40 H8/q7"')
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(text)
    r = invoke("sweep", cfg, "--out", tmp_path / "o")
    assert r.exit_code == 2
    assert "sweep point 4" in r.output and "q" in r.output and "Traceback" not in r.output
    assert not (tmp_path / "o").exists()
    r = invoke("sweep", ROOT / "configs" / "puma560.yaml", "--out", tmp_path / "p")
    assert r.exit_code == 2 and "sweep" in r.output


def test_validate_checks_every_sweep_point(tmp_path):
    r = invoke("validate", CFG)
    assert r.exit_code == 0 and "6 points" in r.output
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(CFG.read_text().replace('"10 um"', '"10 deg"'))
    r = invoke("validate", cfg)
    assert r.exit_code == 2 and "sweep point 1" in r.output and "length" in r.output
