"""allegro-can: decode and encode Allegro Hand V4 CAN frames (can-utils notation).

    allegro-can decode 084#0010FF7F00800000 200#R
    candump -L can0 | allegro-can decode -f -
    allegro-can encode torque --finger 3 --tau 0.1 0 -0.1 0
    allegro-can encode period --position-ms 3 | xargs cansend can0

Exit status: 0 all frames decoded / frame encoded, 1 a frame was rejected or an argument is
out of range (the reason goes to stderr), 2 usage error.
"""

from __future__ import annotations

import argparse
import json
import sys
import tomllib
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TextIO

from . import codec, ids, scaling
from .errors import DecodeError
from .frame import Frame, format_cansend, parse_candump_line, parse_cansend
from .messages import REQUESTABLE

PROG = "allegro-can"

_DECODE_EPILOG = """\
FRAME is cansend/candump notation: <id>#<hex data> (3 hex digits = standard 11-bit ID, 8 = extended),
<id>#R for a remote (request) frame, bytes optionally separated by '.'.  A log (-f) is `candump -L`
output, '(<seconds>) <iface> <frame>' per line, or candump's screen output ('<iface> <id> [<dlc>]
<bytes>', with or without -t timestamps); blank lines and '#' comments are skipped.

Output: one JSON object per frame on stdout, with id, device_id, msg (9-bit message ID), name,
rtr, frame, and the decoded fields: finger + counts + q_rad (+ q_deg) for positions, finger + pwm
+ tau (pwm / --pwm-per-nm) + within_limits for torques, *_ms for periods, target for requests,
temperature_c, status bits, versions, serial.  A frame that is not a valid V4 message is reported
on stderr as 'allegro-can: [file:line: ]frame <frame>: <code>: <reason>' (code is one of
extended_id, unknown_id, unsupported_msg, wrong_dlc, unexpected_rtr, invalid_field,
malformed_frame, syntax - see protocol/allegro_v4_can.md section 7); decoding goes on with the
next frame and the exit status is 1.

examples:
  allegro-can decode 084#0010FF7F00800000      position of the middle finger (device 0)
  allegro-can decode 200#R 220#R               information and serial requests
  allegro-can decode -f run.log --json-errors  errors as JSON objects on stdout too
"""

_ENCODE_EPILOG = """\
Prints the frame in cansend notation (feed it to `cansend can0 ...`).  Host-to-hand messages only;
the per-joint PWM limits (protocol/allegro_v4_can.md section 4) are always applied to torques and a
warning names every clamped joint.  Fingers: 0 index, 1 middle, 2 ring, 3 thumb.

examples:
  allegro-can encode servo-on
  allegro-can encode torque --finger 0 --pwm 100 -100 0 0
  allegro-can encode torque --finger 3 --tau 0.2 0 0 0 --pwm-per-nm 1200
  allegro-can encode torque --finger 3 --tau 0.2 0 0 0 --config firmware/config/allegro_v4_right.toml
  allegro-can encode period --position-ms 3 --temperature-ms 500
  allegro-can encode request position --finger 2
"""


def _device_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--device", "-d", type=int, default=None, metavar="ID",
                   help="hand device ID 0..3 (low two bits of the CAN ID); default: [hand] device_id of --config, else 0")


def _pwm_per_nm_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--pwm-per-nm", type=float, default=None, metavar="K",
                   help="PWM duty counts per Nm-equivalent, the vendor drivers' tau_cov_const; default: [torque] "
                        f"pwm_per_nm of --config, else {scaling.DEFAULT_PWM_PER_NM:g}. There is no calibrated torque "
                        "constant for V4, so 'Nm' means duty / K")


def _config_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", metavar="TOML", type=Path, default=None,
                   help="allegro-fw configuration (e.g. firmware/config/allegro_v4_right.toml) to take "
                        "device_id and pwm_per_nm from, so the CLI scales like the firmware")


