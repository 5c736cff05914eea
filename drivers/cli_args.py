"""Argument types shared by the device commands (`bench devices`, `bench jog`, `bench tare`).

Opening the rig the arguments name is the composition root's: `bench.backends.modes.add_bench_arguments` /
`open_bench_from_args` (docs/contracts.md "Backend modes").
"""

from __future__ import annotations

import argparse


def positive(value: str) -> float:
    try:
        v = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {value!r}") from None
    if not v > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {value!r}")
    return v


def number(value: str) -> float:
    try:
        return float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {value!r}") from None
