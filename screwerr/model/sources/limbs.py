"""Error sources of parallel mechanisms, each a virtual screw at named limb sites.

A coordinate of a source (one column of ``delta``) may act in several limbs at once — a
Delta arm's length error moves the elbows of both rods of its parallelogram — so each
:class:`ParallelScrew` carries a list of :class:`~screwerr.model.mechanisms.limbs.Target`
(limb, slot, unit screw).  Where each source acts (see docs/model.md):

- ``structural``: the front-end's sites (Delta: ``R`` along u at the arm axis, ``La``
  along the arm at the elbow, ``a1``/``a2`` along t at the elbow / platform ball, ``r``
  along u at the platform ball, ``Lb`` along each rod; Gough-Stewart: base and platform
  anchors, leg length offset; generic: a twist at each joint);
- ``actuation``: the actuated joint's variable, shared by every limb it drives;
- ``clearance``: as for serial arms (hole and pin sizes, contact direction), at the
  joint's frame, z along its axis;
- ``ball-clearance``: a translation of the ball centre, direction uniform on the sphere
  (``z ~ U[-1, 1]``, ``phi ~ U[0, 2 pi)``), length the clearance (``contact``) or
  ``c s^(1/3)`` with ``s ~ U[0, 1]`` (uniform in the ball).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from screwerr.sampling.distributions import Dist
from screwerr.model.mechanisms.limbs import SCREW6, ParallelMechanism, Target
from screwerr.model.sources.base import Param, Source, _label, finish
from screwerr.model.sources.clearance import PHI, ClearanceSource

Z = Dist.from_band(-1.0, 1.0, "uniform")
S01 = Dist.from_band(0.0, 1.0, "uniform")


@dataclass(frozen=True)
class ParallelScrew:
    targets: list[Target]
    joint: str
    name: str
    order: int


def _retarget(targets: list[Target], xi: np.ndarray) -> list[Target]:
    return [Target(t.limb, t.slot, xi) for t in targets]


@njit(cache=True, nogil=True)
def _ball_offsets(x, radii, contact, cb, out):  # pragma: no cover
    """Ball centre offsets (:meth:`BallClearanceSource.screw_coords`): ``x`` (S, k B)
    with k = 2 (contact: z, phi) or 3 (z, phi, s), ``cb`` (S, B) ``cbrt(s)`` (unused in
    contact), ``out`` (S, 3 B). Per value the operations of the numpy version: ``r =
    radius * 1`` (contact) or ``radius * cbrt(s)``, ``rho = sqrt(maximum(1 - z z, 0))``
    (NaN kept), then ``(r rho) cos phi``, ``(r rho) sin phi``, ``r z``; libm's cos and
    sin, which numpy's float64 cos and sin are too."""
    S, nb = out.shape[0], radii.shape[0]
    k = 2 if contact else 3
    for s in range(S):
        for b in range(nb):
            z = x[s, k * b]
            phi = x[s, k * b + 1]
            r = radii[b] * 1.0 if contact else radii[b] * cb[s, b]
            t = 1.0 - z * z
            if not (t >= 0.0 or t != t):              # np.maximum(t, 0.0)
                t = 0.0
            rr = r * math.sqrt(t)
            out[s, 3 * b] = rr * math.cos(phi)
            out[s, 3 * b + 1] = rr * math.sin(phi)
            out[s, 3 * b + 2] = r * z


