"""docs/model.md section 7 (the frame and sign of every sampled parameter) and
docs/config.md, checked by doing what they say: take a run's ``samples.parquet``,
rebuild the perturbed mechanism by hand from the documented frames and signs
(independent closures solved with scipy, no screwerr kinematics) and compare with
``cloud.parquet``; the Gaussian copula's Pearson correlation on uniform marginals; the
ISO 9283 per-axis and norm figures; the quantile mode under ``samples: auto``."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation
from typer.testing import CliRunner

from screwerr.cli.main import app

ROOT = Path(__file__).resolve().parents[1]
EZ = np.array([0.0, 0.0, 1.0])
COLS = ["dx_mm", "dy_mm", "dz_mm", "rx_rad", "ry_rad", "rz_rad"]


def run(tmp_path, config, *sets, samples=3):
    out = tmp_path / "out"
    args = ["run", str(ROOT / "configs" / config), "--out", str(out), "--model", "exact",
            "--set", "checks=[]"] + ([] if samples is None else ["--samples", str(samples)])
    for s in sets:
        args += ["--set", s]
    r = CliRunner().invoke(app, args, catch_exceptions=False)
    assert r.exit_code == 0, r.output
    return pd.read_parquet(out / "samples.parquet"), pd.read_parquet(out / "cloud.parquet")


def solve(residual, x0):
    sol = least_squares(residual, x0, xtol=1e-15, ftol=1e-15, gtol=1e-15)
    assert np.abs(sol.fun).max() < 1e-9
    return sol.x


def sphere(c, z, phi):
    """The documented ball direction: c (sqrt(1 - z^2) cos phi, sqrt(1 - z^2) sin phi, z)."""
    rho = math.sqrt(1.0 - z * z)
    return c * np.array([rho * math.cos(phi), rho * math.sin(phi), z])


def cloud_row(cloud, s, p):
    row = cloud[(cloud["sample"] == s) & (cloud["pose"] == p)]
    return row[COLS].to_numpy(float)[0]


# -- Delta (configs/delta-seed003.yaml: R 200, r 50, La 400, Lb 950, a1 = a2 = 40) --------
R, r, LA, LB, A1, A2 = 200.0, 50.0, 400.0, 950.0, 40.0, 40.0
DELTA_POSES = [(-300.0, 200.0, 800.0), (250.0, -100.0, 900.0)]


def chain_axes(i):
    ph = 2 * math.pi * i / 3
    return np.array([math.cos(ph), math.sin(ph), 0.0]), np.array([-math.sin(ph),
                                                                    math.cos(ph), 0.0])


def delta_arm_angles(p):
    """Nominal arm angles (from the base plane, positive towards +z; elbows out)."""
    out = []
    for i in range(3):
        u, t = chain_axes(i)
        f = lambda a: [np.linalg.norm(p + r * u + A2 * t - R * u - LA * (
            math.cos(a[0]) * u + math.sin(a[0]) * EZ) - A1 * t) - LB]
        out.append(solve(f, [0.3])[0])
    return out


def delta_fk(p0, elbow_off=None, platform_off=None):
    """Perturbed platform (dp, rotation vector) with the arms at their nominal commands.

    elbow_off[(i, k)]: world offset of rod k's end at chain i's elbow (relative to the arm);
    platform_off[(i, k)]: offset of the rod's end from its platform socket, platform frame.
    """
    elbow_off, platform_off = elbow_off or {}, platform_off or {}
    th = delta_arm_angles(p0)

    def res(x):
        p, Q = x[:3], Rotation.from_rotvec(x[3:]).as_matrix()
        out = []
        for i in range(3):
            u, t = chain_axes(i)
            for k, s in ((1, 1.0), (2, -1.0)):
                E = (R * u + LA * (math.cos(th[i]) * u + math.sin(th[i]) * EZ) + s * A1 * t
                     + elbow_off.get((i, k), 0.0))
                P = p + Q @ (r * u + s * A2 * t + platform_off.get((i, k), 0.0))
                out.append(np.linalg.norm(P - E) - LB)
        return out

    x = solve(res, np.r_[p0, 0.0, 0.0, 0.0])
    return np.r_[x[:3] - p0, x[3:]], th


def arm_frame(i, th):
    """model.md: an elbow ball's frame turns with the arm: x along the arm, y = z_base
    turned with it, z = -t_i (the arm axis)."""
    u, t = chain_axes(i)
    return np.column_stack([math.cos(th) * u + math.sin(th) * EZ,
                            -math.sin(th) * u + math.cos(th) * EZ, -t])


def delta_run(tmp_path, tolerance):
    traj = "trajectory={kind: cartesian-path, points: %s}" % [list(p) for p in DELTA_POSES]
    return run(tmp_path, "delta-seed003.yaml", f"tolerances=[{tolerance}]", traj)


def test_delta_elbow_ball_turns_with_the_arm(tmp_path):
    samples, cloud = delta_run(tmp_path, "{source: ball-clearance, balls: [c1.rod1.elbow], "
                                         "value: 0.1}")
    for s in range(3):
        v = sphere(0.1, samples.at[s, "ball-clearance.c1.rod1.elbow.z"],
                   samples.at[s, "ball-clearance.c1.rod1.elbow.phi_rad"])
        for p, p0 in enumerate(DELTA_POSES):
            th = delta_arm_angles(np.array(p0))
            want = cloud_row(cloud, s, p)
            # the rod's end sits at the arm's socket + (arm frame) v
            got, _ = delta_fk(np.array(p0), elbow_off={(0, 1): arm_frame(0, th[0]) @ v})
            np.testing.assert_allclose(got, want, atol=1e-9)
            # the other sign, or the base frame, would be another sample
            wrong, _ = delta_fk(np.array(p0), elbow_off={(0, 1): -arm_frame(0, th[0]) @ v})
            assert np.abs(wrong - want).max() > 1e-3
            wrong, _ = delta_fk(np.array(p0), elbow_off={(0, 1): v})
            assert np.abs(wrong - want).max() > 1e-3


def test_delta_platform_ball_sits_in_the_chain_frame(tmp_path):
    # contact: false, so the length is c s^(1/3) too
    samples, cloud = delta_run(tmp_path, "{source: ball-clearance, balls: [c2.rod2.platform],"
                                         " value: 0.1, contact: false}")
    u, t = chain_axes(1)
    chain_frame = np.column_stack([u, t, EZ])           # (u_i, t_i, z), fixed to the platform
    for s in range(3):
        c = 0.1 * np.cbrt(samples.at[s, "ball-clearance.c2.rod2.platform.s"])
        assert 0 < c < 0.1
        v = sphere(c, samples.at[s, "ball-clearance.c2.rod2.platform.z"],
                   samples.at[s, "ball-clearance.c2.rod2.platform.phi_rad"])
        for p, p0 in enumerate(DELTA_POSES):
            want = cloud_row(cloud, s, p)
            # the platform moves by +v from the rod's end: the rod's end sits at socket - v
            got, _ = delta_fk(np.array(p0), platform_off={(1, 2): -chain_frame @ v})
            np.testing.assert_allclose(got, want, atol=1e-9)
            wrong, _ = delta_fk(np.array(p0), platform_off={(1, 2): chain_frame @ v})
            assert np.abs(wrong - want).max() > 1e-3


def test_delta_arm_pin_clearance_direction(tmp_path):
    samples, cloud = delta_run(tmp_path, "{source: clearance, joints: [c3.arm], "
                                         "value: 0.2}")
    u, t = chain_axes(2)
    for s in range(3):
        e = 0.5 * max(samples.at[s, "clearance.c3.arm.hole_mm"]
                      - samples.at[s, "clearance.c3.arm.pin_mm"], 0.0)
        assert e == pytest.approx(0.1)
        phi = samples.at[s, "clearance.c3.arm.phi_rad"]
        # the arm (both rods' elbows) moves by e (cos phi u_i + sin phi z), base-fixed
        off = e * (math.cos(phi) * u + math.sin(phi) * EZ)
        for p, p0 in enumerate(DELTA_POSES):
            got, _ = delta_fk(np.array(p0), elbow_off={(2, 1): off, (2, 2): off})
            np.testing.assert_allclose(got, cloud_row(cloud, s, p), atol=1e-9)


# -- Gough-Stewart: explicit anchors, legs l1..l6 ---------------------------------------------
GS_B = [[300 * math.cos(a), 300 * math.sin(a), 0.0] for a in np.radians(
    [-10, 10, 110, 130, 230, 250])]
GS_P = [[150 * math.cos(a), 150 * math.sin(a), 0.0] for a in np.radians(
    [-50, 50, 70, 170, 190, 290])]
GS_POSES = [((30.0, -20.0, 420.0), (3.0, -2.0, 4.0)), ((-10.0, 40.0, 380.0), (0.0, 5.0, -3.0))]


def gs_rot(rpy_deg):
    return Rotation.from_euler("xyz", rpy_deg, degrees=True).as_matrix()   # Rz Ry Rx


def test_gough_stewart_frames(tmp_path):
    mech = ("mechanism={kind: gough-stewart, base_points: %s, platform_points: %s, "
            "home: {xyz: [0, 0, 400], rpy: [0, 0, 0]}}" % (GS_B, GS_P))
    traj = ("trajectory={kind: cartesian-path, points: %s, orientations: %s}"
            % ([list(p) for p, _ in GS_POSES], [list(o) for _, o in GS_POSES]))
    tols = ("tolerances=[{source: ball-clearance, balls: [l1.platform], value: 0.05},"
            "{source: structural, legs: [l4], params: {px: 0.05, py: 0.05, pz: 0.05}},"
            "{source: structural, legs: [l5], params: {bx: 0.05, by: 0.05, bz: 0.05}},"
            "{source: structural, legs: [l6], params: {L0: 0.05}}]")
    samples, cloud = run(tmp_path, "gough-stewart.yaml", mech, traj, tols)
    B, Pp = np.array(GS_B), np.array(GS_P)
    for s in range(3):
        g = lambda k: samples.at[s, k]
        # the leg's ball centre sits at the platform socket - v, v in the platform frame
        v1 = sphere(0.05, g("ball-clearance.l1.platform.z"),
                    g("ball-clearance.l1.platform.phi_rad"))
        p4 = np.array([g(f"structural.l4.p{a}_mm") for a in "xyz"])   # anchor, platform frame
        b5 = np.array([g(f"structural.l5.b{a}_mm") for a in "xyz"])   # anchor, base frame
        L0 = g("structural.l6.L0_mm")                                 # the leg longer by L0
        for p, (xyz, rpy) in enumerate(GS_POSES):
            p0, Q0 = np.array(xyz), gs_rot(rpy)
            length = [np.linalg.norm(p0 + Q0 @ Pp[i] - B[i]) for i in range(6)]
            length[5] += L0
            base = [B[i] + (b5 if i == 4 else 0) for i in range(6)]
            anchor = [Pp[i] - (v1 if i == 0 else 0) + (p4 if i == 3 else 0) for i in range(6)]

            def res(x):
                Q = Rotation.from_rotvec(x[3:]).as_matrix() @ Q0
                return [np.linalg.norm(x[:3] + Q @ anchor[i] - base[i]) - length[i]
                        for i in range(6)]

            x = solve(res, np.r_[p0, 0.0, 0.0, 0.0])
            np.testing.assert_allclose(np.r_[x[:3] - p0, x[3:]], cloud_row(cloud, s, p),
                                       atol=1e-9)


def test_gough_stewart_u_pin_phi_reference_is_one_rule():
    """phi = 0 of each U pin lies along the other pin (at home), on every leg."""
    from screwerr.config.loader import load_config

    mech = load_config(ROOT / "configs" / "gough-stewart.yaml").mechanism.model()
    seen = {1: set(), 2: set()}
    for i, limb in enumerate(mech.limbs):
        q = limb.home_q[None]
        B = limb.chain.slot_transforms(q, [limb.sites["base"]])[0, 0][:3, 3]
        P = mech.home[:3, :3] @ np.array(mech.description["platform_points"][i]) \
            + mech.home[:3, 3]
        d = (P - B) / np.linalg.norm(P - B)
        a1 = np.cross(d, EZ) / np.linalg.norm(np.cross(d, EZ))
        for pin in (1, 2):
            A = limb.chain.slot_transforms(q, [mech.revolute[f"l{i + 1}.base.{pin}"][0].slot])
            x = A[0, 0, :3, 0]
            seen[pin].add((round(float(x @ d), 6), round(float(x @ a1), 6)))
            other = np.cross(d, a1) if pin == 1 else a1
            np.testing.assert_allclose(x, other / np.linalg.norm(other), atol=1e-12)
    assert len(seen[1]) == 1 and len(seen[2]) == 1, seen


# -- generic limbs (configs/hexa-generic.yaml, a 6-RSS Hexa) --------------------------------
def test_generic_limb_ball_and_pin_frames(tmp_path):
    import yaml

    cfg = yaml.safe_load((ROOT / "configs" / "hexa-generic.yaml").read_text())
    limbs = cfg["mechanism"]["limbs"]
    home = np.array(cfg["mechanism"]["home"]["xyz"], float)
    A = [np.array(lb["joints"][0]["point"], float) for lb in limbs]
    ax = [np.array(lb["joints"][0]["axis"], float) for lb in limbs]
    ax = [a / np.linalg.norm(a) for a in ax]
    E = [np.array(lb["joints"][1]["point"], float) for lb in limbs]
    P = [np.array(lb["joints"][2]["point"], float) - home for lb in limbs]   # platform frame
    L = [np.linalg.norm(P[i] + home - E[i]) for i in range(6)]
    poses = [((10.0, -5.0, 285.0), (2.0, -3.0, 1.0)), ((-8.0, 12.0, 275.0), (0.0, 4.0, -2.0))]
    samples, cloud = run(
        tmp_path, "hexa-generic.yaml",
        "tolerances=[{source: ball-clearance, balls: [l1.elbow, l2.platform], value: 0.1},"
        "{source: clearance, joints: [l3.arm], value: 0.2}]",
        "trajectory={kind: cartesian-path, points: %s, orientations: %s}"
        % ([list(p) for p, _ in poses], [list(o) for _, o in poses]))

    def elbow(i, q, v=0.0):
        # v: offset in the base axes at home, fixed to the arm (turning with it)
        return A[i] + rot(ax[i] * q) @ (E[i] - A[i] + v)

    # the R joint's frame: z the axis, x the base axis least aligned with it, made normal
    z3 = ax[2]
    x3 = np.eye(3)[int(np.argmin(np.abs(z3)))]
    x3 = x3 - z3 * (x3 @ z3)
    x3 /= np.linalg.norm(x3)
    y3 = np.cross(z3, x3)
    for s in range(3):
        g = lambda k: samples.at[s, k]
        v1 = sphere(0.1, g("ball-clearance.l1.elbow.z"), g("ball-clearance.l1.elbow.phi_rad"))
        v2 = sphere(0.1, g("ball-clearance.l2.platform.z"),
                    g("ball-clearance.l2.platform.phi_rad"))
        e3 = 0.5 * max(g("clearance.l3.arm.hole_mm") - g("clearance.l3.arm.pin_mm"), 0.0)
        f3 = g("clearance.l3.arm.phi_rad")
        for p, (xyz, rpy) in enumerate(poses):
            p0, Q0 = np.array(xyz), gs_rot(rpy)
            q = [solve(lambda v: [np.linalg.norm(p0 + Q0 @ P[i] - elbow(i, v[0])) - L[i]],
                       [0.0])[0] for i in range(6)]
            ends = [elbow(i, q[i], v1 if i == 0 else 0.0) for i in range(6)]
            ends[2] = ends[2] + e3 * (math.cos(f3) * x3 + math.sin(f3) * y3)   # base-fixed
            # a platform ball in the rod's frame: the rod becomes rod_home + v2
            length = list(L)
            length[1] = np.linalg.norm(P[1] + home - E[1] + v2)

            def res(x):
                Q = Rotation.from_rotvec(x[3:]).as_matrix() @ Q0
                return [np.linalg.norm(x[:3] + Q @ P[i] - ends[i]) - length[i]
                        for i in range(6)]

            x = solve(res, np.r_[p0, 0.0, 0.0, 0.0])
            np.testing.assert_allclose(np.r_[x[:3] - p0, x[3:]], cloud_row(cloud, s, p),
                                       atol=1e-9)


# -- spherical gearshift: axis tilts wx, wy in each joint's frame ---------------------------
def rot(w):
    return Rotation.from_rotvec(w).as_matrix()


def axis_rot(axis, a):
    return rot(np.asarray(axis, float) * a)


EX, EY = np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
# model.md: the joint frames (x, y, z; z the axis) at home, and what carries them
FRAMES = {"c1.j1": [EY, EZ, EX], "c1.j2": [EZ, EX, EY], "c1.j3": [EX, EY, EZ],
          "c2.j1": [EZ, EX, EY], "c2.j2": [EY, EZ, EX]}


def test_gearshift_axis_tilts(tmp_path):
    tips = [[0.0, 0.0, 150.0], [-36.5, 51.3, 136.2], [38.8, -20.0, 144.9]]
    samples, cloud = run(tmp_path, "gearshift.yaml",
                         "tolerances=[{source: structural, joints: all, "
                         "params: {wx: 0.2, wy: 0.2}, distribution: uniform}]",
                         "trajectory={kind: cartesian-path, points: %s}" % tips)
    for s in range(3):
        W = {j: np.column_stack(FRAMES[j]) @ np.array(
            [samples.at[s, f"structural.{j}.wx_rad"], samples.at[s, f"structural.{j}.wy_rad"],
             0.0]) for j in FRAMES}
        for p, tip in enumerate(tips):
            n = np.array(tip) / np.linalg.norm(tip)
            q2, c0 = math.atan2(n[0], n[2]), math.atan2(-n[1], math.hypot(n[0], n[2]))
            Q0 = axis_rot(EY, q2) @ axis_rot(EX, c0)            # chain 2: Ry(q2) Rx(c)
            q1, a0, b0 = solve(lambda v: (axis_rot(EX, v[0]) @ axis_rot(EY, v[1])
                                          @ axis_rot(EZ, v[2]) - Q0).ravel(), [0.0, 0.0, 0.0])

            # a tilt w at joint k turns everything beyond it by (its frame, carried) w,
            # about O, before the joint's own rotation
            def c1(a, b):
                return (rot(W["c1.j1"]) @ axis_rot(EX, q1) @ rot(W["c1.j2"])
                        @ axis_rot(EY, a) @ rot(W["c1.j3"]) @ axis_rot(EZ, b))

            def c2(c):
                return rot(W["c2.j1"]) @ axis_rot(EY, q2) @ rot(W["c2.j2"]) @ axis_rot(EX, c)

            a, b, c = solve(lambda v: (c1(v[0], v[1]) - c2(v[2])).ravel(), [a0, b0, c0])
            Q = c1(a, b)
            got = np.r_[(Q - Q0) @ [0.0, 0.0, 150.0],
                        Rotation.from_matrix(Q @ Q0.T).as_rotvec()]
            np.testing.assert_allclose(got, cloud_row(cloud, s, p), atol=1e-9)


# -- sampling.correlations: rho is the normal-score correlation ------------------------------
def test_copula_pearson_on_uniform_marginals(tmp_path):
    rho, n = 0.5, 131072
    samples, _ = run(tmp_path, "puma560.yaml",
                     "sampling.correlations=[{params: [actuation.j1.q_rad, actuation.j2.q_rad],"
                     f" rho: {rho}}}]", "output.cloud.samples=all",
                     "trajectory={kind: joint-waypoints, points: [[0, 0, 0, 0, 0, 0]]}",
                     "model=linear", samples=n)
    x, y = samples["actuation.j1.q_rad"], samples["actuation.j2.q_rad"]
    # the marginals are uniform on +-0.01 deg (the config's actuation entry)
    half = math.radians(0.01)
    assert x.min() >= -half and x.max() <= half
    np.testing.assert_allclose([x.std(), y.std()], half / math.sqrt(3), rtol=0.02)
    pearson = float(np.corrcoef(x, y)[0, 1])
    want = 6 / math.pi * math.asin(rho / 2)                     # 0.4826
    se = (1 - want ** 2) / math.sqrt(n)                          # ~0.0021
    assert abs(pearson - want) < 3 * se, (pearson, want)
    assert abs(pearson - rho) > 3 * se                           # and not rho itself


# -- ISO 9283: per-axis figures and the norm extension ----------------------------------------
def test_iso9283_per_axis_and_norm_figures():
    from screwerr.products.iso9283 import FIGURES, iso9283_block

    rng = np.random.default_rng(5)
    U, M, sig = 400, 200, 1e-4
    vals = np.zeros((U * M, 1, 8))
    vals[:, 0, 4:7] = rng.normal(0.0, sig, (U * M, 3)) + [2e-5, -3e-5, 0.0]
    vals[:, 0, 0:3] = rng.normal(0.0, 0.01, (U * M, 3))
    f = dict(zip(FIGURES, np.moveaxis(iso9283_block(vals, M)[:, 0], -1, 0)))
    v = vals[:M, 0, 4:7]                                  # unit 0, by hand
    np.testing.assert_allclose([f["APa_rad"][0], f["APb_rad"][0], f["APc_rad"][0]],
                               v.mean(axis=0), rtol=1e-12)     # signed mean angle error
    np.testing.assert_allclose([f["RPa_rad"][0], f["RPb_rad"][0], f["RPc_rad"][0]],
                               3 * v.std(axis=0, ddof=1), rtol=1e-12)
    for k in ("RPa_rad", "RPb_rad", "RPc_rad"):
        assert f[k].mean() / sig == pytest.approx(3.0, rel=0.01)
    # the norm figure reads mean + 3 S of the 3-D distance: 3.62 sigma for isotropic noise
    maxwell = 2 * math.sqrt(2 / math.pi) + 3 * math.sqrt(3 - 8 / math.pi)
    assert f["RPr_norm_rad"].mean() / sig == pytest.approx(maxwell, rel=0.01)
    assert maxwell == pytest.approx(3.62, abs=0.005)


# -- samples: auto: max_samples x poses decides whether quantiles are exact -------------------
@pytest.mark.parametrize("max_samples, method", [(20000, "exact"), (1000000, "histogram")])
def test_auto_samples_quantile_mode_follows_max_samples(tmp_path, max_samples, method):
    import json

    run(tmp_path, "puma560.yaml", "model=linear",
        "sampling={samples: auto, precision: {dpos_mm: 1.0, drot_rad: 1.0}, "
        f"max_samples: {max_samples}, seed: 1}}",
        "trajectory={kind: joint-waypoints, points: [[0, 0, 0, 0, 0, 0], "
        "[30, -20, 10, 0, 45, 0]], steps: 9}", samples=None)
    rec = json.loads((tmp_path / "out" / "run.json").read_text())
    # both stop after the first round: 8192 samples x 10 poses = 81920 <= 2e5
    assert rec["auto_samples"]["rounds"][-1]["samples"] == 8192
    assert rec["quantiles"]["method"].startswith(method)
