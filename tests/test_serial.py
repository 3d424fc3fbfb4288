"""Serial chains: D–H vs modified D–H vs POE vs local POE, exact vs first order."""

from __future__ import annotations

from types import SimpleNamespace as NS

import numpy as np
import pytest

from screwerr.maths import lie
from screwerr.sampling.distributions import Dist
from screwerr.model.mechanisms import serial
from screwerr.propagation.serial import SerialPropagator, error_columns
from screwerr.model.sources import build_sources

from arms import (PUMA, TOOL_Z, dh_forward, dh_joints, expm_twist, local_frames_from_dh,
                  mdh_forward, poe_forward, poe_from_dh, rz, tr)

RNG = np.random.default_rng(20261213)
Q = RNG.uniform(-np.pi, np.pi, size=(7, 6))
TOOL = tr(z=TOOL_Z)


def place(xyz=(0, 0, 0), rpy=(0, 0, 0)):
    return NS(xyz=xyz, rpy=rpy)


def puma_dh():
    return serial.from_dh(dh_joints(), tool=place((0, 0, TOOL_Z)))


def puma_poe():
    axes, points, M = poe_from_dh(PUMA, TOOL)
    return serial.from_poe(axes, points, ["R"] * 6, [f"j{i + 1}" for i in range(6)], M)


def puma_local():
    frames, last = local_frames_from_dh(PUMA)
    # the last D–H transform and the tool go into the tool placement
    T = last @ TOOL
    rpy = _rpy(T[:3, :3])
    return serial.from_local_poe(frames, np.tile([0, 0, 1.0], (6, 1)), np.zeros((6, 3)),
                                 ["R"] * 6, [f"j{i + 1}" for i in range(6)],
                                 tool=place(tuple(T[:3, 3]), tuple(rpy)))


def _rpy(R):
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_euler("xyz")


CHAINS = {"dh": puma_dh, "poe": puma_poe, "local-poe": puma_local}


@pytest.mark.parametrize("kind", list(CHAINS))
def test_forward_matches_independent_formula(kind):
    chain = CHAINS[kind]()
    T = chain.forward(Q)
    ref = np.stack([dh_forward(PUMA, q, TOOL) for q in Q])
    np.testing.assert_allclose(T, ref, atol=1e-10)
    axes, points, M = poe_from_dh(PUMA, TOOL)
    ref_poe = np.stack([poe_forward(axes, points, M, q) for q in Q])
    np.testing.assert_allclose(T, ref_poe, atol=1e-9)


def test_jacobians_agree_across_descriptions():
    J = {k: f().joint_screws(Q) for k, f in CHAINS.items()}
    np.testing.assert_allclose(J["poe"], J["dh"], atol=1e-9)
    np.testing.assert_allclose(J["local-poe"], J["dh"], atol=1e-9)
    # and against finite differences of the forward kinematics (spatial twist)
    chain = puma_dh()
    h = 1e-6
    for k in range(6):
        dq = np.zeros(6)
        dq[k] = h
        Tp, Tm, T0 = chain.forward(Q + dq), chain.forward(Q - dq), chain.forward(Q)
        dT = (Tp - Tm) / (2 * h) @ np.linalg.inv(T0)
        xi = np.concatenate([lie.unskew(dT[:, :3, :3]), dT[:, :3, 3]], axis=-1)
        np.testing.assert_allclose(xi, J["dh"][:, :, k], atol=1e-6)


def test_modified_dh_matches_craig_product():
    table = [(0.0, 0.0, 0.3, 100.0), (np.pi / 2, 50.0, 0.0, 20.0), (0.0, 300.0, -0.2, 0.0),
             (-np.pi / 2, 25.0, 0.1, 280.0)]           # alpha, a, theta, d
    joints = [NS(name=f"j{i}", type="R", alpha=al, a=a, theta=th, d=d, beta=0.0)
              for i, (al, a, th, d) in enumerate(table)]
    chain = serial.from_dh(joints, modified=True, tool=place((10, 0, 5)))
    q = RNG.uniform(-3, 3, size=(5, 4))
    ref = np.stack([mdh_forward(table, qq, tr(10, 0, 5)) for qq in q])
    np.testing.assert_allclose(chain.forward(q), ref, atol=1e-10)


