"""One experiment, end to end: parameters → rig → preflight → recorded run → scores.

`run_experiment(...)` is what `bench run`, `bench demo` and the tests call:

1. resolve the experiment and its parameters (unknown name / bad value → ConfigError);
2. open the bench (simulated or from a config);
3. preflight the plan (missing device, limits, prompts without an operator → error,
   nothing has moved); `dry_run` stops here and returns the listing;
4. mount the fixture (simulation) and open the recorder with the run's metadata;
5. execute the plan with the engine; close the log;
6. analyse the *closed log* (`experiment.analyse(open_log(path))`) and write
   ``NAME.scores.json``.

The parts live in modules of their own: `bench.backends.compose` (opening the bench),
`bench.running.rig_info` (what a plan may know; the config reduced to the plan's devices),
`bench.running.measuring` (calibration and marker measurement), `bench.running.run_metadata` (the log's
metadata and attachments).
"""

from __future__ import annotations

import dataclasses
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import bench.record
from bench import experiments
from bench.analysis.score import Scores
from bench.backends.compose import open_bench
from bench.record import Recorder
from bench.running.actions import MountFixture
from bench.running.engine import Engine
from bench.running.measuring import camera_calibration, make_measurer, plane_to_robot_mm
from bench.running.plan import Mount
from bench.running.preflight import Preflight, check_config_files, preflight
from bench.running.rig_info import config_subset, rig_info, rig_info_from_config
from bench.running.run_metadata import attachments, calibration_json, model_param_sets, run_metadata
from common.errors import ConfigError
from drivers.config import load_config, load_sim_config
from drivers.device_protocols import log_attachments
from drivers.protocol import node_dbc_text

__all__ = ["Outcome", "config_subset", "default_recorder", "make_measurer", "model_param_sets",
           "plane_to_robot_mm", "rig_info", "rig_info_from_config", "run_experiment"]


@dataclass
class Outcome:
    name: str
    params: dict
    preflight: Preflight
    log_path: Path | None = None
    scores_path: Path | None = None
    scores: Scores | None = None


def default_recorder(path: Path, metadata: dict, attachments: dict) -> Recorder:
    return Recorder(path, metadata=metadata, attachments=attachments)


