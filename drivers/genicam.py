"""GenICam cameras (GigE Vision, USB3 Vision) through Aravis: the industrial cameras of the labs
that measured with Vision Master.

``[camera] source = "genicam:DEVICE"`` (DEVICE: an Aravis device id such as ``"Basler-21234567"``,
an IP address, or ``"Fake_1"`` — Aravis's built-in fake camera; ``"genicam:"`` alone opens the
first camera found) with the optional keys ``exposure_us``, ``gain_db``, ``trigger`` (``"off"``:
free run; ``"software"``: the host triggers every grab; ``"Line0"``, ``"Line1"``, …: a hardware
trigger line), ``pixel_format`` (e.g. ``"Mono8"``, ``"BayerRG8"``) and ``timeout_s``.

Every frame carries what the camera reports: its frame id, the camera's own timestamp and the
host's (ns), exposure, gain, trigger mode and source, pixel format, size and buffer status —
`AravisBackend.frame_info()`, recorded on ``/camera/info`` next to each ``/camera/image``.

The library: the ``aravis-python`` wheel ships libaravis 0.8 and its GObject-introspection
typelib; ``libusb-package`` ships the libusb it links to (loaded first); the bindings are
PyGObject (``gi``). PyGObject has no wheel on PyPI (its sdist builds against
libgirepository's and cairo's C headers), so `load_aravis` uses an installed ``gi`` — the
virtualenv's, else the system's (Debian ``python3-gi``, which this bench's machine image
has) when it is for the same Python minor version. `AravisUnavailable` says what is missing.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from common.errors import ConfigError
from drivers.camera import GENICAM_PREFIX, CameraError, Frame
from drivers.config import CameraConfig

__all__ = ["AravisBackend", "AravisUnavailable", "genicam_backend", "load_aravis"]

#: where Debian's python3-gi lives
SYSTEM_GI = Path("/usr/lib/python3/dist-packages/gi")
TRIGGERS = ("off", "software")


class AravisUnavailable(ConfigError):
    """The Aravis library or its Python bindings cannot be loaded here."""


_ARAVIS: Any = None


def _system_gi() -> Any:
    """Debian's ``gi`` package (python3-gi), imported alone (not the rest of dist-packages)."""
    init = SYSTEM_GI / "__init__.py"
    so = list(SYSTEM_GI.glob(f"_gi.cpython-{sys.version_info.major}{sys.version_info.minor}*.so"))
    if not init.exists() or not so:
        return None
    spec = importlib.util.spec_from_file_location("gi", init, submodule_search_locations=[str(SYSTEM_GI)])
    if spec is None or spec.loader is None:
        return None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["gi"] = mod
    try:
        spec.loader.exec_module(mod)
    except Exception:
        del sys.modules["gi"]
        raise
    return mod


def load_aravis() -> Any:
    """The ``Aravis`` GObject-introspection module (``gi.repository.Aravis``), loaded once."""
    global _ARAVIS
    if _ARAVIS is not None:
        return _ARAVIS
    import ctypes

    try:
        import libusb_package  # the libusb that libaravis links to, where the system has none

        lib = libusb_package.get_library_path()
        if lib:
            ctypes.CDLL(str(lib), mode=ctypes.RTLD_GLOBAL)
    except (ImportError, OSError):
        pass  # the system's libusb, if any, is found by the dynamic linker
    try:
        importlib.import_module("gi")
    except ImportError:
        try:
            if _system_gi() is None:
                raise ImportError("no gi") from None
        except Exception as exc:  # noqa: BLE001 - any failure of the system package: not usable here
            raise AravisUnavailable(
                "GenICam cameras need PyGObject (the 'gi' module): install Debian's python3-gi (for this "
                f"Python {sys.version_info.major}.{sys.version_info.minor}) or build PyGObject from source "
                f"(pip install PyGObject; needs libgirepository-2.0-dev and libcairo2-dev) — {exc}") from None
    try:
        importlib.import_module("aravis")  # the aravis-python wheel: loads libaravis, sets GI_TYPELIB_PATH
        from gi.repository import Aravis
    except (ImportError, OSError, ValueError) as exc:
        raise AravisUnavailable(f"GenICam cameras need the Aravis library: pip install "
                                f"'continuum-bench[genicam]' (aravis-python, libusb-package) — {exc}"
                                ) from None
    _ARAVIS = Aravis
    return Aravis


def _mono_or_bgr(data: bytes, width: int, height: int, fmt: str) -> np.ndarray:
    """A BGR image from an Aravis buffer of pixel format `fmt` (8-bit mono, Bayer or RGB)."""
    a = np.frombuffer(data, dtype=np.uint8)
    if fmt == "Mono8":
        return cv2.cvtColor(a[: width * height].reshape(height, width), cv2.COLOR_GRAY2BGR)
    bayer = {"BayerRG8": cv2.COLOR_BayerRG2BGR, "BayerGR8": cv2.COLOR_BayerGR2BGR,
             "BayerBG8": cv2.COLOR_BayerBG2BGR, "BayerGB8": cv2.COLOR_BayerGB2BGR}
    if fmt in bayer:
        return cv2.cvtColor(a[: width * height].reshape(height, width), bayer[fmt])
    if fmt in ("RGB8", "RGB8Packed"):
        return cv2.cvtColor(a[: 3 * width * height].reshape(height, width, 3), cv2.COLOR_RGB2BGR)
    if fmt in ("BGR8", "BGR8Packed"):
        return a[: 3 * width * height].reshape(height, width, 3).copy()
    raise CameraError(f"GenICam camera: pixel format {fmt!r} is not supported (use Mono8, Bayer*8, RGB8, "
                      "BGR8)")


