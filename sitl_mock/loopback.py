"""A peer's UDP socket on 127.0.0.1, as the small fake vehicles stand on it: the loopback tests'
(``tests/link/fake_vehicle.py``) and the live fuzzing's (``benchmarks/fuzz_live.py``). Both
import it from here, since a benchmark may not import the tests. The ground station reaches such
a peer by :attr:`LoopbackPeer.url` (``udpout:``): the peer listens, the ground station sends
first (as with the mock's own vehicles, ``Swarm.urls``)."""

from __future__ import annotations

import asyncio


class LoopbackPeer:
    """The port and the URL of ``transport``, a UDP endpoint bound to 127.0.0.1."""

    transport: asyncio.DatagramTransport | None

    @property
    def port(self) -> int:
        assert self.transport is not None
        return int(self.transport.get_extra_info("sockname")[1])

    @property
    def url(self) -> str:
        return f"udpout:127.0.0.1:{self.port}"
