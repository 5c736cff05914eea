"""`bench vision`: calibrate the camera and the bending plane; measure markers in mm.

    bench vision calibrate --board checkerboard:COLSxROWS:SQUARE_MM [--plane PLANE_IMAGE] -o CAL.json IMAGE...
    bench vision calibrate --board charuco:COLSxROWS:SQUARE_MM:MARKER_MM:DICT ...
    bench vision measure --calibration CAL.json [--plane-offset-mm D] [--markers red | hue:H1-H2 | aruco:DICT]
          [--base-mm X,Y] [--overlay DIR] [--json] IMAGE_OR_VIDEO...
    bench vision measure --calibration-from-log ... LOG.mcap...

An input ending in .mcap is a bench log: its /camera/image frames are tracked in log-time
order exactly as a video's (t_s = log time, s).  --calibration-from-log uses each log's own
calibration (attachment calibration.json, else the 'calibration' metadata record); for a
log, --plane-offset-mm and --base-mm default to the log's experiment marker_offset_mm and
rig camera frame base_mm when it records them (said on stderr).  A truncated log is
measured as far as it is recoverable (said on stderr; non-zero exit only if no frame was).

Bad input (unreadable image, wrong size, no board, no markers) -> a clear message, a
non-zero exit and nothing written (CAL.json and overlays are written only on success).

``--json``: {"images": [{"file", "markers": [{"x_mm", "y_mm", "u_px", "v_px"}, ...],
"rejected"}, ...]}, markers ordered from the base.  Video frames add "frame", "t_s" and
"flags" (quality: "missing:IDS", "full_detection", "unassigned_blobs:N", with --new-tracks
"new:IDS"), and list every
tracked marker in identity order with "id" and "missing" (coordinates null when missing).
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

from bench.analysis.vision_log import is_log
from vision.video import VIDEO_EXTENSIONS


def register(sub) -> None:
    p = sub.add_parser("vision", help="calibrate the camera and measure marker points in mm",
                       description="Camera/plane calibration and marker measurement in the bending plane "
                                   "(replaces Kinovea / Vision Master clicking).")
    vs = p.add_subparsers(dest="vision_command", metavar="ACTION")
    c = vs.add_parser("calibrate", help="calibrate intrinsics and the measurement plane from board views",
                      description="Calibrate the camera (OpenCV 5-coefficient model) from views of a "
                                  "checkerboard or ChArUco board, and the measurement plane from one view of "
                                  "the board lying in the bending plane (--plane; default the first IMAGE). "
                                  "COLSxROWS counts inner corners.")
    c.add_argument("--board",
                   help="checkerboard:COLSxROWS:SQUARE_MM or charuco:COLSxROWS:SQUARE_MM:MARKER_MM:DICT")
    c.add_argument("--plane", metavar="PLANE_IMAGE", help="view of the board lying in the bending plane")
    c.add_argument("-o", "--output", metavar="CAL.json", help="calibration file to write")
    c.add_argument("--export", nargs=2, metavar=("opencv|ros", "FILE"),
                   help="also write the calibration as OpenCV FileStorage YAML or ROS camera_info YAML")
    c.add_argument("--import", dest="import_file", metavar="FILE",
                   help="take the calibration from FILE (bench JSON, OpenCV or ROS YAML) instead of board "
                        "views; a file without the bench's plane needs --plane IMAGE and --board")
    c.add_argument("--skip-bad-views", action="store_true",
                   help="skip unreadable images and views without the board (each named in a warning) "
                        "instead of stopping")
    c.add_argument("images", nargs="*", metavar="IMAGE",
                   help="board views (10-20, tilted, covering the image)")
    c.set_defaults(func=run_calibrate)
    m = vs.add_parser("measure",
                      help="measure marker points (mm, ordered from the base) in images, videos or logs",
                      description="Detect marker dots (or ArUco markers) with sub-pixel centres, intersect "
                                  "their rays with the plane at --plane-offset-mm toward the camera and "
                                  "order them from the base. Videos and bench logs (*.mcap, topic "
                                  "/camera/image): markers tracked with identity, one entry per frame.")
    cal = m.add_mutually_exclusive_group(required=True)
    cal.add_argument("--calibration", metavar="CAL.json", help="calibration file (bench vision calibrate)")
    cal.add_argument("--calibration-from-log", action="store_true",
                     help="use each log's recorded calibration (every input must be a .mcap log)")
    m.add_argument("--plane-offset-mm", type=float, default=None, metavar="D",
                   help="marker plane offset toward the camera (markers on the surface: the robot radius); "
                        "default 0, for a log the experiment's marker_offset_mm if recorded")
    m.add_argument("--markers", default="red", metavar="SPEC", help="red | hue:H1-H2 (degrees) | aruco:DICT")
    m.add_argument("--base-mm", metavar="X,Y",
                   help="robot base in plane mm (default: the plane origin; for a log the rig's base_mm)")
    m.add_argument("--new-tracks", action="store_true",
                   help="videos and logs: a marker appearing after the first frame gets the next id "
                        "(flag new:IDS; every frame detected in full) instead of counting as an "
                        "unassigned blob")
    m.add_argument("--overlay", metavar="DIR", help="write annotated overlay images to DIR")
    m.add_argument("--json", action="store_true", help="print one JSON document to stdout")
    m.add_argument("inputs", nargs="+", metavar="IMAGE_VIDEO_OR_LOG")
    m.set_defaults(func=run_measure)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def _tty(stream) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False


def _quiet_libraries() -> None:
    """Keep OpenCV's `[ WARN:0@...]` lines and ffmpeg's demuxer messages ("moov atom not found")
    out of the terminal: the bench reports unreadable files itself, naming them."""
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")  # AV_LOG_QUIET, read when ffmpeg is first used
    os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")
    import cv2

    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)


# ---- calibrate ---------------------------------------------------------------------------
def run_calibrate(args) -> int:
    _quiet_libraries()
    import vision
    from common.errors import ConfigError

    if not args.output and not args.export:
        raise ConfigError("give -o CAL.json and/or --export opencv|ros FILE")
    targets = [Path(t) for t in (args.output, args.export[1] if args.export else None) if t]
    for t in targets:
        if t.parent and not t.parent.is_dir():
            raise ConfigError(f"{t}: directory {t.parent} does not exist")
        if t.is_dir():
            raise ConfigError(f"{t}: is a directory; give a file name")
    if args.export and args.export[0] not in ("opencv", "ros"):
        raise ConfigError(f"--export {args.export[0]}: choose opencv or ros")
    from bench.record.outputs import check_output_file
    from common.files import atomic_write

    if args.output:
        check_output_file(Path(args.output), "-o calibration file")  # before the calibration's work
    if args.export:
        check_output_file(Path(args.export[1]), f"--export {args.export[0]} file")
    if args.import_file:
        cal = _import_calibration(args)
    else:
        if not args.board or not args.images:
            raise ConfigError("give --board SPEC and the board view IMAGEs (or --import FILE)")
        spec = vision.BoardSpec.parse(args.board)

        def warn(text):
            print(f"bench vision calibrate: warning: {text}", file=sys.stderr)

        cal = vision.calibrate(list(args.images), spec, plane_image=args.plane, warn=warn,
                               skip_bad=args.skip_bad_views)
    if args.output:
        with atomic_write(Path(args.output)) as tmp:
            cal.save(tmp)
    if args.export:
        from vision.calibration_io import export_calibration

        export_calibration(cal, args.export[1], args.export[0])
        print(f"exported ({args.export[0]}) {args.export[1]}")
    if args.import_file:
        print(f"imported {args.import_file}: image {cal.image_size[0]}x{cal.image_size[1]} px")
        if args.output:
            print(f"wrote {args.output}")
        return 0
    spec = vision.BoardSpec.parse(args.board)
    out = Path(args.output) if args.output else None
    k = cal.camera_matrix
    print(f"board {spec}, {len(cal.views)} views, image {cal.image_size[0]}x{cal.image_size[1]} px")
    print(f"reprojection RMS {cal.rms_px:.4f} px")
    for name, e in zip(cal.views, cal.per_view_rms_px):
        print(f"  {e:8.4f} px  {name}")
    sd = cal.std_intrinsics
    print("  ".join(f"{n} {v:.3f} ± {sd.get(n, float('nan')):.3f}" for n, v in
                    (("fx", k[0, 0]), ("fy", k[1, 1]), ("cx", k[0, 2]), ("cy", k[1, 2]))) + " px")
    print("dist k1 k2 p1 p2 k3: " + " ".join(f"{d:.6g}" for d in cal.dist_coeffs))
    print(f"plane from {cal.plane_image}: distance {float((cal.plane_tvec_mm ** 2).sum() ** 0.5):.2f} mm, "
          f"RMS {cal.plane_rms_px:.4f} px")
    if out is not None:
        print(f"wrote {out}")
    return 0


def _import_calibration(args):
    import vision
    from common.errors import ConfigError
    from vision.calibration import set_plane
    from vision.calibration_io import import_calibration

    if args.images:
        raise ConfigError("--import takes the calibration from a file: give no board view IMAGEs")
    cal, has_plane = import_calibration(args.import_file)
    if args.plane:
        if not args.board:
            raise ConfigError("--plane with --import needs --board SPEC (the board in the plane view)")
        img = _read_image(args.plane)
        set_plane(cal, img, vision.BoardSpec.parse(args.board), name=args.plane)
    elif not has_plane:
        raise ConfigError(f"{args.import_file} has the camera intrinsics but not the bench's measurement "
                          "plane: add --plane PLANE_IMAGE --board SPEC (a view of the board lying in the "
                          "bending plane)")
    return cal


# ---- measure -----------------------------------------------------------------------------
def _parse_base(text):
    from common.errors import ConfigError

    if text is None:
        return None
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise ConfigError(f"--base-mm {text!r}: expected X,Y in plane mm, e.g. --base-mm 12.5,-3") from None
    return (x, y)


def _read_image(path: str):
    import cv2

    from common.errors import VisionError

    img = cv2.imread(path, cv2.IMREAD_COLOR)
    if img is None:
        raise VisionError(f"cannot read image {path} (missing, unreadable or not an image)")
    return img


class _Overlays:
    """Overlay images written to a temporary directory, moved into DIR only on success."""

    def __init__(self, target: str | None):
        self.target = Path(target) if target else None
        self.tmp = None
        self.used: set[str] = set()
        if self.target is not None:
            parent = self.target.parent if str(self.target.parent) else Path(".")
            if not parent.is_dir():
                from common.errors import ConfigError

                raise ConfigError(f"--overlay {self.target}: directory {parent} does not exist")
            if self.target.exists() and not self.target.is_dir():
                from common.errors import ConfigError

                raise ConfigError(f"--overlay {self.target}: exists and is not a directory")
            self.tmp = Path(tempfile.mkdtemp(prefix=".overlay-", dir=parent))

    def write(self, name: str, image) -> None:
        if self.tmp is None:
            return
        import cv2

        stem, k = name, 1
        while stem in self.used:
            k += 1
            stem = f"{name}-{k}"
        self.used.add(stem)
        cv2.imwrite(str(self.tmp / f"{stem}.png"), image)

    def commit(self) -> None:
        if self.tmp is None:
            return
        if not self.target.exists():
            os.replace(self.tmp, self.target)
        else:
            for f in self.tmp.iterdir():
                os.replace(f, self.target / f.name)
            self.tmp.rmdir()
        self.tmp = None

    def abort(self) -> None:
        if self.tmp is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)
            self.tmp = None


def _track_stream(path, frames, total, tracker, overlays, progress):
    """One JSON entry (and overlay) per frame of a video or log, tracked with `tracker`."""
    from tqdm import tqdm

    import vision
    from vision.video import track_source

    entries = []
    stem = Path(path).stem
    what = f"log {path}" if is_log(path) else str(path)
    with tqdm(total=total, desc=Path(path).name, unit="frame", file=sys.stderr,
              disable=not progress, leave=False) as bar:
        for frame, fr in track_source(frames, tracker, what):
            entries.append(fr.to_json(path))
            if overlays.tmp is not None:
                missing = [int(j) for j in np.flatnonzero(fr.missing)]
                groups = vision.annotation_groups(fr, missing_px=tracker.pos[fr.missing], missing_ids=missing)
                overlays.write(f"{stem}_f{fr.index:06d}", vision.draw_overlay(frame, groups))
            bar.update(1)
    return entries


def _measure_video(path, cal, spec, args, base, overlays, progress):
    from vision.track import Tracker
    from vision.video import frame_count, iter_video

    tracker = Tracker(spec, cal, plane_offset_mm=args.plane_offset_mm or 0.0, base_mm=base,
                      new_tracks=args.new_tracks)
    return _track_stream(path, iter_video(path), frame_count(path), tracker, overlays, progress)


def _measure_log(path, cal, spec, args, base, overlays):
    """A bench log's camera frames, tracked as a video. Defaults of the plane offset and the base
    from the log's metadata; a truncated log is measured as far as it goes (said on stderr)."""
    from bench.analysis.vision_log import LogFrames
    from common.errors import VisionError
    from vision.track import Tracker

    with LogFrames(path) as frames:
        if cal is None:
            cal = frames.calibration()
        geo = frames.geometry()
        said = []
        offset = args.plane_offset_mm
        if offset is None:
            offset = geo.get("plane_offset_mm", 0.0)
            if "plane_offset_mm" in geo:
                said.append(f"plane offset {offset:g} mm ({geo.get('plane_offset_from', 'log')})")
        if base is None and "base_mm" in geo:
            base = geo["base_mm"]
            said.append(f"base {base[0]:g},{base[1]:g} mm (rig camera frame)")
        if said:
            print(f"{path}: from the log's metadata: " + ", ".join(said), file=sys.stderr)
        tracker = Tracker(spec, cal, plane_offset_mm=offset, base_mm=base, new_tracks=args.new_tracks)
        entries = _track_stream(path, frames, frames.count, tracker, overlays, _tty(sys.stderr))
        for i, t_s, why in frames.bad_frames:
            print(f"{path}: camera frame {i} (t {t_s:.6f} s) skipped: {why}", file=sys.stderr)
        if not entries:
            reason = f" ({frames.problem})" if frames.problem else ""
            raise VisionError(f"log {path}: no camera frame could be measured{reason}")
        if frames.problem:
            print(f"{path}: {frames.problem}; measured {len(entries)} of the recoverable frames",
                  file=sys.stderr)
    return entries


