"""Normalisation of typed or transcribed text into canonical tokens.

Owns the vocabulary the rules understand: lower case, control characters
dropped, contractions expanded, fillers removed, synonyms mapped to one
canonical word ("carton" -> "box", "sticker" -> "label", "grey" -> "gray"),
number words turned into digits ("twenty one" -> "21"; "one" only after a box
noun, since "the blue one" is a pronoun), ordinals into ``ord<k>`` tokens, and
small typos corrected against the known vocabulary (one edit for words of up to
five letters, two for longer ones, only when the closest word is unique).
"""

from __future__ import annotations

import re
import unicodedata
from dataclasses import dataclass
from functools import lru_cache

#: Longer input is not parsed at all ("please say one short request").
MAX_CHARS = 400

#: word -> canonical word. Everything the rules react to is a value here.
SYNONYMS: dict[str, str] = {}


def _syn(canonical: str, *words: str) -> None:
    SYNONYMS[canonical] = canonical
    for w in words:
        SYNONYMS[w] = canonical


_syn(
    "box",
    "boxes",
    "carton",
    "cartons",
    "package",
    "packages",
    "parcel",
    "parcels",
    "crate",
    "crates",
    "item",
    "items",
    "thing",
    "things",
    "object",
    "objects",
    "container",
    "containers",
    "cube",
    "cubes",
    "packet",
    "packets",
    "case",
    "cases",
    "bundle",
    "block",
    "blocks",
)
_syn("one", "ones")
_syn("brown", "tan", "beige", "cardboard", "kraft", "natural", "khaki")
_syn("white", "cream", "ivory", "off-white")
_syn("blue", "navy", "azure", "bluish", "blueish")
_syn("red", "crimson", "scarlet", "maroon", "reddish")
_syn("green", "lime", "olive", "greenish")
_syn("yellow", "gold", "golden", "amber", "yellowish")
_syn("black", "dark", "ebony")
_syn("gray", "grey", "silver", "greyish", "grayish")
#: Colours people say that no box can have (scene format v1 has eight colours).
OTHER_COLOURS = frozenset(
    {"orange", "purple", "pink", "violet", "magenta", "cyan", "turquoise", "teal", "beige-pink"}
)
for _c in OTHER_COLOURS:
    SYNONYMS[_c] = _c
_syn(
    "label",
    "labels",
    "labelled",
    "labeled",
    "sticker",
    "stickers",
    "stickered",
    "tag",
    "tags",
    "tagged",
    "barcode",
    "barcodes",
    "marked",
    "marking",
    "markings",
    "logo",
    "printed",
    "writing",
    "print",
)
_syn("unlabelled", "unlabeled", "plain", "blank", "untagged", "unmarked")
_syn("small", "smaller", "smallest", "little", "tiny", "mini", "compact", "littlest", "tiniest")
_syn(
    "large",
    "larger",
    "largest",
    "big",
    "bigger",
    "biggest",
    "huge",
    "giant",
    "massive",
    "enormous",
    "jumbo",
    "bulky",
)
_syn("medium", "midsize", "midsized", "average", "moderate", "mid")
_syn("left", "leftmost", "lefthand", "leftward", "lefternmost")
_syn("right", "rightmost", "righthand", "rightward")
_syn("center", "centre", "central", "centered", "centred", "centermost", "centremost")
_syn("middle", "midmost", "mid-level")
_syn("top", "topmost", "upper", "uppermost", "highest", "high", "higher", "up", "tallest")
_syn("bottom", "bottommost", "lower", "lowest", "low", "lowermost", "base", "floor", "ground")
_syn("under", "underneath", "beneath", "below")
_syn("above", "atop", "over")
_syn("next", "beside", "besides", "adjacent", "alongside", "near", "nearby", "touching")
_syn(
    "take",
    "nab",
    "snag",
    "yank",
    "gimme",
    "grab",
    "pick",
    "get",
    "remove",
    "extract",
    "fetch",
    "pull",
    "lift",
    "bring",
    "give",
    "collect",
    "retrieve",
    "move",
    "unstack",
    "want",
    "need",
    "choose",
    "select",
)
_syn("clear", "empty", "unload", "clean", "strip")
_syn("hold", "stabilise", "stabilize", "steady", "support", "brace", "secure", "prop", "keep")
_syn("stop", "halt", "freeze", "pause", "wait", "whoa", "woah", "emergency")
_syn("cancel", "abort", "nevermind", "undo", "scrap")
_syn("resume", "continue", "proceed", "unpause", "restart")
_syn("help", "assist", "commands", "instructions", "options", "manual")
_syn("status", "progress", "update", "situation", "plan", "explain")
_syn("yes", "yeah", "yep", "yup", "yea", "sure", "affirmative", "correct", "okay", "ok", "aye")
_syn("no", "nope", "nah", "negative", "wrong", "incorrect")
_syn("this", "these")
_syn("that", "those")
_syn("everything", "everyone")
_syn("all", "every", "each", "whole", "entire")
_syn("shelf", "shelves", "rack", "shelving", "unit")
_syn("column", "columns", "stack", "stacks", "pile", "piles", "tower", "towers")
_syn("row", "rows", "level", "levels", "layer", "layers", "tier", "tiers")
_syn("side")

