"""Hostile and odd input (issue 9): every problem a user can cause exits 2 with a
one-paragraph message naming the file, the key path (and line) and what was expected, no
traceback and nothing written; alias bombs, /dev/zero, FIFOs and huge files are refused
fast and in little memory."""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from screwerr.cli.main import app
from screwerr.config import load_config, validate_config
from screwerr.config.loader import MAX_CONFIG_BYTES, MAX_DEPTH, MAX_NODES, read_yaml
from screwerr.config.schema import Units
from screwerr.errors import ConfigError
from screwerr.maths.iso286 import parse_fit
from screwerr.maths.units import UNIT_SPELLINGS, parse_quantity

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
GOOD = (CONFIGS / "fits-study.yaml").read_text()
PUMA = (CONFIGS / "puma560.yaml").read_text()
runner = CliRunner()


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args], catch_exceptions=False)


def _flat(text: str) -> str:
    return " ".join(text.split())


def _bad(tmp_path, config, *extra, command="run"):
    """Run the CLI on a bad config: exit 2, no traceback, no output directory."""
    out = tmp_path / "out"
    args = [command, config] + (["--out", out, "--samples", 50] if command == "run" else [])
    r = invoke(*args, *extra)
    assert r.exit_code == 2, r.output
    assert "Traceback" not in r.output and "internal error" not in r.output
    assert not out.exists()
    return _flat(r.output)


def _write(tmp_path, text, name="bad.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


_CAP = 1536 * 1024 * 1024      # 1.5 GB of address space for the subprocess runs


def _limit_memory():           # pragma: no cover - runs in the child
    resource.setrlimit(resource.RLIMIT_AS, (_CAP, _CAP))


def _cli_capped(tmp_path, *args, timeout=30):
    """The real CLI in a subprocess under a 1.5 GB memory cap."""
    out = tmp_path / "out"
    cmd = [sys.executable, "-c", "from screwerr.cli.main import main; main()",
           *[str(a) for a in args], "--out", str(out)]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                       preexec_fn=_limit_memory, cwd=tmp_path)
    text = _flat(p.stdout + p.stderr)
    assert p.returncode == 2, text
    assert "Traceback" not in text
    assert not out.exists()
    return text


BOMB = "name: bomb\n" + "a: &a [" + ", ".join(['"lol"'] * 9) + "]\n" + "".join(
    f"{c}: &{c} [{', '.join([f'*{p}'] * 9)}]\n" for p, c in zip("abcdefgh", "bcdefghi"))


# -- the YAML reader --------------------------------------------------------------------------
def test_alias_bomb_is_refused_fast_in_little_memory(tmp_path):
    cfg = _write(tmp_path, BOMB + GOOD.split("\n", 1)[1])
    assert len(cfg.read_bytes()) < 3000
    msg = _cli_capped(tmp_path, "run", cfg, timeout=20)
    assert "bad.yaml" in msg and "aliases" in msg and f"{MAX_NODES:,} values" in msg
    assert "key 'f', line 7" in msg and "alias bomb" in msg
    # the reader itself: milliseconds
    with pytest.raises(ConfigError, match=r"key 'f', line 7: YAML aliases \(\*name\) expand "
                                          r"this to more than"):
        read_yaml(cfg)


def test_dev_zero_fifo_directory_and_missing_file(tmp_path):
    msg = _cli_capped(tmp_path, "run", "/dev/zero", timeout=20)
    assert "/dev/zero: is a character device, not a regular file; expected a YAML config " \
           "file" in msg
    fifo = tmp_path / "pipe.yaml"
    os.mkfifo(fifo)
    msg = _bad(tmp_path, fifo)                       # would block forever if opened
    assert "pipe.yaml: is a FIFO (named pipe), not a regular file" in msg
    msg = _bad(tmp_path, tmp_path)
    assert "is a directory, not a config file" in msg
    msg = _bad(tmp_path, tmp_path / "nope.yaml")
    assert "nope.yaml: config file not found" in msg


def test_oversized_file_is_refused_before_reading(tmp_path):
    big = tmp_path / "big.yaml"
    with open(big, "wb") as f:                      # sparse: costs no disk
        f.truncate(MAX_CONFIG_BYTES + 1)
    msg = _bad(tmp_path, big)
    assert "big.yaml: the file is too large for a config" in msg
    assert f"{MAX_CONFIG_BYTES + 1:,} bytes" in msg and "CSV or Parquet" in msg