class AravisBackend:
    """A GenICam camera as a `drivers.camera.CameraBackend`: ``read(t_s)`` returns the next frame
    (software trigger: triggers it first); ``frame_info()`` what the camera said about it."""

    def __init__(self, device: str | None = None, *, exposure_us: float | None = None,
                 gain_db: float | None = None, trigger: str = "off", pixel_format: str | None = None,
                 timeout_s: float = 2.0, buffers: int = 4, width: int | None = None,
                 height: int | None = None):
        Aravis = load_aravis()
        self.Aravis = Aravis
        if device and device.startswith("Fake"):
            Aravis.enable_interface("Fake")
        Aravis.update_device_list()
        try:
            self.camera = Aravis.Camera.new(device or None)
        except Exception as exc:  # noqa: BLE001 - GLib.Error and friends
            found = [Aravis.get_device_id(i) for i in range(Aravis.get_n_devices())]
            raise ConfigError(f"[camera] source genicam:{device or ''}: cannot open the camera ({exc}); "
                              f"cameras found: {', '.join(found) or 'none'}") from None
        self.device = device or self.camera.get_device_id()
        cam = self.camera
        try:
            if pixel_format:
                cam.set_pixel_format_from_string(pixel_format)
            if width or height:
                x, y, w, h = cam.get_region()
                cam.set_region(x, y, width or w, height or h)
            if exposure_us is not None:
                if cam.is_exposure_auto_available():
                    cam.set_exposure_time_auto(Aravis.Auto.OFF)
                cam.set_exposure_time(float(exposure_us))
            if gain_db is not None:
                if cam.is_gain_auto_available():
                    cam.set_gain_auto(Aravis.Auto.OFF)
                cam.set_gain(float(gain_db))
            if trigger == "off":
                cam.clear_triggers()
            else:
                cam.set_trigger("Software" if trigger == "software" else trigger)
        except Exception as exc:  # noqa: BLE001 - GLib.Error: a feature the camera refuses
            raise ConfigError(f"[camera] source genicam:{self.device}: {exc}") from None
        self.trigger = trigger
        self.timeout_us = int(timeout_s * 1e6)
        cam.set_acquisition_mode(Aravis.AcquisitionMode.CONTINUOUS)
        self.stream = cam.create_stream(None, None)
        payload = cam.get_payload()
        for _ in range(max(2, buffers)):
            self.stream.push_buffer(Aravis.Buffer.new_allocate(payload))
        cam.start_acquisition()
        self._info: dict | None = None

    def _features(self) -> dict:
        cam = self.camera
        dev = cam.get_device()

        def feature(name: str):
            try:
                return dev.get_string_feature_value(name) if dev.get_feature(name) is not None else None
            except Exception:  # noqa: BLE001 - a camera without the feature
                return None

        return {"exposure_us": float(cam.get_exposure_time()), "gain_db": float(cam.get_gain()),
                "trigger_mode": feature("TriggerMode"), "trigger_source": feature("TriggerSource"),
                "pixel_format": cam.get_pixel_format_as_string()}

    def read(self, t_s: float) -> Frame:
        if self.trigger == "software":
            self.camera.software_trigger()
        buf = self.stream.timeout_pop_buffer(self.timeout_us)
        if buf is None:
            raise CameraError(f"GenICam camera {self.device}: no frame within {self.timeout_us / 1e6:g} s "
                              f"(trigger {self.trigger!r}: is the trigger arriving? the cable in?)")
        try:
            status = buf.get_status()
            if status != self.Aravis.BufferStatus.SUCCESS:
                raise CameraError(f"GenICam camera {self.device}: frame {buf.get_frame_id()} not complete "
                                  f"({status.value_nick})")
            w, h = buf.get_image_width(), buf.get_image_height()
            fmt = self.camera.get_pixel_format_as_string()
            image = _mono_or_bgr(bytes(buf.get_data()), w, h, fmt)
            self._info = {"t_s": t_s, "device": self.device, "frame_id": int(buf.get_frame_id()),
                          "camera_timestamp_ns": int(buf.get_timestamp()),
                          "system_timestamp_ns": int(buf.get_system_timestamp()),
                          "width": int(w), "height": int(h), "trigger": self.trigger, **self._features()}
        finally:
            self.stream.push_buffer(buf)
        return Frame(t_s, image, None, None)

    def frame_info(self) -> dict | None:
        """What the camera reported with the last frame (``/camera/info``)."""
        return self._info

    def close(self) -> None:
        try:
            self.camera.stop_acquisition()
        except Exception:  # noqa: BLE001 - best effort
            pass


def genicam_backend(config: CameraConfig) -> AravisBackend:
    """The camera of ``[camera] source = "genicam:DEVICE"`` and its keys (exposure_us, gain_db, trigger,
    pixel_format, timeout_s, width, height)."""
    return AravisBackend(str(config.source)[len(GENICAM_PREFIX):] or None, width=config.width,
                         height=config.height, exposure_us=config.exposure_us, gain_db=config.gain_db,
                         trigger=config.trigger, pixel_format=config.pixel_format, timeout_s=config.timeout_s)
