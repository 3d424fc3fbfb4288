"""Tables of docs/seed003.md from a sweep of configs/delta-seed003.yaml.

    screwerr sweep configs/delta-seed003.yaml --out results/seed003
    python scripts/seed003_table.py results/seed003

Per sweep point: the range along each scan (X, Y at z = 800 mm; Z on the axis) of the
per-pose mean |dp| (mm) — every source but the ball clearance is a fixed error, so the
mean is the value — the p95 for the ball clearance, and the largest mean platform tilt.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd

NAMES = ["R", "r", "La", "Lb", "a1", "a2", "actuation c1", "actuation c2", "actuation c3",
         "ball clearance (12 balls)", "all sources x 0.025", "all sources x 0.05",
         "all sources x 0.075", "all sources x 0.1"]
SCANS = {"X": slice(0, 25), "Y": slice(25, 50), "Z": slice(50, 65)}


def main(root: str) -> None:
    rows = []
    for k, name in enumerate(NAMES):
        s = pd.read_parquet(Path(root) / f"point-{k:03d}" / "summary.parquet")
        d = s["dpos_mm_mean"].to_numpy()
        cells = [f"{d[sl].min():.3f}–{d[sl].max():.3f}" for sl in SCANS.values()]
        p95 = s["dpos_mm_p95"].to_numpy()
        rows.append(f"| {name} | " + " | ".join(cells) + f" | {d.min():.3f}–{d.max():.3f} | "
                    f"{p95.max():.3f} | {s['drot_rad_mean'].max():.2e} |")
    print("| error (0.1 mm / 0.1 deg) | along X | along Y | along Z | all poses | "
          "largest p95 | largest tilt [rad] |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    print("\n".join(rows))


if __name__ == "__main__":
    main(sys.argv[1])
