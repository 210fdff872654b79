"""tools/allegro_tools/deploy/auth.py against protocol/vectors/auth.json (shared with the firmware)."""

import json
import os
from pathlib import Path

import pytest

from allegro_tools.deploy import auth

VECTORS = json.loads((Path(__file__).resolve().parents[2] / "protocol/vectors/auth.json").read_text())
KEYS = {k["key_id"]: bytes.fromhex(k["secret_hex"]) for k in VECTORS["keys"]}


def message(j: dict) -> auth.SignedMessage:
    return auth.SignedMessage(
        j["version"], j["key_id"], j["sequence"], j["utime_us"], bytes.fromhex(j["payload_hex"]), bytes.fromhex(j["mac_hex"])
    )


@pytest.mark.parametrize("v", VECTORS["hmac_sha256_rfc4231"], ids=lambda v: v["name"])
def test_hmac_primitive_matches_rfc4231(v):
    import hmac

    assert hmac.new(bytes.fromhex(v["key_hex"]), bytes.fromhex(v["data_hex"]), "sha256").hexdigest() == v["mac_hex"]


@pytest.mark.parametrize("v", VECTORS["mac_vectors"], ids=lambda v: v["name"])
def test_mac_input_and_mac_match_vectors(v):
    payload = bytes.fromhex(v["payload_hex"])
    args = (v["version"], v["key_id"], v["sequence"], v["utime_us"], payload)
    assert auth.mac_input(*args).hex() == v["mac_input_hex"]
    assert auth.compute_mac(KEYS[v["key_id"]], *args).hex() == v["mac_hex"]


@pytest.mark.parametrize("session", VECTORS["sessions"], ids=lambda s: s["name"])
def test_sessions_give_expected_verdicts(session):
    verifier = auth.Verifier(KEYS, window_us=VECTORS["window_us"])
    for step in session["steps"]:
        verdict = verifier.verify(message(step["message"]), step["now_us"])
        assert verdict.value == step["expect"], step["note"]
    assert sum(verifier.counts.values()) == len(session["steps"])


def test_signer_output_verifies_and_sequence_increases():
    now = [1_765_000_000_000_000]
    signer = auth.Signer(7, KEYS[7], clock_us=lambda: now[0])
    verifier = auth.Verifier(KEYS)
    payload = bytes.fromhex(VECTORS["mac_vectors"][0]["payload_hex"])
    first = signer.sign(payload)
    assert first.sequence == now[0]  # starts at the start time, so it survives sender restarts
    now[0] += 3000
    second = signer.sign(payload)
    assert second.sequence == now[0] and second.utime_us == now[0]   # follows the clock
    third = signer.sign(payload)                                      # same microsecond: +1
    assert third.sequence == second.sequence + 1
    assert verifier.verify(first, now[0]) is auth.Verdict.ACCEPTED
    assert verifier.verify(second, now[0]) is auth.Verdict.ACCEPTED
    assert verifier.verify(first, now[0]) is auth.Verdict.REPLAYED
    # a restarted sender (new Signer, later start time) is accepted without resetting the firmware
    now[0] += 1_000_000
    restarted = auth.Signer(7, KEYS[7], clock_us=lambda: now[0]).sign(payload)
    assert verifier.verify(restarted, now[0]) is auth.Verdict.ACCEPTED


def test_signer_matches_compute_mac():
    signer = auth.Signer(1, KEYS[1], clock_us=lambda: 5, start_sequence=9)
    m = signer.sign(b"abc")
    assert (m.version, m.key_id, m.sequence, m.utime_us) == (auth.VERSION, 1, 9, 5)
    assert m.mac == auth.compute_mac(KEYS[1], auth.VERSION, 1, 9, 5, b"abc")


