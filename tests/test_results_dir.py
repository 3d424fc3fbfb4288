"""The results directory as one unit (SPEC.md, "The directory is one unit"): staged and
swapped in whole, run.json as the manifest, a lock, user files never overwritten, and
every end of a run (Ctrl-C, SIGTERM, SIGKILL, disk full, a second run) leaving one run's
complete set of files."""

from __future__ import annotations

import hashlib
import json
import os
import random
import resource
import signal
import socket
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from screwerr.cli.main import app
from screwerr.results.transaction import ResultsDir

ROOT = Path(__file__).resolve().parents[1]
FITS = ROOT / "configs" / "fits-study.yaml"
SWEEP = ROOT / "configs" / "fits-sweep.yaml"
CLI = [sys.executable, "-c", "from screwerr.cli.main import main; main()"]


def invoke(*args):
    return CliRunner().invoke(app, [str(a) for a in args], catch_exceptions=False)


def cli(*args, timeout=120, **kw):
    return subprocess.run(CLI + [str(a) for a in args], capture_output=True, text=True,
                          timeout=timeout, cwd=kw.pop("cwd", ROOT), **kw)


def assert_one_complete_run(d: Path, manifest_name: str = "run.json") -> dict:
    """``d`` holds exactly the files its manifest lists, each with its size and sha256,
    and nothing else (no temp files, no files of another run)."""
    rec = json.loads((d / manifest_name).read_text())
    listed = set(rec["manifest"]) | {manifest_name}
    found = {p.relative_to(d).as_posix() for p in d.rglob("*") if p.is_file()}
    assert found == listed, (found - listed, listed - found)
    for rel, entry in rec["manifest"].items():
        data = (d / rel).read_bytes()
        assert len(data) == entry["size"] and \
            hashlib.sha256(data).hexdigest() == entry["sha256"], rel
    leftovers = [p.name for p in d.parent.iterdir()
                 if p.name.startswith(f".{d.name}.")]
    return rec | {"_leftovers": leftovers}


def test_a_run_replaces_every_file_of_the_previous_one(tmp_path):
    out = tmp_path / "o"
    r = invoke("run", FITS, "--out", out, "--xlsx",
               "--set", 'spec={dpos_mm: "25 um"}', "--set",
               "sampling.nested={units: 20, motions: 12}")
    assert r.exit_code in (0, 1), r.output
    first = assert_one_complete_run(out)
    assert {"capability.parquet", "iso9283.parquet", "summary.xlsx"} <= set(first["files"])
    r = invoke("run", FITS, "--out", out, "--samples", 200)
    assert r.exit_code in (0, 1), r.output
    rec = assert_one_complete_run(out)
    assert not {"capability.parquet", "iso9283.parquet", "summary.xlsx"} & set(rec["files"])
    assert rec["samples"] == 200 and rec["_leftovers"] == []
    assert not (out / "summary.xlsx").exists()


def test_user_files_are_never_overwritten(tmp_path):
    out = tmp_path / "o"
    assert invoke("run", FITS, "--out", out, "--samples", 100).exit_code in (0, 1)
    mine = out / "notes.txt"
    mine.write_text("my notes")
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    r = invoke("run", FITS, "--out", out, "--samples", 100)
    assert r.exit_code == 2 and "notes.txt" in r.output and "did not write" in r.output
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    # a user's own summary.csv in a directory that screwerr never wrote
    other = tmp_path / "mine"
    other.mkdir()
    (other / "summary.csv").write_text("a,b\n1,2\n")
    r = invoke("run", FITS, "--out", other, "--samples", 100)
    assert r.exit_code == 2 and "not empty" in r.output and "summary.csv" in r.output
    assert (other / "summary.csv").read_text() == "a,b\n1,2\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine", "o"]


@pytest.mark.parametrize("target", ["/", "~", "", "file"])
def test_refused_output_paths(tmp_path, monkeypatch, target):
    monkeypatch.setenv("HOME", str(tmp_path))
    (tmp_path / "cwd").mkdir()
    monkeypatch.chdir(tmp_path / "cwd")
    if target == "file":
        target = tmp_path / "a-file"
        target.write_text("x")
    r = invoke("run", FITS, "--out", target, "--samples", 50)
    assert r.exit_code == 2, r.output
    assert "Traceback" not in r.output
    if target in ("/", "~"):
        assert {"/": "root", "~": "home"}[target] + " directory" in r.output
    if target == "":
        assert "empty or blank path" in r.output
    assert sorted(p.name for p in tmp_path.iterdir()) in (["cwd"], ["a-file", "cwd"])
    assert list((tmp_path / "cwd").iterdir()) == []


