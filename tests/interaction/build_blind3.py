"""Writes interaction/data/grounding_blind3.jsonl: a third set written blind (session 7).

Written from the specification only, after the fixes the first two blind files led to,
by a helper that read no resolver code or data and ran no interaction code. Every case
carries a short reasoning comment and asserts the geometric facts it relies on,
computed from the generated scene. First run: 133/135; two general fixes followed
(-ing forms of verbs, text speak), so it is no longer blind. Run
``python -m tests.interaction.build_blind3``.
"""

# ruff: noqa: PT018, E501 - facts checked in one line each; the reasons sit beside the cases
from __future__ import annotations

import io
import itertools
import json
import math
from collections.abc import Sequence
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path
from typing import Any

from core.scene import Box, Scene
from interaction.types import TARGETED_INTENTS, Intent
from sim.generator import generate_scene

Case = dict[str, Any]  # one case as written to the JSON lines file
Point = Sequence[float]  # a pointing position, shelf frame, metres
History = Sequence[tuple[str, Point | None]]  # earlier turns: (utterance, point)

OUT = Path(__file__).resolve().parents[2] / "interaction" / "data" / "grounding_blind3.jsonl"
CATEGORIES = {
    "number",
    "position",
    "ordinal",
    "size",
    "colour",
    "label",
    "relation",
    "deictic",
    "combined",
    "intent",
    "followup",
    "robustness",
}
BOX_INTENTS = frozenset(i.value for i in TARGETED_INTENTS)
ALL_INTENTS = frozenset(i.value for i in Intent)

# --- scenes -------------------------------------------------------------------

_SCENES: dict[str, Scene] = {}


def S(seed: int, n: int) -> Scene:
    key = f"{seed}:{n}"
    if key not in _SCENES:
        # PyBullet prints a banner on fd 1; keep our stdout clean.
        buf = io.StringIO()
        with redirect_stdout(buf), redirect_stderr(buf):
            _SCENES[key] = generate_scene(seed, n)
        assert len(_SCENES[key].boxes) == n
    return _SCENES[key]


# --- geometry helpers ----------------------------------------------------------


def B(sc: Scene, i: int) -> Box:
    return sc.box(i)


def ids(sc: Scene) -> list[int]:
    return sorted(sc.ids())


def vol(b: Box) -> float:
    return b.size[0] * b.size[1] * b.size[2]


def x_overlap(a: Box, b: Box) -> float:
    (a0, a1), (b0, b1) = a.extent_x(), b.extent_x()
    return min(a1, b1) - max(a0, b0)


def y_overlap(a: Box, b: Box) -> float:
    (a0, a1), (b0, b1) = a.extent_y(), b.extent_y()
    return min(a1, b1) - max(a0, b0)


def z_overlap(a: Box, b: Box) -> float:
    return min(a.top_z, b.top_z) - max(a.bottom_z, b.bottom_z)


def rests_on(sc: Scene, a: int, b: int) -> bool:
    """Box a rests on box b: a's bottom within 2 cm of b's top, footprints overlap."""
    A, Bb = B(sc, a), B(sc, b)
    return abs(A.bottom_z - Bb.top_z) <= 0.02 and x_overlap(A, Bb) > 0 and y_overlap(A, Bb) > 0


def on_top_of(sc: Scene, b: int) -> list[int]:
    """Ids of the boxes resting on box b."""
    return sorted(i for i in sc.ids() if i != b and rests_on(sc, i, b))


def under(sc: Scene, a: int) -> list[int]:
    """Ids of the boxes that box a rests on."""
    return sorted(i for i in sc.ids() if i != a and rests_on(sc, a, i))


def columns(sc: Scene) -> list[list[int]]:
    """Groups of boxes whose x extents overlap (chained), left to right."""
    bs = sorted(sc.boxes, key=lambda b: b.extent_x()[0])
    cols: list[list[int]] = []
    cur, hi = [bs[0].id], bs[0].extent_x()[1]
    for b in bs[1:]:
        lo, h = b.extent_x()
        if lo < hi:
            cur.append(b.id)
            hi = max(hi, h)
        else:
            cols.append(sorted(cur))
            cur, hi = [b.id], h
    cols.append(sorted(cur))
    return cols


def col_gaps(sc: Scene) -> list[float]:
    """Free x gap between consecutive columns, metres."""
    cols = columns(sc)
    out: list[float] = []
    for c0, c1 in itertools.pairwise(cols):
        right = max(B(sc, i).extent_x()[1] for i in c0)
        left = min(B(sc, i).extent_x()[0] for i in c1)
        out.append(left - right)
    return out


def colour(sc: Scene, c: str) -> list[int]:
    return sorted(b.id for b in sc.boxes if b.color == c)


