"""Loads and compliance through whole runs (MODEL.md 6, SPEC.md): the elastic deflection
composed into every sample-pose, the stiffness and loads tables, a random payload's
statistics against their closed form, the worst case over its band, contributions that
name the load and stiffness entries, and bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from screwerr.cli.main import app
from screwerr.maths import lie
from screwerr.propagation.elastic import EL_COLUMNS, compose

runner = CliRunner()
COLS = ["dx_mm", "dy_mm", "dz_mm", "dpos_mm", "rx_rad", "ry_rad", "rz_rad", "drot_rad"]

ARM = """
name: arm
units: {length: mm, angle: deg}
mechanism:
  kind: serial
  convention: dh
  joints:
    - {name: j1, theta: 0, d: 300,  a: 0,   alpha: 90}
    - {name: j2, theta: 0, d: 0,    a: 400, alpha: 0}
    - {name: j3, theta: 0, d: 0,    a: 350, alpha: 0}
    - {name: j4, theta: 0, d: 0,    a: 0,   alpha: 90}
  tool: {xyz: [0, 0, 80], rpy: [0, 0, 0]}
tolerances:
  - {source: dh, joints: all, params: {a: "±0.05 mm", theta: "±0.01 deg"}}
  - {source: actuation, joints: all, value: "±0.01 deg"}
trajectory:
  kind: joint-waypoints
  points: [[0, 10, -20, 30], [40, 30, -60, 10]]
  steps: 6
  dt: 0.1
sampling: {samples: 3000, seed: 5}
output: {cloud: {samples: all}}
"""

LOADS = """
loads:
  payload: {mass: %s, cog: [0, 0, 50], inertia: [9000, 9000, 4000, 0, 0, 0]}
  wrench: {force: [10, 0, -20], torque: [0, 500, 0], frame: base}
"""

COMPLIANCE = """
compliance:
  joints: {all: "5e4 N*m/rad", j4: "1e4 N*m/rad"}
  beams:
    - {links: [j2, j3], material: {E: "70 GPa", G: "26 GPa"}, section: {tube: {d: 60, t: 4}}}
