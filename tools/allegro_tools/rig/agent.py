"""The guest agent: QEMU's own (qemu-guest-agent), downloaded (not installed) and kept in the cache.

The split rig (split.py) starts programs in the guest - the firmware - from the host. QEMU's guest
agent does exactly that over a virtio serial line (guest-exec, guest-exec-status, guest-set-time),
so the rig needs no agent of its own. Like the kernel, the package is only `apt-get download`ed and
its one binary kept: installing it would put a guest service on a robot PC. The guest runs it from
the cache through the read-only host root; it links only libraries every Debian system has (glib).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import tempfile
from collections.abc import Callable
from pathlib import Path

from . import kernel

PACKAGE = "qemu-guest-agent"
BINARY_IN_PACKAGE = Path("usr/sbin/qemu-ga")
DIRNAME, MANIFEST = "agent", "agent.json"


def cached(root: Path) -> Path | None:
    """The cached qemu-ga binary, None when the cache has none (manifest written last)."""
    entry = root / DIRNAME
    try:
        manifest = json.loads((entry / MANIFEST).read_text())
    except (OSError, ValueError):
        return None
    binary = entry / manifest.get("binary", "")
    return binary if binary.is_file() else None


def unpack(deb: Path, dest: Path) -> Path:
    """Keep the agent binary of `deb` as dest/qemu-ga; KernelError when the package has none."""
    dest.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="unpack-", dir=dest) as scratch:
        proc = subprocess.run(["dpkg-deb", "-x", str(deb), scratch], text=True, capture_output=True)
        if proc.returncode != 0:
            raise kernel.KernelError(f"dpkg-deb -x {deb} failed: {proc.stderr.strip()}")
        src = Path(scratch) / BINARY_IN_PACKAGE
        if not src.is_file():
            raise kernel.KernelError(f"{deb.name} has no {BINARY_IN_PACKAGE}")
        out = dest / src.name
        shutil.copyfile(src, out)
        out.chmod(0o755)
    return out


def prepare(root: Path, log: Callable[[str], None] = print) -> Path:
    """The cached qemu-ga, downloading and unpacking it first when it is missing."""
    have = cached(root)
    if have is not None:
        return have
    log(f"downloading {PACKAGE} (apt-get download; nothing is installed)")
    deb = kernel.download(PACKAGE, root / "downloads")
    entry = root / DIRNAME
    binary = unpack(deb, entry)
    (entry / MANIFEST).write_text(json.dumps({"package": PACKAGE, "deb": deb.name, "binary": binary.name}) + "\n")
    deb.unlink()
    return binary
