"""A spoken answer to the person's task is a short, whole utterance, nothing more."""

from __future__ import annotations

import pytest

from interaction.answers import task_answer


@pytest.mark.parametrize(
    ("text", "outcome"),
    [
        ("done", "done"),
        ("Done!", "done"),
        ("I'm done.", "done"),
        ("all done", "done"),
        ("finished", "done"),
        ("I can't", "cant"),
        ("I cannot reach it", "cant"),
        ("it's too heavy", "cant"),
        ("not done", None),
        ("I am not done", None),
        ("done with box 3, now take box 4", None),
        ("take box 3", None),
        ("can you take it", None),
        ("", None),
    ],
)
def test_only_a_clear_short_answer_ends_a_task(text: str, outcome: str | None) -> None:
    assert task_answer(text) == outcome
