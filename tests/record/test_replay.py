"""ReplayBus (python-can interface "replay") and ReplayCamera: frames, pacing in injected
virtual time (no wall sleeps), start offset, loop, filters, and the drivers on a log."""

import uuid

import can
import cantools
import cv2
import numpy as np
import pytest

from bench.record import Recorder, open_log
from bench.record.replay_bus import ReplayBus
from bench.record.replay_camera import ReplayCamera
from common.errors import RecordingError
from drivers.backend import HardwareBackend
from drivers.clock import LogClock, VirtualClock
from drivers.config import DBC_PATH, parse_config
from drivers.rig import Rig

T0 = 1767225600.0


@pytest.fixture(scope="module")
def frame_log(tmp_path_factory):
    """1 s of rx frames on can0 (1 kHz) and can1 (500 Hz) plus tx frames, µs timestamps."""
    path = tmp_path_factory.mktemp("replay") / "frames.mcap"
    sent = []
    with Recorder(path, flush_thread=False) as rec:
        for i in range(1000):
            t = round(T0 + i * 1e-3 + 1.7e-5, 6)
            m = can.Message(timestamp=t, arbitration_id=0x281 + i % 3, is_extended_id=False,
                            data=i.to_bytes(4, "little"))
            rec.write_can(m, "can0", "rx")
            sent.append(("can0", m))
            if i % 2 == 0:
                m1 = can.Message(timestamp=t + 3e-4, arbitration_id=0x301, is_extended_id=False,
                                 data=bytes([i % 256]) * 6)
                rec.write_can(m1, "can1", "rx")
                sent.append(("can1", m1))
            if i % 10 == 0:
                rec.write_can(can.Message(timestamp=t, arbitration_id=0x201, data=b"\0" * 8), "can0", "tx")
    sent.sort(key=lambda bm: bm[1].timestamp)
    return path, sent


def same(a, b):
    return (a.timestamp, a.arbitration_id, bytes(a.data), a.is_extended_id) == \
        (b.timestamp, b.arbitration_id, bytes(b.data), b.is_extended_id)


def drain(bus, timeout=0.0):
    out = []
    while (m := bus.recv(timeout)) is not None:
        out.append(m)
    return out


def test_as_fast_as_possible_serves_every_rx_frame(frame_log):
    path, sent = frame_log
    bus = can.Bus(interface="replay", channel=str(path))
    got = drain(bus)
    assert bus.finished and len(got) == len(sent)
    assert all(same(g, s) and g.channel == b and g.is_rx for g, (b, s) in zip(got, sent))
    bus.send(can.Message(arbitration_id=0x200))  # the log cannot answer: accepted, counted
    assert bus.sent_count == 1
    bus.shutdown()
    one = can.Bus(interface="replay", channel=f"{path}#can1")
    assert [m.arbitration_id for m in drain(one)] == [0x301] * 500
    one.shutdown()
    with pytest.raises(RecordingError, match="no recorded CAN bus can7"):
        ReplayBus(str(path), bus="can7")


def test_paced_replay_in_virtual_time(frame_log):
    path, sent = frame_log
    vc = VirtualClock(start_s=100.0)
    bus = ReplayBus(str(path), bus="can0", rate=2.0, pacing_clock=vc)
    frames = [m for b, m in sent if b == "can0"]
    t0 = frames[0].timestamp
    for k in range(50):
        m = bus.recv(timeout=1.0)
        assert same(m, frames[k])
        assert vc.now() == pytest.approx(100.0 + (m.timestamp - t0) / 2.0, abs=1e-9)
    # the next frame is due in 0.5 ms of pacing time: a shorter timeout returns None, keeps it
    before = vc.now()
    assert bus.recv(timeout=0.0001) is None
    assert vc.now() == pytest.approx(before + 0.0001)
    assert same(bus.recv(timeout=1.0), frames[50])
    assert bus.recv(timeout=0.0) is None  # not due yet, no time passes
    bus.shutdown()


def test_start_offset_loop_filters_and_log_clock(frame_log):
    path, sent = frame_log
    frames = [m for b, m in sent if b == "can0"]
    lc = LogClock()
    bus = ReplayBus(str(path), bus="can0", start_offset_s=0.5, clock=lc)
    got = drain(bus)
    assert len(got) == 500 and same(got[0], frames[500])
    assert lc.now() == frames[-1].timestamp
    bus.shutdown()
    bus = ReplayBus(str(path), bus="can0", loop=True, can_filters=[{"can_id": 0x282, "can_mask": 0x7FF}])
    got = [bus.recv(0.0) for _ in range(700)]
    assert all(m.arbitration_id == 0x282 for m in got)
    ts = [m.timestamp for m in got]
    assert ts == sorted(ts) and bus.passes == 2  # looped, time keeps increasing
    first_pass = [m for m in frames if m.arbitration_id == 0x282]
    assert got[len(first_pass)].timestamp > first_pass[-1].timestamp
    assert bytes(got[len(first_pass)].data) == bytes(first_pass[0].data)
    bus.shutdown()


