"""Grounding an utterance, and the dialogue state that carries a question over.

Owns :func:`ground` (stateless: one utterance, one scene, an optional pointed
point) and :class:`Dialogue` (remembers a pending clarifying question, so that
"the top one" or "box 5" answers it, and the last target, so that "it" refers
to it). The optional LLM fallback re-parses only what the rules could not.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

from core.scene import Scene
from interaction import spatial
from interaction.parser import NOT_A_REQUEST_REASONS, Parsed, RefExpr, parse
from interaction.resolver import Point, Resolution, resolve
from interaction.types import TARGETED_INTENTS, Grounding, Intent

if TYPE_CHECKING:
    from interaction.llm import LlmParser

HELP_TEXT = (
    "You can say: take box 3, the small blue one, third from the left, the box on top of "
    "the red one, this one (and point), hold box 2, clear the shelf, stop, resume, cancel, "
    "what are you doing, why that order, what should I do."
)
_NUMBER_WORDS = ("zero", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine")
_MAX_LISTED = 6


@dataclass(frozen=True, kw_only=True)
class Pending:
    """A clarifying question waiting for its answer."""

    intent: Intent
    candidates: tuple[int, ...]
    ask_to_point: bool = False


class Dialogue:
    """One conversation with one person: a pending question and the last target."""

    def __init__(self) -> None:
        self.pending: Pending | None = None
        self.last_target: int | None = None

    def reset(self) -> None:
        self.pending = None
        self.last_target = None

    def ground(
        self,
        scene: Scene,
        utterance: str,
        point: Point | None = None,
        *,
        llm: LlmParser | None = None,
        llm_timeout_s: float = 3.0,
    ) -> Grounding:
        """Ground ``utterance``, answering a pending question when it is an answer."""
        parsed = parse(utterance)
        pending = self.pending
        if (
            pending is not None
            and pending.candidates
            and not pending.ask_to_point
            and point is None
            and parsed.normalised.tokens == ("right",)
        ):
            # "Which one?" - "right": the right one, not "that is right".
            parsed = replace(parsed, intent=None, ref=RefExpr(h="right"))
        if pending is not None and _answers(parsed, pending, point):
            ref = parsed.ref or RefExpr(deictic=True)
            res = resolve(
                ref, scene, point=point, within=pending.candidates, last_target=self.last_target
            )
            g = _from_resolution(pending.intent, ref, res, scene)
        else:
            g = ground_parsed(
                parsed,
                scene,
                utterance,
                point,
                last_target=self.last_target,
                llm=llm,
                llm_timeout_s=llm_timeout_s,
            )
        self._update(g)
        return g

    def _update(self, g: Grounding) -> None:
        if g.intent in TARGETED_INTENTS and g.target is None and g.question and g.candidates:
            self.pending = Pending(
                intent=g.intent, candidates=g.candidates, ask_to_point=g.ask_to_point
            )
        elif g.intent in (Intent.STATUS, Intent.HELP, Intent.UNKNOWN) and self.pending:
            pass  # a side question keeps the pending question open
        else:
            self.pending = None
        if g.target is not None:
            self.last_target = g.target


def _answers(parsed: Parsed, pending: Pending, point: Point | None) -> bool:
    if parsed.intent in (Intent.STOP, Intent.CANCEL, Intent.CLEAR, Intent.STATUS, Intent.HELP):
        return False
    if parsed.ref is not None and not parsed.ref.is_empty():
        return parsed.intent in (None, Intent.YES, Intent.NO, pending.intent)
    # "yes" / "here" / "that one" with a pointed point answers an ask-to-point.
    return point is not None and parsed.intent in (None, Intent.YES, pending.intent)


def ground(
    scene: Scene,
    utterance: str,
    point: Point | None = None,
    *,
    llm: LlmParser | None = None,
    llm_timeout_s: float = 3.0,
) -> Grounding:
    """Ground one utterance with no dialogue history."""
    return ground_parsed(
        parse(utterance), scene, utterance, point, llm=llm, llm_timeout_s=llm_timeout_s
    )


#: What the LLM is not asked about: nothing to read, or the rules decided it is no request.
_NO_LLM_REASONS = frozenset({"empty", "too long"}) | NOT_A_REQUEST_REASONS


def ground_parsed(
    parsed: Parsed,
    scene: Scene,
    utterance: str,
    point: Point | None,
    *,
    last_target: int | None = None,
    llm: LlmParser | None = None,
    llm_timeout_s: float = 3.0,
) -> Grounding:
    """Ground what the parser made of ``utterance`` (LLM fallback when not understood)."""
    if not parsed.understood:
        if llm is not None and parsed.reason not in _NO_LLM_REASONS:
            from interaction.llm import llm_grounding

            g = llm_grounding(llm, scene, utterance, timeout_s=llm_timeout_s)
            if g is not None:
                return g
        return Grounding(intent=Intent.UNKNOWN, reply=_unknown_reply(parsed))
    intent = parsed.intent or Intent.EXTRACT
    if intent in TARGETED_INTENTS:
        ref = parsed.ref or RefExpr()
        if ref.is_empty():
            return Grounding(
                intent=intent,
                candidates=tuple(sorted(scene.ids())),
                question="Which box do you mean? Say its number, describe it or point at it.",
                reply="Which box do you mean? Say its number, describe it or point at it.",
            )
        res = resolve(ref, scene, point=point, last_target=last_target)
        return _from_resolution(intent, ref, res, scene)
    return Grounding(
        intent=intent, reply=_simple_reply(intent, parsed), status_topic=parsed.status_topic
    )


def _from_resolution(intent: Intent, ref: RefExpr, res: Resolution, scene: Scene) -> Grounding:
    if len(res.candidates) == 1:
        t = res.candidates[0]
        verb = "take" if intent is Intent.EXTRACT else "hold"
        return Grounding(
            intent=intent,
            target=t,
            candidates=res.candidates,
            reply=f"OK, I will {verb} box {t}, {spatial.describe_position(scene.box(t), scene)}.",
        )
    if res.ask_to_point:
        q = "Please point at the box you mean."
        return Grounding(
            intent=intent, candidates=res.candidates, question=q, ask_to_point=True, reply=q
        )
    if not res.candidates:
        q = f"I don't see a {res.missing or 'box like that'}. Which box do you mean?"
        return Grounding(intent=intent, question=q, reply=q)
    q = clarifying_question(res.candidates, ref, scene)
    return Grounding(intent=intent, candidates=res.candidates, question=q, reply=q)


def clarifying_question(ids: Sequence[int], ref: RefExpr, scene: Scene) -> str:
    """The question naming each candidate with its id and position.

    Example: "There are two blue boxes: box 2 at the top left and box 5 at the
    bottom right. Which one?"
    """
    n = len(ids)
    count = _NUMBER_WORDS[n] if n < len(_NUMBER_WORDS) else str(n)
    noun = _noun_phrase(ref)
    if n > _MAX_LISTED:
        return f"There are {count} {noun}. Which one? Say its number or point at it."
    parts = [f"box {i} {spatial.describe_position(scene.box(i), scene)}" for i in ids]
    listed = ", ".join(parts[:-1]) + " and " + parts[-1]
    return f"There are {count} {noun}: {listed}. Which one?"


def _noun_phrase(ref: RefExpr) -> str:
    words: list[str] = []
    if ref.size:
        words.append(ref.size)
    words.extend(ref.colours)
    np = " ".join([*words, "boxes"])
    if ref.label is True:
        np += " with a label"
    elif ref.label is False:
        np += " without a label"
    if ref.relation is not None:
        rel = {
            "on": "on top of",
            "under": "under",
            "left_of": "left of",
            "right_of": "right of",
            "next_to": "next to",
        }[ref.relation.kind]
        anchor = ref.relation.anchor
        what = (
            f"box {anchor.ids[0]}" if anchor.ids else _noun_phrase(anchor).replace("boxes", "box")
        )
        np += f" {rel} {'the ' if not anchor.ids else ''}{what}"
    if np == "boxes":
        return "boxes that fit"
    return np


def _simple_reply(intent: Intent, parsed: Parsed) -> str:
    return {
        Intent.CLEAR: "OK, I will clear the shelf in a safe order.",
        Intent.STOP: "Stopping.",
        Intent.RESUME: "Resuming.",
        Intent.CANCEL: "Cancelled.",
        Intent.STATUS: "Let me tell you.",
        Intent.YES: "OK.",
        Intent.NO: "OK, I won't.",
        Intent.HELP: HELP_TEXT,
    }.get(intent, "")


def _unknown_reply(parsed: Parsed) -> str:
    if parsed.reason == "too long":
        return "That is too long for me. Please say one short request, like: take box 3."
    if parsed.reason == "empty":
        return "I didn't hear anything. " + HELP_TEXT
    if parsed.reason in NOT_A_REQUEST_REASONS:
        return (
            "I took that as a remark or a question, not a request, so I am not moving. "
            "To ask me, say for example: take box 3."
        )
    return "Sorry, I didn't understand that. " + HELP_TEXT


def _warm_up() -> None:
    """Run the rules once per code path at import, so the first real call is not cold.

    The first grounding otherwise pays for compiling regular expressions and filling
    the normaliser's caches (measured: 7.8-13 ms for the first case instead of < 1 ms).
    """
    from core.scene import Box

    scene = Scene(
        boxes=(
            Box(id=1, size=(0.2, 0.2, 0.2), position=(0.2, 0.1, 0.1), color="blue"),
            Box(id=2, size=(0.3, 0.2, 0.2), position=(0.5, 0.1, 0.1), color="red", label=True),
            Box(id=3, size=(0.2, 0.2, 0.2), position=(0.2, 0.1, 0.3), color="blue"),
        )
    )
    d = Dialogue()
    for text in (
        "could you please take the small blue one on top of box 1",
        "the thrid from the left",
        "no, the top one",
        "hold the red box without a sticker under it",
        "what are you doing? why? stop! never mind",
        "bonjour, prends la boîte bleue",
    ):
        d.ground(scene, text, (0.2, 0.0, 0.3))


_warm_up()
