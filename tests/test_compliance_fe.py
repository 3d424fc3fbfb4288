"""Compliance: screwerr's screw model against an independent 3-D frame FE model.

tests/fe_frame.py is the oracle (Euler-Bernoulli frame elements, springs, joints as
constraints, null-space solution); the first tests check it against hand formulas, the
rest compare screwerr's compliance C (tool-point form) with the FE compliance of the same
structure, built from the mechanism's geometry (joint points and axes), not from
screwerr's screws.
"""

from __future__ import annotations

import numpy as np
import pytest

from fe_frame import Frame, Section, beam_axes, rect_section, rel_error, round_section

E_STEEL, G_STEEL = 207e3, 80e3          # N/mm^2


def _blk(lam):
    Z = np.zeros((6, 6))
    Z[:3, :3] = Z[3:, 3:] = lam
    return Z


# -- the oracle against hand formulas ---------------------------------------------------------
def _cantilever(p0, p1, sec, zref, method="nullspace"):
    f = Frame()
    a, b = f.node(p0), f.node(p1)
    f.fix(a)
    f.beam(a, b, sec, zref)
    return f.compliance(b, method=method), beam_axes(p0, p1, zref)


@pytest.mark.parametrize("method", ["nullspace", "lagrange"])
def test_cantilever_textbook(method):
    """Skew cantilever, unequal Iy, Iz: the tip compliance in the beam's axes is
    diag(L/EA, L^3/3EIz, L^3/3EIy | L/GJ, L/EIy, L/EIz) with the couplings
    v-theta_z = L^2/2EIz, w-theta_y = -L^2/2EIy."""
    sec = Section(E=E_STEEL, G=G_STEEL, A=240.0, Iy=3.1e4, Iz=1.7e4, J=2.2e4)
    p0 = np.array([10.0, -20.0, 5.0])
    p1 = p0 + 350.0 * np.array([0.48, 0.6, 0.64])
    C, lam = _cantilever(p0, p1, sec, zref=[0.3, -1.0, 0.7], method=method)
    L = 350.0
    Cl = _blk(lam) @ C @ _blk(lam).T          # local axes
    E, G, A, Iy, Iz, J = sec.E, sec.G, sec.A, sec.Iy, sec.Iz, sec.J
    ref = np.zeros((6, 6))
    ref[0, 0] = L / (E * A)                          # F L / EA
    ref[1, 1] = L ** 3 / (3 * E * Iz)                # F L^3 / 3EI
    ref[2, 2] = L ** 3 / (3 * E * Iy)
    ref[3, 3] = L / (G * J)                          # T L / GJ
    ref[4, 4] = L / (E * Iy)
    ref[5, 5] = L / (E * Iz)
    ref[1, 5] = ref[5, 1] = L ** 2 / (2 * E * Iz)    # F L^2 / 2EI
    ref[2, 4] = ref[4, 2] = -L ** 2 / (2 * E * Iy)
    assert rel_error(Cl, ref) < 1e-12
    assert abs(Cl[0, 0] / ref[0, 0] - 1) < 1e-12
    assert abs(Cl[3, 3] / ref[3, 3] - 1) < 1e-12
    assert abs(Cl[1, 1] / ref[1, 1] - 1) < 1e-12
    assert abs(Cl[1, 5] / ref[1, 5] - 1) < 1e-12


def test_cantilever_round_scalar_formulas():
    """A round bar along x, loaded at the tip: F L^3/3EI, F L^2/2EI, T L/GJ, F L/EA."""
    d, L = 20.0, 300.0
    sec = round_section(d, E_STEEL, G_STEEL)
    C, _ = _cantilever([0, 0, 0], [L, 0, 0], sec, zref=[0, 0, 1])
    I = np.pi * d ** 4 / 64
    A = np.pi * d ** 2 / 4
    F, T = 100.0, 5000.0
    disp = C @ np.array([0, 0, -F, 0, 0, 0])
    assert disp[2] == pytest.approx(-F * L ** 3 / (3 * E_STEEL * I), rel=1e-12)
    assert disp[4] == pytest.approx(F * L ** 2 / (2 * E_STEEL * I), rel=1e-12)
    disp = C @ np.array([0, 0, 0, T, 0, 0])
    assert disp[3] == pytest.approx(T * L / (G_STEEL * 2 * I), rel=1e-12)
    disp = C @ np.array([F, 0, 0, 0, 0, 0])
    assert disp[0] == pytest.approx(F * L / (E_STEEL * A), rel=1e-12)


