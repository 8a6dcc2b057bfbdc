"""The cell: one robot, one person, their devices, and what the tree's behaviours share.

:class:`CellConfig` holds the tree's settings (tick rate, modelled latencies,
timeouts, who may work); :class:`Cell` wires a :class:`~hal.factory.Rig` to the
workers, the camera stream, the hazards, the perceiver and the dialogue. The
behaviours get the cell at construction; plain mission data (request, goal,
scene, plan) lives on the py_trees blackboard so that it is logged.
"""

from __future__ import annotations

import itertools
import queue
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from bt.commands import LoggedArm
from bt.services import CameraStream, Hazards, MotionMonitor, Outbox, Workers
from core.frames import Frame
from core.scene import Box
from hal.errors import ConfigError
from hal.factory import Rig
from hal.kinematics import Capsule, link_capsules
from hal.types import RobotAct
from interaction.dialogue import Dialogue
from interaction.phrases import Phrasebook
from perception.perceive import Perceiver, PerceptionConfig
from plan.pipeline import PlanConfig
from skills import SkillConfig
from skills.base import Effectors


@dataclass(frozen=True, kw_only=True)
class CellConfig:
    """Settings of the tree. Times in seconds of the cell's clock."""

    tick_hz: float = 10.0
    #: On a lockstep clock (simulated) results of workers are handed over after these
    #: modelled latencies; on the wall clock, when they are ready.
    perceive_latency_s: float = 0.3
    plan_latency_s: float = 1.0
    #: A plan not back this long after it was asked for: the planner is taken as hung
    #: (its process is ended and started again on the next plan) and the task fails.
    plan_timeout_s: float = 120.0
    answer_timeout_s: float = 20.0
    max_questions: int = 3
    max_replans: int = 6
    max_frame_age_s: float = 2.5
    #: A look whose frame was dropped asks for the next one, this many times.
    frame_retries: int = 10
    #: Stopped this long with a cause a resume cannot clear (a camera that sends
    #: nothing new): the task is given up; the cell stays stopped (never resumes itself).
    give_up_stopped_s: float = 60.0
    monitor_period_s: float = 1.0
    #: Injected late tick: after this many ticks the loop stalls once for ``stall_s``
    #: (a long garbage collection, a swapped-out process) while the world goes on.
    stall_after_ticks: int | None = None
    stall_s: float = 0.5
    motion_threshold_m: float = 0.03
    #: A box found more than this from where it was expected means the shelf changed.
    verify_tolerance_m: float = 0.05
    #: Looks at the shelf after a removal before a difference from the plan counts
    #: (a box carried across the front can hide part of the shelf for a moment).
    verify_looks: int = 3
    #: Who may work: "shared", "robot" (robot only) or "human" (person only).
    roles: str = "shared"
    #: What "take this box" means: "extract" (safe sequence) or "assist" (with a hold).
    extract_kind: str = "extract"
    #: Who holds in an assisted extraction: "robot" or "human".
    holder: str = "robot"
    skills: SkillConfig = field(default_factory=SkillConfig)
    plan: PlanConfig = field(default_factory=PlanConfig)
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    #: What the robot says, by phrase key (interaction.phrases); rewordings allowed.
    phrases: Phrasebook = field(default_factory=Phrasebook)

    def __post_init__(self) -> None:
        if not 1 <= self.tick_hz <= 100:
            raise ConfigError(f"CellConfig.tick_hz must be within [1, 100], got {self.tick_hz}")
        choices = {
            "roles": ("shared", "robot", "human"),
            "extract_kind": ("extract", "assist"),
            "holder": ("robot", "human"),
        }
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise ConfigError(
                    f"CellConfig.{name} {getattr(self, name)!r} is unknown "
                    f"(allowed: {', '.join(allowed)})"
                )
        if self.verify_looks < 1:
            raise ConfigError(f"CellConfig.verify_looks must be >= 1, got {self.verify_looks}")
        if self.stall_after_ticks is not None and self.stall_after_ticks < 0:
            raise ConfigError(
                f"CellConfig.stall_after_ticks must be >= 0, got {self.stall_after_ticks}"
            )
        if not 0 <= self.stall_s <= 10:
            raise ConfigError(f"CellConfig.stall_s must be within [0, 10], got {self.stall_s}")
        if self.frame_retries < 0:
            raise ConfigError(f"CellConfig.frame_retries must be >= 0, got {self.frame_retries}")
        for name in (
            "answer_timeout_s",
            "max_frame_age_s",
            "monitor_period_s",
            "give_up_stopped_s",
            "plan_timeout_s",
        ):
            if not getattr(self, name) > 0:
                raise ConfigError(f"CellConfig.{name} must be > 0")

    @property
    def period_s(self) -> float:
        return 1.0 / self.tick_hz


