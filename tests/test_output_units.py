"""Every column of every Parquet file of every shipped config carries its unit (SPEC.md).

Each config in configs/ is run through the real command line with few samples (and
``--xlsx``); every Parquet file its results directory holds, whatever products wrote
them, is then read back: each field has ``unit`` metadata, equal to the ``units`` map of
the ``b"screwerr"`` schema metadata and to the unit the column's name announces
(:func:`screwerr.results.writers.unit_of_column`); the few columns whose name announces
no unit (capability's ``limit``, in the unit of the row's output) carry an explicit one.
``pose`` has one dtype, int64, in every file.
"""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import yaml
from typer.testing import CliRunner

from screwerr.cli.main import app
from screwerr.results.writers import META_KEY, unit_of_column, units_from_columns

CONFIGS = sorted((Path(__file__).parent.parent / "configs").glob("*.yaml"))
POSE_TYPE = pa.int64()

# columns whose name announces no unit: their unit depends on the row and is given
# explicitly by the product that writes them
ROW_UNIT_COLUMNS = {"limit", "contribution"}


def run_args(config: Path, out: Path) -> list[str]:
    """``screwerr run`` arguments that keep the config's features but few samples."""
    raw = yaml.safe_load(config.read_text(encoding="utf-8"))
    sampling = raw.get("sampling") or {}
    args = ["run", str(config), "--out", str(out), "--xlsx", "--workers", "2"]
    if sampling.get("nested"):
        args += ["--set", "sampling.nested={units: 5, motions: 4}"]
    elif sampling.get("samples") == "auto":
        args += ["--set", "sampling.max_samples=400"]
    else:
        args += ["--samples", "40"]
    return args


def parquet_files(directory: Path) -> list[Path]:
    return sorted(p for p in directory.rglob("*.parquet") if not p.name.startswith("."))


def check_units(path: Path, extra_explicit: set[str] = frozenset()) -> list[str]:
    """Problems with the unit metadata of one file (empty when all is well)."""
    schema = pq.read_schema(path)
    meta = json.loads(schema.metadata[META_KEY])
    units = meta["units"]
    problems = []
    if sorted(units) != sorted(schema.names):
        problems.append(f"{path.name}: units map {sorted(units)} != columns "
                        f"{sorted(schema.names)}")
    for field in schema:
        unit = (field.metadata or {}).get(b"unit")
        if unit is None:
            problems.append(f"{path.name}: {field.name} has no unit metadata")
            continue
        unit = unit.decode()
        if units.get(field.name) != unit:
            problems.append(f"{path.name}: {field.name} unit {unit!r} != units map "
                            f"{units.get(field.name)!r}")
        try:
            announced = unit_of_column(field.name)
        except ValueError:
            if field.name not in ROW_UNIT_COLUMNS | set(extra_explicit) or not unit:
                problems.append(f"{path.name}: {field.name} announces no unit by its name "
                                f"(tagged {unit!r})")
            continue
        if unit != announced:
            problems.append(f"{path.name}: {field.name} is tagged {unit!r}, its name says "
                            f"{announced!r}")
    return problems


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> dict[str, Path]:
    """Run every shipped config once; {config stem: results directory}."""
    runner = CliRunner()
    root = tmp_path_factory.mktemp("units")
    out = {}
    for config in CONFIGS:
        d = root / config.stem
        res = runner.invoke(app, run_args(config, d))
        assert res.exit_code in (0, 1), f"{config.name}: exit {res.exit_code}\n{res.output}"
        out[config.stem] = d
    return out


@pytest.mark.parametrize("config", CONFIGS, ids=lambda p: p.stem)
def test_every_column_carries_the_unit_its_name_announces(results, config):
    files = parquet_files(results[config.stem])
    assert files, f"{config.name}: no Parquet file written"
    problems = [p for f in files for p in check_units(f)]
    assert not problems, "\n".join(problems)


def test_pose_has_one_dtype_in_every_file(results):
    types = {}
    for d in results.values():
        for f in parquet_files(d):
            schema = pq.read_schema(f)
            if "pose" in schema.names:
                types.setdefault(str(schema.field("pose").type), set()).add(f.name)
    assert set(types) == {str(POSE_TYPE)}, f"pose dtypes: {types}"


