r"""SE(3) / so(3) maths for screw-theory tolerance analysis: batched and exact at tiny angles.

Conventions
-----------
Twists and screws
    A twist (screw) is a 6-vector ``xi = (w, v)`` with the **angular part first**:
    ``xi[..., :3] = w`` (rad), ``xi[..., 3:] = v`` (length, mm in this library).
    The unit screw of a revolute axis with unit direction ``s`` through the point ``p``
    is ``(s, p x s)`` (with pitch ``h``: ``(s, p x s + h s)``); a prismatic one is
    ``(0, s)``.  This is also the order of :class:`scipy.spatial.transform.RigidTransform`
    exponential coordinates.
Twist matrix
    ``hat6(xi) = [[ [w]x, v ], [ 0, 0 ]]`` (4x4), with ``[w]x`` the skew matrix of ``w``
    (``[w]x u = w x u``).
Homogeneous transforms
    ``T = [[R, t], [0, 1]]`` (4x4), acting on points as ``x' = R x + t``.
    ``exp_se3(xi) = expm(hat6(xi)) = [[exp_so3(w), J_l(w) v], [0, 1]]``, with
    ``J_l`` the left Jacobian of SO(3).
Adjoint
    ``Ad(T) = [[R, 0], [[t]x R, R]]`` (6x6) acts on ``(w, v)`` twists, so that
    ``T exp(hat6(xi)) T^-1 = exp(hat6(Ad(T) xi))`` and ``Ad(T1 T2) = Ad(T1) Ad(T2)``.
Roll-pitch-yaw
    ``rpy_matrix((r, p, y)) = Rz(y) Ry(p) Rx(r)``: rotations about the fixed axes
    x, then y, then z; identical to ``Rotation.from_euler("xyz", (r, p, y))`` (extrinsic).
Batching
    Every function broadcasts over **leading** axes: the trailing axes are the
    object's own, ``(..., 3)``, ``(..., 3, 3)``, ``(..., 6)``, ``(..., 4, 4)``,
    ``(..., 6, 6)``; the leading ones (any number, including none) are batch axes.
    There are no Python loops over batch elements.  Inputs are converted to float64.
    A wrong trailing shape raises :class:`ValueError` naming the expected and the
    received shape.

Exactness
---------
Tolerance analysis works with rotations of 1e-12 ... 1e-3 rad, where the textbook
closed forms lose digits to cancellation (``1 - cos``, ``theta - sin``,
``arccos((tr R - 1) / 2)``).  Here

* the coefficient functions ``sin t / t``, ``(1 - cos t) / t^2``, ``(t - sin t) / t^3``,
  ``(1 - (t/2) cot(t/2)) / t^2`` and ``t / sin t`` are evaluated by their Taylor series
  (Horner in ``t^2``, with as many terms as make the truncation error < 1e-18 relative
  at the switch angle) below a switch angle, and by a cancellation-free closed form
  above it (half-angle forms where these exist). There is no "near zero -> identity"
  cut-off anywhere;
* :func:`log_so3` takes the angle from ``atan2(|vee(R - R^T)| / 2, (tr R - 1) / 2)``
  (never ``arccos``), the axis from the skew part for ``theta <= pi/2`` and from the
  symmetric part ``(R + R^T) / 2 = cos(t) I + (1 - cos t) n n^T`` above, which stays
  accurate up to and at ``pi``;
* :func:`rotation_angle` uses the chord ``2 arcsin(|R1 - R0|_F / sqrt(8))`` and
  :func:`rotation_error_vector` works from the difference ``R1 - R0``, so both are
  exact (relative to double precision) for micro-radian errors.
"""

from __future__ import annotations

from fractions import Fraction
from functools import reduce
from math import factorial

import numpy as np

__all__ = [
    "skew",
    "unskew",
    "hat6",
    "unhat6",
    "exp_so3",
    "log_so3",
    "exp_se3",
    "log_se3",
    "left_jacobian_so3",
    "inv_left_jacobian_so3",
    "adjoint",
    "inverse",
    "compose",
    "transform",
    "rot_x",
    "rot_y",
    "rot_z",
    "trans",
    "trans_x",
    "trans_y",
    "trans_z",
    "rpy_matrix",
    "xyz_rpy_transform",
    "rotation_angle",
    "rotation_error_vector",
    "screw_from_axis",
    "prismatic_screw",
]


# ---------------------------------------------------------------------------------------
# input checking
# ---------------------------------------------------------------------------------------

def _shape_str(trailing: tuple[int, ...]) -> str:
    return "(..., " + ", ".join(str(n) for n in trailing) + ")"


