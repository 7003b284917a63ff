"""The simulated Fotokite fitted to the lab's real flights (``tests/data/fotokite-iros2018/logs``).

A log holds, one row per telemetry message and per target taken up, the target the lab's
executor flew to, its position estimate, the tether reading and the top contact.
``log_flight`` turns the log's own target sequence and contact column into a plan;
``replay`` flies it with the lab's executor (``missiond.executor.config.lab_executor_config``)
in the simulated studio with given vehicle parameters, so that a simulated and a logged
flight differ only in the vehicle. ``fit`` tunes
the parameters the logs identify to minimise the stated distance

    sum over logs of  ((sim - log) / log)^2  of the duration and of the estimate's path length
                    + 0.25 ((sim - log) / max(log, 0.5 s))^2  of the p95 time per waypoint

(Nelder-Mead on the logarithms of the parameters, bounded). A log the operator stopped before
its last target is judged as a flight of the targets it reached, up to the row that took up
the next (``log_flight``).

Measured directly from the logs rather than fitted (``LOG_SENSING``, ``LabLink``): the length
and the angles arrive as separate messages, each about once a second and half a second apart
(no log row ever changes both), so the estimate moves twice a second, one part at a time;
angles in 0.01 rad steps; 0.00406 m per encoder count (the 2018 build's scale; a later build
of the lab recalibrated it to 0.00285 m, so the logs' lengths may read 1.42x long: the fit is
in the logs' units).

Both sides are judged alike: a replay writes the rows the lab's logger would have (one per
message and one per target taken up, stamped to the whole second) and both row lists go
through ``rows_metrics``. No I/O here: the commands read the logs and write the file.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from hal.sim.scenes import LAB_STUDIO_REEL_M, LAB_STUDIO_SHAFT
from hal.sim.world import SimConfig, SimWorld
from hal.types import TetherReading
from missiond.executor.config import lab_executor_config
from missiond.executor.core import ExecutorCore
from missiond.executor.loop import Steering
from missiond.executor.runlog import plan_from_top_contacts
from missiond.executor.simulated import WorldControls
from missiond.lablog import LogRow, read_lab_logs
from planners.errors import InputError
from planners.kinematics import world_from_lab
from planners.plan import Plan

# What the logs show of the 2018 vehicle's sensing (not fitted). The world samples twice a
# second; ``LabLink`` passes on the length of one sample and the angles of the next.
LOG_SENSING: dict[str, float] = {
    "sensor_rate_hz": 2.0,
    "angle_quantum_rad": 0.01,
    "encoder_tick_m": 0.00406,
}
# The fitted parameters, their starting values and bounds.
FIT_PARAMETERS: dict[str, tuple[float, float, float]] = {
    "reel_speed_max_m_s": (0.15, 0.03, 0.6),
    "response_time_s": (0.8, 0.05, 5.0),
    "wobble_std_m": (0.06, 0.005, 0.5),
    "wobble_time_s": (1.5, 0.2, 10.0),
    "sensor_delay_s": (0.4, 0.0, 2.0),
    "angle_noise_rad": (0.01, 0.001, 0.05),
}
WAYPOINT_WEIGHT = 0.25
REPLAY_SEEDS = 3  # simulated flights per replay, averaged (``replay``)
# The fitted world's other settings: the studio's shaft is the only obstacle; the map's bounds
# are not walls for a replay. The body is small: the logged estimates pass within 0.18 m
# (190140) and even inside (192547) the shaft as modelled and those flights went on, so a
# replay that ended at a 0.15 m body's touch (193007's did, at 16 s of 77) would judge the
# model of the shaft, not the vehicle.
REPLAY_BASE = SimConfig(tether_origin_m=tuple(float(v) for v in world_from_lab(LAB_STUDIO_REEL_M)),  # type: ignore[arg-type]
                        vehicle_radius_m=0.05, reel_length_m=12.0,
                        **LOG_SENSING)  # type: ignore[arg-type]


@dataclass(frozen=True, slots=True)
class FlightMetrics:
    """What a flight log says of a flight (one sample per sensor reading)."""

    duration_s: float
    estimate_path_m: float
    waypoint_time_mean_s: float
    waypoint_time_p95_s: float
    mean_distance_to_target_m: float
    waypoints: int
    completed: bool

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            out[f.name] = round(v, 4) if isinstance(v, float) else v
        return out


@dataclass(frozen=True, slots=True)
class LogFlight:
    """A log reduced to what a replay needs and what it is judged by."""

    name: str
    plan: Plan
    start_m: tuple[float, float, float]
    acceptance_radius_m: float
    logged: FlightMetrics
    start_phase_s: float = 0.0  # where in its one-second stamp the first row fell
    tail_s: float = 0.0  # of a stopped log, the time after its last target: not judged


def row_times_s(rows: Sequence[LogRow]) -> np.ndarray:
    """Seconds since the first row of a log (``spread_times_s`` of its stamps)."""
    return spread_times_s([_stamp_s(r.stamp) for r in rows])


def spread_times_s(stamps_s: Sequence[float]) -> np.ndarray:
    """Seconds since the first row; rows sharing a one-second stamp are spread evenly over it
    (the logs' stamps have a resolution of one second)."""
    secs = np.asarray(stamps_s, dtype=np.float64)
    out = np.empty(len(secs))
    i = 0
    while i < len(secs):
        j = i
        while j < len(secs) and secs[j] == secs[i]:
            j += 1
        out[i:j] = secs[i] + np.arange(j - i) / (j - i)
        i = j
    return out - out[0]


def _stamp_s(stamp: int) -> float:
    s = f"{stamp:014d}"
    hh, mm, ss = int(s[8:10]), int(s[10:12]), int(s[12:14])
    return float(hh * 3600 + mm * 60 + ss)


def metrics_of(times_s: np.ndarray, estimates_m: np.ndarray, target_starts_s: Sequence[float],
               distances_m: np.ndarray, completed: bool) -> FlightMetrics:
    """Duration, the estimate's path length (one sample per reading), time per waypoint (mean,
    p95: from the time a target became current to the next one's) and the mean distance to the
    current target."""
    path = float(np.sum(np.linalg.norm(np.diff(estimates_m, axis=0), axis=1))) if len(
        estimates_m) > 1 else 0.0
    starts = np.asarray([*target_starts_s, times_s[-1]], dtype=np.float64)
    per = np.diff(starts) if len(starts) > 1 else np.zeros(1)
    return FlightMetrics(
        duration_s=float(times_s[-1] - times_s[0]),
        estimate_path_m=path,
        waypoint_time_mean_s=float(np.mean(per)),
        waypoint_time_p95_s=float(np.percentile(per, 95)),
        mean_distance_to_target_m=float(np.mean(distances_m)) if len(distances_m) else math.nan,
        waypoints=len(target_starts_s),
        completed=completed,
    )


def rows_metrics(stamps_s: Sequence[float], estimates_m: np.ndarray, targets: Sequence[int],
                 distances_m: np.ndarray, completed: bool) -> FlightMetrics:
    """``metrics_of`` a list of logger rows (whole-second stamps, the estimate, the index of
    the row's target, its distance): the same for a log and for a replay."""
    times = spread_times_s(stamps_s)
    starts = [float(times[0])] + [float(times[i]) for i in range(1, len(targets))
                                  if targets[i] != targets[i - 1]]
    return metrics_of(times, estimates_m, starts, distances_m, completed)


def flight_start(readings: Sequence[LogRow]) -> int:
    """Where a log's flight is judged from: the first row whose angles arrived after its first
    length (the angles before it may be the vehicle's on its pad: 184356's read an elevation of
    -0.62 rad and put the first estimate 1.3 m from the next)."""
    for i in range(1, len(readings)):
        if readings[i].tether_lab[1:] != readings[i - 1].tether_lab[1:]:
            return i
    return 0


def log_flight(rows: Sequence[LogRow], *, name: str = "log") -> LogFlight:
    """The log's own target sequence and contact column as a plan (world frame), from
    ``flight_start`` on, where it started, and its metrics. A log completed when its last row
    is flagged reached; one that did not (the operator stopped it) is judged up to the row
    that took up its last target, as a flight of the targets it reached: what came after (a
    stall above a target too low to reach, a tether caught on the shaft the executor did not
    know of) says nothing a replay of those targets could reproduce (``tail_s``)."""
    readings = [r for r in rows if r.tether_lab[0] > 0.0]  # the first rows precede telemetry
    readings = readings[flight_start(readings):]
    if len(readings) < 2:
        raise ValueError(f"{name}: fewer than two rows with a tether reading")
    targets: list[tuple[float, float, float]] = []
    tops: list[tuple[float, float, float]] = []
    index: list[int] = []
    for r in readings:
        if not targets or r.target_lab != targets[-1]:
            targets.append(r.target_lab)
            tops.append(r.contact_lab)
        index.append(len(targets) - 1)
    tail_s = 0.0
    if not readings[-1].reached:
        if len(targets) < 2:
            raise ValueError(f"{name}: stopped before reaching its first target")
        last = index.index(len(targets) - 1)  # the row that took up the last target
        times = row_times_s(readings)
        tail_s = float(times[-1] - times[last])
        readings, index = readings[:last + 1], index[:last + 1]
        index[-1] -= 1  # that row reached the one before: the judged flight ends there
        targets, tops = targets[:-1], tops[:-1]
    reel = tuple(float(v) for v in world_from_lab(LAB_STUDIO_REEL_M))
    wps = np.asarray([world_from_lab(t) for t in targets], dtype=np.float64)
    top_w = np.asarray([world_from_lab(c) for c in tops], dtype=np.float64)
    plan = plan_from_top_contacts(wps, top_w, reel)  # type: ignore[arg-type]
    est = np.asarray([world_from_lab(r.position_lab) for r in readings], dtype=np.float64)
    stamps = [_stamp_s(r.stamp) for r in readings]
    logged = rows_metrics(stamps, est, index, np.asarray([r.distance_m for r in readings]),
                          completed=True)
    # where in its second the flight started: messages come twice a second, so a first
    # second with one message started half-way through it
    messages = 1 + sum(1 for a, b in zip(readings, readings[1:], strict=False)
                       if b.stamp == readings[0].stamp and b.tether_lab != a.tether_lab)
    start = tuple(float(v) for v in est[0])
    return LogFlight(name=name, plan=plan, start_m=start,  # type: ignore[arg-type]
                     acceptance_radius_m=readings[0].acceptance_m, logged=logged,
                     start_phase_s=0.5 * max(0, 2 - messages), tail_s=tail_s)


def read_log_flights(paths: list[str]) -> list[LogFlight]:
    """The logs as replays, named by file stem; unreadable or malformed logs are
    ``InputError``."""
    out = []
    for p, rows in read_lab_logs(paths):
        try:
            out.append(log_flight(rows, name=Path(p).stem))
        except ValueError as exc:
            raise InputError(f"{p}: {exc}") from None
    return out


def sim_config(params: dict[str, float], base: SimConfig = REPLAY_BASE) -> SimConfig:
    """``base`` (by default the replay world's settings) with ``params`` (numeric SimConfig
    fields, as ``load_params`` checks them) applied."""
    return replace(base, **params)  # type: ignore[arg-type]


class LabLink:
    """The 2018 telemetry as the executor saw it: the world's samples (``sensor_rate_hz`` 2)
    alternate between carrying the length and carrying the angles; the other part stays at
    its last value. The first reading carries both (the executor waited for both)."""

    def __init__(self) -> None:
        self.last: TetherReading | None = None
        self.messages = 0

    def receive(self, sample: TetherReading) -> TetherReading:
        last = self.last
        if last is None:
            out = sample
        elif self.messages % 2 == 1:  # a length message
            out = replace(last, t_s=sample.t_s, tether_length_m=sample.tether_length_m,
                          health=sample.health)
        else:  # an angles message
            out = replace(sample, tether_length_m=last.tether_length_m)
        self.messages += 1
        self.last = out
        return out


def replay(flight: LogFlight, params: dict[str, float], *, seed: int = 0,
           seeds: int = REPLAY_SEEDS) -> FlightMetrics:
    """The mean metrics of ``seeds`` replays (``replay_once``, seeds ``seed`` on): one
    simulated flight of a log's targets varies by 6-10 % in duration and estimate path from
    seed to seed, as much as the lab's own flights of one plan did, so one replay against one
    log would judge chance as much as the parameters."""
    runs = [replay_once(flight, params, seed=seed + k) for k in range(max(1, seeds))]
    if len(runs) == 1:
        return runs[0]

    def mean(name: str) -> float:
        return float(np.mean([getattr(m, name) for m in runs]))

    return FlightMetrics(
        duration_s=mean("duration_s"), estimate_path_m=mean("estimate_path_m"),
        waypoint_time_mean_s=mean("waypoint_time_mean_s"),
        waypoint_time_p95_s=mean("waypoint_time_p95_s"),
        mean_distance_to_target_m=mean("mean_distance_to_target_m"),
        waypoints=round(mean("waypoints")), completed=all(m.completed for m in runs))


def replay_once(flight: LogFlight, params: dict[str, float], *, seed: int = 0) -> FlightMetrics:
    """Fly the log's targets with the lab's executor in the world ``params`` describe, the
    telemetry through ``LabLink``, until it reaches the last (or collides, or flies five times
    as long as the log); judged by the rows the lab's logger would have written."""
    cfg = replace(sim_config(params), start_m=flight.start_m)
    world = SimWorld(None, config=cfg, seed=seed, boxes=(LAB_STUDIO_SHAFT,))
    core = ExecutorCore(flight.plan, lab_executor_config(
        acceptance_radius_m=flight.acceptance_radius_m,
        final_acceptance_radius_m=flight.acceptance_radius_m))
    return asyncio.run(_replay(world, core, flight))


async def _replay(world: SimWorld, core: ExecutorCore, flight: LogFlight) -> FlightMetrics:
    logged = flight.logged
    steering = Steering(WorldControls(world), core)
    link = LabLink()
    dt = 1.0 / core.config.control_rate_hz
    limit = max(600.0, 5.0 * logged.duration_s)
    latest: TetherReading | None = None
    # the executor waits for its first reading, as the lab's did: time runs from there
    while latest is None:
        fresh = world.step(dt)
        latest = link.receive(fresh[-1]) if fresh else None
    t0 = world.t_s
    stamps: list[float] = []
    est: list[np.ndarray] = []
    targets: list[int] = []
    dist: list[float] = []
    new_message = True
    while not world.collided and not core.done and world.t_s - t0 <= limit:
        before = core.index
        await steering.step(latest, world.t_s)
        if new_message:  # the logger's rows: the message's, then one per target taken up
            stamp = math.floor(world.t_s - t0 + flight.start_phase_s)
            p_now = core.estimate_m.copy()
            for i in range(before, core.index + 1):
                stamps.append(stamp)
                est.append(p_now)
                targets.append(i)
                dist.append(float(np.linalg.norm(p_now - core.waypoints[i])))
        new_message = False
        for sample in world.step(dt):
            latest = link.receive(sample)
            new_message = True
    if len(stamps) < 2:
        stamps, est, targets, dist = [0.0, 0.0], [core.estimate_m] * 2, [0, 0], [0.0, 0.0]
    return rows_metrics(stamps, np.asarray(est), targets, np.asarray(dist),
                        completed=core.state.value == "completed")


def compare(flight: LogFlight, params: dict[str, float]) -> dict[str, Any]:
    """Logged and simulated metrics of one log, and the relative errors the targets judge."""
    sim = replay(flight, params)
    log = flight.logged
    return {
        "logged": log.to_dict(),
        "simulated": sim.to_dict(),
        "duration_error": round(sim.duration_s / log.duration_s - 1.0, 4),
        "path_error": round(sim.estimate_path_m / log.estimate_path_m - 1.0, 4),
        "logged_tail_s": round(flight.tail_s, 2),
    }


def distance(logged: FlightMetrics, simulated: FlightMetrics) -> float:
    """The fit's distance for one log (module docstring)."""
    d = ((simulated.duration_s - logged.duration_s) / max(logged.duration_s, 1.0)) ** 2
    d += ((simulated.estimate_path_m - logged.estimate_path_m)
          / max(logged.estimate_path_m, 0.1)) ** 2
    d += WAYPOINT_WEIGHT * ((simulated.waypoint_time_p95_s - logged.waypoint_time_p95_s)
                            / max(logged.waypoint_time_p95_s, 0.5)) ** 2
    return d


@dataclass(frozen=True, slots=True)
class FitResult:
    params: dict[str, float]
    objective: float
    evaluations: int
    per_log: dict[str, float]


def fit(flights: Sequence[LogFlight], *, max_evals: int = 60,
        start: dict[str, float] | None = None, seed: int = 0,
        seeds: int = REPLAY_SEEDS) -> FitResult:
    """Nelder-Mead on the log of each ``FIT_PARAMETERS`` entry (clipped to its bounds), each
    log replayed with ``seeds`` seeds from ``seed`` (the same ones at every point: the
    distance changes with the parameters only)."""
    from scipy.optimize import minimize

    names = list(FIT_PARAMETERS)
    lo = np.asarray([FIT_PARAMETERS[n][1] for n in names])
    hi = np.asarray([FIT_PARAMETERS[n][2] for n in names])
    x0_lin = np.asarray([(start or {}).get(n, FIT_PARAMETERS[n][0]) for n in names])
    # sensor_delay_s may be 0: fit log(delay + 0.05)
    shift = np.asarray([0.05 if n == "sensor_delay_s" else 0.0 for n in names])
    cache: dict[tuple[float, ...], tuple[float, dict[str, float]]] = {}

    def params_of(x: np.ndarray) -> dict[str, float]:
        lin = np.clip(np.exp(x) - shift, lo, hi)
        return {n: float(v) for n, v in zip(names, lin, strict=True)}

    def objective(x: np.ndarray) -> float:
        key = tuple(np.round(x, 6))
        if key not in cache:
            p = params_of(x)
            per = {f.name: distance(f.logged, replay(f, p, seed=seed, seeds=seeds))
                   for f in flights}
            cache[key] = (sum(per.values()), per)
        return cache[key][0]

    x0 = np.log(x0_lin + shift)
    minimize(objective, x0, method="Nelder-Mead",
             options={"maxfev": max_evals, "xatol": 1e-3, "fatol": 1e-4,
                      "initial_simplex": _simplex(x0)})
    # the best point evaluated (Nelder-Mead's last simplex need not hold it)
    best_x, (best_value, per_log) = min(cache.items(), key=lambda kv: kv[1][0])
    return FitResult(params=params_of(np.asarray(best_x)), objective=best_value,
                     evaluations=len(cache), per_log=per_log)


def _simplex(x0: np.ndarray) -> np.ndarray:
    """A simplex spanning about a factor 2 in each parameter."""
    pts = [x0]
    for i in range(len(x0)):
        p = x0.copy()
        p[i] += math.log(2.0)
        pts.append(p)
    return np.asarray(pts)


# Logs whose first this many targets agree were flown from one plan (the lab flew some plans
# several times, and stopped some flights early: their targets are a prefix of the plan's).
SAME_PLAN_TARGETS = 50


def plan_groups(flights: Sequence[LogFlight]) -> list[list[int]]:
    """Indices of the logs flown from one plan, in the order given; a group per plan. A log
    of fewer than ``SAME_PLAN_TARGETS`` targets is a group of its own (its few targets do not
    say which plan it flew), so the grouping does not depend on the order of the logs."""
    groups: list[list[int]] = []
    n = SAME_PLAN_TARGETS
    for i, f in enumerate(flights):
        w = np.asarray(f.plan.waypoints_m)
        for g in groups:
            v = np.asarray(flights[g[0]].plan.waypoints_m)
            if len(w) >= n and len(v) >= n and np.all(np.abs(w[:n] - v[:n]) <= 1e-6):
                g.append(i)
                break
        else:
            groups.append([i])
    return groups


def deal_folds(flights: Sequence[LogFlight], folds: int) -> list[int]:
    """The fold of each log: the logs dealt in turn, plan by plan, so that the flights of one
    plan fall into different folds and each is judged by parameters fitted on another
    flight of its plan where there is one."""
    out = [0] * len(flights)
    turn = 0
    for group in plan_groups(flights):
        for i in group:
            out[i] = turn % folds
            turn += 1
    return out


# ---------------------------------------------------------------- the parameters file

PARAMS_VERSION = 1


def params_yaml(result: FitResult, *, logs: Sequence[str], held_out: dict[str, Any],
                fitted_on: dict[str, Any], date: str, command: str = "",
                folds: int = 1) -> str:
    """The parameters file ``missiond calibrate`` writes: the fitted vehicle, the sensing the
    logs show, and where both came from (with each log's errors fitted and held out, first
    in one line each so that a reader sees them without the details below)."""
    import yaml

    def errors(table: dict[str, Any]) -> dict[str, str]:
        return {name: f"duration {r['duration_error']:+.1%}, estimate path "
                      f"{r['path_error']:+.1%}" for name, r in table.items()}

    doc = {
        "version": PARAMS_VERSION,
        "provenance": {
            "what": "simulated Fotokite Pro fitted to the lab's flights by missiond calibrate",
            "logs": [str(p) for p in logs],
            "executor": "the lab's (oredions/Fotokite at 0256bf67, Fotokite.cpp goToWaypoint), "
                        "missiond.executor.lab_executor_config",
            "distance": "sum over logs of the squared relative errors of duration and estimate "
                        f"path length, plus {WAYPOINT_WEIGHT} x that of the p95 time per waypoint",
            "units": "the logs' (0.00406 m per encoder count, the 2018 build's scale)",
            "telemetry": "the world samples at sensing.sensor_rate_hz; the replay "
                         "(missiond.calibration.LabLink) passes the length of one sample and "
                         "the angles of the next, as the 2018 link sent them; hal.sim.world "
                         "alone delivers both in every sample",
            "held_out_protocol": f"{folds} folds, the logs dealt in turn plan by plan "
                                 "(missiond.calibration.deal_folds); each fold's logs replayed "
                                 "with the parameters fitted on the other folds; the vehicle "
                                 "below is fitted on all the logs",
            "replay": f"each simulated figure the mean of {REPLAY_SEEDS} seeds (0-"
                      f"{REPLAY_SEEDS - 1}) of the simulated world",
            "command": command,
            "fitted": date,
            "evaluations": result.evaluations,
            "objective": round(result.objective, 5),
            "errors_fit": errors(fitted_on),
            "errors_held_out": errors(held_out),
        },
        "vehicle": dict(result.params),
        "sensing": dict(LOG_SENSING),
        "fit": fitted_on,
        "held_out": held_out,
    }
    return yaml.safe_dump(doc, sort_keys=False, width=100)


def load_params(text: str, *, source: str,
                sections: tuple[str, ...] = ("vehicle", "sensing")) -> dict[str, float]:
    """``vehicle`` and ``sensing`` (or just ``sections``) of a parameters file as SimConfig
    fields; every error names the file and the field."""
    from missiond.yamlio import Fields, load_yaml

    f = Fields(load_yaml(text, source), source)
    known = {fl.name for fl in fields(SimConfig) if fl.type in ("float", float)}
    out: dict[str, float] = {}
    for section in sections:
        sub = f.sub(section)
        for key in list(sub.data):
            if key not in known:
                raise sub.fail(str(key), "not a numeric hal.sim.world.SimConfig field")
            out[str(key)] = sub.number(str(key), nonneg=True)
    return out
