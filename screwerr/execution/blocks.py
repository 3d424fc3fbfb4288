"""One block of samples: draw the parameters, map them to screw magnitudes, propagate
(exact and/or first order), scanning each chunk into the statistics while it is in cache.

A block is the unit of work everywhere (threads here, Dask tasks beyond one machine): its
samples come from its own random stream (:func:`screwerr.sampling.blocks.draw`), so its
numbers do not depend on which worker computes it or when.
"""

from __future__ import annotations

import time

import numpy as np
from numba import njit

from screwerr.propagation import serial_kernels as kernels
from screwerr.propagation.elastic import compose_rows, linear_finish_offset
from screwerr.sampling import blocks as sampling
from screwerr.statistics.streaming import scan_rows

# rows per product chunk; a multiple of stats.RUN, as scanned row ranges must start at
# run boundaries (tests check it)
_CHUNK = kernels.CHUNK


def compute_block(plan, b: int, start: int, stop: int, out: np.ndarray | None = None,
           scan=None):
    """Sample and propagate one block: returns (x params, values (S, P, C)).

    ``out`` (at least (S, P, C)) is filled when given (a recycled buffer).  ``scan`` (a
    :class:`~screwerr.statistics.streaming.BlockScan` of ``out``) gets the rows: the serial exact and
    the first-order models scan each chunk of ``_CHUNK`` samples as they fill it, while
    it is in cache; the others fill the whole block, then scan it.
    """
    params = plan.params
    n = stop - start
    x = sampling.draw(plan.seed, plan.method, b, n, plan.param_table, plan.copula,
                      block=plan.block_size)
    if plan.nested is not None:
        unit_values(plan, x, start, stop)
    prop = plan.propagator
    delta = plan.screw_map(x, prop.scratch("delta", (n, prop.m))) if params else \
        np.zeros((n, 0))
    if out is None:
        out = np.empty((n, prop.n_poses, len(plan.columns)))
    vals = out[:n]
    # the elastic deflection under load (screwerr.propagation.elastic): a deterministic
    # one on a serial chain is composed exactly by the exact model itself, against a
    # shifted reference; elsewhere compose_rows adds it to each error group
    el = plan.elastic
    fixed = el is not None and not el.random
    ref = el.exact_reference(prop) if (fixed and not plan.parallel and prop.m
                                       and plan.model != "linear") else None
    ops = elastic_operands(plan, x, ref is not None)
    if plan.model == "linear" and prop.m and scan is not None:
        if fixed:          # the deflection folded into the first-order matrix: no pass
            _scanned_block(prop.linear, _linear_offset_scanned,
                           lambda d: _linear_offset_work(plan, d), delta, vals, scan, ops)
        else:
            _scanned_block(prop.linear, _linear_rows_scanned,
                           lambda d: prop.linear_work(d) + ops, delta, vals, scan, ops)
    elif plan.model == "exact" and not plan.parallel and prop.m and scan is not None:
        _scanned_block(lambda d, v: prop.exact(d, v, ref), _exact_rows_scanned,
                       lambda d: prop.exact_work(d, ref) + ops, delta, vals, scan, ops)
    else:
        exact = prop.exact if ref is None else (lambda d, v: prop.exact(d, v, ref))
        if plan.model == "both":
            exact(delta, vals[:, :, :8])
            prop.linear(delta, vals[:, :, 8:16])
        else:
            (exact if plan.model == "exact" else prop.linear)(delta, vals[:, :, :8])
        if ops[0].shape[0]:
            compose_rows(vals, 0, n, *ops)
        if scan is not None:
            scan.rows(0, n)
    return x, vals


_NO_ELASTIC = (np.zeros((0, 6)), np.zeros((0, 6)), np.zeros(0), np.zeros(0, np.int64))


def elastic_operands(plan, x, exact_composed: bool = False) -> tuple:
    """The operands of :func:`compose_rows` for a block's parameters ``x`` (the elastic
    deflection under load, :mod:`screwerr.propagation.elastic`): every error group of
    the run, but the exact one where the exact model composes it itself
    (``exact_composed``); empty ones where there is nothing to compose."""
    el = plan.elastic
    groups = {"exact": [0], "linear": [0], "both": [0, 8]}[plan.model]
    if exact_composed and plan.model != "linear":
        groups = groups[1:]
    if el is None or not groups:
        return _NO_ELASTIC
    return el.operands(x, groups)


