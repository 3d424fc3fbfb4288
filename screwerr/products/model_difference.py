"""``model: both``: how far the first-order model is from the exact one (run.json
``model_difference``: per error column the largest absolute difference and the RMS)."""

from __future__ import annotations

import math

import numpy as np

from screwerr.products.base import Finished, Product
from screwerr.propagation.serial import COLUMNS


class ModelDifference(Product):
    name = "model_difference"

    @classmethod
    def applies(cls, plan) -> bool:
        return plan.model == "both"

    def __init__(self, plan) -> None:
        super().__init__(plan)
        self.max_abs = np.zeros(len(COLUMNS))
        self.sum_sq = np.zeros(len(COLUMNS))

    def block(self, b, start, stop, x, vals):
        n = len(COLUMNS)
        d = vals[:, :, :n] - vals[:, :, n:]
        return np.abs(d).max(axis=(0, 1)), np.einsum("spc,spc->c", d, d)

    def fold(self, part) -> None:
        np.maximum(self.max_abs, part[0], out=self.max_abs)
        self.sum_sq += part[1]

    def finish(self, run: Finished, stage) -> dict:
        n_vals = run.samples * run.n_poses
        return {"model_difference": {
            c: {"max_abs": float(self.max_abs[j]),
                "rms": float(math.sqrt(self.sum_sq[j] / n_vals))}
            for j, c in enumerate(COLUMNS)}}
