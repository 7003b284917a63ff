"""Maps and missions from files, and planning a mission.

Map formats are chosen by file suffix in ``MAP_LOADERS``: box maps (``.yaml``), dense
``.npz`` and OctoMap ``.bt`` (``missiond.btmap``). Every error is an ``InputError`` whose
one-line message names the file, the line, the field and the value.
"""

from __future__ import annotations

import io
import math
import os
import re
import zipfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import IO, Any

import numpy as np

from missiond import btmap
from missiond.limits import (
    MAX_MAP_ARRAY_BYTES,
    MAX_MAP_VECTOR_LEN,
    MAX_NPZ_FILE_BYTES,
    MAX_PLANNER_TIMEOUT_S,
    MAX_TEXT_FILE_BYTES,
    MIN_WAYPOINT_SPACING_M,
    PLANNER_LIMITS,
    check_planner_setting,
    check_voxels,
)
from missiond.safefile import open_bounded, read_bounded_text, shown
from missiond.yamlio import Fields, content_hidden, load_yaml
from planners.errors import InputError
from planners.grid import Box, OccupancyGrid, grid_from_boxes
from planners.plan import (
    PlannerSettings,
    PlanningProblem,
    PlanResult,
    PlanStatus,
    StopFlag,
    fmt_point,
)

PLANNER_KINDS = ("raycast", "contact")
RELAXATION_RULES = ("paper", "taut")

@dataclass(frozen=True, slots=True)
class Mission:
    """A mission file resolved: its map loaded and its fields typed (metres)."""

    name: str
    source: str
    map_path: str
    obstacles: OccupancyGrid
    tether_origin_m: tuple[float, float, float]
    max_tether_length_m: float
    vehicle_radius_m: float
    start_m: tuple[float, float, float]
    goals_m: tuple[tuple[float, float, float], ...]
    acceptance_radius_m: float
    planner: PlannerSettings
    text: str = ""
    # line in ``source`` of each point field ("start", "goals[0]", ...), for messages
    field_lines: dict[str, int] = field(default_factory=dict)
    # ``map_digest(obstacles)``: which map this is, in telemetry and status
    map_digest: str = ""
    # a scripted ground robot's reel trajectory for the simulated world (``parse_reel_path``;
    # the sim settings' own ``reel_path`` wins): (t_s after the take-off, x, y, z)
    reel_path: tuple[tuple[float, float, float, float], ...] = ()

    def where(self, field_name: str) -> str:
        """``source:line`` of a field (``source`` alone when the line is unknown)."""
        line = self.field_lines.get(field_name, 0)
        return f"{self.source}:{line}" if line else self.source

    def problem(
        self,
        *,
        planner: str | None = None,
        seed: int | None = None,
        samples: int | None = None,
        relaxation: str | None = None,
    ) -> PlanningProblem:
        settings = self.planner
        if planner is not None:
            settings = replace(settings, kind=planner)
        if seed is not None:
            settings = replace(settings, seed=seed)
        if samples is not None:  # an override (CLI flag, command) has the file's bound
            check_planner_setting("samples", samples, "samples")
            settings = replace(settings, samples=samples)
        if relaxation is not None:
            settings = replace(settings, relaxation=relaxation)
        return PlanningProblem(
            obstacles=self.obstacles,
            tether_origin_m=self.tether_origin_m,
            max_tether_length_m=self.max_tether_length_m,
            vehicle_radius_m=self.vehicle_radius_m,
            start_m=self.start_m,
            goals_m=self.goals_m,
            settings=settings,
        )


# ---------------------------------------------------------------- maps


def load_yaml_map(path: str, allowed_dirs: Sequence[str | os.PathLike[str]] | None = None,
                  ) -> OccupancyGrid:
    text = read_text_file(path, "map", allowed_dirs)
    return parse_yaml_map(text, shown(path))


