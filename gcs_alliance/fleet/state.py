"""Fleet state: one :class:`Vehicle` per (link, sysid), the last message of each type with its
receive time, and the fleet as arrays for the core (issue 4 item 2; CONTRIBUTING.md rule 5).

The hot path (:meth:`Vehicle.record`, called by the link layer for every frame) stores the
message object and its monotonic receive time in two dicts whose keys already exist after the
first frame of each type; everything else (mode, battery, health) is decoded on demand from
those messages. So staleness is a query on timestamps, and a telemetry burst costs two dict
stores per frame. The few messages the control loop reads every tick (the position message,
HEARTBEAT, ATTITUDE) are also written, on arrival, into the fleet's preallocated columns
(:class:`FleetTable`, one row per vehicle), so that :meth:`Fleet.snapshot` of 1000 vehicles is a
handful of array gathers instead of a Python loop over the vehicles.

Frames and units: positions are NED metres in the *mission frame*; velocities NED m/s;
times are seconds. Vehicle time is the
``time_boot_ms`` of the message (seconds since the vehicle booted, its own clock); receive time
is our monotonic clock at arrival.

Position source (:class:`FleetConfig.position_source`):

- ``"local"``: LOCAL_POSITION_NED as is. This is the mission frame only if every vehicle's
  local origin *is* the mission origin (a mock started with the mission's origin, or vehicles
  whose EKF origin was set to it); real autopilots put it at their own EKF origin.
- ``"global"``: GLOBAL_POSITION_INT (lat/lon degE7, alt AMSL mm, velocity cm/s) converted about
  ``origin`` with the exact WGS-84 NED conversion of :mod:`gcs_alliance.core.geodesy`
  (``geodesy="wgs84"``), or with the flat-earth approximation on a sphere of
  ``earth_radius_m`` (``geodesy="flat"``) to match a vehicle that converts that way itself
  (sitl_mock: 6371000 m; ArduPilot: 6378100 m).

The default (``None``) is ``"global"`` when an origin is given, ``"local"`` otherwise.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, NamedTuple

import numpy as np
import numpy.typing as npt

from gcs_alliance.core.geodesy import EARTH_RADIUS_M, Geodesy, to_ned
from gcs_alliance.core.health import HealthPolicy, LinkHealth, classify, health_masks
from gcs_alliance.errors import FleetError
from gcs_alliance.fleet.arrays import BoolArray, FloatArray
from gcs_alliance.fleet.arrays import FleetArrays as FleetArrays  # re-exported
from gcs_alliance.fleet.arrays import VehicleKey as VehicleKey  # re-exported
from gcs_alliance.fleet.guard import VehicleGuard
from gcs_alliance.fleet.modes import (
    MAV_MODE_FLAG_SAFETY_ARMED,
    autopilot_name,
    mode_name,
)

Message = Any  # a pymavlink message object


class NetworkRef(NamedTuple):
    """A vehicle named by its sysid on a network of several links (a set of ports, radios):
    the one of that sysid heard on any of ``links`` (the mission file's (network, sysid))."""

    links: tuple[int, ...]
    sysid: int


VehicleRef = int | VehicleKey | NetworkRef  # a bare sysid when it is unique in the fleet


@dataclass(frozen=True)
class GeoOrigin:
    """The mission frame's origin (degrees, degrees, metres AMSL)."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0


@dataclass(frozen=True)
class FleetConfig:
    origin: GeoOrigin | None = None
    position_source: Literal["local", "global"] | None = None
    health: HealthPolicy = field(default_factory=HealthPolicy)
    geodesy: Geodesy = "wgs84"
    earth_radius_m: float = EARTH_RADIUS_M
    #: telemetry sanity (docs/link-layer.md "Sanity"): a position frame farther than this from
    #: the origin (m, horizontal), deeper/higher than ``max_altitude_m``, or faster than
    #: ``max_speed_m_s`` is dropped and counted, never written into the fleet's columns
    max_range_m: float = 100_000.0
    max_altitude_m: float = 20_000.0
    max_speed_m_s: float = 300.0
    #: vehicle clocks (docs/link-layer.md "Vehicle clocks"): a time_boot_ms more than
    #: max(clock_bound_s, 5 periods) off what the receive time predicts is an outlier or a reboot
    clock_bound_s: float = 2.0

    def __post_init__(self) -> None:
        if self.position_source == "global" and self.origin is None:
            raise ValueError("position_source 'global' needs an origin")
        if self.geodesy not in ("wgs84", "flat"):
            raise ValueError(f"geodesy must be 'wgs84' or 'flat', got {self.geodesy!r}")

    def to_mission_frame(
        self, lat_deg: npt.ArrayLike, lon_deg: npt.ArrayLike, alt_m: npt.ArrayLike
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Geodetic (deg, deg, m AMSL) -> mission-frame NED (m) about ``origin``."""
        o = self.origin
        if o is None:
            raise ValueError("no origin: the mission frame is the vehicles' local frame")
        origin = (o.lat_deg, o.lon_deg, o.alt_m)
        return to_ned(lat_deg, lon_deg, alt_m, origin, self.geodesy, self.earth_radius_m)

    @property
    def source(self) -> Literal["local", "global"]:
        if self.position_source is not None:
            return self.position_source
        return "global" if self.origin is not None else "local"

    @property
    def position_message(self) -> str:
        return "GLOBAL_POSITION_INT" if self.source == "global" else "LOCAL_POSITION_NED"


class Vehicle:
    """One vehicle: identity, where to reach it, and the last message of each type.

    ``last[type]`` is the last message of that type from the vehicle's autopilot component,
    ``rx[type]`` its receive time (monotonic s). The properties decode them on demand.
    """

    __slots__ = (
        "_config",
        "compid",
        "discovered_at",
        "guard",
        "key",
        "last",
        "link",
        "peer",
        "row",
        "rx",
        "rx_count",
        "rx_lost",
        "seq",
        "sysid",
        "table",
    )

    def __init__(
        self,
        key: VehicleKey,
        compid: int,
        peer: Hashable,
        config: FleetConfig,
        now: float,
        table: FleetTable | None = None,
        row: int = 0,
    ) -> None:
        self.key = key
        self.link = key.link
        self.sysid = key.sysid
        self.compid = compid
        self.peer = peer
        self.discovered_at = now
        self.last: dict[str, Message] = {}
        self.rx: dict[str, float] = {}
        self._config = config
        # link quality from the autopilot's sequence numbers (the link layer updates these)
        self.rx_count = 0
        self.rx_lost = 0
        self.seq = -1
        #: the fleet's columns and this vehicle's row in them (row 0 of a private table if the
        #: vehicle was made outside a fleet)
        self.table = FleetTable(config.position_message, config=config) if table is None else table
        self.row = row
        #: this vehicle's clock tracker and bad-data counters (written by the fleet's columns)
        self.guard: VehicleGuard = self.table.guard(row)

    def record(self, msg_type: str, msg: Message, now: float) -> bool:
        """Keep ``msg`` as the last of its type, and in the fleet's columns if it is one of
        theirs (the link layer inlines this on its hot path). A column message that fails the
        sanity or clock check is dropped (counted on ``guard``) and not kept: False."""
        update = self.table.updaters.get(msg_type)
        if update is not None and not update(self.row, msg, now):
            return False
        self.last[msg_type] = msg
        self.rx[msg_type] = now
        return True

    def count_seq(self, seq: int) -> None:
        """Account one frame with sequence number ``seq`` (the link layer inlines this): a
        forward gap below 128 counts as lost frames; a repeat or a jump back (duplicate,
        reordering, reboot) does not."""
        if self.seq >= 0:
            gap = (seq - self.seq - 1) & 0xFF
            if gap < 128:
                self.rx_lost += gap
        self.seq = seq
        self.rx_count += 1

    @property
    def loss(self) -> float:
        """Fraction of the autopilot's frames lost on the way (from sequence gaps)."""
        total = self.rx_count + self.rx_lost
        return self.rx_lost / total if total else 0.0

    def message(self, msg_type: str) -> Message | None:
        return self.last.get(msg_type)

    def age(self, msg_type: str, now: float) -> float:
        """Seconds since the last ``msg_type`` arrived (inf if never)."""
        t = self.rx.get(msg_type)
        return math.inf if t is None else now - t

    def vehicle_time(self, msg_type: str | None = None) -> float | None:
        """The vehicle's clock (s since boot) stamped on the last ``msg_type`` (default: the
        position message); ``None`` if it has not come or has no ``time_boot_ms``."""
        m = self.last.get(msg_type or self._config.position_message)
        t = getattr(m, "time_boot_ms", None)
        return None if t is None else t / 1000.0

    # --- heartbeat --------------------------------------------------------------------------

    @property
    def heartbeat(self) -> Message:
        return self.last["HEARTBEAT"]

    @property
    def autopilot(self) -> int:
        return int(self.heartbeat.autopilot)

    @property
    def autopilot_name(self) -> str:
        return autopilot_name(self.autopilot)

    @property
    def mav_type(self) -> int:
        return int(self.heartbeat.type)

    @property
    def armed(self) -> bool:
        return bool(self.heartbeat.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def custom_mode(self) -> int:
        return int(self.heartbeat.custom_mode)

    @property
    def mode(self) -> str:
        hb = self.heartbeat
        return mode_name(hb.autopilot, hb.type, hb.custom_mode)

    @property
    def system_status(self) -> int:
        return int(self.heartbeat.system_status)

    # --- telemetry --------------------------------------------------------------------------

    @property
    def battery(self) -> tuple[float | None, float | None]:
        """(voltage V, remaining %) from BATTERY_STATUS, else SYS_STATUS; None if unknown."""
        bs = self.last.get("BATTERY_STATUS")
        if bs is not None:
            cells = [c for c in bs.voltages if c != 0xFFFF]
            volts = sum(cells) / 1000.0 if cells else None
            rem = None if bs.battery_remaining < 0 else float(bs.battery_remaining)
            return volts, rem
        ss = self.last.get("SYS_STATUS")
        if ss is not None:
            volts = None if ss.voltage_battery == 0xFFFF else ss.voltage_battery / 1000.0
            rem = None if ss.battery_remaining < 0 else float(ss.battery_remaining)
            return volts, rem
        return None, None

    @property
    def yaw(self) -> float | None:
        """Yaw from the last ATTITUDE (rad), None if none came."""
        att = self.last.get("ATTITUDE")
        return None if att is None else float(att.yaw)

    def state_ned(self) -> tuple[float, float, float, float, float, float] | None:
        """(north, east, down, vn, ve, vd) in the mission frame, or None before any position."""
        cfg = self._config
        if cfg.source == "local":
            lp = self.last.get("LOCAL_POSITION_NED")
            if lp is None:
                return None
            return (lp.x, lp.y, lp.z, lp.vx, lp.vy, lp.vz)
        gp = self.last.get("GLOBAL_POSITION_INT")
        if gp is None:
            return None
        n, e, d = cfg.to_mission_frame(gp.lat * 1e-7, gp.lon * 1e-7, gp.alt * 1e-3)
        return (float(n), float(e), float(d), gp.vx * 0.01, gp.vy * 0.01, gp.vz * 0.01)

    def health(self, now: float, policy: HealthPolicy | None = None) -> LinkHealth:
        return classify(
            now,
            self.rx.get("HEARTBEAT"),
            self.rx.get(self._config.position_message),
            policy or self._config.health,
        )

    def __repr__(self) -> str:
        return f"Vehicle(link={self.link}, sysid={self.sysid}, compid={self.compid})"


class FleetTable:
    """The fleet's per-tick state as preallocated columns, one row per vehicle, written as the
    messages arrive (row 0 is nobody's: always NaN / False, the row of an unknown vehicle).

    ``pos`` (rows, 6): the position message's raw fields, LOCAL_POSITION_NED ``x, y, z, vx,
    vy, vz`` (m, m/s) or GLOBAL_POSITION_INT ``lat, lon, alt, vx, vy, vz`` (degE7, mm, cm/s);
    ``vehicle_time`` its ``time_boot_ms`` / 1000; ``pos_rx`` / ``hb_rx`` the receive times of
    the last position message / HEARTBEAT (NaN: never); ``armed`` from the last HEARTBEAT;
    ``yaw`` from the last ATTITUDE (rad). ``updaters`` maps a message type to the function that
    writes it, ``update(row, msg, now) -> bool``: the link layer calls it for those types only;
    False: the frame failed the sanity or clock check of the row's :class:`VehicleGuard`
    (``guards[row]``), was counted there and written nowhere.
    """

    __slots__ = ("_limits", "armed", "capacity", "config", "guards", "hb_rx", "pos", "pos_rx",
                 "rows", "updaters", "vehicle_time", "yaw")  # fmt: skip

    def __init__(
        self, position_message: str, capacity: int = 64, config: FleetConfig | None = None
    ) -> None:
        self.config = cfg = config or FleetConfig()
        self.guards: list[VehicleGuard] = [VehicleGuard(cfg.clock_bound_s)]  # row 0: nobody's
        o = cfg.origin or GeoOrigin(0.0, 0.0, 0.0)
        # (range m, altitude m, speed m/s) squared where compared squared, and the global
        # frame's: origin in degE7, m per degE7 north and east, origin altitude
        r, a, v = cfg.max_range_m, cfg.max_altitude_m, cfg.max_speed_m_s
        m_per_e7 = 1e-7 * math.pi / 180.0 * EARTH_RADIUS_M
        self._limits = (r, r * r, a, v * v, o.lat_deg * 1e7, o.lon_deg * 1e7, m_per_e7,
                        m_per_e7 * math.cos(math.radians(o.lat_deg)), o.alt_m)  # fmt: skip
        self.rows = 1  # row 0: nobody
        self.capacity = 0
        nan = math.nan
        self.pos: FloatArray = np.full((0, 6), nan)
        self.vehicle_time: FloatArray = np.full(0, nan)
        self.pos_rx: FloatArray = np.full(0, nan)
        self.hb_rx: FloatArray = np.full(0, nan)
        self.yaw: FloatArray = np.full(0, nan)
        self.armed: BoolArray = np.zeros(0, dtype=bool)
        self._grow(max(capacity, 2))
        glob = position_message == "GLOBAL_POSITION_INT"
        on_position = self._on_global if glob else self._on_local
        self.updaters: dict[str, Callable[[int, Message, float], bool]] = {
            position_message: on_position,
            "HEARTBEAT": self._on_heartbeat,
            "ATTITUDE": self._on_attitude,
        }

    def _grow(self, capacity: int) -> None:
        old, nan = self.capacity, math.nan

        def extend(a: Any, fill: Any) -> Any:
            out = np.full((capacity, *a.shape[1:]), fill, dtype=a.dtype)
            out[:old] = a
            return out

        self.pos = extend(self.pos, nan)
        self.vehicle_time = extend(self.vehicle_time, nan)
        self.pos_rx = extend(self.pos_rx, nan)
        self.hb_rx = extend(self.hb_rx, nan)
        self.yaw = extend(self.yaw, nan)
        self.armed = extend(self.armed, False)
        self.capacity = capacity

    def new_row(self) -> int:
        """A row for a new vehicle (the columns double when full)."""
        if self.rows == self.capacity:
            self._grow(2 * self.capacity)
        row = self.rows
        self.rows += 1
        self.guards.append(VehicleGuard(self.config.clock_bound_s))
        return row

    def guard(self, row: int) -> VehicleGuard:
        return self.guards[row] if row < len(self.guards) else VehicleGuard()

    # The comparisons are written so that NaN fails them (``not (x <= r)``), and inf too.
    def _on_local(self, row: int, m: Message, now: float) -> bool:
        x, y, z, vx, vy, vz = m.x, m.y, m.z, m.vx, m.vy, m.vz
        lim = self._limits
        g = self.guards[row]
        if not (
            x * x + y * y <= lim[1]
            and -lim[2] <= z <= lim[2]
            and vx * vx + vy * vy + vz * vz <= lim[3]
        ):
            return g.bad(now)
        vt = m.time_boot_ms / 1000.0
        if not g.check(vt, now):
            return False
        self.pos[row] = (x, y, z, vx, vy, vz)
        self.vehicle_time[row] = vt
        self.pos_rx[row] = now
        return True

    def _on_global(self, row: int, m: Message, now: float) -> bool:
        lat, lon, alt, vx, vy, vz = m.lat, m.lon, m.alt, m.vx, m.vy, m.vz
        lim = self._limits
        g = self.guards[row]
        dn = (lat - lim[4]) * lim[6]
        de = (lon - lim[5]) * lim[7]
        if not (
            -900_000_000 <= lat <= 900_000_000
            and -1_800_000_000 <= lon <= 1_800_000_000
            and dn * dn + de * de <= lim[1]
            and abs(alt * 1e-3 - lim[8]) <= lim[2]
            and (vx * vx + vy * vy + vz * vz) * 1e-4 <= lim[3]
        ):
            return g.bad(now)
        vt = m.time_boot_ms / 1000.0
        if not g.check(vt, now):
            return False
        self.pos[row] = (lat, lon, alt, vx, vy, vz)
        self.vehicle_time[row] = vt
        self.pos_rx[row] = now
        return True

    def _on_heartbeat(self, row: int, m: Message, now: float) -> bool:
        self.hb_rx[row] = now
        self.armed[row] = bool(m.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)
        return True

    def _on_attitude(self, row: int, m: Message, now: float) -> bool:
        yaw = m.yaw
        if not (-7.0 <= yaw <= 7.0):  # rad; NaN and inf fail
            return self.guards[row].bad(now)
        self.yaw[row] = yaw
        return True


class Fleet:
    """Owns every :class:`Vehicle`, keyed by (link, sysid) (no globals; CONTRIBUTING.md rule 5)."""

    def __init__(self, config: FleetConfig | None = None) -> None:
        self.config = config or FleetConfig()
        self._vehicles: dict[VehicleKey, Vehicle] = {}
        self._by_sysid: dict[int, list[Vehicle]] = {}
        self.table = FleetTable(self.config.position_message, config=self.config)
        # snapshot's last refs -> (keys, rows): a control loop asks for the same refs each tick
        self._rows_cache: tuple[tuple[VehicleRef, ...], tuple[VehicleKey | None, ...], Any] | None
        self._rows_cache = None

    # --- membership -------------------------------------------------------------------------

    def add(self, link: int, sysid: int, compid: int, peer: Hashable, now: float) -> Vehicle:
        key = VehicleKey(link, sysid)
        v = self._vehicles.get(key)
        if v is None:
            v = Vehicle(key, compid, peer, self.config, now, self.table, self.table.new_row())
            self._vehicles[key] = v
            self._rows_cache = None  # a bare sysid may now resolve (or be ambiguous)
            self._by_sysid.setdefault(sysid, []).append(v)
        return v

    def __len__(self) -> int:
        return len(self._vehicles)

    def __iter__(self) -> Iterator[Vehicle]:
        return iter(list(self._vehicles.values()))

    def __contains__(self, ref: object) -> bool:
        if isinstance(ref, VehicleKey):
            return ref in self._vehicles
        if isinstance(ref, NetworkRef):
            return any(v.link in ref.links for v in self._by_sysid.get(ref.sysid, ()))
        return isinstance(ref, int) and bool(self._by_sysid.get(ref))

    def keys(self) -> list[VehicleKey]:
        return list(self._vehicles)

    def find(self, ref: VehicleRef) -> Vehicle | None:
        """The vehicle for a key, or for a sysid that is unique; None if unknown.
        FleetError if a bare sysid is on several links."""
        if isinstance(ref, VehicleKey):
            return self._vehicles.get(ref)
        if isinstance(ref, NetworkRef):
            on = [v for v in self._by_sysid.get(ref.sysid, ()) if v.link in ref.links]
            if len(on) > 1:
                raise FleetError(f"two vehicles have sysid {ref.sysid} on one network")
            return on[0] if on else None
        found = self._by_sysid.get(ref)
        if not found:
            return None
        if len(found) > 1:
            links = ", ".join(str(v.link) for v in found)
            raise FleetError(
                f"sysid {ref} is on links {links}; name the link: VehicleKey(link, {ref})"
            )
        return found[0]

    def get(self, ref: VehicleRef) -> Vehicle:
        v = self.find(ref)
        if v is None:
            raise FleetError(f"vehicle {_ref_text(ref)} has not been discovered (no heartbeat)")
        return v

    def matches(self, ref: VehicleRef, link: int, sysid: int) -> bool:
        if isinstance(ref, VehicleKey):
            return ref.link == link and ref.sysid == sysid
        if isinstance(ref, NetworkRef):
            return link in ref.links and ref.sysid == sysid
        return ref == sysid

    # --- the core's view --------------------------------------------------------------------

    def snapshot(self, refs: Sequence[VehicleRef], now: float) -> FleetArrays:
        """The vehicles ``refs`` as arrays (see :class:`FleetArrays`) at receive time ``now``:
        gathers of the fleet's columns (:class:`FleetTable`), the same values as decoding each
        vehicle's last messages, and the health of :func:`classify` row by row."""
        keys, rows = self._rows(refs)
        cfg = self.config
        policy = cfg.health
        t = self.table
        raw = t.pos[rows]
        rt = t.pos_rx[rows]
        alive, fresh = health_masks(now, t.hb_rx[rows], rt, policy)
        if cfg.source == "global":
            north, east, down = cfg.to_mission_frame(
                raw[:, 0] * 1e-7, raw[:, 1] * 1e-7, raw[:, 2] * 1e-3
            )
            vel = raw[:, 3:6] * 0.01
        else:
            north, east, down = raw[:, 0], raw[:, 1], raw[:, 2]
            vel = raw[:, 3:6]
        return FleetArrays(
            keys=keys,
            positions=np.stack([north, east], axis=1),
            velocities=np.ascontiguousarray(vel[:, :2]),
            down=np.asarray(down, dtype=np.float64),
            down_rate=np.ascontiguousarray(vel[:, 2]),
            yaw=t.yaw[rows],
            vehicle_time=t.vehicle_time[rows],
            receive_time=rt,
            fresh=fresh,
            alive=alive,
            armed=t.armed[rows],
        )

    def _rows(
        self, refs: Sequence[VehicleRef]
    ) -> tuple[tuple[VehicleKey | None, ...], npt.NDArray[np.intp]]:
        """The keys and table rows of ``refs`` (row 0 for an unknown one), cached for the last
        ``refs`` until a vehicle is added. FleetError for a bare sysid on several links."""
        refs_t = tuple(refs)
        cached = self._rows_cache
        if cached is not None and cached[0] == refs_t:
            return cached[1], cached[2]
        found = [self.find(r) for r in refs_t]
        keys = tuple(None if v is None else v.key for v in found)
        rows = np.array([0 if v is None else v.row for v in found], dtype=np.intp)
        self._rows_cache = (refs_t, keys, rows)
        return keys, rows

    def healths(self, now: float) -> list[tuple[VehicleKey, LinkHealth]]:
        """Every vehicle's :meth:`Vehicle.health` at ``now``, from the columns in one pass."""
        vs = list(self._vehicles.values())
        rows = np.fromiter((v.row for v in vs), dtype=np.intp, count=len(vs))
        return list(zip((v.key for v in vs), self._healths(rows, now), strict=True))

    def health_of(self, refs: Sequence[VehicleRef], now: float) -> list[LinkHealth]:
        """:meth:`Vehicle.health` of each of ``refs`` at ``now`` (LOST if unknown), from the
        columns in one pass (a sweep of 1000 vehicles costs what one vehicle's did)."""
        return self._healths(self._rows(refs)[1], now)

    def _healths(self, rows: npt.NDArray[np.intp], now: float) -> list[LinkHealth]:
        t = self.table
        alive, fresh = health_masks(now, t.hb_rx[rows], t.pos_rx[rows], self.config.health)
        return [_BY_MASKS[c] for c in (alive.astype(np.intp) + fresh).tolist()]


#: ``alive + fresh`` (fresh implies alive) -> the health, as :func:`classify` names it
_BY_MASKS = (LinkHealth.LOST, LinkHealth.STALE, LinkHealth.OK)


def _ref_text(ref: VehicleRef) -> str:
    if isinstance(ref, VehicleKey):
        return f"{ref.sysid} on link {ref.link}"
    if isinstance(ref, NetworkRef):
        return f"{ref.sysid} on links {', '.join(map(str, ref.links))}"
    return str(ref)
