"""HAL contract suites: what every backend of a device must do, simulated or real.

A backend's test module subclasses the suite for its device and implements
``make(**config_overrides)`` (a new, unconfigured device with those config
fields, ``faults`` included), ``advance(seconds)`` (let device time pass: a
SimClock step for simulators, a real wait for drivers with fake peers), and the
``read``/``command`` hooks the generic tests use. Every backend runs these.
"""

from __future__ import annotations

from typing import Any

import pytest

from hal.errors import (
    CommsLost,
    DeviceError,
    DeviceTimeout,
    FrameDropped,
    LifecycleError,
    NotActiveError,
    NotConfiguredError,
    ProtectiveStop,
    StaleFrameError,
    TaskRefused,
    VacuumLost,
)
from hal.faults import FaultConfig
from hal.interfaces import Arm, Operator, RGBDCamera, Suction
from hal.lifecycle import Device, State


def lifecycle(dev: Device) -> State:
    """The device's lifecycle state (a call, so type checkers re-read it each time)."""
    return dev.lifecycle


class DeviceContract:
    """Lifecycle, refusals and generic faults, for any device."""

    read_method = "state"
    command_method = ""

    def make(self, **overrides: Any) -> Any:
        """A new, unconfigured device of this backend with these config fields."""
        raise NotImplementedError

    def advance(self, seconds: float) -> None:
        raise NotImplementedError

    def read(self, dev: Any) -> object:
        return getattr(dev, self.read_method)()

    def command(self, dev: Any) -> object:
        raise NotImplementedError

    # --- lifecycle ---------------------------------------------------------
    def test_lifecycle_runs_in_order_and_repeats(self) -> None:
        dev = self.make()
        assert lifecycle(dev) is State.UNCONFIGURED
        for _ in range(2):
            dev.configure()
            assert lifecycle(dev) is State.INACTIVE
            dev.activate()
            assert lifecycle(dev) is State.ACTIVE
            self.command(dev)
            dev.deactivate()
            dev.cleanup()
            assert lifecycle(dev) is State.UNCONFIGURED
        dev.shutdown()
        assert lifecycle(dev) is State.FINALIZED

    def test_transitions_out_of_order_raise_lifecycle_error(self) -> None:
        dev = self.make()
        with pytest.raises(LifecycleError):
            dev.activate()
        dev.configure()
        with pytest.raises(LifecycleError):
            dev.configure()
        with pytest.raises(LifecycleError):
            dev.deactivate()
        dev.shutdown()
        with pytest.raises(LifecycleError):
            dev.configure()

    def test_reads_need_configure(self) -> None:
        dev = self.make()
        with pytest.raises(NotConfiguredError):
            self.read(dev)

    def test_commands_refused_while_inactive(self) -> None:
        dev = self.make()
        dev.configure()
        with pytest.raises(NotActiveError):
            self.command(dev)
        dev.activate()
        self.command(dev)
        dev.deactivate()
        with pytest.raises(NotActiveError):
            self.command(dev)
        dev.shutdown()

    def test_context_manager_activates_and_shuts_down(self) -> None:
        with self.make() as dev:
            assert lifecycle(dev) is State.ACTIVE
            self.command(dev)
        assert lifecycle(dev) is State.FINALIZED

    def test_shutdown_from_any_state_is_safe(self) -> None:
        for steps in ([], ["configure"], ["configure", "activate"]):
            dev = self.make()
            for s in steps:
                getattr(dev, s)()
            dev.shutdown()
            dev.shutdown()
            assert lifecycle(dev) is State.FINALIZED

    # --- generic faults ----------------------------------------------------
    def test_failed_configure_leaves_device_reusable(self) -> None:
        dev = self.make(faults=FaultConfig(fail_on={"configure": 1}))
        with pytest.raises(DeviceError):
            dev.configure()
        assert lifecycle(dev) is State.UNCONFIGURED
        dev.configure()
        dev.activate()
        self.command(dev)
        dev.shutdown()

    def test_fail_on_activate_keeps_device_inactive(self) -> None:
        dev = self.make(faults=FaultConfig(fail_on={"activate": 1}))
        dev.configure()
        with pytest.raises(DeviceError):
            dev.activate()
        assert lifecycle(dev) is State.INACTIVE
        dev.activate()
        dev.shutdown()

    def test_read_timeout_raises_device_timeout(self) -> None:
        dev = self.make(faults=FaultConfig(timeout_on={self.read_method: 1}))
        with dev:
            with pytest.raises(DeviceTimeout) as info:
                self.read(dev)
            assert isinstance(info.value, TimeoutError)
            self.read(dev)  # the next read answers

    def test_comms_loss_persists_until_reconfigured(self) -> None:
        dev = self.make(faults=FaultConfig(comms_lost_after_calls=2))
        dev.configure()
        dev.activate()
        self.read(dev)
        self.read(dev)
        with pytest.raises(CommsLost):
            self.read(dev)
        with pytest.raises(CommsLost):
            self.command(dev)
        dev.deactivate()
        dev.cleanup()
        dev.configure()
        dev.activate()
        self.read(dev)
        dev.shutdown()


