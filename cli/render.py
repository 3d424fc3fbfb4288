"""Terminal rendering with rich: the only place that prints."""

from __future__ import annotations

import numpy as np

import math
import sys

from rich.console import Console
from rich.markup import escape
from rich.table import Table


class _Lazy:
    """A rich console bound to the current sys.stdout/stderr at each use (CI logs and
    test runners swap them); 120 columns where there is no terminal."""

    def __init__(self, stderr: bool) -> None:
        self.stderr = stderr

    def _console(self) -> Console:
        stream = sys.stderr if self.stderr else sys.stdout
        width = None if stream.isatty() else 120
        return Console(file=stream, highlight=False, width=width)

    def __getattr__(self, name):
        return getattr(self._console(), name)


out = _Lazy(stderr=False)
err = _Lazy(stderr=True)

COLUMN_LABELS = {
    "dx_mm": "dx [mm]", "dy_mm": "dy [mm]", "dz_mm": "dz [mm]", "dpos_mm": "|dp| [mm]",
    "rx_rad": "rx [rad]", "ry_rad": "ry [rad]", "rz_rad": "rz [rad]",
    "drot_rad": "|dr| [rad]",
}


def fmt(v) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return f"{v:.4g}"


def error(message: str) -> None:
    err.print(f"[bold red]error:[/] {escape(message)}", soft_wrap=True)


def run_summary(rec: dict, out_dir: str | None = None) -> None:
    """The summary table of a finished run (from its run.json record)."""
    tm = rec["trajectory_max"]
    title = (f"{rec['name']}: {rec['samples']} samples x {rec['n_poses']} poses, "
             f"model {rec['model']}, seed {rec['seed']}")
    t = Table(title=title, title_justify="left")
    t.add_column("error")
    for h in ("min", "p50", "p95", "p99", "max", "max at pose", "t [s]"):
        t.add_column(escape(h), justify="right")
    for col in rec["columns"]:
        base = col[:-4] if col.endswith("_lin") else col
        label = COLUMN_LABELS.get(base, base) + (" (1st order)" if col != base else "")
        s = tm[col]
        mx = s["max"]
        t.add_row(escape(label), fmt(s["min"]["value"]), fmt(s["p50"]["value"]),
                  fmt(s["p95"]["value"]), fmt(s["p99"]["value"]), fmt(mx["value"]),
                  str(mx["pose"]) if mx["pose"] is not None else "-",
                  fmt(mx.get("t_s")))
    out.print(t)
    out.print("min: smallest per-pose minimum along the trajectory; p50..max: largest "
              "per-pose value.", style="dim")
    q = rec.get("quantiles")
    if q and q["method"] != "exact":
        eb = q["error_bound"]
        out.print(f"p50/p95/p99 from streaming histograms, {q['method'].split('(')[1][:-1]}: "
                  f"within {fmt(eb.get('dpos_mm'))} mm (|dp|) and {fmt(eb.get('drot_rad'))} "
                  "rad (|dr|) of the exact sample quantiles", style="dim")
    piv = rec.get("p99_intervals") or {}
    if piv:
        parts = [f"{escape(COLUMN_LABELS.get(c.split('_lin')[0], c))} {fmt(v['ci_low'])} .. "
                 f"{fmt(v['ci_high'])} (pose {v['pose']})" for c, v in piv.items()
                 if not c.endswith("_lin")]
        if parts:
            out.print("95 % interval of the largest p99: " + "; ".join(parts), style="dim")
    auto = rec.get("auto_samples")
    if auto:
        last = auto["rounds"][-1] if auto["rounds"] else {}
        state = "reached" if auto["reached"] else "NOT reached (max_samples hit)"
        out.print(f"samples: auto — precision {state} after {last.get('samples')} samples "
                  f"in {len(auto['rounds'])} rounds")
    conv = rec.get("convergence")
    if conv is not None:
        n = conv["not_converged"]
        if n:
            out.print(f"[yellow]warning:[/] perturbed forward kinematics did not converge for "
                      f"{n} sample-poses on {conv['poses_affected']} poses (most: "
                      f"{conv['worst_pose_not_converged']} at pose {conv['worst_pose']}); "
                      f"they are flagged converged = false in cloud.parquet and left out "
                      f"of every statistic (summary column not_converged)")
        else:
            out.print(f"perturbed forward kinematics: every sample-pose converged (Newton "
                      f"steps below {conv['tolerance_mm']:g} mm)", style="dim")
    bad = rec.get("invalid_sample_poses", 0) - (conv["not_converged"] if conv else 0)
    if bad > 0:
        out.print(f"[yellow]warning:[/] {bad} sample-poses gave non-finite errors and are "
                  "left out of the statistics (see the count column of the summary)")
    md = rec.get("model_difference")
    if md:
        out.print("exact - first order: max |diff| "
                  f"{fmt(md['dpos_mm']['max_abs'])} mm in |dp|, "
                  f"{fmt(md['drot_rad']['max_abs'])} rad in |dr|")
    tim = rec.get("timings", {})
    if tim:
        comp = tim.get("compile_s", 0)
        if comp > 1.0:
            out.print(f"(first run after installing: {comp:.1f} s compiling the kernels, "
                      "cached from now on)", style="dim")
        out.print(f"time {tim.get('total_s', 0):.2f} s "
                  f"({rec.get('throughput_sample_poses_per_s', 0):.3g} sample-poses/s "
                  f"sampled, propagated and summarised)", style="dim")
    wcr = rec.get("worst_case")
    if wcr:
        p, r = wcr["dpos_mm"], wcr["drot_rad"]
        out.print(f"worst case over the tolerance region (first order, certified): "
                  f"|dp| {fmt(p['value'])} mm at pose {p['pose']} (exact model there "
                  f"{fmt(p['exact_at_extreme'])}), |dr| {fmt(r['value'])} rad at pose "
                  f"{r['pose']} (exact {fmt(r['exact_at_extreme'])})")
    iso = rec.get("iso9283")
    if iso:
        tmx = iso["trajectory_max"]
        out.print(f"ISO 9283 over {iso['units']} units x {iso['motions']} motions: accuracy "
                  f"AP p95 {fmt(tmx['AP_mm']['p95']['value'])} mm (pose "
                  f"{tmx['AP_mm']['p95']['pose']}), repeatability RP p95 "
                  f"{fmt(tmx['RP_mm']['p95']['value'])} mm (pose "
                  f"{tmx['RP_mm']['p95']['pose']}); orientation APr p95 "
                  f"{fmt(tmx['APr_rad']['p95']['value'])}, RPr p95 "
                  f"{fmt(tmx['RPr_rad']['p95']['value'])} rad")
    contributors(rec.get("contributions"))
    capability(rec.get("capability"))
    checks(rec.get("checks", []))
    if out_dir:
        out.print(f"results in {out_dir}")


