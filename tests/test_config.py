"""The config layer: loading, overrides, resolution into library units, error messages."""

from __future__ import annotations

import glob
import importlib.util
import math
import os
import re
from pathlib import Path

import pytest
import yaml

from screwerr.config import (ActuationTolerance, ClearanceTolerance, Config, DHTolerance,
                             FileTrajectory, JointLinear, JointWaypoints, TwistTolerance,
                             config_json_schema, load_config, validate_config)
from screwerr.sampling.distributions import Dist
from screwerr.errors import ConfigError

DEG = math.pi / 180
HAVE_ISO286 = importlib.util.find_spec("screwerr.maths.iso286") is not None
needs_iso286 = pytest.mark.skipif(not HAVE_ISO286, reason="screwerr.maths.iso286 not written yet")

# SPEC.md's example config, verbatim
SPEC_EXAMPLE = """\
name: puma560-demo                 # optional; default: the file's stem
units: {length: mm, angle: deg}
mechanism:
  kind: serial                     # serial | delta | gough-stewart | rupu | spherical2
  convention: dh                   # serial: dh | mdh | poe | local-poe
  joints:                          # dh: theta is the joint offset; type R or P
    - {name: j1, type: R, theta: 0, d: 0,     a: 0,     alpha: 90}
    - {name: j2, type: R, theta: 0, d: 0,     a: 431.8, alpha: 0}
    - {name: j3, type: R, theta: 0, d: 150.05, a: 20.32, alpha: -90}
    - {name: j4, type: R, theta: 0, d: 431.8, a: 0,     alpha: 90}
    - {name: j5, type: R, theta: 0, d: 0,     a: 0,     alpha: -90}
    - {name: j6, type: R, theta: 0, d: 0,     a: 0,     alpha: 0}
  tool: {xyz: [0, 0, 56.25], rpy: [0, 0, 0]}      # optional, also base:
tolerances:                        # a list; each entry one kind of source on some joints
  - {source: dh, joints: all, params: {a: "±0.05 mm", d: "±0.05 mm", alpha: "±0.01 deg", theta: "±0.01 deg"}}
  - {source: clearance, joints: [j2, j3], fit: "40 H7/g6"}
  - {source: actuation, joints: all, value: "±0.01 deg", distribution: uniform}
  - {source: dh, joints: [j3], params: {a: {distribution: fixed, value: 0.2}}}
trajectory:
  kind: joint-waypoints            # joint-waypoints | joint-linear | cartesian-grid | cartesian-path | file
  points: [[0, 0, 0, 0, 0, 0], [30, -20, 10, 0, 45, 0]]
  steps: 50                        # optional: interpolate linearly, 50 poses per segment
sampling: {samples: 20000, seed: 7, method: random}    # random | lhs | sobol
model: exact                       # exact | linear | both
output:
  dir: results/puma560-demo        # default: results/<name>
  cloud: {samples: all}            # or a number: how many samples go into cloud.parquet
checks:                            # optional; any failing check makes the exit code 1
  - "dpos_mm.p99 < 0.8"            # the largest per-pose p99 along the trajectory
  - "drot_rad.max < 0.002"
"""

# the same arm without the ISO 286 entry, for tests that need no iso286
SPEC_NO_FIT = SPEC_EXAMPLE.replace(
    '  - {source: clearance, joints: [j2, j3], fit: "40 H7/g6"}\n',
    '  - {source: clearance, joints: [j2, j3], hole: {ES: "+25 um", EI: 0}, '
    'shaft: {es: "-9 um", ei: "-25 um"}}\n')

# a block-style SCARA-like arm (R R P R) for line-number and P-joint tests
SCARA = """\
units:
  length: mm
  angle: deg
mechanism:
  kind: serial
  convention: dh
  joints:
    - name: shoulder
      a: 350
    - name: elbow
      a: 300
      alpha: 180
    - name: quill
      type: P
      d: 100
    - name: wrist
tolerances:
  - source: dh
    joints: all
    params:
      a: "±0.05 mm"
      theta: "±0.01 deg"
  - source: actuation
    joints: [elbow, quill]
    value: 0.02
trajectory:
  kind: joint-waypoints
  points:
    - [0, 0, 0, 0]
    - [90, -45, 50, 10]
sampling:
  samples: 1000
"""

POE = """\
mechanism:
  kind: serial
  convention: poe
  joints:
    - {screw: [0, 0, 1, 0, 0, 0]}
    - {screw: [1, 0, 0, 0, -640, 0]}
    - {type: P, axis: [0, 0, 2]}
    - {axis: [0, 1, 0], point: [640, 0, 920]}
  home: {xyz: [640, 149, 920], rpy: [0, 0, 0]}
tolerances:
  - {source: twist, joints: [j2], params: {wx: "30 arcsec", vy: {sigma: "5 um"}}}
trajectory:
  kind: joint-linear
  start: [0, 0, "10 mm", 0]
  velocity: ["10 deg/s", 0, "5 mm/s", 1]
  duration: "2 s"
  rate: 100
"""


