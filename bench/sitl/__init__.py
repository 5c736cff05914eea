"""The served simulated bench (software in the loop, docs/sitl.md): `bench sim serve`.

`served.ServedBench` runs the simulated bench of a config (drivers/sim) in real time behind the
config's own transports — `bridge` (CAN: the emulators' virtual channel ↔ an inter-process
python-can interface), `camera_stream` (MJPEG over HTTP), the MAVLink IMU emulator on UDP — and
answers operator steps and fault injection on `control` (loopback only). It lives in bench/
because it composes drivers/sim on real transports (only bench/ composes a backend).
"""
