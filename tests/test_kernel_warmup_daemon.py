"""The daemon compiles the planner kernels after start-up in a child process, then loads them
while idle: from an empty kernel cache (a fresh install) its telemetry goes ``compiling``
(the child) -> ``ready``, the cache then holds
both planners' kernels, and a first plan of each bundled studio mission afterwards adds no
cache entry (it compiled nothing: everything it calls was compiled ahead). With
``planner.warm_up: false`` there is no warm-up."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import pytest

from missiond.config import load_config
from tests.conftest import REPO, DaemonProcess, load_paced, wait_status

WARM_UP_S = 180.0  # a cold compile of both planners on a busy 2-core machine


def cache_entries(cache: Path) -> set[str]:
    """The compiled kernels in a numba cache directory (index and object files)."""
    return {str(p.relative_to(cache)) for p in cache.rglob("*") if p.suffix in (".nbi", ".nbc")}


@pytest.mark.slow
def test_a_fresh_install_compiles_while_idle_and_the_first_plans_compile_nothing(
    daemon: Callable[..., DaemonProcess], tmp_path: Path
) -> None:
    cache = tmp_path / "kernels"
    d = daemon(env={"NUMBA_CACHE_DIR": str(cache)}, extra_args=["--config", str(
        REPO / "configs" / "missiond.yaml")])
    seen: list[str] = []
    with d.client() as c:
        def ready(s: dict[str, object]) -> bool:
            k = s["kernels"]
            assert isinstance(k, dict)
            seen.append(str(k["state"]))
            return k["state"] == "ready"

        final = wait_status(c, ready, WARM_UP_S, "kernels ready")
        kernels = final["kernels"]
        # 2 missions x (2 planners + reach), in the kernels (the numpy forms compile nothing)
        assert kernels["done"] == kernels["total"] == 10  # 6 bool C-space steps, 4 packed
        assert "compiling" in seen  # it worked in the background, the daemon answering
        compiled = cache_entries(cache)
        for kernel in ("walks_hit", "sweep_first_block", "is_obstacle_confined"):
            assert any(kernel in name for name in compiled), (kernel, sorted(compiled))
        for mission in ("studio-raycast.yaml", "studio-relaxation.yaml",
                        "studio-two-contacts.yaml"):
            assert load_paced(c, {"path": str(REPO / "configs" / mission)})["ok"]
            r = c.cmd("plan", timeout_s=60.0)
            assert r["ok"] and r["planning"] is False, r
        assert cache_entries(cache) == compiled  # the plans compiled nothing new
    assert "planner kernels ready" in d.log() and "compiled in a child process" in d.log()


def test_warm_up_off_compiles_nothing_until_asked(
    daemon: Callable[..., DaemonProcess], tmp_path: Path
) -> None:
    cfg = tmp_path / "missiond.yaml"
    cfg.write_text(json.dumps({"planner": {"warm_up": False}}))
    assert load_config(str(cfg)).plan_warm_up is False
    d = daemon(extra_args=["--config", str(cfg)])
    with d.client() as c:
        s = c.cmd("status")
        assert s["kernels"] == {"state": "off", "done": 0, "total": 0}
    assert "kernel" not in d.log()
