"""Writes interaction/data/grounding_blind4.jsonl: a fourth set written blind (session 7).

Written from the specification only, after every fix of the session (the two safety
reviews included), by a helper that read no resolver code or data and ran no
interaction code: mostly real requests in longer wordings, and remarks that are not.
Builds the scenes, asserts the geometric facts each case relies on. First run: 98/100;
two general fixes followed ("over on the left", "hold this box steady"), so it is no
longer blind. Run ``python -m tests.interaction.build_blind4``.
"""

# ruff: noqa: PT018 - facts checked in one line each; the reasons sit beside the cases
from __future__ import annotations

import json
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

from interaction.types import TARGETED_INTENTS
from sim.generator import generate_scene

Box = dict[str, Any]  # one box of a scene dict
Scene = dict[str, Any]  # a scene as written to the JSON lines file
Case = dict[str, Any]  # one case before it is written
Pred = Callable[[Box], Any]

OUT = Path(__file__).resolve().parents[2] / "interaction" / "data" / "grounding_blind4.jsonl"

SPECS = {  # name: (seed, n_boxes)
    "A": (1919, 7),
    "B": (2020, 9),
    "C": (2121, 10),
    "D": (2222, 9),
    "E": (2222, 10),
    "F": (2020, 5),
    "G": (1919, 5),
    "H": (2121, 6),
}
SC: dict[str, Scene] = {}
for k, (seed, n) in SPECS.items():
    SC[k] = generate_scene(seed, n).to_dict()


def B(s: str, i: int) -> Box:
    boxes: list[Box] = SC[s]["boxes"]
    return next(b for b in boxes if b["id"] == i)


def ids(s: str) -> set[int]:
    return {b["id"] for b in SC[s]["boxes"]}


def lo(b: Box, a: int) -> float:
    return float(b["position"][a] - b["size"][a] / 2)


def hi(b: Box, a: int) -> float:
    return float(b["position"][a] + b["size"][a] / 2)


def on(s: str, a: int, b: int) -> bool:
    """a rests on b"""
    A_, B_ = B(s, a), B(s, b)
    if abs(lo(A_, 2) - hi(B_, 2)) > 0.02:
        return False
    return all(min(hi(A_, k), hi(B_, k)) > max(lo(A_, k), lo(B_, k)) for k in (0, 1))


def where(s: str, pred: Pred) -> set[int]:
    return {b["id"] for b in SC[s]["boxes"] if pred(b)}


def colour(s: str, c: str) -> set[int]:
    return where(s, lambda b: b["color"] == c)


def labelled(s: str) -> set[int]:
    return where(s, lambda b: b["label"])


def vol(b: Box) -> float:
    return float(b["size"][0] * b["size"][1] * b["size"][2])


def columns(s: str) -> list[list[int]]:
    bs = sorted(SC[s]["boxes"], key=lambda b: lo(b, 0))
    cols: list[list[int]] = []
    cur: list[int] = []
    right = -1.0
    for b in bs:
        if cur and lo(b, 0) >= right:
            cols.append(cur)
            cur = []
            right = -1.0
        cur.append(b["id"])
        right = max(right, hi(b, 0))
    cols.append(cur)
    return [sorted(c) for c in cols]


def top_z(s: str, i: int) -> float:
    return hi(B(s, i), 2)


def highest(s: str) -> int:
    return int(max(SC[s]["boxes"], key=lambda b: hi(b, 2))["id"])


def smallest(s: str) -> int:
    v = sorted(SC[s]["boxes"], key=vol)
    assert vol(v[1]) > 1.3 * vol(v[0])
    return int(v[0]["id"])


def largest(s: str) -> int:
    v = sorted(SC[s]["boxes"], key=vol, reverse=True)
    assert vol(v[0]) > 1.3 * vol(v[1])
    return int(v[0]["id"])


