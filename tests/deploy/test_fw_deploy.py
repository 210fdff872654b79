"""allegro-fw's deployment features: network mode needs authentication, signed setpoints in the rig
(a forged, a replayed and a correct one), and `--check-rt`.

They exercise the firmware binary; a binary without one of the features skips naming it, and make
test fails on any skip (tests/conftest.py). The rig tests reuse the scripted hand and LCM link of
tests/firmware/test_fw_rig.py. Marker split for the network-mode tests: the firmware in the split
rig's guest on vcan0, the scripted hand on the hand's line and LCM across the rig's network link,
as a lab network carries it (natively all on vcan0 where the kernel has CAN). The sd_notify test
stays in the guest (marker rig): its socket is a local one.
"""

from __future__ import annotations

import contextlib
import importlib.util
import json
import os
import socket
import subprocess
import threading
import time
from pathlib import Path

import pytest
from allegro_lcm import lcmt_allegro_control, lcmt_allegro_setpoint, lcmt_allegro_state, lcmt_allegro_status, lcmt_signed_setpoint
from allegro_protocol import auth, channels
from allegro_protocol.signed_feedback import FeedbackVerifier
from allegro_protocol.signed_publish import SIGNED_CHANNELS

REPO = Path(__file__).resolve().parents[2]
FW = Path(os.environ.get("ALLEGRO_FW_BIN", REPO / "build" / "firmware" / "allegro-fw"))
MODEL = REPO / "firmware" / "config" / "allegro_v4_right.model.toml"


def _fw_rig_module():
    spec = importlib.util.spec_from_file_location("_fw_rig_helpers", REPO / "tests" / "firmware" / "test_fw_rig.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


FWR = _fw_rig_module()   # the scripted hand, the LCM link, the firmware's side and the test keys
KEY, OPERATOR_KEY, FEEDBACK_KEY, HAND = FWR.KEY, FWR.OPERATOR_KEY, FWR.FEEDBACK_KEY, FWR.HAND
write_key_file = FWR.write_key_file
AUTH_TABLE = 'required = true\ncommand_key_ids = [2]\nhand_id = "right-0001"\nkey_file = "{keys}"\n'
SETPOINT_CHANNEL_SIGNED = auth.SIGNED_SETPOINT_CHANNEL
CONTROL_CHANNEL_SIGNED = SIGNED_CHANNELS[channels.CONTROL][0]


def need_fw() -> None:
    if not FW.is_file():
        pytest.skip(f"{FW} not built (make build)")


def fw_help() -> str:
    need_fw()
    return subprocess.run([str(FW), "--help"], capture_output=True, text=True, timeout=60).stdout


def minimal_config(tmp_path: Path, extra: str) -> Path:
    path = tmp_path / "fw.toml"
    path.write_text(f'format = "allegro-fw-config/1"\n[hand]\nmodel_file = "{MODEL}"\n{extra}')
    return path


def check_config(config: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(FW), "--check-config", "--config", str(config)], capture_output=True, text=True, timeout=60)


def need_auth_support(tmp_path: Path) -> None:
    need_fw()
    keys = write_key_file(tmp_path)
    r = check_config(minimal_config(tmp_path, "[auth]\n" + AUTH_TABLE.format(keys=keys)))
    assert r.returncode == 0, r.stderr


def test_network_lcm_url_without_auth_is_refused(tmp_path):
    need_auth_support(tmp_path)
    r = check_config(minimal_config(tmp_path, '[lcm]\nurl = "udpm://239.255.76.67:7667?ttl=1"\n'))
    assert r.returncode == 2, r.stderr
    assert "auth" in r.stderr
    keys = write_key_file(tmp_path)
    ok = check_config(minimal_config(tmp_path, '[lcm]\nurl = "udpm://239.255.76.67:7667?ttl=1"\n'
                                               "[auth]\n" + AUTH_TABLE.format(keys=keys)))
    assert ok.returncode == 0, ok.stderr


def test_world_readable_key_file_is_refused(tmp_path):
    need_auth_support(tmp_path)
    keys = write_key_file(tmp_path)
    keys.chmod(0o644)
    r = check_config(minimal_config(tmp_path, "[auth]\n" + AUTH_TABLE.format(keys=keys)))
    assert r.returncode == 2 and "setpoint-keys" in r.stderr


