"""The live view: a simulated run served over the Foxglove WebSocket protocol.

A real `websockets` client speaks the protocol (subprotocol foxglove.sdk.v1): serverInfo,
advertise, subscribe, binary message frames (opcode 0x01, u32 subscription id, u64 log time,
payload). It subscribes to every advertised channel; the run's MCAP is the reference.
"""

import asyncio
import base64
import json
import struct
import threading
import time

import pytest

pytest.importorskip("foxglove")
websockets = pytest.importorskip("websockets")

from mcap.reader import make_reader  # noqa: E402
from mcap.records import Schema  # noqa: E402
from mcap_protobuf.decoder import DecoderFactory  # noqa: E402

from bench.live.server import LiveServer, parse_address  # noqa: E402
from bench.live.session import live_recorder_factory  # noqa: E402
from bench.running.runner import run_experiment  # noqa: E402

EXPERIMENT = "notched-shape"  # camera (protobuf), tension, drive: the cheapest run with every kind


class FoxgloveClient(threading.Thread):
    """Connects, subscribes to every advertised channel; `read=False`: then stops reading."""

    def __init__(self, port: int, read: bool = True):
        super().__init__(daemon=True)
        self.port, self.read = port, read
        self.channels: dict[int, dict] = {}
        self.messages: list[tuple[str, int, bytes]] = []
        self.server_info: dict | None = None
        self.statuses: list[str] = []
        self.subprotocol = None
        self.stop = threading.Event()
        self.error: BaseException | None = None

    def run(self):
        try:
            asyncio.run(self._main())
        except websockets.ConnectionClosed:  # the server stopped at the end of the run
            pass
        except BaseException as exc:  # reported by the test
            self.error = exc

    async def _main(self):
        url = f"ws://127.0.0.1:{self.port}"
        async with websockets.connect(url, subprotocols=["foxglove.sdk.v1"], max_size=None,
                                      close_timeout=0.5) as ws:
            self.subprotocol = ws.subprotocol
            subs: dict[int, int] = {}
            while not self.stop.is_set():
                try:
                    frame = await asyncio.wait_for(ws.recv(), 0.05)
                except TimeoutError:
                    continue
                if isinstance(frame, str):
                    msg = json.loads(frame)
                    if msg["op"] == "serverInfo":
                        self.server_info = msg
                    elif msg["op"] == "status" and not msg["message"].startswith("Unknown channel ID"):
                        self.statuses.append(msg["message"])
                    elif msg["op"] == "status":
                        # this client is a thread of the server's process: holding the GIL it can
                        # subscribe before the SDK has registered the channel it just advertised
                        cid = int(msg["message"].rsplit(":", 1)[1])
                        await asyncio.sleep(0.05)
                        sid = next(k for k, v in subs.items() if v == cid)
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                            {"id": sid, "channelId": cid}]}))
                    elif msg["op"] == "advertise":
                        new = []
                        for ch in msg["channels"]:
                            self.channels[ch["id"]] = ch
                            subs[len(subs) + 1] = ch["id"]
                            new.append({"id": len(subs), "channelId": ch["id"]})
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                    continue
                op, sub_id, t_ns = struct.unpack_from("<BIQ", frame)
                assert op == 0x01
                self.messages.append((self.channels[subs[sub_id]]["topic"], t_ns, bytes(frame[13:])))
                if not self.read:  # subscribed, one message seen: stop reading, keep the socket
                    while not self.stop.is_set():
                        await asyncio.sleep(0.05)


def _recorded(path):
    """topic -> (schema name, schema encoding, schema data, message encoding); (topic, t_ns, bytes)."""
    with open(path, "rb") as f:
        channels, messages = {}, []
        for schema, channel, message in make_reader(f).iter_messages():
            channels[channel.topic] = (schema.name, schema.encoding, schema.data, channel.message_encoding)
            messages.append((channel.topic, message.log_time, message.data))
    return channels, messages


