#!/usr/bin/env python3
"""Write protocol/vectors/auth.json: the vectors of the signed envelope (protocol/auth.md).

The MAC input is laid out here from the specification, independently of the two
implementations (firmware/src/auth/setpoint_auth.cc, protocol/python/allegro_protocol/auth.py), and
every MAC is computed by the openssl command-line tool (`openssl mac -digest SHA256 -macopt
hexkey:<key> HMAC`), so the vectors check both implementations against a third. Payloads are
opaque bytes to the MAC; the setpoint payload is a fixed example encoding.

    .venv/bin/python protocol/tools/make_auth_vectors.py          # rewrite the file
    .venv/bin/python protocol/tools/make_auth_vectors.py --check  # exit 1 if it is stale
"""

from __future__ import annotations

import argparse
import json
import struct
import subprocess
import sys
from pathlib import Path

OUT = Path(__file__).resolve().parents[1] / "vectors" / "auth.json"
VERSION = 2
TAGS = {"setpoint": "ALLEGRO-AUTH-SETPOINT", "command": "ALLEGRO-AUTH-COMMAND",
        "state": "ALLEGRO-AUTH-STATE", "status": "ALLEGRO-AUTH-STATUS"}
KEYS = {1: "000102030405060708090a0b0c0d0e0f101112131415161718191a1b1c1d1e1f",
        7: "8703107eca9fa5db85b51b632f537a6beade2c3e236b5842732ce2a4f6cde489404142434445464748494a4b4c4d4e4f"}
WINDOW_US = 500_000
T0 = 1_765_000_000_000_000
# an encoded lcmt_allegro_setpoint (an earlier revision of the type: the MAC does not read it)
SETPOINT_PAYLOAD = "".join([
    "52ee431ca0cd9d510006454216075000000000000000002a00000017636473636d732065786563757465207665"
    "63746f7273000010bfd999999999999abfd3333333333334bfc999999999999abfb99999999999980000000000"
    "0000003fb99999999999983fc999999999999c3fd33333333333343fd999999999999a3fe00000000000003fe3"
    "3333333333333fe66666666666673fe999999999999b3feccccccccccccd3ff00000000000003ff19999999999"
    "9a0100000000000000000000000000000000000000000000000000000000000000000000000000000000000000"
    "000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000"
    "000000000000000000000000000000000000000000000000000000000000000000000000000000003fe9999999"
    "99999a3ff00000000000003ff0cccccccccccd3ff199999999999a3ff26666666666663ff33333333333333ff4"
    "0000000000003ff4cccccccccccd3ff599999999999a3ff66666666666663ff73333333333333ff80000000000"
    "003ff8cccccccccccd3ff999999999999a3ffa6666666666663ffb3333333333343ffc00000000000000000000"
    "000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000"
    "000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000"
    "00000000000000000000000000000000000000000000000000000000000000000000000000000a"
])
SETPOINT_TYPE = SETPOINT_PAYLOAD[:16]
CONTROL_TYPE = "0a1b2c3d4e5f6071"  # stands for lcmt_allegro_control's fingerprint in these vectors
HAND = "right-0001"
SETPOINT_BINDING = {"purpose": "setpoint", "channel": "ALLEGRO_SETPOINT_SIGNED", "hand_id": HAND,
                    "payload_type_hex": SETPOINT_TYPE}
COMMAND_BINDING = {"purpose": "command", "channel": "ALLEGRO_CONTROL_SIGNED", "hand_id": HAND,
                   "payload_type_hex": CONTROL_TYPE}

# RFC 4231 test cases 1, 2, 3 and 6: the HMAC-SHA256 itself
RFC4231 = [{'name': 'rfc4231_case1',
  'key_hex': '0b0b0b0b0b0b0b0b0b0b0b0b0b0b0b0b0b0b0b0b',
  'data_hex': '4869205468657265',
  'mac_hex': 'b0344c61d8db38535ca8afceaf0bf12b881dc200c9833da726e9376c2e32cff7'},
 {'name': 'rfc4231_case2',
  'key_hex': '4a656665',
  'data_hex': '7768617420646f2079612077616e7420666f72206e6f7468696e673f',
  'mac_hex': '5bdcc146bf60754e6a042426089575c75a003f089d2739839dec58b964ec3843'},
 {'name': 'rfc4231_case3',
  'key_hex': 'aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa',
  'data_hex': 'dddddddddddddddddddddddddddddddddddddddddddddddddddddddddddddddddddddddddddddddddddddddddddddddddddd',
  'mac_hex': '773ea91e36800e46854db8ebd09181a72959098b3ef8c122d9635514ced565fe'},
 {'name': 'rfc4231_case6',
  'key_hex': 'aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa',
  'data_hex': '54657374205573696e67204c6172676572205468616e20426c6f636b2d53697a65204b6579202d2048617368204b6579204669727374',
  'mac_hex': '60e431591ee0b67f0d8a26aacbf5b77f8e0bc6213728c5140546040f0ee37f54'}]

