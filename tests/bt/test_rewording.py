"""Rewording what the robot says changes nothing: code that reacts to it reads act kinds."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import pytest

from interaction.phrases import PHRASES, Phrasebook, fields_of
from station.scenarios import Result, make_scenario, run_scenario

#: Every phrase said another way: no "OK?", no "point", no "which", no "resume".
REWORDED = Phrasebook(
    {
        key: f"Robot act {index}: " + " / ".join("{" + f + "}" for f in sorted(fields_of(t)))
        for index, (key, (_, t)) in enumerate(PHRASES.items())
    }
)


def _outcome(r: Result) -> dict[str, Any]:
    skip = ("said", "ticks", "tick_p50_ms", "tick_p99_ms", "log")
    return {k: v for k, v in r.to_json().items() if k not in skip}


def test_a_rewording_must_keep_to_the_fields_of_its_phrase() -> None:
    with pytest.raises(ValueError, match=r"\['colour'\] are not fields of 'ack_box'"):
        Phrasebook({"ack_box": "Right, the {colour} box {box}."})
    with pytest.raises(ValueError, match="'hello' is not a robot phrase"):
        Phrasebook({"hello": "Hi."})


@pytest.mark.slow
@pytest.mark.parametrize(
    ("name", "seed"),
    [("extract", 0), ("extract", 1), ("clear", 2), ("assist", 4), ("assist", 5)],
)
def test_rewording_every_robot_phrase_leaves_the_scenario_unchanged(name: str, seed: int) -> None:
    sc = make_scenario(name, seed)
    plain = run_scenario(sc)
    reworded = run_scenario(replace(sc, cell=replace(sc.cell, phrases=REWORDED)))
    assert plain.success, plain.reason
    assert _outcome(reworded) == _outcome(plain)
    assert reworded.said
    assert all(text.startswith("Robot act ") for text in reworded.said)
    assert not set(reworded.said) & set(plain.said)
