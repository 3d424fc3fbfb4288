"""One study: config -> mechanism + sources + trajectory -> blocks -> statistics -> files.

``prepare`` does every check that can fail on bad input (so nothing is written for it);
``run`` samples in fixed blocks (see :mod:`screwerr.sampling.blocks`), propagates them on
``workers`` threads, which scan each block into the statistics as it is computed; the
block summaries are folded in block order (so numbers do not depend on the worker count
or batch size) and the results directory is written.
"""

from __future__ import annotations

import math
import os
import platform
import threading
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable

import numpy as np

from numba import njit

from screwerr import __version__
from screwerr.propagation import serial_kernels as kernels
from screwerr.maths import lie
from screwerr.sampling import blocks as sampling
from screwerr.products.checks import evaluate_checks
from screwerr.products.capability import Q_HIGH, Q_LOW, Q_MID, capability
from screwerr.products.contributions import contributions, long_table as contrib_table, ranking, \
    ranking_by_source
from screwerr.products.worstcase import worst_case
from screwerr.errors import InputError
from screwerr.model.mechanisms import serial
from screwerr.propagation.serial import COLUMNS, SerialPropagator
from screwerr.model.sources import ScrewMap, build_sources
from screwerr.statistics.streaming import scan_rows
from screwerr.trajectory.joint import from_config as trajectory_from_config

# rows per product chunk; a multiple of stats.RUN, as scanned row ranges must start at
# run boundaries (tests check it)
_CHUNK = kernels.CHUNK

STATS = ("mean", "std", "min", "max", "p50", "p95", "p99")


@dataclass
class Plan:
    """Everything a run needs, validated."""

    cfg: object
    chain: serial.SerialChain | None          # None for parallel mechanisms
    sources: list
    trajectory: object                        # JointTrajectory or PlatformTrajectory
    propagator: object                        # SerialPropagator or ParallelPropagator
    samples: int
    seed: int
    method: str
    model: str
    out_dir: Path
    cloud_samples: int
    batch_blocks: int
    overrides: list[str] = field(default_factory=list)
    xlsx: bool = False
    auto: dict | None = None          # samples: auto -> {column: widest p99 interval}
    nested: tuple[int, int] | None = None    # (units, motions) for ISO 9283
    block_size: int = sampling.BLOCK

    @property
    def parallel(self) -> bool:
        return self.chain is None

    @property
    def params(self):
        return [p for s in self.sources for p in s.params]

    @property
    def copula(self) -> sampling.GaussianCopula:
        """Correlated groups of ``sampling.correlations`` (built once)."""
        if getattr(self, "_copula", None) is None:
            self._copula = build_copula(self.cfg, self.params)
        return self._copula

    @property
    def param_table(self) -> sampling.ParamTable:
        """The compiled inverse CDFs of :attr:`params` (built once)."""
        if getattr(self, "_table", None) is None:
            self._table = sampling.ParamTable([p.dist for p in self.params])
        return self._table

    @property
    def screw_map(self) -> ScrewMap:
        """Sampled parameters -> screw magnitudes of all sources (built once)."""
        if getattr(self, "_screw_map", None) is None:
            self._screw_map = ScrewMap(self.sources)
        return self._screw_map

    def primary(self, column: str) -> str:
        """The column that carries ``column`` in this run: its first-order ``_lin`` twin
        for ``model: linear``, else the exact one."""
        return column + "_lin" if self.model == "linear" else column

    @property
    def norm_columns(self) -> list[str]:
        """The position and orientation norm columns of this run (``_lin`` included)."""
        return [c for c in self.columns if c.split("_lin")[0] in ("dpos_mm", "drot_rad")]

    @property
    def columns(self) -> list[str]:
        if self.model == "exact":
            return list(COLUMNS)
        if self.model == "linear":
            return [c + "_lin" for c in COLUMNS]
        return list(COLUMNS) + [c + "_lin" for c in COLUMNS]