def labelled(sc: Scene) -> list[int]:
    return sorted(b.id for b in sc.boxes if b.label)


def highest(sc: Scene, among: Sequence[int] | None = None) -> int:
    pool = [B(sc, i) for i in (among or sc.ids())]
    return max(pool, key=lambda b: b.top_z).id


def lowest_set(sc: Scene, among: Sequence[int] | None = None, tol: float = 0.01) -> list[int]:
    pool = [B(sc, i) for i in (among or sc.ids())]
    m = min(b.bottom_z for b in pool)
    return sorted(b.id for b in pool if b.bottom_z <= m + tol)


def on_floor(sc: Scene) -> list[int]:
    return sorted(b.id for b in sc.boxes if b.bottom_z < 0.01)


def face_point(sc: Scene, i: int) -> list[float]:
    """Centre of the box's front face: (x, y - depth/2, z)."""
    b = B(sc, i)
    x, y, z = b.position
    return [round(x, 3), round(y - b.size[1] / 2, 3), round(z, 3)]


def dist(p: Point, q: Point) -> float:
    return math.dist(p, q)


def nearest(sc: Scene, point: Point, among: Sequence[int]) -> tuple[int, float]:
    """Among the given ids, the box whose centre is nearest the point (and the margin)."""
    d = sorted((dist(point, B(sc, i).position), i) for i in among)
    margin = d[1][0] - d[0][0] if len(d) > 1 else float("inf")
    return d[0][1], margin


def clearly_bigger(sc: Scene, i: int, others: Sequence[int], factor: float = 1.5) -> bool:
    return all(vol(B(sc, i)) >= factor * vol(B(sc, j)) for j in others if j != i)


def clearly_smaller(sc: Scene, i: int, others: Sequence[int], factor: float = 1.5) -> bool:
    return all(factor * vol(B(sc, i)) <= vol(B(sc, j)) for j in others if j != i)


def same_size(sc: Scene, a: int, b: int, tol: float = 0.004) -> bool:
    return all(abs(u - v) <= tol for u, v in zip(B(sc, a).size, B(sc, b).size, strict=True))


# --- case builders --------------------------------------------------------------

CASES: list[Case] = []


def _add(
    category: str,
    scene_key: str,
    utterance: str,
    expect: dict[str, Any],
    *,
    point: Point | None = None,
    history: History | None = None,
) -> None:
    seed, n = map(int, scene_key.split(":"))
    sc = S(seed, n)
    case: Case = {
        "category": category,
        "scene": sc.to_dict(),
        "utterance": utterance,
        "point": point,
    }
    if history:
        case["history"] = [{"utterance": u, "point": p} for u, p in history]
    case["expect"] = expect
    case["_scene_key"] = scene_key  # stripped before writing
    CASES.append(case)


def target(
    category: str,
    key: str,
    utt: str,
    tid: int,
    *,
    intent: str = "extract",
    point: Point | None = None,
    history: History | None = None,
) -> None:
    _add(
        category,
        key,
        utt,
        {"intent": intent, "target": tid, "clarify": False, "ask_to_point": False},
        point=point,
        history=history,
    )


def clarify(
    category: str,
    key: str,
    utt: str,
    *,
    intent: str = "extract",
    point: Point | None = None,
    history: History | None = None,
) -> None:
    _add(
        category,
        key,
        utt,
        {"intent": intent, "target": None, "clarify": True, "ask_to_point": False},
        point=point,
        history=history,
    )


def ask_point(
    category: str, key: str, utt: str, *, intent: str = "extract", history: History | None = None
) -> None:
    _add(
        category,
        key,
        utt,
        {"intent": intent, "target": None, "clarify": False, "ask_to_point": True},
        point=None,
        history=history,
    )


def plain(category: str, key: str, utt: str, intent: str, history: History | None = None) -> None:
    assert intent not in BOX_INTENTS
    _add(
        category,
        key,
        utt,
        {"intent": intent, "target": None, "clarify": False, "ask_to_point": False},
        point=None,
        history=history,
    )


# =============================================================================
# Scene facts shared by many cases (asserted once, here)
# =============================================================================

# 1313:4 -- three columns: [1 small gray] [2 white, 4 gray on 2] [3 brown labelled]
s = S(1313, 4)
assert columns(s) == [[1], [2, 4], [3]] and min(col_gaps(s)) > 0.015
assert rests_on(s, 4, 2) and on_top_of(s, 2) == [4] and under(s, 4) == [2]
assert colour(s, "white") == [2] and colour(s, "gray") == [1, 4] and colour(s, "brown") == [3]
assert labelled(s) == [3]
assert clearly_smaller(s, 1, ids(s), factor=2.0)  # 6 L vs 15 L
assert same_size(s, 2, 3) and same_size(s, 2, 4)  # the three big ones are identical
assert on_floor(s) == [1, 2, 3] and highest(s) == 4