def test_rect_section_orientation():
    """Local z follows the reference vector: a rectangle b (along y) x h (along z) bends
    with Iy = b h^3/12 under a load along z."""
    b, h, L = 10.0, 30.0, 200.0
    sec = rect_section(b, h, E_STEEL, G_STEEL)
    C, _ = _cantilever([0, 0, 0], [0, L, 0], sec, zref=[1, 0, 0])   # x_l = y, z_l = x
    assert C[0, 0] == pytest.approx(L ** 3 / (3 * E_STEEL * b * h ** 3 / 12), rel=1e-12)
    assert C[2, 2] == pytest.approx(L ** 3 / (3 * E_STEEL * h * b ** 3 / 12), rel=1e-12)


def _tool_map(r):
    """Tip displacement (u, theta) -> displacement of a point at offset r rigidly carried:
    (u + theta x r, theta)."""
    A = np.eye(6)
    A[:3, 3:] = -np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
    return A


def test_rigid_offset_and_joint_springs():
    """Cantilever + rigid offset to a tool point + an R joint spring at the root and a P
    joint spring: C = A C_tip A^T + J K^-1 J^T, J the joints' tool-point twists."""
    sec = round_section(16.0, E_STEEL, G_STEEL)
    p_root = np.array([0.0, 0.0, 0.0])
    p_tip = np.array([250.0, 40.0, -30.0])
    p_tool = np.array([280.0, 90.0, 10.0])
    s_r = np.array([0.0, 0.6, 0.8])
    s_p = np.array([1.0, 0.0, 0.0])
    kr, kp = 3.0e7, 4.0e4
    f = Frame()
    g, n1, n2, n3, tip, tool = (f.node(p_root), f.node(p_root), f.node(p_root),
                                f.node(p_root), f.node(p_tip), f.node(p_tool))
    f.fix(g)
    f.joint(g, n1, "R", axis=s_r, k=kr)
    f.joint(n1, n2, "P", axis=s_p, k=kp)
    f.joint(n2, n3, "weld")
    f.beam(n3, tip, sec, zref=[0, 0, 1])
    f.rigid(tip, tool)
    C = f.compliance(tool)
    Ct, _ = _cantilever(p_root, p_tip, sec, zref=[0, 0, 1])
    A = _tool_map(p_tool - p_tip)
    Jr = np.r_[np.cross(s_r, p_tool - p_root), s_r]
    Jp = np.r_[s_p, 0, 0, 0]
    ref = A @ Ct @ A.T + np.outer(Jr, Jr) / kr + np.outer(Jp, Jp) / kp
    assert rel_error(C, ref) < 1e-10
    assert rel_error(f.compliance(tool, method="lagrange"), ref) < 1e-10


def test_free_joint_is_a_mechanism():
    f = Frame()
    g, n1, tip = f.node([0, 0, 0]), f.node([0, 0, 0]), f.node([100.0, 0, 0])
    f.fix(g)
    f.joint(g, n1, "R", axis=[0, 0, 1])
    f.beam(n1, tip, round_section(10.0, E_STEEL, G_STEEL), zref=[0, 0, 1])
    with pytest.raises(np.linalg.LinAlgError):
        f.compliance(tip)


def test_tripod_truss():
    """Three U-S legs meeting at a node whose rotations are held: the legs carry axial
    force only, the apex translation compliance is (sum_i EA/L_i d_i d_i^T)^-1."""
    sec = round_section(12.0, E_STEEL, G_STEEL)
    apex = np.array([10.0, 20.0, 400.0])
    feet = np.array([[300.0, 0, 0], [-150, 260, 0], [-150, -260, 10]])
    f = Frame()
    top = f.node(apex)
    f.fix(top, translations=False, rotations=True)
    Kt = np.zeros((3, 3))
    for foot in feet:
        g, a, b = f.node(foot), f.node(foot), f.node(apex)
        f.fix(g)
        d = apex - foot
        L = np.linalg.norm(d)
        d /= L
        a1 = np.cross(d, [0, 0, 1.0])
        f.joint(g, a, "U", axis=a1, axis2=np.cross(d, a1))
        f.beam(a, b, sec, zref=a1)
        f.joint(b, top, "S")
        Kt += E_STEEL * sec.A / L * np.outer(d, d)
    C = f.compliance(top)
    assert np.allclose(C[:3, :3], np.linalg.inv(Kt), rtol=1e-11, atol=0)
    assert np.abs(C[3:, :]).max() == 0.0 or np.abs(C[3:, :]).max() < 1e-12 * np.abs(C).max()


# -- FE models of the mechanisms, from their geometry ---------------------------------------
def _rz(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _rx(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _ry(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1.0]])


def _tr(v):
    T = np.eye(4)
    T[:3, 3] = v
    return T


def _zref(x, frame):
    """A beam's local z: the distal frame's z made normal to x, else that frame's x
    (the rule screwerr documents in screwerr/model/elastic.py)."""
    z = frame[:3, 2] - x * np.dot(frame[:3, 2], x)
    return z if np.linalg.norm(z) > 1e-6 else frame[:3, 0]


