"""Fuzzing every command verb of the real daemon over a real Zenoh session on loopback.

Payloads are bad by construction: not JSON, JSON that is not an object, an object with an
unknown argument, or a known argument with a value of the wrong type or range (including
``NaN`` and ``Infinity``, which Python's JSON reader accepts). Every reply must be one JSON
object ``{"ok": false, "error": "..."}`` whose error names the verb and the argument at fault;
no reply may be missing; the daemon must stay alive, answer ``status``, and be in the state it
started in (no bad payload changes anything).
"""

from __future__ import annotations

import json
import re
import time
from typing import Any

from hypothesis import HealthCheck, given, note, settings
from hypothesis import strategies as st

from missiond.daemon.api import OVERRIDE_ACTIONS, VERBS
from missiond.daemon.failsafe import FAULT_NAMES
from missiond.wire.contract import cmd_key

ARGS = {"status": (), "load": ("path", "yaml"), "plan": ("wait_s",), "start": (), "pause": (),
        "resume": (), "abort": (), "land": ("emergency",), "goto": ("target", "wait_s"),
        "override": ("fault", "action"), "map": ("path", "yaml", "npz_b64", "wait_s")}
REPLY_TIMEOUT_S = 10.0

JSON_SCALARS = st.one_of(
    st.none(), st.booleans(), st.integers(-(10**30), 10**30),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=20),
)
JSON_VALUES = st.recursive(
    JSON_SCALARS,
    lambda inner: st.one_of(st.lists(inner, max_size=4),
                            st.dictionaries(st.text(max_size=8), inner, max_size=3)),
    max_leaves=10,
)
# an argument name no verb takes
UNKNOWN_ARG = st.text(min_size=1, max_size=12).filter(
    lambda k: k not in {a for args in ARGS.values() for a in args})
NOT_A_POINT = st.one_of(
    JSON_SCALARS,
    st.lists(st.floats(-10, 10), max_size=6).filter(lambda v: len(v) != 3),
    st.lists(st.one_of(st.text(max_size=3), st.none(), st.booleans()), min_size=3, max_size=3),
    st.tuples(st.floats(allow_nan=True, allow_infinity=True).filter(
        lambda x: x != x or abs(x) == float("inf")), st.floats(0, 1), st.floats(0, 1)).map(list),
    st.dictionaries(st.text(max_size=3), JSON_SCALARS, max_size=2),
)
BAD_WAIT = st.one_of(
    st.none(), st.booleans(), st.text(max_size=5), st.lists(st.integers(), max_size=2),
    st.floats(max_value=-1e-9), st.floats(min_value=60.000001),
    st.just(float("nan")), st.just(float("inf")),
)
BAD_PATH = st.one_of(st.none(), st.booleans(), st.integers(), st.floats(), st.just(""),
                     st.lists(st.text(max_size=3), max_size=2))
# mission YAML that cannot be valid (it names no map file that exists)
BAD_YAML = st.one_of(
    st.text(max_size=80),
    st.dictionaries(st.sampled_from(["name", "map", "tether", "start", "goals", "bogus"]),
                    JSON_VALUES, max_size=4).map(json.dumps),
)


