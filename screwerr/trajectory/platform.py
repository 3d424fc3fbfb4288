"""Platform-pose trajectories for parallel mechanisms: where the platform is driven.

Every kind yields ``poses`` (P, 4, 4), homogeneous base-to-platform transforms in mm,
and ``t_s`` (P,) in seconds, ``dt`` apart unless a file gives times:

- ``cartesian-grid``: every combination of the ``x``, ``y``, ``z`` values at one fixed
  orientation ``rpy``, in x-major order: ``x`` slowest, ``z`` fastest (pose
  ``(ix * ny + iy) * nz + iz``);
- ``cartesian-path``: waypoints ``points`` with ``orientations``; with ``steps``, each
  segment holds ``steps`` poses (``(W - 1) * steps + 1`` in all): positions along a line
  or a circular arc (``segments``), orientations by slerp (geodesic on SO(3), constant
  angular rate), waypoints exact; or a full ``circle`` of ``N`` poses;
- ``file``: CSV or Parquet, one row per pose (see :func:`read_pose_file`).

Orientations are roll, pitch, yaw about the fixed x, y, z axes:
``R = Rz(yaw) Ry(pitch) Rx(roll)`` (:func:`screwerr.maths.lie.rpy_matrix`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from screwerr.maths import lie
from screwerr.errors import ConfigError, InputError
from screwerr.maths.units import (LENGTH_UNITS, LIMITS, UNIT_SPELLINGS,
                                  check_magnitude, to_library)

__all__ = ["PlatformTrajectory", "Arc", "arc_geometry", "arc_points", "circle_points",
           "grid_positions", "path_poses", "from_config", "read_pose_file",
           "POSE_COLUMNS", "MAX_POSES", "MAX_FILE_BYTES", "check_file_size"]

MAX_POSES = 1_000_000
MAX_FILE_BYTES = 256 * 1024 * 1024     # a trajectory file: 1e6 poses take about 80 MB of CSV
POSE_COLUMNS = ("x", "y", "z", "roll", "pitch", "yaw")
_KIND = {"x": "length", "y": "length", "z": "length",
         "roll": "angle", "pitch": "angle", "yaw": "angle"}
_COLINEAR = 1e-9          # |sin| of the angle below which three points count as colinear
_EQUIDISTANT = 1e-6       # relative radius mismatch allowed for an arc about a centre


@dataclass(frozen=True)
class PlatformTrajectory:
    poses: np.ndarray   # (P, 4, 4) base -> platform, mm
    t_s: np.ndarray     # (P,) s

    @property
    def n_poses(self) -> int:
        return self.poses.shape[0]


# -- geometry ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Arc:
    """A circular arc ``c + r(f) (cos(f phi) u + sin(f phi) w)``, ``f`` in [0, 1].

    ``centre`` (3,) mm; ``u``, ``w`` (3,) orthonormal in the arc's plane, ``u`` towards the
    start; ``r0``, ``r1`` the start and end radii (mm, ``r`` linear in between);
    ``phi`` the swept angle (rad, right-handed about ``u x w``).
    """

    centre: np.ndarray
    u: np.ndarray
    w: np.ndarray
    r0: float
    r1: float
    phi: float


def _norm(v: np.ndarray) -> float:
    return float(np.sqrt(np.dot(v, v)))


def arc_geometry(p0, p1, *, centre=None, via=None) -> Arc:
    """The arc from ``p0`` to ``p1`` (3,) mm: through ``via``, or the shorter one about
    ``centre`` in the plane of the three points.  Raises :class:`ValueError` (with a
    message for the user) for colinear points, coincident points or, about ``centre``,
    end points whose distances from it differ by more than 1e-6 relative."""
    p0 = np.asarray(p0, dtype=np.float64)
    p1 = np.asarray(p1, dtype=np.float64)
    if (centre is None) == (via is None):
        raise ValueError("an arc takes exactly one of centre or via")
    if centre is not None:
        c = np.asarray(centre, dtype=np.float64)
        a, b = p0 - c, p1 - c
        r0, r1 = _norm(a), _norm(b)
        if r0 == 0.0 or r1 == 0.0:
            raise ValueError("an end point of the arc lies on the centre")
        if abs(r0 - r1) > _EQUIDISTANT * max(r0, r1):
            raise ValueError(f"the end points are not equidistant from the centre: "
                             f"{r0:.9g} mm and {r1:.9g} mm (allowed: 1e-6 relative)")
        n = np.cross(a, b)
        sn = _norm(n)
        if sn <= _COLINEAR * r0 * r1:
            what = ("the end points coincide" if np.dot(a, b) > 0 else
                    "the end points are opposite each other about the centre")
            raise ValueError(f"{what}, so the plane of the arc is undefined; expected two "
                             f"points and a centre that are not colinear")
        u = a / r0
        n = n / sn
        return Arc(c, u, np.cross(n, u), r0, r1, float(math.atan2(sn, float(np.dot(a, b)))))
    v = np.asarray(via, dtype=np.float64)
    ab, ac = v - p0, p1 - p0
    lab, lac, lbc = _norm(ab), _norm(ac), _norm(p1 - v)
    if min(lab, lac, lbc) == 0.0:
        raise ValueError("the start, via and end points of the arc must be distinct")
    n = np.cross(ab, ac)
    sn = _norm(n)
    if sn <= _COLINEAR * lab * lac:
        raise ValueError("the start, via and end points are colinear; expected three points "
                         "on a circle")
    # circumcentre of p0, v, p1
    a, b = p0 - p1, v - p1
    axb = np.cross(a, b)
    c = p1 + np.cross(np.dot(a, a) * b - np.dot(b, b) * a, axb) / (2.0 * np.dot(axb, axb))
    n = n / sn                                      # p0 -> via -> p1 turns about n
    u = (p0 - c) / _norm(p0 - c)
    w = np.cross(n, u)
    e = p1 - c
    phi = math.atan2(float(np.dot(e, w)), float(np.dot(e, u))) % (2.0 * math.pi)
    return Arc(c, u, w, _norm(p0 - c), _norm(e), float(phi))


def arc_points(arc: Arc, f: np.ndarray) -> np.ndarray:
    """Points of ``arc`` at fractions ``f`` (K,): (K, 3) mm."""
    f = np.asarray(f, dtype=np.float64)
    ang = f * arc.phi
    r = arc.r0 + f * (arc.r1 - arc.r0)
    return arc.centre + r[:, None] * (np.cos(ang)[:, None] * arc.u
                                      + np.sin(ang)[:, None] * arc.w)


def circle_points(centre, radius: float, normal, n: int) -> np.ndarray:
    """``n`` points (n, 3) mm evenly around a full circle, right-handed about ``normal``,
    the first at ``centre + radius * u``: ``u`` the projection of +x onto the circle's
    plane (of +y where the normal is along x); the last is not a repeat of the first."""
    c = np.asarray(centre, dtype=np.float64)
    nz = np.asarray(normal, dtype=np.float64)
    nz = nz / _norm(nz)
    u = np.array([1.0, 0.0, 0.0]) - nz[0] * nz
    if _norm(u) < 1e-6:
        u = np.array([0.0, 1.0, 0.0]) - nz[1] * nz
    u = u / _norm(u)
    w = np.cross(nz, u)
    ang = 2.0 * math.pi * np.arange(n) / n
    return c + radius * (np.cos(ang)[:, None] * u + np.sin(ang)[:, None] * w)


def grid_positions(xs, ys, zs) -> np.ndarray:
    """All combinations (nx * ny * nz, 3) mm, x slowest and z fastest."""
    X, Y, Z = np.meshgrid(np.asarray(xs, dtype=np.float64), np.asarray(ys, dtype=np.float64),
                          np.asarray(zs, dtype=np.float64), indexing="ij")
    return np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=-1)


def path_poses(points, rotations, steps: int | None, arcs: dict[int, Arc] | None = None,
               profile: str = "linear") -> np.ndarray:
    """Poses (P, 4, 4) mm along waypoints ``points`` (W, 3) mm with ``rotations``
    (W, 3, 3): the waypoints alone without ``steps``, else ``steps`` poses per segment,
    ``(W - 1) * steps + 1`` in all, positions linear (or along ``arcs[k]`` for segment
    ``k``), orientations by slerp ``R_k exp(f log(R_k^T R_k+1))``; waypoints exact. The
    segment parameter ``f`` runs at a constant rate (``profile`` ``linear``) or from rest
    to rest (``rest-to-rest``: ``10 f^3 - 15 f^4 + 6 f^5``)."""
    p = np.asarray(points, dtype=np.float64)
    R = np.asarray(rotations, dtype=np.float64)
    if not steps or p.shape[0] < 2:
        return lie.transform(R, p)
    f = np.arange(steps) / steps                                        # (S,)
    if profile == "rest-to-rest":
        f = f * f * f * (10.0 + f * (-15.0 + 6.0 * f))
    pos = p[:-1, None, :] + f[None, :, None] * (p[1:] - p[:-1])[:, None, :]   # (W-1, S, 3)
    for k, arc in (arcs or {}).items():
        pos[k] = arc_points(arc, f)
        pos[k, 0] = p[k]                                                # exact waypoint
    rel = lie.log_so3(np.swapaxes(R[:-1], -1, -2) @ R[1:])              # (W-1, 3)
    rot = R[:-1, None] @ lie.exp_so3(f[None, :, None] * rel[:, None, :])    # (W-1, S, 3, 3)
    pos = np.concatenate([pos.reshape(-1, 3), p[-1:]], axis=0)
    rot = np.concatenate([rot.reshape(-1, 3, 3), R[-1:]], axis=0)
    return lie.transform(rot, pos)


# -- from a validated config entry --------------------------------------------------------------
def _times(n: int, dt: float) -> np.ndarray:
    return np.arange(n) * float(dt)


def from_config(traj, units=None, config_file: str | None = None) -> PlatformTrajectory:
    """The platform trajectory of a validated ``trajectory`` entry (:class:`CartesianGrid`,
    :class:`CartesianPath` or the schema's ``FileTrajectory``); ``units`` (with
    ``length`` and ``angle``, default mm and deg) are the default units of a file."""
    kind = traj.kind
    if kind == "cartesian-grid":
        pos = grid_positions(traj.x, traj.y, traj.z)
        R = lie.rpy_matrix(np.asarray(traj.rpy, dtype=np.float64))
        poses = lie.transform(np.broadcast_to(R, (pos.shape[0], 3, 3)), pos)
        t = _times(pos.shape[0], traj.dt)
    elif kind == "cartesian-path":
        poses = _path(traj)
        t = _times(poses.shape[0], traj.dt)
    elif kind == "file":
        poses, t = read_pose_file(Path(traj.path), traj.columns, traj.time_column,
                                  traj.dt, units, config_file)
    else:
        raise ConfigError(f"trajectory kind {kind!r} is not a platform trajectory; expected "
                          f"cartesian-grid, cartesian-path or file",
                          file=config_file, path="trajectory.kind")
    return PlatformTrajectory(np.ascontiguousarray(poses, dtype=np.float64),
                              np.asarray(t, dtype=np.float64))


def _path(traj) -> np.ndarray:
    if traj.circle is not None:
        c = traj.circle
        pos = circle_points(c.centre, c.radius, c.normal, c.steps)
        rpy = traj.orientations[0] if traj.orientations else (0.0, 0.0, 0.0)
        R = lie.rpy_matrix(np.asarray(rpy, dtype=np.float64))
        return lie.transform(np.broadcast_to(R, (pos.shape[0], 3, 3)), pos)
    p = np.asarray(traj.points, dtype=np.float64).reshape(-1, 3)
    rpy = (np.asarray(traj.orientations, dtype=np.float64).reshape(-1, 3)
           if traj.orientations else np.zeros_like(p))
    arcs = {}
    for k, seg in enumerate(traj.segments or ()):
        if seg == "line":
            continue
        arcs[k] = arc_geometry(p[k], p[k + 1], centre=seg.circle.centre, via=seg.circle.via)
    return path_poses(p, lie.rpy_matrix(rpy), traj.steps, arcs, traj.profile)


# -- pose files ---------------------------------------------------------------------------------
def _column_map(columns: Any, config_file: str | None) -> dict[str, str]:
    """``columns:`` as a mapping quantity -> column name (a list: x, y, z[, roll, pitch, yaw])."""
    if columns is None:
        return {}
    if isinstance(columns, (list, tuple)):
        if len(columns) not in (3, 6):
            raise ConfigError(f"expected 3 column names (x, y, z) or 6 (x, y, z, roll, pitch, "
                              f"yaw) for platform poses, got {len(columns)}",
                              file=config_file, path="trajectory.columns")
        columns = dict(zip(POSE_COLUMNS, columns))
    if not isinstance(columns, dict):
        raise ConfigError(f"expected a mapping like {{x: X_pos, y: Y_pos, z: Z_pos}} or a list "
                          f"of column names, got {type(columns).__name__}",
                          file=config_file, path="trajectory.columns")
    for key, name in columns.items():
        if key not in POSE_COLUMNS:
            from screwerr.config._fields import unknown_key_message
            raise ConfigError(unknown_key_message(key, POSE_COLUMNS), file=config_file,
                              path=f"trajectory.columns.{key}")
        if not isinstance(name, str) or not name:
            raise ConfigError(f"expected a column name, got {name!r}", file=config_file,
                              path=f"trajectory.columns.{key}")
    return dict(columns)


def _suffix_unit(name: str, q: str | None, kind: str) -> str | None:
    """The unit of a column named ``<q>_<unit>`` (any prefix when ``q`` is None); the unit
    in any spelling a value string takes (``x_um``, ``x_micron``; ``roll_degrees``)."""
    low = name.lower()
    for spelling, unit in UNIT_SPELLINGS[kind].items():
        if spelling.isalpha() and low.endswith("_" + spelling.lower()) and (
                q is None or low == f"{q}_{spelling.lower()}"):
            return unit
    return None


def _read_table(path: Path, where: str, config_file: str | None):
    import pandas as pd

    ref = f" (from {config_file}, key 'trajectory.path')" if config_file else ""
    suffix = path.suffix.lower()
    if suffix not in (".csv", ".txt", ".parquet", ".pq"):
        raise InputError(f"{where}: expected a .csv or .parquet file{ref}")
    try:
        if path.stat().st_size == 0:
            raise InputError(f"{where}: is empty; expected a header row with x, y, z "
                             f"(optionally roll, pitch, yaw, t_s) and one row per pose{ref}")
        check_file_size(path, where, ref)
        if suffix in (".parquet", ".pq"):
            return pd.read_parquet(path)
        return pd.read_csv(path, nrows=MAX_POSES + 1)
    except InputError:
        raise
    except FileNotFoundError:
        raise InputError(f"{where}: file not found{ref}") from None
    except pd.errors.EmptyDataError:
        raise InputError(f"{where}: is empty; expected a header row with x, y, z and one "
                         f"row per pose{ref}") from None
    except Exception as exc:  # unreadable: say so, no traceback
        raise InputError(f"{where}: cannot be read ({type(exc).__name__}: {exc}); expected "
                         f"CSV with a header row or Parquet{ref}") from None


def check_file_size(path: Path, where: str, ref: str = "") -> None:
    """InputError for a trajectory file that is not a regular file or beyond
    :data:`MAX_FILE_BYTES` (refused before it is read)."""
    import os
    import stat

    st = os.stat(path)
    if not stat.S_ISREG(st.st_mode):
        raise InputError(f"{where}: not a regular file; expected a CSV or Parquet file{ref}")
    if st.st_size > MAX_FILE_BYTES:
        raise InputError(f"{where}: is {st.st_size:,} bytes; a trajectory file may have at "
                         f"most {MAX_FILE_BYTES // 2**20} MiB ({MAX_POSES:,} poses){ref}")


def _numbers(df, name: str, where: str, what: str, csv: bool) -> np.ndarray:
    """Column ``name`` as finite floats (N,), else InputError naming the first bad row."""
    import pandas as pd

    col = df[name]
    if col.dtype == bool:
        vals = np.full(len(col), np.nan)
    else:
        vals = np.asarray(pd.to_numeric(col, errors="coerce"), dtype=np.float64)
    bad = ~np.isfinite(vals)
    if bad.any():
        i = int(np.argmax(bad))
        row = f"row {i + 1}" + (f" (line {i + 2} of the file)" if csv else "")
        raise InputError(f"{where}: column '{name}' {row} is {_cell(col.iloc[i])}; expected a "
                         f"finite number ({what})")
    return vals


def _cell(v: Any) -> str:
    """A file's cell as a message shows it: ``'abc'``, ``1e+200``, ``nan``."""
    return repr(v.item() if isinstance(v, np.generic) else v)


