"""rosbag2-layout MCAP bags, written with the low-level ``mcap`` writer (ROS-free).

A bag is a directory ``<run>/`` holding ``<run>_0.mcap`` and ``metadata.yaml`` exactly as
``ros2 bag record -s mcap`` (Jazzy, metadata version 9) leaves them, so ``ros2 bag info/play``,
rosbags and Foxglove open it:

- MCAP profile ``ros2``; one schema per type, ``pkg/msg/Type`` with encoding ``ros2msg`` and the
  full concatenated definition (rosbags' Jazzy typestore generates it, with its RIHS01 hash);
- channels with message encoding ``cdr`` and metadata ``offered_qos_profiles`` (YAML list of
  QoS mappings, every key present) and ``topic_type_hash``;
- messages are CDR bytes (serialized by rclpy or rosbags, never here), log and publish time in
  sim time (ns);
- messages in log-time order in the file (a strict reader, ``mcap doctor --strict-message-order``):
  the writer holds the last ``reorder_window`` s of log time (at most ``reorder_wall_time`` s of
  wall time) back and writes the oldest first (:class:`BagWriter`);
- chunked, zstd-compressed; a chunk is closed after ``chunk_duration`` of sim time (or
  ``chunk_wall_time`` of wall time, or ``chunk_size`` bytes) and flushed to the OS, so a killed
  recorder loses at most the chunk in memory and the messages held for ordering
  (``amb-bag-repair`` rebuilds the rest);
- a metadata record ``amb_bench`` (run information, written first) and, on close, the
  ``rosbag2`` record with ``serialized_metadata``; then ``metadata.yaml``.

:class:`BagWriter` writes synchronously; :class:`BagRecorder` puts a bounded queue and a writer
thread in front of it (counting messages it had to drop) and turns a write error (disk full,
file-size limit) into a stopped recording whose data on disk is salvaged into a readable bag.
"""
from __future__ import annotations

import collections
import errno
import heapq
import os
import queue
import threading
import time
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

from mcap.writer import CompressionType, Writer
from rosbags.typesys import Stores, get_typestore

from .bagmeta import (AMB_METADATA, INFINITE, METADATA_VERSION, ROS_DISTRO, TopicInfo,  # noqa: F401 (re-exported)
                      bag_metadata, dump_yaml, qos_profile, write_metadata_yaml)
from .bagcheck import hold_recording_lock, release_recording_lock
from .repair import repair_bag


@lru_cache(maxsize=1)
def typestore():
    return get_typestore(Stores.ROS2_JAZZY)


@lru_cache(maxsize=None)
def message_definition(msgtype: str) -> tuple[str, str]:
    """(full concatenated ros2msg definition, RIHS01 type hash) of ``pkg/msg/Type``."""
    ts = typestore()
    text, _ = ts.generate_msgdef(msgtype, ros_version=2)
    return text, ts.hash_rihs01(msgtype)


class BagError(RuntimeError):
    """A bag cannot be created or written."""


