"""Signed messages for network mode: signer, verifier, key files (envelope version 2).

HMAC-SHA256 (stdlib ``hmac``) over a big-endian header and the LCM-encoded payload (an
``lcmt_allegro_setpoint`` or ``lcmt_allegro_control``), wrapped in ``lcmt_signed_setpoint``. The
header binds a message to its purpose (setpoint / command / state / status, each with its own
tag), the channel it travels on, its payload type's LCM fingerprint and the target hand's id, so
that it fails the MAC anywhere else. The byte layout is specified in ``protocol/auth.md``;
``protocol/vectors/auth.json`` holds the vectors this module and ``firmware/src/auth/setpoint_auth.cc``
(which verifies in ``allegro-fw``) are tested against. The verifier here mirrors the firmware's,
check for check, for the planner, tools and tests.
"""

from __future__ import annotations

import dataclasses
import enum
import errno
import hmac
import os
import re
import stat
import struct
import time
from collections.abc import Callable, Mapping
from pathlib import Path

from allegro_lcm import lcmt_signed_setpoint  # lcm-gen's, committed (protocol/python/allegro_lcm)

from . import channels
from .lcm_constants import names

VERSION = 2                  # lcmt_signed_setpoint.AUTH_VERSION; version 1 is refused
MAC_BYTES = 32
MIN_KEY_BYTES = 32  # RFC 2104: at least the hash output length
MAX_KEY_BYTES = 64  # SHA-256 block size; HMAC would hash longer keys
MAX_KEYS = 8
MAX_PAYLOAD_BYTES = 4096
MAX_HAND_ID_BYTES = 32
MAX_CHANNEL_BYTES = 63       # LCM's own limit on a channel name
DEFAULT_WINDOW_US = 500_000
MAX_WINDOW_US = 10_000_000   # the firmware's kMaxAuthWindowMs: a captured message stays valid this long
_FIELDS = struct.Struct(">BIqq")   # version, key_id, sequence, utime_us
_TAIL = struct.Struct(">QI")       # payload_type, payload_size
_HAND_ID = re.compile(r"[A-Za-z0-9._-]{1,%d}" % MAX_HAND_ID_BYTES)

#: Channel of the signed setpoint envelope (the plain setpoint channel is ALLEGRO_SETPOINT).
SIGNED_SETPOINT_CHANNEL = channels.SETPOINT_SIGNED


class Purpose(enum.Enum):
    """What a message is signed for; the value is its tag in the MAC input (protocol/auth.md)."""

    SETPOINT = "ALLEGRO-AUTH-SETPOINT"
    COMMAND = "ALLEGRO-AUTH-COMMAND"
    STATE = "ALLEGRO-AUTH-STATE"
    STATUS = "ALLEGRO-AUTH-STATUS"


class Verdict(enum.Enum):
    """Outcome of a verification; the names match the firmware's VerdictName() and, upper-cased,
    the VERDICT_* constants of lcmt_signed_setpoint.lcm. A message signed for another purpose,
    channel, payload type or hand is BAD_MAC: the MAC is what carries them."""

    ACCEPTED = "accepted"
    BAD_VERSION = "bad_version"
    UNKNOWN_KEY = "unknown_key"
    PAYLOAD_TOO_LARGE = "payload_too_large"
    STALE = "stale"
    FROM_FUTURE = "from_future"
    REPLAYED = "replayed"
    BAD_MAC = "bad_mac"


class KeyFileError(ValueError):
    """A key file that cannot be used; the message names the line."""


def check_hand_id(hand_id: str) -> str:
    """``hand_id`` if usable (1..32 of [A-Za-z0-9._-], the firmware's auth.hand_id rule), else ValueError."""
    if not isinstance(hand_id, str) or not _HAND_ID.fullmatch(hand_id):
        raise ValueError(f"hand id {hand_id!r} must be 1..{MAX_HAND_ID_BYTES} characters of [A-Za-z0-9._-]")
    return hand_id


