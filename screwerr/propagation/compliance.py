"""The compliance of a mechanism at every pose (MODEL.md 6, seed 002).

Tool-point form throughout: a tool wrench ``w = (fx, fy, fz, mx, my, mz)`` (N, N*mm;
force and moment about the tool point, base axes) deflects the tool by ``d = C w`` with
``d = (dx, dy, dz, rx, ry, rz)`` (mm, rad).  Per element e (joint/actuator spring or
beam, :mod:`screwerr.model.elastic`): ``D_e`` (P, d, 6) maps the tool wrench to the
element's generalised force, ``c_e`` (P, d, d) is its compliance and ``T_e = D_e^T``
(P, 6, d) maps its deformation to the tool deflection, with

    C = sum_e T_e c_e D_e,      w^T C w = sum_e (D_e w)^T c_e (D_e w).

- **Serial**: ``T_e = J_e``, the element's deformation screws carried to the tool point.
- **Parallel**: per limb l the passive joint screws ``S_l``; the limb wrench is
  reciprocal to them, ``f_l = W_l lambda_l`` (``W_l`` a basis of the null space of
  ``S_l^T``, actuators held); equilibrium ``sum_l f_l = w``; compatibility
  ``W_l^T t = W_l^T sum_e J_{l,e} delta_e`` with ``delta_e = c_e sum_l J_{l,e}^T f_l``.
  The saddle system ``[[A, -B], [B^T, 0]] [lambda; t] = [0; w]``, ``A = Wb^T G Wb``,
  ``B = Wb^T E``, is solved per pose (minimum-norm: a statically redundant mechanism
  with rigid elements has self-stresses that do not change ``t``); then
  ``D_e = J_e^T Wb Lambda`` and ``C = sum_e D_e^T c_e D_e``.  Elements may be shared by
  limbs (a Delta actuator and arm); an element without stiffness is rigid.  A spherical
  platform works in rotation space (3 rows, moments about ``mech.centre``).  Twists are
  scaled by the length ``lc`` (rotations 1, translations 1 / lc) for conditioning.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from screwerr.maths import lie
from screwerr.model.elastic import BeamElement, JointElement, beam_frames
from screwerr.propagation.closure import (PoseError, _describe_pose, _length_scale,
                                          _scales, limb_state)

FLEX = ("flex_pos_max_mm_per_N", "flex_pos_min_mm_per_N", "flex_rot_max_rad_per_Nmm",
        "flex_rot_min_rad_per_Nmm")
NULL_RTOL = 1e-9       # a passive screw set's singular value below this (relative): rank
FREE_RTOL = 1e-8       # constraint wrenches: smallest/largest singular value below: free
SOLVE_RCOND = 1e-11    # the scaled saddle system's minimum-norm solve


@dataclass
class Compliance:
    """Compliance along P poses: C (P, 6, 6) tool-point form; per element (lists, in
    element order) D (P, d, 6), c (P, d, d), T (P, 6, d), names, sources."""

    C: np.ndarray
    D: list
    c: list
    T: list
    names: list
    sources: list

    @property
    def n_poses(self) -> int:
        return self.C.shape[0]

    @property
    def flex(self) -> dict[str, np.ndarray]:
        """Seed 002 flexibility indices (P,): largest/smallest singular values of
        C[:3, :3] (mm/N) and C[3:, 3:] (rad/(N*mm))."""
        sp = np.linalg.svd(self.C[:, :3, :3], compute_uv=False)
        sr = np.linalg.svd(self.C[:, 3:, 3:], compute_uv=False)
        return dict(zip(FLEX, (sp[:, 0], sp[:, -1], sr[:, 0], sr[:, -1])))

    def stiffness_axes(self) -> np.ndarray:
        """(P, 6): kx ky kz (N/mm), krx kry krz (N*mm/rad) = 1 / C_ii (inf where 0)."""
        d = np.diagonal(self.C, axis1=1, axis2=2)
        with np.errstate(divide="ignore"):
            return np.where(d > 0, 1.0 / np.where(d > 0, d, 1.0), np.inf)

    def deflection(self, w: np.ndarray) -> np.ndarray:
        """Tool deflection d = C w: w (..., P, 6) -> (..., P, 6)."""
        return np.einsum("pij,...pj->...pi", self.C, w)

    def work(self, w: np.ndarray) -> np.ndarray:
        """Each element's share of w^T C w (N*mm, >= 0): w (P, 6) -> (P, n_elements)."""
        out = np.empty((self.n_poses, len(self.names)))
        for k, (D, c) in enumerate(zip(self.D, self.c)):
            g = np.einsum("pij,pj->pi", D, w)
            out[:, k] = np.einsum("pi,pij,pj->p", g, c, g)
        return out


