"""screwerr plot: the PNGs of a run and of a sweep."""

from __future__ import annotations

from pathlib import Path

from typer.testing import CliRunner

from screwerr.cli.main import app

ROOT = Path(__file__).resolve().parents[1]
PNG = b"\x89PNG\r\n\x1a\n"


def invoke(*args):
    return CliRunner().invoke(app, [str(a) for a in args], catch_exceptions=False)


def test_plots_of_a_run_and_a_sweep(tmp_path):
    run = tmp_path / "run"
    assert invoke("run", ROOT / "configs" / "puma560.yaml", "--out", run, "--samples",
                  300).exit_code in (0, 1)
    r = invoke("plot", run, "--out", tmp_path / "png")
    assert r.exit_code == 0, r.output
    for name in ("errors.png", "cloud_worst_pose.png", "contributors.png"):
        data = (tmp_path / "png" / name).read_bytes()
        assert data[:8] == PNG and len(data) > 10_000, name
    sw = tmp_path / "sw"
    invoke("sweep", ROOT / "configs" / "fits-sweep.yaml", "--out", sw, "--samples", 200)
    r = invoke("plot", sw)
    assert r.exit_code == 0, r.output
    assert (sw / "sweep.png").read_bytes()[:8] == PNG


def test_plot_of_a_missing_directory_is_bad_input(tmp_path):
    r = invoke("plot", tmp_path / "nothing")
    assert r.exit_code == 2 and "run.json" in r.output


def test_plots_of_loads_and_compliance(tmp_path):
    """A run under load: the elastic and total bands, the actuator efforts, the
    stiffness along the trajectory; a grid at one height: the stiffness map."""
    run = tmp_path / "arm"
    r = invoke("run", ROOT / "configs" / "puma560-payload.yaml", "--out", run,
               "--samples", 300)
    assert r.exit_code in (0, 1), r.output
    r = invoke("plot", run)
    assert r.exit_code == 0, r.output
    for name in ("errors.png", "efforts.png", "stiffness.png"):
        data = (run / name).read_bytes()
        assert data[:8] == PNG and len(data) > 10_000, name
    assert not (run / "stiffness_map.png").exists()        # not a grid
    grid = tmp_path / "grid"
    r = invoke("run", ROOT / "configs" / "rupu-seed002.yaml", "--out", grid, "--samples",
               50)
    assert r.exit_code in (0, 1), r.output
    assert invoke("plot", grid).exit_code == 0
    assert (grid / "stiffness_map.png").read_bytes()[:8] == PNG
    assert not (grid / "efforts.png").exists()             # compliance without loads
