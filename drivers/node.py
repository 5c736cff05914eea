"""Common part of every CAN device: node id, heartbeat tracking, counters."""

from __future__ import annotations

from typing import Any

from drivers.can_link import CanLink, DeviceStats

#: CANopen NMT states of HEARTBEAT.hb_state
HB_BOOT = 0
HB_STOPPED = 4
HB_OPERATIONAL = 5
HB_PRE_OPERATIONAL = 127


class CanNode:
    """A node on a CAN link: registers its HEARTBEAT (0x700+node) and watches it with the safety layer."""

    kind = "node"

    def __init__(self, name: str, config: Any, link: CanLink, rig: Any):
        self._bind(name, config, link, rig)
        self.last_heartbeat_t: float | None = None
        self.hb_state: int | None = None
        self.hb_counter: int | None = None
        self._hb_names = self.codec.choices("HEARTBEAT", "hb_state")
        hb_id = self.codec.frame_id("HEARTBEAT", self.node)
        link.register(hb_id, "HEARTBEAT", self._on_heartbeat, self.stats)
        rig.safety.watch(
            name if self.kind == "actuator" else f"{self.kind}:{name}",
            self.describe_short(),
            config.heartbeat_timeout_s,
            lambda: self.last_heartbeat_t,
        )

    def _bind(self, name: str, config: Any, link: CanLink, rig: Any) -> None:
        """Name, config, node id, bus, link, rig, its codec, clock and hub, fresh counters (any protocol)."""
        self.name = name
        self.config = config
        self.node = int(config.node)
        self.bus = link.name
        self.link = link
        self.rig = rig
        self.codec = link.codec
        self.clock = rig.clock
        self.hub = rig.hub
        self.stats = DeviceStats()
        #: what opening the device skipped or decided, one line each (`Rig.notes`: the log and the console)
        self.notes: list[str] = []

    @property
    def safety_device(self) -> str:
        return self.name if self.kind == "actuator" else f"{self.kind}:{self.name}"

    def describe_short(self) -> str:
        return f"{self.kind} {self.name!r} (node {self.node} on bus {self.bus!r})"

    @property
    def hb_state_name(self) -> str:
        if self.hb_state is None:
            return "-"
        return self._hb_names.get(self.hb_state, str(self.hb_state))

    def device_info(self) -> dict[str, Any]:
        """Extra columns of `bench devices` (`Rig.devices`): none for a bench-protocol node."""
        return {}

    def log_record(self) -> dict[str, Any]:
        """What the log's metadata keeps of this device (`Rig.device_records`): nothing for a bench-protocol
        node (bench.dbc describes it)."""
        return {}

    def _on_heartbeat(self, v: dict, t: float) -> None:
        state = v["hb_state"]
        if state == HB_BOOT and self.hb_state == HB_OPERATIONAL:
            self.rig.safety.device_fault(
                self.safety_device, self.describe_short(),
                "the node rebooted (heartbeat BOOT after OPERATIONAL); its homing and tare are lost",
            )
        self.hb_state = state
        self.hb_counter = v["hb_counter"]
        self.last_heartbeat_t = t
