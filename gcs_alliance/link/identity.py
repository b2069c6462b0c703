"""Which address proved to be which vehicle, and the frames from anywhere else (rule 20 of
CONTRIBUTING.md: deny by default; docs/link-layer.md, Identity).

Each (link, sysid) is bound to the address that first proved it. A frame claiming to be that
vehicle from another address is an impostor: dropped, counted per link, per vehicle and
source, an :class:`ImpostorEvent` once per source, a log line at most every
:data:`IMPOSTOR_LOG_S` per vehicle. On a listening link a vehicle lost at its proven address
may prove itself again at another (a restart on a new port): :meth:`Identity.rebind`.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from gcs_alliance.fleet.state import Vehicle, VehicleKey
from gcs_alliance.link.codec import MAVLinkMessage
from gcs_alliance.link.transports import Peer

if TYPE_CHECKING:
    from gcs_alliance.link.link import Link

log = logging.getLogger("gcs_alliance.link.network")

#: impostor sources remembered (beyond: counted in ``overflow`` only)
MAX_IMPOSTOR_SOURCES = 1024
IMPOSTOR_LOG_S = 10.0


@dataclass(frozen=True)
class ImpostorEvent:
    """The first frame from ``peer`` claiming to be the vehicle ``key`` (rule 20)."""

    key: VehicleKey
    peer: Peer
    msg_type: str
    time: float


def peer_text(peer: Peer) -> str:
    if isinstance(peer, tuple) and len(peer) >= 2:
        return f"{peer[0]}:{peer[1]}"
    return str(peer)


class Identity:
    """The impostor bookkeeping of one network (``clock``: its monotonic clock)."""

    def __init__(self, clock: Callable[[], float]) -> None:
        self._clock = clock
        #: (vehicle, source) -> frames refused as impostor; the first of each is an event
        self.impostors: dict[tuple[VehicleKey, Peer], int] = {}
        self.overflow = 0
        self.rebinds = 0  # vehicles lost at their address and proven again at another
        self.events: list[ImpostorEvent] = []
        self.callbacks: list[Callable[[ImpostorEvent], None]] = []
        self._logged: dict[VehicleKey, float] = {}

    def rebind(
        self, link: Link, v: Vehicle, m: MAVLinkMessage, peer: Peer, now: float, lost_after_s: float
    ) -> bool:
        """A frame for ``v`` from another address: on a listening link, a HEARTBEAT of its
        autopilot once ``v`` is lost at its proven address (no heartbeat from there for
        ``lost_after_s``: a vehicle that restarted on another port) re-binds it there (True,
        counted in ``rebinds``); anything else is an impostor (False)."""
        if (
            link.url.listening
            and m._type == "HEARTBEAT"
            and m._header.srcComponent == v.compid
            and now - v.rx.get("HEARTBEAT", -math.inf) >= lost_after_s
        ):
            log.warning("link %d: vehicle %d was lost at %s; bound to %s now", link.id,
                        v.sysid, peer_text(v.peer), peer_text(peer))  # fmt: skip
            v.peer = peer
            link.transport_prove(peer)
            self.rebinds += 1
            return True
        self.impostor(link, v, m, peer)
        return False

    def impostor(self, link: Link, v: Vehicle, m: MAVLinkMessage, peer: Peer) -> None:
        """A frame claiming to be ``v`` from another address than the one that proved to be
        it (rule 20): dropped, counted (per link, per vehicle and source), an event once per
        source, and a log line at most every :data:`IMPOSTOR_LOG_S` per vehicle."""
        link.counters.rx_impostor += 1
        key = (v.key, peer)
        n = self.impostors.get(key)
        if n is None:
            if len(self.impostors) >= MAX_IMPOSTOR_SOURCES:
                self.overflow += 1
                return
            self.impostors[key] = 1
            event = ImpostorEvent(v.key, peer, m._type, self._clock())
            self.events.append(event)
            for cb in self.callbacks:
                try:
                    cb(event)
                except Exception:
                    link.counters.handler_errors += 1
                    log.exception("impostor callback failed")
        else:
            self.impostors[key] = n + 1
        now = self._clock()
        if now - self._logged.get(v.key, -math.inf) >= IMPOSTOR_LOG_S:
            self._logged[v.key] = now
            log.warning(
                "link %d: %s for vehicle %d from %s, not from its proven address: dropped "
                "(%d impostor frames on this link)",
                link.id, m._type, v.sysid, peer, link.counters.rx_impostor,
            )  # fmt: skip