def fe_serial_arm(table, types, q, tool_xyz, k_joint, sections, cogs=None):
    """FE model of a standard D-H arm at joint values q: (frame, tool node, tool pose).

    table: (theta, d, a, alpha, beta) per joint; types R/P; k_joint: per joint its
    stiffness or None (rigid drive); sections: per joint the Section of the link it moves
    (from its joint's point after the joint's motion to the next joint's point, the last
    to the tool point) or None (rigid link).  Body k is carried by joint k; joint k acts
    about z of the D-H frame before it.  ``cogs`` {k: point (3,) in the post frame of
    joint k}: a node there, rigidly held by the link at the point of its axis nearest to
    it (the beam split in two there); their nodes are ``frame.cog_nodes[k]``.
    """
    f = Frame()
    T = np.eye(4)
    frames = [T]                                  # joint frame (before its motion)
    posts = []                                    # after its motion
    for (th, d, a, al, be), t, qi in zip(table, types, q):
        J = _rz(qi) if t == "R" else _tr([0, 0, qi])
        posts.append(T @ J)
        T = T @ J @ _rz(th) @ _tr([0, 0, d]) @ _tr([a, 0, 0]) @ _rx(al) @ _ry(be)
        frames.append(T)
    tool = T @ _tr(tool_xyz)
    n = len(types)
    parent = f.node(frames[0][:3, 3], "ground")
    f.fix(parent)
    for k in range(n):
        axis, p = frames[k][:3, 2], frames[k][:3, 3]
        child = f.node(p, f"j{k + 1}")
        if k_joint[k] is None:
            f.joint(parent, child, "weld")
        else:
            f.joint(parent, child, types[k], axis=axis, k=k_joint[k],
                    tag=("joint", f"j{k + 1}"))
        start = child
        if types[k] == "P":                        # the slider: rigid from p to the post point
            start = f.node(posts[k][:3, 3])
            f.rigid(child, start)
        distal = frames[k + 1] if k + 1 < n else tool
        p1 = distal[:3, 3]
        L = np.linalg.norm(p1 - posts[k][:3, 3])
        cog = None if cogs is None or k not in cogs else \
            (posts[k] @ np.r_[np.asarray(cogs[k], float), 1.0])[:3]
        if L == 0:
            end = start
            hold = start
        else:
            end = f.node(p1)
            x = (p1 - posts[k][:3, 3]) / L
            a = 0.0 if cog is None else float(np.clip((cog - posts[k][:3, 3]) @ x, 0.0, L))
            hold = start
            if sections[k] is None:
                f.rigid(start, end)
            elif 0.0 < a < L:                       # split at the load's point on the axis
                mid = f.node(posts[k][:3, 3] + a * x)
                f.beam(start, mid, sections[k], _zref(x, distal), tag=("beam", f"j{k + 1}"))
                f.beam(mid, end, sections[k], _zref(x, distal), tag=("beam", f"j{k + 1}"))
                hold = mid
            else:
                f.beam(start, end, sections[k], _zref(x, distal), tag=("beam", f"j{k + 1}"))
                hold = end if a >= L else start
        if cog is not None:
            c = f.node(cog)
            f.rigid(hold, c)
            f.cog_nodes = {**getattr(f, "cog_nodes", {}), k: c}
        parent = end
    if np.linalg.norm(f.xyz[parent] - tool[:3, 3]) > 0:
        t = f.node(tool[:3, 3])
        f.rigid(parent, t)
        parent = t
    return f, parent, tool


def gs_geometry(Rb=400.0, rp=200.0, h=500.0):
    """Base and platform anchors in three pairs about 0, 120, 240 deg (pairs 20 and 100
    deg apart), the platform at height h at home."""
    def ring(radius, spacing):
        c = np.radians(np.repeat([0.0, 120.0, 240.0], 2) + np.tile([-0.5, 0.5], 3) * spacing)
        return np.stack([radius * np.cos(c), radius * np.sin(c), np.zeros(6)], axis=1)
    return ring(Rb, 20.0), ring(rp, 100.0), _tr([0.0, 0.0, h])


def fe_gough_stewart(base, plat, home, X, tool, sec, k_act):
    """FE model at platform pose X (4, 4): per leg a U at the base (axis 1 fixed to the
    base: d_home x z, axis 2 on the leg normal to it and to the leg), the actuator (a
    prismatic spring along the leg), the leg a beam from the U centre to the S centre,
    an S at the platform; the platform rigid.  Returns (frame, tool node)."""
    f = Frame()
    pt = (X @ tool)[:3, 3]
    plat_node = f.node(pt, "tool")
    for i in range(len(base)):
        b = base[i]
        p = X[:3, :3] @ plat[i] + X[:3, 3]
        d_home = (home[:3, :3] @ plat[i] + home[:3, 3]) - b
        a1 = np.cross(d_home, [0.0, 0.0, 1.0])
        d = (p - b) / np.linalg.norm(p - b)
        a2 = np.cross(d, a1)
        g, cyl, rod, top, anchor = (f.node(b), f.node(b), f.node(b), f.node(p), f.node(p))
        f.fix(g)
        f.joint(g, cyl, "U", axis=a1, axis2=a2)
        f.joint(cyl, rod, "P", axis=d, k=k_act, tag=("joint", f"l{i + 1}"))
        f.beam(rod, top, sec, zref=a1, tag=("beam", f"l{i + 1}"))
        f.joint(top, anchor, "S")
        f.rigid(plat_node, anchor)
    return f, plat_node