def _check(x, name: str, trailing: tuple[int, ...]) -> np.ndarray:
    """``x`` as a float64 array whose trailing axes are ``trailing``, else ValueError."""
    a = np.asarray(x, dtype=np.float64)
    k = len(trailing)
    if a.ndim < k or a.shape[a.ndim - k:] != trailing:
        raise ValueError(
            f"Expected `{name}` to have shape {_shape_str(trailing)}, got {a.shape}."
        )
    return a


def _scalar_batch(x, name: str) -> np.ndarray:
    """A batch of scalars ``(...,)`` as float64 (any shape is valid; ``name`` for symmetry)."""
    return np.asarray(x, dtype=np.float64)


# ---------------------------------------------------------------------------------------
# coefficient functions: series below a switch angle, closed form above
# ---------------------------------------------------------------------------------------

def _bernoulli(n: int) -> list[Fraction]:
    """Bernoulli numbers B_0 .. B_n (Akiyama-Tanigawa; B_1 = +1/2, unused here)."""
    a = [Fraction(0)] * (n + 1)
    out = []
    for m in range(n + 1):
        a[m] = Fraction(1, m + 1)
        for j in range(m, 0, -1):
            a[j - 1] = j * (a[j - 1] - a[j])
        out.append(a[0])
    return out


_N = 30  # length of the exact coefficient tables (more than any switch needs)
_BERN = _bernoulli(2 * _N)


def _truncate(coeffs: list[Fraction], switch: float, rtol: float = 1e-18) -> tuple[float, ...]:
    """The leading terms ``c_k t^(2k)`` of a series, up to the first one whose successor is
    below ``rtol * |c_0|`` at ``t = switch`` (the series used here alternate, or decrease
    geometrically well inside their radius of convergence, so that bounds the rest)."""
    x2 = Fraction(switch) ** 2
    for k in range(1, len(coeffs) - 1):
        if abs(coeffs[k + 1]) * x2 ** (k + 1) < Fraction(rtol) * abs(coeffs[0]):
            return tuple(float(c) for c in coeffs[: k + 1])
    raise RuntimeError("series table too short for the switch angle")  # pragma: no cover


# sin t / t = sum (-1)^k t^2k / (2k+1)!
_SW_A = 1e-2
_C_A = _truncate([Fraction((-1) ** k, factorial(2 * k + 1)) for k in range(_N)], _SW_A)
# (1 - cos t) / t^2 = sum (-1)^k t^2k / (2k+2)!
_SW_B = 1e-2
_C_B = _truncate([Fraction((-1) ** k, factorial(2 * k + 2)) for k in range(_N)], _SW_B)
# (t - sin t) / t^3 = sum (-1)^k t^2k / (2k+3)!   (closed form cancels: switch high)
_SW_C = 2.0
_C_C = _truncate([Fraction((-1) ** k, factorial(2 * k + 3)) for k in range(_N)], _SW_C)
# (1 - (t/2) cot(t/2)) / t^2 = sum |B_2k+2| t^2k / (2k+2)!   (radius 2 pi)
_SW_D = 2.0
_C_D = _truncate([abs(_BERN[2 * k + 2]) / factorial(2 * k + 2) for k in range(_N - 2)], _SW_D)
# t / sin t = sum (-1)^(k+1) (2^2k - 2) B_2k t^2k / (2k)!   (radius pi)
_SW_E = 1e-2
_C_E = _truncate(
    [(-1) ** (k + 1) * (2 ** (2 * k) - 2) * _BERN[2 * k] / factorial(2 * k) for k in range(_N)],
    _SW_E,
)


def _horner(coeffs: tuple[float, ...], t2: np.ndarray) -> np.ndarray:
    out = np.full_like(t2, coeffs[-1])
    for c in coeffs[-2::-1]:
        out = out * t2 + c
    return out


def _coef(theta: np.ndarray, coeffs, switch: float, closed) -> np.ndarray:
    """Series for ``theta < switch``, ``closed(theta)`` elsewhere (never evaluated at 0)."""
    small = theta < switch
    if small.all():
        return _horner(coeffs, theta * theta)
    if not small.any():
        return closed(theta)
    safe = np.where(small, switch, theta)
    return np.where(small, _horner(coeffs, theta * theta), closed(safe))


def _sinc(theta):
    """``sin(t) / t``."""
    return _coef(theta, _C_A, _SW_A, lambda t: np.sin(t) / t)


def _cosc(theta):
    """``(1 - cos t) / t^2 = 2 sin^2(t/2) / t^2`` (half-angle form: no cancellation)."""
    def closed(t):
        h = np.sin(0.5 * t) / t
        return 2.0 * h * h
    return _coef(theta, _C_B, _SW_B, closed)


