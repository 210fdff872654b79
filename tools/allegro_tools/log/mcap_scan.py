"""A tolerant, fast MCAP reader: whatever part of a (possibly truncated or corrupt) file is readable.

Why not only `mcap.reader`: on a killed recording `make_reader` yields nothing, and
`NonSeekingReader` stops at the first damaged record (tested with mcap 1.6: a writer killed with -9). This scanner walks the
data section record by record, skips a chunk whose CRC or compression is broken and carries on
with the next one, and notes every problem with its byte offset. For speed it reads the
MessageIndex records that follow each chunk and gathers one channel's messages with numpy
instead of parsing record by record (an hour of 333 Hz hand state loads in seconds).
"""
from __future__ import annotations

import dataclasses
import mmap
import struct
import zlib
from pathlib import Path
from typing import Iterator

import lz4.frame
import numpy as np
import zstandard
from mcap.records import Channel, Metadata, Schema

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_MESSAGE_INDEX = 1, 2, 3, 4, 5, 6, 7
OP_CHUNK_INDEX, OP_ATTACHMENT, OP_ATTACHMENT_INDEX, OP_STATISTICS, OP_METADATA = 8, 9, 10, 11, 12
OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 13, 14, 15
OP_NAMES = {1: "Header", 2: "Footer", 3: "Schema", 4: "Channel", 5: "Message", 6: "Chunk",
            7: "MessageIndex", 8: "ChunkIndex", 9: "Attachment", 10: "AttachmentIndex",
            11: "Statistics", 12: "Metadata", 13: "MetadataIndex", 14: "SummaryOffset", 15: "DataEnd"}
MESSAGE_HEADER = 22  # channel_id u16, sequence u32, log_time u64, publish_time u64
_U64 = struct.Struct("<Q")


@dataclasses.dataclass
class Attachment:
    name: str
    media_type: str
    log_time: int
    data: bytes
    create_time: int = 0


@dataclasses.dataclass
class Block:
    """Messages of one channel with the same payload length: rows of a (n, length) uint8 matrix."""
    log_time_ns: np.ndarray      # (n,) int64
    publish_time_ns: np.ndarray  # (n,) int64
    data: np.ndarray             # (n, length) uint8


@dataclasses.dataclass
class Scan:
    """What could be read from one file, and what was wrong with it."""
    path: Path
    size: int
    library: str = ""
    profile: str = ""
    schemas: dict = dataclasses.field(default_factory=dict)      # id -> mcap.records.Schema
    channels: dict = dataclasses.field(default_factory=dict)     # id -> mcap.records.Channel
    metadata: list = dataclasses.field(default_factory=list)     # mcap.records.Metadata
    attachments: list = dataclasses.field(default_factory=list)  # Attachment
    problems: list = dataclasses.field(default_factory=list)     # human-readable, with offsets
    complete: bool = False       # footer and summary present and readable
    chunks: int = 0
    chunks_skipped: int = 0
    compression: set = dataclasses.field(default_factory=set)
    end_offset: int = 0          # where the last readable record ended

    def topic_ids(self, topics) -> set[int] | None:
        if topics is None:
            return None
        topics = set(topics)
        return {cid for cid, ch in self.channels.items() if ch.topic in topics}


def _str(buf, pos):
    n = struct.unpack_from("<I", buf, pos)[0]
    return bytes(buf[pos + 4:pos + 4 + n]).decode("utf-8", "replace"), pos + 4 + n


def _map(buf, pos, end):
    n = struct.unpack_from("<I", buf, pos)[0]
    pos += 4
    stop, out = pos + n, {}
    if stop > end:
        raise ValueError("map runs past the record")
    while pos < stop:
        k, pos = _str(buf, pos)
        v, pos = _str(buf, pos)
        out[k] = v
    return out, pos


def _schema(buf, pos, end):
    sid = struct.unpack_from("<H", buf, pos)[0]
    name, p = _str(buf, pos + 2)
    enc, p = _str(buf, p)
    n = struct.unpack_from("<I", buf, p)[0]
    return Schema(id=sid, name=name, encoding=enc, data=bytes(buf[p + 4:p + 4 + n]))


def _channel(buf, pos, end):
    cid, sid = struct.unpack_from("<HH", buf, pos)
    topic, p = _str(buf, pos + 4)
    enc, p = _str(buf, p)
    meta, _ = _map(buf, p, end)
    return Channel(id=cid, topic=topic, message_encoding=enc, metadata=meta, schema_id=sid)


