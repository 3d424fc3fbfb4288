"""Config models of ``loads:`` and ``compliance:`` (SPEC.md "Loads and compliance").

Values are resolved into library units: N, N*mm, kg, kg*mm^2, N/mm^2 (moduli), N/mm and
N*mm/rad (stiffnesses), mm, mm^2, mm^4, and mm/s^2 for accelerations (gravity is written
in m/s^2 and stored x 1000).  Bare numbers take :data:`screwerr.maths.units.DEFAULT_UNITS`
(force N, mass kg, torque N*mm, moduli GPa, stiffness N/mm or N*mm/rad, second moments
mm^4, areas mm^2, accelerations m/s^2, inertia kg*mm^2); lengths take the config's
``units.length``.

Names (joints, actuators, links) are checked against the mechanism of the config being
validated (``context().mechanism``): a serial arm's joints, which also name its links
(one link per joint: the body that joint moves); a parallel mechanism's actuators and
its ``links`` catalogue (``ParallelMechanism.links``).  Without a mechanism (a model
validated on its own, or a config whose mechanism failed) the values are checked and the
names left unresolved.

Resolved attributes the propagation uses (read-only properties; the keys as written
stay what the fields hold):

- ``Loads``: ``gravity`` (3,) mm/s^2, base frame; ``payload`` (or None); ``wrench`` (or
  None); ``inertial``; ``link_masses`` {link name: LinkMass} (``all`` expanded, in the
  mechanism's order), ``link_labels`` {link name: key path of its entry}.
- ``Payload``: ``mass`` (kg, the nominal: the number written, the centre of a ``±``
  band), ``mass_dist`` (a :class:`~screwerr.sampling.distributions.Dist` of the mass in
  kg when it is random, else None), ``cog`` (3,) mm in the tool frame, ``inertia`` 3 x 3
  kg*mm^2 about the cog, tool-frame axes (``inertia_matrix()`` as an array).
- ``Wrench``: ``force`` (3,) N, ``torque`` (3,) N*mm, ``frame`` tool | base.
- ``LinkMass``: ``mass`` kg, ``cog_point`` (3,) mm in the joint's post-slot frame or
  None, ``cog_fraction`` (0..1 from the link's proximal end) or None (exactly one is
  set; default fraction 0.5), ``inertia`` 3 x 3 kg*mm^2 about the cog.
- ``Compliance``: ``joint_stiffness`` {joint: k} (serial; N*mm/rad for R joints, N/mm
  for P), ``actuator_stiffness`` {actuator: k} (parallel; by the actuator's joint type),
  ``joint_labels`` / ``actuator_labels`` {name: key path of the value},
  ``beams_by_link`` {link: Beam} (mechanism order).
- ``Beam``: ``link_list`` (the links it applies to), ``label`` (``compliance.beams.0``),
  ``E``, ``G`` (N/mm^2), ``A`` (mm^2), ``Iy``, ``Iz``, ``J`` (mm^4), ``props``
  (:class:`~screwerr.maths.sections.SectionProps`).

This module must not import :mod:`.schema` at import time (which imports it).
"""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path
from typing import Annotated, Any, Literal, Optional, Union

import numpy as np
from pydantic import Field, PlainSerializer, PlainValidator, PrivateAttr, model_validator

from screwerr.config._fields import (Model, NumOrStr, Problem, Vec3Length, _plain, context,
                                     fail, names_spec, quantity, raise_problem, unknown, vector)
from screwerr.maths import sections as sec
from screwerr.maths.units import describe, kind_of_unit
from screwerr.sampling.distributions import Dist

__all__ = ["Loads", "Payload", "MassValue", "Wrench", "LinkMass", "Compliance", "Beam",
           "Material", "Section", "RoundSection", "TubeSection", "RectSection",
           "resolve_mass", "trajectory_timing", "untimed_problem", "STANDARD_GRAVITY"]

STANDARD_GRAVITY = (0.0, 0.0, -9810.0)   # mm/s^2: the default [0, 0, -9.81] m/s^2
_AS_IS = PlainSerializer(lambda v: v, return_type=Any)
_AS_LIST = PlainSerializer(lambda v: [float(x) for x in v], return_type=list[float])
_AS_ROWS = PlainSerializer(lambda v: [[float(x) for x in r] for r in v],
                           return_type=list[list[float]])
_List3 = Annotated[list[NumOrStr], Field(min_length=3, max_length=3)]
_List6 = Annotated[list[NumOrStr], Field(min_length=6, max_length=6)]
_ZERO3 = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
_STIFFNESS_KIND = {"R": "rotational_stiffness", "P": "linear_stiffness"}
_JOINT_TYPE = {"R": "revolute", "P": "prismatic"}
# slack for rounded input (CAD or catalogue values), not a numerical cut-off
_ROUNDING = 1e-3
_SYMMETRY = 1e-6


