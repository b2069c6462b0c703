"""MAVLink 2 message signing: the mission's key, signing what we send, checking what we get.

The scheme is MAVLink 2's (https://mavlink.io/en/guide/message_signing.html), byte for byte
what pymavlink's ``MAVLink.signing`` does (tests/link/test_signing.py checks both ways): a
signed frame has bit 0 of its incompat flags set (so its CRC covers that bit), and after the
CRC 13 bytes: the link id (1 byte), a 48-bit timestamp in 10 us units since 2015-01-01 00:00
UTC, little-endian, and the first 6 bytes of SHA-256(key + every byte of the frame before
those 6). One key per mission: 32 bytes (docs/signing.md).

The key is a :class:`SigningKey`, whose ``repr`` and ``str`` never show it, and no error
message here names it (CONTRIBUTING.md rule 20). A :class:`Signer` per link signs our frames
with that link's id and a timestamp that never goes back; a :class:`Verifier` per link accepts
a frame only if it is signed with the key, and its timestamp is newer than the last one
accepted on its stream (link id, sysid, compid), or, for a new stream, not older than
``new_stream_window`` behind our own clock (pymavlink's rule: one minute). The signature is
checked before a stream's timestamp is advanced, so a forged frame cannot poison a stream (in
pymavlink it can: ``check_signature`` stores the timestamp first).
"""

from __future__ import annotations

import hashlib
import os
import time
from collections.abc import Callable, Mapping
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.errors import UsageError

#: the environment variable the key may come from (64 hex digits)
KEY_ENV = "GCS_ALLIANCE_SIGNING_KEY"
KEY_BYTES = 32
#: 2015-01-01 00:00:00 UTC, MAVLink signing's epoch, in Unix seconds
EPOCH_UNIX_S = 1420070400
#: timestamp units per second (10 us)
UNITS_PER_S = 100_000
#: a new stream may start this far behind our clock (pymavlink: 6000 * 1000 units, 60 s)
NEW_STREAM_WINDOW = 60 * UNITS_PER_S
SIGNATURE_LEN = 13
IFLAG_SIGNED = 0x01

_sha256 = hashlib.sha256
_crc16: Callable[[bytes], int] = (
    mavlink.mcrf4xx if mavlink.mcrf4xx is not None else (lambda b: int(mavlink.x25crc(b).crc))
)
_CRC_EXTRA: dict[int, bytes] = {
    msg_id: bytes([cls.crc_extra]) for msg_id, cls in mavlink.mavlink_map.items()
}


class SigningKey:
    """A 32-byte MAVLink signing key that never shows itself (``repr``: ``SigningKey(...)``)."""

    __slots__ = ("_secret",)

    def __init__(self, secret: bytes) -> None:
        if len(secret) != KEY_BYTES:
            raise UsageError(f"a signing key is {KEY_BYTES} bytes, this one is {len(secret)}")
        self._secret = bytes(secret)

    @property
    def secret(self) -> bytes:
        return self._secret

    def __repr__(self) -> str:
        return "SigningKey(<32 bytes, hidden>)"

    __str__ = __repr__

    def __eq__(self, other: object) -> bool:
        return isinstance(other, SigningKey) and other._secret == self._secret

    def __hash__(self) -> int:
        return hash(self._secret)

    @classmethod
    def from_hex(cls, text: str, *, source: str) -> SigningKey:
        """64 hex digits (spaces and a ``0x`` prefix allowed); UsageError naming ``source``
        (never the text) if it is not that."""
        t = "".join(text.split())
        if t[:2].lower() == "0x":
            t = t[2:]
        try:
            raw = bytes.fromhex(t)
        except ValueError:
            raise UsageError(f"{source}: not a hex signing key") from None
        if len(raw) != KEY_BYTES:
            raise UsageError(
                f"{source}: a signing key is {KEY_BYTES} bytes ({2 * KEY_BYTES} hex digits)"
            )
        return cls(raw)

    @classmethod
    def from_file(cls, path: Path) -> SigningKey:
        """A key file: exactly 32 raw bytes, or 64 hex digits (with optional whitespace)."""
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise UsageError(f"signing key file {path}: {exc.strerror or 'cannot read'}") from None
        if len(data) == KEY_BYTES:
            return cls(data)
        try:
            text = data.decode("ascii")
        except UnicodeDecodeError:
            raise UsageError(
                f"signing key file {path}: neither {KEY_BYTES} raw bytes nor hex"
            ) from None
        return cls.from_hex(text, source=f"signing key file {path}")

    @classmethod
    def from_env(cls, name: str = KEY_ENV, environ: Mapping[str, str] | None = None) -> SigningKey:
        env = os.environ if environ is None else environ
        if name not in env:
            raise UsageError(f"environment variable {name} is not set")
        return cls.from_hex(env[name], source=f"environment variable {name}")


