"""The wire protocol: DBC loads strict and warning-free, every message round-trips, and a
back-to-back suite (like python-can's back2back tests) runs over any python-can bus:
BENCH_TEST_BUS="interface:channel" (default: a fresh `virtual` channel).
"""

from __future__ import annotations

import math
import warnings

import can
import cantools
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.errors import ConfigError, ProtocolError
from common.events import EventHub
from drivers.can_link import CanLink, Codec, DeviceStats
from drivers.clock import VirtualClock
from drivers.config import DBC_PATH


def test_dbc_loads_strict_without_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        db = cantools.database.load_file(str(DBC_PATH), strict=True)
    names = {m.name for m in db.messages}
    assert names == {"ESTOP", "ACT_CMD", "ACT_STATUS", "FORCE_DATA", "FORCE_CMD", "HEARTBEAT"}
    # the template ids of docs/contracts.md
    ids = {m.name: m.frame_id for m in db.messages}
    assert ids == {"ESTOP": 0x001, "ACT_CMD": 0x200, "ACT_STATUS": 0x280, "FORCE_DATA": 0x300,
                   "FORCE_CMD": 0x400, "HEARTBEAT": 0x700}


def _signal_values(message, draw):
    out = {}
    for s in message.signals:
        lo, hi = float(s.minimum), float(s.maximum)
        if s.scale == 1 and s.offset == 0:
            out[s.name] = draw(st.integers(int(lo), int(hi)))
        else:
            raw_lo, raw_hi = math.ceil(lo / s.scale), math.floor(hi / s.scale)
            out[s.name] = draw(st.integers(raw_lo, raw_hi)) * s.scale
    return out


@pytest.mark.parametrize("name", ["ESTOP", "ACT_CMD", "ACT_STATUS", "FORCE_DATA", "FORCE_CMD", "HEARTBEAT"])
@settings(max_examples=60, deadline=None)
@given(data=st.data(), node=st.integers(1, 127))
def test_every_message_round_trips(name, data, node):
    codec = Codec()
    m = codec.message(name)
    values = _signal_values(m, data.draw)
    n = None if name == "ESTOP" else node
    msg = codec.encode(name, n, values)
    got_name, got_node, got = codec.decode(msg)
    assert got_name == name
    assert got_node == (0 if name == "ESTOP" else node)
    assert msg.arbitration_id == m.frame_id + (node if n else 0)
    for k, v in values.items():
        s = m.get_signal_by_name(k)
        assert got[k] == pytest.approx(v, abs=abs(s.scale) * 1e-6), k


def test_codec_rejects_bad_frames():
    codec = Codec()
    good = codec.encode("ACT_STATUS", 3, dict(
        act_position=1.0, act_velocity=0.0, act_current=0.0, act_enabled=1, act_homed=1, act_moving=0,
        act_limit_low=0, act_limit_high=0, act_fault=0))
    with pytest.raises(ProtocolError, match="length 7, expected 8"):
        codec.decode(can.Message(arbitration_id=0x283, data=good.data[:7], is_extended_id=False))
    data = bytearray(good.data)
    data[7] = 200  # act_fault 200 > 7
    with pytest.raises(ProtocolError, match="act_fault = 200 outside"):
        codec.decode(can.Message(arbitration_id=0x283, data=data, is_extended_id=False))
    with pytest.raises(ProtocolError, match="unknown frame id 0x123"):
        codec.decode(can.Message(arbitration_id=0x123, data=b"", is_extended_id=False))
    with pytest.raises(ProtocolError, match="cannot encode"):
        codec.encode("ACT_CMD", 1, {"act_command": 4, "act_seq": 0, "act_target_position": 5000.0,
                                   "act_speed": 1.0})


# --------------------------------------------------------------------------- back to back


@pytest.fixture
def bus_pair(fw):
    iface, channel = fw.bus_spec()
    if channel is None:
        channel = fw.unique_channel("b2b")
    a = can.Bus(interface=iface, channel=channel)
    b = can.Bus(interface=iface, channel=channel)
    yield a, b
    a.shutdown()
    b.shutdown()


