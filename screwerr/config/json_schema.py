"""The JSON Schema of the config file: what pydantic derives from the models, plus what an
editor or a CI linter needs to catch what the loader refuses.

:func:`annotate` adds to the generated schema

- a plain-text description of every model and key, written for the config's author: in
  the config's units (a bare length takes ``units.length``, an angle ``units.angle``),
  without the Python docstrings' markup (:data:`DOCS`; a key without an entry keeps the
  description its field gives, with any markup removed);
- the loader's constraints where the types alone do not carry them: minimums and
  maximums, list lengths, enums of names, the patterns of a fit designation
  (:data:`FIT_PATTERN`) and of a check (:data:`CHECK_PATTERN`) (:data:`CONSTRAINTS`);
- defaults in the config's terms where the model stores library units (an angle default
  of 15 deg, not 0.2618 rad) (:data:`DEFAULTS`).

The integer minimums of ``PosInt`` / ``NonNegInt`` fields come from the field types
themselves (``screwerr.config._fields``). Some checks stay the loader's: names against
the mechanism, a fit's limits for its nominal size, a matrix being positive definite.
"""

from __future__ import annotations

import copy
import re
from typing import Any

from screwerr.config._fields import SCHEDULER_PATTERN
from screwerr.maths.iso286 import GRADES, HOLE_LETTERS, SHAFT_LETTERS
from screwerr.products.checks import COLUMNS as CHECK_COLUMNS
from screwerr.products.checks import ELASTIC_COLUMNS, LINEAR_SUFFIX, OPS, STATS

__all__ = ["annotate", "FIT_PATTERN", "CHECK_PATTERN", "NUMBER_PATTERN", "DOCS",
           "CONSTRAINTS", "DEFAULTS", "plain_text"]


def _alternatives(words) -> str:
    """A regex alternation, longest first (so 'JS' is tried before 'J')."""
    return "|".join(re.escape(w) for w in sorted(words, key=lambda w: (-len(w), w)))


NUMBER_PATTERN = r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?"
_GRADE = _alternatives(GRADES)
#: an ISO 286 fit designation as ``screwerr.maths.iso286.parse_fit`` reads it:
#: ``40 H7/g6``, ``40H7/g6``, ``Ø40 H7 / g6``, ``40 mm H7/g6``, ``40 H7 g6``, ``12.5 H7/g6``
FIT_PATTERN = (r"^\s*(?:[\u00d8\u00f8\u2300\u2205]\s*)?(?:\d+(?:\.\d+)?|\.\d+)\s*(?:mm\s*)?"
               rf"(?:{_alternatives(HOLE_LETTERS)})(?:{_GRADE})(?:\s*/\s*|\s+)"
               rf"(?:{_alternatives(SHAFT_LETTERS)})(?:{_GRADE})\s*$")
#: a check as ``screwerr.products.checks.parse_check`` reads it: ``dpos_mm.p99 < 0.8``
CHECK_PATTERN = (rf"^\s*(?:(?:{_alternatives(CHECK_COLUMNS)})(?:{re.escape(LINEAR_SUFFIX)})?"
                 rf"|{_alternatives(ELASTIC_COLUMNS)})"
                 rf"\s*\.\s*(?:{_alternatives(STATS)})\s*(?:{_alternatives(OPS)})\s*"
                 rf"{NUMBER_PATTERN}\s*$")
SPEC_COLUMNS = ("dx_mm", "dy_mm", "dz_mm", "dpos_mm", "rx_rad", "ry_rad", "rz_rad",
                "drot_rad")

# -- wording --------------------------------------------------------------------------------
LEN = ("a length: a bare number in units.length (default mm) or a string with its unit, "
       "like '0.05 mm'")
ANG = ("an angle: a bare number in units.angle (default deg) or a string with its unit, "
       "like '0.1 deg'")
XYZ = "[x, y, z]: lengths (bare numbers in units.length, default mm)"
RPY = ("[roll, pitch, yaw] about the fixed x, y, z axes, R = Rz(yaw) Ry(pitch) Rx(roll): "
       "angles (bare numbers in units.angle, default deg)")
DIR = "[x, y, z]: a direction (plain numbers, any length but not zero)"
TIME = "seconds: a number, or a string like '20 ms'"
TOL = ("a tolerance: a band '±0.05 mm' or '+0.02/-0.05 mm', a bare magnitude (a symmetric "
       "band in the default unit), or {tol, sigma, value, distribution}")
SELECT = ("'all' or a list of names")
_ENTRY = {
    "name": "a label for this entry, used in reports and as the source of its sampled "
            "parameters (default the source kind)",
    "joints": f"the joints this entry acts on: {SELECT} (serial arms: joint names; "
              "clearance: revolute joints only); default all",
    "chains": f"parallel mechanisms: the chains (limbs) this entry acts on, {SELECT} like "
              "[c1, c2]",
    "rods": f"Delta: the rods this entry acts on, {SELECT} like [c1.rod1, c2.rod2]",
    "legs": f"Gough-Stewart: the legs this entry acts on, {SELECT} like [l1, l2]",
    "actuators": f"parallel mechanisms: the actuators this entry acts on, {SELECT}",
    "balls": f"parallel mechanisms: the ball joints this entry acts on, {SELECT} like "
             "[c1.rod1.elbow]",
    "distribution": "the distribution of this entry's values: normal (default; a band is "
                    "±3 sigma), truncnormal (normal cut at the band), uniform, triangular "
                    "(the band is the half-width), fixed (the value exactly); a value's own "
                    "distribution wins",
    "vary": "with sampling.nested: unit (drawn once per built robot: structural errors, "
            "fits as machined; the default) or motion (redrawn every motion: encoder "
            "noise, a clearance's contact direction)",
}