def load_key(
    file: Path | None = None,
    env: str | None = None,
    environ: Mapping[str, str] | None = None,
) -> SigningKey | None:
    """The key from ``file`` if given, else from the environment variable ``env`` if given,
    else from :data:`KEY_ENV` if that is set, else None (signing off)."""
    if file is not None:
        return SigningKey.from_file(file)
    environ = os.environ if environ is None else environ
    if env is not None:
        return SigningKey.from_env(env, environ)
    if KEY_ENV in environ:
        return SigningKey.from_env(KEY_ENV, environ)
    return None


def timestamp_at(unix_s: float) -> int:
    """The signing timestamp (10 us units since 2015-01-01 UTC) of a Unix time."""
    return int((unix_s - EPOCH_UNIX_S) * UNITS_PER_S)


class Signer:
    """Signs the frames of one link: ``link_id`` (0..255), a timestamp that starts at the
    wall clock (``wall``, Unix seconds) and rises by at least 1 per frame (never back, even if
    the wall clock does)."""

    __slots__ = ("_keyed", "_link_id", "_ts", "_wall")

    def __init__(
        self, key: SigningKey, link_id: int, wall: Callable[[], float] = time.time
    ) -> None:
        # SHA-256 with the key already fed: a copy per frame is cheaper than key + frame
        self._keyed = _sha256(key.secret)
        self._link_id = bytes([link_id & 0xFF])
        self._wall = wall
        self._ts = 0

    @property
    def timestamp(self) -> int:
        """The timestamp of the last frame signed."""
        return self._ts

    def next_timestamp(self) -> int:
        ts = timestamp_at(self._wall())
        last = self._ts
        if ts <= last:
            ts = last + 1
        self._ts = ts
        return ts

    def sign_flagged(self, frame: bytes | bytearray) -> bytes:
        """A frame packed with the signed flag already set (its CRC covers it), signed."""
        head = bytes(frame) + self._link_id + self.next_timestamp().to_bytes(6, "little")
        h = self._keyed.copy()
        h.update(head)
        return head + h.digest()[:6]

    def sign(self, frame: bytes | bytearray) -> bytes:
        """An unsigned MAVLink 2 frame (as pymavlink packs it without signing), signed: the
        flag set, the CRC recomputed, the signature appended."""
        body = bytearray(frame[:-2])
        body[2] |= IFLAG_SIGNED
        msg_id = body[7] | body[8] << 8 | body[9] << 16
        crc = _crc16(bytes(body[1:]) + _CRC_EXTRA[msg_id])
        return self.sign_flagged(bytes(body) + crc.to_bytes(2, "little"))


class Verifier:
    """Checks the signature of incoming frames on one link (any link id inside them).

    :meth:`check` returns :data:`OK`, :data:`UNSIGNED`, :data:`BAD_SIGNATURE` (wrong key or
    tampered) or :data:`REPLAYED` (a timestamp not newer than its stream's last, or a new
    stream too far behind our clock). ``window`` (units) tolerates a stream's frames arriving
    out of order by that much; 0 (the default, pymavlink's rule) refuses any timestamp not
    newer than the last one, so a replayed frame is always refused.
    """

    __slots__ = ("_keyed", "_streams", "_wall", "new_stream_window", "window")

    def __init__(
        self,
        key: SigningKey,
        wall: Callable[[], float] = time.time,
        *,
        window: int = 0,
        new_stream_window: int = NEW_STREAM_WINDOW,
    ) -> None:
        self._keyed = _sha256(key.secret)
        self._wall = wall
        self.window = window
        self.new_stream_window = new_stream_window
        #: (link id, sysid, compid) -> the newest timestamp accepted
        self._streams: dict[tuple[int, int, int], int] = {}

    def check(self, buf: bytes | bytearray) -> int:
        """The verdict on one whole frame (``message._msgbuf``)."""
        if buf[0] != 0xFD or not buf[2] & IFLAG_SIGNED or len(buf) < 12 + SIGNATURE_LEN:
            return UNSIGNED
        h = self._keyed.copy()
        h.update(memoryview(buf)[:-6])
        if h.digest()[:6] != buf[-6:]:
            return BAD_SIGNATURE
        ts = int.from_bytes(buf[-12:-6], "little")
        stream = (buf[-13], buf[5], buf[6])
        last = self._streams.get(stream)
        if last is None:
            if ts + self.new_stream_window < timestamp_at(self._wall()):
                return REPLAYED
        elif ts <= last - self.window or (ts == last):
            return REPLAYED
        if last is None or ts > last:
            self._streams[stream] = ts
        return OK


OK = 0
UNSIGNED = 1
BAD_SIGNATURE = 2
REPLAYED = 3

__all__ = [
    "BAD_SIGNATURE",
    "KEY_BYTES",
    "KEY_ENV",
    "OK",
    "REPLAYED",
    "UNSIGNED",
    "Signer",
    "SigningKey",
    "Verifier",
    "load_key",
    "timestamp_at",
]