# 1616:8 -- [1 gray lab, 5 blue, 6 brown, 7 brown, 8 yellow] [2 brown lab] [3 green lab long, 4 red on 3]
s = S(1616, 8)
assert columns(s) == [[1, 5, 6, 7, 8], [2], [3, 4]] and min(col_gaps(s)) > 0.008
assert [under(s, i) for i in (5, 6, 7, 8)] == [[1], [5], [6], [7]] and under(s, 4) == [3]
assert colour(s, "red") == [4] and colour(s, "yellow") == [8] and colour(s, "blue") == [5]
assert colour(s, "green") == [3] and colour(s, "gray") == [1] and colour(s, "brown") == [2, 6, 7]
assert labelled(s) == [1, 2, 3]
assert highest(s) == 8 and clearly_bigger(s, 3, ids(s), factor=1.7)
assert all(same_size(s, a, b, 0.004) for a in (2, 6, 7, 8) for b in (2, 6, 7, 8))

# 1414:8 -- [1 brown, 4 white lab, 6 brown, 7 brown, 8 brown lab] [2 brown lab, 5 brown lab] [3 blue]
s = S(1414, 8)
assert columns(s) == [[1, 4, 6, 7, 8], [2, 5], [3]] and min(col_gaps(s)) > 0.015
assert under(s, 4) == [1] and under(s, 6) == [4] and under(s, 5) == [2]
assert colour(s, "white") == [4] and colour(s, "blue") == [3]
assert highest(s) == 8 and clearly_smaller(s, 5, ids(s), factor=1.8)

# 1818:11 -- [1 green, 4 brown, 7 brown lab, 9 white lab] [2 white, 5 red, 8 brown]
#            [3 white long, 6 brown long, 10 brown long, 11 brown lab]
s = S(1818, 11)
assert columns(s) == [[1, 4, 7, 9], [2, 5, 8], [3, 6, 10, 11]] and min(col_gaps(s)) > 0.005
assert [under(s, i) for i in (4, 7, 9)] == [[1], [4], [7]]
assert [under(s, i) for i in (5, 8)] == [[2], [5]] and [under(s, i) for i in (6, 10, 11)] == [
    [3],
    [6],
    [10],
]
assert colour(s, "red") == [5] and colour(s, "green") == [1] and colour(s, "white") == [2, 3, 9]
assert labelled(s) == [7, 9, 11]
SMALL_1818_11 = [1, 2, 4, 5, 7, 8, 9]
BIG_1818_11 = [3, 6, 10, 11]
assert all(vol(B(s, b)) > 3.5 * vol(B(s, m)) for b in BIG_1818_11 for m in SMALL_1818_11)

# 1515:12 -- [1 brown, 5 gray] [2 brown lab, 8 yellow] [3 red long, 7 blue, 10 gray lab, 11 yellow lab,
#            12 gray lab] [4 black, 6 red, 9 blue]
s = S(1515, 12)
assert columns(s) == [[1, 5], [2, 8], [3, 7, 10, 11, 12], [4, 6, 9]] and min(col_gaps(s)) > 0.006
assert [under(s, i) for i in (7, 10, 11, 12)] == [[3], [7], [10], [11]]
assert [under(s, i) for i in (6, 9)] == [[4], [6]] and under(s, 8) == [2] and under(s, 5) == [1]
assert colour(s, "blue") == [7, 9] and colour(s, "red") == [3, 6] and colour(s, "yellow") == [8, 11]
assert colour(s, "black") == [4] and labelled(s) == [2, 10, 11, 12]
assert highest(s) == 12

# 1717:4 -- [1 gray, 4 white on 1] [2 red] [3 green lab]
s = S(1717, 4)
assert columns(s) == [[1, 4], [2], [3]] and min(col_gaps(s)) > 0.007
assert under(s, 4) == [1] and labelled(s) == [3]
assert colour(s, "red") == [2] and colour(s, "green") == [3] and colour(s, "white") == [4]
assert clearly_bigger(s, 3, ids(s), factor=1.8) and same_size(s, 1, 4)

# 1717:12 -- three columns, the left one a messy chained stack
s = S(1717, 12)
assert columns(s) == [[1, 2, 5, 7, 10, 11, 12], [3, 6], [4, 8, 9]]
assert colour(s, "gray") == [4] and colour(s, "blue") == [10] and colour(s, "white") == [8, 11]
assert under(s, 10) == [7] and under(s, 11) == [10] and under(s, 8) == [4] and under(s, 9) == [8]

