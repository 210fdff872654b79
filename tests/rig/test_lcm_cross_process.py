"""An LCM message published in one process is received in another (udpm in the rig's private
network: the guest, or a fresh namespace with a multicast route on lo)."""

from __future__ import annotations

import select
import time

import lcm
import pytest

from allegro_lcm import lcmt_allegro_state

from .conftest import RECEIVE_TIMEOUT_S, python_helper

pytestmark = pytest.mark.rig


def state(sequence: int) -> lcmt_allegro_state:
    m = lcmt_allegro_state()
    m.utime, m.sequence, m.cycle_mono_utime = 1_797_000_000_000_000, sequence, 42
    m.device_id, m.fw_state, m.status_bits = 2, 3, -1
    m.num_joints = 16
    m.q_rad = [0.1 * j - 0.8 for j in range(16)]
    m.qdot_rad_per_s = [-1.5e-3 * j for j in range(16)]
    m.q_ref_rad = [0.25] * 16
    m.k_q_nm_per_rad = [1.0 + j for j in range(16)]
    m.k_d_nm_s_per_rad = [0.01] * 16
    m.tau_g_nm = [0.0] * 16
    m.tau_cmd_nm = [1e-9 * j for j in range(16)]
    m.pwm_cmd = [-375 + 50 * j for j in range(16)]
    m.temperature_c = [lcmt_allegro_state.TEMPERATURE_UNKNOWN] * 15 + [41]
    m.setpoint_sequence = -1
    return m


def test_state_published_here_is_received_decoded_and_answered_by_another_process(lcm_url, json_process):
    peer = json_process(python_helper("lcm_peer.py", lcm_url, "RIG_PING", "RIG_PONG"), "lcm_peer.py")
    peer.wait_ready()
    lc = lcm.LCM(lcm_url)
    replies: list[bytes] = []
    lc.subscribe("RIG_PONG", lambda _c, data: replies.append(data)).set_queue_capacity(100)
    sent = state(sequence=7)
    # UDP multicast gives no delivery guarantee: publish again each second until the answer
    # comes (normally the first one does); the deadline only bounds a broken rig.
    deadline = time.monotonic() + RECEIVE_TIMEOUT_S
    while not replies:
        assert time.monotonic() < deadline, "no answer from lcm_peer.py on RIG_PONG"
        assert peer.proc.poll() is None, peer.proc.stderr.read().decode()
        lc.publish("RIG_PING", sent.encode())
        if select.select([lc.fileno()], [], [], 1.0)[0]:
            lc.handle()
    got = lcmt_allegro_state.decode(replies[0])
    want = state(sequence=8)
    assert got.encode() == want.encode()
    assert got.q_rad == tuple(sent.q_rad) and got.temperature_c[-1] == 41
