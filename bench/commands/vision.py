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

import argparse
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
                                  "the board lying in the bending plane (--plane, required: it is never "
                                  "guessed from a calibration view, which is tilted on purpose). COLSxROWS "
                                  "counts inner corners. An existing output is refused unless --force.")
    c.add_argument("--board",
                   help="checkerboard:COLSxROWS:SQUARE_MM or charuco:COLSxROWS:SQUARE_MM:MARKER_MM:DICT")
    c.add_argument("--plane", metavar="PLANE_IMAGE",
                   help="view of the board lying in the bending plane (required with board views; it may be "
                        "one of the IMAGEs)")
    c.add_argument("-o", "--output", metavar="CAL.json", help="calibration file to write")
    c.add_argument("--export", nargs=2, metavar=("opencv|ros", "FILE"),
                   help="also write the calibration as OpenCV FileStorage YAML or ROS camera_info YAML "
                        "(ros: the plane next to it in FILE-STEM.bench-plane.yaml)")
    c.add_argument("--import", dest="import_file", metavar="FILE",
                   help="take the calibration from FILE (bench JSON, OpenCV or ROS YAML) instead of board "
                        "views; a file without the bench's plane needs --plane IMAGE and --board")
    c.add_argument("--skip-bad-views", action="store_true",
                   help="skip unreadable images and views without the board (each named in a warning) "
                        "instead of stopping")
    c.add_argument("images", nargs="*", metavar="IMAGE",
                   help="board views (10-20, tilted, covering the image)")
    from bench.record.outputs import add_force_arg

    add_force_arg(c, "replace an existing -o / --export file")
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
    m.add_argument("--new-tracks", action=argparse.BooleanOptionalAction, default=None,
                   help="videos and logs: a marker appearing after the first frame gets the next id "
                        "(flag new:IDS) instead of counting as an untracked blob (default: on for a log "
                        "whose robot grows — its 'length' events or the experiment's lengths_m —, else "
                        "off); every blob neither tracked nor new is reported, never dropped")
    m.add_argument("--overlay", metavar="DIR", help="write annotated overlay images to DIR")
    m.add_argument("--csv", metavar="FILE",
                   help="write the trajectories: one row per frame, Kinovea's CSV layout (\"Time\" in ms, "
                        "\"marker N/mm/X\", ... in plane mm and px, the measurement tools, "
                        "rejected/untracked "
                        "blob counts, flags)")
    m.add_argument("--video", metavar="OUT.mp4",
                   help="write an annotated video: marker ids, trails, the measured centreline (cyan), the "
                        "model's predicted shape (magenta, from a run log), untracked blobs, a scale bar and "
                        "the time")
    m.add_argument("--plot", metavar="PNG",
                   help="plot the measurement tools over the frames: θ0 and the largest curvature, the tip's "
                        "path, the --tools values")
    m.add_argument("--video-fps", type=float, metavar="FPS",
                   help="frame rate of --video (default: the source's; a log's median frame rate, "
                        "within 1-60)")
    m.add_argument("--trail", type=int, default=30, metavar="N", help="--video trails: the last N frames")
    m.add_argument("--tools", metavar="I-J[,I-J-K...]", default="",
                   help="measurement tools besides θ0, tip and curvature: distance and direction between "
                        "markers I-J, the angle at J of I-J-K (marker ids from the base); in --csv and "
                        "--json")
    m.add_argument("--measures", action="store_true",
                   help="add the measurement tools of each frame to the --json entries (\"measures\": "
                        "θ0, tip, "
                        "length, largest curvature, the --tools values); implied by --tools")
    m.add_argument("--corrections", metavar="FILE",
                   help="apply the operator's corrections (CSV: frame,marker,action,x_mm,y_mm|u_px,v_px; "
                        "see `bench vision correct --help`) to the measured tracks; flagged corrected:IDS")
    m.add_argument("--json", action="store_true", help="print one JSON document to stdout")
    m.add_argument("inputs", nargs="+", metavar="IMAGE_VIDEO_OR_LOG")
    m.set_defaults(func=run_measure)
    k = vs.add_parser("correct", help="apply the operator's marker corrections to a run log (a derived log)",
                      description="Write a derived log: LOG unchanged (the raw detections stay on /markers) "
                                  "plus /markers/corrected — every measured frame, the corrections of FILE "
                                  "applied, each change with its provenance — and the metadata record "
                                  "'corrections'. The analyses read /markers/corrected when a log has it: "
                                  "`bench replay OUT` (or --rescore DIR here) scores the corrected track. "
                                  "FILE is a CSV, one correction a row, applied in order: "
                                  "frame (the camera frame index, as `bench vision measure` prints it; or "
                                  "t_s), marker (its index from the base in that frame), action (move | "
                                  "insert | delete; default move), the position x_mm,y_mm (plane mm) or "
                                  "u_px,v_px (pixels), note.")
    k.add_argument("log", metavar="LOG.mcap")
    k.add_argument("--corrections", required=True, metavar="FILE", help="the corrections CSV")
    k.add_argument("-o", "--output", metavar="OUT.mcap", help="the derived log (default LOG.corrected.mcap)")
    k.add_argument("--rescore", metavar="DIR",
                   help="also score the derived log into DIR and list the measurements the corrections "
                        "changed")
    k.set_defaults(func=run_correct)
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

    if args.output:  # before the calibration's work
        check_output_file(Path(args.output), "-o calibration file", force=args.force)
    if args.export:
        check_output_file(Path(args.export[1]), f"--export {args.export[0]} file", force=args.force)
        if args.export[0] == "ros":
            from vision.calibration_io import ros_plane_path

            check_output_file(ros_plane_path(args.export[1]), "--export ros plane file", force=args.force)
    if not args.import_file and not args.plane:
        raise ConfigError("give --plane PLANE_IMAGE: the view of the board lying in the bending plane (it "
                          "may be one of the IMAGEs); the measurement plane is never taken from a "
                          "calibration view, which is tilted on purpose")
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
        if args.export[0] == "ros":
            from vision.calibration_io import ros_plane_path

            print(f"the measurement plane (no place in camera_info): {ros_plane_path(args.export[1])}")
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
          f"tilt {plane_tilt_deg(cal):.1f}° (the board's normal against the optical axis), "
          f"RMS {cal.plane_rms_px:.4f} px")
    if out is not None:
        print(f"wrote {out}")
    return 0


