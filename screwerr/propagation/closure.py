"""Nominal inverse kinematics, exact perturbed forward kinematics and the first-order
model of parallel mechanisms (MODEL.md 2.2 and 4).

- **Nominal IK**: per platform pose, the actuator commands: closed form for distance
  limbs (an actuated arm: ``A cos t + B sin t = C``; an actuated leg: the distance),
  Newton on each limb's closure otherwise; then every limb's passive joints by Newton
  with the actuators held.  A pose that a limb cannot close, or where limbs sharing an
  actuator need different commands, is *unreachable*; a pose where the closure
  Jacobian loses rank is *singular*: both raise :class:`PoseError`.
- **Exact**: actuators held at the commands, perturbed geometry, the platform pose
  solved by Newton's method started at the nominal pose: the compiled distance kernel
  (:mod:`.closure_kernels`) when every limb is a distance limb and there are six, the
  compiled generic limb solver (``closure_kernels.limb_chord``: all limbs' passive joints
  and the platform, chord steps with the nominal pose's minimum-norm inverse Jacobian,
  started at the first-order solution) otherwise; sample-poses it gives up on go to the
  numpy Newton solver (``solver="numpy"``: the reference, minimum-norm Newton steps).
  Samples that do not converge get NaN errors and ``converged = False``.
- **First order**: the implicit function theorem on the same closures,
  ``[-I  S] (dx, dq) = -V delta`` per limb, ``S`` the passive joint screws and ``V``
  the error screws (spatial, at the nominal pose), solved for ``dx`` with the
  minimum-norm inverse (passive motions that move nothing, such as a rod's spin, drop
  out).  Columns are then carried to the tool point like the serial model's.
"""

from __future__ import annotations

import threading

import numpy as np

from screwerr.propagation import serial_kernels as kernels, closure_kernels as kernels_parallel
from screwerr.maths import lie
from screwerr.errors import ScrewerrError
from screwerr.model.mechanisms.limbs import ParallelMechanism
from screwerr.propagation.serial import FactorProgram, Propagator, error_columns

TOL_MM = 1e-12           # exact model: Newton step below this (mm, and lc * rad)
GENERIC_TOL_MM = 1e-12   # the same for the generic solver (see _exact_generic)
MAX_ITER = 30


class PoseError(ScrewerrError):
    """A trajectory pose the nominal mechanism cannot take (unreachable or singular)."""

    def __init__(self, pose: int, message: str) -> None:
        super().__init__(message)
        self.pose = pose


# -- limb kinematics ---------------------------------------------------------------------
def limb_state(chain, q, F):
    """Limb end pose and spatial joint screws.

    q (B, n), F (B or 1, n + 1, 4, 4) -> T (B, 4, 4), screws (B, 6, n).
    """
    pre = chain.prefixes(q, F)
    Fb = np.broadcast_to(F, pre.shape)
    T = pre[:, -1] @ Fb[:, -1]
    Z = pre[:, :-1] @ Fb[:, :-1]
    z = Z[..., :3, 2]
    p = Z[..., :3, 3]
    isR = np.array([t == "R" for t in chain.joint_types])
    scr = np.empty(q.shape + (6,))
    scr[..., :3] = np.where(isR[:, None], z, 0.0)
    scr[..., 3:] = np.where(isR[:, None], np.cross(p, z), z)
    return T, np.moveaxis(scr, -1, -2)


def closure_residual(T, X, spherical: bool):
    """log(T X^-1): (B, 6), or its rotation (B, 3) for spherical platforms."""
    E = T @ lie.inverse(X)
    if spherical:
        return lie.log_so3(E[..., :3, :3])
    return lie.log_se3(E)


def _scales(lc: float, rows: int, types: list[str]) -> tuple[np.ndarray, np.ndarray]:
    dr = np.ones(rows)
    if rows == 6:
        dr[3:] = 1.0 / lc
    dc = np.array([lc if t == "P" else 1.0 for t in types])
    return dr, dc


def min_norm_solve(A, b):
    """Minimum-norm solutions of A x = b, batched: A (B, m, n), b (B, m) -> (B, n)."""
    m, n = A.shape[-2:]
    try:
        if m == n:
            return np.linalg.solve(A, b[..., None])[..., 0]
        if m < n:
            At = np.swapaxes(A, -1, -2)
            return (At @ np.linalg.solve(A @ At, b[..., None]))[..., 0]
    except np.linalg.LinAlgError:
        pass
    return (np.linalg.pinv(A, rcond=1e-13) @ b[..., None])[..., 0]


def limb_ik(limb, X, q0, free: list[int], spherical: bool, lc: float,
            tol: float = 1e-13, max_iter: int = 60):
    """Newton on one limb's closure with the joints ``free`` unknown.

    X (P, 4, 4), q0 (P, n) start (the other joints held) -> q (P, n), residual (P,)
    (mm-equivalent: |v| + lc |w|).
    """
    q = np.array(q0, dtype=float)
    F = limb.chain.factors()[None]
    rows = 3 if spherical else 6
    types = [limb.chain.joint_types[k] for k in free]
    dr, dc = _scales(lc, rows, types)
    last = np.inf
    for _ in range(max_iter):
        T, scr = limb_state(limb.chain, q, F)
        r = closure_residual(T, X, spherical)
        A = dr[None, :, None] * scr[:, :rows][:, :, free] * dc[None, None, :]
        # a limb alone may have idle motions (a rod's spin): the pseudo-inverse
        y = (np.linalg.pinv(A, rcond=1e-10) @ (-dr[None, :] * r)[..., None])[..., 0]
        step = y * dc[None, :]
        step = np.where(np.isfinite(step), step, 0.0)
        lim = np.pi / 4
        big = np.max(np.abs(y), axis=1, keepdims=True)
        step = np.where(big > lim, step * (lim / np.maximum(big, lim)), step)
        q[:, free] += step
        size = np.max(np.abs(y)) * lc
        if size < tol or (size < 1e-9 and size >= 0.5 * last):
            break                   # converged, or stalled at rounding
        last = size
    T, _ = limb_state(limb.chain, q, F)
    r = closure_residual(T, X, spherical)
    if spherical:
        res = lc * np.linalg.norm(r, axis=1)
    else:
        res = np.linalg.norm(r[:, 3:], axis=1) + lc * np.linalg.norm(r[:, :3], axis=1)
    return q, res


