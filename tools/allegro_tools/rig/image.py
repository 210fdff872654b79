"""The cached guest image: ~/.cache/allegro-rig/<kernel-version>/{vmlinuz, modules/, initrd-*.cpio.gz}.

The kernel package is downloaded and unpacked once per kernel version (kernel.py); the base
initramfs (busybox + modules + /init) is rebuilt only when one of its inputs changes, because
its file name carries their content hash. `kernel.json` is written last and marks a complete
entry, so an interrupted --prepare is redone rather than half-used. A lock file serialises
concurrent --prepare runs of several users of one cache.
"""

from __future__ import annotations

import fcntl
import json
import os
import struct
from collections.abc import Callable, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from . import initramfs, kernel, modules

BUSYBOX = Path("/bin/busybox")  # busybox-static's binary; the guest runs it before any libc exists
MANIFEST = "kernel.json"


@dataclass(frozen=True)
class GuestImage:
    version: str          # kernel release, e.g. 6.1.0-58-amd64
    package: str          # the Debian package it came from
    kernel: Path
    base_initrd: Path     # gzip'd newc archive; the per-run job archive is appended to it
    modules: tuple[str, ...]


def cache_root(environ: Mapping[str, str]) -> Path:
    """$ALLEGRO_RIG_CACHE, else $XDG_CACHE_HOME/allegro-rig, else ~/.cache/allegro-rig."""
    if environ.get("ALLEGRO_RIG_CACHE"):
        return Path(environ["ALLEGRO_RIG_CACHE"])
    base = environ.get("XDG_CACHE_HOME") or str(Path(environ.get("HOME") or Path.home()) / ".cache")
    return Path(base) / "allegro-rig"


def is_static_elf(data: bytes) -> bool:
    """True for a 64-bit little-endian ELF without a PT_INTERP program header (static)."""
    if data[:4] != b"\x7fELF" or data[4] != 2 or data[5] != 1:
        return False
    phoff, = struct.unpack_from("<Q", data, 0x20)
    phentsize, phnum = struct.unpack_from("<HH", data, 0x36)
    for i in range(phnum):
        p_type, = struct.unpack_from("<I", data, phoff + i * phentsize)
        if p_type == 3:  # PT_INTERP: needs a dynamic loader the initramfs does not have
            return False
    return True


def read_busybox(path: Path = BUSYBOX) -> bytes:
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise kernel.KernelError(f"cannot read {path} ({exc.strerror}); install busybox-static "
                                 f"(make setup)") from None
    if not is_static_elf(data):
        raise kernel.KernelError(f"{path} is not a static x86-64 binary; install busybox-static "
                                 f"(the dynamic busybox cannot run in the initramfs)")
    return data


def module_name(path: Path) -> str:
    """'03-virtio_pci.ko' -> 'virtio_pci' (the cache prefixes the load order)."""
    return path.name.removesuffix(".ko").split("-", 1)[1]


@contextmanager
def _locked(root: Path):
    root.mkdir(parents=True, exist_ok=True)
    with open(root / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        yield


def _complete(entry: Path) -> dict | None:
    """The manifest of a complete entry that holds every module the rig needs now; None otherwise
    (an entry made for a smaller module set is unpacked again)."""
    try:
        manifest = json.loads((entry / MANIFEST).read_text())
    except (OSError, ValueError):
        return None
    if not set(modules.ROOT_MODULES) <= set(manifest.get("modules", ())):
        return None
    return manifest


def cached_versions(root: Path) -> list[str]:
    """Kernel versions with a complete cache entry, newest entry last."""
    entries = [d for d in root.glob("*") if d.is_dir() and _complete(d)]
    return [d.name for d in sorted(entries, key=lambda d: (d / MANIFEST).stat().st_mtime)]


def _image(entry: Path, manifest: dict, busybox: bytes, log: Callable[[str], None]) -> GuestImage:
    """Image of a complete entry, (re)building the base initramfs if its inputs changed."""
    mod_paths = sorted((entry / "modules").glob("*.ko"))
    mods = {module_name(p): p.read_bytes() for p in mod_paths}
    init = initramfs.init_script(list(mods))
    key = initramfs.cache_key(busybox, mods, init)
    initrd = entry / f"initrd-{key}.cpio.gz"
    if not initrd.exists():
        log(f"building the guest initramfs for {entry.name} ({len(mods)} modules)")
        for old in entry.glob("initrd-*.cpio.gz"):
            old.unlink()
        tmp = initrd.with_suffix(".tmp")
        tmp.write_bytes(initramfs.gzip_bytes(initramfs.base_archive(busybox, mods, init)))
        os.replace(tmp, initrd)
    return GuestImage(entry.name, manifest["package"], entry / "vmlinuz", initrd, tuple(mods))


def prepare(root: Path, package: str | None = None, log: Callable[[str], None] = print,
            busybox_path: Path = BUSYBOX) -> GuestImage:
    """Make sure the cache holds the kernel `package` (default: what linux-image-amd64 means
    now) and an initramfs for it; download and unpack only what is missing."""
    busybox = read_busybox(busybox_path)
    package = package or kernel.resolve_package()
    version = kernel.version_of(package)
    entry = root / version
    with _locked(root):
        manifest = _complete(entry)
        if manifest is None:
            log(f"downloading {package} (apt-get download; nothing is installed)")
            deb = kernel.download(package, root / "downloads")
            log(f"unpacking {deb.name}")
            files = kernel.unpack(deb, version, entry)
            manifest = {"package": package, "version": version, "deb": deb.name,
                        "modules": [module_name(p) for p in files.modules]}
            (entry / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n")
            deb.unlink()  # 70 MB; what the rig needs of it is in the entry now
        return _image(entry, manifest, busybox, log)


def image_for_run(root: Path, log: Callable[[str], None] = print,
                  busybox_path: Path = BUSYBOX) -> GuestImage:
    """The newest cached image (no apt query, so runs are offline and repeatable); prepares one
    when the cache is empty."""
    versions = cached_versions(root)
    if not versions:
        log(f"no guest kernel cached in {root}; preparing one (once)")
        return prepare(root, log=log, busybox_path=busybox_path)
    entry = root / versions[-1]
    with _locked(root):
        manifest = _complete(entry)
        return _image(entry, manifest, read_busybox(busybox_path), log)
