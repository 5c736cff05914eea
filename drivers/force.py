"""Load cells and the cable tension sensor over CAN (FORCE_DATA 0x300+node, FORCE_CMD 0x400+node).

newtons = gain_n_per_count · counts + offset_n (config), minus the host tare.
Samples with the ADC error flag are rejected (never passed on) and trip a device
fault; a repeated sequence number (duplicated frame) is dropped and counted; gaps
in the sequence are counted as lost samples. ``|raw newtons| > overload_n`` or
the sensor's overload flag trips the safety layer ("overload"). Raw counts that stay
bit-identical for longer than ``stuck_timeout_s`` (and at least `STUCK_MIN_SAMPLES`
samples) trip a device fault "stuck": a live bridge amplifier always shows a few counts
of noise, a frozen ADC or a hung amplifier does not ("a stuck sensor").
Every accepted sample goes into a ring buffer (`history`) for captures.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from common.errors import LimitError, ProtocolError, SafetyFault
from drivers.can_link import CanLink
from drivers.config import ForceSensorConfig
from drivers.node import CanNode

#: fewest identical samples that count as stuck, whatever the rate (at 2 counts RMS noise, 20 equal
#: consecutive readings have a probability below 1e-13; a slow sensor needs 20 periods)
STUCK_MIN_SAMPLES = 20


class ForceState(NamedTuple):
    """One accepted force sample, stamped with the bench clock (s)."""

    t_s: float
    force_n: float  # calibrated and tared
    raw_n: float  # calibrated, not tared (gain·counts + offset)
    counts: int
    seq: int
    overload: bool
    tared: bool  # the sensor's own tare is active

    def as_dict(self) -> dict[str, Any]:
        return self._asdict()


class ForceSensor(CanNode):
    """A load cell (kind "loadcell") or the tension sensor (kind "tension")."""

    def __init__(self, config: ForceSensorConfig, link: CanLink, rig: Any):
        self.kind = config.kind
        super().__init__(config.name, config, link, rig)
        self._init_readings(config)
        self._cmd_codes = {v: k for k, v in self.codec.choices("FORCE_CMD", "force_command").items()}
        link.register(self.codec.frame_id("FORCE_DATA", self.node), "FORCE_DATA", self._on_data, self.stats)
        rig.safety.watch(self.safety_device, self.describe_short(), config.data_timeout_s,
                         lambda: None if self.state is None else self.state.t_s,
                         hint="the overload protection is blind without samples",
                         kind="device", lost="data lost (no FORCE_DATA)")

    def _init_readings(self, config: ForceSensorConfig) -> None:
        """Calibration, counters, stuck detection and the history buffer (any wire protocol)."""
        self.gain_n_per_count = config.gain_n_per_count
        self.offset_n = config.offset_n
        self.overload_n = config.overload_n
        self.rate_hz = config.rate_hz
        self.topic = "/tension" if config.kind == "tension" else f"/loadcells/{self.name}"
        #: host-side tare (N) subtracted from every calibrated reading
        self.tare_n = 0.0
        self.state: ForceState | None = None
        self.first_sample_t: float | None = None
        self.dropped = 0
        self.duplicates = 0
        self.adc_errors = 0
        self._last_seq: int | None = None
        self.stuck_timeout_s = config.stuck_timeout_s
        #: raw counts of the current run of identical samples, its first time and length
        self._same_counts: int | None = None
        self._same_since_t = 0.0
        self._same_n = 0
        cap = max(16, int(math.ceil(config.history_s * config.rate_hz)))
        self._hist_t = np.zeros(cap)
        self._hist_f = np.zeros(cap)
        self._hist_n = 0
        self._tare_buf: list[float] | None = None

    # ------------------------------------------------------------------ readings
    @property
    def force_n(self) -> float | None:
        """Latest calibrated, tared force (N); None before the first sample."""
        st = self.state
        return None if st is None else st.force_n

    @property
    def sample_rate_hz(self) -> float | None:
        """Measured rate of accepted samples since the first one (None with fewer than two)."""
        n, st, t0 = self._hist_n, self.state, self.first_sample_t
        if n < 2 or st is None or t0 is None or st.t_s <= t0:
            return None
        return (n - 1) / (st.t_s - t0)

    def history(self, t0_s: float | None = None, t1_s: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(t_s, force_n) of the buffered samples with t0 ≤ t ≤ t1, oldest first (copies)."""
        n = self._hist_n
        cap = self._hist_t.size
        if n <= cap:
            t, f = self._hist_t[:n], self._hist_f[:n]
        else:
            i = n % cap
            t = np.concatenate([self._hist_t[i:], self._hist_t[:i]])
            f = np.concatenate([self._hist_f[i:], self._hist_f[:i]])
        mask = np.ones(t.size, bool)
        if t0_s is not None:
            mask &= t >= t0_s
        if t1_s is not None:
            mask &= t <= t1_s
        return t[mask].copy(), f[mask].copy()

    def mean_force(self, t0_s: float | None = None, t1_s: float | None = None) -> float:
        """Mean tared force over a time window of the history; ProtocolError when it holds no sample."""
        _, f = self.history(t0_s, t1_s)
        if f.size == 0:
            raise ProtocolError(f"{self.describe_short()}: no samples between {t0_s} and {t1_s}")
        return float(f.mean())

    # ------------------------------------------------------------------ commands
    def tare(self, n: int = 100, *, device: bool = False, timeout_s: float | None = None) -> float:
        """Zero the reading: host-side mean of the next `n` samples becomes `tare_n` (returned, N).

        device=True first sends FORCE_CMD TARE and waits for a sample flagged tared.
        Time passes through `rig.wait_until` (virtual time in simulation).
        """
        if not isinstance(n, int) or n < 1:
            raise LimitError(f"{self.describe_short()}: tare needs n >= 1 samples, got {n!r}")
        budget = timeout_s if timeout_s is not None else 0.5 + 3.0 * n / self.rate_hz
        if device:
            self._command("TARE")
            t_cmd = self.clock.now()
            if not self.rig.wait_until(
                lambda: self.state is not None and self.state.tared and self.state.t_s > t_cmd, budget
            ):
                raise ProtocolError(
                    f"{self.describe_short()}: no tared sample within {budget:.2f} s after TARE"
                )
        self._tare_buf = []
        try:
            ok = self.rig.wait_until(lambda: len(self._tare_buf) >= n, budget)
            buf = self._tare_buf
        finally:
            self._tare_buf = None
        if not ok:
            raise ProtocolError(
                f"{self.describe_short()}: tare got {len(buf)} of {n} samples within {budget:.2f} s "
                f"(expected {self.rate_hz:g} Hz)"
            )
        self.tare_n = float(np.mean(buf[:n]))
        #: the tare's standard error (the samples' spread / √n, N): every tared reading after it shares
        #: this offset error (a systematic of absolute forces; `bench.running.steps.sensing` records it)
        self.tare_stderr_n = float(np.std(buf[:n], ddof=1) / np.sqrt(n)) if n > 1 else float("nan")
        st = self.state
        if st is not None:
            self.state = st._replace(force_n=st.raw_n - self.tare_n)
        return self.tare_n

    def set_rate(self, rate_hz: float) -> None:
        """FORCE_CMD SET_RATE (Hz, 1..5000)."""
        if not 1 <= rate_hz <= 5000:
            raise LimitError(f"{self.describe_short()}: rate {rate_hz!r} Hz outside 1..5000")
        self._command("SET_RATE", rate_hz=int(round(rate_hz)))
        self.rate_hz = float(rate_hz)

    def reset(self) -> None:
        """FORCE_CMD RESET: clear the sensor's own tare (the sensor restarts its sequence)."""
        self._command("RESET")
        self._last_seq = None

    def _command(self, command: str, rate_hz: int = 0) -> None:
        msg = self.codec.encode("FORCE_CMD", self.node, {
            "force_command": self._cmd_codes[command], "force_rate": rate_hz,
        })
        t = self.clock.now()
        if self.hub.subscribers:
            self.hub.emit("command", "/commands", t, {
                "t_s": t, "device": self.name, "command": command, "setpoints": {"rate_hz": rate_hz},
            })
        try:
            self.link.send(msg)
        except Exception as exc:
            raise SafetyFault(
                "bus", f"{command} to {self.describe_short()} could not be sent: {exc}",
                device=self.name, t_s=t,
            ) from exc

    # ------------------------------------------------------------------ receive
    def _on_data(self, v: dict, t: float) -> None:
        seq = v["force_seq"]
        last = self._last_seq
        if last is not None:
            if seq == last:
                self.duplicates += 1
                return
            self.dropped += (seq - last - 1) & 0xFF
        self._last_seq = seq
        if v["force_adc_error"]:
            self.adc_errors += 1
            self.rig.safety.device_fault(
                self.safety_device, self.describe_short(), "reports an ADC error; its samples are rejected"
            )
            return
        counts = v["force_counts"]
        if counts == self._same_counts:
            self._same_n += 1
            if (self.stuck_timeout_s > 0 and self._same_n >= STUCK_MIN_SAMPLES
                    and t - self._same_since_t > self.stuck_timeout_s and self.rig.safety.enabled):
                self.rig.safety.stuck(self.safety_device, self.describe_short(), counts,
                                      t - self._same_since_t, self._same_n, self.stuck_timeout_s)
        else:
            self._same_counts, self._same_since_t, self._same_n = counts, t, 1
        raw = self.gain_n_per_count * counts + self.offset_n
        force = raw - self.tare_n
        flagged = v["force_overload"] == 1
        st = ForceState(t, force, raw, counts, seq, flagged, v["force_tared"] == 1)
        self.state = st
        if self.first_sample_t is None:
            self.first_sample_t = t
        i = self._hist_n % self._hist_t.size
        self._hist_t[i] = t
        self._hist_f[i] = force
        self._hist_n += 1
        if self._tare_buf is not None:
            self._tare_buf.append(raw)
        if flagged or abs(raw) > self.overload_n:
            self.rig.safety.overload(self.safety_device, self.describe_short(), raw, self.overload_n, flagged)
        if self.hub.subscribers:
            self.hub.emit("state", self.topic, t, st._asdict())
