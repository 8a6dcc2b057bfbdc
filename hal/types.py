"""Plain, typed values that cross the HAL: poses, device states, camera frames.

All positions are metres in the shelf frame unless the name says otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from sim.camera import Intrinsics


@dataclass(frozen=True)
class Pose:
    """A TCP pose: position (m, shelf frame) and orientation quaternion (x, y, z, w)."""

    position_m: tuple[float, float, float]
    quat_xyzw: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)


@dataclass(frozen=True)
class ArmState:
    """What the arm reports: joint angles, TCP pose, motion and fault flags."""

    t_s: float
    q_rad: tuple[float, ...]
    tcp: Pose
    moving: bool
    motion_id: int
    fault: str | None = None


@dataclass(frozen=True)
class SuctionState:
    """Vacuum on or off, and whether the cup is holding something."""

    t_s: float
    vacuum_on: bool
    holding: bool
    held_box: int | None = None
    fault: str | None = None


@dataclass(frozen=True, eq=False)
class Frame:
    """An aligned RGB-D frame.

    Attributes:
        color: (H, W, 3) uint8 RGB.
        depth_m: (H, W) float32 z-depth in metres; NaN where the sensor has no depth.
        intrinsics: of both images (depth is aligned to colour).
        T_shelf_cam: 4x4 pose of the optical frame (x right, y down, z forward) in the
            shelf frame, from calibration.
        t_s: capture time on the device's clock.
        seq: frame sequence number, strictly increasing per camera.
    """

    color: npt.NDArray[np.uint8]
    depth_m: npt.NDArray[np.float32]
    intrinsics: Intrinsics
    T_shelf_cam: npt.NDArray[np.float64]
    t_s: float
    seq: int


@dataclass(frozen=True)
class OperatorTask:
    """A task given to the person: extract or hold a box."""

    kind: str  # "extract" | "hold"
    box_id: int  # the id the system asked for
    start_s: float
    done_s: float
    world_box: int | None = None  # the box the person actually handles (simulation only)


@dataclass(frozen=True)
class OperatorState:
    """What the simulated person is doing."""

    t_s: float
    task: OperatorTask | None
    holding: int | None
    pointing_at: int | None
    done: tuple[OperatorTask, ...] = ()
    told: tuple[Utterance, ...] = ()


@dataclass(frozen=True)
class Utterance:
    """A sentence the person said, and when."""

    t_s: float
    text: str
