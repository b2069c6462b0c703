"""A study's figures: for each axis, completion rate, minimum separation, mission time and final
formation error against that axis's values, with their 95 % intervals (Wilson for the rate, t
for the means); one line per value of the next axis, the others pooled."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from gcs_alliance.study.stats import summarize

PANELS = (
    ("completion", "completion rate"),
    ("min_separation_m", "min separation (m)"),
    ("mission_time_s", "mission time (s)"),
    ("final_formation_error_m", "final formation error (m)"),
)


def _numeric(values: Sequence[Any]) -> bool:
    return all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)


def plot_study(
    rows: Sequence[dict[str, Any]], axes: Mapping[str, Sequence[Any]], out_dir: Path, name: str
) -> list[Path]:
    """Write ``<axis>.png`` per swept axis into ``out_dir``; returns the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    swept = [a for a, v in axes.items() if len(v) > 1] or list(axes)[:1]
    paths = []
    for axis in swept:
        values = list(axes[axis])
        others = [a for a in swept if a != axis]
        series = others[0] if others else None
        keys = [axis] if series is None else [series, axis]
        lines = summarize(rows, keys)
        fig, panels = plt.subplots(2, 2, figsize=(10, 7), constrained_layout=True)
        x_of = {v: (v if _numeric(values) else i) for i, v in enumerate(values)}
        for ax, (metric, label) in zip(panels.flat, PANELS, strict=True):
            groups = [None] if series is None else list(axes[series])
            for g in groups:
                pts = [ln for ln in lines if series is None or ln[series] == g]
                pts.sort(key=lambda ln: values.index(ln[axis]))
                xs = [x_of[ln[axis]] for ln in pts]
                ys = [ln[metric] for ln in pts]
                lo = [max(0.0, ln[metric] - ln[f"{metric}_low"]) for ln in pts]
                hi = [max(0.0, ln[f"{metric}_high"] - ln[metric]) for ln in pts]
                ax.errorbar(
                    xs,
                    ys,
                    yerr=[lo, hi],
                    marker="o",
                    capsize=3,
                    label=None if series is None else f"{series}={g}",
                )
            ax.set_xlabel(axis)
            ax.set_ylabel(label)
            if metric == "completion":
                ax.set_ylim(-0.05, 1.05)
            if not _numeric(values):
                ax.set_xticks(range(len(values)), [str(v) for v in values])
            ax.grid(alpha=0.3)
        if series is not None:
            # explicit "best" (the default): no load-dependent "can be slow" warning
            panels.flat[0].legend(loc="best", fontsize="small")
        fig.suptitle(f"{name}: against {axis} (95 % intervals)")
        path = out_dir / f"{axis.replace('/', '_')}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths
