"""Atomic writers and readers of the results directory (screwerr.results.writers)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import screwerr
from screwerr.results import writers as results
from screwerr.errors import InputError
from screwerr.results.writers import (ParquetStreamWriter, cleanup_temp_files, read_metadata,
                              read_run, units_from_columns, write_csv, write_json,
                              write_parquet)

# pandas < 3 parses CSV floats lossily unless asked; pandas 3 is exact and deprecates the flag
EXACT_CSV = {} if int(pd.__version__.split(".")[0]) >= 3 else {"float_precision": "round_trip"}


def summary_frame(n=7):
    rng = np.random.default_rng(0)
    return pd.DataFrame({
        "pose": np.arange(n, dtype=np.int64),
        "t_s": np.linspace(0.0, 1.2, n),
        "x_mm": rng.normal(400.0, 50.0, n),
        "dpos_mm_p99": rng.random(n) * 1e-3,
        "drot_rad_max": rng.random(n) * 1e-6,
        "clearance_um": rng.random(n) * 25,
    })


def cloud_schema():
    return pa.schema([("sample", pa.int64()), ("pose", pa.int32()), ("t_s", pa.float64()),
                      ("dx_mm", pa.float64()), ("drot_rad", pa.float64())])


def listing(d: Path) -> list[str]:
    return sorted(os.listdir(d))


def test_units_from_column_suffixes():
    assert units_from_columns(["pose", "t_s", "dx_mm", "drot_rad_p99", "a_um", "dpos_mm_std",
                               "ppm", "sample", "dh.j2.a_mm"]) == {
        "pose": "1", "t_s": "s", "dx_mm": "mm", "drot_rad_p99": "rad", "a_um": "um",
        "dpos_mm_std": "mm", "ppm": "1e-6", "sample": "1", "dh.j2.a_mm": "mm"}


def test_parquet_round_trip_with_metadata(tmp_path):
    df = summary_frame()
    units = units_from_columns(df.columns)
    out = write_parquet(tmp_path / "summary.parquet", df, units=units, config_hash="abc123",
                        extra_meta={"model": "exact", "samples": 2000, "seed": 7})
    assert out == tmp_path / "summary.parquet"
    assert listing(tmp_path) == ["summary.parquet"]            # no temp file left
    back = pd.read_parquet(out)
    pd.testing.assert_frame_equal(back, df)
    meta = read_metadata(out)
    assert meta == {"version": screwerr.__version__, "config_hash": "abc123", "units": units,
                    "model": "exact", "samples": 2000, "seed": 7}
    schema = pq.read_schema(out)
    assert schema.field("x_mm").metadata[b"unit"] == b"mm"
    assert schema.field("t_s").metadata[b"unit"] == b"s"


def test_parquet_accepts_tables_and_dicts(tmp_path):
    d = {"pose": np.arange(3), "dx_mm": np.array([1e-3, 2e-3, np.nan])}
    write_parquet(tmp_path / "a.parquet", d, units=units_from_columns(d), config_hash="h")
    write_parquet(tmp_path / "b.parquet", pa.table(d), units={"dx_mm": "mm"}, config_hash="h")
    for name in ("a.parquet", "b.parquet"):
        t = pq.read_table(tmp_path / name)
        np.testing.assert_array_equal(t["dx_mm"].to_numpy(), d["dx_mm"])
    assert read_metadata(tmp_path / "b.parquet")["units"] == {"pose": "1", "dx_mm": "mm"}
    with pytest.raises(ValueError, match="not in the table"):
        write_parquet(tmp_path / "c.parquet", d, units={"dy_mm": "mm"}, config_hash="h")
    assert not (tmp_path / "c.parquet").exists()


@pytest.mark.parametrize("exc", [RuntimeError("disk on fire"), KeyboardInterrupt()])
def test_parquet_write_failure_leaves_no_file(tmp_path, monkeypatch, exc):
    real = pq.write_table

    def half_then_fail(table, where, **kw):
        real(table.slice(0, 2), where, **kw)          # something is on disk already ...
        with open(where, "ab") as f:
            f.write(b"half a row group")
        raise exc                                      # ... when the process dies

    monkeypatch.setattr(pq, "write_table", half_then_fail)
    df = summary_frame()
    with pytest.raises(type(exc)):
        write_parquet(tmp_path / "summary.parquet", df, units={}, config_hash="h")
    assert listing(tmp_path) == []


def test_parquet_failed_overwrite_keeps_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "summary.parquet"
    old = summary_frame(3)
    write_parquet(path, old, units={}, config_hash="old")

    def fail(table, where, **kw):
        raise OSError("no space left on device")

    monkeypatch.setattr(pq, "write_table", fail)
    with pytest.raises(OSError):
        write_parquet(path, summary_frame(9), units={}, config_hash="new")
    pd.testing.assert_frame_equal(pd.read_parquet(path), old)
    assert read_metadata(path)["config_hash"] == "old"
    assert listing(tmp_path) == ["summary.parquet"]


def test_read_metadata_of_a_foreign_file(tmp_path):
    pq.write_table(pa.table({"a": [1, 2]}), tmp_path / "foreign.parquet")
    with pytest.raises(InputError, match="foreign.parquet' has no screwerr metadata"):
        read_metadata(tmp_path / "foreign.parquet")
    with pytest.raises(InputError, match="cannot read Parquet file"):
        read_metadata(tmp_path / "missing.parquet")


# -- the stream writer ----------------------------------------------------------------------
def cloud_chunk(start, n_samples, n_poses=4):
    rng = np.random.default_rng(start)
    S, P = n_samples, n_poses
    return {"sample": np.repeat(np.arange(start, start + S), P),
            "pose": np.tile(np.arange(P, dtype=np.int32), S),
            "t_s": np.tile(np.linspace(0, 1, P), S),
            "dx_mm": rng.normal(0, 0.01, S * P),
            "drot_rad": rng.random(S * P) * 1e-4}


def test_stream_writer_three_chunks_read_back_identical(tmp_path):
    path = tmp_path / "cloud.parquet"
    schema = cloud_schema()
    chunks = [cloud_chunk(0, 100), cloud_chunk(100, 70), cloud_chunk(170, 33)]
    with ParquetStreamWriter(path, schema, config_hash="h1",
                             units=units_from_columns(schema.names), row_group_rows=250) as w:
        w.write(chunks[0])                               # a dict of arrays
        assert not path.exists()                         # nothing under the final name yet
        w.write(pa.table(chunks[1]).cast(schema))        # a Table
        w.write(pd.DataFrame(chunks[2]).astype({"pose": np.int32}))  # a DataFrame
        assert w._pending_rows < 250                     # buffered rows stay bounded
    assert listing(tmp_path) == ["cloud.parquet"]
    back = pq.read_table(path)
    expected = {k: np.concatenate([c[k] for c in chunks]) for k in chunks[0]}
    assert back.schema.names == schema.names
    for k, v in expected.items():
        np.testing.assert_array_equal(back[k].to_numpy(), v)
    f = pq.ParquetFile(path)
    sizes = [f.metadata.row_group(i).num_rows for i in range(f.metadata.num_row_groups)]
    assert sizes == [250, 250, 250, 62]                  # 812 rows in row groups of 250
    meta = read_metadata(path)
    assert meta["config_hash"] == "h1" and meta["units"]["dx_mm"] == "mm"
    assert meta["version"] == screwerr.__version__


def test_stream_writer_aborts_on_exception_and_on_request(tmp_path):
    path = tmp_path / "cloud.parquet"
    with pytest.raises(RuntimeError, match="engine failed"):
        with ParquetStreamWriter(path, cloud_schema(), config_hash="h", units={},
                                 row_group_rows=50) as w:
            w.write(cloud_chunk(0, 30))                  # row groups already on disk
            assert len(listing(tmp_path)) == 1           # ... in the temp file only
            raise RuntimeError("engine failed")
    assert listing(tmp_path) == []
    w = ParquetStreamWriter(path, cloud_schema(), config_hash="h", units={})
    w.write(cloud_chunk(0, 5))
    w.abort()
    w.abort()                                            # idempotent
    assert listing(tmp_path) == []
    with pytest.raises(ValueError, match="already closed"):
        w.write(cloud_chunk(0, 5))


def test_stream_writer_rejects_wrong_columns(tmp_path):
    with ParquetStreamWriter(tmp_path / "c.parquet", cloud_schema(), config_hash="h",
                             units={}) as w:
        bad = cloud_chunk(0, 3)
        del bad["drot_rad"]
        with pytest.raises(ValueError, match="missing \\['drot_rad'\\]"):
            w.write(bad)
        w.write(cloud_chunk(0, 3))
    assert pq.read_table(tmp_path / "c.parquet").num_rows == 12


def test_stream_writer_failure_inside_the_writer_leaves_no_file(tmp_path, monkeypatch):
    def fail(self, table, row_group_size=None):
        raise OSError("disk full")

    monkeypatch.setattr(pq.ParquetWriter, "write_table", fail)
    w = ParquetStreamWriter(tmp_path / "c.parquet", cloud_schema(), config_hash="h",
                            units={}, row_group_rows=10)
    w.write(cloud_chunk(0, 2))                           # 8 rows: buffered
    with pytest.raises(OSError, match="disk full"):
        w.close()
    assert listing(tmp_path) == []


# -- csv and json ---------------------------------------------------------------------------
def test_csv_round_trip_with_full_precision(tmp_path):
    df = summary_frame()
    df.loc[2, "x_mm"] = 0.1
    df.loc[3, "x_mm"] = 1 / 3
    df.loc[4, "dpos_mm_p99"] = 1e-300
    df.loc[5, "drot_rad_max"] = np.nan
    path = write_csv(tmp_path / "summary.csv", df)
    assert listing(tmp_path) == ["summary.csv"]
    text = path.read_text(encoding="utf-8")
    assert text.splitlines()[0] == "pose,t_s,x_mm,dpos_mm_p99,drot_rad_max,clearance_um"
    assert ",0.1," in text and "\r" not in text
    back = pd.read_csv(path, **EXACT_CSV)
    pd.testing.assert_frame_equal(back, df, check_exact=True)


def test_csv_write_failure_leaves_no_file(tmp_path, monkeypatch):
    def fail(self, *a, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(pd.DataFrame, "to_csv", fail)
    with pytest.raises(KeyboardInterrupt):
        write_csv(tmp_path / "summary.csv", summary_frame())
    assert listing(tmp_path) == []


def test_json_converts_numpy_nan_and_paths(tmp_path):
    obj = {"seed": np.int64(7), "ratio": np.float32(0.5), "ok": np.bool_(True),
           "values": np.array([1.0, np.nan, np.inf]), "nested": {"x": [np.float64(-0.0),
                                                                          (1, 2)]},
           "out": Path("results/demo"), "bad": float("nan"), 3: "int key"}
    path = write_json(tmp_path / "run.json", obj)
    text = path.read_text(encoding="utf-8")
    assert text.endswith("}\n") and '\n  "seed": 7' in text          # indent=2
    back = json.loads(text)
    assert back == {"seed": 7, "ratio": 0.5, "ok": True, "values": [1.0, None, None],
                    "nested": {"x": [-0.0, [1, 2]]}, "out": "results/demo", "bad": None,
                    "3": "int key"}
    with pytest.raises(TypeError, match="cannot write a object to JSON"):
        write_json(tmp_path / "other.json", {"x": object()})
    assert listing(tmp_path) == ["run.json"]


def test_read_run(tmp_path):
    rec = {"seed": 7, "trajectory_max": {"dpos_mm": {"p99": {"value": 0.1, "pose": 3,
                                                               "t_s": 0.2}}}}
    write_json(tmp_path / "run.json", rec)
    assert read_run(tmp_path) == rec
    assert read_run(str(tmp_path)) == rec


def test_read_run_errors_name_the_directory(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    msg = r"results directory '.*empty' has no run.json; expected the output of 'screwerr run'"
    with pytest.raises(InputError, match=msg):
        read_run(empty)
    with pytest.raises(InputError, match="has no run.json"):
        read_run(tmp_path / "does-not-exist")
    (empty / "run.json").write_text('{"seed": 7,', encoding="utf-8")
    with pytest.raises(InputError, match=r"'.*empty' has a broken run.json .*'screwerr run'"):
        read_run(empty)
    (empty / "run.json").write_text("[1, 2]", encoding="utf-8")
    with pytest.raises(InputError, match="broken run.json"):
        read_run(empty)


def test_cleanup_removes_only_our_temp_files(tmp_path):
    ours = [tmp_path / ".cloud.parquet.0123456789ab.tmp", tmp_path / ".run.json.deadbeef0000.tmp"]
    others = [tmp_path / "notes.tmp", tmp_path / ".hidden", tmp_path / "summary.csv",
              tmp_path / ".x.abc.tmp"]
    for p in ours + others:
        p.write_text("x")
    removed = cleanup_temp_files(tmp_path)
    assert sorted(removed) == sorted(ours)
    assert listing(tmp_path) == sorted(p.name for p in others)
    assert cleanup_temp_files(tmp_path / "missing") == []
    fresh = tmp_path / ".summary.csv.aaaaaaaaaaaa.tmp"
    fresh.write_text("x")
    assert cleanup_temp_files(tmp_path, older_than_s=3600) == []
    assert fresh.exists()


def test_temp_files_follow_the_cleanup_pattern(tmp_path):
    w = ParquetStreamWriter(tmp_path / "cloud.parquet", cloud_schema(), config_hash="h",
                            units={})
    (name,) = listing(tmp_path)
    assert results._TEMP_RE.match(name) and name.startswith(".cloud.parquet.")
    assert cleanup_temp_files(tmp_path) == [tmp_path / name]
    w.abort()


def test_written_files_are_readable_by_others(tmp_path):
    old = os.umask(0o022)
    try:
        write_json(tmp_path / "run.json", {})
    finally:
        os.umask(old)
    assert (tmp_path / "run.json").stat().st_mode & 0o777 == 0o644
