"""The native rig: unshare argv, the namespace set-up script, and (for real) a run in a netns."""

from __future__ import annotations

import os
import subprocess

import pytest

from allegro_tools.rig import native


def test_argv_shape():
    argv = native.netns_argv(["pytest", "-m", "a b"], "vcan0", as_root=True)
    assert argv[:4] == ["unshare", "--net", "--", "/bin/sh"]
    assert argv[-4:] == ["allegro-rig", "pytest", "-m", "a b"]  # $0, then "$@" untouched
    assert native.netns_argv(["x"], None, as_root=False)[:3] == ["unshare", "--net", "--map-root-user"]
    with pytest.raises(ValueError, match="no command"):
        native.netns_argv([], None, True)


def test_setup_script_has_can_only_when_asked():
    with_can, without = native.setup_script("vcan0"), native.setup_script(None)
    assert "ip link add dev vcan0 type vcan" in with_can and "txqueuelen 1000" in with_can
    assert "vcan" not in without
    for text in (with_can, without):
        assert "ip route add 224.0.0.0/4 dev lo" in text and text.endswith('exec "$@"')


def _unshare_works() -> bool:
    argv = ["unshare", "--net"] + ([] if os.geteuid() == 0 else ["--map-root-user"]) + ["true"]
    return subprocess.run(argv, capture_output=True).returncode == 0


@pytest.mark.skipif(not _unshare_works(), reason="this machine forbids network namespaces (unshare --net)")
def test_netns_run_has_lo_and_the_multicast_route_and_keeps_the_status():
    cmd = ["/bin/sh", "-c", "ip -o link show up; ip route show; exit 7"]
    proc = subprocess.run(native.netns_argv(cmd, None, as_root=os.geteuid() == 0),
                          capture_output=True, text=True)
    assert proc.returncode == 7, proc.stderr
    assert "lo:" in proc.stdout and "224.0.0.0/4 dev lo" in proc.stdout
    assert "eth" not in proc.stdout  # a fresh namespace: the host's NICs are not there


def test_kernel_has_can_answers_without_raising():
    assert native.kernel_has_can() in (True, False)