# -- scalar and vector fields ---------------------------------------------------------------
def _positive(kind: str, what: str):
    def parse(v: Any) -> float:
        x = quantity(v, kind)
        if not x > 0:
            raise Problem(f"expected {what} > 0, got {describe(v)}")
        return x
    return parse


def _q(kind: str):
    return lambda v: quantity(v, kind)


def _field(func, schema_type=NumOrStr):
    return PlainValidator(_plain(func), json_schema_input_type=schema_type)


_AS_FLOAT = PlainSerializer(float, return_type=float)
PositiveLength = Annotated[float, _field(_positive("length", "a length")), _AS_FLOAT]
Modulus = Annotated[float, _field(_positive("modulus", "a modulus")), _AS_FLOAT]
Area = Annotated[float, _field(_positive("area", "an area")), _AS_FLOAT]
SecondMoment = Annotated[float, _field(_positive("second_moment", "a second moment")),
                         _AS_FLOAT]
Vec3Force = Annotated[tuple[float, float, float], _field(
    lambda v: vector(v, 3, _q("force"), "3 forces [fx, fy, fz]"), _List3), _AS_LIST]
Vec3Torque = Annotated[tuple[float, float, float], _field(
    lambda v: vector(v, 3, _q("torque"), "3 torques [mx, my, mz]"), _List3), _AS_LIST]
Vec3Acceleration = Annotated[tuple[float, float, float], _field(
    lambda v: vector(v, 3, _q("acceleration"), "3 accelerations [x, y, z]"), _List3),
    _AS_LIST]


def _inertia(v: Any) -> tuple[tuple[float, float, float], ...]:
    """6 values ``[ixx, iyy, izz, ixy, ixz, iyz]`` or a 3 x 3 matrix -> 3 x 3 (kg*mm^2);
    symmetric, positive semidefinite, principal moments obeying the triangle inequality."""
    what = ("an inertia about the cog: 6 values [ixx, iyy, izz, ixy, ixz, iyz] or a 3 x 3 "
            "matrix (kg*mm^2)")
    if not isinstance(v, (list, tuple)):
        raise Problem(f"expected {what}, got {describe(v)}")
    rows_given = len(v) == 3 and all(isinstance(r, (list, tuple)) for r in v)
    if len(v) == 6 and not any(isinstance(x, (list, tuple)) for x in v):
        ixx, iyy, izz, ixy, ixz, iyz = vector(v, 6, _q("inertia"), what)
        m = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    elif rows_given:
        rows = []
        for i, r in enumerate(v):
            try:
                rows.append(vector(r, 3, _q("inertia"), "a row of 3 values"))
            except Problem as p:
                raise p.within(i) from None
        m = np.array(rows)
        scale = float(np.abs(m).max())
        for i, j in ((0, 1), (0, 2), (1, 2)):
            if abs(m[i, j] - m[j, i]) > _SYMMETRY * scale:
                raise Problem(f"expected a symmetric inertia matrix, got [{i}][{j}] = "
                              f"{m[i, j]:g} and [{j}][{i}] = {m[j, i]:g}", j, i)
        m = 0.5 * (m + m.T)
    else:
        raise Problem(f"expected {what}, got {len(v)} values")
    eig = np.linalg.eigvalsh(m)
    scale = float(np.abs(eig).max())
    shown = ", ".join(f"{x:.6g}" for x in eig)
    if eig.min() < -_ROUNDING * scale:
        raise Problem(f"an inertia matrix must be positive semidefinite; its principal "
                      f"moments are {shown} kg*mm^2 (check the signs of ixy, ixz, iyz: "
                      f"they are the matrix entries, -∫xy dm)")
    if eig.max() > eig.sum() - eig.max() + _ROUNDING * scale:
        raise Problem(f"the principal moments {shown} kg*mm^2 break the triangle "
                      f"inequality (the largest exceeds the sum of the other two), which "
                      f"no rigid body does")
    return tuple(tuple(float(x) for x in row) for row in m)


Inertia = Annotated[tuple[tuple[float, float, float], ...], _field(
    _inertia, Union[_List6, Annotated[list[_List3], Field(min_length=3, max_length=3)]]),
    _AS_ROWS]


# -- the payload's mass ---------------------------------------------------------------------
_MASS_KEYS = ("nominal", "tol", "sigma", "distribution")
_PM = ("±", "+/-", "+-")


class MassValue(Model):
    """The mapping form of a payload mass (documents the input; see :func:`resolve_mass`)."""

    nominal: NumOrStr
    tol: Optional[NumOrStr] = None
    sigma: Optional[NumOrStr] = None
    distribution: Optional[Literal["normal", "truncnormal", "uniform", "triangular",
                                   "fixed"]] = None


