"""MAVLink 2 tip-IMU emulator on a loopback UDP socket (pymavlink), in virtual time.

Sends ATTITUDE (the plant's true tip roll/pitch/yaw + seeded noise, rates from
the change since the last sample), raw IMU messages (`raw_messages`, by default the one the
host's ``[imu] raw_message`` reads: RAW_IMU, SCALED_IMU, SCALED_IMU2 or SCALED_IMU3 —
accelerometer = gravity seen in the tip frame in mG, gyroscope in mrad/s, magnetometer in
mgauss, the "scaled" units ArduPilot's RAW_IMU carries too; several model an ArduPilot board
with several IMUs, each with its own seeded noise) and HEARTBEAT (1 Hz) to the host's
`udpin:` socket.
Messages are built and packed by pymavlink's MAVLink 2 dialect
(`pymavlink.dialects.v20.common`), never by hand. `service(t)` is called by the
simulated bench from the VirtualClock; `link_up = False` models a lost link.
"""

from __future__ import annotations

import math
import socket
from collections.abc import Callable

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

G_MG = 1000.0  # 1 g in milli-g
#: the raw IMU messages the emulator can send (ArduPilot: RAW_IMU for IMU 1, SCALED_IMU2/3 for the others)
RAW_MESSAGES = ("RAW_IMU", "SCALED_IMU", "SCALED_IMU2", "SCALED_IMU3")


class _UdpFile:
    """The file-like `write()` pymavlink's MAVLink object sends through."""

    def __init__(self, target: tuple[str, int]):
        self.target = target
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.sent = 0
        self.errors = 0

    def write(self, buf: bytes) -> None:
        try:
            self.sock.sendto(bytes(buf), self.target)
            self.sent += 1
        except OSError:  # receiver gone / buffer full: a lost datagram, like real UDP
            self.errors += 1

    def close(self) -> None:
        self.sock.close()


