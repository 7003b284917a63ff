"""Issue 14's input-bounding rows, each reproduced: the hostile file or text is refused in one
``InputError`` line, before the work it asks for starts (bounded memory and time; the bounds
are the numbers in ``missiond.limits``)."""

from __future__ import annotations

import io
import json
import os
import threading
import time
import tracemalloc
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from missiond import limits
from missiond.cli import main
from missiond.mission import (
    load_map,
    load_mission,
    load_mission_text,
    parse_yaml_map,
    plan_mission,
    read_text_file,
)
from missiond.yamlio import Fields, load_yaml, show_value
from planners.errors import InputError

REPO = Path(__file__).resolve().parents[2]
STUDIO_MAP = (REPO / "configs" / "studio-map.yaml").read_text()

MISSION = """\
name: inside
map: studio-map.yaml
tether: {origin: [0.05, 0.05, 0.05], max_length: 8.0}
vehicle: {radius: 0.2}
start: [0.66, 2.805, 1.65]
goals:
  - [2.805, 0.66, 1.65]
planner: {kind: raycast, samples: 300, seed: 0}
"""


def alias_bomb(levels: int, width: int = 10) -> str:
    """A YAML alias bomb of ``width ** levels`` leaves in a few hundred bytes."""
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * width)}]")
    return "\n".join(lines) + "\n"


@pytest.fixture
def room(tmp_path: Path) -> Path:
    (tmp_path / "studio-map.yaml").write_text(STUDIO_MAP)
    (tmp_path / "m.yaml").write_text(MISSION)
    return tmp_path


def refused(call: Callable[[], Any], *, seconds: float = 2.0, peak_mb: float = 32.0) -> str:
    """The one-line ``InputError`` of ``call``, which must come within ``seconds`` and
    ``peak_mb`` MB of Python allocations."""
    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        with pytest.raises(InputError) as exc:
            call()
        took = time.perf_counter() - t0
        peak = tracemalloc.get_traced_memory()[1] / 1e6
    finally:
        tracemalloc.stop()
    message = str(exc.value)
    assert "\n" not in message and message, message
    assert took < seconds, (took, message)
    assert peak < peak_mb, (peak, message)
    return message


# ---------------------------------------------------------------- row 1: alias bomb


def test_row1_an_alias_bomb_in_a_mission_is_refused_before_it_is_expanded(room: Path) -> None:
    for levels in (7, 8, 9):
        text = MISSION.replace("start: [0.66, 2.805, 1.65]\n", "") + alias_bomb(levels).replace(
            f"a{levels - 1}: ", "start: ")
        assert len(text) < 1000  # the 567-byte class
        message = refused(lambda t=text: load_mission_text(t, str(room), "<load yaml>"),
                          seconds=0.5)
        assert f"more than {limits.MAX_YAML_NODES} nodes after alias expansion" in message


def test_row1_aliases_within_the_budget_still_work() -> None:
    data = load_yaml("p: &p [1, 2, 3]\nq: *p\n", "s.yaml")
    assert data["q"] == [1, 2, 3]


def test_row1_show_never_walks_an_expanded_structure() -> None:
    """``show_value`` of a structure standing for 10^9 leaves (shared references) is instant."""
    leaf: list[Any] = ["x"] * 10
    for _ in range(8):
        leaf = [leaf] * 10
    t0 = time.perf_counter()
    text = show_value(leaf)
    assert time.perf_counter() - t0 < 0.01 and len(text) < 80, text
    message = refused(lambda: Fields({"start": leaf}, "m.yaml").point("start"), seconds=0.05)
    assert message.startswith("m.yaml: start: expected [x, y, z] in metres, got [[...]")


def test_row1_a_recursive_alias_is_refused() -> None:
    assert "recursive alias" in refused(lambda: load_yaml("a: &a [1, *a]\n", "s.yaml"))


# ---------------------------------------------------------------- row 8: voxel budget


