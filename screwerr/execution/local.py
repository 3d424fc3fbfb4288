"""In-process execution: blocks on a pool of threads, results in block order."""

from __future__ import annotations

import threading
from collections import deque
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from screwerr.execution.blocks import compute_block
from screwerr.sampling import blocks as sampling


def block_tasks(plan, blocks: tuple[int, int] | None = None):
    """The tasks of a run, lazily (a study may have 1e9 blocks): lists of up to
    ``plan.batch_blocks`` ``(b, (start, stop))`` in block order, over the block indexes
    ``blocks = (b0, b1)`` (default: all)."""
    n, size = plan.samples, plan.block_size
    b0, b1 = blocks if blocks is not None else (0, sampling.n_blocks(n, size))
    for t0 in range(b0, b1, plan.batch_blocks):
        yield [(b, (b * size, min((b + 1) * size, n)))
               for b in range(t0, min(t0 + plan.batch_blocks, b1))]


def iterate_blocks(plan, workers: int = 1, on_block=None, blocks=None, stats=None):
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
    tasks = block_tasks(plan, blocks)
    shape = (plan.block_size, plan.propagator.n_poses, len(plan.columns))
    local = threading.local()

    def run_task(task):
        buf = getattr(local, "buf", None)
        if buf is None:
            buf = local.buf = np.empty(shape)
        out = []
        for b, (s, e) in task:
            if stats is None:
                x, vals = compute_block(plan, b, s, e, buf)
                out.append(on_block(b, s, e, x, vals))
                continue
            scan = stats.scanner(buf[:e - s], start=s)
            x, vals = compute_block(plan, b, s, e, buf, scan=scan)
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
