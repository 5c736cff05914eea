"""One experiment, end to end: parameters → preflight → rig → recorded run → scores → subscribers.

`run_experiment(...)` is what `bench run`, `bench demo`, sweeps and the tests call:

1. resolve the experiment and its parameters, the robot-bound ones from the bench config's robot
   description ([robot]) unless given (unknown name / bad value → ConfigError);
2. build the plan once — one factory of the experiment's plan for its parameters and the bench
   (where a person does the operator's actions, hardware, with the fixture's `Mount` first) — and
   preflight it once, against the config
   before any device opens (missing device, limits, prompts without an operator → error,
   nothing has moved); `dry_run` stops here and returns the listing;
3. make the run's bus (`common.events.EventHub`) and open the bench on it (simulated or from a
   config); the rig holds its events from before its first frame until the recorder subscribes
   (``rig.subscribe(cb, startup=True)``): the log holds the rig's traffic from its first frame;
4. the backend mounts the fixture where it answers the operator (simulation); open the recorder
   with the run's metadata and attach it and the safety subscriber to the bus
   (`bench.running.events`); publish `RunStart`;
5. run the plan with the engine; close the rig (its last frames are recorded), then the log;
6. analyse the *closed log* (`experiment.analyse(open_log(path))`), write ``NAME.scores.json``
   (and move the run's files to `promote_to`);
7. publish `RunStop` — also when the run ended otherwise (aborted, a safety stop, an error,
   before anything moved): the catalogue and every other `subscribers` entry act on it.

The parts live in modules of their own: `bench.backends.compose` (opening the bench),
`bench.running.rig_info` (what a plan may know; the config reduced to the plan's devices),
`bench.running.measuring` (calibration and marker measurement), `bench.running.run_metadata` (the log's
metadata and attachments), `bench.running.events` (the bus's subscribers and documents).
"""

from __future__ import annotations

import dataclasses
import json
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import bench.record
from bench import experiments
from bench.analysis.score import Scores
from bench.backends.compose import DEFAULT_SEED, open_bench, sim_spec
from bench.record import Recorder
from bench.record.identity import new_identity
from bench.record.messages import EventMessage
from bench.record.outputs import promote
from bench.running.actions import MountFixture
from bench.running.engine import Engine
from bench.running.events import RunStart, RunStop, attach_recorder, attach_safety
from bench.running.measuring import camera_calibration, make_measurer
from bench.running.plan import Mount
from bench.running.preflight import Preflight, check_config_files, preflight
from bench.running.rig_info import config_subset, rig_info, rig_info_from_config, with_sim
from bench.running.run_metadata import attachments, calibration_json, run_metadata
from bench.termination import signals_deferred
from common.errors import ConfigError, RunAborted, RunTerminated
from common.events import MESSAGE, RUN_START, RUN_STOP, EventHub, Subscriber
from drivers.config import load_config, load_sim_config
from drivers.device_protocols import log_attachments
from drivers.interfaces import RigApi
from drivers.protocol import node_dbc_text

__all__ = ["Outcome", "default_recorder", "run_experiment"]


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