def prepare(cfg, *, samples: int | None = None, seed: int | None = None,
            model: str | None = None, out: str | Path | None = None,
            overrides=(), xlsx: bool | None = None) -> Plan:
    """Resolve a validated config into a :class:`Plan` (raises ScrewerrError on bad input)."""
    mech = cfg.mechanism
    if getattr(mech, "is_parallel", False):
        chain = None
        sources, traj, prop = _prepare_parallel(cfg)
    else:
        chain = serial.from_config(mech)
        sources = build_sources(cfg.tolerances, chain)
        traj = trajectory_from_config(cfg.trajectory, chain.joint_names, chain.joint_types,
                                      cfg.units, str(cfg.source_path))
        prop = SerialPropagator(chain, sources, traj.q)
    auto = None
    nested = None
    block_size = sampling.BLOCK
    if cfg.sampling.nested is not None:
        if samples is not None:
            raise InputError("--samples does not apply to nested sampling; set "
                             "sampling.nested.units (and motions) instead")
        nested = (cfg.sampling.nested.units, cfg.sampling.nested.motions)
        samples = nested[0] * nested[1]
        # blocks hold whole units, so each block yields their accuracy and repeatability
        block_size = nested[1] * max(1, sampling.BLOCK // nested[1])
    if samples is None and cfg.sampling.samples == "auto":
        auto = dict(cfg.sampling.precision)
        n = int(cfg.sampling.max_samples)
    else:
        n = int(samples if samples is not None else cfg.sampling.samples)
    if n < 1:
        raise InputError(f"--samples must be at least 1, got {n}")
    model = model or cfg.model
    if model not in ("exact", "linear", "both"):
        raise InputError(f"--model must be exact, linear or both, got {model!r}")
    cloud = cfg.output.cloud.samples
    cloud_n = n if cloud == "all" else min(int(cloud), n)
    if out is not None:
        out_dir = Path(out)
    elif cfg.output.dir:
        out_dir = Path(cfg.output.dir)
    else:
        out_dir = Path("results") / cfg.name
    batch = cfg.sampling.batch
    batch_blocks = max(1, math.ceil(batch / sampling.BLOCK)) if batch else 1
    build_copula(cfg, [p for s in sources for p in s.params])     # bad names: exit 2 now
    return Plan(cfg, chain, sources, traj, prop, n,
                int(seed if seed is not None else cfg.sampling.seed),
                cfg.sampling.method, model, out_dir, cloud_n, batch_blocks,
                list(overrides), bool(cfg.output.xlsx if xlsx is None else xlsx), auto,
                nested, block_size)


def _prepare_parallel(cfg):
    """Sources, platform trajectory and propagator of a parallel mechanism's config.

    The trajectory gives tool poses (the platform frame unless ``tool:`` is set); for
    mechanisms that take tool points (the spherical gearshift) only their positions.
    An unreachable or singular pose is bad input (ConfigError at ``trajectory``)."""
    from screwerr.errors import ConfigError
    from screwerr.propagation.closure import ParallelPropagator, PoseError
    from screwerr.trajectory.platform import from_config as platform_trajectory
    from screwerr.model.sources.limbs import build_parallel_sources

    mech = cfg.mechanism.model()
    sources = build_parallel_sources(cfg.tolerances, mech)
    traj = platform_trajectory(cfg.trajectory, cfg.units, str(cfg.source_path))
    if mech.pose_from_tool is not None:
        X = mech.pose_from_tool(traj.poses[:, :3, 3])
    else:
        X = traj.poses @ lie.inverse(mech.tool)
    try:
        prop = ParallelPropagator(mech, sources, X)
    except PoseError as exc:
        raise ConfigError(str(exc), file=str(cfg.source_path), path="trajectory") from None
    return sources, traj, prop


def build_copula(cfg, params) -> sampling.GaussianCopula:
    """The Gaussian copula of ``sampling.correlations``; raises ConfigError for names
    that are not sampled parameters or parameters in two groups."""
    import difflib

    from screwerr.errors import ConfigError

    names = [p.name for p in params]
    groups, seen = [], {}
    for g, corr in enumerate(cfg.sampling.correlations):
        cols = []
        for k, name in enumerate(corr.params):
            where = f"sampling.correlations.{g}.params.{k}"
            if name not in names:
                close = difflib.get_close_matches(name, names, n=1)
                hint = f"did you mean '{close[0]}'? " if close else ""
                raise ConfigError(f"unknown parameter '{name}'; {hint}expected a sampled "
                                  f"parameter as named in samples.parquet (see "
                                  f"'screwerr validate')", file=str(cfg.source_path),
                                  path=where)
            if name in seen:
                raise ConfigError(f"parameter '{name}' is already in correlation group "
                                  f"{seen[name]}", file=str(cfg.source_path), path=where)
            seen[name] = g
            cols.append(names.index(name))
        groups.append((cols, corr.correlation_matrix()))
    return sampling.GaussianCopula(groups)


# -- the block pipeline ----------------------------------------------------------------
def _block(plan: Plan, b: int, start: int, stop: int, out: np.ndarray | None = None,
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
        _unit_values(plan, x, start, stop)
    prop = plan.propagator
    delta = plan.screw_map(x, prop.scratch("delta", (n, prop.m))) if params else \
        np.zeros((n, 0))
    if out is None:
        out = np.empty((n, prop.n_poses, len(plan.columns)))
    vals = out[:n]
    if plan.model == "linear" and prop.m and scan is not None:
        _scanned_block(prop.linear, _linear_rows_scanned, prop.linear_work, delta, vals,
                       scan)
    elif plan.model == "exact" and not plan.parallel and prop.m and scan is not None:
        _scanned_block(prop.exact, _exact_rows_scanned, prop.exact_work, delta, vals, scan)
    else:
        if plan.model == "both":
            prop.exact(delta, vals[:, :, :8])
            prop.linear(delta, vals[:, :, 8:])
        else:
            (prop.exact if plan.model == "exact" else prop.linear)(delta, vals)
        if scan is not None:
            scan.rows(0, n)
    return x, vals


def _scanned_block(model, scanned, work, delta: np.ndarray, vals: np.ndarray,
                   scan) -> None:
    """A model on a block and its statistics scan in one compiled call (``scanned``, on
    the operands ``work(delta)``), each chunk scanned while in cache: the GIL is taken
    once per block, not once per chunk and kernel (each hand-over costs tens of
    microseconds between two busy workers). Without a per-row scan (exact-mode
    statistics) the propagator's own ``model`` call, then the scan."""
    args = scan.compiled_rows()
    if args is None:
        model(delta, vals)
        scan.rows(0, vals.shape[0])
        return
    scanned(delta, *work(delta), vals, _CHUNK, args)
    scan.rows_done()


@njit(cache=True, nogil=True)
def _linear_rows_scanned(delta, A, T, B, G, vals, chunk, args):  # pragma: no cover
    """:func:`kernels.linear_rows`, each chunk scanned into the statistics
    (:func:`~screwerr.statistics.streaming.scan_rows`) while in cache."""
    kernels.linear_start(delta, A, T)
    for i0 in range(0, vals.shape[0], chunk):
        i1 = min(vals.shape[0], i0 + chunk)
        kernels.linear_chunk(T, B, G, vals, i0, i1)
        scan_rows(args, i0, i1)


@njit(cache=True, nogil=True)
def _exact_rows_scanned(delta, W, tw, consts, prog, F, cqT, sqT, qvT, jtype, R0, p0, vals,
                        chunk, args):  # pragma: no cover
    """:func:`kernels.exact_rows`, each chunk scanned into the statistics while in
    cache."""
    kernels.exact_factors(delta, W, tw, consts, prog, F)
    for i0 in range(0, vals.shape[0], chunk):
        i1 = min(vals.shape[0], i0 + chunk)
        kernels.serial_exact(F[i0:i1], cqT, sqT, qvT, jtype, R0, p0, vals[i0:i1])
        scan_rows(args, i0, i1)


def iso9283_block(vals: np.ndarray, motions: int) -> np.ndarray:
    """Pose accuracy and repeatability (ISO 9283) of the units in a block.

    vals: (U * motions, P, 8) error columns, each unit's motions consecutive.  Per unit
    and pose: AP = |barycentre of the attained positions - commanded| and RP = mean(l)
    + 3 std(l) of the distances l to the barycentre; APr, RPr the same for the
    orientation error vectors.  Returns (U, P, 4): AP_mm, RP_mm, APr_rad, RPr_rad.
    """
    S, P, _ = vals.shape
    U = S // motions
    out = np.empty((U, P, 4))
    for k, sl in enumerate((slice(0, 3), slice(4, 7))):
        v = vals[:U * motions, :, sl].reshape(U, motions, P, 3)
        bar = v.mean(axis=1)
        dist = np.linalg.norm(v - bar[:, None], axis=-1)            # (U, M, P)
        out[:, :, 2 * k] = np.linalg.norm(bar, axis=-1)
        out[:, :, 2 * k + 1] = dist.mean(axis=1) + 3.0 * dist.std(axis=1, ddof=1)
    return out


def _unit_values(plan: Plan, x: np.ndarray, start: int, stop: int) -> None:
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


def _param_slices(plan: Plan) -> list[slice]:
    out, i = [], 0
    for s in plan.sources:
        out.append(slice(i, i + len(s.params)))
        i += len(s.params)
    return out


def iterate_blocks(plan: Plan, workers: int = 1, on_block=None, blocks=None, stats=None):
    """Compute every block on ``workers`` threads; yield what ``on_block`` makes of each,
    in block order.  With ``stats`` (a :class:`~screwerr.statistics.streaming.PoseStats` for the error
    columns) every block is scanned into it as it is computed, and each item yielded is
    ``(block summary, what on_block made)``: the caller folds the summaries, in order.

    ``on_block(b, start, stop, x, values)`` runs on the worker thread right after block
    ``b`` is computed, with the sampled parameters ``x`` (S, n_params) and the error
    values (S, P, C) in that thread's work buffer, which the next block overwrites: it
    must return copies of what the caller needs.  The
    default returns ``(b, start, stop, x, values.copy())``.  Look-ahead is bounded, so
    memory does not grow with the sample count; each thread reuses one buffer (fresh
    multi-MB arrays cost more in page faults and cache misses than the kernels that fill
    them).
    """
    if on_block is None:
        def on_block(b, s, e, x, vals):
            return b, s, e, x, vals.copy()
    ranges = list(enumerate(sampling.block_ranges(plan.samples, plan.block_size)))
    if blocks is not None:                      # a range of block indexes (samples: auto)
        ranges = ranges[blocks[0]:blocks[1]]
    tasks = [ranges[i:i + plan.batch_blocks]
             for i in range(0, len(ranges), plan.batch_blocks)]
    shape = (plan.block_size, plan.propagator.n_poses, len(plan.columns))
    local = threading.local()

    def run_task(task):
        buf = getattr(local, "buf", None)
        if buf is None:
            buf = local.buf = np.empty(shape)
        out = []
        for b, (s, e) in task:
            if stats is None:
                x, vals = _block(plan, b, s, e, buf)
                out.append(on_block(b, s, e, x, vals))
                continue
            scan = stats.scanner(buf[:e - s], start=s)
            x, vals = _block(plan, b, s, e, buf, scan=scan)
            summary = scan.close()
            out.append((summary, on_block(b, s, e, x, vals)))
        return out

    if workers <= 1:
        for task in tasks:
            yield from run_task(task)
        return
    look_ahead = 2 * workers
    with ThreadPoolExecutor(max_workers=workers) as pool:
        pending: deque = deque()
        it = iter(tasks)
        for task in it:
            pending.append(pool.submit(run_task, task))
            if len(pending) >= look_ahead:
                break
        try:
            while pending:
                done = pending.popleft().result()
                nxt = next(it, None)
                if nxt is not None:
                    pending.append(pool.submit(run_task, nxt))
                yield from done
        except BaseException:
            for f in pending:
                f.cancel()
            raise


def _rounds(plan: Plan) -> list[tuple[int, int]]:
    """Block ranges to run: all at once, or for ``samples: auto`` rounds of 8, 16, 32 ...
    blocks in all (each round adds as many samples as ran before it)."""
    nb = len(sampling.block_ranges(plan.samples, plan.block_size))
    if plan.auto is None:
        return [(0, nb)]
    out, b0, b1 = [], 0, min(8, nb)
    while b0 < nb:
        out.append((b0, b1))
        b0, b1 = b1, min(2 * b1, nb)
    return out


def _p99_widths(stats, n: int, plan: Plan) -> dict[str, float | None]:
    """Widest 95 % interval of the per-pose p99 along the trajectory, per norm column."""
    from screwerr.statistics.streaming import quantile_interval

    iv = quantile_interval(stats, 0.99, n, plan.norm_columns)
    out = {}
    for c, (lo, hi) in iv.items():
        w = hi - lo
        out[c] = float(np.nanmax(w)) if np.isfinite(w).any() else None
    return out


def _warm_up(plan: Plan, workers: int) -> float:
    """Compile every kernel the run will call (numba; cached on disk after the first
    run) on a tiny block of the real shapes, so that timings measure the run itself."""
    from screwerr.statistics.streaming import PoseStats

    t0 = time.perf_counter()
    n = min(plan.samples, 4)
    for limit in (10**18, -1):                      # exact and histogram quantiles
        st = PoseStats(plan.propagator.n_poses, plan.columns, n_samples_total=2 * n,
                       exact_limit=limit)
        buf = np.empty((n, plan.propagator.n_poses, len(plan.columns)))
        scan = st.scanner(buf, start=0)             # the engine's scanned block
        _x, vals = _block(plan, 0, 0, n, buf, scan=scan)
        st.fold(scan.close())
        st.update(vals)
        st.result()
    _block(plan, 0, 0, n)                           # and the block without statistics
    return time.perf_counter() - t0


# -- the run ---------------------------------------------------------------------------
def run(plan: Plan, *, workers: int = 1,
        progress: Callable[[int, int], None] | None = None) -> dict:
    """Run a prepared study and write its results directory; returns the run record."""
    import pyarrow as pa

    from screwerr.results.writers import ParquetStreamWriter, units_from_columns, write_csv, write_json, \
        write_parquet, write_xlsx
    from screwerr.statistics.streaming import PoseStats, quantile_interval, trajectory_extremes

    t_start = time.perf_counter()
    started = datetime.now(timezone.utc).isoformat(timespec="seconds")
    compile_s = _warm_up(plan, workers)
    plan.out_dir.mkdir(parents=True, exist_ok=True)
    cfg_hash = plan.cfg.config_hash
    P = plan.propagator.n_poses
    cols = plan.columns
    t_s = plan.trajectory.t_s
    stats = PoseStats(P, cols, n_samples_total=plan.samples)
    param_names = [p.name for p in plan.params]

    flag_convergence = plan.parallel and plan.model != "linear"
    cloud_schema = pa.schema([("sample", pa.int64()), ("pose", pa.int32()),
                              ("t_s", pa.float64())] + [(c, pa.float64()) for c in cols]
                             + ([("converged", pa.bool_())] if flag_convergence else []))
    samples_schema = pa.schema([("sample", pa.int64())] +
                               [(n, pa.float64()) for n in param_names])
    cloud_units = units_from_columns(cloud_schema.names)
    diff_max = np.zeros(len(COLUMNS))
    diff_ss = np.zeros(len(COLUMNS))
    # pipeline_s: wall time of the block loop (sampling, propagation and statistics on
    # the workers, cloud writing on this thread); write_s: this thread's writing share
    timings = {"compile_s": compile_s, "pipeline_s": 0.0, "write_s": 0.0}
    done = 0
    cloud_w = samp_w = None
    # one BLAS thread always: more would oversubscribe the cores under our workers, and
    # a BLAS product's last bits depend on its thread count (same seed, same numbers)
    from threadpoolctl import threadpool_limits
    blas_limit = threadpool_limits(1)
    try:
        cloud_w = ParquetStreamWriter(plan.out_dir / "cloud.parquet", cloud_schema,
                                      config_hash=cfg_hash, units=cloud_units)
        samp_w = ParquetStreamWriter(plan.out_dir / "samples.parquet", samples_schema,
                                     config_hash=cfg_hash,
                                     units=units_from_columns(samples_schema.names))
        t_loop = time.perf_counter()
        cloud_n, both = plan.cloud_samples, plan.model == "both"
        spec = dict(plan.cfg.spec)
        spec_col = {o: plan.primary(o) for o in spec}
        spec_idx = [(o, cols.index(spec_col[o]), lim) for o, lim in spec.items()]
        pose_out = {o: np.zeros(P, np.int64) for o in spec}
        any_out = {o: 0 for o in spec}

        iso_cols = ["AP_mm", "RP_mm", "APr_rad", "RPr_rad"]
        iso_stats = (PoseStats(P, iso_cols, n_samples_total=plan.nested[0])
                     if plan.nested is not None else None)

        def per_block(b, start, stop, x, vals):
            """On the worker (the error values already scanned): copies of what this
            thread writes and folds."""
            iso = None
            if iso_stats is not None:
                iso = iso_stats.scan(iso9283_block(vals[:, :, :8], plan.nested[1]),
                                     start=start // plan.nested[1])
            beyond = {}
            for o, j, lim in spec_idx:
                bad = np.abs(vals[:, :, j]) > lim        # NaN compares False: not counted
                beyond[o] = (bad.sum(axis=0), int(bad.any(axis=1).sum()))
            diff = None
            if both:
                d = vals[:, :, :8] - vals[:, :, 8:]
                diff = (np.abs(d).max(axis=(0, 1)), np.einsum("spc,spc->c", d, d))
            k = min(stop, cloud_n) - start
            keep = (x[:k].copy(), vals[:k].copy()) if k > 0 else None
            return start, stop, keep, diff, beyond, iso

        norms = plan.norm_columns
        auto_rounds = []
        for b0, b1 in _rounds(plan):
            for summary, (start, stop, keep, diff, beyond, iso) in iterate_blocks(
                    plan, workers, per_block, blocks=(b0, b1), stats=stats):
                stats.fold(summary)
                if iso is not None:
                    iso_stats.fold(iso)
                t1 = time.perf_counter()
                for o, (per_pose, n_any) in beyond.items():
                    pose_out[o] += per_pose
                    any_out[o] += n_any
                if diff is not None:
                    np.maximum(diff_max, diff[0], out=diff_max)
                    diff_ss += diff[1]
                if keep is not None:
                    x, vals = keep
                    S = vals.shape[0]
                    data = {"sample": np.repeat(np.arange(start, start + S), P),
                            "pose": np.tile(np.arange(P, dtype=np.int32), S),
                            "t_s": np.tile(t_s, S)}
                    flat = vals.reshape(S * P, len(cols))
                    for j, c in enumerate(cols):
                        data[c] = flat[:, j]
                    if flag_convergence:
                        data["converged"] = np.isfinite(flat[:, 0])
                    cloud_w.write(data)
                    sd = {"sample": np.arange(start, start + S)}
                    for j, n in enumerate(param_names):
                        sd[n] = x[:, j]
                    samp_w.write(sd)
                done = stop
                if progress is not None:
                    progress(done, plan.samples)
                timings["write_s"] += time.perf_counter() - t1
            if plan.auto is not None:
                n_done = min(b1 * sampling.BLOCK, plan.samples)
                widths = _p99_widths(stats, n_done, plan)
                auto_rounds.append({"samples": n_done, "p99_ci_width": widths})
                if all(w is not None and w <= lim for w, lim in
                       ((widths.get(plan.primary(c)), lim)
                        for c, lim in plan.auto.items())):
                    break
        plan.samples = done                        # samples: auto may stop early
        plan.cloud_samples = min(plan.cloud_samples, done)
        timings["pipeline_s"] = time.perf_counter() - t_loop
        res = stats.result()
        # distribution-free 95 % intervals of the p99 of the norms
        for c, (lo, hi) in quantile_interval(stats, 0.99, done, norms).items():
            res[f"{c}_p99_ci_low"], res[f"{c}_p99_ci_high"] = lo, hi
        t2 = time.perf_counter()
        summary = _summary_frame(plan, res, cols)
        extremes = trajectory_extremes(res, t_s, cols)
        checks = evaluate_checks(plan.cfg.checks, _check_columns(plan, extremes))
        record = _record(plan, workers, extremes, checks, started)
        bound = stats.quantile_error_bound()
        record["quantiles"] = {
            "method": "exact" if stats.exact else
                      f"histogram ({stats.n_bins} bins per pose and column)",
            "error_bound": {c: float(np.nanmax(bound[c])) if np.isfinite(bound[c]).any()
                            else None for c in cols}}
        record["p99_intervals"] = {}
        for c in norms:
            pose = extremes[c]["p99"]["pose"]
            if pose is not None:
                lo, hi = res[f"{c}_p99_ci_low"][pose], res[f"{c}_p99_ci_high"][pose]
                record["p99_intervals"][c] = {
                    "pose": pose, "value": extremes[c]["p99"]["value"],
                    "ci_low": float(lo), "ci_high": float(hi), "confidence": 0.95,
                    "widest": float(np.nanmax(res[f"{c}_p99_ci_high"]
                                              - res[f"{c}_p99_ci_low"]))}
        if plan.auto is not None:
            record["auto_samples"] = {"precision": plan.auto, "rounds": auto_rounds,
                                      "reached": len(auto_rounds) > 0 and all(
                                          (auto_rounds[-1]["p99_ci_width"].get(
                                              plan.primary(c)) or np.inf) <= lim
                                          for c, lim in plan.auto.items())}
        # non-finite results are left out of the statistics and counted here
        record["invalid_sample_poses"] = int(plan.samples * P - int(res["count"].sum()))
        if flag_convergence:
            miss = plan.samples - np.asarray(res["count"], dtype=np.int64)
            record["convergence"] = {
                "not_converged": int(miss.sum()),
                "poses_affected": int((miss > 0).sum()),
                "worst_pose": int(np.argmax(miss)) if miss.any() else None,
                "worst_pose_not_converged": int(miss.max()) if miss.size else 0,
                "tolerance_mm": plan.propagator.tolerance_mm,
                "note": "samples whose perturbed forward kinematics did not converge are "
                        "left out of every statistic and flagged converged = false in "
                        "cloud.parquet"}
        if plan.model == "both":
            n_vals = plan.samples * P
            record["model_difference"] = {
                c: {"max_abs": float(diff_max[j]), "rms": float(math.sqrt(diff_ss[j] / n_vals))}
                for j, c in enumerate(COLUMNS)}
        cloud_w.close()
        samp_w.close()
        meta = {"model": plan.model, "samples": plan.samples, "seed": plan.seed}
        write_parquet(plan.out_dir / "summary.parquet", summary,
                      units=units_from_columns(summary.columns), config_hash=cfg_hash,
                      extra_meta=meta)
        write_csv(plan.out_dir / "summary.csv", summary)
        if spec:
            qs = stats.quantiles([Q_LOW, Q_MID, Q_HIGH])
            cap = capability(spec, spec_col, pose_out, res["count"], any_out, plan.samples,
                             qs)
            write_parquet(plan.out_dir / "capability.parquet", cap["table"],
                          units={"limit": "mm or rad (see output)", "ppm": "1e-6"},
                          config_hash=cfg_hash,
                          extra_meta={"confidence": 0.95, "interval": "Clopper-Pearson"})
            record["files"].append("capability.parquet")
            record["capability"] = cap["overall"]
        if iso_stats is not None:
            iso_res = iso_stats.result()
            iso = {"pose": np.arange(P), "t_s": t_s, "units": iso_res["count"]}
            for c in iso_cols:
                for st in STATS:
                    iso[f"{c}_{st}"] = iso_res[f"{c}_{st}"]
            write_parquet(plan.out_dir / "iso9283.parquet", pd_frame(iso),
                          units=units_from_columns(list(iso)), config_hash=cfg_hash,
                          extra_meta={"robots": plan.nested[0], "motions": plan.nested[1]})
            record["files"].append("iso9283.parquet")
            record["iso9283"] = {"units": plan.nested[0], "motions": plan.nested[1],
                                 "model": "linear" if plan.model == "linear" else "exact",
                                 "trajectory_max": trajectory_extremes(iso_res, t_s,
                                                                       iso_cols)}
        wc = worst_case(plan.propagator, plan.sources)
        wc_table = {"pose": np.arange(P), "t_s": t_s}
        for k, c in enumerate(("dx_mm", "dy_mm", "dz_mm", "rx_rad", "ry_rad", "rz_rad")):
            wc_table[f"{c}_wc_min"] = wc["wc_min"][:, k]
            wc_table[f"{c}_wc_max"] = wc["wc_max"][:, k]
        for c in ("dpos_mm", "drot_rad"):
            for end in ("wc", "wc_upper", "wc_exact"):
                wc_table[f"{c}_{end}"] = wc[f"{c}_{end}"]
        write_parquet(plan.out_dir / "worstcase.parquet", pd_frame(wc_table),
                      units=units_from_columns(list(wc_table)), config_hash=cfg_hash,
                      extra_meta={"model": "first order over the tolerance region, exact "
                                  "model at the extreme points", "rtol": 1e-9})
        record["files"].append("worstcase.parquet")
        record["worst_case"] = {
            c: {"value": float(wc[f"{c}_wc"].max()), "pose": int(wc[f"{c}_wc"].argmax()),
                "t_s": float(t_s[int(wc[f"{c}_wc"].argmax())]),
                "certified_upper": float(wc[f"{c}_wc_upper"].max()),
                "exact_at_extreme": float(wc[f"{c}_wc_exact"][int(wc[f"{c}_wc"].argmax())])}
            for c in ("dpos_mm", "drot_rad")}
        contrib = contributions(plan.propagator.jacobian, plan.sources)
        write_parquet(plan.out_dir / "contributions.parquet", contrib_table(contrib),
                      units={"contribution": "output unit squared"}, config_hash=cfg_hash,
                      extra_meta={"model": "first order, independent sources"})
        record["files"].append("contributions.parquet")
        record["contributions"] = {out: ranking(contrib, out)
                                   for out in ("dpos_mm_ms", "drot_rad_ms")}
        record["contributions_by_source"] = {out: ranking_by_source(contrib, out)
                                             for out in ("dpos_mm_ms", "drot_rad_ms")}
        if plan.cfg.sampling.correlations:
            record["contributions_note"] = ("shares assume independent parameters; the "
                                            "correlated groups of sampling.correlations "
                                            "are not accounted for in them")
        if plan.xlsx:
            write_xlsx(plan.out_dir / "summary.xlsx",
                       {"summary": summary, "trajectory_max": _extremes_frame(extremes),
                        "checks": checks_frame(checks)})
            record["files"].append("summary.xlsx")
        timings["write_s"] += time.perf_counter() - t2
        timings["total_s"] = time.perf_counter() - t_start
        record["timings"] = {k: round(v, 4) for k, v in timings.items()}
        record["throughput_sample_poses_per_s"] = (
            plan.samples * P / max(timings["pipeline_s"], 1e-9))
        write_json(plan.out_dir / "run.json", record)
        if blas_limit is not None:
            blas_limit.restore_original_limits()
    except BaseException:
        if blas_limit is not None:
            blas_limit.restore_original_limits()
        for w in (cloud_w, samp_w):
            if w is not None:
                w.abort()
        raise
    return record


def _check_columns(plan: Plan, extremes: dict) -> dict:
    """The columns checks read: with ``model: linear`` a check on ``dpos_mm`` reads the
    run's ``dpos_mm_lin`` (the only model run), as ``spec:`` does."""
    if plan.model != "linear":
        return extremes
    out = dict(extremes)
    for c in COLUMNS:
        if c not in out and c + "_lin" in extremes:
            out[c] = extremes[c + "_lin"]
    return out


def _summary_frame(plan: Plan, res: dict, cols: list[str]):
    import pandas as pd

    T0 = plan.propagator.nominal
    rpy = rpy_from_matrix(T0[:, :3, :3])
    data = {"pose": np.arange(plan.propagator.n_poses), "t_s": plan.trajectory.t_s,
            "x_mm": T0[:, 0, 3], "y_mm": T0[:, 1, 3], "z_mm": T0[:, 2, 3],
            "roll_rad": rpy[:, 0], "pitch_rad": rpy[:, 1], "yaw_rad": rpy[:, 2]}
    if plan.parallel:
        mech = plan.propagator.mech
        for j, (name, jt) in enumerate(zip(mech.actuators, mech.actuator_types)):
            data[f"{name}_{'rad' if jt == 'R' else 'mm'}"] = plan.propagator.q_act[:, j]
    else:
        for j, (name, jt) in enumerate(zip(plan.chain.joint_names, plan.chain.joint_types)):
            data[f"{name}_{'rad' if jt == 'R' else 'mm'}"] = plan.trajectory.q[:, j]
    data["count"] = res["count"]
    if plan.parallel and plan.model != "linear":
        data["not_converged"] = plan.samples - np.asarray(res["count"])
    for c in cols:
        for st in STATS:
            data[f"{c}_{st}"] = res[f"{c}_{st}"]
        for end in ("p99_ci_low", "p99_ci_high"):
            if f"{c}_{end}" in res:
                data[f"{c}_{end}"] = res[f"{c}_{end}"]
    return pd.DataFrame(data)


def _extremes_frame(extremes: dict):
    """``trajectory_max`` as a long table: column, statistic, value, pose, t_s."""
    import pandas as pd

    rows = [{"column": c, "statistic": st, **v} for c, per in extremes.items()
            for st, v in per.items()]
    return pd.DataFrame(rows, columns=["column", "statistic", "value", "pose", "t_s"])


def pd_frame(data: dict):
    import pandas as pd

    return pd.DataFrame(data)


def checks_frame(checks: list[dict]):
    import pandas as pd

    return pd.DataFrame(checks, columns=["check", "column", "stat", "op", "limit", "value",
                                         "pose", "t_s", "passed"])


def rpy_from_matrix(R: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (R = Rz(yaw) Ry(pitch) Rx(roll)) of (..., 3, 3) -> (..., 3)."""
    pitch = np.arctan2(-R[..., 2, 0], np.hypot(R[..., 0, 0], R[..., 1, 0]))
    roll = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    yaw = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    return np.stack([roll, pitch, yaw], axis=-1)


def versions() -> dict:
    import numba
    import pandas
    import pyarrow
    import scipy

    return {"screwerr": __version__, "python": platform.python_version(),
            "numpy": np.__version__, "scipy": scipy.__version__,
            "pandas": pandas.__version__, "pyarrow": pyarrow.__version__,
            "numba": numba.__version__}


def describe_sources(plan: Plan) -> list[dict]:
    """One line per source: entry, kind, joints, parameter names and regions."""
    out = []
    for src in plan.sources:
        out.append({"entry": src.entry, "label": src.label, "source": src.kind,
                    "joints": (list(dict.fromkeys(p.joint for p in src.params))
                               if plan.parallel else
                               sorted({p.joint for p in src.params},
                                      key=plan.chain.joint_names.index)),
                    "parameters": [{"name": p.name, "distribution": p.dist.kind,
                                    "low": p.dist.low, "high": p.dist.high,
                                    "sigma": (p.dist.sigma if p.dist.kind in
                                              ("normal", "truncnormal") else None)}
                                   for p in src.params]})
    return out


def _mechanism_record(plan: Plan) -> dict:
    if not plan.parallel:
        return {"kind": "serial", "convention": plan.chain.convention,
                "joints": plan.chain.joint_names}
    prop = plan.propagator
    mech = prop.mech
    return {"kind": mech.kind, "limbs": [limb.name for limb in mech.limbs],
            "actuators": mech.actuators, "solver": prop.solver,
            "newton_tolerance_mm": prop.tolerance_mm, "geometry": mech.description}


def _record(plan: Plan, workers: int, extremes: dict, checks: list, started: str) -> dict:
    cfg = plan.cfg
    return {
        "screwerr_version": __version__,
        "name": cfg.name,
        "config_file": str(cfg.source_path),
        "config_hash": cfg.config_hash,
        "overrides": plan.overrides,
        "config": cfg.raw,
        "mechanism": _mechanism_record(plan),
        "model": plan.model,
        "samples": plan.samples,
        "seed": plan.seed,
        "method": plan.method,
        "block_size": plan.block_size,
        "workers": workers,
        "n_poses": plan.propagator.n_poses,
        "cloud_samples": plan.cloud_samples,
        "parameters": [p.name for p in plan.params],
        "sources": describe_sources(plan),
        "columns": plan.columns,
        "trajectory_max": extremes,
        "checks": checks,
        "checks_passed": all(c["passed"] for c in checks),
        "started": started,
        "finished": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "versions": versions(),
        "host": {"cpus": os.cpu_count(), "machine": platform.machine()},
        "files": ["cloud.parquet", "samples.parquet", "summary.parquet", "summary.csv",
                  "run.json"],
    }

