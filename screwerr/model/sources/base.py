"""What every error source is: sampled parameters and the virtual screws they drive.

A source owns ``params`` (scalars with a distribution, sampled by inverse CDF) and
``screws``: unit twists ``xi`` (w, v) at a :class:`~screwerr.model.mechanisms.serial.Slot`
of the chain.  ``screw_coords`` maps sampled parameters ``(S, n_params)`` to the screw
magnitudes ``(S, n_screws)`` (mm, rad): the exact model inserts
``exp(sum_j delta_j xi_j)`` per source and slot, the first-order model sums
``delta_j Ad(T_slot) xi_j``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from screwerr.sampling.distributions import Dist
from screwerr.model.mechanisms.serial import Slot


@dataclass(frozen=True)
class Param:
    """A sampled scalar: ``name`` carries the unit suffix (``dh.j2.a_mm``)."""

    name: str
    dist: Dist
    joint: str
    vary: str = "unit"        # unit: drawn once per built robot; motion: every motion


@dataclass(frozen=True)
class VirtualScrew:
    slot: Slot
    xi: np.ndarray
    joint: str
    name: str


@dataclass
class Source:
    """One tolerance entry bound to a mechanism."""

    kind: str
    entry: int
    label: str
    params: list[Param] = field(default_factory=list)
    screws: list[VirtualScrew] = field(default_factory=list)

    def screw_coords(self, x: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Sampled params (S, n_params) -> screw magnitudes (S, n_screws), into ``out``
        when given.

        The default is the identity: parameter j drives screw j.
        """
        if out is None:
            return x
        out[...] = x
        return out

    def screw_moments(self) -> tuple[np.ndarray, np.ndarray]:
        """Mean and variance of every screw magnitude, (n_screws,) each (independent)."""
        return (np.array([p.dist.expectation() for p in self.params]),
                np.array([p.dist.variance() for p in self.params]))

    def screw_groups(self) -> list[str]:
        """The parameter each screw belongs to, for contribution reports."""
        return [p.name for p in self.params]


def add_joint_params(src: Source, entry, chain, names, *, slot, screw, unit) -> None:
    """Per joint of ``entry`` and per listed parameter it gives: one sampled parameter
    ``<kind>.<joint>.<name>_<unit>`` driving one unit screw ``SCREW[screw(name)]`` at the
    joint's slot ``slot(name)``."""
    from screwerr.model.mechanisms.serial import SCREW

    for jname in entry.joint_list:
        k = chain.joint_index(jname)
        for p in names:
            if p not in entry.params:
                continue
            src.params.append(Param(f"{src.kind}.{jname}.{p}_{unit(p)}", entry.params[p],
                                    jname))
            src.screws.append(VirtualScrew(chain.slots[k][slot(p)], SCREW[screw(p)], jname,
                                           f"{src.kind}.{jname}.{p}"))


def _label(entry, index: int, kind: str) -> str:
    return getattr(entry, "name", None) or f"{kind}[{index}]"


def build_sources(tolerances, chain) -> list[Source]:
    """Sources for every tolerance entry of a serial config, in entry order."""
    from screwerr.model.sources import actuation, clearance, dh, twist

    makers = {"dh": dh.make, "twist": twist.make, "clearance": clearance.make,
              "actuation": actuation.make}
    sources = [makers[t.source](t, i, chain, _label(t, i, t.source))
               for i, t in enumerate(tolerances)]
    return finish(sources, tolerances)


class ScrewMap:
    """All sources' screw magnitudes from the sampled parameters: ``(S, n_params)`` ->
    ``(S, m)``, columns in source order. The identity sources are copied in one compiled
    gather and the others write into their own columns: one call per source that is not
    the identity, and no concatenation (every numpy copy is a GIL hand-over between the
    worker threads)."""

    def __init__(self, sources: list[Source]) -> None:
        self.m = sum(len(s.screws) for s in sources)
        xi: list[int] = []
        di: list[int] = []
        self._custom = []
        p = d = 0
        for src in sources:
            n_p, n_s = len(src.params), len(src.screws)
            if type(src).screw_coords is Source.screw_coords:
                xi += range(p, p + n_p)
                di += range(d, d + n_s)
            else:
                self._custom.append((src, slice(p, p + n_p), slice(d, d + n_s)))
            p, d = p + n_p, d + n_s
        self.n_params = p
        self._xi = np.array(xi, np.int64)
        self._di = np.array(di, np.int64)

    def __call__(self, x: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        if out is None:
            out = np.empty((x.shape[0], self.m))
        if self._xi.size:
            _gather(x, self._xi, out, self._di)
        for src, ps, ds in self._custom:
            src.screw_coords(x[:, ps], out=out[:, ds])
        return out


@njit(cache=True, nogil=True)
def _gather(x, xi, out, di):  # pragma: no cover
    """``out[:, di] = x[:, xi]``."""
    for s in range(x.shape[0]):
        for k in range(xi.shape[0]):
            out[s, di[k]] = x[s, xi[k]]


def finish(sources: list[Source], tolerances) -> list[Source]:
    """Per-unit or per-motion sampling of every parameter (nested sampling: a
    clearance's hole and pin sizes are always per unit, as machined; its contact
    direction follows the entry), and unique parameter names (later duplicates get the
    entry label)."""
    for src, t in zip(sources, tolerances):
        vary = getattr(t, "vary", "unit")
        src.params = [Param(p.name, p.dist, p.joint,
                            "unit" if (src.kind == "clearance" and
                                       not p.name.endswith(".phi_rad")) else vary)
                      for p in src.params]
    seen: set[str] = set()
    for src in sources:
        renamed = []
        for p in src.params:
            name = p.name
            if name in seen:
                name = f"{src.label}.{name.split('.', 1)[1]}"
            seen.add(name)
            renamed.append(Param(name, p.dist, p.joint, p.vary))
        src.params = renamed
    return sources
