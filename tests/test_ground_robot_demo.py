"""`missiond demo robot` and its plot.

The plot is drawn from a flight the demo recorded (``tests/data/ground-robot-flight.json``,
every 4th telemetry sample kept) and checked against that data: the obstacles, the reel's
path from where it stood to where the robot stopped, one marker per viewpoint the events
chose. The demo itself runs end to end in its short form: the real daemon and the real
``missiond simulate fotokite`` as subprocesses, the scripted robot over Zenoh on loopback;
the simulated world's truth log judges collisions. Stopped mid-flight, by Ctrl-C or even by
SIGKILL, it leaves no process behind.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from missiond.cli import main
from missiond.demo import PILLAR, REEL, REEL_END, WALL
from missiond.ui.plots import save
from missiond.ui.robot_plot import ground_robot_figure
from tests.test_plots import assert_real_png

FLIGHT = Path(__file__).resolve().parent / "data" / "ground-robot-flight.json"


@pytest.fixture(scope="module")
def flight() -> dict[str, Any]:
    data: dict[str, Any] = json.loads(FLIGHT.read_text())
    return data


def distinct_viewpoints(flight: dict[str, Any]) -> list[list[float]]:
    out: list[list[float]] = []
    for e in flight["events"]:
        if e["kind"] == "view" and e["action"] in ("chosen", "rechosen"):
            if all(math.dist(e["viewpoint"], q) > 0.01 for q in out):
                out.append(e["viewpoint"])
    return out


def scatter_offsets(ax: Any, marker_count: int | None = None) -> list[np.ndarray]:
    return [np.asarray(c.get_offsets()) for c in ax.collections
            if marker_count is None or len(c.get_offsets()) == marker_count]


def test_the_ground_robot_plot_draws_the_recorded_flight(flight: dict[str, Any],
                                                         tmp_path: Path) -> None:
    fig = ground_robot_figure(flight)
    top, side = fig.axes
    for ax, (i, j) in ((top, (0, 1)), (side, (0, 2))):
        # the pillar and the wall the map update added (hatched), as boxes
        rects = sorted((round(p.get_x(), 3), round(p.get_y(), 3), round(p.get_width(), 3),
                        round(p.get_height(), 3), bool(p.get_hatch())) for p in ax.patches)
        want = sorted((round(lo[i], 3), round(lo[j], 3), round(hi[i] - lo[i], 3),
                       round(hi[j] - lo[j], 3), hatched)
                      for (lo, hi), hatched in ((PILLAR, False), (WALL, True)))
        assert rects == want, (rects, want)
        # the reel path: the thick black line, from where it stood to where the robot stopped
        reel = [ln for ln in ax.lines if ln.get_linewidth() == 2.4]
        assert len(reel) == 1
        xs, ys = reel[0].get_data()
        assert math.dist((xs[0], ys[0]), (REEL[i], REEL[j])) < 0.02
        assert math.dist((xs[-1], ys[-1]), (REEL_END[i], REEL_END[j])) < 0.05
        # the UAV's estimated path: every telemetry position
        positions = [s["position"] for s in flight["telemetry"] if s["position"] is not None]
        uav = [ln for ln in ax.lines if ln.get_linewidth() == 1.6]
        assert len(uav) == 1 and len(uav[0].get_xdata()) == len(positions) > 100
        # one triangle per distinct viewpoint, where the daemon chose it
        vps = distinct_viewpoints(flight)
        assert len(vps) >= 2
        tri = [c for c in ax.collections if len(c.get_paths()) and
               c.get_offsets().shape[0] == len(vps) and
               np.allclose(np.asarray(c.get_offsets()),
                           [[v[i], v[j]] for v in vps])]
        assert len(tri) == 1, [np.asarray(c.get_offsets()).tolist() for c in ax.collections]
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    # the contact the tether formed on the pillar's edge, where the daemon reported it
    pushed = [e["contacts"][-1] for e in flight["events"]
              if e["kind"] == "contact" and e["action"] == "push"]
    assert pushed
    for ax, (i, j) in ((top, (0, 1)), (side, (0, 2))):
        xs = [np.asarray(c.get_offsets()) for c in ax.collections]
        assert any(len(o) == len(pushed) and np.allclose(o, [[p[i], p[j]] for p in pushed],
                                                         atol=0.06) for o in xs), xs
    for want_label in ("reel path (robot)", "UAV path (estimated)", "viewpoint",
                       "view target", "wall (map update)", "replanned (map)", "tether contact"):
        assert want_label in labels, labels
    out = save(fig, tmp_path / "ground-robot.png")
    assert_real_png(Path(out))


def test_the_plot_of_a_flight_without_views_or_replans_draws_none(
        flight: dict[str, Any]) -> None:
    bare = {**flight, "events": [e for e in flight["events"]
                                 if e["kind"] not in ("view", "replanned")]}
    fig = ground_robot_figure(bare)
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert not any(lb.startswith("replanned") for lb in labels), labels
    for ax in fig.axes:
        n_vp = len(distinct_viewpoints(flight))
        assert not [c for c in ax.collections if c.get_offsets().shape[0] == n_vp
                    and np.allclose(np.asarray(c.get_offsets())[:, 0],
                                    [v[0] for v in distinct_viewpoints(flight)])]
    assert "0 viewpoints, 0 replans" in fig.get_suptitle()


def test_missiond_plot_robot_draws_a_flight_json_and_refuses_other_files(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "robot.png"
    assert main(["plot", "robot", str(FLIGHT), "-o", str(out)]) == 0
    assert_real_png(out)
    bad = tmp_path / "bad.json"
    bad.write_text("[1, 2]")
    assert main(["plot", "robot", str(bad), "-o", str(tmp_path / "x.png")]) == 2
    assert "not a flight.json" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()


# ------------------------------------------------------------------ end to end


def demo_argv(out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "missiond.cli", "demo", "robot", "--out", str(out), *extra]


def processes_mentioning(text: str) -> list[str]:
    """Command lines of the live processes that name ``text`` (the demo's out directory is
    in every child's command line: the truth log path)."""
    found = []
    for pid in os.listdir("/proc"):
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        try:
            cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if text in cmdline:
            found.append(f"{pid}: {cmdline}")
    return found


@pytest.mark.slow
def test_the_short_demo_replans_for_the_map_views_the_robot_and_collides_nowhere(
        tmp_path: Path) -> None:
    out = tmp_path / "demo"
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parent.parent)}
    t0 = time.monotonic()
    p = subprocess.Popen(demo_argv(out, "--short", "--time-scale", "3", "--json"),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        # a cold kernel cache compiles first; past this the demo is stopped as by Ctrl-C
        stdout, stderr = p.communicate(timeout=240)
    except subprocess.TimeoutExpired:
        p.send_signal(signal.SIGINT)
        stdout, stderr = p.communicate(timeout=30)
        pytest.fail(f"the demo did not finish within 240 s: {stderr[-3000:]}")
    wall_s = time.monotonic() - t0
    assert p.returncode == 0, (stdout, stderr[-3000:])
    summary = json.loads(stdout.strip().splitlines()[-1])
    print(json.dumps({**summary, "test_wall_s": round(wall_s, 1)}))
    assert summary["replans"].get("map", 0) >= 1, summary
    assert summary["viewpoints"] >= 1, summary
    assert summary["line_of_sight_robot"] is not None and summary["line_of_sight_robot"] > 0.8
    assert summary["reel_moved_m"] == pytest.approx(3.0, abs=0.05), summary
    assert summary["landed"] is True
    # the world's own judgement, read here from its truth log, not from the summary
    rows = (out / "truth.csv").read_text().splitlines()
    assert len(rows) > 200
    header = rows[0].split(",")
    col = header.index("collision")
    assert all(row.split(",")[col] == "0" for row in rows[1:])
    reel_x = [float(row.split(",")[header.index("reel_x")]) for row in rows[1:]]
    assert reel_x[0] == pytest.approx(REEL[0]) and reel_x[-1] == pytest.approx(REEL_END[0])
    assert_real_png(out / "ground-robot.png")
    assert not processes_mentioning(str(out))


@pytest.mark.slow
@pytest.mark.parametrize(("sig", "status"), [(signal.SIGINT, 130), (signal.SIGKILL, -9)],
                         ids=["ctrl-c", "kill-9"])
def test_stopping_the_demo_mid_flight_ends_every_process_it_started(
        tmp_path: Path, sig: signal.Signals, status: int) -> None:
    """Ctrl-C: the demo ends its children's process groups; SIGKILL (no cleanup possible):
    the kernel signals the children that their parent died."""
    out = tmp_path / "demo"
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parent.parent)}
    p = subprocess.Popen(demo_argv(out, "--short", "--time-scale", "4"),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        assert p.stderr is not None
        deadline = time.monotonic() + 90
        seen = []
        while time.monotonic() < deadline:
            line = p.stderr.readline()
            seen.append(line)
            if "taken off" in line or not line:
                break
        assert "taken off" in seen[-1], "".join(seen)
        children = processes_mentioning(str(out))
        assert len(children) >= 2, children  # the daemon and the simulated vehicle, flying
        p.send_signal(sig)
        assert p.wait(30) == status
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    # after Ctrl-C the demo has waited for them; after SIGKILL they stop on their own (the
    # daemon holds and exits on SIGTERM, the world stops): within seconds
    deadline = time.monotonic() + 20
    while processes_mentioning(str(out)) and time.monotonic() < deadline:
        time.sleep(0.1)  # polling /proc
    left = processes_mentioning(str(out))
    logs = {f.name: f.read_text(errors="replace")[-2000:] for f in sorted(out.rglob("*.log"))}
    assert not left, (left, logs)
