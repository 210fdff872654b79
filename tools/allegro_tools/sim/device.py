"""The Allegro Hand V4 as a CAN device: a pure state machine, no I/O, no physics.

It does what the protocol specification (protocol/allegro_v4_can.md) says the hand does, through
the project's codec (`allegro_protocol`):

* Servo ON / OFF engage / release the motor drivers (status bit S). While the servo is off the
  applied duty is zero and torque frames are ignored (counted); both transitions clear the stored
  duties, so a stale command is never applied after Servo ON.
* Remote frames for information, serial, status, IMU, position and temperature are answered at
  once with the data frame of the same message ID.
* Set Periodic Read (DLC 6 drivers' layout, DLC 8 manual's layout with a status period) starts or
  stops (0) the periodic position / IMU / temperature / status reports; the first report of a
  stream is due one period after the command. Position reports are the four frames 0x20..0x23.
* Set Torque 0x60..0x63 store the four duties of that finger [PWM counts]; what happens when they
  stop coming is `DeviceConfig.torque_timeout_ms`: None keeps the last duty forever (the default:
  the real hand's behaviour is not documented, so the simulator assumes the unsafe one and the
  firmware must not rely on the hand), a number zeroes a finger's duty that many ms after its last
  torque frame.
* Config (0x068) with "store device ID" changes the device ID (kept in memory only).
* Everything else - frames for another device ID, undecodable frames (wrong DLC, extended ID,
  unknown ID, Set Position, ...), hand->host data frames sent by someone else - is ignored and
  counted by reason, as a device would; nothing else changes.

Times are the device's clock [ns]; the caller supplies them (simulated time in lockstep, wall time in
real time), which keeps the machine deterministic and testable.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from allegro_protocol import codec, ids
from allegro_protocol.errors import DecodeError
from allegro_protocol.frame import Frame
from allegro_protocol.messages import (
    STATUS_SERVO_ON,
    Config,
    Request,
    ServoOff,
    ServoOn,
    SetPeriod,
    Torque,
)
from allegro_protocol.scaling import DEFAULT_PWM_PER_NM, check_pwm_per_nm

NUM_JOINTS = ids.NUM_JOINTS
NS_PER_MS = 1_000_000
REPORTS = ("position", "imu", "temperature", "status")

# Names of the ignore counters besides the DecodeError codes (errors.CODES).
IGNORED_OTHER_DEVICE = "other_device"          # addressed to another device ID
IGNORED_DEVICE_TO_HOST = "device_to_host"      # a hand->host data frame (another hand, a loop-back)
IGNORED_TORQUE_SERVO_OFF = "torque_servo_off"  # torque frame while the motor drivers are off


@dataclass(frozen=True)
class DeviceConfig:
    """What the simulated hand says about itself, and its torque-timeout behaviour."""

    device_id: int = 0
    # Information: R1 selects the V4 constants (1200 PWM/Nm) when the hardware version's high byte is 4.
    hardware_version: int = 0x0400
    firmware_version: int = 0x0100
    hand_lr: int = 0                   # 0 = right hand (the only model simulated)
    serial: str = "SIM4R001"           # 8 ASCII chars; drivers print it after "SAH040"
    palm_temperature_c: int = 32
    joint_temperature_c: int = 35
    imu_quat_raw: tuple[int, int, int, int] = (16384, 0, 0, 0)  # W, X, Y, Z; scale not documented
    pwm_per_nm: float = DEFAULT_PWM_PER_NM  # only for converting duties to torques (applied_tau_nm)
    torque_timeout_ms: int | None = None    # None: keep the last torque; n: zero it n ms after the last frame

    def __post_init__(self) -> None:
        ids.check_device_id(self.device_id)
        if not isinstance(self.serial, str) or len(self.serial) > 8 or not all(0x20 <= ord(c) <= 0x7E for c in self.serial):
            raise ValueError(f"serial must be at most 8 printable ASCII characters, got {self.serial!r}")
        check_pwm_per_nm(self.pwm_per_nm)
        if self.torque_timeout_ms is not None and not (isinstance(self.torque_timeout_ms, int) and self.torque_timeout_ms > 0):
            raise ValueError(f"torque_timeout_ms must be None (keep the last torque) or an integer > 0, got {self.torque_timeout_ms!r}")
        for name, v in (("palm_temperature_c", self.palm_temperature_c), ("joint_temperature_c", self.joint_temperature_c)):
            if not (isinstance(v, int) and -128 <= v <= 127):
                raise ValueError(f"{name} must be an int8, got {v!r}")
        # Validate the remaining fields the way the codec will encode them (fail at start-up, not mid-run).
        codec.encode_information(self.hardware_version, self.firmware_version, self.hand_lr, self.palm_temperature_c, 0)
        codec.encode_imu(self.imu_quat_raw)


@dataclass
class DeviceCounters:
    frames_rx: int = 0
    frames_tx: int = 0
    torque_frames: int = 0
    requests: int = 0
    set_period: int = 0
    servo_on: int = 0
    servo_off: int = 0
    config_writes: int = 0
    torque_timeouts: int = 0          # times a finger's duty was zeroed by torque_timeout_ms
    ignored: dict[str, int] = field(default_factory=dict)  # reason -> count

    @property
    def ignored_total(self) -> int:
        return sum(self.ignored.values())


CountsFn = Callable[[], Sequence[int]]  # the 16 encoder counts now (bus order)


class HandDevice:
    """State machine of one Allegro Hand V4 on the bus (see the module docstring)."""

    def __init__(self, cfg: DeviceConfig = DeviceConfig()) -> None:
        self.cfg = cfg
        self.device_id = cfg.device_id
        self.servo_on = False
        self.periods_ms = {r: 0 for r in REPORTS}
        self._due_ns: dict[str, int | None] = {r: None for r in REPORTS}
        self._pwm = [0] * NUM_JOINTS
        self._last_torque_ns: list[int | None] = [None] * ids.NUM_FINGERS
        self._timed_out = [False] * ids.NUM_FINGERS
        self.fault_status_bits = 0       # OR-ed into the status byte (fault injection)
        self.stop_streaming = False      # fault injection: periodic reports suppressed
        self.counters = DeviceCounters()
        # torque frames received per finger since the last position report (lockstep cycle gate)
        self.torque_since_report = [False] * ids.NUM_FINGERS

    # --- queries -------------------------------------------------------------------------------
    @property
    def status_bits(self) -> int:
        return (STATUS_SERVO_ON if self.servo_on else 0) | (self.fault_status_bits & 0x1E)

    @property
    def streaming(self) -> bool:
        return self.periods_ms["position"] > 0 and not self.stop_streaming

    def torque_set_complete(self) -> bool:
        """All four fingers' torque frames arrived since the last position report."""
        return all(self.torque_since_report)

    def applied_pwm(self, now_ns: int) -> list[int]:
        """The 16 duties the motor drivers apply at `now_ns` [PWM counts, bus order]."""
        if not self.servo_on:
            return [0] * NUM_JOINTS
        timeout = self.cfg.torque_timeout_ms
        if timeout is not None:
            for f in range(ids.NUM_FINGERS):
                last = self._last_torque_ns[f]
                if last is not None and not self._timed_out[f] and now_ns - last >= timeout * NS_PER_MS:
                    self._pwm[4 * f:4 * f + 4] = [0, 0, 0, 0]
                    self._timed_out[f] = True
                    self.counters.torque_timeouts += 1
        return list(self._pwm)

    def applied_tau_nm(self, now_ns: int) -> list[float]:
        """applied_pwm as torques [Nm-equivalent] = pwm / pwm_per_nm."""
        k = self.cfg.pwm_per_nm
        return [p / k for p in self.applied_pwm(now_ns)]

    def next_due_ns(self) -> int | None:
        """Earliest time a periodic report is due, None if nothing is reported."""
        due = [t for t in self._due_ns.values() if t is not None]
        return min(due) if due else None

    # --- input ---------------------------------------------------------------------------------
    def _ignore(self, reason: str) -> list[Frame]:
        self.counters.ignored[reason] = self.counters.ignored.get(reason, 0) + 1
        return []

    def count_undecodable(self, code: str) -> None:
        """Count a bus frame the shell could not even turn into a Frame (error / FD frame)."""
        self.counters.frames_rx += 1
        self._ignore(code)

    def receive(self, frame: Frame, now_ns: int, counts: CountsFn) -> list[Frame]:
        """Process one frame from the bus at `now_ns`; returns the immediate replies."""
        self.counters.frames_rx += 1
        try:
            msg = codec.decode(frame)
        except DecodeError as exc:
            return self._ignore(exc.code)
        if msg.device_id != self.device_id:
            return self._ignore(IGNORED_OTHER_DEVICE)
        if isinstance(msg, Request):
            self.counters.requests += 1
            return self._tx(self._report(msg.target, msg.finger, counts))
        if isinstance(msg, Torque):
            f = msg.finger
            self.torque_since_report[f] = True   # the host answered this cycle, applied or not
            if not self.servo_on:
                return self._ignore(IGNORED_TORQUE_SERVO_OFF)
            self._pwm[4 * f:4 * f + 4] = list(msg.pwm)
            self._last_torque_ns[f] = now_ns
            self._timed_out[f] = False
            self.counters.torque_frames += 1
            return []
        if isinstance(msg, ServoOn):
            self.counters.servo_on += 1
            self._set_servo(True)
            return []
        if isinstance(msg, ServoOff):
            self.counters.servo_off += 1
            self._set_servo(False)
            return []
        if isinstance(msg, SetPeriod):
            self.counters.set_period += 1
            periods = {"position": msg.position_ms, "imu": msg.imu_ms, "temperature": msg.temperature_ms,
                       "status": msg.status_ms if msg.status_ms is not None else self.periods_ms["status"]}
            for r, p in periods.items():
                if p != self.periods_ms[r] or self._due_ns[r] is None:
                    self._due_ns[r] = now_ns + p * NS_PER_MS if p > 0 else None
                self.periods_ms[r] = p
            return []
        if isinstance(msg, Config):
            self.counters.config_writes += 1
            if msg.store_device_id:
                self.device_id = msg.new_device_id
            return []
        return self._ignore(IGNORED_DEVICE_TO_HOST)

    def _set_servo(self, on: bool) -> None:
        self.servo_on = on
        self._pwm = [0] * NUM_JOINTS
        self._last_torque_ns = [None] * ids.NUM_FINGERS
        self._timed_out = [False] * ids.NUM_FINGERS

    # --- output --------------------------------------------------------------------------------
    def _tx(self, frames: list[Frame]) -> list[Frame]:
        self.counters.frames_tx += len(frames)
        return frames

    def _report(self, target: str, finger: int | None, counts: CountsFn) -> list[Frame]:
        dev = self.device_id
        cfg = self.cfg
        if target == "position":
            c = counts()
            fingers = range(ids.NUM_FINGERS) if finger is None else (finger,)
            return [codec.encode_position(f, c[4 * f:4 * f + 4], device_id=dev) for f in fingers]
        if target == "temperature":
            fingers = range(ids.NUM_FINGERS) if finger is None else (finger,)
            return [codec.encode_temperature(f, (cfg.joint_temperature_c,) * 4, device_id=dev) for f in fingers]
        if target == "information":
            return [codec.encode_information(cfg.hardware_version, cfg.firmware_version, cfg.hand_lr,
                                             cfg.palm_temperature_c, self.status_bits, device_id=dev)]
        if target == "serial":
            return [codec.encode_serial(cfg.serial, device_id=dev)]
        if target == "status":
            return [codec.encode_status(self.status_bits, device_id=dev)]
        if target == "imu":
            return [codec.encode_imu(cfg.imu_quat_raw, device_id=dev)]
        raise AssertionError(f"unhandled request target {target}")  # pragma: no cover - REQUESTABLE

    def poll(self, now_ns: int, counts: CountsFn) -> list[Frame]:
        """The periodic reports due at or before `now_ns` (each stream at most once per call: a
        late caller gets one report, not a burst, like a device whose timer fired late)."""
        out: list[Frame] = []
        for r in REPORTS:
            due = self._due_ns[r]
            if due is None or due > now_ns:
                continue
            period_ns = self.periods_ms[r] * NS_PER_MS
            while due <= now_ns:
                due += period_ns
            self._due_ns[r] = due
            if self.stop_streaming:
                continue
            out += self._report(r, None, counts)
            if r == "position":
                self.torque_since_report = [False] * ids.NUM_FINGERS
        return self._tx(out)
