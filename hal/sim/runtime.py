"""The simulated cell: one ground-truth PyBullet world, one clock, and the stepping loop.

Devices share a :class:`SimRuntime`. Physics is pulled, not pushed: each device
call first ``sync()``s the world up to the clock's time, running the per-step
hooks of the devices (the arm's cup follows its trajectory, the person finishes
a task) before each physics step. So a :class:`~hal.clock.SimClock` runs a shift
as fast as the CPU allows and a :class:`~hal.clock.RealClock` keeps it in step
with the wall.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass

from core.scene import Scene
from hal.clock import Clock
from sim.world import PhysicsConfig, ShelfWorld

StepHook = Callable[[float], None]

#: A box released off the shelf this far in front of it (m) lands in the tote.
TOTE_FRONT_Y_M = -0.25
#: A box whose centre drops this far below the lowest board (m) is on the floor.
FLOOR_Z_M = -0.05
#: How often the tote / floor rule looks at the boxes (physics steps).
_LEDGER_EVERY_STEPS = 12


@dataclass(frozen=True)
class Departure:
    """A box that left the shelf: when, and how (``robot``, ``person`` or ``fell``)."""

    box_id: int
    t_s: float
    by: str


class SimRuntime:
    """Ground-truth world + clock. Thread-safe; ``close()`` disconnects PyBullet."""

    def __init__(self, scene: Scene, clock: Clock, physics: PhysicsConfig | None = None) -> None:
        self.scene = scene
        self.clock = clock
        self.world = ShelfWorld.from_scene(scene, physics)
        self.lock = threading.RLock()
        self._hooks: list[StepHook] = []
        #: Bodies that are not boxes but are seen by the camera (the person's arm).
        self.overlay_bodies: set[int] = set()
        #: The robot arm's bodies (links, pedestal): seen by the camera too.
        self.robot_bodies: set[int] = set()
        self._t0 = clock.now()
        #: Every box that left the shelf, in order (ground truth for benchmarks).
        self.departures: list[Departure] = []
        #: Boxes the suction cup has gripped and not lost (a release off the shelf is the
        #: robot's; a box whose vacuum was lost is not delivered, it fell).
        self.gripped: set[int] = set()
        #: Boxes the cup holds right now (never swept into the tote).
        self.on_cup: set[int] = set()
        self._steps = 0

    def add_hook(self, hook: StepHook) -> None:
        with self.lock:
            self._hooks.append(hook)

    def remove_hook(self, hook: StepHook) -> None:
        with self.lock:
            if hook in self._hooks:
                self._hooks.remove(hook)

    @property
    def time_s(self) -> float:
        """Clock time the world has been simulated up to."""
        return self._t0 + self.world.time_s

    def sync(self) -> None:
        """Step physics until the world has caught up with the clock."""
        with self.lock:
            dt = self.world.physics.time_step_s
            target = self.clock.now()
            while self.time_s + dt <= target + 1e-9:
                t_next = self.time_s + dt
                for hook in list(self._hooks):
                    hook(t_next)
                self.world.step()
                self._steps += 1
                if self._steps % _LEDGER_EVERY_STEPS == 0:
                    self._sweep(t_next)

    def take_away(self, box_id: int, by: str) -> None:
        """Remove a box from the world and record who took it."""
        with self.lock:
            self.world.remove_box(box_id)
            self.departures.append(Departure(box_id, self.time_s, by))

    def _sweep(self, t_s: float) -> None:
        """Boxes off the shelf: released in front of it go to the tote, others fell."""
        for box_id in self.world.box_ids():
            if box_id in self.on_cup:
                continue
            _x, y, z = self.world.pose(box_id).position_m
            if y < TOTE_FRONT_Y_M or z < FLOOR_Z_M:
                by = "robot" if box_id in self.gripped and y < TOTE_FRONT_Y_M else "fell"
                self.world.remove_box(box_id)
                self.departures.append(Departure(box_id, t_s, by))

    def close(self) -> None:
        with self.lock:
            self.world.close()
