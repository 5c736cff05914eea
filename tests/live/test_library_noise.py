"""Issue 13: library noise does not reach the user; SocketCAN errors say what to do."""

import subprocess
import sys

import can
import pytest

from common.errors import ConfigError
from drivers.can_link import open_bus
from drivers.config import BusConfig


@pytest.mark.parametrize("errno, hint", [(97, "modprobe can can_raw"), (19, "ip link set can7 up")])
def test_socketcan_errors_get_a_hint(monkeypatch, errno, hint):
    def refuse(**kw):
        raise OSError(errno, "Address family not supported by protocol" if errno == 97 else "No such device")

    monkeypatch.setattr(can, "Bus", refuse)
    with pytest.raises(ConfigError) as e:
        open_bus(BusConfig("can0", "socketcan", "can7", 500000))
    assert hint in str(e.value) and "[buses.can0]" in str(e.value)


def test_other_interfaces_keep_the_plain_message(monkeypatch):
    def refuse(**kw):
        raise OSError(97, "Address family not supported by protocol")

    monkeypatch.setattr(can, "Bus", refuse)
    with pytest.raises(ConfigError) as e:
        open_bus(BusConfig("can0", "pcan", "PCAN_USBBUS1"))
    assert "modprobe" not in str(e.value)


def test_pcan_and_kvaser_import_notices_stay_quiet():
    code = "import drivers.can_link, can.interfaces.pcan, can.interfaces.kvaser"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "uptime library" not in r.stderr and "canlib is unavailable" not in r.stderr, r.stderr
