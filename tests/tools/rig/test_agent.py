"""The guest agent's cache entry: downloaded once, its one binary kept, the .deb deleted."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from allegro_tools.rig import agent, kernel

from .test_kernel import needs_dpkg


def make_agent_deb(tmp: Path, with_binary: bool = True) -> Path:
    root = tmp / "pkg"
    (root / "usr" / "sbin").mkdir(parents=True)
    if with_binary:
        (root / "usr" / "sbin" / "qemu-ga").write_bytes(b"\x7fELF agent")
    (root / "DEBIAN").mkdir()
    (root / "DEBIAN" / "control").write_text("Package: qemu-guest-agent\nVersion: 1\nArchitecture: amd64\n"
                                             "Maintainer: t <t@t>\nDescription: test\n")
    deb = tmp / "qemu-guest-agent_1_amd64.deb"
    subprocess.run(["dpkg-deb", "--root-owner-group", "-Zgzip", "-b", str(root), str(deb)], check=True,
                   capture_output=True)
    return deb


@needs_dpkg
def test_prepare_downloads_once_and_keeps_only_the_binary(tmp_path, monkeypatch):
    calls = []

    def download(package, dest):
        calls.append(package)
        dest.mkdir(parents=True, exist_ok=True)
        return make_agent_deb(dest)
    monkeypatch.setattr(kernel, "download", download)
    root = tmp_path / "cache"
    assert agent.cached(root) is None
    binary = agent.prepare(root, log=lambda _m: None)
    assert binary.read_bytes() == b"\x7fELF agent" and binary.stat().st_mode & 0o111
    assert agent.prepare(root, log=lambda _m: None) == binary and calls == ["qemu-guest-agent"]
    assert not list((root / "downloads").glob("*.deb"))


@needs_dpkg
def test_a_package_without_the_binary_is_named(tmp_path):
    with pytest.raises(kernel.KernelError, match="no usr/sbin/qemu-ga"):
        agent.unpack(make_agent_deb(tmp_path, with_binary=False), tmp_path / "agent")