def _split_nominal(text: str) -> tuple[str, str] | None:
    """``"5 ± 0.5 kg"`` -> (``"5 kg"``, ``"±0.5 kg"``); ``"5 kg +0.5/-0.2"`` -> (``"5 kg"``,
    ``"+0.5/-0.2 kg"``); None for one value."""
    import re

    from screwerr.maths.units import _NUMBER   # the one number pattern

    t = text.replace("\u2212", "-").strip()
    m = re.match(rf"^({_NUMBER})\s*([^\d\s±+/-]*)\s*((?:±|\+/-|\+-).*|[+-].*/.*)$", t)
    if not m:
        return None
    nominal, unit, rest = m.group(1), m.group(2), m.group(3).strip()
    tail = re.search(r"[^\d\s.eE+/±-]+\s*$", rest)
    band_unit = tail.group(0).strip() if tail else ""
    if unit and not band_unit:
        rest = f"{rest} {unit}"
    return f"{nominal} {unit or band_unit}".strip(), rest


def resolve_mass(raw: Any) -> tuple[float, Dist | None]:
    """A payload mass -> ``(nominal kg, Dist in kg or None)``; raises :class:`Problem`.

    ``5``, ``"5 kg"``, ``"500 g"``: fixed.  ``"5 ± 0.5 kg"``, ``"5 +0.5/-0.2 kg"``: a band
    about the nominal, normal (±3 sigma).  ``{nominal, tol, sigma, distribution}``: as a
    tolerance value (docs/config.md), about the nominal.  The masses a distribution can
    give must be ≥ 0: a bounded one's band, and for a normal (not cut) nominal ≥ 6 sigma.
    """
    from screwerr.config.schema import resolve_tolerance_value

    if isinstance(raw, dict):
        for key in raw:
            if key not in _MASS_KEYS:
                from screwerr.config._fields import unknown_key_message
                raise Problem(unknown_key_message(key, _MASS_KEYS), str(key))
        if "nominal" not in raw:
            raise Problem("a mass mapping needs nominal: (kg), like {nominal: 5, tol: 0.5}")
        nominal = _nominal(raw["nominal"], "nominal")
        spread = {k: raw[k] for k in ("tol", "sigma", "distribution")
                  if raw.get(k) is not None}
        if "tol" not in spread and "sigma" not in spread:
            kind = spread.get("distribution")
            if kind not in (None, "fixed"):
                raise Problem(f"distribution '{kind}' needs tol: or sigma:, like "
                              f"{{nominal: 5, tol: 0.5, distribution: {kind}}}",
                              "distribution")
            return nominal, None
        if spread.get("distribution") == "fixed":
            raise Problem("distribution 'fixed' is the nominal alone; drop tol:/sigma: or "
                          "name another distribution", "distribution")
        offset = resolve_tolerance_value(spread, "mass", None)
        where: tuple = ()
    elif isinstance(raw, str) and _split_nominal(raw) is not None:
        nominal_text, band_text = _split_nominal(raw)
        nominal = _nominal(nominal_text)
        offset = resolve_tolerance_value(band_text, "mass", "normal")
        where = ()
    elif isinstance(raw, str) and raw.strip().startswith(_PM):
        raise Problem(f"expected a mass with its spread, like '5 ± 0.5 kg' (a band alone "
                      f"has no nominal), got {describe(raw)}")
    else:
        return _nominal(raw), None
    dist = dataclasses.replace(offset, low=offset.low + nominal, high=offset.high + nominal,
                               mean=offset.mean + nominal)
    if not dist.is_random:
        return nominal, None
    _check_mass_dist(dist, *where)
    return nominal, dist


def _nominal(v: Any, *where: str) -> float:
    try:
        m = quantity(v, "mass")
    except Problem as p:
        raise p.within(*where) from None
    if m < 0:
        raise Problem(f"expected a mass ≥ 0, got {describe(v)}", *where)
    return m


def _check_mass_dist(d: Dist, *where) -> None:
    if d.kind == "normal":
        if d.mean < 6.0 * d.sigma:
            p = 0.5 * math.erfc(d.mean / (d.sigma * math.sqrt(2.0)))
            raise Problem(f"a normal mass distribution is not cut at its band: with mean "
                          f"{d.mean:g} kg and sigma {d.sigma:g} kg a sample is negative "
                          f"with probability {p:.2g}; keep the nominal at 6 sigma or more, "
                          f"or use distribution: truncnormal (cut at the band)", *where)
    elif d.low < 0:
        raise Problem(f"the mass band reaches {d.low:g} kg; masses must stay ≥ 0", *where)


def _mass_field(v: Any) -> tuple[float, Dist | None]:
    if isinstance(v, bool) or not isinstance(v, (int, float, str, dict)):
        raise Problem(f"expected a mass like 5, '5 kg' or '5 ± 0.5 kg', or a mapping "
                      f"{{nominal, tol, sigma, distribution}}, got {describe(v)}")
    return resolve_mass(v)


MassInput = Union[Annotated[float, Field(ge=0)], str, MassValue]


