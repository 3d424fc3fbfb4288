"""``screwerr`` commands: parse, call one library function, render.

Exit codes: 0 success; 1 a ``checks:`` entry failed; 2 bad input (message, no
traceback, nothing written); 3 an internal error (a bug: please report it).
"""

from __future__ import annotations

import json
import os
import sys
import traceback
from pathlib import Path
from typing import List, Optional

import typer

from screwerr.cli import render

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="Monte Carlo tolerance analysis of robot mechanisms "
                       "(virtual-screw error model).")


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
        except KeyboardInterrupt:
            render.error("interrupted; no partial result files were left")
            raise typer.Exit(130)
        except Exception:  # a bug, not bad input
            render.err.print(traceback.format_exc())
            render.error("internal error (a bug in screwerr); please report it with "
                         "the config")
            raise typer.Exit(3)
    return wrapper


@app.command()
@_guard
def run(config: Path = typer.Argument(..., help="config YAML file"),
        out: Optional[Path] = typer.Option(None, "--out", help="results directory"),
        samples: Optional[int] = typer.Option(None, "--samples", help="number of samples"),
        seed: Optional[int] = typer.Option(None, "--seed", help="random seed"),
        model: Optional[str] = typer.Option(None, "--model", help="exact | linear | both"),
        set_: List[str] = typer.Option([], "--set", help="override KEY=VALUE (YAML value)"),
        workers: int = typer.Option(0, "--workers", help="threads (0: one per CPU)"),
        xlsx: bool = typer.Option(False, "--xlsx", help="also write summary.xlsx"),
        ) -> None:
    """Sample, propagate, write results, print a summary, evaluate checks."""
    from screwerr.config import load_config
    from screwerr.errors import InputError
    from screwerr.study import prepare, run as run_study

    if workers < 0:
        raise InputError(f"--workers must be 0 (one per CPU) or more, got {workers}")
    cfg = load_config(config, set_)
    plan = prepare(cfg, samples=samples, seed=seed, model=model, out=out, overrides=set_,
                   xlsx=True if xlsx else None)
    n_workers = workers or (os.cpu_count() or 1)
    if sys.stdout.isatty() and not os.environ.get("CI"):
        from rich.progress import BarColumn, Progress, TimeRemainingColumn

        with Progress("[progress.description]{task.description}", BarColumn(),
                      "{task.completed}/{task.total} samples", TimeRemainingColumn(),
                      console=render.out._console(), transient=True) as bar:
            task = bar.add_task(cfg.name, total=plan.samples)
            rec = run_study(plan, workers=n_workers,
                            progress=lambda d, t: bar.update(task, completed=d))
    else:
        rec = run_study(plan, workers=n_workers)
    render.run_summary(rec, str(plan.out_dir))
    if not rec["checks_passed"]:
        raise typer.Exit(1)


@app.command()
@_guard
def validate(config: Path = typer.Argument(..., help="config YAML file"),
             set_: List[str] = typer.Option([], "--set", help="override KEY=VALUE")) -> None:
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


@app.command()
@_guard
def fit(designation: List[str] = typer.Argument(..., help='"40 H7/g6" or 40 H7 g6'),
        json_: bool = typer.Option(False, "--json", help="print JSON")) -> None:
    """ISO 286 limit deviations (um) of a hole/shaft fit and its clearance range."""
    from screwerr.maths.iso286 import parse_fit

    f = parse_fit(" ".join(designation))
    if json_:
        d = f.to_json_dict()
        typer.echo(json.dumps(d, indent=2))
    else:
        render.fit(f)


@app.command()
@_guard
def sweep(config: Path = typer.Argument(..., help="config YAML file with a sweep: grid"),
          out: Optional[Path] = typer.Option(None, "--out", help="sweep results directory"),
          samples: Optional[int] = typer.Option(None, "--samples", help="samples per point"),
          seed: Optional[int] = typer.Option(None, "--seed", help="random seed"),
          model: Optional[str] = typer.Option(None, "--model", help="exact | linear | both"),
          set_: List[str] = typer.Option([], "--set", help="override KEY=VALUE (all points)"),
          workers: int = typer.Option(0, "--workers", help="threads (0: one per CPU)"),
          junit: Optional[Path] = typer.Option(None, "--junit", help="write JUnit XML here"),
          ) -> None:
    """Run every point of the config's sweep: grid; one summary row per point."""
    from screwerr.errors import InputError
    from screwerr.results.writers import write_text
    from screwerr.sweep import junit_xml, plan_sweep, run_sweep

    if workers < 0:
        raise InputError(f"--workers must be 0 (one per CPU) or more, got {workers}")
    base, points, out_root = plan_sweep(config, set_, samples=samples, seed=seed,
                                        model=model, out=out)
    summary = run_sweep(base, points, out_root, workers=workers or (os.cpu_count() or 1))
    render.sweep_summary(summary, str(out_root))
    if junit is not None:
        write_text(junit, junit_xml(summary))
    if not summary["passed"]:
        raise typer.Exit(1)


@app.command()
@_guard
def show(results_dir: Path = typer.Argument(..., help="a results directory")) -> None:
    """Print a finished run's summary again."""
    from screwerr.results.writers import read_run

    rec = read_run(results_dir)
    render.run_summary(rec, str(results_dir))


@app.command()
@_guard
def plot(results_dir: Path = typer.Argument(..., help="a run or sweep results directory"),
         out: Optional[Path] = typer.Option(None, "--out", help="where the PNGs go "
                                            "(default: the results directory)")) -> None:
    """PNG figures: errors along the trajectory, the cloud at the worst pose, the
    contributor Pareto chart; for a sweep, statistics against the swept values."""
    from screwerr.products.plots import plot_results

    for p in plot_results(results_dir, out):
        render.out.print(f"wrote {p}")


@app.command()
@_guard
def schema() -> None:
    """JSON Schema of the config file (for editors and CI linting)."""
    from screwerr.config import config_json_schema

    typer.echo(json.dumps(config_json_schema(), indent=2))


def main() -> None:
    app()


if __name__ == "__main__":
    main()