"""


def run(tmp_path: Path, name: str, text: str, *args) -> Path:
    cfg = tmp_path / f"{name}.yaml"
    cfg.write_text(text)
    out = tmp_path / f"out-{name}"
    r = runner.invoke(app, ["run", str(cfg), "--out", str(out), *map(str, args)],
                      catch_exceptions=False)
    assert r.exit_code == 0, r.output
    return out


def read(out: Path, name: str) -> pd.DataFrame:
    return pd.read_parquet(out / name)


def deflection_from_files(out: Path) -> np.ndarray:
    """d = C w per pose from stiffness.parquet and loads.parquet: (P, 6)."""
    S, L = read(out, "stiffness.parquet"), read(out, "loads.parquet")
    C = np.stack([[S[f"C_{i}{j}"] for j in range(1, 7)] for i in range(1, 7)])
    C = np.moveaxis(C, 2, 0)
    w = L[["fx_N", "fy_N", "fz_N", "mx_Nmm", "my_Nmm", "mz_Nmm"]].to_numpy()
    return np.einsum("pij,pj->pi", C, w)


@pytest.mark.parametrize("model", ["exact", "linear", "both"])
def test_totals_are_the_geometric_error_composed_with_the_deflection(tmp_path, model):
    """Every model's columns: the geometric error composed with the deflection (the
    first-order model folds the composition into its matrix: the same to rounding)."""
    geo = run(tmp_path, "geo", ARM, "--model", model)
    tot = run(tmp_path, "tot", ARM + LOADS % "5" + COMPLIANCE, "--model", model)
    d = deflection_from_files(tot)
    cg, ct = read(geo, "cloud.parquet"), read(tot, "cloud.parquet")
    lin = [c + "_lin" for c in COLS]
    models = {"exact": [COLS], "linear": [lin], "both": [COLS, lin]}[model]
    assert list(ct.columns[:3 + 8 * len(models)]) == ["sample", "pose", "t_s"] + sum(
        models, [])
    for cols in models:
        dd = d[ct["pose"].to_numpy()]
        want = compose(cg[cols].to_numpy(), dd)
        if cols is COLS:
            # the serial exact model composes exactly: log(exp(r_geo) exp(r_el))
            g = cg[cols].to_numpy()
            R = lie.exp_so3(g[:, 4:7]) @ lie.exp_so3(dd[:, 3:])
            want[:, 4:7] = lie.log_so3(R)
            want[:, 7] = np.linalg.norm(want[:, 4:7], axis=1)
            assert np.abs(want[:, 4:7] - compose(g, dd)[:, 4:7]).max() < 1e-9   # BCH: close
            np.testing.assert_allclose(ct[cols].to_numpy(), want, rtol=1e-9, atol=1e-13)
        else:
            np.testing.assert_allclose(ct[cols].to_numpy(), want, rtol=1e-11, atol=1e-14)
    if model != "exact":
        return
    for c in EL_COLUMNS:
        assert c in ct.columns
    P = len(d)
    dd = d[ct["pose"].to_numpy()]
    np.testing.assert_allclose(ct[["dx_el_mm", "dy_el_mm", "dz_el_mm", "rx_el_rad",
                                   "ry_el_rad", "rz_el_rad"]].to_numpy(), dd, rtol=1e-12,
                               atol=1e-15)
    # the elastic part is real: well above the geometric spread's rounding
    assert np.abs(d[:, :3]).max() > 0.01
    # the summary: constant elastic columns, the totals' statistics
    s = read(tot, "summary.parquet")
    np.testing.assert_allclose(s["dz_el_mm_mean"], d[:, 2], rtol=1e-12)
    assert (s["dz_el_mm_std"] == 0).all()
    np.testing.assert_allclose(s["dpos_el_mm_p99"], np.linalg.norm(d[:, :3], axis=1),
                               rtol=1e-12)
    np.testing.assert_allclose(s["dz_mm_mean"], ct.groupby("pose")["dz_mm"].mean(),
                               rtol=1e-9, atol=1e-12)
    rec = json.loads((tot / "run.json").read_text())
    assert set(EL_COLUMNS) <= set(rec["columns"])
    assert rec["trajectory_max"]["dpos_el_mm"]["max"]["value"] == pytest.approx(
        float(np.linalg.norm(d[:, :3], axis=1).max()), rel=1e-12)
    assert {"stiffness.parquet", "loads.parquet"} <= set(rec["manifest"])
    assert P == rec["n_poses"]


def test_tables_follow_the_spec(tmp_path):
    out = run(tmp_path, "t", ARM + LOADS % "5" + COMPLIANCE)
    S, L = read(out, "stiffness.parquet"), read(out, "loads.parquet")
    want_s = (["pose", "t_s", "kx_N_per_mm", "ky_N_per_mm", "kz_N_per_mm",
               "krx_Nmm_per_rad", "kry_Nmm_per_rad", "krz_Nmm_per_rad"]
              + [f"C_{i}{j}" for i in range(1, 7) for j in range(1, 7)]
              + ["flex_pos_max_mm_per_N", "flex_pos_min_mm_per_N",
                 "flex_rot_max_rad_per_Nmm", "flex_rot_min_rad_per_Nmm"])
    assert list(S.columns) == want_s
    assert list(L.columns) == ["pose", "t_s", "fx_N", "fy_N", "fz_N", "mx_Nmm", "my_Nmm",
                               "mz_Nmm", "tau_j1_Nmm", "tau_j2_Nmm", "tau_j3_Nmm",
                               "tau_j4_Nmm"]
    C = np.moveaxis(np.stack([[S[f"C_{i}{j}"] for j in range(1, 7)]
                              for i in range(1, 7)]), 2, 0)
    np.testing.assert_allclose(C, np.swapaxes(C, 1, 2), rtol=1e-10, atol=1e-18)
    assert (np.linalg.eigvalsh(C) > -1e-15).all()
    np.testing.assert_allclose(S["kx_N_per_mm"], 1 / C[:, 0, 0])
    sv = np.linalg.svd(C[:, :3, :3], compute_uv=False)
    np.testing.assert_allclose(S["flex_pos_max_mm_per_N"], sv[:, 0])
    np.testing.assert_allclose(S["flex_pos_min_mm_per_N"], sv[:, -1])
    # the wrench: 5 kg under gravity plus the external one, force in N
    np.testing.assert_allclose(L["fz_N"], -5 * 9.81 - 20, rtol=1e-12)
    np.testing.assert_allclose(L["fx_N"], 10, rtol=1e-12)
    import pyarrow.parquet as pq

    meta = pq.read_schema(out / "stiffness.parquet")
    units = json.loads(meta.metadata[b"units"]) if b"units" in meta.metadata else None
    if units is not None:
        assert units["kx_N_per_mm"] == "N/mm"
        assert units["C_14"] == "mm/(N*mm)"
    rec = json.loads((out / "run.json").read_text())
    assert set(rec["loads"]["efforts_max"]) == {"tau_j1_Nmm", "tau_j2_Nmm", "tau_j3_Nmm",
                                                "tau_j4_Nmm"}
    j2 = rec["loads"]["efforts_max"]["tau_j2_Nmm"]
    assert j2["abs"] == pytest.approx(float(L["tau_j2_Nmm"].abs().max()))


def test_loads_without_compliance_and_the_reverse(tmp_path):
    geo = run(tmp_path, "geo", ARM)
    only_loads = run(tmp_path, "l", ARM + LOADS % "5")
    only_comp = run(tmp_path, "c", ARM + COMPLIANCE)
    for out, has, lacks in ((only_loads, "loads.parquet", "stiffness.parquet"),
                            (only_comp, "stiffness.parquet", "loads.parquet")):
        assert (out / has).is_file() and not (out / lacks).exists()
        # the error columns stay geometric: the same numbers as without either
        a, b = read(out, "cloud.parquet"), read(geo, "cloud.parquet")
        assert list(a.columns) == list(b.columns)
        pd.testing.assert_frame_equal(a, b)


def test_random_payload_against_its_closed_form(tmp_path):
    """With a payload mass 5 ± 0.6 kg (normal, 3 sigma), the elastic columns are
    d_fixed + m d_per_kg per sample: row by row against samples.parquet, and their mean
    and std against E[m], sigma_m; d_per_kg from two deterministic runs."""
    r1 = run(tmp_path, "m1", ARM + LOADS % "4" + COMPLIANCE)
    r2 = run(tmp_path, "m2", ARM + LOADS % "6" + COMPLIANCE)
    d1, d2 = deflection_from_files(r1), deflection_from_files(r2)
    dk = (d2 - d1) / 2.0
    d0 = d1 - 4.0 * dk
    rnd = run(tmp_path, "rnd", ARM + LOADS % '"5 ± 0.6 kg"' + COMPLIANCE)
    cloud, smp = read(rnd, "cloud.parquet"), read(rnd, "samples.parquet")
    m = smp.set_index("sample")["loads.payload.mass_kg"]
    assert abs(m.mean() - 5) < 4 * 0.2 / np.sqrt(len(m))
    mm = m.loc[cloud["sample"]].to_numpy()
    p = cloud["pose"].to_numpy()
    el = cloud[["dx_el_mm", "dy_el_mm", "dz_el_mm", "rx_el_rad", "ry_el_rad",
                "rz_el_rad"]].to_numpy()
    np.testing.assert_allclose(el, d0[p] + mm[:, None] * dk[p], rtol=1e-9, atol=1e-13)
    s = read(rnd, "summary.parquet")
    N = len(m)
    for k, c in enumerate(["dx_el_mm", "dy_el_mm", "dz_el_mm"]):
        mean, std = d0[:, k] + 5.0 * dk[:, k], 0.2 * np.abs(dk[:, k])
        assert np.all(np.abs(s[f"{c}_mean"] - mean) <= 4 * std / np.sqrt(N) + 1e-15)
        assert np.all(np.abs(s[f"{c}_std"] - std) <= 4 * std / np.sqrt(2 * N) + 1e-15)
    # contributions: the mass is a parameter with its variance share
    con = read(rnd, "contributions.parquet")
    mass = con[(con.parameter == "mass_kg") & (con.output == "dz_mm")]
    var = (0.2 * dk[:, 2]) ** 2
    np.testing.assert_allclose(mass.sort_values("pose")["contribution"], var, rtol=1e-9)
    # worst case: the band of the mass (±0.6 kg) is one more segment
    det = run(tmp_path, "m5", ARM + LOADS % "5" + COMPLIANCE)
    wr, wd = read(rnd, "worstcase.parquet"), read(det, "worstcase.parquet")
    for k, c in enumerate(["dx_mm", "dy_mm", "dz_mm", "rx_rad", "ry_rad", "rz_rad"]):
        np.testing.assert_allclose(wr[f"{c}_wc_max"] - wd[f"{c}_wc_max"],
                                   0.6 * np.abs(dk[:, k]), rtol=1e-6, atol=1e-13)
        np.testing.assert_allclose(wd[f"{c}_wc_min"] - wr[f"{c}_wc_min"],
                                   0.6 * np.abs(dk[:, k]), rtol=1e-6, atol=1e-13)
    assert (wr["dpos_mm_wc"] >= wd["dpos_mm_wc"] - 1e-12).all()


def test_contributions_name_the_stiffness_entries(tmp_path):
    out = run(tmp_path, "c", ARM + LOADS % "5" + COMPLIANCE)
    con = read(out, "contributions.parquet")
    work = con[con.output == "el_work"]
    assert set(work.source) >= {"compliance.joints.all", "compliance.joints.j4",
                                "compliance.beams.0"}
    assert set(work.parameter) >= {"j1", "j2", "j3", "j4"}
    sums = work.groupby("pose")["share"].sum()
    np.testing.assert_allclose(sums, 1.0, rtol=1e-12)
    # the work shares sum to w . C w
    d = deflection_from_files(out)
    L = read(out, "loads.parquet")
    w = L[["fx_N", "fy_N", "fz_N", "mx_Nmm", "my_Nmm", "mz_Nmm"]].to_numpy()
    np.testing.assert_allclose(work.groupby("pose")["contribution"].sum(),
                               np.einsum("pi,pi->p", w, d), rtol=1e-10)
    rec = json.loads((out / "run.json").read_text())
    assert rec["contributions"]["el_work"]


@pytest.mark.parametrize("workers", [1, 2])
def test_random_payload_is_reproducible(tmp_path, workers):
    text = ARM + LOADS % '"5 ± 0.6 kg"' + COMPLIANCE
    a = run(tmp_path, f"a{workers}", text, "--workers", workers)
    b = run(tmp_path, f"b{workers}", text.replace("samples: 3000, seed: 5",
                                                  "samples: 3000, seed: 5, batch: 4096"),
            "--workers", 3 - workers)
    for f in ("cloud.parquet", "summary.parquet", "worstcase.parquet",
              "stiffness.parquet", "loads.parquet"):
        pd.testing.assert_frame_equal(read(a, f), read(b, f))


def test_a_parallel_mechanism_under_load(tmp_path):
    text = (Path(__file__).resolve().parents[1] / "configs" / "gough-stewart.yaml").read_text()
    text = text.replace("sampling: {samples: 4000, seed: 1}", "sampling: {samples: 500, seed: 1}")
    text += """
