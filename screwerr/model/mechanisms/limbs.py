"""Parallel mechanisms: a base, a platform and limbs of R, P, U and S joints (MODEL.md 2.2).

Every limb is a serial chain in the canonical form of :mod:`.serial`, from the base frame
to the *platform frame*:

    T_i(q_i) = F_0 J_1(q_1) F_1 ... J_n(q_n) F_n,

with every joint an ``Rz(q)`` or ``Tz(q)`` in its joint frame; a U joint is two R joints
at one point, an S joint three (about the x, y, z axes of an aligned frame, identity at
q = 0).  With the platform at pose ``X`` all limbs close, ``T_i(q_i) = X`` (for a
*spherical* platform, which turns about a fixed centre, the rotations only).  Some
joints are actuated; limbs may share an actuator (the two rods of a Delta parallelogram
hang from one arm).

Limbs are built by :class:`LimbBuilder` from frames at a *home* configuration (world
coordinates, joints at their home values), so front-ends (``delta``, ``gough-stewart``,
``rupu``, ``spherical2``) and the generic YAML form are all geometry written once.
Error *sites* are named slots in a limb; every site is a frame in which a virtual screw
``(w, v)`` is inserted: everything distal to it (towards the platform) is displaced.

A limb that reads ``[one actuated R] - point joint (U or S) - [one actuated P] - S`` with
rigid links between, and at most one of the two actuators, is a **distance limb**: the closure reduces to one equation, the
distance between the two joint centres (the rod or leg length), which the fast Newton
kernel solves (see :mod:`screwerr.propagation.closure`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from screwerr.maths import lie
from screwerr.model.mechanisms.serial import SerialChain, Slot


def frame_z(axis, point=(0.0, 0.0, 0.0), x_hint=None) -> np.ndarray:
    """A frame (4, 4) with z along ``axis`` at ``point``; x from ``x_hint`` (or the base
    axis least aligned with z), orthogonalised."""
    z = np.asarray(axis, float)
    z = z / np.linalg.norm(z)
    if x_hint is None or np.linalg.norm(np.cross(z, x_hint)) < 1e-9:
        x_hint = np.eye(3)[int(np.argmin(np.abs(z)))]
    x = np.asarray(x_hint, float) - z * (np.dot(x_hint, z))
    x /= np.linalg.norm(x)
    H = np.eye(4)
    H[:3, 0], H[:3, 1], H[:3, 2], H[:3, 3] = x, np.cross(z, x), z, point
    return H


def frame_axes(R, point) -> np.ndarray:
    H = np.eye(4)
    H[:3, :3], H[:3, 3] = np.asarray(R, float), point
    return H


_QX = lie.rot_y(np.pi / 2)       # maps z to x
_QY = lie.rot_x(-np.pi / 2)      # maps z to y


@dataclass
class JointGroup:
    """A user-level joint: ``kind`` R, P, U or S, its chain joint indexes and centre."""

    name: str
    kind: str
    index: list[int]
    actuator: str | None = None


@dataclass
class Limb:
    """One limb: the chain, its joints as the user names them, and its error sites.

    actuated: chain joint index -> actuator name; home_q: (n,) joint values at home.
    sites: name -> Slot in ``chain.pieces``.
    """

    name: str
    chain: SerialChain
    groups: list[JointGroup]
    actuated: dict[int, str]
    home_q: np.ndarray
    sites: dict[str, Slot]

    @property
    def passive(self) -> list[int]:
        return [k for k in range(self.chain.n_joints) if k not in self.actuated]

    def group(self, name: str) -> JointGroup:
        for g in self.groups:
            if g.name == name:
                return g
        raise KeyError(name)

    def distance_form(self) -> dict | None:
        """The distance reduction of this limb, or None.

        Returns ``{"R": k or None, "point": group, "P": k or None, "S": group}`` when the
        limb reads [actuated R] - U|S - [actuated P] - S with nothing else between and
        at most one of the two actuators.
        """
        gs = self.groups
        i = 0
        out = {"R": None, "P": None}
        if i < len(gs) and gs[i].kind == "R" and gs[i].actuator is not None:
            out["R"] = gs[i].index[0]
            i += 1
        if i >= len(gs) or gs[i].kind not in ("U", "S") or gs[i].actuator is not None:
            return None
        out["point"] = gs[i]
        i += 1
        if i < len(gs) and gs[i].kind == "P" and gs[i].actuator is not None:
            if out["R"] is not None:
                return None         # two actuators, one distance: not a distance limb
            out["P"] = gs[i].index[0]
            i += 1
        if i != len(gs) - 1 or gs[i].kind != "S":
            return None
        out["S"] = gs[i]
        return out


class LimbBuilder:
    """Builds a limb from world frames at home.

    The builder tracks the current frame (world, at home); ``goto(H)`` appends the fixed
    piece that reaches world frame ``H``; ``site(name)`` names the slot at the current
    frame; joints act about the current frame's z axis.
    """

    def __init__(self, name: str) -> None:
        self.name = name
        self.pieces: list[list[np.ndarray]] = [[]]
        self.types: list[str] = []
        self.jnames: list[str] = []
        self.slots: list[dict[str, Slot]] = []
        self.home: list[float] = []
        self.actuated: dict[int, str] = {}
        self.groups: list[JointGroup] = []
        self.sites: dict[str, Slot] = {}
        self.current = np.eye(4)

    def goto(self, H) -> "LimbBuilder":
        H = np.asarray(H, float)
        self.piece(lie.inverse(self.current) @ H)
        return self

    def piece(self, A) -> "LimbBuilder":
        A = np.asarray(A, float)
        if not np.allclose(A, np.eye(4), rtol=0, atol=0):
            self.pieces[-1].append(A)
        self.current = self.current @ A
        return self

    def site(self, name: str) -> "LimbBuilder":
        self.sites[name] = Slot(len(self.pieces) - 1, len(self.pieces[-1]))
        return self

    def _joint(self, jtype: str, name: str, home: float, actuator: str | None) -> int:
        k = len(self.types)
        self.slots.append({"pre": Slot(k, len(self.pieces[k])), "post": Slot(k + 1, 0)})
        self.types.append(jtype)
        self.jnames.append(name)
        self.home.append(float(home))
        self.pieces.append([])
        if actuator is not None:
            self.actuated[k] = actuator
        J = lie.rot_z(home) if jtype == "R" else lie.trans_z(home)
        self.current = self.current @ J
        return k

    def revolute(self, name: str, home: float = 0.0, actuator: str | None = None) -> int:
        k = self._joint("R", name, home, actuator)
        self.groups.append(JointGroup(name, "R", [k], actuator))
        return k

    def prismatic(self, name: str, home: float = 0.0, actuator: str | None = None) -> int:
        k = self._joint("P", name, home, actuator)
        self.groups.append(JointGroup(name, "P", [k], actuator))
        return k

    def universal(self, name: str, axis1, axis2) -> list[int]:
        """Two R joints at the current origin, axes (world, at home) ``axis1`` then
        ``axis2``; the frame orientation is unchanged after it at home. Each pin's frame
        has z along the pin and x along the other pin (at home): the zero of a pin
        clearance's ``phi``, one rule for every limb."""
        R = self.current[:3, :3]
        a1 = R.T @ np.asarray(axis1, float)
        a2 = R.T @ np.asarray(axis2, float)
        A1, A2 = frame_z(a1, x_hint=a2)[:3, :3], frame_z(a2, x_hint=a1)[:3, :3]
        self.piece(frame_axes(A1, (0, 0, 0)))
        k1 = self._joint("R", f"{name}.1", 0.0, None)
        self.piece(frame_axes(A1.T @ A2, (0, 0, 0)))
        k2 = self._joint("R", f"{name}.2", 0.0, None)
        self.piece(frame_axes(A2.T, (0, 0, 0)))
        self.groups.append(JointGroup(name, "U", [k1, k2]))
        return [k1, k2]

    def spherical(self, name: str, spin_axis=None) -> list[int]:
        """Three R joints at the current origin, about x, y, z of a frame whose z is
        ``spin_axis`` (world, at home; default the current z).  Identity at q = 0, the
        three-angle form is singular only 90 deg away from home about the middle axis."""
        R = self.current[:3, :3]
        z = R.T @ np.asarray(spin_axis, float) if spin_axis is not None else np.eye(3)[2]
        A = frame_z(z)[:3, :3]
        self.piece(frame_axes(A @ _QX[:3, :3], (0, 0, 0)))
        k1 = self._joint("R", f"{name}.x", 0.0, None)
        self.piece(frame_axes(_QX[:3, :3].T @ _QY[:3, :3], (0, 0, 0)))
        k2 = self._joint("R", f"{name}.y", 0.0, None)
        self.piece(frame_axes(_QY[:3, :3].T, (0, 0, 0)))
        k3 = self._joint("R", f"{name}.z", 0.0, None)
        self.piece(frame_axes(A.T, (0, 0, 0)))
        self.groups.append(JointGroup(name, "S", [k1, k2, k3]))
        return [k1, k2, k3]

    def build(self, platform_home) -> Limb:
        """Close the limb at the platform frame (world pose at home, (4, 4))."""
        self.goto(platform_home)
        chain = SerialChain(list(self.jnames), list(self.types),
                            [list(p) for p in self.pieces], list(self.slots),
                            convention="limb")
        return Limb(self.name, chain, list(self.groups), dict(self.actuated),
                    np.array(self.home), dict(self.sites))