# -- helpers ------------------------------------------------------------------------------------
def write(tmp_path: Path, text: str, name: str = "c.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def load(tmp_path: Path, text: str, overrides=(), name: str = "c.yaml") -> Config:
    return load_config(write(tmp_path, text, name), overrides)


def error(tmp_path: Path, text: str, overrides=(), name: str = "c.yaml") -> ConfigError:
    with pytest.raises(ConfigError) as info:
        load(tmp_path, text, overrides, name)
    return info.value


def line_of(text: str, needle: str, nth: int = 0) -> int:
    """1-based line of the nth line containing ``needle``."""
    hits = [i + 1 for i, ln in enumerate(text.splitlines()) if needle in ln]
    return hits[nth]


def replace_line(text: str, needle: str, new: str) -> str:
    lines = text.splitlines()
    i = line_of(text, needle) - 1
    lines[i] = new
    return "\n".join(lines) + "\n"


def assert_clean(e: ConfigError) -> None:
    s = str(e)
    assert "pydantic" not in s and "errors.pydantic.dev" not in s
    assert "validation error" not in s.lower() and "Traceback" not in s
    assert "\n" not in s


# -- the SPEC example ----------------------------------------------------------------------------
@needs_iso286
def test_spec_example_loads_and_resolves(tmp_path):
    cfg = load(tmp_path, SPEC_EXAMPLE, name="puma.yaml")
    assert cfg.name == "puma560-demo"
    assert (cfg.units.length, cfg.units.angle) == ("mm", "deg")
    mech = cfg.mechanism
    assert mech.kind == "serial" and mech.convention == "dh"
    assert mech.joint_names == ["j1", "j2", "j3", "j4", "j5", "j6"]
    j1, j2, j3 = mech.joints[:3]
    assert j1.alpha == 90 * math.pi / 180 and j1.type == "R"
    assert j2.a == 431.8 and j3.d == 150.05 and j3.alpha == -90 * math.pi / 180
    assert j1.beta == 0.0 and j1.axis is None and j1.point is None
    assert mech.tool.xyz == (0.0, 0.0, 56.25) and mech.tool.rpy == (0.0, 0.0, 0.0)
    assert mech.base is None and mech.home is None

    dh, clr, act, fixed = cfg.tolerances
    assert isinstance(dh, DHTolerance) and dh.joint_list == mech.joint_names
    assert set(dh.params) == {"a", "d", "alpha", "theta"}
    a = dh.params["a"]
    assert isinstance(a, Dist) and a.kind == "normal"
    assert (a.low, a.high) == (-0.05, 0.05) and a.sigma == pytest.approx(0.05 / 3)
    assert dh.params["alpha"].high == pytest.approx(0.01 * DEG, rel=1e-15)

    assert isinstance(clr, ClearanceTolerance) and clr.joint_list == ["j2", "j3"]
    assert clr.fit_obj is not None and clr.fit_obj.nominal_mm == 40
    h, s = clr.hole_dist, clr.shaft_dist
    assert h.kind == "truncnormal" and (h.low, h.high) == pytest.approx((0.0, 0.025))
    assert s.kind == "truncnormal" and (s.low, s.high) == pytest.approx((-0.025, -0.009))
    assert h.sigma == pytest.approx(0.025 / 6)

    assert isinstance(act, ActuationTolerance) and act.joint_list == mech.joint_names
    assert set(act.values) == set(mech.joint_names)
    v = act.values["j4"]
    assert v.kind == "uniform" and v.high == pytest.approx(0.01 * DEG, rel=1e-15)

    assert fixed.joint_list == ["j3"] and fixed.params["a"] == Dist.fixed(0.2)

    traj = cfg.trajectory
    assert isinstance(traj, JointWaypoints) and traj.steps == 50 and traj.dt == 1.0
    assert traj.points[0] == [0.0] * 6
    assert traj.points[1] == pytest.approx([30 * DEG, -20 * DEG, 10 * DEG, 0, 45 * DEG, 0])
    assert traj.n_poses == 51
    assert (cfg.sampling.samples, cfg.sampling.seed, cfg.sampling.method,
            cfg.sampling.batch) == (20000, 7, "random", None)
    assert cfg.model == "exact"
    assert cfg.output.dir == "results/puma560-demo" and cfg.output.cloud.samples == "all"
    assert [c.text for c in cfg.checks] == ["dpos_mm.p99 < 0.8", "drot_rad.max < 0.002"]
    assert cfg.checks[1].limit == 0.002 and cfg.checks[0].op == "<"

    assert cfg.source_path == (tmp_path / "puma.yaml").absolute()
    assert cfg.raw == yaml.safe_load(SPEC_EXAMPLE)
    assert re.fullmatch(r"[0-9a-f]{64}", cfg.config_hash)


def test_spec_example_without_iso286_parts(tmp_path):
    cfg = load(tmp_path, SPEC_NO_FIT)
    clr = cfg.tolerances[1]
    assert clr.fit_obj is None
    assert (clr.hole_dist.low, clr.hole_dist.high) == pytest.approx((0.0, 0.025))
    assert (clr.shaft_dist.low, clr.shaft_dist.high) == pytest.approx((-0.025, -0.009))


def test_hash_is_canonical(tmp_path):
    a = load(tmp_path, SPEC_NO_FIT, name="a.yaml")
    # same data, other formatting and key order
    data = yaml.safe_load(SPEC_NO_FIT)
    reordered = {k: data[k] for k in reversed(list(data))}
    b = load(tmp_path, yaml.safe_dump(reordered, allow_unicode=True), name="b.yaml")
    assert a.config_hash == b.config_hash
    c = load(tmp_path, SPEC_NO_FIT, ["sampling.seed=8"], name="a.yaml")
    assert c.config_hash != a.config_hash
    assert c.raw["sampling"]["seed"] == 8 and a.raw["sampling"]["seed"] == 7


def test_name_defaults_to_stem(tmp_path):
    cfg = load(tmp_path, SCARA, name="scara-demo.yaml")
    assert cfg.name == "scara-demo"
    assert "name" not in cfg.raw


def test_validate_config_from_mapping(tmp_path):
    cfg = validate_config(yaml.safe_load(SCARA))
    assert cfg.name == "screwerr" and cfg.source_path is None
    assert cfg.config_hash and cfg.raw["sampling"] == {"samples": 1000}
    with pytest.raises(ConfigError, match=r"^key 'sampling.samples': expected an integer ≥ 1 "
                                          r"or 'auto', got 0$"):
        validate_config({**yaml.safe_load(SCARA), "sampling": {"samples": 0}})
    with pytest.raises(ConfigError, match="expected a mapping of keys at the top"):
        validate_config([1, 2])  # type: ignore[arg-type]


# -- resolution details -----------------------------------------------------------------------------
def test_scara_resolution(tmp_path):
    cfg = load(tmp_path, SCARA)
    mech = cfg.mechanism
    assert mech.joint_names == ["shoulder", "elbow", "quill", "wrist"]
    assert [j.type for j in mech.joints] == ["R", "R", "P", "R"]
    assert mech.joints[1].alpha == pytest.approx(math.pi)
    dh, act = cfg.tolerances
    assert dh.joint_list == ["shoulder", "elbow", "quill", "wrist"]
    assert act.joint_list == ["elbow", "quill"]
    # 0.02 is an angle (deg) for the R joint and a length (mm) for the P joint
    assert act.values["elbow"].high == pytest.approx(0.02 * DEG, rel=1e-15)
    assert act.values["quill"].high == 0.02
    assert act.values["quill"].kind == "normal"
    # P joint waypoints are lengths, R joint waypoints angles
    assert cfg.trajectory.points[1] == pytest.approx([math.pi / 2, -math.pi / 4, 50.0,
                                                      10 * DEG])
    assert cfg.trajectory.steps is None and cfg.trajectory.n_poses == 2


def test_default_units_apply_to_bare_numbers(tmp_path):
    text = SCARA.replace("  length: mm\n  angle: deg\n", "  length: um\n  angle: rad\n")
    cfg = load(tmp_path, text)
    assert cfg.mechanism.joints[0].a == pytest.approx(0.35)
    assert cfg.mechanism.joints[1].alpha == 180.0              # rad, as written
    assert cfg.tolerances[0].params["a"].high == 0.05          # carried its own unit
    assert cfg.tolerances[1].values["quill"].high == pytest.approx(2e-5)
    assert cfg.tolerances[1].values["elbow"].high == 0.02
    assert cfg.trajectory.points[1][2] == pytest.approx(0.05)


def test_units_aliases(tmp_path):
    cfg = load(tmp_path, SCARA.replace("  length: mm\n", "  length: µm\n"))
    assert cfg.units.length == "um"


def test_poe_resolution(tmp_path):
    cfg = load(tmp_path, POE)
    j1, j2, j3, j4 = cfg.mechanism.joints
    assert [j.name for j in (j1, j2, j3, j4)] == ["j1", "j2", "j3", "j4"]
    assert j1.axis == (0.0, 0.0, 1.0) and j1.point == (0.0, 0.0, 0.0)
    # s x s0 / |s|^2: the point of the axis closest to the origin, with s0 = p x s
    assert j2.axis == (1.0, 0.0, 0.0) and j2.point == pytest.approx((0.0, 0.0, -640.0))
    p, s = j2.point, j2.axis
    assert [p[1] * s[2] - p[2] * s[1], p[2] * s[0] - p[0] * s[2],
            p[0] * s[1] - p[1] * s[0]] == pytest.approx([0, -640, 0])
    assert j3.type == "P" and j3.axis == (0.0, 0.0, 1.0) and j3.point == (0.0, 0.0, 0.0)
    assert j4.axis == (0.0, 1.0, 0.0) and j4.point == (640.0, 0.0, 920.0)
    assert cfg.mechanism.home.xyz == (640.0, 149.0, 920.0)
    tw = cfg.tolerances[0]
    assert isinstance(tw, TwistTolerance) and tw.joint_list == ["j2"]
    assert tw.params["wx"].high == 30 / 3600 * math.pi / 180
    assert tw.params["vy"] == Dist.normal(0.0, 0.005)
    traj = cfg.trajectory
    assert isinstance(traj, JointLinear)
    assert traj.start == [0.0, 0.0, 10.0, 0.0]
    assert traj.velocity == pytest.approx([10 * DEG, 0.0, 5.0, DEG])
    assert (traj.duration, traj.rate) == (2.0, 100.0)


def test_poe_screw_normalised(tmp_path):
    text = POE.replace("{screw: [1, 0, 0, 0, -640, 0]}", "{screw: [0, 2, 0, 1280, 0, 0]}")
    j2 = load(tmp_path, text).mechanism.joints[1]
    assert j2.axis == (0.0, 1.0, 0.0) and j2.point == pytest.approx((0.0, 0.0, -640.0))


def test_local_poe_defaults(tmp_path):
    text = """\
mechanism:
  kind: serial
  convention: local-poe
  joints:
    - {frame: {xyz: [0, 0, 100]}}
    - {frame: {xyz: [200, 0, 0], rpy: [90, 0, 0]}, axis: [0, 3, 0], point: [10, 0, 0]}
    - {type: P}
trajectory: {kind: joint-waypoints, points: [[0, 0, 0]]}
"""
    j1, j2, j3 = load(tmp_path, text).mechanism.joints
    assert j1.axis == (0.0, 0.0, 1.0) and j1.point == (0.0, 0.0, 0.0)
    assert j1.frame.xyz == (0.0, 0.0, 100.0) and j1.frame.rpy == (0.0, 0.0, 0.0)
    assert j2.axis == (0.0, 1.0, 0.0) and j2.point == (10.0, 0.0, 0.0)
    assert j2.frame.rpy == pytest.approx((math.pi / 2, 0.0, 0.0))
    assert j3.frame.xyz == (0.0, 0.0, 0.0) and j3.axis == (0.0, 0.0, 1.0)


def test_twist_allowed_with_every_convention(tmp_path):
    entry = "  - {source: twist, params: {vz: '±0.01 mm'}}\n"
    cfg = load(tmp_path, SCARA.replace("tolerances:\n", "tolerances:\n" + entry))
    assert cfg.tolerances[0].joint_list == ["shoulder", "elbow", "quill", "wrist"]


def test_empty_and_missing_tolerances(tmp_path):
    base = SCARA[: SCARA.index("tolerances:")] + SCARA[SCARA.index("trajectory:"):]
    assert load(tmp_path, base).tolerances == []
    assert load(tmp_path, base + "tolerances: []\n").tolerances == []
    assert load(tmp_path, base + "tolerances:\n").tolerances == []
    assert load(tmp_path, base).checks == []


# -- distributions -------------------------------------------------------------------------------------
def _dist(tmp_path, value, distribution=None, param="a"):
    entry = {"source": "dh", "joints": ["shoulder"], "params": {param: value}}
    if distribution is not None:
        entry["distribution"] = distribution
    data = yaml.safe_load(SCARA)
    data["tolerances"] = [entry]
    return load(tmp_path, yaml.safe_dump(data, allow_unicode=True)).tolerances[0].params[param]


def test_distribution_forms(tmp_path):
    d = _dist(tmp_path, "±0.06 mm")
    assert d == Dist("normal", -0.06, 0.06, 0.0, pytest.approx(0.02))      # ±x is 3 sigma
    assert _dist(tmp_path, 0.06) == d
    assert _dist(tmp_path, "0.06") == d
    d = _dist(tmp_path, "±0.06 mm", "truncnormal")
    assert (d.kind, d.low, d.high) == ("truncnormal", -0.06, 0.06)
    assert d.sigma == pytest.approx(0.02)
    d = _dist(tmp_path, "±0.06 mm", "uniform")
    assert (d.kind, d.low, d.high) == ("uniform", -0.06, 0.06)
    d = _dist(tmp_path, {"tol": 0.06, "distribution": "triangular"}, "uniform")
    assert (d.kind, d.low, d.high) == ("triangular", -0.06, 0.06)       # per value wins
    d = _dist(tmp_path, {"sigma": "10 um"})
    assert d == Dist.normal(0.0, 0.01)
    d = _dist(tmp_path, {"sigma": 0.01}, "truncnormal")
    assert (d.kind, d.low, d.high, d.sigma) == ("truncnormal", -0.03, 0.03, 0.01)
    d = _dist(tmp_path, {"tol": 0.05, "sigma": 0.01})
    assert (d.kind, d.low, d.high, d.sigma) == ("normal", -0.05, 0.05, 0.01)
    assert _dist(tmp_path, {"value": 0.2}) == Dist.fixed(0.2)
    assert _dist(tmp_path, {"value": "20 um", "distribution": "fixed"}) == Dist.fixed(0.02)
    assert _dist(tmp_path, 0.2, "fixed") == Dist.fixed(0.2)
    assert _dist(tmp_path, "-0.1 deg", "fixed", param="theta") == Dist.fixed(-0.1 * DEG)


def test_asymmetric_bands(tmp_path):
    d = _dist(tmp_path, "+0.02/-0.05 mm")
    assert (d.low, d.high) == pytest.approx((-0.05, 0.02))
    assert d.mean == pytest.approx(-0.015) and d.sigma == pytest.approx(0.07 / 6)
    d = _dist(tmp_path, {"tol": "-0.05/+0.02", "distribution": "uniform"})
    assert (d.kind, d.low, d.high) == ("uniform", -0.05, 0.02)
    d = _dist(tmp_path, "+30/-10 arcsec", param="alpha")
    assert (d.low, d.high) == pytest.approx((-10 / 3600 * DEG, 30 / 3600 * DEG), rel=1e-15)


@pytest.mark.parametrize("value, distribution, match", [
    ("±0.05", "gauss", r"key 'tolerances.0.distribution', line \d+: unknown distribution "
                       r"'gauss'; expected one of normal, truncnormal, uniform, triangular, "
                       r"fixed"),
    ({"tol": 0.05, "distribution": "unifrom"}, None,
     r"key 'tolerances.0.params.a.distribution', line \d+: unknown distribution 'unifrom'; "
     r"did you mean 'uniform'\? expected one of normal, truncnormal"),
    ({"tol": 0.05, "value": 0.1}, None, r"params.a.value', line \d+: give value: \(a fixed "
                                        r"error\) or tol:/sigma: \(a random one\), not both"),
    ({"tols": 0.05}, None, r"params.a.tols', line \d+: unknown key 'tols'; did you mean "
                           r"'tol'\? expected one of: tol, sigma, value, distribution"),
    ({"tol": 0.05, "distribution": "fixed"}, None, r"distribution 'fixed' takes value:"),
    ("±0.05 mm", "fixed", r"distribution 'fixed' takes one value, not a band"),
    ({"value": 0.1, "distribution": "normal"}, None, r"value: is a fixed error; distribution "
                                                     r"'normal' takes tol: or sigma:"),
    ({"tol": 0.05, "sigma": 0.01}, "uniform", r"params.a.sigma', line \d+: sigma: applies to "
                                              r"normal and truncnormal; a uniform "
                                              r"distribution is set by its band alone: give "
                                              r"tol: \(the half-width; ±√3 sigma"),
    ({"sigma": 0.01}, "uniform", r"params.a.sigma', line \d+: sigma: applies to normal and "
                                 r"truncnormal; a uniform distribution is set by its band "
                                 r"alone: give tol:"),                   # alike, with or without tol
    ({"sigma": 0.01, "distribution": "triangular"}, None,
     r"params.a.sigma', line \d+: sigma: applies to normal and truncnormal; a triangular "
     r"distribution is set by its band alone: give tol: \(the half-width; ±√6 sigma"),
    ({"sigma": "-1 um"}, None, r"params.a.sigma', line \d+: sigma must not be negative"),
    ({}, None, r"expected tol:, sigma: or value:"),
    ([0.05], None, r"expected a tolerance like '±0.05 mm', a number, or a mapping"),
    ("±0.05 deg", None, r"key 'tolerances.0.params.a', line \d+: expected a length like "
                        r"'0.05 mm' \(units: mm, um, m, cm, in\), got '±0.05 deg' \(an angle\)"),
])
def test_distribution_errors(tmp_path, value, distribution, match):
    with pytest.raises(ConfigError, match=match) as info:
        _dist(tmp_path, value, distribution)
    assert_clean(info.value)


# -- overrides --------------------------------------------------------------------------------------
def test_set_samples(tmp_path):
    cfg = load(tmp_path, SPEC_NO_FIT, ["sampling.samples=2000"])
    assert cfg.sampling.samples == 2000 and cfg.sampling.seed == 7
    assert cfg.raw["sampling"]["samples"] == 2000


def test_set_checks_list(tmp_path):
    cfg = load(tmp_path, SPEC_NO_FIT, ['checks=["dpos_mm.max < 0.5"]'])
    assert [c.text for c in cfg.checks] == ["dpos_mm.max < 0.5"]
    assert cfg.checks[0].limit == 0.5


def test_set_various(tmp_path):
    cfg = load(tmp_path, SPEC_NO_FIT, [
        "tolerances.0.params.a=+0.02/-0.05 mm",
        "mechanism.base={xyz: [0, 0, 100]}",
        "output.cloud.samples=100",
        "model=both",
        "sampling.method=sobol",
        "sampling.batch=512",
    ])
    a = cfg.tolerances[0].params["a"]
    assert (a.low, a.high) == pytest.approx((-0.05, 0.02))
    assert cfg.mechanism.base.xyz == (0.0, 0.0, 100.0)
    assert cfg.output.cloud.samples == 100
    assert cfg.model == "both" and cfg.sampling.method == "sobol" and cfg.sampling.batch == 512


def test_set_creates_missing_mappings(tmp_path):
    cfg = load(tmp_path, SCARA, ["output.cloud.samples=10", "name=from-cli"])
    assert cfg.output.cloud.samples == 10 and cfg.name == "from-cli"
    assert cfg.raw["output"] == {"cloud": {"samples": 10}}


def test_set_actuation_value_with_unit(tmp_path):
    cfg = load(tmp_path, SCARA, ["tolerances.1.value=5 um", "tolerances.1.joints=[quill]"])
    assert cfg.tolerances[1].values == {"quill": Dist.from_band(-0.005, 0.005, "normal")}


@pytest.mark.parametrize("override, match", [
    ("sampling.samples", r"bad --set 'sampling.samples': expected KEY=VALUE"),
    ("=3", r"bad --set '=3': expected KEY=VALUE with a dotted KEY"),
    ("a..b=3", r"bad --set 'a..b=3'"),
    ("tolerances.5.joints=all", r"key 'tolerances.5.joints': bad --set "
                                r"'tolerances.5.joints=all': list index 5 is out of range "
                                r"\('tolerances' has 2 entries\)"),
    ("tolerances.first.joints=all", r"'tolerances' is a list; expected an index 0..1, got "
                                    r"'first'"),
    ("sampling.samples.x=1", r"key 'sampling.samples.x': bad --set 'sampling.samples.x=1': "
                             r"'sampling.samples' is 1000, not a mapping or a list"),
    ("checks=[a, b", r"bad --set 'checks=\[a, b': the value is not valid YAML"),
])
def test_bad_set(tmp_path, override, match):
    e = error(tmp_path, SCARA, [override])
    assert re.search(match, str(e)), str(e)
    assert str(e).startswith(str(tmp_path / "c.yaml"))
    assert_clean(e)


def test_set_value_errors_name_the_override(tmp_path):
    e = error(tmp_path, SCARA, ["sampling.samples=many"])
    assert e.path == "sampling.samples" and e.line is None
    assert str(e).endswith("expected an integer ≥ 1 or 'auto', got 'many' (from --set "
                           "sampling.samples=many)")


# -- error messages: keys -------------------------------------------------------------------------------
def test_unknown_top_level_key(tmp_path):
    text = SCARA.replace("tolerances:", "tolerence:")
    e = error(tmp_path, text)
    assert e.path == "tolerence" and e.line == line_of(text, "tolerence:")
    assert str(e) == (f"{tmp_path / 'c.yaml'}, key 'tolerence', line {e.line}: unknown key "
                      f"'tolerence'; did you mean 'tolerances'? expected one of: name, units, "
                      f"mechanism, tolerances, trajectory, sampling, model, output, execution, checks, "
                      f"spec, loads, compliance, sweep")


@pytest.mark.parametrize("old, new, path, match", [
    ("  samples: 1000", "  sample: 1000", "sampling.sample",
     r"unknown key 'sample'; did you mean 'samples'\? expected one of: samples, seed, method, "
     r"batch"),
    ("  convention: dh", "  convetion: dh", "mechanism.convetion",
     r"unknown key 'convetion'; did you mean 'convention'\?"),
    ("      alpha: 180", "      alpah: 180", "mechanism.joints.1.alpah",
     r"unknown key 'alpah'; did you mean 'alpha'\? expected one of: name, type, theta, d, a, "
     r"alpha, beta"),
    ('      theta: "±0.01 deg"', '      theat: "±0.01 deg"', "tolerances.0.params.theat",
     r"unknown key 'theat'; did you mean 'theta'\? expected one of: theta, d, a, alpha, beta"),
    ("    joints: [elbow, quill]", "    joint: [elbow, quill]", "tolerances.1.joint",
     r"unknown key 'joint'; did you mean 'joints'\?"),
    ("  length: mm", "  lenght: mm", "units.lenght",
     r"unknown key 'lenght'; did you mean 'length'\? expected one of: length, angle"),
    ("  points:", "  point:", "trajectory.point", r"unknown key 'point'; did you mean "
                                                  r"'points'\?"),
    ("      a: 350", "      xyz: 350", "mechanism.joints.0.xyz",
     r"unknown key 'xyz'; expected one of: name, type, theta"),
])
def test_unknown_keys_at_depth(tmp_path, old, new, path, match):
    text = replace_line(SCARA, old, new)
    e = error(tmp_path, text)
    assert e.path == path
    assert e.line == line_of(text, new.strip())
    assert re.search(match, e.message), e.message
    assert f"key '{path}', line {e.line}: " in str(e)
    assert_clean(e)


def test_key_of_another_convention(tmp_path):
    text = SCARA.replace("    - name: wrist\n", "    - name: wrist\n      screw: [0, 0, 1, 0, 0, 0]\n")
    e = error(tmp_path, text)
    assert e.path == "mechanism.joints.3.screw" and e.line == line_of(text, "screw:")
    assert e.message.startswith("key 'screw' is not used with convention 'dh'; expected "
                                "theta, d, a, alpha, beta")
    e = error(tmp_path, POE.replace("{type: P, axis: [0, 0, 2]}", "{type: P, d: 3}"))
    assert e.path == "mechanism.joints.2.d"
    assert "key 'd' is not used with convention 'poe'; expected screw, axis, point" in str(e)


def test_missing_required_keys(tmp_path):
    text = SCARA.replace("  convention: dh\n", "")
    e = error(tmp_path, text)
    assert e.path == "mechanism.convention" and e.line == line_of(text, "mechanism:")
    assert "missing required key 'convention'" in str(e)
    e = error(tmp_path, SCARA[: SCARA.index("trajectory:")])
    assert e.path == "trajectory" and "missing required key 'trajectory'" in str(e)
    e = error(tmp_path, SCARA.replace("    value: 0.02\n", ""))
    assert e.path == "tolerances.1.value" and "missing required key 'value'" in str(e)


# -- error messages: values -------------------------------------------------------------------------------
def test_wrong_type(tmp_path):
    text = SCARA.replace("samples: 1000", 'samples: "many"')
    e = error(tmp_path, text)
    assert (e.path, e.line) == ("sampling.samples", line_of(text, "samples:"))
    assert e.message == "expected an integer ≥ 1 or 'auto', got 'many'"
    for bad, shown in (("0", "0"), ("2.5", "2.5"), ("true", r"True \(a yes/no value\)")):
        e = error(tmp_path, SCARA.replace("samples: 1000", f"samples: {bad}"))
        assert re.fullmatch(r"expected an integer ≥ 1 or 'auto', got " + shown, e.message)
    assert load(tmp_path, SCARA.replace("samples: 1000", "samples: 1e4")).sampling.samples \
        == 10000


def test_unit_mismatch_message_and_line(tmp_path):
    text = SCARA.replace('      a: "±0.05 mm"', '      a: "0.1 deg"')
    e = error(tmp_path, text, name="puma.yaml")
    line = line_of(text, '"0.1 deg"')
    assert str(e) == (f"{tmp_path / 'puma.yaml'}, key 'tolerances.0.params.a', line {line}: "
                      f"expected a length like '0.05 mm' (units: mm, um, m, cm, in), got "
                      f"'0.1 deg' (an angle)")
    text = SCARA.replace("      a: 350", "      a: 350 deg")
    e = error(tmp_path, text)
    assert (e.path, e.line) == ("mechanism.joints.0.a", line_of(text, "350 deg"))
    assert "got '350 deg' (an angle)" in e.message


def test_negative_tolerance(tmp_path):
    text = SCARA.replace('      a: "±0.05 mm"', '      a: "-0.05 mm"')
    e = error(tmp_path, text)
    assert (e.path, e.line) == ("tolerances.0.params.a", line_of(text, '"-0.05 mm"'))
    assert e.message == "a tolerance must not be negative, got '-0.05 mm'"


@needs_iso286
def test_impossible_fit(tmp_path):
    from screwerr.errors import FitError
    from screwerr.maths.iso286 import parse_fit
    with pytest.raises(FitError) as fit_error:
        parse_fit("40 H7/q6")
    text = SPEC_EXAMPLE.replace('fit: "40 H7/g6"', 'fit: "40 H7/q6"')
    e = error(tmp_path, text)
    assert (e.path, e.line) == ("tolerances.1.fit", line_of(text, "40 H7/q6"))
    assert str(fit_error.value) in e.message
    assert_clean(e)


@needs_iso286
def test_fit_clearance_ranges(tmp_path):
    text = SPEC_EXAMPLE.replace('fit: "40 H7/g6"', 'fit: "40 H7/g6", distribution: uniform')
    clr = load(tmp_path, text).tolerances[1]
    assert clr.hole_dist.kind == "uniform" and clr.shaft_dist.kind == "uniform"
    fit = clr.fit_obj
    assert clr.hole_dist.high == pytest.approx(fit.hole_ES_um / 1000)
    assert clr.shaft_dist.low == pytest.approx(fit.shaft_ei_um / 1000)


def test_unknown_joint_name(tmp_path):
    text = SCARA.replace("joints: [elbow, quill]", "joints: [elbow, quil]")
    e = error(tmp_path, text)
    assert (e.path, e.line) == ("tolerances.1.joints.1", line_of(text, "quil]"))
    assert e.message == ("unknown joint 'quil'; did you mean 'quill'? expected one of "
                         "shoulder, elbow, quill, wrist")
    e = error(tmp_path, SPEC_NO_FIT.replace("joints: [j2, j3]", "joints: [j2, j7]"))
    assert e.path == "tolerances.1.joints.1"
    assert e.message == "unknown joint 'j7'; expected one of j1, j2, j3, j4, j5, j6"
    e = error(tmp_path, SCARA.replace("joints: [elbow, quill]", "joints: [elbow, elbow]"))
    assert e.path == "tolerances.1.joints.1" and "listed twice" in e.message
    e = error(tmp_path, SCARA.replace("joints: [elbow, quill]", "joints: 3"))
    assert "expected 'all' or a list of joint names" in e.message


def test_trajectory_wrong_joint_count(tmp_path):
    text = SPEC_NO_FIT.replace("[30, -20, 10, 0, 45, 0]", "[30, -20, 10, 0, 45]")
    e = error(tmp_path, text)
    assert (e.path, e.line) == ("trajectory.points.1", line_of(text, "points:"))
    assert e.message == "expected 6 joint values (j1, …, j6), got 5"
    text = SCARA.replace("    - [90, -45, 50, 10]", "    - [90, -45, 50]")
    e = error(tmp_path, text)
    assert (e.path, e.line) == ("trajectory.points.1", line_of(text, "[90, -45, 50]"))
    assert e.message == "expected 4 joint values (shoulder, …, wrist), got 3"
    e = error(tmp_path, POE.replace('velocity: ["10 deg/s", 0, "5 mm/s", 1]', "velocity: [1, 2]"))
    assert e.path == "trajectory.velocity"
    assert e.message == "expected 4 joint values (j1, …, j4), got 2"


def test_trajectory_value_units(tmp_path):
    text = SCARA.replace("    - [90, -45, 50, 10]", '    - [90, -45, "50 deg", 10]')
    e = error(tmp_path, text)
    assert e.path == "trajectory.points.1.2"
    assert "expected a length like '0.05 mm'" in e.message and "(an angle)" in e.message
    e = error(tmp_path, POE.replace('"5 mm/s"', '"5 mm"'))
    assert e.path == "trajectory.velocity.2"
    assert e.message.startswith("expected a speed like '5 mm/s'")
    e = error(tmp_path, POE.replace('duration: "2 s"', "duration: 0"))
    assert e.path == "trajectory.duration" and "expected a time > 0" in e.message
    e = error(tmp_path, POE.replace("rate: 100", "rate: fast"))
    assert e.path == "trajectory.rate" and "expected a rate > 0 in Hz" in e.message
    assert load(tmp_path, POE.replace("rate: 100", "rate: 1 kHz")).trajectory.rate == 1000.0


def test_waypoints_dt_and_steps(tmp_path):
    text = SCARA.replace("  kind: joint-waypoints\n",
                         "  kind: joint-waypoints\n  steps: 10\n  dt: 100 ms\n")
    traj = load(tmp_path, text).trajectory
    assert traj.steps == 10 and traj.dt == 0.1 and traj.n_poses == 11
    e = error(tmp_path, text.replace("steps: 10", "steps: 0"))
    assert e.path == "trajectory.steps" and e.message == "expected an integer ≥ 1, got 0"


def test_file_trajectory(tmp_path):
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "traj.csv").write_text("t_s,shoulder,elbow,quill,wrist\n")
    traj_block = SCARA[SCARA.index("trajectory:"):SCARA.index("sampling:")]
    text = SCARA.replace(traj_block, "trajectory:\n  kind: file\n  path: data/traj.csv\n")
    traj = load(tmp_path, text).trajectory
    assert isinstance(traj, FileTrajectory)
    assert traj.path == (tmp_path / "data" / "traj.csv").absolute() and traj.path.is_absolute()
    assert traj.columns is None and traj.time_column is None
    t2 = load(tmp_path, text, ["trajectory.columns=[a, b, c, d]",
                               "trajectory.time_column=time"]).trajectory
    assert t2.columns == ["a", "b", "c", "d"] and t2.time_column == "time"
    e = error(tmp_path, text, ["trajectory.columns=[a, b]"])
    assert e.path == "trajectory.columns" and "expected 4 column names" in e.message


