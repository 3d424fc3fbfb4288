"""Sampling of error parameters in fixed-size blocks.

Samples are numbered 0..N-1 and cut into blocks of ``BLOCK`` samples.  Block ``b`` draws
its uniform variates from its own stream, derived from the seed and ``b`` alone, so a
seed fixes every number whatever the batch size or worker count:

- ``random``: ``PCG64(SeedSequence(seed, spawn_key=(b,)))``;
- ``lhs``: a Latin hypercube within each block (strata of 1/BLOCK per dimension, from the
  same per-block stream), so memory stays flat for any N;
- ``sobol``: one scrambled Sobol sequence over all N samples (``scipy.stats.qmc``), the
  block taking points ``b*BLOCK ... (b+1)*BLOCK - 1`` by fast-forward.

Parameters then follow by inverse CDF: ``x_j = F_j^-1(u_j)``.
"""

from __future__ import annotations

import math
import warnings

import numba as nb
import numpy as np
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic

from screwerr.sampling.distributions import Dist

BLOCK = 1024
_TINY = 2.0**-54


def n_blocks(n_samples: int, block: int = BLOCK) -> int:
    """How many fixed blocks cover ``n_samples``."""
    return -(-n_samples // block)


def block_ranges(n_samples: int, block: int = BLOCK) -> list[tuple[int, int]]:
    """``[(start, stop), ...]`` of the fixed blocks covering ``n_samples`` (for tests and
    small studies; runs enumerate blocks lazily)."""
    return [(s, min(s + block, n_samples)) for s in range(0, n_samples, block)]


def _block_rng(seed: int, block_index: int) -> np.random.Generator:
    """The independent stream of block ``block_index`` (random and lhs methods)."""
    return np.random.Generator(np.random.PCG64(
        np.random.SeedSequence(seed, spawn_key=(block_index,))))


def uniforms(seed: int, method: str, block_index: int, n: int, d: int,
             block: int = BLOCK) -> np.ndarray:
    """Uniform variates in (0, 1) for one block: (n, d)."""
    if d == 0:
        return np.empty((n, 0))
    if method == "sobol":
        from scipy.stats import qmc      # scipy.stats costs ~0.5 s to import: only here

        eng = qmc.Sobol(d, scramble=True, seed=np.random.default_rng(seed))
        if block_index:
            eng.fast_forward(block_index * block)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            u = eng.random(n)
    else:
        rng = _block_rng(seed, block_index)
        u = rng.random((n, d))
        if method == "lhs":
            perm = rng.permuted(np.tile(np.arange(n, dtype=np.float64), (d, 1)), axis=1).T
            u = (perm + u) / n
    return np.clip(u, _TINY, 1.0 - _TINY)


def draw(seed: int, method: str, block_index: int, n: int, table: "ParamTable",
         copula: "GaussianCopula", block: int = BLOCK) -> np.ndarray:
    """Parameters of one block, ``table.ppf(copula.apply(uniforms(...)))``: (n, d).

    For independent ``random`` sampling the uniforms are drawn and transformed in one
    compiled call (the same PCG64 stream, compiled: bit for bit the same numbers), so a
    worker thread takes the GIL once for its block's parameters.
    """
    d = len(table.kinds)
    if method != "random" or copula.groups or d == 0 or n == 0:
        return table.ppf(copula.apply(uniforms(seed, method, block_index, n, d, block=block)))
    out = np.empty((n, d))
    _random_ppf(_block_state(seed, block_index), n, d, table.kinds, table.prm, out)
    return out


UNIT_STREAMS = 2**40      # spawn keys of the per-unit streams (nested sampling)


def unit_uniforms(seed: int, method: str, unit_block: int, d: int) -> np.ndarray:
    """Uniform variates of ``BLOCK`` built robots (nested sampling): (BLOCK, d), from
    streams of their own (for Sobol: a second scrambled sequence)."""
    if method == "sobol":
        return uniforms(seed + 1, "sobol", unit_block, BLOCK, d)
    return uniforms(seed, method, UNIT_STREAMS + unit_block, BLOCK, d)


def sample_params(dists: list[Dist], u: np.ndarray) -> np.ndarray:
    """Inverse-CDF transform, columnwise: u (n, d) -> x (n, d) in library units."""
    x = np.empty_like(u)
    for j, dist in enumerate(dists):
        x[:, j] = dist.ppf(u[:, j])
    return x


# -- compiled inverse CDFs ------------------------------------------------------------
# One row per parameter: (kind, p0 .. p5); kinds and their parameters:
_FIXED, _NORMAL, _UNIFORM, _TRIANGULAR, _TRUNCNORMAL = range(5)


@nb.njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _ndtri_central(q):
    """Wichura's AS 241 (PPND16) for ``|q| <= 0.425``, ``q = p - 0.5``."""
    r = 0.180625 - q * q
    num = (((((((2.5090809287301226727e3 * r + 3.3430575583588128105e4) * r
                + 6.7265770927008700853e4) * r + 4.5921953931549871457e4) * r
              + 1.3731693765509461125e4) * r + 1.9715909503065514427e3) * r
            + 1.3314166789178437745e2) * r + 3.3871328727963666080e0)
    den = (((((((5.2264952788528545610e3 * r + 2.8729085735721942674e4) * r
                + 3.9307895800092710610e4) * r + 2.1213794301586595867e4) * r
              + 5.3941960214247511077e3) * r + 6.8718700749205790830e2) * r
            + 4.2313330701600911252e1) * r + 1.0)
    return q * num / den


@nb.njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _ndtri_tail(p, q):
    """Wichura's AS 241 (PPND16) for ``|q| > 0.425``."""
    r = p if q < 0.0 else 1.0 - p
    r = math.sqrt(-math.log(r))
    z = _tail_near(r) if r <= 5.0 else _tail_far(r)
    return -z if q < 0.0 else z


@nb.njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _tail_near(r):
    """AS 241's tail rational for ``r = sqrt(-log(min(p, 1 - p))) <= 5``."""
    r -= 1.6
    num = (((((((7.74545014278341407640e-4 * r + 2.27238449892691845833e-2) * r
                + 2.41780725177450611770e-1) * r + 1.27045825245236838258e0) * r
              + 3.64784832476320460504e0) * r + 5.76949722146069140550e0) * r
            + 4.63033784615654529590e0) * r + 1.42343711074968357734e0)
    den = (((((((1.05075007164441684324e-9 * r + 5.47593808499534494600e-4) * r
                + 1.51986665636164571966e-2) * r + 1.48103976427480074590e-1) * r
              + 6.89767334985100004550e-1) * r + 1.67638483018380384940e0) * r
            + 2.05319162663775882187e0) * r + 1.0)
    return num / den


@nb.njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _tail_far(r):
    """AS 241's tail rational for ``r > 5`` (``min(p, 1 - p) < exp(-25)``)."""
    r -= 5.0
    num = (((((((2.01033439929228813265e-7 * r + 2.71155556874348757815e-5) * r
                + 1.24266094738807843860e-3) * r + 2.65321895265761230930e-2) * r
              + 2.96560571828504891230e-1) * r + 1.78482653991729133580e0) * r
            + 5.46378491116411436990e0) * r + 6.65790464350110377720e0)
    den = (((((((2.04426310338993978564e-15 * r + 1.42151175831644588870e-7) * r
                + 1.84631831751005468180e-5) * r + 7.86869131145613259100e-4) * r
              + 1.48753612908506148525e-2) * r + 1.36929880922735805310e-1) * r
            + 5.99832206555887937690e-1) * r + 1.0)
    return num / den


@nb.njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _ndtri(p):
    """Standard normal quantile, Wichura's AS 241 (PPND16), about 1e-16 relative."""
    q = p - 0.5
    if abs(q) <= 0.425:
        return _ndtri_central(q)
    return _ndtri_tail(p, q)


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _ndtri_into(p, z, idx):
    """``z[i] = _ndtri(p[i])`` (see :func:`_ndtri_work`)."""
    n = p.shape[0]
    _ndtri_work(p, z, idx, np.empty(n), np.empty(n), n)


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _ndtri_work(p, z, idx, t, w, n):
    """``z[i] = _ndtri(p[i])``, bit for bit: the central branch for all in one vectorised
    pass (the tails computed with ``q = 0``), then the tails (about 15 %) gathered: their
    logarithms one by one (libm), the square roots and the ``r <= 5`` rational in
    vectorised passes, the rare ``r > 5`` one by one; the same operations on the same
    values as :func:`_ndtri_tail`. Values ``0 .. n-1`` of ``p``; ``idx`` (int64), ``t``
    and ``w``: work arrays of at least ``n``."""
    for i in range(n):
        q = p[i] - 0.5
        z[i] = _ndtri_central(q if abs(q) <= 0.425 else 0.0)
    m = 0
    for i in range(n):
        idx[m] = i
        m += abs(p[i] - 0.5) > 0.425
    for k in range(m):
        pk = p[idx[k]]
        t[k] = math.log(pk if pk - 0.5 < 0.0 else 1.0 - pk)
    for k in range(m):
        t[k] = math.sqrt(-t[k])
    for k in range(m):                 # r <= 5 for all (vectorised), the others below
        w[k] = _tail_near(t[k])
    for k in range(m):
        i = idx[k]
        r = t[k]
        v = w[k] if r <= 5.0 else _tail_far(r)
        z[i] = -v if p[i] - 0.5 < 0.0 else v


_TILE = 64       # rows of a tile of :func:`_ppf_table` (its columns: 64 x d, in L1)


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _ppf_table(u, kinds, prm, out):
    """out[:, j] = F_j^-1(u[:, j]) for every parameter j (see ParamTable).

    By tiles of ``_TILE`` rows: the tile transposed into ``buf`` (d, rows), so that each
    column's passes run over contiguous values (vectorised), the values computed in
    place, the tile transposed back; per value the same operations as column by column.
    """
    n, d = u.shape
    R = min(_TILE, n)
    buf = np.empty((d, R + 8))    # rows 72 doubles apart: no cache-set conflicts
    col = np.empty(R)
    z = np.empty(R)
    idx = np.empty(R, np.int64)
    t = np.empty(R)
    w = np.empty(R)
    for i0 in range(0, n, R):
        m = min(R, n - i0)
        for i in range(m):
            for j in range(d):
                buf[j, i] = u[i0 + i, j]
        for j in range(d):
            k = kinds[j]
            a = prm[j, 0]; b = prm[j, 1]; c = prm[j, 2]; e = prm[j, 3]
            lo = prm[j, 4]; hi = prm[j, 5]
            if k == _NORMAL:
                for i in range(m):
                    col[i] = buf[j, i]
                _ndtri_work(col, z, idx, t, w, m)
                for i in range(m):
                    buf[j, i] = a + b * z[i]
            elif k == _TRUNCNORMAL:
                for i in range(m):
                    col[i] = c + buf[j, i] * (e - c)
                _ndtri_work(col, z, idx, t, w, m)
                for i in range(m):
                    buf[j, i] = min(max(a + b * z[i], lo), hi)
            elif k == _FIXED:
                for i in range(m):
                    buf[j, i] = a
            elif k == _UNIFORM:
                for i in range(m):
                    buf[j, i] = lo + (hi - lo) * buf[j, i]
            else:
                h = 0.5 * (hi - lo)
                for i in range(m):
                    x = buf[j, i]
                    if x < 0.5:
                        v = a - h + h * math.sqrt(2.0 * x)
                    else:
                        v = a + h - h * math.sqrt(2.0 * (1.0 - x))
                    buf[j, i] = v
        for i in range(m):
            for j in range(d):
                out[i0 + i, j] = buf[j, i]


# -- numpy's PCG64 stream, compiled --------------------------------------------------
# A 128-bit LCG, state -> M state + inc (mod 2**128), each step's new state giving one
# 64-bit output by XSL-RR and one double as (out >> 11) * 2**-53: numpy's pcg64.h
# (pcg_setseq_128_xsl_rr_64, pcg64_next_double). Exact integer arithmetic: the same
# numbers as ``Generator(PCG64(...)).random``, bit for bit (tests check it).
_M_HI = np.uint64(0x2360ED051FC65DA4)       # PCG_DEFAULT_MULTIPLIER_128
_M_LO = np.uint64(0x4385DF649FCCF645)
_MASK64 = (1 << 64) - 1


@intrinsic
def _umulhi(typingctx, a, b):
    """The high 64 bits of the 128-bit product of two uint64 (one ``mul``)."""
    def codegen(context, builder, signature, args):
        i128 = ir.IntType(128)
        prod = builder.mul(builder.zext(args[0], i128), builder.zext(args[1], i128))
        return builder.trunc(builder.lshr(prod, ir.Constant(i128, 64)), ir.IntType(64))
    return types.uint64(types.uint64, types.uint64), codegen


@nb.njit(cache=True, nogil=True)
def _mul128(ahi, alo, bhi, blo):
    """``a b mod 2**128`` of (hi, lo) uint64 pairs."""
    return _umulhi(alo, blo) + alo * bhi + ahi * blo, alo * blo


@nb.njit(cache=True, nogil=True)
def _lcg(hi, lo, ahi, alo, chi, clo):
    """``a x + c mod 2**128`` of (hi, lo) uint64 pairs."""
    phi, plo = _mul128(hi, lo, ahi, alo)
    lo = plo + clo
    return phi + chi + np.uint64(lo < plo), lo


@nb.njit(cache=True, nogil=True)
def _pcg_double(hi, lo):
    """The double that numpy's PCG64 gives for a (new) state: XSL-RR, then
    ``(out >> 11) * 2**-53`` (53 bits: exact through int64)."""
    x = hi ^ lo
    rot = hi >> np.uint64(58)
    x = (x >> rot) | (x << ((np.uint64(64) - rot) & np.uint64(63)))
    return np.float64(np.int64(x >> np.uint64(11))) * (1.0 / 9007199254740992.0)


def _block_state(seed: int, block_index: int) -> np.ndarray:
    """The PCG64 state of :func:`_block_rng` as uint64 (state hi, lo, inc hi, lo)."""
    st = np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(block_index,))).state
    s, inc = st["state"]["state"], st["state"]["inc"]
    return np.array([s >> 64, s & _MASK64, inc >> 64, inc & _MASK64], np.uint64)


