"""The guest image cache: location, busybox check, prepare once, rebuild what changed."""

from __future__ import annotations

import gzip
import json
import struct
import sys
from pathlib import Path

import pytest

from allegro_tools.rig import cpio, image, kernel

from .test_kernel import make_fake_deb, needs_dpkg

VERSION = "9.9.9-1-amd64"
PACKAGE = f"linux-image-{VERSION}"


def elf(interp: bool) -> bytes:
    """Minimal 64-bit LE ELF header plus one program header (PT_INTERP=3 or PT_LOAD=1)."""
    head = bytearray(64)
    head[:6] = b"\x7fELF\x02\x01"
    struct.pack_into("<Q", head, 0x20, 64)          # e_phoff
    struct.pack_into("<HH", head, 0x36, 56, 1)      # e_phentsize, e_phnum
    ph = bytearray(56)
    struct.pack_into("<I", ph, 0, 3 if interp else 1)
    return bytes(head + ph)


def test_cache_root_precedence():
    assert image.cache_root({"ALLEGRO_RIG_CACHE": "/c", "XDG_CACHE_HOME": "/x"}) == Path("/c")
    assert image.cache_root({"XDG_CACHE_HOME": "/x", "HOME": "/h"}) == Path("/x/allegro-rig")
    assert image.cache_root({"HOME": "/h"}) == Path("/h/.cache/allegro-rig")


def test_static_elf_detection():
    assert image.is_static_elf(elf(interp=False))
    assert not image.is_static_elf(elf(interp=True))
    assert not image.is_static_elf(b"#!/bin/sh\n")
    assert not image.is_static_elf(Path(sys.executable).resolve().read_bytes()[:1 << 16])


def test_dynamic_busybox_is_refused(tmp_path):
    (tmp_path / "busybox").write_bytes(elf(interp=True))
    with pytest.raises(kernel.KernelError, match="busybox-static"):
        image.read_busybox(tmp_path / "busybox")
    with pytest.raises(kernel.KernelError, match="cannot read"):
        image.read_busybox(tmp_path / "missing")


def test_module_name():
    assert image.module_name(Path("03-virtio_pci.ko")) == "virtio_pci"
    assert image.module_name(Path("11-9pnet_virtio.ko")) == "9pnet_virtio"


@pytest.fixture
def fake_apt(tmp_path, monkeypatch):
    """kernel.download that serves a fake kernel .deb and counts the downloads."""
    calls = []

    def download(package, dest):
        calls.append(package)
        dest.mkdir(parents=True, exist_ok=True)
        return make_fake_deb(dest, kernel.version_of(package))
    monkeypatch.setattr(kernel, "download", download)
    return calls


@pytest.fixture
def bb(tmp_path) -> Path:
    """A stand-in static busybox."""
    path = tmp_path / "busybox"
    path.write_bytes(elf(False))
    return path


@needs_dpkg
def test_prepare_once_then_reuse(tmp_path, fake_apt, bb):
    root = tmp_path / "cache"
    img = image.prepare(root, PACKAGE, log=lambda _m: None, busybox_path=bb)
    assert (img.version, img.package, img.kernel.read_bytes()) == (VERSION, PACKAGE, b"KERNEL")
    assert img.modules[-1] == "can_gw" and {"can_raw", "vcan", "veth", "slcan"} <= set(img.modules)
    entries = {e.path: e for e in cpio.unpack(gzip.decompress(img.base_initrd.read_bytes()))}
    assert entries["bin/busybox"].data == elf(False) and "lib/modules/vcan.ko" in entries
    assert "insmod /lib/modules/$m.ko" in entries["init"].data.decode()
    assert not list((root / "downloads").glob("*.deb"))   # the 70 MB .deb is not kept

    again = image.prepare(root, PACKAGE, log=lambda _m: None, busybox_path=bb)
    assert again == img and fake_apt == [PACKAGE]          # nothing downloaded twice
    assert image.image_for_run(root, log=lambda _m: None, busybox_path=bb) == img


@needs_dpkg
def test_a_new_busybox_rebuilds_only_the_initramfs(tmp_path, fake_apt, bb):
    root = tmp_path / "cache"
    old = image.prepare(root, PACKAGE, log=lambda _m: None, busybox_path=bb)
    bb.write_bytes(elf(False) + b"v2")
    new = image.image_for_run(root, log=lambda _m: None, busybox_path=bb)
    assert new.base_initrd != old.base_initrd and not old.base_initrd.exists()
    assert fake_apt == [PACKAGE]


@needs_dpkg
def test_an_interrupted_entry_is_not_used(tmp_path, fake_apt, bb):
    root = tmp_path / "cache"
    (root / VERSION / "modules").mkdir(parents=True)       # no kernel.json: incomplete
    assert image.cached_versions(root) == []
    image.prepare(root, PACKAGE, log=lambda _m: None, busybox_path=bb)
    assert image.cached_versions(root) == [VERSION] and fake_apt == [PACKAGE]


def test_an_entry_made_for_fewer_modules_is_unpacked_again(tmp_path, fake_apt, bb):
    # a cache from before the rig needed veth: the kernel is fetched again, once
    root = tmp_path / "cache"
    image.prepare(root, PACKAGE, log=lambda _m: None, busybox_path=bb)
    manifest = root / VERSION / image.MANIFEST
    doc = json.loads(manifest.read_text())
    doc["modules"] = [m for m in doc["modules"] if m != "veth"]
    manifest.write_text(json.dumps(doc))
    assert image.cached_versions(root) == []
    img = image.prepare(root, PACKAGE, log=lambda _m: None, busybox_path=bb)
    assert "veth" in img.modules and image.cached_versions(root) == [VERSION] and fake_apt == [PACKAGE] * 2
