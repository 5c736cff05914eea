"""Sensing steps: `Tare`, `WaitSettle`, `Capture` (→ ``/capture``) and `CaptureImage` (→ ``/markers``)."""

from __future__ import annotations

import numpy as np

from bench.record.messages import CaptureMessage, MarkersMessage
from bench.running.plan import Capture, CaptureImage, CaptureResult, ImageResult, Tare, WaitSettle
from bench.running.steps.context import LONG_STEP_S, StepContext, register_step
from common.errors import ConfigError

#: samples a `Tare` step averages (the drivers' default)
TARE_SAMPLES = 100


@register_step(Tare)
def run_tare(ctx: StepContext, step: Tare) -> None:
    """Tare each sensor; a ``tare`` event records its offset and, where the sensor gives it
    (``tare_stderr_n``, the drivers' `ForceSensor`), the offset's standard error: every tared
    reading after it shares that error (the analysis's systematic of an absolute force)."""
    for s in step.sensors:
        sensor = ctx.rig.tension if s == "tension" else ctx.rig.loadcells[s]
        offset = sensor.tare(TARE_SAMPLES)
        # the event is written JSON-safe (common.jsonsafe: NaN / inf → null)
        ctx.event("tare", sensor=s, offset_n=offset, samples=TARE_SAMPLES,
                  stderr_n=getattr(sensor, "tare_stderr_n", None))
    ctx.wait(0.05)


@register_step(WaitSettle)
def run_settle(ctx: StepContext, step: WaitSettle) -> None:
    """Sample the signal every min(10 ms, window/5) until its spread over the window is within the
    tolerance ("settled") or the timeout passed ("settle_timeout", not an error)."""
    read = ctx.reader(step.signal)
    clock = ctx.rig.clock
    t_end = clock.now() + step.timeout_s
    period = min(0.01, step.window_s / 5)
    window: list[tuple[float, float]] = []
    while True:
        ctx.check()
        t = clock.now()
        window.append((t, read()))
        window = [(ti, v) for ti, v in window if ti >= t - step.window_s - 0.5 * period]
        vals = [v for _, v in window]
        spread = max(vals) - min(vals)
        if window[-1][0] - window[0][0] >= step.window_s - 0.5 * period and spread <= step.tolerance:
            ctx.event("settled", signal=step.signal, value=vals[-1])
            return
        if t >= t_end:
            ctx.event("settle_timeout", signal=step.signal, value=vals[-1], spread=spread)
            return
        ctx.rig.wait(period)


@register_step(Capture)
def run_capture(ctx: StepContext, step: Capture) -> CaptureResult:
    """`samples()` samples at 1/rate_hz, recorded as one ``/capture`` message; the arrays go back."""
    readers = {s: ctx.reader(s) for s in step.signals}
    n = step.samples()
    dt = 1.0 / step.rate_hz
    ts = np.empty(n)
    vals = {s: np.empty(n) for s in step.signals}
    bar = ctx.progress_bar(total=n, desc=f"capture {step.label}", unit="sample",
                           disable=step.duration_s < LONG_STEP_S)
    rig = ctx.rig
    try:
        for i in range(n):
            rig.wait(dt)
            if i % 25 == 0:
                ctx.check()
            ts[i] = rig.clock.now()
            for s, r in readers.items():
                vals[s][i] = r()
            bar.update(1)
    finally:
        bar.close()
    ctx.check()
    ctx.write(CaptureMessage.TOPIC, CaptureMessage(
        label=step.label, tags=dict(step.tags), signals=list(step.signals),
        t_s=ts.tolist(), values={s: v.tolist() for s, v in vals.items()},
        mean={s: float(np.mean(v)) for s, v in vals.items()},
        std={s: float(np.std(v)) for s, v in vals.items()},
    ).to_json())
    return CaptureResult(ts, vals)


@register_step(CaptureImage)
def run_capture_image(ctx: StepContext, step: CaptureImage) -> ImageResult:
    """Grab `frames` frames, measure each (``/markers``, with the marker annotations and the measured
    shape for Foxglove); the last measurement goes back."""
    camera = ctx.rig.camera
    if camera is None:
        raise ConfigError("CaptureImage: the bench has no camera")
    measure = ctx.measure_frame
    if measure is None:
        raise ConfigError("CaptureImage: no marker measurement configured for the camera")
    results = []
    for _ in range(max(1, step.frames)):
        frame = camera.grab()
        if step.overlay:  # the model's shape / the targets to draw on the frame's annotations
            res = measure(frame, step.plane_offset_mm, overlay=dict(step.overlay))
        else:
            res = measure(frame, step.plane_offset_mm)
        results.append(res)
        plane_mm = res.plane_mm.tolist()
        offset = res.plane_offset_mm if res.plane_offset_mm is not None else step.plane_offset_mm
        # the offset is recorded so a log can be re-measured from itself
        # (bench.analysis.vision_log.LogFrames)
        ctx.write(MarkersMessage.TOPIC, MarkersMessage(
            label=step.label, tags=dict(step.tags), frame_t_s=frame.t_s, plane_mm=plane_mm,
            robot_mm=res.robot_mm.tolist(), rejected=int(res.rejected),
            plane_offset_mm=None if offset is None else float(offset)).to_json())
        px = res.pixels
        if px is not None and len(px):
            pts = np.asarray(px, float).tolist()
            ctx.write_annotations("/camera/markers", frame.t_s, pts, [str(k) for k in range(len(pts))],
                                  lines_px=pts)
            ctx.write_shape("/shape/measured", frame.t_s, plane_mm, label=step.label)
        if res.annotations:
            ctx.write_annotation_groups("/camera/annotations", frame.t_s, res.annotations)
        if res.measures:
            ctx.write("/shape/measures", {"t_s": frame.t_s, "label": step.label, "tags": dict(step.tags),
                                          "frame": "robot", **dict(res.measures)})
    return results[-1]
