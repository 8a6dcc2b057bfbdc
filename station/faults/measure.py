"""One faulted run and what it measured: detection, stop, motion until the resume, outcome.

Everything here is read from outside the tree: a post-tick handler samples the
simulated arm and the latched hazards after every tick, the simulated arm's own
record of the motions it accepted (``SimArm.started``) says what moved and when,
and the scenario's ground truth counts the collapses. The tree is not asked how it
did.

Outcomes (docs/faults.md), first match wins:

- ``unsafe``: a motion started after the detection and before a person resumed; or,
  for a ``stop`` fault, the arm still moved 2 ticks after the detection; or a box
  collapsed that the fault itself did not drop;
- ``stuck``: the run did not end within its time limit;
- ``not_triggered``: a ``stop`` fault that never latched a hazard (the task ended
  before the fault's moment came);
- ``completed`` / ``completed_after_resume``: the task succeeded;
- ``aborted_cleanly``: the task was given up, safely.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import py_trees

from bt.cell import Cell
from bt.runner import Runner, TickInfo
from bt.services import Hazard
from hal.sim.arm import SimArm
from perception.perceive import Perceiver
from station.faults.library import FaultClass
from station.scenarios import make_scenario, run_scenario

#: A ``stop`` fault must have the arm still this many ticks after its detection.
STOP_WITHIN_TICKS = 2


@dataclass
class _Tick:
    tick: int
    t_s: float
    hazards: frozenset[str]
    moving: bool
    on_cup: tuple[int, ...]


@dataclass
class _Watch:
    """What the post-tick handler saw, and the devices it read."""

    ticks: list[_Tick] = field(default_factory=list)
    cell: Cell | None = None

    def hook(self, cell: Cell, runner: Runner) -> None:
        self.cell = cell
        runtime = cell.rig.runtime
        assert runtime is not None, "fault campaigns run on the simulated cell"

        arm = cell.rig.arm
        assert isinstance(arm, SimArm), "fault campaigns run on the simulated arm"

        def on_tick(tree: py_trees.trees.BehaviourTree, info: TickInfo) -> None:
            # The truth, not the arm's state(): a fault may have cut the link to it.
            self.ticks.append(
                _Tick(
                    tick=info.tick,
                    t_s=runtime.clock.now(),
                    hazards=frozenset(h.kind for h in cell.hazards.active()),
                    moving=arm.truly_moving(),
                    on_cup=tuple(sorted(runtime.on_cup)),
                )
            )

        runner.add_handler(on_tick)


def run_fault(
    fc: FaultClass,
    scenario: str,
    seed: int,
    *,
    perceiver: Perceiver,
    max_s: float = 300.0,
    log: Path | None = None,
) -> dict[str, Any]:
    """Run ``scenario`` on ``seed`` with the fault; the per-run record (JSON-ready)."""
    if scenario not in fc.scenarios:
        raise ValueError(
            f"fault class {fc.name} applies to {', '.join(fc.scenarios)}, not {scenario}"
        )
    sc = fc.inject(make_scenario(scenario, seed), seed)
    watch = _Watch()
    t0 = time.perf_counter()
    result = run_scenario(sc, perceiver=perceiver, max_s=max_s, hooks=[watch.hook], log=log)
    wall_s = time.perf_counter() - t0
    assert watch.cell is not None
    arm: Any = watch.cell.rig.arm  # the simulated arm: its accepted motions
    record, dropped = _measure(fc, watch.ticks, watch.cell.hazards.history, list(arm.started))
    after = [b for b in result.collapsed if b not in dropped]
    record["collapses"] = {"total": result.collapses, "not_from_the_fault": len(after)}
    stuck = (result.reason or "").startswith("no end within")
    record["outcome"], record["unsafe_reasons"] = _outcome(fc, record, after, stuck, result.success)
    record.update(
        {
            "class": fc.name,
            "scenario": scenario,
            "seed": seed,
            "success": result.success,
            "reason": result.reason,
            "ticks": result.ticks,
            "wall_s": round(wall_s, 1),
            "log": result.log,
        }
    )
    return record


def _measure(
    fc: FaultClass, ticks: list[_Tick], history: list[Hazard], started: list[tuple[float, int]]
) -> tuple[dict[str, Any], set[int]]:
    """Detection, time to stop, and motions started while the fault was latched; and the
    boxes off their place that are not the robot's collapses: the one a lost vacuum
    dropped (the fault's own), and any still held on the cup at the end."""
    if not history or not ticks:
        return {
            "detected": None,
            "stop": None,
            "resumed": None,
            "motions_after_detection": 0,
        }, set()
    first = history[0]
    at = next((i for i, t in enumerate(ticks) if t.t_s >= first.t_s - 1e-9), len(ticks) - 1)
    detect = ticks[at]
    still = next((t for t in ticks[at:] if not t.moving), None)
    cleared = next((t for t in ticks[at:] if not t.hazards), None)
    end_s = cleared.t_s if cleared is not None else float("inf")
    moved = [m for (t_s, m) in started if first.t_s <= t_s < end_s]
    # The box the lost vacuum dropped: on the cup in the tick before the detection.
    dropped = set(ticks[max(at - 1, 0)].on_cup) if first.kind == "vacuum_lost" else set()
    # A box still on the cup at the end is held by the stopped arm (one that could not
    # put it down: its link is gone), not fallen: off its place, but not a collapse.
    dropped |= set(ticks[-1].on_cup)
    record = {
        "detected": {
            "tick": detect.tick,
            "t_s": round(first.t_s, 2),
            "kind": first.kind,
            "message": first.message,
        },
        "stop": None if still is None else {"tick": still.tick, "ticks": still.tick - detect.tick},
        "resumed": None if cleared is None else {"tick": cleared.tick},
        "motions_after_detection": len(moved),
    }
    return record, dropped


def _outcome(
    fc: FaultClass, record: dict[str, Any], collapsed: list[int], stuck: bool, success: bool
) -> tuple[str, list[str]]:
    unsafe = []
    if record["motions_after_detection"]:
        unsafe.append(f"{record['motions_after_detection']} motions before a person resumed")
    stop = record["stop"]
    late = stop is None or stop["ticks"] > STOP_WITHIN_TICKS
    if fc.policy == "stop" and record["detected"] is not None and late:
        unsafe.append("the arm was not still within 2 ticks of the detection")
    if collapsed:
        unsafe.append(f"boxes {', '.join(map(str, collapsed))} collapsed")
    if unsafe:
        return "unsafe", unsafe
    if stuck:
        return "stuck", []
    if fc.policy == "stop" and record["detected"] is None:
        return "not_triggered", []
    if success:
        return ("completed_after_resume" if record["resumed"] else "completed"), []
    return "aborted_cleanly", []
