"""Exact first-order worst case over the tolerance region (MODEL.md section 5).

To first order the errors reachable at a pose form the Minkowski sum

    K = c + sum_j [-h_j, h_j] a_j  +  sum_d r_d B_d D2          (D2: the unit disc)

of segments (each interval parameter, half-width ``h_j`` about its centre, column
``a_j`` of the error Jacobian), discs (revolute clearances: radius ``r_d = c_max / 2``
in the plane of the column pair ``B_d``) and the offset ``c`` of interval centres and
fixed values.  Its support function is the sum of theirs:

    h(u) = u.c + sum_j h_j |u.a_j| + sum_d r_d |B_d^T u|        (convex, 1-homogeneous)

- Component extremes are ``c_k -/+ (sum_j h_j |a_jk| + sum_d r_d |row k of B_d|)``:
  exact.
- The largest norm of the position (or orientation) error is ``max_{|u|=1} h(u)`` over
  the three rows concerned, found by branch and bound on the cube-sphere.  A patch is a
  square on a cube face; its directions project centrally onto the tangent plane at the
  patch centre ``u0`` as the quadrilateral of its projected corners ``t_i = q_i /
  (q_i . u0)``.  Every ``u`` there has ``|u| >= 1`` and ``h`` is convex, so for every
  direction of the patch ``h(u / |u|) <= h(u) <= max_i h(t_i)``: a rigorous upper
  bound, too high only by a factor ``1 / cos`` of the patch's angular size (second
  order).  Patches whose bound exceeds the best value found by more than ``rtol`` are
  split in four until none is left, so the reported maximum is certified to ``rtol``
  (``*_wc_upper`` is the certified upper bound).
- The extreme point follows from the maximising direction ``u*``: ``sign(u*.a_j)`` on
  segments, ``B_d^T u* / |B_d^T u*|`` on discs; the exact model is evaluated there.  A
  region symmetric about the origin (every interval centred on zero, the usual case)
  has ``h(-u) = h(u)``: half the sphere is searched, and the exact model is evaluated
  at both extreme points ``+-y*`` and the larger is reported (which of the two a search
  over the whole sphere found first was a matter of rounding).
"""

from __future__ import annotations

import numpy as np

from screwerr.products.base import Finished, Product


def regions(sources) -> dict:
    """Region of every screw magnitude, in column order: centres (m,), half-widths (m,)
    and discs [((cols), radius)]: the discs of revolute clearances (two columns) and the
    balls of ball clearances (three columns)."""
    centre, half, discs = [], [], []
    col = 0
    for src in sources:
        if src.kind == "clearance":
            ps = src.params
            for i in range(0, len(ps), 3):
                r = 0.5 * max(ps[i].dist.high - ps[i + 1].dist.low, 0.0)
                discs.append(((col, col + 1), r))
                centre += [0.0, 0.0]
                half += [0.0, 0.0]
                col += 2
        elif src.kind == "ball-clearance":
            for r in src.radii:
                discs.append(((col, col + 1, col + 2), float(r)))
                centre += [0.0, 0.0, 0.0]
                half += [0.0, 0.0, 0.0]
                col += 3
        elif src.screws or src.kind != "payload":   # a payload mass drives no screw
            for p in src.params:
                lo, hi = p.dist.region()
                centre.append(0.5 * (lo + hi))
                half.append(0.5 * (hi - lo))
                col += 1
    return {"centre": np.array(centre), "half": np.array(half), "discs": discs}


def component_extremes(J: np.ndarray, reg: dict) -> tuple[np.ndarray, np.ndarray]:
    """First-order minimum and maximum of every row of J (P, R, m): (P, R) each (plus
    the region's constant ``offset`` (P, R), where it has one)."""
    c = J @ reg["centre"]
    if reg.get("offset") is not None:
        c = c + reg["offset"]
    spread = np.abs(J) @ reg["half"]
    for cols, r in reg["discs"]:
        spread = spread + r * np.linalg.norm(J[:, :, list(cols)], axis=-1)
    return c - spread, c + spread


def support(A, c, half, Bs, pose, u) -> np.ndarray:
    """h(u_i) at pose ``pose[i]``: A (P, 3, m) columns, c (P, 3), half (m,), Bs list of
    (P, 3, 2) radius-scaled disc columns, u (N, 3) (any length) -> (N,)."""
    h = np.einsum("nk,nk->n", u, c[pose]) + np.abs(np.einsum("nk,nkm->nm", u, A[pose])) @ half
    for B in Bs:
        h = h + np.linalg.norm(np.einsum("nk,nkl->nl", u, B[pose]), axis=-1)
    return h


