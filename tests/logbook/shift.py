"""A synthetic shift written through Recorder + TickRecorder: every topic the review reads."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import py_trees

from core.scene import Box, Scene
from logbook import topics
from logbook.bench import synthetic_frame
from logbook.recorder import Recorder, RecorderConfig
from logbook.ticks import TickRecorder

SCENE = Scene(
    boxes=(
        Box(id=1, size=(0.20, 0.20, 0.20), position=(0.30, 0.10, 0.10), color="brown"),
        Box(id=2, size=(0.23, 0.31, 0.25), position=(0.65, 0.155, 0.125), color="blue"),
        Box(id=3, size=(0.20, 0.20, 0.20), position=(0.30, 0.10, 0.30), color="red"),
    )
)


class Counter(py_trees.behaviour.Behaviour):
    """RUNNING twice, then SUCCESS; writes its count to the blackboard."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.n = 0
        self.bb = self.attach_blackboard_client(name=name)
        self.bb.register_key(key=f"{name}_count", access=py_trees.common.Access.WRITE)

    def update(self) -> py_trees.common.Status:
        self.n += 1
        self.bb.set(f"{self.name}_count", self.n)
        self.feedback_message = f"count {self.n}"
        if self.n % 3:
            return py_trees.common.Status.RUNNING
        return py_trees.common.Status.SUCCESS


def small_tree() -> py_trees.trees.BehaviourTree:
    root = py_trees.composites.Sequence(
        "root",
        memory=False,
        children=[
            Counter("a"),
            py_trees.composites.Selector(
                "choose",
                memory=False,
                children=[py_trees.behaviours.Failure("no"), Counter("b")],
            ),
        ],
    )
    return py_trees.trees.BehaviourTree(root)


@dataclass
class ShiftLog:
    recorder: Recorder
    ticks: int


def write_shift(
    directory: Path, *, ticks: int = 60, close: bool = True, **settings: Any
) -> ShiftLog:
    """Tick a small tree ``ticks`` times at 10 Hz of shift time, with the shift's events."""
    rec = Recorder(RecorderConfig(path=directory, stem="shift", check_payloads=True, **settings))
    t = 0.0
    tree = small_tree()
    tick_rec = TickRecorder(rec, clock=lambda: t)
    tick_rec.attach(tree)
    color, depth = synthetic_frame(64, 48)
    for i in range(ticks):
        t = round(i * 0.1, 3)
        if i % 5 == 0:
            rec.write_image(topics.CAMERA_COLOR, color, t)
            rec.write_image(topics.CAMERA_DEPTH, depth, t)
        tree.tick()
        rec.write(
            topics.ARM_STATE,
            {
                "t_s": t,
                "q_rad": [0.0] * 6,
                "tcp_m": [0.5, 0.0, 0.8],
                "moving": False,
                "motion_id": 0,
                "fault": None,
            },
            t,
        )
        _events(rec, i, t)
    if close:
        rec.close()
    return ShiftLog(rec, ticks)


def _events(rec: Recorder, i: int, t: float) -> None:
    if i == 2:
        rec.write_scene(topics.SCENE, SCENE, t)
        rec.write(
            topics.SCENE_JSON,
            {
                "t_s": t,
                "seq": 1,
                "scene": SCENE.to_dict(),
                "corrections": [],
                "latency_ms": 120.0,
            },
            t,
        )
        rec.write(
            topics.DIALOGUE,
            {
                "t_s": t,
                "kind": "heard",
                "text": "take the red box",
                "source": "speech",
                "act": None,
                "latency_ms": None,
                "stt_ms": 310.0,
                "llm_ms": None,
            },
            t,
        )
        rec.write(
            topics.TASK,
            {
                "t_s": t,
                "task_id": 1,
                "kind": "extract",
                "target": 1,
                "state": "requested",
                "reason": None,
            },
            t,
        )
    if i == 4:
        rec.write(
            topics.DIALOGUE,
            {
                "t_s": t,
                "kind": "asked",
                "text": "Do you mean box 1 or box 3?",
                "source": "robot",
                "act": "question",
                "latency_ms": 450.0,
                "stt_ms": None,
                "llm_ms": 2900.0,
            },
            t,
        )
    if i == 6:
        rec.write(
            topics.BRG,
            {
                "t_s": t,
                "plan_id": 1,
                "kind": "extract",
                "target": 1,
                "nodes": [1, 2, 3],
                "edges": [[1, 3]],
                "sequence": [3, 1],
                "support": [],
            },
            t,
        )
        rec.write(
            topics.SCHEDULE,
            {
                "t_s": t,
                "plan_id": 1,
                "tasks": [
                    {"box": 3, "agent": "human", "action": "extract", "start_s": 0.7, "end_s": 2.0},
                    {"box": 1, "agent": "robot", "action": "extract", "start_s": 2.0, "end_s": 4.0},
                ],
                "makespan_s": 3.3,
                "robot_only_s": 4.0,
                "human_only_s": 8.0,
            },
            t,
        )
        rec.write(
            topics.TASK,
            {
                "t_s": t,
                "task_id": 1,
                "kind": "extract",
                "target": 1,
                "state": "started",
                "reason": None,
            },
            t,
        )
    if i == 10:
        rec.write(
            topics.FAULTS,
            {"t_s": t, "kind": "stale_frame", "message": "frame 0.4 s old", "state": "raised"},
            t,
        )
    if i == 12:
        rec.write(
            topics.FAULTS,
            {"t_s": t, "kind": "stale_frame", "message": "fresh again", "state": "cleared"},
            t,
        )
    if i == 20:
        rec.write(
            topics.WORK,
            {
                "t_s": t,
                "agent": "human",
                "box": 3,
                "action": "extract",
                "start_s": 0.7,
                "end_s": 2.0,
                "outcome": "done",
            },
            t,
        )
    if i == 40:
        rec.write(
            topics.WORK,
            {
                "t_s": t,
                "agent": "robot",
                "box": 1,
                "action": "extract",
                "start_s": 2.0,
                "end_s": 4.0,
                "outcome": "done",
            },
            t,
        )
        rec.write(
            topics.TASK,
            {
                "t_s": t,
                "task_id": 1,
                "kind": "extract",
                "target": 1,
                "state": "succeeded",
                "reason": None,
            },
            t,
        )
        rec.write(
            topics.FAULTS,
            {"t_s": t, "kind": "estop", "message": "pressed", "state": "raised"},
            t,
        )
    if i == 50:
        rec.write(
            topics.SHIFT,
            {"t_s": t, "scenario": "synthetic", "seed": 7, "summary": {"collapses": 0}},
            t,
        )