def _scores(outcome):
    d = outcome.scores.as_dict()
    d.pop("generated_at", None)
    return d


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("live")
    plain = run_experiment(EXPERIMENT, sim=True, demo=True, out_dir=tmp / "plain", progress=False,
                           interactive=False, print_fn=lambda *a: None)
    server = LiveServer("127.0.0.1", 0)
    reader, stalled = FoxgloveClient(server.port), FoxgloveClient(server.port, read=False)
    reader.start()
    stalled.start()
    try:
        live = run_experiment(EXPERIMENT, sim=True, demo=True, out_dir=tmp / "live", progress=False,
                              interactive=False, print_fn=lambda *a: None,
                              recorder_factory=live_recorder_factory(server, wait_s=20, say=lambda s: None))
        server.drain()
        time.sleep(0.3)  # the last frames on the wire
    finally:
        stalled.stop.set()
        stalled.join(5)
        stats = server.close()
        reader.stop.set()
        reader.join(5)
    assert reader.error is None and stalled.error is None, (reader.error, stalled.error)
    return plain, live, reader, stalled, stats


def test_every_recorded_topic_is_advertised_with_its_recorded_schema(runs):
    plain, live, reader, stalled, stats = runs
    assert reader.subprotocol == "foxglove.sdk.v1" and reader.server_info["op"] == "serverInfo"
    recorded, _ = _recorded(live.log_path)
    advertised = {ch["topic"]: ch for ch in reader.channels.values()}
    assert {"/camera/image", "/camera/calibration", "/camera/markers", "/tension", "/events"} <= set(recorded)
    for topic, (name, enc, data, menc) in recorded.items():
        ch = advertised.get(topic)
        assert ch is not None, f"{topic} recorded but not advertised"
        assert (ch["schemaName"], ch["schemaEncoding"], ch["encoding"]) == (name, enc, menc), topic
        sent = base64.b64decode(ch["schema"]) if enc == "protobuf" else ch["schema"].encode()
        assert sent == data, topic


def test_live_messages_decode_and_agree_with_the_mcap(runs):
    plain, live, reader, stalled, stats = runs
    recorded, messages = _recorded(live.log_path)
    by_key: dict = {}
    for t, ns, data in messages:
        by_key.setdefault((t, ns), []).append(data)
    got = reader.messages
    assert len(got) > 0.9 * len(messages)  # a reading client on loopback gets (nearly) everything
    assert {t for t, _, _ in got} == set(recorded)
    decoders = {}
    for topic, t_ns, data in got:
        assert data in by_key[(topic, t_ns)], f"{topic} at {t_ns}: live payload differs from the MCAP"
        name, enc, sdata, menc = recorded[topic]
        if menc == "json":
            assert isinstance(json.loads(data), dict)
        else:
            dec = decoders.get(topic)
            if dec is None:
                schema = Schema(id=1, name=name, encoding=enc, data=sdata)
                dec = decoders[topic] = DecoderFactory().decoder_for("protobuf", schema)
            msg = dec(data)
            if name == "foxglove.CompressedImage":
                assert msg.format == "jpeg" and msg.data[:2] == b"\xff\xd8"
                assert msg.timestamp.seconds * 10**9 + msg.timestamp.nanos == t_ns  # the bench clock
            if name == "foxglove.CameraCalibration":
                assert (msg.width, msg.height) == (1280, 720) and len(msg.K) == 9 and msg.K[0] > 0


def test_scores_identical_with_and_without_live(runs):
    plain, live, reader, stalled, stats = runs
    assert _scores(plain) == _scores(live)
    _, a = _recorded(plain.log_path)
    _, b = _recorded(live.log_path)
    # the same seed writes the same messages, live or not (CAN frames compared frame by frame: the
    # recorder's wall-time flush may cut a 10 ms batch early on a loaded machine)
    assert [m for m in a if not m[0].startswith("/can/")] == [m for m in b if not m[0].startswith("/can/")]

    def frames(msgs):
        return [(t, f) for t, _, d in msgs if t.startswith("/can/") for f in json.loads(d)["frames"]]

    assert frames(a) == frames(b)


