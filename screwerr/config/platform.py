"""Config models of platform-pose trajectories (parallel mechanisms).

``cartesian-grid`` and ``cartesian-path`` (see :mod:`screwerr.trajectory.platform` for the
poses they give); a platform-pose ``file`` uses the schema's ``FileTrajectory``.  Values
are in library units (mm, rad, s) once validated.  This module must not import
:mod:`.schema` (which imports it).
"""

from __future__ import annotations

from typing import Annotated, Any, Literal, Optional, Union

import numpy as np
from pydantic import PlainSerializer, PlainValidator, model_validator
from typing_extensions import TypedDict

from screwerr.trajectory.platform import MAX_POSES, arc_geometry
from screwerr.maths.units import describe
from screwerr.config._fields import (Model, NumOrStr, PosInt, PositiveTime, Problem, Vec3, Vec3Angle,
                      Vec3Length, _plain, _vec3_angle, _vec3_length, fail, integer, quantity,
                      unknown, unknown_key_message)

__all__ = ["CartesianGrid", "CartesianPath", "ArcSpec", "ArcSegment", "FullCircle",
           "PLATFORM_TRAJECTORY_KINDS", "MAX_POSES"]

PLATFORM_TRAJECTORY_KINDS = ("cartesian-grid", "cartesian-path", "file")
_RANGE_KEYS = ("from", "to", "steps")
_AS_FLOATS = PlainSerializer(lambda v: [float(x) for x in v], return_type=list[float])
_AS_ROWS = PlainSerializer(lambda v: None if v is None else [[float(x) for x in r] for r in v],
                           return_type=Optional[list[list[float]]])


# -- cartesian-grid -----------------------------------------------------------------------------
GridRange = TypedDict("GridRange", {"from": NumOrStr, "to": NumOrStr, "steps": int})


def _axis(v: Any) -> tuple[float, ...]:
    """One grid axis in mm: a value, a list of values or ``{from, to, steps}``."""
    if isinstance(v, dict):
        for key in v:
            if key not in _RANGE_KEYS:
                raise Problem(unknown_key_message(key, _RANGE_KEYS), str(key))
        missing = [k for k in _RANGE_KEYS if k not in v]
        if missing:
            raise Problem(f"a range takes from, to and steps, like {{from: 0, to: 100, "
                          f"steps: 11}}; missing {', '.join(missing)}")
        ends = []
        for key in ("from", "to"):
            try:
                ends.append(quantity(v[key], "length"))
            except Problem as p:
                raise p.within(key) from None
        try:
            n = integer(v["steps"], 2)
        except Problem as p:
            raise Problem(f"{p.message} (the number of points, ends included)",
                          "steps") from None
        if n > MAX_POSES:
            raise Problem(f"expected at most {MAX_POSES:,} points, got {n:,}", "steps")
        return tuple(float(x) for x in np.linspace(ends[0], ends[1], n))
    if isinstance(v, (list, tuple)):
        if not v:
            raise Problem("expected at least one value, got an empty list")
        if len(v) > MAX_POSES:
            raise Problem(f"expected at most {MAX_POSES:,} values, got {len(v):,}")
        out = []
        for i, x in enumerate(v):
            try:
                out.append(quantity(x, "length"))
            except Problem as p:
                raise p.within(i) from None
        return tuple(out)
    if isinstance(v, bool) or not isinstance(v, (int, float, str)):
        raise Problem(f"expected a length, a list of lengths or a range {{from: A, to: B, "
                      f"steps: N}}, got {describe(v)}")
    return (quantity(v, "length"),)


GridAxis = Annotated[tuple[float, ...], PlainValidator(
    _plain(_axis), json_schema_input_type=Union[NumOrStr, list[NumOrStr], GridRange]),
    _AS_FLOATS]


