"""The LLM fallback: schema, validation, a real constrained parse, the worker, status."""

from __future__ import annotations

import time

import pytest

from interaction.errors import LlmOutputInvalid
from interaction.llm import LlmParser, LlmWorker, parse_schema, validate_parse
from interaction.status import StatusFacts, answer, template_answer
from interaction.types import Intent
from tests.interaction.build_cases import SCENE_A


def test_schema_target_is_an_enum_of_detected_ids_and_null() -> None:
    s = parse_schema([3, 1])
    assert s["properties"]["target"]["enum"] == [1, 3, None]


@pytest.mark.parametrize(
    "text", ['{"intent": "extract", "target": 9}', '{"intent": "dance"}', "not json", "[1]"]
)
def test_invalid_llm_output_is_refused(text: str) -> None:
    with pytest.raises(LlmOutputInvalid):
        validate_parse(text, [1, 2, 3])


def test_target_dropped_for_intents_without_one() -> None:
    assert validate_parse('{"intent": "stop", "target": 2}', [2]) == (Intent.STOP, None)


@pytest.fixture(scope="module")
def llm() -> LlmParser:
    p = LlmParser()
    p.load()
    return p


def test_real_constrained_parse_is_valid_and_off_the_callers_process() -> None:
    with LlmWorker() as worker:
        job = worker.submit_grounding(SCENE_A, "the one coloured like the sky")
        t0 = time.monotonic()
        first = job.poll()  # returns at once while running
        assert time.monotonic() - t0 < 0.1
        g = job.result(timeout_s=60)  # the worker loads the model first
    assert first is None or first is g
    if g is not None:  # None: the model said unknown or ran out of time
        assert g.source == "llm"
        assert g.target is None or g.target in SCENE_A.ids()


def test_status_answer_falls_back_to_template(llm: LlmParser) -> None:
    facts = StatusFacts(action="extracting", target=6, plan=(6, 5, 2), rests_on={6: (5,), 2: (1,)})
    assert template_answer("doing", facts) == (
        "I am extracting box 6. Next: box 6, box 5 and box 2."
    )
    text, source = answer("why", facts, llm=llm, timeout_s=5.0)
    assert text
    assert source in ("llm", "template")
    assert answer("why", facts)[1] == "template"


def test_parse_rebuilds_its_prompt_cache_after_a_completion(llm: LlmParser) -> None:
    # complete() overwrites the cached prompt prefix; parse must notice and rebuild it.
    # (Its latency is measured by `shelfmate eval grounding --llm`, not here: a timed
    # assertion would fail on a busy machine without saying anything about the code.)
    llm.complete("The robot said:", max_tokens=8, timeout_s=30.0)
    intent, target = llm.parse("grab box 2", SCENE_A, timeout_s=60.0)
    assert intent in Intent
    assert target is None or target in SCENE_A.ids()


def test_a_tiny_time_limit_is_a_timeout_not_a_late_answer(llm: LlmParser) -> None:
    from interaction.errors import LlmTimeout

    t0 = time.monotonic()
    with pytest.raises(LlmTimeout):
        llm.parse("the one coloured like the sky " * 8, SCENE_A, timeout_s=0.01)
    # The overrun is at most one batch (n_batch tokens), far below a full answer;
    # generous, so that a busy machine does not fail it.
    assert time.monotonic() - t0 < 10.0


def _die(_parser: LlmParser) -> None:
    import os

    os._exit(3)


def test_a_dead_llm_worker_is_an_llm_error_not_a_hang() -> None:
    from interaction.errors import LlmError

    with LlmWorker() as worker, pytest.raises(LlmError, match="worker process died"):
        worker.submit(_die).result(timeout_s=30)
