"""Six-component structural twist errors (MODEL.md 3.2; seed 003's local POE).

A twist ``dxi = (wx, wy, wz, vx, vy, vz)`` per joint, inserted as ``exp(dxi)`` at the
joint's ``twist`` slot: the joint frame for D–H descriptions, the joint's local frame for
local POE (``T_k0 exp(dxi) exp(xi q)``), and the base frame at home for POE in the base
frame (``... exp(S_{k-1} q_{k-1}) exp(dxi) exp(S_k q_k) ...``).  Complete and free of
D–H singularities.
"""

from __future__ import annotations

from screwerr.model.sources.base import Source, add_joint_params

COMPONENTS = ("wx", "wy", "wz", "vx", "vy", "vz")


def make(entry, index, chain, label) -> Source:
    src = Source("twist", index, label)
    add_joint_params(src, entry, chain, COMPONENTS, slot=lambda c: "twist",
                     screw=lambda c: c, unit=lambda c: "rad" if c[0] == "w" else "mm")
    return src