@nb.njit(cache=True, nogil=True)
def _pcg64_clipped(st, u):
    """``u[k]`` (1-D): the next ``u.size`` doubles of the PCG64 stream at state ``st``
    (:func:`_block_state`), clipped to ``[_TINY, 1 - _TINY]`` as :func:`uniforms` does.
    Four lanes side by side (the states after k+1 .. k+4 steps, each stepped by ``A =
    M**4`` and ``C = (M**3 + M**2 + M + 1) inc``): the multiplications of four steps
    overlap."""
    ihi, ilo = st[2], st[3]
    h0, l0 = _lcg(st[0], st[1], _M_HI, _M_LO, ihi, ilo)
    h1, l1 = _lcg(h0, l0, _M_HI, _M_LO, ihi, ilo)
    h2, l2 = _lcg(h1, l1, _M_HI, _M_LO, ihi, ilo)
    h3, l3 = _lcg(h2, l2, _M_HI, _M_LO, ihi, ilo)
    ahi, alo, chi, clo = _M_HI, _M_LO, ihi, ilo
    for _ in range(3):
        chi, clo = _lcg(chi, clo, _M_HI, _M_LO, ihi, ilo)
        ahi, alo = _mul128(ahi, alo, _M_HI, _M_LO)
    lo_clip, hi_clip = _TINY, 1.0 - _TINY
    N = u.shape[0]
    k = 0
    while k + 4 <= N:
        u[k] = min(max(_pcg_double(h0, l0), lo_clip), hi_clip)
        u[k + 1] = min(max(_pcg_double(h1, l1), lo_clip), hi_clip)
        u[k + 2] = min(max(_pcg_double(h2, l2), lo_clip), hi_clip)
        u[k + 3] = min(max(_pcg_double(h3, l3), lo_clip), hi_clip)
        h0, l0 = _lcg(h0, l0, ahi, alo, chi, clo)
        h1, l1 = _lcg(h1, l1, ahi, alo, chi, clo)
        h2, l2 = _lcg(h2, l2, ahi, alo, chi, clo)
        h3, l3 = _lcg(h3, l3, ahi, alo, chi, clo)
        k += 4
    if k < N:
        u[k] = min(max(_pcg_double(h0, l0), lo_clip), hi_clip)
    if k + 1 < N:
        u[k + 1] = min(max(_pcg_double(h1, l1), lo_clip), hi_clip)
    if k + 2 < N:
        u[k + 2] = min(max(_pcg_double(h2, l2), lo_clip), hi_clip)


