"""Config models of parallel mechanisms (``kind: delta | gough-stewart | rupu |
spherical2 | parallel``).

Each model validates its geometry keys (library units, mm and rad) and builds the
:class:`~screwerr.model.mechanisms.limbs.ParallelMechanism` once (``model()``), which the
tolerance entries then resolve their names against.
"""

from __future__ import annotations

from typing import Any, ClassVar, Literal, Optional

import numpy as np
from pydantic import PrivateAttr, model_validator

from screwerr.maths import lie
from screwerr.model.mechanisms import limbs as pm
from screwerr.config._fields import (Angle, Length, Model, NumOrStr, Placement, Problem, Text, Vec3,
                      Vec3Length, fail, quantity)

class _ParallelBase(Model):
    """Common to the parallel kinds: ``tool`` (the tool frame in the platform frame)."""

    tool: Optional[Placement] = None

    _built: Any = PrivateAttr(default=None)
    is_parallel: ClassVar[bool] = True

    def model(self) -> pm.ParallelMechanism:
        if self._built is None:
            self._built = self._build()
        return self._built

    def _tool(self):
        return None if self.tool is None else self.tool.matrix()

    def _build(self) -> pm.ParallelMechanism:  # pragma: no cover - every kind has one
        raise NotImplementedError

    def _check(self) -> None:
        """Checks of the keys themselves (fail() at the key), run before building."""

    @model_validator(mode="after")
    def _try_build(self):
        self._check()
        try:
            self.model()
        except (ValueError, ArithmeticError) as exc:       # LinAlgError is a ValueError
            # "Lb is too short: ...": the message names the key it is about
            msg = str(exc)
            first = msg.split(" ", 1)[0]
            fail(msg, *((first,) if first in type(self).model_fields else ()))
        return self

    @property
    def joint_names(self) -> list[str]:
        return list(self.model().actuators)


class DeltaMechanism(_ParallelBase):
    """Delta robot (SPEC.md): R, r, La, Lb, a1, a2 (mm)."""

    kind: Literal["delta"]
    R: Length
    r: Length
    La: Length
    Lb: Length
    a1: Length = 0.0
    a2: Length = 0.0

    def _check(self) -> None:
        for key in ("R", "La", "Lb"):
            if not getattr(self, key) > 0:
                fail(f"expected a positive length, got {getattr(self, key):g} mm", key)
        for key in ("r", "a1", "a2"):
            if getattr(self, key) < 0:
                fail(f"expected a length >= 0, got {getattr(self, key):g} mm", key)

    def _build(self):
        return pm.delta(self.R, self.r, self.La, self.Lb, self.a1, self.a2, tool=self._tool())


class GoughStewartMechanism(_ParallelBase):
    """Gough-Stewart platform: 6 legs, U at the base, P (actuated), S at the platform.

    Either ``base_points`` and ``platform_points`` (6 x [x, y, z], base and platform
    frames), or ``base_radius``, ``platform_radius`` with ``base_spacing`` and
    ``platform_spacing`` (the angle between the two anchors of a pair; pairs centred at
    0, 120, 240 deg on the base and 60, 180, 300 deg on the platform).  ``home``: the
    platform pose at which the nominal leg lengths are measured (default the platform
    centred ``base_radius`` above the base).
    """

    kind: Literal["gough-stewart"]
    base_points: Optional[list[Vec3Length]] = None
    platform_points: Optional[list[Vec3Length]] = None
    base_radius: Optional[Length] = None
    platform_radius: Optional[Length] = None
    base_spacing: Angle = 0.2617993877991494
    platform_spacing: Angle = 0.2617993877991494
    home: Optional[Placement] = None

    def _check(self) -> None:
        pts = self.base_points is not None or self.platform_points is not None
        radii = self.base_radius is not None or self.platform_radius is not None
        if pts and radii:
            fail("give either base_points/platform_points or base_radius/platform_radius, "
                 "not both", "base_radius")
        if not pts and not radii:
            fail("a Gough-Stewart platform needs base_points and platform_points (6 each) "
                 "or base_radius and platform_radius")
        if pts:
            for key in ("base_points", "platform_points"):
                v = getattr(self, key)
                if v is None or len(v) != 6:
                    fail(f"expected 6 anchor points [x, y, z], got "
                         f"{0 if v is None else len(v)}", key)
        else:
            for key in ("base_radius", "platform_radius"):
                v = getattr(self, key)
                if v is None or not v > 0:
                    fail("expected a positive radius", key)

    def anchors(self) -> tuple[np.ndarray, np.ndarray]:
        if self.base_points is not None:
            return np.asarray(self.base_points, float), np.asarray(self.platform_points, float)
        b = pm.hexagon_points(self.base_radius,
                              pm.paired_angles(np.degrees(self.base_spacing), 0.0))
        p = pm.hexagon_points(self.platform_radius,
                              pm.paired_angles(np.degrees(self.platform_spacing), 60.0))
        # pair the legs: base anchor k with the nearest platform anchors of the two
        # neighbouring pairs (the usual crossed arrangement)
        p = np.roll(p, 1, axis=0)
        return b, p

    def _build(self):
        b, p = self.anchors()
        home = self.home.matrix() if self.home is not None else lie.trans(
            0.0, 0.0, float(np.max(np.linalg.norm(b, axis=1))))
        return pm.gough_stewart(b, p, home, tool=self._tool())


