"""A log rewritten by the official `mcap` writer — for tests that need a log another program wrote,
or one whose metadata says something else (`metadata`: name → new JSON value, or a function of the
old one)."""

from __future__ import annotations

import json

from mcap.reader import make_reader
from mcap.writer import Writer


def rewrite(src, dst, *, metadata=None, attachments: bool = False, **writer_kw) -> None:
    with open(src, "rb") as fi, open(dst, "wb") as fo:
        r = make_reader(fi)
        w = Writer(fo, **writer_kw)
        w.start("", "official")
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
            change = (metadata or {}).get(md.name)
            if change is not None:
                new = change(json.loads(meta["json"])) if callable(change) else change
                meta = {"json": json.dumps(new)}
            w.add_metadata(md.name, meta)
        if attachments:
            for a in r.iter_attachments():
                w.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
        w.finish()
