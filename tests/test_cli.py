"""The command line: help, dispatch and the one-line error contract (exit codes 0/1/2/130)."""

from __future__ import annotations

import argparse

import pytest

from gcs_alliance.cli import main as cli
from gcs_alliance.errors import CommandError, UsageError


def test_top_level_help_lists_every_command(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        cli.main(["--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    for name in cli.COMMANDS:
        assert name in out
    assert "exit status" in out


@pytest.mark.parametrize("command", sorted(cli.COMMANDS))
def test_every_command_has_its_own_help(command: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        cli.main([command, "--help"])
    assert info.value.code == 0
    assert len(capsys.readouterr().out) > 200


def _fake(monkeypatch: pytest.MonkeyPatch, error: BaseException) -> None:
    def configure(parser: argparse.ArgumentParser) -> None:
        pass

    def main(args: argparse.Namespace) -> int:
        raise error

    class Module:
        pass

    module = Module()
    module.configure = configure  # type: ignore[attr-defined]
    module.main = main  # type: ignore[attr-defined]
    monkeypatch.setattr("importlib.import_module", lambda name: module)


def test_errors_of_concurrent_tasks_are_one_line_each(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    group = ExceptionGroup(
        "tasks",
        [
            CommandError(2, "MAV_CMD_NAV_TAKEOFF", "MAV_RESULT_DENIED"),
            ExceptionGroup("inner", [UsageError("bad thing")]),
        ],
    )
    _fake(monkeypatch, group)
    assert cli.main(["status"]) == 1
    err = capsys.readouterr().err.splitlines()
    assert err == [
        "gcs-alliance: error: vehicle 2: MAV_CMD_NAV_TAKEOFF refused: MAV_RESULT_DENIED",
        "gcs-alliance: error: bad thing",
    ]


def test_a_bug_in_a_group_is_not_hidden(monkeypatch: pytest.MonkeyPatch) -> None:
    _fake(monkeypatch, ExceptionGroup("tasks", [UsageError("x"), ZeroDivisionError()]))
    with pytest.raises(ExceptionGroup):
        cli.main(["status"])


def test_interrupt_is_130(monkeypatch: pytest.MonkeyPatch) -> None:
    _fake(monkeypatch, KeyboardInterrupt())
    assert cli.main(["status"]) == 130