def _link(bus, clock):
    codec = Codec()
    link = CanLink("b2b", bus, codec, clock, EventHub(), owns_bus=False)
    got: dict[str, list] = {}
    stats = DeviceStats()
    for name, fid in (("ACT_STATUS", 0x285), ("FORCE_DATA", 0x311), ("HEARTBEAT", 0x705)):
        link.register(fid, name, lambda v, t, name=name: got.setdefault(name, []).append((t, v)), stats)
    return link, got, stats


def _recv_all(link, n, bus_timeout=2.0):
    """Poll until n frames arrived (virtual: immediately; real buses: bounded by bus_timeout)."""
    total = link.poll()
    if total >= n:
        return total
    while total < n:
        msg = link.bus.recv(bus_timeout)
        if msg is None:
            break
        link.dispatch(msg)
        total += 1 + link.poll()
    return total


def test_back_to_back_decode_and_dispatch(bus_pair):
    a, b = bus_pair
    clock = VirtualClock()
    link, got, stats = _link(b, clock)
    codec = link.codec
    frames = [
        codec.encode("ACT_STATUS", 5, dict(act_position=-12.345, act_velocity=3.21, act_current=-0.4,
                                           act_enabled=1, act_homed=0, act_moving=1, act_limit_low=0,
                                           act_limit_high=1, act_fault=0)),
        codec.encode("FORCE_DATA", 0x11, dict(force_counts=-8388608, force_seq=255, force_overload=0,
                                              force_adc_error=0, force_tared=1)),
        codec.encode("HEARTBEAT", 5, dict(hb_state=5, hb_counter=7)),
    ]
    for f in frames:
        a.send(f)
    assert _recv_all(link, 3) == 3
    assert got["ACT_STATUS"][0][1]["act_position"] == pytest.approx(-12.345)
    assert got["ACT_STATUS"][0][1]["act_limit_high"] == 1
    assert got["FORCE_DATA"][0][1]["force_counts"] == -8388608
    assert got["HEARTBEAT"][0][1] == {"hb_state": 5, "hb_counter": 7}
    assert got["ACT_STATUS"][0][0] == clock.now()  # stamped with the bench clock
    assert link.stats.rx == 3 and link.stats.protocol_errors == 0 and stats.frames == 3


def test_back_to_back_bad_frames_counted_never_passed_on(bus_pair, fw):
    a, b = bus_pair
    clock = VirtualClock()
    link, got, stats = _link(b, clock)
    status = fw.frame("ACT_STATUS", 5, act_position=1.0, act_velocity=0.0, act_current=0.0, act_enabled=1,
                      act_homed=1, act_moving=0, act_limit_low=0, act_limit_high=0, act_fault=0)
    bad = [
        can.Message(arbitration_id=0x285, data=status.data[:6], is_extended_id=False),        # short
        can.Message(arbitration_id=0x285, data=bytes(status.data[:5]), is_extended_id=False),  # short
        can.Message(arbitration_id=0x285, data=bytes([0xFF, 0xFF, 0x7F]) + bytes(status.data[3:]),
                    is_extended_id=False),                                                   # +8388.6 mm
        can.Message(arbitration_id=0x285, data=bytes(status.data[:7]) + bytes([9]),
                    is_extended_id=False),                                                   # fault 9
        can.Message(arbitration_id=0x311, data=b"\0\0\0\0\0\0\0\0", is_extended_id=False),    # 8 != 6
        can.Message(arbitration_id=0x123, data=b"\1\2", is_extended_id=False),                # unknown
        can.Message(arbitration_id=0x285, data=status.data, is_extended_id=True),             # 29-bit
        can.Message(arbitration_id=0x286, data=status.data, is_extended_id=False),            # other node
    ]
    for m in bad:
        a.send(m)
    a.send(status)
    assert _recv_all(link, len(bad) + 1) == len(bad) + 1
    assert link.stats.protocol_errors == 5
    assert link.stats.unknown == 2
    assert link.stats.ignored == 1
    assert stats.protocol_errors == 5
    assert [v["act_position"] for _, v in got["ACT_STATUS"]] == [1.0]  # only the good frame
    assert "FORCE_DATA" not in got
    assert "length 8, expected 6" in stats.last_problem


