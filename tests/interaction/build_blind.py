"""Writes interaction/data/grounding_blind.jsonl: a held-out set written blind (session 7).

A helper wrote it from the issue's wording and the scene geometry only, without
reading interaction/ (code, data or docs) and without running the resolver; every
expectation below comes from the geometry (printed in the comments) and from what
a person looking at the shelf would say. First run: 130/135. Four general fixes
followed (docs/interaction.md), so it is no longer blind. Run
``python -m tests.interaction.build_blind``.

Conventions used for the expectations
-------------------------------------
* Columns = groups of boxes whose x extents overlap, chained; counted from the
  named side.  Ordinals are only used in scenes whose columns are also obvious
  stacks to the eye (S1, S4, S5, S7).
* "on top of X" = the box resting directly on X; "under X" = the box X rests on.
* A pointed point is the centre of the box's front face:
  [centre x, position y - depth/2, centre z]  (or an explicit point in a gap).
* Non-box intents: target null, clarify false, ask_to_point false.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import Any

from interaction.types import TARGETED_INTENTS, Intent
from sim.generator import generate_scene

OUT = Path(__file__).resolve().parents[2] / "interaction" / "data" / "grounding_blind.jsonl"
CATEGORIES = (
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
    "robustness",
)
INTENTS = frozenset(i.value for i in Intent)
BOX_INTENTS = frozenset(i.value for i in TARGETED_INTENTS)

# ---------------------------------------------------------------------------
# Scenes.  Geometry (x extent, z extent, centre, front y, size, volume, colour,
# label) as printed by the generator; columns are listed left to right, boxes
# bottom to top.
# ---------------------------------------------------------------------------
SCENE_SPECS = {
    # S1 = seed 303, 6 boxes: three columns
    #  column 1:
    #    id 1 x[0.012,0.169] z[0.000,0.160] c(0.091,0.080) 0.157x0.238x0.160  6.0L brown
    #    id 4 x[0.014,0.174] z[0.160,0.320] c(0.094,0.240) 0.160x0.237x0.160  6.1L brown
    #  column 2:
    #    id 2 x[0.180,0.341] z[0.000,0.160] c(0.261,0.080) 0.160x0.237x0.160  6.1L black  LABEL
    #  column 3:
    #    id 3 x[0.370,0.870] z[0.000,0.170] c(0.620,0.085) 0.500x0.170x0.170 14.5L yellow LABEL
    #    id 5 x[0.490,0.756] z[0.170,0.320] c(0.623,0.245) 0.250x0.215x0.150  8.1L brown
    #    id 6 x[0.492,0.742] z[0.320,0.470] c(0.617,0.395) 0.250x0.215x0.150  8.1L brown
    "S1": (303, 6),
    # S2 = seed 404, 10 boxes: columns by chaining {1,2,7,9,10} | {3,8} | {4,5,6}
    # (box 9 overhangs box 1 by 3 cm, so the left "column" is really two stacks:
    #  no ordinals in this scene)
    #  column 1:
    #    id 1 x[0.026,0.182] z[0.000,0.160] c(0.104,0.080) 0.156x0.236x0.160  5.9L white
    #    id 2 x[0.193,0.349] z[0.000,0.160] c(0.271,0.080) 0.156x0.236x0.160  5.9L brown LABEL
    #    id 7 x[0.196,0.345] z[0.160,0.310] c(0.271,0.235) 0.149x0.258x0.150  5.8L white
    #    id 9 x[0.148,0.393] z[0.310,0.460] c(0.271,0.385) 0.245x0.215x0.150  7.9L black
    #    id10 x[0.178,0.363] z[0.460,0.580] c(0.271,0.520) 0.176x0.273x0.120  5.8L brown
    #  column 2:
    #    id 3 x[0.421,0.585] z[0.000,0.160] c(0.503,0.080) 0.164x0.238x0.160  6.2L brown
    #    id 8 x[0.424,0.583] z[0.160,0.320] c(0.503,0.240) 0.159x0.244x0.160  6.2L gray
    #  column 3:
    #    id 4 x[0.593,0.990] z[0.000,0.140] c(0.791,0.070) 0.398x0.246x0.140 13.7L black LABEL
    #    id 5 x[0.595,0.727] z[0.140,0.250] c(0.661,0.195) 0.132x0.247x0.110  3.6L white LABEL
    #    id 6 x[0.753,0.953] z[0.140,0.340] c(0.853,0.240) 0.200x0.200x0.200  8.0L gray
    "S2": (404, 10),
    # S3 = seed 505, 8 boxes: two columns
    #  column 1:
    #    id 1 x[0.027,0.331] z[0.000,0.200] c(0.179,0.100) 0.303x0.252x0.200 15.3L brown
    #    id 3 x[0.027,0.331] z[0.200,0.400] c(0.179,0.300) 0.303x0.252x0.200 15.3L yellow LABEL
    #    id 6 x[0.113,0.245] z[0.400,0.510] c(0.179,0.455) 0.132x0.251x0.110  3.6L green  LABEL
    #  column 2:
    #    id 2 x[0.360,0.665] z[0.000,0.200] c(0.512,0.100) 0.305x0.250x0.200 15.2L red
    #    id 4 x[0.355,0.855] z[0.200,0.370] c(0.605,0.285) 0.500x0.170x0.170 14.5L brown
    #    id 5 x[0.349,0.849] z[0.370,0.540] c(0.599,0.455) 0.500x0.170x0.170 14.5L gray
    #    id 7 x[0.355,0.855] z[0.540,0.710] c(0.605,0.625) 0.500x0.170x0.170 14.5L black
    #    id 8 x[0.337,0.736] z[0.710,0.850] c(0.536,0.780) 0.399x0.249x0.140 13.9L brown
    "S3": (505, 8),
    # S4 = seed 606, 5 boxes: three columns, every colour different
    #  column 1:
    #    id 1 x[0.014,0.361] z[0.000,0.220] c(0.187,0.110) 0.347x0.283x0.220 21.6L blue
    #    id 4 x[0.096,0.276] z[0.220,0.340] c(0.186,0.280) 0.180x0.274x0.120  5.9L green
    #  column 2:
    #    id 2 x[0.374,0.554] z[0.000,0.120] c(0.464,0.060) 0.180x0.274x0.120  5.9L white
    #  column 3:
    #    id 3 x[0.572,0.925] z[0.000,0.220] c(0.749,0.110) 0.353x0.276x0.220 21.4L black LABEL
    #    id 5 x[0.584,0.937] z[0.220,0.440] c(0.760,0.330) 0.353x0.276x0.220 21.4L red
    "S4": (606, 5),
    # S5 = seed 606, 10 boxes: four columns (gaps 8-19 mm, clear stacks)
    #  column 1:
    #    id 1 x[0.014,0.191] z[0.000,0.120] c(0.102,0.060) 0.177x0.273x0.120  5.8L white
    #    id 5 x[0.036,0.196] z[0.120,0.280] c(0.116,0.200) 0.160x0.242x0.160  6.2L white
    #  column 2:
    #    id 2 x[0.215,0.615] z[0.000,0.140] c(0.415,0.070) 0.400x0.254x0.140 14.2L blue
    #    id 7 x[0.204,0.604] z[0.140,0.280] c(0.404,0.210) 0.400x0.254x0.140 14.2L gray
    #    id 8 x[0.318,0.501] z[0.280,0.400] c(0.410,0.340) 0.183x0.266x0.120  5.8L blue
    #    id 9 x[0.299,0.529] z[0.400,0.650] c(0.414,0.525) 0.230x0.310x0.250 17.8L brown LABEL
    #    id10 x[0.292,0.522] z[0.650,0.900] c(0.407,0.775) 0.230x0.310x0.250 17.8L brown LABEL
    #  column 3:
    #    id 3 x[0.634,0.817] z[0.000,0.120] c(0.725,0.060) 0.183x0.266x0.120  5.8L red
    #    id 6 x[0.654,0.814] z[0.120,0.280] c(0.734,0.200) 0.160x0.242x0.160  6.2L gray  LABEL
    #  column 4:
    #    id 4 x[0.828,0.988] z[0.000,0.160] c(0.908,0.080) 0.160x0.242x0.160  6.2L brown
    "S5": (606, 10),
    # S6 = seed 707, 12 boxes: columns by chaining {1,2,4,5,8,10,11} | {3,6,7,9,12}
    # (box 5 overlaps box 1 by 8 mm: the left "column" is two stacks, no ordinals)
    #  column 1:
    #    id 1 x[0.024,0.182] z[0.000,0.160] c(0.103,0.080) 0.158x0.239x0.160  6.0L white LABEL
    #    id 4 x[0.013,0.141] z[0.160,0.270] c(0.077,0.215) 0.128x0.250x0.110  3.5L brown LABEL
    #    id 2 x[0.196,0.396] z[0.000,0.200] c(0.296,0.100) 0.200x0.200x0.200  8.0L brown
    #    id 5 x[0.174,0.374] z[0.200,0.400] c(0.274,0.300) 0.200x0.200x0.200  8.0L brown
    #    id 8 x[0.206,0.368] z[0.400,0.560] c(0.287,0.480) 0.162x0.237x0.160  6.1L red   LABEL
    #    id10 x[0.197,0.325] z[0.560,0.670] c(0.261,0.615) 0.128x0.250x0.110  3.5L black LABEL
    #    id11 x[0.183,0.311] z[0.670,0.780] c(0.247,0.725) 0.128x0.250x0.110  3.5L white LABEL
    #  column 2:
    #    id 3 x[0.423,0.623] z[0.000,0.200] c(0.523,0.100) 0.200x0.200x0.200  8.0L yellow LABEL
    #    id 6 x[0.436,0.598] z[0.200,0.360] c(0.517,0.280) 0.162x0.237x0.160  6.1L yellow
    #    id 7 x[0.471,0.633] z[0.360,0.520] c(0.552,0.440) 0.162x0.237x0.160  6.1L green  LABEL
    #    id 9 x[0.410,0.662] z[0.520,0.670] c(0.536,0.595) 0.252x0.220x0.150  8.3L brown
    #    id12 x[0.403,0.633] z[0.670,0.920] c(0.518,0.795) 0.230x0.310x0.250 17.8L yellow LABEL
    "S6": (707, 12),
    # S7 = seed 808, 7 boxes: three columns
    #  column 1:
    #    id 1 x[0.026,0.226] z[0.000,0.200] c(0.126,0.100) 0.200x0.200x0.200  8.0L white
    #    id 5 x[0.026,0.226] z[0.200,0.400] c(0.126,0.300) 0.200x0.200x0.200  8.0L red    LABEL
    #    id 7 x[0.011,0.260] z[0.400,0.550] c(0.136,0.475) 0.249x0.224x0.150  8.4L red    LABEL
    #  column 2:
    #    id 2 x[0.281,0.530] z[0.000,0.150] c(0.405,0.075) 0.249x0.224x0.150  8.4L yellow
    #    id 4 x[0.274,0.626] z[0.150,0.370] c(0.450,0.260) 0.352x0.275x0.220 21.3L brown
    #  column 3:
    #    id 3 x[0.652,0.882] z[0.000,0.250] c(0.767,0.125) 0.230x0.310x0.250 17.8L black  LABEL
    #    id 6 x[0.704,0.830] z[0.250,0.360] c(0.767,0.305) 0.126x0.250x0.110  3.5L yellow LABEL
    "S7": (808, 7),
    # S8 = seed 808, 11 boxes: two columns (right one has two bottom boxes bridged)
    #  column 1:
    #    id 1 x[0.014,0.261] z[0.000,0.150] c(0.137,0.075) 0.247x0.224x0.150  8.3L brown LABEL
    #    id 4 x[0.014,0.261] z[0.150,0.300] c(0.137,0.225) 0.247x0.217x0.150  8.0L brown LABEL
    #    id 6 x[0.020,0.267] z[0.300,0.450] c(0.144,0.375) 0.247x0.217x0.150  8.0L yellow
    #    id 8 x[0.011,0.263] z[0.450,0.600] c(0.137,0.525) 0.252x0.217x0.150  8.2L white
    #    id10 x[0.015,0.260] z[0.600,0.750] c(0.137,0.675) 0.245x0.220x0.150  8.1L blue
    #  column 2:
    #    id 2 x[0.288,0.535] z[0.000,0.150] c(0.412,0.075) 0.247x0.224x0.150  8.3L brown LABEL
    #    id 3 x[0.545,0.792] z[0.000,0.150] c(0.669,0.075) 0.247x0.217x0.150  8.0L green LABEL
    #    id 5 x[0.419,0.919] z[0.150,0.320] c(0.669,0.235) 0.500x0.170x0.170 14.5L brown LABEL
    #    id 7 x[0.290,0.790] z[0.320,0.490] c(0.540,0.405) 0.500x0.170x0.170 14.5L white
    #    id 9 x[0.458,0.622] z[0.490,0.650] c(0.540,0.570) 0.164x0.236x0.160  6.2L blue
    #    id11 x[0.414,0.666] z[0.650,0.800] c(0.540,0.725) 0.252x0.217x0.150  8.2L brown LABEL
    "S8": (808, 11),
}

SCENES = {name: generate_scene(seed, n) for name, (seed, n) in SCENE_SPECS.items()}

CASES: list[dict[str, Any]] = []


def face(scene_name: str, box_id: int) -> list[float]:
    """Centre of a box's front face in the shelf frame."""
    b = SCENES[scene_name].box(box_id)
    return [
        round(b.position[0], 3),
        round(b.position[1] - b.size[1] / 2, 3),
        round(b.position[2], 3),
    ]


