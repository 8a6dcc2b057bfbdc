"""Grounding: the shipped case files, robustness, dialogue follow-ups, the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from interaction.dialogue import Dialogue, ground
from interaction.evaluate import CASE_FILES, data_path, evaluate_grounding, load_cases
from interaction.types import MOTION_INTENTS, Intent
from station.cli import main
from tests.interaction.build_cases import SCENE_A

#: The cases each shipped file is known to miss: any other miss is a regression.
KNOWN_MISSES = {
    "cases": set(),
    "heldout": set(),
    "blind": {"whats on top of the red one"},  # a question, not a request
    "blind2": {"stop the grey box from falling"},  # a stop anywhere wins, on purpose
    "blind3": set(),
    "blind4": set(),
}


@pytest.mark.parametrize("name", sorted(KNOWN_MISSES))
def test_case_file_accuracy_is_at_least_95_percent(name: str) -> None:
    cases = load_cases(data_path(CASE_FILES[name]))
    result = evaluate_grounding(cases)
    assert result["accuracy"] >= 0.95, result["failures"]
    assert {f["utterance"] for f in result["failures"]} == KNOWN_MISSES[name]
    # Latency (target p95 <= 5 ms) is measured by `shelfmate eval grounding`, not asserted
    # here: a timed assertion fails on a busy machine without saying anything about the code.
    assert result["rules_latency_ms"]["p95"] > 0


def test_case_file_covers_every_category_with_150_cases() -> None:
    cases = load_cases(data_path(CASE_FILES["cases"]))
    assert len(cases) >= 150
    cats = {c.category for c in cases}
    assert {
        "number",
        "colour",
        "size",
        "label",
        "position",
        "ordinal",
        "relation",
        "deictic",
        "answer",
        "command",
        "status",
        "unknown",
    } <= cats
    assert any(c.expect["clarify"] for c in cases)
    assert any(c.expect["ask_to_point"] for c in cases)


@pytest.mark.parametrize(
    "text",
    [
        "",
        " \t\n",
        "x" * 10_000,
        "\x00\x01\x02\x1b\x7f",
        "bonjour, prends la boîte bleue",
        "请把蓝色的箱子给我",
        "Nimm die blaue Kiste",
        "\u202e\u200b",
        "🙂🙂🙂",
    ],
)
def test_junk_input_is_unknown_and_never_moves(text: str) -> None:
    g = ground(SCENE_A, text)
    assert g.intent is Intent.UNKNOWN
    assert g.intent not in MOTION_INTENTS
    assert g.reply


def test_issue_example_question_names_candidates_with_positions() -> None:
    g = ground(SCENE_A, "the blue one")
    assert g.question == (
        "There are two blue boxes: box 2 at the top left and box 5 at the bottom right. Which one?"
    )
    assert g.candidates == (2, 5)


def test_follow_up_answers_resolve_against_pending_candidates() -> None:
    d = Dialogue()
    assert d.ground(SCENE_A, "take the blue box").clarify
    g = d.ground(SCENE_A, "the top one")
    assert (g.intent, g.target) == (Intent.EXTRACT, 2)
    assert d.pending is None
    assert d.ground(SCENE_A, "hold it steady").target == 2
    # "Hold it!" alone is the idiom: a stop.
    assert d.ground(SCENE_A, "hold it").intent is Intent.STOP


def test_a_sticker_on_it_is_a_label_not_a_relation() -> None:
    g = ground(SCENE_A, "the box with the sticker on it")
    assert (g.intent, g.target) == (Intent.EXTRACT, 4)


def test_ordinal_counts_described_boxes_then_falls_back_to_shelf_columns() -> None:
    # Two blue boxes, in columns 1 and 3: "the second blue box" counts blue boxes.
    assert ground(SCENE_A, "the second blue box from the left").target == 5
    # One red box, in column 2: counting red boxes never reaches two, the shelf's does.
    assert ground(SCENE_A, "the red box second from the left").target == 3
    # No red box in column 3: still a question, not a guess.
    assert ground(SCENE_A, "the red box third from the left").clarify


def test_help_with_a_place_word_is_help_but_with_a_box_word_is_a_request() -> None:
    assert ground(SCENE_A, "I need some help here").intent is Intent.HELP
    g = ground(SCENE_A, "help me take this one")
    assert (g.intent, g.ask_to_point) == (Intent.EXTRACT, True)


def test_unknown_words_and_a_guessed_colour_are_not_a_description() -> None:
    # "tea" is one letter from "teal", "cup" is unknown, nothing names a box.
    g = ground(SCENE_A, "make me a cup of tea")
    assert g.intent is Intent.UNKNOWN
    # Typos in a description that names a box are still read as one.
    g = ground(SCENE_A, "teh gren one")
    assert (g.intent, g.target) == (Intent.EXTRACT, 4)


def test_the_box_another_box_sits_on_is_the_one_under_it() -> None:
    assert ground(SCENE_A, "the one the green box is sitting on").target == 3
    assert ground(SCENE_A, "the box that the white box rests on").target == 5


def test_a_second_clause_is_not_part_of_the_description() -> None:
    g = ground(SCENE_A, "hold the green box while I take the one under it")
    assert (g.intent, g.target) == (Intent.STABILISE, 4)


def test_right_before_a_preposition_means_exactly_not_the_right_side() -> None:
    # Two blue boxes: 2 on top at the left, 5 at the bottom right.
    assert ground(SCENE_A, "the blue one right at the top").target == 2
    assert ground(SCENE_A, "the blue one on the right").target == 5


@pytest.mark.parametrize(
    ("text", "intent", "target"),
    [
        ("don't let box 2 fall", Intent.STABILISE, 2),
        ("hold on to the red box", Intent.STOP, None),  # "hold on" is a stop, always
        ("get a grip on the green one", Intent.STABILISE, 4),
        ("hold on", Intent.STOP, None),
        ("hold your horses", Intent.STOP, None),
        ("don't bother", Intent.CANCEL, None),
        ("sweep the floor", Intent.UNKNOWN, None),
        ("order me a pizza", Intent.UNKNOWN, None),
        ("why this order", Intent.STATUS, None),
    ],
)
def test_idioms_keep_their_meaning(text: str, intent: Intent, target: int | None) -> None:
    g = ground(SCENE_A, text)
    assert (g.intent, g.target) == (intent, target)


@pytest.mark.parametrize(
    ("text", "intent", "target"),
    [
        ("would you mind steadying box 2", Intent.STABILISE, 2),
        ("could you be taking box 3", Intent.EXTRACT, 3),  # "taking" is not "thing"
        ("lifting box 1 please", Intent.EXTRACT, 1),  # nor "sitting"
        ("wat r u doing", Intent.STATUS, None),
    ],
)
def test_verb_forms_and_text_speak(text: str, intent: Intent, target: int | None) -> None:
    g = ground(SCENE_A, text)
    assert (g.intent, g.target) == (intent, target)


def test_the_box_holding_another_is_the_one_under_it() -> None:
    assert ground(SCENE_A, "the box holding box 4").target == 3
    # A hold verb at the end is not "the box that holds ...": "hold this box steady".
    g = ground(SCENE_A, "please hold box 4 steady")
    assert (g.intent, g.target) == (Intent.STABILISE, 4)
    assert ground(SCENE_A, "the blue one over on the right").target == 5  # "over" is not "above"


@pytest.mark.parametrize(
    ("text", "intent"),
    [
        ("you are not stopping, stop", Intent.STOP),
        ("it won't stop!", Intent.STOP),
        ("stop, ¿qué haces?", Intent.STOP),
        ("don't continue", Intent.STOP),
        ("hold on to box 5", Intent.STOP),
        ("don't take box 3", Intent.STOP),  # said while the arm reaches for it
        ("don't clear the shelf", Intent.STOP),
        ("no need to take box 3", Intent.STOP),
        ("take box 3 no don't", Intent.STOP),
        ("don't stop, wait", Intent.STOP),
        ("never stop", Intent.STOP),
        ("stoooop", Intent.STOP),
        ("st\u200bop", Intent.STOP),
        ("hold up", Intent.STOP),
        ("stop " * 90, Intent.STOP),  # too long to parse, still a stop
        ("where did box 3 go", Intent.UNKNOWN),
        ("it keeps going", Intent.UNKNOWN),
        ("all good?", Intent.UNKNOWN),
        ("is everything ok", Intent.STATUS),
        ("did you take all the boxes", Intent.UNKNOWN),
        ("I'll take box 3", Intent.UNKNOWN),
        ("you watch while I take box 3", Intent.UNKNOWN),
        ("keep away from box 3", Intent.UNKNOWN),
        ("my hand is on box 3", Intent.UNKNOWN),
        ("can you reach the top one", Intent.EXTRACT),  # not "each": not a clear
        ("put box 3 down", Intent.UNKNOWN),
        ("if you take box 3 the stack will fall", Intent.UNKNOWN),
        ("stop \u2776", Intent.STOP),  # a digit int() cannot read: no crash
        ("let go of box 3", Intent.UNKNOWN),
        ("release your grip on box 3", Intent.UNKNOWN),
        ("who is taking box 2", Intent.UNKNOWN),
        ("are you clearing the shelf", Intent.UNKNOWN),
        ("we're waiting on the supervisor", Intent.UNKNOWN),
        ("handing over to the next shift", Intent.UNKNOWN),
    ],
)
def test_what_must_never_become_a_motion(text: str, intent: Intent) -> None:
    assert ground(SCENE_A, text).intent is intent


class _EagerLlm:
    """An LLM that reads every text as "take box 3" (to show when it is not asked)."""

    calls = 0

    def parse(self, utterance: str, scene: object, *, timeout_s: float) -> tuple[Intent, int]:
        self.calls += 1
        return Intent.EXTRACT, 3


def test_the_llm_is_not_asked_to_read_a_request_into_a_remark() -> None:
    llm = _EagerLlm()
    g = ground(SCENE_A, "box 3 is heavy", llm=llm)  # type: ignore[arg-type]
    assert g.intent is Intent.UNKNOWN
    assert "not a request" in g.reply
    assert llm.calls == 0
    # What the rules cannot parse still goes to the LLM.
    ground(SCENE_A, "the one coloured like the sky", llm=llm)  # type: ignore[arg-type]
    assert llm.calls == 1


@pytest.mark.parametrize(
    ("text", "target"),
    [
        ("I'll hold box 2 while you take box 1", 1),  # the robot's part: after "you"
        ("box 2 is heavy so you take box 4", 4),
        ("take box 3 and I will hold box 5", 3),  # the robot's part: before "I"
        ("take the red box and I will take all the blue ones", 3),  # not a clear
    ],
)
def test_of_two_clauses_the_robot_takes_its_own(text: str, target: int) -> None:
    assert ground(SCENE_A, text).target == target


def test_ordinal_over_the_shelf_only_for_a_place_after_the_noun() -> None:
    # "the second red box" with one red box is a false premise: say so, do not guess.
    g = ground(SCENE_A, "take the second red box")
    assert (g.target, g.candidates) == (None, ())
    assert ground(SCENE_A, "the box with a label on it").target == 4
    assert ground(SCENE_A, "the box the sticker is on").target == 4


def test_right_after_a_question_with_no_candidates_does_not_crash() -> None:
    d = Dialogue()
    g = d.ground(SCENE_A, "take the purple box")
    assert g.question
    assert not g.candidates
    g = d.ground(SCENE_A, "right")
    assert g.intent is Intent.YES


@pytest.mark.parametrize(
    ("text", "target"),
    [
        ("take the blue one, not the big one", 2),
        ("the small blue one not the large one", 2),
        ("take box 5 not box 3", 5),
        ("no not that one the red one", 3),  # a bare "that one" left out: nothing to leave
    ],
)
def test_not_leaves_a_box_out(text: str, target: int) -> None:
    assert ground(SCENE_A, text).target == target


def test_not_in_an_answer_leaves_out_one_of_the_boxes_asked_about() -> None:
    for answer, target in (("not the top one", 5), ("not box 5", 2), ("no, not the big one", 2)):
        d = Dialogue()
        assert d.ground(SCENE_A, "take the blue box").candidates == (2, 5)
        assert d.ground(SCENE_A, answer).target == target, answer


def test_right_answers_which_one_as_a_side() -> None:
    d = Dialogue()
    assert d.ground(SCENE_A, "take the blue box").clarify
    g = d.ground(SCENE_A, "right")
    assert (g.intent, g.target) == (Intent.EXTRACT, 5)
    # Without a pending question "right" is a yes.
    assert ground(SCENE_A, "right").intent is Intent.YES


def test_typo_correction_examples_through_the_index() -> None:
    from interaction.language import correct

    assert [correct(w) for w in ("teh", "bxo", "gren", "smal", "yelow", "numbr", "tkae")] == [
        "the",
        "box",
        "green",
        "small",
        "yellow",
        "number",
        "take",
    ]
    # Known words stay themselves ("bother" is not "other"); far words give None.
    assert correct("tell") == "tell"
    assert correct("bother") == "bother"
    assert correct("xylophone") is None
    assert correct("puedes") is None


def test_deictic_without_point_asks_to_point_then_point_resolves() -> None:
    d = Dialogue()
    g = d.ground(SCENE_A, "this one")
    assert g.ask_to_point
    assert g.target is None
    g = d.ground(SCENE_A, "here", point=(0.8, 0.0, 0.1))
    assert g.target == 5


def test_ground_cli_prints_one_json_object(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scene = SCENE_A.save(tmp_path / "scene.json")
    assert main(["ground", str(scene), "the blue one there", "--point", "0.8,0,0.1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["intent"] == "extract"
    assert out["target"] == 5
    assert out["source"] == "rules"
    assert set(out) >= {"intent", "target", "candidates", "question", "ask_to_point", "source"}


def test_ground_cli_bad_point_is_a_one_line_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scene = SCENE_A.save(tmp_path / "scene.json")
    assert main(["ground", str(scene), "box 3", "--point", "1,2", "--json"]) == 2
    assert capsys.readouterr().out == ""


def test_eval_grounding_cli_reports_accuracy_and_latency(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["eval", "grounding", "heldout", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["cases"] >= 60
    assert "per_category" in out
    assert "p95" in out["rules_latency_ms"]