def test_missing_trajectory_file(tmp_path):
    traj_block = SCARA[SCARA.index("trajectory:"):SCARA.index("sampling:")]
    text = SCARA.replace(traj_block, "trajectory:\n  kind: file\n  path: nope/traj.csv\n")
    e = error(tmp_path, text)
    assert (e.path, e.line) == ("trajectory.path", line_of(text, "path:"))
    assert e.message == f"file not found: {tmp_path / 'nope' / 'traj.csv'}"
    (tmp_path / "adir").mkdir()
    e = error(tmp_path, text.replace("nope/traj.csv", "adir"))
    assert e.message == f"not a file: {tmp_path / 'adir'}"


@pytest.mark.parametrize("kind", ["delta", "gough-stewart", "rupu", "spherical2"])
def test_parallel_kind_with_serial_keys(tmp_path, kind):
    # a parallel kind takes its own geometry keys: the serial ones are unknown there
    text = SCARA.replace("  kind: serial", f"  kind: {kind}")
    e = error(tmp_path, text)
    assert (e.path, e.line) == ("mechanism.convention", line_of(text, "convention:"))
    assert e.message.startswith("unknown key 'convention'")


def test_unknown_mechanism_kind(tmp_path):
    e = error(tmp_path, SCARA.replace("  kind: serial", "  kind: seriall"))
    assert e.path == "mechanism.kind"
    assert e.message == ("unknown mechanism kind 'seriall'; did you mean 'serial'? expected "
                         "one of serial, delta, gough-stewart, rupu, spherical2, parallel")
    e = error(tmp_path, SCARA.replace("  kind: serial\n", ""))
    assert e.path == "mechanism" and "missing key 'kind'" in e.message


