"""The tip IMU over real pymavlink MAVLink 2 messages on loopback UDP (port 0: parallel-safe)."""

from __future__ import annotations

import importlib.util
import math
import select
import socket

import pytest
from pymavlink.dialects.v20 import common as mav2

from common.errors import ConfigError, SafetyFault
from drivers.backend import HardwareBackend
from drivers.clock import VirtualClock
from drivers.config import parse_config
from drivers.rig import Rig


class Sender:
    """A MAVLink 2 IMU: pymavlink's generated encoder over a UDP socket."""

    def __init__(self, target, system_id=1, component_id=1, sock=None):
        self.sock = sock or socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.target = target
        self.mav = mav2.MAVLink(self, srcSystem=system_id, srcComponent=component_id)

    def write(self, buf):
        self.sock.sendto(bytes(buf), self.target)

    def heartbeat(self):
        self.mav.heartbeat_send(mav2.MAV_TYPE_GENERIC, mav2.MAV_AUTOPILOT_INVALID, 0, 0,
                                mav2.MAV_STATE_ACTIVE)

    def attitude(self, roll, pitch, yaw, t_ms=1000):
        self.mav.attitude_send(t_ms, roll, pitch, yaw, 0.01, 0.02, 0.03)

    def raw_imu(self):
        self.mav.raw_imu_send(123456, 10, -20, 1000, 1, 2, 3, 100, 200, 300, 0, 2500)

    def close(self):
        self.sock.close()


def _imu_rig(extra=None, connection="udpin:127.0.0.1:0", **imu):
    data = {"imu": {"connection": connection, "system_id": 1, "heartbeat_timeout_s": 1.0, **imu}}
    data.update(extra or {})
    return Rig(parse_config(data, source="<imu test>"), backend=HardwareBackend(VirtualClock()))


def _pump_until(rig, pred, timeout_s=2.0):
    """Poll the IMU until pred(); waits on the socket with select (bounded, never sleeps)."""
    sock = rig.imu.conn.port
    for _ in range(200):
        rig.imu.poll()
        if pred():
            return True
        ready, _, _ = select.select([sock], [], [], timeout_s)
        if not ready:
            return pred()
    return pred()


@pytest.fixture
def imu_rig():
    rigs = []

    def make(*a, **kw):
        r = _imu_rig(*a, **kw)
        rigs.append(r)
        return r

    yield make
    for r in rigs:
        r.close()


def test_attitude_raw_heartbeat_over_udp(imu_rig):
    rig = imu_rig()
    events = []
    rig.subscribe(events.append)
    host, port = rig.imu.local_address
    assert host == "127.0.0.1" and port > 0
    s = Sender((host, port))
    try:
        s.heartbeat()
        s.attitude(0.1, -0.2, 0.3)
        s.raw_imu()
        assert _pump_until(rig, lambda: rig.imu.raw is not None and rig.imu.attitude is not None)
    finally:
        s.close()
    t, roll, pitch, yaw = rig.imu.attitude
    assert t == rig.clock.now()
    assert (roll, pitch, yaw) == pytest.approx((0.1, -0.2, 0.3), abs=1e-6)
    assert rig.imu.rates_rad_s == pytest.approx((0.01, 0.02, 0.03), abs=1e-6)
    assert rig.imu.last_heartbeat_t == rig.clock.now()
    _, mtype, raw = rig.imu.raw
    assert mtype == "RAW_IMU" and raw["zacc"] == 1000 and raw["xmag"] == 100
    topics = [e.topic for e in events if e.kind == "imu"]
    assert topics == ["/imu/attitude", "/imu/raw"]
    att = [e.payload for e in events if e.topic == "/imu/attitude"][0]
    assert att["roll_rad"] == pytest.approx(0.1) and att["time_boot_ms"] == 1000


def test_other_system_ids_are_ignored(imu_rig):
    rig = imu_rig()
    s = Sender(rig.imu.local_address, system_id=7)
    try:
        s.attitude(1.0, 1.0, 1.0)
        s.heartbeat()
        assert _pump_until(rig, lambda: rig.imu.ignored >= 2)
    finally:
        s.close()
    assert rig.imu.attitude is None and rig.imu.last_heartbeat_t is None