def test_nul_byte(tmp_path):
    cfg = tmp_path / "nul.yaml"
    cfg.write_bytes(GOOD.encode().replace(b"name: ", b"name: a\x00", 1))
    msg = _bad(tmp_path, cfg)
    line = GOOD.splitlines().index(next(l for l in GOOD.splitlines()
                                        if l.startswith("name: "))) + 1
    assert f"nul.yaml, line {line}: not valid YAML: a NUL byte (U+0000) at column 8" in msg
    assert "control characters" in msg


def test_deep_nesting(tmp_path):
    cfg = _write(tmp_path, GOOD + "extra: " + "[" * 10_000 + "]" * 10_000 + "\n")
    msg = _bad(tmp_path, cfg)
    assert "bad.yaml" in msg and f"nested more than {MAX_DEPTH} levels deep" in msg
    block = "extra:\n" + "".join(" " * i + "- \n" for i in range(200))
    with pytest.raises(ConfigError, match=r"key 'extra\.0\.0\.0.*', line \d+: nested more "
                                          r"than 64 levels"):
        read_yaml(_write(tmp_path, GOOD + block))
    chain = "a0: &a0 [1]\n" + "".join(f"a{i}: &a{i} [[[[[[[[[[*a{i - 1}]]]]]]]]]]\n"
                                      for i in range(1, 30))
    with pytest.raises(ConfigError, match=r"YAML aliases \(\*name\) nest this more than 64 "
                                          r"levels deep"):
        read_yaml(_write(tmp_path, chain))


def test_too_many_values_and_recursive_alias(tmp_path):
    with pytest.raises(ConfigError, match=rf"line 1: holds more than {MAX_NODES:,} values"):
        read_yaml(_write(tmp_path, "a: [" + "0," * (MAX_NODES + 10) + "0]\n"))
    with pytest.raises(ConfigError, match=r"key 'a\.1', line 1: the alias \*x at line 1 refers "
                                          r"to a list or mapping that contains it"):
        read_yaml(_write(tmp_path, "a: &x [1, *x]\n"))


def test_merge_keys(tmp_path):
    base = GOOD.replace("sampling: {samples: 10000, seed: 3, method: lhs}",
                        "sampling:\n  <<: &d {samples: 10000, seed: 3}\n  seed: 5\n")
    assert "<<: &d" in base
    data, lines = read_yaml(_write(tmp_path, base))
    assert data["sampling"] == {"samples": 10000, "seed": 5}    # own key wins, no error
    assert lines[("sampling", "seed")] == base.splitlines().index("  seed: 5") + 1
    two = base.replace("  seed: 5\n", "  <<: {method: lhs}\n  seed: 5\n")
    msg = _bad(tmp_path, _write(tmp_path, two))
    n = two.splitlines().index("  <<: {method: lhs}") + 1          # the second wins in PyYAML
    assert f"key 'sampling.<<', line {n}: a second merge key '<<' in one mapping (the first " \
           f"at line {n - 1})" in msg and "<<: [*first, *second]" in msg


def test_duplicate_keys_are_refused(tmp_path):
    text = GOOD.replace("sampling: {samples: 10000, seed: 3, method: lhs}",
                        "sampling: {samples: 10000, seed: 3, samples: 20}")
    assert text != GOOD
    msg = _bad(tmp_path, _write(tmp_path, text))
    assert "key 'sampling.samples'" in msg and "duplicate key 'samples'" in msg
    with pytest.raises(ConfigError, match=r"key 's\.01', line 3: duplicate key '01' \(first "
                                          r"at line 2\)"):
        read_yaml(_write(tmp_path, "s:\n  1: x\n  01: y\n"))    # one int key, twice


def test_bad_yaml_values_have_lines(tmp_path):
    with pytest.raises(ConfigError, match=r"line 2: not valid YAML: cannot read the value "
                                          r"'2020-13-45'"):
        read_yaml(_write(tmp_path, "a: 1\nd: 2020-13-45\n"))
    with pytest.raises(ConfigError, match=r"line 1: not valid YAML: cannot read the value '' "
                                          r"as int"):
        read_yaml(_write(tmp_path, "a: !!int ''\n"))
    r = invoke("validate", CONFIGS / "puma560.yaml", "--set", "name=&x [*x]")
    assert r.exit_code == 2 and "recursive" in r.output


# -- flags and values -------------------------------------------------------------------------
def test_negative_seed(tmp_path):
    cfg = _write(tmp_path, GOOD)
    msg = _bad(tmp_path, cfg, "--seed", -1)
    assert "seed" in msg
    msg = _bad(tmp_path, cfg, "--set", "sampling.seed=-1")
    assert "key 'sampling.seed'" in msg and "≥ 0" in msg