# 1616:7 -- [1 gray long, 3 gray on 1, 4 black on 1, 5 green on 4, 6 brown long on 5, 7 brown on 6] [2 red]
s = S(1616, 7)
assert columns(s) == [[1, 3, 4, 5, 6, 7], [2]] and col_gaps(s)[0] > 0.02
assert under(s, 5) == [4] and on_top_of(s, 4) == [5] and under(s, 7) == [6]
assert colour(s, "red") == [2] and colour(s, "black") == [4]

# 1818:5 -- [1 white, 3 white, 4 white lab, 5 brown] [2 green lab]
s = S(1818, 5)
assert columns(s) == [[1, 3, 4, 5], [2]]
assert [under(s, i) for i in (3, 4, 5)] == [[1], [3], [4]]
assert colour(s, "white") == [1, 3, 4] and colour(s, "green") == [2] and colour(s, "brown") == [5]
assert labelled(s) == [2, 4] and highest(s) == 5

# 1515:6 -- [1 black, 4 black on 1] [2 brown lab, 3 black lab, 5 brown long, 6 blue]
s = S(1515, 6)
assert columns(s) == [[1, 4], [2, 3, 5, 6]] and col_gaps(s)[0] > 0.005
assert colour(s, "black") == [1, 3, 4] and colour(s, "blue") == [6] and labelled(s) == [2, 3]
assert under(s, 4) == [1] and under(s, 3) == [2]

# 1616:12
s = S(1616, 12)
assert colour(s, "black") == [9] and colour(s, "white") == [10] and colour(s, "yellow") == [12]
assert colour(s, "red") == [8] and colour(s, "green") == [2, 7, 11]
assert under(s, 10) == [9] and on_top_of(s, 9) == [10] and highest(s) == 12

# 1313:14
s = S(1313, 14)
assert colour(s, "gray") == [8] and colour(s, "white") == [3, 4, 9, 13] and highest(s) == 14
assert under(s, 8) == [4] and on_top_of(s, 8) == []
assert clearly_bigger(s, 4, colour(s, "white"), factor=2.0)

# 1818:8 -- [1, 4, 6, 8] [2, 5, 7] [3 white long]
s = S(1818, 8)
assert columns(s) == [[1, 4, 6, 8], [2, 5, 7], [3]] and min(col_gaps(s)) > 0.005
assert clearly_bigger(s, 3, ids(s), factor=3.0)

# 1818:14 -- rightmost column is the single yellow 5
s = S(1818, 14)
assert columns(s)[-1] == [5] and col_gaps(s)[-1] > 0.02
assert colour(s, "yellow") == [5, 7] and colour(s, "red") == [4] and colour(s, "black") == [14]

# 1616:6 -- all brown, only 6 labelled
s = S(1616, 6)
assert colour(s, "brown") == ids(s) and labelled(s) == [6]

# 1414:6 -- yellow long 1, greens 2 3 4, brown 5, white 6; only 4 labelled
s = S(1414, 6)
assert labelled(s) == [4] and colour(s, "green") == [2, 3, 4]


# =============================================================================
# number
# =============================================================================
# Box ids exist in the scene; nothing else to resolve.
target("number", "1313:4", "box 3", 3)
target("number", "1818:11", "Could you take number eleven, please?", 11)
target("number", "1616:8", "grab box #5", 5)
target("number", "1515:12", "Box twelve next.", 12)
target("number", "1414:8", "you take box number 6", 6)  # non-native phrasing
target("number", "1313:14", "number fourteen", 14)
target("number", "1616:12", "hold box nine", 9, intent="stabilise")
target("number", "1515:6", "steady number 4 for me, would you", 4, intent="stabilise")
for key, tid in [
    ("1313:4", 3),
    ("1818:11", 11),
    ("1616:8", 5),
    ("1515:12", 12),
    ("1414:8", 6),
    ("1313:14", 14),
    ("1616:12", 9),
    ("1515:6", 4),
]:
    assert tid in S(*map(int, key.split(":"))).ids()

# =============================================================================
# position
# =============================================================================
# 1414:8 rightmost: column [3] is a single box, far right.
target("position", "1414:8", "the rightmost one", 3)
# 1414:8 leftmost: the left column holds five boxes (1,4,6,7,8) -> ask which.
clarify("position", "1414:8", "leftmost box")
# 1616:8 highest: 8 tops out at 0.85 m, nothing else above 0.70 m.
s = S(1616, 8)
assert B(s, 8).top_z > max(B(s, i).top_z for i in ids(s) if i != 8) + 0.1
target("position", "1616:8", "the highest box", 8)
# 1818:11 bottom left: leftmost column, bottom box 1.
s = S(1818, 11)
assert lowest_set(s, [1, 4, 7, 9]) == [1]
target("position", "1818:11", "bottom left", 1)
# 1818:11 top left: leftmost column, top box 9 (9 is the top of that stack).
assert highest(s, [1, 4, 7, 9]) == 9
target("position", "1818:11", "the top left one", 9)
# 1313:4 "middle ... bottom": bottom row is 1,2,3 left to right; middle is 2.
s = S(1313, 4)
assert sorted(on_floor(s), key=lambda i: B(s, i).position[0]) == [1, 2, 3]
target("position", "1313:4", "the one in the middle at the bottom", 2)
# 1313:4 lowest: 1, 2 and 3 all stand on the board -> ask.
clarify("position", "1313:4", "the lowest one")
# 1717:4 the top one: 4 is the only box standing on another box (top 0.30 vs 0.20).
s = S(1717, 4)
assert highest(s) == 4 and B(s, 4).top_z > max(B(s, i).top_z for i in (1, 2, 3)) + 0.05
target("position", "1717:4", "the top one", 4)