class CameraContract(DeviceContract):
    read_method = "read"

    def read(self, dev: Any) -> object:
        return dev.read()

    def command(self, dev: Any) -> object:
        return dev.read()

    def test_reads_need_configure(self) -> None:
        dev = self.make()
        with pytest.raises(NotConfiguredError):
            dev.read()

    def test_frames_are_aligned_timestamped_and_sequenced(self) -> None:
        with self.make() as cam:
            assert isinstance(cam, RGBDCamera)
            a = cam.read()
            self.advance(0.1)
            b = cam.read()
            k = a.intrinsics
            assert a.color.shape == (k.height, k.width, 3)
            assert a.depth_m.shape == (k.height, k.width)
            assert b.seq > a.seq
            assert b.t_s > a.t_s
            assert a.T_shelf_cam.shape == (4, 4)

    def test_read_latest_raises_when_the_stream_freezes(self) -> None:
        with self.make(freeze_after_frames=1) as cam:
            first = cam.read_latest(max_age_s=0.5)
            self.advance(0.2)
            assert cam.read_latest(max_age_s=0.5).seq == first.seq
            self.advance(0.5)
            with pytest.raises(StaleFrameError):
                cam.read_latest(max_age_s=0.5)

    def test_dropped_frames_raise_frame_dropped(self) -> None:
        with self.make(drop_every_n=2) as cam:
            cam.read()
            with pytest.raises(FrameDropped):
                cam.read()
            cam.read()


class ArmContract(DeviceContract):
    command_method = "move_joint"

    def command(self, dev: Any) -> object:
        q = dev.state().q_rad
        return dev.move_joint((q[0] + 0.05, *q[1:]))

    def wait_idle(self, arm: Arm, timeout_s: float = 30.0) -> None:
        waited = 0.0
        while arm.state().moving:
            assert waited < timeout_s, "arm never finished its motion"
            self.advance(0.05)
            waited += 0.05

    def test_motion_completes_and_reports_moving_meanwhile(self) -> None:
        with self.make() as arm:
            assert isinstance(arm, Arm)
            q0 = arm.state().q_rad
            self.command(arm)
            assert arm.state().moving
            self.wait_idle(arm)
            q1 = arm.state().q_rad
            assert q1[0] == pytest.approx(q0[0] + 0.05, abs=1e-6)

    def test_stop_halts_a_motion_and_works_while_inactive(self) -> None:
        with self.make() as arm:
            assert isinstance(arm, Arm)
            q = arm.state().q_rad
            arm.move_joint((q[0] + 1.0, *q[1:]))
            self.advance(0.3)
            arm.stop()
            stopped = arm.state().q_rad[0]
            self.advance(1.0)
            assert not arm.state().moving
            assert arm.state().q_rad[0] == pytest.approx(stopped)
            assert q[0] < stopped < q[0] + 1.0
            arm.deactivate()
            arm.stop()  # never raises for state

    def test_protective_stop_latches_until_reset(self) -> None:
        with self.make(protective_stop_after_motions=1) as arm:
            assert isinstance(arm, Arm)
            self.command(arm)
            self.wait_idle(arm)
            self.command(arm)
            self.wait_idle(arm)
            assert arm.state().fault == "ProtectiveStop"
            with pytest.raises(ProtectiveStop):
                arm.check()
            with pytest.raises(ProtectiveStop):
                self.command(arm)
            arm.reset_fault()
            arm.check()


class SuctionContract(DeviceContract):
    command_method = "on"

    def command(self, dev: Any) -> object:
        dev.on()
        dev.release()
        return None

    def grip_a_box(self, suction: Suction) -> None:
        raise NotImplementedError

    def test_vacuum_loss_drops_the_box_and_latches(self) -> None:
        with self.make(vacuum_loss_after_s=0.5) as suction:
            assert isinstance(suction, Suction)
            self.grip_a_box(suction)
            assert suction.state().holding
            self.advance(1.0)
            st = suction.state()
            assert not st.holding
            assert st.fault == "VacuumLost"
            with pytest.raises(VacuumLost):
                suction.check()
            with pytest.raises(VacuumLost):
                suction.on()
            suction.release()
            suction.reset_fault()
            suction.check()


class OperatorContract(DeviceContract):
    command_method = "say"

    def command(self, dev: Any) -> object:
        dev.say("box three please")
        return None

    def test_what_the_person_says_is_heard_once(self) -> None:
        with self.make() as op:
            assert isinstance(op, Operator)
            op.say("take the blue box")
            heard = op.heard()
            assert [u.text for u in heard] == ["take the blue box"]
            assert op.heard() == []

    def test_tasks_on_missing_boxes_are_refused(self) -> None:
        with self.make() as op:
            assert isinstance(op, Operator)
            with pytest.raises(TaskRefused):
                op.extract(999)
