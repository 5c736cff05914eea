"""The experiment descriptor and its registry: built-ins, entry points and files, all equal."""

from __future__ import annotations

import sys

import pytest

from bench import experiments
from bench.api import Experiment, Params, param
from bench.cli import main
from common.errors import ConfigError

EXAMPLE = '''
from bench.api import Experiment, Params, param, Home, Move, Capture, Scores, Limit

class HoldParams(Params):
    position_mm: float = param(min=0.0, doc="where to hold")
    hold_s: float = param(doc="how long")
    rate_hz: float = param(10.0)

def plan(p, info):
    yield Home(("spring",))
    yield Move("spring", p.position_mm, 5.0)
    yield Capture(("loadcell.spring_cell",), p.hold_s, p.rate_hz, label="hold")

def analyse(run):
    s = Scores("{name}")
    c = run.captures_with("hold")[0]
    s.add("force_mean", c.mean["loadcell.spring_cell"], "N", Limit.at_least(0.0), basis="sanity")
    return s

EXPERIMENT = Experiment(name="{name}", title="Hold", fixture="spring", params=HoldParams, plan=plan,
                        analyse=analyse, headline=("force_mean",))
'''


def write_experiment(d, name="hold-test", toml="[params]\nposition_mm = 20.0\nhold_s = 1.0\n", body=EXAMPLE):
    f = d / f"{name.replace('-', '_')}.py"
    f.write_text(body.replace("{name}", name), encoding="utf-8")
    if toml is not None:
        f.with_suffix(".toml").write_text(toml, encoding="utf-8")
    return f


def test_every_builtin_is_a_complete_descriptor():
    for name in experiments.names():
        e = experiments.get(name)
        assert e.name == name and e.source.kind == "builtin" and e.title and e.fixture
        p = e.resolve()
        assert isinstance(p, e.params) and p.as_dict() == {k: p[k] for k in p.keys()}
        assert set(e.demo) <= set(p.keys()) and e.headline
        for spec in e.params.schema():
            assert spec.type in ("float", "int", "bool", "str", "list[float]", "list[str]"), (name, spec)
    assert experiments.get("sam-effect").fit_model("gccr").params["ei"].key == "ei_nm2"
    assert experiments.get("notched-shape").sim_camera["distance_mm"] == 300.0
    assert experiments.get("cylinder-stiffness").park == {"cylinder": 0.0}
    assert experiments.get("stiffness").calibration_demo == {"paper_checks": False}


def test_params_are_typed_with_units_and_ranges():
    e = experiments.get("friction")
    p = e.resolve(["cycles=2", "heights_m=0.1"])
    assert p.cycles == 2 and p["heights_m"] == [0.1] and isinstance(p.speed_mm_s, float)
    units = {s.name: s.unit for s in e.params.schema()}
    assert units["speed_mm_s"] == "mm/s" and units["balance_s"] == "s" and units["heights_m"] == "m"
    with pytest.raises(ConfigError, match=r"middle: must be in \(0, 1\], got 1.5"):
        e.resolve(["middle=1.5"])
    with pytest.raises(ConfigError, match="mass_kg: must be > 0 kg"):
        e.resolve(["mass_kg=0"])
    with pytest.raises(ConfigError, match="cycles: must be in \\[1, 100000\\]"):
        e.resolve(["cycles=1000000"])    # the count range and the schema's own min together
    with pytest.raises(ConfigError, match="arm: must be one of 'small', 'big'"):
        experiments.get("cylinder-stiffness").resolve(["arm=medium"])
    with pytest.raises(AttributeError):
        p.cycles = 3   # frozen


