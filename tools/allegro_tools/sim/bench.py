"""`make bench` part of the simulated hand: how fast it runs natively (numbers, not pass/fail).

* device: frames per second through the pure state machine (torque frames + position reports);
* lockstep cycles per second of SimHand + the in-process firmware host (allegro-fw's control
  cycle, reference_host.py), hand alone and holding the apple
  (one cycle = 3 ms of hand time: 3 MuJoCo steps, 4 position + 4 torque frames, ground truth);
  the real-time factor is cycles/s x 3 ms.
"""

from __future__ import annotations

import time

from allegro_protocol import codec

from .device import HandDevice
from .physics import GRAVITY_PRESETS, PhysicsConfig
from .reference_host import FirmwareHost
from .scene import CATALOGUE
from .simulator import SimConfig, SimHand


def bench_device(n: int = 20000) -> float:
    dev = HandDevice()
    counts = [0] * 16
    dev.receive(codec.encode_servo_on(), 0, lambda: counts)
    dev.receive(codec.encode_set_period(3), 0, lambda: counts)
    frames = [codec.encode_torque(f, [10, 20, 30, 40]) for f in range(4)]
    t0 = time.perf_counter()
    for i in range(n):
        for fr in frames:
            dev.receive(fr, i * 3_000_000, lambda: counts)
        dev.poll(i * 3_000_000, lambda: counts)
    return 8 * n / (time.perf_counter() - t0)


def bench_cycles(obj: str | None, cycles: int = 1000, truth: bool = True) -> float:
    sim = SimHand(SimConfig(object=CATALOGUE[obj] if obj else None,
                            physics=PhysicsConfig(gravity_palm_m_per_s2=GRAVITY_PRESETS["palm-down"])))
    host = FirmwareHost(sim)
    host.run(10)
    t0 = time.perf_counter()
    for _ in range(cycles):
        host.cycle()
        if truth:
            sim.ground_truth()
    return cycles / (time.perf_counter() - t0)


def main() -> None:
    print(f"sim device state machine: {bench_device() / 1e3:.0f} k frames/s")
    for obj in (None, "apple"):
        rate = bench_cycles(obj)
        print(f"sim lockstep, {obj or 'hand only'} + firmware host + ground truth: {rate:.0f} cycles/s "
              f"({rate * 0.003:.1f}x real time)")


if __name__ == "__main__":
    main()
