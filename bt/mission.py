"""The mission: request -> perceive -> disambiguate -> plan -> allocate -> execute -> report.

Every behaviour here starts long work in ``initialise()`` (a frame request, a
perception or planning job, a skill) and only polls it in ``update()``.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import py_trees
from py_trees.common import Status

from bt.base import CellBehaviour
from bt.cell import Cell
from bt.services import FrameTicket, Job, MotionMonitor, WatchRegions, reset_planner
from core.frames import Frame
from core.scene import Box, Scene
from hal.kinematics import Capsule
from interaction.parser import parse
from interaction.types import Intent
from perception.perceive import Perceiver, Perception
from perception.pointing import PointingResult, cast_ray, ray_distance_m
from plan.graph import PlanError
from plan.tasks import ExecPlan, PlanRequest, make_plan
from sim.twin import UnstableSceneError
from skills import BoxTarget, retreat_home_skill, stow_skill
from skills import Status as SkillStatus
from skills.base import Skill


@dataclass(frozen=True)
class Goal:
    """A grounded request: what to do, to which box, and the words it came from."""

    task_id: int
    kind: str  # "extract" | "clear" | "assist"
    target: int | None
    text: str
    #: The target as it was seen when the request was grounded (None: no target).
    seen_as: Box | None = None
    #: The whole shelf as it was seen then: which boxes were already there, and where.
    seen_in: Scene | None = None
    #: The pointing that chose the target, still to be checked on a look without the
    #: arm (None: the target was not chosen by pointing, or it was checked).
    pointed: PointingResult | None = None


@dataclass(frozen=True)
class Look:
    """What one look at the shelf gave: the scene, the pointing, the faces to watch."""

    frame: Frame
    perception: Perception
    pointing: PointingResult
    watch: WatchRegions


def perceive_frame(
    perceiver: Perceiver,
    monitor: MotionMonitor,
    frame: Frame,
    previous: Scene | None,
    held: frozenset[int],
    *,
    cross_check: bool = False,
    robot: Sequence[Capsule] = (),
) -> Look:
    """The worker job: scene, pointing and watched faces from one frame."""
    perception = perceiver.perceive(frame, previous, held, cross_check=cross_check, robot=robot)
    pointing = perceiver.point(frame, perception)
    return Look(frame, perception, pointing, monitor.regions(frame, perception.scene))


class PerceptionRun:
    """A fresh frame, then perception on a worker: start(), then poll() each tick."""

    def __init__(self, cell: Cell) -> None:
        self.cell = cell
        self.ticket: FrameTicket | None = None
        self.job: Job | None = None
        self.error: str | None = None
        self.result: Look | None = None
        self.retries = 0

    def start(self) -> None:
        self.ticket, self.job, self.error, self.result = (
            self.cell.stream.request(),
            None,
            None,
            None,
        )
        self.retries = 0

    def poll(self, previous: Scene | None) -> bool:
        """True when done (``result`` or ``error`` set)."""
        if self.ticket is None:
            return False
        if self.job is None:
            if not self.ticket.done:
                return False
            if self.ticket.frame is None:
                if self.retries < self.cell.config.frame_retries:  # a dropped frame: the next
                    self.retries += 1
                    self.ticket = self.cell.stream.request()
                    return False
                self.error = f"no camera frame in {self.retries + 1} tries: {self.ticket.error}"
                return True
            self.job = self.cell.workers.submit(
                "perceive",
                functools.partial(
                    perceive_frame, cross_check=self.cell.cross_check, robot=self.cell.robot()
                ),
                self.cell.perceiver,
                self.cell.monitor,
                self.ticket.frame,
                previous,
                # Boxes on the cup or in a hand, and boxes being worked on, may move.
                frozenset(self.cell.held_boxes | self.cell.busy_boxes),
                latency_s=self.cell.config.perceive_latency_s,
            )
        if not self.job.ready(self.cell.clock.now()):
            return False
        try:
            self.result = self.job.result()
        except Exception as e:  # noqa: BLE001 - any failure of perception is reported, not raised
            self.error = f"perception failed: {type(e).__name__}: {e}"
        return True

    def cancel(self) -> None:
        if self.job is not None:
            self.job.cancel()
        self.ticket = None


def publish_perception(cell: Cell, look: Look) -> None:
    """Watch the new faces and log the scene (cheap: the job did the work)."""
    frame, perception = look.frame, look.perception
    cell.monitor.watch(look.watch)
    cell.inferred_boxes = {r.box_id for r in perception.repairs if r.kind == "infer"}
    cell.outbox.put(
        "/perception/scene_json",
        {
            "t_s": cell.clock.now(),
            "seq": frame.seq,
            "scene": perception.scene.to_dict(),
            "corrections": [str(r) for r in perception.repairs],
            "latency_ms": round(perception.timings_ms.get("total", 0.0), 1),
        },
    )
    cell.outbox.put("scene", {"scene": perception.scene, "t_s": cell.clock.now()})


def _distance(a: tuple[float, float, float], b: tuple[float, float, float]) -> float:
    return float(sum((x - y) ** 2 for x, y in zip(a, b, strict=True)) ** 0.5)


def _point_of(p: PointingResult) -> tuple[float, float, float] | None:
    return p.point_m if p.pointing and p.point_m is not None else None


class SkillBehaviour(CellBehaviour):
    """Run one skill: RUNNING while it runs, SUCCESS / FAILURE as it ends.

    The skill is made in ``initialise()``; ``terminate()`` cancels it (the arm stops).
    """

    keys = ("failure",)

    def __init__(self, name: str, cell: Cell) -> None:
        super().__init__(name, cell)
        self.skill: Skill | None = None

    def make(self) -> Skill:
        raise NotImplementedError

    def initialise(self) -> None:
        self.skill = self.make()
        self.skill.start()

    def update(self) -> Status:
        assert self.skill is not None
        p = self.skill.poll()
        self.feedback_message = p.phase
        if p.status is SkillStatus.RUNNING:
            return Status.RUNNING
        if p.status is SkillStatus.FAILURE:
            return self.fail(p.reason or "skill failed")
        return Status.SUCCESS

    def terminate(self, new_status: Status) -> None:
        if new_status is Status.INVALID and self.skill is not None:
            self.skill.cancel()


class Recover(SkillBehaviour):
    """Put away a box left on the cup and go home (after a stop). SUCCESS when home.

    A box the cup lost and holds again (its vacuum caught it as it fell) goes to the
    drop zone too: on SUCCESS it counts as taken, not as lost.
    """

    def make(self) -> Skill:
        self.delivers = self.cell.fx.suction.state().holding
        return stow_skill(self.cell.fx, self.cell.config.skills)

    def update(self) -> Status:
        status = super().update()
        if status is Status.SUCCESS and self.delivers and self.cell.dropped:
            self.cell.taken |= self.cell.dropped
            self.cell.dropped.clear()
        return status


class RetreatHome(SkillBehaviour):
    """Go home at the end of a task."""

    def make(self) -> Skill:
        return retreat_home_skill(self.cell.fx, self.cell.config.skills)


class AwaitRequest(CellBehaviour):
    """Wait for the person's request.

    SUCCESS when a goal is already set (after a stop) or a sentence is in the inbox
    (moved to ``request``); RUNNING otherwise.
    """

    keys = ("goal", "request", "inbox")

    def update(self) -> Status:
        if self.bb.goal is not None or self.bb.request is not None:
            return Status.SUCCESS
        if not self.bb.inbox:
            self.feedback_message = "waiting for a request"
            return Status.RUNNING
        self.bb.request, self.bb.inbox = self.bb.inbox[0], self.bb.inbox[1:]
        return Status.SUCCESS


class Perceive(CellBehaviour):
    """Capture a frame and perceive it on a worker.

    SUCCESS with ``scene`` (ids following the previous scene), ``point`` and
    ``scene_fresh`` set; with ``reuse``, SUCCESS at once when the scene is still
    fresh. With ``clear_view``, a frame in which an arm points at the shelf is not
    used: the person is asked to lower it and the shelf is looked at again (up to
    ``MAX_BLOCKED`` times, then the view is taken as it is).
    FAILURE when no frame comes or perception fails.
    """

    keys = ("scene", "scene_fresh", "point", "pointing", "in_front", "failure")
    MAX_BLOCKED = 10

    def __init__(
        self, name: str, cell: Cell, *, reuse: bool = False, clear_view: bool = False
    ) -> None:
        super().__init__(name, cell)
        self.reuse = reuse
        self.clear_view = clear_view
        self.run = PerceptionRun(cell)
        self.blocked = 0

    def initialise(self) -> None:
        self.blocked = 0
        if not (self.reuse and self.bb.scene_fresh):
            self.run.start()

    def update(self) -> Status:
        if self.reuse and self.bb.scene_fresh:
            return Status.SUCCESS
        if not self.run.poll(self.bb.scene):
            self.feedback_message = "perceiving"
            return Status.RUNNING
        if self.run.error is not None:
            return self.fail(self.run.error)
        assert self.run.result is not None
        look = self.run.result
        perception, pointing = look.perception, look.pointing
        if self.clear_view and pointing.pointing and self.blocked < self.MAX_BLOCKED:
            self.blocked += 1  # an arm held out toward the shelf hides boxes
            if self.blocked == 1:
                self.cell.say("clear_view")
            self.run.start()
            self.feedback_message = "waiting for a clear view"
            return Status.RUNNING
        publish_perception(self.cell, look)
        self.bb.scene, self.bb.scene_fresh = perception.scene, True
        self.bb.point, self.bb.pointing = _point_of(pointing), pointing
        self.bb.in_front = perception.in_front
        return Status.SUCCESS

    def terminate(self, new_status: Status) -> None:
        if new_status is Status.INVALID:
            self.run.cancel()


class Disambiguate(CellBehaviour):
    """Ground the request; ask (or ask to point) until one box is meant.

    SUCCESS with ``goal`` set. RUNNING while waiting for an answer (a new frame is
    perceived with each answer, for the pointing arm). When pointing leaves two or
    more boxes possible (or after a question), the robot proposes them one at a
    time, highlighted ("Do you mean box 7, the red one? OK?"): yes takes it, no
    moves to the next. FAILURE when the request is not a task, after
    ``max_questions`` questions, when no proposal was right, or when nobody answers
    within ``answer_timeout_s``.
    """

    keys = ("request", "goal", "inbox", "scene", "scene_fresh", "point", "pointing", "failure")

    def __init__(self, name: str, cell: Cell) -> None:
        super().__init__(name, cell)
        self.run = PerceptionRun(cell)
        self.waiting_since: float | None = None
        self.answer: str | None = None
        self.asked = 0
        self.proposals: list[int] = []
        self.proposed: int | None = None
        self.text = ""

    def initialise(self) -> None:
        self.waiting_since, self.answer, self.asked = None, None, 0
        self.proposals, self.proposed = [], None
        self.cell.dialogue.pending = None

    def update(self) -> Status:
        if self.bb.goal is not None:
            return Status.SUCCESS
        if self.waiting_since is None:
            return self._ground(self.bb.request, self.bb.point)
        if self.answer is None:
            if self.bb.inbox and self.proposed is not None:
                answer, self.bb.inbox = self.bb.inbox[0], self.bb.inbox[1:]
                return self._confirmed(answer)
            if self.bb.inbox:
                self.answer, self.bb.inbox = self.bb.inbox[0], self.bb.inbox[1:]
                self.run.start()  # the answer may come with a pointing arm: look again
            elif self.now() - self.waiting_since > self.cell.config.answer_timeout_s:
                self.cell.say("no_answer_idle")
                return self.fail(f"no answer within {self.cell.config.answer_timeout_s:.0f} s")
            else:
                self.feedback_message = "waiting for an answer"
                return Status.RUNNING
        if not self.run.poll(self.bb.scene):
            return Status.RUNNING
        if self.run.error is not None:
            return self.fail(self.run.error)
        assert self.run.result is not None
        look = self.run.result
        perception, pointing = look.perception, look.pointing
        publish_perception(self.cell, look)
        self.bb.scene, self.bb.scene_fresh = perception.scene, True
        self.bb.point, self.bb.pointing = _point_of(pointing), pointing
        answer, self.answer = self.answer, None
        return self._ground(answer, self.bb.point)

    def _ground(self, text: str, point: tuple[float, float, float] | None) -> Status:
        g = self.cell.dialogue.ground(self.bb.scene, text, point)
        self.cell.outbox.put("/grounding", {"t_s": self.now(), "text": text, **g.to_dict()})
        if g.intent is Intent.CLEAR:
            return self._goal("clear", None, text)
        if g.intent in (Intent.EXTRACT, Intent.STABILISE) and g.target is not None:
            kind = self.cell.config.extract_kind
            return self._goal(kind, g.target, text)
        if g.question is not None and g.intent in (Intent.EXTRACT, Intent.STABILISE):
            if len(g.candidates) >= 2 and (point is not None or self.asked >= 1):
                ids = list(g.candidates)
                if point is not None:  # nearest to where the arm points first
                    ids.sort(key=lambda b: _distance(face_of(self.bb.scene, b), point))
                self.proposals, self.text = ids[:4], text
                return self._propose()
            if self.asked >= self.cell.config.max_questions:
                self.cell.say("still_ambiguous")
                return self.fail(f"still ambiguous after {self.asked} questions")
            self.asked += 1
            self.cell.say("point_please" if g.ask_to_point else "which_box", question=g.question)
            self.waiting_since = self.now()
            return Status.RUNNING
        if g.reply:
            self.cell.say("reply", reply=g.reply)
        else:
            self.cell.say("not_understood")
        return self.fail(f"not a task: {text!r} ({g.intent.value})")

    def _propose(self) -> Status:
        """Highlight the next candidate and ask whether it is the one."""
        rig, scene = self.cell.rig, self.bb.scene
        if not self.proposals:
            rig.operator.show(None)
            self.cell.say("none_confirmed")
            return self.fail("none of the boxes proposed was the one meant")
        box = self.proposals.pop(0)
        self.proposed = box
        rig.operator.show(box, at_m=face_of(scene, box))
        colour = scene.box(box).color
        self.cell.say("confirm_box", box=box, colour=colour)
        self.waiting_since = self.now()
        return Status.RUNNING

    def _confirmed(self, answer: str) -> Status:
        box, self.proposed = self.proposed, None
        intent = _yes_no(answer)
        if intent is Intent.YES and box is not None:
            self.cell.rig.operator.show(None)
            self.cell.dialogue.pending = None
            return self._goal(self.cell.config.extract_kind, box, self.text)
        if intent is Intent.NO:
            return self._propose()
        self.proposals = []  # something else: take it as a new answer
        self.answer = answer
        self.run.start()
        return Status.RUNNING

    def _goal(self, kind: str, target: int | None, text: str) -> Status:
        scene: Scene | None = self.bb.scene
        seen_as = scene.box(target) if target is not None and scene is not None else None
        p: PointingResult | None = self.bb.pointing
        chosen_by_pointing = p is not None and p.ray_m is not None and p.box_id == target
        pointed = p if chosen_by_pointing and target is not None else None
        goal = Goal(next(self.cell.task_ids), kind, target, text, seen_as, scene, pointed)
        self.bb.goal, self.bb.request = goal, None
        self.bb.scene_fresh = False  # plan on a new look, without the pointing arm
        if target is None:
            self.cell.say("ack_clear")
        else:
            self.cell.say("ack_box", box=target)
        self.cell.outbox.put(
            "/task",
            {
                "t_s": self.now(),
                "task_id": goal.task_id,
                "kind": kind,
                "target": target,
                "state": "requested",
                "reason": None,
            },
        )
        return Status.SUCCESS

    def terminate(self, new_status: Status) -> None:
        if new_status is Status.INVALID:
            self.run.cancel()


#: The ray passing this close to a box the arm hid (not in the pointing look) may have
#: been meant for it.
HIDDEN_NEAR_M = 0.05
#: A box in the same place as one seen before: its front at most this far behind or
#: before that one's ...
SAME_FACE_DEPTH_M = 0.05
#: ... with more than this much of its own front inside the target's front.
LEFT_INSIDE_FRACTION = 0.6


class _ConfirmBox(CellBehaviour):
    """Show boxes one at a time and ask "is it this one?" until a yes.

    Subclasses fill ``proposals`` in ``initialise`` (and call :meth:`_propose`), and say
    what a yes and the last no mean. RUNNING while a question waits for its answer;
    FAILURE when nobody answers within ``answer_timeout_s``.
    """

    keys = ("goal", "scene", "inbox", "failure")
    #: The phrase that asks about one box (``box`` and ``colour`` fill it in).
    ask = "confirm_box"

    def initialise(self) -> None:
        self.proposals: list[int] = []
        self.proposed: int | None = None
        self.waiting_since = 0.0
        self.asking = False

    def update(self) -> Status:
        if not self.asking:
            return Status.SUCCESS
        while self.bb.inbox:
            text, self.bb.inbox = self.bb.inbox[0], self.bb.inbox[1:]
            intent = _yes_no(text)
            if intent is Intent.YES and self.proposed is not None:
                self.cell.rig.operator.show(None)
                self._yes(self.proposed)
                return Status.SUCCESS
            if intent is Intent.NO and not self._propose():
                return self._none()
        if self.now() - self.waiting_since > self.cell.config.answer_timeout_s:
            self.cell.rig.operator.show(None)
            self.cell.say("no_answer_stop")
            return self.fail(f"no answer within {self.cell.config.answer_timeout_s:.0f} s")
        return Status.RUNNING

    def _propose(self, **words: Any) -> bool:
        """Show the next proposal and ask; False when none is left."""
        scene: Scene = self.bb.scene
        if not self.proposals:
            self.cell.rig.operator.show(None)
            return False
        box = self.proposals.pop(0)
        self.proposed, self.asking = box, True
        self.cell.rig.operator.show(box, at_m=face_of(scene, box))
        self.cell.say(self.ask, box=box, colour=scene.box(box).color, **words)
        self.waiting_since = self.now()
        return True

    def _yes(self, box: int) -> None:
        raise NotImplementedError

    def _none(self) -> Status:
        raise NotImplementedError

    def _retarget(self, target: int) -> None:
        """The target as this look sees it (the look's ids and places follow from now)."""
        goal: Goal = self.bb.goal
        scene: Scene = self.bb.scene
        self.bb.goal = replace(
            goal, target=target, seen_as=scene.box(target), seen_in=scene, pointed=None
        )


class CheckPointing(_ConfirmBox):
    """Check a target chosen by pointing on the look taken with the arm lowered.

    The arm can hide the box it points at: the ray then meets another box, and that
    box's id need not survive into the next look. So the ray of the pointing look is
    cast again on this look. SUCCESS at once (the goal's target and its look
    updated to this one) when the goal was not chosen by pointing, or when the ray
    meets the same box here, the margin to the next box is clear in both looks, and
    the ray passes near no box the arm hid. Otherwise the box the ray meets now is
    shown and the person asked ("Do you mean box 7, the red one I highlight?"): yes
    makes it the target, no shows the next one (the runner-up, then the first
    target); SUCCESS on a yes, FAILURE when none was right or nobody answers within
    ``answer_timeout_s``. Reads and writes ``goal``; reads ``scene`` and ``inbox``.
    """

    def initialise(self) -> None:
        super().initialise()
        goal: Goal = self.bb.goal
        scene: Scene = self.bb.scene
        if goal.pointed is None or goal.pointed.ray_m is None or not scene.boxes:
            self._take(goal.target)
            return
        unsure = self._unsure(goal, goal.pointed, scene)
        if unsure is None:
            self._take(goal.target)
            return
        self.feedback_message = unsure
        self.proposals = unsure_boxes(goal, goal.pointed, scene)
        if not self._propose():
            self._take(None)

    def _unsure(self, goal: Goal, pointed: PointingResult, scene: Scene) -> str | None:
        """Why the pointed target needs a question, or None."""
        assert pointed.ray_m is not None
        hit = cast_ray(pointed.ray_m, scene)
        margin_m = self.cell.config.perception.pointing.ambiguity_margin_m
        if hit.box_id != goal.target:
            return f"the ray meets box {hit.box_id} with the arm lowered, not box {goal.target}"
        if pointed.ambiguous or hit.margin_m < margin_m:
            return f"the ray passes within {hit.margin_m * 100:.0f} cm of box {hit.runner_up}"
        hidden = [b.id for b in scene.boxes if b.id not in _ids_seen(goal)]
        near = [b for b in hidden if ray_distance_m(pointed.ray_m, scene.box(b)) < HIDDEN_NEAR_M]
        if near:
            return f"the ray passes near box {near[0]}, which the arm hid"
        return None

    def _yes(self, box: int) -> None:
        if box != self.bb.goal.target:
            self.cell.say("ack_box", box=box)
        self._retarget(box)

    def _none(self) -> Status:
        self.cell.say("none_confirmed")
        return self.fail("none of the boxes shown was the one pointed at")

    def _take(self, target: int | None) -> None:
        goal: Goal = self.bb.goal
        if goal.pointed is None:
            return
        if target is None or target not in self.bb.scene.ids():
            self.bb.goal = replace(goal, pointed=None)
            return
        self._retarget(target)


class CheckRemainder(_ConfirmBox):
    """After the target was taken, ask about a box left inside its front.

    Two boxes whose fronts are flush can be seen as one box: the cup then takes one
    of them, and the next look shows the other where the target was. Which of the
    two the person meant, the robot cannot tell, so it shows each box left inside
    the target's front ("Box 6 was more than one box ... Is box 10 the one you
    want?"): yes makes it the target (the task goes on); no to each means the box
    taken was the one meant. SUCCESS at once when the target was not taken in this
    task, is still in view, or nothing new is left inside its front; FAILURE when
    nobody answers within ``answer_timeout_s``. Reads and writes ``goal``; reads
    ``scene`` and ``inbox``.
    """

    ask = "remainder_confirm"

    def initialise(self) -> None:
        super().initialise()
        goal: Goal = self.bb.goal
        scene: Scene = self.bb.scene
        target, was = goal.target, goal.seen_as
        if target is None or was is None or target in scene.ids():
            return
        if target not in self.cell.taken or target in self.cell.part_taken:
            return  # not taken (it fell, or it moved), or a second grip's part: PlanTask
        self.proposals = left_inside(was, scene, _ids_seen(goal))
        if self.proposals:
            self.feedback_message = (
                f"box {target} was taken; box {self.proposals[0]} is left in its front"
            )
            self._propose(old=target)

    def _yes(self, box: int) -> None:
        self.cell.say("ack_box", box=box)
        self._retarget(box)

    def _none(self) -> Status:
        return Status.SUCCESS  # the box taken was the one meant


def left_inside(was: Box, scene: Scene, before: Sequence[int]) -> list[int]:
    """Boxes of ``scene`` not in the look ``before`` whose fronts lie mostly inside
    ``was``'s front, at its depth: what is left of a target seen as one box, largest
    overlap first."""
    face_y = was.extent_y()[0]
    new = [b for b in scene.boxes if b.id not in before]
    at_face = [b for b in new if abs(b.extent_y()[0] - face_y) < SAME_FACE_DEPTH_M]
    inside = [(f, b.id) for b in at_face if (f := b.front_overlap(was)) > LEFT_INSIDE_FRACTION]
    return [box for _f, box in sorted(inside, reverse=True)]


def _ids_seen(goal: Goal) -> Sequence[int]:
    """The ids of the look the goal's target was last bound to (none without one)."""
    return goal.seen_in.ids() if goal.seen_in is not None else ()


def unsure_boxes(goal: Goal, pointed: PointingResult, scene: Scene) -> list[int]:
    """The boxes to show, in order: the one the ray meets now, the next-closest one, and
    the first target (each once, each on the shelf now)."""
    assert pointed.ray_m is not None
    hit = cast_ray(pointed.ray_m, scene)
    ids = [hit.box_id, hit.runner_up, goal.target]
    return [b for b in dict.fromkeys(ids) if b is not None and b in scene.ids()]


def _plan_json(plan: ExecPlan, t_s: float, plan_id: int) -> tuple[dict[str, Any], dict[str, Any]]:
    nodes = sorted({b for e in plan.edges for b in e} | set(plan.sequence))
    brg = {
        "t_s": t_s,
        "plan_id": plan_id,
        "kind": plan.kind,
        "target": plan.target,
        "nodes": nodes,
        "edges": [list(e) for e in plan.edges],
        "sequence": list(plan.sequence),
        "support": list(plan.support),
    }
    schedule = {
        "t_s": t_s,
        "plan_id": plan_id,
        "tasks": [
            {"box": s.box, "agent": s.agent, "action": s.action, "start_s": None, "end_s": None}
            for s in plan.steps
        ],
        "makespan_s": plan.makespan_s,
        "robot_only_s": plan.robot_only_s,
        "human_only_s": plan.human_only_s,
    }
    return brg, schedule


class PlanTask(CellBehaviour):
    """Plan the goal on the newest scene in the planning process.

    SUCCESS with ``plan`` (no steps when the target is gone: not where it was, no box
    that looks like it elsewhere, nothing hanging out of the shelf). FAILURE with the
    reason when no collapse-free plan exists, or when the target is not where it was
    but may have fallen (a lookalike elsewhere, or ``in_front``): a task is never
    reported done on a box still on the shelf; or when the planner does not answer
    within ``plan_timeout_s`` (a hung planning process is ended). Consumes
    ``scene_fresh``.
    """

    keys = ("goal", "scene", "scene_fresh", "in_front", "plan", "roles", "replan", "failure")

    def initialise(self) -> None:
        goal, scene = self.bb.goal, self.bb.scene
        self.job: Job | None = None
        if goal.target is not None and goal.target not in scene.ids():
            goal = self._relocate(goal, scene)
        self.empty = goal.target is not None and goal.target not in scene.ids()
        self.bb.scene_fresh = False
        tol_m = self.cell.config.verify_tolerance_m
        self.moved = _lookalikes_elsewhere(goal, scene, tol_m) if self.empty else []
        if self.empty:
            return
        cfg = self.cell.config
        req = PlanRequest(
            scene=scene,
            kind=goal.kind,
            target=goal.target,
            roles=self.bb.roles or cfg.roles,
            holder=cfg.holder,
            config=self.cell.plan_config,
        )
        self.job = self.cell.workers.submit(
            "plan", make_plan, req, latency_s=cfg.plan_latency_s, process=True
        )
        self.asked_s = self.now()

    def _planner_hung(self, waited_s: float) -> Status:
        assert self.job is not None
        if not self.job.future.done():
            reset_planner(terminate=True)
        self.job.cancel()
        self.cell.say("planner_failed")
        return self.fail(f"the planner did not answer within {waited_s:.0f} s")

    def _relocate(self, goal: Goal, scene: Scene) -> Goal:
        """The target's id is gone from this look: the box now in its place, if one is.

        Ids follow positions from look to look; a look with the person's arm in it can
        number a box differently from the next. A box whose front covers most of the
        target's front, at its depth, is the same box; none there: the target is gone.
        """
        was = goal.seen_as
        if was is None:
            return goal
        face_y = was.extent_y()[0]
        same = [
            b.id
            for b in scene.boxes
            if was.front_overlap(b) > 0.5 and abs(b.extent_y()[0] - face_y) < SAME_FACE_DEPTH_M
        ]
        part = None if goal.target is None else self.cell.part_taken.get(goal.target)
        if not same and part is not None:
            # The cup took only the box on top of what was seen as the target: the box
            # left inside that face is the rest of it.
            face_y = part.extent_y()[0]
            same = [
                b.id
                for b in scene.boxes
                if b.front_overlap(part) > 0.8 and abs(b.extent_y()[0] - face_y) < SAME_FACE_DEPTH_M
            ]
        if len(same) != 1:
            return goal
        self.cell.say("renumbered", old=goal.target, new=same[0])
        goal = replace(goal, target=same[0], seen_as=scene.box(same[0]))
        self.bb.goal = goal
        return goal

    def update(self) -> Status:
        if self.moved:
            box, like = self.bb.goal.target, ", ".join(map(str, self.moved))
            self.cell.say("target_moved", box=box, like=like)
            return self.fail(f"box {box} is not where it was; box {like} looks like it")
        if self.empty and self.bb.goal.target in self.cell.dropped - self.cell.taken:
            # The cup lost it on the way out: off the shelf, but not delivered.
            box = self.bb.goal.target
            self.cell.say("target_dropped", box=box)
            return self.fail(f"box {box} is not on the shelf; the cup lost it on the way out")
        if self.empty and self.bb.in_front:
            # Something box-like hangs out of the shelf (or is carried): the target may
            # be that, so it is not known to be gone.
            box = self.bb.goal.target
            self.cell.say("target_loose", box=box)
            return self.fail(f"box {box} is not where it was; a box hangs out of the shelf")
        if self.empty:
            self.bb.plan = ExecPlan(
                kind=self.bb.goal.kind, target=self.bb.goal.target, steps=(), sequence=()
            )
            return Status.SUCCESS
        assert self.job is not None
        if not self.job.ready(self.now()):
            waited_s = self.now() - self.asked_s
            if waited_s > self.cell.config.plan_timeout_s:
                return self._planner_hung(waited_s)
            self.feedback_message = "planning"
            return Status.RUNNING
        try:
            plan: ExecPlan = self.job.result()
        except PlanError as e:
            self.cell.say("unsafe", reason=str(e))
            return self.fail(f"no plan: {e}")
        except UnstableSceneError as e:
            # What was perceived cannot stand: look again with the other segmenter
            # (the scene just planned came from the one in use). Neither is always
            # right: YOLO can split one wide box in two, the depth segmenter can merge
            # two boxes whose fronts are flush.
            self.bb.replan = True
            self.cell.cross_check = not self.cell.cross_check
            return self.fail(f"the perceived shelf is not stable: {e}")
        except Exception as e:  # noqa: BLE001 - a crashed planner ends the task, not the tree
            self.cell.say("planner_failed")
            return self.fail(f"planner failed: {type(e).__name__}: {e}")
        self.bb.plan = plan
        brg, schedule = _plan_json(plan, self.now(), next(self.cell.plan_ids))
        self.cell.outbox.put("/plan/brg", brg)
        self.cell.outbox.put("/plan/schedule", schedule)
        return Status.SUCCESS

    def terminate(self, new_status: Status) -> None:
        if new_status is Status.INVALID and self.job is not None:
            self.job.cancel()


def _ids(boxes: list[int]) -> str:
    if len(boxes) == 1:
        return f"box {boxes[0]}"
    return "boxes " + ", ".join(map(str, boxes[:-1])) + f" and {boxes[-1]}"


def describe_split(plan: ExecPlan) -> tuple[str, tuple[tuple[str, int], ...]]:
    """What the robot says about a plan, and the person's share of it."""
    human = tuple((s.action, s.box) for s in plan.steps if s.agent == "human")
    parts = []
    for agent, me in (("robot", True), ("human", False)):
        steps = [s for s in plan.steps if s.agent == agent]
        held = [s.box for s in steps if s.action == "hold"]
        taken = [s.box for s in steps if s.action == "extract" and s.box not in held]
        if held:
            verb = "I will hold" if me else "please hold"
            parts.append(
                f"{verb} {_ids(held)} and then take {'it' if len(held) == 1 else 'them'} away"
            )
        if taken:
            verb = "I will take" if me else "please take"
            parts.append(f"{verb} {_ids(taken)}" + ("" if me else " when I ask"))
    text = "; ".join(parts) or "Nothing to do"
    return text[0].upper() + text[1:], human


class Allocate(CellBehaviour):
    """Say who does what; when the person has a share, wait for them to accept it.

    SUCCESS when the person says yes, or has no share, or already accepted every
    part of it before a replan (they are not asked twice for the same boxes); on
    "no", FAILURE with ``replan`` and ``roles`` = robot (the robot then plans
    alone); FAILURE when nobody answers within ``answer_timeout_s``.
    """

    keys = ("plan", "accepted", "inbox", "roles", "replan", "failure")

    def initialise(self) -> None:
        plan: ExecPlan = self.bb.plan
        text, self.share = describe_split(plan)
        self.waiting_since: float | None = None
        if not plan.steps:
            return
        why = f" ({plan.why})" if plan.why else ""
        if not self.share or set(self.share) <= set(self.bb.accepted or ()):
            self.cell.say("plan", split=text, why=why)
            return
        self.cell.say("plan_ok", split=text, why=why)
        self.waiting_since = self.now()

    def update(self) -> Status:
        if self.waiting_since is None:
            return Status.SUCCESS
        while self.bb.inbox:
            text, self.bb.inbox = self.bb.inbox[0], self.bb.inbox[1:]
            intent = _yes_no(text)
            if intent is Intent.YES:
                self.bb.accepted = tuple(dict.fromkeys((*(self.bb.accepted or ()), *self.share)))
                return Status.SUCCESS
            if intent is Intent.NO:
                if (self.bb.roles or self.cell.config.roles) != "robot":
                    self.cell.say("alone")
                    self.bb.roles, self.bb.replan = "robot", True
                    return self.fail("the person declined their share; replanning robot-only")
                return self.fail("the person declined")
        if self.now() - self.waiting_since > self.cell.config.answer_timeout_s:
            self.cell.say("no_answer_stop")
            return self.fail(f"no answer within {self.cell.config.answer_timeout_s:.0f} s")
        self.feedback_message = "waiting for the person to accept"
        return Status.RUNNING


#: How much a lookalike's sorted sizes may differ from the target's (a fallen box is
#: seen from another side, and a tilted one measured less well).
_SIZE_TOLERANCE = 0.3


def _lookalikes_elsewhere(goal: Goal, scene: Scene, same_place_m: float) -> list[int]:
    """Boxes of the target's colour, label and size that were not on the shelf, where
    they stand now, when the request was grounded: where the target may have gone
    (dropped from the cup, knocked over, put back elsewhere). A target that vanished
    with such a box on the shelf is not known to be gone. A box within
    ``same_place_m`` of where it was (the cell's ``verify_tolerance_m``) has not moved.
    """
    was, before = goal.seen_as, goal.seen_in
    if was is None or before is None:
        return []
    known = {b.id: b for b in before.boxes}

    def unchanged(b: Box) -> bool:
        old = known.get(b.id)
        return old is not None and math.dist(old.position, b.position) <= same_place_m

    return [b.id for b in scene.boxes if _looks_alike(b, was) and not unchanged(b)]


def _looks_alike(a: Box, b: Box) -> bool:
    if a.color != b.color or a.label != b.label:
        return False
    return all(
        abs(x - y) <= _SIZE_TOLERANCE * max(x, y)
        for x, y in zip(sorted(a.size), sorted(b.size), strict=True)
    )


def _yes_no(text: str) -> Intent | None:
    intent = parse(text).intent
    return intent if intent in (Intent.YES, Intent.NO) else None


class ReplanLoop(py_trees.decorators.Decorator):
    """Run plan-and-execute again when it failed because the shelf changed.

    RUNNING while retrying (``replan`` set by the failing step, at most
    ``max_replans`` times); FAILURE otherwise; SUCCESS as the child.
    """

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, cell: Cell) -> None:
        super().__init__(name=name, child=child)
        self.cell = cell
        self.bb = self.attach_blackboard_client(name=name)
        self.bb.register_key("replan", access=py_trees.common.Access.WRITE)
        self.attempts = 0

    def initialise(self) -> None:
        self.attempts = 0

    def update(self) -> Status:
        if self.decorated.status is Status.FAILURE:
            if self.bb.replan and self.attempts < self.cell.config.max_replans:
                self.bb.replan = False
                self.attempts += 1
                self.feedback_message = f"replanning ({self.attempts})"
                self.decorated.stop(Status.INVALID)
                return Status.RUNNING
            return Status.FAILURE
        return self.decorated.status


