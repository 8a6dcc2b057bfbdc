"""The deterministic parser: canonical tokens -> intent + referring expression.

Owns the grammar of what is understood (docs/interaction.md): intent words and
question forms, and the parts of a referring expression (box numbers, colour,
size, label, position words, ordinals, deictic words and one relation to
another box). Grounding against a scene is :mod:`interaction.resolver`'s job.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace
from typing import Literal

from core.scene import COLORS
from interaction.language import OTHER_COLOURS, Normalised, is_int, normalise, verb_of_gerund
from interaction.types import Intent, StatusTopic

Size = Literal["small", "medium", "large"]
Horizontal = Literal["left", "right", "center"]
Vertical = Literal["top", "bottom", "middle"]
Side = Literal["left", "right", "top", "bottom"]
RelationKind = Literal["on", "under", "left_of", "right_of", "next_to"]

_MAX_DEPTH = 3


@dataclass(frozen=True, kw_only=True)
class Ordinal:
    """``k``-th (None: last) column (axis "x") or box/level (axis "z") from ``side``."""

    k: int | None
    axis: Literal["x", "z"]
    side: Side
    #: Said after the description, with its side ("the red box third from the left"):
    #: a place on the shelf, so it may be counted over all columns.
    of_shelf: bool = False


@dataclass(frozen=True, kw_only=True)
class Relation:
    """The target stands in ``kind`` to the boxes ``anchor`` describes."""

    kind: RelationKind
    anchor: RefExpr


@dataclass(frozen=True, kw_only=True)
class RefExpr:
    """A referring expression: constraints on the box meant, all optional."""

    ids: tuple[int, ...] = ()
    colours: tuple[str, ...] = ()
    label: bool | None = None
    size: Size | None = None
    h: Horizontal | None = None
    v: Vertical | None = None
    middle: bool = False
    ordinal: Ordinal | None = None
    deictic: bool = False
    pronoun: bool = False
    relation: Relation | None = None
    #: "the blue one, not the big one": boxes this describes are left out.
    exclude: RefExpr | None = None

    def is_empty(self) -> bool:
        return self == RefExpr()

    def has_constraints(self) -> bool:
        """True when anything but a deictic word or pronoun is said."""
        return replace(self, deictic=False, pronoun=False) != RefExpr()


#: Reasons for which the rules *decided* the text is not a request (a question, a remark,
#: the person's own action, a release, an exception): the LLM is not asked to read one in.
NOT_A_REQUEST_REASONS = frozenset(
    {"not a request", "statement", "release", "exception", "question"}
)


@dataclass(frozen=True, kw_only=True)
class Parsed:
    """What the rules made of an utterance.

    Attributes:
        intent: the intent said in words, or None when only a box was described.
        ref: the referring expression (None when nothing about a box was said).
        understood: False when the rules could not parse it (the LLM may try).
        reason: why it was not understood ("empty", "too long", "unknown words").
        status_topic: for status questions.
        normalised: the canonical tokens the rules read.
    """

    intent: Intent | None
    ref: RefExpr | None = None
    understood: bool = True
    reason: str = ""
    status_topic: StatusTopic | None = None
    normalised: Normalised = field(
        default_factory=lambda: Normalised(tokens=(), plain="", n_words=0, n_unknown=0)
    )


# --- question forms, matched on the corrected words (before fillers are dropped) ---
_HELP_RE = re.compile(
    r"\b(what (can|could) you do|what can i (say|ask|tell you)|what do you understand|"
    r"how (does this|do i|do you|does it) (work|use)|what are (the|your) (commands|options)|"
    r"what (commands|words) do you|how do i talk to you|how (this|it) works?|"
    r"how to use (this|it|you))\b"
)
_TODO_RE = re.compile(
    r"\b(what (should|do|must|shall|can|could) i (do|take|hold|grab|be doing)|"
    r"what is my (job|task|part|turn)|what do you (want|need) (me|from me)|"
    r"what (do|should) you want me|do you need (me|my help|help|anything)|"
    r"(how|where) can i help|is it my turn|what am i (supposed|meant) to do|"
    r"what should we do|tell me what to do|which box should i|what would you like me to do|"
    r"(is there )?anything (i should|i can|i could|for me to|you want me to|you need me to))\b"
)
_WHY_RE = re.compile(
    r"\b(why|how come|what is the reason|what for|explain (the|your|that)|reason for)\b"
)
_DOING_RE = re.compile(
    r"\b(what are you (doing|up to|working on|taking|picking|holding|planning)|"
    r"what is (going on|happening|next|the plan|your plan|the status|your status|the order)|"
    r"what happens next|what are you going to do|where are you|are you (done|finished|busy|ok)|"
    r"is (everything|it|all) (ok|okay|alright|all right|fine|good)|"
    r"what (is|are) you doing|status|progress|what next|which box (is|comes) next|"
    r"which (one|box) (are you|will you)|how (long|much|many)|what is left|what remains|"
    r"what will you do|what now|what do you plan|what (box|one) is next|"
    r"(the|your|that|this|what) (order|sequence)|what you are (doing|up to|working on))\b"
)
_QUESTION_START = frozenset({"what", "why", "how", "which", "where", "when", "who", "whats"})

_YES_UTTERANCES = frozenset(
    {
        "yes",
        "right",
        "that is right",
        "that is it",
        "that one is right",
        "do it",
        "of course",
        "fine",
        "alright",
        "all right",
        "sounds good",
        "good",
        "confirm",
        "confirmed",
        "absolutely",
        "definitely",
        "indeed",
        "go for it",
        "please do",
        "yes please",
        "yes do it",
        "uh huh",
        "exactly",
        "perfect",
        "great",
        "that is correct",
        "it is",
        "yes it is",
        "yes that one",
        "yes that is right",
        "correct",
    }
)
_NO_UTTERANCES = frozenset(
    {
        "no",
        "not that",
        "not that one",
        "not this one",
        "no way",
        "absolutely not",
        "definitely not",
        "certainly not",
        "of course not",
        "not at all",
        "no no",
        "do not",
        "not really",
        "neither",
        "none",
        "none of them",
        "neither of them",
        "that is wrong",
        "not it",
        "no not that one",
        "wrong one",
        "that is not it",
        "no thanks",
        "no thank you",
        "do not do it",
        "do not do that",
    }
)

_COLOURS = frozenset(COLORS) | OTHER_COLOURS
_EXTRACT_VERBS = frozenset({"take", "clear"})
_HOLD_VERBS = frozenset({"hold"})
_POSITION_WORDS = frozenset({"left", "right", "top", "bottom", "center", "middle"})
#: Words that say a box is meant (a bare description needs one when words are unknown).
_BOX_WORDS = frozenset({"box", "boxes", "one", "ones", "this", "that", "it", "them"})
_PLACE_NOUNS = frozenset({"side", "end", "row", "column", "shelf", "corner", "edge"})
_NP_START = frozenset(
    {"box", "number", "id", "this", "that", "it", "one", "the", "a", "an", "here", "there"}
    | _COLOURS
    | {"small", "medium", "large", "label", "unlabelled"}
)
_RELATIVE_AFTER_THAT = frozenset(
    {"is", "are", "has", "sits", "sitting", "ontopof", "under", "next", "leftof", "rightof"}
    | {"on", "lies", "stands", "was", "above", "i", "you", "we"}
)
_IGNORED = frozenset(
    {
        "the",
        "a",
        "an",
        "box",
        "one",
        "of",
        "to",
        "in",
        "at",
        "is",
        "are",
        "with",
        "and",
        "which",
        "from",
        "side",
        "end",
        "row",
        "column",
        "shelf",
        "corner",
        "edge",
        "on",
        "number",
        "id",
        "i",
        "you",
        "me",
        "it",
        "my",
        "do",
        "should",
        "would",
        "that",
        "there",
        "something",
        "any",
        "some",
        "has",
        "have",
        "having",
        "counting",
        "count",
        "starting",
        "start",
        "counted",
        "standing",
        "stands",
        "sits",
        "sitting",
        "rest",
        "rests",
        "resting",
        "lying",
        "placed",
        "stacked",
        "for",
        "want",
        "can",
        "could",
        "will",
        "am",
        "be",
        "we",
        "us",
        "let",
    }
)


def _stop_cancel_or_release(norm: Normalised, toks: list[str], *, dont_stop: bool) -> Parsed | None:
    """The checks that come before anything else: stop, unknown words, cancel, release."""
    joined, plain = " ".join(toks), norm.plain
    verbal = " ".join(verb_of_gerund(t) or t for t in toks)
    negated = _NEGATED_MOTION.search(verbal)
    # Safety first: a stop anywhere wins ("stop, what are you doing", "it is not
    # stopping, stop"), in any language around it; only "don't stop ..." said as a
    # request is not one. A resume said with a "not" ("don't carry on"), a motion said
    # with one ("don't take box 3", "no need to clear the shelf") or taken back ("take
    # box 3, no, don't") is a stop too: nothing moves for it. The person's own "not"
    # ("I don't want anything") is a cancel.
    own = negated is not None and bool({"i", "we"} & set(verbal[: negated.start()].split()))
    if (
        ("stop" in toks and not dont_stop)
        or _once(plain) in _STOP_UTTERANCES
        or _NEGATED_RESUME.search(joined)
        or (negated and not own)
        or _TAKEN_BACK.search(joined)
    ):
        return Parsed(intent=Intent.STOP, normalised=norm)
    if norm.n_unknown and norm.n_unknown * 2 >= max(norm.n_words, 1):
        return Parsed(
            intent=Intent.UNKNOWN, understood=False, reason="unknown words", normalised=norm
        )
    if own or "cancel" in toks or "forget" in toks:  # "forget box 3 for now"
        return Parsed(intent=Intent.CANCEL, normalised=norm)
    if _RELEASE_WORDS & set(toks) or _LET_GO.search(plain):
        # "let go of box 3", "keep away from box 3", "put box 3 down": not a command the
        # rules carry out (and never a request for that box).
        return Parsed(intent=Intent.UNKNOWN, understood=False, reason="release", normalised=norm)
    return None


def _too_long_or_empty(norm: Normalised, text: str) -> Parsed:
    if norm.too_long and _RAW_STOP.search(text.lower()):
        # Not parsed, but a stop in it still counts.
        return Parsed(intent=Intent.STOP, reason="too long", normalised=norm)
    reason = "too long" if norm.too_long else "empty"
    return Parsed(intent=Intent.UNKNOWN, understood=False, reason=reason, normalised=norm)


def parse(text: str) -> Parsed:
    """Parse one utterance; never raises."""
    norm = normalise(text)
    if norm.too_long or not norm.tokens:
        return _too_long_or_empty(norm, text)
    toks = list(norm.tokens)
    joined = " ".join(toks)
    plain = norm.plain

    dont_stop = bool(_DONT_STOP.match(text.lower())) and toks.count("stop") == 1
    early = _stop_cancel_or_release(norm, toks, dont_stop=dont_stop)
    if early is not None:
        return early

    if _HELP_RE.search(plain):
        return Parsed(intent=Intent.HELP, normalised=norm)
    topic: StatusTopic | None = None
    if _TODO_RE.search(plain):
        topic = "todo"
    elif _WHY_RE.search(plain):
        topic = "why"
    elif _DOING_RE.search(plain):
        topic = "doing"
    if topic is not None:
        return Parsed(intent=Intent.STATUS, status_topic=topic, normalised=norm)

    if (
        dont_stop
        or _once(plain) in _RESUME_UTTERANCES
        or ("resume" in toks and _said_first(toks, "resume"))
    ):
        # Only as a request: "carry on", "ok, go on"; not "where did box 3 go".
        return Parsed(intent=Intent.RESUME, normalised=norm)

    # Yes / no, alone or in front of a box description ("no, the left one").
    rest = toks
    lead: Intent | None = None
    if joined in _YES_UTTERANCES:
        return Parsed(intent=Intent.YES, normalised=norm)
    if joined in _NO_UTTERANCES:
        return Parsed(intent=Intent.NO, normalised=norm)
    if toks[0] in ("yes", "no"):
        lead = Intent.YES if toks[0] == "yes" else Intent.NO
        rest = toks[1:]
        tail = " ".join(rest)
        if tail in _YES_UTTERANCES or tail in _NO_UTTERANCES or not rest:
            return Parsed(intent=lead, normalised=norm)

    rest = _cut_clause(rest)
    joined_rest = " ".join(rest)
    if not rest or _NOT_A_REQUEST.match(joined_rest):
        # "did you take box 3?", "I'll take box 3", "if you take box 3 ...": a question
        # or the person's own action, not a request to the robot.
        return Parsed(
            intent=Intent.UNKNOWN, understood=False, reason="not a request", normalised=norm
        )
    ref_toks, verb = _strip_verbs(rest)
    if verb is None and _KEEP_FROM_FALLING.search(joined):
        verb = "hold"  # "don't let box 6 fall": hold it
    if verb is not None and _EXCEPT_WORDS & set(rest):
        # "take everything except box 3": the rules cannot carry out an exception.
        return Parsed(intent=Intent.UNKNOWN, understood=False, reason="exception", normalised=norm)
    if lead is None and _is_statement(rest):
        # "box 3 is heavy", "the red box fell over": said about a box, not a request.
        return Parsed(intent=Intent.UNKNOWN, understood=False, reason="statement", normalised=norm)
    if verb in (None, "take", "clear") and _clears_all(rest, ref_toks, verb, joined_rest):
        return Parsed(intent=Intent.CLEAR, normalised=norm)

    ref = _parse_with_exclusion(ref_toks)
    names_a_box = bool(_BOX_WORDS & set(ref_toks)) or bool(ref.ids)
    if "help" in toks and not ref.has_constraints() and not names_a_box:
        # "I need some help here": "here" is a place, not a box.
        return Parsed(intent=Intent.HELP, normalised=norm)
    if ref.is_empty():
        if "status" in toks:
            return Parsed(intent=Intent.STATUS, status_topic="doing", normalised=norm)
        if verb is not None:
            # "take it" with nothing else: a box is meant but not said.
            intent = Intent.STABILISE if verb == "hold" else Intent.EXTRACT
            return Parsed(intent=intent, ref=RefExpr(), normalised=norm)
        if lead is not None:
            return Parsed(intent=lead, normalised=norm)
        return Parsed(
            intent=Intent.UNKNOWN,
            understood=False,
            reason="no request found",
            normalised=norm,
        )
    if plain.split()[0] in _QUESTION_START and verb is None:
        # "what colour is box 3?": a question about a box, not a request.
        return Parsed(intent=Intent.UNKNOWN, understood=False, reason="question", normalised=norm)
    if verb == "hold":
        return Parsed(intent=Intent.STABILISE, ref=ref, normalised=norm)
    if verb is not None:
        return Parsed(intent=Intent.EXTRACT, ref=ref, normalised=norm)
    if lead is None and not names_a_box and norm.n_unknown:
        # "make me a cup of tea" ("tea" -> "teal"), "sweep the floor" ("floor" -> bottom):
        # words it does not know and nothing that names a box or asks for one.
        return Parsed(
            intent=Intent.UNKNOWN, understood=False, reason="unknown words", normalised=norm
        )
    return Parsed(intent=None, ref=ref, normalised=norm)


#: "don't stop" said as a request: at the start, nothing between the words, no other stop.
_DONT_STOP = re.compile(r"^\W*(please\s+)?(don'?t|do\s+not)\s+stop\b")
_RAW_STOP = re.compile(r"\b(stop|halt|freeze|emergency)\b")
_NEGATED_RESUME = re.compile(r"\b(not|never) resume\b")
# ("need" is a take verb: "no need to" reads "no take to")
_NEGATED_MOTION = re.compile(r"\b(not|never|no take to)( \w+){0,3} (take|hold|clear)\b")
_TAKEN_BACK = re.compile(r"\b(take|hold|clear)\b.* (no|not|do not)$")
_STOP_UTTERANCES = frozenset(
    {
        "hold up",
        "hold it",
        "hold it right there",
        "hold it there",
        "hold still",
        "stay still",
        "that is enough",
        "enough",
        "watch out",
        "careful",
        "danger",
        "ouch",
        "back up",
        "slow down",
        "not so fast",
    }
)
#: "Go" alone is a resume only as the whole utterance ("where did box 3 go" is not one).
_RESUME_UTTERANCES = frozenset({"go", "go go", "go now", "you can go", "ok go", "yes go"})
_RELEASE_WORDS = frozenset(
    {"letgo", "release", "loosen", "drop", "avoid", "touch", "leave", "ignore", "put"}
)
_EXCEPT_WORDS = frozenset({"except", "but", "apart", "besides"})
_LET_GO = re.compile(r"\blet( \w+){0,3} go\b")
#: Openings of a question or of the person's own action (canonical tokens).
_NOT_A_REQUEST = re.compile(
    r"^(did|have|has|had|is|are|was|were|does|do (i|we)|should|shall|may|might|must|"
    r"(can|could|may|should|shall) (i|we)(?! have\b)|if|what if|(i|we) (will|am|are|have|can|could|"
    r"should|shall|may|might|must|do|did|would not)|let (me|us)|i do|my|our|his|her|their|"
    r"what happens|(do you |you )?take me to)\b"
)
#: Words that may come before "carry on" / "resume" in a request ("ok, go on").
_BEFORE_RESUME = frozenset(
    {"yes", "no", "now", "you", "can", "and", "so", "right", "then"}
    | {"all", "good", "fine", "great", "alright", "thanks", "thank"}
)


#: Finite verbs that make a sentence about a box a statement ("box 3 is heavy").
_STATEMENT_VERBS = frozenset(
    {"is", "are", "was", "were", "am", "has", "have", "had", "looks", "look", "fell", "falls"}
    | {"stays", "stay", "took", "got", "seems", "feels", "went", "moved", "broke", "tipped"}
)


_ASKS_FOR = re.compile(r"^(can|could|may) (i|we) have\b")


def _is_statement(toks: list[str]) -> bool:
    """A finite verb that is not in a relative clause ("the box that is on top" is a
    description) nor the reverse "on" ("the one the red box is sitting on")."""
    if toks and toks[-1] in ("on", "ontopof"):
        return False
    if {"whichever", "whatever"} & set(toks) or _ASKS_FOR.match(" ".join(toks)):
        return False  # "whichever one is highest up", "can I have box 11"
    for i, t in enumerate(toks):
        if t in _HOLD_VERBS or t in _EXTRACT_VERBS:
            return False  # a command before any finite verb: "take the box that is red"
        if t in _STATEMENT_VERBS and (i == 0 or toks[i - 1] not in ("that", "which", "who")):
            return True  # "box 3 is heavy", "box 3 is empty" (empty = clear)
    return False


def _once(plain: str) -> str:
    """A phrase said twice said once ("hold up hold up")."""
    words = plain.split()
    half = len(words) // 2
    if half and len(words) % 2 == 0 and words[:half] == words[half:]:
        return " ".join(words[:half])
    return plain


def _said_first(toks: list[str], word: str) -> bool:
    """``word`` opens the utterance, after nothing but a few discourse words."""
    i = toks.index(word)
    return all(t in _BEFORE_RESUME for t in toks[:i])


def _clears_all(rest: list[str], ref_toks: list[str], verb: str | None, joined: str) -> bool:
    """A request to clear the whole shelf: a clear / take verb and the whole shelf as its
    object, with nothing that narrows it ("take all the blue ones", "all but box 3")."""
    # (an exception, "all but box 3", was refused before: the rules cannot carry it out)
    if verb is None or re.search(r"\b(number|box) \d", joined):
        return False
    whole = {"all", "everything", "box", "shelf", "the", "it", "them", "of", "on"}
    objects = {"all", "everything", "box", "shelf", "it", "them"}
    if verb == "clear" and _said_first(rest, "clear") and set(ref_toks) <= whole:
        return bool(objects & set(ref_toks))  # "clear the shelf"; not "clear!", "all clear"
    return verb == "take" and bool({"all", "everything"} & set(rest)) and set(ref_toks) <= whole


#: Words that end the description of the box: what follows is another clause
#: ("hold the green box while I take the one under it").
_CLAUSE_ENDS = frozenset({"while", "whilst", "until", "because", "so", "and"})
_KEEP_FROM_FALLING = re.compile(
    r"\bdo not let\b.*\b(fall|falls|falling|drop|slip|tip|topple|slide|collapse)\b"
)


def _cut_clause(toks: list[str]) -> list[str]:
    """The clause that asks the robot, when two clauses are joined.

    "... so you take box 4": the clause after "you" ("I'll hold box 2 while you take
    box 1" asks for box 1); "hold box 4 while I take box 3": the clause before "I" /
    "we", if it has a command verb and no "I" / "we" of its own. Otherwise all of it.
    """
    for i, t in enumerate(toks):
        if not (t in _CLAUSE_ENDS and i and i + 1 < len(toks)):
            continue
        who = toks[i + 1]
        if who not in ("i", "you", "we"):
            continue
        head, tail = toks[:i], toks[i + 2 :]
        if who == "you" and _verb_first(tail):
            return tail
        # The other clause is the person's (or no command): the robot's part is the head,
        # if it is not the person's too; else nothing is asked of the robot.
        return head if not {"i", "we"} & set(head) else []
    return toks


def _verb_first(toks: list[str]) -> bool:
    """A command verb right away, or after a modal ("you take box 1", "you can hold it")."""
    modals = ("can", "could", "should", "will", "would", "must")
    words = toks[1:] if toks and toks[0] in modals else toks
    return bool(words) and (words[0] in _HOLD_VERBS or words[0] in _EXTRACT_VERBS)


def _strip_verbs(toks: list[str]) -> tuple[list[str], str | None]:
    """Remove intent verbs; the first one decides between extract and hold."""
    verb: str | None = None
    out: list[str] = []
    for i, t in enumerate(toks):
        prev = toks[i - 1] if i else ""
        if t in _HOLD_VERBS or t in _EXTRACT_VERBS:
            if (
                prev in ("box", "one", "that", "which", "is", "are")
                and t == "hold"
                and i + 1 < len(toks)
            ):
                out.append("under")  # "the box that holds box 3" (not "hold this box steady")
                continue
            if verb is None:
                verb = "hold" if t in _HOLD_VERBS else t
            continue
        out.append(t)
    if verb == "clear":
        verb = "clear"
    return out, verb


#: After "not", these start the description of a box to leave out.
_EXCLUDED_START = frozenset({"the", "a", "that", "this", "box", "number"}) | _POSITION_WORDS
_EXCLUDED_START |= {"on", "at", "in", "ontopof", "under"}
_EXCLUDED_START |= {"small", "medium", "large"} | _COLOURS


def _parse_with_exclusion(toks: list[str]) -> RefExpr:
    """A description with a "not ..." in it: the boxes after "not" (up to their noun or
    number) are left out ("take box 5 not box 3", "not that one, the red one")."""
    for i, t in enumerate(toks):
        nxt = toks[i + 1] if i + 1 < len(toks) else ""
        if t != "not" or not (nxt in _EXCLUDED_START or is_int(nxt)):
            continue
        end = i + 1
        while end < len(toks) and not (
            (toks[end] in ("one", "box") and end > i + 1) or is_int(toks[end])
        ):
            end += 1
        end = min(end + 1, len(toks))
        head = [w for w in toks[:i] if w not in ("is", "are")] + toks[end:]
        excluded, _ = _parse_ref(toks[i + 1 : end], 0)
        ref, _ = _parse_ref(head, 0)
        if excluded.is_empty():
            return ref
        return replace(ref, exclude=excluded)
    return _parse_ref(toks, 0)[0]


def _parse_ref(toks: list[str], depth: int) -> tuple[RefExpr, int]:
    """A referring expression from tokens, and how many tokens meant nothing."""
    reverse = _reverse_on(toks, depth)
    if reverse is not None:
        return reverse
    # Split at the first relation word that is followed by a description of a box.
    for i, t in enumerate(toks):
        kind = _relation_kind(toks, i)
        if kind is None:
            continue
        anchor_toks = toks[i + 1 :]
        if depth < _MAX_DEPTH:
            anchor, n_a = _parse_ref(anchor_toks, depth + 1)
            if not anchor.is_empty():
                head, n_h = _parse_head(toks[:i])
                return replace(head, relation=Relation(kind=kind, anchor=anchor)), n_h + n_a
        # "the box on top" / "the one underneath": a position, not a relation.
        toks = [*toks[:i], _RELATION_AS_POSITION.get(t, t), *toks[i + 1 :]]
        break
    return _parse_head(toks)


def _reverse_on(toks: list[str], depth: int) -> tuple[RefExpr, int] | None:
    """The box another box sits on ("the one the grey box is sitting on").

    The description ends in "on" (or "sitting on" ...) with nothing after it; the
    head is the first noun phrase ("the one", "the box"), the anchor what lies between
    it and "is" / "are".
    """
    if len(toks) < 4 or toks[-1] not in ("ontopof", "on") or depth >= _MAX_DEPTH:
        return None
    if {"with", "has", "have"} & set(toks):
        return None  # "the box with the sticker on": the sticker is on the box
    body = toks[:-1]
    while body and body[-1] in ("is", "are", "was", "that", "which"):
        body = body[:-1]
    heads = [i for i, t in enumerate(body) if t in ("one", "box")]
    if not heads:
        return None
    cut = heads[0] + 1
    anchor_toks = [t for t in body[cut:] if t not in ("that", "which")]
    if not anchor_toks:
        return None
    anchor, n_a = _parse_ref(anchor_toks, depth + 1)
    if anchor.is_empty() or anchor == RefExpr(label=True):
        return None  # "the box the sticker is on"
    head, n_h = _parse_head(body[:cut])
    return replace(head, relation=Relation(kind="under", anchor=anchor)), n_h + n_a


_RELATION_WORDS: dict[str, RelationKind] = {
    "ontopof": "on",
    "above": "on",
    "under": "under",
    "leftof": "left_of",
    "rightof": "right_of",
    "next": "next_to",
    "by": "next_to",
}
_RELATION_AS_POSITION = {"ontopof": "top", "above": "top", "under": "bottom"}


def _relation_kind(toks: list[str], i: int) -> RelationKind | None:
    t = toks[i]
    nxt = toks[i + 1] if i + 1 < len(toks) else ""
    nxt2 = toks[i + 2] if i + 2 < len(toks) else ""
    if t in _RELATION_WORDS:
        if t == "next" and nxt in ("box", "one", "") and nxt2 in ("", "box", "one"):
            return None  # "the next box" (status) or "next one"
        return _RELATION_WORDS[t]
    if t == "on":
        if i and toks[i - 1] == "label" and nxt in ("it", "them"):
            return None  # "the box with a sticker on it": the sticker is on the box
        if nxt in _POSITION_WORDS or nxt in _PLACE_NOUNS:
            return None
        if nxt in ("the", "a") and (nxt2 in _POSITION_WORDS or nxt2 in _PLACE_NOUNS):
            return None
        if nxt == "top":
            return None
        if nxt in _NP_START or is_int(nxt):
            return "on"
    return None


def _parse_head(toks: list[str]) -> tuple[RefExpr, int]:  # noqa: PLR0915 - one branch a word class
    ids: list[int] = []
    colours: list[str] = []
    label: bool | None = None
    size: Size | None = None
    h: Horizontal | None = None
    v: Vertical | None = None
    middle = False
    ordinal: Ordinal | None = None
    deictic = False
    pronoun = False
    unparsed = 0
    side_word = _from_side(toks)
    n = len(toks)
    i = 0
    while i < n:
        t = toks[i]
        prev = toks[i - 1] if i else ""
        nxt = toks[i + 1] if i + 1 < n else ""
        if is_int(t):
            k = int(t)
            after = toks[i + 1 : i + 4]
            if "from" in after and prev not in ("box", "number", "id"):
                ordinal = _after_noun(_make_ordinal(k, side_word, toks), toks[:i], side_word)
            else:
                ids.append(k)
        elif t.startswith("ord") and (is_int(t[3:]) or t[3:] == "last"):
            k_or_none = None if t[3:] == "last" else int(t[3:])
            ordinal = _after_noun(_make_ordinal(k_or_none, side_word, toks), toks[:i], side_word)
        elif t in _COLOURS:
            colours.append(t)
        elif t == "label":
            neg = prev in ("without", "no", "not") or (
                i >= 2 and toks[i - 2] in ("without", "no") and prev in ("a", "any", "the")
            )
            label = not neg
        elif t == "unlabelled":
            label = False
        elif t in ("small", "medium", "large"):
            size = t  # type: ignore[assignment]
        elif t in ("left", "right"):
            if side_word is None or not _is_from_side(toks, i):
                h = t  # type: ignore[assignment]
        elif t == "center":
            h = "center"
        elif t == "middle":
            middle = True
        elif t in ("top", "bottom"):
            if side_word is None or not _is_from_side(toks, i):
                v = t  # type: ignore[assignment]
        elif t in ("this", "here"):
            deictic = True
        elif t == "that":
            if nxt in _RELATIVE_AFTER_THAT:
                pass  # "the box that is on top of ...": a relative clause
            else:
                deictic = True
        elif t == "there":
            if prev not in ("is", "are") and nxt not in ("is", "are"):
                deictic = True
        elif t == "it" and all(x in ("it", "there", "here", "the", "one") for x in toks):
            pronoun = True
        elif t in ("without", "no", "not", "other", "another") or t in _IGNORED:
            pass
        else:
            unparsed += 1
        i += 1
    if middle:
        if h is None and v is not None:
            h = "center"
        elif v is None and h is not None:
            v = "middle"
        elif h is not None and v is not None:
            pass
        else:
            # "the middle one": middle column, then its middle box (resolver).
            pass
    if h is not None or v is not None:
        middle = middle and h is None and v is None
    ref = RefExpr(
        ids=tuple(ids),
        colours=tuple(dict.fromkeys(colours)),
        label=label,
        size=size,
        h=h,
        v=v,
        middle=middle,
        ordinal=ordinal,
        deictic=deictic and not pronoun,
        pronoun=pronoun,
    )
    return ref, unparsed


def _from_side(toks: list[str]) -> Side | None:
    for i, t in enumerate(toks):
        if t == "from":
            for nxt in toks[i + 1 : i + 3]:
                if nxt in ("left", "right", "top", "bottom"):
                    return nxt  # type: ignore[return-value]
    return None


def _is_from_side(toks: list[str], i: int) -> bool:
    before = toks[max(0, i - 2) : i]
    return "from" in before


def _after_noun(o: Ordinal, before: list[str], side: Side | None) -> Ordinal:
    named = any(t in ("box", "one", "label") or t in _COLOURS for t in before)
    return replace(o, of_shelf=side is not None and named)


def _make_ordinal(k: int | None, side: Side | None, toks: list[str]) -> Ordinal:
    if side is None:
        level_noun = "row" in toks
        if k is None:
            return (
                Ordinal(k=1, axis="z", side="top")
                if level_noun
                else Ordinal(k=1, axis="x", side="right")
            )
        return (
            Ordinal(k=k, axis="z", side="bottom")
            if level_noun
            else Ordinal(k=k, axis="x", side="left")
        )
    axis: Literal["x", "z"] = "x" if side in ("left", "right") else "z"
    if k is None:
        opposite: dict[Side, Side] = {
            "left": "right",
            "right": "left",
            "top": "bottom",
            "bottom": "top",
        }
        return Ordinal(k=1, axis=axis, side=opposite[side])
    return Ordinal(k=k, axis=axis, side=side)
