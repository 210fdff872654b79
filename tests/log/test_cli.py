"""allegro-log's command line: output streams and exit codes."""
from __future__ import annotations

import json

import pytest

from allegro_tools.log.cli import main
from allegro_tools.log.sample_messages import make_state
from allegro_protocol import channels


@pytest.fixture
def recording(recorder_factory):
    r = recorder_factory(experiment="cli")
    for i in range(20):
        r.lc.publish(channels.STATE, make_state(i).encode())
    r.wait_written(20)
    r.stop()
    return r.rec.path


def test_help_explains_every_command(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    for cmd in ("record", "info", "cat", "recover", "replay", "report"):
        assert cmd in out
    with pytest.raises(SystemExit):
        main(["record", "--help"])
    assert "--flush-interval" in capsys.readouterr().out


def test_info_json_and_exit_codes(recording, capsys, tmp_path):
    assert main(["info", str(recording), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["complete"] and any(c["topic"] == channels.STATE for c in d["channels"])
    t = tmp_path / "t.mcap"
    t.write_bytes(recording.read_bytes()[:-100])
    assert main(["info", str(t)]) == 1                      # damaged: says so, still prints
    assert "NOT FINISHED" in capsys.readouterr().out
    assert main(["info", str(tmp_path / "missing.mcap")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_cat_json_lines(recording, capsys):
    assert main(["cat", str(recording), "--channel", channels.STATE, "--json", "--limit", "5"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 5
    assert [json.loads(x)["data"]["sequence"] for x in lines] == [0, 1, 2, 3, 4]
    assert main(["cat", str(recording), "--channel", "ALLEGRO_*", "--start", "0", "--end", "1e6"]) == 0
    assert "ALLEGRO_STATE [allegro_lcm.lcmt_allegro_state]" in capsys.readouterr().out


def test_recover_cli(recording, capsys, tmp_path):
    t = tmp_path / "t.mcap"
    t.write_bytes(recording.read_bytes()[: recording.stat().st_size // 2])
    assert main(["recover", str(t), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["output"].endswith("t.recovered.mcap")
    assert main(["recover", str(t)]) == 2                   # output exists: refuses
    assert "exists" in capsys.readouterr().err


def test_record_setup_errors_exit_2(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["record", "-q", "--lcm-url", "memq://", "--out-dir", str(f / "sub")]) == 2
    assert "cannot create log directory" in capsys.readouterr().err
    assert main(["record", "-q", "--lcm-url", "bogus://", "--out-dir", str(tmp_path)]) == 2
    assert "cannot open LCM" in capsys.readouterr().err
    assert list(tmp_path.glob("*.mcap")) == []              # nothing left behind


def test_report_cli(recording, capsys, tmp_path):
    assert main(["report", str(recording), "-o", str(tmp_path / "r"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["experiment"] == "cli"
