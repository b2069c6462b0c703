"""Joining a cluster by ``ray://`` retries when Ray's client proxy fails to start the server
for this client, as the client reports it (a ConnectionAbortedError wrapping the proxy's
RuntimeError, seen in a busy-machine `make test`), and gives up with that error after
``CONNECT_ATTEMPTS``. A fake ``ray`` module: no cluster, no wait."""

from __future__ import annotations

import sys
import types
from typing import Any

import pytest

from gcs_alliance.study import engine

PROXY_FAILED = (
    "Initialization failure from server:\nTraceback (most recent call last):\n"
    "RuntimeError: Starting Ray client server failed. See ray_client_server_23000.err for "
    "detailed logs."
)


def _fake_ray(monkeypatch: pytest.MonkeyPatch, failures: list[BaseException]) -> list[str]:
    calls: list[str] = []

    def init(**kwargs: Any) -> None:
        calls.append(f"init {kwargs.get('address')}")
        if failures:
            raise failures.pop(0)

    fake = types.SimpleNamespace(
        is_initialized=lambda: False, init=init, shutdown=lambda: calls.append("shutdown")
    )
    monkeypatch.setitem(sys.modules, "ray", fake)
    monkeypatch.setattr(
        "gcs_alliance.study.engine.time.sleep", lambda s: calls.append(f"sleep {s:g}")
    )
    return calls


def test_a_failed_client_server_start_is_retried(monkeypatch: pytest.MonkeyPatch) -> None:
    calls = _fake_ray(monkeypatch, [ConnectionAbortedError(PROXY_FAILED)])
    assert engine.connect("ray://127.0.0.1:10001", None) is True
    wait = f"sleep {engine.CONNECT_RETRY_S:g}"
    assert calls == ["init ray://127.0.0.1:10001", "shutdown", wait, "init ray://127.0.0.1:10001"]


def test_it_gives_up_after_the_last_attempt(monkeypatch: pytest.MonkeyPatch) -> None:
    failures: list[BaseException] = [
        ConnectionAbortedError(PROXY_FAILED) for _ in range(engine.CONNECT_ATTEMPTS)
    ]
    calls = _fake_ray(monkeypatch, failures)
    with pytest.raises(ConnectionAbortedError, match="client server failed"):
        engine.connect("ray://127.0.0.1:10001", None)
    assert sum(c.startswith("init") for c in calls) == engine.CONNECT_ATTEMPTS


def test_other_errors_are_not_retried(monkeypatch: pytest.MonkeyPatch) -> None:
    calls = _fake_ray(monkeypatch, [ConnectionRefusedError("no head at that address")])
    with pytest.raises(ConnectionRefusedError):
        engine.connect("ray://127.0.0.1:10001", None)
    assert calls == ["init ray://127.0.0.1:10001"]
