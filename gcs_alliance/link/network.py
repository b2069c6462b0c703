"""The :class:`Network`: owns the links, dispatches inbound frames by (link, sysid) into the
:class:`~gcs_alliance.fleet.Fleet`, discovers vehicles, sends our heartbeat, watches link
health, and offers the subscriptions and request/response primitives (``on_message``,
``expecting``/``expect``/``request``) that the commands and the protocol clients (missions,
parameters) build on. Two parts are composed in: ``net.commands``
(:class:`~gcs_alliance.link.vehicle_commands.VehicleCommands`: the command retry cycle and the
vehicle actions) and ``net.setpoints`` (:class:`~gcs_alliance.link.setpoints.Setpoints`). The
API is documented in ``docs/link-layer.md``.

Inbound path (per datagram, the hot path): the link parses the bytes
(:meth:`~gcs_alliance.link.link.Link.parse`); for each message: count it by type, record it on
its vehicle (two dict stores), then the dispatch table: the handler of its type (HEARTBEAT)
and the subscribers of its type if any (COMMAND_ACK: ``net.commands``); every other type is
"record only". Nothing is copied into per-message dicts; decoding of state is done on demand by
:mod:`gcs_alliance.fleet.state`.

Outbound: each :class:`~gcs_alliance.link.link.Link` has a bounded queue for messages that
must all go out and a table of superseded streams (setpoints, heartbeats). One writer task for
the whole network drains the links that have output, so a control tick that streams a setpoint
to each of 1000 links costs one task wake-up, not 1000.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections.abc import Callable, Collection, Coroutine, Hashable, Iterable, Sequence
from functools import partial
from typing import Any

from gcs_alliance.core.health import HealthChange, HealthTracker, LinkHealth
from gcs_alliance.fleet.state import Fleet, Vehicle, VehicleKey, VehicleRef
from gcs_alliance.link import messages as msgs
from gcs_alliance.link.codec import (
    BAD_DATA_TYPE,
    MESSAGE_CLASSES,
    MAVLinkMessage,
    merge_counters,
)
from gcs_alliance.link.commands import Timer
from gcs_alliance.link.config import DEFAULT_TELEMETRY_HZ, NetworkConfig
from gcs_alliance.link.discovery import Discovery
from gcs_alliance.link.expectation import Expectation, Predicate
from gcs_alliance.link.identity import Identity, ImpostorEvent, peer_text
from gcs_alliance.link.link import Link
from gcs_alliance.link.messages import OutMessage
from gcs_alliance.link.setpoints import Setpoints
from gcs_alliance.link.tlog import TlogWriter
from gcs_alliance.link.transports import SINGLE_PEER, Peer, Sink, Transport, make_transport
from gcs_alliance.link.urls import LinkUrl, parse_url
from gcs_alliance.link.vehicle_commands import VehicleCommands

log = logging.getLogger(__name__)

MAV_TYPE_GCS = 6
MAV_AUTOPILOT_INVALID = 8
#: a source that sent nothing for this long loses its parser (and its answers, on udpin)
PEER_IDLE_S = 30.0
#: The heartbeat task looks at ``Network.heartbeat_hz`` again at least this often (wall s).
HEARTBEAT_RECHECK_S = 0.05
_UNKNOWN: Any = object()  # the dispatch table's "not in the dialect"


MessageCallback = Callable[[MAVLinkMessage, "Link"], None]
RelayCallback = Callable[["Link", Vehicle, MAVLinkMessage], None]
TransportFactory = Callable[[LinkUrl, Sink], Transport]
Handler = Callable[["Link", Vehicle | None, MAVLinkMessage, Peer], None]
Clock = Callable[[], float]


class Network:
    """Links, fleet, dispatch, discovery and heartbeat; ``commands`` and ``setpoints`` for
    output to vehicles. Use ``async with Network(cfg) as net`` or run ``net.run()`` in a
    TaskGroup and ``await net.started.wait()``.

    ``clock`` (monotonic seconds) stamps every receive time; ``command_timer`` times the
    commands' waits (:data:`~gcs_alliance.link.commands.Timer`: ``asyncio.timeout``, or a test's
    virtual clock); ``transport_factory(url, sink)`` makes each link's transport (tests put
    in-memory ones in).
    """

    def __init__(
        self,
        config: NetworkConfig | None = None,
        *,
        clock: Clock = time.monotonic,
        command_timer: Timer = asyncio.timeout,
        transport_factory: TransportFactory = make_transport,
    ) -> None:
        self.config = config or NetworkConfig()
        self.fleet = Fleet(self.config.fleet)
        self.started = asyncio.Event()
        self._clock = clock
        self._t0 = clock()
        self._transport_factory = transport_factory
        self._links: list[Link] = []
        self._tg: asyncio.TaskGroup | None = None
        self._tasks: set[asyncio.Task[Any]] = set()
        self._tlog: TlogWriter | None = None
        self._listeners: dict[str, tuple[MessageCallback, ...]] = {}
        self._discovery = Discovery()
        self._discovery_callbacks: list[Callable[[Vehicle], None]] = []
        self._health_callbacks: list[Callable[[HealthChange], None]] = []
        self._sent_callbacks: list[Callable[[OutMessage, Link], None]] = []
        #: called with every frame accepted from a vehicle (the relay, link/forward.py)
        self._relay: RelayCallback | None = None
        self._pending: dict[Link, None] = {}
        self._wake_writer = asyncio.Event()
        self._health = HealthTracker()
        #: who proved to be which vehicle, and the impostors (link/identity.py)
        self.identity = Identity(self._clock)
        self._handlers: dict[str, Handler] = {
            "HEARTBEAT": self._on_heartbeat,
        }
        # CONTRIBUTING.md rule 10: every type of the dialect maps to None (record only) or its
        # dispatcher; a type missing from the table is not in the dialect and is logged once.
        self._dispatch: dict[str, Handler | None] = dict.fromkeys(MESSAGE_CLASSES)
        self._dispatch[BAD_DATA_TYPE] = None
        for t in self._handlers:
            self._rebuild_dispatch(t)
        #: setpoints out: ``net.setpoints.send(ref, ...)``, ``net.setpoints.send_batch(...)``
        self.setpoints = Setpoints(self)
        #: our HEARTBEAT's rate in wall time; the orchestrator raises it to keep >= 1 Hz of the
        #: vehicles' clock (a simulator 20x faster than real time counts its GCS-loss timeout
        #: in its own seconds: orchestrator/flight.py ``pace_heartbeats``)
        self.heartbeat_hz = self.config.heartbeat_hz
        #: commands and vehicle actions: ``net.commands.arm(ref)``, ``.set_mode(ref, "GUIDED")``
        self.commands = VehicleCommands(self, timer=command_timer)

    # --- life cycle -------------------------------------------------------------------------

    async def __aenter__(self) -> Network:
        self._tg = asyncio.TaskGroup()
        await self._tg.__aenter__()
        if self.config.tlog_path is not None:
            self._tlog = TlogWriter(self.config.tlog_path)
        self.spawn(self._heartbeats())
        self.spawn(self._watch_health())
        self.spawn(self._writer())
        self.started.set()
        return self

    async def __aexit__(self, *exc_info: Any) -> None:
        for link in self._links:  # what is queued still goes out, while transports are open
            with contextlib.suppress(Exception):
                link.flush()
        for task in list(self._tasks):
            task.cancel()
        exc = exc_info[1]
        try:
            assert self._tg is not None
            if exc is None or isinstance(exc, asyncio.CancelledError):
                await self._tg.__aexit__(*exc_info)
            else:
                # The body's own error (a CommandError, say) propagates as itself, not wrapped
                # in an ExceptionGroup; our tasks were cancelled above.
                await self._tg.__aexit__(None, None, None)
        finally:
            for link in self._links:
                link.close()
            await asyncio.sleep(0)  # let the transports' connection_lost callbacks run
            if self._tlog is not None:
                self._tlog.close()
            self.started.clear()

    async def run(self) -> None:
        """Serve until cancelled (for a parent TaskGroup)."""
        async with self:
            await asyncio.Event().wait()

    def spawn(self, coro: Coroutine[Any, Any, Any]) -> asyncio.Task[Any]:
        """Run ``coro`` as a task of the network's TaskGroup (cancelled when the network
        stops; its failure is the network's); RuntimeError if the network is not running."""
        if self._tg is None:
            coro.close()
            raise RuntimeError("the Network is not running (use 'async with net' or net.run())")
        task = self._tg.create_task(coro)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)
        return task

    def _mark_pending(self, link: Link) -> None:
        self._pending[link] = None
        self._wake_writer.set()

    async def _writer(self) -> None:
        """One writer for every link: a tick's setpoints to 1000 links cost one wake-up."""
        while True:
            await self._wake_writer.wait()
            self._wake_writer.clear()
            while self._pending:
                pending, self._pending = self._pending, {}
                for link in pending:
                    try:
                        link.flush()
                    except Exception:  # a transport bug must not stop every other link
                        link.counters.tx_errors += 1
                        log.exception("link %d: writing failed", link.id)

    @property
    def links(self) -> list[Link]:
        return list(self._links)

    def link(self, link_id: int) -> Link:
        """The link of that id (``vehicle.link``); IndexError if there is none."""
        return self._links[link_id]

    @property
    def tlog(self) -> TlogWriter | None:
        """The tlog every frame is written to while running (``config.tlog_path``), or None."""
        return self._tlog

    def now(self) -> float:
        """The network's monotonic clock (receive times are on it)."""
        return self._clock()

    def time_boot_ms(self) -> int:
        """Our own boot clock in ms (stamped on setpoints)."""
        return int((self._clock() - self._t0) * 1000.0)

    async def add_link(self, url: str | LinkUrl) -> Link:
        """Open a link (bind/connect now, LinkError if that fails) and start serving it; our
        heartbeat goes out on it at once (a udpout link announces us this way)."""
        parsed = parse_url(url) if isinstance(url, str) else url
        tlog = self._tlog
        cfg = self.config
        link = Link(
            len(self._links),
            parsed,
            identity=(cfg.gcs_sysid, cfg.gcs_compid),
            queue_size=cfg.send_queue_size,
            frame_log=None if tlog is None else tlog.write,
            on_pending=self._mark_pending,
            fast_parse=cfg.fast_parse,
            signing_key=cfg.signing_key,
        )
        link.sent_callbacks.extend(self._sent_callbacks)
        await link.open(self._transport_factory(parsed, partial(self._ingest, link)))
        self._links.append(link)
        self.spawn(link.run())
        link.offer("HEARTBEAT", self._heartbeat)
        return link

    # --- inbound (hot path) -----------------------------------------------------------------

    def _ingest(self, link: Link, data: bytes, peer: Peer) -> None:
        batch = link.parse(data, peer)
        if not batch:
            return
        c = link.counters
        now = self._clock()
        by_type = c.rx_by_type
        vehicles = link.vehicles
        dispatch = self._dispatch
        tlog = self._tlog
        columns = self.fleet.table.updaters  # the types the fleet keeps in its arrays
        signed = link.verifier is not None
        relay = self._relay
        for m in batch:
            t = m._type
            if t == BAD_DATA_TYPE:
                c.rx_malformed += 1
                continue
            if signed and not link.accept(m._msgbuf):  # refused and counted (rule 20)
                continue
            d = dispatch.get(t, _UNKNOWN)
            if d is _UNKNOWN:  # not in the dialect: one counter for every such id (bounded)
                c.rx_unknown += 1
                if c.rx_unknown == 1:
                    log.info("link %d: message %s is not in the dialect (ignored, counted in "
                             "rx_unknown)", link.id, t)  # fmt: skip
                continue
            by_type[t] = by_type.get(t, 0) + 1
            if tlog is not None and t != "SETUP_SIGNING":  # it carries a key (rule 20)
                tlog.write(m._msgbuf)
            hdr = m._header
            v = vehicles.get(hdr.srcSystem)
            if v is None:
                if t == "HEARTBEAT":
                    v = self._discover(link, m, peer, now)
                if v is None:
                    c.rx_unrouted += 1
            elif peer != v.peer and not self._rebind(link, v, m, peer, now):
                continue  # rule 20: only from the address that proved to be the vehicle
            elif hdr.srcComponent == v.compid:
                update = columns.get(t)  # Vehicle.record, inlined
                if update is not None and not update(v.row, m, now):
                    c.rx_rejected += 1  # failed the sanity or clock check: kept nowhere
                    continue
                v.last[t] = m
                v.rx[t] = now
                seq = hdr.seq  # link quality: Vehicle.count_seq, inlined
                gap = (seq - v.seq - 1) & 0xFF
                if gap < 128 and v.seq >= 0:
                    v.rx_lost += gap
                v.seq = seq
                v.rx_count += 1
            if relay is not None and v is not None:
                relay(link, v, m)
            if d is not None:
                d(link, v, m, peer)  # type: ignore[operator]

    def _rebuild_dispatch(self, msg_type: str) -> None:
        """The dispatch table's entry for a type: None (record only, the common case) or one
        function calling the type's handler and then its subscribers, each guarded."""
        handler = self._handlers.get(msg_type)
        listeners = self._listeners.get(msg_type, ())
        if handler is None and not listeners:
            self._dispatch[msg_type] = None
            return

        def dispatch(link: Link, v: Vehicle | None, m: MAVLinkMessage, peer: Peer) -> None:
            if handler is not None:
                try:
                    handler(link, v, m, peer)
                except Exception:
                    link.counters.handler_errors += 1
                    log.exception("handler for %s failed", msg_type)
            for cb in listeners:
                try:
                    cb(m, link)
                except Exception:
                    link.counters.handler_errors += 1
                    log.exception("subscriber of %s failed", msg_type)

        self._dispatch[msg_type] = dispatch

    def _rebind(self, link: Link, v: Vehicle, m: MAVLinkMessage, peer: Peer, now: float) -> bool:
        """A frame for ``v`` from another address: re-bound or an impostor
        (:meth:`Identity.rebind`)."""
        return self.identity.rebind(link, v, m, peer, now, self.config.lost_after_s)

    def on_impostor(self, callback: Callable[[ImpostorEvent], None]) -> None:
        """Call ``callback(event)`` the first time a source sends frames for a vehicle that is
        not its own (``ImpostorEvent(key, peer, msg_type, time)``)."""
        self.identity.callbacks.append(callback)

    @property
    def impostors(self) -> dict[tuple[VehicleKey, Peer], int]:
        return self.identity.impostors

    @property
    def impostor_events(self) -> list[ImpostorEvent]:
        return self.identity.events

    @property
    def rebinds(self) -> int:
        return self.identity.rebinds

    @property
    def impostors_overflow(self) -> int:
        return self.identity.overflow

    def _discover(self, link: Link, hb: MAVLinkMessage, peer: Peer, now: float) -> Vehicle | None:
        if hb.type == MAV_TYPE_GCS or hb.autopilot == MAV_AUTOPILOT_INVALID:
            return None  # another ground station, or a component that is not an autopilot
        if not link.url.listening and peer != SINGLE_PEER:
            link.counters.rx_impostor += 1  # not the address we send to (udpout)
            return None
        link.transport_prove(peer)
        hdr = hb._header
        v = self.fleet.add(link.id, hdr.srcSystem, hdr.srcComponent, peer, now)
        link.vehicles[v.sysid] = v
        v.record("HEARTBEAT", hb, now)
        v.count_seq(hdr.seq)
        log.info("link %d: vehicle %d discovered (%s)", link.id, v.sysid, v.autopilot_name)
        self._discovery.found(v)
        for cb in self._discovery_callbacks:
            try:
                cb(v)
            except Exception:
                link.counters.handler_errors += 1
                log.exception("discovery callback failed")
        return v

    def _on_heartbeat(self, link: Link, v: Vehicle | None, m: MAVLinkMessage, peer: Peer) -> None:
        # Rule 20: a vehicle stays bound to the address that proved it (a forged heartbeat
        # from elsewhere is an impostor and never reaches here for a known vehicle); a
        # listening link answers a source only once it sent a HEARTBEAT.
        if v is None:
            link.transport_prove(peer)

    # --- subscriptions and request/response -------------------------------------------------

    def on_message(self, msg_type: str, callback: MessageCallback) -> Callable[[], None]:
        """Call ``callback(msg, link)`` for every inbound ``msg_type`` (any sysid/compid);
        returns a function that unsubscribes. A callback that raises is logged and counted."""
        self._listeners[msg_type] = (*self._listeners.get(msg_type, ()), callback)
        self._rebuild_dispatch(msg_type)
        return lambda: self.off_message(msg_type, callback)

    def off_message(self, msg_type: str, callback: MessageCallback) -> None:
        # ==, not `is`: a bound method (Expectation._check) is a new object at each access,
        # and with `is` nothing was ever removed (a listener leaked per expectation).
        rest = tuple(cb for cb in self._listeners.get(msg_type, ()) if cb != callback)
        if rest:
            self._listeners[msg_type] = rest
        else:
            self._listeners.pop(msg_type, None)
        self._rebuild_dispatch(msg_type)

    def on_vehicle(self, callback: Callable[[Vehicle], None]) -> None:
        """Call ``callback(vehicle)`` when a vehicle is discovered."""
        self._discovery_callbacks.append(callback)

    def on_sent(self, callback: Callable[[OutMessage, Link], None]) -> None:
        """Call ``callback(message, link)`` right after each frame is handed to a transport,
        on every link, present and future (e.g. to time telemetry-to-setpoint latency)."""
        self._sent_callbacks.append(callback)
        for link in self._links:
            link.sent_callbacks.append(callback)

    def relay_frames(self, callback: RelayCallback | None) -> None:
        """Call ``callback(link, vehicle, message)`` with every frame accepted from a vehicle:
        signed with our key if signing is on, from the address that proved to be the vehicle,
        past the sanity check (any component of the vehicle); None stops it. One relay at a
        time (the forwarder, :mod:`gcs_alliance.link.forward`)."""
        self._relay = callback

    def on_health_change(self, callback: Callable[[HealthChange], None]) -> None:
        """Call ``callback(change)`` on every health transition (checked every
        ``health_interval_s``)."""
        self._health_callbacks.append(callback)

    def expecting(
        self,
        msg_types: str | Collection[str],
        predicate: Predicate | None = None,
        *,
        ref: VehicleRef | None = None,
    ) -> Expectation:
        """Register, now, a wait for the first message of ``msg_types`` from ``ref`` (any
        vehicle if None) that satisfies ``predicate``. Send the request after this."""
        types = (msg_types,) if isinstance(msg_types, str) else tuple(msg_types)
        return Expectation(self, types, predicate, ref)

    async def expect(
        self,
        msg_types: str | Collection[str],
        predicate: Predicate | None = None,
        *,
        ref: VehicleRef | None = None,
        timeout: float,
        send: OutMessage | None = None,
    ) -> MAVLinkMessage:
        """Register a wait, then send ``send`` (to ``ref``) if given, then wait; TimeoutError."""
        with self.expecting(msg_types, predicate, ref=ref) as exp:
            if send is not None:
                if ref is None:
                    raise ValueError("expect(send=...) needs ref, the vehicle to send to")
                await self.send(ref, send)
            return await exp.wait(timeout)

    async def request(
        self,
        ref: VehicleRef,
        message: OutMessage,
        msg_types: str | Collection[str],
        predicate: Predicate | None = None,
        *,
        timeout: float | None = None,
        attempts: int | None = None,
    ) -> MAVLinkMessage:
        """Send ``message`` and wait for the answer, resending after ``timeout`` up to
        ``attempts`` times (defaults: the command policy); TimeoutError when none came."""
        timeout = self.config.command_timeout_s if timeout is None else timeout
        attempts = self.config.command_attempts if attempts is None else attempts
        with self.expecting(msg_types, predicate, ref=ref) as exp:
            for _ in range(attempts):
                await self.send(ref, message)
                with contextlib.suppress(TimeoutError):
                    async with asyncio.timeout(timeout):
                        return await asyncio.shield(exp.future)
        raise TimeoutError(f"no {msg_types} from vehicle {ref} after {attempts} x {timeout} s")

    # --- vehicles ---------------------------------------------------------------------------

    async def wait_vehicle(self, ref: VehicleRef, timeout: float) -> Vehicle:
        """The vehicle, once its heartbeat was seen; FleetError after ``timeout`` s."""
        return (await self.wait_vehicles([ref], timeout))[0]

    async def wait_vehicles(
        self,
        refs: Iterable[VehicleRef],
        timeout: float,
        labels: Sequence[str] | None = None,
    ) -> list[Vehicle]:
        """The vehicles, once each one's heartbeat was seen; FleetError naming the missing
        (by ``labels``, one per ref, if given) after ``timeout`` s (link/discovery.py)."""
        where = ", ".join(str(link.url) for link in self._links) or "no links"
        return await self._discovery.wait(self.fleet.find, refs, timeout, labels, where)

    def health(self, ref: VehicleRef) -> LinkHealth:
        """The vehicle's link health now (a query on its receive times)."""
        return self.fleet.get(ref).health(self._clock())

    # --- outbound ---------------------------------------------------------------------------

    async def send(self, ref: VehicleRef, message: OutMessage) -> None:
        """Send a message to a discovered vehicle (waits for room in its link's queue)."""
        v = self.fleet.get(ref)
        await self._links[v.link].send(message, v.peer)

    def stream(self, ref: VehicleRef, stream: Hashable, message: OutMessage) -> None:
        """Send the newest sample of a superseded stream (non-blocking, drop-oldest)."""
        v = self.fleet.get(ref)
        self._links[v.link].offer((v.sysid, stream), message, v.peer)

    @property
    def _heartbeat(self) -> OutMessage:
        return msgs.heartbeat()

    async def _heartbeats(self) -> None:
        """Our HEARTBEAT at ``heartbeat_hz``, which may change at any time (the failsafe's
        pace follows the vehicles' clock): it is looked at again at least every
        :data:`HEARTBEAT_RECHECK_S`, so that a rate raised from 1 Hz to 40 Hz takes effect at
        once, not after the 1 s sleep begun at the old rate (20 s of a 20x mock's clock: its
        GCS-loss failsafe fired)."""
        hb = self._heartbeat
        clock = asyncio.get_running_loop().time
        last = clock()
        while True:
            period = 1.0 / max(self.heartbeat_hz, 1e-3)
            await asyncio.sleep(max(0.0, min(last + period - clock(), HEARTBEAT_RECHECK_S)))
            if clock() - last < 1.0 / max(self.heartbeat_hz, 1e-3) - 1e-9:
                continue
            last = clock()
            for link in self._links:
                link.offer("HEARTBEAT", hb)

    async def _watch_health(self) -> None:
        next_expiry = self._clock() + PEER_IDLE_S
        while True:
            await asyncio.sleep(self.config.health_interval_s)
            now = self._clock()
            if now >= next_expiry:  # bounded: the sources silent for PEER_IDLE_S are dropped
                next_expiry = now + PEER_IDLE_S
                for link in self._links:
                    link.expire_peers()
            for key, health in self.fleet.healths(now):  # one pass over the columns
                change = self._health.update(key, health)
                if change is None:
                    continue
                log.info("vehicle %d (link %d): %s", key.sysid, key.link, change.event)
                for cb in self._health_callbacks:
                    try:
                        cb(change)
                    except Exception:
                        log.exception("health callback failed")
            if self._tlog is not None:
                self._tlog.flush()

    # --- counters ---------------------------------------------------------------------------

    @property
    def counters(self) -> dict[str, Any]:
        """Everything received, sent, dropped and malformed: ``total`` (summed), ``links``
        (per link id), ``commands`` (``commands.stats``), ``vehicles`` (count)."""
        return {
            "total": merge_counters(link.counters for link in self._links),
            "links": {link.id: link.counters.as_dict() for link in self._links},
            "commands": dict(self.commands.stats),
            "vehicles": len(self.fleet),
            "tlog_records": 0 if self._tlog is None else self._tlog.records,
            # per vehicle: frames dropped by the sanity check, clock outliers, reboots
            "guard": {f"{v.link}:{v.sysid}": v.guard.counts() for v in self.fleet},
            "impostors": {
                f"{k.link}:{k.sysid} from {peer_text(p)}": n for (k, p), n in self.impostors.items()
            },
            "impostor_sources_overflow": self.impostors_overflow,
            "rebinds": self.rebinds,
        }


# NetworkConfig and Expectation live in their own modules; importable from here as before.
__all__ = ["DEFAULT_TELEMETRY_HZ", "Expectation", "Network", "NetworkConfig"]
