"""An in-memory transport (no sockets) and a scripted vehicle answering through it."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.link.codec import FrameParser
from gcs_alliance.link.transports import SINGLE_PEER, Peer, Sink, Transport
from gcs_alliance.link.urls import LinkUrl


class MemoryTransport(Transport):
    """Frames we send land in ``sent`` (decoded) and go to ``on_send``; ``inject`` delivers
    bytes as if received from ``peer``."""

    def __init__(self, url: LinkUrl, sink: Sink) -> None:
        super().__init__(url, sink)
        self.sent: list[Any] = []
        self.on_send: Callable[[Any], None] | None = None
        self._parser = FrameParser()
        self.closed = False

    async def open(self) -> None:
        pass

    def send(self, data: bytes, peer: Peer | None = None) -> bool:
        for m in self._parser.parse(data) or []:
            self.sent.append(m)
            if self.on_send is not None:
                self.on_send(m)
        return True

    def inject(self, data: bytes, peer: Peer = SINGLE_PEER) -> None:
        self.sink(data, peer)

    def close(self) -> None:
        self.closed = True


class ScriptedVehicle:
    """Answers COMMAND_LONG on a MemoryTransport with the next result of ``script[command]``
    (``None`` = no answer; a tuple = several acks in a row), on the next loop iteration."""

    def __init__(
        self,
        transport: MemoryTransport,
        sysid: int = 1,
        autopilot: int = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
    ) -> None:
        self.transport = transport
        self.sysid = sysid
        self.autopilot = autopilot
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self.script: dict[int, list[int | tuple[int, ...] | None]] = {}
        self.commands: list[Any] = []
        transport.on_send = self._on_send

    def frame(self, msg: Any) -> bytes:
        data: bytes = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return data

    def heartbeat(self, base_mode: int = 1, custom_mode: int = 0) -> None:
        self.transport.inject(
            self.frame(
                mavlink.MAVLink_heartbeat_message(2, self.autopilot, base_mode, custom_mode, 4, 3)
            )
        )

    def _on_send(self, m: Any) -> None:
        if m.get_type() != "COMMAND_LONG" or m.target_system != self.sysid:
            return
        self.commands.append(m)
        plan = self.script.get(m.command, [mavlink.MAV_RESULT_ACCEPTED])
        answer = plan.pop(0) if len(plan) > 1 else plan[0]
        if answer is None:
            return
        results = answer if isinstance(answer, tuple) else (answer,)
        data = b"".join(
            self.frame(mavlink.MAVLink_command_ack_message(m.command, r, 0, 0, 255, 190))
            for r in results
        )
        asyncio.get_running_loop().call_soon(self.transport.inject, data)
