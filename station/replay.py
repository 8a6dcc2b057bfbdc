"""Replay: run the tree again on the replay HAL of a recorded shift; compare decisions.

The tree is rebuilt with the recorded configuration and ticked on a simulated
clock at the recorded rate, as many ticks as were recorded; kiosk inputs are
fed in at their ticks. The decisions it takes (tasks, plans, what it said and
asked, work, faults) are compared, in order, with the recorded ones.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import py_trees

from bt.cell import Cell, CellConfig
from bt.recording import ShiftLog
from bt.runner import Runner
from bt.tree import build_tree
from core.scene import Scene
from hal.clock import SimClock
from hal.factory import Rig
from hal.sim.arm import SimArm, SimArmConfig
from hal.sim.runtime import SimRuntime
from logbook.replay import (
    Recording,
    ReplayCamera,
    ReplayOperator,
    ReplaySuction,
    decision,
    load_recording,
)
from perception.perceive import Perceiver

Alter = Callable[[Recording], None]


def replay(
    path: str | Path, *, perceiver: Perceiver | None = None, alter: Alter | None = None
) -> dict[str, Any]:
    """Replay a log; ``alter`` may change the recorded inputs first (to test the check)."""
    rec = load_recording(path)
    if alter is not None:
        alter(rec)
    c = rec.cell_config
    config = CellConfig(
        roles=c.get("roles", "shared"),
        extract_kind=c.get("extract_kind", "extract"),
        holder=c.get("holder", "robot"),
        tick_hz=float(c.get("tick_hz", 10.0)),
    )
    clock = SimClock()
    runtime = SimRuntime(Scene(boxes=()), clock)  # the arm is re-simulated; no boxes
    devices = {
        "camera": ReplayCamera(rec.frames, clock),
        "arm": SimArm(SimArmConfig(), runtime),
        "suction": ReplaySuction(rec.suction, clock),
        "operator": ReplayOperator(rec.operator, rec.heard, clock),
    }
    inputs = list(rec.inputs)
    with Rig(devices, clock, runtime) as rig:
        cell = Cell(rig, config, perceiver)
        tree = build_tree(cell)
        runner = Runner(cell, tree)
        log = ShiftLog(cell)
        runner.add_handler(log)
        try:
            for _ in range(rec.ticks):
                now = clock.now()
                while inputs and inputs[0][0] <= now + 1e-6:
                    _, kind, text = inputs.pop(0)
                    cell.inputs.put((kind, text))
                runner.tick_once()
                clock.advance(config.period_s)
        finally:
            cell.close()
            py_trees.blackboard.Blackboard.clear()
    replayed = [d for d in (decision(t, p) for t, p in log.events) if d is not None]
    return compare(rec.decisions, replayed, ticks=rec.ticks, complete=rec.complete)


def compare(
    recorded: list[tuple[Any, ...]], replayed: list[tuple[Any, ...]], *, ticks: int, complete: bool
) -> dict[str, Any]:
    """Decisions matched in order; the first divergence, if any."""
    same = 0
    for a, b in zip(recorded, replayed, strict=False):
        if a != b:
            break
        same += 1
    n = max(len(recorded), len(replayed))
    first = None
    if same < n:
        first = {
            "index": same,
            "recorded": list(recorded[same]) if same < len(recorded) else None,
            "replayed": list(replayed[same]) if same < len(replayed) else None,
        }
    return {
        "ticks": ticks,
        "log_complete": complete,
        "decisions_recorded": len(recorded),
        "decisions_replayed": len(replayed),
        "matching": same,
        "reproduced": round(same / n, 4) if n else 1.0,
        "diverged": first is not None,
        "first_divergence": first,
    }
