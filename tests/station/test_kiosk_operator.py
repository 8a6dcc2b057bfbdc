"""The simulated person in manual mode: the kiosk's Done / Can't end a task, not a timer."""

from __future__ import annotations

import pytest

from hal.clock import SimClock
from hal.errors import TaskRefused
from hal.sim.operator import SimOperator, SimOperatorConfig
from hal.sim.runtime import SimRuntime


def test_manual_extract_waits_for_done(runtime: SimRuntime, clock: SimClock) -> None:
    with SimOperator(SimOperatorConfig(manual=True), runtime) as person:
        person.extract(2)
        clock.advance(30.0)  # far past extract_s: a person at the kiosk decides
        st = person.state()
        assert st.task is not None
        assert 2 in runtime.world.box_ids()
        task = person.confirm()
        st = person.state()
        assert task.box_id == 2
        assert st.task is None
        assert 2 not in runtime.world.box_ids()
        assert [(t.kind, t.box_id) for t in st.done] == [("extract", 2)]


def test_manual_hold_pins_on_done(runtime: SimRuntime, clock: SimClock) -> None:
    with SimOperator(SimOperatorConfig(manual=True), runtime) as person:
        person.hold(3)
        clock.advance(5.0)
        assert person.state().holding is None
        person.confirm()
        assert person.state().holding == 3


def test_cant_ends_the_task_unfinished_and_is_recorded(
    runtime: SimRuntime, clock: SimClock
) -> None:
    with SimOperator(SimOperatorConfig(manual=True), runtime) as person:
        person.extract(1)
        person.refuse()
        st = person.state()
        assert st.task is None
        assert st.done == ()
        assert 1 in runtime.world.box_ids()
        assert [(t.kind, t.box_id) for t in person.refused()] == [("extract", 1)]
        with pytest.raises(TaskRefused, match="no task"):
            person.confirm()
        person.extract(1)  # asked again: the person may try again
        assert person.state().task is not None


def test_confirm_needs_manual_mode(runtime: SimRuntime, clock: SimClock) -> None:
    with SimOperator(SimOperatorConfig(), runtime) as person:
        person.extract(2)
        with pytest.raises(TaskRefused, match="manual"):
            person.confirm()


def test_withdraw_takes_the_task_back_unrecorded(runtime: SimRuntime, clock: SimClock) -> None:
    with SimOperator(SimOperatorConfig(manual=True), runtime) as person:
        person.extract(2)
        task = person.withdraw()
        assert task is not None
        assert task.box_id == 2
        assert person.state().task is None
        assert person.refused() == ()
        assert person.withdraw() is None