# -- element geometry ----------------------------------------------------------------------
def _beam_screws(T0: np.ndarray, T1: np.ndarray):
    """Spatial deformation screws (P, 6, 6) of a beam (columns ux uy uz, theta_x theta_y
    theta_z, local axes at the distal point) and its lengths (P,)."""
    R, L = beam_frames(T0[:, :3, 3], T1)
    p1 = T1[:, :3, 3]
    S = np.zeros((R.shape[0], 6, 6))
    S[:, 3:, :3] = R                                   # translations (0, R e_i)
    S[:, :3, 3:] = R                                   # rotations (R e_i, p1 x R e_i)
    S[:, 3:, 3:] = np.cross(p1[:, :, None], R, axis=1)
    return S, L


def _element_limb_screws(el, chains, qs) -> tuple[dict[int, np.ndarray], np.ndarray]:
    """Per limb the element's spatial screws (P, 6, d), and its compliance (P, d, d)."""
    if isinstance(el, JointElement):
        out: dict[int, np.ndarray] = {}
        for limb, slot in el.targets:
            X = chains[limb].slot_transforms(qs[limb], [slot])[:, 0]
            s = (lie.adjoint(X) @ el.xi)[:, :, None]
            out[limb] = out[limb] + s if limb in out else s
        P = next(iter(out.values())).shape[0]
        return out, np.full((P, 1, 1), 1.0 / el.k)
    if isinstance(el, BeamElement):
        s0 = el.sites[0]
        T = chains[s0.limb].slot_transforms(qs[s0.limb], [s0.proximal, s0.distal])
        S, L = _beam_screws(T[:, 0], T[:, 1])
        return {site.limb: S for site in el.sites}, el.compliance(L)
    raise TypeError(f"not an elastic element: {el!r}")


def _tool_map(p: np.ndarray) -> np.ndarray:
    """M (P, 6, 6): spatial twist (w, v) -> tool-point (v + w x p, w); its transpose
    maps a tool-point wrench to the spatial (moment about the origin, force)."""
    M = np.zeros((p.shape[0], 6, 6))
    M[:, :3, :3] = -lie.skew(p)
    M[:, :3, 3:] = np.eye(3)
    M[:, 3:, :3] = np.eye(3)
    return M


def _assemble(Ds, cs, names, sources, P) -> Compliance:
    C = np.zeros((P, 6, 6))
    Ts = []
    for D, c in zip(Ds, cs):
        T = np.swapaxes(D, 1, 2)
        C += T @ c @ D
        Ts.append(T)
    C = 0.5 * (C + np.swapaxes(C, 1, 2))
    return Compliance(C, Ds, cs, Ts, list(names), list(sources))


# -- serial ----------------------------------------------------------------------------------
def serial_compliance(chain, q: np.ndarray, elements) -> Compliance:
    """Compliance of a serial chain at joint values q (P, n) (rad, mm)."""
    q = np.atleast_2d(np.asarray(q, float))
    M = _tool_map(chain.forward(q)[:, :3, 3])
    Ds, cs = [], []
    for el in elements:
        scr, c = _element_limb_screws(el, [chain], [q])
        Ds.append(np.swapaxes(M @ scr[0], 1, 2))
        cs.append(c)
    return _assemble(Ds, cs, [e.name for e in elements], [e.source for e in elements],
                     q.shape[0])


