"""``loads.parquet``: the tool/platform wrench and the actuator efforts at every pose
(MODEL.md 6, seed 001).

One row per pose: the wrench the loads put on the tool (gravity on the payload, the
external wrench, the d'Alembert wrench of the motion), force in N and moment about the
tool point in N*mm, base axes; then one effort per actuated joint, what its drive
applies (N*mm for revolute ``tau_<joint>_Nmm``, N for prismatic ``f_<joint>_N``). A
random payload is taken at its mean mass.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from screwerr.products.base import Finished, Product

WRENCH = ["fx_N", "fy_N", "fz_N", "mx_Nmm", "my_Nmm", "mz_Nmm"]


def loads_columns(plan) -> dict[str, np.ndarray]:
    """The loads table as ``{column: (P,) array}``."""
    mech = plan.mechanics
    w = mech.wrench
    data = {"pose": np.arange(w.shape[0], dtype=np.int64), "t_s": plan.trajectory.t_s}
    for j, c in enumerate(WRENCH):
        data[c] = w[:, j]
    for j, c in enumerate(mech.effort_columns):
        data[c] = mech.efforts[:, j]
    return data


class Loads(Product):
    """``loads.parquet`` and run.json ``loads``: the largest effort of every actuator
    (absolute value, with its sign, pose and time) and the largest tool force and
    moment."""

    name = "loads"

    @classmethod
    def applies(cls, plan) -> bool:
        return getattr(plan.mechanics, "wrench", None) is not None

    def finish(self, run: Finished, stage: Path) -> dict:
        from screwerr.results.writers import units_from_columns, write_parquet

        plan = self.plan
        data = loads_columns(plan)
        write_parquet(stage / "loads.parquet", data, units=units_from_columns(data),
                      config_hash=plan.cfg.config_hash,
                      extra_meta={"model": "virtual work with partial screws (seed 001)",
                                  "point": "tool point, base axes",
                                  "sign": "efforts are what the drives apply"})
        t = plan.trajectory.t_s

        def largest(v) -> dict:
            v = np.asarray(v, float)
            i = int(np.argmax(np.abs(v)))
            return {"value": float(v[i]) + 0.0, "abs": float(abs(v[i])), "pose": i,
                    "t_s": float(t[i])}                 # (+ 0.0: no -0)

        w = plan.mechanics.wrench
        rec = {"efforts_max": {c: largest(data[c]) for c in plan.mechanics.effort_columns},
               "force_max_N": largest(np.linalg.norm(w[:, :3], axis=1)),
               "moment_max_Nmm": largest(np.linalg.norm(w[:, 3:], axis=1))}
        rec.update(plan.mechanics.loads_record)
        return {"loads": rec}