def _records(buf, start, end, problems, where) -> Iterator[tuple[int, int, int]]:
    """(opcode, content_start, content_end) of each record in buf[start:end]."""
    pos = start
    while pos < end:
        if pos + 9 > end:
            problems.append(f"{where}: truncated at byte {pos}: {end - pos} bytes left, a record header needs 9")
            return
        op = buf[pos]
        length = _U64.unpack_from(buf, pos + 1)[0]
        if op == 0 or (op > OP_DATA_END and op < 0x80):
            problems.append(f"{where}: corrupt record at byte {pos} (opcode {op:#04x}); cannot read past it")
            return
        if pos + 9 + length > end:
            problems.append(f"{where}: truncated at byte {pos}: {OP_NAMES.get(op, hex(op))} record of "
                            f"{length} bytes ends past the end ({end})")
            return
        yield op, pos + 9, pos + 9 + length
        pos += 9 + length


def _decompress(compression: str, data, size: int) -> bytes:
    if compression == "":
        return bytes(data)
    if compression == "zstd":
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == "lz4":
        return lz4.frame.decompress(data)
    raise ValueError(f"unsupported compression {compression!r}")


class _Chunk:
    __slots__ = ("offset", "data", "index")

    def __init__(self, offset, data):
        self.offset, self.data, self.index = offset, data, {}


def _chunk(buf, c0, c1, problems, scan: Scan) -> _Chunk | None:
    p = c0
    start, end_t, usize, crc = struct.unpack_from("<QQQI", buf, p)
    comp, p = _str(buf, p + 28)
    n = _U64.unpack_from(buf, p)[0]
    p += 8
    if p + n > c1:
        problems.append(f"chunk at byte {c0 - 9}: compressed data runs past the record; skipped")
        return None
    scan.compression.add(comp or "none")
    try:
        data = _decompress(comp, buf[p:p + n], usize)
    except Exception as e:  # zstd/lz4 raise their own types
        problems.append(f"chunk at byte {c0 - 9}: cannot decompress ({type(e).__name__}: {e}); skipped")
        return None
    if len(data) != usize:
        problems.append(f"chunk at byte {c0 - 9}: {len(data)} bytes after decompression, header says {usize}; skipped")
        return None
    if crc and zlib.crc32(data) != crc:
        problems.append(f"chunk at byte {c0 - 9}: CRC mismatch (data corrupt); skipped")
        return None
    return _Chunk(c0 - 9, data)


def _walk_chunk(ch: _Chunk, scan: Scan, learn: bool, problems) -> dict[int, list[int]]:
    """Offsets of every message record in a chunk, per channel, learning schemas/channels."""
    out: dict[int, list[int]] = {}
    data = ch.data
    for op, a, b in _records(data, 0, len(data), problems, f"chunk at byte {ch.offset}"):
        if op == OP_MESSAGE:
            cid = struct.unpack_from("<H", data, a)[0]
            out.setdefault(cid, []).append(a - 9)
        elif learn and op == OP_SCHEMA:
            s = _schema(data, a, b)
            scan.schemas.setdefault(s.id, s)
        elif learn and op == OP_CHANNEL:
            c = _channel(data, a, b)
            scan.channels.setdefault(c.id, c)
    return out


def _open(path):
    path = Path(path)
    f = open(path, "rb")
    size = path.stat().st_size
    if size == 0:
        f.close()
        return None, None, 0
    mm = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
    f.close()
    return mm, memoryview(mm), size


def _check_summary(buf, size, scan: Scan):
    """Is there a readable footer + summary? (Only then are the MessageIndex records trusted.)"""
    if size < 8 + 9 + 20 + 8 or bytes(buf[size - 8:size]) != MAGIC:
        scan.problems.append("no footer: the file was not finished (killed, crashed, or still being "
                             "written); `allegro-log recover` makes it indexed again")
        return
    fpos = size - 8 - 29
    if buf[fpos] != OP_FOOTER:
        scan.problems.append("footer record missing or damaged")
        return
    summary_start = _U64.unpack_from(buf, fpos + 9)[0]
    if summary_start == 0:
        scan.complete = True  # finished, written without summary
        return
    if summary_start >= fpos:
        scan.problems.append("footer points outside the file")
        return
    sub = []
    for op, a, b in _records(buf, summary_start, fpos, sub, "summary"):
        if op == OP_SCHEMA:
            s = _schema(buf, a, b)
            scan.schemas.setdefault(s.id, s)
        elif op == OP_CHANNEL:
            c = _channel(buf, a, b)
            scan.channels.setdefault(c.id, c)
    if sub:
        scan.problems.extend(sub)
        return
    scan.complete = True


