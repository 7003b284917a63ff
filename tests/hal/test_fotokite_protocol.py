"""The Fotokite Pro line codec, byte for byte: round trips, the lab's exact lines, and garbage
that never raises."""

from __future__ import annotations

import math

import pytest
from hypothesis import event, given
from hypothesis import strategies as st

from hal import fotokite_protocol as fp

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
ints = st.integers(min_value=fp.INT32_MIN, max_value=fp.INT32_MAX)

telemetry = st.one_of(
    st.builds(fp.GSStatus, ints, finite, finite, finite),
    st.builds(fp.Pos, finite, finite, finite),
    st.builds(fp.Attitude, finite, finite, finite, finite),
    st.builds(fp.Gimbal, finite, finite, finite, finite),
    st.builds(fp.FlightStatus, ints, finite, finite, ints),
)

commands = st.one_of(
    st.builds(fp.pos, finite, finite, ints),
    st.builds(fp.pos_l, ints),
    st.builds(fp.pos_v, finite),
    st.builds(fp.pos_h, finite),
    st.builds(fp.yaw, finite),
    st.builds(fp.pset, ints, finite),
    st.sampled_from(fp.startup_sequence()),
    st.just(fp.Command("StartTakeoff")),
    st.just(fp.Command("MotorStop")),
)


@given(telemetry)
def test_every_telemetry_line_round_trips(msg: fp.Telemetry) -> None:
    line = fp.encode_telemetry(msg)
    assert line.endswith(b"\r\n")
    assert fp.decode_telemetry(line) == msg
    assert fp.encode_telemetry(fp.decode_telemetry(line)) == line  # type: ignore[arg-type]


@given(commands)
def test_every_command_line_round_trips(cmd: fp.Command) -> None:
    line = fp.encode_command(cmd)
    assert line.endswith(b"\n") and not line.endswith(b"\r\n")
    assert fp.decode_command(line) == cmd
    assert fp.encode_command(fp.decode_command(line)) == line  # type: ignore[arg-type]


@given(st.binary(max_size=400))
def test_garbage_never_raises(data: bytes) -> None:
    assert fp.decode_telemetry(data) is not None
    assert fp.decode_command(data) is not None
    splitter = fp.LineSplitter()
    for line in splitter.feed(data):
        assert len(line) <= fp.MAX_LINE_BYTES
        fp.decode_telemetry(line)


@given(telemetry, st.data())
def test_truncated_telemetry_is_malformed_or_a_different_valid_message(
    msg: fp.Telemetry, data: st.DataObject
) -> None:
    line = fp.encode_telemetry(msg).rstrip(b"\r\n")
    # any cut, from the last character to the whole line (the header included)
    cut = data.draw(st.integers(min_value=1, max_value=len(line)), label="cut")
    out = fp.decode_telemetry(line[:-cut])
    if cut == len(line):
        event("the whole line cut")
        assert out == fp.Text("")  # nothing left: an empty non-telemetry line
    else:
        event("cut inside the header" if b" " not in line[:-cut] else "cut inside the fields")
        # a cut inside the last number can still parse (1.25 -> 1.2): never the wrong type,
        # and never plain text (what is left still starts with the telemetry mark "!")
        assert isinstance(out, (fp.Malformed, type(msg))), out


@given(st.lists(telemetry, min_size=1, max_size=8), st.data())
def test_the_splitter_reassembles_lines_whatever_the_read_boundaries(
    msgs: list[fp.Telemetry], data: st.DataObject
) -> None:
    stream = b"".join(fp.encode_telemetry(m) for m in msgs)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=10)))
    splitter = fp.LineSplitter()
    lines: list[bytes] = []
    prev = 0
    for c in [*cuts, len(stream)]:
        lines += splitter.feed(stream[prev:c])
        prev = c
    assert [fp.decode_telemetry(x) for x in lines] == msgs
    assert splitter.pending() == b""


