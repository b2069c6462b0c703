"""Share the vehicles with other ground stations (QGroundControl, MAVProxy), as mavlink-router
does (issue 12, item 5): every frame a vehicle sends us is relayed, byte for byte, to each
forward URL, and every frame a forward's station sends is relayed, byte for byte, to the
vehicle it targets.

Raw frames both ways, never decoded and re-encoded: the sequence numbers, the sender's ids and
a MAVLink 2 signature stay as they were, so a signed link stays signed end to end (the other
station checks the vehicles' signatures with its own copy of the key, and the vehicles check
its). Our own frames (heartbeat, setpoints, commands) are not relayed to the forwards.

Up (vehicle to forwards): the frames the :class:`~gcs_alliance.link.network.Network` accepted
from a vehicle (``net.relay_frames``): with signing on only the signed ones, only from the
address that proved to be the vehicle, any of its components.

Down (a forward to the vehicles): a frame's ``target_system`` picks the vehicle(s) of that
system id on any link; a frame without one, or with target 0 (a heartbeat, a broadcast), goes
to every vehicle. A listening forward (``udpin:``) answers a station once it sent a
HEARTBEAT, as a vehicle link does. With a signing key (CONTRIBUTING.md rule 20) a frame the
station did not sign with it is refused here and counted, as the vehicle would refuse it.
Relayed frames are written to the tlog.
"""

from __future__ import annotations

import logging
from collections import Counter
from functools import partial

from gcs_alliance.fleet.state import Vehicle
from gcs_alliance.link.codec import BAD_DATA_TYPE, FrameParser, MAVLinkMessage
from gcs_alliance.link.link import SETUP_SIGNING, Link
from gcs_alliance.link.network import Network
from gcs_alliance.link.signing import OK, Verifier
from gcs_alliance.link.transports import MAX_PEERS, Peer, Transport, make_transport
from gcs_alliance.link.urls import LinkUrl, parse_url

log = logging.getLogger(__name__)


class Forward:
    """One other ground station's URL: its transport, a parser per source, and ``counters``:
    ``up_frames`` relayed to it, ``down_frames`` relayed from it to vehicles, ``down_unrouted``
    (a target no vehicle has), ``down_refused`` (unsigned or badly signed with signing on),
    ``down_malformed``, ``send_errors``."""

    def __init__(self, url: LinkUrl) -> None:
        self.url = url
        self.transport: Transport | None = None
        self.parsers: dict[Peer, FrameParser] = {}
        self.verifier: Verifier | None = None
        self.counters: Counter[str] = Counter()

    @property
    def local_address(self) -> tuple[str, int] | None:
        return None if self.transport is None else self.transport.local_address

    def __repr__(self) -> str:
        return f"Forward({str(self.url)!r})"


class Forwarder:
    """The relay between a network's vehicles and the forwards added to it (``add``)."""

    def __init__(self, net: Network) -> None:
        self._net = net
        self.forwards: list[Forward] = []

    async def add(self, url: str | LinkUrl) -> Forward:
        """Open a forward (bind/connect now: LinkError if that fails) and relay both ways from
        now on, while the network runs."""
        parsed = parse_url(url) if isinstance(url, str) else url
        fwd = Forward(parsed)
        key = self._net.config.signing_key
        if key is not None:
            fwd.verifier = Verifier(key)
        transport = make_transport(parsed, partial(self._down, fwd))
        await transport.open()
        fwd.transport = transport
        self.forwards.append(fwd)
        self._net.spawn(transport.run())
        self._net.relay_frames(self._up)
        return fwd

    def _up(self, link: Link, v: Vehicle, m: MAVLinkMessage) -> None:
        frame = bytes(m._msgbuf)
        for fwd in self.forwards:
            t = fwd.transport
            if t is None:
                continue
            if t.send(frame, None):
                fwd.counters["up_frames"] += 1
            elif t.peers:  # a listening forward nobody has talked to yet is not an error
                fwd.counters["send_errors"] += 1

    def _down(self, fwd: Forward, data: bytes, peer: Peer) -> None:
        parser = fwd.parsers.get(peer)
        if parser is None:
            if len(fwd.parsers) >= MAX_PEERS:  # bounded, as a link's parsers
                del fwd.parsers[next(iter(fwd.parsers))]
            parser = fwd.parsers[peer] = FrameParser()
        net = self._net
        tlog = net.tlog
        for m in parser.parse(data) or ():
            if m._type == BAD_DATA_TYPE:
                fwd.counters["down_malformed"] += 1
                continue
            if fwd.verifier is not None and fwd.verifier.check(m._msgbuf) != OK:
                fwd.counters["down_refused"] += 1
                continue
            if m._type == "HEARTBEAT" and fwd.transport is not None:
                fwd.transport.prove(peer)
            frame = bytes(m._msgbuf)
            target = getattr(m, "target_system", 0)
            sent = 0
            for link in net.links:
                peers: tuple[Peer, ...]
                if target:
                    v = link.vehicles.get(target)
                    peers = () if v is None else (v.peer,)
                else:  # every vehicle of the link, once per address (a shared port)
                    peers = tuple(dict.fromkeys(v.peer for v in link.vehicles.values()))
                for p in peers:
                    sent += link.send_frame(frame, p, m._type)
            if not sent:
                fwd.counters["down_unrouted"] += 1
                continue
            fwd.counters["down_frames"] += 1
            if tlog is not None and m._type != SETUP_SIGNING:  # it carries a key (rule 20)
                tlog.write(frame)


__all__ = ["Forward", "Forwarder"]
