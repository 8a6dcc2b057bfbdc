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
from hal.types import Frame, OperatorState
from logbook import topics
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
    "/hal/operator": _schema("shelfmate.hal.Operator", done="integer", holding=["integer", "null"]),
    "/hal/camera/info": _schema("shelfmate.hal.CameraInfo", seq="integer", T_shelf_cam="array"),
    "/cell/config": _schema("shelfmate.CellConfig", roles="string", extract_kind="string"),
}


def operator_payload(state: OperatorState) -> dict[str, Any]:
    task = state.task
    return {
        "t_s": state.t_s,
        "done": len(state.done),
        "holding": state.holding,
        "pointing_at": state.pointing_at,
        "task": None if task is None else {"kind": task.kind, "box_id": task.box_id},
    }


def camera_info_payload(frame: Frame) -> dict[str, Any]:
    k = frame.intrinsics
    return {
        "t_s": frame.t_s,
        "seq": frame.seq,
        "intrinsics": {
            "width": k.width,
            "height": k.height,
            "fx": k.fx,
            "fy": k.fy,
            "cx": k.cx,
            "cy": k.cy,
        },
        "T_shelf_cam": [[float(v) for v in row] for row in frame.T_shelf_cam],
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
            c = cell.config
            recorder.write(
                "/cell/config",
                {
                    "t_s": cell.clock.now(),
                    "roles": c.roles,
                    "extract_kind": c.extract_kind,
                    "holder": c.holder,
                    "tick_hz": c.tick_hz,
                },
                cell.clock.now(),
                schema=SCHEMAS["/cell/config"],
            )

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
            elif topic in SCHEMAS:
                rec.write(topic, payload, payload["t_s"], schema=SCHEMAS[topic])
            else:
                rec.write(topic, payload, float(payload.get("t_s", info.t_s)))
        rig = self.cell.rig
        rec.write(topics.ARM_STATE, dict(topics.arm_state_payload(rig.arm.state())), info.t_s)
        rec.write(topics.SUCTION, dict(topics.suction_payload(rig.suction.state())), info.t_s)
        rec.write(
            "/hal/operator",
            operator_payload(rig.operator.state()),
            info.t_s,
            schema=SCHEMAS["/hal/operator"],
        )

    def _frame(self, frame: Frame) -> None:
        assert self.recorder is not None
        self.recorder.write(
            "/hal/camera/info",
            camera_info_payload(frame),
            frame.t_s,
            schema=SCHEMAS["/hal/camera/info"],
        )
        self.recorder.write_frame(frame)

    def close(self, summary: dict[str, Any] | None = None) -> None:
        if self.recorder is None:
            return
        if summary is not None:
            self.recorder.write(topics.SHIFT, summary, self.cell.clock.now())
        self.recorder.close()
