"""Repair a bag whose recorder died: rebuild the MCAP summary and metadata.yaml in place.

A killed recorder leaves ``<run>_0.mcap`` without its summary, footer and end magic, which every
reader refuses. The data section is a sequence of records (opcode u8, length u64, body); the
recorder closes a chunk, its message indexes and flushes them to the OS at least every chunk
period, so what reached the disk is the header, metadata records and complete chunks, possibly
followed by a torn record. :func:`repair_bag`:

1. walks the records, keeping every complete one and validating each chunk (length,
   decompression, CRC, the records inside); it stops at the first torn or invalid record;
2. truncates the file after the last good chunk (re-writing that chunk's message indexes when
   they were torn off), so at most the chunk being written is lost;
3. appends the ``rosbag2`` metadata record, DataEnd, the summary (schemas, channels, statistics,
   chunk and metadata indexes, summary offsets), the footer and the magic — records serialized by
   the ``mcap`` library's record classes;
4. writes metadata.yaml from the recovered messages (topics, types, QoS, counts, times) and the
   run information of the ``amb_bench`` record.

A complete bag is left as it is; only metadata.yaml is (re)written. ``amb-bag-repair bags/<run>``.
"""
from __future__ import annotations

import argparse
import io
import shutil
import struct
import sys
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from mcap.data_stream import ReadDataStream, RecordBuilder
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import (Channel, Chunk, ChunkIndex, DataEnd, Footer, Message, MessageIndex, Metadata,
                          MetadataIndex, Schema, Statistics, SummaryOffset)
from mcap.stream_reader import get_chunk_data_stream

from amb_params import cli_types

from .bagcheck import MAGIC, RECORDING_LOCK, repairable_reason
from .bagcheck import mcap_file as _mcap_file
from .bagcheck import mcap_is_complete as _is_complete
from .bagmeta import AMB_METADATA, TopicInfo, bag_metadata, dump_yaml, write_metadata_yaml

@dataclass
class RepairReport:
    path: str
    was_complete: bool
    chunks: int
    message_count: int
    bytes_kept: int
    bytes_dropped: int
    topics: dict = field(default_factory=dict)

    def text(self) -> str:
        if self.was_complete:
            return (f"{self.path}: complete bag ({self.message_count} messages); metadata.yaml rewritten")
        return (f"{self.path}: recovered {self.message_count} messages in {self.chunks} chunks, "
                f"dropped {self.bytes_dropped} bytes of torn tail; summary, footer and metadata.yaml "
                f"rebuilt")


@dataclass
class _ChunkInfo:
    offset: int
    length: int
    chunk: Chunk
    messages: dict                  # channel id -> [(log_time, offset in chunk)]
    index_end: int                  # file offset after its message index records
    indexed_channels: set


def _parse_chunk(chunk: Chunk):
    """Schemas, channels and message (log_time, offset) entries of a chunk; raises if invalid."""
    stream, length = get_chunk_data_stream(chunk, validate_crc=True)
    if length != chunk.uncompressed_size:
        raise ValueError("chunk size mismatch")
    schemas, channels, messages = [], [], {}
    while stream.count < length:
        at = stream.count
        op = stream.read1()
        n = stream.read8()
        if stream.count + n > length:
            raise ValueError("record crosses the chunk end")
        if op == Opcode.SCHEMA:
            schemas.append(Schema.read(stream))
        elif op == Opcode.CHANNEL:
            channels.append(Channel.read(stream))
        elif op == Opcode.MESSAGE:
            m = Message.read(stream, n)
            messages.setdefault(m.channel_id, []).append((m.log_time, at))
        else:
            stream.read(n)
    return schemas, channels, messages


def _scan(path: Path):
    """Walk the data section: (header ok, schemas, channels, metadata [(offset, len, Metadata)],
    chunks [_ChunkInfo], good_end offset)."""
    schemas, channels, metas, chunks = {}, {}, [], []
    with open(path, "rb") as f:
        data = f.read()
    if data[:8] != MAGIC:
        raise ValueError(f"{path}: not an MCAP file (bad magic)")
    pos = 8
    good_end = 8
    n = len(data)
    while pos + 9 <= n:
        op = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        body0, end = pos + 9, pos + 9 + length
        if end > n:
            break                       # torn record
        body = ReadDataStream(io.BytesIO(data[body0:end]))
        try:
            if op == Opcode.HEADER:
                pass
            elif op == Opcode.SCHEMA:
                s = Schema.read(body)
                schemas[s.id] = s
            elif op == Opcode.CHANNEL:
                c = Channel.read(body)
                channels[c.id] = c
            elif op == Opcode.METADATA:
                metas.append((pos, end - pos, Metadata.read(body)))
            elif op == Opcode.CHUNK:
                ch = Chunk.read(body)
                sch, chs, msgs = _parse_chunk(ch)
                for s in sch:
                    schemas.setdefault(s.id, s)
                for c in chs:
                    channels.setdefault(c.id, c)
                chunks.append(_ChunkInfo(pos, end - pos, ch, msgs, end, set()))
            elif op == Opcode.MESSAGE_INDEX:
                if not chunks or chunks[-1].index_end != pos:
                    raise ValueError("message index without its chunk")
                mi = MessageIndex.read(body)
                chunks[-1].indexed_channels.add(mi.channel_id)
                chunks[-1].index_end = end
            elif op in (Opcode.DATA_END, Opcode.FOOTER):
                break                   # summary section reached: rebuild it
            else:
                pass                    # attachments etc.: kept, not indexed
        except Exception:               # noqa: BLE001 - an invalid record ends the good data
            break
        pos = end
        good_end = end
    return schemas, channels, metas, chunks, good_end, n


