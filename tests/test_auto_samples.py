"""samples: auto and the p99 confidence intervals."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import binom
from typer.testing import CliRunner

from screwerr.cli.main import app

ROOT = Path(__file__).resolve().parents[1]
FITS = ROOT / "configs" / "fits-study.yaml"


def invoke(*args):
    return CliRunner().invoke(app, [str(a) for a in args], catch_exceptions=False)


def test_p99_interval_is_the_order_statistic_interval(tmp_path):
    out = tmp_path / "o"
    r = invoke("run", FITS, "--out", out, "--samples", 1500,      # exact quantiles here
               "--set", "output.cloud.samples=all")
    assert r.exit_code in (0, 1), r.output
    cloud = pd.read_parquet(out / "cloud.parquet")
    s = pd.read_parquet(out / "summary.parquet")
    n = 1500
    lo_rank = int(binom.ppf(0.025, n, 0.99))
    hi_rank = int(binom.ppf(0.975, n, 0.99)) + 1
    g = cloud.groupby("pose")["dpos_mm"]
    # order statistics of ranks lo_rank and hi_rank (1-based)
    lo = g.apply(lambda v: np.sort(v.to_numpy())[lo_rank - 1]).to_numpy()
    hi = g.apply(lambda v: np.sort(v.to_numpy())[hi_rank - 1]).to_numpy()
    np.testing.assert_allclose(s["dpos_mm_p99_ci_low"], lo, rtol=1e-12)
    np.testing.assert_allclose(s["dpos_mm_p99_ci_high"], hi, rtol=1e-12)
    assert (s["dpos_mm_p99_ci_low"] <= s["dpos_mm_p99"]).all()
    assert (s["dpos_mm_p99"] <= s["dpos_mm_p99_ci_high"]).all()
    rec = json.loads((out / "run.json").read_text())
    assert rec["p99_intervals"]["dpos_mm"]["ci_low"] <= rec["p99_intervals"]["dpos_mm"]["value"]


def test_auto_stops_when_the_interval_is_narrow_enough(tmp_path):
    sets = ["--set", "sampling.samples=auto", "--set", 'sampling.precision={dpos_mm: "1 um"}',
            "--set", "sampling.max_samples=200000"]
    out = tmp_path / "a"
    r = invoke("run", FITS, "--out", out, *sets)
    assert r.exit_code in (0, 1), r.output
    rec = json.loads((out / "run.json").read_text())
    auto = rec["auto_samples"]
    counts = [x["samples"] for x in auto["rounds"]]
    assert counts[0] == 8 * 1024 and all(b == 2 * a for a, b in zip(counts, counts[1:]))
    assert auto["reached"] and auto["rounds"][-1]["p99_ci_width"]["dpos_mm"] <= 0.001
    assert len(counts) == 1 or auto["rounds"][-2]["p99_ci_width"]["dpos_mm"] > 0.001
    assert rec["samples"] == counts[-1] < 200000
    s = pd.read_parquet(out / "summary.parquet")
    assert (s["count"] == counts[-1]).all()
    assert "precision reached" in r.output
    # the same seed stops at the same place with the same numbers
    r2 = invoke("run", FITS, "--out", tmp_path / "b", *sets, "--workers", 1)
    s2 = pd.read_parquet(tmp_path / "b" / "summary.parquet")
    pd.testing.assert_frame_equal(s, s2, check_exact=True)


def test_auto_needs_a_precision(tmp_path):
    r = invoke("run", FITS, "--out", tmp_path / "o", "--set", "sampling.samples=auto")
    assert r.exit_code == 2 and "precision" in r.output


def test_shipped_auto_config_as_is(tmp_path):
    r = invoke("run", ROOT / "configs" / "planar-file.yaml", "--out", tmp_path / "o")
    assert r.exit_code in (0, 1), r.output
    rec = json.loads((tmp_path / "o" / "run.json").read_text())
    assert rec["auto_samples"]["reached"]
    assert rec["auto_samples"]["rounds"][-1]["p99_ci_width"]["dpos_mm"] <= 0.005
