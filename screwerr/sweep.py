"""``screwerr sweep``: run every point of a config's ``sweep:`` grid.

Each point is the config with the point's ``--set`` overrides applied; every point is
validated before anything runs (bad input writes nothing).  Each point's results go to
``<out>/point-NNN/``; ``sweep.parquet`` / ``sweep.csv`` hold one row per point (the swept
values, the headline statistics — the trajectory maxima of p99 and max of ``dpos_mm``
and ``drot_rad`` — and every check's value and verdict), and ``--junit`` writes one test
case per point and check for CI.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

from screwerr.config import load_config
from screwerr.errors import ConfigError, InputError
from screwerr.study import prepare, run

HEADLINE = [("dpos_mm", "p99"), ("dpos_mm", "max"), ("drot_rad", "p99"),
            ("drot_rad", "max")]


def override_text(key: str, value) -> str:
    """A ``--set`` override for one swept value (JSON is valid YAML)."""
    return f"{key}={json.dumps(value, ensure_ascii=False)}"


def plan_sweep(path: str | Path, overrides=(), **run_opts) -> tuple[object, list, Path]:
    """Validate the base config and every point; returns (base config, [(point,
    point overrides, Plan)], output directory).  Raises ConfigError / InputError naming
    the point."""
    base = load_config(path, overrides)
    if base.sweep is None:
        raise ConfigError("has no 'sweep:' grid; expected sweep: {keys: {KEY: [values]}}",
                          file=str(path), path="sweep")
    out_root = run_opts.pop("out", None)
    out_root = Path(out_root) if out_root else (
        Path(base.output.dir) if base.output.dir else Path("results") / base.name / "sweep")
    points = []
    for i, point in enumerate(base.sweep.points()):
        sets = [override_text(k, v) for k, v in point.items()]
        try:
            cfg = load_config(path, list(overrides) + sets)
            plan = prepare(cfg, out=out_root / f"point-{i:03d}", overrides=sets, **run_opts)
        except (ConfigError, InputError) as exc:
            raise InputError(f"sweep point {i} ({', '.join(sets)}): {exc}") from None
        points.append((point, sets, plan))
    return base, points, out_root


def run_sweep(base, points, out_root: Path, *, workers: int = 1, progress=None) -> dict:
    """Run every planned point; write sweep.parquet, sweep.csv, sweep.json."""
    import pandas as pd

    from screwerr.results.writers import units_from_columns, write_csv, write_json, write_parquet

    rows, records = [], []
    check_texts = [c.text for c in base.checks]
    for i, (point, sets, plan) in enumerate(points):
        rec = run(plan, workers=workers)
        row = {"point": i}
        for k, v in point.items():
            row[k] = v
        for col, st in HEADLINE:
            row[f"{col}_{st}"] = rec["trajectory_max"][plan.primary(col)][st]["value"]
        for j, c in enumerate(rec["checks"]):
            row[f"check{j}_value"] = c["value"]
            row[f"check{j}_passed"] = bool(c["passed"])
        row["checks_passed"] = bool(rec["checks_passed"])
        row["dir"] = str(plan.out_dir)
        rows.append(row)
        records.append({"point": i, "overrides": sets, "checks": rec["checks"],
                        "dir": str(plan.out_dir)})
        if progress is not None:
            progress(i + 1, len(points))
    df = pd.DataFrame(rows)
    for k in base.sweep.keys:
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in df[k]):
            df[k] = df[k].map(lambda v: v if isinstance(v, str) else json.dumps(v))
    write_parquet(out_root / "sweep.parquet", df, units=units_from_columns(df.columns),
                  config_hash=base.config_hash, extra_meta={"checks": check_texts})
    write_csv(out_root / "sweep.csv", df)
    summary = {"name": base.name, "config_file": str(base.source_path),
               "keys": list(base.sweep.keys), "mode": base.sweep.mode,
               "checks": check_texts, "points": records,
               "passed": bool(df["checks_passed"].all()) if len(df) else True}
    write_json(out_root / "sweep.json", summary)
    summary["table"] = df
    return summary


def junit_xml(summary: dict) -> str:
    """JUnit XML: one test case per point and check (per point when there are none)."""
    cases = []
    for p in summary["points"]:
        label = f"point {p['point']}: " + ", ".join(p["overrides"])
        if not p["checks"]:
            cases.append((label, None))
        for c in p["checks"]:
            msg = None if c["passed"] else (
                f"{c['check']}: value {c['value']} at pose {c['pose']}"
                if c.get("value") is not None else f"{c['check']}: {c.get('reason')}")
            cases.append((f"{label} | {c['check']}", msg))
    suite = ET.Element("testsuite", name=f"screwerr sweep {summary['name']}",
                       tests=str(len(cases)),
                       failures=str(sum(m is not None for _, m in cases)))
    for name, msg in cases:
        tc = ET.SubElement(suite, "testcase", classname=f"screwerr.{summary['name']}",
                           name=name)
        if msg is not None:
            ET.SubElement(tc, "failure", message=msg).text = msg
    root = ET.Element("testsuites")
    root.append(suite)
    return ET.tostring(root, encoding="unicode", xml_declaration=True)
