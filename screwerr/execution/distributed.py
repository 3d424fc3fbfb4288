"""Runs and sweeps on a Dask distributed cluster (``--scheduler``, SPEC.md "Beyond one
machine"). Imported only when a scheduler is asked for: nothing of Dask is imported
otherwise.

A task is a range of sample blocks of one plan (a sweep: of every point's plan, all in
one stream). On the worker it computes its blocks as the in-process engine does
(:func:`~screwerr.execution.blocks.compute_block`, each block scanned into a
:class:`~screwerr.statistics.streaming.PoseStats` of the client's parameters), and
returns a :class:`TaskResult`: the block summaries, what each product's ``block`` made
of each block, the quantile state of its rows (one
:class:`~screwerr.statistics.streaming.StatsPartial`) and the products' own partials
(``Product.task_partial``). The client merges the partials as tasks finish, in any
order, and folds the summaries and products' parts in block order, so the results are
bit for bit those of an in-process run, whatever the workers, their order or a retried
task (each block draws from its own random stream). Memory on the client is one merged
histogram set (poses x columns x bins) and the results of at most ``window`` tasks,
whatever the sample count.

Faults: Dask reruns the tasks of a lost worker (the same bits); a scheduler that
cannot be reached, or has no workers, is bad input (exit 2, naming the address); an
interrupt cancels the run's futures and leaves the cluster as it was.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import threading
import time
import uuid
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from screwerr.errors import InputError

# sample-poses a task computes at least (about two seconds of one core for a serial arm):
# the per-task costs (Dask's few ms, the quantile partial: made in ~0.05 s on the worker,
# up to ~10 MB sent, merged in ~0.02 s on the client) must be small beside it
TASK_SAMPLE_POSES = 40_000_000
# ... and samples per task per value column, so that a task's histogram partial (about
# n_poses x n_columns x n_bins bytes) is small beside the values it summarises
TASK_SAMPLES_PER_COLUMN = 8192
# tasks per worker thread at least, where the blocks allow (load balance)
TASKS_PER_THREAD = 4
CONNECT_TIMEOUT_S = 10.0
WORKER_WAIT_S = 30.0

_WARM: set[str] = set()                  # plans warmed up in this (worker) process
_WARM_LOCK = threading.Lock()


@dataclass
class TaskResult:
    """What one task sends back: blocks ``b0 .. b1`` (sample rows ``start .. stop``),
    their summaries (without min and max: ``extremes`` has them for all the blocks) and
    products' parts in block order, the quantile partial of their rows, the products'
    partials (``Product.task_partial``, None where a product keeps
    nothing), the seconds of computing and an estimate of the bytes of the arrays."""

    b0: int
    b1: int
    start: int
    stop: int
    summaries: list
    parts: list                 # per block: [part per product]
    stats: Any                  # StatsPartial
    product_partials: list
    compute_s: float
    worker: str = ""
    extremes: tuple = (None, None)   # the blocks' min and max (P, C), reduced in order
    nbytes: int = 0


def run_task(plan, b0: int, b1: int, stage: str | None) -> TaskResult:
    """On a worker: compute blocks ``b0 .. b1`` of ``plan`` (see the module docstring).
    ``stage``: the staging results directory, for products that write there themselves
    (a partitioned cloud); it must be visible to the worker (a shared path)."""
    from threadpoolctl import threadpool_limits

    from screwerr.execution.blocks import compute_block, warm_up
    from screwerr.errors import ScrewerrError
    from screwerr.products import product_classes
    from screwerr.statistics.streaming import PoseStats

    token = getattr(plan, "token", None) or "?"
    with _WARM_LOCK:
        if token not in _WARM:
            warm_up(plan)
            _WARM.add(token)
    t0 = time.perf_counter()
    products = [cls(plan) for cls in product_classes() if cls.applies(plan)]
    try:
        for p in products:
            p.on_worker(stage, b0)
        stats = PoseStats(**stats_params(plan))
        n, size = plan.samples, plan.block_size
        P, C = plan.propagator.n_poses, len(plan.columns)
        buf = np.empty((size, P, C))
        summaries, parts = [], []
        with threadpool_limits(1):
            for b in range(b0, b1):
                s, e = b * size, min((b + 1) * size, n)
                scan = stats.scanner(buf[:e - s], start=s)
                x, vals = compute_block(plan, b, s, e, buf, scan=scan)
                summaries.append(scan.close())
                parts.append([p.block(b, s, e, x, vals) for p in products])
        partials = [p.task_partial() for p in products]
    except ScrewerrError as exc:      # as a plain InputError: it unpickles on the client
        for p in products:
            p.abort()
        raise InputError(str(exc)) from None
    except BaseException:
        for p in products:
            p.abort()
        raise
    summaries, mn, mx = PoseStats.reduce_extremes(summaries)    # 40 % fewer bytes
    res = TaskResult(b0, b1, b0 * size, min(b1 * size, n), summaries, parts,
                     stats.partial(), partials, time.perf_counter() - t0,
                     _worker_name(), extremes=(mn, mx))
    res.nbytes = _nbytes(res)
    return res


def stats_params(plan) -> dict:
    """The parameters of the run's :class:`PoseStats` of the error columns (the client's
    and every worker's: a partial merges only into one made alike)."""
    return {"n_poses": plan.propagator.n_poses, "columns": list(plan.columns),
            "n_samples_total": plan.samples}