#: Words dropped everywhere: they carry politeness or hesitation, not meaning.
FILLERS = frozenset(
    {
        "please",
        "pls",
        "plz",
        "kindly",
        "um",
        "umm",
        "uh",
        "uhm",
        "er",
        "erm",
        "hmm",
        "hey",
        "robot",
        "buddy",
        "mate",
        "just",
        "quickly",
        "carefully",
        "gently",
        "actually",
        "maybe",
        "well",
        "oh",
        "thanks",
        "cheers",
        "sorry",
        "now",
        "then",
        "also",
        "really",
        "very",
        "far",
        "most",
        "sized",
        "size",
        "coloured",
        "colored",
        "color",
        "colour",
        "looking",
        "cardboard-box",
        "hello",
        "hi",
        "exactly",
        "like",
        "out",
        "off",
        "down",
        "away",
    }
)

#: Multi-word fillers, removed before single words are mapped.
FILLER_PHRASES: tuple[tuple[str, ...], ...] = tuple(
    tuple(p.split())
    for p in (
        "would you mind",
        "would you be so kind as to",
        "do me a favour and",
        "do me a favor and",
        "i would like you to",
        "i want you to",
        "i need you to",
        "i would like",
        "i would love",
        "could you",
        "can you",
        "would you",
        "will you",
        "you can",
        "you should",
        "you could",
        "i think",
        "go ahead and",
        "go and",
        "try to",
        "if you can",
        "if you could",
        "for me",
        "for a second",
        "for a moment",
        "right now",
        "at once",
        "thank you",
        "i mean",
        "let us",
        "is it possible to",
        "is it possible",
        "one more time",
    )
)

#: Words kept as they are (structure words the parser reads).
FUNCTION_WORDS = frozenset(
    [
        "the",
        "a",
        "an",
        "of",
        "to",
        "from",
        "on",
        "in",
        "at",
        "with",
        "without",
        "and",
        "or",
        "is",
        "are",
        "am",
        "be",
        "was",
        "it",
        "its",
        "i",
        "you",
        "me",
        "my",
        "we",
        "what",
        "why",
        "how",
        "where",
        "which",
        "who",
        "when",
        "whats",
        "do",
        "does",
        "did",
        "doing",
        "should",
        "shall",
        "must",
        "can",
        "could",
        "would",
        "will",
        "not",
        "dont",
        "do",
        "doing",
        "going",
        "happening",
        "next",
        "now",
        "number",
        "id",
        "no",
        "there",
        "here",
        "by",
        "near",
        "counting",
        "count",
        "starting",
        "start",
        "counted",
        "sits",
        "sitting",
        "sit",
        "resting",
        "rests",
        "rest",
        "lying",
        "stacked",
        "placed",
        "standing",
        "stands",
        "on",
        "one",
        "ones",
        "other",
        "another",
        "last",
        "any",
        "some",
        "has",
        "have",
        "having",
        "with",
        "which",
        "that",
        "this",
        "first",
        "second",
        "third",
        "than",
        "more",
        "nothing",
        "anything",
        "something",
        "everything",
        "else",
        "left",
        "right",
        "top",
        "bottom",
        "side",
        "end",
        "boxes",
        "shelf",
        "let",
        "us",
        "done",
        "finished",
        "working",
        "up",
        "are",
        "job",
        "task",
        "turn",
    ]
)