# -- error sites ----------------------------------------------------------------------------
@dataclass(frozen=True)
class Target:
    """Where one coordinate of an error source acts: limb index, slot, unit screw."""

    limb: int
    slot: Slot
    xi: np.ndarray


@dataclass(frozen=True)
class LinkSite:
    """Where a link (a body between two joints) lies in one limb: from the ``proximal``
    slot's origin to the ``distal`` slot's origin (MODEL.md 6; beams, link masses)."""

    limb: int
    proximal: Slot
    distal: Slot


@dataclass
class SiteParam:
    """A structural parameter a user can tolerance: quantity kind and its targets."""

    kind: str                    # "length" | "angle"
    targets: list[Target]


@dataclass
class ParallelMechanism:
    """A parallel mechanism (see the module docstring).

    kind: the front-end; limbs; actuators: names in order, with types R/P; tool: (4, 4)
    in the platform frame; home: platform pose at home (4, 4); spherical: the platform
    turns about ``centre`` (base frame, mm) and only rotations close.

    Catalogues of error sites, by the selector a tolerance entry uses:
    ``structural[selector][name][param] -> SiteParam``; ``actuation[name] -> targets``
    (unit screws of the actuated joint's variable); ``revolute[name] -> targets``
    (the slot of the joint frame, z along the axis, where clearance acts);
    ``balls[name] -> target`` (the slot at the ball centre); ``links[name] ->``
    :class:`LinkSite` per limb carrying the link (a Delta arm: one per rod).
    """

    kind: str
    limbs: list[Limb]
    actuators: list[str]
    actuator_types: list[str]
    tool: np.ndarray
    home: np.ndarray
    spherical: bool = False
    centre: np.ndarray = field(default_factory=lambda: np.zeros(3))
    structural: dict[str, dict[str, dict[str, SiteParam]]] = field(default_factory=dict)
    actuation: dict[str, list[Target]] = field(default_factory=dict)
    revolute: dict[str, list[Target]] = field(default_factory=dict)
    balls: dict[str, Target] = field(default_factory=dict)
    description: dict = field(default_factory=dict)
    pose_from_tool: object = None      # callable tool points (P, 3) -> platform poses
    links: dict[str, list[LinkSite]] = field(default_factory=dict)

    @property
    def dof(self) -> int:
        return len(self.actuators)

    def limb_forms(self) -> list[dict | None]:
        """Per limb its distance reduction, or None (every limb of a spherical
        platform: only its rotations close)."""
        return [None if self.spherical else limb.distance_form() for limb in self.limbs]

    def distance_forms(self) -> list[dict] | None:
        """The distance reduction of every limb, or None when one limb has none."""
        forms = self.limb_forms()
        return None if any(f is None for f in forms) else forms