def _iter_chunks(path, scan: Scan, want_ids) -> Iterator[tuple[_Chunk, dict]]:
    """Yield (chunk, {channel_id: offsets}) for every readable chunk; fills in the scan."""
    mm, buf, size = _open(path)
    scan.size = size
    if mm is None:
        scan.problems.append("empty file")
        return
    try:
        if bytes(buf[:8]) != MAGIC:
            scan.problems.append("not an MCAP file (bad magic at byte 0)")
            return
        _check_summary(buf, size, scan)
        pending: _Chunk | None = None
        top_level: list[tuple[int, bytes]] = []  # (channel id, record) in file order

        def finish_pending():
            nonlocal pending
            ch, pending = pending, None
            if ch is None:
                return None
            if scan.complete and ch.index:
                offs = {cid: o for cid, o in ch.index.items() if want_ids is None or cid in want_ids}
            else:  # no trusted index: walk it (slow path, learns schemas/channels too)
                w = _walk_chunk(ch, scan, True, scan.problems)
                offs = {cid: np.asarray(o, dtype=np.int64) for cid, o in w.items()
                        if want_ids is None or cid in want_ids}
            return ch, offs

        for op, a, b in _records(buf, 8, size, scan.problems, "file"):
            scan.end_offset = b
            if op == OP_MESSAGE_INDEX and pending is not None:
                cid = struct.unpack_from("<H", buf, a)[0]
                n = struct.unpack_from("<I", buf, a + 2)[0]
                if a + 6 + n <= b and n % 16 == 0:
                    idx = np.frombuffer(buf[a + 6:a + 6 + n], dtype="<u8").reshape(-1, 2)
                    pending.index[cid] = idx[:, 1].astype(np.int64)
                continue
            done = finish_pending()
            if done is not None:
                yield done
            if op == OP_CHUNK:
                scan.chunks += 1
                pending = _chunk(buf, a, b, scan.problems, scan)
                if pending is None:
                    scan.chunks_skipped += 1
            elif op == OP_HEADER:
                scan.profile, p = _str(buf, a)
                scan.library, _ = _str(buf, p)
            elif op == OP_SCHEMA:
                s = _schema(buf, a, b)
                scan.schemas.setdefault(s.id, s)
            elif op == OP_CHANNEL:
                c = _channel(buf, a, b)
                scan.channels.setdefault(c.id, c)
            elif op == OP_MESSAGE:
                cid = struct.unpack_from("<H", buf, a)[0]
                if want_ids is None or cid in want_ids:
                    top_level.append((cid, bytes(buf[a - 9:b])))
            elif op == OP_METADATA:
                name, p = _str(buf, a)
                meta, _ = _map(buf, p, b)
                scan.metadata.append(Metadata(name=name, metadata=meta))
            elif op == OP_ATTACHMENT:
                lt, ct = struct.unpack_from("<QQ", buf, a)
                name, p = _str(buf, a + 16)
                mt, p = _str(buf, p)
                n = _U64.unpack_from(buf, p)[0]
                scan.attachments.append(Attachment(name, mt, lt, bytes(buf[p + 8:p + 8 + n]), ct))
            elif op in (OP_DATA_END, OP_FOOTER):
                break
        done = finish_pending()
        if done is not None:
            yield done
        if top_level:  # unchunked files: present them as one pseudo chunk, file order kept
            blob = b"".join(r for _cid, r in top_level)
            offs: dict[int, list[int]] = {}
            pos = 0
            for cid, r in top_level:
                offs.setdefault(cid, []).append(pos)
                pos += len(r)
            yield _Chunk(-1, blob), {cid: np.asarray(o, dtype=np.int64) for cid, o in offs.items()}
    finally:
        del buf
        try:
            mm.close()
        except BufferError:
            pass  # a caller still holds a view into the mapping; it is unmapped when that goes


def _index_valid(data: np.ndarray, cid: int, offs: np.ndarray) -> bool:
    """Do all MessageIndex offsets point at Message records of this channel inside the chunk?

    The MessageIndex records carry no CRC, so a flipped bit there must not send us astray.
    """
    if len(offs) == 0:
        return True
    if offs.min() < 0 or offs.max() + 9 + MESSAGE_HEADER > len(data):
        return False
    if not np.all(data[offs] == OP_MESSAGE):
        return False
    lengths = data[offs[:, None] + 1 + np.arange(8)].view("<u8").reshape(-1)
    if np.any(lengths < MESSAGE_HEADER) or np.any(offs + 9 + lengths > len(data)):
        return False
    cids = data[offs[:, None] + 9 + np.arange(2)].view("<u2").reshape(-1)
    return bool(np.all(cids == cid))


