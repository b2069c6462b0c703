"""MAVLink 2 encoding and decoding for the mock: pymavlink objects, plus a fast path.

pymavlink only encodes and decodes here (CONTRIBUTING.md rule 2). :class:`Encoder` packs any
pymavlink message with one vehicle's sequence counter. :class:`FastPacker` builds the frames of the
hot telemetry messages (LOCAL_POSITION_NED, ATTITUDE) straight from their values with ``struct`` and
the same CRC function pymavlink uses, skipping the message object; it produces byte-identical frames
(tests/sitl/test_codec.py). :class:`FrameParser` decodes datagrams and accounts for every byte.
"""

from __future__ import annotations

import struct
from collections import Counter
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")
_mcrf4xx = getattr(mavlink, "mcrf4xx", None)


def crc16(data: bytes) -> int:
    """CRC-16/MCRF4XX as MAVLink uses it (pymavlink's native one when available)."""
    if _mcrf4xx is not None:
        return int(_mcrf4xx(data, 0xFFFF))
    return int(mavlink.x25crc(data).crc)


class Encoder:
    """Packs messages for one (sysid, compid) with its own MAVLink sequence counter."""

    def __init__(self, sysid: int, compid: int = 1) -> None:
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.sysid = sysid
        self.compid = compid

    def pack(self, msg: Any) -> bytes:
        frame = bytes(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) & 0xFF
        return frame

    def next_seq(self) -> int:
        seq = int(self.mav.seq)
        self.mav.seq = (seq + 1) & 0xFF
        return seq


class FastPacker:
    """MAVLink 2 frames of one message type from field values in wire order, no objects."""

    def __init__(self, msg_cls: Any) -> None:
        self.payload = struct.Struct(msg_cls.unpacker.format)
        self.fields: tuple[str, ...] = tuple(msg_cls.ordered_fieldnames)
        self.msgid: int = msg_cls.id
        self.crc_extra = bytes([msg_cls.crc_extra])

    def pack(self, seq: int, sysid: int, compid: int, values: tuple[Any, ...] | list[Any]) -> bytes:
        payload = self.payload.pack(*values).rstrip(b"\0") or b"\0"
        header = _HEADER.pack(
            253, len(payload), 0, 0, seq, sysid, compid, self.msgid & 0xFFFF, self.msgid >> 16
        )
        body = header + payload
        return body + _CRC.pack(crc16(body[1:] + self.crc_extra))


LOCAL_POSITION_NED = FastPacker(mavlink.MAVLink_local_position_ned_message)
ATTITUDE = FastPacker(mavlink.MAVLink_attitude_message)

_HEADER_LEN_V1 = 6


def _without_arrays(cls: Any) -> bool:
    fmt = cls.unpacker.format
    return all(n == 1 for n in cls.lengths) and "c" not in fmt and "s" not in fmt


#: msgid -> (class, unpack, payload size, wire-to-field order, CRC extra) of the messages
#: without arrays or strings, the setpoints and heartbeats among them
_PLAIN: dict[int, tuple[Any, Any, int, tuple[int, ...], bytes]] = {
    msg_id: (cls, cls.unpacker.unpack, cls.unpacker.size, tuple(cls.orders), bytes([cls.crc_extra]))
    for msg_id, cls in mavlink.mavlink_map.items()
    if _without_arrays(cls)
}


def _decode_plain(data: bytes, spec: tuple[Any, Any, int, tuple[int, ...], bytes]) -> Any:
    """One MAVLink 2 frame (unsigned, or signed: the signature is the vehicle's to check,
    sitl_mock/signing.py) of a message without arrays or strings, decoded as
    pymavlink's ``decode`` does it (CRC with the extra byte, zero padding, field order, the
    same attributes; tested) without its generic steps; None if the CRC is wrong."""
    cls, unpack, size, order, extra = spec
    end = -15 if data[2] else -2  # signed: the 13 signature bytes follow the CRC
    crc = data[end] | data[end + 1] << 8
    if crc16(data[1:end] + extra) != crc:
        return None
    body = data[10:end]
    if len(body) < size:
        body += bytes(size - len(body))
    t = unpack(body[:size])
    m = cls(*[t[k] for k in order])
    buf = bytearray(data)
    m._signed = False
    m._msgbuf = buf
    m._payload = buf[6:end]  # pymavlink's slice, for MAVLink 2 too
    m._crc = crc
    m._header = mavlink.MAVLink_header(cls.id, 0, data[3], data[1], data[4], data[5], data[6])
    return m