def bad_payload(verb: str) -> st.SearchStrategy[tuple[bytes, str]]:
    """(payload bytes, what the error must mention)."""
    # (a payload of only white space counts as "no arguments", which is valid)
    raw = st.binary(min_size=1, max_size=40).filter(
        lambda b: bool(b.strip()) and not _is_json(b)).map(
        lambda b: (b, "payload is not JSON"))
    not_object = JSON_VALUES.filter(lambda v: not isinstance(v, dict)).map(
        lambda v: (json.dumps(v).encode(), "payload must be a JSON object"))
    unknown = st.tuples(UNKNOWN_ARG, JSON_VALUES).map(
        lambda kv: (json.dumps({kv[0]: kv[1]}).encode(), "unknown argument"))
    options = [raw, not_object, unknown]
    if verb == "goto":
        options += [
            NOT_A_POINT.map(lambda v: (json.dumps({"target": v}).encode(), "target")),
            BAD_WAIT.map(lambda w: (json.dumps({"target": [1, 1, 1], "wait_s": w}).encode(),
                                    "wait_s")),
            st.tuples(st.floats(-1e6, -0.01), st.floats(-1e6, 1e6), st.floats(-1e6, 1e6)).map(
                lambda p: (json.dumps({"target": list(p)}).encode(), "target")),
        ]
    if verb == "view":
        options += [
            NOT_A_POINT.filter(lambda v: v != "robot").map(
                lambda v: (json.dumps({"target": v}).encode(), "view: target")),
            st.just((b"{}", "view: missing target")),
            st.one_of(JSON_SCALARS.filter(lambda v: not isinstance(v, int | float)
                                          or isinstance(v, bool) or not 0.3 <= v <= 20),
                      st.floats(max_value=0.29), st.floats(min_value=20.01)).map(
                lambda v: (json.dumps({"target": "robot", "standoff_m": v}).encode(),
                           "view: standoff_m")),
            st.one_of(st.floats(), st.integers(max_value=-1), st.integers(min_value=101),
                      st.text(max_size=3), st.booleans()).map(
                lambda v: (json.dumps({"target": [1, 1, 1], "max_contacts": v}).encode(),
                           "view: max_contacts")),
            BAD_WAIT.map(lambda w: (json.dumps({"target": "robot", "wait_s": w}).encode(),
                                    "wait_s")),
            # well formed, but on the ground there is nothing to look from
            st.just((json.dumps({"target": "robot"}).encode(), "cannot view while loaded")),
        ]
    if verb == "override":
        options += [
            JSON_VALUES.filter(lambda v: not (isinstance(v, str) and v in FAULT_NAMES)).map(
                lambda v: (json.dumps({"fault": v}).encode(), "override: fault")),
            JSON_VALUES.filter(lambda v: not (isinstance(v, str) and v in OVERRIDE_ACTIONS)).map(
                lambda v: (json.dumps({"fault": "stale_sensors", "action": v}).encode(),
                           "override: action")),
            # well formed, but on the ground there is nothing to override
            st.just((json.dumps({"fault": "stale_sensors"}).encode(), "nothing to override")),
        ]
    if verb == "plan":
        options.append(BAD_WAIT.map(lambda w: (json.dumps({"wait_s": w}).encode(), "wait_s")))
    if verb == "load":
        options += [
            BAD_PATH.map(lambda p: (json.dumps({"path": p}).encode(), "path")),
            st.text(min_size=1, max_size=20).filter(lambda p: "\x00" not in p).map(
                lambda p: (json.dumps({"path": "no-such-dir/" + p}).encode(), "no-such-dir/")),
            BAD_YAML.filter(lambda y: bool(y.strip())).map(
                lambda y: (json.dumps({"yaml": y}).encode(), "<load yaml>")),
            st.sampled_from(["", " ", "\n"]).map(
                lambda y: (json.dumps({"yaml": y}).encode(), "load: yaml: expected")),
            st.just((json.dumps({"path": "a.yaml", "yaml": "x"}).encode(), "exactly one")),
            st.just((b"{}", "exactly one")),
        ]
    if verb == "map":
        options += [
            BAD_PATH.map(lambda p: (json.dumps({"path": p}).encode(), "map: path")),
            BAD_PATH.map(lambda p: (json.dumps({"npz_b64": p}).encode(), "map: npz_b64")),
            st.sampled_from(["", " ", "\n"]).map(
                lambda y: (json.dumps({"yaml": y}).encode(), "map: yaml: expected")),
            BAD_WAIT.map(lambda w: (json.dumps({"path": "m.yaml", "wait_s": w}).encode(),
                                    "wait_s")),
            st.just((json.dumps({"path": "a.yaml", "npz_b64": "x"}).encode(), "exactly one")),
            st.just((b"{}", "exactly one")),
        ]
    return st.one_of(*options)


