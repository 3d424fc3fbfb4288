"""Capability against spec limits (``spec:`` in the config).

For every spec'd error column with limit ``L`` (a signed component's limit applies to
``|value|``):

- the fraction of sample-poses beyond ``L`` at each pose, and overall the fraction of
  samples (built robots) beyond ``L`` at *any* pose of the trajectory, each with an exact
  (Clopper–Pearson) 95 % confidence interval and in ppm;
- a percentile-based Cpk per pose (ISO 22514-2): for the one-sided norms
  ``(L - X50) / (X99.865 - X50)``; for signed components, limits ``±L``,
  ``min((L - X50) / (X99.865 - X50), (X50 + L) / (X50 - X0.135))``, with the quantiles
  from the same per-pose statistics as p50..p99.
"""

from __future__ import annotations

import numpy as np

from screwerr.products.base import Finished, Product

Q_LOW, Q_MID, Q_HIGH = 0.00135, 0.5, 0.99865
CONFIDENCE = 0.95


def exact_interval(k, n, confidence: float = CONFIDENCE):
    """Clopper–Pearson interval of a binomial proportion, elementwise: (low, high)."""
    from scipy import stats          # here, not at import: ~0.45 s, and only spec'd runs

    k = np.asarray(k, dtype=np.float64)
    n = np.asarray(n, dtype=np.float64)
    a = 1.0 - confidence
    with np.errstate(invalid="ignore", divide="ignore"):
        lo = np.where(k > 0, stats.beta.ppf(a / 2, k, n - k + 1), 0.0)
        hi = np.where(k < n, stats.beta.ppf(1 - a / 2, k + 1, n - k), 1.0)
    return np.where(n > 0, lo, np.nan), np.where(n > 0, hi, np.nan)


def percentile_cpk(q_low, q_mid, q_high, limit: float, signed: bool) -> np.ndarray:
    """Percentile-based Cpk (see module docstring); arrays of per-pose quantiles."""
    with np.errstate(invalid="ignore", divide="ignore"):
        upper = (limit - q_mid) / (q_high - q_mid)
        if not signed:
            return upper
        lower = (q_mid + limit) / (q_mid - q_low)
        return np.minimum(upper, lower)


def capability(spec: dict[str, float], column_of: dict[str, str], pose_out: dict,
               count: np.ndarray, any_out: dict, n_samples: int, quantiles: dict) -> dict:
    """Per pose and overall capability for every spec'd output.

    spec: {output: limit}; column_of: {output: the column evaluated (e.g. its _lin
    twin)}; pose_out: {output: (P,) sample-poses beyond the limit}; count: (P,) valid
    sample-poses; any_out: {output: samples beyond the limit at any pose};
    quantiles: {column: (3, P) at Q_LOW, Q_MID, Q_HIGH}.
    Returns {"table": DataFrame rows, "overall": {output: {...}}}.
    """
    import pandas as pd

    rows, overall = [], {}
    P = count.shape[0]
    for out, limit in spec.items():
        col = column_of[out]
        k = pose_out[out]
        frac = np.where(count > 0, k / np.maximum(count, 1), np.nan)
        lo, hi = exact_interval(k, count)
        q = quantiles[col]
        cpk = percentile_cpk(q[0], q[1], q[2], limit,
                             signed=out not in ("dpos_mm", "drot_rad"))
        rows.append(pd.DataFrame({"pose": np.arange(P), "output": out, "column": col,
                                  "limit": limit, "n": count, "n_out": k,
                                  "out_of_spec": frac, "ci_low": lo, "ci_high": hi,
                                  "ppm": frac * 1e6, "cpk": cpk}))
        ka = int(any_out[out])
        alo, ahi = exact_interval(ka, n_samples)
        worst = int(np.nanargmax(frac)) if np.isfinite(frac).any() else None
        finite = np.isfinite(cpk)
        cmin = int(np.argmin(np.where(finite, cpk, np.inf))) if finite.any() else None
        overall[out] = {
            "column": col, "limit": limit, "n_samples": n_samples, "n_out": ka,
            "out_of_spec": ka / n_samples if n_samples else None,
            "ci_low": float(alo), "ci_high": float(ahi),
            "ppm": 1e6 * ka / n_samples if n_samples else None,
            "worst_pose": worst,
            "worst_pose_out_of_spec": float(frac[worst]) if worst is not None else None,
            "min_cpk": float(cpk[cmin]) if cmin is not None else None,
            "min_cpk_pose": cmin,
            "confidence": CONFIDENCE}
    table = pd.concat(rows, ignore_index=True) if rows else pd.DataFrame(
        columns=["pose", "output", "column", "limit", "n", "n_out", "out_of_spec",
                 "ci_low", "ci_high", "ppm", "cpk"])
    return {"table": table, "overall": overall}


class Capability(Product):
    """``capability.parquet`` and run.json ``capability`` (with ``spec:`` limits)."""

    name = "capability"

    @classmethod
    def applies(cls, plan) -> bool:
        return bool(plan.cfg.spec)

    def __init__(self, plan) -> None:
        super().__init__(plan)
        self.spec = dict(plan.cfg.spec)
        self.column_of = {o: plan.primary(o) for o in self.spec}
        self._idx = [(o, plan.columns.index(self.column_of[o]), lim)
                     for o, lim in self.spec.items()]
        P = plan.propagator.n_poses
        self.pose_out = {o: np.zeros(P, np.int64) for o in self.spec}
        self.any_out = {o: 0 for o in self.spec}

    def block(self, b, start, stop, x, vals):
        beyond = {}
        for o, j, lim in self._idx:
            bad = np.abs(vals[:, :, j]) > lim        # NaN compares False: not counted
            beyond[o] = (bad.sum(axis=0), int(bad.any(axis=1).sum()))
        return beyond

    def fold(self, part) -> None:
        for o, (per_pose, n_any) in part.items():
            self.pose_out[o] += per_pose
            self.any_out[o] += n_any

    def finish(self, run: Finished, stage) -> dict:
        from screwerr.results.writers import units_from_columns, write_parquet

        qs = run.stats.quantiles([Q_LOW, Q_MID, Q_HIGH])
        cap = capability(self.spec, self.column_of, self.pose_out, run.res["count"],
                         self.any_out, run.samples, qs)
        table = cap["table"]
        write_parquet(stage / "capability.parquet", table,
                      units=units_from_columns(table.columns, overrides={
                          "limit": "mm or rad (see output)"}),
                      config_hash=self.plan.cfg.config_hash,
                      extra_meta={"confidence": CONFIDENCE, "interval": "Clopper-Pearson"})
        return {"capability": cap["overall"]}
