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
