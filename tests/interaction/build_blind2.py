"""Writes interaction/data/grounding_blind2.jsonl: non-box intents, stabilise, follow-ups.

A second set written blind in session 7: a helper wrote it from a description of the
intents and the scene geometry, without reading interaction/ or running the resolver.
Geometry facts the cases rely on are asserted below (colours, labels, who rests on
whom, heights, sizes, pointing distances). First run: 107/124; the fixes that followed
are in docs/interaction.md, so it is no longer blind. Run
``python -m tests.interaction.build_blind2``.
"""

# ruff: noqa: PT018, E501 - facts checked in one line each; the reasons sit beside the cases
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from interaction.types import TARGETED_INTENTS, Intent
from sim.generator import generate_scene

Box = dict[str, Any]

OUT = Path(__file__).resolve().parents[2] / "interaction" / "data" / "grounding_blind2.jsonl"

# --- scenes -------------------------------------------------------------------
# A 909/7 : 1 brown+L bottom-left wide, 2 yellow bottom-right, 3 red+L on 1, 4 brown on 2,
#           5 brown+L on 4, 6 white small on 4 (right), 7 black on 5 (top)
# B 1010/8: 1 blue+L small bottom-left, 2 brown big bottom, 3 brown big bottom-right,
#           4 white on 2, 5 white+L cube on 2, 6 brown big on 3, 7 white+L on 6, 8 gray small on 7 (top)
# C 1111/8: 1 red bottom-left (biggest), 2 blue bottom-mid, 3 brown bottom-right, 4 brown+L on 3,
#           5 brown+L on 1, 6 black+L on 2, 7 gray cube on 4, 8 yellow+L on 6 (top)
# D 1212/10: 4 clean columns. col1: 1 brown, 6 blue; col2: 2 yellow+L, 7 blue, 9 green+L, 10 black+L (top);
#           col3: 3 blue (big), 8 brown; col4: 4 brown+L, 5 brown+L
# E 909/10: col1: 1 brown; col2: 2 blue+L, 4 brown, 6 brown, 8 brown, 9 yellow+L small, 10 brown (top);
#           col3: 3 black, 5 green, 7 brown+L
# F 1111/10: 1 black+L bottom-left, 2 brown, 3 black+L, 4 green, 5 brown+L on 3, 6 white on 4,
#           7 brown on 2, 8 brown on 5&6 (bridge), 9 blue cube on 7, 10 yellow+L on 9 (top)
# G 1010/10: 1 brown, 2 brown, 3 red, 4 white (bottom row); 5 brown on 2, 6 blue cube on 3, 7 brown on 1,
#           8 yellow on 5, 9 blue (15 L) on 6, 10 green+L on 9 (only label)
# H 1212/6: 2x3 grid of equal boxes. left column 1 yellow, 3 brown, 5 brown+L (top);
#           right column 2 white+L, 4 yellow, 6 white (top)
SPECS = {
    "A": (909, 7),
    "B": (1010, 8),
    "C": (1111, 8),
    "D": (1212, 10),
    "E": (909, 10),
    "F": (1111, 10),
    "G": (1010, 10),
    "H": (1212, 6),
}
SCENES = {k: generate_scene(s, n).to_dict() for k, (s, n) in SPECS.items()}


def box(sc: str, i: int) -> Box:
    boxes: list[Box] = SCENES[sc]["boxes"]
    return next(b for b in boxes if b["id"] == i)


def ids(sc: str, **kw: Any) -> list[int]:
    """Ids of boxes in scene sc matching every given field (color=..., label=...)."""
    return sorted(b["id"] for b in SCENES[sc]["boxes"] if all(b[k] == v for k, v in kw.items()))


def top(b: Box) -> float:
    return float(b["position"][2] + b["size"][2] / 2)


def bottom(b: Box) -> float:
    return float(b["position"][2] - b["size"][2] / 2)


def xext(b: Box) -> tuple[float, float]:
    # yawed half-extent along x
    sx, sy, _ = b["size"]
    a = math.radians(b["yaw_deg"])
    h = abs(sx / 2 * math.cos(a)) + abs(sy / 2 * math.sin(a))
    return b["position"][0] - h, b["position"][0] + h


def on(sc: str, a: int, b: int) -> bool:
    """a rests on b: bottom within 2 cm of b's top and overlapping x extents."""
    A, B = box(sc, a), box(sc, b)
    (a0, a1), (b0, b1) = xext(A), xext(B)
    return abs(bottom(A) - top(B)) < 0.02 and min(a1, b1) - max(a0, b0) > 0