# poses whose worst case is searched at once: only the first level's patches (216 a pose,
# 108 for a region symmetric about the origin) grow with it, the later ones are capped by
# max_patches (a level of 10^6 patches takes ~0.3 GB); the support is evaluated
# SUPPORT_BATCH patches at a time (~40 MB of work arrays)
POSE_CHUNK = 128
SUPPORT_BATCH = 16384

_FACES = np.array([[0, 1, 2], [1, 2, 0], [2, 0, 1]])      # face normal axis, in-plane axes
_CORNERS = np.array([[-1.0, -1.0], [-1.0, 1.0], [1.0, -1.0], [1.0, 1.0]])   # (sa, sb)


class _Support:
    """h at several directions of each patch, its pose's columns gathered once a patch:
    the interval columns scaled by their half-widths (zero widths left out), and the
    (radius-scaled) disc columns side by side by size (2: pins, 3: balls)."""

    def __init__(self, A, c, half, Bs) -> None:
        half = np.asarray(half, dtype=np.float64)
        P = A.shape[0]
        seg = half > 0
        cols = A[:, :, seg].transpose(2, 0, 1).reshape(int(seg.sum()), P * 3)
        h = half[seg]
        if np.isfinite(cols).all():
            # columns zero at every pose add nothing; equal columns (a joint's D-H
            # theta and its encoder, the orientation of parallel lengths) add their
            # half-widths: h_i |u.a| + h_j |u.a| = (h_i + h_j) |u.a|
            nz = np.any(cols != 0, axis=1)
            cols, h = cols[nz], h[nz]
            if len(cols):
                cols, inv = np.unique(cols, axis=0, return_inverse=True)
                h = np.bincount(inv.ravel(), weights=h, minlength=len(cols))
        self.seg = np.ascontiguousarray(
            cols.reshape(len(cols), P, 3).transpose(1, 2, 0) * h)           # (P, 3, S)
        self.discs = []                                   # (P, 3, n k) columns, k
        Bs = [B for B in Bs if np.any(B != 0) or not np.isfinite(B).all()]
        for k in sorted({B.shape[2] for B in Bs}):
            same = [B for B in Bs if B.shape[2] == k]
            self.discs.append((np.ascontiguousarray(np.concatenate(same, axis=2)), k))
        self.c = np.ascontiguousarray(c)[:, :, None] if np.any(c) else None  # (P, 3, 1)

    def __call__(self, pose, U) -> np.ndarray:
        """U (N, q, 3): q directions (any length) of each patch at pose[i] -> (N, q)."""
        out = np.zeros(U.shape[:2])
        for a in range(0, len(pose), SUPPORT_BATCH):
            sl = slice(a, a + SUPPORT_BATCH)
            u, p, h = U[sl], pose[sl], out[sl]
            if self.c is not None:
                h += np.matmul(u, self.c[p])[..., 0]                      # (n, q)
            if self.seg.shape[2]:
                X = np.matmul(u, self.seg[p])                              # (n, q, S)
                np.abs(X, out=X)
                h += X @ np.ones(X.shape[2])
            for D, k in self.discs:
                Y = np.matmul(u, D[p])                                     # (n, q, n k)
                Y *= Y
                r2 = Y[..., 0::k].copy()
                for i in range(1, k):
                    r2 += Y[..., i::k]
                np.sqrt(r2, out=r2)
                h += r2 @ np.ones(r2.shape[2])
        return out