def _is_json(b: bytes) -> bool:
    try:
        json.loads(b)
    except (ValueError, UnicodeDecodeError):
        return False
    return True


def query(session: Any, key: str, payload: bytes | None) -> list[bytes]:
    kwargs: dict[str, Any] = {"timeout": REPLY_TIMEOUT_S}
    if payload is not None:
        kwargs["payload"] = payload
    out = []
    for r in session.get(key, **kwargs):
        assert r.ok is not None, f"{key}: error reply {r.err.payload.to_string()}"
        out.append(r.ok.payload.to_bytes())
    return out


def check_reply(verb: str, bodies: list[bytes], mention: str) -> dict[str, Any]:
    assert len(bodies) == 1, f"{verb}: {len(bodies)} replies"
    body = json.loads(bodies[0])
    assert isinstance(body, dict)
    assert body.get("ok") is False, body
    err = body.get("error")
    assert isinstance(err, str) and err and "\n" not in err and "Traceback" not in err, body
    if "rate limited" in err or err.startswith("busy"):
        assert isinstance(body.get("retry_after_s"), int | float) or err.startswith("busy"), body
        return body
    # the field at fault is named (errors from a mission file name that file and its field,
    # e.g. "<load yaml>:1: a: unknown key ...", so the verb is not always the first word)
    assert mention in err, f"expected {mention!r} in {err!r}"
    return body


def test_every_bad_payload_to_every_verb_is_refused_naming_the_field(daemon) -> None:
    d = daemon()
    with d.client() as c:
        start = c.cmd("status")
        assert start["ok"]
        counts: dict[str, int] = {}

        @settings(max_examples=60, deadline=None, derandomize=False,
                  suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
        @given(data=st.data())
        def one_verb(verb: str, data: st.DataObject) -> None:
            payload, mention = data.draw(bad_payload(verb), label="payload")
            note(repr(payload))
            body = check_reply(verb, query(c.session, cmd_key(d.vehicle_id, verb), payload),
                               mention)
            counts[verb] = counts.get(verb, 0) + 1
            del body

        for verb in VERBS:
            one_verb(verb)
        assert set(counts) == set(VERBS)
        assert d.alive()
        end = c.cmd("status")
        assert end["ok"] and end["state"] == start["state"] == "loaded"
        assert end["reason"] == start["reason"]
        assert end["has_plan"] == start["has_plan"]


def test_unknown_verbs_are_refused_with_the_list_of_verbs(daemon) -> None:
    d = daemon()
    with d.client() as c:

        @settings(max_examples=60, deadline=None,
                  suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
        @given(verb=st.from_regex(re.compile(r"\A[a-z0-9_\-]{1,40}\Z")).filter(
            lambda v: v not in VERBS), payload=st.one_of(st.none(), st.binary(max_size=20)))
        def unknown(verb: str, payload: bytes | None) -> None:
            body = check_reply(verb, query(c.session, cmd_key(d.vehicle_id, verb), payload),
                               "expected one of status, load, map, plan")
            assert body["error"].startswith("unknown verb")

        unknown()
        assert c.cmd("status")["ok"]


def test_a_burst_of_concurrent_bad_queries_is_answered_in_full(daemon) -> None:
    d = daemon()
    n = 300
    with d.client() as c:
        t0 = time.monotonic()
        handlers = [
            c.session.get(cmd_key(d.vehicle_id, VERBS[i % len(VERBS)]),
                          payload=b"\xff not json", timeout=REPLY_TIMEOUT_S)
            for i in range(n)
        ]
        answered = 0
        for i, h in enumerate(handlers):
            bodies = [r.ok.payload.to_bytes() for r in h if r.ok is not None]
            check_reply(VERBS[i % len(VERBS)], bodies, "payload is not JSON")
            answered += 1
        elapsed = time.monotonic() - t0
        assert answered == n
        assert elapsed < REPLY_TIMEOUT_S
        assert c.cmd("status")["ok"]
    assert d.alive()