@pytest.mark.parametrize("kind", ["cartesian-grid", "cartesian-path"])
def test_cartesian_trajectories_not_supported(tmp_path, kind):
    e = error(tmp_path, SCARA.replace("kind: joint-waypoints", f"kind: {kind}"))
    assert e.path == "trajectory.kind"
    assert e.message.startswith(f"trajectory kind '{kind}' is not supported yet for serial "
                                f"mechanisms")


def test_bad_tolerance_source(tmp_path):
    e = error(tmp_path, SCARA.replace("  - source: actuation", "  - source: actuaton"))
    assert e.path == "tolerances.1.source"
    assert e.message == ("unknown source 'actuaton'; did you mean 'actuation'? expected one of "
                         "dh, twist, clearance, actuation")
    e = error(tmp_path, SCARA.replace("  - source: actuation", "  - source: ball-clearance"))
    assert "source 'ball-clearance' is for parallel mechanisms" in e.message
    e = error(tmp_path, SCARA.replace("  - source: actuation\n", "  - \n"))
    assert e.path == "tolerances.1" or e.path.startswith("tolerances.1")


def test_dh_tolerance_needs_dh_convention(tmp_path):
    text = POE.replace("source: twist, joints: [j2], params: {wx: \"30 arcsec\", "
                       "vy: {sigma: \"5 um\"}}", "source: dh, params: {a: 0.1}")
    e = error(tmp_path, text)
    assert e.path == "tolerances.0.source"
    assert e.message == ("source 'dh' applies to conventions dh and mdh; this mechanism uses "
                         "'poe' (use source: twist)")


