"""A minimal in-process host for SimHand, speaking only CAN frames through the codec as the firmware
does: R1's start-up sequence, then per position report the four torque frames of a joint PD law
tau = kq (q_d - q) - kd qdot (+ tau_g from the simulator's own model). For tests and benchmarks;
the real controller is the firmware (allegro-fw)."""

from __future__ import annotations

import numpy as np
from allegro_protocol import codec
from allegro_protocol.scaling import RAD_PER_COUNT

from .simulator import SimHand

PERIOD_S = 0.003


class PdHost:
    def __init__(self, sim: SimHand, kq: float = 1.0, kd: float = 0.03, gravity_comp: bool = True) -> None:
        self.sim, self.kq, self.kd, self.gravity_comp = sim, kq, kd, gravity_comp
        self.q_prev: np.ndarray | None = None
        self.q_d: np.ndarray | None = None       # reference; the first measurement unless set
        self.positions: list[np.ndarray] = []    # measured q per cycle
        for f in (codec.encode_servo_off(), codec.encode_request_information(), codec.encode_request_serial(),
                  codec.encode_set_period(3), codec.encode_servo_on()):
            sim.handle_frame(f)
        self.replies = sim.take_outgoing()

    def measure(self) -> np.ndarray:
        q = np.full(16, np.nan)
        for fr in self.sim.take_outgoing():
            m = codec.decode(fr)
            if m.name == "position":
                q[4 * m.finger:4 * m.finger + 4] = np.array(m.counts) * RAD_PER_COUNT
        return q

    def cycle(self) -> np.ndarray:
        sim = self.sim
        sim.advance_to(sim.next_report_ns())
        q = self.measure()
        if np.any(np.isnan(q)):
            raise RuntimeError("a position report is missing")
        if self.q_d is None:
            self.q_d = q.copy()
        qdot = np.zeros(16) if self.q_prev is None else (q - self.q_prev) / PERIOD_S
        self.q_prev = q
        tau = self.kq * (self.q_d - q) - self.kd * qdot
        if self.gravity_comp:
            tau = tau + sim.physics.tau_gravity_nm(q)
        for f in range(4):
            sim.handle_frame(codec.encode_torque_nm(f, tau[4 * f:4 * f + 4]))
        self.positions.append(q)
        return q

    def run(self, cycles: int) -> np.ndarray:
        for _ in range(cycles):
            self.cycle()
        return np.array(self.positions)
