"""`bench import FILE.asc|.blf -o LOG.mcap`: a python-can log as a bench MCAP log."""

from __future__ import annotations

from pathlib import Path

import can

from bench.errors import RecordingError
from bench.record.canlog import bus_name
from bench.record.recorder import Recorder

FORMATS = {".asc", ".blf", ".csv", ".log", ".trc"}


def register(sub) -> None:
    p = sub.add_parser("import", help="convert a python-can log (.asc, .blf, ...) into a bench MCAP log",
                       description="Read a CAN log with python-can (ASC with absolute timestamps, BLF, CSV, "
                                   "candump .log, TRC) and write its frames to a bench MCAP log "
                                   "(/can/<bus>/rx|tx). Channel n becomes bus 'can<n>'.")
    p.add_argument("file", help="the CAN log to import")
    p.add_argument("-o", "--output", required=True, help="the .mcap log to write")
    p.set_defaults(func=run)


def read_can_log(path: Path):
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise RecordingError(f"import: {path}: unsupported format {suffix!r} (use one of {sorted(FORMATS)})")
    if not path.is_file():
        raise RecordingError(f"import: {path}: no such file")
    if suffix == ".asc":
        # python-can's default is relative timestamps; the bench wants the absolute ones
        return can.ASCReader(str(path), relative_timestamp=False)
    return can.LogReader(str(path))


def run(args) -> int:
    src, dst = Path(args.file), Path(args.output)
    if dst.suffix != ".mcap":
        raise RecordingError(f"import: the output {dst} must end in .mcap")
    n = 0
    try:
        reader = read_can_log(src)
    except RecordingError:
        raise
    except Exception as exc:  # python-can's parsers raise many types on a foreign file
        raise RecordingError(f"import: {src} is not a readable {src.suffix} log ({type(exc).__name__}: "
                             f"{exc})") from exc
    rec = Recorder(dst, metadata={"import": {"source": src.name, "format": src.suffix.lower()}},
                   flush_thread=False)
    try:
        for msg in reader:
            rec.write_can(msg, bus_name(msg.channel), "rx" if msg.is_rx else "tx")
            n += 1
    except Exception as exc:  # noqa: BLE001 - any parse failure of the user's file
        raise RecordingError(f"import: {src} is not a readable {src.suffix} log "
                             f"(after {n} frames: {type(exc).__name__}: {exc})") from exc
    finally:
        reader.stop()
        rec.close()
    if rec.error:
        raise rec.error
    print(f"imported {n} frames from {src} into {dst}")
    return 0
