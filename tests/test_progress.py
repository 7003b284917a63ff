"""missiond.ui.progress: bars on a terminal, silence elsewhere."""

from __future__ import annotations

import io

from missiond.ui.progress import bars_enabled, progress, track


class FakeTty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_is_silent_when_the_stream_is_not_a_terminal() -> None:
    out = io.StringIO()
    with progress("planning", total=3, stream=out) as bar:
        assert not bar.enabled
        for _ in range(3):
            bar.advance()
        bar.update(total=5, description="more")
    assert out.getvalue() == ""
    assert list(track([1, 2, 3], "x", stream=out)) == [1, 2, 3]
    assert out.getvalue() == ""


def test_progress_draws_on_a_terminal_and_honours_the_opt_out(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    tty = FakeTty()
    monkeypatch.delenv("MISSIOND_NO_PROGRESS", raising=False)
    monkeypatch.setenv("TERM", "xterm")
    assert bars_enabled(tty)
    with progress("trials", total=2, stream=tty, enabled=True) as bar:
        assert bar.enabled
        bar.advance(2)
    assert tty.getvalue() != ""
    monkeypatch.setenv("MISSIOND_NO_PROGRESS", "1")
    assert not bars_enabled(tty)