loads:
  payload: {mass: 20, cog: [0, 0, 30]}
compliance:
  actuators: {all: "2e4 N/mm"}
"""
    out = run(tmp_path, "gs", text)
    L, S = read(out, "loads.parquet"), read(out, "stiffness.parquet")
    assert [c for c in L.columns if c.startswith("f_")] == [f"f_l{i}_N" for i in range(1, 7)]
    # the legs carry the weight: their forces sum (along z) to about m g
    assert L[[f"f_l{i}_N" for i in range(1, 7)]].to_numpy().sum(axis=1).min() > 0
    d = deflection_from_files(out)
    s = read(out, "summary.parquet")
    np.testing.assert_allclose(s["dz_el_mm_mean"], d[:, 2], rtol=1e-12)
    assert (d[:, 2] < 0).all()                     # the platform sinks under the weight
    assert (S["kz_N_per_mm"] > 0).all()


@pytest.mark.parametrize("samples", [3000, 250_000])
def test_random_payload_statistics_are_those_of_the_cloud(tmp_path, samples):
    """The elastic columns' statistics, derived from the payload mass alone, are the
    statistics of their per-sample values: exactly while every mass is kept (3000
    samples), within the mass histogram's resolution beyond (250000)."""
    text = (ARM + LOADS % '"5 ± 0.6 kg"' + COMPLIANCE).replace(
        "sampling: {samples: 3000, seed: 5}", f"sampling: {{samples: {samples}, seed: 5}}")
    if samples > 10_000:
        text = text.replace("output: {cloud: {samples: all}}",
                            "output: {cloud: {samples: all}}\nmodel: linear")
    out = run(tmp_path, "r", text)
    cloud = read(out, "cloud.parquet")
    s = read(out, "summary.parquet").set_index("pose")
    g = cloud.groupby("pose")
    exact = samples <= 10_000
    for c in EL_COLUMNS:
        v = g[c]
        rng = (v.max() - v.min()).to_numpy()
        for st, want in (("mean", v.mean()), ("std", v.std()), ("min", v.min()),
                         ("max", v.max()), ("p50", v.quantile(0.5)),
                         ("p95", v.quantile(0.95)), ("p99", v.quantile(0.99))):
            got = s[f"{c}_{st}"].to_numpy()
            want = want.to_numpy()
            if exact or st in ("mean", "min", "max"):
                np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-15 + 1e-12 * rng.max(),
                                           err_msg=f"{c}_{st}")
            elif st == "std":
                np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-15, err_msg=f"{c}_{st}")
            else:
                assert np.all(np.abs(got - want) <= 2e-3 * rng + 1e-15), (c, st)


