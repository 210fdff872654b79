"""allegro-can on every vector, every invalid frame and a candump -L log."""

from __future__ import annotations

import io
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from allegro_protocol import cli

from .vectors import HELPERS, INVALID, MESSAGES, ids

H2D = {"servo_on", "servo_off", "torque", "set_period", "config", "request"}


def run(*argv: str, stdin: str = "") -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    try:
        rc = cli.main(list(argv), out=out, err=err, stdin=io.StringIO(stdin))
    except SystemExit as exc:  # argparse usage errors
        rc = int(exc.code or 0)
    return rc, out.getvalue(), err.getvalue()


def _check_fields(obj: dict, v: dict) -> None:
    assert obj["id"] == v["frame"]["id"]
    assert obj["device_id"] == v["device_id"]
    assert int(obj["msg"], 16) == int(v["frame"]["id"], 16) >> 2
    assert obj["name"] == v["message"]
    assert obj["rtr"] == v["frame"]["rtr"]
    assert obj["frame"] == v["frame"]["cansend"]
    for key, want in v["fields"].items():
        assert obj[key] == want, key
    derived = v.get("derived", {})
    if "q_rad" in derived:
        assert obj["q_rad"] == derived["q_rad"]
    if "tau_nm" in derived:
        assert obj["tau"] == derived["tau_nm"]
        assert obj["within_limits"] == derived["within_limits"]


@pytest.mark.parametrize("v", MESSAGES, ids=ids(MESSAGES))
def test_decode_every_vector(v):
    rc, out, err = run("decode", v["frame"]["cansend"])
    assert rc == 0, err
    assert err == ""
    lines = out.splitlines()
    assert len(lines) == 1
    _check_fields(json.loads(lines[0]), v)


def _encode_args(v: dict) -> list[str] | None:
    f, dev = v["fields"], ["--device", str(v["device_id"])]
    name = v["message"]
    if name in ("servo_on", "servo_off"):
        return ["encode", name.replace("_", "-"), *dev]
    if name == "torque":
        if not v["derived"]["within_limits"]:
            return None  # the CLI always clamps; covered by test_encode_torque_pwm_clamps
        return ["encode", "torque", "--finger", str(f["finger"]), "--pwm", *map(str, f["pwm"]), *dev]
    if name == "set_period":
        args = ["encode", "period", "--position-ms", str(f["position_ms"]), "--imu-ms", str(f["imu_ms"]),
                "--temperature-ms", str(f["temperature_ms"]), *dev]
        return args + (["--status-ms", str(f["status_ms"])] if f["status_ms"] is not None else [])
    if name == "request":
        return ["encode", "request", f["target"], *dev] + (["--finger", str(f["finger"])] if f["finger"] is not None else [])
    if name == "config":
        args = ["encode", "config", "--i-know-this-writes-nvm", *dev]
        if f["store_device_id"]:
            args += ["--new-device-id", str(f["new_device_id"])]
        if f["store_baud"]:
            args += ["--rs485-baud", str(f["rs485_baud"])]
        if not (f["store_device_id"] or f["store_baud"]) or (not f["store_device_id"] and f["new_device_id"]):
            return None  # not expressible: nothing stored / a device ID byte without its store flag
        return args
    return None


ENCODABLE = [v for v in MESSAGES if v["message"] in H2D and _encode_args(v) is not None]


@pytest.mark.parametrize("v", ENCODABLE, ids=ids(ENCODABLE))
def test_encode_every_host_to_hand_vector(v):
    rc, out, err = run(*_encode_args(v))
    assert rc == 0, err
    assert out == v["frame"]["cansend"] + "\n"


def test_every_host_to_hand_message_is_encodable():
    assert {v["message"] for v in ENCODABLE} == H2D


@pytest.mark.parametrize("v", HELPERS["torque_pwm"], ids=ids(HELPERS["torque_pwm"]))
def test_encode_torque_pwm_clamps(v):
    rc, out, err = run("encode", "torque", "--finger", str(v["finger"]), "--pwm", *map(str, v["pwm_request"]),
                       "--device", str(v["device_id"]))
    assert rc == 0
    assert out == v["frame"]["cansend"] + "\n"
    clamped = [j for j, (a, b) in enumerate(zip(v["pwm_request"], v["pwm"])) if a != b]
    assert err.count("clamped") == len(clamped)