@pytest.mark.parametrize("value, detail", [
    ("1e200", "beyond ±1e6 mm (1 km), the largest length accepted"),
    ("1.0e+200", "beyond ±1e6 mm (1 km), the largest length accepted"),
    ("'1e400 mm'", "not a finite number"),
    (".inf", "not a finite number"),
    (".nan", "not a finite number"),
    ("'2 km'", "unknown unit 'km'"),
])
def test_absurd_lengths(tmp_path, value, detail):
    text = PUMA.replace("a: 431.8,", f"a: {value},", 1)
    assert text != PUMA
    msg = _bad(tmp_path, _write(tmp_path, text))
    line = text.splitlines().index(next(l for l in text.splitlines() if f"a: {value}," in l))
    assert f"bad.yaml, key 'mechanism.joints.1.a', line {line + 1}: expected a length" in msg
    assert detail in msg


def test_absurd_magnitudes_elsewhere(tmp_path):
    msg = _bad(tmp_path, CONFIGS / "puma560.yaml", "--set", "tolerances.0.params.a=±1e200 mm")
    assert "key 'tolerances.0.params.a'" in msg and "the largest length accepted" in msg
    msg = _bad(tmp_path, CONFIGS / "puma560.yaml", "--set", "trajectory.steps=1e9")
    assert "key 'trajectory.steps'" in msg and "at most 1,000,000 allowed" in msg


def test_huge_sample_count_is_an_integer():
    """`samples: 1e12` loads as the integer 10**12 (the study refuses it by its size)."""
    cfg = load_config(CONFIGS / "puma560.yaml", ["sampling.samples=1e12"])
    assert cfg.sampling.samples == 10**12 and isinstance(cfg.sampling.samples, int)
    cfg = validate_config({**yaml.safe_load(PUMA), "sampling": {"samples": "1e12"}})
    assert cfg.sampling.samples == 10**12


# -- trajectory files ---------------------------------------------------------------------------
def _planar(tmp_path, edit):
    (tmp_path / "data").mkdir()
    rows = (CONFIGS / "data" / "planar-trajectory.csv").read_text().splitlines()
    rows = edit(rows)
    (tmp_path / "data" / "planar-trajectory.csv").write_text("\n".join(rows) + "\n")
    cfg = tmp_path / "planar-file.yaml"
    cfg.write_text((CONFIGS / "planar-file.yaml").read_text())
    return cfg


def test_text_in_csv_time_column(tmp_path):
    def edit(rows):
        rows[3] = "abc," + rows[3].split(",", 1)[1]
        return rows
    msg = _bad(tmp_path, _planar(tmp_path, edit), command="validate")
    assert "planar-trajectory.csv: time column 't_s' row 3 (line 4 of the file) is 'abc'; " \
           "expected a finite number of seconds" in msg


def test_text_and_absurd_values_in_csv_joint_columns(tmp_path):
    def edit(rows):
        cells = rows[4].split(",")
        cells[2] = "oops"
        rows[4] = ",".join(cells)
        return rows
    msg = _bad(tmp_path, _planar(tmp_path, edit), command="validate")
    assert "planar-trajectory.csv: column 'knee' row 4 (line 5 of the file): expected an " \
           "angle" in msg and "got 'oops'" in msg

    def edit_big(rows):
        cells = rows[2].split(",")
        cells[1] = "1e200"
        rows[2] = ",".join(cells)
        return rows
    (tmp_path / "data" / "planar-trajectory.csv").unlink()
    (tmp_path / "data").rmdir()
    msg = _bad(tmp_path, _planar(tmp_path, edit_big), command="validate")
    assert "column 'hip' row 2 (line 3 of the file) is 1e+200; expected a finite number (an " \
           "angle in deg; beyond ±1e6 deg, the largest angle accepted)" in msg


def test_absurd_value_in_platform_csv(tmp_path):
    (tmp_path / "data").mkdir()
    rows = (CONFIGS / "data" / "delta-axes.csv").read_text().splitlines()
    rows[5] = rows[5].rsplit(",", 1)[0] + ",1e200"
    (tmp_path / "data" / "delta-axes.csv").write_text("\n".join(rows) + "\n")
    cfg = _write(tmp_path, (CONFIGS / "delta-seed003.yaml").read_text(), "delta.yaml")
    msg = _bad(tmp_path, cfg, command="validate")
    assert "delta-axes.csv: column 'z_mm' row 5 (line 6 of the file) is 1e+200; expected a " \
           "length in mm (beyond ±1e6 mm" in msg


