"""tools/setup/run-stages.sh: stages in order, stop at the first failure, a time line per stage."""
import re
import subprocess
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[3] / "tools" / "setup" / "run-stages.sh"


def _run(*args):
    return subprocess.run([str(SCRIPT), *args], capture_output=True, text=True)


def _await(path) -> str:
    """sh that waits for `path` to exist (a handshake between stages; gives up after a minute)."""
    return f"for i in $(seq 6000); do [ -e {path} ] && break; sleep 0.01; done; [ -e {path} ]"


def test_every_stage_gets_a_time_line_and_the_total():
    r = _run("one", "echo first", "two", "echo second")
    assert r.returncode == 0
    assert r.stdout.index("first") < r.stdout.index("second")
    for name in ("one", "two", "total"):
        assert re.search(rf"^  {name} +\d+\.\d s$", r.stdout, re.M), r.stdout


def test_a_failing_stage_stops_the_run_with_its_exit_code_and_still_reports():
    r = _run("ok", "true", "bad", "exit 7", "never", "echo never-ran")
    assert r.returncode == 7
    assert "never-ran" not in r.stdout
    assert re.search(r"^  bad +\d+\.\d s$", r.stdout, re.M)
    assert "stage 'bad' failed with exit code 7" in r.stdout


def test_a_stage_named_with_ampersand_runs_beside_the_next_and_its_output_is_shown_whole(tmp_path):
    # proof of overlap by a handshake, not by timing: the beside stage waits for a file that only
    # the next stage writes, and the next stage waits for the beside stage's file
    a, b = tmp_path / "a", tmp_path / "b"
    r = _run("guest&", f"echo guest-line-1; touch {a}; {_await(b)}; echo guest-line-2",
             "unit", f"{_await(a)}; touch {b}; echo unit-line",
             "after", "echo after-line")
    assert r.returncode == 0, r.stdout + r.stderr
    out = r.stdout
    # the beside stage's lines together, after the stage it ran beside, before the next one
    assert out.index("unit-line") < out.index("guest-line-1") < out.index("guest-line-2") < out.index("after-line")
    for name in ("guest", "unit", "after", "total"):
        assert re.search(rf"^  {name} +\d+\.\d s$", out, re.M), out


def test_a_failing_beside_stage_fails_the_run_before_the_next_stages():
    r = _run("guest&", "echo guest-said; exit 5", "unit", "true", "never", "echo never-ran")
    assert r.returncode == 5
    assert "never-ran" not in r.stdout
    assert "guest-said" in r.stdout
    assert "stage 'guest' failed with exit code 5" in r.stdout


def test_a_failing_stage_beside_which_another_ran_reports_its_own_code():
    r = _run("guest&", "true", "unit", "exit 3", "never", "echo never-ran")
    assert r.returncode == 3
    assert "never-ran" not in r.stdout
    assert "stage 'unit' failed with exit code 3" in r.stdout


def test_several_stages_run_beside_the_next_and_are_shown_in_their_order(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    # each beside stage waits for the other's file: they can only end if both run at once
    r = _run("one&", f"touch {a}; {_await(b)}; echo one-line",
             "two&", f"touch {b}; {_await(a)}; echo two-line",
             "unit", "echo unit-line", "after", "echo after-line")
    assert r.returncode == 0, r.stdout + r.stderr
    out = r.stdout
    assert out.index("unit-line") < out.index("one-line") < out.index("two-line") < out.index("after-line")
    for name in ("one", "two", "unit", "after", "total"):
        assert re.search(rf"^  {name} +\d+\.\d s$", out, re.M), out


def _seconds(out: str, name: str) -> float:
    return float(re.search(rf"^  {name} +(\d+\.\d) s$", out, re.M).group(1))


def test_a_beside_stage_is_timed_to_its_own_end_not_to_the_end_of_the_stage_beside(tmp_path):
    # the next stage only starts its long part once the beside stage has ended (its file)
    done = tmp_path / "done"
    r = _run("short&", f"touch {done}",
             "long", f"{_await(done)}; sleep 1.5")
    assert r.returncode == 0, r.stdout + r.stderr
    assert _seconds(r.stdout, "short") < _seconds(r.stdout, "long")
