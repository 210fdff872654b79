"""allegro-ctl against an in-process fake firmware on memq:// (the real firmware is exercised in
tests/firmware, in the rig)."""

from __future__ import annotations

import io
import json
import os

import lcm
import pytest
from allegro_lcm import lcmt_allegro_control, lcmt_allegro_status, lcmt_recorder_status, lcmt_signed_setpoint
from allegro_protocol import auth, channels
from allegro_protocol.signed_feedback import FeedbackVerifier
from allegro_protocol.signed_publish import signer_from_args
from allegro_tools.ops import ctl

S = lcmt_allegro_status
IDLE, ARMED, TRACKING, HOLD, FAULT = S.STATE_IDLE, S.STATE_ARMED, S.STATE_TRACKING, S.STATE_HOLD, S.STATE_FAULT
ACTIVE = (ARMED, TRACKING, HOLD)
ENCODER_TIMEOUT = S.FAULT_ENCODER_TIMEOUT


class FakeFirmware:
    """Publishes a status on every handle() round and answers control commands like allegro-fw's
    state machine (arm only from idle, clear-fault only from fault; arm and hold start a new
    session). `undo_hold`: a firmware whose hold a streaming planner undoes (tracking again at the
    next status, as before sessions existed); `relatch`: clear-fault's cause persists."""

    def __init__(self, lc: lcm.LCM, state: int = IDLE, fault_flags: int = 0, undo_hold: bool = False,
                 relatch: bool = False):
        self.lc = lc
        self.state = state
        self.fault_flags = fault_flags
        self.session = 0x500000001 if state in ACTIVE else lcmt_allegro_status.SESSION_NONE
        self.sequence = 0
        self.undo_hold = undo_hold
        self.relatch = relatch
        self._pending_undo = False
        self.commands: list[int] = []
        lc.subscribe(ctl.CONTROL_CHANNEL, self._on_control)

    def _on_control(self, _channel: str, data: bytes) -> None:
        msg = lcmt_allegro_control.decode(data)
        self.commands.append(msg.command)
        if msg.command == lcmt_allegro_control.COMMAND_ARM and self.state == IDLE:
            self.state, self.session = ARMED, self.session + 1 if self.session else 0x500000001
        elif msg.command == lcmt_allegro_control.COMMAND_HOLD and self.state in ACTIVE:
            self.state, self.session = ARMED, self.session + 1
            self._pending_undo = self.undo_hold
        elif msg.command == lcmt_allegro_control.COMMAND_DISARM and self.state in ACTIVE:
            self.state, self.session = IDLE, lcmt_allegro_status.SESSION_NONE
        elif msg.command == lcmt_allegro_control.COMMAND_CLEAR_FAULT and self.state == FAULT:
            self.state, self.fault_flags = IDLE, 0
            self._pending_relatch = self.relatch
        self.publish()

    def publish(self) -> None:
        if self._pending_undo and self.commands:
            self._pending_undo = False
            self._publish()
            self.state = TRACKING  # the planner's next setpoint
        if getattr(self, "_pending_relatch", False):
            self._pending_relatch = False
            self._publish()
            self.state, self.fault_flags = FAULT, ENCODER_TIMEOUT
        self._publish()

    def _publish(self) -> None:
        m = lcmt_allegro_status()
        self.sequence += 1
        m.sequence = self.sequence
        m.state = self.state
        m.session = self.session
        m.fault_flags = self.fault_flags
        m.fault_reason = "encoder_timeout: position frames missing" if self.fault_flags else ""
        m.cycles = 1234
        m.setpoints_rejected = 2
        m.state_publishes_skipped = 7
        m.error_frames, m.error_frames_bus_error, m.error_frames_lost_arbitration = 9, 5, 3
        m.last_reject_reason = "firmware not armed"
        m.cycle_compute_p99_us = 3.5
        self.lc.publish(ctl.STATUS_CHANNEL, m.encode())


class PumpingLink(ctl.Link):
    """memq delivers only what was published: the fake firmware publishes its 10 Hz status here."""

    def __init__(self, lc, fw, signer=None):
        super().__init__(lc, "test", signer)
        self.fw = fw

    def next_status(self, timeout_s, accept=lambda _m: True):
        if self.fw is not None:
            self.fw.publish()
        return super().next_status(timeout_s, accept)