def run_measure(args) -> int:
    _quiet_libraries()
    from tqdm import tqdm

    import vision
    from bench.record.outputs import check_output_dir
    from common.errors import ConfigError

    if args.overlay:  # before any work
        check_output_dir(args.overlay, "--overlay directory", create=False)
    if args.calibration_from_log:
        cal = None
        not_logs = [p for p in args.inputs if not is_log(p)]
        if not_logs:
            raise ConfigError(f"--calibration-from-log: {not_logs[0]} is not a bench log (*.mcap); give "
                              "--calibration CAL.json to measure images or videos")
    else:
        cal = vision.Calibration.load(args.calibration)
    spec = vision.MarkerSpec.parse(args.markers)
    base = _parse_base(args.base_mm)
    overlays = _Overlays(args.overlay)
    results = []
    try:
        kinds = ["log" if is_log(p) else "video" if Path(p).suffix.lower() in VIDEO_EXTENSIONS else "image"
                 for p in args.inputs]
        # progress bars only on a terminal: redirected stderr gets the warnings and errors alone
        many = (any(k != "image" for k in kinds) or len(args.inputs) >= 5) and _tty(sys.stderr)
        for path, kind in tqdm(list(zip(args.inputs, kinds)), desc="vision measure", unit="file",
                               file=sys.stderr, disable=not many or len(args.inputs) < 2, leave=False):
            if kind == "log":
                results.extend(_measure_log(path, cal, spec, args, base, overlays))
                continue
            if kind == "video":
                results.extend(_measure_video(path, cal, spec, args, base, overlays, many))
                continue
            img = _read_image(path)
            res = vision.measure(img, cal, spec, plane_offset_mm=args.plane_offset_mm or 0.0, base_mm=base,
                                 what=path)
            results.append(res.to_json(path))
            overlays.write(Path(path).stem, vision.draw_overlay(img, vision.annotation_groups(res)))
        overlays.commit()
    except BaseException:
        overlays.abort()
        raise
    if args.json:
        print(json.dumps({"images": results}))
    else:
        _print_table(results)
    return 0


def _fmt(v):
    return "       -" if v is None else f"{v:8.3f}"


def _print_table(results) -> None:
    for e in results:
        head = e["file"] + (f"  frame {e['frame']}  t {e['t_s']:.3f} s" if "frame" in e else "")
        n = sum(1 for m in e["markers"] if not m.get("missing"))
        print(f"{head}: {n} markers, {e['rejected']} rejected" +
              (f"  [{' '.join(e['flags'])}]" if e.get("flags") else ""))
        print("     #     x_mm     y_mm     u_px     v_px")
        for i, m in enumerate(e["markers"]):
            cols = " ".join(_fmt(m[k]) for k in ("x_mm", "y_mm", "u_px", "v_px"))
            print(f"  {m.get('id', i):4d} {cols}" + ("  missing" if m.get("missing") else ""))