def _screws_at(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Spatial deformation screws (P, 6, 6) of a beam frame with axes R (P, 3, 3) at the
    point p (P, 3): translations (0, R e_i), rotations (R e_i, p x R e_i)."""
    S = np.zeros((R.shape[0], 6, 6))
    S[:, 3:, :3] = R
    S[:, :3, 3:] = R
    S[:, 3:, 3:] = np.cross(p[:, :, None], R, axis=1)
    return S


def serial_body_deflection(chain, q: np.ndarray, elements, bodies) -> np.ndarray:
    """Tool deflection (P, 6) (tool-point form) of a serial chain under wrenches on its
    links: ``bodies`` ``[(k, W (P, 6), pc (P, 3))]``, the wrench on the link joint k moves
    (spatial: moment about the base origin, force; N*mm, N) applied at pc (mm, base).

    A link's load passes through every element between it and the base: the springs of
    joints 0..k and the beams of links 0..k-1 whole; its own link's beam from its proximal
    end to the load's point along it (a cantilever loaded there: the sub-beam to that
    point deflects, the rest follows rigidly). Linear: the sum over the bodies."""
    q = np.atleast_2d(np.asarray(q, float))
    P = q.shape[0]
    M = _tool_map(chain.forward(q)[:, :3, 3])
    d = np.zeros((P, 6))
    for el in elements:
        if isinstance(el, JointElement):
            j = _joint_of_slot(chain, el.targets[0][1])
            loads = [W for k, W, _ in bodies if k >= j]
            if not loads:
                continue
            scr, c = _element_limb_screws(el, [chain], [q])
            S = scr[0]                                             # (P, 6, 1)
            g = np.einsum("pdi,pd->pi", S, sum(loads))
            d += np.einsum("pij,pjk,pk->pi", M @ S, c, g)
        elif isinstance(el, BeamElement):
            j = chain.joint_index(el.name)
            site = el.sites[0]
            T = chain.slot_transforms(q, [site.proximal, site.distal])
            R, L = beam_frames(T[:, 0, :3, 3], T[:, 1])
            p0 = T[:, 0, :3, 3]
            whole = [W for k, W, _ in bodies if k > j]
            if whole:
                S = _screws_at(R, T[:, 1, :3, 3])
                g = np.einsum("pdi,pd->pi", S, sum(whole))
                d += np.einsum("pij,pjk,pk->pi", M @ S, el.compliance(L), g)
            for k, W, pc in bodies:
                if k != j:
                    continue
                a = np.clip(np.einsum("pi,pi->p", pc - p0, R[:, :, 0]), 0.0, L)
                S = _screws_at(R, p0 + a[:, None] * R[:, :, 0])
                g = np.einsum("pdi,pd->pi", S, W)
                d += np.einsum("pij,pjk,pk->pi", M @ S, el.compliance(a), g)
    return d


def _joint_of_slot(chain, slot) -> int:
    """The joint whose ``post`` slot ``slot`` is."""
    for k, sl in enumerate(chain.slots):
        if sl["post"] == slot:
            return k
    raise ValueError(f"slot {slot} is no joint's post slot")


# -- parallel --------------------------------------------------------------------------------
def parallel_compliance(mech, q_nom: list, X: np.ndarray, tool: np.ndarray | None,
                        elements) -> Compliance:
    """Compliance of a parallel mechanism at platform poses X (P, 4, 4) with the limbs'
    nominal joints q_nom [(P, n_i)] (``ParallelPropagator.q_nom``); tool (4, 4) in the
    platform frame (default ``mech.tool``).  Raises PoseError where the platform is
    free (the constraint wrenches do not span the wrench space)."""
    X = np.asarray(X, float)
    tool = mech.tool if tool is None else np.asarray(tool, float)
    P = X.shape[0]
    rows = 3 if mech.spherical else 6
    lc = _length_scale(mech)
    ds = _scales(lc, rows, [])[0]                       # twist scales: w 1, v 1 / lc
    chains = [limb.chain for limb in mech.limbs]
    # constraint wrench bases W_l (rows, r_l), scaled: the trailing left singular vectors
    # of S_l, r_l the largest rank defect along the poses, masked where a pose has less
    Ws = []
    for i, limb in enumerate(mech.limbs):
        pas = limb.passive
        if not pas:
            Ws.append(np.broadcast_to(np.eye(rows), (P, rows, rows)))
            continue
        _, scr = limb_state(limb.chain, q_nom[i], limb.chain.factors()[None])
        dc = _scales(lc, rows, [limb.chain.joint_types[k] for k in pas])[1]
        S = ds[None, :, None] * scr[:, :rows][:, :, pas] * dc[None, None, :]
        U, s, _ = np.linalg.svd(S)
        keep = np.ones((P, rows), bool)
        keep[:, :s.shape[1]] = s <= NULL_RTOL * s[:, :1]
        r = int(keep.sum(axis=1).max())
        Ws.append(U[:, :, rows - r:] * keep[:, None, rows - r:])
    off = np.cumsum([0] + [W.shape[2] for W in Ws])
    R = int(off[-1])
    B = np.concatenate([W.transpose(0, 2, 1) for W in Ws], axis=1)   # (P, R, rows)
    _check_free(mech, X, tool, B, ds)
    # element maps H_e = Wb^T J_e (scaled, (P, R, d)), A = sum_e H_e c_e H_e^T
    Hs, cs = [], []
    A = np.zeros((P, R, R))
    for el in elements:
        scr, c = _element_limb_screws(el, chains, q_nom)
        H = np.zeros((P, R, c.shape[1]))
        for i, s in scr.items():
            H[:, off[i]:off[i + 1]] += Ws[i].transpose(0, 2, 1) @ (ds[None, :, None] *
                                                                   s[:, :rows])
        A += H @ c @ H.transpose(0, 2, 1)
        Hs.append(H)
        cs.append(c)
    a = np.max(np.abs(A), axis=(1, 2))
    a = np.where(a > 0, a, 1.0)
    K = np.zeros((P, R + rows, R + rows))
    K[:, :R, :R] = A / a[:, None, None]
    K[:, :R, R:] = -B
    K[:, R:, :R] = B.transpose(0, 2, 1)
    rhs = np.zeros((R + rows, rows))
    rhs[R:] = np.eye(rows)
    Lam = (np.linalg.pinv(K, rcond=SOLVE_RCOND) @ rhs)[:, :R]       # (P, R, rows)
    # tool-point map of the spatial (scaled) wrench
    p = (X @ tool)[:, :3, 3]
    if mech.spherical:
        M = np.zeros((P, 6, 3))
        M[:, :3] = -lie.skew(p - mech.centre)
        M[:, 3:] = np.eye(3)
    else:
        M = _tool_map(p)
    Mt = (M / ds[None, None, :]).transpose(0, 2, 1)                # tool w -> scaled W'
    Ds = [H.transpose(0, 2, 1) @ Lam @ Mt for H in Hs]
    return _assemble(Ds, cs, [e.name for e in elements], [e.source for e in elements], P)


def _check_free(mech, X, tool, B, ds) -> None:
    """PoseError where the constraint wrenches (B, (P, R, rows), scaled) lose rank."""
    if B.shape[1] == 0:                                 # no limb holds anything
        B = np.zeros((B.shape[0], 1, B.shape[2]))
    _, s, Vh = np.linalg.svd(B)                         # Vh (P, rows, rows)
    if s.shape[1] < B.shape[2]:                         # fewer wrenches than rows
        s = np.concatenate([s, np.zeros((s.shape[0], B.shape[2] - s.shape[1]))], axis=1)
    ratio = s[:, -1] / np.where(s[:, 0] > 0, s[:, 0], 1.0)
    bad = ~(ratio > FREE_RTOL)
    if not bad.any():
        return
    p = int(np.argmax(bad))
    v = Vh[p, -1]
    pt = (X[p] @ tool)[:3, 3]
    if mech.spherical:
        w = v
        dpos = np.cross(w, pt - mech.centre)
        mom, force = v, np.zeros(3)
        wrench = f"moment {_vec(mom)} N*mm about the centre"
    else:
        t = v / ds                                      # spatial (w, v)
        w, dpos = t[:3], t[3:] + np.cross(t[:3], pt)
        Wsp = v * ds                                    # spatial (moment at origin, force)
        force = Wsp[3:]
        mom = Wsp[:3] - np.cross(pt, force)
        wrench = f"force {_vec(force)} N with moment {_vec(mom)} N*mm about the tool point"
    raise PoseError(p, f"trajectory pose {p} at {_describe_pose(X, p, tool)} has a free "
                       f"direction: with the actuators held the limbs do not hold the "
                       f"platform (smallest/largest singular value of the constraint "
                       f"wrenches {ratio[p]:.2g}); the tool moves freely by "
                       f"{_vec(dpos)} mm, {_vec(w)} rad and a tool wrench along "
                       f"{wrench} meets no resistance, so the compliance is not defined; "
                       f"choose poses away from it")


def _vec(v) -> str:
    return "(" + ", ".join(f"{x:.4g}" for x in v) + ")"


def compliance(prop, elements) -> Compliance:
    """Compliance along a serial or parallel propagator's nominal poses."""
    if hasattr(prop, "chain"):
        return serial_compliance(prop.chain, prop.q, elements)
    return parallel_compliance(prop.mech, prop.q_nom, prop.X, prop.mech.tool, elements)