BAD = [
    ('joints: {all: "5e4 N*m/rad", j4: "1e4 N*m/rad"}', "joints: {all: 0}",
     "compliance.joints.all"),
    ('joints: {all: "5e4 N*m/rad", j4: "1e4 N*m/rad"}',
     'joints: {all: "5e4 N*m/rad", j2: "-1e4 N*m/rad"}', "compliance.joints.j2"),
    ('joints: {all: "5e4 N*m/rad", j4: "1e4 N*m/rad"}', 'joints: {j9: "5e4 N*m/rad"}',
     "compliance.joints"),
    ('joints: {all: "5e4 N*m/rad", j4: "1e4 N*m/rad"}', 'joints: {all: "5e4 N/mm"}',
     "compliance.joints.all"),
    (", section: {tube: {d: 60, t: 4}}", "", "compliance.beams.0"),
    ('material: {E: "70 GPa", G: "26 GPa"}, ', "", "compliance.beams.0"),
    ("tube: {d: 60, t: 4}", "tube: {d: 60, t: 30}", "compliance.beams.0.section"),
    ("links: [j2, j3]", "links: [j2, arm]", "compliance.beams.0.links"),
    ("  dt: 0.1\n", "", "loads.inertial"),
]


@pytest.mark.parametrize("old, new, path", BAD)
def test_bad_loads_and_compliance_exit_2_and_write_nothing(tmp_path, old, new, path):
    text = (ARM + LOADS % "5" + "  inertial: true\n" + COMPLIANCE)
    assert old in text
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(text.replace(old, new))
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(cfg), "--out", str(out)], catch_exceptions=False)
    assert r.exit_code == 2, r.output
    assert "Traceback" not in r.output
    assert str(cfg.name) in r.output and path in r.output and "line" in r.output, r.output
    assert not out.exists()
    assert not any(p.name.startswith(".out") for p in tmp_path.iterdir())


