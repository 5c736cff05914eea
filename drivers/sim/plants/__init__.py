"""Physics plants of the simulated bench, one module per fixture (see drivers/sim/plant.py)."""

from __future__ import annotations

from drivers.fixtures import FIXTURES
from drivers.sim.plant import Plant

__all__ = ["FIXTURES", "make_plant", "truth_class"]


def _classes() -> dict:
    from drivers.sim.plants.cylinder import CylinderPlant
    from drivers.sim.plants.friction import FrictionPlant
    from drivers.sim.plants.gccr import GccrPlant
    from drivers.sim.plants.notched import NotchedPlant
    from drivers.sim.plants.spring import SpringPlant

    return {"gccr": GccrPlant, "notched": NotchedPlant, "friction": FrictionPlant,
            "cylinder": CylinderPlant, "spring": SpringPlant}


def make_plant(fixture: str, truth: dict | None = None, seed: int = 0) -> Plant:
    """The plant of `fixture` with its truth parameters (defaults overridden by `truth`, the
    [sim.plants.<fixture>] table)."""
    classes = _classes()
    if fixture not in classes:
        raise ValueError(f"unknown fixture {fixture!r}; known: {', '.join(FIXTURES)}")
    return classes[fixture](dict(truth or {}) or None, seed=seed)


def truth_class(fixture: str) -> type:
    """The truth dataclass of `fixture`'s plant (what [sim.plants.<fixture>] may set)."""
    from drivers.sim.plants.cylinder import CylinderTruth
    from drivers.sim.plants.friction import FrictionTruth
    from drivers.sim.plants.gccr import GccrTruth
    from drivers.sim.plants.notched import NotchedTruth
    from drivers.sim.plants.spring import SpringTruth

    classes = {"gccr": GccrTruth, "notched": NotchedTruth, "friction": FrictionTruth,
               "cylinder": CylinderTruth, "spring": SpringTruth}
    if fixture not in classes:
        raise ValueError(f"unknown fixture {fixture!r}; known: {', '.join(FIXTURES)}")
    return classes[fixture]
