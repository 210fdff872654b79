"""Fault injection on the simulated hand's transmit side: a pure, seeded frame filter.

`FaultState` is the whole fault configuration (immutable; a new one replaces the old, so a control
message is idempotent). `FaultInjector` applies it to the frames the device sends:

* `stop_streaming`  - the periodic reports stop (the device keeps answering requests);
* `drop_fraction`   - each outgoing frame is lost with this probability;
* `delay_ms`        - each outgoing frame leaves this much later (device clock);
* `malformed_per_cycle` - after each position report, this many malformed frames (wrong DLC,
  extended ID, unknown message ID) - see MALFORMED;
* `flood_frames_per_ms` - this many junk frames per millisecond (an unknown message ID with the
  highest priority, 0x000, as a babbling node would send);
* `status_bits`     - fault bits OR-ed into the status byte (0x02 F1 temperature fault,
  0x04 F2 throttling, 0x08 F3 communication timeout, 0x10 F4 palm temperature fault).

Random decisions come from the simulator's seeded generator, so a faulty run is repeatable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from allegro_protocol.frame import Frame

# The malformed frames cycled through (cansend notation in the comments).
MALFORMED: tuple[Frame, ...] = (
    Frame(0x080, 7, bytes(7)),                     # 080#00000000000000: position, DLC 7
    Frame(0x00000080, 8, bytes(8), is_extended=True),  # extended ID
    Frame(0x7FC, 8, b"\xde\xad\xbe\xef\x00\x00\x00\x00"),  # msg 0x1FF: unknown
    Frame(0x200, 3, b"\x00\x04\x00"),             # information, DLC 3
    Frame(0x0E0, 5, bytes(5)),                     # temperature, DLC 5
)
FLOOD_FRAME = Frame(0x000, 8, b"\xff" * 8)


@dataclass(frozen=True)
class FaultState:
    stop_streaming: bool = False
    drop_fraction: float = 0.0
    delay_ms: int = 0
    malformed_per_cycle: int = 0
    flood_frames_per_ms: int = 0
    status_bits: int = 0

    def __post_init__(self) -> None:
        if not (isinstance(self.drop_fraction, (int, float)) and math.isfinite(self.drop_fraction)
                and 0.0 <= self.drop_fraction <= 1.0):
            raise ValueError(f"drop_fraction must be in [0, 1], got {self.drop_fraction!r}")
        for name, hi in (("delay_ms", 10_000), ("malformed_per_cycle", 100), ("flood_frames_per_ms", 100)):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= hi):
                raise ValueError(f"{name} must be an integer in 0..{hi}, got {v!r}")
        if not (isinstance(self.status_bits, int) and 0 <= self.status_bits <= 0xFF and not self.status_bits & 0xE1):
            raise ValueError(f"status_bits must use only the fault bits 0x02|0x04|0x08|0x10, got {self.status_bits!r}")

    @property
    def active(self) -> bool:
        return self != FaultState()


@dataclass
class FaultCounters:
    dropped: int = 0
    delayed: int = 0
    malformed_sent: int = 0
    flood_sent: int = 0


class FaultInjector:
    """Applies a FaultState to outgoing frames; returns (release time [ns], frame) pairs."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.state = FaultState()
        self.counters = FaultCounters()
        self._rng = rng
        self._malformed_next = 0

    def filter(self, frames: list[Frame], now_ns: int, position_report: bool) -> list[tuple[int, Frame]]:
        s = self.state
        out: list[tuple[int, Frame]] = []
        release = now_ns + s.delay_ms * 1_000_000
        for f in frames:
            if s.drop_fraction > 0 and self._rng.random() < s.drop_fraction:
                self.counters.dropped += 1
                continue
            if s.delay_ms:
                self.counters.delayed += 1
            out.append((release, f))
        if position_report:
            for _ in range(s.malformed_per_cycle):
                out.append((now_ns, MALFORMED[self._malformed_next % len(MALFORMED)]))
                self._malformed_next += 1
                self.counters.malformed_sent += 1
        return out

    def flood(self, now_ns: int, elapsed_ms: int) -> list[tuple[int, Frame]]:
        """Flood frames for `elapsed_ms` milliseconds of device time."""
        n = self.state.flood_frames_per_ms * elapsed_ms
        self.counters.flood_sent += n
        return [(now_ns, FLOOD_FRAME)] * n
