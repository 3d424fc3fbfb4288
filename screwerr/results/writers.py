"""Atomic writers and readers of the results directory.

Every file is written to a temporary file in the same directory (named
``.<final name>.<12 hex digits>.tmp``), flushed and fsynced, then renamed onto its final
name with :func:`os.replace`; a crash or Ctrl-C leaves the old file or no file under the
final name, never half a file. :func:`cleanup_temp_files` removes the leftovers of a
killed process.

Parquet files carry, in the schema metadata under the key ``b"screwerr"``, the JSON
object ``{"version": screwerr.__version__, "config_hash": ..., "units": {column: unit},
**extra_meta}`` with the unit of every column (:func:`unit_of_column`); each field also
carries its unit as field metadata ``b"unit"``.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import math
import os
import re
import secrets
import time
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import IO, Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from screwerr import __version__
from screwerr.errors import InputError

META_KEY = b"screwerr"
ROW_GROUP_ROWS = 1 << 17          # 131072 rows, ~11 MB for the error cloud's 11 columns

_TEMP_RE = re.compile(r"^\..+\.[0-9a-f]{12}\.tmp$")

PathLike = str | os.PathLike


# -- units --------------------------------------------------------------------------------
# A column name announces its unit: ``<quantity>_<unit>[_<modifier>...]``.  The quantity is
# free text (joint names, dotted parameter paths, ``dx_el`` ...); the unit is one token of
# _UNIT_TOKENS or ``<token>_per_<token>``; the modifiers are statistics and products of the
# quantity that keep its unit (``_p99``, ``_wc_max``, ``_lin`` ...), square it (``_ms``
# mean square, ``_var``) or make it dimensionless (``_cpk``, ``_share``, ``_ppm`` ...).
_UNIT_TOKENS = {
    "mm": "mm", "um": "um", "m": "m", "rad": "rad", "mrad": "mrad", "urad": "urad",
    "deg": "deg", "s": "s", "s2": "s^2", "Hz": "Hz", "N": "N", "Nmm": "N*mm", "Nm": "N*m",
    "kg": "kg", "kgmm2": "kg*mm^2", "mm2": "mm^2", "mm4": "mm^4", "GPa": "GPa",
    "MPa": "MPa",
}
_SAME_MODIFIERS = (r"mean|std|rms|min|max|median|range|p\d{1,3}|ci_low|ci_high|wc|upper|"
                   r"lower|exact|lin|el|geo|total|abs|nominal")
_SQUARE_MODIFIERS = "ms|var"
_DIMLESS_MODIFIERS = {"cpk": "1", "share": "1", "out_of_spec": "1", "count": "1", "n": "1",
                      "passed": "1", "converged": "1", "ppm": "1e-6"}
_MODIFIERS_RE = re.compile(
    rf"(?P<mods>(?:_(?:{_SAME_MODIFIERS}|{_SQUARE_MODIFIERS}))*)"
    rf"(?:_(?P<dimless>{'|'.join(sorted(_DIMLESS_MODIFIERS, key=len, reverse=True))}))?")
_SQUARE_RE = re.compile(rf"_(?:{_SQUARE_MODIFIERS})(?=_|$)")
# whole names: counts, flags, indices, fractions and text labels (unit "1"), ppm
DIMENSIONLESS_COLUMNS = {
    "pose": "1", "sample": "1", "point": "1", "count": "1", "n": "1", "n_out": "1",
    "not_converged": "1", "converged": "1", "units": "1", "motions": "1", "share": "1",
    "cpk": "1", "out_of_spec": "1", "ci_low": "1", "ci_high": "1", "checks_passed": "1",
    "exit_code": "1", "ppm": "1e-6",
    # text labels
    "source": "1", "parameter": "1", "output": "1", "column": "1", "dir": "1",
    "check": "1", "reason": "1", "status": "1", "error": "1",
}
_CHECK_PASSED_RE = re.compile(r"check\d+_passed")
# the compliance matrix C_ij of stiffness.parquet: rows dx dy dz rx ry rz, columns
# fx fy fz mx my mz
_COMPLIANCE_RE = re.compile(r"C_(?P<i>[1-6])(?P<j>[1-6])(?P<rest>(?:_.*)?)")
# sampled parameters without a unit suffix (samples.parquet): a ball-clearance direction's
# z (the cosine of its polar angle) and the radius fraction s (contact: false)
_DIMENSIONLESS_PARAMS = ("z", "s")


def _per(a: str, b: str) -> str:
    return f"{a}/({b})" if "*" in b or "/" in b else f"{a}/{b}"


def _squared(unit: str) -> str:
    if unit == "1":
        return "1"
    return f"{unit}^2" if re.fullmatch(r"[A-Za-z]+", unit) else f"({unit})^2"


def _apply_modifiers(unit: str, rest: str) -> str | None:
    """The unit of ``<quantity>_<unit><rest>``, or None when ``rest`` is not modifiers."""
    m = _MODIFIERS_RE.fullmatch(rest)
    if m is None:
        return None
    if m.group("dimless"):
        return _DIMLESS_MODIFIERS[m.group("dimless")]
    n_square = len(_SQUARE_RE.findall(m.group("mods")))
    if n_square > 1:
        return None
    return _squared(unit) if n_square else unit


def unit_of_column(name: str) -> str:
    """The unit a column name announces; raises ``ValueError`` for a name that announces
    none (give those columns an explicit unit: ``units_from_columns(..., overrides=)``).

    ``<quantity>_<unit>[_<modifier>...]``: the unit token is the last one of the name that
    only modifiers follow, ``mm``, ``um``, ``m``, ``rad``, ``deg``, ``s``, ``N``, ``Nmm``
    (N*mm), ``Nm``, ``kg``, ``kgmm2``, ... or ``<a>_per_<b>`` of two of them
    (``N_per_mm`` N/mm, ``Nmm_per_rad`` N*mm/rad, ``mm_per_N``, ``rad_per_Nmm``
    rad/(N*mm)); modifiers keep the unit (``_mean _std _min _max _p50 _p95 _p99 _ci_low
    _ci_high _wc _wc_min _wc_max _wc_upper _wc_exact _lin _el ...``, in any combination:
    ``dpos_mm_lin_p99``, ``dpos_mm_p99_ci_low`` mm), square it (``_ms``, ``_var``) or make
    it dimensionless (``_cpk``, ``_share``, ``_ppm`` 1e-6 ...).  The quantity is free text:
    ``dx_el_mm``, ``wrist_1_rad``, ``dh.j2.a_mm``, ``tau_j1_Nmm``.  Counts, flags, indices,
    fractions and text labels (``pose``, ``sample``, ``count``, ``share``, ``cpk``,
    ``out_of_spec``, ``converged``, ``source``, ...) are ``"1"``, ``ppm`` is ``"1e-6"``;
    ``C_ij`` is the compliance matrix (mm/N, mm/(N*mm), rad/N, rad/(N*mm)); the
    ball-clearance direction parameters ``<source>.<ball>.z`` and ``.s`` are ``"1"``.
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"cannot tell the unit of column {name!r}: not a column name")
    if name in DIMENSIONLESS_COLUMNS:
        return DIMENSIONLESS_COLUMNS[name]
    if _CHECK_PASSED_RE.fullmatch(name):
        return "1"
    if "." in name and name.rsplit(".", 1)[1] in _DIMENSIONLESS_PARAMS:
        return "1"
    m = _COMPLIANCE_RE.fullmatch(name)
    if m is not None:
        row = "mm" if int(m.group("i")) <= 3 else "rad"
        col = "N" if int(m.group("j")) <= 3 else "N*mm"
        unit = _apply_modifiers(_per(row, col), m.group("rest"))
        if unit is not None:
            return unit
    tokens = name.split("_")
    # the rightmost unit token that only modifiers follow; a compound a_per_b before a
    # plain token (kx_N_per_mm is N/mm, not mm)
    for end in range(len(tokens), 1, -1):
        rest = "".join("_" + t for t in tokens[end:])
        candidates = []
        if end >= 4 and tokens[end - 2] == "per":
            a, b = tokens[end - 3], tokens[end - 1]
            if a in _UNIT_TOKENS and b in _UNIT_TOKENS:
                candidates.append(_per(_UNIT_TOKENS[a], _UNIT_TOKENS[b]))
        if tokens[end - 1] in _UNIT_TOKENS and not (end >= 3 and tokens[end - 2] == "per"):
            candidates.append(_UNIT_TOKENS[tokens[end - 1]])
        for base in candidates:
            unit = _apply_modifiers(base, rest)
            if unit is not None:
                return unit
    raise ValueError(
        f"cannot tell the unit of column {name!r} from its name: expected "
        f"<quantity>_<unit>[_<statistic>...] with a unit token ({', '.join(_UNIT_TOKENS)} "
        f"or <a>_per_<b>), or a dimensionless column ({', '.join(DIMENSIONLESS_COLUMNS)}); "
        f"give its unit explicitly (units_from_columns(..., overrides={{{name!r}: ...}}))")


