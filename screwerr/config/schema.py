"""The config file as typed models (pydantic v2), resolved into library units.

Every model forbids unknown keys.  After validation all numbers are floats in mm, rad and
s, tolerance values are :class:`~screwerr.sampling.distributions.Dist` objects, and entries that
act on joints carry the resolved ``joint_list``.  Validate a whole :class:`Config` (use
:func:`screwerr.config.load_config` for files): tolerance and trajectory entries are
resolved against the mechanism and the ``units:`` of the same config.

Resolved attributes that are not config keys (``joint_list``, ``values``, ``hole_dist``,
``shaft_dist``, ``fit_obj``; ``Config.source_path``, ``config_hash``, ``raw``,
``timed_trajectory_known``; those of ``loads:`` and ``compliance:``, listed in
:mod:`screwerr.config.elastic`) are read-only properties.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import math
from pathlib import Path
from typing import Annotated, Any, Literal, Optional, Union

import numpy as np
from pydantic import (BaseModel, BeforeValidator, ConfigDict, Field, PlainSerializer,
                      PlainValidator, PrivateAttr,
                      ValidationInfo, field_serializer, field_validator, model_validator)

from screwerr.products.checks import Check, parse_check
from screwerr.sampling.distributions import KINDS as DIST_KINDS
from screwerr.sampling.distributions import Dist
from screwerr.errors import ScrewerrError
from screwerr.maths.units import (ANGLE_UNITS, LENGTH_UNITS, UNIT_SPELLINGS, canonical_unit,
                                  describe)
from screwerr.config._fields import (CONTEXT, Angle, Context, Frequency, Length, NonNegInt, NonNegLength,
                      NumOrStr, PosInt, PositiveTime, Problem, Scheduler, Screw, Text, Vec3,
                      Vec3Length, _plain, band, context, fail, names_short,
                      quantity, raise_problem, text, unknown, unknown_key_message, names_spec)
from screwerr.config._fields import Model as _Model
from screwerr.config._fields import Placement
from screwerr.config.limbs import (DeltaMechanism, GenericParallelMechanism, GoughStewartMechanism,
                       RupuMechanism, Spherical2Mechanism)
from screwerr.config.platform import MAX_POSES, CartesianGrid, CartesianPath
from screwerr.config.elastic import Compliance, Loads, trajectory_timing, untimed_problem

__all__ = [
    "Units", "Placement", "Joint", "SerialMechanism", "Mechanism",
    "ToleranceValue", "DHTolerance", "TwistTolerance", "HoleDeviations",
    "ShaftDeviations", "ClearanceTolerance", "ActuationTolerance", "Tolerance",
    "JointWaypoints", "JointLinear", "FileTrajectory", "Trajectory",
    "Sampling", "Cloud", "Output", "Config",
    "MECHANISM_KINDS", "SUPPORTED_MECHANISM_KINDS", "TOLERANCE_SOURCES",
    "TRAJECTORY_KINDS", "resolve_tolerance_value", "canonical_json", "config_hash",
]

MECHANISM_KINDS = ("serial", "delta", "gough-stewart", "rupu", "spherical2", "parallel")
SUPPORTED_MECHANISM_KINDS = MECHANISM_KINDS
TOLERANCE_SOURCES = ("dh", "twist", "clearance", "actuation")
PARALLEL_SOURCES = ("structural", "ball-clearance")
PARALLEL_TOLERANCE_SOURCES = ("structural", "actuation", "clearance", "ball-clearance")
TRAJECTORY_KINDS = ("joint-waypoints", "joint-linear", "file")
CARTESIAN_TRAJECTORY_KINDS = ("cartesian-grid", "cartesian-path")
PLATFORM_TRAJECTORY_KINDS = ("cartesian-grid", "cartesian-path", "file")
CONVENTIONS = ("dh", "mdh", "poe", "local-poe")
DH_PARAMS = {"theta": "angle", "d": "length", "a": "length", "alpha": "angle", "beta": "angle"}
TWIST_PARAMS = {"wx": "angle", "wy": "angle", "wz": "angle",
                "vx": "length", "vy": "length", "vz": "length"}
_JOINT_KEYS = {
    "dh": ("theta", "d", "a", "alpha", "beta"),
    "mdh": ("theta", "d", "a", "alpha", "beta"),
    "poe": ("screw", "axis", "point"),
    "local-poe": ("frame", "axis", "point"),
}
_VALUE_KEYS = ("tol", "sigma", "value", "distribution")
_AS_IS = PlainSerializer(lambda v: v, return_type=Any)   # plain data already
_NAME_CHARS = set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-")


# -- base -----------------------------------------------------------------------------------
def _dist_kind(value: Any) -> str:
    if not isinstance(value, str) or value not in DIST_KINDS:
        raise Problem(unknown("distribution", value, DIST_KINDS))
    return value


def _optional_dist_kind(value: Any) -> str | None:
    return None if value is None else _dist_kind(value)


DistKind = Annotated[Optional[str], PlainValidator(
    _plain(_optional_dist_kind),
    json_schema_input_type=Optional[Literal["normal", "truncnormal", "uniform", "triangular",
                                            "fixed"]]), _AS_IS]


# -- units and placements -------------------------------------------------------------------
def _unit_spelling(kind: str):
    """A before-validator: any spelling of :data:`~screwerr.maths.units.UNIT_SPELLINGS`
    (the table value strings use too) -> the canonical unit name."""
    def canonical(v: Any) -> Any:
        if not isinstance(v, str):
            return v
        try:
            return canonical_unit(v, kind)
        except ScrewerrError as exc:
            fail(str(exc))
    return canonical


_LENGTH_SPELLINGS = Literal[tuple(UNIT_SPELLINGS["length"])]    # type: ignore[valid-type]
_ANGLE_SPELLINGS = Literal[tuple(UNIT_SPELLINGS["angle"])]      # type: ignore[valid-type]


class Units(_Model):
    """Default units of bare numbers: ``length`` (mm, um, m, cm, in), ``angle``
    (deg, rad, mrad, urad, arcmin, arcsec); any spelling a value string takes
    (``µm``, ``micron``, ``°``, ``degrees``) is accepted alike and stored canonical."""

    length: Annotated[Literal["mm", "um", "m", "cm", "in"], BeforeValidator(
        _unit_spelling("length"), json_schema_input_type=_LENGTH_SPELLINGS)] = "mm"
    angle: Annotated[Literal["deg", "rad", "mrad", "urad", "arcmin", "arcsec"],
                     BeforeValidator(_unit_spelling("angle"),
                                     json_schema_input_type=_ANGLE_SPELLINGS)] = "deg"


assert tuple(Units.model_fields["length"].annotation.__args__) == tuple(LENGTH_UNITS)
assert tuple(Units.model_fields["angle"].annotation.__args__) == tuple(ANGLE_UNITS)


# -- mechanism ------------------------------------------------------------------------------
class Joint(_Model):
    """One joint of a serial chain.

    ``dh``/``mdh``: ``theta`` (the joint offset), ``d``, ``a``, ``alpha``, ``beta``
    (Hayati) in mm / rad.  ``poe``: ``screw`` as written, resolved into ``axis`` (unit)
    and ``point`` (mm, the point of the axis closest to the origin; ``(0, 0, 0)`` for a
    P joint).  ``local-poe``: ``frame`` (the placement of the joint frame in the
    previous one at q = 0), ``axis`` and ``point`` in that frame.  ``axis`` and
    ``point`` are None for ``dh``/``mdh``.
    """

    name: Optional[str] = None
    type: Literal["R", "P"] = "R"
    theta: Angle = 0.0
    d: Length = 0.0
    a: Length = 0.0
    alpha: Angle = 0.0
    beta: Angle = 0.0
    screw: Optional[Screw] = None
    axis: Optional[Vec3] = None
    point: Optional[Vec3Length] = None
    frame: Optional[Placement] = None

    @field_validator("name", mode="plain")
    @classmethod
    def _name(cls, v: Any) -> str | None:
        if v is None:
            return None
        if not isinstance(v, str) or not v:
            fail(f"expected a joint name (text), got {describe(v)}")
        if v == "all" or not set(v) <= _NAME_CHARS:
            fail(f"a joint name takes letters, digits, '_' and '-' (and is not 'all'), "
                 f"got {describe(v)}")
        return v


class SerialMechanism(_Model):
    """An open chain: ``convention`` dh | mdh | poe | local-poe, ``joints`` base to tool,
    optional ``base`` and ``tool`` placements, and ``home`` (the tool pose M at q = 0),
    required for ``poe`` and not used otherwise."""

    kind: Literal["serial"]
    convention: Literal["dh", "mdh", "poe", "local-poe"]
    joints: list[Joint]
    base: Optional[Placement] = None
    tool: Optional[Placement] = None
    home: Optional[Placement] = None

    @property
    def joint_names(self) -> list[str]:
        return [j.name for j in self.joints]

    @property
    def joint_types(self) -> dict[str, str]:
        return {j.name: j.type for j in self.joints}

    @model_validator(mode="before")
    @classmethod
    def _joint_keys(cls, data: Any) -> Any:
        """Keys of each joint must belong to the convention."""
        if not isinstance(data, dict):
            return data
        conv = data.get("convention")
        joints = data.get("joints")
        if not isinstance(conv, str) or conv not in _JOINT_KEYS or not isinstance(joints, list):
            return data
        own = _JOINT_KEYS[conv]
        allowed = ("name", "type") + own
        every = {k for keys in _JOINT_KEYS.values() for k in keys}
        for i, j in enumerate(joints):
            if not isinstance(j, dict):
                continue
            for key in j:
                if key in allowed:
                    continue
                if key in every:
                    fail(f"key '{key}' is not used with convention '{conv}'; expected "
                         f"{', '.join(own)} (and name, type)", "joints", i, key)
                fail(unknown_key_message(key, allowed), "joints", i, str(key))
        return data

    @model_validator(mode="after")
    def _resolve(self) -> "SerialMechanism":
        if not self.joints:
            fail("a serial mechanism needs at least one joint", "joints")
        seen: dict[str, int] = {}
        for i, j in enumerate(self.joints):
            if j.name is None:
                j.name = f"j{i + 1}"
            if j.name in seen:
                fail(f"joint name '{j.name}' is used twice (joints {seen[j.name]} and {i}); "
                     f"names must be unique", "joints", i, "name")
            seen[j.name] = i
        conv = self.convention
        for i, j in enumerate(self.joints):
            try:
                if conv == "poe":
                    _resolve_poe_joint(j)
                elif conv == "local-poe":
                    _resolve_local_poe_joint(j)
            except Problem as p:
                raise_problem(p, "joints", i)
        if conv == "poe" and self.home is None:
            fail("convention 'poe' needs home: the tool pose at q = 0, e.g. "
                 "home: {xyz: [640, 149, 920], rpy: [0, 0, 0]}", "home")
        if conv != "poe" and self.home is not None:
            fail(f"home: is used with convention 'poe' only (the tool pose M at q = 0); "
                 f"with '{conv}' the chain itself gives it (use tool: for a tool offset)",
                 "home")
        return self


def _unit(v: tuple[float, float, float], what: str, where: str) -> tuple[float, float, float]:
    n = math.sqrt(sum(x * x for x in v))
    if not n > 0:
        raise Problem(f"the {what} must not be zero", where)
    return tuple(x / n for x in v)  # type: ignore[return-value]


def _resolve_poe_joint(j: Joint) -> None:
    given = j.model_fields_set
    if j.type == "P":
        if "point" in given and j.point is not None:
            raise Problem(f"point: is not used for prismatic joint '{j.name}' (a translation "
                          f"direction has no position); give axis: only", "point")
        if j.screw is not None and j.axis is not None:
            raise Problem(f"give screw: or axis: for joint '{j.name}', not both", "axis")
        if j.screw is not None:
            s, s0 = j.screw[:3], j.screw[3:]
            if any(x != 0.0 for x in s):
                raise Problem(f"the screw of prismatic joint '{j.name}' must have a zero "
                              f"direction part (0, 0, 0, vx, vy, vz), got {list(j.screw)}",
                              "screw")
            j.axis = _unit(s0, "translation direction", "screw")
        elif j.axis is not None:
            j.axis = _unit(j.axis, "axis", "axis")
        else:
            raise Problem(f"prismatic joint '{j.name}' needs axis: [x, y, z] (its translation "
                          f"direction)")
        j.point = (0.0, 0.0, 0.0)
        return
    if j.screw is not None:
        if j.axis is not None or j.point is not None:
            raise Problem(f"give screw: or axis: and point: for joint '{j.name}', not both",
                          "axis" if j.axis is not None else "point")
        s, s0 = j.screw[:3], j.screw[3:]
        n2 = sum(x * x for x in s)
        if not n2 > 0:
            raise Problem(f"the direction of the screw of joint '{j.name}' must not be zero",
                          "screw")
        pitch = sum(a * b for a, b in zip(s, s0)) / n2
        scale = max(1.0, math.sqrt(sum(x * x for x in s0) / n2))
        if abs(pitch) > 1e-9 * scale:
            raise Problem(f"the screw of revolute joint '{j.name}' has pitch {pitch:g} mm/rad "
                          f"(direction · moment ≠ 0); a revolute joint needs pitch 0, "
                          f"moment = point × direction", "screw")
        j.axis = _unit(s, "screw direction", "screw")
        # point on the axis closest to the origin: s x s0 / |s|^2
        j.point = (
            (s[1] * s0[2] - s[2] * s0[1]) / n2,
            (s[2] * s0[0] - s[0] * s0[2]) / n2,
            (s[0] * s0[1] - s[1] * s0[0]) / n2,
        )
        return
    if j.axis is None or j.point is None:
        raise Problem(f"revolute joint '{j.name}' needs screw: [sx, sy, sz, s0x, s0y, s0z] "
                      f"or axis: [x, y, z] and point: [x, y, z]",
                      *(("axis",) if j.axis is None and j.point is not None else ()))
    j.axis = _unit(j.axis, "axis", "axis")


def _resolve_local_poe_joint(j: Joint) -> None:
    if j.frame is None:
        j.frame = Placement()
    j.axis = _unit(j.axis if j.axis is not None else (0.0, 0.0, 1.0), "axis", "axis")
    if j.type == "P" and j.point is not None:
        raise Problem(f"point: is not used for prismatic joint '{j.name}' (a translation "
                      f"direction has no position); give axis: only", "point")
    if j.point is None:
        j.point = (0.0, 0.0, 0.0)


Mechanism = Annotated[Union[SerialMechanism, DeltaMechanism, GoughStewartMechanism,
                            RupuMechanism, Spherical2Mechanism, GenericParallelMechanism],
                      Field(discriminator="kind")]


def is_parallel(mech: Any) -> bool:
    return bool(getattr(mech, "is_parallel", False))


# -- tolerance values -----------------------------------------------------------------------
class ToleranceValue(_Model):
    """The mapping form of a tolerance value (documents the input; see
    :func:`resolve_tolerance_value`)."""

    tol: Optional[NumOrStr] = Field(None, description="band: ±x, '+a/-b'")
    sigma: Optional[NumOrStr] = Field(None, description="standard deviation of a normal")
    value: Optional[NumOrStr] = Field(None, description="a fixed error")
    distribution: Optional[Literal["normal", "truncnormal", "uniform", "triangular",
                                   "fixed"]] = None


ToleranceInput = Union[float, str, ToleranceValue]


def _looks_like_band(v: Any) -> bool:
    if not isinstance(v, str):
        return False
    t = v.strip().replace("\u2212", "-")
    return t.startswith(("±", "+-", "+/-")) or "/" in t


_BAND_ONLY = {"uniform": ("√3", "1.732"), "triangular": ("√6", "2.449")}


def resolve_tolerance_value(raw: Any, quantity_kind: str, entry_kind: str | None) -> Dist:
    """One tolerance value -> :class:`Dist` (library units); raises :class:`Problem`.

    ``raw``: a number or string (a band, ``±x`` for a bare magnitude), or a mapping
    ``{tol, sigma, value, distribution}``.  The kind is the value's own
    ``distribution``, else ``entry_kind``, else normal.  A band with normal or
    truncnormal is ±3 sigma; ``{sigma: s}`` alone is a normal (truncnormal: cut at ±3 s);
    uniform and triangular are set by their band alone, so ``sigma:`` with them is
    refused, with or without ``tol:``; ``{value: v}`` (or any value with kind fixed) is
    fixed.
    """
    if isinstance(raw, dict):
        for key in raw:
            if key not in _VALUE_KEYS:
                raise Problem(unknown_key_message(key, _VALUE_KEYS), str(key))
        own = raw.get("distribution")
        if "distribution" in raw:
            try:
                own = _dist_kind(own)
            except Problem as p:
                raise p.within("distribution") from None
        has = {k: raw.get(k) is not None for k in ("tol", "sigma", "value")}
        if has["value"] and (has["tol"] or has["sigma"]):
            raise Problem("give value: (a fixed error) or tol:/sigma: (a random one), not both",
                          "value")
        if has["value"]:
            if own is not None and own != "fixed":
                raise Problem(f"value: is a fixed error; distribution '{own}' takes tol: or "
                              f"sigma:", "value")
            try:
                return Dist.fixed(quantity(raw["value"], quantity_kind))
            except Problem as p:
                raise p.within("value") from None
        kind = own or entry_kind or "normal"
        if kind == "fixed":
            raise Problem("distribution 'fixed' takes value:, e.g. "
                          "{distribution: fixed, value: 0.2}",
                          *(("distribution",) if own else ()))
        if not (has["tol"] or has["sigma"]):
            raise Problem(f"expected tol:, sigma: or value: in a tolerance mapping, got "
                          f"{describe(raw)}")
        sigma = None
        if has["sigma"]:
            try:
                sigma = quantity(raw["sigma"], quantity_kind)
            except Problem as p:
                raise p.within("sigma") from None
            if sigma < 0:
                raise Problem(f"sigma must not be negative, got {describe(raw['sigma'])}",
                              "sigma")
            if kind in _BAND_ONLY:
                # with or without tol: alike (a sigma means nothing for these bands)
                raise Problem(f"sigma: applies to normal and truncnormal; a {kind} "
                              f"distribution is set by its band alone: give tol: (the "
                              f"half-width; ±{_BAND_ONLY[kind][0]} sigma ≈ "
                              f"{_BAND_ONLY[kind][1]} × sigma has that standard deviation)",
                              "sigma")
        if has["tol"]:
            try:
                low, high = band(raw["tol"], quantity_kind)
            except Problem as p:
                raise p.within("tol") from None
            if sigma is not None:
                return Dist.from_band(low, high, kind, sigma=sigma)
            return Dist.from_band(low, high, kind)
        assert sigma is not None
        if kind == "normal":
            return Dist.normal(0.0, sigma)
        return Dist.from_band(-3.0 * sigma, 3.0 * sigma, kind, sigma=sigma)
    if isinstance(raw, bool) or not isinstance(raw, (int, float, str)):
        raise Problem(f"expected a tolerance like '±0.05 mm', a number, or a mapping "
                      f"{{tol: x}}, {{sigma: s}}, {{value: v}}, got {describe(raw)}")
    kind = entry_kind or "normal"
    if kind == "fixed":
        if _looks_like_band(raw):
            raise Problem(f"distribution 'fixed' takes one value, not a band, got "
                          f"{describe(raw)}")
        return Dist.fixed(quantity(raw, quantity_kind))
    low, high = band(raw, quantity_kind)
    return Dist.from_band(low, high, kind)


def _raw_tolerance(v: Any) -> Any:
    """Structure check of a tolerance value kept as written (resolved per joint later)."""
    if isinstance(v, bool) or not isinstance(v, (int, float, str, dict)):
        raise Problem(f"expected a tolerance like '±0.05 mm', a number, or a mapping "
                      f"{{tol: x}}, {{sigma: s}}, {{value: v}}, got {describe(v)}")
    if isinstance(v, dict):
        for key in v:
            if key not in _VALUE_KEYS:
                raise Problem(unknown_key_message(key, _VALUE_KEYS), str(key))
    return v


def _joints_spec(v: Any) -> Any:
    return names_spec(v, "joint", "[j1, j2]")


JointsSpec = Annotated[Union[Literal["all"], list[str]], PlainValidator(
    _plain(_joints_spec), json_schema_input_type=Union[Literal["all"], list[str]]), _AS_IS]


class _JointEntry(_Model):
    """Fields common to the tolerance entries (each acts on some joints)."""

    name: Optional[Text] = None
    joints: JointsSpec = "all"
    chains: Optional[JointsSpec] = None       # parallel mechanisms: selectors by kind
    rods: Optional[JointsSpec] = None
    legs: Optional[JointsSpec] = None
    actuators: Optional[JointsSpec] = None
    balls: Optional[JointsSpec] = None
    distribution: DistKind = None
    vary: Literal["unit", "motion"] = "unit"

    _joint_list: list[str] = PrivateAttr(default_factory=list)
    _resolved: bool = PrivateAttr(default=False)
    _selector: str = PrivateAttr(default="joints")

    _SELECTORS = ("joints", "chains", "rods", "legs", "actuators", "balls")

    @property
    def joint_list(self) -> list[str]:
        """The joints this entry acts on, in mechanism order for ``all``."""
        return list(self._joint_list)

    def _applies_to(self, joint: Joint) -> bool:
        return True

    @model_validator(mode="after")
    def _resolve_against_mechanism(self) -> Any:
        mech = context().mechanism
        if mech is None:
            return self
        if is_parallel(mech):
            try:
                self._resolve_parallel(mech.model())
            except Problem as p:
                raise_problem(p)
            self._resolved = True
            return self
        for sel in self._SELECTORS[1:]:
            if getattr(self, sel) is not None:
                fail(f"{sel}: selects parts of parallel mechanisms; a serial mechanism's "
                     f"entries take joints:", sel)
        names = mech.joint_names
        if self.joints == "all":
            self._joint_list = [j.name for j in mech.joints if self._applies_to(j)]
        else:
            for k, name in enumerate(self.joints):
                if name not in names:
                    fail(unknown("joint", name, names), "joints", k)
            self._joint_list = list(self.joints)
        try:
            self._check_mechanism(mech)
        except Problem as p:
            raise_problem(p)
        self._resolved = True
        return self

    def _check_mechanism(self, mech: SerialMechanism) -> None:
        """Per-source checks and resolution against the mechanism (raise Problem)."""

    # -- parallel mechanisms ---------------------------------------------------------
    def _given_selectors(self) -> list[str]:
        return [s for s in self._SELECTORS if s in self.model_fields_set
                and getattr(self, s) is not None]

    def _select(self, catalogue: dict[str, list[str]], default: str | None) -> None:
        """Resolve the one selector given (or ``default``) against ``catalogue``
        (selector -> names); sets ``_selector`` and ``_joint_list``."""
        given = self._given_selectors()
        allowed = [s for s in catalogue if catalogue[s]]
        if len(given) > 1:
            raise Problem(f"give one of {', '.join(s + ':' for s in allowed)}, got "
                          f"{' and '.join(given)}", given[1])
        if not given:
            if default is None:
                raise Problem(f"say what this entry acts on: one of "
                              f"{', '.join(s + ':' for s in allowed)}")
            given = [default]
        sel = given[0]
        if sel not in allowed:
            raise Problem(f"{sel}: is not a selector for {self.source} on this mechanism; "
                          f"expected {', '.join(s + ':' for s in allowed)}", sel)
        names = catalogue[sel]
        val = getattr(self, sel)
        if val is None or val == "all" or (sel == "joints" and
                                           "joints" not in self.model_fields_set):
            self._joint_list = list(names)
        else:
            for k, name in enumerate(val):
                if name not in names:
                    raise Problem(unknown(sel.rstrip("s"), name, names), sel, k)
            self._joint_list = list(val)
        self._selector = sel

    def _resolve_parallel(self, pm) -> None:
        raise Problem(f"source '{self.source}' applies to serial mechanisms; a parallel "
                      f"mechanism takes {', '.join(PARALLEL_TOLERANCE_SOURCES)}", "source")

    @property
    def selector(self) -> str:
        """The selector the names in ``joint_list`` belong to."""
        return self._selector


def _params(kinds: dict[str, str], what: str):
    def validate(v: Any, info: ValidationInfo) -> dict[str, Dist]:
        if not isinstance(v, dict) or not v:
            fail(f"expected a mapping of {what} parameters to tolerances (keys "
                 f"{', '.join(kinds)}), got {describe(v)}")
        entry_kind = info.data.get("distribution")
        out = {}
        for key, raw in v.items():
            if key not in kinds:
                fail(unknown_key_message(key, kinds), str(key))
            try:
                out[key] = resolve_tolerance_value(raw, kinds[key], entry_kind)
            except Problem as p:
                raise_problem(p, key)
        return out
    return validate


def _params_schema(name: str, kinds: dict[str, str]) -> type[BaseModel]:
    fields = {k: (Optional[ToleranceInput], None) for k in kinds}
    from pydantic import create_model
    return create_model(name, __config__=ConfigDict(extra="forbid"), **fields)


_DHParamsInput = _params_schema("DHParams", DH_PARAMS)
_TwistParamsInput = _params_schema("TwistParams", TWIST_PARAMS)


class _ParamsEntry(_JointEntry):
    @field_serializer("params", check_fields=False)
    def _dump_params(self, v: dict[str, Dist]) -> dict[str, dict]:
        return {k: dataclasses.asdict(d) for k, d in v.items()}


class DHTolerance(_ParamsEntry):
    """D–H parameter errors (conventions dh and mdh): ``params`` maps theta, d, a,
    alpha, beta to their distribution (mm / rad)."""

    source: Literal["dh"]
    params: Annotated[dict[str, Dist], PlainValidator(
        _params(DH_PARAMS, "D–H"), json_schema_input_type=_DHParamsInput)]

    def _check_mechanism(self, mech: SerialMechanism) -> None:
        if mech.convention not in ("dh", "mdh"):
            raise Problem(f"source 'dh' applies to conventions dh and mdh; this mechanism "
                          f"uses '{mech.convention}' (use source: twist)", "source")


class TwistTolerance(_ParamsEntry):
    """Structural twist errors: ``params`` maps wx, wy, wz (rad), vx, vy, vz (mm) of the
    joint's local error twist to their distribution."""

    source: Literal["twist"]
    params: Annotated[dict[str, Dist], PlainValidator(
        _params(TWIST_PARAMS, "twist"), json_schema_input_type=_TwistParamsInput)]


