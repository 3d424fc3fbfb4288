"""Benchmark: ``python -m screwerr.bench [--out DIR] [--quick]``.

A 6-DOF Puma 560 (standard D–H) with 48 sampled error parameters (all four D–H errors
on every joint, hole/pin/direction of a clearance on every joint, an actuation error on
every joint: 42 virtual screws) along a 100-pose trajectory.  Measured in one run:

- a per-sample Python loop (numpy 4x4 products per pose, the script a user would
  write) as the baseline;
- the exact model and the first-order model at 1e6 and 1e7 sample-poses, each including
  sampling and the per-pose statistics (moments, min/max and quantiles), and at 1e7
  without the statistics (sampling and propagation alone), to show where time goes;
- peak traced memory of a full ``screwerr run`` (cloud subsampled) at two sample counts.

And the Delta robot of seed 003 (La 400, Lb 950 mm; R, r, a1, a2 structural errors,
actuation, clearance at all twelve balls: 60 virtual screws) on a 100-pose grid: the
exact model (chord-then-Newton kernel on the six rod closures) and the first-order
model, with and without statistics, against a per-sample loop of
``scipy.optimize.root`` on the same six closure equations (the script a user would
write).

Every row is the median of ``--repeats`` timed runs (default 5; the baselines at most 3),
with the spread in ``bench.json``: the machine is a shared VM whose speed drifts by
10–30 % between seconds.  Prints sample-poses/s and the ratio to the baseline, and
writes ``bench.json`` and
``bench.md`` into the output directory.  ``--only serial`` or ``--only delta`` runs one
part.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

POSES = 100

CONFIG = """
name: bench-puma560
units: {length: mm, angle: deg}
mechanism:
  kind: serial
  convention: dh
  joints:
    - {name: j1, theta: 0, d: 0,      a: 0,     alpha: 90}
    - {name: j2, theta: 0, d: 0,      a: 431.8, alpha: 0}
    - {name: j3, theta: 0, d: 150.05, a: 20.32, alpha: -90}
    - {name: j4, theta: 0, d: 431.8,  a: 0,     alpha: 90}
    - {name: j5, theta: 0, d: 0,      a: 0,     alpha: -90}
    - {name: j6, theta: 0, d: 0,      a: 0,     alpha: 0}
  tool: {xyz: [0, 0, 56.25], rpy: [0, 0, 0]}
tolerances:
  - {source: dh, joints: all, params: {a: "±0.05 mm", d: "±0.05 mm", alpha: "±0.01 deg", theta: "±0.01 deg"}}
  - {source: clearance, joints: all, fit: "40 H7/g6"}
  - {source: actuation, joints: all, value: "±0.01 deg"}
trajectory:
  kind: joint-waypoints
  points: [[0, 0, 0, 0, 0, 0], [60, -45, 30, 20, 30, 90]]
  steps: %d
sampling: {samples: 1000, seed: 1}
output: {cloud: {samples: 100}}
""" % (POSES - 1)


DELTA_CONFIG = """
name: bench-delta
units: {length: mm, angle: deg}
mechanism: {kind: delta, R: 200, r: 50, La: 400, Lb: 950, a1: 40, a2: 40}
tolerances:
  - {source: structural, chains: all, params: {R: "±0.1 mm", r: "±0.1 mm", La: "±0.1 mm", a1: "±0.1 mm", a2: "±0.1 mm"}}
  - {source: structural, rods: all, params: {Lb: "±0.1 mm"}}
  - {source: actuation, chains: all, value: "±0.1 deg"}
  - {source: ball-clearance, balls: all, value: 0.1}
