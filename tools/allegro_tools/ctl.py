"""allegro-ctl: operate allegro-fw over LCM (status, arm, hold, disarm, clear-fault).

For the operator at a terminal and for scripts: every command first waits for the firmware's
10 Hz status (so "the firmware is not running" is a clear error, not a silent no-op), sends the
command, then waits until the status shows its effect.

Exit codes: 0 done; 1 the command was refused (the status names the state and the fault);
2 usage; 3 no status from allegro-fw (not running, or another --lcm-url).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

from allegro_protocol.lcm_route import NotLocalError, require_local
from allegro_protocol.lcm_untrusted import decode_untrusted

from allegro_tools.deploy.auth import KeyFileError
from allegro_tools.deploy.signed_publish import add_key_arguments, signer_from_args

DEFAULT_LCM_URL = "udpm://239.255.76.67:7667?ttl=0"
STATUS_CHANNEL = "ALLEGRO_STATUS"
CONTROL_CHANNEL = "ALLEGRO_CONTROL"
RECORDER_STATUS_CHANNEL = "ALLEGRO_RECORDER_STATUS"  # allegro-log record, 1 Hz
RECORDER_WAIT_S = 1.5  # a little over the recorder's status period

EXIT_OK, EXIT_REFUSED, EXIT_USAGE, EXIT_NO_FIRMWARE = 0, 1, 2, 3

STATE_NAMES = {0: "init", 1: "idle", 2: "armed", 3: "tracking", 4: "hold", 5: "fault", 6: "shutdown"}
FAULT_NAMES = {1: "encoder_timeout", 2: "bus_off", 4: "tx_failure", 8: "hand_temperature",
               16: "hand_comm_timeout", 32: "joint_limit", 64: "internal"}
# command -> (lcmt_allegro_control.COMMAND_*, states that show it took effect)
COMMANDS = {
    "arm": (1, {"armed", "tracking"}),
    "hold": (2, {"armed"}),
    "disarm": (3, {"idle"}),
    "clear-fault": (4, {"idle"}),
}


def status_to_dict(msg: Any) -> dict[str, Any]:
    """Plain dict of an lcmt_allegro_status (the --json output)."""
    fields = ("utime", "sequence", "status_bits", "cycles", "missed_cycles", "frames_rx", "frames_tx",
              "frames_malformed", "rx_dropped", "tx_backpressure", "tx_errors", "error_frames",
              "setpoints_accepted", "setpoints_rejected", "last_reject_reason", "setpoint_timeouts",
              "state_publishes_skipped", "malformed_setpoint", "malformed_control", "malformed_signed_setpoint",
              "malformed_signed_control")
    d: dict[str, Any] = {"state": STATE_NAMES.get(msg.state, f"unknown({msg.state})"),
                         "faults": [n for bit, n in FAULT_NAMES.items() if msg.fault_flags & bit],
                         "fault_flags": msg.fault_flags, "fault_reason": msg.fault_reason}
    d.update({f: getattr(msg, f) for f in fields})
    d["timing_us"] = {
        "compute_min": round(msg.cycle_compute_min_us, 3), "compute_mean": round(msg.cycle_compute_mean_us, 3),
        "compute_max": round(msg.cycle_compute_max_us, 3), "compute_p99": round(msg.cycle_compute_p99_us, 3),
        "period_mean": round(msg.cycle_period_mean_us, 3), "period_max": round(msg.cycle_period_max_us, 3),
    }
    return d


RECORDER_STATE_NAMES = {1: "recording", 2: "stopping", 3: "failed"}


def recorder_to_dict(msg: Any, now_us: int) -> dict[str, Any]:
    """Plain dict of an lcmt_recorder_status; `age_s` = how old its last flush is."""
    fields = ("path", "experiment", "error", "lcm_messages", "can_frames", "can_error_frames",
              "bytes_written", "backlog", "dropped", "can_rx_dropped", "sequence_gaps", "sequence_lost",
              "disk_free_bytes")
    d: dict[str, Any] = {"state": RECORDER_STATE_NAMES.get(msg.state, f"unknown({msg.state})")}
    d.update({f: getattr(msg, f) for f in fields})
    d["last_flush_age_s"] = round(max(0, now_us - msg.last_flush_utime) / 1e6, 3) if msg.last_flush_utime else None
    return d


def format_recorder(r: dict[str, Any] | None) -> str:
    if r is None:
        return f"recorder   not seen on {RECORDER_STATUS_CHANNEL} within {RECORDER_WAIT_S:g} s: this session is NOT being recorded"
    line = (f"recorder   {r['state']}  {r['path']}  {r['lcm_messages']} msgs + {r['can_frames']} CAN frames, "
            f"{r['bytes_written'] / 1e6:.1f} MB, disk free {r['disk_free_bytes'] / 1e9:.1f} GB")
    if r["dropped"] or r["sequence_lost"]:
        line += f"   LOSS: dropped {r['dropped']}, {r['sequence_lost']} missing in {r['sequence_gaps']} gaps"
    if r["error"]:
        line += f"   ERROR: {r['error']}"
    return line


def format_status(d: dict[str, Any]) -> str:
    """Human-readable status, one topic per line."""
    t = d["timing_us"]
    lines = [
        f"state      {d['state']}" + (f"   FAULT {', '.join(d['faults'])}: {d['fault_reason']}" if d["faults"] else ""),
        f"hand       status bits {'unknown' if d['status_bits'] < 0 else hex(d['status_bits'])}",
        f"cycles     {d['cycles']} ({d['missed_cycles']} missed; state of {d['state_publishes_skipped']} "
        "not published, the publisher was late)",
        f"frames     rx {d['frames_rx']}  tx {d['frames_tx']}  malformed {d['frames_malformed']}  "
        f"dropped {d['rx_dropped']}  tx back-pressure {d['tx_backpressure']}  tx errors {d['tx_errors']}  "
        f"error frames {d['error_frames']}",
        f"lcm in     malformed packets dropped: setpoint {d['malformed_setpoint']}  control {d['malformed_control']}  "
        f"signed setpoint {d['malformed_signed_setpoint']}  signed control {d['malformed_signed_control']}",
        f"setpoints  accepted {d['setpoints_accepted']}  rejected {d['setpoints_rejected']}"
        + (f" (last: {d['last_reject_reason']})" if d["last_reject_reason"] else "")
        + f"  watchdog holds {d['setpoint_timeouts']}",
        f"timing     compute min/mean/p99/max {t['compute_min']:.1f}/{t['compute_mean']:.1f}/"
        f"{t['compute_p99']:.1f}/{t['compute_max']:.1f} us   period mean/max {t['period_mean']:.0f}/"
        f"{t['period_max']:.0f} us",
    ]
    if "recorder" in d:
        lines.append(format_recorder(d["recorder"]))
    return "\n".join(lines)


class Link:
    """The LCM side of allegro-ctl: receive status, send control. `lc` is an lcm.LCM."""

    def __init__(self, lc: Any, sender: str, signer: Any = None):
        from allegro_lcm import lcmt_allegro_status  # generated at build time (make build)

        from allegro_tools.deploy.signed_publish import SignedPublisher

        self._lc = lc
        self._publisher = SignedPublisher(lc, signer)   # signer: network mode (firmware auth.required)
        self._sender = sender
        self._latest: Any = None
        self._status_type = lcmt_allegro_status
        self.decode_errors = 0   # packets on the status channels that were not a whole message
        self._sub = lc.subscribe(STATUS_CHANNEL, self._on_status)
        self._recorder: Any = None
        self._recorder_sub = lc.subscribe(RECORDER_STATUS_CHANNEL, self._on_recorder)

    def _on_status(self, _channel: str, data: bytes) -> None:
        m = decode_untrusted(self._status_type, data)
        if m is None:
            self.decode_errors += 1
            return
        self._latest = m

    def _on_recorder(self, _channel: str, data: bytes) -> None:
        from allegro_lcm import lcmt_recorder_status

        m = decode_untrusted(lcmt_recorder_status, data)
        if m is None:  # another type on the channel, or not a whole message: not a recorder we know
            self.decode_errors += 1
            return
        self._recorder = m

    def recorder_status(self, timeout_s: float) -> Any:
        """The recorder's latest status (already seen, or within `timeout_s`), or None."""
        deadline = time.monotonic() + timeout_s
        while self._recorder is None:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            self._lc.handle_timeout(max(1, int(left * 1000)))
        return self._recorder

    def next_status(self, timeout_s: float, accept: Callable[[Any], bool] = lambda _m: True) -> Any:
        """The next status message that `accept`s, or None after `timeout_s`."""
        self._latest = None
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            self._lc.handle_timeout(max(1, int(left * 1000)))
            if self._latest is not None:
                if accept(self._latest):
                    return self._latest
                self._latest = None

    def send(self, command: int) -> None:
        from allegro_lcm import lcmt_allegro_control

        msg = lcmt_allegro_control()
        msg.utime = time.time_ns() // 1000
        msg.sequence = time.monotonic_ns()  # strictly increasing per sender
        msg.sender = self._sender
        msg.command = command
        self._publisher.publish(CONTROL_CHANNEL, msg.encode())

    def close(self) -> None:
        self._lc.unsubscribe(self._sub)
        self._lc.unsubscribe(self._recorder_sub)