def leftmost(s: str) -> int:
    v = sorted(SC[s]["boxes"], key=lambda b: b["position"][0])
    assert v[1]["position"][0] - v[0]["position"][0] > 0.05
    return int(v[0]["id"])


def rightmost(s: str) -> int:
    v = sorted(SC[s]["boxes"], key=lambda b: -b["position"][0])
    assert v[0]["position"][0] - v[1]["position"][0] > 0.05
    return int(v[0]["id"])


def grounded(s: str, i: int) -> bool:
    return lo(B(s, i), 2) < 0.01


def point(s: str, i: int) -> list[float]:
    b = B(s, i)
    p = b["position"]
    return [round(p[0], 4), round(p[1] - b["size"][1] / 2, 4), round(p[2], 4)]


CASES: list[Case] = []


def box(
    cat: str,
    s: str,
    utt: str,
    target: int,
    *,
    intent: str = "extract",
    pt: list[float] | None = None,
    why: str = "",
) -> None:
    assert target in ids(s), (s, target)
    CASES.append(
        {
            "category": cat,
            "scene": s,
            "utterance": utt,
            "point": pt,
            "expect": {
                "intent": intent,
                "target": target,
                "clarify": False,
                "ask_to_point": False,
            },
            "why": why,
        }
    )


def clar(cat: str, s: str, utt: str, *, intent: str = "extract", why: str = "") -> None:
    CASES.append(
        {
            "category": cat,
            "scene": s,
            "utterance": utt,
            "point": None,
            "expect": {"intent": intent, "target": None, "clarify": True, "ask_to_point": False},
            "why": why,
        }
    )


def atp(s: str, utt: str, *, intent: str = "extract", why: str = "") -> None:
    CASES.append(
        {
            "category": "deictic",
            "scene": s,
            "utterance": utt,
            "point": None,
            "expect": {"intent": intent, "target": None, "clarify": False, "ask_to_point": True},
            "why": why,
        }
    )


def other(cat: str, s: str, utt: str, intent: str, *, why: str = "") -> None:
    CASES.append(
        {
            "category": cat,
            "scene": s,
            "utterance": utt,
            "point": None,
            "expect": {"intent": intent, "target": None, "clarify": False, "ask_to_point": False},
            "why": why,
        }
    )


# ---------------- scene A: 1919/7 -----------------
# columns: {1,4} {2,5} {3,6,7}; 1 blue, 2 gray, 5 red, 3/4/6/7 brown; labels 1,4,6
assert columns("A") == [[1, 4], [2, 5], [3, 6, 7]]
assert colour("A", "red") == {5} and colour("A", "blue") == {1} and colour("A", "gray") == {2}
assert colour("A", "brown") == {3, 4, 6, 7} and labelled("A") == {1, 4, 6}
assert on("A", 4, 1) and on("A", 5, 2) and on("A", 6, 3) and on("A", 7, 6)
box("colour", "A", "could you grab the red box for me please", 5, why="only red")
box(
    "relation",
    "A",
    "I'd like the box that is sitting on top of the blue one",
    4,
    why="4 rests on blue 1",
)
clar("colour", "A", "get me the brown box", why="3,4,6,7 brown")
clar("label", "A", "the one with the sticker on it please", why="1,4,6 labelled")
assert smallest("A") == 5
box("size", "A", "can I have the smallest box on the shelf", 5, why="5 is 5.9 L, others >= 8.3 L")
assert highest("A") == 7 and top_z("A", 7) > top_z("A", 6) + 0.1
clar("ordinal", "A", "the third one from the left", why="third column holds 3,6,7")
box("ordinal", "A", "the top box in the second column from the left", 5, why="col2 {2,5}, 5 on top")
box(
    "relation", "A", "grab the brown parcel that's sitting on box six", 7, why="7 rests on 6, brown"
)
box(
    "relation",
    "A",
    "please hold the box under box 7 steady",
    6,
    intent="stabilise",
    why="7 rests on 6",
)
box("number", "A", "can I have box number three please", 3)
atp("A", "take this one", why="deictic no point")
box("deictic", "A", "that one, please", 5, pt=point("A", 5), why="pointed at 5's front face")
assert B("A", 6)["color"] == "brown"
box("deictic", "A", "could you get that brown box", 6, pt=point("A", 6), why="pointed at 6, brown")
box("robustness", "A", "PLEASE TAKE THE GREY PACKAGE", 2, why="gray only 2; grey spelling, caps")
box("robustness", "A", "grab teh red one pls", 5, why="typo")
other("intent", "A", "box 3 looks really heavy", "unknown", why="remark, not a request")
other("intent", "A", "stop!", "stop")
other("intent", "A", "why did you pick that order?", "status")

