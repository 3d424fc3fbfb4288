"""Joint trajectories: the poses at which errors are evaluated.

Every kind yields ``q`` (P, n) in library units (rad for R joints, mm for P) and ``t_s``
(P,) in seconds:

- ``joint-waypoints``: the waypoints, optionally ``steps`` poses per segment by linear
  interpolation (``(W - 1) * steps + 1`` poses), ``dt`` seconds apart;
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

from screwerr.errors import ConfigError, InputError
from screwerr.maths.units import parse_quantity


@dataclass(frozen=True)
class JointTrajectory:
    q: np.ndarray      # (P, n) rad / mm
    t_s: np.ndarray    # (P,) s

    @property
    def n_poses(self) -> int:
        return self.q.shape[0]


def interpolate(points: np.ndarray, steps: int | None) -> np.ndarray:
    """Linear interpolation with ``steps`` poses per segment: (W, n) -> (P, n)."""
    if not steps or len(points) < 2:
        return points
    f = np.arange(steps) / steps
    seg = points[:-1, None, :] + f[None, :, None] * (points[1:] - points[:-1])[:, None, :]
    return np.concatenate([seg.reshape(-1, points.shape[1]), points[-1:]], axis=0)


def from_config(traj, joint_names: list[str], joint_types: list[str], units,
                config_file: str | None = None) -> JointTrajectory:
    """Build the joint trajectory of a validated config's ``trajectory`` entry."""
    kind = traj.kind
    n = len(joint_names)
    if kind == "joint-waypoints":
        pts = np.asarray(traj.points, dtype=np.float64).reshape(-1, n)
        q = interpolate(pts, traj.steps)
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
            df = pd.read_parquet(path)
        elif path.suffix.lower() in (".csv", ".txt"):
            df = pd.read_csv(path)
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
    q = np.empty((len(df), len(columns)))
    for j, (c, jt) in enumerate(zip(columns, joint_types)):
        kind = "angle" if jt == "R" else "length"
        default = units.angle if jt == "R" else units.length
        col = df[c]
        try:
            vals = np.asarray(col, dtype=np.float64)
        except (TypeError, ValueError):
            try:
                vals = np.array([parse_quantity(v, kind, default) for v in col])
            except Exception:
                raise InputError(f"{where}: column '{c}' is not numeric; expected "
                                 f"{kind}s in {default}") from None
        else:
            vals = vals * parse_quantity(1.0, kind, default)
        bad = ~np.isfinite(vals)
        if bad.any():
            row = int(np.argmax(bad))
            raise InputError(f"{where}: column '{c}' row {row + 1} (data row, after the "
                             f"header) is {col.iloc[row]!r}; expected a finite number")
        q[:, j] = vals
    tcol = traj.time_column or ("t_s" if "t_s" in df.columns else None)
    if tcol is not None:
        if tcol not in df.columns:
            raise InputError(f"{where}: has no time column '{tcol}'")
        t = np.asarray(df[tcol], dtype=np.float64)
        if not np.all(np.isfinite(t)):
            raise InputError(f"{where}: time column '{tcol}' holds a non-finite value")
    else:
        t = np.arange(len(df)) * float(getattr(traj, "dt", 1.0) or 1.0)
    return q, t
