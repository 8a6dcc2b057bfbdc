"""Answers to status questions ("what are you doing?", "why that order?", "what should I do?").

Owns :class:`StatusFacts`, the plain-data context the answers come from (the
caller fills it from the plan; this module does not import plan/), the template
answers, and the optional LLM answer, which is used only when it arrives in
time and mentions no box the facts do not.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from interaction.errors import LlmError
from interaction.types import StatusTopic

if TYPE_CHECKING:
    from interaction.llm import LlmParser


@dataclass(frozen=True, kw_only=True)
class StatusFacts:
    """What the robot knows about its work, as plain data.

    Attributes:
        action: what the robot is doing ("extracting", "holding", "waiting"), or None.
        target: the box it acts on, or None.
        plan: remaining removal order (box ids, next first).
        rests_on: box id -> ids of the boxes it rests on.
        person_task: what the person should do, in words, or None.
    """

    action: str | None = None
    target: int | None = None
    plan: tuple[int, ...] = ()
    rests_on: Mapping[int, tuple[int, ...]] = field(default_factory=dict)
    person_task: str | None = None

    def box_ids(self) -> set[int]:
        ids = set(self.plan) | set(self.rests_on)
        for v in self.rests_on.values():
            ids.update(v)
        if self.target is not None:
            ids.add(self.target)
        return ids


def _list(ids: tuple[int, ...] | list[int]) -> str:
    words = [f"box {i}" for i in ids]
    if len(words) <= 1:
        return "".join(words)
    return ", ".join(words[:-1]) + " and " + words[-1]


def template_answer(topic: StatusTopic, facts: StatusFacts) -> str:
    """A deterministic answer from the facts alone."""
    if topic == "doing":
        if facts.action and facts.target is not None:
            now = f"I am {facts.action} box {facts.target}."
        elif facts.action:
            now = f"I am {facts.action}."
        else:
            now = "I am not doing anything right now."
        nxt = f" Next: {_list(list(facts.plan[:3]))}." if facts.plan else ""
        return now + nxt
    if topic == "todo":
        return facts.person_task or "Nothing right now; please stay clear of the arm."
    # why: the first box of the plan goes first because nothing rests on it.
    if not facts.plan:
        return "There is no plan yet."
    first = facts.plan[0]
    on_first = [b for b, below in facts.rests_on.items() if first in below]
    why = f"Box {first} goes first because nothing rests on it"
    if on_first:
        why = f"Box {first} goes first once {_list(on_first)} is off it"
    later = [
        b
        for b in facts.plan[1:4]
        if facts.rests_on and any(b in below for below in facts.rests_on.values())
    ]
    if later:
        why += f"; {_list(later)} hold up other boxes, so they wait"
    return why + "."


def answer(
    topic: StatusTopic,
    facts: StatusFacts,
    *,
    llm: LlmParser | None = None,
    timeout_s: float = 3.0,
) -> tuple[str, str]:
    """(answer, source): the LLM's answer when valid and in time, else the template."""
    base = template_answer(topic, facts)
    if llm is None:
        return base, "template"
    question = {
        "doing": "What are you doing?",
        "why": "Why that order?",
        "todo": "What should I do?",
    }[topic]
    prompt = (
        "A robot clears boxes from a shelf with a worker. Facts: "
        f"doing: {facts.action or 'nothing'} {facts.target or ''}; removal order: "
        f"{', '.join(map(str, facts.plan)) or 'none'}; resting on: "
        + "; ".join(
            f"box {b} rests on {', '.join(map(str, v))}" for b, v in facts.rests_on.items() if v
        )
        + f"; worker task: {facts.person_task or 'none'}.\n"
        f"Worker: {question}\nRobot (one short sentence):"
    )
    try:
        text = llm.complete(prompt, max_tokens=40, timeout_s=timeout_s)
    except LlmError:
        return base, "template"
    mentioned = {int(m) for m in re.findall(r"\b\d+\b", text)}
    if not text or len(text) > 300 or not mentioned <= facts.box_ids():
        return base, "template"
    return text, "llm"
