"""Verifying allegro-fw's signed state and status (network mode with `auth.feedback_key_id`).

The firmware then publishes every ALLEGRO_STATE and ALLEGRO_STATUS a second time in the signed
envelope (auth.py, protocol/auth.md) on ALLEGRO_STATE_SIGNED / ALLEGRO_STATUS_SIGNED, signed with
its own key for the purposes state and status and its hand. A receiver given that key (the
planner, allegro-ctl) reads only those and takes a message only when it verifies: a host on the
network can still publish on the plain channels, but no longer feed it states.
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping
from typing import Any

from allegro_lcm import lcmt_allegro_state, lcmt_allegro_status, lcmt_signed_setpoint  # lcm-gen's, committed

from . import channels
from .auth import (DEFAULT_WINDOW_US, MAX_WINDOW_US, Binding, KeyFileError, Purpose, SignedMessage, Verdict, Verifier,
                   load_key_file)
from .lcm_untrusted import decode_untrusted

#: plain channel -> (signed channel, purpose): the firmware's auth.signed_state/status_channel defaults
SIGNED_FEEDBACK: Mapping[str, tuple[str, Purpose]] = {
    channels.STATE: (channels.STATE_SIGNED, Purpose.STATE),
    channels.STATUS: (channels.STATUS_SIGNED, Purpose.STATUS),
}
FEEDBACK_KEY_FILE_ENV = "ALLEGRO_FEEDBACK_KEY_FILE"


class FeedbackVerifier:
    """Opens the signed envelopes of the firmware's feedback: one verifier (own replay state) per
    channel, bound to the channel, its purpose, the payload's LCM type and the hand."""

    def __init__(self, keys: Mapping[int, bytes], hand_id: str, *, window_us: int = DEFAULT_WINDOW_US) -> None:
        types = {channels.STATE: lcmt_allegro_state, channels.STATUS: lcmt_allegro_status}
        self._verifiers = {plain: Verifier(keys, Binding.of_type(purpose, signed, hand_id, types[plain]), window_us)
                           for plain, (signed, purpose) in SIGNED_FEEDBACK.items()}
        self.rejected: dict[str, int] = {}   # reason name -> count ("malformed" for no envelope)

    def channel(self, plain: str) -> str:
        """The signed channel to read instead of `plain`."""
        return SIGNED_FEEDBACK[plain][0]

    def open(self, plain: str, data: bytes, now_us: int | None = None) -> bytes | None:
        """The payload of an envelope received on `plain`'s signed channel, or None (counted in
        `rejected` by reason) when it is no envelope or does not verify."""

        env = decode_untrusted(lcmt_signed_setpoint, data)
        if env is None or env.payload_size != len(env.payload):
            self.rejected["malformed"] = self.rejected.get("malformed", 0) + 1
            return None
        msg = SignedMessage.from_lcm(env)
        verdict = self._verifiers[plain].verify(msg, time.time_ns() // 1000 if now_us is None else now_us)
        if verdict is not Verdict.ACCEPTED:
            self.rejected[verdict.value] = self.rejected.get(verdict.value, 0) + 1
            return None
        return msg.payload


def add_feedback_arguments(parser: Any) -> None:
    """--feedback-key-file on a receiver's command line (the hand id is add_key_arguments' --hand-id)."""
    parser.add_argument("--feedback-key-file", default=os.environ.get(FEEDBACK_KEY_FILE_ENV), metavar="PATH",
                        help=f"read allegro-fw's state and status only signed, verified with the firmware's key in "
                             f"this file (its auth.feedback_key_id line; default: ${FEEDBACK_KEY_FILE_ENV})")
    parser.add_argument("--feedback-window-ms", type=int, default=DEFAULT_WINDOW_US // 1000, metavar="MS",
                        help="accepted age of a signed state or status, as the firmware's auth.window_ms "
                             f"(default %(default)s, at most {MAX_WINDOW_US // 1000})")


def feedback_from_args(args: Any) -> FeedbackVerifier | None:
    """The FeedbackVerifier of parsed options, None without --feedback-key-file. ValueError
    (KeyFileError for the file) names what is wrong."""
    if not args.feedback_key_file:
        return None
    if not getattr(args, "hand_id", None):
        raise ValueError("--feedback-key-file needs --hand-id (or $ALLEGRO_HAND_ID): the auth.hand_id of the hand")
    try:
        keys = load_key_file(args.feedback_key_file)
    except OSError as e:
        raise KeyFileError(f"{args.feedback_key_file}: {e.strerror or e}") from None
    if len(keys) != 1:
        raise KeyFileError(f"{args.feedback_key_file}: holds {len(keys)} keys; it holds the firmware's key alone")
    return FeedbackVerifier(keys, args.hand_id, window_us=args.feedback_window_ms * 1000)