class FrameParser:
    """Decodes MAVLink 1/2 frames and accounts for every byte in ``counters``.

    Per datagram (UDP) the parser starts afresh, since a datagram carries whole frames:
    ``rx_bytes == rx_good_bytes + rx_bad_bytes + rx_garbage_bytes + rx_truncated_bytes``.
    ``rx_frames`` good frames (``rx_unknown`` of them with a message id pymavlink does not
    know), ``rx_bad_crc`` frames with a wrong checksum, ``rx_bad_frames`` other undecodable
    frames (bad length, flags, payload), ``rx_garbage_bytes`` bytes outside any frame, and
    ``rx_truncated`` datagrams ending inside a frame (those bytes in ``rx_truncated_bytes``).
    A datagram that is exactly one unsigned MAVLink 2 (or MAVLink 1) frame skips
    ``parse_buffer``: a message without arrays or strings (setpoints, heartbeats) is decoded by
    :func:`_decode_plain`, any other by pymavlink's ``decode``; a frame either refuses, and
    every other datagram, takes ``parse_buffer``, which names the fault.
    """

    def __init__(self, counters: Counter[str]) -> None:
        self.mav = mavlink.MAVLink(None)
        self.mav.robust_parsing = True
        self._decode = self.mav.decode
        self.counters = counters

    def _reset(self) -> None:
        m = self.mav
        m.buf = bytearray()
        m.buf_index = 0
        m.expected_length = _HEADER_LEN_V1 + 2
        m.have_prefix_error = False

    def feed_datagram(self, data: bytes) -> list[Any]:
        c = self.counters
        c["rx_datagrams"] += 1
        c["rx_bytes"] += len(data)
        n = len(data)
        if n > 8 and (
            (data[0] == 0xFD and data[2] < 2 and n == data[1] + (25 if data[2] else 12))
            or (data[0] == 0xFE and n == data[1] + 8)  # MAVLink 1
        ):
            # One whole frame, the usual datagram: pymavlink's decode (header, CRC, payload
            # checks) without parse_buffer's byte-buffer steps; any fault takes the full path.
            spec = _PLAIN.get(data[7] | data[8] << 8 | data[9] << 16) if data[0] == 0xFD else None
            try:
                m = _decode_plain(data, spec) if spec else self._decode(bytearray(data))
            except Exception:
                m = None
            if m is not None:
                c["rx_frames"] += 1
                c["rx_good_bytes"] += n
                if isinstance(m, mavlink.MAVLink_unknown):
                    c["rx_unknown"] += 1
                    return []
                return [m]
        self._reset()
        msgs = self._parse(data)
        left = self.mav.buf_len()
        if left:
            c["rx_truncated"] += 1
            c["rx_truncated_bytes"] += left
        self._reset()
        return msgs

    def feed_stream(self, data: bytes) -> list[Any]:
        """TCP: frames may span reads, so the buffer carries over."""
        self.counters["rx_bytes"] += len(data)
        return self._parse(data)

    def _parse(self, data: bytes) -> list[Any]:
        c = self.counters
        try:
            parsed = self.mav.parse_buffer(data) or []
        except Exception:  # pymavlink raised where robust parsing should not: count, drop
            c["rx_parser_errors"] += 1
            c["rx_bad_bytes"] += self.mav.buf_len()
            self._reset()
            return []
        good: list[Any] = []
        for m in parsed:
            if isinstance(m, mavlink.MAVLink_bad_data):
                n = len(m.data)
                if m.reason == "Bad prefix":
                    c["rx_garbage_bytes"] += n
                elif m.reason.startswith("invalid MAVLink CRC"):
                    c["rx_bad_crc"] += 1
                    c["rx_bad_bytes"] += n
                else:
                    c["rx_bad_frames"] += 1
                    c["rx_bad_bytes"] += n
                continue
            c["rx_frames"] += 1
            c["rx_good_bytes"] += len(m.get_msgbuf())
            if isinstance(m, mavlink.MAVLink_unknown):
                c["rx_unknown"] += 1
                continue
            good.append(m)
        return good


def boot_ms(boot: np.ndarray, rows: np.ndarray, t: float) -> list[int]:
    """time_boot_ms of the ``rows`` vehicles at sim time ``t``: each counts from its last boot
    (``boot``, (N,) sim s), wrapped to 32 bits."""
    ms = ((t - boot[rows]) * 1000.0).astype(np.int64) & 0xFFFFFFFF
    return [int(x) for x in ms]
