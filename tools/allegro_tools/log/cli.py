"""allegro-log: record every run to MCAP; inspect, salvage, replay and analyse recordings.

Exit codes: 0 success, 1 the operation failed or found damage (details on stderr), 2 usage or
setup error (bad arguments, unwritable directory, file not found).
"""
from __future__ import annotations

import argparse
import faulthandler
import json
import re
import signal
import sys
import threading
from pathlib import Path

import lcm
from allegro_protocol import channels
from allegro_protocol.lcm_route import NotLocalError, require_local
from tqdm import tqdm

from . import can_frames, cat, export, info, mcap_scan, recorder, recover, replay, report

EPILOG = """Recordings go to logs/ by default, one file per run named <UTC time>_<experiment>.mcap.
See tools/allegro_tools/log/README.md for the file layout and the Python API."""


def _kv(s: str) -> tuple[str, str]:
    if "=" not in s:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {s!r}")
    k, v = s.split("=", 1)
    return k, v


def _positive(s: str) -> float:
    v = float(s)
    if not v > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {s}")
    return v


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="allegro-log", description=__doc__.split("\n")[0], epilog=EPILOG,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    r = sub.add_parser("record", help="record all LCM channels (and raw CAN) into one MCAP file",
                       description="Record every LCM channel - the project's types decodable, others raw - "
                       "and optionally every frame of a CAN interface into one MCAP file, until SIGINT/SIGTERM "
                       "or --duration. Prints the file name on stdout when done.")
    r.add_argument("-e", "--experiment", default="run", help="experiment name: goes into the file name and metadata")
    r.add_argument("--out-dir", type=Path, default=None, help="directory for the recording (default: logs/ of the checkout)")
    r.add_argument("-o", "--output", type=Path, default=None, help="exact file to write instead (must not exist)")
    r.add_argument("--lcm-url", default="", help="LCM URL (default $LCM_DEFAULT_URL or udpm://239.255.76.67:7667?ttl=0); "
                   "file:///x.lcmlog converts an lcm-logger log and stops at its end")
    r.add_argument("--channels", default=".*", help="regex of LCM channels to record (default: all)")
    r.add_argument("--can", metavar="BUS", default=None,
                   help="also record every frame of this CAN bus: a SocketCAN interface (kernel timestamps, "
                        "error frames) or slcan:<url> (the split rig's monitor line, $ALLEGRO_RIG_CAN_MONITOR)")
    r.add_argument("--can-name", metavar="NAME", default=None,
                   help="record the frames as bus NAME (topic can/NAME; default: the SocketCAN interface's name; "
                        "the split rig's monitor line carries vcan0)")
    r.add_argument("--duration", type=_positive, default=None, help="stop after this many seconds")
    r.add_argument("--no-mirrors", action="store_true",
                   help="skip the JSON mirror channels for Foxglove (the raw LCM channels are always recorded)")
    r.add_argument("--flush-interval", type=_positive, default=0.5,
                   help="seconds between flushes to disk (and fsync): the most a SIGKILL or power loss costs")
    r.add_argument("--no-fsync", action="store_true", help="flush without fsync (faster on slow disks; a power loss may cost more)")
    r.add_argument("--queue-capacity", type=int, default=200_000,
                   help="LCM subscription queue [messages]; liblcm's default of 30 drops bursts")
    r.add_argument("--recv-buf-mb", type=float, default=8.0,
                   help="udpm socket receive buffer to request [MiB]; the kernel clamps it to 2 x net.core.rmem_max")
    r.add_argument("--max-backlog", type=int, default=5_000_000,
                   help="messages waiting to be written before the recorder drops (and counts) new ones")
    r.add_argument("--min-free-mb", type=float, default=64.0,
                   help="refuse to start, or stop and finish the file, below this much free disk space")
    r.add_argument("--meta", type=_kv, action="append", default=[], metavar="KEY=VALUE",
                   help="extra run metadata (repeatable), e.g. --meta object=apple")
    r.add_argument("--attach", type=Path, action="append", default=[], metavar="FILE",
                   help="store a configuration file verbatim in the recording (repeatable)")
    r.add_argument("--ellipsoid-scale", type=_positive, default=None,
                   help="drawing scale of the stiffness ellipsoids [m per N/m] (default 2e-5)")
    r.add_argument("--live", action="store_true",
                   help="also serve the mirrors live on Foxglove's WebSocket protocol (Foxglove: Open connection, "
                        "ws://HOST:PORT)")
    r.add_argument("--live-host", default="127.0.0.1", help="address the live view binds to (default 127.0.0.1: this machine only)")
    r.add_argument("--live-port", type=int, default=8765, help="port of the live view (default 8765; 0 = any free port)")
    r.add_argument("--hand-view-hz", type=float, default=10.0,
                   help="rate of the hand's frames for Foxglove's 3D panel, from the measured joint angles by the "
                        "simulator's MuJoCo model [Hz] (default 10; 0 = none; its meshes go once, with the first)")
    r.add_argument("-q", "--quiet", action="store_true", help="no status line on stderr")

    i = sub.add_parser("info", help="channels, counts, rates, duration, gaps and problems of a recording")
    i.add_argument("file", type=Path)
    i.add_argument("--json", action="store_true", help="machine-readable output")

    c = sub.add_parser("cat", help="print the messages, decoded")
    c.add_argument("file", type=Path)
    c.add_argument("--channel", action="append", default=[], metavar="TOPIC",
                   help="only this topic (glob patterns allowed, repeatable)")
    c.add_argument("--json", action="store_true", help="one JSON object per line")
    c.add_argument("--start", type=float, default=None, help="seconds from the first message")
    c.add_argument("--end", type=float, default=None, help="seconds from the first message")
    c.add_argument("--limit", type=int, default=None, help="stop after this many messages")

    v = sub.add_parser("recover", help="salvage a truncated or damaged recording into a valid, indexed file")
    v.add_argument("file", type=Path)
    v.add_argument("-o", "--output", type=Path, default=None, help="default: FILE with .recovered.mcap")
    v.add_argument("--json", action="store_true")

    p_r = sub.add_parser("replay", help="publish the recorded LCM messages again with the original timing")
    p_r.add_argument("file", type=Path)
    p_r.add_argument("--speed", type=float, default=1.0, help="time factor: 2 = twice as fast, 0 = as fast as possible")
    p_r.add_argument("--channels", default=None, help="regex of channels to publish (default: all LCM channels)")
    p_r.add_argument("--exclude", default=channels.RECORDER_STATUS,
                     help="regex of channels not to publish (default: the recorder's own status)")
    p_r.add_argument("--start", type=float, default=None, help="seconds from the first message")
    p_r.add_argument("--end", type=float, default=None, help="seconds from the first message")
    p_r.add_argument("--lcm-url", default="", help="where to publish (default $LCM_DEFAULT_URL or the LCM default)")
    p_r.add_argument("--can", metavar="IFACE", default=None, help="also send the recorded CAN frames on this interface")

    ex = sub.add_parser("export", help="the recording for the lab's tools: candump -L text (canplayer) or an LCM log (lcm-logplayer)")
    ex.add_argument("file", type=Path)
    kind = ex.add_mutually_exclusive_group(required=True)
    kind.add_argument("--candump", action="store_true", help="the CAN frames as candump -L text (canplayer -I, cantools decode)")
    kind.add_argument("--lcmlog", action="store_true", help="the LCM channels as an LCM log (lcm-logplayer)")
    ex.add_argument("-o", "--output", type=Path, default=None,
                    help="default: FILE without .mcap + .candump.log / .lcmlog")
    ex.add_argument("--interface", default=None, help="--candump: interface name written on each line (default: the recorded one)")
    ex.add_argument("--error-frames", action="store_true", help="--candump: also the error frames (canplayer cannot send them)")
    ex.add_argument("--channels", default=None, help="--lcmlog: regex of channels (default: every LCM channel)")
    ex.add_argument("--json", action="store_true", help="print the counts as JSON")

    rp = sub.add_parser("report", help="write a report folder: summary table and PNG/HTML plots")
    rp.add_argument("file", type=Path)
    rp.add_argument("-o", "--output", type=Path, default=None, help="folder (default: FILE without .mcap + _report)")
    rp.add_argument("--json", action="store_true", help="print the summary as JSON")
    return p


