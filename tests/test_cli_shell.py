"""The command line in the shell: ``python -m screwerr``, ``--version``, ``-h``, the help
text (flags as flags, choices, exit codes, examples), bounds on flags, tables that keep
every number whole at 80 and 60 columns, ``show``/``plot`` on an old or hand-edited
run.json, the notes on transition and interference fits, and the compile notice with
what ``needs_compile`` reads."""

from __future__ import annotations

import io
import json
import os
import re
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pandas as pd
import pytest
from rich.console import Console
from typer.testing import CliRunner

from screwerr import __version__
from screwerr.cli import render
from screwerr.cli.main import app

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()
COMMANDS = ["run", "validate", "fit", "sweep", "show", "plot", "schema"]


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args], catch_exceptions=False)


def narrow(monkeypatch, width: int) -> io.StringIO:
    """render.out as a console of ``width`` columns writing to the returned buffer."""
    buf = io.StringIO()
    monkeypatch.setattr(render, "out", Console(file=buf, width=width, highlight=False,
                                               color_system=None))
    return buf


def tokens(text: str) -> set[str]:
    """The words of a rendered table: split at white space and box-drawing characters."""
    return set(re.split(r"[\s\u2500-\u257f]+", text))


def assert_whole(text: str, values, width: int) -> None:
    """Every value printed complete (``fmt`` of it is a word of the text), nothing cut
    short, no line wider than the console."""
    assert "…" not in text
    assert max(len(line) for line in text.splitlines()) <= width
    words = tokens(text)
    missing = [render.fmt(v) for v in values if render.fmt(v) not in words]
    assert not missing, (missing, text)


