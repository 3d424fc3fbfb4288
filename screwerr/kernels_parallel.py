"""Compiled Newton solver for parallel mechanisms whose limbs are all distance limbs.

Per sample-pose the platform deviation from its nominal pose, ``E = exp(phi)`` (kept as
``E - I``) and ``dp`` (mm), is solved from the K distance closures

    |w_k|^2 = |l_k|^2,   w_k = p + E Q0 c_k - b_k,   l_k = u_k + q_k d_k,

written against the nominal ``w0_k``, ``l0_k`` so that every term is a small deviation
(rounding stays near 1e-16 of the errors, not of the mechanism's size):
``f_k = (dw.(2 w0 + dw) - dl.(2 l0 + dl)) / (2 L0)`` (mm).  Full Newton with partial-
pivoting elimination on the K x 6 system (K = 6), started at the nominal pose.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

_SQRT8 = math.sqrt(8.0)


@nb.njit(cache=True, nogil=True, inline="always")
def _expm1_rot(x, y, z, M):
    """M = exp([v]x) - I for v = (x, y, z), accurate for small |v|."""
    t2 = x * x + y * y + z * z
    if t2 < 1e-8:
        a = 1.0 - t2 / 6.0 * (1.0 - t2 / 20.0)
        b = 0.5 - t2 / 24.0 * (1.0 - t2 / 30.0)
    else:
        t = math.sqrt(t2)
        a = math.sin(t) / t
        b = (1.0 - math.cos(t)) / t2
    # [v]x and [v]x^2
    M[0, 0] = b * (-(y * y + z * z))
    M[1, 1] = b * (-(x * x + z * z))
    M[2, 2] = b * (-(x * x + y * y))
    M[0, 1] = -a * z + b * x * y
    M[1, 0] = a * z + b * x * y
    M[0, 2] = a * y + b * x * z
    M[2, 0] = -a * y + b * x * z
    M[1, 2] = -a * x + b * y * z
    M[2, 1] = a * x + b * y * z


@nb.njit(cache=True, nogil=True)
def distance_fk(dt0, dR0, R0n, t1n, dt1, du, dd, c, dc, cth, sth, qP, w0, l0, invL0,
                Q0, Qt, tol, lc, max_iter, out, conv, iters):
    """Exact perturbed forward kinematics of a distance-limb mechanism.

    Per sample s and limb k: dt0, dt1, du, dd, c, dc (S, K, 3); dR0 (S, K, 3, 3) — the
    proximal centre ``b = t0 + R0 Rz(theta) t1`` less its nominal, the rod vector
    ``l = u + q d`` less its nominal, the platform centre c (platform frame) and its
    deviation.  Nominal: R0n (K, 3, 3), t1n (K, 3).  Per pose p and limb k: cth, sth, qP
    (P, K) the commands, w0, l0 (P, K, 3) nominal closure vectors, invL0 (P, K).  Q0
    (P, 3, 3) nominal platform rotations, Qt (P, 3) the tool offset ``Q0 t_tool``.
    tol (mm), lc (mm, rotation steps count as ``lc |dphi|``).  Writes out (S, P, 8)
    (dx, dy, dz, dpos, rx, ry, rz, drot; NaN where not converged), conv (S, P) bool and
    iters (S, P) Newton steps.
    """
    S = dt0.shape[0]
    K = dt0.shape[1]
    P = cth.shape[0]
    a0 = np.empty((K, 3))
    dwc = np.empty((K, 3))
    dl = np.empty((K, 3))
    A = np.empty((K, 6))
    f = np.empty(K)
    Em = np.zeros((3, 3))
    M = np.empty((3, 3))
    N = np.empty((3, 3))
    x = np.empty(6)
    for p in range(P):
        for s in range(S):
            # -- constants of this sample-pose
            for k in range(K):
                ct = cth[p, k]
                st = sth[p, k]
                # Rz(theta) t1 and Rz(theta) dt1
                r0 = ct * t1n[k, 0] - st * t1n[k, 1]
                r1 = st * t1n[k, 0] + ct * t1n[k, 1]
                r2 = t1n[k, 2]
                e0 = ct * dt1[s, k, 0] - st * dt1[s, k, 1]
                e1 = st * dt1[s, k, 0] + ct * dt1[s, k, 1]
                e2 = dt1[s, k, 2]
                for i in range(3):
                    db = (dt0[s, k, i] + dR0[s, k, i, 0] * (r0 + e0)
                          + dR0[s, k, i, 1] * (r1 + e1) + dR0[s, k, i, 2] * (r2 + e2)
                          + R0n[k, i, 0] * e0 + R0n[k, i, 1] * e1 + R0n[k, i, 2] * e2)
                    a0[k, i] = (Q0[p, i, 0] * c[s, k, 0] + Q0[p, i, 1] * c[s, k, 1]
                                + Q0[p, i, 2] * c[s, k, 2])
                    qdc = (Q0[p, i, 0] * dc[s, k, 0] + Q0[p, i, 1] * dc[s, k, 1]
                           + Q0[p, i, 2] * dc[s, k, 2])
                    dwc[k, i] = qdc - db
                    dl[k, i] = du[s, k, i] + qP[p, k] * dd[s, k, i]
            for i in range(3):
                for j in range(3):
                    Em[i, j] = 0.0
            dp0 = 0.0
            dp1 = 0.0
            dp2 = 0.0
            ok = False
            it = 0
            while it < max_iter:
                it += 1
                for k in range(K):
                    # a = E Q0 c, dw = dp + (E - I) Q0 c + Q0 dc - db
                    m0 = Em[0, 0] * a0[k, 0] + Em[0, 1] * a0[k, 1] + Em[0, 2] * a0[k, 2]
                    m1 = Em[1, 0] * a0[k, 0] + Em[1, 1] * a0[k, 1] + Em[1, 2] * a0[k, 2]
                    m2 = Em[2, 0] * a0[k, 0] + Em[2, 1] * a0[k, 1] + Em[2, 2] * a0[k, 2]
                    dw0 = dp0 + m0 + dwc[k, 0]
                    dw1 = dp1 + m1 + dwc[k, 1]
                    dw2 = dp2 + m2 + dwc[k, 2]
                    g0 = w0[p, k, 0]
                    g1 = w0[p, k, 1]
                    g2 = w0[p, k, 2]
                    h0 = l0[p, k, 0]
                    h1 = l0[p, k, 1]
                    h2 = l0[p, k, 2]
                    il = invL0[p, k]
                    f[k] = 0.5 * il * (dw0 * (2.0 * g0 + dw0) + dw1 * (2.0 * g1 + dw1)
                                       + dw2 * (2.0 * g2 + dw2)
                                       - dl[k, 0] * (2.0 * h0 + dl[k, 0])
                                       - dl[k, 1] * (2.0 * h1 + dl[k, 1])
                                       - dl[k, 2] * (2.0 * h2 + dl[k, 2]))
                    ww0 = g0 + dw0
                    ww1 = g1 + dw1
                    ww2 = g2 + dw2
                    b0 = a0[k, 0] + m0
                    b1 = a0[k, 1] + m1
                    b2 = a0[k, 2] + m2
                    A[k, 0] = il * (b1 * ww2 - b2 * ww1)
                    A[k, 1] = il * (b2 * ww0 - b0 * ww2)
                    A[k, 2] = il * (b0 * ww1 - b1 * ww0)
                    A[k, 3] = il * ww0
                    A[k, 4] = il * ww1
                    A[k, 5] = il * ww2
                    x[k] = -f[k]
                # -- Gaussian elimination with partial pivoting (K = 6)
                singular = False
                for col in range(6):
                    piv = col
                    big = abs(A[col, col])
                    for r in range(col + 1, 6):
                        if abs(A[r, col]) > big:
                            big = abs(A[r, col])
                            piv = r
                    if big == 0.0 or not big < 1e300:
                        singular = True
                        break
                    if piv != col:
                        for j in range(6):
                            tmp = A[col, j]
                            A[col, j] = A[piv, j]
                            A[piv, j] = tmp
                        tmp = x[col]
                        x[col] = x[piv]
                        x[piv] = tmp
                    inv = 1.0 / A[col, col]
                    for r in range(col + 1, 6):
                        fac = A[r, col] * inv
                        if fac != 0.0:
                            for j in range(col + 1, 6):
                                A[r, j] -= fac * A[col, j]
                            x[r] -= fac * x[col]
                if singular:
                    break
                for col in range(5, -1, -1):
                    acc = x[col]
                    for j in range(col + 1, 6):
                        acc -= A[col, j] * x[j]
                    x[col] = acc / A[col, col]
                # -- update E <- exp(x_phi) E, dp += x_p
                _expm1_rot(x[0], x[1], x[2], M)
                for i in range(3):
                    for j in range(3):
                        acc = M[i, j]
                        for q in range(3):
                            acc += M[i, q] * Em[q, j]
                        N[i, j] = acc + Em[i, j]
                for i in range(3):
                    for j in range(3):
                        Em[i, j] = N[i, j]
                dp0 += x[3]
                dp1 += x[4]
                dp2 += x[5]
                step_p = max(abs(x[3]), abs(x[4]), abs(x[5]))
                step_r = lc * max(abs(x[0]), abs(x[1]), abs(x[2]))
                if not (step_p < 1e12 and step_r < 1e12):
                    break
                if step_p <= tol and step_r <= tol:
                    ok = True
                    break
            iters[s, p] = it
            conv[s, p] = ok
            if not ok:
                for j in range(8):
                    out[s, p, j] = np.nan
                continue
            # -- outputs: tool point and rotation error of E
            t0_ = Qt[p, 0]
            t1_ = Qt[p, 1]
            t2_ = Qt[p, 2]
            ex = dp0 + Em[0, 0] * t0_ + Em[0, 1] * t1_ + Em[0, 2] * t2_
            ey = dp1 + Em[1, 0] * t0_ + Em[1, 1] * t1_ + Em[1, 2] * t2_
            ez = dp2 + Em[2, 0] * t0_ + Em[2, 1] * t1_ + Em[2, 2] * t2_
            out[s, p, 0] = ex
            out[s, p, 1] = ey
            out[s, p, 2] = ez
            out[s, p, 3] = math.sqrt(ex * ex + ey * ey + ez * ez)
            c2 = 0.0
            for i in range(3):
                for j in range(3):
                    c2 += Em[i, j] * Em[i, j]
            h = math.sqrt(c2) / _SQRT8
            if h > 1.0:
                h = 1.0
            ang = 2.0 * math.asin(h)
            if ang < 1e-3:
                a2 = ang * ang
                fac = 1.0 + a2 * (1.0 / 6.0 + a2 * (7.0 / 360.0 + a2 * (31.0 / 15120.0)))
            else:
                fac = ang / math.sin(ang)
            fac *= 0.5
            out[s, p, 4] = fac * (Em[2, 1] - Em[1, 2])
            out[s, p, 5] = fac * (Em[0, 2] - Em[2, 0])
            out[s, p, 6] = fac * (Em[1, 0] - Em[0, 1])
            out[s, p, 7] = ang