def test_garbage_is_a_protocol_error_not_a_crash(imu_rig):
    rig = imu_rig()
    s = Sender(rig.imu.local_address)
    try:
        s.sock.sendto(b"\xfd\x09\x00\x00\x00\x01\x01\x1e\x00\x00" + b"\x55" * 30, rig.imu.local_address)
        s.attitude(0.5, 0.0, 0.0)
        assert _pump_until(rig, lambda: rig.imu.attitude is not None)
    finally:
        s.close()
    assert rig.imu.protocol_errors >= 1
    assert rig.imu.attitude[1] == pytest.approx(0.5)


def test_nan_attitude_rejected(imu_rig):
    rig = imu_rig()
    s = Sender(rig.imu.local_address)
    try:
        s.attitude(float("nan"), 0.0, 0.0)
        s.attitude(0.25, 0.0, 0.0)
        assert _pump_until(rig, lambda: rig.imu.attitude is not None)
    finally:
        s.close()
    assert rig.imu.protocol_errors == 1 and rig.imu.attitude[1] == pytest.approx(0.25)


def test_udpout_sends_gcs_heartbeat_and_receives(imu_rig):
    dev = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    dev.bind(("127.0.0.1", 0))
    port = dev.getsockname()[1]
    try:
        rig = imu_rig(connection=f"udpout:127.0.0.1:{port}")
        rig.imu.poll()  # sends the GCS heartbeat: the device learns our address
        ready, _, _ = select.select([dev], [], [], 2.0)
        assert ready
        data, addr = dev.recvfrom(1024)
        parser = mav2.MAVLink(None)
        msgs = parser.parse_buffer(data)
        assert msgs[0].get_type() == "HEARTBEAT" and msgs[0].type == mav2.MAV_TYPE_GCS
        s = Sender(addr, sock=dev)
        s.attitude(0.0, 0.4, 0.0)
        sock = rig.imu.conn.port
        for _ in range(50):
            if rig.imu.attitude is not None:
                break
            select.select([sock], [], [], 2.0)
            rig.imu.poll()
        assert rig.imu.attitude[2] == pytest.approx(0.4)
    finally:
        dev.close()


def test_link_loss_stops_actuators(bench, fw):
    toml = {**fw.BASE_TOML, "imu": {"connection": "udpin:127.0.0.1:0", "heartbeat_timeout_s": 0.5}}
    env = bench(toml, start=False)
    rig = env.rig
    s = Sender(rig.imu.local_address)
    try:
        s.heartbeat()
        assert _pump_until(rig, lambda: rig.imu.last_heartbeat_t is not None)
    finally:
        s.close()
    fw.ready(env, "a1")
    rig.actuators["a1"].move_to(90.0, 1.0)
    t_hb = rig.imu.last_heartbeat_t
    with pytest.raises(SafetyFault) as ei:
        rig.wait(5.0)
    f = ei.value
    assert f.kind == "heartbeat" and f.device == "imu"
    assert "tip IMU (MAVLink udpin:127.0.0.1:0): heartbeat lost" in str(f)
    assert 0.5 < f.t_s - t_hb <= 0.5 + 0.02
    rig.clock.sleep(0.05)
    assert env.commands("a1")[-1] == "STOP" and env.actuators["a1"].mode == "idle"


def test_bad_connection_string():
    with pytest.raises(ConfigError, match=r"\[imu\] connection 'udpin:256.1.1.1:0': cannot open"):
        _imu_rig(connection="udpin:256.1.1.1:0")


def test_serial_connection_errors_are_clear():
    with pytest.raises(ConfigError, match=r"\[imu\] connection '/dev/nonexistent-imu': cannot open") as ei:
        _imu_rig(connection="/dev/nonexistent-imu")
    if importlib.util.find_spec("serial") is None:
        assert "pip install pyserial" in str(ei.value)


def test_poll_is_non_blocking(imu_rig):
    rig = imu_rig()
    assert rig.imu.poll() == 0
    assert math.isfinite(rig.clock.now())
