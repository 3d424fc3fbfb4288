"""Pose accuracy and repeatability (ISO 9283, 7.2.1 and 7.2.2) over built units
(``sampling.nested``): ``iso9283.parquet`` and run.json ``iso9283``.

With ``sampling.nested: {units: U, motions: M}`` each block holds whole units; a unit is
one built robot (its per-unit parameters fixed) that repeats the trajectory M times (the
per-motion parameters drawn afresh). Per unit and pose, over its M motions (attained
minus commanded, base frame):

- position: ``AP = |mean of the position errors|`` (7.2.1) and ``RP = mean(l) + 3 S_l``
  with ``l`` the distances to the barycentre and ``S_l`` their standard deviation
  (n - 1) (7.2.2);
- orientation per axis, as the standard has it: ``APa, APb, APc`` the signed mean
  angle error about x, y, z (mean attained angle minus commanded), ``RPa, RPb, RPc =
  3 S`` of the angle errors (n - 1). The angles are the components of the rotation
  vector of the orientation error; at tolerance sizes (micro- to milliradians) they are
  the standard's a, b, c to second order;
- ``APr_norm_rad``, ``RPr_norm_rad``: the position formulas applied to the rotation
  vector (our extension, an isotropic summary: for isotropic noise RPr_norm reads
  about 3.6 sigma where each RPa..c reads 3 sigma).

The file then gives, per pose, the distribution of each figure over the U units (our
extension: the standard tests one robot): ``<figure>_{mean,std,min,max,p50,p95,p99}``,
and ``units`` (how many units had a valid figure at that pose).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from screwerr.products.base import Finished, Product
from screwerr.products.summary import STATS

FIGURES = ["AP_mm", "RP_mm", "APa_rad", "APb_rad", "APc_rad", "RPa_rad", "RPb_rad",
           "RPc_rad", "APr_norm_rad", "RPr_norm_rad"]


def iso9283_block(vals: np.ndarray, motions: int) -> np.ndarray:
    """ISO 9283 figures of the units in a block.

    vals: (U * motions, P, >= 8) error columns (dx dy dz dpos rx ry rz drot), each unit's
    motions consecutive. Returns (U, P, 10), the columns of :data:`FIGURES`.
    """
    S, P, _ = vals.shape
    U = S // motions
    out = np.empty((U, P, len(FIGURES)))
    for k, sl in enumerate((slice(0, 3), slice(4, 7))):
        v = vals[:U * motions, :, sl].reshape(U, motions, P, 3)
        bar = v.mean(axis=1)                                         # (U, P, 3)
        dist = np.linalg.norm(v - bar[:, None], axis=-1)             # (U, M, P)
        ap = np.linalg.norm(bar, axis=-1)
        rp = dist.mean(axis=1) + 3.0 * dist.std(axis=1, ddof=1)
        if k == 0:
            out[:, :, 0], out[:, :, 1] = ap, rp
        else:
            out[:, :, 2:5] = bar
            out[:, :, 5:8] = 3.0 * v.std(axis=1, ddof=1)
            out[:, :, 8], out[:, :, 9] = ap, rp
    return out


class ISO9283(Product):
    name = "iso9283"

    @classmethod
    def applies(cls, plan) -> bool:
        return plan.nested is not None

    def __init__(self, plan) -> None:
        from screwerr.statistics.streaming import PoseStats

        super().__init__(plan)
        self.units, self.motions = plan.nested
        self.stats = PoseStats(plan.propagator.n_poses, FIGURES,
                               n_samples_total=self.units)

    def block(self, b, start, stop, x, vals):
        return self.stats.scan(iso9283_block(vals[:, :, :8], self.motions),
                               start=start // self.motions)

    def fold(self, part) -> None:
        self.stats.fold(part)

    def task_partial(self):
        return self.stats.partial()              # the quantile state of the task's units

    def merge_partial(self, partial) -> None:
        self.stats.merge(partial)

    def finish(self, run: Finished, stage: Path) -> dict:
        import pandas as pd

        from screwerr.results.writers import units_from_columns, write_parquet
        from screwerr.statistics.streaming import trajectory_extremes

        res = self.stats.result()
        table = {"pose": np.arange(run.n_poses, dtype=np.int64), "t_s": run.t_s,
                 "units": np.asarray(res["count"], dtype=np.int64)}
        for c in FIGURES:
            for st in STATS:
                table[f"{c}_{st}"] = res[f"{c}_{st}"]
        write_parquet(stage / "iso9283.parquet", pd.DataFrame(table),
                      units=units_from_columns(list(table)),
                      config_hash=self.plan.cfg.config_hash,
                      extra_meta={"robots": self.units, "motions": self.motions})
        return {"iso9283": {"units": self.units, "motions": self.motions,
                            "model": "linear" if self.plan.model == "linear" else "exact",
                            "trajectory_max": trajectory_extremes(res, run.t_s, FIGURES)}}
