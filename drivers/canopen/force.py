"""A CANopen (CiA 301 / CiA 404) load-cell or tension amplifier behind `drivers.force.ForceSensor`.

TPDO 1 (event timer 1000 / rate_hz ms): the process value (``pv_index:pv_subindex``, default 0x9130:1
INTEGER32 counts) and the AI status (0x6150:1: bit 0 not valid → rejected like an ADC error, bits 1/2
overload). newtons = gain_n_per_count · counts + offset_n (gain = sign · force_per_count_n), then the
host tare, overload, stuck-sensor checks and the history of `ForceSensor` unchanged. Device tare: the AI
input offset (0x6124:1) via SDO; `set_rate`: the TPDO event timer (0x1800:5) via SDO.
"""

from __future__ import annotations

from common.errors import LimitError
from drivers.canopen.mapping import Want
from drivers.canopen.node import CanopenNode
from drivers.canopen.objects import tx_wants
from drivers.force import ForceSensor


class CanopenForceSensor(CanopenNode, ForceSensor):
    def __init__(self, config, link, rig):
        self.kind = config.kind
        self.where = "tension" if config.kind == "tension" else f"loadcells.{config.name}"
        self._init_canopen(config, link, rig)
        self._init_readings(config)
        self._seq = 0
        self._device_offset = 0
        self._values = {
            "force_seq": 0,
            "force_adc_error": 0,
            "force_counts": 0,
            "force_overload": 0,
            "force_tared": 0,
        }
        rig.safety.watch(
            self.safety_device,
            self.describe_short(),
            config.data_timeout_s,
            lambda: None if self.state is None else self.state.t_s,
            hint="the overload protection is blind without samples",
            kind="device",
            lost="data lost (no TPDO 1 process value)",
        )
        self.start_up()

    # ------------------------------------------------------------------ start-up
    def configure(self) -> None:
        self.refuse_missing([Want(0x1017, 0, "producer_heartbeat", True, "the host supervises its heartbeat"),
                             Want(0x1018, 1, "vendor_id", True, "identity")])
        self.sdo_write(0x1017, None, self.config.heartbeat_ms, "producer heartbeat time, heartbeat_ms")
        c = self.config
        if c.offset_index and not self.writable(c.offset_index, 1):
            self.note(f"0x{c.offset_index:04X}:1 (AI input offset, offset_index) not in the EDS "
                      f"{self.eds.name}: tare(device=True) is refused; the host tare works as usual")

    def map_pdos(self) -> None:
        self.plan_mapping(tx_wants(self.config), [])
        self.apply_plan(self.rate_hz)

    state_field = "process_value"

    # ------------------------------------------------------------------ receive
    def on_sample(self, t: float) -> None:
        latest = self.latest
        status = latest.get("ai_status", 0)
        v = self._values
        v["force_seq"] = self._seq
        self._seq = (self._seq + 1) & 0xFF
        v["force_counts"] = latest["process_value"]
        v["force_adc_error"] = status & 1
        v["force_overload"] = 1 if status & 6 else 0
        v["force_tared"] = 1 if self._device_offset else 0
        self.stats.frames += 1
        self._on_data(v, t)

    # ------------------------------------------------------------------ commands (SDO)
    def _command(self, command: str, rate_hz: int = 0) -> None:
        t = self.clock.now()
        if self.hub.subscribers:
            self.hub.emit(
                "command",
                "/commands",
                t,
                {"t_s": t, "device": self.name, "command": command, "setpoints": {"rate_hz": rate_hz}},
            )
        c = self.config
        device_offset = bool(c.offset_index) and self.writable(c.offset_index, 1)
        if command == "TARE" and not device_offset:
            raise LimitError(f"{self.describe_short()}: device tare refused: the EDS {self.eds.name!r} "
                             f"has no AI input offset 0x{c.offset_index:04X}:1 (offset_index): use the "
                             "host tare")
        if command == "RESET" and not device_offset:
            return  # no device tare to clear
        if command == "SET_RATE" and "TPDO1" in self.sync_tpdos:
            return  # sent on SYNC: the rate is the SYNC producer's
        if command == "TARE":
            st = self.state
            counts = 0 if st is None else st.counts
            self.sdo_write(c.offset_index, 1, self._device_offset + counts, "device tare: AI input offset")
            self._device_offset += counts
        elif command == "RESET":
            self.sdo_write(c.offset_index, 1, 0, "clear the device tare: AI input offset")
            self._device_offset = 0
        elif command == "SET_RATE":
            self.sdo_write(0x1800, 5, max(1, int(round(1000.0 / rate_hz))), "TPDO 1 event timer, rate_hz")

    def set_rate(self, rate_hz: float) -> None:
        """TPDO 1 event timer (whole ms: 1..1000 Hz)."""
        if not 1 <= rate_hz <= 1000:
            raise LimitError(
                f"{self.describe_short()}: rate {rate_hz!r} Hz outside 1..1000 (TPDO event timer)"
            )
        self._command("SET_RATE", rate_hz=int(round(rate_hz)))
        self.rate_hz = float(rate_hz)
