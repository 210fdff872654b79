"""`allegro-log recover`: salvage what is readable of a damaged recording into a valid, indexed file.

A recording killed by SIGKILL or a power loss has no summary or footer, so `mcap.reader` yields
nothing (tested with mcap 1.6: a writer killed with -9); a flipped byte breaks one chunk. The scanner reads every intact chunk
and this writes them again with the mcap Writer: same channels, schemas, metadata, attachments
and messages in file order, plus a "recovery" metadata record saying what was lost.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

from mcap.writer import CompressionType, Writer

from . import mcap_scan

LIBRARY = "allegro-log recover (mcap python)"


def default_output(path: Path) -> Path:
    return path.with_name(path.stem + ".recovered.mcap")


def recover(path, out=None, progress=None) -> dict:
    """Write the readable part of `path` to `out`; return counts and the problems found.

    Never touches the input. Raises FileExistsError instead of overwriting `out`.
    """
    path = Path(path)
    out = Path(out) if out is not None else default_output(path)
    if out.resolve() == path.resolve():
        raise ValueError("the output must be a new file; recover never overwrites its input")
    scan = mcap_scan.Scan(path=path, size=0)
    counts: dict[str, int] = {}
    with open(out, "xb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile="", library=LIBRARY)
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        for m in mcap_scan.iter_messages(path, None, scan):
            ch = m.channel
            cid = channel_ids.get(ch.id)
            if cid is None:
                sid = 0
                if ch.schema_id:
                    s = scan.schemas.get(ch.schema_id)
                    if s is not None:
                        if s.id not in schema_ids:
                            schema_ids[s.id] = w.register_schema(name=s.name, encoding=s.encoding, data=s.data)
                        sid = schema_ids[s.id]
                cid = channel_ids[ch.id] = w.register_channel(topic=ch.topic, message_encoding=ch.message_encoding,
                                                              schema_id=sid, metadata=dict(ch.metadata))
            w.add_message(cid, log_time=m.log_time, publish_time=m.publish_time, data=m.data, sequence=m.sequence)
            counts[ch.topic] = counts.get(ch.topic, 0) + 1
            if progress is not None:
                progress(1)
        for md in scan.metadata:
            w.add_metadata(md.name, dict(md.metadata))
        for a in scan.attachments:
            w.add_attachment(create_time=a.create_time, log_time=a.log_time, name=a.name,
                             media_type=a.media_type, data=a.data)
        result = {"input": str(path), "output": str(out), "input_complete": scan.complete,
                  "messages": sum(counts.values()), "per_channel": counts,
                  "chunks": scan.chunks, "chunks_unreadable": scan.chunks_skipped,
                  "readable_bytes": scan.end_offset, "input_bytes": scan.size, "problems": list(scan.problems)}
        w.add_metadata("recovery", {k: json.dumps(v) if not isinstance(v, str) else v for k, v in result.items()})
        w.finish()
        f.flush()
        os.fsync(f.fileno())
    return result
