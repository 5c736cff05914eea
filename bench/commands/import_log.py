"""`bench import FILE.asc|.blf|... -o LOG.mcap`: a python-can log as a bench MCAP log."""

from __future__ import annotations

import gzip
from pathlib import Path

import can

from bench.record.canlog import bus_name
from bench.record.outputs import add_force_arg, check_output_file
from bench.record.recorder import Recorder
from common.errors import RecordingError
from common.files import atomic_write

FORMATS = {".asc", ".blf", ".csv", ".log", ".trc"}
#: python-can's compressed log formats (`can.LogReader` reads FILE.<format>.gz)
COMPRESSED = {".gz"}
_READERS = {".asc": can.ASCReader, ".blf": can.BLFReader, ".csv": can.CSVReader,
            ".log": can.CanutilsLogReader,
            ".trc": can.TRCReader}


def register(sub) -> None:
    p = sub.add_parser("import", help="convert a python-can log (.asc, .blf, ...) into a bench MCAP log",
                       description="Read a CAN log with python-can (ASC with absolute timestamps, BLF, CSV, "
                                   "candump .log, TRC; each also gzip-compressed, e.g. FILE.asc.gz) and "
                                   "write "
                                   "its frames to a bench MCAP log (/can/<bus>/rx|tx). Channel n becomes bus "
                                   "'can<n>'. The output is written to a temporary file and renamed when "
                                   "complete: a failed import leaves an existing OUTPUT untouched, and an "
                                   "existing OUTPUT is refused unless --force.")
    p.add_argument("file", help="the CAN log to import")
    p.add_argument("-o", "--output", required=True, help="the .mcap log to write")
    add_force_arg(p)
    p.set_defaults(func=run)


def log_format(path: Path) -> tuple[str, str | None]:
    """(format suffix, compression suffix or None) of a CAN log's file name."""
    suffix = path.suffix.lower()
    if suffix in COMPRESSED:
        return Path(path.stem).suffix.lower(), suffix
    return suffix, None


def read_can_log(path: Path):
    suffix, compression = log_format(path)
    if suffix not in FORMATS:
        allowed = sorted(FORMATS) + [f + c for f in sorted(FORMATS) for c in sorted(COMPRESSED)][:2] + ["..."]
        raise RecordingError(f"import: {path}: unsupported format {''.join(path.suffixes[-2:])!r} "
                             f"(use one of {', '.join(allowed)})")
    if not path.is_file():
        raise RecordingError(f"import: {path}: no such file")
    # python-can's ASC default is relative timestamps; the bench wants the absolute ones
    kwargs = {"relative_timestamp": False} if suffix == ".asc" else {}
    source: object = str(path)
    if compression == ".gz":
        source = gzip.open(path, "rb" if suffix == ".blf" else "rt")
    return _READERS[suffix](source, **kwargs)


def run(args) -> int:
    src, dst = Path(args.file), Path(args.output)
    if dst.suffix != ".mcap":
        raise RecordingError(f"import: the output {dst} must end in .mcap")
    check_output_file(dst, "import output", force=args.force)
    n = 0
    try:
        reader = read_can_log(src)
    except RecordingError:
        raise
    except Exception as exc:  # noqa: BLE001 - python-can's parsers raise many types on a foreign file
        raise RecordingError(f"import: {src} is not a readable {src.suffix} log ({type(exc).__name__}: "
                             f"{exc})") from exc
    with atomic_write(dst) as tmp:
        fmt = "".join(s for s in log_format(src) if s)
        rec = Recorder(tmp, metadata={"import": {"source": src.name, "format": fmt}}, flush_thread=False)
        try:
            for msg in reader:
                rec.write_can(msg, bus_name(msg.channel), "rx" if msg.is_rx else "tx")
                n += 1
        except Exception as exc:  # noqa: BLE001 - any parse failure of the user's file
            raise RecordingError(f"import: {src} is not a readable {src.suffix} log "
                                 f"(after {n} frames: {type(exc).__name__}: {exc}); {dst} was not "
                                 "written") from exc
        finally:
            reader.stop()
            rec.close()
        if rec.error:
            raise rec.error
        if n == 0:
            raise RecordingError(f"import: {src} holds no CAN frames; {dst} was not written")
    print(f"imported {n} frames from {src} into {dst}")
    return 0
