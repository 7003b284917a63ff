"""Regenerate the README's pictures: ``python docs/make_images.py [--out docs/img]``.

For each bundled studio mission (``configs/studio-*.yaml``, the reference paper's three
experiment sets) it runs the real commands in-process, the way an operator would::

    missiond plan  configs/studio-X.yaml -o WORK/X.csv            (X.json beside it)
    missiond fly   configs/studio-X.yaml --plan WORK/X.json --log WORK/run-X.csv
    missiond plot  plan WORK/X.json --mission configs/studio-X.yaml -o OUT/plan-studio-X.png
    missiond plot  run  WORK/run-X.csv --plan WORK/X.json --mission ... -o OUT/run-studio-X.png

the lab's own 2018 plan for the same experiment (``tests/data/fotokite-iros2018``) as
``OUT/lab-studio-X.png``, and once for the map::

    missiond plot reach configs/studio-raycast.yaml -o OUT/reach-studio.png

``OUT/dashboard.svg`` is one frame of ``missiond dashboard`` (80 x 24) drawn by its renderer
from telemetry and events recorded off a real ``missiond run`` flying the bundled
studio-relaxation mission (``RECORDED`` below), so it needs no daemon to regenerate.
``OUT/ground-robot.png`` is ``missiond plot robot`` of a flight ``missiond demo robot``
recorded (``ROBOT_FLIGHT``; run the demo again and copy its ``flight.json`` to change it).
Everything is seeded (the missions' planner seeds, fly's world seed 0), so the pictures only
change when the planners, the executor or the plots do.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent
MISSIONS = ("raycast", "relaxation", "two-contacts")
# the lab's own 2018 plans, as flown (tests/data/fotokite-iros2018), beside the missions
LAB_PLANS = {"raycast": "raycasting.txt", "relaxation": "relaxation.txt",
             "two-contacts": "two-contact-points.txt"}
LAB_DIR = REPO / "tests" / "data" / "fotokite-iros2018" / "waypoints"
# a flight of `missiond demo robot --out DIR` (DIR/flight.json, every 4th telemetry sample)
ROBOT_FLIGHT = REPO / "tests" / "data" / "ground-robot-flight.json"
REACH_HEIGHTS = "0.5,1.5"


def _missiond(*argv: str) -> None:
    from missiond.cli import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        status = main(list(argv))
    if status != 0:
        raise RuntimeError(f"missiond {' '.join(argv)} exited with {status}:\n{out.getvalue()}")


# Recorded with a missiond.wire Client from `missiond run --time-scale 2` (bundled mission, plan,
# start), 20 samples after the first contact formed; cross-track sampled every 5th telemetry.
RECORDED: dict[str, Any] = {
    "telemetry": {
        "t": 1797175580.7146, "id": "uav", "state": "executing",
        "reason": "airborne on a taut tether", "waypoint_index": 45, "waypoint_count": 77,
        "position": [2.4951, 2.7895, 2.2509],
        "setpoint": {"r": 4.6479, "elevation": 0.4249, "azimuth": 0.7442},
        "reading": {"r": 4.289, "elevation": 0.51, "azimuth": 0.77},
        "contacts": [[0.05, 0.05, 0.05], [1.32, 1.65, 1.3353]], "static_length": 2.4135,
        "cross_track": 0.1067, "health": ["ok"], "planning": None, "failsafe": [],
        "executor": "flying", "vehicle_phase": "flying",
    },
    "cross_track_history_m": [
        0.538, 0.477, 0.443, 0.419, 0.393, 0.35, 0.366, 0.386, 0.403, 0.395, 0.404, 0.399,
        0.413, 0.416, 0.394, 0.392, 0.389, 0.366, 0.383, 0.369, 0.385, 0.381, 0.37, 0.358,
        0.35, 0.329, 0.272, 0.192, 0.098, 0.095, 0.239, 0.321, 0.325, 0.336, 0.143, 0.085,
        0.033, 0.033,
    ],
    "events": [
        {"t": 1797175570.5582, "kind": "transition", "from": "idle", "to": "loaded",
         "reason": "mission loaded at start-up: studio-relaxation"},
        {"t": 1797175570.6775, "kind": "info", "text": "planning started: plan command"},
        {"t": 1797175571.0818, "kind": "transition", "from": "loaded", "to": "planned",
         "reason": "plan ready: 77 waypoints in 0.40 s"},
        {"t": 1797175571.087, "kind": "transition", "from": "planned", "to": "taking_off",
         "reason": "start command"},
        {"t": 1797175572.1539, "kind": "transition", "from": "taking_off", "to": "executing",
         "reason": "airborne on a taut tether"},
        {"t": 1797175579.7141, "kind": "contact", "action": "push",
         "detail": "contact at (1.320, 1.650, 1.335)"},
    ],
}


def dashboard_svg(path: Path) -> Path:
    """One 80 x 24 dashboard frame from ``RECORDED``, as SVG (times shown in UTC)."""
    from rich.console import Console

    from missiond.ui.frame import render
    from missiond.ui.model import Snapshot
    from missiond.wire.contract import ground_token_key
    from missiond.wire.defaults import DEFAULT_GROUND_TOKEN

    os.environ["TZ"] = "UTC"
    time.tzset()
    snap = Snapshot(
        telemetry=RECORDED["telemetry"], telemetry_age_s=0.04,
        cross_track_history_m=tuple(RECORDED["cross_track_history_m"]),
        events=tuple((float(e["t"]), e) for e in RECORDED["events"]),
        # no ground robot took part in the recording: the frame says so
        daemon_alive=True, ground_alive=None,
        ground_key=ground_token_key(DEFAULT_GROUND_TOKEN, "uav"),
    )
    console = Console(width=80, height=24, record=True, force_terminal=True,
                      color_system="truecolor", file=io.StringIO())
    console.print(render(snap))
    console.save_svg(str(path), title="missiond dashboard")
    return path


def make_images(out_dir: Path, configs: Path = REPO / "configs",
                missions: tuple[str, ...] = MISSIONS) -> list[Path]:
    """Write the pictures into ``out_dir``; returns their paths."""
    from missiond.ui.progress import track

    out_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    with tempfile.TemporaryDirectory(prefix="missiond-docs-") as tmp:
        work = Path(tmp)
        for name in track(missions, "plan, fly and plot the studio missions"):
            mission = str(configs / f"studio-{name}.yaml")
            plan_csv = work / f"{name}.csv"
            plan_json = work / f"{name}.json"
            run_csv = work / f"run-{name}.csv"
            _missiond("plan", mission, "-o", str(plan_csv))
            _missiond("fly", mission, "--plan", str(plan_json), "--log", str(run_csv))
            plan_png = out_dir / f"plan-studio-{name}.png"
            run_png = out_dir / f"run-studio-{name}.png"
            _missiond("plot", "plan", str(plan_json), "--mission", mission, "-o", str(plan_png))
            _missiond("plot", "run", str(run_csv), "--plan", str(plan_json), "--mission",
                      mission, "--title", f"studio-{name}: planned vs flown (simulated, seed 0)",
                      "-o", str(run_png))
            written += [plan_png, run_png]
            lab = LAB_DIR / LAB_PLANS[name]
            if lab.exists():
                lab_png = out_dir / f"lab-studio-{name}.png"
                _missiond("plot", "plan", str(lab), "--mission", mission, "--title",
                          f"the lab's 2018 plan for studio-{name} ({lab.name}, as flown)",
                          "-o", str(lab_png))
                written.append(lab_png)
    reach_png = out_dir / "reach-studio.png"
    _missiond("plot", "reach", str(configs / "studio-raycast.yaml"), "--heights", REACH_HEIGHTS,
              "-o", str(reach_png))
    written.append(reach_png)
    written.append(dashboard_svg(out_dir / "dashboard.svg"))
    robot_png = out_dir / "ground-robot.png"
    _missiond("plot", "robot", str(ROBOT_FLIGHT), "-o", str(robot_png))
    written.append(robot_png)
    return written


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default=str(REPO / "docs" / "img"), help="output directory")
    args = p.parse_args(argv)
    for path in make_images(Path(args.out)):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