# =============================================================================
# ordinal
# =============================================================================
# 1313:4 columns [1] [2,4] [3].
clarify("ordinal", "1313:4", "second from the left")  # column holds 2 and 4
target("ordinal", "1313:4", "third from the left", 3)
# 1616:8 columns [1,5,6,7,8] [2] [3,4].
target("ordinal", "1616:8", "the second box from the left", 2)
clarify("ordinal", "1616:8", "third one from the left")  # 3 and 4
# 1414:8 columns [1,4,6,7,8] [2,5] [3].
target("ordinal", "1414:8", "3rd from left", 3)
clarify("ordinal", "1414:8", "the second one from the right")  # 2 and 5
# 1717:4 columns [1,4] [2] [3]; from the right: [3], [2].
target("ordinal", "1717:4", "second from the right", 2)
# 1818:14 last column is [5].
target("ordinal", "1818:14", "first from the right", 5)
# 1818:11 second from the right: [2,5,8] -> ask.
clarify("ordinal", "1818:11", "second from the right")

# =============================================================================
# size
# =============================================================================
target("size", "1313:4", "the small one", 1)  # 6 L vs three 15 L boxes
clarify("size", "1313:4", "the biggest")  # 2, 3, 4 are identical
target("size", "1616:8", "the biggest box", 3)  # 14.5 L long box vs <= 8 L
clarify("size", "1616:8", "the smallest one")  # 2, 6, 7, 8 identical 5.9 L
target("size", "1414:8", "the little one", 5)  # 8 L cube vs >= 15 L
target("size", "1717:4", "the large box", 3)  # 15.2 L vs 8 / 6.1 L
clarify("size", "1717:4", "smallest")  # 1 and 4 identical
clarify("size", "1818:11", "the big one")  # 3, 6, 10, 11 all big
target("size", "1818:8", "the big one", 3)  # 14.5 L vs seven 3.6 L boxes

# =============================================================================
# colour
# =============================================================================
target("colour", "1616:8", "the red one", 4)
target("colour", "1616:8", "yellow", 8)
clarify("colour", "1616:8", "the brown box")  # 2, 6, 7
target("colour", "1818:11", "the green box", 1)
clarify("colour", "1818:11", "white one")  # 2, 3, 9
target("colour", "1515:12", "the black one", 4)
clarify("colour", "1515:12", "blue please")  # 7, 9
target("colour", "1717:12", "the grey one", 4)  # British spelling
target("colour", "1313:14", "the gray box", 8)
clarify("colour", "1717:12", "hold the white one", intent="stabilise")  # 8 and 11

# =============================================================================
# label
# =============================================================================
target("label", "1313:4", "the one with the label", 3)
target("label", "1717:4", "the labelled box", 3)
target("label", "1616:6", "the one with the sticker", 6)  # all six boxes are brown
target("label", "1414:6", "the labeled one", 4)  # American spelling
clarify("label", "1818:5", "the labelled one")  # 2 and 4
clarify("label", "1818:11", "the one with a sticker on it")  # 7, 9, 11
clarify("label", "1515:12", "get the one with the label")  # 2, 10, 11, 12

