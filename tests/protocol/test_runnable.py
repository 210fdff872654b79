"""Printed commands run as printed: the bare name only where PATH finds this installation's program."""
import os
import sys
from pathlib import Path

from allegro_protocol import runnable


def _fake_install(tmp_path, monkeypatch):
    bin_dir = tmp_path / "venv" / "bin"
    bin_dir.mkdir(parents=True)
    prog = bin_dir / "allegro-log"
    prog.write_text("#!/bin/sh\n")
    prog.chmod(0o755)
    monkeypatch.setattr(sys, "executable", str(bin_dir / "python"))
    return bin_dir


def test_bare_name_when_path_finds_this_installation(tmp_path, monkeypatch):
    bin_dir = _fake_install(tmp_path, monkeypatch)
    monkeypatch.setenv("PATH", f"{bin_dir}{os.pathsep}/usr/bin")
    assert runnable.command("allegro-log", "info", "logs/a b.mcap") == "allegro-log info 'logs/a b.mcap'"


def test_path_relative_to_the_current_directory_when_not_on_path(tmp_path, monkeypatch):
    _fake_install(tmp_path, monkeypatch)
    monkeypatch.setenv("PATH", "/usr/bin:/bin")
    monkeypatch.chdir(tmp_path)
    assert runnable.command("allegro-log", "info", "x.mcap") == "venv/bin/allegro-log info x.mcap"
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)           # not below the current directory: the absolute path
    assert runnable.program("allegro-log") == str(tmp_path / "venv" / "bin" / "allegro-log")


def test_another_program_of_the_same_name_on_path_is_not_trusted(tmp_path, monkeypatch):
    _fake_install(tmp_path, monkeypatch)
    other = tmp_path / "other"
    other.mkdir()
    (other / "allegro-log").write_text("#!/bin/sh\n")
    (other / "allegro-log").chmod(0o755)
    monkeypatch.setenv("PATH", str(other))
    monkeypatch.chdir(tmp_path)
    assert runnable.program("allegro-log") == str(Path("venv/bin/allegro-log"))


def test_a_name_this_installation_lacks_is_printed_as_it_is(tmp_path, monkeypatch):
    _fake_install(tmp_path, monkeypatch)
    assert runnable.program("candump") == "candump"
