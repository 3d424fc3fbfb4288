"""The interface every result product has: what it takes per block, what it writes at
the end, what it adds to ``run.json``.

The run loop (:func:`screwerr.study.run`) calls, for each product that
:meth:`Product.applies` to the plan:

1. :meth:`~Product.begin` with the staging directory (open streaming writers);
2. :meth:`~Product.block` on the worker thread, right after each block is computed and
   scanned (it must copy what it keeps: the buffers are reused), then
   :meth:`~Product.fold` with what it returned, on the main thread and in block order;
3. :meth:`~Product.finish` with the run's statistics (:class:`Finished`): write the
   product's files into the staging directory, return its part of the run record;
4. :meth:`~Product.abort` if the run ends in an error instead.

On a Dask cluster (:mod:`screwerr.execution.distributed`) step 2 is split: each task
makes its own instances of the products on the worker, calls
:meth:`~Product.on_worker`, then :meth:`~Product.block` on each of its blocks and, at
its end, :meth:`~Product.task_partial` (what ``block`` left in the worker's instance,
e.g. a quantile state); the client calls :meth:`~Product.merge_partial` with it as the
task arrives (any order) and :meth:`~Product.fold` with the blocks' parts in block
order, as in one process.

A new product is one new module with a :class:`Product` subclass and one line in
:data:`screwerr.products.REGISTRY`; the run loop does not change.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np


@dataclass
class Finished:
    """What products see at the end of a run.

    plan: the study plan; stats: the :class:`~screwerr.statistics.streaming.PoseStats`
    of the error columns; res: its result (``count`` and ``<column>_<stat>`` arrays
    (P,), with the p99 intervals of the norm columns); extremes: ``trajectory_max``;
    checks: evaluated checks; samples: samples run (``samples: auto`` may stop early).
    """

    plan: Any
    stats: Any
    res: dict
    extremes: dict
    checks: list
    samples: int

    @property
    def t_s(self) -> np.ndarray:
        return self.plan.trajectory.t_s

    @property
    def n_poses(self) -> int:
        return self.plan.propagator.n_poses


class Product:
    """One result product (see the module docstring). Subclasses set ``name``."""

    name = ""

    def __init__(self, plan) -> None:
        self.plan = plan

    @classmethod
    def applies(cls, plan) -> bool:
        """Whether a run of ``plan`` makes this product."""
        return True

    def begin(self, stage: Path) -> None:
        """Before the first block: ``stage`` is the staging results directory."""

    def block(self, b: int, start: int, stop: int, x: np.ndarray, vals: np.ndarray):
        """On a worker thread: block ``b`` (samples ``start..stop``), its parameters x
        (S, n_params) and error values vals (S, P, C). Returns what :meth:`fold` needs
        (copies), or None."""
        return None

    def fold(self, part) -> None:
        """On the main thread, in block order: what :meth:`block` returned."""

    def statistics(self, samples: int) -> dict[str, np.ndarray]:
        """At the end, before the checks: per-pose statistics ``<column>_<stat>`` (P,)
        this product computes itself, of columns the blocks do not carry (the elastic
        columns of a random payload); ``samples`` were run."""
        return {}

    def finish(self, run: Finished, stage: Path) -> dict:
        """Write the product's files into ``stage``; returns its part of the record."""
        return {}

    def abort(self) -> None:
        """The run failed: release what :meth:`begin` (or :meth:`on_worker`) opened."""

    # -- on a cluster ----------------------------------------------------------------
    def on_worker(self, spool: str | None, b0: int) -> None:
        """On a worker, before the blocks of a task starting at block ``b0``: ``spool``
        is the run's directory for files workers write themselves (a shared path), or
        None."""

    def task_partial(self):
        """On a worker, after the blocks of a task: what :meth:`block` left in this
        instance that :meth:`fold` does not get (picklable), or None."""
        return None

    def merge_partial(self, partial) -> None:
        """On the client, in any order: a task's :meth:`task_partial`."""