def test_prismatic_and_hayati_beta():
    table = [(0.1, 100.0, 200.0, 0.2), (0.0, 0.0, 150.0, 0.0), (0.3, 20.0, 0.0, 0.0)]
    types = ["R", "R", "P"]
    beta = [0.0, 0.02, 0.0]
    joints = [NS(name=f"j{i}", type=t, theta=th, d=d, a=a, alpha=al, beta=b)
              for i, ((th, d, a, al), t, b) in enumerate(zip(table, types, beta))]
    chain = serial.from_dh(joints)
    q = RNG.uniform(-1, 1, size=(4, 3)) * [1, 1, 100]
    ref = np.stack([dh_forward(table, qq, types=types, beta=beta) for qq in q])
    np.testing.assert_allclose(chain.forward(q), ref, atol=1e-10)


# -- error sources -------------------------------------------------------------------
def entry(source, joints, **kw):
    return NS(source=source, joint_list=joints, name=None, **kw)


def sources_for(chain, entries):
    return build_sources(entries, chain)


def delta_of(sources, x):
    out, i = [], 0
    for s in sources:
        out.append(s.screw_coords(x[:, i:i + len(s.params)]))
        i += len(s.params)
    return np.concatenate(out, axis=1)


def sample(sources, n, seed=0):
    from screwerr.sampling import blocks as sampling

    dists = [p.dist for s in sources for p in s.params]
    u = sampling.uniforms(seed, "random", 0, n, len(dists))
    return sampling.sample_params(dists, u)


ALL = [f"j{i + 1}" for i in range(6)]
DH_TOL = {"theta": Dist.from_band(-1e-3, 1e-3), "d": Dist.from_band(-0.5, 0.5),
          "a": Dist.from_band(-0.5, 0.5), "alpha": Dist.from_band(-1e-3, 1e-3)}


def test_dh_errors_equal_perturbed_parameters():
    chain = puma_dh()
    srcs = sources_for(chain, [entry("dh", ALL, params=DH_TOL)])
    x = sample(srcs, 5)
    prop = SerialPropagator(chain, srcs, Q)
    got = prop.exact(delta_of(srcs, x))
    names = [p.name for p in srcs[0].params]
    for s in range(5):
        table = []
        for k, (th, d, a, al) in enumerate(PUMA):
            g = {p: x[s, names.index(f"dh.j{k + 1}.{p}_{u}")]
                 for p, u in (("theta", "rad"), ("d", "mm"), ("a", "mm"), ("alpha", "rad"))}
            table.append((th + g["theta"], d + g["d"], a + g["a"], al + g["alpha"]))
        T = np.stack([dh_forward(table, q, TOOL) for q in Q])
        ref = error_columns(T, prop.nominal)
        np.testing.assert_allclose(got[s], ref, atol=1e-11, rtol=1e-9)


def test_actuation_equals_joint_offset_in_every_description():
    errs = {}
    for kind, f in CHAINS.items():
        chain = f()
        srcs = sources_for(chain, [entry("actuation", ALL, values={
            j: Dist.from_band(-0.01, 0.01) for j in ALL})])
        x = sample(srcs, 4)
        prop = SerialPropagator(chain, srcs, Q)
        errs[kind] = prop.exact(delta_of(srcs, x))
        T = np.stack([chain.forward(Q + x[s]) for s in range(4)])
        np.testing.assert_allclose(errs[kind], error_columns(T, prop.nominal), atol=1e-11)
    np.testing.assert_allclose(errs["poe"], errs["dh"], atol=1e-9)
    np.testing.assert_allclose(errs["local-poe"], errs["dh"], atol=1e-9)


