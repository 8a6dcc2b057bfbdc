"""Writes interaction/data/grounding_cases.jsonl: hand-built scenes, hand-written answers.

Run ``python -m tests.interaction.build_cases``. Every expected answer below was
written by reasoning about the scene's geometry (the comments give the
reasoning), not by running the resolver. Each scene is drawn in its docstring.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from core.scene import Box, Scene


def _b(  # noqa: PLR0917 - a compact table of boxes
    i: int, size: tuple[float, float, float], x: float, z: float, color: str, label: bool = False
) -> Box:
    return Box(id=i, size=size, position=(x, size[1] / 2, z), color=color, label=label)


L, M, S = (0.30, 0.25, 0.20), (0.20, 0.20, 0.20), (0.16, 0.24, 0.16)
#: Scene A (x right, z up)::
#:
#:    [2 blue S]     [4 green M, label]   [6 white S]
#:    [1 brown L]    [3 red M]            [5 blue L]
#:   x 0.02-0.32     0.40-0.60            0.65-0.95
SCENE_A = Scene(
    boxes=(
        _b(1, L, 0.17, 0.10, "brown"),
        _b(2, S, 0.17, 0.28, "blue"),
        _b(3, M, 0.50, 0.10, "red"),
        _b(4, M, 0.50, 0.30, "green", True),
        _b(5, L, 0.80, 0.10, "blue"),
        _b(6, S, 0.80, 0.28, "white"),
    )
)
F = (0.25, 0.22, 0.15)
#: Scene B::
#:
#:   [3 blue F]
#:   [2 red F]      [5 black small]
#:   [1 brown F]    [4 yellow long, label]
#:   x 0.075-0.325  0.40-0.90
SCENE_B = Scene(
    boxes=(
        _b(1, F, 0.20, 0.075, "brown"),
        _b(2, F, 0.20, 0.225, "red"),
        _b(3, F, 0.20, 0.375, "blue"),
        _b(4, (0.50, 0.17, 0.17), 0.65, 0.085, "yellow", True),
        _b(5, (0.13, 0.25, 0.11), 0.65, 0.225, "black"),
    )
)
#: Scene C: one row of equal boxes: [1 brown] [2 brown, label] [3 gray] [4 brown].
SCENE_C = Scene(
    boxes=(
        _b(1, M, 0.12, 0.10, "brown"),
        _b(2, M, 0.37, 0.10, "brown", True),
        _b(3, M, 0.62, 0.10, "gray"),
        _b(4, M, 0.87, 0.10, "brown"),
    )
)

CASES: list[dict[str, Any]] = []


def case(
    cat: str,
    scene: Scene,
    utt: str,
    intent: str,
    target: int | None = None,
    *,
    clarify: bool = False,
    point: tuple[float, float, float] | None = None,
    ask: bool = False,
    history: list[tuple[str, Any]] | None = None,
) -> None:
    d: dict[str, Any] = {
        "category": cat,
        "scene": scene.to_dict(),
        "utterance": utt,
        "point": list(point) if point else None,
        "expect": {"intent": intent, "target": target, "clarify": clarify, "ask_to_point": ask},
    }
    if history:
        d["history"] = [{"utterance": u, "point": list(p) if p else None} for u, p in history]
    CASES.append(d)


A, B, C = SCENE_A, SCENE_B, SCENE_C
X = "extract"
# --- box numbers
for u, t in [
    ("box 3", 3),
    ("take box number five", 5),
    ("grab box six", 6),
    ("Box 1 please", 1),
    ("number two", 2),
    ("could you fetch box #4", 4),
    ("pick up box 5", 5),
    ("remove carton 3", 3),
    ("get me parcel number one", 1),
    ("BOX FOUR", 4),
]:
    case("number", A, u, X, t)
case("number", A, "take box 9", X, None, clarify=True)  # no box 9: ask which
case("number", B, "the package number three", X, 3)
case("number", C, "item 2", X, 2)
# --- colour (A: blue = 2 and 5)
for u in ("the blue box", "take the blue one", "grab the navy carton"):
    case("colour", A, u, X, None, clarify=True)
for u, t in [
    ("the green box", 4),
    ("the red one", 3),
    ("the white parcel", 6),
    ("take the brown box", 1),
    ("the crimson one", 3),
    ("get the tan box", 1),
]:
    case("colour", A, u, X, t)
case("colour", A, "the orange box", X, None, clarify=True)  # no orange box
case("colour", B, "the yellow one", X, 4)
case("colour", B, "the black package", X, 5)
case("colour", C, "the grey box", X, 3)
case("colour", C, "the brown box", X, None, clarify=True)  # 1, 2, 4
# --- size (A volumes: 2,6 small < 3,4 medium < 1,5 large)
case("size", A, "the small blue box", X, 2)
case("size", A, "the big blue one", X, 5)
case("size", A, "the larger blue carton", X, 5)
case("size", A, "the little blue one", X, 2)
case("size", A, "the biggest box", X, None, clarify=True)  # 1 and 5 equal
case("size", B, "the biggest box", X, 4)  # yellow 0.50 x 0.17 x 0.17 is the largest volume
case("size", B, "the smallest one", X, 5)
case("size", B, "the tiny box", X, 5)
case("size", B, "the medium sized box", X, None, clarify=True)  # 1, 2, 3
# --- label
for u in ("the box with the sticker", "the labelled one", "the one with a tag", "the tagged box"):
    case("label", A, u, X, 4)
case("label", B, "take the box with the label", X, 4)
case("label", C, "the labelled brown box", X, 2)
case("label", C, "the brown box without a sticker", X, None, clarify=True)  # 1 and 4
case("label", B, "the unlabelled box on the right", X, 5)  # right column has 4 (label) and 5
# --- position (A columns [1,2] [3,4] [5,6])
for u, t in [
    ("the top left box", 2),
    ("bottom right", 5),
    ("the one at the top right", 6),
    ("bottom left box", 1),
    ("the box at the bottom in the middle", 3),
    ("the highest box", 4),
    ("the top one in the middle", 4),
    ("the upper box on the left", 2),
    ("the lower right one", 5),
]:
    case("position", A, u, X, t)
case("position", A, "the leftmost box", X, None, clarify=True)  # 1 and 2
case("position", A, "the lowest box", X, None, clarify=True)  # 1, 3, 5
case("position", A, "the middle one", X, None, clarify=True)  # middle column has 3 and 4
case("position", B, "the middle box on the left", X, 2)
case("position", B, "the top box", X, 3)
case("position", B, "the bottom one on the right", X, 4)
case("position", B, "the box on top on the right", X, 5)
case("position", C, "the rightmost box", X, 4)
case("position", C, "the box on the far left", X, 1)
case("position", C, "the brown box on the right", X, 4)
case("position", C, "the leftmost brown box", X, 1)
case("position", C, "the middle box", X, None, clarify=True)  # four columns: 2 and 3 tie
# --- ordinals
case("ordinal", A, "third from the left", X, None, clarify=True)  # column [5,6]
case("ordinal", A, "the second box from the right", X, None, clarify=True)  # [3,4]
case("ordinal", A, "the top box in the third column from the left", X, 6)
case("ordinal", A, "first from the left, the bottom one", X, 1)
case("ordinal", B, "second from the top on the left", X, 2)
case("ordinal", B, "the top one in the first column from the right", X, 5)
case("ordinal", B, "first from the right", X, None, clarify=True)  # [4,5]
for u, t in [
    ("second from the left", 2),
    ("the 3rd box from the right", 2),
    ("the last one", 4),
    ("the first box", 1),
    ("fourth from the left", 4),
    ("2nd from the right", 3),
    ("the second brown box from the left", 2),
    ("the third one", 3),
]:
    case("ordinal", C, u, X, t)
case("ordinal", C, "fifth from the left", X, None, clarify=True)  # only four columns
# --- relations
for u, t in [
    ("the box on top of the red one", 4),
    ("the box under box 4", 3),
    ("the one beneath the white box", 5),
    ("the box right of the red one", 5),
    ("the box to the left of box 4", 2),
    ("the one sitting on the brown box", 2),
    ("the carton under the small blue one", 1),
    # a question about box 5 is not a request: see the "unknown" cases
]:
    case("relation", A, u, X, t)
case("relation", A, "the box next to box 3", X, None, clarify=True)  # 1 and 5 beside it
case("relation", B, "the box on top of the yellow one", X, 5)
case("relation", B, "the one under the black box", X, 4)
case("relation", B, "the box above box 1", X, 2)
case("relation", B, "the box right of the red one", X, 5)  # 5 is level with 2; 4 only grazes
case("relation", B, "the one below the blue box", X, 2)
case("relation", C, "the box left of the gray one", X, 2)
case("relation", C, "right of the grey box", X, 4)
case("relation", C, "the box beside the grey one", X, None, clarify=True)  # 2 and 4
case("relation", C, "the brown box next to box 1", X, 2)
# --- deictic
case("deictic", A, "this one", X, None, ask=True)
case("deictic", A, "that box", X, None, ask=True)
case("deictic", A, "take that one", X, None, ask=True)
case("deictic", A, "the blue one there", X, None, ask=True)  # two blue, no point
case("deictic", A, "this one", X, 4, point=(0.50, 0.0, 0.30))
case("deictic", A, "that box", X, 1, point=(0.17, 0.0, 0.10))
case("deictic", A, "the blue one there", X, 5, point=(0.80, 0.0, 0.12))
case("deictic", A, "the blue one over there", X, 2, point=(0.20, 0.0, 0.30))
case("deictic", A, "grab this", X, 6, point=(0.82, -0.05, 0.30))
case("deictic", A, "this green one", X, 4)  # one green box: no pointing needed
case("deictic", C, "that one", X, 3, point=(0.60, 0.0, 0.10))
case("deictic", C, "this brown one", X, 2, point=(0.60, 0.0, 0.10))  # nearest brown: 2
case("deictic", C, "this one", X, None, ask=True, point=(0.50, 0.0, 1.40))  # points at no box
case("deictic", B, "hold this one", "stabilise", 4, point=(0.50, 0.0, 0.05))
# --- stabilise
for u, t in [
    ("hold box 4", 4),
    ("stabilise the green one", 4),
    ("keep the white box steady", 6),
    ("could you support the box on top of box 1", 2),
    ("steady box 3", 3),
    ("brace the red carton", 3),
    ("hold the top left box", 2),
]:
    case("stabilise", A, u, "stabilise", t)
case("stabilise", A, "hold the blue box", "stabilise", None, clarify=True)
case("stabilise", B, "stabilize the yellow box", "stabilise", 4)
# --- intents without a box
for u, i in [
    ("stop", "stop"),
    ("STOP!", "stop"),
    ("please stop", "stop"),
    ("halt", "stop"),
    ("wait", "stop"),
    ("hold on", "stop"),
    ("freeze", "stop"),
    ("resume", "resume"),
    ("carry on", "resume"),
    ("continue please", "resume"),
    ("keep going", "resume"),
    ("cancel", "cancel"),
    ("never mind", "cancel"),
    ("abort that", "cancel"),
    ("forget it", "cancel"),
    ("clear the shelf", "clear"),
    ("empty the whole shelf", "clear"),
    ("take all the boxes", "clear"),
    ("clear everything please", "clear"),
    ("unload the shelf", "clear"),
    ("yes", "yes"),
    ("yeah", "yes"),
    ("ok", "yes"),
    ("that's right", "yes"),
    ("no", "no"),
    ("nope", "no"),
    ("not that one", "no"),
    ("help", "help"),
    ("what can you do?", "help"),
    ("what can I say", "help"),
    ("how does this work", "help"),
]:
    case("command", A, u, i)
for u in (
    "what are you doing?",
    "why that order?",
    "what should I do?",
    "what's next",
    "why are you taking that one first",
    "what do you want me to do",
    "status",
    "what is going on",
    "how many boxes are left",
):
    case("status", A, u, "status")
# --- dialogue: answers to a clarifying question (history holds the question's turn)
case("answer", A, "the top one", X, 2, history=[("the blue box", None)])
case("answer", A, "box 5", X, 5, history=[("the blue box", None)])
case("answer", A, "the left one", X, 2, history=[("the blue box", None)])
case("answer", A, "the bigger one", X, 5, history=[("the blue box", None)])
case("answer", A, "the one on the right", X, 5, history=[("the blue box", None)])
case("answer", A, "the bottom one", X, 5, history=[("third from the left", None)])
case("answer", A, "the upper one", X, 6, history=[("third from the left", None)])
case("answer", A, "the top one", "stabilise", 2, history=[("hold the blue box", None)])
case("answer", A, "this one", X, 5, point=(0.80, 0.0, 0.10), history=[("this one", None)])
case("answer", A, "no, the top one", X, 4, history=[("the second box from the right", None)])
case("answer", B, "the top one", X, 5, history=[("first from the right", None)])
case("answer", C, "the one on the right", X, 4, history=[("the brown box without a sticker", None)])
case("answer", C, "the left one", X, 2, history=[("the middle box", None)])
case("answer", A, "never mind", "cancel", history=[("the blue box", None)])
# --- typos, fillers, case, number words
for u, t in [
    ("tkae box 3", 3),
    ("the smal blue box", 2),
    ("the gren box", 4),
    ("grab teh red carton", 3),
    ("the box wiht the stiker", 4),
    ("Could you PLEASE get me the WHITE one", 6),
    ("um, uh, box two", 2),
    ("would you mind taking box number six for me", 6),
    ("the top lfet box", 2),
    ("box fiev", 5),
]:
    case("robust", A, u, X, t)
# --- unknown and robustness
for u in (
    "",
    "   ",
    "x" * 10000,
    "\x00\x01\x02\x1b",
    "bonjour, prends la boîte bleue",
    "Nimm die blaue Kiste",
    "coge la caja azul",
    "请把蓝色的箱子给我",
    "what's the weather",
    "tell me a joke",
    "asdf qwer zxcv",
    "the quick brown fox jumps over the lazy dog" * 0 + "banana",
    "what colour is box 3",
    "lorem ipsum dolor sit amet " * 400,
):
    case("unknown", A, u, "unknown")


def main() -> None:
    out = Path(__file__).resolve().parents[2] / "interaction" / "data" / "grounding_cases.jsonl"
    out.write_text("".join(json.dumps(c) + "\n" for c in CASES), encoding="utf-8")
    print(f"{len(CASES)} cases -> {out}")


if __name__ == "__main__":
    main()