# -- python -m, --version, -h ------------------------------------------------------------
def test_python_m_screwerr_and_version():
    env = dict(os.environ, COLUMNS="80")
    r = subprocess.run([sys.executable, "-m", "screwerr", "--version"], capture_output=True,
                       text=True, env=env, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == f"screwerr {__version__}"
    r = subprocess.run([sys.executable, "-m", "screwerr", "-h"], capture_output=True,
                       text=True, env=env, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "Usage" in r.stdout and "run" in r.stdout
    assert invoke("--version").output.strip() == f"screwerr {__version__}"


@pytest.mark.parametrize("flag", ["-h", "--help"])
@pytest.mark.parametrize("command", [None] + COMMANDS)
def test_help_on_the_app_and_every_command(command, flag):
    r = invoke(*([command] if command else []), flag)
    assert r.exit_code == 0, r.output
    assert "Usage" in r.output
    assert "<bool>" not in r.output                  # flags are shown as flags
    assert "-h" in r.output


@pytest.mark.parametrize("command", [None, "run", "sweep"])
def test_help_gives_exit_codes_and_examples(command):
    text = " ".join(invoke(*([command] if command else []), "--help").output.split())
    assert "Examples" in text and f"screwerr {command or 'run'} configs/" in text
    assert "Exit codes" in text
    for code in ("0 success", "1 the run finished", "2 bad input", "3 an internal error",
                 "130 interrupted"):
        assert code in text
    if command:
        assert "exact|linear|both" in text
        assert "--xlsx <" not in text and "--workers" in text


@pytest.mark.parametrize("flags", [["--model", "quadratic"], ["--seed", "-1"],
                                   ["--workers", "-1"], ["--samples", "0"]])
@pytest.mark.parametrize("command", ["run", "sweep"])
def test_bad_flag_values_are_refused_by_the_parser(tmp_path, command, flags):
    cfg = ROOT / "configs" / ("fits-sweep.yaml" if command == "sweep" else "puma560.yaml")
    out = tmp_path / "out"
    r = invoke(command, cfg, "--out", out, *flags)
    assert r.exit_code == 2, r.output
    assert flags[0] in r.output and "Traceback" not in r.output
    assert not out.exists()


def test_model_is_a_choice_that_reaches_the_run(tmp_path):
    out = tmp_path / "o"
    r = invoke("run", ROOT / "configs" / "puma560.yaml", "--out", out, "--samples", 100,
               "--model", "LINEAR")
    assert r.exit_code in (0, 1), r.output
    assert json.loads((out / "run.json").read_text())["model"] == "linear"


# -- tables at 80 and 60 columns -------------------------------------------------------------
@pytest.fixture(scope="module")
def both_run(tmp_path_factory):
    """A run with every table of the summary: both models, contributions, capability."""
    out = tmp_path_factory.mktemp("shell") / "ur5"
    r = invoke("run", ROOT / "configs" / "ur5.yaml", "--out", out, "--samples", 600)
    assert r.exit_code in (0, 1), r.output
    return out


def _summary_values(rec: dict) -> list:
    vals = []
    for col in rec["columns"]:
        s = rec["trajectory_max"][col]
        vals += [s[k]["value"] for k in ("min", "p50", "p95", "p99", "max")]
        vals += [s["max"]["pose"], s["max"]["t_s"]]
    for c in (rec.get("capability") or {}).values():
        vals += [c["limit"], c["ppm"], c["min_cpk"], c["worst_pose"], c["min_cpk_pose"]]
    return vals


@pytest.mark.parametrize("width", [80, 60])
def test_run_and_show_keep_every_number_whole(both_run, monkeypatch, width, tmp_path):
    rec = json.loads((both_run / "run.json").read_text())
    assert rec["model"] == "both" and rec.get("capability") and rec.get("contributions")
    buf = narrow(monkeypatch, width)
    r = invoke("show", both_run)
    assert r.exit_code == 0, r.output
    assert_whole(buf.getvalue(), _summary_values(rec), width)
    shares = [f"{x['share']:.1%}" for x in rec["contributions"]["dpos_mm_ms"][:5]]
    assert set(shares) <= tokens(buf.getvalue())
    # the run command's own summary, same rendering
    buf = narrow(monkeypatch, width)
    out = tmp_path / "again"
    r = invoke("run", ROOT / "configs" / "ur5.yaml", "--out", out, "--samples", 600)
    assert r.exit_code in (0, 1), r.output
    assert_whole(buf.getvalue(), _summary_values(json.loads((out / "run.json").read_text())),
                 width)


def test_a_table_goes_vertical_where_two_columns_do_not_fit(both_run, monkeypatch):
    rec = json.loads((both_run / "run.json").read_text())
    buf = narrow(monkeypatch, 24)
    render.run_summary(rec)
    text = buf.getvalue()
    assert "…" not in text
    vals = [render.fmt(rec["trajectory_max"][c]["p99"]["value"]) for c in rec["columns"]]
    words = tokens(text)
    assert all(v in words for v in vals if len(v) <= 24 - 7), text


@pytest.mark.parametrize("width", [80, 60])
def test_sweep_summary_keeps_every_number_whole(tmp_path, monkeypatch, width):
    buf = narrow(monkeypatch, width)
    out = tmp_path / "sw"
    r = invoke("sweep", ROOT / "configs" / "fits-sweep.yaml", "--out", out, "--samples",
               200)
    assert r.exit_code in (0, 1), r.output
    df = pd.read_parquet(out / "sweep.parquet")
    vals = [v for c in ("dpos_mm_p99", "dpos_mm_max", "drot_rad_p99", "drot_rad_max")
            for v in df[c]]
    assert_whole(buf.getvalue(), vals, width)
    assert {str(v).split()[-1] for v in df["tolerances.1.fit"]} <= tokens(buf.getvalue())


@pytest.mark.parametrize("width", [80, 60, 40])
def test_fit_table_keeps_every_number_whole(monkeypatch, width):
    from screwerr.maths.iso286 import parse_fit

    buf = narrow(monkeypatch, width)
    r = invoke("fit", "40 H7/g6")
    assert r.exit_code == 0, r.output
    f = parse_fit("40 H7/g6")
    words = tokens(buf.getvalue())
    assert "…" not in buf.getvalue()
    for v in (f.hole_EI_um, f.hole_ES_um, f.shaft_ei_um, f.shaft_es_um,
              f.clearance_min_um, f.clearance_max_um):
        assert f"{v:+g}" in words, buf.getvalue()


@pytest.mark.parametrize("width", [80, 60])
@pytest.mark.parametrize("config", ["puma560", "fits-study", "delta-seed003"])
def test_validate_keeps_every_number_whole(monkeypatch, width, config):
    from screwerr.config import load_config
    from screwerr.study import prepare

    buf = narrow(monkeypatch, width)
    path = ROOT / "configs" / f"{config}.yaml"
    r = invoke("validate", path)
    assert r.exit_code == 0, r.output
    plan = prepare(load_config(path, []))
    T0 = plan.propagator.nominal
    P = T0.shape[0]
    idx = range(P) if P <= 12 else [*range(5), *range(P - 5, P)]
    vals = [x for i in idx for x in (plan.trajectory.t_s[i], *T0[i, :3, 3])]
    assert_whole(buf.getvalue(), [float(v) for v in vals], width)


# -- show and plot on an old or hand-edited run.json ---------------------------------------
def _edited(src: Path, dst: Path, *path) -> Path:
    shutil.copytree(src, dst)
    rec = json.loads((dst / "run.json").read_text())
    node = rec
    for k in path[:-1]:
        node = node[k]
    del node[path[-1]]
    (dst / "run.json").write_text(json.dumps(rec))
    return dst


SHOW_NEEDS = ["name", "samples", "n_poses", "model", "seed", "columns", "trajectory_max"]
PLOT_NEEDS = ["name", "samples", "model", "columns", "trajectory_max"]


@pytest.mark.parametrize("key", SHOW_NEEDS + ["trajectory_max.dpos_mm.p99",
                                              "trajectory_max.drot_rad_lin.max",
                                              "checks.0.pose"])
def test_show_names_the_missing_key(both_run, tmp_path, key):
    d = _edited(both_run, tmp_path / "old", *[int(k) if k.isdigit() else k
                                              for k in key.split(".")])
    r = invoke("show", d)
    assert r.exit_code == 2, r.output
    msg = " ".join(r.output.split())
    assert "Traceback" not in r.output
    assert str(d) in msg and f"'{key}'" in msg and "run.json" in msg
    assert "dx [mm]" not in r.output                 # nothing printed before the error


@pytest.mark.parametrize("key", ["contributions", "capability", "checks", "quantiles",
                                 "timings", "worst_case", "model_difference",
                                 "p99_intervals", "sources", "convergence"])
def test_show_without_an_optional_section(both_run, tmp_path, key):
    d = _edited(both_run, tmp_path / "old", key) if key in json.loads(
        (both_run / "run.json").read_text()) else both_run
    r = invoke("show", d)
    assert r.exit_code == 0, r.output
    assert "|dp| [mm]" in r.output


@pytest.mark.parametrize("key", PLOT_NEEDS + ["trajectory_max.dpos_mm.p99",
                                              "contributions.dpos_mm_ms"])
def test_plot_names_the_missing_key(both_run, tmp_path, key):
    d = _edited(both_run, tmp_path / "old", *key.split("."))
    figs = tmp_path / "figs"
    r = invoke("plot", d, "--out", figs)
    assert r.exit_code == 2, r.output
    msg = " ".join(r.output.split())
    assert "Traceback" not in r.output
    assert str(d) in msg and f"'{key}'" in msg and "run.json" in msg
    assert not figs.exists() or not any(figs.iterdir())


def test_plot_without_contributions_and_with_a_missing_file(both_run, tmp_path):
    d = _edited(both_run, tmp_path / "old", "contributions")
    r = invoke("plot", d, "--out", tmp_path / "figs")
    assert r.exit_code == 0, r.output
    assert not (tmp_path / "figs" / "contributors.png").exists()
    (d / "summary.parquet").unlink()
    r = invoke("plot", d, "--out", tmp_path / "figs2")
    assert r.exit_code == 2 and "summary.parquet" in r.output, r.output


# -- fit kinds ---------------------------------------------------------------------------
def test_validate_names_transition_and_interference_fits(tmp_path, monkeypatch):
    text = (ROOT / "configs" / "fits-study.yaml").read_text()
    assert '"60 H7/g6"' in text
    cfg = tmp_path / "fits.yaml"
    cfg.write_text(text.replace('"60 H7/g6"', '"60 H7/s6"'))
    buf = narrow(monkeypatch, 100)
    r = invoke("validate", cfg)
    assert r.exit_code == 0, r.output
    out = " ".join(buf.getvalue().split())
    assert "60 H7/s6: interference" in out and "interference fit" in out
    assert "40 H7/k6: transition" in out and "transition fit" in out
    assert "60 H7/g6" not in out


def test_run_summary_notes_transition_and_interference_fits(both_run, monkeypatch):
    rec = json.loads((both_run / "run.json").read_text())
    rec["sources"] = [
        {"entry": 0, "source": "clearance", "joints": ["j2"],
         "fit": {"designation": "40 H7/k6", "kind": "transition"}},
        {"entry": 1, "source": "clearance", "joints": ["j3"],
         "fit": {"designation": "30 H7/s6", "kind": "interference"}},
        {"entry": 2, "source": "clearance", "fit": {"designation": "40 H7/g6",
                                                     "kind": "clearance"}},
        {"entry": 3, "source": "clearance", "fit": "garbage"},
        {"entry": 4, "source": "dh"}, "not even a mapping"]
    buf = narrow(monkeypatch, 200)
    render.run_summary(rec)
    notes = [line for line in buf.getvalue().splitlines() if line.startswith("note:")]
    assert len(notes) == 2, buf.getvalue()
    assert "40 H7/k6 on j2, is a transition fit" in notes[0]
    assert "30 H7/s6 on j3, is an interference fit" in notes[1]
    rec["sources"] = "nonsense"
    render.run_summary(rec)                          # read defensively


# -- the compile notice and needs_compile ---------------------------------------------------
def test_the_compile_notice_goes_to_stderr_before_the_kernels(tmp_path, monkeypatch):
    from screwerr.execution import blocks

    order = []
    real = blocks.warm_up
    monkeypatch.setattr(blocks, "needs_compile", lambda plan: True)
    monkeypatch.setattr(blocks, "warm_up", lambda plan: (order.append("warm_up"),
                                                         real(plan))[1])
    monkeypatch.setattr(render, "compiling", lambda *a, real=render.compiling:
                        (order.append("notice"), real(*a))[1])
    r = invoke("run", ROOT / "configs" / "puma560.yaml", "--out", tmp_path / "o",
               "--samples", 100)
    assert r.exit_code in (0, 1), r.output
    assert order[:2] == ["notice", "warm_up"]
    assert re.search(r"compiling kernels \(one time, about \d+ s\) \.\.\.", r.stderr)
    assert "compiling kernels" not in r.stdout
    monkeypatch.setattr(blocks, "needs_compile", lambda plan: False)
    r = invoke("run", ROOT / "configs" / "puma560.yaml", "--out", tmp_path / "p",
               "--samples", 100)
    assert "compiling kernels" not in r.output


CONFIGS = sorted((ROOT / "configs").glob("*.yaml"))


@pytest.mark.parametrize("config", CONFIGS, ids=[c.stem for c in CONFIGS])
def test_warm_up_compiles_every_kernel_needs_compile_checks(config):
    """Every kernel needs_compile checks is one the plan's warm-up calls (else a warm
    cache would still announce compiling): after warm_up, each has a compiled version in
    this process (``_hist_scan`` may be compiled into ``scan_rows`` only), and
    needs_compile says false."""
    from screwerr.config import load_config
    from screwerr.execution import blocks
    from screwerr.statistics import streaming
    from screwerr.study import prepare

    plan = prepare(load_config(config, []), samples=None)
    kernels = blocks.plan_kernels(plan)
    assert kernels and len(set(kernels)) == len(kernels)
    blocks.warm_up(plan)
    for k in kernels:
        if k is streaming._hist_scan and not k.signatures:
            assert streaming.scan_rows.signatures, config.stem
            continue
        assert k.signatures, (config.stem, k.py_func.__qualname__)
    assert not blocks.needs_compile(plan)


@pytest.mark.parametrize("config, model", [("gough-stewart", "linear"),
                                           ("rupu", "linear"), ("rupu", "both"),
                                           ("delta-seed003", "both")])
def test_warm_up_compiles_every_kernel_of_each_model(config, model):
    """As above for the other models of parallel mechanisms (their first order runs
    through the engine's fused scan too)."""
    from screwerr.config import load_config
    from screwerr.execution import blocks
    from screwerr.statistics import streaming
    from screwerr.study import prepare

    plan = prepare(load_config(ROOT / "configs" / f"{config}.yaml", [f"model={model}"]))
    kernels = blocks.plan_kernels(plan)
    assert len(set(kernels)) == len(kernels)
    blocks.warm_up(plan)
    for k in kernels:
        if k is streaming._hist_scan and not k.signatures:
            assert streaming.scan_rows.signatures
            continue
        assert k.signatures, k.py_func.__qualname__
    assert not blocks.needs_compile(plan)


def test_warm_up_compiles_one_quantile_mode_only():
    from screwerr.config import load_config
    from screwerr.execution import blocks
    from screwerr.statistics import streaming as st
    from screwerr.study import prepare

    cfg = load_config(ROOT / "configs" / "puma560.yaml", [])
    small = blocks.plan_kernels(prepare(cfg, samples=100))       # 100 x 101 poses: exact
    big = blocks.plan_kernels(prepare(cfg, samples=20000))       # histograms
    assert st._block_sums in small and st._hist_fit_count not in small
    assert st._hist_fit_count in big and st._block_sums not in big


def test_compile_estimate(monkeypatch):
    from screwerr.config import load_config
    from screwerr.execution import blocks
    from screwerr.study import prepare

    cfg = load_config(ROOT / "configs" / "puma560.yaml", [])
    small, big = prepare(cfg, samples=100), prepare(cfg, samples=20000)
    monkeypatch.setattr(blocks, "_cached", lambda k: False)      # an empty cache
    assert blocks.compile_estimate_s(big) > blocks.compile_estimate_s(small) > 0


def _python(code: str, cache: Path, cwd: Path) -> str:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), PYTHONPATH=str(cwd))
    r = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True,
                       text=True, env=env, cwd=cwd, timeout=600)
    assert r.returncode == 0, r.stderr
    return r.stdout.split()[-1]


