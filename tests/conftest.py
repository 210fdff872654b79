"""Project-wide pytest set-up.

Hypothesis' per-example deadline is a timed assertion: on a shared, loaded 2-core machine (or in
the emulated rig guest) a correct example can take longer than 200 ms, so the deadline is off;
speed is measured by `make bench`, not by tests.
"""
from hypothesis import settings

settings.register_profile("allegro", deadline=None, print_blob=True)
settings.load_profile("allegro")

# The rig's fixtures and its fail-loudly-outside-the-rig hook (tests/rig/conftest.py:
# can_interface, lcm_url, socketcan_bus, json_process, can_probe) for every test directory,
# loaded from that file once here rather than by a loader in each directory.
import importlib.util as _importlib_util  # noqa: E402
from pathlib import Path as _Path  # noqa: E402

_spec = _importlib_util.spec_from_file_location("_allegro_rig_fixtures", _Path(__file__).parent / "rig" / "conftest.py")
_rig = _importlib_util.module_from_spec(_spec)
_spec.loader.exec_module(_rig)

can_interface = _rig.can_interface
lcm_url = _rig.lcm_url
socketcan_bus = _rig.socketcan_bus
json_process = _rig.json_process
can_probe = _rig.can_probe
pytest_runtest_setup = _rig.pytest_runtest_setup


# Packets an attacker could put on an LCM channel of type `cls`, for the receivers' fuzz tests:
# random bytes behind the type's fingerprint, a valid message cut short or with bytes appended,
# and a valid message with an extreme int32 (a length field's worst values) at any offset.
import struct as _struct  # noqa: E402

import pytest as _pytest  # noqa: E402
from hypothesis import strategies as _st  # noqa: E402

_EXTREME_I32 = [-1, 0, 1, 2**31 - 1, -2**31, 0x7fff, 0xffff]


def _packets_of(cls, valid: bytes | None = None):
    good = valid if valid is not None else cls().encode()
    fp = cls._get_packed_fingerprint()

    def overwrite(args):
        at, value, tail = args
        b = bytearray(good + tail)
        at = at % max(len(b) - 3, 1)
        b[at:at + 4] = _struct.pack(">i", value)[:len(b) - at]
        return bytes(b)

    return _st.one_of(
        _st.binary(max_size=600).map(lambda tail: fp + tail),
        _st.integers(0, len(good) - 1).map(lambda n: good[:n]),
        _st.binary(min_size=1, max_size=64).map(lambda tail: good + tail),
        _st.tuples(_st.integers(0, 10_000), _st.sampled_from(_EXTREME_I32), _st.binary(max_size=16)).map(overwrite),
    )


@_pytest.fixture
def lcm_packets():
    """cls (, a valid encoding) -> hypothesis strategy of hostile packets for that type's channel."""
    return _packets_of


def _publish_hostile(lc, strategies: dict, max_examples: int = 300) -> int:
    """Publishes hypothesis-drawn packets {channel: strategy} on `lc` (memq://) and handles them
    at once, so that a receiver's exception fails the example; returns how many were sent."""
    from hypothesis import given, settings

    sent = [0]

    @settings(max_examples=max_examples)
    @given(_st.fixed_dictionaries(strategies))
    def feed(packets):
        for channel, data in packets.items():
            lc.publish(channel, data)
            sent[0] += 1
        while lc.handle_timeout(0) > 0:
            pass

    feed()
    return sent[0]


@_pytest.fixture
def publish_hostile():
    """(lc, {channel: strategy}, max_examples) -> number of packets published and handled."""
    return _publish_hostile
