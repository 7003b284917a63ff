"""The operator's terminal dashboard: a rich ``Live`` view of one daemon over Zenoh.

This is the shell around the pure parts: it feeds ``DashboardModel`` from the ``ZenohLink``,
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

from missiond.bus import ground_token_key
from missiond.bus_defaults import DEFAULT_ENDPOINT, DEFAULT_GROUND_TOKEN, DEFAULT_VEHICLE_ID
from missiond.ui.frame import render
from missiond.ui.link import COMMAND_TIMEOUT_S, ZenohLink
from missiond.ui.model import DashboardModel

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
    vehicle_id: str = DEFAULT_VEHICLE_ID,
    connect: Sequence[str] = (DEFAULT_ENDPOINT,),
    *,
    ground_key: str | None = None,
    duration_s: float | None = None,
) -> int:
    """Run the dashboard until ``q`` (or ``duration_s``); returns the exit status."""
    from rich.console import Console
    from rich.live import Live

    gkey = ground_token_key(DEFAULT_GROUND_TOKEN if ground_key is None else ground_key,
                            vehicle_id)
    model = DashboardModel(vehicle_id=vehicle_id, endpoint=",".join(connect), ground_key=gkey)
    loop = asyncio.get_running_loop()
    link = ZenohLink(vehicle_id, connect, gkey)
    quit_event = asyncio.Event()
    tasks: set[asyncio.Task[None]] = set()

    async def send(verb: str) -> None:
        try:
            reply = await asyncio.to_thread(link.command, verb)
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
            if ch in QUIT_KEYS and model.pending_verb is None:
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
