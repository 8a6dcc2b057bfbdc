"""What happens after each tick, outside the behaviours: events drained, the log written.

:class:`ShiftLog` is a post-tick handler of :class:`~bt.runner.Runner`. Every tick
it drains the cell's outbox (dialogue, tasks, work, plans, perceived scenes),
keeps the events for the shift's summary, and, with a recorder, writes them to
the MCAP log together with the tick itself (``/bt/tick``, ``/bt/tree``,
``/bt/blackboard``), the arm and suction states, and every camera frame the
stream captured.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import py_trees

from bt.cell import Cell
from bt.runner import TickInfo
from core.frames import Frame
from hal.errors import HalError
from hal.types import OperatorState
from logbook import topics
from logbook.live import LiveView
from logbook.recorder import Recorder
from logbook.ticks import TickRecorder


def _schema(title: str, **props: str | list[str]) -> dict[str, Any]:
    return {
        "title": title,
        "type": "object",
        "properties": {"t_s": {"type": "number"}, **{k: {"type": v} for k, v in props.items()}},
        "required": ["t_s", *props],
    }


#: Our own topics beyond logbook.topics: what replay needs, and the grounding.
SCHEMAS: dict[str, dict[str, Any]] = {
    "/grounding": _schema("shelfmate.interaction.Grounding", text="string"),
    "/input": _schema("shelfmate.Input", kind="string", text="string"),
    "/hal/operator": _schema("shelfmate.hal.Operator", answered="integer", answers="array"),
    "/hal/camera/info": _schema("shelfmate.hal.CameraInfo", seq="integer", T_shelf_cam="array"),
    "/cell/config": _schema("shelfmate.CellConfig", roles="string", extract_kind="string"),
}


def operator_payload(state: OperatorState) -> dict[str, Any]:
    """What the station knows of the person: the open task and every answer so far."""
    task = state.task
    return {
        "t_s": state.t_s,
        "answered": len(state.answers),
        "task": None
        if task is None
        else {"task_id": task.task_id, "kind": task.kind, "box_id": task.box_id},
        "answers": [
            {
                "task_id": a.task_id,
                "kind": a.kind,
                "box_id": a.box_id,
                "outcome": a.outcome,
                "t_s": a.t_s,
                "source": a.source,
            }
            for a in state.answers
        ],
    }


def camera_info_payload(frame: Frame) -> dict[str, Any]:
    k = frame.intrinsics
    return {
        "t_s": frame.t_s,
        "seq": frame.seq,
        "intrinsics": k.to_dict(),
        "T_shelf_cam": [[float(v) for v in row] for row in frame.T_shelf_cam],
        **({} if frame.device_t_ms is None else {"device_t_ms": frame.device_t_ms}),
    }


class ShiftLog:
    """Drains the outbox after each tick; records the tick to the recorder and the
    live view when given."""

    def __init__(
        self, cell: Cell, recorder: Recorder | None = None, live: LiveView | None = None
    ) -> None:
        self.cell = cell
        self.recorder = recorder
        self.live = live
        self.sinks: list[Any] = [s for s in (recorder, live) if s is not None]
        self.ticks = [TickRecorder(s) for s in self.sinks]
        self.events: list[tuple[str, dict[str, Any]]] = []
        if not self.sinks:
            return
        cell.stream.on_frame(self._frame)
        c = cell.config
        config = {
            "t_s": cell.clock.now(),
            "roles": c.roles,
            "extract_kind": c.extract_kind,
            "holder": c.holder,
            "tick_hz": c.tick_hz,
        }
        for sink in self.sinks:
            sink.write("/cell/config", config, cell.clock.now(), schema=SCHEMAS["/cell/config"])

    def __call__(self, tree: py_trees.trees.BehaviourTree, info: TickInfo) -> None:
        events = self.cell.outbox.drain()
        self.events += [e for e in events if e[0] != "scene"]
        if not self.sinks:
            return
        for ticks in self.ticks:
            ticks.record(tree, t_s=info.t_s, duration_ms=info.duration_ms)
        states = self._device_states()
        for sink in self.sinks:
            for topic, payload in events:
                if topic == "scene":
                    sink.write_scene(topics.SCENE, payload["scene"], payload["t_s"])
                else:
                    t = float(payload.get("t_s", info.t_s))
                    sink.write(topic, payload, t, schema=SCHEMAS.get(topic))
            for topic, payload, schema in states:
                sink.write(topic, payload, info.t_s, schema=schema)

    def _device_states(self) -> list[tuple[str, dict[str, Any], Any]]:
        """The devices' states for the log; a device whose state cannot be read (a real
        arm's lost link) is left out of this tick: the tree's guard handles the fault,
        and the log goes on."""
        rig = self.cell.rig
        reads: list[tuple[str, Callable[[], dict[str, Any]], Any]] = [
            (topics.ARM_STATE, lambda: dict(topics.arm_state_payload(rig.arm.state())), None),
            (topics.SUCTION, lambda: dict(topics.suction_payload(rig.suction.state())), None),
            (
                "/hal/operator",
                lambda: operator_payload(rig.operator.state()),
                SCHEMAS["/hal/operator"],
            ),
        ]
        out = []
        for topic, read, schema in reads:
            try:
                out.append((topic, read(), schema))
            except HalError:
                continue
        return out

    def _frame(self, frame: Frame) -> None:
        info = camera_info_payload(frame)
        for sink in self.sinks:
            sink.write("/hal/camera/info", info, frame.t_s, schema=SCHEMAS["/hal/camera/info"])
            sink.write_frame(frame)

    def close(self, summary: dict[str, Any] | None = None) -> None:
        """Write the summary and close the recorder (the live view is the caller's)."""
        for sink in self.sinks:
            if summary is not None:
                sink.write(topics.SHIFT, summary, self.cell.clock.now())
        if self.recorder is not None:
            self.recorder.close()
        self.sinks = []
