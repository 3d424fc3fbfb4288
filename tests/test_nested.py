"""Nested sampling (per-unit and per-motion sources) and ISO 9283 AP / RP."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
from typer.testing import CliRunner

from screwerr.cli.main import app
from screwerr.products.iso9283 import FIGURES, iso9283_block

ROOT = Path(__file__).resolve().parents[1]
PUMA = ROOT / "configs" / "puma560.yaml"
NEST = ["--set", "sampling.nested={units: 60, motions: 12}",
        "--set", "output.cloud.samples=all"]


def invoke(*args):
    return CliRunner().invoke(app, [str(a) for a in args], catch_exceptions=False)


def test_iso9283_block_against_the_definition():
    """ISO 9283 7.2.1 / 7.2.2 written out per unit and pose: position AP, RP; orientation
    per axis APa..c (signed mean), RPa..c (3 S, n - 1); and the rotation-vector norms."""
    rng = np.random.default_rng(3)
    U, M, P = 5, 7, 4
    vals = rng.normal(size=(U * M, P, 8))
    got = iso9283_block(vals, M)
    assert got.shape == (U, P, len(FIGURES))
    col = {f: k for k, f in enumerate(FIGURES)}
    for u in range(U):
        for p in range(P):
            for k, sl in enumerate((slice(0, 3), slice(4, 7))):
                pts = vals[u * M:(u + 1) * M, p, sl]
                bar = pts.mean(axis=0)
                ell = np.linalg.norm(pts - bar, axis=1)
                ap = np.linalg.norm(bar)
                rp = ell.mean() + 3 * np.sqrt(((ell - ell.mean()) ** 2).sum() / (M - 1))
                names = ("AP_mm", "RP_mm") if k == 0 else ("APr_norm_rad", "RPr_norm_rad")
                np.testing.assert_allclose(got[u, p, col[names[0]]], ap, rtol=1e-13)
                np.testing.assert_allclose(got[u, p, col[names[1]]], rp, rtol=1e-13)
            angles = vals[u * M:(u + 1) * M, p, 4:7]
            for a, axis in enumerate("abc"):
                x = angles[:, a]
                s_a = np.sqrt(((x - x.mean()) ** 2).sum() / (M - 1))
                np.testing.assert_allclose(got[u, p, col[f"AP{axis}_rad"]], x.mean(),
                                           rtol=1e-13)
                np.testing.assert_allclose(got[u, p, col[f"RP{axis}_rad"]], 3 * s_a,
                                           rtol=1e-13)


def test_iso9283_per_axis_repeatability_reads_3_sigma():
    """Isotropic orientation noise of sigma: each RPa..c reads 3 sigma; the norm form
    (mean distance + 3 S) about 3.6 sigma, which is why the standard's per-axis
    figures are reported."""
    rng = np.random.default_rng(5)
    M, sigma = 20000, 1e-4
    vals = np.zeros((M, 1, 8))
    vals[:, 0, 4:7] = rng.normal(scale=sigma, size=(M, 3))
    got = iso9283_block(vals, M)[0, 0]
    col = {f: k for k, f in enumerate(FIGURES)}
    for axis in "abc":
        assert abs(got[col[f"RP{axis}_rad"]] / sigma - 3.0) < 0.05
    assert 3.4 < got[col["RPr_norm_rad"]] / sigma < 3.8


def test_unit_and_motion_sources(tmp_path):
    out = tmp_path / "o"
    r = invoke("run", PUMA, "--out", out, *NEST, "--set", "tolerances.2.vary=motion",
               "--set", "tolerances.1.vary=motion")
    assert r.exit_code in (0, 1), r.output
    assert "ISO 9283 over 60 units x 12 motions" in r.output
    s = pd.read_parquet(out / "samples.parquet")
    assert len(s) == 720
    unit = s["sample"] // 12
    g = s.groupby(unit)
    # per unit: D–H errors and the clearance sizes; per motion: encoders and directions
    assert (g["dh.j2.a_mm"].nunique() == 1).all() and s["dh.j2.a_mm"].nunique() == 60
    assert (g["clearance.j2.hole_mm"].nunique() == 1).all()
    assert (g["actuation.j1.q_rad"].nunique() == 12).all()
    assert (g["clearance.j2.phi_rad"].nunique() == 12).all()
    iso = pd.read_parquet(out / "iso9283.parquet")
    assert (iso["units"] == 60).all()
    # AP and RP from the cloud, independently
    cloud = pd.read_parquet(out / "cloud.parquet")
    pose0 = cloud[cloud.pose == 0].sort_values("sample")
    pts = pose0[["dx_mm", "dy_mm", "dz_mm"]].to_numpy().reshape(60, 12, 3)
    bar = pts.mean(axis=1)
    ap = np.linalg.norm(bar, axis=1)
    ell = np.linalg.norm(pts - bar[:, None], axis=2)
    rp = ell.mean(axis=1) + 3 * ell.std(axis=1, ddof=1)
    assert iso.loc[0, "AP_mm_max"] == ap.max() and iso.loc[0, "RP_mm_max"] == rp.max()
    np.testing.assert_allclose(iso.loc[0, "RP_mm_mean"], rp.mean(), rtol=1e-12)
    rec = json.loads((out / "run.json").read_text())
    assert rec["iso9283"]["units"] == 60 and "iso9283.parquet" in rec["files"]


def test_all_per_unit_means_perfect_repeatability(tmp_path):
    out = tmp_path / "o"
    r = invoke("run", PUMA, "--out", out, *NEST)          # every source per unit
    assert r.exit_code in (0, 1), r.output
    iso = pd.read_parquet(out / "iso9283.parquet")
    np.testing.assert_allclose(iso["RP_mm_max"], 0.0, atol=1e-12)
    s = pd.read_parquet(out / "summary.parquet")
    # AP is then each unit's own position error: same extremes as the summary
    np.testing.assert_allclose(iso["AP_mm_max"], s["dpos_mm_max"], rtol=1e-12)


def test_nested_rejects_samples_flag(tmp_path):
    r = invoke("run", PUMA, "--out", tmp_path / "o", "--samples", 100, *NEST)
    assert r.exit_code == 2 and "nested" in r.output