def test_fe_gough_stewart_legs_are_two_force_members():
    """U-P-S legs carry force along the leg only: K = sum_i k_i w_i w_i^T, w_i the leg's
    line wrench (d_i, (p_i - p_tool) x d_i) and 1/k_i = L_i/EA + 1/k_act."""
    base, plat, home = gs_geometry()
    tool = _tr([10.0, -5.0, 60.0])
    X = _tr([15.0, -10.0, 520.0]) @ _rz(0.1) @ _rx(0.05)
    sec = round_section(30.0, E_STEEL, G_STEEL)
    k_act = 2.0e4
    f, node = fe_gough_stewart(base, plat, home, X, tool, sec, k_act)
    C = f.compliance(node)
    pt = (X @ tool)[:3, 3]
    K = np.zeros((6, 6))
    for b, pp in zip(base, plat):
        p = X[:3, :3] @ pp + X[:3, 3]
        L = np.linalg.norm(p - b)
        d = (p - b) / L
        w = np.r_[d, np.cross(p - pt, d)]
        K += np.outer(w, w) / (L / (E_STEEL * sec.A) + 1.0 / k_act)
    assert rel_error(C, np.linalg.inv(K)) < 1e-9


def fe_rupu(R, r, ls, height, X, tool, sec_swing, sec_link, k_swing, k_extend,
            base_angles=(0, 120, 240), platform_angles=(0, 120, 240)):
    """FE model of the 3-RUPU (C-A chain) at platform pose X, from its geometry.

    Per limb: the swing R about z at O_i = R u_i with a torsion spring (its drive); the
    swing link, a beam O_i -> B_i (B_i = O_i + ls x_sw, x_sw the horizontal direction
    from O_i to the platform anchor: the linkage plane is vertical and holds P_i); a U
    at B_i (pin 1 on the swing link, normal to the linkage plane; pin 2 on the
    extendible link, along it); the extendible link's drive, a prismatic spring along
    it; the link, a beam B_i -> P_i; a U at P_i (pin 2 on the platform: its home
    direction d x n carried by the platform rotation; pin 1 on the link, normal to the
    link and to pin 2).  Beam z axes: vertical for the swing link, pin 1 at P_i for the
    extendible link (screwerr's rule: the distal slot frame's z).  Returns (frame, tool
    node).
    """
    ez = np.array([0.0, 0.0, 1.0])
    f = Frame()
    pt = (X @ tool)[:3, 3]
    plat_node = f.node(pt, "tool")
    for i, (ab, ap) in enumerate(zip(np.radians(base_angles), np.radians(platform_angles))):
        c = f"c{i + 1}"
        u = np.array([np.cos(ab), np.sin(ab), 0.0])
        up = np.array([np.cos(ap), np.sin(ap), 0.0])
        O = R * u
        # home geometry: the platform pin's direction in the platform frame
        B0 = O - ls * u
        P0 = np.array([0, 0, height]) + r * up
        d0 = (P0 - B0) / np.linalg.norm(P0 - B0)
        n0 = np.cross(ez, -u)
        a2_plat = np.cross(d0, n0)                 # platform frame = base axes at home
        # the pose
        P = X[:3, :3] @ (r * up) + X[:3, 3]
        h = P - O
        h[2] = 0.0
        x_sw = h / np.linalg.norm(h)
        B = O + ls * x_sw
        n = np.cross(ez, x_sw)
        d = (P - B) / np.linalg.norm(P - B)
        p2 = X[:3, :3] @ a2_plat
        p1 = np.cross(d, p2)
        p1 /= np.linalg.norm(p1)
        g, s0, s1, e0, e1, e2, q = (f.node(O), f.node(O), f.node(B), f.node(B), f.node(B),
                                    f.node(P), f.node(P))
        f.fix(g)
        f.joint(g, s0, "R", axis=ez, k=k_swing, tag=("joint", f"{c}.swing"))
        f.beam(s0, s1, sec_swing, zref=ez, tag=("beam", f"{c}.swing"))
        f.joint(s1, e0, "U", axis=n, axis2=d)
        f.joint(e0, e1, "P", axis=d, k=k_extend, tag=("joint", f"{c}.extend"))
        f.beam(e1, e2, sec_link, zref=p1, tag=("beam", f"{c}.link"))
        f.joint(e2, q, "U", axis=p1, axis2=p2)
        f.rigid(plat_node, q)
    return f, plat_node


