"""Wiring the live view into a run: the recorder's stream is also served, optionally paced.

`live_recorder_factory(server)` is a `recorder_factory` for `bench.running.runner.run_experiment`:
it makes the usual `Recorder` (same path, metadata, attachments), advertises the topics the run's
config will write (so a viewer can subscribe before the first message), and adds the server as a
sink of the recorder's stream (the viewer sees exactly what is recorded).

`Pacer(rate)` is a subscriber of the run's bus (`common.events`; subscribed before the recorder)
that paces the bench clock to wall time (1.0 = real time, 2.0 = twice as fast): an event whose
time is ahead of the wall clock waits (wall time) before it is recorded. This is the only way the
live path changes the run's timing, and only when asked for; the recorded messages (and so the
scores) do not depend on it.
"""

from __future__ import annotations

import sys
import time

from bench.record import Recorder
from bench.record.recorder import schema_record


class Pacer:
    """Sleeps so that bench time advances at most `rate` times as fast as wall time (a bus
    subscriber: ``pacer(event)``; or ``pacer.pace(t_s)``)."""

    def __init__(self, rate: float):
        if not rate > 0:
            raise ValueError(f"--live-rate must be > 0, got {rate}")
        self.rate = float(rate)
        self._t0: float | None = None
        self._w0 = 0.0

    def __call__(self, event) -> None:
        self.pace(event.t_s)

    def pace(self, t_s: float) -> None:
        if self._t0 is None:
            self._t0, self._w0 = t_s, time.monotonic()
            return
        ahead = self._w0 + (t_s - self._t0) / self.rate - time.monotonic()
        if ahead > 0.002:
            time.sleep(min(ahead, 1.0))


def advertise_config(server, bench_config) -> list[str]:
    """Advertise every topic a run with this config may write (`bench.record.layout.run_topics`)."""
    from bench.record.layout import run_topics

    topics = run_topics(bench_config) if bench_config else {}
    for topic, schema in topics.items():
        enc, data = schema_record(schema)
        server.advertise(topic, schema, enc, data, "protobuf" if enc == "protobuf" else "json")
    return list(topics)


def live_recorder_factory(server, *, wait_s: float = 0.0, say=None):
    """A recorder_factory (path, metadata, attachments) -> Recorder serving its stream live."""
    say = say or (lambda text: print(text, file=sys.stderr, flush=True))

    def factory(path, metadata, attachments):
        rec = Recorder(path, metadata=metadata, attachments=attachments)
        advertise_config(server, metadata.get("bench_config"))
        if wait_s > 0:
            say(f"live: waiting up to {wait_s:g} s for a viewer to subscribe ...")
            if not server.wait_for_subscriber(wait_s, settle_s=0.3):
                say("live: no viewer subscribed; running anyway")
        rec.sinks.append(server)
        return rec

    return factory


def announce(server, say=None) -> None:
    """Print where the live view is served and how to open it."""
    say = say or (lambda text: print(text, file=sys.stderr, flush=True))
    say(f"live view: {server.url}  (Foxglove / Lichtblick: Open connection → Foxglove WebSocket → "
        f"{server.url}; see docs/live.md)")
    if not server.loopback:
        say(f"live view: serving on {server.host}, reachable from other machines of that network")