# key files: the same parser rules in both implementations
KEY_FILES = [{'name': 'two_keys_comments',
  'text': '# allegro setpoint keys\n'
          '1 000102030405060708090a0b0c0d0e0f101112131415161718191a1b1c1d1e1f\n'
          '\n'
          '7   '
          '8703107ECA9FA5DB85B51B632F537A6BEADE2C3E236B5842732CE2A4F6CDE489404142434445464748494A4B4C4D4E4F  '
          '# sender B\n',
  'key_ids': [1, 7]},
 {'name': 'empty', 'text': '# nothing\n\n', 'error_contains': 'no keys'},
 {'name': 'short_secret', 'text': '1 00112233\n', 'error_contains': 'line 1'},
 {'name': 'not_hex',
  'text': '1 zzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzz\n',
  'error_contains': 'hexadecimal'},
 {'name': 'duplicate_id',
  'text': '1 000102030405060708090a0b0c0d0e0f101112131415161718191a1b1c1d1e1f\n'
          '1 '
          '8703107eca9fa5db85b51b632f537a6beade2c3e236b5842732ce2a4f6cde489404142434445464748494a4b4c4d4e4f\n',
  'error_contains': 'duplicate key id 1'},
 {'name': 'bad_id',
  'text': 'x 000102030405060708090a0b0c0d0e0f101112131415161718191a1b1c1d1e1f\n',
  'error_contains': 'unsigned 32-bit'},
 {'name': 'id_too_large',
  'text': '4294967296 000102030405060708090a0b0c0d0e0f101112131415161718191a1b1c1d1e1f\n',
  'error_contains': 'unsigned 32-bit'},
 {'name': 'missing_secret', 'text': '\n\n5\n', 'error_contains': 'line 3'},
 {'name': 'secret_too_long',
  'text': '1 '
          'ababababababababababababababababababababababababababababababababababababababababababababababababababababababababababababababababab\n',
  'error_contains': 'hex digits'}]


def _string(text: str) -> bytes:
    raw = text.encode("ascii")
    return bytes([len(raw)]) + raw


def mac_input(binding: dict, version: int, key_id: int, sequence: int, utime_us: int, payload: bytes) -> bytes:
    """protocol/auth.md, "MAC input", field by field."""
    return (_string(TAGS[binding["purpose"]]) + struct.pack(">BIqq", version, key_id, sequence, utime_us)
            + _string(binding["hand_id"]) + _string(binding["channel"])
            + bytes.fromhex(binding["payload_type_hex"]) + struct.pack(">I", len(payload)) + payload)


def mac_input_v1(version: int, key_id: int, sequence: int, utime_us: int, payload: bytes) -> bytes:
    """The version-1 layout (no purpose, channel, type or hand), for the downgrade vector."""
    return b"ALLEGRO-SETPOINT-AUTH" + struct.pack(">BIqqI", version, key_id, sequence, utime_us, len(payload)) + payload


def openssl_hmac(key_hex: str, data: bytes) -> str:
    out = subprocess.run(["openssl", "mac", "-digest", "SHA256", "-macopt", f"hexkey:{key_hex}", "HMAC"],
                         input=data, capture_output=True, check=True).stdout
    return out.decode().strip().lower()


def message(key_id: int, sequence: int, utime_us: int, payload_hex: str = SETPOINT_PAYLOAD, *,
            version: int = VERSION, signed_for: dict = SETPOINT_BINDING, signed_key: int | None = None,
            v1: bool = False) -> dict:
    """A message signed with key `signed_key` (default: key_id's) for `signed_for`."""
    payload = bytes.fromhex(payload_hex)
    data = (mac_input_v1(version, key_id, sequence, utime_us, payload) if v1
            else mac_input(signed_for, version, key_id, sequence, utime_us, payload))
    return {"version": version, "key_id": key_id, "sequence": sequence, "utime_us": utime_us,
            "payload_hex": payload_hex, "mac_hex": openssl_hmac(KEYS[signed_key or key_id], data)}


