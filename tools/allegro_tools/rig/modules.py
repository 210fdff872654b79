"""Kernel modules the guest needs, and the order busybox `insmod` must load them in.

A busybox initramfs has no modprobe/depmod, so the load order is computed here from each
module's own `depends=` string (the `.modinfo` section of the `.ko`), dependencies first.
"""

from __future__ import annotations

import lzma
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path

# What the guest needs; dependencies are added by `load_order`. virtio_pci + 9pnet_virtio + 9p
# mount the host's root; can_raw + vcan give SocketCAN on vcan0; veth lets a test put a second
# network namespace (a "LAN host") beside the firmware's. The split rig (split.py) adds a NIC
# (virtio_net, on the host's tap), virtio serial lines (virtio_console) that carry vcan0's frames to
# the host as slcan text (slcan), and the kernel's CAN gateway (can_gw) between vcan0 and them.
ROOT_MODULES: tuple[str, ...] = ("virtio_pci", "9pnet_virtio", "9p", "can_raw", "vcan", "veth",
                                 "virtio_net", "virtio_console", "slcan", "can_gw")

# insmod parameters. can_gw: a frame routed once (host -> vcan0) must still reach the monitor line
# (vcan0 -> slcan1), a second hop; the default of one hop would drop it there.
MODULE_PARAMS: dict[str, str] = {"can_gw": "max_hops=2"}

# Order measured on Debian's 6.1.0-N-amd64 (each module's depends=: `strings X.ko | grep depends=`);
# the tests check that `load_order` reproduces a valid order for the measured `depends=` strings.
REFERENCE_ORDER: tuple[str, ...] = (
    "virtio_ring", "virtio", "virtio_pci_legacy_dev", "virtio_pci_modern_dev", "virtio_pci",
    "netfs", "fscache", "9pnet", "9pnet_virtio", "9p", "can", "can_raw", "can_dev", "vcan", "veth",
    "failover", "net_failover", "virtio_net", "virtio_console", "slcan", "can_gw",
)


def canonical_name(name: str) -> str:
    """Module name as the kernel compares them: `-` and `_` are the same character."""
    return name.replace("-", "_")


def parse_depends(ko_bytes: bytes) -> tuple[str, ...]:
    """Dependencies named by the `depends=` entry in a module's `.modinfo` (canonical names).

    Raises ValueError when the bytes contain no `depends=` entry (not a kernel module).
    """
    key = b"\0depends="
    start = ko_bytes.find(key)
    if start < 0:
        if ko_bytes.startswith(key[1:]):
            start = -1
        else:
            raise ValueError("no 'depends=' entry in .modinfo: not a kernel module")
    start += len(key)
    end = ko_bytes.find(b"\0", start)
    value = ko_bytes[start:end if end >= 0 else None].decode("ascii")
    return tuple(canonical_name(d) for d in value.split(",") if d)


def read_module(path: Path) -> bytes:
    """Bytes of a `.ko`, decompressing `.ko.xz` (busybox insmod wants a plain ELF)."""
    data = path.read_bytes()
    return lzma.decompress(data) if path.name.endswith(".xz") else data


def index_module_tree(modules_dir: Path) -> dict[str, Path]:
    """Canonical module name -> path of its `.ko`/`.ko.xz`, for a `lib/modules/<version>` tree."""
    index: dict[str, Path] = {}
    for path in sorted(modules_dir.rglob("*.ko*")):
        if path.name.endswith((".ko", ".ko.xz")):
            index[canonical_name(path.name.split(".ko")[0])] = path
    return index


def load_order(roots: Iterable[str], depends_of: Callable[[str], Iterable[str]],
               builtin: Mapping[str, object] | set[str] = frozenset()) -> list[str]:
    """Modules to insmod, dependencies before dependents, each once.

    `depends_of(name)` returns the canonical names a module depends on (KeyError when the module
    does not exist); names in `builtin` are compiled into the kernel and skipped.
    Raises ValueError naming the module for a missing module or a dependency cycle.
    """
    order: list[str] = []
    state: dict[str, str] = {}  # name -> "visiting" | "done"

    def visit(name: str, chain: tuple[str, ...]) -> None:
        name = canonical_name(name)
        if name in builtin or state.get(name) == "done":
            return
        if state.get(name) == "visiting":
            raise ValueError(f"module dependency cycle: {' -> '.join(chain + (name,))}")
        state[name] = "visiting"
        try:
            deps = tuple(depends_of(name))
        except KeyError:
            via = f" (needed by {chain[-1]})" if chain else ""
            raise ValueError(f"kernel module {name!r} not found{via}") from None
        for dep in deps:
            visit(dep, chain + (name,))
        state[name] = "done"
        order.append(name)

    for root in roots:
        visit(root, ())
    return order


def check_order(order: Iterable[str], depends_of: Callable[[str], Iterable[str]],
                builtin: Mapping[str, object] | set[str] = frozenset()) -> None:
    """Raise ValueError if a module in `order` comes before one of its (non-builtin) dependencies."""
    seen: set[str] = set()
    for name in order:
        for dep in depends_of(name):
            if dep not in builtin and dep not in seen:
                raise ValueError(f"module {name!r} is loaded before its dependency {dep!r}")
        seen.add(name)


def read_builtin(modules_dir: Path) -> set[str]:
    """Canonical names of the modules compiled into the kernel (`modules.builtin`)."""
    path = modules_dir / "modules.builtin"
    if not path.exists():
        return set()
    return {canonical_name(Path(line).name.split(".ko")[0])
            for line in path.read_text().split() if line}