def test_keys_have_roles(tmp_path):
    """Network mode names the operators' keys (commands); the others sign setpoints only."""
    need_auth_support(tmp_path)
    keys = write_key_file(tmp_path)
    r = check_config(minimal_config(tmp_path, f'[auth]\nrequired = true\nkey_file = "{keys}"\n'))
    assert r.returncode == 2 and "auth.command_key_ids is not set" in r.stderr, r.stderr
    r = check_config(minimal_config(tmp_path, f'[auth]\nrequired = true\ncommand_key_ids = [1, 2, 3]\nkey_file = "{keys}"\n'))
    assert r.returncode == 2 and "none is left to sign setpoints" in r.stderr, r.stderr
    r = check_config(minimal_config(tmp_path, '[auth]\nwindow_ms = 3600000\n'))
    assert r.returncode == 2 and "auth.window_ms" in r.stderr, r.stderr


def test_network_mode_needs_a_hand_id(tmp_path):
    """Envelope v2 binds every signature to the hand: network mode names it (auth.hand_id)."""
    need_auth_support(tmp_path)
    keys = write_key_file(tmp_path)
    table = f'[auth]\nrequired = true\ncommand_key_ids = [2]\nkey_file = "{keys}"\n'
    r = check_config(minimal_config(tmp_path, table))
    assert r.returncode == 2 and "auth.hand_id" in r.stderr, r.stderr
    r = check_config(minimal_config(tmp_path, table + 'hand_id = "right 1"\n'))
    assert r.returncode == 2 and "auth.hand_id" in r.stderr, r.stderr


