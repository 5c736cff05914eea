"""`bench sim serve --config FILE` as a child process, for the programs that drive a served bench
from outside (the tests of tests/sitl, benchmarks/sitl.py, benchmarks/sitl_experiments.py).

`ServeProcess(config)` starts it and returns once it printed ``ready``; its output lines are kept
(`lines`), `request(op, ...)` asks its control channel (`bench sim status|fault|events` do the same),
`stop()` ends it with SIGTERM (exit 143: it closed cleanly), killing it if it does not end.
"""

from __future__ import annotations

import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

from common.errors import BenchError

BENCH = str(Path(sys.executable).with_name("bench"))


class ServeError(BenchError):
    """The served bench did not come up (or ended) before it said what was waited for."""


class ServeProcess:
    """`bench sim serve --config CONFIG ARGS...` as a child process (ended by `stop`)."""

    def __init__(self, config: str | Path, *args: str, ready_s: float = 180.0):
        self.config = Path(config)
        self.lines: list[str] = []
        self._q: queue.Queue[str | None] = queue.Queue()
        self.proc = subprocess.Popen([BENCH, "sim", "serve", "--config", str(config), *args],
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        threading.Thread(target=self._read, daemon=True).start()
        self.wait_for("ready", ready_s)

    @property
    def pid(self) -> int:
        return self.proc.pid

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))
            self._q.put(line)
        self._q.put(None)

    def wait_for(self, text: str, timeout_s: float) -> str:
        """The next output line that contains `text` (ServeError, the process stopped, when none
        comes within `timeout_s` or the process ends first)."""
        end = time.monotonic() + timeout_s
        while True:
            try:
                line = self._q.get(timeout=max(0.0, end - time.monotonic()))
            except queue.Empty:
                self.stop()
                raise ServeError(f"`bench sim serve` did not say {text!r} within {timeout_s:g} s:\n"
                                 + "\n".join(self.lines[-30:])) from None
            if line is None:
                raise ServeError(f"`bench sim serve` ended (code {self.proc.wait()}) before {text!r}:\n"
                                 + "\n".join(self.lines[-30:]))
            if text in line:
                return line

    def request(self, op: str, **fields: Any) -> Any:
        """One request on the served bench's control channel (its answer)."""
        from drivers.config import load_config
        from drivers.operator import request

        ch = load_config(self.config).operator
        assert ch is not None, f"{self.config}: no [operator] channel"
        return request(ch.host, ch.port, {"op": op, **fields}, timeout_s=30.0)

    def stop(self, timeout_s: float = 15.0) -> int | None:
        """SIGTERM, then the exit code (143: closed cleanly); killed after `timeout_s`."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                return self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        return self.proc.returncode