def add(
    category: str,
    scene: str,
    utterance: str,
    intent: str,
    target: int | None = None,
    *,
    clarify: bool = False,
    ask: bool = False,
    point: int | list[float] | None = None,
) -> None:
    if isinstance(point, int):
        point = face(scene, point)
    CASES.append(
        {
            "category": category,
            "scene_name": scene,  # stripped before writing; used for checks
            "utterance": utterance,
            "point": point,
            "expect": {"intent": intent, "target": target, "clarify": clarify, "ask_to_point": ask},
        }
    )


def clar(
    category: str,
    scene: str,
    utterance: str,
    intent: str = "extract",
    point: int | list[float] | None = None,
) -> None:
    """The description fits several boxes: ask which."""
    add(category, scene, utterance, intent, None, clarify=True, point=point)


# ===========================================================================
# number
# ===========================================================================
add("number", "S1", "box 3", "extract", 3)  # S1 id 3 exists (yellow, bottom right)
add("number", "S1", "take box number 5 please", "extract", 5)  # id 5 brown on the yellow one
add("number", "S2", "number ten", "extract", 10)  # S2 has ids 1-10; word number
add("number", "S2", "remove box #8", "extract", 8)  # "#8", "remove" = take out
add("number", "S3", "pull box 2 out", "extract", 2)  # S3 id 2 red, bottom right
add("number", "S5", "Box No. 6", "extract", 6)  # "No." abbreviation
add("number", "S6", "get me box twelve", "extract", 12)  # S6 has 12 boxes
add("number", "S6", "number five", "extract", 5)  # bare number phrase
add("number", "S7", "number 5 please", "extract", 5)  # answer-like fragment
add("number", "S8", "box 1", "extract", 1)
add("number", "S8", "can I have box eleven", "extract", 11)  # S8 id 11 top of right column