trajectory: {kind: cartesian-grid, x: {from: -400, to: 400, steps: 10}, y: {from: -400, to: 400, steps: 10}, z: 800}
sampling: {samples: 1000, seed: 1}
output: {cloud: {samples: 100}}
"""


def _plan(tmp: Path, samples: int, model: str, config: str = CONFIG):
    from screwerr.config import load_config
    from screwerr.study import prepare

    path = tmp / "bench.yaml"
    path.write_text(config)
    cfg = load_config(path)
    return prepare(cfg, samples=samples, model=model, out=tmp / f"out-{model}-{samples}")


def _pipeline(plan, workers: int, with_stats: bool = True) -> float:
    """Sampling + propagation (+ per-pose statistics), no files; returns seconds."""
    from threadpoolctl import threadpool_limits

    from screwerr.statistics.streaming import PoseStats
    from screwerr.execution.local import iterate_blocks

    stats = PoseStats(plan.propagator.n_poses, plan.columns, n_samples_total=plan.samples)
    with threadpool_limits(1):
        t0 = time.perf_counter()

        if with_stats:
            for summary, _ in iterate_blocks(plan, workers, lambda *a: None, stats=stats):
                stats.fold(summary)
            stats.result()
        else:
            for _ in iterate_blocks(plan, workers, lambda *a: None):
                pass
        dt = time.perf_counter() - t0
    return dt


def _baseline(plan, n_samples: int) -> float:
    """Per-sample Python loop: perturbed 4x4 chain per pose; returns seconds."""
    from screwerr.maths import lie
    from screwerr.sampling import blocks as sampling
    from screwerr.execution.blocks import param_slices as _param_slices

    params = plan.params
    u = sampling.uniforms(plan.seed, "random", 0, n_samples, len(params))
    x = sampling.sample_params([p.dist for p in params], u)
    prop = plan.propagator
    chain = plan.chain
    t0 = time.perf_counter()
    out = np.empty((n_samples, prop.n_poses, 8))
    for s in range(n_samples):
        delta = np.concatenate([src.screw_coords(x[s:s + 1, sl]) for src, sl in
                                zip(plan.sources, _param_slices(plan))], axis=1)
        F = prop.perturbed_factors_reference(delta)[0]
        for p in range(prop.n_poses):
            T = F[0]
            for k in range(chain.n_joints):
                T = T @ lie.rot_z(prop.q[p, k]) @ F[k + 1]
            dp = T[:3, 3] - prop.p0[p]
            rv = lie.log_so3(T[:3, :3] @ prop.R0[p].T)
            out[s, p, :3] = dp
            out[s, p, 3] = np.linalg.norm(dp)
            out[s, p, 4:7] = rv
            out[s, p, 7] = np.linalg.norm(rv)
    np.quantile(out, [0.5, 0.95, 0.99], axis=0)
    return time.perf_counter() - t0


def _delta_baseline(plan, n_samples: int) -> float:
    """Per-sample loop of scipy.optimize.root on the six rod closures; returns seconds.

    Same geometry as the kernel (the perturbed ball centres and rod lengths of every
    sample), unknowns the platform rotation vector and position, started at the nominal
    pose, analytic Jacobian, MINPACK hybrid method at xtol 1e-13."""
    from scipy.optimize import root

    from screwerr.maths import lie
    from screwerr.sampling import blocks as sampling
    from screwerr.execution.blocks import param_slices as _param_slices

    params = plan.params
    u = sampling.uniforms(plan.seed, "random", 0, n_samples, len(params))
    x = sampling.sample_params([p.dist for p in params], u)
    prop = plan.propagator
    t0 = time.perf_counter()
    out = np.empty((n_samples, prop.n_poses, 8))
    for s in range(n_samples):
        delta = np.concatenate([src.screw_coords(x[s:s + 1, sl]) for src, sl in
                                zip(plan.sources, _param_slices(plan))], axis=1)
        R0, t0_, t1, uu, dd, c = (a[0] for a in prop._distance_geometry(prop.factors(delta)))
        for p in range(prop.n_poses):
            th = [prop.q_nom[k][p, 0] for k in range(len(prop.mech.limbs))]
            b = np.array([t0_[k] + R0[k] @ (lie.rot_z(th[k])[:3, :3] @ t1[k])
                          for k in range(6)])
            L = np.linalg.norm(uu, axis=1)
            Q0, p0 = prop.X[p, :3, :3], prop.X[p, :3, 3]

            def fun(z):
                Q = lie.exp_so3(z[:3]) @ Q0
                a = c @ Q.T
                w = z[3:] + p0 + a - b
                f = 0.5 * (np.sum(w * w, axis=1) - L * L) / L
                J = np.concatenate([np.cross(a, w), w], axis=1) / L[:, None]
                return f, J

            sol = root(fun, np.zeros(6), jac=True, method="hybr", options={"xtol": 1e-13})
            dp = sol.x[3:]
            out[s, p, :3] = dp
            out[s, p, 3] = np.linalg.norm(dp)
            out[s, p, 4:7] = sol.x[:3]
            out[s, p, 7] = np.linalg.norm(sol.x[:3])
    np.quantile(out, [0.5, 0.95, 0.99], axis=0)
    return time.perf_counter() - t0


def _timed(fn, repeats: int) -> dict:
    """Run ``fn()`` (returns seconds) ``repeats`` times: the median, and the spread."""
    ts = sorted(fn() for _ in range(max(1, repeats)))
    return {"seconds": float(np.median(ts)), "seconds_min": ts[0], "seconds_max": ts[-1],
            "repeats": len(ts)}


def _row(model: str, sample_poses: int, t: dict) -> dict:
    return {"model": model, "sample_poses": sample_poses, **t,
            "rate": sample_poses / t["seconds"]}


def _delta_rows(tmp: Path, sizes, workers: int, repeats: int) -> tuple[list[dict], dict]:
    plan = _plan(tmp, 20, "exact", DELTA_CONFIG)
    P = plan.propagator.n_poses
    info = {"poses": P, "error_parameters": len(plan.params),
            "virtual_screws": plan.propagator.m}
    nb = 10
    rows = [_row("scipy.optimize.root loop (baseline)", nb * P,
                 _timed(lambda: _delta_baseline(plan, nb), min(repeats, 3)))]
    base = rows[0]["rate"]
    for model in ("exact", "linear"):
        for sp in sizes:
            plan = _plan(tmp, sp // P, model, DELTA_CONFIG)
            _pipeline(_plan(tmp, 2048, model, DELTA_CONFIG), workers)
            rows.append(_row(model, sp, _timed(lambda: _pipeline(plan, workers), repeats)))
        rows.append(_row(f"{model}, no statistics", sizes[-1],
                         _timed(lambda: _pipeline(plan, workers, with_stats=False),
                                repeats)))
    for r in rows:
        r["ratio_to_baseline"] = r["rate"] / base
    return rows, info


def _memory(tmp: Path, samples: int) -> float:
    """Peak traced memory (MiB) of a full run with the cloud subsampled to 100 samples."""
    from screwerr.study import run

    plan = _plan(tmp, samples, "exact")
    tracemalloc.start()
    run(plan, workers=os.cpu_count() or 1)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 2**20


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m screwerr.bench", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="bench-results", help="directory for bench.json/.md")
    ap.add_argument("--quick", action="store_true", help="1e5 and 1e6 sample-poses only")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--only", choices=("serial", "delta"), default=None)
    ap.add_argument("--repeats", type=int, default=5,
                    help="timed runs per row; the median is reported (default 5)")
    args = ap.parse_args(argv)
    from screwerr.propagation import serial_kernels as kernels
    from screwerr.study import versions

    kernels.warm_up()
    sizes = [10**5, 10**6] if args.quick else [10**6, 10**7]
    rows = []
    delta_rows, delta_info = [], {}
    n_params = n_screws = 0
    mem = {}
    with tempfile.TemporaryDirectory() as td:
        tmp = Path(td)
        if args.only != "serial":
            delta_rows, delta_info = _delta_rows(tmp, sizes, args.workers, args.repeats)
        if args.only == "delta":
            rows = []
        else:
            rows, n_params, n_screws, mem = _serial_rows(tmp, sizes, args)
    for r in rows:
        r["ratio_to_baseline"] = r["rate"] / rows[0]["rate"]
    report = {"poses": POSES, "error_parameters": n_params, "virtual_screws": n_screws,
              "workers": args.workers, "cpus": os.cpu_count(),
              "machine": platform.processor() or platform.machine(),
              "versions": versions(), "results": rows,
              "peak_memory_mib": {str(k): v for k, v in mem.items()},
              "delta": {**delta_info, "results": delta_rows},
              "date": time.strftime("%Y-%m-%d")}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench.json").write_text(json.dumps(report, indent=2))
    lines = [f"# screwerr benchmark ({report['date']}, {args.workers} workers, "
             f"{os.cpu_count()} CPUs)", "",
             f"Each row: the median of {args.repeats} timed runs (bench.json has the "
             "spread).", ""]
    if rows:
        lines += [f"Puma 560, {n_params} error parameters ({n_screws} virtual screws), "
                  f"{POSES} poses, float64, sampling and per-pose statistics included.", "",
                  "| model | sample-poses | seconds | sample-poses/s | ratio to loop |",
                  "| --- | ---: | ---: | ---: | ---: |"]
        for r in rows:
            lines.append(f"| {r['model']} | {r['sample_poses']:.0e} | {r['seconds']:.3f} | "
                         f"{r['rate']:.3g} | {r['ratio_to_baseline']:.3g} |")
        lines += ["", "Peak traced memory of a full run (cloud subsampled to 100 samples):",
                  ""]
        for k, v in mem.items():
            lines.append(f"- {k} samples x {POSES} poses: {v:.1f} MiB")
    if delta_rows:
        lines += ["", f"Delta (seed 003 geometry), {delta_info['error_parameters']} error "
                      f"parameters ({delta_info['virtual_screws']} virtual screws), "
                      f"{delta_info['poses']} poses, float64, sampling and per-pose "
                      f"statistics included unless said.", "",
                  "| model | sample-poses | seconds | sample-poses/s | ratio to scipy loop |",
                  "| --- | ---: | ---: | ---: | ---: |"]
        for r in delta_rows:
            lines.append(f"| {r['model']} | {r['sample_poses']:.0e} | {r['seconds']:.3f} | "
                         f"{r['rate']:.3g} | {r['ratio_to_baseline']:.3g} |")
    text = "\n".join(lines) + "\n"
    (out / "bench.md").write_text(text)
    print(text)
    return 0


def _serial_rows(tmp: Path, sizes, args):
    """The Puma 560 part: rows, parameter and screw counts, peak memory."""
    rows = []
    plan = _plan(tmp, 20, "exact")
    n_params = len(plan.params)
    n_screws = plan.propagator.m
    nb = 20
    rows.append(_row("python loop (baseline)", nb * POSES,
                     _timed(lambda: _baseline(plan, nb), min(args.repeats, 3))))
    for model in ("exact", "linear"):
        for sp in sizes:
            plan = _plan(tmp, sp // POSES, model)
            _pipeline(_plan(tmp, 2048, model), args.workers)     # warm caches
            rows.append(_row(model, sp, _timed(lambda: _pipeline(plan, args.workers),
                                               args.repeats)))
        rows.append(_row(f"{model}, no statistics", sizes[-1],
                         _timed(lambda: _pipeline(plan, args.workers, with_stats=False),
                                args.repeats)))
    mem = {n: _memory(tmp, n) for n in ((2_000, 20_000) if args.quick
                                         else (10_000, 100_000))}
    return rows, n_params, n_screws, mem


if __name__ == "__main__":
    raise SystemExit(main())
