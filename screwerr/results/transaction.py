"""The results directory as one unit: a run is staged, then swapped in whole.

SPEC.md, "The directory is one unit". :class:`ResultsDir` is the only code that touches
an output directory:

- :meth:`ResultsDir.open` refuses ``''``, ``/``, the home directory, a path that is a
  file, and a non-empty directory without a screwerr manifest (``run.json`` or
  ``sweep.json`` with a ``manifest``); a screwerr directory that holds files its manifest
  does not list (a user's own ``summary.csv``) is refused too, naming them.
- It takes a lock, ``.<name>.lock`` beside the directory: an ``flock`` held while the run
  lives, so the kernel releases it when the process dies (even by SIGKILL); the file
  holds pid, host and start time, which a second run reports (exit 2).
- The run writes into a staging directory ``.<name>.staging-<hex>`` beside the target.
  :meth:`commit` writes the manifest (size and sha256 of every file) into the record,
  writes the record last, and swaps the staging directory in: with ``renameat2
  (RENAME_EXCHANGE)`` where the kernel has it (one atomic step), else by two renames with
  the previous results parked as ``.<name>.old-<hex>`` (restored by the next run if a
  crash lands between the two). Files of the previous run are thereby gone.
- :meth:`abort` (any exception, Ctrl-C, SIGTERM) deletes the staging directory; staging
  and parked directories of killed runs are removed by the next run that takes the lock.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import errno
import fcntl
import hashlib
import json
import os
import re
import secrets
import shutil
import socket
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from screwerr.errors import InputError
from screwerr.results.writers import _TEMP_RE, _fsync_dir   # the atomic writers' own

MANIFEST_FILES = ("run.json", "sweep.json")
_STAGING = ".staging-"
_OLD = ".old-"


# results directories this process has committed (the CLI's interrupt message says so)
COMMITTED: list[Path] = []


class OutputError(InputError):
    """The output directory cannot be used (refused path, locked, foreign files)."""


def _hidden(target: Path, kind: str) -> str:
    return f".{target.name}{kind}"


def file_digest(path: Path) -> dict[str, Any]:
    """``{"size": bytes, "sha256": hex}`` of a file."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(1 << 20):
            h.update(chunk)
    return {"size": path.stat().st_size, "sha256": h.hexdigest()}


def read_manifest(directory: Path) -> tuple[str, dict[str, dict]] | None:
    """``(manifest file name, {relative path: {"size", "sha256"}})`` of a screwerr
    results directory, or None when it has no readable screwerr manifest."""
    for name in MANIFEST_FILES:
        f = directory / name
        if not f.is_file():
            continue
        try:
            rec = json.loads(f.read_text(encoding="utf-8"))
        except (OSError, ValueError, UnicodeDecodeError):
            continue
        if isinstance(rec, dict) and isinstance(rec.get("manifest"), dict):
            return name, rec["manifest"]
        if isinstance(rec, dict) and "screwerr_version" in rec:     # before manifests
            return name, {}
    return None


def _listed(manifest: dict[str, dict]) -> set[str]:
    """Every path a manifest covers: its files and the folders above them."""
    out = set()
    for rel in manifest:
        p = Path(rel)
        out.add(p.as_posix())
        out.update(q.as_posix() for q in p.parents if q != Path("."))
    return out


def _foreign_files(directory: Path, manifest_name: str, manifest: dict) -> list[str]:
    """Files under ``directory`` that neither the manifest nor screwerr's own leftovers
    account for (the user's files)."""
    listed = _listed(manifest) | {manifest_name}
    old_style = not manifest                     # a run.json of before the manifest
    foreign = []
    for root, dirs, files in os.walk(directory):
        rel_root = Path(root).relative_to(directory)
        for name in files:
            rel = (rel_root / name).as_posix()
            if rel in listed or _TEMP_RE.match(name) or (
                    old_style and _written_by_old_screwerr(rel)):
                continue
            foreign.append(rel)
    return sorted(foreign)