def _unit(i: int) -> np.ndarray:
    v = np.zeros(6)
    v[i] = 1.0
    return v


SCREW6 = {n: _unit(i) for i, n in enumerate(("wx", "wy", "wz", "vx", "vy", "vz"))}


def _register_actuators(mech_limbs: list[Limb]) -> tuple[list[str], list[str],
                                                        dict[str, list[Target]]]:
    names, types, act = [], [], {}
    for i, limb in enumerate(mech_limbs):
        for k, a in sorted(limb.actuated.items()):
            jt = limb.chain.joint_types[k]
            if a not in names:
                names.append(a)
                types.append(jt)
                act[a] = []
            elif types[names.index(a)] != jt:
                raise ValueError(f"actuator {a} drives an R and a P joint")
            act[a].append(Target(i, limb.chain.slots[k]["post"],
                                 SCREW6["wz" if jt == "R" else "vz"]))
    return names, types, act


def _clearance_sites(limbs: list[Limb]) -> dict[str, list[Target]]:
    """Revolute clearance of every R joint (U joints: each pin): the first joint of a
    group at its ``pre`` slot (fixed to the parent), a U's second pin at its ``post``
    slot (fixed to the child: at first order the same play, and it keeps distance limbs
    exact).  The slot frame's z is the joint axis."""
    out: dict[str, list[Target]] = {}
    for i, limb in enumerate(limbs):
        for g in limb.groups:
            if g.kind == "R":
                out[f"{limb.name}.{g.name}"] = [Target(i, limb.chain.slots[g.index[0]]["pre"],
                                                       np.zeros(6))]
            elif g.kind == "U":
                out[f"{limb.name}.{g.name}.1"] = [
                    Target(i, limb.chain.slots[g.index[0]]["pre"], np.zeros(6))]
                out[f"{limb.name}.{g.name}.2"] = [
                    Target(i, limb.chain.slots[g.index[1]]["post"], np.zeros(6))]
    return out