def _err(msg: str) -> None:
    print(f"allegro-log: {msg}", file=sys.stderr, flush=True)


def cmd_record(a) -> int:
    cfg_kwargs = dict(
        experiment=a.experiment, out_path=a.output, lcm_url=a.lcm_url, channels=a.channels,
        can_interface=a.can, can_name=a.can_name, queue_capacity=a.queue_capacity, recv_buf_bytes=int(a.recv_buf_mb * (1 << 20)),
        max_backlog=a.max_backlog, flush_interval_s=a.flush_interval, fsync=not a.no_fsync,
        mirrors=not a.no_mirrors, live=a.live, live_host=a.live_host, live_port=a.live_port,
        min_free_bytes=int(a.min_free_mb * 1e6), duration_s=a.duration,
        metadata=tuple(a.meta), attachments=tuple(a.attach), argv=tuple(sys.argv))
    if a.out_dir is not None:
        cfg_kwargs["out_dir"] = a.out_dir
    if a.hand_view_hz < 0:
        _err(f"--hand-view-hz must be >= 0, got {a.hand_view_hz}")
        return 2
    cfg_kwargs["hand_view_period_s"] = 1.0 / a.hand_view_hz if a.hand_view_hz > 0 else 0.0
    if a.ellipsoid_scale is not None:
        cfg_kwargs["ellipsoid_m_per_n_per_m"] = a.ellipsoid_scale
    cfg = recorder.RecorderConfig(**cfg_kwargs)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, lambda *_: stop.set())
    try:
        r = recorder.Recorder(cfg, log=(lambda s: None) if a.quiet else None)
    except recorder.RecorderError as e:
        _err(str(e))
        return 2
    if not a.quiet:
        _err(f"recording to {r.path} (LCM {r.url}{', CAN ' + a.can if a.can else ''}); Ctrl-C to stop")
    if r.live_port is not None:   # also with -q: it is where to point Foxglove
        _err(f"live view: Foxglove > Open connection > Foxglove WebSocket > ws://{a.live_host}:{r.live_port}")
    s = r.run(stop)
    if not a.quiet:
        _err(f"{s['lcm_messages']} LCM messages, {s['can_frames']} CAN frames "
             f"({s['can_error_frames']} error frames), {s['sequence_lost']} lost in sequence gaps, "
             f"{s['dropped_by_recorder']} dropped by the recorder")
    print(r.path)
    if s["error"]:
        _err(s["error"])
        return 1
    return 0