class HoleDeviations(_Model):
    """Hole limit deviations from nominal (mm); ``ES ≥ EI``."""

    ES: Length
    EI: Length

    @model_validator(mode="after")
    def _order(self) -> "HoleDeviations":
        if self.ES < self.EI:
            fail(f"the upper deviation ES ({self.ES * 1000:g} um) is below the lower EI "
                 f"({self.EI * 1000:g} um)", "ES")
        return self


class ShaftDeviations(_Model):
    """Shaft (pin) limit deviations from nominal (mm); ``es ≥ ei``."""

    es: Length
    ei: Length

    @model_validator(mode="after")
    def _order(self) -> "ShaftDeviations":
        if self.es < self.ei:
            fail(f"the upper deviation es ({self.es * 1000:g} um) is below the lower ei "
                 f"({self.ei * 1000:g} um)", "es")
        return self


class ClearanceTolerance(_JointEntry):
    """Revolute joint clearance from hole and pin sizes.

    Exactly one of ``fit`` (ISO 286, ``"40 H7/g6"``), ``hole`` + ``shaft`` (limit
    deviations) or ``value`` (a fixed diametral clearance).  Resolved: ``hole_dist`` and
    ``shaft_dist``, the hole and pin diameter deviations from nominal (mm; truncnormal
    over the band, ±3 sigma, unless ``distribution`` says otherwise; for ``value`` the
    hole is fixed at the clearance and the pin at 0), and ``fit_obj`` (the ISO 286 fit or
    None).  ``joints: all`` means all revolute joints.
    """

    source: Literal["clearance"]
    fit: Optional[Text] = None
    hole: Optional[HoleDeviations] = None
    shaft: Optional[ShaftDeviations] = None
    value: Optional[NonNegLength] = None

    _hole_dist: Optional[Dist] = PrivateAttr(default=None)
    _shaft_dist: Optional[Dist] = PrivateAttr(default=None)
    _fit_obj: Any = PrivateAttr(default=None)

    @property
    def hole_dist(self) -> Dist:
        return self._hole_dist

    @property
    def shaft_dist(self) -> Dist:
        return self._shaft_dist

    @property
    def fit_obj(self) -> Any:
        return self._fit_obj

    @property
    def clearance_range_mm(self) -> tuple[float, float]:
        """The smallest and largest diametral clearance of the bands, ``hole - pin`` (mm;
        negative: interference)."""
        if self._fit_obj is not None:
            return (self._fit_obj.clearance_min_um / 1000.0,
                    self._fit_obj.clearance_max_um / 1000.0)
        h, p = self._hole_dist, self._shaft_dist
        return (h.low - p.high, h.high - p.low)

    @property
    def fit_kind(self) -> str:
        """``"clearance"``, ``"transition"`` or ``"interference"`` by the signs of
        :attr:`clearance_range_mm` (as ISO 286 names fits; a fixed ``value:`` is a
        clearance).  Samples with a negative clearance have no play (the pin is pressed
        in): an interference fit adds no error."""
        from screwerr.maths.iso286 import fit_kind

        return fit_kind(*self.clearance_range_mm)

    @property
    def fit_note(self) -> str | None:
        """One sentence for ``validate``/``run`` on a transition or interference fit
        (None for a clearance fit)."""
        kind = self.fit_kind
        if kind == "clearance":
            return None
        lo, hi = (x * 1000.0 for x in self.clearance_range_mm)
        what = f"fit {self.fit}" if self.fit is not None else "hole/shaft"
        band = f"clearance {lo:+.4g} to {hi:+.4g} um"
        if kind == "interference":
            return (f"{what} is an interference fit ({band}): the pin is pressed in, so "
                    f"these joints have no play and this entry adds no error")
        return (f"{what} is a transition fit ({band}): samples with a negative clearance "
                f"(the pin pressed in) have no play")

    def _applies_to(self, joint: Joint) -> bool:
        return joint.type == "R"

    @model_validator(mode="after")
    def _sizes(self) -> "ClearanceTolerance":
        forms = [f for f, given in (("fit", self.fit is not None),
                                    ("hole", self.hole is not None or self.shaft is not None),
                                    ("value", self.value is not None)) if given]
        if not forms:
            fail("clearance needs one of fit: (e.g. '40 H7/g6'), hole: and shaft: "
                 "(limit deviations), or value: (a fixed diametral clearance)")
        if len(forms) > 1:
            fail(f"give only one of fit:, hole:/shaft: or value:, got {' and '.join(forms)}",
                 forms[1])
        kind = self.distribution or "truncnormal"
        if forms[0] == "value":
            if self.distribution not in (None, "fixed"):
                fail(f"value: is a fixed clearance; distribution '{self.distribution}' "
                     f"applies to fit: or hole:/shaft: sizes", "distribution")
            self._hole_dist = Dist.fixed(self.value)
            self._shaft_dist = Dist.fixed(0.0)
            return self
        if kind == "fixed":
            fail("distribution 'fixed' does not apply to sampled hole and pin sizes; "
                 "use value: for a fixed clearance", "distribution")
        if forms[0] == "fit":
            try:
                from screwerr.maths.iso286 import parse_fit
            except ImportError:
                fail("ISO 286 fits are not available (screwerr.maths.iso286 is missing); give "
                     "hole: and shaft: deviations instead", "fit")
            from screwerr.errors import FitError
            try:
                fit = parse_fit(self.fit)
            except FitError as exc:
                fail(str(exc), "fit")
            self._fit_obj = fit
            EI, ES = fit.hole_EI_um / 1000.0, fit.hole_ES_um / 1000.0
            ei, es = fit.shaft_ei_um / 1000.0, fit.shaft_es_um / 1000.0
        else:
            if self.hole is None or self.shaft is None:
                missing = "shaft" if self.shaft is None else "hole"
                fail(f"hole: and shaft: go together; {missing}: is missing "
                     f"(e.g. hole: {{ES: '+25 um', EI: 0}}, shaft: {{es: '-9 um', "
                     f"ei: '-25 um'}})", missing)
            EI, ES, ei, es = self.hole.EI, self.hole.ES, self.shaft.ei, self.shaft.es
        self._hole_dist = Dist.from_band(EI, ES, kind)
        self._shaft_dist = Dist.from_band(ei, es, kind)
        return self

    def _resolve_parallel(self, pm) -> None:
        if pm.spherical:
            raise Problem("pin clearance translates a joint, and the rotation-only closure "
                          "of a spherical mechanism is blind to translations; model axis "
                          "tilts with source: structural (wx, wy) instead", "source")
        self._select({"joints": list(pm.revolute)}, "joints")
        if not self._joint_list:
            raise Problem("clearance applies to revolute joints; this mechanism has none",
                          "joints")

    def _check_mechanism(self, mech: SerialMechanism) -> None:
        types = mech.joint_types
        if self.joints != "all":
            for k, name in enumerate(self.joints):
                if types[name] != "R":
                    raise Problem(f"clearance applies to revolute joints; joint '{name}' "
                                  f"is prismatic", "joints", k)
        elif not self._joint_list:
            raise Problem("clearance applies to revolute joints; this mechanism has none",
                          "joints")


