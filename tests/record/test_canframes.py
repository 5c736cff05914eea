"""The CAN frame JSON of the recorder round-trips every python-can Message property exactly."""

import json

import can
from hypothesis import given, settings
from hypothesis import strategies as st

from bench.record.canframes import batch_json, frame_json, frame_to_message
from bench.record.topics import SCHEMAS

frames = st.builds(
    lambda ts, ext, aid, fd, brs, esi, data, remote, err, rx: can.Message(
        timestamp=ts, is_extended_id=ext, arbitration_id=aid & (0x1FFFFFFF if ext else 0x7FF),
        is_fd=fd, bitrate_switch=fd and brs, error_state_indicator=fd and esi,
        data=b"" if remote else data[: 64 if fd else 8], is_remote_frame=remote and not fd,
        dlc=3 if remote and not fd else None, is_error_frame=err, is_rx=rx, check=False),
    st.floats(min_value=0, max_value=4e9, allow_nan=False), st.booleans(), st.integers(0, 0x1FFFFFFF),
    st.booleans(), st.booleans(), st.booleans(), st.binary(max_size=64), st.booleans(), st.booleans(),
    st.booleans())


@settings(max_examples=150, deadline=None)
@given(st.lists(frames, min_size=1, max_size=20), st.sampled_from(["can0", "bus \"x\"", "ü"]),
       st.sampled_from(["rx", "tx"]))
def test_batch_round_trip(msgs, bus, direction):
    doc = json.loads(batch_json(bus, direction, [frame_json(m, m.timestamp) for m in msgs]))
    assert doc["bus"] == bus and doc["direction"] == direction
    assert set(doc["frames"][0]) == set(SCHEMAS["bench.CanFrameBatch"]["properties"]["frames"]["items"]
                                        ["required"])
    for m, f in zip(msgs, doc["frames"]):
        b = frame_to_message(f, bus, direction)
        assert b.timestamp == m.timestamp  # exact float
        assert (b.arbitration_id, bytes(b.data), b.dlc, b.is_extended_id, b.is_remote_frame, b.is_error_frame,
                b.is_fd, b.bitrate_switch, b.error_state_indicator) == \
            (m.arbitration_id, bytes(m.data), m.dlc, m.is_extended_id, m.is_remote_frame, m.is_error_frame,
             m.is_fd, m.bitrate_switch, m.error_state_indicator)
        assert b.channel == bus and b.is_rx == (direction == "rx")