@pytest.mark.parametrize("v", HELPERS["torque_nm"], ids=ids(HELPERS["torque_nm"]))
def test_encode_torque_tau(v):
    # argparse takes "-1e+300" for an option, so write the numbers without an exponent
    taus = [repr(t) if "e" not in repr(t) else format(t, "f") for t in v["tau_nm"]]
    rc, out, err = run("encode", "torque", "--finger", str(v["finger"]), "--tau", *taus,
                       "--pwm-per-nm", repr(v["pwm_per_nm"]))
    assert rc == 0, err
    assert out == v["frame"]["cansend"] + "\n"


@pytest.mark.parametrize("v", INVALID["frames"], ids=ids(INVALID["frames"]))
def test_decode_every_invalid_frame(v):
    text = v["frame"]["cansend"]
    rc, out, err = run("decode", text)
    assert rc == 1
    assert out == ""
    assert f"frame {text}: {v['error']}: " in err


@pytest.mark.parametrize("v", INVALID["text"], ids=[repr(v["text"]) for v in INVALID["text"]])
def test_decode_invalid_text(v):
    rc, out, err = run("decode", v["text"], "--json-errors")
    assert rc == 1
    assert f": {v['error']}: " in err
    assert json.loads(out)["error"] == v["error"]


def _log(vectors: list[dict], t0: float = 1700000000.0) -> str:
    return "".join(f"({t0 + 0.003 * k:.6f}) can0 {v['frame']['cansend']}\n" for k, v in enumerate(vectors))


def test_decode_candump_log(tmp_path: Path):
    log = tmp_path / "candump.log"
    log.write_text("# comment\n\n" + _log(MESSAGES))
    rc, out, err = run("decode", "-f", str(log))
    assert rc == 0, err
    objs = [json.loads(line) for line in out.splitlines()]
    assert len(objs) == len(MESSAGES)
    for k, (obj, v) in enumerate(zip(objs, MESSAGES)):
        assert obj["interface"] == "can0"
        assert obj["timestamp"] == pytest.approx(1700000000.0 + 0.003 * k)
        _check_fields(obj, v)


def test_decode_candump_log_with_bad_frames_goes_on(tmp_path: Path):
    lines = _log(MESSAGES[:3]) + _log(INVALID["frames"][:2]) + "garbage line\n" + _log(MESSAGES[3:5])
    rc, out, err = run("decode", "-f", "-", "--json-errors", stdin=lines)
    assert rc == 1
    objs = [json.loads(line) for line in out.splitlines()]
    assert len(objs) == 8
    assert [o.get("error") for o in objs[3:6]] == [INVALID["frames"][0]["error"], INVALID["frames"][1]["error"], "syntax"]
    assert "<stdin>:4: frame " in err and "<stdin>:6: frame " in err
    assert "3 frame(s) rejected" in err


def test_decode_missing_file():
    rc, out, err = run("decode", "-f", "/nonexistent/candump.log")
    assert rc == 1 and "cannot read" in err


def test_usage_errors():
    assert run("decode")[0] == 2
    assert run("decode", "-f", "x.log", "084#00")[0] == 2
    assert run("encode", "torque", "--finger", "0")[0] == 2  # needs --pwm or --tau
    assert run("encode", "torque", "--finger", "0", "--pwm", "1", "2", "3", "4", "--tau", "0", "0", "0", "0")[0] == 2


def test_encode_rejects_bad_arguments():
    rc, _, err = run("encode", "torque", "--finger", "4", "--pwm", "0", "0", "0", "0")
    assert rc == 1 and "finger" in err
    rc, _, err = run("encode", "torque", "--finger", "0", "--tau", "nan", "0", "0", "0")
    assert rc == 1 and "finite" in err
    rc, _, err = run("encode", "torque", "--finger", "0", "--tau", "0.1", "0", "0", "0", "--pwm-per-nm", "0")
    assert rc == 1 and "pwm_per_nm" in err
    rc, _, err = run("encode", "period", "--position-ms", "70000")
    assert rc == 1 and "position_ms" in err
    rc, _, err = run("encode", "request", "imu", "--finger", "1")
    assert rc == 1
    rc, _, err = run("encode", "request", "position")
    assert rc == 1 and "finger" in err
    rc, out, err = run("encode", "servo-on", "--device", "4")
    assert rc == 1 and out == "" and "device_id" in err


def test_config_needs_confirmation():
    rc, out, err = run("encode", "config", "--new-device-id", "1")
    assert rc == 1 and out == "" and "non-volatile" in err