class CartesianGrid(Model):
    """Positions ``x`` × ``y`` × ``z`` (mm; each a value, a list or ``{from, to, steps}``)
    at one orientation ``rpy`` (rad), x slowest and z fastest; ``dt`` s between poses."""

    kind: Literal["cartesian-grid"]
    x: GridAxis
    y: GridAxis
    z: GridAxis
    rpy: Vec3Angle = (0.0, 0.0, 0.0)
    dt: PositiveTime = 1.0

    @property
    def n_poses(self) -> int:
        return len(self.x) * len(self.y) * len(self.z)

    @model_validator(mode="after")
    def _count(self) -> "CartesianGrid":
        if self.n_poses > MAX_POSES:
            fail(f"the grid has {len(self.x)} × {len(self.y)} × {len(self.z)} = "
                 f"{self.n_poses:,} poses; at most {MAX_POSES:,} allowed")
        return self


# -- cartesian-path -----------------------------------------------------------------------------
def _rows(v: Any, parse, what: str, example: str) -> list[tuple[float, float, float]]:
    if not isinstance(v, (list, tuple)) or not v:
        raise Problem(f"expected a non-empty list of {what}, like {example}, got {describe(v)}")
    if len(v) > MAX_POSES:
        raise Problem(f"expected at most {MAX_POSES:,} entries, got {len(v):,}")
    out = []
    for k, row in enumerate(v):
        try:
            out.append(parse(row))
        except Problem as p:
            raise p.within(k) from None
    return out


def _points(v: Any):
    return _rows(v, _vec3_length, "points [x, y, z] (lengths)", "[[0, 0, 500], [100, 0, 500]]")


def _orientations(v: Any):
    return _rows(v, _vec3_angle, "orientations [roll, pitch, yaw] (angles)", "[[0, 0, 0]]")


Rows3Length = Annotated[list[tuple[float, float, float]], PlainValidator(
    _plain(_points), json_schema_input_type=list[list[NumOrStr]]), _AS_ROWS]
Rows3Angle = Annotated[list[tuple[float, float, float]], PlainValidator(
    _plain(_orientations), json_schema_input_type=list[list[NumOrStr]]), _AS_ROWS]


class ArcSpec(Model):
    """The arc of one segment: through ``via`` or about ``centre`` (mm), exactly one."""

    centre: Optional[Vec3Length] = None
    via: Optional[Vec3Length] = None


class ArcSegment(Model):
    """``{circle: {centre: [x, y, z]}}`` or ``{circle: {via: [x, y, z]}}``."""

    circle: ArcSpec


_SEGMENT_HINT = "'line', {circle: {centre: [x, y, z]}} or {circle: {via: [x, y, z]}}"


def _segment(v: Any) -> Union[str, ArcSegment]:
    if isinstance(v, ArcSegment):
        return v
    if isinstance(v, str):
        if v == "line":
            return v
        raise Problem(unknown("segment", v, ("line", "circle")))
    if not isinstance(v, dict):
        raise Problem(f"expected {_SEGMENT_HINT}, got {describe(v)}")
    for key in v:
        if key != "circle":
            raise Problem(unknown_key_message(key, ("circle",)), str(key))
    if "circle" not in v:
        raise Problem(f"expected {_SEGMENT_HINT}, got an empty mapping")
    c = v["circle"]
    if not isinstance(c, dict):
        raise Problem(f"expected {{centre: [x, y, z]}} or {{via: [x, y, z]}}, got "
                      f"{describe(c)}", "circle")
    for key in c:
        if key not in ("centre", "via"):
            raise Problem(unknown_key_message(key, ("centre", "via")), "circle", str(key))
    if len(c) != 1:
        raise Problem("expected exactly one of centre or via", "circle")
    key = next(iter(c))
    try:
        vec = _vec3_length(c[key])
    except Problem as p:
        raise p.within("circle", key) from None
    return ArcSegment.model_construct(circle=ArcSpec.model_construct(**{key: vec}))


def _dump_segment(s: Any) -> Any:
    return s if isinstance(s, str) else {"circle": s.circle.model_dump(exclude_none=True)}


Segment = Annotated[Union[Literal["line"], ArcSegment], PlainValidator(
    _plain(_segment), json_schema_input_type=Union[Literal["line"], ArcSegment]),
    PlainSerializer(_dump_segment, return_type=Any)]


