"""The thin I/O shell around SimHand: python-can bus, LCM, and the two timing modes.

* Real time: the hand's clock follows CLOCK_MONOTONIC, as on hardware. The physics is stepped up to
  the wall clock, frames are handled the moment they arrive (applied from the next physics step).
  If the physics falls more than `OVERRUN_MS` behind, the clock slips (counted as an overrun)
  instead of stepping in a burst: a slow machine gets a slow hand, not a jumping one.
* Lockstep: the hand's clock advances one position period per cycle. After each position report it
  waits until all four torque frames have arrived (then advances at once) or `lockstep_wait_s` of
  wall time has passed (counted; the hand then advances as if the host had missed the cycle, so a
  host that stops sending still sees the configured torque-timeout behaviour). The frames carry no
  cycle number, so torque frames arriving after the wait would be taken as the next cycle's answer
  and leave the loop one cycle late; a host that closes cycles by its own deadline (a stalled
  guest) sends surplus sets that would pile up the same way. So once a set is complete, every frame
  already queued is handled too: the newest torque per finger wins and the lag never accumulates.
  The wait should still be longer than the host normally needs. Without a position
  stream (before Set Periodic Read, or streaming stopped) the clock advances 3 ms per 3 ms of wall
  time, so start-up sequences work unchanged. Results depend only on the frames and their order,
  never on the machine's speed.

Ground truth is published every `truth_period_ms` of hand time, the status every 100 ms.
"""

from __future__ import annotations

import select
import time
from dataclasses import dataclass

import can
from allegro_lcm.lcmt_sim_control import lcmt_sim_control
from allegro_protocol import errors
from allegro_protocol.errors import DecodeError
from allegro_protocol.lcm_untrusted import decode_untrusted
from allegro_protocol.pycan import from_can_message, to_can_message

from . import lcm_messages as lm
from .device import NS_PER_MS
from .simulator import SimHand

OVERRUN_MS = 30
DRAIN_MAX = 64
IDLE_CYCLE_NS = 3 * NS_PER_MS
STATUS_PERIOD_NS = 100 * NS_PER_MS


@dataclass(frozen=True)
class RunnerConfig:
    lockstep: bool = False
    lockstep_wait_s: float = 1.0
    truth_period_ms: int = 3          # 0 = no ground truth
    duration_s: float | None = None   # stop after this much hand time; None = until stopped

    def __post_init__(self) -> None:
        if not (0.0 < self.lockstep_wait_s <= 10.0):
            raise ValueError(f"lockstep_wait_s must be in (0, 10], got {self.lockstep_wait_s}")
        if not (isinstance(self.truth_period_ms, int) and self.truth_period_ms >= 0):
            raise ValueError(f"truth_period_ms must be an integer >= 0, got {self.truth_period_ms!r}")
        if self.duration_s is not None and not self.duration_s > 0:
            raise ValueError(f"duration_s must be > 0, got {self.duration_s}")


