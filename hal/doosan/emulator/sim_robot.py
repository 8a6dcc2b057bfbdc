"""The emulated controller's robot on the simulated cell: DRL calls move the simulated arm.

:class:`SimCellRobot` offers what the DRL runtime calls on a robot
(:class:`~hal.doosan.emulator.robot.EmulatedRobot` is the standalone one) and acts
on a :class:`~hal.sim.arm.SimArm` and :class:`~hal.sim.suction.SimSuction` in the
ground-truth world: ``amovel`` is a straight-line move of the simulated arm, the
valve output turns its vacuum on, the vacuum switch reads its grip, and a collision
in the world (the simulated arm's protective stop) is the controller's SAFE_STOP.
So the whole chain — the client, the wire, the shipped DRL program — drives the
same simulated cell the camera sees, for a dry run of a shift.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time

import numpy as np

from core.frames import Pose
from hal.doosan.emulator.robot import BUSY, EMERGENCY_STOP, IDLE, MOVING, SAFE_STOP, STANDBY
from hal.doosan.units import pose_to_posx, posx_to_matrix
from hal.errors import DeviceError
from hal.kinematics import matrix_to_quat
from hal.sim.arm import SimArm
from hal.sim.suction import SimSuction


class SimCellRobot:
    """DRL's robot calls on the simulated arm and cup (base frame = the arm's believed base)."""

    def __init__(self, arm: SimArm, suction: SimSuction) -> None:
        self.arm = arm
        self.suction = suction
        base = arm.spec().base_m
        self.T_shelf_base = np.eye(4)
        self.T_shelf_base[:3, 3] = base
        self._lock = threading.Lock()
        self._estop = False
        self._do = [False] * 17
        self.tcp_name = ""
        self.stops: list[tuple[int, int]] = []

    def amovel(self, posx: list[float], vel_mm_s: float) -> None:
        T = self.T_shelf_base @ posx_to_matrix(posx)
        pose = Pose((float(T[0, 3]), float(T[1, 3]), float(T[2, 3])), matrix_to_quat(T[:3, :3]))
        with self._lock:
            if self.robot_state() not in (STANDBY, MOVING):
                return
            # Unreachable or stopped: the arm stays, and its state says why.
            with contextlib.suppress(DeviceError):
                self.arm.move_linear(pose, speed_mps=min(vel_mm_s, 250.0) / 1000)

    def amovej(self, posj_deg: list[float], vel_deg_s: list[float]) -> None:
        limits = self.arm.spec().joint_speed_deg_s
        frac = min(1.0, *(v / lim for v, lim in zip(vel_deg_s, limits, strict=True)))
        with self._lock:
            if self.robot_state() not in (STANDBY, MOVING):
                return
            with contextlib.suppress(DeviceError):
                self.arm.move_joint(
                    tuple(math.radians(v) for v in posj_deg), speed_frac=max(frac, 1e-3)
                )

    def stop(self, mode: int) -> None:
        self.stops.append((time.monotonic_ns(), mode))
        self.arm.stop()

    def check_motion(self) -> int:
        return BUSY if self.arm.state().moving else IDLE

    def posx(self) -> list[float]:
        return pose_to_posx(self.arm.state().tcp, self.T_shelf_base)

    def posj_deg(self) -> list[float]:
        return [math.degrees(v) for v in self.arm.state().q_rad]

    def robot_state(self) -> int:
        if self._estop:
            return EMERGENCY_STOP
        st = self.arm.state()
        if st.fault is not None:
            return SAFE_STOP
        return MOVING if st.moving else STANDBY

    def reset_safe_stop(self) -> None:
        if not self._estop:
            self.arm.reset_fault()

    def press_estop(self) -> None:
        self._estop = True
        self.arm.stop()

    def release_estop(self) -> None:
        self._estop = False

    def set_digital_output(self, index: int, on: bool, *, valve: int) -> None:
        self._do[index] = on
        if index != valve:
            return
        self.suction.reset_fault()  # each grip starts clean, as the vacuum switch does
        with contextlib.suppress(DeviceError):
            if on:
                self.suction.on()
            else:
                self.suction.release()

    def digital_output(self, index: int) -> bool:
        return self._do[index]

    def digital_input(self, index: int, *, vacuum: int) -> bool:
        return index == vacuum and self.suction.state().holding
