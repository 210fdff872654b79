"""Has the hand settled after a commanded step? Judged from the firmware's state stream only
(lcmt_allegro_state, one sample per control cycle) and counted in control cycles, never in wall
time: in the vcan rig the simulated hand runs in lockstep, slower than real time, and a timeout
in seconds would mean a different thing on every machine.

Settled = at least `min_cycles` after the command, the firmware's active reference has reached
the commanded target (its ramp is over) and, over the last `window_cycles` cycles, no joint moved faster than `qdot_tol_rad_per_s` and no
joint's angle spread more than `q_band_rad`. A hand that has not settled after `timeout_cycles`
is reported as timed out (the caller decides; a finger pushing against the object keeps a small
steady error, so settling is about motion, not about reaching q_r)."""
from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from ._validate import GraspInputError, array


class Settle(enum.Enum):
    WAITING = "waiting"
    SETTLED = "settled"
    TIMEOUT = "timeout"


@dataclass(frozen=True)
class SettleConfig:
    window_cycles: int = 20             # 60 ms at 333 Hz of still hand
    qdot_tol_rad_per_s: float = 0.05    # ~3 deg/s: above the filtered encoder quantisation noise
    q_band_rad: float = 2e-3            # ~0.11 deg spread over the window (~22 encoder counts)
    ref_tol_rad: float = 1e-6           # the firmware's reference equals the target (ramp done)
    timeout_cycles: int = 333           # 1 s of hand time
    # Never settled sooner than this after the command: a hand that has not started to move yet
    # is still too. Torques reach the hand a few cycles after they are computed (bus latency; in
    # the emulated rig's lockstep, queued torque frames), while positions report at once.
    min_cycles: int = 30

    def __post_init__(self):
        for name in ("window_cycles", "timeout_cycles", "min_cycles"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise GraspInputError(f"settle.{name}: must be an integer >= 1, got {v!r}")
        for name in ("qdot_tol_rad_per_s", "q_band_rad", "ref_tol_rad"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise GraspInputError(f"settle.{name}: must be a finite number > 0, got {v!r}")
        if self.timeout_cycles < max(self.window_cycles, self.min_cycles):
            raise GraspInputError("settle.timeout_cycles: must be >= window_cycles and min_cycles")


class SettleDetector:
    """Feed one state sample per control cycle with `update`; it answers WAITING until the hand
    is settled or the timeout has passed. Preallocated: no allocation per sample."""

    def __init__(self, q_target_rad, config: SettleConfig = SettleConfig()):
        self.config = config
        self.q_target = array("q_target_rad", q_target_rad, (None,)).copy()
        n = self.q_target.size
        self._q = np.empty((config.window_cycles, n))
        self._still = 0            # consecutive samples with the reference reached and slow joints
        self._first_seq: int | None = None
        self._last_seq: int | None = None
        self.status = Settle.WAITING
        self.cycles = 0            # control cycles since the first sample (sequence numbers)

    def update(self, sequence: int, q_rad, qdot_rad_per_s, q_ref_rad) -> Settle:
        if self.status is not Settle.WAITING:
            return self.status
        if self._last_seq is not None and sequence <= self._last_seq:
            return self.status       # repeated or reordered sample: ignore
        if self._first_seq is None:
            self._first_seq = sequence
        self._last_seq = sequence
        self.cycles = sequence - self._first_seq
        q = np.asarray(q_rad, float)
        qdot = np.asarray(qdot_rad_per_s, float)
        q_ref = np.asarray(q_ref_rad, float)
        c = self.config
        if q.shape != self.q_target.shape or qdot.shape != q.shape or q_ref.shape != q.shape:
            raise GraspInputError(f"state sample: expected {self.q_target.size} joints")
        ok = (np.all(np.isfinite(q)) and np.all(np.isfinite(qdot))
              and float(np.max(np.abs(q_ref - self.q_target))) <= c.ref_tol_rad
              and float(np.max(np.abs(qdot))) <= c.qdot_tol_rad_per_s)
        if ok:
            self._q[self._still % c.window_cycles] = q
            self._still += 1
        else:
            self._still = 0
        if self._still >= c.window_cycles and self.cycles >= c.min_cycles:
            spread = float(np.max(self._q.max(axis=0) - self._q.min(axis=0)))
            if spread <= c.q_band_rad:
                self.status = Settle.SETTLED
                return self.status
        if self.cycles >= c.timeout_cycles:
            self.status = Settle.TIMEOUT
        return self.status

    @property
    def q_settled_rad(self) -> np.ndarray:
        """Mean joint angle over the still window (valid once SETTLED)."""
        n = min(self._still, self.config.window_cycles)
        return self._q[:n].mean(axis=0) if n else np.full_like(self.q_target, np.nan)
