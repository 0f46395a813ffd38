"""Bad input of the command-line tools, run as the user runs them (issue 19, items 15-18): one line
on stderr naming the parameter and the value (and the accepted range or what to do), exit 2 (3
where amb-campaign documents it for an engine it cannot reach), no traceback, and no file created,
copied or changed - the check comes before any work.

The bags are made here without ROS: a closed MCAP written by the ``mcap`` library (what a reader
opens), the same file cut before its footer (what a killed recorder leaves), a text file named
like a bag's MCAP. The campaign directory holds rows written with ResultStore, as
test_campaign_report.py does.
"""
from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from mcap.writer import Writer

from amb_plant.campaign.store import ResultStore

BIN = Path(sys.executable).parent
WALL_S = 300          # generous: the machine is shared; nothing here waits on a timer


def _closed_bag(d: Path, metadata: str | None = "valid") -> Path:
    d.mkdir(parents=True)
    with open(d / f"{d.name}_0.mcap", "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="test")
        w.finish()
    if metadata == "valid":
        (d / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": {
            "version": 9, "storage_identifier": "mcap", "relative_file_paths": [f"{d.name}_0.mcap"]}}))
    elif metadata is not None:
        (d / "metadata.yaml").write_text(metadata)
    return d


def _killed_bag(d: Path) -> Path:
    """A closed MCAP cut before its summary and footer, and no metadata.yaml (a killed recorder)."""
    _closed_bag(d, metadata=None)
    mcap = d / f"{d.name}_0.mcap"
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])
    return d


def _not_mcap(d: Path) -> Path:
    d.mkdir(parents=True)
    (d / f"{d.name}_0.mcap").write_text("this is a text file, not a recording\n")
    return d


def _campaign(d: Path) -> Path:
    store = ResultStore(d)
    store.lock()
    for mu in (0.05, 0.1):
        for speed in (100.0, 200.0):
            for cb in ("ddcb", "sdcb"):
                store.write_row({"contact.mu_dynamic": mu, "rotor.spin_speed_hz": speed, "cb": cb, "seed": 0,
                                 "peak_contact_force_left_N": 1000.0 * mu, "whirl_class_left": "bouncing",
                                 "code_version": "test", "task_key": f"drop-{mu}-{speed}-{cb}"})
    store.compact()
    store.unlock()
    store.write_json(store.campaign, {"coordinates": ["contact.mu_dynamic", "rotor.spin_speed_hz"]})
    return d


def _spec(path: Path) -> Path:
    path.write_text(yaml.safe_dump({"catcher": ["ddcb"], "seeds": [0], "after_drop_s": 0.01}))
    return path


def _closed_port() -> int:
    """A local TCP port nobody listens on (bound, then closed: connections are refused)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _tree(root: Path) -> dict:
    """Every path under root; files with their size and modification time (what a command could
    change). A directory's own mtime is left out: a write check may create and remove a file in it."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames:
            out[str((Path(dirpath) / name).relative_to(root))] = "dir"
        for name in filenames:
            p = Path(dirpath) / name
            st = p.lstat()
            out[str(p.relative_to(root))] = (st.st_size, st.st_mtime_ns)
    return out