def test_a_client_that_stops_reading_does_not_stall_the_run(runs):
    plain, live, reader, stalled, stats = runs
    assert stalled.channels and len(stalled.messages) >= 1
    assert stats.offered == sum(1 for _ in _recorded(live.log_path)[1])
    assert stats.sent + stats.dropped == stats.offered
    assert "dropped" in stats.summary()


def test_a_full_live_queue_drops_and_counts_never_blocks():
    server = LiveServer("127.0.0.1", 0, queue_size=4, backlog=8)
    stalled = FoxgloveClient(server.port, read=False)
    stalled.start()
    try:
        server.advertise("/x", "bench.Message", "jsonschema", b"{}", "json")
        deadline = time.monotonic() + 10
        while not server.wait_for_subscriber(0.05) and time.monotonic() < deadline:
            pass
        big = json.dumps({"a": "x" * 200_000}).encode()
        t0 = time.perf_counter()
        for i in range(3000):
            server.write("/x", "bench.Message", "jsonschema", b"{}", "json", i, big)
            if i % 100 == 99:  # let the server thread hand some to the SDK
                time.sleep(0.01)
        elapsed = time.perf_counter() - t0 - 0.3
        server.drain()
        time.sleep(0.2)
    finally:
        t1 = time.perf_counter()
        stats = server.close()  # bounded, even with a client that never reads again
        closing = time.perf_counter() - t1
        stalled.stop.set()
        stalled.join(5)
    assert closing < 4.0
    assert elapsed < 2.0  # 3000 writes of 200 kB: the writer never waits for the client
    assert stats.offered == 3000 and stats.sent + stats.dropped == 3000
    assert stats.dropped > 0 and f"{stats.dropped} dropped" in stats.summary()
    assert stats.slow_clients, "the stalled client is reported"


def test_addresses_default_to_loopback_and_bad_ones_are_clear():
    from common.errors import ConfigError

    assert parse_address(None) == ("127.0.0.1", 8765) and parse_address("") == ("127.0.0.1", 8765)
    assert parse_address("0") == ("127.0.0.1", 0)
    assert parse_address("0.0.0.0:9000") == ("0.0.0.0", 9000)
    assert parse_address("[::1]:9001") == ("::1", 9001)
    for bad in ("host:abc", ":80", "127.0.0.1:70000", "[::1]9"):
        with pytest.raises(ConfigError, match="--live"):
            parse_address(bad)


def test_bench_view_streams_a_recorded_log_as_it_was_recorded(runs):
    from bench.live.view import view_log

    plain, live, reader, stalled, stats = runs
    recorded, messages = _recorded(plain.log_path)
    server = LiveServer("127.0.0.1", 0, queue_size=100_000, backlog=1_000_000)  # a lossless test viewer
    client = FoxgloveClient(server.port)
    client.start()
    try:
        n = view_log(plain.log_path, server, speed=0, wait_s=20, say=lambda s: None)
        deadline = time.monotonic() + 20
        while len(client.messages) < n and time.monotonic() < deadline:  # the client reads the rest
            time.sleep(0.05)
    finally:
        server.close()
        client.stop.set()
        client.join(5)
    assert n == len(messages)
    assert {ch["topic"]: ch["schemaName"] for ch in client.channels.values()} == {
        t: v[0] for t, v in recorded.items()}
    missing = sorted(set(messages) - set(client.messages))
    assert not missing, (len(missing), len(messages), [(t, ns) for t, ns, _ in missing][:3])
    assert sorted(client.messages) == sorted(messages)  # every message, same log time and bytes


def test_view_refuses_a_missing_or_empty_log_clearly(tmp_path):
    from bench.cli import main

    assert main(["view", str(tmp_path / "nope.mcap"), "--live=127.0.0.1:0", "--wait", "0"]) == 2
    (tmp_path / "bad.mcap").write_bytes(b"not an mcap")
    assert main(["view", str(tmp_path / "bad.mcap"), "--live=127.0.0.1:0", "--wait", "0"]) == 2


