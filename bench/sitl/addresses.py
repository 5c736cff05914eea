"""A served config on addresses of its own: several served benches (and their hosts) on one machine.

`private_copy(config, directory)` writes a copy of a SITL config (drivers/bench.sitl.toml and the
like) whose multicast group and port, IMU port, camera URL and control channel are free ones, the
rest as written (comments kept). The tests and benchmarks/sitl.py serve such copies, so parallel
runs and other users of the machine never cross-talk; `set_key` edits one more key the same way.
"""

from __future__ import annotations

import itertools
import os
import re
import socket
from pathlib import Path

_groups = itertools.count(1)


def free_port(kind: int = socket.SOCK_STREAM) -> int:
    """A port nobody listens on now (TCP, or UDP with ``socket.SOCK_DGRAM``) on loopback."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def set_key(text: str, section: str, key: str, value: str) -> str:
    """The TOML text with ``key = value`` in ``[section]`` (the first such key after its header)."""
    head = re.compile(rf"^\[{re.escape(section)}\]\s*$", re.M).search(text)
    if head is None:
        raise KeyError(f"no [{section}] table")
    m = re.compile(rf"^{re.escape(key)}\s*=.*$", re.M).search(text, head.end())
    if m is None:
        raise KeyError(f"no {key} in [{section}]")
    return text[:m.start()] + f"{key} = {value}" + text[m.end():]


def private_text(text: str) -> str:
    """The config text on free addresses (see the module docstring)."""
    group = f"239.74.{os.getpid() % 250 + 1}.{next(_groups) % 250 + 1}"
    for name in re.findall(r"^\[buses\.(\w+)\]", text, re.M):
        text = set_key(text, f"buses.{name}", "channel", f'"{group}"')
        text = set_key(text, f"buses.{name}", "port", str(free_port(socket.SOCK_DGRAM)))
    if re.search(r"^\[imu\]", text, re.M):
        text = set_key(text, "imu", "connection", f'"udpin:127.0.0.1:{free_port(socket.SOCK_DGRAM)}"')
    if re.search(r"^\[camera\]", text, re.M):
        text = set_key(text, "camera", "source", f'"http://127.0.0.1:{free_port()}/camera.mjpg"')
    return set_key(text, "operator", "channel", f'"127.0.0.1:{free_port()}"')


def private_copy(config: str | Path, directory: str | Path, text: str | None = None) -> Path:
    """Write `config` (or `text`, an edited copy of it) on free addresses into `directory`."""
    config = Path(config)
    path = Path(directory) / config.name
    path.write_text(private_text(config.read_text() if text is None else text))
    return path