def test_a_live_lock_is_reported_and_a_dead_one_is_not(tmp_path):
    out = tmp_path / "o"
    rd = ResultsDir.open(out)                       # another "run" holds the directory
    try:
        r = invoke("run", FITS, "--out", out, "--samples", 50)
        assert r.exit_code == 2
        assert f"pid {os.getpid()}" in r.output and socket.gethostname() in r.output
        assert "in use by another" in r.output
    finally:
        rd.abort()
    # a lock file left by a killed process (no flock held) does not block
    (tmp_path / ".o.lock").write_text('{"pid": 999999, "host": "gone"}')
    r = invoke("run", FITS, "--out", out, "--samples", 50)
    assert r.exit_code in (0, 1), r.output
    assert_one_complete_run(out)


def test_leftovers_of_killed_runs_are_removed_at_the_next_start(tmp_path):
    out = tmp_path / "o"
    assert invoke("run", FITS, "--out", out, "--samples", 50).exit_code in (0, 1)
    stale = tmp_path / ".o.staging-0123456789ab"
    stale.mkdir()
    (stale / "cloud.parquet").write_bytes(b"x" * 1000)
    (out / ".cloud.parquet.0123456789ab.tmp").write_bytes(b"y")   # from old versions
    r = invoke("run", FITS, "--out", out, "--samples", 60)
    assert r.exit_code in (0, 1), r.output
    rec = assert_one_complete_run(out)
    assert rec["_leftovers"] == [] and not stale.exists()


def test_a_crash_between_the_two_renames_is_recovered(tmp_path):
    """Without an atomic exchange the commit parks the old results, then renames; a crash
    between leaves only the parked copy, which the next run brings back first."""
    out = tmp_path / "o"
    assert invoke("run", FITS, "--out", out, "--samples", 50).exit_code in (0, 1)
    out.rename(tmp_path / ".o.old-0123456789ab")
    r = invoke("run", FITS, "--out", out, "--samples", 60, "--set", "checks=[]")
    assert r.exit_code == 0, r.output
    assert assert_one_complete_run(out)["_leftovers"] == []


def _previous_and_new(tmp_path):
    out = tmp_path / "o"
    assert invoke("run", FITS, "--out", out, "--samples", 100).exit_code in (0, 1)
    return out, assert_one_complete_run(out)["manifest"]


def _wait_for_the_run_to_start(d: Path, p, timeout: float = 60.0) -> None:
    """Until the run holds its directory (its lock file exists)."""
    t0 = time.monotonic()
    while not (d / ".o.lock").exists():
        assert p.poll() is None and time.monotonic() - t0 < timeout, "run did not start"
        time.sleep(0.01)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL])
def test_a_signal_at_a_random_moment_leaves_one_complete_run(tmp_path, sig):
    """A real subprocess, killed at a random moment (seeded) of a run over earlier
    results: the directory holds the old run or the new one, whole."""
    out, old = _previous_and_new(tmp_path)
    rng = random.Random(int(sig))
    outcomes = set()
    for k in range(2):
        p = subprocess.Popen(CLI + ["run", str(FITS), "--out", str(out), "--samples",
                                    "30000", "--workers", "2"], cwd=ROOT,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        _wait_for_the_run_to_start(tmp_path, p)
        time.sleep(rng.uniform(0.0, 2.0))
        p.send_signal(sig)
        _stdout, stderr = p.communicate(timeout=120)
        if p.returncode == 0 or p.returncode == 1:
            outcomes.add("finished")
        else:
            outcomes.add("killed")
            expect = {signal.SIGINT: 130, signal.SIGTERM: 143, signal.SIGKILL: -9}[sig]
            assert p.returncode == expect, stderr
            if sig != signal.SIGKILL:
                assert "interrupted" in stderr and "Traceback" not in stderr
        rec = assert_one_complete_run(out)
        if p.returncode not in (0, 1) and "results were complete" not in stderr:
            assert rec["manifest"] == old                  # the previous run, intact
        old = rec["manifest"]
    # the next run cleans whatever the killed ones left
    assert invoke("run", FITS, "--out", out, "--samples", 100).exit_code in (0, 1)
    assert assert_one_complete_run(out)["_leftovers"] == []


def test_two_runs_at_once_never_mix(tmp_path):
    out = tmp_path / "o"
    procs = [subprocess.Popen(CLI + ["run", str(FITS), "--out", str(out), "--samples",
                                     str(n), "--workers", "1"], cwd=ROOT,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for n in (20000, 20001)]
    res = [(p.wait(timeout=180), p.stderr.read()) for p in procs]
    codes = sorted(rc for rc, _ in res)
    assert all(rc in (0, 1, 2) for rc in codes) and min(codes) in (0, 1), res
    for rc, err in res:
        if rc == 2:
            assert "in use by another screwerr run" in err and "pid" in err
    rec = assert_one_complete_run(out)
    assert rec["samples"] in (20000, 20001) and rec["_leftovers"] == []


def _limited(limit_bytes):
    def pre():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))
    return pre


