"""The compiled limb solver (closure_kernels.limb_chord, issue 11) against the numpy
Newton solver it replaces: the same answers to 1e-10 mm and the same convergence flags
on every shipped parallel config, at tolerance size and beyond; micro-radian rotations
kept; each sample's numbers independent of the others in its block; a run's numbers
independent of workers and batch size."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from screwerr.config import load_config
from screwerr.propagation import closure as cl, closure_kernels as kp
from screwerr.propagation.closure import ParallelPropagator
from screwerr.sampling import blocks as sampling
from screwerr.study import prepare, run

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
SHIPPED = ["rupu", "gearshift", "gough-stewart", "hexa-generic", "delta-seed003"]


def _setup(name: str, tmp_path, samples: int = 48):
    plan = prepare(load_config(CONFIGS / f"{name}.yaml"), samples=samples, model="exact",
                   out=tmp_path / "out")
    prop = plan.propagator
    x = sampling.draw(plan.seed, plan.method, 0, samples, plan.param_table, plan.copula,
                      block=plan.block_size)
    delta = np.array(plan.screw_map(x, np.empty((samples, prop.m))))
    gen = prop if prop.solver == "generic" else ParallelPropagator(
        prop.mech, plan.sources, prop.X, solver="generic")
    return plan, gen, delta


def test_the_limb_mechanisms_pick_the_compiled_solver(tmp_path):
    for name in ("rupu", "gearshift"):
        plan, gen, _ = _setup(name, tmp_path / name, 4)
        assert plan.propagator.solver == "generic"
    with pytest.raises(ValueError):
        ParallelPropagator(gen.mech, plan.sources, gen.X, solver="scipy")


@pytest.mark.parametrize("name", SHIPPED)
@pytest.mark.parametrize("scale", [1.0, 20.0])
def test_compiled_matches_numpy_newton(name, scale, tmp_path):
    """Every shipped parallel config (the distance-limb ones forced onto the generic
    solver): the values to 1e-10 mm / rad and the same flags, at tolerance size and 20x."""
    _, gen, delta = _setup(name, tmp_path)
    d = scale * delta
    conv = np.empty((d.shape[0], gen.n_poses), dtype=bool)
    got = gen.exact(d, converged=conv)
    ref, cref = gen.exact_generic(d)
    np.testing.assert_array_equal(conv, cref)
    assert cref.mean() > 0.99
    np.testing.assert_array_equal(np.isnan(got), np.isnan(ref))
    if scale == 1.0:
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-10, equal_nan=True)
    else:
        # at 20x the numpy solver's own stop (a predicted Newton step) leaves up to
        # 1.3e-10 (gearshift): both against a solve to 1e-16 mm
        tight = np.empty_like(ref)
        ct = np.empty_like(cref)
        gen._exact_generic(d, tight, ct, tol=1e-16, max_iter=60)
        ok = cref & ct
        assert ok.mean() > 0.9
        np.testing.assert_allclose(got[ok], tight[ok], rtol=0, atol=1e-10)
        np.testing.assert_allclose(ref[ok], tight[ok], rtol=0, atol=1e-9)
    if scale == 1.0 and name in ("rupu", "gearshift"):
        assert gen.last_retries == 0           # tolerance size: the chord alone
        assert gen.last_iterations.max() <= 4
    elif scale == 1.0:                         # 350-780 mm geometry: a few stall at rounding
        assert gen.last_retries <= 0.1 * conv.size


def test_the_numpy_solver_is_kept_as_an_option(tmp_path):
    plan, gen, delta = _setup("rupu", tmp_path, 8)
    ref = ParallelPropagator(gen.mech, plan.sources, gen.X, solver="numpy")
    assert ref.solver == "numpy"
    np.testing.assert_allclose(gen.exact(delta), ref.exact(delta), rtol=0, atol=1e-10)


def test_far_and_failing_samples_go_to_newton_and_report_as_today(tmp_path):
    """Errors far beyond tolerances: the chord gives up on some sample-poses, the numpy
    Newton solver takes them; flags and NaN rows as the numpy solver's own."""
    _, gen, delta = _setup("rupu", tmp_path, 16)
    d = 3000.0 * delta
    conv = np.empty((d.shape[0], gen.n_poses), dtype=bool)
    got = gen.exact(d, converged=conv)
    ref, cref = gen.exact_generic(d)
    assert gen.last_retries > 0
    assert not cref.all()                      # some do not converge at all
    np.testing.assert_array_equal(conv, cref)
    np.testing.assert_array_equal(np.isnan(got).any(axis=2), ~cref)
    np.testing.assert_allclose(got[cref], ref[cref], rtol=0, atol=1e-10)


@pytest.mark.parametrize("name", ["rupu", "gearshift"])
def test_micro_radian_errors_are_kept(name, tmp_path):
    """At 1e-3 of the tolerances (rotations of 0.01-1 micro-radian) the exact errors
    equal the first-order ones to 1e-5 (relative): nothing near zero is cut off."""
    _, gen, delta = _setup(name, tmp_path, 8)
    d = 1e-3 * delta
    ex, li = gen.exact(d), gen.linear(d)
    assert np.all(ex[..., 7] > 1e-8) and np.all(ex[..., 7] < 2e-6)
    for c in (3, 7):
        np.testing.assert_allclose(ex[..., c], li[..., c], rtol=1e-5)


def test_zero_errors_give_zero(tmp_path):
    _, gen, delta = _setup("rupu", tmp_path, 2)
    out = gen.exact(np.zeros_like(delta))
    assert np.abs(out).max() < 1e-10


@pytest.mark.parametrize("name", ["rupu", "gearshift"])
def test_a_sample_does_not_depend_on_the_others(name, tmp_path):
    """The kernel on any subset of a block's rows gives those rows bit for bit (the
    engine's block composition, worker count and batch size cannot change a number)."""
    _, gen, delta = _setup(name, tmp_path, 40)
    S, P = delta.shape[0], gen.n_poses
    T = gen._limbs
    F = gen.limb_factors(delta).copy()
    x1 = (delta @ T["W0"]).reshape(S, T["nu"], P)

    def solve(rows):
        out = np.empty((len(rows), P, 8))
        c = np.empty((len(rows), P), bool)
        it = np.empty((len(rows), P), np.int64)
        rt = np.empty((len(rows), P), bool)
        kp.limb_chord(np.ascontiguousarray(x1[rows]), np.ascontiguousarray(F[rows]),
                      *T["args"], cl.GENERIC_TOL_MM, gen.lc, cl.MAX_ITER, out, c, it, rt)
        return out
    full = solve(np.arange(S))
    for rows in (np.arange(3, 11), np.array([17]), np.arange(S)[::-3]):
        assert np.array_equal(solve(rows), full[rows])


def test_rupu_numbers_do_not_depend_on_workers_or_batch(tmp_path):
    frames = []
    for i, (workers, over) in enumerate([(1, []), (2, []), (2, ["sampling.batch=2048"])]):
        plan = prepare(load_config(CONFIGS / "rupu.yaml", over), samples=2500,
                       model="exact", out=tmp_path / f"o{i}")
        rec = run(plan, workers=workers)
        assert rec["convergence"]["not_converged"] == 0
        frames.append(pd.read_parquet(tmp_path / f"o{i}" / "summary.parquet"))
    for f in frames[1:]:
        pd.testing.assert_frame_equal(frames[0], f, check_exact=True)
