"""Command-line words before argparse sees them.

argparse takes a word that starts with ``-`` for an option unless it is a plain negative
number, so ``--origin -35.36,149.16`` (a southern latitude, ArduPilot's default SITL home)
fails with "expected one argument". :func:`attach_negative_values` writes such a value as
``--origin=-35.36,149.16``, which argparse reads as meant.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

_NUMBERS = re.compile(r"^-\d[\d.,eE+-]*$")  # -35.36 or -35.36,149.16,584


def attach_negative_values(argv: Sequence[str]) -> list[str]:
    """``[..., "--opt", "-1.5,2"]`` -> ``[..., "--opt=-1.5,2"]`` for every long option followed
    by a word of numbers that starts with a minus sign."""
    out: list[str] = []
    words = list(argv)
    i = 0
    while i < len(words):
        w = words[i]
        nxt = words[i + 1] if i + 1 < len(words) else None
        if w.startswith("--") and "=" not in w and nxt is not None and _NUMBERS.match(nxt):
            out.append(f"{w}={nxt}")
            i += 2
            continue
        out.append(w)
        i += 1
    return out