def _from_config(args: argparse.Namespace) -> None:
    """Fill --device / --pwm-per-nm left unset: from --config, else the defaults. ValueError if the
    config cannot be read."""
    hand: dict = {}
    torque: dict = {}
    if getattr(args, "config", None) is not None:
        try:
            doc = tomllib.loads(args.config.read_text())
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise ValueError(f"--config {args.config}: {exc}") from None
        hand, torque = doc.get("hand", {}), doc.get("torque", {})
    if hasattr(args, "device") and args.device is None:
        args.device = hand.get("device_id", 0)
    if hasattr(args, "pwm_per_nm") and args.pwm_per_nm is None:
        args.pwm_per_nm = torque.get("pwm_per_nm", scaling.DEFAULT_PWM_PER_NM)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    dec = sub.add_parser("decode", help="decode frames to JSON (one object per line)", description="Decode Allegro V4 CAN frames.",
                         epilog=_DECODE_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    dec.add_argument("frames", nargs="*", metavar="FRAME", help="frames in cansend notation, e.g. 084#0010FF7F00800000 or 204#R")
    dec.add_argument("-f", "--file", metavar="LOG", help="read a `candump -L` log ('-' = stdin) instead of FRAME arguments")
    dec.add_argument("--json-errors", action="store_true",
                     help="also print rejected frames as {\"error\": code, \"frame\": ..., \"reason\": ...} on stdout, "
                          "so a consumer of the JSON stream sees every input line")
    _pwm_per_nm_arg(dec)
    _config_arg(dec)

    enc = sub.add_parser("encode", help="encode a host-to-hand message to cansend notation",
                         description="Encode one host-to-hand Allegro V4 message.", epilog=_ENCODE_EPILOG,
                         formatter_class=argparse.RawDescriptionHelpFormatter)
    esub = enc.add_subparsers(dest="message", required=True, metavar="MESSAGE")

    t = esub.add_parser("torque", help="Set Torque of one finger (msg 0x060 + finger)",
                        description="Set Torque of one finger: 4 x int16 PWM duty, joint 0..3, clamped to the per-joint limits.")
    t.add_argument("--finger", "-F", type=int, required=True, help="0 index, 1 middle, 2 ring, 3 thumb")
    g = t.add_mutually_exclusive_group(required=True)
    g.add_argument("--pwm", type=int, nargs=4, metavar=("P0", "P1", "P2", "P3"), help="PWM duty [counts] of joints 0..3")
    g.add_argument("--tau", type=float, nargs=4, metavar=("T0", "T1", "T2", "T3"),
                   help="torque [Nm-equivalent] of joints 0..3; pwm = round(clamp(tau * K)), ties away from zero")
    _pwm_per_nm_arg(t)
    _device_arg(t)
    _config_arg(t)

    for name, msg_help in (("servo-on", "engage the motor drivers (msg 0x040)"), ("servo-off", "disengage the motor drivers (msg 0x041)")):
        s = esub.add_parser(name, help=msg_help, description=msg_help.capitalize() + ".")
        _device_arg(s)
        _config_arg(s)

    per = esub.add_parser("period", help="Set Periodic Read (msg 0x081): report periods in ms",
                          description="Set Periodic Read: the hand streams each report at its period [ms]; 0 = off. "
                                      "Without --status-ms the frame has the drivers' DLC 6; with it, the manual's DLC 8.")
    per.add_argument("--position-ms", type=int, required=True, help="position report period [ms] (vendor: 3 = 333 Hz; 0 stops)")
    per.add_argument("--imu-ms", type=int, default=0, help="IMU report period [ms] (default 0 = off)")
    per.add_argument("--temperature-ms", type=int, default=0, help="temperature report period [ms] (default 0 = off)")
    per.add_argument("--status-ms", type=int, default=None, help="status report period [ms]; makes the frame DLC 8 (manual only)")
    _device_arg(per)
    _config_arg(per)

    req = esub.add_parser("request", help="remote frame asking the hand for a report",
                          description="Remote (RTR, DLC 0) frame; the hand answers with the data frame of the same ID.")
    req.add_argument("target", choices=REQUESTABLE, help="what to request")
    req.add_argument("--finger", "-F", type=int, default=None, help="finger 0..3 (position and temperature only)")
    _device_arg(req)
    _config_arg(req)

    cfg = esub.add_parser("config", help="Config (msg 0x068): WRITES THE HAND'S NON-VOLATILE MEMORY",
                          description="Config frame in the manual's layout (flags, device ID, RS-485 baud). The hand stores it "
                                      "in non-volatile memory and the firmware's accepted layout is not verified (the R1 driver "
                                      "builds it differently), so this needs --i-know-this-writes-nvm.")
    cfg.add_argument("--new-device-id", type=int, default=None, help="store this device ID (0..3)")
    cfg.add_argument("--rs485-baud", type=int, default=None, help="store this RS-485 baud rate [bit/s]")
    cfg.add_argument("--i-know-this-writes-nvm", action="store_true", help="confirm the frame is meant to be sent")
    _device_arg(cfg)
    _config_arg(cfg)

    sub.add_parser("table", help="print the V4 message table", description="Print the V4 message table (IDs for device 0).")
    return parser


# ------------------------------------------------------------------------------ decode
def decode_to_dict(frame: Frame, pwm_per_nm: float = scaling.DEFAULT_PWM_PER_NM) -> dict[str, object]:
    """The JSON object `allegro-can decode` prints for ``frame`` (DecodeError if invalid)."""
    message = codec.decode(frame)
    out = message.to_dict(pwm_per_nm)
    out["rtr"] = frame.is_remote
    out["frame"] = format_cansend(frame)
    return out


def _log_lines(handle: TextIO, name: str) -> Iterable[tuple[str, str, bool]]:
    for lineno, line in enumerate(handle, 1):
        if line.strip() and not line.lstrip().startswith("#"):
            yield f"{name}:{lineno}: ", line, True


def _decode(args: argparse.Namespace, out: TextIO, err: TextIO, stdin: TextIO) -> int:
    if args.file is not None and args.frames:
        err.write(f"{PROG} decode: give FRAME arguments or -f LOG, not both\n")
        return 2
    if args.file is None and not args.frames:
        err.write(f"{PROG} decode: no frames (give FRAME arguments or -f LOG; see --help)\n")
        return 2
    try:
        pwm_per_nm = scaling.check_pwm_per_nm(args.pwm_per_nm)
    except ValueError as exc:
        err.write(f"{PROG} decode: --pwm-per-nm: {exc}\n")
        return 2
    handle: TextIO | None = None
    if args.file is None:
        inputs: Iterable[tuple[str, str, bool]] = (("", text, False) for text in args.frames)
    elif args.file == "-":
        inputs = _log_lines(stdin, "<stdin>")
    else:
        try:
            handle = open(args.file, encoding="utf-8", errors="replace")  # noqa: SIM115 - closed below
        except OSError as exc:
            err.write(f"{PROG} decode: cannot read {args.file}: {exc.strerror or exc}\n")
            return 1
        inputs = _log_lines(handle, args.file)
    failures = 0
    live = args.file == "-"
    try:
        for where, text, is_log in inputs:
            extra: dict[str, object] = {}
            try:
                if is_log:
                    ts, iface, frame = parse_candump_line(text)
                    extra = {"interface": iface} if ts is None else {"timestamp": ts, "interface": iface}
                else:
                    frame = parse_cansend(text)
                obj = decode_to_dict(frame, pwm_per_nm)
            except DecodeError as exc:
                failures += 1
                shown = exc.frame if exc.frame is not None else repr(text.strip())
                err.write(f"{PROG}: {where}frame {shown}: {exc.code}: {exc.reason}\n")
                if args.json_errors:
                    out.write(json.dumps({**extra, "error": exc.code, "frame": shown, "reason": exc.reason}) + "\n")
                continue
            out.write(json.dumps({**extra, **obj}) + "\n")
            if live:
                out.flush()  # `candump -L can0 | allegro-can decode -f -`: one line per frame as it comes
    finally:
        if handle is not None:
            handle.close()
    if failures and len(args.frames) != 1:
        err.write(f"{PROG}: {failures} frame(s) rejected\n")
    return 1 if failures else 0


# ------------------------------------------------------------------------------ encode
def _encode(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    m = args.message
    try:
        if m == "torque":
            ids.check_finger(args.finger)
            if args.pwm is not None:
                frame = codec.encode_torque(args.finger, args.pwm, device_id=args.device)
                requested = [float(p) for p in args.pwm]
            else:
                k = scaling.check_pwm_per_nm(args.pwm_per_nm)
                frame = codec.encode_torque_nm(args.finger, args.tau, k, device_id=args.device)
                requested = [t * k for t in args.tau]
            sent = codec.decode(frame).pwm  # type: ignore[attr-defined]
            for j, (want, got) in enumerate(zip(requested, sent)):
                limit = scaling.pwm_limit(args.finger, j)
                if abs(want) > limit:
                    err.write(f"{PROG}: warning: {ids.FINGER_NAMES[args.finger]} joint {j}: pwm {want:g} clamped to {got} "
                              f"(limit +-{limit})\n")
        elif m == "servo-on":
            frame = codec.encode_servo_on(args.device)
        elif m == "servo-off":
            frame = codec.encode_servo_off(args.device)
        elif m == "period":
            frame = codec.encode_set_period(args.position_ms, args.imu_ms, args.temperature_ms, args.status_ms, device_id=args.device)
        elif m == "request":
            frame = codec.encode_request(args.target, args.finger, device_id=args.device)
        elif m == "config":
            if not args.i_know_this_writes_nvm:
                err.write(f"{PROG} encode config: refusing without --i-know-this-writes-nvm (the hand stores Config in "
                          "non-volatile memory; see protocol/allegro_v4_can.md section 5.5)\n")
                return 1
            if args.new_device_id is None and args.rs485_baud is None:
                err.write(f"{PROG} encode config: give --new-device-id and/or --rs485-baud\n")
                return 2
            frame = codec.encode_config(args.new_device_id or 0, args.rs485_baud or 0, args.new_device_id is not None,
                                        args.rs485_baud is not None, device_id=args.device)
        else:  # pragma: no cover - argparse restricts choices
            raise AssertionError(m)
    except ValueError as exc:
        err.write(f"{PROG} encode {m}: {exc}\n")
        return 1
    out.write(format_cansend(frame) + "\n")
    return 0


def _table(out: TextIO) -> int:
    rows = [
        ("servo_on", "0x040", "H->D", "-", "0", "none"),
        ("servo_off", "0x041", "H->D", "-", "0", "none"),
        ("torque f0..f3", "0x060..0x063", "H->D", "-", "8", "4 x int16 LE PWM duty, joint 0..3"),
        ("config", "0x068", "H->D", "-", "6", "flags, device id, uint32 LE RS-485 baud (NVM!)"),
        ("set_period", "0x081", "H->D", "-", "6/8", "uint16 LE ms: position, imu, temperature[, status]"),
        ("set_position", "0x0E0..0x0E3", "H->D", "-", "8", "not implemented by V4: rejected"),
        ("status", "0x010", "D->H", "R", "1", "status bits"),
        ("position f0..f3", "0x020..0x023", "D->H", "R", "8", "4 x int16 LE counts, joint 0..3"),
        ("imu", "0x030", "D->H", "R", "8", "4 x int16 LE raw quaternion w, x, y, z"),
        ("temperature f0..f3", "0x038..0x03B", "D->H", "R", "4", "4 x int8 deg C, joint 0..3"),
        ("information", "0x080", "D->H", "R", "7", "uint16 hw, uint16 fw, L/R, int8 palm deg C, status bits"),
        ("serial", "0x088", "D->H", "R", "8", "8 ASCII chars, NUL padded"),
    ]
    out.write(f"{'message':<20}{'msg id':<14}{'can id (dev 0)':<16}{'dir':<6}{'rtr':<5}{'dlc':<5}payload\n")
    for name, msg, direction, rtr, dlc, payload in rows:
        lo = int(msg.split("..")[0], 16)
        hi = int(msg.split("..")[-1], 16)
        cid = f"0x{lo << 2:03X}" + (f"..0x{hi << 2:03X}" if hi != lo else "")
        out.write(f"{name:<20}{msg:<14}{cid:<16}{direction:<6}{rtr:<5}{dlc:<5}{payload}\n")
    out.write("CAN ID = (msg << 2) | device_id; 1 Mbit/s; standard 11-bit IDs; little-endian; fingers 0 index, "
              "1 middle, 2 ring, 3 thumb\n")
    return 0


def main(argv: Sequence[str] | None = None, out: TextIO | None = None, err: TextIO | None = None,
         stdin: TextIO | None = None) -> int:
    out = out or sys.stdout
    err = err or sys.stderr
    stdin = stdin or sys.stdin
    args = build_parser().parse_args(argv)
    try:
        _from_config(args)
    except ValueError as exc:
        err.write(f"{PROG}: {exc}\n")
        return 2
    try:
        if args.command == "decode":
            return _decode(args, out, err, stdin)
        if args.command == "encode":
            return _encode(args, out, err)
        return _table(out)
    except BrokenPipeError:  # `allegro-can decode -f big.log | head`
        return 0


if __name__ == "__main__":
    sys.exit(main())
