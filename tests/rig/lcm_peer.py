"""Other half of test_lcm_cross_process: answer every lcmt_allegro_state on PING_CHANNEL with
the same message, sequence + 1, on PONG_CHANNEL, until terminated.

    python lcm_peer.py LCM_URL PING_CHANNEL PONG_CHANNEL
"""

from __future__ import annotations

import json
import select
import sys

import lcm

from allegro_lcm import lcmt_allegro_state


def main(argv: list[str]) -> int:
    url, ping, pong = argv
    lc = lcm.LCM(url)

    def answer(_channel: str, data: bytes) -> None:
        msg = lcmt_allegro_state.decode(data)  # raises on a wrong fingerprint
        msg.sequence += 1
        lc.publish(pong, msg.encode())

    lc.subscribe(ping, answer).set_queue_capacity(100)
    print(json.dumps({"ready": True}), flush=True)
    while True:
        if select.select([lc.fileno()], [], [], 1.0)[0]:
            lc.handle()


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
