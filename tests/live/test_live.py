"""The live view: a simulated run served over the Foxglove WebSocket protocol.

A real `websockets` client speaks the protocol (subprotocol foxglove.sdk.v1, or exactly the stock
client's handshake: only foxglove.websocket.v1): serverInfo, advertise, subscribe, binary message
frames (opcode 0x01, u32 subscription id, u64 log time, payload). It subscribes to every advertised
channel; the run's MCAP is the reference. The stock npm client (`@foxglove/ws-protocol`
FoxgloveClient, tests/live/node, installed by `make test` from its lockfile) watches the same run.
"""

import asyncio
import base64
import hashlib
import json
import shutil
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

pytest.importorskip("foxglove")
websockets = pytest.importorskip("websockets")

from mcap.reader import make_reader  # noqa: E402
from mcap.records import Schema  # noqa: E402
from mcap_protobuf.decoder import DecoderFactory  # noqa: E402

from bench.live.server import LiveServer, parse_address  # noqa: E402
from bench.live.session import live_recorder_factory  # noqa: E402
from bench.running.runner import run_experiment  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from stock_readers import assert_stock_reads  # noqa: E402

EXPERIMENT = "notched-shape"  # camera (protobuf), tension, drive: the cheapest run with every kind
NODE_CLIENT = Path(__file__).resolve().parent / "node"


