"""Physics plants of the simulated bench, one module per fixture (see drivers/sim/plant.py)."""

from __future__ import annotations

from common.errors import ConfigError
from drivers.fixtures import FIXTURES
from drivers.sim.plant import Plant

__all__ = ["FIXTURES", "ROBOT_TRUTH", "make_plant", "robot_truth", "truth_class"]

#: the plants' truths that are the robot description's (`models.robot`): fixture → {truth field:
#: (parameter set, key path)}. A plant built for a bench follows that bench's [robot] description (the
#: papers' prototypes by default); [sim.plants.<fixture>] still overrides it (a plant unlike the
#: model, e.g. the "miscalibrated" preset). The rest of a truth (friction calibration, backlash,
#: noise) is the plant's own.
ROBOT_TRUTH: dict[str, dict[str, tuple[str, tuple[str, ...]]]] = {
    "gccr": {"ei_nm2": ("gccr", ("ei_nm2",)), "xi_kg_per_m": ("gccr", ("xi_kg_per_m",)),
             "tip_mass_kg": ("gccr", ("guided_end_mass_kg",)), "l0_m": ("gccr", ("length_min_m",)),
             "rod_radius_m": ("gccr", ("rod_radius_m",)), "mu": ("gccr", ("mu",)),
             "spring_k_n_per_m": ("gccr", ("spring_k_n_per_m",)),
             "marker_spacing_m": ("gccr", ("disk_pitch_m",))},
    "notched": {k: ("notched", (k,)) for k in ("youngs_modulus_pa", "beam_length_m", "beam_thickness_m",
                                                "beam_depth_m", "n_joints", "disk_height_m", "cable_offset_m",
                                                "outer_diameter_m")},
    "spring": {"k_nominal_n_per_m": ("gccr", ("spring_k_n_per_m",))},
    "cylinder": {"k_rod_n_per_um": ("arm", ("small_cylinder", "rod_stiffness_n_per_um")),
                 "k_nut_n_per_um": ("arm", ("small_cylinder", "nut_stiffness_n_per_um")),
                 "k_bearing_n_per_um": ("arm", ("small_cylinder", "bearing_stiffness_n_per_um")),
                 "screw_modulus_pa": ("arm", ("small_cylinder", "screw_modulus_pa")),
                 "screw_root_diameter_m": ("arm", ("small_cylinder", "screw_root_diameter_m")),
                 "screw_free_length_at_home_m": ("arm", ("small_cylinder", "screw_free_length_at_min_m")),
                 "contact_stiffness_n_per_um": ("arm", ("fixture_stiffness_n_per_um",))},
}


def robot_truth(fixture: str, robot: dict | None, overrides: dict | None = None) -> dict:
    """The truth of `fixture`'s plant from the robot description `robot` (`models.robot` tables;
    None: nothing from it), with `overrides` ([sim.plants.<fixture>]) on top."""
    out: dict = {}
    if fixture == "gccr" and robot and robot.get("gccr", {}).get("n_rods", 3) != 3:
        raise ConfigError(f"[robot.gccr] n_rods = {robot['gccr']['n_rods']}: the simulated GCCR plant has "
                          "the three rods of 000's prototype (three rod actuators); the models take any "
                          "count, the simulation does not")
    for field, (table, path) in ROBOT_TRUTH.get(fixture, {}).items() if robot else ():
        v = (robot or {}).get(table, {})
        for k in path:
            v = v[k]
        out[field] = v
    out.update(overrides or {})
    return out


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