assert grounded("A", 3) and grounded("A", 1) and not grounded("A", 4)
box(
    "position",
    "A",
    "could you pull out the box at the bottom on the right",
    3,
    why="right column {3,6,7}, 3 on board",
)
box(
    "position", "A", "I'd like the box in the top left corner", 4, why="left column {1,4}, 4 on top"
)

# ---------------- scene B: 2020/9 -----------------
# 1 white lab (wide, bottom left), 6 blue on 1, 9 red lab on 8, 8 brown on 7, 7 brown on 2, 2 green,
# 3 brown, 5 blue on 3, 4 blue lab (far right); columns chain messily -> no ordinals here
assert colour("B", "red") == {9} and colour("B", "green") == {2} and colour("B", "white") == {1}
assert colour("B", "blue") == {4, 5, 6} and labelled("B") & colour("B", "blue") == {4}
assert on("B", 6, 1) and on("B", 9, 8) and on("B", 8, 7) and on("B", 7, 2) and on("B", 5, 3)
clar("colour", "B", "pick up the blue box", why="4,5,6 blue")
box("combined", "B", "the blue carton with the tag", 4, why="only labelled blue is 4")
box("relation", "B", "get the blue box that is resting on the white one", 6, why="6 on 1")
box("relation", "B", "could you take the box that's right on top of the green one", 7, why="7 on 2")
assert smallest("B") == 4
box("size", "B", "grab the tiniest package", 4, why="4 is 3.5 L, next 5.7 L")
assert rightmost("B") == 4
box("combined", "B", "hold the blue box on the far right steady please", 4, intent="stabilise")
assert highest("B") == 9
box("colour", "B", "steady the red box while I pull", 9, intent="stabilise")
box("robustness", "B", "Could u plz grab the WHITE carton", 1)
other("intent", "B", "what are you doing?", "status")
other("intent", "B", "ok, carry on", "resume")
other("intent", "B", "yes please", "yes")
other("intent", "B", "is the red one heavy?", "unknown", why="question, not a request")

box("number", "B", "could you hand me box seven", 7)

# ---------------- scene C: 2121/10 -----------------
assert colour("C", "red") == {5} and colour("C", "blue") == {6} and colour("C", "yellow") == {8}
assert colour("C", "gray") == {4} and colour("C", "white") == {1, 7, 10}
assert (
    on("C", 9, 8)
    and on("C", 7, 6)
    and on("C", 5, 2)
    and on("C", 4, 3)
    and on("C", 10, 9)
    and on("C", 8, 7)
)
clar("colour", "C", "I'd like the white one", why="1,7,10 white")
assert highest("C") == 10 and grounded("C", 1) and not grounded("C", 7) and not grounded("C", 10)
box("combined", "C", "the white box at the very top", 10, why="10 is highest box overall, white")
box("relation", "C", "take the box that sits on the blue one", 7)
box("relation", "C", "could you remove the carton underneath the red one", 2)
box("robustness", "C", "can you get the gery one", 4, why="typo grey")
box("robustness", "C", "uh, the, um, red one i guess", 5, why="fillers")
other("intent", "C", "clear the whole shelf", "clear")
other("intent", "C", "hold on, stop moving", "stop")
other("intent", "C", "what should I do now?", "status")
other("intent", "C", "cancel that", "cancel")