def run(args: argparse.Namespace, link: Link, out=sys.stdout, err=sys.stderr) -> int:
    """Executes one parsed command over `link`; returns the exit code."""
    first = link.next_status(args.timeout)
    if first is None:
        print(f"allegro-ctl: no status from allegro-fw on {STATUS_CHANNEL} within {args.timeout:g} s: "
              f"is allegro-fw running, with the same LCM URL ({args.lcm_url})?", file=err)
        return EXIT_NO_FIRMWARE
    if args.command == "status":
        d = status_to_dict(first)
        rec = link.recorder_status(RECORDER_WAIT_S)
        d["recorder"] = None if rec is None else recorder_to_dict(rec, time.time_ns() // 1000)
        print(json.dumps(d) if args.json else format_status(d), file=out)
        return EXIT_OK
    code, wanted = COMMANDS[args.command]
    link.send(code)
    # the firmware publishes its status at once when the state changes
    done = link.next_status(args.timeout, lambda m: STATE_NAMES.get(m.state) in wanted)
    last = done or link.next_status(0.5) or first
    d = status_to_dict(last)
    if args.json:
        print(json.dumps({"command": args.command, "ok": done is not None, "status": d}), file=out)
    elif done is not None:
        print(f"{args.command}: firmware now {d['state']}", file=out)
    if done is None:
        reason = f" (fault: {d['fault_reason']})" if d["faults"] else ""
        print(f"allegro-ctl: {args.command} refused or not effective within {args.timeout:g} s: firmware is "
              f"{d['state']}{reason}", file=err)
        return EXIT_REFUSED
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="allegro-ctl",
        description="Operate allegro-fw over LCM. Every command waits for the firmware's status first, "
                    "so a firmware that is not running is reported, not silently ignored.",
        epilog="exit codes: 0 done, 1 refused / no effect (state and fault are printed), 2 usage, "
               "3 no status from allegro-fw. States: idle (servo off) -> arm -> armed (holding) -> "
               "tracking (setpoints); hold = watchdog; fault is latched until clear-fault.")
    p.add_argument("--lcm-url", default=os.environ.get("ALLEGRO_LCM_URL", DEFAULT_LCM_URL),
                   help="LCM URL of allegro-fw (default: $ALLEGRO_LCM_URL or %(default)s; ttl=0 keeps it on this machine)")
    p.add_argument("--timeout", type=float, default=2.0,
                   help="seconds to wait for the status and for the command's effect (status comes at 10 Hz; "
                        "default %(default)s)")
    p.add_argument("--json", action="store_true", help="print one JSON object (for scripts)")
    add_key_arguments(p, "commands")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    sub.add_parser("status", help="state, faults, counters and loop timing, and the recorder's state "
                                  f"(allegro-log record on {RECORDER_STATUS_CHANNEL}: file, counts, loss, disk)")
    sub.add_parser("arm", help="idle -> armed: servo on, hold the measured position; setpoints are accepted after this")
    sub.add_parser("hold", help="tracking -> armed: stop following setpoints, hold the measured position")
    sub.add_parser("disarm", help="-> idle: zero torque, servo off")
    sub.add_parser("clear-fault", help="fault -> idle, after the cause is fixed (a persisting cause latches again)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # argparse: 0 for --help, 2 for usage errors
        return int(e.code or 0)
    import lcm

    try:
        require_local(args.lcm_url, "allegro-ctl")
    except NotLocalError as e:
        print(e, file=sys.stderr)
        return EXIT_USAGE
    try:
        lc = lcm.LCM(args.lcm_url)
    except (OSError, RuntimeError) as e:
        print(f"allegro-ctl: cannot open LCM at {args.lcm_url}: {e}", file=sys.stderr)
        return EXIT_NO_FIRMWARE
    try:
        signer = signer_from_args(args)
    except KeyFileError as e:
        print(f"allegro-ctl: --key-file: {e}", file=sys.stderr)
        return EXIT_USAGE
    link = Link(lc, sender=f"allegro-ctl pid {os.getpid()}", signer=signer)
    try:
        return run(args, link)
    finally:
        link.close()


if __name__ == "__main__":
    sys.exit(main())
