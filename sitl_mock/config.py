"""Configuration of a mock swarm: frozen dataclasses, validated once at construction.

Units are SI and in the names. Positions are NED metres about ``origin`` (the mission frame,
docs/algorithm.md §2): a vehicle that starts at ``start_ned = (n, e, 0)`` reports
``LOCAL_POSITION_NED`` x = n, y = e, so the ground station's positions match the mission.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

from gcs_alliance.errors import UsageError

if TYPE_CHECKING:
    from gcs_alliance.mission.model import Mission

Autopilot = Literal["ardupilot", "px4"]
Kind = Literal["fixed_wing", "multirotor"]
#: How fixed-wing vehicles present themselves: "plane" as ArduPlane / PX4 fixed-wing,
#: "copter" with the swarm's multirotor personality and only fixed-wing dynamics.
FixedWing = Literal["copter", "plane"]

#: docs/algorithm.md §10: speed range [40, 60] km/h, u_max 1.5 m/s^2.
DEFAULT_V_MIN = 40.0 / 3.6
DEFAULT_V_MAX = 60.0 / 3.6
DEFAULT_U_MAX = 1.5
#: Where the vehicles are when nothing says otherwise (a field near Zurich, 488 m AMSL).
DEFAULT_ORIGIN = (47.397742, 8.545594, 488.0)
MAX_VEHICLES = 5000
#: ``stream_rates`` that leave a vehicle sending only what a ground station's control loop
#: reads (HEARTBEAT, SYS_STATUS, GPS_RAW_INT and the position it asks for), as an autopilot's
#: stream parameters would be set for a big fleet (benchmarks/bench_gcs.py's "lean")
LEAN_STREAM_RATES: Mapping[str, float] = {
    name: 0.0
    for name in (
        "GLOBAL_POSITION_INT", "ATTITUDE", "BATTERY_STATUS", "VFR_HUD", "MISSION_CURRENT",
        "POSITION_TARGET_LOCAL_NED", "POSITION_TARGET_GLOBAL_INT", "EXTENDED_SYS_STATE",
        "HOME_POSITION",
    )
}  # fmt: skip
#: Networks (shared ports) one swarm serves, and the stride of their keys (as Mission.ids)
MAX_NETWORKS = 64
NETWORK_KEY_STRIDE = 1000


@dataclass(frozen=True)
class VehicleInit:
    """One vehicle at start: its MAVLink system id, where it stands (NED m), its airframe, and
    its heading (deg, 0 = north; a fixed-wing takes off along it)."""

    sysid: int
    start_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)
    kind: Kind = "multirotor"
    heading_deg: float = 0.0
    #: which of the swarm's networks (shared ports, 0..K-1) the vehicle is on
    network: int = 0

    def __post_init__(self) -> None:
        if not 1 <= self.sysid <= 255:
            raise UsageError(f"sysid must be in 1..255, got {self.sysid}")
        if not 0 <= self.network < MAX_NETWORKS:
            raise UsageError(f"network must be in 0..{MAX_NETWORKS - 1}, got {self.network}")
        if self.kind not in ("fixed_wing", "multirotor"):
            raise UsageError(f"kind must be fixed_wing or multirotor, got {self.kind!r}")
        if len(self.start_ned) != 3 or not all(math.isfinite(v) for v in self.start_ned):
            raise UsageError(f"start_ned must be 3 finite numbers, got {self.start_ned}")


@dataclass(frozen=True)
class SwarmConfig:
    """A whole mock swarm.

    ``count`` vehicles with sysid 1..count on UDP ports ``base_port + i - 1`` (``base_port = 0``
    picks free ports), unless ``vehicles`` lists them explicitly (then ``count`` is ignored).
    ``speedup`` K: the simulation clock runs K times wall time (``math.inf`` = as fast as the
    CPU allows). ``sim_rate_hz`` is the fixed physics rate in simulation time.
    ``v_min`` applies to fixed-wing vehicles only (multirotors have v_min = 0).
    ``stream_rates`` overrides default stream rates by message name (Hz of sim time, 0 = off).
    ``ready_after_s``: sim seconds after boot before GPS fix and pre-arm checks pass.
    ``shared_port``: one UDP port for all vehicles instead of one each; ``tcp``: also serve each
    vehicle over TCP. ``networks`` K > 1: the ``count`` vehicles in K MAVLink networks of
    ``ceil(count / K)``, each a shared UDP port (``base_port + k``) with sysids 1.. of its own
    (vehicles listed in ``vehicles`` say their own ``network``). ``fixed_wing``: ``"plane"``
    presents fixed-wing vehicles as ArduPlane or PX4 fixed-wing (sitl_mock/plane.py; their own
    speeds and limits are the autopilot's parameters, not ``v_min``/``v_max``/``u_max``);
    ``"copter"`` (the default until the ground station speaks fixed-wing) keeps the multirotor
    personality with fixed-wing dynamics.
    """

    count: int = 1
    base_port: int = 0
    speedup: float = 1.0
    autopilot: Autopilot = "ardupilot"
    origin: tuple[float, float, float] = DEFAULT_ORIGIN
    seed: int = 0
    sim_rate_hz: float = 50.0
    vehicles: Sequence[VehicleInit] | None = None
    v_min: float = DEFAULT_V_MIN
    v_max: float = DEFAULT_V_MAX
    u_max: float = DEFAULT_U_MAX
    cruise_speed: float = 12.5
    stream_rates: Mapping[str, float] = field(default_factory=dict)
    ready_after_s: float = 1.0
    shared_port: bool = False
    networks: int = 1
    #: the networks' names (a mission's ``networks``; default ``net1..netK``), for the URLs shown
    network_names: tuple[str, ...] = ()
    tcp: bool = False
    fixed_wing: FixedWing = "copter"
    host: str = "127.0.0.1"
    client_timeout_s: float = 10.0
    #: MAVLink 2 signing key (32 bytes): every vehicle signs its frames and refuses unsigned
    #: ones (sitl_mock/signing.py); never shown in a repr
    signing_key: bytes | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.autopilot not in ("ardupilot", "px4"):
            raise UsageError(f"autopilot must be ardupilot or px4, got {self.autopilot!r}")
        if self.fixed_wing not in ("copter", "plane"):
            raise UsageError(f"fixed_wing must be copter or plane, got {self.fixed_wing!r}")
        if not (self.speedup > 0):
            raise UsageError(f"speedup must be > 0, got {self.speedup}")
        if not (0 < self.sim_rate_hz <= 1000):
            raise UsageError(f"sim_rate_hz must be in (0, 1000], got {self.sim_rate_hz}")
        if not 0 <= self.base_port <= 65535:
            raise UsageError(f"base_port must be in 0..65535, got {self.base_port}")
        if not (0 <= self.v_min <= self.v_max and self.v_max > 0 and self.u_max > 0):
            raise UsageError("need 0 <= v_min <= v_max, v_max > 0 and u_max > 0")
        if not 1 <= self.networks <= MAX_NETWORKS:
            raise UsageError(f"networks must be in 1..{MAX_NETWORKS}, got {self.networks}")
        if self.vehicles is None and self.networks > 1 and -(-self.count // self.networks) > 255:
            raise UsageError(
                f"{self.count} vehicles on {self.networks} networks is more than 255 per "
                f"network: give --networks {-(-self.count // 255)} or more"
            )
        inits = self.vehicle_inits()
        if not inits:
            raise UsageError("a swarm needs at least one vehicle")
        ids = [(v.network, v.sysid) for v in inits]
        if (self.vehicles is not None or self.shared) and len(set(ids)) != len(ids):
            dup = sorted({i for i in ids if ids.count(i) > 1})[0]
            if self.vehicles is None:
                raise UsageError("a shared port holds at most 255 vehicles (one sysid each)")
            raise UsageError(f"duplicate sysid {dup[1]} on network {dup[0]}")
        if not self.shared and any(v.network for v in inits):
            raise UsageError("vehicles on several networks need shared ports (one per network)")
        if self.base_port and not self.shared_port and self.base_port + len(inits) - 1 > 65535:
            raise UsageError("base_port + count - 1 exceeds 65535")
        lat, lon, _alt = self.origin
        if self.signing_key is not None and len(self.signing_key) != 32:
            raise UsageError("a signing key is 32 bytes")
        if not (-90 <= lat <= 90 and -180 <= lon <= 180):
            raise UsageError(f"origin out of range: {self.origin}")

    def vehicle_inits(self) -> list[VehicleInit]:
        """The vehicles, explicit or ``count`` multirotors on a 20 m grid, 100 a row east.

        Beyond 255 vehicles (one port each) sysids wrap, ``1 + (i - 1) % 255``: each port is its
        own MAVLink network (docs/mavlink.md, Identity); the swarm then keys vehicles by number.
        """
        if self.vehicles is not None:
            return list(self.vehicles)
        if not 1 <= self.count <= MAX_VEHICLES:
            raise UsageError(f"count must be in 1..{MAX_VEHICLES}, got {self.count}")
        per = -(-self.count // self.networks)  # vehicles per network, the last may have fewer
        if self.networks > 1:
            return [
                VehicleInit(
                    sysid=1 + (i - 1) % per,
                    start_ned=(20.0 * ((i - 1) // 100), 20.0 * ((i - 1) % 100), 0.0),
                    network=(i - 1) // per,
                )
                for i in range(1, self.count + 1)
            ]
        return [
            VehicleInit(
                sysid=1 + (i - 1) % 255,
                start_ned=(20.0 * ((i - 1) // 100), 20.0 * ((i - 1) % 100), 0.0),
            )
            for i in range(1, self.count + 1)
        ]

    def network_name(self, k: int) -> str:
        """Network ``k``'s name: the mission's, or ``net{k + 1}``."""
        return self.network_names[k] if k < len(self.network_names) else f"net{k + 1}"

    @property
    def shared(self) -> bool:
        """Vehicles share ports: one per network."""
        return self.shared_port or self.networks > 1

    def vehicle_keys(self) -> list[int]:
        """The key of each vehicle in the API: its sysid; on several networks
        ``1000 * network + sysid`` (the mission file's vehicle ids); past 255 vehicles on a
        port each, its number 1..N."""
        inits = self.vehicle_inits()
        if any(v.network for v in inits):
            return [NETWORK_KEY_STRIDE * v.network + v.sysid for v in inits]
        if self.vehicles is not None or len(inits) <= 255:
            return [v.sysid for v in inits]
        return list(range(1, len(inits) + 1))

    @classmethod
    def from_mission(cls, mission: Mission, **overrides: object) -> SwarmConfig:
        """Vehicles (sysid, start, kind, cruise heading), origin and speed limits from a
        validated mission (``gcs_alliance.mission.load_mission``); ``overrides`` win."""
        o = mission.origin
        p = mission.parameters
        rank = {name: k for k, name in enumerate(mission.networks)}
        vehicles = [
            VehicleInit(
                sysid=v.sysid,
                start_ned=(float(v.start_m[0]), float(v.start_m[1]), 0.0),
                kind="fixed_wing" if v.kind.value == "fixed_wing" else "multirotor",
                heading_deg=float(mission.cruise.heading_deg),
                network=rank.get(mission.network_of(i) or "", 0),
            )
            for i, v in enumerate(mission.fleet)
        ]
        kwargs: dict[str, object] = {
            "count": len(vehicles),
            "origin": (o.lat_deg, o.lon_deg, o.alt_m),
            "vehicles": vehicles,
            "v_min": p.v_min_mps,
            "v_max": p.v_max_mps,
            "u_max": p.u_max_mps2,
            "cruise_speed": p.cruise_speed_mps,
            "networks": max(1, len(mission.networks)),
            "network_names": tuple(mission.networks),
            # a declared network is one link group: one shared port
            "shared_port": bool(mission.networks),
        }
        kwargs.update(overrides)
        return cls(**kwargs)  # type: ignore[arg-type]