def task_ranges(plan, rounds: list[tuple[int, int]], threads: int) -> "TaskList":
    """The block ranges of the tasks of ``plan`` (a :class:`TaskList`): within each
    round (``samples: auto`` rounds must end on task edges), ``sampling.batch`` samples
    each where the config sets it (in whole blocks), else about ``max(TASK_SAMPLE_POSES
    / poses, TASK_SAMPLES_PER_COLUMN * columns)`` samples, fewer where that leaves fewer
    than ``TASKS_PER_THREAD`` tasks per thread."""
    P, C, B = plan.propagator.n_poses, len(plan.columns), plan.block_size
    batch = getattr(getattr(getattr(plan, "cfg", None), "sampling", None), "batch", None)
    if batch:
        per, balance = plan.batch_blocks, False
    else:
        per = max(1, math.ceil(max(TASK_SAMPLE_POSES / P, TASK_SAMPLES_PER_COLUMN * C)
                               / B))
        balance = True
    segments = []
    for b0, b1 in rounds:
        nb = b1 - b0
        k = per if not balance else max(
            1, min(per, math.ceil(nb / (TASKS_PER_THREAD * max(threads, 1)))))
        segments.append((b0, b1, k))
    return TaskList(segments)


class TaskList:
    """The block ranges of a plan's tasks, made on demand from each round's ``(b0, b1,
    blocks per task)``: a study of 1e12 samples has millions of tasks, which as a list
    took 1.2 GB of the client's memory and seconds to make. A sequence: ``len``,
    ``[i]``, iteration, slices; :meth:`within` gives the indexes of a round's tasks."""

    def __init__(self, segments: list[tuple[int, int, int]]) -> None:
        self._segs, self._firsts, n = [], [], 0     # (b0, b1, k), first task index of each
        for b0, b1, k in segments:
            if b1 > b0:
                self._segs.append((b0, b1, k))
                self._firsts.append(n)
                n += -(-(b1 - b0) // k)
        self._n = n

    def __len__(self) -> int:
        return self._n

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(self._n))]
        if i < 0:
            i += self._n
        if not 0 <= i < self._n:
            raise IndexError(i)
        import bisect

        s = bisect.bisect_right(self._firsts, i) - 1
        b0, b1, k = self._segs[s]
        a = b0 + (i - self._firsts[s]) * k
        return a, min(a + k, b1)

    def __iter__(self):
        for b0, b1, k in self._segs:
            for a in range(b0, b1, k):
                yield a, min(a + k, b1)

    def within(self, rng: tuple[int, int]) -> range:
        """The indexes of the tasks whose blocks lie in ``rng`` (contiguous: tasks run
        in block order)."""
        import bisect

        lo = bisect.bisect_left(self, rng[0], key=lambda t: t[0])
        hi = bisect.bisect_right(self, rng[1], key=lambda t: t[1])
        return range(lo, max(lo, hi))

    def max_blocks(self) -> int:
        return max((min(k, b1 - b0) for b0, b1, k in self._segs), default=0)


