"""`cdscms execute` command line: bad experiments and a missing firmware give clear errors and
exit codes (in-process LCM, memq://; the closed loop itself is tests/integration/)."""
import pytest

from cdscms.cli import main


def test_unknown_experiment_is_a_usage_error(capsys):
    assert main(["execute", "no_such_case", "--lcm-url", "memq://"]) == 2
    err = capsys.readouterr().err
    assert "no_such_case" in err and "apple1" in err      # lists the built-in ones


def test_no_firmware_fails_with_a_hint(capsys):
    rc = main(["execute", "apple1", "--lcm-url", "memq://", "--connect-timeout-s", "0.3", "--json"])
    out, err = capsys.readouterr()
    assert rc == 1
    assert "no hand state from allegro-fw within 0.3 s" in err and "is allegro-fw running" in err
    assert '"exit": 1' in out


def test_help_explains_the_loop(capsys):
    with pytest.raises(SystemExit) as e:
        main(["execute", "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert "HOLD" in out and "5-waypoint" in out and "--release-object" in out
