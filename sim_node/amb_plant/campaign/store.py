"""The results directory of a campaign, safe against Ctrl-C, crashes and killed workers.

    DIR/results.parquet       one row per finished drop (compacted; pyarrow)
    DIR/parts/<key>.parquet   a drop finished since the last compaction (one file, one row)
    DIR/failed/<key>.json     a drop that raised, with the error
    DIR/histories/<key>.npz   time histories (``--save-histories``)
    DIR/campaign.json         the spec as last run and the keys of all its drops
    DIR/progress.json         the running driver: pid, counts, keys in flight, dashboard
    DIR/.lock                 held (flock) by the driver while it runs

Every file is written to a temporary name in the same directory, flushed to disk and renamed
over its final name (``os.replace``, atomic on POSIX), and the directory is flushed after the
rename (so the new name survives a power loss, not only a crash): a reader sees a whole row or
none, never half of one. A finished drop is a part file before it is anything else, so a driver killed at
any instant loses at most the drops still running. :meth:`ResultStore.compact` folds the parts
into results.parquet (again by atomic rename) and only then deletes them; rows are unique by
task key (the last one written wins), so a part that survives a crash between the two steps is
not counted twice.
"""
from __future__ import annotations

import fcntl
import json
import os
import threading
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

KEY_COLUMN = "task_key"


class StoreBusy(RuntimeError):
    """Another driver holds the directory's lock."""


def _atomic_write(path: Path, write) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}-{threading.get_ident()}")
    try:
        with open(tmp, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        _fsync_directory(path.parent)
    finally:
        if tmp.exists():
            tmp.unlink()


def _fsync_directory(directory: Path) -> None:
    """Flush a directory's entries (a rename in it) to disk."""
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def table_from_rows(rows: list[dict]) -> pa.Table:
    """A table with one row per dict; columns in first-seen order; all-None columns as float64."""
    names = []
    for r in rows:
        names += [k for k in r if k not in names]
    columns = {}
    for name in names:
        values = [r.get(name) for r in rows]
        arr = pa.array(values)
        if pa.types.is_null(arr.type):
            arr = pa.array(values, type=pa.float64())
        columns[name] = arr
    return pa.table(columns)


class ResultStore:
    """One campaign directory (module docstring)."""

    def __init__(self, out_dir):
        self.dir = Path(out_dir)
        self.parts = self.dir / "parts"
        self.failed = self.dir / "failed"
        self.histories = self.dir / "histories"
        self.results = self.dir / "results.parquet"
        self.campaign = self.dir / "campaign.json"
        self.progress = self.dir / "progress.json"
        self._lock_file = None

    # -- locking ---------------------------------------------------------------------------------
    def lock(self) -> None:
        """Hold the directory for one driver; StoreBusy if another one runs on it."""
        for d in (self.dir, self.parts, self.failed):
            d.mkdir(parents=True, exist_ok=True)
        f = open(self.dir / ".lock", "a+")
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.close()
            raise StoreBusy(f"another amb-campaign run is writing to {self.dir}") from None
        self._lock_file = f

    def unlock(self) -> None:
        if self._lock_file is not None:
            self._lock_file.close()
            self._lock_file = None

    # -- writing ---------------------------------------------------------------------------------
    def write_row(self, row: dict) -> Path:
        """One finished drop as its own part file (atomic); clears an earlier failure of it."""
        key = row[KEY_COLUMN]
        path = self.parts / f"{key}.parquet"
        table = table_from_rows([row])
        _atomic_write(path, lambda f: pq.write_table(table, f))
        stale = self.failed / f"{key}.json"
        if stale.exists():
            stale.unlink()
        return path

    def write_failure(self, key: str, error: str, task: dict) -> None:
        self.failed.mkdir(parents=True, exist_ok=True)
        text = json.dumps({"task_key": key, "error": error, "task": task, "time": time.time()}, indent=1,
                          default=str)
        _atomic_write(self.failed / f"{key}.json", lambda f: f.write(text.encode()))

    def write_history(self, key: str, history: dict) -> Path:
        self.histories.mkdir(parents=True, exist_ok=True)
        path = self.histories / f"{key}.npz"
        _atomic_write(path, lambda f: np.savez_compressed(f, **history))
        return path

    def has_history(self, key: str) -> bool:
        return (self.histories / f"{key}.npz").exists()

    def write_json(self, path: Path, obj) -> None:
        text = json.dumps(obj, indent=1, default=str)
        _atomic_write(path, lambda f: f.write(text.encode()))

    # -- reading ---------------------------------------------------------------------------------
    def _part_files(self):
        """Part files, oldest first (a part compacted away meanwhile is left out)."""
        found = []
        for p in self.parts.glob("drop-*.parquet") if self.parts.exists() else ():
            try:
                found.append((p.stat().st_mtime, p))
            except FileNotFoundError:
                continue
        return [p for _, p in sorted(found)]

    @staticmethod
    def _read_part(path):
        try:
            return pq.read_table(path)
        except FileNotFoundError:      # compacted by the driver while a status reader looked
            return None

    def read_table(self) -> pa.Table | None:
        """All finished rows (results.parquet and parts), unique by task key, or None."""
        tables = []
        if self.results.exists():
            tables.append(pq.read_table(self.results))
        tables += [t for t in map(self._read_part, self._part_files()) if t is not None]
        if not tables:
            return None
        table = pa.concat_tables(tables, promote_options="permissive")
        keys = table.column(KEY_COLUMN).to_pylist()
        last = {k: i for i, k in enumerate(keys)}          # the last written row of each key
        keep = sorted(last.values())
        return table.take(pa.array(keep, type=pa.int64())) if len(keep) != len(keys) else table

    def finished_keys(self) -> set:
        keys = set()
        if self.results.exists():
            keys |= set(pq.read_table(self.results, columns=[KEY_COLUMN]).column(KEY_COLUMN).to_pylist())
        keys |= {p.stem for p in self._part_files()}
        return keys

    def failed_keys(self) -> dict:
        """{key: error text} of drops that failed and have no row since."""
        if not self.failed.exists():
            return {}
        out = {}
        for p in sorted(self.failed.glob("drop-*.json")):
            try:
                out[p.stem] = json.loads(p.read_text()).get("error", "")
            except (OSError, ValueError):
                out[p.stem] = "(unreadable failure record)"
        return out

    def compact(self) -> int:
        """Fold the part files into results.parquet; returns the number of rows."""
        parts = self._part_files()
        table = self.read_table()
        if table is None:
            return 0
        if parts or not self.results.exists():
            _atomic_write(self.results, lambda f: pq.write_table(table, f))
            for p in parts:
                p.unlink(missing_ok=True)
        return table.num_rows
