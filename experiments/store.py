"""A content-addressed store of computed results (library trajectories), safe under concurrent
jobs on one machine or on the nodes of a cluster that share a filesystem.

An *entry* is a dict of numpy arrays (one receding-horizon trajectory: its states, controls and
kept local models) filed under a *key*: the SHA-256 of the canonical JSON of everything it
depends on (the system's parameters, the solver's and the receding horizon's settings, the
task's start and target, the code's result version; :func:`key_of`). The same spec always
gives the same key, in any process, so any run reuses what any earlier run computed.

Layout under the store's root::

    objects/<k[:2]>/<k>.npz    the arrays (numpy's npz, uncompressed)
    objects/<k[:2]>/<k>.json   the spec, the npz's SHA-256 and size, who wrote it, when
    locks/<k[:2]>/<k>.lock     an OS lock while an entry is being computed

**What is finished.** An entry is finished when its ``.json`` exists. Both files are written to
a temporary name in the same directory, flushed to disk (``fsync``) and renamed into place
(``os.replace``, atomic on POSIX filesystems, NFS included), the ``.npz`` first, the ``.json``
last; so a writer killed at any moment (SIGKILL included) leaves either a finished entry or
stray ``.tmp`` files and an ``.npz`` without its ``.json``, which no reader takes as finished
(:meth:`TrajectoryStore.verify` lists them; :meth:`TrajectoryStore.prune` removes them).
Readers check the ``.npz`` against the size recorded in the ``.json``; :meth:`verify` checks
the hash too.

**Nothing computed twice.** :meth:`TrajectoryStore.compute` takes an entry's lock before
computing it and reads the store again once it holds the lock: a job that finds another
computing the same entry waits for it and then reads its result. The locks are
:class:`filelock.FileLock` (``fcntl.flock``), which the kernel releases when the holder dies,
so a killed job's entries are taken over by the next job that needs them, never waited on
forever. Across the nodes of a cluster this relies on the shared filesystem's locks being
coherent between clients: NFSv4 (Linux emulates ``flock`` with NFS byte-range locks), Lustre
mounted with ``-o flock``, GPFS/Spectrum Scale, BeeGFS all provide it; NFSv3 without
``lockd`` and Lustre's default ``localflock`` do not (entries are then still never read half
written, but two nodes may compute the same entry).
"""

from __future__ import annotations

import contextlib
import dataclasses
import enum
import hashlib
import io
import json
import logging
import math
import os
import socket
import time
import uuid
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from filelock import FileLock

log = logging.getLogger(__name__)

#: Bump when a change of the code changes the numbers an entry holds for the same spec.
#: 3: a batch-invariant nose, the model cache shifting problem by problem and keeping its own
#: copy of the nominal (docs/design.md §5, "Task seeds")
RESULT_VERSION = 3

Arrays = dict[str, np.ndarray]


