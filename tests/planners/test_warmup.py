"""``compile_kernels``: the daemon's start-up warm-up plans each problem with both planners
and counts its reachable space, reporting each step."""

from __future__ import annotations

from pathlib import Path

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