def units_from_columns(columns: Iterable[Any],
                       overrides: Mapping[str, str] | None = None) -> dict[str, str]:
    """``{column: unit}`` for every column, from the names (see :func:`unit_of_column`).

    ``overrides`` ``{column: unit}`` gives the unit of a column whose name announces none
    (capability's ``limit``, in the unit of the row's ``output``); it must name columns
    of ``columns`` and may not contradict a unit a name announces.  Raises
    ``ValueError`` naming the column otherwise.
    """
    names = [str(c) for c in columns]
    given = {str(k): str(v) for k, v in (overrides or {}).items()}
    unknown = [c for c in given if c not in names]
    if unknown:
        raise ValueError(f"units name columns that are not in the table: {unknown}; "
                         f"columns are {names}")
    out = {}
    for c in names:
        if c in given:
            try:
                announced = unit_of_column(c)
            except ValueError:
                announced = None
            if announced is not None and announced != given[c]:
                raise ValueError(f"column {c!r} is in {announced!r} by its name; the unit "
                                 f"given for it, {given[c]!r}, contradicts it")
            out[c] = given[c]
        else:
            out[c] = unit_of_column(c)
    return out


# -- atomic files -------------------------------------------------------------------------
def _temp_path(path: Path) -> Path:
    return path.with_name(f".{path.name}.{secrets.token_hex(6)}.tmp")


