"""One :class:`Link`: a connection (a URL) with its transport, its codec and its counters.

A link knows bytes and frames, not vehicles' meaning: inbound, :meth:`Link.parse` turns a
datagram from one peer into messages (one :class:`FrameParser` per peer, because pymavlink
parsers keep partial frames between calls) and counts the bytes; outbound, it encodes
:class:`OutMessage` values with its own sequence number and hands the frames to its transport,
counting each. The :class:`~gcs_alliance.link.network.Network` owns the links, routes what they
parse and drives their output; it uses only the public methods below.

Output has two paths. A bounded queue for messages that must all go out (commands, protocol
messages: ``await send()`` waits for room) and a table of superseded streams (setpoints,
heartbeats: a newer sample replaces an unsent older one, and the drop is counted).
:meth:`flush` writes both; the network's one writer task calls it for every link with output.
A frame packed elsewhere (the setpoint batch) goes out with :meth:`take_seq` and
:meth:`send_frame`.
"""

from __future__ import annotations

import asyncio
import logging
import struct
from collections.abc import Callable, Hashable
from typing import TYPE_CHECKING

from gcs_alliance.link.codec import Encoder, FrameParser, LinkCounters, MAVLinkMessage
from gcs_alliance.link.messages import OutMessage
from gcs_alliance.link.signing import BAD_SIGNATURE, OK, UNSIGNED, Signer, SigningKey, Verifier
from gcs_alliance.link.transports import MAX_PEERS, Peer, Transport
from gcs_alliance.link.urls import LinkUrl

#: at most this many parsers per link (one per source address; docs/link-layer.md "Bounds")
MAX_PARSERS = MAX_PEERS

if TYPE_CHECKING:
    from gcs_alliance.fleet.state import Vehicle

log = logging.getLogger(__name__)

#: the message that carries a signing key in clear: never written to the tlog (rule 20)
SETUP_SIGNING = "SETUP_SIGNING"


