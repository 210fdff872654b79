"""The Debian kernel package: name resolution, and unpacking a real (tiny) .deb."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from allegro_tools.rig import kernel

APT_OUT = """linux-image-amd64
  Depends: linux-image-6.1.0-58-amd64
"""


def test_package_from_apt_cache_depends():
    assert kernel.package_from_depends(APT_OUT) == "linux-image-6.1.0-58-amd64"
    assert kernel.package_from_depends("x\n |Depends: <linux-image-6.12.9-amd64>\n") == \
        "linux-image-6.12.9-amd64"
    with pytest.raises(kernel.KernelError, match="names no linux-image"):
        kernel.package_from_depends("linux-image-amd64\n  Depends: linux-base\n")


def test_version_of():
    assert kernel.version_of("linux-image-6.1.0-58-amd64") == "6.1.0-58-amd64"
    for bad in ["linux-image-amd64", "linux-headers-6.1.0-58-amd64", ""]:
        with pytest.raises(kernel.KernelError, match="not a versioned"):
            kernel.version_of(bad)


def _modinfo(depends: str) -> bytes:
    return b"\x7fELF\0license=GPL\0depends=" + depends.encode() + b"\0name=x\0"


def make_fake_deb(tmp: Path, version: str, drop: str | None = None) -> Path:
    """A .deb shaped like linux-image-<version> with fake modules (real dpkg-deb)."""
    root = tmp / "pkg"
    mods = root / "lib" / "modules" / version / "kernel"
    deps = {"drivers/virtio/virtio_ring": "", "drivers/virtio/virtio": "virtio_ring",
            "drivers/virtio/virtio_pci": "virtio_ring,virtio", "net/9p/9pnet": "",
            "net/9p/9pnet_virtio": "virtio,9pnet,virtio_ring", "fs/9p/9p": "9pnet,netfs",
            "net/can/can": "", "net/can/can-raw": "can", "drivers/net/can/vcan": "can-dev",
            "drivers/net/can/dev/can-dev": "", "drivers/net/veth": "", "net/core/failover": "",
            "drivers/net/net_failover": "failover", "drivers/net/virtio_net": "virtio_ring,virtio,net_failover",
            "drivers/char/virtio_console": "virtio,virtio_ring", "drivers/net/can/slcan/slcan": "can-dev",
            "net/can/can-gw": "can"}
    for rel, dep in deps.items():
        if rel.endswith(f"/{drop}"):
            continue
        (mods / rel).parent.mkdir(parents=True, exist_ok=True)
        (mods / (rel + ".ko")).write_bytes(_modinfo(dep))
    (root / "lib" / "modules" / version / "modules.builtin").write_text("kernel/fs/netfs/netfs.ko\n")
    (root / "boot").mkdir()
    (root / "boot" / f"vmlinuz-{version}").write_bytes(b"KERNEL")
    (root / "DEBIAN").mkdir()
    (root / "DEBIAN" / "control").write_text(
        f"Package: linux-image-{version}\nVersion: 1\nArchitecture: amd64\nMaintainer: t <t@t>\n"
        f"Description: test\n")
    deb = tmp / f"linux-image-{version}_1_amd64.deb"
    subprocess.run(["dpkg-deb", "--root-owner-group", "-Zgzip", "-b", str(root), str(deb)],
                   check=True, capture_output=True)
    shutil.rmtree(root)
    return deb


needs_dpkg = pytest.mark.skipif(shutil.which("dpkg-deb") is None, reason="dpkg-deb not available")


@needs_dpkg
def test_unpack_keeps_vmlinuz_and_the_needed_modules_in_load_order(tmp_path):
    deb = make_fake_deb(tmp_path, "9.9.9-1-amd64")
    files = kernel.unpack(deb, "9.9.9-1-amd64", tmp_path / "cache" / "9.9.9-1-amd64")
    assert files.vmlinuz.read_bytes() == b"KERNEL"
    names = [p.name for p in files.modules]
    assert names == ["00-virtio_ring.ko", "01-virtio.ko", "02-virtio_pci.ko", "03-9pnet.ko",
                     "04-9pnet_virtio.ko", "05-9p.ko", "06-can.ko", "07-can_raw.ko",
                     "08-can_dev.ko", "09-vcan.ko", "10-veth.ko", "11-failover.ko", "12-net_failover.ko",
                     "13-virtio_net.ko", "14-virtio_console.ko", "15-slcan.ko", "16-can_gw.ko"]  # netfs is builtin here: skipped
    assert sorted(p.name for p in (tmp_path / "cache").iterdir()) == ["9.9.9-1-amd64"]  # no scratch left


@needs_dpkg
def test_unpack_names_a_missing_module(tmp_path):
    deb = make_fake_deb(tmp_path, "9.9.9-1-amd64", drop="can-dev")
    with pytest.raises(kernel.KernelError, match="'can_dev' not found \\(needed by vcan\\)"):
        kernel.unpack(deb, "9.9.9-1-amd64", tmp_path / "cache" / "9.9.9-1-amd64")


@needs_dpkg
def test_unpack_rejects_a_package_of_another_version(tmp_path):
    deb = make_fake_deb(tmp_path, "9.9.9-1-amd64")
    with pytest.raises(kernel.KernelError, match="has no boot/vmlinuz-1.0"):
        kernel.unpack(deb, "1.0", tmp_path / "cache" / "1.0")