# ===========================================================================
# position
# ===========================================================================
# S1: left column {1 bottom, 4 top}; top of it = 4.
add("position", "S1", "the box top left", "extract", 4)
# S1 tops: 4 0.32, 2 0.16, 6 0.47 -> highest 6.
add("position", "S1", "the highest box", "extract", 6)
# S2: rightmost column {4 bottom, 5 & 6 on it}; upper one at the right = 6 (top 0.34, cx 0.853).
add("position", "S2", "top right one", "extract", 6)
# S3: left column 1,3,6 -> top = 6 (small green).
add("position", "S3", "top left box", "extract", 6)
# S3: 1 (x 0.027) and 2 (x 0.360) both on the board; left one = 1.
add("position", "S3", "bottom left", "extract", 1)
# S3: two boxes stand on the board (1 and 2) -> which?
clar("position", "S3", "the lowest one")
# S4: three columns, the middle one holds a single box (2).
add("position", "S4", "the one in the middle", "extract", 2)
# S5: rightmost column = {4} alone (x 0.828-0.988).
add("position", "S5", "the rightmost box", "extract", 4)
# S5: leftmost column {1 bottom, 5 top}; bottom = 1.
add("position", "S5", "leftmost box at the bottom", "extract", 1)
# S6: tops: 12 at 0.92 is highest by 14 cm (next 11 at 0.78).
add("position", "S6", "the very top one", "extract", 12)
# S7: leftmost column {1,5,7} stacked -> three boxes, ask which.
clar("position", "S7", "the leftmost one")
# S7: tops: 7 0.55, 4 0.37, 6 0.36 -> 7.
add("position", "S7", "whichever one is highest up", "extract", 7)

