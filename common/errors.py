"""Every error type of the bench, in one module that every layer may import.

Every error a user can cause or a device can raise derives from `BenchError`; the CLI prints its
message (what was wrong, where, how to fix it) and exits with its `exit_code` instead of showing a
traceback::

    BenchError (exit 2)
    ├── ConfigError (also a ValueError)   a bench config, parameter file or command-line value is invalid
    ├── LimitError (also a ValueError)    a command or plan step would exceed a travel/speed/load limit
    ├── ProtocolError                     a frame or message on a device link is malformed
    ├── SafetyFault (exit 3)              the safety layer stopped the motion (`kind`: a `SafetyKind`)
    │   └── NoAnswer (exit 4)             a device never answered: nothing moved
    ├── RecordingError                    a log could not be written or read
    ├── OutputError                       an output location cannot be written / would overwrite a run
    ├── CameraError                       a camera frame could not be read
    ├── VisionError (also a ValueError)   a vision input is unusable
    └── RunAborted (exit 130)             the operator aborted the run
        └── RunTerminated (exit 143)      SIGTERM ended the run
"""

from __future__ import annotations

from enum import StrEnum

__all__ = ["BenchError", "CameraError", "ConfigError", "LimitError", "NoAnswer", "OutputError",
           "ProtocolError", "RecordingError", "RunAborted", "RunTerminated", "SafetyFault", "SafetyKind",
           "VisionError"]


class BenchError(Exception):
    """Base class of every expected, user-facing error of the bench."""

    exit_code = 2


class ConfigError(BenchError, ValueError):
    """A bench config, parameter file or command-line parameter is invalid."""


class LimitError(BenchError, ValueError):
    """A command or plan step would exceed a travel, speed or load limit."""


class ProtocolError(BenchError):
    """A frame or message on a device link is malformed or out of range."""


class SafetyKind(StrEnum):
    """Why the safety layer stopped the motion: every kind the bench raises.

    The values are the strings recorded on ``/faults`` and in ``run_faulted`` events (logs of any
    version read the same); a `SafetyKind` compares equal to its string.
    """

    #: a force sensor's reading beyond its overload threshold, or its overload flag
    OVERLOAD = "overload"
    #: a device's heartbeat (or the tip IMU's) not heard within its timeout
    HEARTBEAT = "heartbeat"
    #: an e-stop frame on a bus
    ESTOP = "estop"
    #: a device reported a fault, went silent, stuck, refused a command or a move timed out
    DEVICE = "device"
    #: a bus (or a link's receive/send) failed
    BUS = "bus"
    #: a drive came to rest short of its target (load beyond its force capacity, jammed screw)
    STALL = "stall"
    #: the stop after a trip was not confirmed in time: an escalation stage (STOP again, ESTOP, ...)
    STOP = "stop"
    #: the recorder failed (or an event subscriber raised): the run must not go on unrecorded
    RECORDER = "recorder"
    #: an operator step could not be done (the [operator] channel unreachable or refusing)
    OPERATOR = "operator"
    #: the bench process itself did not run for longer than the heartbeat timeout (stopped,
    #: suspended, starved of CPU), or handles its frames that long after they arrived
    HOST = "host"


class SafetyFault(BenchError):
    """The safety layer stopped the motion.

    `kind`: a `SafetyKind` (a known kind's string is accepted: ``SafetyFault("bus", ...)``);
    `device` names the device that tripped; `t_s` the bench-clock time.
    """

    exit_code = 3

    def __init__(self, kind: SafetyKind | str, message: str, *, device: str | None = None,
                 t_s: float | None = None):
        super().__init__(message)
        try:
            self.kind = SafetyKind(kind)
        except ValueError:
            raise ValueError(f"SafetyFault: unknown kind {kind!r} (one of "
                             f"{', '.join(k.value for k in SafetyKind)})") from None
        self.device = device
        self.t_s = t_s

    def as_dict(self) -> dict:
        """What ``/faults`` records: kind (its string), device, t_s, message."""
        return {"kind": self.kind.value, "device": self.device, "t_s": self.t_s, "message": str(self)}


class NoAnswer(SafetyFault):
    """A device did not answer before anything moved (a silent bus, a drive without power): exit 4,
    not a safety stop (bench/exit_codes.py)."""

    exit_code = 4


class RecordingError(BenchError):
    """A log could not be written or read (not an MCAP file, truncated, full disk...)."""


class OutputError(BenchError):
    """An output location that cannot be written, or that would overwrite a finished run."""


class CameraError(BenchError):
    """A frame could not be read (camera unplugged, end of the video file, stream lost)."""


class VisionError(BenchError, ValueError):
    """A vision input is unusable: unreadable image, no board or markers found, an image of
    another size than the calibration, too few or degenerate calibration views."""


class RunAborted(BenchError):
    """The operator aborted the run (second SIGINT, or 'abort' at a pause)."""

    exit_code = 130


class RunTerminated(RunAborted):
    """SIGTERM ended the run (actuators stopped, log closed): exit 143 = 128 + SIGTERM."""

    exit_code = 143
