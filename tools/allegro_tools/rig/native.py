"""The native rig: the command runs on the host, in a fresh network namespace.

A fresh namespace has only a down `lo`: bringing it up with a route for 224.0.0.0/4 lets LCM's
udpm multicast work between processes without ever touching the host's real network (its
default route would carry IGMP reports out), and a vcan0 created there is private to the run,
so parallel runs do not see each other's frames. `unshare` and `ip` (util-linux, iproute2) do
the work; this module only decides whether CAN is available and builds their argv.
"""

from __future__ import annotations

import errno
import os
import shlex
import shutil
import socket
import subprocess
from collections.abc import Sequence

MULTICAST_ROUTE = "224.0.0.0/4"
VCAN_TXQUEUELEN = 1000  # see initramfs.GuestNet: vcan's default of 10 drops bursts


def kernel_has_can() -> bool:
    """True when this kernel can open a raw CAN socket (CAN compiled in or module loadable)."""
    if not hasattr(socket, "AF_CAN"):
        return False
    for attempt in range(2):
        try:
            socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
            return True
        except OSError as exc:
            if exc.errno not in (errno.EAFNOSUPPORT, errno.EPROTONOSUPPORT) or attempt:
                return False
            _modprobe("can_raw")  # autoload needs modprobe; harmless when it is absent or fails
    return False


def _modprobe(module: str) -> None:
    if shutil.which("modprobe") and os.geteuid() == 0:
        subprocess.run(["modprobe", "-q", module], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def load_vcan() -> None:
    """`modprobe vcan` where possible; if it is missing, `ip link add type vcan` says so."""
    _modprobe("vcan")


def setup_script(can_interface: str | None) -> str:
    """sh text run inside the new namespace before `exec "$@"`; each step names itself on failure."""
    lines = ["fail() { echo \"allegro-rig: $*\" >&2; exit 125; }",
             "ip link set lo up || fail 'cannot bring lo up in the new network namespace'",
             f"ip route add {MULTICAST_ROUTE} dev lo || fail 'cannot add the multicast route {MULTICAST_ROUTE} via lo'"]
    if can_interface:
        c = shlex.quote(can_interface)
        lines += [f"ip link add dev {c} type vcan || fail 'cannot create {can_interface}: is the vcan module available (modprobe vcan)?'",
                  f"ip link set dev {c} txqueuelen {VCAN_TXQUEUELEN} up || fail 'cannot bring {can_interface} up'"]
    lines.append('exec "$@"')
    return "\n".join(lines)


def netns_argv(command: Sequence[str], can_interface: str | None, as_root: bool) -> list[str]:
    """argv that runs `command` in a new network namespace (with vcan `can_interface` if given).

    Without root, `--map-root-user` gives the namespace the capabilities `ip` needs; the command
    then runs as uid 0 inside a user namespace (files it writes still belong to the caller).
    """
    if not command:
        raise ValueError("no command given (usage: allegro-rig [options] -- COMMAND...)")
    unshare = ["unshare", "--net"] + ([] if as_root else ["--map-root-user"])
    return [*unshare, "--", "/bin/sh", "-c", setup_script(can_interface), "allegro-rig", *command]