def max_norm(A, c, half, Bs, rtol: float = 1e-9, n0: int = 6,
             max_levels: int = 40, max_patches: int = 1_000_000) -> dict:
    """Certified ``max_{y in K} |y|`` per pose: {"value", "upper": (P,), "u": (P, 3)}.

    Where the maximum is attained on a whole curve of directions (a region K symmetric
    about an axis: a disc alone, or a disc beside segments along its normal) the patches
    left after pruning double with every level; once more than ``max_patches`` would be
    left the search stops, and ``upper`` (always a rigorous bound) is then looser than
    ``rtol`` (the caller reports how much).

    A region symmetric about the origin (``c`` zero at a pose: ``h(-u) = h(u)``) is
    searched on half the sphere, the faces +x, +y and +z, which hold one of every pair
    ``u, -u``; ``u`` is then the one of the two maximising directions found there."""
    P = A.shape[0]
    sup = _Support(A, c, half, Bs)
    symmetric = not np.any(c)
    g = (np.arange(n0) + 0.5) / n0 * 2.0 - 1.0
    ga, gb = [x.ravel() for x in np.meshgrid(g, g, indexing="ij")]
    centres = []
    for axis, ia, ib in _FACES:
        for sgn in ((1.0,) if symmetric else (1.0, -1.0)):
            q = np.zeros((len(ga), 3))
            q[:, axis], q[:, ia], q[:, ib] = sgn, ga, gb
            centres.append(q)
    cube = np.concatenate(centres)
    pts = np.tile(cube, (P, 1))
    pose = np.repeat(np.arange(P), len(cube))
    w = np.full(len(pts), 1.0 / n0)                           # half width on the face
    best = np.full(P, -np.inf)
    best_u = np.zeros((P, 3))
    upper = np.full(P, -np.inf)
    for _ in range(max_levels):
        u0 = pts / np.linalg.norm(pts, axis=1, keepdims=True)
        # upper bound: h at the patch corners projected on the tangent plane at u0; h
        # at the centre and the four corners of every patch in one evaluation
        face = np.argmax(np.abs(pts), axis=1)
        ia, ib = (face + 1) % 3, (face + 2) % 3
        rows = np.arange(len(pts))
        ea, eb = np.zeros_like(pts), np.zeros_like(pts)
        ea[rows, ia] = w
        eb[rows, ib] = w
        q = (pts[:, None, :] + _CORNERS[None, :, :1] * ea[:, None, :]
             + _CORNERS[None, :, 1:] * eb[:, None, :])                      # (n, 4, 3)
        t = q / np.einsum("nck,nk->nc", q, u0)[:, :, None]
        H = sup(pose, np.concatenate([u0[:, None, :], t], axis=1))
        h0, ub = H[:, 0], H[:, 1:].max(axis=1)
        order = np.lexsort((-h0, pose))
        first = order[np.r_[True, pose[order][1:] != pose[order][:-1]]]
        better = h0[first] > best[pose[first]]
        best[pose[first[better]]] = h0[first[better]]
        best_u[pose[first[better]]] = u0[first[better]]
        keep = ub > best[pose] + rtol * np.abs(best[pose]) + 1e-300
        upper = best.copy()
        if keep.any():
            np.maximum.at(upper, pose[keep], ub[keep])
        else:
            break
        if 4 * int(keep.sum()) > max_patches:
            break
        pts, pose, w = pts[keep], pose[keep], w[keep]
        face, ia, ib = face[keep], ia[keep], ib[keep]
        rows = np.arange(len(pts))
        quarters = []
        for sa in (-0.5, 0.5):
            for sb in (-0.5, 0.5):
                q = pts.copy()
                q[rows, ia] += sa * w
                q[rows, ib] += sb * w
                quarters.append(q)
        pts, pose, w = np.concatenate(quarters), np.tile(pose, 4), np.tile(0.5 * w, 4)
    return {"value": best, "upper": upper, "u": best_u}


def extreme_delta(J3: np.ndarray, reg: dict, u: np.ndarray) -> np.ndarray:
    """Screw magnitudes of the extreme point in direction u: J3 (P, 3, m), u (P, 3)."""
    proj = np.einsum("pk,pkm->pm", u, J3)
    delta = reg["centre"][None, :] + np.sign(proj) * reg["half"][None, :]
    for cols, r in reg["discs"]:
        cols = list(cols)
        v = proj[:, cols]
        n = np.linalg.norm(v, axis=1, keepdims=True)
        first = np.zeros(len(cols))
        first[0] = 1.0
        v = np.where(n > 0, v / np.where(n > 0, n, 1.0), first)
        delta[:, cols] = r * v
    return delta


def _exact_at(prop, delta: np.ndarray, col: int, deflection=None,
              elastic=None) -> np.ndarray:
    """Column ``col`` of the exact model at pose p for screw magnitudes delta[p]: (P,);
    with ``deflection`` (P, 6) the total with that elastic deflection at each pose (a
    serial chain's deterministic deflection ``elastic`` composed exactly, as in the run:
    against its shifted reference)."""
    from screwerr.propagation.elastic import compose
    from screwerr.propagation.serial import SerialPropagator

    P = delta.shape[0]
    ex = np.empty(P)
    ref = (elastic.exact_reference(prop) if elastic is not None and not elastic.random
           and isinstance(prop, SerialPropagator) else None)
    for k0 in range(0, P, 128):
        k1 = min(P, k0 + 128)
        d = np.ascontiguousarray(delta[k0:k1])
        vals = prop.exact(d) if ref is None else prop.exact(d, reference=ref)
        rows = vals[np.arange(k1 - k0), np.arange(k0, k1), :8]
        if deflection is not None and ref is None:
            rows = compose(rows, deflection[k0:k1])
        ex[k0:k1] = rows[:, col]
    return ex


def elastic_region(J: np.ndarray, reg: dict, elastic) -> tuple[np.ndarray, dict]:
    """The error Jacobian and region with the elastic deflection: its deterministic part
    a constant offset, a random payload mass one more segment (its band) along the
    deflection per kg."""
    reg = dict(reg)
    if elastic.random:
        lo, hi = elastic.mass_region
        J = np.concatenate([J, elastic.d_per_kg[:, :, None]], axis=2)
        reg["centre"] = np.append(reg["centre"], 0.5 * (lo + hi))
        reg["half"] = np.append(reg["half"], 0.5 * (hi - lo))
        reg["offset"] = elastic.d_fixed
    else:
        reg["offset"] = elastic.d_nominal
    return J, reg


