"""The simulated person beside the robot: extracts and holds boxes, points, speaks.

Tasks take time on the clock (``extract_s``, ``hold_s``); an extraction removes
the box from the world when it is done, a hold pins the box with a limited force
(a hand, not a weld) until released. A task names the system's box id and where
the system saw the box (``at_m``); the person finds the box nearest that point,
as a person looking at the highlighted box would. Pointing puts an arm in the
camera's view: the person steps up to the shelf and holds a straight arm toward a
point on the box's front face, the hand a few centimetres short of it, the shoulder
on the side toward the middle of the shelf (so the arm stays in the camera's view);
where exactly they aim, how close the hand comes and how the arm is held vary from
gesture to gesture (seeded). What the person says is queued for the system to hear.

A :class:`PersonScript` makes the person act on their own (a scenario): say a
request, point, answer what the robot asks after a reaction time, accept or
refuse a proposed split of the work, or misbehave (take another box, never
answer). The scripted person reacts to the kind of each robot act
(:class:`~hal.types.ActKind`), never to its words: rewording what the robot says
changes nothing here.

A task ends with an answer, as at the kiosk: the scripted person "presses Done"
when the work is finished; in manual mode (a person at the kiosk of the simulated
cell) the kiosk's buttons answer through :class:`~hal.interfaces.OperatorPanel`, and
Done carries the work out in the world.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field, replace

import numpy as np
import pybullet

from core.contacts import supports_of
from hal.errors import ConfigError, TaskRefused
from hal.faults import FaultConfig
from hal.interfaces import Operator, OperatorPanel
from hal.sim.runtime import SimRuntime
from hal.types import (
    ANSWERS,
    TASK_KINDS,
    ActKind,
    OperatorState,
    PersonTask,
    RobotAct,
    TaskAnswer,
    Utterance,
)

SKIN_RGBA = (0.87, 0.67, 0.53, 1.0)
SLEEVE_RGBA = (0.20, 0.35, 0.55, 1.0)


@dataclass(frozen=True, kw_only=True)
class PersonScript:
    """What the simulated person does unprompted, and how they answer.

    Reactions by act kind: a point request or a which-box question is answered by
    pointing at ``target`` and saying ``pointing_reply``; a box confirmation
    (``confirm_box``, the box highlighted with ``show``) with "yes" when it is
    ``target`` and "no" otherwise; a proposal of the work's split with ``accept``
    ("yes", "no" or "silent"); a resume prompt by saying "resume" after
    ``resume_after_s``; anything else lowers a pointing arm.

    Attributes:
        request: what the person says at ``request_at_s`` ("" for nothing).
        point_at_request: point at ``target`` while saying the request.
        target: the ground-truth box the person means.
        answer: "point" (answer which-box questions by pointing) or "silent".
        accept: the answer to a proposed split of the work.
        wrong_box: take a different box than asked, the first time asked.
        reaction_s: time between hearing the robot and answering.
    """

    request: str = ""
    request_at_s: float = 0.5
    point_at_request: bool = False
    target: int | None = None
    answer: str = "point"
    pointing_reply: str = "this one"
    accept: str = "yes"
    wrong_box: bool = False
    reaction_s: float = 1.0
    #: After a stop, look at the shelf and say "resume" this long after being told.
    resume_after_s: float | None = None

    def __post_init__(self) -> None:
        if self.answer not in ("point", "silent"):
            raise ConfigError(f"answer must be point or silent, got {self.answer!r}")
        if self.accept not in ("yes", "no", "silent"):
            raise ConfigError(f"accept must be yes, no or silent, got {self.accept!r}")
        if self.reaction_s < 0 or self.request_at_s < 0:
            raise ConfigError("reaction_s and request_at_s must be >= 0")


@dataclass(frozen=True, kw_only=True)
class SimOperatorConfig:
    """Time model and body of the simulated person (seconds, metres, newtons)."""

    extract_s: float = 4.0
    hold_s: float = 2.0
    hold_force_n: float = 150.0
    #: The hand stops this far (m) in front of the face: drawn per gesture from the range.
    point_gap_m: tuple[float, float] = (0.05, 0.20)
    #: The shoulder relative to the hand (m): toward the middle of the shelf, toward
    #: the camera (negative y), up; each axis jittered by ``point_jitter_m``.
    shoulder_offset_m: tuple[float, float, float] = (0.30, -0.40, 0.20)
    point_jitter_m: float = 0.08
    #: The shoulder stays between these heights (m): the person crouches or reaches up.
    shoulder_height_range_m: tuple[float, float] = (0.45, 1.45)
    #: Where on the face the person aims: up to this fraction of the face's width and
    #: height from its centre.
    aim_spread: float = 0.25
    seed: int = 0
    #: How far (m) from the system's ``at_m`` the person looks for the box meant.
    find_radius_m: float = 0.15
    #: A person at a kiosk: a task ends when they answer it (Done / Can't, ``answer``),
    #: not by the timers above.
    manual: bool = False
    script: PersonScript | None = None
    faults: FaultConfig = field(default_factory=FaultConfig)

    def __post_init__(self) -> None:
        for name in ("extract_s", "hold_s", "hold_force_n"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name} must be > 0, got {getattr(self, name)!r}")
        lo, hi = self.point_gap_m
        if not 0 < lo <= hi:
            raise ConfigError(
                f"point_gap_m must be (low, high) with 0 < low <= high, got {self.point_gap_m!r}"
            )
        if self.shoulder_offset_m[1] >= 0:
            raise ConfigError(
                "shoulder_offset_m[1] must be < 0 (the person stands in front of the shelf)"
            )
        if not 0 <= self.aim_spread < 0.5:
            raise ConfigError(f"aim_spread must be in [0, 0.5), got {self.aim_spread!r}")


class SimOperator(Operator, OperatorPanel):
    """The person, on the simulated cell."""

    needs = ("runtime",)
    simulated = True

    def __init__(self, config: SimOperatorConfig, runtime: SimRuntime) -> None:
        super().__init__(config.faults)
        self.config = config
        self.runtime = runtime
        self._task: PersonTask | None = None
        #: When the open task's work is finished (timers), and the box actually handled.
        self._task_done_s = 0.0
        self._world_box: int | None = None
        self._answers: list[TaskAnswer] = []
        self._ids = itertools.count(1)
        self._holding: int | None = None
        self._hold_constraint: int | None = None
        self._pointing: int | None = None
        self._arm_bodies: list[int] = []
        self._rng = np.random.default_rng(config.seed)
        self._gesture: tuple[np.ndarray, np.ndarray] | None = None
        self._heard: list[Utterance] = []
        self._told: list[RobotAct] = []
        #: (time, action) the scripted person will do, earliest first.
        self._agenda: list[tuple[float, str]] = []
        self._misbehaved = False
        #: The ground-truth box the robot highlights (-1: none there), or None.
        self._shown: int | None = None
        script = config.script
        if script is not None and script.request:
            self._agenda.append((script.request_at_s, "request"))

    def _on_configure(self) -> None:
        self.runtime.add_hook(self._on_step)

    def _on_cleanup(self) -> None:
        self.runtime.remove_hook(self._on_step)

    def _on_shutdown(self) -> None:
        with self.runtime.lock:
            self._let_go()
            self._lower_arm()

    # --- API ---------------------------------------------------------------------
    def state(self) -> OperatorState:
        with self._lock:
            self._require_configured("state")
            self.runtime.sync()
            return OperatorState(
                t_s=self.runtime.clock.now(),
                task=self._task,
                answers=tuple(self._answers),
                told=tuple(self._told),
            )

    def give(
        self, kind: str, box_id: int, *, at_m: tuple[float, float, float] | None = None
    ) -> PersonTask:
        if kind not in TASK_KINDS:
            raise TaskRefused(f"operator: cannot {kind} (tasks: {', '.join(TASK_KINDS)})")
        duration_s = self.config.extract_s if kind == "extract" else self.config.hold_s
        return self._start(kind, box_id, duration_s, at_m)

    def withdraw(self) -> PersonTask | None:
        """The system takes back the open task (a stop): it ends unfinished, unanswered.

        A hold already taken stays held.
        """
        with self._lock:
            self._require_active("withdraw")
            task, self._task = self._task, None
            return task

    def show(self, box_id: int | None, *, at_m: tuple[float, float, float] | None = None) -> None:
        with self._lock:
            self._require_active("show")
            self.runtime.sync()
            self._shown = None
            if box_id is None:
                return
            with self.runtime.lock:
                try:
                    self._shown = self._find(box_id, at_m)
                except TaskRefused:
                    self._shown = -1  # shown where no box is: not the one meant

    def tell(self, act: RobotAct) -> None:
        with self._lock:
            self._require_active("tell")
            now = self.runtime.clock.now()
            self._told.append(replace(act, t_s=now))
            self._react(act.kind, now)

    def heard(self) -> list[Utterance]:
        with self._lock:
            self._require_configured("heard")
            out, self._heard = self._heard, []
            return out

    # --- the kiosk's side (manual mode) -------------------------------------------------
    def answer(self, task_id: int, outcome: str, *, source: str = "kiosk") -> PersonTask:
        """The person at the kiosk ends the open task; Done carries the work out now.

        Raises:
            TaskRefused: not in manual mode, or ``task_id`` is not the open task.
        """
        with self._lock:
            self._require_active("answer")
            if not self.config.manual:
                raise TaskRefused("operator: the scripted person answers by itself")
            if outcome not in ANSWERS:
                raise TaskRefused(f"operator: answer {outcome!r} is not done or cant")
            self.runtime.sync()
            task = self._task
            if task is None or task.task_id != task_id:
                raise TaskRefused(f"operator: task {task_id} is not the open task")
            with self.runtime.lock:
                if outcome == "done":
                    self._complete(task, source)
                else:
                    self._end(task, "cant", source)
            return task

    def hear(self, text: str, *, source: str = "speech") -> None:
        with self._lock:
            self._require_active("hear")
            self._heard.append(Utterance(self.runtime.clock.now(), text, source))

    # --- the simulated person's own acts (simulation and tests only) ---------------------
    def say(self, text: str) -> None:
        """The person says a sentence (it is heard as speech)."""
        self.hear(text, source="speech")

    def point_at(self, box_id: int | None) -> None:
        """Point at a ground-truth box (None: lower the arm)."""
        with self._lock:
            self._require_active("point_at")
            self.runtime.sync()
            with self.runtime.lock:
                self._lower_arm()
                if box_id is not None:
                    self._raise_arm(box_id)

    def release_hold(self) -> None:
        """Let go of the box held."""
        with self._lock:
            self._require_active("release_hold")
            self.runtime.sync()
            with self.runtime.lock:
                self._let_go()

    @property
    def holding(self) -> int | None:
        """The ground-truth box the person's hand pins, if any."""
        return self._holding

    @property
    def pointing_at(self) -> int | None:
        """The ground-truth box the person points at, if any."""
        return self._pointing

    @property
    def gesture_m(self) -> tuple[tuple[float, float, float], tuple[float, float, float]] | None:
        """(hand tip, shoulder) of the arm held out now, shelf frame; None when not pointing."""
        if self._gesture is None:
            return None
        tip, shoulder = (tuple(float(v) for v in p) for p in self._gesture)
        return (tip[0], tip[1], tip[2]), (shoulder[0], shoulder[1], shoulder[2])

    # --- internals ---------------------------------------------------------------
    def _start(
        self,
        kind: str,
        box_id: int,
        duration_s: float,
        at_m: tuple[float, float, float] | None,
    ) -> PersonTask:
        with self._lock:
            self._require_active("give")
            self.runtime.sync()
            if self._task is not None:
                raise TaskRefused(
                    f"operator: busy with {self._task.kind} of box {self._task.box_id}"
                )
            with self.runtime.lock:
                world_box = self._find(box_id, at_m)
                if kind == "hold" and self._holding is not None:
                    raise TaskRefused(f"operator: already holding box {self._holding}")
                script = self.config.script
                if kind == "extract" and script is not None and script.wrong_box:
                    world_box = self._misbehave(world_box)
            now = self.runtime.clock.now()
            self._task = PersonTask(next(self._ids), kind, box_id, now, at_m)
            self._task_done_s, self._world_box = now + duration_s, world_box
            return self._task

    def _find(self, box_id: int, at_m: tuple[float, float, float] | None) -> int:
        """The ground-truth box meant: nearest front face to ``at_m``, else the same id."""
        world = self.runtime.world
        if at_m is None:
            if box_id not in world.box_ids():
                raise TaskRefused(f"operator: there is no box {box_id} on the shelf")
            return box_id
        best, best_d = None, self.config.find_radius_m
        for b in world.box_ids():
            d = float(np.linalg.norm(self._face_centre(b) - np.asarray(at_m)))
            if d < best_d:
                best, best_d = b, d
        if best is None:
            p = tuple(round(v, 2) for v in at_m)
            raise TaskRefused(f"operator: cannot see which box is meant at {p} (box {box_id})")
        return best

    def _face_centre(self, world_box: int) -> np.ndarray:
        world = self.runtime.world
        pos = np.asarray(world.pose(world_box).position_m, dtype=float)
        face: np.ndarray = pos - np.array([0.0, world.box_spec(world_box).size[1] / 2, 0.0])
        return face

    def _misbehave(self, meant: int) -> int:
        """Once: take the nearest other box that nothing rests on."""
        if self._misbehaved:
            return meant
        free = [b for b in self._free_boxes() if b not in (meant, self._holding)]
        if not free:
            return meant
        self._misbehaved = True
        here = self._face_centre(meant)
        return min(free, key=lambda b: float(np.linalg.norm(self._face_centre(b) - here)))

    def _free_boxes(self) -> list[int]:
        """Boxes with no other box resting on them (from the world's poses)."""
        scene = self.runtime.world.to_scene()
        below = {s for b in scene.boxes for s in supports_of(b, scene)}
        return [b for b in scene.ids() if b not in below]

    def _on_step(self, t: float) -> None:
        while self._agenda and self._agenda[0][0] <= t:
            _, action = self._agenda.pop(0)
            self._act(action, t)
        task = self._task
        if task is None or t < self._task_done_s or self.config.manual:
            return
        self._complete(task)

    def _complete(self, task: PersonTask, source: str = "kiosk") -> None:
        """The work of ``task`` is done in the world; the person presses Done."""
        world = self.runtime.world
        box = task.box_id if self._world_box is None else self._world_box
        if box in world.box_ids():
            if task.kind == "extract":
                if self._holding == box:
                    self._let_go()
                self.runtime.take_away(box, "person")
            else:
                self._pin(box)
        self._end(task, "done", source)

    def _end(self, task: PersonTask, outcome: str, source: str = "kiosk") -> None:
        now = self.runtime.clock.now()
        self._answers.append(TaskAnswer(task.task_id, task.kind, task.box_id, outcome, now, source))
        self._task, self._world_box = None, None

    # --- the scripted person ---------------------------------------------------
    def _react(self, kind: ActKind, now: float) -> None:
        script = self.config.script
        if script is None:
            return
        if kind is ActKind.RESUME_PROMPT:
            if script.resume_after_s is not None:
                self._agenda.append((now + script.resume_after_s, "say:resume"))
                self._agenda.sort(key=lambda a: a[0])
            return
        if kind is ActKind.CONFIRM_BOX:
            meant = self._shown is not None and self._shown == script.target
            self._shown = None
            action = "" if script.answer == "silent" else f"say:{'yes' if meant else 'no'}"
        elif kind in (ActKind.POINT_REQUEST, ActKind.QUESTION):
            action = "point" if script.answer == "point" else ""
        elif kind is ActKind.PROPOSAL:
            action = "" if script.accept == "silent" else f"say:{script.accept}"
        else:
            action = "lower" if self._pointing is not None else ""
        if action:
            self._agenda.append((now + script.reaction_s, action))
            self._agenda.sort(key=lambda a: a[0])

    def _act(self, action: str, t: float) -> None:
        script = self.config.script
        assert script is not None
        if action == "request":
            if script.point_at_request and script.target is not None:
                self._point(script.target)
            self._heard.append(Utterance(t, script.request, "speech"))
        elif action == "point" and script.target is not None:
            self._point(script.target)
            self._heard.append(Utterance(t, script.pointing_reply, "speech"))
        elif action == "lower":
            self._lower_arm()
        elif action.startswith("say:"):
            self._heard.append(Utterance(t, action[4:], "speech"))

    def _point(self, world_box: int) -> None:
        self._lower_arm()
        if world_box in self.runtime.world.box_ids():
            self._raise_arm(world_box)

    def _pin(self, box_id: int) -> None:
        self._hold_constraint = self.runtime.world.pin(box_id, self.config.hold_force_n)
        self._holding = box_id

    def _let_go(self) -> None:
        if self._hold_constraint is not None:
            self.runtime.world.client.removeConstraint(self._hold_constraint)
        self._hold_constraint, self._holding = None, None

    def _raise_arm(self, box_id: int) -> None:
        tip, shoulder = self._arm_pose(box_id)
        self._gesture = (tip, shoulder)
        direction = tip - shoulder
        length = float(np.linalg.norm(direction))
        direction /= length
        sleeve = 0.6 * length
        self._arm_bodies = [
            self._capsule(shoulder, direction, sleeve, 0.045, SLEEVE_RGBA),
            self._capsule(
                shoulder + direction * sleeve, direction, length - sleeve, 0.035, SKIN_RGBA
            ),
        ]
        self.runtime.overlay_bodies.update(self._arm_bodies)
        self._pointing = box_id

    def _arm_pose(self, box_id: int) -> tuple[np.ndarray, np.ndarray]:
        """(hand tip, shoulder) of a gesture at ``box_id``, in the shelf frame."""
        cfg, rng, world = self.config, self._rng, self.runtime.world
        w, _, h = world.box_spec(box_id).size
        spread = cfg.aim_spread
        aim = self._face_centre(box_id) + np.array(
            [rng.uniform(-spread, spread) * w, 0.0, rng.uniform(-spread, spread) * h]
        )
        side = 1.0 if aim[0] < world.shelf.width / 2 else -1.0
        offset = np.asarray(cfg.shoulder_offset_m) * np.array([side, 1.0, 1.0])
        offset = offset + rng.uniform(-cfg.point_jitter_m, cfg.point_jitter_m, 3)
        offset[1] = min(offset[1], -0.15)
        toward = -offset / float(np.linalg.norm(offset))
        # The hand stops short of the face along the arm's own direction.
        gap = float(rng.uniform(*cfg.point_gap_m))
        tip = aim - toward * gap / max(toward[1], 0.2)
        shoulder = tip + offset
        shoulder[2] = float(np.clip(shoulder[2], *cfg.shoulder_height_range_m))
        return tip, shoulder

    def _capsule(
        self,
        start: np.ndarray,
        direction: np.ndarray,
        length: float,
        radius: float,
        rgba: tuple[float, ...],
    ) -> int:
        c = self.runtime.world.client
        vis = c.createVisualShape(
            pybullet.GEOM_CAPSULE, radius=radius, length=length, rgbaColor=rgba
        )
        # Capsules lie along their local z: rotate z onto the pointing direction.
        z = np.array([0.0, 0.0, 1.0])
        axis = np.cross(z, direction)
        angle = math.acos(float(np.clip(np.dot(z, direction), -1, 1)))
        n = float(np.linalg.norm(axis))
        quat = (
            (0.0, 0.0, 0.0, 1.0)
            if n < 1e-9
            else pybullet.getQuaternionFromAxisAngle(axis / n, angle)
        )
        centre = start + direction * length / 2
        return int(
            c.createMultiBody(0, -1, vis, basePosition=centre.tolist(), baseOrientation=quat)
        )

    def _lower_arm(self) -> None:
        for body in self._arm_bodies:
            self.runtime.world.client.removeBody(body)
            self.runtime.overlay_bodies.discard(body)
        self._arm_bodies, self._pointing, self._gesture = [], None, None
