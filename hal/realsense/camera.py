"""The Intel RealSense D455 on pyrealsense2: aligned colour + depth frames for the cell.

One pipeline per camera (or per recording: ``file`` plays a ``.db3`` / ``.bag``
through the same pipeline, so the tests run this code on recordings made from the
simulator). ``configure()`` opens the pipeline and starts a capture thread;
``activate()`` waits for the first frame (warm-up) and lets reads through. The
thread waits for framesets with ``try_wait_for_frames``, aligns depth to colour,
converts z16 to float32 metres (NaN where there is no depth), turns both images and
the intrinsics by the mount's rotation, stamps each frame on the rig's clock and
numbers it; gaps in the device's frame numbers count as dropped frames.

A live camera keeps only the newest frame; a recording played not in real time hands
out every frame once, in order (the thread waits until the last one was taken).

Errors (all :mod:`hal.errors`): no frame within ``frame_timeout_s`` ->
:class:`DeviceTimeout`; the recording is over -> :class:`NoFrameError`; the newest
frame older than ``max_age_s`` -> :class:`StaleFrameError`; the camera gone and not
back after ``reconnect_tries`` (the last one after a hardware reset) ->
:class:`CommsLost` until ``cleanup()`` + ``configure()``. A frame is never handed out
twice by ``read()``.
"""

from __future__ import annotations

import collections
import contextlib
import queue
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from core.calibration import CalibrationError
from core.calibration import load as load_calibration
from core.camera import Intrinsics
from core.frames import Frame
from hal.clock import Clock
from hal.errors import (
    BackendUnavailable,
    CommsLost,
    ConfigError,
    DeviceError,
    DeviceTimeout,
    NoFrameError,
    StaleFrameError,
)
from hal.faults import FaultConfig
from hal.interfaces import RGBDCamera
from hal.realsense.rotation import quarter_turns, rotate_image, rotate_intrinsics

#: The D455's colour and depth modes this driver streams (both streams the same).
D455_RESOLUTIONS = ((640, 480), (848, 480), (1280, 720))
D455_FPS = (5, 15, 30)
_DISTORTION = {
    "none": "none",
    "brown_conrady": "brown_conrady",
    "inverse_brown_conrady": "inverse_brown_conrady",
    "modified_brown_conrady": "brown_conrady",
}


def import_rs() -> Any:
    """pyrealsense2, or BackendUnavailable saying what to install."""
    try:
        import pyrealsense2 as rs
    except ImportError as e:  # pragma: no cover - the lock installs it
        raise BackendUnavailable(
            "camera: pyrealsense2 cannot be imported "
            f"({e}); install the project's lock and Debian's libusb-1.0-0"
        ) from e
    return rs


@dataclass(frozen=True, kw_only=True)
class RealSenseCameraConfig:
    """One D455 (or a recording of one). Sizes in pixels, times in seconds."""

    #: The camera's serial number ("" = the only one connected).
    serial: str = ""
    #: A recording to play instead of a camera (``.db3`` or ``.bag``).
    file: str = ""
    #: Play a recording at its recorded pace (else every frame once, as fast as read).
    real_time: bool = False
    #: Play a recording again from its start when it ends (a station's dry run).
    loop: bool = False
    width: int = 640
    height: int = 480
    fps: int = 30
    #: How the image is turned (clockwise) so the shelf stands upright: 90 for the
    #: project's camera on its side.
    rotation_deg: int = 90
    #: The calibration file whose T_shelf_cam the frames carry (docs/hardware.md).
    calibration: str = ""
    #: T_shelf_cam (rows) when no calibration file is given (tests, dry runs).
    T_shelf_cam: tuple[tuple[float, ...], ...] | None = None
    frame_timeout_s: float = 1.0
    #: Reconnect attempts after the camera stops; the last one follows a hardware reset.
    reconnect_tries: int = 3
    faults: FaultConfig = field(default_factory=FaultConfig)

    def __post_init__(self) -> None:
        if self.file and self.serial:
            raise ConfigError("serial and file exclude each other: a camera or a recording")
        if (self.width, self.height) not in D455_RESOLUTIONS:
            modes = ", ".join(f"{w}x{h}" for w, h in D455_RESOLUTIONS)
            raise ConfigError(
                f"width x height must be a D455 mode ({modes}), got {self.width}x{self.height}"
            )
        if self.fps not in D455_FPS:
            raise ConfigError(f"fps must be one of {D455_FPS}, got {self.fps!r}")
        try:
            quarter_turns(self.rotation_deg)
        except ValueError as e:
            raise ConfigError(str(e)) from e
        if not self.frame_timeout_s > 0:
            raise ConfigError(f"frame_timeout_s must be > 0, got {self.frame_timeout_s!r}")
        if self.reconnect_tries < 0:
            raise ConfigError(f"reconnect_tries must be >= 0, got {self.reconnect_tries!r}")
        if self.T_shelf_cam is not None and np.asarray(self.T_shelf_cam).shape != (4, 4):
            raise ConfigError("T_shelf_cam must be 4 rows of 4 numbers")


