"""`allegro-log record`: every LCM channel and the raw CAN traffic of one run into one MCAP file.

Shape: two receive threads (LCM, CAN) that only timestamp and enqueue, and one writer (the
caller's thread) that owns the mcap Writer, which is not thread-safe (mcap 1.6, mcap/writer.py).
Loss is avoided where it happens (LCM's lcm.c keeps 30 messages per subscription, then drops the
new ones): the LCM subscription queue is raised from 30 to `queue_capacity`, the udpm socket
buffer is requested large, and the writer's backlog is bounded only by `max_backlog` (what it drops there is counted). Durability: the writer flushes
(finishes the open chunk, writes it, fsyncs) every `flush_interval_s`, so a SIGKILL or power loss
costs at most that much; a stop request finishes the file with its index.
"""
from __future__ import annotations

import dataclasses
import datetime as dt
import json
import os
import queue
import shutil
import sys
import threading
import time
from pathlib import Path

import lcm
from allegro_lcm import lcmt_recorder_status
from allegro_protocol import channels
from allegro_protocol.lcm_route import NotLocalError, require_local
from allegro_protocol.lcm_url import effective_url
from allegro_protocol.runnable import command
from mcap.writer import CompressionType, Writer

from .. import sd_notify
from . import can_frames, run_info
from . import mirrors as mirror_lib
from .lcm_types import registry
from .live import LiveView
from .sequence_gaps import GapTracker

STATUS_CHANNEL = channels.RECORDER_STATUS
LIBRARY = "allegro-log record (mcap python)"
MAX_MCAP_TIME_NS = (1 << 64) - 1   # MCAP times are uint64 ns
STATE_RECORDING, STATE_STOPPING, STATE_FAILED = (lcmt_recorder_status.STATE_RECORDING, lcmt_recorder_status.STATE_STOPPING,
                                                  lcmt_recorder_status.STATE_FAILED)



def publish_time_ns(utime_us: int | None, log_time_ns: int) -> int:
    """The MCAP publish time of a message: the sender's utime when it is one MCAP can hold (a
    uint64 of ns after the epoch), else the receive time. Anyone can send any bytes on a channel:
    a negative or huge utime must not end the recording (struct.error in the MCAP writer)."""
    if utime_us is None or utime_us <= 0 or utime_us * 1000 > MAX_MCAP_TIME_NS:
        return log_time_ns
    return utime_us * 1000

class RecorderError(Exception):
    """A reason the recording cannot start or had to stop (unwritable directory, disk full, ...)."""


@dataclasses.dataclass(frozen=True)
class RecorderConfig:
    experiment: str = "run"
    out_dir: Path = run_info.DEFAULT_LOG_DIR
    out_path: Path | None = None             # explicit file instead of out_dir/<time>_<experiment>.mcap
    lcm_url: str = ""                        # "" = $LCM_DEFAULT_URL or the LCM default udpm group
    channels: str = ".*"                     # LCM channel regex
    can_interface: str | None = None         # a bus spec (allegro_tools.can_bus): vcan0, slcan:socket://...
    can_name: str | None = None              # recorded as can/<name>; default: the SocketCAN interface
    queue_capacity: int = 200_000            # per LCM subscription [messages]; liblcm default is 30
    recv_buf_bytes: int = 8 << 20            # udpm SO_RCVBUF request [bytes]; Linux keeps 208 KiB otherwise
    max_backlog: int = 5_000_000             # messages received but not yet written, before dropping
    flush_interval_s: float = 0.5
    fsync: bool = True
    chunk_size_bytes: int = 4 << 20
    mirrors: bool = True
    ellipsoid_m_per_n_per_m: float = mirror_lib.DEFAULT_ELLIPSOID_M_PER_N_PER_M
    hand_view_period_s: float = 0.1          # hand frames from the hand state (MuJoCo kinematics); 0 = off
    hand_model_period_s: float = 0.0         # the hand's meshes (~0.35 MB, 0.15 MB in zstd) again after this; 0 = once per
                                             # channel: Foxglove shows the latest when seeking, the live view resends them
    live: bool = False                       # serve the mirrors on Foxglove's WebSocket protocol too
    live_host: str = "127.0.0.1"
    live_port: int = 8765                    # 0 = any free port (Recorder.live_port says which)
    status_channel: str = STATUS_CHANNEL
    status_period_s: float = 1.0
    min_free_bytes: int = 64 << 20           # stop cleanly (finish the file) below this much free space
    duration_s: float | None = None
    metadata: tuple[tuple[str, str], ...] = ()   # extra key=value pairs for the "run" metadata
    attachments: tuple[Path, ...] = ()           # config files stored verbatim in the file
    argv: tuple[str, ...] = ()