def test_every_payload_bit_flip_is_rejected():
    genuine = message(VECTORS["mac_vectors"][0])
    for i in range(len(genuine.payload) * 8):
        payload = bytearray(genuine.payload)
        payload[i // 8] ^= 1 << (i % 8)
        forged = auth.SignedMessage(genuine.version, genuine.key_id, genuine.sequence, genuine.utime_us, bytes(payload), genuine.mac)
        assert auth.Verifier(KEYS).verify(forged, genuine.utime_us) is auth.Verdict.BAD_MAC


@pytest.mark.parametrize("case", VECTORS["key_files"], ids=lambda c: c["name"])
def test_key_files(case):
    if "key_ids" in case:
        keys = auth.parse_key_file(case["text"])
        assert list(keys) == case["key_ids"]
        assert keys[1] == KEYS[1]
    else:
        with pytest.raises(auth.KeyFileError, match=case["error_contains"]):
            auth.parse_key_file(case["text"])


def test_load_key_file_refuses_unsafe_files(tmp_path):
    path = tmp_path / "setpoint-keys"
    path.write_text(auth.format_key_line(3, KEYS[1]) + "\n")
    path.chmod(0o644)
    with pytest.raises(auth.KeyFileError, match="readable or writable by others .*chmod 0600"):
        auth.load_key_file(path)
    path.chmod(0o640)
    assert auth.load_key_file(path) == {3: KEYS[1]}
    # the firmware's other rules (ReadKeyFile): no group write, no symlink, a regular file
    path.chmod(0o660)
    with pytest.raises(auth.KeyFileError, match="writable by group or others"):
        auth.load_key_file(path)
    path.chmod(0o600)
    link = tmp_path / "link"
    link.symlink_to(path)
    with pytest.raises(auth.KeyFileError, match="symbolic link"):
        auth.load_key_file(link)
    tmp_path.chmod(0o700)
    with pytest.raises(auth.KeyFileError, match="not a regular file"):
        auth.load_key_file(tmp_path)


def test_bad_arguments_raise():
    with pytest.raises(ValueError, match="32..64 bytes"):
        auth.Signer(1, b"short")
    with pytest.raises(ValueError, match="unsigned 32-bit"):
        auth.Signer(-1, KEYS[1])
    with pytest.raises(ValueError, match="at most 4096"):
        auth.Signer(1, KEYS[1]).sign(bytes(4097))
    with pytest.raises(ValueError, match="window_us"):
        auth.Verifier(KEYS, window_us=0)
    with pytest.raises(ValueError, match="window_us"):
        auth.Verifier(KEYS, window_us=3_600_000_000)   # an hour: seconds at most
    with pytest.raises(ValueError, match="1..8 keys"):
        auth.Verifier({})


def test_cli_keygen_and_check(tmp_path, capsys):
    assert auth.main(["keygen", "--key-id", "4"]) == 0
    line = capsys.readouterr().out.strip()
    key_id, secret_hex = line.split()
    assert key_id == "4" and len(bytes.fromhex(secret_hex)) == auth.MIN_KEY_BYTES
    path = tmp_path / "keys"
    path.write_text(line + "\n")
    os.chmod(path, 0o600)
    assert auth.main(["check", str(path)]) == 0
    assert "1 key(s), ids 4" in capsys.readouterr().out
    path.write_text("4 00\n")
    assert auth.main(["check", str(path)]) == 1
    assert "line 1" in capsys.readouterr().err
    assert auth.main(["keygen", "--key-id", str(2**32)]) == 2


def test_lcm_round_trip():
    lcm_types = pytest.importorskip("allegro_lcm")  # generated by make build
    if not hasattr(lcm_types, "lcmt_signed_setpoint"):
        pytest.skip("build/lcm/python predates lcmt_signed_setpoint; run make build")
    m = message(VECTORS["mac_vectors"][0])
    decoded = lcm_types.lcmt_signed_setpoint.decode(m.to_lcm().encode())
    assert auth.SignedMessage.from_lcm(decoded) == m


def test_two_senders_sharing_a_key_stay_in_order():
    # the planner signs for minutes, then the operator's allegro-ctl (started later) sends one
    # command, then the planner again: the firmware's per-key replay check must accept all three
    now = [1_765_000_000_000_000]
    clock = lambda: now[0]  # noqa: E731
    planner = auth.Signer(7, KEYS[7], clock_us=clock)
    payload = bytes.fromhex(VECTORS["mac_vectors"][0]["payload_hex"])
    verifier = auth.Verifier(KEYS)
    for _ in range(100):
        assert verifier.verify(planner.sign(payload), now[0]) is auth.Verdict.ACCEPTED
        now[0] += 3000
    ctl = auth.Signer(7, KEYS[7], clock_us=clock)
    assert verifier.verify(ctl.sign(payload), now[0]) is auth.Verdict.ACCEPTED
    now[0] += 3000
    assert verifier.verify(planner.sign(payload), now[0]) is auth.Verdict.ACCEPTED
