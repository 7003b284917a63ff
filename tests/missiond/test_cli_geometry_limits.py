"""Issue 14 rows 7, 8 and 11 through the CLI: a wall given as ``max: [1.0e+19, ...]`` stays a
wall, CLI flags obey the mission's planner limits, and ``fly --plan`` checks the plan against
the map before take-off. Bad input exits 2 with one line on stderr."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from missiond.cli import main

REPO = Path(__file__).resolve().parents[2]
LAB = REPO / "tests" / "data" / "fotokite-iros2018" / "waypoints"

MISSION = """\
map: {map}
tether: {{origin: [0.05, 0.05, 0.05], max_length: 8.0}}
vehicle: {{radius: 0.2}}
start: [0.66, 1.5, 1.5]
goals:
  - [2.8, 1.5, 1.5]
planner: {{kind: raycast, samples: 300, seed: 0}}
"""


def one_line_error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err
    return err


def test_a_wall_reaching_1e19_m_still_blocks_the_plan(tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    """Row 7: the wall across the map overflowed int64 and vanished; the plan went through."""
    (tmp_path / "wall.yaml").write_text(
        "resolution: 0.1\nbounds: {min: [0, 0, 0], max: [3.3, 3.3, 3.0]}\n"
        "obstacles:\n  - box: {min: [1.5, -1.0, -1.0], max: [1.7, 1.0e+19, 1.0e+19]}\n")
    mission = tmp_path / "m.yaml"
    mission.write_text(MISSION.format(map="wall.yaml"))
    assert main(["plan", str(mission), "-o", str(tmp_path / "p.csv")]) != 0
    assert not (tmp_path / "p.csv").exists()
    assert "planning failed" in one_line_error(capsys)


@pytest.mark.parametrize("argv,words", [
    (["plan", "{mission}", "--samples", "100000000"],
     "--samples: 100000000 is above the limit 200000"),
    (["plan", "{mission}", "--seed", str(2**40)], "--seed: 1099511627776 is above the limit"),
    (["fly", "--plan", str(LAB / "raycasting.txt"), "--seed", str(2**40)],
     "--seed: 1099511627776 is above the limit"),
    (["fly", "--plan", str(LAB / "raycasting.txt"), "--rate-hz", "nan"], "--rate-hz: nan"),
    (["fly", "--plan", str(LAB / "raycasting.txt"), "--rate-hz", "1e9"], "at most 1000 Hz"),
    (["experiment", "paper", "--trials", "1000000000"], "--trials: expected 1 to 1000"),
    (["experiment", "paper", "--attempts", "0"], "--attempts: expected 1 to 1000"),
])
def test_cli_flags_obey_the_missions_limits(argv: list[str], words: str, tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    """Row 8, the CLI half: the flag bypassed planner.samples' 200,000 limit (5.6 GB)."""
    mission = tmp_path / "m.yaml"
    (tmp_path / "studio-map.yaml").write_text((REPO / "configs" / "studio-map.yaml").read_text())
    mission.write_text(MISSION.format(map="studio-map.yaml"))
    assert main([a.format(mission=mission) for a in argv]) == 2
    assert words in one_line_error(capsys)


def test_fly_refuses_a_lab_plan_edited_to_put_a_waypoint_inside_the_shaft(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Row 11: the plan flew through the shaft, ``completed: true``, exit 0."""
    from planners.plan import IROS2018, parse_legacy

    lines = (LAB / "raycasting.txt").read_text().splitlines()
    row = lines[40].split()
    shaft_centre = (1.485, 1.485, 1.2)  # the lab's units: IROS2018.scale_m metres, x y z
    row[:3] = [f"{v / IROS2018.scale_m:.6g}" for v in shaft_centre]
    lines[40] = " ".join(row)
    bad = tmp_path / "through-the-shaft.txt"
    bad.write_text("\n".join(lines) + "\n")
    w2, _ = parse_legacy(bad.read_text(), source="bad")
    assert np.allclose(w2[40], shaft_centre, atol=1e-3)
    assert main(["fly", "--plan", str(bad), "--json"]) == 2
    err = one_line_error(capsys)
    assert (f"{bad}: refused before take-off: waypoint 40 (1.49, 1.49, 1.20) m lies in "
            "occupied") in err
