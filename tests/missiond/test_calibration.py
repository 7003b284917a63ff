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


def test_a_log_becomes_its_own_target_plan_and_metrics() -> None:
    text = (LOGS / "20180208192547.txt").read_text()
    rows = parse_lab_log(text, source="log")
    flight = calibration.log_flight(rows, name="192547")
    # recomputed here from the raw columns: distinct consecutive targets, the estimate's path
    cells = [ln.split() for ln in text.splitlines() if ln.split()]
    fresh = [c for c in cells if float(c[10]) > 0.0]
    targets = []
    for c in fresh:
        t = tuple(float(v) for v in c[1:4])
        if not targets or targets[-1] != t:
            targets.append(t)
    assert len(flight.plan.waypoints_m) == len(targets)
    est = np.asarray([[float(v) for v in c[4:7]] for c in fresh])
    path = float(np.sum(np.linalg.norm(np.diff(est, axis=0), axis=1)))
    assert flight.logged.estimate_path_m == pytest.approx(path)  # a rotation keeps lengths
    import datetime

    stamps = [datetime.datetime.strptime(c[0], "%Y%m%d%H%M%S") for c in fresh]
    span_s = (stamps[-1] - stamps[0]).total_seconds()
    assert flight.logged.duration_s == pytest.approx(span_s, abs=1.0)  # 1 s stamps
    assert flight.logged.completed is False  # the operator stopped it
    assert flight.acceptance_radius_m == pytest.approx(0.4)


def test_replay_log_simulate_compares_the_log_with_the_calibrated_world(capsys) -> None:
    log = str(LOGS / SHORT[0])
    assert main(["replay-log", log, "--simulate", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    fields = {"duration_s", "estimate_path_m", "waypoint_time_mean_s", "waypoint_time_p95_s"}
    assert fields <= set(out["logged"]) and fields <= set(out["simulated"])
    assert all(math.isfinite(out["simulated"][k]) and out["simulated"][k] >= 0 for k in fields)
    assert out["params"].endswith("sim-fotokite.yaml")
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
