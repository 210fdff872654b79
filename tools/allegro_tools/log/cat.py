"""`allegro-log cat`: the messages of a recording, decoded, as text or JSON lines."""
from __future__ import annotations

import base64
import json
from fnmatch import fnmatchcase
from pathlib import Path
from typing import Iterator

from . import foxglove_json, mcap_scan
from .lcm_types import to_jsonable
from .load import channel_type


_protobuf_decoders: dict = {}


def decoded(scan: mcap_scan.Scan, m: mcap_scan.Message):
    """(type name, JSON-ready payload) of one message; raw bytes as base64 when not decodable."""
    ch = m.channel
    schema = scan.schemas.get(ch.schema_id)
    if ch.message_encoding == "json":
        try:
            return (schema.name if schema else ""), json.loads(m.data)
        except ValueError:
            pass
    if ch.message_encoding == "protobuf" and schema is not None:
        try:
            key = (schema.name, bytes(schema.data))
            dec = _protobuf_decoders.get(key)
            if dec is None:
                dec = _protobuf_decoders[key] = foxglove_json.decoder(schema)
            return schema.name, foxglove_json.to_foxglove_json(dec(m.data))
        except Exception:  # a damaged message or schema: shown raw below
            pass
    t = channel_type(scan, ch)
    if t is not None:
        try:
            return t.name, to_jsonable(t.decode(m.data))
        except Exception:  # lcm-gen raises ValueError / struct.error on corrupt bytes
            pass
    return (schema.name if schema else ""), {"raw_base64": base64.b64encode(m.data).decode(),
                                             "lcm_fingerprint": m.data[:8].hex()}


def iter_records(path, channels=None, start_ns=None, end_ns=None, scan=None) -> Iterator[dict]:
    """One dict per message in file order; `channels` are topic names or glob patterns."""
    scan = scan if scan is not None else mcap_scan.Scan(path=Path(path), size=0)
    for m in mcap_scan.iter_messages(path, None, scan):
        if channels and not any(fnmatchcase(m.channel.topic, c) for c in channels):
            continue
        if (start_ns is not None and m.log_time < start_ns) or (end_ns is not None and m.log_time >= end_ns):
            continue
        type_name, data = decoded(scan, m)
        yield {"topic": m.channel.topic, "log_time_ns": m.log_time, "publish_time_ns": m.publish_time,
               "type": type_name, "data": data}


def format_line(rec: dict, as_json: bool) -> str:
    if as_json:
        return json.dumps(rec, separators=(",", ":"), allow_nan=False, default=str)
    body = json.dumps(rec["data"], separators=(",", ":"), default=str)
    if len(body) > 400:
        body = body[:400] + "..."
    return f"{rec['log_time_ns'] / 1e9:.6f} {rec['topic']} [{rec['type'] or 'raw'}] {body}"
