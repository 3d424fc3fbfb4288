"""Worst case: support-function extremes against brute force."""

from __future__ import annotations

import itertools

import numpy as np

from screwerr.products.worstcase import component_extremes, max_norm, support

RNG = np.random.default_rng(7)


def brute_vertices(A, c, half):
    """max |y| over the zonotope by enumerating all 2^m sign vectors: (P,)."""
    m = A.shape[2]
    best = np.zeros(A.shape[0])
    for s in itertools.product((-1.0, 1.0), repeat=m):
        y = c + np.einsum("pkm,m->pk", A, np.array(s) * half)
        best = np.maximum(best, np.linalg.norm(y, axis=1))
    return best


def test_zonotope_norm_equals_vertex_enumeration():
    P, m = 5, 10
    A = RNG.normal(size=(P, 3, m))
    A[:, :, 3] = A[:, :, 2]                          # parallel columns, as in real arms
    A[:, 2, 5:7] = 0.0                               # columns in a common plane
    c = RNG.normal(size=(P, 3)) * 0.3
    half = RNG.uniform(0.1, 1.0, size=m)
    res = max_norm(A, c, half, [], rtol=1e-12)
    ref = brute_vertices(A, c, half)
    np.testing.assert_allclose(res["value"], ref, rtol=1e-11)
    assert (res["upper"] >= res["value"]).all()
    assert (res["upper"] <= res["value"] * (1 + 1e-11)).all()


def test_discs_against_dense_enumeration():
    P, m = 3, 4
    A = RNG.normal(size=(P, 3, m))
    c = RNG.normal(size=(P, 3)) * 0.2
    half = RNG.uniform(0.1, 0.5, size=m)
    Bs = [0.3 * RNG.normal(size=(P, 3, 2)), 0.2 * RNG.normal(size=(P, 3, 2))]
    res = max_norm(A, c, half, Bs, rtol=1e-10)
    # brute force: every zonotope vertex plus 720 x 720 points on the two circles
    th = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    w = np.stack([np.cos(th), np.sin(th)], 1)
    ref = np.zeros(P)
    for s in itertools.product((-1.0, 1.0), repeat=m):
        z = c + np.einsum("pkm,m->pk", A, np.array(s) * half)          # (P, 3)
        d1 = np.einsum("pkl,nl->pnk", Bs[0], w)                        # (P, N, 3)
        d2 = np.einsum("pkl,nl->pnk", Bs[1], w)
        y = z[:, None, None, :] + d1[:, :, None, :] + d2[:, None, :, :]
        ref = np.maximum(ref, np.linalg.norm(y, axis=-1).max(axis=(1, 2)))
    # the dense grid is a lower bound, within its resolution of the maximum
    assert (res["value"] >= ref * (1 - 1e-12)).all()
    np.testing.assert_allclose(res["value"], ref, rtol=2e-5)
    np.testing.assert_allclose(res["upper"], res["value"], rtol=1e-9)
    # and the value is attained: h at the maximising direction
    np.testing.assert_allclose(support(A, c, half, Bs, np.arange(P), res["u"]),
                               res["value"], rtol=1e-14)


def test_component_extremes_against_brute_force():
    P, m = 4, 8
    J = RNG.normal(size=(P, 6, m + 2))
    reg = {"centre": np.r_[RNG.normal(size=m) * 0.1, 0.0, 0.0],
           "half": np.r_[RNG.uniform(0, 1, size=m), 0.0, 0.0], "discs": [((m, m + 1), 0.4)]}
    lo, hi = component_extremes(J, reg)
    th = np.linspace(0, 2 * np.pi, 3600, endpoint=False)
    best_hi, best_lo = np.full((P, 6), -np.inf), np.full((P, 6), np.inf)
    for s in itertools.product((-1.0, 1.0), repeat=m):
        d = np.r_[reg["centre"][:m] + np.array(s) * reg["half"][:m]]
        base = J[:, :, :m] @ d                                          # (P, 6)
        disc = np.einsum("prl,nl->prn", J[:, :, m:], 0.4 * np.stack([np.cos(th),
                                                                      np.sin(th)], 1))
        best_hi = np.maximum(best_hi, (base[:, :, None] + disc).max(-1))
        best_lo = np.minimum(best_lo, (base[:, :, None] + disc).min(-1))
    np.testing.assert_allclose(hi, best_hi, rtol=1e-6)
    np.testing.assert_allclose(lo, best_lo, rtol=1e-6)


