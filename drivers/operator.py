"""The operator channel: asking a service, instead of a person, to do the operator's steps.

Some steps of an experiment are done by hand on the real bench: mount a fixture, hang a
weight, engage the SAM. With ``[operator] channel = "HOST:PORT"`` in the bench config the
hardware backend has an `OperatorChannel` (its operator capability, `Backend.capabilities`): the
engine asks it to perform
each such step and goes on when it answers. The served simulated bench (`bench sim serve`)
listens there and performs them on its plant; a lab can put any automation behind the same
protocol. Without the key a person at the terminal does them.

Protocol: one TCP connection per request, one JSON object per line each way.

    → {"op": "operator", "action": "hang_weight", "kwargs": {"mass_kg": 0.5}, "text": "hang 0.5 kg"}
    → {"op": "mount", "fixture": "spring"}
    ← {"ok": true, "result": ...}          or  {"ok": false, "error": "what went wrong"}

``action`` may be null: a step with nothing to do but to be acknowledged. The server may offer
more ops (the served bench: status, fault, clear_faults, estop, truth, stop; `bench sim`).
"""

from __future__ import annotations

import json
import socket
from typing import Any

from common.errors import BenchError
from drivers.config import OperatorConfig

__all__ = ["OperatorChannel", "OperatorError", "request"]


class OperatorError(BenchError):
    """The operator channel did not do the step (unreachable, refused, or it failed): like a device
    that did not answer (bench/exit_codes.py NO_ANSWER)."""

    exit_code = 4


def request(host: str, port: int, message: dict[str, Any], *, timeout_s: float = 10.0) -> Any:
    """Send one request to a channel at (host, port) and return its ``result`` (OperatorError else)."""
    where = f"operator channel {host}:{port}"
    try:
        with socket.create_connection((host, port), timeout=timeout_s) as sock:
            sock.settimeout(timeout_s)
            sock.sendall(json.dumps(message).encode() + b"\n")
            data = b""
            while not data.endswith(b"\n"):
                chunk = sock.recv(65536)
                if not chunk:
                    break
                data += chunk
    except TimeoutError:
        raise OperatorError(f"{where}: no answer to {message.get('op')!r} within {timeout_s:g} s") from None
    except OSError as exc:
        raise OperatorError(f"{where}: cannot reach it ({exc}); is `bench sim serve` (or the lab's "
                            "automation) running?") from None
    try:
        answer = json.loads(data)
    except ValueError:
        raise OperatorError(f"{where}: not a JSON answer: {data[:200]!r}") from None
    if not isinstance(answer, dict) or not answer.get("ok"):
        error = answer.get("error") if isinstance(answer, dict) else answer
        raise OperatorError(f"{where}: {message.get('op')} refused: {error}")
    return answer.get("result")


class OperatorChannel:
    """The client of one ``[operator] channel``: the hardware backend's operator capability
    (`drivers.backend.OperatorCapability`: ``perform(action)``).

    ``hands_on``: it acts on a real bench, so the engine stops the motion first and, when a person is
    at the terminal, asks them first (bench/running/steps/operator.py)."""

    hands_on = True

    def __init__(self, config: OperatorConfig):
        self.config = config
        self.address = config.channel

    def perform(self, action: Any) -> dict[str, Any]:
        """Have an operator action (bench.running.actions: ``kind``, ``params()``, ``instruction()``)
        done: a mount asks for the fixture, an instruction is acknowledged, any other kind is asked
        for with its params. Returns what the log records of the answer."""
        kind, params = action.kind, action.params()
        if kind == "mount":
            self.mount(params["fixture"])
        else:
            self.step(None if kind == "instruction" else kind, params, text=action.instruction())
        return {"automated": True, "channel": self.address}

    def step(self, action: str | None, kwargs: dict[str, Any] | None = None, *, text: str = "") -> Any:
        """Ask for an operator step (`action` with `kwargs`; None: acknowledge `text`)."""
        return self._request({"op": "operator", "action": action, "kwargs": dict(kwargs or {}), "text": text})

    def mount(self, fixture: str | None) -> Any:
        """Ask for a fixture to be mounted (None: unmount)."""
        return self._request({"op": "mount", "fixture": fixture})

    def _request(self, message: dict[str, Any]) -> Any:
        return request(self.config.host, self.config.port, message, timeout_s=self.config.timeout_s)
