"""Runs and sweeps on a Dask distributed cluster (issue 12), on real clusters: a
``distributed.LocalCluster`` of worker processes, the CLI's own ``--scheduler local``, and
``dask scheduler`` + ``dask worker`` processes that the tests start, kill and interrupt.

The results of a cluster run are compared with the in-process run of the same seed file
by file (sha256 of every file but run.json, whose timings differ)."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

distributed = pytest.importorskip("distributed")

from screwerr.cli.main import app  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PUMA = ROOT / "configs" / "puma560.yaml"
BIN = Path(sys.executable).parent


def invoke(*args):
    return CliRunner().invoke(app, [str(a) for a in args], catch_exceptions=False)


def manifest(d: Path) -> dict:
    return json.loads((d / "run.json").read_text())["manifest"]


def same_results(a: Path, b: Path) -> None:
    ma, mb = manifest(a), manifest(b)
    assert ma == mb                       # every file, bit for bit (size and sha256)
    ra, rb = (json.loads((d / "run.json").read_text()) for d in (a, b))
    for k in ("trajectory_max", "checks", "samples", "invalid_sample_poses", "worst_case",
              "capability", "iso9283", "model_difference", "convergence"):
        assert ra.get(k) == rb.get(k), k


@pytest.fixture(scope="module")
def cluster():
    """A LocalCluster of two worker processes of one thread each."""
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as lc:
        yield lc.scheduler_address


# -- bit for bit ----------------------------------------------------------------------
@pytest.mark.parametrize("config, args", [
    (PUMA, ["--samples", 12000, "--model", "both"]),
    (ROOT / "configs" / "gearshift.yaml", ["--samples", 3000]),
    (ROOT / "configs" / "delta-seed003.yaml", ["--samples", 3000]),
    (ROOT / "configs" / "ur5-repeatability.yaml", []),                 # nested: ISO 9283
    (PUMA, ["--samples", 300, "--seed", 5]),                           # exact quantiles
    (PUMA, ["--set", "sampling.samples=auto", "--set", "sampling.max_samples=60000",
            "--set", "sampling.precision={dpos_mm: 0.004}"]),
    (ROOT / "configs" / "fits-study.yaml", ["--samples", 5000]),        # spec: capability
    (ROOT / "configs" / "puma560-payload.yaml", ["--samples", 3000]),   # under load
    (ROOT / "configs" / "puma560-payload.yaml",                         # random payload
     ["--samples", 6000, "--set", "loads.payload.mass=5 ± 0.5 kg"]),
])
def test_cluster_run_is_bitwise_the_in_process_run(tmp_path, cluster, config, args):
    local = invoke("run", config, "--out", tmp_path / "local", *args)
    assert local.exit_code in (0, 1), local.output
    remote = invoke("run", config, "--out", tmp_path / "remote", "--scheduler", cluster,
                    *args)
    assert remote.exit_code == local.exit_code, remote.output
    same_results(tmp_path / "local", tmp_path / "remote")
    rec = json.loads((tmp_path / "remote" / "run.json").read_text())
    ex = rec["execution"]
    assert ex["scheduler"] == cluster and ex["cluster_workers"] == 2
    assert ex["tasks"] >= 1 and ex["bytes_per_task"] > 0
    assert "execution" not in json.loads((tmp_path / "local" / "run.json").read_text())


def test_progress_comes_from_the_futures(tmp_path, cluster):
    """progress(done, total) as each task finishes: increasing, to the sample count;
    the executor's record counts the tasks and their bytes."""
    from screwerr.config import load_config
    from screwerr.execution.distributed import DaskExecutor
    from screwerr.study import prepare, run

    plan = prepare(load_config(PUMA), samples=20000, out=tmp_path / "o",
                   scheduler=cluster)
    seen = []
    with DaskExecutor(cluster, source="test") as ex:
        rec = run(plan, executor=ex, progress=lambda d, t: seen.append((d, t)))
        assert ex.client.status == "running"
    ex_rec = rec["execution"]
    assert len(seen) == ex_rec["tasks"] > 1
    assert [d for d, _ in seen] == sorted({d for d, _ in seen})
    assert seen[-1] == (20000, 20000) and all(t == 20000 for _, t in seen)
    assert ex_rec["bytes_per_task"] > 1000 and ex_rec["workers_used"] == 2


