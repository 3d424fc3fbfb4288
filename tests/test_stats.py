"""Streaming per-pose statistics (screwerr.statistics.streaming)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from screwerr.statistics.streaming import QUANTILES, STATS, PoseStats, trajectory_extremes

COLS = ["dx_mm", "dpos_mm", "rz_rad"]


def feed(data, block, valid=None, **kw):
    """PoseStats over ``data`` (n, P, C) fed in blocks of ``block`` samples."""
    n, P, C = data.shape
    s = PoseStats(P, COLS[:C], n_samples_total=n, **kw)
    for i in range(0, n, block):
        s.update(data[i:i + block], None if valid is None else valid[i:i + block])
    return s


def make_data(n=3500, P=5, C=3, seed=0):
    rng = np.random.default_rng(seed)
    scale = np.array([0.02, 0.05, 1e-4])[:C]
    offset = np.array([0.3, -1.0, 2e-3])[:C]
    pose_gain = np.linspace(0.5, 2.0, P)[None, :, None]
    return offset + pose_gain * scale * rng.standard_normal((n, P, C))


def accurate_mean_std(v):
    """Two-pass mean and ddof=1 std with exactly rounded sums (math.fsum)."""
    v = np.asarray(v, dtype=np.float64)
    m = math.fsum(v) / v.size
    d = v - m
    m = m + math.fsum(d) / v.size
    d = v - m
    return m, math.sqrt(math.fsum(d * d) / (v.size - 1))


# -- exact mode -----------------------------------------------------------------------------
def test_exact_mode_equals_numpy_on_concatenated_data():
    x = make_data()
    s = feed(x, 1000)                      # 3 full blocks and a last one of 500
    assert s.exact
    r = s.result()
    assert set(r) == {f"{c}_{st}" for c in COLS for st in STATS} | {"count"}
    np.testing.assert_array_equal(r["count"], np.full(5, 3500))
    assert r["count"].dtype == np.int64
    for j, c in enumerate(COLS):
        v = x[:, :, j]
        np.testing.assert_allclose(r[f"{c}_mean"], v.mean(axis=0), rtol=1e-14, atol=0)
        np.testing.assert_allclose(r[f"{c}_std"], v.std(axis=0, ddof=1), rtol=1e-14, atol=0)
        for p in range(5):
            m, sd = accurate_mean_std(v[:, p])
            assert r[f"{c}_mean"][p] == pytest.approx(m, rel=1e-15, abs=0)
            assert r[f"{c}_std"][p] == pytest.approx(sd, rel=1e-15, abs=0)
        np.testing.assert_array_equal(r[f"{c}_min"], v.min(axis=0))
        np.testing.assert_array_equal(r[f"{c}_max"], v.max(axis=0))
        for name, q in QUANTILES.items():
            np.testing.assert_array_equal(r[f"{c}_{name}"], np.quantile(v, q, axis=0))
        for st in STATS:
            assert r[f"{c}_{st}"].shape == (5,) and r[f"{c}_{st}"].dtype == np.float64


def test_valid_mask_excludes_and_counts_per_pose():
    rng = np.random.default_rng(3)
    x = make_data(n=2500, P=6)
    valid = rng.random((2500, 6)) > 0.2
    valid[:, 4] = False                    # a pose that never has a value
    valid[:, 5] = False
    valid[1700, 5] = True                  # and one with a single value
    x_dirty = x.copy()
    x_dirty[~valid] = 1e30                 # invalid entries must not leak into anything
    s = feed(x_dirty, 1000, valid)
    r = s.result()
    np.testing.assert_array_equal(r["count"], valid.sum(axis=0))
    for j, c in enumerate(COLS):
        for p in range(4):
            v = x[valid[:, p], p, j]
            assert r[f"{c}_mean"][p] == pytest.approx(v.mean(), rel=1e-14, abs=0)
            assert r[f"{c}_std"][p] == pytest.approx(v.std(ddof=1), rel=1e-14, abs=0)
            assert r[f"{c}_min"][p] == v.min() and r[f"{c}_max"][p] == v.max()
            for name, q in QUANTILES.items():
                assert r[f"{c}_{name}"][p] == np.quantile(v, q)      # bit for bit
        for st in STATS:                                             # count 0: all NaN
            assert np.isnan(r[f"{c}_{st}"][4])
        one = x[1700, 5, j]                                          # count 1
        assert np.isnan(r[f"{c}_std"][5])
        for st in ("mean", "min", "max", "p50", "p95", "p99"):
            assert r[f"{c}_{st}"][5] == one


def test_exact_quantiles_with_uneven_counts_match_numpy_bitwise():
    rng = np.random.default_rng(11)
    x = rng.standard_normal((997, 40, 1))
    valid = rng.random((997, 40)) < np.linspace(0.05, 1.0, 40)[None, :]
    s = PoseStats(40, ["dx_mm"], n_samples_total=997)
    s.update(x[:500], valid[:500])
    s.update(x[500:], valid[500:])
    r = s.result()
    for p in range(40):
        v = x[valid[:, p], p, 0]
        for name, q in QUANTILES.items():
            assert r[f"dx_mm_{name}"][p] == np.quantile(v, q)


def test_non_finite_values_make_the_sample_pose_invalid():
    x = make_data(n=300, P=3)
    x[10, 1, 0] = np.nan
    x[20, 1, 2] = np.inf
    x[30, 2, 1] = -np.inf
    r = feed(x, 100).result()
    np.testing.assert_array_equal(r["count"], [300, 298, 299])
    keep = np.ones(300, bool)
    keep[[10, 20]] = False
    for j, c in enumerate(COLS):                    # all columns of the sample-pose go
        v = x[keep, 1, j]
        assert r[f"{c}_mean"][1] == pytest.approx(v.mean(), rel=1e-14)
        assert r[f"{c}_max"][1] == v.max() and r[f"{c}_p99"][1] == np.quantile(v, 0.99)
        assert np.isfinite(r[f"{c}_std"]).all()


def test_no_data_gives_nan_and_zero_counts():
    s = PoseStats(2, COLS, n_samples_total=10)
    r = s.result()
    np.testing.assert_array_equal(r["count"], [0, 0])
    assert all(np.isnan(r[f"{c}_{st}"]).all() for c in COLS for st in STATS)
    h = PoseStats(2, COLS, n_samples_total=10, exact_limit=0)
    assert all(np.isnan(h.result()[f"{c}_{st}"]).all() for c in COLS for st in STATS)


# -- numerics -------------------------------------------------------------------------------
@pytest.mark.parametrize("offset, sigma", [(1e-6, 1e-13), (1e3, 1e-6), (-2.5e-6, 3e-12)])
def test_moments_are_robust_for_tiny_spread_around_a_large_mean(offset, sigma):
    rng = np.random.default_rng(5)
    x = offset + sigma * rng.standard_normal((20_000, 2, 1))
    r = feed(x, 1000).result()
    for p in range(2):
        m, sd = accurate_mean_std(x[:, p, 0])
        assert r["dx_mm_mean"][p] == pytest.approx(m, rel=1e-15, abs=0)
        assert r["dx_mm_std"][p] == pytest.approx(sd, rel=1e-14, abs=0)
    # the textbook one-pass formula loses everything here; the test would catch it
    v = x[:, 0, 0]
    naive = math.sqrt(max((np.sum(v * v) - np.sum(v) ** 2 / v.size) / (v.size - 1), 0.0))
    assert abs(naive - accurate_mean_std(v)[1]) > 1e-6 * accurate_mean_std(v)[1]


def test_block_split_changes_moments_only_by_rounding_and_quantiles_not_at_all():
    x = make_data(n=8000, P=4, seed=9)
    a = feed(x, 1000).result()
    b = feed(x, 2000).result()
    for key in a:
        if key.endswith(("_mean", "_std")):
            np.testing.assert_allclose(a[key], b[key], rtol=1e-15, atol=0, err_msg=key)
        else:                                           # min, max, quantiles, count
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)


@pytest.mark.parametrize("exact_limit", [2_000_000, 0])
def test_same_blocks_same_order_give_bitwise_the_same_result(exact_limit):
    rng = np.random.default_rng(2)
    x = make_data(n=3000, P=7, seed=4)
    valid = rng.random((3000, 7)) > 0.1
    a = feed(x, 1000, valid, exact_limit=exact_limit).result()
    b = feed(x.copy(), 1000, valid.copy(), exact_limit=exact_limit).result()
    for key in a:
        assert a[key].tobytes() == b[key].tobytes(), key


# -- histogram mode -------------------------------------------------------------------------
def _check_hist_against_numpy(s, x, valid=None):
    r = s.result()
    bound = s.quantile_error_bound()
    P = x.shape[1]
    for j, c in enumerate(s.columns):
        for p in range(P):
            v = x[:, p, j] if valid is None else x[valid[:, p], p, j]
            w = bound[c][p]
            assert 0 < w
            assert r[f"{c}_min"][p] == v.min() and r[f"{c}_max"][p] == v.max()
            assert r[f"{c}_mean"][p] == pytest.approx(v.mean(), rel=1e-13)
            assert r[f"{c}_std"][p] == pytest.approx(v.std(ddof=1), rel=1e-13)
            for name, q in QUANTILES.items():
                err = abs(r[f"{c}_{name}"][p] - np.quantile(v, q))
                assert err <= w * (1 + 1e-9), (c, p, name, err, w)
    return r, bound


def test_histogram_quantiles_within_one_bin_width_of_numpy():
    rng = np.random.default_rng(0)
    n, P = 200_000, 3
    x = rng.standard_normal((n, P, 2)) * np.array([0.01, 2e-5]) + np.array([0.1, -1e-4])
    s = feed(x, 10_000, exact_limit=1000)
    assert not s.exact
    r, bound = _check_hist_against_numpy(s, x)
    # the bound is tight enough to matter: a few thousandths of a standard deviation
    for j, c in enumerate(s.columns):
        assert (bound[c] < 5e-3 * x[:, :, j].std(axis=0)).all()


def test_histogram_range_grows_on_both_sides_with_a_mask():
    rng = np.random.default_rng(1)
    n, P = 12_000, 4
    x = rng.standard_normal((n, P, 3))
    x[:1000] *= 1e-3                         # first block narrow: later blocks force doublings
    x[6000:7000, :, 0] += 50.0               # far out upwards ...
    x[9000:10000, :, 1] -= 1e4               # ... and downwards
    x[:, :, 2] = 0.0                         # a constant column stays exact
    valid = rng.random((n, P)) > 0.3
    s = feed(x, 1000, valid, exact_limit=0, n_bins=256)
    r = s.result()
    bound = s.quantile_error_bound()
    for j, c in enumerate(s.columns[:2]):
        for p in range(P):
            v = x[valid[:, p], p, j]
            for name, q in QUANTILES.items():
                assert abs(r[f"{c}_{name}"][p] - np.quantile(v, q)) <= bound[c][p] * (1 + 1e-9)
            width, edge = s._grid()
            lo, w = edge[p, j], width[p, j]
            assert lo <= v.min() and v.max() < lo + 256 * w
            assert w <= 2 * (v.max() - v.min()) / 255      # the final grid fits the range
    for name in QUANTILES:
        np.testing.assert_array_equal(r[f"rz_rad_{name}"], 0.0)
    np.testing.assert_array_equal(r["count"], valid.sum(axis=0))


def test_histogram_memory_does_not_grow_with_the_sample_count():
    small = PoseStats(5, COLS, n_samples_total=10_000, exact_limit=0)
    big = PoseStats(5, COLS, n_samples_total=10**9, exact_limit=0)
    block = np.random.default_rng(0).standard_normal((1000, 5, 3))
    for s in (small, big):
        s.update(block)
        assert s._column_counts(2).shape == (5, 4096)        # (poses, bins), a column
        (counts,) = s._counts                           # one scan at a time: one set
        assert counts.hi.shape[:2] == counts.low.shape[:2] == (5, 3)
    assert small._counts[0].low.shape == big._counts[0].low.shape
    assert not hasattr(big, "_store")
    exact = PoseStats(5, COLS, n_samples_total=1000)
    assert exact.exact and exact._store.shape == (1000, 5, 3)


def test_exact_limit_chooses_the_mode():
    assert PoseStats(4, COLS, n_samples_total=500, exact_limit=2000).exact
    assert not PoseStats(4, COLS, n_samples_total=501, exact_limit=2000).exact


# -- input checks ---------------------------------------------------------------------------
def test_bad_shapes_and_overfeeding_are_rejected():
    s = PoseStats(3, COLS, n_samples_total=10)
    with pytest.raises(ValueError, match=r"shape \(n_samples, 3, 3\).*got \(4, 2, 3\)"):
        s.update(np.zeros((4, 2, 3)))
    with pytest.raises(ValueError, match=r"valid must have shape \(4, 3\)"):
        s.update(np.zeros((4, 3, 3)), np.ones((4, 2), bool))
    s.update(np.zeros((8, 3, 3)))
    with pytest.raises(ValueError, match="more than n_samples_total=10"):
        s.update(np.zeros((3, 3, 3)))
    with pytest.raises(ValueError, match="n_bins"):
        PoseStats(3, COLS, n_samples_total=10, n_bins=1)


# -- trajectory extremes --------------------------------------------------------------------
def test_trajectory_extremes_max_min_rule_nan_and_ties():
    res = {f"{c}_{st}": np.array([1.0, 3.0, np.nan, 3.0]) for c in COLS for st in STATS}
    res["dx_mm_min"] = np.array([-1.0, -5.0, np.nan, -5.0])
    res["rz_rad_p99"] = np.full(4, np.nan)
    t_s = np.array([0.0, 0.5, 1.0, 1.5])
    ext = trajectory_extremes(res, t_s, COLS)
    assert set(ext) == set(COLS) and all(set(ext[c]) == set(STATS) for c in COLS)
    assert ext["dpos_mm"]["p99"] == {"value": 3.0, "pose": 1, "t_s": 0.5}   # first of a tie
    assert ext["dx_mm"]["min"] == {"value": -5.0, "pose": 1, "t_s": 0.5}    # the smallest
    assert ext["rz_rad"]["p99"] == {"value": None, "pose": None, "t_s": None}
    assert type(ext["dx_mm"]["max"]["value"]) is float
    assert type(ext["dx_mm"]["max"]["pose"]) is int
    json.dumps(ext, allow_nan=False)


def test_trajectory_extremes_of_a_real_result():
    x = make_data(n=500, P=6)
    r = feed(x, 100).result()
    t_s = np.linspace(0, 1, 6)
    ext = trajectory_extremes(r, t_s, COLS)
    for j, c in enumerate(COLS):
        p = int(np.argmax(x[:, :, j].max(axis=0)))
        assert ext[c]["max"] == {"value": x[:, :, j].max(), "pose": p, "t_s": t_s[p]}
        p = int(np.argmin(x[:, :, j].min(axis=0)))
        assert ext[c]["min"]["value"] == x[:, :, j].min() and ext[c]["min"]["pose"] == p
        assert ext[c]["std"]["value"] == np.max(r[f"{c}_std"])
    assert trajectory_extremes(r, None, COLS)["dx_mm"]["mean"]["t_s"] is None


def test_scans_on_any_threads_in_any_order_are_bitwise_one_sequential_update():
    """Blocks scanned on several threads, in shuffled order and with different block
    assignments, then folded in row order: bitwise the single-threaded result."""
    import threading

    rng = np.random.default_rng(5)
    x = rng.standard_normal((2400, 7, 3)) * np.array([1e-3, 2.0, 1e-6]) + 0.5
    x[1200:1500, :, 1] *= 40.0                      # a later block widens the range
    valid = rng.random((2400, 7)) < 0.9
    edges = list(range(0, 2401, 300))
    for limit in (10**9, 0):
        one = PoseStats(7, COLS, n_samples_total=2400, exact_limit=limit, n_bins=128)
        for a, b in zip(edges[:-1], edges[1:]):
            one.update(x[a:b], valid[a:b])
        ref = one.result()
        for workers, seed in ((2, 0), (3, 1), (5, 2)):
            many = PoseStats(7, COLS, n_samples_total=2400, exact_limit=limit, n_bins=128)
            order = np.random.default_rng(seed).permutation(len(edges) - 1)
            summaries = {}
            done = threading.Barrier(workers)      # all alive at once: distinct threads

            def work(mine):
                for k in mine:
                    a, b = edges[k], edges[k + 1]
                    summaries[k] = many.scan(x[a:b], valid[a:b], start=a)
                done.wait()

            threads = [threading.Thread(target=work, args=(order[t::workers],))
                       for t in range(workers)]
            for t in threads:
                t.start()
            for t in threads:
                t.join()
            for k in range(len(edges) - 1):
                many.fold(summaries[k])
            if not many.exact:
                assert len(many._counts) <= workers       # one set per concurrent scan
            got = many.result()
            for key in ref:
                assert got[key].tobytes() == ref[key].tobytes(), (limit, workers, key)
            assert many.quantiles([0.1, 0.9])["dx_mm"].tobytes() == \
                one.quantiles([0.1, 0.9])["dx_mm"].tobytes()


def test_folding_out_of_row_order_is_refused():
    s = PoseStats(2, COLS, n_samples_total=100, exact_limit=0)
    first = s.scan(np.zeros((10, 2, 3)), start=0)
    second = s.scan(np.ones((10, 2, 3)), start=10)
    with pytest.raises(ValueError, match="row order: expected the block starting at row 0"):
        s.fold(second)
    s.fold(first)
    s.fold(second)
    assert s.n_seen == 20


# -- bitwise against a slow reference -------------------------------------------------------
class SlowPoseStats:
    """Plain-numpy statement of the module docstring's rules, to compare bit for bit:
    validity; per block and pose the shift ``k`` = mean of the valid values of its first
    run of 128 samples with any; the sums of ``x - k`` and ``(x - k)**2`` in sample order
    in runs of 128 samples, the run partials summed in order; carried to the shift ``K`` of
    the pose's first block with values and added with TwoSum; the final histogram counted
    directly on the lattice grid of the full range; the quantile estimate of the
    docstring."""

    RUN = 128

    def __init__(self, P, C, n_bins, exact):
        self.P, self.C, self.N, self.exact = P, C, n_bins, exact
        self.count = np.zeros(P, np.int64)
        self.shift = np.zeros((P, C))
        self.s1, self.c1, self.s2, self.c2 = (np.zeros((P, C)) for _ in range(4))
        self.mn, self.mx = np.full((P, C), np.inf), np.full((P, C), -np.inf)
        self.values = []

    @staticmethod
    def _ordered_sum(parts):
        """0.0 + parts[0] + parts[1] + ... along axis 0, strictly in order."""
        zero = np.zeros((1,) + parts.shape[1:])
        return np.cumsum(np.concatenate([zero, parts]), axis=0)[-1]

    def _local_shift(self, x, ok):
        k = np.zeros((self.P, self.C))
        for p in range(self.P):
            for i0 in range(0, len(x), self.RUN):
                sel = ok[i0:i0 + self.RUN, p]
                if sel.any():
                    k[p] = self._ordered_sum(x[i0:i0 + self.RUN, p][sel]) / sel.sum()
                    break
        return k

    def _block_sums(self, x, ok, shift):
        # invalid entries add +0.0: a no-op on partials that start at +0.0 (never -0.0)
        with np.errstate(invalid="ignore", over="ignore"):
            d = np.where(ok[:, :, None], x - shift, 0.0)
            t1 = [self._ordered_sum(d[i:i + self.RUN]) for i in range(0, len(x), self.RUN)]
            t2 = [self._ordered_sum(d[i:i + self.RUN] ** 2) for i in range(0, len(x), self.RUN)]
        return self._ordered_sum(np.array(t1)), self._ordered_sum(np.array(t2))

    @staticmethod
    def _first_extreme(v, fn):
        """min/max, on a tie the first in sample order (like ``if x < m: m = x``)."""
        m = fn(v, axis=0)
        first = np.argmax(v == m[None], axis=0)
        return np.take_along_axis(v, first[None], axis=0)[0]

    def update(self, x, valid=None):
        x = np.asarray(x, dtype=np.float64)
        ok = np.isfinite(x).all(axis=2)
        if valid is not None:
            ok &= valid
        cnt = ok.sum(axis=0).astype(np.int64)
        k = self._local_shift(x, ok)
        s1, s2 = self._block_sums(x, ok, k)
        new = (self.count == 0) & (cnt > 0)
        self.shift[new] = k[new] + s1[new] / cnt[new, None]
        has = cnt > 0
        nf = cnt.astype(np.float64)[:, None]
        d = k - self.shift
        with np.errstate(over="ignore", invalid="ignore"):   # a square may overflow
            x1 = s1 + nf * d
            x2 = (s2 + (2.0 * d) * s1) + (nf * d) * d
        self.count += cnt
        for acc, comp, v in ((self.s1, self.c1, x1), (self.s2, self.c2, x2)):
            t = acc + v
            z = t - acc
            comp[...] = np.where(has[:, None], comp + ((acc - (t - z)) + (v - z)), comp)
            acc[...] = np.where(has[:, None], t, acc)
        bmn = self._first_extreme(np.where(ok[:, :, None], x, np.inf), np.min)
        bmx = self._first_extreme(np.where(ok[:, :, None], x, -np.inf), np.max)
        self.mn = np.where(bmn < self.mn, bmn, self.mn)
        self.mx = np.where(bmx > self.mx, bmx, self.mx)
        self.values.append(np.where(ok[:, :, None], x, np.nan))

    def grid(self, p, c):
        """Exponent and first key of the final grid of (pose, column): the range's
        lattice exponent (module docstring), found here by a plain upward search."""
        lo, hi, N = self.mn[p, c], self.mx[p, c], self.N
        m = max(abs(lo), abs(hi))
        e = max(-1000, math.frexp(m)[1] - 40) if m > 0 else -1000
        while math.floor(hi * 2.0**-e) - math.floor(lo * 2.0**-e) > N - 1:
            e += 1
        return e, math.floor(lo * 2.0**-e)

    def result(self, columns):
        n = self.count
        nf = n.astype(np.float64)
        out = {"count": n.copy()}
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            s1, s2 = self.s1 + self.c1, self.s2 + self.c2
            mean = self.shift + s1 / nf[:, None]
            std = np.sqrt(np.maximum(s2 - s1 * (s1 / nf[:, None]), 0.0) / (nf[:, None] - 1.0))
        for j, col in enumerate(columns):
            out[f"{col}_mean"] = np.where(n > 0, mean[:, j], np.nan)
            out[f"{col}_std"] = np.where(n > 1, std[:, j], np.nan)
            out[f"{col}_min"] = np.where(n > 0, self.mn[:, j], np.nan)
            out[f"{col}_max"] = np.where(n > 0, self.mx[:, j], np.nan)
            for name, q in QUANTILES.items():
                out[f"{col}_{name}"] = np.array([self._quantile(p, j, q) for p in range(self.P)])
        return out

    def width(self, p, j):
        return 2.0 ** self.grid(p, j)[0] if self.count[p] else np.nan

    def _quantile(self, p, j, q):
        n = int(self.count[p])
        if n == 0:
            return np.nan
        v = np.concatenate([b[:, p, j] for b in self.values])
        v = v[~np.isnan(v)]
        if self.exact:
            return np.quantile(v, q)
        e, k0 = self.grid(p, j)
        keys = np.array([math.floor(t * 2.0**-e) for t in v]) - k0
        assert keys.min() >= 0 and keys.max() < self.N
        counts = np.bincount(keys.astype(np.int64), minlength=self.N)
        cum = np.cumsum(counts)
        vmin, vmax, w = self.mn[p, j], self.mx[p, j], 2.0**e
        lo = k0 * w

        def order_stat(k):
            b = min(int(np.searchsorted(cum, k, side="right")), self.N - 1)
            before = int(cum[b - 1]) if b > 0 else 0
            est = lo + w * (b + (k - before + 0.5) / max(int(counts[b]), 1))
            return vmax if k == n - 1 else (vmin if k == 0 else est)

        h = (n - 1) * q
        f = math.floor(h)
        e1, e2 = order_stat(f), order_stat(min(f + 1, n - 1))
        return np.clip(e1 + (h - f) * (e2 - e1), vmin, vmax)


def _reference_case(kind, rng):
    """(data, valid, block sizes, n_bins) of one kind of awkward input."""
    P, C, sizes, n_bins, valid = 5, 3, [300, 300, 300, 150], 64, None
    n = sum(sizes)
    z = rng.standard_normal((n, P, C))
    if kind == "mask_nan_inf":
        x = z * np.array([1e-2, 3.0, 1e-5]) + np.array([0.3, -1.0, 2e-3])
        valid = rng.random((n, P)) < 0.85
        valid[:, 3] = False                       # a pose without values
        valid[:400, 4] = False                    # ... and one that starts late
        valid[:, 2] = False
        valid[[350, 777], 2] = True               # ... and one with two values
        x[rng.random((n, P, C)) < 0.005] = np.nan
        x[rng.random((n, P, C)) < 0.002] = -np.inf
    elif kind == "nan_inf_no_mask":               # the optimistic runs must fall back
        x = z * np.array([1e-2, 3.0, 1e-5]) + np.array([0.3, -1.0, 2e-3])
        x[rng.random((n, P, C)) < 0.002] = np.nan
        x[rng.random((n, P, C)) < 0.001] = np.inf
        x[rng.random((n, P, C)) < 0.001] = -np.inf
        x[:, 3] = np.nan                          # a pose without values
        x[5, 1, 1] = 1e200                        # finite, but its square overflows
    elif kind == "doublings":                     # later blocks overflow the grid, both sides
        g = np.repeat([1e-3, 1.0, 30.0, 1e3], sizes)[:, None, None]
        x = z * g
        x[600:900, :, 1] -= 5e4
        x[:, 2, 2] = 7.0                          # a constant column
    elif kind == "tiny_offset":
        x = 1e3 + 1e-9 * z
        x[:, :, 1] = -2.5e-6 + 3e-12 * z[:, :, 1]
    elif kind == "signed_zeros_ties":
        x = np.round(z * 4) / 8                   # ties, values on bin edges
        x[:, :, 2] = np.abs(x[:, :, 2])           # min a zero: +0.0 or -0.0 comes first
        x[rng.random((n, P, C)) < 0.3] = -0.0
    elif kind == "huge_blocks":                   # more than 2**16 samples per block/pose
        P, C, sizes, n_bins = 2, 1, [70_000, 40_000, 40_000], 4096
        x = rng.standard_normal((150_000, P, C)) * 1e-3 + 1.0
    else:
        raise ValueError(kind)
    return x, valid, sizes, n_bins


@pytest.mark.parametrize("exact_limit", [10**12, 0])
@pytest.mark.parametrize("kind", ["mask_nan_inf", "nan_inf_no_mask", "doublings", "tiny_offset",
                                  "signed_zeros_ties", "huge_blocks"])
def test_bitwise_equal_to_the_slow_reference(kind, exact_limit):
    if kind == "huge_blocks" and exact_limit:
        pytest.skip("histogram mode only")
    x, valid, sizes, n_bins = _reference_case(kind, np.random.default_rng(7))
    n, P, C = x.shape
    cols = COLS[:C]
    s = PoseStats(P, cols, n_samples_total=n, exact_limit=exact_limit, n_bins=n_bins)
    ref = SlowPoseStats(P, C, n_bins, exact=s.exact)
    i = 0
    for b in sizes:
        v = None if valid is None else valid[i:i + b]
        s.update(x[i:i + b], v)
        ref.update(x[i:i + b], v)
        i += b
        r, e = s.result(), ref.result(cols)           # after every block
        assert r.keys() == e.keys()
        for key in r:
            assert r[key].dtype == e[key].dtype and r[key].tobytes() == e[key].tobytes(), key
    if not s.exact:
        for j, c in enumerate(cols):
            w = np.array([ref.width(p, j) for p in range(P)])
            np.testing.assert_array_equal(s.quantile_error_bound()[c], w)


def test_pose_slices_and_other_layouts_give_bitwise_the_same_result():
    rng = np.random.default_rng(3)
    x = rng.standard_normal((900, 6, 3)) * 1e-3 + 0.5
    x[rng.random((900, 6, 3)) < 0.002] = np.nan
    valid = rng.random((900, 6)) < 0.95
    wide = np.full((900, 9, 3), np.inf)          # a pose slice (as the shards get): the
    wide[:, 2:8] = x                             # sample rows are contiguous, strided
    deep = np.full((900, 6, 4), np.inf)          # a column slice: rows not contiguous
    deep[:, :, :3] = x
    layouts = {"pose slice": wide[:, 2:8], "column slice": deep[:, :, :3],
               "fortran": np.asfortranarray(x)}
    for limit in (0, 10**9):
        res = {}
        for name, data in [("c", x)] + list(layouts.items()):
            s = PoseStats(6, COLS, n_samples_total=900, exact_limit=limit)
            for i in range(0, 900, 256):
                s.update(data[i:i + 256], valid[i:i + 256])
            res[name] = s.result()
        for name in layouts:
            for key in res["c"]:
                assert res[name][key].tobytes() == res["c"][key].tobytes(), (name, key)


def test_a_block_scanned_in_row_ranges_is_bitwise_the_whole_block():
    """What the engine does (rows scanned as they are computed, in ranges that start at
    multiples of RUN) changes nothing, also with a mask, NaN and a pose that starts late."""
    from screwerr.statistics.streaming import RUN

    rng = np.random.default_rng(11)
    x = rng.standard_normal((3000, 6, 3)) * 1e-3 + 0.2
    x[rng.random((3000, 6, 3)) < 0.003] = np.nan
    valid = rng.random((3000, 6)) < 0.9
    valid[:300, 5] = False                       # no value in the first runs of block 0
    for limit in (0, 10**9):
        whole = PoseStats(6, COLS, n_samples_total=3000, exact_limit=limit, n_bins=256)
        parts = PoseStats(6, COLS, n_samples_total=3000, exact_limit=limit, n_bins=256)
        for a in range(0, 3000, 1024):
            b = min(3000, a + 1024)
            whole.update(x[a:b], valid[a:b])
            buf = np.ascontiguousarray(x[a:b])
            sc = parts.scanner(buf, valid[a:b], start=a)
            cuts = [0, RUN, 3 * RUN, 3 * RUN, b - a]  # uneven ranges, one empty
            for i0, i1 in zip(cuts[:-1], cuts[1:]):
                sc.rows(i0, i1)
            parts.fold(sc.close())
        r1, r2 = whole.result(), parts.result()
        for key in r1:
            assert r1[key].tobytes() == r2[key].tobytes(), (limit, key)


def test_scanner_misuse_is_refused():
    from screwerr.statistics.streaming import RUN

    s = PoseStats(2, COLS, n_samples_total=4096, exact_limit=0)
    block = np.zeros((1024, 2, 3))
    sc = s.scanner(block, start=0)
    with pytest.raises(ValueError, match="in order: expected rows from 0"):
        sc.rows(RUN, 2 * RUN)
    sc.rows(0, 10)
    with pytest.raises(ValueError, match="multiple of 128"):
        sc.rows(10, 20)
    with pytest.raises(ValueError, match="were not scanned"):
        s.scanner(block, start=0).close()
    with pytest.raises(ValueError, match="rows must be contiguous"):
        s.scanner(np.zeros((8, 2, 4))[:, :, :3], start=0)
    with pytest.raises(ValueError, match="float64 array of shape"):
        s.scanner(np.zeros((8, 3, 3)), start=0)
    with pytest.raises(ValueError, match="more than n_samples_total"):
        s.scanner(block, start=4000)


def test_histogram_sets_are_as_many_as_concurrent_scans_not_threads():
    """Rounds of new worker threads (``samples: auto``) reuse the idle histogram sets:
    the memory stays that of the scans running at once."""
    import threading

    blocks = np.random.default_rng(2).standard_normal((20, 256, 3, 3))
    s = PoseStats(3, COLS, n_samples_total=20 * 256, exact_limit=0)
    summaries = {}

    def work(k):
        summaries[k] = s.scan(blocks[k], start=k * 256)

    for rnd in range(10):                        # ten rounds of two fresh threads
        ts = [threading.Thread(target=work, args=(k,)) for k in (2 * rnd, 2 * rnd + 1)]
        for t in ts:
            t.start()
        for t in ts:
            t.join()
        for k in (2 * rnd, 2 * rnd + 1):
            s.fold(summaries.pop(k))
    assert 1 <= len(s._counts) <= 2
    assert s.result()["count"].tolist() == [20 * 256] * 3


def test_bins_with_more_than_2_15_values_keep_their_counts():
    """The split counters (16-bit low counts carried into the high ones) stay exact when
    one bin holds tens of thousands of values."""
    x = np.zeros((90_000, 1, 1))
    x[::3] = 1.0                                   # 30 000 ones, 60 000 zeros
    x[5] = 0.5
    s = feed(x, 30_000, exact_limit=0, n_bins=64)     # a carry at the third block
    r = s.result()
    # sorted: 59 999 zeros (ranks 0 .. 59 998), the 0.5 (rank 59 999), then the ones
    q = s.quantiles([59_998 / 89_999, 59_999 / 89_999, 60_000 / 89_999])["dx_mm"][:, 0]
    bound = s.quantile_error_bound()["dx_mm"][0]
    assert np.abs(q - [0.0, 0.5, 1.0]).max() <= bound
    assert r["count"][0] == 90_000
    counts = s._column_counts(0)[0]
    assert counts.sum() == 90_000 and counts.max() == 59_999


def test_the_engine_s_chunks_start_at_run_boundaries():
    from screwerr.propagation import serial_kernels as kernels
    from screwerr.statistics.streaming import RUN

    assert kernels.CHUNK % RUN == 0
