"""Streaming per-pose statistics of the error values, fed from any number of threads.

The engine hands over the error values in blocks ``block[sample, pose, column]`` (float64,
``(n_block_samples, n_poses, n_columns)``, samples before poses) with a block size fixed
by the engine (only the last block may be shorter). Each block goes through two steps:

- :meth:`PoseStats.scan` (any thread, blocks in any order, concurrently): the block's
  own moments, min and max (a :class:`BlockSummary`, no samples kept) and, in histogram
  mode, its values counted into one of the histogram sets (one per scan running at the
  same time);
- :meth:`PoseStats.fold` (one thread, strictly in block order): the block summary added
  to the running moments, min and max.

:meth:`PoseStats.update` does both, for single-threaded use. :meth:`PoseStats.result`
returns, for every column ``c``, the arrays ``c_mean``, ``c_std`` (``ddof=1``), ``c_min``,
``c_max``, ``c_p50``, ``c_p95``, ``c_p99`` of shape ``(n_poses,)`` and ``count``. Every
number depends only on the blocks and their order, never on which thread scanned which
block: the moments are folded in block order, and the histogram sets are
integer counts on one lattice, merged exactly.

Validity
    A sample-pose is *valid* when the optional ``valid[sample, pose]`` mask says so **and**
    all of its column values are finite. Invalid sample-poses are left out of every
    statistic and the valid ones are counted per pose (``count``). A pose with ``count == 0``
    has NaN for every statistic; ``std`` is NaN for ``count < 2``.

Moments
    Per block, pose and column the values are shifted by the block's own constant ``k``
    (the mean of the valid values in the first run of ``_RUN`` samples of the block that
    has any at that pose) and ``sum(x - k)`` and ``sum((x - k)**2)`` are summed in sample
    order in runs of ``_RUN`` samples, the run partials added in order. The fold carries
    them to the running shift ``K`` (the mean of the pose's first block with valid values):
    with ``d = k - K``, ``sum(x - K) = s1 + n d`` and ``sum((x - K)**2) = s2 + 2 d s1 + n d**2``,
    accumulated across blocks with a compensated (TwoSum) addition. ``mean = K + S1/n`` and
    ``M2 = S2 - S1**2/n`` are then free of cancellation even for values of ~1e-6 whose mean
    is many standard deviations away from zero (``k`` and ``K`` lie within a few
    ``std/sqrt(_RUN)`` of the mean).

Quantiles (``p50``, ``p95``, ``p99``)
    *Exact mode*, when ``n_samples_total * n_poses <= exact_limit``: all values are kept (at
    their sample rows) and the quantiles are exactly those of
    ``np.quantile(values, q, method="linear")`` on the valid values of each pose.

    *Histogram mode*, otherwise: values are counted on the lattice of bins
    ``[k 2**e, (k + 1) 2**e)``, ``k`` an integer *key* ``floor(x 2**-e)``. A histogram is a
    window of ``n_bins`` consecutive keys at one exponent ``e``; halving the resolution
    (``e + 1``) adds pairs of bins, exactly, since ``floor(floor(y) / 2) == floor(y / 2)``.
    Per (pose, column) the exponent of a range ``[lo, hi]`` is the smallest ``e`` with
    ``floor(hi 2**-e) - floor(lo 2**-e) <= n_bins - 1`` (and ``e`` at least
    ``exponent(max |x|) - 40`` and ``-1000``), so the histogram of the final result has
    the exponent of the pose's full range ``[min, max]``, its window starting at the key
    of ``min``, whatever the block order. Each scan running at the same time counts into
    a histogram set of its own: per (pose, column) a window at the exponent of the range
    that set has seen, centred on it, moved or coarsened (counts re-keyed) when a block
    leaves it; the sets are re-keyed to the final grid and added when a result is asked
    for. The memory is ``2 * n_poses * n_columns * n_bins`` counters (windows of
    ``2 n_bins`` keys) per concurrent scan (a worker thread), whatever the number of
    samples or threads over time. (Each block is read
    once for the sums, min, max and bin indexes together, and its bin indexes are then
    counted pose by pose, one pose's histograms in cache.) A quantile is estimated like
    numpy's linear method: the two order statistics around the virtual index
    ``(count - 1) * q`` are each placed inside their bin (uniformly spread over the bin's
    count), then linearly interpolated and clipped to the exact ``[min, max]``.

    **Error bound**: each estimated order statistic lies in the same bin as the true one,
    so the estimate differs from ``np.quantile`` of the same values by less than one bin
    width of the final grid (``quantile_error_bound()``), and the final bin width is at
    most twice ``(max - min) / (n_bins - 1)`` for ranges well above the ``2**-40`` relative
    floor.

Determinism
    Same blocks in the same order give bitwise the same result, whatever the threads
    (all kernels are serial, with a fixed summation order, and the histograms are exact
    integer counts). Splitting the same data into blocks of another size changes the
    moments only by rounding (~1e-16 relative) and the quantiles not at all.

Other processes (partials)
    Blocks may also be scanned by other :class:`PoseStats` (a worker process per task,
    each made with the client's parameters, ``PoseStats(**client.params)``).
    :meth:`PoseStats.partial` gives what their quantiles need, compact and picklable (a
    :class:`StatsPartial`): the rows' ranges and, in exact mode, their stored values; in
    histogram mode ONE histogram set, all the worker's sets merged exactly onto the final
    grid of the worker's own range (``span <= n_bins`` bins per pose and column, counts
    coded in about a byte a bin while no bin holds 255 values). The worker's block
    summaries go back alongside. The client merges the partials (:meth:`PoseStats.merge`)
    in any order into one merged set (re-keyed, exactly, to the grid of the range merged so far:
    the exponent only grows with the range) and folds the summaries in block order; the
    result is then bitwise that of one :class:`PoseStats` that scanned every block. Rows
    already merged or scanned are refused (no partial counts twice), and a result needs
    the rows merged and scanned to be the rows folded.

``min`` and ``max`` are always exact.
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence
from dataclasses import dataclass
import math
import mmap
import threading
from typing import Any, NamedTuple

import numpy as np
from numba import njit, uint64

STATS = ("mean", "std", "min", "max", "p50", "p95", "p99")
QUANTILES = {"p50": 0.5, "p95": 0.95, "p99": 0.99}

_RUN = 128          # samples summed into a partial sum before it is added to the block sum
RUN = _RUN          # row ranges given to BlockScan.rows start at multiples of this
_FLOOR = 40         # bin widths of at least 2**-40 of the largest magnitude (keys < 2**41)
_E_MIN = -1000      # ... and of at least 2**-1000


# -- kernels ------------------------------------------------------------------------------
@njit(cache=True, nogil=True)
def _block_sums(block, valid, has_valid, shift, ok, cnt, s1, s2, mn, mx):  # pragma: no cover
    """Per-pose count and per (pose, column) sums of ``x - shift``, its square, min, max.

    ``ok[i, p]`` is set to whether sample-pose ``(i, p)`` is valid (mask and all finite).
    """
    n, P, C = block.shape
    t1 = np.zeros((P, C))
    t2 = np.zeros((P, C))
    for p in range(P):
        cnt[p] = 0
        for c in range(C):
            s1[p, c] = 0.0
            s2[p, c] = 0.0
            mn[p, c] = np.inf
            mx[p, c] = -np.inf
    for i0 in range(0, n, _RUN):
        i1 = min(n, i0 + _RUN)
        for p in range(P):
            for c in range(C):
                t1[p, c] = 0.0
                t2[p, c] = 0.0
        for i in range(i0, i1):
            for p in range(P):
                good = True
                if has_valid:
                    good = valid[i, p]
                if good:
                    for c in range(C):
                        x = block[i, p, c]
                        if not (x - x == 0.0):       # NaN or +-inf
                            good = False
                ok[i, p] = good
                if not good:
                    continue
                cnt[p] += 1
                for c in range(C):
                    x = block[i, p, c]
                    d = x - shift[p, c]
                    t1[p, c] += d
                    t2[p, c] += d * d
                    if x < mn[p, c]:
                        mn[p, c] = x
                    if x > mx[p, c]:
                        mx[p, c] = x
        for p in range(P):
            for c in range(C):
                s1[p, c] += t1[p, c]
                s2[p, c] += t2[p, c]


@njit(cache=True, nogil=True)
def _run_shift(xf, rs, i0, i1, P, C, valid, has_valid, shift, sset):  # pragma: no cover
    """For the poses without a shift yet (``sset[p]`` false): the mean of the valid values
    (mask and all columns finite) of samples ``i0 .. i1`` (one run), summed in sample
    order, if there are any. Block as in :func:`_hist_scan`. Returns the number of poses
    still without a shift."""
    tot = np.empty(C)
    left = 0
    for p in range(P):
        if sset[p]:
            continue
        k = 0
        for c in range(C):
            tot[c] = 0.0
        for i in range(i0, i1):
            good = valid[i, p] if has_valid else True
            r = i * rs + p * C
            if good:
                for c in range(C):
                    x = xf[r + c]
                    good &= x - x == 0.0
            if good:
                k += 1
                for c in range(C):
                    tot[c] += xf[r + c]
        if k:
            for c in range(C):
                shift[p, c] = tot[c] / k
            sset[p] = True
        else:
            left += 1
    return left


@njit(cache=True, nogil=True)
def _local_shift(xf, rs, n, P, C, valid, has_valid, shift, sset):  # pragma: no cover
    """The block's own shift ``k`` per (pose, column): the mean of the valid values in the
    first run of ``_RUN`` samples that has any at that pose (:func:`_run_shift`); 0.0 where
    the block has none."""
    for p in range(P):
        sset[p] = False
        for c in range(C):
            shift[p, c] = 0.0
    for i0 in range(0, n, _RUN):
        if _run_shift(xf, rs, i0, min(n, i0 + _RUN), P, C, valid, has_valid, shift, sset) == 0:
            break


@njit(cache=True, nogil=True, inline="always")
def _four(xf, r, urs, rb, uPC, j0, j1, shf, t1, t2, bmn, bmx, off, iw, top, bf
          ):  # pragma: no cover
    """Sums, min, max and bin indexes of columns ``j0 .. j1`` of the four rows at ``r``
    (all valid): added in sample order, as one sample at a time would (the careful pass
    of :func:`_hist_scan`)."""
    r2 = r + urs
    r3 = r2 + urs
    r4 = r3 + urs
    rb2 = rb + uPC
    rb3 = rb2 + uPC
    rb4 = rb3 + uPC
    for j in range(j0, j1):
        v1 = xf[r + j]
        v2 = xf[r2 + j]
        v3 = xf[r3 + j]
        v4 = xf[r4 + j]
        sh = shf[j]
        d1 = v1 - sh
        d2 = v2 - sh
        d3 = v3 - sh
        d4 = v4 - sh
        t1[j] = (((t1[j] + d1) + d2) + d3) + d4
        t2[j] = (((t2[j] + d1 * d1) + d2 * d2) + d3 * d3) + d4 * d4
        u = bmn[j]
        u = v1 if v1 < u else u
        u = v2 if v2 < u else u
        u = v3 if v3 < u else u
        bmn[j] = v4 if v4 < u else u
        u = bmx[j]
        u = v1 if v1 > u else u
        u = v2 if v2 > u else u
        u = v3 if v3 > u else u
        bmx[j] = v4 if v4 > u else u
        o = off[j]
        f = iw[j]
        t = np.floor(v1 * f) - o
        t = t if t > 0.0 else 0.0
        bf[rb + j] = int(t if t < top else top)
        t = np.floor(v2 * f) - o
        t = t if t > 0.0 else 0.0
        bf[rb2 + j] = int(t if t < top else top)
        t = np.floor(v3 * f) - o
        t = t if t > 0.0 else 0.0
        bf[rb3 + j] = int(t if t < top else top)
        t = np.floor(v4 * f) - o
        t = t if t > 0.0 else 0.0
        bf[rb4 + j] = int(t if t < top else top)


@njit(cache=True, nogil=True)
def _hist_scan(xf, rs, r0, r1, P, C, valid, has_valid, shift, sset, k0, iwa, n_bins, bins,
               cnt, s1, s2, mn, mx):  # pragma: no cover
    """:func:`_block_sums` (without ``ok``) fused with the bin indexes, histogram mode, for
    the block's rows ``r0 .. r1`` (``r0`` a multiple of ``_RUN``), added to the
    accumulators ``cnt``, ``s1``, ``s2``, ``mn``, ``mx`` of the rows before (zero, and
    +-inf for ``mn``/``mx``, before the first rows). The shift of a pose is set
    (:func:`_run_shift`) from the first run with valid values at that pose; the runs
    before it add nothing to its sums, whatever the shift.

    The block is given as ``xf[i * rs + p * C + c]`` (rows of ``P * C`` contiguous values
    ``rs`` apart, so a pose slice of a bigger block needs no copy). One pass over it in
    memory order, with bitwise the sums, min and max of :func:`_block_sums`: per pose and
    column the valid values are added in sample order into run partials that are added
    to the block sums after each run of ``_RUN`` samples. Plus the bin indexes
    ``bins[i, p * C + c] = clip(floor(x * iw[p, c]) - k0[p, c], 0, n_bins - 1)`` of the
    valid values (the key of ``x`` on the lattice of width ``1 / iw``, less the window's
    first key) and ``n_bins`` for the invalid ones.

    Without a mask, each run of ``_RUN`` samples goes first as if all valid, four samples
    at a time through one vectorised loop, then one finiteness check of its partials (a
    NaN or inf poisons them). A run that fails, and every run under a mask, goes again
    sample by sample through a masked loop where the invalid entries add ``+0.0`` to the
    run partials: that leaves them bitwise unchanged, as a partial that starts at
    ``+0.0`` can never become ``-0.0``. (Until 2026-12-16 the careful pass also took
    four samples at a time where poses were valid at all four: the same bits, but twice
    the compiled code, about 3 s of a first run's compiling.)
    """
    N = n_bins
    top = float(n_bins - 1)
    PC = P * C
    uPC = uint64(PC)
    urs = uint64(rs)
    uC = uint64(C)
    shf = shift.reshape(PC)
    bf = bins.reshape(-1)
    off = np.empty(PC)
    iw = np.empty(PC)
    k0f = k0.reshape(PC)
    iwf = iwa.reshape(PC)
    for j in range(PC):
        off[j] = k0f[j]
        iw[j] = iwf[j]
    a1 = s1.reshape(PC)
    a2 = s2.reshape(PC)
    bmn = mn.reshape(PC)
    bmx = mx.reshape(PC)
    left = 0                               # poses without a shift yet
    for p in range(P):
        left += not sset[p]
    t1 = np.empty(PC)
    t2 = np.empty(PC)
    okj = np.empty(PC, np.bool_)           # the sample-pose of each entry valid
    smn = np.empty(PC)                     # min and max before the run
    smx = np.empty(PC)
    k = 0                                  # samples valid at every pose
    for i0 in range(r0, r1, _RUN):
        i1 = min(r1, i0 + _RUN)
        if left:
            left = _run_shift(xf, rs, i0, i1, P, C, valid, has_valid, shift, sset)
        for j in range(PC):
            t1[j] = 0.0
            t2[j] = 0.0
        ca = i0                            # the first row of the careful pass
        if not has_valid:
            # optimistic: the whole run as if valid, then one check of the partials (a
            # NaN or inf value leaves them non-finite); if it fails, the run again,
            # sample-pose by sample-pose (min and max restored; bins all rewritten).
            # The last n % 4 rows of a block go through the careful pass in any case.
            for j in range(PC):
                smn[j] = bmn[j]
                smx[j] = bmx[j]
            i = i0
            while i + 4 <= i1:
                _four(xf, uint64(i) * urs, urs, uint64(i) * uPC, uPC, uint64(0), uPC, shf,
                      t1, t2, bmn, bmx, off, iw, top, bf)
                i += 4
            fine = True
            for j in range(PC):
                fine &= (t1[j] - t1[j] == 0.0) & (t2[j] - t2[j] == 0.0)
            if fine:
                k += i - i0
                ca = i
            else:
                for j in range(PC):
                    bmn[j] = smn[j]
                    bmx[j] = smx[j]
                    t1[j] = 0.0
                    t2[j] = 0.0
        # the careful pass: sample by sample, the invalid entries masked (they add +0.0)
        for i in range(ca, i1):
            r = uint64(i) * urs            # row i of the block
            rb = uint64(i) * uPC           # ... of bins
            for p in range(P):
                good = valid[i, p] if has_valid else True
                if good:
                    rp = r + uint64(p * C)
                    for c in range(uC):
                        v = xf[rp + c]
                        good &= v - v == 0.0
                cnt[p] += good
                for c in range(p * C, (p + 1) * C):
                    okj[c] = good
            for j in range(uPC):
                v = xf[r + j]
                g = okj[j]
                d = v - shf[j] if g else 0.0
                t1[j] += d
                t2[j] += d * d
                if g and v < bmn[j]:
                    bmn[j] = v
                if g and v > bmx[j]:
                    bmx[j] = v
                t = np.floor(v * iw[j]) - off[j]
                t = t if t > 0.0 else 0.0
                b = int(t if t < top else top)
                bf[rb + j] = b if g else N
        for j in range(PC):
            a1[j] += t1[j]
            a2[j] += t2[j]
    for p in range(P):
        cnt[p] += k


# The histogram counters are split: count = hi * _UNIT + lo, with lo in a uint16 array (the
# only one the per-block counting touches: half the memory traffic of int32 counters) and
# hi in uint16 (uint32/uint64 for more than 2**31 - 1 samples). After a normalisation
# (hi += lo >> 15, lo &= _UNIT - 1) lo < _UNIT, so _UNIT more values can be counted.
_UNIT = 2**15


@njit(cache=True, nogil=True, inline="always")
def scan_rows(args, i0, i1):  # pragma: no cover
    """:meth:`BlockScan.rows` for compiled callers: ``args`` from
    :meth:`BlockScan.compiled_rows`, rows ``i0 .. i1`` (``i0`` a multiple of ``RUN``)."""
    (xf, rs, P, C, valid, has_valid, shift, sset, k0, iw, W, bins, cnt, s1, s2, mn,
     mx) = args
    _hist_scan(xf, rs, i0, i1, P, C, valid, has_valid, shift, sset, k0, iw, W, bins, cnt,
               s1, s2, mn, mx)


@njit(cache=True, nogil=True)
def _hist_norm(hi, lo, p, c, n_bins):  # pragma: no cover
    """Carry (pose ``p``, column ``c``)'s low counts into the high ones: ``lo < _UNIT``.
    Only bins with a carry are written, so the pages of ``hi`` stay unmapped (zero) until
    some bin holds ``_UNIT`` values."""
    h = hi[p, c]
    u = lo[p, c]
    for b in range(n_bins):
        v = u[b]
        if v >> 15:
            h[b] += v >> 15
            u[b] = v & (_UNIT - 1)


@njit(cache=True, nogil=True, inline="always")
def _count8(hf, bf, h, r, uS):  # pragma: no cover
    """Eight increments: histograms ``h + k * uS`` at the bins ``bf[r + k]``, k < 8."""
    hf[h + uint64(bf[r])] += 1
    hf[h + uS + uint64(bf[r + uint64(1)])] += 1
    hf[h + uint64(2) * uS + uint64(bf[r + uint64(2)])] += 1
    hf[h + uint64(3) * uS + uint64(bf[r + uint64(3)])] += 1
    hf[h + uint64(4) * uS + uint64(bf[r + uint64(4)])] += 1
    hf[h + uint64(5) * uS + uint64(bf[r + uint64(5)])] += 1
    hf[h + uint64(6) * uS + uint64(bf[r + uint64(6)])] += 1
    hf[h + uint64(7) * uS + uint64(bf[r + uint64(7)])] += 1


@njit(cache=True, nogil=True)
def _count_rows(hf, bf, PC, p, i0, i1, C, S):  # pragma: no cover
    """``hf[(p * C + c) * S + bf[i * PC + p * C + c]] += 1`` for ``i0 <= i < i1``: eight
    columns at a time (eight histograms in flight), then one by one."""
    uPC = uint64(PC)
    uS = uint64(S)
    C8 = uint64(C - C % 8)
    r = uint64(i0) * uPC + uint64(p * C)
    h0 = uint64(p * C) * uS
    if C == 8:                                  # the error columns: no column loop
        for i in range(i0, i1):
            _count8(hf, bf, h0, r, uS)
            r += uPC
        return
    for i in range(i0, i1):
        h = h0
        for c in range(uint64(0), C8, uint64(8)):
            _count8(hf, bf, h, r + c, uS)
            h += uint64(8) * uS
        for c in range(C8, uint64(C)):
            hf[h + uint64(bf[r + c])] += 1
            h += uS
        r += uPC


@njit(cache=True, nogil=True)
def _level(lo, hi, n_bins):  # pragma: no cover
    """The lattice exponent of the range ``[lo, hi]`` (module docstring): the smallest
    ``e >= max(exponent(max(|lo|, |hi|)) - _FLOOR, _E_MIN)`` with
    ``floor(hi 2**-e) - floor(lo 2**-e) <= n_bins - 1``."""
    e = _E_MIN
    m = max(abs(lo), abs(hi))
    if m > 0.0:
        e = max(e, math.frexp(m)[1] - _FLOOR)
    span = 0.5 * hi - 0.5 * lo
    if span > 0.0:
        lg = 0                                   # ceil(log2(n_bins))
        while (1 << lg) < n_bins:
            lg += 1
        # hi - lo >= 2**(E - 1) with E = exponent(span): no smaller e can do
        e = max(e, math.frexp(span)[1] - 1 - lg)
    while np.floor(hi * math.ldexp(1.0, -e)) - np.floor(lo * math.ldexp(1.0, -e)) > n_bins - 1:
        e += 1
    return e


@njit(cache=True, nogil=True, inline="always")
def _rekey(key, de):  # pragma: no cover
    """The key at exponent ``e + de`` of the bin with key ``key`` at exponent ``e``."""
    if de == 0:
        return key
    if de > 60:
        return 0.0 if key >= 0.0 else -1.0
    return np.floor(key * math.ldexp(1.0, -de))


@njit(cache=True, nogil=True, inline="always")
def _hist_fit(xf, rs, bins, cnt, mn, mx, ex, k0, iw, has, wmin, wmax, n_bins, W, hi, low,
              tmp):  # pragma: no cover
    """Fit a histogram set's windows (``W`` keys) to a block with bin indexes ``bins``.

    Per (pose, column) with valid values in the block (range ``[mn, mx]``): a first window,
    or, when the block leaves the window, the window of the range seen so far (the
    range's exponent for ``n_bins`` bins, centred on it: ``W - n_bins`` keys to spare).
    Then the counts are re-keyed (exact: ``floor(floor(y) / 2**d) == floor(y / 2**d)``)
    and the block's bin indexes of that column recomputed from its values,
    ``xf[i * rs + p * C + c]`` as in :func:`_hist_scan`. Bin ``W`` is the dump of the
    invalid values; ``tmp`` is int64 work space of ``W`` entries.
    """
    n = bins.shape[0]
    P, C = mn.shape
    N = n_bins
    for p in range(P):
        if cnt[p] == 0:
            continue
        for c in range(C):
            a, b = mn[p, c], mx[p, c]
            if has[p, c]:
                f = iw[p, c]
                if np.floor(a * f) >= k0[p, c] and np.floor(b * f) <= k0[p, c] + (W - 1):
                    wmin[p, c] = min(wmin[p, c], a)
                    wmax[p, c] = max(wmax[p, c], b)
                    continue
                a = min(wmin[p, c], a)
                b = max(wmax[p, c], b)
            e = _level(a, b, N)
            f = math.ldexp(1.0, -e)
            ka, kb = np.floor(a * f), np.floor(b * f)
            start = ka - np.floor(((W - 1) - (kb - ka)) / 2.0)
            j = p * C + c
            if has[p, c]:
                _hist_norm(hi, low, p, c, W)
                de = e - ex[p, c]
                for t in range(W):
                    tmp[t] = 0
                h, u = hi[p, c], low[p, c]
                for t in range(W):
                    v = int(h[t]) * _UNIT + int(u[t])
                    if v:
                        tmp[int(_rekey(k0[p, c] + t, de) - start)] += v
                for t in range(W):
                    h[t] = tmp[t] >> 15
                    u[t] = tmp[t] & (_UNIT - 1)
                u[W] = 0
            has[p, c] = True
            ex[p, c] = e
            iw[p, c] = f
            k0[p, c] = start
            wmin[p, c] = a
            wmax[p, c] = b
            for i in range(n):
                if bins[i, j] != W:
                    bins[i, j] = int(np.floor(xf[i * rs + j] * f) - start)


@njit(cache=True, nogil=True, inline="always")
def _hist_count(bins, pcnt, W, hi, low, pending):  # pragma: no cover
    """Count the bin indexes ``bins`` (rows, P * C) pose by pose (one pose's histograms
    stay in cache) into the low counts, normalised first where they could overflow
    (``pending[p]``: values counted at pose ``p`` since its last normalisation;
    ``pcnt[p]``: the valid values among the rows)."""
    n = bins.shape[0]
    P, C = pending.shape[0], hi.shape[1]
    S = low.shape[2]
    PC = P * C
    bf = bins.reshape(-1)
    lf = low.reshape(-1)
    for p in range(P):
        if pcnt[p] == 0:
            continue
        if pending[p] + pcnt[p] > _UNIT:
            for c in range(C):
                _hist_norm(hi, low, p, c, W)
            pending[p] = 0
        if pcnt[p] <= _UNIT:
            _count_rows(lf, bf, PC, p, 0, n, C, S)
            pending[p] += pcnt[p]
        else:                                       # more than _UNIT samples pending
            for i0 in range(0, n, _UNIT):
                _count_rows(lf, bf, PC, p, i0, min(n, i0 + _UNIT), C, S)
                for c in range(C):
                    _hist_norm(hi, low, p, c, W)


@njit(cache=True, nogil=True)
def _hist_fit_count(xf, rs, bins, cnt, mn, mx, ex, k0, iw, has, wmin, wmax, n_bins, W, hi,
                    low, tmp, pending):  # pragma: no cover
    """:func:`_hist_fit` then :func:`_hist_count`, in one call."""
    _hist_fit(xf, rs, bins, cnt, mn, mx, ex, k0, iw, has, wmin, wmax, n_bins, W, hi, low,
              tmp)
    _hist_count(bins, cnt, W, hi, low, pending)


@njit(cache=True, nogil=True)
def _final_grid(vmin, vmax, count, n_bins, ef, kf):  # pragma: no cover
    """The final grid of every (pose, column) with values: exponent ``ef`` of the range
    ``[vmin, vmax]`` and first key ``kf = floor(vmin 2**-ef)``."""
    P, C = vmin.shape
    for p in range(P):
        for c in range(C):
            if count[p] == 0:
                ef[p, c] = 0
                kf[p, c] = 0.0
                continue
            e = _level(vmin[p, c], vmax[p, c], n_bins)
            ef[p, c] = e
            kf[p, c] = np.floor(vmin[p, c] * math.ldexp(1.0, -e))


@njit(cache=True, nogil=True)
def _merge_counts(out, cols, ef, kf, count, ex, k0, iw, has, wmin, wmax, hi, low
                  ):  # pragma: no cover
    """Add one histogram set's columns ``cols``, re-keyed to the final grid (exponents
    ``ef``, first keys ``kf``), into ``out`` (len(cols), P, n_bins), for the poses with
    ``count > 0``. Only the bins of the range the set has seen can hold counts. Keys are
    integers below 2**53 in magnitude, so the re-keying ``floor(key / 2**de)`` is an
    arithmetic shift."""
    P = out.shape[1]
    for p in range(P):
        if count[p] == 0:
            continue
        for ci in range(cols.shape[0]):
            c = cols[ci]
            if not has[p, c]:
                continue
            de = min(ef[p, c] - ex[p, c], 63)
            k0i = int(k0[p, c])
            kfi = int(kf[p, c])
            j0 = int(np.floor(wmin[p, c] * iw[p, c])) - k0i
            j1 = int(np.floor(wmax[p, c] * iw[p, c])) - k0i + 1
            h, u = hi[p, c], low[p, c]
            o = out[ci, p]
            if de == 0:                              # the same lattice: an offset
                off = k0i - kfi
                oo = o[j0 + off:j1 + off]
                uu = u[j0:j1]
                hh = h[j0:j1]
                for j in range(j1 - j0):
                    oo[j] += uu[j]
                for j in range(j1 - j0):
                    oo[j] += hh[j] * _UNIT
                continue
            j = j0                                   # runs of 2**de bins -> one bin
            if de == 1:                              # pairs (the common case)
                if (k0i + j) & 1:                    # the second of a pair first
                    o[((k0i + j) >> 1) - kfi] += int(u[j]) + int(h[j]) * _UNIT
                    j += 1
                t0 = ((k0i + j) >> 1) - kfi
                m = (j1 - j) // 2
                oo = o[t0:t0 + m]
                for i in range(m):
                    oo[i] += (int(u[j + 2 * i]) + int(u[j + 2 * i + 1])
                              + (int(h[j + 2 * i]) + int(h[j + 2 * i + 1])) * _UNIT)
                j += 2 * m
            for i in range(j, j1):                   # bin by bin: a final bin's first
                v = int(u[i]) + int(h[i]) * _UNIT    # key on this set's lattice, ``key <<
                if v:                                # de``, overflows an int64 where de is
                    o[((k0i + i) >> de) - kfi] += v  # large (a set that saw only zeros)


@njit(cache=True, nogil=True)
def _order_stats(counts, ks, lo, w, vmin, vmax, n, out):  # pragma: no cover
    """Histogram estimates of the order statistics ``ks`` (Q, P) (0-based ranks) of each
    pose from its ``counts`` (P, N): the value of rank ``k`` is placed in its bin ``b``
    (the first with more than ``k`` values up to it) at ``lo + w (b + (k - before + 0.5) /
    count_b)``, ``before`` the values below the bin; rank 0 is ``vmin``, rank ``n - 1``
    ``vmax``. Into ``out`` (Q, P). Ranks in the upper half are found walking down from the
    top bin (fewer bins to pass for the high quantiles)."""
    Q, P = ks.shape
    N = counts.shape[1]
    for p in range(P):
        if n[p] == 0:
            continue
        total = n[p]                                 # the counts add up to n
        order = np.empty(Q, np.int64)           # argsort of ks[:, p] (a few entries:
        for t in range(Q):                       # insertion, not numba's quicksort,
            v = ks[t, p]                         # ~0.7 s less to compile; ties give
            u = t                                # the same estimates in any order)
            while u > 0 and ks[order[u - 1], p] > v:
                order[u] = order[u - 1]
                u -= 1
            order[u] = t
        b = 0
        before = 0                                   # values in bins < b
        up = 0
        for qi in order:                             # lower half, walking up
            k = ks[qi, p]
            if 2 * k >= n[p]:
                break
            up += 1
            while b < N - 1 and before + counts[p, b] <= k:
                before += counts[p, b]
                b += 1
            out[qi, p] = _place(counts[p, b], k, before, b, lo[p], w[p], vmin[p], vmax[p],
                                n[p])
        b = N - 1
        before = total - counts[p, N - 1]            # values in bins < b
        for t in range(Q - 1, up - 1, -1):           # upper half, walking down
            qi = order[t]
            k = ks[qi, p]
            while b > 0 and before > k:
                b -= 1
                before -= counts[p, b]
            out[qi, p] = _place(counts[p, b], k, before, b, lo[p], w[p], vmin[p], vmax[p],
                                n[p])


@njit(cache=True, nogil=True, inline="always")
def _place(count_b, k, before, b, lo, w, vmin, vmax, n):  # pragma: no cover
    """The estimate of rank ``k`` in bin ``b`` (see :func:`_order_stats`)."""
    e = lo + w * (b + (k - before + 0.5) / max(count_b, 1))
    if k == 0:
        e = vmin
    if k == n - 1:
        e = vmax
    return e


@njit(cache=True, nogil=True)
def _fold_block(count, K, a1, e1, a2, e2, vmin, vmax, cnt, k, s1, s2, mn, mx
                ):  # pragma: no cover
    """Fold one block summary into the running moments (module docstring), min and max."""
    P, C = k.shape
    for p in range(P):
        n = cnt[p]
        if n == 0:
            continue
        first = count[p] == 0
        count[p] += n
        nf = float(n)
        for c in range(C):
            if first:
                K[p, c] = k[p, c] + s1[p, c] / nf
            d = k[p, c] - K[p, c]
            x1 = s1[p, c] + nf * d
            x2 = (s2[p, c] + (2.0 * d) * s1[p, c]) + (nf * d) * d
            t = a1[p, c] + x1
            z = t - a1[p, c]
            e1[p, c] += (a1[p, c] - (t - z)) + (x1 - z)
            a1[p, c] = t
            t = a2[p, c] + x2
            z = t - a2[p, c]
            e2[p, c] += (a2[p, c] - (t - z)) + (x2 - z)
            a2[p, c] = t
            if mn[p, c] < vmin[p, c]:
                vmin[p, c] = mn[p, c]
            if mx[p, c] > vmax[p, c]:
                vmax[p, c] = mx[p, c]


# -- partials: the statistics of other processes, merged exactly -------------------------
@njit(cache=True, nogil=True)
def _partial_grid(vmin, vmax, n_bins, ef, kf, span):  # pragma: no cover
    """The grid of a partial (or of the merged partials) per (pose, column): the final
    grid of its own range ``[vmin, vmax]`` (:func:`_final_grid`: exponent ``ef``, first key
    ``kf``) and ``span``, the keys from ``kf`` to the key of ``vmax`` (at most ``n_bins``);
    0 for all three where the range is empty (``vmin > vmax``)."""
    P, C = vmin.shape
    for p in range(P):
        for c in range(C):
            a, b = vmin[p, c], vmax[p, c]
            if not a <= b:
                ef[p, c] = 0
                kf[p, c] = 0
                span[p, c] = 0
                continue
            e = _level(a, b, n_bins)
            f = math.ldexp(1.0, -e)
            k = np.floor(a * f)
            ef[p, c] = e
            kf[p, c] = int(k)
            span[p, c] = int(np.floor(b * f) - k) + 1


@njit(cache=True, nogil=True, inline="always")
def _fits(k0, n, de, k, N):  # pragma: no cover
    """Whether keys ``k0 .. k0 + n - 1``, re-keyed by ``de``, land in ``k .. k + N - 1``."""
    return (k0 >> de) - k >= 0 and ((k0 + n - 1) >> de) - k < N


@njit(cache=True, nogil=True)
def _acc_into(out, j, ef, kf, count, acc, ae, ak, aspan, ahas):  # pragma: no cover
    """Add column ``j`` of the merged partials (counts ``acc`` (P, C, N) from key ``ak`` at
    exponent ``ae``, ``aspan`` keys used) re-keyed to the grid ``ef``/``kf`` into ``out``
    (P, N). Returns 1, adding nothing more, where some merged counts fall outside that
    grid (a pose without values there, or a range the grid does not hold), else 0."""
    P, N = out.shape
    for p in range(P):
        if not ahas[p, j]:
            continue
        if count[p] == 0 or ef[p, j] < ae[p, j]:
            return 1
        de = min(ef[p, j] - ae[p, j], 63)
        k = int(kf[p, j])
        k0 = ak[p, j]
        n = aspan[p, j]
        if not _fits(k0, n, de, k, N):
            return 1
        row = acc[p, j]
        o = out[p]
        if de == 0:
            d = k0 - k
            for t in range(n):
                o[t + d] += row[t]
        else:
            for t in range(n):
                v = row[t]
                if v:
                    o[((k0 + t) >> de) - k] += v
    return 0


@njit(cache=True, nogil=True)
def _merge_partial(acc, ae, ak, aspan, amin, amax, ahas, flat, off, pe, pk, span, pmin,
                   pmax, n_bins, tmp):  # pragma: no cover
    """Add a partial's counts into the merged ones, exactly (the module docstring).

    The partial holds, per (pose, column) with ``span > 0``, ``span`` counts from
    ``flat[off]`` on its own grid (exponent ``pe``, first key ``pk``, range ``[pmin,
    pmax]``). The merged counts ``acc`` (P, C, N) are on the grid of the range merged so
    far, ``[amin, amax]`` (exponent ``ae``, first key ``ak``, ``aspan`` keys used). Both
    are re-keyed to the grid of the union of the two ranges, whose exponent is at least
    either (``_level`` only grows with the range), so every count keeps its bin. Checks
    first, then adds: returns 1, changing nothing, if some count would not fit the new
    grid (never, for a partial of :meth:`PoseStats.partial`), else 0. ``tmp``: work space
    of ``N`` counters."""
    P, C = pe.shape
    N = n_bins
    for sweep in range(2):                       # 0: check everything, 1: add
        for p in range(P):
            for c in range(C):
                s = span[p, c]
                if s == 0:
                    continue
                a, b = pmin[p, c], pmax[p, c]
                had = ahas[p, c]
                if had:
                    a = min(a, amin[p, c])
                    b = max(b, amax[p, c])
                e = _level(a, b, N)
                f = math.ldexp(1.0, -e)
                k = int(np.floor(a * f))
                dp = e - pe[p, c]
                da = e - ae[p, c]
                if sweep == 0:
                    if s > N or dp < 0 or not _fits(pk[p, c], s, min(dp, 63), k, N):
                        return 1
                    if had and (da < 0 or not _fits(ak[p, c], aspan[p, c], min(da, 63), k,
                                                    N)):
                        return 1
                    continue
                row = acc[p, c]
                if had and (da != 0 or k != ak[p, c]):
                    de = min(da, 63)
                    k0 = ak[p, c]
                    for t in range(N):
                        tmp[t] = 0
                    for t in range(aspan[p, c]):
                        v = row[t]
                        if v:
                            tmp[((k0 + t) >> de) - k] += v
                    for t in range(N):
                        row[t] = tmp[t]
                de = min(dp, 63)
                k0 = pk[p, c]
                o = off[p * C + c]
                if de == 0:
                    d = k0 - k
                    for t in range(s):
                        row[t + d] += flat[o + t]
                else:
                    for t in range(s):
                        v = flat[o + t]
                        if v:
                            row[((k0 + t) >> de) - k] += v
                ae[p, c] = e
                ak[p, c] = k
                aspan[p, c] = int(np.floor(b * f)) - k + 1
                amin[p, c] = a
                amax[p, c] = b
                ahas[p, c] = True
    return 0


@njit(cache=True, nogil=True)
def _pack_column(flat, off, span, j, counts):  # pragma: no cover
    """Column ``j`` of ``counts`` (P, N), the first ``span[p, j]`` bins of each pose, into
    ``flat`` at ``off[p * C + j]``."""
    P, C = span.shape
    for p in range(P):
        o = off[p * C + j]
        row = counts[p]
        for t in range(span[p, j]):
            flat[o + t] = row[t]


def _prefaulted(shape: tuple[int, ...], dtype) -> np.ndarray:
    """A zeroed array whose pages are mapped now (Linux ``MAP_POPULATE``).

    Faulting a large fresh array in page by page costs ~3 ms per MB on a VM, ~6x more than
    mapping it at once; this matters for the exact-mode store (up to ~128 MB).
    """
    dtype = np.dtype(dtype)
    size = int(np.prod(shape)) * dtype.itemsize
    flag = getattr(mmap, "MAP_POPULATE", None)
    if size < 4 * 2**20 or flag is None:
        return np.zeros(shape, dtype)
    try:
        buf = mmap.mmap(-1, size, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS | flag)
    except (OSError, ValueError, AttributeError):  # pragma: no cover - platform dependent
        return np.zeros(shape, dtype)
    return np.frombuffer(buf, dtype=dtype).reshape(shape)


def _rows_view(block: np.ndarray) -> tuple[np.ndarray | None, int]:
    """``(flat, rs)`` with ``block[i, p, c] == flat[i * rs + p * C + c]`` when every sample
    row of ``block`` is contiguous (a C-contiguous block or a pose slice of one: no copy),
    else ``(None, 0)``."""
    n, P, C = block.shape
    if block.flags.c_contiguous:
        return block.reshape(-1), P * C
    it = block.itemsize
    s0, s1, s2 = block.strides
    if not ((C == 1 or s2 == it) and (P == 1 or s1 == C * it)):
        return None, 0
    if n == 1:
        s0 = P * C * it
    if s0 < P * C * it or s0 % it:
        return None, 0
    rs = s0 // it
    flat = np.lib.stride_tricks.as_strided(block, shape=((n - 1) * rs + P * C,),
                                           strides=(it,))   # only read, never written
    return flat, rs


def _lerp(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    """numpy's ``_lerp`` (used by ``np.quantile``), bit for bit."""
    with np.errstate(invalid="ignore"):             # inf - inf where a pose has no values
        diff = b - a
        out = a + diff * t
        return np.where(t >= 0.5, b - diff * (1.0 - t), out)


# -- the accumulator ----------------------------------------------------------------------
class BlockSummary(NamedTuple):
    """What :meth:`PoseStats.scan` keeps of a block: rows ``start .. start + n``, the valid
    count per pose ``(P,)`` and, per (pose, column) ``(P, C)``, the block's own shift,
    ``sum(x - shift)``, ``sum((x - shift)**2)``, min and max of the valid values."""

    start: int
    n: int
    count: np.ndarray
    shift: np.ndarray
    s1: np.ndarray
    s2: np.ndarray
    min: np.ndarray
    max: np.ndarray


class _RowSet:
    """Sample row ranges ``[a, b)``, kept sorted, disjoint and coalesced (adjacent or
    overlapping ranges are one): as many entries as there are gaps, not blocks."""

    def __init__(self) -> None:
        self._a: list[int] = []
        self._b: list[int] = []

    def ranges(self) -> list[tuple[int, int]]:
        return list(zip(self._a, self._b))

    def overlaps(self, a: int, b: int) -> bool:
        """Whether ``[a, b)`` (non-empty) shares a row with the set."""
        i = bisect.bisect_right(self._a, a) - 1      # the last range starting by a
        if i >= 0 and self._b[i] > a:
            return True
        return i + 1 < len(self._a) and self._a[i + 1] < b

    def add(self, a: int, b: int) -> None:
        if a >= b:
            return
        i = bisect.bisect_left(self._b, a)           # the first range ending at or after a
        j = bisect.bisect_right(self._a, b)          # ... past the last starting by b
        if i < j:
            a, b = min(a, self._a[i]), max(b, self._b[j - 1])
        self._a[i:j] = [a]
        self._b[i:j] = [b]


@dataclass(frozen=True, eq=False)
class _Coded:
    """Non-negative integers ``v`` stored compactly: ``base`` (the smallest unsigned dtype
    that makes the whole smallest) holds ``min(v, cap)``, and the values ``>= cap`` (``cap``
    the dtype's largest) are ``big`` at the indexes ``at``."""

    base: np.ndarray
    at: np.ndarray
    big: np.ndarray

    @staticmethod
    def of(v: np.ndarray) -> _Coded:
        v = np.asarray(v, np.int64)
        top = int(v.max()) if v.size else 0
        big_dt = np.min_scalar_type(top) if top > 0 else np.dtype(np.uint8)
        at_dt = np.dtype(np.uint32 if v.size < 2**32 else np.uint64)
        best = None
        for dt in (np.uint8, np.uint16, np.uint32, np.uint64):
            dt = np.dtype(dt)
            cap = np.iinfo(dt).max
            n_big = int(np.count_nonzero(v >= cap)) if top >= cap else 0
            size = v.size * dt.itemsize + n_big * (at_dt.itemsize + big_dt.itemsize)
            if best is None or size < best[0]:
                best = (size, dt, cap, n_big)
            if n_big == 0:
                break                                # a wider dtype only costs more
        _, dt, cap, n_big = best
        at = (np.flatnonzero(v >= cap).astype(at_dt) if n_big else np.zeros(0, at_dt))
        return _Coded(np.minimum(v, cap).astype(dt), at, v[at].astype(big_dt))

    def values(self) -> np.ndarray:
        v = self.base.astype(np.int64)
        v[self.at.astype(np.intp)] = self.big
        return v

    @property
    def nbytes(self) -> int:
        return self.base.nbytes + self.at.nbytes + self.big.nbytes


@dataclass(frozen=True, eq=False)
class _Packed:
    """A vector of counts (int64, non-negative), coded whole (``gaps`` None) or, where
    fewer bytes, as its non-zero entries: ``values`` at the positions
    ``cumsum(gaps)``."""

    n: int
    gaps: _Coded | None
    values: _Coded

    @staticmethod
    def of(flat: np.ndarray) -> _Packed:
        dense = _Packed(flat.size, None, _Coded.of(flat))
        pos = np.flatnonzero(flat)
        if 2 * pos.size >= flat.size:                 # sparse takes >= 2 bytes a value
            return dense
        sparse = _Packed(flat.size, _Coded.of(np.diff(pos, prepend=0)),
                         _Coded.of(flat[pos]))
        return sparse if sparse.nbytes < dense.nbytes else dense

    def counts(self) -> np.ndarray:
        if self.gaps is None:
            v = self.values.values()
            if v.size != self.n:
                raise ValueError(f"a partial's counts hold {v.size} bins, expected "
                                 f"{self.n}")
            return v
        pos = np.cumsum(self.gaps.values())
        v = self.values.values()
        if pos.size != v.size or (pos.size and (pos[-1] >= self.n or pos[0] < 0)):
            raise ValueError("a partial's counts are not consistent (positions)")
        out = np.zeros(self.n, np.int64)
        out[pos] = v
        return out

    @property
    def nbytes(self) -> int:
        return self.values.nbytes + (0 if self.gaps is None else self.gaps.nbytes)


@dataclass(frozen=True, eq=False)
class StatsPartial:
    """What a :class:`PoseStats` holds of the quantiles of the rows it scanned (and of the
    partials merged into it), for :meth:`PoseStats.merge` in another one: made by
    :meth:`PoseStats.partial`, picklable (numpy arrays and plain values only).

    ``rows`` ``(k, 2)`` int64 are the sample row ranges ``[start, stop)`` it holds (sorted,
    disjoint, coalesced). The parameters ``n_poses``, ``columns``, ``n_samples_total``,
    ``exact_limit`` and ``n_bins`` are those of the :class:`PoseStats` that made it;
    :meth:`PoseStats.merge` takes it only into one made with the same ones.

    Exact mode: ``values`` ``(sum of the ranges' lengths, n_poses, n_columns)`` float64,
    the stored rows of the ranges one after the other (invalid sample-poses are +inf).

    Histogram mode: ONE histogram set, whatever the number of blocks and scans: per
    (pose, column) the counts on the final grid of its own range ``[vmin, vmax]`` (``vmin``
    and ``vmax`` ``(n_poses, n_columns)``, +inf/-inf where it has no values), i.e. the
    exponent of that range and ``span <= n_bins`` keys from the key of ``vmin`` to that of
    ``vmax``; the spans of the (pose, column)s one after the other in ``counts`` (a
    :class:`_Packed` vector of at most ``n_poses * n_columns * n_bins`` counts, about one
    byte a bin while no bin holds 255 values). The block summaries are not part of it: the
    caller hands them over alongside and folds them in row order as in one process.
    """

    n_poses: int
    columns: tuple[str, ...]
    n_samples_total: int
    exact_limit: Any
    n_bins: int
    rows: np.ndarray
    values: np.ndarray | None = None
    vmin: np.ndarray | None = None
    vmax: np.ndarray | None = None
    counts: _Packed | None = None

    @property
    def params(self) -> dict[str, Any]:
        return {"n_poses": self.n_poses, "columns": list(self.columns),
                "n_samples_total": self.n_samples_total, "exact_limit": self.exact_limit,
                "n_bins": self.n_bins}

    @property
    def n_rows(self) -> int:
        """The number of sample rows it holds."""
        return int((self.rows[:, 1] - self.rows[:, 0]).sum())

    @property
    def nbytes(self) -> int:
        """The bytes of its arrays (a pickle adds about a kilobyte)."""
        return sum(0 if a is None else a.nbytes for a in
                   (self.rows, self.values, self.vmin, self.vmax, self.counts))


class _Counts:
    """One histogram set (histogram mode), held by one block scan at a time: per (pose,
    column) a window of ``W = 2 n_bins`` keys at exponent ``ex`` (``iw = 2**-ex``) from
    key ``k0``, the range this set has seen, and the counts ``hi * _UNIT + low`` (rows padded: bin ``W`` is a
    dump for the invalid values, and the row stride is an odd number of cache lines so
    that the histograms of one pose do not share cache sets). The range needs at most
    ``n_bins`` of the keys, so a window is moved only when the range grows by about half."""

    def __init__(self, P: int, C: int, n_bins: int, hi_dtype) -> None:
        self.W = W = 2 * n_bins
        stride = -(-(W + 1) // 32) * 32
        if (stride // 32) % 2 == 0:
            stride += 32
        self.hi = np.zeros((P, C, stride), hi_dtype)
        self.low = np.zeros((P, C, stride), np.uint16)
        self.pending = np.zeros(P, np.int64)
        self.ex = np.zeros((P, C), np.int64)
        self.k0 = np.zeros((P, C))
        self.iw = np.ones((P, C))
        self.has = np.zeros((P, C), bool)
        self.wmin = np.full((P, C), np.inf)
        self.wmax = np.full((P, C), -np.inf)
        self.tmp = np.empty(W, np.int64)
        self.bins = np.empty((0, P * C), np.uint16 if W < 2**16 - 1 else np.int32)

    def room(self, n: int) -> np.ndarray:
        """Work space for the bin indexes of a block of ``n`` samples."""
        if self.bins.shape[0] < n:
            self.bins = np.empty((n, self.bins.shape[1]), self.bins.dtype)
        return self.bins[:n]


class BlockScan:
    """One block being scanned (:meth:`PoseStats.scanner`): :meth:`rows` for consecutive
    row ranges as they are filled (each starting at a multiple of ``_RUN``, histogram
    mode), then :meth:`close` once."""

    def __init__(self, stats: PoseStats, block: np.ndarray, valid, start: int) -> None:
        P, C = stats.n_poses, len(stats.columns)
        n = block.shape[0]
        self._stats, self._block, self._start, self._n = stats, block, start, n
        self._has_valid = valid is not None
        self._valid = valid if valid is not None else stats._no_mask
        self._next = 0
        self._sum = BlockSummary(start, n, np.zeros(P, np.int64), np.zeros((P, C)),
                                 np.zeros((P, C)), np.zeros((P, C)), np.full((P, C), np.inf),
                                 np.full((P, C), -np.inf))
        self._sset = np.zeros(P, bool)
        if not stats.exact:
            self._xf, self._rs = _rows_view(block)
            if self._xf is None:
                raise ValueError("the block's sample rows must be contiguous (a C-contiguous "
                                 "array or a pose slice of one)")
            self._h = h = stats._checkout()
            self._bins = h.room(n)

    def rows(self, i0: int, i1: int) -> None:
        """Scan rows ``i0 .. i1`` (the next ones, now filled)."""
        if i0 != self._next or not i0 <= i1 <= self._n:
            raise ValueError(f"rows must be scanned in order: expected rows from {self._next}"
                             f" (of {self._n}), got {i0}..{i1}")
        st, s = self._stats, self._sum
        if not st.exact and i1 > i0:
            if i0 % _RUN:
                raise ValueError(f"a row range must start at a multiple of {_RUN}, got {i0}")
            h = self._h
            _hist_scan(self._xf, self._rs, i0, i1, st.n_poses, len(st.columns), self._valid,
                       self._has_valid, s.shift, self._sset, h.k0, h.iw, h.W, self._bins,
                       s.count, s.s1, s.s2, s.min, s.max)
        self._next = i1

    def compiled_rows(self) -> tuple | None:
        """For compiled callers that fill and scan the rows in one call: the first
        argument of :func:`scan_rows` (histogram mode; None in exact mode, where rows need
        nothing until :meth:`close`). The caller must scan every row once, in order, in
        ranges that start at multiples of :data:`RUN`, and then call :meth:`rows_done`."""
        st, s = self._stats, self._sum
        if st.exact:
            return None
        h = self._h
        return (self._xf, self._rs, st.n_poses, len(st.columns), self._valid,
                self._has_valid, s.shift, self._sset, h.k0, h.iw, h.W, self._bins, s.count,
                s.s1, s.s2, s.min, s.max)

    def rows_done(self) -> None:
        """All rows were scanned by a compiled caller (:meth:`compiled_rows`)."""
        if self._next != 0:
            raise ValueError("rows_done after rows() calls: use one or the other")
        self._next = self._n

    def close(self) -> BlockSummary:
        """Finish the block (all rows scanned): count it, return its summary."""
        if self._next != self._n:
            raise ValueError(f"rows {self._next}..{self._n} of the block were not scanned")
        st, s, n = self._stats, self._sum, self._n
        P, C = st.n_poses, len(st.columns)
        if n and st.exact:
            block = np.ascontiguousarray(self._block)
            ok = np.empty((n, P), bool)
            _local_shift(block.reshape(-1), P * C, n, P, C, self._valid, self._has_valid,
                         s.shift, self._sset)
            _block_sums(block, self._valid, self._has_valid, s.shift, ok, s.count, s.s1,
                        s.s2, s.min, s.max)
            rows = st._store[self._start:self._start + n]
            rows[...] = block
            if int(s.count.sum()) != n * P:
                rows[~ok] = np.inf
        elif n:
            h = self._h
            _hist_fit_count(self._xf, self._rs, self._bins, s.count, s.min, s.max, h.ex,
                            h.k0, h.iw, h.has, h.wmin, h.wmax, st.n_bins, h.W, h.hi, h.low,
                            h.tmp, h.pending)
        self._next = -1                              # closed
        with st._lock:
            st._scanned += 1
            st._filled.add(self._start, self._start + n)
        if not st.exact:
            st._checkin(self._h)
        return s


class PoseStats:
    """Streaming per-pose statistics over sample blocks, scanned by any threads.

    Parameters
    ----------
    n_poses : int
        Number of poses ``P`` (axis 1 of every block).
    columns : sequence of str
        Names of the ``C`` value columns (axis 2 of every block), e.g. ``dx_mm``.
    n_samples_total : int
        Number of samples that will be fed in all (an upper bound; feeding more raises).
        Chooses the quantile mode together with ``exact_limit``.
    exact_limit : int
        Exact quantiles while ``n_samples_total * n_poses <= exact_limit`` (memory
        ``8 * n_samples_total * n_poses * n_columns`` bytes), histograms above.
    n_bins : int
        Bins per (pose, column) histogram, at least 2. Memory per concurrent scan
        ``8 * n_poses * n_columns * n_bins`` bytes (12 if more than 2**31 - 1 samples),
        plus 2 bytes per value of the largest block it scans (the block's bin indexes; 4
        if ``n_bins >= 32767``), and ``4 * n_poses * n_bins`` while a result is computed
        (one column at a time; 8 beyond 2**31 - 1 samples). A :class:`PoseStats` that
        merges partials (:meth:`merge`) holds one merged set of
        ``4 * n_poses * n_columns * n_bins`` bytes (8 beyond 2**31 - 1 samples).

    See the module docstring for the two steps per block, validity, accuracy, the
    quantile error bound, determinism and the partials of other processes
    (:meth:`partial`, :meth:`merge`: a worker's :class:`PoseStats` must be made with the
    same parameters as the client's, :attr:`params`).
    """

    def __init__(self, n_poses: int, columns: Sequence[str], *, n_samples_total: int,
                 exact_limit: int = 200_000, n_bins: int = 4096) -> None:
        n_poses = int(n_poses)
        n_samples_total = int(n_samples_total)
        n_bins = int(n_bins)
        self.columns = [str(c) for c in columns]
        if n_poses < 1:
            raise ValueError(f"n_poses must be at least 1, got {n_poses}")
        if not self.columns:
            raise ValueError("columns must name at least one column, got none")
        if len(set(self.columns)) != len(self.columns):
            raise ValueError(f"columns must be distinct, got {self.columns}")
        if n_samples_total < 0:
            raise ValueError(f"n_samples_total must be >= 0, got {n_samples_total}")
        if n_bins < 2:
            raise ValueError(f"n_bins must be at least 2, got {n_bins}")
        P, C = n_poses, len(self.columns)
        self.n_poses = P
        self.n_samples_total = n_samples_total
        self.n_bins = n_bins
        self.exact_limit = exact_limit
        self.exact = n_samples_total * n_poses <= exact_limit
        self._rows = 0
        self._filled = _RowSet()             # rows whose values are in the quantile state
        self._n_merges = 0                   # partials merged (PoseStats.merge)
        self._acc: dict[str, np.ndarray] | None = None   # ... their merged counts
        # moments: count, shift K, compensated sums of (x - K) and (x - K)**2, min, max
        self._count = np.zeros(P, np.int64)
        self._shift = np.zeros((P, C))
        self._s1 = np.zeros((P, C))
        self._c1 = np.zeros((P, C))
        self._s2 = np.zeros((P, C))
        self._c2 = np.zeros((P, C))
        self._min = np.full((P, C), np.inf)
        self._max = np.full((P, C), -np.inf)
        self._no_mask = np.ones((1, 1), bool)
        self._lock = threading.Lock()
        self._scanned = 0                    # blocks scanned, for the merged-counts cache
        self._final: tuple | None = None      # the final grid, for a (scans, rows) state
        self._merged: tuple | None = None     # the merged counts of the last column asked
        if self.exact:
            # invalid sample-poses are stored as +inf so that they sort last
            self._store = _prefaulted((n_samples_total, P, C), np.float64)
        else:
            self._hi_dtype = (np.uint16 if n_samples_total < 2**31 - 1 else
                              np.uint32 if n_samples_total < 2**47 else np.uint64)
            self._counts: list[_Counts] = []     # every histogram set made
            self._idle: list[_Counts] = []       # ... and those no scan holds now

    # -- feeding ------------------------------------------------------------------------
    @property
    def n_seen(self) -> int:
        """Number of samples (rows of blocks) folded so far."""
        return self._rows

    def scanner(self, block: np.ndarray, valid: np.ndarray | None = None, *,
                start: int) -> BlockScan:
        """A :class:`BlockScan` of ``block`` ``(n_block_samples, n_poses, n_columns)``, sample
        rows ``start ..``, that may still be being filled: its rows are scanned as they are
        ready (:meth:`BlockScan.rows`, while they are in cache), and
        :meth:`BlockScan.close` gives the summary for :meth:`fold`. Thread-safe for
        distinct blocks. The block's sample rows must each be contiguous (a C-contiguous
        array or a pose slice of one).

        ``valid`` ``(n_block_samples, n_poses)`` bool marks the sample-poses to use; values
        that are not finite are left out as well.
        """
        P, C = self.n_poses, len(self.columns)
        if (not isinstance(block, np.ndarray) or block.dtype != np.float64 or block.ndim != 3
                or block.shape[1:] != (P, C)):
            raise ValueError(f"block must be a float64 array of shape (n_samples, {P}, {C}) "
                             f"(samples, poses, columns {self.columns}), got "
                             f"{getattr(block, 'shape', type(block).__name__)}")
        n = block.shape[0]
        start = int(start)
        if valid is not None:
            valid = np.ascontiguousarray(valid, dtype=bool)
            if valid.shape != (n, P):
                raise ValueError(f"valid must have shape ({n}, {P}) like the block's first "
                                 f"two axes, got {valid.shape}")
        if start < 0 or start + n > self.n_samples_total:
            raise ValueError(f"rows {start}..{start + n} fed, more than n_samples_total="
                             f"{self.n_samples_total}")
        return BlockScan(self, block, valid, start)

    def scan(self, block: np.ndarray, valid: np.ndarray | None = None, *,
             start: int) -> BlockSummary:
        """Scan one whole block (see :meth:`scanner`): its summary for :meth:`fold`, and
        (histogram mode) its values counted into a histogram set (exact mode:
        stored at their rows). Thread-safe for distinct blocks."""
        block = np.asarray(block, dtype=np.float64)
        if block.ndim == 3 and _rows_view(block)[0] is None:
            block = np.ascontiguousarray(block)
        sc = self.scanner(block, valid, start=start)
        sc.rows(0, block.shape[0])
        return sc.close()

    def _checkout(self) -> _Counts:
        """A histogram set for one block scan: an idle one, or a new one (there are as
        many as scans ever ran at once, whatever the threads)."""
        with self._lock:
            if self._idle:
                return self._idle.pop()
        counts = _Counts(self.n_poses, len(self.columns), self.n_bins, self._hi_dtype)
        with self._lock:
            self._counts.append(counts)
        return counts

    def _checkin(self, counts: _Counts) -> None:
        with self._lock:
            self._idle.append(counts)

    def fold(self, summary: BlockSummary) -> None:
        """Fold a block summary from :meth:`scan` into the moments, min and max; blocks
        must come strictly in row order (one thread)."""
        if summary.start != self._rows:
            raise ValueError(f"blocks must be folded in row order: expected the block "
                             f"starting at row {self._rows}, got {summary.start}")
        _fold_block(self._count, self._shift, self._s1, self._c1, self._s2, self._c2,
                    self._min, self._max, summary.count, summary.shift, summary.s1,
                    summary.s2, summary.min, summary.max)
        self._rows += summary.n

    @staticmethod
    def reduce_extremes(summaries: Sequence[BlockSummary]) -> tuple[BlockSummary, ...]:
        """For another process: ``summaries`` (consecutive, in row order) without their
        min and max, which come whole in one pair ``(min, max)`` ``(P, C)`` reduced in
        row order by the rule of :meth:`fold` (a value replaces the one held only if it
        is strictly smaller / larger, from blocks with values at that pose): 40 % fewer
        bytes. Returns ``(summaries with min and max None, min, max)`` for
        :meth:`fold_reduced`; folding them gives the bits of folding ``summaries``."""
        if not summaries:
            return (), None, None
        mn = np.full_like(summaries[0].min, np.inf)
        mx = np.full_like(summaries[0].max, -np.inf)
        for sm in summaries:
            has = (sm.count > 0)[:, None]
            np.copyto(mn, sm.min, where=has & (sm.min < mn))
            np.copyto(mx, sm.max, where=has & (sm.max > mx))
        return tuple(sm._replace(min=None, max=None) for sm in summaries), mn, mx

    def fold_reduced(self, summaries: Sequence[BlockSummary], mn: np.ndarray,
                     mx: np.ndarray) -> None:
        """Fold what :meth:`reduce_extremes` made of consecutive block summaries: the
        moments block by block, then their min and max (the same bits as :meth:`fold` of
        each summary)."""
        inf = np.full(self._min.shape, np.inf)
        ninf = np.full(self._max.shape, -np.inf)
        for sm in summaries:
            self.fold(sm._replace(min=inf, max=ninf))
        if summaries:
            self.fold_extremes(mn, mx)

    def fold_extremes(self, mn: np.ndarray, mx: np.ndarray) -> None:
        """Fold a min and max ``(P, C)`` of :meth:`reduce_extremes`, after the moments of
        the blocks they came from and before those of the blocks that follow."""
        np.copyto(self._min, mn, where=mn < self._min)
        np.copyto(self._max, mx, where=mx > self._max)

    def update(self, block: np.ndarray, valid: np.ndarray | None = None) -> None:
        """Scan and fold the next block (single-threaded use)."""
        self.fold(self.scan(block, valid, start=self._rows))

    # -- other processes: partials ------------------------------------------------------
    @property
    def params(self) -> dict[str, Any]:
        """The parameters this was made with: ``PoseStats(**stats.params)`` makes one whose
        :meth:`partial` this one can :meth:`merge` (the same quantile mode, grids and
        dtypes)."""
        return {"n_poses": self.n_poses, "columns": list(self.columns),
                "n_samples_total": self.n_samples_total, "exact_limit": self.exact_limit,
                "n_bins": self.n_bins}

    def partial(self) -> StatsPartial:
        """What the quantiles need of the rows scanned here (and of the partials merged
        here), compact and picklable, for :meth:`merge` into the :class:`PoseStats` of
        another process (:class:`StatsPartial`): in exact mode the stored rows with their
        ranges, in histogram mode all the histogram sets merged, exactly, into one on the
        grid of their own range (``O(n_poses * n_columns * n_bins)`` whatever the number of
        blocks). The block summaries are not in it: hand them over alongside, to be folded
        in row order. This one is left as it is (scanning can go on; a later partial holds
        these rows again). No scan may be running.

        The :class:`PoseStats` that makes it must have been made with the same parameters
        as the one that merges it (``PoseStats(**client.params)``): :meth:`merge` checks.
        """
        P, C = self.n_poses, len(self.columns)
        with self._lock:
            if not self.exact and len(self._idle) != len(self._counts):
                raise RuntimeError("partial() while blocks are being scanned: close every "
                                   "scan first")
            ranges = self._filled.ranges()
            sets = list(self._counts) if not self.exact else []
        rows = np.array(ranges, np.int64).reshape(-1, 2)
        meta = dict(n_poses=P, columns=tuple(self.columns),
                    n_samples_total=self.n_samples_total, exact_limit=self.exact_limit,
                    n_bins=self.n_bins, rows=rows)
        if self.exact:
            values = (np.concatenate([self._store[a:b] for a, b in ranges]) if ranges else
                      np.empty((0, P, C)))
            return StatsPartial(**meta, values=values)
        vmin = np.full((P, C), np.inf)
        vmax = np.full((P, C), -np.inf)
        for h in sets:                   # wmin/wmax are +-inf where a set has no values
            np.minimum(vmin, h.wmin, out=vmin)
            np.maximum(vmax, h.wmax, out=vmax)
        a = self._acc
        if a is not None:
            np.minimum(vmin, a["min"], out=vmin)
            np.maximum(vmax, a["max"], out=vmax)
        ef = np.zeros((P, C), np.int64)
        kf = np.zeros((P, C), np.int64)
        span = np.zeros((P, C), np.int64)
        _partial_grid(vmin, vmax, self.n_bins, ef, kf, span)
        flag = (span > 0).any(axis=1).astype(np.int64)      # poses with values
        off = np.concatenate([[0], np.cumsum(span.ravel())])
        flat = np.zeros(int(off[-1]), np.int64)
        kff = kf.astype(np.float64)
        big = self.n_samples_total >= 2**31 - 1
        for j in range(C):
            counts = np.zeros((1, P, self.n_bins), np.int64 if big else np.int32)
            cols = np.array([j], np.int64)
            for h in sets:
                _merge_counts(counts, cols, ef, kff, flag, h.ex, h.k0, h.iw, h.has, h.wmin,
                              h.wmax, h.hi, h.low)
            if a is not None and _acc_into(counts[0], j, ef, kff, flag, a["counts"], a["e"],
                                           a["k"], a["span"], a["has"]):
                raise AssertionError("merged counts outside their own range")  # never
            _pack_column(flat, off, span, j, counts[0])
        return StatsPartial(**meta, vmin=vmin, vmax=vmax, counts=_Packed.of(flat))

    def merge(self, partial: StatsPartial) -> None:
        """Add a :meth:`partial` of another :class:`PoseStats` (e.g. of a worker process,
        made with the same parameters: :attr:`params`) to the quantile state, exactly: in
        any order, for distinct sample rows (rows already here, scanned or merged, raise
        ``ValueError``: a partial cannot be merged twice). Memory stays
        ``O(n_poses * n_columns * n_bins)`` (histogram mode: the partials are added into one
        merged set) however many are merged. The partial's block summaries must be folded
        (:meth:`fold`, in row order) as well; a result then needs the rows merged and
        scanned here to be exactly the rows folded. Not thread-safe: one thread, like
        :meth:`fold`.

        The result is bitwise that of one :class:`PoseStats` that scanned every block."""
        if not isinstance(partial, StatsPartial):
            raise TypeError(f"merge takes a StatsPartial (PoseStats.partial()), got "
                            f"{type(partial).__name__}")
        mine, theirs = self.params, partial.params
        diff = [f"{k}={theirs[k]!r} (here {mine[k]!r})" for k in mine
                if theirs[k] != mine[k]]
        if diff:
            raise ValueError("the partial was made by a PoseStats with other parameters: "
                             + ", ".join(diff) + "; make the worker's PoseStats with the "
                             "same ones (PoseStats(**stats.params))")
        P, C, N = self.n_poses, len(self.columns), self.n_bins
        rows = np.asarray(partial.rows)
        if rows.ndim != 2 or rows.shape[1] != 2 or rows.dtype.kind not in "iu":
            raise ValueError(f"a partial's rows must be (k, 2) integers, got {rows.shape}")
        ranges = [(int(a), int(b)) for a, b in rows]
        last = 0
        for a, b in ranges:
            if not last <= a < b <= self.n_samples_total:
                raise ValueError(f"a partial's rows must be sorted, disjoint, non-empty "
                                 f"ranges within 0..{self.n_samples_total}, got {ranges}")
            last = b
        with self._lock:
            for a, b in ranges:
                if self._filled.overlaps(a, b):
                    raise ValueError(f"rows of {a}..{b} are already in these statistics "
                                     f"(a partial merged twice, or rows scanned here too)")
        n = sum(b - a for a, b in ranges)
        if self.exact:
            v = partial.values
            if (not isinstance(v, np.ndarray) or v.dtype != np.float64
                    or v.shape != (n, P, C)):
                raise ValueError(f"a partial's values must be float64 of shape ({n}, {P}, "
                                 f"{C}), got {getattr(v, 'shape', type(v).__name__)}")
            o = 0
            for a, b in ranges:
                self._store[a:b] = v[o:o + b - a]
                o += b - a
        else:
            vmin, vmax = partial.vmin, partial.vmax
            for name, x in (("vmin", vmin), ("vmax", vmax)):
                if (not isinstance(x, np.ndarray) or x.dtype != np.float64
                        or x.shape != (P, C)):
                    raise ValueError(f"a partial's {name} must be float64 of shape "
                                     f"({P}, {C})")
            has = vmin <= vmax
            if not (np.isfinite(vmin[has]).all() and np.isfinite(vmax[has]).all()
                    and (has == has[:, :1]).all()):
                raise ValueError("a partial's ranges must be finite, for every column of a "
                                 "pose or none")
            pe = np.zeros((P, C), np.int64)
            pk = np.zeros((P, C), np.int64)
            span = np.zeros((P, C), np.int64)
            _partial_grid(vmin, vmax, N, pe, pk, span)
            off = np.concatenate([[0], np.cumsum(span.ravel())])
            if not isinstance(partial.counts, _Packed) or partial.counts.n != off[-1]:
                raise ValueError(f"a partial's counts must be {int(off[-1])} bins for its "
                                 f"ranges")
            flat = partial.counts.counts()
            if self._acc is None:
                big = self.n_samples_total >= 2**31 - 1
                self._acc = {"counts": np.zeros((P, C, N), np.int64 if big else np.int32),
                             "e": np.zeros((P, C), np.int64),
                             "k": np.zeros((P, C), np.int64),
                             "span": np.zeros((P, C), np.int64),
                             "min": np.full((P, C), np.inf),
                             "max": np.full((P, C), -np.inf),
                             "has": np.zeros((P, C), bool),
                             "tmp": np.zeros(N, np.int64 if big else np.int32)}
            a = self._acc
            if _merge_partial(a["counts"], a["e"], a["k"], a["span"], a["min"], a["max"],
                              a["has"], flat, off, pe, pk, span, vmin, vmax, N, a["tmp"]):
                raise ValueError("a partial's counts do not fit its ranges")
        with self._lock:
            for a, b in ranges:
                self._filled.add(a, b)
            self._n_merges += 1

    def _check_filled(self) -> None:
        """With partials merged: the rows scanned or merged must be the rows folded."""
        if not self._n_merges:
            return
        held = self._filled.ranges()
        if held != ([(0, self._rows)] if self._rows else []):
            raise ValueError(f"the rows merged and scanned here, {held}, are not the rows "
                             f"folded, 0..{self._rows}: merge the partial of every block "
                             f"folded, and fold the summaries of every partial merged")

    # -- the final grid -----------------------------------------------------------------
    def _grid(self) -> tuple[np.ndarray, np.ndarray]:
        """Histogram mode: the final grid's bin widths and lower edges (P, C) (module
        docstring); cached until the next scan."""
        key = (self._scanned, self._rows, self._n_merges)
        if self._final is None or self._final[0] != key:
            P, C = self.n_poses, len(self.columns)
            ef = np.zeros((P, C), np.int64)
            kf = np.zeros((P, C))
            _final_grid(self._min, self._max, self._count, self.n_bins, ef, kf)
            w = np.ldexp(1.0, ef)
            self._final = (key, ef, kf, w, kf * w)
            self._merged = None
        return self._final[3], self._final[4]

    def _column_counts(self, j: int) -> np.ndarray:
        """Histogram mode: the merged counts (P, n_bins) of column ``j`` on the final
        grid (one column at a time: ``4 * n_poses * n_bins`` bytes); the last one is
        cached until the next scan."""
        self._grid()
        key, ef, kf = self._final[:3]
        if self._merged is not None and self._merged[:2] == (key, j):
            return self._merged[2]
        big = self.n_samples_total >= 2**31 - 1
        counts = np.zeros((1, self.n_poses, self.n_bins), np.int64 if big else np.int32)
        cols = np.array([j], np.int64)
        for h in list(self._counts):
            _merge_counts(counts, cols, ef, kf, self._count, h.ex, h.k0, h.iw, h.has,
                          h.wmin, h.wmax, h.hi, h.low)
        if self._acc is not None:
            self._check_filled()
            a = self._acc
            if _acc_into(counts[0], j, ef, kf, self._count, a["counts"], a["e"], a["k"],
                         a["span"], a["has"]):
                raise ValueError("the merged partials hold values outside the range of the "
                                 "folded block summaries: fold the summaries of every "
                                 "partial merged (and of no other rows)")
        self._merged = (key, j, counts[0])
        return counts[0]

    # -- results ------------------------------------------------------------------------
    def quantile_error_bound(self) -> dict[str, np.ndarray]:
        """Per column, ``(n_poses,)`` bound on the quantile error: 0 in exact mode, the
        final bin width in histogram mode (NaN for poses without values)."""
        out = {}
        w = None if self.exact else self._grid()[0]
        for j, c in enumerate(self.columns):
            b = np.zeros(self.n_poses) if self.exact else w[:, j].copy()
            b[self._count == 0] = np.nan
            out[c] = b
        return out

    def result(self) -> dict[str, np.ndarray]:
        """``{f"{col}_{stat}": (n_poses,) float64}`` for stat in :data:`STATS`, plus
        ``"count"`` (n_poses,) int64. May be called between blocks; feeding can go on."""
        n = self._count
        nf = n.astype(np.float64)
        has = n > 0
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            s1 = self._s1 + self._c1
            s2 = self._s2 + self._c2
            mean = self._shift + s1 / nf[:, None]
            m2 = np.maximum(s2 - s1 * (s1 / nf[:, None]), 0.0)
            std = np.sqrt(m2 / (nf[:, None] - 1.0))
        mean[~has] = np.nan
        std[n < 2] = np.nan
        vmin = np.where(has[:, None], self._min, np.nan)
        vmax = np.where(has[:, None], self._max, np.nan)
        qs = np.array(list(QUANTILES.values()))
        out: dict[str, np.ndarray] = {}
        for j, c in enumerate(self.columns):
            if self.exact:
                qv = self._exact_quantiles(j, qs)
            else:
                qv = self._hist_quantiles(j, qs, vmin[:, j], vmax[:, j])
            qv[:, ~has] = np.nan
            out[f"{c}_mean"] = mean[:, j].copy()
            out[f"{c}_std"] = std[:, j].copy()
            out[f"{c}_min"] = vmin[:, j].copy()
            out[f"{c}_max"] = vmax[:, j].copy()
            for k, name in enumerate(QUANTILES):
                out[f"{c}_{name}"] = qv[k]
        out["count"] = n.copy()
        return out

    def quantiles(self, qs: Sequence[float]) -> dict[str, np.ndarray]:
        """Any quantiles ``qs`` per column: ``{col: (len(qs), n_poses)}``, by the same
        rules (and error bound) as ``p50``/``p95``/``p99``; NaN for poses without values."""
        qs = np.asarray(qs, dtype=np.float64)
        has = self._count > 0
        out = {}
        for j, c in enumerate(self.columns):
            if self.exact:
                qv = self._exact_quantiles(j, qs)
            else:
                vmin = np.where(has, self._min[:, j], np.nan)
                vmax = np.where(has, self._max[:, j], np.nan)
                qv = self._hist_quantiles(j, qs, vmin, vmax)
            qv[:, ~has] = np.nan
            out[c] = qv
        return out

    def _exact_quantiles(self, j: int, qs: np.ndarray) -> np.ndarray:
        self._check_filled()
        rows, P = self._rows, self.n_poses
        if rows == 0:
            return np.full((len(qs), P), np.nan)
        x = np.array(self._store[:rows, :, j])          # (rows, P), invalid = +inf
        n = self._count
        if np.all(n == rows):
            return np.quantile(x, qs, axis=0, overwrite_input=True)
        # numpy's linear method, per pose with its own count (invalid values sort last)
        nn = np.maximum(n, 1)[None, :]
        h = (nn - 1) * qs[:, None]                        # (Q, P) virtual indexes
        prev = np.floor(h)
        nxt = prev + 1.0
        top = h >= nn - 1
        prev = np.where(top, nn - 1, prev).astype(np.intp)
        nxt = np.where(top, nn - 1, nxt).astype(np.intp)
        gamma = h - prev
        x.partition(np.unique(np.concatenate([prev.ravel(), nxt.ravel()])), axis=0)
        a = np.take_along_axis(x, prev, axis=0)
        b = np.take_along_axis(x, nxt, axis=0)
        return _lerp(a, b, gamma)

    def _hist_quantiles(self, j: int, qs: np.ndarray, vmin: np.ndarray,
                        vmax: np.ndarray) -> np.ndarray:
        n = self._count
        width, edge = self._grid()
        counts = self._column_counts(j)
        nn = np.maximum(n, 1)
        h = (nn - 1)[None, :] * qs[:, None]
        f = np.floor(h)
        g = h - f
        k1 = f.astype(np.int64)
        k2 = np.minimum(k1 + 1, nn[None, :] - 1)
        e12 = np.full((2 * k1.shape[0], k1.shape[1]), np.nan)
        lo, w = np.ascontiguousarray(edge[:, j]), np.ascontiguousarray(width[:, j])
        vmn, vmx = np.ascontiguousarray(vmin), np.ascontiguousarray(vmax)
        _order_stats(counts, np.concatenate([k1, k2]), lo, w, vmn, vmx, n, e12)
        e1, e2 = e12[:k1.shape[0]], e12[k1.shape[0]:]
        est = e1 + g * (e2 - e1)
        with np.errstate(invalid="ignore"):
            return np.clip(est, vmin[None, :], vmax[None, :])


def _binom_ppf():
    """``scipy.stats.binom.ppf`` for levels strictly between 0 and 1: the ufunc it calls
    there (``scipy.special``), as scipy.stats costs about 0.5 s to import; scipy.stats
    itself where scipy has no such ufunc."""
    try:
        from scipy.special._ufuncs import _binom_ppf as ppf
    except ImportError:                          # pragma: no cover - another scipy
        from scipy.stats import binom

        return binom.ppf
    return ppf


def quantile_interval(stats, q: float, n: int, columns: Sequence[str],
                      confidence: float = 0.95) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Distribution-free confidence interval of the ``q`` quantile from ``n`` samples.

    The interval between the order statistics of ranks ``l`` and ``u`` with
    ``P(l <= B < u) >= confidence``, ``B ~ Binomial(n, q)``; read from ``stats`` (a
    :class:`PoseStats`) as the quantiles at levels
    ``(l - 1) / (n - 1)`` and ``(u - 1) / (n - 1)``.  Returns ``{col: (low, high)}``,
    each (n_poses,).
    """
    if n < 2:
        nan = np.full(stats.quantiles([q])[columns[0]].shape[1], np.nan)
        return {c: (nan, nan) for c in columns}
    a = (1.0 - confidence) / 2.0
    ppf = _binom_ppf()
    lo_rank = max(int(ppf(a, n, q)), 1)
    hi_rank = min(int(ppf(1.0 - a, n, q)) + 1, n)
    levels = [(lo_rank - 1) / (n - 1), (hi_rank - 1) / (n - 1)]
    qv = stats.quantiles(levels)
    return {c: (qv[c][0], qv[c][1]) for c in columns}


# -- along the trajectory -----------------------------------------------------------------
def trajectory_extremes(result: dict[str, np.ndarray], t_s: np.ndarray | None,
                        columns: Sequence[str]) -> dict[str, dict[str, dict[str, Any]]]:
    """The extreme over poses of every per-pose statistic (``trajectory_max`` of run.json).

    Returns ``{column: {stat: {"value": v, "pose": i, "t_s": t}}}`` for stat in
    :data:`STATS`: the largest per-pose value, for ``min`` the smallest, ignoring NaN; on a
    tie the first pose. ``pose`` is the 0-based pose index, ``t_s`` its time (``None``
    where ``t_s`` is None). A statistic that is NaN at every pose gives all three ``None``.
    Values are plain Python ``float``/``int`` (JSON-ready).
    """
    t = None if t_s is None else np.asarray(t_s, dtype=np.float64).reshape(-1)
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for c in columns:
        per: dict[str, dict[str, Any]] = {}
        for stat in STATS:
            key = f"{c}_{stat}"
            if key not in result:
                raise KeyError(f"result has no statistic {key!r}; expected the output of "
                               "PoseStats.result() for these columns")
            v = np.asarray(result[key], dtype=np.float64).reshape(-1)
            if t is not None and t.shape != v.shape:
                raise ValueError(f"t_s must have one time per pose, shape {v.shape}, "
                                 f"got {t.shape}")
            if v.size == 0 or np.isnan(v).all():
                per[stat] = {"value": None, "pose": None, "t_s": None}
                continue
            i = int(np.nanargmin(v) if stat == "min" else np.nanargmax(v))
            per[stat] = {"value": float(v[i]), "pose": i,
                         "t_s": None if t is None else float(t[i])}
        out[c] = per
    return out
