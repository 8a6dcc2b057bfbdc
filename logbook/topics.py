"""The logbook's topics: names, payload types and their JSON schemas.

Every JSON topic carries a JSON schema (``jsonschema`` encoding in the MCAP file), so a log
opens in Foxglove with no plugin. Images and the 3-D scene use Foxglove's well-known
protobuf schemas instead (``foxglove.CompressedImage``, ``foxglove.SceneUpdate``,
``foxglove.Log``; see :mod:`logbook.wellknown`). docs/logbook.md has the same table.

Times: ``t_s`` in every payload is the shift clock (the message's log time); the
recorder also stamps each message with the wall clock (its publish time).

The ``TypedDict`` classes document the payloads for producers (and type-check them);
:data:`SCHEMAS` holds the JSON schemas the recorder registers; :func:`check_payload`
checks a payload against its schema (a small subset of JSON Schema: type, properties,
required, enum, items, minItems/maxItems, additionalProperties) for tests and for
``RecorderConfig(check_payloads=True)``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Literal, NotRequired, TypedDict

from hal.types import ArmState, SuctionState

# --- topic names ------------------------------------------------------------------
TICK = "/bt/tick"
TREE = "/bt/tree"
BLACKBOARD = "/bt/blackboard"
CAMERA_COLOR = "/hal/camera/color"
CAMERA_DEPTH = "/hal/camera/depth"
ARM_STATE = "/hal/arm/state"
ARM_COMMAND = "/hal/arm/command"
SUCTION = "/hal/suction"
SCENE = "/perception/scene"
SCENE_JSON = "/perception/scene_json"
BRG = "/plan/brg"
SCHEDULE = "/plan/schedule"
DIALOGUE = "/dialogue"
FAULTS = "/faults"
TASK = "/task"
WORK = "/work"
SHIFT = "/shift"
#: foxglove.Log mirror of /faults and /dialogue (for Foxglove's Log panel).
LOG = "/log"

#: Topics written as Foxglove well-known protobuf messages, by schema name.
WELL_KNOWN: dict[str, str] = {
    CAMERA_COLOR: "foxglove.CompressedImage",
    CAMERA_DEPTH: "foxglove.CompressedImage",
    SCENE: "foxglove.SceneUpdate",
    LOG: "foxglove.Log",
}


# --- payload types ----------------------------------------------------------------
#: One behaviour in /bt/tree ("class" is a keyword, hence the functional form).
TreeNode = TypedDict("TreeNode", {"id": str, "name": str, "class": str, "parent": str | None})


class TreePayload(TypedDict):
    t_s: float
    tick: int  # the first tick with this structure
    nodes: list[TreeNode]  # depth-first, parents before children, children in order


class TickNode(TypedDict):
    id: str
    name: str
    status: Literal["INVALID", "RUNNING", "SUCCESS", "FAILURE"]
    message: str  # the behaviour's feedback_message


class TickPayload(TypedDict):
    tick: int  # 1, 2, 3, ... with no gap
    t_s: float
    duration_ms: float  # wall time of the tick
    status: str  # the root's status
    nodes: list[TickNode]


class BlackboardEntry(TypedDict):
    key: str
    client: str
    activity: str  # py_trees ActivityType value: READ, WRITE, INITIALISED, ...
    previous: NotRequired[Any]  # JSON-safe value (repr fallback); only for WRITE, INITIALISED
    current: NotRequired[Any]


class BlackboardPayload(TypedDict):
    tick: int
    t_s: float
    entries: list[BlackboardEntry]
    overflow: bool  # the activity stream filled up this tick and dropped entries


class ArmStatePayload(TypedDict):
    t_s: float
    q_rad: list[float]  # 6 joints
    tcp_m: list[float]  # TCP position, shelf frame
    moving: bool
    motion_id: int
    fault: str | None


class ArmCommandPayload(TypedDict):
    t_s: float
    kind: Literal["move_linear", "move_joint", "stop"]
    target_m: list[float] | None
    q_rad: list[float] | None
    speed: float | None
    #: Why the arm refused or failed the command (absent or null: accepted).
    error: NotRequired[str | None]


class SuctionPayload(TypedDict):
    t_s: float
    vacuum_on: bool
    holding: bool
    fault: str | None
    held_box: NotRequired[int | None]


class SceneJsonPayload(TypedDict):
    t_s: float
    seq: int  # the camera frame's sequence number
    scene: dict[str, Any]  # core.scene.Scene.to_dict()
    corrections: list[str]
    latency_ms: float


class BrgPayload(TypedDict):
    t_s: float
    plan_id: int
    kind: Literal["extract", "clear", "assist"]
    target: int | None
    nodes: list[int]
    edges: list[list[int]]  # [d, b]: d holds b up
    sequence: list[int]
    support: list[int]


class ScheduledTask(TypedDict):
    box: int
    agent: Literal["robot", "human"]
    action: Literal["extract", "hold"]
    start_s: float
    end_s: float


class SchedulePayload(TypedDict):
    t_s: float
    plan_id: int
    tasks: list[ScheduledTask]
    makespan_s: float
    robot_only_s: float
    human_only_s: float


class DialoguePayload(TypedDict):
    t_s: float
    kind: Literal["heard", "asked", "said"]
    text: str
    source: Literal["text", "speech", "robot"]
    act: str | None  # the robot act's kind (hal.types.ActKind); None for what was heard
    latency_ms: float | None
    stt_ms: float | None
    llm_ms: float | None


class FaultPayload(TypedDict):
    t_s: float
    kind: str  # estop, arm_fault, stale_frame, unexpected_motion, vacuum_lost, timeout, collapse
    message: str
    state: Literal["raised", "cleared"]


class TaskPayload(TypedDict):
    t_s: float
    task_id: int
    kind: Literal["extract", "clear", "stabilise"]
    target: int | None
    state: Literal["requested", "started", "succeeded", "failed", "cancelled"]
    reason: str | None


class WorkPayload(TypedDict):
    t_s: float
    agent: Literal["robot", "human"]
    box: int
    action: Literal["extract", "hold"]
    start_s: float
    end_s: float
    outcome: Literal["done", "failed", "cancelled"]


class ShiftPayload(TypedDict):
    t_s: float
    scenario: str
    seed: int
    summary: dict[str, Any]  # free-form; "collapses": int is read by the review


# --- JSON schemas -----------------------------------------------------------------
Schema = dict[str, Any]

_NUM: Schema = {"type": "number"}
_INT: Schema = {"type": "integer"}
_STR: Schema = {"type": "string"}
_BOOL: Schema = {"type": "boolean"}


def _null(s: Schema) -> Schema:
    t = s["type"]
    return {**s, "type": [*t, "null"] if isinstance(t, list) else [t, "null"]}


def _arr(items: Schema, n: int | None = None) -> Schema:
    s: Schema = {"type": "array", "items": items}
    if n is not None:
        s["minItems"] = s["maxItems"] = n
    return s


def _enum(*values: str) -> Schema:
    return {"type": "string", "enum": list(values)}


def _obj(
    title: str | None = None,
    optional: Mapping[str, Schema] | None = None,
    **props: Schema,
) -> Schema:
    """A closed object schema: ``props`` required, ``optional`` allowed."""
    return _object(props, title, optional)


def _object(
    props: Mapping[str, Schema],
    title: str | None = None,
    optional: Mapping[str, Schema] | None = None,
) -> Schema:
    s: Schema = {"type": "object", "properties": {**props, **(optional or {})}}
    s["required"] = list(props)
    s["additionalProperties"] = False
    if title is not None:
        s = {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title, **s}
    return s


_VEC3 = _arr(_NUM, 3)
_Q6 = _arr(_NUM, 6)

_SCENE_DICT: Schema = {
    "type": "object",
    "description": "scene format v1 (docs/scene-format.md)",
    "required": ["version", "shelf", "boxes"],
    "properties": {
        "version": _INT,
        "shelf": _obj(width=_NUM, depth=_NUM, height=_NUM, boards=_arr(_NUM)),
        "boxes": _arr(
            _obj(
                id=_INT,
                size=_VEC3,
                position=_VEC3,
                yaw_deg=_NUM,
                color=_STR,
                label=_BOOL,
            )
        ),
    },
}

#: topic -> (schema name, JSON schema) for every JSON topic the logbook knows.
SCHEMAS: dict[str, tuple[str, Schema]] = {
    TREE: (
        "shelfmate.bt.Tree",
        _obj(
            "Behaviour tree structure",
            t_s=_NUM,
            tick=_INT,
            nodes=_arr(_object({"id": _STR, "name": _STR, "class": _STR, "parent": _null(_STR)})),
        ),
    ),
    TICK: (
        "shelfmate.bt.Tick",
        _obj(
            "One tick of the behaviour tree",
            tick=_INT,
            t_s=_NUM,
            duration_ms=_NUM,
            status=_STR,
            nodes=_arr(_obj(id=_STR, name=_STR, status=_STR, message=_STR)),
        ),
    ),
    BLACKBOARD: (
        "shelfmate.bt.Blackboard",
        _obj(
            "Blackboard activity during one tick",
            tick=_INT,
            t_s=_NUM,
            entries=_arr(
                _obj(
                    optional={"previous": {}, "current": {}},
                    key=_STR,
                    client=_STR,
                    activity=_STR,
                )
            ),
            overflow=_BOOL,
        ),
    ),
    ARM_STATE: (
        "shelfmate.hal.ArmState",
        _obj(
            "Arm state",
            t_s=_NUM,
            q_rad=_Q6,
            tcp_m=_VEC3,
            moving=_BOOL,
            motion_id=_INT,
            fault=_null(_STR),
        ),
    ),
    ARM_COMMAND: (
        "shelfmate.hal.ArmCommand",
        _obj(
            "Arm command",
            optional={"error": _null(_STR)},
            t_s=_NUM,
            kind=_enum("move_linear", "move_joint", "stop"),
            target_m=_null(_VEC3),
            q_rad=_null(_Q6),
            speed=_null(_NUM),
        ),
    ),
    SUCTION: (
        "shelfmate.hal.Suction",
        _obj(
            "Suction cup state",
            optional={"held_box": _null(_INT)},
            t_s=_NUM,
            vacuum_on=_BOOL,
            holding=_BOOL,
            fault=_null(_STR),
        ),
    ),
    SCENE_JSON: (
        "shelfmate.perception.Scene",
        _obj(
            "Perceived scene",
            t_s=_NUM,
            seq=_INT,
            scene=_SCENE_DICT,
            corrections=_arr(_STR),
            latency_ms=_NUM,
        ),
    ),
    BRG: (
        "shelfmate.plan.Brg",
        _obj(
            "Box Relations Graph of a plan (edge [d, b]: d holds b up)",
            t_s=_NUM,
            plan_id=_INT,
            kind=_enum("extract", "clear", "assist"),
            target=_null(_INT),
            nodes=_arr(_INT),
            edges=_arr(_arr(_INT, 2)),
            sequence=_arr(_INT),
            support=_arr(_INT),
        ),
    ),
    SCHEDULE: (
        "shelfmate.plan.Schedule",
        _obj(
            "Robot/person schedule of a plan",
            t_s=_NUM,
            plan_id=_INT,
            tasks=_arr(
                _obj(
                    box=_INT,
                    agent=_enum("robot", "human"),
                    action=_enum("extract", "hold"),
                    start_s=_null(_NUM),
                    end_s=_null(_NUM),
                )
            ),
            makespan_s=_NUM,
            robot_only_s=_NUM,
            human_only_s=_NUM,
        ),
    ),
    DIALOGUE: (
        "shelfmate.Dialogue",
        _obj(
            "A sentence heard, asked or said",
            t_s=_NUM,
            kind=_enum("heard", "asked", "said"),
            text=_STR,
            source=_enum("text", "speech", "robot"),
            act=_null(_STR),
            latency_ms=_null(_NUM),
            stt_ms=_null(_NUM),
            llm_ms=_null(_NUM),
        ),
    ),
    FAULTS: (
        "shelfmate.Fault",
        _obj(
            "A fault raised or cleared",
            t_s=_NUM,
            kind=_STR,
            message=_STR,
            state=_enum("raised", "cleared"),
        ),
    ),
    TASK: (
        "shelfmate.Task",
        _obj(
            "A task's state change",
            t_s=_NUM,
            task_id=_INT,
            kind=_enum("extract", "clear", "stabilise", "assist"),
            target=_null(_INT),
            state=_enum("requested", "started", "succeeded", "failed", "cancelled"),
            reason=_null(_STR),
        ),
    ),
    WORK: (
        "shelfmate.Work",
        _obj(
            "A piece of work finished by the robot or the person",
            t_s=_NUM,
            agent=_enum("robot", "human"),
            box=_INT,
            action=_enum("extract", "hold"),
            start_s=_NUM,
            end_s=_NUM,
            outcome=_enum("done", "failed", "cancelled"),
        ),
    ),
    SHIFT: (
        "shelfmate.Shift",
        _obj(
            "End of shift",
            t_s=_NUM,
            scenario=_STR,
            seed=_INT,
            summary={"type": "object"},
        ),
    ),
}


# --- checking ---------------------------------------------------------------------
_TYPES: dict[str, tuple[type, ...]] = {
    "object": (dict,),
    "array": (list, tuple),
    "string": (str,),
    "integer": (int,),
    "number": (int, float),
    "boolean": (bool,),
    "null": (type(None),),
}


def check_payload(
    topic: str, payload: Mapping[str, Any], schema: Schema | None = None
) -> list[str]:
    """Problems of ``payload`` against the topic's schema (empty when it conforms).

    Raises:
        KeyError: the topic has no schema here and none was given.
    """
    if schema is None:
        if topic not in SCHEMAS:
            raise KeyError(f"no schema for topic {topic!r} (known: {', '.join(SCHEMAS)})")
        schema = SCHEMAS[topic][1]
    problems: list[str] = []
    _check(payload, schema, topic, problems)
    return problems


def _type_ok(value: Any, name: str) -> bool:
    if isinstance(value, bool) and name in ("integer", "number"):
        return False
    return isinstance(value, _TYPES[name])


def _check(value: Any, s: Schema, path: str, out: list[str]) -> None:
    t = s.get("type")
    if t is not None:
        names = t if isinstance(t, list) else [t]
        if not any(_type_ok(value, n) for n in names):
            out.append(f"{path}: expected {' or '.join(names)}, got {type(value).__name__}")
            return
    if "enum" in s and value not in s["enum"]:
        out.append(f"{path}: {value!r} is not one of {s['enum']}")
    if isinstance(value, dict):
        props: dict[str, Schema] = s.get("properties", {})
        for key in s.get("required", []):
            if key not in value:
                out.append(f"{path}.{key} is missing")
        for key, v in value.items():
            if key in props:
                _check(v, props[key], f"{path}.{key}", out)
            elif s.get("additionalProperties") is False:
                out.append(f"{path}: unknown field {key!r}")
    if isinstance(value, list | tuple):
        if "minItems" in s and len(value) < s["minItems"]:
            out.append(f"{path}: {len(value)} items, at least {s['minItems']} expected")
        if "maxItems" in s and len(value) > s["maxItems"]:
            out.append(f"{path}: {len(value)} items, at most {s['maxItems']} expected")
        if "items" in s:
            for i, v in enumerate(value):
                _check(v, s["items"], f"{path}[{i}]", out)


# --- payloads from HAL values -----------------------------------------------------
def arm_state_payload(state: ArmState) -> ArmStatePayload:
    """/hal/arm/state from an :class:`hal.types.ArmState`."""
    return {
        "t_s": float(state.t_s),
        "q_rad": [float(q) for q in state.q_rad],
        "tcp_m": [float(p) for p in state.tcp.position_m],
        "moving": bool(state.moving),
        "motion_id": int(state.motion_id),
        "fault": state.fault,
    }


def suction_payload(state: SuctionState) -> SuctionPayload:
    """/hal/suction from an :class:`hal.types.SuctionState`."""
    return {
        "t_s": float(state.t_s),
        "vacuum_on": bool(state.vacuum_on),
        "holding": bool(state.holding),
        "fault": state.fault,
        "held_box": state.held_box,
    }