def vol(b: Box) -> float:
    return float(b["size"][0] * b["size"][1] * b["size"][2])


def highest(sc: str, cands: list[int] | None = None) -> int:
    bs = [b for b in SCENES[sc]["boxes"] if cands is None or b["id"] in cands]
    return int(max(bs, key=top)["id"])


def front_point(sc: str, i: int) -> list[float]:
    """A pointing point on the middle of box i's front face."""
    b = box(sc, i)
    x, y, z = b["position"]
    return [round(x, 4), round(y - b["size"][1] / 2 + 0.005, 4), round(z, 4)]


def nearest(sc: str, p: list[float], cands: list[int] | None = None) -> int:
    bs = [b for b in SCENES[sc]["boxes"] if cands is None or b["id"] in cands]
    return int(min(bs, key=lambda b: math.dist(p, b["position"]))["id"])


def nearest_aabb(sc: str, p: list[float]) -> int:
    def d(b: Box) -> float:
        x0, x1 = xext(b)
        lo = [x0, b["position"][1] - b["size"][1] / 2, bottom(b)]
        hi = [x1, b["position"][1] + b["size"][1] / 2, top(b)]
        return math.dist(p, [min(max(p[k], lo[k]), hi[k]) for k in range(3)])

    return int(min(SCENES[sc]["boxes"], key=d)["id"])


# --- facts the cases rely on ---------------------------------------------------
# A
assert (
    ids("A", color="yellow") == [2]
    and ids("A", color="white") == [6]
    and ids("A", color="black") == [7]
)
assert ids("A", color="brown") == [1, 4, 5] and ids("A", color="red") == [3]
assert on("A", 5, 4) and on("A", 6, 4) and on("A", 7, 5) and highest("A") == 7
assert min(SCENES["A"]["boxes"], key=vol)["id"] == 6
assert min((box("A", i) for i in (1, 4, 5)), key=bottom)["id"] == 1
# B
assert ids("B", color="white") == [4, 5, 7] and ids("B", color="brown") == [2, 3, 6]
assert ids("B", color="gray") == [8] and ids("B", color="blue") == [1]
assert ids("B", color="white", label=False) == [4] and highest("B", [4, 5, 7]) == 7
assert highest("B", [2, 3, 6]) == 6 and on("B", 6, 3) and on("B", 8, 7)
# C
assert ids("C", color="brown") == [3, 4, 5] and ids("C", color="brown", label=True) == [4, 5]
assert box("C", 5)["position"][0] < box("C", 4)["position"][0]
assert ids("C", color="gray") == [7] and on("C", 7, 4) and not on("C", 7, 3) and not on("C", 7, 5)
assert (
    ids("C", color="yellow") == [8]
    and ids("C", color="black") == [6]
    and ids("C", color="red") == [1]
)
assert max(SCENES["C"]["boxes"], key=vol)["id"] == 1
# D
assert ids("D", color="blue") == [3, 6, 7] and ids("D", color="brown") == [1, 4, 5, 8]
assert max((box("D", i) for i in (3, 6, 7)), key=vol)["id"] == 3
assert min((box("D", i) for i in (3, 6, 7)), key=lambda b: b["position"][0])["id"] == 6
assert top(box("D", 6)) == top(box("D", 7)) > top(box("D", 3))  # "the top one" ties between 6 and 7
assert on("D", 5, 4) and on("D", 9, 7) and on("D", 10, 9) and highest("D") == 10
assert ids("D", color="green") == [9] and ids("D", color="black") == [10]
assert (
    min((box("D", i) for i in (1, 4, 5, 8)), key=lambda b: b["position"][0] + b["position"][2])[
        "id"
    ]
    == 1
)
# E
assert (
    ids("E", color="black") == [3]
    and ids("E", color="yellow") == [9]
    and ids("E", color="green") == [5]
)
assert highest("E") == 10 and box("E", 10)["color"] == "brown"
# F
assert (
    ids("F", color="black") == [1, 3]
    and ids("F", color="white") == [6]
    and ids("F", color="blue") == [9]
)
assert on("F", 10, 9) and on("F", 8, 5) and on("F", 8, 6)
# G
assert ids("G", color="blue") == [6, 9] and on("G", 9, 6) and vol(box("G", 9)) > vol(box("G", 6))
assert (
    ids("G", label=True) == [10]
    and ids("G", color="yellow") == [8]
    and ids("G", color="red") == [3]
)
assert ids("G", color="green") == [10]
# H
assert (
    ids("H", color="yellow") == [1, 4]
    and ids("H", color="brown") == [3, 5]
    and ids("H", color="white") == [2, 6]
)
assert on("H", 5, 3) and bottom(box("H", 1)) < bottom(box("H", 4))

