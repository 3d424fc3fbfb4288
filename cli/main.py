"""``screwerr`` commands: parse, call one library function, render.

Exit codes: 0 success; 1 a ``checks:`` entry failed; 2 bad input (message, no
traceback, nothing written); 3 an internal error (a bug: please report it); 130
interrupted (Ctrl-C; 128 + the signal number for SIGTERM/SIGHUP).
"""

from __future__ import annotations

import json
import os
import signal
import sys
import traceback
from enum import Enum
from pathlib import Path
from typing import List, Optional

import typer
from typer.core import TyperCommand, TyperGroup, TyperOption

from screwerr.cli import render

EXIT_CODES = """Exit codes:
  0    success
  1    the run finished, but a checks: entry failed
  2    bad input (the config, a flag, a fit, an unreachable pose) or a problem
       of the environment (disk full, read-only or locked output): a message
       naming the file, key or path; nothing written
  3    an internal error (a bug in screwerr: please report it)
  130  interrupted (Ctrl-C); 143 terminated (SIGTERM), 129 hung up (SIGHUP)"""


def _epilog(*examples: str) -> str:
    return "Examples:\n" + "\n".join(f"  {e}" for e in examples) + "\n\n" + EXIT_CODES


def _flags_as_flags(params: list) -> list:
    """typer's rich help shows a value type for boolean flags too (``--xlsx <bool>``,
    ``--help <bool>``), as if they took a value: show none."""
    for p in params:
        if isinstance(p, TyperOption) and p.is_flag and p.metavar is None:
            p.metavar = ""
    return params


class _Command(TyperCommand):
    def get_params(self, ctx):
        return _flags_as_flags(super().get_params(ctx))


class _Group(TyperGroup):
    def get_params(self, ctx):
        return _flags_as_flags(super().get_params(ctx))


class Model(str, Enum):
    """The error model (``--model``)."""

    exact = "exact"
    linear = "linear"
    both = "both"


app = typer.Typer(add_completion=False, no_args_is_help=True, cls=_Group,
                  context_settings={"help_option_names": ["-h", "--help"]},
                  help="Monte Carlo tolerance analysis of robot mechanisms "
                       "(virtual-screw error model).",
                  epilog=_epilog("screwerr validate configs/puma560.yaml",
                                 "screwerr run configs/puma560.yaml --out results/puma",
                                 "screwerr show results/puma",
                                 'screwerr fit "40 H7/g6"'))


def _version(value: bool) -> None:
    if value:
        from screwerr import __version__

        typer.echo(f"screwerr {__version__}")
        raise typer.Exit(0)


@app.callback()
def _app(version: bool = typer.Option(False, "--version", callback=_version,
                                      is_eager=True, help="print the version and exit"),
         ) -> None:
    """Monte Carlo tolerance analysis of robot mechanisms (virtual-screw error model)."""


def _model(model: Optional[Model]) -> Optional[str]:
    return None if model is None else model.value


def _notifier(plan, bar=None):
    """What the library announces during a run of ``plan`` (on stderr, terminal or
    not): ``compiling``, before the kernels compile (first run after installing). A
    progress ``bar`` stands aside meanwhile (a line written under it would be torn)."""
    def notify(what: str) -> None:
        if what == "compiling":
            from screwerr.execution.blocks import compile_estimate_s

            if bar is not None:
                bar.stop()
            render.compiling(compile_estimate_s(plan))
            if bar is not None:
                bar.start()
    return notify