def _message_index_records(ci: _ChunkInfo) -> bytes:
    b = RecordBuilder()
    for cid in sorted(ci.messages):
        MessageIndex(channel_id=cid, records=sorted(ci.messages[cid])).write(b)
    return b.end()


def repair_bag(bag_dir, backup: bool = True) -> RepairReport:
    """Make ``bag_dir`` a complete, readable bag (see the module docstring)."""
    bag_dir = Path(bag_dir)
    why = repairable_reason(bag_dir)
    if why:
        raise ValueError(why)
    path = _mcap_file(bag_dir)
    for leftover in (".space_reserve", RECORDING_LOCK):     # the dead recorder's disk reserve and lock file
        try:
            (bag_dir / leftover).unlink()
        except OSError:
            pass
    complete = _is_complete(path)
    if complete:
        return _metadata_from_complete(bag_dir, path)
    if backup:
        shutil.copy2(path, path.with_name(path.name + ".orig"))
    schemas, channels, metas, chunks, good_end, size = _scan(path)
    # drop a chunk whose messages belong to a channel we never saw (its Channel record was lost)
    while chunks and any(cid not in channels for cid in chunks[-1].messages):
        good_end = chunks[-1].offset
        chunks.pop()
    metas = [m for m in metas if m[0] + m[1] <= good_end]
    tail_index = b""
    if chunks:
        last = chunks[-1]
        if last.indexed_channels != set(last.messages) or good_end > last.index_end:
            if last.indexed_channels != set(last.messages):
                good_end = last.offset + last.length     # re-write its torn message indexes
                tail_index = _message_index_records(last)
    # recovered statistics and topics
    counts: dict[int, int] = {}
    t0, t1 = None, None
    for ci in chunks:
        for cid, entries in ci.messages.items():
            counts[cid] = counts.get(cid, 0) + len(entries)
        if ci.messages:
            t0 = ci.chunk.message_start_time if t0 is None else min(t0, ci.chunk.message_start_time)
            t1 = ci.chunk.message_end_time if t1 is None else max(t1, ci.chunk.message_end_time)
    custom = {}
    for _, _, m in metas:
        if m.name == AMB_METADATA:
            custom = dict(m.metadata)
    metas = [m for m in metas if m[2].name != "rosbag2"]
    topics = []
    for cid in sorted(channels):
        c = channels[cid]
        qos = yaml.safe_load(c.metadata.get("offered_qos_profiles", "") or "[]") or []
        topics.append(TopicInfo(c.topic, schemas[c.schema_id].name if c.schema_id in schemas else "",
                                qos, c.metadata.get("topic_type_hash", ""), cid, counts.get(cid, 0)))
    custom = dict(custom)
    custom["repaired"] = "true"
    info = bag_metadata(bag_dir.name, topics, t0 or 0, t1 or 0, custom, file_name=path.name)

    with open(path, "r+b") as f:
        f.truncate(good_end)
        f.seek(good_end)
        f.write(tail_index)
        pos = good_end + len(tail_index)
        b = RecordBuilder()
        Metadata(name="rosbag2", metadata={"serialized_metadata": dump_yaml(info)}).write(b)
        rec = b.end()
        meta_index = [MetadataIndex(offset=o, length=ln, name=m.name) for o, ln, m in metas]
        meta_index.append(MetadataIndex(offset=pos, length=len(rec), name="rosbag2"))
        f.write(rec)
        pos += len(rec)
        b = RecordBuilder()
        DataEnd(data_section_crc=0).write(b)
        rec = b.end()
        f.write(rec)
        summary_start = pos + len(rec)
        sb = RecordBuilder()
        offsets = []

        def group(opcode, records):
            start = sb.count
            for r in records:
                r.write(sb)
            if sb.count > start:
                offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                             group_length=sb.count - start))

        group(Opcode.SCHEMA, [schemas[k] for k in sorted(schemas)])
        group(Opcode.CHANNEL, [channels[k] for k in sorted(channels)])
        group(Opcode.STATISTICS, [Statistics(
            attachment_count=0, channel_count=len(channels), channel_message_counts=dict(counts),
            chunk_count=len(chunks), message_count=sum(counts.values()),
            message_end_time=t1 or 0, message_start_time=t0 or 0,
            metadata_count=len(meta_index), schema_count=len(schemas))])
        indexes = []
        for i, ci in enumerate(chunks):
            if i == len(chunks) - 1 and tail_index:
                mi_start, mi_len = ci.offset + ci.length, len(tail_index)
                offs, acc = {}, 0
                bb = RecordBuilder()
                for cid in sorted(ci.messages):
                    offs[cid] = mi_start + bb.count
                    MessageIndex(channel_id=cid, records=sorted(ci.messages[cid])).write(bb)
                    acc = bb.count
                mi_len = acc
            else:
                mi_start = ci.offset + ci.length
                mi_len = ci.index_end - mi_start
                offs = _index_offsets(path, mi_start, mi_len) if mi_len else {}
            indexes.append(ChunkIndex(
                message_start_time=ci.chunk.message_start_time, message_end_time=ci.chunk.message_end_time,
                chunk_start_offset=ci.offset, chunk_length=ci.length, message_index_offsets=offs,
                message_index_length=mi_len, compression=ci.chunk.compression,
                compressed_size=len(ci.chunk.data), uncompressed_size=ci.chunk.uncompressed_size))
        group(Opcode.CHUNK_INDEX, indexes)
        group(Opcode.METADATA_INDEX, meta_index)
        summary_offset_start = summary_start + sb.count
        for o in offsets:
            o.write(sb)
        summary = sb.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, summary_offset_start), crc)
        f.write(summary)
        b = RecordBuilder()
        Footer(summary_start=summary_start, summary_offset_start=summary_offset_start,
               summary_crc=crc).write(b)
        f.write(b.end())
        f.write(MAGIC)
        kept = f.tell()
    write_metadata_yaml(bag_dir, info)
    return RepairReport(str(bag_dir), False, len(chunks), sum(counts.values()), good_end,
                        size - good_end, {t.name: t.count for t in topics})


