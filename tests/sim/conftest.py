"""Helpers for the simulated-hand tests: an in-process host that talks to SimHand through the codec."""

from __future__ import annotations

import numpy as np
import pytest
from allegro_protocol import codec
from allegro_protocol.scaling import RAD_PER_COUNT


class PdHost:
    """A minimal joint PD host in lockstep with a SimHand, speaking only CAN frames (as the firmware
    does): start-up sequence, then per position report tau = kq (q_d - q) - kd qdot + tau_g."""

    def __init__(self, sim, kq=1.0, kd=0.03, gravity_comp=True):
        self.sim, self.kq, self.kd, self.gravity_comp = sim, kq, kd, gravity_comp
        self.q_prev = None
        self.q_d = None
        self.positions = []   # measured q per cycle
        for f in (codec.encode_servo_off(), codec.encode_request_information(), codec.encode_request_serial(),
                  codec.encode_set_period(3), codec.encode_servo_on()):
            sim.handle_frame(f)
        self.replies = sim.take_outgoing()

    def measure(self):
        q = np.full(16, np.nan)
        for fr in self.sim.take_outgoing():
            m = codec.decode(fr)
            if m.name == "position":
                q[4 * m.finger:4 * m.finger + 4] = np.array(m.counts) * RAD_PER_COUNT
        return q

    def cycle(self):
        sim = self.sim
        sim.advance_to(sim.next_report_ns())
        q = self.measure()
        assert not np.any(np.isnan(q)), "a position report is missing"
        if self.q_d is None:
            self.q_d = q.copy()
        qdot = np.zeros(16) if self.q_prev is None else (q - self.q_prev) / 0.003
        self.q_prev = q
        tau = self.kq * (self.q_d - q) - self.kd * qdot
        if self.gravity_comp:
            tau = tau + sim.physics.tau_gravity_nm(q)
        for f in range(4):
            sim.handle_frame(codec.encode_torque_nm(f, tau[4 * f:4 * f + 4]))
        self.positions.append(q)
        return q

    def run(self, cycles):
        for _ in range(cycles):
            self.cycle()
        return np.array(self.positions)


@pytest.fixture
def pd_host():
    return PdHost
