"""The error cloud: ``cloud.parquet`` (one row per sample and pose) and
``samples.parquet`` (the sampled parameters of those samples), streamed block by block.

Only the first ``plan.cloud_samples`` samples go in (SPEC.md: capped by default; ``all``
on request, refused up front when it would not fit on the disk).

On a Dask cluster with ``output.cloud.samples: all`` the workers write the cloud
themselves, one Parquet file per task, into the run's spool directory (beside the
results directory, so on the file system the workers share); at the end the client
checks that every block's file is there with the size and hash its worker reported and
moves them into ``cloud.parquet/`` and ``samples.parquet/``: partitioned datasets that
pandas, pyarrow, DuckDB and Polars read as one table with the same call as a file
(``part-<first block>.parquet``, in sample order).

With ``output.cloud.url`` (an fsspec URL: ``s3://bucket/study``, ``gs://...``,
``file:///shared/...``) the two datasets go there instead of into the results directory:
the workers upload their parts under ``<url>/.staging-<hex>/``; at the end the client
checks every part's size against its worker's report, replaces the datasets of an
earlier run at the URL, moves the parts in and writes ``<url>/_screwerr.json`` (the
parts with their sizes and sha256) last; ``run.json`` names the URL and the parts. A URL
that holds anything but an earlier screwerr cloud is refused before the run.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from screwerr.products.base import Finished, Product

# bytes per cloud row beyond the error columns (sample, pose, t_s, converged) and per
# value: the files are float64 Parquet, which compresses noise-like values very little
_ROW_BYTES = 8 + 8 + 8 + 1
_VALUE_BYTES = 8


def cloud_bytes(samples: int, n_poses: int, n_columns: int, n_params: int) -> int:
    """Estimated size on disk of cloud.parquet + samples.parquet (bytes)."""
    rows = samples * n_poses
    return rows * (_ROW_BYTES + _VALUE_BYTES * n_columns) + samples * 8 * (n_params + 1)


MARKER = "_screwerr.json"          # a cloud URL's record of its parts, written last


def partitioned(plan) -> bool:
    """Whether the workers of a cluster write the cloud (``cloud.samples: all`` with a
    scheduler)."""
    return (getattr(plan, "scheduler", None) is not None
            and plan.cfg.output.cloud.samples == "all")


def cloud_url(plan) -> str | None:
    return plan.cfg.output.cloud.url


def url_fs(url: str, where: str = "output.cloud.url"):
    """(fsspec file system, path) of ``url``; InputError naming ``where`` when its
    protocol is unknown or its package is not installed."""
    from screwerr.errors import InputError

    try:
        import fsspec

        return fsspec.core.url_to_fs(url)
    except ImportError as exc:
        raise InputError(f"{where}: {url!r} needs a package that is not installed "
                         f"({exc})") from None
    except (ValueError, OSError) as exc:
        raise InputError(f"{where}: {url!r} is not a usable fsspec URL ({exc})") from None


def check_url(plan) -> None:
    """Before anything runs: ``output.cloud.url`` needs ``samples: all`` and a Dask
    scheduler, a known protocol, and a location that is empty, missing or an earlier
    screwerr cloud (InputError naming the key)."""
    from screwerr.errors import InputError

    url = cloud_url(plan)
    if url is None:
        return
    where = f"{plan.cfg.source_path}, key 'output.cloud.url'"
    if not partitioned(plan):
        raise InputError(f"{where}: a cloud URL is written by the workers of a Dask "
                         f"cluster: it needs output.cloud.samples: all and --scheduler "
                         f"(or execution.scheduler)")
    fs, path = url_fs(url, where)
    try:
        names = fs.ls(path, detail=False) if fs.isdir(path) else []
        is_file = not names and fs.isfile(path)
    except Exception as exc:                          # unreachable store, permissions
        raise InputError(f"{where}: cannot list {url!r}: {exc}") from None
    names = {str(n).rstrip("/").rsplit("/", 1)[-1] for n in names}
    ours = {MARKER, "cloud.parquet", "samples.parquet"}
    if is_file or (names and (MARKER not in names or not names <= ours | {
            n for n in names if n.startswith(".staging-")})):
        raise InputError(f"{where}: {url!r} holds files that are not a screwerr cloud "
                         f"({', '.join(sorted(names)) or 'a file'}); expected an empty or "
                         f"new location, or one an earlier run wrote")


def cloud_spool(plan, rd, label: str) -> str | None:
    """Where the workers of a cluster put their cloud parts for ``plan``: a spool
    beside the results directory ``rd`` (:meth:`ResultsDir.spool`), or a staging prefix
    under the cloud URL; None when the client writes the cloud."""
    if not partitioned(plan):
        return None
    return url_spool(plan) if cloud_url(plan) is not None else str(rd.spool(label))


def url_spool(plan) -> str:
    """A new staging prefix under the cloud URL for the workers' parts."""
    import secrets

    url = cloud_url(plan).rstrip("/")
    fs, path = url_fs(url)
    for old in fs.glob(f"{path}/.staging-*"):         # of killed runs
        fs.rm(old, recursive=True)
    spool = f"{url}/.staging-{secrets.token_hex(6)}"
    fs.makedirs(url_fs(spool)[1], exist_ok=True)
    return spool


