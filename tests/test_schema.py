"""The JSON Schema of the config file carries the loader's constraints, and the config
hash covers the files a config refers to.

The schema (``screwerr schema``, :func:`screwerr.config.config_json_schema`) must accept
every shipped config and refuse, by itself, what the loader refuses: minimums, enums,
the patterns of a fit designation and of a check; its descriptions are plain text in the
config's units, for an editor's hover.
"""

from __future__ import annotations

import copy
import hashlib
import json
import re
import shutil
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from screwerr.cli.main import app
from screwerr.config import config_json_schema, load_config
from screwerr.config.json_schema import CHECK_PATTERN, FIT_PATTERN
from screwerr.config.schema import canonical_json
from screwerr.errors import ConfigError, FitError
from screwerr.maths.iso286 import parse_fit
from screwerr.products.checks import parse_check

jsonschema = pytest.importorskip("jsonschema")

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROOT / "configs").glob("*.yaml"))

BASE = """
name: schema-test
mechanism:
  kind: serial
  convention: dh
  joints:
    - {name: j1, theta: 0, d: 0, a: 300, alpha: 0}
    - {name: j2, theta: 0, d: 0, a: 250, alpha: 0}
tolerances:
  - {source: dh, joints: all, params: {a: "±0.02 mm", theta: {tol: 0.01, distribution: uniform}}}
  - {source: clearance, joints: [j2], fit: "20 H7/g6"}
  - {source: actuation, value: "±0.01 deg"}
trajectory: {kind: joint-waypoints, points: [[0, 0], [30, 45]], steps: 5}
sampling: {samples: 200, seed: 1, method: lhs}
model: both
checks: ["dpos_mm.p99 < 0.8", "drot_rad_lin.max <= 1e-3"]
"""


@pytest.fixture(scope="module")
def validator():
    schema = config_json_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def base() -> dict:
    return yaml.safe_load(BASE)


def errors(validator, data) -> list[str]:
    return [e.message for e in validator.iter_errors(data)]


def test_the_base_config_is_valid_for_both(validator, tmp_path):
    assert errors(validator, base()) == []
    p = tmp_path / "c.yaml"
    p.write_text(BASE, encoding="utf-8")
    load_config(p)


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_every_shipped_config_validates(validator, path):
    assert errors(validator, yaml.safe_load(path.read_text(encoding="utf-8"))) == []


