"""MAVLink 2 encoding and decoding with pymavlink's ``ardupilotmega`` dialect (CONTRIBUTING.md rule
2).

pymavlink only turns bytes into message objects and back here; sockets are ours
(:mod:`gcs_alliance.link.transports`). A :class:`FrameParser` is one pymavlink parser with
robust parsing on, so a bad CRC or a run of garbage bytes comes out as a ``BAD_DATA`` message
(counted as malformed) instead of an exception that would lose the rest of the datagram. Each
byte stream needs its own parser: one per link, and one per peer address on a listening UDP
link, because pymavlink parsers keep partial frames between calls.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.link.messages import OutMessage

MAVLinkMessage = Any  # pymavlink's message classes are untyped for mypy (ignore_missing_imports)

BAD_DATA_TYPE = "BAD_DATA"
BadData: type = mavlink.MAVLink_bad_data
UnknownMessage: type = mavlink.MAVLink_unknown

#: message name ("HEARTBEAT") -> pymavlink class
MESSAGE_CLASSES: dict[str, type] = {cls.msgname: cls for cls in mavlink.mavlink_map.values()}
#: message name -> MAVLink message id
MESSAGE_IDS: dict[str, int] = {cls.msgname: msg_id for msg_id, cls in mavlink.mavlink_map.items()}


def message_id(name: str) -> int:
    """The MAVLink id of a message name (``"LOCAL_POSITION_NED"`` -> 32)."""
    try:
        return MESSAGE_IDS[name]
    except KeyError:
        raise ValueError(f"unknown MAVLink message {name!r}") from None


def command_name(command: int) -> str:
    """``400`` -> ``"MAV_CMD_COMPONENT_ARM_DISARM"`` (or ``"MAV_CMD_<n>"`` if unknown)."""
    entry = mavlink.enums["MAV_CMD"].get(command)
    return entry.name if entry is not None else f"MAV_CMD_{command}"


def result_name(result: int) -> str:
    """``4`` -> ``"MAV_RESULT_FAILED"`` (or ``"MAV_RESULT_<n>"`` if unknown)."""
    entry = mavlink.enums["MAV_RESULT"].get(result)
    return entry.name if entry is not None else f"MAV_RESULT_{result}"


_MAVError: type[Exception] = mavlink.MAVError
#: MAVLink's CRC-16 (pymavlink's: the C ``fastcrc`` when installed)
_crc16: Callable[[bytes], int] = (
    mavlink.mcrf4xx if mavlink.mcrf4xx is not None else (lambda b: int(mavlink.x25crc(b).crc))
)
_Header: type = mavlink.MAVLink_header


def _simple(cls: Any) -> bool:
    """A message without arrays or strings: pymavlink's decode is unpack, reorder, construct."""
    fmt = cls.unpacker.format
    return all(n == 1 for n in cls.lengths) and "c" not in fmt and "s" not in fmt


#: msgid -> (class, unpack, payload size, wire-to-field order, CRC extra byte) of the simple
#: messages (178 of 301 in ardupilotmega, among them every telemetry type the loop reads)
_SIMPLE: dict[int, tuple[Any, Any, int, tuple[int, ...], bytes]] = {
    msg_id: (cls, cls.unpacker.unpack, cls.unpacker.size, tuple(cls.orders), bytes([cls.crc_extra]))
    for msg_id, cls in mavlink.mavlink_map.items()
    if _simple(cls)
}


def _decode_simple(data: bytes, spec: tuple[Any, Any, int, tuple[int, ...], bytes]) -> Any:
    """pymavlink's ``decode`` (without a key) of one MAVLink 2 frame of a simple message,
    without its generic bookkeeping (same CRC check, zero padding, field order and attributes:
    the test compares every attribute); None if the CRC is wrong (pymavlink then says why)."""
    cls, unpack, size, order, extra = spec
    end = -15 if data[2] else -2  # a signed frame: 13 signature bytes after the CRC
    crc = data[end] | data[end + 1] << 8
    if _crc16(data[1:end] + extra) != crc:
        return None
    mlen = data[1]
    body = data[10:end]
    if mlen < size:
        body += bytes(size - mlen)
    t = unpack(body[:size])
    m = cls(*[t[i] for i in order])
    buf = bytearray(data)
    m._msgbuf = buf
    m._payload = buf[6:end]  # sic: pymavlink's slice for MAVLink 2 too
    m._crc = crc
    m._header = _Header(cls.id, 0, data[3], mlen, data[4], data[5], data[6])
    return m