def test_replay_camera(tmp_path):
    path = tmp_path / "cam.mcap"
    imgs = []
    with Recorder(path, flush_thread=False) as rec:
        for i in range(5):
            img = np.full((48, 64, 3), 40 * i, np.uint8)
            img[10:20, 10 + i:20 + i] = (255, 0, 0)
            ok, buf = cv2.imencode(".png", img)
            rec.write_image("/camera/image", T0 + i / 30, buf.tobytes(), "png")
            imgs.append(img)
    cam = ReplayCamera(path)
    frames = [cam.grab() for _ in range(5)]
    assert cam.grab() is None
    assert [f.t_s for f in frames] == [round((T0 + i / 30) * 1e9) / 1e9 for i in range(5)]
    assert all(np.array_equal(f.image, im) and f.format == "png" for f, im in zip(frames, imgs))
    lc = LogClock(T0 + 2.5 / 30)
    cam = ReplayCamera(path, clock=lc)
    assert np.array_equal(cam.grab().image, imgs[2])
    lc.set(T0 + 10)
    assert np.array_equal(cam.grab().image, imgs[4])
    with pytest.raises(RecordingError, match="no camera topic"):
        ReplayCamera(path, topic="/camera/other")
    # as the backend of the normal camera driver, in log time: the recorded bytes, re-emitted
    from common.events import EventHub
    from drivers.camera import Camera

    hub, seen = EventHub(), []
    hub.subscribe(seen.append)
    lc = LogClock(T0 + 3.2 / 30)
    driver = Camera(None, ReplayCamera(path), lc, hub)
    f = driver.grab()
    assert f.t_s == frames[3].t_s and f.encoded == frames[3].encoded and f.format == "png"
    assert seen[0].kind == "image" and seen[0].payload is f


# ---------------------------------------------------------------- the drivers on a log
DB = cantools.database.load_file(str(DBC_PATH))
MSG = {m.name: m for m in DB.messages}
CONFIG = {
    "safety": {"heartbeat_timeout_s": 0.5},
    "actuators": {"a1": {"node": 1, "travel_mm": [0.0, 100.0], "max_speed_mm_s": 20.0,
                         "max_accel_mm_s2": 100.0}},
    "loadcells": {"tip": {"node": 17, "gain_n_per_count": 1e-4, "offset_n": 0.25, "overload_n": 50.0}},
    "tension": {"node": 20, "gain_n_per_count": 1e-3, "offset_n": -1.0, "overload_n": 500.0},
}


def frame(name, node, **signals):
    m = MSG[name]
    return can.Message(arbitration_id=m.frame_id + node, data=m.encode(signals), is_extended_id=False)


def live_run(path, seconds=1.5):
    """A Rig on a virtual bus fed by seeded device frames (independent of drivers/sim), recorded."""
    channel = f"rec-{uuid.uuid4().hex[:10]}"
    data = dict(CONFIG, buses={"can0": {"interface": "virtual", "channel": channel}})
    cfg = parse_config(data, source="<test>")
    clock = VirtualClock()
    dev = can.Bus(interface="virtual", channel=channel)
    rng = np.random.default_rng(11)
    state = {"pos": 10.0, "n": 0}

    def status():
        state["pos"] += 0.0123
        dev.send(frame("ACT_STATUS", 1, act_position=round(state["pos"], 3), act_velocity=1.23,
                       act_current=round(float(rng.normal(0.3, 0.1)), 2), act_enabled=1, act_homed=1,
                       act_moving=1, act_limit_low=0, act_limit_high=0, act_fault=0))

    def force():
        state["n"] += 1
        for node in (17, 20):
            dev.send(frame("FORCE_DATA", node, force_counts=int(rng.integers(-5000, 5000)),
                           force_seq=state["n"] & 0xFF, force_overload=0, force_adc_error=0, force_tared=0))

    def heartbeat():
        for node in (1, 17, 20):
            dev.send(frame("HEARTBEAT", node, hb_state=5, hb_counter=state["n"] & 0xFF))

    clock.call_every(0.01, status, phase_s=0.0005)
    clock.call_every(0.002, force, phase_s=0.0007)
    clock.call_every(0.1, heartbeat, phase_s=0.0003)
    rig = Rig(cfg, backend=HardwareBackend(clock))
    events = []
    rig.subscribe(events.append)
    rec = Recorder(path, metadata={"config": data}, flush_thread=False)
    rig.subscribe(rec.on_event)
    rig.actuators["a1"].enable()
    rig.wait(seconds)
    rig.close(stop=False)
    rec.close()
    dev.shutdown()
    return cfg, events


def test_drivers_on_a_log_reproduce_the_decoded_states_bit_for_bit(tmp_path):
    path = tmp_path / "live.mcap"
    cfg, live = live_run(path)
    live_states = [(e.topic, e.t_s, e.payload) for e in live if e.kind == "state"]
    assert len(live_states) > 1000
    log = open_log(path)
    logged = [(m.topic, m.t_s, m.data) for m in log.messages()
              if m.topic.startswith(("/actuators/", "/loadcells/", "/tension"))]
    # what the recorder stored is what the drivers produced (JSON keeps floats exactly)
    assert [(tp, p) for tp, _, p in logged] == [(tp, p) for tp, _, p in live_states]

    bus = ReplayBus(str(path), bus="can0")
    rig = Rig(cfg, backend=HardwareBackend(LogClock(open_log(path).start_s), buses={"can0": bus}))
    replayed = []
    rig.subscribe(replayed.append)
    while not bus.finished:
        rig.pump()
    rig.close(stop=False)
    bus.shutdown()
    again = [(e.topic, e.t_s, e.payload) for e in replayed if e.kind == "state"]
    assert again == live_states  # bit for bit: same topics, timestamps and decoded values
    assert bus.sent_count >= 1  # the host's own commands went to the replay bus and were dropped