def _need_file(p: Path) -> bool:
    if not p.is_file():
        _err(f"{p}: no such file")
        return False
    return True


def cmd_info(a) -> int:
    if not _need_file(a.file):
        return 2
    d = info.info(a.file)
    print(info.dumps(d) if a.json else info.format_text(d))
    return 0 if d["complete"] and not d["problems"] else 1


def cmd_cat(a) -> int:
    if not _need_file(a.file):
        return 2
    scan = mcap_scan.Scan(path=a.file, size=0)
    start_ns = end_ns = None
    if a.start is not None or a.end is not None:
        first = next(mcap_scan.iter_messages(a.file), None)
        base = first.log_time if first else 0
        start_ns = base + int(a.start * 1e9) if a.start is not None else None
        end_ns = base + int(a.end * 1e9) if a.end is not None else None
    n = 0
    try:
        for rec in cat.iter_records(a.file, a.channel or None, start_ns, end_ns, scan):
            print(cat.format_line(rec, a.json))
            n += 1
            if a.limit is not None and n >= a.limit:
                break
    except BrokenPipeError:  # `| head`
        sys.stderr.close()
        return 0
    for p in scan.problems:
        _err(f"{a.file}: {p}")
    return 1 if scan.problems and not (a.limit is not None and n >= a.limit) else 0