class BallClearanceSource(Source):
    """Ball clearance: per ball (z, phi[, s]) -> the centre offset (3 coordinates)."""

    contact: bool = True
    radii: np.ndarray = np.zeros(0)

    def _per(self) -> int:
        return 2 if self.contact else 3

    def screw_coords(self, x: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """``(z, phi[, s])`` per ball -> ``r (rho cos phi, rho sin phi, z)``, ``rho =
        sqrt(max(1 - z^2, 0))``, ``r`` the radius (contact) or ``radius * cbrt(s)``: one
        compiled pass (:func:`_ball_offsets`), the operations of the numpy expressions
        it replaced in their order; ``cbrt`` stays numpy's (its SIMD version differs
        from libm's in the last bit)."""
        k = self._per()
        if out is None:
            out = np.empty((x.shape[0], 3 * (x.shape[1] // k)))
        if x.dtype != np.float64:
            x = x.astype(np.float64)
        cb = x[:, :0] if self.contact else np.cbrt(x[:, 2::k])
        _ball_offsets(x, np.asarray(self.radii, np.float64), self.contact, cb, out)
        return out

    def screw_moments(self) -> tuple[np.ndarray, np.ndarray]:
        """Mean 0; variance ``E[r^2] / 3`` per component (``c^2`` in contact, ``3 c^2 / 5``
        uniform in the ball)."""
        f = 1.0 / 3.0 if self.contact else 1.0 / 5.0
        var = np.repeat(f * self.radii ** 2, 3)
        return np.zeros(var.size), var

    def screw_groups(self) -> list[str]:
        return [f"ball-clearance.{self.params[i].joint}"
                for i in range(0, len(self.params), self._per()) for _ in range(3)]


def _structural(entry, index, mech: ParallelMechanism, label) -> Source:
    src = Source("structural", index, label)
    table = mech.structural[entry.selector]
    for (target, pname), dist in entry.values.items():
        sp = table[target][pname]
        unit = "mm" if sp.kind == "length" else "rad"
        src.params.append(Param(f"structural.{target}.{pname}_{unit}", dist, target))
        src.screws.append(ParallelScrew(list(sp.targets), target,
                                        f"structural.{target}.{pname}", index))
    return src


def _actuation(entry, index, mech: ParallelMechanism, label) -> Source:
    src = Source("actuation", index, label)
    for a in entry.joint_list:
        unit = "rad" if mech.actuator_types[mech.actuators.index(a)] == "R" else "mm"
        src.params.append(Param(f"actuation.{a}.q_{unit}", entry.values[a], a))
        src.screws.append(ParallelScrew(list(mech.actuation[a]), a, f"actuation.{a}.q",
                                        index))
    return src


def _clearance(entry, index, mech: ParallelMechanism, label) -> Source:
    src = ClearanceSource("clearance", index, label)
    for j in entry.joint_list:
        src.params += [Param(f"clearance.{j}.hole_mm", entry.hole_dist, j),
                       Param(f"clearance.{j}.pin_mm", entry.shaft_dist, j),
                       Param(f"clearance.{j}.phi_rad", PHI, j)]
        ts = mech.revolute[j]
        src.screws += [ParallelScrew(_retarget(ts, SCREW6["vx"]), j, f"clearance.{j}.ex",
                                     index),
                       ParallelScrew(_retarget(ts, SCREW6["vy"]), j, f"clearance.{j}.ey",
                                     index)]
    return src


def _ball(entry, index, mech: ParallelMechanism, label) -> Source:
    src = BallClearanceSource("ball-clearance", index, label)
    src.contact = bool(entry.contact)
    src.radii = np.full(len(entry.joint_list), float(entry.value))
    for b in entry.joint_list:
        src.params += [Param(f"ball-clearance.{b}.z", Z, b),
                       Param(f"ball-clearance.{b}.phi_rad", PHI, b)]
        if not src.contact:
            src.params.append(Param(f"ball-clearance.{b}.s", S01, b))
        t = mech.balls[b]
        for ax in ("vx", "vy", "vz"):
            src.screws.append(ParallelScrew([Target(t.limb, t.slot, SCREW6[ax])], b,
                                            f"ball-clearance.{b}.e{ax[1]}", index))
    return src


def build_parallel_sources(tolerances, mech: ParallelMechanism) -> list[Source]:
    """Sources for every tolerance entry of a parallel config, in entry order."""
    makers = {"structural": _structural, "actuation": _actuation, "clearance": _clearance,
              "ball-clearance": _ball}
    sources = [makers[t.source](t, i, mech, _label(t, i, t.source))
               for i, t in enumerate(tolerances)]
    return finish(sources, tolerances)