class Payload(Model):
    """A rigid body fixed to the tool / platform frame: ``mass`` (kg; may be a
    distribution), ``cog`` (tool frame), ``inertia`` about the cog (tool-frame axes)."""

    mass: Annotated[Any, PlainValidator(_plain(_mass_field), json_schema_input_type=MassInput),
                    _AS_IS]
    cog: Vec3Length = (0.0, 0.0, 0.0)
    inertia: Inertia = _ZERO3

    _mass_dist: Optional[Dist] = PrivateAttr(default=None)

    @model_validator(mode="after")
    def _split(self) -> "Payload":
        if isinstance(self.mass, tuple):
            self.mass, self._mass_dist = self.mass
        return self

    @property
    def mass_dist(self) -> Dist | None:
        """The mass's distribution (kg) when it is random, else None."""
        return self._mass_dist

    def inertia_matrix(self) -> np.ndarray:
        return np.array(self.inertia, dtype=np.float64)


class Wrench(Model):
    """An external wrench at the tool point: ``force`` (N), ``torque`` (N*mm), in the
    ``frame`` tool (default) or base."""

    force: Vec3Force = (0.0, 0.0, 0.0)
    torque: Vec3Torque = (0.0, 0.0, 0.0)
    frame: Literal["tool", "base"] = "tool"


def _cog(v: Any) -> float | tuple[float, float, float]:
    if isinstance(v, (list, tuple)):
        return vector(v, 3, _q("length"), "a point [x, y, z] (lengths)")
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise Problem(f"expected a fraction along the link (0 .. 1 from its proximal end) "
                      f"or a point [x, y, z], got {describe(v)}")
    x = float(v)
    if not (math.isfinite(x) and 0.0 <= x <= 1.0):
        raise Problem(f"expected a fraction along the link from 0 (its proximal end) to 1 "
                      f"(its distal end), got {describe(v)}")
    return x


def _link_inertia(v: Any) -> float | tuple:
    """One number (a slender link's moment about axes normal to it) or a full inertia."""
    if isinstance(v, (list, tuple)):
        return _inertia(v)
    x = quantity(v, "inertia")
    if x < 0:
        raise Problem(f"expected an inertia ≥ 0, got {describe(v)}")
    return x


class LinkMass(Model):
    """The mass of one link (kg), its centre of mass ``cog`` and its ``inertia`` about it
    (default a point mass)."""

    mass: Annotated[float, _field(lambda v: _nominal(v)), _AS_FLOAT]
    cog: Optional[Annotated[Any, _field(_cog, Union[Annotated[float, Field(ge=0, le=1)],
                                                    _List3]), _AS_IS]] = None
    inertia: Optional[Annotated[Any, _field(_link_inertia, Union[
        NumOrStr, _List6, Annotated[list[_List3], Field(min_length=3, max_length=3)]]),
        _AS_IS]] = None

    _point: Optional[tuple] = PrivateAttr(default=None)     # serial: the resolved cog
    _serial: Optional[bool] = PrivateAttr(default=None)

    @property
    def cog_point(self) -> tuple[float, float, float] | None:
        """The cog (mm) in the frame of the joint that moves the link (serial arms; a
        fraction resolved along the link, default its middle); None on a parallel
        mechanism."""
        if self._point is not None:
            return self._point
        return self.cog if isinstance(self.cog, tuple) else None

    @property
    def cog_fraction(self) -> float | None:
        """The cog as a fraction along the link from its proximal end (default 0.5);
        None when given as a point."""
        if isinstance(self.cog, tuple):
            return None
        return 0.5 if self.cog is None else float(self.cog)

    @property
    def transverse_inertia(self) -> float | None:
        """A parallel mechanism's (slender) link: its moment of inertia about axes normal
        to it through the cog (kg*mm^2, default 0); None for a full inertia."""
        if isinstance(self.inertia, tuple):
            return None
        return 0.0 if self.inertia is None else float(self.inertia)

    def inertia_matrix(self) -> np.ndarray:
        """The inertia about the cog as :mod:`screwerr.propagation.loads` takes it: (3, 3)
        kg*mm^2 (serial: in the joint's post-slot frame), or for a parallel mechanism's
        slender link its transverse moment as a 0-d array."""
        if isinstance(self.inertia, tuple):
            return np.array(self.inertia, dtype=np.float64)
        if self._serial is False or (self._serial is None and self.inertia is not None):
            return np.asarray(self.transverse_inertia, dtype=np.float64)
        return np.zeros((3, 3))


def _serial_links(mech) -> dict[str, np.ndarray]:
    """Per joint of a serial arm the vector (mm) of its link in its post-slot frame: to
    the next joint's frame origin (its pre slot), the last one to the tool point."""
    from screwerr.model.mechanisms import serial

    chain = serial.from_config(mech)
    n = chain.n_joints
    q0 = np.zeros((1, n))
    post = chain.slot_transforms(q0, [chain.slots[k]["post"] for k in range(n)])[0]
    ends = [chain.slot_transforms(q0, [chain.slots[k + 1]["pre"]])[0, 0][:3, 3]
            for k in range(n - 1)] + [chain.forward(q0)[0][:3, 3]]
    return {name: post[k][:3, :3].T @ (ends[k] - post[k][:3, 3])
            for k, name in enumerate(chain.joint_names)}


