"""Every sentence the robot says, keyed by what it is for, with the kind of act it is.

The tree says ``cell.say("ack_box", box=3)``; this table gives the act kind
(:class:`~hal.types.ActKind`, what code that reacts to the robot reads: the
simulated person, the kiosk) and the English template. A :class:`Phrasebook` may
reword any template (another wording, another language) without touching the
code: the kinds and the fields stay.
"""

from __future__ import annotations

import string
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from hal.types import ActKind, RobotAct

K = ActKind

#: key -> (act kind, English template). Fields in braces are filled by the caller.
PHRASES: dict[str, tuple[ActKind, str]] = {
    # perceiving and grounding the request
    "clear_view": (K.CLEAR_VIEW, "Please lower your arm so that I can see the shelf."),
    "which_box": (K.QUESTION, "{question}"),
    "point_please": (K.POINT_REQUEST, "{question}"),
    "confirm_box": (K.CONFIRM_BOX, "Do you mean box {box}, the {colour} one I highlight? OK?"),
    "remainder_confirm": (
        K.CONFIRM_BOX,
        "Box {old} was more than one box, and I took one of them. "
        "Is box {box}, the {colour} one I highlight, the one you want?",
    ),
    "reply": (K.REPLY, "{reply}"),
    "not_understood": (K.REPORT, "Sorry, I did not understand that."),
    "no_answer_idle": (K.REPORT, "I got no answer, so I will not do anything."),
    "still_ambiguous": (K.REPORT, "I still cannot tell which box you mean; please start again."),
    "none_confirmed": (K.REPORT, "Then I cannot tell which box you mean; please start again."),
    "ack_clear": (K.ACK, "OK, I will clear the shelf."),
    "ack_box": (K.ACK, "OK, box {box}."),
    # planning and sharing the work
    "renumbered": (K.REPORT, "Box {old} is box {new} in my new view."),
    "unsafe": (K.REPORT, "I cannot do that safely: {reason}."),
    "planner_failed": (K.REPORT, "My planner failed, so I stop this task."),
    "plan": (K.EXPLANATION, "{split}{why}."),
    "plan_ok": (K.PROPOSAL, "{split}{why}. OK?"),
    "alone": (K.ACK, "All right, I will try to do it alone."),
    "no_answer_stop": (K.REPORT, "I got no answer, so I stop this task."),
    # carrying it out
    "replan": (K.REPORT, "The shelf is not as I planned ({problem}); I will plan again."),
    "please_take": (K.INSTRUCTION, "Please take box {box} now."),
    "please_hold": (K.INSTRUCTION, "Please hold box {box} now."),
    "put_away": (K.INSTRUCTION, "Please take box {box}, which you are holding, off the shelf now."),
    "regrip": (
        K.REPORT,
        "My cup found no grip on box {box}; I will look again and try another spot.",
    ),
    "no_grip_ask": (
        K.INSTRUCTION,
        "My cup cannot grip box {box}. Please take box {box} off the shelf for me.",
    ),
    "done_clear": (K.REPORT, "The shelf is clear."),
    "done_gone": (K.REPORT, "Box {box} is no longer on the shelf."),
    "target_moved": (
        K.REPORT,
        "Box {box} is not where it was, and box {like} looks like it; it may have fallen. "
        "Please tell me again which box you want.",
    ),
    "target_dropped": (
        K.REPORT,
        "I lost box {box} from the cup on the way out; it may have fallen. Please check "
        "the shelf and the floor in front of it, then tell me again which box you want.",
    ),
    "target_loose": (
        K.REPORT,
        "Box {box} is not where it was, and I see a box hanging out of the shelf; it may "
        "have fallen. Please check the shelf, then tell me again which box you want.",
    ),
    "done_off": (K.REPORT, "Box {box} is off the shelf."),
    # stopping and resuming
    "stopped": (K.RESUME_PROMPT, "Stopped: {why}. Say resume when it is safe."),
    "cannot_resume": (K.REPORT, "I cannot resume yet: {left}."),
    "resuming": (K.ACK, "Resuming."),
    "give_up_stopped": (
        K.REPORT,
        "I have been stopped for {seconds} seconds and {left}; I give up this task and stay "
        "stopped until a person resumes.",
    ),
}


def fields_of(template: str) -> frozenset[str]:
    """The names in braces of a template."""
    return frozenset(name for _, name, _, _ in string.Formatter().parse(template) if name)


@dataclass(frozen=True)
class Phrasebook:
    """The templates the robot speaks with: :data:`PHRASES`, with some reworded.

    Raises:
        ValueError: a rewording of an unknown key, or one that uses a field its key
            does not provide (it could not be filled).
    """

    rewordings: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for key, template in self.rewordings.items():
            if key not in PHRASES:
                raise ValueError(f"phrases: {key!r} is not a robot phrase (see PHRASES)")
            extra = fields_of(template) - fields_of(PHRASES[key][1])
            if extra:
                raise ValueError(f"phrases.{key}: {sorted(extra)} are not fields of {key!r}")

    def act(self, key: str, *, box: int | None = None, **fields: Any) -> RobotAct:
        """The act for ``key``, its sentence filled with ``fields`` (and ``box``)."""
        kind, template = PHRASES[key]
        text = self.rewordings.get(key, template).format(box=box, **fields)
        return RobotAct(kind=kind, text=text, box_id=box)