def _entry(source: str, text: str, **keys: str) -> dict[str, str]:
    return {"": text, **_ENTRY, "source": f"the error source: {source}", **keys}


#: ``{definition: {"": the model's description, key: the key's description}}``;
#: the definition ``Config`` is the top level
DOCS: dict[str, dict[str, str]] = {
    "Config": {
        "name": "the run's name (default the config file's stem); the default output "
                "directory is results/<name>, so no '/'",
        "units": "the units of bare numbers: length (default mm) and angle (default deg)",
        "mechanism": "the mechanism: kind serial, delta, gough-stewart, rupu, spherical2 "
                     "or parallel, and its geometry",
        "tolerances": "the error sources: a list of entries, each one source (dh, twist, "
                      "clearance, actuation; parallel: structural, actuation, clearance, "
                      "ball-clearance) on some joints",
        "trajectory": "the poses to analyse: kind joint-waypoints, joint-linear or file "
                      "(serial arms); cartesian-grid, cartesian-path or file (parallel "
                      "mechanisms, platform poses)",
        "sampling": "how many samples, the seed, the sampling method, correlations and "
                    "nested (units x motions) sampling",
        "model": "the propagation model: exact (the default), linear (first order) or "
                 "both (the first-order columns get the suffix _lin)",
        "output": "where the results go and what is written",
        "execution": "where the blocks run: in-process threads (the default) or a Dask "
                     "cluster",
        "checks": "pass/fail checks, each '<column>.<statistic> <op> <number>' like "
                  "'dpos_mm.p99 < 0.8': the trajectory's extreme of that per-pose "
                  "statistic (the largest; the smallest for min) against the number, in "
                  "the column's unit (mm, rad); any failing check makes the run exit 1",
        "spec": "limits for capability.parquet: error columns (dx_mm ... drot_rad) to "
                "limits > 0, a bare number in the column's unit (mm or rad) or a string "
                "with a unit like '0.1 deg'; a signed component's limit applies to |value|",
        "loads": "what loads the mechanism: gravity, a payload on the tool / platform, an "
                 "external wrench, link masses, and with inertial: true the d'Alembert "
                 "loads along a timed trajectory; gives loads.parquet (the tool wrench and "
                 "the actuator efforts)",
        "compliance": "the elastic elements: joint stiffness (serial arms), actuator "
                      "stiffness (parallel mechanisms) and links as beams; gives "
                      "stiffness.parquet and the elastic error columns (_el); elements "
                      "not named are rigid",
        "sweep": "a grid of config overrides for 'screwerr sweep' (ignored by 'screwerr "
                 "run')",
    },
    "Units": {
        "": "The units bare numbers take everywhere in the config; any value may carry its "
            "own unit as a string instead ('0.05 mm', '12 um', '30 arcsec').",
        "length": "the unit of bare lengths: mm (default), um, m, cm or in (or a spelling "
                  "value strings take too, like µm or micron)",
        "angle": "the unit of bare angles: deg (default), rad, mrad, urad, arcmin or arcsec "
                 "(or a spelling value strings take too, like ° or degrees)",
    },
    "Placement": {
        "": "A rigid placement: a translation xyz and a rotation rpy.",
        "xyz": f"the translation {XYZ}",
        "rpy": f"the rotation {RPY}",
    },
    "SerialMechanism": {
        "": "A serial arm (an open chain of R and P joints, base to tool).",
        "kind": "serial",
        "convention": "how joints are written: dh (D-H, theta d a alpha, and beta of "
                      "Hayati), mdh (modified D-H, Craig), poe (product of exponentials in "
                      "the base frame: axis and point, or screw; needs home) or local-poe "
                      "(each joint's frame from the previous one, and its axis)",
        "joints": "the joints, base to tool (at least one)",
        "base": "the robot base in the world (a placement; default none)",
        "tool": "the tool point and frame in the last joint's frame (a placement; default "
                "none)",
        "home": "convention poe only (and required there): the tool pose at q = 0",
    },
    "Joint": {
        "": "One joint of a serial arm; the keys used depend on the convention.",
        "name": "the joint's name (default j1, j2, ...): letters, digits, '_' and '-', not "
                "'all'",
        "type": "R (revolute, the default) or P (prismatic)",
        "theta": f"dh, mdh: the joint angle offset at q = 0; {ANG}",
        "d": f"dh, mdh: the offset along z; {LEN}",
        "a": f"dh, mdh: the link length along x; {LEN}",
        "alpha": f"dh, mdh: the link twist about x; {ANG}",
        "beta": f"dh, mdh: Hayati's twist about y (default 0); {ANG}",
        "screw": "poe: the joint screw [sx, sy, sz, s0x, s0y, s0z], direction then moment "
                 "(s0 = point x direction, lengths in units.length); instead of axis and "
                 "point",
        "axis": f"poe, local-poe: the joint axis {DIR} (local-poe default z)",
        "point": f"poe, local-poe (R joints): a point of the axis {XYZ}",
        "frame": "local-poe: the joint frame in the previous joint's frame at q = 0 (a "
                 "placement)",
    },
    "DeltaMechanism": {
        "": "A Delta robot: three chains c1, c2, c3 with actuated arms at 0, 120 and 240 "
            "deg about the base z, each driving a pair of parallel rods to the platform.",
        "kind": "delta",
        "tool": "the tool frame in the platform frame (a placement; default the platform "
                "centre)",
        "R": f"the base radius to the actuated axis (> 0); {LEN}",
        "r": f"the platform radius to the rod pair's midpoint (≥ 0); {LEN}",
        "La": f"the active arm's length (> 0); {LEN}",
        "Lb": f"the rods' length (> 0); {LEN}",
        "a1": f"half the rod pair's spacing at the elbow (≥ 0, default 0); {LEN}",
        "a2": f"half the rod pair's spacing at the platform (≥ 0, default 0); {LEN}",
    },
    "GoughStewartMechanism": {
        "": "A Gough-Stewart platform: six legs l1 .. l6, a U joint at the base, an "
            "actuated P joint, an S joint at the platform. Give the anchors as points or "
            "by radius.",
        "kind": "gough-stewart",
        "tool": "the tool frame in the platform frame (a placement; default the platform "
                "frame)",
        "base_points": f"the six base anchors, each {XYZ}, in the base frame",
        "platform_points": f"the six platform anchors, each {XYZ}, in the platform frame",
        "base_radius": f"instead of base_points: the radius of the base anchors (> 0); {LEN}",
        "platform_radius": "instead of platform_points: the radius of the platform anchors "
                           f"(> 0); {LEN}",
        "base_spacing": "the angle between the two base anchors of a pair (pairs centred "
                        f"at 0, 120, 240 deg; default 15 deg); {ANG}",
        "platform_spacing": "the angle between the two platform anchors of a pair (pairs "
                            f"centred at 60, 180, 300 deg; default 15 deg); {ANG}",
        "home": "the platform pose at which the nominal leg lengths are measured (default "
                "the platform centred base_radius above the base)",
    },
    "RupuMechanism": {
        "": "A 3-RUPU parallel mechanism with the C-A chain: limbs c1, c2, c3, each an "
            "actuated swing joint and an actuated extendible link.",
        "kind": "rupu",
        "tool": "the tool frame in the platform frame (a placement)",
        "R": f"the base radius (> 0); {LEN}",
        "r": f"the platform radius (> 0); {LEN}",
        "ls": f"the swing link's length (> 0); {LEN}",
        "height": f"the platform centre's height above the base at home (> 0); {LEN}",
        "base_angles": f"the three limbs' angles about the base z (default 0, 120, 240 "
                       f"deg); each {ANG}",
        "platform_angles": f"the three limbs' angles on the platform (default 0, 120, 240 "
                           f"deg); each {ANG}",
    },
    "Spherical2Mechanism": {
        "": "The 2-DOF spherical gearshift: two chains of R joints whose axes meet at the "
            "centre; trajectory points are knob tip positions (their direction counts).",
        "kind": "spherical2",
        "tool": "the tool frame (a placement; default the knob tip)",
        "knob": f"the distance of the knob tip from the centre (> 0, default 100 mm); {LEN}",
    },
    "GenericParallelMechanism": {
        "": "A parallel mechanism described limb by limb: joints of each limb base to "
            "platform, at home, in the base frame.",
        "kind": "parallel",
        "tool": "the tool frame in the platform frame (a placement)",
        "limbs": "the limbs (at least two); limbs named c1.a, c1.b form chain c1",
        "home": "the platform pose at home (a placement; default the base frame)",
        "spherical": "true: the platform only turns about centre (only rotations close)",
        "centre": f"with spherical: true, the centre of rotation {XYZ}, base frame",
    },
    "Limb": {
        "": "One limb of a parallel mechanism.",
        "name": "the limb's name (unique); its joints' sites are <limb>.<joint>",
        "joints": "the limb's joints, base to platform, at home (at least one)",
    },
    "LimbJoint": {
        "": "A joint of a limb, at home, in the base frame.",
        "name": "the joint's name in its limb (default j1, j2, ...)",
        "type": "R (revolute), P (prismatic), U (two R pins at one point) or S (a ball)",
        "point": f"where the joint is at home {XYZ}, base frame (default the origin)",
        "axis": f"R and P: the axis direction at home {DIR}",
        "axes": "U: the two pin directions [[x, y, z], [x, y, z]], first pin first, not "
                "parallel",
        "spin": f"S, optional: the axis of the last of its three angles {DIR} (default the "
                "base z)",
        "actuator": "R and P only: the actuator's name; limbs naming the same actuator "
                    "share it",
        "home": "the joint value at home, from which the actuator command is measured: "
                f"R {ANG}; P {LEN}; default 0",
    },
    "DHTolerance": _entry(
        "dh", "Errors of the D-H parameters (conventions dh and mdh).",
        params=f"the parameters' tolerances: theta, alpha, beta ({ANG}) and d, a ({LEN}); "
               f"each {TOL}"),
    "DHParams": {
        "": "The D-H parameters' tolerances.",
        "theta": f"the joint angle offset's error: {TOL}; in units.angle",
        "d": f"the z offset's error: {TOL}; in units.length",
        "a": f"the link length's error: {TOL}; in units.length",
        "alpha": f"the link twist's error: {TOL}; in units.angle",
        "beta": f"Hayati's twist error: {TOL}; in units.angle",
    },
    "TwistTolerance": _entry(
        "twist", "A structural error twist per joint, in the joint's local frame (D-H: the "
                 "joint frame; local POE: the local frame; POE: the base frame at home); "
                 "any convention.",
        params="the twist components' tolerances: wx, wy, wz (angles) and vx, vy, vz "
               f"(lengths); each {TOL}"),
    "TwistParams": {
        "": "The error twist's components.",
        **{f"w{a}": f"rotation about {a}: {TOL}; in units.angle" for a in "xyz"},
        **{f"v{a}": f"translation along {a}: {TOL}; in units.length" for a in "xyz"},
    },
    "ClearanceTolerance": _entry(
        "clearance", "Revolute joint clearance from the hole and pin sizes: exactly one of "
                     "fit, hole and shaft, or value. Hole and pin sizes are sampled within "
                     "their bands (truncnormal, band ±3 sigma, unless distribution says "
                     "otherwise); the pin sits off the hole's centre in a random direction.",
        fit="an ISO 286 fit '<nominal mm> <hole>/<shaft>' like '40 H7/g6' (see 'screwerr "
            "fit')",
        hole="the hole's limit deviations from nominal, {ES, EI}, with hole:",
        shaft="the pin's limit deviations from nominal, {es, ei}, with shaft:",
        value=f"a fixed diametral clearance (≥ 0); {LEN}"),
    "HoleDeviations": {
        "": "The hole's limit deviations from nominal (ES ≥ EI).",
        "ES": f"the upper deviation; {LEN} (like '+25 um')",
        "EI": f"the lower deviation; {LEN}",
    },
    "ShaftDeviations": {
        "": "The pin's limit deviations from nominal (es ≥ ei).",
        "es": f"the upper deviation; {LEN} (like '-9 um')",
        "ei": f"the lower deviation; {LEN}",
    },
    "ActuationTolerance": _entry(
        "actuation", "An offset of each joint variable (or actuator command): an angle for "
                     "R joints, a length for P.",
        value=f"the offset's tolerance: {TOL}; a bare number is in units.angle for R "
              "joints and units.length for P"),
    "StructuralTolerance": _entry(
        "structural", "Geometric errors of a parallel mechanism; the selector and the "
                      "parameter names depend on the kind (docs/config.md): Delta chains "
                      "R, r, La, a1, a2 and rods Lb; Gough-Stewart legs bx, by, bz, px, py, "
                      "pz, L0; 3-RUPU chains R, ls, le, r, ox, oy, oz, px, py, pz; "
                      "spherical2 joints wx, wy; parallel joints wx, wy, wz, vx, vy, vz.",
        params=f"parameter names to tolerances, like {{La: '±0.1 mm'}}; each {TOL}"),
    "BallClearanceTolerance": _entry(
        "ball-clearance", "Spherical (ball) joint clearance: the ball centre sits off the "
                          "socket centre by value in a direction uniform on the sphere.",
        value=f"the radial clearance (≥ 0); {LEN}",
        contact="true (the default): exactly at that distance; false: anywhere inside the "
                "ball of that radius (uniform in volume)"),
    "ToleranceValue": {
        "": "A tolerance written as a mapping: a band tol, a standard deviation sigma, or "
            "a fixed value; in the quantity's unit (units.length or units.angle) unless "
            "written with one.",
        "tol": "the band: '±0.05 mm', '+0.02/-0.05 mm' or a bare magnitude",
        "sigma": "the standard deviation (≥ 0) of a normal or truncnormal distribution; "
                 "alone, a normal with band ±3 sigma",
        "value": "a fixed error, the same in every sample (may be negative)",
        "distribution": "normal, truncnormal, uniform, triangular or fixed (default the "
                        "entry's, else normal)",
    },
    "JointWaypoints": {
        "": "Joint-space waypoints, optionally interpolated linearly.",
        "kind": "joint-waypoints",
        "points": "the waypoints, each a list of one value per joint: angles for R joints "
                  "(units.angle), lengths for P (units.length), or strings with a unit",
        "steps": "interpolate: steps poses per segment ((waypoints - 1) x steps + 1 poses "
                 "in all); default the waypoints alone",
        "dt": f"the time between poses (> 0, default 1 s); {TIME}",
        "profile": "linear (constant joint rates along a segment, the default) or "
                   "rest-to-rest (each segment from rest to rest: smooth accelerations "
                   "for inertial loads)",
    },
    "JointLinear": {
        "": "Constant joint velocities from a start, sampled at a rate.",
        "kind": "joint-linear",
        "start": "the joint values at t = 0, one per joint: angles for R joints "
                 "(units.angle), lengths for P (units.length)",
        "velocity": "the joint velocities, one per joint: a bare number is in the joint's "
                    "default unit per second, or a string like '1.5 deg/s', '5 mm/s'",
        "duration": f"how long (> 0); {TIME}",
        "rate": "poses per second (> 0): a number in Hz or a string like '2 Hz'",
    },
    "FileTrajectory": {
        "": "Poses from a file: CSV (with a header row) or Parquet; joint values for a "
            "serial arm, platform poses for a parallel mechanism.",
        "kind": "file",
        "path": "the file, relative to the config file's directory",
        "columns": "the value columns in order (serial: one per joint, default the joint "
                   "names; parallel: x, y, z[, roll, pitch, yaw]); values in the config's "
                   "units",
        "time_column": "the time column in seconds (default t_s if the file has one, else "
                       "poses dt apart)",
        "dt": f"the time between rows when the file has no time column (> 0, default "
              f"1 s); {TIME}",
    },
    "CartesianGrid": {
        "": "Platform positions on a grid x × y × z (x slowest, z fastest) at one "
            "orientation.",
        "kind": "cartesian-grid",
        "x": f"x positions: one value, a list, or a range {{from, to, steps}}; lengths "
             f"(units.length, default mm)",
        "y": "y positions, as x",
        "z": "z positions, as x",
        "rpy": f"the platform orientation {RPY}",
        "dt": f"the time between poses (> 0, default 1 s); {TIME}",
    },
    "GridRange": {
        "": "A range of grid positions, both ends included.",
        "from": f"the first position; {LEN}",
        "to": f"the last position; {LEN}",
        "steps": "the number of positions, ends included (≥ 2)",
    },
    "CartesianPath": {
        "": "Platform waypoints, optionally interpolated along lines or arcs, or a full "
            "circle.",
        "kind": "cartesian-path",
        "points": f"the waypoints, each {XYZ}",
        "orientations": f"one orientation per point (or one for all), each {RPY}; "
                        "default 0",
        "steps": "interpolate: steps poses per segment ((waypoints - 1) x steps + 1)",
        "segments": "one per segment: 'line' (the default) or an arc {circle: {centre: "
                    "[x, y, z]}} or {circle: {via: [x, y, z]}}",
        "circle": "instead of points: a full circle",
        "dt": f"the time between poses (> 0, default 1 s); {TIME}",
        "profile": "linear (constant rates along a segment, the default) or rest-to-rest "
                   "(each segment from rest to rest: smooth accelerations for inertial "
                   "loads)",
    },
    "ArcSegment": {
        "": "An arc segment: {circle: {centre: [x, y, z]}} or {circle: {via: [x, y, z]}}.",
        "circle": "the arc: about a centre or through a point (exactly one)",
    },
    "ArcSpec": {
        "": "The arc of one segment: through via or about centre, exactly one.",
        "centre": f"the arc's centre (the shorter arc about it) {XYZ}",
        "via": f"a point the arc passes through {XYZ}",
    },
    "FullCircle": {
        "": "A full circle of poses, right-handed about normal, starting at the projection "
            "of +x (+y when normal is along x); the last pose is not a repeat of the first.",
        "centre": f"the circle's centre {XYZ}",
        "radius": f"the radius (> 0); {LEN}",
        "normal": f"the normal of the circle's plane {DIR}",
        "steps": "the number of poses (≥ 3)",
    },
    "Sampling": {
        "": "How the error sources are sampled.",
        "samples": "the number of samples (≥ 1, default 10000), or 'auto': rounds of "
                   "8192, 16384, ... until the 95 % interval of the p99 of every precision "
                   "column is narrower than asked, at most max_samples",
        "seed": "the random seed (≥ 0, default 0); same config and seed, same numbers",
        "method": "random (default), lhs (Latin hypercube) or sobol (scrambled Sobol)",
        "batch": "samples per task (≥ 1; rounded up to whole blocks of 1024); changes "
                 "speed and memory, never the numbers",
        "correlations": "groups of sampled parameters (named as in samples.parquet) "
                        "correlated by a Gaussian copula",
        "nested": "{units: N, motions: M}: N built robots making M motions each; adds "
                  "iso9283.parquet",
        "precision": "with samples: auto, the widest 95 % interval of the p99 allowed per "
                     "error column (dx_mm ... drot_rad), a bare number in the column's unit "
                     "(mm or rad) or a string with a unit like '5 um'",
        "max_samples": "with samples: auto, the most samples (≥ 1, default 1000000)",
    },
    "Correlation": {
        "": "A group of sampled parameters correlated by a Gaussian copula (each keeps its "
            "own distribution); rho is the correlation of the normal scores.",
        "params": "the parameters (at least two, distinct), named as in samples.parquet, "
                  "like dh.j2.a_mm",
        "rho": "the normal-score correlation of every pair (between -1 and 1); or matrix",
        "matrix": "the full correlation matrix, one row per parameter (symmetric, ones on "
                  "the diagonal, positive definite); or rho",
    },
    "Nested": {
        "": "Nested sampling: built robots (units) making motions; vary: unit sources are "
            "drawn once per unit, vary: motion sources every motion.",
        "units": "the number of built robots (≥ 1)",
        "motions": "the motions per robot (≥ 2)",
    },
    "Output": {
        "": "What is written and where.",
        "dir": "the results directory (default results/<name>), relative to the working "
               "directory",
        "cloud": "how much of the error cloud goes into cloud.parquet",
        "xlsx": "true: also write summary.xlsx (default false)",
    },
    "Execution": {
        "": "Where the blocks run. Results are bit for bit the same either way.",
        "scheduler": "'local' (a Dask LocalCluster of --workers processes) or a Dask "
                     "scheduler address like tcp://host:8786; unset, in-process threads "
                     "(or the environment's DASK_SCHEDULER_ADDRESS); --scheduler "
                     "overrides it",
    },
    "Cloud": {
        "": "The error cloud in cloud.parquet.",
        "samples": "how many samples (≥ 0) or 'all' (refused when it would not fit on the "
                   "disk); unset, a capped default",
        "url": "an fsspec URL (s3://bucket/study, file:///shared/study) where the workers "
               "of a Dask cluster write the full cloud as partitioned datasets instead of "
               "the results directory; needs samples: all and a scheduler",
    },
    "Sweep": {
        "": "A grid of config overrides for 'screwerr sweep': each point is the config "
            "with the point's values set as --set would.",
        "mode": "product (every combination, the default) or zip (lists of one length, "
                "taken together)",
        "keys": "dotted config keys (as --set takes them, like tolerances.1.fit) to a list "
                "of values or a range {start, stop, num} / {start, stop, step}",
    },
    "Loads": {
        "": "The loads on the mechanism (SPEC.md 'Loads and compliance'). Bare numbers: "
            "forces N, torques N*mm, masses kg, inertias kg*mm^2, accelerations m/s^2, "
            "lengths units.length.",
        "gravity": "gravity in the base frame, 3 accelerations: bare numbers in m/s^2 or "
                   "strings like '-9.81 m/s^2', '-1 g' (default [0, 0, -9.81]; [0, 0, 0] "
                   "turns it off)",
        "payload": "a rigid body fixed to the tool (serial) or platform (parallel) frame",
        "wrench": "an external force and torque applied at the tool point",
        "inertial": "true: add the d'Alembert loads of the payload and of massive links, "
                    "from the trajectory's timing; needs a timed trajectory (joint-linear, "
                    "a given dt, or a file with a time column); default false (static)",
        "links": "masses of links by name (serial arms: the joint names, each the body "
                 "that joint moves; parallel mechanisms: their link names like c1.arm, "
                 "c1.rod1, l1), or all; a named entry wins over all",
    },
    "Payload": {
        "": "A rigid body fixed to the tool / platform frame.",
        "mass": "the mass (≥ 0): a bare number in kg, a string like '5 kg' or '500 g', a "
                "random mass '5 ± 0.5 kg' (normal, ±3 sigma) or '5 +0.5/-0.2 kg', or "
                "{nominal, tol, sigma, distribution} like a tolerance value",
        "cog": f"the centre of mass in the tool / platform frame {XYZ} (default the tool "
               f"point)",
        "inertia": "the inertia about the centre of mass, tool-frame axes: 6 values "
                   "[ixx, iyy, izz, ixy, ixz, iyz] (the matrix entries; bare numbers in "
                   "kg*mm^2, or strings like '0.02 kg*m^2') or a symmetric 3 x 3 matrix; "
                   "positive semidefinite; default 0 (a point mass)",
    },
    "MassValue": {
        "": "A payload mass written as a mapping: a nominal and its spread.",
        "nominal": "the nominal mass (≥ 0): a bare number in kg or a string like '5 kg'",
        "tol": "the band about the nominal: '±0.5 kg', '+0.5/-0.2 kg' or a bare magnitude "
               "(kg)",
        "sigma": "the standard deviation (≥ 0) of a normal or truncnormal distribution",
        "distribution": "normal (default; a band is ±3 sigma, and the nominal must be at "
                        "least 6 sigma), truncnormal, uniform, triangular or fixed",
    },
    "Wrench": {
        "": "An external wrench applied at the tool point.",
        "force": "the force, 3 values: bare numbers in N or strings like '0.5 kN'",
        "torque": "the torque, 3 values: bare numbers in N*mm or strings like '2 N*m'",
        "frame": "the axes the force and torque are given in: tool (the default) or base",
    },
    "LinkMass": {
        "": "The mass of one link.",
        "mass": "the link's mass (≥ 0): a bare number in kg or a string like '800 g'",
        "cog": "its centre of mass: a fraction along the link from its proximal end (0 .. "
               f"1, default 0.5), or (serial arms only) a point {XYZ} in the frame of the "
               "joint that moves it (z along the joint axis)",
        "inertia": "its inertia about the centre of mass (6 values [ixx, iyy, izz, ixy, "
                   "ixz, iyz] in kg*mm^2, or a 3 x 3 matrix); default 0 (a point mass)",
    },
    "Compliance": {
        "": "The elastic elements of the mechanism; elements not named are rigid, passive "
            "joints free. Bare numbers: stiffness N/mm (P) or N*mm/rad (R).",
        "joints": "serial arms: joint and drive stiffness by joint name or all (a named "
                  "entry wins over all): R joints a rotational stiffness like '2e8 "
                  "N*mm/rad' or '200 N*m/rad', P joints a linear one like '5e4 N/mm'; "
                  "> 0",
        "actuators": "parallel mechanisms: drive stiffness by actuator name or all, along "
                     "the actuated joint (R: N*mm/rad, P: N/mm); > 0",
        "beams": "links, rods, legs or swing links as 3-D Euler-Bernoulli cantilever "
                 "beams (each link in one entry)",
    },
    "Beam": {
        "": "Links of one material and section modelled as beams.",
        "links": "the links: 'all' (the default) or a list of link names (serial arms: "
                 "joint names; parallel mechanisms: c1.arm, c1.rod1, l1 ...); a named link "
                 "wins over an entry with all",
        "material": "the material: E and G (or nu)",
        "section": "the cross-section: round, tube, rect, or A, Iy, Iz, J",
    },
    "Material": {
        "": "An isotropic material.",
        "E": "Young's modulus (> 0): a bare number in GPa or a string like '207 GPa', "
             "'70000 MPa'",
        "G": "the shear modulus (> 0): a bare number in GPa or a string like '80 GPa'; or "
             "nu",
        "nu": "Poisson's ratio (between -1 and 0.5), instead of G: G = E / (2 (1 + nu))",
    },
    "Section": {
        "": "A beam cross-section in the beam's frame (x along the beam; y, z across it): "
            "one of round, tube, rect, or all of A, Iy, Iz, J.",
        "round": "a solid round bar {d}",
        "tube": "a round tube {d, t}",
        "rect": "a solid rectangle {b, h}",
        "A": "the area (> 0): a bare number in mm^2 or a string like '7 cm^2'",
        "Iy": "the second moment about the section's y axis (> 0): a bare number in mm^4 "
              "or a string like '4 cm^4'",
        "Iz": "the second moment about the section's z axis (> 0), as Iy",
        "J": "the torsion constant (> 0, at most Iy + Iz), as Iy",
    },
    "RoundSection": {
        "": "A solid round bar.",
        "d": f"the diameter (> 0); {LEN}",
    },
    "TubeSection": {
        "": "A round tube.",
        "d": f"the outer diameter (> 0); {LEN}",
        "t": f"the wall thickness (> 0, less than d/2); {LEN}",
    },
    "RectSection": {
        "": "A solid rectangle; its torsion constant by Saint-Venant's series.",
        "b": f"the width along the section's y axis (> 0); {LEN}",
        "h": f"the height along the section's z axis (the distal joint's axis) (> 0); {LEN}",
    },
    "SweepRange": {
        "": "A range of plain numbers, in the swept key's own terms (a bare number takes "
            "the key's default unit).",
        "start": "the first value",
        "stop": "the last value (with step: included when it falls on the grid)",
        "num": "the number of values, both ends included (≥ 1); or step",
        "step": "the step (> 0); or num",
    },
}

