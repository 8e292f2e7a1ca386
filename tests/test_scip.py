"""SCIP 2.0 encodings and sum checks, against examples worked by hand."""

import pytest
from hypothesis import given
from hypothesis import strategies as st

import numpy as np

from navgis.capture.scip import (checksum, decode, decode_measurement, decode_values, encode, encode_measurement,
                                 line_with_sum, parameter_line, parameters, parse_reply, ranges_m, values_of_ranges,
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
    assert m.values.tolist() == values and m.timestamp_ms == 123_456


def test_a_corrupted_data_line_is_detected():
    reply = bytearray(encode_measurement(b"MD0044072500000", [1000] * 100, 5))
    k = reply.index(b"\n", reply.index(b"\n", reply.index(b"\n") + 1) + 1) + 5  # inside the first data line
    reply[k] = reply[k] + 1 if reply[k] < 0x6F else reply[k] - 1
    with pytest.raises(FormatError, match="line 4 of the MD reply"):
        decode_measurement(bytes(reply))


def test_error_status_is_named():
    reply = b"MD0044072500000\n" + line_with_sum(b"0L") + b"\n"
    with pytest.raises(FormatError, match="hardware trouble"):
        decode_measurement(reply)


@given(st.lists(st.integers(0, (1 << 18) - 1), max_size=1100), st.integers(0, (1 << 24) - 1))
def test_any_scan_round_trips(values, stamp):
    m = decode_measurement(encode_measurement(b"MD0000108000000", values, stamp))
    assert m.values.tolist() == values and m.timestamp_ms == stamp


def test_parameter_lines_sum_over_name_and_value_worked_by_hand():
    # "DMIN:20": D 0x44 + M 0x4D + I 0x49 + N 0x4E + : 0x3A + 2 0x32 + 0 0x30 = 0x1C4; & 0x3F = 0x04; + 0x30 = 0x34 "4"
    assert parameter_line("DMIN", "20") == b"DMIN:20;4\n"
    # firmware that sums over the ";" too is accepted (urg_c's n-1 / n-2 tolerance): + 0x3B = 0x1FF -> 0x3F + 0x30 = "o"
    assert verify_line(b"DMIN:20;o") == b"DMIN:20;"
    with pytest.raises(FormatError, match="sum check"):
        verify_line(b"DMIN:20;p")
    r = parse_reply(b"PP\n00P\n" + parameter_line("DMIN", "20") + parameter_line("TIME", "0;;;") + b"\n")
    assert r.status == "00" and parameters(r) == {"DMIN": "20", "TIME": "0;;;"}  # a ';' inside a value survives


def test_values_decode_all_at_once_like_one_at_a_time():
    payload = encode(5432, 3) + encode(0, 3) + encode(262143, 3)
    assert decode_values(payload, 3).tolist() == [5432, 0, 262143]
    assert decode_values(encode(1234, 2) + encode(4095, 2), 2).tolist() == [1234, 4095]
    with pytest.raises(FormatError, match="multiple of 3"):
        decode_values(b"00", 3)


def test_error_codes_map_to_rep117_per_model():
    # UTM-30LX: 1 no object (+inf), 4 too near (-inf), 3 interference (NaN); over DMAX: +inf
    r = ranges_m(np.array([1, 4, 3, 1500, 60001]), 23, 60000, "UTM-30LX")
    assert np.isposinf(r[0]) and np.isneginf(r[1]) and np.isnan(r[2]) and r[3] == np.float32(1.5) and np.isposinf(r[4])
    # URG-04LX: 0 "possibly at 22 m" means nothing returned within range
    assert np.isposinf(ranges_m(np.array([0]), 20, 5600, "URG-04LX")[0])
    for model in ("UTM-30LX", "URG-04LX"):
        back = ranges_m(values_of_ranges(np.array([np.inf, -np.inf, np.nan, 2.5]), model), 20, 5600, model)
        assert np.isposinf(back[0]) and np.isnan(back[2]) and back[3] == np.float32(2.5)
        # the URG-04LX has no "too near" code: the emulator sends 19 (non-measurable step), read as NaN
        assert np.isneginf(back[1]) if model == "UTM-30LX" else np.isnan(back[1])


def test_intensity_replies_interleave_range_and_intensity():
    m = decode_measurement(encode_measurement(b"ME0000000201000", [1000, 2000, 3000], 7, intensities=[11, 22, 33]))
    assert m.values.tolist() == [1000, 2000, 3000] and m.intensities.tolist() == [11, 22, 33]
