"""Joint trajectories: the poses at which errors are evaluated.

Every kind yields ``q`` (P, n) in library units (rad for R joints, mm for P) and ``t_s``
(P,) in seconds:

- ``joint-waypoints``: the waypoints, optionally ``steps`` poses per segment by linear
  interpolation (``(W - 1) * steps + 1`` poses), at constant rates or from rest to rest
  (``profile``), ``dt`` seconds apart;
- ``joint-linear``: ``q(t) = start + velocity * t`` sampled at ``rate`` Hz over
  ``duration`` seconds (seed 000's 60 s trajectory);
- ``file``: CSV or Parquet, one row per pose, one column per joint (named as the
  joints, or the ``columns:`` given) in the config's default units, and an optional
  time column (``t_s``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from screwerr.errors import ConfigError, InputError, UnitError
from screwerr.maths.units import LIMITS, check_magnitude, parse_quantity, to_library
from screwerr.trajectory.platform import MAX_POSES, _cell, check_file_size


@dataclass(frozen=True)
class JointTrajectory:
    q: np.ndarray      # (P, n) rad / mm
    t_s: np.ndarray    # (P,) s

    @property
    def n_poses(self) -> int:
        return self.q.shape[0]


def rest_to_rest(f: np.ndarray) -> np.ndarray:
    """The quintic rest-to-rest law ``10 f^3 - 15 f^4 + 6 f^5`` on [0, 1]: zero velocity
    and acceleration at both ends of a segment."""
    return f * f * f * (10.0 + f * (-15.0 + 6.0 * f))


def interpolate(points: np.ndarray, steps: int | None,
                profile: str = "linear") -> np.ndarray:
    """Interpolation with ``steps`` poses per segment: (W, n) -> (P, n); ``profile``
    ``linear`` (constant rates) or ``rest-to-rest`` (:func:`rest_to_rest`)."""
    if not steps or len(points) < 2:
        return points
    f = np.arange(steps) / steps
    if profile == "rest-to-rest":
        f = rest_to_rest(f)
    seg = points[:-1, None, :] + f[None, :, None] * (points[1:] - points[:-1])[:, None, :]
    return np.concatenate([seg.reshape(-1, points.shape[1]), points[-1:]], axis=0)


def from_config(traj, joint_names: list[str], joint_types: list[str], units,
                config_file: str | None = None) -> JointTrajectory:
    """Build the joint trajectory of a validated config's ``trajectory`` entry."""
    kind = traj.kind
    n = len(joint_names)
    if kind == "joint-waypoints":
        pts = np.asarray(traj.points, dtype=np.float64).reshape(-1, n)
        q = interpolate(pts, traj.steps, traj.profile)
        t = np.arange(q.shape[0]) * float(traj.dt)
    elif kind == "joint-linear":
        n_t = int(np.floor(traj.duration * traj.rate + 1e-9)) + 1
        t = np.arange(n_t) / traj.rate
        q = np.asarray(traj.start)[None, :] + t[:, None] * np.asarray(traj.velocity)[None, :]
    elif kind == "file":
        q, t = _read_file(Path(traj.path), traj, joint_names, joint_types, units,
                          config_file)
    else:  # pragma: no cover - the schema admits no other kind for serial arms
        raise ConfigError(f"trajectory kind {kind!r} is not available for serial arms",
                          file=config_file, path="trajectory.kind")
    return JointTrajectory(np.ascontiguousarray(q, dtype=np.float64),
                           np.asarray(t, dtype=np.float64))