# -- the mechanism's names --------------------------------------------------------------------
@dataclasses.dataclass
class _Names:
    parallel: bool
    joints: dict[str, str]          # serial joints -> type
    actuators: dict[str, str]       # parallel actuators -> type
    links: list[str]
    kind: str


def _names() -> _Names | None:
    mech = context().mechanism
    if mech is None:
        return None
    if getattr(mech, "is_parallel", False):
        pm = mech.model()
        links = list(getattr(pm, "links", None) or {})
        return _Names(True, {}, dict(zip(pm.actuators, pm.actuator_types)), links, pm.kind)
    return _Names(False, dict(mech.joint_types), {}, list(mech.joint_names), "serial")


def _no_links(names: _Names) -> str:
    return (f"this {names.kind} mechanism has no links to give "
            + ("masses or beams (it closes rotations only)" if names.kind == "spherical2"
               else "masses or beams"))


def _per_name(given: dict, catalogue: list[str], what: str, key: str,
              ) -> dict[str, str]:
    """Names of the mapping ``given`` (``all`` and names) -> {name: the key it came from},
    catalogue order; named entries win over ``all``."""
    for name in given:
        if name != "all" and name not in catalogue:
            raise Problem(unknown(what, name, catalogue), key, name)
    out = {}
    for name in catalogue:
        if name in given:
            out[name] = name
        elif "all" in given:
            out[name] = "all"
    return out


# -- loads ------------------------------------------------------------------------------------
class Loads(Model):
    """What loads the mechanism: ``gravity``, a ``payload``, an external ``wrench``, the
    d'Alembert loads when ``inertial``, and masses of ``links``."""

    gravity: Vec3Acceleration = STANDARD_GRAVITY
    payload: Optional[Payload] = None
    wrench: Optional[Wrench] = None
    inertial: bool = False
    links: dict[str, LinkMass] = Field(default_factory=dict)

    _link_masses: dict = PrivateAttr(default_factory=dict)
    _link_labels: dict = PrivateAttr(default_factory=dict)

    @property
    def link_masses(self) -> dict[str, LinkMass]:
        return dict(self._link_masses)

    @property
    def link_labels(self) -> dict[str, str]:
        return dict(self._link_labels)

    @model_validator(mode="after")
    def _resolve(self) -> "Loads":
        names = _names()
        if names is None:
            self._link_masses = {k: v for k, v in self.links.items() if k != "all"}
            self._link_labels = {k: f"loads.links.{k}" for k in self._link_masses}
            return self
        if self.links and not names.links:
            fail(_no_links(names), "links")
        try:
            keys = _per_name(self.links, names.links, "link", "links")
        except Problem as p:
            raise_problem(p)
        vectors = None if names.parallel else _serial_links(context().mechanism)
        out = {}
        for name, key in keys.items():
            entry = self.links[key]
            if names.parallel:
                if isinstance(entry.cog, tuple):
                    fail("a link of a parallel mechanism takes its cog as a fraction along "
                         "it (0 .. 1 from its proximal end, default 0.5), got a point",
                         "links", key, "cog")
                if isinstance(entry.inertia, tuple):
                    fail("a link of a parallel mechanism is slender: its inertia is one "
                         "number, the moment about axes normal to the link through its "
                         "cog (kg*mm^2; its spin about its own axis is idle)",
                         "links", key, "inertia")
            elif entry.inertia is not None and not isinstance(entry.inertia, tuple):
                fail("a serial arm's link takes a full inertia: 6 values [ixx, iyy, izz, "
                     "ixy, ixz, iyz] or a 3 x 3 matrix (kg*mm^2, the joint's frame axes)",
                     "links", key, "inertia")
            if key == "all":        # one entry, resolved per link: a copy each
                entry = entry.model_copy()
            entry._serial = not names.parallel
            if vectors is not None:
                entry._point = (entry.cog if isinstance(entry.cog, tuple) else
                                tuple(float(x) for x in entry.cog_fraction * vectors[name]))
            out[name] = entry
        self._link_masses = out
        self._link_labels = {n: f"loads.links.{k}" for n, k in keys.items()}
        return self


