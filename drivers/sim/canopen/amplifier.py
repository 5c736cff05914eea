"""An emulated CANopen (CiA 301 / CiA 404) bridge amplifier: `ForceSensorFirmware`'s ADC behind TPDO 1.

The process value (the mapped object, 0x9130:1 INTEGER32 counts in the generic EDS) is the firmware's
noisy, quantised reading minus the AI input offset 0x6124:1 (the device tare); the AI status 0x6150:1
carries bit 0 (not valid: ADC error) and bits 1 / 2 (positive / negative overload). TPDO 1 at its event
timer (0x1800:5), or on SYNC (transmission type 1..240: a reading taken at the SYNC); heartbeat at
0x1017, the object dictionary and SDO server from `CanopenSlave`.
Build-time faults (`[sim.canopen.NAME]`) as for the drive.
"""

from __future__ import annotations

import math

from drivers.sim.canopen.slave import NMT_OPERATIONAL, CanopenEmulator
from drivers.sim.firmware import COUNTS_MAX, COUNTS_MIN, QUIET_PERIOD_S, ForceSensorFirmware


class CanopenAmplifierEmulator(CanopenEmulator, ForceSensorFirmware):
    kind = "force"

    def __init__(self, name, params, codec, send, rng, *, config, options: dict | None = None):
        super().__init__(name, params, codec, send, rng)
        self._init_slave(name, params.node_id, config, options)
        self.slave.on_operational = self._on_operational
        self.pv = 0
        self.hb_lost = False
        self._next_hb_s = math.inf

    def on_frame(self, name: str, values: dict, t_s: float) -> None:
        return  # no bench-protocol commands: everything is SDO

    def _on_operational(self) -> None:
        tpdo = self.slave.local.tpdo.map
        assert tpdo is not None  # TPDO builds its maps in __init__
        t1 = tpdo.get(1)
        if t1 is not None and t1.event_timer:
            self._period_s = t1.event_timer / 1000.0
        self.next_due_s = -math.inf

    def object_value(self, index: int, sub: int):
        c = self.cfg
        if index == c.pv_index and sub == c.pv_subindex:
            return self.pv
        if c.status_index and index == c.status_index and sub == c.status_subindex:
            over = self.overload
            return (
                (1 if self.adc_error else 0)
                | (2 if over and self.pv > 0 else 0)
                | (4 if over and self.pv <= 0 else 0)
            )
        return None

    def on_object_write(self, index: int, sub: int, value) -> None:
        if index == 0x1017:
            self.slave.heartbeat_ms = int(value)
            self._next_hb_s = -math.inf if value else math.inf
        elif index == self.cfg.offset_index and sub == 1:
            self.tare_counts = int(value)
            self.tared = bool(value)
        elif index == 0x1800 and sub == 5 and value:
            self._period_s = int(value) / 1000.0

    def _sample(self) -> None:
        """One ADC reading into the process value (minus the device tare, clipped to the counts)."""
        raw = self.raw_counts() if self.stuck_counts is None else self.stuck_counts
        self._recent.append(raw)
        c = raw - self.tare_counts
        self.counts = self.pv = COUNTS_MAX if c > COUNTS_MAX else COUNTS_MIN if c < COUNTS_MIN else c

    def on_sync(self, t_s: float, due: list) -> None:
        """A SYNC (OPERATIONAL): the TPDOs due on it carry a reading taken at the SYNC."""
        self.slave.now = t_s
        if self.silent or not due:
            return
        self._sample()
        for cob, data in self.slave.pdo_frames(due):
            self.slave.transmit(cob, data)
            self.frames_sent += 1

    def service(self, t_s: float, dt_s: float) -> None:
        self.slave.now = t_s
        if self.silent:
            self.next_due_s = t_s + self._period_s
            return
        half = 0.5 * dt_s
        nxt = self._next_s if self._next_s is not None else t_s
        if t_s + half >= nxt:
            period = QUIET_PERIOD_S if self.quiet else self._period_s
            nxt += period
            if nxt <= t_s + half:
                nxt = t_s + period
            self._sample()
            if self.slave.nmt_state == NMT_OPERATIONAL:
                for cob, data in self.slave.pdo_frames(self.slave.event_tpdos()):
                    self.slave.transmit(cob, data)
                    self.frames_sent += 1
        self._next_s = nxt
        self._heartbeat(t_s, half)
        self.next_due_s = min(nxt, self._next_hb_s)

    def _heartbeat(self, t_s: float, tol_s: float) -> None:
        ms = self.slave.heartbeat_ms
        if not ms or self.hb_lost:
            self._next_hb_s = math.inf if not ms else t_s + ms / 1000.0
            return
        if self._next_hb_s in (math.inf, -math.inf):
            self._next_hb_s = t_s
        if t_s + tol_s >= self._next_hb_s:
            self.slave.transmit(0x700 + self.node_id, bytes([self.slave.nmt_state]))
            self._next_hb_s += ms / 1000.0
            if self._next_hb_s <= t_s + tol_s:
                self._next_hb_s = t_s + ms / 1000.0

    def reboot(self) -> None:
        super().reboot()
        self.slave.boot()
        self._next_hb_s = math.inf

    def inject_emcy(self, code: int, register: int | None = None) -> None:
        """Send an EMCY (e.g. 0x5030: the bridge supply; the readings go on)."""
        self.slave.local.emcy.send(code, 0x01 if register is None else register)
