"""Replay: the recorded LCM messages go out again, in order, on the original schedule."""
from __future__ import annotations

import lcm
import pytest
from allegro_protocol import channels
from allegro_tools.log import replay
from allegro_tools.log.load import load_run
from allegro_tools.log.sample_messages import make_state


class FakeClock:
    """A clock that only moves when replay sleeps: the schedule becomes exactly checkable."""

    def __init__(self):
        self.t = 1000.0

    def __call__(self):
        return self.t

    def sleep(self, s):
        assert s >= 0
        self.t += s


def recorded(recorder_factory, n=200):
    r = recorder_factory(experiment="replay", mirrors=True)
    sent = [make_state(i).encode() for i in range(n)]
    for d in sent:
        r.lc.publish(channels.STATE, d)
    r.lc.publish("OTHER", b"12345678xyz")
    r.wait_written(n + 1)
    r.stop()
    return r.rec.path, sent


def capture(lc, channel=".*"):
    got = []
    lc.subscribe(channel, lambda ch, data: got.append((ch, data))).set_queue_capacity(100000)
    return got


def drain(lc):
    while lc.handle_timeout(0) > 0:
        pass


@pytest.mark.parametrize("speed", [1.0, 4.0])
def test_publishes_everything_on_the_recorded_schedule(recorder_factory, speed):
    path, sent = recorded(recorder_factory)
    t = load_run(path, topics=[channels.STATE])[channels.STATE].log_time_ns
    lc = lcm.LCM("memq://")
    got = capture(lc)
    clock, times = FakeClock(), []

    class Timed:  # records when each publish happened on the fake clock
        def publish(self, ch, data):
            times.append(clock())
            lc.publish(ch, data)
    res = replay.replay(path, Timed(), speed=speed, exclude=channels.RECORDER_STATUS, clock=clock,
                        sleep=clock.sleep)
    drain(lc)
    states = [d for ch, d in got if ch == channels.STATE]
    assert states == sent and res.max_late_s == 0.0
    assert ("OTHER", b"12345678xyz") in got
    assert not any(ch.startswith("/viz/") for ch, _ in got)        # mirrors are not LCM
    # message i went out at start + (t_i - t_0) / speed
    t0 = times[0]
    state_times = [tt for (ch, _), tt in zip(got, times) if ch == channels.STATE]
    for tt, ti in zip(state_times, t):
        assert tt - t0 == pytest.approx((ti - t[0]) / 1e9 / speed, abs=1e-9)


def test_channel_filter_and_time_range(recorder_factory):
    path, sent = recorded(recorder_factory)
    lc = lcm.LCM("memq://")
    got = capture(lc)
    res = replay.replay(path, lc, speed=0, channels="ALLEGRO_.*", exclude=channels.RECORDER_STATUS)
    drain(lc)
    assert [d for _c, d in got] == sent and res.published == len(sent)
    got.clear()
    replay.replay(path, lc, speed=0, channels=channels.STATE, start_s=1e9)
    drain(lc)
    assert got == []


def test_due_time():
    assert replay.due_time(3_000_000_000, 1_000_000_000, 10.0, 2.0) == 11.0
    assert replay.due_time(3_000_000_000, 1_000_000_000, 10.0, 0) == 10.0
