"""What a rosbag2 (Jazzy, metadata v9) bag says about itself: QoS profiles, topic entries,
``metadata.yaml``.

Shared by the writer (:mod:`amb_daq.bag`) and the repair (:mod:`amb_daq.repair`), which both
write metadata.yaml and the ``rosbag2`` record; it imports neither of them.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import yaml

ROS_DISTRO = "jazzy"
METADATA_VERSION = 9
INFINITE = {"sec": 9223372036, "nsec": 854775807}   # RMW_DURATION_INFINITE as recorded by rosbag2
#: name of the MCAP metadata record with the run information, written first in every bag
AMB_METADATA = "amb_bench"


def qos_profile(reliability="reliable", durability="volatile", history="keep_last", depth=10):
    """One offered QoS profile as rosbag2 (metadata v9) writes it: every key present."""
    return {
        "history": history,
        "depth": int(depth),
        "reliability": reliability,
        "durability": durability,
        "deadline": dict(INFINITE),
        "lifespan": dict(INFINITE),
        "liveliness": "automatic",
        "liveliness_lease_duration": dict(INFINITE),
        "avoid_ros_namespace_conventions": False,
    }


def dump_yaml(data) -> str:
    return yaml.safe_dump(data, default_flow_style=False, sort_keys=False, width=1 << 16)


@dataclass
class TopicInfo:
    name: str
    msgtype: str
    qos: list
    type_hash: str
    channel_id: int
    count: int = 0


def bag_metadata(name: str, topics: list[TopicInfo], start_ns: int, end_ns: int,
                 custom_data: dict | None, file_name: str | None = None) -> dict:
    """The rosbag2_bagfile_information mapping (metadata.yaml v9) of a one-file MCAP bag
    (``file_name``: the MCAP file's name, default ``<name>_0.mcap``)."""
    count = sum(t.count for t in topics)
    if count == 0:
        start_ns = end_ns = 0
    duration = max(0, end_ns - start_ns)
    fname = file_name or f"{name}_0.mcap"
    return {
        "version": METADATA_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": int(duration)},
        "starting_time": {"nanoseconds_since_epoch": int(start_ns)},
        "message_count": int(count),
        "topics_with_message_count": [
            {"topic_metadata": {"name": t.name, "type": t.msgtype, "serialization_format": "cdr",
                                "offered_qos_profiles": t.qos, "type_description_hash": t.type_hash},
             "message_count": int(t.count)}
            for t in topics],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [fname],
        "files": [{"path": fname, "starting_time": {"nanoseconds_since_epoch": int(start_ns)},
                   "duration": {"nanoseconds": int(duration)}, "message_count": int(count)}],
        "custom_data": {str(k): str(v) for k, v in (custom_data or {}).items()},
        "ros_distro": ROS_DISTRO,
    }


def write_metadata_yaml(bag_dir: Path, info: dict) -> None:
    """metadata.yaml, atomically (write a temporary file, then rename)."""
    path = Path(bag_dir) / "metadata.yaml"
    tmp = path.with_suffix(".yaml.tmp")
    tmp.write_text(dump_yaml({"rosbag2_bagfile_information": info}))
    os.replace(tmp, path)
