"""Fuzzing the input parsers: every bad map or mission raises ``InputError`` whose one-line
message names the file and the field. Nothing else escapes: no ``OverflowError``, no YAML
reader error, no traceback. Command payloads to the real daemon are fuzzed in
``tests/test_fuzz_commands.py``.

Three kinds of input, each with a moderate example count (the suite stays fast):

* arbitrary text, and random YAML documents of random shape;
* a valid document with one *targeted* mutation (a value of the wrong type, a deleted key, an
  unknown key added): the error must name exactly that field or its enclosing one;
* a valid document with one value replaced by an arbitrary value: the error, if any, must
  name a field of the schema.
"""

from __future__ import annotations

import copy
import re
import shutil
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, assume, event, given, note, settings
from hypothesis import strategies as st

from missiond.config import parse_config
from missiond.mission import load_mission_text, parse_yaml_map
from missiond.yamlio import load_yaml
from planners.errors import InputError

REPO = Path(__file__).resolve().parent.parent
MAP_SOURCE = "fuzz-map.yaml"
MISSION_SOURCE = "fuzz-mission.yaml"

VALID_MAP: dict[str, Any] = {
    "name": "studio",
    "resolution": [0.33, 0.33, 0.297],
    "bounds": {"min": [0.0, 0.0, 0.0], "max": [3.3, 3.3, 2.97]},
    "obstacles": [
        {"name": "cardboard shaft", "box": {"min": [1.32, 1.32, 0.0], "max": [1.65, 1.65, 2.97]}},
    ],
}
VALID_MISSION: dict[str, Any] = {
    "name": "studio-relaxation",
    "map": "studio-map.yaml",
    "tether": {"origin": [0.05, 0.05, 0.05], "max_length": 8.0},
    "vehicle": {"radius": 0.2},
    "start": [0.165, 0.165, 0.66],
    "goals": [[2.97, 3.135, 2.31], [0.165, 3.135, 1.98]],
    "acceptance_radius": 0.4,
    "planner": {"kind": "contact", "samples": 1000, "seed": 0, "relaxation": "paper"},
}
# keys whose absence is not an error (they have defaults)
OPTIONAL = {"name", "obstacles", "obstacles[0].name", "vehicle", "vehicle.radius",
            "acceptance_radius", "planner", "planner.kind", "planner.samples", "planner.seed",
            "planner.relaxation"}

FIELD = r"[A-Za-z_][\w-]*(\[\d+\])?(\.[A-Za-z_][\w-]*(\[\d+\])?)*"
# "<source>[:line]: <field>: <what>": the shape of every field error
FIELD_ERROR = re.compile(rf"^(?P<src>[^:]+)(:\d+)?: (?P<field>{FIELD}): \S")
# an unknown key is named as written (any text; quoted when odd)
UNKNOWN_KEY = re.compile(r"^[^:]+(:\d+)?: (?P<field>.+): unknown key; expected one of ")
# errors about the text itself rather than a field (they name the line)
TEXT_ERROR = re.compile(r"^[^:]+(:\d+)?: (YAML syntax error|YAML error|keys must be strings)")

# numbers chosen to hit the edges without allocating huge grids: zero, negatives, denormals,
# non-finite, beyond float range as an integer, and ordinary ones
EDGE_NUMBERS = st.sampled_from(
    [0, -1, 1, 3, 0.5, -0.5, 1e-9, 5e-324, 1e308, -1e308, 10**400, -(10**400),
     float("nan"), float("inf"), float("-inf"), 2**63, 0.0, -0.0]
)
SCALARS = st.one_of(
    st.none(), st.booleans(), EDGE_NUMBERS,
    st.text(max_size=12), st.sampled_from(["", "contact", "raycast", "paper", "~", "null"]),
)
JUNK = st.recursive(
    SCALARS,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4),
        st.dictionaries(st.text(max_size=8), inner, max_size=3),
    ),
    max_leaves=8,
)

FUZZ_SETTINGS = settings(max_examples=150, deadline=None,
                         suppress_health_check=[HealthCheck.too_slow])


@pytest.fixture(scope="module")
def mission_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("missions")
    shutil.copy(REPO / "configs" / "studio-map.yaml", d / "studio-map.yaml")
    return d


# ------------------------------------------------------------------------ helpers


Path_ = tuple[str | int, ...]


def paths(doc: Any, prefix: Path_ = ()) -> list[Path_]:
    out: list[Path_] = []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out.append((*prefix, k))
            out.extend(paths(v, (*prefix, k)))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out.append((*prefix, i))
            out.extend(paths(v, (*prefix, i)))
    return out


def dotted(path: Path_) -> str:
    s = ""
    for p in path:
        s += f"[{p}]" if isinstance(p, int) else (f".{p}" if s else p)
    return s


def ancestors(path: Path_) -> set[str]:
    return {dotted(path[:n]) for n in range(1, len(path) + 1)}


def get(doc: Any, path: Path_) -> Any:
    for p in path:
        doc = doc[p]
    return doc


def put(doc: Any, path: Path_, value: Any) -> None:
    get(doc, path[:-1])[path[-1]] = value