def _wrap(a):
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def distance_actuator(limb, form, X) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form command of a distance limb at platform poses X (P, 4, 4).

    Returns (value (P,), reachable (P,) bool).  Arm: ``|X c - b(theta)| = L`` as
    ``A cos t + B sin t = C``, the root nearest the home angle; leg: the distance.
    """
    F = limb.chain.factors()
    c = -F[-1][:3, :3].T @ F[-1][:3, 3]                       # S centre, platform frame
    cw = X[:, :3, :3] @ c + X[:, :3, 3]                         # (P, 3)
    g = form["point"].index[-1]
    if form["P"] is not None:
        Fa, Fb = F[g + 1], F[form["P"] + 1]
        u = Fa[:3, 3] + Fa[:3, :3] @ Fb[:3, 3]
        d = Fa[:3, :3] @ np.array([0.0, 0.0, 1.0])
    else:
        u, d = F[g + 1][:3, 3], np.zeros(3)
    if form["R"] is not None:
        R0, t0, t1 = F[0][:3, :3], F[0][:3, 3], F[1][:3, 3]
        L = np.linalg.norm(u)
        gv = (cw - t0) @ R0                                      # arm-axis frame
        K = 0.5 * (np.sum(gv * gv, axis=1) + t1 @ t1 - L * L) - gv[:, 2] * t1[2]
        A = gv[:, 0] * t1[0] + gv[:, 1] * t1[1]
        B = gv[:, 1] * t1[0] - gv[:, 0] * t1[1]
        rho = np.hypot(A, B)
        ratio = np.where(rho > 0, K / np.where(rho > 0, rho, 1.0), 2.0)
        ok = np.abs(ratio) <= 1.0
        base = np.arctan2(B, A)
        dth = np.arccos(np.clip(ratio, -1.0, 1.0))
        h = limb.home_q[form["R"]]
        r1, r2 = _wrap(base + dth - h) + h, _wrap(base - dth - h) + h
        th = np.where(np.abs(r1 - h) <= np.abs(r2 - h), r1, r2)
        # polish: arccos near +-1 keeps only half the digits; two Newton steps on
        # A cos t + B sin t - C = 0 restore them where the root is simple
        for _ in range(2):
            g = A * np.cos(th) + B * np.sin(th) - K
            dg = -A * np.sin(th) + B * np.cos(th)
            safe = ok & (np.abs(dg) > 1e-6 * np.maximum(rho, 1e-300))
            th = np.where(safe, th - g / np.where(safe, dg, 1.0), th)
        return th, ok
    b = F[0][:3, 3]
    D = np.linalg.norm(cw - b, axis=1)
    if form["P"] is None:
        L = np.linalg.norm(u)
        return np.zeros(len(X)), np.abs(D - L) <= 1e-9 * max(L, 1.0)
    # |u + q d| = D: the root nearest the home value
    aa, bb, cc = d @ d, 2.0 * u @ d, u @ u - D * D
    disc = bb * bb - 4 * aa * cc
    ok = disc >= 0
    sq = np.sqrt(np.maximum(disc, 0.0))
    h = limb.home_q[form["P"]]
    r1, r2 = (-bb + sq) / (2 * aa), (-bb - sq) / (2 * aa)
    return np.where(np.abs(r1 - h) <= np.abs(r2 - h), r1, r2), ok


def _describe_pose(X, p: int, tool) -> str:
    t = (X[p] @ tool)[:3, 3]
    return f"({t[0]:.6g}, {t[1]:.6g}, {t[2]:.6g}) mm"


def nominal_ik(mech: ParallelMechanism, X: np.ndarray, lc: float) -> tuple[np.ndarray, list]:
    """Actuator commands (P, n_act) and every limb's nominal joints [(P, n_i)].

    Raises PoseError for an unreachable pose.
    """
    P = X.shape[0]
    forms = mech.limb_forms()
    act_vals: dict[str, list[tuple[str, np.ndarray]]] = {a: [] for a in mech.actuators}
    qs = []
    for limb, form in zip(mech.limbs, forms):
        q0 = np.broadcast_to(limb.home_q, (P, limb.chain.n_joints)).copy()
        if form is not None:
            key = "R" if form["R"] is not None else "P"
            v, ok = distance_actuator(limb, form, X)
            if not ok.all():
                p = int(np.argmin(ok))
                raise PoseError(p, f"trajectory pose {p} at {_describe_pose(X, p, mech.tool)}"
                                   f" is unreachable: limb {limb.name} cannot reach it "
                                   f"(the {'arm' if key == 'R' else 'leg'} would need "
                                   f"a distance it cannot span)")
            if form[key] is not None:
                q0[:, form[key]] = v
            free = limb.passive
        else:
            free = list(range(limb.chain.n_joints))
        q, res = limb_ik(limb, X, q0, free, mech.spherical, lc)
        bad = ~(res < 1e-7)
        if bad.any():
            # continuation: restart failing poses from their nearest closed neighbour
            good = np.flatnonzero(~bad)
            for p in np.flatnonzero(bad):
                if good.size == 0:
                    break
                nb = good[np.argmin(np.abs(good - p))]
                qq = q0[p:p + 1].copy()
                qq[:, free] = q[nb, free]
                qp, rp = limb_ik(limb, X[p:p + 1], qq, free, mech.spherical, lc)
                q[p], res[p] = qp[0], rp[0]
            bad = ~(res < 1e-7)
        if bad.any():
            p = int(np.argmax(bad))
            raise PoseError(p, f"trajectory pose {p} at {_describe_pose(X, p, mech.tool)} is "
                               f"unreachable: limb {limb.name} cannot close there (closure "
                               f"residual {res[p]:.3g} mm)")
        qs.append(q)
        for k, a in limb.actuated.items():
            act_vals[a].append((limb.name, q[:, k]))
    q_act = np.empty((P, len(mech.actuators)))
    for j, a in enumerate(mech.actuators):
        vals = act_vals[a]
        ref = vals[0][1]
        for name, v in vals[1:]:
            diff = np.abs(_wrap(v - ref)) if mech.actuator_types[j] == "R" else np.abs(v - ref)
            tol = 1e-8 if mech.actuator_types[j] == "R" else 1e-8 * lc
            if (diff > tol).any():
                p = int(np.argmax(diff))
                raise PoseError(p, f"trajectory pose {p} at {_describe_pose(X, p, mech.tool)} "
                                   f"is unreachable: limbs {vals[0][0]} and {name} share "
                                   f"actuator {a} but need different commands there "
                                   f"(differing by {diff[p]:.3g}); the pose is not one this "
                                   f"mechanism can take (a Delta keeps its platform "
                                   f"orientation)")
        q_act[:, j] = ref
    return q_act, qs


class ParallelPropagator(Propagator):
    """Exact and first-order error models of a parallel mechanism along platform poses.

    mech: the mechanism; sources: error sources whose screws carry ``targets``
    (:class:`~screwerr.model.mechanisms.limbs.Target` lists); X: (P, 4, 4) nominal
    platform poses (mm).  Same interface as the serial propagator: ``exact``,
    ``linear``, ``jacobian`` (P, 6, m), ``nominal`` (tool poses, P x 4 x 4); plus
    ``q_act`` (P, n_act) the commands and, after ``exact``, its convergence flags.
    """

    def __init__(self, mech: ParallelMechanism, sources, X: np.ndarray,
                 solver: str = "auto", method: str = "chord") -> None:
        self.mech = mech
        self.X = np.ascontiguousarray(X, dtype=np.float64)
        self.screws = [vs for src in sources for vs in src.screws]
        self.m = len(self.screws)
        self.lc = _length_scale(mech)
        self.q_act, self.q_nom = nominal_ik(mech, self.X, self.lc)
        self.nominal = self.X @ mech.tool
        # per limb: the error columns acting on it and their factor program
        self.limb_cols: list[np.ndarray] = []
        self.programs: list[FactorProgram] = []
        for i, limb in enumerate(mech.limbs):
            cols, items = [], []
            for col, vs in enumerate(self.screws):
                for t in vs.targets:
                    if t.limb == i:
                        cols.append(col)
                        items.append((vs.order, t.slot, t.xi))
            self.limb_cols.append(np.array(cols, dtype=int))
            self.programs.append(FactorProgram(limb.chain, items))
        self.forms = mech.distance_forms()
        if solver == "auto":
            solver = "distance" if self.forms is not None and len(mech.limbs) == 6 else "generic"
        if solver not in ("distance", "generic", "numpy"):
            raise ValueError(f"solver {solver!r}: one of auto, distance, generic, numpy")
        # distance: the distance kernel (six distance limbs); generic: the compiled limb
        # solver (closure_kernels.limb_chord), any limbs; numpy: the numpy Newton solver
        # (the reference and the benchmark's baseline)
        self.solver = solver
        self.method = method          # distance kernel: "chord" (then Newton) | "newton"
        self._local = threading.local()
        self._ift = None
        self._check_singular()
        if solver == "distance":
            self._prepare_distance()
        elif solver == "generic":
            self._prepare_limbs()

    @property
    def n_poses(self) -> int:
        return self.X.shape[0]

    @property
    def tolerance_mm(self) -> float:
        """Newton stops when a step moves the platform less than this (mm; rotations
        count as ``lc |dphi|``)."""
        return TOL_MM if self.solver == "distance" else GENERIC_TOL_MM

    # -- first order -------------------------------------------------------------------
    @property
    def _rows(self) -> int:
        """Closure equations per limb: 6, or the 3 rotations of a spherical platform."""
        return 3 if self.mech.spherical else 6

    def _unknown_scales(self) -> tuple[np.ndarray, np.ndarray]:
        """Row scales of the stacked closures (rotation rows 1, translation rows 1 / lc)
        and column scales of the unknowns (platform twist, then every limb's passive
        joints; lengths times lc), so that the systems are well conditioned."""
        rows = self._rows
        types = ["R"] * 3 + (["P"] * 3 if rows == 6 else [])
        for limb in self.mech.limbs:
            types += [limb.chain.joint_types[k] for k in limb.passive]
        dr, dc = _scales(self.lc, rows, types)
        return np.tile(dr, len(self.mech.limbs)), dc

    def _closure_system(self, scrs: list[np.ndarray]) -> np.ndarray:
        """The stacked linearised closures ``[-I  S_i]`` (B, rows * L, rows + n_pass)
        from every limb's joint screws ``scrs[i]`` (B, 6, n_i)."""
        rows, limbs = self._rows, self.mech.limbs
        n_pass = sum(len(limb.passive) for limb in limbs)
        A = np.zeros((scrs[0].shape[0], rows * len(limbs), rows + n_pass))
        c0 = rows
        for i, (limb, scr) in enumerate(zip(limbs, scrs)):
            pas = limb.passive
            A[:, rows * i:rows * (i + 1), :rows] = -np.eye(rows)
            A[:, rows * i:rows * (i + 1), c0:c0 + len(pas)] = scr[:, :rows][:, :, pas]
            c0 += len(pas)
        return A

    def _closure_matrices(self):
        """Scaled IFT system at the nominal poses (built once): A (P, rows * L,
        rows + n_pass), the error screws V (P, rows * L, m), and the row / column
        scales."""
        if self._ift is not None:
            return self._ift
        mech, P, rows = self.mech, self.n_poses, self._rows
        scrs = [limb_state(limb.chain, q, limb.chain.factors()[None])[1]
                for limb, q in zip(mech.limbs, self.q_nom)]
        A = self._closure_system(scrs)
        V = np.zeros((P, rows * len(mech.limbs), self.m))
        for i, limb in enumerate(mech.limbs):
            cols = self.limb_cols[i]
            if not cols.size:
                continue
            slots, xis = [], []
            for col in cols:
                for t in self.screws[col].targets:
                    if t.limb == i:
                        slots.append(t.slot)
                        xis.append(t.xi)
            Xs = limb.chain.slot_transforms(self.q_nom[i], slots)       # (P, k, 4, 4)
            sp = np.einsum("pkij,kj->pki", lie.adjoint(Xs), np.stack(xis))
            for j, col in enumerate(cols):
                V[:, rows * i:rows * (i + 1), col] += sp[:, j, :rows]
        self._ift = (A, V) + self._unknown_scales()
        return self._ift

    def _check_singular(self) -> None:
        """Raise PoseError at a pose where a limb's joints lose rank (its actuator would
        do nothing: an inverse-kinematics singularity) or the closure with the actuators
        held does (the platform would move freely: a forward singularity)."""
        rows = self._rows
        for i, limb in enumerate(self.mech.limbs):
            _, scr = limb_state(limb.chain, self.q_nom[i], limb.chain.factors()[None])
            dr, dc = _scales(self.lc, rows, limb.chain.joint_types)
            self._rank_check(dr[None, :, None] * scr[:, :rows, :] * dc[None, None, :],
                             f"singular for limb {limb.name}: its joints lose rank there",
                             "so its actuator command is not defined")
        A, _, drow, dc = self._closure_matrices()
        self._rank_check(drow[None, :, None] * A * dc[None, None, :],
                         "singular: the closure equations lose rank there",
                         "the platform is not held")

    def _rank_check(self, As: np.ndarray, what: str, meaning: str) -> None:
        sv = np.linalg.svd(As, compute_uv=False)
        k = min(As.shape[1], As.shape[2])
        ratio = sv[:, k - 1] / sv[:, 0]
        bad = ~(ratio > 1e-8)
        if bad.any():
            p = int(np.argmax(bad))
            raise PoseError(p, f"trajectory pose {p} at "
                               f"{_describe_pose(self.X, p, self.mech.tool)} is {what} "
                               f"(smallest/largest singular value {ratio[p]:.2g}), {meaning}; "
                               f"choose poses away from it")

    def _error_jacobian(self) -> np.ndarray:
        P, mech = self.n_poses, self.mech
        J = np.zeros((P, 6, self.m))
        if self.m == 0:
            return J
        A, V, drow, dc = self._closure_matrices()
        As = drow[None, :, None] * A * dc[None, None, :]
        Y = np.linalg.pinv(As, rcond=1e-13) @ (-drow[None, :, None] * V)
        sol = Y * dc[None, :, None]
        pt = self.nominal[:, :3, 3]
        if mech.spherical:
            w = sol[:, :3, :]
            v = np.cross(w, (pt - mech.centre)[:, :, None], axis=1)
        else:
            w, v0 = sol[:, :3, :], sol[:, 3:6, :]
            v = v0 + np.cross(w, pt[:, :, None], axis=1)
        J[:, 0:3], J[:, 3:6] = v, w
        return J

    # -- exact ---------------------------------------------------------------------------
    def factors(self, delta: np.ndarray) -> list[np.ndarray]:
        """Per limb the perturbed factors (S, n + 1, 4, 4)."""
        out = []
        S = delta.shape[0]
        for prog, cols in zip(self.programs, self.limb_cols):
            F3 = prog.perturbed_factors(np.ascontiguousarray(delta[:, cols]))
            F = np.zeros((S,) + F3.shape[1:2] + (4, 4))
            F[..., :3, :] = F3
            F[..., 3, 3] = 1.0
            out.append(F)
        return out

    def exact(self, delta: np.ndarray, out: np.ndarray | None = None,
              converged: np.ndarray | None = None) -> np.ndarray:
        """Exact errors, delta (S, m) -> (S, P, 8); NaN where Newton did not converge.

        ``converged`` (S, P) bool is filled when given; ``last_iterations`` keeps the
        Newton steps of the last call.
        """
        S = delta.shape[0]
        if out is None:
            out = np.empty((S, self.n_poses, kernels.N_OUT))
        if converged is None:
            converged = np.empty((S, self.n_poses), dtype=bool)
        if self.solver == "distance":
            self._exact_distance(delta, out, converged)
        elif self.solver == "generic":
            self._exact_limbs(delta, out, converged)
        else:
            self._exact_generic(delta, out, converged)
        return out

    def exact_generic(self, delta: np.ndarray):
        """The generic solver on any mechanism (the distance kernel's test oracle):
        (S, P, 8) values and (S, P) convergence."""
        out = np.empty((delta.shape[0], self.n_poses, kernels.N_OUT))
        conv = np.empty((delta.shape[0], self.n_poses), dtype=bool)
        self._exact_generic(delta, out, conv)
        return out, conv

    def _exact_generic(self, delta, out, converged, tol=GENERIC_TOL_MM, max_iter=MAX_ITER,
                       chunk=2048, pairs=None):
        """The numpy Newton solver (minimum-norm steps on the full closures), on every
        sample-pose of delta (S, m) or on ``pairs`` (sample indexes, pose indexes) only:
        the reference of the compiled solvers and their fallback."""
        mech, P = self.mech, self.n_poses
        S = delta.shape[0]
        rows = self._rows
        L = len(mech.limbs)
        drow, dc = self._unknown_scales()
        if pairs is None:
            Fs = self.factors(delta)
            sidx, pidx = np.divmod(np.arange(S * P), P)
            fidx = sidx
        else:
            sidx, pidx = (np.asarray(a, dtype=np.int64) for a in pairs)
            used, fidx = np.unique(sidx, return_inverse=True)
            Fs = self.factors(delta[used])
        for b0 in range(0, sidx.size, chunk):
            si, pi = sidx[b0:b0 + chunk], pidx[b0:b0 + chunk]
            fi = fidx[b0:b0 + chunk]
            B = si.size
            X = self.X[pi].copy()
            qs = [self.q_nom[i][pi].copy() for i in range(L)]
            ok = np.zeros(B, bool)
            active = np.ones(B, bool)
            prev = np.full(B, np.inf)
            for _ in range(max_iter):
                r = np.empty((B, rows * L))
                scrs = []
                for i, limb in enumerate(mech.limbs):
                    T, scr = limb_state(limb.chain, qs[i], Fs[i][fi])
                    r[:, rows * i:rows * (i + 1)] = closure_residual(T, X, mech.spherical)
                    scrs.append(scr)
                A = self._closure_system(scrs)
                As = drow[None, :, None] * A * dc[None, None, :]
                y = min_norm_solve(As, -drow[None, :] * r)
                y = np.where(np.isfinite(y), y, np.nan)
                step = y * dc[None, :]
                step[~active] = 0.0
                if mech.spherical:
                    X[:, :3, :3] = lie.exp_so3(step[:, :3]) @ X[:, :3, :3]
                else:
                    X = lie.exp_se3(step[:, :6]) @ X
                c0 = rows
                for i, limb in enumerate(mech.limbs):
                    pas = limb.passive
                    qs[i][:, pas] += step[:, c0:c0 + len(pas)]
                    c0 += len(pas)
                size = np.max(np.abs(y[:, :rows]), axis=1) * self.lc
                # a step below tol, or (quadratic convergence, e_next ~ size^3 / prev^2)
                # the next one predicted below tol / 10: the products of 4 x 4 matrices
                # with 1000 mm entries round near 1e-13 mm, so steps stall there
                done = active & ((size <= tol) | ((size <= 1e-7 * self.lc) &
                                                  (size ** 3 <= 0.1 * tol * prev ** 2)))
                ok |= done
                active &= ~done & np.isfinite(size)
                prev = np.where(active, size, prev)
                if not active.any():
                    break
            T = X @ mech.tool
            vals = error_columns(T, self.nominal[pi])
            # a pose far from the nominal one has left the assembly mode (as the kernel)
            dev = X[:, :3, 3] - self.X[pi, :3, 3]
            ang = lie.rotation_angle(X[:, :3, :3], self.X[pi, :3, :3])
            ok &= ~((np.max(np.abs(dev), axis=1) > kernels_parallel.FAR_FRACTION * self.lc)
                    | (ang > kernels_parallel.FAR_ROTATION))
            vals[~ok] = np.nan
            out[si, pi] = vals
            converged[si, pi] = ok

    # -- the compiled limb solver ----------------------------------------------------------
    def _prepare_limbs(self) -> None:
        """The tables of :func:`kernels_parallel.limb_chord`, built once: one factor
        program for all limbs (their factors side by side), the joints' nominal cos, sin
        and values along the pose axis, and per pose the chord matrix ``Y0`` (the
        minimum-norm inverse of the closure Jacobian at the nominal pose) and the start
        ``W0 = -Y0 V`` (the first-order solution per unit screw), both pose axis last."""
        mech, P, rows, m = self.mech, self.n_poses, self._rows, self.m
        L = len(mech.limbs)
        consts, progs, Ws = [], [], []
        lfo, lnj, ljo, kpre, jtype, junk, utype = [], [], [], [], [], [], [0] * rows
        nf = nj = n_ins = 0
        for limb, fp, cols in zip(mech.limbs, self.programs, self.limb_cols):
            n = limb.chain.n_joints
            lfo.append(nf)
            lnj.append(n)
            ljo.append(nj)
            kpre.append(min(list(limb.passive) + [n]))     # joints held before the first free
            for k, t in enumerate(limb.chain.joint_types):
                jtype.append(0 if t == "R" else 1)
                if k in limb.actuated:
                    junk.append(-1)
                else:
                    junk.append(len(utype))
                    utype.append(1 if t == "R" else 2)
            pr = fp._prog.copy()
            pr[:, 0] += nf
            pr[:, 2] += np.where(pr[:, 1] == 0, len(consts), n_ins)
            progs.append(pr)
            consts.extend(fp._consts)
            W = np.zeros((m, fp._W.shape[1]))
            np.add.at(W, cols, fp._W)                # a column twice on a limb: summed
            Ws.append(W)
            n_ins += fp._n_inserts
            nf += n + 1
            nj += n
        # the closure Jacobian at the nominal poses for the kernel's unknowns: platform
        # (dphi, dp) with X = (exp(dphi) Q0, p0 + dp), residuals (rotation, end point at
        # the platform origin): joint and error screws carried to the platform origin
        A, V, drow, dc = self._closure_matrices()
        A, V = A.copy(), V.copy()
        if rows == 6:
            p0 = self.X[:, None, :3, 3]
            for i in range(L):
                r = slice(6 * i, 6 * i + 3)
                t = slice(6 * i + 3, 6 * i + 6)
                A[:, t, :] += np.cross(A[:, r, :], p0, axisa=1, axisb=2, axisc=1)
                V[:, t, :] += np.cross(V[:, r, :], p0, axisa=1, axisb=2, axisc=1)
        for i in range(L):
            A[:, rows * i:rows * (i + 1), :rows] = -np.eye(rows)
        As = drow[None, :, None] * A * dc[None, None, :]
        Y0 = dc[None, :, None] * np.linalg.pinv(As, rcond=1e-13) * drow[None, None, :]
        W0 = -(Y0 @ V)                                                # (P, nu, m)
        nu = W0.shape[1]
        qn = np.concatenate(self.q_nom, axis=1)                       # (P, NJ)
        Q0 = self.X[:, :3, :3]
        c = np.ascontiguousarray
        self._limbs = dict(
            W=c(np.concatenate(Ws, axis=1)), consts=c(np.stack(consts)),
            prog=c(np.concatenate(progs).astype(np.int64)), n_ins=n_ins, NF=nf,
            args=(np.array(jtype, np.int64), np.array(junk, np.int64),
                  np.array(lfo, np.int64), np.array(lnj, np.int64),
                  np.array(ljo, np.int64), np.array(kpre, np.int64), c(np.cos(qn).T), c(np.sin(qn).T), c(qn.T),
                  c(Q0.reshape(P, 9).T), c(self.X[:, :3, 3].T),
                  c(Q0 @ mech.tool[:3, 3]), c(np.moveaxis(-Y0, 0, -1)),
                  np.array(utype, np.int64), rows),
            # the start x1 = delta @ W0: (S, m) @ (m, nu * P), unknown-major, pose last
            W0=c(np.transpose(W0, (2, 1, 0)).reshape(m, nu * P)), nu=nu)

    def limb_factors(self, delta: np.ndarray) -> np.ndarray:
        """Every limb's perturbed factors side by side (one compiled pass): delta (S, m)
        -> (S, NF, 3, 4), limb i from ``sum(n_j + 1 for j < i)``."""
        T, S = self._limbs, delta.shape[0]
        tw = self.scratch("limb_tw", (S, 6 * T["n_ins"]))
        np.matmul(delta, T["W"], out=tw)
        F = self.scratch("limb_F", (S, T["NF"], 3, 4))
        kernels.assemble_factors(tw.reshape(S, T["n_ins"], 6), T["consts"], T["prog"], F)
        return F

    def _exact_limbs(self, delta, out, converged) -> None:
        """The compiled limb solver; sample-poses it gives up on (a slow contraction, a
        large step) go to the numpy Newton solver."""
        S, P = delta.shape[0], self.n_poses
        delta = np.ascontiguousarray(delta, dtype=np.float64)
        F = self.limb_factors(delta)
        T = self._limbs
        x1 = self.scratch("limb_x1", (S, T["nu"] * P))
        np.matmul(delta, T["W0"], out=x1)
        iters = np.empty((S, P), dtype=np.int64)
        retry = np.empty((S, P), dtype=bool)
        # one compiled signature (C-contiguous): model "both" hands a strided view
        dst = out if out.flags.c_contiguous else self.scratch("limb_out", out.shape)
        conv = converged if converged.flags.c_contiguous else np.empty((S, P), dtype=bool)
        kernels_parallel.limb_chord(x1.reshape(S, T["nu"], P), F, *T["args"], GENERIC_TOL_MM,
                                    self.lc, MAX_ITER, dst, conv, iters, retry)
        if dst is not out:
            out[...] = dst
        if conv is not converged:
            converged[...] = conv
        self.last_iterations = iters
        self.last_retries = int(retry.sum())
        if self.last_retries:
            self._exact_generic(delta, out, converged, pairs=np.nonzero(retry))

    # -- the distance kernel -------------------------------------------------------------
    def _prepare_distance(self) -> None:
        mech, P = self.mech, self.n_poses
        K = len(mech.limbs)
        self._nom = self._distance_geometry([limb.chain.factors()[None]
                                             for limb in mech.limbs])
        R0n, t0n, t1n, un, dn, cn = (a[0] for a in self._nom)
        self._R0n = np.ascontiguousarray(R0n)
        self._t1n = np.ascontiguousarray(t1n)
        cth = np.ones((P, K))
        sth = np.zeros((P, K))
        qP = np.zeros((P, K))
        for k, (limb, form) in enumerate(zip(mech.limbs, self.forms)):
            if form["R"] is not None:
                th = self.q_nom[k][:, form["R"]]
                cth[:, k], sth[:, k] = np.cos(th), np.sin(th)
            if form["P"] is not None:
                qP[:, k] = self.q_nom[k][:, form["P"]]
        Q0, p0 = self.X[:, :3, :3], self.X[:, :3, 3]
        rz_t1 = np.stack([cth * t1n[None, :, 0] - sth * t1n[None, :, 1],
                          sth * t1n[None, :, 0] + cth * t1n[None, :, 1],
                          np.broadcast_to(t1n[None, :, 2], (P, K))], axis=-1)
        b0 = t0n[None] + np.einsum("kij,pkj->pki", R0n, rz_t1)
        w0 = p0[:, None, :] + np.einsum("pij,kj->pki", Q0, cn) - b0
        l0 = un[None] + qP[..., None] * dn[None]
        L0 = np.linalg.norm(l0, axis=-1)
        self._dist = dict(cth=cth, sth=sth, qP=qP, w0=np.ascontiguousarray(w0),
                          l0=np.ascontiguousarray(l0), invL0=1.0 / L0,
                          Q0=np.ascontiguousarray(Q0),
                          Qt=np.ascontiguousarray(Q0 @ mech.tool[:3, 3]))
        self.closure_defect = float(np.max(np.abs(np.linalg.norm(w0, axis=-1) - L0)))
        # the closure Jacobian at the nominal pose, for the chord method
        a = np.einsum("pij,kj->pki", Q0, cn)
        J0 = np.concatenate([np.cross(a, w0), w0], axis=-1) / L0[..., None]   # (P, K, 6)
        self._dist["J0i"] = np.ascontiguousarray(np.linalg.inv(J0))
        self._distance_tables()

    def _distance_tables(self) -> None:
        """The operands of :func:`kernels_parallel.distance_chord`, built once (plain
        arrays: the plan stays picklable): one factor program for the factors the
        distance closures read (every limb's side by side), the screw map as triplets
        (column, insert, component, value), each limb's factor indexes, the nominal
        geometry as the kernel computes it, and the per-pose table in tiles of ``DT``
        poses (the last pose repeated to fill the last tile)."""
        mech, P = self.mech, self.n_poses
        consts, prog, lf, trip = [], [], [], []
        nf = n_ins = 0
        for k, (limb, form, fp, cols) in enumerate(zip(mech.limbs, self.forms,
                                                       self.programs, self.limb_cols)):
            rot = form["R"] is not None
            want = [0, 1 if rot else -1, form["point"].index[-1] + 1,
                    form["P"] + 1 if form["P"] is not None else -1, limb.chain.n_joints]
            keep = sorted({f for f in want if f >= 0})
            new = {f: nf + i for i, f in enumerate(keep)}
            lf.append([new[f] if f >= 0 else -1 for f in want])
            ins = {}
            for f, kind, idx in fp._prog:
                if f not in new:
                    continue
                if kind == 0:
                    prog.append((new[f], 0, len(consts)))
                    consts.append(fp._consts[idx])
                else:
                    ins[idx] = n_ins + len(ins)
                    prog.append((new[f], 1, ins[idx]))
            for g, gg in ins.items():
                r, c = np.nonzero(fp._W[:, 6 * g:6 * g + 6])
                trip += [(cols[ri], gg, ci, fp._W[ri, 6 * g + ci]) for ri, ci in zip(r, c)]
            nf += len(keep)
            n_ins += len(ins)
        trip = np.array(trip, dtype=float).reshape(-1, 4)
        D = dict(consts=np.ascontiguousarray(np.stack(consts)),
                 prog=np.array(prog, dtype=np.int64).reshape(-1, 3),
                 lf=np.array(lf, dtype=np.int64), NF=nf, G=max(n_ins, 1),
                 tcol=trip[:, 0].astype(np.int64), tins=trip[:, 1].astype(np.int64),
                 tcmp=trip[:, 2].astype(np.int64), tval=np.ascontiguousarray(trip[:, 3]))
        Fn = np.empty((1, nf, 3, 4))
        kernels.assemble_factors(np.zeros((1, D["G"], 6)), D["consts"], D["prog"], Fn)
        gn = np.empty((len(mech.limbs), kernels_parallel._DG))
        kernels_parallel.distance_nominal(Fn, D["lf"], gn)
        D["gn"] = gn
        # the per-pose table: rows of kernels_parallel.distance_chord
        T = self._dist
        DT, K = kernels_parallel.DT, len(mech.limbs)
        nT = -(-P // DT)
        idx = np.minimum(np.arange(nT * DT), P - 1)
        rows = np.zeros((nT * DT, kernels_parallel._DNOM))
        rows[:, 0:9] = T["Q0"].reshape(P, 9)[idx]
        rows[:, 9:12] = T["Qt"][idx]
        rows[:, 12:48] = T["J0i"].reshape(P, 36)[idx]
        a0n = np.einsum("pij,kj->pki", T["Q0"], gn[:, 21:24])
        for k in range(K):
            o = 48 + kernels_parallel._DLIMB * k
            rows[:, o:o + 3] = a0n[idx, k]
            rows[:, o + 3] = T["cth"][idx, k]
            rows[:, o + 4] = T["sth"][idx, k]
            rows[:, o + 5] = T["qP"][idx, k]
            rows[:, o + 6:o + 9] = 2.0 * T["w0"][idx, k]
            rows[:, o + 9:o + 12] = 2.0 * T["l0"][idx, k]
            rows[:, o + 12] = 0.5 * T["invL0"][idx, k]
        D["nom"] = np.ascontiguousarray(
            rows.reshape(nT, DT, -1).transpose(0, 2, 1)).reshape(-1)
        self._dchord = D

    def _distance_geometry(self, Fs):
        """Per limb (stacked on axis 1): R0, t0, t1, u, d, c from factors [(S, n+1, 4, 4)]."""
        outs = [[] for _ in range(6)]
        ez = np.array([0.0, 0.0, 1.0])
        for F, form in zip(Fs, self.forms):
            S = F.shape[0]
            if form["R"] is not None:
                R0, t0, t1 = F[:, 0, :3, :3], F[:, 0, :3, 3], F[:, 1, :3, 3]
            else:
                R0, t0, t1 = np.broadcast_to(np.eye(3), (S, 3, 3)), F[:, 0, :3, 3], \
                    np.zeros((S, 3))
            g = form["point"].index[-1]
            Fa = F[:, g + 1]
            if form["P"] is not None:
                Fb = F[:, form["P"] + 1]
                u = Fa[:, :3, 3] + np.einsum("sij,sj->si", Fa[:, :3, :3], Fb[:, :3, 3])
                d = Fa[:, :3, :3] @ ez
            else:
                u, d = Fa[:, :3, 3], np.zeros((S, 3))
            Fn = F[:, -1]
            c = -np.einsum("sji,sj->si", Fn[:, :3, :3], Fn[:, :3, 3])
            for lst, a in zip(outs, (R0, t0, t1, u, d, c)):
                lst.append(a)
        return [np.stack(lst, axis=1) for lst in outs]

    def _exact_distance(self, delta, out, converged) -> None:
        """The compiled distance solver on the block (geometry and chord steps in one
        call); the sample-poses it gives up on go to full Newton (distance_fk) on
        those samples' rows only."""
        if self.method != "chord":
            return self._exact_distance_newton(delta, out, converged)
        S, P = delta.shape[0], self.n_poses
        D = self._dchord
        delta = np.ascontiguousarray(delta, dtype=np.float64)
        tw = self.scratch("dist_tw", (S, D["G"], 6))
        F = self.scratch("dist_F", (S, D["NF"], 3, 4))
        gw = self.scratch("dist_g", (S, D["gn"].size))
        # one compiled signature (C-contiguous): model "both" hands a strided view
        dst = out if out.flags.c_contiguous else self.scratch("dist_out", out.shape)
        conv = converged if converged.flags.c_contiguous else np.empty((S, P), dtype=bool)
        iters = np.empty((S, P), dtype=np.int64)
        retry = np.empty((S, P), dtype=bool)
        kernels_parallel.distance_chord(delta, D["tcol"], D["tins"], D["tcmp"], D["tval"], tw,
                                        D["consts"], D["prog"], F, gw, D["lf"], D["gn"], D["nom"],
                                        P, TOL_MM, self.lc, MAX_ITER, dst, conv, iters, retry)
        self.last_retries = int(retry.sum())
        if self.last_retries:
            rows = np.nonzero(retry.any(axis=1))[0]
            o, c, it = dst[rows], conv[rows], iters[rows]
            self._exact_distance_newton(delta[rows], o, c, mask=retry[rows], iters=it)
            dst[rows], conv[rows], iters[rows] = o, c, it
        if dst is not out:
            out[...] = dst
        if conv is not converged:
            converged[...] = conv
        self.last_iterations = iters

    def _exact_distance_newton(self, delta, out, converged, mask=None, iters=None) -> None:
        """The numpy geometry and the distance kernels of before: chord steps, then full
        Newton (``distance_fk``) where they give up; with ``mask`` (S, P) full Newton
        on those sample-poses only."""
        S = delta.shape[0]
        R0, t0, t1, u, d, c = self._distance_geometry(self.factors(delta))
        R0n, t0n, t1n, un, dn, cn = self._nom
        D = self._dist
        if iters is None:
            iters = np.empty((S, self.n_poses), dtype=np.int64)
        args = (np.ascontiguousarray(t0 - t0n), np.ascontiguousarray(R0 - R0n), self._R0n,
                self._t1n, np.ascontiguousarray(t1 - t1n), np.ascontiguousarray(u - un),
                np.ascontiguousarray(d - dn), np.ascontiguousarray(c),
                np.ascontiguousarray(c - cn), D["cth"], D["sth"], D["qP"], D["w0"],
                D["l0"], D["invL0"], D["Q0"], D["Qt"])
        retry = np.empty((S, self.n_poses), dtype=bool) if mask is None else mask
        if mask is not None:
            pass
        elif self.method == "chord":
            kernels_parallel.distance_fk_chord(*args, D["J0i"], TOL_MM, self.lc, MAX_ITER,
                                               out, converged, iters, retry)
        else:
            retry[:] = True
        if retry.any():
            kernels_parallel.distance_fk(*args, TOL_MM, self.lc, MAX_ITER, out, converged,
                                         iters, retry)
        if mask is None:
            self.last_iterations = iters
            self.last_retries = int(retry.sum())


def _length_scale(mech: ParallelMechanism) -> float:
    """A length (mm) that makes rotations and translations commensurate: the largest
    distance of a joint or the platform from the base origin (at least 1 mm)."""
    pts = [mech.home[:3, 3], (mech.home @ mech.tool)[:3, 3]]
    for limb in mech.limbs:
        pre = limb.chain.prefixes(limb.home_q[None])[0]
        pts += list(pre[:, :3, 3])
    return float(max(1.0, max(np.linalg.norm(p) for p in pts)))
