"""Compiled inner loops (numba, ``nogil`` so Python threads run them in parallel).

Each kernel has a plain-numpy twin in :mod:`screwerr.propagation.serial` that the tests compare it
with.  Output columns, in order: ``dx, dy, dz, dpos`` (mm) and ``rx, ry, rz, drot`` (rad).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

N_OUT = 8
_SQRT8 = math.sqrt(8.0)


@nb.njit(cache=True, nogil=True, inline="always")
def chord_angle(c2):
    """Rotation angle from the squared chord ``c2 = ||R - R0||_F^2`` (exact at
    micro-radians, unlike arccos((tr - 1) / 2)) and ``ang / (2 sin ang)``, which turns
    the skew part of ``R R0^T`` into the rotation vector."""
    ang = 2.0 * math.asin(min(math.sqrt(c2) / _SQRT8, 1.0))
    if ang < 1e-3:
        a2 = ang * ang
        f = 1.0 + a2 * (1.0 / 6.0 + a2 * (7.0 / 360.0 + a2 * (31.0 / 15120.0)))
    else:
        f = ang / math.sin(ang)
    return ang, 0.5 * f


@nb.njit(cache=True, nogil=True, inline="always")
def _rotation_error(r00, r01, r02, r10, r11, r12, r20, r21, r22, R0, p, out, s):
    """Rotation error of R = (rij) against R0[p]: writes rx, ry, rz, drot into out[s, p, 4:]."""
    a00 = R0[p, 0, 0]; a01 = R0[p, 0, 1]; a02 = R0[p, 0, 2]
    a10 = R0[p, 1, 0]; a11 = R0[p, 1, 1]; a12 = R0[p, 1, 2]
    a20 = R0[p, 2, 0]; a21 = R0[p, 2, 1]; a22 = R0[p, 2, 2]
    # chord ||R - R0||_F: exact at micro-radians, unlike arccos((tr - 1) / 2)
    c2 = ((r00 - a00) ** 2 + (r01 - a01) ** 2 + (r02 - a02) ** 2
          + (r10 - a10) ** 2 + (r11 - a11) ** 2 + (r12 - a12) ** 2
          + (r20 - a20) ** 2 + (r21 - a21) ** 2 + (r22 - a22) ** 2)
    ang, f = chord_angle(c2)
    # skew part of dR = R R0^T: (dR - dR^T) / 2 = sin(ang) [axis]x
    d21 = r20 * a10 + r21 * a11 + r22 * a12
    d12 = r10 * a20 + r11 * a21 + r12 * a22
    d02 = r00 * a20 + r01 * a21 + r02 * a22
    d20 = r20 * a00 + r21 * a01 + r22 * a02
    d10 = r10 * a00 + r11 * a01 + r12 * a02
    d01 = r00 * a10 + r01 * a11 + r02 * a12
    out[s, p, 4] = f * (d21 - d12)
    out[s, p, 5] = f * (d02 - d20)
    out[s, p, 6] = f * (d10 - d01)
    out[s, p, 7] = ang


@nb.njit(cache=True, nogil=True)
def linear_finish(G, out):
    """First-order components G (S, P, 6) = (dx, dy, dz, rx, ry, rz) -> out (S, P, 8)."""
    S, P = G.shape[0], G.shape[1]
    for s in range(S):
        for p in range(P):
            dx = G[s, p, 0]; dy = G[s, p, 1]; dz = G[s, p, 2]
            rx = G[s, p, 3]; ry = G[s, p, 4]; rz = G[s, p, 5]
            out[s, p, 0] = dx
            out[s, p, 1] = dy
            out[s, p, 2] = dz
            out[s, p, 3] = math.sqrt(dx * dx + dy * dy + dz * dz)
            out[s, p, 4] = rx
            out[s, p, 5] = ry
            out[s, p, 6] = rz
            out[s, p, 7] = math.sqrt(rx * rx + ry * ry + rz * rz)


CHUNK = 128     # sample rows per product chunk: its work arrays stay in L2


@nb.njit(cache=True, nogil=True, inline="always")
def linear_chunk(T, B, G, out, i0, i1):  # pragma: no cover
    """Rows ``i0 .. i1`` of ``out = finish(T @ B)`` (G: a chunk's (rows, P * 6) work)."""
    g = G[:i1 - i0]
    np.dot(T[i0:i1], B, g)
    linear_finish(g.reshape(i1 - i0, out.shape[1], 6), out[i0:i1])


@nb.njit(cache=True, nogil=True, inline="always")
def linear_start(delta, A, T):  # pragma: no cover
    """``T = delta @ A`` where there are merged factors (``A`` not empty)."""
    if A.shape[0]:
        np.dot(delta, A, T)


@nb.njit(cache=True, nogil=True)
def linear_rows(delta, A, T, B, G, out, chunk):  # pragma: no cover
    """First-order errors ``out = finish(delta @ A @ B)`` (``A`` empty: ``T`` is
    ``delta``), in chunks of ``chunk`` rows, in one call (one GIL hand-over)."""
    linear_start(delta, A, T)
    for i0 in range(0, out.shape[0], chunk):
        linear_chunk(T, B, G, out, i0, min(out.shape[0], i0 + chunk))


@nb.njit(cache=True, nogil=True, inline="always")
def exact_factors(delta, W, tw, consts, prog, F):  # pragma: no cover
    """Per-sample factors: the insert twists ``tw = delta @ W``, then assembled."""
    np.dot(delta, W, tw)
    assemble_factors(tw.reshape(tw.shape[0], tw.shape[1] // 6, 6), consts, prog, F)


@nb.njit(cache=True, nogil=True)
def exact_rows(delta, W, tw, consts, prog, F, cqT, sqT, qvT, jtype, R0, p0, out, chunk
               ):  # pragma: no cover
    """Exact errors: the factors, then :func:`serial_exact` in chunks of ``chunk``
    rows, in one call (one GIL hand-over)."""
    exact_factors(delta, W, tw, consts, prog, F)
    for i0 in range(0, out.shape[0], chunk):
        i1 = min(out.shape[0], i0 + chunk)
        serial_exact(F[i0:i1], cqT, sqT, qvT, jtype, R0, p0, out[i0:i1])


def warm_up() -> None:
    """Compile (or load from cache) every kernel on tiny inputs."""
    F = np.zeros((1, 2, 3, 4))
    F[:, :, :3, :3] = np.eye(3)
    out = np.empty((1, 1, N_OUT))
    serial_exact(F, np.ones((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)),
                 np.zeros(1, np.int8), np.eye(3)[None], np.zeros((1, 3)), out)
    linear_finish(np.zeros((1, 1, 6)), out)


@nb.njit(cache=True, nogil=True)
def serial_exact(F, cqT, sqT, qvT, jtype, R0, p0, out):
    """Exact perturbed chain for every sample and pose.

    F: (S, n + 1, 3, 4) per-sample fixed factors (top three rows); cqT, sqT, qvT: (n, P)
    cos, sin and value of the joint variables, the pose axis last so that each joint
    step is a contiguous loop LLVM vectorises (the factor entries are hoisted out of
    it); jtype: (n,) 0 = R, 1 = P; R0 (P, 3, 3), p0 (P, 3): nominal tool pose.
    out: (S, P, 8) written in place.
    """
    S = F.shape[0]
    n = jtype.shape[0]
    P = cqT.shape[1]
    A = np.empty((12, P))
    for s in range(S):
        for i in range(3):
            for j in range(4):
                v = F[s, 0, i, j]
                row = A[4 * i + j]
                for p in range(P):
                    row[p] = v
        for k in range(n):
            if jtype[k] == 0:
                c = cqT[k]
                si = sqT[k]
                for i in range(3):
                    r0 = A[4 * i]
                    r1 = A[4 * i + 1]
                    for p in range(P):
                        t0 = c[p] * r0[p] + si[p] * r1[p]
                        r1[p] = c[p] * r1[p] - si[p] * r0[p]
                        r0[p] = t0
            else:
                qk = qvT[k]
                for i in range(3):
                    r2 = A[4 * i + 2]
                    r3 = A[4 * i + 3]
                    for p in range(P):
                        r3[p] += qk[p] * r2[p]
            f = k + 1
            b00 = F[s, f, 0, 0]; b01 = F[s, f, 0, 1]; b02 = F[s, f, 0, 2]; b03 = F[s, f, 0, 3]
            b10 = F[s, f, 1, 0]; b11 = F[s, f, 1, 1]; b12 = F[s, f, 1, 2]; b13 = F[s, f, 1, 3]
            b20 = F[s, f, 2, 0]; b21 = F[s, f, 2, 1]; b22 = F[s, f, 2, 2]; b23 = F[s, f, 2, 3]
            for i in range(3):
                x0 = A[4 * i]
                x1 = A[4 * i + 1]
                x2 = A[4 * i + 2]
                x3 = A[4 * i + 3]
                for p in range(P):
                    a0 = x0[p]
                    a1 = x1[p]
                    a2 = x2[p]
                    x0[p] = a0 * b00 + a1 * b10 + a2 * b20
                    x1[p] = a0 * b01 + a1 * b11 + a2 * b21
                    x2[p] = a0 * b02 + a1 * b12 + a2 * b22
                    x3[p] = a0 * b03 + a1 * b13 + a2 * b23 + x3[p]
        for p in range(P):
            dx = A[3, p] - p0[p, 0]
            dy = A[7, p] - p0[p, 1]
            dz = A[11, p] - p0[p, 2]
            out[s, p, 0] = dx
            out[s, p, 1] = dy
            out[s, p, 2] = dz
            out[s, p, 3] = math.sqrt(dx * dx + dy * dy + dz * dz)
            _rotation_error(A[0, p], A[1, p], A[2, p], A[4, p], A[5, p], A[6, p],
                            A[8, p], A[9, p], A[10, p], R0, p, out, s)


@nb.njit(cache=True, nogil=True, inline="always")
def _exp_coeffs(t2):
    """sin t / t, (1 - cos t) / t^2, (t - sin t) / t^3 of t = sqrt(t2), exact at small t."""
    if t2 < 1e-4:
        a = 1.0 - t2 / 6.0 * (1.0 - t2 / 20.0 * (1.0 - t2 / 42.0 * (1.0 - t2 / 72.0)))
        b = 0.5 * (1.0 - t2 / 12.0 * (1.0 - t2 / 30.0 * (1.0 - t2 / 56.0 * (1.0 - t2 / 90.0))))
        c = (1.0 - t2 / 20.0 * (1.0 - t2 / 42.0 * (1.0 - t2 / 72.0 * (1.0 - t2 / 110.0)))) / 6.0
        return a, b, c
    t = math.sqrt(t2)
    s = math.sin(t)
    h = math.sin(0.5 * t)
    return s / t, 2.0 * h * h / t2, (t - s) / (t2 * t)


@nb.njit(cache=True, nogil=True)
def assemble_factors(tw, consts, prog, out):
    """Per-sample fixed factors with virtual screws inserted.

    tw: (S, G, 6) twists (w, v) of the G inserts; consts: (C, 3, 4) constant pieces;
    prog: (L, 3) int rows ``(factor, kind, index)`` in chain order, kind 0 multiplies
    by ``consts[index]``, kind 1 by ``exp(tw[s, index])``; out: (S, F, 3, 4) with every
    factor starting from the identity.
    """
    S = tw.shape[0]
    L = prog.shape[0]
    M = np.empty((3, 4))
    for s in range(S):
        for f in range(out.shape[1]):
            for i in range(3):
                for j in range(4):
                    out[s, f, i, j] = 1.0 if i == j else 0.0
        for r in range(L):
            f = prog[r, 0]
            if prog[r, 1] == 0:
                for i in range(3):
                    for j in range(4):
                        M[i, j] = consts[prog[r, 2], i, j]
            else:
                g = prog[r, 2]
                wx = tw[s, g, 0]; wy = tw[s, g, 1]; wz = tw[s, g, 2]
                vx = tw[s, g, 3]; vy = tw[s, g, 4]; vz = tw[s, g, 5]
                a, b, c = _exp_coeffs(wx * wx + wy * wy + wz * wz)
                # [w]^2 = w w^T - |w|^2 I
                xx = wx * wx; yy = wy * wy; zz = wz * wz
                xy = wx * wy; xz = wx * wz; yz = wy * wz
                M[0, 0] = 1.0 - b * (yy + zz)
                M[0, 1] = -a * wz + b * xy
                M[0, 2] = a * wy + b * xz
                M[1, 0] = a * wz + b * xy
                M[1, 1] = 1.0 - b * (xx + zz)
                M[1, 2] = -a * wx + b * yz
                M[2, 0] = -a * wy + b * xz
                M[2, 1] = a * wx + b * yz
                M[2, 2] = 1.0 - b * (xx + yy)
                # t = (I + b [w] + c [w]^2) v
                M[0, 3] = (1.0 - c * (yy + zz)) * vx + (-b * wz + c * xy) * vy + (b * wy + c * xz) * vz
                M[1, 3] = (b * wz + c * xy) * vx + (1.0 - c * (xx + zz)) * vy + (-b * wx + c * yz) * vz
                M[2, 3] = (-b * wy + c * xz) * vx + (b * wx + c * yz) * vy + (1.0 - c * (xx + yy)) * vz
            # out[s, f] = out[s, f] @ M  (affine 3x4)
            for i in range(3):
                o0 = out[s, f, i, 0]; o1 = out[s, f, i, 1]; o2 = out[s, f, i, 2]
                out[s, f, i, 0] = o0 * M[0, 0] + o1 * M[1, 0] + o2 * M[2, 0]
                out[s, f, i, 1] = o0 * M[0, 1] + o1 * M[1, 1] + o2 * M[2, 1]
                out[s, f, i, 2] = o0 * M[0, 2] + o1 * M[1, 2] + o2 * M[2, 2]
                out[s, f, i, 3] = o0 * M[0, 3] + o1 * M[1, 3] + o2 * M[2, 3] + out[s, f, i, 3]
