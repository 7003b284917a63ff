"""The daemon flies held-out missions over Zenoh with the sim backend under the same guarantees
as ``missiond fly``: the real ``missiond run`` process plans, takes off, flies, retraces a
wrapped tether and lands, and the simulated world's ground truth (``truth_log_path``, one row
per sensor sample) is judged afterwards by ``tests/truth.py`` alone: no collision, the UAV
body clear of every box, its centre inside the map, the tether never more than 5 mm inside a
box.
"""

from __future__ import annotations

import csv
import math
import re
from collections.abc import Callable
from pathlib import Path

import pytest

from tests import heldout, truth
from tests.conftest import DaemonProcess, wait_status

PLAN_WAIT_S = 90.0  # a cold numba cache compiles the planner kernels on the first plan


@pytest.mark.slow
@pytest.mark.parametrize("name", ["hall_pillars_contact", "anisotropic"])
def test_the_daemon_flies_a_held_out_mission_clean_and_lands(
        name: str, daemon: Callable[..., DaemonProcess], tmp_path: Path) -> None:
    ho = {h.name: h for h in heldout.build_all(tmp_path / "maps")}[name]
    truth_log = tmp_path / "truth.csv"
    cfg = tmp_path / "missiond.yaml"
    cfg.write_text(
        f"mission: {ho.mission_path}\n"
        "autostart: true\n"
        "vehicle:\n"
        "  backend: sim\n"
        "  settings:\n"
        "    time_scale: 6\n"
        "    seed: 3\n"
        f"    truth_log_path: {truth_log}\n"
    )
    d = daemon(extra_args=["--config", str(cfg)])
    with d.client() as c:
        wait_status(c, lambda s: s["state"] == "executing", PLAN_WAIT_S, "autostarted flight")
        s = wait_status(c, lambda s: s["state"] in ("landed", "failed"), 240, "landed")
        assert s["state"] == "landed", s
    body = truth.check_run_log(truth_log.read_text(), ho.boxes, (-1e9,) * 3, (1e9,) * 3,
                               ho.radius_m, ho.reel_m)
    centre = truth.check_run_log(truth_log.read_text(), (), ho.bounds_min, ho.bounds_max, 0.0,
                                 ho.reel_m)
    assert int(body["rows"]) > 100  # type: ignore[call-overload]
    assert body["collision_rows"] == 0
    assert body["sphere_violations"] == 0, body["first_violation"]
    assert centre["sphere_violations"] == 0, centre["first_violation"]
    assert float(body["max_tether_penetration_m"]) <= 0.005  # type: ignore[arg-type]
    # it did wrap on the way, and it came home straight
    rows = truth_log.read_text().splitlines()[1:]
    assert any(r.split(",")[4] for r in rows), "the tether never wrapped"
    assert rows[-1].split(",")[4] == "", "landed with the tether wrapped"


@pytest.mark.slow
def test_the_daemon_flies_the_bundled_mission_with_the_labs_executor(
        daemon: Callable[..., DaemonProcess], tmp_path: Path) -> None:
    """``control.executor: lab``: the lab's executor (its control law and waypoint rules,
    at the daemon's control rate) flies the bundled mission through the daemon, and what the
    daemon says of the flight is what the simulated world's truth log shows.

    The lab's law keeps no clearance of its own: it steers for each waypoint with rate
    commands until inside the mission's 0.4 m acceptance radius, while the plan clears the
    shaft by 0.1 m beyond the body. On a quiet machine it lands clean; on a loaded one it has
    grazed the shaft near the first goal (1 run in 6 under three CPU hogs, at time scale 2
    or 4, at a 20, 40 or 80 Hz loop; CI twice). Either way the daemon must tell the truth:
    landed, no collision, no body or tether in an obstacle; or failed on the collision the
    world saw, where it saw it, the tether never through the shaft."""
    from missiond.mission import default_mission_path, load_mission

    mission = load_mission(default_mission_path())
    truth_log = tmp_path / "truth.csv"
    cfg = tmp_path / "missiond.yaml"
    cfg.write_text("autostart: true\n"
                   "control:\n  executor: lab\n"
                   "vehicle:\n  backend: sim\n  settings:\n    time_scale: 4\n"
                   f"    truth_log_path: {truth_log}\n")
    d = daemon(extra_args=["--config", str(cfg)])
    with d.client() as c:
        s = wait_status(c, lambda s: s["state"] in ("landed", "failed"), 240, "landed")
    boxes = [(b.min_m, b.max_m) for b in mission.obstacles.boxes]  # the map file's own boxes
    body = truth.check_run_log(truth_log.read_text(), boxes, (-1e9,) * 3, (1e9,) * 3,
                               mission.vehicle_radius_m, mission.tether_origin_m)
    assert int(body["rows"]) > 50  # type: ignore[call-overload]  # 5 s of flight at 10 Hz
    assert float(body["max_tether_penetration_m"]) <= 0.005  # type: ignore[arg-type]
    if s["state"] == "landed":
        assert body["collision_rows"] == 0
        assert body["sphere_violations"] == 0, body["first_violation"]
    else:
        assert "collision" in s["reason"] and body["collision_rows"] > 0, (s["reason"], body)
        said = re.search(r"at \(([-\d.]+), ([-\d.]+), ([-\d.]+)\) touches", s["reason"])
        assert said is not None, s["reason"]
        with truth_log.open() as fh:
            hit = next(r for r in csv.DictReader(fh) if r["collision"] == "1")
        seen = (float(hit["true_x"]), float(hit["true_y"]), float(hit["true_z"]))
        assert math.dist(seen, tuple(float(v) for v in said.groups())) < 0.05, (seen, said)

