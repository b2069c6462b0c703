"""Reading the recorded ArduCopter tlogs (tests/data/ardupilot/README.md): frames both ways."""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

DATA = Path(__file__).parent.parent / "data" / "ardupilot"


@dataclass(frozen=True)
class Frame:
    from_gcs: bool  # usec & 3 == 3: sent by the ground station; 0: from the vehicle
    usec: int  # wall clock of the recording
    raw: bytes
    msg: Any


def read_tlog(name: str) -> list[Frame]:
    """Every frame of ``tests/data/ardupilot/<name>.tlog``, in order."""
    data = (DATA / f"{name}.tlog").read_bytes()
    out: list[Frame] = []
    k = 0
    while k + 8 + 12 <= len(data):
        (usec,) = struct.unpack(">Q", data[k : k + 8])
        body = data[k + 8 :]
        if body[0] != 0xFD:
            raise ValueError(f"{name}.tlog: not a MAVLink 2 frame at byte {k + 8}")
        n = 12 + body[1] + (13 if body[2] & 1 else 0)
        raw = bytes(body[:n])
        parser = mavlink.MAVLink(None)
        parser.robust_parsing = True
        msgs = parser.parse_buffer(raw) or []
        if msgs:
            out.append(Frame(usec & 3 == 3, usec, raw, msgs[0]))
        k += 8 + n
    return out
