"""Same seed → the same run: every CAN frame (id, data, timestamp), every IMU message and
every camera frame identical byte for byte; another seed → different noise."""

from __future__ import annotations

import hashlib


def _run(sim_rig, seed):
    rig = sim_rig(imu=True, camera=True, seed=seed)
    frames, imu, images = [], [], []

    def on_event(ev):
        if ev.kind == "can":
            m = ev.payload
            frames.append((ev.topic, m.arbitration_id, bytes(m.data), m.timestamp))
        elif ev.kind == "imu":
            imu.append((ev.topic, ev.t_s, tuple(sorted(ev.payload.items()))))

    rig.subscribe(on_event)
    a = rig.actuators["a1"]
    rig.wait(0.1)
    a.enable()
    rig.wait(0.05)
    a.home()
    assert a.wait_idle(30)
    for target in (40.0, 20.0, 60.0):
        a.move_to(target, 15.0)
        assert a.wait_idle(30)
        f = rig.camera.grab()
        images.append((f.t_s, hashlib.sha256(f.image.tobytes()).hexdigest(), f.encoded))
    rig.loadcells["lc"].tare(50)
    rig.wait(0.5)
    return frames, imu, images


def test_same_seed_same_frames_byte_for_byte(sim_rig):
    f1, i1, c1 = _run(sim_rig, 5)
    f2, i2, c2 = _run(sim_rig, 5)
    assert len(f1) > 5000 and len(i1) > 100 and len(c1) == 3
    assert f1 == f2
    assert i1 == i2
    assert c1 == c2
    f3, i3, c3 = _run(sim_rig, 6)
    assert [f[:2] for f in f3[:50]] == [f[:2] for f in f1[:50]]       # same traffic...
    assert f3 != f1 and i3 != i1 and c3 != c1                        # ...different noise