def _read_file(path: Path, traj, joint_names, joint_types, units, config_file):
    import pandas as pd

    where = f"trajectory file {path}"
    try:
        if path.suffix.lower() in (".parquet", ".pq"):
            check_file_size(path, where, f" (from {config_file}, key 'trajectory.path')")
            df = pd.read_parquet(path)
        elif path.suffix.lower() in (".csv", ".txt"):
            check_file_size(path, where, f" (from {config_file}, key 'trajectory.path')")
            df = pd.read_csv(path, nrows=MAX_POSES + 1)
        else:
            raise InputError(f"{where}: expected a .csv or .parquet file "
                             f"(from {config_file}, key 'trajectory.path')")
    except InputError:
        raise
    except FileNotFoundError:
        raise InputError(f"{where}: file not found (from {config_file}, key "
                         f"'trajectory.path')") from None
    except Exception as exc:  # unreadable: say so, no traceback
        raise InputError(f"{where}: cannot be read ({type(exc).__name__}: {exc}); "
                         f"expected CSV with a header row or Parquet "
                         f"(from {config_file}, key 'trajectory.path')") from None
    columns = list(traj.columns) if traj.columns else list(joint_names)
    if len(columns) != len(joint_names):
        raise ConfigError(f"expected {len(joint_names)} column names (one per joint: "
                          f"{', '.join(joint_names)}), got {len(columns)}",
                          file=config_file, path="trajectory.columns")
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise InputError(f"{where}: missing column(s) {', '.join(missing)}; expected one "
                         f"column per joint ({', '.join(columns)}), found "
                         f"{', '.join(map(str, df.columns))}")
    if len(df) == 0:
        raise InputError(f"{where}: has no rows; expected one row per pose")
    if len(df) > MAX_POSES:
        raise InputError(f"{where}: has {len(df):,} rows; at most {MAX_POSES:,} poses allowed")
    csv = path.suffix.lower() in (".csv", ".txt")
    q = np.empty((len(df), len(columns)))
    for j, (c, jt) in enumerate(zip(columns, joint_types)):
        kind = "angle" if jt == "R" else "length"
        default = units.angle if jt == "R" else units.length
        q[:, j] = _joint_column(df[c], c, kind, default, where, csv)
    tcol = traj.time_column or ("t_s" if "t_s" in df.columns else None)
    if tcol is not None:
        if tcol not in df.columns:
            raise InputError(f"{where}: has no time column '{tcol}'")
        t = _time_column(df[tcol], tcol, where, csv)
    else:
        t = np.arange(len(df)) * float(getattr(traj, "dt", 1.0) or 1.0)
    return q, t


def _row(i: int, csv: bool) -> str:
    return f"row {i + 1}" + (f" (line {i + 2} of the file)" if csv else "")


def _joint_column(col, name: str, kind: str, default: str, where: str,
                  csv: bool) -> np.ndarray:
    """A joint value column in library units: numbers in the default unit, or text with
    its own unit ("10 deg"); InputError naming the column, row and what was expected."""
    import pandas as pd

    if col.dtype == bool:
        raise InputError(f"{where}: column '{name}' {_row(0, csv)} is {_cell(col.iloc[0])}; "
                         f"expected {'an angle' if kind == 'angle' else 'a length'} in "
                         f"{default}")
    if pd.api.types.is_numeric_dtype(col):
        vals = np.asarray(col, dtype=np.float64) * to_library(1.0, default, kind)
        bad = ~np.isfinite(vals) | (np.abs(np.nan_to_num(vals)) > LIMITS[kind])
        if bad.any():
            i = int(np.argmax(bad))
            raise InputError(f"{where}: column '{name}' {_row(i, csv)} is {_cell(col.iloc[i])}; "
                             f"expected a finite number "
                             f"({'an angle' if kind == 'angle' else 'a length'} in "
                             f"{default}; {check_magnitude(float(vals[i]), kind)})")
        return vals
    out = np.empty(len(col))
    for i, v in enumerate(col):
        try:
            out[i] = parse_quantity(v.strip() if isinstance(v, str) else v, kind, default)
        except UnitError as exc:
            raise InputError(f"{where}: column '{name}' {_row(i, csv)}: {exc}") from None
    return out


def _time_column(col, name: str, where: str, csv: bool) -> np.ndarray:
    """The time column in s: finite numbers (InputError naming the first bad row)."""
    import pandas as pd

    if col.dtype == bool:
        vals = np.full(len(col), np.nan)
    else:
        vals = np.asarray(pd.to_numeric(col, errors="coerce"), dtype=np.float64)
    bad = ~np.isfinite(vals) | (np.abs(np.nan_to_num(vals)) > LIMITS["time"])
    if bad.any():
        i = int(np.argmax(bad))
        raise InputError(f"{where}: time column '{name}' {_row(i, csv)} is "
                         f"{_cell(col.iloc[i])}; expected a finite number of seconds (at most "
                         f"{LIMITS['time']:g} s)")
    return vals