_NUMBER_WORDS: dict[str, int] = {
    "zero": 0,
    "one": 1,
    "two": 2,
    "three": 3,
    "four": 4,
    "five": 5,
    "six": 6,
    "seven": 7,
    "eight": 8,
    "nine": 9,
    "ten": 10,
    "eleven": 11,
    "twelve": 12,
    "thirteen": 13,
    "fourteen": 14,
    "fifteen": 15,
    "sixteen": 16,
    "seventeen": 17,
    "eighteen": 18,
    "nineteen": 19,
    "twenty": 20,
    "thirty": 30,
    "forty": 40,
    "fifty": 50,
}
_TENS = {"twenty", "thirty", "forty", "fifty"}
_ORDINAL_WORDS: dict[str, str] = {
    "first": "1",
    "second": "2",
    "third": "3",
    "fourth": "4",
    "fifth": "5",
    "sixth": "6",
    "seventh": "7",
    "eighth": "8",
    "ninth": "9",
    "tenth": "10",
    "eleventh": "11",
    "twelfth": "12",
    "last": "last",
    "final": "last",
}
_CONTRACTIONS = (
    (r"\bwhat's\b", "what is"),
    (r"\bwhats\b", "what is"),
    (r"\b(whatcha|wotcha|watcha)\b", "what are you"),
    # Typed without the apostrophe.
    (r"\bim\b", "i am"),
    (r"\bive\b", "i have"),
    (r"\bill\b", "i will"),
    # Text speak: "wat r u doing", "ur plan".
    (r"\bwat\b", "what"),
    (r"\br u\b", "are you"),
    (r"\bu\b", "you"),
    (r"\bur\b", "your"),
    (r"\bwhere's\b", "where is"),
    (r"\bthat's\b", "that is"),
    (r"\bthats\b", "that is"),
    (r"\bit's\b", "it is"),
    (r"\bhere's\b", "here is"),
    (r"\bthere's\b", "there is"),
    (r"\bwhich's\b", "which is"),
    (r"\blet's\b", "let us"),
    (r"\bcan't\b", "can not"),
    (r"\bcannot\b", "can not"),
    (r"\bwon't\b", "will not"),
    (r"\bdon't\b", "do not"),
    (r"\bdont\b", "do not"),
    (r"\bdoesn't\b", "does not"),
    (r"\bisn't\b", "is not"),
    (r"\baren't\b", "are not"),
    (r"\bi'm\b", "i am"),
    (r"\byou're\b", "you are"),
    (r"\bi'd\b", "i would"),
    (r"\bi'll\b", "i will"),
    (r"\byou'd\b", "you would"),
    (r"n't\b", " not"),
    (r"'s\b", ""),
    (r"'re\b", " are"),
    (r"'d\b", " would"),
    (r"'ll\b", " will"),
)
_CONTRACTION_RES = tuple((re.compile(p), r) for p, r in _CONTRACTIONS)
_ORDINAL_DIGITS = re.compile(r"^(\d+)(st|nd|rd|th)$")
_GLUED = re.compile(r"^([a-z]+)(\d+)$")

