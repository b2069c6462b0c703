"""The HTTP API's access rules (issue 12, item 2; CONTRIBUTING.md rule 20): with a token (any
bind beyond loopback) every request without it is refused with 403; on loopback the Host must
name loopback; control requests must be JSON."""

from __future__ import annotations

from typing import Any

import pytest
from starlette.testclient import TestClient

from gcs_alliance.orchestrator.operator import Outcome
from gcs_alliance.ui.app import UiSource, make_app
from gcs_alliance.ui.server import is_loopback, new_token

TOKEN = "s3cret-token"
PAUSE = {"kind": "pause"}


def _source(done: list[Any]) -> UiSource:
    async def execute(command: Any) -> Outcome:
        done.append(command)
        return Outcome(True, "paused", {1: "OK"})

    return UiSource({"mode": "live", "meta": {}}, execute=execute)


def test_a_token_is_made_for_any_bind_beyond_loopback() -> None:
    assert new_token("127.0.0.1") is None and new_token("::1") is None
    assert new_token("localhost") is None
    for host in ("0.0.0.0", "192.168.1.10", "::", "example.org"):
        token = new_token(host)
        assert token is not None and len(token) >= 24
        assert not is_loopback(host)
    assert new_token("0.0.0.0") != new_token("0.0.0.0")


@pytest.mark.parametrize(
    ("method", "path"),
    [
        ("post", "/api/command"),
        ("get", "/api/info"),
        ("get", "/api/state"),
        ("get", "/api/stream"),
        ("get", "/api/recording"),
    ],
)
@pytest.mark.parametrize("sent", [None, "", "wrong", TOKEN + "x", TOKEN[:-1]])
def test_without_the_token_every_request_is_refused(
    method: str, path: str, sent: str | None
) -> None:
    done: list[Any] = []
    client = TestClient(make_app(_source(done), token=TOKEN), base_url="http://192.168.1.10")
    headers = {} if sent is None else {"X-GCS-Token": sent}
    r = client.request(method, path, json=PAUSE, headers=headers)
    assert r.status_code == 403
    assert TOKEN not in r.text
    assert done == []


def test_with_the_token_a_command_is_executed() -> None:
    done: list[Any] = []
    client = TestClient(make_app(_source(done), token=TOKEN), base_url="http://192.168.1.10")
    r = client.post("/api/command", json=PAUSE, headers={"X-GCS-Token": TOKEN})
    assert r.status_code == 200 and r.json()["ok"]
    assert [c.kind for c in done] == ["pause"]
    r = client.post("/api/command", json={"kind": "nope"}, headers={"X-GCS-Token": TOKEN})
    assert r.status_code == 409 and "bad command" in r.json()["message"]
    assert client.get("/").status_code == 200  # the page itself holds no data


def test_loopback_needs_no_token_but_a_loopback_host_and_json() -> None:
    done: list[Any] = []
    app = make_app(_source(done))
    local = TestClient(app, base_url="http://127.0.0.1:8765")
    assert local.post("/api/command", json=PAUSE).status_code == 200
    # DNS rebinding: a page of evil.example resolving to 127.0.0.1
    rebound = TestClient(app, base_url="http://evil.example:8765")
    assert rebound.post("/api/command", json=PAUSE).status_code == 403
    # a cross-site form post (no CORS preflight) is not JSON
    r = local.post("/api/command", content=b"kind=pause", headers={"Content-Type": "text/plain"})
    assert r.status_code == 415
    assert len(done) == 1


def test_a_replay_takes_no_commands() -> None:
    app = make_app(UiSource({"mode": "replay", "meta": {}}))
    r = TestClient(app, base_url="http://127.0.0.1").post("/api/command", json=PAUSE)
    assert r.status_code == 409