def wrong_type_for(value: Any) -> st.SearchStrategy[Any]:
    """Values of a type the schema never accepts where ``value`` stands."""
    if isinstance(value, bool):
        return st.one_of(st.text(max_size=5), st.lists(EDGE_NUMBERS, max_size=2))
    if isinstance(value, int | float):
        return st.one_of(st.none(), st.booleans(), st.text(min_size=1, max_size=5).filter(
            lambda s: not _yaml_number(s)), st.dictionaries(st.text(max_size=3), SCALARS,
                                                            max_size=2))
    if isinstance(value, str):
        return st.one_of(st.none(), EDGE_NUMBERS, st.booleans(), st.lists(SCALARS, max_size=3),
                         st.dictionaries(st.text(max_size=3), SCALARS, max_size=2))
    if isinstance(value, list):
        return st.one_of(st.none(), st.text(max_size=5), EDGE_NUMBERS,
                         st.dictionaries(st.text(max_size=3), SCALARS, max_size=2))
    return st.one_of(st.none(), st.text(max_size=5), EDGE_NUMBERS, st.lists(SCALARS, max_size=3))


def _yaml_number(s: str) -> bool:
    """Would this text, dumped as a plain scalar, come back a number? Asked of missiond's own
    loader: it reads YAML 1.2 floats (``1E1``) that PyYAML's dumper leaves unquoted."""
    try:
        return isinstance(load_yaml(s, "probe"), int | float)
    except InputError:
        return False


def dump(doc: Any) -> str:
    return yaml.safe_dump(doc, sort_keys=False, allow_unicode=True)


def check_error(exc: InputError, source: str) -> str | None:
    """Assert the message shape; returns the field it names (None for a text-level error)."""
    msg = str(exc)
    assert "\n" not in msg, msg
    assert msg.startswith(source), msg
    assert "Traceback" not in msg
    if TEXT_ERROR.match(msg):
        return None
    m = UNKNOWN_KEY.match(msg) or FIELD_ERROR.match(msg)
    assert m is not None, f"no field named in: {msg}"
    return m.group("field")


def parse(kind: str, text: str, mission_dir: Path) -> Any:
    if kind == "map":
        return parse_yaml_map(text, MAP_SOURCE)
    return load_mission_text(text, base_dir=str(mission_dir), source=MISSION_SOURCE)


def source_of(kind: str) -> str:
    return MAP_SOURCE if kind == "map" else MISSION_SOURCE


def valid_doc(kind: str) -> dict[str, Any]:
    return copy.deepcopy(VALID_MAP if kind == "map" else VALID_MISSION)


def known_top_keys(kind: str) -> set[str]:
    return set(valid_doc(kind)) | {"document"}


# -------------------------------------------------------------------------- tests


@pytest.mark.parametrize("kind", ["map", "mission"])
def test_the_unmutated_documents_are_valid(kind: str, mission_dir: Path) -> None:
    parse(kind, dump(valid_doc(kind)), mission_dir)


@pytest.mark.parametrize("kind", ["map", "mission"])
@FUZZ_SETTINGS
@given(text=st.one_of(st.text(max_size=200), st.binary(max_size=100).map(
    lambda b: b.decode("latin-1"))))
def test_arbitrary_text_raises_input_error_or_parses(kind: str, text: str,
                                                     mission_dir: Path) -> None:
    try:
        parse(kind, text, mission_dir)
    except InputError as exc:
        check_error(exc, source_of(kind))


@pytest.mark.parametrize("kind", ["map", "mission"])
@FUZZ_SETTINGS
@given(doc=JUNK)
def test_random_yaml_documents_raise_input_error_naming_a_field(kind: str, doc: Any,
                                                                mission_dir: Path) -> None:
    try:
        parse(kind, dump(doc), mission_dir)
    except InputError as exc:
        field = check_error(exc, source_of(kind))
        note(str(exc))
        if field is not None and isinstance(doc, dict):
            # an unknown key is named as the YAML text spells it (which is not always the
            # key the dumper was given: YAML folds some line-break characters)
            if not UNKNOWN_KEY.match(str(exc)):
                assert re.split(r"[.\[]", field)[0] in known_top_keys(kind), str(exc)


@pytest.mark.parametrize("kind", ["map", "mission"])
@FUZZ_SETTINGS
@given(data=st.data())
def test_a_wrong_type_anywhere_is_named_by_its_field(kind: str, data: st.DataObject,
                                                     mission_dir: Path) -> None:
    doc = valid_doc(kind)
    path = data.draw(st.sampled_from(paths(doc)), label="path")
    wrong = wrong_type_for(get(doc, path))
    if kind == "map" and path == ("resolution",):  # a scalar resolution is valid too
        wrong = st.one_of(st.none(), st.booleans(), st.text(max_size=5).filter(
            lambda s: not _yaml_number(s)), st.dictionaries(st.text(max_size=3), SCALARS,
                                                            max_size=2))
    value = data.draw(wrong, label="value")
    put(doc, path, value)
    with pytest.raises(InputError) as exc:
        parse(kind, dump(doc), mission_dir)
    field = check_error(exc.value, source_of(kind))
    note(str(exc.value))
    assert field in ancestors(path), f"{dotted(path)} mutated, message: {exc.value}"


