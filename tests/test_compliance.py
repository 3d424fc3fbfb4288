"""Compliance model (MODEL.md 6): cantilever formulas, J K^-1 J^T by finite differences,
the classic Gough-Stewart stiffness, Delta identities, the free-direction refusal."""

from __future__ import annotations

from types import SimpleNamespace as NS

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from arms import PUMA, TOOL_Z, dh_forward, dh_joints, tr
from screwerr.maths import lie
from screwerr.model import elastic
from screwerr.model.mechanisms import limbs as pm
from screwerr.model.mechanisms.serial import from_dh
from screwerr.propagation.closure import ParallelPropagator, PoseError, nominal_ik, \
    _length_scale
from screwerr.propagation.compliance import compliance, parallel_compliance, \
    serial_compliance

E, G = 207e3, 80e3                       # N/mm^2
SEC = dict(E=E, G=G, A=300.0, Iy=4.0e4, Iz=1.5e4, J=2.0e4)


def _identities(comp, rng, rtol=1e-10):
    """C symmetric PSD, sum_e T_e c_e D_e = C, w^T C w = sum of element works >= 0."""
    C = comp.C
    np.testing.assert_allclose(C, np.swapaxes(C, 1, 2), rtol=0, atol=1e-14 * np.abs(C).max())
    S = sum(T @ c @ D for T, c, D in zip(comp.T, comp.c, comp.D))
    np.testing.assert_allclose(S, C, rtol=0, atol=rtol * np.abs(C).max())
    w = rng.normal(size=(C.shape[0], 6)) * np.array([1, 1, 1, 100, 100, 100.0])
    work = np.einsum("pi,pij,pj->p", w, C, w)
    parts = comp.work(w)
    assert (parts >= -1e-12 * work[:, None]).all() and (work > 0).all()
    np.testing.assert_allclose(parts.sum(axis=1), work, rtol=1e-9)


# -- 1. single cantilever --------------------------------------------------------------------
def _one_link(L, q, alpha=0.0):
    """One R joint at the base (rigid), one link of length L along the DH x axis."""
    j = NS(name="j1", type="R", theta=0.0, d=0.0, a=L, alpha=alpha, beta=0.0)
    return from_dh([j]), np.array([[q]])


def test_cantilever_formulas_both_planes_and_signs():
    L = 250.0
    chain, q = _one_link(L, 0.0)
    assert elastic.catalogue(chain) == {"joints": ["j1"], "links": ["j1"]}
    els = elastic.serial_elements(chain, {}, [("all", SEC, "compliance.beams[0]")])
    C = serial_compliance(chain, q, els).C[0]
    A, Iy, Iz, J = SEC["A"], SEC["Iy"], SEC["Iz"], SEC["J"]
    # base axes = local axes here (x along the link, z the joint axis)
    assert C[0, 0] == pytest.approx(L / (E * A), rel=1e-12)            # F L / EA
    assert C[3, 3] == pytest.approx(L / (G * J), rel=1e-12)            # T L / GJ
    assert C[1, 1] == pytest.approx(L ** 3 / (3 * E * Iz), rel=1e-12)  # Fy: in plane x-y
    assert C[2, 2] == pytest.approx(L ** 3 / (3 * E * Iy), rel=1e-12)  # Fz: plane x-z
    # w(x) = F x^2 (3L - x) / 6EI: the end slope F L^2 / 2EI; a tip bent towards +y turns
    # about +z, one bent towards +z about -y
    assert C[5, 1] == pytest.approx(L ** 2 / (2 * E * Iz), rel=1e-12)
    assert C[4, 2] == pytest.approx(-L ** 2 / (2 * E * Iy), rel=1e-12)
    assert C[5, 5] == pytest.approx(L / (E * Iz), rel=1e-12)
    assert C[4, 4] == pytest.approx(L / (E * Iy), rel=1e-12)
    # nothing else couples
    mask = np.ones((6, 6), bool)
    for i, j in [(0, 0), (1, 1), (2, 2), (3, 3), (4, 4), (5, 5), (1, 5), (5, 1), (2, 4),
                 (4, 2)]:
        mask[i, j] = False
    assert np.abs(C[mask]).max() == 0.0


