"""What the executor steers at: the waypoint, or a point ahead on the planned path."""

from __future__ import annotations

import bisect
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
        # plain floats for ``advance``, every control step (numpy's per-call overhead
        # dominates on a few segments)
        self._arc = self.arc_m.tolist()
        self._wp = waypoints_m.tolist()
        self._finite = bool(np.isfinite(self.arc_m).all())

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
        arc = self._arc
        s0 = self.progress_m
        px, py, pz = (float(v) for v in position_m)
        if not self._finite or math.isnan(s0 + px + py + pz):
            self._advance_numpy(position_m, s0)
            return
        i0 = max(0, bisect.bisect_right(arc, s0) - 2)
        i1 = min(len(self._wp) - 1, bisect.bisect_right(arc, s0 + 1.0) + 1)
        if i1 <= i0:
            return
        # ``project_on_segments``, then the nearest, in plain floats: numpy's sums of three
        # terms in their order, its clip (NaN kept), and its argmin (the first nearest)
        best_d, best_s = math.inf, 0.0
        w = self._wp
        for i in range(i0, i1):
            (ax, ay, az), (bx, by, bz) = w[i], w[i + 1]
            abx, aby, abz = bx - ax, by - ay, bz - az
            den = abx * abx + aby * aby + abz * abz
            if not den >= 1e-300:  # np.maximum: NaN kept
                den = den if den != den else 1e-300
            u = ((px - ax) * abx + (py - ay) * aby + (pz - az) * abz) / den
            if u == u:  # np.clip: max(u, 0), then min(., 1), as its C macros
                u = u if u > 0.0 else 0.0
                u = u if u < 1.0 else 1.0
            qx, qy, qz = ax + u * abx, ay + u * aby, az + u * abz
            d = (qx - px) * (qx - px) + (qy - py) * (qy - py) + (qz - pz) * (qz - pz)
            if d < best_d or i == i0:
                best_d, best_s = d, arc[i] + u * math.sqrt(den)
        s = best_s
        # continuous: no faster than the UAV can fly (a path that loops back past the UAV must
        # not pull the progress, and the carrot, across the loop)
        step = 2.0 * self.config.speed_max_m_s / self.config.control_rate_hz + 0.02
        self.progress_m = max(s0, min(s, s0 + step))

    def _advance_numpy(self, position_m: FloatArray, s0: float) -> None:
        """``advance`` on a NaN or a non-finite path (numpy's order of NaNs in
        ``searchsorted`` and ``argmin``)."""
        arc = self.arc_m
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
        step = 2.0 * self.config.speed_max_m_s / self.config.control_rate_hz + 0.02
        self.progress_m = max(s0, min(s, s0 + step))

    def steer_point(self, index: int, on_path: bool) -> FloatArray:
        """What to fly at: waypoint ``index``, or the point ``lookahead_m`` ahead of the
        progress on the path, but never past that waypoint's acceptance ball."""
        cfg = self.config
        wp = self.waypoints_m[index]
        if not self._follows(on_path):
            return wp
        arc = self._arc
        s = min(self.progress_m + cfg.lookahead_m, arc[-1], arc[index] + cfg.acceptance_radius_m)
        if not self._finite or math.isnan(s):  # numpy's order of NaNs in ``searchsorted``
            j = int(np.searchsorted(self.arc_m, s, side="right"))
        else:
            j = bisect.bisect_right(arc, s)
        j = min(len(arc) - 2, max(0, j - 1))
        seg = arc[j + 1] - arc[j]
        u = 0.0 if seg <= 0.0 else min(1.0, max(0.0, (s - arc[j]) / seg))
        (ax, ay, az), (bx, by, bz) = self._wp[j], self._wp[j + 1]
        return np.array([ax + u * (bx - ax), ay + u * (by - ay), az + u * (bz - az)])


def cross_track_m(p: npt.ArrayLike, path_m: FloatArray) -> float:
    """Distance from point(s) p to the polyline ``path_m`` (n, 3); vectorised over segments."""
    pt = np.asarray(p, dtype=np.float64)
    a = path_m[:-1]
    b = path_m[1:]
    if len(a) == 0:
        return float(np.linalg.norm(pt - path_m[0]))
    q, _, _ = project_on_segments(pt, a, b)
    return float(np.sqrt(np.min(np.sum((q - pt) ** 2, axis=1))))
