"""Loads and inverse dynamics (screwerr.propagation.loads).

The references are independent of the library's finite differences and partial screws:
kinetic energy from central differences of the body poses (h = 1e-5 s) and its rate by
central differences (H = 1e-4 s), actuator rates from the nominal inverse kinematics,
Jacobians from finite differences of the forward / inverse kinematics.
"""

from __future__ import annotations

from types import SimpleNamespace as NS

import numpy as np
import pytest

from screwerr.maths import lie
from screwerr.model.mechanisms import limbs as pm
from screwerr.model.mechanisms import serial
from screwerr.propagation import loads
from screwerr.propagation.closure import ParallelPropagator, _length_scale, nominal_ik

from arms import PUMA, TOOL_Z, dh_joints

G = loads.GRAVITY_MM_S2
U = loads.KG_MM_S2_TO_N
H_V, H_E = 1e-5, 1e-4          # reference: velocity step, energy-rate step (s)


def _spd(rng, scale):
    A = rng.normal(size=(3, 3))
    return scale * (A @ A.T + 3 * np.eye(3))


def _central(f, t, h):
    return (f(t + h) - f(t - h)) / (2 * h)


def _rot_rate(Rp, Rm, h):
    """Angular velocity (base axes) from R(t + h), R(t - h)."""
    return lie.log_so3(Rp @ np.swapaxes(Rm, -1, -2)) / (2 * h)


def _rigid_ke(T_of_t, t, mass, cog, inertia):
    """1/2 m v_c^2 + 1/2 w^T I w (kg mm^2 / s^2) of a body with poses T_of_t(t)."""
    Tp, Tm = T_of_t(t + H_V), T_of_t(t - H_V)
    c = np.asarray(cog, float)
    vc = ((Tp[:, :3, :3] @ c + Tp[:, :3, 3]) - (Tm[:, :3, :3] @ c + Tm[:, :3, 3])) / (2 * H_V)
    w = _rot_rate(Tp[:, :3, :3], Tm[:, :3, :3], H_V)
    R = T_of_t(t)[:, :3, :3]
    Ib = R @ inertia @ np.swapaxes(R, -1, -2)
    return 0.5 * mass * np.sum(vc ** 2, 1) + 0.5 * np.einsum("pi,pij,pj->p", w, Ib, w), vc


def _balance_error(tau_qdot, dKE, p_grav, p_ext):
    """max |sum tau qdot - (dKE/dt - gravity power - external power)| / max |terms|."""
    rhs = U * dKE - p_grav - p_ext
    scale = max(np.abs(tau_qdot).max(), np.abs(U * dKE).max(), np.abs(p_grav).max())
    return np.abs(tau_qdot - rhs).max() / scale


def _times(P, warp=0.15):
    """A smooth non-uniform grid on [0, 1] s."""
    s = np.linspace(0.0, 1.0, P)
    return s + warp * np.sin(np.pi * s) ** 2 * (s - 0.5)


# -- finite differences -------------------------------------------------------------------------
def test_differences_second_order_non_uniform_and_short_trajectories():
    f = lambda t: np.stack([np.sin(3 * t), np.exp(t)], 1)
    errs = []
    for P in (41, 81):
        t = _times(P, 0.4)
        d1, d2 = loads.derivatives(f(t), t)
        e1 = np.abs(d1 - np.stack([3 * np.cos(3 * t), np.exp(t)], 1)).max()
        e2 = np.abs(d2 - np.stack([-9 * np.sin(3 * t), np.exp(t)], 1)).max()
        errs.append((e1, e2))
    # halving the spacing quarters the errors (second order, ends included)
    assert errs[0][0] / errs[1][0] > 3.3 and errs[0][1] / errs[1][1] > 3.3
    # exact on quadratics (3 poses) and cubics (4 and more), any spacing
    t = np.array([0.0, 0.3, 1.1])
    d1, d2 = loads.derivatives(2 * t ** 2 - t, t)
    np.testing.assert_allclose(d1, 4 * t - 1, atol=1e-12)
    np.testing.assert_allclose(d2, 4.0, atol=1e-12)
    t = np.array([0.0, 0.2, 0.7, 0.8, 1.5])
    d1, d2 = loads.derivatives(t ** 3, t)
    np.testing.assert_allclose(d2, 6 * t, atol=1e-10)
    for P in (1, 2):
        with pytest.raises(loads.LoadsError, match="at least 3 timed poses"):
            loads.derivatives(np.zeros((P, 3)), np.arange(P, dtype=float))
        with pytest.raises(ValueError, match="at least 3 timed poses"):
            loads.payload_wrench(np.broadcast_to(np.eye(4), (P, 4, 4)), np.arange(P, dtype=float),
                                 1.0, np.zeros(3), None, G, inertial=True)
    with pytest.raises(ValueError, match="strictly increasing"):
        loads.derivatives(np.zeros((3, 3)), np.array([0.0, 1.0, 1.0]))