def run(argv, state=IDLE, fault_flags=0, firmware=True, **fake):
    lc = lcm.LCM("memq://")
    fw = FakeFirmware(lc, state, fault_flags, **fake) if firmware else None
    args = ctl.build_parser().parse_args(["--timeout", "0.2", *argv])
    out, err = io.StringIO(), io.StringIO()
    code = ctl.run(args, PumpingLink(lc, fw), out, err)
    return code, out.getvalue(), err.getvalue(), fw


def test_status_text_and_json():
    code, out, _, _ = run(["status"])
    assert code == 0
    assert "state      idle" in out and "rejected 2 (last: firmware not armed)" in out
    assert "state of 7 not published" in out
    code, out, _, _ = run(["--json", "status"], state=FAULT, fault_flags=ENCODER_TIMEOUT)
    d = json.loads(out)
    assert code == 0
    assert d["state"] == "fault" and d["faults"] == ["encoder_timeout"]
    assert d["timing_us"]["compute_p99"] == 3.5 and d["state_publishes_skipped"] == 7
    assert d["error_frames_bus_error"] == 5 and d["error_frames_lost_arbitration"] == 3


def test_status_names_the_fault_once():
    code, out, _, _ = run(["status"], state=FAULT, fault_flags=ENCODER_TIMEOUT)
    assert code == 0
    line = out.splitlines()[0]
    assert line.count("encoder_timeout") == 1, line
    assert "FAULT encoder_timeout: position frames missing" in line
    assert "bus error 5, lost arbitration 3" in out


def test_arm_reaches_armed_in_a_new_session_and_is_verified():
    code, out, _, fw = run(["arm"])
    assert code == 0 and "armed" in out and "session 0x500000001" in out
    assert "verified over 3 status messages" in out
    assert fw.commands == [lcmt_allegro_control.COMMAND_ARM]


def test_hold_that_sticks_is_verified():
    code, out, err, fw = run(["--json", "hold"], state=TRACKING)
    d = json.loads(out)
    assert code == 0, err
    assert d["ok"] and d["status"]["state"] == "armed" and d["status"]["session"] == 0x500000002
    assert d["verified_statuses"] == 3


def test_hold_undone_by_a_streaming_planner_exits_1():
    # what allegro-ctl reported as success before: armed for one status, tracking at the next
    code, out, err, _ = run(["hold"], state=TRACKING, undo_hold=True)
    assert code == ctl.EXIT_REFUSED
    assert out == ""
    assert "did not stick" in err and "tracking" in err


def test_hold_without_a_new_session_is_not_effective():
    # an armed firmware that ignored the hold: same state, same session
    class Deaf(FakeFirmware):
        def _on_control(self, _channel, data):
            self.commands.append(lcmt_allegro_control.decode(data).command)

    lc = lcm.LCM("memq://")
    fw = Deaf(lc, state=ARMED)
    args = ctl.build_parser().parse_args(["--timeout", "0.2", "hold"])
    err = io.StringIO()
    assert ctl.run(args, PumpingLink(lc, fw), io.StringIO(), err) == ctl.EXIT_REFUSED
    assert "not effective" in err.getvalue()


def test_clear_fault_whose_cause_persists_exits_1():
    code, _, err, _ = run(["clear-fault"], state=FAULT, fault_flags=ENCODER_TIMEOUT, relatch=True)
    assert code == ctl.EXIT_REFUSED
    assert "did not stick" in err and "encoder_timeout" in err


def test_verify_must_be_positive():
    assert ctl.main(["--lcm-url", "memq://", "--verify", "0", "hold"]) == ctl.EXIT_USAGE


def test_refused_command_exits_1_and_says_why():
    code, _, err, fw = run(["arm"], state=FAULT, fault_flags=ENCODER_TIMEOUT)
    assert code == ctl.EXIT_REFUSED
    assert "fault" in err and "encoder_timeout" in err
    assert fw.commands == [lcmt_allegro_control.COMMAND_ARM]