def effective_lcm_url(url: str, recv_buf_bytes: int) -> str:
    """The URL to open: the default when empty, with recv_buf_size added to a udpm URL lacking it."""
    url = effective_url(url)
    if url.startswith(("udpm://", "mpudpm://")) and "recv_buf_size=" not in url and recv_buf_bytes > 0:
        url += ("&" if "?" in url else "?") + f"recv_buf_size={recv_buf_bytes}"
    return url


def output_path(cfg: RecorderConfig, now: dt.datetime) -> Path:
    if cfg.out_path is not None:
        return Path(cfg.out_path)
    return run_info.unique_path(Path(cfg.out_dir), run_info.run_file_name(cfg.experiment, now))


@dataclasses.dataclass
class Counters:
    lcm_messages: int = 0
    can_frames: int = 0
    can_error_frames: int = 0
    mirror_messages: int = 0
    decode_errors: int = 0
    dropped: int = 0
    status_sequence: int = 0
    last_flush_ns: int = 0


class Recorder:
    """One recording. `run(stop)` blocks until `stop` is set, the duration or the source ends."""

    def __init__(self, cfg: RecorderConfig, lc=None, can_bus=None, log=None):
        self.cfg = cfg
        self.log = log or (lambda s: print(s, file=sys.stderr, flush=True))
        self.types = registry()
        self.started = dt.datetime.now(dt.timezone.utc)
        self.path = output_path(cfg, self.started)
        self.url = effective_lcm_url(cfg.lcm_url, cfg.recv_buf_bytes)
        self.counters = Counters()
        self.gaps = GapTracker()
        self.error = ""
        self.state = STATE_RECORDING
        self._q: queue.SimpleQueue = queue.SimpleQueue()
        self._threads_stop = threading.Event()
        self._source_ended = threading.Event()
        self._threads: list[threading.Thread] = []
        self._can_dropped_at_start = can_frames.interface_rx_dropped(cfg.can_interface) if cfg.can_interface else -1
        # the bus the frames are recorded under (topic can/<name>, metadata can_interface); once,
        # not per frame. A bad spec is named when the bus is opened.
        try:
            self.can_name = (cfg.can_name or can_frames.bus_name(cfg.can_interface)) if cfg.can_interface else ""
        except ValueError:
            self.can_name = cfg.can_interface or ""
        self._schemas: dict[str, int] = {}
        self._channels: dict[tuple, int] = {}
        self._channel_seq: dict[int, int] = {}
        self._hand_view_ns: dict[str, int] = {}   # LCM channel -> log time of its last hand view
        self._hand_model_ns: dict[str, int] = {}  # LCM channel -> log time of its last hand meshes
        self._file = self._open_file()
        self._own_can = can_bus is None and bool(cfg.can_interface)
        self.can_bus = None
        self._live = None
        try:  # a setup error leaves nothing behind: no half-written file, no open bus, no server
            self.lc = lc if lc is not None else self._open_lcm()
            self.can_bus = self._open_can() if self._own_can else can_bus
            self._subscribe()
            self._writer = Writer(self._file, chunk_size=cfg.chunk_size_bytes, compression=CompressionType.ZSTD)
            self._writer.start(profile="", library=LIBRARY)
            self._write_start_metadata()
            if cfg.live:
                self._live = self._open_live()
        except Exception:
            self._file.close()
            self.path.unlink(missing_ok=True)
            if self._own_can and self.can_bus is not None:
                self.can_bus.shutdown()
            raise

    @property
    def live_port(self) -> int | None:
        """The port of the live view's WebSocket server, None without --live."""
        return self._live.port if self._live is not None else None

    # -- setup -------------------------------------------------------------------------------

    def _open_file(self):
        d = self.path.parent
        try:
            d.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise RecorderError(f"cannot create log directory {d}: {e.strerror}") from None
        free = shutil.disk_usage(d).free
        if free < self.cfg.min_free_bytes:
            raise RecorderError(f"only {free / 1e6:.1f} MB free on the file system of {d}; "
                                f"need at least {self.cfg.min_free_bytes / 1e6:.0f} MB (--min-free-mb)")
        try:
            return open(self.path, "xb")
        except FileExistsError:
            raise RecorderError(f"{self.path} exists; refusing to overwrite a recording") from None
        except OSError as e:
            raise RecorderError(f"cannot create {self.path}: {e.strerror}") from None

    def _open_lcm(self):
        try:
            require_local(self.url, "allegro-log record")
        except NotLocalError as e:
            raise RecorderError(str(e)) from None
        try:
            lc = lcm.LCM(self.url)
        except RuntimeError as e:
            raise RecorderError(f"cannot open LCM at {self.url!r} ({e}); for udpm on a machine without "
                                f"a network, a multicast route is needed: ip route add 224.0.0.0/4 dev lo") from None
        return lc

    def _open_live(self):
        if not self.cfg.mirrors:
            raise RecorderError("--live serves the mirrors: it cannot be used with --no-mirrors")
        try:
            return LiveView(self.cfg.live_host, self.cfg.live_port)
        except Exception as e:  # the SDK raises its own error types (address in use, bad host)
            raise RecorderError(f"cannot serve the live view on {self.cfg.live_host}:{self.cfg.live_port}: {e}") from None

    def _open_can(self):
        try:
            return can_frames.open_recording_bus(self.cfg.can_interface)
        except (OSError, ValueError, can_frames.CanError) as e:
            raise RecorderError(f"cannot open CAN interface {self.cfg.can_interface!r}: {e}") from None

    def _write_start_metadata(self):
        run = run_info.run_metadata(self.cfg.experiment, list(self.cfg.argv) or sys.argv, self.started)
        run.update({"lcm_url": self.url, "can_interface": self.can_name, "file": self.path.name})
        if self.cfg.can_interface and self.cfg.can_interface != self.can_name:
            run["can_bus"] = self.cfg.can_interface   # how vcan0 reached the recorder (the split rig's line)
        run.update(dict(self.cfg.metadata))
        self._writer.add_metadata("run", run)
        self._writer.add_metadata("versions", run_info.versions())
        cfg = {f.name: str(getattr(self.cfg, f.name)) for f in dataclasses.fields(self.cfg)}
        self._writer.add_metadata("recorder_config", cfg)
        for p in self.cfg.attachments:
            try:
                data = Path(p).read_bytes()
            except OSError as e:
                raise RecorderError(f"cannot read --attach {p}: {e.strerror}") from None
            t = time.time_ns()
            self._writer.add_attachment(create_time=t, log_time=t, name=f"config/{Path(p).name}",
                                        media_type="text/plain", data=data)

    # -- receive threads (only timestamp and enqueue) -----------------------------------------

    def _on_lcm(self, channel: str, data: bytes):
        if self._q.qsize() >= self.cfg.max_backlog:
            self.counters.dropped += 1
            return
        self._q.put((time.time_ns(), channel, data))

    def _subscribe(self):
        # at construction, so nothing published between "recorder ready" and run() is missed
        self._sub = self.lc.subscribe(self.cfg.channels, self._on_lcm)
        self._sub.set_queue_capacity(self.cfg.queue_capacity)

    def _lcm_loop(self):
        try:
            while not self._threads_stop.is_set():
                self.lc.handle_timeout(100)
        except OSError as e:
            if self.url.startswith("file://"):
                self._source_ended.set()   # a log-file source raises at its end (LCM's file provider)
            else:
                self._fail(f"LCM receive failed: {e}")
        finally:
            self.lc.unsubscribe(self._sub)

    def _can_loop(self):
        bus = self.can_bus
        while not self._threads_stop.is_set():
            try:
                msg = bus.recv(timeout=0.1)
            except Exception as e:  # python-can raises CanOperationError etc.
                self._fail(f"CAN receive on {self.cfg.can_interface} failed: {e}")
                return
            if msg is None:
                continue
            if self._q.qsize() >= self.cfg.max_backlog:
                self.counters.dropped += 1
                continue
            self._q.put((int(round(msg.timestamp * 1e9)), None, msg))

    # -- writer --------------------------------------------------------------------------------

    def _schema_id(self, name: str, encoding: str, data: bytes) -> int:
        sid = self._schemas.get(name)
        if sid is None:
            sid = self._schemas[name] = self._writer.register_schema(name=name, encoding=encoding, data=data)
        return sid

    def _channel_id(self, key: tuple, topic: str, encoding: str, schema_id: int, metadata: dict) -> int:
        cid = self._channels.get(key)
        if cid is None:
            cid = self._channels[key] = self._writer.register_channel(
                topic=topic, message_encoding=encoding, schema_id=schema_id, metadata=metadata)
        return cid

    def _add(self, cid: int, log_time: int, publish_time: int, data: bytes):
        seq = self._channel_seq.get(cid, 0)
        self._channel_seq[cid] = seq + 1
        self._writer.add_message(cid, log_time=log_time, publish_time=publish_time, data=data,
                                 sequence=seq & 0xFFFFFFFF)

    def _write_lcm(self, t_ns: int, channel: str, data: bytes):
        t = self.types.identify(data)
        fp = bytes(data[:8]).hex()
        if t is None:  # unknown type: raw bytes, still channel + fingerprint
            cid = self._channel_id((channel, fp), channel, "lcm", 0,
                                   {"lcm_fingerprint": fp, "lcm_type": "unknown"})
            self._add(cid, t_ns, t_ns, data)
            self.counters.lcm_messages += 1
            return
        sid = self._schema_id(t.name, "lcm", t.schema_text.encode())
        cid = self._channel_id((channel, fp), channel, "lcm", sid,
                               {"lcm_fingerprint": fp, "lcm_type": t.name})
        self._add(cid, t_ns, publish_time_ns(t.utime_of(data), t_ns), data)
        self.counters.lcm_messages += 1
        seq = t.sequence_of(data) if t.sequence_contiguous else None
        if seq is not None:  # None: a message too short for its type (kept raw, decoding will say)
            missing = self.gaps.observe(channel, seq)
            if missing and self.gaps.channels[channel].gaps <= 10:
                self.log(f"allegro-log record: {missing} message(s) missing on {channel} before sequence {seq}")
        if self.cfg.mirrors and mirror_lib.is_mirrored(t.short_name):
            self._write_mirrors(t, channel, data, t_ns)

    def _write_mirrors(self, t, channel: str, data: bytes, t_ns: int):
        try:
            msg = t.decode(data)
            ms = mirror_lib.mirrors_for(t.short_name, msg, t_ns, channel, self.cfg.ellipsoid_m_per_n_per_m)
            if t.short_name == "lcmt_allegro_state" and self._hand_view_due(channel, t_ns):
                view = mirror_lib.hand_view(msg, t_ns, channel)
                # the meshes with the first frames there are (not with a state of non-finite angles)
                if view and _due(self._hand_model_ns, channel, t_ns, self.cfg.hand_model_period_s, first=True):
                    view.append(mirror_lib.hand_model(t_ns, channel))
                ms += view
            encoded = [m.encode() for m in ms]
        except Exception as e:  # lcm-gen decode raises ValueError/struct.error; a bad message must not stop recording
            self.counters.decode_errors += 1
            if self.counters.decode_errors <= 10:
                self.log(f"allegro-log record: cannot decode a {t.short_name} for its mirror: {e}")
            return
        for m, payload in zip(ms, encoded):
            sid = self._schema_id(m.schema_name, m.schema_encoding, m.schema_data)
            cid = self._channel_id((m.topic, m.schema_name), m.topic, m.message_encoding, sid,
                                   {"mirror_of": channel, "mirror_of_type": t.name})
            self._add(cid, t_ns, t_ns, payload)
            self.counters.mirror_messages += 1
            if self._live is not None:
                self._live.publish(m, payload, t_ns)

    def _hand_view_due(self, channel: str, t_ns: int) -> bool:
        return _due(self._hand_view_ns, channel, t_ns, self.cfg.hand_view_period_s)

    def _write_can(self, t_ns: int, msg):
        frame_t = self.types.for_schema_name("allegro_lcm.lcmt_can_frame")
        if frame_t is None:
            raise RecorderError("allegro_lcm.lcmt_can_frame is missing; run `make build`")
        frame = can_frames.to_lcm(msg, frame_t.cls)
        sid = self._schema_id(frame_t.name, "lcm", frame_t.schema_text.encode())
        name = self.can_name or str(msg.channel or "can")
        topic = can_frames.TOPIC_PREFIX + name
        cid = self._channel_id(("can", topic), topic, "lcm", sid,
                               {"lcm_fingerprint": frame_t.fingerprint_hex, "lcm_type": frame_t.name,
                                "can_interface": name})
        self._add(cid, t_ns, t_ns, frame.encode())
        self.counters.can_frames += 1
        self.counters.can_error_frames += int(frame.is_error)

    def _write_item(self, item):
        t_ns, channel, payload = item
        if channel is None:
            self._write_can(t_ns, payload)
        else:
            self._write_lcm(t_ns, channel, payload)

    def _flush(self):
        self._writer.flush()
        if self.cfg.fsync:
            os.fsync(self._file.fileno())
        self.counters.last_flush_ns = time.time_ns()

    def _fail(self, why: str):
        if not self.error:
            self.error = why
        self.state = STATE_FAILED
        self._threads_stop.set()

    def _publish_status(self):
        c = self.counters
        s = lcmt_recorder_status()
        s.utime = time.time_ns() // 1000
        s.sequence = c.status_sequence
        c.status_sequence += 1
        s.state, s.path, s.experiment, s.error = self.state, str(self.path), self.cfg.experiment, self.error
        s.lcm_messages, s.can_frames, s.can_error_frames = c.lcm_messages, c.can_frames, c.can_error_frames
        try:
            s.bytes_written = os.fstat(self._file.fileno()).st_size
            s.disk_free_bytes = shutil.disk_usage(self.path.parent).free
        except (OSError, ValueError):
            s.bytes_written, s.disk_free_bytes = -1, -1
        s.backlog = self._q.qsize()
        s.dropped = c.dropped
        s.can_rx_dropped = self._can_rx_dropped()
        s.sequence_gaps, s.sequence_lost = self.gaps.gaps, self.gaps.lost
        s.last_flush_utime = c.last_flush_ns // 1000
        try:
            self.lc.publish(self.cfg.status_channel, s.encode())
        except OSError:
            pass  # status is advisory; the recording goes on
        return s

    def _can_rx_dropped(self) -> int:
        """Frames the CAN interface dropped since the start (-1 unknown); see can_frames."""
        if self._can_dropped_at_start < 0:
            return -1
        now = can_frames.interface_rx_dropped(self.cfg.can_interface)
        return now - self._can_dropped_at_start if now >= 0 else -1

    def summary(self) -> dict:
        c = self.counters
        return {"file": str(self.path), "lcm_messages": c.lcm_messages, "can_frames": c.can_frames,
                "can_error_frames": c.can_error_frames, "can_interface_rx_dropped": self._can_rx_dropped(),
                "mirror_messages": c.mirror_messages,
                "decode_errors": c.decode_errors, "dropped_by_recorder": c.dropped,
                "sequence_gaps": self.gaps.gaps, "sequence_lost": self.gaps.lost,
                "gaps_per_channel": self.gaps.summary(), "error": self.error,
                "ended_utc": dt.datetime.now(dt.timezone.utc).isoformat()}

    def run(self, stop: threading.Event) -> dict:
        """Record until `stop`; finish the file; return the summary (summary['error'] != '' on failure)."""
        # The LCM thread needs the GIL once per message; with the default 5 ms switch interval a
        # busy writer starves it and the kernel socket buffer overflows at a few 10k msg/s.
        sys.setswitchinterval(min(sys.getswitchinterval(), 2e-4))
        self._threads.append(threading.Thread(target=self._lcm_loop, name="lcm-rx", daemon=True))
        if self.can_bus is not None:
            self._threads.append(threading.Thread(target=self._can_loop, name="can-rx", daemon=True))
        for th in self._threads:
            th.start()
        # under systemd (allegro-recorder.service, Type=notify): ready once subscribed with the file
        # open; the watchdog is pinged by this writer loop only, so a writer that stops writing
        # (a hung disk, a deadlock) is restarted
        sd_notify.notify(f"READY=1\nSTATUS=recording to {self.path}")
        watchdog_s = sd_notify.watchdog_period_s()
        t0 = time.monotonic()
        next_flush = t0 + self.cfg.flush_interval_s
        next_status = t0
        next_ping = t0
        deadline = t0 + self.cfg.duration_s if self.cfg.duration_s else None
        try:
            while not (stop.is_set() or self._threads_stop.is_set() or self._source_ended.is_set()):
                now = time.monotonic()
                if deadline is not None and now >= deadline:
                    break
                if watchdog_s is not None and now >= next_ping:
                    sd_notify.notify("WATCHDOG=1")
                    next_ping = now + watchdog_s / 4
                timeout = max(0.0, min(next_flush, next_status) - now)
                try:
                    item = self._q.get(timeout=min(timeout, 0.2))
                except queue.Empty:
                    item = None
                if item is not None:
                    self._write_item(item)
                    self._drain_until(min(next_flush, next_status))
                now = time.monotonic()
                if now >= next_flush:
                    self._flush()
                    next_flush = now + self.cfg.flush_interval_s
                if now >= next_status:
                    self._publish_status()
                    next_status = now + self.cfg.status_period_s
                    if shutil.disk_usage(self.path.parent).free < self.cfg.min_free_bytes:
                        self._fail(f"free space on {self.path.parent} fell below "
                                   f"{self.cfg.min_free_bytes / 1e6:.0f} MB; stopped and finished the file")
            sd_notify.notify("STOPPING=1")
            return self._finish()
        except OSError as e:  # disk full or I/O error while writing: what was flushed stays readable
            self._fail(f"writing {self.path} failed: {e.strerror or e}; everything up to the last flush "
                       f"is intact, `{command('allegro-log', 'recover', self.path)}` makes the file indexed again")
            self._abort()
            return self.summary()

    def _drain_until(self, t_mono: float, check_every: int = 64):
        """Write what is queued, but look at the clock every few messages: a long backlog (a slow
        machine, a burst) must not postpone the flush, which bounds what a SIGKILL can cost."""
        while True:
            for _ in range(check_every):
                try:
                    item = self._q.get_nowait()
                except queue.Empty:
                    return
                self._write_item(item)
            if time.monotonic() >= t_mono:
                return

    def _stop_threads(self):
        self._threads_stop.set()
        for th in self._threads:
            th.join(timeout=5)

    def _finish(self) -> dict:
        if self.state != STATE_FAILED:
            self.state = STATE_STOPPING
        self._publish_status()
        self._stop_threads()
        while True:
            try:
                self._write_item(self._q.get_nowait())
            except queue.Empty:
                break
        if self._own_can:
            self.can_bus.shutdown()
        if self._live is not None:
            self._live.close()
        summary = self.summary()
        self._writer.add_metadata("recording_summary", {k: json.dumps(v) if not isinstance(v, str) else v
                                                         for k, v in summary.items()})
        self._writer.finish()
        self._file.flush()
        if self.cfg.fsync:
            os.fsync(self._file.fileno())
        self._file.close()
        return summary

    def _abort(self):
        self._stop_threads()
        if self._live is not None:
            self._live.close()
        try:
            self._file.close()
        except OSError:
            pass  # the data that made it to disk is what is left; nothing more can be written


def _due(last_ns: dict[str, int], channel: str, t_ns: int, period_s: float, first: bool = False) -> bool:
    """Pacing per channel: True (and noted) when `period_s` has passed since the last True; a
    period <= 0 is never due, except for the first time when `first`."""
    last = last_ns.get(channel)
    period_ns = int(period_s * 1e9)
    if last is None:
        if period_ns <= 0 and not first:
            return False
    elif period_ns <= 0 or t_ns - last < period_ns:
        return False
    last_ns[channel] = t_ns
    return True
