"""Pictures of plans, flights and reachability (matplotlib, headless).

Figures are built with matplotlib's object API on an Agg canvas (no pyplot, no display, no
global state), so they can be drawn from tests, CI and the daemon's host alike. The file type
follows the output suffix: ``.png`` (raster, 150 dpi), ``.svg`` or ``.pdf`` (vector).

Colours follow the reference paper: obstacles red, inflation yellow (Fig. 3, Fig. 7), the
planned path red and the flown path green (Fig. 7), the cross-track error along a trial with
its contact-count segments marked (Fig. 9).

* ``plan_figure``: 3-D view and top view of obstacles, inflation, the straight-tether
  reachable set (light, sub-sampled), the planned path, contact points and the tether chain
  reel -> contacts -> UAV at chosen waypoints.
* ``run_figure``: planned vs flown path (top view) and cross-track error over time with the
  executor's contact-count segments shaded.
* ``reach_figure``: horizontal slices of the map at chosen heights, straight vs kinked tether.
* ``ground_robot_figure``: a flight beside a ground robot (``missiond demo robot``): the reel's
  path, the UAV's, contacts, viewpoints and their targets, top and side view.
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from missiond.safefile import write_atomically
from planners.errors import InputError
from planners.grid import FloatArray, OccupancyGrid
from planners.inflation import inflate
from planners.plan import CSV_HEADER, Plan

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from missiond.mission import Mission

BoolArray = npt.NDArray[np.bool_]

SUFFIXES = (".png", ".svg", ".pdf")
DPI = 150
MAX_VOXELS_DRAWN = 40          # per axis; larger maps are coarsened (any-occupied) first
MAX_REACH_POINTS = 1500        # reachable voxel centres drawn (a fixed-seed sub-sample)
MAX_CHAINS = 4                 # tether chains drawn when --at is not given

OBSTACLE = "#d62728"
INFLATION = "#ffd92f"
REACH = "#4c9be8"
PLANNED = "#d62728"
FLOWN = "#2ca02c"
PATH = "#17becf"               # the planned path in a plan view (Fig. 3's cyan PRM path)
TETHER = "#333333"
CONTACT = "#9467bd"
DEPTH_COLOURS = ("#f0f0f0", "#c6dbef", "#fdd0a2", "#c7e9c0", "#dadaeb")


# ------------------------------------------------------------------------ inputs


def check_output(path: str | os.PathLike[str]) -> str:
    """The output path, or InputError naming the suffixes that work."""
    p = str(path)
    suffix = os.path.splitext(p)[1].lower()
    if suffix not in SUFFIXES:
        raise InputError(f"{p}: unknown image type '{suffix or '(none)'}'; "
                         f"expected one of {', '.join(SUFFIXES)}")
    parent = os.path.dirname(os.path.abspath(p))
    if not os.path.isdir(parent):
        raise InputError(f"{p}: no such directory '{parent}'")
    return p


def load_plan_file(path: str, tether_origin_m: Sequence[float] | None = None) -> Plan:
    """A plan from a file: the plan JSON (full stacks), the 6-D CSV (a JSON beside it is
    preferred, it has the full stacks) or the lab's legacy waypoint file."""
    from missiond.executor.runlog import parse_plan_text

    base, suffix = os.path.splitext(path)
    if suffix.lower() == ".csv" and os.path.exists(base + ".json"):
        path = base + ".json"
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except OSError as exc:
        raise InputError(f"{path}: cannot read plan ({exc.strerror})") from None
    origin = None if tether_origin_m is None else (
        float(tether_origin_m[0]), float(tether_origin_m[1]), float(tether_origin_m[2]))
    if not text.lstrip().startswith(CSV_HEADER.split(",")[0]):
        # the lab's legacy files carry their own reel in the first row's contact column
        origin = None
    return parse_plan_text(text, source=path, tether_origin_m=origin)


@dataclass(frozen=True, slots=True)
class RunLog:
    """A flight's run log (``missiond fly --log``), columns by name, one row per sample."""

    columns: dict[str, FloatArray]
    source: str = "run log"

    def has(self, *names: str) -> bool:
        return all(n in self.columns for n in names)

    def __getitem__(self, name: str) -> FloatArray:
        return self.columns[name]

    def __len__(self) -> int:
        return len(next(iter(self.columns.values()))) if self.columns else 0

    def points(self, prefix: str) -> FloatArray | None:
        """(n, 3) from ``<prefix>_x, _y, _z`` when present."""
        names = [f"{prefix}_{a}" for a in "xyz"]
        if not self.has(*names):
            return None
        return np.column_stack([self.columns[n] for n in names])