# -- payload by hand ------------------------------------------------------------------------
def test_payload_gravity_wrench_by_hand():
    T = (lie.trans(100.0, -50.0, 400.0) @ lie.rot_x(0.7) @ lie.rot_z(-0.4))[None]
    cog = np.array([0.0, 50.0, 100.0])
    m = 2.0
    wf, wk = loads.payload_wrench(T, None, m, cog, np.diag([1e4, 2e4, 3e4]),
                                  np.array([0.0, 0.0, -9810.0]), inertial=False)
    F = np.array([0.0, 0.0, -2 * 9.81])                      # N
    r = T[0, :3, :3] @ cog                                   # mm, base
    np.testing.assert_allclose(m * wk[0, :3], F, rtol=1e-14)
    np.testing.assert_allclose(m * wk[0, 3:], np.cross(r, F), rtol=1e-13, atol=1e-12)
    np.testing.assert_array_equal(wf, 0.0)
    # an external wrench in the tool frame turns with the tool; in the base frame not
    ext = loads.ExternalWrench(force=[1.0, 2.0, 3.0], torque=[10.0, 0.0, -5.0], frame="tool")
    wf, _ = loads.payload_wrench(T, None, m, cog, None, G, False, ext)
    np.testing.assert_allclose(wf[0, :3], T[0, :3, :3] @ [1.0, 2.0, 3.0], rtol=1e-14)
    np.testing.assert_allclose(wf[0, 3:], T[0, :3, :3] @ [10.0, 0.0, -5.0], rtol=1e-14)
    wf, _ = loads.payload_wrench(T, None, m, cog, None, G, False,
                                 {"force": [1.0, 2.0, 3.0], "frame": "base"})
    np.testing.assert_array_equal(wf[0], [1.0, 2.0, 3.0, 0.0, 0.0, 0.0])


def test_unit_factor_kg_mm_s2_to_newton_by_hand():
    """1 kg accelerated at 1000 mm/s^2 (1 m/s^2) takes 1 N; 1e6 kg*mm^2 (1 kg m^2) at
    1 rad/s^2 takes 1000 N*mm (1 N m)."""
    t = np.linspace(0.0, 1.0, 201)
    T = np.stack([lie.trans(0.5 * 1000.0 * s ** 2, 0.0, 0.0) @ lie.rot_z(0.5 * s ** 2)
                  for s in t])
    I = np.diag([3e5, 3e5, 1e6])
    _, wk = loads.payload_wrench(T, t, 1.0, np.zeros(3), I, np.zeros(3), inertial=True)
    np.testing.assert_allclose(wk[:, 0], -1.0, rtol=1e-9)
    # alpha = 1 about the principal axis z, omega x I omega = 0
    np.testing.assert_allclose(wk[:, 5], -1000.0, rtol=5e-4)     # O(dt^2), dt = 5 ms
    np.testing.assert_allclose(wk[:, [1, 2, 3, 4]], 0.0, atol=1e-9)


