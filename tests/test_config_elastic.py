"""The ``loads:`` and ``compliance:`` config sections (SPEC.md "Loads and compliance"):
units and defaults, resolution against the mechanism, section properties, and the errors
(key path, line, what was expected; exit 2 from the CLI, no traceback)."""

from __future__ import annotations

import copy
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from screwerr.cli.main import app
from screwerr.config import config_json_schema, load_config, validate_config
from screwerr.config.elastic import Compliance, Loads, resolve_mass
from screwerr.config.schema import Sweep
from screwerr.errors import ConfigError, UnitError
from screwerr.maths import sections
from screwerr.maths.units import DEFAULT_UNITS, parse_quantity
from screwerr.sweep import override_text

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
DEG = math.pi / 180

# a small arm (R R P) in block style, for line numbers
ARM = """\
units: {length: mm, angle: deg}
mechanism:
  kind: serial
  convention: dh
  joints:
    - {name: shoulder, a: 300}
    - {name: elbow, a: 250}
    - {name: quill, type: P}
trajectory:
  kind: joint-waypoints
  points: [[0, 0, 0], [30, 45, 10], [40, 50, 20]]
  dt: 0.1
loads:
  gravity: [0, 0, -9.81]
  payload:
    mass: 5
    cog: [0, 0, 60]
    inertia: [20000, 20000, 8000, 0, 0, 0]
  wrench: {force: [0, 0, -50], torque: [0, 0, 0], frame: tool}
  inertial: true
compliance:
  joints:
    all: "2e8 N*mm/rad"
    quill: "5e4 N/mm"
  beams:
    - links: all
      material: {E: "207 GPa", G: "80 GPa"}
      section: {round: {d: 30}}
"""

# SPEC.md's loads/compliance example on a Gough-Stewart platform (P actuators)
SPEC_LOADS = """\
loads:
  gravity: [0, 0, -9.81]
  payload:
    mass: 5
    cog: [0, 0, 60]
    inertia: [20000, 20000, 8000, 0, 0, 0]
  wrench: {force: [0, 0, -50], torque: [0, 0, 0], frame: tool}
  inertial: true
  links: {}
compliance:
  actuators: {all: "5e4 N/mm"}
  beams:
    - {links: all, material: {E: "207 GPa", G: "80 GPa"},
       section: {round: {d: 30}}}
"""


