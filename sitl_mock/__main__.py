"""``python -m sitl_mock``: the same command as ``gcs-alliance sitl``."""

from __future__ import annotations

import argparse
import sys

from gcs_alliance.argv import attach_negative_values
from gcs_alliance.errors import GcsAllianceError
from sitl_mock import cli


def run(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sitl_mock", description=cli.__doc__)
    cli.configure(parser)
    args = parser.parse_args(attach_negative_values(sys.argv[1:] if argv is None else argv))
    try:
        return cli.main(args)
    except GcsAllianceError as exc:
        print(f"sitl_mock: error: {exc}", file=sys.stderr)
        return exc.exit_code


if __name__ == "__main__":
    raise SystemExit(run())
