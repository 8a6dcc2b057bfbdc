"""The Doosan driver on the simulated cell: the DRL program moves the simulated arm."""

from __future__ import annotations

import time

from core.frames import Pose
from hal.clock import RealClock
from hal.doosan.emulated import EmulatedDoosanArm
from hal.doosan.suction import DoosanSuction
from hal.factory import DeviceSpec, RigConfig, create_rig
from hal.interfaces import Arm
from hal.kinematics import TOOL_INTO_SHELF
from tests.conftest import column_scene


def _wait_idle(arm: Arm, timeout_s: float = 20.0) -> None:
    deadline = time.monotonic() + timeout_s
    time.sleep(0.05)
    while arm.state().moving:
        assert time.monotonic() < deadline, "the arm never finished its move"
        time.sleep(0.02)


def test_the_cup_grips_a_real_box_through_the_drl_program() -> None:
    config = RigConfig(
        arm=DeviceSpec(
            backend="doosan-emulated",
            settings={"calibration_error_m": 0.0, "calibration_error_deg": 0.0},
        ),
        suction=DeviceSpec(backend="doosan"),
    )
    rig = create_rig(config, scene=column_scene())
    assert isinstance(rig.clock, RealClock)  # a controller keeps real time
    with rig:
        arm, cup = rig.arm, rig.suction
        assert isinstance(arm, EmulatedDoosanArm)
        assert isinstance(cup, DoosanSuction)
        assert rig.runtime is not None
        box = rig.runtime.world.pose(2).position_m
        face = (box[0], box[1] - 0.155, box[2])
        arm.move_linear(Pose((face[0], face[1] - 0.05, face[2]), TOOL_INTO_SHELF))
        _wait_idle(arm)
        arm.move_linear(Pose((face[0], face[1] + 0.002, face[2]), TOOL_INTO_SHELF))
        _wait_idle(arm)
        tcp = arm.state().tcp.position_m
        assert abs(tcp[1] - (face[1] + 0.002)) < 0.003
        cup.on()
        deadline = time.monotonic() + 2.0
        while not cup.state().holding:
            assert time.monotonic() < deadline, "the vacuum switch never closed on the box"
            time.sleep(0.02)
        assert arm.sim_suction.state().held_box == 2  # the simulated cup holds box 2
        cup.release()
        deadline = time.monotonic() + 2.0
        while cup.state().holding:
            assert time.monotonic() < deadline, "the vacuum did not let go"
            time.sleep(0.02)