def parse_yaml_map(text: str, source: str) -> OccupancyGrid:
    """Box map: ``resolution`` (m, scalar or per axis), ``bounds {min, max}``, ``obstacles``."""
    f = Fields(load_yaml(text, source), source)
    f.reject_unknown(("name", "resolution", "bounds", "obstacles"))
    name = f.string("name", Path(source).stem)
    res_raw = f.raw("resolution")
    if isinstance(res_raw, list):
        res = f.point("resolution")
    else:
        r = f.number("resolution")
        res = (r, r, r)
    if any(v <= 0 for v in res):
        raise f.fail("resolution", f"must be > 0 on every axis, got {list(res)}")
    b = f.sub("bounds")
    b.reject_unknown(("min", "max"))
    lo, hi = b.point("min"), b.point("max")
    if any(h <= low for low, h in zip(lo, hi, strict=True)):
        raise b.fail("max", f"must exceed bounds.min {list(lo)} on every axis, got {list(hi)}")
    voxels = float(np.prod([(h - low) / r for low, h, r in zip(lo, hi, res, strict=True)]))
    check_voxels(voxels, f.where("resolution"), f"resolution: {res}")
    boxes: list[Box] = []
    obstacles = f.raw("obstacles", [])
    if not isinstance(obstacles, list):
        raise f.fail("obstacles", "expected a list of {box: {min, max}}")
    for i, item in enumerate(obstacles):
        o = Fields(item, source, f"obstacles[{i}].", getattr(obstacles, "line", 0))
        o.reject_unknown(("box", "name"))
        o.string("name", "")  # checked only: the grid keeps no obstacle names
        bx = o.sub("box")
        bx.reject_unknown(("min", "max"))
        bmin, bmax = bx.point("min"), bx.point("max")
        if any(h <= low for low, h in zip(bmin, bmax, strict=True)):
            raise bx.fail("max", f"must exceed min {list(bmin)} on every axis, got {list(bmax)}")
        boxes.append(Box(bmin, bmax))
    return grid_from_boxes(
        bounds_min_m=lo, bounds_max_m=hi, resolution_m=res, boxes=boxes, name=name
    )


def load_npz_map(path: str, allowed_dirs: Sequence[str | os.PathLike[str]] | None = None,
                 ) -> OccupancyGrid:
    """Dense map: ``occupancy`` (3-D bool or numbers, non-zero occupied), ``origin`` (3, m),
    ``resolution`` (3 or 1, m). Each array's header (dtype, shape) is read and checked
    against the voxel and memory budget before the array is allocated."""
    fd = open_bounded(path, "map", MAX_NPZ_FILE_BYTES, allowed_dirs)
    with os.fdopen(fd, "rb") as fh:
        return _npz_map(fh, shown(path), Path(path).stem)


def npz_map_from_bytes(data: bytes, source: str, name: str) -> OccupancyGrid:
    """A dense map from the bytes of an ``.npz`` (``map {"npz_b64": ...}``, the ``.bt``
    reader's answer), checked as ``load_npz_map`` checks a file; ``source`` leads messages,
    ``name`` names the grid."""
    if len(data) > MAX_NPZ_FILE_BYTES:
        raise InputError(f"{source}: .npz map of {len(data)} bytes is above the limit "
                         f"{MAX_NPZ_FILE_BYTES} bytes")
    return _npz_map(io.BytesIO(data), source, name)


def _npz_map(fh: IO[bytes], name: str, grid_name: str) -> OccupancyGrid:
    try:
        with zipfile.ZipFile(fh) as archive:
            arrays = {k: _npz_array(archive, k, name)
                      for k in ("occupancy", "origin", "resolution")}
    except InputError:
        raise
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError):
        raise InputError(f"{name}: not an .npz map (a zip of .npy arrays)") from None
    except (OSError, ValueError, NotImplementedError, RuntimeError) as exc:
        reason = " ".join(str(exc).split())[:100]
        raise InputError(f"{name}: not a readable .npz map ({reason})") from None
    occ = arrays["occupancy"]
    origin = arrays["origin"].astype(np.float64).reshape(-1)
    res = arrays["resolution"].astype(np.float64).reshape(-1)
    if origin.shape != (3,) or not np.all(np.isfinite(origin)):
        raise InputError(f"{name}: origin: expected 3 finite numbers, got {origin.tolist()}")
    if res.shape == (1,):
        res = np.repeat(res, 3)
    if res.shape != (3,) or not np.all(res > 0) or not np.all(np.isfinite(res)):
        raise InputError(f"{name}: resolution: expected 3 positive numbers, got {res.tolist()}")
    if occ.dtype.kind == "f" and not np.all(np.isfinite(occ)):
        raise InputError(f"{name}: occupancy: expected finite numbers (non-zero: occupied)")
    return OccupancyGrid(
        occupied=occ.astype(np.bool_), origin_m=origin, resolution_m=res, name=grid_name
    )