def _checked_offsets(ch: _Chunk, offs: dict, scan: Scan) -> dict:
    """offs, or the offsets found by walking the chunk when its index does not check out."""
    data = np.frombuffer(ch.data, dtype=np.uint8)
    if all(_index_valid(data, cid, o) for cid, o in offs.items()):
        return offs
    scan.problems.append(f"chunk at byte {ch.offset}: message index damaged; read the chunk record by record")
    walked = _walk_chunk(ch, scan, False, scan.problems)
    return {cid: np.asarray(o, dtype=np.int64) for cid, o in walked.items()}


def _gather(data: np.ndarray, offs: np.ndarray):
    """log_time, publish_time and per-length (n, L) payload matrices of the records at offs."""
    def u64_at(pos):
        idx = pos[:, None] + np.arange(8)
        return data[idx].view("<u8").reshape(-1).astype(np.int64)

    lengths = u64_at(offs + 1) - MESSAGE_HEADER
    log_t = u64_at(offs + 9 + 6)
    pub_t = u64_at(offs + 9 + 14)
    out = []
    for L in np.unique(lengths):
        sel = np.nonzero(lengths == L)[0]
        start = offs[sel] + 9 + MESSAGE_HEADER
        if L == 0:
            mat = np.zeros((len(sel), 0), np.uint8)
        elif L >= 64:  # long rows: slicing row by row beats an (n, L) fancy index
            raw = data.data
            mat = np.frombuffer(b"".join([raw[a:a + L] for a in start.tolist()]), np.uint8).reshape(-1, int(L))
        else:
            mat = data[start[:, None] + np.arange(int(L))]
        out.append((int(L), sel, log_t[sel], pub_t[sel], mat))
    return out


def iter_blocks(path, topics=None, scan: Scan | None = None, select=None) -> Iterator[tuple[int, Block]]:
    """(channel_id, Block) per chunk and payload length, in file order; fills in `scan`.

    select(channel, schema_or_None) -> bool picks channels by more than their topic.
    """
    scan = scan if scan is not None else Scan(path=Path(path), size=0)
    # the channel table may only be known after the first chunks of an unfinished file,
    # so the topic filter is applied per chunk
    for ch, offs in _iter_chunks(path, scan, None):
        want = scan.topic_ids(topics)
        data = np.frombuffer(ch.data, dtype=np.uint8)
        offs = _checked_offsets(ch, offs, scan)
        for cid, o in offs.items():
            if (want is not None and cid not in want) or len(o) == 0:
                continue
            if select is not None:
                c = scan.channels.get(cid)
                if c is None or not select(c, scan.schemas.get(c.schema_id)):
                    continue
            try:
                parts = _gather(data, o)
            except IndexError:
                scan.problems.append(f"chunk at byte {ch.offset}: message record runs past the chunk; skipped channel {cid}")
                continue
            for _L, _sel, lt, pt, mat in parts:
                yield cid, Block(lt, pt, mat)


def scan_blocks(path, topics=None) -> tuple[Scan, dict[int, dict[int, list[Block]]]]:
    """Read the file; return the scan and {channel_id: {payload_length: [Block, ...]}}."""
    scan = Scan(path=Path(path), size=0)
    blocks: dict[int, dict[int, list[Block]]] = {}
    for cid, b in iter_blocks(path, topics, scan):
        blocks.setdefault(cid, {}).setdefault(b.data.shape[1], []).append(b)
    return scan, blocks


@dataclasses.dataclass
class Message:
    channel: Channel
    log_time: int
    publish_time: int
    sequence: int
    data: bytes


def iter_messages(path, topics=None, scan: Scan | None = None) -> Iterator[Message]:
    """Every readable message in file order (= arrival order for the recorder's files)."""
    scan = scan or Scan(path=Path(path), size=0)
    for ch, offs in _iter_chunks(path, scan, None):
        want = scan.topic_ids(topics)
        offs = _checked_offsets(ch, offs, scan)
        order = sorted((int(o), cid) for cid, arr in offs.items() if want is None or cid in want for o in arr)
        data = ch.data
        for o, cid in order:
            length = _U64.unpack_from(data, o + 1)[0]
            c, seq, lt, pt = struct.unpack_from("<HIQQ", data, o + 9)
            channel = scan.channels.get(cid)
            if channel is None:
                continue
            yield Message(channel, lt, pt, seq, bytes(data[o + 9 + MESSAGE_HEADER:o + 9 + length]))


def merge_blocks(parts: list[Block]) -> Block:
    """Concatenate blocks of one channel/length and sort them by log time."""
    lt = np.concatenate([b.log_time_ns for b in parts])
    pt = np.concatenate([b.publish_time_ns for b in parts])
    data = np.concatenate([b.data for b in parts])
    order = np.argsort(lt, kind="stable")
    return Block(lt[order], pt[order], data[order])
