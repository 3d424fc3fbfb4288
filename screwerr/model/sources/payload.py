"""A random payload mass (``loads.payload.mass`` with a distribution): sampled in the
same blocks as the tolerances, it drives no virtual screw of the geometry but scales the
payload's share of the elastic deflection (:mod:`screwerr.propagation.elastic`)."""

from __future__ import annotations

import numpy as np

from screwerr.model.sources.base import Param, Source

PARAM = "loads.payload.mass_kg"


class PayloadSource(Source):
    """One parameter, the payload mass (kg); no screws (``screw_coords`` writes nothing).
    Per motion in nested sampling: a robot carries different parts from motion to
    motion."""

    def screw_coords(self, x: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        return np.zeros((x.shape[0], 0)) if out is None else out

    def screw_moments(self) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros(0), np.zeros(0)

    def screw_groups(self) -> list[str]:
        return []


def make(dist, entry: int | str = "loads.payload") -> PayloadSource:
    return PayloadSource("payload", entry, "loads.payload",
                         [Param(PARAM, dist, "payload", "motion")], [])