def test_the_schema_command_prints_it():
    r = CliRunner().invoke(app, ["schema"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.output) == config_json_schema()


def _set(data: dict, path: str, value) -> dict:
    data = copy.deepcopy(data)
    node = data
    keys = [int(k) if k.isdigit() else k for k in path.split(".")]
    for k in keys[:-1]:
        node = node[k]
    node[keys[-1]] = value
    return data


BAD = {
    "negative samples": ("sampling.samples", -5),
    "zero samples": ("sampling.samples", 0),
    "negative seed": ("sampling.seed", -1),
    "zero batch": ("sampling.batch", 0),
    "zero steps": ("trajectory.steps", 0),
    "unknown sampling method": ("sampling.method", "halton"),
    "unknown model": ("model", "quadratic"),
    "unknown entry distribution": ("tolerances.2.distribution", "gaussian"),
    "unknown value distribution": ("tolerances.0.params.theta.distribution", "gauss"),
    "unknown mechanism kind": ("mechanism.kind", "scara"),
    "unknown convention": ("mechanism.convention", "dhx"),
    "unknown joint type": ("mechanism.joints.0.type", "Q"),
    "unknown length unit": ("units", {"length": "furlong"}),
    "unknown source": ("tolerances.2.source", "backlash"),
    "malformed fit": ("tolerances.1.fit", "20 H7-g6"),
    "fit without a nominal": ("tolerances.1.fit", "H7/g6"),
    "fit with an unknown letter": ("tolerances.1.fit", "20 Q7/g6"),
    "fit with the wrong case": ("tolerances.1.fit", "20 h7/G6"),
    "fit with a grade beyond 18": ("tolerances.1.fit", "20 H19/g6"),
    "check with an unknown column": ("checks", ["dpos.p99 < 0.8"]),
    "check with an unknown statistic": ("checks", ["dpos_mm.p98 < 0.8"]),
    "check with a bad operator": ("checks", ["dpos_mm.p99 << 0.8"]),
    "check without a number": ("checks", ["dpos_mm.p99 < abc"]),
    "check with text after the number": ("checks", ["dpos_mm.p99 < 0.8 mm"]),
    "check as a number": ("checks", [0.8]),
    "joint named all": ("mechanism.joints.0.name", "all"),
    "joint name with a slash": ("mechanism.joints.0.name", "j/1"),
    "negative clearance value": ("tolerances.1", {"source": "clearance", "value": -0.01}),
    "negative sigma": ("tolerances.2.value", {"sigma": -0.01}),
    "empty joint list": ("tolerances.2.joints", []),
    "run name with a slash": ("name", "a/b"),
    "spec on an unknown column": ("spec", {"dpos_um": 1}),
    "non-positive spec limit": ("spec", {"dpos_mm": 0}),
    "a nested run of one motion": ("sampling", {"nested": {"units": 3, "motions": 1}}),
    "a correlation of one parameter": ("sampling.correlations",
                                       [{"params": ["dh.j1.a_mm"], "rho": 0.5}]),
    "a correlation beyond 1": ("sampling.correlations",
                               [{"params": ["dh.j1.a_mm", "dh.j2.a_mm"], "rho": 1.5}]),
    "unknown key": ("sampling.sampels", 10),
}


@pytest.mark.parametrize("what", list(BAD))
def test_the_schema_refuses_what_the_loader_refuses(validator, tmp_path, what):
    path, value = BAD[what]
    data = _set(base(), path, value)
    assert errors(validator, data), f"the schema accepts {what}: {path} = {value!r}"
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(data, allow_unicode=True), encoding="utf-8")
    with pytest.raises(ConfigError):
        load_config(p)


GOOD_FITS = ["40 H7/g6", "40H7/g6", "40 H7 / g6", "Ø40 H7/g6", "40 mm H7/g6", "40 H7 g6",
             "12.5 H7/g6", "10 JS7/js6", "100 H11/c11", "6 ZA8/zc9", " 40 H7/g6 "]
BAD_FITS = ["40 H7-g6", "40", "H7/g6", "40 h7/g6", "40 H7/G6", "40 H7/g", "forty H7/g6",
            "40 H7/g6/f5", "40 W7/g6", "40 H19/g6", "-40 H7/g6", ""]


@pytest.mark.parametrize("text", GOOD_FITS + BAD_FITS)
def test_the_fit_pattern_agrees_with_the_parser(text):
    try:
        parse_fit(text)
        parsed = True
    except FitError:
        parsed = False
    matched = re.search(FIT_PATTERN, text) is not None
    assert matched == (text in GOOD_FITS)
    assert parsed == matched


GOOD_CHECKS = ["dpos_mm.p99 < 0.8", "drot_rad.max<0.002", " dx_mm . mean >= -1e-3 ",
               "dpos_mm_lin.p50 <= .5", "rz_rad.std > 0", "dz_mm.min >= -0.1E+1"]
BAD_CHECKS = ["dpos_mm.p99 << 0.8", "dpos.p99 < 0.8", "dpos_mm.p98 < 0.8", "dpos_mm p99 < 1",
              "dpos_mm.p99 < abc", "dpos_mm.p99 < 0.8 mm", "dpos_mm.p99", "dpos_mm.p99 == 1",
              "dpos_mm_el.p99 < 1", ""]


@pytest.mark.parametrize("text", GOOD_CHECKS + BAD_CHECKS)
def test_the_check_pattern_agrees_with_the_parser(text):
    try:
        parse_check(text)
        parsed = True
    except ValueError:
        parsed = False
    matched = re.search(CHECK_PATTERN, text) is not None
    assert matched == (text in GOOD_CHECKS)
    assert parsed == matched


