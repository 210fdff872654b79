"""The newc writer: round trip, alignment, and what the real `cpio` tool reads from it."""

from __future__ import annotations

import shutil
import stat
import subprocess

import pytest

from allegro_tools.rig import cpio


def _sample() -> list[cpio.Entry]:
    return [cpio.directory("bin"), cpio.file("bin/busybox", b"\x7fELF" + bytes(range(251)), 0o755),
            cpio.symlink("bin/sh", "busybox"), cpio.chardev("dev/console", 5, 1),
            cpio.file("init", b"#!/bin/sh\n", 0o755), cpio.file("empty", b"")]


def test_round_trip_keeps_every_entry_in_order():
    entries = _sample()
    assert cpio.unpack(cpio.pack(entries)) == entries


@pytest.mark.parametrize("size", range(0, 9))
def test_every_header_and_data_start_is_4_aligned(size):
    blob = cpio.pack([cpio.file("a" * (size + 1), b"x" * size)])
    assert len(blob) % 4 == 0
    assert cpio.unpack(blob)[0].data == b"x" * size
    second = blob.index(b"070701", 1)  # the trailer's header
    assert second % 4 == 0


def test_archive_is_reproducible_and_ends_with_the_trailer():
    assert cpio.pack(_sample()) == cpio.pack(_sample())
    assert b"TRAILER!!!\0" in cpio.pack([])[-16:]


def test_header_fields_are_8_hex_digits_with_zero_mtime_and_root_owner():
    head = cpio.pack([cpio.file("f", b"abc", 0o600)])[:110]
    fields = [int(head[6 + 8 * i: 14 + 8 * i], 16) for i in range(13)]
    ino, mode, uid, gid, nlink, mtime, size = fields[:7]
    assert (uid, gid, mtime, size, nlink) == (0, 0, 0, 3, 1)
    assert mode == stat.S_IFREG | 0o600 and ino == 1
    assert fields[11] == 2  # namesize includes the NUL


@pytest.mark.skipif(shutil.which("cpio") is None, reason="cpio (Debian package) not installed")
def test_gnu_cpio_lists_and_extracts_what_we_write(tmp_path):
    blob = cpio.pack(_sample())
    listing = subprocess.run(["cpio", "-it", "--quiet"], input=blob, capture_output=True, check=True).stdout
    assert listing.decode().split() == [e.path for e in _sample()]
    regular = [e for e in _sample() if stat.S_ISREG(e.mode) or stat.S_ISDIR(e.mode) or stat.S_ISLNK(e.mode)]
    keep = cpio.pack([e for e in regular])
    subprocess.run(["cpio", "-id", "--quiet"], input=keep, cwd=tmp_path, check=True)
    assert (tmp_path / "bin" / "busybox").read_bytes() == _sample()[1].data
    assert (tmp_path / "bin" / "sh").readlink().as_posix() == "busybox"


@pytest.mark.parametrize("path", ["", "/abs", "a\0b"])
def test_bad_paths_are_rejected(path):
    with pytest.raises(ValueError, match="relative"):
        cpio.file(path, b"")


def test_only_supported_file_types():
    with pytest.raises(ValueError, match="only files"):
        cpio.Entry("fifo", stat.S_IFIFO | 0o644)


def test_unpack_rejects_garbage():
    with pytest.raises(ValueError, match="bad magic at offset 0"):
        cpio.unpack(b"not an archive")
