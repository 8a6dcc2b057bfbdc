"""The shelfmate tree.

::

    shelfmate (sequence, no memory: every tick from the top)
    ├── read inputs            stop / resume at once; sentences to the inbox
    ├── check hazards          arm / suction faults, stale frames, unexpected motion
    └── guard (priority)
        ├── safety stop        [hazard latched?] -> [hold still until resumed]
        └── task (selector, memory)
            ├── do task (sequence, memory)
            │   ├── recover            a box left on the cup goes to the drop zone; home
            │   ├── await request
            │   ├── perceive
            │   ├── disambiguate       ask / ask to point, wait for the answer
            │   ├── replan loop
            │   │   └── plan and execute (sequence, memory)
            │   │       ├── put away what is held (after a failed plan), home
            │   │       ├── the person puts away what they hold (after a failed plan)
            │   │       ├── perceive (reuse a fresh scene)
            │   │       ├── check what was pointed at (the ray again, the arm lowered)
            │   │       ├── check what is left of the target (a box left in its front)
            │   │       ├── plan (BRG in the planning process)
            │   │       ├── allocate roles (say who does what, wait for OK)
            │   │       ├── build execution
            │   │       └── execute        robot lane || person lane (built per plan)
            │   ├── retreat home
            │   └── report done
            └── report failure
"""

from __future__ import annotations

import py_trees

from bt.base import reset_blackboard
from bt.cell import Cell
from bt.mission import (
    Allocate,
    AwaitRequest,
    CheckPointing,
    CheckRemainder,
    Disambiguate,
    Perceive,
    PlanTask,
    Recover,
    ReplanLoop,
    ReportDone,
    ReportFailure,
    RetreatHome,
)
from bt.safety import CheckHazards, HazardLatched, ReadInputs, SafeStop, guard
from bt.steps import BuildExecution, PersonPutsAway


def build_tree(cell: Cell) -> py_trees.trees.BehaviourTree:
    """A fresh tree (and fresh blackboard) driving ``cell``."""
    reset_blackboard()
    execute = py_trees.composites.Sequence("execute", memory=True, children=[])
    plan_and_execute = py_trees.composites.Sequence(
        "plan and execute",
        memory=True,
        children=[
            Recover("put away what is held", cell),
            PersonPutsAway("the person puts away what they hold", cell),
            Perceive("perceive again", cell, reuse=True, clear_view=True),
            CheckPointing("check what was pointed at", cell),
            CheckRemainder("check what is left of the target", cell),
            PlanTask("plan", cell),
            Allocate("allocate roles", cell),
            BuildExecution("build execution", cell, execute),
            execute,
        ],
    )
    do_task = py_trees.composites.Sequence(
        "do task",
        memory=True,
        children=[
            Recover("recover", cell),
            AwaitRequest("await request", cell),
            Perceive("perceive", cell),
            Disambiguate("disambiguate", cell),
            ReplanLoop("replan loop", plan_and_execute, cell),
            RetreatHome("retreat home", cell),
            ReportDone("report done", cell),
        ],
    )
    task = py_trees.composites.Selector(
        "task", memory=True, children=[do_task, ReportFailure("report failure", cell)]
    )
    root = py_trees.composites.Sequence(
        "shelfmate",
        memory=False,
        children=[
            ReadInputs("read inputs", cell),
            CheckHazards("check hazards", cell),
            guard(SafeStop("hold still", cell), task, HazardLatched("hazard latched?", cell)),
        ],
    )
    return py_trees.trees.BehaviourTree(root)
