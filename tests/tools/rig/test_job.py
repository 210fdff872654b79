"""The job script and the guest environment: what the command sees in the guest."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from allegro_tools.rig import job


def _run_job(text: str, tmp_path: Path) -> subprocess.CompletedProcess:
    script = tmp_path / "run.sh"
    script.write_text(text)
    return subprocess.run(["/usr/bin/env", "-i", "/bin/sh", str(script)], capture_output=True, text=True)


def test_job_reproduces_argv_env_and_cwd_exactly(tmp_path):
    argv = ["/bin/sh", "-c", 'printf "%s|" "$@"; printf "%s|%s|" "$A" "$PWD"', "x",
            "two words", "it's", "$HOME", "*", ""]
    env = {"A": "va'l\"ue\n2", "PATH": "/usr/bin:/bin"}
    proc = _run_job(job.job_script(argv, str(tmp_path), env), tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == "two words|it's|$HOME|*||va'l\"ue\n2|" + str(tmp_path) + "|"


def test_job_passes_the_exit_status(tmp_path):
    assert _run_job(job.job_script(["/bin/sh", "-c", "exit 42"], "/", {}), tmp_path).returncode == 42


def test_missing_cwd_is_the_rigs_failure_code(tmp_path):
    proc = _run_job(job.job_script(["true"], str(tmp_path / "nope"), {}), tmp_path)
    assert proc.returncode == job.EXIT_NO_CWD
    assert "working directory not available" in proc.stderr


def test_missing_command_is_127(tmp_path):
    assert _run_job(job.job_script(["/nonexistent/cmd"], "/", {}), tmp_path).returncode == 127


@pytest.mark.parametrize("argv,cwd,env,match", [
    ([], "/", {}, "no command"), (["x"], "rel", {}, "absolute"), (["x"], "/", {"A-B": "1"}, "A-B")])
def test_job_script_rejects_bad_input(argv, cwd, env, match):
    with pytest.raises(ValueError, match=match):
        job.job_script(argv, cwd, env)


def test_guest_environment_drops_host_session_and_sets_rig_vars():
    host = {"PATH": "/bin", "SSH_AUTH_SOCK": "/x", "MAKEFLAGS": "-j2 --jobserver-auth=3,4",
            "BASH_FUNC_f%%": "() { :; }", "ALLEGRO_RIG_CAN": "stale", "TERM": "xterm"}
    env = job.guest_environment(host, "qemu", "vcan0", stdout_is_tty=False)
    assert env == {"PATH": "/bin", "ALLEGRO_RIG": "qemu", "ALLEGRO_RIG_CAN": "vcan0", "TERM": "dumb"}
    assert job.guest_environment(host, "qemu", "vcan0", stdout_is_tty=True)["TERM"] == "xterm"
    assert "ALLEGRO_RIG_CAN" not in job.guest_environment(host, "netns", None, False)


def test_extra_env_wins_and_is_validated():
    env = job.guest_environment({"A": "1"}, "qemu", "vcan0", True, {"A": "2", "B": ""})
    assert env["A"] == "2" and env["B"] == ""
    with pytest.raises(ValueError, match="not a valid"):
        job.guest_environment({}, "qemu", "vcan0", True, {"1X": "y"})


def test_parse_env_assignments():
    assert job.parse_env_assignments(["A=1", "B=x=y", "C="]) == {"A": "1", "B": "x=y", "C": ""}
    for bad in ["A", "=1", "1A=2", "A B=1"]:
        with pytest.raises(ValueError, match="NAME=VALUE"):
            job.parse_env_assignments([bad])


def test_find_workdir_is_the_enclosing_checkout(tmp_path):
    (tmp_path / ".git").mkdir()
    deep = tmp_path / "a" / "b"
    deep.mkdir(parents=True)
    assert job.find_workdir(deep) == tmp_path
    (tmp_path / ".git").rmdir()
    assert job.find_workdir(deep) == deep  # no checkout above the pytest tmp folder
