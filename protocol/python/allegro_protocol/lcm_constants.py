"""The named numbers of a generated LCM type (protocol/lcm/*.lcm `const`): states, commands, fault
bits, reject codes. Programs decide on the numbers and print these names; neither is typed again."""
from __future__ import annotations

import functools


@functools.lru_cache(maxsize=None)
def constants(cls: type, prefix: str) -> tuple[tuple[str, int], ...]:
    """(NAME, value) of the PREFIX_* constants of `cls`, the prefix cut off, by value."""
    return tuple(sorted(((k[len(prefix):], int(getattr(cls, k))) for k in dir(cls) if k.startswith(prefix)),
                        key=lambda kv: kv[1]))


def names(cls: type, prefix: str) -> dict[int, str]:
    """value -> lower-case name of the PREFIX_* constants of `cls` (STATE_ARMED -> "armed")."""
    return {value: name.lower() for name, value in constants(cls, prefix)}
