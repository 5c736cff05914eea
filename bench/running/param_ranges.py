"""Physical ranges of experiment parameters, by the unit suffix of their name.

A value that is out of every sensible range (``--param rate_hz=1e9``, ``speed_mm_s=0``,
``heights_m=[nan]``, ``load_steps=0``) is a `ConfigError` naming the parameter before the
plan is walked — never a hang, a huge allocation or a traceback later.
"""

from __future__ import annotations

import math
import re

from common.errors import ConfigError

#: suffix → (low, high, low inclusive) for numbers; every number must also be finite
RANGES: dict[str, tuple[float, float, bool]] = {
    "_hz": (0.0, 10_000.0, False),      # sample rates (the force sensors stream at most 5 kHz)
    "_mm_s": (0.0, 300.0, False),       # speeds (the protocol's act_speed holds 300 mm/s)
    "_s": (0.0, 100_000.0, True),       # durations
}
#: integer parameters that count something the plan repeats
COUNTS = ("cycles", "points", "max_points", "frames", "load_steps", "max_iterations")
MAX_COUNT = 100_000


def check_range(where: str, key: str, value: float | int) -> None:
    """Raise ConfigError when `value` of parameter `key` is outside its physical range."""
    name = re.sub(r"\[\d+\]$", "", key)
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"{where}: must be a finite number, got {value!r}")
    if isinstance(value, int) and name in COUNTS and not 1 <= value <= MAX_COUNT:
        raise ConfigError(f"{where}: must be an integer in 1…{MAX_COUNT}, got {value!r}")
    for suffix, (lo, hi, closed) in RANGES.items():
        if name.endswith(suffix):
            ok = (lo <= value if closed else lo < value) and value <= hi
            if not ok:
                bound = "≥" if closed else ">"
                raise ConfigError(f"{where}: must be {bound} {lo:g} and ≤ {hi:g}, got {value!r}")
            return