class Cloud(Product):
    name = "cloud"

    def __init__(self, plan) -> None:
        super().__init__(plan)
        self._cloud = self._samples = None
        self.flag_convergence = plan.parallel and plan.model != "linear"
        self.partitioned = partitioned(plan)
        self._parts: dict[int, list] = {}         # first block -> files written (client)
        self._b0 = 0
        self._local: Path | None = None            # a worker's parts before upload
        self._on_worker = False

    def _writers(self, cloud: Path, samples: Path):
        import pyarrow as pa

        from screwerr.results.writers import ParquetStreamWriter, units_from_columns

        plan = self.plan
        cols = plan.report_columns
        schema = pa.schema([("sample", pa.int64()), ("pose", pa.int64()),
                            ("t_s", pa.float64())] + [(c, pa.float64()) for c in cols]
                           + ([("converged", pa.bool_())] if self.flag_convergence else []))
        names = [p.name for p in plan.params]
        sschema = pa.schema([("sample", pa.int64())] + [(n, pa.float64()) for n in names])
        h = plan.cfg.config_hash
        self._cloud = ParquetStreamWriter(cloud, schema, config_hash=h,
                                          units=units_from_columns(schema.names))
        self._samples = ParquetStreamWriter(samples, sschema, config_hash=h,
                                            units=units_from_columns(sschema.names))

    def begin(self, stage: Path) -> None:
        if self.partitioned:
            return                                 # the workers write (on_worker)
        self._writers(stage / "cloud.parquet", stage / "samples.parquet")

    def on_worker(self, spool, b0: int) -> None:
        if not self.partitioned:
            return
        from screwerr.errors import InputError

        self._b0 = b0
        self._on_worker = True
        name = f"part-{b0:010d}.parquet"
        if cloud_url(self.plan) is not None:          # written here, then uploaded
            import tempfile

            self._local = Path(tempfile.mkdtemp(prefix="screwerr-cloud-"))
            self._writers(self._local / f"cloud-{name}", self._local / f"samples-{name}")
            return
        d = Path(spool)
        if not d.is_dir():
            raise InputError(f"the results directory's spool {d} is not visible on this "
                             f"Dask worker: with output.cloud.samples: all on a cluster, "
                             f"--out must be on a file system every worker shares (an "
                             f"absolute path)")
        self._writers(d / f"cloud-{name}", d / f"samples-{name}")

    def block(self, b, start, stop, x, vals):
        k = min(stop, self.plan.cloud_samples) - start
        if k <= 0:
            return None
        if self._cloud is not None and self.partitioned:    # a worker writes it
            self._write(start, x[:k], vals[:k])
            return None
        return (start, x[:k].copy(), vals[:k].copy())

    def task_partial(self):
        if not self.partitioned or self._cloud is None:
            return None
        from screwerr.results.transaction import file_digest

        out = []
        for w in (self._cloud, self._samples):
            w.close()
            out.append((w.path.name, file_digest(w.path)))
        self._cloud = self._samples = None
        if self._local is not None:
            import shutil

            fs, path = url_fs(self.plan.spool)
            try:
                for name, _ in out:
                    fs.put(str(self._local / name), f"{path}/{name}")
            finally:
                shutil.rmtree(self._local, ignore_errors=True)
                self._local = None
        return self._b0, out

    def merge_partial(self, partial) -> None:
        b0, files = partial
        self._parts[b0] = files

    def fold(self, part) -> None:
        self._write(*part)

    def _write(self, start, x, vals) -> None:
        S, P, C = vals.shape
        t_s = self.plan.trajectory.t_s
        data = {"sample": np.repeat(np.arange(start, start + S, dtype=np.int64), P),
                "pose": np.tile(np.arange(P, dtype=np.int64), S),
                "t_s": np.tile(t_s, S)}
        flat = vals.reshape(S * P, C)
        for j, c in enumerate(self.plan.columns):
            data[c] = flat[:, j]
        for c, v in self.plan.constant_columns.items():
            data[c] = np.tile(v, S)
        el = self.plan.elastic
        if el is not None and el.random:
            from screwerr.products.elastic_stats import elastic_columns

            for c, v in elastic_columns(el, x[:, el.mass_param]).items():
                data[c] = v.reshape(-1)
        if self.flag_convergence:
            data["converged"] = np.isfinite(flat[:, 0])
        self._cloud.write(data)
        sd = {"sample": np.arange(start, start + S, dtype=np.int64)}
        for j, p in enumerate(self.plan.params):
            sd[p.name] = x[:, j]
        self._samples.write(sd)

    def finish(self, run: Finished, stage: Path) -> dict:
        if self.partitioned:
            return self._gather(run, stage)
        self._cloud.close()
        self._samples.close()
        return {"cloud_samples": min(self.plan.cloud_samples, run.samples)}

    def _gather_url(self, run: Finished) -> dict:
        """The parts at the cloud URL: sizes checked, the datasets of an earlier run
        replaced, the parts moved in, the marker written last."""
        import json
        from datetime import datetime, timezone

        from screwerr.errors import InputError

        url = cloud_url(self.plan).rstrip("/")
        fs, root = url_fs(url)
        _, spool = url_fs(self.plan.spool)
        parts = {}
        for b0 in sorted(self._parts):
            for name, digest in self._parts[b0]:
                src = f"{spool}/{name}"
                size = fs.info(src)["size"] if fs.exists(src) else None
                if size != digest["size"]:
                    raise InputError(f"the cloud part {name} a Dask worker uploaded is "
                                     f"{'missing' if size is None else 'a different size'}"
                                     f" at {url}/{Path(spool).name}/{name}")
                kind, part = name.split("-", 1)
                parts[f"{kind}.parquet/{part}"] = (src, digest)
        if fs.exists(f"{root}/{MARKER}"):
            fs.rm(f"{root}/{MARKER}")                   # the earlier run's cloud is void
        for d in ("cloud.parquet", "samples.parquet"):
            if fs.exists(f"{root}/{d}"):
                fs.rm(f"{root}/{d}", recursive=True)
            fs.makedirs(f"{root}/{d}", exist_ok=True)
        for rel, (src, _) in parts.items():
            fs.mv(src, f"{root}/{rel}")
        fs.rm(spool, recursive=True)
        marker = {"config_hash": self.plan.cfg.config_hash, "samples": run.samples,
                  "finished": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                  "parts": {k: d for k, (_, d) in parts.items()}}
        with fs.open(f"{root}/{MARKER}", "w") as f:
            f.write(json.dumps(marker, indent=2) + "\n")
        return {"cloud_samples": min(self.plan.cloud_samples, run.samples),
                "cloud_partitions": len(self._parts),
                "cloud_url": url, "cloud_parts": marker["parts"]}

    def _gather(self, run: Finished, stage: Path) -> dict:
        """Check every task's files (size and sha256 as its worker reported them) and
        move them into the partitioned datasets of the staging directory."""
        import os

        from screwerr.errors import InputError
        from screwerr.results.transaction import file_digest

        if cloud_url(self.plan) is not None:
            return self._gather_url(run)
        spool = Path(self.plan.spool)
        for d in ("cloud.parquet", "samples.parquet"):
            (stage / d).mkdir()
        for b0 in sorted(self._parts):
            for name, digest in self._parts[b0]:
                src = spool / name
                here = file_digest(src) if src.is_file() else None
                if here != digest:
                    raise InputError(
                        f"the cloud part {name} a Dask worker wrote is "
                        f"{'missing' if here is None else 'different'} at {src}: with "
                        f"output.cloud.samples: all on a cluster, --out must be on a "
                        f"file system every worker shares")
                kind, part = name.split("-", 1)
                os.replace(src, stage / f"{kind}.parquet" / part)
        return {"cloud_samples": min(self.plan.cloud_samples, run.samples),
                "cloud_partitions": len(self._parts)}

    def abort(self) -> None:
        for w in (self._cloud, self._samples):
            if w is not None:
                w.abort()
        self._cloud = self._samples = None
        if self._local is not None:                 # a worker's parts not uploaded
            import shutil

            shutil.rmtree(self._local, ignore_errors=True)
        spool = getattr(self.plan, "spool", None)
        if cloud_url(self.plan) is not None and spool and not self._on_worker:
            try:                                    # the client: the URL's staging
                fs, path = url_fs(spool)
                fs.rm(path, recursive=True)
            except Exception:
                pass