def test_clearance_is_a_translation_in_the_joint_frame():
    chain = puma_dh()
    hole, pin = Dist.from_band(0.0, 0.025, "truncnormal"), Dist.from_band(-0.025, -0.009,
                                                                         "truncnormal")
    srcs = sources_for(chain, [entry("clearance", ["j2", "j3"], hole_dist=hole,
                                     shaft_dist=pin)])
    x = sample(srcs, 6)
    prop = SerialPropagator(chain, srcs, Q)
    got = prop.exact(delta_of(srcs, x))
    for s in range(6):
        e2 = 0.5 * max(x[s, 0] - x[s, 1], 0)
        e3 = 0.5 * max(x[s, 3] - x[s, 4], 0)
        off = {1: tr(e2 * np.cos(x[s, 2]), e2 * np.sin(x[s, 2])),
               2: tr(e3 * np.cos(x[s, 5]), e3 * np.sin(x[s, 5]))}
        Ts = []
        for q in Q:
            T = np.eye(4)
            for k, (th, d, a, al) in enumerate(PUMA):
                if k in off:
                    T = T @ off[k]
                T = T @ rz(th + q[k]) @ tr(z=d) @ tr(x=a) @ expm_twist([al, 0, 0, 0, 0, 0])
            Ts.append(T @ TOOL)
        np.testing.assert_allclose(got[s], error_columns(np.stack(Ts), prop.nominal),
                                   atol=1e-12)
    # the eccentricity never exceeds c_max / 2
    assert np.all(got[..., 3] <= 2 * (0.025 + 0.025) * 1000)


def test_twist_errors_in_local_and_base_frames():
    tw = {c: Dist.from_band(-1e-3 if c[0] == "w" else -0.1, 1e-3 if c[0] == "w" else 0.1)
          for c in ("wx", "wy", "wz", "vx", "vy", "vz")}
    # local POE: T_k0 exp(dxi) exp(xi q)
    chain = puma_local()
    srcs = sources_for(chain, [entry("twist", ALL, params=tw)])
    x = sample(srcs, 3)
    prop = SerialPropagator(chain, srcs, Q)
    got = prop.exact(delta_of(srcs, x))
    frames, last = local_frames_from_dh(PUMA)
    for s in range(3):
        Ts = []
        for q in Q:
            T = np.eye(4)
            for k in range(6):
                T = T @ frames[k] @ expm_twist(x[s, 6 * k:6 * k + 6]) @ rz(q[k])
            Ts.append(T @ last @ TOOL)
        np.testing.assert_allclose(got[s], error_columns(np.stack(Ts), prop.nominal),
                                   atol=1e-10)
    # POE in the base frame: exp(S1 q1) exp(dxi_2) exp(S2 q2) ... M
    chain = puma_poe()
    srcs = sources_for(chain, [entry("twist", ALL, params=tw)])
    prop = SerialPropagator(chain, srcs, Q)
    got = prop.exact(delta_of(srcs, x))
    axes, points, M = poe_from_dh(PUMA, TOOL)
    for s in range(3):
        Ts = []
        for q in Q:
            T = np.eye(4)
            for k in range(6):
                S = np.concatenate([axes[k], np.cross(points[k], axes[k])])
                T = T @ expm_twist(x[s, 6 * k:6 * k + 6]) @ expm_twist(S * q[k])
            Ts.append(T @ M)
        np.testing.assert_allclose(got[s], error_columns(np.stack(Ts), prop.nominal),
                                   atol=1e-10)


def test_clouds_agree_between_dh_and_local_poe():
    """Same samples, same sources: D–H and local POE give the same error cloud."""
    tw = {"vx": Dist.from_band(-0.1, 0.1), "wz": Dist.from_band(-1e-3, 1e-3)}
    ents = [entry("twist", ALL, params=tw),
            entry("clearance", ["j2", "j5"], hole_dist=Dist.fixed(0.02),
                  shaft_dist=Dist.fixed(0.0)),
            entry("actuation", ALL, values={j: Dist.from_band(-1e-3, 1e-3) for j in ALL})]
    out = {}
    for kind in ("dh", "local-poe"):
        chain = CHAINS[kind]()
        srcs = sources_for(chain, ents)
        x = sample(srcs, 50, seed=4)
        prop = SerialPropagator(chain, srcs, Q)
        out[kind] = (prop.exact(delta_of(srcs, x)), prop.linear(delta_of(srcs, x)))
    np.testing.assert_allclose(out["local-poe"][0], out["dh"][0], atol=1e-10)
    np.testing.assert_allclose(out["local-poe"][1], out["dh"][1], atol=1e-10)