def run_experiment(name, *, sim: bool = True, config: str | None = None, seed: int | None = None,
                   overrides=None, out_dir: str | Path = "logs", dry_run: bool = False, demo: bool = False,
                   progress: bool = True, rig: RigApi | None = None, recorder_factory=None, open_log=None,
                   pause_handler=None, interactive: bool | None = None, print_fn=print,
                   identity: dict | None = None, sim_plants: dict | None = None,
                   sim_preset: str | None = None, sim_faults=(), subscribers: Iterable[Subscriber] = (),
                   promote_to: str | Path | None = None) -> Outcome:
    """Run one experiment (`name`: a registered name, an experiment file or an `Experiment`); see
    the module docstring. `rig` may be given (tests; its hub is then the run's bus). `identity`:
    operator, specimen, tags... of the run (bench/record/identity.py);
    `sim_plants`: {fixture: truth overrides} (sweeps); `sim_faults`: faults to inject (dicts of
    drivers/sim/faults.py: kind, device, at_s, ...; the pytest plugin's fault injection);
    `sim_preset`: a named plant truth of the simulated bench (drivers/sim/presets.py);
    `seed`: of the simulated bench (None: the config's [sim] seed, else 1);
    `subscribers`: callables of the run's bus (`common.events`), subscribed before the rig opens
    (e.g. `bench.campaigns.catalog.Cataloguer`); `promote_to`: the directory the run's files move to
    once it is scored (`bench run --force`)."""
    exp = experiments.get(name)
    name = exp.name
    own_rig = rig is None
    base = None
    if own_rig:
        # preflight on the config: a missing device, a limit or a dry run opens no device;
        # the simulated bench then emulates only the devices the plan uses
        base = _bench_config(sim, config, sim_preset, sim_plants, sim_faults)
        assert base is not None
    info = rig_info_from_config(base, sim=sim) if own_rig else rig_info(rig)
    # the parameters of the bench's own robot (its config's [robot] description) unless given
    params = exp.resolve(overrides, demo=demo, robot=info.robot)
    # who does the operator's actions: the backend (its operator capability: the simulated bench's
    # plants, a replay's recorded answers), or a person, who mounts the fixture first (a prompt)
    # (an [operator] channel of a hardware config is `hands_on`: the recorded Mount step asks it after
    # stopping the motion, as a person; the others mount the fixture before the recording starts)
    if rig is None:
        automated, premount = sim or getattr(base, "operator", None) is not None, sim
    else:
        operator = rig.capabilities.operator
        automated = operator is not None
        premount = automated and not getattr(operator, "hands_on", False)
    fixture = exp.fixture_of(params)

    def make_plan():
        """The plan (built here only): a fresh generator for the preflight and for the run."""
        plan = exp.plan(params, info)
        return _with_mount(fixture, plan) if fixture and not premount else plan

    checked = preflight(make_plan(), info)
    checked.raise_for_problems(name, info.config_path, sim=info.sim)
    if own_rig:
        check_config_files(base, checked, sim=sim)   # what the real run would reject, also for a dry run
    sim_cfg = None
    if own_rig and sim:  # the whole [sim] table, then the bench of the plan's devices the run builds
        assert base is not None  # read above for an own rig
        seed = sim_spec(base, seed=seed).seed   # --seed, else the config's [sim] seed, else DEFAULT_SEED
        sim_cfg = config_subset(base, checked.used, name, fixture, exp.sim_camera_of(params))
        sim_spec(sim_cfg, seed=seed)
    if seed is None:
        seed = DEFAULT_SEED
    engine_interactive = sys.stdin.isatty() if interactive is None else interactive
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

    bus: EventHub = EventHub() if rig is None else rig.hub   # the run's one event stream
    off = [bus.subscribe(s) for s in subscribers]
    started: list[bool] = []
    try:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        log_path = out / f"{name}.mcap"
        if own_rig:  # on the run's bus: the rig holds its events until the recorder starts
            if sim_cfg is not None:
                rig = open_bench(sim_cfg, mode="sim", seed=seed, hub=bus)
            else:
                # the config read above; a camera the plan never grabs from is not opened (a live
                # stream read for nothing costs the host a core's share of decoding)
                assert base is not None
                hw = base if checked.used.get("camera") else dataclasses.replace(base, camera=None)
                rig = open_bench(hw, mode="hardware", hub=bus)
        assert rig is not None   # given, or opened above
        _record_and_run(exp, name, params, rig, bus, log_path, make_plan, checked, outcome,
                        seed=seed, demo=demo, identity=identity, progress=progress,
                        interactive=engine_interactive, pause_handler=pause_handler,
                        recorder_factory=recorder_factory or default_recorder,
                        own_rig=own_rig, started=started, automated=premount)
        log = (open_log or bench.record.open_log)(log_path)
        try:
            scores = exp.score(log)
        finally:
            log.close()  # as bench.analysis.replaying.analyse_log: no file left open
        outcome.scores = scores
        outcome.scores_path = scores.write(out)
        if promote_to is not None:
            moved = {p.name: p for p in promote(out, Path(promote_to))}
            outcome.log_path = moved.get(log_path.name, outcome.log_path)
            outcome.scores_path = moved.get(outcome.scores_path.name, outcome.scores_path)
    except BaseException as exc:
        _stop(bus, rig, RunStop(name, outcome, exc, bool(started)), off)
        raise
    _stop(bus, rig, RunStop(name, outcome, None, True), off)
    return outcome


def _stop(bus: EventHub, rig: RigApi | None, stop: RunStop, off: list[Callable[[], None]]) -> None:
    """Publish the run's `RunStop`, then detach the run's subscribers."""
    bus.emit(RUN_STOP, "", _now(rig), stop)
    for f in off:
        f()