_POSITIVE = {"exclusiveMinimum": 0}
_NON_NEGATIVE = {"minimum": 0}
_NAMES = {"anyOf": [{"const": "all", "type": "string"},
                    {"type": "string", "minLength": 1},          # one name on its own
                    {"type": "array", "items": {"type": "string", "minLength": 1},
                     "minItems": 1, "uniqueItems": True}]}
_LIMITS = {"type": "object", "propertyNames": {"enum": list(SPEC_COLUMNS)},
           "additionalProperties": {"anyOf": [{"type": "number", "exclusiveMinimum": 0},
                                              {"type": "string", "minLength": 1}]}}
_SELECTORS = {k: _NAMES for k in ("chains", "rods", "legs", "actuators", "balls")}
_STIFFNESSES = {"type": "object", "propertyNames": {"minLength": 1},
                "additionalProperties": {"anyOf": [{"type": "number", "exclusiveMinimum": 0},
                                                   {"type": "string", "minLength": 1}]}}
_ENTRY_CONSTRAINTS = {"joints": _NAMES, **{k: {"anyOf": _NAMES["anyOf"] + [{"type": "null"}]}
                                           for k in _SELECTORS}}

#: ``{definition: {key: JSON Schema keywords merged into the key's schema}}``; the key
#: ``""`` holds keywords for the definition itself
CONSTRAINTS: dict[str, dict[str, dict[str, Any]]] = {
    "Config": {
        "name": {"pattern": r"^(?!\.\.?$)[^/\\]*[^/\\\s][^/\\]*$"},
        "checks": {"items": {"type": "string", "pattern": CHECK_PATTERN}},
        "spec": _LIMITS,
    },
    "Joint": {"name": {"pattern": r"^(?!all$)[A-Za-z0-9_-]+$"}},
    "Execution": {"scheduler": {"pattern": SCHEDULER_PATTERN}},
    "SerialMechanism": {"joints": {"minItems": 1}},
    "DeltaMechanism": {"R": _POSITIVE, "La": _POSITIVE, "Lb": _POSITIVE,
                       "r": _NON_NEGATIVE, "a1": _NON_NEGATIVE, "a2": _NON_NEGATIVE},
    "GoughStewartMechanism": {"base_points": {"minItems": 6, "maxItems": 6},
                              "platform_points": {"minItems": 6, "maxItems": 6},
                              "base_radius": _POSITIVE, "platform_radius": _POSITIVE},
    "RupuMechanism": {"R": _POSITIVE, "r": _POSITIVE, "ls": _POSITIVE, "height": _POSITIVE},
    "Spherical2Mechanism": {"knob": _POSITIVE},
    "GenericParallelMechanism": {"limbs": {"minItems": 2}},
    "Limb": {"joints": {"minItems": 1}},
    "LimbJoint": {"axes": {"minItems": 2, "maxItems": 2}},
    **{d: dict(_ENTRY_CONSTRAINTS) for d in (
        "DHTolerance", "TwistTolerance", "ActuationTolerance", "StructuralTolerance")},
    "ClearanceTolerance": {**_ENTRY_CONSTRAINTS, "fit": {"pattern": FIT_PATTERN},
                           "value": _NON_NEGATIVE},
    "BallClearanceTolerance": {**_ENTRY_CONSTRAINTS, "value": _NON_NEGATIVE},
    "ToleranceValue": {"sigma": _NON_NEGATIVE},
    "DHParams": {},
    "JointWaypoints": {"points": {"minItems": 1}, "dt": _POSITIVE},
    "JointLinear": {"duration": _POSITIVE, "rate": _POSITIVE},
    "FileTrajectory": {"path": {"minLength": 1}, "dt": _POSITIVE},
    "CartesianGrid": {"dt": _POSITIVE},
    "GridRange": {"steps": {"minimum": 2}},
    "CartesianPath": {"points": {"minItems": 1}, "orientations": {"minItems": 1},
                      "dt": _POSITIVE},
    "FullCircle": {"radius": _POSITIVE, "steps": {"minimum": 3}},
    "Sampling": {"samples": {"minimum": 1}, "precision": _LIMITS},
    "Correlation": {"params": {"minItems": 2, "uniqueItems": True},
                    "rho": {"exclusiveMinimum": -1, "exclusiveMaximum": 1},
                    "matrix": {"items": {"type": "array",
                                         "items": {"type": "number", "minimum": -1,
                                                   "maximum": 1}}}},
    "Nested": {"motions": {"minimum": 2}},
    "Sweep": {"keys": {"minProperties": 1}},
    "SweepRange": {"step": _POSITIVE},
    "Payload": {"mass": {"anyOf": [{"type": "number", "minimum": 0},
                                   {"type": "string", "minLength": 1},
                                   {"$ref": "#/$defs/MassValue"}]}},
    "MassValue": {"nominal": _NON_NEGATIVE, "sigma": _NON_NEGATIVE},
    "LinkMass": {"mass": _NON_NEGATIVE},
    "Compliance": {"joints": _STIFFNESSES, "actuators": _STIFFNESSES},
    "Beam": {"links": _NAMES},
    "Material": {"": {"oneOf": [{"required": ["G"]}, {"required": ["nu"]}]},
                 "E": _POSITIVE, "G": _POSITIVE,
                 "nu": {"exclusiveMinimum": -1, "exclusiveMaximum": 0.5}},
    "Section": {"": {"oneOf": [{"required": ["round"], "maxProperties": 1},
                               {"required": ["tube"], "maxProperties": 1},
                               {"required": ["rect"], "maxProperties": 1},
                               {"required": ["A", "Iy", "Iz", "J"], "maxProperties": 4}]},
                "A": _POSITIVE, "Iy": _POSITIVE, "Iz": _POSITIVE, "J": _POSITIVE},
    "RoundSection": {"d": _POSITIVE},
    "TubeSection": {"d": _POSITIVE, "t": _POSITIVE},
    "RectSection": {"b": _POSITIVE, "h": _POSITIVE},
}