def test_compliance_without_an_element_is_refused(tmp_path):
    cfg = tmp_path / "c.yaml"
    cfg.write_text(ARM + "compliance: {}\n")
    r = runner.invoke(app, ["run", str(cfg), "--out", str(tmp_path / "o")],
                      catch_exceptions=False)
    assert r.exit_code == 2 and "compliance" in r.output and "line" in r.output, r.output
    assert "no elastic element" in r.output
    assert not (tmp_path / "o").exists()


def test_a_rigid_direction_is_null_in_run_json_and_says_so(tmp_path):
    """The gearshift with drive stiffness: a force along the knob goes through the centre
    (infinite stiffness): stiffness.parquet holds inf, run.json null with rigid: true."""
    text = """
name: g
mechanism: {kind: spherical2, knob: 150}
trajectory:
  kind: cartesian-path
  points: [[0, 0, 150], [-38.8, 0, 144.9]]
  steps: 3
compliance: {actuators: {all: "2e5 N*mm/rad"}}
sampling: {samples: 50}
"""
    out = run(tmp_path, "g", text)
    S = read(out, "stiffness.parquet")
    assert np.isinf(S["kz_N_per_mm"].iloc[0])
    np.testing.assert_allclose(S["kx_N_per_mm"].iloc[0], 2e5 / 150 ** 2, rtol=1e-9)
    rec = json.loads((out / "run.json").read_text())
    kz = rec["stiffness"]["greatest"]["kz_N_per_mm"]
    assert kz["value"] is None and kz["rigid"] is True


