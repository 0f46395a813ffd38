"""The rosbag2-layout MCAP writer and the repair command, read back with standard readers."""
import os
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from amb_daq.bag import BagWriter, qos_profile
from amb_daq.repair import repair_bag
from amb_daq.session import RosbagsCodec

QOS_KEYS = {"history", "depth", "reliability", "durability", "deadline", "lifespan", "liveliness",
            "liveliness_lease_duration", "avoid_ros_namespace_conventions"}


def _write(bag_dir, n=3000, close=True, chunk_duration=0.05):
    c = RosbagsCodec()
    w = BagWriter(bag_dir, chunk_duration=chunk_duration, custom_data={"catcher": "ddcb"})
    w.add_topic("/daq/raw/mod1", "std_msgs/msg/Float64MultiArray", [qos_profile(depth=100)])
    w.add_topic("/daq/temperature/left_inner_race", "sensor_msgs/msg/Temperature", [qos_profile()])
    sent = []
    for k in range(n):
        t = 0.3 + k * 1e-3
        rows = np.column_stack((t + np.arange(5) * 2e-4, np.full((5, 4), float(k))))
        w.write("/daq/raw/mod1", int(round(t * 1e9)), c.multiarray(["t", "a", "b", "c", "d"], rows))
        sent.append(("/daq/raw/mod1", int(round(t * 1e9)), k))
        if k % 10 == 0:
            w.write("/daq/temperature/left_inner_race", int(round(t * 1e9)),
                    c.temperature(t, "left_inner_race", 20 + k * 1e-3, 0.0))
            sent.append(("/daq/temperature/left_inner_race", int(round(t * 1e9)), k))
    if close:
        w.close()
    else:
        w.flush()
    return w, sent


