"""Exact and first-order propagation of virtual screws through a serial chain.

``SerialPropagator`` is prepared once per study (nominal poses, joint trig tables, the
error Jacobian) and then maps blocks of screw magnitudes ``delta`` (S, m) to error
values (S, P, 8): ``dx, dy, dz, dpos`` (mm), ``rx, ry, rz, drot`` (rad), base frame.

- exact: per-sample fixed factors ``F_i'`` with ``exp(sum delta_j xi_j)`` inserted at
  each source's slots (in tolerance-entry order within a slot), then the compiled chain
  product for every pose;
- first order: ``dx = J(pose) delta`` with the columns of ``J`` the virtual screws carried
  to the base frame by the adjoint of the chain up to their slot, and the position error
  of the tool point ``v + w x p0`` — one matrix product per block.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from screwerr.propagation import serial_kernels as kernels
from screwerr.maths import lie
from screwerr.model.mechanisms.serial import SerialChain

COLUMNS = ["dx_mm", "dy_mm", "dz_mm", "dpos_mm", "rx_rad", "ry_rad", "rz_rad", "drot_rad"]


@dataclass(frozen=True)
class _Insert:
    index: int          # position within the factor's pieces
    cols: np.ndarray    # columns of delta driving this insert
    xis: np.ndarray     # (len(cols), 6) unit screws


_FACTOR_LOCK = threading.Lock()
_RANK_GAIN = 0.85       # use the factors when r <= 0.85 m
_PARALLEL = 16          # rows parallel to 16 eps (relative) are one row to first order


def _merged(J: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Factors ``A`` (m, r), ``B`` (r, n) of ``J`` (m, n) with each row of ``J`` a multiple of
    one of the ``r`` rows of ``B``, to rounding (:attr:`Propagator.jacobian_factors`)."""
    m = J.shape[0]
    eps = np.finfo(np.float64).eps
    norms = np.linalg.norm(J, axis=1)
    reps: list[int] = []
    A = np.zeros((m, m))
    for j in range(m):
        for g, i in enumerate(reps):
            a = J[i] @ J[j] / (norms[i] * norms[i]) if norms[i] else 0.0
            if np.linalg.norm(J[j] - a * J[i]) <= _PARALLEL * eps * norms[j]:
                A[j, g] = a
                break
        else:
            A[j, len(reps)] = 1.0
            reps.append(j)
    r = len(reps)
    if r > _RANK_GAIN * m:
        return None
    return np.ascontiguousarray(A[:, :r]), np.ascontiguousarray(J[reps])