def test_the_labs_lines_decode_byte_for_byte() -> None:
    assert fp.decode_telemetry(b"!Pos 1.02,-0.53,1.7\r\n") == fp.Pos(1.02, -0.53, 1.7)
    assert fp.decode_telemetry(b"!GSStatus 10,123.5,24.1,-350\r\n") == fp.GSStatus(
        10, 123.5, 24.1, -350.0
    )
    assert fp.decode_telemetry(b"!FlightStatus 3,61.0,4.1,64") == fp.FlightStatus(3, 61.0, 4.1, 64)
    assert fp.decode_telemetry(b"!Param 117,10.0") == fp.Param("117,10.0")
    assert fp.decode_telemetry(b"nsh> ") == fp.Text("")
    assert fp.decode_telemetry(b"") == fp.Text("")  # a telemetry line cut to nothing
    assert fp.decode_telemetry(b"nsh> !Pos 1.0,0.5,0.0\r\n") == fp.Pos(1.0, 0.5, 0.0)
    assert fp.encode_command(fp.pos(0.25, -0.2, 3)) == b"Pos 0.25,-0.2,3\n"
    assert fp.encode_command(fp.pos_l(-3)) == b"PosL -3\n"
    assert fp.encode_command(fp.pset(79, 1.0)) == b"Pset 79,1.0\n"
    seq = b"".join(fp.encode_command(c) for c in fp.startup_sequence())
    assert seq == (
        b"stop\n\n\n\n\n\nGSLowControl params 2 2\nRemoteControl start\nChecksum 0\n"
        b"Pset 117,10.0\nPcommit\nPset 119,0.0\nPcommit\nGet_GroundStatus 0\nGet_Att 0\n"
        b"Get_Pos 0\nGet_FlightStatus 0\nGet_Gimbal 0\n"
    )


@pytest.mark.parametrize(
    ("line", "reason"),
    [
        (b"!Pos 1.0,2.0", "expected 3 comma-separated fields, got 2"),
        (b"!Pos 1.0,nan,2.0", "field 2 'nan' is not a finite number"),
        (b"!FlightStatus 3.5,1,1,0", "field 1 '3.5' is not an integer"),
        (b"!Bogus 1", "unknown telemetry header '!Bogus'"),
        (b"!Pos 1,\xff,2", "not ASCII"),
    ],
)
def test_malformed_lines_say_why(line: bytes, reason: str) -> None:
    out = fp.decode_telemetry(line)
    assert isinstance(out, fp.Malformed)
    assert reason in out.reason


def test_an_overlong_run_without_a_line_end_is_dropped_and_counted() -> None:
    s = fp.LineSplitter()
    assert s.feed(b"x" * 300) == []
    assert s.overlong == 1
    assert s.feed(b"tail of the noise\n!Pos 1.0,0.0,0.0\r\n") == [b"!Pos 1.0,0.0,0.0"]


def test_encoding_a_non_finite_number_is_misuse() -> None:
    with pytest.raises(ValueError, match="non-finite"):
        fp.encode_command(fp.pos(math.nan, 0.0, 0))
    with pytest.raises(ValueError, match="unknown Fotokite command"):
        fp.encode_command(fp.Command("Launch"))


def test_integer_fields_take_the_32_bit_range_and_nothing_beyond() -> None:
    """The ground station reads integers as 32-bit (the lab's stoi throws beyond)."""
    for edge in (fp.INT32_MIN, fp.INT32_MAX):
        msg = fp.FlightStatus(edge, 0.5, 0.25, 1)
        assert fp.decode_telemetry(fp.encode_telemetry(msg)) == msg
    for beyond in (fp.INT32_MIN - 1, fp.INT32_MAX + 1):
        decoded = fp.decode_telemetry(f"!FlightStatus,{beyond},0.5,0.25,1".encode())
        assert isinstance(decoded, fp.Malformed), decoded
        with pytest.raises(ValueError, match="32-bit"):
            fp.encode_telemetry(fp.FlightStatus(beyond, 0.5, 0.25, 1))
