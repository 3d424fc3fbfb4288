"""A small 3-D frame finite element model: the test oracle for screwerr's compliance.

Test-only and independent of screwerr (numpy and scipy only).  Textbook linear statics:

- **Nodes** in 3-D, six degrees of freedom each, global axes:
  ``(ux, uy, uz, rx, ry, rz)`` (mm, rad); the matching nodal loads are
  ``(fx, fy, fz, mx, my, mz)`` (N, N*mm), moments about the node.
- **Beam elements** (12 DOF, Euler-Bernoulli, no shear deformation): E, G, A, Iy, Iz,
  J; local x from node i to node j, local z from a reference vector made normal to x
  (y = z x x).  ``Iz`` is the second moment for bending in the local x-y plane (the v,
  theta_z pair), ``Iy`` for the x-z plane (w, theta_y).  The stiffness matrix is the
  standard one (Przemieniecki, *Theory of Matrix Structural Analysis*, eq. 5.116;
  McGuire, Gallagher & Ziemian, *Matrix Structural Analysis*, eq. 4.34), written out term
  by term in :func:`beam_stiffness_local` and carried to global axes by
  ``T^T k T`` with ``T = diag(lam, lam, lam, lam)``, ``lam`` the rows x, y, z.  For end
  loads the cubic shape functions are exact, so one element per member is exact.
- **Springs** between two nodes along an axis (translation or rotation).
- **Constraints** (homogeneous, linear, small displacements): fixed supports, rigid
  links (a slave node carried by a master node: ``u_s = u_m + theta_m x r``,
  ``theta_s = theta_m``), and joints between coincident nodes of two bodies:

  ========== ======================================================================
  kind       tied (relative displacement of node b with respect to node a)
  ========== ======================================================================
  ``S``      the three translations
  ``R``      translations, and the rotations normal to ``axis``
  ``U``      translations, and the rotation along ``axis1 x axis2``
  ``P``      rotations, and the translations normal to ``axis``
  ``weld``   everything
  ========== ======================================================================

  An actuated joint held by its drive is a ``weld`` (rigid drive) or an ``R``/``P``
  joint with a spring of stiffness ``k`` about/along its axis (:meth:`Frame.joint`).

The constraints ``B u = 0`` are imposed by a null-space transformation ``u = N y``
(``N`` an orthonormal basis of the null space of ``B``, from the SVD, on scaled
variables: rotations times a length ``Lc``) or, as a second route, by Lagrange
multipliers; :meth:`Frame.compliance` returns the 6 x 6 compliance of one node, rows
``(dx, dy, dz, rx, ry, rz)``, columns ``(fx, fy, fz, mx, my, mz)``, global (base) axes —
screwerr's "tool-point form" when the node is the tool point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla


def unit(v) -> np.ndarray:
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def skew(r) -> np.ndarray:
    x, y, z = np.asarray(r, float)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


# -- sections ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Section:
    """Section constants: A (mm^2), Iy, Iz, J (mm^4); material E, G (N/mm^2)."""

    E: float
    G: float
    A: float
    Iy: float
    Iz: float
    J: float


def round_section(d: float, E: float, G: float) -> Section:
    """Solid round bar of diameter d."""
    A = np.pi * d ** 2 / 4.0
    I = np.pi * d ** 4 / 64.0
    return Section(E, G, A, I, I, 2.0 * I)


def rect_section(b: float, h: float, E: float, G: float, J: float | None = None) -> Section:
    """Rectangle, ``b`` along local y and ``h`` along local z: Iz = h b^3 / 12 (bending in
    the x-y plane), Iy = b h^3 / 12.  ``J`` defaults to the polar moment ``Iy + Iz``
    (any positive number does for a comparison of models)."""
    Iy = b * h ** 3 / 12.0
    Iz = h * b ** 3 / 12.0
    return Section(E, G, b * h, Iy, Iz, Iy + Iz if J is None else J)


# -- element matrices ------------------------------------------------------------------------
def beam_stiffness_local(L: float, s: Section) -> np.ndarray:
    """12 x 12 Euler-Bernoulli frame element stiffness, local axes, DOF order
    ``(u1, v1, w1, tx1, ty1, tz1, u2, v2, w2, tx2, ty2, tz2)``."""
    E, G, A, Iy, Iz, J = s.E, s.G, s.A, s.Iy, s.Iz, s.J
    k = np.zeros((12, 12))
    # axial
    a = E * A / L
    k[0, 0] = k[6, 6] = a
    k[0, 6] = -a
    # torsion
    t = G * J / L
    k[3, 3] = k[9, 9] = t
    k[3, 9] = -t
    # bending in the x-y plane: v (1, 7) and theta_z (5, 11), Iz
    b = E * Iz
    k[1, 1] = k[7, 7] = 12 * b / L ** 3
    k[1, 7] = -12 * b / L ** 3
    k[1, 5] = k[1, 11] = 6 * b / L ** 2
    k[5, 7] = k[7, 11] = -6 * b / L ** 2
    k[5, 5] = k[11, 11] = 4 * b / L
    k[5, 11] = 2 * b / L
    # bending in the x-z plane: w (2, 8) and theta_y (4, 10), Iy (signs: theta_y = -dw/dx)
    c = E * Iy
    k[2, 2] = k[8, 8] = 12 * c / L ** 3
    k[2, 8] = -12 * c / L ** 3
    k[2, 4] = k[2, 10] = -6 * c / L ** 2
    k[4, 8] = k[8, 10] = 6 * c / L ** 2
    k[4, 4] = k[10, 10] = 4 * c / L
    k[4, 10] = 2 * c / L
    iu = np.triu_indices(12, 1)
    k[(iu[1], iu[0])] = k[iu]
    return k


def beam_axes(xi, xj, zref) -> np.ndarray:
    """Rows: local x (i -> j), y, z; z = ``zref`` made normal to x, y = z x x."""
    x = unit(np.asarray(xj, float) - np.asarray(xi, float))
    z = np.asarray(zref, float) - x * np.dot(zref, x)
    if np.linalg.norm(z) < 1e-9 * np.linalg.norm(zref):
        raise ValueError("beam reference vector parallel to the beam")
    z = unit(z)
    y = np.cross(z, x)
    return np.stack([x, y, z])


# -- the model --------------------------------------------------------------------------------
class Frame:
    """A frame structure: nodes, beams, springs, constraints (see the module docstring)."""

    def __init__(self) -> None:
        self.xyz: list[np.ndarray] = []
        self.names: list[str] = []
        self._k: list[tuple[list[int], np.ndarray, object]] = []   # (dofs, matrix, tag)
        self._rows: list[tuple[list[int], np.ndarray]] = []   # constraint rows
        self.beams: list[dict] = []

    # nodes
    def node(self, xyz, name: str = "") -> int:
        self.xyz.append(np.asarray(xyz, float).copy())
        self.names.append(name)
        return len(self.xyz) - 1

    @property
    def n_nodes(self) -> int:
        return len(self.xyz)

    @staticmethod
    def dofs(n: int) -> list[int]:
        return list(range(6 * n, 6 * n + 6))

    # elements
    def beam(self, i: int, j: int, section: Section, zref, tag=None) -> None:
        """A beam from node i to node j; local z from ``zref`` (see :func:`beam_axes`).
        ``tag``: a label for :meth:`work`."""
        L = float(np.linalg.norm(self.xyz[j] - self.xyz[i]))
        if not L > 0:
            raise ValueError("zero-length beam")
        lam = beam_axes(self.xyz[i], self.xyz[j], zref)
        T = np.zeros((12, 12))
        for b in range(4):
            T[3 * b:3 * b + 3, 3 * b:3 * b + 3] = lam
        k = T.T @ beam_stiffness_local(L, section) @ T
        self._k.append((self.dofs(i) + self.dofs(j), k, tag))
        self.beams.append(dict(i=i, j=j, L=L, axes=lam, section=section))

    def spring(self, a: int, b: int, axis, k: float, rotational: bool, tag=None) -> None:
        """Spring of stiffness k on the relative translation (or rotation) of node b with
        respect to node a along ``axis``: energy ``k/2 (axis . (d_b - d_a))^2``."""
        e = unit(axis)
        off = 3 if rotational else 0
        g = np.concatenate([-e, e])
        idx = [6 * a + off + c for c in range(3)] + [6 * b + off + c for c in range(3)]
        self._k.append((idx, k * np.outer(g, g), tag))

    # constraints
    def _tie(self, a: int | None, b: int, vec, rotational: bool) -> None:
        """Row: ``vec . (d_b - d_a) = 0`` (``a`` None: ``vec . d_b = 0``)."""
        e = np.asarray(vec, float)
        off = 3 if rotational else 0
        idx = [6 * b + off + c for c in range(3)]
        val = list(e)
        if a is not None:
            idx += [6 * a + off + c for c in range(3)]
            val += list(-e)
        self._rows.append((idx, np.array(val)))

    def fix(self, n: int, translations: bool = True, rotations: bool = True) -> None:
        """Support: the node's translations and/or rotations held at zero."""
        for rot, on in ((False, translations), (True, rotations)):
            if on:
                for e in np.eye(3):
                    self._tie(None, n, e, rot)

    def rigid(self, master: int, slave: int) -> None:
        """Slave node carried rigidly by the master: u_s - u_m + r x theta_m = 0,
        theta_s - theta_m = 0, r = x_s - x_m."""
        r = self.xyz[slave] - self.xyz[master]
        S = skew(r)            # theta x r = -S theta
        for c in range(3):
            idx = self.dofs(slave)[:3] + self.dofs(master)
            val = np.concatenate([np.eye(3)[c], -np.eye(3)[c], S[c]])
            self._rows.append((idx, val))
        for e in np.eye(3):
            self._tie(master, slave, e, True)

    def joint(self, a: int, b: int, kind: str, axis=None, axis2=None,
              k: float | None = None, tag=None) -> None:
        """A joint between the coincident nodes a (body 1) and b (body 2).

        kind ``S``, ``R`` (about ``axis``), ``U`` (``axis`` on body 1, ``axis2`` on body
        2), ``P`` (along ``axis``) or ``weld``.  ``k``: for R and P, a spring about /
        along the axis (the joint's drive); without it that motion is free.
        """
        gap = np.linalg.norm(self.xyz[a] - self.xyz[b])
        if gap > 1e-9 * (1.0 + np.linalg.norm(self.xyz[a])):
            raise ValueError("joint nodes must coincide")
        I3 = np.eye(3)
        if kind == "weld":
            for rot in (False, True):
                for e in I3:
                    self._tie(a, b, e, rot)
            return
        if kind in ("S", "R", "U"):
            for e in I3:
                self._tie(a, b, e, False)
        if kind == "S":
            return
        if kind == "U":
            n = unit(np.cross(axis, axis2))
            self._tie(a, b, n, True)
            return
        if kind not in ("R", "P"):
            raise ValueError(kind)
        s = unit(axis)
        # two directions normal to the axis
        h = I3[int(np.argmin(np.abs(s)))]
        n1 = unit(h - s * np.dot(h, s))
        n2 = np.cross(s, n1)
        rot = kind == "R"
        for e in (n1, n2):
            self._tie(a, b, e, rot)               # R: rotations normal; P: translations
        if kind == "P":
            for e in I3:
                self._tie(a, b, e, True)
        if k is not None:
            self.spring(a, b, s, k, rotational=rot, tag=tag)

    # assembly and solution
    def length_scale(self) -> float:
        X = np.array(self.xyz)
        Lc = float(np.max(np.linalg.norm(X - X.mean(axis=0), axis=1))) if len(X) > 1 else 1.0
        return Lc if Lc > 0 else 1.0

    def matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """Global stiffness K (6N, 6N) and constraint matrix B (m, 6N)."""
        nd = 6 * self.n_nodes
        K = np.zeros((nd, nd))
        for idx, k, _ in self._k:
            K[np.ix_(idx, idx)] += k
        B = np.zeros((len(self._rows), nd))
        for r, (idx, val) in enumerate(self._rows):
            np.add.at(B[r], idx, val)
        return K, B

    def influence(self, node: int, method: str = "nullspace") -> np.ndarray:
        """U (6N, 6): every nodal displacement (mm, rad) per unit load component
        ``(fx, fy, fz, mx, my, mz)`` (N, N*mm; moments about the node) applied at
        ``node``.  ``method``: ``"nullspace"`` or ``"lagrange"``."""
        K, B = self.matrices()
        nd = K.shape[0]
        Lc = self.length_scale()
        # scaled variables y: translations, rotations * Lc  (u = S y)
        s = np.tile(np.r_[1.0, 1.0, 1.0, 1.0 / Lc, 1.0 / Lc, 1.0 / Lc], self.n_nodes)
        Ks = s[:, None] * K * s[None, :]
        Bs = B * s[None, :]
        Bs /= np.linalg.norm(Bs, axis=1, keepdims=True)
        sel = np.zeros((nd, 6))
        sel[self.dofs(node), np.arange(6)] = 1.0
        Fs = s[:, None] * sel                               # loads in scaled variables
        if method == "nullspace":
            N = sla.null_space(Bs, rcond=1e-12)
            Kr = N.T @ Ks @ N
            Kr = 0.5 * (Kr + Kr.T)
            ev = np.linalg.eigvalsh(Kr)
            if not ev[0] > 1e-11 * ev[-1]:
                raise np.linalg.LinAlgError(
                    f"the structure is a mechanism (stiffness eigenvalue ratio "
                    f"{ev[0] / ev[-1]:.3g})")
            Y = N @ sla.cho_solve(sla.cho_factor(Kr), N.T @ Fs)
        elif method == "lagrange":
            m = Bs.shape[0]
            A = np.block([[Ks, Bs.T], [Bs, np.zeros((m, m))]])
            rhs = np.vstack([Fs, np.zeros((m, 6))])
            Y = np.linalg.solve(A, rhs)[:nd]
        else:
            raise ValueError(method)
        return s[:, None] * Y                               # back to (mm, rad)

    def compliance(self, node: int, method: str = "nullspace") -> np.ndarray:
        """6 x 6 compliance of ``node``: its displacement (3 translations, 3 rotations,
        global axes) per unit load (3 forces, 3 moments about the node) applied at it."""
        C = self.influence(node, method)[self.dofs(node)]
        return 0.5 * (C + C.T)

    def work(self, u: np.ndarray) -> dict:
        """Per tag, ``u_e^T K_e u_e`` (twice the strain energy) of the tagged elements
        for the nodal displacements u (6N,); the sum over all elements is ``w^T u``."""
        out: dict = {}
        for idx, k, tag in self._k:
            ue = u[idx]
            out[tag] = out.get(tag, 0.0) + float(ue @ k @ ue)
        return out


# -- helpers for comparisons ---------------------------------------------------------------
def rel_error(A, B) -> float:
    """Largest error of A against B over the four 3 x 3 blocks (translation/rotation x
    force/moment), block (i, j) relative to ``sqrt(|B_ii| |B_jj|)`` (Frobenius norms):
    the natural size of that block, whatever the length unit."""
    A, B = np.asarray(A, float), np.asarray(B, float)
    blk = {(i, j): (slice(3 * i, 3 * i + 3), slice(3 * j, 3 * j + 3))
           for i in (0, 1) for j in (0, 1)}
    nrm = {i: np.linalg.norm(B[(...,) + blk[i, i]], axis=(-2, -1)) for i in (0, 1)}
    worst = 0.0
    for (i, j), (r, c) in blk.items():
        err = np.linalg.norm(A[..., r, c] - B[..., r, c], axis=(-2, -1))
        worst = max(worst, float(np.max(err / np.sqrt(nrm[i] * nrm[j]))))
    return worst
