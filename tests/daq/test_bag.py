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
