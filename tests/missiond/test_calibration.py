"""The lab's executor as a control law, the lab's logs as flights to replay, and the fit of the
simulated Fotokite to them (``missiond.calibration``, ``missiond calibrate``,
``missiond replay-log --simulate``)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from hal.types import TetherReading
from missiond import calibration
from missiond.cli import main
from missiond.executor.config import lab_executor_config
from missiond.executor.core import ExecutorCore
from missiond.lablog import parse_lab_log
from planners.errors import InputError
from planners.kinematics import tether_from_cartesian
from planners.plan import Plan

LOGS = Path(__file__).resolve().parents[1] / "data" / "fotokite-iros2018" / "logs"
SHORT = ("20180208192547.txt", "20180208200116.txt")  # the two shortest flights


def _reading(p: tuple[float, float, float], t: float) -> TetherReading:
    length, el, az = tether_from_cartesian(p, (0.0, 0.0, 0.0), 0.0)
    return TetherReading(t, float(length), float(el), float(az))


def test_the_lab_control_law_is_bang_bang_on_length_and_clamped_p_on_the_angles() -> None:
    reel = (0.0, 0.0, 0.0)
    far = Plan(np.array([[2.0, 0.0, 2.0], [3.0, 1.0, 2.5]]), ((reel,),) * 2, (1,))
    core = ExecutorCore(far, lab_executor_config())
    here = (1.0, 0.3, 1.0)
    cmd = core.update(_reading(here, 0.1), 0.1)
    target = tether_from_cartesian(far.waypoints_m[0], reel, 0.0)
    now = tether_from_cartesian(here, reel, 0.0)
    assert cmd.rates.length_rate_m_s == pytest.approx(3.3)  # full reel speed, by the sign
    e_el = float(target[1] - now[1])
    e_az = float(target[2] - now[2])
    assert cmd.rates.elevation_rate_rad_s == pytest.approx(max(-0.25, min(0.25, 0.25 * e_el)))
    assert cmd.rates.azimuth_rate_rad_s == pytest.approx(max(-0.2, min(0.2, 0.2 * e_az)))
    # past the target on length: full speed back
    beyond = (3.0, 0.0, 3.0)
    cmd = core.update(_reading(beyond, 0.2), 0.2)
    assert cmd.rates.length_rate_m_s == pytest.approx(-3.3)


def test_the_lab_executor_skips_waypoints_below_half_a_radian_of_elevation() -> None:
    reel = (0.0, 0.0, 0.0)
    wps = np.array([[1.0, 0.0, 1.0], [2.0, 0.0, 0.5], [1.0, 0.5, 1.2]])  # the middle is low
    plan = Plan(wps, ((reel,),) * 3, (2,))
    core = ExecutorCore(plan, lab_executor_config())
    core.update(_reading((1.0, 0.0, 1.0), 0.1), 0.1)  # on waypoint 0: on to 1, skipped, 2
    assert core.index == 2 and core.skipped == 1
    assert [i for i, _ in core.reached] == [0]


def _fresh_rows(name: str) -> list[list[str]]:
    """The log's rows from where its flight is judged, recomputed from the raw columns: rows
    with a length (column 11), from the first whose angles (12, 13) changed after that."""
    cells = [ln.split() for ln in (LOGS / name).read_text().splitlines() if ln.split()]
    fresh = [c for c in cells if float(c[10]) > 0.0]
    start = next(i for i in range(1, len(fresh)) if fresh[i][11:13] != fresh[i - 1][11:13])
    return fresh[start:]


def _distinct_targets(rows: list[list[str]]) -> list[tuple[float, ...]]:
    targets: list[tuple[float, ...]] = []
    for c in rows:
        t = tuple(float(v) for v in c[1:4])
        if not targets or targets[-1] != t:
            targets.append(t)
    return targets


def _stamp_span_s(rows: list[list[str]]) -> float:
    import datetime

    stamps = [datetime.datetime.strptime(c[0], "%Y%m%d%H%M%S") for c in rows]
    return (stamps[-1] - stamps[0]).total_seconds()


def test_no_log_row_changes_the_length_and_the_angles_at_once() -> None:
    # what LabLink rests on: the 2018 link sent the length and the angles as separate messages
    for log in sorted(LOGS.glob("*.txt")):
        rows = [r for r in parse_lab_log(log.read_text()) if r.tether_lab[0] > 0.0]
        pairs = list(zip(rows[:-1], rows[1:], strict=True))
        length = sum(1 for a, b in pairs if a.tether_lab[0] != b.tether_lab[0])
        angles = sum(1 for a, b in pairs if a.tether_lab[1:] != b.tether_lab[1:])
        both = sum(1 for a, b in pairs
                   if a.tether_lab[0] != b.tether_lab[0] and a.tether_lab[1:] != b.tether_lab[1:])
        assert both == 0, log.name
        seconds = len({r.stamp for r in rows})
        assert 0.5 * seconds < angles <= 1.1 * seconds, log.name  # about once a second
        assert length <= 1.1 * seconds, log.name


def test_the_lab_link_passes_on_the_length_and_the_angles_by_turns() -> None:
    link = calibration.LabLink()
    out = [link.receive(TetherReading(0.5 * k, 1.0 + k, 0.1 * k, -0.1 * k)) for k in range(5)]
    assert (out[0].tether_length_m, out[0].elevation_rad) == (1.0, 0.0)  # the first: both
    assert out[1].tether_length_m == 2.0 and out[1].elevation_rad == 0.0  # length only
    assert out[2].tether_length_m == 2.0 and out[2].elevation_rad == pytest.approx(0.2)
    assert out[3].tether_length_m == 4.0 and out[3].azimuth_rad == pytest.approx(-0.2)
    assert [r.t_s for r in out] == [0.0, 0.5, 1.0, 1.5, 2.0]


def test_a_completed_log_becomes_its_own_target_plan_and_metrics() -> None:
    name = "20180208191449.txt"
    flight = calibration.log_flight(parse_lab_log((LOGS / name).read_text()), name=name)
    rows = _fresh_rows(name)
    assert len(flight.plan.waypoints_m) == len(_distinct_targets(rows))
    est = np.asarray([[float(v) for v in c[4:7]] for c in rows])
    path = float(np.sum(np.linalg.norm(np.diff(est, axis=0), axis=1)))
    assert flight.logged.estimate_path_m == pytest.approx(path)  # a rotation keeps lengths
    assert flight.logged.duration_s == pytest.approx(_stamp_span_s(rows), abs=1.0)  # 1 s stamps
    assert flight.logged.completed and flight.tail_s == 0.0
    assert flight.acceptance_radius_m == pytest.approx(0.4)


def test_a_stopped_log_is_judged_as_the_flight_of_the_targets_it_reached() -> None:
    name = "20180208192547.txt"  # the operator stopped it after 29 s
    flight = calibration.log_flight(parse_lab_log((LOGS / name).read_text()), name=name)
    rows = _fresh_rows(name)
    targets = _distinct_targets(rows)
    assert len(flight.plan.waypoints_m) == len(targets) - 1  # the last was never reached
    last = next(i for i, c in enumerate(rows) if tuple(float(v) for v in c[1:4]) == targets[-1])
    judged = rows[:last + 1]
    est = np.asarray([[float(v) for v in c[4:7]] for c in judged])
    path = float(np.sum(np.linalg.norm(np.diff(est, axis=0), axis=1)))
    assert flight.logged.estimate_path_m == pytest.approx(path)
    assert flight.logged.duration_s + flight.tail_s == pytest.approx(_stamp_span_s(rows), abs=1.0)
    assert flight.tail_s > 1.0


def test_replay_log_simulate_compares_the_log_with_the_calibrated_world(capsys) -> None:
    log = str(LOGS / SHORT[0])
    assert main(["replay-log", log, "--simulate", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    fields = {"duration_s", "estimate_path_m", "waypoint_time_mean_s", "waypoint_time_p95_s"}
    assert fields <= set(out["logged"]) and fields <= set(out["simulated"])
    assert all(math.isfinite(out["simulated"][k]) and out["simulated"][k] >= 0 for k in fields)
    assert out["params"].endswith("sim-fotokite.yaml")
    # the logged side is the log's own figures; the errors are the two sides' ratio
    flight = calibration.read_log_flights([log])[0]
    assert out["logged"]["duration_s"] == pytest.approx(flight.logged.duration_s, abs=1e-3)
    assert out["logged"]["estimate_path_m"] == pytest.approx(flight.logged.estimate_path_m,
                                                             abs=1e-3)
    assert out["duration_error"] == pytest.approx(
        out["simulated"]["duration_s"] / out["logged"]["duration_s"] - 1.0, abs=1e-3)
    assert out["path_error"] == pytest.approx(
        out["simulated"]["estimate_path_m"] / out["logged"]["estimate_path_m"] - 1.0, abs=1e-3)
    # deterministic: the same log and parameters fly the same
    assert main(["replay-log", log, "--simulate", "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["simulated"] == out["simulated"]


def test_calibrate_writes_parameters_no_worse_than_where_it_started(tmp_path: Path,
                                                                     capsys) -> None:
    out = tmp_path / "params.yaml"
    logs = [str(LOGS / n) for n in SHORT]
    assert main(["calibrate", *logs, "-o", str(out), "--max-evals", "4", "--folds", "1",
                 "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    params = calibration.load_params(out.read_text(), source=str(out))
    assert set(calibration.FIT_PARAMETERS) <= set(params)
    assert params["sensor_rate_hz"] == calibration.LOG_SENSING["sensor_rate_hz"]
    for name, (_, lo, hi) in calibration.FIT_PARAMETERS.items():
        assert lo <= params[name] <= hi
    # the start is one of the flights evaluated: the best can only be as good or better
    flights = [calibration.log_flight(parse_lab_log(Path(p).read_text()), name=Path(p).stem)
               for p in logs]
    start = {k: v[0] for k, v in calibration.FIT_PARAMETERS.items()}
    at_start = sum(calibration.distance(f.logged, calibration.replay(f, start)) for f in flights)
    assert report["objective"] <= at_start + 1e-9
    assert "provenance" in out.read_text() and "0256bf67" in out.read_text()


def test_a_bad_parameters_file_is_one_line_naming_the_field(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"p\.yaml:2: vehicle\.warp_drive: not a numeric"):
        calibration.load_params("vehicle:\n  warp_drive: 3\nsensing: {}\n", source="p.yaml")
    with pytest.raises(InputError, match=r"vehicle\.reel_speed_max_m_s: expected a number"):
        calibration.load_params("vehicle: {reel_speed_max_m_s: fast}\nsensing: {}\n",
                                source="p.yaml")


SHIPPED = Path(__file__).resolve().parents[2] / "configs" / "sim-fotokite.yaml"
DURATION_BOUND = 0.15  # issue 18: simulated duration within 15 % of the logged one
PATH_BOUND = 0.20      # and the estimate's path length within 20 %


def _within_bounds(r: dict) -> bool:
    return abs(r["duration_error"]) <= DURATION_BOUND and abs(r["path_error"]) <= PATH_BOUND


def test_the_fit_lowers_its_distance_from_perturbed_starts() -> None:
    # the shortest flight, one seed a replay: a fit small enough for the suite
    flights = [calibration.log_flight(parse_lab_log((LOGS / n).read_text()), name=n)
               for n in SHORT[:1]]
    for factor in (2.5, 0.5):  # every parameter scaled up, then down, within its bounds
        start = {k: min(hi, max(lo, v * factor))
                 for k, (v, lo, hi) in calibration.FIT_PARAMETERS.items()}
        at_start = sum(calibration.distance(f.logged, calibration.replay(f, start, seeds=1))
                       for f in flights)
        res = calibration.fit(flights, max_evals=16, start=start, seeds=1)
        assert res.evaluations <= 16
        assert res.objective < 0.9 * at_start, (factor, at_start, res.objective)
        assert res.params != start
        assert res.objective == pytest.approx(sum(res.per_log.values()))


# Where the shipped calibration misses issue 18's bounds (docs/lab-executor.md says why); every
# other log must stay within them, so a worse vehicle fails here.
KNOWN_MISSES_FIT = {"20180208190140", "20180208193007", "20180208193507"}
KNOWN_MISSES_HELD_OUT = {"20180208190140", "20180208200116"}


@pytest.mark.slow
def test_the_shipped_parameters_replay_the_bundled_logs_within_the_bounds() -> None:
    import yaml

    doc = yaml.safe_load(SHIPPED.read_text())
    params = calibration.load_params(SHIPPED.read_text(), source=str(SHIPPED))
    logs = sorted(LOGS.glob("*.txt"))
    flights = calibration.read_log_flights([str(p) for p in logs])
    misses = set()
    for f in flights:
        r = calibration.compare(f, params)
        assert r["simulated"] == doc["fit"][f.name]["simulated"], f.name  # as recorded
        if not _within_bounds(r):
            misses.add(f.name)
    assert misses <= KNOWN_MISSES_FIT, misses - KNOWN_MISSES_FIT


@pytest.mark.slow
def test_every_log_is_held_out_once_and_replays_as_recorded() -> None:
    import yaml

    doc = yaml.safe_load(SHIPPED.read_text())
    names = {p.stem for p in LOGS.glob("*.txt")}
    assert set(doc["held_out"]) == names
    misses = set()
    for name, rec in doc["held_out"].items():
        assert name not in rec["fitted_on"]
        flight = calibration.read_log_flights([str(LOGS / f"{name}.txt")])[0]
        r = calibration.compare(flight, rec["params"])
        assert r["simulated"] == rec["simulated"], name  # the file's figures reproduce
        if not _within_bounds(r):
            misses.add(name)
    assert misses <= KNOWN_MISSES_HELD_OUT, misses - KNOWN_MISSES_HELD_OUT


def test_experiment_paper_takes_a_calibrations_vehicle_and_names_a_bad_field(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "v.yaml"
    bad.write_text("vehicle:\n  reel_speed_max_m_s: fast\n")
    assert main(["experiment", "paper", "--vehicle", str(bad), "--trials", "1"]) == 2
    err = capsys.readouterr().err
    assert "v.yaml:2: vehicle.reel_speed_max_m_s: expected a number" in err


def test_the_folds_deal_the_flights_of_one_plan_apart() -> None:
    """The lab flew some plans more than once (and stopped some flights early: a prefix of
    the plan's targets); a held-out fold then still has another flight of its plan fitted."""
    logs = sorted(LOGS.glob("*.txt"))
    flights = calibration.read_log_flights([str(p) for p in logs])
    groups = calibration.plan_groups(flights)
    names = [[flights[i].name for i in g] for g in groups]
    assert ["20180208184356", "20180208190140", "20180208191449"] in names
    assert ["20180208192547", "20180208193507"] in names
    assert sorted(i for g in groups for i in g) == list(range(len(flights)))
    fold = calibration.deal_folds(flights, 2)
    for g in groups:
        if len(g) > 1:
            assert len({fold[i] for i in g}) == 2, [flights[i].name for i in g]
    assert abs(fold.count(0) - fold.count(1)) <= 1
