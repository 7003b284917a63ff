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


def test_the_packed_steps_plan_on_bits_and_switch_packing_off(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The warm-up's packed steps compile the bit-reading kernels on the studio (their
    validators hold a ``PackedGrid``), and leave C-spaces unpacked after each step, failed
    or not."""
    from missiond.mission import data_dir, load_mission
    from planners import inflation, validity, warmup
    from tests.conftest import small_map_forms

    seen: list[str] = []
    motions_valid = validity.GridMotionValidator.motions_valid

    def spy(self: validity.GridMotionValidator, a: object, b: object) -> object:
        seen.append(type(self.cspace).__name__)
        return motions_valid(self, a, b)  # type: ignore[arg-type]

    monkeypatch.setattr(validity.GridMotionValidator, "motions_valid", spy)
    problem = load_mission(data_dir() / "studio-relaxation.yaml").problem()
    steps = warmup.packed_steps([problem])
    assert [what for what, _ in steps] == ["problem 0: raycast plan, packed C-space",
                                          "problem 0: contact plan, packed C-space"]
    with small_map_forms(False):
        for _, step in steps:
            step()
            assert not inflation.packs(problem.obstacles.shape)
    assert "PackedGrid" in seen

    def boom(p: object) -> None:
        assert inflation.packs((128, 128, 64))  # packing is on inside the step
        raise RuntimeError("compiler gone")

    import planners.contact as contact
    monkeypatch.setattr(contact, "plan_contact", boom)
    with small_map_forms(False):
        _, step = warmup.packed_steps([problem])[1]
        with pytest.raises(RuntimeError):
            step()
    assert not inflation.packs((128, 128, 64))
