"""Value checks shared by the backends' ``settings_from_mapping``."""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Any


def field_kinds(cls: Any) -> dict[str, type]:
    """``int`` or ``float`` for each field of a settings dataclass, by its annotation."""
    return {f.name: (int if f.type in (int, "int") else float) for f in fields(cls)}


# settings that must be > 0: reel_length_m, the reel's capacity; time_scale, a pace
POSITIVE = frozenset({"reel_length_m", "time_scale"})


def setting_number(backend: str, key: str, value: Any, kind: type) -> Any:
    """``value`` as ``kind`` (``int`` or ``float``): a finite number, not a bool, whole for
    ``int`` and > 0 for the names in ``POSITIVE``; otherwise ``ValueError`` "<backend> setting
    <key>: expected ...". """
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"{backend} setting {key}: expected a number, got {value!r}")
    if kind is int and value != int(value):
        raise ValueError(f"{backend} setting {key}: expected an integer, got {value!r}")
    if key in POSITIVE and not value > 0:
        raise ValueError(f"{backend} setting {key}: expected a number > 0, got {value!r}")
    return kind(value)