_NPZ_KINDS = {"b": "bool", "u": "unsigned integer", "i": "integer", "f": "float"}


def _npz_array(archive: zipfile.ZipFile, key: str, name: str) -> np.ndarray:
    """One array of an .npz archive, its header checked before its data is read: a plain
    numeric dtype (no strings, objects, structured records) and, for ``occupancy``, a 3-D
    shape within ``MAX_VOXELS`` and ``MAX_MAP_ARRAY_BYTES``."""
    try:
        member = archive.open(f"{key}.npy")
    except KeyError:
        raise InputError(f"{name}: {key}: missing array (need occupancy, origin, "
                         "resolution)") from None
    with member:
        version = np.lib.format.read_magic(member)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(member)
        elif version in ((2, 0), (3, 0)):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(member)
        else:
            raise InputError(f"{name}: {key}: unsupported .npy version {version}")
        if dtype.fields is not None or dtype.kind not in _NPZ_KINDS or dtype.subdtype:
            raise InputError(f"{name}: {key}: expected an array of numbers or booleans, got "
                             f"dtype {dtype.str if dtype.fields is None else 'structured'}")
        if key == "occupancy":
            if len(shape) != 3 or min(shape, default=0) < 1:
                raise InputError(f"{name}: occupancy: expected a 3-D array, got shape {shape}")
            voxels = float(np.prod([float(n) for n in shape]))
            check_voxels(voxels, name, f"occupancy: shape {shape}")
            if voxels * dtype.itemsize > MAX_MAP_ARRAY_BYTES:
                raise InputError(f"{name}: occupancy: {dtype.str} of shape {shape} is above the "
                                 f"limit {MAX_MAP_ARRAY_BYTES} bytes (store it as bool)")
        elif int(np.prod(shape)) > MAX_MAP_VECTOR_LEN:
            raise InputError(f"{name}: {key}: expected at most {MAX_MAP_VECTOR_LEN} numbers, "
                             f"got shape {shape}")
        count = int(np.prod(shape))
        data = member.read(count * dtype.itemsize + 1)
    if len(data) != count * dtype.itemsize:
        raise InputError(f"{name}: {key}: array data does not match its header {shape}")
    array = np.frombuffer(data, dtype=dtype, count=count)
    return array.reshape(shape[::-1]).transpose() if fortran else array.reshape(shape)


def save_npz_map(grid: OccupancyGrid) -> dict[str, np.ndarray]:
    """Arrays for ``np.savez_compressed`` in the dense map format."""
    return {"occupancy": grid.occupied, "origin": grid.origin_m, "resolution": grid.resolution_m}


def load_bt_map(path: str, allowed_dirs: Sequence[str | os.PathLike[str]] | None = None,
                ) -> OccupancyGrid:
    """An OctoMap binary tree (``missiond.btmap``: parsed in a child process, its answer read
    as a dense ``.npz``). The grid's voxels are the tree's cells, its bounds the tree's
    bounding box, unknown space free."""
    name = shown(path)
    npz = btmap.bt_to_npz(btmap.read_bt(path, allowed_dirs), name)
    return npz_map_from_bytes(npz, name, Path(path).stem)


def map_digest(grid: OccupancyGrid) -> str:
    """The map's identity in telemetry and status: the first 16 hex digits of the sha256 of
    its shape, origin, resolution and occupancy (``OccupancyGrid.digest``)."""
    return grid.digest()[:16]


# a loader takes the path and, when reading on a command's behalf, the allowed directories
MAP_LOADERS: dict[str, Callable[[str, Sequence[str | os.PathLike[str]] | None],
                                OccupancyGrid]] = {
    ".yaml": load_yaml_map,
    ".yml": load_yaml_map,
    ".npz": load_npz_map,
    ".bt": load_bt_map,
}