#: Multi-word expressions replaced by one canonical word (after fillers are dropped).
PHRASES: dict[tuple[str, ...], tuple[str, ...]] = {
    tuple(k.split()): tuple(v.split())
    for k, v in {
        "pick up": "take",
        "hand me": "take",
        "keep away": "avoid",
        "stay away": "avoid",
        "keep clear": "avoid",
        "steer clear": "avoid",
        "hands off": "avoid",
        "lift up": "take",
        "go for": "take",
        "go get": "take",
        "hold on": "stop",
        "hang on": "stop",
        "get a grip on": "hold",
        "get a grip of": "hold",
        "keep a grip on": "hold",
        "let go": "letgo",
        "hang about": "stop",
        "hold your horses": "stop",
        "do not move": "stop",
        "stand still": "stop",
        "stop moving": "stop",
        "carry on": "resume",
        "go again": "resume",
        "clean up": "clear",
        "tidy up": "clear",
        "crack on": "resume",
        "pick up where you left off": "resume",
        "pick up where we left off": "resume",
        "go on": "resume",
        "keep going": "resume",
        "go ahead": "resume",
        "start again": "resume",
        "get going": "resume",
        "back to work": "resume",
        "never mind": "cancel",
        "do not bother": "cancel",
        "forget it": "cancel",
        "forget that": "cancel",
        "forget about it": "cancel",
        "scratch that": "cancel",
        "call it off": "cancel",
        "call off": "cancel",
        "on top of": "ontopof",
        "on the top of": "ontopof",
        "sitting on": "ontopof",
        "resting on": "ontopof",
        "lying on": "ontopof",
        "stacked on": "ontopof",
        "placed on": "ontopof",
        "sits on": "ontopof",
        "rests on": "ontopof",
        "holding up": "under",
        "holds up": "under",
        "supporting": "under",
        "supports": "under",
        "carrying": "under",
        "carries": "under",
        "next to": "next",
        "close to": "next",
        "adjacent to": "next",
        "to the left of": "leftof",
        "on the left of": "leftof",
        "left of": "leftof",
        "to the right of": "rightof",
        "on the right of": "rightof",
        "right of": "rightof",
        "over there": "there",
        "over on": "on",
        "over in": "in",
        "over at": "at",
        "over here": "here",
        "right there": "there",
        "right here": "here",
        "up there": "top there",
        "in front of": "next",
    }.items()
}
_PHRASE_KEYS = sorted(PHRASES, key=len, reverse=True)


def _words(text: str) -> list[str]:
    return text.split()


#: Everyday words that are not typos of command words ("many" is not "any").
COMMON_WORDS = frozenset(
    _words(
        "many much long never tell joke weather say said told time day today good bad nice "
        "well fine thing think know see look like love hate make made put set let lot little "
        "more less most least same different new old big other again back away over under "
        "after before first last very too also only even still yet already soon later ever "
        "who whom whose whats hello goodbye bye thanks thank please sorry excuse pardon "
        "order sequence crack horses absolutely definitely certainly bother corner edge "
        "release loosen drop pop hand hands reach teach beach hole lean leaning handle "
        "danger careful touch leave ignore avoid watch enough ouch may might were had"
    )
)

VOCABULARY: frozenset[str] = frozenset(
    set(SYNONYMS)
    | FILLERS
    | FUNCTION_WORDS
    | set(_NUMBER_WORDS)
    | set(_ORDINAL_WORDS)
    | {w for p in FILLER_PHRASES for w in p}
    | {"supporting", "supports", "carrying", "carries", "holding", "front", "sitting"}
    | {"resting", "lying", "stacked", "placed", "moving", "going", "still", "mind", "forget"}
    | {"scratch", "hang", "carry", "call", "lift", "pick", "close", "holds", "rests"}
    | {w for k in PHRASES for w in k}
    | COMMON_WORDS
)
#: Most edits a correction may make (words over five letters; shorter ones: one).
_MAX_EDITS = 2


def _deletes(word: str, n: int) -> set[str]:
    """``word`` with up to ``n`` letters deleted (itself included)."""
    out, frontier = {word}, {word}
    for _ in range(n):
        frontier = {w[:i] + w[i + 1 :] for w in frontier for i in range(len(w))}
        out |= frontier
    return out


