"""The Foxglove/Lichtblick layout shipped with the package refers to topics the recorder writes."""

import json
import re
from importlib.resources import files

from bench.record.topics import schema_for_topic


def panels(node):
    if isinstance(node, str):
        yield node
    else:
        yield from panels(node["first"])
        yield from panels(node["second"])


def test_layout_panels_and_topics():
    layout = json.loads(files("bench").joinpath("layouts/foxglove_layout.json").read_text())
    ids = list(panels(layout["layout"]))
    assert sorted(ids) == sorted(layout["configById"])
    kinds = {i.split("!")[0] for i in ids}
    assert {"Image", "Plot", "RawMessages"} <= kinds
    image = layout["configById"]["Image!camera"]["imageMode"]
    assert schema_for_topic(image["imageTopic"]) == "foxglove.CompressedImage"
    assert [schema_for_topic(t) for t in image["annotations"]] == ["foxglove.ImageAnnotations"]
    text = json.dumps(layout["configById"])
    paths = re.findall(r'"(?:value|topicPath)": "(/[^".]+)[."]', text)
    assert len(paths) >= 10
    for topic in paths:
        assert schema_for_topic(topic) != "bench.Message", topic
    shape = layout["configById"]["Plot!shape_measured"]
    assert shape["xAxisVal"] == "currentCustom" and shape["xAxisPath"]["value"].endswith("points[:].x_mm")


# --- the layout generated from a config --------------------------------------------

import glob  # noqa: E402
from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

from bench.record.layout import expected_topics, layout_for, panel_ids, panel_topics  # noqa: E402

CONFIGS = sorted(glob.glob(str(Path(__file__).resolve().parents[2] / "drivers" / "*.toml")))


def _record_a_short_run(config_path, out):
    """A log made with `config_path` on the simulated bench: every device, 0.3 s, an enable (a command),
    one camera capture of the GCCR."""
    from bench.backends.simcal import sim_calibration
    from bench.record import Recorder, open_log
    from bench.running.engine import Engine
    from bench.running.events import record_rig
    from bench.running.measuring import make_measurer
    from bench.running.plan import CaptureImage, Wait
    from bench.running.rig_info import rig_info
    from bench.running.run_metadata import calibration_json
    from drivers.sim.bench import open_sim_rig

    rig = open_sim_rig(config_path, seed=1, fixture="gccr")
    try:
        info = rig_info(rig)
        cal = sim_calibration(rig)
        meta = {"bench_config": rig.config.to_dict(), "calibration": calibration_json(cal)}
        with Recorder(out, metadata=meta, flush_thread=False) as rec:
            record_rig(rig, rec)
            engine = Engine(rig, progress=False, interactive=False,
                            measure_frame=make_measurer(rig, info, cal), info=info)

            def plan():
                yield Wait(0.3)
                next(iter(rig.actuators.values())).enable()  # a command (on /commands)
                yield Wait(0.05)
                yield CaptureImage(label="layout test")

            engine.run(plan(), name="layout-test")
    finally:
        rig.close()
    return open_log(out)


@pytest.mark.parametrize("config", CONFIGS, ids=lambda p: Path(p).name)
def test_generated_layout_names_only_topics_a_log_of_that_config_has(config, tmp_path):
    from drivers.config import load_config

    cfg = load_config(config)
    layout = layout_for(cfg)
    assert sorted(panel_ids(layout["layout"])) == sorted(layout["configById"])
    log = _record_a_short_run(config, tmp_path / "run.mcap")
    recorded = {}
    for m in log.messages():
        recorded.setdefault(m.topic, m.schema)
    wanted = panel_topics(layout)
    assert wanted <= set(recorded), f"panels name topics the log lacks: {sorted(wanted - set(recorded))}"
    assert set(expected_topics(cfg)) <= set(recorded), sorted(set(expected_topics(cfg)) - set(recorded))
    for topic, schema in expected_topics(cfg).items():
        assert recorded[topic] == schema, topic
    # every device of the config has its panel series (the static layout missed cylinder, spring, ...)
    text = json.dumps(layout)
    for name in cfg.actuators:
        assert f"/actuators/{name}/state.position_mm" in text
    for name in cfg.loadcells:
        assert f"/loadcells/{name}.force_n" in text
    # the log carries the layout of its own devices
    attached = json.loads(log.attachments["layout.json"])
    assert panel_topics(attached) <= set(recorded)


def test_layout_of_a_config_without_camera_or_imu_has_no_such_panels():
    raw = {"actuators": {"a": {"bus": "can0"}}, "loadcells": {"tip": {"bus": "can1"}}}
    layout = layout_for(raw)
    assert not [p for p in layout["configById"] if p.startswith("Image!") or p == "Plot!imu"]
    assert panel_topics(layout) == {"/actuators/a/state", "/loadcells/tip", "/events", "/commands"}
    assert {"/can/can0/rx", "/can/can1/tx"} <= set(expected_topics(raw))


def test_bench_layout_command_writes_the_config_layout(tmp_path, capsys):
    from bench.cli import main

    out = tmp_path / "layout.json"
    cfg = [c for c in CONFIGS if c.endswith("bench.sim.toml")][0]
    assert main(["layout", "--config", cfg, "-o", str(out)]) == 0
    from drivers.config import load_config

    assert json.loads(out.read_text()) == layout_for(load_config(cfg))
    assert main(["layout", "--config", str(tmp_path / "nope.toml"), "-o", str(out)]) == 2
    assert main(["layout", "--config", cfg, "-o", str(tmp_path / "no" / "dir" / "l.json")]) == 2
    assert "error" in capsys.readouterr().err


def test_shipped_layout_is_the_generated_layout_of_the_simulated_bench():
    from drivers.config import load_sim_config

    shipped = json.loads(files("bench").joinpath("layouts/foxglove_layout.json").read_text())
    assert shipped == layout_for(load_sim_config())
