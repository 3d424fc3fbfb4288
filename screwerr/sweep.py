"""``screwerr sweep``: run every point of a config's ``sweep:`` grid.

Each point is the config with the point's ``--set`` overrides applied; every point is
validated before anything runs (bad input writes nothing). The sweep directory is one
unit (:mod:`screwerr.results.transaction`): the points run into its staging directory as
``point-NNN/`` (each a complete results directory), then ``sweep.parquet`` /
``sweep.csv`` (one row per point: the swept values, the headline statistics — the
trajectory maxima of p99 and max of ``dpos_mm`` and ``drot_rad`` —, every check's value
and verdict, the point's status and exit code) and the manifest ``sweep.json`` are
written and the whole directory swapped in.

A point that fails at run time (no valid sample-pose, a machine problem, a bug) does not
stop the sweep: its row says why, the other points still run, and the sweep's exit code
is the worst of its points' (0 pass, 1 a check failed, 2 bad input or environment, 3 a
bug). ``--junit`` gets one test case per point and check, an ``<error>`` for a point that
failed to run.
"""

from __future__ import annotations

import json
import time
import traceback
import xml.etree.ElementTree as ET
from datetime import datetime, timezone
from pathlib import Path

from screwerr import __version__
from screwerr.config import load_config
from screwerr.errors import ConfigError, InputError, ScrewerrError
from screwerr.study import prepare, run

HEADLINE = [("dpos_mm", "p99"), ("dpos_mm", "max"), ("drot_rad", "p99"),
            ("drot_rad", "max")]
ELASTIC_HEADLINE = [("dpos_el_mm", "max"), ("drot_el_rad", "max")]

# run options that set a config key: a sweep over that key and the flag contradict
_FLAG_KEYS = {"samples": ("sampling", "samples"), "seed": ("sampling", "seed"),
              "model": ("model",)}


def override_text(key: str, value) -> str:
    """A ``--set`` override for one swept value (JSON is valid YAML)."""
    return f"{key}={json.dumps(value, ensure_ascii=False)}"


def normalise_key(key: str) -> tuple:
    """A dotted key as a path: list indices as integers (``tolerances.01.fit`` and
    ``tolerances.1.fit`` are one key)."""
    return tuple(int(p) if p.isdigit() else p for p in str(key).strip().split("."))


def _dotted(path: tuple) -> str:
    return ".".join(str(p) for p in path)


def _check_keys(base, path, overrides, run_opts) -> None:
    """Refuse swept keys that name one key twice, and flags or ``--set`` overrides that
    set a swept key (every point would run with the same value)."""
    file = str(path)
    seen: dict[tuple, str] = {}
    for key in base.sweep.keys:
        k = normalise_key(key)
        if k in seen:
            raise ConfigError(f"swept keys '{seen[k]}' and '{key}' name the same config "
                              f"key ({_dotted(k)}); expected each key once",
                              file=file, path="sweep.keys")
        seen[k] = key
    for k in seen:
        if k[:1] == ("execution",):
            raise ConfigError(f"'{seen[k]}' cannot be swept: where the blocks run changes "
                              f"no result (use --scheduler for the whole sweep)",
                              file=file, path="sweep.keys")
    for flag, k in _FLAG_KEYS.items():
        if run_opts.get(flag) is not None and k in seen:
            raise InputError(f"--{flag} contradicts the sweep over '{seen[k]}' in {file}: "
                             f"every point would run with --{flag} {run_opts[flag]}; "
                             f"drop --{flag} or the swept key")
    for text in overrides:
        k = normalise_key(text.partition("=")[0])
        for swept in seen:
            if k[:len(swept)] == swept or swept[:len(k)] == k:
                raise InputError(f"--set {text} contradicts the sweep over "
                                 f"'{seen[swept]}' in {file}; drop one of them")