def _sinc3(theta):
    """``(t - sin t) / t^3``."""
    return _coef(theta, _C_C, _SW_C, lambda t: (t - np.sin(t)) / (t * t * t))


def _ljinv_coef(theta):
    """``(1 - (t/2) cot(t/2)) / t^2 = 1/t^2 - (1 + cos t) / (2 t sin t)``; finite at pi."""
    def closed(t):
        h = 0.5 * t
        return (1.0 - h * np.cos(h) / np.sin(h)) / (t * t)
    return _coef(theta, _C_D, _SW_D, closed)


def _theta_over_sin_series(theta):
    """Series of ``t / sin t`` (only its small-angle branch is used, by :func:`log_so3`)."""
    return _horner(_C_E, theta * theta)


# ---------------------------------------------------------------------------------------
# hat / vee
# ---------------------------------------------------------------------------------------

def _skew_of(w: np.ndarray) -> np.ndarray:
    x, y, z = w[..., 0], w[..., 1], w[..., 2]
    out = np.zeros(w.shape[:-1] + (3, 3))
    out[..., 0, 1] = -z
    out[..., 0, 2] = y
    out[..., 1, 0] = z
    out[..., 1, 2] = -x
    out[..., 2, 0] = -y
    out[..., 2, 1] = x
    return out


def skew(w) -> np.ndarray:
    r"""Skew-symmetric (cross-product) matrix.

    Parameters
    ----------
    w : array_like, shape (..., 3)

    Returns
    -------
    W : ndarray, shape (..., 3, 3)
        ``[w]x = [[0, -w3, w2], [w3, 0, -w1], [-w2, w1, 0]]``, so ``W @ u = w x u``.
    """
    return _skew_of(_check(w, "w", (3,)))


def unskew(W) -> np.ndarray:
    r"""Vector of the skew-symmetric part of a 3x3 matrix (the "vee" map).

    Parameters
    ----------
    W : array_like, shape (..., 3, 3)

    Returns
    -------
    w : ndarray, shape (..., 3)
        ``vee((W - W^T) / 2)``; for a skew matrix, ``unskew(skew(w)) == w`` exactly.
    """
    W = _check(W, "W", (3, 3))
    out = np.empty(W.shape[:-2] + (3,))
    out[..., 0] = 0.5 * (W[..., 2, 1] - W[..., 1, 2])
    out[..., 1] = 0.5 * (W[..., 0, 2] - W[..., 2, 0])
    out[..., 2] = 0.5 * (W[..., 1, 0] - W[..., 0, 1])
    return out


def hat6(xi) -> np.ndarray:
    r"""Twist matrix of a twist ``(w, v)``.

    Parameters
    ----------
    xi : array_like, shape (..., 6)
        Twist, angular part first.

    Returns
    -------
    X : ndarray, shape (..., 4, 4)
        ``[[ [w]x, v ], [0, 0]]``; ``expm(X) = exp_se3(xi)``.
    """
    xi = _check(xi, "xi", (6,))
    out = np.zeros(xi.shape[:-1] + (4, 4))
    out[..., :3, :3] = _skew_of(xi[..., :3])
    out[..., :3, 3] = xi[..., 3:]
    return out


def unhat6(X) -> np.ndarray:
    r"""Twist ``(w, v)`` of a twist matrix (inverse of :func:`hat6`).

    Parameters
    ----------
    X : array_like, shape (..., 4, 4)

    Returns
    -------
    xi : ndarray, shape (..., 6)
        ``(vee of the skew part of X[:3, :3], X[:3, 3])``; the last row is ignored.
    """
    X = _check(X, "X", (4, 4))
    out = np.empty(X.shape[:-2] + (6,))
    out[..., :3] = unskew(X[..., :3, :3])
    out[..., 3:] = X[..., :3, 3]
    return out


# ---------------------------------------------------------------------------------------
# SO(3)
# ---------------------------------------------------------------------------------------

