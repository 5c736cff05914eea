"""The host's SYNC producer under each scheduling of the rig (drivers/canopen/sync.py): virtual clock (exact
periods), the rig's pump (POLL), a wall-clock thread (hardware: absolute deadlines, consumers under the rig
lock), nothing in replay; a failing send or consumer is counted, never fatal."""

from __future__ import annotations

import threading
import time
from types import SimpleNamespace

import pytest

from drivers.backend import Scheduling
from drivers.canopen.sync import SyncProducer
from drivers.clock import VirtualClock, WallClock


class FakeNet:
    """What the producer uses of a `CanopenLink`: its rig, its link, `network.sync.transmit`."""

    def __init__(self, scheduling, clock, fail: bool = False):
        self.sent: list[float] = []
        self.rig = SimpleNamespace(scheduling=scheduling, clock=clock, _lock=threading.RLock(), closed=False,
                                   services=[])
        self.link = SimpleNamespace(name="can0", closed=False)

        def transmit():
            if fail:
                raise OSError("bus down")
            self.sent.append(clock.now())

        self.network = SimpleNamespace(sync=SimpleNamespace(transmit=transmit))


def test_virtual_time_exact_periods_and_the_consumers_after_each_sync():
    clock = VirtualClock()
    net = FakeNet(Scheduling.VIRTUAL, clock)
    sync = SyncProducer(net, 0.004)
    seen: list[tuple[float, int]] = []
    sync.add(lambda t: seen.append((t, len(net.sent))))
    sync.start()
    sync.start()   # idempotent
    clock.sleep(0.1)
    assert len(net.sent) == 26 and sync.count == 26      # t0, t0 + 4 ms, ..., t0 + 100 ms
    assert max(b - a for a, b in zip(net.sent, net.sent[1:], strict=False)) == pytest.approx(0.004, abs=1e-6)
    assert [n for _, n in seen] == list(range(1, 27))    # each consumer runs after its SYNC
    assert [t for t, _ in seen] == net.sent
    net.rig.closed = True
    clock.sleep(0.02)
    assert sync.count == 26 and not sync.running         # ends with the rig


def test_poll_scheduling_runs_from_the_rig_pump_and_catches_up_by_one_cycle_at_most():
    clock = VirtualClock()
    net = FakeNet(Scheduling.POLL, clock)
    sync = SyncProducer(net, 0.01)
    sync.start()
    (service,) = net.rig.services
    for _ in range(10):
        service(clock.now())
        clock.sleep(0.01)
    assert sync.count == 10
    clock.sleep(0.1)                                     # a pump 10 periods late: one SYNC, phase re-set
    service(clock.now())
    service(clock.now())
    assert sync.count == 11


def test_replay_produces_nothing_and_failures_are_counted():
    clock = VirtualClock()
    replay = SyncProducer(FakeNet(Scheduling.LOG, clock), 0.001)
    replay.start()
    clock.sleep(0.1)
    assert replay.count == 0 and not replay.running
    net = FakeNet(Scheduling.VIRTUAL, clock, fail=True)
    sync = SyncProducer(net, 0.01)
    sync.add(lambda t: 1 / 0)
    sync.start()
    clock.sleep(0.05)
    assert sync.count == 6 and sync.failures == 12       # the send and the consumer, every cycle


def test_hardware_a_wall_clock_thread_with_absolute_deadlines_consumers_under_the_rig_lock():
    net = FakeNet(Scheduling.THREADS, WallClock())
    sync = SyncProducer(net, 0.005)
    locked: list[bool] = []

    def consumer(t):
        # the rig lock is held by this thread while the consumers run
        locked.append(net.rig._lock._is_owned())

    sync.add(consumer)
    t0 = time.monotonic()
    sync.start()
    time.sleep(0.3)
    elapsed = time.monotonic() - t0
    sync.stop()
    n = sync.count + sync.skipped
    assert sync.count > 10 and all(locked) and len(locked) == sync.count
    assert n == pytest.approx(elapsed / 0.005, abs=4)      # deadlines kept in phase (skips counted)
    assert not sync._thread.is_alive()
