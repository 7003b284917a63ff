"""The thread, lock and crash report every simulated peer shares (``hal.peers``)."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Generic, Protocol, Self, TypeVar

from hal.sim.pace import world_advance_s


class _StepConfig(Protocol):
    @property
    def step_s(self) -> float: ...

    @property
    def time_scale(self) -> float: ...


ConfigT = TypeVar("ConfigT", bound=_StepConfig)


class PeerThread(Generic[ConfigT]):
    """Runs a peer in its own thread: wait up to ``config.step_s`` for I/O (``_io``), then
    advance the world by the elapsed time times ``config.time_scale`` (a host stall one for
    one, ``hal.sim.pace``; ``_step``, under ``_lock``). ``start()`` / ``stop()`` or a context
    manager; an exception of the thread is kept and re-raised by ``stop()`` /
    ``raise_if_failed()`` in the caller's thread, so a crash in the peer fails the test that
    caused it.

    A peer implements ``_open_default`` (a transport when none was opened), ``_io``,
    ``_step`` and ``_close``, and names itself in ``peer_name`` ("fotokite peer").
    """

    peer_name = "peer"
    config: ConfigT

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None

    def _open_default(self) -> None:
        raise NotImplementedError

    def _io(self, timeout_s: float) -> None:
        raise NotImplementedError

    def _step(self, dt_s: float, now: float) -> None:
        raise NotImplementedError

    def _close(self) -> None:
        raise NotImplementedError

    def start(self) -> Self:
        self._open_default()
        name = self.peer_name.replace(" ", "-")
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        self._close()
        self.raise_if_failed()

    def raise_if_failed(self) -> None:
        if self._error is not None:
            err, self._error = self._error, None
            raise RuntimeError(f"{self.peer_name} failed: {err!r}") from err

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def wait_until(self, cond: Callable[[], bool], timeout_s: float) -> bool:
        """Poll ``cond`` under the peer's lock until true or the deadline passes."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self._lock:
                if cond():
                    return True
            time.sleep(0.01)
        return False

    def _run(self) -> None:
        try:
            last = time.monotonic()
            while not self._stop.is_set():
                self._io(self.config.step_s)
                now = time.monotonic()
                with self._lock:
                    self._step(world_advance_s(now - last, self.config.time_scale), now)
                last = now
        except BaseException as exc:  # kept and re-raised by stop() in the test's thread
            self._error = exc
