"""The point of a set of segments (a map's box edges, a planned polyline's legs) nearest to a
point: shared by the simulated tether and the robot's contact tracker, which each snap a
contact onto its nearest edge, and by the executor's path tracking."""

from __future__ import annotations

import numpy as np

from planners.grid import FloatArray


def project_on_segments(p: FloatArray, a: FloatArray,
                        b: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The point of each segment a[i] -> b[i] nearest to ``p``: (points, their fractions along
    the segments, the segments' squared lengths); vectorised over segments."""
    ab = b - a
    den = np.maximum(np.sum(ab * ab, axis=1), 1e-300)
    u = np.clip(np.sum((p - a) * ab, axis=1) / den, 0.0, 1.0)
    return a + u[:, None] * ab, u, den


def nearest_segment_point(p: FloatArray, a: FloatArray, b: FloatArray,
                          within_m: float) -> tuple[int, FloatArray] | None:
    """(index, point) of the segment a[i] -> b[i] nearest to ``p`` and its point nearest to
    ``p``, or None when there are no segments or the nearest is farther than ``within_m``."""
    if len(a) == 0:
        return None
    q, _, _ = project_on_segments(p, a, b)
    d = np.linalg.norm(q - p, axis=1)
    k = int(np.argmin(d))
    if d[k] > within_m:
        return None
    return k, q[k]