# --- cases ---------------------------------------------------------------------
CASES: list[dict[str, Any]] = []


def add(
    category: str,
    sc: str,
    utterance: str,
    intent: str,
    target: int | None = None,
    *,
    clarify: bool = False,
    ask: bool = False,
    point: list[float] | None = None,
    history: list[str] | None = None,
) -> None:
    c: dict[str, Any] = {
        "category": category,
        "scene": SCENES[sc],
        "utterance": utterance,
        "point": point,
    }
    if history is not None:
        c["history"] = [{"utterance": h, "point": None} for h in history]
    c["expect"] = {"intent": intent, "target": target, "clarify": clarify, "ask_to_point": ask}
    CASES.append(c)


def nb(intent: str, sc: str, utterance: str) -> None:
    add(intent, sc, utterance, intent)


# ===== stop: halt motion now (can be resumed) =====
nb("stop", "A", "stop")  # the plain word
nb("stop", "B", "STOP!!")  # shouted, caps, punctuation
nb("stop", "C", "hang on a sec")  # colloquial 'wait'
nb("stop", "D", "hang about")  # British 'wait'
nb("stop", "E", "whoa whoa, stop right there")  # emphatic
nb("stop", "F", "pause for a moment please")  # pause = stop (resume is its counterpart)
nb("stop", "G", "hold your horses")  # idiom = wait/stop; 'hold' here is not 'hold a box'
nb("stop", "H", "freeze")  # freeze = stop moving

# ===== resume: continue after a stop =====
nb("resume", "A", "carry on")
nb("resume", "B", "ok you can continue now")
nb("resume", "C", "keep going")
nb("resume", "D", "right, crack on")  # British 'get on with it'
nb("resume", "E", "pick up where you left off")
nb("resume", "F", "contniue")  # typo of continue
nb("resume", "G", "all good, carry on")  # reassurance + carry on

# ===== cancel: abandon the current task =====
nb("cancel", "A", "cancel")
nb("cancel", "B", "forget it")
nb("cancel", "C", "never mind")
nb("cancel", "D", "scrap that")
nb("cancel", "E", "abort the job")
nb("cancel", "F", "call it off")
nb("cancel", "G", "nevermind, dont bother")

# ===== status: what are you doing / why that order / what should I do =====
nb("status", "A", "what are you doing?")  # doing
nb("status", "B", "whatcha up to")  # doing, slang
nb("status", "C", "Which box are you going for next?")  # doing / plan
nb("status", "D", "why that order?")  # why
nb("status", "E", "how come you did that one first")  # why, colloquial
nb("status", "F", "whats the reason for going in this order")  # why, no apostrophe
nb("status", "G", "what should I do?")  # me
nb("status", "H", "what do you need me to do")  # me
nb("status", "A", "is there anything i should be doing")  # me

# ===== help: how to use the robot =====
nb("help", "B", "help")
nb("help", "C", "what can you do?")
nb("help", "D", "how do i use this thing")
nb("help", "E", "what commands do you understand")
nb("help", "F", "what can I say to you?")
nb("help", "G", "i dont know how this works, instructions pls")

# ===== yes =====
nb("yes", "H", "yes")
nb("yes", "A", "yeah")
nb("yes", "B", "yep")
nb("yes", "C", "yes please")
nb("yes", "D", "affirmative")
nb("yes", "E", "that's right")
nb("yes", "F", "aye")

# ===== no =====
nb("no", "G", "no")
nb("no", "H", "nope")
nb("no", "A", "nah")
nb("no", "B", "no thanks")
nb("no", "C", "negative")
nb("no", "D", "absolutely not")

# ===== clear: take every box off the shelf =====
nb("clear", "E", "clear the shelf")
nb("clear", "F", "empty the whole shelf please")
nb("clear", "G", "take everything off")
nb("clear", "H", "clear it all out")
nb("clear", "A", "get all the boxes off the shelf")
nb("clear", "B", "remove every box")
nb("clear", "C", "can u unload the entire shelf")

