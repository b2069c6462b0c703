"""A PX4 fixed wing's FW_AIRSPD_TRIM left as the run found it (issue 15; docs/mavlink.md
"Fixed-wing guidance").

PX4 flies a fixed wing in offboard at FW_AIRSPD_TRIM, so the control loop sets the airspeed by
writing that parameter (``link/fixed_wing.py``). PX4 autosaves parameters: left alone, the
last airspeed commanded would stay the aircraft's configured cruise speed after the run, a
setting the pilot never chose. So the value is read from every PX4 fixed wing before the first
write (:func:`read_trims`, before anything is armed) and written back when the run ends, however
it ends (:func:`restore_trims`: completed, failed, stopped by the operator, Ctrl-C, SIGTERM),
to every one of them, also one that left the formation (the value the loop wrote is ours to
undo). A SIGKILL, or a link dead at the end, leaves the last value written.

A PX4 fixed wing whose value cannot be read is not flown: the ground station would have to write
a parameter it could not put back, so the preflight stops (nothing armed) with an error naming
the vehicle. Not controlling the airspeed instead would fly the formation at one fixed speed,
which the law's speed changes (the spacing) need and would then miss silently.

The restore is best effort and bounded (:data:`RESTORE_TIMEOUT_S` per attempt,
:data:`RESTORE_ATTEMPTS`, :data:`RESTORE_BUDGET_S` in all): a vehicle whose echo never came is
reported (the output and summary.json's ``airspeed_trim``), never passed over in silence.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from gcs_alliance.errors import MissionProtocolError
from gcs_alliance.fleet.modes import MAV_TYPE_FIXED_WING
from gcs_alliance.fleet.state import VehicleKey
from gcs_alliance.link import messages as msgs
from gcs_alliance.link.fixed_wing import PX4_AIRSPEED_PARAM, PX4_TRIM_STREAM
from gcs_alliance.link.network import Network
from gcs_alliance.missionproto.protocol import ParamSetting, read_param, set_param
from gcs_alliance.missionproto.transaction import Policy
from gcs_alliance.orchestrator.preflight import MAV_AUTOPILOT_PX4, PreflightError

#: wall seconds to wait for one restore's PARAM_VALUE echo, attempts, and the whole restore
RESTORE_TIMEOUT_S = 1.0
RESTORE_ATTEMPTS = 3
RESTORE_BUDGET_S = 5.0


def px4_planes(net: Network, keys: Sequence[VehicleKey]) -> list[VehicleKey]:
    """The vehicles whose airspeed the loop sets by FW_AIRSPD_TRIM: PX4 and fixed wing."""
    return [
        k
        for k in keys
        if (v := net.fleet.get(k)).autopilot == MAV_AUTOPILOT_PX4
        and v.mav_type == MAV_TYPE_FIXED_WING
    ]


async def read_trims(
    net: Network,
    keys: Sequence[VehicleKey],
    policy: Policy | None = None,
    say: Callable[[str], None] | None = None,
) -> dict[VehicleKey, float]:
    """FW_AIRSPD_TRIM of every PX4 fixed wing of ``keys`` (PARAM_REQUEST_READ, per ``policy``);
    :class:`PreflightError` naming each vehicle that did not answer (nothing is flown)."""
    planes = px4_planes(net, keys)
    if not planes:
        return {}
    results = await asyncio.gather(
        *(read_param(net, k, PX4_AIRSPEED_PARAM, policy=policy) for k in planes),
        return_exceptions=True,
    )
    out: dict[VehicleKey, float] = {}
    failed: list[str] = []
    for k, r in zip(planes, results, strict=True):
        if isinstance(r, MissionProtocolError):
            failed.append(f"vehicle {k.sysid}: {r.reason}")
        elif isinstance(r, BaseException):
            raise r
        else:
            out[k] = r
    if failed:
        raise PreflightError(
            f"{'; '.join(failed)}: a PX4 fixed wing's airspeed is set by writing "
            f"{PX4_AIRSPEED_PARAM}, which is not done without its value to put back at the end; "
            "no vehicle was armed (check the link, or fly it with another ground station)"
        )
    if say is not None:
        say(f"{PX4_AIRSPEED_PARAM} before the run: {_values(out)} (put back at the end)")
    return out


@dataclass
class TrimRestore:
    """What the end of the run put back: ``restored`` sysid -> value, ``failed`` sysid -> why."""

    original: dict[int, float] = field(default_factory=dict)
    restored: dict[int, float] = field(default_factory=dict)
    failed: dict[int, str] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """summary.json's ``airspeed_trim``."""
        return {
            "param": PX4_AIRSPEED_PARAM,
            "original": {str(s): v for s, v in self.original.items()},
            "restored": {str(s): v for s, v in self.restored.items()},
            "failed": {str(s): why for s, why in self.failed.items()},
        }

    def lines(self) -> list[str]:
        """The output's lines: what was put back, and each vehicle where it was not."""
        out = []
        if self.restored:
            out.append(f"{PX4_AIRSPEED_PARAM} put back: " + ", ".join(
                f"vehicle {s} {v:g} m/s" for s, v in self.restored.items()))  # fmt: skip
        for s, why in self.failed.items():
            out.append(
                f"{PX4_AIRSPEED_PARAM} NOT put back on vehicle {s} ({why}): it may keep the "
                f"last airspeed commanded; set it to {self.original[s]:g} (QGC, or "
                f"MAVProxy 'param set {PX4_AIRSPEED_PARAM} {self.original[s]:g}')"
            )
        return out


async def restore_trims(
    net: Network,
    originals: dict[VehicleKey, float],
    *,
    timeout_s: float = RESTORE_TIMEOUT_S,
    attempts: int = RESTORE_ATTEMPTS,
    budget_s: float = RESTORE_BUDGET_S,
) -> TrimRestore:
    """Write every value of ``originals`` back (PARAM_SET, its echo awaited and checked), all
    vehicles at once, within ``budget_s`` wall seconds; never raises for a vehicle's failure."""
    report = TrimRestore(original={k.sysid: v for k, v in originals.items()})
    if not originals:
        return report
    policy = Policy(timeout_s=timeout_s, retries=max(0, attempts - 1))
    tasks: dict[VehicleKey, asyncio.Task[float]] = {}
    for k, value in originals.items():
        v = net.fleet.get(k)
        # a loop's write still queued on the link is superseded by this one, never sent after
        net.stream(k, PX4_TRIM_STREAM, msgs.param_set(
            v.sysid, PX4_AIRSPEED_PARAM, value, target_component=v.compid))  # fmt: skip
        setting = ParamSetting(PX4_AIRSPEED_PARAM, value)
        tasks[k] = asyncio.ensure_future(set_param(net, k, setting, policy))
    try:
        _, pending = await asyncio.wait(tasks.values(), timeout=budget_s)
    finally:
        for task in tasks.values():
            task.cancel()  # (a no-op on those done)
    for k, task in tasks.items():
        if task in pending:
            report.failed[k.sysid] = f"no answer within {budget_s:g} s"
        elif (exc := task.exception()) is not None:
            why = exc.reason if isinstance(exc, MissionProtocolError) else str(exc)
            report.failed[k.sysid] = why or type(exc).__name__
        else:
            report.restored[k.sysid] = task.result()
    return report


def _values(trims: dict[VehicleKey, float]) -> str:
    return ", ".join(f"vehicle {k.sysid} {v:g} m/s" for k, v in trims.items())


__all__ = ["RESTORE_BUDGET_S", "TrimRestore", "px4_planes", "read_trims", "restore_trims"]
