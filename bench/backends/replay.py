"""Replay as a Rig backend: the drivers run unchanged on the frames of a recorded log.

`ReplayBackend(log_path, config)` serves every configured bus from the log (`ReplayBus`,
the host's received frames), drives a `LogClock` from the frames' timestamps (LOG
scheduling: ``rig.wait(d)`` consumes frames up to the end of the wait), replays the camera
frames (`ReplayCamera`) when the config has a camera and the log recorded one, and turns
off supervision and the host heartbeat (the log holds the recorded ones, and its faults).
The tip IMU link cannot be replayed: `replay_config` drops ``[imu]`` (the recorded
``/imu/*`` messages stay in the log).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from bench.backends.modes import BackendMode, Flag, load_config_arg
from bench.record.messages import EVENTS_TOPIC
from bench.record.reader import open_log
from bench.record.replay_bus import ReplayBus
from bench.record.replay_camera import ReplayCamera
from bench.record.topics import CAMERA_IMAGE_TOPIC
from common.errors import ConfigError
from common.events import EventHub
from drivers.backend import Backend, Capabilities, Scheduling
from drivers.clock import LogClock
from drivers.config import BenchConfig
from drivers.rig import Rig


class ReplayOperator:
    """The operator capability on replay: the answers the log recorded, in order. The run's operator
    steps must be the recorded ones (same action kinds in the same order); the fixture mount, which
    a simulated or automated run did before its recording, is answered without a record."""

    def __init__(self, log_path: str | Path):
        with open_log(log_path) as log:
            self.recorded = [dict(m.data) for m in log.messages([EVENTS_TOPIC])
                             if isinstance(m.data, dict) and m.data.get("kind") == "prompt"]
        self.used = 0

    def perform(self, action) -> dict:
        nxt = self.recorded[self.used] if self.used < len(self.recorded) else None
        if nxt is None or nxt.get("action") != action.kind:
            if action.kind == "mount":   # mounted before the recording started
                return {"automated": True, "replayed": True, "recorded": False}
            what = "nothing more" if nxt is None else f"{nxt.get('action')!r} ({nxt.get('message')!r})"
            raise ValueError(f"replay: the plan asks for {action.kind!r} ({action.instruction()!r}) where "
                             f"the log recorded {what}")
        self.used += 1
        return {"automated": True, "replayed": True, "recorded_automated": bool(nxt.get("automated"))}


def replay_config(config: BenchConfig) -> BenchConfig:
    """The config a replay rig opens: the same devices without the IMU link (not replayable)."""
    return dataclasses.replace(config, imu=None)


class ReplayBackend(Backend):
    """A Rig backend on a recorded log (see the module docstring); ``rate`` as `ReplayBus`."""

    name = "replay"

    def __init__(self, log_path: str | Path, config: BenchConfig, *, rate: float | None = None):
        with open_log(log_path) as log:  # each reader below opens its own (independent iterators)
            start_s, topics = log.start_s, set(log.topics)
        clock = LogClock(start_s)
        self._buses = {name: ReplayBus(str(log_path), bus=name, rate=rate, clock=clock)
                       for name in config.buses}
        camera = None
        if config.camera is not None and CAMERA_IMAGE_TOPIC in topics:
            camera = ReplayCamera(str(log_path), clock=clock)
        super().__init__(clock, buses=self._buses, scheduling=Scheduling.LOG, camera_backend=camera)
        self.operator = ReplayOperator(log_path)

    def capabilities(self) -> Capabilities:
        """The recorded answers of the operator steps; no truth (the log's metadata has what was known)."""
        return Capabilities(mode="replay", operator=self.operator)

    @property
    def finished(self) -> bool:
        """Every bus has served its last frame."""
        return all(b.finished for b in self._buses.values())

    def close(self) -> None:
        for bus in self._buses.values():
            bus.shutdown()


class ReplayMode(BackendMode):
    """``--replay LOG``: the drivers on the recorded frames of LOG (the config of ``--config FILE``,
    else the one LOG recorded); no motion, no supervision: what was on the buses, as it was."""

    name = "replay"
    summary = "the recorded traffic of a log"
    selector = Flag("--replay", dict(default=None, metavar="LOG",
                                     help="replay LOG: the drivers on its recorded frames (the config of "
                                          "--config FILE, else the one LOG recorded)"))

    @classmethod
    def config(cls, args: argparse.Namespace) -> BenchConfig:
        if args.config is not None:
            return load_config_arg(args.config)
        return recorded_config(args.replay)

    @classmethod
    def open(cls, config: BenchConfig, args: argparse.Namespace | None = None, *,
             hub: EventHub | None = None, log: str | Path | None = None, rate: float | None = None) -> Rig:
        log = log if log is not None else getattr(args, "replay", None)
        if log is None:
            raise ConfigError("replay: give the log to replay (--replay LOG, or log=PATH)")
        cfg = replay_config(config)
        return Rig(cfg, backend=ReplayBackend(log, cfg, rate=rate), hub=hub)


def recorded_config(log_path: str | Path) -> BenchConfig:
    """The bench config a log recorded (its metadata "bench_config"); ConfigError without one."""
    from drivers.config import parse_config

    if not Path(log_path).exists():
        raise ConfigError(f"--replay {log_path}: no such log")
    with open_log(log_path) as log:
        raw = log.metadata.get("bench_config")
    if not isinstance(raw, dict) or not raw:
        raise ConfigError(f"--replay {log_path}: the log recorded no bench config; give --config FILE")
    return parse_config(raw, source=f"{log_path} (the recorded bench config)")