def test_twist_params(tmp_path):
    e = error(tmp_path, POE.replace("wx: ", "wxx: "))
    assert e.path == "tolerances.0.params.wxx" and "did you mean 'wx'?" in e.message
    e = error(tmp_path, POE.replace('wx: "30 arcsec"', 'wx: "30 um"'))
    assert "expected an angle like '0.1 deg'" in e.message and "(a length)" in e.message
    e = error(tmp_path, POE.replace('params: {wx: "30 arcsec", vy: {sigma: "5 um"}}',
                                    "params: {}"))
    assert e.path == "tolerances.0.params" and "expected a mapping of twist parameters" in str(e)


# -- clearance forms -----------------------------------------------------------------------------------
def _clearance(tmp_path, entry: str, text: str = SCARA):
    return text.replace("tolerances:\n", "tolerances:\n  - " + entry + "\n")


def test_clearance_explicit_and_value(tmp_path):
    cfg = load(tmp_path, _clearance(tmp_path, "{source: clearance, joints: all, hole: "
                                              "{ES: 0.025, EI: 0}, shaft: {es: '-9 um', "
                                              "ei: '-25 um'}, distribution: normal}"))
    clr = cfg.tolerances[0]
    assert clr.joint_list == ["shoulder", "elbow", "wrist"]      # all revolute joints
    assert clr.hole_dist == Dist.from_band(0.0, 0.025, "normal")
    assert clr.shaft_dist == Dist.from_band(-0.025, -0.009, "normal")
    assert clr.fit_obj is None
    cfg = load(tmp_path, _clearance(tmp_path, "{source: clearance, joints: [elbow], value: 10 um}"))
    clr = cfg.tolerances[0]
    assert clr.hole_dist == Dist.fixed(0.01) and clr.shaft_dist == Dist.fixed(0.0)


