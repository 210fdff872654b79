"""The tolerant reader against the mcap library on good files, and on truncated / corrupt ones."""
from __future__ import annotations


import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from allegro_tools.log import info, mcap_scan, recover


def write_file(path, n=3000, compression=CompressionType.ZSTD, chunk_size=16 << 10, chunked=True):
    with open(path, "wb") as f:
        w = Writer(f, compression=compression, chunk_size=chunk_size, use_chunking=chunked)
        w.start(profile="", library="test")
        sa = w.register_schema("a", "jsonschema", b"{}")
        ca = w.register_channel("A", "json", sa)
        cb = w.register_channel("B", "lcm", 0, {"k": "v"})
        w.add_metadata("run", {"experiment": "x"})
        for i in range(n):
            w.add_message(ca, log_time=i * 1000, publish_time=i * 1000, data=b'{"i":%d}' % i, sequence=i)
            if i % 3 == 0:
                w.add_message(cb, log_time=i * 1000 + 1, publish_time=i * 1000, data=bytes([i % 256]) * (i % 7))
        w.finish()


def library_messages(path):
    with open(path, "rb") as f:
        return [(c.topic, m.log_time, m.publish_time, m.sequence, m.data)
                for _s, c, m in make_reader(f).iter_messages(log_time_order=False)]


def scan_messages(path, scan=None):
    return [(m.channel.topic, m.log_time, m.publish_time, m.sequence, m.data)
            for m in mcap_scan.iter_messages(path, scan=scan)]


@pytest.mark.parametrize("compression", [CompressionType.ZSTD, CompressionType.LZ4, CompressionType.NONE])
@pytest.mark.parametrize("chunked", [True, False])
def test_same_messages_as_the_library(tmp_path, compression, chunked):
    p = tmp_path / "f.mcap"
    write_file(p, compression=compression, chunked=chunked)
    scan = mcap_scan.Scan(path=p, size=0)
    assert scan_messages(p, scan) == library_messages(p)
    assert scan.complete and scan.problems == []
    assert scan.metadata[0].metadata == {"experiment": "x"}


def test_blocks_match_messages(tmp_path):
    p = tmp_path / "f.mcap"
    write_file(p)
    scan, blocks = mcap_scan.scan_blocks(p, ["B"])
    cid = next(c for c, ch in scan.channels.items() if ch.topic == "B")
    assert set(blocks) == {cid}
    got = sorted((int(t), bytes(row)) for parts in blocks[cid].values() for b in parts
                 for t, row in zip(b.log_time_ns, b.data))
    want = sorted((m[1], m[4]) for m in library_messages(p) if m[0] == "B")
    assert got == want


def test_every_truncation_point_reads_a_prefix(tmp_path):
    p = tmp_path / "f.mcap"
    write_file(p, n=600, chunk_size=2 << 10)
    full = library_messages(p)
    data = p.read_bytes()
    t = tmp_path / "t.mcap"
    last = -1
    for cut in sorted(set(np.linspace(0, len(data) - 1, 150).astype(int))):
        t.write_bytes(data[:cut])
        scan = mcap_scan.Scan(path=t, size=0)
        got = scan_messages(t, scan)           # never raises
        assert got == full[:len(got)]          # a prefix, in order, intact
        assert len(got) >= last                # more file, never fewer messages
        last = len(got)
        assert not scan.complete and scan.problems
    assert last > 0.9 * len(full)


def _chunk_indexes(path):
    with open(path, "rb") as f:
        return make_reader(f).get_summary().chunk_indexes


def test_corrupt_chunk_is_skipped_and_the_rest_read(tmp_path):
    p = tmp_path / "f.mcap"
    write_file(p, n=3000, chunk_size=4 << 10)
    full = library_messages(p)
    ci = _chunk_indexes(p)[3]
    data = bytearray(p.read_bytes())
    data[ci.chunk_start_offset + ci.chunk_length // 2] ^= 0xFF   # inside the chunk's compressed data
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    scan = mcap_scan.Scan(path=bad, size=0)
    got = scan_messages(bad, scan)
    assert scan.chunks_skipped == 1 and any("chunk at byte" in x for x in scan.problems)
    assert got == [m for m in full if not ci.message_start_time <= m[1] <= ci.message_end_time]
    d = info.info(bad)
    assert d["chunks_unreadable"] == 1 and d["problems"]


def test_damaged_message_index_falls_back_to_the_chunk(tmp_path):
    p = tmp_path / "f.mcap"
    write_file(p, n=3000, chunk_size=4 << 10)
    ci = _chunk_indexes(p)[2]
    data = bytearray(p.read_bytes())
    for off in ci.message_index_offsets.values():
        data[off + 9 + 2 + 4 + 8 + 3] ^= 0x5A                      # the first entry's offset field
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    scan = mcap_scan.Scan(path=bad, size=0)
    assert scan_messages(bad, scan) == library_messages(p)
    assert any("message index damaged" in x for x in scan.problems)


def test_not_mcap_and_empty(tmp_path):
    for content, why in ((b"", "empty"), (b"hello world, not mcap at all", "not an MCAP")):
        p = tmp_path / "x.mcap"
        p.write_bytes(content)
        scan = mcap_scan.Scan(path=p, size=0)
        assert scan_messages(p, scan) == []
        assert any(why in x for x in scan.problems)


def test_recover_truncated_file_gives_a_valid_indexed_file(tmp_path):
    p = tmp_path / "f.mcap"
    write_file(p, n=2000, chunk_size=4 << 10)
    full = library_messages(p)
    t = tmp_path / "t.mcap"
    t.write_bytes(p.read_bytes()[: int(p.stat().st_size * 0.6)])
    res = recover.recover(t)
    out = tmp_path / "t.recovered.mcap"
    assert res["output"] == str(out) and not res["input_complete"]
    got = library_messages(out)
    assert got == full[:len(got)] and len(got) == res["messages"] > 0
    with open(out, "rb") as f:
        r = make_reader(f)
        assert r.get_summary().statistics.message_count == len(got)
        assert {m.name for m in r.iter_metadata()} == {"run", "recovery"}
    with pytest.raises(FileExistsError):
        recover.recover(t)                      # never overwrites
    with pytest.raises(ValueError):
        recover.recover(t, t)


def test_recover_complete_file_is_identical(tmp_path):
    p = tmp_path / "f.mcap"
    write_file(p)
    res = recover.recover(p, tmp_path / "copy.mcap")
    assert res["input_complete"] and res["problems"] == []
    assert library_messages(tmp_path / "copy.mcap") == library_messages(p)


def test_recover_keeps_attachments_times(tmp_path):
    p = tmp_path / "f.mcap"
    with open(p, "wb") as f:
        w = Writer(f)
        w.start(profile="", library="test")
        w.add_attachment(create_time=1_700_000_000_123_456_789, log_time=1_800_000_000_000_000_001,
                         name="config/fw.toml", media_type="text/plain", data=b"period_ns = 3000000\n")
        w.finish()
    recover.recover(p, tmp_path / "r.mcap")
    with open(tmp_path / "r.mcap", "rb") as f:
        (a,) = list(make_reader(f).iter_attachments())
    assert (a.create_time, a.log_time, a.name, a.media_type, a.data) == (
        1_700_000_000_123_456_789, 1_800_000_000_000_000_001, "config/fw.toml", "text/plain", b"period_ns = 3000000\n")