class FoxgloveClient(threading.Thread):
    """Connects, subscribes to every advertised channel; `read=False`: then stops reading."""

    def __init__(self, port: int, read: bool = True, subprotocol: str = "foxglove.sdk.v1"):
        super().__init__(daemon=True)
        self.port, self.read, self.offer = port, read, subprotocol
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
        async with websockets.connect(url, subprotocols=[self.offer], max_size=None,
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


def stock_client(url: str, limit_s: float = 900) -> subprocess.Popen | None:
    """The stock npm FoxgloveClient watching `url` (None when Node is not installed); it reports when
    the server closes, or after `limit_s` (long: a loaded machine makes a live run slow)."""
    node = shutil.which("node")
    if node is None:
        return None
    if not (NODE_CLIENT / "node_modules" / "@foxglove" / "ws-protocol").is_dir():
        pytest.fail("the stock Foxglove client is not installed: run `make test` (or "
                    "`npm ci --prefix tests/live/node`)")
    return subprocess.Popen([node, str(NODE_CLIENT / "client.mjs"), url, str(limit_s)], cwd=NODE_CLIENT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def stock_result(proc: subprocess.Popen, timeout_s: float = 30) -> dict:
    try:
        out, err = proc.communicate(timeout=timeout_s)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
    assert out, f"the stock client printed nothing (stderr: {err[-2000:]})"
    return json.loads(out)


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
    legacy = FoxgloveClient(server.port, subprotocol="foxglove.websocket.v1")
    node = stock_client(server.url)
    for client in (reader, stalled, legacy):
        client.start()
    try:
        if node is not None:  # subscribed before the run starts (it reports on stderr)
            assert node.stderr is not None
            line = node.stderr.readline()
            assert line.startswith("open foxglove.websocket.v1"), line + node.stderr.read(2000)
        live = run_experiment(EXPERIMENT, sim=True, demo=True, out_dir=tmp / "live", progress=False,
                              interactive=False, print_fn=lambda *a: None,
                              recorder_factory=live_recorder_factory(server, wait_s=20, say=lambda s: None))
        server.drain()
        time.sleep(0.3)  # the last frames on the wire
    finally:
        stalled.stop.set()
        stalled.join(5)
        stats = server.close()
        for client in (reader, legacy):
            client.stop.set()
            client.join(5)
        stock = stock_result(node) if node is not None else None
    assert reader.error is None and stalled.error is None, (reader.error, stalled.error)
    assert legacy.error is None, legacy.error
    return Runs(plain, live, reader, stalled, stats, legacy, stock)


class Runs(tuple):
    """(plain, live, reader, stalled, stats) as before, plus the legacy and the stock clients."""

    def __new__(cls, plain, live, reader, stalled, stats, legacy, stock):
        self = super().__new__(cls, (plain, live, reader, stalled, stats))
        self.legacy, self.stock = legacy, stock
        return self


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
    # the same seed writes the same messages, live or not (CAN frames compared frame by frame, per
    # topic: the recorder's wall-time flush may cut a 10 ms batch early on a loaded machine, which also
    # changes how the rx and tx batches interleave in the file)
    assert [m for m in a if not m[0].startswith("/can/")] == [m for m in b if not m[0].startswith("/can/")]

    def frames(msgs):
        out = [(t, f) for t, _, d in msgs if t.startswith("/can/") for f in json.loads(d)["frames"]]
        return sorted(out, key=lambda tf: tf[0])  # stable: each topic's frames in their order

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
    # every message the server dropped for it is counted: it subscribed before the first was written
    (c,) = stats.clients
    assert c.expected == stats.sent and c.delivered + c.lost == stats.sent and c.lost > 0
    assert f"{c.lost} lost" in stats.summary()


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
    server = LiveServer("127.0.0.1", 0)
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

    code = main(["run", EXPERIMENT, "--sim", "--demo-params", "--out", str(tmp_path), "--no-progress",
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
    assert main(["run", EXPERIMENT, "--sim", "--demo-params", "--out", str(tmp_path), "--live"]) == 2
    err = capsys.readouterr().err
    assert "pip install 'continuum-bench[live]'" in err and "Traceback" not in err
    assert not (tmp_path / f"{EXPERIMENT}.mcap").exists()  # refused before anything ran
    assert main(["run", EXPERIMENT, "--sim", "--out", str(tmp_path), "--live-rate", "1"]) == 2  # needs --live


def test_an_operator_prompt_is_live_before_the_operator_answers(monkeypatch, tmp_path):
    """On hardware the engine waits in input(); the prompt is on /events and a status banner by then."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
    from fakerig import FakeRig

    from bench.record import Recorder
    from bench.running.engine import Engine
    from bench.running.events import record_rig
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

            record_rig(rig, rec)
            Engine(rig, progress=False, interactive=True).run(plan())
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
        pace.pace(1000.0 + i * 0.01)
    assert 0.025 <= time.monotonic() - t0 < 0.5
    with pytest.raises(ValueError):
        Pacer(0)


def _sha1s(messages):
    return [(t, str(ns), hashlib.sha1(d).hexdigest()) for t, ns, d in messages]


def test_the_stock_foxglove_client_watches_a_live_run(runs):
    """@foxglove/ws-protocol's FoxgloveClient offers only foxglove.websocket.v1 (HTTP 400 from the SDK
    alone): it is served the same channels and bytes as the MCAP, and what it missed is counted."""
    if runs.stock is None:
        pytest.skip("node is not installed (the Python client with its exact handshake is tested below)")
    stock, stats = runs.stock, runs[4]
    assert stock["errors"] == [] and stock["subprotocol"] == "foxglove.websocket.v1", stock["errors"]
    assert stock["serverInfo"]["op"] == "serverInfo"
    recorded, messages = _recorded(runs[1].log_path)
    assert {ch["topic"] for ch in stock["channels"]} >= set(recorded)
    got = [tuple(m) for m in stock["messages"]]
    want = _sha1s(messages)
    assert set(got) <= set(want), "a payload the MCAP does not hold"
    mine = [c for c in stats.clients if c.subprotocol == "foxglove.websocket.v1" and c.delivered == len(got)]
    assert mine, [(c.peer, c.subprotocol, c.delivered) for c in stats.clients]
    assert len(want) - len(got) == mine[0].lost  # every message it missed is counted
    assert stats.unadvertised == 0


def test_a_client_speaking_exactly_the_stock_handshake_is_served(runs):
    """Offered only foxglove.websocket.v1 (as the stock client and older Lichtblick do), the server answers
    with that subprotocol and the same data as to a foxglove.sdk.v1 client."""
    legacy, reader, stats = runs.legacy, runs[2], runs[4]
    assert legacy.subprotocol == "foxglove.websocket.v1" and legacy.server_info["op"] == "serverInfo"
    assert {ch["topic"]: ch for ch in legacy.channels.values()} == {
        ch["topic"]: ch for ch in reader.channels.values()}
    _, messages = _recorded(runs[1].log_path)
    assert set(legacy.messages) <= set(messages)
    clients = {c.subprotocol: c for c in stats.clients}
    assert set(clients) >= {"foxglove.sdk.v1", "foxglove.websocket.v1"}
    for client in (legacy, reader):
        c = next(c for c in stats.clients if c.delivered == len(client.messages))
        assert len(messages) - len(client.messages) == c.lost


def test_the_first_capture_of_a_live_run_reaches_the_viewer(runs):
    """Every topic the run writes is advertised before it starts: the first /capture message is served
    to a client that subscribed on advertise (it was lost in every live run), and nothing is lost
    uncounted."""
    plain, live, reader, stalled, stats = runs
    _, messages = _recorded(live.log_path)
    captures = [m for m in messages if m[0] == "/capture"]
    assert captures
    first = captures[0]
    assert stats.unadvertised == 0 and "/capture" in {ch["topic"] for ch in reader.channels.values()}
    c = next(c for c in stats.clients if c.delivered == len(reader.messages))
    assert first in reader.messages or c.lost > 0
    assert c.lost == len(messages) - len(reader.messages)


def test_a_message_of_a_topic_not_advertised_before_is_counted_lost():
    server = LiveServer("127.0.0.1", 0)
    client = FoxgloveClient(server.port)
    client.start()
    try:
        server.advertise("/a", "bench.Message", "jsonschema", b"{}", "json")
        assert server.wait_for_subscriber(10, settle_s=0.1)
        server.write("/a", "bench.Message", "jsonschema", b"{}", "json", 1, b'{"a":1}')
        server.write("/late", "bench.Message", "jsonschema", b"{}", "json", 2, b'{"late":1}')
        server.drain()
    finally:
        stats = server.close()
        client.stop.set()
        client.join(5)
    assert stats.unadvertised == 1 and stats.unadvertised_topics == ["/late"]
    assert "1 lost to the viewers" in stats.summary() and "/late" in stats.summary()
    assert stats.lost >= 1


def _write_log(path, n_small: int, every: int, image_bytes: int) -> None:
    """A log of small messages on three topics and one large "image" every `every` of them."""
    from mcap.writer import Writer

    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("bench.Message", "jsonschema", b"{}")
        small = [w.register_channel(f"/small/{i}", "json", sid) for i in range(3)]
        image = w.register_channel("/camera/image", "json", sid)
        pad = "x" * image_bytes
        for i in range(n_small):
            t = 1_000_000 * i
            w.add_message(small[i % 3], log_time=t, publish_time=t, data=json.dumps({"i": i}).encode())
            if i % every == 0:
                data = json.dumps({"i": i, "pad": pad}).encode()
                w.add_message(image, log_time=t, publish_time=t, data=data)
        w.finish()


def test_bench_view_unpaced_gives_a_reading_client_every_message(tmp_path):
    """`bench view LOG --speed 0` with the default server (live queue 4096, client backlog 1024): the
    stream waits for its slowest reading client, which gets every message (a third of this log, a
    quarter of a demo hysteresis log, was lost: the server dropped the client's oldest messages)."""
    from bench.live.view import view_log

    path = tmp_path / "camera.mcap"
    _write_log(path, 12_000, 50, 40_000)
    _, messages = _recorded(path)
    server = LiveServer("127.0.0.1", 0)
    reader = FoxgloveClient(server.port)
    reader.start()
    try:
        n = view_log(path, server, speed=0, wait_s=20, say=lambda s: None)
    finally:
        stats = server.close(stop_timeout_s=10)  # the client reads to the end, then the connection closes
        reader.join(10)
        reader.stop.set()
    assert n == len(messages)
    assert sorted(reader.messages) == sorted(messages)  # every message, same log time and bytes
    (c,) = stats.clients
    assert c.lost == 0 and c.delivered == c.expected == n


def test_bench_view_unpaced_stops_waiting_for_a_client_that_stopped_reading(tmp_path):
    """A client that stops reading is waited for `stall_s`, then no longer: the stream ends in bounded
    time, the reading client still gets every message and the stalled one's losses are reported."""
    from bench.live.view import view_log

    path = tmp_path / "big.mcap"
    _write_log(path, 750, 1, 60_000)  # 45 MB: more than the sockets hold for a client that never reads
    _, messages = _recorded(path)
    server = LiveServer("127.0.0.1", 0, backlog=64)
    reader, stalled = FoxgloveClient(server.port), FoxgloveClient(server.port, read=False)
    reader.start()
    stalled.start()
    try:
        t0 = time.monotonic()
        n = view_log(path, server, speed=0, wait_s=20, stall_s=1.0, say=lambda s: None)
        elapsed = time.monotonic() - t0
    finally:
        stats = server.close(stop_timeout_s=3)  # the stalled client never answers the closing handshake
        reader.join(10)
        for client in (reader, stalled):
            client.stop.set()
            client.join(5)
    assert n == len(messages) == 1500 and sorted(reader.messages) == sorted(messages) and elapsed < 30
    slow = next(c for c in stats.clients if c.stalled)
    assert slow.lost > 0 and slow.delivered + slow.lost == slow.expected
    assert f"{slow.lost} lost" in stats.summary()


def test_the_runs_log_reads_in_the_stock_mcap_stack(runs):
    """The log Foxglove/Lichtblick open: @mcap/core reads it indexed and streamed (CRCs checked) as the
    official Python reader does, byte for byte per topic; every protobuf message decodes with the
    schema as @mcap/support loads it, every JSON message is valid against its channel's jsonschema."""
    stock = assert_stock_reads(runs[1].log_path)
    assert {"/camera/image", "/camera/calibration", "/camera/annotations", "/tension"} <= set(stock["topics"])
    assert stock["topics"]["/camera/image"]["messageEncoding"] == "protobuf"
    assert {"bench.dbc", "layout.json"} <= set(stock["attachments"])
