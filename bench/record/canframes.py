"""Raw CAN frames <-> the JSON of `bench.CanFrameBatch` (see `bench.record.topics`).

The encoder is on the recorder's hot path (8,000 frames/s and more), so it formats
each frame with one f-string and a cached tail for its flag combination instead of
building a dict for `json.dumps`. Timestamps are written with `repr(float)`, which
round-trips the float exactly (better than the microsecond).
"""

from __future__ import annotations

import json

import can

_FLAG_NAMES = ("is_extended", "is_remote", "is_error", "is_fd", "brs", "esi")
_tails: dict[tuple, str] = {}


def _tail(flags: tuple) -> str:
    s = _tails.get(flags)
    if s is None:
        s = "".join(f',"{n}":{"true" if v else "false"}' for n, v in zip(_FLAG_NAMES, flags)) + "}"
        _tails[flags] = s
    return s


def frame_json(msg: can.Message, t_s: float) -> str:
    """One frame as a JSON object (text)."""
    flags = (msg.is_extended_id, msg.is_remote_frame, msg.is_error_frame, msg.is_fd,
             msg.bitrate_switch, msg.error_state_indicator)
    tail = _tails.get(flags) or _tail(flags)
    return f'{{"t_s":{float(t_s)!r},"id":{msg.arbitration_id},"dlc":{msg.dlc},"data":"{msg.data.hex()}"{tail}'


def batch_json(bus: str, direction: str, frames: list[str]) -> bytes:
    """A `bench.CanFrameBatch` message from frames made by `frame_json`."""
    head = f'{{"bus":{json.dumps(bus)},"direction":"{direction}","frames":['
    return (head + ",".join(frames) + "]}").encode()


def frame_to_message(frame: dict, bus: str, direction: str) -> can.Message:
    """A recorded frame (decoded JSON) as a `can.Message` (timestamp = recorded t_s)."""
    return can.Message(
        timestamp=frame["t_s"],
        arbitration_id=frame["id"],
        is_extended_id=frame["is_extended"],
        is_remote_frame=frame["is_remote"],
        is_error_frame=frame["is_error"],
        is_fd=frame["is_fd"],
        bitrate_switch=frame["brs"],
        error_state_indicator=frame["esi"],
        dlc=frame["dlc"],
        data=bytes.fromhex(frame["data"]),
        channel=bus,
        is_rx=direction == "rx",
        check=False,
    )
