"""Every simulated device passes its HAL contract suite."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from core.frames import Pose
from hal.clock import SimClock
from hal.lifecycle import Device
from hal.sim.arm import SimArm, SimArmConfig
from hal.sim.camera import SimCamera, SimCameraConfig
from hal.sim.kinematics import TOOL_INTO_SHELF
from hal.sim.operator import SimOperator, SimOperatorConfig
from hal.sim.runtime import SimRuntime
from hal.sim.suction import SimSuction, SimSuctionConfig
from tests.hal.contract import ArmContract, CameraContract, OperatorContract, SuctionContract


class _Sim:
    @pytest.fixture(autouse=True)
    def _cell(self, runtime: SimRuntime, clock: SimClock) -> None:
        self.runtime = runtime
        self.clock = clock

    def advance(self, seconds: float) -> None:
        self.clock.advance(seconds)


class TestSimCamera(_Sim, CameraContract):
    def make(self, **overrides: Any) -> Device:
        return SimCamera(SimCameraConfig(**overrides), self.runtime)


class TestSimArm(_Sim, ArmContract):
    def make(self, **overrides: Any) -> Device:
        return SimArm(SimArmConfig(**overrides), self.runtime)


class TestSimSuction(_Sim, SuctionContract):
    def make(self, **overrides: Any) -> Device:
        self.arm = SimArm(SimArmConfig(), self.runtime)
        self.arm.configure()
        self.arm.activate()
        return SimSuction(SimSuctionConfig(**overrides), self.runtime, self.arm)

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
    def make(self, **overrides: Any) -> Device:
        return SimOperator(SimOperatorConfig(**overrides), self.runtime)


def test_contract_scene_is_at_rest(runtime: SimRuntime) -> None:
    before = {i: runtime.world.pose(i).position_m for i in runtime.world.box_ids()}
    runtime.clock.sleep(1.0)
    runtime.sync()
    for i, p in before.items():
        assert np.allclose(runtime.world.pose(i).position_m, p, atol=2e-3)
