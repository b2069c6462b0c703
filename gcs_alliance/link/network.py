"""The :class:`Network`: owns the links, dispatches inbound frames by (link, sysid) into the
:class:`~gcs_alliance.fleet.Fleet`, sends our heartbeat, runs commands through the retry cycle,
and offers the request/response primitives (``expecting``/``expect``) that protocol clients
(missions, parameters) build on. The API is documented in ``docs/link-layer.md``.

Inbound path (per datagram, the hot path): the peer's :class:`FrameParser` parses the bytes;
for each message: count it by type, record it on its vehicle (two dict stores), call the
handler of its type from the dispatch table (HEARTBEAT, COMMAND_ACK; every other type is
"record only"), then the subscribers of its type if any. Nothing is copied into per-message
dicts; decoding of state is done on demand by :mod:`gcs_alliance.fleet.state`.

Outbound: each :class:`Link` has a bounded queue for messages that must all go out (commands,
protocol messages: ``await send()`` waits for room) and a table of superseded streams
(setpoints, heartbeats: a newer sample replaces an unsent older one, and the drop is counted).
One writer task for the whole network drains the links that have output, so a control tick
that streams a setpoint to each of 1000 links costs one task wake-up, not 1000.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import struct
import time
from collections.abc import Callable, Collection, Coroutine, Hashable, Iterable, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from gcs_alliance.errors import CommandError, FleetError
from gcs_alliance.fleet.modes import (
    MAV_AUTOPILOT_PX4,
    MAV_MODE_FLAG_SAFETY_ARMED,
    ModeRole,
    mode_name,
    mode_request,
    role_mode,
)
from gcs_alliance.fleet.state import Fleet, FleetConfig, GeoOrigin, Vehicle, VehicleKey, VehicleRef
from gcs_alliance.link import messages as msgs
from gcs_alliance.link.codec import (
    BAD_DATA_TYPE,
    MESSAGE_CLASSES,
    Encoder,
    FrameParser,
    LinkCounters,
    MAVLinkMessage,
    command_name,
    merge_counters,
    message_id,
    pack_setpoints,
    result_name,
)
from gcs_alliance.link.commands import MAV_RESULT_ACCEPTED, CommandPhase, RetryPolicy, run_command
from gcs_alliance.link.health import HealthChange, HealthPolicy, HealthTracker, LinkHealth
from gcs_alliance.link.messages import OutMessage
from gcs_alliance.link.tlog import TlogWriter
from gcs_alliance.link.transports import Peer, Sink, Transport, make_transport
from gcs_alliance.link.urls import LinkUrl, parse_url

log = logging.getLogger(__name__)

MAV_TYPE_GCS = 6
MAV_AUTOPILOT_INVALID = 8
SETPOINT = "SET_POSITION_TARGET_LOCAL_NED"

DEFAULT_TELEMETRY_HZ: tuple[tuple[str, float], ...] = (
    ("LOCAL_POSITION_NED", 10.0),
    ("GLOBAL_POSITION_INT", 10.0),
    ("ATTITUDE", 10.0),
    ("SYS_STATUS", 1.0),
    ("BATTERY_STATUS", 1.0),
)

MessageCallback = Callable[[MAVLinkMessage, "Link"], None]
Predicate = Callable[[MAVLinkMessage], bool]
TransportFactory = Callable[[LinkUrl, Sink], Transport]
Handler = Callable[["Link", Vehicle | None, MAVLinkMessage, Peer], None]
Clock = Callable[[], float]


@dataclass(frozen=True)
class NetworkConfig:
    """Settings of a :class:`Network` (seconds, hertz; MAVLINK.md for the defaults).

    ``command_attempts`` counts transmissions (3 = MAVSDK's "0.5 s x 3"). ``telemetry_hz``
    is requested with SET_MESSAGE_INTERVAL from each vehicle when it is discovered (if
    ``request_telemetry``). ``origin``/``position_source`` set the mission frame of the fleet
    (see :mod:`gcs_alliance.fleet.state`). ``send_queue_size`` bounds each link's command queue.
    ``fast_parse`` enables the one-frame-datagram fast path of :class:`FrameParser`.
    """

    gcs_sysid: int = 255
    gcs_compid: int = 190
    heartbeat_hz: float = 1.0
    stale_after_s: float = 3.0
    lost_after_s: float = 5.0
    command_timeout_s: float = 0.5
    command_attempts: int = 3
    command_in_progress_timeout_s: float = 3.0
    mode_timeout_s: float = 3.0
    tlog_path: Path | None = None
    telemetry_hz: tuple[tuple[str, float], ...] = DEFAULT_TELEMETRY_HZ
    request_telemetry: bool = True
    origin: GeoOrigin | None = None
    position_source: Literal["local", "global"] | None = None
    geodesy: Literal["wgs84", "flat"] = "wgs84"
    earth_radius_m: float = 6_371_000.0
    send_queue_size: int = 1024
    health_interval_s: float = 0.2
    fast_parse: bool = True

    def __post_init__(self) -> None:
        if not (1 <= self.gcs_sysid <= 255 and 0 <= self.gcs_compid <= 255):
            raise ValueError("gcs_sysid must be 1..255 and gcs_compid 0..255")
        if self.heartbeat_hz <= 0:
            raise ValueError("heartbeat_hz must be > 0")

    @property
    def retry(self) -> RetryPolicy:
        return RetryPolicy(
            self.command_timeout_s, self.command_attempts, self.command_in_progress_timeout_s
        )

    @property
    def fleet(self) -> FleetConfig:
        return FleetConfig(
            origin=self.origin,
            position_source=self.position_source,
            health=HealthPolicy(self.stale_after_s, self.lost_after_s),
            geodesy=self.geodesy,
            earth_radius_m=self.earth_radius_m,
        )


class Link:
    """One connection (a URL): its transport, parsers, vehicles, counters and send queues."""

    def __init__(
        self,
        link_id: int,
        url: LinkUrl,
        encoder: Encoder,
        queue_size: int,
        frame_log: Callable[[bytes], None] | None,
        on_pending: Callable[[Link], None],
    ) -> None:
        self.id = link_id
        self.url = url
        self.counters = LinkCounters()
        self.parsers: dict[Peer, FrameParser] = {}
        self.vehicles: dict[int, Vehicle] = {}
        self.transport: Transport | None = None
        #: what to request from each vehicle discovered here (None: the network's
        #: ``telemetry_hz``); a slow link's own rates (``link.bandwidth.plan_link``)
        self.telemetry_hz: tuple[tuple[str, float], ...] | None = None
        self._encoder = encoder
        self._frame_log = frame_log
        #: called as ``cb(message, link)`` after each frame is handed to the transport
        self.sent_callbacks: list[Callable[[OutMessage, Link], None]] = []
        self._queue: asyncio.Queue[tuple[OutMessage, Peer | None]] = asyncio.Queue(queue_size)
        self._streams: dict[Hashable, tuple[OutMessage, Peer | None]] = {}
        self._on_pending = on_pending  # tells the network's writer this link has output

    def __repr__(self) -> str:
        return f"Link({self.id}, {str(self.url)!r})"

    @property
    def local_address(self) -> tuple[str, int] | None:
        return None if self.transport is None else self.transport.local_address

    async def send(self, message: OutMessage, peer: Peer | None = None) -> None:
        """Queue a message that must go out; waits while the queue is full."""
        await self._queue.put((message, peer))
        self._on_pending(self)

    def offer(self, stream: Hashable, message: OutMessage, peer: Peer | None = None) -> None:
        """Queue the newest sample of a superseded stream: an unsent older one is dropped."""
        if stream in self._streams:
            self.counters.tx_dropped += 1
        self._streams[stream] = (message, peer)
        self._on_pending(self)

    def write_now(self, message: OutMessage, peer: Peer | None = None) -> bool:
        """Encode and send at once (the writer's step; also for tests and benchmarks).

        A message to every peer of a link that has none yet (a listening link nobody has
        talked to) is skipped: nothing is encoded, counted or logged. A message that cannot be
        encoded (a field out of range) is logged and counted in ``tx_errors``; the link lives.
        """
        c = self.counters
        transport = self.transport
        assert transport is not None
        if peer is None and not transport.peers:
            return False
        try:
            frame = self._encoder.encode(message)
        except (struct.error, ValueError, TypeError, OverflowError) as exc:
            c.tx_errors += 1
            log.error("link %d: cannot encode %s: %s", self.id, message.name, exc)
            return False
        if not transport.send(frame, peer):
            c.tx_errors += 1
            return False
        c.tx_frames += 1
        c.tx_bytes += len(frame)
        c.tx_by_type[message.name] = c.tx_by_type.get(message.name, 0) + 1
        if self._frame_log is not None:
            self._frame_log(frame)
        for cb in self.sent_callbacks:
            try:
                cb(message, self)
            except Exception:
                c.handler_errors += 1
                log.exception("on_sent callback failed")
        return True

    def flush(self) -> None:
        """Write everything queued: the command queue first, then the streams' newest samples."""
        queue, streams = self._queue, self._streams
        while not queue.empty():
            self.write_now(*queue.get_nowait())
        while streams:
            self.write_now(*streams.pop(next(iter(streams))))

    async def run(self) -> None:
        assert self.transport is not None
        await self.transport.run()


class Expectation:
    """A registered wait for the first inbound message matching types, vehicle and predicate.

    Created by :meth:`Network.expecting` (registered at once, before anything is sent); use as
    a context manager so it is unregistered on every path.
    """

    def __init__(
        self,
        net: Network,
        types: Collection[str],
        predicate: Predicate | None,
        ref: VehicleRef | None,
    ) -> None:
        self._net = net
        self.types = tuple(types)
        self._predicate = predicate
        self._ref = ref
        self.future: asyncio.Future[MAVLinkMessage] = asyncio.get_running_loop().create_future()
        for t in self.types:
            net.on_message(t, self._check)

    def _check(self, msg: MAVLinkMessage, link: Link) -> None:
        if self.future.done():
            return
        if self._ref is not None and not self._net.fleet.matches(
            self._ref, link.id, msg._header.srcSystem
        ):
            return
        if self._predicate is not None and not self._predicate(msg):
            return
        self.future.set_result(msg)

    async def wait(self, timeout: float) -> MAVLinkMessage:
        """The matching message; TimeoutError after ``timeout`` seconds."""
        try:
            async with asyncio.timeout(timeout):
                return await asyncio.shield(self.future)
        finally:
            self.close()

    def close(self) -> None:
        for t in self.types:
            self._net.off_message(t, self._check)

    def __enter__(self) -> Expectation:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Network:
    """Links, fleet, heartbeat, commands and dispatch. Use ``async with Network(cfg) as net``
    or run ``net.run()`` in a TaskGroup and ``await net.started.wait()``."""

    def __init__(
        self,
        config: NetworkConfig | None = None,
        *,
        clock: Clock = time.monotonic,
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
        self._acks: dict[tuple[int, int, int, int], asyncio.Queue[int]] = {}
        self._command_locks: dict[tuple[int, int, int, int], asyncio.Lock] = {}
        self._discovery_waiters: dict[VehicleRef, list[asyncio.Future[Vehicle]]] = {}
        self._discovery_callbacks: list[Callable[[Vehicle], None]] = []
        self._health_callbacks: list[Callable[[HealthChange], None]] = []
        self._sent_callbacks: list[Callable[[OutMessage, Link], None]] = []
        self._pending: dict[Link, None] = {}
        self._wake_writer = asyncio.Event()
        self._health = HealthTracker()
        self.command_stats: dict[str, int] = {
            "commands": 0, "transmissions": 0, "accepted": 0, "refused": 0, "timeouts": 0,
            "telemetry_requests_failed": 0,
        }  # fmt: skip
        self._handlers: dict[str, Handler] = {
            "HEARTBEAT": self._on_heartbeat,
            "COMMAND_ACK": self._on_command_ack,
        }
        # STYLE 10: every type of the dialect maps to None (record only) or its dispatcher; a
        # type missing from the table is not in the dialect and is logged once.
        self._dispatch: dict[str, Handler | None] = dict.fromkeys(MESSAGE_CLASSES)
        self._dispatch[BAD_DATA_TYPE] = None
        for t in self._handlers:
            self._rebuild_dispatch(t)

    # --- life cycle -------------------------------------------------------------------------

    async def __aenter__(self) -> Network:
        self._tg = asyncio.TaskGroup()
        await self._tg.__aenter__()
        if self.config.tlog_path is not None:
            self._tlog = TlogWriter(self.config.tlog_path)
        self._spawn(self._heartbeats())
        self._spawn(self._watch_health())
        self._spawn(self._writer())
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
                if link.transport is not None:
                    link.transport.close()
            await asyncio.sleep(0)  # let the transports' connection_lost callbacks run
            if self._tlog is not None:
                self._tlog.close()
            self.started.clear()

    async def run(self) -> None:
        """Serve until cancelled (for a parent TaskGroup)."""
        async with self:
            await asyncio.Event().wait()

    def _spawn(self, coro: Coroutine[Any, Any, Any]) -> asyncio.Task[Any]:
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
        link = Link(
            len(self._links),
            parsed,
            Encoder(self.config.gcs_sysid, self.config.gcs_compid),
            self.config.send_queue_size,
            None if tlog is None else tlog.write,
            self._mark_pending,
        )
        link.sent_callbacks.extend(self._sent_callbacks)
        transport = self._transport_factory(parsed, partial(self._ingest, link))
        await transport.open()
        link.transport = transport
        self._links.append(link)
        self._spawn(link.run())
        link.offer("HEARTBEAT", self._heartbeat)
        return link

    # --- inbound (hot path) -----------------------------------------------------------------

    def _ingest(self, link: Link, data: bytes, peer: Peer) -> None:
        parser = link.parsers.get(peer)
        if parser is None:
            parser = link.parsers[peer] = FrameParser(self.config.fast_parse)
        c = link.counters
        c.rx_bytes += len(data)
        batch = parser.parse(data)
        if not batch:
            return
        now = self._clock()
        by_type = c.rx_by_type
        vehicles = link.vehicles
        dispatch = self._dispatch
        tlog = self._tlog
        columns = self.fleet.table.updaters  # the types the fleet keeps in its arrays
        for m in batch:
            t = m._type
            if t == BAD_DATA_TYPE:
                c.rx_malformed += 1
                continue
            by_type[t] = by_type.get(t, 0) + 1
            if tlog is not None:
                tlog.write(m._msgbuf)
            hdr = m._header
            v = vehicles.get(hdr.srcSystem)
            if v is None:
                if t == "HEARTBEAT":
                    v = self._discover(link, m, peer, now)
                if v is None:
                    c.rx_unrouted += 1
            elif hdr.srcComponent == v.compid:
                v.last[t] = m  # Vehicle.record, inlined
                v.rx[t] = now
                update = columns.get(t)
                if update is not None:
                    update(v.row, m, now)
                seq = hdr.seq  # link quality: Vehicle.count_seq, inlined
                gap = (seq - v.seq - 1) & 0xFF
                if gap < 128 and v.seq >= 0:
                    v.rx_lost += gap
                v.seq = seq
                v.rx_count += 1
            d = dispatch.get(t, self._not_in_dialect)
            if d is not None:
                d(link, v, m, peer)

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

    def _not_in_dialect(self, link: Link, v: Vehicle | None, m: MAVLinkMessage, peer: Peer) -> None:
        t = m._type
        log.info("link %d: message %s is not in the dialect (ignored)", link.id, t)
        self._rebuild_dispatch(t)  # logged once: from now on record only (or its subscribers)

    def _discover(self, link: Link, hb: MAVLinkMessage, peer: Peer, now: float) -> Vehicle | None:
        if hb.type == MAV_TYPE_GCS or hb.autopilot == MAV_AUTOPILOT_INVALID:
            return None  # another ground station, or a component that is not an autopilot
        hdr = hb._header
        v = self.fleet.add(link.id, hdr.srcSystem, hdr.srcComponent, peer, now)
        link.vehicles[v.sysid] = v
        v.record("HEARTBEAT", hb, now)
        v.count_seq(hdr.seq)
        log.info("link %d: vehicle %d discovered (%s)", link.id, v.sysid, v.autopilot_name)
        for ref in (v.sysid, v.key):
            for fut in self._discovery_waiters.get(ref, ()):
                if not fut.done():
                    fut.set_result(v)
        for cb in self._discovery_callbacks:
            try:
                cb(v)
            except Exception:
                link.counters.handler_errors += 1
                log.exception("discovery callback failed")
        if self.config.request_telemetry and self.config.telemetry_hz and self._tg is not None:
            self._spawn(self._request_telemetry(v))
        return v

    def _on_heartbeat(self, link: Link, v: Vehicle | None, m: MAVLinkMessage, peer: Peer) -> None:
        if v is not None and m._header.srcComponent == v.compid:
            v.peer = peer  # a vehicle that moved to another address is answered there

    def _on_command_ack(self, link: Link, v: Vehicle | None, m: MAVLinkMessage, peer: Peer) -> None:
        target = getattr(m, "target_system", 0)
        if target not in (0, self.config.gcs_sysid):
            return  # an ack for another ground station
        hdr = m._header
        inbox = self._acks.get((link.id, hdr.srcSystem, hdr.srcComponent, m.command))
        if inbox is None:
            return
        if inbox.full():
            inbox.get_nowait()
        inbox.put_nowait(int(m.result))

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

    async def wait_vehicles(self, refs: Iterable[VehicleRef], timeout: float) -> list[Vehicle]:
        refs = list(refs)
        loop = asyncio.get_running_loop()
        waiters: list[tuple[VehicleRef, asyncio.Future[Vehicle]]] = []
        for ref in refs:
            fut: asyncio.Future[Vehicle] = loop.create_future()
            v = self.fleet.find(ref)
            if v is not None:
                fut.set_result(v)
            waiters.append((ref, fut))
        for ref, fut in waiters:
            self._discovery_waiters.setdefault(ref, []).append(fut)
        try:
            async with asyncio.timeout(timeout):
                return list(await asyncio.gather(*(f for _, f in waiters)))
        except TimeoutError:
            missing = [str(r) for r, f in waiters if f.cancelled() or not f.done()]
            where = ", ".join(str(link.url) for link in self._links) or "no links"
            raise FleetError(
                f"vehicle(s) {', '.join(missing)} not seen within {timeout:g} s "
                f"(no heartbeat on {where})"
            ) from None
        finally:
            for ref, fut in waiters:
                futs = self._discovery_waiters.get(ref, [])
                if fut in futs:
                    futs.remove(fut)
                if not futs:
                    self._discovery_waiters.pop(ref, None)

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

    def send_setpoint(
        self,
        ref: VehicleRef,
        *,
        position: msgs.Vec3 | None = None,
        z: float | None = None,
        velocity: msgs.Vec3 | None = None,
        acceleration: msgs.Vec3 | None = None,
        yaw: float | None = None,
        yaw_rate: float | None = None,
        type_mask: int | None = None,
        frame: int = msgs.MAV_FRAME_LOCAL_NED,
    ) -> None:
        """Stream a SET_POSITION_TARGET_LOCAL_NED to a vehicle (non-blocking; an unsent older
        setpoint for it is dropped and counted). Units and mask: see
        :func:`gcs_alliance.link.messages.set_position_target_local_ned`."""
        v = self.fleet.get(ref)
        message = msgs.set_position_target_local_ned(
            v.sysid,
            time_boot_ms=self.time_boot_ms(),
            position=position,
            z=z,
            velocity=velocity,
            acceleration=acceleration,
            yaw=yaw,
            yaw_rate=yaw_rate,
            type_mask=type_mask,
            frame=frame,
            target_component=v.compid,
        )
        self._links[v.link].offer((v.sysid, "SETPOINT"), message, v.peer)

    def send_setpoints(
        self,
        refs: Sequence[VehicleRef],
        values: npt.ArrayLike,
        *,
        type_mask: int,
        frame: int = msgs.MAV_FRAME_LOCAL_NED,
    ) -> npt.NDArray[np.float64]:
        """One SET_POSITION_TARGET_LOCAL_NED to each of ``refs``, sent now (the control loop's
        batch path: one numpy pack of every payload, :func:`pack_setpoints`, byte for byte
        what :meth:`send_setpoint` sends; no :class:`OutMessage` or pymavlink object per
        vehicle). ``values`` (n, 11): x, y, z, vx, vy, vz, afx, afy, afz, yaw, yaw_rate, the
        fields ``type_mask`` does not ignore in the units of
        :func:`~gcs_alliance.link.messages.set_position_target_local_ned`.

        Each frame takes its link's next sequence number, is counted (``tx_frames``,
        ``tx_by_type``) and logged to the tlog (one write for the batch), and supersedes a
        setpoint for the same vehicle still queued by :meth:`send_setpoint` (counted in
        ``tx_dropped``). The ``on_sent`` callbacks are not called: the caller knows what it
        sent and when. Returns (n,) the time (:meth:`now`) each frame was handed to its
        transport, NaN for one that was not: a frame that cannot be encoded (a value too large
        for a float32) or sent, counted in ``tx_errors``.
        """
        get, links = self.fleet.get, self._links
        vehicles = [get(r) for r in refs]
        n = len(vehicles)
        seq, targets, comps = np.empty(n, np.int64), np.empty(n, np.int64), np.empty(n, np.int64)
        for i, v in enumerate(vehicles):
            seq[i] = links[v.link]._encoder.take_seq()
            targets[i] = v.sysid
            comps[i] = v.compid
        cfg = self.config
        frames = pack_setpoints(
            seq, (cfg.gcs_sysid, cfg.gcs_compid), targets, comps, self.time_boot_ms(),
            values, type_mask, frame,
        )  # fmt: skip
        sent = np.full(n, np.nan)
        clock = self._clock
        logged: list[bytes | bytearray] = []
        for i, (v, fr) in enumerate(zip(vehicles, frames, strict=True)):
            link = links[v.link]
            c = link.counters
            streams = link._streams
            if streams and streams.pop((v.sysid, "SETPOINT"), None) is not None:
                c.tx_dropped += 1
            transport = link.transport
            if fr is None or transport is None or not transport.send(fr, v.peer):
                c.tx_errors += 1
                continue
            sent[i] = clock()
            c.tx_frames += 1
            c.tx_bytes += len(fr)
            by_type = c.tx_by_type
            by_type[SETPOINT] = by_type.get(SETPOINT, 0) + 1
            logged.append(fr)
        if self._tlog is not None and logged:
            self._tlog.write_many(logged)
        return sent

    @property
    def _heartbeat(self) -> OutMessage:
        return msgs.heartbeat()

    async def _heartbeats(self) -> None:
        period = 1.0 / self.config.heartbeat_hz
        hb = self._heartbeat
        while True:
            await asyncio.sleep(period)
            for link in self._links:
                link.offer("HEARTBEAT", hb)

    async def _watch_health(self) -> None:
        while True:
            await asyncio.sleep(self.config.health_interval_s)
            now = self._clock()
            for v in self.fleet:
                change = self._health.update(v.key, v.health(now))
                if change is None:
                    continue
                log.info("vehicle %d (link %d): %s", v.sysid, v.link, change.event)
                for cb in self._health_callbacks:
                    try:
                        cb(change)
                    except Exception:
                        log.exception("health callback failed")
            if self._tlog is not None:
                self._tlog.flush()

    # --- commands ---------------------------------------------------------------------------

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
        accept: Collection[int] = (MAV_RESULT_ACCEPTED,),
        policy: RetryPolicy | None = None,
    ) -> int:
        """Send a COMMAND_LONG through the retry cycle; the MAV_RESULT if it is in ``accept``,
        else CommandError(sysid, command name, result name) (result "TIMEOUT" if no ack)."""
        v = self.fleet.get(ref)
        target = v.compid if compid is None else compid
        message = msgs.command_long(
            v.sysid, command, (p1, p2, p3, p4, p5, p6, p7), target_component=target
        )
        return await self._command(v, message, command, target, accept, policy)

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
        accept: Collection[int] = (MAV_RESULT_ACCEPTED,),
        policy: RetryPolicy | None = None,
    ) -> int:
        """As :meth:`command`, with COMMAND_INT (lat/lon as degE7 ``x``/``y``)."""
        v = self.fleet.get(ref)
        target = v.compid if compid is None else compid
        message = msgs.command_int(
            v.sysid, command, frame=frame, params=params, x=x, y=y, z=z, target_component=target
        )
        return await self._command(v, message, command, target, accept, policy)

    async def send_command(
        self,
        ref: VehicleRef,
        message: OutMessage,
        *,
        accept: Collection[int] = (MAV_RESULT_ACCEPTED,),
    ) -> int:
        """Run a prebuilt COMMAND_LONG/COMMAND_INT (from :mod:`messages`) through the cycle."""
        v = self.fleet.get(ref)
        command, target = int(message["command"]), int(message["target_component"])
        return await self._command(v, message, command, target, accept, None)

    async def _command(
        self,
        v: Vehicle,
        message: OutMessage,
        command: int,
        compid: int,
        accept: Collection[int],
        policy: RetryPolicy | None,
    ) -> int:
        key = (v.link, v.sysid, compid, command)
        link = self._links[v.link]
        stats = self.command_stats
        stats["commands"] += 1

        async def send(m: OutMessage) -> None:
            stats["transmissions"] += 1
            await link.send(m, v.peer)

        lock = self._command_locks.setdefault(key, asyncio.Lock())
        async with lock:
            inbox: asyncio.Queue[int] = asyncio.Queue(16)
            self._acks[key] = inbox  # registered before the first send
            try:
                state = await run_command(send, inbox, message, policy or self.config.retry)
            finally:
                del self._acks[key]
        name = command_name(command)
        if state.phase is CommandPhase.TIMED_OUT:
            stats["timeouts"] += 1
            attempts = state.attempt
            raise CommandError(v.sysid, name, "TIMEOUT", f"no COMMAND_ACK after {attempts} sends")
        assert state.result is not None
        if state.result not in accept:
            stats["refused"] += 1
            raise CommandError(v.sysid, name, result_name(state.result))
        stats["accepted"] += 1
        return state.result

    async def set_mode(self, ref: VehicleRef, mode: str, *, timeout: float | None = None) -> None:
        """Switch mode (DO_SET_MODE with the autopilot's numbers) and wait until the
        vehicle's heartbeat shows it; CommandError if refused, unknown or not reached."""
        v = self.fleet.get(ref)
        wanted = mode.strip().upper()
        try:
            custom, sub = mode_request(v.autopilot, v.mav_type, wanted)
        except ValueError as exc:
            raise CommandError(v.sysid, "MAV_CMD_DO_SET_MODE", "UNKNOWN_MODE", str(exc)) from None

        def shows_mode(hb: MAVLinkMessage) -> bool:
            return bool(
                hb._header.srcComponent == v.compid
                and mode_name(hb.autopilot, hb.type, hb.custom_mode) == wanted
            )

        with self.expecting("HEARTBEAT", shows_mode, ref=v.key) as exp:
            await self._command(
                v,
                msgs.do_set_mode(v.sysid, custom, sub),
                176,
                v.compid,
                (MAV_RESULT_ACCEPTED,),
                None,
            )
            try:
                await exp.wait(self.config.mode_timeout_s if timeout is None else timeout)
            except TimeoutError:
                raise CommandError(
                    v.sysid,
                    "MAV_CMD_DO_SET_MODE",
                    "MODE_NOT_REACHED",
                    f"wanted {wanted}, heartbeat shows {v.mode}",
                ) from None

    async def arm(
        self,
        ref: VehicleRef,
        *,
        arm: bool = True,
        force: bool = False,
        timeout: float | None = None,
    ) -> None:
        """Arm (or disarm) and wait until the heartbeat shows it."""
        v = self.fleet.get(ref)
        name = "MAV_CMD_COMPONENT_ARM_DISARM"

        def shows(hb: MAVLinkMessage) -> bool:
            armed = bool(hb.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)
            return bool(hb._header.srcComponent == v.compid and armed == arm)

        with self.expecting("HEARTBEAT", shows, ref=v.key) as exp:
            await self._command(
                v,
                msgs.arm(v.sysid, arm=arm, force=force),
                400,
                v.compid,
                (MAV_RESULT_ACCEPTED,),
                None,
            )
            try:
                await exp.wait(self.config.mode_timeout_s if timeout is None else timeout)
            except TimeoutError:
                raise CommandError(v.sysid, name, "NOT_ARMED" if arm else "NOT_DISARMED") from None

    async def takeoff(self, ref: VehicleRef, altitude_m: float) -> int:
        """MAV_CMD_NAV_TAKEOFF to ``altitude_m`` above the vehicle. ArduPilot: p7 is that
        relative altitude (in GUIDED). PX4: p7 is AMSL, so it is the vehicle's
        GLOBAL_POSITION_INT altitude plus ``altitude_m``; without one, NaN params make PX4 use
        its MIS_TAKEOFF_ALT (MAVLINK.md "Commands")."""
        v = self.fleet.get(ref)
        alt: float | None = altitude_m
        if v.autopilot == MAV_AUTOPILOT_PX4:
            gp = v.message("GLOBAL_POSITION_INT")
            alt = None if gp is None else gp.alt / 1000.0 + altitude_m
        return await self._command(
            v, msgs.takeoff(v.sysid, alt), 22, v.compid, (MAV_RESULT_ACCEPTED,), None
        )

    async def set_role_mode(
        self, refs: Iterable[VehicleRef] | None = None, role: ModeRole = "brake"
    ) -> dict[VehicleKey, str]:
        """Put vehicles (default: every one not LOST) in the mode playing ``role`` for their
        autopilot (``brake``: ArduCopter BRAKE, PX4 HOLD), concurrently. Never raises: returns
        vehicle -> "OK" or the error text (for the Ctrl-C / fatal-error path)."""
        now = self._clock()
        if refs is None:
            targets = [v for v in self.fleet if v.health(now) is not LinkHealth.LOST]
        else:
            targets = [self.fleet.get(r) for r in refs]

        async def one(v: Vehicle) -> str:
            try:
                await self.set_mode(v.key, role_mode(v.autopilot, role))
            except (CommandError, ValueError) as exc:
                return str(exc)
            return "OK"

        results = await asyncio.gather(*(one(v) for v in targets))
        return {v.key: r for v, r in zip(targets, results, strict=True)}

    async def land(self, ref: VehicleRef) -> int:
        v = self.fleet.get(ref)
        return await self._command(
            v, msgs.land(v.sysid), 21, v.compid, (MAV_RESULT_ACCEPTED,), None
        )

    async def set_message_interval(
        self, ref: VehicleRef, msg_type: str, rate_hz: float | None
    ) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL for one message (``None`` default rate, 0 off)."""
        v = self.fleet.get(ref)
        m = msgs.set_message_interval(v.sysid, message_id(msg_type), rate_hz)
        return await self._command(v, m, 511, v.compid, (MAV_RESULT_ACCEPTED,), None)

    async def request_telemetry(
        self, ref: VehicleRef, rates_hz: Iterable[tuple[str, float]] | None = None
    ) -> dict[str, str]:
        """Ask for each (message, Hz) — default: the vehicle's link's ``telemetry_hz``, else
        ``config.telemetry_hz`` — concurrently; returns message -> "ACCEPTED" or the error text
        (never raises for a refusal)."""
        if rates_hz is None:
            link_rates = self._links[self.fleet.get(ref).link].telemetry_hz
            rates_hz = self.config.telemetry_hz if link_rates is None else link_rates
        rates = list(rates_hz)

        async def one(name: str, hz: float) -> str:
            try:
                await self.set_message_interval(ref, name, hz)
                return "ACCEPTED"
            except CommandError as exc:
                self.command_stats["telemetry_requests_failed"] += 1
                return exc.result

        results = await asyncio.gather(*(one(n, hz) for n, hz in rates))
        return {n: r for (n, _), r in zip(rates, results, strict=True)}

    async def _request_telemetry(self, v: Vehicle) -> None:
        results = await self.request_telemetry(v.key)
        refused = {k: r for k, r in results.items() if r != "ACCEPTED"}
        if refused:
            log.warning("vehicle %d: message intervals not set: %s", v.sysid, refused)

    # --- counters ---------------------------------------------------------------------------

    @property
    def counters(self) -> dict[str, Any]:
        """Everything received, sent, dropped and malformed: ``total`` (summed), ``links``
        (per link id), ``commands`` (command_stats), ``vehicles`` (count)."""
        return {
            "total": merge_counters(link.counters for link in self._links),
            "links": {link.id: link.counters.as_dict() for link in self._links},
            "commands": dict(self.command_stats),
            "vehicles": len(self.fleet),
            "tlog_records": 0 if self._tlog is None else self._tlog.records,
        }


__all__ = ["DEFAULT_TELEMETRY_HZ", "Expectation", "Link", "Network", "NetworkConfig"]