def test_random_mass_split_is_linear():
    rng = np.random.default_rng(3)
    t = np.linspace(0, 1, 30)
    T = np.stack([lie.trans(100 * np.sin(s), 20 * s, 300) @ lie.rot_y(0.3 * s ** 2) for s in t])
    I, cog = _spd(rng, 1e4), np.array([10.0, 0.0, 60.0])
    ext = loads.ExternalWrench([0, 0, -50.0], [1.0, 2.0, 3.0], "tool")
    wf, wk = loads.payload_wrench(T, t, 5.0, cog, I, G, True, ext)
    for m in (3.0, 7.5):
        wf2, wk2 = loads.payload_wrench(T, t, m, cog, I * m / 5.0, G, True, ext)
        np.testing.assert_allclose(wf2 + m * wk2, wf + m * wk, rtol=1e-12, atol=1e-9)


# -- serial ---------------------------------------------------------------------------------
def _puma(types=None):
    return serial.from_dh(dh_joints(PUMA, types), tool=NS(xyz=(0.0, 0.0, TOOL_Z),
                                                          rpy=(0.0, 0.0, 0.0)))


Q0 = np.array([0.3, -0.6, 0.4, 0.2, 0.9, -0.3])
QA = np.array([0.5, 0.4, -0.6, 0.8, -0.5, 0.7])
QW = np.array([2.0, 3.0, 2.5, 4.0, 3.5, 5.0])


def _q(t):
    return Q0 + QA * np.sin(QW * np.asarray(t)[:, None] + 0.3)


def _qdot(t):
    return QA * QW * np.cos(QW * np.asarray(t)[:, None] + 0.3)


@pytest.mark.parametrize("types", [None, ["R", "R", "P", "R", "R", "R"]])
def test_serial_jacobian_and_static_efforts_vs_finite_differences(types):
    """Static, massless: tau = -J^T w (N*mm for R joints, N for the P joint)."""
    chain = _puma(types)
    q = _q(np.array([0.1, 0.4, 0.7]))
    J = loads.serial_jacobian(chain, q)
    h = 1e-6
    Jfd = np.empty_like(J)
    for k in range(6):
        e = np.zeros(6)
        e[k] = h
        Tp, Tm = chain.forward(q + e), chain.forward(q - e)
        Jfd[:, :3, k] = (Tp[:, :3, 3] - Tm[:, :3, 3]) / (2 * h)
        Jfd[:, 3:, k] = _rot_rate(Tp[:, :3, :3], Tm[:, :3, :3], h)
    np.testing.assert_allclose(J, Jfd, rtol=0, atol=1e-6)
    w = np.array([[10.0, -20.0, 30.0, 1e3, -2e3, 5e2]] * 3)
    tau = loads.serial_efforts(chain, q, None, w)
    np.testing.assert_allclose(tau, -np.einsum("pin,pi->pn", Jfd, w), rtol=1e-8, atol=1e-5)


def _serial_bodies(chain, rng):
    links = {}
    for k, name in enumerate(chain.joint_names):
        links[name] = loads.LinkMass(mass=3.0 + k, cog=rng.normal(scale=60.0, size=3),
                                     inertia=_spd(rng, 2e4))
    return links


def _serial_balance(chain, links, payload, ext, t):
    q = _q(t)
    T_tool = chain.forward(q)
    wf, wk = loads.payload_wrench(T_tool, t, payload["mass"], payload["cog"], payload["inertia"],
                                  G, True, ext)
    w = wf + payload["mass"] * wk
    tau = loads.serial_efforts(chain, q, t, w, links)
    tau_qdot = np.sum(tau * _qdot(t), axis=1)
    posts = [chain.slots[k]["post"] for k in range(chain.n_joints)]

    def energy(s):
        ke = np.zeros(len(s))
        pg = np.zeros(len(s))
        for k, name in enumerate(chain.joint_names):
            lm = links[name]
            e, vc = _rigid_ke(lambda u: chain.slot_transforms(_q(u), posts)[:, k], s,
                              lm.mass, lm.cog, lm.inertia)
            ke += e
            pg += U * lm.mass * vc @ G
        e, vc = _rigid_ke(lambda u: chain.forward(_q(u)), s, payload["mass"], payload["cog"],
                          payload["inertia"])
        return ke + e, pg + U * payload["mass"] * vc @ G

    dKE = (energy(t + H_E)[0] - energy(t - H_E)[0]) / (2 * H_E)
    p_grav = energy(t)[1]
    Tp, Tm = chain.forward(_q(t + H_V)), chain.forward(_q(t - H_V))
    tw = np.concatenate([(Tp[:, :3, 3] - Tm[:, :3, 3]) / (2 * H_V),
                         _rot_rate(Tp[:, :3, :3], Tm[:, :3, :3], H_V)], axis=1)
    p_ext = np.sum(wf * tw, axis=1)
    return _balance_error(tau_qdot, dKE, p_grav, p_ext)


