"""The operator's terminal dashboard: a rich ``Live`` view of one daemon, or a fleet of them
behind a router (Tab shows the next), over Zenoh.

This is the shell around the pure parts: it feeds ``FleetModel`` from the ``FleetLink``,
redraws ``render(snapshot)`` at ``FRAME_PERIOD_S`` and reads single keys. Commands (pause /
resume / land) are sent from a worker thread after the operator confirms with ``y``; the reply
is shown in the footer.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import sys
import time
from collections.abc import Iterator, Sequence

from missiond.ui.fleet import FleetLink, FleetModel
from missiond.ui.frame import render
from missiond.ui.link import COMMAND_TIMEOUT_S
from missiond.wire.defaults import DEFAULT_ENDPOINT, DEFAULT_GROUND_TOKEN, DEFAULT_VEHICLE_ID

FRAME_PERIOD_S = 0.25          # 4 Hz redraw: plenty for a human, cheap over ssh
QUIT_KEYS = ("q", "Q", "\x03")  # q, Q, or a ctrl-c byte that reaches stdin as a key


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
    vehicle_id: str | None = DEFAULT_VEHICLE_ID,
    connect: Sequence[str] = (DEFAULT_ENDPOINT,),
    *,
    ground_key: str | None = None,
    duration_s: float | None = None,
) -> int:
    """Run the dashboard until ``q`` (or ``duration_s``); returns the exit status.
    ``vehicle_id`` None: every daemon found by its liveliness token, Tab shows the next."""
    from rich.console import Console
    from rich.live import Live

    fleet = FleetModel(endpoint=",".join(connect),
                       ground_template=DEFAULT_GROUND_TOKEN if ground_key is None else ground_key,
                       listed=vehicle_id is None)
    loop = asyncio.get_running_loop()
    link = FleetLink(connect)
    quit_event = asyncio.Event()
    tasks: set[asyncio.Task[None]] = set()

    async def send(vid: str, verb: str) -> None:
        model = fleet.vehicles[vid]
        try:
            reply = await asyncio.to_thread(link.command, vid, verb)
            model.on_reply(verb, reply)
        except TimeoutError:  # the footer is short: the client's full text would not fit
            model.on_reply(verb, None, f"no reply within {COMMAND_TIMEOUT_S:g} s")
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
            shown = fleet.current
            if ch in QUIT_KEYS and (shown is None or shown.pending_verb is None):
                quit_event.set()
                return
            asked = fleet.on_key(ch)
            if asked is not None:
                task = asyncio.ensure_future(send(*asked))
                tasks.add(task)  # keep a reference until done (RUF006)
                task.add_done_callback(tasks.discard)

    console = Console()
    link.open(loop, fleet, vehicle_id)
    deadline = None if duration_s is None else loop.time() + duration_s
    try:
        with _cbreak(sys.stdin.fileno()) as keys, Live(
            render(fleet.snapshot(time.monotonic())), console=console, screen=True,
            auto_refresh=False, redirect_stdout=True, redirect_stderr=True,
        ) as live:
            if keys:
                loop.add_reader(sys.stdin.fileno(), on_stdin)
            try:
                while not quit_event.is_set():
                    now = time.monotonic()
                    link.drain_telemetry(now)
                    for model in fleet.vehicles.values():
                        model.on_frame(now)
                    live.update(render(fleet.snapshot(now)), refresh=True)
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
