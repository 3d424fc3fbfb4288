"""The error cloud: ``cloud.parquet`` (one row per sample and pose) and
``samples.parquet`` (the sampled parameters of those samples), streamed block by block.

Only the first ``plan.cloud_samples`` samples go in (SPEC.md: capped by default; ``all``
on request, refused up front when it would not fit on the disk).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from screwerr.products.base import Finished, Product

# bytes per cloud row beyond the error columns (sample, pose, t_s, converged) and per
# value: the files are float64 Parquet, which compresses noise-like values very little
_ROW_BYTES = 8 + 8 + 8 + 1
_VALUE_BYTES = 8


def cloud_bytes(samples: int, n_poses: int, n_columns: int, n_params: int) -> int:
    """Estimated size on disk of cloud.parquet + samples.parquet (bytes)."""
    rows = samples * n_poses
    return rows * (_ROW_BYTES + _VALUE_BYTES * n_columns) + samples * 8 * (n_params + 1)


class Cloud(Product):
    name = "cloud"

    def __init__(self, plan) -> None:
        super().__init__(plan)
        self._cloud = self._samples = None
        self.flag_convergence = plan.parallel and plan.model != "linear"

    def begin(self, stage: Path) -> None:
        import pyarrow as pa

        from screwerr.results.writers import ParquetStreamWriter, units_from_columns

        plan = self.plan
        cols = plan.columns
        schema = pa.schema([("sample", pa.int64()), ("pose", pa.int64()),
                            ("t_s", pa.float64())] + [(c, pa.float64()) for c in cols]
                           + ([("converged", pa.bool_())] if self.flag_convergence else []))
        names = [p.name for p in plan.params]
        samples = pa.schema([("sample", pa.int64())] + [(n, pa.float64()) for n in names])
        h = plan.cfg.config_hash
        self._cloud = ParquetStreamWriter(stage / "cloud.parquet", schema, config_hash=h,
                                          units=units_from_columns(schema.names))
        self._samples = ParquetStreamWriter(stage / "samples.parquet", samples,
                                            config_hash=h,
                                            units=units_from_columns(samples.names))

    def block(self, b, start, stop, x, vals):
        k = min(stop, self.plan.cloud_samples) - start
        return (start, x[:k].copy(), vals[:k].copy()) if k > 0 else None

    def fold(self, part) -> None:
        start, x, vals = part
        S, P, C = vals.shape
        t_s = self.plan.trajectory.t_s
        data = {"sample": np.repeat(np.arange(start, start + S, dtype=np.int64), P),
                "pose": np.tile(np.arange(P, dtype=np.int64), S),
                "t_s": np.tile(t_s, S)}
        flat = vals.reshape(S * P, C)
        for j, c in enumerate(self.plan.columns):
            data[c] = flat[:, j]
        if self.flag_convergence:
            data["converged"] = np.isfinite(flat[:, 0])
        self._cloud.write(data)
        sd = {"sample": np.arange(start, start + S, dtype=np.int64)}
        for j, p in enumerate(self.plan.params):
            sd[p.name] = x[:, j]
        self._samples.write(sd)

    def finish(self, run: Finished, stage: Path) -> dict:
        self._cloud.close()
        self._samples.close()
        return {"cloud_samples": min(self.plan.cloud_samples, run.samples)}

    def abort(self) -> None:
        for w in (self._cloud, self._samples):
            if w is not None:
                w.abort()
