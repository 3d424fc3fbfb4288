"""One study: config -> plan (mechanism, sources, trajectory, propagator) -> blocks ->
statistics and result products -> the results directory.

``prepare`` does every check that can fail on bad input (so nothing is written for it).
``run`` refuses a study too large for the machine (:func:`check_resources`), opens the
results directory as a transaction (:mod:`screwerr.results.transaction`), samples in
fixed blocks (:mod:`screwerr.sampling.blocks`) computed on ``workers`` threads
(:mod:`screwerr.execution`), each scanned into the statistics as it is computed and
handed to every result product (:mod:`screwerr.products`); the block summaries are
folded in block order, so the numbers do not depend on the worker count or batch size.
It names no product: each writes its own files and its part of ``run.json``.
"""

from __future__ import annotations

import math
import os
import platform
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable

import numpy as np

from screwerr import __version__
from screwerr.errors import InputError
from screwerr.maths import lie
from screwerr.model.mechanisms import serial
from screwerr.model.sources import ScrewMap, build_sources
from screwerr.products.checks import evaluate_checks
from screwerr.propagation.elastic import EL_COLUMNS
from screwerr.propagation.serial import COLUMNS, SerialPropagator
from screwerr.sampling import blocks as sampling
from screwerr.trajectory.joint import from_config as trajectory_from_config


# the default cap of cloud.parquet (SPEC.md): the first CLOUD_SAMPLES samples, at most
# CLOUD_ROWS rows (sample-poses); output.cloud.samples sets it, `all` lifts it
CLOUD_SAMPLES = 1000
CLOUD_ROWS = 1_000_000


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
    scheduler: str | None = None      # a Dask scheduler address, "local", or None
    scheduler_source: str = ""        # where it was set (flag, config key, environment)
    mechanics: object = None          # loads and compliance (screwerr.mechanics), or None

    @property
    def elastic(self):
        """The elastic deflection composed into every sample-pose
        (:class:`~screwerr.propagation.elastic.Elastic`), or None."""
        return getattr(self.mechanics, "elastic", None)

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
        """The columns of every block's values (S, P, C): the error columns of the
        model(s) (the totals, with loads and compliance)."""
        if self.model == "exact":
            return list(COLUMNS)
        if self.model == "linear":
            return [c + "_lin" for c in COLUMNS]
        return list(COLUMNS) + [c + "_lin" for c in COLUMNS]

    @property
    def constant_columns(self) -> dict[str, np.ndarray]:
        """Columns the same for every sample, (P,) each, reported beside :attr:`columns`
        but not computed per sample: the elastic deflection of a deterministic load."""
        el = self.elastic
        return el.constant_columns() if el is not None and not el.random else {}

    @property
    def report_columns(self) -> list[str]:
        """Every error column a run reports: :attr:`columns`, then the elastic ones (their
        statistics from the deflection itself, constant or affine in a random payload
        mass: :mod:`screwerr.products.elastic_stats`)."""
        return self.columns + (list(EL_COLUMNS) if self.elastic is not None else [])


