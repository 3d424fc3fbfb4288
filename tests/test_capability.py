"""Capability: counts from the cloud, exact binomial intervals, percentile Cpk."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats
from typer.testing import CliRunner

from screwerr.cli.main import app
from screwerr.products.capability import exact_interval, percentile_cpk

ROOT = Path(__file__).resolve().parents[1]


def test_exact_interval_matches_scipy_binomtest():
    for k, n in [(0, 50), (3, 50), (50, 50), (125, 5000), (1, 10**6)]:
        lo, hi = exact_interval(k, n)
        ci = stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="exact")
        # (binomtest root-finds to an absolute tolerance; beta.ppf is the closed form)
        assert float(lo) == pytest.approx(ci.low, rel=1e-6, abs=1e-15)
        assert float(hi) == pytest.approx(ci.high, rel=1e-6)


def test_percentile_cpk_of_a_normal_is_the_classical_one():
    # for a normal, X99.865 - X50 = 3 sigma, so Cpk = (USL - mu) / 3 sigma
    mu, sigma, L = 0.1, 0.2, 0.7
    q = stats.norm(mu, sigma).ppf([0.00135, 0.5, 0.99865])
    assert percentile_cpk(*q, L, signed=True) == pytest.approx((L - mu) / (3 * sigma),
                                                               rel=1e-3)
    assert percentile_cpk(*q, L, signed=False) == pytest.approx((L - mu) / (3 * sigma),
                                                                rel=1e-3)


def test_capability_files_agree_with_the_cloud(tmp_path):
    out = tmp_path / "o"
    r = CliRunner().invoke(app, [
        "run", str(ROOT / "configs" / "fits-study.yaml"), "--out", str(out), "--samples",
        "1500", "--set", 'spec={dpos_mm: "25 um", dx_mm: 0.02}',
        "--set", "output.cloud.samples=all"], catch_exceptions=False)
    assert r.exit_code in (0, 1), r.output
    assert "capability against spec" in r.output
    cloud = pd.read_parquet(out / "cloud.parquet")
    cap = pd.read_parquet(out / "capability.parquet")
    rec = json.loads((out / "run.json").read_text())
    for output, limit in (("dpos_mm", 0.025), ("dx_mm", 0.02)):
        bad = cloud[output].abs() > limit
        per_pose = bad.groupby(cloud["pose"]).mean().to_numpy()
        rows = cap[cap.output == output].sort_values("pose")
        np.testing.assert_allclose(rows["out_of_spec"], per_pose, rtol=1e-15)
        np.testing.assert_allclose(rows["ppm"], per_pose * 1e6, rtol=1e-12)
        any_pose = bad.groupby(cloud["sample"]).any().sum()
        ov = rec["capability"][output]
        assert ov["n_out"] == any_pose and ov["n_samples"] == 1500
        # Cpk from the cloud's own quantiles (exact mode here: 1500 x 61 <= 2e5)
        g = cloud.groupby("pose")[output]
        q = [g.quantile(p).to_numpy() for p in (0.00135, 0.5, 0.99865)]
        cpk = percentile_cpk(*q, limit, signed=output != "dpos_mm")
        np.testing.assert_allclose(rows["cpk"], cpk, rtol=1e-9)


def test_bad_spec_is_a_config_error(tmp_path):
    r = CliRunner().invoke(app, [
        "run", str(ROOT / "configs" / "fits-study.yaml"), "--out", str(tmp_path / "o"),
        "--set", "spec={dpos: 0.1}"])
    assert r.exit_code == 2 and "dpos_mm" in r.output and "spec" in r.output
    assert not (tmp_path / "o").exists()
