"""Plain, typed values that cross the HAL: poses, device states, camera frames.

All positions are metres in the shelf frame unless the name says otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass

from core.frames import Pose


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