def _linear_offset_work(plan, delta: np.ndarray) -> tuple:
    """:meth:`Propagator.linear_work` with ``B`` carrying the composition with the
    deterministic deflection (:meth:`~screwerr.propagation.elastic.Elastic.linear_matrix`),
    then the deflection."""
    A, T, B, G = plan.propagator.linear_work(delta)
    el = plan.elastic
    return A, T, el.linear_matrix(B), G, el.d_nominal


def _scanned_block(model, scanned, work, delta: np.ndarray, vals: np.ndarray,
                   scan, ops) -> None:
    """A model on a block and its statistics scan in one compiled call (``scanned``, on
    the operands ``work(delta)``), each chunk scanned while in cache: the GIL is taken
    once per block, not once per chunk and kernel (each hand-over costs tens of
    microseconds between two busy workers). Without a per-row scan (exact-mode
    statistics) the propagator's own ``model`` call, then the scan."""
    args = scan.compiled_rows()
    if args is None:
        model(delta, vals[:, :, :8])
        if ops[0].shape[0]:
            compose_rows(vals, 0, vals.shape[0], *ops)
        scan.rows(0, vals.shape[0])
        return
    scanned(delta, *work(delta), vals, _CHUNK, args)
    scan.rows_done()


@njit(cache=True, nogil=True)
def _linear_rows_scanned(delta, A, T, B, G, d0, dk, mass, groups, vals, chunk,
                         args):  # pragma: no cover
    """:func:`kernels.linear_rows`, each chunk composed with the elastic deflection
    (:func:`compose_rows`, where ``d0`` is not empty) and scanned into the statistics
    (:func:`~screwerr.statistics.streaming.scan_rows`) while in cache."""
    kernels.linear_start(delta, A, T)
    for i0 in range(0, vals.shape[0], chunk):
        i1 = min(vals.shape[0], i0 + chunk)
        kernels.linear_chunk(T, B, G, vals, i0, i1)
        if d0.shape[0]:
            compose_rows(vals, i0, i1, d0, dk, mass, groups)
        scan_rows(args, i0, i1)


@njit(cache=True, nogil=True)
def _linear_offset_scanned(delta, A, T, B, G, d, vals, chunk, args):  # pragma: no cover
    """:func:`_linear_rows_scanned` for a deterministic deflection ``d`` (P, 6) folded
    into ``B`` and added as the components are finished."""
    kernels.linear_start(delta, A, T)
    for i0 in range(0, vals.shape[0], chunk):
        i1 = min(vals.shape[0], i0 + chunk)
        g = G[:i1 - i0]
        np.dot(T[i0:i1], B, g)
        linear_finish_offset(g.reshape(i1 - i0, vals.shape[1], 6), vals[i0:i1], d)
        scan_rows(args, i0, i1)


@njit(cache=True, nogil=True)
def _exact_rows_scanned(delta, W, tw, consts, prog, F, nom, jtype, R0, p0, d0, dk, mass,
                        groups, vals, chunk, args):  # pragma: no cover
    """:func:`kernels.exact_rows`, each chunk composed with the elastic deflection (where
    ``d0`` is not empty) and scanned into the statistics while in cache."""
    kernels.exact_factors(delta, W, tw, consts, prog, F)
    for i0 in range(0, vals.shape[0], chunk):
        i1 = min(vals.shape[0], i0 + chunk)
        kernels.serial_exact(F[i0:i1], nom, jtype, R0, p0, vals[i0:i1])
        if d0.shape[0]:
            compose_rows(vals, i0, i1, d0, dk, mass, groups)
        scan_rows(args, i0, i1)



