"""`allegro-log export`: a recording in the formats of the lab's own tools.

- `--candump`: the raw CAN frames as `candump -L` text (python-can's CanutilsLogWriter), for
  `canplayer -I FILE` onto a bus, `cantools decode protocol/allegro_v4.dbc`, SavvyCAN, ...
  Each line keeps the kernel receive time and the recorded interface (`--interface` renames it,
  e.g. to replay a can0 recording onto vcan0). Error frames are the controller's reports and
  cannot be sent, so they are left out unless `--error-frames` (python-can then writes them with
  the generic bus-error ID).
- `--lcmlog`: every LCM channel (CAN frames included, as lcmt_can_frame on `can/<interface>`)
  as an LCM log for `lcm-logplayer` / `lcm-logplayer-gui`, each event at its receive time. The
  mirrors are not LCM and are left out.

Neither touches the input; an existing output is an error (FileExistsError).
"""
from __future__ import annotations

import re
from pathlib import Path

import can
import lcm

from . import can_frames, mcap_scan
from .load import channel_type


def default_output(path: Path, kind: str) -> Path:
    return path.with_name(path.stem + {"candump": ".candump.log", "lcmlog": ".lcmlog"}[kind])


def _is_can(ch) -> bool:
    return ch.topic.startswith(can_frames.TOPIC_PREFIX) and ch.message_encoding == "lcm"


def export_candump(path, out, interface: str | None = None, error_frames: bool = False) -> dict:
    """Write the CAN frames of `path` to `out` as candump -L text; returns counts and problems."""

    path, out = Path(path), Path(out)
    scan = mcap_scan.Scan(path=path, size=0)
    counts = {"frames": 0, "error_frames_left_out": 0}
    frame_types: dict[int, object] = {}
    with open(out, "x") as f:
        writer = can.CanutilsLogWriter(f)
        for m in mcap_scan.iter_messages(path, None, scan):
            ch = m.channel
            if not _is_can(ch):
                continue
            t = frame_types.get(ch.id)
            if t is None:
                t = frame_types[ch.id] = channel_type(scan, ch)
            frame = t.decode(m.data)
            if frame.is_error and not error_frames:
                counts["error_frames_left_out"] += 1
                continue
            msg = can_frames.to_python_can(frame)
            msg.channel = interface or ch.metadata.get("can_interface") or ch.topic[len(can_frames.TOPIC_PREFIX):]
            msg.is_rx = True
            writer.on_message_received(msg)
            counts["frames"] += 1
        writer.stop()
    return {"input": str(path), "output": str(out), **counts, "problems": list(scan.problems)}


def export_lcmlog(path, out, channels: str | None = None) -> dict:
    """Write the LCM channels of `path` (all, or those matching the regex `channels`) to `out`
    as an LCM log; returns counts and problems."""

    path, out = Path(path), Path(out)
    if out.exists():
        raise FileExistsError(0, "exists", str(out))
    inc = re.compile(channels) if channels else None
    scan = mcap_scan.Scan(path=path, size=0)
    per_channel: dict[str, int] = {}
    log = lcm.EventLog(str(out), "w", overwrite=False)
    try:
        for m in mcap_scan.iter_messages(path, None, scan):
            ch = m.channel
            if ch.message_encoding != "lcm" or (inc and not inc.fullmatch(ch.topic)):
                continue
            log.write_event(m.log_time // 1000, ch.topic, m.data)   # LCM logs count microseconds
            per_channel[ch.topic] = per_channel.get(ch.topic, 0) + 1
    finally:
        log.close()
    return {"input": str(path), "output": str(out), "events": sum(per_channel.values()),
            "per_channel": per_channel, "problems": list(scan.problems)}