def test_check_rt_reports_every_check_as_json():
    if "--check-rt" not in fw_help():
        pytest.skip("allegro-fw has no --check-rt yet (firmware/src/rt_check/rt_check.h is ready)")
    r = subprocess.run([str(FW), "--check-rt", "--json", "--can", "nosuchcan0"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 1, r.stderr  # no such CAN interface here: a failure
    report = json.loads(r.stdout)
    checks = {f["check"]: f for f in report["findings"]}
    assert report["ok"] is False
    assert {"kernel", "sched_fifo", "memlock", "cpu", "can"} <= set(checks)
    assert checks["can"]["status"] == "fail" and "peak_usb" in checks["can"]["fix"]


@pytest.mark.split
def test_rig_check_rt_on_the_rig_interface(can_lines, kernel_process, shared_tmp):
    if "--check-rt" not in fw_help():
        pytest.skip("allegro-fw has no --check-rt yet")
    out = shared_tmp / "check-rt.json"
    p = kernel_process(["sh", "-c", 'exec "$@" >"$0"', str(out), str(FW), "--check-rt", "--json", "--can", can_lines.kernel],
                       "check-rt")
    p.wait(240)
    checks = {f["check"]: f for f in json.loads(out.read_text())["findings"]}
    assert checks["can"]["status"] == "ok", checks["can"]
    assert "vcan" in checks["can"]["detail"]


def signed_setpoint_bytes(rig, signer: auth.Signer, q_d, sequence: int) -> tuple[bytes, auth.SignedMessage]:
    m = lcmt_allegro_setpoint()
    m.utime = time.time_ns() // 1000
    m.session = rig.status.session  # a planner started after the arm: the firmware's current session
    m.sequence = sequence
    m.sender = "test_fw_deploy"
    m.num_joints = 16
    m.q_d_rad = list(q_d)
    m.stiffness_mode = lcmt_allegro_setpoint.STIFFNESS_PER_JOINT
    m.k_q_nm_per_rad = [2.0] * 16
    m.alpha_nm_per_rad = 0.0
    m.gamma = [0.0] * 16
    m.has_k_d = False
    m.k_d_nm_s_per_rad = [0.0] * 16
    m.interpolation_cycles = 1
    signed = signer.sign(m.encode(), auth.Purpose.SETPOINT, SETPOINT_CHANNEL_SIGNED)
    return signed.to_lcm().encode(), signed


@pytest.fixture
def network_rig(can_lines, lcm_url, shared_tmp, kernel_process):
    """What network_mode_firmware needs: the bus lines, LCM (across the split rig's link: network
    mode, as on a lab network) and a folder and launcher for the firmware's side of the rig."""
    return can_lines, lcm_url, shared_tmp, kernel_process


@contextlib.contextmanager
def network_mode_firmware(network_rig, **overrides: str):
    """(test_fw_rig module, link, firmware) of allegro-fw --arm with auth.required and the test key
    against the scripted hand; stopped at the end, which must be a clean exit."""
    can_lines, lcm_url, folder, kernel_process = network_rig
    need_auth_support(folder)
    fwr = FWR
    config = fwr.write_config(folder, **{**fwr.auth_overrides(write_key_file(folder)), **overrides})
    hand = fwr.ScriptedHand(can_lines.hand)
    hand.start()
    link = fwr.FwLink(lcm_url)
    fw = fwr.Firmware(can_lines.kernel, lcm_url, config, "--arm", launcher=kernel_process)
    try:
        yield fwr, link, fw
    finally:
        code = fw.stop()
        print("allegro-fw log:\n" + "".join(fw.log))
        link.close()
        hand.close()
    assert code == 0


@pytest.mark.split
def test_rig_forged_replayed_unsigned_and_correct_setpoints(network_rig):
    with network_mode_firmware(network_rig) as (fwr, link, fw):
        status = link.wait_status(lambda s: s.state == fwr.STATE["armed"], "armed")
        accepted, rejected = status.setpoints_accepted, status.setpoints_rejected

        # unsigned: rejected and counted
        link.setpoint(fwr.Q_RAD)
        status = link.wait_status(lambda s: s.setpoints_rejected > rejected, "the plain setpoint rejected")
        assert "unauthenticated" in status.last_reject_reason and status.setpoints_accepted == accepted
        rejected = status.setpoints_rejected

        # correct: accepted, the firmware tracks it
        signer = auth.Signer(1, KEY, HAND)
        data, genuine = signed_setpoint_bytes(link, signer, fwr.Q_RAD, sequence=1)
        link.lc.publish(SETPOINT_CHANNEL_SIGNED, data)
        status = link.wait_status(lambda s: s.setpoints_accepted > accepted, "the signed setpoint accepted")
        assert status.state == fwr.STATE["tracking"] and status.setpoints_rejected == rejected
        accepted = status.setpoints_accepted

        # replayed: the same bytes again
        link.lc.publish(SETPOINT_CHANNEL_SIGNED, data)
        status = link.wait_status(lambda s: s.setpoints_rejected > rejected, "the replay rejected")
        assert "replayed" in status.last_reject_reason and status.setpoints_accepted == accepted
        rejected = status.setpoints_rejected

        # forged: a fresh sequence, MAC not from the key
        _, next_msg = signed_setpoint_bytes(link, signer, fwr.Q_RAD, sequence=2)
        forged = auth.SignedMessage(next_msg.version, next_msg.key_id, next_msg.sequence, next_msg.utime_us,
                                    next_msg.payload, bytes([next_msg.mac[0] ^ 1]) + next_msg.mac[1:])
        link.lc.publish(SETPOINT_CHANNEL_SIGNED, forged.to_lcm().encode())
        status = link.wait_status(lambda s: s.setpoints_rejected > rejected, "the forged setpoint rejected")
        assert "bad_mac" in status.last_reject_reason and status.setpoints_accepted == accepted

        # and the genuine sender is not locked out by the forgery
        link.lc.publish(SETPOINT_CHANNEL_SIGNED, next_msg.to_lcm().encode())
        link.wait_status(lambda s: s.setpoints_accepted > accepted, "the next genuine setpoint accepted")


@pytest.mark.split
def test_rig_envelopes_with_impossible_sizes_are_counted_not_fatal(network_rig):
    """payload_size -1 and 2^31 - 1 on both signed channels (lcm-gen's decoder threw, or allocated
    2 GiB before its bounds check): counted per channel, the firmware runs on and takes the next
    genuine setpoint."""
    with network_mode_firmware(network_rig) as (fwr, link, fw):
        status = link.wait_status(lambda s: s.state == fwr.STATE["armed"], "armed")
        signer = auth.Signer(1, KEY, HAND)
        data, _ = signed_setpoint_bytes(link, signer, fwr.Q_RAD, sequence=1)
        at = 8 + 1 + 4 + 8 + 8     # fingerprint, version, key_id, sequence, utime: then payload_size
        for size in (-1, 2**31 - 1, -2**31):
            bad = data[:at] + size.to_bytes(4, "big", signed=True) + data[at + 4:]
            link.lc.publish(SETPOINT_CHANNEL_SIGNED, bad)
            link.lc.publish(CONTROL_CHANNEL_SIGNED, bad)
        link.lc.publish(channels.SETPOINT, fwr.crash_setpoint())
        status = link.wait_status(lambda s: s.malformed_signed_setpoint == 3 and s.malformed_signed_control == 3
                                  and s.malformed_setpoint == 1, "each impossible packet counted on its channel")
        assert fw.proc.poll() is None and status.state == fwr.STATE["armed"]
        accepted = status.setpoints_accepted
        link.lc.publish(SETPOINT_CHANNEL_SIGNED, data)
        link.wait_status(lambda s: s.setpoints_accepted > accepted, "the genuine signed setpoint accepted")


def signed_command_bytes(signer: auth.Signer, command: int) -> bytes:
    m = lcmt_allegro_control()
    m.utime, m.sequence, m.sender, m.command = time.time_ns() // 1000, time.monotonic_ns(), "test_fw_deploy", command
    return signer.sign(m.encode(), auth.Purpose.COMMAND, CONTROL_CHANNEL_SIGNED).to_lcm().encode()


def forged(data: bytes) -> bytes:
    """An envelope with the last MAC bit flipped: a valid-looking key id and fresh sequence, no key."""
    return data[:-1] + bytes([data[-1] ^ 1])


def flood(link, fwr, bursts, counter: str, what: str) -> int:
    """Publish every burst (lists of (channel, bytes), made when it is its turn: signed ones stay
    inside the time window), waiting after each until status counter `counter` has counted it, so
    that the count is exact however slow the guest (no UDP buffer overrun hides a packet).
    Returns how many were sent."""
    base = getattr(link.status, counter)
    sent = 0
    for burst in bursts:
        for channel, data in burst:
            link.lc.publish(channel, data)
        sent += len(burst)
        link.wait_status(lambda s, n=sent: getattr(s, counter) - base >= n, f"{what}: {sent} counted")
    return sent


@pytest.mark.split
def test_rig_signed_commands_survive_a_flood_and_a_replayed_disarm_is_refused(network_rig):
    """Network mode: unsigned holds and disarms from this machine, forged signed ARMs and a
    captured signed DISARM replayed, in floods far beyond the 16-entry command queue, are all
    refused and counted; the genuine signed ARM right after them arms the hand."""

    C = lcmt_allegro_control
    with network_mode_firmware(network_rig) as (fwr, link, fw):
        link.wait_status(lambda s: s.state == fwr.STATE["armed"], "armed (--arm)")
        operator = auth.Signer(2, OPERATOR_KEY, HAND)
        disarm = signed_command_bytes(operator, C.COMMAND_DISARM)
        link.lc.publish(CONTROL_CHANNEL_SIGNED, disarm)
        link.wait_status(lambda s: s.state == fwr.STATE["idle"], "the signed disarm")
        unsigned = []
        for command in (C.COMMAND_HOLD, C.COMMAND_DISARM):
            m = C()
            m.utime, m.sequence, m.sender, m.command = time.time_ns() // 1000, 1, "flood", command
            unsigned.append(m.encode())
        # forged ARMs: fresh sequences far above the operator's (a forgery must not advance them)
        forger = auth.Signer(2, OPERATOR_KEY, HAND, start_sequence=2**62)

        def burst():
            return ([(channels.CONTROL, unsigned[i % 2]) for i in range(10)]
                    + [(CONTROL_CHANNEL_SIGNED, forged(signed_command_bytes(forger, C.COMMAND_ARM))) for _ in range(10)]
                    + [(CONTROL_CHANNEL_SIGNED, disarm)] * 10)
        before = link.status.auth_rejected_control
        sent = flood(link, fwr, (burst() for _ in range(9)), "auth_rejected_control", "the command flood")
        # the last burst and at once the genuine ARM behind it
        last = burst()
        for channel, data in last:
            link.lc.publish(channel, data)
        link.lc.publish(CONTROL_CHANNEL_SIGNED, signed_command_bytes(operator, C.COMMAND_ARM))
        sent += len(last)
        status = link.wait_status(lambda s: s.state == fwr.STATE["armed"] and s.auth_rejected_control - before == sent,
                                  "armed by the genuine ARM behind the flood, every flood packet counted")
        print(f"command flood: {sent} packets refused and counted")
        # the captured disarm once more, with the hand armed: refused as a replay, the hand stays armed
        link.lc.publish(CONTROL_CHANNEL_SIGNED, disarm)
        status = link.wait_status(lambda s: s.auth_rejected_control - before == sent + 1, "the replayed disarm counted")
        # its sequence was used; once older than the window (10 s here) it is stale as well
        assert status.auth_last_rejection in (lcmt_signed_setpoint.VERDICT_REPLAYED, lcmt_signed_setpoint.VERDICT_STALE)
        assert all(s.state == fwr.STATE["armed"] for s in link.next_statuses(3, "still armed"))
        assert fw.proc.poll() is None


@pytest.mark.split
def test_rig_forged_flood_leaves_the_watchdog_quiet_and_cross_binding_replays_fail(network_rig):
    """A genuine planner streams signed setpoints while an attacker floods the signed setpoint
    channel: forged MACs with a valid key id, setpoints genuinely signed for another hand that
    shares the key file, and a genuine signed ARM replayed onto the setpoint channel. Every one
    is refused and counted with its reason, the planner's stream keeps the firmware tracking and
    the setpoint watchdog (1.5 s here) never engages."""

    with network_mode_firmware(network_rig) as (fwr, link, fw):
        link.wait_status(lambda s: s.state == fwr.STATE["armed"], "armed (--arm)")
        planner = auth.Signer(1, KEY, HAND)
        halt = threading.Event()
        streamed = [0]

        def stream() -> None:
            while not halt.is_set():
                data, _ = signed_setpoint_bytes(link, planner, fwr.Q_RAD, sequence=streamed[0] + 1)
                link.lc.publish(SETPOINT_CHANNEL_SIGNED, data)
                streamed[0] += 1
                halt.wait(fwr.PERIOD_MS / 1000.0)

        streamer = threading.Thread(target=stream, daemon=True)
        streamer.start()
        try:
            status = link.wait_status(lambda s: s.state == fwr.STATE["tracking"], "tracking the signed stream")
            timeouts, accepted, before = status.setpoint_timeouts, status.setpoints_accepted, status.auth_rejected_setpoint
            t0 = status.utime
            # fresh sequences far above the planner's, so each costs the firmware an HMAC (an old
            # one would be refused as a replay before it): a forger with the planner's key id, and
            # the planner's key itself signing for another hand that shares the key file
            forger = auth.Signer(1, KEY, HAND, start_sequence=2**62)
            other_hand = auth.Signer(1, KEY, "left-0002", start_sequence=2**62)
            arm = signed_command_bytes(auth.Signer(2, OPERATOR_KEY, HAND), lcmt_allegro_control.COMMAND_ARM)

            def burst():
                return ([(SETPOINT_CHANNEL_SIGNED, forged(signed_setpoint_bytes(link, forger, fwr.Q_RAD, 1)[0]))
                         for _ in range(20)]
                        + [(SETPOINT_CHANNEL_SIGNED, signed_setpoint_bytes(link, other_hand, fwr.Q_RAD, 1)[0])
                           for _ in range(4)])
            sent = flood(link, fwr, (burst() for _ in range(25)), "auth_rejected_setpoint", "the forged flood")
            status = link.wait_status(lambda s: s.auth_rejected_setpoint - before == sent, "the flood counted")
            assert status.auth_last_rejection == lcmt_signed_setpoint.VERDICT_BAD_MAC
            assert "bad_mac" in status.last_reject_reason
            link.lc.publish(SETPOINT_CHANNEL_SIGNED, arm)
            status = link.wait_status(lambda s: s.auth_rejected_setpoint - before == sent + 1, "the replayed ARM counted")
            assert status.auth_last_rejection == lcmt_signed_setpoint.REJECT_PAYLOAD_TYPE
            seconds = (status.utime - t0) / 1e6
            print(f"forged flood: {sent + 1} refused in {seconds:.1f} s of firmware time (the pace of the sender, "
                  f"which waits for each burst to be counted); genuine accepted meanwhile "
                  f"{status.setpoints_accepted - accepted}")
            assert status.setpoint_timeouts == timeouts, "the flood starved the genuine stream: the watchdog engaged"
            assert status.state == fwr.STATE["tracking"]
            assert status.setpoints_accepted > accepted
        finally:
            halt.set()
            streamer.join(5)
        assert fw.proc.poll() is None


@pytest.mark.split
def test_rig_signed_state_and_status_verify_in_python_and_allegro_ctl(network_rig):
    """auth.feedback_key_id: allegro-fw signs every state and status (C++ Signer); the Python
    FeedbackVerifier (the planner's) opens them, and allegro-ctl --feedback-key-file reads the
    status from them alone. Signed for this hand only: a verifier of another hand refuses them."""

    with network_mode_firmware(network_rig, auth__feedback_key_id="3") as (fwr, link, fw):
        got: dict[str, list[bytes]] = {channels.STATE: [], channels.STATUS: []}
        for plain in got:
            link.lc.subscribe(plain + "_SIGNED", lambda _c, d, plain=plain: got[plain].append(d))
        link.wait_status(lambda s: s.state == fwr.STATE["armed"], "armed (--arm)")
        fwr.wait_for(lambda: len(got[channels.STATE]) >= 20 and len(got[channels.STATUS]) >= 3, "signed feedback")
        # the newest ones, within the window (10 s, the longest: the guest is slow, not far)
        window = auth.MAX_WINDOW_US
        mine = FeedbackVerifier({3: FEEDBACK_KEY}, HAND, window_us=window)
        other = FeedbackVerifier({3: FEEDBACK_KEY}, "left-0002", window_us=window)
        states = [mine.open(channels.STATE, d) for d in list(got[channels.STATE])[-20:]]
        statuses = [mine.open(channels.STATUS, d) for d in list(got[channels.STATUS])[-3:]]
        assert all(p is not None for p in states + statuses), mine.rejected
        assert [lcmt_allegro_state.decode(p).num_joints for p in states] == [16] * 20
        assert all(lcmt_allegro_status.decode(p).state == fwr.STATE["armed"] for p in statuses)
        assert other.open(channels.STATUS, got[channels.STATUS][-1]) is None and other.rejected == {"bad_mac": 1}
        lcm_url, folder = network_rig[1], network_rig[2]
        key_file = folder / "feedback.key"
        key_file.write_text(auth.format_key_line(3, FEEDBACK_KEY) + "\n")
        key_file.chmod(0o600)
        r = subprocess.run([str(REPO / ".venv" / "bin" / "allegro-ctl"), "--lcm-url", lcm_url, "--timeout", str(fwr.WAIT_S),
                            "--feedback-key-file", str(key_file), "--feedback-window-ms", "10000", "--hand-id", HAND,
                            "--json", "status"],
                           capture_output=True, text=True, timeout=fwr.WAIT_S * 4)
        assert r.returncode == 0, r.stderr
        assert json.loads(r.stdout)["state"] == "armed"


@pytest.mark.rig
def test_rig_sd_notify_ready_and_watchdog(can_interface, lcm_url, tmp_path):
    """The contract of allegro-fw.service (Type=notify, WatchdogSec): READY=1 once started, then
    WATCHDOG=1 pings well within the watchdog period, STOPPING=1 on SIGTERM."""

    need_fw()
    if b"READY=1" not in FW.read_bytes():
        pytest.skip("allegro-fw does not notify systemd yet (sd_notify READY=1 / WATCHDOG=1); "
                    "allegro-fw.service is Type=notify")
    fwr = FWR
    path = tmp_path / "notify.sock"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(str(path))
    sock.settimeout(1.0)
    hand = fwr.ScriptedHand(can_interface)
    hand.start()
    env = {"NOTIFY_SOCKET": str(path), "WATCHDOG_USEC": "30000000"}  # 30 s: generous for the TCG guest
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)  # fwr.Firmware inherits the environment
    try:
        fw = fwr.Firmware(can_interface, lcm_url, fwr.write_config(tmp_path))
    finally:
        for k, v in old.items():
            os.environ.pop(k) if v is None else os.environ.__setitem__(k, v)
    messages: list[str] = []

    def receive_until(word: str) -> None:
        deadline = time.monotonic() + fwr.WAIT_S
        while time.monotonic() < deadline and not any(word in m for m in messages):
            try:
                messages.append(sock.recv(4096).decode())
            except TimeoutError:
                pass
        assert any(word in m for m in messages), f"no {word} from allegro-fw; got {messages}"

    try:
        receive_until("READY=1")
        receive_until("WATCHDOG=1")
    finally:
        code = fw.stop()
        print("allegro-fw log:\n" + "".join(fw.log))
        hand.close()
    receive_until("STOPPING=1")
    sock.close()
    assert code == 0