class ActuationTolerance(_JointEntry):
    """Actuation errors: an offset of each joint variable, ``value`` a tolerance
    (angle for R joints, length for P).  Resolved: ``values``, a :class:`Dist` per joint
    name (rad or mm)."""

    source: Literal["actuation"]
    value: Annotated[Any, PlainValidator(_plain(_raw_tolerance),
                                         json_schema_input_type=ToleranceInput), _AS_IS]

    _values: dict[str, Dist] = PrivateAttr(default_factory=dict)

    @property
    def values(self) -> dict[str, Dist]:
        return dict(self._values)

    def _resolve_parallel(self, pm) -> None:
        groups = _limb_groups(pm)
        sel = "legs" if pm.kind == "gough-stewart" else "chains"
        self._select({"actuators": list(pm.actuators), sel: list(groups)}, "actuators")
        if self._selector != "actuators":
            names = [a for g in self._joint_list for a in groups[g]]
            self._joint_list = [a for a in pm.actuators if a in names]
        types = dict(zip(pm.actuators, pm.actuator_types))
        self._resolve_values(types, "actuator")

    def _check_mechanism(self, mech: SerialMechanism) -> None:
        self._resolve_values(mech.joint_types, "joint")

    def _resolve_values(self, types: dict[str, str], what: str) -> None:
        """``value`` per selected name: an angle for R (types[name]), a length for P."""
        out = {}
        for name in self._joint_list:
            kind = "angle" if types[name] == "R" else "length"
            try:
                out[name] = resolve_tolerance_value(self.value, kind, self.distribution)
            except Problem as p:
                jt = "revolute" if kind == "angle" else "prismatic"
                raise Problem(f"for {jt} {what} '{name}': {p.message}", "value",
                              *p.sub) from None
        self._values = out


