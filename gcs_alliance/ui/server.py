"""uvicorn serving the app inside the running event loop (a task of the caller's TaskGroup; no
thread), on a socket we bind ourselves so that port 0 gives an ephemeral port we can print.

Deny by default (CONTRIBUTING.md rule 20): bound to 127.0.0.1 unless told otherwise; any other
address gets a random token, printed once in the URL's fragment (a browser never sends the
fragment to a server, so it is in no access log; we keep uvicorn's access log off anyway)."""

from __future__ import annotations

import contextlib
import ipaddress
import secrets
import socket
from collections.abc import Generator

import uvicorn
from starlette.types import ASGIApp

from gcs_alliance.errors import UsageError


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def new_token(host: str) -> str | None:
    """A token for a bind beyond loopback; None on loopback."""
    return None if is_loopback(host) else secrets.token_urlsafe(24)


class _Server(uvicorn.Server):
    @contextlib.contextmanager
    def capture_signals(self) -> Generator[None, None, None]:
        # Ctrl-C belongs to the ground station (it brakes the fleet), not to the web server.
        yield


class UiServer:
    """``bind()`` then ``run()`` in a TaskGroup; ``stop()`` ends ``run()`` within a second.
    The socket listens from ``bind()`` on, so a browser may connect before uvicorn has started:
    it waits in the backlog, and nobody needs to wait for a "started" signal."""

    def __init__(self, app: ASGIApp, host: str = "127.0.0.1", port: int = 0) -> None:
        self.app, self.host, self.port = app, host, port
        self._sock: socket.socket | None = None
        self._server: _Server | None = None

    def bind(self) -> tuple[str, int]:
        family = socket.AF_INET6 if ":" in self.host else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((self.host, self.port))
        except OSError as exc:
            sock.close()
            raise UsageError(f"--ui-host/--ui-port {self.host}:{self.port}: {exc}") from None
        sock.listen(64)
        sock.setblocking(False)
        self._sock = sock
        self.port = sock.getsockname()[1]
        return self.host, self.port

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    async def run(self) -> None:
        if self._sock is None:
            self.bind()
        assert self._sock is not None
        config = uvicorn.Config(
            self.app,
            log_level="warning",
            access_log=False,
            lifespan="off",
            timeout_graceful_shutdown=1,
            ws="none",
        )
        self._server = _Server(config)
        try:
            await self._server.serve(sockets=[self._sock])
        finally:
            self._sock.close()

    def stop(self) -> None:
        if self._server is not None:
            self._server.should_exit = True
