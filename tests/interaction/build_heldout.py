"""Writes interaction/data/grounding_heldout.jsonl: generated scenes, phrasings not in the rules.

Run ``python -m tests.interaction.build_heldout``. Scenes come from
``sim.generator.generate_scene`` (seeds 101 and 202); the utterances were
written from the printed geometry (in the comments) before looking at what the
resolver answers, in wordings the case file does not use. Expected answers
are reasoned from the geometry; some are expected to fail.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from core.scene import Scene
from sim.generator import generate_scene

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
    history: list[str] | None = None,
) -> None:
    d: dict[str, Any] = {
        "category": cat,
        "scene": scene.to_dict(),
        "utterance": utt,
        "point": list(point) if point else None,
        "expect": {"intent": intent, "target": target, "clarify": clarify, "ask_to_point": ask},
    }
    if history:
        d["history"] = [{"utterance": u, "point": None} for u in history]
    CASES.append(d)


def main() -> None:  # noqa: PLR0915 - one statement per case
    X = "extract"
    # seed 101, 6 boxes: board row 1 white, 2 white, 3 gray, 4 white (label), x 0.01-0.87;
    # 5 green bridges 1 and 2 (z 0.20-0.40); 6 brown on 4. Columns [1,2,5] [3] [4,6]; equal sizes.
    s = generate_scene(101, 6)
    case("colour", s, "fetch the green parcel", X, 5)
    case("colour", s, "I'd like the brown one", X, 6)
    case("colour", s, "the gray carton please", X, 3)
    case("colour", s, "the white box", X, None, clarify=True)
    case("relation", s, "the white one carrying the brown box", X, 4)
    case("relation", s, "whatever sits on box 4", X, 6)
    case("relation", s, "the crate that rests on box 1", X, 5)
    case("relation", s, "the package left of the grey one", X, 2)
    case("relation", s, "the one immediately right of box 3", X, 4)
    case("label", s, "the stickered box", X, 4)
    case("position", s, "middle column", X, 3)
    case("ordinal", s, "second column from the left", X, 3)
    case("position", s, "rightmost column, top", X, 6)
    case("position", s, "the highest one on the left", X, 5)
    case("position", s, "the bottom box on the far right", X, 4)
    case("position", s, "uh the left white box", X, 1)
    case("status", s, "tell me what you're doing", "status")
    case("command", s, "please hang on a sec", "stop")
    case("command", s, "ok go on", "resume")
    case("command", s, "don't bother", "cancel")
    case("command", s, "I need you to take everything off the shelf", "clear")
    case("stabilise", s, "brace box 6 for me", "stabilise", 6)
    case("stabilise", s, "keep a grip on the green one", "stabilise", 5)
    case("deictic", s, "that one there", X, None, ask=True)
    case("deictic", s, "that one there", X, 3, point=(0.55, 0.0, 0.10))
    case("deictic", s, "the white one here", X, 2, point=(0.30, 0.0, 0.10))
    case("number", s, "number 7", X, None, clarify=True)
    case("number", s, "box nr. 2", X, 2)
    case("size", s, "the largest box", X, None, clarify=True)
    case("answer", s, "the one with the label", X, 4, history=["the white box"])
    case("answer", s, "the middle one", X, 2, history=["the white box"])
    case("unknown", s, "qu'est-ce que tu fais", "unknown")
    case("unknown", s, "what time is it", "unknown")
    # seed 202, 7 boxes: 1 yellow label (x 0.02-0.27, z 0-0.15), 2 green (0.29-0.45),
    # 3 white (0.47-0.63); 4 brown label on 1; 5 green label on 2; 6 gray label on 5;
    # 7 white (small, 0.0035 m^3) on 6. Columns [1,4] [2,5,6,7] [3].
    s = generate_scene(202, 7)
    case("position", s, "the topmost carton", X, 7)
    case("size", s, "the little white one", X, 7)
    case("position", s, "the white box at the bottom", X, 3)
    case("label", s, "the green box with the sticker", X, 5)
    case("label", s, "the green one without a label", X, 2)
    case("colour", s, "the gray box", X, 6)
    case("relation", s, "grab whatever is below the grey one", X, 5)
    case("relation", s, "the box under the brown one", X, 1)
    case("ordinal", s, "the second one from the top in the middle stack", X, 6)
    case("ordinal", s, "third column from the left", X, 3)
    case("colour", s, "the leftmost yellow box", X, 1)
    case("position", s, "stack on the left, top box", X, 4)
    case("relation", s, "the box next to the white one at the bottom", X, 2)
    case("stabilise", s, "hold the green one on the bottom", "stabilise", 2)
    case("stabilise", s, "steady the labelled green box", "stabilise", 5)
    case("colour", s, "remove the brown parcel", X, 4)
    case("label", s, "labelled box", X, None, clarify=True)
    case("number", s, "box eight", X, None, clarify=True)
    case("deictic", s, "that one", X, 6, point=(0.37, 0.0, 0.40))
    case("deictic", s, "this white one", X, 3, point=(0.55, 0.0, 0.05))
    case("deictic", s, "this", X, None, ask=True)
    case("status", s, "what's my job now", "status")
    case("status", s, "why did you pick box 7 first", "status")
    case("status", s, "are you finished", "status")
    case("command", s, "emergency stop!", "stop")
    case("command", s, "pause for a moment", "stop")
    case("command", s, "alright, continue", "resume")
    case("command", s, "yes please", "yes")
    case("command", s, "nah", "no")
    case("command", s, "what commands do you know", "help")
    case("answer", s, "the top one", X, 5, history=["the green box"])
    case("answer", s, "the smaller one", X, 7, history=["the white box"])
    case("unknown", s, "ich möchte die grüne kiste", "unknown")
    out = Path(__file__).resolve().parents[2] / "interaction" / "data" / "grounding_heldout.jsonl"
    out.write_text("".join(json.dumps(c) + "\n" for c in CASES), encoding="utf-8")
    print(f"{len(CASES)} cases -> {out}")


if __name__ == "__main__":
    main()