def _limb_groups(pm) -> dict[str, list[str]]:
    """Chain (or leg) names of a parallel mechanism -> its actuators, in order: the
    limb names up to the first dot (a Delta's c1.rod1 and c1.rod2 are chain c1)."""
    out: dict[str, list[str]] = {}
    for limb in pm.limbs:
        g = limb.name.split(".")[0]
        acts = out.setdefault(g, [])
        for a in limb.actuated.values():
            if a not in acts:
                acts.append(a)
    return out


class StructuralTolerance(_JointEntry):
    """Structural (geometric) errors of a parallel mechanism: ``params`` maps parameter
    names to tolerances; the selector (``chains``, ``rods``, ``legs`` or ``joints``) and
    the parameter names depend on the mechanism kind (docs/config.md).  Resolved:
    ``values``, ``{(target, param): Dist}`` in target, then parameter order."""

    source: Literal["structural"]
    params: Annotated[Any, PlainValidator(_plain(lambda v: _raw_params(v)),
                                          json_schema_input_type=dict[str, ToleranceInput]),
                      _AS_IS]

    _values: dict = PrivateAttr(default_factory=dict)

    @property
    def values(self) -> dict:
        return dict(self._values)

    def _resolve_parallel(self, pm) -> None:
        cat = pm.structural
        self._select({k: list(v) for k, v in cat.items()}, None)
        table = cat[self._selector]
        known: list[str] = []
        for t in self._joint_list:
            for pname in table[t]:
                if pname not in known:
                    known.append(pname)
        for key in self.params:
            if key not in known:
                raise Problem(unknown_key_message(key, known), "params", str(key))
        out = {}
        for t in self._joint_list:
            for key, raw in self.params.items():
                sp = table[t].get(key)
                if sp is None:
                    continue
                try:
                    out[(t, key)] = resolve_tolerance_value(raw, sp.kind, self.distribution)
                except Problem as p:
                    raise p.within("params", key) from None
        if not out:
            raise Problem("none of these parameters applies to the selected parts",
                          "params")
        self._values = out

    def _check_mechanism(self, mech) -> None:
        raise Problem("source 'structural' applies to parallel mechanisms; a serial "
                      "mechanism takes dh or twist", "source")


