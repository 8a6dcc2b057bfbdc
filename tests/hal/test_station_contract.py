"""The real station's person passes the person contract, and a rig can be built with it."""

from __future__ import annotations

import pytest

from hal.clock import SimClock
from hal.errors import TaskRefused
from hal.factory import RigConfig, create_rig
from hal.faults import FaultConfig
from hal.interfaces import Operator
from hal.lifecycle import Device
from hal.station.operator import StationOperator, StationOperatorConfig
from hal.types import PersonTask
from tests.conftest import column_scene
from tests.hal.contract import OperatorContract

#: The station's person shows the generic faults through its fault injector.
KNOBS: dict[str, FaultConfig] = {
    "configure_fails_once": FaultConfig(fail_on={"configure": 1}),
    "activate_fails_once": FaultConfig(fail_on={"activate": 1}),
    "read_times_out_once": FaultConfig(timeout_on={"state": 1}),
    "comms_lost_after_2_calls": FaultConfig(comms_lost_after_calls=2),
}


class TestStationOperator(OperatorContract):
    @pytest.fixture(autouse=True)
    def _clock(self) -> None:
        self.clock = SimClock()

    def advance(self, seconds: float) -> None:
        self.clock.advance(seconds)

    def make(self, fault: str | None = None) -> Device:
        faults = KNOBS[fault] if fault is not None else FaultConfig()
        return StationOperator(StationOperatorConfig(faults=faults), self.clock)

    def person_says(self, op: Operator, text: str) -> None:
        assert isinstance(op, StationOperator)
        op.hear(text, source="speech")

    def person_answers(self, op: Operator, task: PersonTask, outcome: str) -> None:
        assert isinstance(op, StationOperator)
        op.answer(task.task_id, outcome)


def test_a_spoken_answer_is_recorded_as_spoken() -> None:
    with StationOperator(StationOperatorConfig(), SimClock()) as op:
        task = op.give("extract", 4, at_m=(0.3, 0.0, 0.5))
        op.answer(task.task_id, "done", source="speech")
        answer = op.state().answer_to(task.task_id)
        assert answer is not None
        assert answer.source == "speech"
        with pytest.raises(TaskRefused, match="not the open task"):
            op.answer(task.task_id, "done")  # answered already


def test_a_rig_with_the_station_person_beside_the_simulated_shelf_is_on_the_wall_clock() -> None:
    from hal.clock import RealClock

    config = RigConfig.from_mapping({"operator": {"backend": "station"}})
    rig = create_rig(config, scene=column_scene())
    try:
        assert isinstance(rig.operator, StationOperator)
        assert isinstance(rig.clock, RealClock)
    finally:
        rig.close()
