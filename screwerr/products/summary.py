"""The per-pose summary: ``summary.parquet`` and ``summary.csv`` (one row per pose: the
nominal tool pose, joint or actuator values, and every statistic of every error
column), and run.json's ``quantiles`` (method and error bound) and ``p99_intervals``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from screwerr.products.base import Finished, Product

STATS = ("mean", "std", "min", "max", "p50", "p95", "p99")


def rpy_from_matrix(R: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (R = Rz(yaw) Ry(pitch) Rx(roll)) of (..., 3, 3) -> (..., 3)."""
    pitch = np.arctan2(-R[..., 2, 0], np.hypot(R[..., 0, 0], R[..., 1, 0]))
    roll = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    yaw = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    return np.stack([roll, pitch, yaw], axis=-1)


def summary_frame(run: Finished):
    """The summary table (pandas DataFrame, one row per pose)."""
    import pandas as pd

    return pd.DataFrame(summary_columns(run))


def summary_columns(run: Finished) -> dict[str, np.ndarray]:
    """The summary table as ``{column: (P,) array}``, in column order."""
    plan, res = run.plan, run.res
    T0 = plan.propagator.nominal
    rpy = rpy_from_matrix(T0[:, :3, :3])
    data = {"pose": np.arange(run.n_poses, dtype=np.int64), "t_s": run.t_s,
            "x_mm": T0[:, 0, 3], "y_mm": T0[:, 1, 3], "z_mm": T0[:, 2, 3],
            "roll_rad": rpy[:, 0], "pitch_rad": rpy[:, 1], "yaw_rad": rpy[:, 2]}
    if plan.parallel:
        mech = plan.propagator.mech
        for j, (name, jt) in enumerate(zip(mech.actuators, mech.actuator_types)):
            data[f"{name}_{'rad' if jt == 'R' else 'mm'}"] = plan.propagator.q_act[:, j]
    else:
        for j, (name, jt) in enumerate(zip(plan.chain.joint_names, plan.chain.joint_types)):
            data[f"{name}_{'rad' if jt == 'R' else 'mm'}"] = plan.trajectory.q[:, j]
    data["count"] = np.asarray(res["count"], dtype=np.int64)
    if plan.parallel and plan.model != "linear":
        data["not_converged"] = run.samples - data["count"]
    for c in plan.report_columns:
        for st in STATS:
            data[f"{c}_{st}"] = res[f"{c}_{st}"]
        for end in ("p99_ci_low", "p99_ci_high"):
            if f"{c}_{end}" in res:
                data[f"{c}_{end}"] = res[f"{c}_{end}"]
    return {k: np.asarray(v) for k, v in data.items()}


class Summary(Product):
    name = "summary"

    def finish(self, run: Finished, stage: Path) -> dict:
        from screwerr.results.writers import units_from_columns, write_csv, write_parquet

        plan = self.plan
        summary = summary_columns(run)        # no pandas: writers take the arrays
        meta = {"model": plan.model, "samples": run.samples, "seed": plan.seed}
        write_parquet(stage / "summary.parquet", summary,
                      units=units_from_columns(summary),
                      config_hash=plan.cfg.config_hash, extra_meta=meta)
        write_csv(stage / "summary.csv", summary)
        stats, res = run.stats, run.res
        bound = stats.quantile_error_bound()
        rec = {"quantiles": {
            "method": "exact" if stats.exact else
                      f"histogram ({stats.n_bins} bins per pose and column)",
            "error_bound": {c: float(np.nanmax(bound[c])) if np.isfinite(bound[c]).any()
                            else None for c in plan.columns}}}
        intervals = {}
        for c in plan.norm_columns:
            pose = run.extremes[c]["p99"]["pose"]
            if pose is not None:
                lo, hi = res[f"{c}_p99_ci_low"][pose], res[f"{c}_p99_ci_high"][pose]
                intervals[c] = {
                    "pose": pose, "value": run.extremes[c]["p99"]["value"],
                    "ci_low": float(lo), "ci_high": float(hi), "confidence": 0.95,
                    "widest": float(np.nanmax(res[f"{c}_p99_ci_high"]
                                              - res[f"{c}_p99_ci_low"]))}
        rec["p99_intervals"] = intervals
        return rec
