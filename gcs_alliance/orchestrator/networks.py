"""A mission's MAVLink networks on the ground station (issue 13): which URLs each network
opens, and where each vehicle of the fleet is then looked for.

A mission without ``networks`` is one network: its vehicles are looked for by sysid on every
link (the URLs of ``fleet[].url`` and the command line). With ``networks`` each vehicle is
(network, sysid): looked for on its own network's links only, so the same sysid on two
networks is two vehicles (docs/mission-format.md, "networks").
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

from gcs_alliance.errors import UsageError
from gcs_alliance.fleet.state import NetworkRef, VehicleKey, VehicleRef
from gcs_alliance.link.link import Link
from gcs_alliance.link.network import Network
from gcs_alliance.link.urls import LinkUrl, parse_url
from gcs_alliance.mission.model import Mission

#: Called for each link opened: the link, its parsed URL and how many vehicles its network has.
OnLink = Callable[[Link, LinkUrl, int], None]


def parse_network_args(values: Sequence[str]) -> dict[str, tuple[str, ...]]:
    """``--network NAME=URL`` words (repeatable; a name given twice gets both URLs), each URL
    checked. UsageError for a word without ``=``, an empty name or a bad URL."""
    out: dict[str, list[str]] = {}
    for word in values:
        name, sep, url = word.partition("=")
        if not sep or not name.strip() or not url.strip():
            raise UsageError(
                f"--network {word!r}: expected NAME=URL, e.g. --network north=udpin:0.0.0.0:14550"
            )
        parse_url(url)
        out.setdefault(name.strip(), []).append(url.strip())
    return {k: tuple(v) for k, v in out.items()}


def network_urls(
    mission: Mission, overrides: Mapping[str, Sequence[str]]
) -> dict[str, tuple[str, ...]]:
    """Each of the mission's networks with its URLs: the command line's (``overrides``)
    replace the file's for the networks they name; every URL checked before any is opened.
    UsageError for a network the file does not declare."""
    if overrides and not mission.networks:
        raise UsageError(
            f"--network {next(iter(overrides))}=...: the mission file declares no networks; "
            "give its URLs as URL arguments instead"
        )
    for name in overrides:
        if name not in mission.networks:
            raise UsageError(
                f"--network {name}=...: the mission has no network {name!r} "
                f"(it has {', '.join(mission.networks)})"
            )
    out: dict[str, tuple[str, ...]] = {}
    for name, spec in mission.networks.items():
        urls = tuple(overrides.get(name) or spec.urls)
        for u in urls:
            parse_url(u)
        out[name] = urls
    return out


def vehicles_on(mission: Mission, network: str) -> int:
    return sum(1 for i in range(len(mission.fleet)) if mission.network_of(i) == network)


async def open_networks(
    net: Network,
    mission: Mission,
    urls: Mapping[str, Sequence[str]],
    on_link: OnLink | None = None,
) -> list[VehicleRef]:
    """Open every network's links; returns, per fleet member, where it is to be found: its
    sysid on its network's one link (a :class:`VehicleKey`), or on any of its links (a
    :class:`NetworkRef`)."""
    links: dict[str, list[int]] = {}
    for name in mission.networks:
        n = vehicles_on(mission, name)
        for url in urls.get(name) or mission.networks[name].urls:
            parsed = parse_url(url)
            link = await net.add_link(parsed)
            links.setdefault(name, []).append(link.id)
            if on_link is not None:
                on_link(link, parsed, n)
    refs: list[VehicleRef] = []
    for i, v in enumerate(mission.fleet):
        on = mission.network_of(i)
        assert on is not None  # a mission with networks puts every vehicle on one
        ids = links[on]
        refs.append(
            VehicleKey(ids[0], v.sysid) if len(ids) == 1 else NetworkRef(tuple(ids), v.sysid)
        )
    return refs
