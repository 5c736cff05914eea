"""common/: the error hierarchy (every raised safety kind is a SafetyKind), json_safe, atomic_write."""

from __future__ import annotations

import ast
import dataclasses
import json
import math
from enum import Enum
from pathlib import Path

import numpy as np
import pytest

from common import errors
from common.errors import BenchError, OutputError, SafetyFault, SafetyKind
from common.events import EventHub
from common.files import atomic_write, write_bytes_atomic, write_text_atomic
from common.jsonsafe import json_safe

ROOT = Path(__file__).resolve().parents[1]


def _raised_kinds() -> dict[str, list[str]]:
    """Every literal safety kind in the project's code: SafetyFault("kind", ...), safety.trip("kind",
    ...), safety._record("kind", ...), kind="..." of safety.watch(...), SafetyKind.NAME → where."""
    found: dict[str, list[str]] = {}
    for pkg in ("bench", "drivers", "vision", "models"):
        for path in sorted((ROOT / pkg).rglob("*.py")):
            tree = ast.parse(path.read_text(encoding="utf-8"))
            for node in ast.walk(tree):
                if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) \
                        and node.value.id == "SafetyKind":   # SafetyKind.HEARTBEAT, e.g. a default
                    found.setdefault(SafetyKind[node.attr].value, []).append(
                        f"{path.relative_to(ROOT)}:{node.lineno}")
                if not isinstance(node, ast.Call):
                    continue
                f = node.func
                name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else ""
                lits = []
                if name in ("SafetyFault", "trip", "_record", "_trip") and node.args \
                        and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str):
                    lits.append(node.args[0].value)
                if name in ("watch", "SafetyFault", "trip"):
                    lits += [k.value.value for k in node.keywords if k.arg == "kind"
                             and isinstance(k.value, ast.Constant) and isinstance(k.value.value, str)]
                for lit in lits:
                    found.setdefault(lit, []).append(f"{path.relative_to(ROOT)}:{node.lineno}")
    return found


def test_safety_kind_lists_every_kind_raised_and_only_those():
    raised = _raised_kinds()
    assert set(raised) == {k.value for k in SafetyKind}, raised
    # the watch default ("heartbeat") is a kind raised too
    assert "heartbeat" in raised and "stall" in raised and "stop" in raised


def test_a_safety_kind_reads_and_writes_as_its_string():
    f = SafetyFault("stall", "drive stalled", device="rod_1", t_s=1.5)
    assert f.kind is SafetyKind.STALL and f.kind == "stall" and f"{f.kind}" == "stall"
    assert json.dumps(f.as_dict()) == json.dumps({"kind": "stall", "device": "rod_1", "t_s": 1.5,
                                                  "message": "drive stalled"})
    with pytest.raises(ValueError, match="unknown kind 'stal'.*stall"):
        SafetyFault("stal", "typo")


def test_every_error_is_a_bench_error_with_an_exit_code():
    classes = [getattr(errors, n) for n in errors.__all__ if n != "SafetyKind"]
    assert all(issubclass(c, BenchError) for c in classes)
    codes = {c.__name__: c.exit_code for c in classes}
    assert codes["SafetyFault"] == 3 and codes["RunAborted"] == 130 and codes["RunTerminated"] == 143
    assert codes["ConfigError"] == codes["OutputError"] == 2
    assert issubclass(errors.ConfigError, ValueError) and issubclass(errors.VisionError, ValueError)


def test_the_old_error_modules_are_gone():
    for old in ("models/errors.py", "drivers/errors.py", "bench/errors.py", "vision/errors.py"):
        assert not (ROOT / old).exists(), old


class _Colour(Enum):
    RED = "red"


@dataclasses.dataclass
class _Point:
    x: float
    y: float


class _HasDict:
    def as_dict(self):
        return {"a": np.int64(1)}


def test_json_safe_makes_json_types_and_nulls_for_non_finite():
    out = json_safe({1: np.float64(2.5), "a": (np.int64(3), math.inf), "b": np.array([[1.0, math.nan]]),
                     "c": -math.inf, "d": _Colour.RED, "e": _Point(1.0, math.nan), "f": _HasDict(),
                     "g": Path("x/y"), "h": b"\x01\xff", "i": np.bool_(True), "j": None, "k": "s"})
    assert out == {"1": 2.5, "a": [3, None], "b": [[1.0, None]], "c": None, "d": "red",
                   "e": {"x": 1.0, "y": None}, "f": {"a": 1}, "g": "x/y", "h": "01ff", "i": True,
                   "j": None, "k": "s"}
    assert type(out["1"]) is float and type(out["a"][0]) is int and type(out["i"]) is bool
    json.dumps(out, allow_nan=False)  # strict JSON


def test_json_safe_keeps_key_order_and_refuses_the_unknown_unless_told():
    assert list(json_safe({"z": 1, "a": 2, "m": 3})) == ["z", "a", "m"]
    with pytest.raises(TypeError, match="object is not JSON-serialisable"):
        json_safe({"x": object()})
    assert json_safe({"x": 1j}, default=str) == {"x": "1j"}
    # as json.dumps' default hook
    assert json.dumps({"a": np.arange(2)}, default=json_safe) == '{"a": [0, 1]}'


def test_atomic_write_replaces_whole_or_not_at_all(tmp_path):
    p = tmp_path / "out.json"
    write_text_atomic(p, "old\n")
    with pytest.raises(RuntimeError), atomic_write(p) as tmp:
        assert tmp.parent == p.parent and tmp.suffix == ".json" and tmp != p
        tmp.write_text("half")
        raise RuntimeError("boom")
    assert p.read_text() == "old\n"
    assert sorted(q.name for q in tmp_path.iterdir()) == ["out.json"]  # no temporary left behind
    write_bytes_atomic(p, b"new")
    assert p.read_bytes() == b"new"
    with pytest.raises(OutputError, match="nothing was written"), atomic_write(p):
        pass
    assert p.read_bytes() == b"new"


def test_atomic_write_names_the_file_and_why(tmp_path):
    with pytest.raises(OutputError, match=r"cannot write .*missing.*out\.txt"):
        write_text_atomic(tmp_path / "missing" / "out.txt", "x")


def test_a_held_hub_hands_its_backlog_to_a_late_subscriber_in_order():
    hub = EventHub()
    early: list = []
    hub.subscribe(early.append)
    hub.hold(limit=3)
    for i in range(2):
        hub.emit("can", "/can/x/rx", float(i), i)
    late: list = []
    hub.subscribe(late.append, backlog=True)   # the two held, then live
    hub.emit("state", "/s", 2.0, 2)
    assert not hub.release()
    hub.emit("state", "/s", 3.0, 3)
    assert [e.payload for e in early] == [0, 1, 2, 3] and [e.payload for e in late] == [0, 1, 2, 3]
    assert hub.subscribe(lambda e: None, backlog=True) and not hub.holding


def test_a_full_backlog_stops_keeping_and_says_so():
    hub = EventHub()
    hub.hold(limit=2)
    for i in range(5):
        hub.emit("can", "/can/x/rx", float(i), i)
    assert hub.subscribers == []   # nobody listens: nothing is built any more
    got: list = []
    hub.subscribe(got.append, backlog=True)
    assert [e.payload for e in got] == [0, 1] and hub.release() is True


def test_a_raising_subscriber_is_reported_not_raised():
    hub = EventHub()
    seen: list = []
    hub.on_error = lambda cb, exc: seen.append(str(exc))

    def bad(ev):
        raise RuntimeError("boom")

    hub.subscribe(bad)
    hub.emit("message", "/events", 0.0, {})
    assert seen == ["boom"]
