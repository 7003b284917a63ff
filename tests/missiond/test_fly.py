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
    """On the lab's own plans, in the honest world. Those plans run up to the studio map's
    edges (relaxation.txt reaches y = 0.011 m, two-contact-points.txt x = 3.289 m of 3.3), and
    leaving the map counts as a collision: the paper's executor (waypoint targets, the 0.4 m
    acceptance radius) overshoots there on most contact trials, missiond's executor on at most
    one. Never an obstacle, never the tether through one."""
    rc = main(["experiment", "paper", "--json", "--plans", "lab",
               "--lab-dir", str(DATA / "waypoints")])
    out = _json(capsys)
    assert rc in (0, 1)
    assert len(out["trials"]) == 18
    incomplete = 0
    for t in out["trials"]:
        assert {"set", "seed", "completed", "mean_cross_track_m", "max_cross_track_m",
                "contacts_formed", "contacts_relaxed"} <= set(t)
        for v in t["variants"].values():
            assert v["max_tether_penetration_m"] <= 0.005
            assert v["completed"] or "left the map" in (v["collision"] or ""), v
        mine = t["variants"]["missiond"]
        incomplete += not mine["completed"]
        if t["set"] == 1:
            assert mine["completed"] and t["completed"]
    assert incomplete <= 1
    assert (rc == 0) == (incomplete == 0)
    out["trials"] = [t for t in out["trials"] if t["variants"]["missiond"]["completed"]]
    mine = {(t["set"], t["variants"]["missiond"]["contacts_formed"],
             t["variants"]["missiond"]["contacts_relaxed"]) for t in out["trials"]}
    assert mine == {(1, 0, 0), (2, 1, 1), (3, 2, 0)}
    assert set(out["sets"]) == {"1", "2", "3"}
    sets = out["sets"]
    assert sets["1"]["completed_paper"] == 6  # the straight-tether plan keeps off the walls
    # sag compensation must pay off on the far straight-tether set
    assert sets["1"]["mean_cross_track_m_sag"] < sets["1"]["mean_cross_track_m_paper"]
    assert all(sets[k]["mean_cross_track_m_missiond"] < sets[k]["paper_mean_cross_track_m"]
               for k in sets)


def test_experiment_paper_with_the_project_planners_flies_every_set(capsys) -> None:
    rc = main(["experiment", "paper", "--json", "--plans", "project", "--trials", "1"])
    out = _json(capsys)
    assert rc == 0 and out["plans"] == "project"
    assert [t["set"] for t in out["trials"]] == [1, 2, 3]
    assert all(t["completed"] for t in out["trials"])
    assert [(t["planned_contacts_formed"], t["planned_contacts_relaxed"])
            for t in out["trials"]] == [(0, 0), (1, 1), (2, 0)]
