"""Tolerant readers and formatters for telemetry fields.

The dashboard must keep working against a daemon of another version: a field that is missing
or of the wrong type reads as None and is shown as "-", never as a crash.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

Point = tuple[float, float, float]


def as_number(v: Any) -> float | None:
    """A finite number, or None (booleans are not numbers here)."""
    if isinstance(v, bool) or not isinstance(v, int | float):
        return None
    f = float(v)
    return f if math.isfinite(f) else None


def as_int(v: Any) -> int | None:
    f = as_number(v)
    return None if f is None else int(f)


def as_mapping(v: Any) -> Mapping[str, Any]:
    return v if isinstance(v, Mapping) else {}


def as_points(v: Any) -> list[Point]:
    """The well-formed ``[x, y, z]`` entries of a list; anything else is skipped."""
    out: list[Point] = []
    if not isinstance(v, list):
        return out
    for p in v:
        if isinstance(p, list | tuple) and len(p) == 3:
            xs = [as_number(c) for c in p]
            if all(x is not None for x in xs):
                out.append((float(xs[0] or 0.0), float(xs[1] or 0.0), float(xs[2] or 0.0)))
    return out


def fmt_number(v: float | None, *, signed: bool = False) -> str:
    if v is None:
        return "-"
    return f"{v:+.2f}" if signed else f"{v:.2f}"


def fmt_point(p: Any) -> str:
    pts = as_points([p]) if p is not None else []
    if not pts:
        return "-"
    return "(" + ", ".join(f"{c:.2f}" for c in pts[0]) + ")"