def run_experiment(name, *, sim: bool = True, config: str | None = None, seed: int = 1,
                   overrides=None, out_dir: str | Path = "logs", dry_run: bool = False, demo: bool = False,
                   progress: bool = True, rig=None, recorder_factory=None, open_log=None,
                   pause_handler=None, interactive: bool | None = None, print_fn=print,
                   identity: dict | None = None, sim_plants: dict | None = None,
                   sim_preset: str | None = None, sim_faults=()) -> Outcome:
    """Run one experiment (`name`: a registered name, an experiment file or an `Experiment`); see
    the module docstring. `rig` may be given (tests). `identity`: operator,
    specimen, tags... of the run (bench/record/identity.py);
    `sim_plants`: {fixture: truth overrides} (sweeps); `sim_faults`: faults to inject (dicts of
    drivers/sim/faults.py: kind, device, at_s, ...; the pytest plugin's fault injection);
    `sim_preset`: a named plant truth of the simulated bench (drivers/sim/presets.py)."""
    exp = experiments.get(name)
    name = exp.name
    own_rig = rig is None
    if own_rig:
        if not sim and config is None:
            raise ConfigError("give --sim or --config FILE (a bench config, see drivers/bench.example.toml)")
        if config is not None and not Path(config).exists():
            raise ConfigError(f"bench config {config} not found")
        base = load_sim_config() if config is None else load_config(config)
    # the parameters of the bench's own robot (its config's [robot] description) unless given
    params = exp.resolve(overrides, demo=demo, robot=robot_of(base if own_rig else rig.config))
    if own_rig:
        # preflight on the config first: a missing device, a limit or a dry run opens no device;
        # the simulated bench then emulates only the devices the plan uses
        if sim and sim_preset is not None:  # a named plant truth (drivers/sim/presets.py)
            from drivers.sim.presets import apply_preset

            base = apply_preset(base, sim_preset)
        if sim and (sim_plants or sim_faults):
            from bench.running.rig_info import with_sim

            base = with_sim(base, sim_plants, sim_faults)
        info0 = rig_info_from_config(base, sim=sim)
        pre = preflight(exp.plan(params, info0), info0)
        pre.raise_for_problems(name, info0.config_path, sim=info0.sim)
        check_config_files(base, pre, sim=sim)   # what the real run would reject, also for a dry run
        if dry_run:
            rig, own_rig = None, False
            info, checked = info0, pre
        elif sim:
            rig = open_bench(config_subset(base, pre.used, name, exp.fixture_of(params),
                                           exp.sim_camera_of(params)), mode="sim",
                             seed=seed)
        else:
            # the config read above; a camera the plan never grabs from is not opened (a live stream
            # read for nothing costs the host a core's share of decoding)
            hw = base if pre.used.get("camera") else dataclasses.replace(base, camera=None)
            rig = open_bench(hw, mode="hardware")
    try:
        if rig is not None:
            info = rig_info(rig)
            checked = preflight(exp.plan(params, info), info)
            checked.raise_for_problems(name, info.config_path, sim=info.sim)
        engine_interactive = sys.stdin.isatty() if interactive is None else interactive
        # who does the operator's actions: the backend (its operator capability), or a person
        automated = rig is not None and rig.capabilities.operator is not None
        if not dry_run and not automated and checked.prompts and not engine_interactive:
            raise ConfigError(
                f"experiment {name!r} has {len(checked.prompts)} operator step(s) (e.g. "
                f"{checked.prompts[0]!r}) and stdin is not a terminal: run it interactively, give the "
                "config an [operator] channel, or use --sim")
        outcome = Outcome(name, params.as_dict(), checked)
        if dry_run:
            print_fn(f"dry run of {name!r} ({exp.title}) on {info.config_path}")
            print_fn(f"parameters: {json.dumps(params.as_dict())}")
            print_fn(checked.listing())
            print_fn(f"{len(checked.steps)} steps; estimated duration {checked.duration_s:.1f} s "
                     f"(+ operator time for {len(checked.prompts)} prompt(s)); limits OK")
            return outcome

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        log_path = out / f"{name}.mcap"
        caps = rig.capabilities
        fixture = exp.fixture_of(params)
        # the backend mounts it itself, before the recording starts; not an [operator] channel (`hands_on`:
        # it acts on the bench, so the recorded Mount step stops the motion and asks it)
        premount = automated and not getattr(caps.operator, "hands_on", False)
        if premount and fixture:
            caps.operator.perform(MountFixture(fixture))   # so the log's truth is of that rig
        calibration = camera_calibration(rig) if checked.used.get("camera") else None
        measurer = make_measurer(rig, info, calibration) if calibration is not None else None
        cal_json = calibration_json(calibration)
        from bench.record.identity import new_identity

        metadata = {"identity": new_identity(identity, station=getattr(rig.config, "name", None), seed=seed,
                                             sim=caps.mode == "sim"),
                    **run_metadata(exp, params, demo=demo, rig=rig, info=info, checked=checked, seed=seed,
                                   calibration=cal_json)}
        factory = recorder_factory or default_recorder
        records = rig.device_records()  # per device: e.g. a CANopen node's PDO mapping as read back
        if records:
            metadata["devices"] = records
        atts = attachments(cal_json)
        atts.update(log_attachments(rig.config))  # per protocol: e.g. a CANopen node's EDS
        if records:  # the DBC from the mapping the nodes were given (else the recorder writes it)
            atts["bench-nodes.dbc"] = node_dbc_text(rig.config, records=records).encode()
        rec = factory(log_path, metadata, atts)
        try:
            # the frames since the buses opened first (the devices' start-up), then live
            rig.subscribe(rec.on_rig_event, startup=True)
            for note in metadata["run"]["sim_notes"]:   # what the simulation replaced, on /events too
                rec.event("note", rig.clock.now(), text=f"simulation: {note}")
            for note in rig.notes:  # what the devices' start-up skipped or decided
                rec.event("note", rig.clock.now(), text=note)
            engine = Engine(rig, recorder=rec, progress=progress, interactive=engine_interactive,
                            pause_handler=pause_handler, measure_frame=measurer, info=info,
                            park=exp.park or None)
            plan = exp.plan(params, info)
            if fixture and not premount:  # a person or a channel mounts it: the recorded run's first step
                plan = _with_mount(fixture, plan)
            engine.run(plan, name=name, checked=checked)
        finally:
            try:
                if own_rig:
                    rig.close()  # its final QUICK STOP (and whatever else closing sends) in the log too
            finally:
                rec.close()
        outcome.log_path = log_path
    finally:
        if own_rig:
            rig.close()
    log = (open_log or bench.record.open_log)(log_path)
    try:
        scores = exp.score(log)
    finally:
        log.close()  # as bench.analysis.replaying.analyse_log: no file left open
    outcome.scores = scores
    outcome.scores_path = scores.write(out)
    return outcome


def robot_of(cfg) -> dict:
    """The robot description of a bench config (`models.robot`: the papers' prototypes with its
    [robot] overrides); the prototypes for a config without one (or a test's stand-in)."""
    from bench.running.run_metadata import model_param_sets

    return model_param_sets(cfg)


def _with_mount(fixture, plan):
    yield Mount(fixture)
    result = yield from plan
    return result