def _written_by_old_screwerr(rel: str) -> bool:
    """Names the runs before manifests wrote (their run.json listed no sizes)."""
    name = Path(rel).name
    return name.endswith((".parquet", ".csv", ".json", ".xlsx", ".png"))


def check_target(target: str | os.PathLike, *, contents: bool = True) -> None:
    """Refuse an output path that must not be used (see the module docstring);
    ``contents=False`` checks the path alone, not the files of an existing directory."""
    text = os.fspath(target)
    target = Path(target)
    if text.strip() == "":
        raise OutputError(f"the output directory {text!r} is an empty or blank path; "
                          "expected a directory such as results/NAME (--out, output.dir "
                          "or the config's name:)")
    _check_name(target)
    resolved = target.expanduser().resolve()
    special = {Path(resolved.anchor): "the root directory", Path.home().resolve():
               "the home directory"}
    with contextlib.suppress(OSError):
        special.setdefault(Path.cwd().resolve(), "the current directory")
    if resolved in special:
        raise OutputError(f"refusing to write results into '{text}' ({resolved}): it is "
                          f"{special[resolved]}, and a run replaces its output directory "
                          f"whole; expected a directory of its own such as results/NAME")
    if resolved.exists() and not resolved.is_dir():
        raise OutputError(f"the output directory '{text}' exists and is not a directory; "
                          "expected a directory (or a path that does not exist yet)")
    for above in resolved.parents:
        if read_manifest(above) is not None:
            raise OutputError(
                f"the output directory '{text}' lies inside the results directory "
                f"'{above}' of another run (or sweep), which is one unit that its own run "
                f"replaces; expected a directory outside it")
    if contents and resolved.is_dir():
        found = read_manifest(resolved)
        entries = [e for e in os.listdir(resolved)]
        if found is None and entries:
            raise OutputError(
                f"the output directory '{text}' is not empty and holds no screwerr "
                f"results (no run.json or sweep.json manifest); refusing to overwrite "
                f"{len(entries)} entr{'y' if len(entries) == 1 else 'ies'} such as "
                f"'{sorted(entries)[0]}'. Choose another --out or empty it")
        if found is not None:
            foreign = _foreign_files(resolved, *found)
            if foreign:
                more = f" and {len(foreign) - 3} more" if len(foreign) > 3 else ""
                raise OutputError(
                    f"the results directory '{text}' holds files screwerr did not write: "
                    f"{', '.join(foreign[:3])}{more}; a new run replaces the whole "
                    f"directory, so move them elsewhere first (or choose another --out)")
            changed = changed_files(resolved, found[1])
            if changed:
                raise OutputError(
                    f"the results directory '{text}' holds files changed since screwerr "
                    f"wrote them: {', '.join(changed[:3])}"
                    f"{' and more' if len(changed) > 3 else ''} (their size or sha256 is "
                    f"not the manifest's); a new run would overwrite them, so move them "
                    f"elsewhere first (or choose another --out)")


# files up to this size are checked against their sha256 before a run replaces them;
# larger ones (clouds of GB) by their size alone
_HASH_CHECK_BYTES = 64 << 20


def changed_files(directory: Path, manifest: dict[str, dict]) -> list[str]:
    """Files a manifest lists whose size (and, up to 64 MiB, sha256) differs now; a
    listed file that is missing counts as changed only in :func:`missing_files`."""
    out = []
    for rel, entry in manifest.items():
        p = directory / rel
        try:
            size = p.stat().st_size
        except OSError:
            continue
        if size != entry.get("size") or (
                size <= _HASH_CHECK_BYTES and file_digest(p)["sha256"] != entry.get("sha256")):
            out.append(rel)
    return sorted(out)


def missing_files(directory: Path) -> list[str]:
    """Files the manifest of ``directory`` lists that are missing or changed in size."""
    found = read_manifest(directory)
    if found is None:
        return []
    out = []
    for rel, entry in found[1].items():
        p = directory / rel
        if not p.is_file() or p.stat().st_size != entry.get("size"):
            out.append(rel)
    return sorted(out)