class RealSenseCamera(RGBDCamera):
    """A D455 through pyrealsense2's pipeline (a camera or a recording)."""

    needs = ("clock",)

    def __init__(self, config: RealSenseCameraConfig, clock: Clock) -> None:
        super().__init__(config.faults)
        self.config = config
        self.clock = clock
        self._turns = quarter_turns(config.rotation_deg)
        self._T = np.eye(4)
        self._pipe: Any = None
        self._device: Any = None
        self._align: Any = None
        self._intrinsics: Intrinsics | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        #: Live: the newest frame only. Playback (not real time): every frame, in order.
        self._frames: queue.Queue[Frame] = queue.Queue(maxsize=1)
        self._latest: Frame | None = None
        self._handed: int = 0  # seq of the last frame read() handed out
        self._seq = 0
        self._last_number: int | None = None
        self._error: BaseException | None = None
        self._ended = False
        #: Device frames lost between two that arrived (from the frame numbers).
        self.dropped_frames = 0
        #: Pipeline restarts after the camera went silent or failed, and hardware resets.
        self.reconnects = 0
        self.hardware_resets = 0
        #: How long each frame took from frameset to Frame (align, convert, turn), ms.
        self.convert_ms: collections.deque[float] = collections.deque(maxlen=1000)
        self.device_info: dict[str, str] = {}

    # --- lifecycle -------------------------------------------------------------
    def _on_configure(self) -> None:
        if self.config.file and not Path(self.config.file).is_file():
            raise DeviceError(f"camera: no recording at {self.config.file}")
        self._T = self._pose()
        self._open()
        self._stop.clear()
        self._thread = threading.Thread(target=self._capture, name="realsense", daemon=True)
        self._thread.start()

    def _on_activate(self) -> None:
        """Warm-up: the stream must have sent its first frame (or failed) in time."""
        deadline = time.monotonic() + self.config.frame_timeout_s
        while self._frames.empty() and self._latest is None:
            self._raise_stream_error()
            if time.monotonic() >= deadline:
                raise DeviceTimeout(
                    f"camera: {self._what()} sent no frame within "
                    f"{self.config.frame_timeout_s:.1f} s of starting"
                )
            time.sleep(0.005)

    def _on_cleanup(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=self.config.frame_timeout_s + 2.0)
        self._thread = None
        self._close_pipe()
        self._device = None
        self._frames = queue.Queue(maxsize=1)
        self._latest, self._error, self._ended = None, None, False
        self._last_number = None
        self._faults.reset_link()

    def _on_shutdown(self) -> None:
        self._on_cleanup()

    # --- reads -----------------------------------------------------------------
    def read(self) -> Frame:
        """The next frame not handed out yet (waits up to ``frame_timeout_s``)."""
        with self._lock:
            self._require_active("read")
            deadline = time.monotonic() + self.config.frame_timeout_s
            while True:
                got = self._take(deadline)
                if got.seq > self._handed:
                    self._handed = got.seq
                    return got

    def read_latest(self, max_age_s: float) -> Frame:
        """The newest frame, new or not; StaleFrameError when older than ``max_age_s``."""
        with self._lock:
            self._require_active("read_latest")
            self._drain()
            if self._error is not None:  # a camera lost is reported, not its last frame
                self._raise_stream_error()
            if self._latest is None:
                self._raise_stream_error()
                raise StaleFrameError("camera: no frame has arrived yet")
            frame = self._latest
            age = self.clock.now() - frame.t_s
            if age > max_age_s:
                raise StaleFrameError(
                    f"camera: newest frame is {age:.3f} s old (max {max_age_s:.3f} s)"
                )
            self._handed = max(self._handed, frame.seq)
            return frame

    def _take(self, deadline: float) -> Frame:
        while True:
            try:
                got = self._frames.get(timeout=min(0.05, max(0.0, deadline - time.monotonic())))
            except queue.Empty:
                self._raise_stream_error()
                if time.monotonic() >= deadline:
                    raise DeviceTimeout(
                        f"camera: no frame within {self.config.frame_timeout_s:.1f} s"
                    ) from None
                continue
            self._latest = got
            return got

    def _drain(self) -> None:
        while True:
            try:
                self._latest = self._frames.get_nowait()
            except queue.Empty:
                return

    def _raise_stream_error(self) -> None:
        if self._error is not None:
            raise CommsLost(f"camera: {self._error}; cleanup() and configure() again")
        if self._ended:
            raise NoFrameError("camera: the recording is over")

    # --- the pipeline ----------------------------------------------------------
    def _pose(self) -> npt.NDArray[np.float64]:
        cfg = self.config
        if cfg.calibration:
            try:
                return load_calibration(Path(cfg.calibration)).T_cam
            except (OSError, CalibrationError) as e:
                raise ConfigError(f"camera: calibration {cfg.calibration}: {e}") from e
        if cfg.T_shelf_cam is not None:
            return np.asarray(cfg.T_shelf_cam, dtype=np.float64)
        raise ConfigError(
            "camera: no calibration: set calibration (a file from `shelfmate calibrate`) "
            "or T_shelf_cam"
        )

    def _open(self) -> None:
        rs = import_rs()
        cfg = self.config
        rs_cfg = rs.config()
        if cfg.file:
            path = Path(cfg.file)
            if not path.is_file():
                raise DeviceError(f"camera: no recording at {path}")
            rs_cfg.enable_device_from_file(str(path), repeat_playback=cfg.loop)
        elif cfg.serial:
            rs_cfg.enable_device(cfg.serial)
        rs_cfg.enable_stream(rs.stream.depth, cfg.width, cfg.height, rs.format.z16, cfg.fps)
        rs_cfg.enable_stream(rs.stream.color, cfg.width, cfg.height, rs.format.rgb8, cfg.fps)
        pipe = rs.pipeline()
        try:
            if cfg.file:
                self._set_pace(rs, rs_cfg, pipe)
            profile = pipe.start(rs_cfg)
        except RuntimeError as e:
            raise DeviceError(f"camera: cannot start {self._what()}: {e}{_hint(cfg)}") from e
        self._pipe = pipe
        device = profile.get_device()
        self.device_info = _device_info(rs, device)
        # A live camera's handle is kept for the hardware reset of a last reconnect.
        # A recording's is not: nothing resets a file, and a device handle kept across
        # playback start / stop is what crashes librealsense (#4897; a segfault at
        # cleanup was seen here, in the contract suite on a loaded machine).
        self._device = None if cfg.file else device
        self._align = rs.align(rs.stream.color)
        colour = profile.get_stream(rs.stream.color).as_video_stream_profile()
        self._intrinsics = rotate_intrinsics(_intrinsics(colour.get_intrinsics()), self._turns)

    def _set_pace(self, rs: Any, rs_cfg: Any, pipe: Any) -> None:
        """Set the recording's pace before it starts playing: ``start`` plays the
        device that ``resolve`` made. Set after ``start``, the first frames play in
        real time, and the pipeline keeps only the newest frameset of those its reader
        was too slow for (a 50 ms pause there lost the first two of three frames)."""
        playback = rs_cfg.resolve(rs.pipeline_wrapper(pipe)).get_device().as_playback()
        playback.set_real_time(self.config.real_time)

    def _close_pipe(self) -> None:
        """Stop the pipeline and drop its align now, not at some later garbage
        collection: librealsense has crashed on handles outliving their stopped
        playback pipeline (librealsense #4897, #5503). The device handle stays until
        cleanup: a reconnect's hardware reset needs the last camera opened."""
        pipe, self._pipe = self._pipe, None
        if pipe is not None:
            # Already stopped: a recording that ended, a camera unplugged.
            with contextlib.suppress(RuntimeError):
                pipe.stop()
        self._align = None

    def _what(self) -> str:
        cfg = self.config
        if cfg.file:
            return f"the recording {cfg.file}"
        return f"the camera {cfg.serial}" if cfg.serial else "the camera"

    def _capture(self) -> None:
        """The capture thread: framesets in, converted frames out, until stopped."""
        if self.config.file:
            self._play()
        else:
            self._stream()

    def _play(self) -> None:
        """A recording: every frame, watching for its end every 0.1 s."""
        wait_ms = int(1e3 * min(0.1, self.config.frame_timeout_s))
        while not self._stop.is_set():
            try:
                ok, frames = self._pipe.try_wait_for_frames(wait_ms)
            except RuntimeError as e:
                if not self._stop.is_set():
                    self._error = e
                return
            if ok:
                self._deliver(self._convert(frames))
            elif self._playback_stopped():
                # Stopped can show before the pipeline has handed over its last
                # framesets (seen on a loaded machine): wait one timeout for them.
                ok, frames = self._pipe.try_wait_for_frames(int(500 * self.config.frame_timeout_s))
                if ok:
                    self._deliver(self._convert(frames))
                    continue
                self._ended = True
                return

    def _stream(self) -> None:
        """A camera: a silent or failing one is restarted up to ``reconnect_tries``
        times (the last after a hardware reset), then CommsLost for good."""
        tries = 0
        problem: BaseException | None = None
        wait_ms = int(1e3 * self.config.frame_timeout_s)
        while not self._stop.is_set():
            ok, frames = False, None
            if self._pipe is not None:
                try:
                    ok, frames = self._pipe.try_wait_for_frames(wait_ms)
                except RuntimeError as e:  # the pipeline failed under us (unplugged)
                    if self._stop.is_set():
                        return
                    problem = e
            if ok:
                tries, problem = 0, None
                self._deliver(self._convert(frames))
                continue
            tries += 1
            if tries > self.config.reconnect_tries:
                self._error = problem or TimeoutError(
                    f"no frame in {tries} tries of {self.config.frame_timeout_s:.1f} s"
                )
                return
            problem = self._reconnect(tries) or problem
            self.reconnects += 1

    def _playback_stopped(self) -> bool:
        rs = import_rs()
        pipe = self._pipe
        if pipe is None:
            return True
        try:
            playback = pipe.get_active_profile().get_device().as_playback()
            return bool(playback.current_status() == rs.playback_status.stopped)
        except RuntimeError:
            return True

    def _reconnect(self, attempt: int) -> BaseException | None:
        """Restart the pipeline (a hardware reset before the last try); the error, if
        it could not be restarted."""
        try:
            if attempt == self.config.reconnect_tries and self._device is not None:
                self.hardware_resets += 1
                self._device.hardware_reset()  # the last camera opened, by its handle
                self._stop.wait(3.0)  # the camera re-enumerates
            self._close_pipe()
            self._open()
            return None
        except (RuntimeError, DeviceError) as e:
            self._close_pipe()
            self._stop.wait(min(1.0, self.config.frame_timeout_s))
            return e

    def _deliver(self, got: Frame) -> None:
        if self.config.file and not self.config.real_time:
            while not self._stop.is_set():  # back-pressure: every frame is read once
                try:
                    self._frames.put(got, timeout=0.05)
                    return
                except queue.Full:
                    continue
            return
        with contextlib.suppress(queue.Empty):
            self._frames.get_nowait()  # live: only the newest frame is worth reading
        self._frames.put_nowait(got)

    def _convert(self, frames: Any) -> Frame:
        t0 = time.perf_counter()
        aligned = self._align.process(frames)
        depth, colour = aligned.get_depth_frame(), aligned.get_color_frame()
        units = depth.get_units()
        z = np.asanyarray(depth.get_data())
        depth_m = z.astype(np.float32) * np.float32(units)
        depth_m[z == 0] = np.nan
        rgb = np.asanyarray(colour.get_data())
        number = int(colour.get_frame_number())
        if self._last_number is not None and number > self._last_number + 1:  # not a loop
            self.dropped_frames += number - self._last_number - 1
        self._last_number = number
        self._seq += 1
        assert self._intrinsics is not None
        frame = Frame(
            color=np.asarray(rotate_image(rgb, self._turns), dtype=np.uint8),
            depth_m=np.asarray(rotate_image(depth_m, self._turns), dtype=np.float32),
            intrinsics=self._intrinsics,
            T_shelf_cam=self._T.copy(),
            t_s=self.clock.now(),
            seq=self._seq,
            device_t_ms=float(colour.get_timestamp()),
        )
        self.convert_ms.append((time.perf_counter() - t0) * 1e3)
        return frame


def _intrinsics(ri: Any) -> Intrinsics:
    model = _DISTORTION.get(str(ri.model).split(".")[-1], "none")
    coeffs = tuple(float(c) for c in ri.coeffs)
    if model == "none" or not any(coeffs):
        model, coeffs = "none", (0.0, 0.0, 0.0, 0.0, 0.0)
    return Intrinsics(
        width=int(ri.width),
        height=int(ri.height),
        fx=float(ri.fx),
        fy=float(ri.fy),
        cx=float(ri.ppx),
        cy=float(ri.ppy),
        model=model,
        coeffs=coeffs,  # type: ignore[arg-type]
    )


def _device_info(rs: Any, device: Any) -> dict[str, str]:
    info = {}
    for key in ("name", "serial_number", "firmware_version", "usb_type_descriptor"):
        what = getattr(rs.camera_info, key)
        if device.supports(what):
            info[key] = str(device.get_info(what))
    return info


def _hint(cfg: RealSenseCameraConfig) -> str:
    if cfg.file:
        return " (is it a RealSense recording with depth and colour in this mode?)"
    return (
        "; check `shelfmate hw check`: the USB 3 cable and port, the udev rules "
        "(docs/hardware.md), and that no other program holds the camera"
    )