# ===== unknown: off-topic, other languages, gibberish =====
nb("unknown", "D", "what's the weather like today?")  # weather
nb("unknown", "E", "is it gonna rain later")  # weather
nb("unknown", "F", "tell me a joke")  # off-topic request
nb("unknown", "G", "order me a pizza")  # off-topic request
nb("unknown", "H", "sweep the floor")  # task the robot does not do
nb("unknown", "A", "asdfjkl")  # gibberish
nb("unknown", "B", "qwpoe zzrk blim")  # gibberish
nb("unknown", "C", "nimm die blaue Kiste")  # German (spec: other languages -> unknown)
nb("unknown", "D", "¿puedes coger la caja roja?")  # Spanish
nb("unknown", "E", "who won the football last night")  # off-topic question

# ===== stabilise: hold/steady/support a box so it does not fall =====
add("stabilise", "A", "hold box 5 steady", "stabilise", 5)  # number
add("stabilise", "A", "can you steady the black one", "stabilise", 7)  # unique colour (7 black)
add(
    "stabilise", "A", "support the small white box so it doesnt fall", "stabilise", 6
)  # 6 only white, smallest
add("stabilise", "B", "stabilise number 7", "stabilise", 7)  # British spelling, 'number'
add("stabilise", "B", "Stabilize the gray box.", "stabilise", 8)  # US spelling, 8 only gray
add("stabilise", "B", "keep the blue one from tipping over", "stabilise", 1)  # 1 only blue
add("stabilise", "C", "hold the yellow box", "stabilise", 8)  # bare 'hold' + box = stabilise
add(
    "stabilise", "C", "stop the grey box from falling", "stabilise", 7
)  # contains 'stop' but means stabilise; grey=gray
add("stabilise", "C", "don't let box six fall", "stabilise", 6)  # number in words
add("stabilise", "D", "brace the black one at the top", "stabilise", 10)  # 10 only black, highest
add(
    "stabilise", "D", "hold onto the green box while i take the one under it", "stabilise", 9
)  # robot holds 9; worker takes 7
add("stabilise", "D", "prop up box five", "stabilise", 5)  # 5 sits on 4
add("stabilise", "E", "keep the yellow one steady pls", "stabilise", 9)  # 9 only yellow
add("stabilise", "E", "hold the top box in place", "stabilise", 10)  # 10 highest
add("stabilise", "F", "support box 8, it's wobbling", "stabilise", 8)  # 8 bridges 5 and 6
add(
    "stabilise", "F", "steady the box on top of the blue one", "stabilise", 10
)  # 10 rests on 9 (only blue)
add(
    "stabilise", "G", "could you please hold the one with the sticker", "stabilise", 10
)  # 10 only labelled
add(
    "stabilise", "G", "stabalise the yellow carton", "stabilise", 8
)  # typo + synonym; 8 only yellow
add("stabilise", "G", "keep the red one still for me", "stabilise", 3)  # 3 only red
p = front_point("H", 6)
assert nearest("H", p) == 6 and nearest_aabb("H", p) == 6
add("stabilise", "H", "hold this one", "stabilise", 6, point=p)  # deictic with pointing at 6
add(
    "stabilise", "H", "steady that box", "stabilise", None, ask=True
)  # deictic, no point -> ask to point

