"""Operator actions: what only a person at the bench can do, as typed values.

A plan asks for one with ``yield Prompt(HangLoad(0.5))``; it never knows who answers. The backend
does, through its declared operator capability (`drivers.backend.Capabilities.operator`):

* hardware: nobody automates it — the bench stops the motion and asks the person at the terminal
  (or whatever answers prompts there, e.g. a control channel of a served bench);
* the simulated bench: the mounted plant does it (``plant.operator(kind, **params)``; mounting a
  fixture mounts its plant);
* replay: the answer recorded in the log.

An action has a `kind` (what a plant or a recorded answer is matched by), its `params()` (the
values the automation needs) and an `instruction()` (what a person is told). A lab adds its own by
subclassing `OperatorAction` (a frozen dataclass with a ``kind``); an action no simulated plant
knows is an error on the simulated bench unless it is an `Instruction` (free text, nothing to do).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, ClassVar

__all__ = ["EngageSam", "HangLoad", "HangWeight", "Instruction", "MountFixture", "MountSpecimen",
           "OperatorAction", "SetHeight"]


@dataclass(frozen=True)
class OperatorAction:
    """Base class of the operator actions. ``note`` (keyword) is appended to the instruction."""

    kind: ClassVar[str] = ""
    note: str = field(default="", kw_only=True)

    def params(self) -> dict[str, Any]:
        """The values the automation needs (every field but ``note``)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "note"}

    def text(self) -> str:
        """The instruction without the note (override this)."""
        return f"{self.kind} {self.params()}"

    def instruction(self) -> str:
        """What a person at the bench is told to do."""
        return self.text() + (f" ({self.note})" if self.note else "")

    def as_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "params": self.params(), "instruction": self.instruction()}


@dataclass(frozen=True)
class Instruction(OperatorAction):
    """A free instruction (check, attach, wipe...) with nothing for a simulation to do."""

    kind: ClassVar[str] = "instruction"
    message: str = ""

    def params(self) -> dict[str, Any]:
        return {}

    def text(self) -> str:
        return self.message


@dataclass(frozen=True)
class HangLoad(OperatorAction):
    """Hang a total end load of `load_n` on the robot tip (0: take every weight off)."""

    kind: ClassVar[str] = "hang_load"
    load_n: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "load_n", float(self.load_n))

    def text(self) -> str:
        return f"hang a total of {self.load_n:g} N on the robot tip"


@dataclass(frozen=True)
class HangWeight(OperatorAction):
    """Hang the weight of `mass_kg` on the cable (the friction rig)."""

    kind: ClassVar[str] = "hang_weight"
    mass_kg: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass_kg", float(self.mass_kg))

    def text(self) -> str:
        return f"hang the {self.mass_kg:g} kg weight on the cable"


@dataclass(frozen=True)
class SetHeight(OperatorAction):
    """Set the rig height H (the friction rig's cable angle, 002 eq 44)."""

    kind: ClassVar[str] = "set_height"
    height_m: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "height_m", float(self.height_m))

    def text(self) -> str:
        return f"set the rig height H = {self.height_m * 1000:g} mm"


@dataclass(frozen=True)
class EngageSam(OperatorAction):
    """Engage (or disengage) the stiffness adjustment mechanism of the GCCR."""

    kind: ClassVar[str] = "sam"
    engaged: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "engaged", bool(self.engaged))

    def text(self) -> str:
        return ("engage" if self.engaged else "disengage") + " the stiffness adjustment mechanism (SAM)"


@dataclass(frozen=True)
class MountSpecimen(OperatorAction):
    """Mount `specimen` in the fixture already on the bench (e.g. the reference cylinder, then the
    cylinder under test, in the same load-cell fixture); `what`: its description for the person."""

    kind: ClassVar[str] = "mount_specimen"
    specimen: str = ""
    what: str = ""

    def params(self) -> dict[str, Any]:
        return {"specimen": self.specimen}

    def text(self) -> str:
        return f"mount {self.what or repr(self.specimen)} in the fixture"


@dataclass(frozen=True)
class MountFixture(OperatorAction):
    """Mount a fixture (the rig an experiment needs: "gccr", "notched", "friction", ...)."""

    kind: ClassVar[str] = "mount"
    fixture: str = ""

    def text(self) -> str:
        return f"mount the {self.fixture!r} fixture"