class ReportDone(CellBehaviour):
    """Say the task is done and record it. SUCCESS; clears ``goal`` and ``accepted``."""

    keys = ("goal", "plan", "accepted", "roles")

    def update(self) -> Status:
        goal: Goal = self.bb.goal
        plan: ExecPlan | None = self.bb.plan
        if goal.kind == "clear":
            self.cell.say("done_clear")
        elif plan is not None and not plan.steps:
            self.cell.say("done_gone", box=goal.target)
        else:
            self.cell.say("done_off", box=goal.target)
        finish_task(self.cell, goal, "succeeded", None)
        self.bb.goal, self.bb.accepted, self.bb.roles = None, None, None
        return Status.SUCCESS


class ReportFailure(CellBehaviour):
    """Say why the task failed and record it. SUCCESS; clears the task's keys."""

    keys = ("goal", "request", "failure", "accepted", "roles", "plan")

    def update(self) -> Status:
        reason = self.bb.failure or "unknown reason"
        goal: Goal | None = self.bb.goal
        if goal is not None:
            finish_task(self.cell, goal, "failed", reason)
        else:
            self.cell.outcome = {"state": "failed", "reason": reason, "t_s": self.now()}
            self.cell.cross_check = False
        self.bb.goal, self.bb.request, self.bb.failure = None, None, None
        self.bb.accepted, self.bb.roles, self.bb.plan = None, None, None
        return Status.SUCCESS


def finish_task(cell: Cell, goal: Goal, state: str, reason: str | None) -> None:
    """Record the task's end (the log's /task, the cell's outcome)."""
    cell.outbox.put(
        "/task",
        {
            "t_s": cell.clock.now(),
            "task_id": goal.task_id,
            "kind": goal.kind,
            "target": goal.target,
            "state": state,
            "reason": reason,
        },
    )
    cell.outcome = {"state": state, "reason": reason, "t_s": cell.clock.now(), "goal": goal}
    cell.cross_check = False  # the next task starts with the configured segmenter
    cell.part_taken.clear()
    cell.taken.clear()
    cell.dropped.clear()


def face_of(scene: Scene, box_id: int) -> tuple[float, float, float]:
    """Where on the box's front face to grip or to show the person (near its top)."""
    return BoxTarget.of(scene.box(box_id)).face_m