def assemble(kind: str, limbs: list[Limb], *, tool=None, home=None, spherical=False,
             centre=None, structural=None, balls=None, description=None,
             pose_from_tool=None) -> ParallelMechanism:
    names, types, act = _register_actuators(limbs)
    return ParallelMechanism(
        kind, limbs, names, types,
        np.eye(4) if tool is None else np.asarray(tool, float),
        np.eye(4) if home is None else np.asarray(home, float),
        spherical, np.zeros(3) if centre is None else np.asarray(centre, float),
        structural or {}, act, _clearance_sites(limbs), balls or {}, description or {},
        pose_from_tool)


def _add(table: dict, selector: str, name: str, param: str, kind: str,
         target: Target) -> None:
    sp = table.setdefault(selector, {}).setdefault(name, {}).setdefault(
        param, SiteParam(kind, []))
    sp.targets.append(target)


# -- Delta ------------------------------------------------------------------------------------
def delta(R: float, r: float, La: float, Lb: float, a1: float, a2: float, *,
          tool=None) -> ParallelMechanism:
    """Delta robot, 3 x (actuated arm + parallelogram of two S-S rods) (SPEC.md frames).

    Six limbs ``c<i>.rod<k>``: arm R joint (actuator ``c<i>``, angle from the base plane,
    positive towards +z), elbow ball, rod, platform ball.  Home: arms horizontal, the
    platform centred at ``z_home = sqrt(Lb^2 - (R + La - r)^2 - (a1 - a2)^2)``.
    Links: ``c<i>.arm`` (pivot -> arm end, shared by both rods), ``c<i>.rod<k>``.
    """
    h2 = Lb ** 2 - (R + La - r) ** 2 - (a1 - a2) ** 2
    if h2 <= 0:
        raise ValueError("Lb is too short: the rods cannot reach the platform with the "
                         "arms horizontal (need Lb^2 > (R + La - r)^2 + (a1 - a2)^2)")
    z_home = float(np.sqrt(h2))
    home = lie.trans(0.0, 0.0, z_home)
    ez = np.array([0.0, 0.0, 1.0])
    limbs, sites, balls, links = [], {}, {}, {}
    for i in range(3):
        phi = 2.0 * np.pi * i / 3.0
        u = np.array([np.cos(phi), np.sin(phi), 0.0])
        t = np.array([-np.sin(phi), np.cos(phi), 0.0])
        c = f"c{i + 1}"
        for k, sgn in ((1, 1.0), (2, -1.0)):
            li = len(limbs)
            rod = f"{c}.rod{k}"
            b = LimbBuilder(rod)
            b.goto(frame_axes(np.column_stack([u, t, ez]), R * u))
            b.site("R")
            b.goto(frame_axes(np.column_stack([u, ez, -t]), R * u))     # z = arm axis = -t
            b.site("pivot")
            b.revolute("arm", 0.0, actuator=c)
            b.site("@arm.post")
            b.goto(b.current @ lie.trans_x(La))
            b.site("La")
            b.goto(b.current @ lie.trans_z(-sgn * a1))                   # ball at +-a1 t
            b.site("a1")
            b.site("ball.elbow")
            elbow = b.current[:3, 3].copy()
            ball_p = home[:3, 3] + r * u + sgn * a2 * t
            d = (ball_p - elbow) / np.linalg.norm(ball_p - elbow)
            b.spherical("elbow", spin_axis=d)
            b.goto(frame_z(d, elbow, x_hint=u))
            b.site("@rod.start")
            b.goto(b.current @ lie.trans_z(Lb))
            b.site("Lb")
            b.spherical("platform", spin_axis=d)
            b.goto(frame_axes(np.column_stack([u, t, ez]), ball_p))
            b.site("ball.platform")
            b.site("r")
            limbs.append(b.build(home))
            lb = limbs[-1]
            for p in ("R", "La"):
                _add(sites, "chains", c, p, "length", Target(li, lb.sites[p], SCREW6["vx"]))
            _add(sites, "chains", c, "a1", "length",
                 Target(li, lb.sites["a1"], -sgn * SCREW6["vz"]))
            _add(sites, "chains", c, "r", "length", Target(li, lb.sites["r"], -SCREW6["vx"]))
            _add(sites, "chains", c, "a2", "length",
                 Target(li, lb.sites["r"], -sgn * SCREW6["vy"]))
            _add(sites, "rods", rod, "Lb", "length", Target(li, lb.sites["Lb"], SCREW6["vz"]))
            balls[f"{rod}.elbow"] = Target(li, lb.sites["ball.elbow"], np.zeros(6))
            balls[f"{rod}.platform"] = Target(li, lb.sites["ball.platform"], np.zeros(6))
            links.setdefault(f"{c}.arm", []).append(
                LinkSite(li, lb.sites["@arm.post"], lb.sites["La"]))
            links[rod] = [LinkSite(li, lb.sites["@rod.start"], lb.sites["Lb"])]
    mech = assemble("delta", limbs, tool=tool, home=home, structural=sites, balls=balls,
                    description={"R": R, "r": r, "La": La, "Lb": Lb, "a1": a1, "a2": a2,
                                 "z_home": z_home})
    mech.links = dict(sorted(links.items()))
    # the arm pivot's clearance, named by chain: both rods' limbs carry the same pin
    mech.revolute = {}
    for i in range(3):
        c = f"c{i + 1}"
        mech.revolute[f"{c}.arm"] = [Target(li, limbs[li].sites["pivot"], np.zeros(6))
                                     for li in (2 * i, 2 * i + 1)]
    return mech


