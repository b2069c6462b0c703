"""MAVLink 2 signing on the mock's side, as ArduPilot does it once a key is set up.

The mock stands apart from the ground station (it may not import ``gcs_alliance.link``), so
this is its own small implementation of the same scheme (https://mavlink.io/en/guide/
message_signing.html), tested against pymavlink's ``MAVLink.signing`` (tests/sitl/
test_signing.py). With a key a vehicle signs every frame it sends (link id 0, a timestamp in
10 us units since 2015-01-01 that never goes back) and refuses every frame that is not
signed with it or whose timestamp is not newer than its stream's last, except the unsigned
types ArduPilot lets through (``UNSIGNED_OK``: RADIO_STATUS and RADIO, the telemetry radio's
own frames; GCS_Signing.cpp ``accept_unsigned_callback``). A HEARTBEAT must be signed too, as
on ArduPilot: an unsigned one does not keep the GCS-loss failsafe away. SETUP_SIGNING sets
the key (all zero with timestamp 0: signing off, as ArduPilot).
"""

from __future__ import annotations

import hashlib
import time
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

KEY_BYTES = 32
EPOCH_UNIX_S = 1420070400
UNITS_PER_S = 100_000
#: unsigned message types a vehicle with a key still accepts (ArduPilot's accept list)
UNSIGNED_OK = frozenset({"RADIO_STATUS", "RADIO"})

_CRC_EXTRA = {i: bytes([c.crc_extra]) for i, c in mavlink.mavlink_map.items()}
_mcrf4xx = getattr(mavlink, "mcrf4xx", None)


def _crc16(data: bytes) -> int:
    if _mcrf4xx is not None:
        return int(_mcrf4xx(data, 0xFFFF))
    return int(mavlink.x25crc(data).crc)


def timestamp_at(unix_s: float) -> int:
    return int((unix_s - EPOCH_UNIX_S) * UNITS_PER_S)


class VehicleSigning:
    """One vehicle's key, its outgoing timestamp and the streams it has accepted."""

    def __init__(
        self,
        key: bytes,
        *,
        link_id: int = 0,
        initial_timestamp: int = 0,
        wall: Callable[[], float] = time.time,
    ) -> None:
        if len(key) != KEY_BYTES:
            raise ValueError(f"a signing key is {KEY_BYTES} bytes")
        self._key = bytes(key)
        self._link_id = bytes([link_id & 0xFF])
        self._wall = wall
        self.timestamp = initial_timestamp
        self._streams: dict[tuple[int, int, int], int] = {}

    def __repr__(self) -> str:
        return "VehicleSigning(<key hidden>)"

    def sign(self, frame: bytes) -> bytes:
        """An unsigned MAVLink 2 frame, signed (flag set, CRC recomputed, signature appended)."""
        if frame[0] != 0xFD:
            return frame  # MAVLink 1 cannot be signed
        body = bytearray(frame[:-2])
        body[2] |= 1
        crc = _crc16(bytes(body[1:]) + _CRC_EXTRA[body[7] | body[8] << 8 | body[9] << 16])
        ts = max(self.timestamp + 1, timestamp_at(self._wall()))
        self.timestamp = ts
        head = bytes(body) + crc.to_bytes(2, "little") + self._link_id + ts.to_bytes(6, "little")
        return head + hashlib.sha256(self._key + head).digest()[:6]

    def verdict(self, msg: Any) -> str | None:
        """None if ``msg`` is accepted, else the counter that refuses it: ``rx_unsigned``,
        ``rx_bad_signature`` or ``rx_replayed``."""
        buf = msg._msgbuf
        if buf[0] != 0xFD or not buf[2] & 1:
            return None if msg.get_type() in UNSIGNED_OK else "rx_unsigned"
        if hashlib.sha256(self._key + bytes(buf[:-6])).digest()[:6] != bytes(buf[-6:]):
            return "rx_bad_signature"
        ts = int.from_bytes(buf[-12:-6], "little")
        stream = (buf[-13], buf[5], buf[6])
        last = self._streams.get(stream)
        if last is not None and ts <= last:
            return "rx_replayed"
        if last is None and ts + 60 * UNITS_PER_S < timestamp_at(self._wall()):
            return "rx_replayed"
        self._streams[stream] = ts
        self.timestamp = max(self.timestamp, ts)
        return None


def from_setup(msg: Any) -> VehicleSigning | None:
    """The signing a SETUP_SIGNING message asks for; None for all zero (signing off)."""
    key = bytes(msg.secret_key)
    if not any(key) and msg.initial_timestamp == 0:
        return None
    return VehicleSigning(key, initial_timestamp=int(msg.initial_timestamp))


def load_key_file(path: str) -> bytes:
    """A key file: 32 raw bytes, or 64 hex digits (whitespace allowed). ValueError naming the
    file, never its content."""
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError as exc:
        raise ValueError(f"signing key file {path}: {exc.strerror or 'cannot read'}") from None
    if len(data) == KEY_BYTES:
        return data
    try:
        text = "".join(data.decode("ascii").split())
        key = bytes.fromhex(text[2:] if text[:2].lower() == "0x" else text)
    except (UnicodeDecodeError, ValueError):
        raise ValueError(f"signing key file {path}: neither 32 raw bytes nor hex") from None
    if len(key) != KEY_BYTES:
        raise ValueError(f"signing key file {path}: a signing key is 32 bytes (64 hex digits)")
    return key