PUMA5 = [  # theta, d, a, alpha, beta (mm, rad): PUMA 560
    (0.0, 0.0, 0.0, np.pi / 2, 0.0),
    (0.0, 0.0, 431.8, 0.0, 0.0),
    (0.0, 150.05, 20.32, -np.pi / 2, 0.0),
    (0.0, 431.8, 0.0, np.pi / 2, 0.0),
    (0.0, 0.0, 0.0, -np.pi / 2, 0.0),
    (0.0, 0.0, 0.0, 0.0, 0.0),
]
RPR = [  # a 3-joint R-P-R arm with a Hayati beta, every link of non-zero length
    (0.3, 120.0, 250.0, np.pi / 2, 0.0),
    (0.0, 180.0, 40.0, -np.pi / 2, 0.0),
    (-0.2, 60.0, 200.0, 0.4, 0.05),
]


def hand_serial(table, types, q, tool_xyz, k_joint, sections):
    """The series sum by hand: joints (axis screws at the tool point) / k, plus every
    beam's cantilever compliance (local axes: x along the link, z the distal frame's z
    made normal to x) carried to the tool point by the rigid offset."""
    T = np.eye(4)
    frames, posts = [T], []
    for (th, d, a, al, be), t, qi in zip(table, types, q):
        J = _rz(qi) if t == "R" else _tr([0, 0, qi])
        posts.append(T @ J)
        T = T @ J @ _rz(th) @ _tr([0, 0, d]) @ _tr([a, 0, 0]) @ _rx(al) @ _ry(be)
        frames.append(T)
    tool = T @ _tr(tool_xyz)
    pt = tool[:3, 3]
    C = np.zeros((6, 6))
    n = len(types)
    for k in range(n):
        s, p = frames[k][:3, 2], frames[k][:3, 3]
        if k_joint[k] is not None:
            J = np.r_[np.cross(s, pt - p), s] if types[k] == "R" else np.r_[s, 0, 0, 0]
            C += np.outer(J, J) / k_joint[k]
        distal = frames[k + 1] if k + 1 < n else tool
        p0, p1 = posts[k][:3, 3], distal[:3, 3]
        L = np.linalg.norm(p1 - p0)
        if sections[k] is None or L == 0:
            continue
        x = (p1 - p0) / L
        z = _zref(x, distal)
        z /= np.linalg.norm(z)
        Rl = np.column_stack([x, np.cross(z, x), z])
        E, G, A_, Iy, Iz, J_ = (sections[k].E, sections[k].G, sections[k].A, sections[k].Iy,
                                sections[k].Iz, sections[k].J)
        Cl = np.zeros((6, 6))
        Cl[0, 0], Cl[3, 3] = L / (E * A_), L / (G * J_)
        Cl[1, 1], Cl[5, 5] = L ** 3 / (3 * E * Iz), L / (E * Iz)
        Cl[1, 5] = Cl[5, 1] = L ** 2 / (2 * E * Iz)
        Cl[2, 2], Cl[4, 4] = L ** 3 / (3 * E * Iy), L / (E * Iy)
        Cl[2, 4] = Cl[4, 2] = -L ** 2 / (2 * E * Iy)
        A = _tool_map(pt - p1) @ _blk(Rl)
        C += A @ Cl @ A.T
    return C


@pytest.mark.parametrize("arm", ["puma", "rpr"])
def test_fe_serial_arm_vs_hand_sum(arm):
    """The FE serial arm (joints as constraints, links as beams) equals the series sum
    worked by hand, with round and rectangular sections."""
    rng = np.random.default_rng(3)
    if arm == "puma":
        table, types, tool_xyz = PUMA5, ["R"] * 6, [20.0, 10.0, 60.0]
        k = [2e8, 1.5e8, None, 4e7, 3e7, 2e7]
    else:
        table, types, tool_xyz = RPR, ["R", "P", "R"], [30.0, -20.0, 50.0]
        k = [1e8, 5e4, 3e7]
    n = len(types)
    secs = [round_section(40.0, E_STEEL, G_STEEL) if i % 2 else
            rect_section(30.0, 50.0, E_STEEL, G_STEEL) for i in range(n)]
    secs[1] = None if arm == "puma" else secs[1]
    for _ in range(3):
        q = rng.uniform(-1.5, 1.5, n)
        if arm == "rpr":
            q[1] = rng.uniform(0, 100)
        f, node, _ = fe_serial_arm(table, types, q, tool_xyz, k, secs)
        C = f.compliance(node)
        ref = hand_serial(table, types, q, tool_xyz, k, secs)
        assert rel_error(C, ref) < 1e-10


