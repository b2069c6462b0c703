"""The Starlette app: the page, its static files, and the API.

    GET  /                 the page (static/index.html)
    GET  /static/...       the page's script, style and the vendored Leaflet
    GET  /api/info         what to draw: the run's meta (origin, fence, objectives, regroup),
                           live or replay, a mission's or a fleet's (``status --ui``: no
                           mission layers), the controls, the tile URL if any, the rate
    GET  /api/state        the latest frame (JSON)
    GET  /api/stream       Server-Sent Events: a frame at most every 1 / rate s, the latest
                           one (coalesced), with the events new since the last frame
    GET  /api/recording    replay only: the whole recorded run
    POST /api/command      a command of orchestrator/operator.py (JSON with "kind"),
                           executed by the source (a run's Operator, status's FleetWatch)

Access (docs/ui.md): with a token (any bind beyond loopback) every /api/ request needs the
header ``X-GCS-Token``; without one the request is refused with 403. Control requests also
need ``Content-Type: application/json`` (a cross-site form cannot send it without a CORS
preflight, which we never answer) and, on loopback, a Host header naming loopback (no DNS
rebinding).
"""

from __future__ import annotations

import hmac
import json
from collections.abc import AsyncIterator, Awaitable, Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response, StreamingResponse
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

from gcs_alliance.errors import GcsAllianceError
from gcs_alliance.orchestrator.operator import Outcome, parse_command
from gcs_alliance.ui.live import Publisher

STATIC = Path(__file__).resolve().parent / "static"
TOKEN_HEADER = "x-gcs-token"
LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "[::1]")


@dataclass
class UiSource:
    """What the app serves: ``info`` (static), ``publisher`` (live frames), ``events`` (the
    run's events so far, appended to), ``execute`` (None: read-only, as in replay) and
    ``recording`` (replay)."""

    info: dict[str, Any]
    publisher: Publisher | None = None
    events: list[dict[str, Any]] = field(default_factory=list)
    execute: Callable[[Any], Awaitable[Outcome]] | None = None
    recording: Callable[[], dict[str, Any]] | None = None


def make_app(source: UiSource, token: str | None = None) -> Starlette:
    def allowed(request: Request) -> bool:
        if token is not None:
            sent = request.headers.get(TOKEN_HEADER, "")
            return hmac.compare_digest(sent.encode(), token.encode())
        host = request.headers.get("host", "").rsplit(":", 1)[0]
        return host in LOOPBACK_HOSTS

    def refused() -> Response:
        return JSONResponse({"ok": False, "message": "forbidden: token missing or wrong"}, 403)

    async def index(request: Request) -> Response:
        return FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-store"})

    async def info(request: Request) -> Response:
        if not allowed(request):
            return refused()
        return JSONResponse(source.info)

    async def state(request: Request) -> Response:
        if not allowed(request):
            return refused()
        pub = source.publisher
        if pub is None:
            return JSONResponse({"running": False})
        if pub.clients == 0 or pub.version == 0:  # no stream keeps the frame fresh
            pub.publish()
        return Response(pub.frame, media_type="application/json")

    async def stream(request: Request) -> Response:
        if not allowed(request):
            return refused()
        pub = source.publisher
        if pub is None:
            return JSONResponse({"ok": False, "message": "no live stream in a replay"}, 404)
        return StreamingResponse(
            _sse(pub, source.events),
            media_type="text/event-stream",
            headers={"Cache-Control": "no-store"},
        )

    async def recording(request: Request) -> Response:
        if not allowed(request):
            return refused()
        if source.recording is None:
            return JSONResponse({"ok": False, "message": "not a replay"}, 404)
        return JSONResponse(source.recording())

    async def command(request: Request) -> Response:
        if not allowed(request):
            return refused()
        if request.headers.get("content-type", "").split(";")[0].strip() != "application/json":
            return JSONResponse({"ok": False, "message": "expected application/json"}, 415)
        if source.execute is None:
            return JSONResponse({"ok": False, "message": "a replay takes no commands"}, 409)
        try:
            outcome = await source.execute(parse_command(await request.json()))
        except json.JSONDecodeError:
            return JSONResponse({"ok": False, "message": "not JSON"}, 400)
        except GcsAllianceError as exc:
            return JSONResponse({"ok": False, "message": str(exc)}, 409)
        except TimeoutError:
            return JSONResponse({"ok": False, "message": "no answer in time"}, 504)
        return JSONResponse(outcome.as_dict(), 200 if outcome.ok else 502)

    return Starlette(
        routes=[
            Route("/", index),
            Route("/api/info", info),
            Route("/api/state", state),
            Route("/api/stream", stream),
            Route("/api/recording", recording),
            Route("/api/command", command, methods=["POST"]),
            Mount("/static", StaticFiles(directory=STATIC), name="static"),
        ]
    )


async def _sse(pub: Publisher, events: list[dict[str, Any]]) -> AsyncIterator[str]:
    """One SSE message per frame: ``{"state": ..., "events": [new ones]}``."""
    pub.connect()
    try:
        version, sent = 0, 0
        yield ": connected\n\n"
        while True:
            got = await pub.next_frame(version)
            if got is None:
                return
            version, frame = got
            new, sent = events[sent:], len(events)
            yield f'data: {{"state":{frame},"events":{json.dumps(new)}}}\n\n'
    finally:
        pub.disconnect()
