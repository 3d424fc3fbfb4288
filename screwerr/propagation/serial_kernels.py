"""Compiled inner loops (numba, ``nogil`` so Python threads run them in parallel).

Each kernel has a plain-numpy twin in :mod:`screwerr.propagation.serial` that the tests compare it
with.  Output columns, in order: ``dx, dy, dz, dpos`` (mm) and ``rx, ry, rz, drot`` (rad).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numba import uint64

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
def exact_rows(delta, W, tw, consts, prog, F, nom, jtype, R0, p0, out, chunk
               ):  # pragma: no cover
    """Exact errors: the factors, then :func:`serial_exact` in chunks of ``chunk``
    rows, in one call (one GIL hand-over)."""
    exact_factors(delta, W, tw, consts, prog, F)
    for i0 in range(0, out.shape[0], chunk):
        i1 = min(out.shape[0], i0 + chunk)
        serial_exact(F[i0:i1], nom, jtype, R0, p0, out[i0:i1])


def warm_up() -> None:
    """Compile (or load from cache) every kernel on tiny inputs."""
    F = np.zeros((1, 2, 3, 4))
    F[:, :, :3, :3] = np.eye(3)
    out = np.empty((1, 1, N_OUT))
    R0, p0 = np.eye(3)[None], np.zeros((1, 3))
    serial_exact(F, nominal_tiles(np.ones((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)), R0,
                                  p0), np.zeros(1, np.int8), R0, p0, out)
    linear_finish(np.zeros((1, 1, 6)), out)


TILE = 20       # poses per tile of the chain kernel (rows of a tile are TILE apart)
_H_SERIES = 2.0 ** -7   # chord / sqrt(8) below which asin and x / sin x are series
_FM = {"contract"}      # fused multiply-add allowed (same code whatever the thread)


def nominal_tiles(cqT, sqT, qvT, R0, p0) -> np.ndarray:
    """The per-pose tables of :func:`serial_exact`, in tiles of :data:`TILE` poses: a
    flat array of ``(T, 3 n + 12, TILE)``, rows ``3 k, 3 k + 1, 3 k + 2`` the cos, sin and
    value of joint ``k``, then the nominal rotation (9 rows, row-major) and position (3
    rows); the last tile is padded (the identity, joint value 0)."""
    n, P = cqT.shape
    T = -(-P // TILE)
    R = 3 * n + 12
    full = np.zeros((R, T * TILE))
    full[0:3 * n:3] = 1.0
    full[0:3 * n:3, :P] = cqT
    full[1:3 * n:3, :P] = sqT
    full[2:3 * n:3, :P] = qvT
    full[3 * n:3 * n + 9] = np.eye(3).reshape(9, 1)
    full[3 * n:3 * n + 9, :P] = np.asarray(R0).reshape(P, 9).T
    full[3 * n + 9:, :P] = np.asarray(p0).T
    return np.ascontiguousarray(full.reshape(R, T, TILE).transpose(1, 0, 2)).reshape(-1)


@nb.njit(cache=True, nogil=True, fastmath=_FM)
def serial_exact(F, nom, jtype, R0, p0, out):
    """Exact perturbed chain for every sample and pose.

    F: (S, n + 1, 3, 4) per-sample fixed factors (top three rows); nom: the per-pose
    tables of :func:`nominal_tiles` (joint cos, sin and value, nominal tool pose); jtype:
    (n,) 0 = R, 1 = P; R0 (P, 3, 3), p0 (P, 3): nominal tool pose (for the rare large
    rotations). out: (S, P, 8) written in place.

    Poses go in tiles of ``TILE``: the tile's twelve chain entries are rows ``TILE``
    apart in one work array, the tables rows ``TILE`` apart in ``nom``, every index
    unsigned, so that each loop over a tile's poses is one LLVM vectorises without
    run-time alias checks (the factor entries are hoisted out of it). The rotation
    angle is ``2 asin(chord / sqrt 8)`` and ``ang / sin(ang)`` by their series below
    ``chord / sqrt 8 = 2**-7`` (a tolerance-sized error: exact to rounding), with libm
    (:func:`_rotation_error`) for the poses above.
    """
    S = F.shape[0]
    n = jtype.shape[0]
    P = out.shape[1]
    R = 3 * n + 12
    T = nom.shape[0] // (R * TILE)
    uT = uint64(TILE)
    u2 = uint64(2)
    u3 = uint64(3)
    X = np.empty(21 * TILE)             # rows 0-11 the chain, 12-19 the errors, 20 h
    of = out.reshape(-1)
    for s in range(S):
        for t in range(T):
            um = uint64(min(TILE, P - t * TILE))
            for i in range(3):
                for j in range(4):
                    v = F[s, 0, i, j]
                    o = uint64(4 * i + j) * uT
                    for p in range(um):
                        X[o + p] = v
            base = uint64(t * R) * uT
            for k in range(n):
                f = k + 1
                b00 = F[s, f, 0, 0]; b01 = F[s, f, 0, 1]; b02 = F[s, f, 0, 2]; b03 = F[s, f, 0, 3]
                b10 = F[s, f, 1, 0]; b11 = F[s, f, 1, 1]; b12 = F[s, f, 1, 2]; b13 = F[s, f, 1, 3]
                b20 = F[s, f, 2, 0]; b21 = F[s, f, 2, 1]; b22 = F[s, f, 2, 2]; b23 = F[s, f, 2, 3]
                kb = base + uint64(3 * k) * uT
                if jtype[k] == 0:
                    for p in range(um):
                        cp = nom[kb + p]
                        sp = nom[kb + uT + p]
                        for i in range(3):
                            o = uint64(4 * i) * uT + p
                            a0 = X[o]; a1 = X[o + uT]; a2 = X[o + u2 * uT]; a3 = X[o + u3 * uT]
                            r0 = cp * a0 + sp * a1
                            r1 = cp * a1 - sp * a0
                            X[o] = r0 * b00 + r1 * b10 + a2 * b20
                            X[o + uT] = r0 * b01 + r1 * b11 + a2 * b21
                            X[o + u2 * uT] = r0 * b02 + r1 * b12 + a2 * b22
                            X[o + u3 * uT] = r0 * b03 + r1 * b13 + a2 * b23 + a3
                else:
                    for p in range(um):
                        q = nom[kb + u2 * uT + p]
                        for i in range(3):
                            o = uint64(4 * i) * uT + p
                            a0 = X[o]; a1 = X[o + uT]; a2 = X[o + u2 * uT]
                            a3 = X[o + u3 * uT] + q * a2
                            X[o] = a0 * b00 + a1 * b10 + a2 * b20
                            X[o + uT] = a0 * b01 + a1 * b11 + a2 * b21
                            X[o + u2 * uT] = a0 * b02 + a1 * b12 + a2 * b22
                            X[o + u3 * uT] = a0 * b03 + a1 * b13 + a2 * b23 + a3
            nb_ = base + uint64(3 * n) * uT
            for p in range(um):
                r00 = X[p]; r01 = X[uT + p]; r02 = X[u2 * uT + p]
                r10 = X[uint64(4) * uT + p]; r11 = X[uint64(5) * uT + p]
                r12 = X[uint64(6) * uT + p]
                r20 = X[uint64(8) * uT + p]; r21 = X[uint64(9) * uT + p]
                r22 = X[uint64(10) * uT + p]
                a00 = nom[nb_ + p]; a01 = nom[nb_ + uT + p]; a02 = nom[nb_ + u2 * uT + p]
                a10 = nom[nb_ + uint64(3) * uT + p]; a11 = nom[nb_ + uint64(4) * uT + p]
                a12 = nom[nb_ + uint64(5) * uT + p]
                a20 = nom[nb_ + uint64(6) * uT + p]; a21 = nom[nb_ + uint64(7) * uT + p]
                a22 = nom[nb_ + uint64(8) * uT + p]
                dx = X[u3 * uT + p] - nom[nb_ + uint64(9) * uT + p]
                dy = X[uint64(7) * uT + p] - nom[nb_ + uint64(10) * uT + p]
                dz = X[uint64(11) * uT + p] - nom[nb_ + uint64(11) * uT + p]
                # chord ||R - R0||_F: exact at micro-radians, unlike arccos((tr - 1) / 2)
                e00 = r00 - a00; e01 = r01 - a01; e02 = r02 - a02
                e10 = r10 - a10; e11 = r11 - a11; e12 = r12 - a12
                e20 = r20 - a20; e21 = r21 - a21; e22 = r22 - a22
                c2 = (e00 * e00 + e01 * e01 + e02 * e02 + e10 * e10 + e11 * e11 + e12 * e12
                      + e20 * e20 + e21 * e21 + e22 * e22)
                h = math.sqrt(c2 * 0.125)
                h2 = h * h
                # 2 asin(h) and ang / (2 sin ang), series (below 2**-7: within rounding)
                ang = 2.0 * (h + h * h2 * (1.0 / 6.0 + h2 * (3.0 / 40.0 + h2 * (
                    5.0 / 112.0 + h2 * (35.0 / 1152.0)))))
                g2 = ang * ang
                fh = 0.5 * (1.0 + g2 * (1.0 / 6.0 + g2 * (7.0 / 360.0 + g2 * (
                    31.0 / 15120.0 + g2 * (127.0 / 604800.0)))))
                # skew part of dR = R R0^T: (dR - dR^T) / 2 = sin(ang) [axis]x
                d21 = r20 * a10 + r21 * a11 + r22 * a12
                d12 = r10 * a20 + r11 * a21 + r12 * a22
                d02 = r00 * a20 + r01 * a21 + r02 * a22
                d20 = r20 * a00 + r21 * a01 + r22 * a02
                d10 = r10 * a00 + r11 * a01 + r12 * a02
                d01 = r00 * a10 + r01 * a11 + r02 * a12
                X[uint64(12) * uT + p] = dx
                X[uint64(13) * uT + p] = dy
                X[uint64(14) * uT + p] = dz
                X[uint64(15) * uT + p] = math.sqrt(dx * dx + dy * dy + dz * dz)
                X[uint64(16) * uT + p] = fh * (d21 - d12)
                X[uint64(17) * uT + p] = fh * (d02 - d20)
                X[uint64(18) * uT + p] = fh * (d10 - d01)
                X[uint64(19) * uT + p] = ang
                X[uint64(20) * uT + p] = h
            ob = uint64((s * P + t * TILE) * N_OUT)
            u8 = uint64(N_OUT)
            for p in range(um):
                for c in range(u8):
                    of[ob + u8 * p + c] = X[(uint64(12) + c) * uT + p]
            for p in range(um):
                if X[uint64(20) * uT + p] >= _H_SERIES:     # a large rotation: libm
                    _rotation_error(X[p], X[uT + p], X[u2 * uT + p], X[uint64(4) * uT + p],
                                    X[uint64(5) * uT + p], X[uint64(6) * uT + p],
                                    X[uint64(8) * uT + p], X[uint64(9) * uT + p],
                                    X[uint64(10) * uT + p], R0, t * TILE + int(p), out, s)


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


_ST = 16        # samples per tile of the factor assembly
_T2_SERIES = 1e-4   # |w|^2 below which exp's coefficients are series (_exp_coeffs)


@nb.njit(cache=True, nogil=True, fastmath=_FM, inline="always")
def _affine_tile(X, uT, p, m00, m01, m02, m03, m10, m11, m12, m13, m20, m21, m22, m23):
    """Lane ``p`` of the tile's 3x4 affine factor ``X`` (rows ``uT`` apart) times M."""
    u2 = uint64(2)
    u3 = uint64(3)
    for i in range(3):
        o = uint64(4 * i) * uT + p
        o0 = X[o]; o1 = X[o + uT]; o2 = X[o + u2 * uT]
        X[o] = o0 * m00 + o1 * m10 + o2 * m20
        X[o + uT] = o0 * m01 + o1 * m11 + o2 * m21
        X[o + u2 * uT] = o0 * m02 + o1 * m12 + o2 * m22
        X[o + u3 * uT] = o0 * m03 + o1 * m13 + o2 * m23 + X[o + u3 * uT]