def plane_tilt_deg(cal) -> float:
    """How far the measurement plane turns away from facing the camera (0: square to the axis)."""
    import cv2

    r, _ = cv2.Rodrigues(np.asarray(cal.plane_rvec, float).reshape(3, 1))
    return float(np.degrees(np.arccos(min(1.0, abs(float(r[2, 2]))))))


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
        if self.tmp is None or self.target is None:  # tmp only with a target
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


def _track_stream(path, frames, total, tracker, overlays, progress, products):
    """One JSON entry (and overlay, CSV row, video frame) per frame of a video or log, tracked
    with `tracker`; the corrections of `products` applied to the tracks."""
    from tqdm import tqdm

    import vision
    from vision.video import track_source

    entries = []
    stem = Path(path).stem
    what = f"log {path}" if is_log(path) else str(path)
    with tqdm(total=total, desc=Path(path).name, unit="frame", file=sys.stderr,
              disable=not progress, leave=False) as bar:
        for frame, fr in track_source(frames, tracker, what):
            mm, px, flags = products.corrected(fr.index, fr.t_s, fr.points_mm if fr.points_mm is not None
                                               else np.full_like(fr.points_px, np.nan), fr.points_px)
            if flags:
                fr.points_mm = mm if fr.points_mm is not None else None
                fr.points_px = px
                fr.missing = ~np.all(np.isfinite(px), axis=1)
                fr.flags = fr.flags + flags
            entry = fr.to_json(path)
            missing = np.asarray(fr.missing, bool)
            last = tracker.pos[:len(missing)] if tracker.pos is not None else None
            measures = _json_nums(products.add(
                frame, frame_index=fr.index, t_s=fr.t_s, points_mm=fr.points_mm, points_px=fr.points_px,
                missing=missing, rejected=fr.rejected, untracked_px=fr.untracked_px, flags=fr.flags,
                last_px=last if last is not None and len(last) == len(missing) else None))
            if products.in_json:
                entry["measures"] = measures
            entries.append(entry)
            if overlays.tmp is not None:
                ids = [int(j) for j in np.flatnonzero(missing)]
                last_ok = last is not None and len(last) == len(missing)
                groups = vision.annotation_groups(fr, missing_px=last[missing] if last is not None and last_ok
                                                  else None,
                                                  missing_ids=ids)
                overlays.write(f"{stem}_f{fr.index:06d}", vision.draw_overlay(frame, groups))
            bar.update(1)
    return entries