# ===========================================================================
# ordinal  (only in scenes whose chained columns are also visible stacks)
# ===========================================================================
# S1 columns: {1,4} | {2} | {3,5,6}
add("ordinal", "S1", "second from the left", "extract", 2)  # column 2 = {2}
add("ordinal", "S1", "the 2nd box from the right", "extract", 2)  # from right: {3,5,6},{2} -> 2
add("ordinal", "S1", "third from left, the bottom one", "extract", 3)  # column 3 bottom = 3
# S4 columns: {1,4} | {2} | {3,5}
clar("ordinal", "S4", "third from the left")  # column 3 = {3,5}
add("ordinal", "S4", "third from the left, on top", "extract", 5)  # top of {3,5}
add("ordinal", "S4", "2nd from right", "extract", 2)  # no "the"; from right col 2 = {2}
# S5 columns: {1,5} | {2,7,8,9,10} | {3,6} | {4}
add("ordinal", "S5", "fourth from the left", "extract", 4)  # column 4 = {4}
clar("ordinal", "S5", "the 2nd from the right")  # from right: {4},{3,6} -> two
add("ordinal", "S5", "third from the left at the bottom", "extract", 3)  # column 3 bottom = 3
# S7 columns: {1,5,7} | {2,4} | {3,6}
clar("ordinal", "S7", "second from the left")  # column 2 = {2,4}
add("ordinal", "S7", "the first one from the right on top", "extract", 6)  # column 3 top = 6
add("ordinal", "S7", "3rd from the left bottom", "extract", 3)  # column 3 bottom = 3

