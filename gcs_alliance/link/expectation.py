"""An :class:`Expectation`: a wait for the first inbound message of some types, from a vehicle,
that satisfies a predicate, registered with the network before the request is sent so the
answer cannot be missed (made by :meth:`~gcs_alliance.link.network.Network.expecting`).
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Collection
from typing import TYPE_CHECKING

from gcs_alliance.fleet.state import VehicleRef
from gcs_alliance.link.codec import MAVLinkMessage
from gcs_alliance.link.link import Link

if TYPE_CHECKING:
    from gcs_alliance.link.network import Network

Predicate = Callable[[MAVLinkMessage], bool]


class Expectation:
    """A registered wait for the first inbound message matching types, vehicle and predicate.

    Created by :meth:`~gcs_alliance.link.network.Network.expecting` (registered at once, before
    anything is sent); use as a context manager so it is unregistered on every path.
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


__all__ = ["Expectation", "Predicate"]