def _raw_params(v: Any) -> dict:
    if not isinstance(v, dict) or not v:
        raise Problem(f"expected a mapping of parameters to tolerances, like "
                      f"{{La: '±0.1 mm'}}, got {describe(v)}")
    for key, raw in v.items():
        try:
            _raw_tolerance(raw)
        except Problem as p:
            raise p.within(str(key)) from None
    return dict(v)


class BallClearanceTolerance(_JointEntry):
    """Spherical (ball) joint clearance: the ball centre sits off the socket centre by
    ``value`` (mm, radial) in a direction uniform on the sphere; ``contact: true`` (the
    default) puts it exactly at that distance, ``false`` anywhere inside the ball of that
    radius (uniform in volume).  Selector ``balls`` (default all)."""

    source: Literal["ball-clearance"]
    value: NonNegLength
    contact: bool = True

    def _resolve_parallel(self, pm) -> None:
        self._select({"balls": list(pm.balls)}, "balls")
        if not self._joint_list:
            raise Problem("this mechanism has no ball joints", "balls")

    def _check_mechanism(self, mech) -> None:
        raise Problem("source 'ball-clearance' applies to parallel mechanisms (ball "
                      "joints)", "source")


Tolerance = Annotated[Union[DHTolerance, TwistTolerance, ClearanceTolerance,
                            ActuationTolerance, StructuralTolerance,
                            BallClearanceTolerance], Field(discriminator="source")]


# -- trajectories ---------------------------------------------------------------------------
def _mech_joints() -> list[Joint] | None:
    mech = context().mechanism
    return None if mech is None or is_parallel(mech) else list(mech.joints)


def _joint_values(row: Any, *, rate: bool = False) -> list[float]:
    """One value per joint (angle for R, length for P); raises Problem."""
    joints = _mech_joints()
    if joints is None and CONTEXT.get() is not None:
        # inside a Config whose mechanism failed: its problem is reported, not these
        return list(row) if isinstance(row, (list, tuple)) else []
    if not isinstance(row, (list, tuple)):
        n = f"{len(joints)} " if joints is not None else ""
        raise Problem(f"expected a list of {n}joint values, got {describe(row)}")
    if joints is not None and len(row) != len(joints):
        names = [j.name for j in joints]
        raise Problem(f"expected {len(joints)} joint value{'s' if len(joints) != 1 else ''} "
                      f"({names_short(names)}), got {len(row)}")
    out = []
    for i, v in enumerate(row):
        kind = "angle" if joints is None or joints[i].type == "R" else "length"
        try:
            out.append(quantity(v, kind, rate=rate))
        except Problem as p:
            raise p.within(i) from None
    return out


def _waypoints(v: Any) -> list[list[float]]:
    if not isinstance(v, list) or not v:
        raise Problem(f"expected a non-empty list of waypoints, each a list of joint values, got "
                      f"{describe(v)}")
    out = []
    for k, row in enumerate(v):
        try:
            out.append(_joint_values(row))
        except Problem as p:
            raise p.within(k) from None
    return out


class JointWaypoints(_Model):
    """Joint-space waypoints (mm / rad per joint).  With ``steps``, each segment is
    interpolated in ``steps`` poses: ``(len(points) - 1) * steps + 1`` poses in all; without,
    the poses are the waypoints.  ``dt``: seconds between poses.  ``profile``: ``linear``
    (constant joint rates along a segment, the default) or ``rest-to-rest`` (each segment
    from rest to rest, ``s = 10 t^3 - 15 t^4 + 6 t^5``: no velocity or acceleration jumps
    at the waypoints, for inertial loads)."""

    kind: Literal["joint-waypoints"]
    points: Annotated[list[list[float]], PlainValidator(
        _plain(_waypoints), json_schema_input_type=list[list[NumOrStr]]), _AS_IS]
    steps: Optional[PosInt] = None
    dt: PositiveTime = 1.0
    profile: Literal["linear", "rest-to-rest"] = "linear"

    @property
    def n_poses(self) -> int:
        n = len(self.points)
        return n if self.steps is None else (n - 1) * self.steps + 1

    @model_validator(mode="after")
    def _not_too_many(self) -> "JointWaypoints":
        if self.n_poses > MAX_POSES:
            fail(f"{len(self.points)} waypoints with {self.steps:,} steps per segment make "
                 f"{self.n_poses:,} poses; at most {MAX_POSES:,} allowed", "steps")
        return self