def _npz_with_header(path: Path, arrays: dict[str, tuple[str, tuple[int, ...], bytes]]) -> None:
    """An .npz whose members carry the given .npy headers (dtype, shape) and raw data, so a
    header can claim far more than the file holds."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for key, (dtype, shape, data) in arrays.items():
            buf = io.BytesIO()
            np.lib.format.write_array_header_1_0(
                buf, {"descr": dtype, "fortran_order": False, "shape": shape})
            z.writestr(f"{key}.npy", buf.getvalue() + data)


VECTORS = {"origin": ("<f8", (3,), np.zeros(3).tobytes()),
           "resolution": ("<f8", (3,), np.full(3, 0.1).tobytes())}


def test_row8_an_npz_of_1000_cubed_voxels_is_refused_from_its_header(tmp_path: Path) -> None:
    path = tmp_path / "huge.npz"
    # 10^9 voxels of zeros compress to ~1 MB; here the data is not even there
    _npz_with_header(path, {"occupancy": ("|b1", (1000, 1000, 1000), b""), **VECTORS})
    message = refused(lambda: load_map(str(path)), seconds=0.5, peak_mb=4)
    assert message == (f"{path}: occupancy: shape (1000, 1000, 1000) gives 1e+09 voxels "
                       "(limit 2e+08)")


def test_row8_the_memory_budget_counts_the_stored_dtype(tmp_path: Path) -> None:
    path = tmp_path / "wide.npz"
    _npz_with_header(path, {"occupancy": ("<f8", (400, 400, 400), b""), **VECTORS})
    message = refused(lambda: load_map(str(path)), seconds=0.5, peak_mb=4)
    assert f"above the limit {limits.MAX_MAP_ARRAY_BYTES} bytes" in message


def test_row8_a_yaml_map_has_the_same_voxel_budget(tmp_path: Path) -> None:
    text = "resolution: 0.001\nbounds: {min: [0, 0, 0], max: [3, 3, 3]}\n"
    message = refused(lambda: parse_yaml_map(text, "map.yaml"), seconds=0.5)
    assert message == ("map.yaml:1: resolution: (0.001, 0.001, 0.001) gives 2.7e+10 voxels "
                       "(limit 2e+08)")


def test_row8_a_samples_override_has_the_mission_files_bound(room: Path) -> None:
    mission = load_mission(room / "m.yaml")
    message = refused(lambda: plan_mission(mission, samples=100_000_000), seconds=0.5)
    assert message == "samples: 100000000 is above the limit 200000"
    # through the CLI: exit 2, before any planning
    assert main(["plan", str(room / "m.yaml"), "--samples", "100000000"]) == 2


# ---------------------------------------------------------------- row 9: odd .npz files


def _save(path: Path, **arrays: Any) -> Path:
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)
    return path


@pytest.mark.parametrize("make, expected", [
    (lambda p: _save(p, occupancy=np.zeros((2, 2, 2), dtype=[("a", "u1"), ("b", "f4")]),
                     origin=np.zeros(3), resolution=np.ones(3)),
     "occupancy: expected an array of numbers or booleans, got dtype structured"),
    (lambda p: _save(p, occupancy=np.full((2, 2, 2), "free"), origin=np.zeros(3),
                     resolution=np.ones(3)),
     "occupancy: expected an array of numbers or booleans, got dtype <U4"),
    (lambda p: _save(p, occupancy=np.zeros((2, 2, 2), dtype=bool), origin=np.array(["a"] * 3),
                     resolution=np.ones(3)),
     "origin: expected an array of numbers or booleans, got dtype <U1"),
    (lambda p: (np.save(p.with_suffix(".npy"), np.zeros((2, 2, 2), dtype=bool)),
                p.with_suffix(".npy").rename(p)),
     "not an .npz map (a zip of .npy arrays)"),
    (lambda p: p.write_bytes(b"PK\x03\x04" + os.urandom(200)),
     "not an .npz map (a zip of .npy arrays)"),
    (lambda p: zipfile.ZipFile(p, "w").writestr("occupancy.npy", b"garbage, not an array"),
     "not a readable .npz map"),
    (lambda p: _npz_with_header(p, {"occupancy": ("|b1", (4, 4, 4), b"\x01" * 10), **VECTORS}),
     "occupancy: array data does not match its header (4, 4, 4)"),
    (lambda p: _save(p, occupancy=np.zeros((2, 2, 2)), origin=np.zeros(30),
                     resolution=np.ones(3)),
     "origin: expected at most 3 numbers, got shape (30,)"),
])
def test_row9_odd_npz_files_are_one_line_input_errors(tmp_path: Path, make, expected) -> None:
    path = tmp_path / "odd.npz"
    make(path)
    message = refused(lambda: load_map(str(path)))
    assert message.startswith(f"{path}: ") and expected in message, message


def test_row9_string_occupancy_is_never_read_as_all_occupied(tmp_path: Path) -> None:
    path = _save(tmp_path / "s.npz", occupancy=np.full((2, 2, 2), "0"), origin=np.zeros(3),
                 resolution=np.ones(3))
    refused(lambda: load_map(str(path)))


def test_row9_a_numeric_npz_still_loads_non_zero_as_occupied(tmp_path: Path) -> None:
    occ = np.zeros((3, 4, 5), dtype=np.uint8)
    occ[1, 2, 3] = 7
    path = _save(tmp_path / "ok.npz", occupancy=np.asfortranarray(occ), origin=np.zeros(3),
                 resolution=np.array([0.5]))
    g = load_map(str(path))
    assert g.shape == (3, 4, 5) and np.argwhere(g.occupied).tolist() == [[1, 2, 3]]


def test_row9_the_cli_exits_2_on_a_bad_npz(room: Path) -> None:
    (room / "bad.npz").write_bytes(b"not a zip")
    (room / "n.yaml").write_text(MISSION.replace("studio-map.yaml", "bad.npz"))
    assert main(["plan", str(room / "n.yaml")]) == 2


# ---------------------------------------------------------------- row 10: size before reading


def _sparse(path: Path, size: int, head: bytes = b"") -> Path:
    with open(path, "wb") as fh:
        fh.write(head)
        fh.truncate(size)
    return path


def test_row10_a_2_gb_mission_is_refused_without_reading_it(tmp_path: Path) -> None:
    path = _sparse(tmp_path / "big.yaml", 2 << 30, MISSION.encode())
    message = refused(lambda: load_mission(path), seconds=0.1, peak_mb=1)
    assert message == (f"{path}: mission file of {2 << 30} bytes is above the limit "
                       f"{limits.MAX_TEXT_FILE_BYTES} bytes")


def test_row10_a_200_mb_comment_is_refused_at_once(room: Path) -> None:
    path = _sparse(room / "comment.yaml", 200 << 20, (MISSION + "# ").encode())
    refused(lambda: load_mission(path, allowed_dirs=[room]), seconds=0.1, peak_mb=1)
    # the same text sent inline is refused before it is parsed
    text = MISSION + "#" + "x" * (limits.MAX_YAML_TEXT_CHARS + 1)
    message = refused(lambda: load_mission_text(text, str(room), "<load yaml>"), seconds=0.1,
                      peak_mb=1)
    assert message.startswith("<load yaml>: ") and "above the limit" in message


# ---------------------------------------------------------------- rows 13, 14: opening files


def _swapper(stop: threading.Event, swap: Callable[[], None]) -> threading.Thread:
    def run() -> None:
        while not stop.is_set():
            swap()
    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t


@pytest.fixture
def outside(tmp_path: Path) -> Path:
    out = tmp_path / "outside"
    out.mkdir()
    (out / "studio-map.yaml").write_text(STUDIO_MAP)
    (out / "m.yaml").write_text(MISSION.replace("name: inside", "name: outside-secret"))
    return out


def _loads(path: Path, allowed: list[Path], tries: int) -> Iterator[str]:
    for _ in range(tries):
        try:
            yield load_mission(path, allowed_dirs=allowed).name
        except InputError as exc:
            assert "\n" not in str(exc) and "outside-secret" not in str(exc)
            yield "refused"


def test_row13_a_symlink_swapped_during_the_load_never_reads_the_outside_file(
    tmp_path: Path, outside: Path,
) -> None:
    inside = tmp_path / "inside"
    inside.mkdir()
    (inside / "studio-map.yaml").write_text(STUDIO_MAP)
    target = inside / "m.yaml"
    regular, link = inside / "regular.yaml", inside / "link.yaml"
    regular.write_text(MISSION)
    link.symlink_to(outside / "m.yaml")

    def swap() -> None:  # target: the regular file, then a symbolic link out, atomically
        os.link(regular, inside / "tmp")
        os.replace(inside / "tmp", target)
        os.symlink(outside / "m.yaml", inside / "tmp")
        os.replace(inside / "tmp", target)

    stop = threading.Event()
    swapper = _swapper(stop, swap)
    try:
        names = list(_loads(target, [inside], 400))
    finally:
        stop.set()
        swapper.join()
    assert "outside-secret" not in names
    assert names.count("inside") + names.count("refused") == 400


def test_row13_a_directory_swapped_for_a_link_is_caught_on_the_opened_file(
    tmp_path: Path, outside: Path,
) -> None:
    """``O_NOFOLLOW`` guards only the last component: the opened descriptor's real path is
    what is checked, so a directory on the way swapped for a link out is caught too."""
    inside = tmp_path / "inside"
    (inside / "real").mkdir(parents=True)
    (inside / "real" / "studio-map.yaml").write_text(STUDIO_MAP)
    (inside / "real" / "m.yaml").write_text(MISSION)
    (inside / "out").symlink_to(outside)
    (inside / "real-link").symlink_to(inside / "real")

    def swap() -> None:
        for name in ("out", "real-link"):
            os.symlink(inside / name, inside / "tmp")
            os.replace(inside / "tmp", inside / "d")

    stop = threading.Event()
    swapper = _swapper(stop, swap)
    try:
        names = list(_loads(inside / "d" / "m.yaml", [inside], 400))
    finally:
        stop.set()
        swapper.join()
    assert "outside-secret" not in names


def test_row13_a_final_symbolic_link_is_refused_under_allowed_directories(room: Path) -> None:
    (room / "link.yaml").symlink_to(room / "m.yaml")
    message = refused(lambda: load_mission(room / "link.yaml", allowed_dirs=[room]))
    assert message == (f"{room}/link.yaml: is a symbolic link; a mission file is read only "
                       "as a regular file")
    assert load_mission(room / "link.yaml").name == "inside"  # the CLI follows the user's links


def test_row14_a_fifo_a_device_or_a_directory_is_refused_without_blocking(room: Path) -> None:
    os.mkfifo(room / "fifo.yaml")  # nobody ever writes it: a blocking open would hang
    cases = [(lambda: load_mission(room / "fifo.yaml", allowed_dirs=[room]), "is a FIFO"),
             (lambda: load_mission(room / "fifo.yaml"), "is a FIFO"),
             (lambda: read_text_file("/dev/zero", "mission"), "is a character device"),
             (lambda: load_mission(room, allowed_dirs=[room]), "is a directory")]
    for call, expected in cases:
        result: list[str] = []
        t = threading.Thread(target=lambda c=call, r=result: r.append(refused(c)), daemon=True)
        t.start()
        t.join(2.0)
        assert not t.is_alive() and result and expected in result[0], result
    # a map that is a FIFO is refused the same way, .yaml or .npz
    for name in ("fifo.yaml", "fifo.npz"):
        if not (room / name).exists():
            os.mkfifo(room / name)
        (room / "n.yaml").write_text(MISSION.replace("studio-map.yaml", name))
        message = refused(lambda: load_mission(room / "n.yaml", allowed_dirs=[room]))
        assert message.endswith(f"{name}: is a FIFO, expected a regular map file"), message


# ---------------------------------------------------------------- row 15: no file content


def test_row15_an_unknown_key_in_a_loaded_file_is_named_by_position_not_content(
    room: Path,
) -> None:
    (room / "k.yaml").write_text(MISSION.replace("vehicle:", "password-hunter2:"))
    message = refused(lambda: load_mission(room / "k.yaml", allowed_dirs=[room]))
    assert message == (f"{room}/k.yaml:4: document: key 4: unknown key (not shown); expected "
                       "one of name, map, tether, vehicle, start, goals, acceptance_radius, "
                       "planner, reel_path")
    (room / "v.yaml").write_text(MISSION.replace("max_length: 8.0", "max_length: hunter2"))
    message = refused(lambda: load_mission(room / "v.yaml", allowed_dirs=[room]))
    assert message == (f"{room}/v.yaml:3: tether.max_length: expected a number, got a value "
                       "not shown")
    # the map a loaded mission names: its content is not shown either
    secret_map = STUDIO_MAP.replace("obstacles:", "hunter2: 1\nobstacles:")
    (room / "secret-map.yaml").write_text(secret_map)
    (room / "s.yaml").write_text(MISSION.replace("studio-map.yaml", "secret-map.yaml"))
    message = refused(lambda: load_mission(room / "s.yaml", allowed_dirs=[room]))
    assert "hunter2" not in message and "unknown key (not shown)" in message
    # a YAML syntax error quoting the file's text
    (room / "y.yaml").write_text("a: *hunter2\n")
    message = refused(lambda: load_mission(room / "y.yaml", allowed_dirs=[room]))
    assert "hunter2" not in message, message


def test_row15_the_users_own_files_and_text_are_still_named() -> None:
    """On the CLI (no allowed directories) and for YAML sent inline the text is the user's:
    the unknown key is named as written (``docs/reliability.md`` §3)."""
    with pytest.raises(InputError, match="m.yaml:1: vehicel: unknown key"):
        load_mission_text("vehicel: 1\n", ".", "m.yaml")


# ---------------------------------------------------------------- row 16: deep nesting


@pytest.mark.parametrize("text", [
    "[" * 100_000 + "]" * 100_000,
    "{a: " * 100_000 + "1" + "}" * 100_000,
    "- " * 100_000 + "x\n",
    "".join(f"{' ' * i}a:\n" for i in range(1_000)),
])
def test_row16_yaml_nested_100000_deep_is_one_line(text: str) -> None:
    message = refused(lambda: load_yaml(text, "deep.yaml"), seconds=2.0)
    assert message.startswith("deep.yaml:") and (
        f"nested deeper than {limits.MAX_NESTING_DEPTH} levels" in message)


def test_row16_json_nested_100000_deep_is_refused_before_json_parses_it() -> None:
    for text in ("[" * 100_000 + "]" * 100_000, '{"a":' * 100_000 + "1" + "}" * 100_000):
        message = refused(lambda t=text: limits.check_json_depth(t, "plan.json"), seconds=1.0)
        assert message == f"plan.json: nested deeper than {limits.MAX_NESTING_DEPTH} levels"
    ok = json.dumps({"a": [[1, 2, "[" * 100 + '\\"{' * 100]]})
    limits.check_json_depth(ok, "plan.json")  # brackets inside strings do not count


# ---------------------------------------------------------------- row 19: 1e-4


@pytest.mark.parametrize("written, value", [
    ("1e-4", 1e-4), ("1E-4", 1e-4), ("2.5e-4", 2.5e-4), ("1.0e-4", 1e-4), ("+1e-4", 1e-4),
    (".5e-3", 5e-4),
])
def test_row19_exponent_floats_read_as_the_number_the_user_meant(written: str,
                                                                   value: float) -> None:
    text = (f"resolution: {written}\n"
            f"bounds: {{min: [0, 0, 0], max: [{10 * value!r}, 0.001, 0.001]}}\n")
    g = parse_yaml_map(text, "map.yaml")
    assert g.resolution_m[0] == pytest.approx(value)
    assert load_yaml(f"a: {written}\n", "a.yaml")["a"] == pytest.approx(value)


def test_row19_quoted_or_non_numbers_stay_strings() -> None:
    data = load_yaml("a: '1e-4'\nb: 1e\nc: e5\nd: 1e4x\n", "a.yaml")
    assert data == {"a": "1e-4", "b": "1e", "c": "e5", "d": "1e4x"}
    assert load_yaml("a: 1e4\n", "a.yaml")["a"] == 1e4
