"""Python API: a recorded run as numpy arrays, one set of columns per channel.

    from allegro_tools.log.load import load_run
    run = load_run("logs/20261213T101500Z_apple1.mcap", topics=["ALLEGRO_STATE"])
    st = run["ALLEGRO_STATE"]
    t_s = (st.log_time_ns - st.log_time_ns[0]) / 1e9
    q = st["q_rad"]            # (n, 16) float64, bus joint order

Works on unfinished or damaged files too (whatever is readable; `run.problems` says what was not).
JSON mirror channels are skipped unless asked for (they are derived from the LCM channels).
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from . import mcap_scan
from .columns import decode_columns
from .lcm_types import registry


@dataclasses.dataclass
class ChannelData:
    topic: str
    type_name: str                 # schema name ("allegro_lcm.lcmt_allegro_state"), "" if unknown
    message_encoding: str
    log_time_ns: np.ndarray        # (n,) int64, recorder receive time
    publish_time_ns: np.ndarray    # (n,) int64, sender time where the type has `utime`
    fields: dict[str, np.ndarray]  # decoded columns (LCM project types) or {"json": objects} / {"raw": bytes}
    undecodable: int = 0           # messages whose bytes did not decode

    def __getitem__(self, field: str) -> np.ndarray:
        return self.fields[field]

    def __len__(self) -> int:
        return len(self.log_time_ns)


@dataclasses.dataclass
class Run:
    path: Path
    channels: dict[str, ChannelData]
    metadata: dict[str, dict[str, str]]
    problems: list[str]
    complete: bool

    def __getitem__(self, topic: str) -> ChannelData:
        return self.channels[topic]

    def __contains__(self, topic: str) -> bool:
        return topic in self.channels


def channel_type(scan: mcap_scan.Scan, channel):
    """The current lcm-gen class for an MCAP channel, or None (unknown or changed since recording)."""
    if channel.message_encoding != "lcm":
        return None
    schema = scan.schemas.get(channel.schema_id)
    t = registry().for_schema_name(schema.name) if schema is not None else None
    if t is None:
        return None
    fp = channel.metadata.get("lcm_fingerprint")
    return t if fp in (None, t.fingerprint_hex) else None


def load_run(path, topics=None, fields=None, include_json: bool = False, types=None) -> Run:
    """Load `topics` (default: all LCM channels) of a recording; `fields` limits decoded columns.

    types: only channels of these lcm types (short names, e.g. {"lcmt_allegro_state"}).
    """
    scan = mcap_scan.Scan(path=Path(path), size=0)
    parts: dict[int, list] = {}

    def select(ch, schema):
        if ch.message_encoding != "lcm" and not include_json:  # the mirrors (JSON, protobuf)
            return False
        return types is None or (schema is not None and schema.name.rpartition(".")[2] in types)
    for cid, block in mcap_scan.iter_blocks(path, topics, scan, select):
        parts.setdefault(cid, []).append(block)
    channels: dict[str, ChannelData] = {}
    for cid, blocks in parts.items():
        ch = scan.channels[cid]
        schema = scan.schemas.get(ch.schema_id)
        t = channel_type(scan, ch)
        lt, pt, cols_list, bad = [], [], [], 0
        for b in blocks:
            if t is not None:
                cols, ok = decode_columns(t.cls, b.data, fields)
                bad += int((~ok).sum())
            elif ch.message_encoding == "json":
                ok = np.ones(len(b.log_time_ns), bool)
                cols = {"json": np.array([json.loads(bytes(r)) for r in b.data] + [None], dtype=object)[:-1]}
            else:
                ok = np.ones(len(b.log_time_ns), bool)
                cols = {"raw": np.array([bytes(r) for r in b.data] + [None], dtype=object)[:-1]}
            lt.append(b.log_time_ns[ok])
            pt.append(b.publish_time_ns[ok])
            cols_list.append(cols)
        log_t = np.concatenate(lt)
        order = np.argsort(log_t, kind="stable")
        merged = {}
        for k in cols_list[0]:
            arrs = [c[k] for c in cols_list]
            try:
                merged[k] = np.concatenate(arrs)[order]
            except ValueError:  # differing array sizes between blocks (e.g. num_joints changed)
                merged[k] = np.array([x for a in arrs for x in a] + [None], dtype=object)[:-1][order]
        key = ch.topic if ch.topic not in channels else f"{ch.topic}@{schema.name if schema else cid}"
        channels[key] = ChannelData(ch.topic, schema.name if schema else "", ch.message_encoding,
                                    log_t[order], np.concatenate(pt)[order], merged, bad)
    meta = {}
    for m in scan.metadata:
        meta.setdefault(m.name, dict(m.metadata))
    return Run(Path(path), channels, meta, scan.problems, scan.complete)
