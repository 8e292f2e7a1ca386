"""SCIP 2.0 encodings and sum checks, against examples worked by hand."""

import pytest
from hypothesis import given
from hypothesis import strategies as st

from navgis.capture.scip import (checksum, decode, decode_measurement, encode, encode_measurement, line_with_sum,
                                 verify_line)
from navgis.errors import FormatError


def test_two_and_three_character_encodings_worked_by_hand():
    # 1234 = 19 * 64 + 18 -> chr(0x30 + 19) chr(0x30 + 18) = "CB"
    assert encode(1234, 2) == b"CB" and decode(b"CB") == 1234
    # 5432 = 1 * 4096 + 20 * 64 + 56 -> "1", "D" (0x30 + 20), "h" (0x30 + 56)
    assert encode(5432, 3) == b"1Dh" and decode(b"1Dh") == 5432
    assert encode(0, 3) == b"000" and decode(b"o") == 63  # 0x6F is the largest character


def test_sum_checks_worked_by_hand():
    # "00": 0x30 + 0x30 = 0x60; & 0x3F = 0x20; + 0x30 = 0x50 = "P" -> the familiar "00P"
    assert chr(checksum(b"00")) == "P"
    # "99": 0x39 + 0x39 = 0x72; & 0x3F = 0x32; + 0x30 = 0x62 = "b" -> "99b" before measurement data
    assert chr(checksum(b"99")) == "b"
    assert verify_line(b"99b\n") == b"99"
    with pytest.raises(FormatError, match="sum check"):
        verify_line(b"99c")


def test_a_measurement_reply_round_trips_and_splits_lines_at_64():
    values = [20 + 7 * k for k in range(682)]
    reply = encode_measurement(b"MD0044072500000", values, timestamp_ms=123_456)
    lines = reply.split(b"\n")
    assert lines[1] == b"99b"
    assert max(len(line) for line in lines[3:]) == 65  # 64 data characters and the sum
    m = decode_measurement(reply)
    assert m.values == tuple(values) and m.timestamp_ms == 123_456


def test_a_corrupted_data_line_is_detected():
    reply = bytearray(encode_measurement(b"MD0044072500000", [1000] * 100, 5))
    k = reply.index(b"\n", reply.index(b"\n", reply.index(b"\n") + 1) + 1) + 5  # inside the first data line
    reply[k] = reply[k] + 1 if reply[k] < 0x6F else reply[k] - 1
    with pytest.raises(FormatError, match="data line 4"):
        decode_measurement(bytes(reply))


def test_error_status_is_named():
    reply = b"MD0044072500000\n" + line_with_sum(b"0L") + b"\n"
    with pytest.raises(FormatError, match="hardware trouble"):
        decode_measurement(reply)


@given(st.lists(st.integers(0, (1 << 18) - 1), max_size=1100), st.integers(0, (1 << 24) - 1))
def test_any_scan_round_trips(values, stamp):
    m = decode_measurement(encode_measurement(b"MD0000108000000", values, stamp))
    assert m.values == tuple(values) and m.timestamp_ms == stamp
