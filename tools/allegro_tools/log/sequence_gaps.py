"""Sequence-number gap detection: pure bookkeeping over the `sequence` field of recorded messages.

Every project type published periodically carries an int64 `sequence` that goes up by one per
message and per sender (see protocol/lcm/*.lcm). A jump by more than one means messages were lost
somewhere between the sender and the recorder (network, kernel buffer, LCM queue); a step back
means the sender restarted. Both are counted per channel and reported, never fatal. A jump
forward by more than MAX_GAP is not loss (150 days of a 333 Hz stream) but another stream - a
restarted sender, or a packet anyone could have put on the channel - and is counted as a restart,
so that one forged sequence cannot make the loss counters overflow their int64 status fields.
"""
from __future__ import annotations

import dataclasses

import numpy as np

MAX_GAP = 1 << 32   # messages; a larger forward jump is a new stream (see above)


@dataclasses.dataclass
class ChannelGaps:
    last: int | None = None
    gaps: int = 0          # number of forward jumps > 1
    lost: int = 0          # messages missing inside those jumps
    restarts: int = 0      # sequence went backwards or repeated (sender restarted)
    first_gap: tuple[int, int] | None = None  # (expected, got) of the first gap, for the report


class GapTracker:
    """Feed (channel, sequence) in arrival order; read totals and per-channel detail."""

    def __init__(self):
        self.channels: dict[str, ChannelGaps] = {}
        self.gaps = 0
        self.lost = 0

    def observe(self, channel: str, sequence: int) -> int:
        """Record one message; return how many messages are missing right before it (0 normally)."""
        c = self.channels.get(channel)
        if c is None:
            c = self.channels[channel] = ChannelGaps()
        missing = 0
        if c.last is not None:
            if c.last + 1 < sequence <= c.last + MAX_GAP:
                missing = sequence - c.last - 1
                c.gaps += 1
                c.lost += missing
                self.gaps += 1
                self.lost += missing
                if c.first_gap is None:
                    c.first_gap = (c.last + 1, sequence)
            elif sequence <= c.last or sequence > c.last + MAX_GAP:
                c.restarts += 1
        c.last = sequence
        return missing

    def summary(self) -> dict:
        return {ch: {"gaps": c.gaps, "lost": c.lost, "restarts": c.restarts}
                for ch, c in sorted(self.channels.items())}


def gaps_of(sequence) -> tuple[int, int, int]:
    """(gaps, lost, restarts) of a whole sequence array in arrival order (vectorised `observe`)."""
    s = np.asarray(sequence, dtype=np.int64)
    if s.size < 2:
        return 0, 0, 0
    # int64 differences are exact unless the values span more than int64 (a forged sequence)
    exact = int(s.max()) - int(s.min()) <= np.iinfo(np.int64).max
    d = np.diff(s) if exact else np.diff(s.astype(object))
    fwd = (d > 1) & (d <= MAX_GAP)
    return int(fwd.sum()), int((d[fwd] - 1).sum()), int(((d <= 0) | (d > MAX_GAP)).sum())