# -- Gough-Stewart ------------------------------------------------------------------------------
def gough_stewart(base_points, platform_points, home, *, tool=None) -> ParallelMechanism:
    """Gough-Stewart platform, 6 x S-P-U written base to platform as U-P-S.

    base_points (6, 3) base frame, platform_points (6, 3) platform frame (mm); home: the
    platform pose (4, 4) at which the leg lengths are the P joints' home values.  Legs
    ``l1 .. l6``: U at the base (actuator-free), P (actuator ``l<i>``, the leg length),
    S at the platform.  Links ``l<i>``: U centre -> S centre (the leg length).
    """
    B = np.asarray(base_points, float)
    Pp = np.asarray(platform_points, float)
    home = np.asarray(home, float)
    limbs, sites, balls, links = [], {}, {}, {}
    for i in range(len(B)):
        name = f"l{i + 1}"
        pw = home[:3, :3] @ Pp[i] + home[:3, 3]
        leg = pw - B[i]
        L = float(np.linalg.norm(leg))
        d = leg / L
        a1 = np.cross(d, [0.0, 0.0, 1.0])
        if np.linalg.norm(a1) < 1e-9:
            a1 = np.array([1.0, 0.0, 0.0])
        a1 /= np.linalg.norm(a1)
        a2 = np.cross(d, a1)
        b = LimbBuilder(name)
        b.goto(frame_axes(np.eye(3), B[i]))
        b.site("base")
        b.goto(frame_z(d, B[i], x_hint=a1))
        b.universal("base", a1, a2)
        b.site("leg")
        b.prismatic("leg", L, actuator=name)
        b.site("L0")
        b.spherical("platform", spin_axis=d)
        b.goto(frame_axes(home[:3, :3], pw))
        b.site("ball.platform")
        b.site("anchor")
        limbs.append(b.build(home))
        lb = limbs[-1]
        for j, ax in enumerate("xyz"):
            _add(sites, "legs", name, f"b{ax}", "length",
                 Target(i, lb.sites["base"], SCREW6["v" + ax]))
            _add(sites, "legs", name, f"p{ax}", "length",
                 Target(i, lb.sites["anchor"], -SCREW6["v" + ax]))
        _add(sites, "legs", name, "L0", "length", Target(i, lb.sites["L0"], SCREW6["vz"]))
        balls[f"{name}.platform"] = Target(i, lb.sites["ball.platform"], np.zeros(6))
        links[name] = [LinkSite(i, lb.sites["leg"], lb.sites["L0"])]
    mech = assemble("gough-stewart", limbs, tool=tool, home=home, structural=sites,
                    balls=balls, description={"base_points": B.tolist(),
                                              "platform_points": Pp.tolist()})
    mech.links = links
    return mech


