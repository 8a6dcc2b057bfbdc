"""The base of every shelfmate behaviour: the cell, blackboard keys, failure reasons."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import py_trees
from py_trees.common import Access

from bt.cell import Cell

#: Every mission key on the blackboard, with its initial value.
KEYS: dict[str, Any] = {
    "request": None,  # the person's request (text) not yet grounded
    "goal": None,  # bt.mission.Goal: what was asked, grounded
    "scene": None,  # the newest perceived core.scene.Scene
    "scene_fresh": False,  # True until a plan has used that scene
    "point": None,  # the pointed point (shelf frame, m) of the newest frame, or None
    "pointing": None,  # the newest frame's PointingResult (its ray), or None
    "in_front": (),  # box faces the newest look saw in front of the shelf (m), not in scene
    "plan": None,  # plan.tasks.ExecPlan being executed
    "accepted": None,  # the person's share of the work they accepted
    "roles": None,  # who may work now (overrides the config after a refusal)
    "inbox": [],  # what the person said that nobody consumed yet
    "resume": False,  # a person asked to resume
    "replan": False,  # the shelf is not as planned: plan again
    "failure": None,  # why the current task failed
}


def reset_blackboard() -> None:
    """Fresh mission keys (a new tree)."""
    py_trees.blackboard.Blackboard.clear()
    client = py_trees.blackboard.Client(name="setup")
    for key, value in KEYS.items():
        client.register_key(key, access=Access.WRITE)
        client.set(key, list(value) if isinstance(value, list) else value)


class CellBehaviour(py_trees.behaviour.Behaviour):
    """A behaviour with the cell and write access to the mission keys it names."""

    keys: Iterable[str] = ()

    def __init__(self, name: str, cell: Cell) -> None:
        super().__init__(name)
        self.cell = cell
        self.bb = self.attach_blackboard_client(name=name)
        for key in self.keys:
            self.bb.register_key(key, access=Access.WRITE)

    def fail(self, reason: str) -> py_trees.common.Status:
        """FAILURE with a reason a person can read (feedback and ``failure``)."""
        self.feedback_message = reason
        if "failure" in self.keys:
            self.bb.failure = reason
        return py_trees.common.Status.FAILURE

    def now(self) -> float:
        return self.cell.clock.now()
