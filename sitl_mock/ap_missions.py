"""ArduCopter 4.7's side of the mission protocol, as recorded (docs/mavlink.md, Scenario 1).

What differs from the generic :class:`~sitl_mock.missions.MissionServer` (the PX4 personality
keeps that one):

- the vehicle asks for items with MISSION_REQUEST (id 40), never MISSION_REQUEST_INT;
- item 0 of the mission list is the vehicle's own home: a fresh vehicle lists it alone
  (count 1), MISSION_CLEAR_ALL empties the list (count 0), an uploaded item 0 is ignored and a
  download returns the home of the moment;
- MISSION_COUNT truncates the stored mission to the new count at once, and each item is
  written as it arrives (onto an empty list, home first, then the item appended after it), so
  a refused or abandoned upload leaves a cut or mixed mission;
- items are refused with :func:`gcs_alliance.mission.items.ardupilot_item_refusal`'s result;
- an accepted upload gets MISSION_ACK 0 and STATUSTEXT ``Flight plan received``;
- a silent client: the missing item is asked for again every second (vehicle time), seven
  times, and 8 s after the last item the upload ends with MISSION_ACK 15
  (OPERATION_CANCELLED) and STATUSTEXT ``Mission upload timeout``;
- items are stored (and so downloaded) normalised as ArduPilot stores them: frame 6 comes
  back as 3, NAV_LOITER_TIME param3 as +-1, NaN param4 of NAV_LAND as 1, of NAV_WAYPOINT 0.

Fence and rally uploads keep the generic store-at-the-end behaviour (with MISSION_REQUEST).
The upload timer runs on the vehicle clock (``clock``), as ArduPilot's does.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from typing import Any, Final

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.mission.items import Item, ardupilot_item_refusal
from sitl_mock import missions as ms

#: Vehicle seconds between re-requests of a missing item, and how many are sent.
RESEND_S: Final[float] = 1.0
MAX_RESENDS: Final[int] = 7
#: Vehicle seconds after the last item before the upload is cancelled.
TIMEOUT_S: Final[float] = 8.0

_EPS: Final[float] = 1e-6  # the slow tick's sim times are sums of steps, not exact
_MISSION: Final[int] = mavlink.MAV_MISSION_TYPE_MISSION


def _statustext(severity: int, text: str) -> Any:
    return mavlink.MAVLink_statustext_message(severity, text.encode(), 0, 0)


def normalised(item: ms.MissionItem) -> ms.MissionItem:
    """``item`` as ArduCopter sends it back on a download."""
    frame = item.frame
    if frame == mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT:
        frame = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
    elif frame == mavlink.MAV_FRAME_GLOBAL_INT:
        frame = mavlink.MAV_FRAME_GLOBAL
    elif frame == mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT:
        frame = mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT
    p3, p4 = item.param3, item.param4
    if item.command == mavlink.MAV_CMD_NAV_LOITER_TIME:
        p3 = -1.0 if p3 < 0 else 1.0
    if math.isnan(p4) and item.command == mavlink.MAV_CMD_NAV_LAND:
        p4 = 1.0
    elif math.isnan(p4) and item.command == mavlink.MAV_CMD_NAV_WAYPOINT:
        p4 = 0.0
    return replace(item, frame=frame, param3=p3, param4=p4, current=0, autocontinue=1)


def _refusal(item: ms.MissionItem) -> int | None:
    probe = Item(
        seq=item.seq, frame=item.frame, command=item.command, current=item.current,
        autocontinue=item.autocontinue, param1=item.param1, param2=item.param2,
        param3=item.param3, param4=item.param4, x=item.x, y=item.y, z=item.z,
    )  # fmt: skip
    return ardupilot_item_refusal(probe)


class ArduPilotMissionServer(ms.MissionServer):
    """:class:`~sitl_mock.missions.MissionServer` with ArduCopter's rules (module docstring).

    ``home()`` gives the vehicle's home as a mission item (frame 0, z AMSL) at the moment it
    is asked; ``clock()`` is vehicle time in seconds.
    """

    def __init__(
        self,
        fault: Callable[[], ms.MissionFault | None],
        on_changed: Callable[[int], None],
        home: Callable[[], ms.MissionItem],
        clock: Callable[[], float],
    ) -> None:
        super().__init__(fault, on_changed, first_current=1)
        self._home = home
        self._clock = clock
        self.missions[_MISSION] = [home()]  # a fresh vehicle lists its home alone

    # -- download -------------------------------------------------------------------------
    def handle(self, msg: Any, now: float) -> list[Any]:
        name = msg.get_type()
        mtype = getattr(msg, "mission_type", 0)
        if (
            name in ("MISSION_REQUEST_INT", "MISSION_REQUEST")
            and mtype == _MISSION
            and 0 <= msg.seq < len(self.missions[_MISSION])
            and not self._active(ms.MissionFaultKind.NO_RESPONSE)
        ):
            peer = (msg.get_srcSystem(), msg.get_srcComponent())
            item = self._home() if msg.seq == 0 else self.missions[_MISSION][msg.seq]
            return [ms.item_to_message(item, peer, as_int=name == "MISSION_REQUEST_INT")]
        return super().handle(msg, self._clock())

    # -- upload ---------------------------------------------------------------------------
    def _request(self, up: ms._Upload, seq: int) -> Any:
        if self._active(ms.MissionFaultKind.WRONG_SEQ, seq):
            seq += 1
        elif self._active(ms.MissionFaultKind.OUT_OF_RANGE_SEQ, seq):
            seq = up.count + 5
        return mavlink.MAVLink_mission_request_message(
            up.peer[0], up.peer[1], seq, self._mtype(up.mission_type)
        )

    def _on_count(self, count: int, mtype: int, peer: tuple[int, int], now: float) -> list[Any]:
        out = super()._on_count(count, mtype, peer, now)
        if mtype == _MISSION and self._upload is not None:
            stored = self.missions[_MISSION]
            if len(stored) > count:
                self._replace(mtype, stored[:count])  # truncated at once
            self._upload.last_activity = now  # vehicle time; also the time of the last item
            self._last_item_t = now
        return out

    def _on_item(self, msg: Any, mtype: int, peer: tuple[int, int], now: float) -> list[Any]:
        up = self._upload
        if mtype != _MISSION or up is None or up.mission_type != mtype:
            return super()._on_item(msg, mtype, peer, now)
        expected = len(up.items)
        if msg.seq != expected:
            up.last_activity = now
            return [self._request(up, expected)]
        item = ms.item_from_message(msg)
        refusal = _refusal(item)
        if refusal is not None:
            self._upload = None
            self._on_changed(mtype)
            return [self._ack(peer, mtype, refusal)]
        faults = ((ms.MissionFaultKind.NACK_ITEM, ms.ERROR),
                  (ms.MissionFaultKind.CANCEL_ITEM, ms.OPERATION_CANCELLED))  # fmt: skip
        for kind, result in faults:
            if self._active(kind, msg.seq):
                self._upload = None
                self._on_changed(mtype)
                return [self._ack(peer, mtype, result)]
        if self._active(ms.MissionFaultKind.SILENT_ITEM, msg.seq):
            self._upload = None
            self._on_changed(mtype)
            return []
        self._write(item)
        up.items.append(item)
        up.last_activity = now
        self._last_item_t = now
        up.resends = 0
        if len(up.items) < up.count:
            if self._active(ms.MissionFaultKind.EARLY_ACK, msg.seq):
                self._upload = None
                self._on_changed(mtype)
                return [self._ack(peer, mtype, ms.ACCEPTED)]
            return [self._request(up, len(up.items))]
        self._upload = None
        self._last_upload = (mtype, up.count, peer)
        self._replace(mtype, self.missions[_MISSION])
        out = [self._ack(peer, mtype, ms.ACCEPTED)]
        if self._active(ms.MissionFaultKind.DUPLICATE_ACK):
            out.append(self._ack(peer, mtype, ms.ACCEPTED))
        return [*out, _statustext(mavlink.MAV_SEVERITY_INFO, "Flight plan received")]

    def _write(self, item: ms.MissionItem) -> None:
        """Store ``item`` (normalised) at its seq now (item 0: home stays); onto an empty list
        home first."""
        stored = self.missions[_MISSION]
        item = normalised(item)
        if not stored:
            stored.append(self._home())
            stored.append(replace(item, seq=1))
        elif item.seq == 0:
            return
        elif item.seq < len(stored):
            stored[item.seq] = item
        else:
            stored.append(replace(item, seq=len(stored)))

    def tick(self, now: float) -> list[Any]:
        up = self._upload
        if up is None or up.mission_type != _MISSION:
            return super().tick(self._clock())
        t = self._clock()
        if t - self._last_item_t >= TIMEOUT_S - _EPS:
            self._upload = None
            self._on_changed(_MISSION)
            return [
                self._ack(up.peer, _MISSION, ms.OPERATION_CANCELLED),
                _statustext(mavlink.MAV_SEVERITY_WARNING, "Mission upload timeout"),
            ]
        if t - up.last_activity < RESEND_S - _EPS or up.resends >= MAX_RESENDS:
            return []
        up.resends += 1
        up.last_activity = t
        return [self._request(up, len(up.items))]

    _last_item_t: float = -math.inf
