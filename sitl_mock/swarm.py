"""The Python API of the mock: a :class:`Swarm` of vehicles in one asyncio process.

::

    async with Swarm(SwarmConfig(count=3, speedup=10.0)) as swarm:
        url = swarm.urls(2)["mavsdk"]          # udpout://127.0.0.1:PORT
        await swarm.wait_sim_time(5.0, timeout=5.0)
        swarm.faults(2).set(loss=0.2)
        print(swarm.true_state().positions, swarm.counters(2))

The simulation clock advances in fixed steps of ``1 / sim_rate_hz`` sim seconds, each step
scheduled at ``wall0 + k * dt / speedup``; if the CPU cannot keep up, the sim clock falls behind
(``lag_s``) rather than taking larger steps. Vehicles are keyed by sysid (or by number 1..N
for more than 255 vehicles, see :meth:`SwarmConfig.vehicle_keys`).
"""

from __future__ import annotations

import asyncio
import contextlib
import heapq
import math
import random
import time
from collections import Counter
from collections.abc import Callable
from types import TracebackType
from typing import Any

import numpy as np

from gcs_alliance.core.dynamics import norms
from gcs_alliance.errors import LinkError, UsageError
from sitl_mock import physics, plane_physics
from sitl_mock.codec import ATTITUDE, LOCAL_POSITION_NED, FrameParser, boot_ms
from sitl_mock.config import SwarmConfig
from sitl_mock.faults import plan_delivery
from sitl_mock.geo import FlatEarth
from sitl_mock.handles import FaultHandle, TrueState
from sitl_mock.inbound import Inbound
from sitl_mock.personality import PERSONALITIES
from sitl_mock.streams import STREAMS, StreamTable
from sitl_mock.transport import TcpLink, UdpLink, open_udp
from sitl_mock.vehicle import BATTERY_ENDURANCE_S, SimContext, Vehicle

#: Checks that need not run every step (loiter timers, failsafes, upload resends), per sim s.
SLOW_TICK_HZ = 5.0
#: A loop that falls behind its wall schedule catches up at most this much sim time (s) in a
#: burst, the rest is lag: a host that stalls the process (a loaded machine) must not compress
#: vehicle time, or at 20x a 0.3 s stall would be 6 s of sim time without the ground station's
#: heartbeat, past a 5 s GCS-loss failsafe, whatever the ground station did.
MAX_CATCH_UP_SIM_S = 1.0
#: Counters every vehicle reports (0 until they happen); see docs/sitl-mock.md.
COUNTER_NAMES = (
    "rx_datagrams", "rx_bytes", "rx_frames", "rx_good_bytes", "rx_bad_crc", "rx_bad_frames",
    "rx_bad_bytes", "rx_garbage_bytes", "rx_truncated", "rx_truncated_bytes", "rx_unknown",
    "rx_parser_errors", "rx_wrong_target", "rx_ignored", "rx_dropped_by_fault", "rx_while_dead",
    "tx_frames", "tx_datagrams", "dropped_by_fault", "duplicated_by_fault", "commands",
    "commands_refused", "commands_unsupported", "setpoints_accepted", "setpoints_rejected",
    "setpoints_ignored_mode", "setpoint_timeouts", "params_set", "params_unknown",
    "handler_errors", "mission_faults_fired", "mission_uploads_abandoned",
    "mission_items_unexpected", "mission_items_reached", "gcs_failsafes", "fence_breaches",
    "crashes", "died", "rx_unsigned", "rx_bad_signature", "rx_replayed",
)  # fmt: skip
_MSGID_LPN = 32
_MSGID_ATT = 30


