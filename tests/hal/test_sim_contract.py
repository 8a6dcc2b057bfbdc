"""Every simulated device passes its HAL contract suite."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from core.frames import Pose
from hal.clock import SimClock
from hal.faults import FaultConfig
from hal.interfaces import Operator
from hal.kinematics import TOOL_INTO_SHELF
from hal.lifecycle import Device
from hal.sim.arm import SimArm, SimArmConfig
from hal.sim.camera import SimCamera, SimCameraConfig
from hal.sim.operator import SimOperator, SimOperatorConfig
from hal.sim.runtime import SimRuntime
from hal.sim.suction import SimSuction, SimSuctionConfig
from hal.types import PersonTask
from tests.hal.contract import ArmContract, CameraContract, OperatorContract, SuctionContract

#: How the simulated devices show each contract fault: their config knobs.
KNOBS: dict[str, dict[str, Any]] = {
    "configure_fails_once": {"faults": FaultConfig(fail_on={"configure": 1})},
    "activate_fails_once": {"faults": FaultConfig(fail_on={"activate": 1})},
    "comms_lost_after_2_calls": {"faults": FaultConfig(comms_lost_after_calls=2)},
    "stream_freezes_after_1_frame": {"freeze_after_frames": 1},
    "protective_stop_after_1_motion": {"protective_stop_after_motions": 1},
    "vacuum_lost_after_0.5_s": {"vacuum_loss_after_s": 0.5},
}


class _Sim:
    read_method: str  # the contract's

    @pytest.fixture(autouse=True)
    def _cell(self, runtime: SimRuntime, clock: SimClock) -> None:
        self.runtime = runtime
        self.clock = clock

    def advance(self, seconds: float) -> None:
        self.clock.advance(seconds)

    def knobs(self, fault: str | None) -> dict[str, Any]:
        if fault is None:
            return {}
        if fault == "read_times_out_once":
            return {"faults": FaultConfig(timeout_on={self.read_method: 1})}
        return KNOBS[fault]


class TestSimCamera(_Sim, CameraContract):
    def make(self, fault: str | None = None) -> Device:
        return SimCamera(SimCameraConfig(**self.knobs(fault)), self.runtime)


class TestSimArm(_Sim, ArmContract):
    def make(self, fault: str | None = None) -> Device:
        return SimArm(SimArmConfig(**self.knobs(fault)), self.runtime)


class TestSimSuction(_Sim, SuctionContract):
    def make(self, fault: str | None = None) -> Device:
        self.arm = SimArm(SimArmConfig(), self.runtime)
        self.arm.configure()
        self.arm.activate()
        return SimSuction(SimSuctionConfig(**self.knobs(fault)), self.runtime, self.arm)

    def grip_a_box(self, suction: Any) -> None:
        box = self.runtime.world.pose(2).position_m
        face = (box[0], box[1] - 0.155, box[2])
        self.arm.move_linear(Pose((face[0], face[1] - 0.05, face[2]), TOOL_INTO_SHELF))
        self._wait()
        self.arm.move_linear(Pose((face[0], face[1] + 0.002, face[2]), TOOL_INTO_SHELF))
        self._wait()
        suction.on()
        assert suction.state().held_box == 2

    def _wait(self) -> None:
        for _ in range(1000):
            if not self.arm.state().moving:
                return
            self.clock.advance(0.05)
        raise AssertionError("arm never stopped")


class TestSimOperator(_Sim, OperatorContract):
    """The simulated person at the kiosk (manual mode): the kiosk's buttons answer."""

    def make(self, fault: str | None = None) -> Device:
        return SimOperator(SimOperatorConfig(manual=True, **self.knobs(fault)), self.runtime)

    def person_says(self, op: Operator, text: str) -> None:
        assert isinstance(op, SimOperator)
        op.say(text)

    def person_answers(self, op: Operator, task: PersonTask, outcome: str) -> None:
        assert isinstance(op, SimOperator)
        op.answer(task.task_id, outcome)


def test_contract_scene_is_at_rest(runtime: SimRuntime) -> None:
    before = {i: runtime.world.pose(i).position_m for i in runtime.world.box_ids()}
    runtime.clock.sleep(1.0)
    runtime.sync()
    for i, p in before.items():
        assert np.allclose(runtime.world.pose(i).position_m, p, atol=2e-3)