#: defaults in the config's terms where the model holds library units
DEFAULTS: dict[str, dict[str, Any]] = {
    "GoughStewartMechanism": {"base_spacing": "15 deg", "platform_spacing": "15 deg"},
    "RupuMechanism": {"base_angles": ["0 deg", "120 deg", "240 deg"],
                      "platform_angles": ["0 deg", "120 deg", "240 deg"]},
    "Spherical2Mechanism": {"knob": "100 mm"},
    "Loads": {"gravity": [0, 0, -9.81]},
    "Payload": {"inertia": [0, 0, 0, 0, 0, 0], "cog": [0, 0, 0]},
    "LinkMass": {"inertia": [0, 0, 0, 0, 0, 0]},
}

_ROLE = re.compile(r":[a-z]+:`~?([^`<]*?)(?:\s*<[^>]*>)?`")
_LITERAL = re.compile(r"``(.*?)``", re.S)


def plain_text(text: str) -> str:
    """A docstring's text without reST markup: ``:class:`~a.B``` -> ``B``, double
    backquotes dropped, lines joined."""
    def role(m: re.Match) -> str:
        return m.group(1).rsplit(".", 1)[-1]

    out = _ROLE.sub(role, text)
    out = _LITERAL.sub(lambda m: m.group(1), out)
    out = out.replace("`", "'")
    return re.sub(r"\s*\n\s*", " ", out).strip()