def test_clear_fault_then_json():
    code, out, _, _ = run(["--json", "clear-fault"], state=FAULT, fault_flags=ENCODER_TIMEOUT)
    d = json.loads(out)
    assert code == 0 and d["ok"] and d["status"]["state"] == "idle"


def test_no_firmware_is_a_clear_error():
    code, _, err, _ = run(["disarm"], firmware=False)
    assert code == ctl.EXIT_NO_FIRMWARE
    assert "is allegro-fw running" in err


def test_lcm_url_is_the_flag_else_lcm_default_url(monkeypatch, capfd):
    """allegro-ctl opens $LCM_DEFAULT_URL (LCM's own variable) unless --lcm-url is given."""
    monkeypatch.setenv("LCM_DEFAULT_URL", "bogus://nowhere")
    assert ctl.main(["--timeout", "0.1", "status"]) == ctl.EXIT_NO_FIRMWARE
    assert "cannot open LCM at bogus://nowhere" in capfd.readouterr().err
    # the flag wins: memq opens (and, with no firmware on it, nothing answers)
    assert ctl.main(["--lcm-url", "memq://", "--timeout", "0.1", "status"]) == ctl.EXIT_NO_FIRMWARE
    err = capfd.readouterr().err
    assert "no status from allegro-fw" in err and "same LCM URL (memq://)" in err
    monkeypatch.setenv("LCM_DEFAULT_URL", "memq://")
    assert ctl.main(["--timeout", "0.1", "status"]) == ctl.EXIT_NO_FIRMWARE
    assert "same LCM URL (memq://)" in capfd.readouterr().err


def test_usage_errors_exit_2():
    assert ctl.main(["frobnicate"]) == 2
    with pytest.raises(SystemExit):
        ctl.build_parser().parse_args([])


def _recorder_status(state=lcmt_recorder_status.STATE_RECORDING, dropped=0, lost=0, error=""):
    m = lcmt_recorder_status()
    m.state, m.path, m.experiment, m.error = state, "logs/20261213T040000Z_apple1.mcap", "apple1", error
    m.lcm_messages, m.can_frames, m.bytes_written, m.disk_free_bytes = 1000, 8000, 2_500_000, 40_000_000_000
    m.dropped, m.sequence_lost, m.sequence_gaps = dropped, lost, 1 if lost else 0
    m.last_flush_utime = 1
    return m


def test_status_shows_the_recorder():
    lc = lcm.LCM("memq://")
    fw = FakeFirmware(lc)
    link = PumpingLink(lc, fw)       # memq delivers to the subscribers that exist at publish time
    lc.publish(ctl.RECORDER_STATUS_CHANNEL, _recorder_status(lost=3).encode())
    args = ctl.build_parser().parse_args(["--timeout", "0.2", "status"])
    out = io.StringIO()
    assert ctl.run(args, link, out, io.StringIO()) == 0
    link.close()
    text = out.getvalue()
    assert "recorder   recording  logs/20261213T040000Z_apple1.mcap  1000 msgs + 8000 CAN frames" in text
    assert "LOSS: dropped 0, 3 missing in 1 gaps" in text

    link = PumpingLink(lc, fw)
    lc.publish(ctl.RECORDER_STATUS_CHANNEL, _recorder_status(state=lcmt_recorder_status.STATE_FAILED, error="disk full").encode())
    args = ctl.build_parser().parse_args(["--timeout", "0.2", "--json", "status"])
    out = io.StringIO()
    assert ctl.run(args, link, out, io.StringIO()) == 0
    rec = json.loads(out.getvalue())["recorder"]
    assert rec["state"] == "failed" and rec["error"] == "disk full" and rec["experiment"] == "apple1"


def test_status_says_when_nothing_records(monkeypatch):
    monkeypatch.setattr(ctl, "RECORDER_WAIT_S", 0.05)
    code, out, _, _ = run(["status"])
    assert code == 0 and "this session is NOT being recorded" in out
    code, out, _, _ = run(["--json", "status"])
    assert json.loads(out)["recorder"] is None