def test_file_size_limit_exits_2_and_keeps_the_previous_results(tmp_path):
    out, old = _previous_and_new(tmp_path)
    r = subprocess.run(CLI + ["run", str(FITS), "--out", str(out), "--samples", "5000"],
                       cwd=ROOT, capture_output=True, text=True, timeout=120,
                       preexec_fn=_limited(300_000))
    assert r.returncode == 2, r.stderr
    assert "too large" in r.stderr and "Traceback" not in r.stderr
    assert assert_one_complete_run(out)["manifest"] == old


def _tmpfs(mnt: Path, options: str):
    """Mount a real small file system at ``mnt`` (skipped where mounting is not
    allowed); yields it and unmounts."""
    mnt.mkdir()
    if os.geteuid() != 0 or subprocess.run(
            ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(mnt)],
            capture_output=True).returncode != 0:
        pytest.skip(f"cannot mount a tmpfs ({options}) here")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


@pytest.fixture
def small_fs(tmp_path):
    """A 3 MB file system."""
    yield from _tmpfs(tmp_path / "fs", "size=3m")


@pytest.fixture
def read_only_fs(tmp_path):
    yield from _tmpfs(tmp_path / "ro", "ro,size=1m")


def test_disk_full_exits_2_and_keeps_the_previous_results(small_fs):
    out = small_fs / "o"
    assert invoke("run", FITS, "--out", out, "--samples", 50,
                  "--set", "output.cloud.samples=10").exit_code in (0, 1)
    old = assert_one_complete_run(out)["manifest"]
    free = os.statvfs(small_fs).f_bavail * os.statvfs(small_fs).f_frsize
    (small_fs / "filler").write_bytes(b"\0" * max(free - 150_000, 0))
    r = cli("run", FITS, "--out", out, "--samples", 2000,
            "--set", "output.cloud.samples=5")
    assert r.returncode == 2, r.stderr
    assert "no space left" in r.stderr and "Traceback" not in r.stderr
    assert assert_one_complete_run(out)["manifest"] == old
    assert sorted(p.name for p in small_fs.iterdir()) == ["filler", "o"]


def test_a_cloud_that_cannot_fit_is_refused_before_it_starts(small_fs):
    r = cli("run", FITS, "--out", small_fs / "o", "--samples", 100000,
            "--set", "output.cloud.samples=all")
    assert r.returncode == 2, r.stderr
    assert "GiB" in r.stderr and "output.cloud.samples" in r.stderr
    assert list(small_fs.iterdir()) == []


def test_read_only_file_system_exits_2(read_only_fs):
    r = invoke("run", FITS, "--out", read_only_fs / "o", "--samples", 50)
    assert r.exit_code == 2 and "read-only" in r.output, r.output


def test_the_default_cloud_is_capped_and_all_is_on_request(tmp_path):
    out = tmp_path / "o"
    r = invoke("run", FITS, "--out", out, "--samples", 3000)
    assert r.exit_code in (0, 1), r.output
    rec = json.loads((out / "run.json").read_text())
    assert rec["cloud_samples"] == 1000
    assert pd.read_parquet(out / "samples.parquet")["sample"].max() == 999
    r = invoke("run", FITS, "--out", out, "--samples", 1500,
               "--set", "output.cloud.samples=all")
    assert json.loads((out / "run.json").read_text())["cloud_samples"] == 1500


def test_a_study_too_large_for_memory_is_refused_with_the_estimate(tmp_path):
    r = invoke("run", FITS, "--out", tmp_path / "o", "--samples", 1000,
               "--set", "trajectory.steps=100000")
    assert r.exit_code == 2, r.output
    assert "GiB of memory" in r.output and "poses" in r.output
    assert not (tmp_path / "o").exists()