#: (id, fixtures to make under tmp, command, exit code, words the line must carry). One case per
#: check (each command costs seconds of start-up); the path checks' variants are in
#: test_output_path_checks below.
CASES = [
    ("demo-bags-proc", {}, ["amb-bench", "demo", "--bags", "/proc/nope"], 2, ["--bags", "/proc/nope"]),
    ("drop-seed-negative", {}, ["amb-drop", "--seed", "-5"], 2, ["--seed", "-5", ">= 0"]),
    ("drop-rtol-nan", {}, ["amb-drop", "--rtol", "nan"], 2, ["--rtol", "nan", "accepted (1e-13, 0.01]"]),
    ("drop-json-proc", {}, ["amb-drop", "--json", "/proc/x/s.json"], 2, ["--json", "/proc/x/s.json"]),
    ("drop-ensemble-zero", {}, ["amb-drop", "--ensemble", "0"], 2, ["--ensemble", "0", ">= 1"]),
    ("drop-sensitivity-alone", {}, ["amb-drop", "--ensemble", "2", "--sensitivity"], 2,
     ["--sensitivity", "--report"]),
    ("drop-report-without-ensemble", {}, ["amb-drop", "--report", "{tmp}/r.md"], 2, ["--report", "--ensemble"]),
    ("analyze-typo", {"good": "bags/good"}, ["amb-analyze", "{tmp}/bags/typo"], 2, ["bag", "typo", "does not exist"]),
    ("analyze-compare-typo", {"good": "bags/good"},
     ["amb-analyze", "{tmp}/bags/good", "--compare", "{tmp}/bags/typo"], 2, ["--compare", "typo", "does not exist"]),
    ("analyze-corrupt-metadata", {"corrupt": "bags/corrupt"}, ["amb-analyze", "{tmp}/bags/corrupt"], 2,
     ["metadata.yaml", "amb-bag-repair"]),
    ("analyze-killed", {"killed": "bags/killed"}, ["amb-analyze", "{tmp}/bags/killed"], 2,
     ["killed", "amb-bag-repair {tmp}/bags/killed"]),
    ("campaign-scheduler-nonsense", {"spec": "s.yaml"},
     ["amb-campaign", "run", "{tmp}/s.yaml", "--out", "{tmp}/runs/c", "--scheduler", "nonsense"], 3,
     ["--scheduler", "nonsense", "tcp://HOST:PORT"]),
    ("campaign-scheduler-unreachable", {"spec": "s.yaml"},
     ["amb-campaign", "run", "{tmp}/s.yaml", "--out", "{tmp}/runs/c", "--scheduler", "tcp://127.0.0.1:{port}",
      "--connect-timeout", "2"], 3, ["tcp://127.0.0.1:{port}", "cannot reach"]),
    ("campaign-connect-timeout-inf", {"spec": "s.yaml"},
     ["amb-campaign", "run", "{tmp}/s.yaml", "--out", "{tmp}/runs/c", "--connect-timeout", "inf"], 2,
     ["--connect-timeout", "'inf'", "(0, inf)"]),
    ("campaign-workers-zero", {"spec": "s.yaml"},
     ["amb-campaign", "run", "{tmp}/s.yaml", "--out", "{tmp}/runs/c", "--workers", "0"], 2,
     ["--workers", "'0'", "[1, inf)"]),
    ("campaign-report-out-proc", {"campaign": "c"}, ["amb-campaign", "report", "{tmp}/c", "--out", "/proc/x"], 2,
     ["--out", "/proc/x"]),
    ("campaign-report-whirl-keys", {"campaign": "c"},
     ["amb-campaign", "report", "{tmp}/c", "--whirl-keys", "foo", "bar"], 2, ["--whirl-keys", "'foo'", "varied"]),
    ("repair-not-mcap", {"notmcap": "bags/text"}, ["amb-bag-repair", "{tmp}/bags/text"], 2,
     ["text_0.mcap", "not an MCAP file"]),
    ("repair-nonexistent", {}, ["amb-bag-repair", "/nonexistent"], 2, ["/nonexistent", "does not exist"]),
]

MAKERS = {"good": _closed_bag, "corrupt": lambda d: _closed_bag(d, metadata="rosbag2_bagfile_information: [\n"),
          "killed": _killed_bag, "notmcap": _not_mcap, "campaign": _campaign, "spec": _spec,
          "dir": lambda d: d.mkdir()}


@pytest.mark.parametrize("name,fixtures,cmd,code,words", CASES, ids=[c[0] for c in CASES])
def test_bad_input_is_one_line_and_exit_code_before_any_work(tmp_path, name, fixtures, cmd, code, words):
    for kind, rel in fixtures.items():
        MAKERS[kind](tmp_path / rel)
    fill = {"tmp": str(tmp_path), "port": str(_closed_port())}
    args = [a.format(**fill) for a in cmd]
    before = _tree(tmp_path)
    run = subprocess.run([str(BIN / args[0]), *args[1:]], capture_output=True, text=True, timeout=WALL_S,
                         cwd=tmp_path)
    lines = [line for line in run.stderr.splitlines() if line.strip()]
    assert run.returncode == code, run.stderr[-3000:]
    assert len(lines) == 1, run.stderr[-3000:]
    assert "Traceback" not in run.stderr and lines[0].startswith(args[0]), lines
    for w in words:
        assert w.format(**fill) in lines[0], (w, lines[0])
    assert _tree(tmp_path) == before, "the refused command created or changed files"


def test_output_path_checks(tmp_path):
    """amb_params.paths.unwritable, the check every tool's output option goes through: a missing
    path under a writable directory is fine and nothing is created; a directory for a file, a file
    for a directory, a path under a file, and /proc (where root may pass os.access) are refused."""
    from amb_params.paths import unwritable
    (tmp_path / "d").mkdir()
    (tmp_path / "f").write_text("x")
    assert unwritable(tmp_path / "new" / "deeper" / "s.json") is None
    assert unwritable(tmp_path / "new", kind="dir") is None
    assert unwritable(tmp_path / "f") is None and unwritable(tmp_path / "d", kind="dir") is None
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d", "f"], "the check created something"
    assert "is a directory" in unwritable(tmp_path / "d")
    assert "not a directory" in unwritable(tmp_path / "f", kind="dir")
    assert "not a directory" in unwritable(tmp_path / "f" / "s.json")
    assert "not writable" in unwritable("/proc/x/s.json")
    assert "not writable" in unwritable("/proc/nope", kind="dir")