def _read(bag_dir):
    out = {}
    with AnyReader([Path(bag_dir)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        for conn, t, raw in r.messages():
            out.setdefault(conn.topic, []).append((t, r.deserialize(raw, conn.msgtype)))
        conns = {c.topic: c for c in r.connections}
    return out, conns


def test_bag_layout_metadata_and_mcap_records(tmp_path):
    bag = tmp_path / "run1"
    _, sent = _write(bag)
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    assert meta["relative_file_paths"] == ["run1_0.mcap"] and (bag / "run1_0.mcap").exists()
    assert meta["ros_distro"] == "jazzy" and meta["custom_data"]["catcher"] == "ddcb"
    assert meta["compression_format"] == "" and meta["compression_mode"] == ""
    for tm in meta["topics_with_message_count"]:
        q = tm["topic_metadata"]["offered_qos_profiles"]
        assert isinstance(q, list) and set(q[0]) == QOS_KEYS
        assert tm["topic_metadata"]["type_description_hash"].startswith("RIHS01_")
        assert tm["topic_metadata"]["serialization_format"] == "cdr"
    read, conns = _read(bag)
    assert {t: len(v) for t, v in read.items()} == {
        tm["topic_metadata"]["name"]: tm["message_count"] for tm in meta["topics_with_message_count"]}
    assert meta["message_count"] == len(sent)
    assert meta["starting_time"]["nanoseconds_since_epoch"] == min(s[1] for s in sent)
    assert meta["duration"]["nanoseconds"] == max(s[1] for s in sent) - min(s[1] for s in sent)
    raws = read["/daq/raw/mod1"]
    assert [int(m.data[1]) for _, m in raws] == list(range(3000))       # values survive
    with open(bag / "run1_0.mcap", "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
        assert header.profile == "ros2"
        for ch in summary.channels.values():
            assert ch.message_encoding == "cdr"
            assert set(yaml.safe_load(ch.metadata["offered_qos_profiles"])[0]) == QOS_KEYS
            assert ch.metadata["topic_type_hash"].startswith("RIHS01_")
        for s in summary.schemas.values():
            assert s.encoding == "ros2msg" and "/msg/" in s.name
        temp = [s for s in summary.schemas.values() if s.name == "sensor_msgs/msg/Temperature"][0]
        assert b"MSG: std_msgs/Header" in temp.data and b"MSG: builtin_interfaces/Time" in temp.data
        assert summary.statistics.chunk_count > 10                          # chunked
        assert all(ci.compression == "zstd" for ci in summary.chunk_indexes)
        recs = {m.name: m.metadata for m in reader.iter_metadata()}
        assert "serialized_metadata" in recs["rosbag2"]
        inner = yaml.safe_load(recs["rosbag2"]["serialized_metadata"])
        assert inner["version"] == 9 and inner["message_count"] == len(sent)
    # mcap-ros2-support decodes it too
    from mcap_ros2.reader import read_ros2_messages
    n = sum(1 for _ in read_ros2_messages(str(bag / "run1_0.mcap")))
    assert n == len(sent)


def test_repair_recovers_every_complete_chunk_at_any_truncation(tmp_path):
    bag = tmp_path / "ref"
    w, sent = _write(bag, n=600, close=False, chunk_duration=0.05)
    full = (bag / "ref_0.mcap").read_bytes()
    w.abandon()
    size = len(full)
    rng = np.random.default_rng(0)
    cuts = sorted(set([size, size - 1, size - 100] + list(rng.integers(2000, size, 12))))
    for cut in cuts:
        d = tmp_path / f"cut{cut}"
        d.mkdir()
        (d / f"cut{cut}_0.mcap").write_bytes(full[:cut])
        rep = repair_bag(d)
        read, _ = _read(d)
        got = sum(len(v) for v in read.values())
        assert got == rep.message_count
        # at most the chunk being written is lost: every chunk ends <= cut, chunks hold 50 ms
        lost_ms = (len(sent) - got)
        assert lost_ms <= (size - cut) / size * len(sent) + 60, (cut, got)
        meta = yaml.safe_load((d / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        assert meta["message_count"] == got
        assert meta["custom_data"]["catcher"] == "ddcb" and meta["custom_data"]["repaired"] == "true"
        # the repaired prefix is exactly the first messages (nothing reordered or invented)
        ks = [int(m.data[1]) for _, m in read.get("/daq/raw/mod1", [])]
        assert ks == list(range(len(ks)))


def test_repair_of_a_complete_bag_only_rewrites_metadata(tmp_path):
    bag = tmp_path / "ok"
    _write(bag, n=100)
    before = (bag / "ok_0.mcap").read_bytes()
    os.remove(bag / "metadata.yaml")
    rep = repair_bag(bag)
    assert rep.was_complete and rep.message_count == 110
    assert (bag / "ok_0.mcap").read_bytes() == before
    read, _ = _read(bag)
    assert sum(len(v) for v in read.values()) == 110


def test_bag_directory_that_cannot_be_written_is_a_clear_error(tmp_path):
    from amb_daq.bag import BagError
    f = tmp_path / "afile"
    f.write_text("x")
    with pytest.raises(BagError, match="cannot create bag directory"):
        BagWriter(f / "sub")                       # a file where the directory should be
    (tmp_path / "exists").mkdir()
    with pytest.raises(BagError, match="already exists"):
        BagWriter(tmp_path / "exists")             # never overwrite a bag


def _file_order(path):
    """[(topic, log_time, publish_time)] in file order, by the mcap library's reader."""
    with open(path, "rb") as f:
        return [(ch.topic, m.log_time, m.publish_time)
                for _s, ch, m in make_reader(f).iter_messages(log_time_order=False)]


def test_messages_reach_the_file_in_log_time_order(tmp_path):
    """The recorder's input order at a batch boundary (a truth batch stamped with its last row,
    then the DAQ frames cut from it, which end earlier) and a late event (30 ms of sim time after
    the samples of its instant): the file is in log-time order and every message keeps its time.
    Without the writer's reorder hold the frames and the event land out of order (the demo bags'
    1,854 and 3,504 messages of issue 12)."""
    c = RosbagsCodec()
    w = BagWriter(tmp_path / "ordered", chunk_duration=0.01)
    for topic, ty in (("/amb/truth/signals", "std_msgs/msg/Float64MultiArray"),
                      ("/daq/raw/mod1", "std_msgs/msg/Float64MultiArray"), ("/amb/events", "std_msgs/msg/String")):
        w.add_topic(topic, ty, [qos_profile()])
    S = c.ts.types["std_msgs/msg/String"]
    sent = []
    for k in range(200):                                   # 1 ms batches, 0.1 .. 0.3 s
        t_last = int(round((0.1 + (k + 1) * 1e-3) * 1e9))
        batch = c.multiarray(["t", "a"], np.array([[t_last * 1e-9, 0.0]]))
        w.write("/amb/truth/signals", t_last, batch)
        sent.append(("/amb/truth/signals", t_last))
        for j in (4, 2):                                   # frames ending 0.4 and 0.2 ms earlier
            tf = t_last - j * 100_000
            w.write("/daq/raw/mod1", tf, batch)
            sent.append(("/daq/raw/mod1", tf))
        if k == 100:                                       # an event of t = 0.171 s, 30 ms late
            te = int(round(0.171 * 1e9))
            w.write("/amb/events", te, bytes(c.ts.serialize_cdr(S(data="{}"), "std_msgs/msg/String")))
            sent.append(("/amb/events", te))
    w.close()
    got = _file_order(tmp_path / "ordered" / "ordered_0.mcap")
    times = [t for _, t, _ in got]
    assert all(b >= a for a, b in zip(times, times[1:])), "log time non-decreasing in file order"
    assert sorted((tp, t) for tp, t, _ in got) == sorted(sent), "every message, with its own log time"
    assert all(t == p for _, t, p in got)
    meta = yaml.safe_load((tmp_path / "ordered" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert "late_messages" not in meta["custom_data"]


def test_a_message_later_than_the_hold_is_logged_when_it_came_and_keeps_its_time(tmp_path):
    """A message older than the writer's hold (0.01 s here) cannot go back in the file: it is
    written at the log time of the message before it, its own time kept as publish time, and
    counted in custom_data ``late_messages``."""
    c = RosbagsCodec()
    w = BagWriter(tmp_path / "late", reorder_window=0.01)
    w.add_topic("/a", "std_msgs/msg/Float64MultiArray", [qos_profile()])
    data = c.multiarray(["t"], np.zeros((1, 1)))
    for k in range(100):
        w.write("/a", k * 1_000_000, data)
    w.write("/a", 50_000_000, data)                        # 49 ms after its time
    w.close()
    got = _file_order(tmp_path / "late" / "late_0.mcap")
    times = [t for _, t, _ in got]
    assert all(b >= a for a, b in zip(times, times[1:]))
    late = [(t, p) for _, t, p in got if t != p]
    assert len(late) == 1 and late[0][1] == 50_000_000 and late[0][0] >= 50_000_000 + 10_000_000
    meta = yaml.safe_load((tmp_path / "late" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["custom_data"]["late_messages"] == "1"


def test_a_stalled_stream_reaches_the_disk_without_closing_the_bag(tmp_path):
    """Crash safety with the reorder hold: when no message comes, the recorder writes out what it
    held (after reorder_wall_time) and closes the chunk (after chunk_wall_time), so a copy of the
    unfinished file, repaired, holds every message - what a SIGKILL would leave."""
    import shutil
    import time
    from amb_daq.bag import BagRecorder
    c = RosbagsCodec()
    rec = BagRecorder(tmp_path / "stall", chunk_duration=10.0, chunk_wall_time=0.3, reorder_window=10.0,
                      reorder_wall_time=0.3)
    rec.add_topic("/a", "std_msgs/msg/Float64MultiArray", [qos_profile()])
    for k in range(50):
        rec.write("/a", k * 1_000_000, c.multiarray(["t"], np.full((1, 1), k * 1e-3)))
    deadline = time.monotonic() + 20.0
    while True:
        copy = tmp_path / f"copy{int(time.monotonic() * 1e3)}"
        copy.mkdir()
        shutil.copy(tmp_path / "stall" / "stall_0.mcap", copy / f"{copy.name}_0.mcap")
        rep = repair_bag(copy, backup=False)
        if rep.message_count == 50 or time.monotonic() > deadline:
            break
        time.sleep(0.1)
    assert rep.message_count == 50, f"only {rep.message_count} of 50 messages reached the disk"
    assert rec.close().state == "closed"


def test_repair_of_a_complete_bag_keeps_the_custom_data_its_end_added(tmp_path):
    """The window record a recorder adds at close (custom_data of the rosbag2 record) survives a
    metadata.yaml rebuild."""
    bag = tmp_path / "end"
    w, _ = _write(bag, n=20, close=False)
    w.close(custom_data={"complete": "false", "covered_from_s": "0.301"})
    os.remove(bag / "metadata.yaml")
    assert repair_bag(bag).was_complete
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["custom_data"]["complete"] == "false" and meta["custom_data"]["catcher"] == "ddcb"


def test_no_two_amb_daq_modules_import_each_other():
    """Issue 12: amb_daq.bag and amb_daq.repair imported each other. Read from the sources (ast),
    every import of an amb_daq module, at any depth in the file."""
    import ast
    import amb_daq
    pkg = Path(amb_daq.__file__).parent
    imports = {}
    for f in pkg.glob("*.py"):
        mod = f.stem
        found = set()
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom):
                if node.level == 1 and node.module:
                    found.add(node.module.split(".")[0])
                elif node.level == 1:
                    found.update(a.name for a in node.names)
                elif node.module and node.module.startswith("amb_daq."):
                    found.add(node.module.split(".")[1])
            elif isinstance(node, ast.Import):
                found.update(a.name.split(".")[1] for a in node.names if a.name.startswith("amb_daq."))
        imports[mod] = found
    assert imports["bag"] and imports["repair"], imports
    pairs = sorted({tuple(sorted((a, b))) for a, deps in imports.items() for b in deps
                    if a != b and a in imports.get(b, ())})
    assert not pairs, f"modules importing each other: {pairs}"


def _cmd(*args):
    import subprocess
    import sys
    return subprocess.run([str(Path(sys.executable).parent / args[0]), *args[1:]], capture_output=True, text=True,
                          timeout=300)


def test_repair_of_a_renamed_bag_keeps_its_mcap_file_name(tmp_path):
    """Outside tester: `cp -r bags/<run> copy && amb-bag-repair copy` rewrote metadata.yaml to name
    copy_0.mcap, which does not exist, and the good bag no longer opened. The name must be the
    file's; rosbags (not our reader) opens the copy with every message after the repair."""
    import shutil
    _write(tmp_path / "run", n=100)
    shutil.copytree(tmp_path / "run", tmp_path / "copy")
    run = _cmd("amb-bag-repair", str(tmp_path / "copy"))
    assert run.returncode == 0, run.stderr
    info = yaml.safe_load((tmp_path / "copy" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["relative_file_paths"] == ["run_0.mcap"] and info["files"][0]["path"] == "run_0.mcap"
    read, _ = _read(tmp_path / "copy")
    assert sum(len(v) for v in read.values()) == 110


def test_a_bag_being_recorded_is_not_called_killed_nor_repaired(tmp_path):
    """Outside tester: amb-analyze of a bag still being written said 'the recorder was killed: run
    amb-bag-repair', and the repair went ahead under the live recorder (removing its disk reserve,
    leaving a .orig). With the writer open in this process, both commands (other processes) refuse
    in one line, exit 2, and touch nothing; once it closed, the bag opens as it is."""
    bag = tmp_path / "live"
    w, _ = _write(bag, n=100, close=False)
    before = sorted(p.name for p in bag.iterdir())
    for cmd in (["amb-analyze", str(bag)], ["amb-bag-repair", str(bag)]):
        run = _cmd(*cmd)
        lines = run.stderr.strip().splitlines()
        assert run.returncode == 2 and len(lines) == 1, run.stderr
        assert "is being recorded" in lines[0] and "killed" not in lines[0], lines
    assert sorted(p.name for p in bag.iterdir()) == before, "nothing created, removed or copied"
    w.close()
    assert not (bag / ".recording").exists()
    read, _ = _read(bag)
    assert sum(len(v) for v in read.values()) == 110


def test_a_killed_recorders_lock_file_does_not_block_the_repair(tmp_path):
    """A recorder killed with SIGKILL leaves .recording behind, unlocked (the kernel dropped the
    lock with the process): the bag is 'killed', and the repair removes the file."""
    import subprocess
    import sys
    bag = tmp_path / "dead"
    code = ("import sys\nfrom pathlib import Path\nsys.path.insert(0, %r)\nfrom test_bag import _write\n"
            "_write(Path(%r), n=100, close=False)\nprint('written', flush=True)\nsys.stdin.read()\n"
            % (str(Path(__file__).parent), str(bag)))
    p = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "written"
    p.kill()
    p.wait()
    assert (bag / ".recording").exists()
    run = _cmd("amb-analyze", str(bag))
    assert run.returncode == 2 and "amb-bag-repair" in run.stderr and "being recorded" not in run.stderr, run.stderr
    run = _cmd("amb-bag-repair", str(bag))
    assert run.returncode == 0, run.stderr
    assert not (bag / ".recording").exists()
