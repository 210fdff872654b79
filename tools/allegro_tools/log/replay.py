"""`allegro-log replay`: publish a recording's LCM messages again with their original timing.

Timing is kept against the wall clock (absolute schedule, not sleep-per-gap), so the replay does
not drift however long it runs: message i goes out at start + (t_i - t_0) / speed.
"""
from __future__ import annotations

import dataclasses
import queue
import re
import sys
import threading
import time
from pathlib import Path

from . import can_frames, mcap_scan
from .load import channel_type


@dataclasses.dataclass
class ReplayResult:
    published: int = 0
    can_sent: int = 0
    can_errors: int = 0
    skipped: int = 0
    max_late_s: float = 0.0   # largest lateness of a message against its schedule [s]
    problems: list = dataclasses.field(default_factory=list)


def due_time(log_time_ns: int, first_ns: int, start_wall_s: float, speed: float) -> float:
    """Wall-clock time [s] a message recorded at log_time_ns is published (speed 0 = at once)."""
    if speed <= 0:
        return start_wall_s
    return start_wall_s + (log_time_ns - first_ns) / 1e9 / speed


def prefetch(iterable, maxsize: int = 200_000):
    """Iterate `iterable` in a background thread, so that reading and decompressing the next chunk
    (tens to hundreds of ms) never delays a message that is due now."""
    q: queue.Queue = queue.Queue(maxsize)
    end = object()
    failure = []

    def run():
        try:
            for x in iterable:
                q.put(x)
        except BaseException as e:  # handed to the consumer below
            failure.append(e)
        finally:
            q.put(end)
    threading.Thread(target=run, name="replay-read", daemon=True).start()
    while True:
        x = q.get()
        if x is end:
            if failure:
                raise failure[0]
            return
        yield x


def replay(path, lc, speed: float = 1.0, channels: str | None = None, exclude: str | None = None,
           start_s: float | None = None, end_s: float | None = None, can_bus=None,
           clock=time.time, sleep=time.sleep, stop=None, progress=None) -> ReplayResult:
    """Publish the LCM channels of `path` on `lc` (and CAN frames on `can_bus` when given).

    channels/exclude: regexes on the channel name (full match). start_s/end_s: time range in
    seconds from the first message of the file. The JSON mirror channels are never published.
    """
    path = Path(path)
    inc = re.compile(channels) if channels else None
    exc = re.compile(exclude) if exclude else None
    scan = mcap_scan.Scan(path=path, size=0)
    res = ReplayResult()
    first = None
    t0_wall = None
    frame_types: dict[int, object] = {}
    sys.setswitchinterval(min(sys.getswitchinterval(), 5e-4))  # the reader thread must not delay publishing
    for m in prefetch(mcap_scan.iter_messages(path, None, scan)):
        ch = m.channel
        if first is None:
            first = m.log_time
        rel_s = (m.log_time - first) / 1e9
        if start_s is not None and rel_s < start_s:
            continue
        if end_s is not None and rel_s >= end_s:
            break
        is_can = ch.topic.startswith(can_frames.TOPIC_PREFIX) and ch.message_encoding == "lcm"
        if ch.message_encoding != "lcm" or (is_can and can_bus is None):
            continue
        if not is_can and ((inc and not inc.fullmatch(ch.topic)) or (exc and exc.fullmatch(ch.topic))):
            res.skipped += 1
            continue
        if t0_wall is None:
            t0_wall, first_sel = clock(), m.log_time
        due = due_time(m.log_time, first_sel, t0_wall, speed)
        now = clock()
        if due > now:
            sleep(due - now)
        elif speed > 0:
            res.max_late_s = max(res.max_late_s, now - due)
        if stop is not None and stop.is_set():
            break
        if is_can:
            t = frame_types.get(ch.id)
            if t is None:
                t = frame_types[ch.id] = channel_type(scan, ch)
            frame = t.decode(m.data)
            if frame.is_error:  # error frames are the controller's reports; they cannot be sent
                res.skipped += 1
                continue
            try:
                can_bus.send(can_frames.to_python_can(frame))
                res.can_sent += 1
            except Exception:  # python-can raises CanOperationError on a full TX queue / bus-off
                res.can_errors += 1
        else:
            lc.publish(ch.topic, m.data)
            res.published += 1
        if progress is not None:
            progress(1)
    res.problems = scan.problems
    return res