# -- mechanisms: no follow-on errors ---------------------------------------------------------------
def test_delta_with_short_rods_reports_only_the_delta(tmp_path):
    msg = _bad(tmp_path, CONFIGS / "delta-seed003.yaml", "--set", "mechanism.Lb=100")
    assert "delta-seed003.yaml, key 'mechanism.Lb'" in msg and "Lb is too short" in msg
    assert "serial" not in msg and "Also:" not in msg
    msg = _bad(tmp_path, CONFIGS / "delta-seed003.yaml", "--set", "mechanism.Lb=-1")
    assert "key 'mechanism.Lb'" in msg and "expected a positive length, got -1 mm" in msg
    assert "Also:" not in msg
    msg = _bad(tmp_path, CONFIGS / "gough-stewart.yaml", "--set", "mechanism.base_radius=null")
    assert "key 'mechanism.base_radius'" in msg and "positive radius" in msg


# -- fits ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("fit, kind", [("30 H7/z9", "interference"), ("40 H7/k6", "transition"),
                                       ("40 H7/g6", "clearance")])
def test_fit_kind_in_the_fit_command(fit, kind):
    r = invoke("fit", fit, "--json")
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    assert d["fit_kind"] == kind
    for key in ("hole", "shaft", "clearance_min_um", "clearance_max_um", "kind"):
        assert key in d                                     # every earlier key kept
    assert {"EI_um", "ES_um"} <= set(d["hole"]) and {"ei_um", "es_um"} <= set(d["shaft"])
    r = invoke("fit", fit)
    assert r.exit_code == 0 and f"{kind} fit" in r.output
    assert parse_fit(fit).fit_kind == kind


def test_fit_kind_of_clearance_sources():
    from screwerr.study import prepare

    cfg = load_config(CONFIGS / "puma560.yaml", ["tolerances.1.fit=30 H7/z9"])
    entry = cfg.tolerances[1]
    assert entry.fit_kind == "interference"
    assert entry.clearance_range_mm == pytest.approx((-0.140, -0.067))
    assert "interference fit" in entry.fit_note and "no play" in entry.fit_note
    src = next(s for s in prepare(cfg).sources if s.kind == "clearance")
    assert src.fit_kind == "interference" and src.fit_note == entry.fit_note
    cfg = load_config(CONFIGS / "puma560.yaml", ["tolerances.1.fit=40 H7/k6"])
    assert cfg.tolerances[1].fit_kind == "transition"
    assert "negative clearance" in cfg.tolerances[1].fit_note
    cfg = load_config(CONFIGS / "puma560.yaml")
    assert cfg.tolerances[1].fit_kind == "clearance" and cfg.tolerances[1].fit_note is None
    cfg = load_config(CONFIGS / "puma560.yaml", [
        "tolerances.1={source: clearance, joints: [j2], hole: {ES: '+10 um', EI: 0}, "
        "shaft: {es: '+20 um', ei: '+12 um'}}"])
    assert cfg.tolerances[1].fit_kind == "interference"


# -- units and sigma -----------------------------------------------------------------------------
@pytest.mark.parametrize("spelling", ["um", "µm", "μm", "micron", "microns", "micrometre"])
def test_unit_spellings_alike_in_units_and_values(tmp_path, spelling):
    assert UNIT_SPELLINGS["length"][spelling] == "um"
    assert Units(length=spelling).length == "um"
    assert parse_quantity(f"12 {spelling}", "length", "mm") == pytest.approx(0.012)
    text = GOOD.replace("units: {length: mm", f"units: {{length: {spelling}")
    assert text != GOOD
    cfg = load_config(_write(tmp_path, text))
    assert cfg.units.length == "um"


def test_every_spelling_is_accepted_by_units():
    for kind, table in UNIT_SPELLINGS.items():
        if kind == "time":
            continue
        for spelling, canonical in table.items():
            assert getattr(Units(**{kind: spelling}), kind) == canonical
            assert parse_quantity(f"1 {spelling}", kind, "mm" if kind == "length" else "deg") \
                == parse_quantity(1, kind, canonical)


def test_sigma_with_uniform_refused_alike(tmp_path):
    msgs = []
    for value in ("{tol: 0.05, sigma: 0.01}", "{sigma: 0.01}"):
        text = PUMA.replace('a: "±0.05 mm"', f"a: {value}", 1)
        text = text.replace("{source: dh, joints: all,", "{source: dh, joints: all, "
                            "distribution: uniform,", 1)
        assert text != PUMA
        msg = _bad(tmp_path, _write(tmp_path, text), command="validate")
        assert "key 'tolerances.0.params.a.sigma'" in msg
        msgs.append(msg.split(": ", 1)[1])
    assert msgs[0] == msgs[1]
    assert "sigma: applies to normal and truncnormal; a uniform distribution is set by its " \
           "band alone: give tol:" in msgs[0]