def test_cantilever_rotated_link_and_joint_in_series():
    """A turned, twisted link: the local matrix carried by the link's axes; a joint
    spring in series adds (1/k) times its unit screw at the tool point."""
    L, q, al, k = 180.0, 0.7, 0.4, 3.0e7
    chain, qq = _one_link(L, q, al)
    els = elastic.serial_elements(chain, {"j1": k}, [(["j1"], SEC, "b")])
    comp = serial_compliance(chain, qq, els)
    x = np.array([np.cos(q), np.sin(q), 0.0])
    z = (lie.rot_z(q) @ lie.rot_x(al))[:3, 2]            # the DH frame 1's z, normal to x
    R = np.column_stack([x, np.cross(z, x), z])
    Cl = np.zeros((6, 6))
    A, Iy, Iz, J = SEC["A"], SEC["Iy"], SEC["Iz"], SEC["J"]
    Cl[0, 0], Cl[3, 3] = L / (E * A), L / (G * J)
    Cl[1, 1], Cl[5, 5], Cl[1, 5] = L ** 3 / (3 * E * Iz), L / (E * Iz), L ** 2 / (2 * E * Iz)
    Cl[2, 2], Cl[4, 4], Cl[2, 4] = L ** 3 / (3 * E * Iy), L / (E * Iy), -L ** 2 / (2 * E * Iy)
    Cl[5, 1], Cl[4, 2] = Cl[1, 5], Cl[2, 4]
    Rb = np.kron(np.eye(2), R)
    # the joint: rotation about base z at the origin, tool point p: d = (z x p, z) / k
    p = L * x
    u = np.r_[np.cross([0, 0, 1.0], p), 0, 0, 1.0]
    ref = Rb @ Cl @ Rb.T + np.outer(u, u) / k
    np.testing.assert_allclose(comp.C[0], ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    assert comp.names == ["j1", "j1"] and comp.sources == ["compliance.joints", "b"]


# -- 2. serial arm, joint stiffness: J K^-1 J^T by finite differences -------------------------
def _fd_jacobian(q, h=1e-6):
    """Tool-point Jacobian (6, n) of arms.dh_forward by central differences."""
    tool = tr(z=TOOL_Z)
    cols = []
    for i in range(len(q)):
        e = np.zeros(len(q))
        e[i] = h
        Tp, Tm = dh_forward(PUMA, q + e, tool), dh_forward(PUMA, q - e, tool)
        dp = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
        rv = Rotation.from_matrix(Tp[:3, :3] @ Tm[:3, :3].T).as_rotvec() / (2 * h)
        cols.append(np.r_[dp, rv])
    return np.array(cols).T


def _puma():
    return from_dh(dh_joints(), tool=NS(xyz=[0, 0, TOOL_Z], rpy=[0, 0, 0]))


def test_serial_joint_stiffness_matches_J_Kinv_JT():
    chain = _puma()
    rng = np.random.default_rng(1)
    q = rng.uniform(-1.5, 1.5, size=(5, 6))
    k = np.array([2e8, 3e8, 1.5e8, 4e7, 3e7, 2e7])            # N*mm/rad
    els = elastic.serial_elements(chain, dict(zip(chain.joint_names, k)))
    comp = serial_compliance(chain, q, els)
    for p in range(len(q)):
        J = _fd_jacobian(q[p])
        ref = J @ np.diag(1 / k) @ J.T
        np.testing.assert_allclose(comp.C[p], ref, rtol=0, atol=1e-7 * np.abs(ref).max())
    _identities(comp, rng)
    kax = comp.stiffness_axes()
    np.testing.assert_allclose(kax, 1 / np.diagonal(comp.C, axis1=1, axis2=2))
    f = comp.flex
    sv = np.linalg.svd(comp.C[:, :3, :3], compute_uv=False)
    np.testing.assert_allclose(f["flex_pos_max_mm_per_N"], sv[:, 0])
    np.testing.assert_allclose(f["flex_pos_min_mm_per_N"], sv[:, -1])


@settings(max_examples=25, deadline=None)
@given(q=st.lists(st.floats(-3, 3), min_size=6, max_size=6),
       w=st.lists(st.floats(-1e3, 1e3), min_size=6, max_size=6))
def test_serial_with_beams_work_identity_random_wrenches(q, w):
    chain = _puma()
    els = elastic.serial_elements(chain, {"all": 1e8, "j6": 5e6},
                                  [("all", SEC, "compliance.beams[0]")])
    comp = serial_compliance(chain, np.array([q]), els)
    w = np.array([w])
    d = comp.deflection(w)
    parts = comp.work(w)
    assert (parts >= -1e-12 * max(1.0, abs(np.sum(d * w)))).all()
    assert np.sum(d * w) == pytest.approx(parts.sum(), rel=1e-9, abs=1e-18)
    dd = sum(np.einsum("pij,pjk,pkl,pl->pi", T, c, D, w)
             for T, c, D in zip(comp.T, comp.c, comp.D))
    np.testing.assert_allclose(dd, d, rtol=0, atol=1e-10 * max(np.abs(d).max(), 1e-300))


def test_serial_zero_length_links_and_names():
    chain = _puma()
    links = elastic.serial_links(chain)
    assert list(links) == chain.joint_names
    els = elastic.serial_elements(chain, {}, [(["j5"], SEC, "b")])   # spherical wrist: 0
    assert np.abs(serial_compliance(chain, np.zeros((1, 6)), els).C).max() < 1e-30
    with pytest.raises(KeyError, match="j9"):
        elastic.serial_elements(chain, {"j9": 1.0})
    with pytest.raises(KeyError, match="nope"):
        elastic.serial_elements(chain, {}, [(["nope"], SEC, "b")])
    with pytest.raises(ValueError, match="positive"):
        elastic.serial_elements(chain, {"j1": 0.0})
    with pytest.raises(ValueError, match="twice|and in"):
        elastic.serial_elements(chain, {}, [("all", SEC, "a"), (["j2"], SEC, "b")])


# -- 3. Gough-Stewart: the classic (J^T K J)^-1 ----------------------------------------------
def _gs(n=6):
    B = pm.hexagon_points(300.0, pm.paired_angles(20.0))[:n]
    Pp = pm.hexagon_points(150.0, pm.paired_angles(100.0, 60.0))[:n]
    home = lie.trans(0.0, 0.0, 400.0)
    return pm.gough_stewart(B, Pp, home, tool=lie.trans(10.0, -5.0, 60.0)), B, Pp, home


def _gs_poses(home):
    X = np.stack([home] * 4)
    X[1, :3, 3] += (30.0, -20.0, 15.0)
    X[2] = X[2] @ lie.rot_x(0.12) @ lie.rot_y(-0.08)
    X[3] = lie.trans(-25.0, 40.0, 380.0) @ lie.rot_z(0.2)
    return X


def test_gough_stewart_actuators_match_the_classic_stiffness():
    mech, B, Pp, home = _gs()
    X = _gs_poses(home)
    prop = ParallelPropagator(mech, [], X)
    k = np.array([1e4, 2e4, 1.5e4, 3e4, 2.5e4, 1.2e4])
    comp = compliance(prop, elastic.parallel_elements(mech, dict(zip(mech.actuators, k))))
    for p in range(len(X)):
        pt = (X[p] @ mech.tool)[:3, 3]
        rows = []
        for i in range(6):
            a = X[p, :3, :3] @ Pp[i] + X[p, :3, 3]
            u = (a - B[i]) / np.linalg.norm(a - B[i])
            rows.append(np.r_[u, np.cross(a - pt, u)])    # leg rate per tool twist
        Jl = np.array(rows)
        ref = np.linalg.inv(Jl.T @ np.diag(k) @ Jl)
        np.testing.assert_allclose(comp.C[p], ref, rtol=0, atol=1e-9 * np.abs(ref).max())
    _identities(comp, np.random.default_rng(2))


def test_gough_stewart_leg_beams_are_axial_springs_of_the_pose_length():
    """S-U legs carry axial force only: a leg beam is a spring EA / L(pose) in series
    with the actuator."""
    mech, B, Pp, home = _gs()
    X = _gs_poses(home)
    prop = ParallelPropagator(mech, [], X)
    ka = 2e4
    comp = compliance(prop, elastic.parallel_elements(mech, {"all": ka},
                                                      [("all", SEC, "compliance.beams[0]")]))
    for p in range(len(X)):
        pt = (X[p] @ mech.tool)[:3, 3]
        rows, kk = [], []
        for i in range(6):
            a = X[p, :3, :3] @ Pp[i] + X[p, :3, 3]
            Lp = np.linalg.norm(a - B[i])
            u = (a - B[i]) / Lp
            rows.append(np.r_[u, np.cross(a - pt, u)])
            kk.append(1.0 / (1.0 / ka + Lp / (E * SEC["A"])))
        Jl = np.array(rows)
        ref = np.linalg.inv(Jl.T @ np.diag(kk) @ Jl)
        np.testing.assert_allclose(comp.C[p], ref, rtol=0, atol=1e-9 * np.abs(ref).max())


def test_free_direction_raises_pose_error():
    mech, B, Pp, home = _gs(5)                        # five legs: one motion left free
    X = _gs_poses(home)[:2]
    _, q_nom = nominal_ik(mech, X, _length_scale(mech))
    els = elastic.parallel_elements(mech, {"all": 1e4})
    with pytest.raises(PoseError, match=r"pose 0 at .*free") as e:
        parallel_compliance(mech, q_nom, X, None, els)
    assert e.value.pose == 0


# -- 4. Delta -------------------------------------------------------------------------------
GEOM = dict(R=200.0, r=50.0, La=400.0, Lb=950.0, a1=40.0, a2=40.0)


def _delta_poses():
    return np.stack([lie.trans(*p) for p in
                     [(0, 0, 800), (150, -80, 850), (-200, 120, 700), (60, 220, 900)]])


def test_delta_catalogue():
    mech = pm.delta(**GEOM)
    cat = elastic.catalogue(mech)
    assert cat["actuators"] == ["c1", "c2", "c3"]
    assert set(cat["links"]) == {f"c{i}.{n}" for i in (1, 2, 3)
                                 for n in ("arm", "rod1", "rod2")}
    assert [s.limb for s in mech.links["c2.arm"]] == [2, 3]


def test_delta_actuators_match_the_ik_jacobian():
    """Rigid rods: C = J K^-1 J^T, J the inverse of the IK's d(q)/d(p) by differences
    (the platform keeps its orientation: no rotation compliance)."""
    mech = pm.delta(**GEOM)
    X = _delta_poses()
    prop = ParallelPropagator(mech, [], X)
    k = np.array([5e7, 8e7, 6e7])
    comp = compliance(prop, elastic.parallel_elements(mech, dict(zip(mech.actuators, k))))
    lc = _length_scale(mech)
    h = 1e-4
    for p in range(len(X)):
        Xs = []
        for i in range(3):
            for s in (1, -1):
                Y = X[p].copy()
                Y[i, 3] += s * h
                Xs.append(Y)
        qa, _ = nominal_ik(mech, np.stack(Xs), lc)
        Jinv = ((qa[0::2] - qa[1::2]) / (2 * h)).T          # dq/dp (3, 3)
        J = np.linalg.inv(Jinv)
        ref = J @ np.diag(1 / k) @ J.T
        np.testing.assert_allclose(comp.C[p, :3, :3], ref, rtol=0, atol=1e-6 * np.abs(ref).max())
        assert np.abs(comp.C[p, 3:, :]).max() < 1e-9 * np.abs(ref).max() / lc


def test_delta_with_beams_identities():
    mech = pm.delta(**GEOM)
    X = _delta_poses()
    prop = ParallelPropagator(mech, [], X)
    els = elastic.parallel_elements(
        mech, {"all": 5e7},
        [([f"c{i}.rod{j}" for i in (1, 2, 3) for j in (1, 2)],
          dict(E=70e3, G=26e3, A=80.0, Iy=1e3, Iz=1e3, J=2e3), "compliance.beams[0]"),
         ([f"c{i}.arm" for i in (1, 2, 3)], SEC, "compliance.beams[1]")])
    comp = compliance(prop, els)
    assert len(comp.names) == 3 + 6 + 3
    _identities(comp, np.random.default_rng(3), rtol=1e-9)
    assert (np.linalg.eigvalsh(comp.C) > -1e-12 * np.abs(comp.C).max()).all()
    # the rods add compliance to the actuator-only model; the arms add more
    only = compliance(prop, elastic.parallel_elements(mech, {"all": 5e7}))
    assert (np.diagonal(comp.C - only.C, axis1=1, axis2=2)[:, :3] > 0).all()
    # rods: axial force only (S-S), so only their first generalised force is loaded
    rod = comp.names.index("c1.rod1")
    assert np.abs(comp.D[rod][:, 1:]).max() < 1e-9 * np.abs(comp.D[rod][:, 0]).max()


# -- 5. RUPU and the spherical gearshift ---------------------------------------------------------
def test_rupu_links_and_identities():
    mech = pm.rupu(150.0, 50.0, 50.0, 120.0)
    assert set(mech.links) == {f"c{i}.{n}" for i in (1, 2, 3) for n in ("swing", "link")}
    X = np.stack([mech.home, mech.home @ lie.trans(5.0, -3.0, 10.0) @ lie.rot_z(0.05)])
    prop = ParallelPropagator(mech, [], X)
    els = elastic.parallel_elements(mech, {}, [("all", dict(E=207e3, G=80e3, A=200.0,
                                                            Iy=4e4, Iz=4e4, J=2e4), "b")])
    comp = compliance(prop, els)
    _identities(comp, np.random.default_rng(4), rtol=1e-9)
    assert (np.linalg.eigvalsh(comp.C)[:, -1] > 0).all()
    # the extendible link's length follows the pose
    s = mech.links["c1.link"][0]
    Ts = mech.limbs[0].chain.slot_transforms(prop.q_nom[0], [s.proximal, s.distal])
    L = np.linalg.norm(Ts[:, 1, :3, 3] - Ts[:, 0, :3, 3], axis=1)
    assert abs(L[1] - L[0]) > 1.0


def test_spherical_gearshift_radial_force_does_nothing():
    mech = pm.spherical2(100.0)
    assert mech.links == {}
    pts = np.array([[0, 0, 100.0], [30, -20, 90], [-40, 10, 85]])
    X = mech.pose_from_tool(pts)
    prop = ParallelPropagator(mech, [], X)
    comp = compliance(prop, elastic.parallel_elements(mech, {"q1": 2e6, "q2": 3e6}))
    r = (X @ mech.tool)[:, :3, 3] - mech.centre
    w = np.concatenate([r, np.zeros_like(r)], axis=1)          # force through the centre
    assert np.abs(comp.deflection(w)).max() < 1e-12 * np.abs(comp.C).max() * 100
    _identities(comp, np.random.default_rng(5))
    # at home the knob rotations about x, y are the two actuators' own springs
    np.testing.assert_allclose(np.diag(comp.C[0, 3:, 3:])[:2], [1 / 2e6, 1 / 3e6], rtol=1e-9)


def test_unknown_parallel_names():
    mech = pm.delta(**GEOM)
    with pytest.raises(KeyError, match="c7"):
        elastic.parallel_elements(mech, {"c7": 1.0})
    with pytest.raises(KeyError, match="c1.rod9"):
        elastic.parallel_elements(mech, {}, [(["c1.rod9"], SEC, "b")])


def _generic_gs(n=6):
    """The Gough-Stewart of :func:`_gs` as generic U-P-S limbs."""
    _, B, Pp, home = _gs()
    spec = []
    for i in range(n):
        pw = home[:3, :3] @ Pp[i] + home[:3, 3]
        d = pw - B[i]
        L = float(np.linalg.norm(d))
        d /= L
        a1 = np.cross(d, [0.0, 0.0, 1.0])
        a1 /= np.linalg.norm(a1)
        spec.append({"name": f"l{i + 1}", "joints": [
            {"name": "u", "type": "U", "point": B[i], "axes": [a1, np.cross(d, a1)]},
            {"name": "leg", "type": "P", "point": B[i], "axis": d, "actuator": f"l{i + 1}",
             "home": L},
            {"name": "s", "type": "S", "point": pw, "spin": d}]})
    return pm.generic(spec, home, tool=lie.trans(10.0, -5.0, 60.0))


def test_generic_links_match_the_gough_stewart_front_end():
    gen = _generic_gs()
    # U and P share a point: that link has zero length and is left out
    assert list(gen.links) == [f"l{i}.leg-s" for i in range(1, 7)]
    mech, _, _, home = _gs()
    X = _gs_poses(home)
    ka = 2e4
    Cs = []
    for m, names in ((mech, "all"), (gen, "all")):
        prop = ParallelPropagator(m, [], X)
        Cs.append(compliance(prop, elastic.parallel_elements(
            m, {"all": ka}, [(names, SEC, "compliance.beams[0]")])).C)
    np.testing.assert_allclose(Cs[1], Cs[0], rtol=0, atol=1e-10 * np.abs(Cs[0]).max())


def test_generic_free_limb_set_raises_naming_the_pose():
    gen = _generic_gs(6)
    X = _gs_poses(_gs()[3])[1:3]
    _, q_nom = nominal_ik(gen, X, _length_scale(gen))
    # drop a limb: the remaining five leave one platform motion free
    gen.limbs = gen.limbs[:5]
    els = elastic.parallel_elements(gen, {"l1": 1e4})
    with pytest.raises(PoseError, match=r"trajectory pose 0 at \(.*\) mm has a free") as e:
        parallel_compliance(gen, q_nom[:5], X, None, els)
    assert e.value.pose == 0 and "tool moves freely by" in str(e.value)


def test_redundant_seven_legs_with_a_rigid_leg():
    """Seven legs (statically redundant): all springs give (J^T K J)^-1; with leg 7
    rigid the motion is confined to u7 . d = 0: N (N^T J^T K J N)^-1 N^T."""
    B = pm.hexagon_points(300.0, np.r_[pm.paired_angles(20.0), 60.0])
    Pp = pm.hexagon_points(150.0, np.r_[pm.paired_angles(100.0, 60.0), 20.0])
    home = lie.trans(0.0, 0.0, 400.0)
    mech = pm.gough_stewart(B, Pp, home)
    X = _gs_poses(home)
    _, q_nom = nominal_ik(mech, X, _length_scale(mech))  # (the propagator refuses it)
    k = np.linspace(1e4, 3e4, 7)
    both = [parallel_compliance(mech, q_nom, X, None, elastic.parallel_elements(
        mech, dict(zip(mech.actuators, kk)))) for kk in (k, k[:6])]
    for p in range(len(X)):
        rows = []
        for i in range(7):
            a = X[p, :3, :3] @ Pp[i] + X[p, :3, 3]
            u = (a - B[i]) / np.linalg.norm(a - B[i])
            rows.append(np.r_[u, np.cross(a - X[p, :3, 3], u)])
        Jl = np.array(rows)
        ref = np.linalg.inv(Jl.T @ np.diag(k) @ Jl)
        np.testing.assert_allclose(both[0].C[p], ref, rtol=0, atol=1e-9 * np.abs(ref).max())
        N = np.linalg.svd(Jl[6:7])[2][1:].T                   # (6, 5) null space of row 7
        J6 = Jl[:6] @ N
        ref = N @ np.linalg.inv(J6.T @ np.diag(k[:6]) @ J6) @ N.T
        np.testing.assert_allclose(both[1].C[p], ref, rtol=0, atol=1e-9 * np.abs(ref).max())
    _identities(both[1], np.random.default_rng(6))