def test_a_run_with_no_valid_sample_pose_fails_and_says_why(tmp_path):
    """Rods 700 mm too short: the perturbed Delta closes for no sample at any pose."""
    out = tmp_path / "o"
    r = invoke("run", ROOT / "configs" / "delta-seed003.yaml", "--out", out, "--samples",
               20, "--set", "tolerances=[{source: structural, rods: all, params: "
               "{Lb: {distribution: fixed, value: -700}}}]")
    assert r.exit_code == 2, r.output
    assert "no valid sample-pose in 20 samples x 65 poses" in r.output
    assert "converged for no sample" in r.output
    assert list(tmp_path.iterdir()) == []


def test_huge_sample_counts_do_not_build_block_lists():
    from screwerr.execution.local import block_tasks

    class P:
        samples, block_size, batch_blocks = 10**12, 1024, 4
    it = block_tasks(P())
    first = next(it)
    assert first == [(0, (0, 1024)), (1, (1024, 2048)), (2, (2048, 3072)),
                     (3, (3072, 4096))]


# -- sweeps --------------------------------------------------------------------------
def test_a_smaller_sweep_replaces_a_larger_one(tmp_path):
    out = tmp_path / "sw"
    r = invoke("sweep", SWEEP, "--out", out, "--samples", 100)
    assert r.exit_code in (0, 1), r.output
    assert len(list(out.glob("point-*"))) == 6
    assert_one_complete_run(out, "sweep.json")
    r = invoke("sweep", SWEEP, "--out", out, "--samples", 100,
               "--set", 'sweep.keys={"tolerances.1.fit": ["40 H7/k6", "40 H7/g6"]}')
    assert r.exit_code in (0, 1), r.output
    assert sorted(p.name for p in out.glob("point-*")) == ["point-000", "point-001"]
    rec = assert_one_complete_run(out, "sweep.json")
    assert rec["_leftovers"] == []
    for p in out.glob("point-*"):
        assert_one_complete_run(p)


def test_a_failing_sweep_point_is_reported_and_the_others_run(tmp_path):
    """Point 1 asks for a cloud of 1e9 samples (refused at run time: it cannot fit on
    any disk); points 0 and 2 still run, the table and the JUnit report (in a folder
    that does not exist yet) are written, and the exit code is the worst point's."""
    out, junit = tmp_path / "sw", tmp_path / "reports" / "x.xml"
    r = invoke("sweep", FITS, "--out", out, "--junit", junit, "--set",
               'sweep={mode: zip, keys: {sampling.samples: [200, 1000000000, 300], '
               'output.cloud.samples: [10, all, 10]}}')
    assert r.exit_code == 2, r.output
    assert "point 1 failed to run" in r.output
    df = pd.read_parquet(out / "sweep.parquet")
    assert list(df["status"]) == ["failed", "error", "failed"] or \
        list(df["status"])[1] == "error"
    assert df.loc[1, "exit_code"] == 2 and "GiB" in df.loc[1, "error"]
    assert df.loc[0, "exit_code"] in (0, 1) and df.loc[2, "exit_code"] in (0, 1)
    assert (out / "point-000" / "run.json").exists() and not (out / "point-001").exists()
    root = ET.parse(junit).getroot()
    suite = root.find("testsuite")
    for attr in ("tests", "failures", "errors", "skipped", "time", "timestamp"):
        assert suite.get(attr) is not None, attr
    assert int(suite.get("errors")) == 1
    errors = [c for c in suite.findall("testcase") if c.find("error") is not None]
    assert len(errors) == 1 and errors[0].get("name").startswith("point 1:")
    assert "GiB" in errors[0].find("error").get("message")
    # and as a JUnit reader sees it
    from junitparser import Error, JUnitXml

    xml = JUnitXml.fromfile(str(junit))
    cases = [c for s in xml for c in s]
    assert len(cases) == int(suite.get("tests"))
    bad = [c for c in cases if any(isinstance(r, Error) for r in c.result)]
    assert [c.name.split(":")[0] for c in bad] == ["point 1"]
    assert all(c.time is not None for c in cases)


@pytest.mark.parametrize("args, words", [
    (["--set", 'sweep.keys={"tolerances.1.fit": ["40 H7/k6"], '
      '"tolerances.01.fit": ["40 H7/g6"]}'], "name the same config key"),
    (["--samples", "100", "--set", 'sweep.keys={"sampling.samples": [100, 200]}'],
     "--samples contradicts"),
    (["--set", "tolerances.1.fit=40 H7/g6"], "contradicts the sweep"),
])
def test_contradicting_sweep_keys_are_refused(tmp_path, args, words):
    r = invoke("sweep", SWEEP, "--out", tmp_path / "sw", *args)
    assert r.exit_code == 2 and words in r.output, r.output
    assert not (tmp_path / "sw").exists()