def test_nan_is_rejected_on_a_float_signal(tmp_path):
    """A float signal (IEEE) carrying NaN is a protocol error (the range check catches NaN)."""
    dbc = DBC_PATH.read_text() + (
        '\nBO_ 1536 FLOATY: 4 FORCE\n SG_ f_val : 0|32@1- (1,0) [-100|100] "" HOST\n'
        "\nSIG_VALTYPE_ 1536 f_val : 1;\n")
    p = tmp_path / "floaty.dbc"
    p.write_text(dbc)
    codec = Codec(p)
    import struct

    link = CanLink("x", can.Bus(interface="virtual", channel="nan-test"), codec, VirtualClock(), EventHub())
    got = []
    stats = DeviceStats()
    link.register(0x601, "FLOATY", lambda v, t: got.append(v), stats)
    for value in (float("nan"), 1.5):
        link.dispatch(can.Message(arbitration_id=0x601, data=struct.pack("<f", value), is_extended_id=False))
    link.close()
    assert stats.protocol_errors == 1 and got == [{"f_val": 1.5}]


def test_error_frames_and_remote_frames(bus_pair):
    a, b = bus_pair
    link, got, stats = _link(b, VirtualClock())
    link.dispatch(can.Message(arbitration_id=0x285, is_error_frame=True, data=b""))
    link.dispatch(can.Message(arbitration_id=0x285, is_remote_frame=True, is_extended_id=False, dlc=8))
    assert link.stats.error_frames == 1
    assert link.stats.unknown == 1
    assert not got


class _NullBus(can.BusABC):
    def __init__(self):
        super().__init__(channel="null")

    def send(self, msg, timeout=None):
        pass

    def _recv_internal(self, timeout):
        return None, False


_frames = st.lists(st.tuples(
    st.one_of(st.integers(0, 0x7FF), st.sampled_from([0x001, 0x281, 0x282, 0x311, 0x314, 0x701, 0x711])),
    st.binary(min_size=0, max_size=8),
    st.booleans(),
), min_size=1, max_size=60)


@settings(max_examples=150, deadline=None)
@given(frames=_frames)
def test_fuzzed_frames_never_crash_never_pass_bad_values(frames):
    """Random ids and payloads: no exception escapes, every accepted reading is within the DBC ranges,
    and every frame is accounted for (accepted, unknown, ignored or protocol error)."""
    from drivers.backend import HardwareBackend
    from drivers.config import parse_config
    from drivers.rig import Rig

    cfg = parse_config({
        "buses": {"can0": {"interface": "virtual"}},
        "safety": {"heartbeat_timeout_s": 1000.0},
        "actuators": {"a1": {"node": 1, "travel_mm": [0, 100], "max_speed_mm_s": 20, "max_accel_mm_s2": 100},
                      "a2": {"node": 2, "travel_mm": [0, 100], "max_speed_mm_s": 20, "max_accel_mm_s2": 100}},
        "loadcells": {"tip": {"node": 17, "gain_n_per_count": 1e-4}},
        "tension": {"node": 20, "gain_n_per_count": 1e-3},
    }, source="<fuzz>")
    bus = _NullBus()
    rig = Rig(cfg, backend=HardwareBackend(VirtualClock(), buses={"can0": bus}), set_rates=False)
    states = []
    rig.subscribe(lambda e: states.append(e) if e.kind == "state" else None)
    link = rig.links["can0"]
    codec = link.codec
    try:
        for fid, data, ext in frames:
            link.dispatch(can.Message(arbitration_id=fid, data=data, is_extended_id=ext))
        st_ = link.stats
        devices = list(rig.actuators.values()) + list(rig.force_sensors.values())
        accepted = sum(d.stats.frames for d in devices)
        accepted += rig.estop_stats.frames
        assert st_.rx == len(frames)
        assert st_.rx == accepted + st_.unknown + st_.ignored + st_.protocol_errors + st_.error_frames
        assert st_.handler_errors == 0
        status = codec.message("ACT_STATUS")
        for e in states:
            if e.topic.startswith("/actuators/"):
                p = e.payload
                for sig, key in (("act_position", "position_mm"), ("act_velocity", "velocity_mm_s"),
                                 ("act_current", "current_a"), ("act_fault", "fault")):
                    s = status.get_signal_by_name(sig)
                    assert s.minimum - 1e-9 <= p[key] <= s.maximum + 1e-9
            else:
                assert -8388608 <= e.payload["counts"] <= 8388607
    finally:
        rig.close(stop=False)
        bus.shutdown()