def test_key_file_signs_the_command(tmp_path):
    secret = bytes(range(32))
    key_file = tmp_path / "keys"
    key_file.write_text(auth.format_key_line(2, secret) + "\n")
    os.chmod(key_file, 0o600)
    lc = lcm.LCM("memq://")
    fw = FakeFirmware(lc)
    signed = []
    lc.subscribe(channels.CONTROL_SIGNED, lambda _c, d: signed.append(lcmt_signed_setpoint.decode(d)))
    args = ctl.build_parser().parse_args(["--timeout", "0.2", "--key-file", str(key_file), "--hand-id", "right-0001",
                                          "arm"])
    link = PumpingLink(lc, fw, signer_from_args(args))
    ctl.run(args, link, io.StringIO(), io.StringIO())
    assert fw.commands == []                     # nothing on the plain channel
    assert len(signed) == 1
    msg = auth.SignedMessage.from_lcm(signed[0])
    # signed as a command for hand right-0001 on the signed control channel: only that verifies
    for hand, verdict in (("right-0001", auth.Verdict.ACCEPTED), ("left-0002", auth.Verdict.BAD_MAC)):
        binding = auth.Binding.of_type(auth.Purpose.COMMAND, channels.CONTROL_SIGNED, hand, lcmt_allegro_control)
        assert auth.Verifier({2: secret}, binding).verify(msg, msg.utime_us) is verdict
    assert lcmt_allegro_control.decode(msg.payload).command == lcmt_allegro_control.COMMAND_ARM


def test_unsafe_key_file_is_a_usage_error(tmp_path, capsys):
    key_file = tmp_path / "keys"
    key_file.write_text("1 " + "ab" * 32 + "\n")
    key_file.chmod(0o644)
    assert ctl.main(["--lcm-url", "memq://", "--key-file", str(key_file), "--hand-id", "h1", "status"]) == ctl.EXIT_USAGE
    assert "readable or writable by others" in capsys.readouterr().err
    key_file.chmod(0o600)
    assert ctl.main(["--lcm-url", "memq://", "--key-file", str(key_file), "status"]) == ctl.EXIT_USAGE
    assert "--hand-id" in capsys.readouterr().err


def test_hostile_packets_on_the_status_channels_are_counted(lcm_packets, publish_hostile):
    """Anyone on the network can publish on ALLEGRO_STATUS: allegro-ctl counts what is not a whole
    status and still reads the firmware's next one."""

    lc = lcm.LCM("memq://")
    fw = FakeFirmware(lc)
    link = ctl.Link(lc, "test")
    sent = publish_hostile(lc, {ctl.STATUS_CHANNEL: lcm_packets(lcmt_allegro_status),
                                ctl.RECORDER_STATUS_CHANNEL: lcm_packets(lcmt_recorder_status)})
    assert link.decode_errors > sent // 4
    fw.publish()
    assert link.next_status(1.0).cycles == 1234


def test_with_a_feedback_key_a_spoofed_status_is_not_taken(tmp_path):
    """allegro-ctl --feedback-key-file: only the firmware's signed status counts; a status anyone
    publishes on the plain channel is ignored."""
    key, hand = bytes(range(64, 96)), "right-0001"
    lc = lcm.LCM("memq://")
    fw = FakeFirmware(lc)   # publishes plain statuses only: a spoofer, as far as this link knows
    link = PumpingLink(lc, fw)
    link_fb = ctl.Link(lc, "test", feedback=FeedbackVerifier({3: key}, hand))
    assert link.next_status(0.2) is not None
    assert link_fb.next_status(0.2) is None and link_fb.decode_errors == 0
    status = lcmt_allegro_status()
    status.state, status.sequence = lcmt_allegro_status.STATE_IDLE, 42
    signed = auth.Signer(3, key, hand).sign(status.encode(), auth.Purpose.STATUS, channels.STATUS_SIGNED)
    lc.publish(channels.STATUS_SIGNED, signed.to_lcm().encode())
    assert link_fb.next_status(0.2).sequence == 42
    lc.publish(channels.STATUS_SIGNED, signed.to_lcm().encode())   # replayed
    assert link_fb.next_status(0.2) is None and link_fb.decode_errors == 1
