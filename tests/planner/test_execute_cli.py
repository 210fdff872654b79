"""`cdscms execute` command line: bad experiments and a missing firmware give clear errors and
exit codes (in-process LCM, memq://; the closed loop itself is tests/integration/)."""
import pytest
from cdscms.cli import main
from cdscms.execute_cli import _load_source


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


@pytest.mark.parametrize("method, stab, pcr, ref", [
    ("full", True, True, "optimised"), ("ablation", False, False, "optimised"),
    ("ablation-offset", False, False, "initial-offset")])
def test_method_sets_the_optimiser(method, stab, pcr, ref):
    name, source = _load_source("apple1", method)
    cfg = source.opt.cfg
    assert name == "apple1"
    assert (cfg.stabilise_each_step, cfg.pcr_term) == (stab, pcr)
    assert not stab or cfg.iterations == 25
    assert stab or cfg.ablation_reference == ref


def test_bad_method_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as e:
        main(["execute", "apple1", "--method", "none"])
    assert e.value.code == 2