@pytest.mark.parametrize("extreme", ["minimum", "maximum"])
def test_back_to_back_every_message_at_its_range_limits(bus_pair, extreme):
    """Every DBC message with every signal at its DBC minimum / maximum crosses the bus intact."""
    a, b = bus_pair
    codec = Codec()
    sent = {}
    for m in codec.db.messages:
        values = {s.name: getattr(s, extreme) for s in m.signals}
        node = None if m.name == "ESTOP" else 0x55
        a.send(codec.encode(m.name, node, values))
        sent[m.name] = values
    got = {}
    for _ in range(len(sent)):
        msg = b.recv(2.0)
        assert msg is not None, "frame lost on the bus"
        name, node, values = codec.decode(msg)
        assert node == (0 if name == "ESTOP" else 0x55)
        got[name] = values
    assert set(got) == set(sent)
    for name, values in sent.items():
        m = codec.message(name)
        for k, v in values.items():
            assert got[name][k] == pytest.approx(v, abs=abs(m.get_signal_by_name(k).scale) * 1e-6), (name, k)


# --------------------------------------------------------------------------- one codec, one set of constants


def test_drivers_and_emulators_share_one_codec():
    """The emulators' FrameCodec is drivers.protocol.Codec (only the decode policy differs)."""
    from drivers import protocol
    from drivers.sim import firmware as fw

    host, dev = Codec(), fw.FrameCodec()
    assert isinstance(dev, protocol.Codec) and Codec is protocol.Codec
    assert dev.db is host.db  # the same cantools database, loaded once
    bad = can.Message(arbitration_id=0x283, data=b"\x00", is_extended_id=False)
    assert dev.decode(bad) is None
    with pytest.raises(ProtocolError):
        host.decode(bad)


def test_protocol_constants_are_the_dbc_value_tables():
    from drivers.sim import firmware as fw

    codec = Codec()
    k = codec.constants
    tables = {("ACT_CMD", "act_command"): k.act_command, ("ACT_STATUS", "act_fault"): k.act_fault,
              ("FORCE_CMD", "force_command"): k.force_command, ("HEARTBEAT", "hb_state"): k.hb_state}
    for (msg, sig), table in tables.items():
        choices = codec.db.get_message_by_name(msg).get_signal_by_name(sig).choices
        assert table == {str(v): int(c) for c, v in choices.items()}
    assert (fw.CMD_ENABLE, fw.CMD_RESET_FAULT) == (k.act_command["ENABLE"], k.act_command["RESET_FAULT"])
    assert (fw.FAULT_DRIVER, fw.FAULT_COMMAND_TIMEOUT) == (k.act_fault["DRIVER_FAULT"],
                                                           k.act_fault["COMMAND_TIMEOUT"])
    assert (fw.FCMD_TARE, fw.NMT_OPERATIONAL) == (k.force_command["TARE"], k.hb_state["OPERATIONAL"])
    assert fw.ACT_STATUS == codec.frame_id("ACT_STATUS") and fw.HEARTBEAT == codec.frame_id("HEARTBEAT")
    with pytest.raises(ConfigError, match="no value table"):
        codec.codes("ACT_STATUS", "act_position")


@pytest.mark.parametrize("name", ["ESTOP", "ACT_CMD", "ACT_STATUS", "FORCE_DATA", "FORCE_CMD", "HEARTBEAT"])
@settings(max_examples=40, deadline=None)
@given(data=st.data(), node=st.integers(1, 127))
def test_device_frames_equal_host_frames_byte_for_byte(name, data, node):
    """Codec.frame (emulators, precompiled encoder) == Codec.encode (drivers, cantools strict)."""
    codec = Codec()
    values = _signal_values(codec.message(name), data.draw)
    n = 0 if name == "ESTOP" else node
    dev = codec.frame(name, n, values, 1.5)
    host = codec.encode(name, None if name == "ESTOP" else node, values)
    assert (dev.arbitration_id, bytes(dev.data)) == (host.arbitration_id, bytes(host.data))


def test_no_private_cantools_attributes():
    """The fast encoder is built from cantools' public API, not Message._codecs."""
    import pathlib
    import re

    root = pathlib.Path(__file__).resolve().parents[2] / "drivers"
    for path in root.rglob("*.py"):
        assert not re.search(r"\b_codecs\b", path.read_text(encoding="utf-8")), path
