"""Loads and inverse dynamics (MODEL.md 6): body motion from timed pose sequences, the
payload's tool wrench, and actuator efforts by virtual work (seed 001 eqs. 9-15, 24,
37, 54, 74).

Units: mm, rad, s, kg, N, N*mm; inertia kg*mm^2; gravity and accelerations mm/s^2.
``kg * mm/s^2 = 1e-3 N`` and ``kg*mm^2 * rad/s^2 = 1e-3 N*mm``: every inertial or
gravity term is multiplied by :data:`KG_MM_S2_TO_N`.

Tool-point form (the error Jacobian's rows): a twist is ``(v_p, w)``, the velocity of the
tool point and the angular velocity, base axes; a wrench is ``(f, m_p)``, the force and
the moment *about the tool point*, base axes; power = twist . wrench.

Sign of the efforts: the generalised force the drive applies to the mechanism (power into
it), so that along any timed trajectory

    sum_i tau_i qdot_i = d(KE)/dt - (gravity power) - (external power);

static and massless: ``tau = -J^T w`` (serial, ``J`` the tool-point Jacobian) and
``f = -J_a^T w`` (parallel, ``J_a`` the forward Jacobian: tool twist per unit actuator
rate).  Revolute efforts are N*mm, prismatic N.  Each body's wrench (gravity +
d'Alembert ``-(m a_c, I alpha + omega x I omega)`` + external) is paired with its partial
screws (its twist per unit actuator rate): ``tau_j = -sum_b W_b . $_b^j``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from screwerr.errors import InputError

__all__ = ["LoadsError", "KG_MM_S2_TO_N", "GRAVITY_MM_S2", "ExternalWrench", "LinkMass",
           "BodyMotion", "derivatives", "body_kinematics", "tool_motion", "payload_wrench",
           "serial_jacobian", "serial_efforts", "serial_link_wrenches", "forward_jacobian",
           "joint_rates",
           "parallel_efforts", "parallel_dynamics", "ParallelDynamics", "link_points"]

KG_MM_S2_TO_N = 1e-3
GRAVITY_MM_S2 = np.array([0.0, 0.0, -9810.0])


class LoadsError(InputError, ValueError):
    """Bad loads input (a trajectory too short or untimed for inertial loads, an unknown
    link name): an InputError (the CLI's exit 2) and a ValueError."""


# -- inputs ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class ExternalWrench:
    """A wrench applied at the tool point: force (3,) N, torque (3,) N*mm, given in the
    ``"tool"`` frame (turns with the tool) or the ``"base"`` frame."""

    force: np.ndarray = (0.0, 0.0, 0.0)
    torque: np.ndarray = (0.0, 0.0, 0.0)
    frame: str = "tool"


@dataclass(frozen=True)
class LinkMass:
    """A massive link.

    Serial (keyed by joint name: the link that joint moves): cog (3,) mm in the joint's
    post-slot frame (z along the joint axis), inertia (3, 3) kg*mm^2 about the cog in
    that frame (or the six values ``ixx iyy izz ixy ixz iyz``, tensor entries).
    Parallel (keyed by ``mech.links`` name): cog a fraction along the link from its
    proximal end (default 0.5); inertia a scalar, the moment about the cog about axes
    normal to the link (a slender link; spin about its own axis is not modelled: it is
    idle for an S-S rod), default 0 (a point mass).
    """

    mass: float
    cog: object = None
    inertia: object = None


@dataclass(frozen=True)
class BodyMotion:
    """Motion of a body along a trajectory (base axes): angular velocity (P, 3) rad/s,
    angular acceleration (P, 3) rad/s^2, and velocity / acceleration of the requested
    points, (P, 3) or (P, k, 3), mm/s and mm/s^2."""

    omega: np.ndarray
    alpha: np.ndarray
    v: np.ndarray
    a: np.ndarray


def _link_mass(spec) -> LinkMass:
    if isinstance(spec, LinkMass):
        return spec
    if isinstance(spec, Mapping):
        return LinkMass(float(spec["mass"]), spec.get("cog"), spec.get("inertia"))
    raise TypeError(f"a link mass is a LinkMass or a mapping with mass/cog/inertia, "
                    f"not {type(spec).__name__}")


def _inertia_matrix(I) -> np.ndarray:
    if I is None:
        return np.zeros((3, 3))
    I = np.asarray(I, dtype=float)
    if I.shape == (3, 3):
        return I
    if I.shape == (6,):
        xx, yy, zz, xy, xz, yz = I
        return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    raise LoadsError(f"inertia: expected (3, 3) or six values ixx iyy izz ixy ixz iyz, "
                     f"got shape {I.shape}")


def _parallel_link(name, lm: LinkMass) -> tuple[float, float]:
    """A parallel link's cog fraction and transverse inertia (kg*mm^2)."""
    try:
        f = 0.5 if lm.cog is None else float(lm.cog)
        It = 0.0 if lm.inertia is None else float(lm.inertia)
    except (TypeError, ValueError):
        raise LoadsError(f"link {name}: on a parallel mechanism the cog is a fraction "
                         f"along the link and the inertia one number (the moment about "
                         f"axes normal to the link, kg*mm^2), got cog={lm.cog!r}, "
                         f"inertia={lm.inertia!r}") from None
    return f, It


def _external(external):
    if external is None:
        return None
    if isinstance(external, ExternalWrench):
        return external
    if isinstance(external, Mapping):
        return ExternalWrench(external.get("force", (0.0, 0.0, 0.0)),
                              external.get("torque", (0.0, 0.0, 0.0)),
                              external.get("frame", "tool"))
    force, torque, *frame = external
    return ExternalWrench(force, torque, frame[0] if frame else "tool")


# -- finite differences ----------------------------------------------------------------------
def _check_times(t_s, P: int) -> np.ndarray:
    if t_s is None:
        raise LoadsError("inertial loads need the trajectory's timing (t_s); this "
                         "trajectory has none")
    t = np.asarray(t_s, dtype=float).reshape(-1)
    if t.size != P:
        raise LoadsError(f"t_s has {t.size} values for {P} poses")
    if P < 3:
        raise LoadsError(f"a trajectory of {P} pose{'s' if P != 1 else ''} has no "
                         f"accelerations: inertial loads need at least 3 timed poses "
                         f"(second-order finite differences)")
    if not np.all(np.isfinite(t)) or not np.all(np.diff(t) > 0):
        raise LoadsError("t_s must be finite and strictly increasing for inertial loads")
    return t


def _weights(t: np.ndarray, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Stencils (P, n) and weights (P, n) of the ``order``-th derivative at every t.

    First derivative: 3 points (central inside, one-sided at the ends), second order
    for any spacing.  Second derivative: 4 points (i-1 .. i+2 inside, i-2 .. i+1 next
    to the end, one-sided at the ends), second order for any spacing; on a uniform grid
    the interior stencil is the central ``(1, -2, 1) / h^2``.  With 3 poses the second
    derivative is the parabola's (first order at the ends).
    """
    P = t.size
    n = 3 if order == 1 or P < 4 else 4
    i = np.arange(P)
    start = np.clip(i - 1, 0, P - n)
    idx = start[:, None] + np.arange(n)[None, :]
    x = t[idx] - t[:, None]
    h = np.max(np.abs(x), axis=1, keepdims=True)
    xs = x / h
    k = np.arange(n)
    fact = np.array([1.0, 1.0, 2.0, 6.0])[:n]
    V = xs[:, None, :] ** k[None, :, None] / fact[None, :, None]       # (P, k, j)
    e = np.zeros((P, n))
    e[:, order] = 1.0
    w = np.linalg.solve(V, e[..., None])[..., 0] / h ** order
    return idx, w


def derivatives(x, t_s) -> tuple[np.ndarray, np.ndarray]:
    """First and second time derivatives of samples x (P, ...) at times t_s (P,) (s):
    second-order finite differences along axis 0 (see :func:`_weights`).

    Raises ValueError for fewer than 3 poses or times not strictly increasing.
    """
    x = np.asarray(x, dtype=float)
    t = _check_times(t_s, x.shape[0])
    out = []
    for order in (1, 2):
        idx, w = _weights(t, order)
        out.append(np.einsum("pn,pn...->p...", w, x[idx]))
    return out[0], out[1]


def _unskew_antisym(W: np.ndarray) -> np.ndarray:
    return 0.5 * np.stack([W[..., 2, 1] - W[..., 1, 2], W[..., 0, 2] - W[..., 2, 0],
                           W[..., 1, 0] - W[..., 0, 1]], axis=-1)


def body_kinematics(T, t_s, points=None) -> BodyMotion:
    """Motion of a rigid body from its poses T (P, 4, 4) (mm) at times t_s (P,) (s).

    points: (3,) or (k, 3) body-frame points (mm), default the frame origin.
    ``omega = vee(Rdot R^T)``, ``alpha = vee(skew part of Rddot R^T)`` (the rest,
    ``[omega]x^2``, is symmetric); point velocities and accelerations are the
    derivatives of the point paths.  Second-order finite differences (:func:`derivatives`).
    """
    T = np.asarray(T, dtype=float)
    R = T[:, :3, :3]
    dR, ddR = derivatives(R, t_s)
    Rt = np.swapaxes(R, -1, -2)
    omega = _unskew_antisym(dR @ Rt)
    alpha = _unskew_antisym(ddR @ Rt)
    pts = np.zeros(3) if points is None else np.asarray(points, dtype=float)
    p = np.einsum("pij,...j->p...i", R, pts) + T[:, None, :3, 3].reshape(
        (T.shape[0],) + (1,) * (pts.ndim - 1) + (3,))
    v, a = derivatives(p, t_s)
    return BodyMotion(omega, alpha, v, a)


def tool_motion(T_tool, t_s) -> tuple[np.ndarray, np.ndarray]:
    """Tool-point twist ``(v_p, omega)`` (P, 6) (mm/s, rad/s) and acceleration
    ``(a_p, alpha)`` (P, 6) (mm/s^2, rad/s^2) from tool poses (P, 4, 4) at t_s (P,)."""
    m = body_kinematics(T_tool, t_s)
    return (np.concatenate([m.v, m.omega], axis=1),
            np.concatenate([m.a, m.alpha], axis=1))


# -- body wrenches ---------------------------------------------------------------------------
def _rigid_body_wrench(T, t_s, mass, cog, inertia, gravity, inertial):
    """Gravity + d'Alembert wrench on a rigid body with frame poses T (P, 4, 4).

    Returns force (P, 3) N, moment about the cog (P, 3) N*mm, cog (P, 3) mm (base).
    """
    T = np.asarray(T, dtype=float)
    R = T[:, :3, :3]
    c = np.zeros(3) if cog is None else np.asarray(cog, dtype=float)
    pc = np.einsum("pij,j->pi", R, c) + T[:, :3, 3]
    F = np.broadcast_to(KG_MM_S2_TO_N * mass * np.asarray(gravity, float), pc.shape).copy()
    M = np.zeros_like(pc)
    if inertial:
        m = body_kinematics(T, t_s, c)
        F -= KG_MM_S2_TO_N * mass * m.a
        I = _inertia_matrix(inertia)
        if np.any(I):
            Ib = R @ I @ np.swapaxes(R, -1, -2)
            Iw = np.einsum("pij,pj->pi", Ib, m.omega)
            M -= KG_MM_S2_TO_N * (np.einsum("pij,pj->pi", Ib, m.alpha)
                                   + np.cross(m.omega, Iw))
    return F, M, pc


def payload_wrench(T_tool, t_s, mass, cog, inertia, gravity_mm_s2=GRAVITY_MM_S2,
                   inertial: bool = False, external=None) -> tuple[np.ndarray, np.ndarray]:
    """The tool wrench of a payload fixed to the tool frame, tool-point form.

    T_tool (P, 4, 4) tool poses (mm); t_s (P,) s (needed when ``inertial``); mass kg;
    cog (3,) mm in the tool frame; inertia (3, 3) (or six values) kg*mm^2 about the cog,
    tool-frame axes; gravity (3,) mm/s^2 base frame; external: an
    :class:`ExternalWrench` (or a mapping force/torque/frame, or a tuple), applied at
    the tool point.

    Returns ``(w_fixed, w_per_kg)`` (P, 6) (N, N*mm): ``w = w_fixed + m * w_per_kg`` for
    any payload mass m, the inertia scaling with the mass (w_per_kg is per kg of the
    nominal ``mass``).  w_fixed is the external wrench (and, for ``mass == 0``, the
    rotary d'Alembert moment of a given inertia, which cannot scale).
    """
    T = np.asarray(T_tool, dtype=float)
    P = T.shape[0]
    R, p = T[:, :3, :3], T[:, :3, 3]
    I = _inertia_matrix(inertia)
    w_fixed = np.zeros((P, 6))
    w_per_kg = np.zeros((P, 6))
    if mass:
        F, M, pc = _rigid_body_wrench(T, t_s, 1.0, cog, I / mass, gravity_mm_s2, inertial)
    else:
        F, M, pc = _rigid_body_wrench(T, t_s, 1.0, cog, None, gravity_mm_s2, inertial)
        if inertial and np.any(I):
            _, Mi, _ = _rigid_body_wrench(T, t_s, 0.0, cog, I, gravity_mm_s2, True)
            w_fixed[:, 3:] += Mi
    w_per_kg[:, :3] = F
    w_per_kg[:, 3:] = M + np.cross(pc - p, F)
    ext = _external(external)
    if ext is not None:
        f = np.broadcast_to(np.asarray(ext.force, float), (P, 3))
        tq = np.broadcast_to(np.asarray(ext.torque, float), (P, 3))
        if ext.frame == "tool":
            f, tq = np.einsum("pij,pj->pi", R, f), np.einsum("pij,pj->pi", R, tq)
        elif ext.frame != "base":
            raise LoadsError(f"external wrench frame {ext.frame!r}: one of tool, base")
        w_fixed[:, :3] += f
        w_fixed[:, 3:] += tq
    return w_fixed, w_per_kg


def _spatial(F, M_about, point):
    """A wrench (force F, moment about ``point``) as (moment about the base origin,
    force): paired with spatial screws (w, v) by the dot product."""
    return np.concatenate([M_about + np.cross(point, F), F], axis=-1)


# -- serial ----------------------------------------------------------------------------------
def serial_jacobian(chain, q) -> np.ndarray:
    """Tool-point Jacobian (P, 6, n): rows (tool-point velocity, angular velocity) per
    unit joint rate (mm/rad or mm/mm; rad/rad or rad/mm)."""
    q = np.asarray(q, dtype=float)
    S = chain.joint_screws(q)
    p = chain.forward(q)[:, :3, 3]
    J = np.empty_like(S)
    J[:, :3] = S[:, 3:] + np.cross(S[:, :3], p[:, :, None], axis=1)
    J[:, 3:] = S[:, :3]
    return J


def serial_efforts(chain, q, t_s=None, w_tool=None, links=None,
                   gravity=GRAVITY_MM_S2, inertial: bool = True) -> np.ndarray:
    """Joint efforts (P, n) of a serial chain (N*mm for R joints, N for P joints).

    q (P, n) joint values along the trajectory, t_s (P,) s (None: static); w_tool (P, 6)
    tool-point wrench (N, N*mm) on the tool (None: zero); links: {joint name:
    :class:`LinkMass` or mapping} (see LinkMass); gravity (3,) mm/s^2.  The links'
    d'Alembert wrenches count when ``inertial`` and t_s is given.
    ``tau_j = -S_j . (sum of the spatial wrenches of the tool and of the links distal to
    joint j)``, so with massless links ``tau = -J^T w_tool``.
    """
    q = np.asarray(q, dtype=float)
    P, n = q.shape
    S = chain.joint_screws(q)                                     # (P, 6, n)
    Wb = np.zeros((P, n, 6))
    if w_tool is not None:
        w_tool = np.broadcast_to(np.asarray(w_tool, float), (P, 6))
        p = chain.forward(q)[:, :3, 3]
        Wb[:, n - 1] += _spatial(w_tool[:, :3], w_tool[:, 3:], p)
    for k, W, _pc in serial_link_wrenches(chain, q, t_s, links, gravity, inertial):
        Wb[:, k] += W
    Wcum = np.cumsum(Wb[:, ::-1], axis=1)[:, ::-1]                # distal to each joint
    return -np.einsum("pin,pni->pn", S, Wcum)


def serial_link_wrenches(chain, q, t_s=None, links=None, gravity=GRAVITY_MM_S2,
                         inertial: bool = True) -> list:
    """Per massive link of a serial chain ``(k, W (P, 6), pc (P, 3))``: the joint index
    whose link it is, its gravity (+ d'Alembert) wrench in spatial form (moment about the
    base origin, force; N*mm, N) and its cog (base frame, mm), as
    :func:`serial_efforts` pairs them with the joint screws."""
    if not links:
        return []
    q = np.asarray(q, dtype=float)
    unknown = [k for k in links if k not in chain.joint_names]
    if unknown:
        raise LoadsError(f"link masses for {', '.join(map(str, unknown))}: no such "
                         f"joint (joints: {', '.join(chain.joint_names)})")
    dyn = inertial and t_s is not None
    names = list(links)
    ks = [chain.joint_index(k) for k in names]
    Xs = chain.slot_transforms(q, [chain.slots[k]["post"] for k in ks])
    out = []
    for j, (name, k) in enumerate(zip(names, ks)):
        lm = _link_mass(links[name])
        if lm.cog is not None and np.shape(lm.cog) != (3,):
            raise LoadsError(f"link {name}: the cog of a serial link is (x, y, z) in "
                             f"the joint's frame, got {lm.cog!r}")
        F, M, pc = _rigid_body_wrench(Xs[:, j], t_s, lm.mass, lm.cog, lm.inertia,
                                      gravity, dyn)
        out.append((k, _spatial(F, M, pc), pc))
    return out


# -- parallel --------------------------------------------------------------------------------
def _parallel_args(prop_or_mech, q_nom, X, tool):
    from screwerr.propagation import closure
    if hasattr(prop_or_mech, "mech"):
        prop = prop_or_mech
        mech = prop.mech
        X = prop.X if X is None else np.asarray(X, float)
        q_nom = prop.q_nom if q_nom is None else q_nom
        lc = prop.lc
    else:
        mech = prop_or_mech
        lc = closure._length_scale(mech)
        X = np.asarray(X, float)
        if q_nom is None:
            _, q_nom = closure.nominal_ik(mech, X, lc)
    tool = mech.tool if tool is None else np.asarray(tool, float)
    return mech, [np.asarray(q, float) for q in q_nom], X, tool, lc


def joint_rates(prop_or_mech, q_nom=None, X=None) -> tuple[np.ndarray, list[np.ndarray]]:
    """Velocity influence coefficients by the implicit function theorem on the closures
    (seed 001 eqs. 16-20): per unit actuator rate, the platform's spatial twist
    (P, 6, n_act) (``(w, v)`` at the base origin; spherical: ``v = centre x w``) and
    every limb's joint rates [(P, n_i, n_act)] (actuated joints: 1 for their actuator).

    Minimum-norm solution: idle passive motions (a rod's spin) are zero.
    """
    from screwerr.propagation import closure
    mech, q_nom, X, _, lc = _parallel_args(prop_or_mech, q_nom, X, None)
    P, rows, L = X.shape[0], (3 if mech.spherical else 6), len(mech.limbs)
    na = len(mech.actuators)
    scrs = [closure.limb_state(limb.chain, q, limb.chain.factors()[None])[1]
            for limb, q in zip(mech.limbs, q_nom)]
    n_pass = sum(len(limb.passive) for limb in mech.limbs)
    A = np.zeros((P, rows * L, rows + n_pass))
    B = np.zeros((P, rows * L, na))
    types = ["R"] * 3 + (["P"] * 3 if rows == 6 else [])
    c0 = rows
    for i, (limb, scr) in enumerate(zip(mech.limbs, scrs)):
        r = slice(rows * i, rows * (i + 1))
        pas = limb.passive
        A[:, r, :rows] = -np.eye(rows)
        A[:, r, c0:c0 + len(pas)] = scr[:, :rows][:, :, pas]
        types += [limb.chain.joint_types[k] for k in pas]
        c0 += len(pas)
        for k, a in limb.actuated.items():
            B[:, r, mech.actuators.index(a)] += scr[:, :rows, k]
    drow, dc = closure._scales(lc, rows, types)
    drow = np.tile(drow[:rows], L)
    As = drow[None, :, None] * A * dc[None, None, :]
    # A u + B qdot_a = 0 for every unit actuator rate
    U = dc[None, :, None] * (np.linalg.pinv(As, rcond=1e-13)
                             @ (-drow[None, :, None] * B))
    xi = np.zeros((P, 6, na))
    xi[:, :3] = U[:, :3]
    if mech.spherical:
        xi[:, 3:] = np.cross(np.asarray(mech.centre, float)[None, :, None], U[:, :3], axis=1)
    else:
        xi[:, 3:] = U[:, 3:6]
    G = []
    c0 = rows
    for limb in mech.limbs:
        g = np.zeros((P, limb.chain.n_joints, na))
        pas = limb.passive
        g[:, pas] = U[:, c0:c0 + len(pas)]
        c0 += len(pas)
        for k, a in limb.actuated.items():
            g[:, k, mech.actuators.index(a)] = 1.0
        G.append(g)
    return xi, G


def forward_jacobian(prop_or_mech, q_nom=None, X=None, tool=None) -> np.ndarray:
    """Forward Jacobian J_a (P, 6, n_act), tool-point form: the tool point's velocity
    and the angular velocity per unit actuator rate (a Delta's actuator drives two
    rods; a spherical platform turns about its centre: ``v_p = w x (p - centre)``)."""
    mech, q_nom, X, tool, _ = _parallel_args(prop_or_mech, q_nom, X, tool)
    xi, _ = joint_rates(mech, q_nom, X)
    return _tool_point(xi, (X @ tool)[:, :3, 3])


def _tool_point(xi, p):
    J = np.empty_like(xi)
    J[:, :3] = xi[:, 3:] + np.cross(xi[:, :3], p[:, :, None], axis=1)
    J[:, 3:] = xi[:, :3]
    return J


def link_points(mech, q_nom, site) -> tuple[np.ndarray, np.ndarray]:
    """Proximal and distal points (P, 3) (mm, base) of a link site (``LinkSite``:
    ``limb``, ``proximal`` and ``distal`` slots)."""
    chain = mech.limbs[site.limb].chain
    Xs = chain.slot_transforms(np.asarray(q_nom[site.limb], float),
                               [site.proximal, site.distal])
    return Xs[:, 0, :3, 3], Xs[:, 1, :3, 3]


def _point_partials(chain, q, scr, G, slot, p):
    """Velocity of the slot's origin p (P, 3) per unit actuator rate (P, 3, n_act): the
    joints before the slot's factor move it."""
    nb = slot.factor
    if nb == 0:
        return np.zeros(p.shape + (G.shape[2],))
    S = scr[:, :, :nb]                                         # (P, 6, nb)
    v = S[:, 3:] + np.cross(S[:, :3], p[:, :, None], axis=1)   # (P, 3, nb)
    return v @ G[:, :nb]


@dataclass
class ParallelDynamics:
    """efforts (P, n_act) (N*mm for R, N for P actuators); J_a (P, 6, n_act) the forward
    Jacobian (tool-point form); twist, accel (P, 6) the tool-point twist and
    acceleration (None when untimed)."""

    efforts: np.ndarray
    J_a: np.ndarray
    twist: np.ndarray | None
    accel: np.ndarray | None


def parallel_dynamics(prop_or_mech, q_nom=None, X=None, tool=None, t_s=None,
                      w_tool=None, links=None, gravity=GRAVITY_MM_S2,
                      inertial: bool = True) -> ParallelDynamics:
    """Actuator efforts of a parallel mechanism and the forward Jacobian.

    prop_or_mech: a ParallelPropagator (its X, q_nom and lc are used when X / q_nom are
    None) or a ParallelMechanism (then X (P, 4, 4) is required; q_nom from the nominal
    IK when None); tool (4, 4) in the platform frame (default mech.tool); t_s (P,) s;
    w_tool (P, 6) tool-point wrench on the tool (N, N*mm); links: {link name of
    ``mech.links``: :class:`LinkMass` or mapping}: point masses at the cog fraction
    along the link (plus a transverse inertia), paired with their partial velocities
    from the influence coefficients; gravity (3,) mm/s^2.
    """
    mech, q_nom, X, tool, _ = _parallel_args(prop_or_mech, q_nom, X, tool)
    P = X.shape[0]
    xi, G = joint_rates(mech, q_nom, X)
    T_tool = X @ tool
    J_a = _tool_point(xi, T_tool[:, :3, 3])
    tau = np.zeros((P, len(mech.actuators)))
    if w_tool is not None:
        tau -= np.einsum("pin,pi->pn", J_a, np.broadcast_to(np.asarray(w_tool, float),
                                                            (P, 6)))
    dyn = inertial and t_s is not None
    if links:
        from screwerr.propagation import closure
        catalogue = getattr(mech, "links", None) or {}
        unknown = [k for k in links if k not in catalogue]
        if unknown:
            raise LoadsError(f"link masses for {', '.join(map(str, unknown))}: no such link "
                             f"(links: {', '.join(catalogue) or 'none'})")
        scrs = {}
        for name, spec in links.items():
            lm = _link_mass(spec)
            site = catalogue[name][0]          # a shared link (a Delta arm): any one site
            li = site.limb
            chain = mech.limbs[li].chain
            if li not in scrs:
                scrs[li] = closure.limb_state(chain, q_nom[li], chain.factors()[None])[1]
            pp, pd = link_points(mech, q_nom, site)
            Vp = _point_partials(chain, q_nom[li], scrs[li], G[li], site.proximal, pp)
            Vd = _point_partials(chain, q_nom[li], scrs[li], G[li], site.distal, pd)
            f, It = _parallel_link(name, lm)
            pc = (1.0 - f) * pp + f * pd
            Vc = (1.0 - f) * Vp + f * Vd
            F = np.broadcast_to(KG_MM_S2_TO_N * lm.mass * np.asarray(gravity, float),
                                (P, 3)).copy()
            if dyn:
                F -= KG_MM_S2_TO_N * lm.mass * derivatives(pc, t_s)[1]
            tau -= np.einsum("pi,pin->pn", F, Vc)
            if It and dyn:
                e = pd - pp
                Ln = np.linalg.norm(e, axis=1)
                if not np.all(Ln > 0):
                    raise LoadsError(f"link {name}: zero length at a pose, its "
                                     f"transverse inertia has no axis")
                d = e / Ln[:, None]
                dd = derivatives(d, t_s)[1]
                # slender link: H = It (d x ddot), dH/dt = It (d x d''); its partial
                # angular velocity normal to the link is d x (Vd - Vp) / L
                M = -KG_MM_S2_TO_N * It * np.cross(d, dd)
                Wp = np.cross(d[:, :, None], (Vd - Vp), axis=1) / Ln[:, None, None]
                tau -= np.einsum("pi,pin->pn", M, Wp)
    twist = accel = None
    if t_s is not None:
        try:
            twist, accel = tool_motion(T_tool, t_s)
        except ValueError:
            pass                     # untimed or too short: efforts stay static
    return ParallelDynamics(tau, J_a, twist, accel)


def parallel_efforts(prop_or_mech, q_nom=None, X=None, tool=None, t_s=None, w_tool=None,
                     links=None, gravity=GRAVITY_MM_S2, inertial: bool = True) -> np.ndarray:
    """Actuator efforts (P, n_act) (N*mm for R, N for P actuators): see
    :func:`parallel_dynamics`; massless: ``f = -J_a^T w_tool``."""
    return parallel_dynamics(prop_or_mech, q_nom, X, tool, t_s, w_tool, links, gravity,
                             inertial).efforts
