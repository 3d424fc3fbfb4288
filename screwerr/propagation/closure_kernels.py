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

from screwerr.propagation.serial_kernels import chord_angle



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
