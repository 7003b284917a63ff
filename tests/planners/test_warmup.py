"""``compile_kernels``: the daemon's start-up warm-up plans each problem with both planners
and counts its reachable space, reporting each step."""

from __future__ import annotations

from pathlib import Path

import pytest

from planners.warmup import compile_kernels

REPO = Path(__file__).resolve().parents[2]


def test_compile_kernels_runs_every_step_and_reports_it() -> None:
    from missiond.mission import load_mission

    problem = load_mission(REPO / "configs" / "studio-raycast.yaml").problem()
    seen: list[tuple[int, int, str]] = []
    took = compile_kernels([problem], lambda done, total, what: seen.append((done, total, what)))
    assert list(took) == [what for _, _, what in seen]
    assert [done for done, _, _ in seen] == [1, 2, 3]
    assert all(total == 3 for _, total, _ in seen)
    assert all(s >= 0.0 for s in took.values())


def test_a_failed_last_step_leaves_small_maps_on_the_numpy_forms(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The last kernel step switches small maps to the kernels only when it compiled them:
    after a failure a small-map plan must not compile in the daemon's process."""
    from planners import jit, warmup

    def boom() -> None:
        raise RuntimeError("compiler gone")

    monkeypatch.setattr(warmup, "warm_up_steps", lambda problems: [("boom", boom)])
    monkeypatch.setattr(jit, "_kernels_for_small", False)
    [(what, step)] = warmup.kernel_form_steps([])
    assert what == "boom (kernels)"
    with pytest.raises(RuntimeError):
        step()
    assert jit.small_map(1000)  # still the numpy forms