def fe_delta(R, r, La, Lb, a, X, tool, sec_arm, sec_rod, k_act):
    """FE model of a Delta (a1 = a2 = a: parallelograms) at platform pose X (a pure
    translation), from its geometry: per chain a pivot R about the arm axis (-t) with a
    torsion spring (the drive), the arm a beam from the pivot to its end at La, rigid
    offsets +-a t to the elbow balls, two rods as beams between the balls (a U at the
    elbow holding only the rod's idle spin, an S at the platform), a rigid platform.
    The arm angle is solved here from |ball - elbow| = Lb.  Returns (frame, tool node)."""
    ez = np.array([0.0, 0.0, 1.0])
    c = X[:3, 3]
    f = Frame()
    plat_node = f.node((X @ tool)[:3, 3], "tool")
    for i in range(3):
        phi = 2 * np.pi * i / 3
        u = np.array([np.cos(phi), np.sin(phi), 0.0])
        t = np.array([-np.sin(phi), np.cos(phi), 0.0])
        Q = c + r * u - R * u
        A, B = Q @ u, Q @ ez
        D = (Q @ Q + La ** 2 - Lb ** 2) / (2 * La)
        th = np.arctan2(B, A) - np.arccos(D / np.hypot(A, B))
        arm = np.cos(th) * u + np.sin(th) * ez
        pivot, end = R * u, R * u + La * arm
        g, a0, a1 = f.node(pivot), f.node(pivot), f.node(end)
        f.fix(g)
        f.joint(g, a0, "R", axis=-t, k=k_act, tag=("joint", f"c{i + 1}"))
        f.beam(a0, a1, sec_arm, zref=-t, tag=("beam", f"c{i + 1}.arm"))
        for rodk, sgn in ((1, 1.0), (2, -1.0)):
            elbow = end + sgn * a * t
            ball = c + r * u + sgn * a * t
            assert abs(np.linalg.norm(ball - elbow) - Lb) < 1e-9 * Lb
            d = (ball - elbow) / Lb
            e, r0, r1, pk = f.node(elbow), f.node(elbow), f.node(ball), f.node(ball)
            f.rigid(a1, e)
            n1 = np.cross(d, t)
            f.joint(e, r0, "U", axis=n1, axis2=np.cross(d, n1))
            f.beam(r0, r1, sec_rod, zref=n1, tag=("beam", f"c{i + 1}.rod{rodk}"))
            f.joint(r1, pk, "S")
            f.rigid(plat_node, pk)
    return f, plat_node


# -- screwerr against the FE model -----------------------------------------------------------
TOL = 1e-9


def _props(s):
    return dict(E=s.E, G=s.G, A=s.A, Iy=s.Iy, Iz=s.Iz, J=s.J)


def _poses(rng, P, z0, dt, dr, rotate=True):
    Xs = []
    for _ in range(P):
        X = _tr([*rng.uniform(-dt, dt, 2), z0 + rng.uniform(-dt, dt)])
        if rotate:
            X = X @ _rz(rng.uniform(-dr, dr)) @ _rx(rng.uniform(-dr, dr)) @ _ry(
                rng.uniform(-dr, dr))
        Xs.append(X)
    return np.stack(Xs)


def _parallel_compliance(mech, X, els):
    """screwerr's compliance along the nominal poses X (the propagator's entry point)."""
    from screwerr.propagation.closure import ParallelPropagator
    from screwerr.propagation.compliance import compliance

    return compliance(ParallelPropagator(mech, [], X), els)


def _compare(comp, els, p, f, node, rng, n_loads=3):
    """screwerr's C at pose p against the FE compliance of (f, node), and each element's
    share of the compliance work w^T C w (screwerr: (D_e w)^T c_e (D_e w)) against the
    FE element's u_e^T K_e u_e under the same tool wrench, for random wrenches."""
    from screwerr.model.elastic import JointElement

    U = f.influence(node)
    Cf = U[f.dofs(node)]
    err = rel_error(comp.C[p], Cf)
    assert err < TOL, f"pose {p}: C differs from the FE compliance by {err:.3g} (relative)"
    assert np.allclose(sum(T[p] @ c[p] @ D[p] for T, c, D in zip(comp.T, comp.c, comp.D)),
                       comp.C[p], rtol=0, atol=1e-12 * np.abs(comp.C[p]).max())
    lc = f.length_scale()
    tags = [("joint" if isinstance(e, JointElement) else "beam", e.name) for e in els]
    for _ in range(n_loads):
        w = np.r_[rng.normal(size=3) * 100.0, rng.normal(size=3) * 100.0 * lc]
        fe = f.work(U @ w)
        sw = comp.work(np.broadcast_to(w, (comp.n_poses, 6)))[p]
        total = w @ Cf @ w
        assert set(fe) - {None} <= set(tags)      # zero-length links: no FE element
        for tag, share in zip(tags, sw):
            assert abs(share - fe.get(tag, 0.0)) < TOL * total, (p, tag, share, fe.get(tag))