@pytest.mark.parametrize("types", [None, ["R", "R", "P", "R", "R", "R"]])
def test_serial_power_balance_with_link_masses_and_payload(types):
    """sum tau qdot = dKE/dt - gravity power - external power; the library differences
    the poses to second order, so the mismatch is O(dt^2) and quarters when the grid is
    refined twice (the reference's own error, O(H^2 + h^2 / H), is below 1e-7)."""
    rng = np.random.default_rng(1)
    chain = _puma(types)
    links = _serial_bodies(chain, rng)
    payload = dict(mass=5.0, cog=np.array([10.0, -20.0, 60.0]), inertia=_spd(rng, 1e4))
    ext = loads.ExternalWrench([5.0, 0.0, -50.0], [100.0, -200.0, 300.0], "tool")
    e1 = _serial_balance(chain, links, payload, ext, _times(201))
    e2 = _serial_balance(chain, links, payload, ext, _times(401))
    # (w dt)^2 / 6 with w up to 5 rad/s, dt ~ 1/200 s: ~1e-4
    assert e1 < 1e-3 and e2 < 3e-4
    assert 3.0 < e1 / e2 < 5.0


# -- parallel -------------------------------------------------------------------------------
def _gs():
    b = pm.hexagon_points(300, pm.paired_angles(15, 0))
    p = np.roll(pm.hexagon_points(150, pm.paired_angles(15, 60)), 1, axis=0)
    return pm.gough_stewart(b, p, lie.trans(0, 0, 300), tool=lie.trans(0.0, 0.0, 40.0))


def _gs_pose(t):
    t = np.asarray(t, float)
    w = 2 * np.pi
    xyz = np.stack([30 * np.sin(w * t), 25 * np.cos(1.5 * w * t) - 25,
                    300 + 20 * np.sin(2 * w * t)], 1)
    rpy = np.stack([0.08 * np.sin(w * t + 0.2), 0.06 * np.cos(w * t),
                    0.1 * np.sin(1.3 * w * t)], 1)
    return lie.xyz_rpy_transform(xyz, rpy)


def _delta_pose(t):
    t = np.asarray(t, float)
    w = 2 * np.pi
    xyz = np.stack([150 * np.sin(w * t), 100 * np.sin(2 * w * t + 0.4),
                    800 + 60 * np.cos(w * t)], 1)
    return lie.xyz_rpy_transform(xyz, np.zeros_like(xyz))


def _gearshift_pose(mech):
    def pose(t):
        t = np.asarray(t, float)
        a, b = 0.35 * np.sin(2 * np.pi * t), 0.25 * np.sin(2 * np.pi * 1.5 * t + 0.5)
        n = np.stack([np.sin(a) * np.cos(b), -np.sin(b), np.cos(a) * np.cos(b)], 1)
        return mech.pose_from_tool(100.0 * n)
    return pose


