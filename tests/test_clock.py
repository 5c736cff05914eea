from drivers.clock import LogClock, VirtualClock


def test_virtual_clock_runs_callbacks_in_time_order():
    c = VirtualClock(start_s=0.0)
    seen = []
    c.call_at(0.3, lambda: seen.append(("a", c.now())))
    c.call_at(0.1, lambda: seen.append(("b", c.now())))
    c.call_at(0.1, lambda: seen.append(("c", c.now())))  # tie: scheduling order
    c.sleep(0.2)
    assert seen == [("b", 0.1), ("c", 0.1)]
    assert c.now() == 0.2
    c.sleep(1.0)
    assert seen[-1] == ("a", 0.3)


def test_call_every_is_periodic_without_drift_and_cancellable():
    c = VirtualClock(start_s=0.0)
    ticks = []
    cancel = c.call_every(0.001, lambda: ticks.append(c.now()))
    c.sleep(1.0)
    assert len(ticks) == 1001
    assert abs(ticks[-1] - 1.0) < 1e-12
    cancel()
    c.sleep(1.0)
    assert len(ticks) == 1001


def test_log_clock_never_goes_back():
    c = LogClock(5.0)
    c.set(4.0)
    assert c.now() == 5.0
    c.set(6.0)
    assert c.now() == 6.0
