"""A camera that plays RGB-D frames from a file: a cell without a camera, and tests.

The file is a NumPy ``.npz`` written by :func:`save_frames`: ``color`` (N, H, W, 3)
uint8, ``depth_m`` (N, H, W) float32, ``T_shelf_cam`` (4, 4) and ``intrinsics`` (a
JSON string of :meth:`core.camera.Intrinsics.to_dict`). Frames come out at ``fps`` on
the rig's clock, each with a new sequence number, looping over the file or, with
``loop = false``, ending with :class:`~hal.errors.NoFrameError` as a stream that
stopped. It is not simulated: a rig with it runs on the wall clock.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from core.camera import Intrinsics
from core.frames import Frame
from hal.clock import Clock
from hal.errors import ConfigError, DeviceError, NoFrameError, StaleFrameError
from hal.faults import FaultConfig
from hal.interfaces import RGBDCamera


@dataclass(frozen=True, kw_only=True)
class FileCameraConfig:
    """Where the frames are and how fast they play."""

    path: str = ""
    fps: float = 5.0
    loop: bool = True
    faults: FaultConfig = field(default_factory=FaultConfig)

    def __post_init__(self) -> None:
        if not self.path:
            raise ConfigError("path must name an .npz file of frames (hal.files.camera)")
        if not self.fps > 0:
            raise ConfigError(f"fps must be > 0, got {self.fps}")


class FileCamera(RGBDCamera):
    """Frames from an ``.npz`` file, in order, at ``fps``."""

    needs = ("clock",)

    def __init__(self, config: FileCameraConfig, clock: Clock) -> None:
        super().__init__(config.faults)
        self.config = config
        self.clock = clock
        self._color: npt.NDArray[np.uint8] | None = None
        self._depth: npt.NDArray[np.float32] | None = None
        self._k = Intrinsics()
        self._T = np.eye(4)
        self._seq = 0
        self._last: Frame | None = None

    def _on_configure(self) -> None:
        path = Path(self.config.path)
        try:
            with np.load(path, allow_pickle=False) as data:
                color, depth = data["color"], data["depth_m"]
                self._k = Intrinsics.from_dict(json.loads(str(data["intrinsics"])))
                self._T = np.asarray(data["T_shelf_cam"], dtype=np.float64)
        except (OSError, KeyError, ValueError, TypeError) as e:
            raise DeviceError(f"camera: cannot read frames from {path}: {e}") from e
        if color.ndim != 4 or depth.shape != color.shape[:3] or not len(color):
            raise DeviceError(f"camera: {path} holds no aligned colour and depth frames")
        self._color, self._depth = color.astype(np.uint8), depth.astype(np.float32)

    def _on_cleanup(self) -> None:
        self._color, self._depth, self._last = None, None, None

    def read(self) -> Frame:
        with self._lock:
            self._require_active("read")
            return self._next()

    def read_latest(self, max_age_s: float) -> Frame:
        with self._lock:
            self._require_active("read_latest")
            now = self.clock.now()
            last = self._last
            if last is None or now - last.t_s >= 1.0 / self.config.fps:
                try:
                    last = self._next()
                except NoFrameError:
                    if last is None:
                        raise
            age = now - last.t_s
            if age > max_age_s:
                raise StaleFrameError(
                    f"camera: newest frame is {age:.3f} s old (max {max_age_s:.3f} s)"
                )
            return last

    def _next(self) -> Frame:
        assert self._color is not None
        assert self._depth is not None
        n = len(self._color)
        if self._seq >= n and not self.config.loop:
            raise NoFrameError(f"camera: the file's {n} frames are over")
        i = self._seq % n
        self._seq += 1
        self._last = Frame(
            color=self._color[i],
            depth_m=self._depth[i],
            intrinsics=self._k,
            T_shelf_cam=self._T.copy(),
            t_s=self.clock.now(),
            seq=self._seq,
        )
        return self._last


def save_frames(path: Path, frames: Sequence[Frame]) -> None:
    """Write frames (one camera: same intrinsics and pose) for :class:`FileCamera`."""
    if not frames:
        raise ValueError("save_frames needs at least one frame")
    np.savez_compressed(
        path,
        color=np.stack([f.color for f in frames]),
        depth_m=np.stack([f.depth_m for f in frames]),
        T_shelf_cam=np.asarray(frames[0].T_shelf_cam, dtype=np.float64),
        intrinsics=json.dumps(frames[0].intrinsics.to_dict()),
    )