def test_a_sweep_table_carries_units(tmp_path):
    config = Path(__file__).parent.parent / "configs" / "fits-sweep.yaml"
    res = CliRunner().invoke(app, ["sweep", str(config), "--out", str(tmp_path / "sw"),
                                   "--samples", "40", "--workers", "2"])
    assert res.exit_code in (0, 1), res.output
    table = tmp_path / "sw" / "sweep.parquet"
    assert table.exists()
    raw = yaml.safe_load(config.read_text(encoding="utf-8"))
    swept = set(raw["sweep"]["keys"])
    checks = {f"check{j}_value" for j in range(len(raw.get("checks") or []))}
    problems = [p for f in parquet_files(tmp_path / "sw") for p in
                check_units(f, extra_explicit=swept | checks)]
    assert not problems, "\n".join(problems)


# -- the unit function itself -------------------------------------------------------------
@pytest.mark.parametrize("name, unit", [
    ("pose", "1"), ("sample", "1"), ("count", "1"), ("share", "1"), ("ppm", "1e-6"),
    ("cpk", "1"), ("out_of_spec", "1"), ("converged", "1"), ("not_converged", "1"),
    ("units", "1"), ("source", "1"), ("parameter", "1"), ("output", "1"),
    ("t_s", "s"), ("dx_mm", "mm"), ("a_um", "um"), ("drot_rad", "rad"),
    ("dpos_mm_p99", "mm"), ("dx_mm_std", "mm"), ("dpos_mm_wc", "mm"),
    ("dpos_mm_p99_ci_low", "mm"), ("drot_rad_p99_ci_high", "rad"),
    ("dx_mm_wc_min", "mm"), ("rz_rad_wc_max", "rad"), ("dpos_mm_wc_upper", "mm"),
    ("drot_rad_wc_exact", "rad"), ("dpos_mm_lin", "mm"), ("dpos_mm_lin_p99", "mm"),
    ("dx_el_mm", "mm"), ("dpos_el_mm_p95", "mm"), ("drot_el_rad", "rad"),
    ("dpos_mm_ms", "mm^2"), ("dpos_mm_cpk", "1"),
    ("x_mm", "mm"), ("yaw_rad", "rad"), ("wrist_1_rad", "rad"), ("c1.extend_mm", "mm"),
    ("AP_mm_p99", "mm"), ("RPa_rad_std", "rad"),
    ("dh.j2.a_mm", "mm"), ("clearance.j3.hole_mm", "mm"), ("actuation.j1.q_rad", "rad"),
    ("structural.c1.rod1.Lb_mm", "mm"), ("ball-clearance.c1.rod1.elbow.z", "1"),
    ("ball-clearance.c1.rod1.elbow.phi_rad", "rad"), ("ball-clearance.l1.platform.s", "1"),
    # loads and stiffness (SPEC.md)
    ("fx_N", "N"), ("mz_Nmm", "N*mm"), ("tau_j2_Nmm", "N*mm"), ("f_l1_N", "N"),
    ("tau_wrist_1_Nmm", "N*mm"), ("mass_kg", "kg"),
    ("kx_N_per_mm", "N/mm"), ("krz_Nmm_per_rad", "N*mm/rad"),
    ("flex_pos_max_mm_per_N", "mm/N"), ("flex_rot_min_rad_per_Nmm", "rad/(N*mm)"),
    ("C_11", "mm/N"), ("C_36", "mm/(N*mm)"), ("C_42", "rad/N"), ("C_66", "rad/(N*mm)"),
])
def test_unit_of_column(name, unit):
    assert unit_of_column(name) == unit


@pytest.mark.parametrize("name", ["limit", "contribution", "check0_value",
                                  "tolerances.1.fit", "dpos", "dpos_mm_foo", "mm", "", "x_N_per"])
def test_a_name_without_a_unit_is_refused(name):
    with pytest.raises(ValueError, match="unit of column"):
        unit_of_column(name)


def test_explicit_units_for_odd_columns():
    cols = ["pose", "output", "limit", "ppm"]
    assert units_from_columns(cols, overrides={"limit": "mm or rad (see output)"}) == {
        "pose": "1", "output": "1", "limit": "mm or rad (see output)", "ppm": "1e-6"}
    with pytest.raises(ValueError, match="limit"):
        units_from_columns(cols)
    with pytest.raises(ValueError, match="contradicts"):
        units_from_columns(["dx_mm"], overrides={"dx_mm": "rad"})
    with pytest.raises(ValueError, match="not in the table"):
        units_from_columns(["dx_mm"], overrides={"dy_mm": "mm"})