@dataclasses.dataclass(frozen=True)
class Binding:
    """What a message is signed for and a verifier accepts: purpose, channel, payload type
    (its LCM fingerprint, the first 8 bytes of every encoding) and the target hand."""

    purpose: Purpose
    channel: str
    hand_id: str
    payload_type: int

    def __post_init__(self) -> None:
        check_hand_id(self.hand_id)
        if not 1 <= len(self.channel.encode("ascii")) <= MAX_CHANNEL_BYTES:
            raise ValueError(f"channel {self.channel!r} must be 1..{MAX_CHANNEL_BYTES} bytes")
        if not 0 <= self.payload_type < 2**64:
            raise ValueError(f"payload_type must be an unsigned 64-bit fingerprint, got {self.payload_type}")

    @classmethod
    def of_type(cls, purpose: Purpose, channel: str, hand_id: str, lcm_type) -> Binding:
        """The binding of an lcm-gen'd type (its fingerprint, as lcm_type._get_packed_fingerprint())."""
        return cls(purpose, channel, hand_id, struct.unpack(">Q", lcm_type._get_packed_fingerprint())[0])


@dataclasses.dataclass(frozen=True)
class SignedMessage:
    """The fields of one ``lcmt_signed_setpoint``."""

    version: int
    key_id: int
    sequence: int
    utime_us: int
    payload: bytes
    mac: bytes

    def to_lcm(self):
        """This message as an ``allegro_lcm.lcmt_signed_setpoint``."""

        msg = lcmt_signed_setpoint()
        msg.version = self.version
        msg.key_id = self.key_id
        msg.sequence = self.sequence
        msg.utime = self.utime_us
        msg.payload_size = len(self.payload)
        msg.payload = self.payload
        msg.hmac = self.mac
        return msg

    @classmethod
    def from_lcm(cls, msg) -> SignedMessage:
        """Fields of a decoded ``lcmt_signed_setpoint``."""
        return cls(msg.version, msg.key_id, msg.sequence, msg.utime, bytes(msg.payload), bytes(msg.hmac))


def _string(text: str) -> bytes:
    raw = text.encode("ascii")
    return bytes([len(raw)]) + raw


def mac_input(binding: Binding, version: int, key_id: int, sequence: int, utime_us: int, payload: bytes) -> bytes:
    """The bytes the MAC covers (protocol/auth.md): tag_len u8 | tag | version u8 | key_id u32 |
    sequence i64 | utime i64 | hand_id_len u8 | hand_id | channel_len u8 | channel |
    payload_type u64 | payload_size u32 | payload, integers big-endian."""
    return (_string(binding.purpose.value) + _FIELDS.pack(version, key_id, sequence, utime_us)
            + _string(binding.hand_id) + _string(binding.channel)
            + _TAIL.pack(binding.payload_type, len(payload)) + payload)


def compute_mac(secret: bytes, binding: Binding, version: int, key_id: int, sequence: int, utime_us: int,
                payload: bytes) -> bytes:
    """HMAC-SHA256 of a message, 32 bytes."""
    return hmac.new(secret, mac_input(binding, version, key_id, sequence, utime_us, payload), "sha256").digest()


def check_secret(secret: bytes, what: str = "secret") -> bytes:
    """Return ``secret`` if its length is usable, else raise ValueError naming the length."""
    if not MIN_KEY_BYTES <= len(secret) <= MAX_KEY_BYTES:
        raise ValueError(f"{what} must be {MIN_KEY_BYTES}..{MAX_KEY_BYTES} bytes, got {len(secret)}")
    return secret