def test_rest_to_rest_profile_and_the_corner_warning(tmp_path):
    """Waypoints at constant rates have velocity jumps: with inertial loads the run warns;
    profile rest-to-rest starts and ends every segment at rest (same waypoints, smooth
    accelerations) and does not."""
    from screwerr.trajectory.joint import interpolate

    pts = np.array([[0.0, 0.0], [1.0, 2.0], [3.0, 1.0]])
    q = interpolate(pts, 20, "rest-to-rest")
    np.testing.assert_array_equal(q[::20], pts)
    v = np.diff(q, axis=0)
    # at rest at every waypoint: the first and last steps of a segment are tiny
    assert np.abs(v[[0, 19, 20, 39]]).max() < 2e-2 * np.abs(v).max()    # cubic start
    text = ARM.replace("  steps: 6\n", "  steps: 12\n").replace(
        "points: [[0, 10, -20, 30], [40, 30, -60, 10]]",
        "points: [[0, 10, -20, 30], [40, 30, -60, 10], [10, 50, -30, 0]]") + \
        LOADS % "5" + "  inertial: true\n"
    lin = run(tmp_path, "lin", text)
    smooth = run(tmp_path, "smooth", text.replace("  dt: 0.1\n",
                                                  "  dt: 0.1\n  profile: rest-to-rest\n"))
    rl, rs = (json.loads((d / "run.json").read_text())["loads"] for d in (lin, smooth))
    assert "rest-to-rest" in rl["warning"] and "warning" not in rs
    # the d'Alembert force at the inner waypoint: a spike with constant rates (a corner in
    # one time step), with rest-to-rest the smooth motion's (the segments' peak is inside)
    L, S = read(lin, "loads.parquet"), read(smooth, "loads.parquet")
    dev_l, dev_s = (np.linalg.norm(T[["fx_N", "fy_N", "fz_N"]].to_numpy()
                                   - [10, 0, -20 - 5 * 9.81], axis=1) for T in (L, S))
    assert dev_l[12] > 10 * np.median(dev_l)
    assert dev_s[12] < 0.5 * dev_s.max() and dev_s[12] < 0.1 * dev_l[12]


