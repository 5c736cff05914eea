"""The tip IMU over MAVLink 2 with pymavlink: ATTITUDE, a raw IMU message, HEARTBEAT.

The connection string comes from ``[imu] connection`` (pymavlink syntax:
``udpin:HOST:PORT`` listens — port 0 picks a free port, see `local_address` —,
``udpout:HOST:PORT`` sends to the IMU, or a serial device with ``baud``).
`poll()` drains the link without blocking; every message is stamped with the
bench clock. The host sends a GCS HEARTBEAT every ``gcs_heartbeat_period_s`` so
an emulator or a companion computer learns its address. No IMU HEARTBEAT for
``heartbeat_timeout_s`` → the safety layer trips ("heartbeat", device "imu").

Raw sensor data: autopilots send several IMU messages in different units (ArduPilot: RAW_IMU
for the first IMU, SCALED_IMU2 / SCALED_IMU3 for the others). ``[imu] raw_message`` chooses
the one read (default RAW_IMU); the others are ignored (counted). Each accepted message goes
to ``/imu/raw`` with its MAVLink fields as sent, its ``type`` (which message it was) and the
readings in SI (`SI_SCALES`): ``acc_m_s2``, ``gyro_rad_s``, ``mag_t`` (x, y, z each).
RAW_IMU is read with ArduPilot's scaling (mG, mrad/s, mgauss — the same as SCALED_IMU*);
HIGHRES_IMU is already m/s², rad/s, gauss.
"""

from __future__ import annotations

import math
import os
from typing import Any

os.environ.setdefault("MAVLINK20", "1")  # MAVLink 2 framing (pymavlink reads it at import)

from pymavlink import mavutil  # noqa: E402

from common.errors import ConfigError  # noqa: E402
from common.events import EventHub  # noqa: E402
from drivers.clock import Clock  # noqa: E402
from drivers.config import ImuConfig  # noqa: E402

RAW_TYPES = ("RAW_IMU", "SCALED_IMU", "SCALED_IMU2", "SCALED_IMU3", "HIGHRES_IMU")
_RAW_FIELDS = ("xacc", "yacc", "zacc", "xgyro", "ygyro", "zgyro", "xmag", "ymag", "zmag")
_G = 9.80665  # standard gravity, m/s² per g
_MILLI = (_G * 1e-3, 1e-3, 1e-7)  # mG → m/s², mrad/s → rad/s, mgauss → T (1 gauss = 1e-4 T)
#: (accelerometer, gyroscope, magnetometer) scale to SI of each raw message's fields
SI_SCALES = {"RAW_IMU": _MILLI, "SCALED_IMU": _MILLI, "SCALED_IMU2": _MILLI, "SCALED_IMU3": _MILLI,
             "HIGHRES_IMU": (1.0, 1.0, 1e-4)}


def raw_to_si(mtype: str, fields: dict[str, float]) -> dict[str, list[float]]:
    """acc_m_s2, gyro_rad_s, mag_t (x, y, z) of a raw IMU message's fields (`SI_SCALES`)."""
    ka, kg, km = SI_SCALES[mtype]
    return {"acc_m_s2": [fields["xacc"] * ka, fields["yacc"] * ka, fields["zacc"] * ka],
            "gyro_rad_s": [fields["xgyro"] * kg, fields["ygyro"] * kg, fields["zgyro"] * kg],
            "mag_t": [fields["xmag"] * km, fields["ymag"] * km, fields["zmag"] * km]}


