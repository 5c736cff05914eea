"""What a replay reports can be trusted: a log whose recorded parameters are impossible (a mass below
zero) is an error naming the parameter, not NaN scores and a fail; a verdict's headline says what
made it marginal or fail."""

from __future__ import annotations

import json

from mcap.reader import make_reader
from mcap.writer import Writer

from bench.analysis.replaying import summary_table, verdict_cause
from bench.cli import main
from bench.running.runner import run_experiment

SHORT = {"lengths_m": [0.3], "settle_s": 0.2, "frames": 1, "sam": False}


def with_params(src, dst, **params):
    """`src` rewritten with its experiment metadata's parameters changed (the official mcap writer)."""
    with open(src, "rb") as fi, open(dst, "wb") as fo:
        r = make_reader(fi)
        w = Writer(fo)
        w.start("", "edited")
        sids, cids = {}, {}
        for schema, channel, msg in r.iter_messages(log_time_order=False):
            if channel.id not in cids:
                if schema is not None and schema.id not in sids:
                    sids[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
                cids[channel.id] = w.register_channel(channel.topic, channel.message_encoding,
                                                      sids.get(channel.schema_id, 0), channel.metadata)
            w.add_message(cids[channel.id], msg.log_time, msg.data, msg.publish_time, msg.sequence)
        for md in r.iter_metadata():
            meta = md.metadata
            if md.name == "experiment":
                exp = json.loads(meta["json"])
                exp["params"].update(params)
                meta = {"json": json.dumps(exp)}
            w.add_metadata(md.name, meta)
        for a in r.iter_attachments():
            w.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
        w.finish()


def test_a_log_recording_a_negative_mass_is_an_error_naming_it(tmp_path, capsys):
    o = run_experiment("shape-vs-length", sim=True, seed=3, out_dir=tmp_path / "run", overrides=SHORT,
                       progress=False)
    bad = tmp_path / "bad.mcap"
    with_params(o.log_path, bad, guided_end_mass_kg=-0.007)
    out = tmp_path / "rp"
    assert main(["replay", str(bad), "--out", str(out), "--jobs", "1"]) == 2
    err = capsys.readouterr().err
    assert "guided_end_mass_kg" in err and "-0.007" in err and "nan" not in err.lower(), err
    assert not out.exists()
    good = tmp_path / "good.mcap"            # the same rewrite with the recorded value: scored
    with_params(o.log_path, good)
    assert main(["replay", str(good), "--out", str(out), "--jobs", "1"]) in (0, 1)


def _sam_scores(ee_nosam: float) -> dict:
    def m(name, value, verdict, hi=None):
        lim = None if hi is None else {"lo": None, "hi": hi, "marginal_lo": None, "marginal_hi": 5.0,
                                       "text": f"≤ {hi:g} % (marginal ≤ 5 %)"}
        return {"name": name, "value": value, "unit": "%" if hi else "mm", "verdict": verdict,
                "limit": lim, "basis": "model" if hi else None}
    ms = [m("CD_p", 81.4, "info"), m("CD_e", 68.8, "pass", 100.0), m("AE_L@0.75m_sam", 0.66, "pass", 3.0),
          m("AE_L@0.75m_nosam", 0.93, "pass", 3.0),
          m("EE_L@0.75m_nosam", ee_nosam, "marginal" if ee_nosam > 3 else "pass", 3.0)]
    verdict = "marginal" if ee_nosam > 3 else "pass"
    return {"experiment": "sam-effect", "verdict": verdict, "measurements": ms}


def test_a_verdict_headline_shows_its_cause():
    s = _sam_scores(3.0146)
    row = summary_table([{"scores": s}]).splitlines()[-1]
    assert "**marginal**" in row and "marginal: EE_L@0.75m_nosam=3.015 % (limit ≤ 3 %)" in row, row
    assert verdict_cause(_sam_scores(2.0)) == ""                   # a pass needs no cause
    from bench.analysis.calibrate import verdicts_table

    table = verdicts_table([{"name": "sam-effect", "scores": s}],
                           [{"name": "sam-effect", "scores": _sam_scores(3.028)}], {"sets": {}})
    assert "marginal: EE_L@0.75m_nosam=3.015 % (limit ≤ 3 %)" in table, table
