"""The one range table: every number the bench reads, by quantity, beside the protocol's limits.

The bench config (`drivers.config`), the CANopen keys (`drivers.canopen.config`), the simulated
bench's ``[sim]`` options, fault options and plant truths (`drivers.sim`) and the experiment
parameters (`bench.experiments`) take their ranges from here, as `models.schema.Range` values on
their annotated dataclass fields (``Annotated[float, SPEED_MM_S]``). A value outside its range is
a `ConfigError` naming the key, the table and the file — never a hang, a huge allocation or a
safety stop later at run time.

Protocol limits are those of the wire protocol ``drivers/bench.dbc`` (tests/drivers/test_limits.py
checks them against the DBC's signal ranges); physical ranges say where their bound comes from.
Tables without a schema of their own (an experiment's ``[params]``) take the range of their
key's unit suffix (`by_suffix`).
"""

from __future__ import annotations

from typing import Annotated

from models.schema import NAME, Range, Text

# --------------------------------------------------------------------------- protocol (bench.dbc)
#: act_target_position / act_position: 0.001 mm over 32 / 24 bits, [-1000, 1000] mm
PROTOCOL_POSITION_MM = 1000.0
#: act_speed: 0.01 mm/s over 16 bits, [-300, 300] mm/s
PROTOCOL_SPEED_MM_S = 300.0
#: force_rate: 16 bits, the sensor streams 1 … 5000 Hz
PROTOCOL_FORCE_RATE_HZ = (1.0, 5000.0)
#: force_counts: signed 24 bit
ADC_MIN_COUNTS, ADC_MAX_COUNTS = -8388608, 8388607
#: estop_source, hb_state / node ids: 7 bits
MAX_NODE_ID = 127

POSITION_MM = Range(-PROTOCOL_POSITION_MM, PROTOCOL_POSITION_MM, unit="mm",
                    why="the protocol's act_position, bench.dbc")
SPEED_MM_S = Range(0.0, PROTOCOL_SPEED_MM_S, lo_open=True, unit="mm/s",
                   why="the protocol's act_speed, bench.dbc")
FORCE_RATE_HZ = Range(*PROTOCOL_FORCE_RATE_HZ, unit="Hz", why="the protocol's force_rate, bench.dbc")
NODE_ID = Range(1, MAX_NODE_ID, why="a CAN node id")
SOURCE_NODE = Range(0, MAX_NODE_ID, why="the protocol's estop_source, bench.dbc")

# --------------------------------------------------------------------------- physical ranges
#: a supervision timeout (heartbeat, data, watchdog): longer is supervision switched off
TIMEOUT_S = Range(0.0, 3600.0, lo_open=True, unit="s", why="longer is supervision switched off")
#: the same where 0 switches the check off
TIMEOUT_OR_OFF_S = Range(0.0, 3600.0, unit="s", why="0 switches it off; longer is supervision off in all "
                                                   "but name")
#: a duration of a run's phase, a settling time, a fault's start: at most a day and a bit
DURATION_S = Range(0.0, 100_000.0, unit="s", why="a run's phases last at most a day")
#: a duration that must pass (a fault's length, a delay)
POSITIVE_DURATION_S = Range(0.0, 100_000.0, lo_open=True, unit="s", why="a run's phases last at most a day")
#: a period of a periodic task of the host (safety checks, IMU polling)
PERIOD_S = Range(0.0, 1.0, lo_open=True, unit="s", why="a check less often than once a second misses faults")
#: a sample rate of an experiment (the force sensors stream at most 5 kHz)
RATE_HZ = Range(0.0, 10_000.0, lo_open=True, unit="Hz", why="the force sensors stream at most 5 kHz")
#: a device message rate the host services (ACT_STATUS per drive)
STATUS_RATE_HZ = Range(0.0, 2000.0, lo_open=True, unit="Hz", why="what the host services per drive")
#: the simulated bench's tick and plant rates: a tick per device frame is enough
SIM_RATE_HZ = Range(0.0, 20_000.0, lo_open=True, unit="Hz", why="a tick per device frame is enough")
#: the host's own heartbeat (0 = off)
HEARTBEAT_HZ = Range(0.0, 1000.0, unit="Hz", why="10 Hz is usual; 0 turns it off")
#: an actuator's ramp: below, a drive takes minutes to reach speed; above, 10 g of a lead-screw stage
ACCEL_MM_S2 = Range(0.1, 100_000.0, unit="mm/s²", why="0.1 mm/s² … 10 g of a lead-screw stage")
#: one turn of a lead screw
LEAD_MM = Range(0.0, 100.0, lo_open=True, unit="mm", why="the travel of one turn of a lead screw")
#: motor steps or encoder counts per mm of nut travel
STEPS_PER_MM = Range(0.0, 1e6, lo_open=True, why="steps or counts per mm of a lead-screw drive")
#: a position tolerance of a move
TOLERANCE_MM = Range(0.0, 10.0, lo_open=True, unit="mm", why="a move is done within this")
#: a force the bench measures or applies (100 kN: beyond any load cell of a robot bench)
FORCE_N = Range(-1e5, 1e5, unit="N", why="beyond any load cell of a robot bench")
#: a force limit (overload, stall); inf: not stated
FORCE_LIMIT_N = Range(0.0, 1e5, lo_open=True, unit="N", finite=False,
                      why="beyond any load cell of a robot bench; inf: none")
