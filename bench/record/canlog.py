"""MCAP as a python-can log format: `can.Logger("x.mcap")` and `can.LogReader("x.mcap")`.

Registered through the entry points `can.io.message_writer` / `can.io.message_reader`
(".mcap", see pyproject). Frames are stored exactly as the recorder stores them
(`/can/<bus>/rx|tx`, `bench.CanFrameBatch`), so a python-can log is a bench log and
the reverse. The bus of a frame is `msg.channel` ("can0", an int n -> "can<n>",
None -> `default_bus`); the direction is `msg.is_rx`.
"""

from __future__ import annotations

import inspect
from collections.abc import Iterator

import can
from can.io.generic import MessageReader, MessageWriter

from bench.record.reader import open_log
from bench.record.recorder import Recorder


def bus_name(channel, default: str = "can0") -> str:
    if channel is None or channel == "":
        return default
    if isinstance(channel, int):
        return f"can{channel}"
    return str(channel)


class McapCanWriter(MessageWriter):
    """A python-can Listener writing every frame into a bench MCAP log."""

    def __init__(self, file, *, default_bus: str = "can0", metadata: dict | None = None, **kwargs) -> None:
        if not isinstance(file, (str, bytes)) and not hasattr(file, "__fspath__"):
            raise TypeError("McapCanWriter needs a file path (MCAP is written through bench.record.Recorder)")
        self.default_bus = default_bus
        md = {"python_can_logger": {"python_can": can.__version__}, **(metadata or {})}
        known = set(inspect.signature(Recorder).parameters) - {"path", "metadata"}
        self.recorder = Recorder(file, metadata=md, **{k: v for k, v in kwargs.items() if k in known})

    def on_message_received(self, msg: can.Message) -> None:
        self.recorder.write_can(msg, bus_name(msg.channel, self.default_bus), "rx" if msg.is_rx else "tx")

    def file_size(self) -> int:
        return sum(p.stat().st_size for p in self.recorder.paths if p.exists())

    def stop(self) -> None:
        self.recorder.close()
        if self.recorder.error is not None:
            raise self.recorder.error


class McapCanReader(MessageReader):
    """Iterate the recorded frames of a bench MCAP log (both directions, all buses, time order).

    A truncated log yields the frames of its complete chunks (see `LogReader.problem`).
    """

    def __init__(self, file, *, buses=None, directions=("rx", "tx"), **kwargs) -> None:
        self.log = open_log(file)
        self.buses = buses
        self.directions = directions

    def __iter__(self) -> Iterator[can.Message]:
        yield from self.log.can_frames(self.buses, self.directions)

    def stop(self) -> None:
        self.log.close()