# ===========================================================================
# size  (volumes in litres from the geometry above)
# ===========================================================================
add("size", "S1", "the biggest box", "extract", 3)  # 14.5 L vs 8.1 / 6 L
add("size", "S2", "the smallest one", "extract", 5)  # 3.6 L (front 0.13x0.11) vs >= 5.8 L
add("size", "S2", "the largest box", "extract", 4)  # 13.7 L vs <= 8.0 L
add("size", "S3", "the small one", "extract", 6)  # 3.6 L; all others 13.9-15.3 L
clar("size", "S3", "the biggest box")  # 15.3/15.3/15.2/14.5x3/13.9 L: no clear biggest
clar("size", "S4", "the small one")  # 2 and 4 both 5.9 L (others 21.4+ L)
clar("size", "S5", "the biggest one")  # 9, 10 both 17.8 L (2, 7 14.2 L with the same front area)
add("size", "S6", "the biggest", "extract", 12)  # 17.8 L vs <= 8.3 L
clar("size", "S6", "the smallest box")  # 4, 10, 11 all 0.128x0.25x0.11 (3.5 L)
add("size", "S7", "the little one", "extract", 6)  # 3.5 L vs >= 8.0 L
add("size", "S7", "the biggest box", "extract", 4)  # 21.3 L (front 0.35x0.22) vs 17.8 L (0.23x0.25)

