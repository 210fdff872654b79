"""The planner's hand link takes anything on its state and status channels: a packet that is not a
whole message of the channel's type is counted in decode_errors and the link goes on (memq://)."""
from __future__ import annotations

import pytest

pytest.importorskip("allegro_lcm", reason="LCM types not generated; run `make build`")
from allegro_lcm.lcmt_allegro_state import lcmt_allegro_state  # noqa: E402
from allegro_lcm.lcmt_allegro_status import lcmt_allegro_status  # noqa: E402

from allegro_protocol import auth  # noqa: E402
from allegro_protocol.signed_feedback import FeedbackVerifier  # noqa: E402
from allegro_protocol import channels
from allegro_tools.log.sample_messages import make_state, make_status  # noqa: E402
from cdscms.hand_link import CHANNEL_STATE, CHANNEL_STATUS, HandLink  # noqa: E402


def test_hostile_packets_are_counted_and_a_genuine_state_still_arrives(lcm_packets, publish_hostile):
    link = HandLink("memq://", "test")
    sent = publish_hostile(link._lc, {CHANNEL_STATE: lcm_packets(lcmt_allegro_state, make_state(1).encode()),
                                      CHANNEL_STATUS: lcm_packets(lcmt_allegro_status)})
    assert link.decode_errors > sent // 4
    link.poll(0)   # what passed as a state (a mutation that is still a whole message)
    link._lc.publish(CHANNEL_STATE, make_state(7).encode())
    got = link.poll(0)
    assert [s.sequence for s in got] == [7] and got[0].q_rad.shape == (16,)
    link.close()


def test_a_state_without_joints_is_dropped():
    link = HandLink("memq://", "test")
    link._lc.publish(CHANNEL_STATE, make_state(4, n=0).encode())
    assert link.poll(0) == [] and link.decode_errors == 1
    link.close()


def test_with_a_feedback_key_only_signed_state_and_status_are_taken():
    """Network mode with signed feedback: a spoofed plain state or status changes nothing."""
    key, hand = bytes(range(64, 96)), "right-0001"
    link = HandLink("memq://", "test", feedback=FeedbackVerifier({3: key}, hand))
    fw = auth.Signer(3, key, hand)
    link._lc.publish(CHANNEL_STATE, make_state(5).encode())          # spoofed, plain
    link._lc.publish(CHANNEL_STATUS, make_status(5).encode())
    assert link.poll(0) == [] and link.status is None
    link._lc.publish(channels.STATE_SIGNED, fw.sign(make_state(6).encode(), auth.Purpose.STATE,
                                                     channels.STATE_SIGNED).to_lcm().encode())
    link._lc.publish(channels.STATUS_SIGNED, fw.sign(make_status(6).encode(), auth.Purpose.STATUS,
                                                      channels.STATUS_SIGNED).to_lcm().encode())
    forged = auth.Signer(3, bytes(32), hand).sign(make_state(7).encode(), auth.Purpose.STATE, channels.STATE_SIGNED)
    link._lc.publish(channels.STATE_SIGNED, forged.to_lcm().encode())
    assert [s.sequence for s in link.poll(0)] == [6]
    assert link.status is not None and link.decode_errors == 1
    link.close()