def test_a_file_experiment_loads_with_its_toml_beside_it_or_inside(tmp_path):
    f = write_experiment(tmp_path)
    e = experiments.get(str(f))
    assert e.name == "hold-test" and e.source.kind == "file" and e.source.sha256
    assert e.resolve().position_mm == 20.0 and e.resolve().rate_hz == 10.0    # the field's own default
    assert experiments.get(f) is e        # loaded once per content
    assert experiments.ref_of(e) == str(f.resolve())
    inline = EXAMPLE + '\nTOML = """\n[params]\nposition_mm = 3.0\nhold_s = 2.0\n[demo]\nhold_s = 0.5\n"""\n'
    g = write_experiment(tmp_path, name="inline-test", toml=None, body=inline)
    e2 = experiments.get(str(g))
    assert e2.resolve(demo=True).hold_s == 0.5 and e2.resolve().position_mm == 3.0


@pytest.mark.parametrize("toml,body,msg", [
    ("[params]\nposition_mm = 20.0\n", EXAMPLE, "hold_s: missing"),
    ("[params]\nposition_mm = 20.0\nhold_s = 1.0\nhold = 2\n", EXAMPLE, "unknown key 'hold' .did you mean"),
    ("[params]\nposition_mm = 20.0\nhold_s = 1.0\n[demo]\nhold = 2\n", EXAMPLE, r"\[demo\] key\(s\) 'hold'"),
    ("[parms]\n", EXAMPLE, "unknown table"),
    ("[params]\nposition_mm = -1.0\nhold_s = 1.0\n", EXAMPLE, "position_mm: must be >= 0 mm"),
    (None, "x = 1\n", "defines no EXPERIMENT"),
    (None, "raise RuntimeError('boom')\n", "line 1: RuntimeError: boom"),
    (None, EXAMPLE.replace('name="{name}"', 'name="friction"'), "taken by a registered experiment"),
])
def test_bad_experiment_files_are_clear_errors(tmp_path, toml, body, msg):
    f = write_experiment(tmp_path, toml=toml, body=body)
    with pytest.raises(ConfigError, match=msg):
        experiments.get(str(f))


def test_an_installed_package_registers_through_its_entry_point(tmp_path, monkeypatch):
    """A package's ``continuum_bench.experiments`` entry point is found like a built-in (a dist-info
    directory on sys.path is what pip installs)."""
    pkg = tmp_path / "labpkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    write_experiment(pkg, name="ep-hold")
    dist = tmp_path / "labpkg-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: labpkg\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[continuum_bench.experiments]\n"
                                           "ep-hold = labpkg.ep_hold:EXPERIMENT\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "labpkg", raising=False)
    assert "ep-hold" in experiments.names()
    e = experiments.get("ep-hold")
    assert e.source.kind == "entry_point" and "labpkg" in e.source.ref and e.resolve().hold_s == 1.0


def test_descriptor_checks_itself():
    class P(Params):
        x: float = param(1.0)

    def plan(p, info):
        yield from ()

    with pytest.raises(ConfigError, match="one word"):
        Experiment(name="two words", title="t", params=P, plan=plan, analyse=lambda r: None)
    with pytest.raises(ConfigError, match="subclass of"):
        Experiment(name="x", title="t", params=dict, plan=plan, analyse=lambda r: None)
    with pytest.raises(ConfigError, match="demo_fit"):
        Experiment(name="x", title="t", params=P, plan=plan, analyse=lambda r: None, demo_fit=("m", ("a",)))


def test_cli_lists_experiments_and_one_schema(tmp_path, capsys):
    assert main(["experiments"]) == 0
    out = capsys.readouterr().out
    assert all(n in out for n in experiments.names()) and "builtin" in out
    f = write_experiment(tmp_path)
    assert main(["experiments", str(f)]) == 0
    out = capsys.readouterr().out
    assert "hold-test: Hold" in out and "position_mm" in out and "[>= 0]" in out
    assert main(["experiments", "friction"]) == 0
    out = capsys.readouterr().out
    assert "--model notched --params mu (notched.mu)" in out and "(demo 3.0)" in out


def test_unknown_experiment_lists_the_known_ones():
    with pytest.raises(ConfigError, match="unknown experiment 'nope'.*friction.*experiment file"):
        experiments.get("nope")
