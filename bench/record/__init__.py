"""Recording and replay of bench runs (MCAP).

* `Recorder` — write a run: raw CAN, decoded states, images, markers, shapes, events,
  faults, scores, metadata and attachments (`bench.record.recorder`; topics in
  `bench.record.topics.TOPICS`).
* `open_log` / `LogReader` — read a log back, complete or truncated: an indexed reader
  (`bench.record.indexed`) or a scanning reader (`bench.record.scanning`), both over the
  bounded record parsing of `bench.record.records`; `bench.record.recover` rebuilds a log.
* `ReplayBus` — python-can interface "replay" serving a log's frames; `ReplayCamera`.
* `McapCanWriter` / `McapCanReader` — MCAP as a python-can log format (".mcap").
"""

from bench.record.reader import LogMessage, LogReader, open_log
from bench.record.recorder import Recorder
from bench.record.topics import TOPICS
from common.errors import RecordingError

__all__ = ["Recorder", "open_log", "LogReader", "LogMessage", "RecordingError", "TOPICS"]