class TipImu:
    """MAVLink tip IMU. `.attitude` -> (t_s, roll, pitch, yaw) in rad, None before the first ATTITUDE."""

    def __init__(self, config: ImuConfig, clock: Clock, hub: EventHub, safety: Any = None, *,
                 connection: Any = None):
        self.config = config
        self.clock = clock
        self.hub = hub
        self.safety = safety
        self.name = "imu"
        if connection is None:
            try:
                connection = mavutil.mavlink_connection(
                    config.connection, baud=config.baud,
                    source_system=config.source_system, source_component=config.source_component,
                )
            except ModuleNotFoundError as exc:  # pymavlink opens serial ports through pyserial
                raise ConfigError(
                    f"[imu] connection {config.connection!r}: cannot open: {exc} (a serial IMU needs "
                    f"pyserial: pip install pyserial; or use a udpin:/udpout: connection)"
                ) from None
            except Exception as exc:  # socket/serial errors
                raise ConfigError(f"[imu] connection {config.connection!r}: cannot open: {exc}") from None
        self.conn = connection
        self.attitude: tuple[float, float, float, float] | None = None
        self.rates_rad_s: tuple[float, float, float] | None = None
        #: latest raw IMU message of the configured type: (t_s, type, {field: value})
        self.raw: tuple[float, str, dict[str, float]] | None = None
        #: the raw MAVLink message read ([imu] raw_message); the other raw types are ignored
        self.raw_message = config.raw_message
        #: latest raw reading in SI: {"acc_m_s2": [x, y, z], "gyro_rad_s": …, "mag_t": …}
        self.raw_si: dict[str, list[float]] | None = None
        self.last_heartbeat_t: float | None = None
        self.messages = 0
        self.protocol_errors = 0
        self.ignored = 0
        self.last_problem: str | None = None
        self._next_gcs_hb = -math.inf
        if safety is not None:
            safety.watch("imu", f"tip IMU (MAVLink {config.connection})", config.heartbeat_timeout_s,
                         lambda: self.last_heartbeat_t,
                         hint="check the IMU's power, cable and the [imu] connection string")

    @property
    def socket(self) -> Any:
        """The link's local UDP socket (what `select` can wait on), None for a serial link."""
        port = getattr(self.conn, "port", None)  # pymavlink: a socket for udp links, a Serial otherwise
        return port if port is not None and hasattr(port, "getsockname") else None

    @property
    def local_address(self) -> tuple[str, int] | None:
        """(host, port) of the local UDP socket (the bound port for udpin:HOST:0), None for serial."""
        sock = self.socket
        if sock is None:
            return None
        host, p = sock.getsockname()[:2]
        return (host, int(p))

    def poll(self, max_messages: int = 1000) -> int:
        """Receive every pending message without blocking; returns how many were handled."""
        t = self.clock.now()
        if t >= self._next_gcs_hb:
            self._next_gcs_hb = t + self.config.gcs_heartbeat_period_s
            self._send_gcs_heartbeat()
        n = 0
        recv = self.conn.recv_msg
        while n < max_messages:
            msg = recv()
            if msg is None:
                break
            n += 1
            self._handle(msg, self.clock.now())
        return n

    def _send_gcs_heartbeat(self) -> None:
        try:
            self.conn.mav.heartbeat_send(
                mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0
            )
        except OSError:
            pass  # udpin before any peer is known, or the peer is gone: heartbeat watch reports it

    def _handle(self, msg: Any, t: float) -> None:
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            self.protocol_errors += 1
            self.last_problem = "bad MAVLink data (CRC or framing)"
            return
        sysid = self.config.system_id
        if sysid is not None and msg.get_srcSystem() != sysid:
            self.ignored += 1
            return
        cid = self.config.component_id
        if cid is not None and msg.get_srcComponent() != cid:
            self.ignored += 1
            return
        self.messages += 1
        if mtype == "HEARTBEAT":
            if msg.type == mavutil.mavlink.MAV_TYPE_GCS:
                self.ignored += 1
                return
            self.last_heartbeat_t = t
        elif mtype == "ATTITUDE":
            vals = (msg.roll, msg.pitch, msg.yaw, msg.rollspeed, msg.pitchspeed, msg.yawspeed)
            if not all(math.isfinite(v) for v in vals):
                self.protocol_errors += 1
                self.last_problem = f"ATTITUDE with non-finite values {vals}"
                return
            self.attitude = (t, msg.roll, msg.pitch, msg.yaw)
            self.rates_rad_s = (msg.rollspeed, msg.pitchspeed, msg.yawspeed)
            if self.hub.subscribers:
                self.hub.emit("imu", "/imu/attitude", t, {
                    "t_s": t, "time_boot_ms": msg.time_boot_ms,
                    "roll_rad": msg.roll, "pitch_rad": msg.pitch, "yaw_rad": msg.yaw,
                    "rollspeed_rad_s": msg.rollspeed, "pitchspeed_rad_s": msg.pitchspeed,
                    "yawspeed_rad_s": msg.yawspeed,
                })
        elif mtype == self.raw_message:
            fields = {k: getattr(msg, k) for k in _RAW_FIELDS if hasattr(msg, k)}
            if not all(isinstance(v, int) or math.isfinite(v) for v in fields.values()):
                self.protocol_errors += 1
                self.last_problem = f"{mtype} with non-finite values"
                return
            self.raw = (t, mtype, fields)
            self.raw_si = raw_to_si(mtype, fields)
            if self.hub.subscribers:
                payload = {"t_s": t, "type": mtype}
                payload.update(fields)
                payload.update(self.raw_si)
                self.hub.emit("imu", "/imu/raw", t, payload)
        else:
            self.ignored += 1

    def close(self) -> None:
        try:
            self.conn.close()
        except Exception:  # noqa: BLE001 - best effort
            pass
