"""allegro-rig's command line: parsing, mode choice, exit statuses (native paths run for real)."""

from __future__ import annotations

import os
import sys
import subprocess

import pytest

from allegro_tools.rig import cli

from .test_native import _unshare_works


def test_command_after_double_dash():
    args = cli.parse_args(["--memory", "2G", "--env", "A=1", "--", "pytest", "-m", "rig"])
    assert args.command == ["pytest", "-m", "rig"]
    assert args.memory_mib == 2048 and args.extra_env == {"A": "1"}
    assert cli.parse_args(["--", "--weird-cmd"]).command == ["--weird-cmd"]


@pytest.mark.parametrize("argv,message", [
    ([], "no command given"), (["--prepare", "--", "x"], "takes no command"),
    (["--memory", "1T", "--", "x"], "look like"), (["--cpus", "0", "--", "x"], "at least 1"),
    (["--netns", "--mode", "qemu", "--", "x"], "runs natively"),
    (["--kernel-package", "p", "--", "x"], "goes with --prepare"),
    (["--env", "oops", "--", "x"], "NAME=VALUE"), (["--peer-line", "--", "x"], "give --split too")])
def test_usage_errors_exit_2_and_say_why(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.parse_args(argv)
    assert exc.value.code == 2 and message in capsys.readouterr().err


@pytest.mark.parametrize("requested,netns,has_can,mode", [
    ("auto", False, True, "native"), ("auto", False, False, "qemu"), ("qemu", False, True, "qemu"),
    ("native", False, True, "native"), ("auto", True, False, "netns"), ("auto", True, True, "netns")])
def test_choose_mode(requested, netns, has_can, mode):
    assert cli.choose_mode(requested, netns, has_can) == mode


def test_native_without_can_is_refused():
    with pytest.raises(ValueError, match="no CAN"):
        cli.choose_mode("native", False, has_can=False)


def test_help_explains_the_exit_statuses():
    text = cli.build_parser().format_help()
    assert "125" in text and "--netns" in text and "--prepare" in text


needs_netns = pytest.mark.skipif(not _unshare_works(), reason="network namespaces not permitted")


@needs_netns
def test_netns_mode_returns_the_command_status_and_sets_the_environment(capfd):
    rc = cli.main(["--netns", "--env", "X=1", "--", "/bin/sh", "-c",
                   'echo "$ALLEGRO_RIG ${ALLEGRO_RIG_CAN-none} $X"; ip route; exit 5'])
    out = capfd.readouterr().out
    assert rc == 5
    assert "netns none 1" in out and "224.0.0.0/4 dev lo" in out


@needs_netns
def test_entry_point_streams_and_reports_signals():
    exe = os.path.join(os.path.dirname(sys.executable), "allegro-rig")
    proc = subprocess.run([exe, "--netns", "--", "/bin/sh", "-c", "echo out; echo err >&2; kill -TERM $$"],
                          capture_output=True, text=True)
    assert (proc.returncode, proc.stdout, proc.stderr) == (128 + 15, "out\n", "err\n")


def test_the_guest_never_gets_the_whole_host_read_write(monkeypatch, capsys):
    monkeypatch.setattr(cli.native, "kernel_has_can", lambda: False)
    monkeypatch.setattr(cli.image, "image_for_run", lambda root, log: None)
    monkeypatch.chdir("/")
    assert cli.main(["--workdir", "/", "--", "true"]) == cli.EXIT_RIG_FAILED
    assert "refusing to export / read-write" in capsys.readouterr().err
