"""The real CLI, end to end: files written, exit codes, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from screwerr.cli.main import app

# pandas < 3 parses CSV floats lossily unless asked; pandas 3 is exact and deprecates the flag
EXACT_CSV = {} if int(pd.__version__.split(".")[0]) >= 3 else {"float_precision": "round_trip"}

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROOT / "configs").glob("*.yaml"))
COLS = ["dx_mm", "dy_mm", "dz_mm", "dpos_mm", "rx_rad", "ry_rad", "rz_rad", "drot_rad"]
STATS = ["mean", "std", "min", "max", "p50", "p95", "p99"]
runner = CliRunner()


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args], catch_exceptions=False)


@pytest.mark.parametrize("config", CONFIGS, ids=[c.stem for c in CONFIGS])
def test_every_shipped_config_runs(config, tmp_path):
    out = tmp_path / "out"
    size = (["--set", "sampling.nested={units: 30, motions: 10}"]
            if "nested:" in config.read_text() else ["--samples", 300])
    r = invoke("run", config, "--out", out, *size, "--workers", 2)
    assert r.exit_code in (0, 1), r.output
    for f in ("cloud.parquet", "samples.parquet", "summary.parquet", "summary.csv",
              "run.json", "contributions.parquet", "worstcase.parquet"):
        assert (out / f).is_file(), f
    rec = json.loads((out / "run.json").read_text())
    summary = pd.read_parquet(out / "summary.parquet")
    cloud = pd.read_parquet(out / "cloud.parquet")
    samples = pd.read_parquet(out / "samples.parquet")
    P = rec["n_poses"]
    assert len(summary) == P
    assert list(cloud.columns[:3]) == ["sample", "pose", "t_s"]
    for c in rec["columns"]:
        for st in STATS:
            assert f"{c}_{st}" in summary.columns
        assert c in cloud.columns
    for c in ("x_mm", "y_mm", "z_mm"):
        assert c in summary.columns
    assert len(cloud) == rec["cloud_samples"] * P
    assert len(samples) == rec["cloud_samples"]
    assert list(samples.columns) == ["sample"] + rec["parameters"]
    # trajectory_max: the max over poses, with the pose where it occurs
    for c in rec["columns"]:
        tm = rec["trajectory_max"][c]["max"]
        assert tm["value"] == pytest.approx(summary[f"{c}_max"].max())
        assert summary[f"{c}_max"].iloc[tm["pose"]] == pytest.approx(tm["value"])
    # exit code follows the checks
    assert (r.exit_code == 0) == rec["checks_passed"]
    assert rec["invalid_sample_poses"] == 0
    assert (summary["count"] == rec["samples"]).all()
    if "nested:" in config.read_text():
        assert (out / "iso9283.parquet").is_file() and rec["samples"] == 300
    meta = json.loads(pq.read_schema(out / "cloud.parquet").metadata[b"screwerr"])
    assert meta["config_hash"] == rec["config_hash"]
    assert meta["units"]["dx_mm"] == "mm"
    csv = pd.read_csv(out / "summary.csv", **EXACT_CSV)
    np.testing.assert_allclose(csv["dpos_mm_p99"], summary["dpos_mm_p99"], rtol=1e-15)
    assert "time" in r.output and "|dp| [mm]" in r.output
    contrib = pd.read_parquet(out / "contributions.parquet")
    g = contrib.groupby(["pose", "output"])
    total = g["contribution"].sum()
    # shares sum to 1 wherever the output varies at all (planar arms: no rotation error)
    np.testing.assert_allclose(g["share"].sum(), np.where(total > 0, 1.0, 0.0), rtol=1e-12)
    assert "largest contributors" in r.output
    top = rec["contributions"]["dpos_mm_ms"][0]
    assert top["parameter"] in r.output


def test_seed_fixes_numbers_whatever_workers_and_batch(tmp_path):
    cfg = ROOT / "configs" / "puma560.yaml"
    outs = []
    for i, extra in enumerate([["--workers", 1], ["--workers", 2],
                               ["--workers", 2, "--set", "sampling.batch=4096"]]):
        out = tmp_path / f"o{i}"
        r = invoke("run", cfg, "--out", out, "--samples", 5000, *extra)
        assert r.exit_code in (0, 1), r.output
        outs.append(pd.read_parquet(out / "summary.parquet"))
    pd.testing.assert_frame_equal(outs[0], outs[1], check_exact=True)
    pd.testing.assert_frame_equal(outs[0], outs[2], check_exact=True)
    r = invoke("run", cfg, "--out", tmp_path / "o9", "--samples", 5000, "--seed", 99)
    other = pd.read_parquet(tmp_path / "o9" / "summary.parquet")
    assert not np.allclose(other["dpos_mm_p99"], outs[0]["dpos_mm_p99"])


def test_summary_statistics_match_the_cloud(tmp_path):
    out = tmp_path / "o"
    r = invoke("run", ROOT / "configs" / "fits-study.yaml", "--out", out, "--samples", 2000,
               "--set", "output.cloud.samples=all")
    assert r.exit_code in (0, 1), r.output
    cloud = pd.read_parquet(out / "cloud.parquet")
    summary = pd.read_parquet(out / "summary.parquet")
    g = cloud.groupby("pose")
    for c in ("dpos_mm", "dx_mm", "drot_rad_lin"):
        np.testing.assert_allclose(summary[f"{c}_mean"], g[c].mean(), rtol=1e-10, atol=1e-15)
        np.testing.assert_allclose(summary[f"{c}_std"], g[c].std(), rtol=1e-8, atol=1e-15)
        np.testing.assert_allclose(summary[f"{c}_p99"], g[c].quantile(0.99), rtol=1e-12)
        np.testing.assert_allclose(summary[f"{c}_max"], g[c].max(), rtol=0)


def test_checks_gate_the_exit_code(tmp_path):
    cfg = ROOT / "configs" / "fits-study.yaml"
    r = invoke("run", cfg, "--out", tmp_path / "a", "--samples", 500,
               "--set", 'checks=["dpos_mm.max < 1000"]')
    assert r.exit_code == 0, r.output
    assert "PASS" in r.output
    r = invoke("run", cfg, "--out", tmp_path / "b", "--samples", 500,
               "--set", 'checks=["dpos_mm.p99 < 0.000001"]')
    assert r.exit_code == 1, r.output
    assert "FAIL" in r.output
    rec = json.loads((tmp_path / "b" / "run.json").read_text())
    assert rec["checks"][0]["passed"] is False


def test_model_both_reports_the_difference(tmp_path):
    out = tmp_path / "o"
    r = invoke("run", ROOT / "configs" / "puma560.yaml", "--out", out, "--samples", 500,
               "--model", "both")
    assert r.exit_code in (0, 1), r.output
    rec = json.loads((out / "run.json").read_text())
    md = rec["model_difference"]
    assert 0 < md["dpos_mm"]["max_abs"] < 1e-3
    assert "dpos_mm_lin" in rec["trajectory_max"]


def test_show_prints_the_summary_again(tmp_path):
    out = tmp_path / "o"
    invoke("run", ROOT / "configs" / "fits-study.yaml", "--out", out, "--samples", 200)
    r = invoke("show", out)
    assert r.exit_code == 0
    assert "|dp| [mm]" in r.output
    r = invoke("show", tmp_path / "nothing")
    assert r.exit_code == 2
    assert "run.json" in r.output


def test_validate_prints_mechanism_poses_and_sources():
    r = invoke("validate", ROOT / "configs" / "puma560.yaml")
    assert r.exit_code == 0, r.output
    for word in ("convention dh", "trajectory", "error sources", "clearance", "j6"):
        assert word in r.output


def test_fit_command():
    r = invoke("fit", "40 H7/g6", "--json")
    assert r.exit_code == 0
    d = json.loads(r.output)
    assert d["hole"]["EI_um"] == 0 and d["hole"]["ES_um"] == 25
    assert d["shaft"]["es_um"] == -9 and d["shaft"]["ei_um"] == -25
    assert d["clearance_min_um"] == 9 and d["clearance_max_um"] == 50
    r2 = invoke("fit", "40", "H7", "g6", "--json")
    assert json.loads(r2.output) == d
    r3 = invoke("fit", "40 H7/g6")
    assert "clearance" in r3.output and "+25" in r3.output
    bad = invoke("fit", "40 H7/q6")
    assert bad.exit_code == 2 and "q" in bad.output and "Traceback" not in bad.output


def test_schema_command():
    r = invoke("schema")
    assert r.exit_code == 0
    s = json.loads(r.output)
    assert "properties" in s and "mechanism" in s["properties"]


# -- bad input: exit 2, a message naming file and key, no traceback, nothing written -----
GOOD = (ROOT / "configs" / "fits-study.yaml").read_text()


def _bad(tmp_path, text, *extra, name="bad.yaml"):
    cfg = tmp_path / name
    cfg.write_text(text)
    out = tmp_path / "out"
    r = invoke("run", cfg, "--out", out, "--samples", 100, *extra)
    assert r.exit_code == 2, r.output
    assert "Traceback" not in r.output
    assert not out.exists() or not any(out.iterdir())
    return " ".join(r.output.split())


def test_bad_unknown_key_with_did_you_mean(tmp_path):
    msg = _bad(tmp_path, GOOD.replace("sampling:", "sampling_:").replace(
        "sampling_: {samples", "samplng: {samples"))
    assert "bad.yaml" in msg and "samplng" in msg and "sampling" in msg


def test_bad_wrong_type(tmp_path):
    msg = _bad(tmp_path, GOOD.replace("samples: 10000", "samples: many"))
    assert "sampling.samples" in msg and "many" in msg


def test_bad_unit_for_quantity(tmp_path):
    text = GOOD.replace('value: "5 um"', 'value: "0.1 deg"')
    msg = _bad(tmp_path, text)
    assert "tolerances.3.value" in msg and "length" in msg and "line" in msg


def test_bad_negative_tolerance(tmp_path):
    text = (ROOT / "configs" / "puma560.yaml").read_text().replace('"±0.05 mm", d', '"-0.05 mm", d')
    msg = _bad(tmp_path, text)
    assert "tolerances.0.params.a" in msg and "negative" in msg


def test_bad_impossible_fit(tmp_path):
    msg = _bad(tmp_path, GOOD.replace('"60 H7/g6"', '"60 H7/q6"'))
    assert "tolerances.0.fit" in msg and "q" in msg


def test_bad_joint_name(tmp_path):
    msg = _bad(tmp_path, GOOD.replace("joints: [shoulder]", "joints: [sholder]"))
    assert "sholder" in msg and "shoulder" in msg


def test_bad_trajectory_joint_count(tmp_path):
    msg = _bad(tmp_path, GOOD.replace("[90, 45, -90]", "[90, 45]"))
    assert "trajectory.points.1" in msg and "3" in msg


def test_bad_missing_config_file(tmp_path):
    r = invoke("run", tmp_path / "nope.yaml", "--out", tmp_path / "out")
    assert r.exit_code == 2 and "nope.yaml" in r.output
    assert not (tmp_path / "out").exists()


def test_bad_missing_trajectory_file(tmp_path):
    text = (ROOT / "configs" / "planar-file.yaml").read_text().replace(
        "data/planar-trajectory.csv", "data/missing.csv")
    msg = _bad(tmp_path, text)
    assert "missing.csv" in msg and "trajectory.path" in msg


def test_bad_nan_in_trajectory_file(tmp_path):
    (tmp_path / "data").mkdir()
    src = (ROOT / "configs" / "data" / "planar-trajectory.csv").read_text().splitlines()
    src[5] = ",".join(src[5].split(",")[:2] + ["nan"] + src[5].split(",")[3:])
    (tmp_path / "data" / "planar-trajectory.csv").write_text("\n".join(src) + "\n")
    msg = _bad(tmp_path, (ROOT / "configs" / "planar-file.yaml").read_text())
    assert "planar-trajectory.csv" in msg and "knee" in msg and "row 5" in msg


def test_bad_unreadable_trajectory_file(tmp_path):
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "planar-trajectory.csv").write_bytes(b"\x00\x01garbage\xff\n")
    msg = _bad(tmp_path, (ROOT / "configs" / "planar-file.yaml").read_text())
    assert "planar-trajectory.csv" in msg


def test_bad_set_override(tmp_path):
    msg = _bad(tmp_path, GOOD, "--set", "tolerances.9.value=1")
    assert "tolerances" in msg and "9" in msg


def test_bad_flag_values(tmp_path):
    msg = _bad(tmp_path, GOOD, "--model", "quadratic")
    assert "exact" in msg and "quadratic" in msg


def test_xlsx_workbook_of_the_summary_tables(tmp_path):
    out = tmp_path / "o"
    r = invoke("run", ROOT / "configs" / "fits-study.yaml", "--out", out, "--samples", 300,
               "--xlsx")
    assert r.exit_code in (0, 1), r.output
    book = pd.read_excel(out / "summary.xlsx", sheet_name=None)
    assert list(book) == ["summary", "trajectory_max", "checks"]
    summary = pd.read_parquet(out / "summary.parquet")
    np.testing.assert_allclose(book["summary"]["dpos_mm_p99"], summary["dpos_mm_p99"],
                               rtol=1e-15)
    tm = book["trajectory_max"]
    row = tm[(tm.column == "dpos_mm") & (tm.statistic == "max")].iloc[0]
    assert row["value"] == pytest.approx(summary["dpos_mm_max"].max(), rel=1e-15)
    assert book["checks"]["check"].tolist() == ["dpos_mm.max < 0.1"]
    rec = json.loads((out / "run.json").read_text())
    assert "summary.xlsx" in rec["files"]
    # also from the config, and not by default
    invoke("run", ROOT / "configs" / "fits-study.yaml", "--out", tmp_path / "p",
           "--samples", 100, "--set", "output.xlsx=true")
    assert (tmp_path / "p" / "summary.xlsx").is_file()
    invoke("run", ROOT / "configs" / "fits-study.yaml", "--out", tmp_path / "q",
           "--samples", 100)
    assert not (tmp_path / "q" / "summary.xlsx").exists()


def test_first_order_numbers_do_not_depend_on_workers(tmp_path):
    cfg = ROOT / "configs" / "ur5.yaml"              # model both: BLAS products in play
    outs = []
    for i, w in enumerate((1, 2)):
        r = invoke("run", cfg, "--out", tmp_path / f"o{i}", "--samples", 3000, "--workers", w)
        assert r.exit_code in (0, 1), r.output
        outs.append(pd.read_parquet(tmp_path / f"o{i}" / "summary.parquet"))
    pd.testing.assert_frame_equal(outs[0], outs[1], check_exact=True)


def test_a_failing_block_does_not_hang_the_workers(tmp_path, monkeypatch):
    """An error in one worker's block ends the run (exit 3) without hanging the other
    worker or leaving a half-written cloud."""
    import screwerr.execution.local as local

    real = local.compute_block

    def flaky(plan, b, *a, **k):
        if b == 3:
            raise RuntimeError("boom in block 3")
        return real(plan, b, *a, **k)

    monkeypatch.setattr(local, "compute_block", flaky)
    r = runner.invoke(app, ["run", str(ROOT / "configs" / "fits-study.yaml"), "--out",
                            str(tmp_path / "o"), "--samples", "20000", "--workers", "2"])
    assert r.exit_code == 3
    assert not (tmp_path / "o" / "cloud.parquet").exists()


def test_checks_read_the_first_order_columns_under_model_linear(tmp_path):
    out = tmp_path / "lin"
    r = invoke("run", ROOT / "configs" / "puma560.yaml", "--out", out, "--samples", 300,
               "--model", "linear")
    assert r.exit_code == 0, r.output
    rec = json.loads((out / "run.json").read_text())
    for c in rec["checks"]:
        assert c["passed"] and "reason" not in c
        assert c["value"] == rec["trajectory_max"][c["column"] + "_lin"][c["stat"]]["value"]


@pytest.mark.parametrize("config", ["puma560.yaml", "delta-seed003.yaml"])
def test_the_compiled_first_order_block_is_the_propagator_s_model(tmp_path, config):
    """The engine's one-call first-order block (merged factors, chunked, scanned) gives
    the propagator's ``linear`` values to rounding, with and without merged factors, and
    its statistics are those of the values it wrote."""
    from screwerr.config import load_config
    from screwerr.statistics.streaming import PoseStats
    import screwerr.study as study
    from screwerr.execution import blocks

    plan = study.prepare(load_config(ROOT / "configs" / config), samples=3000,
                         model="linear", out=tmp_path / "o")
    prop = plan.propagator
    for factors in (True, False):
        if not factors:
            prop._factors = None                  # the plain Jacobian product
        st = PoseStats(prop.n_poses, plan.columns, n_samples_total=2048, exact_limit=0)
        buf = np.empty((1024, prop.n_poses, len(plan.columns)))
        scan = st.scanner(buf, start=1024)
        x, vals = blocks.compute_block(plan, 1, 1024, 2048, buf, scan=scan)
        summary = scan.close()
        delta = np.concatenate([s.screw_coords(x[:, sl]) for s, sl in
                                zip(plan.sources, blocks.param_slices(plan))], axis=1)
        ref = prop.linear(delta)
        J = prop.jacobian_matrix
        scale = (np.abs(delta) @ np.abs(J)).reshape(len(delta), prop.n_poses, 6)
        comp = [0, 1, 2, 4, 5, 6]
        assert (np.abs(vals[..., comp] - ref[..., comp])
                <= 16 * np.finfo(float).eps * scale + 1e-300).all()
        again = PoseStats(prop.n_poses, plan.columns, n_samples_total=2048, exact_limit=0)
        s2 = again.scan(vals.copy(), start=1024)
        for a, b in zip(summary[2:], s2[2:]):
            assert a.tobytes() == b.tobytes()


def test_the_compiled_exact_block_is_the_propagator_s_model(tmp_path):
    """The engine's one-call exact block gives the propagator's exact values (to a few
    ulps: the insert twists come from another BLAS binding) and scans what it wrote."""
    from screwerr.config import load_config
    from screwerr.statistics.streaming import PoseStats
    import screwerr.study as study
    from screwerr.execution import blocks

    plan = study.prepare(load_config(ROOT / "configs" / "seed000-arm.yaml"), samples=3000,
                         model="exact", out=tmp_path / "o")
    prop = plan.propagator
    st = PoseStats(prop.n_poses, plan.columns, n_samples_total=2048, exact_limit=0)
    buf = np.empty((1024, prop.n_poses, len(plan.columns)))
    scan = st.scanner(buf, start=1024)
    x, vals = blocks.compute_block(plan, 1, 1024, 2048, buf, scan=scan)
    summary = scan.close()
    ref = prop.exact(plan.screw_map(x))
    np.testing.assert_allclose(vals, ref, rtol=1e-12, atol=1e-15)
    again = PoseStats(prop.n_poses, plan.columns, n_samples_total=2048, exact_limit=0)
    for a, b in zip(summary[2:], again.scan(vals.copy(), start=1024)[2:]):
        assert a.tobytes() == b.tobytes()


def test_transition_and_interference_fits_are_named_in_run_json(tmp_path):
    out = tmp_path / "o"
    r = invoke("run", ROOT / "configs" / "fits-study.yaml", "--out", out, "--samples", 60,
               "--set", "tolerances.0.fit=30 H7/z9")
    assert r.exit_code in (0, 1), r.output
    fits = [s.get("fit") for s in json.loads((out / "run.json").read_text())["sources"]]
    assert fits[0]["designation"] == "30 H7/z9" and fits[0]["kind"] == "interference"
    assert fits[0]["clearance_max_um"] < 0 and "no play" in fits[0]["note"]
    assert fits[1]["kind"] == "transition" and fits[1]["clearance_min_um"] == -18.0
    assert fits[2]["kind"] == "clearance" and fits[2]["note"] is None
