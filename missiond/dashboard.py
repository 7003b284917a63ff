"""The operator's terminal dashboard: a rich ``Live`` view of one daemon over Zenoh.

Three layers, so the screen can be tested without a terminal or a network:

* ``DashboardModel`` holds what has been heard (latest telemetry, a cross-track history, the
  last events, liveliness of the daemon and the ground robot, the operator's pending prompt).
  It is owned by the asyncio loop; nothing else touches it.
* ``render(snapshot)`` is a pure function from a frozen ``Snapshot`` to a rich renderable laid
  out for an 80 x 24 terminal (wider and taller terminals just get more room).
* ``ZenohLink`` is the shell: a peer session that connects to the daemon's endpoint. Its
  callbacks run on Zenoh threads and only hand data over: telemetry through a ``RingChannel``
  the UI drains once per frame (a UI that falls behind drops the *oldest* samples, which is
  what a display wants), events and liveliness changes with ``loop.call_soon_threadsafe``
  (never dropped: there are few of them and each one matters).

Commands (pause / resume / land) are Zenoh queries on ``missiond/<id>/cmd/<verb>``, sent from a
worker thread after the operator confirms with ``y``; the reply is shown in the footer.

Telemetry is the issue-5 JSON: ``t, state, reason, waypoint_index, waypoint_count, position,
setpoint{r, elevation, azimuth}, reading{...}, contacts [[x, y, z], ...] (reel first),
static_length, cross_track, health``. Angles are radians on the wire and degrees on screen.
Unknown or missing fields render as "-", never as a crash: the dashboard must keep working
against a daemon of another version.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import json
import logging
import math
import os
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from rich.console import Group, RenderableType
from rich.layout import Layout
from rich.panel import Panel
from rich.progress_bar import ProgressBar
from rich.table import Table
from rich.text import Text

log = logging.getLogger("missiond.dashboard")

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
DEFAULT_GROUND_TOKEN = "groundrobot/{id}/alive"
FRAME_PERIOD_S = 0.25          # 4 Hz redraw: plenty for a human, cheap over ssh
TELEMETRY_STALE_S = 1.0        # no telemetry for this long: shown as stale
# A killed daemon is seen at once (liveliness DELETE when its socket closes); a frozen one
# only after the lease *it* announces (10 s by default), so silence is flagged on its own.
DAEMON_SILENT_S = 3.0
HISTORY_LEN = 60               # cross-track samples kept for the sparkline (one per frame)
EVENTS_KEPT = 50
COMMAND_TIMEOUT_S = 3.0
TELEMETRY_RING = 64            # samples buffered between frames; older ones are dropped

VERBS = {"p": "pause", "r": "resume", "l": "land"}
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


# ------------------------------------------------------------------------------ model


@dataclass(frozen=True, slots=True)
class Snapshot:
    """Everything one frame shows, with ages already computed (seconds)."""

    vehicle_id: str = "uav"
    endpoint: str = DEFAULT_ENDPOINT
    telemetry: Mapping[str, Any] | None = None
    telemetry_age_s: float | None = None
    cross_track_history_m: tuple[float, ...] = ()
    events: tuple[tuple[float, Mapping[str, Any]], ...] = ()   # (wall time, event), oldest first
    daemon_alive: bool | None = None                           # None: never heard of
    daemon_change_age_s: float | None = None
    ground_alive: bool | None = None
    ground_key: str = ""
    prompt: str = ""           # a pending confirmation, e.g. "land? y/n"
    message: str = ""          # the last command's outcome


@dataclass(slots=True)
class DashboardModel:
    """What the dashboard has heard. Call its methods from the event loop only."""

    vehicle_id: str = "uav"
    endpoint: str = DEFAULT_ENDPOINT
    ground_key: str = ""
    telemetry: dict[str, Any] | None = None
    telemetry_at_s: float | None = None   # monotonic
    history: collections.deque[float] = field(
        default_factory=lambda: collections.deque(maxlen=HISTORY_LEN)
    )
    events: collections.deque[tuple[float, dict[str, Any]]] = field(
        default_factory=lambda: collections.deque(maxlen=EVENTS_KEPT)
    )
    daemon_alive: bool | None = None
    daemon_changed_at_s: float | None = None
    ground_alive: bool | None = None
    pending_verb: str | None = None
    message: str = ""

    def on_telemetry(self, sample: dict[str, Any], now_s: float) -> None:
        self.telemetry = sample
        self.telemetry_at_s = now_s
        if self.daemon_alive is None:
            # telemetry is proof of life even before the liveliness history arrives
            self.daemon_alive = True
            self.daemon_changed_at_s = now_s

    def on_frame(self, now_s: float) -> None:
        """Once per frame: sample the cross-track error for the sparkline."""
        if self.telemetry is None or self.telemetry_at_s is None:
            return
        if now_s - self.telemetry_at_s > TELEMETRY_STALE_S:
            return
        ct = _num(self.telemetry.get("cross_track"))
        if ct is not None:
            self.history.append(abs(ct))

    def on_event(self, event: dict[str, Any], wall_s: float) -> None:
        """``wall_s`` is when it arrived; the daemon's own stamp ``t`` wins when present."""
        stamp = _num(event.get("t"))
        self.events.append((stamp if stamp is not None and stamp > 1e9 else wall_s, event))

    def on_daemon_alive(self, alive: bool, now_s: float) -> None:
        if alive != self.daemon_alive:
            text = "daemon lost" if not alive else (
                "daemon back" if self.daemon_alive is False else "daemon alive")
            self.daemon_alive = alive
            self.daemon_changed_at_s = now_s
            self.events.append((time.time(), {"kind": "link", "message": text}))
        if not alive:
            self.pending_verb = None

    def on_ground_alive(self, alive: bool) -> None:
        self.ground_alive = alive

    def on_key(self, key: str) -> str | None:
        """Handle one key press; returns a verb to send once the operator has confirmed."""
        if self.pending_verb is not None:
            verb = self.pending_verb
            if key in ("y", "Y"):
                self.pending_verb = None
                self.message = f"{verb}: sent, waiting for the daemon..."
                return verb
            self.pending_verb = None
            self.message = f"{verb}: cancelled"
            return None
        asked = VERBS.get(key.lower())
        if asked is not None:
            self.pending_verb = asked
            self.message = ""
        return None

    def on_reply(self, verb: str, reply: dict[str, Any] | None, error: str = "") -> None:
        if reply is None:
            self.message = f"{verb}: {error or 'no reply'}"
        elif reply.get("ok"):
            state = reply.get("state")
            self.message = f"{verb}: ok" + (f" (state {state})" if state else "")
        else:
            self.message = f"{verb}: refused: {reply.get('error', 'no reason given')}"

    def snapshot(self, now_s: float) -> Snapshot:
        age = None if self.telemetry_at_s is None else max(0.0, now_s - self.telemetry_at_s)
        change = None if self.daemon_changed_at_s is None else now_s - self.daemon_changed_at_s
        return Snapshot(
            vehicle_id=self.vehicle_id,
            endpoint=self.endpoint,
            telemetry=dict(self.telemetry) if self.telemetry is not None else None,
            telemetry_age_s=age,
            cross_track_history_m=tuple(self.history),
            events=tuple(self.events),
            daemon_alive=self.daemon_alive,
            daemon_change_age_s=change,
            ground_alive=self.ground_alive,
            ground_key=self.ground_key,
            prompt=f"{self.pending_verb}? y/n" if self.pending_verb else "",
            message=self.message,
        )


