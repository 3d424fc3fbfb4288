"""Serial (open-chain) mechanisms in one canonical form.

Every description (standard D–H, modified D–H with the Hayati beta, POE in the base
frame, local POE) is converted to

    T(q) = F_0 J_1(q_1) F_1 J_2(q_2) ... J_n(q_n) F_n,

where ``J_k`` is ``Rz(q)`` (revolute) or ``Tz(q)`` (prismatic) in the *joint frame* of
joint k (z along the joint axis, origin on it) and each fixed factor ``F_i`` is a product
of 4x4 *pieces*.  Error sources insert virtual screws between pieces: a :class:`Slot`
``(factor, index)`` names the place right after ``pieces[factor][:index]``.  Because no
insertion depends on the joint values, a perturbed chain is the same product with
per-sample factors ``F_i'(s)``, which is what the exact model evaluates.

Per joint k the named slots are (see ``docs/model.md``):

- ``pre``: in the joint frame just before ``J_k`` (fixed to the parent link) — revolute
  clearance acts here;
- ``post``: just after ``J_k`` (fixed to the child link) — actuation errors act here;
- ``twist``: the joint's local frame for six-component structural twist errors (the
  joint frame for D–H, the local frame for local POE, the base frame at home for POE);
- ``dh.theta`` ... ``dh.beta``: where each D–H parameter's virtual screw acts.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from screwerr.maths import lie

E = np.eye(4)
# unit screws (w, v) in a slot frame
SCREW = {
    "wx": np.array([1.0, 0, 0, 0, 0, 0]),
    "wy": np.array([0, 1.0, 0, 0, 0, 0]),
    "wz": np.array([0, 0, 1.0, 0, 0, 0]),
    "vx": np.array([0, 0, 0, 1.0, 0, 0]),
    "vy": np.array([0, 0, 0, 0, 1.0, 0]),
    "vz": np.array([0, 0, 0, 0, 0, 1.0]),
}
DH_SCREW = {"theta": "wz", "d": "vz", "a": "vx", "alpha": "wx", "beta": "wy"}


@dataclass(frozen=True)
class Slot:
    """Insertion point right after ``pieces[factor][:index]``."""

    factor: int
    index: int


@dataclass
class SerialChain:
    """A serial mechanism in canonical form (see module docstring).

    joint_names, joint_types: per joint, ``"R"`` or ``"P"``.
    pieces: ``n + 1`` lists of (4, 4) arrays; ``F_i = prod(pieces[i])``.
    slots: per joint, a dict of named :class:`Slot`.
    """

    joint_names: list[str]
    joint_types: list[str]
    pieces: list[list[np.ndarray]]
    slots: list[dict[str, Slot]]
    convention: str = "dh"
    description: list[dict] = field(default_factory=list)

    @property
    def n_joints(self) -> int:
        return len(self.joint_types)

    def factors(self) -> np.ndarray:
        """Nominal fixed factors, (n + 1, 4, 4)."""
        return np.stack([_prod(p) for p in self.pieces])

    def slot_offset(self, slot: Slot) -> np.ndarray:
        """Transform from the start of factor ``slot.factor`` to the slot, (4, 4)."""
        return _prod(self.pieces[slot.factor][: slot.index])

    def joint_index(self, name: str) -> int:
        return self.joint_names.index(name)

    # -- kinematics ----------------------------------------------------------------
    def joint_motion(self, q: np.ndarray) -> np.ndarray:
        """``J_k(q_k)`` for all joints: q (..., n) -> (..., n, 4, 4)."""
        q = np.asarray(q, dtype=np.float64)
        out = np.broadcast_to(E, q.shape + (4, 4)).copy()
        for k, jt in enumerate(self.joint_types):
            if jt == "R":
                c, s = np.cos(q[..., k]), np.sin(q[..., k])
                out[..., k, 0, 0] = c
                out[..., k, 0, 1] = -s
                out[..., k, 1, 0] = s
                out[..., k, 1, 1] = c
            else:
                out[..., k, 2, 3] = q[..., k]
        return out

    def prefixes(self, q: np.ndarray, factors: np.ndarray | None = None) -> np.ndarray:
        """Base-to-factor-start transforms ``F_0 J_1 ... J_i`` for i = 0..n.

        q (..., n) -> (..., n + 1, 4, 4); entry i maps the frame at the start of factor i
        into the base frame.  ``factors`` (..., n + 1, 4, 4) defaults to the nominal ones.
        """
        if factors is None:
            factors = self.factors()
        J = self.joint_motion(q)
        shape = np.broadcast_shapes(J.shape[:-3], factors.shape[:-3])
        out = np.empty(shape + (self.n_joints + 1, 4, 4))
        out[..., 0, :, :] = np.eye(4)
        A = np.broadcast_to(np.eye(4), shape + (4, 4))
        for k in range(self.n_joints):
            A = A @ factors[..., k, :, :] @ J[..., k, :, :]
            out[..., k + 1, :, :] = A
        return out

    def forward(self, q: np.ndarray, factors: np.ndarray | None = None) -> np.ndarray:
        """Tool pose ``T(q)``: q (..., n) -> (..., 4, 4) (mm)."""
        if factors is None:
            factors = self.factors()
        pre = self.prefixes(q, factors)
        return pre[..., -1, :, :] @ factors[..., -1, :, :]

    def slot_transforms(self, q: np.ndarray, slots: list[Slot]) -> np.ndarray:
        """Base-to-slot transforms: q (P, n) -> (P, len(slots), 4, 4)."""
        pre = self.prefixes(q)
        offs = np.stack([self.slot_offset(s) for s in slots]) if slots else np.zeros((0, 4, 4))
        idx = [s.factor for s in slots]
        return pre[:, idx, :, :] @ offs[None]

    def joint_screws(self, q: np.ndarray) -> np.ndarray:
        """Spatial joint screws (the manipulator Jacobian), q (P, n) -> (P, 6, n)."""
        slots = [self.slots[k]["post"] for k in range(self.n_joints)]
        X = self.slot_transforms(q, slots)
        xi = np.stack([SCREW["wz"] if t == "R" else SCREW["vz"] for t in self.joint_types])
        cols = np.einsum("pkij,kj->pki", lie.adjoint(X), xi)
        return np.moveaxis(cols, 1, 2)


def _prod(mats: list[np.ndarray]) -> np.ndarray:
    out = np.eye(4)
    for m in mats:
        out = out @ m
    return out


def _frame_on_axis(axis: np.ndarray, point: np.ndarray) -> np.ndarray:
    """A frame with z along ``axis`` and origin at ``point`` (4, 4).

    x is chosen deterministically: the base axis least aligned with z, orthogonalised.
    """
    z = np.asarray(axis, float) / np.linalg.norm(axis)
    helper = np.eye(3)[int(np.argmin(np.abs(z)))]
    x = helper - z * (helper @ z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    H = np.eye(4)
    H[:3, 0], H[:3, 1], H[:3, 2], H[:3, 3] = x, y, z, point
    return H


def _placement(p) -> np.ndarray:
    if p is None:
        return np.eye(4)
    return lie.xyz_rpy_transform(np.asarray(p.xyz, float), np.asarray(p.rpy, float))


def from_dh(joints, *, base=None, tool=None, modified: bool = False,
            names=None) -> SerialChain:
    """Standard or modified (Craig) D–H with the Hayati ``beta``.

    Standard:  ``T_i = Rz(theta_i + q_i) Tz(d_i) Tx(a_i) Rx(alpha_i) Ry(beta_i)``
    (P joint: ``Tz(d_i + q_i)``).
    Modified:  ``T_i = Rx(alpha_i) Ry(beta_i) Tx(a_i) Rz(theta_i + q_i) Tz(d_i)``.
    ``joints``: objects with name, type, theta, d, a, alpha, beta (mm, rad).
    """
    n = len(joints)
    names = [j.name for j in joints]
    types = [j.type for j in joints]
    pieces: list[list[np.ndarray]] = [[_placement(base)]] + [[] for _ in range(n)]
    slots: list[dict[str, Slot]] = []
    for k, j in enumerate(joints):
        if not modified:
            # joint k moves about z of the frame that ends factor k
            f = k + 1
            pieces[f] = [lie.rot_z(j.theta) @ lie.trans_z(j.d),
                         lie.trans_x(j.a) @ lie.rot_x(j.alpha),
                         lie.rot_y(j.beta)]
            sl = {"post": Slot(f, 0), "dh.theta": Slot(f, 1), "dh.d": Slot(f, 1),
                  "dh.a": Slot(f, 2), "dh.alpha": Slot(f, 2), "dh.beta": Slot(f, 3)}
        else:
            f = k
            start = len(pieces[f])
            pieces[f] += [lie.rot_x(j.alpha), lie.rot_y(j.beta), lie.trans_x(j.a),
                          lie.rot_z(j.theta) @ lie.trans_z(j.d)]
            sl = {"post": Slot(f + 1, 0), "dh.alpha": Slot(f, start + 1),
                  "dh.beta": Slot(f, start + 2), "dh.a": Slot(f, start + 3),
                  "dh.theta": Slot(f, start + 4), "dh.d": Slot(f, start + 4)}
        slots.append(sl)
    pieces[n].append(_placement(tool))
    # 'pre' (and 'twist') = the joint frame just before J_k: the end of factor k as it
    # stands before the later pieces are appended
    for k in range(n):
        end = Slot(k, len(pieces[k]))
        slots[k]["pre"] = end
        slots[k]["twist"] = end
    desc = [dict(name=j.name, type=j.type, theta=j.theta, d=j.d, a=j.a, alpha=j.alpha,
                 beta=j.beta) for j in joints]
    return SerialChain(names, types, pieces, slots,
                       convention="mdh" if modified else "dh", description=desc)


def from_poe(axes, points, types, names, home, *, base=None) -> SerialChain:
    """POE in the base frame: ``T(q) = B exp(S_1 q_1) ... exp(S_n q_n) M``.

    axes, points: (n, 3) joint axis directions and points on them at home (mm);
    ``S_k = (s, p x s)`` for R and ``(0, s)`` for P.  ``home``: the tool pose M (4, 4).
    Structural twist errors of joint k are expressed in the base frame at home and
    inserted just before ``exp(S_k q_k)``.
    """
    n = len(types)
    B = _placement(base)
    H = [_frame_on_axis(a, p if t == "R" else np.zeros(3))
         for a, p, t in zip(axes, points, types)]
    pieces: list[list[np.ndarray]] = [[B]]
    slots = []
    for k in range(n):
        twist_slot = Slot(k, len(pieces[k]))
        pieces[k].append(H[k])
        pieces.append([lie.inverse(H[k])])
        slots.append({"twist": twist_slot, "pre": Slot(k, len(pieces[k])),
                      "post": Slot(k + 1, 0)})
    pieces[n].append(np.asarray(home, float))
    desc = [dict(name=nm, type=t, axis=list(map(float, a)), point=list(map(float, p)))
            for nm, t, a, p in zip(names, types, axes, points)]
    return SerialChain(list(names), list(types), pieces, slots, convention="poe",
                       description=desc)


def from_local_poe(frames, axes, points, types, names, *, base=None,
                   tool=None) -> SerialChain:
    """Local POE: ``T(q) = B prod_k (T_k0 exp(xi_k q_k)) Tool``.

    frames: (n, 4, 4) fixed transforms ``T_k0`` from the previous joint's local frame;
    axes, points: (n, 3) the joint axis in its local frame.  Structural twist errors of
    joint k act in its local frame: ``T_k0 exp(dxi_k) exp(xi_k q_k)``.
    """
    n = len(types)
    pieces: list[list[np.ndarray]] = [[_placement(base)]]
    slots = []
    for k in range(n):
        H = _frame_on_axis(axes[k], points[k] if types[k] == "R" else np.zeros(3))
        pieces[k].append(np.asarray(frames[k], float))
        twist_slot = Slot(k, len(pieces[k]))
        pieces[k].append(H)
        pieces.append([lie.inverse(H)])
        slots.append({"twist": twist_slot, "pre": Slot(k, len(pieces[k])),
                      "post": Slot(k + 1, 0)})
    pieces[n].append(_placement(tool))
    desc = [dict(name=nm, type=t, axis=list(map(float, a)), point=list(map(float, p)))
            for nm, t, a, p in zip(names, types, axes, points)]
    return SerialChain(list(names), list(types), pieces, slots, convention="local-poe",
                       description=desc)


def from_config(mech) -> SerialChain:
    """Build the canonical chain from a validated ``SerialMechanism`` config."""
    conv = mech.convention
    names = [j.name for j in mech.joints]
    types = [j.type for j in mech.joints]
    if conv in ("dh", "mdh"):
        return from_dh(mech.joints, base=mech.base, tool=mech.tool, modified=conv == "mdh")
    axes = np.array([j.axis for j in mech.joints], float)
    points = np.array([j.point for j in mech.joints], float)
    if conv == "poe":
        M = _placement(mech.home)
        if mech.tool is not None:
            M = M @ _placement(mech.tool)
        return from_poe(axes, points, types, names, M, base=mech.base)
    frames = np.stack([_placement(j.frame) for j in mech.joints])
    return from_local_poe(frames, axes, points, types, names, base=mech.base,
                          tool=mech.tool)
