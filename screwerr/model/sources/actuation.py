"""Actuation errors (seed 003): an offset of the joint variable, angle (R) or length (P).

Inserted at the joint's ``post`` slot as ``Rz(dq)`` / ``Tz(dq)``, so the exact model is
``J(q + dq)``; keyway or coupling play and encoder error all enter this way.
"""

from __future__ import annotations

from screwerr.model.mechanisms.serial import SCREW
from screwerr.model.sources.base import Param, Source, VirtualScrew


def make(entry, index, chain, label) -> Source:
    src = Source("actuation", index, label)
    for jname in entry.joint_list:
        k = chain.joint_index(jname)
        revolute = chain.joint_types[k] == "R"
        unit = "rad" if revolute else "mm"
        src.params.append(Param(f"actuation.{jname}.q_{unit}", entry.values[jname], jname))
        src.screws.append(VirtualScrew(chain.slots[k]["post"],
                                       SCREW["wz" if revolute else "vz"], jname,
                                       f"actuation.{jname}.q"))
    return src
