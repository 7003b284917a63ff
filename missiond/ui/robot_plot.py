"""The figure of a flight beside a ground robot (``missiond demo robot``'s ``flight.json``,
``missiond plot robot``): what the robot drove, what the UAV flew and where it looked."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from missiond.ui.plots import CONTACT, FLOWN, OBSTACLE, new_figure
from planners.grid import FloatArray

if TYPE_CHECKING:
    from matplotlib.figure import Figure

REEL_PATH = "#000000"
VIEWPOINT = "#1f77b4"
TARGET = "#ff7f0e"
REPLAN = "#8c564b"
TRUE_PATH = "#7f7f7f"


def _flight_points(samples: Sequence[dict[str, Any]], key: str) -> FloatArray:
    pts = [s[key] for s in samples if s.get(key) is not None]
    return np.asarray(pts, dtype=np.float64).reshape(-1, 3)


def _distinct(points: Sequence[Sequence[float]], tol_m: float = 0.05) -> FloatArray:
    out: list[Sequence[float]] = []
    for p in points:
        if all(math.dist(p, q) > tol_m for q in out):
            out.append(p)
    return np.asarray(out, dtype=np.float64).reshape(-1, 3)


def _position_at(samples: Sequence[dict[str, Any]], t: float) -> list[float] | None:
    """The estimated position of the first sample at or after ``t`` (Unix s)."""
    for s in samples:
        if s.get("t") is not None and s["t"] >= t and s.get("position") is not None:
            return list(s["position"])
    return None


def _count(n: int, what: str) -> str:
    return f"{n} {what}{'' if n == 1 else 's'}"


def ground_robot_figure(flight: dict[str, Any], *, title: str | None = None) -> Figure:
    """A flight beside a ground robot (``missiond demo robot``'s ``flight.json``): top view
    (x-y) and side view (x-z) of the obstacles (and those a ``map`` added mid-flight), the
    reel's path as the robot drove, the UAV's path (estimated; the simulated world's true
    path thin when recorded), the contact points, each viewpoint chosen and its target, and
    where a replan started.

    ``flight``: ``bounds`` [[x, y, z], [x, y, z]], ``obstacles`` and ``added`` (lists of
    [min, max] boxes), ``telemetry`` (samples with ``t``, ``position``, ``tether_origin``,
    ``contacts``), ``events`` (as published; ``view`` and ``replanned`` are drawn) and
    optionally ``truth`` (rows with ``true_x`` .. ``true_z``)."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch, Rectangle

    lo, hi = (np.asarray(b, dtype=np.float64) for b in flight["bounds"])
    tel = flight.get("telemetry", [])
    events = flight.get("events", [])
    uav = _flight_points(tel, "position")
    reel = _flight_points(tel, "tether_origin")
    contacts = _distinct([c for s in tel for c in (s.get("contacts") or [])[1:]])
    views = [e for e in events if e.get("kind") == "view"
             and e.get("action") in ("chosen", "rechosen") and e.get("viewpoint")]
    viewpoints = _distinct([e["viewpoint"] for e in views], 0.01)
    targets = _distinct([e["target"] for e in views if e.get("target")], 0.3)
    replans = [(e.get("cause", "?"), _position_at(tel, float(e["t"]))) for e in events
               if e.get("kind") == "replanned"]
    truth = flight.get("truth") or []
    true_path = np.asarray([[r["true_x"], r["true_y"], r["true_z"]] for r in truth],
                           dtype=np.float64).reshape(-1, 3)

    fig = new_figure(11.0, 5.6)
    span = hi - lo
    gs = fig.add_gridspec(1, 2, width_ratios=(float(span[1]), float(span[2]) * 1.6))
    ax_top = fig.add_subplot(gs[0, 0])
    ax_side = fig.add_subplot(gs[0, 1])
    for ax, (i, j), name in ((ax_top, (0, 1), "top view (x-y)"),
                             (ax_side, (0, 2), "side view (x-z)")):
        for box_lo, box_hi in flight.get("obstacles", []):
            ax.add_patch(Rectangle((box_lo[i], box_lo[j]), box_hi[i] - box_lo[i],
                                   box_hi[j] - box_lo[j], facecolor=OBSTACLE, alpha=0.8,
                                   edgecolor=OBSTACLE, zorder=1))
        for box_lo, box_hi in flight.get("added", []):
            ax.add_patch(Rectangle((box_lo[i], box_lo[j]), box_hi[i] - box_lo[i],
                                   box_hi[j] - box_lo[j], facecolor="none", hatch="////",
                                   edgecolor=OBSTACLE, linewidth=1.2, zorder=1))
        if len(true_path):
            ax.plot(true_path[:, i], true_path[:, j], color=TRUE_PATH, linewidth=0.8, zorder=3)
        if len(uav):
            ax.plot(uav[:, i], uav[:, j], color=FLOWN, linewidth=1.6, zorder=4)
        if len(reel):
            ax.plot(reel[:, i], reel[:, j], color=REEL_PATH, linewidth=2.4, zorder=4)
            ax.scatter([reel[0, i]], [reel[0, j]], s=50, marker="s", color=REEL_PATH, zorder=6)
            ax.scatter([reel[-1, i]], [reel[-1, j]], s=50, marker="s", facecolor="white",
                       edgecolors=REEL_PATH, linewidths=1.5, zorder=6)
        if len(contacts):
            ax.scatter(contacts[:, i], contacts[:, j], s=60, marker="X", color=CONTACT,
                       edgecolors="white", zorder=7)
        for e in views:
            vp, tg = e["viewpoint"], e.get("target")
            if tg:
                ax.plot([vp[i], tg[i]], [vp[j], tg[j]], color=VIEWPOINT,
                        linewidth=0.6, linestyle="--", zorder=5)
        if len(viewpoints):
            ax.scatter(viewpoints[:, i], viewpoints[:, j], s=55, marker="^", color=VIEWPOINT,
                       edgecolors="white", zorder=7)
        if len(targets):
            ax.scatter(targets[:, i], targets[:, j], s=110, marker="*", color=TARGET,
                       edgecolors="black", linewidths=0.5, zorder=7)
        for _cause, at in replans:
            if at is not None:
                ax.scatter([at[i]], [at[j]], s=70, marker="o", facecolor="none",
                           edgecolors=REPLAN, linewidths=1.8, zorder=8)
        ax.set_xlim(lo[i], hi[i])
        ax.set_ylim(lo[j], hi[j])
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)" if j == 1 else "z (m)")
        ax.grid(True, color="#dddddd", linewidth=0.5, zorder=0)
        ax.set_title(name, fontsize=9)
    causes = sorted({c for c, _ in replans})
    handles = [
        Patch(facecolor=OBSTACLE, alpha=0.8, label="obstacle (mission map)"),
        Patch(facecolor="none", edgecolor=OBSTACLE, hatch="////", label="wall (map update)"),
        Line2D([], [], color=REEL_PATH, linewidth=2.4, label="reel path (robot)"),
        Line2D([], [], color=FLOWN, linewidth=1.6, label="UAV path (estimated)"),
        *([Line2D([], [], color=TRUE_PATH, linewidth=0.8,
                  label="UAV path (simulated truth)")] if len(true_path) else []),
        *([Line2D([], [], marker="X", color=CONTACT, linestyle="none", markersize=8,
                  label="tether contact")] if len(contacts) else []),
        Line2D([], [], marker="^", color=VIEWPOINT, linestyle="none", markersize=8,
               label="viewpoint"),
        Line2D([], [], marker="*", color=TARGET, linestyle="none", markersize=11,
               markeredgecolor="black", label="view target"),
        *([Line2D([], [], marker="o", color=REPLAN, markerfacecolor="none", linestyle="none",
                  markersize=8, label=f"replanned ({', '.join(causes)})")] if replans else []),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncol=5, fontsize=8,
               frameon=False)
    fig.suptitle(title or f"a flight beside a ground robot: {_count(len(views), 'viewpoint')}, "
                 f"{_count(len(replans), 'replan')}, {_count(len(contacts), 'contact')}",
                 fontsize=11)
    return fig