class MavlinkImuEmulator:
    """A tip IMU (system `system_id`, component MAV_COMP_ID_IMU) sending to `target`."""

    def __init__(self, target: tuple[str, int], orientation: Callable[[], tuple[float, float, float]],
                 rng: np.random.Generator, *, t0_s: float, system_id: int = 1,
                 component_id: int = mavlink2.MAV_COMP_ID_IMU, attitude_hz: float = 50.0,
                 raw_hz: float = 25.0, heartbeat_hz: float = 1.0, noise_rad: float = 0.002,
                 gyro_noise_rad_s: float = 0.005, accel_noise_mg: float = 3.0,
                 raw_messages: tuple[str, ...] | list[str] = ("RAW_IMU",)):
        for key, v in (("attitude_hz", attitude_hz), ("raw_hz", raw_hz), ("heartbeat_hz", heartbeat_hz)):
            if not v > 0:
                raise ValueError(f"MAVLink IMU emulator: {key} must be > 0, got {v}")
        raw_messages = tuple(raw_messages)
        unknown = [m for m in raw_messages if m not in RAW_MESSAGES]
        if unknown or not raw_messages or len(set(raw_messages)) != len(raw_messages):
            raise ValueError(f"MAVLink IMU emulator: raw_messages must name some of "
                             f"{', '.join(RAW_MESSAGES)} once each (got {list(raw_messages)!r})")
        self.raw_messages = raw_messages
        self.target = target
        self._file = _UdpFile(target)
        self.mav = mavlink2.MAVLink(self._file, srcSystem=system_id, srcComponent=component_id)
        self._orientation = orientation
        self._rng = rng
        #: the second and later IMUs: their own noise streams, spawned from the seed without
        #: drawing from `rng` (the first raw message and ATTITUDE share the stream they always had)
        self._rng_extra = rng.spawn(len(raw_messages) - 1) if len(raw_messages) > 1 else []
        self.t0_s = float(t0_s)
        self.periods_s = {"attitude": 1.0 / attitude_hz, "raw": 1.0 / raw_hz, "heartbeat": 1.0 / heartbeat_hz}
        self._next = {k: self.t0_s for k in self.periods_s}
        self._next_any = self.t0_s
        self.noise_rad = noise_rad
        self.gyro_noise = gyro_noise_rad_s
        self.accel_noise_mg = accel_noise_mg
        self.link_up = True
        self._last: tuple[float, tuple[float, float, float]] | None = None
        self.rates = (0.0, 0.0, 0.0)
        self.counts = {"attitude": 0, "raw": 0, "heartbeat": 0}
        self.host_datagrams = 0

    @property
    def datagrams_sent(self) -> int:
        """Datagrams sent so far (the served bench's status: bench/sitl/served.py)."""
        return self._file.sent

    def _update_rates(self, t_s: float, rpy: tuple[float, float, float]) -> None:
        if self._last is not None and t_s > self._last[0]:
            dt = t_s - self._last[0]
            (r0, p0, y0), (r1, p1, y1) = rpy, self._last[1]
            self.rates = (_wrap(r0 - r1) / dt, _wrap(p0 - p1) / dt, _wrap(y0 - y1) / dt)
        self._last = (t_s, rpy)

    def service(self, t_s: float, tol_s: float = 1e-6) -> int:
        """Send every message due at `t_s` (within `tol_s`); returns the number of datagrams sent."""
        if t_s + tol_s < self._next_any:
            return 0
        n = 0
        due = [k for k, t in self._next.items() if t_s + tol_s >= t]
        roll, pitch, yaw = (float(a) for a in self._orientation())
        rpy = (roll, pitch, yaw)
        self._update_rates(t_s, rpy)
        boot_ms = int(round((t_s - self.t0_s) * 1000.0)) & 0xFFFFFFFF
        for k in due:
            self._next[k] += self.periods_s[k]
            if self._next[k] <= t_s + tol_s:
                self._next[k] = t_s + self.periods_s[k]
            if not self.link_up:
                continue
            if k == "attitude":
                noisy = self._rng.normal(0.0, self.noise_rad, 3) + np.asarray(rpy)
                gyro = self._rng.normal(0.0, self.gyro_noise, 3) + np.asarray(self.rates)
                self.mav.attitude_send(boot_ms, *(float(_wrap(a)) for a in noisy), *(float(g) for g in gyro))
            elif k == "raw":
                mag = _mag_body_mgauss(*rpy)
                for name, r in zip(self.raw_messages, (self._rng, *self._rng_extra), strict=True):
                    acc = _gravity_body_mg(*rpy) + r.normal(0.0, self.accel_noise_mg, 3)
                    gyro = (np.asarray(self.rates) + r.normal(0.0, self.gyro_noise, 3)) * 1000.0
                    vals = (*(_i16(v) for v in acc), *(_i16(v) for v in gyro), *(_i16(v) for v in mag))
                    if name == "RAW_IMU":
                        self.mav.raw_imu_send(int(round((t_s - self.t0_s) * 1e6)), *vals)
                    else:
                        getattr(self.mav, f"{name.lower()}_send")(boot_ms, *vals)
            else:
                self.mav.heartbeat_send(mavlink2.MAV_TYPE_GENERIC, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0,
                                        mavlink2.MAV_STATE_ACTIVE)
            self.counts[k] += 1
            n += 1
        self._next_any = min(self._next.values())
        return n

    def drain(self) -> int:
        """Read (and discard) what the host sent us (its GCS heartbeats); returns the count."""
        n = 0
        while True:
            try:
                self._file.sock.recv(4096)
            except (BlockingIOError, OSError):
                self.host_datagrams += n
                return n
            n += 1

    def close(self) -> None:
        self._file.close()


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _i16(v: float) -> int:
    return int(min(max(round(float(v)), -32768), 32767))


def _rot_world_to_body(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Transpose of the aerospace ZYX rotation body → world (MAVLink ATTITUDE convention)."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))
    r_bw = np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])
    return r_bw.T


def _gravity_body_mg(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Specific force of a resting accelerometer (NED, z down): -g expressed in the body frame."""
    return _rot_world_to_body(roll, pitch, yaw) @ np.array([0.0, 0.0, -G_MG])


def _mag_body_mgauss(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """A 500 mgauss field pointing north, 60° down (mid-latitude), in the body frame."""
    f = 500.0 * np.array([math.cos(math.radians(60)), 0.0, math.sin(math.radians(60))])
    return _rot_world_to_body(roll, pitch, yaw) @ f