def contributors(contrib: dict | None, top: int = 5) -> None:
    """Ranked first-order contributors to the mean square errors along the trajectory."""
    if not contrib:
        return
    t = Table(title="largest contributors (first order)", title_justify="left",
              caption="share of the mean square error along the trajectory",
              caption_justify="left")
    for h in ("#", "to |dp|^2", "share", "to |dr|^2", "share"):
        t.add_column(escape(h), justify="right" if h in ("#", "share") else "left")
    pos, rot = contrib.get("dpos_mm_ms", []), contrib.get("drot_rad_ms", [])
    for i in range(min(top, max(len(pos), len(rot)))):
        a = pos[i] if i < len(pos) else None
        b = rot[i] if i < len(rot) else None
        t.add_row(str(i + 1),
                  escape(a["parameter"]) if a else "", f"{a['share']:.1%}" if a else "",
                  escape(b["parameter"]) if b else "", f"{b['share']:.1%}" if b else "")
    out.print(t)


def capability(cap: dict | None) -> None:
    """Out-of-spec fractions (whole trajectory) and the smallest per-pose Cpk."""
    if not cap:
        return
    t = Table(title="capability against spec (95 % exact intervals)", title_justify="left")
    for h in ("output", "limit", "out of spec (any pose)", "ppm", "95 % CI ppm",
              "worst pose", "min Cpk", "at pose"):
        t.add_column(escape(h), justify="left" if h == "output" else "right")
    for out_, c in cap.items():
        t.add_row(escape(out_), fmt(c["limit"]), f"{c['n_out']} / {c['n_samples']}",
                  fmt(c["ppm"]), f"{fmt(1e6 * c['ci_low'])} .. {fmt(1e6 * c['ci_high'])}",
                  str(c["worst_pose"]), fmt(c["min_cpk"]), str(c["min_cpk_pose"]))
    out.print(t)


def checks(results: list[dict]) -> None:
    for c in results:
        if c["passed"]:
            out.print(f"[green]PASS[/] {escape(c['check'])}  (value {fmt(c['value'])} at pose "
                      f"{c['pose']})")
        elif c.get("value") is None:
            out.print(f"[red]FAIL[/] {escape(c['check'])}  "
                      f"({escape(str(c.get('reason', 'no value')))})")
        else:
            out.print(f"[red]FAIL[/] {escape(c['check'])}  (value {fmt(c['value'])} at pose "
                      f"{c['pose']})")


def sweep_summary(summary: dict, out_dir: str) -> None:
    """One row per sweep point: swept values, headline statistics, checks."""
    df = summary["table"]
    t = Table(title=f"sweep {summary['name']}: {len(df)} points ({summary['mode']})",
              title_justify="left")
    cols = ["point"] + summary["keys"] + ["dpos_mm_p99", "dpos_mm_max", "drot_rad_p99",
                                           "drot_rad_max", "checks_passed"]
    for c in cols:
        t.add_column(escape(c), justify="right")
    for _, row in df.iterrows():
        cells = []
        for c in cols:
            v = row[c]
            if c == "checks_passed":
                cells.append("[green]PASS[/]" if v else "[red]FAIL[/]")
            elif isinstance(v, float):
                cells.append(fmt(v))
            else:
                cells.append(escape(str(v)))
        t.add_row(*cells)
    out.print(t)
    out.print(f"results in {out_dir} (sweep.parquet, sweep.csv, point-NNN/)")