def _parallel_balance(mech, pose, t, payload, ext, link_specs):
    lc = _length_scale(mech)
    X = pose(t)
    prop = ParallelPropagator(mech, [], X)
    T_tool = X @ mech.tool
    wf, wk = loads.payload_wrench(T_tool, t, payload["mass"], payload["cog"], payload["inertia"],
                                  G, True, ext)
    dyn = loads.parallel_dynamics(prop, t_s=t, w_tool=wf + payload["mass"] * wk,
                                  links=link_specs)
    qdot = (nominal_ik(mech, pose(t + H_V), lc)[0]
            - nominal_ik(mech, pose(t - H_V), lc)[0]) / (2 * H_V)
    tau_qdot = np.sum(dyn.efforts * qdot, axis=1)
    cat = mech.links          # mechanics' LinkSite catalogue

    def energy(s):
        ke, vc = _rigid_ke(lambda u: pose(u) @ mech.tool, s, payload["mass"], payload["cog"],
                           payload["inertia"])
        pg = U * payload["mass"] * vc @ G
        if link_specs:
            qp = nominal_ik(mech, pose(s + H_V), lc)[1]
            qm = nominal_ik(mech, pose(s - H_V), lc)[1]
            q0 = nominal_ik(mech, pose(s), lc)[1]
            for name, spec in link_specs.items():
                site = cat[name][0]
                ch = mech.limbs[site.limb].chain

                def ends(q):
                    Xs = ch.slot_transforms(q[site.limb], [site.proximal, site.distal])
                    return Xs[:, 0, :3, 3], Xs[:, 1, :3, 3]
                (ap, bp), (am, bm), (a0, b0) = ends(qp), ends(qm), ends(q0)
                f = spec.cog
                v = ((1 - f) * (ap - am) + f * (bp - bm)) / (2 * H_V)
                L = np.linalg.norm(b0 - a0, axis=1)[:, None]
                ddir = ((bp - ap) / np.linalg.norm(bp - ap, axis=1)[:, None]
                        - (bm - am) / np.linalg.norm(bm - am, axis=1)[:, None]) / (2 * H_V)
                # a point mass at the cog fraction, a transverse inertia about the cog
                ke += (0.5 * spec.mass * np.sum(v ** 2, 1)
                       + 0.5 * (spec.inertia or 0.0) * np.sum(ddir ** 2, 1))
                pg += U * spec.mass * v @ G
                assert np.all(L > 0)
        return ke, pg

    dKE = (energy(t + H_E)[0] - energy(t - H_E)[0]) / (2 * H_E)
    p_grav = energy(t)[1]
    Tp, Tm = pose(t + H_V) @ mech.tool, pose(t - H_V) @ mech.tool
    tw = np.concatenate([(Tp[:, :3, 3] - Tm[:, :3, 3]) / (2 * H_V),
                         _rot_rate(Tp[:, :3, :3], Tm[:, :3, :3], H_V)], axis=1)
    p_ext = np.sum(wf * tw, axis=1)
    # the library's own tool twist along the trajectory
    assert np.abs(dyn.twist - tw).max() < 2e-3 * np.abs(tw).max()
    return _balance_error(tau_qdot, dKE, p_grav, p_ext)


def _rupu_pose(t):
    t = np.asarray(t, float)
    w = 2 * np.pi
    xyz = np.stack([8 * np.sin(w * t), 6 * np.cos(w * t) - 6, 120 + 5 * np.sin(2 * w * t)], 1)
    rpy = np.stack([0.03 * np.sin(w * t), 0.02 * np.cos(w * t + 0.3), 0.04 * np.sin(w * t)], 1)
    return lie.xyz_rpy_transform(xyz, rpy)