# run-log columns that hold text, not numbers (``true_contacts``: "x y z|x y z")
TEXT_COLUMNS = ("true_contacts",)


def parse_run_log(text: str, *, source: str = "run log") -> RunLog:
    """Parse a run-log CSV; needs ``t_s`` and one position (``true_*`` or ``est_*``).
    Errors name the line and the column."""
    reader = csv.reader(io.StringIO(text))
    try:
        header = [h.strip() for h in next(reader)]
    except StopIteration:
        raise InputError(f"{source}: empty run log") from None
    if "t_s" not in header:
        raise InputError(f"{source}:1: header: no 't_s' column (is this a run log written by "
                         f"'missiond fly --log'?): '{','.join(header)[:80]}'")
    rows: list[list[float]] = []
    for n, row in enumerate(reader, start=2):
        if not row or not "".join(row).strip():
            continue
        if len(row) != len(header):
            raise InputError(f"{source}:{n}: expected {len(header)} columns, got {len(row)}")
        vals = []
        for name, cell in zip(header, row, strict=True):
            if name in TEXT_COLUMNS:
                vals.append(math.nan)  # points as text (see missiond.executor.runlog): not plotted
                continue
            try:
                vals.append(float(cell))
            except ValueError:
                raise InputError(f"{source}:{n}: {name}: not a number: '{cell.strip()}'") from None
        rows.append(vals)
    if not rows:
        raise InputError(f"{source}: no samples after the header")
    arr = np.asarray(rows, dtype=np.float64)
    log = RunLog({name: arr[:, k] for k, name in enumerate(header)}, source)
    if log.points("true") is None and log.points("est") is None:
        raise InputError(f"{source}:1: header: no position columns (true_x.. or est_x..)")
    return log


# ------------------------------------------------------------------------ layers


@dataclass(frozen=True, slots=True)
class MapLayers:
    """Voxel classes of a mission's map, same shape as the grid."""

    grid: OccupancyGrid
    obstacles: BoolArray
    inflation: BoolArray          # occupied only after inflating by the vehicle radius
    uav_free: BoolArray


def map_layers(grid: OccupancyGrid, vehicle_radius_m: float) -> MapLayers:
    inflated = inflate(grid, vehicle_radius_m).occupied
    return MapLayers(grid, grid.occupied, inflated & ~grid.occupied, ~inflated)


def _straight(layers: MapLayers, mission: Mission) -> BoolArray:
    from planners.raycast import straight_reachable

    return np.asarray(straight_reachable(layers.grid, layers.uav_free, mission.tether_origin_m,
                                         mission.max_tether_length_m), dtype=np.bool_)


def _contact(layers: MapLayers, mission: Mission) -> BoolArray | None:
    try:
        from planners.reach_contact import contact_reachable
    except ImportError:
        return None
    return np.asarray(contact_reachable(layers.grid, layers.uav_free, mission.tether_origin_m,
                                        mission.max_tether_length_m, mission.start_m),
                      dtype=np.bool_)