# -- compliance -------------------------------------------------------------------------------
def _stiffness_any(v: Any) -> Any:
    """A stiffness as written, checked without knowing the joint type."""
    if isinstance(v, bool) or not isinstance(v, (int, float, str)):
        raise Problem(f"expected a stiffness like '2e8 N*mm/rad' (revolute) or '5e4 N/mm' "
                      f"(prismatic), got {describe(v)}")
    kind = None
    if isinstance(v, str):
        from screwerr.maths.units import _ARTICLE, _QUANTITY_RE, _normalise
        m = _QUANTITY_RE.match(_normalise(v))
        unit = m.group(2) if m else ""
        kind = kind_of_unit(unit) if unit else None
        why = None if m else "not a number"
        if unit and kind not in _STIFFNESS_KIND.values():
            why = _ARTICLE[kind] if kind else f"unknown unit '{unit}'"
        if why:
            raise Problem(f"expected a stiffness like '2e8 N*mm/rad' (revolute: N*mm/rad, "
                          f"N*m/rad, N*m/deg ...) or '5e4 N/mm' (prismatic: N/mm, N/m, "
                          f"kN/mm ...), got {describe(v)} ({why})")
    x = quantity(v, kind or "linear_stiffness")
    if not x > 0:
        raise Problem(f"a stiffness must be > 0 (leave the element out to keep it rigid), "
                      f"got {describe(v)}")
    return v


def _stiffness_map(v: Any) -> dict[str, Any]:
    if not isinstance(v, dict):
        raise Problem(f"expected a mapping of names (or all) to stiffnesses, like "
                      f"{{all: '2e8 N*mm/rad'}}, got {describe(v)}")
    out = {}
    for key, val in v.items():
        if not isinstance(key, str) or not key:
            raise Problem(f"expected a name or all, got {describe(key)}", str(key))
        try:
            out[key] = _stiffness_any(val)
        except Problem as p:
            raise p.within(key) from None
    return out


Stiffnesses = Annotated[dict[str, Any], PlainValidator(
    _plain(_stiffness_map), json_schema_input_type=dict[str, NumOrStr]), _AS_IS]


def _stiffness(raw: Any, jtype: str, what: str, name: str) -> float:
    try:
        k = quantity(raw, _STIFFNESS_KIND[jtype])
    except Problem as p:
        raise Problem(f"{what} '{name}' is {_JOINT_TYPE[jtype]}: {p.message}") from None
    if not k > 0:
        raise Problem(f"a stiffness must be > 0 (leave the {what} out to keep it rigid), "
                      f"got {describe(raw)}")
    return k


def _links_spec(v: Any) -> Any:
    return names_spec(v, "link")


LinksSpec = Annotated[Union[Literal["all"], list[str]], PlainValidator(
    _plain(_links_spec), json_schema_input_type=Union[Literal["all"], list[str]]), _AS_IS]


class Material(Model):
    """Young's modulus ``E`` and shear modulus ``G`` (or Poisson's ratio ``nu``)."""

    E: Modulus
    G: Optional[Modulus] = None
    nu: Optional[float] = None

    @model_validator(mode="after")
    def _shear(self) -> "Material":
        if (self.G is None) == (self.nu is None):
            fail("give one of G: (the shear modulus, like '80 GPa') or nu: (Poisson's "
                 "ratio, G = E / (2 (1 + nu)))", *(("nu",) if self.G is not None else ()))
        if self.nu is not None:
            if not (math.isfinite(self.nu) and -1.0 < self.nu < 0.5):
                fail(f"expected Poisson's ratio between -1 and 0.5, got {self.nu:g}", "nu")
            self.G = self.E / (2.0 * (1.0 + self.nu))
        return self


class RoundSection(Model):
    """A solid round bar of diameter ``d``."""

    d: PositiveLength


class TubeSection(Model):
    """A round tube: outer diameter ``d``, wall ``t`` (< d/2)."""

    d: PositiveLength
    t: PositiveLength

    @model_validator(mode="after")
    def _wall(self) -> "TubeSection":
        if not self.t < self.d / 2.0:
            fail(f"expected a wall thinner than the tube's radius, got t = {self.t:g} mm "
                 f"with d/2 = {self.d / 2.0:g} mm (a solid bar is {{round: {{d: ...}}}})",
                 "t")
        return self


class RectSection(Model):
    """A solid rectangle: width ``b`` along the local y axis, height ``h`` along z."""

    b: PositiveLength
    h: PositiveLength


_SHAPES = ("round", "tube", "rect")
_EXPLICIT = ("A", "Iy", "Iz", "J")


