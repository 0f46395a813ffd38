"""Campaign rows: duplicate points keep a row each, a directory of another spec's results is refused,
and every rename in the results directory is followed by a flush of the directory."""
import os
from pathlib import Path

import pyarrow.parquet as pq
import yaml

from amb_plant.campaign import store as store_module
from amb_plant.campaign.cli import main
from amb_plant.campaign.spec import check_spec
from amb_plant.campaign.store import KEY_COLUMN, ResultStore

#: an integer key sampled over a range holding three whole numbers: six LHS samples round onto them,
#: so points repeat (the issue's "rounded LHS samples")
ROUNDED = {"catcher": ["ddcb"], "seeds": [1], "after_drop_s": 0.05,
           "sample": {"n": 6, "method": "lhs", "seed": 0, "ranges": {"amb.turns": [129, 131]}}}
SMALL = {"catcher": ["ddcb"], "seeds": [1], "after_drop_s": 0.05, "grid": {"contact.mu_dynamic": [0.05, 0.1]}}


def _spec(path: Path, spec: dict) -> Path:
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return path


def test_duplicate_points_are_drops_of_their_own_and_keep_a_row_each(tmp_path):
    """Six sampled points of which some coincide (counted from the points themselves): six task keys,
    and six rows in the store when each drop writes its row; points that differ have different keys
    (the coordinates are in the key), and the same spec gives the same keys again (a re-run finds them)."""
    campaign = check_spec(ROUNDED)
    points = [tuple(p.items()) for p in campaign.points]
    assert len(points) == 6 and len(set(points)) < 6, points
    tasks = campaign.tasks()
    keys = [t.key for t in tasks]
    assert len(set(keys)) == 6
    assert keys == [t.key for t in check_spec(ROUNDED).tasks()]
    store = ResultStore(tmp_path / "out")
    store.lock()
    try:
        for t in tasks:
            store.write_row({**dict(t.point), "final_speed_hz": 1.0, KEY_COLUMN: t.key})
        assert store.compact() == 6
    finally:
        store.unlock()
    rows = pq.read_table(tmp_path / "out" / "results.parquet").to_pylist()
    assert sorted(r["amb.turns"] for r in rows) == sorted(p[0][1] for p in points)


def test_a_directory_holding_another_specs_results_is_refused_with_one_line(tmp_path, capsys):
    """A row written by another spec's drop in DIR: `run` of this spec into DIR says so in one line and
    exits 2 before any work (no cluster, nothing compacted or written); the other spec's row is kept.
    The same spec into its own directory is not refused (nothing foreign there)."""
    other = check_spec({**SMALL, "grid": {"contact.mu_dynamic": [0.2]}}).tasks()[0]
    out = tmp_path / "out"
    store = ResultStore(out)
    store.lock()
    part = store.write_row({"contact.mu_dynamic": 0.2, KEY_COLUMN: other.key})
    store.unlock()
    before = sorted(p.name for p in out.rglob("*"))
    spec = _spec(tmp_path / "small.yaml", SMALL)
    # an unreachable scheduler: a run that is not refused fails fast (exit 3) instead of running drops
    assert main(["run", str(spec), "--out", str(out), "--scheduler", "tcp://127.0.0.1:9", "--connect-timeout", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(f"amb-campaign: --out {out} is refused: it holds 1 results that are not drops of {spec}")
    assert sorted(p.name for p in out.rglob("*")) == before
    assert part.exists() and not (out / "results.parquet").exists() and not (out / "campaign.json").exists()


def test_every_rename_in_the_store_is_followed_by_a_flush_of_its_directory(tmp_path, monkeypatch):
    """A row, a failure, a history, a JSON file and a compaction: after each os.replace the directory
    the name lives in is fsync'ed (the inode of the flushed descriptor is the directory's)."""
    calls = []
    real_replace, real_fsync = os.replace, os.fsync

    def replace(src, dst):
        real_replace(src, dst)
        calls.append(("replace", os.stat(Path(dst).parent).st_ino))

    def fsync(fd):
        real_fsync(fd)
        calls.append(("fsync", os.fstat(fd).st_ino))
    monkeypatch.setattr(store_module.os, "replace", replace)
    monkeypatch.setattr(store_module.os, "fsync", fsync)
    store = ResultStore(tmp_path / "out")
    store.lock()
    try:
        store.write_row({"x": 1.0, KEY_COLUMN: "drop-a"})
        store.write_failure("drop-b", "boom", {})
        store.write_history("drop-a", {"t": [0.0, 1.0]})
        store.write_json(store.campaign, {"keys": ["drop-a"]})
        store.compact()
    finally:
        store.unlock()
    replaces = [i for i, c in enumerate(calls) if c[0] == "replace"]
    assert len(replaces) == 5
    for i in replaces:
        assert i + 1 < len(calls) and calls[i + 1] == ("fsync", calls[i][1]), calls
