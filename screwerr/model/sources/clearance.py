"""Revolute joint clearance from hole and pin sizes (seed 000, eqs. 5–8; MODEL.md 3.3).

Per joint three parameters are sampled: the hole diameter deviation (in ``[EI, ES]``),
the pin diameter deviation (in ``[ei, es]``), both truncated normal with the band as
±3 sigma unless the config says otherwise, and the contact direction
``phi ~ U[0, 2 pi)``.  The diametral clearance is ``c = hole - pin``; a transition or
interference sample (``c <= 0``) has no play.  The pin centre sits at eccentricity
``e = max(c, 0) / 2`` from the hole centre: a weightless virtual link, i.e. the
translation ``e (cos phi, sin phi, 0)`` of the child link in the joint frame, inserted
at the joint's ``pre`` slot (fixed to the parent link, which carries the hole).  The
direction is fixed per sample along the trajectory.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from screwerr.sampling.distributions import Dist
from screwerr.model.mechanisms.serial import SCREW
from screwerr.model.sources.base import Param, Source, VirtualScrew

PHI = Dist.from_band(0.0, 2.0 * math.pi, "uniform")


@njit(cache=True, nogil=True)
def _eccentricity(x, out):  # pragma: no cover
    """``(hole, pin, phi)`` triples (S, 3k) -> ``e (cos phi, sin phi)`` pairs (S, 2k), with
    ``e = max(hole - pin, 0) / 2`` (one compiled pass: no GIL per operation)."""
    S, k = x.shape[0], x.shape[1] // 3
    for s in range(S):
        for j in range(k):
            e = 0.5 * max(x[s, 3 * j] - x[s, 3 * j + 1], 0.0)
            phi = x[s, 3 * j + 2]
            out[s, 2 * j] = e * math.cos(phi)
            out[s, 2 * j + 1] = e * math.sin(phi)


class ClearanceSource(Source):
    #: ``"clearance"``, ``"transition"`` or ``"interference"`` (ISO 286's names, by the
    #: signs of the smallest and largest clearance); ``fit_note``: a sentence saying what
    #: a transition or interference fit does here (None for a clearance fit)
    fit_kind: str = "clearance"
    fit_note: str | None = None

    def screw_coords(self, x: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        if out is None:
            out = np.empty((x.shape[0], 2 * (x.shape[1] // 3)))
        _eccentricity(x if x.dtype == np.float64 else x.astype(np.float64), out)
        return out

    def screw_moments(self) -> tuple[np.ndarray, np.ndarray]:
        """``e (cos phi, sin phi)`` with phi uniform: mean 0, variance ``E[e^2] / 2`` each.

        ``E[e^2] = E[max(hole - pin, 0)^2] / 4`` by midpoint quadrature over both sizes
        (400 x 400 quantiles; relative error below 1e-4).
        """
        u = (np.arange(400) + 0.5) / 400
        var = []
        for i in range(0, len(self.params), 3):
            h = self.params[i].dist.ppf(u)
            p = self.params[i + 1].dist.ppf(u)
            c = np.maximum(h[:, None] - p[None, :], 0.0)
            v = 0.5 * float(np.mean(c * c)) / 4.0
            var += [v, v]
        return np.zeros(len(var)), np.array(var)

    def screw_groups(self) -> list[str]:
        return [f"clearance.{self.params[i].joint}" for i in range(0, len(self.params), 3)
                for _ in range(2)]


def make(entry, index, chain, label) -> Source:
    src = ClearanceSource("clearance", index, label)
    src.fit_kind = getattr(entry, "fit_kind", "clearance")
    src.fit_note = getattr(entry, "fit_note", None)
    for jname in entry.joint_list:
        k = chain.joint_index(jname)
        src.params += [Param(f"clearance.{jname}.hole_mm", entry.hole_dist, jname),
                       Param(f"clearance.{jname}.pin_mm", entry.shaft_dist, jname),
                       Param(f"clearance.{jname}.phi_rad", PHI, jname)]
        slot = chain.slots[k]["pre"]
        src.screws += [VirtualScrew(slot, SCREW["vx"], jname, f"clearance.{jname}.ex"),
                       VirtualScrew(slot, SCREW["vy"], jname, f"clearance.{jname}.ey")]
    return src