def canonical(obj: Any) -> Any:
    """``obj`` as plain JSON data that is the same for equal values in any process: dataclasses
    as dicts, enums by value, arrays and tensors as nested lists, floats exactly (``repr``
    round-trips a float64; non-finite ones as strings), dict keys sorted by :func:`json.dumps`.
    """
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: canonical(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, enum.Enum):
        return canonical(obj.value)
    if hasattr(obj, "detach") and hasattr(obj, "cpu"):  # a torch tensor, without importing torch
        obj = obj.detach().cpu().numpy()
    if isinstance(obj, np.ndarray):
        return {"dtype": str(obj.dtype), "shape": list(obj.shape),
                "data": [canonical(v) for v in obj.reshape(-1).tolist()]}
    if isinstance(obj, np.generic):
        return canonical(obj.item())
    if isinstance(obj, bool) or obj is None or isinstance(obj, (int, str)):
        return obj
    if isinstance(obj, float):
        return repr(obj) if not math.isfinite(obj) else float(repr(obj))
    if isinstance(obj, dict):
        return {str(k): canonical(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [canonical(v) for v in obj]
    raise TypeError(f"cannot key a {type(obj).__name__}: {obj!r}")


def key_of(spec: Any) -> str:
    """The entry key of ``spec`` (anything :func:`canonical` takes): a 64-digit SHA-256."""
    text = json.dumps({"result_version": RESULT_VERSION, "spec": canonical(spec)},
                      sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def _fsync_replace(tmp: Path, path: Path) -> None:
    with open(tmp, "rb+") as f:
        os.fsync(f.fileno())
    os.replace(tmp, path)
    with contextlib.suppress(OSError):  # the rename itself, where directories can be opened
        fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


@contextlib.contextmanager
def _tmp_beside(path: Path) -> Iterator[Path]:
    tmp = path.parent / f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp"
    try:
        yield tmp
    finally:
        tmp.unlink(missing_ok=True)


@dataclass(frozen=True)
class Entry:
    """A finished entry as :meth:`TrajectoryStore.entries` lists it."""

    key: str
    meta: dict[str, Any]
    path: Path

    @property
    def size(self) -> int:
        return int(self.meta.get("npz_bytes", 0))


@dataclass(frozen=True)
class Problem:
    """What :meth:`TrajectoryStore.verify` found wrong with one key."""

    key: str
    what: str


class TrajectoryStore:
    """The store under ``root`` (created on first write).

    >>> import tempfile
    >>> s = TrajectoryStore(tempfile.mkdtemp())
    >>> k = key_of({"task": 1})
    >>> s.get(k) is None
    True
    >>> s.put(k, {"x": np.arange(3.0)}, spec={"task": 1})["x"].tolist()
    [0.0, 1.0, 2.0]
    >>> s.get(k)["x"].tolist()
    [0.0, 1.0, 2.0]
    """

    def __init__(self, root: str | os.PathLike) -> None:
        self.root = Path(root)

    # -- paths
    def _object(self, key: str, suffix: str) -> Path:
        if len(key) != 64 or any(c not in "0123456789abcdef" for c in key):
            raise ValueError(f"not a store key (64 hex digits): {key!r}")
        return self.root / "objects" / key[:2] / f"{key}{suffix}"

    def _lock(self, key: str) -> FileLock:
        path = self.root / "locks" / key[:2] / f"{key}.lock"
        path.parent.mkdir(parents=True, exist_ok=True)
        return FileLock(str(path))

    # -- one entry
    def meta(self, key: str) -> dict[str, Any] | None:
        """The finished entry's metadata, or None."""
        try:
            return json.loads(self._object(key, ".json").read_text())
        except (FileNotFoundError, json.JSONDecodeError):
            return None

    def get(self, key: str) -> Arrays | None:
        """The finished entry's arrays, or None (also for an entry whose ``.npz`` does not have
        the size its ``.json`` records: :meth:`verify` reports those)."""
        meta = self.meta(key)
        if meta is None:
            return None
        path = self._object(key, ".npz")
        try:
            if path.stat().st_size != meta["npz_bytes"]:
                return None
            with np.load(path, allow_pickle=False) as z:
                return {name: z[name] for name in z.files}
        except (OSError, ValueError, KeyError):
            return None

    def put(self, key: str, arrays: Arrays, *, spec: Any = None) -> Arrays:
        """File ``arrays`` under ``key`` (the ``.npz``, then the ``.json`` that finishes it).
        Returns the arrays."""
        npz, meta_path = self._object(key, ".npz"), self._object(key, ".json")
        npz.parent.mkdir(parents=True, exist_ok=True)
        buf = io.BytesIO()
        # np.asarray(order="C") keeps a 0-d array 0-d (np.ascontiguousarray makes it 1-d)
        np.savez(buf, **{k: np.asarray(v, order="C") for k, v in arrays.items()})
        data = buf.getvalue()
        with _tmp_beside(npz) as tmp:
            tmp.write_bytes(data)
            _fsync_replace(tmp, npz)
        meta = {"key": key, "result_version": RESULT_VERSION,
                "spec": None if spec is None else canonical(spec),
                "npz_sha256": hashlib.sha256(data).hexdigest(), "npz_bytes": len(data),
                "arrays": {k: [str(v.dtype), list(v.shape)] for k, v in arrays.items()},
                "written": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "host": socket.gethostname(),
                "pid": os.getpid()}
        with _tmp_beside(meta_path) as tmp:
            tmp.write_text(json.dumps(meta, indent=1, sort_keys=True) + "\n")
            _fsync_replace(tmp, meta_path)
        return arrays

    # -- many entries, computed at most once
    def compute(self, keys: Sequence[str], solve: Callable[[list[int]], list[Arrays]], *,
                specs: Sequence[Any] | None = None, poll: float = 0.5) -> list[Arrays]:
        """The entries ``keys``: read where finished, else computed by ``solve`` and filed.

        ``solve(rows)`` computes the entries ``[keys[i] for i in rows]`` together (one batch)
        and returns their arrays in that order. Entries another process is computing are
        waited for (their lock) and read; an entry whose computer died without finishing it
        is computed here. A key given twice is computed once. ``specs[i]`` is recorded in
        entry ``keys[i]``'s metadata.
        """
        out: dict[str, Arrays] = {}
        first: dict[str, int] = {}  # a key's first row, as keys.index would give it
        for i, k in enumerate(keys):
            first.setdefault(k, i)
        for k in keys:
            got = self.get(k)
            if got is not None:
                out[k] = got
        while missing := sorted({k for k in keys if k not in out}):
            held: dict[str, FileLock] = {}
            try:
                for k in missing:
                    lock = self._lock(k)
                    with contextlib.suppress(Exception):  # filelock.Timeout: another has it
                        lock.acquire(timeout=0)
                    if lock.is_locked:
                        held[k] = lock
                mine = []
                for k in held:  # finished by another process between our read and our lock?
                    got = self.get(k)
                    if got is None:
                        mine.append(k)
                    else:
                        out[k] = got
                if mine:
                    rows = [first[k] for k in mine]
                    arrays = solve(rows)
                    if len(arrays) != len(rows):
                        raise ValueError(f"solve returned {len(arrays)} entries for "
                                         f"{len(rows)} rows")
                    for k, i, a in zip(mine, rows, arrays, strict=True):
                        out[k] = self.put(k, a, spec=None if specs is None else specs[i])
            finally:
                for lock in held.values():
                    lock.release()
            others = [k for k in missing if k not in out]
            if others:  # being computed elsewhere: wait for one, then look at all again
                log.info("waiting for %d store entries another process is computing",
                         len(others))
                with self._lock(others[0]).acquire(poll_interval=poll):
                    pass
                for k in others:
                    got = self.get(k)
                    if got is not None:
                        out[k] = got
        return [out[k] for k in keys]

    # -- the command line's operations
    def entries(self) -> Iterator[Entry]:
        """Every finished entry (its ``.json`` present), in key order."""
        for meta_path in sorted((self.root / "objects").glob("??/*.json")):
            try:
                meta = json.loads(meta_path.read_text())
            except (OSError, json.JSONDecodeError):
                continue
            yield Entry(key=meta_path.stem, meta=meta, path=meta_path.with_suffix(".npz"))

    def _files(self) -> dict[str, list[Path]]:
        """Every file under ``objects/``, grouped by the key it belongs to."""
        groups: dict[str, list[Path]] = {}
        for path in sorted((self.root / "objects").glob("??/*")):
            key = path.name[1:65] if path.name.endswith(".tmp") else path.name.split(".")[0]
            groups.setdefault(key, []).append(path)
        return groups

    def verify(self) -> list[Problem]:
        """What is wrong in the store: entries whose ``.npz`` is missing or does not match its
        recorded hash, unreadable metadata, ``.npz`` files without metadata (an interrupted
        write: not finished), temporary files (an interrupted write, or one in progress)."""
        found: list[Problem] = []
        for key, paths in self._files().items():
            names = {p.suffix for p in paths}
            if ".tmp" in names:
                found.append(Problem(key, "temporary file (a write interrupted or in progress)"))
            if ".json" not in names:
                if ".npz" in names:
                    found.append(Problem(key, "arrays without metadata (an interrupted write: "
                                              "not finished)"))
                continue
            meta_path = self._object(key, ".json")
            try:
                meta = json.loads(meta_path.read_text())
            except (OSError, json.JSONDecodeError):
                found.append(Problem(key, "unreadable metadata"))
                continue
            npz = self._object(key, ".npz")
            if not npz.exists():
                found.append(Problem(key, "metadata without arrays"))
            elif hashlib.sha256(npz.read_bytes()).hexdigest() != meta.get("npz_sha256"):
                found.append(Problem(key, "arrays do not match their recorded hash"))
        return found

    def prune(self, *, keep: Iterable[str] | None = None,
              older_than_days: float | None = None, dry_run: bool = False) -> list[str]:
        """Remove what :meth:`verify` finds wrong, and the finished entries not in ``keep``
        (when given) or written more than ``older_than_days`` ago (when given). An entry being
        computed (its lock held) is left alone, temporary files included. The metadata goes
        first, so an entry never reads as finished while it is removed. Returns the keys of
        the entries and files removed."""
        problems: dict[str, set[str]] = {}
        for p in self.verify():
            problems.setdefault(p.key, set()).add(p.what)
        keep_set = None if keep is None else set(keep)
        now = time.time()
        removed = []
        for key, paths in self._files().items():
            meta_path = self._object(key, ".json")
            whole = key in problems and any(not w.startswith("temporary") for w in problems[key])
            if not whole and meta_path.exists():
                whole = (keep_set is not None and key not in keep_set) or (
                    older_than_days is not None
                    and now - meta_path.stat().st_mtime > older_than_days * 86400)
            drop = paths if whole else [p for p in paths if p.name.endswith(".tmp")]
            if not drop:
                continue
            lock = self._lock(key)
            try:
                lock.acquire(timeout=0)
            except Exception:  # filelock.Timeout: being computed
                continue
            try:
                if not dry_run:
                    for p in sorted(drop, key=lambda p: p.suffix != ".json"):
                        p.unlink(missing_ok=True)
                removed.append(key)
            finally:
                lock.release()
        return removed


# ---------------------------------------------------------------------- command line
#: Where the store lives unless told otherwise: beside the pipeline's outputs.
DEFAULT_ROOT = Path("outputs") / "store"


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m experiments.store {list,verify,prune} [--root DIR] ...``"""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m experiments.store",
                                 description="List, verify or prune the trajectory store.")
    ap.add_argument("--root", type=Path, default=DEFAULT_ROOT,
                    help=f"the store's directory (default: {DEFAULT_ROOT})")
    sub = ap.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="one line per finished entry: key, size, when, by whom")
    sub.add_parser("verify", help="check every entry's arrays against its recorded hash; "
                                  "exit status 1 if anything is wrong")
    pr = sub.add_parser("prune", help="remove broken entries and interrupted writes, and "
                                      "optionally old entries")
    pr.add_argument("--older-than", type=float, metavar="DAYS", default=None,
                    help="also remove finished entries written more than DAYS days ago")
    pr.add_argument("--dry-run", action="store_true", help="say what would go, remove nothing")
    args = ap.parse_args(argv)
    if args.command != "prune" and not args.root.is_dir():
        ap.error(f"no store at {args.root}")
    if args.command == "prune" and args.older_than is not None and args.older_than < 0:
        ap.error(f"--older-than must be >= 0 days, got {args.older_than}")
    store = TrajectoryStore(args.root)
    if args.command == "list":
        n = total = 0
        for e in store.entries():
            n, total = n + 1, total + e.size
            print(f"{e.key[:16]}  {e.size / 1024:9.1f} KiB  {e.meta.get('written', '?')}  "
                  f"{e.meta.get('host', '?')}")
        print(f"{n} entries, {total / 2**20:.1f} MiB in {args.root}")
        return 0
    if args.command == "verify":
        problems = store.verify()
        for p in problems:
            print(f"{p.key[:16]}  {p.what}")
        n = sum(1 for _ in store.entries())
        print(f"{n} entries, {len(problems)} problems in {args.root}")
        return 1 if problems else 0
    removed = store.prune(older_than_days=args.older_than, dry_run=args.dry_run)
    verb = "would remove" if args.dry_run else "removed"
    for k in removed:
        print(f"{verb} {k[:16]}")
    print(f"{verb} {len(removed)} entries or interrupted writes from {args.root}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
