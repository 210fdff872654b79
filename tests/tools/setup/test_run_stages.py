"""tools/setup/run-stages.sh: stages in order, stop at the first failure, a time line per stage."""
import re
import subprocess
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[3] / "tools" / "setup" / "run-stages.sh"


def _run(*args):
    return subprocess.run([str(SCRIPT), *args], capture_output=True, text=True)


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
