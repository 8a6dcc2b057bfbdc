"""HAL contract suites: what every backend of a device must do, simulated or real.

A backend's test module subclasses the suite for its device and implements
``make(fault=None)``: a new, unconfigured device, healthy or set up to show one of
the faults in :data:`FAULTS` (a simulator sets its fault knobs; a real driver tells
its fake peer to misbehave); ``advance(seconds)`` (let device time pass: a SimClock
step for simulators, a real wait for drivers with fake peers); and the
``read``/``command`` hooks the generic tests use. The suites ask for nothing a real
backend cannot show. Every backend runs them; the simulator's own knobs have their
own tests (tests/hal/test_sim_devices.py).
"""

from __future__ import annotations

from typing import Any

import pytest

from hal.errors import (
    CommsLost,
    DeviceError,
    DeviceTimeout,
    LifecycleError,
    NotActiveError,
    NotConfiguredError,
    ProtectiveStop,
    StaleFrameError,
    TaskRefused,
    VacuumLost,
)
from hal.interfaces import Arm, Operator, RGBDCamera, Suction
from hal.lifecycle import Device, State
from hal.types import ActKind, PersonTask, RobotAct

#: The faults a backend must be able to show for the contract, by name.
FAULTS = {
    "configure_fails_once": "the first configure() fails (the peer is not there); then it works",
    "activate_fails_once": "the first activate() fails; then it works",
    "read_times_out_once": "the first read times out (DeviceTimeout); the next answers",
    "comms_lost_after_2_calls": "after two reads or commands the link drops until reconfigured",
    "stream_freezes_after_1_frame": "camera: after the first frame no new frame comes",
    "protective_stop_after_1_motion": "arm: the second motion ends in a protective stop",
    "vacuum_lost_after_0.5_s": "suction: a gripped box is lost half a second later",
}


def lifecycle(dev: Device) -> State:
    """The device's lifecycle state (a call, so type checkers re-read it each time)."""
    return dev.lifecycle


class DeviceContract:
    """Lifecycle, refusals and generic faults, for any device."""

    read_method = "state"
    command_method = ""

    def make(self, fault: str | None = None) -> Any:
        """A new, unconfigured device of this backend, healthy or showing ``fault``."""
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
        dev = self.make("configure_fails_once")
        with pytest.raises(DeviceError):
            dev.configure()
        assert lifecycle(dev) is State.UNCONFIGURED
        dev.configure()
        dev.activate()
        self.command(dev)
        dev.shutdown()

    def test_fail_on_activate_keeps_device_inactive(self) -> None:
        dev = self.make("activate_fails_once")
        dev.configure()
        with pytest.raises(DeviceError):
            dev.activate()
        assert lifecycle(dev) is State.INACTIVE
        dev.activate()
        dev.shutdown()

    def test_read_timeout_raises_device_timeout(self) -> None:
        dev = self.make("read_times_out_once")
        with dev:
            with pytest.raises(DeviceTimeout) as info:
                self.read(dev)
            assert isinstance(info.value, TimeoutError)
            self.read(dev)  # the next read answers

    def test_comms_loss_persists_until_reconfigured(self) -> None:
        dev = self.make("comms_lost_after_2_calls")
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
        with self.make("stream_freezes_after_1_frame") as cam:
            first = cam.read_latest(max_age_s=0.5)
            self.advance(0.2)
            assert cam.read_latest(max_age_s=0.5).seq == first.seq
            self.advance(0.5)
            with pytest.raises(StaleFrameError):
                cam.read_latest(max_age_s=0.5)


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
        with self.make("protective_stop_after_1_motion") as arm:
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
        with self.make("vacuum_lost_after_0.5_s") as suction:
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
    """The person as a station sees them: tasks and answers, what was heard, what was told.

    Beside ``make`` the backend implements ``person_says`` (the person speaks: a
    scripted line, or the station's microphone) and ``person_answers`` (Done / Can't).
    """

    command_method = "tell"

    def command(self, dev: Any) -> object:
        dev.tell(RobotAct(ActKind.REPORT, "Box 3 is off the shelf."))
        return None

    def person_says(self, op: Operator, text: str) -> None:
        raise NotImplementedError

    def person_answers(self, op: Operator, task: PersonTask, outcome: str) -> None:
        raise NotImplementedError

    def a_box(self) -> int:
        """A box the person can be asked about."""
        return 2

    def test_what_the_person_says_is_heard_once(self) -> None:
        with self.make() as op:
            assert isinstance(op, Operator)
            self.person_says(op, "take the blue box")
            heard = op.heard()
            assert [u.text for u in heard] == ["take the blue box"]
            assert op.heard() == []

    def test_a_task_is_open_until_the_person_answers_it(self) -> None:
        with self.make() as op:
            assert isinstance(op, Operator)
            task = op.give("extract", self.a_box())
            assert op.state().task == task
            assert op.state().answer_to(task.task_id) is None
            with pytest.raises(TaskRefused):
                op.give("hold", self.a_box())  # one task at a time
            self.person_answers(op, task, "cant")
            st = op.state()
            assert st.task is None
            answer = st.answer_to(task.task_id)
            assert answer is not None
            assert (answer.kind, answer.box_id, answer.outcome) == ("extract", self.a_box(), "cant")

    def test_a_withdrawn_task_ends_without_an_answer(self) -> None:
        with self.make() as op:
            assert isinstance(op, Operator)
            task = op.give("hold", self.a_box())
            assert op.withdraw() == task
            assert op.state().task is None
            assert op.state().answers == ()
            assert op.withdraw() is None

    def test_what_the_robot_tells_is_kept_with_its_kind(self) -> None:
        with self.make() as op:
            assert isinstance(op, Operator)
            op.tell(RobotAct(ActKind.INSTRUCTION, "Please take box 2 now.", box_id=2))
            op.show(2)
            op.show(None)
            told = op.state().told
            assert [(a.kind, a.box_id) for a in told] == [(ActKind.INSTRUCTION, 2)]

    def test_tasks_of_unknown_kinds_are_refused(self) -> None:
        with self.make() as op:
            assert isinstance(op, Operator)
            with pytest.raises(TaskRefused):
                op.give("juggle", self.a_box())
