"""Confidence intervals and the per-cell summary of a study (docs/studies.md).

Rates (completion, collision) get the Wilson score interval; means (minimum separation,
mission time, final formation error) Student's t interval, both at 95 %.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy import stats

Z95 = 1.959963984540054


def wilson(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a proportion (low, high); (0, 1) for n = 0."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def mean_ci(values: Sequence[float], level: float = 0.95) -> tuple[float, float, float]:
    """(mean, low, high) of Student's t interval; NaN for no values, the mean for one."""
    x = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if x.size == 0:
        return math.nan, math.nan, math.nan
    m = float(x.mean())
    if x.size == 1:
        return m, m, m
    half = float(stats.t.ppf(0.5 + level / 2, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size))
    return m, m - half, m + half


#: (column of the summary, column of the rows, kind) for every summarised figure.
METRICS = (
    ("completion", "completed", "rate"),
    ("collision", "collision", "rate"),
    ("min_separation_m", "min_separation_m", "mean"),
    ("mission_time_s", "mission_time_s", "mean"),
    ("final_formation_error_m", "final_formation_error_m", "mean"),
)


def summarize(rows: Sequence[dict[str, Any]], by: Sequence[str]) -> list[dict[str, Any]]:
    """One line per distinct value of the columns ``by`` (in first-seen order): ``n`` and, for
    every metric, its value and 95 % interval (``_low``, ``_high``). Also the worst minimum
    separation of the group (``min_separation_worst_m``)."""
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(tuple(r[c] for c in by), []).append(r)
    out = []
    for values, group in groups.items():
        line: dict[str, Any] = dict(zip(by, values, strict=True))
        line["n"] = len(group)
        for name, column, kind in METRICS:
            col = [r[column] for r in group]
            if kind == "rate":
                k = sum(bool(v) for v in col)
                low, high = wilson(k, len(col))
                line[name], line[f"{name}_low"], line[f"{name}_high"] = k / len(col), low, high
            else:
                line[name], line[f"{name}_low"], line[f"{name}_high"] = mean_ci(col)
        seps = [r["min_separation_m"] for r in group if r["min_separation_m"] is not None]
        line["min_separation_worst_m"] = min(seps) if seps else math.nan
        out.append(line)
    return out


def markdown_table(lines: Sequence[dict[str, Any]], by: Sequence[str]) -> str:
    """The summary as a Markdown table: value [low, high] per metric."""

    def fmt(v: Any) -> str:
        return f"{v:g}" if isinstance(v, float) else str(v)

    head = [*by, "n", "completed", "collision", "min sep. m (worst)", "time s", "form. err. m"]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for line in lines:
        cells = [fmt(line[c]) for c in by] + [str(line["n"])]
        for name, digits in (("completion", 2), ("collision", 2)):
            cells.append(
                f"{line[name]:.{digits}f} [{line[name + '_low']:.2f}, {line[name + '_high']:.2f}]"
            )
        cells.append(
            f"{line['min_separation_m']:.1f} [{line['min_separation_m_low']:.1f}, "
            f"{line['min_separation_m_high']:.1f}] ({line['min_separation_worst_m']:.1f})"
        )
        for name, digits in (("mission_time_s", 0), ("final_formation_error_m", 2)):
            cells.append(
                f"{line[name]:.{digits}f} [{line[name + '_low']:.{digits}f}, "
                f"{line[name + '_high']:.{digits}f}]"
            )
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"