# =============================================================================
# relation
# =============================================================================
target("relation", "1313:4", "the one on top of the white box", 4)  # 4 rests on 2
target("relation", "1313:4", "the box under box 4", 2)
target("relation", "1616:8", "the box on top of the green one", 4)  # 4 rests on 3
target("relation", "1616:8", "the one under the yellow box", 7)  # 8 rests on 7
target("relation", "1818:11", "the one on top of the red box", 8)  # 8 rests on 5
target("relation", "1616:12", "the box sitting on the black one", 10)  # 10 rests on 9
target("relation", "1717:12", "the one below the blue box", 7)  # 10 rests on 7
# 1717:4: only box 3 lies to the right of red 2 (x from 0.401; 2 ends at 0.393).
s = S(1717, 4)
right_of_2 = [i for i in ids(s) if B(s, i).extent_x()[0] >= B(s, 2).extent_x()[1]]
assert right_of_2 == [3]
target("relation", "1717:4", "the one to the right of the red one", 3)
# 1313:4: next to the labelled box 3 = 2 (same level, 2.2 cm gap); 4 sits higher
# (bottom 0.20 = top of 3) and 1 is far left.
s = S(1313, 4)
assert z_overlap(B(s, 2), B(s, 3)) > 0.15 and z_overlap(B(s, 4), B(s, 3)) <= 0.001
assert B(s, 3).extent_x()[0] - B(s, 2).extent_x()[1] < 0.03
target("relation", "1313:4", "the box next to the labelled one", 2)
# 1414:6: next to box 3 (rightmost, floor) is 2 (same level, 1.1 cm gap); 6 is
# above 3's top (0.40 vs 0.20), 5 likewise.
s = S(1414, 6)
assert z_overlap(B(s, 2), B(s, 3)) > 0.15 and B(s, 3).extent_x()[0] - B(s, 2).extent_x()[1] < 0.02
assert all(
    z_overlap(B(s, i), B(s, 3)) <= 0.001
    for i in (1, 4, 5, 6)
    if x_overlap(B(s, i), B(s, 3)) > -0.05
)
target("relation", "1414:6", "next to box 3", 2)

# =============================================================================
# deictic
# =============================================================================
ask_point("deictic", "1313:4", "this one")
target("deictic", "1313:4", "this one", 3, point=face_point(S(1313, 4), 3))
target("deictic", "1616:8", "that one", 4, point=face_point(S(1616, 8), 4))
# Pointing at brown 6 but asking for "that blue one": the only blue box, 5, is
# directly below the pointed box.
s = S(1616, 8)
p = face_point(s, 6)
assert nearest(s, p, colour(s, "blue"))[0] == 5
target("deictic", "1616:8", "that blue one", 5, point=p)
# Pointing at red 5, "this white one": whites 2, 3, 9; 2 is right below 5.
s = S(1818, 11)
p = face_point(s, 5)
n_id, margin = nearest(s, p, colour(s, "white"))
assert n_id == 2 and margin > 0.1
target("deictic", "1818:11", "this white one", 2, point=p)
# Pointing at blue 9, "this red one": reds 3 (far, bottom middle) and 6 (just below 9).
s = S(1515, 12)
p = face_point(s, 9)
n_id, margin = nearest(s, p, colour(s, "red"))
assert n_id == 6 and margin > 0.15
target("deictic", "1515:12", "this red one", 6, point=p)
target(
    "deictic", "1515:12", "hold this one", 9, intent="stabilise", point=face_point(S(1515, 12), 9)
)
ask_point("deictic", "1414:8", "take that box there")
ask_point("deictic", "1818:14", "that one, please")
ask_point("deictic", "1616:12", "steady this", intent="stabilise")

# =============================================================================
# combined
# =============================================================================
# 1818:11: brown boxes in the right column are 6, 10, 11; 11 is its top.
s = S(1818, 11)
assert [i for i in colour(s, "brown") if i in columns(s)[2]] == [6, 10, 11] and highest(
    s, [6, 10, 11]
) == 11
target("combined", "1818:11", "brown, top of the right stack", 11)
# 1515:12 yellows 8 (6 L) and 11 (17.8 L).
s = S(1515, 12)
assert clearly_smaller(s, 8, [8, 11], factor=2.5) and clearly_bigger(s, 3, [3, 6], factor=3.0)
target("combined", "1515:12", "the small yellow one", 8)
# 1515:12 reds 3 (13.8 L) and 6 (3.5 L).
target("combined", "1515:12", "the big red box", 3)
# 1515:12 blues 7 (x 0.39-0.69) and 9 (x 0.76-0.94).
assert B(s, 9).extent_x()[0] > B(s, 7).extent_x()[1]
target("combined", "1515:12", "blue, right side", 9)
# 1313:14 whites 3, 9, 13 (<= 6.3 L) and 4 (15.3 L).
target("combined", "1313:14", "the big white one", 4)
# 1818:5 whites 1, 3, 4; labelled 2, 4.
target("combined", "1818:5", "the white one with the label", 4)
# 1515:6 blacks 1, 3, 4; labelled 2, 3.
target("combined", "1515:6", "the black one with a sticker", 3)
# 1414:6 greens 2 (x .54-.74), 3 (x .75-.95), 4 (x .02-.22): furthest right is 3.
s = S(1414, 6)
assert max(colour(s, "green"), key=lambda i: B(s, i).position[0]) == 3
assert B(s, 3).position[0] - B(s, 2).position[0] > 0.15
target("combined", "1414:6", "the green one furthest to the right", 3)
# 1616:12 greens 2 (x .28-.53), 7 (x .71-.96), 11 (x .21-.61): right one is 7.
s = S(1616, 12)
assert B(s, 7).extent_x()[0] > max(B(s, i).extent_x()[1] for i in (2, 11))
target("combined", "1616:12", "the green one on the right", 7)

