"""D–H parameter errors (seed 000, eqs. 11–12; MODEL.md 3.1).

``Delta theta, Delta d`` are one screw along the z axis that ``theta, d`` act on and
``Delta a, Delta alpha`` one along the x axis of ``a, alpha``; ``Delta beta`` (Hayati)
a rotation about y after ``alpha``.  Inserted exactly where the parameter acts, so the
exact model equals the chain with perturbed parameters:
``Rz(theta) Tz(d) [Rz(Dtheta) Tz(Dd)] Tx(a) Rx(alpha) [Tx(Da) Rx(Dalpha)] Ry(beta) [Ry(Dbeta)]``.
Sampled per joint and parameter from its distribution.
"""

from __future__ import annotations

from screwerr.model.mechanisms.serial import DH_SCREW
from screwerr.model.sources.base import Source, add_joint_params

UNIT = {"theta": "rad", "d": "mm", "a": "mm", "alpha": "rad", "beta": "rad"}
ORDER = ("theta", "d", "a", "alpha", "beta")


def make(entry, index, chain, label) -> Source:
    src = Source("dh", index, label)
    add_joint_params(src, entry, chain, ORDER, slot=lambda p: f"dh.{p}",
                     screw=DH_SCREW.__getitem__, unit=UNIT.__getitem__)
    return src