def test_table_lists_every_message():
    rc, out, _ = run("table")
    assert rc == 0
    for name in ("servo_on", "servo_off", "torque", "config", "set_period", "set_position", "status", "position",
                 "imu", "temperature", "information", "serial"):
        assert name in out


def test_help_explains(capsys):
    def help_text(*argv: str) -> str:
        with pytest.raises(SystemExit) as info:
            cli.main([*argv, "--help"])
        assert info.value.code == 0
        return capsys.readouterr().out

    assert "decode" in help_text() and "encode" in help_text()
    assert "candump -L" in help_text("decode") and "wrong_dlc" in help_text("decode")
    assert "tau_cov_const" in help_text("encode", "torque")
    assert "non-volatile" in help_text("encode", "config")
    for message in ("servo-on", "servo-off", "period", "request"):
        assert "--device" in help_text("encode", message)


def test_installed_entry_point():
    exe = shutil.which("allegro-can", path=str(Path(sys.executable).parent))
    assert exe, "allegro-can entry point not installed (make setup)"
    ok = subprocess.run([exe, "decode", "084#0010FF7F00800000"], capture_output=True, text=True)
    assert ok.returncode == 0 and json.loads(ok.stdout)["q_rad"][2] < 0
    bad = subprocess.run([exe, "decode", "084#00"], capture_output=True, text=True)
    assert bad.returncode == 1 and "wrong_dlc" in bad.stderr
    enc = subprocess.run([exe, "encode", "torque", "--finger", "3", "--tau", "0.2", "0", "0", "0"], capture_output=True, text=True)
    assert enc.stdout == "18C#F000000000000000\n"


def test_config_supplies_device_and_pwm_per_nm(tmp_path: Path):
    cfg = tmp_path / "fw.toml"
    cfg.write_text('format = "allegro-fw-config/1"\n[hand]\ndevice_id = 2\n[torque]\npwm_per_nm = 800\n')
    rc, out, _ = run("encode", "torque", "--finger", "0", "--tau", "0.1", "0", "0", "0", "--config", str(cfg))
    assert (rc, out) == (0, "182#5000000000000000\n")  # 0.1 * 800 = 80 = 0x50, CAN ID 0x180 | 2
    rc, out, _ = run("encode", "torque", "--finger", "0", "--tau", "0.1", "0", "0", "0", "--config", str(cfg),
                     "--pwm-per-nm", "1200", "--device", "0")
    assert (rc, out) == (0, "180#7800000000000000\n")  # explicit flags win
    rc, out, _ = run("decode", "182#5000000000000000", "--config", str(cfg))
    assert json.loads(out)["tau"][0] == 0.1
    rc, _, err = run("encode", "servo-on", "--config", str(tmp_path / "missing.toml"))
    assert rc == 2 and "missing.toml" in err
    bad = tmp_path / "bad.toml"
    bad.write_text("[hand\n")
    assert run("encode", "servo-on", "--config", str(bad))[0] == 2


def test_repo_firmware_config_matches_defaults():
    cfg = Path(__file__).resolve().parents[2] / "firmware" / "config" / "allegro_v4_right.toml"
    if not cfg.exists():
        pytest.skip("no firmware config in this checkout")
    rc, out, _ = run("encode", "torque", "--finger", "3", "--tau", "0.2", "0", "0", "0", "--config", str(cfg))
    assert (rc, out) == (0, "18C#F000000000000000\n")


def _screen(v: dict, ts: float | None) -> str:
    f = v["frame"]
    ident = f["cansend"].split("#")[0]
    body = "remote request" if f["rtr"] else " ".join(f["data"][i:i + 2] for i in range(0, len(f["data"]), 2))
    prefix = f"({ts:.6f})  " if ts is not None else "  "
    return f"{prefix}can1  {ident}   [{f['dlc']}]  {body}\n"


def test_decode_candump_screen_format():
    text = "".join(_screen(v, 1700000000.0 + k if k % 2 else None) for k, v in enumerate(MESSAGES))
    rc, out, err = run("decode", "-f", "-", stdin=text)
    assert rc == 0, err
    objs = [json.loads(line) for line in out.splitlines()]
    assert len(objs) == len(MESSAGES)
    for k, (obj, v) in enumerate(zip(objs, MESSAGES)):
        assert obj["interface"] == "can1"
        assert ("timestamp" in obj) == bool(k % 2)
        _check_fields(obj, v)


def test_decode_candump_screen_format_bad_length():
    rc, _, err = run("decode", "-f", "-", stdin="  can0  084   [8]  00 10\n")
    assert rc == 1 and "malformed_frame" in err