# -- exact vs first order ------------------------------------------------------------------
TW_TOL = {"wx": Dist.from_band(-1e-3, 1e-3), "vy": Dist.from_band(-0.5, 0.5),
          "vz": Dist.from_band(-0.5, 0.5)}


def _mixed(chain):
    structural = (entry("dh", ALL, params=DH_TOL) if chain.convention in ("dh", "mdh")
                  else entry("twist", ALL, params=TW_TOL))
    return sources_for(chain, [
        structural,
        entry("clearance", ["j2", "j3"], hole_dist=Dist.from_band(0, 0.025, "truncnormal"),
              shaft_dist=Dist.from_band(-0.025, -0.009, "truncnormal")),
        entry("actuation", ALL, values={j: Dist.from_band(-1e-3, 1e-3) for j in ALL})])


def test_kernel_matches_numpy_reference():
    chain = puma_dh()
    srcs = _mixed(chain)
    d = delta_of(srcs, sample(srcs, 64))
    prop = SerialPropagator(chain, srcs, Q)
    np.testing.assert_allclose(prop.exact(d), prop.exact_reference(d), atol=1e-12,
                               rtol=1e-9)


def test_first_order_is_the_derivative_of_the_exact_model():
    chain = puma_dh()
    srcs = _mixed(chain)
    d = delta_of(srcs, sample(srcs, 16))
    prop = SerialPropagator(chain, srcs, Q)
    h = 1e-6
    fd = (prop.exact_reference(h * d) - prop.exact_reference(-h * d)) / (2 * h)
    lin = prop.linear(d)
    comp = [0, 1, 2, 4, 5, 6]
    np.testing.assert_allclose(lin[..., comp], fd[..., comp], atol=1e-6, rtol=1e-6)


@pytest.mark.parametrize("kind", list(CHAINS))
def test_difference_shrinks_quadratically(kind):
    chain = CHAINS[kind]()
    srcs = _mixed(chain)
    d = delta_of(srcs, sample(srcs, 200))
    prop = SerialPropagator(chain, srcs, Q)
    diffs = []
    for scale in (1.0, 0.1, 0.01):
        ex, li = prop.exact(scale * d), prop.linear(scale * d)
        diffs.append(np.abs(ex[..., :3] - li[..., :3]).max())
    r1, r2 = diffs[0] / diffs[1], diffs[1] / diffs[2]
    assert 70 < r1 < 130 and 70 < r2 < 130, diffs


def test_micro_radian_rotation_errors_survive():
    """A 1e-9 rad actuation error gives a 1e-9 rad orientation error, not zero."""
    chain = puma_dh()
    srcs = sources_for(chain, [entry("actuation", ["j6"], values={"j6": Dist.fixed(1e-9)})])
    prop = SerialPropagator(chain, srcs, Q)
    d = delta_of(srcs, np.full((1, 1), 1e-9))
    ex = prop.exact(d)
    np.testing.assert_allclose(ex[..., 7], 1e-9, rtol=1e-6)
    np.testing.assert_allclose(prop.linear(d)[..., 7], 1e-9, rtol=1e-12)


def test_compiled_factor_assembly_matches_numpy():
    for kind in CHAINS:
        chain = CHAINS[kind]()
        srcs = _mixed(chain)
        d = delta_of(srcs, sample(srcs, 32)) * 50.0   # large too: closed-form branch
        prop = SerialPropagator(chain, srcs, Q)
        ref = prop.perturbed_factors_reference(d)
        np.testing.assert_allclose(prop.perturbed_factors(d), ref[:, :, :3, :],
                                   atol=1e-12, rtol=1e-12)
        tiny = prop.perturbed_factors(d * 1e-7) - prop.program._factors[None, :, :3, :]
        ref_t = prop.perturbed_factors_reference(d * 1e-7) - prop.program._factors[None]
        np.testing.assert_allclose(tiny, ref_t[:, :, :3, :], atol=1e-15)