class Section(Model):
    """One of ``round``, ``tube``, ``rect``, or the properties ``A``, ``Iy``, ``Iz``,
    ``J`` given together."""

    round: Optional[RoundSection] = None
    tube: Optional[TubeSection] = None
    rect: Optional[RectSection] = None
    A: Optional[Area] = None
    Iy: Optional[SecondMoment] = None
    Iz: Optional[SecondMoment] = None
    J: Optional[SecondMoment] = None

    _props: Any = PrivateAttr(default=None)

    @property
    def props(self) -> sec.SectionProps:
        return self._props

    @model_validator(mode="after")
    def _one(self) -> "Section":
        shapes = [s for s in _SHAPES if getattr(self, s) is not None]
        explicit = [k for k in _EXPLICIT if getattr(self, k) is not None]
        forms = shapes + (["A, Iy, Iz, J"] if explicit else [])
        if not forms:
            fail("expected a section: {round: {d: 30}}, {tube: {d: 40, t: 3}}, "
                 "{rect: {b: 30, h: 20}} or {A: 700, Iy: 4e4, Iz: 4e4, J: 2e4}")
        if len(forms) > 1:
            fail(f"give one section, got {' and '.join(forms)}",
                 shapes[1] if len(shapes) > 1 else explicit[0])
        if explicit:
            missing = [k for k in _EXPLICIT if getattr(self, k) is None]
            if missing:
                fail(f"an explicit section takes A, Iy, Iz and J together; missing "
                     f"{', '.join(missing)}", missing[0])
            self._check_explicit()
        try:
            if self.round is not None:
                props = sec.round_section(self.round.d)
            elif self.tube is not None:
                props = sec.tube_section(self.tube.d, self.tube.t)
            elif self.rect is not None:
                props = sec.rect_section(self.rect.b, self.rect.h)
            else:
                props = sec.explicit_section(self.A, self.Iy, self.Iz, self.J)
        except ValueError as exc:       # already refused above; kept for safety
            props = None
            problem = str(exc)
        if props is None:
            fail(problem)
        self._props = props
        return self

    def _check_explicit(self) -> None:
        polar = self.Iy + self.Iz
        if self.J > (1.0 + _ROUNDING * 10) * polar:
            fail(f"J = {self.J:g} mm^4 exceeds the polar moment Iy + Iz = {polar:g} mm^4; "
                 f"no section's torsion constant does (check the units: bare numbers are "
                 f"mm^4)", "J")
        least = self.A ** 2 / (2.0 * math.pi)
        if polar < (1.0 - _ROUNDING * 10) * least:
            fail(f"Iy + Iz = {polar:g} mm^4 is below A^2 / (2 pi) = {least:g} mm^4, the "
                 f"least any section of area A = {self.A:g} mm^2 has (a round bar's); check "
                 f"the units: bare numbers are mm^2 and mm^4", "Iy")


class Beam(Model):
    """Links modelled as 3-D Euler-Bernoulli cantilever beams of one material and
    section."""

    links: LinksSpec = "all"
    material: Material
    section: Section

    _link_list: list = PrivateAttr(default_factory=list)
    _label: str = PrivateAttr(default="")

    @model_validator(mode="before")
    @classmethod
    def _needs(cls, data: Any) -> Any:
        if isinstance(data, dict):
            if "material" not in data:
                fail("a beam needs material: {E: '207 GPa', G: '80 GPa'}", "material")
            if "section" not in data:
                fail("a beam needs section: {round: {d: 30}}, {tube: {d: 40, t: 3}}, "
                     "{rect: {b: 30, h: 20}} or {A: ..., Iy: ..., Iz: ..., J: ...}",
                     "section")
        return data

    @property
    def link_list(self) -> list[str]:
        return list(self._link_list)

    @property
    def label(self) -> str:
        return self._label

    @property
    def props(self) -> sec.SectionProps:
        return self.section.props

    E = property(lambda self: self.material.E, doc="Young's modulus, N/mm^2")
    G = property(lambda self: self.material.G, doc="shear modulus, N/mm^2")
    A = property(lambda self: self.section.props.A, doc="area, mm^2")
    Iy = property(lambda self: self.section.props.Iy, doc="second moment about y, mm^4")
    Iz = property(lambda self: self.section.props.Iz, doc="second moment about z, mm^4")
    J = property(lambda self: self.section.props.J, doc="torsion constant, mm^4")