def hexagon_points(radius: float, angles_deg) -> np.ndarray:
    a = np.radians(np.asarray(angles_deg, float))
    return np.stack([radius * np.cos(a), radius * np.sin(a), np.zeros_like(a)], axis=1)


def paired_angles(spacing_deg: float, offset_deg: float = 0.0) -> np.ndarray:
    """Six anchor angles in three pairs about 0, 120, 240 deg (+ offset), each pair
    ``spacing`` deg apart."""
    c = np.array([0.0, 120.0, 240.0]) + offset_deg
    return np.stack([c - spacing_deg / 2, c + spacing_deg / 2], axis=1).reshape(-1)


# -- 3-RUPU (C-A chain) --------------------------------------------------------------------------
def rupu(R: float, r: float, ls: float, height: float, *, base_angles=(0, 120, 240),
         platform_angles=(0, 120, 240), tool=None) -> ParallelMechanism:
    """3-RUPU with the C-A chain (seed 002), 6 DOF, two actuators per limb.

    Limb ``c<i>``: swing R about z at ``O_i = R u_i`` (actuator ``c<i>.swing``, angle
    about +z from the inward radial direction), swing link of length ``ls`` in the base
    plane to ``B_i``; U at ``B_i`` (axis 1 normal to the linkage plane, axis 2 along the
    extendible link: the C joint, keeping the linkage plane vertical); extendible link,
    P (actuator ``c<i>.extend``, its length); U at the platform anchor ``P_i = r u_i'``
    (the A joint, two axes normal to the link).  Home: platform at ``height`` above the
    base centre, swing links pointing at the centre.  Links ``c<i>.swing`` (O -> B),
    ``c<i>.link`` (B -> P_i, the extendible link).
    """
    home = lie.trans(0.0, 0.0, height)
    ez = np.array([0.0, 0.0, 1.0])
    limbs, sites, links = [], {}, {}
    for i, (ab, ap) in enumerate(zip(np.radians(base_angles), np.radians(platform_angles))):
        c = f"c{i + 1}"
        u = np.array([np.cos(ab), np.sin(ab), 0.0])
        up = np.array([np.cos(ap), np.sin(ap), 0.0])
        O = R * u
        x_sw = -u                                        # swing link, inward at home
        Bp = O + ls * x_sw
        Pw = home[:3, 3] + r * up
        link = Pw - Bp
        le = float(np.linalg.norm(link))
        d = link / le
        n = np.cross(ez, x_sw)                           # normal to the linkage plane
        b = LimbBuilder(c)
        b.goto(frame_axes(np.column_stack([u, np.cross(ez, u), ez]), O))
        b.site("R")
        b.goto(frame_axes(np.column_stack([x_sw, n, ez]), O))
        b.site("O")
        b.revolute("swing", 0.0, actuator=f"{c}.swing")
        b.site("@swing.post")
        b.goto(b.current @ lie.trans_x(ls))
        b.site("ls")
        b.goto(frame_z(n, Bp, x_hint=x_sw))
        b.revolute("b1")
        b.goto(frame_z(d, Bp, x_hint=n))
        b.revolute("b2")
        b.site("@link.start")
        b.prismatic("extend", le, actuator=f"{c}.extend")
        b.site("le")
        a2 = np.cross(d, n)
        b.goto(frame_z(n, Pw, x_hint=d))
        b.site("@link.end")
        b.revolute("p1")
        b.goto(frame_z(a2, Pw, x_hint=n))
        b.revolute("p2")
        b.goto(frame_axes(np.column_stack([up, np.cross(ez, up), ez]), Pw))
        b.site("r")
        limbs.append(b.build(home))
        lb = limbs[-1]
        _add(sites, "chains", c, "R", "length", Target(i, lb.sites["R"], SCREW6["vx"]))
        _add(sites, "chains", c, "ls", "length", Target(i, lb.sites["ls"], SCREW6["vx"]))
        _add(sites, "chains", c, "le", "length", Target(i, lb.sites["le"], SCREW6["vz"]))
        _add(sites, "chains", c, "r", "length", Target(i, lb.sites["r"], -SCREW6["vx"]))
        for ax in "xyz":
            _add(sites, "chains", c, f"o{ax}", "length", Target(i, lb.sites["R"],
                                                                 SCREW6["v" + ax]))
            _add(sites, "chains", c, f"p{ax}", "length", Target(i, lb.sites["r"],
                                                                 -SCREW6["v" + ax]))
        links[f"{c}.swing"] = [LinkSite(i, lb.sites["@swing.post"], lb.sites["ls"])]
        links[f"{c}.link"] = [LinkSite(i, lb.sites["@link.start"], lb.sites["@link.end"])]
    mech = assemble("rupu", limbs, tool=tool, home=home, structural=sites,
                    description={"R": R, "r": r, "ls": ls, "height": height})
    mech.links = links
    return mech