@pytest.mark.parametrize("kind", ["gough-stewart", "delta", "spherical2", "rupu"])
def test_parallel_power_balance(kind):
    """As the serial balance: O(dt^2) from the library's differences of the poses."""
    rng = np.random.default_rng(7)
    ext = loads.ExternalWrench([3.0, -4.0, -20.0], [50.0, 80.0, -30.0], "base")
    if kind == "gough-stewart":
        mech, pose = _gs(), _gs_pose
        payload = dict(mass=20.0, cog=np.array([15.0, -10.0, 30.0]), inertia=_spd(rng, 1e5))
        links = {f"l{i + 1}": loads.LinkMass(2.0 + 0.5 * i, 0.3 + 0.05 * i) for i in range(6)}
    elif kind == "delta":
        mech, pose = pm.delta(200.0, 50.0, 400.0, 950.0, 40.0, 40.0), _delta_pose
        payload = dict(mass=1.5, cog=np.array([0.0, 0.0, -20.0]), inertia=_spd(rng, 1e3))
        ext = loads.ExternalWrench([3.0, -4.0, -20.0], [0.0, 0.0, 0.0], "base")
        links = {}
        for i in range(3):
            links[f"c{i + 1}.arm"] = loads.LinkMass(2.0, 0.4, 4e4)
            for k in (1, 2):
                links[f"c{i + 1}.rod{k}"] = loads.LinkMass(0.3, 0.5, 2e4)
    elif kind == "rupu":
        mech, pose = pm.rupu(150.0, 50.0, 50.0, 120.0), _rupu_pose
        payload = dict(mass=3.0, cog=np.array([5.0, 0.0, 20.0]), inertia=_spd(rng, 1e4))
        links = {}
        for i in range(3):
            links[f"c{i + 1}.swing"] = loads.LinkMass(0.8, 0.5, 300.0)
            links[f"c{i + 1}.link"] = loads.LinkMass(0.5, 0.4, 800.0)
    else:
        mech = pm.spherical2(100.0)
        pose = _gearshift_pose(mech)
        payload = dict(mass=0.8, cog=np.array([0.0, 0.0, 60.0]), inertia=_spd(rng, 1e3))
        links = None
    e1 = _parallel_balance(mech, pose, _times(321), payload, ext, links)
    e2 = _parallel_balance(mech, pose, _times(641), payload, ext, links)
    # (w dt)^2 / 6 with w up to ~13 rad/s (the Delta's 2 Hz term), dt ~ 1/320 s: ~3e-4
    assert e1 < 1e-3 and e2 < 3e-4, (e1, e2)
    assert 3.0 < e1 / e2 < 5.0, (e1, e2)


def _ik_jacobian(mech, X, moves):
    """d q_act / d(move) by central differences of the nominal IK; ``moves`` maps
    (X, eps) to the moved platform poses."""
    lc = _length_scale(mech)
    h = 1e-6
    cols = [(nominal_ik(mech, mv(X, h), lc)[0] - nominal_ik(mech, mv(X, -h), lc)[0]) / (2 * h)
            for mv in moves]
    return np.stack(cols, axis=2)                               # (P, n_act, n_moves)


def _tool_moves(mech, dirs):
    """Platform moves that translate the tool point along base axes, or turn the
    platform about the tool point."""
    out = []
    for kind, k in dirs:
        def mv(X, e, kind=kind, k=k):
            p = (X @ mech.tool)[:, :3, 3]
            if kind == "t":
                d = np.zeros(3)
                d[k] = e
                return lie.trans(d) @ X
            w = np.zeros(3)
            w[k] = e
            R = lie.exp_so3(w)
            M = np.broadcast_to(np.eye(4), X.shape).copy()
            M[:, :3, :3] = R
            M[:, :3, 3] = p - p @ R.T
            return M @ X
        out.append(mv)
    return out


def test_forward_jacobian_vs_inverse_kinematics_gough_stewart_and_delta():
    w = np.array([[20.0, -30.0, -100.0, 2e3, -1e3, 500.0]] * 3)
    mech = _gs()
    X = _gs_pose(np.array([0.1, 0.35, 0.8]))
    M = _ik_jacobian(mech, X, _tool_moves(mech, [("t", 0), ("t", 1), ("t", 2),
                                                 ("r", 0), ("r", 1), ("r", 2)]))
    Jfd = np.linalg.inv(M)
    Ja = loads.forward_jacobian(mech, None, X)
    np.testing.assert_allclose(Ja, Jfd, rtol=0, atol=1e-6 * np.abs(Jfd).max())
    f = loads.parallel_efforts(ParallelPropagator(mech, [], X), w_tool=w)
    np.testing.assert_allclose(f, -np.einsum("pin,pi->pn", Jfd, w), rtol=1e-6, atol=1e-6)
    # a Delta translates only: its actuators (each driving two rods) move the tool point
    mech = pm.delta(200.0, 50.0, 400.0, 950.0, 40.0, 40.0)
    X = _delta_pose(np.array([0.1, 0.35, 0.8]))
    M = _ik_jacobian(mech, X, _tool_moves(mech, [("t", 0), ("t", 1), ("t", 2)]))
    Ja = loads.forward_jacobian(mech, None, X)
    np.testing.assert_allclose(Ja[:, :3], np.linalg.inv(M), rtol=0, atol=1e-6 * np.abs(Ja).max())
    np.testing.assert_allclose(Ja[:, 3:], 0.0, atol=1e-12)
    f = loads.parallel_efforts(mech, None, X, w_tool=w)
    ref = -np.einsum("pin,pi->pn", np.linalg.inv(M), w[:, :3])
    np.testing.assert_allclose(f, ref, rtol=0, atol=1e-6 * np.abs(ref).max())