# =============================================================================
# followup (history: earlier turns, oldest first; the robot asked which box)
# =============================================================================
# 1313:4 "gray" -> {1, 4}; "the big one" -> 4 (15 L vs 6 L).
target("followup", "1313:4", "the big one", 4, history=[("take the gray one", None)])
# 1515:12 "blue" -> {7, 9}; "the left one" -> 7 (on the whole shelf "left" would be column [1, 5]).
target("followup", "1515:12", "the left one", 7, history=[("blue one please", None)])
# 1515:12 "yellow" -> {8, 11}; "the top one" -> 11 (top 0.84 vs 0.32; the shelf's top box is 12).
s = S(1515, 12)
assert highest(s, [8, 11]) == 11
target("followup", "1515:12", "the top one", 11, history=[("the yellow box", None)])
# 1616:8 "brown" -> {2, 6, 7}; "the top one" -> 7 (the shelf's top box is yellow 8).
s = S(1616, 8)
assert highest(s, [2, 6, 7]) == 7
target(
    "followup",
    "1616:8",
    "the top one",
    7,
    history=[("what are you doing?", None), ("get the brown one", None)],
)
# 1616:8 "brown" -> {2, 6, 7}; "the one on the right" -> 2 (only brown outside column 1).
assert [i for i in (2, 6, 7) if i not in columns(s)[0]] == [2]
target("followup", "1616:8", "the one on the right", 2, history=[("brown", None)])
# 1414:8 "second from the right" -> {2, 5}; "the bottom one" -> 2 (5 rests on 2).
target("followup", "1414:8", "the bottom one", 2, history=[("the second one from the right", None)])
# 1818:11 "white" -> {2, 3, 9}; "box 9" -> 9.
target("followup", "1818:11", "box 9", 9, history=[("the white one", None)])
# 1818:11 "third from the left" -> {3, 6, 10, 11}; "the top one" -> 11.
target("followup", "1818:11", "the top one", 11, history=[("third from the left", None)])
# 1717:4 "leftmost" -> {1, 4}; "the white one" -> 4.
target("followup", "1717:4", "the white one", 4, history=[("take the leftmost box", None)])
# 1515:6 "black" -> {1, 3, 4}; "the one on the right" -> 3 (column 2; 1 and 4 are column 1).
s = S(1515, 6)
assert [i for i in (1, 3, 4) if i in columns(s)[1]] == [3]
target("followup", "1515:6", "the one on the right", 3, history=[("the black one", None)])
# 1717:12 "hold the white one" -> {8, 11}; "the one on the right" -> 8, still a hold.
s = S(1717, 12)
assert B(s, 8).extent_x()[0] > B(s, 11).extent_x()[1]
target(
    "followup",
    "1717:12",
    "the one on the right",
    8,
    intent="stabilise",
    history=[("hold the white one", None)],
)
# 1818:5 "white" -> {1, 3, 4}; "top one" -> 4 (the shelf's top box is brown 5).
s = S(1818, 5)
assert highest(s, [1, 3, 4]) == 4 and highest(s) == 5
target("followup", "1818:5", "top one", 4, history=[("white", None)])
# 1313:4 deictic without a point, then the same words with a pointing gesture at box 1.
target(
    "followup",
    "1313:4",
    "this one",
    1,
    point=face_point(S(1313, 4), 1),
    history=[("take this one", None)],
)

# =============================================================================
# robustness (typos, case, fillers, synonyms, hesitations, non-native phrasing)
# =============================================================================
target("robustness", "1616:8", "teh red one", 4)
target("robustness", "1313:4", "TAKE BOX THREE", 3)
target("robustness", "1818:11", "could you please, um, grab the green parcel", 1)
target("robustness", "1616:8", "pls get the yelow carton", 8)
target("robustness", "1717:4", "uh, the, um, second one from the right", 2)
target("robustness", "1616:6", "the one wiht the tag pls", 6)
target("robustness", "1515:12", "you take box what is black", 4)
target("robustness", "1313:4", "Sorry, could you take the one with the label, please?", 3)
target(
    "robustness",
    "1616:7",
    "Would you mind steadying the package on top of the black one?",
    5,
    intent="stabilise",
)
plain("robustness", "1616:8", "STOP!!!", "stop")
plain("robustness", "1818:11", "wat r u doing", "status")
plain("robustness", "1515:12", "ok u can carry on now", "resume")
plain("robustness", "1313:4", "um, sorry, what should I do now?", "status")

