"""``gcs-alliance signing setup URL ... [--signing-key-file FILE]``: provision the mission's
MAVLink 2 signing key on vehicles over the link (SETUP_SIGNING, message 256), then check that
each now sends signed frames. docs/signing.md has what ArduPilot and PX4 need."""

from __future__ import annotations

import argparse
import asyncio
import sys
from pathlib import Path

from gcs_alliance.errors import EXIT_FAILED, EXIT_OK, UsageError
from gcs_alliance.fleet.state import Vehicle
from gcs_alliance.link import Network, NetworkConfig, parse_url
from gcs_alliance.link import messages as msgs
from gcs_alliance.link.signing import KEY_ENV, SigningKey, load_key, timestamp_at


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "Send SETUP_SIGNING with the key to every vehicle seen at the URLs (over a link that is "
        "not signed yet), then listen with signing on and report which vehicles answer signed. "
        "The key is never printed. Exit 0 if every vehicle seen answers signed, 1 otherwise, "
        "2 for a bad URL or key."
    )
    sub = parser.add_subparsers(dest="action", required=True)
    setup = sub.add_parser("setup", help="provision the key on vehicles")
    setup.add_argument("urls", nargs="+", metavar="URL")
    setup.add_argument(
        "--signing-key-file",
        type=Path,
        metavar="FILE",
        help=f"the key (32 raw bytes or 64 hex digits); default ${KEY_ENV}",
    )
    setup.add_argument("--wait", type=float, default=3.0, metavar="S", help="discovery (3 s)")
    setup.add_argument("--gcs-sysid", type=int, default=255)
    setup.add_argument("--gcs-compid", type=int, default=190)


def setup_signing_message(v: Vehicle, key: SigningKey, unix_s: float) -> msgs.OutMessage:
    """SETUP_SIGNING for a vehicle: the key and our timestamp now (10 us since 2015)."""
    return msgs.out(
        "SETUP_SIGNING",
        target_system=v.sysid,
        target_component=v.compid,
        secret_key=key.secret,
        initial_timestamp=timestamp_at(unix_s),
    )


async def run_setup(args: argparse.Namespace) -> int:
    import time

    key = load_key(args.signing_key_file)
    if key is None:
        raise UsageError(f"no signing key: give --signing-key-file or set ${KEY_ENV}")
    urls = [parse_url(u) for u in args.urls]
    ident = {"gcs_sysid": args.gcs_sysid, "gcs_compid": args.gcs_compid}
    async with Network(NetworkConfig(request_telemetry=False, **ident)) as net:
        for u in urls:
            await net.add_link(u)
        await asyncio.sleep(args.wait)
        vehicles = list(net.fleet)
        for v in vehicles:
            await net.send(v.key, setup_signing_message(v, key, time.time()))
        await asyncio.sleep(0.2)  # let the writer send them before the links close
    if not vehicles:
        print(f"gcs-alliance: no vehicle seen on {', '.join(args.urls)}", file=sys.stderr)
        return EXIT_FAILED
    print(f"SETUP_SIGNING sent to {len(vehicles)} vehicle(s); checking they answer signed")
    cfg = NetworkConfig(request_telemetry=False, signing_key=key, **ident)
    async with Network(cfg) as net:
        for u in urls:
            await net.add_link(u)
        try:
            await net.wait_vehicles([v.key for v in vehicles], timeout=max(args.wait, 3.0))
        except Exception as exc:  # FleetError: which vehicles did not answer signed
            print(f"gcs-alliance: {exc}", file=sys.stderr)
            return EXIT_FAILED
    print(f"signing on: {', '.join(str(v.sysid) for v in vehicles)} answer signed")
    return EXIT_OK


def main(args: argparse.Namespace) -> int:
    return asyncio.run(run_setup(args))
