"""What the executor steers at: the waypoint, or a point ahead on the planned path."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from missiond.executor.config import ExecutorConfig
from planners.segments import project_on_segments

FloatArray = npt.NDArray[np.float64]


class PathTracker:
    """The estimate's progress along the planned polyline (arc length, metres) and the point to
    steer at. Until the first waypoint is reached (``on_path`` False) the UAV is not on the path
    yet: it flies straight at the waypoint."""

    def __init__(self, waypoints_m: FloatArray, config: ExecutorConfig) -> None:
        self.config = config
        self.waypoints_m = waypoints_m
        seg = np.linalg.norm(np.diff(waypoints_m, axis=0), axis=1)
        self.arc_m = np.concatenate([[0.0], np.cumsum(seg)])  # arc length at each waypoint
        self.progress_m = 0.0

    def _follows(self, on_path: bool) -> bool:
        return self.config.setpoint_mode == "path" and len(self.waypoints_m) >= 2 and on_path

    def restart_at(self, index: int) -> None:
        """Progress back to the waypoint before ``index`` (resumed flights)."""
        self.progress_m = float(self.arc_m[max(0, index - 1)])

    def passed(self, index: int, radius_m: float) -> bool:
        """Waypoint ``index`` (not the last) lies behind the progress by more than the radius."""
        return (self.config.setpoint_mode == "path" and index < len(self.waypoints_m) - 1
                and self.arc_m[index] < self.progress_m - radius_m)

    def advance(self, position_m: FloatArray, on_path: bool) -> None:
        """Progress along the path: the estimate's projection onto the segments near the
        current progress (never backwards, never more than a few metres ahead at once)."""
        if not self._follows(on_path):
            return
        arc = self.arc_m
        s0 = self.progress_m
        i0 = max(0, int(np.searchsorted(arc, s0, side="right")) - 2)
        i1 = min(len(self.waypoints_m) - 1,
                 int(np.searchsorted(arc, s0 + 1.0, side="right")) + 1)
        a = self.waypoints_m[i0:i1]
        b = self.waypoints_m[i0 + 1:i1 + 1]
        if len(a) == 0:
            return
        q, u, den = project_on_segments(position_m, a, b)
        d = np.sum((q - position_m) ** 2, axis=1)
        j = int(np.argmin(d))
        s = float(arc[i0 + j] + u[j] * math.sqrt(float(den[j])))
        # continuous: no faster than the UAV can fly (a path that loops back past the UAV must
        # not pull the progress, and the carrot, across the loop)
        step = 2.0 * self.config.speed_max_m_s / self.config.control_rate_hz + 0.02
        self.progress_m = max(s0, min(s, s0 + step))

    def steer_point(self, index: int, on_path: bool) -> FloatArray:
        """What to fly at: waypoint ``index``, or the point ``lookahead_m`` ahead of the
        progress on the path, but never past that waypoint's acceptance ball."""
        cfg = self.config
        wp = self.waypoints_m[index]
        if not self._follows(on_path):
            return wp
        arc = self.arc_m
        s = min(self.progress_m + cfg.lookahead_m, float(arc[-1]),
                float(arc[index]) + cfg.acceptance_radius_m)
        j = min(len(arc) - 2, max(0, int(np.searchsorted(arc, s, side="right")) - 1))
        seg = arc[j + 1] - arc[j]
        u = 0.0 if seg <= 0.0 else min(1.0, max(0.0, (s - arc[j]) / seg))
        w = self.waypoints_m
        return np.asarray(w[j] + u * (w[j + 1] - w[j]), dtype=np.float64)


def cross_track_m(p: npt.ArrayLike, path_m: FloatArray) -> float:
    """Distance from point(s) p to the polyline ``path_m`` (n, 3); vectorised over segments."""
    pt = np.asarray(p, dtype=np.float64)
    a = path_m[:-1]
    b = path_m[1:]
    if len(a) == 0:
        return float(np.linalg.norm(pt - path_m[0]))
    q, _, _ = project_on_segments(pt, a, b)
    return float(np.sqrt(np.min(np.sum((q - pt) ** 2, axis=1))))
