"""The served bench on CANopen: CiA 402 drives and CiA 301/404 amplifiers as emulated nodes in
`bench sim serve`, the `canopen` package's SDO client, NMT and PDOs on the host's hardware path,
python-can udp_multicast between the two processes."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from bench.record import open_log

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "live"))
from sitl_helpers import SITL_CANOPEN, Served, bench_cmd, sitl_config  # noqa: E402
from stock_readers import assert_stock_reads  # noqa: E402

pytestmark = pytest.mark.timeout(600)  # real time


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    s = Served(sitl_config(tmp_path_factory.mktemp("sitl-canopen"), SITL_CANOPEN))
    yield s
    assert s.stop() == 143, "\n".join(s.lines[-20:])


def test_spring_calibration_on_cia402_drives_across_processes(served, tmp_path):
    run = bench_cmd("run", "spring-calibration", "--config", str(served.config), "--out", str(tmp_path),
                    "--no-progress", "--param", "points=3", "--param", "extension_max_mm=20",
                    "--param", "speed_mm_s=10", "--param", "settle_s=0.2", "--param", "capture_s=0.2")
    assert run.returncode == 0, run.stdout + run.stderr
    scores = json.loads((tmp_path / "spring-calibration.scores.json").read_text())
    assert scores["verdict"] == "pass"
    log = open_log(tmp_path / "spring-calibration.mcap")
    try:
        rx = [fr["id"] for m in log.messages("/can/can0/rx") for fr in m.data["frames"]]
        tx = [fr["id"] for m in log.messages("/can/can0/tx") for fr in m.data["frames"]]
    finally:
        log.close()
    node = 8  # the spring drive
    assert 0x180 + node in rx or 0x280 + node in rx       # its TPDOs (statusword, position)
    assert 0x700 + node in rx                             # its CiA 301 heartbeat
    assert any(0x200 <= fid < 0x580 for fid in tx)        # the host's RPDOs / commands
    # the host's start-up configuration (NMT, SDO writes and reads) reached the emulated nodes
    assert served.request("status")["frames_from_host"] > 100
    # and the log opens in the stock MCAP stack (the TypeScript reader Foxglove/Lichtblick use)
    assert_stock_reads(tmp_path / "spring-calibration.mcap")