@nb.njit(cache=True, nogil=True)
def _random_ppf(st, n, d, kinds, prm, out):
    """:func:`uniforms` (``random``, the stream of state ``st``: :func:`_block_state`)
    then :func:`_ppf_table`, in one call."""
    u = np.empty((n, d))
    _pcg64_clipped(st, u.reshape(n * d))
    _ppf_table(u, kinds, prm, out)


class ParamTable:
    """The distributions of all sampled parameters, for the compiled inverse CDF.

    ``ppf(u)`` equals ``sample_params(dists, u)`` (the scipy-based reference) to within a
    few ulps; it runs without the GIL and without per-column Python overhead.
    """

    def __init__(self, dists: list[Dist]) -> None:
        d = len(dists)
        self.kinds = np.zeros(d, np.int64)
        self.prm = np.zeros((d, 6))
        codes = {"fixed": _FIXED, "normal": _NORMAL, "uniform": _UNIFORM,
                 "triangular": _TRIANGULAR, "truncnormal": _TRUNCNORMAL}
        for j, dist in enumerate(dists):
            kind = dist.kind
            if kind in ("truncnormal",) and dist.sigma == 0.0:
                kind = "fixed"
            row = [dist.mean, dist.sigma, 0.0, 0.0, dist.low, dist.high]
            if kind == "fixed":
                row[0] = float(np.clip(dist.mean, dist.low, dist.high))
            elif kind == "triangular":
                row[0] = 0.5 * (dist.low + dist.high)
            elif kind == "truncnormal":
                from scipy import special        # only here: ~0.1 s to import

                row[2] = float(special.ndtr((dist.low - dist.mean) / dist.sigma))
                row[3] = float(special.ndtr((dist.high - dist.mean) / dist.sigma))
            self.kinds[j] = codes[kind]
            self.prm[j] = row

    def ppf(self, u: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Uniform variates (n, d) -> parameters (n, d) in library units."""
        u = np.ascontiguousarray(u, dtype=np.float64)
        if out is None:
            out = np.empty_like(u)
        _ppf_table(u, self.kinds, self.prm, out)
        return out


class GaussianCopula:
    """Correlated parameter groups: ``u -> Phi(L Phi^-1(u))`` on each group's columns.

    groups: ``[(column indexes, correlation matrix)]``; each matrix symmetric positive
    definite with unit diagonal (checked by the caller).  The marginals stay exactly
    those of the parameters' distributions; their normal scores get the correlation.
    """

    def __init__(self, groups: list[tuple[list[int], np.ndarray]]) -> None:
        self.groups = [(np.asarray(cols, dtype=np.intp), np.linalg.cholesky(R))
                       for cols, R in groups]

    def apply(self, u: np.ndarray) -> np.ndarray:
        from scipy import special

        if not self.groups:
            return u
        u = u.copy()
        for cols, L in self.groups:
            z = special.ndtri(u[:, cols]) @ L.T
            u[:, cols] = np.clip(special.ndtr(z), _TINY, 1.0 - _TINY)
        return u
