"""Parallel mechanisms (MODEL.md 2.2, 3, 4): nominal IK against hand formulas, the distance
kernel against the generic Newton, first order against finite differences, hand-computed
Delta cases, convergence flags, bad poses, ball clearance sampling, config errors and
reproducibility."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from hypothesis import example, given, settings, strategies as st
from scipy import stats as sps
from typer.testing import CliRunner

from screwerr.cli.main import app
from screwerr.maths import lie
from screwerr.sampling import blocks as sampling
from screwerr.config import load_config
from screwerr.errors import ConfigError
from screwerr.model.mechanisms import limbs as pm
from screwerr.propagation.closure import (ParallelPropagator, _length_scale, distance_actuator,
                               limb_ik, limb_state)
from screwerr.model.sources.limbs import BallClearanceSource
from screwerr.execution.blocks import compute_block as _block, param_slices as _param_slices
from screwerr.study import prepare, run

runner = CliRunner()
GEOM = dict(R=200.0, r=50.0, La=400.0, Lb=950.0, a1=40.0, a2=40.0)
DELTA = "mechanism: {kind: delta, R: 200, r: 50, La: 400, Lb: 950, a1: 40, a2: 40}\n"
GS = "mechanism: {kind: gough-stewart, base_radius: 300, platform_radius: 150}\n"
ALL_DELTA = """tolerances:
  - {source: structural, chains: all, params: {R: "±0.1 mm", r: "±0.1 mm", La: "±0.1 mm", a1: "±0.1 mm", a2: "±0.1 mm"}}
  - {source: structural, rods: all, params: {Lb: "±0.1 mm"}}
  - {source: actuation, chains: all, value: "±0.1 deg"}
  - {source: ball-clearance, balls: all, value: 0.1}
  - {source: clearance, joints: all, fit: "20 H7/g6"}
"""
# the example config of the brief (/tmp/delta.yaml)
DELTA_YAML = ("name: delta-test\n" + DELTA + ALL_DELTA +
              "trajectory: {kind: cartesian-path, points: [[-600, 0, 800], [600, 0, 800]], "
              "steps: 24}\nsampling: {samples: 2000, seed: 1}\n")
CONFIGS = {
    "delta": DELTA + ALL_DELTA + "trajectory: {kind: cartesian-path, points: "
             "[[-500, 200, 750], [400, -300, 950]], steps: 3}\n",
    "gough-stewart": GS + """tolerances:
  - {source: structural, legs: all, params: {bx: "±0.1 mm", by: "±0.1 mm", bz: "±0.1 mm", px: "±0.1 mm", py: "±0.1 mm", pz: "±0.1 mm", L0: "±0.1 mm"}}
  - {source: actuation, legs: all, value: "±0.05 mm"}
  - {source: ball-clearance, balls: all, value: 0.05}
  - {source: clearance, joints: all, fit: "20 H7/g6"}
trajectory: {kind: cartesian-path, points: [[0, 0, 300], [40, -30, 330]], orientations: [[0, 0, 0], [4, -3, 8]], steps: 3}
""",
    "rupu": """mechanism: {kind: rupu, R: 150, r: 50, ls: 50, height: 120}
tolerances:
  - {source: structural, chains: all, params: {R: "±0.05 mm", ls: "±0.05 mm", le: "±0.05 mm", r: "±0.05 mm", ox: "±0.05 mm", pz: "±0.05 mm"}}
  - {source: actuation, actuators: [c1.swing, c2.swing, c3.swing], value: "±0.05 deg"}
  - {source: actuation, actuators: [c1.extend, c2.extend, c3.extend], value: "±0.05 mm"}
  - {source: clearance, joints: all, fit: "10 H7/g6"}
trajectory: {kind: cartesian-path, points: [[0, 0, 120], [8, -6, 126]], orientations: [[0, 0, 0], [2, -2, 3]], steps: 2}
""",
    "spherical2": """mechanism: {kind: spherical2, knob: 100}
tolerances:
  - {source: structural, joints: all, params: {wx: "±0.05 deg", wy: "±0.05 deg"}}
  - {source: actuation, actuators: all, value: "±0.05 deg"}