def _dh_arm(arm, sec, beam_links, k, n_poses, seed):
    """A D-H arm of test: (table, types, tool_xyz, chain, elements, q (n_poses, n)) with
    the links ``beam_links`` as beams of ``sec`` and joint springs ``k`` (None: rigid)."""
    from types import SimpleNamespace as NS

    from screwerr.model.elastic import serial_elements
    from screwerr.model.mechanisms.serial import from_dh

    if arm == "puma":
        table, types, tool_xyz = PUMA5, ["R"] * 6, [20.0, 10.0, 60.0]
    else:
        table, types, tool_xyz = RPR, ["R", "P", "R"], [30.0, -20.0, 50.0]
    n = len(types)
    joints = [NS(name=f"j{i + 1}", type=ty, theta=row[0], d=row[1], a=row[2], alpha=row[3],
                 beta=row[4]) for i, (row, ty) in enumerate(zip(table, types))]
    chain = from_dh(joints, tool=NS(xyz=tool_xyz, rpy=[0.0, 0.0, 0.0]))
    els = serial_elements(chain, joints={f"j{i + 1}": k[i] for i in range(n) if k[i]},
                          beams=[(beam_links, _props(sec), "compliance.beams[0]")])
    rng = np.random.default_rng(seed)
    q = rng.uniform(-1.5, 1.5, (n_poses, n))
    if arm == "rpr":
        q[:, 1] = rng.uniform(0.0, 100.0, n_poses)
    return table, types, tool_xyz, chain, els, q, rng


@pytest.mark.parametrize("arm", ["puma", "rpr"])
@pytest.mark.parametrize("shape", ["round", "rect"])
def test_serial_arm_matches_fe(arm, shape):
    """A D-H arm, links as beams (some rigid) and joint springs (some rigid), at several
    configurations: screwerr's C equals the FE compliance."""
    from screwerr.propagation.compliance import serial_compliance

    if arm == "puma":
        k = [2e8, 1.5e8, None, 4e7, 3e7, 2e7]
        beam_links = ["j1", "j3", "j4", "j5", "j6"]          # j2's link rigid
    else:
        k = [1e8, 5e4, 3e7]
        beam_links = ["j1", "j2", "j3"]
    n = len(k)
    sec = (round_section(40.0, E_STEEL, G_STEEL) if shape == "round"
           else rect_section(30.0, 50.0, E_STEEL, G_STEEL, J=6.1e4))
    table, types, tool_xyz, chain, els, q, rng = _dh_arm(arm, sec, beam_links, k, 5, 11)
    comp = serial_compliance(chain, q, els)
    secs = [sec if f"j{i + 1}" in beam_links else None for i in range(n)]
    for p in range(q.shape[0]):
        f, node, tool = fe_serial_arm(table, types, q[p], tool_xyz, k, secs)
        assert np.allclose(tool, chain.forward(q[p:p + 1])[0], rtol=0, atol=1e-9)
        _compare(comp, els, p, f, node, rng)


def test_gough_stewart_matches_fe():
    """Gough-Stewart, legs as beams (U at the base, S at the platform), axial actuator
    stiffness, rigid platform, at several platform poses."""
    from screwerr.model.elastic import parallel_elements
    from screwerr.model.mechanisms.limbs import gough_stewart

    base, plat, home = gs_geometry()
    tool = _tr([10.0, -5.0, 60.0])
    mech = gough_stewart(base, plat, home, tool=tool)
    X = _poses(np.random.default_rng(5), 4, 500.0, 30.0, 0.1)
    sec, k_act = round_section(30.0, E_STEEL, G_STEEL), 2.0e4
    els = parallel_elements(mech, actuators={"all": k_act},
                            beams=[("all", _props(sec), "compliance.beams[0]")])
    comp = _parallel_compliance(mech, X, els)
    rng = np.random.default_rng(6)
    for p in range(X.shape[0]):
        f, node = fe_gough_stewart(base, plat, home, X[p], tool, sec, k_act)
        _compare(comp, els, p, f, node, rng)