def _coarsen(mask: BoolArray, factor: int) -> BoolArray:
    """Any-occupied block reduction by ``factor`` per axis (padding with False)."""
    if factor <= 1:
        return mask
    pad = [(0, (-s) % factor) for s in mask.shape]
    m = np.pad(mask, pad)
    s = m.shape
    return np.asarray(m.reshape(s[0] // factor, factor, s[1] // factor, factor,
                                s[2] // factor, factor).any(axis=(1, 3, 5)))


def _voxel_edges(grid: OccupancyGrid, shape: Sequence[int], factor: int) -> list[FloatArray]:
    res = grid.resolution_m * factor
    axes = [grid.origin_m[a] + res[a] * np.arange(shape[a] + 1) for a in range(3)]
    x, y, z = np.meshgrid(*axes, indexing="ij")
    return [x, y, z]


def _draw_voxels(ax: Any, grid: OccupancyGrid, mask: BoolArray, colour: str, alpha: float,
                 edge: str | None) -> None:
    if not mask.any():
        return
    factor = max(1, int(np.ceil(max(mask.shape) / MAX_VOXELS_DRAWN)))
    m = _coarsen(mask, factor)
    x, y, z = _voxel_edges(grid, m.shape, factor)
    ax.voxels(x, y, z, m, facecolors=colour, edgecolors=edge, alpha=alpha, linewidth=0.3)


def _chain(stack: Sequence[Sequence[float]], uav: Sequence[float]) -> FloatArray:
    return np.asarray([*stack, uav], dtype=np.float64)


def default_chain_indices(plan: Plan, limit: int = MAX_CHAINS) -> list[int]:
    """Waypoints worth a tether chain: just before and at each change of the contact stack,
    and the last waypoint; at most ``limit``, spread along the path."""
    n = len(plan.waypoints_m)
    picks: list[int] = []
    for k in range(1, n):
        if plan.contact_stacks[k] != plan.contact_stacks[k - 1]:
            # a few waypoints after the change, so the new segment is visible
            picks.append(min(n - 1, k + max(1, n // 25)))
    picks.append(n - 1)
    if len(picks) < limit and n > 2:
        picks.insert(0, n // 4 if len(picks) > 1 else n // 2)
    picks = sorted(set(picks))
    if len(picks) > limit:
        keep = np.linspace(0, len(picks) - 1, limit).round().astype(int)
        picks = [picks[k] for k in keep]
    return picks


def _set_box(ax: Any, grid: OccupancyGrid) -> None:
    lo, hi = grid.origin_m, grid.max_m
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(tuple(float(v) for v in (hi - lo)))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")


def _top_view_map(ax: Axes, layers: MapLayers) -> None:
    """Obstacles and inflation projected onto x-y (any voxel in the column)."""
    g = layers.grid
    lo, hi = g.origin_m, g.max_m
    extent = (lo[0], hi[0], lo[1], hi[1])
    img = np.ones((*g.shape[:2], 4))
    infl = layers.inflation.any(axis=2)
    obst = layers.obstacles.any(axis=2)
    img[infl] = (1.0, 0.85, 0.18, 0.55)
    img[obst] = (0.84, 0.15, 0.16, 0.85)
    ax.imshow(np.transpose(img, (1, 0, 2)), origin="lower", extent=extent,
              interpolation="nearest", zorder=0)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, color="#dddddd", linewidth=0.5, zorder=0)


def _contacts_of(plan: Plan) -> FloatArray:
    """Every distinct contact point of the plan (reel excluded), in order of first use."""
    seen: list[tuple[float, float, float]] = []
    for stack in plan.contact_stacks:
        for p in stack[1:]:
            q = (round(float(p[0]), 4), round(float(p[1]), 4), round(float(p[2]), 4))
            if q not in seen:
                seen.append(q)
    return np.asarray(seen, dtype=np.float64).reshape(-1, 3)


# ------------------------------------------------------------------------ figures


def new_figure(width_in: float, height_in: float) -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def plan_figure(
    mission: Mission, plan: Plan, *, at: Sequence[int] | None = None, title: str | None = None
) -> Figure:
    """Fig. 3 / Fig. 7 style: 3-D view and top view of one plan on the mission's map.

    ``at`` are the waypoint indices (0-based) whose tether chain is drawn; by default a few
    around each contact change and the last one. Raises InputError for an index outside the
    plan."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    n = len(plan.waypoints_m)
    chains = list(at) if at is not None else default_chain_indices(plan)
    for i in chains:
        if not 0 <= i < n:
            raise InputError(f"--at: waypoint {i} is outside the plan (0..{n - 1})")
    layers = map_layers(mission.obstacles, mission.vehicle_radius_m)
    reach = _straight(layers, mission)
    g = layers.grid
    fig = new_figure(12.0, 5.6)
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    _draw_voxels(ax3, g, layers.obstacles, OBSTACLE, 0.55, "#7f1d1d")
    _draw_voxels(ax3, g, layers.inflation, INFLATION, 0.12, None)
    idx = np.argwhere(reach)
    if len(idx):
        rng = np.random.default_rng(0)  # a fixed sub-sample: the same picture every time
        if len(idx) > MAX_REACH_POINTS:
            idx = idx[rng.choice(len(idx), MAX_REACH_POINTS, replace=False)]
        c = g.voxel_centre(idx)
        ax3.scatter(c[:, 0], c[:, 1], c[:, 2], s=5, c=REACH, alpha=0.3, depthshade=False,
                    linewidths=0)
    wp = plan.waypoints_m
    reel = np.asarray(plan.contact_stacks[0][0], dtype=np.float64)
    contacts = _contacts_of(plan)
    views: list[tuple[Any, int]] = [(ax3, 3), (ax2, 2)]
    for ax, dims in views:
        pts = [wp[:, 0], wp[:, 1]] + ([wp[:, 2]] if dims == 3 else [])
        ax.plot(*pts, color=PATH, linewidth=2.2, zorder=5)
        for k, i in enumerate(chains):
            ch = _chain(plan.contact_stacks[i], wp[i])
            cp = [ch[:, 0], ch[:, 1]] + ([ch[:, 2]] if dims == 3 else [])
            ax.plot(*cp, color=TETHER, linewidth=1.1, linestyle=(0, (4, 2)), zorder=6)
            up = [wp[i, 0], wp[i, 1]] + ([wp[i, 2]] if dims == 3 else [])
            ax.scatter(*up, s=22, color=TETHER, zorder=7)
            if dims == 2:
                ax.annotate(f"wp {i}", (wp[i, 0], wp[i, 1]), textcoords="offset points",
                            xytext=(4, 4 + 7 * (k % 2)), fontsize=7, color=TETHER, zorder=8)
        if len(contacts):
            cc = [contacts[:, 0], contacts[:, 1]] + ([contacts[:, 2]] if dims == 3 else [])
            ax.scatter(*cc, s=70, marker="X", color=CONTACT, edgecolors="white",
                       linewidths=0.6, zorder=9)
        rp = [reel[0], reel[1]] + ([reel[2]] if dims == 3 else [])
        ax.scatter(*rp, s=70, marker="s", color="black", zorder=9)
        st = [wp[0, 0], wp[0, 1]] + ([wp[0, 2]] if dims == 3 else [])
        ax.scatter(*st, s=60, marker="o", color=FLOWN, edgecolors="black", zorder=9)
        goals = np.asarray(mission.goals_m, dtype=np.float64).reshape(-1, 3)
        gp = [goals[:, 0], goals[:, 1]] + ([goals[:, 2]] if dims == 3 else [])
        ax.scatter(*gp, s=110, marker="*", color="gold", edgecolors="black", zorder=9)
    if len(contacts):
        for k, p in enumerate(contacts, start=1):
            # below the point, alternating sides so that neighbouring contacts' labels do
            # not collide; waypoint labels sit up and right of theirs
            left = k % 2 == 1
            ax2.annotate(f"CP{k} z={p[2]:.2f}", (p[0], p[1]), textcoords="offset points",
                         xytext=(-7 if left else 7, -6), ha="right" if left else "left",
                         va="top", fontsize=7, color=CONTACT, zorder=10,
                         bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none",
                               "alpha": 0.8})
    _set_box(ax3, g)
    ax3.view_init(elev=24, azim=-125)
    _top_view_map(ax2, layers)
    ax2.set_title("top view (obstacles and inflation projected)", fontsize=9)
    share = float(reach.sum()) / max(1, int(layers.uav_free.sum()))
    ax3.set_title(f"3-D view; straight-tether reachable set {share:.0%} of UAV-free space",
                  fontsize=9)
    depth = plan.max_contact_depth()
    fig.suptitle(title or (
        f"{mission.name} ({mission.planner.kind} planner): {n} waypoints, contacts formed "
        f"{plan.contacts_formed}, relaxed {plan.contacts_relaxed}, max depth {depth}"),
        fontsize=11)
    handles = [
        Patch(facecolor=OBSTACLE, alpha=0.7, label="obstacle"),
        Patch(facecolor=INFLATION, alpha=0.5, label="inflation (vehicle radius)"),
        Line2D([], [], marker="o", linestyle="", color=REACH, alpha=0.5,
               label="straight-tether reachable"),
        Line2D([], [], color=PATH, linewidth=2.2, label="planned path"),
        Line2D([], [], color=TETHER, linestyle=(0, (4, 2)), label="tether at waypoint"),
        Line2D([], [], marker="X", linestyle="", color=CONTACT, markersize=8,
               label="contact point"),
        Line2D([], [], marker="s", linestyle="", color="black", label="reel"),
        Line2D([], [], marker="o", linestyle="", color=FLOWN, markeredgecolor="black",
               label="start"),
        Line2D([], [], marker="*", linestyle="", color="gold", markeredgecolor="black",
               markersize=11, label="goal"),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncol=5, fontsize=8, frameon=False)
    return fig


def run_figure(
    run: RunLog, *, plan: Plan | None = None, mission: Mission | None = None,
    title: str | None = None,
) -> Figure:
    """Fig. 7 / Fig. 9 style: planned vs flown path (top view, and height over time), and
    the cross-track error over time with the executor's contact-count segments shaded."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    t = run["t_s"]
    true = run.points("true")
    est = run.points("est")
    flown = true if true is not None else est
    assert flown is not None  # parse_run_log guarantees one of them
    depth = run["stack_depth"].astype(int) if run.has("stack_depth") else np.zeros(len(t), int)
    fig = new_figure(12.0, 5.2)
    gs = fig.add_gridspec(2, 2, width_ratios=(1.0, 1.5), height_ratios=(1.0, 1.0))
    ax_top = fig.add_subplot(gs[:, 0])
    ax_ct = fig.add_subplot(gs[0, 1])
    ax_z = fig.add_subplot(gs[1, 1], sharex=ax_ct)
    if mission is not None:
        _top_view_map(ax_top, map_layers(mission.obstacles, mission.vehicle_radius_m))
    else:
        ax_top.set_aspect("equal")
        ax_top.set_xlabel("x (m)")
        ax_top.set_ylabel("y (m)")
        ax_top.grid(True, color="#dddddd", linewidth=0.5)
    if plan is not None:
        wp = plan.waypoints_m
        ax_top.plot(wp[:, 0], wp[:, 1], color=PLANNED, linewidth=2.0, label="planned")
        contacts = _contacts_of(plan)
        if len(contacts):
            ax_top.scatter(contacts[:, 0], contacts[:, 1], s=60, marker="X", color=CONTACT,
                           edgecolors="white", zorder=6)
        reel = plan.contact_stacks[0][0]
        ax_top.scatter([reel[0]], [reel[1]], s=60, marker="s", color="black", zorder=6)
    ax_top.plot(flown[:, 0], flown[:, 1], color=FLOWN, linewidth=1.6, zorder=5)
    if true is not None and est is not None:
        ax_top.plot(est[:, 0], est[:, 1], color=FLOWN, linewidth=0.8, linestyle=":", zorder=5)
    ax_top.set_title("top view: planned (red) vs flown (green)", fontsize=9)

    # contact-count segments, as in the paper's Fig. 9
    starts = [0, *[k for k in range(1, len(depth)) if depth[k] != depth[k - 1]], len(depth)]
    seg_handles: dict[int, Patch] = {}
    ct = run["cross_track_m"] if run.has("cross_track_m") else None
    for a, b in zip(starts[:-1], starts[1:], strict=True):
        d = int(depth[a])
        colour = DEPTH_COLOURS[min(d, len(DEPTH_COLOURS) - 1)]
        t0 = t[a]
        t1 = t[b] if b < len(t) else t[-1]
        for ax in (ax_ct, ax_z):
            ax.axvspan(t0, t1, color=colour, zorder=0, linewidth=0)
        seg_handles.setdefault(d, Patch(facecolor=colour, edgecolor="#999999",
                                        label=f"{d} contact{'s' if d != 1 else ''}"))
        if ct is not None and b > a:
            mean = float(np.mean(ct[a:b]))
            ax_ct.hlines(mean, t0, t1, colors="#555555", linestyles="--", linewidth=0.9)
            ax_ct.annotate(f"{mean:.2f}", ((t0 + t1) / 2, mean), textcoords="offset points",
                           xytext=(0, 3), ha="center", fontsize=7, color="#333333")
    if ct is not None:
        ax_ct.plot(t, ct, color="#1f3b73", linewidth=1.2)
        ax_ct.set_ylim(bottom=0.0)
        ax_ct.set_title(f"cross-track error: mean {np.mean(ct):.3f} m, max {np.max(ct):.3f} m "
                        "(dashed: mean per segment)", fontsize=9)
    else:
        ax_ct.set_title("cross-track error: not in this run log", fontsize=9)
    ax_ct.set_ylabel("cross-track (m)")
    ax_ct.grid(True, color="#dddddd", linewidth=0.5)
    ax_z.plot(t, flown[:, 2], color=FLOWN, linewidth=1.4, label="flown z")
    if plan is not None and run.has("waypoint_index"):
        wi = np.clip(run["waypoint_index"].astype(int), 0, len(plan.waypoints_m) - 1)
        ax_z.plot(t, plan.waypoints_m[wi, 2], color=PLANNED, linewidth=1.0,
                  drawstyle="steps-post", label="target z")
    ax_z.set_ylabel("height z (m)")
    ax_z.set_xlabel("time (s)")
    ax_z.grid(True, color="#dddddd", linewidth=0.5)
    ax_z.legend(loc="upper right", fontsize=7)
    handles = [
        Line2D([], [], color=PLANNED, linewidth=2.0, label="planned path"),
        Line2D([], [], color=FLOWN, linewidth=1.6,
               label="flown (true)" if true is not None else "flown (estimated)"),
        *([Line2D([], [], color=FLOWN, linewidth=0.8, linestyle=":",
                  label="flown (estimated from tether)")] if true is not None and est is not None
          else []),
        *[seg_handles[d] for d in sorted(seg_handles)],
    ]
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=8,
               frameon=False)
    fig.suptitle(title or f"{os.path.basename(run.source)}: {len(t)} samples over "
                 f"{t[-1] - t[0]:.1f} s", fontsize=11)
    return fig


def reach_figure(mission: Mission, heights_m: Sequence[float]) -> Figure:
    """Horizontal slices at ``heights_m``: one row per height, straight tether vs kinked
    (contact) tether. Raises InputError for a height outside the map."""
    from matplotlib.patches import Patch

    layers = map_layers(mission.obstacles, mission.vehicle_radius_m)
    g = layers.grid
    ks: list[int] = []
    for h in heights_m:
        if not g.origin_m[2] <= h < g.max_m[2]:
            raise InputError(f"--heights: {h:g} m is outside the map's z range "
                             f"[{g.origin_m[2]:g}, {g.max_m[2]:g}) m")
        ks.append(int((h - g.origin_m[2]) // g.resolution_m[2]))
    straight = _straight(layers, mission)
    contact = _contact(layers, mission)
    cols = 2 if contact is not None else 1
    fig = new_figure(4.4 * cols + 0.4, 3.9 * len(ks) + 0.7)
    lo, hi = g.origin_m, g.max_m
    extent = (lo[0], hi[0], lo[1], hi[1])
    n_free = max(1, int(layers.uav_free.sum()))
    reel = mission.tether_origin_m
    for row, (h, k) in enumerate(zip(heights_m, ks, strict=True)):
        for col, (name, reach) in enumerate((("straight tether", straight),
                                             ("kinked tether (contacts)", contact))):
            if reach is None:
                continue
            ax = fig.add_subplot(len(ks), cols, row * cols + col + 1)
            img = np.ones((*g.shape[:2], 3)) * 0.93            # UAV-free, not reachable
            img[reach[:, :, k]] = (0.30, 0.61, 0.91)
            img[layers.inflation[:, :, k]] = (1.0, 0.85, 0.18)
            img[layers.obstacles[:, :, k]] = (0.84, 0.15, 0.16)
            ax.imshow(np.transpose(img, (1, 0, 2)), origin="lower", extent=extent,
                      interpolation="nearest")
            ax.scatter([reel[0]], [reel[1]], s=50, marker="s", color="black")
            ax.set_aspect("equal")
            ax.set_xlabel("x (m)")
            ax.set_ylabel("y (m)")
            z0 = lo[2] + k * g.resolution_m[2]
            share = float(reach[:, :, k].sum()) / max(1, int(layers.uav_free[:, :, k].sum()))
            ax.set_title(f"{name}, z = {h:g} m (layer {z0:.2f}-{z0 + g.resolution_m[2]:.2f})"
                         f"\n{share:.0%} of this layer, {reach.sum() / n_free:.0%} of the map",
                         fontsize=9)
    fig.suptitle(f"{mission.name}: reachable space, tether length "
                 f"{mission.max_tether_length_m:g} m", fontsize=11)
    fig.legend(handles=[
        Patch(facecolor=(0.30, 0.61, 0.91), label="reachable"),
        Patch(facecolor=(0.93, 0.93, 0.93), edgecolor="#999999", label="free, not reachable"),
        Patch(facecolor=INFLATION, label="inflation"),
        Patch(facecolor=OBSTACLE, label="obstacle"),
        Patch(facecolor="black", label="reel (x-y)"),
    ], loc="outside lower center", ncol=5, fontsize=8, frameon=False)
    return fig


def save(fig: Figure, path: str | os.PathLike[str]) -> str:
    """Write the figure atomically; the type follows the suffix (see ``SUFFIXES``)."""
    out = check_output(path)
    suffix = os.path.splitext(out)[1].lower()

    def write(tmp: str) -> None:
        fig.savefig(tmp, dpi=DPI, format=suffix[1:],
                    metadata={"Software": None} if suffix == ".png" else None)

    write_atomically(out, write, what="image", suffix=suffix)
    return out