def test_ball_regions_against_dense_sampling():
    """A ball clearance is a ball of its radius: component extremes r |J[cols]| and the
    certified maximal norm against dense points on the sphere."""
    P, m = 3, 4
    J = RNG.normal(size=(P, 6, m + 3))
    reg = {"centre": np.r_[RNG.normal(size=m) * 0.1, 0.0, 0.0, 0.0],
           "half": np.r_[RNG.uniform(0, 1, size=m), 0.0, 0.0, 0.0],
           "discs": [((m, m + 1, m + 2), 0.3)]}
    lo, hi = component_extremes(J, reg)
    g = RNG.normal(size=(20000, 3))
    ball = 0.3 * g / np.linalg.norm(g, axis=1, keepdims=True)
    best_hi = np.full((P, 6), -np.inf)
    for s in itertools.product((-1.0, 1.0), repeat=m):
        d = reg["centre"][:m] + np.array(s) * reg["half"][:m]
        vals = (J[:, :, :m] @ d)[:, :, None] + np.einsum("prl,nl->prn", J[:, :, m:], ball)
        best_hi = np.maximum(best_hi, vals.max(-1))
    assert (hi >= best_hi - 1e-12).all()
    np.testing.assert_allclose(hi, best_hi, rtol=2e-3)
    np.testing.assert_allclose(lo, 2 * (J[:, :, :m] @ reg["centre"][:m]) - hi, rtol=1e-12)
    J3 = J[:, :3, :]
    c = J3 @ reg["centre"]
    res = max_norm(J3, c, reg["half"], [0.3 * J3[:, :, m:]])
    dense = np.zeros(P)
    for s in itertools.product((-1.0, 1.0), repeat=m):
        d = reg["centre"][:m] + np.array(s) * reg["half"][:m]
        y = (J3[:, :, :m] @ d)[:, :, None] + np.einsum("prl,nl->prn", J3[:, :, m:], ball)
        dense = np.maximum(dense, np.linalg.norm(y, axis=1).max(-1))
    assert (res["value"] >= dense * (1 - 1e-12)).all()
    np.testing.assert_allclose(res["value"], dense, rtol=2e-3)


def test_worstcase_file_bounds_every_first_order_sample(tmp_path):
    """Bounded distributions: no sampled first-order error leaves the worst-case box,
    and the exact model at the extreme point is close to the first-order extreme."""
    import json
    from pathlib import Path

    import pandas as pd
    from typer.testing import CliRunner

    from screwerr.cli.main import app

    root = Path(__file__).resolve().parents[1]
    out = tmp_path / "o"
    r = CliRunner().invoke(app, ["run", str(root / "configs" / "fits-study.yaml"), "--out",
                                 str(out), "--samples", "2000"], catch_exceptions=False)
    assert r.exit_code in (0, 1), r.output
    cloud = pd.read_parquet(out / "cloud.parquet")
    wc = pd.read_parquet(out / "worstcase.parquet").set_index("pose").drop(columns="t_s")
    j = cloud.join(wc, on="pose")
    tol = 1e-12
    for c in ("dx_mm", "dy_mm", "dz_mm"):
        assert (j[f"{c}_lin"] <= j[f"{c}_wc_max"] + tol).all()
        assert (j[f"{c}_lin"] >= j[f"{c}_wc_min"] - tol).all()
    assert (j["dpos_mm_lin"] <= j["dpos_mm_wc"] * (1 + 1e-9) + tol).all()
    # the sampled maximum gets close to the worst case (uniform phi, truncated sizes)
    assert j.groupby("pose")["dpos_mm_lin"].max().max() > 0.5 * wc["dpos_mm_wc"].max()
    np.testing.assert_allclose(wc["dpos_mm_wc_exact"], wc["dpos_mm_wc"], rtol=1e-3)
    rec = json.loads((out / "run.json").read_text())
    assert rec["worst_case"]["dpos_mm"]["value"] == wc["dpos_mm_wc"].max()
    assert "worst case over the tolerance region" in r.output


def test_a_circle_of_maximising_directions_stops_with_a_rigorous_bound():
    """A disc alone (an interference fit leaves one pin clearance in a plane): every
    direction of a great circle maximises, the patches left double with every level; the
    search stops at its patch budget with value <= true maximum <= upper."""
    import time

    P = 3
    B = np.zeros((P, 3, 2))
    B[:, 0, 0] = B[:, 1, 1] = 0.02                       # disc of radius 0.02 in x-y
    A = np.zeros((P, 3, 1))
    c = np.zeros((P, 3))
    t0 = time.perf_counter()
    res = max_norm(A, c, np.zeros(1), [B], max_patches=20_000)
    assert time.perf_counter() - t0 < 10
    assert (res["value"] <= 0.02 * (1 + 1e-12)).all()
    assert (res["upper"] >= 0.02 * (1 - 1e-12)).all()
    assert (res["upper"] - res["value"] < 1e-3 * 0.02).all()
