"""The same host code against a second, independent node: the `canopen` package's own `LocalNode` with the
shipped EDS, on its own `canopen.Network` (notifier thread, the package's heartbeat producer) on a python-can
virtual bus. The rig runs on the wall clock with its receive threads; every wait has an explicit bound.
"""

from __future__ import annotations

import itertools
import os
import threading
import time
import tomllib

import canopen
import pytest

from common.errors import SafetyFault
from drivers.canopen.config import GENERIC_DRIVE_EDS
from drivers.config import parse_config
from drivers.rig import Rig

SOD, RTSO, SO, OE, QSA, FAULT = 0x0240, 0x0231, 0x0233, 0x0237, 0x0217, 0x0208
_channels = itertools.count()


class Responder:
    """A minimal CiA 402 device written against the standard, on `canopen.LocalNode`."""

    def __init__(self, channel: str, node_id: int = 7):
        self.net = canopen.Network()
        self.net.connect(interface="virtual", channel=channel)
        self.node = canopen.LocalNode(node_id, str(GENERIC_DRIVE_EDS))
        self.net.add_node(self.node)
        self.net.subscribe(0, self._on_nmt)
        self.sw, self.cw, self.mode = SOD, 0, 0
        self.pos, self.target, self.speed, self.vel = 0.0, 0.0, 0.0, 0
        self.moving = self.homed = False
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._loop, daemon=True)
        self.thread.start()

    def _on_nmt(self, can_id, data, ts):
        nmt = self.node.nmt
        if data[0] in (0x81, 0x82):  # reset: boot-up, then PRE-OPERATIONAL (the package's own heartbeat)
            nmt.send_command(0x82)
            nmt.send_command(0x80)
        elif data[0] == 0x01:
            self.node.tpdo.read(from_od=False)
            self.node.rpdo.read(from_od=False)
            for m in self.node.rpdo.map.values():
                m.add_callback(self._on_rpdo)

    def _on_rpdo(self, m):
        vals = {v.index: v.raw for v in m.map}
        with self.lock:
            if 0x6060 in vals:
                self.mode = vals[0x6060]
            if 0x6081 in vals:
                self.speed, self.vel = vals[0x6081], vals[0x60FF]
            if 0x6040 in vals:
                self._controlword(vals[0x6040], vals.get(0x607A, 0))

    def _controlword(self, cw, target):
        prev, self.cw, st = self.cw, cw, self.sw
        if st == FAULT:
            if cw & 0x80 and not prev & 0x80:
                self.sw = SOD
            return
        if not cw & 0x02:
            st = SOD
        elif not cw & 0x04:
            st = QSA if st == OE else SOD
            self.moving = False
        elif cw & 0x0F == 0x06:
            st = RTSO
        elif cw & 0x0F == 0x07 and st in (RTSO, OE):
            st = SO
        elif cw & 0x0F == 0x0F and st in (SO, RTSO, QSA):
            st = OE
        self.sw = st
        if st == OE and cw & 0x10 and not prev & 0x10:
            if self.mode == 6:
                self.pos, self.moving, self.homed = 0.0, False, True
            elif self.mode == 1:
                self.target, self.moving = float(target), True

    def statusword(self):
        sw = self.sw
        if sw in (OE, QSA):
            if self.mode == 6:
                sw |= 0x1400 if self.homed else 0x0400
            elif self.mode == 1:
                sw |= (0 if self.moving else 0x0400) | (0x1000 if self.cw & 0x10 else 0)
        return sw

    def _loop(self):
        dt = 0.01
        while not self.stop.wait(dt):
            with self.lock:
                if self.moving:
                    step = self.speed * dt
                    d = self.target - self.pos
                    self.pos = self.target if abs(d) <= step else self.pos + step * (1 if d > 0 else -1)
                    self.moving = self.pos != self.target
                sw, pos = self.statusword(), int(round(self.pos))
            if self.node.nmt.state != "OPERATIONAL":
                continue
            t1, t2 = self.node.tpdo.map[1], self.node.tpdo.map[2]
            if t1.enabled and t2.enabled:
                t2.map[0].raw, t2.map[1].raw = int(self.speed if self.moving else 0), 1
                t2.transmit()
                t1.map[0].raw, t1.map[1].raw, t1.map[2].raw = sw, pos, 100
                t1.transmit()

    def close(self):
        self.stop.set()
        self.thread.join(1.0)
        self.node.nmt.stop_heartbeat()
        self.net.disconnect()


@pytest.fixture
def bench():
    channel = f"canopen-localnode-{os.getpid()}-{next(_channels)}"
    responder = Responder(channel)
    cfg = parse_config(
        tomllib.loads(f"""
[safety]
heartbeat_timeout_s = 0.5
[buses.can0]
interface = "virtual"
channel = "{channel}"
[actuators.x]
protocol = "cia402"
node_id = 7
travel_mm = [0.0, 100.0]
max_speed_mm_s = 10.0
max_accel_mm_s2 = 100.0
counts_per_mm = 1000
vendor_id = 0x0CB0
product_code = 0x0402
"""),
        source="<localnode test>",
    )
    t0 = time.monotonic()
    rig = Rig(cfg)
    open_s = time.monotonic() - t0
    yield rig, responder, open_s
    rig.close()
    responder.close()


@pytest.mark.timeout(30)
def test_host_against_canopen_localnode(bench):
    rig, responder, open_s = bench
    a = rig.actuators["x"]
    assert open_s < 5.0  # NMT, identity, ~40 SDO transfers, PDO read-back
    assert a.identity["product_code"] == 0x0402
    assert a.pdo_mapping["TPDO1"] == [(0x6041, 0), (0x6064, 0), (0x6078, 0)]
    od = responder.node
    assert od.sdo[0x607D][2].raw == 100_000 and od.sdo[0x6098].raw == 17 and od.sdo[0x1017].raw == 100
    assert rig.wait_until(lambda: a.state is not None and a.hb_state_name == "OPERATIONAL", 2.0)
    a.enable()
    assert rig.wait_until(lambda: a.state.enabled, 2.0) and a.ds402 == "OPERATION ENABLED"
    a.home()
    assert rig.wait_until(lambda: a.state.homed, 2.0)
    a.move_to(0.5, 10.0)
    assert rig.wait_until(a.at_target, 3.0)
    assert a.state.position_mm == pytest.approx(0.5, abs=1e-3)
    a.stop()
    assert rig.wait_until(lambda: a.ds402 == "QUICK STOP ACTIVE", 2.0)
    od.emcy.send(0x8611, 0x21)
    with pytest.raises(SafetyFault, match="EMCY 0x8611 following error, error register 0x21"):
        rig.wait(2.0)
    assert rig.faults[0].kind == "device"
