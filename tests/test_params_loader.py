"""models.params.load_params: typed loading with errors that name key and file."""

import dataclasses

import pytest

from models.params import ParamError, as_dict, from_dict, load_params
from models.schema import Positive


@dataclasses.dataclass(frozen=True)
class Inner:
    k_n_m: Positive


@dataclasses.dataclass(frozen=True)
class Outer:
    name: str
    heights_m: tuple[float, ...]
    inner: Inner
    count: int = 3


def _write(tmp_path, text):
    p = tmp_path / "p.toml"
    p.write_text(text)
    return p


def test_round_trip_through_as_dict_keeps_tuples():
    p = Outer("x", (0.1, 0.2), Inner(1.0))
    assert from_dict(Outer, as_dict(p)) == p


def test_missing_unknown_and_bad_values_name_key_and_file(tmp_path):
    ok = 'name = "a"\nheights_m = [0.1]\n[inner]\nk_n_m = 2.0\n'
    assert load_params(_write(tmp_path, ok), Outer).inner.k_n_m == 2.0
    cases = {
        'heights_m = [0.1]\n[inner]\nk_n_m = 2.0\n': "name: missing",
        ok + "extra = 1\n": "unknown key 'extra'",
        ok.replace("k_n_m = 2.0", "k_n_m = -1.0"): "[inner] k_n_m: must be > 0, got -1.0",
        ok.replace("k_n_m = 2.0", "k_n_m = nan"): "must be a finite number",
        ok.replace('name = "a"', "name = 3"): "expected a string",
        ok.replace("heights_m = [0.1]", 'heights_m = "x"'): "expected a list",
    }
    for text, message in cases.items():
        path = _write(tmp_path, text)
        with pytest.raises(ParamError) as exc:
            load_params(path, Outer)
        assert message in str(exc.value) and str(path) in str(exc.value), str(exc.value)


def test_unknown_bundled_set_lists_the_bundled_ones():
    with pytest.raises(ParamError, match="bundled sets: .*gccr"):
        load_params("no-such-set", Outer)