def load_map(path: str, allowed_dirs: Sequence[str | os.PathLike[str]] | None = None,
             ) -> OccupancyGrid:
    suffix = Path(path).suffix.lower()
    loader = MAP_LOADERS.get(suffix)
    if loader is None:
        raise InputError(
            f"{shown(path)}: unknown map format '{suffix}'; expected one of "
            f"{', '.join(MAP_LOADERS)}"
        )
    return loader(path, allowed_dirs)


# ---------------------------------------------------------------- missions


def load_mission(path: str | os.PathLike[str], *,
                 allowed_dirs: Sequence[str | os.PathLike[str]] | None = None) -> Mission:
    """A mission file. With ``allowed_dirs`` (the daemon's ``load``), the file and its map
    must lie inside one of them (after resolving ``..`` and symbolic links), else
    ``InputError`` before anything is read."""
    p = str(path)
    if allowed_dirs is None:
        return load_mission_text(read_text_file(p, "mission"), base_dir=str(Path(p).parent),
                                 source=shown(p))
    check_inside(p, allowed_dirs, "mission file")
    with content_hidden():  # read on a command's behalf: errors never show the file
        return load_mission_text(
            read_text_file(p, "mission", allowed_dirs), base_dir=str(Path(p).parent),
            source=shown(p), allowed_dirs=allowed_dirs,
        )


def check_inside(path: str, allowed_dirs: Sequence[str | os.PathLike[str]], what: str) -> None:
    """Raise ``InputError`` unless ``path`` resolves inside one of ``allowed_dirs``."""
    try:
        real = Path(path).resolve()
        roots = [Path(d).resolve() for d in allowed_dirs]
    except (OSError, RuntimeError, ValueError):
        raise InputError(f"{shown(path)}: cannot resolve the {what} path") from None
    if not any(real.is_relative_to(r) for r in roots):
        dirs = ", ".join(shown(str(r)) for r in roots) or "none"
        raise InputError(f"{shown(path)}: {what} outside the allowed directories ({dirs})")