class FrameParser:
    """One pymavlink parser for one byte stream.

    :meth:`parse` returns ``None`` or a list of messages, ``BAD_DATA`` ones included. Fast
    path: a datagram that is exactly one whole MAVLink 2 (or 1) frame, with nothing pending in
    the parser, goes straight to pymavlink's ``decode`` (the same header, CRC and payload
    checks), skipping ``parse_buffer``'s byte-buffer bookkeeping; anything else (several
    frames, a partial frame, garbage) takes ``parse_buffer``. ``fast=False`` turns the fast
    path off (the benchmark compares both). A MAVLink 2 frame (signed or not: the signature is
    checked by the link's :class:`~gcs_alliance.link.signing.Verifier`) of a message without
    arrays or strings (every telemetry type the control loop reads) is decoded by
    :func:`_decode_simple`, pymavlink's decode without its generic steps (~2x faster; the same
    message object, attribute for attribute); a bad CRC still goes to pymavlink's ``decode``.
    """

    __slots__ = ("_decode", "_mav", "_parse_buffer", "parse")

    def __init__(self, fast: bool = True) -> None:
        self._mav = mavlink.MAVLink(None)
        self._mav.robust_parsing = True
        self._decode = self._mav.decode
        self._parse_buffer = self._mav.parse_buffer
        self.parse = self._parse_fast if fast else self._parse_buffer

    def _parse_fast(self, data: bytes) -> list[MAVLinkMessage] | None:
        n = len(data)
        if n > 11:
            magic = data[0]
            mav = self._mav
            if (
                magic == 0xFD
                and data[2] < 2  # incompat flags: none, or signed
                and n == data[1] + (25 if data[2] else 12)
                and len(mav.buf) == mav.buf_index
            ) or (magic == 0xFE and n == data[1] + 8 and len(mav.buf) == mav.buf_index):
                if magic == 0xFD:
                    spec = _SIMPLE.get(data[7] | data[8] << 8 | data[9] << 16)
                    if spec is not None:
                        m = _decode_simple(data, spec)
                        if m is not None:
                            return [m]
                try:
                    return [self._decode(bytearray(data))]
                except _MAVError as exc:
                    return [BadData(data, str(exc))]
        result: list[MAVLinkMessage] | None = self._parse_buffer(data)
        return result


def is_malformed(message: MAVLinkMessage) -> bool:
    return type(message) is BadData


def decode_all(data: bytes) -> list[MAVLinkMessage]:
    """Every well-formed message of a byte string (tests, tlog reading)."""
    return [m for m in FrameParser().parse(data) or () if not is_malformed(m)]


class Encoder:
    """Packs :class:`OutMessage` values into frames as one MAVLink system/component, with
    its own sequence number (one encoder per link, so each link's seq counts its frames)."""

    __slots__ = ("_mav",)

    def __init__(self, sysid: int, compid: int) -> None:
        self._mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)

    @property
    def seq(self) -> int:
        return int(self._mav.seq)

    def encode(self, message: OutMessage) -> bytes:
        try:
            cls = MESSAGE_CLASSES[message.name]
        except KeyError:
            raise ValueError(f"unknown MAVLink message {message.name!r}") from None
        return self.pack(cls(**dict(message.fields)))

    def pack(self, msg: MAVLinkMessage) -> bytes:
        """Pack a pymavlink message object and advance the sequence number."""
        mav = self._mav
        frame: bytes = msg.pack(mav)
        mav.seq = (mav.seq + 1) & 0xFF
        return frame

    def take_seq(self) -> int:
        """The sequence number of the next frame, and advance it (a frame packed elsewhere,
        by :func:`pack_setpoints`, goes out with it)."""
        mav = self._mav
        seq = int(mav.seq)
        mav.seq = (seq + 1) & 0xFF
        return seq

    @property
    def identity(self) -> tuple[int, int]:
        """(sysid, compid) the frames are sent as."""
        return int(self._mav.srcSystem), int(self._mav.srcComponent)


