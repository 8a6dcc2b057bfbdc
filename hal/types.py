"""Plain, typed values that cross the HAL: poses, device states, camera frames.

All positions are metres in the shelf frame unless the name says otherwise.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from core.frames import Pose


@dataclass(frozen=True)
class ArmState:
    """What the arm reports: joint angles, TCP pose, motion and fault flags."""

    t_s: float
    q_rad: tuple[float, ...]
    tcp: Pose
    moving: bool
    motion_id: int
    fault: str | None = None


@dataclass(frozen=True)
class SuctionState:
    """Vacuum on or off, and whether the cup is holding something."""

    t_s: float
    vacuum_on: bool
    holding: bool
    held_box: int | None = None
    fault: str | None = None


TASK_KINDS = ("extract", "hold")
ANSWERS = ("done", "cant")


@dataclass(frozen=True)
class PersonTask:
    """A task given to the person: take a box off the shelf, or hold it in place.

    ``box_id`` is the system's id (what the kiosk shows); ``at_m`` the centre of the
    box's front face as perceived (shelf frame), so the person can find the box meant.
    """

    task_id: int
    kind: str  # one of TASK_KINDS
    box_id: int
    given_s: float
    at_m: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class TaskAnswer:
    """How the person ended a task: ``done`` or ``cant``, from the kiosk or by voice."""

    task_id: int
    kind: str  # the task's kind (one of TASK_KINDS)
    box_id: int  # the task's box
    outcome: str  # one of ANSWERS
    t_s: float
    source: str = "kiosk"  # "kiosk" (a button) | "speech"


class ActKind(enum.StrEnum):
    """What a robot sentence does; code that reacts to the robot reads this, never the words.

    The kinds that expect an answer are :data:`ASKING_ACTS`.
    """

    ACK = "ack"  # "OK, box 3." "Resuming."
    QUESTION = "question"  # which box is meant (say it, describe it or point)
    POINT_REQUEST = "point_request"  # please point at the box you mean
    CONFIRM_BOX = "confirm_box"  # yes / no: is the highlighted box the one?
    PROPOSAL = "proposal"  # the plan and the person's share: yes / no
    EXPLANATION = "explanation"  # the plan, nothing to answer
    INSTRUCTION = "instruction"  # a task for the person (take / hold box N)
    CLEAR_VIEW = "clear_view"  # please lower your arm
    RESUME_PROMPT = "resume_prompt"  # stopped; say resume when it is safe
    REPLY = "reply"  # an answer to the person's question (status, help)
    REPORT = "report"  # what happened: done, failed, cannot


ASKING_ACTS = frozenset(
    {ActKind.QUESTION, ActKind.POINT_REQUEST, ActKind.CONFIRM_BOX, ActKind.PROPOSAL}
)


@dataclass(frozen=True)
class RobotAct:
    """One thing the robot says: its kind, the sentence, and the box it is about."""

    kind: ActKind
    text: str
    box_id: int | None = None
    t_s: float = 0.0

    @property
    def asks(self) -> bool:
        return self.kind in ASKING_ACTS


@dataclass(frozen=True)
class OperatorState:
    """What the station knows of the person: the open task, the answers, what was told."""

    t_s: float
    task: PersonTask | None
    answers: tuple[TaskAnswer, ...] = ()
    told: tuple[RobotAct, ...] = ()

    def answer_to(self, task_id: int) -> TaskAnswer | None:
        """The answer to one task, if it has one."""
        return next((a for a in self.answers if a.task_id == task_id), None)


@dataclass(frozen=True)
class Utterance:
    """A sentence the person said or typed, when, and where it came from."""

    t_s: float
    text: str
    source: str = "speech"  # "speech" (the microphone) | "text" (typed at the kiosk)
