"""Seed 003's actuation figures: the paper's numbers beside a closed-loop and an
open-chain reading (docs/seed003.md, "Actuation errors: closed loop or open chain").

    python scripts/seed003_open_chain.py          # prints the tables of docs/seed003.md

Every number is the tool-point displacement |dp| (mm) for an actuation error of 0.1 deg
on one chain, La = 400 mm, Lb = 950 mm, a1 = a2 = 40 mm:

- **closed loop** is screwerr's shipped Delta model: six S-S rods, the other two arms
  held at their commands, the perturbed forward kinematics solved exactly
  (``study.prepare(...).propagator.exact``, the model of ``screwerr run``);
- **open chain** turns the whole chain i (arm, rods and the platform carried with them,
  passive joints held) rigidly by the error about chain i's actuated axis, other chains
  ignored: the serial model of one equivalent chain with only its actuated joint in
  error (the finite turn, ``2 sin(dth / 2)`` times the distance from the axis).  The axis (point and direction) and the arm commands come from
  screwerr's own Delta model (the mechanism, its nominal inverse kinematics and the arm
  joint's frame, all from ``study.prepare``).

Scans: X and Y from -600 to 600 mm (25 poses) at a height z, Z from 650 to 1000 mm on the
axis (15 poses).  The script checks, by assertion, that with a1 = a2 the closed-loop
figures depend on R - r only, and scans R - r from 0 to 400 mm along Z.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from screwerr.config.loader import validate_config
from screwerr.errors import ScrewerrError
from screwerr.study import prepare

LA, LB, A12 = 400.0, 950.0, 40.0
DTH = math.radians(0.1)
XS = np.linspace(-600.0, 600.0, 25)
# prepare() checks the output path (nothing is written there)
NOWHERE = Path(tempfile.gettempdir()) / "seed003-open-chain-not-written"
ZS = np.linspace(650.0, 1000.0, 15)

# seed 003, actuation error 0.1 deg (mm)
PAPER = {
    ("c1", "X"): (1.513, 1.891), ("c1", "Y"): (1.515, 1.515), ("c1", "Z"): (1.167, 1.864),
    ("c2", "X"): (1.513, 1.631), ("c3", "X"): (1.513, 1.631),
    ("c2", "Z"): (1.167, 1.864), ("c3", "Z"): (1.167, 1.864),
}


def scan(axis: str, z: float = 800.0) -> np.ndarray:
    """Platform positions (P, 3) of one scan."""
    if axis == "X":
        return np.column_stack([XS, 0 * XS, np.full_like(XS, z)])
    if axis == "Y":
        return np.column_stack([0 * XS, XS, np.full_like(XS, z)])
    return np.column_stack([0 * ZS, 0 * ZS, ZS])


def _propagator(R: float, r: float, points: np.ndarray, chain: str, a12: float = A12):
    cfg = validate_config({
        "name": "seed003-open-chain",
        "mechanism": {"kind": "delta", "R": R, "r": r, "La": LA, "Lb": LB,
                      "a1": a12, "a2": a12},
        "tolerances": [{"source": "actuation", "chains": [chain],
                        "distribution": "fixed", "value": 0.1}],
        "trajectory": {"kind": "cartesian-path", "points": points.tolist()},
    })
    prop = prepare(cfg, out=NOWHERE).propagator
    return prop.mech, prop


def closed_loop(R: float, r: float, points: np.ndarray, chain: str,
                a12: float = A12) -> np.ndarray:
    """|dp| (P,) of the shipped closed-loop model; NaN where a pose is unreachable."""
    try:
        _mech, prop = _propagator(R, r, points, chain, a12)
    except ScrewerrError:                      # some pose unreachable: one pose at a time
        if len(points) == 1:
            return np.array([np.nan])
        return np.concatenate([closed_loop(R, r, p[None], chain, a12) for p in points])
    delta = np.full((1, prop.m), DTH)           # the fixed 0.1 deg, the only screw
    return prop.exact(delta)[0, :, 3]


def open_chain(R: float, r: float, points: np.ndarray, chain: str) -> np.ndarray:
    """|dp| (P,) of the platform centre when chain ``chain`` turns rigidly by 0.1 deg
    about its actuated axis (screwerr's Delta geometry for the axis)."""
    from screwerr.maths import lie

    mech, prop = _propagator(R, r, points, chain)
    i = int(chain[1]) - 1
    limb = mech.limbs[2 * i]                    # rod1 of the chain: its arm joint
    q = prop.q_nom[2 * i]                       # its nominal joint values (P, n)
    k = limb.chain.joint_names.index("arm")
    A = limb.chain.slot_transforms(q, [limb.chain.slots[k]["post"]])[:, 0]
    s, a = A[:, :3, 2], A[:, :3, 3]             # axis direction and a point on it
    rot = lie.exp_so3(s * DTH)                  # the finite turn (not linearised)
    d = points - a
    return np.linalg.norm(np.einsum("pij,pj->pi", rot, d) - d, axis=1)


def open_chain_formula(D: float, z: float, axis: str, chain: str) -> np.ndarray:
    """The same reading in closed form: 2 sin(dth/2) times the distance of the platform
    centre from the axis, ``sqrt((p . u_i - D)^2 + z^2)`` with ``D`` the axis's radius."""
    phi = 2 * math.pi * (int(chain[1]) - 1) / 3
    u = np.array([math.cos(phi), math.sin(phi)])
    p = scan(axis, z)
    return 2 * math.sin(DTH / 2) * np.hypot(p[:, :2] @ u - D, p[:, 2])


def fit_open_chain() -> tuple[float, float, float]:
    """(D, z, largest residual): the open-chain geometry that best fits the paper's
    X and Y figures (chain 1 X min/max, chain 1 Y, chains 2/3 X min/max)."""
    def res(v):
        D, z = v
        f = [open_chain_formula(D, z, "X", "c1"), open_chain_formula(D, z, "Y", "c1"),
             open_chain_formula(D, z, "X", "c2")]
        return np.array([f[0].min() - 1.513, f[0].max() - 1.891, f[1].min() - 1.515,
                         f[1].max() - 1.515, f[2].min() - 1.513, f[2].max() - 1.631])
    sol = least_squares(res, [100.0, 800.0])
    return float(sol.x[0]), float(sol.x[1]), float(np.abs(sol.fun).max())


def rng(v: np.ndarray) -> str:
    v = v[np.isfinite(v)]
    if v.size == 0:
        return "unreachable"
    lo, hi = v.min(), v.max()
    return f"{lo:.3f}" if abs(hi - lo) < 5e-4 else f"{lo:.3f}–{hi:.3f}"


def main() -> None:
    R, r = 200.0, 50.0                          # configs/delta-seed003.yaml
    # 1. only R - r matters (a1 = a2): the closed loop is the same for (200, 50), (250, 100)
    for axis in "XYZ":
        base = closed_loop(R, r, scan(axis), "c1")
        for R2, r2 in ((250.0, 100.0), (150.0, 0.0)):
            other = closed_loop(R2, r2, scan(axis), "c1")
            assert np.allclose(base, other, rtol=0, atol=1e-9), (axis, R2, r2)
    # ... and not on a1 = a2 either (the platform only translates)
    assert np.allclose(closed_loop(R, r, scan("Z"), "c1", a12=80.0), base, rtol=0,
                       atol=1e-9)
    # the open chain reads the distance of the platform centre from the axis
    for axis in "XYZ":
        for ch in ("c1", "c2"):
            assert np.allclose(open_chain(R, r, scan(axis), ch),
                               open_chain_formula(R, 800.0, axis, ch) if axis != "Z"
                               else open_chain_formula(R, 0.0, axis, ch), atol=1e-9)
    D, zf, worst = fit_open_chain()

    print("Actuation error 0.1 deg, |dp| in mm.\n")
    print(f"| chain, scan | seed 003 | closed loop, R − r = 150, z = 800 | "
          f"open chain, R = 200, z = 800 | open chain fitted, D = {D:.1f}, z = {zf:.0f} | "
          f"closed loop, R − r = {D:.1f}, z = {zf:.0f} |")
    print("| --- | --- | --- | --- | --- | --- |")
    for (ch, axis), (lo, hi) in PAPER.items():
        paper = f"{lo:.3f}" if lo == hi else f"{lo:.3f}–{hi:.3f}"
        cl = closed_loop(R, r, scan(axis), ch)
        oc = open_chain(R, r, scan(axis), ch)
        of = open_chain_formula(D, zf if axis != "Z" else 0.0, axis, ch)
        clf = closed_loop(D + r, r, scan(axis, zf), ch)
        print(f"| {ch} along {axis} | {paper} | {rng(cl)} | {rng(oc)} | {rng(of)} | "
              f"{rng(clf)} |")
    print(f"\nopen-chain fit to the paper's six X/Y figures: D = {D:.1f} mm (the axis's "
          f"distance from the centre line, R for the platform centre), z = {zf:.1f} mm; "
          f"largest residual {worst * 1000:.1f} um")

    for z, v in ((650.0, 1.167), (1000.0, 1.864)):
        need = math.sqrt((v / (2 * math.sin(DTH / 2))) ** 2 - z * z)
        print(f"open chain along Z: the paper's {v:.3f} at z = {z:.0f} needs D = {need:.0f} mm")

    print("\nClosed loop along Z (x = y = 0), chain 1, for R − r from 0 to 400 mm "
          "(seed 003: 1.167 at z = 650, 1.864 at z = 1000):\n")
    print("| R − r [mm] | z = 650 | z = 1000 | range along Z |")
    print("| --- | --- | --- | --- |")
    top650 = top1000 = 0.0
    unreachable = 0
    for d in np.arange(0.0, 401.0, 25.0):
        v = closed_loop(d + 50.0, 50.0, scan("Z"), "c1")
        f650 = f"{v[0]:.3f}" if np.isfinite(v[0]) else "unreachable"
        f1000 = f"{v[-1]:.3f}" if np.isfinite(v[-1]) else "unreachable"
        unreachable += int(np.isnan(v).sum())
        top650 = max(top650, np.nan_to_num(v[0]))
        top1000 = max(top1000, np.nan_to_num(v[-1]))
        print(f"| {d:.0f} | {f650} | {f1000} | {rng(v)} |")
    print(f"\nlargest closed-loop value over R − r = 0 .. 400 mm: {top650:.3f} at z = 650, "
          f"{top1000:.3f} at z = 1000 (seed 003: 1.167, 1.864); unreachable poses: "
          f"{unreachable}")


if __name__ == "__main__":
    main()
