#!/usr/bin/env python3
"""Write the CAN test vectors protocol/vectors/can_*.json from the spec (allegro_v4_can.md).

The bytes are built here from the spec's layouts with int.to_bytes, independently of both
codecs (this script imports neither), and a few frames are checked against hand-written hex.
The JSON files are committed; tests/protocol/test_vectors_current.py fails if they differ from
what this script writes, so edit this script, run it, and commit both.

    .venv/bin/python protocol/tools/make_can_vectors.py          # rewrite the files
    .venv/bin/python protocol/tools/make_can_vectors.py --check  # exit 1 if they are stale
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

VECTOR_DIR = Path(__file__).resolve().parents[1] / "vectors"
FORMAT = "allegro-v4-can-vectors/1"

# Spec values (allegro_v4_can.md sections 3 and 4), restated here on purpose.
RAD_PER_COUNT = 333.3 / 65536.0 * math.pi / 180.0
PWM_LIMITS = ((375, 675, 450, 285), (375, 675, 450, 285), (375, 675, 450, 285), (525, 405, 270, 270))
MSG = {
    "servo_on": 0x040, "servo_off": 0x041, "torque": 0x060, "config": 0x068, "set_period": 0x081,
    "set_position": 0x0E0, "status": 0x010, "position": 0x020, "imu": 0x030, "temperature": 0x038,
    "information": 0x080, "serial": 0x088,
}
FINGER_NAMES = ("index", "middle", "ring", "thumb")


def i16(*values: int) -> bytes:
    return b"".join(int(v).to_bytes(2, "little", signed=True) for v in values)


def u16(*values: int) -> bytes:
    return b"".join(int(v).to_bytes(2, "little", signed=False) for v in values)


def can_id(msg: int, device_id: int) -> int:
    return (msg << 2) | device_id


def frame(ident: int, data: bytes = b"", rtr: bool = False, dlc: int | None = None, extended: bool = False) -> dict:
    n = len(data) if dlc is None else dlc
    id_txt = f"{ident:08X}" if extended else f"{ident:03X}"
    if rtr:
        cansend = f"{id_txt}#R" + (str(n) if n else "")
    else:
        cansend = f"{id_txt}#{data.hex().upper()}"
    return {
        "id": f"0x{ident:03X}",
        "extended": extended,
        "rtr": rtr,
        "dlc": n,
        "data": data.hex().upper(),
        "cansend": cansend,
    }


def vec(name: str, message: str, device_id: int, fields: dict, fr: dict, **derived: object) -> dict:
    out = {"name": name, "message": message, "device_id": device_id, "fields": fields, "frame": fr}
    if derived:
        out["derived"] = derived
    return out


# ------------------------------------------------------------------------------ valid messages
def message_vectors() -> list[dict]:
    v: list[dict] = []
    for dev in range(4):
        v.append(vec(f"servo_on_dev{dev}", "servo_on", dev, {}, frame(can_id(MSG["servo_on"], dev))))
        v.append(vec(f"servo_off_dev{dev}", "servo_off", dev, {}, frame(can_id(MSG["servo_off"], dev))))

    # Torque: every finger x every device, plus int16 extremes (decoded as-is, flagged beyond limits).
    torque_cases = [
        ("zero", (0, 0, 0, 0)),
        ("mixed", (100, -200, 300, -285)),
        ("at_limits_pos", None),
        ("at_limits_neg", None),
        ("int16_extremes", (32767, -32768, -1, 1)),
    ]
    for dev in range(4):
        for finger in range(4):
            for case, pwm in torque_cases:
                if case == "at_limits_pos":
                    pwm = PWM_LIMITS[finger]
                elif case == "at_limits_neg":
                    pwm = tuple(-x for x in PWM_LIMITS[finger])
                if case in ("zero", "int16_extremes") or dev == 0 or (dev == 3 and case == "mixed"):
                    within = all(abs(p) <= PWM_LIMITS[finger][j] for j, p in enumerate(pwm))
                    v.append(vec(
                        f"torque_{FINGER_NAMES[finger]}_dev{dev}_{case}", "torque", dev,
                        {"finger": finger, "pwm": list(pwm)},
                        frame(can_id(MSG["torque"] + finger, dev), i16(*pwm)),
                        tau_nm=[p / 1200.0 for p in pwm], within_limits=within,
                    ))

    # Position: every finger x device, negative angles, int16 extremes.
    position_cases = [
        ("zero", (0, 0, 0, 0)),
        ("issue_example", (4096, 32767, -32768, 0)),
        ("negative", (-1, -5295, -2, -20000)),
        ("home_index", (0, -1966, 8847, 8847)),
    ]
    for dev in range(4):
        for finger in range(4):
            for case, counts in position_cases:
                if case == "home_index" and finger != 0:
                    continue
                if dev != 0 and case not in ("zero", "negative"):
                    continue
                v.append(vec(
                    f"position_{FINGER_NAMES[finger]}_dev{dev}_{case}", "position", dev,
                    {"finger": finger, "counts": list(counts)},
                    frame(can_id(MSG["position"] + finger, dev), i16(*counts)),
                    q_rad=[c * RAD_PER_COUNT for c in counts],
                ))

    for dev in range(4):
        for finger in range(4):
            temps = (25, 41, -5, 127) if dev == 0 else (-128, 0, 60, 99)
            v.append(vec(
                f"temperature_{FINGER_NAMES[finger]}_dev{dev}", "temperature", dev,
                {"finger": finger, "temperature_c": list(temps)},
                frame(can_id(MSG["temperature"] + finger, dev), bytes(t & 0xFF for t in temps)),
            ))

    periods = [
        ("drivers_3ms", (3, 0, 0, None)),
        ("r2_temperature_500ms", (3, 0, 500, None)),
        ("stop_all", (0, 0, 0, None)),
        ("manual_dlc8", (3, 10, 1000, 100)),
        ("uint16_max", (65535, 65535, 65535, 65535)),
    ]
    for dev in range(4):
        for case, (p, i, t, s) in periods:
            if dev != 0 and case != "drivers_3ms":
                continue
            data = u16(p, i, t) + (b"" if s is None else u16(s))
            v.append(vec(
                f"set_period_dev{dev}_{case}", "set_period", dev,
                {"position_ms": p, "imu_ms": i, "temperature_ms": t, "status_ms": s},
                frame(can_id(MSG["set_period"], dev), data),
            ))

    configs = [
        ("set_id_2", 0, (True, False, 2, 0)),
        ("set_baud", 1, (False, True, 1, 115200)),
        ("set_both", 3, (True, True, 3, 0xFFFFFFFF)),
        ("no_store", 2, (False, False, 0, 0)),
    ]
    for case, dev, (sid, sb, nid, baud) in configs:
        data = bytes(((1 if sid else 0) | (2 if sb else 0), nid)) + baud.to_bytes(4, "little")
        v.append(vec(
            f"config_dev{dev}_{case}", "config", dev,
            {"store_device_id": sid, "store_baud": sb, "new_device_id": nid, "rs485_baud": baud},
            frame(can_id(MSG["config"], dev), data),
        ))

    # Requests: remote frames, DLC 0, every requestable message and device.
    for dev in range(4):
        for target in ("status", "imu", "information", "serial"):
            v.append(vec(f"request_{target}_dev{dev}", "request", dev, {"target": target, "finger": None},
                         frame(can_id(MSG[target], dev), rtr=True)))
        for target in ("position", "temperature"):
            for finger in range(4):
                v.append(vec(f"request_{target}_{FINGER_NAMES[finger]}_dev{dev}", "request", dev,
                             {"target": target, "finger": finger},
                             frame(can_id(MSG[target] + finger, dev), rtr=True)))

    infos = [
        ("v4_right_servo_on", 0, (0x0400, 0x0102, 0, 31, 0x01)),
        ("left_all_flags", 1, (0x0401, 0xFFFF, 1, -40, 0x1F)),
        ("unused_bits_negative_temp", 2, (0x0000, 0x0000, 0, -128, 0xE0)),
        ("max", 3, (0xFFFF, 0xFFFF, 255, 127, 0xFF)),
    ]
    for case, dev, (hw, fw, lr, palm, st) in infos:
        data = u16(hw, fw) + bytes((lr, palm & 0xFF, st))
        v.append(vec(
            f"information_dev{dev}_{case}", "information", dev,
            {"hardware_version": hw, "firmware_version": fw, "hand_lr": lr, "palm_temperature_c": palm, "status_bits": st},
            frame(can_id(MSG["information"], dev), data),
        ))

    serials = [("full", 0, "A080R123"), ("short_nul_padded", 1, "A08"), ("empty", 2, ""), ("symbols", 3, " ~-_.!9Z")]
    for case, dev, s in serials:
        v.append(vec(f"serial_dev{dev}_{case}", "serial", dev, {"serial": s},
                     frame(can_id(MSG["serial"], dev), s.encode("ascii").ljust(8, b"\0"))))

    imus = [("identity", 0, (32767, 0, 0, 0)), ("extremes", 1, (-32768, 32767, -1, 1)), ("zero", 2, (0, 0, 0, 0)),
            ("mixed", 3, (1000, -2000, 3000, -4000))]
    for case, dev, q in imus:
        v.append(vec(f"imu_dev{dev}_{case}", "imu", dev, {"quat_raw": list(q)}, frame(can_id(MSG["imu"], dev), i16(*q))))

    for dev, bits in ((0, 0x00), (1, 0x01), (2, 0x1F), (3, 0xFF)):
        v.append(vec(f"status_dev{dev}_bits_{bits:02x}", "status", dev, {"status_bits": bits},
                     frame(can_id(MSG["status"], dev), bytes((bits,)))))
    return v


# ------------------------------------------------------------------------------ encode helpers
def round_clamp(x: float, limit: int) -> int:
    """Nearest count, ties away from zero, of x clamped to +-limit (spec 4.2)."""
    c = max(-limit, min(limit, x))
    f = math.floor(abs(c))
    r = f + 1 if abs(c) - f >= 0.5 else f
    return int(-r if c < 0 else r)


def helper_vectors() -> dict:
    torque_pwm = []
    cases = [
        ("within", 0, (100, -100, 200, -200)),
        ("clamp_index", 0, (1000, -1000, 1000, -1000)),
        ("clamp_thumb", 3, (1000, -1000, 1000, -1000)),
        ("clamp_int32_extremes", 2, (2**31 - 1, -(2**31), 40000, -40000)),
        ("one_over", 1, (376, -676, 451, -286)),
    ]
    for dev in range(4):
        for case, finger, req in cases:
            if dev != 0 and case != "clamp_thumb":
                continue
            pwm = [max(-PWM_LIMITS[finger][j], min(PWM_LIMITS[finger][j], p)) for j, p in enumerate(req)]
            torque_pwm.append({
                "name": f"torque_pwm_{case}_dev{dev}", "device_id": dev, "finger": finger, "pwm_request": list(req),
                "pwm": pwm, "frame": frame(can_id(MSG["torque"] + finger, dev), i16(*pwm)),
            })

    torque_nm = []
    nm_cases = [
        ("zero", 0, (0.0, -0.0, 0.0, 0.0), 1200.0),
        ("small", 1, (0.1, -0.1, 0.2, -0.2), 1200.0),
        ("round_to_nearest", 2, (0.1004, -0.1004, 0.10045, -0.10045), 1200.0),
        ("round_ties_away_from_zero", 0, (0.25, -0.25, 1.25, -1.25), 2.0),
        ("round_below_half", 1, (0.0004, -0.0004, 0.2, -0.2), 1.0),
        ("clamp_index", 0, (1.0, -1.0, 1.0, -1.0), 1200.0),
        ("clamp_thumb", 3, (1.0, -1.0, 0.1, 0.2251), 1200.0),
        ("huge", 3, (1e300, -1e300, 27.4, -27.4), 1200.0),
        ("pwm_per_nm_800", 1, (0.25, -0.5, 0.5, -0.3), 800.0),
    ]
    for case, finger, tau, k in nm_cases:
        pwm = [round_clamp(t * k, PWM_LIMITS[finger][j]) for j, t in enumerate(tau)]
        torque_nm.append({
            "name": f"torque_nm_{case}", "device_id": 0, "finger": finger, "tau_nm": list(tau), "pwm_per_nm": k,
            "pwm": pwm, "frame": frame(can_id(MSG["torque"] + finger, 0), i16(*pwm)),
        })
    torque_nm_invalid = [
        {"name": "tau_nan", "finger": 0, "tau_nm": [0.0, "nan", 0.0, 0.0], "pwm_per_nm": 1200.0, "error": "invalid_argument"},
        {"name": "tau_inf", "finger": 1, "tau_nm": ["inf", 0.0, 0.0, 0.0], "pwm_per_nm": 1200.0, "error": "invalid_argument"},
        {"name": "pwm_per_nm_zero", "finger": 0, "tau_nm": [0.1, 0.0, 0.0, 0.0], "pwm_per_nm": 0.0, "error": "invalid_argument"},
        {"name": "pwm_per_nm_negative", "finger": 0, "tau_nm": [0.1, 0.0, 0.0, 0.0], "pwm_per_nm": -1200.0, "error": "invalid_argument"},
        {"name": "finger_4", "finger": 4, "tau_nm": [0.0, 0.0, 0.0, 0.0], "pwm_per_nm": 1200.0, "error": "invalid_argument"},
    ]

    counts_rad = [{"count": c, "q_rad": c * RAD_PER_COUNT}
                  for c in (0, 1, -1, 100, -100, 5295, -5295, 17696, 32767, -32768)]

    rad_counts = []
    for q in (0.0, 0.5, -0.5, 1.0, -1.0, 0.47, -0.47, 1.61, -0.196, 2.9, -2.9, 32767 * RAD_PER_COUNT, -32768 * RAD_PER_COUNT,
              100.5 * RAD_PER_COUNT):
        x = q / RAD_PER_COUNT
        ax = abs(x)
        f = math.floor(ax)
        r = f + 1 if ax - f >= 0.5 else f
        rad_counts.append({"q_rad": q, "count": int(-r if x < 0 else r)})
    rad_counts_invalid = [
        {"q_rad": 3.0, "error": "invalid_argument"},
        {"q_rad": -3.0, "error": "invalid_argument"},
        {"q_rad": "nan", "error": "invalid_argument"},
        {"q_rad": "-inf", "error": "invalid_argument"},
    ]
    return {
        "format": FORMAT,
        "spec": "protocol/allegro_v4_can.md section 4",
        "generated_by": "protocol/tools/make_can_vectors.py",
        "note": "non-finite numbers are written as the strings \"nan\", \"inf\", \"-inf\"",
        "pwm_limits": [list(r) for r in PWM_LIMITS],
        "rad_per_count": RAD_PER_COUNT,
        "torque_pwm": torque_pwm,
        "torque_nm": torque_nm,
        "torque_nm_invalid": torque_nm_invalid,
        "counts_to_rad": counts_rad,
        "rad_to_counts": rad_counts,
        "rad_to_counts_invalid": rad_counts_invalid,
    }


# ------------------------------------------------------------------------------ invalid frames
def invalid_vectors() -> list[dict]:
    def bad(name: str, fr: dict, error: str, why: str) -> dict:
        return {"name": name, "frame": fr, "error": error, "why": why}

    z8 = bytes(8)
    v = [
        # extended IDs: the V4 uses 11-bit IDs only, even when the low 11 bits would be valid
        bad("extended_position_id", frame(0x084, bytes.fromhex("0010FF7F00800000"), extended=True), "extended_id", "29-bit ID"),
        bad("extended_large_id", frame(0x1FFFFFFF, z8, extended=True), "extended_id", "29-bit ID"),
        bad("extended_remote", frame(0x200, rtr=True, extended=True), "extended_id", "29-bit remote frame"),
        # unknown message IDs
        bad("unknown_msg_000", frame(0x000, z8), "unknown_id", "msg 0x000 not in the table"),
        bad("unknown_msg_1ff_dev3", frame(0x7FF, z8), "unknown_id", "msg 0x1FF not in the table"),
        bad("unknown_msg_024", frame(can_id(0x024, 0), z8), "unknown_id", "position is 0x020..0x023 only"),
        bad("unknown_msg_064", frame(can_id(0x064, 1), z8), "unknown_id", "torque is 0x060..0x063 only"),
        bad("unknown_msg_03c", frame(can_id(0x03C, 0), bytes(4)), "unknown_id", "temperature is 0x038..0x03B only"),
        bad("unknown_v5_fingertip_0f0", frame(can_id(0x0F0, 0), z8), "unknown_id", "V5 fingertip frame, not V4"),
        bad("unknown_v5_pick_011", frame(can_id(0x011, 0)), "unknown_id", "V5 pick status, not V4"),
        bad("unknown_remote", frame(can_id(0x100, 2), rtr=True), "unknown_id", "remote frame for an unknown ID"),
        # Set Position: in the manual but "not implemented yet"
        bad("set_position_index", frame(can_id(0x0E0, 0), z8), "unsupported_msg", "Set Position not implemented by V4"),
        bad("set_position_thumb_dev3", frame(can_id(0x0E3, 3), z8), "unsupported_msg", "Set Position not implemented by V4"),
        # wrong DLC
        bad("torque_dlc7", frame(can_id(0x060, 0), bytes(7)), "wrong_dlc", "torque needs 8"),
        bad("torque_dlc0", frame(can_id(0x063, 0)), "wrong_dlc", "torque needs 8"),
        bad("position_dlc6", frame(can_id(0x021, 0), bytes(6)), "wrong_dlc", "position needs 8"),
        bad("position_dlc0", frame(can_id(0x020, 1)), "wrong_dlc", "position needs 8 (DLC-0 data frame, not a request)"),
        bad("temperature_dlc8", frame(can_id(0x038, 0), z8), "wrong_dlc", "temperature needs 4"),
        bad("servo_on_dlc1", frame(can_id(0x040, 0), b"\x01"), "wrong_dlc", "servo on carries no data"),
        bad("servo_off_dlc8", frame(can_id(0x041, 2), z8), "wrong_dlc", "servo off carries no data"),
        bad("set_period_dlc7", frame(can_id(0x081, 0), bytes(7)), "wrong_dlc", "set period needs 6 or 8"),
        bad("set_period_dlc2", frame(can_id(0x081, 0), u16(3)), "wrong_dlc", "set period needs 6 or 8"),
        bad("config_dlc5", frame(can_id(0x068, 0), bytes(5)), "wrong_dlc", "config needs 6"),
        bad("information_dlc8", frame(can_id(0x080, 0), z8), "wrong_dlc", "information needs 7"),
        bad("serial_dlc7", frame(can_id(0x088, 0), b"A080R12"), "wrong_dlc", "serial needs 8"),
        bad("imu_dlc6", frame(can_id(0x030, 0), bytes(6)), "wrong_dlc", "imu needs 8"),
        bad("status_dlc2", frame(can_id(0x010, 0), bytes(2)), "wrong_dlc", "status needs 1"),
        bad("request_position_dlc8", frame(can_id(0x020, 0), rtr=True, dlc=8), "wrong_dlc", "requests are DLC 0"),
        bad("request_information_dlc7", frame(can_id(0x080, 0), rtr=True, dlc=7), "wrong_dlc", "requests are DLC 0"),
        # remote frames for commands
        bad("rtr_servo_on", frame(can_id(0x040, 0), rtr=True), "unexpected_rtr", "servo on is a command"),
        bad("rtr_servo_off_dev1", frame(can_id(0x041, 1), rtr=True), "unexpected_rtr", "servo off is a command"),
        bad("rtr_torque", frame(can_id(0x060, 0), rtr=True), "unexpected_rtr", "torque is a command"),
        bad("rtr_set_period", frame(can_id(0x081, 0), rtr=True), "unexpected_rtr", "set period is a command"),
        bad("rtr_config_dev3", frame(can_id(0x068, 3), rtr=True), "unexpected_rtr", "config is a command"),
        # field values
        bad("config_r1_layout", frame(can_id(0x068, 0), bytes((0x80 | 1, 0x00, 0xC2, 0x01, 0x80, 0x00))), "invalid_field",
            "R1 driver layout (did|0x80 in byte 0), not the manual's"),
        bad("config_device_id_4", frame(can_id(0x068, 0), bytes((1, 4, 0, 0, 0, 0))), "invalid_field", "device ID must be 0..3"),
        bad("serial_control_char", frame(can_id(0x088, 0), b"A080\x01R12"), "invalid_field", "serial not printable ASCII"),
        bad("serial_nul_inside", frame(can_id(0x088, 0), b"A0\x0080R12"), "invalid_field", "NUL only as trailing padding"),
        bad("serial_high_byte", frame(can_id(0x088, 1), b"A080R12\xff"), "invalid_field", "serial not printable ASCII"),
        # not a classic CAN frame
        bad("rtr_dlc9", frame(can_id(0x020, 0), rtr=True, dlc=9), "malformed_frame", "DLC > 8"),
        bad("data_9_bytes", frame(can_id(0x020, 0), bytes(9)), "malformed_frame", "DLC > 8"),
        bad("standard_id_above_7ff", frame(0x800, z8), "malformed_frame", "11-bit ID out of range"),
        bad("extended_id_above_29_bits", frame(0xFFFFFFFF, z8, extended=True), "malformed_frame", "29-bit ID out of range"),
    ]
    return v


# ------------------------------------------------------------------------------ decode sweep
# The decoder rules of spec section 7, restated as a table: msg -> (name, data DLCs, requestable).
_RULES: dict[int, tuple[str, tuple[int, ...], bool]] = {
    0x040: ("servo_on", (0,), False), 0x041: ("servo_off", (0,), False), 0x068: ("config", (6,), False),
    0x081: ("set_period", (6, 8), False), 0x010: ("status", (1,), True), 0x030: ("imu", (8,), True),
    0x080: ("information", (7,), True), 0x088: ("serial", (8,), True),
    **{0x060 + f: ("torque", (8,), False) for f in range(4)},
    **{0x020 + f: ("position", (8,), True) for f in range(4)},
    **{0x038 + f: ("temperature", (4,), True) for f in range(4)},
}
SWEEP_PATTERNS = {"ascii": bytes(0x41 + 3 * k for k in range(8)), "zero": bytes(8), "ones": b"\xff" * 8}


def sweep_cases() -> list[dict]:
    """Case list of the sweep: every data DLC 0..8 with each pattern, then remote DLC 0..8."""
    cases = [{"rtr": False, "dlc": dlc, "pattern": name} for name in SWEEP_PATTERNS for dlc in range(9)]
    return cases + [{"rtr": True, "dlc": dlc, "pattern": None} for dlc in range(9)]


def sweep_outcome(msg: int, case: dict) -> str:
    """Message name, or error code, the decoder must give (spec section 7, in its order)."""
    if 0x0E0 <= msg <= 0x0E3:
        return "unsupported_msg"
    if msg not in _RULES:
        return "unknown_id"
    name, dlcs, requestable = _RULES[msg]
    if case["rtr"]:
        if not requestable:
            return "unexpected_rtr"
        return "request" if case["dlc"] == 0 else "wrong_dlc"
    if case["dlc"] not in dlcs:
        return "wrong_dlc"
    data = SWEEP_PATTERNS[case["pattern"]][: case["dlc"]]
    if name == "config" and (data[0] & ~0x03 or data[1] > 3):
        return "invalid_field"
    if name == "serial":
        body = data.rstrip(b"\0")
        if not all(0x20 <= b <= 0x7E for b in body):
            return "invalid_field"
    return name


def sweep() -> dict:
    cases = sweep_cases()
    outcomes = {}
    for msg in range(0x200):
        row = [sweep_outcome(msg, c) for c in cases]
        if set(row) != {"unknown_id"}:
            outcomes[f"0x{msg:03X}"] = " ".join(row)
    return {
        "format": FORMAT,
        "spec": "protocol/allegro_v4_can.md section 7",
        "generated_by": "protocol/tools/make_can_vectors.py",
        "note": "every 9-bit message ID x case; the frame of a case has can_id = (msg << 2) | (msg & 3), "
                "the case's DLC, and for data frames the first DLC bytes of the pattern. outcomes[msg] lists "
                "the message name (or 'request') or error code per case, space separated; message IDs not "
                "listed give unknown_id for every case. A decoded frame must re-encode to itself.",
        "patterns": {k: v.hex().upper() for k, v in SWEEP_PATTERNS.items()},
        "cases": cases,
        "outcomes": outcomes,
    }


# Text that is not a frame at all (Python text parser and the CLI only).
SYNTAX_INVALID = [
    {"text": "084#001", "error": "syntax", "why": "odd number of hex digits"},
    {"text": "084#GG", "error": "syntax", "why": "not hex"},
    {"text": "84#00", "error": "syntax", "why": "ID must be 3 or 8 hex digits"},
    {"text": "0084#00", "error": "syntax", "why": "ID must be 3 or 8 hex digits"},
    {"text": "084", "error": "syntax", "why": "no #"},
    {"text": "084#R10", "error": "syntax", "why": "remote DLC is one digit"},
    {"text": "", "error": "syntax", "why": "empty"},
    {"text": "800#00", "error": "malformed_frame", "why": "standard ID above 0x7FF"},
    {"text": "084#000000000000000000", "error": "malformed_frame", "why": "9 data bytes"},
    {"text": "084##0001122", "error": "malformed_frame", "why": "CAN FD notation"},
]

# Hand-checked against the spec tables (guards this script's own packing).
LITERALS = {
    "position_middle_dev0_issue_example": "084#0010FF7F00800000",
    "torque_thumb_dev0_at_limits_pos": "18C#0D0295010E010E01",
    "set_period_dev0_drivers_3ms": "204#030000000000",
    "request_information_dev0": "200#R",
    "servo_on_dev3": "103#",
    "temperature_index_dev0": "0E0#1929FB7F",
}


def build() -> dict[str, dict]:
    messages = message_vectors()
    by_name = {m["name"]: m for m in messages}
    for name, text in LITERALS.items():
        got = by_name[name]["frame"]["cansend"]
        if got != text:
            raise SystemExit(f"make_can_vectors: {name} packs as {got}, spec literal is {text}")
    names = [m["name"] for m in messages]
    assert len(names) == len(set(names)), "duplicate vector names"
    return {
        "can_messages.json": {
            "format": FORMAT,
            "spec": "protocol/allegro_v4_can.md section 5",
            "generated_by": "protocol/tools/make_can_vectors.py",
            "note": "fields = the typed message; frame = the exact frame (data hex, upper case); "
                    "both directions must hold byte for byte. derived: q_rad = counts * rad_per_count, "
                    "tau_nm = pwm / 1200.",
            "vectors": messages,
        },
        "can_encode_helpers.json": helper_vectors(),
        "can_decode_sweep.json": sweep(),
        "can_invalid.json": {
            "format": FORMAT,
            "spec": "protocol/allegro_v4_can.md section 7",
            "generated_by": "protocol/tools/make_can_vectors.py",
            "note": "frames every decoder must reject with exactly this error code; text: strings the "
                    "cansend/candump text parser (Python, allegro-can) must reject",
            "frames": invalid_vectors(),
            "text": SYNTAX_INVALID,
        },
    }


def render(doc: dict) -> str:
    return json.dumps(doc, indent=1) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", action="store_true", help="do not write; exit 1 if a committed file differs")
    parser.add_argument("--out", type=Path, default=VECTOR_DIR, help="output directory (default: %(default)s)")
    args = parser.parse_args(argv)
    stale = []
    for fname, doc in build().items():
        path = args.out / fname
        text = render(doc)
        if args.check:
            if not path.exists() or path.read_text() != text:
                stale.append(str(path))
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
    if stale:
        print("stale vector files (run protocol/tools/make_can_vectors.py):", *stale, sep="\n  ", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
