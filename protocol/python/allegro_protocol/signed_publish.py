"""Publishing to allegro-fw, plain or signed (network mode, firmware `auth.required`).

With a signer, a message for a protected channel (setpoints, control commands) goes out in the
authenticated envelope (lcmt_signed_setpoint, see auth.py) on its signed channel instead of the
plain one, signed for that channel's purpose and the signer's hand; every other channel is
published unchanged. The firmware then refuses the plain channels, so a sender that forgot its
key is visible in `allegro-ctl status`.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

from . import channels
from .auth import KeyFileError, Purpose, Signer, check_hand_id, load_key_file

#: plain channel -> (signed channel, purpose): the firmware's auth.signed_*_channel defaults
SIGNED_CHANNELS: Mapping[str, tuple[str, Purpose]] = {
    channels.SETPOINT: (channels.SETPOINT_SIGNED, Purpose.SETPOINT),
    channels.CONTROL: (channels.CONTROL_SIGNED, Purpose.COMMAND),
}
KEY_FILE_ENV = "ALLEGRO_KEY_FILE"
COMMAND_KEY_FILE_ENV = "ALLEGRO_COMMAND_KEY_FILE"
HAND_ID_ENV = "ALLEGRO_HAND_ID"


def signer_from_key_file(path: str | os.PathLike[str], hand_id: str, key_id: int | None = None) -> Signer:
    """A Signer for the one key of a sender's key file (`key_id`, when given, must be its id),
    signing for the hand `hand_id` (the firmware's auth.hand_id).
    KeyFileError when the file is unsafe or malformed, lacks that id, or holds more than one key:
    one key per sender, so that no sender (or operator) can read - and sign with - another's key;
    the firmware's own key file, which holds them all, is not a sender's. ValueError for a bad
    hand id."""
    check_hand_id(hand_id)
    keys = load_key_file(path)
    if len(keys) > 1:
        raise KeyFileError(f"{path}: holds {len(keys)} keys (ids {', '.join(map(str, sorted(keys)))}); a sender's "
                           "key file holds only its own key (`allegro-auth keygen` it alone; the firmware's "
                           "key file lists every sender's)")
    kid = min(keys) if key_id is None else key_id
    if kid not in keys:
        raise KeyFileError(f"{path}: no key with id {kid} (ids: {', '.join(map(str, sorted(keys)))})")
    return Signer(kid, keys[kid], hand_id)


def add_key_arguments(parser: Any, signs: str) -> None:
    """--key-file / --key-id / --hand-id on a sender's command line; `signs` says what gets signed."""
    parser.add_argument("--key-file", default=os.environ.get(KEY_FILE_ENV), metavar="PATH",
                        help=f"sign {signs} with this key file (default: ${KEY_FILE_ENV}): needed when allegro-fw "
                             "runs in network mode (auth.required), where it refuses plain setpoints and commands")
    parser.add_argument("--key-id", type=int, default=None, metavar="N", help="key id in --key-file (default: the lowest)")
    parser.add_argument("--hand-id", default=os.environ.get(HAND_ID_ENV), metavar="ID",
                        help=f"the hand signed for, its allegro-fw auth.hand_id (default: ${HAND_ID_ENV}); needed "
                             "with --key-file: another hand refuses what was signed for this one")


def signer_from_args(args: Any) -> Signer | None:
    """The Signer of parsed add_key_arguments options, None without --key-file. ValueError
    (KeyFileError for the file, also when unreadable) names what is wrong."""
    if not args.key_file:
        return None
    if not args.hand_id:
        raise ValueError(f"--key-file needs --hand-id (or ${HAND_ID_ENV}): the auth.hand_id of the hand signed for")
    try:
        return signer_from_key_file(args.key_file, args.hand_id, args.key_id)
    except OSError as e:
        raise KeyFileError(f"{args.key_file}: {e.strerror or e}") from None


def add_command_key_argument(parser: Any) -> None:
    """--command-key-file for a sender that streams setpoints and also arms the hand itself."""
    parser.add_argument("--command-key-file", default=os.environ.get(COMMAND_KEY_FILE_ENV), metavar="PATH",
                        help=f"sign the commands (arm, hold) with this operator's key file instead of --key-file's "
                             f"(default: ${COMMAND_KEY_FILE_ENV}): in network mode the firmware takes commands only "
                             "from the keys in its auth.command_key_ids and setpoints only from the others")


def command_signer_from_args(args: Any) -> Signer | None:
    """The Signer of --command-key-file (for the hand of --hand-id), None without it."""
    if not getattr(args, "command_key_file", None):
        return None
    if not args.hand_id:
        raise ValueError(f"--command-key-file needs --hand-id (or ${HAND_ID_ENV}): the auth.hand_id of the hand signed for")
    try:
        return signer_from_key_file(args.command_key_file, args.hand_id)
    except OSError as e:
        raise KeyFileError(f"{args.command_key_file}: {e.strerror or e}") from None


class SignedPublisher:
    """`publish(channel, encoded)` as lcm.LCM.publish, signing the protected channels when a signer
    is given. `signed_channels` maps plain -> (signed channel, purpose) (the firmware's [auth] keys).
    `command_signer`, when given, signs the commands instead of `signer` (an operator's key)."""

    def __init__(self, lc: Any, signer: Signer | None,
                 signed_channels: Mapping[str, tuple[str, Purpose]] = SIGNED_CHANNELS,
                 command_signer: Signer | None = None):
        if command_signer is not None and signer is None:
            raise ValueError("a command signer needs a setpoint signer too (network mode signs both)")
        self._lc = lc
        self._signer = signer
        self._command_signer = command_signer
        self._signed = dict(signed_channels)

    @property
    def signing(self) -> bool:
        return self._signer is not None

    def publish(self, channel: str, encoded: bytes) -> None:
        target = self._signed.get(channel) if self._signer is not None else None
        if target is None:
            self._lc.publish(channel, encoded)
        else:
            signed_channel, purpose = target
            signer = self._command_signer if purpose is Purpose.COMMAND and self._command_signer else self._signer
            self._lc.publish(signed_channel, signer.sign(encoded, purpose, signed_channel).to_lcm().encode())