def _guard(fn):
    """Map library errors to exit code 2 and a one-paragraph message."""
    from functools import wraps

    @wraps(fn)
    def wrapper(*args, **kwargs):
        from screwerr.errors import ScrewerrError

        try:
            return fn(*args, **kwargs)
        except ScrewerrError as exc:
            render.error(str(exc))
            raise typer.Exit(2)
        except typer.Exit:
            raise
        except KeyboardInterrupt as exc:
            signum = getattr(exc, "signum", signal.SIGINT)
            from screwerr.results.transaction import COMMITTED

            name = signal.Signals(signum).name
            render.error(f"interrupted ({name}) after the results were complete in "
                         f"{COMMITTED[-1]}" if COMMITTED else
                         f"interrupted ({name}); the results directory was left as it "
                         "was before this run (staged files removed)")
            raise typer.Exit(128 + signum)
        except OSError as exc:
            from screwerr.results.transaction import environment_error, \
                is_environment_error

            if not is_environment_error(exc):
                render.err.print(traceback.format_exc())
                render.error("internal error (a bug in screwerr); please report it "
                             "with the config")
                raise typer.Exit(3)
            render.error(str(environment_error(exc, exc.filename or ".")))
            raise typer.Exit(2)
        except Exception:  # a bug, not bad input
            render.err.print(traceback.format_exc())
            render.error("internal error (a bug in screwerr); please report it with "
                         "the config")
            raise typer.Exit(3)
    return wrapper


@app.command(cls=_Command, epilog=_epilog(
    "screwerr run configs/puma560.yaml --out results/puma",
    "screwerr run configs/puma560.yaml --samples 2000 --seed 1 --model both",
    "screwerr run configs/puma560.yaml --set sampling.samples=5000",
    "screwerr run configs/puma560.yaml --set 'checks=[\"dpos_mm.p99 < 0.5\"]'"))
@_guard
def run(config: Path = typer.Argument(..., metavar="CONFIG", help="config YAML file"),
        out: Optional[str] = typer.Option(None, "--out", metavar="DIR",
                                          help="results directory "
                                           "(default: output.dir, or results/<name>)"),
        samples: Optional[int] = typer.Option(None, "--samples", min=1,
                                              help="number of samples"),
        seed: Optional[int] = typer.Option(None, "--seed", min=0, help="random seed"),
        model: Optional[Model] = typer.Option(None, "--model", case_sensitive=False,
                                              help="error model (default: the config's)"),
        set_: List[str] = typer.Option([], "--set", metavar="KEY=VALUE",
                                       help="override a config key by dotted path "
                                            "(YAML value); repeatable"),
        workers: int = typer.Option(0, "--workers", min=0,
                                    help="threads (0: one per CPU); with --scheduler "
                                         "local, worker processes"),
        scheduler: Optional[str] = typer.Option(
            None, "--scheduler", metavar="ADDRESS",
            help="run the blocks on a Dask cluster: tcp://host:8786, or local (a "
                 "LocalCluster of --workers processes); default: execution.scheduler, "
                 "else $DASK_SCHEDULER_ADDRESS, else in-process"),
        xlsx: bool = typer.Option(False, "--xlsx", help="also write summary.xlsx"),
        ) -> None:
    """Sample, propagate, write results, print a summary, evaluate checks."""
    from screwerr.config import load_config
    from screwerr.study import prepare, run as run_study

    cfg = load_config(config, set_)
    plan = prepare(cfg, samples=samples, seed=seed, model=_model(model), out=out,
                   overrides=set_, xlsx=True if xlsx else None, scheduler=scheduler)
    n_workers = workers or (os.cpu_count() or 1)
    if sys.stdout.isatty() and not os.environ.get("CI"):
        from rich.progress import BarColumn, Progress, TimeRemainingColumn

        with Progress("[progress.description]{task.description}", BarColumn(),
                      "{task.completed}/{task.total} samples", TimeRemainingColumn(),
                      console=render.out._console(), transient=True) as bar:
            task = bar.add_task(cfg.name, total=plan.samples)
            rec = run_study(plan, workers=n_workers,
                            progress=lambda d, t: bar.update(task, completed=d),
                            notify=_notifier(plan, bar))
    else:
        rec = run_study(plan, workers=n_workers, notify=_notifier(plan))
    render.run_summary(rec, str(plan.out_dir))
    if not rec["checks_passed"]:
        raise typer.Exit(1)