@dataclass
class _Job:
    plan: Any
    tasks: TaskList
    stage: str | None
    key: str = ""                                   # prefix of its tasks' Dask keys
    plan_future: Any = None
    futures: dict = field(default_factory=dict)     # task index -> future
    results: dict = field(default_factory=dict)     # task index -> TaskResult (gathered)
    next_fold: int = 0
    stats: dict = field(default_factory=lambda: {"tasks": 0, "bytes": 0,
                                                 "compute_s": 0.0, "merge_s": 0.0,
                                                 "workers": set(), "blocks": 0})


class DaskExecutor:
    """A connection to a Dask cluster for one run or one sweep (a context manager):
    ``local`` starts a :class:`distributed.LocalCluster` of ``workers`` processes of one
    thread each (closed at the end); an address connects to a running scheduler."""

    def __init__(self, address: str, workers: int = 1, *, source: str = "--scheduler",
                 window: int | None = None) -> None:
        self.address = address
        self.source = source
        self.cluster = None
        self.client = self._connect(address, workers)
        self.threads = max(1, sum(self.client.nthreads().values()))
        self.window = window or max(4, 3 * self.threads)
        self._jobs: dict[str, _Job] = {}
        # [job token, next task index, end] runs of tasks not yet submitted, in order
        self._stream: list[list] = []
        self._in_flight = 0
        self._runs = 0

    # -- connection ----------------------------------------------------------------
    def _connect(self, address: str, workers: int):
        try:
            import distributed
        except ImportError:
            raise InputError(f"{self.source} asks for a Dask cluster ({address}), but Dask "
                             f"distributed is not installed here; install it with "
                             f"pip install 'screwerr[dask]'") from None

        logging.getLogger("distributed").setLevel(logging.ERROR)
        if address == "local":
            with _sigint_held() as interrupted:
                try:
                    self.cluster = distributed.LocalCluster(
                        n_workers=max(1, workers), threads_per_worker=1, processes=True,
                        dashboard_address=":0", silence_logs=logging.ERROR)
                    client = distributed.Client(self.cluster)
                except Exception as exc:
                    self._close_cluster()
                    if interrupted:               # it failed because of the Ctrl-C
                        raise KeyboardInterrupt from None
                    raise InputError(f"could not start a local Dask cluster of "
                                     f"{workers} worker process(es): {exc}") from None
                except BaseException:
                    self._close_cluster()
                    raise
            if interrupted:                   # Ctrl-C during the start: now it is up
                client.close()
                self._close_cluster()
                raise KeyboardInterrupt
            return client
        # Dask's own setting, where the user made one; else ours (Dask's 30 s is long
        # to learn of a typing error)
        timeout = (os.environ.get("DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT")
                   or f"{CONNECT_TIMEOUT_S:g}s")
        try:
            from dask.utils import parse_timedelta

            timeout_s = float(parse_timedelta(timeout, default="seconds"))
        except (ValueError, KeyError, TypeError):
            raise InputError(f"the environment variable "
                             f"DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT: expected a "
                             f"duration like 10s, got {timeout!r}") from None
        try:
            if not address.startswith("inproc://"):
                _probe(address, timeout_s)
            client = distributed.Client(address, timeout=timeout)
        except Exception as exc:
            hint = ("an inproc:// address names a scheduler inside this same Python "
                    "process (a LocalCluster(processes=False)); use tcp://host:port"
                    if address.startswith("inproc://") else
                    f"start one with 'dask scheduler' and 'dask worker {address}'")
            raise InputError(
                f"cannot reach the Dask scheduler at {address} (from {self.source}) "
                f"within {timeout}: {exc}; {hint}, or use --scheduler local") from None
        try:
            client.wait_for_workers(1, timeout=WORKER_WAIT_S)
        except Exception:
            client.close()
            raise InputError(f"the Dask scheduler at {address} (from {self.source}) has "
                             f"no workers after {WORKER_WAIT_S:g} s; start some with "
                             f"'dask worker {address}'") from None
        except BaseException:                            # Ctrl-C while waiting
            client.close()
            raise
        try:
            _check_workers(client, address)
        except BaseException:
            client.close()
            raise
        return client

    def _close_cluster(self) -> None:
        if self.cluster is not None:
            try:
                self.cluster.close()
            except Exception:                            # pragma: no cover
                pass
            self.cluster = None

    def close(self) -> None:
        """Cancel what is left and disconnect (a local cluster is shut down)."""
        try:
            pending = [f for j in self._jobs.values() for f in j.futures.values()]
            if pending:
                self.client.cancel(pending, force=True)
            self.client.close()
        except Exception:                                # pragma: no cover
            pass
        self._close_cluster()

    def __enter__(self) -> "DaskExecutor":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def describe(self) -> dict:
        """For ``run.json`` ``execution``."""
        info = self.client.scheduler_info()
        return {"scheduler": self.address, "cluster_workers": len(info.get("workers", {})),
                "cluster_threads": self.threads}

    # -- jobs ----------------------------------------------------------------------
    def expect(self, plan, rounds: list[tuple[int, int]], spool: str | None = None
               ) -> None:
        """Queue every task of ``plan`` (its ``rounds`` of blocks) behind those queued
        before: a sweep queues every point first, so that one stream of tasks keeps the
        cluster busy across points. Tasks are submitted at most ``window`` ahead.
        ``spool``: the directory (absolute, shared) where workers write files of their
        own (a partitioned cloud), set as ``plan.spool``."""
        if getattr(plan, "token", None) is None:     # workers warm up once per plan
            plan.token = uuid.uuid4().hex
        plan.spool = spool
        self._runs += 1
        job = _Job(plan, task_ranges(plan, rounds, self.threads), spool,
                   key=f"screwerr-{plan.token[:12]}-{self._runs}")
        self._jobs[plan.token] = job
        if len(job.tasks):
            self._stream.append([plan.token, 0, len(job.tasks)])

    def expects(self, plan) -> bool:
        return getattr(plan, "token", None) in self._jobs

    def release(self, plan) -> None:
        """Cancel the tasks of ``plan`` not consumed (``samples: auto`` stopped early, or
        the run failed) and forget it."""
        job = self._jobs.pop(getattr(plan, "token", None), None)
        if job is None:
            return
        self._stream = [t for t in self._stream if t[0] != plan.token]
        live = list(job.futures.values())
        self._in_flight -= len(live)
        if live:
            self.client.cancel(live, force=True)
        if job.plan_future is not None:
            self.client.cancel([job.plan_future], force=True)

    def _submit_more(self) -> None:
        while self._stream and self._in_flight < self.window:
            run = self._stream[0]
            token, i = run[0], run[1]
            run[1] += 1
            if run[1] >= run[2]:
                self._stream.pop(0)
            job = self._jobs[token]
            if job.plan_future is None:
                job.plan_future = self.client.scatter(job.plan, broadcast=True,
                                                      hash=False)
            b0, b1 = job.tasks[i]
            job.futures[i] = self.client.submit(
                run_task, job.plan_future, b0, b1, job.stage, pure=False,
                key=f"{job.key}-{b0}-{b1}")
            self._in_flight += 1

    def blocks(self, plan, rng: tuple[int, int], stats, products,
               progress: Callable[[int, int], None] | None = None, done_before: int = 0):
        """The blocks ``rng`` of ``plan`` (queued with :meth:`expect`), as the in-process
        engine gives them: ``(summary, (stop, parts))`` in block order. Each task's
        quantile partial is merged into ``stats`` and its products' partials into
        ``products`` as it arrives (any order). ``progress(samples done, samples)`` as
        tasks finish. Leaving early (an error, an interrupt) cancels the plan's tasks."""
        from distributed import as_completed

        job = self._jobs[plan.token]
        want = job.tasks.within(rng)                 # a range: millions of tasks at 1e12
        if not want:
            return
        todo, waiting = len(want), set()
        ac = as_completed()
        shape = (plan.propagator.n_poses, len(plan.columns))
        inf, ninf = np.full(shape, np.inf), np.full(shape, -np.inf)   # no-op extremes
        done_samples, nxt = done_before, want[0]
        try:
            while todo:
                self._submit_more()
                for i, f in job.futures.items():     # at most the window's tasks
                    if i in want and i not in waiting:
                        ac.add(f)
                        waiting.add(i)
                if not waiting:                              # pragma: no cover - a bug
                    raise RuntimeError("no task of the run is in flight")
                fut = next(ac)
                i = next(k for k in waiting if job.futures[k] is fut)
                res = self._result(fut, plan)
                del job.futures[i]
                fut.release()
                self._in_flight -= 1
                todo -= 1
                waiting.discard(i)
                t0 = time.perf_counter()
                stats.merge(res.stats)
                for p, part in zip(products, res.product_partials):
                    if part is not None:
                        p.merge_partial(part)
                res.stats = res.product_partials = None
                job.stats["merge_s"] += time.perf_counter() - t0
                job.results[i] = res
                s = job.stats
                s["tasks"] += 1
                s["bytes"] += res.nbytes
                s["compute_s"] += res.compute_s
                s["workers"].add(res.worker)
                s["blocks"] = max(s["blocks"], res.b1 - res.b0)
                done_samples += res.stop - res.start
                if progress is not None:
                    progress(done_samples, plan.samples)
                while nxt in job.results:
                    r = job.results.pop(nxt)
                    for summary, blk in zip(r.summaries, r.parts):
                        yield (summary._replace(min=inf, max=ninf),
                               (summary.start + summary.n, blk))
                    if r.summaries:              # folded by the caller by now
                        stats.fold_extremes(*r.extremes)
                    nxt += 1
        except BaseException:
            self.release(plan)
            raise

    def _result(self, fut, plan):
        """A finished task's result; a task that failed on the worker raises here (our
        input errors as themselves; a task whose workers kept dying: exit 2)."""
        from screwerr.errors import ScrewerrError

        try:
            return fut.result()
        except ScrewerrError:
            raise
        except Exception as exc:
            name = type(exc).__name__
            if name in ("KilledWorker", "CancelledError", "FutureCancelledError",
                        "CommClosedError"):
                raise InputError(
                    f"the Dask cluster at {self.address} lost the task {fut.key} of "
                    f"{plan.cfg.source_path} ({name}: {exc}); its workers died (memory "
                    f"limit, killed) more often than Dask retries") from None
            raise

    def job_record(self, plan) -> dict:
        """What ``run.json`` ``execution`` says of this plan's tasks."""
        job = self._jobs.get(plan.token)
        if job is None:
            return {}
        s = job.stats
        n = max(s["tasks"], 1)
        # the tasks that ran (samples: auto stopped early leaves the larger ones unrun)
        return {"tasks": s["tasks"], "blocks_per_task": s["blocks"],
            "bytes_per_task": int(s["bytes"] / n),
            "compute_s_per_task": round(s["compute_s"] / n, 4),
            "client_merge_s_per_task": round(s["merge_s"] / n, 5),
            "workers_used": len(s["workers"])}