# Symmetric-delete index: a word within k edits (OSA) of a vocabulary word shares with
# it a string reached by at most k deletions from each, so only those few words need
# the exact distance.
_BY_DELETE: dict[str, tuple[str, ...]] = {}
for _w in sorted(VOCABULARY):
    for _d in _deletes(_w, _MAX_EDITS):
        _BY_DELETE[_d] = (*_BY_DELETE.get(_d, ()), _w)


def _near(word: str, limit: int) -> list[str]:
    """Vocabulary words that may be within ``limit`` edits of ``word``, shortest first,
    then in alphabetical order (the order ties are broken in)."""
    found: set[str] = set()
    for d in _deletes(word, limit):
        found.update(_BY_DELETE.get(d, ()))
    return sorted(found, key=lambda w: (len(w), w))


@dataclass(frozen=True, kw_only=True)
class Normalised:
    """Canonical tokens of an utterance.

    Attributes:
        tokens: canonical tokens (digits for numbers, ``ord<k>`` for ordinals).
        plain: the corrected words before fillers, phrases and synonyms (for question forms).
        n_words: alphabetic words in the input (before fillers were dropped).
        n_unknown: words neither in the vocabulary nor one typo away from it.
        too_long: the input was longer than :data:`MAX_CHARS` and was not parsed.
    """

    tokens: tuple[str, ...]
    plain: str
    n_words: int
    n_unknown: int
    too_long: bool = False

    @property
    def text(self) -> str:
        return " ".join(self.tokens)


def _clean(text: str) -> str:
    text = unicodedata.normalize("NFKC", text)
    # Format characters (zero-width space ...) vanish ("st\u200bop" is "stop"); other
    # control characters become spaces (a newline separates words).
    text = "".join(
        ""
        if unicodedata.category(ch) == "Cf"
        else " "
        if unicodedata.category(ch)[0] == "C"
        else ch
        for ch in text
    )
    text = text.lower().replace("\u2019", "'").replace("`", "'")
    # Shouted letters: "stoooop", "STOPPPP" -> "stoop", "stopp" (then the typo correction).
    text = re.sub(r"([a-z])\1{2,}", r"\1\1", text)
    for rx, rep in _CONTRACTION_RES:
        text = rx.sub(rep, text)
    text = re.sub(r"#\s*(\d)", r"number \1", text)
    text = re.sub(r"\bno\.\s*(\d)", r"number \1", text)
    text = re.sub(r"\bnr\.?\s*(\d)", r"number \1", text)
    return text


def _split(text: str) -> list[str]:
    out: list[str] = []
    for raw in re.split(r"[^\w]+", text):
        tok = raw.strip("_")
        if not tok:
            continue
        m = _GLUED.match(tok)
        if m and m.group(1) in ("box", "number", "no", "id", "b"):
            out.extend(["number" if m.group(1) in ("no", "b") else m.group(1), m.group(2)])
            continue
        out.append(tok)
    return out


def _osa(a: str, b: str, limit: int) -> int:
    """Optimal-string-alignment edit distance, early exit above ``limit``."""
    if abs(len(a) - len(b)) > limit:
        return limit + 1
    prev2: list[int] = []
    prev = list(range(len(b) + 1))
    for i in range(1, len(a) + 1):
        cur = [i] + [0] * len(b)
        for j in range(1, len(b) + 1):
            cost = 0 if a[i - 1] == b[j - 1] else 1
            cur[j] = min(prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + cost)
            if i > 1 and j > 1 and a[i - 1] == b[j - 2] and a[i - 2] == b[j - 1]:
                cur[j] = min(cur[j], prev2[j - 2] + 1)
        if min(cur) > limit:
            return limit + 1
        prev2, prev = prev, cur
    return prev[-1]


