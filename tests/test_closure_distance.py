"""The compiled distance solver (closure_kernels.distance_chord, issue 11): per-block
geometry and chord steps in one call, against the numpy Newton solver on the shipped
six-distance-limb configs; its convergence reporting; bit-identical rows whatever the
block; picklable."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest

from screwerr.config import load_config
from screwerr.propagation.closure import ParallelPropagator
from screwerr.sampling import blocks as sampling
from screwerr.study import prepare

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ["delta-seed003", "gough-stewart", "hexa-generic"]


def _plan(name, tmp_path, samples=64):
    cfg = load_config(ROOT / "configs" / f"{name}.yaml")
    return prepare(cfg, samples=samples, model="exact", out=tmp_path / "o")


def _delta(plan, n):
    x = sampling.draw(plan.seed, plan.method, 0, n, plan.param_table, plan.copula,
                      block=plan.block_size)
    return plan.screw_map(x, np.empty((n, plan.propagator.m))).copy()


@pytest.mark.parametrize("name", CONFIGS)
@pytest.mark.parametrize("scale", [1.0, 20.0])
def test_matches_the_numpy_solver(name, scale, tmp_path):
    plan = _plan(name, tmp_path)
    prop = plan.propagator
    assert prop.solver == "distance"
    d = scale * _delta(plan, 40)
    conv = np.empty((40, prop.n_poses), bool)
    e = prop.exact(d, converged=conv)
    ref = ParallelPropagator(prop.mech, plan.sources, prop.X, solver="numpy")
    cr = np.empty_like(conv)
    g = ref.exact(d, converged=cr)
    assert (conv == cr).all() and conv.all()
    assert np.abs(e).max() > 1e-3
    np.testing.assert_allclose(e, g, rtol=0, atol=1e-10)
    assert prop.last_iterations.shape == conv.shape and (prop.last_iterations >= 1).all()


@pytest.mark.parametrize("name", CONFIGS)
def test_rows_do_not_depend_on_the_block(name, tmp_path):
    plan = _plan(name, tmp_path)
    prop = plan.propagator
    d = 20 * _delta(plan, 37)
    e = prop.exact(d)
    for rows in (np.arange(5, 12), np.array([36, 0, 17]), np.arange(37)[::-1]):
        np.testing.assert_array_equal(prop.exact(d[rows]), e[rows])
    # a strided output (model "both") gets the same numbers
    big = np.full((37, prop.n_poses, 16), -1.0)
    prop.exact(d, big[:, :, :8])
    np.testing.assert_array_equal(big[:, :, :8], e)


def test_zero_errors_and_micro_radians(tmp_path):
    plan = _plan("gough-stewart", tmp_path)
    prop = plan.propagator
    e0 = prop.exact(np.zeros((2, prop.m)))
    assert np.abs(e0).max() < 1e-12          # the nominal closure's own rounding
    d = 1e-6 * _delta(plan, 4)              # errors of 1e-6 of tolerance: linear, no cut-off
    e, lin = prop.exact(d) - e0[:1], prop.linear(d)
    assert (np.abs(lin[..., 4:7]).max(axis=-1) < 1e-8).all()
    cols = [0, 1, 2, 4, 5, 6]
    np.testing.assert_allclose(e[..., cols], lin[..., cols], rtol=1e-4, atol=1e-15)


def test_retries_and_non_converged_rows(tmp_path):
    plan = _plan("delta-seed003", tmp_path)
    prop = plan.propagator
    d = _delta(plan, 6)
    d[2] *= 400.0                           # far beyond tolerance: full Newton or NaN
    d[4] *= 5e4
    conv = np.empty((6, prop.n_poses), bool)
    e = prop.exact(d, converged=conv)
    ref = ParallelPropagator(prop.mech, plan.sources, prop.X, method="newton")
    cr = np.empty_like(conv)
    g = ref.exact(d, converged=cr)
    assert prop.last_retries > 0
    assert (conv == cr).all() and conv[[0, 1, 3, 5]].all() and not conv[4].any()
    assert np.isnan(e[~conv]).all() and np.isfinite(e[conv]).all()
    np.testing.assert_allclose(e[conv], g[conv], rtol=0, atol=1e-10)


def test_the_plan_pickles(tmp_path):
    plan = _plan("hexa-generic", tmp_path)
    prop = plan.propagator
    d = _delta(plan, 9)
    e = prop.exact(d)
    back = pickle.loads(pickle.dumps(prop))
    np.testing.assert_array_equal(back.exact(d), e)
