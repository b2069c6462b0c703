"""The mission file's typed model (issue: mission file; docs/algorithm.md §4, 5 and 10).

A mission YAML is parsed and validated once, at the edge, into these frozen models; nothing
downstream sees a raw dict (CONTRIBUTING.md rule 12). Units are in the field names: ``_m`` metres,
``_s`` seconds, ``_mps`` m/s, ``_mps2`` m/s^2, ``_deg`` degrees, ``_hz`` hertz. Positions are
``[north, east]`` in metres about ``origin`` (the mission frame, docs/algorithm.md §2).

The format is documented field by field in ``docs/mission-format.md``.
"""

from __future__ import annotations

from enum import StrEnum
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationInfo,
    field_validator,
    model_validator,
)

from gcs_alliance.core.fence import self_intersections, signed_area

Position = tuple[float, float]
PositiveFloat = Annotated[float, Field(gt=0)]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class VehicleKind(StrEnum):
    """Airframe: a fixed-wing keeps its speed in [v_min, v_max]; a multirotor may stop."""

    FIXED_WING = "fixed_wing"
    MULTIROTOR = "multirotor"


class Origin(_Model):
    """Geodetic origin of the mission frame (NED about this point)."""

    lat_deg: float = Field(ge=-90.0, le=90.0)
    lon_deg: float = Field(ge=-180.0, le=180.0)
    alt_m: float = Field(default=0.0, ge=-500.0, le=9000.0, description="AMSL altitude")

    @property
    def triple(self) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, alt_m), the form :mod:`gcs_alliance.core.geodesy` takes."""
        return (self.lat_deg, self.lon_deg, self.alt_m)


#: How many ids each network has in :attr:`Mission.ids` (a sysid is at most 255).
NETWORK_ID_STRIDE = 1000
NetworkName = Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.-]+$")]


class Vehicle(_Model):
    """One vehicle of the fleet: its MAVLink system id on its network, where it starts, what it
    is. Its identity is (``network``, ``sysid``): ``network`` names one of the file's
    ``networks`` (None: the mission has none, or exactly one)."""

    sysid: int = Field(ge=1, le=255)
    start_m: Position
    kind: VehicleKind = VehicleKind.FIXED_WING
    url: str | None = Field(default=None, min_length=1)
    network: NetworkName | None = None


class NetworkSpec(_Model):
    """A named link group (one shared UDP port, a set of ports, a serial radio): the URLs the
    ground station opens for it. Each network has its own sysids 1..255."""

    urls: tuple[str, ...] = Field(min_length=1)

    @model_validator(mode="before")
    @classmethod
    def _shorthand(cls, data: Any) -> Any:
        # ``name: URL`` and ``name: [URL, ...]`` are short for ``name: {urls: [...]}``
        if isinstance(data, str):
            return {"urls": [data]}
        if isinstance(data, list | tuple):
            return {"urls": list(data)}
        return data

    @field_validator("urls")
    @classmethod
    def _non_empty(cls, urls: tuple[str, ...]) -> tuple[str, ...]:
        for u in urls:
            if not u.strip():
                raise ValueError("a URL must not be empty")
        dup = sorted({u for u in urls if urls.count(u) > 1})
        if dup:
            raise ValueError(f"duplicate URL {dup[0]!r}")
        return urls


FormationShape = Literal[
    "v", "line", "column", "echelon", "zigzag", "wedge", "circle", "grid", "offsets"
]


class Formation(_Model):
    """A formation: slots for n members at ``spacing_m`` about the formation's reference.

    ``heading_deg`` is the direction of flight the formation is laid out for (0 = north,
    90 = east). ``arm_angle_deg`` (v, wedge, echelon) is the angle of the arms from the heading:
    below 90 the arms reach forward (the open end of the V leads, as in the paper's start),
    above 90 they trail (a classic V with its apex leading). ``offsets_m`` gives explicit slots
    (shape ``offsets``).
    """

    shape: FormationShape
    spacing_m: PositiveFloat = 100.0
    heading_deg: float = 0.0
    arm_angle_deg: float = Field(default=135.0, gt=0.0, lt=180.0)
    offsets_m: tuple[Position, ...] | None = None

    @model_validator(mode="after")
    def _offsets_when_explicit(self) -> Formation:
        if self.shape == "offsets" and not self.offsets_m:
            raise ValueError("shape 'offsets' needs offsets_m: a list of [north, east] slots")
        if self.shape != "offsets" and self.offsets_m is not None:
            raise ValueError(f"offsets_m is only for shape 'offsets', not '{self.shape}'")
        return self


class Task(_Model):
    """What an alliance does at its objective, for ``duration_s`` of vehicle time."""

    kind: Literal["orbit", "hold"] = "orbit"
    duration_s: PositiveFloat
    orbit_radius_m: PositiveFloat = 300.0
    orbit_direction: Literal["clockwise", "anticlockwise"] = "clockwise"


class Objective(_Model):
    """A stationary mission place O_k needing ``required_uavs`` UAVs (docs/algorithm.md §1, 5).

    It becomes active when a UAV comes within ``detection_radius_m`` of it, or at
    ``activation_time_s`` of mission time, whichever comes first (at least one is needed).
    """

    name: str = Field(min_length=1)
    position_m: Position
    required_uavs: int = Field(ge=1)
    detection_radius_m: PositiveFloat | None = None
    activation_time_s: float | None = Field(default=None, ge=0.0)
    zone_radius_m: PositiveFloat
    task: Task
    formation: Formation = Formation(shape="line", spacing_m=100.0)

    @model_validator(mode="after")
    def _has_trigger(self) -> Objective:
        if self.detection_radius_m is None and self.activation_time_s is None:
            raise ValueError("needs detection_radius_m or activation_time_s (or both)")
        if self.task.kind == "orbit" and self.task.orbit_radius_m >= self.zone_radius_m:
            raise ValueError(
                f"task.orbit_radius_m ({self.task.orbit_radius_m:g}) must be smaller than "
                f"zone_radius_m ({self.zone_radius_m:g})"
            )
        return self


class Regroup(_Model):
    """Where the alliances meet after their tasks, and the fleet's final formation."""

    position_m: Position
    radius_m: PositiveFloat = 600.0
    formation: Formation
    settle_time_s: PositiveFloat = Field(
        default=60.0, description="time the final formation must hold its tolerance"
    )
    formation_tolerance_m: PositiveFloat = Field(
        default=2.0, description="mean pair formation error that counts as settled"
    )
    max_final_time_s: PositiveFloat = Field(
        default=600.0, description="time allowed from the merge to a settled final formation"
    )


class Parameters(_Model):
    """The algorithm's parameters (docs/algorithm.md §10, paper Table 1), SI units."""

    d_wing_m: PositiveFloat = 6.0
    d_expect_m: PositiveFloat = 290.0
    lambda_c: float = Field(default=1.2, ge=1.0, description="d_commu = lambda_c * d_expect")
    v_min_mps: float = Field(default=40 / 3.6, ge=0.0, description="fixed-wing minimum speed")
    v_max_mps: PositiveFloat = 60 / 3.6
    u_max_mps2: PositiveFloat = 1.5
    cruise_speed_mps: PositiveFloat = 12.5
    dt_s: PositiveFloat = Field(default=1.0, description="discrete step of eq. (5)")
    a_potential: float = Field(default=5.0, ge=0.0, description="potential gain a (energy)")
    b_repulsion: float = Field(default=4.0, ge=0.0, description="repulsion force gain b")
    alpha: float = Field(default=6.0, ge=0.0)
    beta: float = Field(default=5.0, ge=0.0)
    h: float = Field(default=0.2, ge=0.0, lt=1.0)
    lambda_1: float = Field(default=0.5, ge=0.0, description="position coordination gain, s^-2")
    lambda_2: float = Field(default=5.0, ge=0.0, description="anti-collision gain")
    k_v: float = Field(default=1.0, ge=0.0, description="velocity coordination gain, s^-1")
    k_0: float = Field(default=0.1, ge=0.0, description="pinning-to-leader gain, s^-2")
    sigma_1: float = Field(default=1.0, ge=0.0)
    sigma_2: float = Field(default=1.0, ge=0.0)
    velocity_consensus: Literal["leader", "neighbours"] = "leader"
    d_safe_m: PositiveFloat | None = Field(default=None, description="default 3 * d_wing_m")
    nav_gain_per_s: PositiveFloat = Field(default=0.5, description="leader's velocity gain")
    max_bank_deg: float = Field(
        default=30.0, gt=0.0, lt=90.0, description="fixed-wing bank limit: R = v^2/(g tan)"
    )
    guidance_lookahead_s: PositiveFloat = Field(
        default=10.0, description="fixed-wing guidance look-ahead time"
    )

    @property
    def d_commu_m(self) -> float:
        return self.lambda_c * self.d_expect_m

    @property
    def d_safe(self) -> float:
        return self.d_safe_m if self.d_safe_m is not None else 3.0 * self.d_wing_m

    def eq5_bound_m(self) -> float:
        """Right-hand side of eq. (5): D_wing + v_max^2 / u_max + 2 v_max dt (docs/algorithm.md
        §4)."""
        v, u, dt = self.v_max_mps, self.u_max_mps2, self.dt_s
        return self.d_wing_m + v * v / u + 2.0 * v * dt


class Acppa(_Model):
    """ACPPA's search budget (docs/algorithm.md §6)."""

    ants: int | None = Field(default=None, ge=1, le=10_000, description="None: by fleet size")
    max_rounds: int = Field(default=50, ge=1, le=10_000)
    iterations: int | None = Field(default=None, ge=1, le=1_000, description="None: by size")


class Control(_Model):
    """Control loop: rate in vehicle time (docs/algorithm.md §2)."""

    rate_hz: float = Field(default=10.0, gt=0.0, le=100.0)


class Flight(_Model):
    """Altitudes and the end of the flight."""

    altitude_m: float = Field(default=100.0, gt=0.0, le=5000.0, description="above origin")
    altitude_step_m: float = Field(default=0.0, ge=0.0, description="extra per alliance layer")
    on_done: Literal["hold", "land", "rtl"] = "hold"


class Cruise(_Model):
    """The initial formation and the direction the fleet flies before any objective."""

    formation: Formation
    heading_deg: float = 0.0


class Geofence(_Model):
    """An inclusion polygon and a ceiling (issue 5): nothing may be planned outside it; it is
    uploaded as FENCE items and the ceiling as the autopilot's fence altitude parameter."""

    polygon_m: tuple[Position, ...] = Field(min_length=3, description="[north, east] vertices")
    max_altitude_m: float = Field(gt=0.0, le=10_000.0, description="above the origin")

    @field_validator("polygon_m")
    @classmethod
    def _simple_polygon(cls, polygon: tuple[Position, ...]) -> tuple[Position, ...]:
        crossing = self_intersections(polygon)
        if crossing:
            i, j = crossing[0]
            raise ValueError(f"edges {i} and {j} cross; the polygon must be simple")
        if abs(signed_area(polygon)) < 1.0:
            raise ValueError("the polygon encloses no area (collinear or repeated vertices)")
        return polygon


class Obstacle(_Model):
    """A no-fly zone: a circle (``center_m``, ``radius_m``) or a simple polygon
    (``polygon_m``), grown by ``margin_m``; no vehicle may enter the grown zone (the keep-out
    zone, docs/obstacles.md). Uploaded to the vehicles as an exclusion fence item (the zone
    itself, without the margin)."""

    name: str | None = Field(default=None, min_length=1)
    polygon_m: tuple[Position, ...] | None = Field(
        default=None, min_length=3, description="[north, east] vertices"
    )
    center_m: Position | None = None
    radius_m: PositiveFloat | None = None
    margin_m: float = Field(default=30.0, ge=0.0, le=10_000.0)

    @field_validator("polygon_m")
    @classmethod
    def _simple_polygon(cls, polygon: tuple[Position, ...] | None) -> tuple[Position, ...] | None:
        if polygon is None:
            return None
        crossing = self_intersections(polygon)
        if crossing:
            i, j = crossing[0]
            raise ValueError(f"edges {i} and {j} cross; the polygon must be simple")
        if abs(signed_area(polygon)) < 1.0:
            raise ValueError("the polygon encloses no area (collinear or repeated vertices)")
        return polygon

    @model_validator(mode="after")
    def _one_shape(self) -> Obstacle:
        circle = self.center_m is not None or self.radius_m is not None
        if self.polygon_m is not None and circle:
            raise ValueError("give either polygon_m or center_m and radius_m, not both")
        if self.polygon_m is None and (self.center_m is None or self.radius_m is None):
            raise ValueError("needs polygon_m, or center_m and radius_m")
        return self

    @property
    def is_circle(self) -> bool:
        return self.polygon_m is None


class Avoidance(_Model):
    """How the control law treats the no-fly zones, and the escape from the potential
    field's local minima (docs/obstacles.md). ``escape: false`` is the paper's law with the
    repulsion and the guard only: a stalled alliance stays stalled."""

    escape: bool = True
    stall_time_s: PositiveFloat = Field(
        default=45.0, description="no progress for this long is a stall"
    )
    stall_progress_m: PositiveFloat = Field(
        default=50.0, description="what counts as progress toward the goal"
    )
    influence_m: PositiveFloat = Field(default=150.0, description="repulsion range rho_0")
    repulsion_gain: float = Field(default=1.4e5, ge=0.0, description="eta, m^3/s^2")
    guard_buffer_m: float = Field(default=10.0, ge=0.0, description="turning-circle clearance")
    escape_accept_m: PositiveFloat = Field(default=150.0, description="sub-goal reached within")
    detour_m: PositiveFloat = Field(default=300.0, description="side step with no zone in the way")


class Failsafe(_Model):
    """What each vehicle does on its own when the ground station goes silent (issue 5)."""

    on_gcs_loss: Literal["continue_mission", "rtl", "land", "hold"] = "rtl"
    timeout_s: float = Field(default=5.0, ge=2.0, le=120.0, description="no GCS for this long")


#: The flight modes ``reclaim.modes`` may name: every mode of ArduCopter, ArduPlane and PX4 by
#: its upper-case name (as ``fleet/modes.py`` names them; a test keeps the two equal) except
#: the modes the mission itself flies a vehicle in (GUIDED, OFFBOARD, TAKEOFF).
RECLAIM_MODE_NAMES: frozenset[str] = frozenset({
    "STABILIZE", "ACRO", "ALT_HOLD", "AUTO", "LOITER", "RTL", "CIRCLE", "LAND", "DRIFT",
    "SPORT", "FLIP", "AUTOTUNE", "POSHOLD", "BRAKE", "THROW", "AVOID_ADSB", "GUIDED_NOGPS",
    "SMART_RTL", "FLOWHOLD", "FOLLOW", "ZIGZAG", "SYSTEMID", "AUTOROTATE", "AUTO_RTL",
    "MANUAL", "TRAINING", "FBWA", "FBWB", "CRUISE", "QSTABILIZE", "QHOVER", "QLOITER", "QLAND",
    "QRTL", "QAUTOTUNE", "QACRO", "THERMAL", "ALTCTL", "POSCTL", "STABILIZED", "RATTITUDE",
    "READY", "HOLD", "MISSION", "FOLLOW_ME", "PRECLAND",
})  # fmt: skip
#: The return and landing modes an autopilot's own failsafe switches to (a fence breach, a
#: battery or radio failsafe; ArduCopter's fence breach leaves MAV_STATE ACTIVE, so the mode
#: is all that shows it): ``reclaim`` takes a vehicle back from one only if ``modes`` names it.
FAILSAFE_MODES: frozenset[str] = frozenset(
    {"RTL", "SMART_RTL", "AUTO_RTL", "LAND", "QRTL", "QLAND", "PRECLAND"}
)
_OUR_MODES = ("GUIDED", "OFFBOARD", "TAKEOFF")


class Reclaim(_Model):
    """Take back a vehicle that someone else switched out of the mission's mode (issue 11,
    item 1; docs/ground-station.md "Taking a vehicle back"). Without this section (the
    default) a vehicle that leaves stays with whoever took it."""

    modes: tuple[str, ...] = Field(
        min_length=1, description="the modes a vehicle is taken back from, by name"
    )
    after_s: float = Field(
        default=5.0, ge=0.0, le=600.0, description="vehicle seconds out before it is taken"
    )
    max_times: int = Field(default=1, ge=1, le=100, description="per vehicle, over the run")

    @field_validator("modes")
    @classmethod
    def _known_modes(cls, modes: tuple[str, ...]) -> tuple[str, ...]:
        names = tuple(m.strip().upper() for m in modes)
        for given, name in zip(modes, names, strict=True):
            if name in _OUR_MODES:
                raise ValueError(
                    f"{given!r} is a mode the mission flies in, not one to take a vehicle back "
                    "from; name the modes someone else may switch it to (e.g. LOITER, BRAKE)"
                )
            if name not in RECLAIM_MODE_NAMES:
                raise ValueError(
                    f"{given!r} is not a flight mode of ArduCopter, ArduPlane or PX4 "
                    "(docs/mission-format.md lists them under reclaim)"
                )
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"duplicate modes: {', '.join(dup)}")
        return names