def plan_sweep(path: str | Path, overrides=(), **run_opts) -> tuple[object, list, Path]:
    """Validate the base config and every point; returns (base config, [(point,
    point overrides, Plan)], output directory). Raises ConfigError / InputError naming
    the point."""
    from screwerr.results.transaction import check_target

    base = load_config(path, overrides)
    if base.sweep is None:
        raise ConfigError("has no 'sweep:' grid; expected sweep: {keys: {KEY: [values]}}",
                          file=str(path), path="sweep")
    _check_keys(base, path, overrides, run_opts)
    if base.output.cloud.url is not None:
        raise ConfigError("a sweep writes each point's cloud into the point's directory; "
                          "output.cloud.url applies to 'screwerr run'", file=str(path),
                          path="output.cloud.url")
    out_root = run_opts.pop("out", None)
    if out_root is not None and not str(out_root).strip():
        check_target(str(out_root))             # an empty --out: refused, named
    out_root = Path(out_root) if out_root else (
        Path(base.output.dir) if base.output.dir else Path("results") / base.name / "sweep")
    check_target(out_root)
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


def _run_point(plan, workers: int, notify, executor=None
               ) -> tuple[dict | None, int, str | None]:
    """(record, exit code, error message) of one point; only Ctrl-C / SIGTERM escape."""
    try:
        rec = run(plan, workers=workers, notify=notify, executor=executor)
    except ScrewerrError as exc:
        return None, 2, str(exc)
    except Exception as exc:           # a bug: reported in the point's row, exit 3
        tb = traceback.format_exception_only(type(exc), exc)[-1].strip()
        return None, 3, f"internal error (a bug in screwerr): {tb}"
    return rec, 0 if rec["checks_passed"] else 1, None


def run_sweep(base, points, out_root: Path, *, workers: int = 1, progress=None,
              notify=None) -> dict:
    """Run every planned point into the staged sweep directory; write sweep.parquet,
    sweep.csv and the manifest sweep.json; commit. Returns the sweep summary (with
    ``table``, the DataFrame, and ``exit_code``, the worst point's). With a scheduler
    (the points' ``plan.scheduler``) every point's tasks go to one Dask cluster in one
    stream, queued up front, so that the cluster stays busy from point to point."""
    from screwerr.results.transaction import ResultsDir

    check_texts = [c.text for c in base.checks]
    started = datetime.now(timezone.utc).isoformat(timespec="seconds")
    rows, records = [], []
    scheduler = points[0][2].scheduler if points else None
    executor = None
    if scheduler is not None:                 # one cluster, one stream of every point
        from screwerr.execution.distributed import DaskExecutor

        executor = DaskExecutor(scheduler, workers, source=points[0][2].scheduler_source)
    try:
        with ResultsDir.open(out_root) as rd:
            return _sweep_points(base, points, rd, workers, progress, notify, executor,
                                 check_texts, started, rows, records)
    finally:
        if executor is not None:
            executor.close()


def _sweep_points(base, points, rd, workers, progress, notify, executor, check_texts,
                  started, rows, records) -> dict:
    import pandas as pd

    from screwerr.products.cloud import cloud_spool
    from screwerr.results.writers import unit_of_column, units_from_columns, write_csv, \
        write_parquet
    from screwerr.study import _rounds

    if executor is not None:
        for i, (_point, _sets, plan) in enumerate(points):
            spool = cloud_spool(plan, rd, f"cloud-{i:03d}")
            executor.expect(plan, _rounds(plan), spool)
    for i, (point, sets, plan) in enumerate(points):
        final = plan.out_dir
        plan.out_dir = rd.stage / final.name
        t0 = time.perf_counter()
        rec, code, error = _run_point(plan, workers, notify, executor)
        if executor is not None:            # whatever the point left of its tasks
            executor.release(plan)
        seconds = time.perf_counter() - t0
        status = ("error" if error is not None else "passed" if code == 0
                  else "failed")
        row = {"point": i, **point}
        for col, st in HEADLINE:
            row[f"{col}_{st}"] = (rec["trajectory_max"][plan.primary(col)][st]["value"]
                                  if rec is not None else float("nan"))
        if "dpos_el_mm" in plan.report_columns:       # loads and compliance: the elastic
            for col, st in ELASTIC_HEADLINE:          # part beside the total
                row[f"{col}_{st}"] = (rec["trajectory_max"][col][st]["value"]
                                      if rec is not None else float("nan"))
        for j in range(len(check_texts)):
            c = rec["checks"][j] if rec is not None and j < len(rec["checks"]) else {}
            row[f"check{j}_value"] = c.get("value", float("nan"))
            row[f"check{j}_passed"] = bool(c.get("passed", False))
        row["checks_passed"] = bool(rec is not None and rec["checks_passed"])
        row["status"] = status
        row["exit_code"] = code
        row["error"] = error or ""
        row["time_s"] = seconds
        row["dir"] = str(final)
        rows.append(row)
        records.append({"point": i, "overrides": sets, "status": status,
                        "exit_code": code, "error": error, "time_s": seconds,
                        "checks": rec["checks"] if rec is not None else [],
                        "dir": str(final)})
        if progress is not None:
            progress(i + 1, len(points))
    df = pd.DataFrame(rows)
    for k in base.sweep.keys:
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                   for v in df[k]):
            df[k] = df[k].map(lambda v: v if isinstance(v, str) else json.dumps(v))
    units = units_from_columns(df.columns, overrides={
        **{k: "as the swept key" for k in base.sweep.keys},
        **{f"check{j}_value": unit_of_column(c.column) for j, c in
           enumerate(base.checks)}})
    write_parquet(rd.stage / "sweep.parquet", df, units=units,
                  config_hash=base.config_hash, extra_meta={"checks": check_texts})
    write_csv(rd.stage / "sweep.csv", df)
    exit_code = max((r["exit_code"] for r in records), default=0)
    summary = {"screwerr_version": __version__, "name": base.name,
               "config_file": str(base.source_path), "config_hash": base.config_hash,
               "keys": list(base.sweep.keys), "mode": base.sweep.mode,
               "checks": check_texts, "points": records, "started": started,
               "finished": datetime.now(timezone.utc).isoformat(timespec="seconds"),
               "passed": exit_code == 0, "exit_code": exit_code}
    rd.commit(summary, "sweep.json")
    summary["table"] = df
    return summary