# --- SET_POSITION_TARGET_LOCAL_NED for a whole fleet in one go -----------------------------------

_SPT = mavlink.MAVLink_set_position_target_local_ned_message
#: the payload in wire order (fields sorted by size, as pymavlink's ``unpacker``: <IfffffffffffHBBB)
SETPOINT_PAYLOAD = np.dtype(
    [("time_boot_ms", "<u4")]
    + [(f, "<f4") for f in _SPT.ordered_fieldnames[1:12]]
    + [("type_mask", "<u2"), ("target_system", "u1"), ("target_component", "u1"),
       ("coordinate_frame", "u1")]
)  # fmt: skip
SETPOINT_FLOATS: tuple[str, ...] = tuple(_SPT.ordered_fieldnames[1:12])  # x .. yaw_rate
assert SETPOINT_PAYLOAD.itemsize == _SPT.unpacker.size == 53
_HEADER = 10  # MAVLink 2: magic, len, incompat, compat, seq, sysid, compid, msgid (3 bytes)
_CRC_EXTRA = bytes([_SPT.crc_extra])


#: The float fields of SET_POSITION_TARGET_LOCAL_NED in wire order: the columns of
#: :func:`pack_setpoints`'s ``values``.
SETPOINT_FIELDS = ("x", "y", "z", "vx", "vy", "vz", "afx", "afy", "afz", "yaw", "yaw_rate")


