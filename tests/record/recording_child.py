"""A recording process for the crash tests (run as a script, never imported by pytest).

    python recording_child.py MODE PATH

It records wall-clock-stamped traffic (a real bench's clock) — CAN frames, samples
numbered 0, 1, 2, ... on /loadcells/lc0, a JPEG-like image now and then — and prints
`P <last sample index> <its t_s>` to stdout after every 20 samples, so the parent can
follow its progress through the pipe. MODE:

* `kill`  — run until killed (the parent sends SIGKILL);
* `stall` — 300 samples, then log time stops; `WAITED` 1.5 s later (the parent kills it);
* `full`  — the file size is limited (RLIMIT_FSIZE set by the parent): record until the
  write fails, print `ERROR <message>` from on_error and `DONE <rec.error>`, exit 0.
"""

import signal
import sys
import time

import can

from bench.record import Recorder
from drivers.clock import WallClock


def main() -> int:
    mode, path = sys.argv[1], sys.argv[2]
    clock = WallClock()
    stopped = []

    def on_error(err):
        print(f"ERROR {err}", flush=True)
        stopped.append("error")

    if mode == "full":
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    rec = Recorder(path, metadata={"experiment": {"name": "crash-test", "mode": mode}, "seed": 5},
                   attachments={"notes.txt": b"crash test"}, on_error=on_error)

    def loop():
        i = 0
        img = bytes(range(256)) * 40
        while not stopped:
            t = clock.now()
            for k in range(4):
                rec.write_can(can.Message(timestamp=t, arbitration_id=0x281 + k, is_extended_id=False,
                                          data=i.to_bytes(8, "little")), "can0", "rx")
            rec.write("/loadcells/lc0", {"t_s": t, "i": i, "force_n": i * 0.001}, t)
            if i % 50 == 0:
                rec.write_image("/camera/image", t, img, "jpeg")
            if i % 20 == 19:
                print(f"P {i} {t!r}", flush=True)
            i += 1
            time.sleep(0.0005)

    if mode == "stall":  # log time stops advancing: the flush thread must still write it all
        for i in range(300):
            t = clock.now()
            rec.write_can(can.Message(timestamp=t, arbitration_id=0x281, is_extended_id=False,
                                      data=i.to_bytes(8, "little")), "can0", "rx")
            rec.write("/loadcells/lc0", {"t_s": t, "i": i}, t)
        print(f"STALLED {i} {t!r}", flush=True)
        time.sleep(1.5)
        print("WAITED", flush=True)
        time.sleep(60)
        return 0
    loop()
    rec.close()
    print(f"DONE {rec.error}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