class _NotAScheduler(Exception):
    pass


@contextlib.contextmanager
def _sigint_held():
    """While a LocalCluster starts: SIGINT blocked in this thread, so that the threads
    the cluster starts and the worker processes they spawn inherit it blocked (a Ctrl-C
    at a terminal goes to the whole process group: each worker printed a
    KeyboardInterrupt traceback; now only the client gets it, and closes the cluster);
    in the main thread a first Ctrl-C is held back until the cluster is up (then the
    caller closes it and raises KeyboardInterrupt; a second one raises at once). Yields
    a list that is not empty when an interrupt was held back."""
    import signal

    got: list = []
    main = threading.current_thread() is threading.main_thread()
    old = signal.getsignal(signal.SIGINT) if main else None

    def hold(signum, frame):
        if got:
            raise KeyboardInterrupt
        got.append(signum)

    try:         # started now: its start unblocks SIGINT in the thread that starts it
        from multiprocessing import resource_tracker

        resource_tracker.ensure_running()
    except Exception:                                    # pragma: no cover
        pass
    masks = hasattr(signal, "pthread_sigmask")          # not on Windows
    if main and old is not None:
        signal.signal(signal.SIGINT, hold)
    prev = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT}) if masks else None
    try:
        yield got
    finally:
        try:
            if masks:                                    # a held SIGINT: hold() runs
                signal.pthread_sigmask(signal.SIG_SETMASK, prev)
        finally:
            if main and old is not None:
                signal.signal(signal.SIGINT, old)


