"""The project's error hierarchy (CONTRIBUTING.md rule 13).

Every error a user can cause derives from :class:`GcsAllianceError`; the CLI turns it into a
one-line message and the exit code below, never a traceback.

Exit codes (documented in the README and in ``--help``):

- 0: success
- 1: the run failed (mission not completed, a vehicle lost for good, a refused command)
- 2: bad input (a mission file, a URL, a command-line argument)
- 130: interrupted by Ctrl-C (SIGINT; 128 + 2, as a shell reports it)
- 143: terminated by SIGTERM (128 + 15: what a shell, systemd or a container runtime reports
  for a process that SIGTERM ended, so a supervisor's log reads the same as for a kill)
"""

from __future__ import annotations

import errno
from dataclasses import dataclass

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143

#: The message a SIGTERM cancels a flight's task with (``cli/signals.py``): the flight records
#: its stop as "terminated" rather than "interrupted" (``orchestrator/flight.py``).
TERMINATED = "terminated"


class Terminated(BaseException):
    """SIGTERM stopped a command that flies (``run``, ``demo``) after it had put every vehicle
    in its safe hold and written the record: exit :data:`EXIT_TERMINATED`. A BaseException,
    as KeyboardInterrupt is, so that no ``except Exception`` swallows it."""


class GcsAllianceError(Exception):
    """Base of every error this package raises on purpose."""

    exit_code: int = EXIT_FAILED


@dataclass(frozen=True)
class FieldError:
    """One rule broken at one place of a mission file.

    ``path`` is the dotted/indexed path of the field (``objectives[1].required_uavs``),
    ``message`` the rule and the offending value (``must be >= 1, got 0``).
    """

    path: str
    message: str

    def __str__(self) -> str:
        return f"{self.path}: {self.message}" if self.path else self.message


class MissionFileError(GcsAllianceError):
    """A mission file that cannot be read or breaks a rule; carries every error found."""

    exit_code = EXIT_BAD_INPUT

    def __init__(self, source: str, errors: list[FieldError]) -> None:
        self.source = source
        self.errors = errors
        lines = "\n".join(f"  {e}" for e in errors)
        super().__init__(f"{source}: {len(errors)} error(s)\n{lines}")


class UsageError(GcsAllianceError):
    """A wrong command-line argument."""

    exit_code = EXIT_BAD_INPUT


class LinkError(GcsAllianceError):
    """A connection URL that is malformed, or a link that cannot be opened."""

    exit_code = EXIT_BAD_INPUT


class CommandError(GcsAllianceError):
    """A vehicle refused a command or did not answer it.

    ``sysid`` names the vehicle, ``command`` the MAV_CMD name, ``result`` the MAV_RESULT name
    (or ``"TIMEOUT"``: no answer, ``detail`` says after how many tries), ``reason`` the
    vehicle's own words (the STATUSTEXT it sent beside the refusal, "" if none). One line:
    ``vehicle 2: MAV_CMD_COMPONENT_ARM_DISARM refused: MAV_RESULT_FAILED: "PreArm: Battery
    below minimum"`` or ``vehicle 2: MAV_CMD_NAV_LAND: no answer (no COMMAND_ACK after 4
    tries)``.
    """

    def __init__(
        self, sysid: int, command: str, result: str, detail: str = "", reason: str = ""
    ) -> None:
        self.sysid = sysid
        self.command = command
        self.result = result
        self.detail = detail
        self.reason = reason
        if result == "TIMEOUT":
            msg = f"vehicle {sysid}: {command}: no answer"
        else:
            msg = f"vehicle {sysid}: {command} refused: {result}"
        if reason:
            msg += f": {reason!r}" if '"' in reason else f': "{reason}"'
        super().__init__(f"{msg} ({detail})" if detail else msg)


class MissionProtocolError(GcsAllianceError):
    """A mission upload/download/clear that did not complete on a vehicle."""

    def __init__(self, sysid: int, operation: str, reason: str) -> None:
        self.sysid = sysid
        self.operation = operation
        self.reason = reason
        super().__init__(f"vehicle {sysid}: mission {operation} failed: {reason}")


class FleetError(GcsAllianceError):
    """The fleet is not as the mission needs it (a vehicle missing, lost or not ready)."""


class StudyFileError(MissionFileError):
    """A study file (``gcs-alliance study``) that cannot be read or breaks a rule."""


def bind_failure(proto: str, host: str, port: int, exc: OSError, hint: str) -> str:
    """One line for a socket that could not bind ``host:port``: an address already in use
    names the port and what to do (``hint``); anything else keeps the system's words."""
    if exc.errno == errno.EADDRINUSE:
        return (
            f"{proto} port {port} on {host} is already in use (another ground station, mock "
            f"or MAVProxy?): {hint}"
        )
    return f"cannot bind {proto} {host}:{port}: {exc.strerror or exc}"