# ---------------- scene D: 2222/9 -----------------
# columns {1,7} {2} {3,8} {4,5,6,9}
assert columns("D") == [[1, 7], [2], [3, 8], [4, 5, 6, 9]]
assert (
    colour("D", "blue") == {2} and colour("D", "green") == {3} and colour("D", "white") == {5, 6, 7}
)
assert on("D", 7, 1) and on("D", 8, 3) and on("D", 5, 4) and on("D", 6, 4) and on("D", 9, 6)
box("ordinal", "D", "I want the second one from the left", 2, why="col2 is just {2}")
clar("ordinal", "D", "take the third from the left", why="col3 {3,8}")
box(
    "ordinal",
    "D",
    "second from the right, the one at the bottom",
    3,
    why="col3 from right is {3,8}; bottom 3",
)
clar("colour", "D", "please grab the white box", why="5,6,7 white")
assert (
    B("D", 7)["position"][0] < 0.3
    and B("D", 5)["position"][0] > 0.6
    and B("D", 6)["position"][0] > 0.6
)
box("combined", "D", "the white one over on the left", 7, why="7 only white in left half")
box("relation", "D", "hold the box that box nine is sitting on", 6, intent="stabilise")
assert highest("D") == 9 and grounded("D", 1) and not grounded("D", 7)  # left column {1,7}
box("position", "D", "the box at the top right", 9, why="9 rightmost column and highest")
box("number", "D", "could you get box 4 out for me", 4)
atp("D", "I want that one over there")
box("deictic", "D", "this one here", 5, pt=point("D", 5))
box("deictic", "D", "please hold this box steady", 6, intent="stabilise", pt=point("D", 6))
box("robustness", "D", "thrid from the left, on top", 8, why="typo third; col3 top is 8")
other("intent", "D", "help", "help")
other("intent", "D", "no", "no")
other("intent", "D", "resume", "resume")
other("intent", "D", "asdkj qwpoe zzz", "unknown", why="gibberish")

box(
    "position",
    "D",
    "the box down in the bottom left corner please",
    1,
    why="left column {1,7}, 1 on board",
)

# ---------------- scene E: 2222/10 -----------------
assert colour("E", "red") == {3} and colour("E", "yellow") == {5} and colour("E", "blue") == {9}
assert colour("E", "green") == {6} and colour("E", "white") == {8}
assert on("E", 10, 9) and on("E", 6, 4) and on("E", 5, 3) and on("E", 9, 7) and on("E", 8, 6)
box("relation", "E", "take the box that's on top of the blue one", 10)
box("relation", "E", "grab the package sitting on the green one", 8)
assert highest("E") == 10
box("colour", "E", "can you hold the white box steady", 8, intent="stabilise")
assert leftmost("E") == 1 and sorted(SC["E"]["boxes"], key=vol)[0]["id"] == 1
box("combined", "E", "the little brown one on the far left", 1, why="1 leftmost, 3.6 L smallest")
box("number", "E", "would you pass me box number nine please", 9)
box("robustness", "E", "Cna you take the bleu box", 9, why="typos")
other("intent", "E", "never mind, cancel the task", "cancel")
other("intent", "E", "what's the weather going to be like tomorrow", "unknown")
other("intent", "E", "please take all of the boxes off the shelf", "clear")
other("intent", "E", "yep", "yes")

box("position", "E", "could you get the box that is highest up for me", 10)

