"""Plain values of the interaction layer: intents and grounding results.

Every value here is a frozen dataclass or an enum, loggable as JSON with
``to_dict()``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Literal


class Intent(StrEnum):
    """What the person wants; the JSON names are the enum values."""

    EXTRACT = "extract"
    CLEAR = "clear"
    STABILISE = "stabilise"
    STOP = "stop"
    RESUME = "resume"
    CANCEL = "cancel"
    STATUS = "status"
    YES = "yes"
    NO = "no"
    HELP = "help"
    UNKNOWN = "unknown"


#: Intents that act on one box and therefore need a target.
TARGETED_INTENTS = frozenset({Intent.EXTRACT, Intent.STABILISE})
#: Intents that make the robot move (never produced from audio nobody understood).
MOTION_INTENTS = frozenset({Intent.EXTRACT, Intent.CLEAR, Intent.STABILISE, Intent.RESUME})

Source = Literal["rules", "llm"]
StatusTopic = Literal["doing", "why", "todo"]


@dataclass(frozen=True, kw_only=True)
class Grounding:
    """The answer to one utterance.

    Attributes:
        intent: what the person wants.
        target: the box id the intent acts on, or None.
        candidates: ids still in question (the target alone when resolved).
        question: a clarifying question to say, or None.
        ask_to_point: the person should point at the box (deictic words, no point).
        source: "rules" or "llm" (the fallback re-parsed what the rules could not).
        reply: what the robot says back (a confirmation, the question, or help).
        status_topic: for ``status``: "doing", "why" or "todo".
    """

    intent: Intent
    target: int | None = None
    candidates: tuple[int, ...] = ()
    question: str | None = None
    ask_to_point: bool = False
    source: Source = "rules"
    reply: str = ""
    status_topic: StatusTopic | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def clarify(self) -> bool:
        """True when the robot asks which box (not when it asks the person to point)."""
        return self.question is not None and not self.ask_to_point

    def to_dict(self) -> dict[str, Any]:
        """The JSON form printed by ``shelfmate ground --json``."""
        return {
            "intent": self.intent.value,
            "target": self.target,
            "candidates": list(self.candidates),
            "question": self.question,
            "ask_to_point": self.ask_to_point,
            "source": self.source,
            "reply": self.reply,
            "status_topic": self.status_topic,
        }