class Link:
    """One connection: transport, parsers, vehicles routed on it, counters and send queues.

    ``identity`` is the (sysid, compid) our frames are sent as; ``queue_size`` bounds the
    command queue; ``frame_log`` (the tlog's ``write``) gets every frame written by
    :meth:`write_now`; ``on_pending(link)`` tells the network's writer that the link has
    output; ``fast_parse`` is :class:`FrameParser`'s one-frame-datagram fast path;
    ``signing_key``: sign every frame sent and refuse every frame received that is not signed
    with it (:meth:`accept`; docs/signing.md).
    """

    def __init__(
        self,
        link_id: int,
        url: LinkUrl,
        *,
        identity: tuple[int, int],
        queue_size: int,
        frame_log: Callable[[bytes], None] | None,
        on_pending: Callable[[Link], None],
        fast_parse: bool = True,
        signing_key: SigningKey | None = None,
    ) -> None:
        self.id = link_id
        self.url = url
        self.counters = LinkCounters()
        #: one parser per peer (a listening UDP link has one per address)
        self.parsers: dict[Peer, FrameParser] = {}
        self._seen: dict[Peer, None] = {}  # sources heard since the last expire_peers
        #: sysid -> the vehicle discovered on this link (the network's routing table)
        self.vehicles: dict[int, Vehicle] = {}
        self.transport: Transport | None = None
        #: what to request from each vehicle discovered here (None: the network's
        #: ``telemetry_hz``); a slow link's own rates (``link.bandwidth.plan_link``)
        self.telemetry_hz: tuple[tuple[str, float], ...] | None = None
        #: called as ``cb(message, link)`` after each frame is handed to the transport
        self.sent_callbacks: list[Callable[[OutMessage, Link], None]] = []
        self._encoder = Encoder(*identity)
        self._frame_log = frame_log
        self._fast_parse = fast_parse
        self._queue: asyncio.Queue[tuple[OutMessage, Peer | None]] = asyncio.Queue(queue_size)
        self._streams: dict[Hashable, tuple[OutMessage, Peer | None]] = {}
        self._on_pending = on_pending
        #: with a signing key: signs every frame sent (this link's id, its own timestamps)
        self.signer: Signer | None = None
        #: with a signing key: refuses every frame not signed with it (CONTRIBUTING.md rule 20)
        self.verifier: Verifier | None = None
        if signing_key is not None:
            self.signer = Signer(signing_key, link_id)
            self.verifier = Verifier(signing_key)

    def __repr__(self) -> str:
        return f"Link({self.id}, {str(self.url)!r})"

    # --- transport --------------------------------------------------------------------------

    async def open(self, transport: Transport) -> None:
        """Open ``transport`` (bind/connect; LinkError if that fails) and send through it."""
        await transport.open()
        self.transport = transport

    async def run(self) -> None:
        assert self.transport is not None
        await self.transport.run()

    def close(self) -> None:
        if self.transport is not None:
            self.transport.close()

    @property
    def local_address(self) -> tuple[str, int] | None:
        return None if self.transport is None else self.transport.local_address

    # --- inbound ----------------------------------------------------------------------------

    def parse(self, data: bytes, peer: Peer) -> list[MAVLinkMessage] | None:
        """The messages of one datagram from ``peer`` (``BAD_DATA`` ones included; None or
        empty if it held no whole frame); counts ``rx_bytes``."""
        parser = self.parsers.get(peer)
        self.counters.rx_bytes += len(data)
        if parser is None:
            parsers = self.parsers
            if len(parsers) >= MAX_PARSERS:  # bounded: forget the oldest source's parser
                del parsers[next(iter(parsers))]
                self.counters.rx_peers_evicted += 1
            parser = parsers[peer] = FrameParser(self._fast_parse)
            self.counters.rx_peers += 1
        self._seen[peer] = None
        return parser.parse(data)

    def accept(self, buf: bytes | bytearray) -> bool:
        """With signing on, whether a received frame (``message._msgbuf``) is signed with our
        key and not replayed; a refusal is counted (``rx_unsigned``, ``rx_bad_signature``,
        ``rx_replayed``). Always True with signing off."""
        verifier = self.verifier
        if verifier is None:
            return True
        verdict = verifier.check(buf)
        if verdict == OK:
            return True
        c = self.counters
        if verdict == UNSIGNED:
            c.rx_unsigned += 1
        elif verdict == BAD_SIGNATURE:
            c.rx_bad_signature += 1
        else:
            c.rx_replayed += 1
        return False

    def transport_prove(self, peer: Peer) -> None:
        """``peer`` sent a HEARTBEAT: a listening link answers it from now on."""
        if self.transport is not None:
            self.transport.prove(peer)

    def expire_peers(self) -> list[Peer]:
        """Drop the parsers of the sources that sent nothing since the last call (the network
        calls this every ``peer_idle_s``); returns them (the transport forgets them too)."""
        idle = [p for p in self.parsers if p not in self._seen]
        for p in idle:
            del self.parsers[p]
            if self.transport is not None:
                self.transport.forget(p)
        self._seen.clear()
        self.counters.rx_peers_expired += len(idle)
        return idle

    # --- outbound ---------------------------------------------------------------------------

    @property
    def seq(self) -> int:
        """The sequence number of this link's next frame."""
        return self._encoder.seq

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
        transport = self.transport
        assert transport is not None
        if peer is None and not transport.peers:
            return False
        try:
            frame = self._encoder.encode(message)
        except (struct.error, ValueError, TypeError, OverflowError) as exc:
            self.counters.tx_errors += 1
            log.error("link %d: cannot encode %s: %s", self.id, message.name, exc)
            return False
        if self.signer is not None:
            frame = self.signer.sign(frame)
        if not self.send_frame(frame, peer, message.name):
            return False
        if self._frame_log is not None and message.name != SETUP_SIGNING:
            self._frame_log(frame)  # (SETUP_SIGNING carries the key: never in the tlog)
        for cb in self.sent_callbacks:
            try:
                cb(message, self)
            except Exception:
                self.counters.handler_errors += 1
                log.exception("on_sent callback failed")
        return True

    def flush(self) -> None:
        """Write everything queued: the command queue first, then the streams' newest samples."""
        queue, streams = self._queue, self._streams
        while not queue.empty():
            self.write_now(*queue.get_nowait())
        while streams:
            self.write_now(*streams.pop(next(iter(streams))))

    def take_seq(self) -> int:
        """The sequence number for a frame packed elsewhere, and advance it."""
        return self._encoder.take_seq()

    def send_frame(
        self,
        frame: bytes | None,
        peer: Peer | None,
        name: str,
        supersedes: Hashable | None = None,
    ) -> bool:
        """Hand a packed frame of message ``name`` to the transport and count it (``tx_frames``,
        ``tx_bytes``, ``tx_by_type``); a ``None`` frame (one that could not be packed) or a
        failed send is counted in ``tx_errors``. ``supersedes``: a stream whose unsent sample
        this frame replaces (dropped, counted in ``tx_dropped``). Neither logged nor given to
        the ``sent_callbacks``: :meth:`write_now` does both; the setpoint batch logs itself.
        """
        c = self.counters
        streams = self._streams
        if supersedes is not None and streams and streams.pop(supersedes, None) is not None:
            c.tx_dropped += 1
        transport = self.transport
        if frame is None or transport is None or not transport.send(frame, peer):
            c.tx_errors += 1
            return False
        c.tx_frames += 1
        c.tx_bytes += len(frame)
        by_type = c.tx_by_type
        by_type[name] = by_type.get(name, 0) + 1
        return True


__all__ = ["Link"]