@pytest.mark.parametrize("kind", ["map", "mission"])
@FUZZ_SETTINGS
@given(data=st.data())
def test_a_missing_required_key_is_named(kind: str, data: st.DataObject,
                                         mission_dir: Path) -> None:
    doc = valid_doc(kind)
    keyed = [p for p in paths(doc) if isinstance(p[-1], str)]
    path = data.draw(st.sampled_from(keyed), label="path")
    del get(doc, path[:-1])[path[-1]]
    try:
        parse(kind, dump(doc), mission_dir)
    except InputError as exc:
        check_error(exc, source_of(kind))
        assert f"{dotted(path)}: missing (required)" in str(exc) or dotted(path) in OPTIONAL, (
            str(exc))
    else:
        assert dotted(path) in OPTIONAL, f"{dotted(path)} deleted and still accepted"


# keys of [a-z_]{1,10}, drawn as text: from_regex rejected a sixth of its examples itself
KEYS = st.text(alphabet="abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=10)


@pytest.mark.parametrize("kind", ["map", "mission"])
@FUZZ_SETTINGS
@given(data=st.data(), key=KEYS, value=SCALARS)
def test_an_unknown_key_is_named(kind: str, data: st.DataObject, key: str, value: Any,
                                 mission_dir: Path) -> None:
    doc = valid_doc(kind)
    dicts: list[Path_] = [()] + [p for p in paths(doc) if isinstance(get(doc, p), dict)]
    where = data.draw(st.sampled_from(dicts), label="mapping")
    target = get(doc, where)
    assume(key not in target)  # a key the mapping has is no unknown key
    target[key] = value
    with pytest.raises(InputError) as exc:
        parse(kind, dump(doc), mission_dir)
    expected = dotted((*where, key))
    assert f": {expected}: unknown key; expected one of " in str(exc.value), str(exc.value)


@pytest.mark.parametrize("kind", ["map", "mission"])
@FUZZ_SETTINGS
@given(data=st.data())
def test_any_value_anywhere_is_accepted_or_refused_naming_a_schema_field(
    kind: str, data: st.DataObject, mission_dir: Path
) -> None:
    doc = valid_doc(kind)
    path = data.draw(st.sampled_from(paths(doc)), label="path")
    put(doc, path, data.draw(JUNK, label="value"))
    try:
        parse(kind, dump(doc), mission_dir)
    except InputError as exc:
        field = check_error(exc, source_of(kind))
        note(str(exc))
        assert field is not None
        top = re.split(r"[.\[]", field)[0]
        assert top in known_top_keys(kind), str(exc)


def test_integers_beyond_float_range_are_input_errors_not_overflow(mission_dir: Path) -> None:
    doc = valid_doc("map")
    doc["bounds"]["max"][0] = 10**400
    with pytest.raises(InputError, match=r"bounds\.max: expected finite numbers"):
        parse("map", dump(doc), mission_dir)
    doc = valid_doc("mission")
    doc["tether"]["max_length"] = 10**400
    with pytest.raises(InputError, match=r"tether\.max_length: expected a finite number"):
        parse("mission", dump(doc), mission_dir)


def test_control_characters_are_input_errors_not_reader_errors(mission_dir: Path) -> None:
    with pytest.raises(InputError, match=r"^fuzz-map\.yaml: YAML error: unacceptable character"):
        parse("map", "name: \x00studio\n", mission_dir)


# ------------------------------------------------------------------ the daemon config

CONFIG_SOURCE = "fuzz-missiond.yaml"


def _shipped_config() -> dict[str, Any]:
    doc = yaml.safe_load((REPO / "configs" / "missiond.yaml").read_text())
    assert isinstance(doc, dict)
    return doc


def test_the_shipped_daemon_config_is_valid() -> None:
    parse_config(dump(_shipped_config()), CONFIG_SOURCE)


@FUZZ_SETTINGS
@given(text=st.text(max_size=200))
def test_daemon_config_arbitrary_text_raises_input_error_or_parses(text: str) -> None:
    try:
        parse_config(text, CONFIG_SOURCE)
    except InputError as exc:
        check_error(exc, CONFIG_SOURCE)


@FUZZ_SETTINGS
@given(data=st.data())
def test_daemon_config_any_value_anywhere_is_accepted_or_refused_naming_a_field(
    data: st.DataObject,
) -> None:
    doc = _shipped_config()
    path = data.draw(st.sampled_from(paths(doc)), label="path")
    put(doc, path, data.draw(JUNK, label="value"))
    try:
        parse_config(dump(doc), CONFIG_SOURCE)
        event("accepted")  # the junk drawn can be a valid value (a number, a name)
    except InputError as exc:
        event("refused")
        field = check_error(exc, CONFIG_SOURCE)
        note(str(exc))
        assert field is not None
        if not UNKNOWN_KEY.match(str(exc)):
            assert re.split(r"[.\[]", field)[0] in set(_shipped_config()), str(exc)