class JointLinear(_Model):
    """Constant joint velocities from ``start`` (mm / rad) at ``velocity`` (per s) for
    ``duration`` seconds, sampled at ``rate`` Hz."""

    kind: Literal["joint-linear"]
    start: Annotated[list[float], PlainValidator(
        _plain(_joint_values), json_schema_input_type=list[NumOrStr]), _AS_IS]
    velocity: Annotated[list[float], PlainValidator(
        _plain(lambda v: _joint_values(v, rate=True)),
        json_schema_input_type=list[NumOrStr]), _AS_IS]
    duration: PositiveTime
    rate: Frequency

    @model_validator(mode="after")
    def _not_too_many(self) -> "JointLinear":
        n = math.floor(self.duration * self.rate + 1e-9) + 1
        if n > MAX_POSES:
            fail(f"{self.duration:g} s at {self.rate:g} Hz make {n:,} poses; at most "
                 f"{MAX_POSES:,} allowed", "rate")
        return self


class FileTrajectory(_Model):
    """Joint values from a file (read by the trajectory module, not here).  ``path``
    is resolved against the config file's directory; ``columns`` name the joint value
    columns in joint order (default: the joint names); ``time_column`` the time column
    (None: ``t_s`` if the file has one); ``dt`` the seconds between rows when the file
    has no time column."""

    kind: Literal["file"]
    path: Annotated[Path, PlainValidator(_plain(lambda v: _trajectory_file(v)),
                                         json_schema_input_type=str), _AS_IS]
    columns: Optional[list[str]] = None
    time_column: Optional[Text] = None
    dt: PositiveTime = 1.0

    @field_validator("columns", mode="plain")
    @classmethod
    def _columns(cls, v: Any) -> list[str] | None:
        if v is None:
            return None
        if not isinstance(v, list) or not all(isinstance(c, str) and c for c in v):
            fail(f"expected a list of column names, got {describe(v)}")
        joints = _mech_joints()
        if joints is not None and len(v) != len(joints):
            fail(f"expected {len(joints)} column names, one per joint "
                 f"({names_short([j.name for j in joints])}), got {len(v)}")
        return list(v)


def _trajectory_file(v: Any) -> Path:
    text(v, "a file path")
    if not v:
        raise Problem("expected a file path, got ''")
    p = Path(v).expanduser()
    if not p.is_absolute():
        base = context().base_dir
        p = (base if base is not None else Path.cwd()) / p
    p = Path(_normpath(p))
    if not p.exists():
        raise Problem(f"file not found: {p}")
    if not p.is_file():
        raise Problem(f"not a file: {p}")
    return p


def _normpath(p: Path) -> str:
    import os
    return os.path.normpath(str(p.absolute()))


Trajectory = Annotated[Union[JointWaypoints, JointLinear, FileTrajectory, CartesianGrid,
                             CartesianPath], Field(discriminator="kind")]


# -- sweeps -----------------------------------------------------------------------------------
MAX_SWEEP_POINTS = 10_000      # points of one sweep (each a full run)


class SweepRange(_Model):
    """``{start, stop, num}`` (linspace, both ends) or ``{start, stop, step}`` (stop
    included when it falls on the grid); plain numbers, in the swept key's own terms."""

    start: float
    stop: float
    num: Optional[PosInt] = None
    step: Optional[float] = None

    @model_validator(mode="after")
    def _one(self) -> "SweepRange":
        if (self.num is None) == (self.step is None):
            fail("give exactly one of num or step")
        if self.step is not None and not self.step > 0:
            fail(f"step must be positive, got {self.step:g}", "step")
        for key in ("start", "stop", "step"):
            v = getattr(self, key)
            if v is not None and not math.isfinite(v):
                fail(f"expected a finite number, got {v}", key)
        if self.count() > MAX_SWEEP_POINTS:
            fail(f"this range has {self.count():,} values; a sweep takes at most "
                 f"{MAX_SWEEP_POINTS:,} points", "num" if self.num is not None else "step")
        return self

    def count(self) -> int:
        """How many values :meth:`values` gives (without making them)."""
        if self.num is not None:
            return self.num
        return max(int(math.floor((self.stop - self.start) / self.step + 1e-9)) + 1, 0)

    def values(self) -> list[float]:
        if self.num is not None:
            return [float(v) for v in np.linspace(self.start, self.stop, self.num)]
        n = int(math.floor((self.stop - self.start) / self.step + 1e-9)) + 1
        return [self.start + k * self.step for k in range(max(n, 0))]


class Sweep(_Model):
    """``sweep:`` — a grid of config overrides for ``screwerr sweep``.

    ``keys`` maps dotted config keys (as ``--set`` takes them) to a list of values or a
    range; ``mode`` ``product`` (every combination) or ``zip`` (lists of one length,
    taken together)."""

    mode: Literal["product", "zip"] = "product"
    keys: dict[str, Union[list[Any], SweepRange]]

    @model_validator(mode="after")
    def _shape(self) -> "Sweep":
        if not self.keys:
            fail("expected at least one swept key", "keys")
        lengths = {k: len(v) if isinstance(v, list) else v.count()
                   for k, v in self.keys.items()}
        total = (max(lengths.values(), default=0) if self.mode == "zip"
                 else math.prod(lengths.values()))
        if total > MAX_SWEEP_POINTS:
            fail(f"the {self.mode} of these keys has {total:,} points; a sweep takes at most "
                 f"{MAX_SWEEP_POINTS:,}", "keys")
        for k, n in lengths.items():
            if n == 0:
                fail("expected at least one value", "keys", k)
        if self.mode == "zip" and len(set(lengths.values())) > 1:
            fail("zip needs lists of one length, got "
                 + ", ".join(f"{k}: {n}" for k, n in lengths.items()), "keys")
        return self

    def points(self) -> list[dict[str, Any]]:
        """The sweep points, each ``{key: value}``, in order."""
        import itertools

        names = list(self.keys)
        vals = [v if isinstance(v, list) else v.values() for v in self.keys.values()]
        combos = zip(*vals) if self.mode == "zip" else itertools.product(*vals)
        return [dict(zip(names, c)) for c in combos]


class Correlation(_Model):
    """``{params: [name, ...], rho: 0.8}`` (every pair) or ``{params, matrix}``: a group of
    sampled parameters (as named in samples.parquet) correlated by a Gaussian copula."""

    params: list[Text]
    rho: Optional[float] = None
    matrix: Optional[list[list[float]]] = None

    @model_validator(mode="after")
    def _shape(self) -> "Correlation":
        n = len(self.params)
        if n < 2:
            fail("expected at least two parameter names", "params")
        if len(set(self.params)) != n:
            fail("parameter names must be distinct", "params")
        if (self.rho is None) == (self.matrix is None):
            fail("give exactly one of rho (every pair) or matrix")
        R = self.correlation_matrix()
        if R.shape != (n, n):
            fail(f"expected a {n} x {n} matrix (one row per parameter), got "
                 f"{len(self.matrix)} rows", "matrix")
        if not np.allclose(R, R.T, atol=1e-12) or not np.allclose(np.diag(R), 1.0):
            fail("expected a symmetric matrix with ones on the diagonal", "matrix")
        if np.abs(R).max() > 1.0 or np.linalg.eigvalsh(R).min() <= 1e-12:
            fail("expected a positive definite correlation matrix (entries in -1..1, "
                 "consistent with each other)", "matrix" if self.matrix else "rho")
        return self

    def correlation_matrix(self) -> np.ndarray:
        n = len(self.params)
        if self.matrix is not None:
            rows = [list(r) for r in self.matrix]
            if any(len(r) != n for r in rows) or len(rows) != n:
                return np.zeros((len(rows), max((len(r) for r in rows), default=0)))
            return np.array(rows, dtype=float)
        R = np.full((n, n), float(self.rho))
        np.fill_diagonal(R, 1.0)
        return R