def test_cached_reads_numba_s_cache_index(tmp_path):
    """``_cached`` on a kernel of its own: false with an empty cache directory, true
    once compiled (in the process, then from the disk cache in a new process), false
    again when its source changes."""
    mod = tmp_path / "kmod.py"
    mod.write_text("from numba import njit\n\n\n@njit(cache=True)\n"
                   "def twice(x):\n    return 2.0 * x\n")
    cache = tmp_path / "cache"
    probe = """
        import kmod
        from screwerr.execution.blocks import _cached
        print(_cached(kmod.twice))
    """
    assert _python(probe, cache, tmp_path) == "False"
    assert _python("""
        import kmod
        from screwerr.execution.blocks import _cached
        kmod.twice(1.0)
        print(_cached(kmod.twice))
    """, cache, tmp_path) == "True"
    assert list(cache.rglob("*.nbi"))
    assert _python(probe, cache, tmp_path) == "True"
    mod.write_text(mod.read_text() + "# changed\n")
    assert _python(probe, cache, tmp_path) == "False"


@pytest.mark.slow
def test_needs_compile_with_an_empty_cache(tmp_path):
    """A whole plan in a fresh cache (NUMBA_CACHE_DIR empty): needs_compile true, then
    warm_up compiles every kernel it checks, and a new process finds them all cached."""
    cache = tmp_path / "cache"
    code = f"""
        from pathlib import Path
        from screwerr.config import load_config
        from screwerr.execution import blocks
        from screwerr.study import prepare
        plan = prepare(load_config(Path({str(ROOT / 'configs' / 'puma560.yaml')!r}),
                                   ["model=linear"]), samples=100)
        before = blocks.needs_compile(plan)
        if WARM:
            blocks.warm_up(plan)
            assert all(k.signatures for k in blocks.plan_kernels(plan))
        print(before)
    """
    assert _python(code.replace("WARM", "True"), cache, ROOT) == "True"
    assert _python(code.replace("WARM", "False"), cache, ROOT) == "False"