class Propagator:
    """What the serial and the parallel propagators share: per-thread work arrays and
    the first-order model, one GEMM through ``jacobian`` (P, 6, m); the subclass provides
    ``_error_jacobian()``, ``m``, ``n_poses`` and a ``threading.local`` ``_local``.

    Picklable (a plan goes to the worker processes of a Dask cluster): the per-thread
    work arrays are not sent, each process makes its own."""

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state.pop("_local", None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._local = threading.local()

    def scratch(self, name: str, shape: tuple[int, ...]) -> np.ndarray:
        """A per-thread work array, reused from block to block.

        Fresh multi-megabyte arrays cost more in page faults than the kernels that fill
        them; each worker thread keeps its own.
        """
        buf = getattr(self._local, name, None)
        if buf is None or buf.shape != shape:
            buf = np.empty(shape)
            setattr(self._local, name, buf)
        return buf

    @property
    def jacobian(self) -> np.ndarray:
        """Error Jacobian (P, 6, m): rows dx, dy, dz (mm), rx, ry, rz (rad), from the
        subclass's ``_error_jacobian`` (built once)."""
        if getattr(self, "_J", None) is None:
            self._J = self._error_jacobian()
        return self._J

    @property
    def jacobian_matrix(self) -> np.ndarray:
        """The Jacobian laid out for one GEMM: (m, P * 6), C-contiguous."""
        if getattr(self, "_Jm", None) is None:
            self._Jm = np.ascontiguousarray(
                np.transpose(self.jacobian, (2, 0, 1)).reshape(self.m, -1))
        return self._Jm

    @property
    def jacobian_factors(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(A, B)``, ``A`` (m, r) and ``B`` (r, P * 6) with ``A @ B`` equal to
        :attr:`jacobian_matrix` to rounding, where ``r`` is well below ``m``; else None.

        Virtual screws often act alike to first order: an encoder error and a D–H theta
        error turn the same axis, a pin clearance and a D–H offset shift along the same
        line. Rows of the Jacobian that are multiples of an earlier row to 16 eps
        (relative) are merged: ``B`` holds the distinct rows and ``A`` the multiples, so
        ``delta @ A`` sums the screws that act alike before the one large product.
        """
        if not hasattr(self, "_factors"):
            with _FACTOR_LOCK:
                if not hasattr(self, "_factors"):
                    self._factors = _merged(self.jacobian_matrix)
        return self._factors

    def linear_work(self, delta: np.ndarray) -> tuple:
        """The operands ``(A, T, B, G)`` of :func:`kernels.linear_rows` for ``delta``
        (S, m), m > 0: the merged factors (``A`` empty and ``T = delta`` without them) and
        this thread's work arrays."""
        S = delta.shape[0]
        f = self.jacobian_factors
        if f is None:
            A, T, B = np.zeros((0, 0)), delta, self.jacobian_matrix
        else:
            A, B = f
            T = self.scratch("T", (S, A.shape[1]))
        G = self.scratch("G", (min(S, kernels.CHUNK), B.shape[1]))
        return A, T, B, G

    def linear(self, delta: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """First-order errors, delta (S, m) -> (S, P, 8): the product through the merged
        factors, where they exist, in row chunks, then the norms (one compiled call)."""
        S, P = delta.shape[0], self.n_poses
        if out is None:
            out = np.empty((S, P, kernels.N_OUT))
        if not self.m:
            kernels.linear_finish(np.zeros((S, P, 6)), out)
            return out
        delta = np.ascontiguousarray(delta, dtype=np.float64)
        kernels.linear_rows(delta, *self.linear_work(delta), out, kernels.CHUNK)
        return out


class SerialPropagator(Propagator):
    """Exact and first-order error models of one chain along one trajectory.

    chain: the canonical chain; sources: error sources (their screws fix the columns of
    ``delta``); q: (P, n) joint values along the trajectory (rad, mm).
    """

    def __init__(self, chain: SerialChain, sources, q: np.ndarray) -> None:
        self.chain = chain
        self.q = np.ascontiguousarray(q, dtype=np.float64)
        self.screws = [vs for src in sources for vs in src.screws]
        self.m = len(self.screws)
        self.program = FactorProgram(
            chain, [(order, vs.slot, vs.xi) for order, src in enumerate(sources)
                    for vs in src.screws])
        # -- nominal poses and tables ---------------------------------------------------
        self.nominal = chain.forward(self.q)                     # (P, 4, 4)
        self.R0 = np.ascontiguousarray(self.nominal[:, :3, :3])
        self.p0 = np.ascontiguousarray(self.nominal[:, :3, 3])
        self._trig = (np.ascontiguousarray(np.cos(self.q).T),
                      np.ascontiguousarray(np.sin(self.q).T),
                      np.ascontiguousarray(self.q.T))
        self._nom = kernels.nominal_tiles(*self._trig, self.R0, self.p0)
        self.jtype = np.array([0 if t == "R" else 1 for t in chain.joint_types], np.int8)
        self._local = threading.local()

    @property
    def n_poses(self) -> int:
        return self.q.shape[0]

    # -- exact -------------------------------------------------------------------------
    def perturbed_factors(self, delta: np.ndarray, out: np.ndarray | None = None
                          ) -> np.ndarray:
        """Per-sample fixed factors (top three rows), delta (S, m) -> (S, n + 1, 3, 4)."""
        return self.program.perturbed_factors(delta, out)

    def perturbed_factors_reference(self, delta: np.ndarray) -> np.ndarray:
        """Per-sample fixed factors by numpy products and ``lie.exp_se3``: (S, n + 1, 4, 4)."""
        return self.program.perturbed_factors_reference(delta)

    def exact(self, delta: np.ndarray, out: np.ndarray | None = None,
              reference: tuple | None = None) -> np.ndarray:
        """Exact errors, delta (S, m) -> (S, P, 8) (one compiled call); against the nominal
        tool poses, or ``reference`` ``(nom, R0, p0)`` (another reference, with its
        :func:`kernels.nominal_tiles`: a deflection composed, see
        :meth:`~screwerr.propagation.elastic.Elastic.exact_reference`)."""
        if out is None:
            out = np.empty((delta.shape[0], self.n_poses, kernels.N_OUT))
        # the kernel writes C-contiguous rows (one compiled version): a view such as the
        # exact columns of model "both" gets them through a work array
        dst = out if out.flags.c_contiguous else self.scratch("exact_out", out.shape)
        if not self.m:
            nom, R0, p0 = reference or (self._nom, self.R0, self.p0)
            F = self.perturbed_factors(delta)
            kernels.serial_exact(F, nom, self.jtype, R0, p0, dst)
        else:
            delta = np.ascontiguousarray(delta, dtype=np.float64)
            kernels.exact_rows(delta, *self.exact_work(delta, reference), dst,
                               kernels.CHUNK)
        if dst is not out:
            out[...] = dst
        return out

    def exact_work(self, delta: np.ndarray, reference: tuple | None = None) -> tuple:
        """The operands of :func:`kernels.exact_rows` for ``delta`` (S, m), m > 0:
        ``(W, tw, consts, prog, F)`` of the factor program (``tw = delta @ W``) with this
        thread's work arrays, and ``(nom, jtype, R0, p0)`` of the chain (``nom`` the
        per-pose tables of :func:`kernels.nominal_tiles`; ``reference`` ``(nom, R0, p0)``
        instead of the nominal ones)."""
        fp, S = self.program, delta.shape[0]
        tw = self.scratch("tw", (S, fp._n_inserts * 6))
        F = self.scratch("F", (S, len(self.chain.pieces), 3, 4))
        nom, R0, p0 = reference or (self._nom, self.R0, self.p0)
        return (fp._W, tw, fp._consts, fp._prog, F, nom, self.jtype, R0, p0)

    def exact_reference(self, delta: np.ndarray) -> np.ndarray:
        """Exact errors by plain 4x4 products and ``lie.log``: the kernel's test oracle."""
        F = self.perturbed_factors_reference(delta)              # (S, n+1, 4, 4)
        T = self.chain.forward(self.q[None, :, :], F[:, None])   # (S, P, 4, 4)
        return error_columns(T, self.nominal)

    # -- first order ----------------------------------------------------------------------
    def _error_jacobian(self) -> np.ndarray:
        P = self.n_poses
        J = np.zeros((P, 6, self.m))
        if self.m == 0:
            return J
        slots = [vs.slot for vs in self.screws]
        X = self.chain.slot_transforms(self.q, slots)           # (P, m, 4, 4)
        xi = np.stack([vs.xi for vs in self.screws])            # (m, 6)
        spatial = np.einsum("pmij,mj->pmi", lie.adjoint(X), xi)  # (P, m, 6)
        w, v = spatial[..., :3], spatial[..., 3:]
        J[:, 0:3, :] = np.moveaxis(v + np.cross(w, self.p0[:, None, :]), 1, 2)
        J[:, 3:6, :] = np.moveaxis(w, 1, 2)
        return J



class FactorProgram:
    """The per-sample fixed factors of one chain with virtual screws inserted.

    screws: ``(order, slot, xi)`` per column of ``delta``; inserts at one slot go in
    ``order`` (the tolerance entry), each ``exp(sum_j delta_j xi_j)`` over its columns.
    Picklable like :class:`Propagator` (its per-thread work arrays stay behind).
    """

    __getstate__ = Propagator.__getstate__
    __setstate__ = Propagator.__setstate__

    def __init__(self, chain: SerialChain, screws) -> None:
        self.chain = chain
        self.m = len(screws)
        self._factors = chain.factors()
        self._local = threading.local()
        groups: dict[tuple[int, int, int], list[int]] = {}
        for col, (order, slot, _) in enumerate(screws):
            groups.setdefault((slot.factor, slot.index, order), []).append(col)
        xis = [np.asarray(x, float) for _, _, x in screws]
        self.inserts: list[list[_Insert]] = [[] for _ in chain.pieces]
        for (f, idx, order), cols in sorted(groups.items()):
            self.inserts[f].append(_Insert(idx, np.array(cols),
                                           np.stack([xis[j] for j in cols])))
        self._compile_inserts()

    def _compile_inserts(self) -> None:
        """The factor program for :func:`kernels.assemble_factors`.

        ``W`` (m, G * 6) maps screw magnitudes to the twists of the G inserts; each
        factor becomes a row sequence (factor, 0 = constant | 1 = insert, index).
        """
        consts, prog, blocks = [], [], []
        for f, pieces in enumerate(self.chain.pieces):
            start, const = 0, np.eye(4)
            for ins in self.inserts[f]:
                for pc in pieces[start:ins.index]:
                    const = const @ pc
                start = ins.index
                if not np.array_equal(const, np.eye(4)):
                    prog.append((f, 0, len(consts)))
                    consts.append(const)
                prog.append((f, 1, len(blocks)))
                blocks.append(ins)
                const = np.eye(4)
            for pc in pieces[start:]:
                const = const @ pc
            prog.append((f, 0, len(consts)))
            consts.append(const)
        W = np.zeros((self.m, 6 * len(blocks)))
        for g, ins in enumerate(blocks):
            W[ins.cols, 6 * g:6 * g + 6] = ins.xis
        self._W = W
        self._n_inserts = len(blocks)
        self._consts = np.ascontiguousarray(np.stack(consts)[:, :3, :])
        self._prog = np.array(prog, dtype=np.int64).reshape(-1, 3)

    def perturbed_factors(self, delta: np.ndarray, out: np.ndarray | None = None
                          ) -> np.ndarray:
        """Per-sample fixed factors (top three rows), delta (S, m) -> (S, n + 1, 3, 4)."""
        S = delta.shape[0]
        tw = getattr(self._local, "tw", None)
        if tw is None or tw.shape != (S, self._n_inserts * 6):
            tw = self._local.tw = np.empty((S, self._n_inserts * 6))
        np.matmul(delta, self._W, out=tw)
        if out is None:
            out = np.empty((S, len(self.chain.pieces), 3, 4))
        kernels.assemble_factors(tw.reshape(S, self._n_inserts, 6), self._consts,
                                 self._prog, out)
        return out

    def perturbed_factors_reference(self, delta: np.ndarray) -> np.ndarray:
        """Per-sample fixed factors by numpy products and ``lie.exp_se3``: (S, n + 1, 4, 4)."""
        S = delta.shape[0]
        out = np.broadcast_to(self._factors, (S,) + self._factors.shape).copy()
        for f, inserts in enumerate(self.inserts):
            if not inserts:
                continue
            pieces = self.chain.pieces[f]
            acc = np.broadcast_to(np.eye(4), (S, 4, 4))
            start = 0
            for ins in inserts:
                for pc in pieces[start:ins.index]:
                    acc = acc @ pc
                start = ins.index
                acc = acc @ lie.exp_se3(delta[:, ins.cols] @ ins.xis)
            for pc in pieces[start:]:
                acc = acc @ pc
            out[:, f] = acc
        return out



def error_columns(T: np.ndarray, T0: np.ndarray) -> np.ndarray:
    """Error pose of T against T0 (MODEL.md 5), (..., 4, 4) -> (..., 8), numpy only."""
    dp = T[..., :3, 3] - T0[..., :3, 3]
    R, R0 = T[..., :3, :3], T0[..., :3, :3]
    rv = lie.rotation_error_vector(R, R0)
    ang = lie.rotation_angle(R, R0)
    return np.concatenate([dp, np.linalg.norm(dp, axis=-1, keepdims=True), rv,
                           ang[..., None]], axis=-1)
