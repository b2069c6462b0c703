"""Commands to the vehicles of a :class:`~gcs_alliance.link.network.Network`, as
``net.commands``: COMMAND_LONG / COMMAND_INT through the retry cycle of
:mod:`gcs_alliance.link.commands`, and the vehicle actions built on it (set mode, arm, take off,
land, the role modes of the Ctrl-C path, message intervals and the telemetry request made on
discovery).

Acks. Every COMMAND_ACK naming us (target_system and target_component each 0 or ours:
:meth:`VehicleCommands.names_us`) goes to the inbox of the command waiting for it, matched by
(link, sysid, compid, command); the inbox is registered before the first send, so an early ack
is never lost. Concurrent identical commands to one
vehicle are serialised (one lock per key). Commands are named by pymavlink's ``MAV_CMD_*``
constants, never by number; :func:`~gcs_alliance.link.codec.command_name` names them in errors.

Time. Every wait here (for an ack, for a heartbeat to show a mode or the armed bit) is timed
by the ``timer`` passed in (:data:`~gcs_alliance.link.commands.Timer`, default
``asyncio.timeout``), so a test can step the retry cycle on a virtual clock.

Everything here goes through the network's public API: ``fleet``, ``config``, ``send``,
``on_message``, ``on_vehicle``, ``expecting``, ``spawn`` and ``now``.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections import deque
from collections.abc import Collection, Iterable
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.core.health import HealthChange, LinkHealth
from gcs_alliance.errors import CommandError
from gcs_alliance.fleet.modes import (
    HOLD_TARGET_ROLES,
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    MAV_AUTOPILOT_PX4,
    MAV_MODE_FLAG_SAFETY_ARMED,
    MAV_TYPE_FIXED_WING,
    ModeRole,
    mode_name,
    mode_request,
    role_mode,
)
from gcs_alliance.fleet.state import Vehicle, VehicleKey, VehicleRef
from gcs_alliance.link import messages as msgs
from gcs_alliance.link.codec import MAVLinkMessage, command_name, message_id, result_name
from gcs_alliance.link.commands import (
    MAV_RESULT_ACCEPTED,
    CommandPhase,
    RetryPolicy,
    Timer,
    run_command,
)
from gcs_alliance.link.link import Link
from gcs_alliance.link.messages import OutMessage

if TYPE_CHECKING:
    from gcs_alliance.link.expectation import Expectation
    from gcs_alliance.link.network import Network

log = logging.getLogger(__name__)

#: (link id, sysid, compid, command): what a COMMAND_ACK is matched by
AckKey = tuple[int, int, int, int]
ONLY_ACCEPTED: tuple[int, ...] = (MAV_RESULT_ACCEPTED,)
#: A refusal's reason: the vehicle's STATUSTEXTs (severity up to WARNING) from this long before
#: the refusing COMMAND_ACK to this long after it (s; ArduPilot sends "PreArm: ..." / "Arm: ..."
#: within ~30 ms of the ACK, docs/mavlink.md). Only a refusal waits, and only until one came.
REASON_BEFORE_S, REASON_AFTER_S = 0.3, 0.5
MAV_SEVERITY_WARNING = 4


#: Vehicles whose discovery-time telemetry requests are in flight at once: a fleet of 1000
#: found in one second would otherwise send its 1000 x 12 SET_MESSAGE_INTERVALs together, and
#: many time out behind the fleet's own telemetry (measured: 1000 vehicles on 4 shared ports).
TELEMETRY_REQUESTS_IN_FLIGHT = 64
#: A vehicle whose heartbeat comes but whose position stream stopped (a reboot: ArduCopter
#: forgets its message intervals, docs/mavlink.md) is asked for its telemetry again, at most
#: this many times per stale spell, this many wall seconds apart.
RE_REQUESTS, RE_REQUEST_EVERY_S = 5, 2.0


class VehicleCommands:
    """Commands and vehicle actions over a network (``net.commands``; the network makes one).

    ``timer`` times every wait (see the module's doc). ``stats`` counts ``commands``,
    ``transmissions``, ``accepted``, ``refused``, ``timeouts``, ``shown`` (a mode or arm
    change the heartbeat showed before any ack came, :meth:`_run_until_shown`) and
    ``telemetry_requests_failed`` (also in ``net.counters["commands"]``).
    """

    def __init__(self, net: Network, *, timer: Timer = asyncio.timeout) -> None:
        self._net = net
        self._timer = timer
        self._acks: dict[AckKey, asyncio.Queue[int]] = {}
        self._locks: dict[AckKey, asyncio.Lock] = {}
        self.stats: dict[str, int] = {
            "commands": 0, "transmissions": 0, "accepted": 0, "refused": 0, "timeouts": 0,
            "shown": 0, "telemetry_requests_failed": 0, "telemetry_re_requests": 0,
        }  # fmt: skip
        #: (link id, sysid) -> recent (time, text) of its STATUSTEXTs, and a wake-up for each
        self._texts: dict[tuple[int, int], deque[tuple[float, str]]] = {}
        self._text_seen: dict[tuple[int, int], asyncio.Event] = {}
        net.on_message("COMMAND_ACK", self._on_ack)
        net.on_message("STATUSTEXT", self._on_statustext)
        # the telemetry requests made on discovery, a few vehicles at a time (issue 13)
        self._telemetry_gate = asyncio.Semaphore(TELEMETRY_REQUESTS_IN_FLIGHT)
        net.on_vehicle(self._on_vehicle)
        net.on_health_change(self._on_health)
        self._re_requesting: set[VehicleKey] = set()

    # --- the retry cycle --------------------------------------------------------------------

    async def command(
        self,
        ref: VehicleRef,
        command: int,
        p1: float = 0.0,
        p2: float = 0.0,
        p3: float = 0.0,
        p4: float = 0.0,
        p5: float = 0.0,
        p6: float = 0.0,
        p7: float = 0.0,
        *,
        compid: int | None = None,
        accept: Collection[int] = ONLY_ACCEPTED,
        policy: RetryPolicy | None = None,
    ) -> int:
        """Send a COMMAND_LONG through the retry cycle; the MAV_RESULT if it is in ``accept``,
        else CommandError(sysid, command name, result name) (result "TIMEOUT" if no ack)."""
        v = self._net.fleet.get(ref)
        target = v.compid if compid is None else compid
        message = msgs.command_long(
            v.sysid, command, (p1, p2, p3, p4, p5, p6, p7), target_component=target
        )
        return await self._run(v, message, target, accept, policy)

    async def command_int(
        self,
        ref: VehicleRef,
        command: int,
        *,
        frame: int,
        params: tuple[float, ...] = (),
        x: int = 0,
        y: int = 0,
        z: float = 0.0,
        compid: int | None = None,
        accept: Collection[int] = ONLY_ACCEPTED,
        policy: RetryPolicy | None = None,
    ) -> int:
        """As :meth:`command`, with COMMAND_INT (lat/lon as degE7 ``x``/``y``)."""
        v = self._net.fleet.get(ref)
        target = v.compid if compid is None else compid
        message = msgs.command_int(
            v.sysid, command, frame=frame, params=params, x=x, y=y, z=z, target_component=target
        )
        return await self._run(v, message, target, accept, policy)

    async def _run(
        self,
        v: Vehicle,
        message: OutMessage,
        compid: int,
        accept: Collection[int] = ONLY_ACCEPTED,
        policy: RetryPolicy | None = None,
    ) -> int:
        """Run a COMMAND_LONG/COMMAND_INT (its ``command`` field names it) to ``v`` through
        the cycle, its ack expected from ``compid``."""
        net = self._net
        command = int(message["command"])
        key = (v.link, v.sysid, compid, command)
        stats = self.stats
        stats["commands"] += 1

        async def send(m: OutMessage) -> None:
            stats["transmissions"] += 1
            await net.send(v.key, m)

        lock = self._locks.setdefault(key, asyncio.Lock())
        async with lock:
            inbox: asyncio.Queue[int] = asyncio.Queue(16)
            self._acks[key] = inbox  # registered before the first send
            try:
                policy = policy or net.config.retry
                state = await run_command(send, inbox, message, policy, self._timer)
            finally:
                del self._acks[key]
        name = command_name(command)
        if state.phase is CommandPhase.TIMED_OUT:
            stats["timeouts"] += 1
            tries = f"{state.attempt} tr{'y' if state.attempt == 1 else 'ies'}"
            if state.in_progress_acks:
                detail = f"IN_PROGRESS, then no final COMMAND_ACK after {tries}"
            else:
                detail = f"no COMMAND_ACK after {tries}"
            raise CommandError(v.sysid, name, "TIMEOUT", detail)
        assert state.result is not None
        if state.result not in accept:
            stats["refused"] += 1
            reason = await self._reason(v, net.now())
            raise CommandError(v.sysid, name, result_name(state.result), reason=reason)
        stats["accepted"] += 1
        return state.result

    def _on_ack(self, m: MAVLinkMessage, link: Link) -> None:
        if not self.names_us(m):
            return  # an ack for another ground station (QGC beside us, MAVProxy forwarded)
        hdr = m._header
        inbox = self._acks.get((link.id, hdr.srcSystem, hdr.srcComponent, m.command))
        if inbox is None:
            return
        if inbox.full():
            inbox.get_nowait()
        inbox.put_nowait(int(m.result))

    def names_us(self, m: MAVLinkMessage) -> bool:
        """A COMMAND_ACK's MAVLink 2 targets name us: target_system and target_component each 0
        (a MAVLink 1 ack has neither field: both read 0) or ours. ArduPilot and PX4 answer to
        the command's sender (ArduCopter 4.7: 255/190 for a command from 255/190), so the ack
        of another ground station's command, seen here through a shared link or a ``--forward``
        relay, names that station and never completes ours (docs/mavlink.md "Commands")."""
        cfg = self._net.config
        system = int(getattr(m, "target_system", 0) or 0)
        component = int(getattr(m, "target_component", 0) or 0)
        return system in (0, cfg.gcs_sysid) and component in (0, cfg.gcs_compid)

    def _on_statustext(self, m: MAVLinkMessage, link: Link) -> None:
        if int(m.severity) > MAV_SEVERITY_WARNING:
            return
        raw = m.text
        text = raw.decode("utf-8", "replace") if isinstance(raw, bytes) else str(raw)
        key = (link.id, m._header.srcSystem)
        one_line = " ".join(text.strip("\x00").split())  # the CLI prints a refusal in one line
        self._texts.setdefault(key, deque(maxlen=16)).append((self._net.now(), one_line))
        seen = self._text_seen.pop(key, None)
        if seen is not None:
            seen.set()

    async def _reason(self, v: Vehicle, t_ack: float) -> str:
        """The vehicle's STATUSTEXTs from REASON_BEFORE_S before the refusing ack; if none came,
        the first within REASON_AFTER_S after it (waited for, wall time). "" if none."""
        key = (v.link, v.sysid)

        def texts() -> list[str]:
            recent = self._texts.get(key, ())
            found = [t for when, t in recent if when >= t_ack - REASON_BEFORE_S and t]
            return list(dict.fromkeys(found))

        found = texts()
        if not found:
            seen = self._text_seen.setdefault(key, asyncio.Event())
            try:
                async with asyncio.timeout(REASON_AFTER_S):
                    await seen.wait()
            except TimeoutError:
                return ""
            found = texts()
        return "; ".join(found)

    # --- vehicle actions --------------------------------------------------------------------

    async def set_mode(self, ref: VehicleRef, mode: str, *, timeout: float | None = None) -> None:
        """Switch mode (MAV_CMD_DO_SET_MODE with the autopilot's numbers) and wait until the
        vehicle's heartbeat shows it; CommandError if refused, unknown or not reached."""
        net = self._net
        v = net.fleet.get(ref)
        name = command_name(mavlink.MAV_CMD_DO_SET_MODE)
        wanted = mode.strip().upper()
        try:
            custom, sub = mode_request(v.autopilot, v.mav_type, wanted)
        except ValueError as exc:
            raise CommandError(v.sysid, name, "UNKNOWN_MODE", str(exc)) from None

        def shows_mode(hb: MAVLinkMessage) -> bool:
            return bool(
                hb._header.srcComponent == v.compid
                and mode_name(hb.autopilot, hb.type, hb.custom_mode) == wanted
            )

        with net.expecting("HEARTBEAT", shows_mode, ref=v.key) as exp:
            await self._run_until_shown(v, msgs.do_set_mode(v.sysid, custom, sub), exp)
            try:
                await self._shown(exp, timeout)
            except TimeoutError:
                raise CommandError(
                    v.sysid, name, "MODE_NOT_REACHED", f"wanted {wanted}, heartbeat shows {v.mode}"
                ) from None

    async def arm(
        self,
        ref: VehicleRef,
        *,
        arm: bool = True,
        force: bool = False,
        timeout: float | None = None,
    ) -> None:
        """Arm (or disarm) with MAV_CMD_COMPONENT_ARM_DISARM and wait until the heartbeat
        shows it; CommandError if refused or not shown (``NOT_ARMED``, ``NOT_DISARMED``)."""
        net = self._net
        v = net.fleet.get(ref)
        name = command_name(mavlink.MAV_CMD_COMPONENT_ARM_DISARM)

        def shows(hb: MAVLinkMessage) -> bool:
            armed = bool(hb.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)
            return bool(hb._header.srcComponent == v.compid and armed == arm)

        with net.expecting("HEARTBEAT", shows, ref=v.key) as exp:
            await self._run_until_shown(v, msgs.arm(v.sysid, arm=arm, force=force), exp)
            try:
                await self._shown(exp, timeout)
            except TimeoutError:
                raise CommandError(v.sysid, name, "NOT_ARMED" if arm else "NOT_DISARMED") from None

    async def _run_until_shown(self, v: Vehicle, message: OutMessage, exp: Expectation) -> None:
        """Run a mode or arm command whose effect ``exp`` watches for in the heartbeat: the
        heartbeat showing it before any ack came answers the command too (the resends stop,
        counted as ``shown``). ArduPilot and PX4 act on the first copy that arrives; on a lossy
        link each of its acks can still be lost, and a command that took effect is not
        "unanswered" (docs/mavlink.md "Commands"). A refusal or a timeout raises as from
        :meth:`command`."""
        run = asyncio.ensure_future(self._run(v, message, v.compid))
        try:
            await asyncio.wait((run, exp.future), return_when=asyncio.FIRST_COMPLETED)
        finally:
            if not run.done():
                run.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await run
        if not run.cancelled():
            run.result()  # the ack came first: its verdict (or the timeout)
            return
        self.stats["shown"] += 1

    async def _shown(self, exp: Expectation, timeout: float | None) -> None:
        """Wait for the heartbeat ``exp`` expects: ``timeout`` s, default ``mode_timeout_s``;
        TimeoutError if it did not come."""
        async with self._timer(self._net.config.mode_timeout_s if timeout is None else timeout):
            await asyncio.shield(exp.future)

    async def takeoff(self, ref: VehicleRef, altitude_m: float) -> int:
        """MAV_CMD_NAV_TAKEOFF to ``altitude_m`` above the vehicle. ArduPilot: p7 is that
        relative altitude (in GUIDED). PX4: p7 is AMSL, so it is the vehicle's
        GLOBAL_POSITION_INT altitude plus ``altitude_m``; without one, NaN params make PX4 use
        its MIS_TAKEOFF_ALT (docs/mavlink.md "Commands")."""
        v = self._net.fleet.get(ref)
        alt: float | None = altitude_m
        if v.autopilot == MAV_AUTOPILOT_PX4:
            gp = v.message("GLOBAL_POSITION_INT")
            alt = None if gp is None else gp.alt / 1000.0 + altitude_m
        return await self._run(v, msgs.takeoff(v.sysid, alt), v.compid)

    async def land(self, ref: VehicleRef) -> int:
        """MAV_CMD_NAV_LAND at the vehicle's position."""
        v = self._net.fleet.get(ref)
        return await self._run(v, msgs.land(v.sysid), v.compid)

    async def set_role_mode(
        self, refs: Iterable[VehicleRef] | None = None, role: ModeRole = "brake"
    ) -> dict[VehicleKey, str]:
        """Put vehicles (default: every one not LOST) in the mode playing ``role`` for their
        autopilot (``brake``: ArduCopter BRAKE, PX4 HOLD; ``hold``: ArduPilot GUIDED plus a
        position-hold target, :meth:`hold_position`; PX4 HOLD = AUTO.LOITER), concurrently.
        Never raises: returns vehicle -> "OK" or the error text (for the Ctrl-C / fatal-error
        path)."""
        fleet, now = self._net.fleet, self._net.now()
        if refs is None:
            targets = [v for v in fleet if v.health(now) is not LinkHealth.LOST]
        else:
            targets = [fleet.get(r) for r in refs]

        async def one(v: Vehicle) -> str:
            try:
                await self.enter_role(v.key, role)
            except (CommandError, ValueError) as exc:
                return str(exc)
            return "OK"

        results = await asyncio.gather(*(one(v) for v in targets))
        return {v.key: r for v, r in zip(targets, results, strict=True)}

    async def enter_role(self, ref: VehicleRef, role: ModeRole) -> str:
        """Put one vehicle in the mode playing ``role`` (see :meth:`set_role_mode`) and wait
        until its heartbeat shows it; returns the mode's name. CommandError if it is refused,
        not answered or not reached; ValueError if its autopilot has no mode for the role."""
        v = self._net.fleet.get(ref)
        # (ArduPlane's hold is LOITER: it would use only the altitude of a position target)
        target = (
            role in HOLD_TARGET_ROLES
            and v.autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA
            and v.mav_type != MAV_TYPE_FIXED_WING
        )
        mode = role_mode(v.autopilot, role, v.mav_type)
        # the target is where the vehicle is now: sent at once if it is already guided (it
        # stops now, not after the mode's ack), and again once the mode is shown
        hold = None
        if target:  # no position yet: GUIDED alone (it brakes and holds, docs)
            with contextlib.suppress(ValueError):
                hold = self.hold_message(v.key)
        if hold is not None and v.mode == mode:
            await self._net.send(v.key, hold)
        await self.set_mode(v.key, mode)
        if hold is not None:
            await self.hold_position(v.key, message=hold)
        return mode

    async def hold_position(
        self, ref: VehicleRef, *, message: OutMessage | None = None, repeats: int = 3
    ) -> None:
        """Send a position-hold target (:meth:`hold_message`, or ``message``) ``repeats`` times
        0.1 s apart in case one is lost. In GUIDED, ArduCopter flies there and stays: a
        position target has no guided timeout (docs/mavlink.md)."""
        hold = self.hold_message(ref) if message is None else message
        for i in range(repeats):
            if i:
                await asyncio.sleep(0.1)
            await self._net.send(ref, hold)

    def hold_message(self, ref: VehicleRef) -> OutMessage:
        """A position-only SET_POSITION_TARGET_LOCAL_NED (mask 0x0DF8) at the vehicle's last
        LOCAL_POSITION_NED (its own frame: position and altitude); without one, the same as
        SET_POSITION_TARGET_GLOBAL_INT at its last GLOBAL_POSITION_INT (relative altitude).
        ValueError if it reported neither."""
        net = self._net
        v = net.fleet.get(ref)
        lp, gp = v.message("LOCAL_POSITION_NED"), v.message("GLOBAL_POSITION_INT")
        if lp is not None:
            return msgs.set_position_target_local_ned(
                v.sysid,
                time_boot_ms=net.time_boot_ms(),
                position=(float(lp.x), float(lp.y), float(lp.z)),
                target_component=v.compid,
            )
        if gp is not None:
            return msgs.set_position_target_global_int(
                v.sysid,
                time_boot_ms=net.time_boot_ms(),
                lat_int=int(gp.lat),
                lon_int=int(gp.lon),
                alt_m=gp.relative_alt / 1000.0,
                target_component=v.compid,
            )
        raise ValueError(f"vehicle {v.sysid}: no position reported, cannot hold it there")

    # --- telemetry rates --------------------------------------------------------------------

    async def set_message_interval(
        self, ref: VehicleRef, msg_type: str, rate_hz: float | None
    ) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL for one message (``None`` default rate, 0 off)."""
        v = self._net.fleet.get(ref)
        m = msgs.set_message_interval(v.sysid, message_id(msg_type), rate_hz)
        return await self._run(v, m, v.compid)

    async def request_telemetry(
        self, ref: VehicleRef, rates_hz: Iterable[tuple[str, float]] | None = None
    ) -> dict[str, str]:
        """Ask for each (message, Hz) — default: the vehicle's link's ``telemetry_hz``, else
        ``config.telemetry_hz`` — concurrently; returns message -> "ACCEPTED" or the error text
        (never raises for a refusal)."""
        if rates_hz is None:
            link_rates = self._net.link(self._net.fleet.get(ref).link).telemetry_hz
            rates_hz = self._net.config.telemetry_hz if link_rates is None else link_rates
        rates = list(rates_hz)

        async def one(name: str, hz: float) -> str:
            try:
                await self.set_message_interval(ref, name, hz)
                return "ACCEPTED"
            except CommandError as exc:
                self.stats["telemetry_requests_failed"] += 1
                return exc.result

        results = await asyncio.gather(*(one(n, hz) for n, hz in rates))
        return {n: r for (n, _), r in zip(rates, results, strict=True)}

    def _on_vehicle(self, v: Vehicle) -> None:
        # A vehicle is discovered on a link, and links exist only while the network runs.
        cfg = self._net.config
        if cfg.request_telemetry and cfg.telemetry_hz:
            self._net.spawn(self._request_telemetry(v))

    def _on_health(self, change: HealthChange) -> None:
        """Heartbeat fresh, position stream gone (STALE) after positions had come: ask again."""
        cfg = self._net.config
        key = change.key
        if change.after is not LinkHealth.STALE or not (cfg.request_telemetry and cfg.telemetry_hz):
            return
        if not isinstance(key, VehicleKey) or key in self._re_requesting:
            return
        v = self._net.fleet.find(key)
        if v is None or v.rx.get(cfg.fleet.position_message) is None:
            return  # never had positions: the request made at discovery is still on its way
        self._re_requesting.add(key)
        self._net.spawn(self._re_request(v))

    async def _re_request(self, v: Vehicle) -> None:
        try:
            for _ in range(RE_REQUESTS):
                if v.health(self._net.now()) is not LinkHealth.STALE:
                    return
                log.info("vehicle %d: position stream stopped, asking for telemetry again", v.sysid)
                self.stats["telemetry_re_requests"] += 1
                await self._request_telemetry(v)
                await asyncio.sleep(RE_REQUEST_EVERY_S)
        finally:
            self._re_requesting.discard(v.key)

    async def _request_telemetry(self, v: Vehicle) -> None:
        async with self._telemetry_gate:
            results = await self.request_telemetry(v.key)
        refused = {k: r for k, r in results.items() if r != "ACCEPTED"}
        if refused:
            log.warning("vehicle %d: message intervals not set: %s", v.sysid, refused)


__all__ = ["VehicleCommands"]