# ---------------- scene F: 2020/5 -----------------
assert columns("F") == [[1, 4], [2, 5], [3]]
assert labelled("F") == {1} and colour("F", "black") == {2} and colour("F", "brown") == {3, 5}
assert on("F", 4, 1) and on("F", 5, 2)
box("ordinal", "F", "the first one from the right", 3)
clar("ordinal", "F", "I want the second one from the left", why="col2 {2,5}")
box("ordinal", "F", "the upper one in the second column from the left", 5)
box("label", "F", "I'd like the one which has a tag on it", 1)
clar("colour", "F", "get the brown box", why="3,5 brown")
box(
    "combined",
    "F",
    "the brown one on the ground at the right",
    3,
    why="brown {3,5}; 3 rightmost and on board",
)
box("relation", "F", "please hold the box on top of box one steady", 4, intent="stabilise")
other("intent", "F", "what can you do? what commands do you understand?", "help")
other("intent", "F", "nope", "no")
other("intent", "F", "puedes coger la caja roja por favor", "unknown", why="other language")

# ---------------- scene G: 1919/5 (all brown, no labels) -----------------
assert colour("G", "brown") == {1, 2, 3, 4, 5} and labelled("G") == set()
assert columns("G") == [[1, 4], [2, 5], [3]]
assert largest("G") == 3 and smallest("G") == 5
box(
    "size",
    "G",
    "I'd like the big one, the really large carton",
    3,
    why="3 is 21 L, others <= 8.3 L",
)
clar("colour", "G", "the brown one", why="all brown")
box("combined", "G", "the one at the top of the middle stack", 5)
box("deictic", "G", "that box there", 2, pt=point("G", 2))
box("deictic", "G", "could you steady this one", 4, intent="stabilise", pt=point("G", 4))
atp("G", "take that one")
other("intent", "G", "empty the entire shelf please", "clear")
other("intent", "G", "please continue", "resume")
other("intent", "G", "halt", "stop")

assert grounded("G", 2) and on("G", 5, 2)
box(
    "position",
    "G",
    "the one in the middle at the bottom, please",
    2,
    why="middle column {2,5}, 2 on board",
)

# ---------------- scene H: 2121/6 -----------------
assert columns("H") == [[1], [2, 4, 6], [3, 5]]
assert (
    colour("H", "yellow") == {4} and colour("H", "black") == {3} and colour("H", "brown") == {5, 6}
)
assert labelled("H") & colour("H", "brown") == {5}
assert on("H", 4, 2) and on("H", 6, 4) and on("H", 5, 3)
box("ordinal", "H", "the middle box of the second stack from the left", 4)
clar("ordinal", "H", "I want the second one from the left", why="col2 holds 2,4,6")
box("ordinal", "H", "the top one in the second column from the left", 6)
box("label", "H", "the brown box that has a sticker", 5)
box("relation", "H", "could you take the carton under the yellow one", 2)
assert largest("H") == 3 and highest("H") == 6
box("size", "H", "could you take out the largest package on the shelf", 3)
box("colour", "H", "can you keep the black box steady for me", 3, intent="stabilise")
box("robustness", "H", "the  YeLLow   one", 4)
other("intent", "H", "thanks, you're doing great", "unknown", why="remark")

# ---------------- write -----------------
BOX_INTENTS = frozenset(i.value for i in TARGETED_INTENTS)
seen: set[tuple[str, str]] = set()
with open(OUT, "w") as f:
    for c in CASES:
        s = c["scene"]
        key = (s, c["utterance"])
        assert key not in seen, key
        seen.add(key)
        e = c["expect"]
        assert e["target"] is None or e["target"] in ids(s)
        if e["intent"] not in BOX_INTENTS:
            assert e["target"] is None and not e["clarify"] and not e["ask_to_point"]
        assert not (e["clarify"] and e["ask_to_point"])
        assert (e["target"] is None) == (
            e["clarify"] or e["ask_to_point"] or e["intent"] not in BOX_INTENTS
        )
        row = {
            "category": c["category"],
            "scene": SC[s],
            "utterance": c["utterance"],
            "point": c["point"],
            "expect": e,
        }
        f.write(json.dumps(row) + "\n")
rows = [json.loads(line) for line in OUT.read_text().splitlines()]
print(len(rows), Counter(r["category"] for r in rows))
print(Counter(r["expect"]["intent"] for r in rows))