# ===== followup: answer to a clarifying question (history ends with an ambiguous request) =====
# D blue = {3,6,7}
add(
    "followup", "D", "the big one", "extract", 3, history=["take the blue box"]
)  # 3 is 8.1 L vs 5.7 L
add(
    "followup", "D", "the one on the far left", "extract", 6, history=["grab the blue one"]
)  # 6 leftmost of {3,6,7}
add(
    "followup", "D", "left one", "extract", 6, history=["get the blue one", "the top one"]
)  # 'top' ties 6 & 7 (same height) -> asks again; left -> 6
add("followup", "D", "box 8", "extract", 8, history=["take the brown box"])  # brown {1,4,5,8}
add(
    "followup",
    "D",
    "the one sitting on box 4",
    "extract",
    5,
    history=["can you take the brown one"],
)  # 5 on 4
add(
    "followup",
    "D",
    "the one at the bottom left",
    "stabilise",
    1,
    history=["hold the brown box steady"],
)  # brown {1,4,5,8}; bottom-left -> 1; intent carried over
p = front_point("D", 9)
assert nearest("D", p) == 9 and nearest_aabb("D", p) == 9
add(
    "followup", "D", "that one", "extract", 9, point=p, history=["get that box"]
)  # first turn had no gesture -> ask to point; now pointed at 9
# B white = {4,5,7}, brown = {2,3,6}
add("followup", "B", "the highest one", "extract", 7, history=["take the white box"])
add(
    "followup", "B", "the one without a sticker", "extract", 4, history=["get the white one"]
)  # 4 only unlabelled white
add("followup", "B", "number five", "extract", 5, history=["remove the white package"])
add(
    "followup", "B", "the top one", "stabilise", 6, history=["hold the brown box"]
)  # 6 on 3, highest brown
# C brown+label = {4,5}; brown = {3,4,5}
add("followup", "C", "the left one", "extract", 5, history=["take the brown box with the sticker"])
add(
    "followup", "C", "right", "extract", 4, history=["grab the brown box with the label"]
)  # one-word answer
add(
    "followup",
    "C",
    "the one the grey box is sitting on",
    "extract",
    4,
    history=["take the brown box"],
)  # brown {3,4,5}; gray 7 rests on 4 only ('under' avoided: 3 is also below 7)
# F black = {1,3}
add("followup", "F", "the one on the right please", "extract", 3, history=["take the black box"])
add("followup", "F", "number 1", "extract", 1, history=["pick up the black box"])
# G blue = {6,9}
add("followup", "G", "the bigger one", "extract", 9, history=["get the blue box"])  # 15 L vs 8 L
add("followup", "G", "the lower one", "stabilise", 6, history=["steady the blue box"])
# H yellow {1,4}, brown {3,5}, white {2,6}
add(
    "followup", "H", "the one on the bottom", "extract", 1, history=["take the yellow box"]
)  # 1 z=0, 4 middle row
add("followup", "H", "top one", "stabilise", 5, history=["hold the brown box"])
add(
    "followup", "H", "never mind", "cancel", None, history=["take the white one"]
)  # cancels instead of answering
# E brown = {1,4,6,7,8,10}
add("followup", "E", "the one right at the top", "extract", 10, history=["take the brown box"])
# A brown = {1,4,5}
add(
    "followup", "A", "the bottom one", "extract", 1, history=["take the brown box"]
)  # 1 on the board
add(
    "followup", "A", "stop", "stop", None, history=["take the brown box"]
)  # stop instead of answering

# ===== extract with colloquial verbs =====
add("extract", "A", "yank out the yellow one", "extract", 2)  # 2 only yellow
add("extract", "B", "fetch me the gray box", "extract", 8)
add("extract", "C", "nab the red one", "extract", 1)
add("extract", "C", "bring me the biggest box", "extract", 1)  # 1: 21.3 L, next 17.8 L
add("extract", "D", "pull out number 10", "extract", 10)
add("extract", "D", "pop the green parcel off", "extract", 9)  # 9 only green
add("extract", "E", "hand me the black box", "extract", 3)
add("extract", "F", "can ya grab the white one", "extract", 6)
add("extract", "G", "get rid of the yellow box", "extract", 8)
add("extract", "G", "lift the green one off pls", "extract", 10)
add("extract", "H", "gimme box 6", "extract", 6)
p = front_point("E", 5)
assert nearest("E", p) == 5 and nearest_aabb("E", p) == 5
add("extract", "E", "grab that one", "extract", 5, point=p)  # deictic with point at 5

# --- validate and write ----------------------------------------------------------
BOX_INTENTS = frozenset(i.value for i in TARGETED_INTENTS)
INTENTS = frozenset(i.value for i in Intent)
for c in CASES:
    e = c["expect"]
    assert e["intent"] in INTENTS, c
    assert c["category"] in INTENTS | {"followup"}, c
    if c["category"] != "followup":
        assert c["category"] == e["intent"], c
    else:
        assert c.get("history"), c
    box_ids = {b["id"] for b in c["scene"]["boxes"]}
    if e["intent"] not in BOX_INTENTS:
        assert e["target"] is None and not e["clarify"] and not e["ask_to_point"], c
    elif e["target"] is not None:
        assert e["target"] in box_ids, c
        assert not e["clarify"] and not e["ask_to_point"], c
    else:
        assert e["clarify"] or e["ask_to_point"], c
utts = [(c["utterance"], json.dumps(c.get("history"))) for c in CASES]
with open(OUT, "w") as f:
    for c in CASES:
        f.write(json.dumps(c) + "\n")
with open(OUT) as f:
    rows = [json.loads(line) for line in f]
from collections import Counter  # noqa: E402

print(len(rows), "cases ->", OUT)
print(dict(Counter(r["category"] for r in rows)))
