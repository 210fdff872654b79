"""systemd's service notification (sd_notify(3)) for a Type=notify unit: one datagram of
newline-separated KEY=VALUE assignments to the unix socket named by $NOTIFY_SOCKET.

A no-op outside systemd (no NOTIFY_SOCKET). A socket name starting with "@" is in the abstract
namespace. A failed send is reported (False), never raised: a service must not stop working
because its supervisor's socket went away.
"""
from __future__ import annotations

import os
import socket


def notify(state: str, env=None) -> bool:
    """Send `state` (e.g. "READY=1", "WATCHDOG=1", "STATUS=..."); True if it was sent."""
    addr = (os.environ if env is None else env).get("NOTIFY_SOCKET", "")
    if addr.startswith("@"):
        addr = "\0" + addr[1:]
    elif not addr.startswith("/"):
        return False          # unset, or a transport other than AF_UNIX (vsock): not ours to serve
    try:
        with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC) as s:
            s.connect(addr)
            s.sendall(state.encode())
        return True
    except OSError:
        return False


def watchdog_period_s(env=None) -> float | None:
    """The watchdog period systemd expects pings within (WatchdogSec=), or None when there is none
    for this process (WATCHDOG_USEC unset or 0, or WATCHDOG_PID naming another process)."""
    e = os.environ if env is None else env
    try:
        usec = int(e.get("WATCHDOG_USEC", "0"))
        pid = int(e.get("WATCHDOG_PID", "0") or 0)
    except ValueError:
        return None
    if usec <= 0 or (pid and pid != os.getpid()):
        return None
    return usec / 1e6
