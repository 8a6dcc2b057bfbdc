"""The tick loop: services between ticks, one tick, the post-tick handlers, the clock.

In lockstep mode (a :class:`~hal.clock.SimClock`) each tick advances the clock by
one period and the loop runs as fast as the machine allows; in real time it
sleeps to the next period. Between two ticks the loop waits for worker jobs that
are due and lets the camera stream capture, so ``update()`` never waits. Each
tick's wall-clock duration is recorded.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import py_trees

from bt.cell import Cell
from hal.clock import SimClock


@dataclass(frozen=True)
class TickInfo:
    """What post-tick handlers get: tick number, clock time, wall duration (ms)."""

    tick: int
    t_s: float
    duration_ms: float


@dataclass
class RunStats:
    ticks: int = 0
    durations_ms: list[float] = field(default_factory=list)
    late_ticks: int = 0

    def p(self, q: float) -> float:
        return float(np.percentile(self.durations_ms, q)) if self.durations_ms else 0.0


TickHandler = Callable[[py_trees.trees.BehaviourTree, TickInfo], None]


class Runner:
    """Ticks a tree on a cell at ``cell.config.tick_hz``."""

    def __init__(
        self, cell: Cell, tree: py_trees.trees.BehaviourTree, *, paced: bool = False
    ) -> None:
        """``paced``: on a simulated clock, also keep ticks in step with the wall (a live
        view); decisions stay those of lockstep."""
        self.cell = cell
        self.tree = tree
        self.paced = paced
        self.stats = RunStats()
        self.handlers: list[TickHandler] = []
        self._stop = False

    def add_handler(self, handler: TickHandler) -> None:
        self.handlers.append(handler)

    def stop(self) -> None:
        """Ask the loop to end after the current tick (thread-safe)."""
        self._stop = True

    def tick_once(self) -> TickInfo:
        cell = self.cell
        cell.workers.barrier()
        cell.rig.sync()  # a simulated world moves on between ticks, as the real one does
        cell.stream.service()
        t0 = time.perf_counter()
        self.tree.tick()
        dt_ms = (time.perf_counter() - t0) * 1e3
        self.stats.ticks += 1
        self.stats.durations_ms.append(dt_ms)
        info = TickInfo(self.stats.ticks, cell.clock.now(), dt_ms)
        for handler in self.handlers:
            handler(self.tree, info)
        return info

    def run(self, until: Callable[[], bool], *, max_s: float) -> RunStats:
        """Tick until ``until()`` is true, ``stop()`` is called, or ``max_s`` of clock time."""
        clock, period = self.cell.clock, self.cell.config.period_s
        t_end = clock.now() + max_s
        next_wall = time.perf_counter()
        while not self._stop and not until() and clock.now() < t_end:
            self.tick_once()
            next_wall += period
            stall_s = self._injected_stall_s()
            if isinstance(clock, SimClock):
                clock.advance(period + stall_s)  # the world goes on without the tree
                if not self.paced:
                    continue
            elif stall_s:
                time.sleep(stall_s)
            delay = next_wall - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            else:
                self.stats.late_ticks += 1
                next_wall = time.perf_counter()
        return self.stats

    def _injected_stall_s(self) -> float:
        """The injected late tick (``CellConfig.stall_after_ticks``): once, after it."""
        cfg = self.cell.config
        return cfg.stall_s if self.stats.ticks == cfg.stall_after_ticks else 0.0
