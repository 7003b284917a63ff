"""Progress bars for long CLI runs (planning, experiments), off when nobody is watching.

A command wraps its loop in ``progress(...)`` and calls ``advance()``; when stderr is not a
terminal (CI, pipes, systemd, ``--json`` consumers) the same calls do nothing, so the command's
output is byte-identical with or without a terminal::

    from missiond.ui.progress import progress

    with progress("planning trials", total=len(seeds)) as bar:
        for seed in seeds:
            run_one(seed)
            bar.advance()

    # or, for a plain iteration
    for seed in track(seeds, "planning trials"):
        run_one(seed)

The bar is drawn on stderr (stdout stays clean for JSON and tables) and disappears when the
block ends (``transient``). Library code (``planners``, ``hal``) never imports this module: a
long planner takes a callback, and the CLI passes ``bar.advance`` in.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from typing import IO, TypeVar

T = TypeVar("T")


class ProgressTask:
    """Handle for one bar. Every method is a no-op when the bar is disabled."""

    def __init__(self, progress: object | None = None, task_id: object | None = None) -> None:
        self._progress = progress
        self._task_id = task_id

    @property
    def enabled(self) -> bool:
        return self._progress is not None

    def advance(self, steps: float = 1.0) -> None:
        if self._progress is not None:
            self._progress.advance(self._task_id, steps)  # type: ignore[attr-defined]

    def update(
        self,
        *,
        completed: float | None = None,
        total: float | None = None,
        description: str | None = None,
    ) -> None:
        """Set absolute progress, change the total (once known) or the text."""
        if self._progress is None:
            return
        kwargs: dict[str, object] = {}
        if completed is not None:
            kwargs["completed"] = completed
        if total is not None:
            kwargs["total"] = total
        if description is not None:
            kwargs["description"] = description
        self._progress.update(self._task_id, **kwargs)  # type: ignore[attr-defined]


def bars_enabled(stream: IO[str] | None = None) -> bool:
    """True when progress bars should be drawn on ``stream`` (stderr by default): it is a
    terminal, ``TERM`` is not ``dumb`` and ``MISSIOND_NO_PROGRESS`` is unset."""
    s = stream if stream is not None else sys.stderr
    if os.environ.get("MISSIOND_NO_PROGRESS") or os.environ.get("TERM") == "dumb":
        return False
    isatty = getattr(s, "isatty", None)
    try:
        return bool(isatty and isatty())
    except ValueError:  # a closed stream
        return False


@contextmanager
def progress(
    description: str,
    total: float | None = None,
    *,
    stream: IO[str] | None = None,
    enabled: bool | None = None,
) -> Iterator[ProgressTask]:
    """One rich progress bar on ``stream`` (stderr) for the duration of the block.

    ``total=None`` draws an indeterminate bar (set it later with ``update(total=...)``).
    ``enabled`` forces the choice; by default the bar is drawn only on a terminal
    (``bars_enabled``). Yields a ``ProgressTask``; its methods do nothing when disabled.
    """
    on = bars_enabled(stream) if enabled is None else enabled
    if not on:
        yield ProgressTask()
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    console = Console(file=stream if stream is not None else sys.stderr)
    bar = Progress(
        TextColumn("[progress.description]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TextColumn("eta"),
        TimeRemainingColumn(),
        console=console,
        transient=True,
        # never swallow the command's own prints or log lines
        redirect_stdout=False,
        redirect_stderr=False,
    )
    with bar:
        task_id = bar.add_task(description, total=total)
        yield ProgressTask(bar, task_id)


def track(
    items: Iterable[T],
    description: str,
    total: float | None = None,
    *,
    stream: IO[str] | None = None,
    enabled: bool | None = None,
) -> Iterator[T]:
    """Iterate ``items`` with a bar (``total`` defaults to ``len(items)`` when it has one)."""
    if total is None and hasattr(items, "__len__"):
        total = len(items)  # type: ignore[arg-type]
    with progress(description, total, stream=stream, enabled=enabled) as bar:
        for item in items:
            yield item
            bar.advance()