def test_client_memory_does_not_grow_with_samples(tmp_path, cluster):
    """The client holds one merged histogram set and a window of task results: its
    peak (traced) memory is the same for 8x the samples."""
    import tracemalloc

    from screwerr.config import load_config
    from screwerr.execution.distributed import DaskExecutor
    from screwerr.study import prepare, run

    peaks = []
    with DaskExecutor(cluster, source="test") as ex:
        for n in (40_000, 320_000):
            plan = prepare(load_config(PUMA), samples=n, out=tmp_path / f"o{n}",
                           scheduler=cluster)
            tracemalloc.start()
            run(plan, executor=ex)
            peaks.append(tracemalloc.get_traced_memory()[1])
            tracemalloc.stop()
    assert peaks[1] < 1.3 * peaks[0], peaks


def test_scheduler_local_and_the_config_key(tmp_path):
    """--scheduler local starts (and closes) a LocalCluster of --workers processes; the
    config key and the environment variable say the same, the flag first."""
    a = invoke("run", PUMA, "--out", tmp_path / "a", "--samples", 4000)
    b = invoke("run", PUMA, "--out", tmp_path / "b", "--samples", 4000, "--scheduler",
               "local", "--workers", 2)
    assert a.exit_code == b.exit_code == 0, b.output
    same_results(tmp_path / "a", tmp_path / "b")
    ex = json.loads((tmp_path / "b" / "run.json").read_text())["execution"]
    assert ex["scheduler"] == "local" and ex["cluster_workers"] == 2
    # the config key, the flag overriding a bad environment variable
    env = dict(os.environ, DASK_SCHEDULER_ADDRESS="not an address")
    r = subprocess.run([str(BIN / "screwerr"), "run", str(PUMA), "--out",
                        str(tmp_path / "c"), "--samples", "4000", "--set",
                        "execution.scheduler=local", "--workers", "1"],
                       capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    same_results(tmp_path / "a", tmp_path / "c")
    r = subprocess.run([str(BIN / "screwerr"), "run", str(PUMA), "--out",
                        str(tmp_path / "d"), "--samples", "4000"],
                       capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 2
    assert "DASK_SCHEDULER_ADDRESS" in r.stderr and "not an address" in r.stderr
    assert not (tmp_path / "d").exists()


def test_sweep_on_a_cluster_is_bitwise_the_in_process_sweep(tmp_path, cluster):
    cfg = ROOT / "configs" / "fits-sweep.yaml"
    a = invoke("sweep", cfg, "--out", tmp_path / "a", "--samples", 3000)
    b = invoke("sweep", cfg, "--out", tmp_path / "b", "--samples", 3000, "--scheduler",
               cluster)
    assert a.exit_code == b.exit_code == 1, b.output       # two fits miss the check
    ta, tb = (pd.read_parquet(tmp_path / d / "sweep.parquet") for d in "ab")
    cols = [c for c in ta.columns if c not in ("time_s", "dir")]
    pd.testing.assert_frame_equal(ta[cols], tb[cols])
    for i in range(len(ta)):
        same_results(tmp_path / "a" / f"point-{i:03d}", tmp_path / "b" / f"point-{i:03d}")


def test_full_cloud_is_a_partitioned_dataset(tmp_path, cluster):
    """cloud.samples: all on a cluster: the workers write cloud.parquet/ and
    samples.parquet/ as datasets; pandas, pyarrow, DuckDB and Polars read each as one
    table with the call that reads the in-process run's single file."""
    import pyarrow.parquet as pq

    args = ["--samples", 6000, "--set", "output.cloud.samples=all"]
    a = invoke("run", PUMA, "--out", tmp_path / "a", *args)
    b = invoke("run", PUMA, "--out", tmp_path / "b", "--scheduler", cluster, *args)
    assert a.exit_code == b.exit_code == 0, b.output
    for name in ("cloud.parquet", "samples.parquet"):
        one, parts = tmp_path / "a" / name, tmp_path / "b" / name
        assert one.is_file() and parts.is_dir()
        files = sorted(parts.iterdir())
        assert len(files) > 1 and all(f.name.startswith("part-") for f in files)
        ref = pd.read_parquet(one)
        pd.testing.assert_frame_equal(pd.read_parquet(parts), ref)
        assert pq.read_table(parts).equals(pq.read_table(one))
        duckdb = pytest.importorskip("duckdb")
        polars = pytest.importorskip("polars")
        q = "SELECT * FROM read_parquet('{}') ORDER BY sample" + (
            ", pose" if name == "cloud.parquet" else "")
        pd.testing.assert_frame_equal(duckdb.sql(q.format(parts)).df(),
                                      duckdb.sql(q.format(one)).df())
        assert polars.read_parquet(parts).equals(polars.read_parquet(one))
        # each part carries the units and the config hash, as the single file does
        meta = pq.read_schema(files[0]).metadata
        assert meta == pq.read_schema(one).metadata
    rec = json.loads((tmp_path / "b" / "run.json").read_text())
    assert "cloud.parquet" in rec["files"] and "samples.parquet" in rec["files"]
    assert rec["cloud_partitions"] == len(list((tmp_path / "b" / "cloud.parquet").iterdir()))
    assert all(k.startswith(("cloud.parquet/part-", "samples.parquet/part-")) or "/" not in k
               for k in rec["manifest"])
    # nothing left beside the results (the workers' spool is gone)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "b"]
    # the other files are those of the in-process run
    ma, mb = manifest(tmp_path / "a"), manifest(tmp_path / "b")
    assert {k: v for k, v in ma.items() if not k.startswith(("cloud", "samples"))} == \
        {k: v for k, v in mb.items() if "/" not in k and not k.startswith(("cloud", "samples"))}
    # show and plot read the datasets
    assert invoke("show", tmp_path / "b").exit_code == 0
    r = invoke("plot", tmp_path / "b")
    assert r.exit_code == 0 and "cloud_worst_pose.png" in r.output, r.output
    # a rerun into the directory replaces it whole (the manifest lists the parts)
    c = invoke("run", PUMA, "--out", tmp_path / "b", "--scheduler", cluster, *args)
    assert c.exit_code == 0, c.output


def test_full_cloud_at_an_fsspec_url(tmp_path, cluster):
    """output.cloud.url: the workers upload their parts under the URL; the client checks
    them, moves them in, writes the marker last; a rerun replaces the earlier cloud."""
    import fsspec

    url = f"file://{tmp_path}/store/study"
    args = ["--samples", 5000, "--set", "output.cloud.samples=all"]
    a = invoke("run", PUMA, "--out", tmp_path / "a", *args)
    b = invoke("run", PUMA, "--out", tmp_path / "b", "--scheduler", cluster, *args,
               "--set", f"output.cloud.url={url}")
    assert a.exit_code == b.exit_code == 0, b.output
    assert f"error cloud in {url}" in b.output.replace("\n", "")
    for name in ("cloud.parquet", "samples.parquet"):
        assert not (tmp_path / "b" / name).exists()
        pd.testing.assert_frame_equal(pd.read_parquet(f"{url}/{name}"),
                                      pd.read_parquet(tmp_path / "a" / name))
    rec = json.loads((tmp_path / "b" / "run.json").read_text())
    marker = json.loads((tmp_path / "store" / "study" / "_screwerr.json").read_text())
    assert rec["cloud_url"] == url and rec["cloud_parts"] == marker["parts"]
    assert marker["config_hash"] == rec["config_hash"] and marker["samples"] == 5000
    fs = fsspec.filesystem("file")
    for rel, d in marker["parts"].items():
        assert fs.info(f"{tmp_path}/store/study/{rel}")["size"] == d["size"]
    assert sorted(os.listdir(tmp_path / "store" / "study")) == [
        "_screwerr.json", "cloud.parquet", "samples.parquet"]          # no staging left
    # a rerun with fewer samples replaces the earlier cloud whole
    c = invoke("run", PUMA, "--out", tmp_path / "b", "--scheduler", cluster, "--samples",
               2000, "--set", "output.cloud.samples=all", "--set",
               f"output.cloud.url={url}")
    assert c.exit_code == 0, c.output
    assert pd.read_parquet(f"{url}/samples.parquet")["sample"].tolist() == list(range(2000))
    # a location holding other files is refused before anything runs
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "mine.txt").write_text("keep")
    for extra, why in (([f"output.cloud.url=file://{tmp_path}/other"], "not a screwerr"),
                       ([f"output.cloud.url={url}"], "needs output.cloud.samples: all"),
                       (["output.cloud.url=nope://x/y"], "not a usable fsspec URL"),
                       (["output.cloud.url=not a url"], "expected an fsspec URL")):
        sets = [x for e in extra for x in ("--set", e)]
        if why != "needs output.cloud.samples: all":
            sets += ["--set", "output.cloud.samples=all"]
        r = invoke("run", PUMA, "--out", tmp_path / "r", "--scheduler", cluster,
                   "--samples", 500, *sets)
        assert r.exit_code == 2 and why in r.output.replace("\n", " "), r.output
        assert not (tmp_path / "r").exists()
    assert (tmp_path / "other" / "mine.txt").read_text() == "keep"
    r = invoke("run", PUMA, "--out", tmp_path / "r", "--samples", 500, "--set",
               "output.cloud.samples=all", "--set", f"output.cloud.url={url}")
    assert r.exit_code == 2 and "--scheduler" in r.output          # in-process: refused
    r = invoke("sweep", ROOT / "configs" / "fits-sweep.yaml", "--out", tmp_path / "s",
               "--set", f"output.cloud.url={url}")
    assert r.exit_code == 2 and "output.cloud.url" in r.output


def test_tasks_cover_the_blocks_in_order_and_rounds_end_on_task_edges():
    from types import SimpleNamespace

    from screwerr.execution.distributed import task_ranges

    plan = SimpleNamespace(propagator=SimpleNamespace(n_poses=100), columns=["a"] * 8,
                           block_size=1024)
    for rounds, threads in (([(0, 1000)], 2), ([(0, 8), (8, 16), (16, 32), (32, 37)], 4),
                            ([(0, 3)], 64), ([(0, 100_000)], 1)):
        t = task_ranges(plan, rounds, threads)
        assert [a for a, _ in t] == [0] + [b for _, b in t[:-1]]
        assert t[-1][1] == rounds[-1][1]
        edges = {b for _, b in t}
        assert all(b in edges for _, b in rounds)
    t = task_ranges(plan, [(0, 100_000)], 1)
    # about 4e7 sample-poses a task: 391 blocks of 1024 samples x 100 poses
    assert max(b - a for a, b in t) == 391
    assert max(b - a for a, b in task_ranges(plan, [(0, 1000)], 2)) == 125
    # sampling.batch sets the task size (whole blocks)
    plan.cfg = SimpleNamespace(sampling=SimpleNamespace(batch=5000))
    plan.batch_blocks = 5
    assert {b - a for a, b in task_ranges(plan, [(0, 1000)], 2)} == {5}


def test_nothing_of_dask_is_imported_without_a_scheduler(tmp_path):
    code = ("import sys\n"
            "from screwerr.cli.main import main\n"
            f"sys.argv = ['screwerr', 'run', {str(PUMA)!r}, '--out', {str(tmp_path / 'o')!r},"
            " '--samples', '500']\n"
            "try:\n    main()\nexcept SystemExit:\n    pass\n"
            "bad = [m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed')]\n"
            "assert not bad, bad\n"
            "assert (sys.modules.get('screwerr.execution.distributed') is None)\n")
    env = {k: v for k, v in os.environ.items() if k != "DASK_SCHEDULER_ADDRESS"}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "o" / "run.json").is_file()


