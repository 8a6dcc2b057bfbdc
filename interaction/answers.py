"""A spoken answer to the person's task: "done" or "I can't", said while a task is open.

Whole utterances only, from a short closed list: a false "done" would make the robot
believe a box is gone (the camera then checks), so anything longer or less clear is
not an answer and goes to the dialogue as usual.
"""

from __future__ import annotations

from interaction.parser import parse

_DONE = {
    ("done",),
    ("all", "done"),
    ("i", "am", "done"),
    ("it", "is", "done"),
    ("that", "is", "done"),
    ("finished",),
    ("i", "am", "finished"),
    ("i", "have", "finished"),
    ("got", "it"),
    ("it", "is", "out"),
    ("it", "is", "off"),
    ("box", "is", "out"),
    ("holding", "it"),
    ("i", "am", "holding", "it"),
    ("i", "have", "got", "it"),
}
_CANT = {
    ("i", "can", "not"),
    ("can", "not"),
    ("i", "can", "not", "do", "it"),
    ("i", "can", "not", "do", "that"),
    ("can", "not", "do", "it"),
    ("i", "can", "not", "reach", "it"),
    ("i", "can", "not", "reach"),
    ("it", "is", "stuck"),
    ("it", "is", "too", "heavy"),
    ("too", "heavy"),
    ("not", "possible"),
    ("i", "am", "unable"),
}


def task_answer(text: str) -> str | None:
    """``done``, ``cant`` or None (not an answer) for what the person said."""
    tokens = tuple(t for t in parse(text).normalised.tokens if t not in ("ok", "okay", "please"))
    if tokens in _DONE:
        return "done"
    if tokens in _CANT:
        return "cant"
    return None