def prepare(cfg, *, samples: int | None = None, seed: int | None = None,
            model: str | None = None, out: str | Path | None = None,
            overrides=(), xlsx: bool | None = None, scheduler: str | None = None) -> Plan:
    """Resolve a validated config into a :class:`Plan` (raises ScrewerrError on bad input).

    ``scheduler`` (``--scheduler``) before the config's ``execution.scheduler`` before the
    environment's ``DASK_SCHEDULER_ADDRESS``: where the blocks run (None: in-process)."""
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
    pay = cfg.loads.payload if cfg.loads is not None else None
    if pay is not None and pay.mass_dist is not None:
        from screwerr.model.sources import payload

        sources = sources + [payload.make(pay.mass_dist)]
    from screwerr.mechanics import prepare_mechanics

    mechanics = prepare_mechanics(cfg, {"chain": chain, "prop": prop, "trajectory": traj,
                                        "params": [p for s in sources for p in s.params]})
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
    if cloud is None:
        cloud_n = min(n, CLOUD_SAMPLES, max(1, CLOUD_ROWS // prop.n_poses))
    else:
        cloud_n = n if cloud == "all" else min(int(cloud), n)
    if out is not None:
        if not str(out).strip():
            from screwerr.results.transaction import check_target

            check_target(str(out))              # an empty --out: refused, named
        out_dir = Path(out)
    elif cfg.output.dir:
        out_dir = Path(cfg.output.dir)
    else:
        out_dir = Path("results") / cfg.name
    seed = int(seed if seed is not None else cfg.sampling.seed)
    if seed < 0:
        raise InputError(f"--seed must be 0 or more (numpy seeds are non-negative), "
                         f"got {seed}")
    batch = cfg.sampling.batch
    batch_blocks = max(1, math.ceil(batch / sampling.BLOCK)) if batch else 1
    build_copula(cfg, [p for s in sources for p in s.params])     # bad names: exit 2 now
    address, where = resolve_scheduler(cfg, scheduler)
    _check_elastic_checks(cfg, mechanics)
    plan = Plan(cfg, chain, sources, traj, prop, n, seed,
                cfg.sampling.method, model, out_dir, cloud_n, batch_blocks,
                list(overrides), bool(cfg.output.xlsx if xlsx is None else xlsx), auto,
                nested, block_size, address, where, mechanics)
    if cfg.output.cloud.url is not None:
        from screwerr.products.cloud import check_url

        check_url(plan)
    return plan


def _check_elastic_checks(cfg, mechanics) -> None:
    """A check on an elastic column needs the deflection: loads and compliance both."""
    from screwerr.config.loader import line_of
    from screwerr.errors import ConfigError
    from screwerr.products.checks import ELASTIC_COLUMNS

    if getattr(mechanics, "elastic", None) is not None:
        return
    for k, c in enumerate(cfg.checks):
        if c.column in ELASTIC_COLUMNS:
            raise ConfigError(f"check '{c.text}': the elastic column '{c.column}' needs "
                              f"the deflection under load: loads: and compliance: both",
                              file=str(cfg.source_path), path=f"checks.{k}",
                              line=line_of(cfg, f"checks.{k}"))


def resolve_scheduler(cfg, flag: str | None) -> tuple[str | None, str]:
    """(address or None, where it was set): ``--scheduler``, else the config's
    ``execution.scheduler`` (checked by the schema), else ``DASK_SCHEDULER_ADDRESS``
    (SPEC.md). A bad flag or variable is bad input naming where it came from."""
    from screwerr.config._fields import scheduler_problem

    if flag is not None:
        where = "--scheduler"
        value = flag
    elif cfg.execution.scheduler is not None:
        return cfg.execution.scheduler, f"{cfg.source_path}, key 'execution.scheduler'"
    else:
        value = os.environ.get("DASK_SCHEDULER_ADDRESS", "")
        where = "the environment variable DASK_SCHEDULER_ADDRESS"
        if not value.strip():
            return None, ""
    problem = scheduler_problem(value)
    if problem:
        hint = ("; unset it to run in-process" if where.startswith("the environment")
                else "")
        raise InputError(f"{where}: {problem}{hint}")
    return value.strip(), where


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
        from screwerr.config.loader import line_of

        raise ConfigError(str(exc), file=str(cfg.source_path), path="trajectory",
                          line=line_of(cfg, "trajectory")) from None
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


# -- the run ---------------------------------------------------------------------------
def run(plan: Plan, *, workers: int = 1,
        progress: Callable[[int, int], None] | None = None,
        notify: Callable[[str], None] | None = None, executor=None) -> dict:
    """Run a prepared study and commit its results directory; returns the run record.

    ``progress(done, total)`` is called after each block (samples); ``notify("compiling")``
    before the kernels are compiled (first run only: numba caches them on disk). The
    results directory is replaced whole or not at all (:mod:`screwerr.results.transaction`);
    problems of the machine (disk full, read-only, a locked directory, a study too large
    for memory or disk) raise :class:`~screwerr.errors.InputError` naming the path or the
    figure; a run whose every sample-pose is invalid raises :class:`RunError`.

    With ``plan.scheduler`` the blocks run on a Dask cluster
    (:mod:`screwerr.execution.distributed`): ``executor``, a connected
    :class:`~screwerr.execution.distributed.DaskExecutor` (a sweep's, which has queued
    this plan), else one made for this run and closed at its end."""
    from screwerr.results.transaction import environment_error, is_environment_error

    own = None
    try:
        # in the try: a sweep's executor has queued this plan's tasks, which a refusal
        # must release (else they fill the window and the next point finds none)
        check_resources(plan, workers if plan.scheduler in (None, "local") else 1)
        if plan.scheduler is not None and executor is None:
            from screwerr.execution.distributed import DaskExecutor

            executor = own = DaskExecutor(plan.scheduler, workers,
                                          source=plan.scheduler_source)
        return _run(plan, workers, progress, notify, executor)
    except BaseException as exc:
        if is_environment_error(exc):
            raise environment_error(exc, plan.out_dir) from None
        raise
    finally:
        if executor is not None:
            executor.release(plan)                # what is left of its tasks
        if own is not None:
            own.close()


def _run(plan: Plan, workers, progress, notify, executor) -> dict:
    from threadpoolctl import threadpool_limits

    from screwerr.execution import blocks as engine
    from screwerr.products import for_plan
    from screwerr.results.transaction import ResultsDir
    from screwerr.statistics.streaming import PoseStats

    t_start = time.perf_counter()
    started = datetime.now(timezone.utc).isoformat(timespec="seconds")
    products = []
    try:
        with ResultsDir.open(plan.out_dir) as rd:
            if notify is not None and engine.needs_compile(plan):
                notify("compiling")
            timings = {"compile_s": engine.warm_up(plan), "pipeline_s": 0.0,
                       "write_s": 0.0}
            if executor is not None and not executor.expects(plan):
                from screwerr.products.cloud import cloud_spool

                spool = cloud_spool(plan, rd, "cloud")
                executor.expect(plan, _rounds(plan), spool)
            stats = PoseStats(plan.propagator.n_poses, plan.columns,
                              n_samples_total=plan.samples)
            products = for_plan(plan)
            # one BLAS thread always: more would oversubscribe the cores under our
            # workers, and a BLAS product's last bits depend on its thread count
            with threadpool_limits(1):
                for p in products:
                    p.begin(rd.stage)
                t_loop = time.perf_counter()
                done, auto_rounds = _sample(plan, workers, stats, products, progress,
                                            timings, executor)
                timings["pipeline_s"] = time.perf_counter() - t_loop
                t_end = time.perf_counter()
                fin = _finish_statistics(plan, stats, done, products)
                record = _record(plan, workers, fin, started)
                record.update(_validity(plan, fin))
                if auto_rounds is not None:
                    record["auto_samples"] = _auto_record(plan, auto_rounds)
                if executor is not None:
                    record["execution"] = {**executor.describe(),
                                           **executor.job_record(plan)}
                for p in products:
                    record.update(p.finish(fin, rd.stage))
            timings["write_s"] += time.perf_counter() - t_end
            timings["total_s"] = time.perf_counter() - t_start
            record["timings"] = {k: round(v, 4) for k, v in timings.items()}
            record["throughput_sample_poses_per_s"] = (
                done * plan.propagator.n_poses / max(timings["pipeline_s"], 1e-9))
            rd.commit(record)
    except BaseException:
        for p in products:
            p.abort()
        raise
    return record


class RunError(InputError):
    """A run that cannot give a result: every sample-pose invalid."""


def _sample(plan: Plan, workers: int, stats, products, progress, timings,
            executor=None):
    """The block loop: every block computed on ``workers`` threads (or the tasks of a
    Dask ``executor``), scanned into ``stats``, handed to every product; folded in block
    order. Returns (samples run, the rounds of ``samples: auto`` or None)."""
    from screwerr.execution.local import iterate_blocks

    def per_block(b, start, stop, x, vals):
        return stop, [p.block(b, start, stop, x, vals) for p in products]

    done, auto_rounds = 0, ([] if plan.auto is not None else None)
    for b0, b1 in _rounds(plan):
        if executor is None:
            items = iterate_blocks(plan, workers, per_block, blocks=(b0, b1), stats=stats)
        else:
            items = executor.blocks(plan, (b0, b1), stats, products, progress, done)
        for summary, (stop, parts) in items:
            stats.fold(summary)
            t1 = time.perf_counter()
            for p, part in zip(products, parts):
                if part is not None:
                    p.fold(part)
            done = stop
            if progress is not None and executor is None:
                progress(done, plan.samples)
            timings["write_s"] += time.perf_counter() - t1
        if auto_rounds is not None:
            widths = _p99_widths(stats, done, plan)
            auto_rounds.append({"samples": done, "p99_ci_width": widths})
            if _auto_reached(plan, widths):
                break
    return done, auto_rounds


def _finish_statistics(plan: Plan, stats, done: int, products=()):
    """The statistics of the error columns at the end, with the distribution-free 95 %
    intervals of the p99 of the norms (and the statistics products compute themselves,
    :meth:`~screwerr.products.base.Product.statistics`), their trajectory extremes and
    the checks."""
    from screwerr.products import Finished
    from screwerr.statistics.streaming import quantile_interval, trajectory_extremes

    res = stats.result()
    for c, (lo, hi) in quantile_interval(stats, 0.99, done, plan.norm_columns).items():
        res[f"{c}_p99_ci_low"], res[f"{c}_p99_ci_high"] = lo, hi
    if plan.constant_columns:
        res.update(plan.elastic.constant_stats())
    for p in products:
        res.update(p.statistics(done))
    extremes = trajectory_extremes(res, plan.trajectory.t_s, plan.report_columns)
    checks = evaluate_checks(plan.cfg.checks, _check_columns(plan, extremes))
    return Finished(plan, stats, res, extremes, checks, done)


def _validity(plan: Plan, fin) -> dict:
    """Non-finite results are left out of the statistics and counted; a run with no
    valid sample-pose at all fails (RunError) naming why."""
    P = plan.propagator.n_poses
    count = np.asarray(fin.res["count"], dtype=np.int64)
    out = {"invalid_sample_poses": int(fin.samples * P - int(count.sum()))}
    flag_convergence = plan.parallel and plan.model != "linear"
    if flag_convergence:
        miss = fin.samples - count
        out["convergence"] = {
            "not_converged": int(miss.sum()),
            "poses_affected": int((miss > 0).sum()),
            "worst_pose": int(np.argmax(miss)) if miss.any() else None,
            "worst_pose_not_converged": int(miss.max()) if miss.size else 0,
            "tolerance_mm": plan.propagator.tolerance_mm,
            "note": "samples whose perturbed forward kinematics did not converge are "
                    "left out of every statistic and flagged converged = false in "
                    "cloud.parquet"}
    if count.sum() == 0:
        why = ("the perturbed forward kinematics converged for no sample at any pose "
               "(the errors may move the mechanism out of its assembly mode: check the "
               "tolerance sizes)" if flag_convergence else
               "every error value was NaN or infinite (check the tolerance sizes)")
        raise RunError(f"{plan.cfg.source_path}: no valid sample-pose in "
                       f"{fin.samples} samples x {P} poses: {why}; nothing was written")
    return out


def _rounds(plan: Plan) -> list[tuple[int, int]]:
    """Block ranges to run: all at once, or for ``samples: auto`` rounds of 8, 16, 32 ...
    blocks in all (each round adds as many samples as ran before it)."""
    nb = sampling.n_blocks(plan.samples, plan.block_size)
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

    out = {}
    for c, (lo, hi) in quantile_interval(stats, 0.99, n, plan.norm_columns).items():
        w = hi - lo
        out[c] = float(np.nanmax(w)) if np.isfinite(w).any() else None
    return out


def _auto_reached(plan: Plan, widths: dict) -> bool:
    return all((widths.get(plan.primary(c)) or np.inf) <= lim
               for c, lim in plan.auto.items())


def _auto_record(plan: Plan, rounds: list[dict]) -> dict:
    return {"precision": plan.auto, "rounds": rounds,
            "reached": bool(rounds) and _auto_reached(plan, rounds[-1]["p99_ci_width"])}


# -- resources -------------------------------------------------------------------------
def memory_estimate(plan: Plan, workers: int) -> int:
    """Bytes a run of ``plan`` on ``workers`` threads holds at most (statistics,
    block buffers and propagator work arrays), beside the ~0.4 GB of the libraries."""
    P, C, B = plan.propagator.n_poses, len(plan.columns), plan.block_size
    m = max(plan.propagator.m, 1)
    n_bins = 4096
    per_worker = (8 * P * C * n_bins              # the histogram set of a scan
                  + 2 * B * P * C                 # its bin indexes
                  + 2 * 8 * B * P * C             # block buffer and model work arrays
                  + 8 * B * (m + 6 * P))          # screw magnitudes, first-order rows
    base = 8 * P * (C + 2) * (n_bins // 2)        # the merged histograms at the end
    if plan.samples * P <= 200_000:               # exact quantiles keep every value
        base += 8 * plan.samples * P * C
    return workers * per_worker + base + 8 * P * 6 * m * 4


def available_memory() -> int:
    """Bytes this process may still allocate: MemAvailable, capped by RLIMIT_AS."""
    avail = 1 << 62
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    avail = int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        import resource

        soft, _ = resource.getrlimit(resource.RLIMIT_AS)
        if soft != resource.RLIM_INFINITY:
            with open("/proc/self/statm") as f:
                used = int(f.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
            avail = min(avail, soft - used)
    except (OSError, ValueError, ImportError):
        pass
    return avail


def check_resources(plan: Plan, workers: int) -> None:
    """Refuse, before anything runs, a study that would not fit this machine's memory or
    its cloud the disk (InputError with the estimate)."""
    from screwerr.products.cloud import cloud_bytes
    from screwerr.results.transaction import free_bytes

    need, have = memory_estimate(plan, workers), available_memory()
    if need > have:
        raise InputError(
            f"{plan.cfg.source_path}: this study needs about {need / 2**30:.3g} GiB of "
            f"memory ({plan.propagator.n_poses} poses x {len(plan.columns)} columns of "
            f"per-pose statistics on {workers} worker(s)), but only "
            f"{max(have, 0) / 2**30:.3g} GiB is available; use fewer poses or "
            f"--workers, or a larger machine")
    if plan.cfg.output.cloud.url is not None:
        return                                   # the cloud goes to its URL, not here
    size = cloud_bytes(plan.cloud_samples, plan.propagator.n_poses,
                       len(plan.report_columns), len(plan.params))
    free = free_bytes(plan.out_dir)
    if size > 0.9 * free:
        which = ("output.cloud.samples: all" if plan.cfg.output.cloud.samples == "all"
                 else f"output.cloud.samples = {plan.cloud_samples}")
        raise InputError(
            f"{plan.cfg.source_path}: the error cloud ({which}: {plan.cloud_samples} "
            f"samples x {plan.propagator.n_poses} poses) would take about "
            f"{size / 2**30:.3g} GiB, but only {free / 2**30:.3g} GiB is free at "
            f"'{plan.out_dir}'; set output.cloud.samples lower (the statistics cover "
            f"every sample whatever goes into the cloud)")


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


def _version_of(module: str) -> str:
    """A package's version without importing it where a run did not (pandas: ~0.2 s)."""
    import sys

    if module in sys.modules:
        return sys.modules[module].__version__
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(module)
    except PackageNotFoundError:                      # pragma: no cover - a source tree
        return __import__(module).__version__


def versions() -> dict:
    import numba
    import pyarrow
    import scipy

    return {"screwerr": __version__, "python": platform.python_version(),
            "numpy": np.__version__, "scipy": scipy.__version__,
            "pandas": _version_of("pandas"), "pyarrow": pyarrow.__version__,
            "numba": numba.__version__}


def describe_sources(plan: Plan) -> list[dict]:
    """One line per source: entry, kind, joints, parameter names and regions."""
    out = []
    for src in plan.sources:
        out.append({"entry": src.entry, "label": src.label, "source": src.kind,
                    "joints": (list(dict.fromkeys(p.joint for p in src.params))
                               if plan.parallel or src.kind == "payload" else
                               sorted({p.joint for p in src.params},
                                      key=plan.chain.joint_names.index)),
                    "parameters": [{"name": p.name, "distribution": p.dist.kind,
                                    "low": p.dist.low, "high": p.dist.high,
                                    "sigma": (p.dist.sigma if p.dist.kind in
                                              ("normal", "truncnormal") else None)}
                                   for p in src.params]})
        entry = plan.cfg.tolerances[src.entry] if isinstance(src.entry, int) else None
        if getattr(entry, "source", None) == "clearance" and hasattr(entry, "fit_kind"):
            lo, hi = entry.clearance_range_mm
            out[-1]["fit"] = {"designation": entry.fit, "kind": entry.fit_kind,
                              "clearance_min_um": lo * 1000.0,
                              "clearance_max_um": hi * 1000.0, "note": entry.fit_note}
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


def _record(plan: Plan, workers: int, fin, started: str) -> dict:
    """The core of ``run.json``; products add their parts, the results directory its
    ``manifest`` and ``files``."""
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
        "samples": fin.samples,
        "samples_requested": plan.samples,
        "seed": plan.seed,
        "method": plan.method,
        "block_size": plan.block_size,
        "workers": workers,
        "n_poses": plan.propagator.n_poses,
        "cloud_samples": min(plan.cloud_samples, fin.samples),
        "parameters": [p.name for p in plan.params],
        "sources": describe_sources(plan),
        "columns": plan.report_columns,
        "trajectory_max": fin.extremes,
        "checks": fin.checks,
        "checks_passed": all(c["passed"] for c in fin.checks),
        "started": started,
        "finished": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "versions": versions(),
        "host": {"cpus": os.cpu_count(), "machine": platform.machine()},
    }