# -- bad addresses --------------------------------------------------------------------
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_unreachable_scheduler_is_exit_2_naming_it(tmp_path):
    addr = f"tcp://127.0.0.1:{_free_port()}"
    env = dict(os.environ, DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT="2s")
    t0 = time.monotonic()
    r = subprocess.run([str(BIN / "screwerr"), "run", str(PUMA), "--out",
                        str(tmp_path / "o"), "--samples", "1000", "--scheduler", addr],
                       capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 2, r.stderr
    assert f"cannot reach the Dask scheduler at {addr} (from --scheduler)" in r.stderr
    assert "Traceback" not in r.stderr and time.monotonic() - t0 < 60
    assert not (tmp_path / "o").exists() and list(tmp_path.iterdir()) == []
    # a sweep likewise
    r = subprocess.run([str(BIN / "screwerr"), "sweep", str(ROOT / "configs" /
                        "fits-sweep.yaml"), "--out", str(tmp_path / "s"), "--samples",
                        "500", "--scheduler", addr],
                       capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 2 and addr in r.stderr, r.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("value", ["bogus", "tcp://host", "tcp://h:99999", "http://h:1",
                                   ""])
def test_bad_scheduler_values(tmp_path, value):
    r = invoke("run", PUMA, "--out", tmp_path / "o", "--set",
               f"execution.scheduler={json.dumps(value)}")
    assert r.exit_code == 2
    assert "execution.scheduler" in r.output and "tcp://host:8786" in r.output
    r = invoke("run", PUMA, "--out", tmp_path / "o", "--scheduler", value or " x")
    assert r.exit_code == 2 and "--scheduler" in r.output
    assert not (tmp_path / "o").exists()


def test_a_sweep_over_the_scheduler_is_refused(tmp_path):
    r = invoke("sweep", ROOT / "configs" / "fits-sweep.yaml", "--out", tmp_path / "s",
               "--set", 'sweep.keys={"execution.scheduler": ["local", "local"]}')
    assert r.exit_code == 2 and "cannot be swept" in r.output


# -- a cluster of processes: faults and interrupts -------------------------------------
def _start_scheduler(d: Path, env: dict | None = None):
    """A ``dask scheduler`` process on a free port: (process, its address)."""
    sf = d / "scheduler.json"
    proc = subprocess.Popen([str(BIN / "dask"), "scheduler", "--port", "0",
                             "--no-dashboard", "--scheduler-file", str(sf)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    for _ in range(100):
        if sf.exists() and sf.stat().st_size:
            break
        time.sleep(0.1)
    return proc, json.loads(sf.read_text())["address"]


@pytest.fixture(scope="module")
def processes(tmp_path_factory):
    """``dask scheduler`` and two ``dask worker`` processes (no nanny: a killed worker
    stays dead), with a client to look at the scheduler."""
    d = tmp_path_factory.mktemp("dask")
    env = dict(os.environ, DASK_DISTRIBUTED__WORKER__DAEMON="False")
    sched, addr = _start_scheduler(d, env)
    procs = [sched]
    workers = [subprocess.Popen([str(BIN / "dask"), "worker", addr, "--nthreads", "1",
                                 "--no-nanny", "--no-dashboard", "--name", f"w{i}"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                env=env)
               for i in range(2)]
    client = distributed.Client(addr, timeout=30)
    client.wait_for_workers(2, timeout=60)
    try:
        yield addr, client, workers
    finally:
        client.close()
        for p in workers + procs:
            p.kill()
            p.wait()


def _start_run(out: Path, addr: str, samples: int):
    return subprocess.Popen([str(BIN / "screwerr"), "run", str(PUMA), "--out", str(out),
                             "--samples", str(samples), "--scheduler", addr],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _screwerr_tasks(client) -> dict:
    """{task key: (state, worker address or None)} of screwerr's tasks on the scheduler."""
    def states(dask_scheduler):
        return {str(k): (ts.state, ts.processing_on.address if ts.processing_on else None)
                for k, ts in dask_scheduler.tasks.items() if "screwerr-" in str(k)}
    return client.run_on_scheduler(states)


def _wait_processing(client, proc, on: str | None = None, timeout: float = 120.0):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        assert proc.poll() is None, proc.communicate()
        busy = [w for s, w in _screwerr_tasks(client).values() if s == "processing"]
        if busy and (on is None or on in busy):
            return
        time.sleep(0.05)
    raise AssertionError("no screwerr task started on the cluster")


def test_ctrl_c_cancels_the_run_and_leaves_the_cluster_usable(tmp_path, processes):
    addr, client, _ = processes
    proc = _start_run(tmp_path / "o", addr, 3_000_000)
    _wait_processing(client, proc)
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "interrupted (SIGINT)" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists() and list(tmp_path.iterdir()) == []
    # its tasks are gone from the scheduler, and the cluster takes new work
    t0 = time.monotonic()
    while _screwerr_tasks(client) and time.monotonic() - t0 < 30:
        time.sleep(0.1)
    assert _screwerr_tasks(client) == {}
    assert client.submit(sum, [1, 2, 3], pure=False).result(timeout=60) == 6
    assert len(client.scheduler_info()["workers"]) == 2


def test_a_worker_killed_mid_run_gives_the_same_bits(tmp_path, processes):
    addr, client, workers = processes
    n = 1_500_000
    ref = invoke("run", PUMA, "--out", tmp_path / "ref", "--samples", n, "--workers", 2)
    assert ref.exit_code == 0, ref.output
    victim = workers[0]
    info = client.scheduler_info()["workers"]
    victim_addr = next(a for a, w in info.items() if w.get("name") == "w0")
    proc = _start_run(tmp_path / "o", addr, n)
    _wait_processing(client, proc, on=victim_addr)
    time.sleep(0.3)
    victim.kill()                                       # SIGKILL, mid-task
    victim.wait()
    out, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err
    same_results(tmp_path / "ref", tmp_path / "o")
    rec = json.loads((tmp_path / "o" / "run.json").read_text())
    assert rec["execution"]["tasks"] > 2
    assert len(client.scheduler_info()["workers"]) == 1       # it stayed dead


def test_workers_of_another_screwerr_are_refused(tmp_path):
    """A worker whose screwerr is another version (here a stand-in package first on
    its PYTHONPATH) would compute with other code: the run is refused, exit 2, naming
    the worker and both versions, before anything is written."""
    fake = tmp_path / "fake"
    (fake / "screwerr").mkdir(parents=True)
    (fake / "screwerr" / "__init__.py").write_text('__version__ = "0.0-other"\n')
    sched, addr = _start_scheduler(tmp_path)
    worker = None
    try:
        env = dict(os.environ, PYTHONPATH=str(fake))
        worker = subprocess.Popen([str(BIN / "dask"), "worker", addr, "--nthreads", "1",
                                   "--no-nanny", "--no-dashboard"], env=env,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        r = subprocess.run([str(BIN / "screwerr"), "run", str(PUMA), "--out",
                            str(tmp_path / "o"), "--samples", "1000", "--scheduler", addr],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 2, r.stderr
        assert "do not run screwerr" in r.stderr and "screwerr 0.0-other" in r.stderr
        assert not (tmp_path / "o").exists()
    finally:
        for p in (worker, sched):
            if p is not None:
                p.kill()
                p.wait()


# -- a hostile user's findings ---------------------------------------------------------
def test_a_port_that_does_not_speak_dask_is_exit_2_within_the_timeout(tmp_path):
    """A port that accepts connections and never answers (an HTTP server, the
    dashboard's port): Dask's Client waits for the handshake forever (its connect timeout
    does not cover it); screwerr's probe gives exit 2 naming the address in time."""
    import threading

    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    conns, stop = [], threading.Event()

    def accept():
        srv.settimeout(0.2)
        while not stop.is_set():
            try:
                conns.append(srv.accept()[0])         # accepted, never answered
            except OSError:
                pass
    t = threading.Thread(target=accept, daemon=True)
    t.start()
    addr = f"tcp://127.0.0.1:{srv.getsockname()[1]}"
    env = dict(os.environ, DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT="2s")
    try:
        t0 = time.monotonic()
        r = subprocess.run([str(BIN / "screwerr"), "run", str(PUMA), "--out",
                            str(tmp_path / "o"), "--samples", "500", "--scheduler", addr],
                           capture_output=True, text=True, env=env, timeout=120)
        assert r.returncode == 2, r.stderr
        assert f"cannot reach the Dask scheduler at {addr}" in r.stderr
        assert "did not answer as a Dask scheduler" in r.stderr
        assert "Traceback" not in r.stderr and time.monotonic() - t0 < 60
        assert list(tmp_path.iterdir()) == []
    finally:
        stop.set()
        t.join()
        for c in conns:
            c.close()
        srv.close()
    # an inproc:// address can only name a scheduler inside this same process
    r = invoke("run", PUMA, "--out", tmp_path / "o", "--scheduler", "inproc://x")
    assert r.exit_code == 2 and "inside this same Python process" in r.output, r.output
    assert list(tmp_path.iterdir()) == []


def test_huge_sample_counts_start_at_once_with_little_client_memory(tmp_path, cluster):
    """1e12 samples are millions of tasks: they are made on demand (the list of them
    took 1.2 GB of the client and seconds), and released they leave nothing on the
    scheduler."""
    import tracemalloc

    from screwerr.config import load_config
    from screwerr.execution.distributed import DaskExecutor
    from screwerr.study import _rounds, prepare

    plan = prepare(load_config(PUMA), samples=10**12, out=tmp_path / "o",
                   scheduler=cluster)
    with DaskExecutor(cluster, source="test") as ex:
        t0 = time.perf_counter()
        tracemalloc.start()
        ex.expect(plan, _rounds(plan))
        ex._submit_more()
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        job = ex._jobs[plan.token]
        assert len(job.tasks) > 2_000_000 and len(job.futures) == ex.window
        assert time.perf_counter() - t0 < 10 and peak < 20e6, peak
        assert job.tasks[len(job.tasks) - 1][1] == -(-10**12 // 1024)
        assert job.tasks.within(_rounds(plan)[0]) == range(len(job.tasks))
        ex.release(plan)
        t0 = quiet = time.monotonic()
        # the tasks already processing finish first, and a cancelled task the worker was
        # still warming up for (compiling on a cold numba cache, as in CI) can show up on
        # the scheduler again as processing until it ends: wait until it has stayed empty
        # for 3 s (seen in a fresh clone: an empty poll, then the task back)
        while time.monotonic() - quiet < 3 and time.monotonic() - t0 < 600:
            if _screwerr_tasks(ex.client):
                quiet = time.monotonic()
            time.sleep(0.1)
        assert _screwerr_tasks(ex.client) == {}


def test_auto_samples_stopping_early_leaves_no_task_and_records_the_tasks_run(
        tmp_path, cluster):
    """samples: auto that reaches its precision in the first round cancels the tasks
    queued up to max_samples; run.json's blocks_per_task is that of the tasks run."""
    from screwerr.config import load_config
    from screwerr.execution.distributed import DaskExecutor
    from screwerr.study import prepare, run

    cfg = load_config(PUMA, ["sampling.samples=auto", "sampling.max_samples=5000000",
                             "sampling.precision={dpos_mm: 0.05}"])
    plan = prepare(cfg, out=tmp_path / "o", scheduler=cluster)
    with DaskExecutor(cluster, source="test") as ex:
        rec = run(plan, executor=ex)
        assert rec["samples"] == 8 * 1024 and rec["auto_samples"]["reached"]
        assert rec["execution"]["blocks_per_task"] * rec["execution"]["tasks"] == 8
        t0 = time.monotonic()
        while _screwerr_tasks(ex.client) and time.monotonic() - t0 < 30:
            time.sleep(0.1)
        assert _screwerr_tasks(ex.client) == {}


@pytest.mark.parametrize("when", ["start-up", "mid-run"])
def test_ctrl_c_at_a_terminal_on_a_local_cluster_is_one_line(tmp_path, when):
    """Ctrl-C at a terminal signals the whole process group: the workers of
    --scheduler local (which inherit SIGINT blocked) stay quiet, the client closes the
    cluster and exits 130 with its one line, during the cluster's start-up as mid-run;
    no process is left."""
    psutil = pytest.importorskip("psutil")
    proc = subprocess.Popen([str(BIN / "screwerr"), "run", str(PUMA), "--out",
                             str(tmp_path / "o"), "--samples", "3000000", "--scheduler",
                             "local", "--workers", "2"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    me, kids, t0 = psutil.Process(proc.pid), set(), time.monotonic()
    while time.monotonic() - t0 < 120:
        assert proc.poll() is None, proc.communicate()
        kids |= set(me.children(recursive=True))
        if len(kids) >= 2:                             # worker processes starting
            break
        time.sleep(0.05)
    if when == "mid-run":
        time.sleep(6.0)
        kids |= set(me.children(recursive=True))
    os.killpg(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert err.strip().startswith("error: interrupted (SIGINT)"), err
    assert list(tmp_path.iterdir()) == []
    time.sleep(1.0)
    assert not [k for k in kids if k.is_running() and k.status() != psutil.STATUS_ZOMBIE]


def test_a_sweep_point_refused_at_run_time_releases_its_tasks(tmp_path, cluster):
    """Point 1 is refused when it runs (its full cloud cannot fit on the disk) after its
    tasks were queued with every point's: they are released, so point 2 still runs
    (it failed with 'no task of the run is in flight', exit 3)."""
    r = invoke("sweep", ROOT / "configs" / "fits-study.yaml", "--out", tmp_path / "sw",
               "--scheduler", cluster, "--set",
               'sweep={mode: zip, keys: {sampling.samples: [200, 1000000000, 300], '
               'output.cloud.samples: [10, all, 10]}}')
    assert r.exit_code == 2, r.output
    df = pd.read_parquet(tmp_path / "sw" / "sweep.parquet")
    assert list(df["exit_code"])[1] == 2 and "GiB" in df.loc[1, "error"]
    assert df.loc[0, "exit_code"] in (0, 1) and df.loc[2, "exit_code"] in (0, 1), \
        df.loc[2, "error"]
    assert (tmp_path / "sw" / "point-002" / "run.json").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sw"]      # no spool left
