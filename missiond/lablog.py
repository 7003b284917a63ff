"""The lab's flight logs (``oredions/Fotokite`` executor, 2018): one row per change, a telemetry
message (the length or the angles, never both) or a target taken up.

Space separated, executor frame y-up; columns 2-4 the target, 5-7 the estimated position,
11-13 the tether reading (r incl. static length, theta, phi_lab), 14-16 the top contact point
(``0.0033 0.0033 0.0033`` is the reel), then optionally the acceptance radius, the distance to
the target and the reached flag.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from missiond.mission import read_text_file
from planners.errors import InputError

LAB_REEL = (0.0033, 0.0033, 0.0033)


@dataclass(frozen=True, slots=True)
class LogRow:
    line: int
    position_lab: tuple[float, float, float]
    tether_lab: tuple[float, float, float]   # r, theta, phi_lab
    contact_lab: tuple[float, float, float]
    stamp: int = 0                             # yyyymmddhhmmss
    target_lab: tuple[float, float, float] = (0.0, 0.0, 0.0)
    acceptance_m: float = 0.4
    distance_m: float = 0.0
    reached: bool = False


def parse_lab_log(text: str, *, source: str = "log") -> list[LogRow]:
    """Parse the lab's executor log; errors name the line and column."""
    rows: list[LogRow] = []
    for n, line in enumerate(text.splitlines(), start=1):
        cells = line.split()
        if not cells:
            continue
        if len(cells) < 16:
            raise InputError(f"{source}:{n}: expected at least 16 columns, got {len(cells)}")
        vals: list[float] = []
        for col in [1, 2, 3, *range(4, 16), *range(16, min(19, len(cells)))]:
            try:
                v = float(cells[col])
            except ValueError:
                raise InputError(
                    f"{source}:{n}: column {col + 1}: not a number: '{cells[col]}'"
                ) from None
            if not math.isfinite(v):
                raise InputError(f"{source}:{n}: column {col + 1}: not finite: '{cells[col]}'")
            vals.append(v)
        try:
            stamp = int(cells[0])
        except ValueError:
            raise InputError(f"{source}:{n}: column 1: not a time stamp: '{cells[0]}'") from None
        extra = vals[15:] + [0.4, 0.0, 0.0][len(vals) - 15:]
        rows.append(
            LogRow(
                line=n,
                position_lab=(vals[3], vals[4], vals[5]),
                tether_lab=(vals[9], vals[10], vals[11]),
                contact_lab=(vals[12], vals[13], vals[14]),
                stamp=stamp,
                target_lab=(vals[0], vals[1], vals[2]),
                acceptance_m=extra[0],
                distance_m=extra[1],
                reached=extra[2] >= 0.5,
            )
        )
    if not rows:
        raise InputError(f"{source}: no rows")
    return rows


def read_lab_logs(paths: list[str]) -> list[tuple[str, list[LogRow]]]:
    """Each log's path and parsed rows; unreadable or malformed logs are ``InputError``."""
    return [(p, parse_lab_log(read_text_file(p, "log"), source=p)) for p in paths]