@pytest.mark.parametrize("model", ["exact", "both"])
def test_totals_in_the_compiled_scan_path(tmp_path, model):
    """Above 200000 sample-poses the statistics are histograms and the serial exact model
    runs fused with their scan: the same totals there (against the shifted reference)."""
    text = ARM.replace("sampling: {samples: 3000, seed: 5}",
                       "sampling: {samples: 20000, seed: 5}").replace(
        "output: {cloud: {samples: all}}", "output: {cloud: {samples: 300}}")
    geo = run(tmp_path, "geo", text, "--model", model)
    tot = run(tmp_path, "tot", text + LOADS % "5" + COMPLIANCE, "--model", model)
    d = deflection_from_files(tot)
    cg, ct = read(geo, "cloud.parquet"), read(tot, "cloud.parquet")
    g = cg[COLS].to_numpy()
    dd = d[ct["pose"].to_numpy()]
    want = compose(g, dd)
    want[:, 4:7] = lie.log_so3(lie.exp_so3(g[:, 4:7]) @ lie.exp_so3(dd[:, 3:]))
    want[:, 7] = np.linalg.norm(want[:, 4:7], axis=1)
    np.testing.assert_allclose(ct[COLS].to_numpy(), want, rtol=1e-9, atol=1e-13)
    s = read(tot, "summary.parquet")
    np.testing.assert_allclose(s["dz_mm_mean"].to_numpy(),
                               read(geo, "summary.parquet")["dz_mm_mean"] + d[:, 2],
                               rtol=1e-9, atol=1e-12)


def test_a_deflection_beyond_small_deflections_is_refused(tmp_path):
    """A stiffness many orders off (here N*m/rad written for N*mm/rad: 1000 times too
    soft) bends the arm beyond what a linear elastic model is for: exit 2, named."""
    cfg = tmp_path / "soft.yaml"
    cfg.write_text(ARM + LOADS % "5" + COMPLIANCE.replace('j4: "1e4 N*m/rad"',
                                                          'j4: "10 N*m/rad"'))
    r = runner.invoke(app, ["run", str(cfg), "--out", str(tmp_path / "o")],
                      catch_exceptions=False)
    assert r.exit_code == 2, r.output
    assert "beyond the small deflections" in r.output and "compliance" in r.output
    assert not (tmp_path / "o").exists()


def test_worst_case_under_a_deterministic_load(tmp_path):
    """The worst case of the total: the first-order extremes shift by the deflection, and
    the exact model at the extreme point (composed exactly, as the run) is close to the
    first-order norm."""
    geo = run(tmp_path, "geo", ARM)
    tot = run(tmp_path, "tot", ARM + LOADS % "5" + COMPLIANCE)
    d = deflection_from_files(tot)
    wg, wt = read(geo, "worstcase.parquet"), read(tot, "worstcase.parquet")
    for k, c in enumerate(["dx_mm", "dy_mm", "dz_mm", "rx_rad", "ry_rad", "rz_rad"]):
        for end in ("min", "max"):
            np.testing.assert_allclose(wt[f"{c}_wc_{end}"], wg[f"{c}_wc_{end}"] + d[:, k],
                                       rtol=1e-9, atol=1e-14)
    for c in ("dpos_mm", "drot_rad"):
        np.testing.assert_allclose(wt[f"{c}_wc_exact"], wt[f"{c}_wc"], rtol=5e-3)
        assert (wt[f"{c}_wc_upper"] >= wt[f"{c}_wc"]).all()


