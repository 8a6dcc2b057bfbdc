"""DoosanArm and DoosanSuction pass the HAL contract against the emulated controller.

The peer is the shipped DRL program running on the emulated robot over loopback;
the contract's faults are shown by the peer (a program that hangs up, refuses to
arm, stops the robot, loses the vacuum) except the two the contract counts in
calls (a read timeout, a link lost after two calls), which use the HAL's injector.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

import pytest

from hal.clock import RealClock
from hal.doosan.arm import DoosanArm, DoosanArmConfig
from hal.doosan.emulator.controller import EmulatedController, LinkFaults
from hal.doosan.emulator.robot import RobotFaults
from hal.doosan.suction import DoosanSuction, DoosanSuctionConfig
from hal.faults import FaultConfig
from hal.interfaces import Suction
from tests.hal.contract import ArmContract, SuctionContract

#: How the emulated controller shows each contract fault.
PEER: dict[str, dict[str, Any]] = {
    "configure_fails_once": {"link_faults": LinkFaults(refuse_connections=1)},
    "activate_fails_once": {"link_faults": LinkFaults(err_reply_to="arm")},
    "protective_stop_after_1_motion": {
        "robot_faults": RobotFaults(protective_stop_after_motions=1)
    },
    "vacuum_lost_after_0.5_s": {"robot_faults": RobotFaults(vacuum_loss_after_s=0.5)},
}
#: Counted in calls by the contract: the HAL's own injector.
CLIENT: dict[str, FaultConfig] = {
    "read_times_out_once": FaultConfig(timeout_on={"state": 1}),
    "comms_lost_after_2_calls": FaultConfig(comms_lost_after_calls=2),
}


class _Emulated:
    @pytest.fixture(autouse=True)
    def _controllers(self) -> Iterator[None]:
        self.controllers: list[EmulatedController] = []
        self.arms: list[DoosanArm] = []
        yield
        for arm in self.arms:
            arm.shutdown()
        for c in self.controllers:
            c.halt()

    def controller(self, fault: str | None) -> EmulatedController:
        ctl = EmulatedController(**PEER.get(fault or "", {})).start()
        self.controllers.append(ctl)
        return ctl

    def arm_for(self, ctl: EmulatedController, fault: str | None = None) -> DoosanArm:
        config = DoosanArmConfig(
            host="127.0.0.1", port=ctl.port, faults=CLIENT.get(fault or "", FaultConfig())
        )
        arm = DoosanArm(config, RealClock())
        self.arms.append(arm)
        return arm

    def advance(self, seconds: float) -> None:
        time.sleep(seconds)


class TestDoosanArm(_Emulated, ArmContract):
    def make(self, fault: str | None = None) -> DoosanArm:
        return self.arm_for(self.controller(fault), fault)


#: The cup's lifecycle talks to nobody (the arm's link is its link): the injector.
SUCTION_LIFECYCLE = {
    "configure_fails_once": FaultConfig(fail_on={"configure": 1}),
    "activate_fails_once": FaultConfig(fail_on={"activate": 1}),
}


class TestDoosanSuction(_Emulated, SuctionContract):
    def make(self, fault: str | None = None) -> DoosanSuction:
        lifecycle_fault = SUCTION_LIFECYCLE.get(fault or "")
        ctl = self.controller(None if lifecycle_fault else fault)
        self.arm = self.arm_for(ctl)
        self.arm.configure()
        self.arm.activate()
        faults = lifecycle_fault or CLIENT.get(fault or "", FaultConfig())
        return DoosanSuction(DoosanSuctionConfig(faults=faults), self.arm, RealClock())

    def grip_a_box(self, suction: Suction) -> None:
        suction.on()
        deadline = time.monotonic() + 2.0
        while not suction.state().holding:
            assert time.monotonic() < deadline, "the vacuum switch never closed"
            time.sleep(0.01)