@lru_cache(maxsize=4096)
def correct(word: str) -> str | None:
    """The vocabulary word ``word`` is a small typo of, or None (also when two tie)."""
    if word in VOCABULARY:
        return word
    if not 3 <= len(word) <= 20 or not word.isascii() or not word.isalpha():
        return None  # no command word is longer than 20 letters
    limit = 1 if len(word) <= 5 else _MAX_EDITS
    short = len(word) <= 4
    best: list[str] = []
    best_d = limit + 1
    for cand in _near(word, limit):
        # Short number words are one letter from common words ("nice" -> "nine").
        if len(cand) < 3:
            continue
        swapped = sorted(cand) == sorted(word)
        # Short words are one letter from many real words ("tell" -> "well", "nice" ->
        # "nine"): for them only a swap of two letters or one missing letter counts.
        if short and not (swapped or (len(cand) == len(word) + 1 and _subsequence(word, cand))):
            continue
        if cand in _NUMBER_WORDS and len(cand) < 5 and not swapped:
            continue
        d = _osa(word, cand, limit)
        if d < best_d:
            best, best_d = [cand], d
        elif d == best_d:
            best.append(cand)
    if best_d > limit:
        return None
    if len({SYNONYMS.get(c, c) for c in best}) > 1:
        # Ties: a swap of two letters ("teh") beats other edits, then the same first letter.
        same_letters = [c for c in best if sorted(c) == sorted(word)]
        missing_letter = [c for c in best if _subsequence(word, c)]
        same_start = [c for c in best if c[0] == word[0]]
        for group in (same_letters, missing_letter, same_start):
            if len({SYNONYMS.get(c, c) for c in group}) == 1:
                return group[0]
        return None
    return best[0]


def _subsequence(short: str, long: str) -> bool:
    it = iter(long)
    return all(ch in it for ch in short)


def _drop_phrases(words: list[str]) -> list[str]:
    out: list[str] = []
    i = 0
    while i < len(words):
        for phrase in FILLER_PHRASES:
            if tuple(words[i : i + len(phrase)]) == tuple(phrase):
                i += len(phrase)
                break
        else:
            out.append(words[i])
            i += 1
    return out


def _merge_phrases(words: list[str]) -> list[str]:
    out: list[str] = []
    i = 0
    while i < len(words):
        for key in _PHRASE_KEYS:
            if tuple(words[i : i + len(key)]) == key:
                out.extend(PHRASES[key])
                i += len(key)
                break
        else:
            out.append(words[i])
            i += 1
    return out


_BOX_NOUN_BEFORE_NUMBER = frozenset({"box", "number", "id", "numbered"})


def _numbers(words: list[str]) -> list[str]:
    out: list[str] = []
    i = 0
    while i < len(words):
        w = words[i]
        if w in _NUMBER_WORDS:
            prev = out[-1] if out else ""
            if w == "one" and prev not in _BOX_NOUN_BEFORE_NUMBER and len(words) > 1:
                out.append("one")
                i += 1
                continue
            value = _NUMBER_WORDS[w]
            nxt = words[i + 1] if i + 1 < len(words) else ""
            if w in _TENS and nxt in _NUMBER_WORDS and 0 < _NUMBER_WORDS[nxt] < 10:
                value += _NUMBER_WORDS[nxt]
                i += 1
            out.append(str(value))
            i += 1
            continue
        out.append(w)
        i += 1
    return out


#: Verbs whose -ing forms are read as the verb ("steadying", "grabbing", "holding").
_GERUND_VERBS = frozenset({"take", "hold"})


#: Words after which an -ing form is a request ("keep holding", "would you mind taking",
#: "the box holding box 4"); after "is" / "are" it is a question, and left alone.
_GERUND_FRAMES = frozenset({"keep", "mind", "start", "begin", "try"})
#: ... and after these when a box is described next ("the box holding box 4", not "is that
#: box holding up ok?").
_NOUN_FRAMES = frozenset({"box", "one", "that"})
_DESCRIPTION_START = frozenset({"the", "a", "box", "number", "this", "that", "it"})
#: After "right", these make it "exactly" ("the one right at the top"), not a side ...
_AFTER_RIGHT = frozenset({"at", "on", "in", "up", "down", "above", "over"})
#: ... unless a side is being named ("on the right at the top", "far right on top").
_BEFORE_SIDE_RIGHT = frozenset(
    {"the", "to", "far", "very", "most", "on", "furthest", "farthest", "your", "my", "way"}
)