def _definitions(schema: dict):
    yield "config", schema
    yield from schema["$defs"].items()


def test_every_key_is_described_in_plain_text():
    schema = config_json_schema()
    missing, markup = [], []
    for name, d in _definitions(schema):
        if not d.get("description"):
            missing.append(name)
        for key, prop in d.get("properties", {}).items():
            if not prop.get("description"):
                missing.append(f"{name}.{key}")
    for m in re.finditer(r'"description": "((?:[^"\\]|\\.)*)"', json.dumps(schema)):
        text = m.group(1)
        if "``" in text or re.search(r":(class|func|mod|data|meth|attr):", text) \
                or "`" in text:
            markup.append(text)
    assert not missing, f"no description: {missing}"
    assert not markup, f"markup in descriptions: {markup}"


def test_descriptions_and_defaults_are_in_the_configs_units():
    defs = config_json_schema()["$defs"]
    assert "units.angle" in defs["Joint"]["properties"]["theta"]["description"]
    assert "units.length" in defs["Joint"]["properties"]["a"]["description"]
    assert "units.angle" in defs["Placement"]["properties"]["rpy"]["description"]
    assert "units.length" in defs["DeltaMechanism"]["properties"]["La"]["description"]
    # no library-unit figures: defaults of angles and lengths are written with their unit
    assert defs["GoughStewartMechanism"]["properties"]["base_spacing"]["default"] == "15 deg"
    assert defs["RupuMechanism"]["properties"]["base_angles"]["default"] == [
        "0 deg", "120 deg", "240 deg"]
    assert defs["Spherical2Mechanism"]["properties"]["knob"]["default"] == "100 mm"
    for d in defs.values():
        assert "(mm / rad)" not in d.get("description", "")
        assert "Resolved" not in d.get("description", "")


# -- the config hash ------------------------------------------------------------------------
def test_the_config_hash_covers_the_trajectory_file(tmp_path):
    d = tmp_path / "a"
    (d / "data").mkdir(parents=True)
    shutil.copy(ROOT / "configs" / "planar-file.yaml", d / "planar-file.yaml")
    csv = d / "data" / "planar-trajectory.csv"
    shutil.copy(ROOT / "configs" / "data" / "planar-trajectory.csv", csv)
    first = load_config(d / "planar-file.yaml").config_hash
    assert load_config(d / "planar-file.yaml").config_hash == first        # stable
    # the same files elsewhere: the same hash (paths are not hashed)
    other = tmp_path / "b"
    shutil.copytree(d, other)
    assert load_config(other / "planar-file.yaml").config_hash == first
    # one changed value in the CSV: another hash, with the YAML unchanged
    lines = csv.read_text(encoding="utf-8").splitlines()
    head = lines[0].split(",")
    row = lines[1].split(",")
    k = next(i for i, h in enumerate(head) if h.strip() != "t_s")
    row[k] = repr(float(row[k]) + 0.5)
    lines[1] = ",".join(row)
    csv.write_text("\n".join(lines) + "\n", encoding="utf-8")
    changed = load_config(d / "planar-file.yaml").config_hash
    assert changed != first
    # and it is what a run records
    out = tmp_path / "out"
    sets = ["sampling.max_samples=200"]
    r = CliRunner().invoke(app, ["run", str(d / "planar-file.yaml"), "--out", str(out),
                                 "--set", sets[0]])
    assert r.exit_code in (0, 1), r.output
    recorded = json.loads((out / "run.json").read_text())["config_hash"]
    assert recorded == load_config(d / "planar-file.yaml", sets).config_hash
    csv.write_text("\n".join(lines[:1] + lines[2:]) + "\n", encoding="utf-8")
    assert load_config(d / "planar-file.yaml", sets).config_hash != recorded


def test_the_config_hash_of_a_config_without_files_is_its_canonical_json(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text(BASE, encoding="utf-8")
    cfg = load_config(p)
    assert cfg.config_hash == hashlib.sha256(
        canonical_json(cfg.raw).encode("utf-8")).hexdigest()