# ===========================================================================
# colour
# ===========================================================================
add("colour", "S1", "the black one", "extract", 2)  # colours: brown 1,4,5,6; black 2; yellow 3
add("colour", "S1", "the yellow box", "extract", 3)
clar("colour", "S1", "the brown one")  # four brown boxes
add("colour", "S3", "get the red box", "extract", 2)  # S3: red only 2
add("colour", "S3", "the green one", "extract", 6)  # green only 6
add("colour", "S4", "blue", "extract", 1)  # S4 all colours unique; bare colour = extract
add("colour", "S6", "the green one", "extract", 7)  # S6 green only 7
clar("colour", "S6", "the yellow one")  # yellow 3, 6, 12
clar("colour", "S2", "the grey one")  # British spelling; gray 8 and 6
add("colour", "S7", "the white one", "extract", 1)  # S7 white only 1
add("colour", "S8", "the green box", "extract", 3)  # S8 green only 3

# ===========================================================================
# label
# ===========================================================================
clar("label", "S1", "the one with the sticker")  # labels: 2, 3
add(
    "label", "S1", "the labelled one on the left", "extract", 2
)  # 2 (x 0.18-0.34) left of 3 (x from 0.37)
add("label", "S4", "the labelled one", "extract", 3)  # S4 only 3 labelled
add("label", "S4", "the box with the label on it", "extract", 3)
add(
    "label", "S3", "the box with the tag at the top", "extract", 6
)  # labelled 3 (z .2-.4), 6 (z .4-.51): top = 6
add(
    "label", "S5", "the labelled one on the right", "extract", 6
)  # labels 6 (col 3), 9, 10 (col 2): rightmost = 6
add("label", "S5", "the labeled box at the very top", "extract", 10)  # US spelling; 10 top 0.90
clar("label", "S5", "the one with a sticker on it")  # 6, 9, 10
add(
    "label", "S2", "the labelled box bottom left", "extract", 2
)  # labels 2,4,5; on the board: 2 (left), 4 (right)
add(
    "label", "S7", "the tagged one at the bottom", "extract", 3
)  # labels 3,5,6,7; only 3 on the board
add("label", "S6", "the black box with the sticker", "extract", 10)  # black only 10 (labelled)

# ===========================================================================
# relation
# ===========================================================================
add("relation", "S1", "under box 4", "extract", 1)  # 4 rests on 1
add("relation", "S1", "the one directly on top of the yellow box", "extract", 5)  # 5 rests on 3
add("relation", "S4", "the box on top of the blue box", "extract", 4)  # 4 (green) rests on 1 (blue)
clar("relation", "S4", "the box next to the white box")  # 1 left of 2, 3 right of 2
add("relation", "S5", "whats on top of the red one", "extract", 6)  # 6 rests on 3
add(
    "relation", "S5", "the box to the right of the red box", "extract", 4
)  # only column 4 right of column 3
add(
    "relation", "S6", "the one under the big yellow one", "extract", 9
)  # big yellow = 12, rests on 9
add("relation", "S6", "the yellow one under the green one", "extract", 6)  # 7 rests on 6 (yellow)
add("relation", "S8", "the one on top of the yellow one", "extract", 8)  # 8 rests on 6
clar("relation", "S8", "the blue box on the white one")  # 10 on 8 (white), 9 on 7 (white)
clar("relation", "S2", "the box under the grey one")  # 8 on 3, 6 on 4
add(
    "relation", "S2", "the box on top of the brown labelled one", "extract", 7
)  # brown+label = 2; 7 on 2