def _probe(address: str, timeout_s: float) -> None:
    """Connect to ``address`` and exchange Dask's handshake within ``timeout_s``: Dask
    bounds the connect by its timeout but not the handshake (dask/distributed#8071), so
    ``Client()`` at a port that accepts and does not speak Dask (an HTTP server, the
    dashboard's port) waits forever. Raises what the connection raised, or
    :class:`_NotAScheduler`; in a thread of its own (the caller may run an event loop)."""
    import asyncio

    from distributed.comm import connect
    from distributed.security import Security

    args = Security().get_connection_args("client")
    out: dict = {}

    async def handshake():
        comm = await asyncio.wait_for(connect(address, timeout=timeout_s, **args),
                                      timeout_s)
        await comm.close()

    def target():
        try:
            asyncio.run(handshake())
        except asyncio.TimeoutError:
            out["error"] = _NotAScheduler(
                "something accepts connections there but did not answer as a Dask "
                "scheduler (another service, or the scheduler's dashboard port?)")
        except BaseException as exc:
            out["error"] = exc

    t = threading.Thread(target=target, name="screwerr-dask-probe", daemon=True)
    t.start()
    t.join(timeout_s + 5.0)
    if t.is_alive():                                     # pragma: no cover
        raise _NotAScheduler("no answer as a Dask scheduler")
    if "error" in out:
        raise out["error"]