class BagWriter:
    """Synchronous writer of one rosbag2-layout MCAP bag in ``bag_dir`` (created, must not exist).

    Times are integers in ns (sim time). ``custom_data`` (str -> str) goes into metadata.yaml
    and the ``amb_bench`` metadata record; :meth:`close` may add keys known only at the end.

    **Log-time order.** Messages reach a recorder in their topics' own order (a truth batch's
    log time is its last row, the DAQ frames cut from it end earlier; an event can arrive tens of
    ms of sim time after the samples of its instant), but a strict MCAP reader wants the file in
    log-time order. The writer therefore holds messages back in a heap and writes the oldest once
    they are ``reorder_window`` s of log time older than the newest message seen, or have been
    held ``reorder_wall_time`` s of wall time (so a stalled stream is still written out). A
    message older than one already written (it arrived after its hold) is written at the log time
    of the last written message - the time the recorder logged it - with its own time kept as
    publish time, and counted in ``late``. :meth:`flush` and :meth:`close` write everything held.
    A killed recorder thus loses at most the open chunk and the held messages.
    """

    def __init__(self, bag_dir, chunk_duration=0.2, chunk_wall_time=1.0, chunk_size=4 << 20,
                 compression="zstd", custom_data=None, reserve_bytes=256 << 10, reorder_window=0.1,
                 reorder_wall_time=2.0):
        self.dir = Path(bag_dir)
        self.name = self.dir.name
        try:
            self.dir.mkdir(parents=True, exist_ok=False)
        except FileExistsError:
            raise BagError(f"bag directory {self.dir} already exists") from None
        except OSError as exc:
            raise BagError(f"cannot create bag directory {self.dir}: {exc.strerror}") from None
        self.path = self.dir / f"{self.name}_0.mcap"
        self._lock = hold_recording_lock(self.dir)          # amb-analyze / amb-bag-repair: "being recorded"
        # disk space set aside for the summary and metadata.yaml: released when a write fails,
        # so a bag that filled the disk can still be finished (salvaged) in place
        self._reserve = self.dir / ".space_reserve"
        try:
            with open(self._reserve, "wb") as f:
                if reserve_bytes:
                    os.posix_fallocate(f.fileno(), 0, int(reserve_bytes))
            self._file = open(self.path, "wb")
        except OSError as exc:
            self.release_reserve()
            release_recording_lock(self.dir, self._lock)
            raise BagError(f"cannot create {self.path}: {exc.strerror}") from None
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
        if compression not in comp:
            raise BagError(f"compression = {compression!r} is not accepted: choose zstd, lz4 or none")
        self._writer = Writer(self._file, chunk_size=int(chunk_size), compression=comp[compression])
        self._writer.start(profile="ros2", library="amb_daq (mcap python writer)")
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self._writer.add_metadata(AMB_METADATA, dict(self.custom_data))
        self._file.flush()
        self.topics: dict[str, TopicInfo] = {}
        self._schemas: dict[str, int] = {}
        self.chunk_duration_ns = int(chunk_duration * 1e9)
        self.chunk_wall_time = float(chunk_wall_time)
        self._chunk_t0 = None
        self._chunk_wall0 = time.monotonic()
        self.reorder_ns = int(round(reorder_window * 1e9))
        self.reorder_wall_time = float(reorder_wall_time)
        self._held: list = []                    # heap of (log time, arrival no., topic, data, publish time)
        self._arrivals: collections.deque = collections.deque()   # (wall time, log time) in arrival order
        self._arrival_no = 0
        self._newest_ns = None
        self._last_written_ns = None
        self.late = 0
        self.start_ns = None
        self.end_ns = None
        self.message_count = 0
        self.bytes_flushed = self._file.tell()
        self.closed = False

    # ---------------------------------------------------------------------------------------
    def add_topic(self, topic: str, msgtype: str, qos=None) -> TopicInfo:
        if topic in self.topics:
            return self.topics[topic]
        text, rihs = message_definition(msgtype)
        if msgtype not in self._schemas:
            self._schemas[msgtype] = self._writer.register_schema(msgtype, "ros2msg", text.encode())
        qos = list(qos) if qos else [qos_profile()]
        meta = {"offered_qos_profiles": dump_yaml(qos).strip(), "topic_type_hash": rihs}
        cid = self._writer.register_channel(topic, "cdr", self._schemas[msgtype], meta)
        info = TopicInfo(topic, msgtype, qos, rihs, cid)
        self.topics[topic] = info
        return info

    def write(self, topic: str, log_time_ns: int, data: bytes, publish_time_ns: int | None = None):
        """Take a message (its topic added before); it reaches the file in log-time order."""
        if topic not in self.topics:
            raise KeyError(f"topic {topic} was not added to the bag")
        log_time_ns = int(log_time_ns)
        now = time.monotonic()
        heapq.heappush(self._held, (log_time_ns, self._arrival_no, topic, data, publish_time_ns))
        self._arrival_no += 1
        self._arrivals.append((now, log_time_ns))
        if self._newest_ns is None or log_time_ns > self._newest_ns:
            self._newest_ns = log_time_ns
        self._release(self._newest_ns - self.reorder_ns)
        self._release_waited(now)

    def tick(self):
        """Write what has been held past ``reorder_wall_time`` and close a chunk older than
        ``chunk_wall_time``: called by :class:`BagRecorder` when no message came for a while."""
        now = time.monotonic()
        self._release_waited(now)
        if self._chunk_t0 is not None and now - self._chunk_wall0 >= self.chunk_wall_time:
            self._close_chunk()

    def _release_waited(self, now):
        upto = None
        arrivals = self._arrivals
        while arrivals and now - arrivals[0][0] >= self.reorder_wall_time:
            t = arrivals.popleft()[1]
            upto = t if upto is None or t > upto else upto
        if upto is not None:
            self._release(upto)

    def _release(self, upto_ns):
        held = self._held
        while held and held[0][0] <= upto_ns:
            t, _, topic, data, pub = heapq.heappop(held)
            self._emit(topic, t, data, pub)

    def _emit(self, topic, log_time_ns, data, publish_time_ns):
        info = self.topics[topic]
        if publish_time_ns is None:
            publish_time_ns = log_time_ns
        if self._last_written_ns is not None and log_time_ns < self._last_written_ns:
            log_time_ns = self._last_written_ns          # arrived after its hold: logged now
            self.late += 1
        if self._chunk_t0 is None:
            self._chunk_t0 = log_time_ns
        elif (log_time_ns - self._chunk_t0 >= self.chunk_duration_ns
              or time.monotonic() - self._chunk_wall0 >= self.chunk_wall_time):
            self._close_chunk()
            self._chunk_t0 = log_time_ns
        self._writer.add_message(info.channel_id, log_time_ns, data, int(publish_time_ns), sequence=info.count)
        self._last_written_ns = log_time_ns
        info.count += 1
        self.message_count += 1
        if self.start_ns is None or log_time_ns < self.start_ns:
            self.start_ns = log_time_ns
        if self.end_ns is None or log_time_ns > self.end_ns:
            self.end_ns = log_time_ns

    @property
    def written_to_ns(self):
        """Log time (ns) of the last message written to the file (None before the first)."""
        return self._last_written_ns

    def _close_chunk(self):
        self._writer.flush()
        self.bytes_flushed = self._file.tell()
        self._chunk_wall0 = time.monotonic()

    def flush(self):
        """Write every held message, close the open chunk and hand everything to the OS
        (survives a killed process)."""
        self._release(float("inf"))
        self._arrivals.clear()
        self._close_chunk()

    def info(self) -> dict:
        return bag_metadata(self.name, list(self.topics.values()), self.start_ns or 0,
                            self.end_ns or 0, self.custom_data)

    def close(self, custom_data=None) -> dict:
        """Write what is held, finish the MCAP (rosbag2 record, summary, footer) and write
        metadata.yaml; ``custom_data`` adds or replaces keys of the bag's custom data."""
        if self.closed:
            return self.info()
        self._release(float("inf"))
        self._arrivals.clear()
        self.custom_data.update({str(k): str(v) for k, v in (custom_data or {}).items()})
        if self.late:
            self.custom_data["late_messages"] = str(self.late)
        info = self.info()
        self._writer.add_metadata("rosbag2", {"serialized_metadata": dump_yaml(info)})
        self._writer.finish()
        self._file.close()
        self.closed = True
        self.release_reserve()
        write_metadata_yaml(self.dir, info)
        release_recording_lock(self.dir, self._lock)
        return info

    def release_reserve(self):
        try:
            self._reserve.unlink()
        except OSError:
            pass

    def abandon(self):
        """Drop the file handle without finishing (after a write error); the buffered tail is
        discarded, what was flushed stays on disk for :func:`amb_daq.repair.repair_bag`."""
        self.closed = True
        self._held.clear()
        self._arrivals.clear()
        try:
            # point the descriptor at /dev/null so the buffered tail goes nowhere, then close
            fd = self._file.fileno()
            null = os.open(os.devnull, os.O_WRONLY)
            os.dup2(null, fd)
            os.close(null)
        except (OSError, ValueError):
            pass
        try:
            self._file.close()
        except (OSError, ValueError):
            pass
        self.release_reserve()
        release_recording_lock(self.dir, self._lock)


