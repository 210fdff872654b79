"""An in-process host for SimHand that holds a joint reference with allegro-fw's own control cycle:
NativeHand over the caller's SimHand (the firmware core through allegro_core_py, CAN frames through
the codec: start-up requests, servo on, the four torque frames of every cycle). The first cycle
arms the firmware at the measured position; from then on every cycle re-sends the reference q_d
with stiffness kq (Nm/rad) as the planner streams its setpoints, so the law is the firmware's
impedance law (tau = k_q (q_d - q) - k_d qdot + tau_g), the only one in the tree. For the
simulator's tests and benchmark."""

from __future__ import annotations

import numpy as np
from allegro_lcm import lcmt_allegro_control

from .firmware_config import FW_MODEL, firmware_config_text
from .native_hand import NativeHand
from .physics import NUM_JOINTS
from .simulator import SimHand


class FirmwareHost:
    def __init__(self, sim: SimHand, kq_nm_per_rad: float = 1.0) -> None:
        gravity = sim.cfg.physics.gravity_palm_m_per_s2
        self.sim = sim
        self.hand = NativeHand.over(sim, firmware_config_text(FW_MODEL, gravity), str(FW_MODEL.parent))
        self.kq_nm_per_rad = kq_nm_per_rad
        self.q_d: np.ndarray | None = None       # reference; the first measurement unless set
        self.positions: list[np.ndarray] = []    # measured q per cycle

    def cycle(self) -> np.ndarray:
        hand = self.hand
        if self.q_d is None:
            hand.send_command(lcmt_allegro_control.COMMAND_ARM)
        else:
            hand.send_setpoint(hand.fw.session, self.q_d, self.kq_nm_per_rad, np.ones(NUM_JOINTS), 1)
        [state] = hand.poll()
        q = state.q_rad
        if self.q_d is None:
            self.q_d = q.copy()
        self.positions.append(q)
        return q

    def run(self, cycles: int) -> np.ndarray:
        for _ in range(cycles):
            self.cycle()
        return np.array(self.positions)