def fit(fit_obj) -> None:
    t = Table(title=f"ISO 286 fit {fit_obj.nominal_mm:g} {fit_obj.hole}/{fit_obj.shaft}",
              title_justify="left")
    for h in ("", "lower [um]", "upper [um]"):
        t.add_column(escape(h), justify="right" if h else "left")
    t.add_row(f"hole {fit_obj.hole}", f"EI {fit_obj.hole_EI_um:+g}", f"ES {fit_obj.hole_ES_um:+g}")
    t.add_row(f"shaft {fit_obj.shaft}", f"ei {fit_obj.shaft_ei_um:+g}",
              f"es {fit_obj.shaft_es_um:+g}")
    t.add_row("clearance", f"{fit_obj.clearance_min_um:+g}", f"{fit_obj.clearance_max_um:+g}")
    out.print(t)
    out.print(f"{fit_obj.kind} fit")


def validation(plan, info: dict) -> None:
    """What `screwerr validate` prints: mechanism, poses, sources."""
    chain = plan.chain
    cfg = plan.cfg
    out.print(f"[bold]{cfg.name}[/]: {cfg.source_path} is valid "
              f"(config hash {cfg.config_hash[:12]})")
    if chain is None:
        _parallel_mechanism(plan)
    else:
        t = Table(title=f"mechanism: serial, convention {chain.convention}",
                  title_justify="left")
        keys = list(chain.description[0].keys()) if chain.description else []
        for k in keys:
            t.add_column(k)
        for d in chain.description:
            t.add_row(*[_val(d[k]) for k in keys])
        out.print(t)
    out.print("lengths in mm, angles in rad", style="dim")
    tr = Table(title=f"trajectory: {plan.trajectory.n_poses} poses "
                     f"({cfg.trajectory.kind})", title_justify="left")
    for h in ("pose", "t [s]", "x [mm]", "y [mm]", "z [mm]"):
        tr.add_column(escape(h), justify="right")
    for row in info["poses"]:
        tr.add_row(*[fmt(v) if not isinstance(v, str) else v for v in row])
    out.print(tr)
    ts = Table(title=f"error sources: {info['n_params']} sampled parameters",
               title_justify="left")
    for h in ("#", "source", "label", "joints", "parameters"):
        ts.add_column(h)
    for s in info["sources"]:
        ts.add_row(str(s["entry"]), s["source"], s["label"], ", ".join(s["joints"]),
                   str(len(s["parameters"])))
    out.print(ts)
    out.print(f"sampling: {plan.samples} samples, method {plan.method}, seed {plan.seed}; "
              f"model {plan.model}; output {plan.out_dir}")
    for c in cfg.checks:
        out.print(f"check: {c.text}")


def _parallel_mechanism(plan) -> None:
    """Limbs of a parallel mechanism: joints base to platform, actuators, sites."""
    prop = plan.propagator
    mech = prop.mech
    geo = ", ".join(f"{k} {_val(v)}" for k, v in mech.description.items()
                    if not isinstance(v, list))
    t = Table(title=f"mechanism: {mech.kind}, {len(mech.limbs)} limbs, "
                    f"{mech.dof} actuators ({', '.join(mech.actuators)})"
                    + (f"; {geo}" if geo else ""), title_justify="left")
    for h in ("limb", "joints (base to platform)", "actuated", "closure"):
        t.add_column(h)
    forms = mech.limb_forms()
    for limb, form in zip(mech.limbs, forms):
        t.add_row(limb.name, " - ".join(f"{g.kind} {g.name}" for g in limb.groups),
                  ", ".join(dict.fromkeys(limb.actuated[k] for k in sorted(limb.actuated))),
                  "distance" if form is not None else
                  ("rotation" if mech.spherical else "full"))
    out.print(t)
    out.print(f"exact model: {prop.solver} Newton solver, steps to "
              f"{prop.tolerance_mm:g} mm", style="dim")
    if len(prop.q_act):
        units = ["deg" if jt == "R" else "mm" for jt in mech.actuator_types]
        lo = [np.degrees(v) if u == "deg" else v for v, u in
              zip(prop.q_act.min(axis=0), units)]
        hi = [np.degrees(v) if u == "deg" else v for v, u in
              zip(prop.q_act.max(axis=0), units)]
        out.print("actuator commands along the trajectory: " + "; ".join(
            f"{a} {fmt(a0)}..{fmt(a1)} {u}" for a, a0, a1, u in
            zip(mech.actuators, lo, hi, units)))


def _val(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_val(x) for x in v) + "]"
    return str(v)