def _drop_intensifiers(words: list[str]) -> list[str]:
    out = []
    for i, w in enumerate(words):
        prev = words[i - 1] if i else ""
        nxt = words[i + 1] if i + 1 < len(words) else ""
        side_named = prev in _BEFORE_SIDE_RIGHT or SYNONYMS.get(prev) in ("top", "bottom")
        if w == "right" and nxt in _AFTER_RIGHT and not side_named:
            continue
        out.append(w)
    return out


def _in_request_frame(words: list[str], i: int) -> bool:
    """``words[i]`` follows "would you mind", "keep", "start" ... or "the box" with a box
    described next: an -ing form there is a request, not a question."""
    if i == 0:
        return False
    prev, nxt = words[i - 1], words[i + 1] if i + 1 < len(words) else ""
    if prev in _GERUND_FRAMES:
        return True
    return prev in _NOUN_FRAMES and (nxt in _DESCRIPTION_START or is_int(nxt))


def verb_of_gerund(word: str) -> str | None:
    """The command verb of an -ing form ("steadying" -> hold, "grabbing" -> take)."""
    if not word.endswith("ing") or len(word) < 6:
        return None
    stem = word[:-3]
    for cand in (stem, stem + "e", stem[:-1]):  # steady-ing, remov-ing, grabb-ing
        canonical = SYNONYMS.get(cand)
        if canonical in _GERUND_VERBS:
            return canonical
    return None


def is_int(word: str) -> bool:
    """ASCII digits only: ``str.isdigit`` also accepts digits ``int`` cannot read ("\u2776")."""
    return word.isascii() and word.isdigit()


def normalise(text: str) -> Normalised:
    """Canonical tokens of ``text``; never raises on any string."""
    # Checked before and after cleaning: NFKC can grow a string ("\u3389" is four letters).
    if len(text) > MAX_CHARS or len(cleaned := _clean(text)) > MAX_CHARS:
        return Normalised(tokens=(), plain="", n_words=0, n_unknown=0, too_long=True)
    words = _split(cleaned)
    n_words = sum(1 for w in words if not is_int(w))
    n_unknown = 0
    fixed: list[str] = []
    for i, w in enumerate(words):
        m = _ORDINAL_DIGITS.match(w)
        if m:
            fixed.append("ord" + m.group(1))
            continue
        if is_int(w):
            fixed.append(str(int(w)) if len(w) <= 6 else w)
            continue
        gerund = verb_of_gerund(w)
        if gerund and _in_request_frame(words, i):
            # "keep taking box 3" is "take box 3": the verb of the -ing form decides.
            if words[i - 1] in _GERUND_FRAMES and fixed and fixed[-1] == words[i - 1]:
                fixed.pop()
            fixed.append(gerund)
            continue
        # Unframed, an -ing form of a command verb stays itself ("who is taking box 2"),
        # never corrected into another word ("taking" is not "thing").
        c = w if gerund else correct(w)
        if c is None:
            n_unknown += 1
            fixed.append(w)
        else:
            fixed.append(c)
    plain = " ".join(fixed)
    fixed = _merge_phrases(_drop_phrases(_drop_intensifiers(fixed)))
    fixed = _numbers(fixed)
    tokens: list[str] = []
    for w in fixed:
        if w in FILLERS:
            continue
        if w in _ORDINAL_WORDS:
            tokens.append("ord" + _ORDINAL_WORDS[w])
            continue
        tokens.append(SYNONYMS.get(w, w))
    return Normalised(tokens=tuple(tokens), plain=plain, n_words=n_words, n_unknown=n_unknown)
