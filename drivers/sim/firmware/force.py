"""Emulated bridge amplifier of a load cell or the cable-tension sensor (FORCE_DATA / FORCE_CMD)."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Annotated

import can
import numpy as np

from drivers import limits as L
from drivers.sim.firmware.codec import FCMD_RESET, FCMD_SET_RATE, FCMD_TARE, FrameCodec
from drivers.sim.firmware.node import QUIET_PERIOD_S, Firmware, Sender, _Noise

__all__ = ["COUNTS_MAX", "COUNTS_MIN", "ForceParams", "ForceSensorFirmware"]


@dataclass
class ForceParams:
    """A bridge amplifier on a load cell or the cable-tension sensor."""

    node_id: int
    #: newtons = gain * counts + offset (the config's calibration)
    gain_n_per_count: Annotated[float, L.GAIN_N_PER_COUNT] = 1e-4
    offset_n: Annotated[float, L.FORCE_N] = 0.0
    #: RMS noise of the reading (keep >= ~1 count: frozen counts are what the drivers' stuck-sensor
    #: check trips on)
    noise_n: Annotated[float, L.Range(0.0, 1e5, unit="N")] = 0.002
    #: |F| above this sets force_overload
    overload_n: Annotated[float, L.Range(0.0, 1e9, lo_open=True, unit="N")] = 50.0
    rate_hz: Annotated[float, L.FORCE_RATE_HZ] = 500.0
    heartbeat_hz: Annotated[float, L.DEVICE_RATE_HZ] = 10.0
    latency_s: Annotated[float, L.LATENCY_S] = 0.001
    tare_samples: Annotated[int, L.Range(1, 100_000)] = 16
    #: the key of the sensor's seeded noise stream (None: its device name). The shipped simulated
    #: configs keep the streams their load cells had before they were renamed (spring → spring_cell,
    #: cylinder → cylinder_cell), so the demo records the same data
    noise_stream: Annotated[str, L.DEVICE_NAME] | None = None


COUNTS_MIN, COUNTS_MAX = -(1 << 23), (1 << 23) - 1


class ForceSensorFirmware(Firmware):
    """FORCE_DATA (0x300 + node) at `rate_hz`; FORCE_CMD (0x400 + node) TARE/RESET/SET_RATE."""

    kind = "force"

    def __init__(self, name: str, params: ForceParams, codec: FrameCodec, send: Sender,
                 rng: np.random.Generator):
        super().__init__(name, params.node_id, codec, send, heartbeat_hz=params.heartbeat_hz)
        self.p = params
        self.true_force_n = 0.0
        self.extra_force_n = 0.0     # fault injection: overload spike
        self.stuck_counts: int | None = None
        self.tare_counts = 0
        self.tared = False
        self.seq = 0
        self.counts = 0
        self.overload = False
        self.adc_error = False
        self._recent: deque[int] = deque(maxlen=params.tare_samples)
        self._pending: list[tuple[float, dict]] = []
        self._period_s = 1.0 / params.rate_hz
        self._next_s: float | None = None
        self._next_hb_s = -math.inf
        self.next_due_s = -math.inf
        self._noise = _Noise(rng)
        # hot path: the cantools encoder of FORCE_DATA and a reused signal dict
        mc = codec["FORCE_DATA"]
        self._encode = mc.fast_encode
        self._data_id = mc.frame_id + self.node_id
        self._data_len = mc.length
        self._values: dict[str, int] = {}

    def on_frame(self, name: str, values: dict, t_s: float) -> None:
        if self.silent or name != "FORCE_CMD":
            return
        self.commands_received += 1
        self._pending.append((t_s + self.p.latency_s, values))

    def _apply(self, values: dict) -> None:
        cmd = int(values["force_command"])
        if cmd == FCMD_TARE:
            if self._recent:
                self.tare_counts = int(round(sum(self._recent) / len(self._recent)))
            self.tared = True
        elif cmd == FCMD_RESET:
            self.tare_counts = 0
            self.tared = False
            self.seq = 0
            self.stuck_counts = None
        elif cmd == FCMD_SET_RATE:
            rate = float(values["force_rate"])
            if rate > 0:
                self._period_s = 1.0 / rate

    def reboot(self) -> None:
        """Power cycle: tare and rate back to defaults, seq from 0, the next heartbeat is BOOT."""
        self.tare_counts = 0
        self.tared = False
        self.seq = 0
        self._period_s = 1.0 / self.p.rate_hz
        self._pending.clear()
        self._hb_booted = False
        self._next_hb_s = -math.inf
        self.next_due_s = -math.inf

    def raw_counts(self) -> int:
        """One ADC conversion: counts = round((F_true + noise - offset) / gain), saturating."""
        p = self.p
        f = self.true_force_n + self.extra_force_n + p.noise_n * self._noise()
        if not -1e300 < f < 1e300:  # NaN / inf from the plant: a broken bridge → ADC error
            self.overload = False
            self.adc_error = True
            return 0
        c = round((f - p.offset_n) / p.gain_n_per_count)
        self.overload = f > p.overload_n or f < -p.overload_n
        if COUNTS_MIN <= c <= COUNTS_MAX:
            self.adc_error = False
            return c
        self.adc_error = True
        return COUNTS_MAX if c > 0 else COUNTS_MIN

    def service(self, t_s: float, dt_s: float) -> None:
        if self._pending:
            due = [c for c in self._pending if c[0] <= t_s + 1e-12]
            if due:
                self._pending = [c for c in self._pending if c[0] > t_s + 1e-12]
                for _, values in due:
                    self._apply(values)
        if self.silent:
            self.next_due_s = t_s + self._period_s
            return
        half = 0.5 * dt_s
        nxt = self._next_s
        if nxt is None:
            nxt = t_s
        if t_s + half >= nxt:
            period = QUIET_PERIOD_S if self.quiet else self._period_s
            nxt += period
            if nxt <= t_s + half:
                nxt = t_s + period
            raw = self.raw_counts()
            if self.stuck_counts is not None:
                raw = self.stuck_counts
            self._recent.append(raw)
            c = raw - self.tare_counts
            c = COUNTS_MAX if c > COUNTS_MAX else COUNTS_MIN if c < COUNTS_MIN else c
            self.counts = c
            v = self._values
            v["force_counts"] = c
            v["force_seq"] = self.seq
            v["force_overload"] = 1 if self.overload else 0
            v["force_adc_error"] = 1 if self.adc_error else 0
            v["force_tared"] = 1 if self.tared else 0
            self.frames_sent += 1
            self.tx(can.Message(arbitration_id=self._data_id, data=self._encode(v),
                                         is_extended_id=False, timestamp=t_s, dlc=self._data_len))
            self.seq = (self.seq + 1) & 0xFF
        self._next_s = nxt
        if t_s + half >= self._next_hb_s:
            self._service_heartbeat(t_s, half)
        self.next_due_s = min(nxt, self._next_hb_s)
