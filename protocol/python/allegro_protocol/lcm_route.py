"""Where LCM udpm traffic goes on this machine (the twin of firmware/src/shell/lcm_route.h).

ttl=0 only limits what LCM sends: a receiver joins its multicast group on the interface the
kernel's route to the group picks, so on a PC with a default route the group is joined on the LAN
NIC and any host there can publish to it. "Local only" holds only when the group routes via a
loopback interface. ``require_local`` is what every project program calls before it opens LCM.
"""
from __future__ import annotations

import fcntl
import ipaddress
import os
import socket
import struct
from dataclasses import dataclass

DEFAULT_GROUP = "239.255.76.67"   # LCM's default udpm group (its default url)
DEFAULT_URL = f"udpm://{DEFAULT_GROUP}:7667?ttl=0"

_RTM_GETROUTE, _RTM_NEWROUTE, _NLMSG_ERROR = 26, 24, 2
_NLM_F_REQUEST, _RTA_DST, _RTA_OIF = 1, 1, 4
_SIOCGIFFLAGS, _IFF_LOOPBACK = 0x8913, 0x8


class NotLocalError(ValueError):
    """A local-mode LCM url whose traffic could come from other hosts."""


@dataclass(frozen=True)
class RouteInfo:
    found: bool           # a route exists
    via_loopback: bool    # its interface is a loopback interface (IFF_LOOPBACK)
    source: str           # the interface name, or the error text when not found


def udpm_group(url: str | None) -> str | None:
    """The multicast group of a udpm url (None/"" -> $LCM_DEFAULT_URL or LCM's default); None for
    the other providers."""
    url = url or os.environ.get("LCM_DEFAULT_URL") or DEFAULT_URL
    if not url.startswith("udpm://"):
        return None
    rest = url[len("udpm://"):]
    for sep in ":?":
        rest = rest.split(sep, 1)[0]
    return rest or DEFAULT_GROUP


def udpm_ttl(url: str | None) -> int:
    """The url's ttl (the last ttl= option, as LCM reads it; 0 when none)."""
    url = url or os.environ.get("LCM_DEFAULT_URL") or DEFAULT_URL
    ttl = 0
    for opt in url.partition("?")[2].split("&"):
        if opt.startswith("ttl="):
            ttl = int(opt[4:])
    return ttl


def probe_route(ipv4: str) -> RouteInfo:
    """The kernel's route to ``ipv4`` (rtnetlink RTM_GETROUTE, as ``ip route get``)."""
    try:
        dst = socket.inet_aton(str(ipaddress.IPv4Address(ipv4)))
    except ValueError:
        return RouteInfo(False, False, f"{ipv4!r} is not an IPv4 address")
    rta = struct.pack("=HH", 8, _RTA_DST) + dst
    rtmsg = struct.pack("=BBBBBBBBI", socket.AF_INET, 32, 0, 0, 0, 0, 0, 0, 0)
    body = rtmsg + rta
    req = struct.pack("=IHHII", 16 + len(body), _RTM_GETROUTE, _NLM_F_REQUEST, 1, 0) + body
    try:
        with socket.socket(socket.AF_NETLINK, socket.SOCK_RAW, socket.NETLINK_ROUTE) as nl:
            nl.send(req)
            reply = nl.recv(8192)
    except OSError as e:
        return RouteInfo(False, False, f"netlink: {e.strerror or e}")
    pos = 0
    while pos + 16 <= len(reply):
        length, kind = struct.unpack_from("=IH", reply, pos)
        if length < 16:
            break
        if kind == _NLMSG_ERROR:
            err = -struct.unpack_from("=i", reply, pos + 16)[0]
            return RouteInfo(False, False, f"no route: {os.strerror(err)}")
        if kind == _RTM_NEWROUTE:
            at, end = pos + 16 + 12, pos + length
            while at + 4 <= end:
                alen, atype = struct.unpack_from("=HH", reply, at)
                if alen < 4:
                    break
                if atype == _RTA_OIF:
                    return _interface(struct.unpack_from("=i", reply, at + 4)[0])
                at += (alen + 3) & ~3
        pos += (length + 3) & ~3
    return RouteInfo(False, False, "the kernel's route names no output interface")


def _interface(index: int) -> RouteInfo:
    try:
        name = socket.if_indextoname(index)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            flags = struct.unpack_from("=16sH", fcntl.ioctl(s, _SIOCGIFFLAGS, struct.pack("=16sH", name.encode(), 0)))[1]
    except OSError as e:
        return RouteInfo(False, False, f"interface {index}: {e.strerror or e}")
    return RouteInfo(True, bool(flags & _IFF_LOOPBACK), name)


def require_local(url: str | None, program: str, probe=probe_route) -> None:
    """Raises NotLocalError when ``url`` is local mode (udpm, ttl=0) but its group does not route
    via loopback: then hosts on the LAN could publish to it. Network mode (ttl > 0) is the
    operator's explicit choice and is left to the program's own rules (signing)."""
    group = udpm_group(url)
    if group is None or udpm_ttl(url) > 0:
        return
    route = probe(group)
    if not route.via_loopback:
        where = f"routes via {route.source}" if route.found else f"has no route ({route.source})"
        raise NotLocalError(
            f"{program}: LCM multicast group {group} {where}, not lo: with ttl=0 this is meant to stay on this "
            f"machine, but other hosts could publish to it. Route it via lo (`ip route replace {group}/32 dev lo`, "
            f"as allegro-can-setup does) or use network mode (ttl=1 and signed messages).")
