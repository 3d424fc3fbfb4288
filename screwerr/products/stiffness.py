"""``stiffness.parquet``: the compliance of the mechanism at every pose (MODEL.md 6).

One row per pose: the axis stiffnesses ``kx .. krz`` (a force along an axis over the
deflection along it, the other wrench components zero: ``1 / C_ii``), the compliance
matrix ``C_ij`` (rows dx dy dz rx ry rz, columns fx fy fz mx my mz, at the tool point,
base axes) and the flexibility indices of seed 002 (the largest and smallest singular
values of the translational and rotational blocks).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from screwerr.products.base import Finished, Product

AXES = ["kx_N_per_mm", "ky_N_per_mm", "kz_N_per_mm", "krx_Nmm_per_rad",
        "kry_Nmm_per_rad", "krz_Nmm_per_rad"]
FLEX = ["flex_pos_max_mm_per_N", "flex_pos_min_mm_per_N", "flex_rot_max_rad_per_Nmm",
        "flex_rot_min_rad_per_Nmm"]


def stiffness_columns(plan) -> dict[str, np.ndarray]:
    """The stiffness table as ``{column: (P,) array}``."""
    comp = plan.mechanics.compliance
    C = comp.C
    P = C.shape[0]
    data = {"pose": np.arange(P, dtype=np.int64), "t_s": plan.trajectory.t_s}
    diag = np.diagonal(C, axis1=1, axis2=2)
    with np.errstate(divide="ignore"):
        k = np.where(diag > 0, 1.0 / np.where(diag > 0, diag, 1.0), np.inf)
    for j, name in enumerate(AXES):
        data[name] = k[:, j]
    for i in range(6):
        for j in range(6):
            data[f"C_{i + 1}{j + 1}"] = C[:, i, j]
    for name in FLEX:
        data[name] = np.asarray(comp.flex[name], float)
    return data


class Stiffness(Product):
    """``stiffness.parquet`` and run.json ``stiffness``: per axis the least stiffness
    along the trajectory and where, the largest flexibility indices."""

    name = "stiffness"

    @classmethod
    def applies(cls, plan) -> bool:
        return getattr(plan.mechanics, "compliance", None) is not None

    def finish(self, run: Finished, stage: Path) -> dict:
        from screwerr.results.writers import units_from_columns, write_parquet

        plan = self.plan
        data = stiffness_columns(plan)
        write_parquet(stage / "stiffness.parquet", data, units=units_from_columns(data),
                      config_hash=plan.cfg.config_hash,
                      extra_meta={"model": "linear elastic, virtual screws (seed 002)",
                                  "point": "tool point, base axes"})
        t = plan.trajectory.t_s

        def at(v, pick) -> dict:
            v = np.asarray(v, float)
            i = int(pick(v))
            out = {"value": float(v[i]), "pose": i, "t_s": float(t[i])}
            if np.isinf(v[i]):                  # JSON has no inf: null, and say why
                out["rigid"] = True
            return out

        comp = plan.mechanics.compliance
        rec = {"least": {c: at(data[c], np.argmin) for c in AXES},
               "greatest": {c: at(data[c], np.argmax) for c in AXES},
               "flexibility_max": {c: at(data[c], np.argmax) for c in FLEX},
               "elements": [{"name": n, "entry": s} for n, s in
                            zip(comp.names, comp.sources)]}
        return {"stiffness": rec}