def _record_and_run(exp, name, params, rig: RigApi, bus, log_path, make_plan, checked, outcome, *, seed, demo,
                    identity, progress, interactive, pause_handler, recorder_factory, own_rig,
                    started: list, automated: bool) -> None:
    """Steps 4-5 of the module docstring: the recorder on the bus, the engine, then closing."""
    rec = None
    detach: list[Callable[[], None]] = []
    try:
        info = rig_info(rig)   # the opened bench: what the engine, the measurement and the metadata know
        caps = rig.capabilities
        fixture = exp.fixture_of(params)
        # the backend mounts the fixture itself, before the recording starts (so the log's truth is
        # of that rig)
        if automated and fixture and caps.operator is not None:
            caps.operator.perform(MountFixture(fixture))
        calibration = camera_calibration(rig) if checked.used.get("camera") else None
        measurer = make_measurer(rig, info, calibration) if calibration is not None else None
        cal_json = calibration_json(calibration)
        metadata = {"identity": new_identity(identity, station=getattr(rig.config, "name", None), seed=seed,
                                             sim=caps.mode == "sim"),
                    **run_metadata(exp, params, demo=demo, rig=rig, info=info, checked=checked, seed=seed,
                                   calibration=cal_json)}
        records = rig.device_records()  # per device: e.g. a CANopen node's PDO mapping as read back
        if records:
            metadata["devices"] = records
        atts = attachments(cal_json)
        atts.update(log_attachments(rig.config))  # per protocol: e.g. a CANopen node's EDS
        if records:  # the DBC from the mapping the nodes were given (else the recorder writes it)
            atts["bench-nodes.dbc"] = node_dbc_text(rig.config, records=records).encode()
        # a Ctrl-C now lands once the log is open and on the bus (then it is recorded and closed below)
        with signals_deferred():
            rec = recorder_factory(log_path, metadata, atts)
            outcome.log_path = log_path
            detach.append(attach_safety(bus, rig))
            # the events since the rig started opening first (the devices' start-up), then live
            detach.append(attach_recorder(bus, rec, subscribe=partial(rig.subscribe, startup=True)))
        t = rig.clock.now()
        notes = [f"simulation: {n}" for n in metadata["run"]["sim_notes"]]   # what the simulation replaced
        for text in [*notes, *rig.notes]:   # ... and what the devices' start-up skipped or decided
            msg = EventMessage(kind="note", t_s=t, fields={"text": text})
            bus.emit(MESSAGE, EventMessage.TOPIC, t, msg.to_json())
        bus.emit(RUN_START, "", t, RunStart(name, params.as_dict(), log_path, metadata))
        engine = Engine(rig, bus=bus, progress=progress, interactive=interactive,
                        pause_handler=pause_handler, measure_frame=measurer, info=info,
                        park=exp.park or None)
        started.append(True)
        engine.run(make_plan(), name=name, checked=checked)
    except BaseException as exc:
        if rec is not None and not started:   # the engine, which records how a run ends, never ran
            _record_early_end(bus, rig, exc)
        raise
    finally:
        # a second Ctrl-C (or a SIGTERM) while closing is delivered once the log is whole
        with signals_deferred():
            try:
                if own_rig:
                    rig.close()   # its last frames (the STOPs, NMT stop ...) are still recorded
            finally:
                for f in detach[::-1]:
                    f()
                if rec is not None:
                    rec.close()


def _record_early_end(bus: EventHub, rig: RigApi, exc: BaseException) -> None:
    """How a run ended between its log's opening and the engine's start, in the log's /events as the
    engine would say it (`bench.record.outcome`): a Ctrl-C or SIGTERM is ``run_aborted`` (0 steps),
    anything else ``run_faulted`` (an error before the first step: "failed to start")."""
    fields: dict[str, object]
    if isinstance(exc, KeyboardInterrupt | SystemExit | RunAborted):
        sigterm = isinstance(exc, SystemExit | RunTerminated)
        kind, fields = "run_aborted", {"steps": 0, "reason": "SIGTERM" if sigterm else "by the operator"}
    else:
        kind, fields = "run_faulted", {"fault_kind": "error", "device": None,
                                       "message": f"{type(exc).__name__}: {exc}"}
    t = _now(rig)
    bus.emit(MESSAGE, EventMessage.TOPIC, t, EventMessage(kind=kind, t_s=t, fields=fields).to_json())


def _bench_config(sim: bool, config: str | None, sim_preset: str | None, sim_plants: dict | None,
                  sim_faults=()):
    """The bench config a run opens: the simulated bench's (or `config` simulated) or `config`."""
    if not sim and config is None:
        raise ConfigError("give --sim or --config FILE (a bench config, see drivers/bench.example.toml)")
    if config is not None and not Path(config).exists():
        raise ConfigError(f"bench config {config} not found")
    base = load_sim_config() if config is None else load_config(config)
    if sim and sim_preset is not None:  # a named plant truth (drivers/sim/presets.py)
        from drivers.sim.presets import apply_preset

        base = apply_preset(base, sim_preset)
    if sim and (sim_plants or sim_faults):
        base = with_sim(base, sim_plants, sim_faults)
    return base


def _now(rig) -> float:
    try:
        return float(rig.clock.now())
    except Exception:  # noqa: BLE001 - no rig (it failed to open)
        return 0.0


def _with_mount(fixture, plan):
    yield Mount(fixture)
    result = yield from plan
    return result