class Signing(_Model):
    """Where the mission's MAVLink 2 signing key is (docs/signing.md): a key file (relative to
    the mission file) or an environment variable, exactly one; never the key itself."""

    key_file: str | None = Field(default=None, min_length=1, description="32 raw bytes or hex")
    key_env: str | None = Field(default=None, pattern=r"^[A-Za-z_][A-Za-z0-9_]*$")

    @model_validator(mode="after")
    def _exactly_one(self) -> Signing:
        if (self.key_file is None) == (self.key_env is None):
            raise ValueError("give exactly one of key_file and key_env")
        return self


class Mission(_Model):
    """A whole mission file."""

    name: str = Field(min_length=1, pattern=r"^[A-Za-z0-9_.-]+$")
    description: str = ""
    seed: int = Field(default=0, ge=0)
    origin: Origin
    networks: dict[NetworkName, NetworkSpec] = Field(
        default_factory=dict, description="named link groups; none: one network"
    )
    fleet: tuple[Vehicle, ...] = Field(min_length=1)
    parameters: Parameters = Parameters()
    acppa: Acppa = Acppa()
    control: Control = Control()
    flight: Flight = Flight()
    cruise: Cruise
    objectives: tuple[Objective, ...] = Field(min_length=1)
    regroup: Regroup
    shortfall: Literal["refuse", "queue"] = Field(
        default="refuse",
        description="refuse a mission whose objectives need more UAVs than the fleet has, "
        "or queue objectives until UAVs free up",
    )
    max_time_s: PositiveFloat = Field(default=3600.0, description="mission timeout, vehicle time")
    geofence: Geofence | None = None
    rally: tuple[Position, ...] = Field(default=(), description="rally points [north, east]")
    failsafe: Failsafe | None = None
    reclaim: Reclaim | None = Field(
        default=None, description="take back a vehicle someone else switched out; none: never"
    )
    obstacles: tuple[Obstacle, ...] = Field(default=(), description="no-fly zones")
    avoidance: Avoidance = Avoidance()
    signing: Signing | None = None

    @field_validator("obstacles")
    @classmethod
    def _unique_obstacle_names(cls, obstacles: tuple[Obstacle, ...]) -> tuple[Obstacle, ...]:
        names = [o.name for o in obstacles if o.name is not None]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"duplicate obstacle names: {', '.join(dup)}")
        return obstacles

    def obstacle_label(self, k: int) -> str:
        """``obstacles[k]`` with its name: how errors and events name a no-fly zone."""
        name = self.obstacles[k].name
        return f"obstacles[{k}] ({name})" if name else f"obstacles[{k}]"

    @field_validator("fleet")
    @classmethod
    def _vehicle_identities(
        cls, fleet: tuple[Vehicle, ...], info: ValidationInfo
    ) -> tuple[Vehicle, ...]:
        """Every vehicle on a declared network (one: the default), each (network, sysid) once,
        every network used by someone; the errors name the vehicle and the network."""
        networks = info.data.get("networks")
        if networks is None:  # the networks section itself is invalid: reported there
            return fleet
        names = list(networks)
        declared = ", ".join(names) if names else "none (the file has no networks section)"
        seen: dict[tuple[str | None, int], int] = {}
        for i, v in enumerate(fleet):
            who = f"fleet[{i}] (sysid {v.sysid})"
            if v.network is not None and v.network not in networks:
                raise ValueError(
                    f"{who}: network {v.network!r} is not declared; networks: {declared}"
                )
            if v.network is None and len(names) > 1:
                raise ValueError(
                    f"{who}: no network; the file declares {len(names)} ({declared}), "
                    "so each vehicle needs network: NAME"
                )
            if names and v.url is not None:
                raise ValueError(
                    f"{who}: url and networks do not mix; the network's URLs are in networks"
                )
            net = v.network if v.network is not None else (names[0] if names else None)
            if (net, v.sysid) in seen:
                on = f" on network {net!r}" if len(names) > 1 else ""
                raise ValueError(
                    f"duplicate sysid {v.sysid}{on} (fleet[{seen[net, v.sysid]}] and fleet[{i}])"
                )
            seen[net, v.sysid] = i
        used = {net for net, _ in seen}
        unused = [n for n in names if n not in used]
        if unused:
            raise ValueError(
                f"network {unused[0]!r} has no vehicle: name it in fleet[].network or remove it"
            )
        return fleet

    def network_of(self, i: int) -> str | None:
        """The network of ``fleet[i]`` (None: the mission declares none)."""
        v = self.fleet[i]
        if v.network is not None:
            return v.network
        return next(iter(self.networks)) if self.networks else None

    @field_validator("objectives")
    @classmethod
    def _unique_names(cls, objectives: tuple[Objective, ...]) -> tuple[Objective, ...]:
        names = [o.name for o in objectives]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"duplicate objective names: {', '.join(dup)}")
        return objectives

    @property
    def ids(self) -> tuple[int, ...]:
        """Each vehicle's id in the mission, unique across networks (the core's and the run
        record's ``sysids``): its sysid on the first network (or with no networks), and
        ``1000 * k + sysid`` on the k-th network of ``networks`` (k from 0), so that a mission
        on one network keeps its sysids as ids."""
        rank = {n: k for k, n in enumerate(self.networks)}
        out = []
        for i, v in enumerate(self.fleet):
            net = self.network_of(i)
            out.append((rank[net] if net is not None else 0) * NETWORK_ID_STRIDE + v.sysid)
        return tuple(out)

    @property
    def sysids(self) -> tuple[int, ...]:
        """The vehicles' ids (:attr:`ids`); on a mission with one network, their sysids."""
        return self.ids

    @property
    def multi_network(self) -> bool:
        return len(self.networks) > 1

    def label(self, i: int) -> str:
        """How a person reads ``fleet[i]``'s identity: ``17``, or ``north/17`` when the
        mission spans several networks."""
        v = self.fleet[i]
        return f"{self.network_of(i)}/{v.sysid}" if self.multi_network else str(v.sysid)

    def labels(self) -> tuple[str, ...]:
        return tuple(self.label(i) for i in range(len(self.fleet)))

    def vehicle(self, vid: int) -> Vehicle:
        """The vehicle whose id (:attr:`ids`) is ``vid``."""
        for v, i in zip(self.fleet, self.ids, strict=True):
            if i == vid:
                return v
        raise KeyError(vid)