trajectory: {kind: cartesian-path, points: [[0, 0, 100], [30, 20, 90], [-20, 40, 80]]}
""",
}
POS = [0, 1, 2, 4, 5, 6]            # exact output columns that are the twist's components


# -- helpers ---------------------------------------------------------------------------------
def invoke(*args):
    return runner.invoke(app, [str(a) for a in args], catch_exceptions=False)


def _plan(tmp_path, text, name="cfg.yaml", samples=64, overrides=()):
    path = tmp_path / name
    path.write_text(text if text.startswith("name:") else "name: t\n" + text)
    return prepare(load_config(path, list(overrides)), samples=samples, out=tmp_path / "out")


def _sample_delta(plan, n):
    """Screw magnitudes (n, m) sampled exactly as the pipeline does (block 0 on)."""
    xs = []
    for b, (s, e) in enumerate(sampling.block_ranges(n, plan.block_size)):
        u = plan.copula.apply(sampling.uniforms(plan.seed, plan.method, b, e - s,
                                                len(plan.params), block=plan.block_size))
        xs.append(plan.param_table.ppf(u))
    x = np.vstack(xs)
    return x, np.concatenate([src.screw_coords(x[:, sl]) for src, sl in
                              zip(plan.sources, _param_slices(plan))], axis=1)


def _delta_row(prop, **values):
    """One delta row with the named screws (``structural.c1.R`` as ``structural__c1__R``)."""
    names = [s.name for s in prop.screws]
    d = np.zeros(len(names))
    for k, v in values.items():
        d[names.index(k.replace("__", "."))] = v
    return d


def _rows(prop, *dicts):
    return np.stack([_delta_row(prop, **d) for d in dicts])


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def delta_hand_ik(X, R, r, La, Lb, a1, a2):
    """SPEC.md Delta: elbow ball R u + La (cos th u + sin th z) +- a1 t, platform ball
    p + r u +- a2 t (translation-only poses).  Per chain and rod, |ball - elbow| = Lb as
    g_u cos th + g_z sin th = K, root nearest 0: (P, 3, 2)."""
    p = X[:, :3, 3]
    out = np.empty((len(X), 3, 2))
    for i in range(3):
        phi = 2 * np.pi * i / 3
        u = np.array([np.cos(phi), np.sin(phi), 0.0])
        t = np.array([-np.sin(phi), np.cos(phi), 0.0])
        for k, s in enumerate((1.0, -1.0)):
            g = p + (r - R) * u + s * (a2 - a1) * t
            K = (np.sum(g * g, axis=1) + La ** 2 - Lb ** 2) / (2 * La)
            gu, gz = g @ u, g[:, 2]
            base, rho = np.arctan2(gz, gu), np.hypot(gu, gz)
            assert (np.abs(K) <= rho).all()
            c1 = _wrap(base + np.arccos(K / rho))
            c2 = _wrap(base - np.arccos(K / rho))
            out[:, i, k] = np.where(np.abs(c1) <= np.abs(c2), c1, c2)
    return out


def _poses(rows):
    return np.stack([lie.xyz_rpy_transform(np.array(r[:3], float), np.radians(r[3:]))
                     for r in rows])


def _gs_anchors():
    b = pm.hexagon_points(300, pm.paired_angles(15, 0))
    p = np.roll(pm.hexagon_points(150, pm.paired_angles(15, 60)), 1, axis=0)
    return b, p


def _check_limbs_close(mech, prop, tol=1e-9):
    """Every limb's chain at its nominal joints reaches the platform pose."""
    for i, limb in enumerate(mech.limbs):
        T, _ = limb_state(limb.chain, prop.q_nom[i], limb.chain.factors()[None])
        assert np.abs(T - prop.X).max() < tol, limb.name


def _check_zero_errors(prop, tol=1e-12):
    conv = np.empty((3, prop.n_poses), bool)
    e = prop.exact(np.zeros((3, prop.m)), converged=conv)
    assert conv.all() and np.abs(e).max() < tol
    # the generic Newton (the oracle) is as good as its documented tolerance
    g, c = prop.exact_generic(np.zeros((2, prop.m)))
    # the full-chain products round near 1e-15 rad, times 1000 mm lever arms, and the
    # numpy Newton's pseudo-inverse steps stop at 1e-12 mm: 1e-10 mm was exceeded (1.1e-10,
    # a Delta with a1 = 47.5, a2 = 10 mm, found by hypothesis in a fresh clone): 1e-9 mm,
    # 1e-12 of the lever arms
    assert c.all() and np.abs(g).max() < 1e-9
    np.testing.assert_array_equal(prop.nominal, prop.X @ prop.mech.tool)


# -- 1. IK / FK round trips --------------------------------------------------------------------
def test_delta_ik_closed_form_numeric_and_hand_agree():
    mech = pm.delta(**GEOM)
    s = np.linspace(-600, 600, 7)
    pts = ([(x, 0, 800) for x in s] + [(0, y, 800) for y in s]
           + [(0, 0, z) for z in np.linspace(650, 1000, 6)])
    X = np.stack([lie.trans(*p) for p in pts])
    lc = _length_scale(mech)
    for limb, form in zip(mech.limbs, mech.distance_forms()):
        v, ok = distance_actuator(limb, form, X)
        assert ok.all()
        q0 = np.broadcast_to(limb.home_q, (len(X), limb.chain.n_joints)).copy()
        q, res = limb_ik(limb, X, q0, list(range(limb.chain.n_joints)), False, lc)
        assert res.max() < 1e-9
        np.testing.assert_allclose(q[:, form["R"]], v, rtol=0, atol=1e-9)
    prop = ParallelPropagator(mech, [], X)
    assert prop.solver == "distance"
    hand = delta_hand_ik(X, **GEOM)
    for i in range(3):
        np.testing.assert_allclose(prop.q_act[:, i], hand[:, i, 0], rtol=0, atol=1e-9)
        np.testing.assert_allclose(prop.q_act[:, i], hand[:, i, 1], rtol=0, atol=1e-9)
    _check_limbs_close(mech, prop)
    _check_zero_errors(prop)


@settings(max_examples=15, deadline=None)
@given(R=st.floats(150, 250), r=st.floats(30, 80), La=st.floats(300, 450),
       a1=st.floats(10, 50), a2=st.floats(10, 50), x=st.floats(-200, 200),
       y=st.floats(-200, 200), dz=st.floats(-80, 80))