def worst_case(prop, sources, rtol: float = 1e-9, elastic=None) -> dict:
    """Per-pose worst case: first-order component extremes ``wc_min``/``wc_max``
    (P, 6; rows dx, dy, dz, rx, ry, rz), certified maximal norms ``dpos_mm_wc``,
    ``drot_rad_wc`` with their upper bounds, and the exact model's norms at the
    first-order extreme points, ``dpos_mm_wc_exact``, ``drot_rad_wc_exact`` (P,; the
    larger of the two where the region is symmetric about the origin). With
    ``elastic`` (:class:`~screwerr.propagation.elastic.Elastic`) the total error: the
    deflection's deterministic part an offset, a random payload's band a segment."""
    J = prop.jacobian
    m = J.shape[2]
    reg = regions(sources)
    if elastic is not None:
        J, reg = elastic_region(J, reg, elastic)
    offset = reg.get("offset")
    out = {}
    out["wc_min"], out["wc_max"] = component_extremes(J, reg)
    P = J.shape[0]
    for name, rows, col in (("dpos_mm", slice(0, 3), 3), ("drot_rad", slice(3, 6), 7)):
        J3 = np.ascontiguousarray(J[:, rows, :])
        c = J3 @ reg["centre"]
        if offset is not None:
            c = c + offset[:, rows]
        Bs = [r * J3[:, :, list(cols)] for cols, r in reg["discs"]]
        res = {"value": np.empty(P), "upper": np.empty(P), "u": np.empty((P, 3))}
        for k0 in range(0, P, POSE_CHUNK):           # the patches of a few poses at once
            sl = slice(k0, min(P, k0 + POSE_CHUNK))
            part = max_norm(J3[sl], c[sl], reg["half"], [B[sl] for B in Bs], rtol=rtol)
            for key in res:
                res[key][sl] = part[key]
        out[f"{name}_wc"] = res["value"]
        out[f"{name}_wc_upper"] = res["upper"]
        delta = extreme_delta(J3, reg, res["u"])
        defl = None
        if elastic is not None:
            defl = offset + delta[:, m:m + 1] * elastic.d_per_kg if elastic.random \
                else offset
        ex = _exact_at(prop, delta[:, :m], col, defl, elastic)
        # a region symmetric about the origin has its first-order maximum at u and -u:
        # the exact model at the worse of the two extreme points
        sym = ~np.any(c, axis=1)
        if sym.any():
            ex[sym] = np.fmax(ex[sym], _exact_at(prop, -delta[:, :m], col)[sym])
        out[f"{name}_wc_exact"] = ex
    return out


class WorstCase(Product):
    """``worstcase.parquet`` and run.json ``worst_case``."""

    name = "worst_case"

    def finish(self, run: Finished, stage) -> dict:
        from screwerr.results.writers import units_from_columns, write_parquet

        plan, t_s = self.plan, run.t_s
        wc = worst_case(plan.propagator, plan.sources, elastic=plan.elastic)
        table = {"pose": np.arange(run.n_poses, dtype=np.int64), "t_s": t_s}
        for k, c in enumerate(("dx_mm", "dy_mm", "dz_mm", "rx_rad", "ry_rad", "rz_rad")):
            table[f"{c}_wc_min"] = wc["wc_min"][:, k]
            table[f"{c}_wc_max"] = wc["wc_max"][:, k]
        for c in ("dpos_mm", "drot_rad"):
            for end in ("wc", "wc_upper", "wc_exact"):
                table[f"{c}_{end}"] = wc[f"{c}_{end}"]
        write_parquet(stage / "worstcase.parquet", table,
                      units=units_from_columns(list(table)),
                      config_hash=plan.cfg.config_hash,
                      extra_meta={"model": "first order over the tolerance region, exact "
                                  "model at the extreme points", "rtol": 1e-9})
        out = {}
        for c in ("dpos_mm", "drot_rad"):
            i = int(wc[f"{c}_wc"].argmax())
            out[c] = {"value": float(wc[f"{c}_wc"][i]), "pose": i, "t_s": float(t_s[i]),
                      "certified_upper": float(wc[f"{c}_wc_upper"].max()),
                      "rtol_reached": float(np.max(
                          (wc[f"{c}_wc_upper"] - wc[f"{c}_wc"])
                          / np.maximum(np.abs(wc[f"{c}_wc"]), 1e-300))),
                      "exact_at_extreme": float(wc[f"{c}_wc_exact"][i])}
        return {"worst_case": out}