def load_mission_text(text: str, base_dir: str, source: str = "<mission>", *,
                      allowed_dirs: Sequence[str | os.PathLike[str]] | None = None) -> Mission:
    """A mission from its YAML text; relative map paths resolve in ``base_dir``. With
    ``allowed_dirs`` the map file must lie inside one of them (``check_inside``)."""
    f = Fields(load_yaml(text, source), source)
    f.reject_unknown(
        ("name", "map", "tether", "vehicle", "start", "goals", "acceptance_radius", "planner",
         "reel_path")
    )
    map_rel = f.string("map")
    map_path = map_rel if os.path.isabs(map_rel) else os.path.join(base_dir, map_rel)
    if allowed_dirs is not None:
        try:
            check_inside(map_path, allowed_dirs, "map file")
        except InputError as exc:
            raise f.fail("map", str(exc)) from None
    if not os.path.exists(map_path):
        raise f.fail("map", f"no such file '{shown(map_path)}'")
    if allowed_dirs is None:
        grid = load_map(map_path)
    else:
        with content_hidden():
            grid = load_map(map_path, allowed_dirs)
    t = f.sub("tether")
    t.reject_unknown(("origin", "max_length"))
    origin = t.point("origin")
    max_len = t.number("max_length", positive=True)
    v = f.sub("vehicle", {})
    v.reject_unknown(("radius",))
    radius = v.number("radius", 0.1, nonneg=True)
    start = f.point("start")
    goals = f.points("goals")
    acc = f.number("acceptance_radius", 0.4, positive=True)
    pl = f.sub("planner", {})
    pl.reject_unknown(
        ("kind", "samples", "seed", "k_nearest", "waypoint_spacing", "relaxation", "timeout_s",
         "smoothing_attempts")
    )
    settings = PlannerSettings(
        kind=pl.string("kind", "contact", choices=PLANNER_KINDS),
        samples=pl.integer("samples", 1000, minimum=10),
        seed=pl.integer("seed", 0, minimum=0),
        k_nearest=pl.integer("k_nearest", 10, minimum=1),
        waypoint_spacing_m=pl.number("waypoint_spacing", 0.1, positive=True),
        relaxation=pl.string("relaxation", "paper", choices=RELAXATION_RULES),
        timeout_s=pl.number("timeout_s", 30.0, positive=True),
        smoothing_attempts=pl.integer("smoothing_attempts", 200, minimum=0),
    )
    for key in PLANNER_LIMITS:
        check_planner_setting(key, getattr(settings, key), f"{pl.where(key)}: {pl.prefix}{key}")
    if settings.timeout_s > MAX_PLANNER_TIMEOUT_S:
        raise pl.fail("timeout_s", f"{settings.timeout_s:g} s is above the limit "
                      f"{MAX_PLANNER_TIMEOUT_S:g} s")
    if settings.waypoint_spacing_m < MIN_WAYPOINT_SPACING_M:
        raise pl.fail("waypoint_spacing", f"{settings.waypoint_spacing_m:g} m is below the "
                      f"limit {MIN_WAYPOINT_SPACING_M:g} m")
    key_lines = getattr(f.data, "key_lines", {})
    lines = {"start": key_lines.get("start", 0)}
    for i, item in enumerate(f.raw("goals")):
        lines[f"goals[{i}]"] = getattr(item, "line", 0) or key_lines.get("goals", 0)
    # geometry checks that need the map, each naming its field
    if not bool(grid.contains(np.asarray(origin))):
        raise t.fail("origin", f"{fmt_point(origin)} m lies outside the map bounds "
                     f"{fmt_point(grid.origin_m.tolist())}-{fmt_point(grid.max_m.tolist())}")
    why = point_in_map_problem(grid, start)
    if why:
        raise f.fail("start", f"{fmt_point(start)} m {why}")
    for i, g in enumerate(goals):
        why = point_in_map_problem(grid, g)
        if why:
            where = f"{source}:{lines[f'goals[{i}]']}" if lines[f"goals[{i}]"] else source
            raise InputError(f"{where}: goals[{i}]: {fmt_point(g)} m {why}")
    reel_path = f.raw("reel_path", None)
    reel = () if reel_path is None else parse_reel_path(
        reel_path, f"{f.where('reel_path')}: reel_path", grid)
    return Mission(
        name=f.string("name", Path(source).stem),
        source=source,
        map_path=map_path,
        obstacles=grid,
        tether_origin_m=origin,
        max_tether_length_m=max_len,
        vehicle_radius_m=radius,
        start_m=start,
        goals_m=tuple(goals),
        acceptance_radius_m=acc,
        planner=settings,
        text=text,
        field_lines=lines,
        map_digest=map_digest(grid),
        reel_path=reel,
    )


MAX_REEL_PATH_POINTS = 1000


def parse_reel_path(value: Any, key: str, grid: OccupancyGrid
                    ) -> tuple[tuple[float, float, float, float], ...]:
    """A scripted ground robot's reel trajectory: a list of timed waypoints
    ``{t: seconds after the take-off, position: [x, y, z] in the map frame, metres}``, times
    increasing, positions inside ``grid`` and outside its obstacles (the reel moves in
    straight lines between them: ``hal.sim.world.reel_along``). ``InputError`` naming the
    item and the value otherwise."""
    if not isinstance(value, list) or not value or len(value) > MAX_REEL_PATH_POINTS:
        raise InputError(f"{key}: expected a list of 1 to {MAX_REEL_PATH_POINTS} "
                          "{t, position} waypoints")
    out: list[tuple[float, float, float, float]] = []
    last_t = 0.0
    for i, item in enumerate(value):
        at = f"{key}[{i}]"
        if not isinstance(item, dict) or set(item) != {"t", "position"}:
            raise InputError(f"{at}: expected {{t: seconds, position: [x, y, z]}}")
        t, pos = item["t"], item["position"]
        if isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t) \
                or t <= last_t and i > 0 or t < 0:
            raise InputError(f"{at}.t: expected a finite time >= 0 after the one before, "
                              f"got {t!r}"[:160])
        if (not isinstance(pos, list) or len(pos) != 3
                or any(isinstance(v, bool) or not isinstance(v, int | float)
                       or not math.isfinite(v) for v in pos)):
            raise InputError(f"{at}.position: expected [x, y, z] in metres, got {pos!r}"[:160])
        p = np.asarray(pos, dtype=np.float64)
        if not bool(grid.contains(p)) or bool(grid.occupied[grid.voxel_of(p)]):
            raise InputError(f"{at}.position: {fmt_point(pos)} m lies outside map "
                              f"'{grid.name}' or in an obstacle")
        last_t = float(t)
        out.append((float(t), float(pos[0]), float(pos[1]), float(pos[2])))
    return tuple(out)



