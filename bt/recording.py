"""What happens after each tick, outside the behaviours: events drained, the log written.

:class:`ShiftLog` is a post-tick handler of :class:`~bt.runner.Runner`. Every tick
it drains the cell's outbox (dialogue, tasks, work, plans, perceived scenes),
keeps the events for the shift's summary, and, with a recorder, writes them to
the MCAP log together with the tick itself (``/bt/tick``, ``/bt/tree``,
``/bt/blackboard``), the arm and suction states, and every camera frame the
stream captured.
"""

from __future__ import annotations

from typing import Any

import py_trees

from bt.cell import Cell
from bt.runner import TickInfo
from hal.types import Frame
from logbook import topics
from logbook.recorder import Recorder
from logbook.ticks import TickRecorder

#: /grounding: what the dialogue made of each sentence (our own topic).
GROUNDING_SCHEMA: dict[str, Any] = {
    "title": "shelfmate.interaction.Grounding",
    "type": "object",
    "properties": {"t_s": {"type": "number"}, "text": {"type": "string"}},
    "required": ["t_s", "text"],
}


class ShiftLog:
    """Drains the outbox after each tick; records the tick when given a recorder."""

    def __init__(self, cell: Cell, recorder: Recorder | None = None) -> None:
        self.cell = cell
        self.recorder = recorder
        self.events: list[tuple[str, dict[str, Any]]] = []
        self.ticks = TickRecorder(recorder) if recorder is not None else None
        if recorder is not None:
            cell.stream.on_frame(self._frame)

    def __call__(self, tree: py_trees.trees.BehaviourTree, info: TickInfo) -> None:
        events = self.cell.outbox.drain()
        self.events += [e for e in events if e[0] != "scene"]
        rec = self.recorder
        if rec is None or self.ticks is None:
            return
        self.ticks.record(tree, t_s=info.t_s, duration_ms=info.duration_ms)
        for topic, payload in events:
            if topic == "scene":
                rec.write_scene(topics.SCENE, payload["scene"], payload["t_s"])
            elif topic == "/grounding":
                rec.write(topic, payload, payload["t_s"], schema=GROUNDING_SCHEMA)
            else:
                rec.write(topic, payload, float(payload.get("t_s", info.t_s)))
        rig = self.cell.rig
        rec.write(topics.ARM_STATE, dict(topics.arm_state_payload(rig.arm.state())), info.t_s)
        rec.write(topics.SUCTION, dict(topics.suction_payload(rig.suction.state())), info.t_s)

    def _frame(self, frame: Frame) -> None:
        assert self.recorder is not None
        self.recorder.write_frame(frame)

    def close(self, summary: dict[str, Any] | None = None) -> None:
        if self.recorder is None:
            return
        if summary is not None:
            self.recorder.write(topics.SHIFT, summary, self.cell.clock.now())
        self.recorder.close()
