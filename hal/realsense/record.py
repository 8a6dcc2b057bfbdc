"""Recordings of frames in the D455's own format, for the driver to play back.

:func:`record_frames` streams frames (the simulator's, or any others) through a
pyrealsense2 ``software_device`` that has the D455's sensors, stream profiles and
depth units, into ``rs.recorder``: a ``.db3`` file (pyrealsense2 2.59 writes no other
format) that ``RealSenseCamera(file=...)`` plays through the same pipeline code as a
camera. The frames are turned back from upright to the sensor's landscape image, as
a camera mounted on its side sees them; the camera pose goes beside the recording as
a calibration file (a recording, like a camera, carries no pose).
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from core.calibration import Calibration, as_rows
from core.camera import Intrinsics
from core.frames import Frame
from hal.realsense.camera import D455_FPS, import_rs
from hal.realsense.rotation import quarter_turns, rotate_image, rotate_intrinsics

#: The D455's depth unit (metres per z16 step) as it ships.
D455_DEPTH_UNITS_M = 0.001
_MODEL = {
    "none": "none",
    "brown_conrady": "brown_conrady",
    "inverse_brown_conrady": "inverse_brown_conrady",
}


def calibration_path(recording: Path) -> Path:
    """Where :func:`record_frames` puts the recording's calibration."""
    return recording.with_suffix(".calibration.json")


def record_frames(
    path: Path,
    frames: Iterable[Frame],
    *,
    fps: int = 30,
    rotation_deg: int = 90,
    depth_units_m: float = D455_DEPTH_UNITS_M,
    serial: str = "SIM-D455",
    frame_numbers: Sequence[int] | None = None,
) -> int:
    """Record ``frames`` (upright, as the driver hands them out) to ``path`` (``.db3``).

    ``rotation_deg`` is the mount's (the driver's setting): the images are turned
    back by it. ``frame_numbers``: the device frame numbers to stamp (gaps are frames
    the camera dropped); default 1, 2, 3 ... Returns the number of frames recorded.
    Also writes the calibration (the first frame's pose) to :func:`calibration_path`.
    """
    rs = import_rs()
    if fps not in D455_FPS:
        raise ValueError(f"fps must be one of {D455_FPS}, got {fps!r}")
    turns = quarter_turns(rotation_deg)
    frames = list(frames)
    if not frames:
        raise ValueError("record_frames needs at least one frame")
    numbers = list(frame_numbers) if frame_numbers is not None else list(range(1, len(frames) + 1))
    if len(numbers) != len(frames) or numbers != sorted(set(numbers)):
        raise ValueError("frame_numbers must be increasing, one per frame")
    k = rotate_intrinsics(frames[0].intrinsics, -turns % 4)
    path.unlink(missing_ok=True)
    device, depth_sensor, colour_sensor, profiles = _software_d455(rs, k, fps, depth_units_m)
    device.register_info(rs.camera_info.serial_number, serial)
    recorder = rs.recorder(str(path), device)
    sensors = recorder.query_sensors()
    for s in sensors:
        s.open(s.get_stream_profiles())
    for s in sensors:
        s.start(lambda f: None)
    period_ms = 1000.0 / fps
    for frame, number in zip(frames, numbers, strict=True):
        z = _z16(rotate_image(frame.depth_m, -turns % 4), depth_units_m)
        rgb = rotate_image(frame.color, -turns % 4)
        t_ms = number * period_ms
        _push(rs, depth_sensor, profiles[0], z, t_ms=t_ms, number=number, units=depth_units_m)
        _push(rs, colour_sensor, profiles[1], rgb, t_ms=t_ms, number=number)
        time.sleep(0.002)  # the recorder writes on its own thread
    for s in sensors:
        s.stop()
    for s in sensors:
        s.close()
    del recorder, sensors  # the file is complete once the recorder is released
    Calibration(
        T_shelf_cam=as_rows(frames[0].T_shelf_cam),
        intrinsics=frames[0].intrinsics,
        source={"camera": f"recorded with the frames of {path.name}"},
    ).save(calibration_path(path))
    return len(frames)


def _software_d455(rs: Any, k: Intrinsics, fps: int, depth_units_m: float) -> tuple[Any, ...]:
    device = rs.software_device()
    device.register_info(rs.camera_info.name, "Intel RealSense D455 (software device)")
    depth_sensor = device.add_sensor("Stereo Module")
    colour_sensor = device.add_sensor("RGB Camera")
    profiles = []
    for uid, (sensor, kind, fmt, bpp) in enumerate(
        (
            (depth_sensor, rs.stream.depth, rs.format.z16, 2),
            (colour_sensor, rs.stream.color, rs.format.rgb8, 3),
        )
    ):
        vs = rs.video_stream()
        vs.type, vs.index, vs.uid = kind, 0, uid
        vs.width, vs.height, vs.fps, vs.bpp, vs.fmt = k.width, k.height, fps, bpp, fmt
        vs.intrinsics = _rs_intrinsics(rs, k)
        profiles.append(sensor.add_video_stream(vs).as_video_stream_profile())
    depth_sensor.add_read_only_option(rs.option.depth_units, depth_units_m)
    # Depth is rendered in the colour camera's geometry: the two streams coincide.
    same = rs.extrinsics()
    same.rotation, same.translation = [1, 0, 0, 0, 1, 0, 0, 0, 1], [0, 0, 0]
    profiles[0].register_extrinsics_to(profiles[1], same)
    return device, depth_sensor, colour_sensor, profiles


def _rs_intrinsics(rs: Any, k: Intrinsics) -> Any:
    ri = rs.intrinsics()
    ri.width, ri.height, ri.fx, ri.fy, ri.ppx, ri.ppy = k.width, k.height, k.fx, k.fy, k.cx, k.cy
    ri.model = getattr(rs.distortion, _MODEL[k.model])
    ri.coeffs = list(k.coeffs)
    return ri


def _z16(depth_m: np.ndarray, units_m: float) -> np.ndarray:
    """Metres (NaN: no depth) to the sensor's z16 steps (0: no depth)."""
    steps = np.round(np.nan_to_num(depth_m, nan=0.0) / units_m)
    return np.asarray(np.clip(steps, 0, 65535), dtype=np.uint16)


def _push(
    rs: Any,
    sensor: Any,
    profile: Any,
    pixels: np.ndarray,
    *,
    t_ms: float,
    number: int,
    units: float | None = None,
) -> None:
    """One frame into a software sensor (``units``: a depth frame's metres per step)."""
    bpp = pixels.itemsize * (pixels.shape[2] if pixels.ndim == 3 else 1)
    f = rs.software_video_frame()
    f.pixels = np.ascontiguousarray(pixels)
    f.stride, f.bpp = pixels.shape[1] * bpp, bpp
    f.timestamp, f.domain = t_ms, rs.timestamp_domain.hardware_clock
    f.frame_number, f.profile = number, profile
    if units is not None:
        f.depth_units = units
    sensor.on_video_frame(f)
