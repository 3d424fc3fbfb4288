"""PoseStats.partial / PoseStats.merge: statistics scanned in other processes, merged on a
client bit for bit as if one PoseStats had scanned every block (issue 12)."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from screwerr.statistics.streaming import PoseStats, StatsPartial, _Packed

COLS = ["dx_mm", "dpos_mm", "rz_rad"]
QS = [0.0, 1e-4, 0.01, 0.25, 0.5, 0.75, 0.95, 0.99, 0.9999, 1.0]
N_ROWS = 48_000
P = 7


def awkward(seed=0, n=N_ROWS):
    """(values (n, P, 3), valid (n, P), block edges): every awkward case at one pose each.

    0: NaN and +-inf values and a random mask; 1: a range that grows on both sides along
    the rows; 2: a tiny spread at a large offset; 3: signed zeros, ties (more than 2**15
    values in one bin) and subnormals; 4: no valid value before the middle; 5: never valid;
    6: plain normal values, scaled up in one block in the middle."""
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((n, P, 3)) * np.array([1e-3, 2e-2, 1e-6]) + np.array(
        [0.3, -1.0, 2e-3])
    valid = np.ones((n, P), bool)
    bad = rng.random((n, 3)) < 0.01
    x[:, 0][bad] = rng.choice([np.nan, np.inf, -np.inf], size=int(bad.sum()))
    valid[:, 0] = rng.random(n) < 0.9
    t = np.arange(n) / n
    x[:, 1] = (np.sign(np.sin(37.0 * t))[:, None] * (1.0 + 50.0 * t)[:, None]
               * np.abs(rng.standard_normal((n, 3))) * np.array([1e-3, 1.0, 1e-5]))
    x[:, 2] = np.array([1e6, 12345.678, -3e-3]) + rng.standard_normal((n, 3)) * np.array(
        [1e-9, 1e-7, 1e-15])
    z = rng.choice([0.0, -0.0, 1.0, -1.0, 0.5, 5e-324, -5e-324],
                   p=[0.52, 0.47, 0.004, 0.004, 0.001, 0.0005, 0.0005], size=(n, 3))
    x[:, 3] = z
    valid[: n // 2, 4] = False
    valid[:, 5] = False
    x[20_000:21_000, 6] *= 30.0
    cuts = np.sort(rng.choice(np.arange(1, n), size=40, replace=False))
    cuts = np.concatenate([cuts, [1, 127, 129, 777, 30_000, 30_001]])
    cuts = cuts[cuts < n]
    edges = np.unique(np.concatenate([[0], cuts, [n]]))
    return x, valid, [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]


def params(exact: bool, n_bins: int = 4096, n: int = N_ROWS) -> dict:
    return dict(n_poses=P, columns=COLS, n_samples_total=n,
                exact_limit=10**12 if exact else 0, n_bins=n_bins)


def scan_group(kw, x, valid, blocks, group):
    """A worker: its own PoseStats scans the blocks ``group``, two scans open at a time
    (two histogram sets). Returns (pickled and unpickled partial, {block: summary})."""
    w = PoseStats(**kw)
    sums = {}
    for i in range(0, len(group), 2):
        open_ = []
        for g in group[i:i + 2]:
            a, b = blocks[g]
            sc = w.scanner(np.ascontiguousarray(x[a:b]), valid[a:b], start=a)
            open_.append((g, sc))
        for g, sc in open_:
            sc.rows(0, blocks[g][1] - blocks[g][0])
        for g, sc in open_:
            sums[g] = sc.close()
    part = w.partial()
    assert isinstance(part, StatsPartial)
    return pickle.loads(pickle.dumps(part)), sums


def reference(kw, x, valid, blocks):
    one = PoseStats(**kw)
    for a, b in blocks:
        one.update(x[a:b], valid[a:b])
    return one


def snapshot(s: PoseStats) -> dict[str, bytes]:
    out = {f"r.{k}": v.tobytes() for k, v in s.result().items()}
    out.update({f"q.{k}": v.tobytes() for k, v in s.quantiles(QS).items()})
    out.update({f"b.{k}": v.tobytes() for k, v in s.quantile_error_bound().items()})
    return out


def assert_same(s: PoseStats, ref: dict[str, bytes]) -> None:
    got = snapshot(s)
    assert got.keys() == ref.keys()
    bad = [k for k in ref if got[k] != ref[k]]
    assert not bad, f"not bitwise equal: {bad}"


def groupings(blocks, k, rng):
    """Ways to split the blocks into k non-empty groups: contiguous ranges of uneven sizes
    (the first one holding 85 % of the rows: more than 2**15 ties in one of its bins),
    strided (as threads), random."""
    n_blocks = len(blocks)
    first = sum(b <= 0.85 * blocks[-1][1] for _, b in blocks)
    inner = np.linspace(first, n_blocks, k)[:-1].astype(int) if k > 1 else []
    cut = np.concatenate([[0], inner, [n_blocks]]).astype(int)
    contiguous = [list(range(a, b)) for a, b in zip(cut[:-1], cut[1:])]
    strided = [list(range(g, n_blocks, k)) for g in range(k)]
    lab = np.concatenate([np.arange(k), rng.integers(0, k, n_blocks - k)])
    rng.shuffle(lab)
    rand = [list(np.flatnonzero(lab == g)) for g in range(k)]
    return {"contiguous": contiguous, "strided": strided, "random": rand}


def merge_orders(k, rng):
    ident = list(range(k))
    part = ident.copy()
    for i in range(0, k - 1, 2):                    # a partly shuffled order
        part[i], part[i + 1] = part[i + 1], part[i]
    return {"ident": ident, "reversed": ident[::-1], "random": list(rng.permutation(k)),
            "partly": part}


@pytest.fixture(scope="module")
def data():
    return awkward()


MODES = [pytest.param(True, 4096, id="exact"), pytest.param(False, 4096, id="hist4096"),
         pytest.param(False, 64, id="hist64")]


@pytest.mark.parametrize("exact,n_bins", MODES)
@pytest.mark.parametrize("k", [1, 2, 3, 5])
def test_partials_merged_in_any_order_are_bitwise_one_pose_stats(data, exact, n_bins, k):
    x, valid, blocks = data
    kw = params(exact, n_bins)
    one = reference(kw, x, valid, blocks)
    assert one.exact == exact
    r = one.result()
    assert r["count"][5] == 0 and r["count"][4] > 0
    if not exact:                                   # the awkward cases are there
        # a spread of ~1e-8 at 1e6: bins of the relative floor, 2**-40 of the magnitude
        assert one.quantile_error_bound()["dx_mm"][2] <= 1e6 * 2.0**-39
    ref = snapshot(one)
    rng = np.random.default_rng(100 + k)
    for gname, groups in groupings(blocks, k, rng).items():
        assert sorted(g for grp in groups for g in grp) == list(range(len(blocks)))
        parts, sums = [], {}
        for grp in groups:
            part, s = scan_group(kw, x, valid, blocks, grp)
            parts.append(part)
            sums.update(s)
        if not exact and gname == "contiguous":     # a partial with > 2**15 ties in a bin
            assert parts[0].counts.counts().max() > 2**15
        for oname, order in merge_orders(k, rng).items():
            client = PoseStats(**kw)
            for g in order:
                client.merge(parts[g])
            for b in range(len(blocks)):
                client.fold(sums[b])
            assert_same(client, ref)
        # folds and merges interleaved: the results only once all are in
        client = PoseStats(**kw)
        order = list(rng.permutation(k))
        b = 0
        for g in order:
            client.merge(parts[g])
            while b < len(blocks) and rng.random() < 0.5:
                client.fold(sums[b])
                b += 1
        while b < len(blocks):
            client.fold(sums[b])
            b += 1
        assert_same(client, ref)
        assert client.result()["count"].tobytes() == r["count"].tobytes(), gname


@pytest.mark.parametrize("exact", [True, False], ids=["exact", "hist"])
def test_a_partial_cannot_be_merged_twice_and_a_retried_task_gives_the_same_bits(data,
                                                                                 exact):
    x, valid, blocks = data
    kw = params(exact, 256)
    ref = snapshot(reference(kw, x, valid, blocks))
    groups = [list(range(0, 10)), list(range(10, len(blocks)))]
    parts = [scan_group(kw, x, valid, blocks, g) for g in groups]
    retry = scan_group(kw, x, valid, blocks, groups[1])       # the task run again
    assert pickle.dumps(retry[0]) == pickle.dumps(parts[1][0])
    client = PoseStats(**kw)
    client.merge(parts[1][0])
    with pytest.raises(ValueError, match="already in these statistics"):
        client.merge(retry[0])                      # the retried task's result as well
    client.merge(parts[0][0])
    with pytest.raises(ValueError, match="already in these statistics"):
        client.merge(parts[0][0])
    for b in range(len(blocks)):
        client.fold({**parts[0][1], **parts[1][1]}[b])
    assert_same(client, ref)                        # the refused merges changed nothing


@pytest.mark.parametrize("exact", [True, False], ids=["exact", "hist"])
def test_tree_reduction_and_a_client_that_scans_too(data, exact):
    """Partials merged on an intermediate PoseStats, whose partial goes on to the client;
    the client also scans some blocks itself."""
    x, valid, blocks = data
    kw = params(exact, 512)
    ref = snapshot(reference(kw, x, valid, blocks))
    nb = len(blocks)
    groups = [list(range(0, nb, 4)), list(range(1, nb, 4)), list(range(2, nb, 4))]
    parts, sums = [], {}
    for g in groups:
        part, s = scan_group(kw, x, valid, blocks, g)
        parts.append(part)
        sums.update(s)
    mid = PoseStats(**kw)
    mid.merge(parts[2])
    mid.merge(parts[0])
    client = PoseStats(**kw)
    for b in range(3, nb, 4):                       # the client's own blocks
        a, e = blocks[b]
        sums[b] = client.scan(x[a:e], valid[a:e], start=a)
    client.merge(pickle.loads(pickle.dumps(mid.partial())))
    client.merge(parts[1])
    for b in range(nb):
        client.fold(sums[b])
    assert_same(client, ref)


@pytest.mark.parametrize("exact", [True, False], ids=["exact", "hist"])
def test_results_refuse_merged_rows_that_are_not_the_folded_rows(data, exact):
    x, valid, blocks = data
    kw = params(exact, 128)
    nb = len(blocks)
    (p0, s0), (p1, s1) = (scan_group(kw, x, valid, blocks, list(range(0, 20))),
                          scan_group(kw, x, valid, blocks, list(range(20, nb))))
    missing = PoseStats(**kw)                       # every summary folded, a partial lost
    missing.merge(p1)
    for b in range(nb):
        missing.fold({**s0, **s1}[b])
    with pytest.raises(ValueError, match="not the rows folded"):
        missing.result()
    unfolded = PoseStats(**kw)                      # merged, its summaries not folded
    unfolded.merge(p0)
    unfolded.merge(p1)
    for b in range(20):
        unfolded.fold(s0[b])
    with pytest.raises(ValueError, match="not the rows folded"):
        unfolded.quantiles([0.5])
    for b in range(20, nb):                         # ... folded at last: all is well
        unfolded.fold(s1[b])
    assert_same(unfolded, snapshot(reference(kw, x, valid, blocks)))


def test_merge_checks_the_parameters():
    base = params(False, 64, n=1000)
    w = PoseStats(**base)
    w.update(np.random.default_rng(0).standard_normal((1000, P, 3)))
    part = w.partial()
    for change in ({"n_bins": 128}, {"exact_limit": 1}, {"n_samples_total": 1001},
                   {"columns": ["a", "b", "c"]}, {"n_poses": P + 1}, {"exact_limit": 10**9}):
        client = PoseStats(**{**base, **change})
        name = next(iter(change))
        with pytest.raises(ValueError, match=f"other parameters: {name}="):
            client.merge(part)
    with pytest.raises(TypeError, match="StatsPartial"):
        PoseStats(**base).merge(w.result())
    client = PoseStats(**w.params)                  # the documented way: same parameters
    client.merge(part)


def test_partial_refused_while_a_scan_is_open():
    w = PoseStats(**params(False, 64, n=1000))
    x = np.zeros((100, P, 3))
    sc = w.scanner(x, start=0)
    with pytest.raises(RuntimeError, match="being scanned"):
        w.partial()
    sc.rows(0, 100)
    sc.close()
    assert w.partial().n_rows == 100


def _pickled_partial(n_blocks, open_at_once, P_=8, C=3, n_bins=4096, block=512):
    rng = np.random.default_rng(1)
    w = PoseStats(P_, COLS[:C], n_samples_total=64 * block, exact_limit=0, n_bins=n_bins)
    for i0 in range(0, n_blocks, open_at_once):
        scans = []
        for i in range(i0, min(n_blocks, i0 + open_at_once)):
            x = rng.standard_normal((block, P_, C)) * 1e-3 + 0.1
            scans.append((w.scanner(x, start=i * block), x))
        for sc, _ in scans:
            sc.rows(0, block)
            sc.close()
    assert len(w._counts) == open_at_once
    return pickle.dumps(w.partial())


def test_a_partials_size_does_not_grow_with_the_blocks_scanned():
    """One histogram set per partial, whatever the blocks or the sets they were counted
    in: at most about a byte a bin here (counts below 255), not the scanned values'
    8 bytes each, nor a set per scan."""
    Pn, C, n_bins, block = 8, 3, 4096, 512
    bound = Pn * C * n_bins + 8192
    sizes = {}
    for n_blocks in (1, 8, 64):
        sizes[n_blocks] = len(_pickled_partial(n_blocks, 1))
        assert sizes[n_blocks] <= bound, sizes
    assert 64 * block * Pn * C * 8 > 50 * bound     # the values scanned: much more
    assert sizes[1] < sizes[8] / 2                  # few values: only the bins with some
    # four sets (four scans open at once) give the very same partial
    assert _pickled_partial(64, 4) == _pickled_partial(64, 1)


@pytest.mark.parametrize("kind", ["zeros", "sparse", "dense", "u16", "u32", "u64", "empty"])
def test_packed_counts_round_trip(kind):
    rng = np.random.default_rng(3)
    n = 10_000
    v = {"zeros": np.zeros(n, np.int64),
         "sparse": np.where(rng.random(n) < 0.02, rng.integers(1, 1000, n), 0),
         "dense": rng.poisson(20, n),
         "u16": np.where(rng.random(n) < 0.01, rng.integers(255, 70_000, n),
                         rng.poisson(5, n)),
         "u32": rng.integers(0, 2**20, n),
         "u64": np.where(rng.random(n) < 0.001, 2**40 + 7, rng.poisson(100, n)),
         "empty": np.zeros(0, np.int64)}[kind].astype(np.int64)
    pk = pickle.loads(pickle.dumps(_Packed.of(v)))
    got = pk.counts()
    assert got.dtype == np.int64 and got.tobytes() == v.tobytes()
    if kind in ("zeros", "sparse"):
        assert pk.gaps is not None and pk.nbytes < n // 5
    if kind in ("dense", "u16", "u64"):
        assert pk.values.base.dtype == np.uint8 and pk.nbytes < 1.2 * n


# -- real processes ----------------------------------------------------------------------
def _task(kw, seed, group):
    """A task as a Dask worker runs it: the data made from the seed, the blocks scanned,
    (partial, summaries) returned."""
    x, valid, blocks = awkward(seed, kw["n_samples_total"])
    part, sums = scan_group(kw, x, valid, blocks, group)
    return part, sums


@pytest.mark.parametrize("exact", [True, False], ids=["exact", "hist"])
def test_partials_from_other_processes(exact):
    import concurrent.futures as cf
    import multiprocessing as mp

    n = 12_000
    kw = params(exact, 1024, n=n)
    x, valid, blocks = awkward(7, n)
    ref = snapshot(reference(kw, x, valid, blocks))
    tasks = [list(range(a, min(a + 7, len(blocks)))) for a in range(0, len(blocks), 7)]
    client = PoseStats(**kw)
    sums = {}
    with cf.ProcessPoolExecutor(2, mp_context=mp.get_context("spawn")) as pool:
        futs = [pool.submit(_task, kw, 7, t) for t in tasks[::-1]]
        for f in cf.as_completed(futs):
            part, s = f.result()
            client.merge(part)
            sums.update(s)
    for b in range(len(blocks)):
        client.fold(sums[b])
    assert_same(client, ref)


def test_a_set_that_saw_only_zeros_merges_into_a_wide_range():
    """A histogram set whose pose saw only zeros (the finest lattice, 2**-1000) re-keyed
    to a grid ~2**990 times coarser: this hung (an int64 overflow in _merge_counts) when
    two scans ran at once in one process, as in a worker's partial()."""
    z = np.zeros((100, 1, 1))
    w = np.linspace(-1.0, 1.0, 100).reshape(100, 1, 1)
    one = PoseStats(1, ["a"], n_samples_total=200, exact_limit=0, n_bins=64)
    one.update(z)
    one.update(w)
    two = PoseStats(**one.params)
    sa, sb = two.scanner(z, start=0), two.scanner(w, start=100)   # two sets
    sa.rows(0, 100)
    sb.rows(0, 100)
    two.fold(sa.close())
    two.fold(sb.close())
    assert len(two._counts) == 2
    assert_same(two, snapshot(one))
    client = PoseStats(**one.params)                # ... and the partial of those sets
    client.merge(two.partial())
    client.fold(PoseStats(**one.params).scan(z, start=0))
    client.fold(PoseStats(**one.params).scan(w, start=100))
    assert_same(client, snapshot(one))