# -- sampling and output --------------------------------------------------------------------
class Nested(_Model):
    """``{units: N, motions: M}``: N built robots (``vary: unit`` sources drawn once per
    unit) each making M motions (``vary: motion`` sources redrawn every motion); the run
    then has N x M samples and reports ISO 9283 accuracy and repeatability per pose."""

    units: PosInt
    motions: Annotated[int, PlainValidator(_plain(lambda v: _int2(v)),
                                           json_schema_input_type=int), _AS_IS]


def _int2(v: Any) -> int:
    from screwerr.config._fields import integer

    return integer(v, 2)


def _samples(v: Any) -> int | str:
    from screwerr.config._fields import integer

    if v == "auto":
        return "auto"
    try:
        return integer(v, 1)
    except Problem:
        raise Problem(f"expected an integer ≥ 1 or 'auto', got {describe(v)}") from None


class Sampling(_Model):
    """``samples`` (or ``auto``: until the 95 % confidence interval of the p99 of each
    ``precision`` column is narrower than asked, at most ``max_samples``), ``seed``,
    ``method`` random | lhs | sobol, ``batch`` (samples per task), ``correlations``."""

    samples: Annotated[Union[int, str], PlainValidator(
        _plain(_samples), json_schema_input_type=Union[int, Literal["auto"]]),
        _AS_IS] = 10000
    seed: NonNegInt = 0
    method: Literal["random", "lhs", "sobol"] = "random"
    batch: Optional[PosInt] = None
    correlations: list[Correlation] = Field(default_factory=list)
    nested: Optional["Nested"] = None
    precision: Annotated[dict[str, float], PlainValidator(
        _plain(lambda v: _spec(v)), json_schema_input_type=dict[str, NumOrStr]),
        _AS_IS] = Field(default_factory=dict)
    max_samples: PosInt = 1_000_000

    @model_validator(mode="after")
    def _auto(self) -> "Sampling":
        if self.nested is not None and self.samples == "auto":
            fail("samples: auto does not combine with nested sampling (units x motions "
                 "fixes the sample count)", "samples")
        if self.samples == "auto" and not self.precision:
            fail("samples: auto needs precision: {dpos_mm: ..., drot_rad: ...} (the "
                 "widest 95 % interval of the p99 allowed)", "precision")
        return self


def _cloud_samples(v: Any) -> int | str:
    if v == "all":
        return "all"
    from screwerr.config._fields import integer
    try:
        return integer(v, 0)
    except Problem:
        raise Problem(f"expected 'all' or an integer ≥ 0, got {describe(v)}") from None


def _url(v: Any) -> str:
    import re

    if not isinstance(v, str) or not re.match(r"^[A-Za-z][A-Za-z0-9+.-]*://\S+$", v.strip()):
        raise Problem(f"expected an fsspec URL like s3://bucket/study or "
                      f"file:///shared/study, got {describe(v)}")
    return v.strip()


class Cloud(_Model):
    """How many samples go into ``cloud.parquet``: ``"all"`` or a number; unset, the first
    1000 samples and at most 1e6 rows (sample-poses). ``url``: an fsspec URL where a
    cluster's workers write the full cloud instead (needs ``samples: all`` and a
    scheduler)."""

    samples: Optional[Annotated[Union[Literal["all"], int], PlainValidator(
        _plain(_cloud_samples),
        json_schema_input_type=Union[Literal["all"], Annotated[int, Field(ge=0)]]),
        _AS_IS]] = None
    url: Optional[Annotated[str, PlainValidator(_plain(_url), json_schema_input_type=str),
                            _AS_IS]] = None


class Output(_Model):
    """``dir`` (None: ``results/<name>``), ``cloud``, and ``xlsx`` (also write the summary
    tables as an Excel workbook, ``summary.xlsx``)."""

    dir: Optional[Text] = None
    cloud: Cloud = Field(default_factory=Cloud)
    xlsx: bool = False


class Execution(_Model):
    """Where the blocks run: ``scheduler`` ``local`` (a Dask LocalCluster of ``--workers``
    processes) or a Dask scheduler address (``tcp://host:8786``); unset, in-process
    threads, or the environment's ``DASK_SCHEDULER_ADDRESS``. ``--scheduler`` overrides
    it. Results are bit for bit the same either way."""

    scheduler: Optional[Scheduler] = None


# -- the config -----------------------------------------------------------------------------
def _check(v: Any) -> Check:
    if not isinstance(v, str):
        raise Problem(f"expected a check like 'dpos_mm.p99 < 0.8', got {describe(v)}")
    try:
        return parse_check(v)
    except ValueError as exc:
        raise Problem(str(exc)) from None


CheckEntry = Annotated[Check, PlainValidator(_plain(_check), json_schema_input_type=str), _AS_IS]

SPEC_COLUMNS = ("dx_mm", "dy_mm", "dz_mm", "dpos_mm", "rx_rad", "ry_rad", "rz_rad",
                "drot_rad")


def _spec(v: Any) -> dict[str, float]:
    """``spec: {dpos_mm: 0.5, drot_rad: "0.1 deg"}``: limits in library units (mm, rad).

    A bare number is in the column's own unit (mm or rad); a string may carry any length
    or angle unit.  Limits are positive; a signed component's limit applies to |value|.
    """
    from screwerr.maths.units import parse_quantity

    if not isinstance(v, dict):
        raise Problem(f"expected a mapping of error columns to limits like "
                      f"{{dpos_mm: 0.5, drot_rad: 0.002}}, got {describe(v)}")
    out = {}
    for key, val in v.items():
        if key not in SPEC_COLUMNS:
            raise Problem(unknown_key_message(key, SPEC_COLUMNS), key)
        kind, unit = ("length", "mm") if key.endswith("_mm") else ("angle", "rad")
        try:
            lim = parse_quantity(val, kind, unit)
        except ScrewerrError as exc:
            raise Problem(str(exc), key) from None
        if not lim > 0:
            raise Problem(f"a spec limit must be positive, got {describe(val)}", key)
        out[key] = lim
    return out


SpecEntry = Annotated[dict[str, float], PlainValidator(
    _plain(_spec), json_schema_input_type=dict[str, NumOrStr]), _AS_IS]


def _tag(data: Any, key: str, supported: tuple[str, ...], unsupported: dict[str, str],
         what: str) -> None:
    """Check the discriminator ``key`` of a mapping; raises Problem."""
    if not isinstance(data, dict):
        return
    if key not in data:
        raise Problem(f"missing key '{key}'; expected one of {', '.join(supported)}")
    tag = data[key]
    if not isinstance(tag, str):
        raise Problem(f"expected one of {', '.join(supported)}, got {describe(tag)}", key)
    if tag in supported:
        return
    if tag in unsupported:
        raise Problem(unsupported[tag], key)
    raise Problem(unknown(what, tag, supported), key)


def canonical_json(data: Any) -> str:
    """Canonical JSON of config data (sorted keys, no spaces) for hashing."""
    return json.dumps(_jsonable(data), sort_keys=True, separators=(",", ":"),
                      ensure_ascii=False, allow_nan=True)


def config_hash(data: Any, files: Any = ()) -> str:
    """sha256 hex of :func:`canonical_json` and of the bytes of the ``files`` the config
    refers to (a trajectory file ...), in order: the canonical JSON, then the sha256
    digest of each file.  A file's path is not hashed (the config data names it), so the
    hash does not depend on where the checkout lies; without files it is the sha256 of
    the canonical JSON alone."""
    h = hashlib.sha256(canonical_json(data).encode("utf-8"))
    for f in files:
        h.update(_file_sha256(Path(f)))
    return h.hexdigest()