# ===========================================================================
# deictic
# ===========================================================================
add("deictic", "S1", "this one", "extract", None, ask=True)  # no point -> ask
add("deictic", "S1", "take this one", "extract", 2, point=2)  # pointing at 2's face
add("deictic", "S2", "that box there", "extract", 8, point=8)
# S2 point in the 2.6 cm gap between 5 (x to 0.727, white) and 6 (x from 0.753, gray),
# at z 0.195: nearest white box is 5 (0.08 m); other whites 1, 7 are > 0.5 m away.
add("deictic", "S2", "the white one there", "extract", 5, point=[0.740, 0.005, 0.195])
add("deictic", "S4", "that one", "extract", None, ask=True)
add("deictic", "S4", "grab that", "extract", 5, point=5)
add("deictic", "S5", "this box please", "extract", 6, point=6)
# S5 point in the 1.1 cm gap between 3 (red, x to 0.817) and 4 (brown, x from 0.828) at z 0.10:
# the brown box nearest is 4 (9, 10 are > 0.5 m away).
add("deictic", "S5", "the brown one there", "extract", 4, point=[0.822, 0.005, 0.100])
add("deictic", "S6", "can you get that one for me", "extract", None, ask=True)
add("deictic", "S6", "this yellow one", "extract", 6, point=6)  # pointing at 6, which is yellow
add("deictic", "S7", "that red box there", "extract", 7, point=7)
add("deictic", "S8", "hold this one", "stabilise", 5, point=5)  # stabilise + deictic

# ===========================================================================
# combined
# ===========================================================================
add(
    "combined", "S5", "the small blue one on top of the big gray box", "extract", 8
)  # blue 2 (14.2 L) / 8 (5.8 L); 8 on 7 (gray)
add(
    "combined", "S6", "the big yellow box at the top", "extract", 12
)  # yellow 3, 6 (8/6 L), 12 (17.8 L, top)
add(
    "combined", "S7", "the yellow one on the right with the sticker", "extract", 6
)  # yellow 2 (col 2, no label), 6 (col 3, label)
add("combined", "S4", "the small green box top left", "extract", 4)
add("combined", "S8", "blue one top left", "extract", 10)  # blue 10 (col 1 top), 9 (col 2)
add("combined", "S5", "the red box third from the left", "extract", 3)  # col 3 = {3 red, 6 gray}
add(
    "combined", "S2", "the brown one bottom left", "extract", 2
)  # brown 2 (board, x .19), 3 (board, x .42), 10 (top)
add("combined", "S2", "the big black one", "extract", 4)  # black 9 (7.9 L), 4 (13.7 L)
add("combined", "S8", "the large white box", "extract", 7)  # white 8 (8.2 L), 7 (14.5 L)
add("combined", "S8", "the big brown one", "extract", 5)  # brown 1,2,4,11 (~8 L), 5 (14.5 L)
add("combined", "S7", "hold the brown box steady", "stabilise", 4)  # brown only 4
add(
    "combined", "S6", "stabilise the black labelled box on top of the red one", "stabilise", 10
)  # 10 on 8 (red)