def puma_mdh():
    """The Puma 560 in modified D–H: alpha_{i-1}, a_{i-1} move into row i."""
    rows = []
    prev_a, prev_al = 0.0, 0.0
    for th, d, a, al in PUMA:
        rows.append(NS(name=f"j{len(rows) + 1}", type="R", theta=th, d=d, a=prev_a,
                       alpha=prev_al, beta=0.0))
        prev_a, prev_al = a, al
    T = tr(x=prev_a) @ expm_twist([prev_al, 0, 0, 0, 0, 0]) @ TOOL
    return serial.from_dh(rows, modified=True,
                          tool=place(tuple(T[:3, 3]), tuple(_rpy(T[:3, :3]))))


def test_modified_dh_describes_the_same_arm():
    chain = puma_mdh()
    np.testing.assert_allclose(chain.forward(Q), puma_dh().forward(Q), atol=1e-10)
    np.testing.assert_allclose(chain.joint_screws(Q), puma_dh().joint_screws(Q), atol=1e-9)
    # actuation and clearance act on the same joint axes: the same cloud, sample by sample
    # (the Puma's theta offsets are 0, so the clearance directions coincide too)
    ents = [entry("clearance", ["j2", "j3"], hole_dist=Dist.from_band(0, 0.025, "truncnormal"),
                  shaft_dist=Dist.from_band(-0.025, -0.009, "truncnormal")),
            entry("actuation", ALL, values={j: Dist.from_band(-1e-3, 1e-3) for j in ALL})]
    clouds = []
    for ch in (puma_dh(), chain):
        srcs = sources_for(ch, ents)
        d = delta_of(srcs, sample(srcs, 40, seed=9))
        prop = SerialPropagator(ch, srcs, Q)
        clouds.append((prop.exact(d), prop.linear(d)))
    np.testing.assert_allclose(clouds[1][0], clouds[0][0], atol=1e-10)
    np.testing.assert_allclose(clouds[1][1], clouds[0][1], atol=1e-10)


def test_hand_computed_one_link_arm():
    """One revolute joint, link L along x: closed forms of every source."""
    L = 500.0
    chain = serial.from_dh([NS(name="j1", type="R", theta=0.0, d=0.0, a=L, alpha=0.0,
                               beta=0.0)])
    q = np.array([[0.0], [0.7], [2.0]])
    dq = 1e-3
    srcs = sources_for(chain, [entry("actuation", ["j1"], values={"j1": Dist.fixed(dq)})])
    prop = SerialPropagator(chain, srcs, q)
    ex = prop.exact(np.array([[dq]]))[0]
    np.testing.assert_allclose(ex[:, 3], 2 * L * np.sin(dq / 2), rtol=1e-12)   # chord
    np.testing.assert_allclose(ex[:, 7], dq, rtol=1e-12)
    np.testing.assert_allclose(ex[:, 6], dq, rtol=1e-12)                       # about z
    np.testing.assert_allclose(prop.linear(np.array([[dq]]))[0][:, 3], L * dq, rtol=1e-12)
    # a fixed 20 um diametral clearance: the link moves by e = 10 um, in the direction phi
    c = 0.02
    srcs = sources_for(chain, [entry("clearance", ["j1"], hole_dist=Dist.fixed(c),
                                     shaft_dist=Dist.fixed(0.0))])
    prop = SerialPropagator(chain, srcs, q)
    phi = 0.3
    d = srcs[0].screw_coords(np.array([[c, 0.0, phi]]))
    np.testing.assert_allclose(d, [[c / 2 * np.cos(phi), c / 2 * np.sin(phi)]])
    ex = prop.exact(d)[0]
    np.testing.assert_allclose(ex[:, :2], np.tile(d, (3, 1)), atol=1e-15)
    np.testing.assert_allclose(ex[:, 3], c / 2, rtol=1e-12)
    np.testing.assert_allclose(ex[:, 7], 0.0, atol=1e-15)
    # interference (c < 0): no play at all
    d = srcs[0].screw_coords(np.array([[0.0, 0.01, phi]]))
    np.testing.assert_array_equal(d, 0.0)