class SimRunner:
    """Drives `sim` on `bus` (python-can) with optional LCM `lc` (lcm.LCM)."""

    def __init__(self, sim: SimHand, bus: can.BusABC, lc=None, cfg: RunnerConfig = RunnerConfig()) -> None:
        self.sim, self.bus, self.lc, self.cfg = sim, bus, lc, cfg
        self.stats = {"tx_errors": 0, "lockstep_waits_expired": 0, "lockstep_drained": 0, "realtime_overruns": 0,
                      "control_accepted": 0, "control_rejected": 0}
        # where the wall time goes (lockstep): stepping the physics, waiting for the host's torque
        # set (bus round trip + the firmware's cycle), everything else (LCM, frame handling)
        self.wall_ns = {"physics": 0, "waiting_for_host": 0, "total": 0}
        self.last_control_error = ""
        self._control_seq: dict[str, int] = {}
        self._truth_seq = 0
        self._status_seq = 0
        self._next_truth_ns = 0
        self._next_status_ns = 0
        self._stop = False
        try:
            self._fd = bus.fileno()
        except (NotImplementedError, AttributeError, OSError):
            self._fd = None
        if lc is not None:
            lc.subscribe(lm.CHANNEL_CONTROL, self._on_control)

    def stop(self) -> None:
        """Ask the loop to end (safe from a signal handler)."""
        self._stop = True

    # --- LCM -----------------------------------------------------------------------------------
    def _on_control(self, _channel: str, data: bytes) -> None:
        try:
            msg = decode_untrusted(lcmt_sim_control, data)
            if msg is None:
                raise ValueError(f"{len(data)} bytes on {lm.CHANNEL_CONTROL} that are not an lcmt_sim_control")
            last = self._control_seq.get(msg.sender)
            if last is not None and msg.sequence <= last:
                raise ValueError(f"sequence {msg.sequence} from {msg.sender!r} is not after {last}")
            control = lm.control_from_message(msg)
        except (ValueError, KeyError) as exc:  # lcm-gen raises ValueError on a wrong fingerprint
            self.stats["control_rejected"] += 1
            self.last_control_error = str(exc)
            return
        self._control_seq[msg.sender] = msg.sequence
        self.sim.apply_control(control)
        self.stats["control_accepted"] += 1

    def _publish(self) -> None:
        if self.lc is None:
            return
        now = self.sim.time_ns
        utime = time.time_ns() // 1000
        if self.cfg.truth_period_ms and now >= self._next_truth_ns:
            msg = lm.ground_truth_message(self.sim.ground_truth(), self._truth_seq, utime)
            self.lc.publish(lm.CHANNEL_TRUTH, msg.encode())
            self._truth_seq += 1
            self._next_truth_ns = now + self.cfg.truth_period_ms * NS_PER_MS
        if now >= self._next_status_ns:
            msg = lm.status_message(self.sim, self.stats, self._status_seq, utime, self.cfg.lockstep, self.last_control_error)
            self.lc.publish(lm.CHANNEL_STATUS, msg.encode())
            self._status_seq += 1
            self._next_status_ns = now + STATUS_PERIOD_NS

    def _poll_lcm(self) -> None:
        if self.lc is not None:
            self.lc.handle_timeout(0)

    # --- CAN -----------------------------------------------------------------------------------
    def _send_outgoing(self) -> None:
        for frame in self.sim.take_outgoing():
            try:
                self.bus.send(to_can_message(frame), timeout=0.01)
            except can.CanError:
                self.stats["tx_errors"] += 1

    def _handle(self, message: can.Message) -> None:
        try:
            frame = from_can_message(message)
        except DecodeError:
            # error frames / FD frames never reach the device's decoder; count them as malformed
            self.sim.device.count_undecodable(errors.MALFORMED_FRAME)
            return
        self.sim.handle_frame(frame)
        self._send_outgoing()   # replies leave at once (unless delayed by a fault)

    def _receive_until(self, deadline_mono_ns: int, done=lambda: False) -> None:
        """Handle frames until `deadline_mono_ns` or until `done()`. Frames already waiting are
        handled even when the deadline has passed (a slow machine still hears the host), at most
        DRAIN_MAX of them, so that a flood cannot stop the clock."""
        late = 0
        while not self._stop and not done():
            remaining = (deadline_mono_ns - time.monotonic_ns()) / 1e9
            msg = self.bus.recv(timeout=max(0.0, min(remaining, 0.01)))
            if msg is not None:
                self._handle(msg)
                late += remaining <= 0
                if late % DRAIN_MAX == DRAIN_MAX - 1:
                    self._poll_lcm()
                if late < DRAIN_MAX:
                    continue
            self._poll_lcm()
            if remaining <= 0:
                return

    def _frames_waiting(self) -> bool:
        """Whether the bus has something to read (select on its descriptor). An slcan line's
        recv(timeout=0) still waits its serial timeout (1 ms), once per cycle, when nothing is
        there; buses without a descriptor are simply asked."""
        if self._fd is None:
            return True
        return bool(select.select([self._fd], [], [], 0)[0])

    def _drain_queued(self) -> None:
        """Handle the frames already waiting (at most DRAIN_MAX, so a flood cannot stop the clock):
        late or surplus torque sets are applied now, newest last, instead of a cycle later."""
        for _ in range(DRAIN_MAX):
            if not self._frames_waiting():
                return
            msg = self.bus.recv(timeout=0.0)
            if msg is None:
                return
            self.stats["lockstep_drained"] += 1
            self._handle(msg)

    def _finished(self) -> bool:
        d = self.cfg.duration_s
        return self._stop or (d is not None and self.sim.time_ns >= d * 1e9)

    # --- loops ---------------------------------------------------------------------------------
    def run(self) -> None:
        if self.cfg.lockstep:
            self._run_lockstep()
        else:
            self._run_realtime()

    def _run_realtime(self) -> None:
        sim = self.sim
        origin = time.monotonic_ns() - sim.time_ns
        while not self._finished():
            target = time.monotonic_ns() - origin
            if target - sim.time_ns > OVERRUN_MS * NS_PER_MS:
                self.stats["realtime_overruns"] += 1
                origin = time.monotonic_ns() - sim.time_ns   # slip the clock
                target = sim.time_ns
            while sim.time_ns < target:
                sim.advance_to(sim.time_ns + sim.step_ns)
                self._send_outgoing()
            self._publish()
            self._receive_until(origin + sim.time_ns + sim.step_ns)
            self._send_outgoing()

    def _run_lockstep(self) -> None:
        sim, dev = self.sim, self.sim.device
        wall = self.wall_ns
        t_run = time.monotonic_ns()
        while not self._finished():
            streaming = dev.streaming
            due = sim.next_report_ns() if streaming else None
            target = due if due is not None and due > sim.time_ns else sim.time_ns + IDLE_CYCLE_NS
            t0 = time.monotonic_ns()
            while sim.time_ns < target:
                sim.advance_to(sim.time_ns + sim.step_ns)
                self._send_outgoing()
            start = time.monotonic_ns()
            wall["physics"] += start - t0
            self._publish()
            start = time.monotonic_ns()
            if streaming and dev.streaming:
                self._receive_until(start + int(self.cfg.lockstep_wait_s * 1e9), dev.torque_set_complete)
                wall["waiting_for_host"] += time.monotonic_ns() - start
                if not dev.torque_set_complete() and not self._stop:
                    self.stats["lockstep_waits_expired"] += 1
                self._drain_queued()
            else:
                self._receive_until(start + IDLE_CYCLE_NS)
            self._poll_lcm()
        wall["total"] += time.monotonic_ns() - t_run

    def summary(self) -> dict:
        """Final counters (JSON-ready)."""
        sim, c = self.sim, self.sim.device.counters
        return {"sim_time_s": sim.time_ns / 1e9, "frames_rx": c.frames_rx, "frames_tx": c.frames_tx,
                "torque_frames": c.torque_frames, "requests": c.requests, "ignored": c.ignored_total,
                "ignored_by_reason": dict(c.ignored), "torque_timeouts": c.torque_timeouts,
                "position_cycles": sim.position_cycles, "servo_on": sim.device.servo_on,
                "dropped": sim.dropped, "faults": vars(sim.faults.counters).copy(), **self.stats,
                "wall_s": {k: round(v / 1e9, 3) for k, v in self.wall_ns.items()}}