def cmd_recover(a) -> int:
    if not _need_file(a.file):
        return 2
    try:
        bar = tqdm(unit=" msg", desc="recover", disable=None, file=sys.stderr)
        res = recover.recover(a.file, a.output, progress=bar.update)
        bar.close()
    except FileExistsError as e:
        _err(f"{e.filename}: exists; pass -o for another output file")
        return 2
    if a.json:
        print(json.dumps(res, indent=2))
    else:
        for p in res["problems"]:
            _err(f"{a.file}: {p}")
        print(f"recovered {res['messages']} messages ({res['readable_bytes']} of {res['input_bytes']} bytes "
              f"readable, {res['chunks_unreadable']} chunk(s) unreadable) -> {res['output']}")
    return 0


def cmd_replay(a) -> int:
    if not _need_file(a.file):
        return 2
    url = a.lcm_url or None
    try:
        require_local(url, "allegro-log replay")
        lc = lcm.LCM(url) if url else lcm.LCM()
    except NotLocalError as e:
        _err(str(e))
        return 2
    except RuntimeError as e:
        _err(f"cannot open LCM {url or '(default)'}: {e}")
        return 2
    bus = None
    if a.can:
        try:
            bus = can_frames.open_recording_bus(a.can)
        except (OSError, ValueError, can_frames.CanError) as e:
            _err(f"cannot open CAN interface {a.can}: {e}")
            return 2
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    res = replay.replay(a.file, lc, speed=a.speed, channels=a.channels, exclude=a.exclude,
                        start_s=a.start, end_s=a.end, can_bus=bus, stop=stop)
    if bus is not None:
        bus.shutdown()
    _err(f"published {res.published} LCM messages, sent {res.can_sent} CAN frames "
         f"({res.can_errors} send errors); latest message {res.max_late_s * 1e3:.1f} ms behind schedule")
    for p in res.problems:
        _err(f"{a.file}: {p}")
    return 1 if res.problems or res.can_errors else 0


def cmd_export(a) -> int:
    if not _need_file(a.file):
        return 2
    kind = "candump" if a.candump else "lcmlog"
    out = a.output or export.default_output(a.file, kind)
    if a.channels is not None:
        try:
            re.compile(a.channels)
        except re.error as e:
            _err(f"--channels {a.channels!r} is not a regex: {e}")
            return 2
    try:
        res = export.export_candump(a.file, out, a.interface, a.error_frames) if a.candump \
            else export.export_lcmlog(a.file, out, a.channels)
    except FileExistsError:
        _err(f"{out}: exists; pass -o for another output file")
        return 2
    for p in res["problems"]:
        _err(f"{a.file}: {p}")
    if a.json:
        print(json.dumps(res, indent=2))
    else:
        n = res["frames"] if a.candump else res["events"]
        print(f"{n} {'CAN frames' if a.candump else 'LCM events'} -> {out}")
    return 1 if res["problems"] else 0


def cmd_report(a) -> int:
    if not _need_file(a.file):
        return 2
    out = a.output or a.file.with_name(a.file.stem + "_report")
    summary = report.write_report(a.file, out)
    if a.json:
        print(json.dumps(summary, indent=2, default=str))
    else:
        print(out / "index.html")
    return 1 if summary.get("problems") else 0


COMMANDS = {"record": cmd_record, "info": cmd_info, "cat": cmd_cat, "recover": cmd_recover,
            "replay": cmd_replay, "export": cmd_export, "report": cmd_report}


def main(argv=None) -> int:
    a = build_parser().parse_args(argv)
    # `kill -USR1 <pid>` prints every thread's stack to stderr: how to see where a recorder that
    # does not stop is waiting, without stopping it
    # (onto the process's own stderr, also when a caller has replaced sys.stderr)
    if sys.__stderr__ is not None:
        faulthandler.register(signal.SIGUSR1, file=sys.__stderr__, all_threads=True)
    return COMMANDS[a.command](a)


if __name__ == "__main__":
    sys.exit(main())
