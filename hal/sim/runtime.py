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

from hal.clock import Clock
from sim.scene import Scene
from sim.world import PhysicsConfig, ShelfWorld

StepHook = Callable[[float], None]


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
        self._t0 = clock.now()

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

    def close(self) -> None:
        with self.lock:
            self.world.close()
