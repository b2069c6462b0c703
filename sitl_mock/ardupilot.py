"""``gcs-alliance sitl --ardupilot PATH --mission FILE``: one real ArduPilot SITL per vehicle.

This starts the user's own ArduPilot build (nothing of ArduPilot ships with gcs-alliance): for
every fleet member of the mission, one ``arducopter`` (``kind: multirotor``) or ``arduplane``
(``kind: fixed_wing``) process, instance ``-I N`` (its first serial port, SERIAL0, listens on
TCP 5760 + 10 N), home at the member's ``start_m`` about the mission's origin (converted by
:mod:`gcs_alliance.core.geodesy`, as the ground station converts positions back) and facing
the cruise heading, its sysid by ``--sysid`` and a defaults file (``MAV_SYSID``, ArduPilot
4.7's name, and ``SYSID_THISMAV`` for older builds), and the speedup asked.

The pure part (:func:`plan_instances`: binaries, homes, command lines, defaults files, URLs)
is tested without ArduPilot; :func:`run_instances` is the process management (each
instance's output to a log file in the run directory, stop on Ctrl-C), tested with a fake
executable that only accepts the arguments and sleeps.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

from gcs_alliance.core.geodesy import ned_to_geodetic
from gcs_alliance.errors import EXIT_FAILED, EXIT_OK, UsageError
from gcs_alliance.mission.model import Mission

BINARIES = {"multirotor": "arducopter", "fixed_wing": "arduplane"}
#: ``--model`` of the built-in SITL physics for each kind.
MODELS = {"multirotor": "quad", "fixed_wing": "plane"}
#: The checkout's own defaults per kind (Tools/autotest/default_params), loaded before ours.
CHECKOUT_DEFAULTS = {"multirotor": "copter.parm", "fixed_wing": "plane.parm"}
BASE_TCP_PORT = 5760
PORT_STEP = 10
STOP_GRACE_S = 5.0


@dataclass(frozen=True)
class SitlInstance:
    """One ArduPilot SITL process: what it runs, where it starts, how ``run`` reaches it."""

    sysid: int
    kind: str  # "multirotor" | "fixed_wing"
    instance: int  # -I N
    binary: Path
    home: tuple[float, float, float, float]  # lat deg, lon deg, alt m AMSL, heading deg
    speedup: float
    workdir: Path  # the process's working directory (eeprom.bin, logs)
    extra_defaults: tuple[Path, ...] = ()  # the checkout's defaults for the kind, if found

    @property
    def port(self) -> int:
        """SERIAL0's TCP port: 5760 + 10 N (ArduPilot's SITL convention)."""
        return BASE_TCP_PORT + PORT_STEP * self.instance

    @property
    def url(self) -> str:
        return f"tcp:127.0.0.1:{self.port}"

    @property
    def defaults_path(self) -> Path:
        return self.workdir / f"sysid{self.sysid}.parm"

    @property
    def log_path(self) -> Path:
        return self.workdir / "sitl.log"

    def defaults_text(self) -> str:
        return (
            f"# written by gcs-alliance sitl --ardupilot for vehicle {self.sysid}\n"
            f"MAV_SYSID {self.sysid}\n"
            f"SYSID_THISMAV {self.sysid}\n"
        )

    def argv(self) -> list[str]:
        lat, lon, alt, hdg = self.home
        defaults = ",".join(str(p) for p in (*self.extra_defaults, self.defaults_path))
        return [
            str(self.binary),
            "-w",  # wipe the eeprom: the defaults and the home below always apply
            "--model",
            MODELS[self.kind],
            "--speedup",
            f"{self.speedup:g}",
            "-I",
            str(self.instance),
            "--home",
            f"{lat:.7f},{lon:.7f},{alt:.2f},{hdg:g}",
            "--sysid",
            str(self.sysid),
            "--defaults",
            defaults,
        ]


def _executable(path: Path) -> bool:
    return path.is_file() and os.access(path, os.X_OK)


def resolve_binary(path: Path, kind: str) -> tuple[Path, tuple[Path, ...]]:
    """The binary for ``kind`` under ``path`` and the checkout's defaults for it.

    ``path`` is an ``arducopter``/``arduplane`` binary (the other kind's binary is looked for
    beside it) or an ArduPilot checkout (``build/sitl/bin/<binary>``)."""
    name = BINARIES[kind]
    if not path.exists():
        raise UsageError(
            f"--ardupilot {path}: no such file or directory (give your arducopter/arduplane "
            "binary or your ArduPilot checkout with build/sitl/bin)"
        )
    extra: tuple[Path, ...] = ()
    if path.is_dir():
        binary = path / "build" / "sitl" / "bin" / name
        parm = path / "Tools" / "autotest" / "default_params" / CHECKOUT_DEFAULTS[kind]
        extra = (parm,) if parm.is_file() else ()
        why = f"no executable build/sitl/bin/{name} in it (build it: ./waf {name[3:]})"
    elif path.name == name:
        binary = path
        why = "not an executable file"
    else:
        binary = path.parent / name
        why = f"the mission has {kind} vehicles and there is no executable {name} beside it"
    if not _executable(binary):
        raise UsageError(f"--ardupilot {path}: {why}")
    return binary, extra


def plan_instances(
    mission: Mission,
    ardupilot: Path,
    *,
    speedup: float,
    run_dir: Path,
    instance_base: int = 0,
) -> list[SitlInstance]:
    """One :class:`SitlInstance` per fleet member, in the fleet's order (instance
    ``instance_base + i``); raises :class:`UsageError` for a missing binary or a bad option."""
    if not speedup > 0:
        raise UsageError(f"--speedup must be > 0, got {speedup:g}")
    if instance_base < 0:
        raise UsageError(f"--instance-base must be >= 0, got {instance_base}")
    o = mission.origin
    heading = float(mission.cruise.heading_deg) % 360.0
    out: list[SitlInstance] = []
    for i, v in enumerate(mission.fleet):
        kind = "fixed_wing" if v.kind.value == "fixed_wing" else "multirotor"
        binary, extra = resolve_binary(ardupilot, kind)
        lat, lon, alt = ned_to_geodetic(
            float(v.start_m[0]), float(v.start_m[1]), 0.0, o.lat_deg, o.lon_deg, o.alt_m
        )
        out.append(
            SitlInstance(
                sysid=v.sysid,
                kind=kind,
                instance=instance_base + i,
                binary=binary,
                home=(lat, lon, alt, heading),
                speedup=speedup,
                workdir=run_dir / f"vehicle{v.sysid}",
                extra_defaults=extra,
            )
        )
    return out


def print_plan(instances: Sequence[SitlInstance], out: TextIO) -> None:
    print(f"ardupilot sitl: {len(instances)} instance(s), your build", file=out)
    for s in instances:
        print(
            f"  sysid {s.sysid:3d} ({s.kind}): {s.url}  -I {s.instance}  {s.binary.name}  "
            f"home {s.home[0]:.7f},{s.home[1]:.7f}  log {s.log_path}",
            file=out,
        )
    print("  run: gcs-alliance run --mission FILE " + " ".join(s.url for s in instances), file=out)
    out.flush()


async def run_instances(instances: Sequence[SitlInstance], out: TextIO, stop: asyncio.Event) -> int:
    """Start every instance (its output to ``workdir/sitl.log``), print the URLs, wait for
    ``stop`` (Ctrl-C) or for an instance to exit, then stop them all (SIGTERM, then SIGKILL
    after :data:`STOP_GRACE_S`). 0 when stopped, 1 when an instance exited by itself."""
    procs: list[asyncio.subprocess.Process] = []
    try:
        for s in instances:
            s.workdir.mkdir(parents=True, exist_ok=True)
            s.defaults_path.write_text(s.defaults_text())
            with s.log_path.open("wb") as log:
                try:
                    proc = await asyncio.create_subprocess_exec(
                        *s.argv(),
                        cwd=s.workdir,
                        stdin=asyncio.subprocess.DEVNULL,
                        stdout=log,
                        stderr=asyncio.subprocess.STDOUT,
                    )
                except OSError as exc:  # e.g. a binary for another machine (ENOEXEC)
                    raise UsageError(f"--ardupilot: cannot start {s.binary}: {exc}") from exc
                procs.append(proc)
        print_plan(instances, out)
        # Futures of this call only, awaited or cancelled before it returns (rule 6).
        waits = [asyncio.ensure_future(p.wait()) for p in procs]
        stopped = asyncio.ensure_future(stop.wait())
        try:
            done, _ = await asyncio.wait([stopped, *waits], return_when=asyncio.FIRST_COMPLETED)
        finally:
            for f in (stopped, *waits):
                f.cancel()
        if stopped in done:
            print("ardupilot sitl: stopping", file=out)
            return EXIT_OK
        for s, p in zip(instances, procs, strict=True):
            if p.returncode is not None:
                print(
                    f"ardupilot sitl: vehicle {s.sysid} exited with {p.returncode}; "
                    f"see {s.log_path}",
                    file=out,
                )
        return EXIT_FAILED
    finally:
        await _stop_all(procs)


async def _stop_all(procs: Sequence[asyncio.subprocess.Process]) -> None:
    for p in procs:
        if p.returncode is None:
            with contextlib.suppress(ProcessLookupError):
                p.terminate()
    for p in procs:
        try:
            async with asyncio.timeout(STOP_GRACE_S):
                await p.wait()
        except TimeoutError:
            with contextlib.suppress(ProcessLookupError):
                p.kill()
            await p.wait()