@pytest.mark.parametrize("entry, path, match", [
    ("{source: clearance, joints: [elbow, quill], value: 0.01}", "tolerances.0.joints.1",
     r"^clearance applies to revolute joints; joint 'quill' is prismatic$"),
    ("{source: clearance, joints: [elbow]}", "tolerances.0",
     r"clearance needs one of fit: \(e.g. '40 H7/g6'\), hole: and shaft:"),
    ("{source: clearance, value: 0.01, hole: {ES: 0.02, EI: 0}}", "tolerances.0.value",
     r"give only one of fit:, hole:/shaft: or value:"),
    ("{source: clearance, hole: {ES: 0.02, EI: 0}}", "tolerances.0.shaft",
     r"hole: and shaft: go together; shaft: is missing"),
    ("{source: clearance, hole: {ES: 0, EI: 0.02}, shaft: {es: 0, ei: 0}}",
     "tolerances.0.hole.ES", r"the upper deviation ES \(0 um\) is below the lower EI \(20 um\)"),
    ("{source: clearance, hole: {es: 0.02, EI: 0}, shaft: {es: 0, ei: 0}}",
     "tolerances.0.hole.es", r"unknown key 'es'; did you mean 'ES'\? expected one of: ES, EI"),
    ("{source: clearance, value: -0.01}", "tolerances.0.value",
     r"expected a length ≥ 0, got -0.01"),
    ("{source: clearance, value: 0.01, distribution: normal}", "tolerances.0.distribution",
     r"value: is a fixed clearance"),
    ("{source: clearance, hole: {ES: 0.02, EI: 0}, shaft: {es: 0, ei: 0}, "
     "distribution: fixed}", "tolerances.0.distribution",
     r"distribution 'fixed' does not apply to sampled hole and pin sizes"),
])
def test_clearance_errors(tmp_path, entry, path, match):
    text = _clearance(tmp_path, entry)
    e = error(tmp_path, text)
    assert e.path == path
    assert re.search(match, e.message), e.message
    assert e.line == line_of(text, "source: clearance")