# --------------------------------------------------------------------------------------------
@dataclass
class RecorderStatus:
    state: str = "idle"           # idle | recording | closed | failing | failed
    bag: str = ""
    written: int = 0
    lost: int = 0
    error: str = ""
    salvaged: str = ""
    extra: dict = field(default_factory=dict)


class BagRecorder:
    """A :class:`BagWriter` behind a bounded queue and a writer thread.

    :meth:`write` never blocks: a full queue drops the message and counts it in ``lost``. A write
    error (e.g. ENOSPC, EFBIG) stops the recording: state ``failed``, ``error`` says why, the data
    that reached the disk is salvaged in place (:func:`amb_daq.repair.repair_bag`) so the bag is
    readable; later writes are refused (counted as lost) and the caller keeps running.
    """

    def __init__(self, bag_dir, queue_size=20000, on_error=None, **writer_kwargs):
        self.status = RecorderStatus()
        self._writer = BagWriter(bag_dir, **writer_kwargs)   # BagError propagates
        self.status.state = "recording"
        self.status.bag = str(self._writer.dir)
        self._queue: queue.Queue = queue.Queue(maxsize=int(queue_size))
        self._on_error = on_error
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, name="bag-writer", daemon=True)
        self._thread.start()

    @property
    def bag_dir(self) -> Path:
        return self._writer.dir

    def add_topic(self, topic, msgtype, qos=None):
        with self._lock:
            return self._writer.add_topic(topic, msgtype, qos)

    def write(self, topic, log_time_ns, data, publish_time_ns=None) -> bool:
        if self.status.state != "recording":
            self.status.lost += 1
            return False
        try:
            self._queue.put_nowait((topic, log_time_ns, data, publish_time_ns))
            return True
        except queue.Full:
            self.status.lost += 1
            return False

    def _run(self):
        while True:
            try:
                item = self._queue.get(timeout=0.1)
            except queue.Empty:
                item = False
            if item is None:
                return
            if self.status.state != "recording":
                if item is not False:
                    self.status.lost += 1
                continue
            try:
                with self._lock:
                    if item is False:          # nothing came: write out what waited too long
                        self._writer.tick()
                    else:
                        self._writer.write(*item)
                        self.status.written += 1
            except OSError as exc:
                self._fail(exc)

    @property
    def written_to_ns(self):
        """Log time (ns) of the last message in the file (None before the first)."""
        return self._writer.written_to_ns

    def _fail(self, exc: OSError):
        reason = {errno.ENOSPC: "disk full", errno.EFBIG: "file size limit reached",
                  errno.EDQUOT: "disk quota exceeded"}.get(exc.errno, exc.strerror or str(exc))
        self.status.state = "failing"         # refuse new messages while salvaging
        self.status.lost += 1
        self.status.error = (f"recording to {self._writer.dir} stopped: {reason} "
                             f"({exc.__class__.__name__}: {exc})")
        self._writer.abandon()
        try:
            rep = repair_bag(self._writer.dir, backup=False)
            self.status.salvaged = (f"salvaged {rep.message_count} messages in {rep.chunks} chunks "
                                    f"into a readable bag")
        except Exception as err:  # noqa: BLE001 - report, never crash the node
            self.status.salvaged = f"salvage failed ({err}); run amb-bag-repair {self._writer.dir} later"
        self.status.state = "failed"
        if self._on_error is not None:
            self._on_error(self.status)

    def close(self, timeout=60.0, custom_data=None) -> RecorderStatus:
        """Drain the queue, finish the bag (metadata.yaml; ``custom_data`` adds keys), stop the thread."""
        self._queue.put(None)
        self._thread.join(timeout)
        if self.status.state == "recording":
            try:
                with self._lock:
                    info = self._writer.close(custom_data)
                self.status.state = "closed"
                self.status.extra = {"message_count": info["message_count"]}
            except OSError as exc:
                self._fail(exc)
        return self.status
