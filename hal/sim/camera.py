"""Simulated RGB-D camera: TinyRenderer colour + depth of the ground-truth world.

Streams lazily: ``read_latest()`` captures a new frame when the last one is at
least one frame period old, as a camera streaming at ``fps`` would have. Depth
noise follows the stereo model sigma_z = z^2 * subpixel / (fx * baseline) with
D455 values, quantised to 1 mm, plus optional holes (NaN). Faults: dropped frames
(every n-th capture raises FrameDropped) and a stream that freezes after n
frames (frames stop coming, so ``read_latest`` raises StaleFrameError).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import numpy.typing as npt

from core.calibration import perturbed
from core.camera import CameraPose, Intrinsics
from core.frames import Frame
from hal.errors import ConfigError, FrameDropped, NoFrameError, StaleFrameError
from hal.faults import FaultConfig
from hal.interfaces import RGBDCamera
from hal.sim.runtime import SimRuntime
from sim.camera import render

#: Segmentation value for pixels of the person's pointing arm.
ARM_SEGMENT = -2
#: Segmentation value for pixels of the robot arm.
ROBOT_SEGMENT = -3


@dataclass(frozen=True, kw_only=True)
class DepthNoiseConfig:
    """Stereo depth noise (defaults: a D455, 95 mm baseline, 0.08 px subpixel error)."""

    subpixel_px: float = 0.08
    baseline_m: float = 0.095
    quantum_m: float = 0.001
    hole_fraction: float = 0.0

    def __post_init__(self) -> None:
        if self.subpixel_px < 0 or self.baseline_m <= 0 or self.quantum_m < 0:
            raise ConfigError("subpixel_px >= 0, baseline_m > 0, quantum_m >= 0")
        if not 0 <= self.hole_fraction < 1:
            raise ConfigError(f"hole_fraction must be within [0, 1), got {self.hole_fraction}")


@dataclass(frozen=True, kw_only=True)
class SimCameraConfig:
    intrinsics: Intrinsics = field(default_factory=Intrinsics)
    pose: CameraPose = field(default_factory=CameraPose)
    fps: float = 15.0
    seed: int = 0
    shadow: bool = False  # TinyRenderer's shadows double the render time (~75 -> ~150 ms)
    noise: DepthNoiseConfig = field(default_factory=DepthNoiseConfig)
    #: How far the calibrated pose (what frames carry as T_shelf_cam) is from the true
    #: one (what is rendered): this far in a direction and turned this much about an
    #: axis, both drawn from ``seed``. Zero for an exact pose.
    calibration_error_m: float = 0.003
    calibration_error_deg: float = 0.2
    #: A calibration's T_shelf_cam (rows) to report instead (the error settings then
    #: do not apply): a station running the simulator with its calibration file.
    calibrated_T_shelf_cam: tuple[tuple[float, ...], ...] | None = None
    drop_every_n: int | None = None
    #: Injected burst: the captures after this many are dropped, ``drop_burst_frames``
    #: of them in a row.
    drop_burst_after: int | None = None
    drop_burst_frames: int = 5
    freeze_after_frames: int | None = None
    #: Injected bump: after this many frames the camera sits ``bump_m`` (shelf frame)
    #: from where it was, looking as before, while its frames still carry the old pose
    #: (someone knocked the mount; the calibration no longer holds).
    bump_after_frames: int | None = None
    bump_m: tuple[float, float, float] = (0.03, 0.0, 0.02)
    faults: FaultConfig = field(default_factory=FaultConfig)

    def __post_init__(self) -> None:
        if not self.fps > 0:
            raise ConfigError(f"fps must be > 0, got {self.fps}")
        if not (0 <= self.calibration_error_m <= 0.1 and 0 <= self.calibration_error_deg <= 5):
            raise ConfigError(
                "calibration_error_m must be within [0, 0.1] and calibration_error_deg within "
                f"[0, 5], got {self.calibration_error_m}, {self.calibration_error_deg}"
            )
        if self.drop_every_n is not None and self.drop_every_n < 1:
            raise ConfigError("drop_every_n must be >= 1")
        if self.freeze_after_frames is not None and self.freeze_after_frames < 0:
            raise ConfigError("freeze_after_frames must be >= 0")
        if self.drop_burst_after is not None and self.drop_burst_after < 0:
            raise ConfigError("drop_burst_after must be >= 0")
        if self.drop_burst_frames < 1:
            raise ConfigError("drop_burst_frames must be >= 1")
        if self.bump_after_frames is not None and self.bump_after_frames < 0:
            raise ConfigError("bump_after_frames must be >= 0")
        if len(self.bump_m) != 3 or max(abs(v) for v in self.bump_m) > 0.2:
            raise ConfigError(f"bump_m must be 3 offsets within 0.2 m, got {self.bump_m!r}")


class SimCamera(RGBDCamera):
    """A camera looking at the simulated shelf."""

    needs = ("runtime",)
    simulated = True

    def __init__(self, config: SimCameraConfig, runtime: SimRuntime) -> None:
        super().__init__(config.faults)
        self.config = config
        self.runtime = runtime
        self._rng = np.random.default_rng(config.seed)
        #: The true pose (rendered) and the calibrated one (what frames carry).
        self.T_true = config.pose.T_shelf_cam()
        self._T = perturbed(
            self.T_true,
            config.calibration_error_m,
            config.calibration_error_deg,
            np.random.default_rng([config.seed, 7]),
        )
        if config.calibrated_T_shelf_cam is not None:
            self._T = np.array(config.calibrated_T_shelf_cam, dtype=np.float64)
        self._last: Frame | None = None
        self._last_truth: npt.NDArray[np.int32] | None = None
        self._captures = 0
        self._seq = 0

    def _on_cleanup(self) -> None:
        self._last, self._last_truth = None, None

    def read(self) -> Frame:
        with self._lock:
            self._require_active("read")
            return self._capture()

    def read_latest(self, max_age_s: float) -> Frame:
        with self._lock:
            self._require_active("read_latest")
            now = self.runtime.clock.now()
            last = self._last
            if (last is None or now - last.t_s >= 1.0 / self.config.fps) and not self._frozen():
                last = self._capture()
            if last is None:
                raise NoFrameError("camera: no frame captured yet")
            age = now - last.t_s
            if age > max_age_s:
                raise StaleFrameError(
                    f"camera: newest frame is {age:.3f} s old (max {max_age_s:.3f} s)"
                )
            return last

    def truth(self) -> npt.NDArray[np.int32]:
        """Box id per pixel of the last frame (0 background, ARM_SEGMENT the person's arm)."""
        with self._lock:
            if self._last_truth is None:
                raise NoFrameError("camera: no frame captured yet")
            return self._last_truth

    # --- internals ---------------------------------------------------------------
    def _frozen(self) -> bool:
        n = self.config.freeze_after_frames
        return n is not None and self._seq >= n

    def _capture(self) -> Frame:
        self._captures += 1
        n = self.config.drop_every_n
        if n is not None and self._captures % n == 0:
            raise FrameDropped(f"camera: frame {self._captures} dropped (injected)")
        b = self.config.drop_burst_after
        if b is not None and b < self._captures <= b + self.config.drop_burst_frames:
            raise FrameDropped(f"camera: frame {self._captures} dropped (injected burst)")
        if self._frozen():
            if self._last is None:
                raise NoFrameError("camera: stream frozen before the first frame (injected)")
            return self._last  # a frozen stream hands out its old frame
        self.runtime.sync()
        with self.runtime.lock:
            r = render(
                self.runtime.world,
                self.config.intrinsics,
                self._pose_now(),
                shadow=self.config.shadow,
            )
            truth = self._truth(r.segmentation)
        self._seq += 1
        frame = Frame(
            color=r.rgb,
            depth_m=self._noisy(r.depth_m),
            intrinsics=self.config.intrinsics,
            T_shelf_cam=self._T.copy(),
            t_s=self.runtime.clock.now(),
            seq=self._seq,
        )
        self._last, self._last_truth = frame, truth
        return frame

    def _pose_now(self) -> CameraPose:
        """Where the camera is: its pose, or the bumped one once the bump happened."""
        cfg = self.config
        if cfg.bump_after_frames is None or self._seq < cfg.bump_after_frames:
            return cfg.pose
        d = np.asarray(cfg.bump_m)
        return replace(
            cfg.pose,
            eye_m=tuple((np.asarray(cfg.pose.eye_m) + d).tolist()),
            target_m=tuple((np.asarray(cfg.pose.target_m) + d).tolist()),
        )

    def _truth(self, seg: npt.NDArray[np.int32]) -> npt.NDArray[np.int32]:
        out = np.zeros_like(seg)
        for body, box_id in self.runtime.world.box_of_body().items():
            out[seg == body] = box_id
        for body in self.runtime.overlay_bodies:
            out[seg == body] = ARM_SEGMENT
        for body in self.runtime.robot_bodies:
            out[seg == body] = ROBOT_SEGMENT
        return out

    def _noisy(self, depth: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
        nz = self.config.noise
        k = self.config.intrinsics
        sigma = depth.astype(np.float64) ** 2 * nz.subpixel_px / (k.fx * nz.baseline_m)
        d = depth + self._rng.standard_normal(depth.shape) * np.nan_to_num(sigma)
        if nz.quantum_m > 0:
            d = np.round(d / nz.quantum_m) * nz.quantum_m
        if nz.hole_fraction > 0:
            d[self._rng.random(depth.shape) < nz.hole_fraction] = np.nan
        return d.astype(np.float32)
