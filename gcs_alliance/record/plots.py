"""The figures of a run (the paper's Figs. 5-9 and two of ours), drawn from a run directory.

- ``trajectories.png``: paths coloured by alliance, leaders marked, objective zones and the
  regroup point drawn (Fig. 5)
- ``alliance_count.png`` (Fig. 6), ``communications.png`` (Fig. 7), ``speeds.png`` (Fig. 8),
  ``yaw.png`` (Fig. 9)
- ``formation_error.png`` and ``min_separation.png`` over time

No-fly zones, and the ``stalled`` / ``escaped`` events, are drawn on the trajectories; the
stalls are shaded on the two time plots of ours (docs/obstacles.md).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon
from matplotlib.ticker import MaxNLocator

from gcs_alliance.record.run import RunData

FIGURES = (
    "trajectories.png",
    "alliance_count.png",
    "communications.png",
    "speeds.png",
    "yaw.png",
    "formation_error.png",
    "min_separation.png",
)


def _save(fig: Figure, path: Path, caption: str | None = None) -> Path:
    """``caption``: what the figure counts, in small print under the axes."""
    if caption is None:
        fig.tight_layout()
    else:
        fig.text(0.01, 0.015, caption, fontsize=7, color="0.3", va="bottom")
        fig.tight_layout(rect=(0.0, 0.09, 1.0, 1.0))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _time_plot(run: RunData, ylabel: str, title: str) -> tuple[Figure, Axes]:
    fig, ax = plt.subplots(figsize=(7, 3.6))
    ax.set_xlabel("mission time (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    return fig, ax


def plot_trajectories(run: RunData, path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(7.5, 7.5))
    east, north = run.vcol("east_m"), run.vcol("north_m")
    alliance, leader = run.vcol("alliance"), run.vcol("leader")
    ids = sorted({int(a) for a in np.unique(alliance) if a >= 0})
    cmap = plt.get_cmap("tab10")
    colour = {a: cmap(i % 10) for i, a in enumerate(ids)}
    for v in range(len(run.meta["sysids"])):
        pts = np.stack([east[:, v], north[:, v]], axis=1)
        segs = np.stack([pts[:-1], pts[1:]], axis=1)
        cols = [colour.get(int(a), (0.6, 0.6, 0.6, 1.0)) for a in alliance[1:, v]]
        ax.add_collection(LineCollection(list(segs), colors=cols, linewidths=1.2))
        ax.plot(pts[0, 0], pts[0, 1], "o", color="k", ms=4)
        lead = leader[:, v] > 0.5
        step = max(1, len(pts) // 60)
        idx = np.flatnonzero(lead)[::step]
        ax.plot(pts[idx, 0], pts[idx, 1], "*", color="k", ms=6, ls="none")
    if len(run.meta["sysids"]) <= 10:
        _start_labels(ax, east[0], north[0], run.labels)
    for o in run.meta["objectives"]:
        n, e = o["position_m"]
        ax.add_patch(Circle((e, n), o["zone_radius_m"], fill=False, ls="--", color="tab:red"))
        ax.annotate(f"{o['name']} ({o['required_uavs']})", (e, n), color="tab:red", ha="center")
    rn, re_ = run.meta["regroup"]["position_m"]
    r = run.meta["regroup"]["radius_m"]
    ax.add_patch(Circle((re_, rn), r, fill=False, ls=":", color="tab:green"))
    # Above the zone, outside it: the tracks end inside the zone and come in from below.
    ax.annotate(
        "regroup",
        (re_, rn + r),
        textcoords="offset points",
        xytext=(0, 4),
        color="tab:green",
        ha="center",
        va="bottom",
        bbox={"fc": "white", "ec": "none", "alpha": 0.8, "pad": 1},
    )
    _draw_obstacles(ax, run)
    for a in ids:
        ax.plot([], [], color=colour[a], label=f"alliance {a}")
    ax.plot([], [], "*", color="k", ls="none", label="leader")
    ax.plot([], [], "o", color="k", ms=4, ls="none", label="start (UAV id)")
    ax.plot([], [], ls="--", color="tab:red", label="objective zone (required UAVs)")
    ax.plot([], [], ls=":", color="tab:green", label="regroup zone")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_title(f"Trajectories - {run.meta['mission']} (Fig. 5)")
    ax.set_aspect("equal")
    ax.autoscale()
    ax.grid(alpha=0.3)
    return _save(fig, path)


def _start_labels(ax: Axes, east: np.ndarray, north: np.ndarray, labels: list[str]) -> None:
    """Each UAV's id beside its start, pushed away from the other starts (radially from their
    centroid; starts at one point fan out evenly), with a thin line to its point."""
    ce, cn = float(np.nanmean(east)), float(np.nanmean(north))
    angles = np.arctan2(north - cn, east - ce)
    spread = np.hypot(north - cn, east - ce)
    n = len(labels)
    order = np.argsort(angles)
    for rank, v in enumerate(order):  # coinciding starts: an even fan instead
        if spread[v] < 1e-6 or np.isnan(angles[v]):
            angles[v] = 2 * np.pi * rank / n
    # labels whose directions are close get pushed out further, alternately
    out = np.full(n, 16.0)
    for rank, v in enumerate(order):
        prev = order[rank - 1]
        if rank and abs(angles[v] - angles[prev]) < np.radians(25):
            out[v] = out[prev] + 10.0
    for v, label in enumerate(labels):
        dx, dy = out[v] * np.cos(angles[v]), out[v] * np.sin(angles[v])
        ax.annotate(
            label,
            (east[v], north[v]),
            textcoords="offset points",
            xytext=(dx, dy),
            fontsize=8,
            ha="center",
            va="center",
            arrowprops={"arrowstyle": "-", "lw": 0.5, "color": "0.4"},
        )


def _draw_obstacles(ax: Axes, run: RunData) -> None:
    """No-fly zones (filled) with their margins (dotted), and each ``stalled`` (a red cross,
    with the time) and ``escaped`` event (a green triangle) where the vehicle, leader or
    follower, was (docs/obstacles.md)."""
    for z in run.meta.get("obstacles", ()):
        if "polygon_m" in z:
            pts = [(e, n) for n, e in z["polygon_m"]]
            ax.add_patch(Polygon(pts, closed=True, color="0.55", alpha=0.6, lw=0))
            ax.add_patch(Polygon(pts, closed=True, fill=False, ls=":", color="0.3", lw=0.8))
        else:
            n, e = z["center_m"]
            ax.add_patch(Circle((e, n), z["radius_m"], color="0.55", alpha=0.6, lw=0))
            ax.add_patch(
                Circle((e, n), z["radius_m"] + z["margin_m"], fill=False, ls=":", color="0.3")
            )
    t0 = run.time[0] if run.time.size else 0.0
    for e in run.events:
        if e["kind"] == "stalled":
            n, east = e["position_m"]
            ax.plot(east, n, "x", color="tab:red", ms=10, mew=2.5, zorder=5)
            ax.annotate(
                f"stalled {e['time_s'] - t0:.0f} s",
                (east, n),
                textcoords="offset points",
                xytext=(6, 6),
                color="tab:red",
                fontsize=8,
            )
        elif e["kind"] == "escaped":
            n, east = e["position_m"]
            ax.plot(east, n, "^", color="tab:green", ms=8, zorder=5)
            ax.annotate(
                f"escaped {e['time_s'] - t0:.0f} s ({e['stalled_s']:.0f} s stalled)",
                (east, n),
                textcoords="offset points",
                xytext=(6, -10),
                color="tab:green",
                fontsize=8,
            )
    ax.plot([], [], "x", color="tab:red", mew=2.5, ls="none", label="stalled")
    ax.plot([], [], "^", color="tab:green", ls="none", label="escaped")


def _mark_stalls(ax: Axes, run: RunData, t0: float) -> None:
    """Shade each stall on a time plot, from its last progress to its escape (or the end)."""
    end = run.time[-1] - t0 if run.time.size else 0.0
    began: dict[tuple[Any, Any], float] = {}
    for e in run.events:
        key = (e.get("alliance"), e.get("vehicle", e.get("leader")))
        if e["kind"] == "stalled":
            began[key] = e["stalled_since"] - t0
        elif e["kind"] == "escaped" and key in began:
            ax.axvspan(began.pop(key), e["time_s"] - t0, color="tab:red", alpha=0.12)
    for b in began.values():
        ax.axvspan(b, end, color="tab:red", alpha=0.12)


def plot_all(run: RunData, directory: Path | None = None) -> list[Path]:
    """Draw every figure into ``directory`` (default: the run's own); returns the paths."""
    out = Path(directory or run.directory)
    t = run.time - (run.time[0] if run.time.size else 0.0)
    labels = run.labels
    paths = [plot_trajectories(run, out / "trajectories.png")]

    fig, ax = _time_plot(run, "alliances", "Number of alliances (Fig. 6)")
    ax.step(t, run.column("alliance_count"), where="post")
    ax.set_yticks(range(int(np.nanmax(run.column("alliance_count"), initial=1)) + 2))
    paths.append(_save(fig, out / "alliance_count.png"))

    fig, ax = _time_plot(run, "messages received per step", "Communications (Fig. 7)")
    ax.step(t, run.column("communications"), where="post")
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylim(bottom=0)
    caption = (
        "Broadcasts received per control step (docs/algorithm.md §4): a follower the leader "
        "reaches\nthrough its alliance's links within d_commu counts 1; a vehicle cut off "
        "from its leader, 1 per neighbour."
    )
    paths.append(_save(fig, out / "communications.png", caption))

    fig, ax = _time_plot(run, "speed (m/s)", "Speeds (Fig. 8)")
    speed = np.hypot(run.vcol("vn_mps"), run.vcol("ve_mps"))
    for v, s in enumerate(labels):
        ax.plot(t, speed[:, v], label=f"UAV {s}", lw=1)
    cruise = run.meta["cruise_speed_mps"]
    ax.axhline(cruise, color="k", ls=":", lw=0.8, label=f"cruise speed {cruise:g} m/s")
    # loc="best" is matplotlib's default; said explicitly, the placement is the same and
    # matplotlib does not warn "can be slow" when the search took over 1 s of wall time (a
    # busy machine, a long run), which as a warning-turned-error failed the tests.
    ax.legend(loc="best", fontsize=7, ncol=3)
    paths.append(_save(fig, out / "speeds.png"))

    fig, ax = _time_plot(run, "yaw (deg)", "Yaw angles (Fig. 9)")
    yaw = np.degrees(np.arctan2(run.vcol("ve_mps"), run.vcol("vn_mps")))
    for v, s in enumerate(labels):
        ax.plot(t, yaw[:, v], label=f"UAV {s}", lw=1)
    ax.legend(loc="best", fontsize=7, ncol=5)  # explicit: see the speeds figure
    paths.append(_save(fig, out / "yaw.png"))

    fig, ax = _time_plot(run, "mean pair error (m)", "Formation error (worst alliance)")
    ax.semilogy(t, np.maximum(run.column("formation_error_m"), 1e-3))
    _mark_stalls(ax, run, run.time[0] if run.time.size else 0.0)
    paths.append(_save(fig, out / "formation_error.png"))

    fig, ax = _time_plot(run, "distance (m)", "Minimum separation between any two UAVs")
    ax.plot(t, run.column("min_separation_m"))
    d_wing = run.meta["d_wing_m"]
    ax.axhline(d_wing, color="tab:red", ls="--", lw=0.8, label=f"D_wing = {d_wing:g} m (wing span)")
    _mark_stalls(ax, run, run.time[0] if run.time.size else 0.0)
    ax.legend(loc="best", fontsize=8)  # explicit: see the speeds figure
    paths.append(_save(fig, out / "min_separation.png"))
    return paths