class Swarm(Inbound):
    """A mock swarm (see the module docstring). Start with ``async with`` or :meth:`start`."""

    def __init__(self, cfg: SwarmConfig) -> None:
        self.cfg = cfg
        self.personality = PERSONALITIES[cfg.autopilot]
        inits = cfg.vehicle_inits()
        self.keys: tuple[int, ...] = tuple(cfg.vehicle_keys())
        n = len(inits)
        self.n = n
        self.state = physics.FleetState(n)
        self._t = 0.0
        self._rng = np.random.default_rng(cfg.seed)
        self._ctx = SimContext(
            cfg=cfg,
            personality=self.personality,
            state=self.state,
            streams=StreamTable(n, cfg.stream_rates, self._rng, self.personality.name),
            geo=FlatEarth(cfg.origin),
            now=lambda: self._t,
            wall=time.monotonic,
            battery=np.ones(n),
            drain=np.zeros(n),
            sp_deadline=np.full(n, math.inf),
            wp_active=np.zeros(n, dtype=bool),
            wp_radius=np.full(n, 2.0),
            armed=np.zeros(n, dtype=bool),
            boot=np.zeros(n),
            hang_up=self._hang_up,
        )
        self.connected = np.zeros(n, dtype=bool)
        self.alive = np.ones(n, dtype=bool)
        self.vehicles: list[Vehicle] = [
            Vehicle(
                i,
                self.keys[i],
                init,
                self._ctx,
                self._emitter(i),
                random.Random(cfg.seed * 100_003 + i),
            )
            for i, init in enumerate(inits)
        ]
        self._by_key = {k: v for k, v in zip(self.keys, self.vehicles, strict=True)}
        self.networks = max(v.init.network for v in self.vehicles) + 1
        self._net_by_sysid = [{} for _ in range(self.networks)]
        for v in self.vehicles:
            self._net_by_sysid[v.init.network][v.sysid] = v
        self._udp: list[UdpLink] = []
        self._tcp: list[TcpLink] = []
        self._udp_of: list[UdpLink | None] = [None] * n
        self._tcp_of: list[TcpLink | None] = [None] * n
        self._parsers: list[FrameParser] = [FrameParser(v.counters) for v in self.vehicles]
        self.shared_counters: Counter[str] = Counter()
        self._net_parsers = [FrameParser(self.shared_counters) for _ in range(self.networks)]
        self._waiters: list[tuple[float, int, asyncio.Future[None]]] = []
        self._waiter_seq = 0
        self._delayed: list[tuple[float, int, Callable[..., None], tuple[Any, ...]]] = []
        self._delayed_seq = 0
        self._task: asyncio.Task[None] | None = None
        self._failure: BaseException | None = None
        self.lag_s = 0.0
        self.steps = 0

    # -- lifecycle --------------------------------------------------------------------------
    async def __aenter__(self) -> Swarm:
        await self.start()
        return self

    async def __aexit__(
        self, et: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        await self.stop()

    async def start(self) -> None:
        """Open every vehicle's ports and start the simulation clock."""
        if self._task is not None:
            raise UsageError("swarm already started")
        try:
            await self._open_links()
        except LinkError:  # a port in use, already one line naming it
            await self._close_links()
            raise
        except OSError as exc:
            await self._close_links()
            raise LinkError(f"cannot open the mock's ports: {exc}") from exc
        self._task = asyncio.get_running_loop().create_task(self._run(), name="sitl_mock")

    async def stop(self) -> None:
        task, self._task = self._task, None
        if task is not None:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task
        await self._close_links()
        self._fail_waiters(UsageError("swarm stopped"))

    async def run(self) -> None:
        """Start, run until cancelled, stop (for a parent TaskGroup, CONTRIBUTING.md rule 6)."""
        await self.start()
        try:
            assert self._task is not None
            await asyncio.shield(self._task)
        finally:
            await self.stop()

    async def _open_links(self) -> None:
        cfg = self.cfg
        host = cfg.host
        if cfg.shared:
            for net in range(self.networks):
                port = cfg.base_port + net if cfg.base_port else 0
                link = await open_udp(host, port, self._shared_handler(net), cfg.client_timeout_s)
                self._udp.append(link)
                for v in self._net_by_sysid[net].values():
                    self._udp_of[v.index] = link
        else:
            for i in range(self.n):
                port = cfg.base_port + i if cfg.base_port else 0
                link = await open_udp(host, port, self._datagram_handler(i), cfg.client_timeout_s)
                self._udp.append(link)
                self._udp_of[i] = link
        if cfg.tcp:
            for i in range(self.n):
                tcp = TcpLink(self._tcp_handler(i))
                await tcp.start(host, self._udp_of[i].port if cfg.base_port else 0)  # type: ignore[union-attr]
                self._tcp.append(tcp)
                self._tcp_of[i] = tcp

    def _hang_up(self, i: int) -> None:
        """Close vehicle ``i``'s TCP connections, after what was written (UDP clients stay)."""
        tcp = self._tcp_of[i]
        for w in list(tcp.writers if tcp is not None else ()):
            w.close()

    async def _close_links(self) -> None:
        for link in self._udp:
            link.close()
        for tcp in self._tcp:
            await tcp.close()
        self._udp.clear()
        self._tcp.clear()

    # -- API --------------------------------------------------------------------------------
    @property
    def sim_time(self) -> float:
        return self._t

    @property
    def ports(self) -> dict[int, int]:
        """UDP port of each vehicle, by key."""
        return {k: link.port for k, link in zip(self.keys, self._udp_of, strict=True) if link}

    @property
    def tcp_ports(self) -> dict[int, int]:
        return {k: t.port for k, t in zip(self.keys, self._tcp_of, strict=True) if t}

    def vehicle(self, key: int) -> Vehicle:
        try:
            return self._by_key[key]
        except KeyError:
            raise UsageError(
                f"no vehicle {key} in this swarm (keys {self.keys[0]}..{self.keys[-1]})"
            ) from None

    def urls(self, key: int) -> dict[str, str]:
        """Connection URLs of a vehicle. The vehicle listens; clients send first (udpout)."""
        v = self.vehicle(key)
        port = self.ports[key]
        host = self.cfg.host
        urls = {"pymavlink": f"udpout:{host}:{port}", "mavsdk": f"udpout://{host}:{port}"}
        tcp = self._tcp_of[v.index]
        if tcp is not None:
            urls["pymavlink_tcp"] = f"tcp:{host}:{tcp.port}"
            urls["mavsdk_tcp"] = f"tcpout://{host}:{tcp.port}"
        return urls

    def network_urls(self) -> list[dict[str, str]]:
        """One entry per network of shared ports (``SwarmConfig.networks``): its name, its
        URLs as the ground station gives them, and how many vehicles it has."""
        host = self.cfg.host
        out = []
        for k, members in enumerate(self._net_by_sysid):
            first = next(iter(members.values()))
            port = self.ports[self.keys[first.index]]
            out.append(
                {
                    "name": self.cfg.network_name(k),
                    "pymavlink": f"udpout:{host}:{port}",
                    "mavsdk": f"udpout://{host}:{port}",
                    "vehicles": str(len(members)),
                    "sysids": f"{min(members)}..{max(members)}",
                }
            )
        return out

    def counters(self, key: int) -> dict[str, int]:
        """Every counter of :data:`COUNTER_NAMES` (0 if it never happened), and any other."""
        v = self.vehicle(key)
        out: dict[str, int] = dict.fromkeys(COUNTER_NAMES, 0)
        out.update(v.counters)
        out.update(v.mission.counters)
        return out

    def faults(self, key: int | None = None) -> FaultHandle:
        return FaultHandle(self, list(self.vehicles) if key is None else [self.vehicle(key)])

    def true_state(self) -> TrueState:
        s = self.state
        return TrueState(
            sim_time=self._t,
            keys=self.keys,
            sysids=tuple(v.sysid for v in self.vehicles),
            positions=s.pos.copy(),
            velocities=s.vel.copy(),
            yaw=s.yaw.copy(),
            armed=self._ctx.armed.copy(),
            alive=self.alive.copy(),
            airborne=s.airborne.copy(),
            battery=self._ctx.battery.copy(),
            modes=tuple(v.mode.name for v in self.vehicles),
        )

    async def wait_sim_time(self, t: float, timeout: float | None = None) -> None:
        """Wait until the sim clock reaches ``t`` (event-driven); TimeoutError after ``timeout``
        wall seconds."""
        if self._failure is not None:
            raise self._failure
        if self._t >= t:
            return
        if self._task is None:
            raise UsageError("swarm not running")
        fut: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        self._waiter_seq += 1
        heapq.heappush(self._waiters, (t, self._waiter_seq, fut))
        async with asyncio.timeout(timeout):
            await fut

    def _fail_waiters(self, exc: BaseException) -> None:
        for _, _, fut in self._waiters:
            if not fut.done():
                fut.set_exception(exc)
        self._waiters.clear()

    # -- outbound ---------------------------------------------------------------------------
    def _emitter(self, i: int) -> Any:
        def emit(frame: bytes) -> None:
            v = self.vehicles[i]
            if v.signing is not None:
                frame = v.signing.sign(frame)
            c = v.counters
            f = v.faults
            if v.dead:
                c["dropped_by_fault"] += 1
                return
            if f.perfect_link:
                self._send_now(i, frame)
                return
            delays = plan_delivery(f, v.rng, self._t)
            if not delays:
                c["dropped_by_fault"] += 1
                return
            if len(delays) > 1:
                c["duplicated_by_fault"] += 1
            for d in delays:
                if d <= 0:
                    self._send_now(i, frame)
                else:
                    self._later(d, self._send_now, i, frame)

        return emit

    def _wall(self, sim_s: float) -> float:
        return sim_s / self.cfg.speedup if math.isfinite(self.cfg.speedup) else 0.0

    def _send_now(self, i: int, frame: bytes) -> None:
        c = self.vehicles[i].counters
        c["tx_frames"] += 1
        udp = self._udp_of[i]
        if udp is not None:
            c["tx_datagrams"] += udp.send(frame)
        tcp = self._tcp_of[i]
        if tcp is not None:
            tcp.send(frame)

    # -- the simulation loop ----------------------------------------------------------------
    async def _run(self) -> None:
        try:
            await self._loop()
        except asyncio.CancelledError:
            raise
        except BaseException as exc:  # surface a crash to every waiter, then to stop()
            self._failure = exc
            self._fail_waiters(exc)
            raise

    async def _loop(self) -> None:
        loop = asyncio.get_running_loop()
        cfg = self.cfg
        dt = 1.0 / cfg.sim_rate_hz
        wall_dt = self._wall(dt)
        catch_up_s = self._wall(MAX_CATCH_UP_SIM_S)
        wall0 = loop.time()
        slow_every = max(1, round(cfg.sim_rate_hz / SLOW_TICK_HZ))
        next_expiry = time.monotonic() + 1.0
        k = 0
        while True:
            if wall_dt > 0:
                delay = wall0 + (k + 1) * wall_dt - loop.time()
                if delay < -catch_up_s:
                    self.lag_s += -delay - catch_up_s
                    wall0 += -delay - catch_up_s
                await asyncio.sleep(max(delay, 0.0))
            else:
                await asyncio.sleep(0)
            k += 1
            self._step(dt, slow=k % slow_every == 0)
            now = time.monotonic()
            if now >= next_expiry:
                next_expiry = now + 1.0
                self._expire_clients(now)

    def _expire_clients(self, now: float) -> None:
        for link in self._udp:
            link.expire_clients(now)
        for i in range(self.n):
            udp, tcp = self._udp_of[i], self._tcp_of[i]
            self.connected[i] = bool(
                (udp is not None and udp.clients) or (tcp is not None and tcp.writers)
            )

    def _step(self, dt: float, slow: bool) -> None:
        s = self.state
        ctx = self._ctx
        self._t += dt
        t = self._t
        self.steps += 1
        ev = physics.step(s, dt, plane_physics.step_planes)
        for i in ev.takeoff_done.tolist():
            self.vehicles[i].on_takeoff_done()
        for i in ev.touched_down.tolist():
            self.vehicles[i].on_touchdown()
        for i in np.flatnonzero(ctx.sp_deadline <= t).tolist():
            self.vehicles[i].on_setpoint_timeout()
        if ctx.wp_active.any():
            d = norms(s.pos[:, :2] - s.target_pos[:, :2])
            vert_ok = np.abs(s.pos[:, 2] - s.target_pos[:, 2]) <= np.maximum(
                2.0, 0.1 * ctx.wp_radius
            )
            for i in np.flatnonzero(ctx.wp_active & (d <= ctx.wp_radius) & vert_ok).tolist():
                self.vehicles[i].on_target_reached()
        ctx.battery -= dt * (ctx.armed / BATTERY_ENDURANCE_S + ctx.drain)
        np.maximum(ctx.battery, 0.0, out=ctx.battery)
        if slow:
            wall = time.monotonic()
            for v in self.vehicles:
                if v.faults.die_at is not None and not v.dead and v.faults.dead(t):
                    self._kill(v)
                v.slow_tick(t, wall)
        self._stream(t)
        if self._delayed:
            self._run_delayed(t)
        self._wake(t)

    def _kill(self, v: Vehicle) -> None:
        v.dead = True
        self.alive[v.index] = False
        v.counters["died"] = 1
        s = self.state
        s.ctrl[v.index] = physics.Ctrl.GROUND  # a dead vehicle is out of the sky for good
        s.vel[v.index] = 0.0
        self._ctx.sp_deadline[v.index] = math.inf
        self._ctx.wp_active[v.index] = False

    def _stream(self, t: float) -> None:
        eligible = self.connected & self.alive
        if not eligible.any():
            return
        for j, rows in self._ctx.streams.due(t, eligible):
            msgid = STREAMS[j].msgid
            if msgid == _MSGID_LPN:
                self._stream_local_position(rows, t)
            elif msgid == _MSGID_ATT:
                self._stream_attitude(rows, t)
            else:
                for v in (self.vehicles[i] for i in rows.tolist()):
                    if (m := v.build(msgid)) is not None:
                        v.send(m)

    def _stream_local_position(self, rows: np.ndarray, t: float) -> None:
        s = self.state
        tbs = boot_ms(self._ctx.boot, rows, t)
        values = np.concatenate([s.pos[rows], s.vel[rows]], axis=1).tolist()
        for i, tb, row in zip(rows.tolist(), tbs, values, strict=True):
            v = self.vehicles[i]
            v.send_frame(LOCAL_POSITION_NED.pack(v.encoder.next_seq(), v.sysid, 1, (tb, *row)))

    def _stream_attitude(self, rows: np.ndarray, t: float) -> None:
        s = self.state
        tbs = boot_ms(self._ctx.boot, rows, t)
        roll, pitch = physics.attitude(s)
        yaw = (s.yaw[rows] + np.pi) % (2 * np.pi) - np.pi
        zeros = np.zeros(len(rows))
        values = np.stack(
            [roll[rows], pitch[rows], yaw, zeros, zeros, s.yaw_rate[rows]], 1
        ).tolist()
        for i, tb, row in zip(rows.tolist(), tbs, values, strict=True):
            v = self.vehicles[i]
            v.send_frame(ATTITUDE.pack(v.encoder.next_seq(), v.sysid, 1, (tb, *row)))

    def _wake(self, t: float) -> None:
        w = self._waiters
        while w and w[0][0] <= t:
            _, _, fut = heapq.heappop(w)
            if not fut.done():
                fut.set_result(None)