def flip(msg: dict, hex_index: int, field: str = "mac_hex") -> dict:
    out = dict(msg)
    value = out[field]
    out[field] = value[:hex_index] + format(int(value[hex_index], 16) ^ 1, "x") + value[hex_index + 1:]
    return out


def step(note: str, now_us: int, msg: dict, expect: str, signed_for: dict | None = None) -> dict:
    s = {"note": note, "now_us": now_us, "message": msg, "expect": expect}
    if signed_for is not None:
        s["signed_for"] = signed_for
    return s


def mac_vector(name: str, binding: dict, key_id: int, sequence: int, utime_us: int, payload_hex: str) -> dict:
    payload = bytes.fromhex(payload_hex)
    data = mac_input(binding, VERSION, key_id, sequence, utime_us, payload)
    return {"name": name, "binding": binding, "key_id": key_id, "version": VERSION, "sequence": sequence,
            "utime_us": utime_us, "payload_hex": payload_hex, "mac_input_hex": data.hex(),
            "mac_hex": openssl_hmac(KEYS[key_id], data)}


def sessions() -> list[dict]:
    p = SETPOINT_PAYLOAD
    genuine = message(1, 100, T0)
    changed = p[:1157] + format(int(p[1157], 16) ^ 0x8, "x") + p[1158:]
    other_hand = dict(SETPOINT_BINDING, hand_id="left-0002")
    other_channel = dict(SETPOINT_BINDING, channel="ALLEGRO_CONTROL_SIGNED")
    other_type = dict(SETPOINT_BINDING, payload_type_hex=CONTROL_TYPE)
    as_command = dict(COMMAND_BINDING, channel=SETPOINT_BINDING["channel"], payload_type_hex=SETPOINT_TYPE)
    zeros = "00" * 4097
    return [
        {"name": "correct_replayed_forged", "steps": [
            step("genuine setpoint", T0 + 1000, genuine, "accepted"),
            step("the same message again", T0 + 2000, genuine, "replayed"),
            step("genuine MAC but an older sequence", T0 + 2000, message(1, 99, T0 + 1500), "replayed"),
            step("one MAC bit flipped", T0 + 3000, flip(message(1, 101, T0 + 3000), 1), "bad_mac"),
            step("the forged message did not consume sequence 101", T0 + 3100, message(1, 101, T0 + 3000), "accepted"),
            step("forged with a huge sequence", T0 + 4000,
                 dict(message(1, 2**50, T0 + 4000), mac_hex=genuine["mac_hex"]), "bad_mac"),
            step("and that did not lock the genuine sender out", T0 + 5000, message(1, 102, T0 + 5000), "accepted"),
            step("signed with another key than key_id says", T0 + 6000, message(1, 103, T0 + 6000, signed_key=7),
                 "bad_mac"),
            step("payload changed after signing", T0 + 6000,
                 dict(message(1, 103, T0 + 6000), payload_hex=changed), "bad_mac"),
            step("key 7 has its own sequence (104 > none)", T0 + 7000, message(7, 104, T0 + 7000), "accepted"),
            step("key 7: 6 <= 104", T0 + 7100, message(7, 6, T0 + 7100), "replayed"),
            step("key 1 unaffected by key 7", T0 + 7200, message(1, 103, T0 + 7200), "accepted"),
        ]},
        {"name": "time_window", "steps": [
            step("one microsecond older than the window", T0, message(1, 10, T0 - WINDOW_US - 1), "stale"),
            step("exactly at the old edge of the window", T0, message(1, 11, T0 - WINDOW_US), "accepted"),
            step("one microsecond beyond the window", T0, message(1, 12, T0 + WINDOW_US + 1), "from_future"),
            step("exactly at the future edge of the window", T0, message(1, 13, T0 + WINDOW_US), "accepted"),
            step("delayed for longer than the window", T0 + 5_500_001, message(1, 14, T0 + 5_000_000), "stale"),
        ]},
        {"name": "envelope_checks", "steps": [
            step("key id not in the key file", T0, dict(message(1, 1, T0), key_id=3), "unknown_key"),
            step("future envelope version", T0, message(1, 2, T0, version=3), "bad_version"),
            step("4097-byte payload, MAC valid", T0, message(1, 3, T0, zeros), "payload_too_large"),
            step("4096-byte payload is the limit", T0, message(1, 4, T0, zeros[:8192]), "accepted"),
            step("empty payload authenticates (the LCM decode after it rejects it)", T0, message(1, 5, T0, ""),
                 "accepted"),
        ]},
        # envelope v2: what the MAC binds, each refused without consuming a sequence
        {"name": "binding", "steps": [
            step("a version-1 envelope, genuinely signed in the version-1 layout (no downgrade)", T0,
                 message(1, 20, T0, version=1, v1=True), "bad_version"),
            step("a version-1 MAC relabelled as version 2", T0,
                 dict(message(1, 20, T0, version=1, v1=True), version=VERSION), "bad_mac"),
            step("signed for another hand that shares the key", T0, message(1, 21, T0, signed_for=other_hand),
                 "bad_mac", other_hand),
            step("signed for the command channel", T0, message(1, 22, T0, signed_for=other_channel),
                 "bad_mac", other_channel),
            step("signed with another payload type", T0, message(1, 23, T0, signed_for=other_type),
                 "bad_mac", other_type),
            step("signed as a command (its purpose tag) for this very channel", T0,
                 message(1, 24, T0, signed_for=as_command), "bad_mac", as_command),
            step("a genuine command (command binding) replayed onto the setpoint channel", T0,
                 message(1, 25, T0, signed_for=COMMAND_BINDING), "bad_mac", COMMAND_BINDING),
            step("none of them consumed a sequence: 20 is still fresh", T0, message(1, 20, T0), "accepted"),
        ]},
    ]


