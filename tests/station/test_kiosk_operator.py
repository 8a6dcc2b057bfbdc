"""The simulated person in manual mode: the kiosk's Done / Can't end a task, not a timer."""

from __future__ import annotations

import pytest

from hal.clock import SimClock
from hal.errors import TaskRefused
from hal.sim.operator import SimOperator, SimOperatorConfig
from hal.sim.runtime import SimRuntime


def test_manual_extract_waits_for_done(runtime: SimRuntime, clock: SimClock) -> None:
    with SimOperator(SimOperatorConfig(manual=True), runtime) as person:
        given = person.give("extract", 2)
        clock.advance(30.0)  # far past extract_s: a person at the kiosk decides
        st = person.state()
        assert st.task == given
        assert 2 in runtime.world.box_ids()
        task = person.answer(given.task_id, "done")
        st = person.state()
        assert task.box_id == 2
        assert st.task is None
        assert 2 not in runtime.world.box_ids()
        assert [(a.kind, a.box_id, a.outcome) for a in st.answers] == [("extract", 2, "done")]


def test_manual_hold_pins_on_done(runtime: SimRuntime, clock: SimClock) -> None:
    with SimOperator(SimOperatorConfig(manual=True), runtime) as person:
        task = person.give("hold", 3)
        clock.advance(5.0)
        assert person.holding is None
        person.answer(task.task_id, "done")
        assert person.holding == 3


def test_cant_ends_the_task_unfinished_and_is_recorded(
    runtime: SimRuntime, clock: SimClock
) -> None:
    with SimOperator(SimOperatorConfig(manual=True), runtime) as person:
        task = person.give("extract", 1)
        person.answer(task.task_id, "cant")
        st = person.state()
        assert st.task is None
        assert 1 in runtime.world.box_ids()
        assert [(a.kind, a.box_id, a.outcome) for a in st.answers] == [("extract", 1, "cant")]
        with pytest.raises(TaskRefused, match="not the open task"):
            person.answer(task.task_id, "done")
        again = person.give("extract", 1)  # asked again: the person may try again
        assert again.task_id != task.task_id
        assert person.state().task == again


def test_the_kiosk_answers_only_in_manual_mode(runtime: SimRuntime, clock: SimClock) -> None:
    with SimOperator(SimOperatorConfig(), runtime) as person:
        task = person.give("extract", 2)
        with pytest.raises(TaskRefused, match="answers by itself"):
            person.answer(task.task_id, "done")


def test_withdraw_takes_the_task_back_unanswered(runtime: SimRuntime, clock: SimClock) -> None:
    with SimOperator(SimOperatorConfig(manual=True), runtime) as person:
        person.give("extract", 2)
        task = person.withdraw()
        assert task is not None
        assert task.box_id == 2
        assert person.state().task is None
        assert person.state().answers == ()
        assert person.withdraw() is None
