"""The guest kernel: a Debian linux-image package, downloaded (not installed) and unpacked.

Installing a kernel package on the host would add a boot entry and rebuild an initramfs on a
robot PC just to run tests, so the rig only `apt-get download`s the package that the
`linux-image-amd64` metapackage depends on and keeps vmlinuz plus the few modules it needs.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

from . import modules

META_PACKAGE = "linux-image-amd64"
_PACKAGE = re.compile(r"linux-image-(\d[\w.+~-]*)")


class KernelError(RuntimeError):
    """The guest kernel cannot be found, downloaded or unpacked; the message says what to do."""


def package_from_depends(apt_cache_depends: str, meta: str = META_PACKAGE) -> str:
    """The concrete kernel package in `apt-cache depends <meta>` output (first `Depends:` on a
    versioned linux-image-*); KernelError when there is none."""
    for line in apt_cache_depends.splitlines():
        key, _, value = line.strip().partition(":")
        value = value.strip().strip("<>")
        if key.lstrip("|") == "Depends" and _PACKAGE.fullmatch(value):
            return value
    raise KernelError(f"`apt-cache depends {meta}` names no linux-image-<version> package; "
                      f"run `apt-get update`, or pass --kernel-package linux-image-<version>")


def version_of(package: str) -> str:
    """'linux-image-6.1.0-58-amd64' -> '6.1.0-58-amd64' (the `uname -r` of that kernel)."""
    m = _PACKAGE.fullmatch(package)
    if not m:
        raise KernelError(f"not a versioned Debian kernel package: {package!r} "
                          f"(expected linux-image-<version>, e.g. linux-image-6.1.0-58-amd64)")
    return m.group(1)


def resolve_package(meta: str = META_PACKAGE) -> str:
    """Ask apt which kernel package the metapackage currently means."""
    try:
        out = subprocess.run(["apt-cache", "depends", meta], check=True, text=True,
                             capture_output=True).stdout
    except FileNotFoundError:
        raise KernelError("apt-cache not found: the rig's guest kernel comes from Debian's archive;"
                          " pass --kernel-package on a Debian/Ubuntu machine") from None
    except subprocess.CalledProcessError as exc:
        raise KernelError(f"apt-cache depends {meta} failed: {exc.stderr.strip()}") from None
    return package_from_depends(out, meta)


def download(package: str, dest: Path) -> Path:
    """`apt-get download` the package into `dest` (no root needed, nothing installed)."""
    dest.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run(["apt-get", "download", package], cwd=dest, text=True, capture_output=True)
    debs = sorted(dest.glob(f"{package}_*.deb"))
    if proc.returncode != 0 or not debs:
        raise KernelError(f"apt-get download {package} failed (exit {proc.returncode}): "
                          f"{proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else 'no .deb'}")
    return debs[-1]


@dataclass(frozen=True)
class KernelFiles:
    """What the cache keeps of one kernel package."""

    version: str
    vmlinuz: Path
    modules: tuple[Path, ...]   # plain .ko files, in insmod order


def unpack(deb: Path, version: str, dest: Path,
           roots: tuple[str, ...] = modules.ROOT_MODULES) -> KernelFiles:
    """Unpack `deb` in a scratch folder next to `dest`, keep boot/vmlinuz-<version> as
    dest/vmlinuz and the modules `roots` need (dependencies first) as dest/modules/NN-<name>.ko.

    The load order comes from the modules' own `depends=` strings, so another kernel version
    with different module splits still works or fails naming the missing module.
    """
    dest.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="unpack-", dir=dest.parent) as scratch:
        root = Path(scratch)
        proc = subprocess.run(["dpkg-deb", "-x", str(deb), str(root)], text=True, capture_output=True)
        if proc.returncode != 0:
            raise KernelError(f"dpkg-deb -x {deb} failed: {proc.stderr.strip()}")
        vmlinuz = root / "boot" / f"vmlinuz-{version}"
        tree = root / "lib" / "modules" / version
        if not vmlinuz.is_file() or not tree.is_dir():
            raise KernelError(f"{deb.name} has no boot/vmlinuz-{version} and lib/modules/{version}/")
        index = modules.index_module_tree(tree)
        builtin = modules.read_builtin(tree)
        cache: dict[str, bytes] = {}

        def depends_of(name: str) -> tuple[str, ...]:
            cache[name] = modules.read_module(index[name])   # KeyError: not in this kernel
            return modules.parse_depends(cache[name])

        try:
            order = modules.load_order(roots, depends_of, builtin)
        except ValueError as exc:
            raise KernelError(f"{deb.name}: {exc}") from None
        mod_dir = dest / "modules"
        shutil.rmtree(mod_dir, ignore_errors=True)
        mod_dir.mkdir()
        paths = []
        for i, name in enumerate(order):
            path = mod_dir / f"{i:02d}-{name}.ko"
            path.write_bytes(cache[name])
            paths.append(path)
        shutil.copyfile(vmlinuz, dest / "vmlinuz")
    return KernelFiles(version, dest / "vmlinuz", tuple(paths))