class FullCircle(Model):
    """A full circle: ``steps`` poses about ``centre`` (mm), ``radius`` (mm) in the plane
    normal to ``normal`` (right-handed about it), from the projection of +x (+y when
    ``normal`` is along x); the last pose is not a repeat of the first."""

    centre: Vec3Length
    radius: Annotated[float, PlainValidator(_plain(lambda v: _positive_length(v)),
                                            json_schema_input_type=NumOrStr),
                      PlainSerializer(float, return_type=float)]
    normal: Vec3
    steps: PosInt

    @model_validator(mode="after")
    def _check(self) -> "FullCircle":
        if not np.any(np.asarray(self.normal)):
            fail("expected a non-zero normal vector, got [0, 0, 0]", "normal")
        if self.steps < 3:
            fail(f"expected at least 3 poses around the circle, got {self.steps}", "steps")
        if self.steps > MAX_POSES:
            fail(f"expected at most {MAX_POSES:,} poses, got {self.steps:,}", "steps")
        return self


def _positive_length(v: Any) -> float:
    x = quantity(v, "length")
    if not x > 0:
        raise Problem(f"expected a length > 0, got {describe(v)}")
    return x


class CartesianPath(Model):
    """Platform waypoints ``points`` (mm) with ``orientations`` (rpy, rad; default 0); with
    ``steps``, ``steps`` poses per segment (``(W - 1) * steps + 1``), each segment a
    ``line`` or an arc (``segments``); or a full ``circle`` instead of ``points`` (then
    ``orientations`` may hold one orientation for all poses).  ``dt`` s between poses.
    ``profile``: ``linear`` (constant rates along a segment) or ``rest-to-rest`` (each
    segment from rest to rest, ``s = 10 t^3 - 15 t^4 + 6 t^5`` of its parameter)."""

    kind: Literal["cartesian-path"]
    points: Optional[Rows3Length] = None
    orientations: Optional[Rows3Angle] = None
    steps: Optional[PosInt] = None
    segments: Optional[list[Segment]] = None
    circle: Optional[FullCircle] = None
    dt: PositiveTime = 1.0
    profile: Literal["linear", "rest-to-rest"] = "linear"

    @property
    def n_poses(self) -> int:
        if self.circle is not None:
            return self.circle.steps
        n = len(self.points)
        return n if self.steps is None else (n - 1) * self.steps + 1

    @model_validator(mode="after")
    def _check(self) -> "CartesianPath":
        if self.circle is not None:
            if self.points is not None:
                fail("expected either points or circle, not both", "circle")
            for key in ("steps", "segments"):
                if getattr(self, key) is not None:
                    fail(f"a full circle takes no {key} here (its number of poses is "
                         f"circle.steps)", key)
            if self.orientations is not None and len(self.orientations) != 1:
                fail(f"a full circle takes one orientation (for every pose), got "
                     f"{len(self.orientations)}", "orientations")
            return self
        if self.points is None:
            fail("expected points: [[x, y, z], ...] or circle: {centre: [x, y, z], radius: r, "
                 "normal: [nx, ny, nz], steps: N}")
        w = len(self.points)
        if self.orientations is not None and len(self.orientations) != w:
            fail(f"expected one orientation per point ({w}), got {len(self.orientations)}",
                 "orientations")
        if self.segments is not None:
            if len(self.segments) != w - 1:
                fail(f"expected one segment per pair of consecutive points ({w - 1}), got "
                     f"{len(self.segments)}", "segments")
            for k, seg in enumerate(self.segments):
                if isinstance(seg, str):
                    continue
                key = "centre" if seg.circle.centre is not None else "via"
                try:
                    arc_geometry(self.points[k], self.points[k + 1], centre=seg.circle.centre,
                                 via=seg.circle.via)
                except ValueError as exc:
                    fail(f"segment {k} (points {k} to {k + 1}): {exc}", "segments", k,
                         "circle", key)
        if self.steps is not None and (w - 1) * self.steps + 1 > MAX_POSES:
            fail(f"{w - 1} segments × {self.steps} steps give {(w - 1) * self.steps + 1:,} "
                 f"poses; at most {MAX_POSES:,} allowed", "steps")
        return self