@nb.njit(cache=True, nogil=True, fastmath=_FM)
def assemble_factors(tw, consts, prog, out):
    """Per-sample fixed factors with virtual screws inserted.

    tw: (S, G, 6) twists (w, v) of the G inserts; consts: (C, 3, 4) constant pieces;
    prog: (L, 3) int rows ``(factor, kind, index)`` in chain order, kind 0 multiplies
    by ``consts[index]``, kind 1 by ``exp(tw[s, index])``; out: (S, F, 3, 4) with every
    factor starting from the identity.

    Samples go in tiles of ``_ST``, side by side in one work array (rows ``_ST`` apart,
    unsigned indexes: loops LLVM vectorises): exp's coefficients by their series for
    every sample (``|w|^2 < 1e-4``, tolerance-sized inserts), libm for the others.
    """
    S = tw.shape[0]
    L = prog.shape[0]
    nF = out.shape[1]
    uT = uint64(_ST)
    X = np.empty(21 * _ST)      # rows 0-11 the factor, 12-14 a, b, c, 15-20 the twist
    for s0 in range(0, S, _ST):
        m = min(_ST, S - s0)
        um = uint64(m)
        for f in range(nF):
            for i in range(12):
                v = 1.0 if i % 5 == 0 else 0.0
                o = uint64(i) * uT
                for p in range(um):
                    X[o + p] = v
            for r in range(L):
                if prog[r, 0] != f:
                    continue
                if prog[r, 1] == 0:
                    c = prog[r, 2]
                    m00 = consts[c, 0, 0]; m01 = consts[c, 0, 1]; m02 = consts[c, 0, 2]
                    m03 = consts[c, 0, 3]; m10 = consts[c, 1, 0]; m11 = consts[c, 1, 1]
                    m12 = consts[c, 1, 2]; m13 = consts[c, 1, 3]; m20 = consts[c, 2, 0]
                    m21 = consts[c, 2, 1]; m22 = consts[c, 2, 2]; m23 = consts[c, 2, 3]
                    for p in range(um):
                        _affine_tile(X, uT, p, m00, m01, m02, m03, m10, m11, m12, m13,
                                     m20, m21, m22, m23)
                    continue
                g = prog[r, 2]
                big = 0
                for p in range(m):
                    for c in range(6):
                        X[(15 + c) * _ST + p] = tw[s0 + p, g, c]
                    wx = tw[s0 + p, g, 0]; wy = tw[s0 + p, g, 1]; wz = tw[s0 + p, g, 2]
                    big += wx * wx + wy * wy + wz * wz >= _T2_SERIES
                for p in range(um):
                    wx = X[uint64(15) * uT + p]; wy = X[uint64(16) * uT + p]
                    wz = X[uint64(17) * uT + p]
                    t2 = wx * wx + wy * wy + wz * wz
                    X[uint64(12) * uT + p] = 1.0 - t2 / 6.0 * (1.0 - t2 / 20.0 * (
                        1.0 - t2 / 42.0 * (1.0 - t2 / 72.0)))
                    X[uint64(13) * uT + p] = 0.5 * (1.0 - t2 / 12.0 * (1.0 - t2 / 30.0 * (
                        1.0 - t2 / 56.0 * (1.0 - t2 / 90.0))))
                    X[uint64(14) * uT + p] = (1.0 - t2 / 20.0 * (1.0 - t2 / 42.0 * (
                        1.0 - t2 / 72.0 * (1.0 - t2 / 110.0)))) / 6.0
                if big:
                    for p in range(m):
                        wx = X[15 * _ST + p]; wy = X[16 * _ST + p]; wz = X[17 * _ST + p]
                        t2 = wx * wx + wy * wy + wz * wz
                        if t2 >= _T2_SERIES:
                            a, b, c = _exp_coeffs(t2)
                            X[12 * _ST + p] = a
                            X[13 * _ST + p] = b
                            X[14 * _ST + p] = c
                for p in range(um):
                    a = X[uint64(12) * uT + p]; b = X[uint64(13) * uT + p]
                    c = X[uint64(14) * uT + p]
                    wx = X[uint64(15) * uT + p]; wy = X[uint64(16) * uT + p]
                    wz = X[uint64(17) * uT + p]
                    vx = X[uint64(18) * uT + p]; vy = X[uint64(19) * uT + p]
                    vz = X[uint64(20) * uT + p]
                    # [w]^2 = w w^T - |w|^2 I
                    xx = wx * wx; yy = wy * wy; zz = wz * wz
                    xy = wx * wy; xz = wx * wz; yz = wy * wz
                    # t = (I + b [w] + c [w]^2) v
                    _affine_tile(
                        X, uT, p, 1.0 - b * (yy + zz), -a * wz + b * xy, a * wy + b * xz,
                        (1.0 - c * (yy + zz)) * vx + (-b * wz + c * xy) * vy
                        + (b * wy + c * xz) * vz,
                        a * wz + b * xy, 1.0 - b * (xx + zz), -a * wx + b * yz,
                        (b * wz + c * xy) * vx + (1.0 - c * (xx + zz)) * vy
                        + (-b * wx + c * yz) * vz,
                        -a * wy + b * xz, a * wx + b * yz, 1.0 - b * (xx + yy),
                        (-b * wy + c * xz) * vx + (b * wx + c * yz) * vy
                        + (1.0 - c * (xx + yy)) * vz)
            for p in range(m):
                for i in range(3):
                    for j in range(4):
                        out[s0 + p, f, i, j] = X[(4 * i + j) * _ST + p]