def test_forward_jacobian_gearshift_vs_inverse_kinematics():
    """The knob tip moves on a sphere: two tangent moves of the tip (pose_from_tool),
    the commands by the nominal IK; only the moment about the centre loads it."""
    mech = pm.spherical2(100.0)
    X = _gearshift_pose(mech)(np.array([0.1, 0.3, 0.75]))
    lc = _length_scale(mech)
    p = (X @ mech.tool)[:, :3, 3]
    n = p / np.linalg.norm(p, axis=1, keepdims=True)
    t1 = np.cross(n, [0.0, 1.0, 0.0])
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(n, t1)
    h = 1e-6
    dq, dp, dr = [], [], []
    for tv in (t1, t2):
        Xp, Xm = mech.pose_from_tool(p + h * tv), mech.pose_from_tool(p - h * tv)
        dq.append((nominal_ik(mech, Xp, lc)[0] - nominal_ik(mech, Xm, lc)[0]) / (2 * h))
        dp.append(((Xp @ mech.tool)[:, :3, 3] - (Xm @ mech.tool)[:, :3, 3]) / (2 * h))
        dr.append(_rot_rate(Xp[:, :3, :3], Xm[:, :3, :3], h))
    Minv = np.linalg.inv(np.stack(dq, axis=2))                      # d(tangent)/dq
    Jp = np.stack(dp, axis=2) @ Minv
    Jr = np.stack(dr, axis=2) @ Minv
    Ja = loads.forward_jacobian(mech, None, X)
    np.testing.assert_allclose(Ja[:, :3], Jp, rtol=0, atol=1e-6 * np.abs(Jp).max())
    np.testing.assert_allclose(Ja[:, 3:], Jr, rtol=0, atol=1e-6 * np.abs(Jr).max())
    w = np.array([[2.0, -3.0, 10.0, 300.0, -100.0, 50.0]] * 3)
    f = loads.parallel_efforts(mech, None, X, w_tool=w)
    m_c = w[:, 3:] + np.cross(p - mech.centre, w[:, :3])           # moment about the centre
    np.testing.assert_allclose(f, -np.einsum("pin,pi->pn", Jr, m_c), rtol=1e-6)


def test_bad_link_names():
    chain = _puma()
    with pytest.raises(ValueError, match="no such joint"):
        loads.serial_efforts(chain, _q(np.zeros(3)), None, None, {"j9": {"mass": 1.0}})
    mech = _gs()
    with pytest.raises(ValueError, match="no such link"):
        loads.parallel_efforts(mech, None, _gs_pose(np.zeros(1)), links={"leg9": {"mass": 1.0}})
    with pytest.raises(loads.LoadsError, match="cog is a fraction"):
        loads.parallel_efforts(mech, None, _gs_pose(np.zeros(1)),
                               links={"l1": {"mass": 1.0, "cog": [0.0, 0.0, 1.0]}})
    with pytest.raises(loads.LoadsError, match="cog of a serial link"):
        loads.serial_efforts(chain, _q(np.zeros(3)), None, None, {"j2": {"mass": 1.0, "cog": 0.5}})