_NAME_MAX = 200                 # bytes of the last path part (255, less our prefixes)
_INVISIBLE = {chr(c) for c in (*range(0x200B, 0x2010), *range(0x202A, 0x202F),
                               *range(0x2066, 0x206A), 0xFEFF)}


def _check_name(target: Path) -> None:
    """Refuse output names that cannot be made (too long) or that would be read wrongly
    (control characters, bidi and zero-width marks)."""
    import unicodedata

    text = str(target)
    bad = [ch for ch in text if unicodedata.category(ch) == "Cc" or ch in _INVISIBLE]
    if bad:
        raise OutputError(f"the output directory {text!r} contains control or invisible "
                          f"characters ({', '.join(f'U+{ord(c):04X}' for c in bad[:3])}); "
                          f"expected printable text (set --out, output.dir or name:)")
    if len(os.fsencode(target.name)) > _NAME_MAX:
        raise OutputError(f"the output directory's name is {len(os.fsencode(target.name))} "
                          f"bytes long; expected at most {_NAME_MAX} (set a shorter "
                          f"--out, output.dir or name:)")


def add_files(directory: Path, files: list[Path]) -> None:
    """Add files screwerr wrote into a committed results directory afterwards (the PNGs
    of ``screwerr plot``) to its manifest, under the directory's lock."""
    directory = Path(directory).expanduser().resolve()
    found = read_manifest(directory)
    if found is None or not files:
        return
    name, _ = found
    rd = ResultsDir(directory)
    rd._lock()
    try:
        from screwerr.results.writers import write_json

        rec = json.loads((directory / name).read_text(encoding="utf-8"))
        manifest = dict(rec.get("manifest") or {})
        for f in files:
            f = Path(f).resolve()
            manifest[f.relative_to(directory).as_posix()] = file_digest(f)
        rec["manifest"] = dict(sorted(manifest.items()))
        rec["files"] = sorted({*rec.get("files", []),
                               *(k for k in manifest if "/" not in k)} - {name}) + [name]
        write_json(directory / name, rec)
    finally:
        rd._unlock()