def setpoint_values(n: int, **columns: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """The (n, 11) ``values`` of :func:`pack_setpoints` from columns given by field name
    (:data:`SETPOINT_FIELDS`: ``vx=..., vz=...``, each (n,) or a scalar); the rest are 0."""
    out = np.zeros((n, len(SETPOINT_FIELDS)))
    for name, col in columns.items():
        if name not in SETPOINT_FIELDS:
            raise ValueError(f"no setpoint field {name!r}; fields: {', '.join(SETPOINT_FIELDS)}")
        out[:, SETPOINT_FIELDS.index(name)] = col
    return out


# type_mask bit of each column of ``values`` (x, y, z, vx, vy, vz, afx, afy, afz, yaw,
# yaw_rate; bit 9 is the force flag)
_SETPOINT_BITS = np.array([1 << b for b in (0, 1, 2, 3, 4, 5, 6, 7, 8, 10, 11)])


def setpoint_finite(values: npt.ArrayLike, type_mask: int) -> npt.NDArray[np.bool_]:
    """(n,) True where every field of ``values`` (n, 11) that ``type_mask`` uses is finite."""
    vals = np.asarray(values, dtype=np.float64)
    used = (_SETPOINT_BITS & type_mask) == 0
    return np.asarray(np.isfinite(vals[:, used]).all(axis=1))


def pack_setpoints(
    seq: npt.ArrayLike,
    src: tuple[int, int],
    target_system: npt.ArrayLike,
    target_component: npt.ArrayLike,
    time_boot_ms: int,
    values: npt.ArrayLike,
    type_mask: int,
    frame: int,
    incompat_flags: int = 0,
) -> list[bytes | None]:
    """MAVLink 2 frames of SET_POSITION_TARGET_LOCAL_NED for n vehicles at once, byte for byte
    what pymavlink's (unsigned, as our :class:`Encoder`) encoder makes of the same fields
    (tests/link/test_setpoint_batch.py checks it).

    ``seq`` (n,) each frame's sequence number; ``src`` our (sysid, compid); ``target_system``,
    ``target_component`` (n,); ``values`` (n, 11) float: x, y, z, vx, vy, vz, afx, afy, afz,
    yaw, yaw_rate (packed as float32, as pymavlink does). The payloads are built as one numpy
    record array, the trailing zero bytes stripped per frame (MAVLink 2), the CRC (with the
    message's CRC extra) computed per frame. A frame pymavlink would refuse to pack (a finite
    value too large for a float32) is ``None``, and so is one with a non-finite value in a field
    the mask does not ignore (NaN and inf never reach a vehicle; :func:`setpoint_finite`);
    fields out of their integer range: ValueError.
    ``incompat_flags`` 1 marks the frames signed (the CRC covers the flag;
    :meth:`gcs_alliance.link.signing.Signer.sign_flagged` appends the signature).
    """
    vals = np.asarray(values, dtype=np.float64)
    n = vals.shape[0]
    if vals.shape != (n, 11):
        raise ValueError(f"values must be (n, 11), got {vals.shape}")
    ints = {
        "seq": np.asarray(seq), "target_system": np.asarray(target_system),
        "target_component": np.asarray(target_component),
    }  # fmt: skip
    for name, col in ints.items():
        if col.shape != (n,) or (n and (col.min() < 0 or col.max() > 255)):
            raise ValueError(f"{name} must be (n,) of 0..255")
    if not (0 <= type_mask <= 0xFFFF and 0 <= frame <= 255):
        raise ValueError("type_mask must be 0..65535 and frame 0..255")
    payload = np.zeros(n, dtype=SETPOINT_PAYLOAD)
    payload["time_boot_ms"] = int(time_boot_ms) & 0xFFFFFFFF
    with np.errstate(over="ignore"):
        f32 = vals.astype(np.float32)
    overflow = np.any(np.isinf(f32) & np.isfinite(vals), axis=1)
    overflow |= ~setpoint_finite(vals, type_mask)
    for j, name in enumerate(SETPOINT_FLOATS):
        payload[name] = f32[:, j]
    payload["type_mask"] = type_mask
    payload["target_system"] = ints["target_system"]
    payload["target_component"] = ints["target_component"]
    payload["coordinate_frame"] = frame
    size = SETPOINT_PAYLOAD.itemsize
    body = payload.view(np.uint8).reshape(n, size)
    nonzero = body != 0
    # payload length after stripping trailing zeros (at least 1 byte, as pymavlink)
    plen = np.maximum(size - np.argmax(nonzero[:, ::-1], axis=1), 1)
    plen[~nonzero.any(axis=1)] = 1
    rows = np.zeros((n, _HEADER + size), dtype=np.uint8)
    rows[:, 0] = 0xFD
    rows[:, 1] = plen
    rows[:, 2] = incompat_flags
    rows[:, 4] = ints["seq"]
    rows[:, 5], rows[:, 6] = src
    rows[:, 7] = _SPT.id & 0xFF
    rows[:, 8] = (_SPT.id >> 8) & 0xFF
    rows[:, 9] = _SPT.id >> 16
    rows[:, _HEADER:] = body
    raw = rows.tobytes()
    stride = _HEADER + size
    out: list[bytes | None] = []
    crc, extra = _crc16, _CRC_EXTRA
    for i, (length, bad) in enumerate(zip(plen.tolist(), overflow.tolist(), strict=True)):
        if bad:
            out.append(None)
            continue
        start = i * stride
        head = raw[start : start + _HEADER + length]
        out.append(head + crc(head[1:] + extra).to_bytes(2, "little"))
    return out


@dataclass(slots=True)
class LinkCounters:
    """Everything one link received, sent, dropped and found malformed (mutable, hot path).

    ``rx_by_type``/``tx_by_type`` count frames per message name; ``tx_dropped`` counts
    superseded stream samples (setpoints, heartbeats) replaced before they were sent;
    ``tx_errors`` frames the transport could not send (peer gone, socket error);
    ``tx_refused`` setpoints not sent because a used field was NaN or inf;
    ``rx_unrouted`` frames from systems not discovered by a heartbeat; ``handler_errors``
    subscriber callbacks that raised. ``rx_frames`` (well-formed frames received) is the sum
    of ``rx_by_type`` and ``rx_unknown`` (frames of ids not in the dialect, one counter for all
    of them: the table stays bounded), so the hot path counts each frame once.
    ``rx_impostor``: frames for a vehicle from an address other than the one that proved to
    be it (dropped; also per source in ``Network.impostors``); ``rx_rejected``: position or
    attitude frames dropped by the sanity or clock check (per vehicle on ``vehicle.guard``);
    ``rx_peers`` parsers made (one per source address), ``rx_peers_evicted`` dropped because
    the link had ``MAX_PARSERS``, ``rx_peers_expired`` dropped idle.
    With signing on, ``rx_unsigned`` frames refused for carrying no signature,
    ``rx_bad_signature`` for a wrong one, ``rx_replayed`` for an old timestamp (none of them
    counted in ``rx_by_type``).
    """

    rx_bytes: int = 0
    rx_malformed: int = 0
    rx_unrouted: int = 0
    rx_unsigned: int = 0
    rx_bad_signature: int = 0
    rx_replayed: int = 0
    rx_unknown: int = 0
    rx_impostor: int = 0
    rx_rejected: int = 0
    rx_peers: int = 0
    rx_peers_evicted: int = 0
    rx_peers_expired: int = 0
    rx_by_type: dict[str, int] = field(default_factory=dict)
    tx_bytes: int = 0
    tx_frames: int = 0
    tx_dropped: int = 0
    tx_errors: int = 0
    tx_refused: int = 0
    tx_by_type: dict[str, int] = field(default_factory=dict)
    handler_errors: int = 0

    @property
    def rx_frames(self) -> int:
        return sum(self.rx_by_type.values()) + self.rx_unknown

    def as_dict(self) -> dict[str, Any]:
        return {
            "rx_bytes": self.rx_bytes,
            "rx_frames": self.rx_frames,
            "rx_malformed": self.rx_malformed,
            "rx_unrouted": self.rx_unrouted,
            "rx_unsigned": self.rx_unsigned,
            "rx_bad_signature": self.rx_bad_signature,
            "rx_replayed": self.rx_replayed,
            "rx_unknown": self.rx_unknown,
            "rx_impostor": self.rx_impostor,
            "rx_rejected": self.rx_rejected,
            "rx_peers": self.rx_peers,
            "rx_peers_evicted": self.rx_peers_evicted,
            "rx_peers_expired": self.rx_peers_expired,
            "rx_by_type": dict(self.rx_by_type),
            "tx_bytes": self.tx_bytes,
            "tx_frames": self.tx_frames,
            "tx_dropped": self.tx_dropped,
            "tx_errors": self.tx_errors,
            "tx_refused": self.tx_refused,
            "tx_by_type": dict(self.tx_by_type),
            "handler_errors": self.handler_errors,
        }


def merge_counters(parts: Iterable[LinkCounters]) -> dict[str, Any]:
    """Sum of several links' counters, in the shape of :meth:`LinkCounters.as_dict`."""
    total = LinkCounters()
    for c in parts:
        for name in (
            "rx_bytes",
            "rx_malformed",
            "rx_unrouted",
            "rx_unsigned",
            "rx_bad_signature",
            "rx_replayed",
            "rx_unknown",
            "rx_impostor",
            "rx_rejected",
            "rx_peers",
            "rx_peers_evicted",
            "rx_peers_expired",
            "tx_bytes",
            "tx_frames",
            "tx_dropped",
            "tx_errors",
            "tx_refused",
            "handler_errors",
        ):
            setattr(total, name, getattr(total, name) + getattr(c, name))
        for src, dst in ((c.rx_by_type, total.rx_by_type), (c.tx_by_type, total.tx_by_type)):
            for k, v in src.items():
                dst[k] = dst.get(k, 0) + v
    return total.as_dict()
