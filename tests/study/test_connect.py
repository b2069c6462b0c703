"""Joining a Ray cluster by address retries when Ray's client proxy fails to start the
per-client server (seen in full suite runs beside two CPU burners: the server exited at start,
Ray raised ConnectionAbortedError), and gives up with an error that says what to check (no
traceback) when it keeps failing or the address has no cluster."""

from __future__ import annotations

from typing import Any

import pytest
import ray

from gcs_alliance.errors import LinkError
from gcs_alliance.study import engine

FAILED = ConnectionAbortedError(
    "Initialization failure from server:\nRuntimeError: Starting Ray client server failed. "
    "See ray_client_server_23000.err for detailed logs."
)


def _fake_ray(monkeypatch: pytest.MonkeyPatch, failures: list[BaseException]) -> list[str]:
    calls: list[str] = []

    def init(**kwargs: Any) -> None:
        calls.append(f"init {kwargs.get('address')}")
        if failures:
            raise failures.pop(0)

    monkeypatch.setattr(ray, "is_initialized", lambda: False)
    monkeypatch.setattr(ray, "init", init)
    monkeypatch.setattr(ray, "shutdown", lambda: calls.append("shutdown"))
    monkeypatch.setattr(engine, "CONNECT_RETRY_S", 0.0)
    return calls


#: Seen in a busy-machine run: the proxy found the new server process already a zombie.
ZOMBIE = ConnectionAbortedError(
    "Initialization failure from server:\npsutil.ZombieProcess: PID still exists but it's a "
    "zombie (pid=28671)"
)


def test_a_failed_client_server_start_is_retried(monkeypatch: pytest.MonkeyPatch) -> None:
    failures: list[BaseException] = [
        FAILED,
        ZOMBIE,
        RuntimeError("Starting Ray client server failed"),
    ]
    calls = _fake_ray(monkeypatch, failures)
    assert engine.connect("ray://127.0.0.1:1", None) is True
    assert calls == ["init ray://127.0.0.1:1", "shutdown"] * 3 + ["init ray://127.0.0.1:1"]


def test_it_gives_up_after_the_last_attempt(monkeypatch: pytest.MonkeyPatch) -> None:
    calls = _fake_ray(monkeypatch, [FAILED] * engine.CONNECT_ATTEMPTS)
    with pytest.raises(
        LinkError, match=r"after 4 attempt\(s\) \(ConnectionAbortedError: .*client server failed"
    ):
        engine.connect("ray://127.0.0.1:1", None)
    assert calls.count("init ray://127.0.0.1:1") == engine.CONNECT_ATTEMPTS == 4


@pytest.mark.parametrize(
    "error",
    [
        ConnectionRefusedError("no head at that address"),
        ConnectionError("ray client connection timeout"),
        ConnectionAbortedError("something else went wrong"),
    ],
)
def test_other_errors_are_not_retried(monkeypatch: pytest.MonkeyPatch, error: Exception) -> None:
    calls = _fake_ray(monkeypatch, [error])
    with pytest.raises(
        LinkError, match=r"cannot join the Ray cluster after 1 attempt.*ray start --head"
    ):
        engine.connect("ray://127.0.0.1:1", None)
    assert calls == ["init ray://127.0.0.1:1", "shutdown"]
