"""MAVLink 2 encoding and decoding with pymavlink's ``ardupilotmega`` dialect (STYLE 2).

pymavlink only turns bytes into message objects and back here; sockets are ours
(:mod:`gcs_alliance.link.transports`). A :class:`FrameParser` is one pymavlink parser with
robust parsing on, so a bad CRC or a run of garbage bytes comes out as a ``BAD_DATA`` message
(counted as malformed) instead of an exception that would lose the rest of the datagram. Each
byte stream needs its own parser: one per link, and one per peer address on a listening UDP
link, because pymavlink parsers keep partial frames between calls.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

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


class FrameParser:
    """One pymavlink parser for one byte stream.

    :meth:`parse` returns ``None`` or a list of messages, ``BAD_DATA`` ones included. Fast
    path: a datagram that is exactly one whole MAVLink 2 (or 1) frame, with nothing pending in
    the parser, goes straight to pymavlink's ``decode`` (the same header, CRC and payload
    checks), skipping ``parse_buffer``'s byte-buffer bookkeeping; anything else (several
    frames, a partial frame, garbage) takes ``parse_buffer``. ``fast=False`` turns the fast
    path off (the benchmark compares both).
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


@dataclass(slots=True)
class LinkCounters:
    """Everything one link received, sent, dropped and found malformed (mutable, hot path).

    ``rx_by_type``/``tx_by_type`` count frames per message name; ``tx_dropped`` counts
    superseded stream samples (setpoints, heartbeats) replaced before they were sent;
    ``tx_errors`` frames the transport could not send (peer gone, socket error);
    ``rx_unrouted`` frames from systems not discovered by a heartbeat; ``handler_errors``
    subscriber callbacks that raised. ``rx_frames`` (well-formed frames received) is the sum
    of ``rx_by_type``, so the hot path counts each frame once.
    """

    rx_bytes: int = 0
    rx_malformed: int = 0
    rx_unrouted: int = 0
    rx_by_type: dict[str, int] = field(default_factory=dict)
    tx_bytes: int = 0
    tx_frames: int = 0
    tx_dropped: int = 0
    tx_errors: int = 0
    tx_by_type: dict[str, int] = field(default_factory=dict)
    handler_errors: int = 0

    @property
    def rx_frames(self) -> int:
        return sum(self.rx_by_type.values())

    def as_dict(self) -> dict[str, Any]:
        return {
            "rx_bytes": self.rx_bytes,
            "rx_frames": self.rx_frames,
            "rx_malformed": self.rx_malformed,
            "rx_unrouted": self.rx_unrouted,
            "rx_by_type": dict(self.rx_by_type),
            "tx_bytes": self.tx_bytes,
            "tx_frames": self.tx_frames,
            "tx_dropped": self.tx_dropped,
            "tx_errors": self.tx_errors,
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
            "tx_bytes",
            "tx_frames",
            "tx_dropped",
            "tx_errors",
            "handler_errors",
        ):
            setattr(total, name, getattr(total, name) + getattr(c, name))
        for src, dst in ((c.rx_by_type, total.rx_by_type), (c.tx_by_type, total.tx_by_type)):
            for k, v in src.items():
                dst[k] = dst.get(k, 0) + v
    return total.as_dict()