class RupuMechanism(_ParallelBase):
    """3-RUPU with the C-A chain (seed 002): ``R`` base radius, ``r`` platform radius,
    ``ls`` swing link, ``height`` of the platform at home (mm); ``base_angles`` and
    ``platform_angles`` of the three limbs (default 0, 120, 240 deg)."""

    kind: Literal["rupu"]
    R: Length
    r: Length
    ls: Length
    height: Length
    base_angles: tuple[Angle, Angle, Angle] = (0.0, 2.0943951023931953, 4.1887902047863905)
    platform_angles: tuple[Angle, Angle, Angle] = (0.0, 2.0943951023931953,
                                                   4.1887902047863905)

    def _build(self):
        for key in ("R", "r", "ls", "height"):
            if not getattr(self, key) > 0:
                fail(f"expected a positive length, got {getattr(self, key)} mm", key)
        return pm.rupu(self.R, self.r, self.ls, self.height,
                       base_angles=np.degrees(self.base_angles),
                       platform_angles=np.degrees(self.platform_angles), tool=self._tool())


class Spherical2Mechanism(_ParallelBase):
    """The 2-DOF spherical gearshift (seed 001): ``knob`` (mm), the distance of the knob
    tip (the default tool point) from the centre.  Trajectory points are knob tip
    positions (their direction is what counts)."""

    kind: Literal["spherical2"]
    knob: Length = 100.0

    def _build(self):
        if not self.knob > 0:
            fail("expected a positive length", "knob")
        return pm.spherical2(self.knob, tool=self._tool())


class LimbJoint(Model):
    """A joint of a generic limb, at home, in the base frame: ``type`` R, P, U or S;
    ``point`` (mm); ``axis`` (R, P) or ``axes`` (U: two axes); ``spin`` (S, optional:
    the axis about which its three-angle form turns last); ``actuator`` (a name; limbs
    naming the same actuator share it); ``home`` (the joint value at home: angle for R,
    length for P)."""

    name: Optional[Text] = None
    type: Literal["R", "P", "U", "S"]
    point: Vec3Length = (0.0, 0.0, 0.0)
    axis: Optional[Vec3] = None
    axes: Optional[list[Vec3]] = None
    spin: Optional[Vec3] = None
    actuator: Optional[Text] = None
    home: Optional[NumOrStr] = None

    @model_validator(mode="after")
    def _shape(self):
        if self.home is not None:
            try:
                self.home = quantity(self.home, "angle" if self.type == "R" else "length")
            except Problem as p:
                fail(p.message, "home")
        if self.type in ("R", "P") and self.axis is None:
            fail(f"a {self.type} joint needs axis: [x, y, z]", "axis")
        if self.type == "U" and (self.axes is None or len(self.axes) != 2):
            fail("a U joint needs axes: [[x, y, z], [x, y, z]] (two axes)", "axes")
        if self.type in ("U", "S") and self.actuator is not None:
            fail("U and S joints are passive here; actuate an R or P joint", "actuator")
        for key in ("axis", "spin"):
            v = getattr(self, key)
            if v is not None and not np.linalg.norm(v) > 0:
                fail("expected a non-zero direction", key)
        if self.axes is not None:
            a = np.asarray(self.axes, float)
            if np.linalg.norm(np.cross(a[0], a[1])) < 1e-9 * np.linalg.norm(a[0]) * \
                    np.linalg.norm(a[1]):
                fail("the two axes of a U joint must not be parallel", "axes")
        return self


class Limb(Model):
    name: Text
    joints: list[LimbJoint]


class GenericParallelMechanism(_ParallelBase):
    """A parallel mechanism described limb by limb (see docs/config.md).

    ``limbs``: each a ``name`` and ``joints`` base to platform (at home, base frame);
    ``home``: the platform pose at home; ``spherical``: the platform only turns about
    ``centre`` (then only rotations close).
    """

    kind: Literal["parallel"]
    limbs: list[Limb]
    home: Placement = Placement()
    spherical: bool = False
    centre: Vec3Length = (0.0, 0.0, 0.0)

    def _build(self):
        if len(self.limbs) < 2:
            fail("a parallel mechanism needs at least two limbs", "limbs")
        seen = set()
        specs = []
        for i, limb in enumerate(self.limbs):
            if limb.name in seen:
                fail(f"limb name '{limb.name}' is used twice", "limbs", i, "name")
            seen.add(limb.name)
            joints, jn = [], set()
            for k, j in enumerate(limb.joints):
                name = j.name or f"j{k + 1}"
                if name in jn:
                    fail(f"joint name '{name}' is used twice in limb {limb.name}", "limbs",
                         i, "joints", k, "name")
                jn.add(name)
                d = {"name": name, "type": j.type, "point": j.point, "axis": j.axis,
                     "axes": j.axes, "spin": j.spin, "actuator": j.actuator,
                     "home": 0.0 if j.home is None else j.home}
                joints.append(d)
            if not joints:
                fail("a limb needs at least one joint", "limbs", i, "joints")
            specs.append({"name": limb.name, "joints": joints})
        home = self.home.matrix()
        if self.spherical:
            home[:3, 3] = self.centre
        mech = pm.generic(specs, home, tool=self._tool(), spherical=self.spherical,
                          centre=np.asarray(self.centre, float))
        if not mech.actuators:
            fail("no joint is actuated; mark the driven joints with actuator: <name>",
                 "limbs")
        return mech