def point_in_map_problem(grid: OccupancyGrid, p: tuple[float, float, float]) -> str | None:
    """Why a point cannot be a UAV position in this map (None when it can)."""
    q = np.asarray(p, dtype=np.float64)
    if not bool(grid.contains(q)):
        return (f"lies outside the map bounds {fmt_point(grid.origin_m.tolist())}-"
                f"{fmt_point(grid.max_m.tolist())}")
    top = np.asarray(grid.shape) - 1
    idx = tuple(int(v) for v in np.minimum(grid.world_to_voxel(q), top))
    if grid.occupied[idx]:
        return f"lies inside an obstacle (voxel {idx} of map '{grid.name}')"
    return None


def plan_mission(
    mission: Mission,
    planner: str | None = None,
    seed: int | None = None,
    should_stop: StopFlag | None = None,
    *,
    samples: int | None = None,
    relaxation: str | None = None,
    initial_contacts_m: tuple[tuple[float, float, float], ...] = (),
    start_m: tuple[float, float, float] | None = None,
    goals_m: tuple[tuple[float, float, float], ...] | None = None,
) -> PlanResult:
    """Plan a mission with its own planner settings unless overridden. CPU-bound: call it from
    a worker thread in the daemon, with a ``should_stop`` it polls between stages."""
    problem = mission.problem(planner=planner, seed=seed, samples=samples, relaxation=relaxation)
    if initial_contacts_m or start_m is not None or goals_m is not None:
        problem = replace(
            problem,
            initial_contacts_m=initial_contacts_m,
            start_m=start_m if start_m is not None else problem.start_m,
            goals_m=goals_m if goals_m is not None else problem.goals_m,
        )
    kind = problem.settings.kind
    if kind == "raycast":
        from planners.straight import plan_raycast

        result = plan_raycast(problem, should_stop)
    elif kind == "contact":
        try:
            from planners.contact import plan_contact
        except ImportError:
            return PlanResult(PlanStatus.UNREACHABLE, "contact planner: not yet built")
        result = plan_contact(problem, should_stop)
    else:
        raise InputError(
            f"planner: unknown kind '{kind}'; expected one of {', '.join(PLANNER_KINDS)}"
        )
    if result.ok or start_m is not None or goals_m is not None:
        return result
    return replace(result, detail=locate_detail(mission, result.detail))


_POINT_NAME = re.compile(r"(start|goal (\d+))\b")


def locate_detail(mission: Mission, detail: str) -> str:
    """Lead a planner's detail about the start or goal N with the mission file's line and
    field (``line 7: goals[1]: goal 2 (...) m is hidden ...``), so that one line names the
    file, the line, the field and the value."""
    m = _POINT_NAME.match(detail)
    if m is None:
        return detail
    name = "start" if m.group(1) == "start" else f"goals[{int(m.group(2)) - 1}]"
    line = mission.field_lines.get(name, 0)
    return f"line {line}: {name}: {detail}" if line else f"{name}: {detail}"


# ---------------------------------------------------------------- bundled files


def data_dir() -> Path:
    return Path(str(resources.files("missiond") / "data"))


def default_mission_path() -> Path:
    """The embedded default: the paper's studio, one contact with relaxation."""
    return data_dir() / "studio-relaxation.yaml"


def read_text_file(path: str, what: str,
                   allowed_dirs: Sequence[str | os.PathLike[str]] | None = None) -> str:
    """A text file's contents, opened once and bounded (``missiond.safefile``): a regular
    file of at most ``MAX_TEXT_FILE_BYTES``, refused before it is read otherwise; with
    ``allowed_dirs``, the opened file must lie inside one of them. An unreadable one is an
    ``InputError`` naming it and ``what``."""
    return read_bounded_text(path, what, MAX_TEXT_FILE_BYTES, allowed_dirs)