def _norm3(w: np.ndarray) -> np.ndarray:
    return np.sqrt(w[..., 0] ** 2 + w[..., 1] ** 2 + w[..., 2] ** 2)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a, b = np.broadcast_arrays(a, b)
    out = np.empty(a.shape)
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def _dot3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def _half_angle(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(cos(t/2), sin(t/2) / t)``: the unit quaternion of ``w`` is ``(c, s w)``."""
    h = 0.5 * theta
    return np.cos(h), 0.5 * _sinc(h)


def _exp_so3(w: np.ndarray, q0=None, sh=None) -> np.ndarray:
    # Rodrigues in half-angle (quaternion) form, u = sin(t/2) n:
    #   R = (c^2 - |u|^2) I + 2 u u^T + 2 c [u]x,  c = cos(t/2)
    # = I + (sin t / t) [w]x + ((1 - cos t) / t^2) [w]x^2 without 1 - cos cancellation
    # and with the best orthonormality at large angles.
    if q0 is None:
        q0, sh = _half_angle(_norm3(w))
    x, y, z = w[..., 0] * sh, w[..., 1] * sh, w[..., 2] * sh
    cc, xx, yy, zz = q0 * q0, x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    cx, cy, cz = q0 * x, q0 * y, q0 * z
    R = np.empty(w.shape[:-1] + (3, 3))
    R[..., 0, 0] = cc + xx - yy - zz
    R[..., 1, 1] = cc - xx + yy - zz
    R[..., 2, 2] = cc - xx - yy + zz
    R[..., 0, 1] = 2.0 * (xy - cz)
    R[..., 1, 0] = 2.0 * (xy + cz)
    R[..., 0, 2] = 2.0 * (xz + cy)
    R[..., 2, 0] = 2.0 * (xz - cy)
    R[..., 1, 2] = 2.0 * (yz - cx)
    R[..., 2, 1] = 2.0 * (yz + cx)
    return R


def exp_so3(w) -> np.ndarray:
    r"""Rotation matrix of a rotation vector (Rodrigues' formula).

    Parameters
    ----------
    w : array_like, shape (..., 3)
        Rotation vector ``theta n`` (rad), ``|n| = 1``.

    Returns
    -------
    R : ndarray, shape (..., 3, 3)
        ``exp([w]x) = I + (sin t / t) [w]x + ((1 - cos t) / t^2) [w]x^2``, ``t = |w|``,
        evaluated in the equivalent half-angle (unit quaternion) form
        ``(c^2 - |u|^2) I + 2 u u^T + 2 c [u]x``, ``c = cos(t/2)``,
        ``u = (sin(t/2)/t) w`` (series of ``sin(x)/x`` below 1e-2): exact to double
        precision at any angle, no "small angle -> identity" cut-off.
    """
    return _exp_so3(_check(w, "w", (3,)))


def _log_so3(R: np.ndarray) -> np.ndarray:
    # skew part: vee(R - R^T) / 2 = sin(t) n
    sk = np.empty(R.shape[:-2] + (3,))
    sk[..., 0] = 0.5 * (R[..., 2, 1] - R[..., 1, 2])
    sk[..., 1] = 0.5 * (R[..., 0, 2] - R[..., 2, 0])
    sk[..., 2] = 0.5 * (R[..., 1, 0] - R[..., 0, 1])
    s = _norm3(sk)
    c = 0.5 * (R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2] - 1.0)
    theta = np.arctan2(s, c)

    # theta <= pi/2 (c >= 0): w = sk * t / sin t
    near_pi = c < 0.0
    small = theta < _SW_E
    s_safe = np.where(small | (s == 0.0), 1.0, s)
    ratio = np.where(small, _theta_over_sin_series(theta), theta / s_safe)
    w = sk * ratio[..., None]
    if not near_pi.any():
        return w

    # theta > pi/2: (R + R^T)/2 - c I = (1 - c) n n^T; take its column of largest diagonal
    Rp = R[near_pi]
    cp = c[near_pi]
    d = np.stack([Rp[:, 0, 0], Rp[:, 1, 1], Rp[:, 2, 2]], axis=-1)
    i = np.argmax(d, axis=-1)
    col = 0.5 * (np.take_along_axis(Rp, i[:, None, None], axis=2)[..., 0]
                 + np.take_along_axis(Rp, i[:, None, None], axis=1)[:, 0, :])
    col[np.arange(col.shape[0]), i] -= cp
    n = col / _norm3(col)[:, None]
    # sign: sin(t) n = sk with sin t >= 0 (at t = pi exactly both signs are right)
    sgn = np.where(_dot3(n, sk[near_pi]) < 0.0, -1.0, 1.0)
    w[near_pi] = n * (sgn * theta[near_pi])[:, None]
    return w


def log_so3(R) -> np.ndarray:
    r"""Rotation vector of a rotation matrix (inverse of :func:`exp_so3`).

    Parameters
    ----------
    R : array_like, shape (..., 3, 3)
        Rotation matrices (orthonormal to rounding).

    Returns
    -------
    w : ndarray, shape (..., 3)
        ``theta n`` with ``theta in [0, pi]``.  ``theta = atan2(|a|, (tr R - 1) / 2)``
        with ``a = vee(R - R^T) / 2 = sin(theta) n``; for ``theta <= pi/2``
        ``w = a theta / sin(theta)`` (series of ``t / sin t`` below 1e-2 rad); above,
        ``n`` is the normalised column of largest diagonal of
        ``(R + R^T)/2 - cos(theta) I = (1 - cos theta) n n^T``, signed like ``a``.
        Accurate to double precision from 1e-12 rad (and below) up to ``pi``.
    """
    return _log_so3(_check(R, "R", (3, 3)))


def left_jacobian_so3(w) -> np.ndarray:
    r"""Left Jacobian of SO(3).

    Parameters
    ----------
    w : array_like, shape (..., 3)
        Rotation vector, ``t = |w|``.

    Returns
    -------
    J : ndarray, shape (..., 3, 3)
        ``J_l(w) = I + ((1 - cos t)/t^2) [w]x + ((t - sin t)/t^3) [w]x^2
        = (sin t / t) I + ((1 - cos t)/t^2) [w]x + ((t - sin t)/t^3) w w^T``.
        ``exp_se3((w, v))`` has translation ``J_l(w) v``.
    """
    w = _check(w, "w", (3,))
    theta = _norm3(w)
    A, B, C = _sinc(theta), _cosc(theta), _sinc3(theta)
    J = C[..., None, None] * (w[..., :, None] * w[..., None, :]) + B[..., None, None] * _skew_of(w)
    for k in range(3):
        J[..., k, k] += A
    return J


def inv_left_jacobian_so3(w) -> np.ndarray:
    r"""Inverse of the left Jacobian of SO(3).

    Parameters
    ----------
    w : array_like, shape (..., 3)
        Rotation vector, ``t = |w| < 2 pi``.

    Returns
    -------
    Jinv : ndarray, shape (..., 3, 3)
        ``J_l(w)^-1 = I - [w]x / 2 + D [w]x^2``,
        ``D = (1 - (t/2) cot(t/2)) / t^2 = 1/t^2 - (1 + cos t) / (2 t sin t)``
        (series ``1/12 + t^2/720 + ...`` below 2 rad). ``log_se3`` uses it.
    """
    w = _check(w, "w", (3,))
    theta = _norm3(w)
    D = _ljinv_coef(theta)
    J = D[..., None, None] * (w[..., :, None] * w[..., None, :]) - 0.5 * _skew_of(w)
    diag = 1.0 - D * theta * theta
    for k in range(3):
        J[..., k, k] += diag
    return J


# ---------------------------------------------------------------------------------------
# SE(3)
# ---------------------------------------------------------------------------------------

def exp_se3(xi) -> np.ndarray:
    r"""Homogeneous transform of a twist (matrix exponential of :func:`hat6`).

    Parameters
    ----------
    xi : array_like, shape (..., 6)
        Twist ``(w, v)``, angular part first.

    Returns
    -------
    T : ndarray, shape (..., 4, 4)
        ``[[exp_so3(w), J_l(w) v], [0, 1]]`` with
        ``J_l(w) v = (sin t/t) v + ((1-cos t)/t^2) w x v + ((t-sin t)/t^3) (w.v) w``.
    """
    xi = _check(xi, "xi", (6,))
    w, v = xi[..., :3], xi[..., 3:]
    theta = _norm3(w)
    q0, sh = _half_angle(theta)
    A, B, C = 2.0 * q0 * sh, 2.0 * sh * sh, _sinc3(theta)   # sin t/t, (1-cos t)/t^2
    T = np.zeros(xi.shape[:-1] + (4, 4))
    T[..., :3, :3] = _exp_so3(w, q0, sh)
    T[..., :3, 3] = (A[..., None] * v + B[..., None] * _cross(w, v)
                     + (C * _dot3(w, v))[..., None] * w)
    T[..., 3, 3] = 1.0
    return T


def log_se3(T) -> np.ndarray:
    r"""Twist of a homogeneous transform (inverse of :func:`exp_se3`).

    Parameters
    ----------
    T : array_like, shape (..., 4, 4)
        Rigid transforms (last row ignored).

    Returns
    -------
    xi : ndarray, shape (..., 6)
        ``(w, v)`` with ``w = log_so3(R)`` (``|w| <= pi``) and ``v = J_l(w)^-1 t
        = (1 - D t^2) t - (w x t) / 2 + D (w.t) w`` (see :func:`inv_left_jacobian_so3`).
    """
    T = _check(T, "T", (4, 4))
    w = _log_so3(T[..., :3, :3])
    t = T[..., :3, 3]
    theta = _norm3(w)
    D = _ljinv_coef(theta)
    out = np.empty(T.shape[:-2] + (6,))
    out[..., :3] = w
    out[..., 3:] = ((1.0 - D * theta * theta)[..., None] * t - 0.5 * _cross(w, t)
                    + (D * _dot3(w, t))[..., None] * w)
    return out


def adjoint(T) -> np.ndarray:
    r"""Adjoint matrix of a transform, acting on ``(w, v)`` twists.

    Parameters
    ----------
    T : array_like, shape (..., 4, 4)

    Returns
    -------
    Ad : ndarray, shape (..., 6, 6)
        ``[[R, 0], [[t]x R, R]]``: ``Ad(T) xi`` is the twist ``xi`` expressed in the frame
        that ``T`` maps from, i.e. ``T exp(xi^) T^-1 = exp((Ad(T) xi)^)``.
    """
    T = _check(T, "T", (4, 4))
    R = T[..., :3, :3]
    out = np.zeros(T.shape[:-2] + (6, 6))
    out[..., :3, :3] = R
    out[..., 3:, 3:] = R
    # [t]x R, row by row: rows of [t]x are (0, -z, y), (z, 0, -x), (-y, x, 0)
    x, y, z = (T[..., k, 3, None] for k in range(3))
    out[..., 3, :3] = y * R[..., 2, :] - z * R[..., 1, :]
    out[..., 4, :3] = z * R[..., 0, :] - x * R[..., 2, :]
    out[..., 5, :3] = x * R[..., 1, :] - y * R[..., 0, :]
    return out


def inverse(T) -> np.ndarray:
    r"""Inverse of a rigid transform, exact (no general matrix inversion).

    Parameters
    ----------
    T : array_like, shape (..., 4, 4)

    Returns
    -------
    Tinv : ndarray, shape (..., 4, 4)
        ``[[R^T, -R^T t], [0, 1]]``.
    """
    T = _check(T, "T", (4, 4))
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    out = np.zeros(T.shape)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def compose(*Ts) -> np.ndarray:
    r"""Product ``T1 @ T2 @ ... @ Tn`` of homogeneous transforms, with broadcasting.

    Parameters
    ----------
    *Ts : array_like, each of shape (..., 4, 4)
        Batch shapes broadcast against each other.

    Returns
    -------
    T : ndarray, shape (..., 4, 4)
        The product (left to right); the 4x4 identity when called without arguments.
    """
    if not Ts:
        return np.eye(4)
    arrs = [_check(T, f"Ts[{k}]", (4, 4)) for k, T in enumerate(Ts)]
    return reduce(np.matmul, arrs)


def transform(R=None, t=None) -> np.ndarray:
    r"""Homogeneous transform from a rotation and a translation.

    Parameters
    ----------
    R : array_like, shape (..., 3, 3), optional
        Rotation (identity if omitted).
    t : array_like, shape (..., 3), optional
        Translation (zero if omitted).

    Returns
    -------
    T : ndarray, shape (..., 4, 4)
        ``[[R, t], [0, 1]]``; the batch shapes of ``R`` and ``t`` broadcast.
    """
    Ra = None if R is None else _check(R, "R", (3, 3))
    ta = None if t is None else _check(t, "t", (3,))
    batch = np.broadcast_shapes(() if Ra is None else Ra.shape[:-2],
                                () if ta is None else ta.shape[:-1])
    out = np.zeros(batch + (4, 4))
    if Ra is None:
        for k in range(3):
            out[..., k, k] = 1.0
    else:
        out[..., :3, :3] = Ra
    if ta is not None:
        out[..., :3, 3] = ta
    out[..., 3, 3] = 1.0
    return out


def _rot_axis(a, name: str, i: int, j: int) -> np.ndarray:
    a = _scalar_batch(a, name)
    c, s = np.cos(a), np.sin(a)
    out = np.zeros(a.shape + (4, 4))
    out[..., i, i] = c
    out[..., j, j] = c
    out[..., i, j] = -s
    out[..., j, i] = s
    k = 3 - i - j
    out[..., k, k] = 1.0
    out[..., 3, 3] = 1.0
    return out


def rot_x(a) -> np.ndarray:
    r"""Homogeneous rotation about x.

    Parameters
    ----------
    a : array_like, shape (...)
        Angles (rad).

    Returns
    -------
    T : ndarray, shape (..., 4, 4)
        ``R = [[1, 0, 0], [0, c, -s], [0, s, c]]``, ``t = 0``.
    """
    return _rot_axis(a, "a", 1, 2)


def rot_y(a) -> np.ndarray:
    r"""Homogeneous rotation about y.

    Parameters
    ----------
    a : array_like, shape (...)
        Angles (rad).

    Returns
    -------
    T : ndarray, shape (..., 4, 4)
        ``R = [[c, 0, s], [0, 1, 0], [-s, 0, c]]``, ``t = 0``.
    """
    return _rot_axis(a, "a", 2, 0)


def rot_z(a) -> np.ndarray:
    r"""Homogeneous rotation about z.

    Parameters
    ----------
    a : array_like, shape (...)
        Angles (rad).

    Returns
    -------
    T : ndarray, shape (..., 4, 4)
        ``R = [[c, -s, 0], [s, c, 0], [0, 0, 1]]``, ``t = 0``.
    """
    return _rot_axis(a, "a", 0, 1)


def trans(x, y=None, z=None) -> np.ndarray:
    r"""Homogeneous translation, ``trans(v)`` or ``trans(x, y, z)``.

    Parameters
    ----------
    x : array_like, shape (..., 3) when alone, else shape (...)
        The translation vector, or its x component.
    y, z : array_like, shape (...), optional
        The y and z components (both or neither); the three broadcast.

    Returns
    -------
    T : ndarray, shape (..., 4, 4)
        ``[[I, t], [0, 1]]``.
    """
    if y is None and z is None:
        v = _check(x, "v", (3,))
    elif y is None or z is None:
        raise ValueError("trans() takes a (..., 3) vector or the three components x, y, z.")
    else:
        xs, ys, zs = np.broadcast_arrays(_scalar_batch(x, "x"), _scalar_batch(y, "y"),
                                         _scalar_batch(z, "z"))
        v = np.stack([xs, ys, zs], axis=-1)
    return transform(None, v)


def _trans_axis(d, k: int) -> np.ndarray:
    d = _scalar_batch(d, "d")
    out = np.zeros(d.shape + (4, 4))
    for i in range(4):
        out[..., i, i] = 1.0
    out[..., k, 3] = d
    return out


def trans_x(d) -> np.ndarray:
    r"""Homogeneous translation along x by ``d`` (shape (...)) -> (..., 4, 4)."""
    return _trans_axis(d, 0)


def trans_y(d) -> np.ndarray:
    r"""Homogeneous translation along y by ``d`` (shape (...)) -> (..., 4, 4)."""
    return _trans_axis(d, 1)


def trans_z(d) -> np.ndarray:
    r"""Homogeneous translation along z by ``d`` (shape (...)) -> (..., 4, 4)."""
    return _trans_axis(d, 2)


def rpy_matrix(rpy) -> np.ndarray:
    r"""Rotation matrix of roll, pitch, yaw angles (fixed axes x, y, z).

    Parameters
    ----------
    rpy : array_like, shape (..., 3)
        ``(roll, pitch, yaw)`` in rad.

    Returns
    -------
    R : ndarray, shape (..., 3, 3)
        ``Rz(yaw) Ry(pitch) Rx(roll)``; the same as scipy's
        ``Rotation.from_euler("xyz", rpy).as_matrix()`` (extrinsic, lower-case axes)
        and as URDF ``rpy``.
    """
    rpy = _check(rpy, "rpy", (3,))
    cr, cp, cy = np.cos(rpy[..., 0]), np.cos(rpy[..., 1]), np.cos(rpy[..., 2])
    sr, sp, sy = np.sin(rpy[..., 0]), np.sin(rpy[..., 1]), np.sin(rpy[..., 2])
    R = np.empty(rpy.shape[:-1] + (3, 3))
    R[..., 0, 0] = cy * cp
    R[..., 0, 1] = cy * sp * sr - sy * cr
    R[..., 0, 2] = cy * sp * cr + sy * sr
    R[..., 1, 0] = sy * cp
    R[..., 1, 1] = sy * sp * sr + cy * cr
    R[..., 1, 2] = sy * sp * cr - cy * sr
    R[..., 2, 0] = -sp
    R[..., 2, 1] = cp * sr
    R[..., 2, 2] = cp * cr
    return R


def xyz_rpy_transform(xyz, rpy) -> np.ndarray:
    r"""Homogeneous transform from a translation and roll-pitch-yaw angles (URDF origin).

    Parameters
    ----------
    xyz : array_like, shape (..., 3)
        Translation.
    rpy : array_like, shape (..., 3)
        Roll, pitch, yaw (rad), see :func:`rpy_matrix`.

    Returns
    -------
    T : ndarray, shape (..., 4, 4)
        ``[[rpy_matrix(rpy), xyz], [0, 1]]``; batch shapes broadcast.
    """
    xyz = _check(xyz, "xyz", (3,))
    return transform(rpy_matrix(rpy), xyz)


def rotation_angle(R1, R0=None) -> np.ndarray:
    r"""Angle of the relative rotation ``R1 R0^T``, exact for micro-radian angles.

    Parameters
    ----------
    R1 : array_like, shape (..., 3, 3)
    R0 : array_like, shape (..., 3, 3), optional
        Reference (identity if omitted); batch shapes broadcast.

    Returns
    -------
    theta : ndarray, shape (...)
        ``2 arcsin(clip(|R1 - R0|_F / sqrt(8), 0, 1))`` (as ``|R1 - R0|_F^2 =
        |R1 R0^T - I|_F^2 = 8 sin^2(theta/2)``), in ``[0, pi]``.  Where the chord is long
        (``theta > 2.2`` rad), where ``arcsin`` is ill-conditioned, the angle is instead
        ``atan2(|vee(M - M^T)|/2, (tr M - 1)/2)`` of ``M = R1 R0^T``, accurate up to pi.
    """
    R1 = _check(R1, "R1", (3, 3))
    if R0 is None:
        diff = R1 - np.eye(3)
        R0 = np.broadcast_to(np.eye(3), R1.shape)
    else:
        R0 = _check(R0, "R0", (3, 3))
        diff = R1 - R0
    x = np.sqrt(np.einsum("...ij,...ij->...", diff, diff)) / np.sqrt(8.0)
    theta = 2.0 * np.arcsin(np.clip(x, 0.0, 1.0))
    big = x > 0.9  # theta > 2.24 rad: arcsin's condition number exceeds ~2.3
    if np.any(big):
        R1b = np.broadcast_to(R1, diff.shape)[big]
        R0b = np.broadcast_to(R0, diff.shape)[big]
        M = R1b @ np.swapaxes(R0b, -1, -2)
        s = 0.5 * np.sqrt((M[:, 2, 1] - M[:, 1, 2]) ** 2 + (M[:, 0, 2] - M[:, 2, 0]) ** 2
                          + (M[:, 1, 0] - M[:, 0, 1]) ** 2)
        c = 0.5 * (M[:, 0, 0] + M[:, 1, 1] + M[:, 2, 2] - 1.0)
        theta = np.array(theta, copy=True)
        theta[big] = np.arctan2(s, c)
    return theta


def rotation_error_vector(R1, R0=None) -> np.ndarray:
    r"""Base-frame rotation vector of the orientation error, ``log(R1 R0^T)``.

    Parameters
    ----------
    R1 : array_like, shape (..., 3, 3)
        Actual orientation.
    R0 : array_like, shape (..., 3, 3), optional
        Nominal orientation (identity if omitted); batch shapes broadcast.

    Returns
    -------
    w : ndarray, shape (..., 3)
        ``log_so3(R1 R0^T)``, i.e. ``R1 = exp_so3(w) R0``.  The product is formed as
        ``I + (R1 - R0) R0^T`` so that the off-diagonal entries, which carry the
        small-angle information, keep their relative precision (exact at micro-radians).
    """
    R1 = _check(R1, "R1", (3, 3))
    if R0 is None:
        return _log_so3(R1)
    R0 = _check(R0, "R0", (3, 3))
    M = (R1 - R0) @ np.swapaxes(R0, -1, -2)
    for k in range(3):
        M[..., k, k] += 1.0
    return _log_so3(M)


def _unit(v: np.ndarray, name: str) -> np.ndarray:
    n = _norm3(v)
    if np.any(~(n > 0.0)):
        raise ValueError(f"`{name}` must be a non-zero, finite vector.")
    return v / n[..., None]


def screw_from_axis(direction, point, pitch=0.0) -> np.ndarray:
    r"""Unit screw of an axis (revolute joint for pitch 0).

    Parameters
    ----------
    direction : array_like, shape (..., 3)
        Axis direction ``s`` (normalised here; must be non-zero).
    point : array_like, shape (..., 3)
        Any point ``p`` on the axis.
    pitch : array_like, shape (...), optional
        Pitch ``h`` (length per rad), default 0.

    Returns
    -------
    xi : ndarray, shape (..., 6)
        ``(s, p x s + h s)``; ``exp_se3(theta xi)`` turns by ``theta`` about the axis and
        advances ``h theta`` along it.  Batch shapes broadcast.
    """
    s = _unit(_check(direction, "direction", (3,)), "direction")
    p = _check(point, "point", (3,))
    h = _scalar_batch(pitch, "pitch")
    m = _cross(p, s) + h[..., None] * s
    s = np.broadcast_to(s, m.shape)
    return np.concatenate([s, m], axis=-1)


def prismatic_screw(direction) -> np.ndarray:
    r"""Unit screw of a prismatic joint.

    Parameters
    ----------
    direction : array_like, shape (..., 3)
        Sliding direction ``s`` (normalised here; must be non-zero).

    Returns
    -------
    xi : ndarray, shape (..., 6)
        ``(0, s)``; ``exp_se3(d xi)`` translates by ``d s``.
    """
    s = _unit(_check(direction, "direction", (3,)), "direction")
    return np.concatenate([np.zeros_like(s), s], axis=-1)
