"""`missiond fly`, `missiond experiment paper` and `missiond replay-log` end to end through the
CLI entry point (real planners, real simulated world)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from missiond.cli import main

DATA = Path(__file__).resolve().parents[1] / "data" / "fotokite-iros2018"


def _json(capsys: pytest.CaptureFixture[str]) -> dict:  # type: ignore[type-arg]
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("name,contacts", [("raycasting.txt", {0}),
                                           ("relaxation.txt", {0, 1}),
                                           ("two-contact-points.txt", {0, 1, 2})])
def test_fly_flies_the_lab_legacy_waypoint_files(name, contacts, capsys, tmp_path) -> None:
    log = tmp_path / "run.csv"
    rc = main(["fly", "--plan", str(DATA / "waypoints" / name), "--seed", "2", "--json",
               "--log", str(log)])
    out = _json(capsys)
    assert rc == 0 and out["completed"]
    assert {int(k) for k in out["cross_track_by_contacts_m"]} == contacts
    assert 0.0 < out["mean_cross_track_m"] <= out["max_cross_track_m"] < 1.0
    lines = log.read_text().splitlines()
    assert lines[0].startswith("t_s,true_x,true_y,true_z,est_x") and len(lines) > 50


def test_fly_plans_and_flies_a_bundled_mission(capsys) -> None:
    from missiond.mission import data_dir

    rc = main(["fly", str(data_dir() / "studio-raycast.yaml"), "--seed", "1", "--json"])
    out = _json(capsys)
    assert rc == 0 and out["completed"] and out["contacts_formed"] == 0


def test_fly_flies_a_6d_csv_plan(capsys, tmp_path) -> None:
    csv = tmp_path / "plan.csv"
    csv.write_text("x,y,z,cp_x,cp_y,cp_z\n"
                   "1.0,0.4,1.0,0.05,0.05,0.05\n1.3,0.6,1.2,0.05,0.05,0.05\n"
                   "1.6,0.8,1.3,0.05,0.05,0.05\n")
    rc = main(["fly", "--plan", str(csv), "--json"])
    assert rc == 0 and _json(capsys)["completed"]


def test_fly_reports_a_bad_plan_line_and_exits_2(capsys, tmp_path) -> None:
    bad = tmp_path / "bad.txt"
    bad.write_text("1 2 3 0.01 0.01 0.01\n1 2 x 0.01 0.01 0.01\n")
    assert main(["fly", "--plan", str(bad)]) == 2
    err = capsys.readouterr().err
    assert f"{bad}:2:" in err and "Traceback" not in err


def test_fly_refuses_a_control_rate_below_10_hz(capsys) -> None:
    assert main(["fly", "--plan", str(DATA / "waypoints" / "raycasting.txt"),
                 "--rate-hz", "5"]) == 2
    assert "--rate-hz" in capsys.readouterr().err


def test_replay_log_prints_sub_millimetre_residuals_as_json(capsys) -> None:
    log = DATA / "logs" / "20180208193007.txt"
    assert main(["replay-log", str(log), "--json"]) == 0
    out = _json(capsys)
    assert out["worst_residual_m"] < 1e-4 and out["pushes"] == 1 and out["pops"] == 1


@pytest.mark.slow
def test_experiment_paper_completes_all_18_trials(capsys) -> None:
    rc = main(["experiment", "paper", "--json", "--plans", "lab",
               "--lab-dir", str(DATA / "waypoints")])
    out = _json(capsys)
    assert rc == 0
    assert len(out["trials"]) == 18
    for t in out["trials"]:
        assert {"set", "seed", "completed", "mean_cross_track_m", "max_cross_track_m",
                "contacts_formed", "contacts_relaxed"} <= set(t)
        assert t["completed"] is True
    assert [(t["contacts_formed"], t["contacts_relaxed"]) for t in out["trials"][::6]] == [
        (0, 0), (1, 1), (2, 0)]
    assert set(out["sets"]) == {"1", "2", "3"}
    assert len({t["seed"] for t in out["trials"] if t["set"] == 2}) == 6
    sets = out["sets"]
    # sag compensation must pay off on the far straight-tether set
    assert sets["1"]["mean_cross_track_m_sag"] < sets["1"]["mean_cross_track_m_paper"]


def test_experiment_paper_with_the_project_planners_flies_every_set(capsys) -> None:
    rc = main(["experiment", "paper", "--json", "--plans", "project", "--trials", "1"])
    out = _json(capsys)
    assert rc == 0 and out["plans"] == "project"
    assert [t["set"] for t in out["trials"]] == [1, 2, 3]
    assert all(t["completed"] for t in out["trials"])
    assert [(t["planned_contacts_formed"], t["planned_contacts_relaxed"])
            for t in out["trials"]] == [(0, 0), (1, 1), (2, 0)]