def _fix_descriptions(node: Any) -> None:
    if isinstance(node, dict):
        d = node.get("description")
        if isinstance(d, str):
            node["description"] = plain_text(d)
        for k, v in node.items():
            if k not in ("default", "const", "enum", "examples"):
                _fix_descriptions(v)
    elif isinstance(node, list):
        for v in node:
            _fix_descriptions(v)


def _apply(definition: dict, docs: dict, constraints: dict, defaults: dict) -> None:
    props = definition.get("properties", {})
    if "" in docs:
        definition["description"] = docs[""]
    definition.update(copy.deepcopy(constraints.get("", {})))     # the definition's own
    for key, prop in props.items():
        if key in docs:
            prop["description"] = docs[key]
        prop.update(copy.deepcopy(constraints.get(key, {})))
        if key in defaults:
            prop["default"] = copy.deepcopy(defaults[key])


def annotate(schema: dict) -> dict:
    """``schema`` (pydantic's, of :class:`~screwerr.config.schema.Config`) with the
    descriptions, constraints and defaults above, in place; returns it."""
    _fix_descriptions(schema)
    defs = schema.get("$defs", {})
    for name, definition in defs.items():
        _apply(definition, DOCS.get(name, {}), CONSTRAINTS.get(name, {}),
               DEFAULTS.get(name, {}))
    _apply(schema, {k: v for k, v in DOCS["Config"].items() if k}, CONSTRAINTS["Config"], {})
    return schema
