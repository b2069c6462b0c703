"""The command line: help, dispatch and the one-line error contract (exit codes 0/1/2/130)."""

from __future__ import annotations

import argparse
import signal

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


def test_negative_numbers_after_an_option_are_its_value() -> None:
    from gcs_alliance.argv import attach_negative_values

    words = ["status", "--origin", "-35.36,149.16", "--once", "udp:1", "--x", "-3"]
    assert attach_negative_values(words) == [
        "status", "--origin=-35.36,149.16", "--once", "udp:1", "--x=-3"
    ]  # fmt: skip
    assert attach_negative_values(["--origin=-1,2", "-v"]) == ["--origin=-1,2", "-v"]


def test_southern_origin_parses_in_either_form() -> None:
    from gcs_alliance.argv import attach_negative_values

    parser = cli.build_parser("status")
    for words in (["--origin", "-35.36,149.16"], ["--origin=-35.36,149.16"]):
        args = parser.parse_args(attach_negative_values(["status", *words, "udp:127.0.0.1:1"]))
        assert args.origin == "-35.36,149.16"


def test_run_without_any_url_is_bad_input(capsys: pytest.CaptureFixture[str]) -> None:
    from pathlib import Path

    mission = Path(__file__).parent / "missionproto" / "small_mission.yaml"
    assert cli.main(["run", "--mission", str(mission)]) == 2
    assert "no connection URL" in capsys.readouterr().err


def test_a_command_started_with_sigint_ignored_takes_it_back() -> None:
    """A background job of a non-interactive shell starts with SIGINT ignored: ``main`` makes
    it KeyboardInterrupt again (so that asyncio.run installs its Ctrl-C handler), and leaves
    any other disposition alone."""
    before = signal.getsignal(signal.SIGINT)
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        assert cli.take_back_sigint() is True
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
        assert cli.take_back_sigint() is False  # not ignored now: nothing to do

        def mine(signum: int, frame: object) -> None:
            pass

        signal.signal(signal.SIGINT, mine)
        assert cli.take_back_sigint() is False
        assert signal.getsignal(signal.SIGINT) is mine
        # and main() does it before anything else (here: the top-level --help)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        with pytest.raises(SystemExit):
            cli.main(["--help"])
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, before)


def test_sigterm_cancels_the_flight_with_its_reason_then_raises_terminated() -> None:
    """cli/signals.py: a SIGTERM while a flight runs cancels its task with the message
    "terminated" (the flight records it: orchestrator/flight.py), lets its clean-up await,
    then raises Terminated (exit 143); the process's SIGTERM disposition is put back."""
    import asyncio
    import os

    from gcs_alliance.cli.signals import stop_on_sigterm
    from gcs_alliance.errors import Terminated
    from gcs_alliance.orchestrator.flight import _abort_reason

    seen: list[str] = []

    async def flight() -> None:
        try:
            async with asyncio.timeout(60):
                os.kill(os.getpid(), signal.SIGTERM)
                await asyncio.Event().wait()
        except asyncio.CancelledError as exc:
            seen.append(_abort_reason(exc))
            await asyncio.sleep(0)  # the safe hold awaits its acks
            os.kill(os.getpid(), signal.SIGTERM)  # a second one: ignored, the hold finishes
            await asyncio.sleep(0.01)
            seen.append("held")
            raise

    before = signal.getsignal(signal.SIGTERM)
    try:
        with pytest.raises(Terminated):
            asyncio.run(stop_on_sigterm(flight()))
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
    finally:
        signal.signal(signal.SIGTERM, before)
    assert seen == ["terminated", "held"]
    assert _abort_reason(asyncio.CancelledError()) == "interrupted"  # Ctrl-C, as before


def test_demo_flies_the_paper_mission_as_arduplane_by_default() -> None:
    """``make demo`` (no arguments): the paper's fixed-wing UAVs as the mock's ArduPlane; its
    flight over UDP is tests/e2e/test_fixed_wing_over_udp.py (``fly_on_mock``, ``plane``)."""
    from gcs_alliance.cli.demo import fixed_wing_personality

    parser = cli.build_parser("demo")
    args = parser.parse_args(["demo"])
    assert (fixed_wing_personality(args), args.autopilot) == ("plane", "ardupilot")
    assert args.mission.name == "paper_drones2022.yaml"
    copter = parser.parse_args(["demo", "--fixed-wing", "copter"])
    assert fixed_wing_personality(copter) == "copter"
    # PX4 fixed wing completes the paper mission too (issue 15): planes unless asked
    assert fixed_wing_personality(parser.parse_args(["demo", "--autopilot", "px4"])) == "plane"
    px4_copter = parser.parse_args(["demo", "--autopilot", "px4", "--fixed-wing", "copter"])
    assert fixed_wing_personality(px4_copter) == "copter"