# ===========================================================================
# intent (non-box intents: target null)
# ===========================================================================
add("intent", "S3", "clear the shelf", "clear")
add("intent", "S4", "empty the whole shelf please", "clear")
add("intent", "S1", "stop", "stop")
add("intent", "S3", "hang on, stop a sec", "stop")
add("intent", "S5", "ok carry on", "resume")
add("intent", "S7", "you can continue now", "resume")
add("intent", "S1", "forget it, cancel the job", "cancel")
add("intent", "S6", "what are you doing?", "status")
add("intent", "S7", "why that order?", "status")
add("intent", "S8", "what should I do?", "status")
add("intent", "S6", "yes please", "yes")
add("intent", "S8", "yep", "yes")
add("intent", "S3", "nope", "no")
add("intent", "S4", "no thanks", "no")
add("intent", "S7", "what can you do?", "help")
add("intent", "S1", "I need some help here", "help")
add("intent", "S3", "asdf jkl;", "unknown")
add("intent", "S6", "Bitte nimm die rote Kiste", "unknown")  # German -> unknown
add("intent", "S7", "make me a cup of tea", "unknown")

# ===========================================================================
# robustness (case, typos, fillers, synonyms, numbers in words)
# ===========================================================================
add("robustness", "S1", "COULD YOU PLEASE GRAB BOX NUMBER FOUR", "extract", 4)
add("robustness", "S4", "pls get teh blu box", "extract", 1)  # blue only 1
add("robustness", "S1", "the yelow one", "extract", 3)  # yellow only 3
# S3 point at 8 (brown, top): both the description (brown + top = 8) and the point agree.
add("robustness", "S3", "grab me that brown carton up top", "extract", 8, point=8)
add("robustness", "S3", "gimme the grey parcel", "extract", 5)  # gray only 5
add("robustness", "S7", "tkae the smallest package", "extract", 6)  # 3.5 L
add("robustness", "S6", "umm could you like get the green one for me", "extract", 7)
add("robustness", "S8", "stabilise teh yellow box", "stabilise", 6)  # yellow only 6
add("robustness", "S4", "the package with the tag", "extract", 3)  # labelled only 3
add("robustness", "S5", "Would you mind pulling out the red carton, please?", "extract", 3)
add("robustness", "S6", "numbr twelve", "extract", 12)
add(
    "robustness", "S5", "stabilize the rightmost parcel", "stabilise", 4
)  # US spelling; col 4 = {4}


# ===========================================================================
def check_and_write() -> None:
    counts: Counter[str] = Counter()
    lines = []
    for i, c in enumerate(CASES):
        scene = SCENES[c["scene_name"]]
        ids = set(scene.ids())
        e = c["expect"]
        assert c["category"] in CATEGORIES, (i, c)
        assert e["intent"] in INTENTS, (i, c)
        assert isinstance(e["clarify"], bool), (i, c)
        assert isinstance(e["ask_to_point"], bool), (i, c)
        if e["intent"] in BOX_INTENTS:
            if e["clarify"] or e["ask_to_point"]:
                assert e["target"] is None, (i, c)
                assert not (e["clarify"] and e["ask_to_point"]), (i, c)
            else:
                assert e["target"] in ids, (i, c, ids)
        else:
            assert e["target"] is None, (i, c)
            assert not e["clarify"], (i, c)
            assert not e["ask_to_point"], (i, c)
        if e["ask_to_point"]:
            assert c["point"] is None, (i, c)
        if c["point"] is not None:
            assert len(c["point"]) == 3, (i, c)
            assert all(isinstance(v, float) for v in c["point"]), (i, c)
        counts[c["category"]] += 1
        rec = {
            "category": c["category"],
            "scene": scene.to_dict(),
            "utterance": c["utterance"],
            "point": c["point"],
            "expect": e,
        }
        lines.append(json.dumps(rec, ensure_ascii=False))
    OUT.write_text("\n".join(lines) + "\n", encoding="utf-8")
    # round trip
    back = [json.loads(line) for line in OUT.read_text(encoding="utf-8").splitlines()]
    assert len(back) == len(CASES)
    print(f"wrote {len(back)} cases to {OUT}")
    for cat in CATEGORIES:
        print(f"  {cat:11s} {counts[cat]}")


if __name__ == "__main__":
    check_and_write()