def build() -> dict:
    zeros_ff = "00ff"
    return {
        "description": "Vectors of the signed envelope, version 2 (lcmt_signed_setpoint around a setpoint or a "
        "command; layout in protocol/auth.md). Loaded by firmware/test/setpoint_auth_test.cc and "
        "tests/protocol/test_auth.py. mac = HMAC-SHA256(key, mac_input); mac_input = tag_len u8 | tag | version u8 | "
        "key_id u32 | sequence i64 | utime_us i64 | hand_id_len u8 | hand_id | channel_len u8 | channel | "
        "payload_type u64 | payload_size u32 | payload, integers big-endian. A session is verified with the "
        "verifier of `binding` (its own or the file's); a step's `signed_for` says what its message was signed for. "
        "MACs were computed with the openssl CLI (`openssl mac -digest SHA256 -macopt hexkey:<key> HMAC`), "
        "independently of both implementations, by protocol/tools/make_auth_vectors.py. The keys are public test "
        "keys; never deploy them.",
        "version": VERSION,
        "purpose_tags": TAGS,
        "window_us": WINDOW_US,
        "binding": SETPOINT_BINDING,
        "keys": [{"key_id": k, "secret_hex": v} for k, v in KEYS.items()],
        "hmac_sha256_rfc4231": RFC4231,
        "mac_vectors": [
            mac_vector("setpoint_key1", SETPOINT_BINDING, 1, T0, T0, SETPOINT_PAYLOAD),
            mac_vector("empty_payload_key7", SETPOINT_BINDING, 7, 5, T0 + 123, ""),
            mac_vector("negative_fields_key1", SETPOINT_BINDING, 1, -2, -1, zeros_ff),
            mac_vector("command_key7_longest_hand_id", dict(COMMAND_BINDING, hand_id="h" * 32), 7, 9, T0, CONTROL_TYPE + "01"),
            mac_vector("status_key1", {"purpose": "status", "channel": "ALLEGRO_STATUS_SIGNED", "hand_id": HAND,
                                       "payload_type_hex": "1122334455667788"}, 1, 3, T0, "1122334455667788"),
            mac_vector("state_key1", {"purpose": "state", "channel": "ALLEGRO_STATE_SIGNED", "hand_id": HAND,
                                      "payload_type_hex": "8877665544332211"}, 1, 4, T0, "8877665544332211"),
        ],
        "sessions": sessions(),
        "key_files": KEY_FILES,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if the committed file differs")
    args = parser.parse_args(argv)
    text = json.dumps(build(), indent=1) + "\n"
    if args.check:
        if OUT.read_text() != text:
            print(f"{OUT} is stale: run {Path(__file__).name}", file=sys.stderr)
            return 1
        return 0
    OUT.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