# -- spherical 2-DOF gearshift ----------------------------------------------------------------------
def spherical2(knob: float, *, tool=None) -> ParallelMechanism:
    """The 2-DOF spherical gearshift of seed 001 (section 5).

    Centre O at the base origin, knob along +z at home, its tip at ``(0, 0, knob)`` (the
    tool point unless ``tool`` is given).  Chain ``c1``: R about x (actuator ``q1``),
    R about the yoke axis (y at home), R about the knob; chain ``c2``: R about y
    (actuator ``q2``), R about the yoke axis (x at home).  Only rotations close.
    """
    ex, ey, ez = np.eye(3)
    O = np.zeros(3)
    sites = {}
    b1 = LimbBuilder("c1")
    b1.goto(frame_z(ex, O, x_hint=ey))
    b1.site("j1")
    b1.revolute("j1", 0.0, actuator="q1")
    b1.goto(frame_z(ey, O, x_hint=ez))
    b1.site("j2")
    b1.revolute("j2")
    b1.goto(frame_z(ez, O, x_hint=ex))
    b1.site("j3")
    b1.revolute("j3")
    b2 = LimbBuilder("c2")
    b2.goto(frame_z(ey, O, x_hint=ez))
    b2.site("j1")
    b2.revolute("j1", 0.0, actuator="q2")
    b2.goto(frame_z(ex, O, x_hint=ey))
    b2.site("j2")
    b2.revolute("j2")
    limbs = [b1.build(np.eye(4)), b2.build(np.eye(4))]
    for i, lb in enumerate(limbs):
        for g in lb.groups:
            for p in ("wx", "wy"):
                _add(sites, "joints", f"{lb.name}.{g.name}", p, "angle",
                     Target(i, lb.sites[g.name], SCREW6[p]))
    tool = lie.trans(0.0, 0.0, knob) if tool is None else tool

    return assemble("spherical2", limbs, tool=tool, home=np.eye(4), spherical=True,
                    structural=sites, description={"knob": knob},
                    pose_from_tool=_gearshift_pose_from_tool)