def unit_values(plan, x: np.ndarray, start: int, stop: int) -> None:
    """Nested sampling: overwrite the per-unit columns of x (samples start..stop) with
    their unit's values, drawn from the unit streams (BLOCK units per stream block)."""
    cols = [j for j, p in enumerate(plan.params) if p.vary == "unit"]
    if not cols:
        return
    M = plan.nested[1]
    unit = np.arange(start, stop) // M
    for ub in range(unit[0] // sampling.BLOCK, unit[-1] // sampling.BLOCK + 1):
        uu = plan.copula.apply(sampling.unit_uniforms(plan.seed, plan.method, ub,
                                                      len(plan.params)))
        xu = plan.param_table.ppf(uu)
        rows = (unit // sampling.BLOCK) == ub
        x[np.ix_(rows, cols)] = xu[np.ix_(unit[rows] % sampling.BLOCK, cols)]


def param_slices(plan) -> list[slice]:
    out, i = [], 0
    for s in plan.sources:
        out.append(slice(i, i + len(s.params)))
        i += len(s.params)
    return out


def warm_up(plan) -> float:
    """Compile the kernels a run of ``plan`` calls, and only those (numba; cached on disk
    after the first run, then only loaded), on a tiny block of the real shapes, so that
    timings measure the run itself. Returns the seconds it took.

    What a run calls: this plan's block (its sampling, screw map and model, scanned into
    statistics of the quantile mode the run's :class:`PoseStats` takes: exact when
    ``samples x poses`` is small, histograms above), the ISO 9283 statistics of nested
    sampling (their own mode, whole blocks scanned) and the exact model on one row (the
    worst case of every run calls it).

    Where the statistics kernels are to compile and there are two CPUs or more, a helper
    process compiles them into numba's cache (:func:`_compile_stats`) while this one
    compiles the model and the sampling; this process then loads them. The helper is
    only an accelerator: whatever it did not cache (it failed, or caching is off) is
    compiled here as before."""
    from screwerr.statistics.streaming import PoseStats

    t0 = time.perf_counter()
    prop = plan.propagator
    P, C = prop.n_poses, len(plan.columns)
    n = max(1, min(plan.samples, 4))
    modes = _stats_modes(plan)
    helper = _StatsHelper.start(plan, P, C, n, modes)
    try:
        if helper is None and prop.m:
            prop.exact(np.zeros((1, prop.m)))       # the worst case's exact model
        if helper is not None and plan.params:      # sampling and screw map meanwhile
            x = sampling.draw(plan.seed, plan.method, 0, n, plan.param_table, plan.copula,
                              block=plan.block_size)
            plan.screw_map(x, prop.scratch("delta", (n, prop.m)))

        def stats(exact: bool) -> PoseStats:
            return PoseStats(P, plan.columns, n_samples_total=n,
                             exact_limit=10**18 if exact else -1)

        st = stats(modes[0])
        buf = np.empty((n, P, C))
        if helper is not None:
            helper.wait_for("scan")                 # its _hist_scan, linked below
        scan = st.scanner(buf, start=0)             # the engine's scanned block
        _x, vals = compute_block(plan, 0, 0, n, buf, scan=scan)
        if helper is not None:
            helper.wait_for("done")
        st.fold(scan.close())
        st.result()
        if plan.nested is not None:                 # ISO 9283: PoseStats.scan of blocks
            iso = stats(modes[-1])
            iso.update(vals)
            iso.result()
        if helper is not None and prop.m:
            prop.exact(np.zeros((1, prop.m)))       # (the helper cached a serial one)
    except BaseException:                           # Ctrl-C, SIGTERM, a failure
        if helper is not None:
            helper.close(kill=True)
        raise
    if helper is not None:
        helper.close()
    return time.perf_counter() - t0


def _stats_modes(plan) -> tuple[bool, ...]:
    """The quantile modes (exact or not) of the run's statistics, then of the ISO 9283
    statistics of nested sampling (where there are)."""
    P = plan.propagator.n_poses
    modes = (_exact_quantiles(plan.samples, P),)
    if plan.nested is not None:
        modes += (_exact_quantiles(plan.nested[0], P),)
    return modes


class _StatsHelper:
    """A process that compiles the statistics kernels of a warm-up into numba's cache
    (``python -c ... _compile_stats``): it prints ``scan`` once the scan kernels are
    cached, ``done`` at the end."""

    TIMEOUT_S = 120.0

    def __init__(self, proc) -> None:
        self.proc = proc
        self.seen: set[str] = set()

    @classmethod
    def start(cls, plan, P: int, C: int, n: int, modes) -> _StatsHelper | None:
        import os
        import subprocess
        import sys

        from screwerr.statistics import streaming as st

        if (os.cpu_count() or 1) < 2 or os.environ.get("NUMBA_DISABLE_JIT", "0") != "0":
            return None
        mine = [k for k in plan_kernels(plan)
                if getattr(k, "py_func", k).__module__ == st.__name__]
        if not mine or all(_cached(k) for k in mine):
            return None
        # the worst case's serial exact model, where the engine's block does not call it
        serial = int(bool(plan.propagator.m) and not plan.parallel and not modes[0]
                     and plan.model in ("exact", "linear"))
        spec = ",".join(str(v) for v in (P, C, n, serial, *map(int, modes)))
        try:
            proc = subprocess.Popen(
                [sys.executable, "-c", "import sys; from screwerr.execution.blocks import "
                 "_compile_stats; _compile_stats(sys.argv[1])", spec],
                stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL, text=True)
        except OSError:                              # pragma: no cover - no subprocess
            return None
        return cls(proc)

    def wait_for(self, what: str) -> None:
        """Until the helper said ``what`` (or ended)."""
        while what not in self.seen and "done" not in self.seen:
            line = self.proc.stdout.readline()
            if not line:                             # ended (or failed): go on alone
                self.seen.add("done")
                return
            self.seen.add(line.strip())

    def close(self, kill: bool = False) -> None:
        import subprocess

        try:
            if kill:
                self.proc.kill()
            self.proc.wait(timeout=self.TIMEOUT_S)
        except subprocess.TimeoutExpired:            # pragma: no cover - stuck helper
            self.proc.kill()
            self.proc.wait()
        finally:
            self.proc.stdout.close()


def _compile_stats(spec: str) -> None:
    """The helper process of :func:`warm_up`: ``spec`` is ``P,C,n,serial,mode...`` (1 for
    exact quantiles); the statistics of each mode on a block of ``n`` samples, as the
    warm-up makes them, scanned (``scan`` printed), folded and finished; then, for a
    serial chain, the exact model outside the engine's block (the worst case's,
    :func:`kernels.exact_rows`, on arrays of the same types); ``done`` at the end."""
    from screwerr.statistics.streaming import PoseStats

    P, C, n, serial, *modes = (int(v) for v in spec.split(","))
    cols = [f"c{j}" for j in range(C)]
    block = np.zeros((n, P, C))
    made = []
    for exact in modes:
        st = PoseStats(P, cols, n_samples_total=n, exact_limit=10**18 if exact else -1)
        sc = st.scanner(block, start=0)
        sc.rows(0, n)
        made.append((st, sc))
    print("scan", flush=True)
    for st, sc in made:
        st.fold(sc.close())
        st.result()
    if serial:
        F = np.zeros((1, 2, 3, 4))
        F[:, :, :3, :3] = np.eye(3)
        R0, p0 = np.eye(3)[None], np.zeros((1, 3))
        nom = kernels.nominal_tiles(np.ones((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)), R0,
                                    p0)
        kernels.exact_rows(np.zeros((1, 1)), np.zeros((1, 6)), np.zeros((1, 6)),
                           np.zeros((1, 3, 4)), np.zeros((1, 3), np.int64), F, nom,
                           np.zeros(1, np.int8), R0, p0, np.empty((1, 1, kernels.N_OUT)),
                           kernels.CHUNK)
    print("done", flush=True)


def needs_compile(plan) -> bool:
    """Whether a run of ``plan`` will compile kernels: true when one of the kernels it
    certainly calls (:func:`plan_kernels`) is neither compiled in this process nor in
    numba's on-disk cache for its current source and this CPU. Cheap: it reads the cache
    index files (``__pycache__/<module>.<function>-<line>.pyXY.nbi``, or under
    ``NUMBA_CACHE_DIR``); nothing is compiled or loaded."""
    return not all(_cached(k) for k in plan_kernels(plan))


def compile_estimate_s(plan) -> float:
    """A rough figure (s) for what compiling the kernels of a run of ``plan`` takes:
    where the histogram statistics are to compile (most of it), about 8 s with the
    helper process of :func:`warm_up` (two CPUs or more) and 15 s without; else about 5
    and 8 s (measured 2026-12-16 for the shipped configs, fresh numba cache, on the
    2-core VM with another user's tests running: Puma 7.3-7.5 s, UR5 repeatability 5.5
    s; one CPU about twice as long)."""
    import os

    from screwerr.statistics import streaming as st

    two = (os.cpu_count() or 1) >= 2
    hist = (st._hist_scan, st._hist_fit_count, st._order_stats, st._merge_counts)
    if any(k in hist and not _cached(k) for k in plan_kernels(plan)):
        return 8.0 if two else 15.0
    return 5.0 if two else 8.0


def plan_kernels(plan) -> list:
    """The ``@njit(cache=True)`` kernels a run of ``plan`` certainly calls, whose compiling
    is most of a first run's wait: the statistics of its quantile mode(s), the sampling,
    the serial models and the engine's scanned blocks. A parallel mechanism's Newton
    solvers (chosen pose by pose) and small helpers are left out: they compile too, in
    :func:`warm_up`, but are not checked. Every kernel listed here is one that
    :func:`warm_up` compiles (tests check it), so a warm cache gives ``needs_compile``
    false."""
    from screwerr.statistics import streaming as st

    modes = _stats_modes(plan)
    exact_stats = modes[0]
    m = plan.propagator.m
    # the engine's block scans its chunks in one compiled call with the model (the
    # serial exact and every first-order model): _hist_scan is compiled into that call;
    # any other block, and the ISO 9283 statistics, call it themselves
    fused_scan = bool(m) and (plan.model == "linear" or (plan.model == "exact"
                                                           and not plan.parallel))
    out = [st._fold_block]
    for exact in sorted(set(modes)):
        own_scan = not fused_scan or (len(modes) > 1 and modes[1] == exact)
        out += ([st._local_shift, st._block_sums] if exact else
                [st._hist_scan] * own_scan + [st._hist_fit_count, st._final_grid,
                                              st._merge_counts, st._order_stats])
    if plan.params:
        fused = plan.method == "random" and not plan.copula.groups
        out.append(sampling._random_ppf if fused else sampling._ppf_table)
        if plan.nested is not None and fused and any(p.vary == "unit" for p in plan.params):
            out.append(sampling._ppf_table)          # the units' own parameters
    if not plan.parallel and m:
        out.append(kernels.exact_rows)               # exact model (the worst case's too)
        if plan.model == "exact" and not exact_stats:
            out.append(_exact_rows_scanned)
        if plan.model == "both":
            out.append(kernels.linear_rows)
    if m and plan.model == "linear":                 # first order, any mechanism
        el = getattr(plan, "elastic", None)
        offset = el is not None and not el.random      # the deflection folded in
        out.append(kernels.linear_rows if exact_stats else
                   _linear_offset_scanned if offset else _linear_rows_scanned)
    solver = getattr(plan.propagator, "solver", "") if plan.parallel and m else ""
    if solver in ("generic", "distance"):
        from screwerr.propagation import closure_kernels

        out += ([kernels.assemble_factors, closure_kernels.limb_chord]   # limb closures
                if solver == "generic" else [closure_kernels.distance_chord])
    return out


def _exact_quantiles(n_samples: int, n_poses: int) -> bool:
    """Whether a :class:`~screwerr.statistics.streaming.PoseStats` of that size (default
    ``exact_limit``, as the run makes it) keeps every value for exact quantiles."""
    from screwerr.statistics.streaming import PoseStats

    return n_samples * n_poses <= PoseStats.__init__.__kwdefaults__["exact_limit"]


def _cached(kernel) -> bool:
    """Whether ``kernel`` (a numba dispatcher) needs no compiling: it has a compiled
    version in this process, or numba's on-disk cache index holds one for the kernel's
    current source (the index is keyed by the source file's stamp, the bytecode's hash
    and the CPU's codegen tuple; any signature counts). Not a dispatcher (numba's JIT
    disabled) or numba internals not as expected: true (nothing to announce)."""
    if getattr(kernel, "signatures", None):
        return True
    cache = getattr(kernel, "_cache", None)
    index_file = getattr(cache, "_cache_file", None)
    if cache is None or not hasattr(kernel, "targetctx"):
        return True
    if index_file is None:                           # cache=False: compiled every run
        return False
    try:
        _sig, cpu, code = cache._index_key(None, kernel.targetctx.codegen())
        index = index_file._load_index()             # {} when missing or stale
    except Exception:                                # pragma: no cover - numba changed
        return True
    return any(isinstance(k, tuple) and len(k) == 3 and k[1] == cpu and k[2] == code
               for k in index)
