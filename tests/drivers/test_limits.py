"""The protocol limits of drivers/limits.py are those of the wire protocol, drivers/bench.dbc: each
range the bench accepts lies inside the signal's DBC range (read by cantools), with the bounds the
DBC states — so a config value the bench accepts always encodes."""

from __future__ import annotations

import cantools
import pytest

from drivers import limits as L
from drivers.config import DBC_PATH

DB = cantools.database.load_file(str(DBC_PATH))


def _signal(name: str):
    found = [s for m in DB.messages for s in m.signals if s.name == name]
    assert len(found) == 1, name
    return found[0]


@pytest.mark.parametrize("signal, lo, hi", [
    ("act_target_position", -L.PROTOCOL_POSITION_MM, L.PROTOCOL_POSITION_MM),
    ("act_position", -L.PROTOCOL_POSITION_MM, L.PROTOCOL_POSITION_MM),
    ("act_speed", -L.PROTOCOL_SPEED_MM_S, L.PROTOCOL_SPEED_MM_S),
    ("force_counts", L.ADC_MIN_COUNTS, L.ADC_MAX_COUNTS),
    ("estop_source", 0, L.MAX_NODE_ID),
    ("hb_state", 0, L.MAX_NODE_ID),
])
def test_protocol_limits_are_the_dbc_signal_ranges(signal, lo, hi):
    s = _signal(signal)
    assert (s.minimum, s.maximum) == (lo, hi)


@pytest.mark.parametrize("rng, signal, symmetric", [
    (L.POSITION_MM, "act_target_position", False),
    (L.SPEED_MM_S, "act_speed", True),
    (L.FORCE_RATE_HZ, "force_rate", False),
    (L.SOURCE_NODE, "estop_source", False),
    (L.NODE_ID, "hb_state", False),
])
def test_config_ranges_lie_inside_the_dbc_ranges(rng, signal, symmetric):
    """A value the config accepts encodes: its range is inside the signal's (speeds both ways)."""
    s = _signal(signal)
    lo = -rng.hi if symmetric else rng.lo
    assert s.minimum <= lo and rng.hi <= s.maximum
    bits = (1 << (s.length - 1)) if s.is_signed else (1 << s.length)
    raw_lo, raw_hi = (-bits, bits - 1) if s.is_signed else (0, bits - 1)
    for v in (lo, rng.hi):
        assert raw_lo <= round((v - s.offset) / s.scale) <= raw_hi, (signal, v)
