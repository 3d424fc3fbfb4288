"""Platform-pose trajectories: cartesian-grid, cartesian-path (lines, arcs, full circle),
pose files; config models validated on their own."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from pydantic import ValidationError

from screwerr.maths import lie
from screwerr.config._fields import CONTEXT, Context
from screwerr.config.platform import CartesianGrid, CartesianPath
from screwerr.errors import ConfigError, InputError
from screwerr.trajectory.platform import (PlatformTrajectory, arc_geometry, from_config,
                                          read_pose_file)

DEG = math.pi / 180


def grid(**kw) -> PlatformTrajectory:
    return from_config(CartesianGrid.model_validate({"kind": "cartesian-grid", **kw}))


def path(**kw) -> PlatformTrajectory:
    return from_config(CartesianPath.model_validate({"kind": "cartesian-path", **kw}))


def problem(model, data) -> tuple[tuple, str]:
    """(key path, message) of the first problem validating ``data``."""
    with pytest.raises(ValidationError) as info:
        model.model_validate(data)
    err = info.value.errors()[0]
    assert err["type"] == "screwerr", err
    return tuple(err["loc"]) + tuple(err["ctx"].get("sub") or ()), err["ctx"]["message"]


@pytest.fixture
def units_m_rad():
    token = CONTEXT.set(Context(length="m", angle="rad"))
    yield
    CONTEXT.reset(token)


def rot(rpy) -> np.ndarray:
    return lie.rpy_matrix(np.asarray(rpy, dtype=float))


# -- cartesian-grid ---------------------------------------------------------------------------
def test_grid_counts_order_and_fixed_orientation():
    tr = grid(x={"from": 0, "to": 20, "steps": 3}, y=[-5, 5], z=[100, 110, 120, 130],
              rpy=[10, -20, 30], dt=0.5)
    assert tr.n_poses == 3 * 2 * 4 and tr.poses.shape == (24, 4, 4)
    xs, ys, zs = [0, 10, 20], [-5, 5], [100, 110, 120, 130]
    expected = np.array([[x, y, z] for x in xs for y in ys for z in zs], dtype=float)
    np.testing.assert_array_equal(tr.poses[:, :3, 3], expected)       # x slowest, z fastest
    np.testing.assert_array_equal(tr.poses[:, :3, :3],
                                  np.broadcast_to(rot(np.array([10, -20, 30]) * DEG), (24, 3, 3)))
    np.testing.assert_array_equal(tr.poses[:, 3], np.broadcast_to([0, 0, 0, 1.0], (24, 4)))
    np.testing.assert_allclose(tr.t_s, np.arange(24) * 0.5)


def test_plane_grid_and_defaults():
    tr = grid(x={"from": -10, "to": 10, "steps": 5}, y={"from": 0, "to": 1, "steps": 2}, z=400)
    assert tr.n_poses == 10
    assert np.all(tr.poses[:, 2, 3] == 400.0)
    assert tr.poses[0, 0, 3] == -10.0 and tr.poses[-1, 0, 3] == 10.0   # ends exact
    np.testing.assert_array_equal(tr.poses[:, :3, :3], np.broadcast_to(np.eye(3), (10, 3, 3)))
    np.testing.assert_array_equal(tr.t_s, np.arange(10.0))


def test_grid_units(units_m_rad):
    g = CartesianGrid.model_validate({"kind": "cartesian-grid", "x": "12 um", "y": [0.5, "3 mm"],
                                      "z": {"from": 0, "to": "1 m", "steps": 2},
                                      "rpy": [0, 0, "90 deg"]})
    assert g.x == (0.012,) and g.y == (500.0, 3.0) and g.z == (0.0, 1000.0)
    assert g.rpy[2] == pytest.approx(math.pi / 2)


# -- cartesian-path: lines and slerp ------------------------------------------------------------
def test_path_steps_linear_positions_and_slerp():
    pts = np.array([[0, 0, 500], [100, 0, 500], [100, 50, 450]], dtype=float)
    rpys = np.array([[0, 0, 0], [10, 0, 40], [-5, 20, 40]], dtype=float)
    steps = 8
    tr = path(points=pts.tolist(), orientations=rpys.tolist(), steps=steps, dt=0.1)
    assert tr.n_poses == 2 * steps + 1
    Rw = rot(rpys * DEG)
    for k in range(3):                                   # waypoints exact, bit for bit
        np.testing.assert_array_equal(tr.poses[k * steps, :3, 3], pts[k])
        np.testing.assert_array_equal(tr.poses[k * steps, :3, :3], Rw[k])
    f = np.arange(steps) / steps
    for k in range(2):
        seg = tr.poses[k * steps:(k + 1) * steps + 1]
        lin = pts[k] + np.append(f, 1.0)[:, None] * (pts[k + 1] - pts[k])
        np.testing.assert_allclose(seg[:, :3, 3], lin, atol=1e-12)
        # constant angular rate along the geodesic
        step_angles = lie.rotation_angle(seg[1:, :3, :3], seg[:-1, :3, :3])
        total = lie.rotation_angle(Rw[k + 1], Rw[k])
        np.testing.assert_allclose(step_angles, total / steps, rtol=1e-9)
        # against scipy's slerp
        from scipy.spatial.transform import Rotation, Slerp
        ref = Slerp([0, 1], Rotation.from_matrix(Rw[k:k + 2]))(np.append(f, 1.0)).as_matrix()
        np.testing.assert_allclose(seg[:, :3, :3], ref, atol=1e-12)
    np.testing.assert_allclose(tr.t_s, np.arange(tr.n_poses) * 0.1)


def test_path_without_steps_and_default_orientation():
    tr = path(points=[[0, 0, 0], [1, 2, 3]])
    assert tr.n_poses == 2
    np.testing.assert_array_equal(tr.poses[:, :3, :3], np.broadcast_to(np.eye(3), (2, 3, 3)))
    assert path(points=[[1, 2, 3]], steps=5).n_poses == 1


def test_path_units(units_m_rad):
    p = CartesianPath.model_validate({"kind": "cartesian-path", "points": [[1, "12 um", 0]],
                                      "orientations": [[0.5, "90 deg", 0]]})
    assert p.points[0] == (1000.0, 0.012, 0.0)
    assert p.orientations[0][0] == 0.5 and p.orientations[0][1] == pytest.approx(math.pi / 2)


# -- arcs --------------------------------------------------------------------------------------
def _tilted(pts: np.ndarray) -> np.ndarray:
    """Points rotated into a tilted plane and shifted, to keep the tests general."""
    return pts @ rot([0.3, -0.7, 1.1]).T + np.array([12.0, -40.0, 700.0])


@pytest.mark.parametrize("form", ["centre", "via"])
def test_arc_segments_stay_on_circle(form):
    r, c = 80.0, np.zeros(3)
    ang = np.array([0.0, 100.0, 160.0]) * DEG
    flat = np.stack([r * np.cos(ang), r * np.sin(ang), np.zeros(3)], axis=-1)
    pts, centre = _tilted(flat), _tilted(c[None])[0]
    if form == "centre":
        segs = [{"circle": {"centre": centre.tolist()}}, "line"]
    else:
        mid = _tilted(np.array([[r * math.cos(50 * DEG), r * math.sin(50 * DEG), 0]]))[0]
        segs = [{"circle": {"via": mid.tolist()}}, "line"]
    steps = 10
    tr = path(points=pts.tolist(), steps=steps, segments=segs)
    arc = tr.poses[:steps + 1, :3, 3]
    np.testing.assert_allclose(np.linalg.norm(arc - centre, axis=1), r, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(arc[0], pts[0])
    np.testing.assert_array_equal(arc[-1], pts[1])
    # evenly spaced in angle over the shorter 100 deg arc; the middle pose is at 50 deg
    chords = np.linalg.norm(np.diff(arc, axis=0), axis=1)
    np.testing.assert_allclose(chords, 2 * r * math.sin(10 * DEG / 2), rtol=1e-9)
    mid = _tilted(np.array([[r * math.cos(50 * DEG), r * math.sin(50 * DEG), 0]]))[0]
    np.testing.assert_allclose(arc[steps // 2], mid, atol=1e-9)
    line = tr.poses[steps:, :3, 3]                        # the second segment stays straight
    np.testing.assert_allclose(line, pts[1] + np.linspace(0, 1, steps + 1)[:, None]
                               * (pts[2] - pts[1]), atol=1e-9)


def test_arc_via_takes_the_long_way():
    g = arc_geometry([10, 0, 0], [0, 10, 0], via=[-10, 0, 0])
    assert g.phi == pytest.approx(1.5 * math.pi)
    tr = path(points=[[10, 0, 0], [0, 10, 0]], steps=6,
              segments=[{"circle": {"via": [-10, 0, 0]}}])
    p = tr.poses[:, :3, 3]
    np.testing.assert_allclose(np.linalg.norm(p, axis=1), 10.0, atol=1e-9)
    # +x -> via -x -> +y turns clockwise about z, 45 deg a step
    np.testing.assert_allclose(p[2], [0, -10, 0], atol=1e-9)
    np.testing.assert_allclose(p[4], [-10, 0, 0], atol=1e-9)
    g2 = arc_geometry([10, 0, 0], [0, 10, 0], centre=[0, 0, 0])
    assert g2.phi == pytest.approx(0.5 * math.pi)


# -- full circle -------------------------------------------------------------------------------
def test_full_circle():
    n, r, c = 12, 50.0, np.array([1.0, 2.0, 300.0])
    normal = np.array([0.0, 1.0, 1.0])
    tr = path(circle={"centre": c.tolist(), "radius": r, "normal": normal.tolist(), "steps": n},
              orientations=[[0, 0, 45]])
    assert tr.n_poses == n
    p = tr.poses[:, :3, 3]
    nz = normal / np.linalg.norm(normal)
    np.testing.assert_allclose(np.linalg.norm(p - c, axis=1), r, atol=1e-9)
    np.testing.assert_allclose((p - c) @ nz, 0.0, atol=1e-9)
    np.testing.assert_allclose(p[0], c + r * np.array([1.0, 0.0, 0.0]), atol=1e-12)  # +x in plane
    closed = np.vstack([p, p[:1]])                    # the loop closes; no repeated pose
    np.testing.assert_allclose(np.linalg.norm(np.diff(closed, axis=0), axis=1),
                               2 * r * math.sin(math.pi / n), rtol=1e-9)
    # right-handed about the normal
    assert np.dot(np.cross(p[0] - c, p[1] - c), nz) > 0
    np.testing.assert_allclose(tr.poses[:, :3, :3],
                               np.broadcast_to(rot([0, 0, 45 * DEG]), (n, 3, 3)))
    # normal along x: start from +y
    tr2 = path(circle={"centre": [0, 0, 0], "radius": "2 mm", "normal": [-3, 0, 0], "steps": 4})
    np.testing.assert_allclose(tr2.poses[0, :3, 3], [0, 2, 0], atol=1e-12)


# -- errors ---------------------------------------------------------------------------------------
def test_unknown_keys_with_did_you_mean():
    loc, msg = problem(CartesianGrid, {"kind": "cartesian-grid", "x": 0, "y": 0, "z": 0,
                                       "rpz": [0, 0, 0]})
    assert loc == ("rpz",) and "did you mean 'rpy'" in msg
    loc, msg = problem(CartesianGrid, {"kind": "cartesian-grid", "x": {"from": 0, "to": 1,
                                       "stpes": 3}, "y": 0, "z": 0})
    assert loc == ("x", "stpes") and "did you mean 'steps'" in msg
    loc, msg = problem(CartesianPath, {"kind": "cartesian-path", "points": [[1, 0, 0], [0, 1, 0]],
                                       "segments": [{"circle": {"center": [0, 0, 0]}}]})
    assert loc == ("segments", 0, "circle", "center") and "did you mean 'centre'" in msg
    loc, msg = problem(CartesianPath, {"kind": "cartesian-path", "points": [[1, 0, 0], [0, 1, 0]],
                                       "segments": ["arc"]})
    assert loc == ("segments", 0) and "unknown segment 'arc'" in msg


@pytest.mark.parametrize("seg, text", [
    ({"circle": {"centre": [0, 0, 0]}}, "not equidistant"),
    ({"circle": {"centre": [5, 0, 0]}}, "colinear"),
    ({"circle": {"via": [5, 0, 0]}}, "colinear"),
    ({"circle": {"via": [10, 0, 0]}}, "distinct"),
    ({"circle": {"centre": [0, 0, 0], "via": [1, 1, 0]}}, "exactly one"),
])
def test_bad_arcs(seg, text):
    end = [0, 10.1, 0] if "not" in text else [0, 0, 0]
    loc, msg = problem(CartesianPath, {"kind": "cartesian-path", "points": [[10, 0, 0], end],
                                       "steps": 4, "segments": [seg]})
    assert loc[:3] == ("segments", 0, "circle") and text in msg


def test_arc_about_centre_tolerates_tiny_radius_mismatch():
    tr = path(points=[[10, 0, 0], [0, 10 * (1 + 5e-7), 0]], steps=4,
              segments=[{"circle": {"centre": [0, 0, 0]}}])
    assert tr.poses[-1, 1, 3] == 10 * (1 + 5e-7)


@pytest.mark.parametrize("data, where, text", [
    ({"points": []}, ("points",), "non-empty list"),
    ({"points": [[0, 0]]}, ("points", 0), "3 lengths"),
    ({}, (), "expected points"),
    ({"points": [[0, 0, 0], [1, 0, 0]], "orientations": [[0, 0, 0]]}, ("orientations",),
     "one orientation per point"),
    ({"points": [[0, 0, 0], [1, 0, 0]], "segments": ["line", "line"]}, ("segments",),
     "one segment per pair"),
    ({"points": [[0, 0, 0], [1, 0, 0]], "steps": 2_000_000}, ("steps",), "at most"),
    ({"points": [[0, 0, 0]], "circle": {"centre": [0, 0, 0], "radius": 1, "normal": [0, 0, 1],
                                        "steps": 8}}, ("circle",), "not both"),
    ({"circle": {"centre": [0, 0, 0], "radius": 1, "normal": [0, 0, 1], "steps": 2}},
     ("circle", "steps"), "at least 3"),
    ({"circle": {"centre": [0, 0, 0], "radius": 0, "normal": [0, 0, 1], "steps": 8}},
     ("circle", "radius"), "> 0"),
    ({"circle": {"centre": [0, 0, 0], "radius": 1, "normal": [0, 0, 0], "steps": 8}},
     ("circle", "normal"), "non-zero"),
    ({"circle": {"centre": [0, 0, 0], "radius": 1, "normal": [0, 0, 1], "steps": 8},
      "steps": 3}, ("steps",), "full circle"),
])
def test_path_problems(data, where, text):
    loc, msg = problem(CartesianPath, {"kind": "cartesian-path", **data})
    assert loc == where and text in msg, (loc, msg)


@pytest.mark.parametrize("data, where, text", [
    ({"x": {"from": 0, "to": 1, "steps": 1}}, ("x", "steps"), "≥ 2"),
    ({"x": []}, ("x",), "at least one"),
    ({"x": [0, "1 deg"]}, ("x", 1), "length"),
    ({"x": {"from": 0, "to": 1, "steps": 1000}, "y": {"from": 0, "to": 1, "steps": 1001}},
     (), "at most 1,000,000"),
])
def test_grid_problems(data, where, text):
    loc, msg = problem(CartesianGrid, {"kind": "cartesian-grid", "x": 0, "y": 0, "z": 0, **data})
    assert loc == where and text in msg, (loc, msg)


def test_json_schema():
    assert "GridRange" in str(CartesianGrid.model_json_schema())
    assert "FullCircle" in str(CartesianPath.model_json_schema())


def test_dump_round_trip():
    data = {"kind": "cartesian-path", "points": [[10, 0, 0], [0, 10, 0], [0, 20, 0]], "steps": 3,
            "segments": [{"circle": {"centre": [0, 0, 0]}}, "line"], "orientations":
            [[0, 0, 0]] * 3}
    token = CONTEXT.set(Context(angle="rad"))
    try:
        p = CartesianPath.model_validate(data)
        again = CartesianPath.model_validate(p.model_dump())
    finally:
        CONTEXT.reset(token)
    assert again == p


# -- pose files --------------------------------------------------------------------------------
def test_pose_file_csv_with_unit_suffixes(tmp_path):
    f = tmp_path / "poses.csv"
    f.write_text("t_s,x_mm,y_m,z_mm,roll_deg,pitch_rad,yaw_deg,extra\n"
                 "0.0,1,0.002,500,10,0.1,30,foo\n"
                 "0.5,2,0.003,510,0,0,-30,bar\n")
    poses, t = read_pose_file(f)
    np.testing.assert_array_equal(t, [0.0, 0.5])
    np.testing.assert_allclose(poses[:, :3, 3], [[1, 2, 500], [2, 3, 510]])
    ref = lie.xyz_rpy_transform([[1, 2, 500], [2, 3, 510]],
                                [[10 * DEG, 0.1, 30 * DEG], [0, 0, -30 * DEG]])
    np.testing.assert_allclose(poses, ref, atol=1e-12)


def test_pose_file_defaults_renames_and_from_config(tmp_path):
    from screwerr.config.schema import FileTrajectory
    f = tmp_path / "p.csv"
    f.write_text("X_pos,Y_pos,Z_pos,yaw\n0.1,0.2,0.5,1.5\n0.1,0.2,0.6,0\n")
    units = SimpleNamespace(length="m", angle="rad")
    poses, t = read_pose_file(f, {"x": "X_pos", "y": "Y_pos", "z": "Z_pos"}, None, 0.25, units)
    np.testing.assert_allclose(poses[:, :3, 3], [[100, 200, 500], [100, 200, 600]])
    np.testing.assert_allclose(poses[0, :3, :3], rot([0, 0, 1.5]), atol=1e-15)
    np.testing.assert_array_equal(t, [0.0, 0.25])
    traj = FileTrajectory.model_validate({"kind": "file", "path": str(f), "dt": 2,
                                          "columns": ["X_pos", "Y_pos", "Z_pos"]})
    tr = from_config(traj, units)
    np.testing.assert_allclose(tr.poses, poses)
    np.testing.assert_array_equal(tr.t_s, [0.0, 2.0])


def test_pose_file_parquet(tmp_path):
    import pandas as pd
    f = tmp_path / "p.parquet"
    pd.DataFrame({"x": [1.0, 2.0], "y": [0.0, 0.0], "z_um": [500.0, 600.0],
                  "time": [0.0, 0.1]}).to_parquet(f)
    poses, t = read_pose_file(f, time_column="time")
    np.testing.assert_allclose(poses[:, 2, 3], [0.5, 0.6])
    np.testing.assert_array_equal(t, [0.0, 0.1])


@pytest.mark.parametrize("text, needles", [
    ("x,y\n1,2\n", ["missing column for z", "x, y"]),
    ("x,y,z\n1,2,3\n4,nan,6\n", ["column 'y'", "row 2", "finite number"]),
    ("x,y,z\n1,2,3\n4,5,abc\n", ["column 'z'", "row 2", "'abc'", "a length in mm"]),
    ("x,y,z,roll_deg\n1,2,3,inf\n", ["column 'roll_deg'", "row 1", "an angle in deg"]),
    ("x,x_mm,y,z\n1,1,2,3\n", ["x, x_mm"]),
    ("x,y,z\n", ["no rows"]),
    ("", ["is empty"]),
])
def test_pose_file_bad_data(tmp_path, text, needles):
    f = tmp_path / "bad.csv"
    f.write_text(text)
    with pytest.raises(InputError) as info:
        read_pose_file(f)
    msg = str(info.value)
    assert str(f) in msg
    for needle in needles:
        assert needle in msg, msg


def test_pose_file_unreadable_and_bad_columns(tmp_path):
    f = tmp_path / "junk.parquet"
    f.write_bytes(b"this is not parquet")
    with pytest.raises(InputError, match="cannot be read"):
        read_pose_file(f, config_file="cfg.yaml")
    g = tmp_path / "ok.csv"
    g.write_text("x,y,z\n1,2,3\n")
    with pytest.raises(InputError, match="missing column 'Q'"):
        read_pose_file(g, {"x": "Q"})
    with pytest.raises(InputError, match="missing time column 'time'"):
        read_pose_file(g, time_column="time")
    with pytest.raises(ConfigError, match="did you mean 'roll'"):
        read_pose_file(g, {"rol": "x"})
    with pytest.raises(ConfigError, match="3 column names"):
        read_pose_file(g, ["x", "y"])
