"""Compiled Newton solver for parallel mechanisms whose limbs are all distance limbs.

Per sample-pose the platform deviation from its nominal pose, ``E = exp(phi)`` (kept as
``E - I``) and ``dp`` (mm), is solved from the K distance closures

    |w_k|^2 = |l_k|^2,   w_k = p + E Q0 c_k - b_k,   l_k = u_k + q_k d_k,

written against the nominal ``w0_k``, ``l0_k`` so that every term is a small deviation
(rounding stays near 1e-16 of the errors, not of the mechanism's size):
``f_k = (dw.(2 w0 + dw) - dl.(2 l0 + dl)) / (2 L0)`` (mm).  Full Newton with partial-
pivoting elimination on the K x 6 system (K = 6), started at the nominal pose; it stops
when a step is below ``tol`` or, once steps are small and shrink quadratically, when the
next step is predicted (``C step^2``, ``C`` from the last two steps) below ``tol / 10``.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from screwerr.propagation.serial_kernels import _H_SERIES, assemble_factors, chord_angle



# a converged pose farther than this from the nominal one has left the assembly mode
# (Newton jumped to another solution of the closures): counted as not converged
FAR_FRACTION = 0.1          # of the mechanism's size lc, in position
FAR_ROTATION = 0.2          # rad
_FAR_CHORD = 2.0 * math.sqrt(2.0) * math.sin(FAR_ROTATION / 2.0)   # |E - I|_F there


@nb.njit(cache=True, nogil=True, inline="always")
def _far(d0, d1, d2, e00, e01, e02, e10, e11, e12, e20, e21, e22, lc):
    c2 = (e00 * e00 + e01 * e01 + e02 * e02 + e10 * e10 + e11 * e11 + e12 * e12
          + e20 * e20 + e21 * e21 + e22 * e22)
    return (max(abs(d0), abs(d1), abs(d2)) > FAR_FRACTION * lc
            or c2 > _FAR_CHORD * _FAR_CHORD)


@nb.njit(cache=True, nogil=True, inline="always")
def _write_errors(out, s, p, d0, d1, d2, e00, e01, e02, e10, e11, e12, e20, e21, e22, Qt):
    """out[s, p] = the error columns of the platform deviation (E - I = e, dp = d): the
    tool point ``d + (E - I) Q0 t`` and the rotation of E (chord angle, log vector)."""
    ex = d0 + e00 * Qt[p, 0] + e01 * Qt[p, 1] + e02 * Qt[p, 2]
    ey = d1 + e10 * Qt[p, 0] + e11 * Qt[p, 1] + e12 * Qt[p, 2]
    ez = d2 + e20 * Qt[p, 0] + e21 * Qt[p, 1] + e22 * Qt[p, 2]
    out[s, p, 0] = ex
    out[s, p, 1] = ey
    out[s, p, 2] = ez
    out[s, p, 3] = math.sqrt(ex * ex + ey * ey + ez * ez)
    c2 = (e00 * e00 + e01 * e01 + e02 * e02 + e10 * e10 + e11 * e11 + e12 * e12
          + e20 * e20 + e21 * e21 + e22 * e22)
    ang, fac = chord_angle(c2)
    out[s, p, 4] = fac * (e21 - e12)
    out[s, p, 5] = fac * (e02 - e20)
    out[s, p, 6] = fac * (e10 - e01)
    out[s, p, 7] = ang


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


@nb.njit(cache=True, nogil=True, inline="always")
def _limb_terms(s, p, k, dt0, dR0, R0n, t1n, dt1, du, dd, c, dc, cth, sth, qP, Q0,
                a0, dwc, dl, col):
    """The closure terms of limb k at sample s, pose p, into rows 3k..3k+2 of column
    ``col``: ``a0 = Q0 c``, ``dwc = Q0 dc - db`` (db the proximal centre's deviation,
    ``b = t0 + R0 Rz(theta) t1`` less its nominal) and ``dl = du + q dd``."""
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
        a0[3 * k + i, col] = (Q0[p, i, 0] * c[s, k, 0] + Q0[p, i, 1] * c[s, k, 1]
                              + Q0[p, i, 2] * c[s, k, 2])
        dwc[3 * k + i, col] = (Q0[p, i, 0] * dc[s, k, 0] + Q0[p, i, 1] * dc[s, k, 1]
                               + Q0[p, i, 2] * dc[s, k, 2]) - db
        dl[3 * k + i, col] = du[s, k, i] + qP[p, k] * dd[s, k, i]


@nb.njit(cache=True, nogil=True, fastmath={"contract"})
def distance_fk(dt0, dR0, R0n, t1n, dt1, du, dd, c, dc, cth, sth, qP, w0, l0, invL0,
                Q0, Qt, tol, lc, max_iter, out, conv, iters, mask):
    """Exact perturbed forward kinematics of a distance-limb mechanism.

    Per sample s and limb k: dt0, dt1, du, dd, c, dc (S, K, 3); dR0 (S, K, 3, 3) — the
    proximal centre ``b = t0 + R0 Rz(theta) t1`` less its nominal, the rod vector
    ``l = u + q d`` less its nominal, the platform centre c (platform frame) and its
    deviation.  Nominal: R0n (K, 3, 3), t1n (K, 3).  Per pose p and limb k: cth, sth, qP
    (P, K) the commands, w0, l0 (P, K, 3) nominal closure vectors, invL0 (P, K).  Q0
    (P, 3, 3) nominal platform rotations, Qt (P, 3) the tool offset ``Q0 t_tool``.
    tol (mm), lc (mm, rotation steps count as ``lc |dphi|``).  Writes out (S, P, 8)
    (dx, dy, dz, dpos, rx, ry, rz, drot; NaN where not converged), conv (S, P) bool and
    iters (S, P) Newton steps, for the sample-poses where ``mask`` (S, P) is set.
    """
    S = dt0.shape[0]
    K = dt0.shape[1]
    P = cth.shape[0]
    a0 = np.empty((K * 3, 1))
    dwc = np.empty((K * 3, 1))
    dl = np.empty((K * 3, 1))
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
                _limb_terms(s, p, k, dt0, dR0, R0n, t1n, dt1, du, dd, c, dc, cth, sth, qP,
                            Q0, a0, dwc, dl, 0)
            for i in range(3):
                for j in range(3):
                    Em[i, j] = 0.0
            dp0 = 0.0
            dp1 = 0.0
            dp2 = 0.0
            ok = False
            it = 0
            prev = 0.0
            while it < max_iter:
                it += 1
                for k in range(K):
                    # a = E Q0 c, dw = dp + (E - I) Q0 c + Q0 dc - db
                    j = 3 * k
                    c0 = a0[j, 0]
                    c1 = a0[j + 1, 0]
                    c2 = a0[j + 2, 0]
                    m0 = Em[0, 0] * c0 + Em[0, 1] * c1 + Em[0, 2] * c2
                    m1 = Em[1, 0] * c0 + Em[1, 1] * c1 + Em[1, 2] * c2
                    m2 = Em[2, 0] * c0 + Em[2, 1] * c1 + Em[2, 2] * c2
                    dw0 = dp0 + m0 + dwc[j, 0]
                    dw1 = dp1 + m1 + dwc[j + 1, 0]
                    dw2 = dp2 + m2 + dwc[j + 2, 0]
                    g0 = w0[p, k, 0]
                    g1 = w0[p, k, 1]
                    g2 = w0[p, k, 2]
                    h0 = l0[p, k, 0]
                    h1 = l0[p, k, 1]
                    h2 = l0[p, k, 2]
                    n0 = dl[j, 0]
                    n1 = dl[j + 1, 0]
                    n2 = dl[j + 2, 0]
                    il = invL0[p, k]
                    f[k] = 0.5 * il * (dw0 * (2.0 * g0 + dw0) + dw1 * (2.0 * g1 + dw1)
                                       + dw2 * (2.0 * g2 + dw2) - n0 * (2.0 * h0 + n0)
                                       - n1 * (2.0 * h1 + n1) - n2 * (2.0 * h2 + n2))
                    ww0 = g0 + dw0
                    ww1 = g1 + dw1
                    ww2 = g2 + dw2
                    b0 = c0 + m0
                    b1 = c1 + m1
                    b2 = c2 + m2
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
                step = max(step_p, step_r)
                # converged: this step below tol, or (Newton converging quadratically,
                # e_next ~ C step^2 with C ~ step / prev^2) the next one predicted below
                # tol / 10 once steps are small
                if step <= tol or (it >= 2 and step <= 1e-7 * lc and
                                   step * step * step <= 0.1 * tol * prev * prev):
                    ok = True
                    break
                prev = step
            if ok and _far(dp0, dp1, dp2, Em[0, 0], Em[0, 1], Em[0, 2], Em[1, 0], Em[1, 1],
                           Em[1, 2], Em[2, 0], Em[2, 1], Em[2, 2], lc):
                ok = False
            iters[s, p] = it
            conv[s, p] = ok
            if not ok:
                for j in range(8):
                    out[s, p, j] = np.nan
                continue
            _write_errors(out, s, p, dp0, dp1, dp2, Em[0, 0], Em[0, 1], Em[0, 2], Em[1, 0],
                          Em[1, 1], Em[1, 2], Em[2, 0], Em[2, 1], Em[2, 2], Qt)


@nb.njit(cache=True, nogil=True, fastmath={"contract"})
def distance_fk_chord(dt0, dR0, R0n, t1n, dt1, du, dd, c, dc, cth, sth, qP, w0, l0,
                      invL0, Q0, Qt, J0i, tol, lc, max_iter, out, conv, iters, retry):
    """The same solution by the chord (simplified Newton) method, samples side by side.

    Every step uses the nominal pose's inverse Jacobian ``J0i`` (P, 6, 6), so a step is
    one residual and one 6 x 6 product per sample, with no elimination; convergence is
    linear at the rate of the errors' size against the mechanism's (about 1e-3 per step
    for tolerances).  It stops a sample when its step is below ``tol`` or the next one
    (``step^2 / prev``) is predicted below ``tol / 10``.  Sample-poses that contract
    slowly (rate above 0.25), take a rotation step above 0.1 rad or do not converge in
    ``max_iter`` steps are flagged in ``retry`` (S, P) for the full Newton solver.
    """
    S = dt0.shape[0]
    K = dt0.shape[1]
    P = cth.shape[0]
    a0 = np.empty((K * 3, S))
    dwc = np.empty((K * 3, S))
    dl = np.empty((K * 3, S))
    Em = np.empty((9, S))
    dp = np.empty((3, S))
    prev = np.empty(S)
    state = np.empty(S, np.int64)     # 0 running, 1 converged, 2 give up
    nit = np.empty(S, np.int64)
    fk = np.empty((6, S))
    for p in range(P):
        for k in range(K):
            for s in range(S):
                _limb_terms(s, p, k, dt0, dR0, R0n, t1n, dt1, du, dd, c, dc, cth, sth, qP,
                            Q0, a0, dwc, dl, s)
        for s in range(S):
            for j in range(9):
                Em[j, s] = 0.0
            dp[0, s] = 0.0
            dp[1, s] = 0.0
            dp[2, s] = 0.0
            prev[s] = 1e300
            state[s] = 0
            nit[s] = 0
        for it in range(max_iter):
            # residuals of all samples, limb by limb (simple loops: vectorised)
            for k in range(K):
                g0 = w0[p, k, 0]
                g1 = w0[p, k, 1]
                g2 = w0[p, k, 2]
                q0 = l0[p, k, 0]
                q1 = l0[p, k, 1]
                q2 = l0[p, k, 2]
                il = 0.5 * invL0[p, k]
                for s in range(S):
                    b0 = a0[3 * k, s]
                    b1 = a0[3 * k + 1, s]
                    b2 = a0[3 * k + 2, s]
                    dw0 = dp[0, s] + Em[0, s] * b0 + Em[1, s] * b1 + Em[2, s] * b2 \
                        + dwc[3 * k, s]
                    dw1 = dp[1, s] + Em[3, s] * b0 + Em[4, s] * b1 + Em[5, s] * b2 \
                        + dwc[3 * k + 1, s]
                    dw2 = dp[2, s] + Em[6, s] * b0 + Em[7, s] * b1 + Em[8, s] * b2 \
                        + dwc[3 * k + 2, s]
                    h0 = dl[3 * k, s]
                    h1 = dl[3 * k + 1, s]
                    h2 = dl[3 * k + 2, s]
                    fk[k, s] = il * (dw0 * (2.0 * g0 + dw0) + dw1 * (2.0 * g1 + dw1)
                                     + dw2 * (2.0 * g2 + dw2) - h0 * (2.0 * q0 + h0)
                                     - h1 * (2.0 * q1 + h1) - h2 * (2.0 * q2 + h2))
            running = 0
            for s in range(S):
                run_s = state[s] == 0
                running += run_s
                x0 = -(J0i[p, 0, 0] * fk[0, s] + J0i[p, 0, 1] * fk[1, s]
                       + J0i[p, 0, 2] * fk[2, s] + J0i[p, 0, 3] * fk[3, s]
                       + J0i[p, 0, 4] * fk[4, s] + J0i[p, 0, 5] * fk[5, s])
                x1 = -(J0i[p, 1, 0] * fk[0, s] + J0i[p, 1, 1] * fk[1, s]
                       + J0i[p, 1, 2] * fk[2, s] + J0i[p, 1, 3] * fk[3, s]
                       + J0i[p, 1, 4] * fk[4, s] + J0i[p, 1, 5] * fk[5, s])
                x2 = -(J0i[p, 2, 0] * fk[0, s] + J0i[p, 2, 1] * fk[1, s]
                       + J0i[p, 2, 2] * fk[2, s] + J0i[p, 2, 3] * fk[3, s]
                       + J0i[p, 2, 4] * fk[4, s] + J0i[p, 2, 5] * fk[5, s])
                x3 = -(J0i[p, 3, 0] * fk[0, s] + J0i[p, 3, 1] * fk[1, s]
                       + J0i[p, 3, 2] * fk[2, s] + J0i[p, 3, 3] * fk[3, s]
                       + J0i[p, 3, 4] * fk[4, s] + J0i[p, 3, 5] * fk[5, s])
                x4 = -(J0i[p, 4, 0] * fk[0, s] + J0i[p, 4, 1] * fk[1, s]
                       + J0i[p, 4, 2] * fk[2, s] + J0i[p, 4, 3] * fk[3, s]
                       + J0i[p, 4, 4] * fk[4, s] + J0i[p, 4, 5] * fk[5, s])
                x5 = -(J0i[p, 5, 0] * fk[0, s] + J0i[p, 5, 1] * fk[1, s]
                       + J0i[p, 5, 2] * fk[2, s] + J0i[p, 5, 3] * fk[3, s]
                       + J0i[p, 5, 4] * fk[4, s] + J0i[p, 5, 5] * fk[5, s])
                t2 = x0 * x0 + x1 * x1 + x2 * x2
                step = max(max(abs(x3), abs(x4)), max(abs(x5), lc * max(
                    max(abs(x0), abs(x1)), abs(x2))))
                bad = not (t2 < 1e-2 and step < 0.25 * prev[s])
                go = 1.0 if (run_s and not bad) else 0.0
                x0 *= go
                x1 *= go
                x2 *= go
                t2 *= go
                # E <- exp(x) E with exp(x) - I = A [x]x + B [x]x^2 (series, |x| < 0.1)
                A = go * (1.0 - t2 / 6.0 * (1.0 - t2 / 20.0 * (1.0 - t2 / 42.0)))
                B = go * (0.5 - t2 / 24.0 * (1.0 - t2 / 30.0 * (1.0 - t2 / 56.0)))
                M00 = -B * (x1 * x1 + x2 * x2)
                M11 = -B * (x0 * x0 + x2 * x2)
                M22 = -B * (x0 * x0 + x1 * x1)
                M01 = -A * x2 + B * x0 * x1
                M10 = A * x2 + B * x0 * x1
                M02 = A * x1 + B * x0 * x2
                M20 = -A * x1 + B * x0 * x2
                M12 = -A * x0 + B * x1 * x2
                M21 = A * x0 + B * x1 * x2
                e00 = Em[0, s]
                e01 = Em[1, s]
                e02 = Em[2, s]
                e10 = Em[3, s]
                e11 = Em[4, s]
                e12 = Em[5, s]
                e20 = Em[6, s]
                e21 = Em[7, s]
                e22 = Em[8, s]
                Em[0, s] = M00 + M00 * e00 + M01 * e10 + M02 * e20 + e00
                Em[1, s] = M01 + M00 * e01 + M01 * e11 + M02 * e21 + e01
                Em[2, s] = M02 + M00 * e02 + M01 * e12 + M02 * e22 + e02
                Em[3, s] = M10 + M10 * e00 + M11 * e10 + M12 * e20 + e10
                Em[4, s] = M11 + M10 * e01 + M11 * e11 + M12 * e21 + e11
                Em[5, s] = M12 + M10 * e02 + M11 * e12 + M12 * e22 + e12
                Em[6, s] = M20 + M20 * e00 + M21 * e10 + M22 * e20 + e20
                Em[7, s] = M21 + M20 * e01 + M21 * e11 + M22 * e21 + e21
                Em[8, s] = M22 + M20 * e02 + M21 * e12 + M22 * e22 + e22
                dp[0, s] += go * x3
                dp[1, s] += go * x4
                dp[2, s] += go * x5
                done = step <= tol or (it >= 1 and step <= 1e-7 * lc and
                                       step * step <= 0.1 * tol * prev[s])
                nit[s] += 1 if run_s else 0
                state[s] = (2 if bad else (1 if done else 0)) if run_s else state[s]
                prev[s] = step if run_s else prev[s]
            if running == 0:
                break
        for s in range(S):
            iters[s, p] = nit[s]
            if state[s] == 1 and _far(dp[0, s], dp[1, s], dp[2, s], Em[0, s], Em[1, s],
                                      Em[2, s], Em[3, s], Em[4, s], Em[5, s], Em[6, s],
                                      Em[7, s], Em[8, s], lc):
                state[s] = 2
            if state[s] != 1:
                conv[s, p] = False
                retry[s, p] = True
                for j in range(8):
                    out[s, p, j] = np.nan
                continue
            conv[s, p] = True
            retry[s, p] = False
            _write_errors(out, s, p, dp[0, s], dp[1, s], dp[2, s], Em[0, s], Em[1, s],
                          Em[2, s], Em[3, s], Em[4, s], Em[5, s], Em[6, s], Em[7, s],
                          Em[8, s], Qt)


# -- the generic limb solver: any limbs, the chord method along the pose axis ------------
@nb.njit(cache=True, nogil=True, inline="always")
def _sincos_small(x):
    """(sin x, cos x) by their Taylor series: to rounding for |x| <= 0.5 (no libm call,
    so the loops that use it vectorise)."""
    x2 = x * x
    s = x * (1.0 - x2 * (1.0 / 6.0) * (1.0 - x2 * (1.0 / 20.0) * (1.0 - x2 * (1.0 / 42.0) * (
        1.0 - x2 * (1.0 / 72.0) * (1.0 - x2 * (1.0 / 110.0) * (1.0 - x2 * (1.0 / 156.0)))))))
    c = 1.0 - x2 * 0.5 * (1.0 - x2 * (1.0 / 12.0) * (1.0 - x2 * (1.0 / 30.0) * (
        1.0 - x2 * (1.0 / 56.0) * (1.0 - x2 * (1.0 / 90.0) * (1.0 - x2 * (1.0 / 132.0) * (
            1.0 - x2 * (1.0 / 182.0)))))))
    return s, c


@nb.njit(cache=True, nogil=True, fastmath={"contract"}, inline="always")
def _limb_step(M, F, s, fn, jt, g, cqT, sqT, qvT, u, x, cv, sv):  # pragma: no cover
    """M <- M J(q) F[s, fn] along the pose axis: M (12, P) the limb's product so far (top
    three rows, row-major), J = Rz(q) (jt 0) or Tz(q) (jt 1), q joint g's nominal value
    (cos cqT[g], sin sqT[g], value qvT[g]: (P,)) plus, for a passive joint (its unknown
    row u >= 0), the deviation x[u] (P,); an actuated joint is held.  cv, sv (P,) work.
    (Whole arrays indexed in the loops, no row views: views cost reference counting.)"""
    P = np.uint64(M.shape[1])
    b00 = F[s, fn, 0, 0]; b01 = F[s, fn, 0, 1]; b02 = F[s, fn, 0, 2]; b03 = F[s, fn, 0, 3]
    b10 = F[s, fn, 1, 0]; b11 = F[s, fn, 1, 1]; b12 = F[s, fn, 1, 2]; b13 = F[s, fn, 1, 3]
    b20 = F[s, fn, 2, 0]; b21 = F[s, fn, 2, 1]; b22 = F[s, fn, 2, 2]; b23 = F[s, fn, 2, 3]
    if jt == 0:
        if u < 0:
            for p in range(P):
                cv[p] = cqT[g, p]
                sv[p] = sqT[g, p]
        else:
            for p in range(P):
                ds, dc = _sincos_small(x[u, p])
                cv[p] = cqT[g, p] * dc - sqT[g, p] * ds
                sv[p] = sqT[g, p] * dc + cqT[g, p] * ds
        for i in range(3):
            r = 4 * i
            for p in range(P):
                a0 = cv[p] * M[r, p] + sv[p] * M[r + 1, p]
                a1 = cv[p] * M[r + 1, p] - sv[p] * M[r, p]
                a2 = M[r + 2, p]
                M[r, p] = a0 * b00 + a1 * b10 + a2 * b20
                M[r + 1, p] = a0 * b01 + a1 * b11 + a2 * b21
                M[r + 2, p] = a0 * b02 + a1 * b12 + a2 * b22
                M[r + 3, p] = a0 * b03 + a1 * b13 + a2 * b23 + M[r + 3, p]
    else:
        if u < 0:
            for p in range(P):
                cv[p] = qvT[g, p]
        else:
            for p in range(P):
                cv[p] = qvT[g, p] + x[u, p]
        for i in range(3):
            r = 4 * i
            for p in range(P):
                a0 = M[r, p]
                a1 = M[r + 1, p]
                a2 = M[r + 2, p]
                M[r, p] = a0 * b00 + a1 * b10 + a2 * b20
                M[r + 1, p] = a0 * b01 + a1 * b11 + a2 * b21
                M[r + 2, p] = a0 * b02 + a1 * b12 + a2 * b22
                M[r + 3, p] = a0 * b03 + a1 * b13 + a2 * b23 + M[r + 3, p] + cv[p] * a2


@nb.njit(cache=True, nogil=True, fastmath={"contract"}, inline="always")
def _apply(A, x, y):  # pragma: no cover
    """y (n, P) = sum_j A[:, j] x[j] per pose: A (n, k, P), x (k, P), k a multiple of 3."""
    P = np.uint64(y.shape[1])
    for u in range(A.shape[0]):
        for p in range(P):
            y[u, p] = 0.0
        for j in range(0, A.shape[1], 3):
            for p in range(P):
                y[u, p] += A[u, j, p] * x[j, p] + A[u, j + 1, p] * x[j + 1, p] \
                    + A[u, j + 2, p] * x[j + 2, p]


@nb.njit(cache=True, nogil=True, fastmath={"contract"})
def limb_chord(start, F, jtype, junk, lfo, lnj, ljo, kpre, cqT, sqT, qvT, Q0T, p0T, Qt, Y0T,
               utype, rows, tol, lc, max_iter, out, conv, iters, retry):  # pragma: no cover
    """Exact perturbed platform pose of any limb mechanism by the chord method.

    Unknowns per sample-pose: the platform deviation from its nominal pose (rotation
    ``E = exp(dphi)`` applied on the left, kept as ``E - I``, and the position ``dp``,
    mm; a spherical platform (``rows`` 3) only turns) and every limb's passive joint
    deviations (rad, mm).  Residual of limb i with the actuators held: the skew part of
    ``T_i R_X^T`` (rad) and, for ``rows`` 6, ``t_i - p_X`` (mm), ``T_i`` the limb's end
    (perturbed factors, joints at their nominal value plus the deviation).  Start: the
    first-order solution ``start``; every step ``-Y0 r`` with ``Y0`` the minimum-norm
    inverse of the closure Jacobian at the nominal pose (one product, no elimination).
    Vectorised along the pose axis, sample by sample, so that each sample's numbers do
    not depend on the others.

    start (S, nu, P) (unknowns: dphi, dp, then the passive joints, limb by limb);
    F (S, NF, 3, 4) every limb's perturbed factors, limb i at ``lfo[i] .. lfo[i] +
    lnj[i]``; its joints ``ljo[i] ..`` of type ``jtype`` (0 R, 1 P) with unknown row
    ``junk`` (-1: actuated), the first ``kpre[i]`` of them actuated (their product is
    computed once per sample); cqT, sqT, qvT (NJ, P) nominal joint cos, sin, value; Q0T
    (9, P), p0T (3, P) nominal platform rotation (row-major) and position (mm); Qt (P, 3)
    the tool offset ``Q0 t``; Y0T (nu, rows L, P) minus the chord matrix; utype (nu,) 1
    for a passive R joint's row.  tol (mm; rotations count as ``lc |dphi|``).  Stops a
    sample-pose when its platform step is below ``tol`` or the next one (``step^2 /
    prev``) is predicted below ``tol / 10``; flags it in ``retry`` (S, P) when a step
    contracts slowly (rate above 0.25), a rotation step is 0.1 rad or more, a passive R
    joint strays 0.5 rad or ``max_iter`` steps pass.  Writes out (S, P, 8) (NaN where
    not converged), conv (S, P) and iters (S, P) (residual evaluations).
    """
    S = start.shape[0]
    P = Q0T.shape[1]
    nu = Y0T.shape[0]
    L = lfo.shape[0]
    x = np.zeros((nu, P))
    y = np.empty((nu, P))
    r = np.empty((Y0T.shape[1], P))
    M = np.empty((12, P))
    Mpre = np.empty((12 * L, P))
    Em = np.empty((9, P))
    dp = np.zeros((3, P))
    Rx = np.empty((9, P))
    px = np.empty((3, P))
    cv = np.empty(P)
    sv = np.empty(P)
    prev = np.empty(P)
    gov = np.empty(P)
    state = np.empty(P, np.int64)        # 0 running, 1 converged, 2 give up
    nit = np.empty(P, np.int64)
    uP = np.uint64(P)
    for s in range(S):
        # -- start at the first-order solution
        for u in range(nu):
            for p in range(uP):
                x[u, p] = start[s, u, p]
        for p in range(P):
            x0 = x[0, p]
            x1 = x[1, p]
            x2 = x[2, p]
            t2 = x0 * x0 + x1 * x1 + x2 * x2
            step = lc * max(max(abs(x0), abs(x1)), abs(x2))
            if rows == 6:
                dp[0, p] = x[3, p]
                dp[1, p] = x[4, p]
                dp[2, p] = x[5, p]
                step = max(step, max(max(abs(x[3, p]), abs(x[4, p])), abs(x[5, p])))
            state[p] = 0 if t2 < 1e-2 else 2
            t2 = min(t2, 1e-2)
            a = 1.0 - t2 * (1.0 / 6.0) * (1.0 - t2 * (1.0 / 20.0) * (
                1.0 - t2 * (1.0 / 42.0) * (1.0 - t2 * (1.0 / 72.0))))
            b = 0.5 * (1.0 - t2 * (1.0 / 12.0) * (1.0 - t2 * (1.0 / 30.0) * (
                1.0 - t2 * (1.0 / 56.0) * (1.0 - t2 * (1.0 / 90.0)))))
            Em[0, p] = -b * (x1 * x1 + x2 * x2)
            Em[4, p] = -b * (x0 * x0 + x2 * x2)
            Em[8, p] = -b * (x0 * x0 + x1 * x1)
            Em[1, p] = -a * x2 + b * x0 * x1
            Em[3, p] = a * x2 + b * x0 * x1
            Em[2, p] = a * x1 + b * x0 * x2
            Em[6, p] = -a * x1 + b * x0 * x2
            Em[5, p] = -a * x0 + b * x1 * x2
            Em[7, p] = a * x0 + b * x1 * x2
            prev[p] = step
            nit[p] = 0
        for u in range(rows, nu):
            if utype[u] == 1:
                for p in range(P):
                    if not abs(x[u, p]) <= 0.5:
                        state[p] = 2
        # -- each limb's product up to its first passive joint
        for i in range(L):
            f = lfo[i]
            for e in range(12):
                v = F[s, f, e // 4, e % 4]
                for p in range(uP):
                    M[e, p] = v
            for k in range(kpre[i]):
                g = ljo[i] + k
                _limb_step(M, F, s, f + k + 1, jtype[g], g, cqT, sqT, qvT, -1, x, cv, sv)
            for e in range(12):
                for p in range(uP):
                    Mpre[12 * i + e, p] = M[e, p]
        # -- chord steps
        for it in range(max_iter):
            # the platform: R_X = (I + E) Q0, p_X = p0 + dp
            for p in range(uP):
                for a_ in range(3):
                    e = 3 * a_
                    for b_ in range(3):
                        Rx[e + b_, p] = (Q0T[e + b_, p] + Em[e, p] * Q0T[b_, p]
                                         + Em[e + 1, p] * Q0T[3 + b_, p]
                                         + Em[e + 2, p] * Q0T[6 + b_, p])
                    px[a_, p] = p0T[a_, p] + dp[a_, p]
            for i in range(L):
                f = lfo[i]
                for e in range(12):
                    for p in range(uP):
                        M[e, p] = Mpre[12 * i + e, p]
                for k in range(kpre[i], lnj[i]):
                    g = ljo[i] + k
                    _limb_step(M, F, s, f + k + 1, jtype[g], g, cqT, sqT, qvT, junk[g], x,
                               cv, sv)
                # residual rows: the skew part of T R_X^T, then t - p_X
                j0 = rows * i
                for p in range(uP):
                    g01 = M[0, p] * Rx[3, p] + M[1, p] * Rx[4, p] + M[2, p] * Rx[5, p]
                    g10 = M[4, p] * Rx[0, p] + M[5, p] * Rx[1, p] + M[6, p] * Rx[2, p]
                    g02 = M[0, p] * Rx[6, p] + M[1, p] * Rx[7, p] + M[2, p] * Rx[8, p]
                    g20 = M[8, p] * Rx[0, p] + M[9, p] * Rx[1, p] + M[10, p] * Rx[2, p]
                    g12 = M[4, p] * Rx[6, p] + M[5, p] * Rx[7, p] + M[6, p] * Rx[8, p]
                    g21 = M[8, p] * Rx[3, p] + M[9, p] * Rx[4, p] + M[10, p] * Rx[5, p]
                    r[j0, p] = 0.5 * (g21 - g12)
                    r[j0 + 1, p] = 0.5 * (g02 - g20)
                    r[j0 + 2, p] = 0.5 * (g10 - g01)
                if rows == 6:
                    for p in range(uP):
                        r[j0 + 3, p] = M[3, p] - px[0, p]
                        r[j0 + 4, p] = M[7, p] - px[1, p]
                        r[j0 + 5, p] = M[11, p] - px[2, p]
            _apply(Y0T, r, y)
            running = 0
            for p in range(uP):
                run = state[p] == 0
                x0 = y[0, p]
                x1 = y[1, p]
                x2 = y[2, p]
                x3 = 0.0
                x4 = 0.0
                x5 = 0.0
                if rows == 6:
                    x3 = y[3, p]
                    x4 = y[4, p]
                    x5 = y[5, p]
                t2 = x0 * x0 + x1 * x1 + x2 * x2
                step = max(max(max(abs(x3), abs(x4)), abs(x5)),
                           lc * max(max(abs(x0), abs(x1)), abs(x2)))
                pv = prev[p]
                done = (step <= tol) | ((it >= 1) & (step <= 1e-7 * lc) &
                                        (step * step <= 0.1 * tol * pv))
                go = run & (done | ((t2 < 1e-2) & (step < 0.25 * pv)))
                # (branch-free: selects keep the state of samples that do not step)
                # E <- exp(x) E with exp(x) - I = A [x]x + B [x]x^2 (series, |x| < 0.1)
                A = 1.0 - t2 * (1.0 / 6.0) * (1.0 - t2 * (1.0 / 20.0) * (
                    1.0 - t2 * (1.0 / 42.0) * (1.0 - t2 * (1.0 / 72.0))))
                B = 0.5 * (1.0 - t2 * (1.0 / 12.0) * (1.0 - t2 * (1.0 / 30.0) * (
                    1.0 - t2 * (1.0 / 56.0) * (1.0 - t2 * (1.0 / 90.0)))))
                M00 = -B * (x1 * x1 + x2 * x2)
                M11 = -B * (x0 * x0 + x2 * x2)
                M22 = -B * (x0 * x0 + x1 * x1)
                M01 = -A * x2 + B * x0 * x1
                M10 = A * x2 + B * x0 * x1
                M02 = A * x1 + B * x0 * x2
                M20 = -A * x1 + B * x0 * x2
                M12 = -A * x0 + B * x1 * x2
                M21 = A * x0 + B * x1 * x2
                e00 = Em[0, p]; e01 = Em[1, p]; e02 = Em[2, p]
                e10 = Em[3, p]; e11 = Em[4, p]; e12 = Em[5, p]
                e20 = Em[6, p]; e21 = Em[7, p]; e22 = Em[8, p]
                n00 = M00 + M00 * e00 + M01 * e10 + M02 * e20 + e00
                n01 = M01 + M00 * e01 + M01 * e11 + M02 * e21 + e01
                n02 = M02 + M00 * e02 + M01 * e12 + M02 * e22 + e02
                n10 = M10 + M10 * e00 + M11 * e10 + M12 * e20 + e10
                n11 = M11 + M10 * e01 + M11 * e11 + M12 * e21 + e11
                n12 = M12 + M10 * e02 + M11 * e12 + M12 * e22 + e12
                n20 = M20 + M20 * e00 + M21 * e10 + M22 * e20 + e20
                n21 = M21 + M20 * e01 + M21 * e11 + M22 * e21 + e21
                n22 = M22 + M20 * e02 + M21 * e12 + M22 * e22 + e22
                Em[0, p] = n00 if go else e00
                Em[1, p] = n01 if go else e01
                Em[2, p] = n02 if go else e02
                Em[3, p] = n10 if go else e10
                Em[4, p] = n11 if go else e11
                Em[5, p] = n12 if go else e12
                Em[6, p] = n20 if go else e20
                Em[7, p] = n21 if go else e21
                Em[8, p] = n22 if go else e22
                if rows == 6:
                    d0 = dp[0, p]
                    d1 = dp[1, p]
                    d2 = dp[2, p]
                    dp[0, p] = d0 + x3 if go else d0
                    dp[1, p] = d1 + x4 if go else d1
                    dp[2, p] = d2 + x5 if go else d2
                gov[p] = 1.0 if go else 0.0
                prev[p] = step if go else pv
                nit[p] += 1 if run else 0
                st = state[p]
                state[p] = (1 if done else 0) if go else (2 if run else st)
                running += 1 if (go and not done) else 0
            for u in range(rows, nu):
                for p in range(uP):
                    x[u, p] = x[u, p] + y[u, p] if gov[p] != 0.0 else x[u, p]
                if utype[u] == 1:
                    for p in range(P):
                        if gov[p] != 0.0 and not abs(x[u, p]) <= 0.5:
                            state[p] = 2
            if running == 0:
                break
        for p in range(P):
            iters[s, p] = nit[p]
            ok = state[p] == 1 and not _far(dp[0, p], dp[1, p], dp[2, p], Em[0, p],
                                            Em[1, p], Em[2, p], Em[3, p], Em[4, p],
                                            Em[5, p], Em[6, p], Em[7, p], Em[8, p], lc)
            conv[s, p] = ok
            retry[s, p] = not ok
            if not ok:
                for j in range(8):
                    out[s, p, j] = np.nan
                continue
            _write_errors(out, s, p, dp[0, p], dp[1, p], dp[2, p], Em[0, p], Em[1, p],
                          Em[2, p], Em[3, p], Em[4, p], Em[5, p], Em[6, p], Em[7, p],
                          Em[8, p], Qt)


# -- the distance solver: compiled per-sample geometry, chord steps along the pose axis ---
# (issue 11).  One call per block: the inserts' twists (sparse screw map), the factors the
# distance closures read (serial_kernels.assemble_factors), then per sample its geometry
# deviations as scalars and, per tile of DT poses side by side (rows DT apart in one work
# array, unsigned indexes: loops LLVM vectorises), the chord steps of distance_fk_chord.
DT = 16          # poses per tile (LLVM vectorises no loop of fewer than 16 that needs
                 # run-time alias checks)
_DNOM = 126      # rows of a tile of the per-pose table (ParallelPropagator._distance_tables)
_DLIMB = 13      # rows per limb in it, from row 48
_DX = 66         # rows of the work tile
_DG = 24         # per limb: t0, R0 (row-major), t1, u, d, c (absolute) / their derived terms


@nb.njit(cache=True, nogil=True, inline="always")
def _distance_geometry_of(F, s, lf, k, v):  # pragma: no cover
    """Limb k's distance geometry from sample s's factors F (S, NF, 3, 4) into v[24 k:]:
    t0, R0 (row-major), t1 (the proximal centre ``b = t0 + R0 Rz(theta) t1``; R0 = I,
    t1 = 0 for a leg), u, d (the rod ``l = u + q d``; d = 0 for a fixed rod) and c (the
    platform centre in the platform frame).  lf[k]: factor indexes f0, f1, fa, fb, fn
    (-1: none)."""
    o = _DG * k
    f0 = lf[k, 0]
    for i in range(3):
        v[o + i] = F[s, f0, i, 3]
    if lf[k, 1] >= 0:
        for i in range(3):
            for j in range(3):
                v[o + 3 + 3 * i + j] = F[s, f0, i, j]
            v[o + 12 + i] = F[s, lf[k, 1], i, 3]
    else:
        for i in range(3):
            for j in range(3):
                v[o + 3 + 3 * i + j] = 1.0 if i == j else 0.0
            v[o + 12 + i] = 0.0
    fa = lf[k, 2]
    fb = lf[k, 3]
    for i in range(3):
        if fb >= 0:
            v[o + 15 + i] = F[s, fa, i, 3] + (F[s, fa, i, 0] * F[s, fb, 0, 3]
                                              + F[s, fa, i, 1] * F[s, fb, 1, 3]
                                              + F[s, fa, i, 2] * F[s, fb, 2, 3])
            v[o + 18 + i] = F[s, fa, i, 2]
        else:
            v[o + 15 + i] = F[s, fa, i, 3]
            v[o + 18 + i] = 0.0
    fn = lf[k, 4]
    for i in range(3):
        v[o + 21 + i] = -(F[s, fn, 0, i] * F[s, fn, 0, 3] + F[s, fn, 1, i] * F[s, fn, 1, 3]
                          + F[s, fn, 2, i] * F[s, fn, 2, 3])


@nb.njit(cache=True, nogil=True)
def distance_nominal(F, lf, out):  # pragma: no cover
    """out (K, 24): the distance geometry (see :func:`_distance_geometry_of`) of F[0]."""
    v = out.reshape(-1)
    for k in range(lf.shape[0]):
        _distance_geometry_of(F, 0, lf, k, v)


@nb.njit(cache=True, nogil=True, fastmath={"contract"}, inline="always")
def _distance_residual(X, nom, kb, xb, uT, p, e00, e01, e02, e10, e11, e12, e20, e21, e22,
                       d0, d1, d2):  # pragma: no cover
    """f_k = (dw.(2 w0 + dw) - dl.(2 l0 + dl)) / (2 L0) of one limb at lane p: ``dw = dp
    + (E - I) a0 + dwc`` from the work rows xb (a0, dwc, the rod term) and the table
    rows kb (2 w0 at +6, 1 / (2 L0) at +12)."""
    u2 = np.uint64(2)
    b0 = X[xb + p]
    b1 = X[xb + uT + p]
    b2 = X[xb + u2 * uT + p]
    dw0 = d0 + e00 * b0 + e01 * b1 + e02 * b2 + X[xb + np.uint64(3) * uT + p]
    dw1 = d1 + e10 * b0 + e11 * b1 + e12 * b2 + X[xb + np.uint64(4) * uT + p]
    dw2 = d2 + e20 * b0 + e21 * b1 + e22 * b2 + X[xb + np.uint64(5) * uT + p]
    return nom[kb + np.uint64(12) * uT + p] * (
        dw0 * (nom[kb + np.uint64(6) * uT + p] + dw0)
        + dw1 * (nom[kb + np.uint64(7) * uT + p] + dw1)
        + dw2 * (nom[kb + np.uint64(8) * uT + p] + dw2) - X[xb + np.uint64(6) * uT + p])


@nb.njit(cache=True, nogil=True, fastmath={"contract"})
def distance_chord(delta, tcol, tins, tcmp, tval, tw, consts, prog, F, geo, lf, gn, nom, P,
                   tol, lc, max_iter, out, conv, iters, retry):  # pragma: no cover
    """Exact perturbed platform pose of six distance limbs by the chord method, one block.

    delta (S, m) screw magnitudes; (tcol, tins, tcmp, tval) the screw map as triplets
    (insert ``tins`` component ``tcmp`` gets ``tval delta[:, tcol]``) into tw (S, G, 6);
    consts, prog the factor program of the factors the closures read, assembled into F
    (S, NF, 3, 4) (:func:`serial_kernels.assemble_factors`); geo (S, 6 * 24) work
    (each sample's geometry terms); lf (6, 5) each limb's
    factor indexes (:func:`_distance_geometry_of`); gn (6, 24) the nominal geometry;
    nom the per-pose table (tiles of DT poses, ``_DNOM`` rows: Q0, Qt, J0i, then per
    limb Q0 c0, cos and sin of the command, the leg's command, 2 w0, 2 l0, 1 / (2 L0));
    P poses.  The closures, the steps, the stop (``tol``; rotations count as
    ``lc |dphi|``) and the give-ups (``retry``) are those of :func:`distance_fk_chord`;
    writes out (S, P, 8) (NaN where not converged), conv, iters (residual evaluations)
    and retry (S, P).  Each sample's numbers depend on its own inputs only.
    """
    S = delta.shape[0]
    K = lf.shape[0]
    nT = nom.shape[0] // (_DNOM * DT)
    uT = np.uint64(DT)
    u2 = np.uint64(2)
    u3 = np.uint64(3)
    for s in range(S):
        for g in range(tw.shape[1]):
            for c in range(6):
                tw[s, g, c] = 0.0
        for e in range(tcol.shape[0]):
            tw[s, tins[e], tcmp[e]] += tval[e] * delta[s, tcol[e]]
    assemble_factors(tw, consts, prog, F)
    v = np.empty(_DG * K)
    for s in range(S):
        gd = geo[s]
        # -- the sample's geometry deviations, as the terms the closures need:
        # db = u0 + cos(theta) uc + sin(theta) us, dc, du, dd
        for k in range(K):
            _distance_geometry_of(F, s, lf, k, v)
            o = _DG * k
            t1x = gn[k, 12]
            t1y = gn[k, 13]
            t1z = gn[k, 14]
            e1x = v[o + 12] - t1x
            e1y = v[o + 13] - t1y
            e1z = v[o + 14] - t1z
            for i in range(3):
                r0 = v[o + 3 + 3 * i]
                r1 = v[o + 4 + 3 * i]
                r2 = v[o + 5 + 3 * i]
                q0 = r0 - gn[k, 3 + 3 * i]
                q1 = r1 - gn[k, 4 + 3 * i]
                q2 = r2 - gn[k, 5 + 3 * i]
                gd[o + i] = v[o + 21 + i] - gn[k, 21 + i]                            # dc
                gd[o + 3 + i] = (v[o + i] - gn[k, i]) + q2 * t1z + r2 * e1z          # u0
                gd[o + 6 + i] = q0 * t1x + q1 * t1y + r0 * e1x + r1 * e1y            # uc
                gd[o + 9 + i] = q1 * t1x - q0 * t1y + r1 * e1x - r0 * e1y            # us
                gd[o + 12 + i] = v[o + 15 + i] - gn[k, 15 + i]                       # du
                gd[o + 15 + i] = v[o + 18 + i] - gn[k, 18 + i]                       # dd
    # per tile: its table rows, then the work rows, in one array (rows DT apart: the
    # loops below index one array only, so they need no run-time alias checks)
    X = np.empty((_DNOM + _DX) * DT)
    base = np.uint64(0)
    for t in range(nT):
        for i in range(_DNOM * DT):
            X[i] = nom[t * _DNOM * DT + i]
        tb = np.uint64(t * _DNOM) * uT
        for s in range(S):
            gd = geo[s]
            # -- per limb (the table read from nom: one alias check in this loop): a0 = Q0 c, dwc = Q0 dc - db, the rod term dl.(2 l0 + dl)
            for k in range(K):
                o = _DG * k
                c0 = gd[o]
                c1 = gd[o + 1]
                c2 = gd[o + 2]
                a0 = gd[o + 3]
                a1 = gd[o + 4]
                a2 = gd[o + 5]
                b0 = gd[o + 6]
                b1 = gd[o + 7]
                b2 = gd[o + 8]
                h0 = gd[o + 9]
                h1 = gd[o + 10]
                h2 = gd[o + 11]
                m0 = gd[o + 12]
                m1 = gd[o + 13]
                m2 = gd[o + 14]
                n0 = gd[o + 15]
                n1 = gd[o + 16]
                n2 = gd[o + 17]
                kb = tb + np.uint64(48 + _DLIMB * k) * uT
                xb = np.uint64(126 + 7 * k) * uT
                for p in range(uT):
                    q0 = nom[tb + p] * c0 + nom[tb + uT + p] * c1 \
                        + nom[tb + u2 * uT + p] * c2
                    q1 = nom[tb + u3 * uT + p] * c0 + nom[tb + np.uint64(4) * uT + p] * c1 \
                        + nom[tb + np.uint64(5) * uT + p] * c2
                    q2 = nom[tb + np.uint64(6) * uT + p] * c0 \
                        + nom[tb + np.uint64(7) * uT + p] * c1 \
                        + nom[tb + np.uint64(8) * uT + p] * c2
                    ct = nom[kb + u3 * uT + p]
                    st = nom[kb + np.uint64(4) * uT + p]
                    qp = nom[kb + np.uint64(5) * uT + p]
                    X[xb + p] = nom[kb + p] + q0
                    X[xb + uT + p] = nom[kb + uT + p] + q1
                    X[xb + u2 * uT + p] = nom[kb + u2 * uT + p] + q2
                    X[xb + u3 * uT + p] = q0 - (a0 + ct * b0 + st * h0)
                    X[xb + np.uint64(4) * uT + p] = q1 - (a1 + ct * b1 + st * h1)
                    X[xb + np.uint64(5) * uT + p] = q2 - (a2 + ct * b2 + st * h2)
                    l0 = m0 + qp * n0
                    l1 = m1 + qp * n1
                    l2 = m2 + qp * n2
                    X[xb + np.uint64(6) * uT + p] = (
                        l0 * (nom[kb + np.uint64(9) * uT + p] + l0)
                        + l1 * (nom[kb + np.uint64(10) * uT + p] + l1)
                        + l2 * (nom[kb + np.uint64(11) * uT + p] + l2))
            # rows 0-125 the tile's table, 126-167 per limb a0, dwc, the rod term;
            # 168-176 E - I, 177-179 dp, 180 prev, 181 state (0 running, 1 converged,
            # 2 give up), 182 steps, 183-190 the errors, 191 chord / sqrt 8
            for r in range(168, 180):
                for p in range(uT):
                    X[np.uint64(r) * uT + p] = 0.0
            for p in range(uT):
                X[np.uint64(180) * uT + p] = 1e300
                X[np.uint64(181) * uT + p] = 0.0
                X[np.uint64(182) * uT + p] = 0.0
            jb = base + np.uint64(12) * uT
            for it in range(max_iter):
                running = 0
                for p in range(uT):
                    e00 = X[np.uint64(168) * uT + p]
                    e01 = X[np.uint64(169) * uT + p]
                    e02 = X[np.uint64(170) * uT + p]
                    e10 = X[np.uint64(171) * uT + p]
                    e11 = X[np.uint64(172) * uT + p]
                    e12 = X[np.uint64(173) * uT + p]
                    e20 = X[np.uint64(174) * uT + p]
                    e21 = X[np.uint64(175) * uT + p]
                    e22 = X[np.uint64(176) * uT + p]
                    d0 = X[np.uint64(177) * uT + p]
                    d1 = X[np.uint64(178) * uT + p]
                    d2 = X[np.uint64(179) * uT + p]
                    f0 = _distance_residual(X, X, base + np.uint64(48) * uT, np.uint64(126) * uT,
                                            uT, p, e00, e01, e02, e10, e11, e12, e20, e21,
                                            e22, d0, d1, d2)
                    f1 = _distance_residual(X, X, base + np.uint64(61) * uT,
                                            np.uint64(133) * uT, uT, p, e00, e01, e02, e10,
                                            e11, e12, e20, e21, e22, d0, d1, d2)
                    f2 = _distance_residual(X, X, base + np.uint64(74) * uT,
                                            np.uint64(140) * uT, uT, p, e00, e01, e02, e10,
                                            e11, e12, e20, e21, e22, d0, d1, d2)
                    f3 = _distance_residual(X, X, base + np.uint64(87) * uT,
                                            np.uint64(147) * uT, uT, p, e00, e01, e02, e10,
                                            e11, e12, e20, e21, e22, d0, d1, d2)
                    f4 = _distance_residual(X, X, base + np.uint64(100) * uT,
                                            np.uint64(154) * uT, uT, p, e00, e01, e02, e10,
                                            e11, e12, e20, e21, e22, d0, d1, d2)
                    f5 = _distance_residual(X, X, base + np.uint64(113) * uT,
                                            np.uint64(161) * uT, uT, p, e00, e01, e02, e10,
                                            e11, e12, e20, e21, e22, d0, d1, d2)
                    x0 = -(X[jb + p] * f0 + X[jb + uT + p] * f1
                           + X[jb + u2 * uT + p] * f2 + X[jb + u3 * uT + p] * f3
                           + X[jb + np.uint64(4) * uT + p] * f4
                           + X[jb + np.uint64(5) * uT + p] * f5)
                    x1 = -(X[jb + np.uint64(6) * uT + p] * f0
                           + X[jb + np.uint64(7) * uT + p] * f1
                           + X[jb + np.uint64(8) * uT + p] * f2
                           + X[jb + np.uint64(9) * uT + p] * f3
                           + X[jb + np.uint64(10) * uT + p] * f4
                           + X[jb + np.uint64(11) * uT + p] * f5)
                    x2 = -(X[jb + np.uint64(12) * uT + p] * f0
                           + X[jb + np.uint64(13) * uT + p] * f1
                           + X[jb + np.uint64(14) * uT + p] * f2
                           + X[jb + np.uint64(15) * uT + p] * f3
                           + X[jb + np.uint64(16) * uT + p] * f4
                           + X[jb + np.uint64(17) * uT + p] * f5)
                    x3 = -(X[jb + np.uint64(18) * uT + p] * f0
                           + X[jb + np.uint64(19) * uT + p] * f1
                           + X[jb + np.uint64(20) * uT + p] * f2
                           + X[jb + np.uint64(21) * uT + p] * f3
                           + X[jb + np.uint64(22) * uT + p] * f4
                           + X[jb + np.uint64(23) * uT + p] * f5)
                    x4 = -(X[jb + np.uint64(24) * uT + p] * f0
                           + X[jb + np.uint64(25) * uT + p] * f1
                           + X[jb + np.uint64(26) * uT + p] * f2
                           + X[jb + np.uint64(27) * uT + p] * f3
                           + X[jb + np.uint64(28) * uT + p] * f4
                           + X[jb + np.uint64(29) * uT + p] * f5)
                    x5 = -(X[jb + np.uint64(30) * uT + p] * f0
                           + X[jb + np.uint64(31) * uT + p] * f1
                           + X[jb + np.uint64(32) * uT + p] * f2
                           + X[jb + np.uint64(33) * uT + p] * f3
                           + X[jb + np.uint64(34) * uT + p] * f4
                           + X[jb + np.uint64(35) * uT + p] * f5)
                    pv = X[np.uint64(180) * uT + p]
                    st = X[np.uint64(181) * uT + p]
                    t2 = x0 * x0 + x1 * x1 + x2 * x2
                    sr = abs(x0)
                    sr = abs(x1) if abs(x1) > sr else sr
                    sr = abs(x2) if abs(x2) > sr else sr
                    step = lc * sr
                    step = abs(x3) if abs(x3) > step else step
                    step = abs(x4) if abs(x4) > step else step
                    step = abs(x5) if abs(x5) > step else step
                    run = st == 0.0
                    bad = not ((t2 < 1e-2) & (step < 0.25 * pv))
                    gof = 1.0 if (run & (not bad)) else 0.0
                    x0 *= gof
                    x1 *= gof
                    x2 *= gof
                    t2 *= gof
                    # E <- exp(x) E, exp(x) - I = A [x]x + B [x]x^2 (series, |x| < 0.1)
                    A = gof * (1.0 - t2 / 6.0 * (1.0 - t2 / 20.0 * (1.0 - t2 / 42.0)))
                    B = gof * (0.5 - t2 / 24.0 * (1.0 - t2 / 30.0 * (1.0 - t2 / 56.0)))
                    M00 = -B * (x1 * x1 + x2 * x2)
                    M11 = -B * (x0 * x0 + x2 * x2)
                    M22 = -B * (x0 * x0 + x1 * x1)
                    M01 = -A * x2 + B * x0 * x1
                    M10 = A * x2 + B * x0 * x1
                    M02 = A * x1 + B * x0 * x2
                    M20 = -A * x1 + B * x0 * x2
                    M12 = -A * x0 + B * x1 * x2
                    M21 = A * x0 + B * x1 * x2
                    X[np.uint64(168) * uT + p] = M00 + M00 * e00 + M01 * e10 + M02 * e20 + e00
                    X[np.uint64(169) * uT + p] = M01 + M00 * e01 + M01 * e11 + M02 * e21 + e01
                    X[np.uint64(170) * uT + p] = M02 + M00 * e02 + M01 * e12 + M02 * e22 + e02
                    X[np.uint64(171) * uT + p] = M10 + M10 * e00 + M11 * e10 + M12 * e20 + e10
                    X[np.uint64(172) * uT + p] = M11 + M10 * e01 + M11 * e11 + M12 * e21 + e11
                    X[np.uint64(173) * uT + p] = M12 + M10 * e02 + M11 * e12 + M12 * e22 + e12
                    X[np.uint64(174) * uT + p] = M20 + M20 * e00 + M21 * e10 + M22 * e20 + e20
                    X[np.uint64(175) * uT + p] = M21 + M20 * e01 + M21 * e11 + M22 * e21 + e21
                    X[np.uint64(176) * uT + p] = M22 + M20 * e02 + M21 * e12 + M22 * e22 + e22
                    X[np.uint64(177) * uT + p] = d0 + gof * x3
                    X[np.uint64(178) * uT + p] = d1 + gof * x4
                    X[np.uint64(179) * uT + p] = d2 + gof * x5
                    done = (step <= tol) | ((it >= 1) & (step <= 1e-7 * lc)
                                           & (step * step <= 0.1 * tol * pv))
                    X[np.uint64(182) * uT + p] += 1.0 if run else 0.0
                    nst = (2.0 if bad else (1.0 if done else 0.0)) if run else st
                    X[np.uint64(181) * uT + p] = nst
                    X[np.uint64(180) * uT + p] = step if run else pv
                    running += 1 if nst == 0.0 else 0
                if running == 0:
                    break
            # -- the errors: tool point d + (E - I) Q0 t, rotation vector and angle
            # (chord angle by its series below chord / sqrt 8 = 2**-7, libm above)
            for p in range(uT):
                e00 = X[np.uint64(168) * uT + p]
                e01 = X[np.uint64(169) * uT + p]
                e02 = X[np.uint64(170) * uT + p]
                e10 = X[np.uint64(171) * uT + p]
                e11 = X[np.uint64(172) * uT + p]
                e12 = X[np.uint64(173) * uT + p]
                e20 = X[np.uint64(174) * uT + p]
                e21 = X[np.uint64(175) * uT + p]
                e22 = X[np.uint64(176) * uT + p]
                qt0 = X[base + np.uint64(9) * uT + p]
                qt1 = X[base + np.uint64(10) * uT + p]
                qt2 = X[base + np.uint64(11) * uT + p]
                ex = X[np.uint64(177) * uT + p] + e00 * qt0 + e01 * qt1 + e02 * qt2
                ey = X[np.uint64(178) * uT + p] + e10 * qt0 + e11 * qt1 + e12 * qt2
                ez = X[np.uint64(179) * uT + p] + e20 * qt0 + e21 * qt1 + e22 * qt2
                c2 = (e00 * e00 + e01 * e01 + e02 * e02 + e10 * e10 + e11 * e11
                      + e12 * e12 + e20 * e20 + e21 * e21 + e22 * e22)
                h = math.sqrt(c2 * 0.125)
                h2 = h * h
                ang = 2.0 * (h + h * h2 * (1.0 / 6.0 + h2 * (3.0 / 40.0 + h2 * (
                    5.0 / 112.0 + h2 * (35.0 / 1152.0)))))
                g2 = ang * ang
                fh = 0.5 * (1.0 + g2 * (1.0 / 6.0 + g2 * (7.0 / 360.0 + g2 * (
                    31.0 / 15120.0 + g2 * (127.0 / 604800.0)))))
                X[np.uint64(183) * uT + p] = ex
                X[np.uint64(184) * uT + p] = ey
                X[np.uint64(185) * uT + p] = ez
                X[np.uint64(186) * uT + p] = math.sqrt(ex * ex + ey * ey + ez * ez)
                X[np.uint64(187) * uT + p] = fh * (e21 - e12)
                X[np.uint64(188) * uT + p] = fh * (e02 - e20)
                X[np.uint64(189) * uT + p] = fh * (e10 - e01)
                X[np.uint64(190) * uT + p] = ang
                X[np.uint64(191) * uT + p] = h
            for j in range(min(DT, P - t * DT)):
                p = t * DT + j
                iters[s, p] = int(X[182 * DT + j])
                ok = X[181 * DT + j] == 1.0 and not _far(
                    X[177 * DT + j], X[178 * DT + j], X[179 * DT + j], X[168 * DT + j],
                    X[169 * DT + j], X[170 * DT + j], X[171 * DT + j], X[172 * DT + j],
                    X[173 * DT + j], X[174 * DT + j], X[175 * DT + j], X[176 * DT + j], lc)
                conv[s, p] = ok
                retry[s, p] = not ok
                if not ok:
                    for c in range(8):
                        out[s, p, c] = np.nan
                elif X[191 * DT + j] < _H_SERIES:
                    for c in range(8):
                        out[s, p, c] = X[(183 + c) * DT + j]
                else:                     # a large rotation: libm
                    for c in range(4):
                        out[s, p, c] = X[(183 + c) * DT + j]
                    e = X[168 * DT + j:177 * DT + j:DT]
                    c2 = 0.0
                    for c in range(9):
                        c2 += e[c] * e[c]
                    ang, fac = chord_angle(c2)
                    out[s, p, 4] = fac * (e[7] - e[5])
                    out[s, p, 5] = fac * (e[2] - e[6])
                    out[s, p, 6] = fac * (e[3] - e[1])
                    out[s, p, 7] = ang