def write(tmp_path, text, name="c.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def arm(tmp_path, text=ARM, sets=()):
    return load_config(write(tmp_path, text), list(sets))


def error(tmp_path, text=ARM, sets=()) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        arm(tmp_path, text, sets)
    return info.value


def line_of(text: str, needle: str) -> int:
    return next(i for i, ln in enumerate(text.splitlines(), 1) if needle in ln)


def shipped(name: str, sets=()):
    return load_config(CONFIGS / f"{name}.yaml", list(sets))


# -- resolution and units ---------------------------------------------------------------------
def test_the_arm_resolves_into_library_units(tmp_path):
    cfg = arm(tmp_path)
    L, C = cfg.loads, cfg.compliance
    assert L.gravity == (0.0, 0.0, -9810.0)                       # mm/s^2
    assert L.payload.mass == 5.0 and L.payload.mass_dist is None
    assert L.payload.cog == (0.0, 0.0, 60.0)
    np.testing.assert_array_equal(L.payload.inertia_matrix(), np.diag([2e4, 2e4, 8e3]))
    assert L.wrench.force == (0.0, 0.0, -50.0) and L.wrench.frame == "tool"
    assert L.inertial is True and cfg.timed_trajectory_known is True
    assert C.joint_stiffness == {"shoulder": 2e8, "elbow": 2e8, "quill": 5e4}
    assert C.joint_labels == {"shoulder": "compliance.joints.all",
                              "elbow": "compliance.joints.all",
                              "quill": "compliance.joints.quill"}
    assert C.actuator_stiffness == {}
    beam = C.beams[0]
    assert beam.link_list == ["shoulder", "elbow", "quill"] and beam.label == "compliance.beams.0"
    assert list(C.beams_by_link) == ["shoulder", "elbow", "quill"]
    assert beam.E == 207_000.0 and beam.G == 80_000.0                # N/mm^2
    assert beam.A == pytest.approx(math.pi * 30 ** 2 / 4, rel=1e-15)
    assert beam.Iy == beam.Iz == pytest.approx(math.pi * 30 ** 4 / 64, rel=1e-15)
    assert beam.J == pytest.approx(math.pi * 30 ** 4 / 32, rel=1e-15)
    cfg.model_dump(mode="json")                                   # serialisable


def test_the_spec_example_on_a_gough_stewart_platform(tmp_path):
    data = yaml.safe_load((CONFIGS / "gough-stewart.yaml").read_text())
    data.update(yaml.safe_load(SPEC_LOADS))
    data["trajectory"]["dt"] = 0.05
    cfg = validate_config(data, source_path=CONFIGS / "gough-stewart.yaml")
    legs = ["l1", "l2", "l3", "l4", "l5", "l6"]
    assert cfg.compliance.actuator_stiffness == dict.fromkeys(legs, 5e4)
    assert cfg.compliance.actuator_labels == dict.fromkeys(legs, "compliance.actuators.all")
    assert list(cfg.compliance.beams_by_link) == list(cfg.mechanism.model().links) == legs
    assert cfg.loads.link_masses == {} and cfg.loads.payload.mass == 5.0


@pytest.mark.parametrize("kind, bare, text, expected", [
    ("force", 50, "0.05 kN", 50.0),
    ("force", 0.5, "500 mN", 0.5),
    ("mass", 5, "5000 g", 5.0),
    ("torque", 2000, "2 N*m", 2000.0),
    ("torque", 2000, "2 Nm", 2000.0),
    ("torque", 2000, "2 N·m", 2000.0),
    ("modulus", 207, "207000 MPa", 207_000.0),
    ("modulus", 0.07, "70 N/mm²", 70.0),
    ("linear_stiffness", 5e4, "5e7 N/m", 5e4),
    ("linear_stiffness", 5e4, "50 kN/mm", 5e4),
    ("rotational_stiffness", 2e8, "2e5 N*m/rad", 2e8),
    ("rotational_stiffness", 2e8, "2e5 N m/rad", 2e8),
    ("rotational_stiffness", 2e8, "2e5 Nm/rad", 2e8),
    ("rotational_stiffness", 1000.0 * 180 / math.pi, "1 N*m/deg", 1000.0 * 180 / math.pi),
    ("area", 700, "7 cm^2", 700.0),
    ("second_moment", 4e4, "4 cm^4", 4e4),
    ("second_moment", 4e4, "4e4 mm4", 4e4),
    ("acceleration", 9.81, "9810 mm/s^2", 9810.0),
    ("acceleration", 9.80665, "1 g", 9806.65),
    ("inertia", 2e4, "0.02 kg*m^2", 2e4),
    ("inertia", 2e4, "0.02 kg m²", 2e4),
])
def test_units_of_the_new_quantities(kind, bare, text, expected):
    """A bare number takes the SPEC's default (GPa, m/s^2, the rest library units)."""
    default = DEFAULT_UNITS[kind]
    assert parse_quantity(bare, kind, default) == pytest.approx(expected, rel=1e-14)
    assert parse_quantity(text, kind, default) == pytest.approx(expected, rel=1e-14)


@pytest.mark.parametrize("text, kind, says", [
    ("5e4 N/mm", "rotational_stiffness", "(a linear stiffness)"),
    ("2e8 N*mm/rad", "linear_stiffness", "(a rotational stiffness)"),
    ("2 N*mm", "rotational_stiffness", "(a torque (moment))"),
    ("5 MN", "force", "(unknown unit 'MN')"),           # case matters: mN is not MN
    ("3 g", "length", "(a mass)"),
    ("1e30 N", "force", "beyond ±1e9 N"),
])
def test_wrong_units_are_named(text, kind, says):
    with pytest.raises(UnitError, match=re.escape(says)):
        parse_quantity(text, kind, DEFAULT_UNITS[kind])


def test_bare_numbers_and_the_config_length_unit(tmp_path):
    text = (ARM.replace("units: {length: mm, angle: deg}", "units: {length: cm, angle: deg}")
            .replace("cog: [0, 0, 60]", "cog: [0, 0, 6]")
            .replace("section: {round: {d: 30}}", "section: {tube: {d: 4, t: 0.5}}")
            .replace('E: "207 GPa", G: "80 GPa"', "E: 70, nu: 0.25")
            .replace("gravity: [0, 0, -9.81]", "gravity: [0, '-9.81 m/s^2', 0]")
            .replace("torque: [0, 0, 0]", "torque: [1000, 0, 0]")
            .replace('all: "2e8 N*mm/rad"', "all: 2e8").replace('quill: "5e4 N/mm"',
                                                               "quill: 5e4"))
    cfg = arm(tmp_path, text)
    assert cfg.loads.payload.cog == (0.0, 0.0, 60.0)                  # cm -> mm
    assert cfg.loads.gravity == (0.0, -9810.0, 0.0)
    assert cfg.loads.wrench.torque == (1000.0, 0.0, 0.0)              # N*mm
    assert cfg.compliance.joint_stiffness == {"shoulder": 2e8, "elbow": 2e8, "quill": 5e4}
    b = cfg.compliance.beams[0]
    assert b.E == 70_000.0 and b.G == pytest.approx(70_000.0 / 2.5, rel=1e-15)
    ref = sections.tube_section(40.0, 5.0)
    assert (b.A, b.Iy, b.J) == (ref.A, ref.Iy, ref.J)


def test_defaults(tmp_path):
    text = ARM[:ARM.index("loads:")] + "loads: {}\ncompliance: {}\n"
    cfg = arm(tmp_path, text)
    assert cfg.loads.gravity == (0.0, 0.0, -9810.0)                   # [0, 0, -9.81] m/s^2
    assert cfg.loads.payload is None and cfg.loads.wrench is None
    assert cfg.loads.inertial is False and cfg.loads.link_masses == {}
    assert cfg.compliance.joint_stiffness == {} and cfg.compliance.beams_by_link == {}
    cfg = arm(tmp_path, ARM, ["loads.wrench={force: [1, 2, 3]}"])
    assert cfg.loads.wrench.torque == (0.0, 0.0, 0.0) and cfg.loads.wrench.frame == "tool"
    cfg = arm(tmp_path, ARM, ["loads.payload={mass: 2}"])
    assert cfg.loads.payload.cog == (0.0, 0.0, 0.0)
    assert not cfg.loads.payload.inertia_matrix().any()               # a point mass
    without = arm(tmp_path, ARM[:ARM.index("loads:")])
    assert without.loads is None and without.compliance is None


# -- the payload's mass -----------------------------------------------------------------------
@pytest.mark.parametrize("raw, nominal, kind, low, high, sigma", [
    (5, 5.0, None, None, None, None),
    ("5 kg", 5.0, None, None, None, None),
    ("500 g", 0.5, None, None, None, None),
    ({"nominal": 5}, 5.0, None, None, None, None),
    ({"nominal": 5, "distribution": "fixed"}, 5.0, None, None, None, None),
    ("5 ± 0.5 kg", 5.0, "normal", 4.5, 5.5, 0.5 / 3),
    ("5 kg ± 0.5", 5.0, "normal", 4.5, 5.5, 0.5 / 3),
    ("5 kg ± 500 g", 5.0, "normal", 4.5, 5.5, 0.5 / 3),
    ("5 +-0.5", 5.0, "normal", 4.5, 5.5, 0.5 / 3),
    ("5 +0.5/-0.2 kg", 5.0, "normal", 4.8, 5.5, 0.7 / 6),
    ({"nominal": 5, "tol": 0.5, "distribution": "uniform"}, 5.0, "uniform", 4.5, 5.5, None),
    ({"nominal": "5000 g", "tol": "±0.5 kg", "distribution": "truncnormal"}, 5.0,
     "truncnormal", 4.5, 5.5, 0.5 / 3),
    ({"nominal": 5, "sigma": 0.1}, 5.0, "normal", 4.7, 5.3, 0.1),
])
def test_payload_mass_forms(raw, nominal, kind, low, high, sigma):
    m, dist = resolve_mass(raw)
    assert m == pytest.approx(nominal, rel=1e-15)
    if kind is None:
        assert dist is None
        return
    assert dist.kind == kind
    assert (dist.low, dist.high) == pytest.approx((low, high), rel=1e-12)
    if sigma is not None:
        assert dist.sigma == pytest.approx(sigma, rel=1e-12)
    u = np.linspace(0.001, 0.999, 101)
    draws = dist.ppf(u)
    assert draws.min() > 0 and np.all(np.diff(draws) >= 0)
    if kind != "normal":
        assert draws.min() >= low - 1e-12 and draws.max() <= high + 1e-12


def test_a_random_payload_in_a_config(tmp_path):
    cfg = arm(tmp_path, ARM.replace("mass: 5", 'mass: "5 ± 0.5 kg"'))
    pay = cfg.loads.payload
    assert pay.mass == 5.0 and pay.mass_dist.kind == "normal"
    assert pay.mass_dist.region() == pytest.approx((4.5, 5.5))


@pytest.mark.parametrize("raw, says, sub", [
    (-2, "expected a mass ≥ 0, got -2", ""),
    ("5 m", "expected a mass like '5 kg' (units: kg, g), got '5 m' (a length)", ""),
    ("±0.5 kg", "a band alone has no nominal", ""),
    ("1 ± 0.9 kg", "use distribution: truncnormal", ""),
    ({"nominal": 1, "tol": 2, "distribution": "uniform"}, "the mass band reaches -1 kg", ""),
    ({"nominal": 5, "distrib": "uniform"}, "unknown key 'distrib'; did you mean "
                                           "'distribution'?", ".distrib"),
    ({"tol": 0.5}, "a mass mapping needs nominal:", ""),
    ({"nominal": 5, "distribution": "uniform"}, "distribution 'uniform' needs tol: or "
                                                "sigma:", ".distribution"),
    ({"nominal": 5, "tol": "±1 mm"}, "got '±1 mm' (a length)", ".tol"),
    ([5], "expected a mass like 5", ""),
])
def test_bad_payload_masses(tmp_path, raw, says, sub):
    text = ARM.replace("mass: 5", f"mass: {json.dumps(raw, ensure_ascii=False)}")
    e = error(tmp_path, text)
    assert e.path == "loads.payload.mass" + sub and e.line == line_of(text, "mass:")
    assert says in str(e)


# -- inertia ----------------------------------------------------------------------------------
def test_inertia_six_values_or_a_matrix(tmp_path):
    six = arm(tmp_path, ARM.replace("[20000, 20000, 8000, 0, 0, 0]", "[3, 4, 5, 0.5, -0.2, 0.1]"))
    rows = arm(tmp_path, ARM.replace("[20000, 20000, 8000, 0, 0, 0]",
                                     "[[3, 0.5, -0.2], [0.5, 4, 0.1], [-0.2, 0.1, 5]]"))
    expected = np.array([[3, 0.5, -0.2], [0.5, 4, 0.1], [-0.2, 0.1, 5]])
    np.testing.assert_array_equal(six.loads.payload.inertia_matrix(), expected)
    np.testing.assert_array_equal(rows.loads.payload.inertia_matrix(), expected)
    unit = arm(tmp_path, ARM.replace("[20000, 20000, 8000, 0, 0, 0]",
                                     "['0.02 kg*m^2', '0.02 kg*m^2', '80 kg*cm^2', 0, 0, 0]"))
    np.testing.assert_allclose(unit.loads.payload.inertia_matrix(), np.diag([2e4, 2e4, 8e3]),
                               rtol=1e-15)


@pytest.mark.parametrize("value, says, sub", [
    ("[1, 2, 3]", "6 values [ixx, iyy, izz, ixy, ixz, iyz] or a 3 x 3 matrix", ""),
    ("[[1, 2, 0], [0, 1, 0], [0, 0, 1]]", "expected a symmetric inertia matrix", ".1.0"),
    ("[20000, 20000, 8000, 30000, 0, 0]", "must be positive semidefinite", ""),
    ("[20000, 20000, 80000, 0, 0, 0]", "triangle inequality", ""),
    ("[-1, 1, 1, 0, 0, 0]", "must be positive semidefinite", ""),
    ("[1, 1, 1, 0, 0, '1 N']", "got '1 N' (a force)", ".5"),
])
def test_bad_inertias(tmp_path, value, says, sub):
    text = ARM.replace("[20000, 20000, 8000, 0, 0, 0]", value)
    e = error(tmp_path, text)
    assert e.path == "loads.payload.inertia" + sub and says in str(e)


# -- stiffness against the mechanism ------------------------------------------------------------
@pytest.mark.parametrize("joints, path, says", [
    ('{shoulder: "5e4 N/mm"}', "compliance.joints.shoulder",
     "joint 'shoulder' is revolute: expected a rotational stiffness like '2e8 N*mm/rad' "
     "(units: N*mm/rad, N*m/rad, kN*m/rad, N*mm/deg, N*m/deg, N*m/arcmin), got '5e4 N/mm' "
     "(a linear stiffness)"),
    ('{quill: "2e8 N*mm/rad"}', "compliance.joints.quill",
     "joint 'quill' is prismatic: expected a linear stiffness like '5e4 N/mm'"),
    ('{all: "2e8 N*mm/rad"}', "compliance.joints.all",
     "joint 'quill' is prismatic: expected a linear stiffness"),
    ("{elbow: 0}", "compliance.joints.elbow", "a stiffness must be > 0"),
    ('{elbow: "-3 N*m/rad"}', "compliance.joints.elbow", "a stiffness must be > 0"),
    ('{elbow: "3 N"}', "compliance.joints.elbow", "got '3 N' (a force)"),
    ("{elbo: 2e8}", "compliance.joints.elbo", "unknown joint 'elbo'; did you mean 'elbow'?"),
    ("{elbow: [1]}", "compliance.joints.elbow", "expected a stiffness like"),
    ("[1, 2]", "compliance.joints", "expected a mapping of names (or all) to stiffnesses"),
])
def test_joint_stiffness_errors(tmp_path, joints, path, says):
    block = '  joints:\n    all: "2e8 N*mm/rad"\n    quill: "5e4 N/mm"\n'
    assert block in ARM
    text = ARM.replace(block, f"  joints: {joints}\n")
    e = error(tmp_path, text)
    assert e.path == path, str(e)
    assert e.line == line_of(text, f"joints: {joints}")
    assert says in str(e)


def test_a_named_joint_wins_over_all(tmp_path):
    cfg = arm(tmp_path, ARM.replace('quill: "5e4 N/mm"',
                                    'quill: "5e4 N/mm"\n    elbow: "100 N*m/rad"'))
    assert cfg.compliance.joint_stiffness == {"shoulder": 2e8, "elbow": 1e5, "quill": 5e4}
    assert cfg.compliance.joint_labels["elbow"] == "compliance.joints.elbow"


def test_the_hint_for_all_on_a_mixed_mechanism(tmp_path):
    e = error(tmp_path, ARM, ["compliance.joints={all: '2e8 N*mm/rad'}"])
    assert e.path == "compliance.joints.all" and e.line is None
    assert "give it its own entry (quill: '5e4 N/mm', a linear stiffness), which wins over all" \
        in str(e) and "(from --set" in str(e)


def test_actuators_and_joints_by_mechanism_kind(tmp_path):
    e = error(tmp_path, ARM, ["compliance.actuators={all: 1e5}"])
    assert e.path == "compliance.actuators" and "under joints:" in str(e)
    with pytest.raises(ConfigError, match="under actuators:") as info:
        shipped("delta-seed003", ["compliance={joints: {all: 1e8}}"])
    assert info.value.path == "compliance.joints"
    with pytest.raises(ConfigError, match="unknown actuator 'c4'; expected one of c1, c2, c3"):
        shipped("delta-seed003", ["compliance={actuators: {c4: 1e8}}"])
    rupu = shipped("rupu", ["compliance={actuators: {all: '1e8 N*mm/rad', c1.extend: 1e5, "
                            "c2.extend: '100 kN/mm', c3.extend: '1e8 N/m'}}"])
    assert rupu.compliance.actuator_stiffness == {
        "c1.swing": 1e8, "c1.extend": 1e5, "c2.swing": 1e8, "c2.extend": 1e5,
        "c3.swing": 1e8, "c3.extend": 1e5}
    with pytest.raises(ConfigError, match="actuator 'c1.extend' is prismatic"):
        shipped("rupu", ["compliance={actuators: {all: '1e8 N*mm/rad'}}"])


# -- beams and sections -----------------------------------------------------------------------
def test_beams_resolve_their_links(tmp_path):
    text = ARM.replace("      section: {round: {d: 30}}\n", "      section: {round: {d: 30}}\n"
                       "    - links: [elbow]\n      material: {E: 70, G: 26}\n"
                       "      section: {rect: {b: 30, h: 20}}\n")
    cfg = arm(tmp_path, text)
    by = cfg.compliance.beams_by_link
    assert {k: b.label for k, b in by.items()} == {
        "shoulder": "compliance.beams.0", "elbow": "compliance.beams.1",
        "quill": "compliance.beams.0"}
    assert cfg.compliance.beams[0].link_list == ["shoulder", "quill"]
    assert cfg.compliance.beams[1].link_list == ["elbow"]
    assert (by["elbow"].Iy, by["elbow"].Iz) == (30 * 20 ** 3 / 12, 20 * 30 ** 3 / 12)
    delta = shipped("delta-seed003", [
        "compliance={beams: [{links: [c1.rod1, c2.rod1, c3.rod1, c1.rod2, c2.rod2, c3.rod2], "
        "material: {E: 70, G: 26}, section: {tube: {d: 20, t: 1.5}}}, {links: [c1.arm, "
        "c2.arm, c3.arm], material: {E: 207, G: 80}, section: {A: 700, Iy: 4e4, Iz: 4e4, "
        "J: '2 cm^4'}}]}"])
    by = delta.compliance.beams_by_link
    assert list(by) == list(delta.mechanism.model().links)          # mechanism order
    assert by["c2.arm"].J == 2e4 and by["c3.rod2"].label == "compliance.beams.0"


@pytest.mark.parametrize("section, path, says", [
    ("{tube: {d: 30, t: 15}}", "section.tube.t", "expected a wall thinner than the tube's "
                                                 "radius, got t = 15 mm with d/2 = 15 mm"),
    ("{tube: {d: 30, t: 0}}", "section.tube.t", "expected a length > 0, got 0"),
    ("{round: {d: -3}}", "section.round.d", "expected a length > 0, got -3"),
    ("{rect: {b: 30, h: '0 mm'}}", "section.rect.h", "expected a length > 0"),
    ("{rect: {b: 30}}", "section.rect.h", "missing required key 'h'"),
    ("{A: 700, Iy: 4e4}", "section.Iz", "takes A, Iy, Iz and J together; missing Iz, J"),
    ("{A: 700, Iy: 4e4, Iz: 4e4, J: 0}", "section.J", "expected a second moment > 0"),
    ("{A: 700, Iy: 4e4, Iz: 4e4, J: 2e5}", "section.J", "exceeds the polar moment"),
    ("{A: 7000, Iy: 4e4, Iz: 4e4, J: 2e4}", "section.Iy", "is below A^2 / (2 pi)"),
    ("{A: '7 cm', Iy: 4e4, Iz: 4e4, J: 2e4}", "section.A", "got '7 cm' (a length)"),
    ("{round: {d: 30}, rect: {b: 1, h: 2}}", "section.rect", "give one section, got round "
                                                             "and rect"),
    ("{}", "section", "expected a section: {round: {d: 30}}"),
    ("{tubee: {d: 30, t: 2}}", "section.tubee", "unknown key 'tubee'; did you mean 'tube'?"),
])
def test_bad_sections(tmp_path, section, path, says):
    text = ARM.replace("section: {round: {d: 30}}", f"section: {section}")
    e = error(tmp_path, text)
    assert e.path == "compliance.beams.0." + path and says in str(e), str(e)
    assert e.line == line_of(text, "section:")


@pytest.mark.parametrize("old, new, path, says", [
    ("      section: {round: {d: 30}}\n", "", "compliance.beams.0.section",
     "a beam needs section:"),
    ('      material: {E: "207 GPa", G: "80 GPa"}\n', "", "compliance.beams.0.material",
     "a beam needs material:"),
    ('E: "207 GPa", G: "80 GPa"', "E: 0, G: 80", "compliance.beams.0.material.E",
     "expected a modulus > 0, got 0"),
    ('E: "207 GPa", G: "80 GPa"', "E: 207", "compliance.beams.0.material",
     "give one of G: (the shear modulus"),
    ('E: "207 GPa", G: "80 GPa"', "E: 207, G: 80, nu: 0.3", "compliance.beams.0.material.nu",
     "give one of G:"),
    ('E: "207 GPa", G: "80 GPa"', "E: 207, nu: 0.7", "compliance.beams.0.material.nu",
     "Poisson's ratio between -1 and 0.5"),
    ('E: "207 GPa", G: "80 GPa"', "E: '207 N', G: 80", "compliance.beams.0.material.E",
     "expected a modulus like '207 GPa' (units: GPa, MPa, N/mm^2, kPa, Pa), got '207 N' "
     "(a force)"),
    ("    - links: all\n", "    - links: [shoulder, elbw]\n", "compliance.beams.0.links.1",
     "unknown link 'elbw'; did you mean 'elbow'?"),
    ("    - links: all\n", "    - links: [elbow, elbow]\n", "compliance.beams.0.links.1",
     "link 'elbow' is listed twice"),
    ("    - links: all\n", "    - links: []\n", "compliance.beams.0.links",
     "expected 'all' or a list of link names"),
])
def test_bad_beams(tmp_path, old, new, path, says):
    assert old in ARM
    e = error(tmp_path, ARM.replace(old, new))
    assert e.path == path and says in str(e), str(e)


def test_one_beam_per_link(tmp_path):
    twice = ARM + ("    - links: [elbow]\n      material: {E: 70, G: 26}\n"
                   "      section: {round: {d: 10}}\n"
                   "    - links: [elbow]\n      material: {E: 70, G: 26}\n"
                   "      section: {round: {d: 10}}\n")
    e = error(tmp_path, twice)
    assert e.path == "compliance.beams.2.links.0"
    assert "link 'elbow' is already a beam in compliance.beams.1" in str(e)
    e = error(tmp_path, ARM + "    - links: all\n      material: {E: 70, G: 26}\n"
                              "      section: {round: {d: 10}}\n")
    assert e.path == "compliance.beams.1.links" and "already given in compliance.beams.0" in str(e)


def test_no_links_on_the_gearshift():
    with pytest.raises(ConfigError, match="spherical2 mechanism has no links") as info:
        shipped("gearshift", ["compliance={beams: [{links: all, material: {E: 70, G: 26}, "
                              "section: {round: {d: 20}}}]}"])
    assert info.value.path == "compliance.beams"
    with pytest.raises(ConfigError, match="has no links") as info:
        shipped("gearshift", ["loads={links: {all: {mass: 1}}}"])
    assert info.value.path == "loads.links"
    ok = shipped("gearshift", ["compliance={actuators: {all: '2e5 N*m/rad'}}"])
    assert ok.compliance.actuator_stiffness == {"q1": 2e8, "q2": 2e8}


# -- section properties (independent references) ----------------------------------------------
def _rect_torsion_double_series(b: float, h: float, terms: int = 4001) -> float:
    """Prandtl's stress function as a double Fourier sine series on the rectangle:
    grad^2 phi = -2, phi = 0 on the edges, J = 2 int phi dA
    = sum_{m, n odd} 256 b h / (pi^6 m^2 n^2 (m^2 / b^2 + n^2 / h^2))."""
    k = np.arange(1, terms + 1, 2, dtype=float)
    m, n = np.meshgrid(k, k, indexing="ij")
    return float(np.sum(256.0 * b * h / (math.pi ** 6 * m ** 2 * n ** 2
                                         * (m ** 2 / b ** 2 + n ** 2 / h ** 2))))


@pytest.mark.parametrize("b, h", [(1.0, 1.0), (30.0, 20.0), (10.0, 40.0), (100.0, 3.0)])
def test_rectangle_torsion_constant_against_the_double_series(b, h):
    J = sections.rect_torsion_constant(b, h)
    assert J == pytest.approx(_rect_torsion_double_series(b, h), rel=2e-6)
    assert sections.rect_torsion_constant(h, b) == J


@pytest.mark.parametrize("ratio, k", [(1.0, 0.141), (1.5, 0.196), (2.0, 0.229), (3.0, 0.263),
                                      (5.0, 0.291), (10.0, 0.312)])
def test_rectangle_torsion_constant_against_timoshenkos_table(ratio, k):
    """Timoshenko & Goodier, Theory of Elasticity, section 109: J = k a c^3."""
    assert sections.rect_torsion_constant(ratio, 1.0) == pytest.approx(k * ratio, abs=6e-4 * ratio)
    assert sections.rect_torsion_constant(1e4, 1.0) == pytest.approx(1e4 / 3, rel=1e-4)


def test_section_moments_by_integration():
    # rectangle: midpoint rule over the area
    b, h, n = 30.0, 20.0, 600
    y = (np.arange(n) + 0.5) / n * b - b / 2
    z = (np.arange(n) + 0.5) / n * h - h / 2
    Y, Z = np.meshgrid(y, z, indexing="ij")
    dA = (b / n) * (h / n)
    r = sections.rect_section(b, h)
    assert r.A == pytest.approx(dA * Y.size, rel=1e-12)
    assert r.Iy == pytest.approx(np.sum(Z ** 2) * dA, rel=1e-5)
    assert r.Iz == pytest.approx(np.sum(Y ** 2) * dA, rel=1e-5)
    # round and tube: rings of the polar integral, and a tube as a bar less its bore
    d, t = 40.0, 3.0
    rr = (np.arange(20000) + 0.5) / 20000 * d / 2
    dr = d / 2 / 20000
    ring = 2 * math.pi * rr * dr
    full = sections.round_section(d)
    assert full.A == pytest.approx(ring.sum(), rel=1e-8)
    assert full.J == pytest.approx(np.sum(rr ** 2 * ring), rel=1e-8)
    assert full.Iy == pytest.approx(np.sum(rr ** 2 * ring) / 2, rel=1e-8)
    tube, bore = sections.tube_section(d, t), sections.round_section(d - 2 * t)
    assert tube.A == pytest.approx(full.A - bore.A, rel=1e-14)
    assert tube.Iy == pytest.approx(full.Iy - bore.Iy, rel=1e-14)
    assert tube.J == pytest.approx(tube.Iy + tube.Iz, rel=1e-15)
    with pytest.raises(ValueError, match="not thinner than the radius"):
        sections.tube_section(10.0, 5.0)
    with pytest.raises(ValueError, match="must be a finite number > 0"):
        sections.rect_section(1.0, float("nan"))


# -- link masses --------------------------------------------------------------------------------
def test_serial_link_masses(tmp_path):
    text = ARM.replace("  inertial: true\n", "  inertial: true\n  links:\n"
                       "    all: {mass: 2}\n"
                       "    elbow: {mass: 3, cog: [100, 0, 5], inertia: [1, 2, 2, 0, 0, 0]}\n"
                       "    quill: {mass: 1, cog: 0.25}\n")
    cfg = arm(tmp_path, text)
    lm = cfg.loads.link_masses
    assert list(lm) == ["shoulder", "elbow", "quill"]
    # a fraction resolves along the link: the shoulder's runs 300 mm along its x axis
    assert lm["shoulder"].cog_point == (150.0, 0.0, 0.0) and lm["shoulder"].mass == 2.0
    assert lm["elbow"].cog_point == (100.0, 0.0, 5.0) and lm["elbow"].cog_fraction is None
    assert lm["quill"].cog_point == (0.0, 0.0, 0.0)          # the last link: to the tool point
    np.testing.assert_array_equal(lm["elbow"].inertia_matrix(), np.diag([1.0, 2.0, 2.0]))
    assert not lm["shoulder"].inertia_matrix().any()
    assert cfg.loads.link_labels == {"shoulder": "loads.links.all",
                                     "elbow": "loads.links.elbow", "quill": "loads.links.quill"}
    e = error(tmp_path, text.replace("quill: {mass: 1, cog: 0.25}", "quil: {mass: 1}"))
    assert e.path == "loads.links.quil" and "did you mean 'quill'?" in str(e)
    e = error(tmp_path, text.replace("inertia: [1, 2, 2, 0, 0, 0]", "inertia: 3"))
    assert e.path == "loads.links.elbow.inertia" and "takes a full inertia" in str(e)
    e = error(tmp_path, text.replace("cog: 0.25", "cog: 1.5"))
    assert e.path == "loads.links.quill.cog" and "from 0 (its proximal end) to 1" in str(e)
    e = error(tmp_path, text.replace("{mass: 2}", "{mas: 2}"))
    assert e.path == "loads.links.all.mas" and "did you mean 'mass'?" in str(e)


def test_parallel_link_masses():
    cfg = shipped("delta-seed003", ["loads={links: {all: {mass: 0.2, inertia: 30}, "
                                    "c1.arm: {mass: 1, cog: 0.3}}}"])
    lm = cfg.loads.link_masses
    assert list(lm) == list(cfg.mechanism.model().links)
    assert lm["c1.arm"].cog_fraction == 0.3 and lm["c1.arm"].cog_point is None
    assert lm["c1.arm"].transverse_inertia == 0.0 and lm["c2.rod1"].transverse_inertia == 30.0
    assert float(lm["c2.rod1"].inertia_matrix()) == 30.0 and lm["c2.rod1"].cog_fraction == 0.5
    with pytest.raises(ConfigError, match="takes its cog as a fraction") as info:
        shipped("delta-seed003", ["loads={links: {c1.arm: {mass: 1, cog: [0, 0, 1]}}}"])
    assert info.value.path == "loads.links.c1.arm.cog"
    with pytest.raises(ConfigError, match="is slender: its inertia is one number"):
        shipped("delta-seed003",
                ["loads={links: {c1.arm: {mass: 1, inertia: [1, 1, 1, 0, 0, 0]}}}"])


# -- inertial loads need a timed trajectory -----------------------------------------------------
def test_inertial_needs_timing(tmp_path):
    text = ARM.replace("  dt: 0.1\n", "")
    e = error(tmp_path, text)
    assert e.path == "loads.inertial" and e.line == line_of(text, "inertial:")
    assert "give trajectory.dt" in str(e)
    assert arm(tmp_path, text, ["loads.inertial=false"]).timed_trajectory_known is False
    with pytest.raises(ConfigError, match="a cartesian-grid's poses are a grid") as info:
        shipped("rupu", ["loads={inertial: true}", "trajectory.dt=0.1"])
    assert info.value.path == "loads.inertial"
    with pytest.raises(ConfigError, match="this cartesian-path has no dt"):
        shipped("gough-stewart", ["loads={inertial: true}"])
    assert shipped("gough-stewart", ["loads={inertial: true}", "trajectory.dt=0.1"]
                   ).timed_trajectory_known is True
    linear = (ARM.replace("  kind: joint-waypoints\n  points: [[0, 0, 0], [30, 45, 10], "
                          "[40, 50, 20]]\n  dt: 0.1\n",
                          "  kind: joint-linear\n  start: [0, 0, 0]\n  velocity: [10, 10, 5]\n"
                          "  duration: 1\n  rate: 10\n"))
    assert arm(tmp_path, linear).timed_trajectory_known is True


def test_inertial_with_trajectory_files(tmp_path):
    cfg = shipped("delta-seed003", ["loads={inertial: true}"])     # the file has t_s
    assert cfg.timed_trajectory_known is True
    src = (CONFIGS / "delta-seed003.yaml").read_text()
    data = tmp_path / "data"
    data.mkdir()
    rows = (CONFIGS / "data" / "delta-axes.csv").read_text().splitlines()
    untimed = "\n".join(",".join(r.split(",")[1:]) for r in rows) + "\n"
    (data / "delta-axes.csv").write_text(untimed)
    p = write(tmp_path, src, "delta.yaml")
    with pytest.raises(ConfigError, match="has no time column t_s and trajectory.dt is not "
                                          "given") as info:
        load_config(p, ["loads={inertial: true}"])
    assert info.value.path == "loads.inertial"
    assert load_config(p, ["loads={inertial: true}", "trajectory.dt=0.1"]).timed_trajectory_known
    assert load_config(p).timed_trajectory_known is False


# -- errors: the CLI, unknown keys, no follow-on errors ------------------------------------------
@pytest.mark.parametrize("old, new, path, at", [
    ('quill: "5e4 N/mm"', 'quill: "5e4 N*mm/rad"', "compliance.joints.quill", 'quill: "5e4'),
    ("  inertial: true\n", "  inertail: true\n", "loads.inertail", "inertail"),
    ("  payload:\n", "  paylaod:\n", "loads.paylaod", "paylaod"),
    ("  beams:\n", "  beam:\n", "compliance.beam", "beam:"),
    ("frame: tool", "frame: world", "loads.wrench.frame", "world"),
    ("force: [0, 0, -50]", "force: [0, 0, '-50 N*m']", "loads.wrench.force.2", "N*m"),
    ("gravity: [0, 0, -9.81]", "gravity: [0, 0, '-9.81 mm']", "loads.gravity.2", "gravity"),
    ("{round: {d: 30}}", "{tube: {d: 30, t: 20}}", "compliance.beams.0.section.tube.t",
     "tube"),
    ("  dt: 0.1\n", "", "loads.inertial", "inertial"),
])
def test_validate_exits_2_naming_file_key_and_line(tmp_path, old, new, path, at):
    assert old in ARM
    text = ARM.replace(old, new)
    p = write(tmp_path, text, "bad.yaml")
    r = CliRunner().invoke(app, ["validate", str(p)], catch_exceptions=False)
    out = " ".join(r.output.split())
    assert r.exit_code == 2, r.output
    assert "Traceback" not in r.output
    assert f"{p}, key '{path}', line {line_of(text, at)}: " in out, out
    assert "expected" in out or "needs" in out


def test_unknown_keys_have_a_did_you_mean(tmp_path):
    e = error(tmp_path, ARM.replace("loads:", "lodas:"))
    assert e.path == "lodas" and "did you mean 'loads'?" in str(e)
    e = error(tmp_path, ARM.replace("compliance:", "complience:"))
    assert e.path == "complience" and "did you mean 'compliance'?" in str(e)
    e = error(tmp_path, ARM, ["compliance.beams.0.material.EE=200"])
    assert e.path == "compliance.beams.0.material.EE" and "did you mean 'E'?" in str(e)


def test_a_failed_mechanism_reports_alone(tmp_path):
    text = ARM.replace("    - {name: elbow, a: 250}", "    - {name: elbow, a: 250, q: 1}")
    e = error(tmp_path, text)
    assert e.path == "mechanism.joints.1.q" and "compliance" not in str(e)


def test_models_validate_on_their_own():
    c = Compliance.model_validate({"joints": {"all": "2e8 N*mm/rad", "j9": 3},
                                   "beams": [{"links": ["a"], "material": {"E": 1, "G": 1},
                                              "section": {"rect": {"b": 2, "h": 1}}}]})
    assert c.joint_stiffness == {} and c.beams[0].link_list == ["a"]
    assert c.beams[0].J == sections.rect_torsion_constant(2, 1)
    L = Loads.model_validate({"payload": {"mass": "2 ± 0.1 kg"}, "gravity": [0, 0, "-1 g"]})
    assert L.gravity == (0.0, 0.0, -9806.65) and L.payload.mass_dist.kind == "normal"


# -- hash, sweeps, JSON Schema ---------------------------------------------------------------
def test_the_config_hash_covers_the_new_sections(tmp_path):
    a = arm(tmp_path).config_hash
    assert arm(tmp_path, ARM, ["loads.payload.mass=6"]).config_hash != a
    assert arm(tmp_path, ARM, ["compliance.joints.all=1e8"]).config_hash != a
    assert arm(tmp_path).config_hash == a


def test_sweeps_vary_the_new_keys(tmp_path):
    p = write(tmp_path, ARM + "sweep:\n  keys:\n    loads.payload.mass: [2, '5 ± 0.5 kg']\n"
                              "    compliance.joints.all: ['1e8 N*mm/rad', '300 N*m/rad']\n")
    base = load_config(p)
    assert isinstance(base.sweep, Sweep)
    seen = []
    for point in base.sweep.points():
        cfg = load_config(p, [override_text(k, v) for k, v in point.items()])
        seen.append((cfg.loads.payload.mass, cfg.loads.payload.mass_dist is not None,
                     cfg.compliance.joint_stiffness["shoulder"],
                     cfg.compliance.joint_stiffness["quill"]))
    assert seen == [(2.0, False, 1e8, 5e4), (2.0, False, 3e5, 5e4),
                    (5.0, True, 1e8, 5e4), (5.0, True, 3e5, 5e4)]


GOOD_ELASTIC = yaml.safe_load(ARM)
BAD_SCHEMA = {
    "negative E": ("compliance.beams.0.material", {"E": -1, "G": 80}),
    "G and nu": ("compliance.beams.0.material", {"E": 207, "G": 80, "nu": 0.3}),
    "neither G nor nu": ("compliance.beams.0.material", {"E": 207}),
    "two sections": ("compliance.beams.0.section", {"round": {"d": 3}, "rect": {"b": 1, "h": 1}}),
    "an incomplete explicit section": ("compliance.beams.0.section", {"A": 3, "Iy": 1}),
    "a zero diameter": ("compliance.beams.0.section", {"round": {"d": 0}}),
    "a zero stiffness": ("compliance.joints", {"all": 0}),
    "an empty beam list of links": ("compliance.beams.0.links", []),
    "an unknown wrench frame": ("loads.wrench.frame", "world"),
    "an unknown loads key": ("loads.inertail", True),
    "a negative link mass": ("loads.links", {"shoulder": {"mass": -1}}),
    "a fraction beyond 1": ("loads.links", {"shoulder": {"mass": 1, "cog": 2}}),
    "five inertia values": ("loads.payload.inertia", [1, 1, 1, 0, 0]),
    "a negative payload mass": ("loads.payload.mass", -1),
    "a mass mapping without nominal": ("loads.payload.mass", {"tol": 0.5}),
}


def _set(data, path, value):
    data = copy.deepcopy(data)
    node = data
    keys = [int(k) if k.isdigit() else k for k in path.split(".")]
    for k in keys[:-1]:
        node = node[k]
    node[keys[-1]] = value
    return data


@pytest.fixture(scope="module")
def validator():
    jsonschema = pytest.importorskip("jsonschema")
    schema = config_json_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def test_the_schema_accepts_the_new_sections(validator):
    assert list(validator.iter_errors(GOOD_ELASTIC)) == []
    data = yaml.safe_load((CONFIGS / "gough-stewart.yaml").read_text())
    data.update(yaml.safe_load(SPEC_LOADS))
    assert list(validator.iter_errors(data)) == []
    defs = config_json_schema()["$defs"]
    assert defs["Loads"]["properties"]["gravity"]["default"] == [0, 0, -9.81]
    assert "GPa" in defs["Material"]["properties"]["E"]["description"]


@pytest.mark.parametrize("what", list(BAD_SCHEMA))
def test_the_schema_refuses_what_the_loader_refuses(validator, tmp_path, what):
    path, value = BAD_SCHEMA[what]
    data = _set(GOOD_ELASTIC, path, value)
    assert list(validator.iter_errors(data)), f"the schema accepts {what}"
    with pytest.raises(ConfigError):
        validate_config(data, source_path=tmp_path / "c.yaml")