def _gearshift_pose_from_tool(points: np.ndarray) -> np.ndarray:
    """Knob tip points (P, 3) -> platform rotations (P, 4, 4), seed 001 eq. (39): the
    knob direction n gives q2 = atan2(n_x, n_z) and the yoke angle of chain 2. (Module
    level, so that a plan pickles for the workers of a cluster.)"""
    n = points / np.linalg.norm(points, axis=1, keepdims=True)
    q2 = np.arctan2(n[:, 0], n[:, 2])
    th = np.arctan2(-n[:, 1], np.hypot(n[:, 0], n[:, 2]))
    return lie.rot_y(q2) @ lie.rot_x(th)


# -- generic limbs from YAML ----------------------------------------------------------------------
def generic(limbs_spec: list[dict], home, *, tool=None, spherical=False, centre=None,
            name="parallel") -> ParallelMechanism:
    """A parallel mechanism from limbs of joints at home (world frame).

    limbs_spec: ``[{"name", "joints": [{"name", "type" (R|P|U|S), "point" (3,),
    "axis" (3,) (R, P; U: "axes" (2, 3); S: optional "spin"), "actuator" (name|None),
    "home" (float, R/P)}]}]``; home: platform pose (4, 4).  Sites per joint: structural
    twist ``wx .. vz`` at the joint's frame (z along its axis; S and U: the base-aligned
    frame at the centre); revolute clearance for R and U; ball clearance for S.  Links
    ``<limb>.<A>-<B>`` for consecutive joints at different points (A's point -> B's).
    """
    home = np.asarray(home, float)
    limbs, sites, balls, links = [], {}, {}, {}
    for i, ls_ in enumerate(limbs_spec):
        b = LimbBuilder(ls_["name"])
        prev = None                     # (name, point) of the joint before
        for j in ls_["joints"]:
            p = np.asarray(j["point"], float)
            jt = j["type"]
            if jt in ("R", "P"):
                b.goto(frame_z(j["axis"], p))
                b.site(j["name"])
                joint = b.revolute if jt == "R" else b.prismatic
                joint(j["name"], j.get("home", 0.0), actuator=j.get("actuator"))
            elif jt == "U":
                b.goto(frame_axes(np.eye(3), p))
                b.site(j["name"])
                ax = np.asarray(j["axes"], float)
                b.universal(j["name"], ax[0], ax[1])
            else:
                b.goto(frame_axes(np.eye(3), p))
                b.site(j["name"])
                b.spherical(j["name"], spin_axis=j.get("spin"))
                balls[f"{ls_['name']}.{j['name']}"] = Target(i, b.sites[j["name"]],
                                                             np.zeros(6))
            # the body before this joint, from the joint before's point (its site there:
            # for a P joint the point stays on the cylinder, so a leg spans both parts)
            if prev is not None and not np.array_equal(prev[1], p):
                links[f"{ls_['name']}.{prev[0]}-{j['name']}"] = [
                    LinkSite(i, b.sites[prev[0]], b.sites[j["name"]])]
            prev = (j["name"], p)
        limbs.append(b.build(home))
        lb = limbs[-1]
        for g in lb.groups:
            for pn in SCREW6:
                _add(sites, "joints", f"{lb.name}.{g.name}", pn,
                     "angle" if pn[0] == "w" else "length",
                     Target(i, lb.sites[g.name], SCREW6[pn]))
    mech = assemble(name, limbs, tool=tool, home=home, spherical=spherical, centre=centre,
                    structural=sites, balls=balls)
    mech.links = links
    return mech