def _screwerr_version() -> str:
    """On a worker: its screwerr's version ('' when screwerr does not import there)."""
    try:
        import screwerr

        return screwerr.__version__
    except Exception:
        return ""


def _check_workers(client, address: str) -> None:
    """Every worker of a running cluster must run this screwerr (the plan and the
    kernels travel as references to its code): InputError naming those that do not."""
    from screwerr import __version__

    found = client.run(_screwerr_version)
    bad = {w: v for w, v in found.items() if v != __version__}
    if bad:
        listed = ", ".join(f"{w} ({'no screwerr' if not v else 'screwerr ' + v})"
                           for w, v in sorted(bad.items())[:5])
        more = f" and {len(bad) - 5} more" if len(bad) > 5 else ""
        raise InputError(f"workers of the Dask cluster at {address} do not run screwerr "
                         f"{__version__} as this client does: {listed}{more}; install "
                         f"the same version there")


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except Exception:
        return f"pid {os.getpid()}"


def _nbytes(obj, _depth: int = 0) -> int:
    """Bytes of the numpy arrays in ``obj`` (lists, tuples, dicts, dataclasses and named
    tuples, recursively), plus 8 per other leaf: what the result weighs on the wire,
    give or take the pickle's framing."""
    if _depth > 8:
        return 8
    if isinstance(obj, np.ndarray):
        return obj.nbytes
    if isinstance(obj, dict):
        return sum(_nbytes(v, _depth + 1) for v in obj.values())
    if isinstance(obj, (list, tuple)):
        return sum(_nbytes(v, _depth + 1) for v in obj)
    if isinstance(obj, TaskResult):
        return sum(_nbytes(v, _depth + 1) for k, v in vars(obj).items() if k != "nbytes")
    if hasattr(obj, "nbytes") and isinstance(getattr(obj, "nbytes"), int):
        return int(obj.nbytes)
    d = getattr(obj, "__dict__", None)
    if d:
        return sum(_nbytes(v, _depth + 1) for v in d.values())
    return 8
