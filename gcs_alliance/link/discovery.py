"""Waiting for vehicles to be discovered (their first heartbeat), by any kind of reference: a
bare sysid, a (link, sysid) key, or a (network, sysid) over several links. Split out of
:mod:`gcs_alliance.link.network`, which calls :meth:`Discovery.found` from its heartbeat path."""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Iterable, Sequence

from gcs_alliance.errors import FleetError
from gcs_alliance.fleet.state import NetworkRef, Vehicle, VehicleRef

#: Up to this many missing vehicles are named in the error.
NAMED_MISSING = 20


class Discovery:
    """The futures waiting for vehicles, by reference."""

    def __init__(self) -> None:
        self._waiters: dict[VehicleRef, list[asyncio.Future[Vehicle]]] = {}
        self._network_refs: dict[int, set[NetworkRef]] = {}  # sysid -> the refs waited for

    def found(self, v: Vehicle) -> None:
        """``v`` was just discovered: resolve whoever waits for it by any reference."""
        groups = [r for r in self._network_refs.get(v.sysid, ()) if v.link in r.links]
        refs: list[VehicleRef] = [v.sysid, v.key, *groups]
        for ref in refs:
            for fut in self._waiters.get(ref, []):
                if not fut.done():
                    fut.set_result(v)

    async def wait(
        self,
        find: Callable[[VehicleRef], Vehicle | None],
        refs: Iterable[VehicleRef],
        timeout: float,
        labels: Sequence[str] | None,
        where: str,
    ) -> list[Vehicle]:
        """The vehicles, once each one's heartbeat was seen (``find`` looks up those already
        known); FleetError naming the missing (by ``labels``, one per ref, if given) and
        ``where`` they were looked for, after ``timeout`` s."""
        refs = list(refs)
        names = list(labels) if labels is not None else [str(r) for r in refs]
        loop = asyncio.get_running_loop()
        waiters: list[tuple[VehicleRef, asyncio.Future[Vehicle]]] = []
        for ref in refs:
            fut: asyncio.Future[Vehicle] = loop.create_future()
            v = find(ref)
            if v is not None:
                fut.set_result(v)
            waiters.append((ref, fut))
        for ref, fut in waiters:
            self._waiters.setdefault(ref, []).append(fut)
            if isinstance(ref, NetworkRef):
                self._network_refs.setdefault(ref.sysid, set()).add(ref)
        try:
            async with asyncio.timeout(timeout):
                return list(await asyncio.gather(*(f for _, f in waiters)))
        except TimeoutError:
            missing = [
                n for n, (_, f) in zip(names, waiters, strict=True) if f.cancelled() or not f.done()
            ]
            more = (
                f" and {len(missing) - NAMED_MISSING} more" if len(missing) > NAMED_MISSING else ""
            )
            raise FleetError(
                f"vehicle(s) {', '.join(missing[:NAMED_MISSING])}{more} not seen within "
                f"{timeout:g} s (no heartbeat on {where})"
            ) from None
        finally:
            for ref, fut in waiters:
                futs = self._waiters.get(ref, [])
                if fut in futs:
                    futs.remove(fut)
                if not futs:
                    self._waiters.pop(ref, None)
                    if isinstance(ref, NetworkRef):
                        self._network_refs.get(ref.sysid, set()).discard(ref)


__all__ = ["Discovery"]
