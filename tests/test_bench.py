"""The benchmark runs and writes its figures (on demand: pytest -m slow)."""

import json

import pytest

from screwerr import bench


@pytest.mark.slow
def test_quick_benchmark_writes_figures(tmp_path):
    assert bench.main(["--quick", "--out", str(tmp_path)]) == 0
    rep = json.loads((tmp_path / "bench.json").read_text())
    models = {r["model"] for r in rep["results"]}
    assert {"python loop (baseline)", "exact", "linear"} <= models
    assert all(r["rate"] > 0 for r in rep["results"])
    assert (tmp_path / "bench.md").read_text().startswith("# screwerr benchmark")


@pytest.mark.slow
def test_distributed_benchmark_writes_figures(tmp_path):
    assert bench.main(["--only", "distributed", "--quick", "--repeats", "1", "--workers",
                       "2", "--out", str(tmp_path)]) == 0
    rep = json.loads((tmp_path / "bench-distributed.json").read_text())
    assert len(rep["results"]) == 2 and rep["empty_task_round_trip_s"] > 0
    for r in rep["results"]:
        assert r["cluster"]["rate"] > 0 and r["in_process"]["rate"] > 0
        assert r["bytes_per_task"] > 0 and r["tasks"] >= 1


@pytest.mark.slow
def test_loads_benchmark_writes_figures(tmp_path):
    assert bench.main(["--only", "loads", "--quick", "--repeats", "1", "--out",
                       str(tmp_path)]) == 0
    rep = json.loads((tmp_path / "bench-loads.json").read_text())
    variants = {(r["model"], r["variant"]) for r in rep["results"]}
    assert {(m, v) for m in ("exact", "linear")
            for v in ("no loads", "loads + compliance", "random payload")} == variants
    assert all(r["rate"] > 0 and r["ratio_to_no_loads"] > 0 for r in rep["results"])
