"""Which LCM URL a program of the project opens: one precedence for all of them.

1. the program's `--lcm-url` flag;
2. `LCM_DEFAULT_URL`, LCM's own environment variable (what liblcm, lcm-spy and lcm-logger read);
3. (allegro-fw only) `lcm.url` of its configuration file;
4. DEFAULT_URL, LCM's default group with ttl=0: the messages never leave the machine.

The firmware applies the same order in C++ (firmware/src/shell/lcm_url.h).
"""
from __future__ import annotations

import os
from collections.abc import Mapping

ENV = "LCM_DEFAULT_URL"
DEFAULT_URL = "udpm://239.255.76.67:7667?ttl=0"


def effective_url(flag: str | None = None, environ: Mapping[str, str] | None = None) -> str:
    """`flag` if given, else $LCM_DEFAULT_URL if set and not empty, else DEFAULT_URL."""
    if flag:
        return flag
    env = (os.environ if environ is None else environ).get(ENV, "")
    return env or DEFAULT_URL
