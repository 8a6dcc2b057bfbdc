"""Executing a plan: one lane per agent, each a sequence of step behaviours.

:class:`BuildExecution` turns the plan into a parallel of two lanes (robot,
person) under the "execute" placeholder. A step waits until the steps it comes
after are done and the other agent is working at least ``min_gap_m`` away, then
runs: the robot through a skill, the person through the HAL's operator (asked,
then polled). After each removal the shelf is perceived again and compared with
what the plan expects; when it still differs after ``verify_looks`` looks (a box
moved, the person took another box) the step fails with ``replan`` set, and the
mission plans again.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import py_trees
from py_trees.common import Status

from bt.base import CellBehaviour
from bt.cell import Cell
from bt.mission import Look, PerceptionRun, face_of, publish_perception
from bt.services import Job
from core.contacts import CONTACT_TOL_M, supports_of
from core.scene import Box, Scene
from hal.errors import HalError
from hal.types import OperatorState, PersonTask
from perception.features import lab_image
from perception.grip import GripPoint, grip_point
from plan.schedule import side_by_side
from plan.tasks import ExecPlan, Step
from skills import BoxTarget, extract_skill, release_skill, stabilise_skill, stow_skill
from skills import Status as SkillStatus
from skills.base import Skill
from skills.library import take_away_skill


@dataclass
class Board:
    """Shared state of one execution: steps done, who works where, what is held."""

    scene: Scene
    done: set[int] = field(default_factory=set)
    removed: set[int] = field(default_factory=set)
    active: dict[str, int] = field(default_factory=dict)  # agent -> box
    holding: dict[str, int] = field(default_factory=dict)  # agent -> box
    #: Boxes of ``scene`` that perception inferred (not seen): where exactly is a guess.
    guessed: frozenset[int] = frozenset()
    #: A robot's box the person was asked to take (the cup found no grip on it).
    lent: int | None = None


class StepBehaviour(CellBehaviour):
    """One step of the plan.

    RUNNING while waiting for its prerequisites or for room, and while working;
    SUCCESS when done (and, for a removal, when the shelf looks as expected);
    FAILURE with the reason, and ``replan`` set (the shelf changed, or the work
    failed: either way the robot looks again before it plans again).
    """

    keys = ("scene", "replan", "failure")

    def __init__(self, cell: Cell, step: Step, board: Board) -> None:
        super().__init__(f"{step.agent} {step.action} box {step.box}", cell)
        self.step = step
        self.board = board
        self.phase = "wait"
        self.skill: Skill | None = None
        self.run = PerceptionRun(cell)
        self.t_start = 0.0
        self.last_look: Scene | None = None
        self.looks = 0
        #: Who did the work (the robot's box can be handed to the person).
        self.worker = step.agent

    # --- the lifecycle ---------------------------------------------------------
    def initialise(self) -> None:
        self.phase = "wait"

    def update(self) -> Status:
        if self.phase == "wait":
            blocker = self._blocker()
            if blocker:
                self.feedback_message = blocker
                return Status.RUNNING
            self.phase, self.t_start = "work", self.now()
            self.board.active[self.step.agent] = self.step.box
            if self.step.agent == "robot":
                self.cell.robot_box = self.step.box
            self.cell.busy_boxes.add(self.step.box)
            try:
                self.begin()
            except HalError as e:
                return self._failed(f"{type(e).__name__}: {e}")
        if self.phase == "work":
            status, reason = self.progress()
            if status is Status.RUNNING:
                return status
            self.board.active.pop(self.step.agent, None)
            if self.step.agent == "robot":
                self.cell.robot_box = None
            if status is Status.FAILURE:
                return self._failed(reason or "failed")
            self._work_log("done")
            self.board.done.add(self.step.step_id)
            if self.step.action != "extract":
                return Status.SUCCESS
            self.board.removed.add(self.step.box)
            self.cell.taken.add(self.step.box)
            self.phase = "verify"
            # Ids of the new look follow the last one, without the boxes taken off since.
            last, gone = self.bb.scene, self.board.removed
            self.last_look = last.replace_boxes([b for b in last.boxes if b.id not in gone])
            self.looks = 1
            self.run.start()
        return self._verify()

    def terminate(self, new_status: Status) -> None:
        if new_status is Status.INVALID:
            if self.skill is not None:
                self.skill.cancel()
            self.run.cancel()
            if self.phase == "work":
                self._work_log("cancelled")
        self.board.active.pop(self.step.agent, None)
        if self.step.agent == "robot":
            self.cell.robot_box = None

    # --- subclasses ------------------------------------------------------------
    def begin(self) -> None:
        raise NotImplementedError

    def progress(self) -> tuple[Status, str | None]:
        raise NotImplementedError

    # --- helpers -----------------------------------------------------------------
    def _blocker(self) -> str | None:
        waiting = [s for s in self.step.after if s not in self.board.done]
        if waiting:
            return f"waiting for step {', '.join(map(str, waiting))}"
        if self.step.agent == "human" and self.board.lent is not None:
            return f"waiting: the person takes box {self.board.lent} for the robot"
        other = "human" if self.step.agent == "robot" else "robot"
        box = self.board.active.get(other)
        if box is not None and box in self.board.scene.ids():
            scene, gap_m = self.board.scene, self.cell.config.plan.schedule.min_gap_m
            if side_by_side(scene.box(self.step.box), scene.box(box), gap_m):
                return f"waiting for room: the {other} works at box {box}"
        return None

    def _failed(self, reason: str) -> Status:
        """A step that fails means the shelf is not as believed: look again, plan again
        (the replan loop bounds how often)."""
        self._work_log("failed")
        self.cell.busy_boxes.discard(self.step.box)
        self.bb.replan = True
        return self.fail(f"{self.name}: {reason}")

    def _work_log(self, outcome: str) -> None:
        self.cell.outbox.put(
            "/work",
            {
                "t_s": self.now(),
                "agent": self.worker,
                "box": self.step.box,
                "action": self.step.action,
                "start_s": self.t_start,
                "end_s": self.now(),
                "outcome": outcome,
            },
        )

    def _differs(self, seen: Scene) -> str | None:
        """How ``seen`` differs from what the plan expects by now (see :func:`compare`)."""
        return compare(
            self.board.scene,
            seen,
            removed=self.board.removed,
            busy=set(self.board.active.values()) | set(self.board.holding.values()),
            tolerance_m=self.cell.config.verify_tolerance_m,
            guessed=self.board.guessed,
        )

    def _verify(self) -> Status:
        if not self.run.poll(self.last_look):
            self.feedback_message = "checking the shelf"
            return Status.RUNNING
        if self.run.error is not None:
            self.cell.busy_boxes.discard(self.step.box)
            return self.fail(f"{self.name}: {self.run.error}")
        assert self.run.result is not None
        perception = self.run.result.perception
        problem = self._differs(perception.scene)
        if problem and self.looks < self.cell.config.verify_looks:
            # One look can be fooled (a carried box passing in front of the shelf hides
            # part of it); a change that is real is still there a moment later.
            self.looks += 1
            self.feedback_message = f"looking again ({problem})"
            self.run.start()
            return Status.RUNNING
        # The new look's faces are watched from now on; the box is not busy any more.
        publish_perception(self.cell, self.run.result)
        self.cell.busy_boxes.discard(self.step.box)
        self.bb.scene = perception.scene
        if problem:
            self.cell.say("replan", problem=problem)
            self.bb.replan = True
            return self.fail(f"shelf changed: {problem}")
        return Status.SUCCESS


def compare(
    planned: Scene,
    seen: Scene,
    *,
    removed: set[int],
    busy: set[int],
    tolerance_m: float,
    guessed: set[int] | frozenset[int] = frozenset(),
) -> str | None:
    """How the seen shelf differs from the plan's expectation, or None.

    Boxes in ``guessed`` were inferred, not seen: they must be there, but where
    exactly is not checked.
    """
    expected = {b.id: b for b in planned.boxes if b.id not in removed}
    seen_ids = set(seen.ids())
    missing = sorted(set(expected) - seen_ids - busy)
    extra = sorted(seen_ids - set(expected) - busy)
    if missing:
        return f"box {', '.join(map(str, missing))} is gone"
    if extra:
        return f"I see a box I did not expect ({', '.join(map(str, extra))})"
    for box_id, b in expected.items():
        if box_id in busy | guessed or box_id not in seen_ids:
            continue
        d = sum((p - q) ** 2 for p, q in zip(b.position, seen.box(box_id).position, strict=True))
        if d**0.5 > tolerance_m:
            return f"box {box_id} moved {d**0.5 * 100:.0f} cm"
    return None


class RobotStep(StepBehaviour):
    """The robot extracts (or takes away the box it holds) or stabilises a box.

    When the cup finds nothing to seal on (the face was measured wrong: two flush boxes
    taken for one, a seam, a label), the robot stows (out of the camera's view), looks
    again and, if the look matches the plan, tries once more at the centre of the
    highest flat patch of the face (:mod:`perception.grip`);
    when that fails too, it asks the person to take the box (an extraction) or fails
    the step (a hold: the plan is made again).
    """

    def __init__(self, cell: Cell, step: Step, board: Board) -> None:
        super().__init__(cell, step, board)
        self.stage, self.retried = "skill", False
        self.grip_job: Job | None = None
        self.task: PersonTask | None = None
        self.regrip_box: Box | None = None

    def begin(self) -> None:
        self.stage, self.retried, self.worker = "skill", False, "robot"
        self.grip_job, self.task = None, None
        self._start_skill(self._target(self.board.scene.box(self.step.box)))

    def _target(self, box: Box, face_m: tuple[float, float, float] | None = None) -> BoxTarget:
        cfg = self.cell.config.skills
        scene = self.board.scene
        # Anything within the lift above it would be pushed up: a box resting on it, or
        # one bridging a few mm above it. A box taken off it already does not count:
        # not lifted, the box drags what it slides over along with it.
        reach_m = cfg.motion.lift_m + CONTACT_TOL_M
        above = [b for b in scene.boxes if b.id not in self.board.removed]
        loaded = any(self.step.box in supports_of(b, scene, reach_m) for b in above)
        target = BoxTarget.of(box, cfg.motion, loaded=loaded)
        return target if face_m is None else replace(target, face_m=face_m)

    def _start_skill(self, target: BoxTarget) -> None:
        cfg = self.cell.config.skills
        if self.step.action == "hold":
            self.skill = stabilise_skill(self.cell.fx, target, cfg)
        elif self.board.holding.get("robot") == self.step.box:
            self.skill = take_away_skill(self.cell.fx, target, cfg)
        else:
            self.skill = extract_skill(self.cell.fx, target, cfg)
        self.skill.start()

    def progress(self) -> tuple[Status, str | None]:
        if self.stage in ("skill", "back off"):
            return self._poll_skill()
        if self.stage == "look":
            return self._poll_look()
        if self.stage == "grip":
            return self._poll_grip()
        return self._poll_person()

    def _poll_skill(self) -> tuple[Status, str | None]:
        assert self.skill is not None
        p = self.skill.poll()
        self.feedback_message = p.phase
        if p.status is SkillStatus.RUNNING:
            return Status.RUNNING, None
        if p.status is SkillStatus.FAILURE:
            if self.stage == "skill" and p.cause == "no_grip":
                return self._no_grip(p.reason)
            return Status.FAILURE, p.reason
        if self.stage == "back off":
            self.stage = "look"
            self.run.start()
            return Status.RUNNING, None
        _held(self.cell, self.board, "robot", self.step)
        return Status.SUCCESS, None

    def _no_grip(self, reason: str | None) -> tuple[Status, str | None]:
        """The cup found no grip: back off and look again (once), then the person."""
        if not self.retried:
            # Out of the camera's view: the arm in front of the face hides what to look at.
            self.retried, self.stage = True, "back off"
            self.cell.say("regrip", box=self.step.box)
            self.skill = stow_skill(self.cell.fx, self.cell.config.skills)
            self.skill.start()
            return Status.RUNNING, None
        return self._ask_person(reason)

    def _ask_person(self, reason: str | None) -> tuple[Status, str | None]:
        if self.step.action != "extract" or self.step.box in self.board.holding.values():
            return Status.FAILURE, reason  # a hold the robot cannot make: plan again
        self.stage = "ask"
        self.skill = release_skill(self.cell.fx, self.cell.config.skills)
        self.skill.start()  # out of the person's way
        return Status.RUNNING, None

    def _poll_look(self) -> tuple[Status, str | None]:
        gone = self.board.removed
        last = self.bb.scene.replace_boxes([b for b in self.bb.scene.boxes if b.id not in gone])
        if not self.run.poll(last):
            self.feedback_message = "looking again for a grip"
            return Status.RUNNING, None
        if self.run.error is not None or self.run.result is None:
            return Status.FAILURE, f"no new look for a grip: {self.run.error}"
        look = self.run.result
        problem = self._differs(look.perception.scene)
        if problem:
            # The face was measured wrong, and the new look shows how: plan on it.
            publish_perception(self.cell, look)
            self.bb.scene = look.perception.scene
            self.cell.say("replan", problem=problem)
            return Status.FAILURE, f"the new look differs from the plan: {problem}"
        box = look.perception.scene.box(self.step.box)
        self.regrip_box = box
        self.grip_job = self.cell.workers.submit(
            "grip",
            _grip_of,
            look,
            box,
            self.cell.config.skills.cup_radius_m,
            latency_s=self.cell.config.perceive_latency_s,
        )
        self.stage = "grip"
        return Status.RUNNING, None

    def _poll_grip(self) -> tuple[Status, str | None]:
        assert self.grip_job is not None
        if not self.grip_job.ready(self.now()):
            self.feedback_message = "finding a flat spot to grip"
            return Status.RUNNING, None
        found: GripPoint | None = self.grip_job.result()
        if found is None:
            return self._ask_person(f"no flat spot on box {self.step.box} fits the cup")
        assert self.regrip_box is not None
        face = self.regrip_box.size[0] * self.regrip_box.size[2]
        if found.patch_area_m2 < PART_OF_FACE * face:
            # A seam split the face: the cup takes the box on top, the rest stays.
            self.cell.part_taken[self.step.box] = self.regrip_box
        self.stage = "skill"
        self._start_skill(self._target(self.regrip_box, found.point_m))
        return Status.RUNNING, None

    def _poll_person(self) -> tuple[Status, str | None]:
        """Back off, then ask the person to take the box, then wait for their answer."""
        if self.stage == "ask":
            assert self.skill is not None
            p = self.skill.poll()
            if p.status is SkillStatus.RUNNING:
                return Status.RUNNING, None
            op = self.cell.rig.operator
            if op.state().task is not None or "human" in self.board.active:
                self.feedback_message = "waiting for the person to be free"
                return Status.RUNNING, None
            self.cell.say("no_grip_ask", box=self.step.box)
            try:
                at_m = face_of(self.board.scene, self.step.box)
                self.task = op.give("extract", self.step.box, at_m=at_m)
            except HalError as e:
                return Status.FAILURE, f"the person could not be asked to take box: {e}"
            self.board.lent, self.stage, self.worker = self.step.box, "asked", "human"
            return Status.RUNNING, None
        assert self.task is not None
        st = self.cell.rig.operator.state()
        answer = st.answer_to(self.task.task_id)
        if answer is None and st.task is not None and st.task.task_id == self.task.task_id:
            self.feedback_message = f"the person takes box {self.step.box} for the robot"
            return Status.RUNNING, None
        self.board.lent = None
        if answer is None or answer.outcome != "done":
            box = self.step.box
            return Status.FAILURE, f"the cup cannot grip box {box}, and the person did not take it"
        return Status.SUCCESS, None

    def terminate(self, new_status: Status) -> None:
        if new_status is Status.INVALID:
            if self.grip_job is not None:
                self.grip_job.cancel()
            if self.board.lent == self.step.box:
                self.board.lent = None
        super().terminate(new_status)


#: A grip patch smaller than this fraction of the face it was found on is part of it.
PART_OF_FACE = 0.6


def _grip_of(look: Look, box: Box, cup_radius_m: float) -> GripPoint | None:
    """The worker job: where the cup can seal on ``box`` in ``look`` (perception.grip)."""
    return grip_point(
        look.perception.points, lab_image(look.frame.color), box, cup_radius_m=cup_radius_m
    )


class PersonStep(StepBehaviour):
    """Ask the person to extract or hold a box, then wait for their answer.

    RUNNING until the person answers the task (Done / Can't at the kiosk, or by
    voice); SUCCESS on done, FAILURE on can't or when the task was taken back.
    """

    def begin(self) -> None:
        op = self.cell.rig.operator
        at = face_of(self.board.scene, self.step.box)
        kind = "hold" if self.step.action == "hold" else "extract"
        self.cell.say("please_hold" if kind == "hold" else "please_take", box=self.step.box)
        self.task = op.give(kind, self.step.box, at_m=at)

    def progress(self) -> tuple[Status, str | None]:
        st = self.cell.rig.operator.state()
        answer = st.answer_to(self.task.task_id)
        if answer is None and st.task is not None and st.task.task_id == self.task.task_id:
            self.feedback_message = f"the person is on box {self.step.box}"
            return Status.RUNNING, None
        if answer is None or answer.outcome != "done":
            # Can't, or the task was taken back: the person did not do it.
            return Status.FAILURE, f"the person could not {self.step.action} box {self.step.box}"
        _held(self.cell, self.board, "human", self.step)
        return Status.SUCCESS, None


def _held(cell: Cell, board: Board, agent: str, step: Step) -> None:
    """Book-keeping after a step: a hold begins, an extraction ends one."""
    if step.action == "hold":
        board.holding[agent] = step.box
        cell.held_boxes.add(step.box)
        if agent == "human":
            cell.person_holding = (step.box, face_of(board.scene, step.box))
    elif board.holding.get(agent) == step.box:
        del board.holding[agent]
        cell.held_boxes.discard(step.box)
        if agent == "human":
            cell.person_holding = None


class PersonPutsAway(CellBehaviour):
    """After a failed plan: the person takes away the box they still hold.

    RUNNING while the person finishes a task they are on, then while they take the
    held box away; SUCCESS when they hold nothing (at once, or once it is away);
    FAILURE with ``failure`` when they could not (nobody may plan around a box a
    hand still holds).
    """

    keys = ("failure",)

    def initialise(self) -> None:
        self.task: PersonTask | None = None

    def update(self) -> Status:
        op = self.cell.rig.operator
        st = op.state()
        if self.task is None:
            held = self.cell.person_holding  # the tree's own record: asked to hold, done
            if held is not None and _taken_away(st, held[0]):
                # A task given before the replan took it away (the person said done).
                self.cell.held_boxes.discard(held[0])
                self.cell.person_holding = held = None
            if st.task is not None:
                self.feedback_message = "waiting for the person to finish their task"
                return Status.RUNNING
            if held is None:
                return Status.SUCCESS
            box, at = held
            self.cell.say("put_away", box=box)
            try:
                self.task = op.give("extract", box, at_m=at)
            except HalError as e:
                return self.fail(f"the person could not take away box {box}: {e}")
            return Status.RUNNING
        answer = st.answer_to(self.task.task_id)
        if answer is not None and answer.outcome == "done":
            assert self.cell.person_holding is not None
            self.cell.held_boxes.discard(self.cell.person_holding[0])
            self.cell.person_holding = None
            return Status.SUCCESS
        if answer is not None or st.task is None or st.task.task_id != self.task.task_id:
            return self.fail("the person could not take away the box they hold")
        self.feedback_message = "the person takes away the box they hold"
        return Status.RUNNING


def _taken_away(st: OperatorState, box: int) -> bool:
    """Whether the last task the person answered done about ``box`` took it away."""
    done = [a for a in st.answers if a.box_id == box and a.outcome == "done"]
    return bool(done) and done[-1].kind == "extract"


class BuildExecution(CellBehaviour):
    """Put the plan's lanes under the execute placeholder. SUCCESS."""

    keys = ("plan", "scene")

    def __init__(self, name: str, cell: Cell, placeholder: py_trees.composites.Sequence) -> None:
        super().__init__(name, cell)
        self.placeholder = placeholder

    def update(self) -> Status:
        plan: ExecPlan = self.bb.plan
        board = Board(scene=self.bb.scene, guessed=frozenset(self.cell.inferred_boxes))
        lanes = []
        for agent, cls in (("robot", RobotStep), ("human", PersonStep)):
            steps = [cls(self.cell, s, board) for s in plan.steps if s.agent == agent]
            if steps:
                lanes.append(py_trees.composites.Sequence(f"{agent} lane", True, steps))
        self.placeholder.remove_all_children()
        if lanes:
            self.placeholder.add_child(
                py_trees.composites.Parallel(
                    "lanes", py_trees.common.ParallelPolicy.SuccessOnAll(), lanes
                )
            )
        self.cell.busy_boxes.clear()
        self.cell.held_boxes.clear()
        return Status.SUCCESS
