"""The vehicle side of the MAVLink mission protocol (docs/mavlink.md, Missions), one per vehicle.

No I/O: each handler takes a decoded message (and the wall time) and returns the messages to
send. Upload: MISSION_COUNT -> MISSION_REQUEST_INT(seq) per item -> MISSION_ITEM(_INT) ->
MISSION_ACK; download: MISSION_REQUEST_LIST -> MISSION_COUNT -> MISSION_REQUEST(_INT) ->
MISSION_ITEM(_INT); MISSION_CLEAR_ALL; MISSION_SET_CURRENT. Mission types 0 (mission),
1 (fence) and 2 (rally) are kept apart. Items are stored and sent back verbatim (in their
``MISSION_ITEM_INT`` form), so an upload downloads back identical.

The upload is the only transaction with state. Its timer is wall-clock (link timing, like the
clients' own retries): a request not answered within :data:`RESEND_S` (0.5 s; MAVSDK leaves
re-requesting to the vehicle and gives up after ~2.5 s) is sent again, up to
:data:`MAX_RESENDS` times, then the upload is abandoned and the old mission kept. A repeat of
the last item after the upload completed (our ACK was lost) gets the ACK again.

Faults (issue 5) make the server misbehave on purpose; see :class:`MissionFault`. Flying the
stored mission is :mod:`sitl_mock.mission_exec`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from enum import StrEnum
from typing import Any, Final

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.mission.items import Item

RESEND_S = 0.5
MAX_RESENDS = 10
CAPACITY = 724  # items per mission type, as a small ArduPilot board

# MAV_MISSION_RESULT
ACCEPTED: Final[int] = mavlink.MAV_MISSION_ACCEPTED
ERROR: Final[int] = mavlink.MAV_MISSION_ERROR
UNSUPPORTED_FRAME: Final[int] = mavlink.MAV_MISSION_UNSUPPORTED_FRAME
UNSUPPORTED: Final[int] = mavlink.MAV_MISSION_UNSUPPORTED
NO_SPACE: Final[int] = mavlink.MAV_MISSION_NO_SPACE
INVALID_SEQUENCE: Final[int] = mavlink.MAV_MISSION_INVALID_SEQUENCE
DENIED: Final[int] = mavlink.MAV_MISSION_DENIED
OPERATION_CANCELLED: Final[int] = mavlink.MAV_MISSION_OPERATION_CANCELLED

#: Item frames with x/y in degrees * 1e7 (GLOBAL*, *_INT, TERRAIN).
GLOBAL_FRAMES: Final[frozenset[int]] = frozenset(
    {
        mavlink.MAV_FRAME_GLOBAL,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        mavlink.MAV_FRAME_GLOBAL_INT,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
        mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    }
)
#: Item frames with x/y in metres * 1e4.
LOCAL_FRAMES: Final[frozenset[int]] = frozenset(
    {mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_OFFSET_NED}
)
MISSION_FRAME: Final[int] = mavlink.MAV_FRAME_MISSION


class MissionFaultKind(StrEnum):
    """Mission-protocol faults the mock can produce (issue 5's acceptance list)."""

    NO_RESPONSE = "no_response"  # ignore every mission message
    WRONG_SEQ = "wrong_seq"  # request seq + 1 instead of seq (at item ``seq``)
    OUT_OF_RANGE_SEQ = "out_of_range_seq"  # request seq = count + 5 (at item ``seq``)
    NACK_ITEM = "nack_item"  # answer item ``seq`` with MISSION_ACK(MAV_MISSION_ERROR)
    # answer item ``seq`` with MISSION_ACK(OPERATION_CANCELLED), as ArduPilot's upload timeout
    CANCEL_ITEM = "cancel_item"
    # at item ``seq`` drop the upload without a word (a cancel lost on the way): the items
    # sent after it go unanswered
    SILENT_ITEM = "silent_item"
    EARLY_ACK = "early_ack"  # MISSION_ACK(ACCEPTED) right after item ``seq``, before the end
    DUPLICATE_ACK = "duplicate_ack"  # the final MISSION_ACK sent twice
    WRONG_MISSION_TYPE = "wrong_mission_type"  # answers carry (mission_type + 1) % 3


@dataclass(frozen=True)
class MissionFault:
    """A mission fault; ``count`` is how many times it fires (-1: every time)."""

    kind: MissionFaultKind
    seq: int = 0
    count: int = -1


# One stored item, as MISSION_ITEM_INT carries it: the mission file model's own type.
MissionItem = Item


def item_from_message(msg: Any) -> MissionItem:
    """A MISSION_ITEM_INT as is; a (float) MISSION_ITEM with lat/lon scaled by 1e7 (local: 1e4)."""
    x, y = msg.x, msg.y
    if msg.get_type() == "MISSION_ITEM":
        scale = 1e7 if msg.frame in GLOBAL_FRAMES else 1e4
        x, y = round(x * scale), round(y * scale)
    return MissionItem(
        seq=msg.seq,
        frame=msg.frame,
        command=msg.command,
        current=msg.current,
        autocontinue=msg.autocontinue,
        param1=msg.param1,
        param2=msg.param2,
        param3=msg.param3,
        param4=msg.param4,
        x=int(x),
        y=int(y),
        z=msg.z,
        mission_type=getattr(msg, "mission_type", 0),
    )


def item_to_message(item: MissionItem, target: tuple[int, int], as_int: bool) -> Any:
    ts, tc = target
    x: float = item.x
    y: float = item.y
    cls = mavlink.MAVLink_mission_item_int_message
    if not as_int:
        scale = 1e7 if item.frame in GLOBAL_FRAMES else 1e4
        x, y = item.x / scale, item.y / scale
        cls = mavlink.MAVLink_mission_item_message
    return cls(
        ts, tc, item.seq, item.frame, item.command, item.current, item.autocontinue,
        item.param1, item.param2, item.param3, item.param4, x, y, item.z, item.mission_type,
    )  # fmt: skip


@dataclass
class _Upload:
    mission_type: int
    count: int
    items: list[MissionItem]
    peer: tuple[int, int]
    last_activity: float
    resends: int = 0


class MissionServer:
    """Missions of one vehicle and its upload transaction.

    ``fault`` is read on every message (the faults API may change it at any time);
    ``on_changed(mission_type)`` is called when a stored mission is replaced or cleared.
    """

    def __init__(
        self,
        fault: Callable[[], MissionFault | None],
        on_changed: Callable[[int], None],
        first_current: int = 0,
    ) -> None:
        self.missions: dict[int, list[MissionItem]] = {
            mavlink.MAV_MISSION_TYPE_MISSION: [],
            mavlink.MAV_MISSION_TYPE_FENCE: [],
            mavlink.MAV_MISSION_TYPE_RALLY: [],
        }
        self.current = 0
        self._first_current = first_current
        self._upload: _Upload | None = None
        self._last_upload: tuple[int, int, tuple[int, int]] | None = None  # (type, count, peer)
        self._fault = fault
        self._on_changed = on_changed
        self._fired: dict[MissionFaultKind, int] = {}
        self.counters: dict[str, int] = {}

    # -- faults ---------------------------------------------------------------------------
    def _active(self, kind: MissionFaultKind, seq: int | None = None) -> bool:
        f = self._fault()
        if f is None or f.kind != kind or (seq is not None and f.seq != seq):
            return False
        fired = self._fired.get(kind, 0)
        if f.count >= 0 and fired >= f.count:
            return False
        self._fired[kind] = fired + 1
        self.counters["mission_faults_fired"] = self.counters.get("mission_faults_fired", 0) + 1
        return True

    def reset_faults(self) -> None:
        self._fired.clear()

    def _mtype(self, mission_type: int) -> int:
        if self._active(MissionFaultKind.WRONG_MISSION_TYPE):
            return (mission_type + 1) % 3
        return mission_type

    # -- messages -------------------------------------------------------------------------
    def handle(self, msg: Any, now: float) -> list[Any]:
        """Answer one mission-protocol message; ``now`` is wall time in seconds."""
        if self._active(MissionFaultKind.NO_RESPONSE):
            return []
        name = msg.get_type()
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = getattr(msg, "mission_type", 0)
        if mtype not in self.missions:
            return [self._ack(peer, mtype, UNSUPPORTED)]
        if name == "MISSION_COUNT":
            return self._on_count(msg.count, mtype, peer, now)
        if name in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            return self._on_item(msg, mtype, peer, now)
        if name == "MISSION_REQUEST_LIST":
            return [mavlink.MAVLink_mission_count_message(
                peer[0], peer[1], len(self.missions[mtype]), self._mtype(mtype))]  # fmt: skip
        if name in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            items = self.missions[mtype]
            if not 0 <= msg.seq < len(items):
                return [self._ack(peer, mtype, INVALID_SEQUENCE)]
            item = items[msg.seq]
            if self._mtype(mtype) != mtype:
                item = replace(item, mission_type=(mtype + 1) % 3)
            return [item_to_message(item, peer, as_int=name == "MISSION_REQUEST_INT")]
        if name == "MISSION_CLEAR_ALL":
            self._upload = None
            self._replace(mtype, [])
            return [self._ack(peer, mtype, ACCEPTED)]
        if name == "MISSION_SET_CURRENT":
            return self.set_current(msg.seq)
        return []  # MISSION_ACK from a client ends its download: nothing to do

    def set_current(self, seq: int) -> list[Any]:
        """Make item ``seq`` of the mission current; MISSION_CURRENT, or nothing if invalid."""
        if not 0 <= seq < len(self.missions[0]):
            return []
        self.current = seq
        return [self.current_message(active=True)]

    def current_message(self, active: bool) -> Any:
        total = len(self.missions[0])
        if total == 0:
            state = mavlink.MISSION_STATE_NO_MISSION
        else:
            state = mavlink.MISSION_STATE_ACTIVE if active else mavlink.MISSION_STATE_NOT_STARTED
        return mavlink.MAVLink_mission_current_message(self.current, total, state, 0)

    def tick(self, now: float) -> list[Any]:
        """Resend an unanswered request, or give the upload up (wall time ``now``)."""
        up = self._upload
        if up is None or now - up.last_activity < RESEND_S:
            return []
        if up.resends >= MAX_RESENDS:
            self._upload = None
            self.counters["mission_uploads_abandoned"] = (
                self.counters.get("mission_uploads_abandoned", 0) + 1
            )
            return []
        up.resends += 1
        up.last_activity = now
        return [self._request(up, len(up.items))]

    # -- upload ---------------------------------------------------------------------------
    def _ack(self, peer: tuple[int, int], mtype: int, result: int) -> Any:
        return mavlink.MAVLink_mission_ack_message(peer[0], peer[1], result, self._mtype(mtype))

    def _request(self, up: _Upload, seq: int) -> Any:
        if self._active(MissionFaultKind.WRONG_SEQ, seq):
            seq += 1
        elif self._active(MissionFaultKind.OUT_OF_RANGE_SEQ, seq):
            seq = up.count + 5
        return mavlink.MAVLink_mission_request_int_message(
            up.peer[0], up.peer[1], seq, self._mtype(up.mission_type)
        )

    def _on_count(self, count: int, mtype: int, peer: tuple[int, int], now: float) -> list[Any]:
        self._upload = None
        self._last_upload = None
        if count == 0:
            self._replace(mtype, [])
            return [self._ack(peer, mtype, ACCEPTED)]
        if count > CAPACITY:
            return [self._ack(peer, mtype, NO_SPACE)]
        self._upload = _Upload(mtype, count, [], peer, now)
        return [self._request(self._upload, 0)]

    def _on_item(self, msg: Any, mtype: int, peer: tuple[int, int], now: float) -> list[Any]:
        up = self._upload
        if up is None and self._last_upload == (mtype, msg.seq + 1, peer):
            # the last item again: our ACK was lost, so say it again
            return [self._ack(peer, mtype, ACCEPTED)]
        if up is None or up.mission_type != mtype:
            self.counters["mission_items_unexpected"] = (
                self.counters.get("mission_items_unexpected", 0) + 1
            )
            return []
        expected = len(up.items)
        if msg.seq != expected:
            # a duplicate or early item: ask again for the one we need (MAVLink mission spec)
            up.last_activity = now
            return [self._request(up, expected)]
        item = item_from_message(msg)
        if not _valid_item(item):
            self._upload = None
            frame_ok = item.frame in GLOBAL_FRAMES | LOCAL_FRAMES | {MISSION_FRAME}
            return [self._ack(peer, mtype, ERROR if frame_ok else UNSUPPORTED_FRAME)]
        if self._active(MissionFaultKind.NACK_ITEM, msg.seq):
            self._upload = None
            return [self._ack(peer, mtype, ERROR)]
        if self._active(MissionFaultKind.CANCEL_ITEM, msg.seq):
            self._upload = None
            return [self._ack(peer, mtype, OPERATION_CANCELLED)]
        if self._active(MissionFaultKind.SILENT_ITEM, msg.seq):
            self._upload = None
            return []
        up.items.append(item)
        up.last_activity = now
        up.resends = 0
        if len(up.items) < up.count:
            if self._active(MissionFaultKind.EARLY_ACK, msg.seq):
                self._upload = None
                self._replace(mtype, list(up.items))
                return [self._ack(peer, mtype, ACCEPTED)]
            return [self._request(up, len(up.items))]
        self._upload = None
        self._replace(mtype, up.items)
        self._last_upload = (mtype, up.count, peer)
        acks = [self._ack(peer, mtype, ACCEPTED)]
        if self._active(MissionFaultKind.DUPLICATE_ACK):
            acks.append(self._ack(peer, mtype, ACCEPTED))
        return acks

    def _replace(self, mtype: int, items: list[MissionItem]) -> None:
        self.missions[mtype] = items
        if mtype == 0:
            self.current = min(self._first_current, max(len(items) - 1, 0))
        self._on_changed(mtype)


def _valid_item(item: MissionItem) -> bool:
    if item.frame not in GLOBAL_FRAMES | LOCAL_FRAMES | {MISSION_FRAME}:
        return False
    on_earth = -90e7 <= item.x <= 90e7 and -180e7 <= item.y <= 180e7
    if item.frame in GLOBAL_FRAMES and item.command in NAV_COMMANDS and not on_earth:
        return False
    return all(math.isfinite(v) or math.isnan(v) for v in (item.param1, item.z))


# Navigation commands the mock flies (others are skipped): MAV_CMD_NAV_*
NAV_WAYPOINT: Final[int] = mavlink.MAV_CMD_NAV_WAYPOINT
NAV_LOITER_UNLIM: Final[int] = mavlink.MAV_CMD_NAV_LOITER_UNLIM
NAV_LOITER_TIME: Final[int] = mavlink.MAV_CMD_NAV_LOITER_TIME
NAV_RTL: Final[int] = mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH
NAV_LAND: Final[int] = mavlink.MAV_CMD_NAV_LAND
NAV_TAKEOFF: Final[int] = mavlink.MAV_CMD_NAV_TAKEOFF
NAV_COMMANDS = frozenset(
    {NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_RTL, NAV_LAND, NAV_TAKEOFF}
)
