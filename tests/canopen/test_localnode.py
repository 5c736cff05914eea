"""The same host code against a second, independent node: the `canopen` package's own `LocalNode` built from
an EDS (the shipped generic one and the real vendor files of tests/canopen/eds/), on its own
`canopen.Network` (notifier thread, the package's heartbeat producer) on a python-can virtual bus. The rig
runs on the wall clock with its receive threads; every wait has an explicit bound.
"""

from __future__ import annotations

import itertools
import os
import threading
import time
import tomllib
from pathlib import Path

import canopen
import pytest

from common.errors import ConfigError, SafetyFault
from drivers.canopen.config import GENERIC_DRIVE_EDS
from drivers.config import parse_config
from drivers.rig import Rig

SOD, RTSO, SO, OE, QSA, FAULT = 0x0240, 0x0231, 0x0233, 0x0237, 0x0217, 0x0208
_channels = itertools.count()


class Responder:
    """A minimal CiA 402 device written against the standard, on `canopen.LocalNode`."""

    def __init__(self, channel: str, node_id: int = 7, eds: Path = GENERIC_DRIVE_EDS):
        self.net = canopen.Network()
        self.net.connect(interface="virtual", channel=channel)
        self.node = canopen.LocalNode(node_id, str(eds))
        self.net.add_node(self.node)
        self.net.subscribe(0, self._on_nmt)
        self.node.add_write_callback(self._on_sdo_write)
        self.node.add_read_callback(self._on_sdo_read)
        #: objects a real EDS gives no default for: what the firmware would answer
        self.power_on = {(0x1018, 2): 0x0402, (0x1018, 3): 1, (0x1018, 4): 77, (0x6075, 0): 1000}
        self.sw, self.cw, self.mode = SOD, 0, 0
        self.objects = {0x607A: 0, 0x6081: 0, 0x60FF: 0}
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

    def _on_sdo_read(self, index, subindex, od, **kw):
        try:
            self.node.data_store[index][subindex]
            return None
        except KeyError:
            if od.value is None and od.default is None:
                return self.power_on.get((index, subindex), 0)
        return None

    def _on_sdo_write(self, index, subindex, od, data, **kw):
        """Command objects over SDO (an EDS where they are not PDO-mappable) act like their RPDO."""
        if index in (0x6040, 0x607A, 0x6060, 0x6081, 0x60FF):
            self._apply({index: od.decode_raw(data)})

    def _on_rpdo(self, m):
        self._apply({v.index: v.raw for v in m.map})

    def _apply(self, changed):
        with self.lock:
            self.objects.update(changed)
            o = self.objects
            self.mode = o.get(0x6060, self.mode)
            self.speed, self.vel = o[0x6081], o[0x60FF]
            if 0x6040 in changed:
                self._controlword(changed[0x6040], o[0x607A])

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
            values = {0x6041: sw, 0x6064: pos, 0x6078: 100, 0x606C: int(self.speed if self.moving else 0),
                      0x60FD: 1}
            maps = [m for m in self.node.tpdo.map.values() if m.enabled and m.map]
            for m in reversed(maps):  # the statusword's TPDO (the lowest) last
                for var in m.map:
                    var.raw = values.get(var.index, 0)
                m.transmit()

    def close(self):
        self.stop.set()
        self.thread.join(1.0)
        self.node.nmt.stop_heartbeat()
        self.net.disconnect()


def open_bench(eds: Path = GENERIC_DRIVE_EDS, extra: str = ""):
    channel = f"canopen-localnode-{os.getpid()}-{next(_channels)}"
    responder = Responder(channel, eds=eds)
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
eds = "{eds}"
{extra}
"""),
        source="<localnode test>",
    )
    t0 = time.monotonic()
    try:
        rig = Rig(cfg)
    except BaseException:
        responder.close()
        raise
    return rig, responder, time.monotonic() - t0


@pytest.fixture
def bench():
    rig, responder, open_s = open_bench(extra="vendor_id = 0x0CB0\nproduct_code = 0x0402")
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


VENDOR = Path(__file__).resolve().parent / "eds"


@pytest.mark.timeout(30)
@pytest.mark.parametrize("eds, extra, tpdos", [
    ("schunk.eds", "allow_no_quick_stop_option = true", {"TPDO1": [(0x6041, 0), (0x6064, 0)]}),
    ("technosoft-isd860.eds", "allow_no_quick_stop_option = true\nallow_no_host_watchdog = true",
     {"TPDO1": [(0x6041, 0)], "TPDO2": [(0x6064, 0), (0x606C, 0)]}),
])
def test_host_against_a_localnode_of_a_vendor_eds(eds, extra, tpdos):
    """The start-up (identity, SDO configuration of the objects the EDS has, the planned PDOs saved and read
    back) and a move, against canopen's own LocalNode built from the vendor's EDS."""
    rig, responder, _ = open_bench(VENDOR / eds, extra)
    try:
        a = rig.actuators["x"]
        assert {k: v for k, v in a.pdo_mapping.items() if k.startswith("TPDO")} == tpdos
        assert responder.node.sdo[0x1017].raw == 100
        assert a.notes  # what the EDS lacks, one line each
        assert rig.wait_until(lambda: a.state is not None and a.hb_state_name == "OPERATIONAL", 2.0)
        a.enable()
        assert rig.wait_until(lambda: a.state.enabled, 2.0)
        a.home()
        assert rig.wait_until(lambda: a.state.homed, 2.0)
        a.move_to(0.5, 10.0)
        assert rig.wait_until(a.at_target, 3.0)
        assert a.state.position_mm == pytest.approx(0.5, abs=1e-3)
    finally:
        rig.close()
        responder.close()


@pytest.mark.timeout(30)
def test_python_canopen_sample_against_its_localnode_is_refused_naming_sync():
    """python-canopen's test EDS as an amplifier (process value 0x2004 INTEGER32): identity read and the
    heartbeat written on the LocalNode, then refused by name: its TPDOs have no event timer (SYNC only)."""
    channel = f"canopen-localnode-{os.getpid()}-{next(_channels)}"
    responder = Responder(channel, node_id=9, eds=VENDOR / "python-canopen-sample.eds")
    cfg = parse_config(tomllib.loads(f"""
[buses.can0]
interface = "virtual"
channel = "{channel}"
[loadcells.f]
protocol = "canopen-ai"
eds = "{VENDOR / "python-canopen-sample.eds"}"
node_id = 9
force_per_count_n = 1.0e-5
pv_index = 0x2004
pv_subindex = 0
status_index = 0
offset_index = 0
"""), source="<localnode test>")
    try:
        with pytest.raises(ConfigError, match=r"TPDO1 of the EDS .*no event timer \(0x1800:5\)"):
            Rig(cfg)
        assert responder.node.sdo[0x1017].raw == 100
    finally:
        responder.close()