@app.command(cls=_Command)
@_guard
def validate(config: Path = typer.Argument(..., metavar="CONFIG", help="config YAML file"),
             set_: List[str] = typer.Option([], "--set", metavar="KEY=VALUE",
                                            help="override a config key (YAML value); "
                                                 "repeatable")) -> None:
    """Parse and check a config; print mechanism, nominal poses and error sources."""
    from screwerr.config import load_config
    from screwerr.study import describe_sources, prepare

    cfg = load_config(config, set_)
    plan = prepare(cfg, overrides=set_)
    T0 = plan.propagator.nominal
    P = T0.shape[0]
    idx = list(range(P)) if P <= 12 else list(range(5)) + [-1] + list(range(P - 5, P))
    poses = []
    for i in idx:
        if i < 0:
            poses.append(["...", "", "", "", ""])
        else:
            poses.append([str(i), float(plan.trajectory.t_s[i]), *map(float, T0[i, :3, 3])])
    info = {"poses": poses, "sources": describe_sources(plan),
            "n_params": len(plan.params)}
    render.validation(plan, info)
    if cfg.sweep is not None:
        from screwerr.sweep import plan_sweep

        _base, points, _out = plan_sweep(config, set_)
        render.out.print(f"sweep: {len(points)} points ({cfg.sweep.mode} of "
                         f"{', '.join(cfg.sweep.keys)}), every point valid")


@app.command(cls=_Command, epilog=_epilog('screwerr fit "40 H7/g6"',
                                          "screwerr fit 40 H7 g6 --json"))
@_guard
def fit(designation: List[str] = typer.Argument(..., metavar="DESIGNATION",
                                                help='"40 H7/g6" or 40 H7 g6'),
        json_: bool = typer.Option(False, "--json", help="print JSON")) -> None:
    """ISO 286 limit deviations (um) of a hole/shaft fit and its clearance range."""
    from screwerr.maths.iso286 import parse_fit

    f = parse_fit(" ".join(designation))
    if json_:
        d = f.to_json_dict()
        typer.echo(json.dumps(d, indent=2))
    else:
        render.fit(f)


@app.command(cls=_Command, epilog=_epilog(
    "screwerr sweep configs/fits-sweep.yaml --out results/sweep",
    "screwerr sweep configs/fits-sweep.yaml --samples 2000 --junit reports/sweep.xml"))
@_guard
def sweep(config: Path = typer.Argument(..., metavar="CONFIG",
                                      help="config YAML file with a sweep: grid"),
          out: Optional[str] = typer.Option(None, "--out", metavar="DIR",
                                            help="sweep results directory"),
          samples: Optional[int] = typer.Option(None, "--samples", min=1,
                                                help="samples per point"),
          seed: Optional[int] = typer.Option(None, "--seed", min=0, help="random seed"),
          model: Optional[Model] = typer.Option(None, "--model", case_sensitive=False,
                                                help="error model (default: the config's)"),
          set_: List[str] = typer.Option([], "--set", metavar="KEY=VALUE",
                                         help="override a config key (YAML value), all "
                                              "points; repeatable"),
          workers: int = typer.Option(0, "--workers", min=0,
                                      help="threads (0: one per CPU); with --scheduler "
                                           "local, worker processes"),
          scheduler: Optional[str] = typer.Option(
              None, "--scheduler", metavar="ADDRESS",
              help="run every point's blocks on a Dask cluster, in one stream of tasks: "
                   "tcp://host:8786, or local; default: execution.scheduler, else "
                   "$DASK_SCHEDULER_ADDRESS, else in-process"),
          junit: Optional[Path] = typer.Option(None, "--junit", help="write JUnit XML here"),
          ) -> None:
    """Run every point of the config's sweep: grid; one summary row per point."""
    from screwerr.sweep import plan_sweep, run_sweep, write_junit

    from screwerr.errors import ScrewerrError
    from screwerr.sweep import write_invalid_junit

    try:
        base, points, out_root = plan_sweep(config, set_, samples=samples, seed=seed,
                                            model=_model(model), out=out,
                                            scheduler=scheduler)
    except ScrewerrError as exc:         # nothing runs; the CI report still says why
        if junit is not None:
            write_invalid_junit(junit, config, str(exc))
        raise
    summary = run_sweep(base, points, out_root, workers=workers or (os.cpu_count() or 1),
                        notify=_notifier(points[0][2]) if points else None)
    render.sweep_summary(summary, str(out_root))
    if junit is not None:
        write_junit(junit, summary)
    if summary["exit_code"]:
        raise typer.Exit(summary["exit_code"])