class Signer:
    """Signs payloads for one key id and one target hand, with a strictly increasing sequence.

    The sequence is the signing time in microseconds, or the previous sequence + 1 when that is
    not larger, so that it keeps increasing across sender restarts (the firmware remembers the last
    sequence per key for as long as it runs) and senders sharing a key on one machine stay in
    order, as long as fewer than a million messages are signed per second.
    """

    def __init__(
        self,
        key_id: int,
        secret: bytes,
        hand_id: str,
        *,
        clock_us: Callable[[], int] | None = None,
        start_sequence: int | None = None,
    ) -> None:
        if not 0 <= key_id < 2**32:
            raise ValueError(f"key_id must be an unsigned 32-bit integer, got {key_id}")
        self.key_id = key_id
        self.hand_id = check_hand_id(hand_id)
        self._secret = check_secret(secret)
        self._clock_us = clock_us or (lambda: time.time_ns() // 1000)
        self._next_sequence = self._clock_us() if start_sequence is None else start_sequence

    def sign(self, payload: bytes, purpose: Purpose, channel: str) -> SignedMessage:
        """Envelope for one encoded LCM message to be published on ``channel`` for ``purpose``,
        stamped with the current time; the payload's type is its fingerprint (first 8 bytes)."""
        if len(payload) > MAX_PAYLOAD_BYTES:
            raise ValueError(f"payload is {len(payload)} bytes, at most {MAX_PAYLOAD_BYTES}")
        if len(payload) < 8:
            raise ValueError(f"payload is {len(payload)} bytes: not an LCM encoding (no 8-byte fingerprint)")
        binding = Binding(purpose, channel, self.hand_id, struct.unpack(">Q", payload[:8])[0])
        utime_us = self._clock_us()
        # never below the clock: two senders sharing a key id on one machine then stay in time
        # order for the firmware's per-key replay check instead of one starving the other
        sequence = max(self._next_sequence, utime_us)
        self._next_sequence = sequence + 1
        mac = compute_mac(self._secret, binding, VERSION, self.key_id, sequence, utime_us, payload)
        return SignedMessage(VERSION, self.key_id, sequence, utime_us, bytes(payload), mac)


class Verifier:
    """Mirror of the firmware's allegro::auth::Verifier: same checks in the same order, for the
    messages of one binding (the MAC is computed over the verifier's binding, never the sender's)."""

    def __init__(self, keys: Mapping[int, bytes], binding: Binding, window_us: int = DEFAULT_WINDOW_US) -> None:
        if not 1 <= len(keys) <= MAX_KEYS:
            raise ValueError(f"need 1..{MAX_KEYS} keys, got {len(keys)}")
        if not 0 < window_us <= MAX_WINDOW_US:
            raise ValueError(f"window_us must be in (0, {MAX_WINDOW_US}], got {window_us}")
        self._keys = {k: check_secret(v, f"key {k}") for k, v in keys.items()}
        self.binding = binding
        self.window_us = window_us
        self._last_sequence: dict[int, int] = {}
        self.counts = {v: 0 for v in Verdict}

    def verify(self, msg: SignedMessage, now_us: int) -> Verdict:
        """Verdict for ``msg`` received at ``now_us``; records the sequence only when accepted."""
        verdict = self._decide(msg, now_us)
        self.counts[verdict] += 1
        return verdict

    def _decide(self, msg: SignedMessage, now_us: int) -> Verdict:
        if msg.version != VERSION:
            return Verdict.BAD_VERSION
        secret = self._keys.get(msg.key_id)
        if secret is None:
            return Verdict.UNKNOWN_KEY
        if len(msg.payload) > MAX_PAYLOAD_BYTES:
            return Verdict.PAYLOAD_TOO_LARGE
        if msg.utime_us < now_us - self.window_us:
            return Verdict.STALE
        if msg.utime_us > now_us + self.window_us:
            return Verdict.FROM_FUTURE
        last = self._last_sequence.get(msg.key_id)
        if last is not None and msg.sequence <= last:
            return Verdict.REPLAYED
        expected = compute_mac(secret, self.binding, msg.version, msg.key_id, msg.sequence, msg.utime_us, msg.payload)
        if not hmac.compare_digest(expected, msg.mac):
            return Verdict.BAD_MAC
        self._last_sequence[msg.key_id] = msg.sequence
        return Verdict.ACCEPTED


def rejection_name(code: int) -> str:
    """Name of a numeric reason of lcmt_allegro_status.auth_last_rejection ("bad_mac", "unsigned",
    ...), from the VERDICT_* / REJECT_* constants of the generated lcmt_signed_setpoint."""

    name = names(lcmt_signed_setpoint, "VERDICT_").get(code) or names(lcmt_signed_setpoint, "REJECT_").get(code)
    return name or f"reason {code}"


def parse_key_file(text: str) -> dict[int, bytes]:
    """Keys of a key file: lines ``<key_id> <secret hex>``, ``#`` comments, blank lines ignored.

    Raises KeyFileError naming the line on a malformed line, a bad length, a duplicate id, or
    when the file holds no keys (same rules as the firmware's ParseKeyFile).
    """
    keys: dict[int, bytes] = {}
    for line_no, raw in enumerate(text.split("\n"), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        where = f"key file line {line_no}: "
        parts = line.split(None, 1)
        if len(parts) != 2:
            raise KeyFileError(where + "expected `<key_id> <secret hex>`")
        id_text, hex_text = parts[0], parts[1].strip()
        if not id_text.isdigit() or int(id_text) >= 2**32:
            raise KeyFileError(where + f"key id `{id_text}` is not an unsigned 32-bit integer")
        key_id = int(id_text)
        if len(hex_text) % 2 or not MIN_KEY_BYTES <= len(hex_text) // 2 <= MAX_KEY_BYTES:
            raise KeyFileError(
                where + f"secret must be {2 * MIN_KEY_BYTES}..{2 * MAX_KEY_BYTES} hex digits, got {len(hex_text)}"
            )
        try:
            secret = bytes.fromhex(hex_text)
        except ValueError:
            raise KeyFileError(where + "secret is not hexadecimal") from None
        if key_id in keys:
            raise KeyFileError(where + f"duplicate key id {key_id}")
        keys[key_id] = secret
    if not keys:
        raise KeyFileError("key file holds no keys")
    return keys


def load_key_file(path: str | os.PathLike[str]) -> dict[int, bytes]:
    """Keys of the key file at ``path``, read without trusting the path (the rules of the
    firmware's ReadKeyFile): opened with O_NOFOLLOW, then checked on the open descriptor - a
    regular file, owned by root or this user, writable by nobody else, nothing for others."""
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC | os.O_NONBLOCK | os.O_NOCTTY)
    except OSError as e:
        if e.errno == errno.ELOOP:
            raise KeyFileError(f"{path}: is a symbolic link (refused: name the file itself)") from None
        raise KeyFileError(f"{path}: {e.strerror}") from None
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise KeyFileError(f"{path}: is not a regular file")
    with os.fdopen(fd, "rb") as f:
        mode = stat.S_IMODE(st.st_mode)
        if st.st_uid not in (0, os.geteuid()):
            raise KeyFileError(f"{path}: is owned by uid {st.st_uid}, neither root nor this user")
        if mode & 0o022:
            raise KeyFileError(f"{path}: writable by group or others (mode {mode:04o}); chmod go-w")
        if mode & 0o007:
            raise KeyFileError(f"{path}: readable or writable by others (mode {mode:04o}); chmod 0600 "
                               "(a sender's own key) or 0640 root:allegro (the firmware's)")
        data = f.read(65537)
    if len(data) > 65536:
        raise KeyFileError(f"{path}: is larger than a key file (64 KiB)")
    try:
        return parse_key_file(data.decode("ascii"))
    except UnicodeDecodeError:
        raise KeyFileError(f"{path}: is not an ASCII key file") from None


def format_key_line(key_id: int, secret: bytes) -> str:
    """One key-file line for ``secret``."""
    if not 0 <= key_id < 2**32:
        raise ValueError(f"key id must be an unsigned 32-bit integer, got {key_id}")
    return f"{key_id} {check_secret(secret).hex()}"