# -- actuation ----------------------------------------------------------------------------------------
def test_actuation_per_joint_units(tmp_path):
    e = error(tmp_path, SCARA.replace("    value: 0.02", '    value: "±0.01 deg"'))
    assert e.path == "tolerances.1.value"
    assert e.message.startswith("for prismatic joint 'quill': expected a length like")
    cfg = load(tmp_path, SCARA.replace("    value: 0.02",
                                       "    value: {sigma: 0.01}\n    distribution: truncnormal"))
    v = cfg.tolerances[1].values
    assert v["quill"] == Dist.from_band(-0.03, 0.03, "truncnormal", sigma=0.01)
    assert v["elbow"].sigma == pytest.approx(0.01 * DEG, rel=1e-15)
    e = error(tmp_path, SCARA.replace("    value: 0.02", "    value: {sigam: 0.01}"))
    assert e.path == "tolerances.1.value.sigam" and "did you mean 'sigma'?" in e.message


# -- mechanism checks ------------------------------------------------------------------------------------
def test_joint_names(tmp_path):
    e = error(tmp_path, SCARA.replace("- name: elbow", "- name: shoulder"))
    assert e.path == "mechanism.joints.1.name"
    assert "joint name 'shoulder' is used twice" in e.message
    e = error(tmp_path, SCARA.replace("- name: elbow", "- name: el bow"))
    assert "a joint name takes letters, digits" in e.message
    e = error(tmp_path, SCARA.replace("  joints:\n", "  joints: []\n  _x:\n"))
    assert e.path == "mechanism._x"
    text = SCARA[: SCARA.index("  joints:")] + "  joints: []\n" + SCARA[SCARA.index("tolerances:"):]
    e = error(tmp_path, text)
    assert e.path == "mechanism.joints" and "at least one joint" in e.message


def test_joint_type(tmp_path):
    e = error(tmp_path, SCARA.replace("      type: P", "      type: X"))
    assert e.path == "mechanism.joints.2.type"
    assert e.message == "expected one of R, P, got 'X'"


@pytest.mark.parametrize("old, new, path, match", [
    ("{screw: [1, 0, 0, 0, -640, 0]}", "{screw: [1, 0, 0, 5, -640, 0]}",
     "mechanism.joints.1.screw", r"the screw of revolute joint 'j2' has pitch 5 mm/rad"),
    ("{screw: [1, 0, 0, 0, -640, 0]}", "{screw: [0, 0, 0, 0, -640, 0]}",
     "mechanism.joints.1.screw", r"the direction of the screw of joint 'j2' must not be zero"),
    ("{screw: [1, 0, 0, 0, -640, 0]}", "{screw: [1, 0, 0, 0]}",
     "mechanism.joints.1.screw", r"expected a screw of 6 values"),
    ("{screw: [1, 0, 0, 0, -640, 0]}", "{axis: [1, 0, 0]}",
     "mechanism.joints.1", r"revolute joint 'j2' needs screw: .* or axis: \[x, y, z\] and "
                           r"point:"),
    ("{screw: [1, 0, 0, 0, -640, 0]}", "{screw: [1, 0, 0, 0, -640, 0], axis: [1, 0, 0]}",
     "mechanism.joints.1.axis", r"give screw: or axis: and point: for joint 'j2', not both"),
    ("{type: P, axis: [0, 0, 2]}", "{type: P, axis: [0, 0, 2], point: [1, 2, 3]}",
     "mechanism.joints.2.point", r"point: is not used for prismatic joint 'j3'"),
    ("{type: P, axis: [0, 0, 2]}", "{type: P, axis: [0, 0, 0]}",
     "mechanism.joints.2.axis", r"the axis must not be zero"),
    ("{type: P, axis: [0, 0, 2]}", "{type: P}",
     "mechanism.joints.2", r"prismatic joint 'j3' needs axis:"),
    ("  home: {xyz: [640, 149, 920], rpy: [0, 0, 0]}\n", "",
     "mechanism.home", r"convention 'poe' needs home:"),
    ("{axis: [0, 1, 0], point: [640, 0, 920]}", "{axis: [0, 1, 0], point: [640, 0, '1 deg']}",
     "mechanism.joints.3.point.2", r"expected a length like '0.05 mm'.*got '1 deg' \(an angle\)"),
])
def test_poe_joint_errors(tmp_path, old, new, path, match):
    e = error(tmp_path, POE.replace(old, new))
    assert e.path == path
    assert re.search(match, e.message), e.message
    assert e.line is not None


def test_home_only_for_poe(tmp_path):
    e = error(tmp_path, SCARA.replace("  convention: dh\n", "  convention: dh\n  home: {}\n"))
    assert e.path == "mechanism.home" and "home: is used with convention 'poe' only" in e.message


def test_placement_errors(tmp_path):
    e = error(tmp_path, SPEC_NO_FIT.replace("tool: {xyz: [0, 0, 56.25], rpy: [0, 0, 0]}",
                                            "tool: {xyz: [0, 56.25], rpy: [0, 0, 0]}"))
    assert e.path == "mechanism.tool.xyz" and e.message == "expected 3 lengths [x, y, z], got 2 values"
    e = error(tmp_path, SPEC_NO_FIT.replace("tool: {xyz: [0, 0, 56.25], rpy: [0, 0, 0]}",
                                            "tool: [0, 0, 56.25]"))
    assert e.path == "mechanism.tool" and "expected a mapping of keys (xyz, rpy)" in e.message