@pytest.mark.parametrize("group", [1, 3, 7, 100])
def test_extremes_reduced_elsewhere_fold_to_the_same_bits(group):
    """reduce_extremes / fold_reduced (a worker's summaries without min and max, and one
    reduced pair): the same bits as folding every summary, with signed zeros, NaN and
    inf, poses without values in some blocks and one never valid."""
    x, valid, blocks = awkward(3)
    kw = params(exact=False)
    one, two = PoseStats(**kw), PoseStats(**kw)
    sums = []
    for a, b in blocks:
        sm = one.scan(x[a:b], valid[a:b], start=a)
        one.fold(sm)
        sums.append(two.scan(x[a:b], valid[a:b], start=a))
    for i in range(0, len(sums), group):
        reduced, mn, mx = PoseStats.reduce_extremes(
            pickle.loads(pickle.dumps(sums[i:i + group])))
        assert all(s.min is None and s.max is None for s in reduced)
        two.fold_reduced(reduced, mn, mx)
    for name in ("_min", "_max", "_s1", "_s2", "_shift", "_count"):
        a, b = getattr(one, name), getattr(two, name)
        assert a.tobytes() == b.tobytes(), name          # signed zeros included
    ra, rb = one.result(), two.result()
    for k in ra:
        np.testing.assert_array_equal(ra[k], rb[k], err_msg=k)
