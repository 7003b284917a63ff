"""Hostile YAML for every YAML reader: maps, missions and daemon configs.

Hypothesis writes alias bombs, deep nesting (flow and block), huge numbers and long strings,
as a whole document or as the value of one of its top-level keys. Every one ends normally
or in one ``InputError`` line, within ``PEAK_MB`` of Python allocations and ``SECONDS`` of
CPU time (the budgets of ``missiond.limits``: 1 MiB of text, depth 64, 100,000 nodes after
alias expansion)."""

from __future__ import annotations

import functools
import re
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, note, settings
from hypothesis import strategies as st

from missiond.config import parse_config
from missiond.mission import load_mission_text, parse_yaml_map
from planners.errors import InputError

REPO = Path(__file__).resolve().parent.parent
CONFIGS = REPO / "configs"
PEAK_MB = 64.0   # Python allocations while one hostile document is read
SECONDS = 2.0    # CPU time of the reading thread for one document (tracemalloc off)

# the longest message a map, mission or config error may be (a hostile 1 MB value is cut short)
MAX_MESSAGE_CHARS = 400
READERS: dict[str, tuple[str, Callable[[str], Any]]] = {
    "map": ((CONFIGS / "studio-map.yaml").read_text(),
            lambda text: parse_yaml_map(text, "map.yaml")),
    "mission": ((CONFIGS / "studio-relaxation.yaml").read_text(),
                lambda text: load_mission_text(text, str(CONFIGS), "mission.yaml")),
    "config": ((CONFIGS / "missiond.yaml").read_text(),
               lambda text: parse_config(text, "missiond.yaml")),
}


@st.composite
def alias_bombs(draw: st.DrawFn) -> str:
    """A one-line flow alias bomb: ``width ** levels`` leaves after expansion."""
    levels, width = draw(st.integers(2, 12)), draw(st.integers(2, 12))
    parts = [f"&a0 [{', '.join(['x'] * width)}]"]
    parts += [f"&a{i} [{', '.join([f'*a{i - 1}'] * width)}]" for i in range(1, levels)]
    return "[" + ", ".join(parts) + "]"


@st.composite
def deep_flows(draw: st.DrawFn) -> str:
    depth = draw(st.sampled_from([10, 63, 64, 65, 100, 1000, 100_000]))
    opening, closing = draw(st.sampled_from([("[", "]"), ("{a: ", "}"), ("[{a: ", "}]")]))
    return opening * depth + draw(st.sampled_from(["1", "", "*x"])) + closing * depth


def huge_numbers() -> st.SearchStrategy[str]:
    digits = st.integers(300, 20_000).map(lambda n: "9" * n)
    return st.one_of(
        digits, digits.map(lambda d: "-" + d), digits.map(lambda d: "0x" + d),
        digits.map(lambda d: d + ".5"), digits.map(lambda d: "1" + "_0" * (len(d) // 2)),
        st.sampled_from(["1e309", "-1e999", "1e-400", ".nan", ".inf", "-.Inf", "1e99999999",
                         "1:" * 200 + "0", "0b" + "1" * 5000, "[1e309, 1e309, 1e309]"]),
    )


def long_strings() -> st.SearchStrategy[str]:
    return st.integers(1_000, 1_100_000).map(lambda n: "'" + "x" * n + "'")


VALUES = st.one_of(alias_bombs(), deep_flows(), huge_numbers(), long_strings())


@st.composite
def whole_documents(draw: st.DrawFn) -> str:
    kind = draw(st.sampled_from(["block", "dashes", "keys", "value"]))
    depth = draw(st.sampled_from([65, 1000, 30_000]))
    if kind == "block":  # indentation (kept under the 1 MiB limit)
        return "".join(f"{' ' * i}a:\n" for i in range(min(depth, 1000)))
    if kind == "dashes":
        return "- " * depth + "x\n"
    if kind == "keys":  # many nodes without aliases
        return "".join(f"k{i}: {i}\n" for i in range(depth * 3))
    return draw(VALUES) + "\n"


def _replace_key(document: str, key: str, value: str) -> str:
    """``document`` with the top-level ``key`` (and its indented block) set to ``value``."""
    lines = document.splitlines()
    out, skipping = [], False
    for line in lines:
        if re.match(rf"{re.escape(key)}:", line):
            out.append(f"{key}: {value}")
            skipping = True
        elif skipping and (line.startswith((" ", "-")) or not line.strip()):
            continue
        else:
            skipping = False
            out.append(line)
    return "\n".join(out) + "\n"


def _top_keys(document: str) -> list[str]:
    return re.findall(r"^([a-z_]+):", document, flags=re.M)


@functools.cache
def _warmed(reader: Callable[[str], Any], document: str) -> bool:
    """Read the untouched document once, so the one-off compile of the map's kernels is not
    charged to the first hostile example."""
    reader(document)
    return True


def _read(reader: Callable[[str], Any], text: str) -> str | None:
    try:
        reader(text)
        return None
    except InputError as exc:
        return str(exc)


def _read_within_bounds(reader: Callable[[str], Any], text: str) -> None:
    """Time and memory in two passes: tracemalloc slows the pure-Python YAML scanner tenfold,
    so a time measured under it says more about tracemalloc than about the reader."""
    document = next(doc for doc, r in READERS.values() if r is reader)
    _warmed(reader, document)
    t0 = time.thread_time()  # CPU of this thread: the machine is shared, zenoh threads linger
    message = _read(reader, text)
    took = time.thread_time() - t0
    tracemalloc.start()
    try:
        assert _read(reader, text) == message  # the same answer twice
        peak_mb = tracemalloc.get_traced_memory()[1] / 1e6
    finally:
        tracemalloc.stop()
    note(f"{len(text)} chars, {took:.3f} s, {peak_mb:.1f} MB: {message}")
    if message is not None:
        assert message and "\n" not in message, message
        assert "Traceback" not in message and "RecursionError" not in message, message
        assert len(message) < MAX_MESSAGE_CHARS, message
    assert took < SECONDS, (took, message)
    assert peak_mb < PEAK_MB, (peak_mb, message)


HOSTILE = settings(max_examples=15, deadline=None,
                   suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@pytest.mark.parametrize("target", list(READERS))
@HOSTILE
@given(data=st.data())
def test_a_hostile_value_under_any_top_level_key_is_one_line_and_bounded(target: str,
                                                                         data: Any) -> None:
    document, reader = READERS[target]
    key = data.draw(st.sampled_from(_top_keys(document)), label="key")
    value = data.draw(VALUES, label="value")
    _read_within_bounds(reader, _replace_key(document, key, value))


@pytest.mark.parametrize("target", list(READERS))
@HOSTILE
@given(text=whole_documents())
def test_a_hostile_whole_document_is_one_line_and_bounded(target: str, text: str) -> None:
    _read_within_bounds(READERS[target][1], text)


def test_the_unmodified_documents_still_read() -> None:
    for document, reader in READERS.values():
        reader(document)
