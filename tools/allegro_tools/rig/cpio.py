"""Writer for the cpio "newc" format that the Linux kernel unpacks as an initramfs.

Pure bytes in, bytes out, so that archives are reproducible (fixed mtimes, uid 0) and testable
without the `cpio` tool. The kernel accepts several archives concatenated, which is how the
per-run job is appended to the cached initramfs without rebuilding it.
"""

from __future__ import annotations

import stat
from dataclasses import dataclass

_MAGIC = b"070701"


@dataclass(frozen=True)
class Entry:
    """One archive member. `path` is relative ("bin/busybox"); `mode` includes the file type."""

    path: str
    mode: int
    data: bytes = b""
    rdev: tuple[int, int] = (0, 0)  # (major, minor) of a character device

    def __post_init__(self) -> None:
        if not self.path or self.path.startswith("/") or "\0" in self.path:
            raise ValueError(f"cpio entry path must be relative and non-empty: {self.path!r}")
        if stat.S_IFMT(self.mode) not in (stat.S_IFREG, stat.S_IFDIR, stat.S_IFLNK, stat.S_IFCHR):
            raise ValueError(f"cpio entry {self.path!r}: only files, dirs, symlinks and char devices,"
                             f" mode {self.mode:o}")


def file(path: str, data: bytes, perm: int = 0o644) -> Entry:
    return Entry(path, stat.S_IFREG | perm, data)


def directory(path: str, perm: int = 0o755) -> Entry:
    return Entry(path, stat.S_IFDIR | perm)


def symlink(path: str, target: str) -> Entry:
    return Entry(path, stat.S_IFLNK | 0o777, target.encode())


def chardev(path: str, major: int, minor: int, perm: int = 0o600) -> Entry:
    """A device node, e.g. `dev/console` (5, 1): the kernel opens it for PID 1's stdio."""
    return Entry(path, stat.S_IFCHR | perm, b"", (major, minor))


def _pad4(n: int) -> bytes:
    return b"\0" * (-n % 4)


def _header(ino: int, mode: int, nlink: int, size: int, name: bytes,
            rdev: tuple[int, int] = (0, 0)) -> bytes:
    # ino mode uid gid nlink mtime filesize devmajor devminor rdevmajor rdevminor namesize check
    fields = (ino, mode, 0, 0, nlink, 0, size, 0, 0, rdev[0], rdev[1], len(name) + 1, 0)
    return _MAGIC + b"".join(b"%08X" % f for f in fields)


def pack(entries: list[Entry]) -> bytes:
    """A complete newc archive (with its TRAILER!!!) holding `entries` in the given order."""
    out = bytearray()
    for ino, entry in enumerate([*entries, None], start=1):
        if entry is None:
            name, mode, nlink, data, rdev = b"TRAILER!!!", 0, 1, b"", (0, 0)
        else:
            name, mode, data, rdev = entry.path.encode(), entry.mode, entry.data, entry.rdev
            nlink = 2 if stat.S_ISDIR(mode) else 1
        head = _header(ino if entry else 0, mode, nlink, len(data), name, rdev) + name + b"\0"
        out += head + _pad4(len(head)) + data + _pad4(len(data))
    return bytes(out)


def unpack(archive: bytes) -> list[Entry]:
    """Entries of one newc archive (stops at the trailer); ValueError on a malformed archive."""
    entries: list[Entry] = []
    pos = 0
    while True:
        if archive[pos:pos + 6] != _MAGIC:
            raise ValueError(f"cpio: bad magic at offset {pos}")
        fields = [int(archive[pos + 6 + 8 * i: pos + 14 + 8 * i], 16) for i in range(13)]
        mode, size, namesize = fields[1], fields[6], fields[11]
        pos += 110
        name = archive[pos:pos + namesize - 1].decode()
        pos += namesize
        pos += -pos % 4  # headers start 4-aligned, so padding is relative to the start
        data = archive[pos:pos + size]
        pos += size + (-size % 4)
        if name == "TRAILER!!!":
            return entries
        entries.append(Entry(name, mode, data, (fields[9], fields[10])))