class Cell:
    """Everything the behaviours use, built around a configured and active rig."""

    def __init__(
        self, rig: Rig, config: CellConfig | None = None, perceiver: Perceiver | None = None
    ) -> None:
        self.rig = rig
        self.config = config or CellConfig()
        #: What the planner works with: its settings, timed by this rig's arm and the
        #: skills' own motion (one source for what the robot does and how long it takes).
        plan = self.config.plan
        timing = replace(plan.timing, arm=rig.arm.spec(), motion=self.config.skills.motion)
        self.plan_config = replace(plan, timing=timing)
        self.clock = rig.clock
        self.outbox = Outbox()
        self.hazards = Hazards()
        #: The arm as the tree commands it (each command also logged; a failed motion
        #: command latches arm_fault).
        self.arm = LoggedArm(rig.arm, self.outbox, rig.clock, self.hazards)
        self.fx = Effectors(self.arm, rig.suction)
        self.workers = Workers(rig.clock)
        self.stream = CameraStream(
            rig.camera, rig.clock, monitor_period_s=self.config.monitor_period_s
        )
        self.monitor = MotionMonitor(self.config.motion_threshold_m)
        self.perceiver = perceiver or Perceiver(self.config.perception)
        self.dialogue = Dialogue()
        #: Typed text and button presses from a kiosk (thread-safe).
        self.inputs: queue.Queue[tuple[str, str]] = queue.Queue()
        #: Box ids being worked on (not watched for unexpected motion).
        self.busy_boxes: set[int] = set()
        #: Box ids held by the cup or the person's hand (they need no support below).
        self.held_boxes: set[int] = set()
        #: Box ids the last published look inferred (not seen: their pose is a guess).
        self.inferred_boxes: set[int] = set()
        #: The box the person holds for the robot (id, where on its face), kept across
        #: replans so that the person is asked to put it away.
        self.person_holding: tuple[int, tuple[float, float, float]] | None = None
        #: Boxes the cup took only a part of (a second grip on the highest flat patch of
        #: a face that was two boxes), as they were seen: what is left there is theirs.
        self.part_taken: dict[int, Box] = {}
        #: The boxes taken off the shelf in this task (by the robot or the person).
        self.taken: set[int] = set()
        #: The box the robot works on now (its cup may hold it), and the boxes its cup
        #: lost in this task: where those went, nobody saw.
        self.robot_box: int | None = None
        self.dropped: set[int] = set()
        #: Perceive with the geometric segmenter: the configured one's scene could not
        #: stand in the twin. The looks that check a plan use the segmenter whose scene
        #: it was made on; a scene that cannot stand switches again; a task's end resets.
        self.cross_check = False
        self.moved_boxes: list[int] = []
        self.outcome: dict[str, Any] | None = None
        self.task_ids = itertools.count(1)
        self.plan_ids = itertools.count(1)
        self.questions_asked = 0
        self.stream.on_frame(self._watch)

    # --- what the robot says -------------------------------------------------
    def say(self, key: str, *, box: int | None = None, **fields: Any) -> RobotAct:
        """Say the phrase ``key`` (interaction.phrases) to the person, and log it.

        Acts that ask something (a question, a proposal) count as questions asked.
        """
        act = self.config.phrases.act(key, box=box, **fields)
        self.rig.operator.tell(act)
        if act.asks:
            self.questions_asked += 1
        self.outbox.put(
            "/dialogue",
            {
                "t_s": self.clock.now(),
                "kind": "asked" if act.asks else "said",
                "text": act.text,
                "source": "robot",
                "act": act.kind.value,
                "latency_ms": None,
                "stt_ms": None,
                "llm_ms": None,
            },
        )
        return act

    # --- the robot's own body ---------------------------------------------------
    def robot(self) -> list[Capsule]:
        """The arm's links where its joint state and calibration put them (shelf frame):
        what the camera sees of the robot itself."""
        q = np.asarray(self.rig.arm.state().q_rad, dtype=np.float64)
        return link_capsules(self.rig.arm.spec().model().frames(q))

    # --- kiosk inputs ----------------------------------------------------------
    def press_stop(self) -> None:
        self.inputs.put(("stop", ""))

    def press_resume(self) -> None:
        self.inputs.put(("resume", ""))

    def type_text(self, text: str) -> None:
        self.inputs.put(("text", text))

    # --- watching the shelf ------------------------------------------------------
    def _watch(self, frame: Frame) -> None:
        # Something in front of a face (a pointing arm, a box carried past) is nearer
        # than the face and is not counted as motion (MotionMonitor.moved).
        self.moved_boxes = self.monitor.moved(frame, self.busy_boxes)

    def close(self) -> None:
        self.workers.shutdown()