#: N per ADC count: the 24-bit full scale ±2^23 · gain between ±0.1 mN and ±100 kN
GAIN_N_PER_COUNT = Range(1e-4 / ADC_MAX_COUNTS, 1e5 / ADC_MAX_COUNTS, magnitude=True, unit="N/count",
                         why="a full scale of ±0.1 mN … ±100 kN over the 24-bit counts")
#: a distance in the camera's plane
PLANE_MM = Range(-1e5, 1e5, unit="mm", why="a camera sees less than 100 m")
#: a count a plan repeats (cycles, points, frames)
COUNT = Range(1, 100_000, why="a plan repeats a step at most this often")
#: a fraction (share, probability, middle part)
FRACTION = Range(0.0, 1.0)
#: a camera image side in pixels
PIXELS = Range(1, 100_000, unit="px")
#: camera frame rate
FPS = Range(0.0, 1000.0, lo_open=True, unit="fps")
#: JPEG quality
JPEG_QUALITY = Range(1, 100)
#: a GenICam camera's exposure and gain (drivers/genicam.py; the camera refuses what it cannot do)
EXPOSURE_US = Range(0.0, 1e8, lo_open=True, unit="µs", why="at most 100 s per frame")
GAIN_DB = Range(0.0, 100.0, unit="dB", why="camera gains are tens of dB")
#: MAVLink system / component ids
MAV_SYSTEM_ID = Range(1, 255, why="a MAVLink system id")
MAV_COMPONENT_ID = Range(0, 255, why="a MAVLink component id")
#: serial baud rate
BAUD = Range(1, 100_000_000, unit="baud")
#: the CANopen SYNC period of a bus (CiA 301 0x1006): up to 1 kHz; longer than 0.1 s is no cyclic control
SYNC_PERIOD_MS = Range(1.0, 100.0, unit="ms", why="a SYNC at up to 1 kHz; slower is no cyclic control")
#: CAN bit rate (CAN FD data phases reach a few Mbit/s)
BITRATE = Range(1, 20_000_000, unit="bit/s")
#: the simulated bench's seed
SEED = Range(0, why="a seed of numpy's random generators")
#: the chance that a fault hits a frame
PROBABILITY = Range(0.0, 1.0, lo_open=True, why="a probability")
#: a rate at which a (simulated) device sends a message: its heartbeat, an IMU stream
DEVICE_RATE_HZ = Range(0.0, 1000.0, lo_open=True, unit="Hz")
#: a simulated device's delay from receiving a command to acting on it
LATENCY_S = Range(0.0, 1.0, unit="s")
#: a motor current of a simulated drive (and its overcurrent threshold, which must be > 0)
CURRENT_A = Range(0.0, 1000.0, unit="A")
CURRENT_LIMIT_A = Range(0.0, 1000.0, lo_open=True, unit="A")

# --------------------------------------------------------------------------- CANopen (CiA 301)
#: unsigned values of the object dictionary: UNSIGNED8 / 16 / 32
U8 = Range(0, 0xFF)
U16 = Range(0, 0xFFFF)
U32 = Range(0, 0xFFFFFFFF, why="a 32-bit CANopen value")
#: an object index of the object dictionary (the communication and device profile areas)
OD_INDEX = Range(0x1000, 0xFFFF, why="an object index")
#: a sub-index, or -1 for any
OD_SUBINDEX_OR_ANY = Range(-1, 0xFF, why="a sub-index; -1: any")

#: a device's role, a bench name: one printable line
LABEL = Text(max_len=64)
#: a name of a device, bus or fixture (also a key of topics and logs)
DEVICE_NAME = NAME

Timeout = Annotated[float, TIMEOUT_S]
Duration = Annotated[float, DURATION_S]

#: unit suffix → range, for tables without a schema of their own (experiment parameters);
#: the longest matching suffix wins
SUFFIX_RANGES: dict[str, Range] = {
    "_hz": RATE_HZ,
    "_mm_s": SPEED_MM_S,
    "_mm_s2": ACCEL_MM_S2,
    "_s": DURATION_S,
}
#: integer parameters that count something the plan repeats
COUNT_KEYS = ("cycles", "points", "max_points", "frames", "load_steps", "max_iterations")


def by_suffix(key: str, value: float | int) -> Range | None:
    """The range of a key of a schema-less table: counts by name, numbers by unit suffix."""
    if isinstance(value, int) and not isinstance(value, bool) and key in COUNT_KEYS:
        return COUNT
    match = [s for s in SUFFIX_RANGES if key.endswith(s)]
    return SUFFIX_RANGES[max(match, key=len)] if match else None