def _index_offsets(path: Path, start: int, length: int) -> dict:
    """channel id -> file offset of each MessageIndex record in [start, start+length)."""
    out = {}
    with open(path, "rb") as f:
        f.seek(start)
        data = f.read(length)
    pos = 0
    while pos + 9 <= len(data):
        (n,) = struct.unpack_from("<Q", data, pos + 1)
        (cid,) = struct.unpack_from("<H", data, pos + 9)
        out[cid] = start + pos
        pos += 9 + n
    return out


def _metadata_from_complete(bag_dir: Path, path: Path) -> RepairReport:
    """A complete MCAP: metadata.yaml from its summary (and its rosbag2/amb_bench records)."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        custom, final = {}, None
        for m in reader.iter_metadata():
            if m.name == AMB_METADATA:
                custom = dict(m.metadata)
            elif m.name == "rosbag2":
                final = m.metadata.get("serialized_metadata")
    if final:
        # the custom data as the writer finished it (the run information plus what only the end
        # knows: the window covered, completeness)
        custom.update((yaml.safe_load(final) or {}).get("custom_data") or {})
    stats = summary.statistics
    topics = []
    for cid in sorted(summary.channels):
        c = summary.channels[cid]
        qos = yaml.safe_load(c.metadata.get("offered_qos_profiles", "") or "[]") or []
        topics.append(TopicInfo(c.topic, summary.schemas[c.schema_id].name, qos,
                                c.metadata.get("topic_type_hash", ""), cid,
                                stats.channel_message_counts.get(cid, 0)))
    info = bag_metadata(bag_dir.name, topics, stats.message_start_time, stats.message_end_time, custom,
                        file_name=path.name)
    write_metadata_yaml(bag_dir, info)
    return RepairReport(str(bag_dir), True, stats.chunk_count, stats.message_count, path.stat().st_size, 0,
                        {t.name: t.count for t in topics})


def main(argv=None) -> int:
    ap = cli_types.ArgumentParser(prog="amb-bag-repair",
                                 description="Rebuild the MCAP summary and metadata.yaml of a bag whose "
                                             "recorder was killed (keeps all complete chunks).")
    ap.add_argument("bags", nargs="+", help="bag directories (bags/<run>)")
    ap.add_argument("--no-backup", action="store_true", help="do not keep <run>_0.mcap.orig")
    args = ap.parse_args(argv)
    for b in args.bags:                  # every bag checked before any is touched
        why = repairable_reason(b)
        if why:
            print(f"amb-bag-repair: {why}", file=sys.stderr)
            return 2
    rc = 0
    for b in args.bags:
        try:
            rep = repair_bag(b, backup=not args.no_backup)
            print(rep.text())
        except (OSError, ValueError) as exc:
            print(f"amb-bag-repair: {b}: {exc}", file=sys.stderr)
            rc = 1
    return rc


if __name__ == "__main__":
    sys.exit(main())