def _json_nums(d: dict) -> dict:
    return {k: (float(v) if isinstance(v, int | float) and np.isfinite(v) else None) for k, v in d.items()}


def _measure_video(path, cal, spec, args, base, overlays, progress, products):
    from vision.track import Tracker
    from vision.video import frame_count, iter_video, video_fps

    tracker = Tracker(spec, cal, plane_offset_mm=args.plane_offset_mm or 0.0, base_mm=base,
                      new_tracks=bool(args.new_tracks))
    fps = video_fps(path)
    products.start_source(path, cal, args.plane_offset_mm or 0.0, times_s=[0.0, 1.0 / fps] if fps else None)
    return _track_stream(path, iter_video(path), frame_count(path), tracker, overlays, progress, products)


def _measure_log(path, cal, spec, args, base, overlays, products):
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
        new_tracks = args.new_tracks
        if new_tracks is None:
            grows = frames.growth()
            new_tracks = grows is not None
            if grows:
                said.append(f"new markers get tracks ({grows}; --no-new-tracks keeps the first frame's)")
        if said:
            print(f"{path}: from the log's metadata: " + ", ".join(said), file=sys.stderr)
        tracker = Tracker(spec, cal, plane_offset_mm=offset, base_mm=base, new_tracks=new_tracks)
        model = {}
        if products.video_path is not None:
            from bench.analysis.vision_log import model_shapes

            model = model_shapes(path)
        products.start_source(path, cal, offset, frame=frames.camera_frame(), model_robot_mm=model,
                              times_s=frames.times() if products.video_path is not None else None)
        entries = _track_stream(path, frames, frames.count, tracker, overlays, _tty(sys.stderr), products)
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
    from bench.record.outputs import check_output_file

    for opt, target in (("--csv", args.csv), ("--video", args.video), ("--plot", args.plot)):
        if target:
            check_output_file(Path(target), f"{opt} file")
    if args.trail < 1:
        raise ConfigError(f"--trail {args.trail}: give at least 1 frame")
    if args.video_fps is not None and not args.video_fps > 0:
        raise ConfigError(f"--video-fps {args.video_fps}: give a frame rate > 0")
    from bench.analysis.vision_products import Products
    from vision.corrections import load_corrections
    from vision.shape_measures import parse_tools

    products = Products(args.csv, args.video, tools=parse_tools(args.tools), trail_frames=args.trail,
                        video_fps=args.video_fps, plot_path=args.plot,
                        corrections=load_corrections(args.corrections) if args.corrections else None)
    products.in_json = bool(args.measures or args.tools)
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
                results.extend(_measure_log(path, cal, spec, args, base, overlays, products))
                continue
            if kind == "video":
                results.extend(_measure_video(path, cal, spec, args, base, overlays, many, products))
                continue
            results.append(_measure_image(path, len(results), cal, spec, args, base, overlays, products))
        unused = products.unused_corrections()
        if unused:
            c = unused[0]
            raise ConfigError(f"--corrections {args.corrections}: line {c.line} ({c.where}) names no "
                              "measured "
                              f"frame" + (f" (and {len(unused) - 1} more)" if len(unused) > 1 else ""))
        overlays.commit()
        for line in products.commit():
            print(line, file=sys.stderr)
    except BaseException:
        overlays.abort()
        products.abort()
        raise
    if args.json:
        print(json.dumps({"images": results}))
    else:
        _print_table(results)
    return 0