def _file_sha256(path: Path) -> bytes:
    h = hashlib.sha256()
    try:
        with open(path, "rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
    except OSError as exc:
        raise ScrewerrError(f"cannot read {path}: {exc.strerror or exc}") from None
    return h.digest()


def referenced_files(model: Any) -> list[Path]:
    """The files a validated config refers to (every ``Path`` value in its models, in
    field order, each once): what :func:`config_hash` covers besides the config data."""
    out: list[Path] = []

    def walk(x: Any) -> None:
        if isinstance(x, Path):
            if x not in out:
                out.append(x)
        elif isinstance(x, BaseModel):
            for name in type(x).model_fields:
                walk(getattr(x, name, None))
        elif isinstance(x, dict):
            for v in x.values():
                walk(v)
        elif isinstance(x, (list, tuple)):
            for v in x:
                walk(v)

    walk(model)
    return out


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if x is None or isinstance(x, (bool, int, float, str)):
        return x
    return str(x)


class Config(_Model):
    """A whole config file, resolved (see the module docstring).

    Attributes that are not config keys: ``source_path`` (the file, absolute; None when
    built from a mapping), ``config_hash`` (sha256 of the canonical JSON of ``raw`` and of
    the files it refers to, see :func:`config_hash`),
    ``raw`` (the data as read, after ``--set`` overrides).
    """

    name: Optional[Text] = None
    units: Units = Field(default_factory=Units)
    mechanism: Mechanism
    tolerances: list[Tolerance] = Field(default_factory=list)
    trajectory: Trajectory
    sampling: Sampling = Field(default_factory=Sampling)
    model: Literal["exact", "linear", "both"] = "exact"
    output: Output = Field(default_factory=Output)
    execution: Execution = Field(default_factory=Execution)
    checks: list[CheckEntry] = Field(default_factory=list)
    spec: SpecEntry = Field(default_factory=dict)
    loads: Optional[Loads] = None
    compliance: Optional[Compliance] = None
    sweep: Optional[Sweep] = None

    _source_path: Optional[Path] = PrivateAttr(default=None)
    _config_hash: str = PrivateAttr(default="")
    _raw: dict = PrivateAttr(default_factory=dict)
    _lines: dict = PrivateAttr(default_factory=dict)   # key path -> YAML line (loader)

    @property
    def source_path(self) -> Path | None:
        return self._source_path

    @property
    def config_hash(self) -> str:
        return self._config_hash

    @property
    def raw(self) -> dict:
        return copy.deepcopy(self._raw)

    @property
    def joint_names(self) -> list[str]:
        return self.mechanism.joint_names

    @property
    def timed_trajectory_known(self) -> bool | None:
        """Whether the trajectory has real timing (what ``loads.inertial`` needs): True
        for joint-linear, a given ``dt`` or a file with a time column (``time_column``,
        or ``t_s`` in its header); False for cartesian-grid and for waypoints or paths
        without ``dt`` (their times are only pose indices, 1 s apart); None when a
        file's header could not be read (its reader then reports the file)."""
        return trajectory_timing(self.trajectory)

    @field_validator("loads", mode="after")
    @classmethod
    def _inertial_needs_timing(cls, v: Loads | None, info: ValidationInfo) -> Loads | None:
        traj = info.data.get("trajectory")
        if v is not None and v.inertial and traj is not None:
            problem = untimed_problem(traj)
            if problem:
                fail(problem, "inertial")
        return v

    @field_serializer("checks")
    def _dump_checks(self, v: list[Check]) -> list[str]:
        return [c.text for c in v]

    @model_validator(mode="wrap")
    @classmethod
    def _with_context(cls, data: Any, handler, info: ValidationInfo) -> "Config":
        given = info.context or {}
        source = given.get("source_path")
        source = Path(source) if source is not None else None
        base = given.get("base_dir")
        base = Path(base) if base is not None else (source.parent if source else None)
        token = CONTEXT.set(Context(base_dir=base, source_path=source))
        try:
            cfg = handler(data)
        finally:
            CONTEXT.reset(token)
        if isinstance(data, dict):
            cfg._raw = copy.deepcopy(data)
            # where the blocks run changes no number: not part of the hash
            cfg._config_hash = config_hash({k: v for k, v in data.items()
                                            if k != "execution"}, referenced_files(cfg))
        if source is not None:
            cfg._source_path = source.absolute()
        if cfg.name is None:
            cfg.name = source.stem if source is not None else "screwerr"
        return cfg

    @field_validator("name", mode="after")
    @classmethod
    def _name(cls, v: str | None) -> str | None:
        if v is not None and (not v.strip() or any(c in v for c in "/\\") or v in (".", "..")):
            fail(f"expected a run name usable as a directory name (no '/'), got {describe(v)}")
        return v

    @field_validator("units", mode="after")
    @classmethod
    def _units_into_context(cls, v: Units) -> Units:
        ctx = CONTEXT.get()
        if ctx is not None:
            ctx.length, ctx.angle = v.length, v.angle
        return v

    @field_validator("mechanism", mode="before")
    @classmethod
    def _mechanism_kind(cls, v: Any) -> Any:
        unsupported: dict[str, str] = {}
        if not isinstance(v, (dict, BaseModel)):
            fail(f"expected a mapping with kind: ({', '.join(MECHANISM_KINDS)}) and its "
                 f"geometry, got {describe(v)}")
        try:
            _tag(v, "kind", SUPPORTED_MECHANISM_KINDS, unsupported, "mechanism kind")
        except Problem as p:
            raise_problem(p)
        return v

    @field_validator("mechanism", mode="after")
    @classmethod
    def _mechanism_into_context(cls, v: SerialMechanism) -> SerialMechanism:
        ctx = CONTEXT.get()
        if ctx is not None:
            ctx.mechanism = v
        return v

    @field_validator("tolerances", mode="before")
    @classmethod
    def _tolerance_sources(cls, v: Any, info: ValidationInfo) -> Any:
        if v is None:
            return []
        mech = info.data.get("mechanism")
        if mech is None and isinstance(v, list):
            return v        # the mechanism failed: its errors alone, no follow-on errors
        if not isinstance(v, list):
            fail(f"expected a list of tolerance entries (- {{source: ...}}), got "
                 f"{describe(v)}")
        if is_parallel(mech):
            known = PARALLEL_TOLERANCE_SOURCES
            unsupported = {s: f"source '{s}' applies to serial mechanisms; a parallel "
                              f"mechanism takes {', '.join(PARALLEL_TOLERANCE_SOURCES)}"
                           for s in TOLERANCE_SOURCES if s not in known}
        else:
            known = TOLERANCE_SOURCES
            unsupported = {s: f"source '{s}' is for parallel mechanisms; a serial "
                              f"mechanism takes {', '.join(TOLERANCE_SOURCES)}"
                           for s in PARALLEL_SOURCES}
        for i, entry in enumerate(v):
            if not isinstance(entry, (dict, BaseModel)):
                fail(f"expected a tolerance entry (a mapping with source:), got "
                     f"{describe(entry)}", i)
            try:
                _tag(entry, "source", known, unsupported, "source")
            except Problem as p:
                raise_problem(p, i)
        return v

    @field_validator("trajectory", mode="before")
    @classmethod
    def _trajectory_kind(cls, v: Any, info: ValidationInfo) -> Any:
        if info.data.get("mechanism") is None and isinstance(v, (dict, BaseModel)):
            return v        # the mechanism failed: its errors alone, no follow-on errors
        if is_parallel(info.data.get("mechanism")):
            if not isinstance(v, (dict, BaseModel)):
                fail(f"expected a mapping with kind: (one of "
                     f"{', '.join(PLATFORM_TRAJECTORY_KINDS)}), got {describe(v)}")
            unsupported = {k: f"trajectory kind '{k}' gives joint values of serial arms; "
                              f"a parallel mechanism follows platform poses: "
                              f"{', '.join(PLATFORM_TRAJECTORY_KINDS)}"
                           for k in TRAJECTORY_KINDS if k != "file"}
            try:
                _tag(v, "kind", PLATFORM_TRAJECTORY_KINDS, unsupported, "trajectory kind")
            except Problem as p:
                raise_problem(p)
            return v
        if not isinstance(v, (dict, BaseModel)):
            fail(f"expected a mapping with kind: (one of {', '.join(TRAJECTORY_KINDS)}), "
                 f"got {describe(v)}")
        unsupported = {k: f"trajectory kind '{k}' is not supported yet for serial "
                          f"mechanisms; expected one of {', '.join(TRAJECTORY_KINDS)}"
                       for k in CARTESIAN_TRAJECTORY_KINDS}
        try:
            _tag(v, "kind", TRAJECTORY_KINDS, unsupported, "trajectory kind")
        except Problem as p:
            raise_problem(p)
        return v

    @field_validator("checks", mode="before")
    @classmethod
    def _checks_list(cls, v: Any) -> Any:
        if v is None:
            return []
        if isinstance(v, str):
            fail(f"expected a list of checks, like ['dpos_mm.p99 < 0.8'], got {describe(v)}")
        return v
