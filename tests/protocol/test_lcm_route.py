"""Local mode must be local: lcm_route's url parsing and refusal, and - in a private network
namespace (allegro-rig --netns) - a sender on a "LAN" behind a veth pair, in a second network
namespace: it reaches a local-mode receiver only while the LCM group routes via that LAN, which is
exactly when allegro-fw and every project program refuse to start."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import lcm
import pytest
from allegro_protocol import channels
from allegro_protocol.lcm_route import DEFAULT_GROUP, NotLocalError, RouteInfo, probe_route, require_local, udpm_group, udpm_ttl

REPO = Path(__file__).resolve().parents[2]
FW = REPO / "build" / "firmware" / "allegro-fw"
URL = "udpm://239.255.76.67:7667?ttl=0"


def test_group_and_ttl_of_each_url_form():
    assert udpm_group(URL) == DEFAULT_GROUP and udpm_ttl(URL) == 0
    assert udpm_group("udpm://239.1.2.3?ttl=1") == "239.1.2.3" and udpm_ttl("udpm://239.1.2.3?ttl=1") == 1
    assert udpm_group("udpm://:7667") == DEFAULT_GROUP
    assert udpm_group("memq://") is None


def test_require_local_refuses_a_group_routed_via_the_lan():
    lan = lambda _g: RouteInfo(True, False, "eth0")  # noqa: E731
    with pytest.raises(NotLocalError, match=r"239.255.76.67 routes via eth0, not lo.*ip route replace 239.255.76.67/32 dev lo"):
        require_local(URL, "allegro-ctl", probe=lan)
    require_local(URL, "allegro-ctl", probe=lambda _g: RouteInfo(True, True, "lo"))
    require_local("udpm://239.255.76.67:7667?ttl=1", "allegro-ctl", probe=lan)   # network mode: its own rules
    require_local("memq://", "allegro-ctl", probe=lan)


def test_probe_route_of_loopback_and_of_nonsense():
    assert probe_route("127.0.0.1") == RouteInfo(True, True, "lo")
    assert not probe_route("239.255.76").found


SENDER = r"""
import sys, time, lcm
from allegro_lcm import lcmt_allegro_control
from allegro_protocol import channels
lc = lcm.LCM(sys.argv[1])
m = lcmt_allegro_control()
m.sender, m.command = "lan-attacker", lcmt_allegro_control.COMMAND_ARM
for i in range(int(sys.argv[2])):
    m.utime, m.sequence = time.time_ns() // 1000, i
    lc.publish(channels.CONTROL, m.encode())
    time.sleep(0.005)
"""


def sh(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(args, capture_output=True, text=True, check=check, timeout=60)


@pytest.fixture
def lan():
    """A veth pair: lanveth0 (10.77.0.1) here, lanveth1 (10.77.0.2) in a second network namespace
    with its own multicast route, i.e. a host on the LAN. Yields (pid of that namespace, run-in-it)."""
    # every rig mode gives a network namespace of its own (the guest's, or unshare's) to add it to
    if os.environ.get("ALLEGRO_RIG") not in ("netns", "native", "qemu") or os.geteuid() != 0 or not shutil.which("ip"):
        pytest.skip("needs allegro-rig as root (a private network namespace to add a veth pair to)")
    holder = subprocess.Popen(["unshare", "-n", "sleep", "600"])
    try:
        # until unshare has its own namespace (a fixed pause lost this race in a loaded guest, and
        # the veth went into this namespace instead)
        ours, deadline = os.readlink("/proc/self/ns/net"), time.monotonic() + 120
        while os.readlink(f"/proc/{holder.pid}/ns/net") == ours:
            assert holder.poll() is None and time.monotonic() < deadline, "unshare -n did not start"
            time.sleep(0.02)
        sh("ip", "link", "add", "lanveth0", "type", "veth", "peer", "name", "lanveth1")
        sh("ip", "link", "set", "lanveth1", "netns", str(holder.pid))
        sh("ip", "addr", "add", "10.77.0.1/24", "dev", "lanveth0")
        sh("ip", "link", "set", "lanveth0", "up")

        def inside(*args: str, check: bool = True) -> subprocess.CompletedProcess:
            return sh("nsenter", "-t", str(holder.pid), "-n", *args, check=check)

        inside("ip", "addr", "add", "10.77.0.2/24", "dev", "lanveth1")
        inside("ip", "link", "set", "lanveth1", "up")
        inside("ip", "link", "set", "lo", "up")
        inside("ip", "route", "add", "224.0.0.0/4", "dev", "lanveth1")
        yield holder.pid, inside
    finally:
        sh("ip", "route", "del", f"{DEFAULT_GROUP}/32", check=False)
        sh("ip", "link", "del", "lanveth0", check=False)
        holder.kill()
        holder.wait()


def received_from_lan(pid: int, n: int = 200) -> int:
    """How many of the LAN host's n ARM commands a local-mode receiver (ttl=0, this namespace) got."""

    lc = lcm.LCM(URL)
    got = []
    lc.subscribe(channels.CONTROL, lambda _c, d: got.append(d))
    sender = subprocess.Popen(["nsenter", "-t", str(pid), "-n", sys.executable, "-c", SENDER,
                               "udpm://239.255.76.67:7667?ttl=1", str(n)])
    while sender.poll() is None:
        lc.handle_timeout(50)
    for _ in range(20):
        lc.handle_timeout(50)
    return len(got)


def test_a_lan_host_cannot_reach_a_local_mode_receiver(lan):
    pid, inside = lan
    # the group via lo (allegro-rig's route, what allegro-can-setup sets up): nothing arrives, and
    # the firmware's start-up check passes
    assert probe_route(DEFAULT_GROUP).via_loopback
    assert received_from_lan(pid) == 0
    if FW.is_file():
        assert sh(str(FW), "--check-config", check=False).returncode == 0
    # the group via the LAN (a PC with a default route and no lo route): the same sender gets
    # through to the same receiver - the attack is real - and that is what every program refuses
    sh("ip", "route", "add", f"{DEFAULT_GROUP}/32", "dev", "lanveth0")
    assert probe_route(DEFAULT_GROUP) == RouteInfo(True, False, "lanveth0")
    assert received_from_lan(pid) > 0
    with pytest.raises(NotLocalError, match="routes via lanveth0"):
        require_local(URL, "test")
    if FW.is_file():
        r = sh(str(FW), "--check-config", check=False)
        assert r.returncode == 2 and "routes via lanveth0, not lo" in r.stderr, r.stderr
    ctl = sh(sys.executable, "-m", "allegro_tools.ops.ctl", "--lcm-url", URL, "status", check=False)
    assert ctl.returncode == 2 and "routes via lanveth0" in ctl.stderr, ctl.stderr
