"""Correlated parameter groups (Gaussian copula) from sampling.correlations."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from typer.testing import CliRunner

from screwerr.cli.main import app

ROOT = Path(__file__).resolve().parents[1]
PUMA = ROOT / "configs" / "puma560.yaml"


def invoke(*args):
    return CliRunner().invoke(app, [str(a) for a in args], catch_exceptions=False)


def test_correlated_group_keeps_marginals_and_gets_the_correlation(tmp_path):
    corr = ('sampling.correlations=[{params: [dh.j2.a_mm, dh.j3.a_mm, dh.j3.d_mm], '
            'matrix: [[1, 0.9, -0.5], [0.9, 1, -0.4], [-0.5, -0.4, 1]]}]')
    r = invoke("run", PUMA, "--out", tmp_path / "o", "--samples", 8000, "--set", corr,
               "--set", "output.cloud.samples=all")
    assert r.exit_code in (0, 1), r.output
    s = pd.read_parquet(tmp_path / "o" / "samples.parquet")
    x = s[["dh.j2.a_mm", "dh.j3.a_mm", "dh.j3.d_mm"]].to_numpy()
    R = np.corrcoef(x.T)
    np.testing.assert_allclose(R[0, 1], 0.9, atol=0.01)
    np.testing.assert_allclose(R[0, 2], -0.5, atol=0.03)
    np.testing.assert_allclose(R[1, 2], -0.4, atol=0.03)
    # marginals unchanged: normal, +-0.05 mm read as 3 sigma
    np.testing.assert_allclose(x.std(axis=0), 0.05 / 3, rtol=0.04)
    np.testing.assert_allclose(x.mean(axis=0), 0.0, atol=0.001)
    # other parameters stay independent of the group
    other = s["dh.j4.a_mm"].to_numpy()
    assert abs(np.corrcoef(other, x[:, 0])[0, 1]) < 0.05


def test_correlation_errors_are_bad_input(tmp_path):
    for value, words in [
        ("[{params: [dh.j2.a_mm, dh.j9.a_mm], rho: 0.5}]", ["dh.j9.a_mm", "did you mean"]),
        ("[{params: [dh.j2.a_mm, dh.j3.a_mm, dh.j4.a_mm], rho: -0.9}]",
         ["positive definite"]),
        ("[{params: [dh.j2.a_mm], rho: 0.5}]", ["at least two"]),
    ]:
        r = invoke("run", PUMA, "--out", tmp_path / "o", "--set",
                   f"sampling.correlations={value}")
        assert r.exit_code == 2, r.output
        for w in words:
            assert w in " ".join(r.output.split()), (w, r.output)
        assert not (tmp_path / "o").exists()
