"""One dashboard frame: a pure function from a ``Snapshot`` to a rich renderable.

Laid out for an 80 x 24 terminal (wider and taller terminals just get more room): header,
state, waypoints, tether | contacts, cross-track, health, events, keys. Telemetry is the
daemon's JSON (``docs/protocol.md``); angles are radians on the wire and degrees on screen.
Unknown or missing fields render as "-", never as a crash.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

from rich.console import Group, RenderableType
from rich.layout import Layout
from rich.panel import Panel
from rich.progress_bar import ProgressBar
from rich.table import Table
from rich.text import Text

from missiond.ui.model import TELEMETRY_STALE_S, VERBS, Snapshot
from missiond.ui.values import as_int, as_mapping, as_number, as_points, fmt_number, fmt_point
from missiond.wire.contract import telemetry_key

# A killed daemon is seen at once (liveliness DELETE when its socket closes); a frozen one
# only after the lease *it* announces (10 s by default), so silence is flagged on its own.
DAEMON_SILENT_S = 3.0
SPARK = "▁▂▃▄▅▆▇█"

STATE_STYLE = {
    "idle": "white",
    "loaded": "cyan",
    "planned": "cyan",
    "planning": "cyan",
    "taking_off": "bold green",
    "executing": "bold green",
    "paused": "bold yellow",
    "landing": "bold magenta",
    "returning": "bold magenta",
    "landed": "white",
    "aborting": "bold red",
    "failsafe": "bold white on red",
}


def render(snap: Snapshot) -> RenderableType:
    """One frame, laid out for 80 x 24: header, state, waypoints, tether | contacts,
    cross-track, health, events, keys. Pure: the same snapshot gives the same frame."""
    tel: Mapping[str, Any] = snap.telemetry or {}
    root = Layout(name="root")
    fleet = [Layout(_fleet(snap), name="fleet", size=1)] if snap.fleet else []
    view = as_mapping(tel.get("view"))
    viewing = [Layout(_view(view), name="view", size=1)] if view else []
    root.split_column(
        Layout(_header(snap), name="header", size=1),
        *fleet,
        Layout(_state(snap, tel), name="state", size=2),
        Layout(name="middle", size=7),
        Layout(_cross_track(snap, tel), name="cross_track", size=1),
        *viewing,
        Layout(_health(snap, tel), name="health", size=2),
        Layout(_events(snap), name="events", minimum_size=3),
        Layout(_footer(snap), name="footer", size=1),
    )
    root["middle"].split_row(
        Layout(_tether(tel), name="tether", ratio=1),
        Layout(_contacts(tel), name="contacts", ratio=1),
    )
    return root


def _header(snap: Snapshot) -> Text:
    t = _line()
    t.append(" missiond ", style="bold reverse")
    t.append(f" {snap.vehicle_id} @ {snap.endpoint}", style="bold")
    tel = snap.telemetry or {}
    tt = as_number(tel.get("t"))
    if tt is not None:
        # the daemon stamps wall-clock seconds; a small value is a relative (sim) clock
        shown = time.strftime("%H:%M:%S", time.localtime(tt)) if tt > 1e9 else f"t {tt:.1f} s"
        t.append(f"   {shown}", style="dim")
    return t


def _fleet(snap: Snapshot) -> Text:
    """The fleet line: every daemon behind the router, the one shown in reverse video."""
    t = _line(" fleet ")
    for e in snap.fleet:
        what = "lost" if e.alive is False else (e.state or "...")
        shown = e.vehicle_id == snap.vehicle_id
        style = "reverse bold" if shown else ("red" if e.alive is False else "")
        t.append(f" {e.vehicle_id} {what} ", style=style)
        t.append(" ")
    return t


def _line(label: str = "") -> Text:
    """One screen line, cut with an ellipsis rather than wrapped, opening on a dim ``label``."""
    t = Text(no_wrap=True, overflow="ellipsis")
    if label:
        t.append(label, style="dim")
    return t


def _daemon_lost(snap: Snapshot) -> bool:
    return snap.daemon_alive is False


def _state(snap: Snapshot, tel: Mapping[str, Any]) -> RenderableType:
    line1 = _line(" state ")
    if _daemon_lost(snap):
        line1.append(" daemon lost ", style="bold white on red")
        last = tel.get("state")
        if last:
            line1.append(f"  last seen {last}", style="dim")
        if snap.daemon_change_age_s is not None:
            line1.append(f" ({snap.daemon_change_age_s:.0f} s ago), reconnecting...", style="dim")
    elif snap.telemetry is None:
        line1.append(" waiting for telemetry ", style="bold black on yellow")
        line1.append(f"  from {telemetry_key(snap.vehicle_id)}", style="dim")
    else:
        state = str(tel.get("state", "?"))
        line1.append(f" {state.upper()} ", style=STATE_STYLE.get(state, "bold"))
        age = snap.telemetry_age_s
        if age is not None and age > DAEMON_SILENT_S:
            # alive by liveliness but not publishing: frozen, or its link is congested
            line1.append(f" daemon silent for {age:.0f} s ", style="bold black on yellow")
        failsafe = tel.get("failsafe")
        if isinstance(failsafe, list) and failsafe:
            line1.append(f" failsafe: {', '.join(str(c) for c in failsafe)} ",
                         style="bold white on red")
        planning = tel.get("planning")
        if planning:
            line1.append(f" planning ({planning})... ", style="bold black on cyan")
        kernels = tel.get("kernels")
        if isinstance(kernels, dict) and kernels.get("state") in ("compiling", "loading"):
            line1.append(f" {kernels['state']} planner kernels ({kernels.get('done', 0)}/"
                         f"{kernels.get('total', '?')})... ", style="black on cyan")
        reason = tel.get("reason")
        if reason:
            line1.append(f"  {reason}", style="italic")
    line2 = _waypoints(tel)
    return Group(line1, line2)


def _waypoints(tel: Mapping[str, Any]) -> RenderableType:
    i = as_int(tel.get("waypoint_index"))
    n = as_int(tel.get("waypoint_count"))
    grid = Table.grid(padding=(0, 1), expand=True)
    grid.add_column(no_wrap=True)
    grid.add_column(ratio=1)
    grid.add_column(no_wrap=True, justify="right")
    if i is None or n is None or n <= 0:
        grid.add_row(" waypoint - / -", ProgressBar(total=1, completed=0), "  -")
        return grid
    shown = waypoint_shown(i, n)
    grid.add_row(
        f" waypoint {shown} / {n}",
        ProgressBar(total=n, completed=shown, complete_style="green"),
        f"{100.0 * shown / n:4.0f} %",
    )
    return grid


def waypoint_shown(index: int, count: int) -> int:
    """The 1-based waypoint number shown for telemetry's ``waypoint_index`` (0-based index of
    the waypoint being flown to), clamped to ``count``."""
    return max(0, min(count, index + 1))


def _tether(tel: Mapping[str, Any]) -> Panel:
    sp: Mapping[str, Any] = as_mapping(tel.get("setpoint"))
    rd: Mapping[str, Any] = as_mapping(tel.get("reading"))
    table = Table.grid(padding=(0, 1))
    table.add_column(no_wrap=True, style="dim", width=6)
    for width in (8, 8, 7):
        table.add_column(no_wrap=True, justify="right", width=width)
    table.add_row("", Text("setpoint", style="bold"), Text("reading", style="bold"),
                  Text("error", style="bold"))
    for key, label, deg in (("r", "r m", False), ("elevation", "elev °", True),
                            ("azimuth", "azim °", True)):
        a, b = as_number(sp.get(key)), as_number(rd.get(key))
        if deg:
            a = None if a is None else math.degrees(a)
            b = None if b is None else math.degrees(b)
        err = None if a is None or b is None else b - a
        if err is not None and deg:
            err = (err + 180.0) % 360.0 - 180.0
        table.add_row(label, fmt_number(a), fmt_number(b), fmt_number(err, signed=True))
    pos = _line("pos m  ")
    pos.append(fmt_point(tel.get("position")))
    return Panel(Group(table, pos), title="tether", title_align="left", padding=(0, 1))


def _contacts(tel: Mapping[str, Any]) -> Panel:
    stack = as_points(tel.get("contacts"))
    static = as_number(tel.get("static_length"))
    rows: list[Text] = []
    head = Text(no_wrap=True)
    depth = max(0, len(stack) - 1) if stack else None
    head.append(f"depth {depth if depth is not None else '-'}", style="bold")
    head.append(f"   static {fmt_number(static)} m")
    rows.append(head)
    room = 4
    labelled: list[tuple[str, tuple[float, float, float] | None]] = [
        ("reel" if k == 0 else f"CP{k}", p) for k, p in enumerate(stack)
    ]
    if len(labelled) > room:
        hidden = len(labelled) - (room - 1)
        # the top of the stack matters most: keep the reel, elide the middle, show the top
        labelled = [labelled[0], (f"… {hidden - 1} more", None), *labelled[-(room - 2):]]
    for k, (label, p) in enumerate(labelled):
        is_top = k == len(labelled) - 1 and len(stack) > 1
        line = _line()
        line.append(f"{label:<5}", style="bold cyan" if is_top else "dim")
        if p is not None:
            line.append(fmt_point(p))
        if is_top:
            line.append("  top", style="cyan")
        rows.append(line)
    if not stack:
        rows.append(Text("no contact stack", style="dim"))
    return Panel(Group(*rows), title="contacts", title_align="left", padding=(0, 1))


def sparkline(values: Sequence[float], width: int) -> str:
    """Bars for the last ``width`` values scaled from 0 to their maximum."""
    vals = [v for v in values[-width:] if math.isfinite(v)]
    if not vals:
        return ""
    top = max(vals)
    if top <= 0:
        return SPARK[0] * len(vals)
    return "".join(SPARK[min(len(SPARK) - 1, int(v / top * (len(SPARK) - 1) + 0.5))] for v in vals)


def _cross_track(snap: Snapshot, tel: Mapping[str, Any]) -> Text:
    ct = as_number(tel.get("cross_track"))
    t = _line(" cross-track ")
    style = "green" if ct is not None and abs(ct) < 0.5 else "yellow" if ct is not None else ""
    t.append(f"{fmt_number(ct)} m ", style=style)
    hist = snap.cross_track_history_m
    t.append(sparkline(hist, 40), style="cyan")
    if hist:
        t.append(f" max {max(hist):.2f}", style="dim")
    return t


def _view(view: Mapping[str, Any]) -> Text:
    """The ``view`` under way: what it looks at, from where, whether it sees it and how far
    off the camera points."""
    t = _line(" view ")
    of = view.get("of")
    t.append("robot " if of == "robot" else "", style="bold")
    t.append(fmt_point(view.get("target")), style="bold")
    t.append(" from ", style="dim")
    t.append(fmt_point(view.get("viewpoint")))
    los = view.get("line_of_sight")
    t.append("  ")
    if los is True:
        t.append("● in sight", style="green")
    elif los is False:
        t.append("✗ blocked", style="bold red")
    else:
        t.append("? sight", style="yellow")
    err = as_number(view.get("camera_error_deg"))
    t.append("  camera ", style="dim")
    style = "green" if err is not None and err < 5.0 else "yellow" if err is not None else ""
    t.append(f"{err:.1f}°" if err is not None else "-", style=style)
    return t


def _dot(alive: bool | None) -> tuple[str, str]:
    if alive is None:
        return "? not seen", "yellow"
    return ("● alive", "green") if alive else ("✗ lost", "bold red")


def _health(snap: Snapshot, tel: Mapping[str, Any]) -> RenderableType:
    l1 = _line(" daemon ")
    if _daemon_lost(snap):
        l1.append("✗ daemon lost", style="bold red")
    else:
        l1.append(*_dot(snap.daemon_alive))
    l1.append("   ground robot ", style="dim")
    l1.append(*_dot(snap.ground_alive))
    l1.append("   telemetry ", style="dim")
    age = snap.telemetry_age_s
    if age is None:
        l1.append("none yet", style="yellow")
    elif age > TELEMETRY_STALE_S:
        l1.append(f"STALE {age:.1f} s", style="bold red")
    else:
        l1.append(f"{age:.2f} s old", style="green")
    l2 = _line(" health ")
    l2.append_text(_health_text(tel.get("health")))
    for key, label in (("vehicle_phase", "vehicle"), ("executor", "executor")):
        value = tel.get(key)
        if value:
            l2.append(f"   {label} ", style="dim")
            l2.append(str(value))
    return Group(l1, l2)


def _health_text(h: Any) -> Text:
    """Render the daemon's health field whatever its shape: a dict of flags/values, a list of
    problems, or a string. ``ok``/``True`` are green, anything else draws attention."""
    out = Text()
    if h is None:
        out.append("-", style="dim")
        return out
    if isinstance(h, str):
        out.append(h, style="green" if h.lower() in ("ok", "") else "bold yellow")
        return out
    if isinstance(h, list):
        if not h:
            out.append("ok", style="green")
        for k, item in enumerate(h):
            if k:
                out.append(", ")
            out.append(str(item), style="green" if str(item).lower() == "ok" else "bold yellow")
        return out
    if isinstance(h, Mapping):
        for k, (key, value) in enumerate(h.items()):
            if k:
                out.append("  ")
            good = value is True or value in ("ok", "OK", 0, [], "") or value is None
            if isinstance(value, bool) and key.lower() in ("stale", "lost", "failsafe"):
                good = not value
            if isinstance(value, float):
                shown = f"{value:.2f}"
            elif isinstance(value, list):
                shown = ",".join(str(v) for v in value) or "ok"
            else:
                shown = str(value)
            out.append(f"{key} ", style="dim")
            out.append(shown, style="green" if good else "bold yellow")
        return out
    out.append(str(h))
    return out


def _events(snap: Snapshot) -> Panel:
    lines: list[Text] = []
    for wall_s, ev in snap.events[-20:]:
        line = _line()
        line.append(time.strftime("%H:%M:%S ", time.localtime(wall_s)), style="dim")
        line.append_text(describe_event(ev))
        lines.append(line)
    if not lines:
        lines.append(Text("no events yet", style="dim"))
    # newest at the bottom; Layout crops from the bottom, so keep only what fits: rich gives
    # the panel its height, and a Group taller than that loses its last lines
    return Panel(_BottomAligned(lines), title="events", title_align="left", padding=(0, 1))


class _BottomAligned:
    """Lines rendered so the newest (last) ones survive when the area is short."""

    def __init__(self, lines: list[Text]) -> None:
        self.lines = lines

    def __rich_console__(self, console: Any, options: Any) -> Iterator[Text]:
        height = options.height or options.max_height or len(self.lines)
        yield from self.lines[-height:] if height > 0 else []


def describe_event(ev: Mapping[str, Any]) -> Text:
    """One line for an event: transitions as ``from -> to: reason``, others by their text."""
    kind = str(ev.get("kind", ev.get("type", "event")))
    t = Text()
    src = ev.get("from", ev.get("from_state"))
    dst = ev.get("to", ev.get("to_state", ev.get("state")))
    reason = ev.get("reason") or ev.get("message") or ev.get("text") or ev.get("detail")
    if kind == "transition" or (src is not None and dst is not None):
        if src is not None:
            t.append(f"{src} -> ", style="dim")
        t.append(str(dst), style=STATE_STYLE.get(str(dst), "bold"))
        if reason:
            t.append(f": {reason}")
        return t
    if kind == "contact" and ev.get("action"):
        kind = f"contact {ev['action']}"
    style = "bold red" if kind in ("error", "failsafe") or "lost" in str(reason) else (
        "yellow" if kind in ("warning", "warn") else "")
    t.append(f"{kind}: ", style=style or "dim")
    t.append(str(reason) if reason else json.dumps(dict(ev), default=str)[:200], style=style)
    return t


def _footer(snap: Snapshot) -> Text:
    t = _line()
    if snap.prompt:
        t.append(f" {snap.prompt} ", style="bold black on yellow")
        t.append("  y to send, any other key cancels", style="dim")
        return t
    fleet_keys = (("tab", "next"),) if len(snap.fleet) > 1 else ()
    for key, verb in (*VERBS.items(), *fleet_keys, ("q", "quit")):
        t.append(f" {key} ", style="reverse")
        t.append(f" {verb}  ")
    if snap.message:
        t.append(snap.message, style="bold")
    return t