@pytest.mark.parametrize("shape", ["round", "rect"])
def test_rupu_matches_fe(shape):
    """3-RUPU (C-A chain; seed 002's proportions): swing links and extendible links as
    beams, swing and extension drive stiffness, at the home pose and tilted poses."""
    from screwerr.model.elastic import parallel_elements
    from screwerr.model.mechanisms.limbs import rupu

    R, r, ls, h = 150.0, 50.0, 50.0, 200.0
    tool = _tr([5.0, 3.0, 40.0])
    mech = rupu(R, r, ls, h, tool=tool)
    X = np.concatenate([_tr([0.0, 0.0, h])[None],
                        _poses(np.random.default_rng(7), 4, h, 15.0, 0.08)])
    if shape == "round":
        s_sw = round_section(20.0, E_STEEL, G_STEEL)
        s_ln = round_section(16.0, E_STEEL, G_STEEL)
    else:
        s_sw = rect_section(12.0, 25.0, E_STEEL, G_STEEL, J=3.0e3)
        s_ln = rect_section(10.0, 18.0, E_STEEL, G_STEEL, J=1.9e3)
    k_sw, k_ex = 3.0e7, 4.0e4
    acts = {**{f"c{i}.swing": k_sw for i in (1, 2, 3)},
            **{f"c{i}.extend": k_ex for i in (1, 2, 3)}}
    beams = [([f"c{i}.swing" for i in (1, 2, 3)], _props(s_sw), "compliance.beams[0]"),
             ([f"c{i}.link" for i in (1, 2, 3)], _props(s_ln), "compliance.beams[1]")]
    els = parallel_elements(mech, actuators=acts, beams=beams)
    comp = _parallel_compliance(mech, X, els)
    rng = np.random.default_rng(8)
    for p in range(X.shape[0]):
        f, node = fe_rupu(R, r, ls, h, X[p], tool, s_sw, s_ln, k_sw, k_ex)
        _compare(comp, els, p, f, node, rng)


def test_delta_matches_fe():
    """Delta: each arm beam and drive shared by the two rods of its parallelogram (the
    shared-element path), rods as beams, at several platform positions."""
    from screwerr.model.elastic import parallel_elements
    from screwerr.model.mechanisms.limbs import delta

    R, r, La, Lb, a = 200.0, 60.0, 300.0, 800.0, 40.0
    tool = _tr([0.0, 0.0, -50.0])
    mech = delta(R, r, La, Lb, a, a, tool=tool)
    z0 = mech.description["z_home"]
    X = _poses(np.random.default_rng(9), 4, z0, 60.0, 0.0, rotate=False)
    s_arm = rect_section(20.0, 40.0, E_STEEL, G_STEEL, J=7.0e4)
    s_rod = round_section(10.0, E_STEEL, G_STEEL)
    k_act = 5.0e7
    beams = [([f"c{i}.arm" for i in (1, 2, 3)], _props(s_arm), "compliance.beams[0]"),
             ([f"c{i}.rod{k}" for i in (1, 2, 3) for k in (1, 2)], _props(s_rod),
              "compliance.beams[1]")]
    els = parallel_elements(mech, actuators={"all": k_act}, beams=beams)
    comp = _parallel_compliance(mech, X, els)
    rng = np.random.default_rng(10)
    for p in range(X.shape[0]):
        f, node = fe_delta(R, r, La, Lb, a, X[p], tool, s_arm, s_rod, k_act)
        _compare(comp, els, p, f, node, rng)


@pytest.mark.parametrize("arm", ["puma", "rpr"])
def test_serial_link_weights_deflect_the_tool_as_fe(arm):
    """Link masses on a D-H arm of beams and joint springs: the tool deflection under the
    links' weights (serial_body_deflection) equals the FE model's, each link's weight a
    load at its cog node (the beam split there), by reciprocity the tool's rows of the
    influence of that node."""
    from screwerr.propagation import loads as ld
    from screwerr.propagation.compliance import serial_body_deflection

    if arm == "puma":
        k = [2e8, 1.5e8, None, 4e7, 3e7, 2e7]
        beam_links = ["j1", "j2", "j3", "j4", "j6"]
    else:
        k = [1e8, 5e4, 3e7]
        beam_links = ["j1", "j2", "j3"]
    n = len(k)
    sec = round_section(40.0, E_STEEL, G_STEEL)
    table, types, tool_xyz, chain, els, q, rng = _dh_arm(arm, sec, beam_links, k, 4, 5)
    # every link's mass, its cog somewhere off the axis (post frame of its joint)
    cogs = {i: rng.uniform(-40.0, 200.0, 3) for i in range(n)}
    links = {f"j{i + 1}": {"mass": 3.0 + i, "cog": cogs[i]} for i in range(n)}
    bodies = ld.serial_link_wrenches(chain, q, links=links)
    d = serial_body_deflection(chain, q, els, bodies)
    secs = [sec if f"j{i + 1}" in beam_links else None for i in range(n)]
    for p in range(q.shape[0]):
        f, node, _tool = fe_serial_arm(table, types, q[p], tool_xyz, k, secs, cogs=cogs)
        want = np.zeros(6)
        for (kk, W, pc) in bodies:
            cn = f.cog_nodes[kk]
            assert np.allclose(f.xyz[cn], pc[p], atol=1e-9)
            force = W[p, 3:]
            moment = W[p, :3] - np.cross(pc[p], force)     # about the cog
            want += f.influence(cn)[f.dofs(node)] @ np.r_[force, moment]
        scale = np.abs(want).max()
        assert scale > 0
        np.testing.assert_allclose(d[p], want, rtol=0, atol=1e-9 * scale)