def junit_xml(summary: dict) -> str:
    """JUnit XML: one test case per point and check (per point when there are none); a
    point that failed to run is one case with an ``<error>``."""
    cases = []                                   # (name, seconds, failure, error)
    for p in summary["points"]:
        label = p.get("label") or f"point {p['point']}: " + ", ".join(p["overrides"])
        t = p.get("time_s") or 0.0
        if p.get("status") == "error":
            cases.append((label, t, None, p.get("error") or "the point failed to run"))
            continue
        if not p["checks"]:
            cases.append((label, t, None, None))
        for c in p["checks"]:
            msg = None if c["passed"] else (
                f"{c['check']}: value {c['value']} at pose {c['pose']}"
                if c.get("value") is not None else f"{c['check']}: {c.get('reason')}")
            cases.append((f"{label} | {c['check']}", t / max(len(p["checks"]), 1), msg,
                          None))
    total = sum(t for _, t, _, _ in cases)
    suite = ET.Element("testsuite", name=f"screwerr sweep {summary['name']}",
                       tests=str(len(cases)),
                       failures=str(sum(f is not None for _, _, f, _ in cases)),
                       errors=str(sum(e is not None for _, _, _, e in cases)),
                       skipped="0", time=f"{total:.3f}",
                       timestamp=summary.get("started") or
                       datetime.now(timezone.utc).isoformat(timespec="seconds"))
    for name, t, failure, error in cases:
        tc = ET.SubElement(suite, "testcase", classname=f"screwerr.{summary['name']}",
                           name=name, time=f"{t:.3f}")
        if failure is not None:
            ET.SubElement(tc, "failure", message=failure).text = failure
        if error is not None:
            ET.SubElement(tc, "error", message=error.splitlines()[0][:500]).text = error
    root = ET.Element("testsuites", tests=suite.get("tests"),
                      failures=suite.get("failures"), errors=suite.get("errors"),
                      time=suite.get("time"))
    root.append(suite)
    return ET.tostring(root, encoding="unicode", xml_declaration=True)


def write_junit(path: str | Path, summary: dict) -> Path:
    """The JUnit report at ``path`` (parent folders created), atomically."""
    from screwerr.results.transaction import environment_error
    from screwerr.results.writers import write_text

    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        return write_text(path, junit_xml(summary))
    except OSError as exc:
        raise environment_error(exc, path) from None


def write_invalid_junit(path: str | Path, config: str | Path, message: str) -> Path:
    """A JUnit report for a sweep refused before it ran (bad input in a point): one
    test case with an ``<error>``, so that a CI job's report says why."""
    return write_junit(path, {"name": Path(config).stem, "points": [
        {"point": None, "label": "sweep configuration", "overrides": [],
         "status": "error", "exit_code": 2, "error": message, "time_s": 0.0,
         "checks": []}]})
