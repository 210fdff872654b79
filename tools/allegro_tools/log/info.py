"""`allegro-log info`: what a recording holds - channels, counts, rates, duration, gaps, problems."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from . import mcap_scan
from .load import channel_type
from .sequence_gaps import gaps_of


def info(path) -> dict:
    """Everything `info` prints, as plain data (this is the --json output)."""
    scan = mcap_scan.Scan(path=Path(path), size=0)
    per: dict[int, dict] = {}
    for cid, b in mcap_scan.iter_blocks(path, None, scan):
        d = per.setdefault(cid, {"t": [], "seq": []})
        d["t"].append(b.log_time_ns)
        ch = scan.channels.get(cid)
        t = channel_type(scan, ch) if ch is not None else None
        if t is not None and t.sequence_contiguous and b.data.shape[1] >= t.sequence_offset + 8:
            d["seq"].append(np.ascontiguousarray(b.data[:, t.sequence_offset:t.sequence_offset + 8])
                            .view(">i8").reshape(-1))
    channels, t_min, t_max, total = [], None, None, 0
    for cid, d in sorted(per.items(), key=lambda kv: scan.channels[kv[0]].topic if kv[0] in scan.channels else ""):
        ch = scan.channels.get(cid)
        t = np.sort(np.concatenate(d["t"]))
        n = len(t)
        total += n
        t_min = t[0] if t_min is None else min(t_min, t[0])
        t_max = t[-1] if t_max is None else max(t_max, t[-1])
        span = (t[-1] - t[0]) / 1e9 if n > 1 else 0.0
        dt = np.diff(t) / 1e9 if n > 1 else np.zeros(0)
        schema = scan.schemas.get(ch.schema_id) if ch else None
        row = {"topic": ch.topic if ch else f"<channel {cid}>", "type": schema.name if schema else "",
               "encoding": ch.message_encoding if ch else "", "messages": n,
               "rate_hz": round((n - 1) / span, 3) if span > 0 else None,
               "max_interval_s": round(float(dt.max()), 6) if len(dt) else None}
        if d["seq"]:
            s = np.concatenate(d["seq"])
            order = np.argsort(np.concatenate(d["t"]), kind="stable")
            gaps, lost, restarts = gaps_of(s[order])
            row.update({"sequence_gaps": gaps, "sequence_lost": lost, "sequence_restarts": restarts})
        channels.append(row)
    meta = {m.name: dict(m.metadata) for m in scan.metadata}
    return {"file": str(path), "size_bytes": scan.size, "complete": scan.complete,
            "library": scan.library, "compression": sorted(scan.compression), "chunks": scan.chunks,
            "chunks_unreadable": scan.chunks_skipped, "messages": total,
            "start_ns": int(t_min) if t_min is not None else None,
            "end_ns": int(t_max) if t_max is not None else None,
            "duration_s": round((t_max - t_min) / 1e9, 3) if total else 0.0,
            "channels": channels, "metadata": meta,
            "attachments": [{"name": a.name, "media_type": a.media_type, "bytes": len(a.data)}
                            for a in scan.attachments],
            "problems": scan.problems}


def format_text(d: dict) -> str:
    run = d["metadata"].get("run", {})
    lines = [f"file:        {d['file']} ({d['size_bytes'] / 1e6:.2f} MB, "
             f"{'complete' if d['complete'] else 'NOT FINISHED / DAMAGED'})",
             f"experiment:  {run.get('experiment', '?')}   started {run.get('started_utc', '?')}   "
             f"git {run.get('git_revision', '?')[:12]}{' (dirty)' if run.get('git_dirty') == 'true' else ''}",
             f"duration:    {d['duration_s']:.3f} s, {d['messages']} messages, {d['chunks']} chunks "
             f"({', '.join(d['compression']) or '-'})"]
    if d["chunks_unreadable"]:
        lines.append(f"unreadable:  {d['chunks_unreadable']} chunk(s)")
    w = max([len(c["topic"]) for c in d["channels"]] + [8])
    lines.append(f"{'channel':<{w}}  {'messages':>9}  {'rate Hz':>9}  {'max gap s':>9}  {'seq lost':>8}  type [encoding]")
    for c in d["channels"]:
        rate = f"{c['rate_hz']:.2f}" if c["rate_hz"] is not None else "-"
        mg = f"{c['max_interval_s']:.4f}" if c["max_interval_s"] is not None else "-"
        lost = str(c["sequence_lost"]) + (f" ({c['sequence_gaps']} gaps)" if c.get("sequence_gaps") else "") \
            if "sequence_lost" in c else "-"
        lines.append(f"{c['topic']:<{w}}  {c['messages']:>9}  {rate:>9}  {mg:>9}  {lost:>8}  "
                     f"{c['type'] or '(raw)'} [{c['encoding']}]")
    summ = d["metadata"].get("recording_summary")
    if summ:
        lines.append(f"recorder:    dropped {summ.get('dropped_by_recorder', '?')}, sequence lost "
                     f"{summ.get('sequence_lost', '?')}, error: {summ.get('error') or 'none'}")
    for a in d["attachments"]:
        lines.append(f"attachment:  {a['name']} ({a['bytes']} bytes)")
    for p in d["problems"]:
        lines.append(f"problem:     {p}")
    return "\n".join(lines)


def dumps(d: dict) -> str:
    return json.dumps(d, indent=2)