# ---------------------------------------------------------------------------- render


def render(snap: Snapshot) -> RenderableType:
    """One frame, laid out for 80 x 24: header, state, waypoints, tether | contacts,
    cross-track, health, events, keys. Pure: the same snapshot gives the same frame."""
    tel: Mapping[str, Any] = snap.telemetry or {}
    root = Layout(name="root")
    root.split_column(
        Layout(_header(snap), name="header", size=1),
        Layout(_state(snap, tel), name="state", size=2),
        Layout(name="middle", size=7),
        Layout(_cross_track(snap, tel), name="cross_track", size=1),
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
    t = Text(no_wrap=True, overflow="ellipsis")
    t.append(" missiond ", style="bold reverse")
    t.append(f" {snap.vehicle_id} @ {snap.endpoint}", style="bold")
    tel = snap.telemetry or {}
    tt = _num(tel.get("t"))
    if tt is not None:
        # the daemon stamps wall-clock seconds; a small value is a relative (sim) clock
        shown = time.strftime("%H:%M:%S", time.localtime(tt)) if tt > 1e9 else f"t {tt:.1f} s"
        t.append(f"   {shown}", style="dim")
    return t


def _daemon_lost(snap: Snapshot) -> bool:
    return snap.daemon_alive is False


def _state(snap: Snapshot, tel: Mapping[str, Any]) -> RenderableType:
    line1 = Text(no_wrap=True, overflow="ellipsis")
    line1.append(" state ", style="dim")
    if _daemon_lost(snap):
        line1.append(" daemon lost ", style="bold white on red")
        last = tel.get("state")
        if last:
            line1.append(f"  last seen {last}", style="dim")
        if snap.daemon_change_age_s is not None:
            line1.append(f" ({snap.daemon_change_age_s:.0f} s ago), reconnecting...", style="dim")
    elif snap.telemetry is None:
        line1.append(" waiting for telemetry ", style="bold black on yellow")
        line1.append(f"  from missiond/{snap.vehicle_id}/telemetry", style="dim")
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
        reason = tel.get("reason")
        if reason:
            line1.append(f"  {reason}", style="italic")
    line2 = _waypoints(tel)
    return Group(line1, line2)


def _waypoints(tel: Mapping[str, Any]) -> RenderableType:
    i = _int(tel.get("waypoint_index"))
    n = _int(tel.get("waypoint_count"))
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
    sp: Mapping[str, Any] = _mapping(tel.get("setpoint"))
    rd: Mapping[str, Any] = _mapping(tel.get("reading"))
    table = Table.grid(padding=(0, 1))
    table.add_column(no_wrap=True, style="dim", width=6)
    for width in (8, 8, 7):
        table.add_column(no_wrap=True, justify="right", width=width)
    table.add_row("", Text("setpoint", style="bold"), Text("reading", style="bold"),
                  Text("error", style="bold"))
    for key, label, deg in (("r", "r m", False), ("elevation", "elev °", True),
                            ("azimuth", "azim °", True)):
        a, b = _num(sp.get(key)), _num(rd.get(key))
        if deg:
            a = None if a is None else math.degrees(a)
            b = None if b is None else math.degrees(b)
        err = None if a is None or b is None else b - a
        if err is not None and deg:
            err = (err + 180.0) % 360.0 - 180.0
        table.add_row(label, _fmt(a), _fmt(b), _fmt(err, signed=True))
    pos = Text(no_wrap=True, overflow="ellipsis")
    pos.append("pos m  ", style="dim")
    pos.append(_fmt_point(tel.get("position")))
    return Panel(Group(table, pos), title="tether", title_align="left", padding=(0, 1))


def _contacts(tel: Mapping[str, Any]) -> Panel:
    stack = _points(tel.get("contacts"))
    static = _num(tel.get("static_length"))
    rows: list[Text] = []
    head = Text(no_wrap=True)
    depth = max(0, len(stack) - 1) if stack else None
    head.append(f"depth {depth if depth is not None else '-'}", style="bold")
    head.append(f"   static {_fmt(static)} m")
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
        line = Text(no_wrap=True, overflow="ellipsis")
        line.append(f"{label:<5}", style="bold cyan" if is_top else "dim")
        if p is not None:
            line.append(_fmt_point(p))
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
    ct = _num(tel.get("cross_track"))
    t = Text(no_wrap=True, overflow="ellipsis")
    t.append(" cross-track ", style="dim")
    style = "green" if ct is not None and abs(ct) < 0.5 else "yellow" if ct is not None else ""
    t.append(f"{_fmt(ct)} m ", style=style)
    hist = snap.cross_track_history_m
    t.append(sparkline(hist, 40), style="cyan")
    if hist:
        t.append(f" max {max(hist):.2f}", style="dim")
    return t


def _dot(alive: bool | None) -> tuple[str, str]:
    if alive is None:
        return "? not seen", "yellow"
    return ("● alive", "green") if alive else ("✗ lost", "bold red")


def _health(snap: Snapshot, tel: Mapping[str, Any]) -> RenderableType:
    l1 = Text(no_wrap=True, overflow="ellipsis")
    l1.append(" daemon ", style="dim")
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
    l2 = Text(no_wrap=True, overflow="ellipsis")
    l2.append(" health ", style="dim")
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
        line = Text(no_wrap=True, overflow="ellipsis")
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
    t = Text(no_wrap=True, overflow="ellipsis")
    if snap.prompt:
        t.append(f" {snap.prompt} ", style="bold black on yellow")
        t.append("  y to send, any other key cancels", style="dim")
        return t
    for key, verb in (*VERBS.items(), ("q", "quit")):
        t.append(f" {key} ", style="reverse")
        t.append(f" {verb}  ")
    if snap.message:
        t.append(snap.message, style="bold")
    return t


# ------------------------------------------------------------------- format helpers


def _num(v: Any) -> float | None:
    if isinstance(v, bool) or not isinstance(v, int | float):
        return None
    f = float(v)
    return f if math.isfinite(f) else None


def _mapping(v: Any) -> Mapping[str, Any]:
    return v if isinstance(v, Mapping) else {}


def _int(v: Any) -> int | None:
    f = _num(v)
    return None if f is None else int(f)


def _points(v: Any) -> list[tuple[float, float, float]]:
    out: list[tuple[float, float, float]] = []
    if not isinstance(v, list):
        return out
    for p in v:
        if isinstance(p, list | tuple) and len(p) == 3:
            xs = [_num(c) for c in p]
            if all(x is not None for x in xs):
                out.append((float(xs[0] or 0.0), float(xs[1] or 0.0), float(xs[2] or 0.0)))
    return out


def _fmt(v: float | None, *, signed: bool = False) -> str:
    if v is None:
        return "-"
    return f"{v:+.2f}" if signed else f"{v:.2f}"


def _fmt_point(p: Any) -> str:
    pts = _points([p]) if p is not None else []
    if not pts:
        return "-"
    return "(" + ", ".join(f"{c:.2f}" for c in pts[0]) + ")"


# --------------------------------------------------------------------------- zenoh


def session_config(connect: Sequence[str], *, listen: Sequence[str] = ()) -> Any:
    """Peer config that connects to the daemon, multicast scouting and gossip off, and
    retries the connection every second (so a restarted daemon is found again quickly)."""
    from missiond import bus

    c = bus.session_config(mode="peer", listen=listen, connect=connect)
    # "retry" is null by default, so its fields cannot be inserted one by one
    c.insert_json5("connect/retry", json.dumps(
        {"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2}))
    return c


class ZenohLink:
    """The dashboard's Zenoh session. Open and use from the event loop's thread; the
    callbacks it declares run on Zenoh threads and only hand off to the loop."""

    def __init__(self, vehicle_id: str, connect: Sequence[str], ground_key: str) -> None:
        self.vid = vehicle_id
        self.connect = list(connect)
        self.ground_key = ground_key
        self._session: Any = None
        self._decls: list[Any] = []
        self._telemetry: Any = None

    def open(
        self,
        loop: asyncio.AbstractEventLoop,
        *,
        on_event: Callable[[dict[str, Any], float], None],
        on_daemon_alive: Callable[[bool, float], None],
        on_ground_alive: Callable[[bool], None],
    ) -> None:
        import zenoh

        self._session = s = zenoh.open(session_config(self.connect))

        def post(fn: Callable[..., None], *args: Any) -> None:
            # on a Zenoh thread: hand over, never block, never call back into Zenoh
            with contextlib.suppress(RuntimeError):  # the loop closed while we were quitting
                loop.call_soon_threadsafe(fn, *args)

        def event_cb(sample: Any) -> None:
            try:
                ev = json.loads(sample.payload.to_bytes())
            except ValueError:
                ev = {"kind": "event", "message": sample.payload.to_bytes()[:200].decode(
                    "utf-8", "replace")}
            if not isinstance(ev, dict):
                ev = {"kind": "event", "message": str(ev)}
            post(on_event, ev, time.time())

        def alive_cb(sample: Any) -> None:
            post(on_daemon_alive, sample.kind == zenoh.SampleKind.PUT, time.monotonic())

        def ground_cb(sample: Any) -> None:
            post(on_ground_alive, sample.kind == zenoh.SampleKind.PUT)

        # RingChannel: a UI that lags keeps the newest samples and drops the oldest
        self._telemetry = s.declare_subscriber(
            f"missiond/{self.vid}/telemetry", zenoh.handlers.RingChannel(TELEMETRY_RING)
        )
        self._decls.append(self._telemetry)
        self._decls.append(s.declare_subscriber(f"missiond/{self.vid}/events", event_cb))
        self._decls.append(
            s.liveliness().declare_subscriber(f"missiond/{self.vid}/alive", alive_cb,
                                              history=True)
        )
        if self.ground_key:
            self._decls.append(
                s.liveliness().declare_subscriber(self.ground_key, ground_cb, history=True)
            )

    def drain_telemetry(self) -> list[dict[str, Any]]:
        """Samples received since the last call (oldest first), decoded; never blocks."""
        out: list[dict[str, Any]] = []
        if self._telemetry is None:
            return out
        while True:
            sample = self._telemetry.try_recv()
            if sample is None:
                return out
            try:
                value = json.loads(sample.payload.to_bytes())
            except ValueError:
                continue
            if isinstance(value, dict):
                out.append(value)

    def command(self, verb: str, timeout_s: float = COMMAND_TIMEOUT_S) -> dict[str, Any]:
        """Blocking query ``missiond/<id>/cmd/<verb>``: run it in a worker thread.

        Raises ``TimeoutError`` when the daemon does not answer within ``timeout_s``.
        """
        import zenoh

        replies = self._session.get(
            f"missiond/{self.vid}/cmd/{verb}", payload=b"{}",
            encoding=zenoh.Encoding.APPLICATION_JSON, timeout=timeout_s,
        )
        for r in replies:
            if r.ok is not None:
                body = json.loads(r.ok.payload.to_bytes())
                return body if isinstance(body, dict) else {"ok": False, "error": str(body)}
            if r.err is not None:
                return {"ok": False, "error": r.err.payload.to_string()}
        raise TimeoutError(f"no reply within {timeout_s:g} s")

    def close(self) -> None:
        for d in reversed(self._decls):
            with contextlib.suppress(Exception):
                d.undeclare()
        self._decls.clear()
        if self._session is not None:
            self._session.close()
            self._session = None


# ---------------------------------------------------------------------------- keys


@contextlib.contextmanager
def _cbreak(fd: int) -> Iterator[bool]:
    """Single-key input without echo while the dashboard runs; yields False without a tty."""
    if not os.isatty(fd):
        yield False
        return
    import termios
    import tty

    saved = termios.tcgetattr(fd)
    try:
        tty.setcbreak(fd)
        yield True
    finally:
        termios.tcsetattr(fd, termios.TCSADRAIN, saved)


# ----------------------------------------------------------------------------- app


async def run_dashboard(
    vehicle_id: str = "uav",
    connect: Sequence[str] = (DEFAULT_ENDPOINT,),
    *,
    ground_key: str | None = None,
    duration_s: float | None = None,
) -> int:
    """Run the dashboard until ``q`` (or ``duration_s``); returns the exit status."""
    from rich.console import Console
    from rich.live import Live

    gkey = (DEFAULT_GROUND_TOKEN if ground_key is None else ground_key).replace("{id}", vehicle_id)
    model = DashboardModel(vehicle_id=vehicle_id, endpoint=",".join(connect), ground_key=gkey)
    loop = asyncio.get_running_loop()
    link = ZenohLink(vehicle_id, connect, gkey)
    quit_event = asyncio.Event()
    tasks: set[asyncio.Task[None]] = set()

    async def send(verb: str) -> None:
        try:
            reply = await asyncio.to_thread(link.command, verb)
            model.on_reply(verb, reply)
        except TimeoutError as exc:
            model.on_reply(verb, None, str(exc))
        except Exception as exc:  # a failed query must not take the UI down
            model.on_reply(verb, None, f"{type(exc).__name__}: {exc}")

    def on_stdin() -> None:
        try:
            data = os.read(sys.stdin.fileno(), 32).decode("utf-8", "ignore")
        except OSError:
            return
        if not data:  # stdin closed: stop reading keys, keep showing
            loop.remove_reader(sys.stdin.fileno())
            return
        for ch in data:
            if ch in ("q", "Q", "\x03") and model.pending_verb is None:
                quit_event.set()
                return
            verb = model.on_key(ch)
            if verb is not None:
                task = asyncio.ensure_future(send(verb))
                tasks.add(task)  # keep a reference until done (RUF006)
                task.add_done_callback(tasks.discard)

    console = Console()
    link.open(
        loop,
        on_event=model.on_event,
        on_daemon_alive=model.on_daemon_alive,
        on_ground_alive=model.on_ground_alive,
    )
    deadline = None if duration_s is None else loop.time() + duration_s
    try:
        with _cbreak(sys.stdin.fileno()) as keys, Live(
            render(model.snapshot(time.monotonic())), console=console, screen=True,
            auto_refresh=False, redirect_stdout=True, redirect_stderr=True,
        ) as live:
            if keys:
                loop.add_reader(sys.stdin.fileno(), on_stdin)
            try:
                while not quit_event.is_set():
                    now = time.monotonic()
                    for sample in link.drain_telemetry():
                        model.on_telemetry(sample, now)
                    model.on_frame(now)
                    live.update(render(model.snapshot(now)), refresh=True)
                    if deadline is not None and loop.time() >= deadline:
                        break
                    with contextlib.suppress(TimeoutError):
                        async with asyncio.timeout(FRAME_PERIOD_S):
                            await quit_event.wait()
            finally:
                if keys:
                    loop.remove_reader(sys.stdin.fileno())
    finally:
        for task in tasks:
            task.cancel()
        await asyncio.to_thread(link.close)
    return 0