class Compliance(Model):
    """Elastic elements: ``joints`` (serial: joint and drive stiffness), ``actuators``
    (parallel: drive stiffness), ``beams`` (links as beams). Elements not named are
    rigid; passive joints are free."""

    joints: Stiffnesses = Field(default_factory=dict)
    actuators: Stiffnesses = Field(default_factory=dict)
    beams: list[Beam] = Field(default_factory=list)

    _joint_stiffness: dict = PrivateAttr(default_factory=dict)
    _joint_labels: dict = PrivateAttr(default_factory=dict)
    _actuator_stiffness: dict = PrivateAttr(default_factory=dict)
    _actuator_labels: dict = PrivateAttr(default_factory=dict)
    _beams_by_link: dict = PrivateAttr(default_factory=dict)

    @property
    def joint_stiffness(self) -> dict[str, float]:
        """Serial joints -> stiffness: N*mm/rad (R), N/mm (P); mechanism order."""
        return dict(self._joint_stiffness)

    @property
    def joint_labels(self) -> dict[str, str]:
        return dict(self._joint_labels)

    @property
    def actuator_stiffness(self) -> dict[str, float]:
        """Parallel actuators -> stiffness: N*mm/rad (R), N/mm (P); mechanism order."""
        return dict(self._actuator_stiffness)

    @property
    def actuator_labels(self) -> dict[str, str]:
        return dict(self._actuator_labels)

    @property
    def beams_by_link(self) -> dict[str, Beam]:
        """Link name -> the beam entry that models it; mechanism order."""
        return dict(self._beams_by_link)

    @model_validator(mode="after")
    def _resolve(self) -> "Compliance":
        for i, b in enumerate(self.beams):
            b._label = f"compliance.beams.{i}"
        names = _names()
        try:
            if names is None:
                self._standalone()
            else:
                self._against(names)
        except Problem as p:
            raise_problem(p)
        return self

    def _standalone(self) -> None:
        for i, b in enumerate(self.beams):
            b._link_list = [] if b.links == "all" else list(b.links)

    def _against(self, names: _Names) -> None:
        if names.parallel:
            if self.joints:
                raise Problem("a parallel mechanism's elastic drives go under actuators: "
                              "(by actuator name or all); its passive joints are free",
                              "joints")
            table, key, what = names.actuators, "actuators", "actuator"
        else:
            if self.actuators:
                raise Problem("a serial arm's joint and drive stiffness goes under joints: "
                              "(by joint name or all)", "actuators")
            table, key, what = names.joints, "joints", "joint"
        given = getattr(self, key)
        keys = _per_name(given, list(table), what, key)
        values, labels = {}, {}
        for name, k in keys.items():
            try:
                values[name] = _stiffness(given[k], table[name], what, name)
            except Problem as p:
                hint = ""
                if k == "all":
                    other = "linear" if table[name] == "P" else "rotational"
                    hint = (f"; give it its own entry ({name}: "
                            f"'{'5e4 N/mm' if table[name] == 'P' else '2e8 N*mm/rad'}', a "
                            f"{other} stiffness), which wins over all")
                raise Problem(p.message + hint, key, k) from None
            labels[name] = f"compliance.{key}.{k}"
        if names.parallel:
            self._actuator_stiffness, self._actuator_labels = values, labels
        else:
            self._joint_stiffness, self._joint_labels = values, labels
        self._resolve_beams(names)

    def _resolve_beams(self, names: _Names) -> None:
        if self.beams and not names.links:
            raise Problem(_no_links(names), "beams")
        owner: dict[str, int] = {}
        every: int | None = None
        for i, b in enumerate(self.beams):
            if b.links == "all":
                if every is not None:
                    raise Problem(f"links: all is already given in compliance.beams.{every}",
                                  "beams", i, "links")
                every = i
                continue
            for k, name in enumerate(b.links):
                if name not in names.links:
                    raise Problem(unknown("link", name, names.links), "beams", i, "links", k)
                if name in owner:
                    raise Problem(f"link '{name}' is already a beam in "
                                  f"compliance.beams.{owner[name]}", "beams", i, "links", k)
                owner[name] = i
        out: dict[str, Beam] = {}
        for name in names.links:
            i = owner.get(name, every)
            if i is not None:
                out[name] = self.beams[i]
                self.beams[i]._link_list.append(name)
        self._beams_by_link = out


# -- timing of the trajectory -----------------------------------------------------------------
def _file_columns(path: Path) -> list[str] | None:
    """The column names of a CSV or Parquet trajectory file, None if unreadable (the
    trajectory reader then reports it)."""
    try:
        if path.suffix.lower() in (".parquet", ".pq"):
            import pyarrow.parquet as pq
            return list(pq.read_schema(path).names)
        with open(path, newline="", encoding="utf-8-sig") as f:
            head = f.readline(1 << 20)
        row = next(csv.reader([head]), None)
        return [c.strip() for c in row] if row else None
    except Exception:       # unreadable here: the trajectory reader says why
        return None


def trajectory_timing(traj: Any) -> bool | None:
    """Whether a validated trajectory has real timing: True (joint-linear; a given
    ``dt``; a file's time column), False (cartesian-grid; waypoints or paths without
    ``dt``: their times are only pose indices), None (a file that could not be read)."""
    kind = getattr(traj, "kind", None)
    given = getattr(traj, "model_fields_set", set())
    if kind == "joint-linear":
        return True
    if kind == "cartesian-grid":
        return False
    if kind == "file":
        if "dt" in given or getattr(traj, "time_column", None) is not None:
            return True
        cols = _file_columns(Path(traj.path))
        return None if cols is None else "t_s" in cols
    return "dt" in given


def untimed_problem(traj: Any) -> str | None:
    """Why ``inertial: true`` cannot go with this trajectory, or None."""
    if trajectory_timing(traj) is not False:
        return None
    need = ("inertial: true needs a timed trajectory (the d'Alembert loads come from the "
            "accelerations along it)")
    kind = traj.kind
    if kind == "cartesian-grid":
        return (f"{need}; a cartesian-grid's poses are a grid, not a motion: use a "
                f"cartesian-path with dt:, or a file with a t_s column")
    if kind == "file":
        return (f"{need}; the trajectory file {traj.path} has no time column t_s and "
                f"trajectory.dt is not given: add a t_s column, name one with "
                f"trajectory.time_column, or give trajectory.dt (seconds between rows)")
    return (f"{need}; this {kind} has no dt: give trajectory.dt (the seconds between "
            f"poses)")
