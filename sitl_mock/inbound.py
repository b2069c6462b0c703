"""The swarm's inbound side: datagrams and TCP bytes to the vehicles they are for, with the
link faults applied on the sim clock, and the queue of what a fault delays.

A shared port is one MAVLink network: its frames go to the vehicle whose sysid they target
(or to every vehicle on that port for a broadcast); with several networks
(``SwarmConfig.networks``) each has a port, a parser and its own sysids 1..255.
"""

from __future__ import annotations

import heapq
from collections import Counter
from collections.abc import Callable
from typing import Any

import numpy as np

from sitl_mock.codec import FrameParser
from sitl_mock.faults import plan_delivery
from sitl_mock.vehicle import Vehicle


class Inbound:
    """A mixin of :class:`~sitl_mock.swarm.Swarm`: the attributes below are the swarm's."""

    vehicles: list[Vehicle]
    connected: np.ndarray
    shared_counters: Counter[str]
    _t: float
    _parsers: list[FrameParser]
    _delayed: list[tuple[float, int, Callable[..., None], tuple[Any, ...]]]
    _delayed_seq: int
    #: per network of a shared port: its vehicles by sysid, and its parser
    _net_by_sysid: list[dict[int, Vehicle]]
    _net_parsers: list[FrameParser]

    def _later(self, delay_s: float, fn: Callable[..., None], *args: Any) -> None:
        """Call ``fn(*args)`` at the end of the first step at or after ``delay_s`` sim seconds
        from now: a fault's latency is kept on the sim clock, however late the loop runs."""
        self._delayed_seq += 1
        heapq.heappush(self._delayed, (self._t + delay_s, self._delayed_seq, fn, args))

    def _run_delayed(self, t: float) -> None:
        q = self._delayed
        while q and q[0][0] <= t:
            _, _, fn, args = heapq.heappop(q)
            fn(*args)

    def _datagram_handler(self, i: int) -> Any:
        def on_datagram(data: bytes, addr: Any) -> None:
            self.connected[i] = True
            v = self.vehicles[i]
            if v.dead:
                v.counters["rx_while_dead"] += 1
                return
            if v.faults.perfect_link:
                self._deliver(i, data)
                return
            delays = plan_delivery(v.faults, v.rng, self._t)
            if not delays:
                v.counters["rx_dropped_by_fault"] += 1
                return
            for d in delays:
                if d <= 0:
                    self._deliver(i, data)
                else:
                    self._later(d, self._deliver, i, data)

        return on_datagram

    def _deliver(self, i: int, data: bytes) -> None:
        v = self.vehicles[i]
        if v.dead:
            return
        for msg in self._parsers[i].feed_datagram(data):
            v.handle(msg)

    def _shared_handler(self, net: int) -> Any:
        members = self._net_by_sysid[net]
        rows = np.array([v.index for v in members.values()], dtype=np.intp)
        parser = self._net_parsers[net]

        def on_datagram(data: bytes, addr: Any) -> None:
            self.connected[rows] = True
            for msg in parser.feed_datagram(data):
                target = getattr(msg, "target_system", 0)
                if target:
                    v = members.get(target)
                    if v is None:
                        self.shared_counters["rx_wrong_target"] += 1
                        continue
                    self._deliver_message(v, msg)
                else:
                    for v in members.values():
                        self._deliver_message(v, msg)

        return on_datagram

    def _deliver_message(self, v: Vehicle, msg: Any) -> None:
        if v.dead:
            v.counters["rx_while_dead"] += 1
            return
        v.counters["rx_frames"] += 1
        if v.faults.perfect_link:
            v.handle(msg)
            return
        delays = plan_delivery(v.faults, v.rng, self._t)
        if not delays:
            v.counters["rx_dropped_by_fault"] += 1
        for d in delays:
            if d <= 0:
                v.handle(msg)
            else:
                self._later(d, v.handle, msg)

    def _tcp_handler(self, i: int) -> Any:
        parsers: dict[Any, FrameParser] = {}

        def on_data(data: bytes, conn: Any) -> None:
            self.connected[i] = True
            v = self.vehicles[i]
            parser = parsers.get(conn)
            if parser is None:
                parser = parsers[conn] = FrameParser(v.counters)
            for msg in parser.feed_stream(data):
                if v.dead:
                    continue
                delays = (
                    (0.0,) if v.faults.perfect_link else plan_delivery(v.faults, v.rng, self._t)
                )
                for d in delays:
                    if d <= 0:
                        v.handle(msg)
                    else:
                        self._later(d, v.handle, msg)

        return on_data
