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
part.  ``--only limbs`` runs every shipped limb mechanism (3-RUPU, gearshift,
Gough–Stewart, generic Hexa, the seed-003 Delta from ``configs/``) beside the numpy
Newton solver as its same-run baseline (``bench-limbs.json``, ``bench-limbs.md``).
``--only loads`` times the Puma run with loads and compliance, and with a random
payload, against the same run without loads (``bench-loads.json``, ``bench-loads.md``).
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


# -- limb mechanisms (issue 11) ---------------------------------------------------------
LIMB_CONFIGS = ("rupu", "gearshift", "gough-stewart", "hexa-generic", "delta-seed003")


def _with_solver(plan, solver: str):
    """``plan`` with its parallel propagator rebuilt for ``solver`` (``numpy``: the numpy
    Newton solver, the baseline; ``generic``: the compiled limb solver)."""
    from screwerr.propagation.closure import ParallelPropagator

    prop = plan.propagator
    plan.propagator = ParallelPropagator(prop.mech, plan.sources, prop.X, solver=solver)
    return plan


def _limb_rows(tmp: Path, name: str, args) -> tuple[list[dict], dict]:
    """One shipped limb mechanism (``configs/<name>.yaml``, its own trajectory and
    tolerances): the numpy Newton solver (baseline, about 2e4 sample-poses), the exact
    model (the solver the run picks; for distance-limb mechanisms the compiled generic
    limb solver too) and the first-order model, with and without statistics."""
    from screwerr.config import load_config
    from screwerr.study import prepare

    path = Path(__file__).resolve().parents[1] / "configs" / f"{name}.yaml"
    cfg = load_config(path)                 # read in place: its data files are beside it

    def plan_of(samples: int, model: str):
        return prepare(cfg, samples=samples, model=model,
                       out=tmp / f"out-{name}-{model}-{samples}")

    probe = plan_of(4, "exact")
    prop = probe.propagator
    P = prop.n_poses
    info = {"poses": P, "error_parameters": len(probe.params), "virtual_screws": prop.m,
            "solver": prop.solver, "limbs": len(prop.mech.limbs)}
    n_exact = 10**5 if args.quick else 10**6
    n_lin = 10**6 if args.quick else 10**7
    w = args.workers

    def plan_for(sp: int, model: str, solver: str | None = None):
        plan = plan_of(max(1, sp // P), model)
        return _with_solver(plan, solver) if solver else plan

    base = plan_for(20_000, "exact", "numpy")
    _pipeline(plan_for(4 * P, "exact", "numpy"), w)
    rows = [_row("numpy Newton solver (baseline)", base.samples * P,
                 _timed(lambda: _pipeline(base, w), min(args.repeats, 3)))]
    solvers = [None] + (["generic"] if prop.solver != "generic" else [])
    for solver in solvers:
        plan = plan_for(n_exact, "exact", solver)
        _pipeline(plan_for(2048 * P, "exact", solver), w)        # compile, warm caches
        label = "exact" if solver is None else "exact, generic limb solver"
        rows.append(_row(f"{label} ({plan.propagator.solver})", plan.samples * P,
                         _timed(lambda: _pipeline(plan, w), args.repeats)))
        if solver is None:
            rows.append(_row("exact, no statistics", plan.samples * P,
                             _timed(lambda: _pipeline(plan, w, with_stats=False),
                                    args.repeats)))
    plan = plan_for(n_lin, "linear")
    _pipeline(plan_for(2048 * P, "linear"), w)
    rows.append(_row("linear", plan.samples * P, _timed(lambda: _pipeline(plan, w),
                                                        args.repeats)))
    rows.append(_row("linear, no statistics", plan.samples * P,
                     _timed(lambda: _pipeline(plan, w, with_stats=False), args.repeats)))
    for r in rows:
        r["ratio_to_baseline"] = r["rate"] / rows[0]["rate"]
    return rows, info


def limbs_main(args) -> int:
    """``--only limbs``: every shipped limb mechanism (:data:`LIMB_CONFIGS`), each beside
    its numpy-solver baseline measured in the same run; writes ``bench-limbs.json`` and
    ``bench-limbs.md`` into ``--out``."""
    from screwerr.study import versions

    names = args.mechanisms or LIMB_CONFIGS
    report = {"workers": args.workers, "cpus": os.cpu_count(),
              "machine": platform.processor() or platform.machine(),
              "versions": versions(), "date": time.strftime("%Y-%m-%d"),
              "repeats": args.repeats, "mechanisms": {}}
    lines = [f"# screwerr limb-mechanism benchmark ({report['date']}, {args.workers} "
             f"workers, {os.cpu_count()} CPUs)", "",
             f"Each row: the median of {args.repeats} timed runs (the baseline of at most 3);"
             " sampling and per-pose statistics included unless said; float64.", ""]
    with tempfile.TemporaryDirectory() as td:
        for name in names:
            rows, info = _limb_rows(Path(td), name, args)
            report["mechanisms"][name] = {**info, "results": rows}
            lines += [f"## configs/{name}.yaml: {info['limbs']} limbs, "
                      f"{info['error_parameters']} error parameters "
                      f"({info['virtual_screws']} virtual screws), {info['poses']} poses, "
                      f"solver {info['solver']}", "",
                      "| model | sample-poses | seconds | sample-poses/s | ratio to numpy "
                      "solver | slowest – fastest |", "| --- | ---: | ---: | ---: | ---: | ---: |"]
            for r in rows:
                lines.append(f"| {r['model']} | {r['sample_poses']:.0e} | {r['seconds']:.3f}"
                             f" | {r['rate']:.3g} | {r['ratio_to_baseline']:.3g} | "
                             f"{r['sample_poses'] / r['seconds_max']:.2g} – "
                             f"{r['sample_poses'] / r['seconds_min']:.2g} |")
            lines.append("")
            print("\n".join(lines[-len(rows) - 5:]), flush=True)
    _write_report(args.out, "bench-limbs", report, lines, echo=False)
    return 0


# -- loads and compliance (issue 10) --------------------------------------------------------
LOADS = """
loads:
  payload: {mass: %s, cog: [0, 0, 60], inertia: [20000, 20000, 8000, 0, 0, 0]}
  wrench: {force: [0, 0, -50], frame: tool}
compliance:
  joints: {all: "2e8 N*mm/rad"}
  beams:
    - {links: all, material: {E: "207 GPa", G: "80 GPa"}, section: {tube: {d: 80, t: 6}}}
"""


def _loads_variants(config: str) -> dict[str, str]:
    """The benchmark config without loads, with deterministic loads and compliance, and
    with a random payload mass (the same loads)."""
    return {"no loads": config, "loads + compliance": config + LOADS % "5",
            "random payload": config + LOADS % '"5 ± 0.5 kg"'}


def loads_main(args) -> int:
    """``--only loads``: the Puma 560 benchmark run (exact and first order, statistics
    included) without loads, with loads and compliance (the elastic deflection composed
    into every sample-pose) and with a random payload, at 1e7 sample-poses (1e6 with
    ``--quick``), measured in one run, interleaved (each repeat times every variant once,
    so drifts of the VM's speed fall on all alike); the ratio of each to the run without
    loads. Writes ``bench-loads.json`` and ``bench-loads.md``."""
    from screwerr.study import versions

    sp = 10**6 if args.quick else 10**7
    report = {"workers": args.workers, "cpus": os.cpu_count(), "versions": versions(),
              "date": time.strftime("%Y-%m-%d"), "repeats": args.repeats,
              "sample_poses": sp, "results": []}
    lines = [f"# screwerr loads benchmark ({report['date']}, {args.workers} workers, "
             f"{os.cpu_count()} CPUs)", "",
             f"Puma 560 (the main benchmark's config), {sp:.0e} sample-poses, sampling and "
             f"statistics included; median of {args.repeats} interleaved repeats.", "",
             "| model | variant | seconds | sample-poses/s | ratio to no loads |",
             "| --- | --- | ---: | ---: | ---: |"]
    with tempfile.TemporaryDirectory() as td:
        tmp = Path(td)
        for model in ("exact", "linear"):
            plans = {}
            for k, (label, cfg) in enumerate(_loads_variants(CONFIG).items()):
                d = tmp / f"{model}-{k}"
                d.mkdir()
                plans[label] = _plan(d, sp // POSES, model, cfg)
                _pipeline(_plan(d, 2048, model, cfg), args.workers)     # compile, warm
            times = {label: [] for label in plans}
            for _ in range(max(1, args.repeats)):
                for label, plan in plans.items():
                    times[label].append(_pipeline(plan, args.workers))
            base = float(np.median(times["no loads"]))
            for label, ts in times.items():
                med = float(np.median(ts))
                row = {"model": model, "variant": label, "seconds": med,
                       "seconds_min": min(ts), "seconds_max": max(ts),
                       "rate": sp / med, "ratio_to_no_loads": med / base}
                report["results"].append(row)
                lines.append(f"| {model} | {label} | {med:.3f} | {sp / med:.3g} | "
                             f"{med / base:.3f} |")
            print("\n".join(lines[-3:]), flush=True)
    _write_report(args.out, "bench-loads", report, lines)
    return 0


def _write_report(out, stem: str, report: dict, lines: list[str], echo: bool = True) -> None:
    """``<stem>.json`` (the report) and ``<stem>.md`` (the lines) into ``out``; the
    table printed too (``echo``)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{stem}.json").write_text(json.dumps(report, indent=2))
    text = "\n".join(lines) + "\n"
    (out / f"{stem}.md").write_text(text)
    if echo:
        print(text)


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
    ap.add_argument("--only", choices=("serial", "delta", "distributed", "limbs", "loads"),
                    default=None)
    ap.add_argument("--repeats", type=int, default=5,
                    help="timed runs per row; the median is reported (default 5)")
    ap.add_argument("--mechanisms", nargs="+", choices=LIMB_CONFIGS, default=None,
                    help="with --only limbs: these shipped configs only")
    args = ap.parse_args(argv)
    if args.only == "distributed":
        return distributed_main(args)
    if args.only == "limbs":
        return limbs_main(args)
    if args.only == "loads":
        return loads_main(args)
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
    _write_report(args.out, "bench", report, lines)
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
    rows += _serial_parts(tmp, args.repeats)
    mem = {n: _memory(tmp, n) for n in ((2_000, 20_000) if args.quick
                                         else (10_000, 100_000))}
    return rows, n_params, n_screws, mem


def _serial_parts(tmp: Path, repeats: int, n_blocks: int = 8) -> list[dict]:
    """Where a block's time goes (issue 11): one thread, BLAS at one thread, ``n_blocks``
    different blocks of 1024 samples x 100 poses in turn (so that the statistics see
    fresh values, as in a run), each part on its own: sampling and screw map, the exact
    and the first-order model, and the statistics of a block (the fused scan and the
    histogram counting)."""
    from threadpoolctl import threadpool_limits

    from screwerr.sampling import blocks as sampling
    from screwerr.statistics.streaming import PoseStats

    plan = _plan(tmp, n_blocks * 1024, "exact")
    prop = plan.propagator
    n, P = plan.block_size, prop.n_poses

    def draw(b):
        x = sampling.draw(plan.seed, plan.method, b, n, plan.param_table, plan.copula,
                          block=n)
        return plan.screw_map(x, np.empty((n, prop.m)))

    deltas = [draw(b) for b in range(n_blocks)]
    vals = [prop.exact(d) for d in deltas]
    out = np.empty((n, P, 8))
    stats = PoseStats(P, plan.columns, n_samples_total=10**7)

    def scan(b):
        sc = stats.scanner(vals[b], start=0)
        sc.rows(0, n)
        sc.close()

    parts = [("part: sampling + screw map", draw),
             ("part: exact model (factors + chain)", lambda b: prop.exact(deltas[b], out)),
             ("part: first-order model", lambda b: prop.linear(deltas[b], out)),
             ("part: statistics of a block (scan + count)", scan)]
    rows = []
    with threadpool_limits(1):
        for name, fn in parts:
            def run(fn=fn) -> float:
                t0 = time.perf_counter()
                for b in range(n_blocks):
                    fn(b)
                return time.perf_counter() - t0
            run()
            rows.append(_row(f"{name}, 1 thread", n_blocks * n * P, _timed(run, repeats)))
    return rows


# -- distributed (issue 12) -------------------------------------------------------------
def _dist_pipeline(ex, plan) -> tuple[float, dict]:
    """The blocks of ``plan`` on the cluster of ``ex`` with the per-pose statistics
    (merged and folded on this client, as a run does), no files; (seconds, its tasks'
    figures)."""
    from screwerr.execution.distributed import stats_params
    from screwerr.statistics.streaming import PoseStats
    from screwerr.study import _rounds

    stats = PoseStats(**stats_params(plan))
    ex.expect(plan, _rounds(plan), None)
    t0 = time.perf_counter()
    for summary, _ in ex.blocks(plan, (0, _rounds(plan)[-1][1]), stats, []):
        stats.fold(summary)
    stats.result()
    dt = time.perf_counter() - t0
    rec = ex.job_record(plan)
    ex.release(plan)
    return dt, rec


def _task_latency(ex, n: int = 50) -> float:
    """Median round trip (s) of an empty Dask task from this client: Dask's own cost
    per task."""
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        ex.client.submit(int, 1, pure=False).result()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def distributed_main(args) -> int:
    """``--only distributed``: a LocalCluster of ``--workers`` worker processes (one
    thread each) against the in-process run on as many threads, at 1e8 and 1e9
    sample-poses of the Puma 560 (exact model, statistics included), same run. The
    cluster's start-up and its workers' kernel loading are measured apart (a cluster
    is started once for many runs)."""
    from screwerr.execution.distributed import DaskExecutor
    from screwerr.study import versions

    sizes = [10**6, 10**7] if args.quick else [10**8, 10**9]
    rows = []
    with tempfile.TemporaryDirectory() as td:
        tmp = Path(td)
        t0 = time.perf_counter()
        ex = DaskExecutor("local", args.workers)
        start_s = time.perf_counter() - t0
        try:
            t0 = time.perf_counter()
            _dist_pipeline(ex, _plan(tmp, 4096, "exact"))       # workers load kernels
            warm_s = time.perf_counter() - t0
            _pipeline(_plan(tmp, 4096, "exact"), args.workers)
            latency = _task_latency(ex)
            for sp in sizes:
                plan = _plan(tmp, sp // POSES, "exact")
                reps = args.repeats if sp <= 10**8 else min(args.repeats, 3)
                local = _timed(lambda: _pipeline(plan, args.workers), reps)
                recs = []

                def dist():
                    dt, rec = _dist_pipeline(ex, plan)
                    recs.append((dt, rec))
                    return dt
                remote = _timed(dist, reps)
                dt, rec = sorted(recs, key=lambda r: r[0])[len(recs) // 2]
                busy = args.workers * dt - rec["tasks"] * rec["compute_s_per_task"]
                rows.append({"sample_poses": sp,
                             "in_process": _row(f"in-process, {args.workers} threads",
                                                sp, local),
                             "cluster": _row(f"LocalCluster, {args.workers} workers",
                                             sp, remote),
                             "ratio": local["seconds"] / remote["seconds"],
                             "tasks": rec["tasks"],
                             "blocks_per_task": rec["blocks_per_task"],
                             "bytes_per_task": rec["bytes_per_task"],
                             "compute_s_per_task": rec["compute_s_per_task"],
                             "client_merge_s_per_task": rec["client_merge_s_per_task"],
                             "overhead_s_per_task": busy / max(rec["tasks"], 1)})
        finally:
            ex.close()
    report = {"workers": args.workers, "cpus": os.cpu_count(), "poses": POSES,
              "cluster_start_s": start_s, "cluster_warm_up_s": warm_s,
              "empty_task_round_trip_s": latency, "results": rows,
              "versions": versions(), "date": time.strftime("%Y-%m-%d")}
    lines = [f"# screwerr on a Dask LocalCluster ({report['date']}, {args.workers} "
             f"workers, {os.cpu_count()} CPUs)", "",
             f"Puma 560, {POSES} poses, exact model, sampling and per-pose statistics "
             f"included; medians (bench-distributed.json has the spread). Cluster start "
             f"{start_s:.2f} s, first task per worker (kernels loaded) {warm_s:.2f} s, "
             f"an empty task's round trip {latency * 1e3:.2f} ms: not in the rows.", "",
             "| sample-poses | in-process s | cluster s | cluster / in-process throughput "
             "| tasks | blocks/task | bytes/task | compute s/task | client merge s/task "
             "| overhead s/task |",
             "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for r in rows:
        lines.append(f"| {r['sample_poses']:.0e} | {r['in_process']['seconds']:.2f} | "
                     f"{r['cluster']['seconds']:.2f} | {r['ratio']:.3f} | {r['tasks']} | "
                     f"{r['blocks_per_task']} | {r['bytes_per_task']:.3g} | "
                     f"{r['compute_s_per_task']:.3f} | "
                     f"{r['client_merge_s_per_task']:.4f} | "
                     f"{r['overhead_s_per_task']:.4f} |")
    _write_report(args.out, "bench-distributed", report, lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