def _renameat2_exchange():
    """``renameat2(AT_FDCWD, a, AT_FDCWD, b, RENAME_EXCHANGE)`` from libc, or None."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return None
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                   ctypes.c_uint]
    fn.restype = ctypes.c_int

    def exchange(a: Path, b: Path) -> bool:
        if fn(-100, os.fsencode(a), -100, os.fsencode(b), 2) == 0:
            return True
        err = ctypes.get_errno()
        if err in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP):
            return False                        # file system without exchange
        raise OSError(err, os.strerror(err), str(b))
    return exchange


_EXCHANGE = _renameat2_exchange()


class ResultsDir:
    """A locked, staged results directory (see the module docstring).

    ``with ResultsDir.open(target) as rd:`` write files under ``rd.stage``; then
    ``rd.commit(record, manifest_name)``. Leaving the block without commit aborts.
    """

    def __init__(self, target: Path):
        self.target = target
        self.parent = target.parent
        self.stage: Path | None = None
        self._lock_fd: int | None = None
        self._lock_path = self.parent / _hidden(target, ".lock")
        self.committed = False
        self._spools: list[Path] = []

    @classmethod
    def open(cls, target: str | os.PathLike) -> "ResultsDir":
        target = Path(target)
        check_target(target, contents=False)     # before anything is made
        # a symlinked directory: stage beside (and swap) the directory it points to
        target = target.expanduser().resolve()
        rd = cls(target)
        try:
            rd.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise environment_error(exc, rd.parent) from None
        rd._lock()
        try:
            check_target(target)                 # whole, under the lock
            rd._recover()
            rd.stage = rd.parent / f"{_hidden(target, _STAGING)}{secrets.token_hex(6)}"
            rd.stage.mkdir()
        except BaseException as exc:
            rd._unlock()
            if isinstance(exc, OSError):
                raise environment_error(exc, rd.parent) from None
            raise
        return rd

    # -- lock ------------------------------------------------------------------------
    def _lock(self) -> None:
        while True:
            try:
                fd = os.open(self._lock_path, os.O_RDWR | os.O_CREAT, 0o666)
            except OSError as exc:
                raise environment_error(exc, self.parent) from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                holder = _read_holder(fd)
                os.close(fd)
                raise OutputError(
                    f"the results directory '{self.target}' is in use by another "
                    f"screwerr run ({holder}); wait for it to finish or choose another "
                    f"--out") from None
            # the holder before us may have removed the file as we opened it: retry
            try:
                same = os.stat(self._lock_path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        info = {"pid": os.getpid(), "host": socket.gethostname(),
                "started": datetime.now(timezone.utc).isoformat(timespec="seconds")}
        os.ftruncate(fd, 0)
        os.write(fd, json.dumps(info).encode())
        self._lock_fd = fd

    def _unlock(self) -> None:
        if self._lock_fd is None:
            return
        with contextlib.suppress(OSError):
            os.unlink(self._lock_path)
        os.close(self._lock_fd)                   # releases the flock
        self._lock_fd = None

    # -- leftovers of killed runs ------------------------------------------------------
    def _recover(self) -> None:
        """Under the lock: bring back parked results a crash left between the two renames
        of a commit, and remove staging and parked directories of dead runs."""
        staging = sorted(self.parent.glob(_hidden(self.target, _STAGING) + "*"))
        parked = sorted(self.parent.glob(_hidden(self.target, _OLD) + "*"),
                        key=lambda p: p.stat().st_mtime)
        if not self.target.exists() and parked:
            os.rename(parked[-1], self.target)   # the newest complete previous results
            parked = parked[:-1]
        for d in staging + parked:
            shutil.rmtree(d, ignore_errors=True)
        if self.target.is_dir():
            from screwerr.results.writers import cleanup_temp_files

            cleanup_temp_files(self.target)       # temp files of runs before staging

    # -- end ---------------------------------------------------------------------------
    def commit(self, record: dict, manifest_name: str = "run.json") -> dict:
        """Write ``record`` (with ``manifest`` of every staged file) as the manifest file,
        swap the staged directory in and release the lock. Returns the record."""
        from screwerr.results.writers import write_json

        assert self.stage is not None
        manifest = {}
        for root, _dirs, files in os.walk(self.stage):
            for name in sorted(files):
                p = Path(root) / name
                rel = p.relative_to(self.stage).as_posix()
                if rel != manifest_name:
                    manifest[rel] = file_digest(p)
        record["manifest"] = dict(sorted(manifest.items()))
        # top-level files, and partitioned datasets (a cluster's cloud.parquet/) by name
        record["files"] = sorted({k if "/" not in k else k.split("/")[0] for k in manifest
                                  if "/" not in k or k.split("/")[0].endswith(".parquet")}
                                 ) + [manifest_name]
        write_json(self.stage / manifest_name, record)
        _fsync_dir(self.stage)
        import signal
        import threading

        blocked = {signal.SIGINT, signal.SIGTERM, signal.SIGHUP}
        main = threading.current_thread() is threading.main_thread()
        if main:                       # a signal now would leave the caller unsure
            old = signal.pthread_sigmask(signal.SIG_BLOCK, blocked)
        try:
            self._swap()
            self.committed = True
            COMMITTED.append(self.target)
            self._drop_spools()
            self._unlock()
        finally:
            if main:
                signal.pthread_sigmask(signal.SIG_SETMASK, old)
        return record

    def _swap(self) -> None:
        stage, target = self.stage, self.target
        if target.exists():
            if _EXCHANGE is not None and _EXCHANGE(stage, target):
                shutil.rmtree(stage, ignore_errors=True)   # now the previous results
            else:
                parked = self.parent / f"{_hidden(target, _OLD)}{secrets.token_hex(6)}"
                os.rename(target, parked)
                os.rename(stage, target)
                shutil.rmtree(parked, ignore_errors=True)
        else:
            os.rename(stage, target)
        _fsync_dir(self.parent)
        self.stage = None

    def spool(self, label: str) -> Path:
        """A new directory beside the target for files that other processes (the workers
        of a Dask cluster) write during the run, ``.<name>.staging-<label>-<hex>``:
        removed when this directory commits or aborts, and, as a staging leftover, by the
        next run into the target if this one is killed."""
        d = self.parent / f"{_hidden(self.target, _STAGING)}{label}-{secrets.token_hex(6)}"
        d.mkdir()
        self._spools.append(d)
        return d

    def _drop_spools(self) -> None:
        for d in self._spools:
            shutil.rmtree(d, ignore_errors=True)
        self._spools = []

    def abort(self) -> None:
        """Drop the staged files; the previous results stay as they were."""
        if self.stage is not None:
            shutil.rmtree(self.stage, ignore_errors=True)
            self.stage = None
        self._drop_spools()
        self._unlock()

    def __enter__(self) -> "ResultsDir":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if not self.committed:
            self.abort()


def _read_holder(fd: int) -> str:
    """'pid N on HOST since T' from a lock file, as far as it can be read."""
    with contextlib.suppress(OSError, ValueError):
        os.lseek(fd, 0, os.SEEK_SET)
        info = json.loads(os.read(fd, 4096) or b"{}")
        return (f"pid {info.get('pid')} on {info.get('host')} since "
                f"{info.get('started')}")
    return "pid unknown"


_ENV_ERRNOS = {errno.ENOSPC: "no space left on the device",
               errno.EDQUOT: "disk quota exceeded",
               errno.EFBIG: "file too large for the limits of this process (ulimit -f)",
               errno.EROFS: "the file system is read-only",
               errno.EACCES: "permission denied",
               errno.EPERM: "operation not permitted",
               errno.ENOTDIR: "a part of the path is a file, not a directory",
               errno.EEXIST: "a part of the path exists and is not a directory",
               errno.ENAMETOOLONG: "the path is too long"}


def _errno(exc: OSError) -> int | None:
    """The errno of an OSError; pyarrow's carry it only in the message."""
    if exc.errno is not None:
        return exc.errno
    m = re.search(r"\[Errno (\d+)\]|errno[ =:]+(\d+)", str(exc), re.IGNORECASE)
    if m:
        return int(m.group(1) or m.group(2))
    text = str(exc).lower()
    for code, words in ((errno.ENOSPC, "no space left"), (errno.EFBIG, "file too large"),
                        (errno.EROFS, "read-only file system")):
        if words in text:
            return code
    return None


def environment_error(exc: OSError, where: Path | str) -> InputError:
    """An OSError of the machine (disk full, read-only, permissions) as a user-facing
    error naming the path; the previous results are intact."""
    code = _errno(exc)
    why = _ENV_ERRNOS.get(code, exc.strerror or str(exc))
    path = exc.filename or where
    return OutputError(f"cannot write results at '{path}': {why} "
                       f"([Errno {code}]); nothing was changed in the results "
                       f"directory (the previous results, if any, are intact)")


def is_environment_error(exc: BaseException) -> bool:
    return isinstance(exc, OSError) and _errno(exc) in _ENV_ERRNOS


def free_bytes(directory: Path) -> int:
    """Free space where ``directory`` (or its nearest existing parent) lives."""
    d = Path(directory).expanduser().absolute()
    while not d.exists() and d != d.parent:
        d = d.parent
    try:
        return shutil.disk_usage(d).free
    except OSError:
        return 1 << 62


__all__ = ["ResultsDir", "OutputError", "check_target", "read_manifest", "file_digest",
           "environment_error", "is_environment_error", "free_bytes"]