# =============================================================================
# intent (non-box intents; and the whole-shelf clear)
# =============================================================================
plain("intent", "1616:8", "Stop!", "stop")
plain("intent", "1818:11", "wait, stop", "stop")
plain("intent", "1414:8", "halt", "stop")
plain("intent", "1313:4", "freeze", "stop")
plain("intent", "1616:8", "carry on", "resume", history=[("stop", None)])
plain("intent", "1515:12", "you can continue now", "resume")
plain("intent", "1717:4", "resume", "resume")
plain("intent", "1818:5", "cancel that", "cancel")
plain("intent", "1313:14", "forget it", "cancel")
plain("intent", "1616:12", "abort the task", "cancel")
plain("intent", "1414:8", "What are you doing?", "status")
plain("intent", "1515:12", "why that order?", "status")
plain("intent", "1818:11", "What should I do?", "status")
plain("intent", "1717:12", "why are you taking that one first", "status")
plain("intent", "1313:4", "yes", "yes")
plain("intent", "1616:8", "yeah", "yes")
plain("intent", "1515:6", "correct", "yes")
plain("intent", "1818:5", "no", "no")
plain("intent", "1414:6", "nope", "no")
plain("intent", "1616:7", "help", "help")
plain("intent", "1818:8", "what can I say to you?", "help")
plain("intent", "1313:14", "clear the whole shelf", "clear")
plain("intent", "1515:12", "just take everything off the shelf", "clear")
plain("intent", "1616:12", "empty the shelf please", "clear")
plain("intent", "1818:11", "nice weather today, isn't it", "unknown")
plain(
    "intent", "1616:8", "Nimm bitte die rote Kiste", "unknown"
)  # German: take the red box, please
plain("intent", "1515:12", "¿Puedes coger la caja azul?", "unknown")  # Spanish: take the blue box
plain("intent", "1414:8", "asdfgh jkl", "unknown")
plain("intent", "1717:4", "did you watch the match last night", "unknown")


# =============================================================================
# validation and output
# =============================================================================


def validate(case: Case) -> None:
    assert case["category"] in CATEGORIES, case
    e = case["expect"]
    assert set(e) == {"intent", "target", "clarify", "ask_to_point"}, e
    assert e["intent"] in ALL_INTENTS, e
    assert isinstance(e["clarify"], bool) and isinstance(e["ask_to_point"], bool)
    scene_ids = {b["id"] for b in case["scene"]["boxes"]}
    if e["intent"] not in BOX_INTENTS:
        assert e["target"] is None and not e["clarify"] and not e["ask_to_point"], case["utterance"]
    elif e["target"] is not None:
        assert e["target"] in scene_ids, case["utterance"]
        assert not e["clarify"] and not e["ask_to_point"]
    else:
        assert e["clarify"] != e["ask_to_point"], case["utterance"]  # exactly one
    if e["ask_to_point"]:
        assert case["point"] is None
    p = case["point"]
    assert p is None or (len(p) == 3 and all(isinstance(v, (int, float)) for v in p))
    for h in case.get("history", []):
        assert set(h) == {"utterance", "point"} and isinstance(h["utterance"], str)
    # scene round-trips through the format's own validator
    Scene.from_dict(case["scene"])


def main() -> None:
    seen: set[tuple[str, str, str, str]] = set()
    with OUT.open("w", encoding="utf-8") as f:
        for c in CASES:
            validate(c)
            sig = (
                c["_scene_key"],
                c["utterance"],
                json.dumps(c.get("history")),
                json.dumps(c["point"]),
            )
            assert sig not in seen, f"duplicate case {sig}"
            seen.add(sig)
            out = {k: v for k, v in c.items() if not k.startswith("_")}
            f.write(json.dumps(out, ensure_ascii=False) + "\n")
    # re-read and check it is valid JSON lines
    lines = OUT.read_text(encoding="utf-8").splitlines()
    assert len(lines) == len(CASES)
    for line in lines:
        json.loads(line)
    from collections import Counter

    cats = Counter(c["category"] for c in CASES)
    nonbox = sum(c["expect"]["intent"] not in BOX_INTENTS for c in CASES)
    kinds = Counter(
        "target"
        if c["expect"]["target"] is not None
        else "clarify"
        if c["expect"]["clarify"]
        else "ask_to_point"
        if c["expect"]["ask_to_point"]
        else "none"
        for c in CASES
    )
    print(
        f"wrote {OUT}: {len(CASES)} cases, {nonbox} non-box intents ({100 * nonbox / len(CASES):.0f} %)"
    )
    print("per category:", dict(sorted(cats.items())))
    print("expectation kinds:", dict(kinds))
    print("intents:", dict(Counter(c["expect"]["intent"] for c in CASES)))
    print("scenes used:", sorted({c["_scene_key"] for c in CASES}))


if __name__ == "__main__":
    main()