@app.command(cls=_Command)
@_guard
def show(results_dir: Path = typer.Argument(..., metavar="RESULTS_DIR",
                                                 help="a results directory")) -> None:
    """Print a finished run's summary again."""
    from screwerr.errors import InputError
    from screwerr.results.writers import read_run

    from screwerr.results.transaction import missing_files

    if (results_dir / "sweep.json").is_file() and not (results_dir / "run.json").exists():
        raise InputError(f"'{results_dir}' is a sweep directory: its table is "
                         f"{results_dir / 'sweep.csv'}; show one of its points with "
                         f"'screwerr show {results_dir / 'point-000'}'")
    rec = read_run(results_dir)
    missing = missing_files(results_dir)
    if missing:
        raise InputError(f"results directory '{results_dir}' is incomplete: "
                         f"{', '.join(missing[:3])}{' and more' if len(missing) > 3 else ''}"
                         f" listed in its run.json manifest "
                         f"{'is' if len(missing) == 1 else 'are'} missing or changed in "
                         f"size; run the study again")
    try:
        render.run_summary(rec, str(results_dir))
    except render.RecordError as exc:   # an old or hand-edited run.json
        raise InputError(exc.message(results_dir)) from None


@app.command(cls=_Command, help=(
    "PNG figures of a run or a sweep.\n\nA run: errors along the trajectory, the cloud "
    "at the worst pose, the contributor Pareto chart; a sweep: statistics against the "
    "swept values."))
@_guard
def plot(results_dir: Path = typer.Argument(..., metavar="RESULTS_DIR",
                                              help="a run or sweep results directory"),
         out: Optional[Path] = typer.Option(None, "--out", help="where the PNGs go "
                                            "(default: the results directory)")) -> None:
    """PNG figures of a run or a sweep (the help text is the command's)."""
    from screwerr.products.plots import plot_results

    for p in plot_results(results_dir, out):
        render.out.print(f"wrote {p}")


@app.command(cls=_Command)
@_guard
def schema() -> None:
    """JSON Schema of the config file (for editors and CI linting)."""
    from screwerr.config import config_json_schema

    typer.echo(json.dumps(config_json_schema(), indent=2))


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP, handled like Ctrl-C: the run aborts cleanly."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _terminate(signum, _frame):
    raise Terminated(signum)


def main() -> None:
    import gc

    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _terminate)
    # imports (numba, numpy, pydantic, typer) make ~140 000 long-lived objects: at the
    # default threshold (700) the collector searches them ~330 times a run (0.1-0.15 s);
    # every 50 000 allocations it still collects, 4 times a run (0.05 s)
    gc.set_threshold(50_000, 20, 10)
    try:
        app()
    finally:                  # the work is done: a late signal must not change the exit
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            signal.signal(sig, signal.SIG_IGN)
        # the interpreter's teardown would search the ~140 000 objects of numba, numpy,
        # pydantic ... for cycles again and again (~0.2 s of a run's wall time); frozen,
        # they are left to the end of the process (refcounted objects are still freed)
        gc.freeze()


if __name__ == "__main__":
    main()