def test_monte_carlo_spread_matches_the_propagated_covariance():
    """Sampled first-order errors have the covariance J diag(var) J^T (closed form)."""
    chain = puma_dh()
    tol = {"a": Dist.from_band(-0.05, 0.05, "uniform"), "alpha": Dist.normal(0, 1e-4),
           "d": Dist.from_band(-0.05, 0.02, "triangular")}
    srcs = sources_for(chain, [
        entry("dh", ALL, params=tol),
        entry("actuation", ALL, values={j: Dist.from_band(-1e-4, 1e-4, "truncnormal")
                                        for j in ALL})])
    x = sample(srcs, 40000, seed=2)
    d = delta_of(srcs, x)
    prop = SerialPropagator(chain, srcs, Q)
    lin = prop.linear(d)
    var = np.array([p.dist.variance() for s in srcs for p in s.params])
    J = prop.jacobian                                   # (P, 6, m)
    std = np.sqrt(np.einsum("pim,m,pim->pi", J, var, J))
    got = lin[..., [0, 1, 2, 4, 5, 6]].std(axis=0)
    np.testing.assert_allclose(got, std, rtol=0.03, atol=1e-12)


def test_screws_that_act_alike_are_merged_without_changing_the_first_order_model():
    """Encoder and D–H theta errors turn the same axis: their Jacobian rows are merged,
    and the first-order product through the merged factors equals the direct one to
    rounding (a few eps of the sum of the magnitudes of its terms)."""
    chain = puma_dh()
    srcs = _mixed(chain)
    prop = SerialPropagator(chain, srcs, Q)
    J = prop.jacobian_matrix                               # (m, P * 6)
    A, B = prop.jacobian_factors
    m = prop.m
    assert B.shape[0] <= m - 6                             # at least the six encoders
    assert (np.count_nonzero(A, axis=1) == 1).all()        # each screw one merged row
    np.testing.assert_allclose(A @ B, J, rtol=0, atol=16 * np.finfo(float).eps
                               * np.abs(J).max())
    d = delta_of(srcs, sample(srcs, 300))
    lin = prop.linear(d)
    G = (d @ J).reshape(len(d), len(Q), 6)
    scale = (np.abs(d) @ np.abs(J)).reshape(G.shape)
    err = np.abs(lin[..., [0, 1, 2, 4, 5, 6]] - G)
    assert (err <= 8 * np.finfo(float).eps * scale).all()
    # a row 1e-9 (relative) off a multiple of another is a screw of its own
    from screwerr.propagation.serial import _merged

    off = J[0] * 3.0
    off[0] += 1e-9 * np.linalg.norm(J[0])
    A2, B2 = _merged(np.vstack([J, off, 3.0 * J[0]]))
    assert B2.shape[0] == B.shape[0] + 1
    assert A2[-1].nonzero()[0].tolist() == [0] and A2[-1, 0] == pytest.approx(3.0)


def test_screw_map_is_the_concatenated_screw_coordinates():
    """The engine's one-pass map (identity sources gathered, the others into their own
    columns) equals each source's ``screw_coords`` side by side."""
    from screwerr.model.sources import ScrewMap

    chain = puma_dh()
    srcs = _mixed(chain)
    x = sample(srcs, 50)
    ref = delta_of(srcs, x)
    got = ScrewMap(srcs)(x)
    assert got.tobytes() == ref.tobytes()
    out = np.full((50, ref.shape[1] + 3), np.nan)[:, 1:-2]   # a strided destination
    ScrewMap(srcs)(x, out)
    assert np.array_equal(out, ref)