def test_a_symlinked_output_directory_stays_a_symlink(tmp_path):
    real = tmp_path / "real"
    real.mkdir()
    (tmp_path / "link").symlink_to(real)
    for n in (50, 60):
        r = invoke("run", FITS, "--out", tmp_path / "link", "--samples", n)
        assert r.exit_code in (0, 1), r.output
    assert (tmp_path / "link").is_symlink() and (tmp_path / "link").resolve() == real
    assert assert_one_complete_run(real)["samples"] == 60
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link", "real"]


def test_the_current_directory_is_refused(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    r = invoke("run", FITS, "--out", ".", "--samples", 50)
    assert r.exit_code == 2 and "current directory" in r.output
    assert list(tmp_path.iterdir()) == []


def test_plot_figures_join_the_manifest_and_the_next_run_replaces_them(tmp_path):
    out = tmp_path / "o"
    assert invoke("run", FITS, "--out", out, "--samples", 100).exit_code in (0, 1)
    assert invoke("plot", out).exit_code == 0
    rec = assert_one_complete_run(out)
    assert {"errors.png", "contributors.png"} <= set(rec["manifest"])
    r = invoke("run", FITS, "--out", out, "--samples", 120)
    assert r.exit_code in (0, 1), r.output
    assert not (out / "errors.png").exists()
    assert_one_complete_run(out)


def test_an_output_inside_another_results_directory_is_refused(tmp_path):
    run = tmp_path / "run"
    assert invoke("run", FITS, "--out", run, "--samples", 50).exit_code in (0, 1)
    sw = tmp_path / "sw"
    assert invoke("sweep", SWEEP, "--out", sw, "--samples", 50,
                  "--set", 'sweep.keys={"tolerances.2.value": ["2 um"]}').exit_code in (0, 1)
    for inner in (run / "inner", sw / "point-000", sw / "point-000" / "x"):
        r = invoke("run", FITS, "--out", inner, "--samples", 50)
        assert r.exit_code == 2 and "lies inside the results directory" in r.output, inner
    assert_one_complete_run(run)
    assert_one_complete_run(sw, "sweep.json")


def test_a_listed_file_the_user_changed_is_not_overwritten(tmp_path):
    out = tmp_path / "o"
    assert invoke("run", FITS, "--out", out, "--samples", 50).exit_code in (0, 1)
    (out / "summary.csv").write_text("mine\n")
    r = invoke("run", FITS, "--out", out, "--samples", 60)
    assert r.exit_code == 2 and "changed since screwerr wrote them: summary.csv" in r.output
    assert (out / "summary.csv").read_text() == "mine\n"


@pytest.mark.parametrize("name", ["n" * 300, "a\x1b[31mred", "evil\u202etxt.csv",
                                  "zero\u200bwidth"])
def test_unusable_or_misleading_output_names_are_refused(tmp_path, name):
    r = invoke("run", FITS, "--out", tmp_path / "sub" / name, "--samples", 50)
    assert r.exit_code == 2, r.output
    assert "bytes long" in r.output or "control or invisible" in r.output
    assert list(tmp_path.iterdir()) == []


def test_show_says_when_a_directory_is_incomplete_or_a_sweep(tmp_path):
    out = tmp_path / "o"
    assert invoke("run", FITS, "--out", out, "--samples", 50).exit_code in (0, 1)
    (out / "summary.parquet").unlink()
    r = invoke("show", out)
    assert r.exit_code == 2 and "incomplete: summary.parquet" in r.output
    sw = tmp_path / "sw"
    assert invoke("sweep", SWEEP, "--out", sw, "--samples", 50,
                  "--set", 'sweep.keys={"tolerances.2.value": ["2 um"]}').exit_code in (0, 1)
    r = invoke("show", sw)
    assert r.exit_code == 2 and "sweep directory" in r.output and "point-000" in r.output


def test_a_sweep_refused_before_it_runs_still_writes_its_junit_report(tmp_path):
    from junitparser import Error, JUnitXml

    junit = tmp_path / "reports" / "j.xml"
    r = invoke("sweep", SWEEP, "--out", tmp_path / "sw", "--junit", junit, "--set",
               'sweep.keys={"tolerances.1.fit": ["40 H7/k6", "40 H7/zz9"]}')
    assert r.exit_code == 2 and "sweep point 1" in r.output
    assert not (tmp_path / "sw").exists()
    cases = [c for s in JUnitXml.fromfile(str(junit)) for c in s]
    assert len(cases) == 1 and isinstance(cases[0].result[0], Error)
    assert "unknown shaft letter" in cases[0].result[0].message