@example(R=150.0, r=60.0, La=300.0, a1=47.5, a2=10.0, x=0.0, y=0.0, dz=0.0)
def test_delta_hand_ik_random_geometry(R, r, La, a1, a2, x, y, dz):
    Lb = 950.0
    if a1 != a2:
        # not a parallelogram: off the z axis the two rods of a pair need different arm
        # angles (unreachable with the platform level), on it they agree
        x = y = 0.0
    mech = pm.delta(R, r, La, Lb, a1, a2)
    X = lie.trans(x, y, mech.description["z_home"] + dz)[None]
    prop = ParallelPropagator(mech, [], X)
    hand = delta_hand_ik(X, R, r, La, Lb, a1, a2)
    np.testing.assert_allclose(prop.q_act[0], hand[0, :, 0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(prop.q_act[0], hand[0, :, 1], rtol=0, atol=1e-9)
    _check_limbs_close(mech, prop)
    _check_zero_errors(prop)


def test_gough_stewart_leg_lengths_by_hand():
    b, p = _gs_anchors()
    mech = pm.gough_stewart(b, p, lie.trans(0, 0, 300))
    X = _poses([(0, 0, 300, 0, 0, 0), (50, 0, 320, 0, 0, 0), (0, -40, 280, 5, 0, 0),
                (20, 30, 350, -4, 6, 10), (-30, 10, 260, 3, -5, -8)])
    L = np.linalg.norm(np.einsum("pij,kj->pki", X[:, :3, :3], p) + X[:, None, :3, 3]
                       - b[None], axis=-1)
    prop = ParallelPropagator(mech, [], X)
    assert prop.solver == "distance"
    np.testing.assert_allclose(prop.q_act, L, rtol=0, atol=1e-9)
    lc = _length_scale(mech)
    for i, limb in enumerate(mech.limbs):
        q0 = np.broadcast_to(limb.home_q, (len(X), limb.chain.n_joints)).copy()
        q, res = limb_ik(limb, X, q0, list(range(limb.chain.n_joints)), False, lc)
        assert res.max() < 1e-9
        np.testing.assert_allclose(q[:, list(limb.actuated)[0]], L[:, i], rtol=0, atol=1e-9)
    _check_limbs_close(mech, prop)
    _check_zero_errors(prop)


def test_rupu_swing_and_extension_by_hand():
    R, r, ls, h = 150.0, 50.0, 50.0, 120.0
    mech = pm.rupu(R, r, ls, h)
    X = _poses([(0, 0, 120, 0, 0, 0), (10, 0, 125, 0, 0, 0), (0, -8, 115, 2, 0, 0),
                (5, 6, 130, -2, 3, 4), (-6, 3, 110, 1, -2, -3)])
    prop = ParallelPropagator(mech, [], X)
    assert prop.solver == "generic"
    assert mech.actuators == ["c1.swing", "c1.extend", "c2.swing", "c2.extend",
                              "c3.swing", "c3.extend"]
    ez = np.array([0.0, 0.0, 1.0])
    lc = _length_scale(mech)
    for i, limb in enumerate(mech.limbs):
        a = np.radians(120 * i)
        u = np.array([np.cos(a), np.sin(a), 0.0])
        O = R * u
        P = X[:, :3, :3] @ (r * u) + X[:, :3, 3]
        hp = P - O
        hp[:, 2] = 0.0
        swing = np.arctan2(np.cross(-u, hp) @ ez, hp @ -u)
        B = O + ls * hp / np.linalg.norm(hp, axis=1, keepdims=True)
        ext = np.linalg.norm(P - B, axis=1)
        np.testing.assert_allclose(prop.q_act[:, 2 * i], swing, rtol=0, atol=1e-9)
        np.testing.assert_allclose(prop.q_act[:, 2 * i + 1], ext, rtol=0, atol=1e-9)
        q0 = np.broadcast_to(limb.home_q, (len(X), limb.chain.n_joints)).copy()
        q, res = limb_ik(limb, X, q0, list(range(limb.chain.n_joints)), False, lc)
        assert res.max() < 1e-9
        ks = sorted(limb.actuated)
        np.testing.assert_allclose(q[:, ks[0]], swing, rtol=0, atol=1e-9)
        np.testing.assert_allclose(q[:, ks[1]], ext, rtol=0, atol=1e-9)
    _check_limbs_close(mech, prop)
    _check_zero_errors(prop)


def test_spherical2_knob_points_and_commands_by_hand(tmp_path):
    """Knob tip points -> platform rotations: the tool point lies along the commanded
    direction at the knob length; q2 = atan2(n_x, n_z) (chain 2: Ry(q2) Rx(th)) and
    q1 = atan2(-n_y, n_z) (chain 1: Rx(q1) Ry Rz)."""
    prop = _plan(tmp_path, CONFIGS["spherical2"]).propagator
    pts = np.array([[0, 0, 100], [30, 20, 90], [-20, 40, 80]], float)
    n = pts / np.linalg.norm(pts, axis=1, keepdims=True)
    np.testing.assert_allclose(prop.nominal[:, :3, 3], 100 * n, rtol=0, atol=1e-12)
    np.testing.assert_allclose(prop.q_act[:, 1], np.arctan2(n[:, 0], n[:, 2]), atol=1e-9)
    np.testing.assert_allclose(prop.q_act[:, 0], np.arctan2(-n[:, 1], n[:, 2]), atol=1e-9)
    _check_limbs_close(prop.mech, prop)
    _check_zero_errors(prop)


def test_delta_tool_offset_carries_the_platform_error(tmp_path):
    """With a tool offset t: same rotation errors, position errors dp + (E - I) R t, in
    the distance kernel, the generic Newton and the Jacobian."""
    text = CONFIGS["delta"].replace("a2: 40}", "a2: 40, tool: {xyz: [30, 0, -100]}}")
    plan = _plan(tmp_path, text)
    prop = plan.propagator
    _x, d = _sample_delta(plan, 50)
    e = prop.exact(d)
    g, c = prop.exact_generic(d)
    assert c.all()
    np.testing.assert_allclose(e, g, rtol=0, atol=1e-9)
    bare = ParallelPropagator(pm.delta(**GEOM), plan.sources, prop.X)
    e0 = bare.exact(d)
    Rt = prop.X[:, :3, :3] @ np.array([30.0, 0.0, -100.0])
    np.testing.assert_allclose(prop.nominal[:, :3, 3], prop.X[:, :3, 3] + Rt, atol=1e-12)
    np.testing.assert_allclose(e[..., 4:], e0[..., 4:], rtol=0, atol=1e-15)
    w = e0[..., 4:7]
    E = lie.exp_so3(w.reshape(-1, 3)).reshape(w.shape[:-1] + (3, 3)) - np.eye(3)
    np.testing.assert_allclose(e[..., :3], e0[..., :3] + np.einsum("spij,pj->spi", E, Rt),
                               rtol=0, atol=1e-12)
    J0 = bare.jacobian
    np.testing.assert_allclose(prop.jacobian[:, 3:], J0[:, 3:], rtol=0, atol=1e-15)
    np.testing.assert_allclose(prop.jacobian[:, :3],
                               J0[:, :3] + np.cross(J0[:, 3:], Rt[:, :, None], axis=1),
                               rtol=0, atol=1e-9)


# -- 2. distance kernel vs the generic full-chain Newton ----------------------------------------
@pytest.mark.parametrize("kind", ["delta", "gough-stewart"])
def test_distance_kernel_matches_generic_newton(kind, tmp_path):
    plan = _plan(tmp_path, CONFIGS[kind])
    prop = plan.propagator
    assert prop.solver == "distance"
    _x, d = _sample_delta(plan, 150)
    conv = np.empty((150, prop.n_poses), bool)
    e = prop.exact(d, converged=conv)
    g, c = prop.exact_generic(d)
    assert conv.all() and c.all()
    assert np.abs(e).max() > 1e-3                       # errors that are not trivially zero
    np.testing.assert_allclose(e, g, rtol=0, atol=1e-9)
    # larger errors (x 20), still agreeing
    e = prop.exact(20 * d)
    g, c = prop.exact_generic(20 * d)
    assert c.all()
    np.testing.assert_allclose(e, g, rtol=0, atol=1e-9)


# -- 3. first order --------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", list(CONFIGS))
def test_jacobian_is_the_derivative_of_exact(kind, tmp_path):
    prop = _plan(tmp_path, CONFIGS[kind]).propagator
    m, h = prop.m, 1e-6
    e = prop.exact(np.vstack([h * np.eye(m), -h * np.eye(m)]))
    fd = np.transpose(((e[:m] - e[m:]) / (2 * h))[..., POS], (1, 2, 0))   # (P, 6, m)
    J = prop.jacobian
    assert J.shape == (prop.n_poses, 6, m)
    for rows in (slice(0, 3), slice(3, 6)):              # mm rows, rad rows
        scale = np.abs(J[:, rows]).max()
        assert scale > 0
        assert np.abs(fd[:, rows] - J[:, rows]).max() <= 1e-6 * scale


@pytest.mark.parametrize("kind", list(CONFIGS))
def test_exact_minus_linear_shrinks_quadratically(kind, tmp_path):
    plan = _plan(tmp_path, CONFIGS[kind])
    prop = plan.propagator
    _x, d0 = _sample_delta(plan, 16)
    diffs = []
    for s in (1.0, 0.1, 0.01):
        e, lin = prop.exact(s * d0), prop.linear(s * d0)
        assert np.isfinite(e).all()
        diffs.append(np.abs(e - lin)[..., POS].max())
    assert diffs[0] > 1e-8
    for a, b in zip(diffs, diffs[1:]):
        assert 50 < a / b < 200, diffs


# -- 4. hand-computed Delta cases ---------------------------------------------------------------------
def _rod_vector(prop, pose):
    """Nominal rod vector (platform ball - elbow ball) of c1.rod1 (SPEC.md geometry)."""
    th, z = prop.q_act[pose, 0], prop.X[pose, 2, 3]
    u, t, ez = np.eye(3)
    elbow = GEOM["R"] * u + GEOM["La"] * (np.cos(th) * u + np.sin(th) * ez) + GEOM["a1"] * t
    ball = np.array([0.0, 0.0, z]) + GEOM["r"] * u + GEOM["a2"] * t
    w = ball - elbow
    assert abs(np.linalg.norm(w) - GEOM["Lb"]) < 1e-9
    return w


SYM = "trajectory: {kind: cartesian-path, points: [[0, 0, 700], [0, 0, 850], [0, 0, 1000]]}\n"
FIX = "{distribution: fixed, value: 0.1}"


@pytest.mark.parametrize("case", ["Lb", "R", "R+r"])
def test_delta_hand_cases_at_symmetric_poses(case, tmp_path):
    entries = {"Lb": f"  - {{source: structural, rods: all, params: {{Lb: {FIX}}}}}\n",
               "R": f"  - {{source: structural, chains: all, params: {{R: {FIX}}}}}\n",
               "R+r": f"  - {{source: structural, chains: all, params: {{R: {FIX}, r: {FIX}}}}}\n"}
    plan = _plan(tmp_path, DELTA + "tolerances:\n" + entries[case] + SYM)
    prop = plan.propagator
    _x, vals = _block(plan, 0, 0, 4)                     # through sampling: fixed values
    d = 0.1
    lin = prop.linear(_sample_delta(plan, 4)[1])
    for pose in range(prop.n_poses):
        w = _rod_vector(prop, pose)
        if case == "Lb":            # |w + dz z| = Lb + d, arms held
            dz = np.sqrt((GEOM["Lb"] + d) ** 2 - w[0] ** 2 - w[1] ** 2) - w[2]
            dz_lin = d / (w[2] / GEOM["Lb"])
        elif case == "R":           # elbow out by d along u: |w - d u + dz z| = Lb
            dz = np.sqrt(GEOM["Lb"] ** 2 - (w[0] - d) ** 2 - w[1] ** 2) - w[2]
            dz_lin = d * w[0] / w[2]
        else:
            dz = dz_lin = 0.0
        expect = np.array([0, 0, dz, abs(dz), 0, 0, 0, 0])
        np.testing.assert_allclose(vals[:, pose], np.broadcast_to(expect, (4, 8)),
                                   rtol=0, atol=1e-9 if case != "R+r" else 1e-12)
        assert np.abs(vals[:, pose, 4:]).max() < 1e-12
        np.testing.assert_allclose(lin[:, pose, 2], dz_lin, rtol=1e-9, atol=1e-12)
        if case != "R+r":
            assert abs(dz) > 0.05


# -- 5. tilt -------------------------------------------------------------------------------------------
def test_unequal_rods_tilt_the_platform(tmp_path):
    plan = _plan(tmp_path, DELTA + ALL_DELTA + "trajectory: {kind: cartesian-path, points: "
                 "[[0, 0, 800], [150, -100, 800], [-300, 250, 900]]}\n")
    prop = plan.propagator
    pairs = {f"structural__c{i}__rod{k}__Lb": 0.1 * i for i in (1, 2, 3) for k in (1, 2)}
    D = _rows(prop, {"structural__c1__rod1__Lb": 0.1}, {"structural__c3__rod2__Lb": -0.2},
              {"structural__c1__rod1__Lb": 0.1, "structural__c1__rod2__Lb": 0.1}, pairs)
    conv = np.empty((4, prop.n_poses), bool)
    e = prop.exact(D, converged=conv)
    assert conv.all()
    assert (e[:2, :, 7] > 1e-4).all()                      # one rod longer: tilt
    assert np.abs(e[2:, :, 4:]).max() < 1e-12               # equal pairs: pure translation
    assert (e[2:, :, 3] > 0.05).all()


# -- 6. convergence flags -------------------------------------------------------------------------------
def test_impossible_rods_give_nan_and_converged_false(tmp_path):
    prop = _plan(tmp_path, CONFIGS["delta"]).propagator
    short = {f"structural__c{i}__rod{k}__Lb": -500.0 for i in (1, 2, 3) for k in (1, 2)}
    D = _rows(prop, {}, short, {"structural__c1__R": 0.05}, {"structural__c1__rod1__Lb": -900.0},
              {"actuation__c2__q": 1e-3})
    conv = np.empty((5, prop.n_poses), bool)
    e = prop.exact(D, converged=conv)
    bad = np.array([False, True, False, True, False])
    assert (conv == ~bad[:, None]).all()
    assert np.isnan(e[bad]).all() and np.isfinite(e[~bad]).all()
    g, c = prop.exact_generic(D)
    assert (c == ~bad[:, None]).all() and np.isnan(g[bad]).all()


CONV = DELTA + """tolerances:
  - {source: structural, chains: all, params: {R: "±0.1 mm", La: "±0.1 mm"}}
  - {source: structural, rods: [c1.rod1], params: {Lb: {distribution: uniform, tol: "±90 mm"}}}
  - {source: actuation, chains: all, value: "±0.1 deg"}
trajectory: {kind: cartesian-path, points: [[-300, 0, 800], [300, 0, 800]], steps: 3}
sampling: {samples: 400, seed: 1}
output: {cloud: {samples: all}}
"""


def test_cli_reports_non_converged_samples(tmp_path):
    cfg = tmp_path / "conv.yaml"
    cfg.write_text("name: conv\n" + CONV)
    out = tmp_path / "out"
    r = invoke("run", cfg, "--out", out, "--workers", 2)
    assert r.exit_code == 0, r.output
    rec = json.loads((out / "run.json").read_text())
    cloud = pd.read_parquet(out / "cloud.parquet")
    summary = pd.read_parquet(out / "summary.parquet")
    assert cloud["converged"].dtype == bool
    n_bad = int((~cloud["converged"]).sum())
    assert 0.1 * len(cloud) < n_bad < 0.95 * len(cloud)     # includes left-the-assembly-mode
    assert rec["convergence"]["not_converged"] == n_bad
    assert rec["invalid_sample_poses"] == n_bad
    assert int(summary["not_converged"].sum()) == n_bad
    np.testing.assert_array_equal(summary["count"] + summary["not_converged"], 400)
    assert cloud.loc[~cloud["converged"], "dpos_mm"].isna().all()
    assert cloud.loc[cloud["converged"], "dpos_mm"].notna().all()
    ok = cloud[cloud["converged"]].groupby("pose")
    for c in ("dpos_mm", "dx_mm", "drot_rad"):
        for st_ in ("mean", "max", "min", "p50"):
            assert np.isfinite(summary[f"{c}_{st_}"]).all()
        np.testing.assert_allclose(summary[f"{c}_max"], ok[c].max(), rtol=0)
        np.testing.assert_allclose(summary[f"{c}_min"], ok[c].min(), rtol=0)
        np.testing.assert_allclose(summary[f"{c}_mean"], ok[c].mean(), rtol=1e-10, atol=1e-15)
    np.testing.assert_array_equal(summary["count"], ok.size())


# -- 7. unreachable and singular poses ----------------------------------------------------------------
def _bad_run(tmp_path, text):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("name: bad\n" + text)
    out = tmp_path / "out"
    r = invoke("run", cfg, "--out", out, "--samples", 50)
    assert r.exit_code == 2, r.output
    assert "Traceback" not in r.output
    assert not out.exists() or not any(out.iterdir())
    return " ".join(r.output.split())


ACT = "tolerances:\n  - {source: actuation, chains: all, value: '±0.1 deg'}\n"


def test_unreachable_delta_pose_exits_2(tmp_path):
    msg = _bad_run(tmp_path, DELTA + ACT + "trajectory: {kind: cartesian-path, points: "
                   "[[0, 0, 800], [0, 0, 2000]]}\n")
    assert "bad.yaml" in msg and "trajectory" in msg and "pose 1" in msg
    assert "unreachable" in msg


def test_rotated_delta_platform_is_unreachable(tmp_path):
    msg = _bad_run(tmp_path, DELTA + ACT + "trajectory: {kind: cartesian-grid, x: 0, y: 0, "
                   "z: 800, rpy: [0, 0, 10]}\n")
    assert "bad.yaml" in msg and "trajectory" in msg and "pose 0" in msg
    assert "unreachable" in msg and "share actuator" in msg


def test_singular_gough_stewart_pose_exits_2(tmp_path):
    # platform in the base plane: six coplanar horizontal legs span only 3 wrenches
    msg = _bad_run(tmp_path, GS + "tolerances:\n  - {source: actuation, legs: all, "
                   "value: '±0.1 mm'}\ntrajectory: {kind: cartesian-path, points: "
                   "[[0, 0, 300], [0, 0, 0]]}\n")
    assert "bad.yaml" in msg and "trajectory" in msg and "pose 1" in msg
    assert "singular" in msg


def test_rupu_inverse_kinematics_singularity_is_reported():
    # seed 002's singular case 2: the platform anchor right above the swing axis, so the
    # swing actuator does nothing there (its limb's joints lose rank)
    from screwerr.model.mechanisms import limbs as pm
    from screwerr.propagation.closure import ParallelPropagator, PoseError

    mech = pm.rupu(150, 50, 50, 120)
    ok = ParallelPropagator(mech, [], lie.trans(0.0, 0.0, 120.0)[None])
    assert ok.q_act.shape == (1, 6)
    with pytest.raises(PoseError, match="singular for limb c1"):
        ParallelPropagator(mech, [], lie.trans(100.0, 0.0, 120.0)[None])


def test_pin_clearance_on_a_spherical_mechanism_is_refused(tmp_path):
    # the rotation-only closure cannot see it: refused, not silently zero
    path = tmp_path / "g.yaml"
    path.write_text(CONFIGS["spherical2"].replace(
        "trajectory:", "  - {source: clearance, joints: all, fit: '10 H7/g6'}\ntrajectory:"))
    with pytest.raises(ConfigError, match="tolerances.2.source.*rotation-only closure"):
        load_config(path)


def test_far_solutions_count_as_not_converged():
    # a huge actuation error: Newton may converge to another assembly mode far away;
    # the kernel and the generic solver both refuse such poses
    from screwerr.model.mechanisms import limbs as pm
    from screwerr.propagation.closure import ParallelPropagator
    from screwerr.model.sources.limbs import ParallelScrew

    mech = pm.delta(200, 50, 400, 950, 40, 40)

    class Act:
        screws = [ParallelScrew(mech.actuation["c1"], "c1", "a", 0)]

    prop = ParallelPropagator(mech, [Act()], lie.trans(0.0, 0.0, 800.0)[None])
    d = np.array([[0.0], [3.0], [1e-3]])
    v, conv = prop.exact(d), np.empty((3, 1), bool)
    prop.exact(d, converged=conv)
    g, cg = prop.exact_generic(d)
    assert conv[:, 0].tolist() == [True, False, True] and cg[:, 0].tolist() == [True, False, True]
    assert np.isnan(v[1]).all() and np.isfinite(v[[0, 2]]).all()


# -- 8. ball clearance sampling -----------------------------------------------------------------------
@pytest.mark.parametrize("contact", [True, False])
def test_ball_clearance_directions_uniform_on_the_sphere(contact, tmp_path):
    c = 0.1
    plan = _plan(tmp_path, DELTA + "tolerances:\n  - {source: ball-clearance, balls: "
                 f"[c1.rod1.elbow, c2.rod2.platform], value: {c}, contact: "
                 f"{str(contact).lower()}}}\ntrajectory: {{kind: cartesian-path, points: "
                 "[[0, 0, 800]]}\nsampling: {seed: 3}\n", samples=20000)
    src = plan.sources[0]
    assert isinstance(src, BallClearanceSource) and src.contact is contact
    x, _ = _sample_delta(plan, 20000)
    v = src.screw_coords(x).reshape(len(x), 2, 3)
    n = np.linalg.norm(v, axis=2)
    if contact:
        np.testing.assert_allclose(n, c, rtol=1e-12)
    else:
        assert (n <= c * (1 + 1e-12)).all()
        assert sps.kstest((n[:, 0] / c) ** 3, "uniform").pvalue > 1e-3   # uniform in volume
    unit = v / n[..., None]
    assert np.abs(unit.mean(axis=0)).max() < 0.02
    np.testing.assert_allclose((unit ** 2).mean(axis=0), 1 / 3, atol=0.012)
    for b in range(2):      # Archimedes: each component uniform on [-1, 1]
        for k in range(3):
            assert sps.kstest(unit[:, b, k], "uniform", args=(-1, 2)).pvalue > 1e-3
    mean, var = src.screw_moments()
    np.testing.assert_allclose(var, (c ** 2 / 3 if contact else 3 * c ** 2 / 5 / 3))


# -- 9. config errors ------------------------------------------------------------------------------------
TRAJ = "trajectory: {kind: cartesian-path, points: [[0, 0, 800]]}\n"
SERIAL = (Path(__file__).resolve().parents[1] / "configs" / "seed000-arm.yaml").read_text()


@pytest.mark.parametrize("text, where, words", [
    (GS + "tolerances:\n  - {source: structural, rods: all, params: {Lb: '±0.1 mm'}}\n" + TRAJ,
     "tolerances.0.rods", ["rods", "legs"]),
    (DELTA + "tolerances:\n  - {source: structural, chains: [cc1], params: {R: '±0.1 mm'}}\n"
     + TRAJ, "tolerances.0.chains.0", ["cc1", "did you mean 'c1'"]),
    (DELTA + "tolerances:\n  - {source: structural, chains: all, params: {Lb: '±0.1 mm'}}\n"
     + TRAJ, "tolerances.0.params.Lb", ["Lb", "La"]),
    (DELTA + "tolerances:\n  - {source: dh, joints: all, params: {a: '±0.1 mm'}}\n" + TRAJ,
     "tolerances.0.source", ["dh", "structural"]),
    (DELTA + ACT + "trajectory: {kind: joint-waypoints, points: [[0, 0, 0], [1, 1, 1]]}\n",
     "trajectory.kind", ["joint-waypoints", "platform"]),
    (DELTA + "tolerances:\n  - {source: ball-clearance, balls: [c1.rod1.elbo], value: 0.1}\n"
     + TRAJ, "tolerances.0.balls.0", ["c1.rod1.elbo", "did you mean 'c1.rod1.elbow'"]),
    (SERIAL.replace("name: seed000-arm\n", "").replace(
        "  - {name: encoders", "  - {source: ball-clearance, value: 0.1}\n  - {name: encoders"),
     "tolerances.3.source", ["ball-clearance", "parallel"]),
], ids=["rods-on-gs", "chain-name", "Lb-on-chains", "dh-on-delta", "joint-trajectory",
        "ball-name", "ball-on-serial"])
def test_config_errors(text, where, words, tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("name: bad\n" + text)
    with pytest.raises(ConfigError) as exc:
        prepare(load_config(path, []), samples=10, out=tmp_path / "out")
    err = exc.value
    assert err.path == where and err.file == str(path)
    for w in words:
        assert w in err.message, err.message
    r = invoke("run", path, "--out", tmp_path / "out", "--samples", 10)
    assert r.exit_code == 2 and "bad.yaml" in r.output and "Traceback" not in r.output
    assert not (tmp_path / "out").exists()


# -- 10. reproducibility ---------------------------------------------------------------------------------
def test_delta_numbers_do_not_depend_on_workers_or_batch(tmp_path):
    path = tmp_path / "delta.yaml"
    path.write_text(DELTA_YAML)
    frames = []
    for i, (workers, over) in enumerate([(1, []), (2, []), (2, ["sampling.batch=2048"]),
                                         (1, ["sampling.batch=3072"])]):
        plan = prepare(load_config(path, over), samples=3000, out=tmp_path / f"o{i}")
        rec = run(plan, workers=workers)
        assert rec["samples"] == 3000 and rec["convergence"]["not_converged"] == 0
        frames.append(pd.read_parquet(tmp_path / f"o{i}" / "summary.parquet"))
    assert len(frames[0]) == 25
    for f in frames[1:]:
        pd.testing.assert_frame_equal(frames[0], f, check_exact=True)


# -- generic limbs (kind: parallel) --------------------------------------------------------------------
def _generic_gs_config(with_home: bool) -> dict:
    b, p = _gs_anchors()
    limbs = []
    for i in range(6):
        pw = p[i] + [0.0, 0.0, 300.0]
        d = pw - b[i]
        L = float(np.linalg.norm(d))
        d /= L
        a1 = np.cross(d, [0.0, 0.0, 1.0])
        a1 /= np.linalg.norm(a1)
        leg = {"name": "leg", "type": "P", "point": b[i].tolist(), "axis": d.tolist(),
               "actuator": f"l{i + 1}"}
        if with_home:
            leg["home"] = L
        limbs.append({"name": f"l{i + 1}", "joints": [
            {"name": "u", "type": "U", "point": b[i].tolist(),
             "axes": [a1.tolist(), np.cross(d, a1).tolist()]},
            leg, {"name": "s", "type": "S", "point": pw.tolist(), "spin": d.tolist()}]})
    return {"name": "generic-gs",
            "mechanism": {"kind": "parallel", "limbs": limbs, "home": {"xyz": [0, 0, 300]}},
            "tolerances": [{"source": "actuation", "actuators": "all", "value": "±0.05 mm"}],
            "trajectory": {"kind": "cartesian-path", "points": [[0, 0, 300], [20, 10, 320]],
                           "orientations": [[0, 0, 0], [3, -2, 5]]}}


def test_generic_limbs_match_the_gough_stewart_front_end(tmp_path):
    """The same platform as U-P-S limbs of kind: parallel and as the gough-stewart front
    end: the same leg-length errors give the same platform errors."""
    from screwerr.model.sources.limbs import ParallelScrew

    gen = _plan(tmp_path, yaml.safe_dump(_generic_gs_config(False), sort_keys=False),
                "g.yaml").propagator
    assert gen.solver == "distance"
    b, p = _gs_anchors()
    mech = pm.gough_stewart(b, p, lie.trans(0, 0, 300))

    class Actuation:
        screws = [ParallelScrew(mech.actuation[a], a, f"actuation.{a}.q", 0)
                  for a in mech.actuators]

    front = ParallelPropagator(mech, [Actuation()], gen.X)
    D = np.random.default_rng(3).uniform(-0.05, 0.05, size=(20, 6))
    np.testing.assert_allclose(gen.exact(D), front.exact(D), rtol=0, atol=1e-9)
    np.testing.assert_allclose(gen.jacobian, front.jacobian, rtol=1e-9, atol=1e-12)


def test_generic_prismatic_home_is_the_joint_value_at_home(tmp_path):
    gen = _plan(tmp_path, yaml.safe_dump(_generic_gs_config(True), sort_keys=False),
                "g.yaml").propagator
    b, p = _gs_anchors()
    L = np.linalg.norm(np.einsum("pij,kj->pki", gen.X[:, :3, :3], p) + gen.X[:, None, :3, 3]
                       - b[None], axis=-1)
    np.testing.assert_allclose(gen.q_act, L, rtol=0, atol=1e-9)


def test_a_limb_with_two_actuators_is_not_a_distance_limb():
    # an actuated arm and an actuated leg around one distance: one equation cannot fix
    # both commands, so the limb goes to the full-closure solver
    from screwerr.model.mechanisms.limbs import LimbBuilder

    def limb(leg_actuated: bool):
        b = LimbBuilder("l")
        b.goto(pm.frame_z([0.0, 1.0, 0.0], [100.0, 0.0, 0.0]))
        b.revolute("arm", 0.0, actuator="a")
        b.goto(b.current @ lie.trans_x(50.0))
        b.spherical("s1")
        b.goto(pm.frame_z([0.0, 0.0, 1.0], b.current[:3, 3]))
        b.prismatic("leg", 300.0, actuator="b" if leg_actuated else None)
        b.spherical("s2")
        return b.build(lie.trans(150.0, 0.0, 300.0))

    assert limb(True).distance_form() is None
    assert limb(False).distance_form() is None        # a passive P is no rigid rod
    b = LimbBuilder("l")
    b.goto(pm.frame_z([0.0, 1.0, 0.0], [100.0, 0.0, 0.0]))
    b.revolute("arm", 0.0, actuator="a")
    b.spherical("s1")
    b.goto(b.current @ lie.trans_z(300.0))
    b.spherical("s2")
    assert b.build(lie.trans(100.0, 0.0, 300.0)).distance_form()["R"] == 0


def test_screw_map_is_the_concatenated_screw_coordinates_with_ball_clearance(tmp_path):
    plan = _plan(tmp_path, CONFIGS["delta"])          # ball and pin clearance, structural
    x, ref = _sample_delta(plan, 300)
    assert any(type(s).__name__ == "BallClearanceSource" for s in plan.sources)
    assert plan.screw_map(x).tobytes() == ref.tobytes()