def _check_magnitudes(vals: np.ndarray, df, name: str, where: str, what: str, csv: bool,
                      kind: str) -> None:
    """InputError naming the first row beyond the largest magnitude accepted (library
    units, :data:`~screwerr.maths.units.LIMITS`)."""
    bad = np.abs(vals) > LIMITS[kind]
    if bad.any():
        i = int(np.argmax(bad))
        row = f"row {i + 1}" + (f" (line {i + 2} of the file)" if csv else "")
        raise InputError(f"{where}: column '{name}' {row} is {_cell(df[name].iloc[i])}; expected "
                         f"{what} ({check_magnitude(float(vals[i]), kind)})")


def read_pose_file(path, columns=None, time_column: str | None = None, dt: float = 1.0,
                   units=None, config_file: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Platform poses from a CSV or Parquet file: ``(poses (P, 4, 4) mm, t (P,) s)``.

    Columns ``x``, ``y``, ``z`` (lengths) and optional ``roll``, ``pitch``, ``yaw``
    (angles, 0 where absent) in the default ``units`` (``.length``, ``.angle``; mm and
    deg if None), or named with a unit suffix (``x_mm``, ``z_m``, ``roll_deg``,
    ``yaw_rad``), which then applies; matching is case-insensitive.  ``columns`` renames:
    a mapping ``{x: X_pos, ...}`` or a list in the order x, y, z[, roll, pitch, yaw] (a
    renamed column with a unit suffix takes that unit).  Times from ``time_column``
    (default ``t_s`` where present), else ``dt`` apart.  Bad data raises
    :class:`InputError` naming the file, column, row and what was expected.
    """
    path = Path(path)
    where = f"trajectory file {path}"
    mapping = _column_map(columns, config_file)
    df = _read_table(path, where, config_file)
    csv = path.suffix.lower() in (".csv", ".txt")
    found = ", ".join(map(str, df.columns)) or "none"
    default = {"length": getattr(units, "length", "mm") or "mm",
               "angle": getattr(units, "angle", "deg") or "deg"}
    chosen: dict[str, tuple[str, str]] = {}          # quantity -> (column, unit)
    for q in POSE_COLUMNS:
        kind = _KIND[q]
        if q in mapping:
            name = mapping[q]
            if name not in df.columns:
                raise InputError(f"{where}: missing column '{name}' (given for {q} in "
                                 f"trajectory.columns); found {found}")
            chosen[q] = (name, _suffix_unit(name, None, kind) or default[kind])
            continue
        hits = [c for c in df.columns if isinstance(c, str)
                and (c.lower() == q or _suffix_unit(c, q, kind) is not None)]
        if len(hits) > 1:
            raise InputError(f"{where}: columns {', '.join(hits)} all give {q}; expected "
                             f"one of them")
        if hits:
            chosen[q] = (hits[0], _suffix_unit(hits[0], q, kind) or default[kind])
        elif kind == "length":
            units_list = ", ".join(LENGTH_UNITS)
            raise InputError(f"{where}: missing column for {q}; expected a column '{q}' "
                             f"(in {default[kind]}) or '{q}_<unit>' (units: {units_list}), "
                             f"found {found}")
    if len(df) == 0:
        raise InputError(f"{where}: has a header but no rows; expected one row per pose")
    if len(df) > MAX_POSES:
        raise InputError(f"{where}: has {len(df)} rows; at most {MAX_POSES:,} poses allowed")
    n = len(df)
    vals = np.zeros((n, 6))
    for j, q in enumerate(POSE_COLUMNS):
        if q in chosen:
            name, unit = chosen[q]
            what = f"{'a length' if _KIND[q] == 'length' else 'an angle'} in {unit}"
            vals[:, j] = to_library(_numbers(df, name, where, what, csv), unit, _KIND[q])
            _check_magnitudes(vals[:, j], df, name, where, what, csv, _KIND[q])
    poses = lie.xyz_rpy_transform(vals[:, :3], vals[:, 3:])
    tcol = time_column or ("t_s" if "t_s" in df.columns else None)
    if tcol is not None:
        if tcol not in df.columns:
            raise InputError(f"{where}: missing time column '{tcol}'; found {found}")
        t = _numbers(df, tcol, where, "a time in s", csv)
        _check_magnitudes(t, df, tcol, where, "a time in s", csv, "time")
    else:
        t = _times(n, dt or 1.0)
    return poses, t
