"""`missiond plan` / `missiond reach` as a user meets them: exit codes, one-line errors that
name the file, the line, the field and the value, and never a traceback."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from missiond.cli import main

REPO = Path(__file__).resolve().parent.parent
STUDIO_MAP = (REPO / "configs" / "studio-map.yaml").read_text()

MISSION = """\
map: studio-map.yaml
tether: {origin: [0.05, 0.05, 0.05], max_length: 8.0}
vehicle: {radius: 0.2}
start: [0.66, 2.805, 1.65]
goals:
  - [2.805, 0.66, 1.65]
planner: {kind: raycast, samples: 300, seed: 0}
"""


@pytest.fixture
def write(tmp_path: Path):
    (tmp_path / "studio-map.yaml").write_text(STUDIO_MAP)

    def _write(text: str, name: str = "mission.yaml") -> Path:
        path = tmp_path / name
        path.write_text(text)
        return path

    return _write


def test_plan_writes_the_csv_and_its_json(write, tmp_path: Path, capsys) -> None:
    mission = write(MISSION)
    out = tmp_path / "plan.csv"
    assert main(["plan", str(mission), "-o", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["status"] == "EXACT" and summary["planner"] == "raycast"
    lines = out.read_text().splitlines()
    assert lines[0] == "x,y,z,cp_x,cp_y,cp_z" and len(lines) == summary["waypoints"] + 1
    meta = json.loads((tmp_path / "plan.json").read_text())
    assert meta["status"] == "EXACT" and meta["planner"]["seed"] == 0


BAD = [
    ("yaml-syntax", MISSION.replace("max_length: 8.0}", "max_length: 8.0"),
     ["mission.yaml:3:", "YAML syntax error"]),
    ("unknown-key", MISSION.replace("vehicle:", "vehicel:"),
     ["mission.yaml:3:", "vehicel", "unknown key"]),
    ("missing-key", MISSION.replace("start: [0.66, 2.805, 1.65]\n", ""),
     ["mission.yaml", "start", "missing"]),
    ("wrong-type", MISSION.replace("max_length: 8.0", "max_length: [8]"),
     ["mission.yaml:2:", "tether.max_length", "[8]"]),
    ("start-outside", MISSION.replace("start: [0.66,", "start: [-0.66,"),
     ["mission.yaml:4:", "start", "(-0.66, 2.81, 1.65)", "outside the map bounds"]),
    ("goal-in-obstacle", MISSION.replace("[2.805, 0.66, 1.65]", "[1.5, 1.5, 1.0]"),
     ["mission.yaml:6:", "goals[0]", "(1.50, 1.50, 1.00)", "inside an obstacle"]),
    ("goal-unreachable", MISSION.replace("[2.805, 0.66, 1.65]", "[2.8, 2.8, 1.0]"),
     ["mission.yaml", "line 6", "goals[0]", "(2.80, 2.80, 1.00)", "UNREACHABLE"]),
    ("tether-too-short", MISSION.replace("max_length: 8.0", "max_length: 1.0"),
     ["mission.yaml", "line 4", "start", "(0.66, 2.81, 1.65)", "tether.max_length"]),
    ("map-missing", MISSION.replace("studio-map.yaml", "hangar.yaml"),
     ["mission.yaml:1:", "map", "hangar.yaml"]),
]


@pytest.mark.parametrize(("text", "parts"), [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_input_exits_2_with_one_line_naming_file_line_field_value(
    write, tmp_path: Path, capsys, text: str, parts: list[str]
) -> None:
    mission = write(text)
    assert main(["plan", str(mission), "-o", str(tmp_path / "p.csv")]) == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in captured.err and captured.out == ""
    for part in parts:
        assert part in err, (part, err)
    assert not (tmp_path / "p.csv").exists()


def test_a_map_error_names_the_map_file_and_its_line(write, tmp_path: Path, capsys) -> None:
    write(STUDIO_MAP.replace("resolution: [0.33, 0.33, 0.297]", "resolution: fine"),
          "studio-map.yaml")
    assert main(["plan", str(write(MISSION))]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "studio-map.yaml:8: resolution:" in err
    assert "'fine'" in err


def test_bad_command_line_values_exit_2(write, capsys) -> None:
    assert main(["plan", str(write(MISSION)), "--samples", "3"]) == 2
    assert "--samples: must be >= 10, got 3" in capsys.readouterr().err


def test_reach_prints_one_json_object(write, capsys) -> None:
    assert main(["reach", str(write(MISSION)), "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["voxels"] == 1000 and 0 < r["straight_reachable"] <= r["uav_free_voxels"]
    assert r["straight_fraction"] == round(r["straight_reachable"] / r["uav_free_voxels"], 4)


def _run(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    exe = Path(sys.executable).with_name("missiond")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "missiond.cli"]
    return subprocess.run([*cmd, *args], capture_output=True, text=True, timeout=300,
                          env=env or dict(os.environ), cwd=REPO)


def test_the_real_entry_point_plans_the_bundled_studio(tmp_path: Path) -> None:
    proc = _run("plan", "configs/studio-raycast.yaml", "-o", str(tmp_path / "plan.csv"))
    assert proc.returncode == 0, proc.stderr
    assert "EXACT with raycast" in proc.stdout
    assert (tmp_path / "plan.json").exists()


def test_the_real_entry_point_reports_bad_input_without_a_traceback(write) -> None:
    proc = _run("plan", str(write(MISSION.replace("vehicle:", "vehicel:"))))
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert "mission.yaml:3: vehicel: unknown key" in proc.stderr
