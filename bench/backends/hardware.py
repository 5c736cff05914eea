"""The hardware backend mode: the devices of ``--config FILE`` on their real buses."""

from __future__ import annotations

import argparse

from bench.backends.modes import BackendMode
from common.events import EventHub
from drivers.config import BenchConfig
from drivers.rig import Rig, open_rig


class HardwareMode(BackendMode):
    """`drivers.backend.HardwareBackend`: the config's buses, a wall clock, receive threads."""

    name = "hardware"
    summary = "the hardware of --config FILE"

    @classmethod
    def open(cls, config: BenchConfig, args: argparse.Namespace | None = None, *,
             hub: EventHub | None = None) -> Rig:
        return open_rig(config, hub=hub)
