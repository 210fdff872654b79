"""The LCM shell between `cdscms execute` and allegro-fw (protocol/lcm/lcmt_allegro_*.lcm): state
and status in; setpoints, operator commands and step reports out; and, for the simulated hand
only, the object release of allegro-sim. Nothing here decides anything (execute.py does)."""
from __future__ import annotations

import time
from dataclasses import dataclass

import lcm
import numpy as np
from allegro_lcm.lcmt_allegro_control import lcmt_allegro_control
from allegro_lcm.lcmt_allegro_setpoint import lcmt_allegro_setpoint
from allegro_lcm.lcmt_allegro_state import lcmt_allegro_state
from allegro_lcm.lcmt_allegro_status import lcmt_allegro_status
from allegro_lcm.lcmt_sim_control import lcmt_sim_control
from allegro_protocol import channels
from allegro_protocol.lcm_route import require_local
from allegro_protocol.lcm_untrusted import decode_untrusted
from allegro_protocol.lcm_url import effective_url
from allegro_protocol.signed_publish import SignedPublisher

CHANNEL_STATE = channels.STATE
CHANNEL_STATUS = channels.STATUS
CHANNEL_SETPOINT = channels.SETPOINT
CHANNEL_CONTROL = channels.CONTROL
CHANNEL_STEP = channels.STEP
CHANNEL_SIM_CONTROL = channels.SIM_CONTROL


@dataclass(frozen=True, eq=False)
class HandState:
    """The parts of lcmt_allegro_state that execute uses."""
    sequence: int             # control-cycle counter
    fw_state: int             # lcmt_allegro_status.STATE_*
    q_rad: np.ndarray
    qdot_rad_per_s: np.ndarray
    q_ref_rad: np.ndarray
    setpoint_sequence: int


@dataclass(frozen=True)
class FwStatus:
    state: int
    session: int              # the firmware's arm session (lcmt_allegro_status.session)
    fault_flags: int
    fault_reason: str
    setpoints_rejected: int
    last_reject_reason: str
    setpoint_timeouts: int
    last_reject_code: int = 0   # lcmt_allegro_status.REJECT_*: what programs decide on


def _utime() -> int:
    return int(time.time() * 1e6)


class HandLink:
    """One LCM instance; `poll` handles what has arrived and returns the new state samples."""

    def __init__(self, url: str | None, sender: str, signer=None, feedback=None, command_signer=None):
        """`signer` (allegro_protocol.auth.Signer): sign setpoints and commands for its hand, for a
        firmware in network mode (auth.required); None publishes them plain. `feedback`
        (allegro_protocol.signed_feedback.FeedbackVerifier): read state and status only signed by
        the firmware (auth.feedback_key_id), dropping (and counting in `decode_errors`) what does
        not verify; None reads the plain channels. `command_signer`: an operator's Signer for the
        commands (arm, hold), when the firmware takes commands only from operators' keys."""

        self.url = effective_url(url)
        require_local(self.url, "cdscms execute")   # NotLocalError: the LAN could feed it states
        self._lc = lcm.LCM(self.url)
        self._publisher = SignedPublisher(self._lc, signer, command_signer=command_signer)
        self.sender = sender
        # Strictly increasing across runs too (the firmware rejects repeats): start at the clock.
        self._seq = _utime()
        self._states: list[HandState] = []
        self.status: FwStatus | None = None
        self.decode_errors = 0

        # what arrives is counted and dropped when it is not a whole message of the channel's
        # type: a packet from anyone on the network must not end the run
        def on_state(_ch, data):
            m = decode_untrusted(lcmt_allegro_state, data)
            if m is None or not (m.num_joints == len(m.q_rad) == len(m.qdot_rad_per_s) == len(m.q_ref_rad) > 0):
                self.decode_errors += 1
                return
            self._states.append(HandState(
                m.sequence, m.fw_state, np.asarray(m.q_rad, float), np.asarray(m.qdot_rad_per_s, float),
                np.asarray(m.q_ref_rad, float), m.setpoint_sequence))

        def on_status(_ch, data):
            m = decode_untrusted(lcmt_allegro_status, data)
            if m is None:
                self.decode_errors += 1
                return
            self.status = FwStatus(m.state, m.session, m.fault_flags, m.fault_reason, m.setpoints_rejected,
                                   m.last_reject_reason, m.setpoint_timeouts, m.last_reject_code)

        self.feedback = feedback
        if feedback is None:
            self._subs = [self._lc.subscribe(CHANNEL_STATE, on_state),
                          self._lc.subscribe(CHANNEL_STATUS, on_status)]
        else:
            def signed(plain, handler):
                def on_signed(ch, data):
                    payload = feedback.open(plain, data)
                    if payload is None:
                        self.decode_errors += 1
                        return
                    handler(ch, payload)
                return self._lc.subscribe(feedback.channel(plain), on_signed)
            self._subs = [signed(CHANNEL_STATE, on_state), signed(CHANNEL_STATUS, on_status)]

    def _next_seq(self) -> int:
        self._seq += 1
        return self._seq

    def poll(self, timeout_s: float) -> list[HandState]:
        """Handle every message that arrives within timeout_s (at least the first one)."""
        self._lc.handle_timeout(max(0, int(timeout_s * 1000)))
        while self._lc.handle_timeout(0) > 0:
            pass
        out, self._states = self._states, []
        return out

    def send_setpoint(self, session: int, q_rad, alpha_nm_per_rad: float, gamma, interpolation_cycles: int) -> int:
        """`session`: the arm session this stream was started for (FwStatus.session after arming)."""

        m = lcmt_allegro_setpoint()
        m.utime, m.session, m.sequence, m.sender = _utime(), int(session), self._next_seq(), self.sender
        m.num_joints = len(q_rad)
        m.q_d_rad = [float(x) for x in q_rad]
        m.stiffness_mode = lcmt_allegro_setpoint.STIFFNESS_ALPHA_GAMMA
        m.k_q_nm_per_rad = [0.0] * m.num_joints
        m.alpha_nm_per_rad = float(alpha_nm_per_rad)
        m.gamma = [float(x) for x in gamma]
        m.has_k_d = False                    # firmware: k_d = sqrt(k_q / c_f), paper IV-B
        m.k_d_nm_s_per_rad = [0.0] * m.num_joints
        m.interpolation_cycles = int(interpolation_cycles)
        self._publisher.publish(CHANNEL_SETPOINT, m.encode())
        return m.sequence

    def send_command(self, command: int) -> None:
        m = lcmt_allegro_control()
        m.utime, m.sequence, m.sender, m.command = _utime(), self._next_seq(), self.sender, command
        self._publisher.publish(CHANNEL_CONTROL, m.encode())

    def release_sim_object(self) -> None:
        """allegro-sim only: end the start-up hold of the object (lcmt_sim_control.OBJECT_RELEASE)."""

        m = lcmt_sim_control()
        m.utime, m.sequence, m.sender = _utime(), self._next_seq(), self.sender
        m.object_command = lcmt_sim_control.OBJECT_RELEASE
        m.num_joints = 0
        m.tau_external_nm = []
        self._lc.publish(CHANNEL_SIM_CONTROL, m.encode())

    def publish_report(self, encoded: bytes) -> None:
        self._lc.publish(CHANNEL_STEP, encoded)

    def close(self) -> None:
        for s in self._subs:
            self._lc.unsubscribe(s)
        self._subs = []