def test_a_sweep_over_the_payload_mass(tmp_path):
    """sweep.parquet carries the elastic headline beside the total: linear in the mass."""
    cfg = tmp_path / "sw.yaml"
    cfg.write_text(ARM + LOADS % "5" + COMPLIANCE
                   + "sweep:\n  keys:\n    loads.payload.mass: [2, 4, 8]\n")
    out = tmp_path / "sw"
    r = runner.invoke(app, ["sweep", str(cfg), "--out", str(out), "--samples", "200"],
                      catch_exceptions=False)
    assert r.exit_code == 0, r.output
    t = pd.read_parquet(out / "sweep.parquet")
    assert {"dpos_el_mm_max", "drot_el_rad_max"} <= set(t.columns)
    assert (np.diff(t["dpos_el_mm_max"]) > 0).all() and (t["dpos_mm_max"] > 0).all()


def test_checks_on_the_elastic_part(tmp_path):
    """A check may gate the elastic deflection alone; without loads and compliance such
    a check is bad input (exit 2, named), not a failed check."""
    text = ARM + LOADS % "5" + COMPLIANCE + 'checks: ["dpos_el_mm.max < 1e-6"]\n'
    cfg = tmp_path / "c.yaml"
    cfg.write_text(text)
    r = runner.invoke(app, ["run", str(cfg), "--out", str(tmp_path / "o")],
                      catch_exceptions=False)
    assert r.exit_code == 1 and "FAIL dpos_el_mm.max" in r.output, r.output
    cfg.write_text(ARM + 'checks: ["dpos_el_mm.max < 1e-6"]\n')
    r = runner.invoke(app, ["run", str(cfg), "--out", str(tmp_path / "o2")],
                      catch_exceptions=False)
    assert r.exit_code == 2 and "checks.0" in r.output and "loads" in r.output, r.output
    assert not (tmp_path / "o2").exists()


def test_link_weights_deflect_a_serial_arm(tmp_path):
    """Link masses: the deflection is the tool wrench's C w plus the links' own weight's
    (serial_body_deflection, checked against the FE model in test_compliance_fe.py)."""
    from screwerr.config import load_config
    from screwerr.propagation.compliance import serial_body_deflection
    from screwerr.propagation.loads import serial_link_wrenches
    from screwerr.study import prepare

    text = (ARM + LOADS % "5" + "  links: {j2: {mass: 8, cog: [-200, 0, 0]}, j3: {mass: 4}}\n"
            + COMPLIANCE)
    out = run(tmp_path, "lm", text)
    s = read(out, "summary.parquet")
    d_tool = deflection_from_files(out)
    cfg = tmp_path / "lm.yaml"
    plan = prepare(load_config(cfg), out=tmp_path / "x")
    chain, q = plan.chain, plan.propagator.q
    links = {k: {"mass": v.mass, "cog": v.cog_point, "inertia": v.inertia_matrix()}
             for k, v in plan.cfg.loads.link_masses.items()}
    bodies = serial_link_wrenches(chain, q, links=links)
    from screwerr.model import elastic as el
    from screwerr.mechanics import _beams

    comp = plan.cfg.compliance
    elems = el.serial_elements(chain, comp.joint_stiffness, _beams(comp))
    d_links = serial_body_deflection(chain, q, elems, bodies)
    assert np.abs(d_links[:, 2]).max() > 0.01 * np.abs(d_tool[:, 2]).max()
    np.testing.assert_allclose(s["dz_el_mm_mean"], d_tool[:, 2] + d_links[:, 2],
                               rtol=1e-9, atol=1e-13)
    rec = json.loads((out / "run.json").read_text())
    assert rec["loads"]["link_weight_deflection_max_mm"] == pytest.approx(
        float(np.linalg.norm(d_links[:, :3], axis=1).max()))