def _create_temp(path: Path) -> Path:
    """Create (exclusively, mode 0666 & ~umask) and return a fresh temp file next to path."""
    for _ in range(100):
        tmp = _temp_path(path)
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:  # pragma: no cover - 48 random bits
            continue
        os.close(fd)
        return tmp
    raise FileExistsError(f"could not create a temporary file next to {path}")  # pragma: no cover


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_dir(directory: Path) -> None:
    """Make a rename durable; not possible (nor needed) on every platform."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:  # pragma: no cover - e.g. Windows
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def _commit(tmp: Path, path: Path) -> None:
    _fsync_file(tmp)
    os.replace(tmp, path)
    _fsync_dir(path.parent)


def _discard(tmp: Path) -> None:
    with contextlib.suppress(FileNotFoundError):
        os.unlink(tmp)


@contextlib.contextmanager
def atomic_path(path: PathLike) -> Iterator[Path]:
    """Yield a temp path next to ``path``; on normal exit it is fsynced and renamed onto
    ``path``, on any exception (Ctrl-C included) it is deleted and ``path`` is untouched."""
    path = Path(path)
    tmp = _create_temp(path)
    try:
        yield tmp
        _commit(tmp, path)
    except BaseException:
        _discard(tmp)
        raise


@contextlib.contextmanager
def atomic_open(path: PathLike, mode: str = "w", **kwargs: Any) -> Iterator[IO[Any]]:
    """``open()`` for writing, atomically (see :func:`atomic_path`). Text mode defaults to
    UTF-8 and ``newline=""``."""
    if "b" not in mode:
        kwargs.setdefault("encoding", "utf-8")
        kwargs.setdefault("newline", "")
    with atomic_path(path) as tmp, open(tmp, mode, **kwargs) as f:
        yield f


def cleanup_temp_files(directory: PathLike, *, older_than_s: float | None = None
                       ) -> list[Path]:
    """Delete the temp files our writers leave behind when killed (``.<name>.<hex>.tmp``).

    ``older_than_s`` spares files modified more recently (a writer that may still be at
    work). Returns the deleted paths; a missing directory deletes nothing.
    """
    directory = Path(directory)
    if not directory.is_dir():
        return []
    now = time.time()
    removed = []
    for entry in directory.iterdir():
        if not _TEMP_RE.match(entry.name) or not entry.is_file():
            continue
        if older_than_s is not None and now - entry.stat().st_mtime < older_than_s:
            continue
        with contextlib.suppress(FileNotFoundError):
            entry.unlink()
            removed.append(entry)
    return removed


# -- parquet ------------------------------------------------------------------------------
def _screwerr_meta(columns: list[str], units: Mapping[str, str] | None, config_hash: str,
                   extra_meta: Mapping[str, Any] | None) -> dict[str, Any]:
    # every column gets a unit: the given ones, the others from their names (raises for
    # a name that announces none)
    meta: dict[str, Any] = {"version": __version__, "config_hash": str(config_hash),
                            "units": units_from_columns(columns, overrides=units)}
    for k, v in (extra_meta or {}).items():
        if k in ("version", "config_hash", "units"):
            raise ValueError(f"extra_meta may not override {k!r}")
        meta[k] = v
    return meta


def _with_meta(schema: pa.Schema, meta: Mapping[str, Any]) -> pa.Schema:
    units = meta["units"]
    fields = []
    for f in schema:
        if f.name in units:
            fm = dict(f.metadata or {})
            fm[b"unit"] = units[f.name].encode()
            f = f.with_metadata(fm)
        fields.append(f)
    md = dict(schema.metadata or {})
    md[META_KEY] = _dumps(meta, indent=None).encode()
    return pa.schema(fields, metadata=md)


def _dictionary_columns(schema: pa.Schema) -> list[str]:
    """Dictionary-encode all but floating-point columns: for float error values the
    attempt only costs time (writing the cloud is ~8x faster without it) and size."""
    return [f.name for f in schema if not pa.types.is_floating(f.type)]


def _from_numpy(values: Any) -> pa.Array | None:
    """A 1-D numpy array of numbers, booleans or text as an Arrow array built from its
    buffers (no copy for numbers), or None for anything else. ``pa.array`` would do the
    same but imports pandas on its first call (~0.2 s), which a run needs nowhere else.
    NaN stays a NaN value (not null), as ``pa.array`` leaves it; text becomes
    ``large_string``, the type a pandas text column gets."""
    if not isinstance(values, np.ndarray) or values.ndim != 1:
        return None
    kind = values.dtype.kind
    n = len(values)
    if kind in "iuf" and values.dtype.byteorder in "=|" and values.dtype.itemsize in (1, 2, 4, 8):
        arr = np.ascontiguousarray(values)
        return pa.Array.from_buffers(pa.from_numpy_dtype(arr.dtype), n,
                                     [None, pa.py_buffer(arr)])
    if kind == "b":
        bits = np.packbits(values, bitorder="little")
        return pa.Array.from_buffers(pa.bool_(), n, [None, pa.py_buffer(bits)])
    if kind in "OU":
        cache: dict[str, bytes] = {}          # text columns repeat a few labels
        try:
            encoded = [cache[v] if v in cache else cache.setdefault(v, v.encode("utf-8"))
                       for v in values.tolist()]
        except (AttributeError, TypeError):   # not all text (None, bytes, numbers ...)
            return None
        offsets = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.fromiter(map(len, encoded), np.int64, n), out=offsets[1:])
        return pa.LargeStringArray.from_buffers(n, pa.py_buffer(offsets),
                                                pa.py_buffer(b"".join(encoded)))
    return None


def _to_arrow(values: Any, type_: pa.DataType | None = None) -> pa.Array | pa.ChunkedArray:
    if isinstance(values, (pa.Array, pa.ChunkedArray)):
        return values if type_ is None or values.type == type_ else values.cast(type_)
    arr = _from_numpy(values)
    if arr is not None:
        return arr if type_ is None or arr.type == type_ else arr.cast(type_)
    # pyarrow converts strided arrays element by element; a contiguous copy is ~10x faster
    return pa.array(np.ascontiguousarray(values), type=type_)


def _to_table(data: Any, schema: pa.Schema | None = None) -> pa.Table:
    if isinstance(data, pa.Table):
        table = data
    elif isinstance(data, pa.RecordBatch):
        table = pa.Table.from_batches([data])
    elif isinstance(data, Mapping):
        if schema is not None:
            missing = [n for n in schema.names if n not in data]
            extra = [n for n in data if n not in schema.names]
            if missing or extra:
                raise ValueError(f"columns do not match the schema {schema.names}: "
                                 f"missing {missing}, unexpected {extra}")
            return pa.Table.from_arrays([_to_arrow(data[f.name], f.type) for f in schema],
                                        schema=schema)
        table = pa.Table.from_arrays([_to_arrow(v) for v in data.values()],
                                     names=[str(k) for k in data])
    else:
        import pandas as pd

        if not isinstance(data, pd.DataFrame):
            raise TypeError("expected a pyarrow Table, RecordBatch, pandas DataFrame or a "
                            f"dict of arrays, got {type(data).__name__}")
        table = pa.Table.from_pandas(data, preserve_index=False)
    if schema is not None and not table.schema.equals(schema, check_metadata=False):
        if table.schema.names != schema.names:
            raise ValueError(f"columns do not match the schema: expected {schema.names}, "
                             f"got {table.schema.names}")
        table = table.cast(schema)
    return table


def write_parquet(path: PathLike, table_or_df: Any, *, units: Mapping[str, str] | None = None,
                  config_hash: str, extra_meta: Mapping[str, Any] | None = None,
                  compression: str = "snappy") -> Path:
    """Write a table (pyarrow Table, pandas DataFrame or dict of arrays) atomically.

    Every column is tagged with its unit: ``units`` ``{column: unit}`` (usually from
    :func:`units_from_columns`) gives some or all of them, the others come from the
    column names (:func:`unit_of_column`; a name that announces no unit and is not in
    ``units`` raises ``ValueError``, and so does a given unit that contradicts its name).
    ``extra_meta`` adds JSON-able keys to the ``b"screwerr"`` schema metadata.
    Returns the final path.
    """
    path = Path(path)
    table = _to_table(table_or_df)
    meta = _screwerr_meta(table.schema.names, units, config_hash, extra_meta)
    table = pa.Table.from_arrays(table.columns, schema=_with_meta(table.schema, meta))
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, compression=compression, row_group_size=ROW_GROUP_ROWS,
                       use_dictionary=_dictionary_columns(table.schema))
    return path


class ParquetStreamWriter:
    """Incremental, atomic Parquet writer for tables too big to hold (the error cloud).

    Rows handed to :meth:`write` are buffered up to ``row_group_rows`` and written as row
    groups of that size, so memory stays bounded whatever the number of rows. The file
    appears under its final name only at :meth:`close`; :meth:`abort` deletes it. As a
    context manager it closes on success and aborts on an exception.
    """

    def __init__(self, path: PathLike, schema: pa.Schema, *, config_hash: str,
                 units: Mapping[str, str] | None = None, extra_meta: Mapping[str, Any] | None = None,
                 row_group_rows: int = ROW_GROUP_ROWS, compression: str = "snappy") -> None:
        if row_group_rows < 1:
            raise ValueError(f"row_group_rows must be >= 1, got {row_group_rows}")
        self.path = Path(path)
        meta = _screwerr_meta(schema.names, units, config_hash, extra_meta)
        self.schema = _with_meta(schema, meta)
        self.row_group_rows = int(row_group_rows)
        self.rows_written = 0
        self._pending: list[pa.Table] = []
        self._pending_rows = 0
        self._tmp: Path | None = _create_temp(self.path)
        try:
            self._writer: pq.ParquetWriter | None = pq.ParquetWriter(
                str(self._tmp), self.schema, compression=compression,
                use_dictionary=_dictionary_columns(self.schema))
        except BaseException:
            _discard(self._tmp)
            raise
        self.closed = False

    def write(self, data: Any) -> None:
        """Append rows: a pyarrow Table / RecordBatch, a DataFrame or ``{column: array}``
        with exactly the schema's columns."""
        if self.closed:
            raise ValueError(f"writer of {self.path} is already closed")
        table = _to_table(data, self.schema)
        if table.num_rows == 0:
            return
        self._pending.append(table)
        self._pending_rows += table.num_rows
        if self._pending_rows >= self.row_group_rows:
            self._flush(final=False)

    def _flush(self, *, final: bool) -> None:
        if not self._pending:
            return
        table = pa.concat_tables(self._pending) if len(self._pending) > 1 else self._pending[0]
        R = self.row_group_rows
        full = table.num_rows if final else (table.num_rows // R) * R
        start = 0
        while start < full:
            chunk = table.slice(start, min(R, full - start))
            assert self._writer is not None
            self._writer.write_table(chunk, row_group_size=R)
            start += chunk.num_rows
        self.rows_written += full
        rest = table.slice(full)
        # keep the remainder in its own (compacted) buffers, not as a view of the big table
        self._pending = [rest.combine_chunks()] if rest.num_rows else []
        self._pending_rows = rest.num_rows

    def close(self) -> Path:
        """Write what is buffered, finish the file and rename it onto its final name."""
        if self.closed:
            return self.path
        try:
            self._flush(final=True)
            assert self._writer is not None and self._tmp is not None
            self._writer.close()
            self._writer = None
            _commit(self._tmp, self.path)
            self._tmp = None
        except BaseException:
            self.abort()
            raise
        self.closed = True
        return self.path

    def abort(self) -> None:
        """Drop everything: close the writer and delete the temp file (idempotent)."""
        self._pending = []
        self._pending_rows = 0
        if self._writer is not None:
            with contextlib.suppress(Exception):
                self._writer.close()
            self._writer = None
        if self._tmp is not None:
            _discard(self._tmp)
            self._tmp = None
        self.closed = True

    def __enter__(self) -> "ParquetStreamWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def read_metadata(path: PathLike) -> dict[str, Any]:
    """The ``screwerr`` schema metadata of a Parquet file written by this module."""
    path = Path(path)
    try:
        schema = pq.read_schema(path)
    except (OSError, pa.ArrowException) as e:
        raise InputError(f"cannot read Parquet file '{path}': {e}") from None
    raw = (schema.metadata or {}).get(META_KEY)
    if raw is None:
        raise InputError(f"Parquet file '{path}' has no screwerr metadata; expected a file "
                         "written by 'screwerr run'")
    try:
        meta = json.loads(raw)
    except ValueError as e:
        raise InputError(f"Parquet file '{path}' has broken screwerr metadata: {e}") from None
    if not isinstance(meta, dict):
        raise InputError(f"Parquet file '{path}' has broken screwerr metadata: "
                         f"expected a JSON object, got {type(meta).__name__}")
    return meta


# -- csv and json -------------------------------------------------------------------------
def write_csv(path: PathLike, df: Any) -> Path:
    """A DataFrame as plain comma CSV with a header row, atomically.

    Floats are written as the shortest text that reads back to the same double; NaN as
    an empty field; no index column. Opens as is in a spreadsheet.

    ``df`` may also be ``{column: 1-D numpy array}`` of numbers: written without pandas,
    the same text as ``DataFrame(df).to_csv(index=False)`` (the fields as pandas makes
    them, numpy's shortest round-trip text, through the same ``csv`` writer).
    """
    fields = _csv_fields(df)
    if fields is not None:
        import csv

        path = Path(path)
        with atomic_open(path, "w") as f:
            w = csv.writer(f, lineterminator="\n")
            w.writerow([str(k) for k in df])
            w.writerows(zip(*fields))
        return path
    import pandas as pd

    if not isinstance(df, pd.DataFrame):
        df = pd.DataFrame(df)
    path = Path(path)
    with atomic_open(path, "w") as f:
        df.to_csv(f, index=False, lineterminator="\n")
    return path


def _csv_fields(data: Any) -> list[list[str]] | None:
    """The CSV fields of ``{column: 1-D int or float numpy array}``, column by column, as
    pandas' ``to_csv`` writes them (``values.astype(str)``, NaN as ""); None for anything
    else (a DataFrame, text, unequal lengths), which goes through pandas."""
    if not isinstance(data, Mapping) or not data:
        return None
    cols = list(data.values())
    if not all(isinstance(v, np.ndarray) and v.ndim == 1 and v.dtype.kind in "iuf"
               for v in cols) or len({len(v) for v in cols}) != 1:
        return None
    out = []
    for v in cols:
        s = v.astype(str)
        if v.dtype.kind == "f":
            s[np.isnan(v)] = ""
        out.append(s.tolist())
    return out


def write_text(path: PathLike, text: str) -> Path:
    """A text file (UTF-8), atomically."""
    path = Path(path)
    with atomic_open(path, "w") as f:
        f.write(text)
    return path


def write_xlsx(path: PathLike, sheets: dict[str, Any]) -> Path:
    """DataFrames as the sheets of one Excel workbook (openpyxl), atomically.

    ``sheets`` maps sheet names (at most 31 characters) to DataFrames, written without
    the index, in order; NaN cells are left empty.
    """
    import pandas as pd

    path = Path(path)
    with atomic_open(path, "wb") as f:
        with pd.ExcelWriter(f, engine="openpyxl") as xw:
            for name, df in sheets.items():
                pd.DataFrame(df).to_excel(xw, sheet_name=name[:31], index=False)
    return path


def to_jsonable(obj: Any) -> Any:
    """``obj`` with numpy scalars and arrays as Python numbers and lists, NaN and
    infinities as ``None``, paths as strings, tuples and sets as lists, dates as ISO text."""
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, (int, np.integer)) and not isinstance(obj, np.bool_):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, Mapping):
        return {_json_key(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, (set, frozenset)):
        return [to_jsonable(v) for v in sorted(obj, key=repr)]
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if isinstance(obj, (_dt.datetime, _dt.date, _dt.time)):
        return obj.isoformat()
    if isinstance(obj, np.generic):
        return to_jsonable(obj.item())
    if hasattr(obj, "model_dump"):              # pydantic models
        return to_jsonable(obj.model_dump(mode="json"))
    raise TypeError(f"cannot write a {type(obj).__name__} to JSON: {obj!r}")


def _json_key(k: Any) -> str:
    if isinstance(k, str):
        return k
    if isinstance(k, os.PathLike):
        return os.fspath(k)
    v = to_jsonable(k)
    return v if isinstance(v, str) else json.dumps(v)


def _dumps(obj: Any, indent: int | None = 2) -> str:
    return json.dumps(to_jsonable(obj), indent=indent, allow_nan=False, ensure_ascii=False)


def write_json(path: PathLike, obj: Any) -> Path:
    """``obj`` as JSON (``indent=2``, UTF-8, trailing newline), atomically; see
    :func:`to_jsonable` for what is converted (NaN becomes ``null``)."""
    text = _dumps(obj) + "\n"
    path = Path(path)
    with atomic_open(path, "w") as f:
        f.write(text)
    return path


def read_run(results_dir: PathLike) -> dict[str, Any]:
    """The run record (``run.json``) of a results directory written by ``screwerr run``."""
    d = Path(results_dir)
    f = d / "run.json"
    expected = "expected the output of 'screwerr run'"
    try:
        text = f.read_text(encoding="utf-8")
    except (FileNotFoundError, NotADirectoryError, IsADirectoryError):
        raise InputError(f"results directory '{d}' has no run.json; {expected}") from None
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"results directory '{d}': cannot read run.json ({e}); "
                         f"{expected}") from None
    try:
        rec = json.loads(text)
    except ValueError as e:
        raise InputError(f"results directory '{d}' has a broken run.json ({e}); "
                         f"{expected}") from None
    if not isinstance(rec, dict):
        raise InputError(f"results directory '{d}' has a broken run.json (a JSON "
                         f"{type(rec).__name__}, not an object); {expected}")
    return rec
