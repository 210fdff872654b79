"""allegro-ctl against an in-process fake firmware on memq:// (the real firmware is exercised in
tests/firmware, in the rig)."""

from __future__ import annotations

import io
import json

import lcm
import pytest

from allegro_lcm import lcmt_allegro_control, lcmt_allegro_status
from allegro_tools import ctl


class FakeFirmware:
    """Publishes a status on every handle() round and answers control commands like allegro-fw's
    state machine (arm only from idle, clear-fault only from fault)."""

    def __init__(self, lc: lcm.LCM, state: int = 1, fault_flags: int = 0):
        self.lc = lc
        self.state = state
        self.fault_flags = fault_flags
        self.commands: list[int] = []
        lc.subscribe(ctl.CONTROL_CHANNEL, self._on_control)

    def _on_control(self, _channel: str, data: bytes) -> None:
        msg = lcmt_allegro_control.decode(data)
        self.commands.append(msg.command)
        if msg.command == 1 and self.state == 1:
            self.state = 2
        elif msg.command == 3 and self.state in (2, 3, 4):
            self.state = 1
        elif msg.command == 4 and self.state == 5:
            self.state, self.fault_flags = 1, 0
        self.publish()

    def publish(self) -> None:
        m = lcmt_allegro_status()
        m.state = self.state
        m.fault_flags = self.fault_flags
        m.fault_reason = "encoder_timeout: position frames missing" if self.fault_flags else ""
        m.cycles = 1234
        m.setpoints_rejected = 2
        m.state_publishes_skipped = 7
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


def run(argv, state=1, fault_flags=0, firmware=True):
    lc = lcm.LCM("memq://")
    fw = FakeFirmware(lc, state, fault_flags) if firmware else None
    args = ctl.build_parser().parse_args(["--timeout", "0.2", *argv])
    out, err = io.StringIO(), io.StringIO()
    code = ctl.run(args, PumpingLink(lc, fw), out, err)
    return code, out.getvalue(), err.getvalue(), fw


def test_status_text_and_json():
    code, out, _, _ = run(["status"])
    assert code == 0
    assert "state      idle" in out and "rejected 2 (last: firmware not armed)" in out
    assert "state of 7 not published" in out
    code, out, _, _ = run(["--json", "status"], state=5, fault_flags=1)
    d = json.loads(out)
    assert code == 0
    assert d["state"] == "fault" and d["faults"] == ["encoder_timeout"]
    assert d["timing_us"]["compute_p99"] == 3.5 and d["state_publishes_skipped"] == 7


def test_arm_reaches_armed():
    code, out, _, fw = run(["arm"])
    assert code == 0 and "armed" in out
    assert fw.commands == [1]


def test_refused_command_exits_1_and_says_why():
    code, _, err, fw = run(["arm"], state=5, fault_flags=1)
    assert code == ctl.EXIT_REFUSED
    assert "fault" in err and "encoder_timeout" in err
    assert fw.commands == [1]


def test_clear_fault_then_json():
    code, out, _, _ = run(["--json", "clear-fault"], state=5, fault_flags=1)
    d = json.loads(out)
    assert code == 0 and d["ok"] and d["status"]["state"] == "idle"


def test_no_firmware_is_a_clear_error():
    code, _, err, _ = run(["disarm"], firmware=False)
    assert code == ctl.EXIT_NO_FIRMWARE
    assert "is allegro-fw running" in err


def test_usage_errors_exit_2():
    assert ctl.main(["frobnicate"]) == 2
    with pytest.raises(SystemExit):
        ctl.build_parser().parse_args([])


def _recorder_status(state=1, dropped=0, lost=0, error=""):
    from allegro_lcm import lcmt_recorder_status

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
    lc.publish(ctl.RECORDER_STATUS_CHANNEL, _recorder_status(state=3, error="disk full").encode())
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
    import os

    from allegro_lcm import lcmt_signed_setpoint
    from allegro_tools.deploy import auth

    secret = bytes(range(32))
    key_file = tmp_path / "keys"
    key_file.write_text(auth.format_key_line(2, secret) + "\n")
    os.chmod(key_file, 0o600)
    lc = lcm.LCM("memq://")
    fw = FakeFirmware(lc)
    signed = []
    lc.subscribe("ALLEGRO_CONTROL_SIGNED", lambda _c, d: signed.append(lcmt_signed_setpoint.decode(d)))
    args = ctl.build_parser().parse_args(["--timeout", "0.2", "--key-file", str(key_file), "arm"])
    from allegro_tools.deploy.signed_publish import signer_from_key_file
    link = PumpingLink(lc, fw, signer_from_key_file(args.key_file))
    ctl.run(args, link, io.StringIO(), io.StringIO())
    assert fw.commands == []                     # nothing on the plain channel
    assert len(signed) == 1
    msg = auth.SignedMessage.from_lcm(signed[0])
    assert auth.Verifier({2: secret}).verify(msg, msg.utime_us) is auth.Verdict.ACCEPTED
    assert lcmt_allegro_control.decode(msg.payload).command == 1


def test_unsafe_key_file_is_a_usage_error(tmp_path, capsys):
    key_file = tmp_path / "keys"
    key_file.write_text("1 " + "ab" * 32 + "\n")
    key_file.chmod(0o644)
    assert ctl.main(["--lcm-url", "memq://", "--key-file", str(key_file), "status"]) == ctl.EXIT_USAGE
    assert "readable or writable by others" in capsys.readouterr().err


def test_hostile_packets_on_the_status_channels_are_counted(lcm_packets, publish_hostile):
    """Anyone on the network can publish on ALLEGRO_STATUS: allegro-ctl counts what is not a whole
    status and still reads the firmware's next one."""
    from allegro_lcm import lcmt_recorder_status

    lc = lcm.LCM("memq://")
    fw = FakeFirmware(lc)
    link = ctl.Link(lc, "test")
    sent = publish_hostile(lc, {ctl.STATUS_CHANNEL: lcm_packets(lcmt_allegro_status),
                                ctl.RECORDER_STATUS_CHANNEL: lcm_packets(lcmt_recorder_status)})
    assert link.decode_errors > sent // 4
    fw.publish()
    assert link.next_status(1.0).cycles == 1234