def test_literal_errors(tmp_path):
    e = error(tmp_path, SCARA + "model: exactt\n")
    assert e.path == "model" and e.line == line_of(SCARA + "model: exactt\n", "model:")
    assert e.message == "expected one of exact, linear, both, got 'exactt'; did you mean 'exact'?"
    e = error(tmp_path, SCARA.replace("  samples: 1000", "  samples: 1000\n  method: qmc"))
    assert e.path == "sampling.method" and "expected one of random, lhs, sobol" in e.message
    e = error(tmp_path, SCARA.replace("  convention: dh", "  convention: DH"))
    assert "did you mean 'dh'?" in e.message


def test_checks_errors(tmp_path):
    text = SCARA + "checks:\n  - dpos_mm.p99 < 0.8\n  - dpos.max < 1\n"
    e = error(tmp_path, text)
    assert (e.path, e.line) == ("checks.1", line_of(text, "dpos.max"))
    assert "unknown column 'dpos'; did you mean 'dpos_mm'?" in e.message
    e = error(tmp_path, SCARA + "checks: dpos_mm.p99 < 0.8\n")
    assert e.path == "checks" and "expected a list of checks" in e.message
    cfg = load(tmp_path, SCARA + "checks:\n  - dpos_mm_lin.p99 < 0.8\n")
    assert cfg.checks[0].column == "dpos_mm_lin"


def test_output_and_sampling(tmp_path):
    cfg = load(tmp_path, SCARA.replace("  samples: 1000\n", "  samples: 5\n  seed: 3\n  batch: 2\n")
               + "output:\n  cloud: {samples: 0}\n")
    assert (cfg.sampling.samples, cfg.sampling.seed, cfg.sampling.batch) == (5, 3, 2)
    assert cfg.output.cloud.samples == 0 and cfg.output.dir is None
    e = error(tmp_path, SCARA + "output:\n  cloud: {samples: some}\n")
    assert e.path == "output.cloud.samples"
    assert e.message == "expected 'all' or an integer ≥ 0, got 'some'"
    e = error(tmp_path, SCARA.replace("  samples: 1000", "  samples: 1000\n  seed: -1"))
    assert e.message == "expected an integer ≥ 0, got -1"
    e = error(tmp_path, "name: a/b\n" + SCARA)
    assert e.path == "name" and "directory name" in e.message


def test_several_problems_in_one_paragraph(tmp_path):
    text = SCARA.replace("samples: 1000", "samples: many").replace(
        "joints: [elbow, quill]", "joints: [elbow, quil]") + "model: fast\n"
    e = error(tmp_path, text)
    s = str(e)
    assert e.path == "tolerances.1.joints.1"
    assert "Also: key 'sampling.samples', line" in s and "key 'model', line" in s
    assert_clean(e)


# -- files --------------------------------------------------------------------------------------------
def test_missing_config_file(tmp_path):
    p = tmp_path / "nope.yaml"
    with pytest.raises(ConfigError, match=r"nope.yaml: config file not found: .*nope.yaml$") as info:
        load_config(p)
    assert info.value.file == str(p)
    with pytest.raises(ConfigError, match="is a directory"):
        load_config(tmp_path)


def test_yaml_syntax_error_has_line(tmp_path):
    text = SCARA.replace("    joints: [elbow, quill]", "    joints: [elbow, quill")
    e = error(tmp_path, text)
    assert e.line is not None and e.line >= line_of(text, "joints: [elbow, quill")
    assert str(e).startswith(f"{tmp_path / 'c.yaml'}, line {e.line}: not valid YAML: ")
    text = SCARA.replace("  angle: deg", "  angle: deg\n bad: indent")
    e = error(tmp_path, text)
    assert e.line == line_of(text, "bad: indent") and "not valid YAML" in e.message
    e = error(tmp_path, "a: [1, 2\nb: 3\n")
    assert "not valid YAML" in str(e) and e.line is not None


def test_empty_or_not_mapping(tmp_path):
    e = error(tmp_path, "")
    assert e.message.startswith("the file is empty")
    e = error(tmp_path, "# only a comment\n")
    assert e.message.startswith("the file is empty")
    e = error(tmp_path, "- 1\n- 2\n")
    assert e.message.startswith("expected a mapping of keys at the top") and "(a list)" in e.message
    e = error(tmp_path, "just text\n")
    assert "got 'just text'" in e.message
    p = tmp_path / "bin.yaml"
    p.write_bytes(b"\xff\xfe\x00bad")
    with pytest.raises(ConfigError, match="not a text file"):
        load_config(p)


def test_duplicate_key(tmp_path):
    text = SCARA.replace("  samples: 1000", "  samples: 1000\n  samples: 2000")
    e = error(tmp_path, text)
    assert e.path == "sampling.samples" and e.line == line_of(text, "samples: 2000")
    assert e.message == f"duplicate key 'samples' (first at line {line_of(text, 'samples: 1000')})"


# -- JSON schema ----------------------------------------------------------------------------------------
def _shipped_configs() -> list[Path]:
    root = Path(__file__).resolve().parents[1]
    return sorted(Path(p) for p in glob.glob(str(root / "configs" / "*.yaml")))


def test_schema_shape():
    schema = config_json_schema()
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    assert schema["type"] == "object" and schema["additionalProperties"] is False
    assert {"mechanism", "trajectory"} <= set(schema["required"])
    assert set(schema["properties"]) == {"name", "units", "mechanism", "tolerances",
                                         "trajectory", "sampling", "model", "output", "execution", "checks",
                                         "spec", "loads", "compliance", "sweep"}


def test_schema_accepts_samples():
    jsonschema = pytest.importorskip("jsonschema")
    schema = config_json_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    validator = jsonschema.Draft202012Validator(schema)
    docs = {"spec": SPEC_EXAMPLE, "spec-no-fit": SPEC_NO_FIT, "scara": SCARA, "poe": POE}
    for path in _shipped_configs():
        docs[str(path)] = path.read_text(encoding="utf-8")
    for name, text in docs.items():
        errors = [e.message for e in validator.iter_errors(yaml.safe_load(text))]
        assert not errors, (name, errors)
    # and it rejects what the loader rejects
    bad = yaml.safe_load(SCARA)
    bad["tolerence"] = []
    assert list(validator.iter_errors(bad))
    bad = yaml.safe_load(SCARA)
    bad["sampling"]["method"] = "qmc"
    assert list(validator.iter_errors(bad))


@pytest.mark.parametrize("path", _shipped_configs(), ids=lambda p: p.name)
def test_shipped_configs_load(path):
    cfg = load_config(path)
    if cfg.mechanism.kind == "serial":
        assert cfg.mechanism.joints and cfg.config_hash
    else:
        mech = cfg.mechanism.model()
        assert mech.limbs and mech.actuators and cfg.config_hash


def test_no_os_dependence_in_paths(tmp_path):
    # a relative config path works and reports the path as given
    cwd = os.getcwd()
    try:
        os.chdir(tmp_path)
        write(tmp_path, SCARA.replace("samples: 1000", "samples: x"), "rel.yaml")
        with pytest.raises(ConfigError, match=r"^rel.yaml, key 'sampling.samples', line \d+: "):
            load_config("rel.yaml")
    finally:
        os.chdir(cwd)