def _measure_image(path, index, cal, spec, args, base, overlays, products) -> dict:
    """One image: measured (markers ordered from the base), corrected, into the products."""
    import vision

    img = _read_image(path)
    off = args.plane_offset_mm or 0.0
    res = vision.measure(img, cal, spec, plane_offset_mm=off, base_mm=base, what=path)
    products.start_source(path, cal, off, times_s=[0.0, 0.5] if index == 0 else None)
    mm, px, flags = products.corrected(index, float(index), res.points_mm, res.points_px)
    entry = res.to_json(path)
    if flags:
        entry["markers"] = [{"x_mm": float(a[0]), "y_mm": float(a[1]), "u_px": float(b[0]),
                             "v_px": float(b[1])} for a, b in zip(mm, px) if np.all(np.isfinite(a))]
        entry["flags"] = flags
    missing = ~np.all(np.isfinite(px), axis=1)
    measures = _json_nums(products.add(
        img, frame_index=index, t_s=float(index), points_mm=mm, points_px=px, missing=missing,
        rejected=len(res.rejected), flags=flags,
        untracked_px=[r.center_px for r in res.rejected if r.reason == "off the chain"]))
    if products.in_json:
        entry["measures"] = measures
    overlays.write(Path(path).stem, vision.draw_overlay(img, vision.annotation_groups(res)))
    return entry


def run_correct(args) -> int:
    from bench.analysis.corrections import correct_log
    from bench.record.outputs import check_output_dir, check_output_file
    from vision.corrections import load_corrections

    src = Path(args.log)
    out = Path(args.output) if args.output else src.with_name(f"{src.stem}.corrected{src.suffix}")
    check_output_file(out, "-o derived log")
    if args.rescore:
        check_output_dir(args.rescore, "--rescore directory", create=False)
    corrections = load_corrections(args.corrections)
    res = correct_log(src, corrections, out)
    frames = ", ".join(str(f) for f in res.corrected_frames)
    print(f"wrote {out}: {res.frames} frames on /markers/corrected, {res.changes} change(s) in frame(s) "
          f"{frames} "
          f"(the raw detections stay on /markers)")
    if args.rescore:
        from bench.analysis.replaying import analyse_log, replay_log

        rep = replay_log(out, args.rescore)
        _, before = analyse_log(src)
        old = {m.name: m for m in before.measurements}
        print(f"scores of the corrected log: {rep['path']} (verdict {rep['scores']['verdict']})")
        for m in rep["scores"]["measurements"]:
            o = old.get(m["name"])
            a = None if o is None else o.value
            b = m["value"]
            same = _same(a, b)
            if not same:
                print(f"  {m['name']}: {_num(a)} → {_num(b)} {m['unit']}")
    return 0


def _same(a, b) -> bool:
    if a is None or b is None:
        return a is None and b is None
    if np.isnan(a) or np.isnan(b):
        return bool(np.isnan(a) and np.isnan(b))
    return abs(a - b) <= 1e-9 * max(abs(a), abs(b), 1e-12)


def _num(v) -> str:
    return "nan" if v is None or not np.isfinite(v) else f"{v:.6g}"


def _fmt(v):
    return "       -" if v is None else f"{v:8.3f}"


def _print_table(results) -> None:
    for e in results:
        head = e["file"] + (f"  frame {e['frame']}  t {e['t_s']:.3f} s" if "frame" in e else "")
        n = sum(1 for m in e["markers"] if not m.get("missing"))
        untracked = e.get("untracked") or []
        extra = f", {len(untracked)} untracked" if "untracked" in e else ""
        print(f"{head}: {n} markers, {e['rejected']} rejected{extra}" +
              (f"  [{' '.join(e['flags'])}]" if e.get("flags") else ""))
        for u, v in untracked:  # never dropped silently: where each one is
            print(f"     untracked blob at ({u:.1f}, {v:.1f}) px")
        print("     #     x_mm     y_mm     u_px     v_px")
        for i, m in enumerate(e["markers"]):
            cols = " ".join(_fmt(m[k]) for k in ("x_mm", "y_mm", "u_px", "v_px"))
            print(f"  {m.get('id', i):4d} {cols}" + ("  missing" if m.get("missing") else ""))