def test_a_run_log_carries_a_layout_of_only_its_own_topics(runs):
    """Issue 13: the shipped static layout promised /shape/model, /loadcells/tip, ... which no demo log
    has; each log now carries the layout of its own devices."""
    from bench.record import open_log
    from bench.record.layout import panel_topics

    plain, live, reader, stalled, stats = runs
    recorded, _ = _recorded(plain.log_path)
    layout = json.loads(open_log(plain.log_path).attachments["layout.json"])
    assert panel_topics(layout) <= set(recorded)
    assert "/camera/calibration" in panel_topics(layout)


def test_bench_run_live_on_port_0_prints_the_address_and_the_live_report(tmp_path, capsys):
    from bench.cli import main

    code = main(["run", EXPERIMENT, "--demo-params", "--out", str(tmp_path), "--no-progress",
                 "--live=127.0.0.1:0"])
    err = capsys.readouterr().err
    assert code in (0, 1)  # the verdict; not a user error
    assert "live view: ws://127.0.0.1:" in err and ":8765" not in err
    assert ("dropped" in err or "no viewer subscribed" in err) and "The recording is complete" in err
    assert (tmp_path / f"{EXPERIMENT}.mcap").is_file()


def test_live_without_the_sdk_says_how_to_install_it(monkeypatch, tmp_path, capsys):
    import sys

    from bench.cli import main

    monkeypatch.setitem(sys.modules, "foxglove", None)  # import foxglove -> ImportError
    assert main(["run", EXPERIMENT, "--demo-params", "--out", str(tmp_path), "--live"]) == 2
    err = capsys.readouterr().err
    assert "pip install 'continuum-bench[live]'" in err and "Traceback" not in err
    assert not (tmp_path / f"{EXPERIMENT}.mcap").exists()  # refused before anything ran
    assert main(["run", EXPERIMENT, "--out", str(tmp_path), "--live-rate", "1"]) == 2  # needs --live


def test_an_operator_prompt_is_live_before_the_operator_answers(monkeypatch, tmp_path):
    """On hardware the engine waits in input(); the prompt is on /events and a status banner by then."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
    from fakerig import FakeRig

    from bench.record import Recorder
    from bench.running.engine import Engine
    from bench.running.plan import Prompt

    server = LiveServer("127.0.0.1", 0)
    client = FoxgloveClient(server.port)
    client.start()
    seen_at_input = {}
    try:
        with Recorder(tmp_path / "p.mcap", flush_thread=False) as rec:
            rec.sinks.append(server)
            server.advertise("/events", "bench.Event", "jsonschema", b"{}", "json")
            assert server.wait_for_subscriber(10, settle_s=0.1)

            def operator(text):  # the operator reads the viewer while the terminal waits
                deadline = time.monotonic() + 10
                while not client.statuses and time.monotonic() < deadline:
                    time.sleep(0.02)
                seen_at_input["status"] = list(client.statuses)
                seen_at_input["events"] = [json.loads(d) for t, _, d in client.messages if t == "/events"]
                return ""

            monkeypatch.setattr("builtins.input", operator)
            rig = FakeRig(sim=False)
            def plan():
                yield Prompt("hang 0.1 N")

            Engine(rig, recorder=rec, progress=False, interactive=True).run(plan())
    finally:
        server.close()
        client.stop.set()
        client.join(5)
    assert any("hang 0.1 N" in s for s in seen_at_input["status"])
    assert any(e.get("kind") == "operator" and e.get("text") == "hang 0.1 N" for e in seen_at_input["events"])


def test_live_rate_paces_the_bench_clock_to_wall_time():
    from bench.live.session import Pacer

    pace = Pacer(10.0)  # 10x real time: 0.3 s of bench time take 0.03 s
    t0 = time.monotonic()
    for i in range(31):
        pace(1000.0 + i * 0.01)
    assert 0.025 <= time.monotonic() - t0 < 0.5
    with pytest.raises(ValueError):
        Pacer(0)
