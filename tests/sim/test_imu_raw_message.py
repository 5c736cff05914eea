"""[imu] raw_message: which MAVLink IMU message feeds /imu/raw, converted to SI and recorded."""

from __future__ import annotations

import math

import pytest

from common.errors import ConfigError
from drivers.config import parse_config
from drivers.imu import SI_SCALES, raw_to_si


def _config(sim_imu=None, **imu):
    return parse_config({
        "buses": {"can0": {"interface": "virtual", "channel": "imu-raw"}},
        "actuators": {"a1": {"node": 3, "travel_mm": [0.0, 100.0], "max_speed_mm_s": 20.0,
                             "max_accel_mm_s2": 100.0}},
        "imu": {"connection": "udpin:127.0.0.1:0", "system_id": 1, **imu},
        "sim": {"imu": sim_imu} if sim_imu else {},
    }, source="<test>")


_BOARD = {"raw_messages": ["RAW_IMU", "SCALED_IMU2", "SCALED_IMU3"]}  # an ArduPilot board with 3 IMUs


@pytest.mark.parametrize("choice,board", [("RAW_IMU", None), ("SCALED_IMU2", None), ("SCALED_IMU3", _BOARD),
                                          ("RAW_IMU", _BOARD)])
def test_the_configured_message_is_read_in_si_and_recorded(choice, board):
    from drivers.sim.bench import open_sim_rig

    imu = {} if choice == "RAW_IMU" else {"raw_message": choice}
    rig = open_sim_rig(_config(board, **imu), seed=2)
    try:
        events = []
        rig.subscribe(lambda ev: events.append(ev.payload) if ev.topic == "/imu/raw" else None)
        rig.wait(1.0)
        assert rig.imu.raw_message == choice
        assert events and {e["type"] for e in events} == {choice}
        if board:  # the board sends all three: the other two are ignored, and counted
            assert rig.imu.ignored >= 2 * len(events) - 4
        for e in events:
            assert e["acc_m_s2"] == pytest.approx([e["xacc"] * 9.80665e-3, e["yacc"] * 9.80665e-3,
                                                   e["zacc"] * 9.80665e-3])
            assert math.hypot(*e["acc_m_s2"]) == pytest.approx(9.80665, rel=0.02)  # gravity, m/s²
            assert e["mag_t"][0] == pytest.approx(e["xmag"] * 1e-7)  # mgauss → T
            assert e["gyro_rad_s"][2] == pytest.approx(e["zgyro"] * 1e-3)
        assert rig.imu.raw_si == {k: events[-1][k] for k in ("acc_m_s2", "gyro_rad_s", "mag_t")}
    finally:
        rig.close()


def test_highres_units_and_bad_choice():
    f = {"xacc": 0.0, "yacc": 0.0, "zacc": -9.8, "xgyro": 0.1, "ygyro": 0.0, "zgyro": 0.0,
         "xmag": 0.5, "ymag": 0.0, "zmag": 0.0}
    si = raw_to_si("HIGHRES_IMU", f)
    assert si["acc_m_s2"][2] == -9.8 and si["gyro_rad_s"][0] == 0.1 and si["mag_t"][0] == pytest.approx(5e-5)
    assert set(SI_SCALES) == {"RAW_IMU", "SCALED_IMU", "SCALED_IMU2", "SCALED_IMU3", "HIGHRES_IMU"}
    with pytest.raises(ConfigError, match="raw_message"):
        _config(raw_message="SCALED_IMU9")
