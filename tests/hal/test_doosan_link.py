"""The DRL program's protocol, watchdog and limits, and the client's faults, on loopback.

Every test runs the shipped program (hal/doosan/drl/shelfmate_server.drl) on the
emulated controller; the raw-socket tests speak the wire protocol by hand.
"""

from __future__ import annotations

import os
import signal
import socket
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest

from core.frames import Pose
from hal.clock import RealClock
from hal.doosan.arm import DoosanArm, DoosanArmConfig
from hal.doosan.emulator.controller import EmulatedController, LinkFaults, with_settings
from hal.doosan.emulator.robot import EMERGENCY_STOP, RobotFaults
from hal.doosan.link import ControllerRefused
from hal.doosan.link_process import ProcessLink
from hal.doosan.protocol import Reply, decode, encode
from hal.doosan.units import matrix_to_posx, pose_to_posx, posx_to_matrix, posx_to_pose
from hal.errors import (
    CommsLost,
    ConfigError,
    DeviceTimeout,
    EmergencyStop,
    ProtectiveStop,
    UnreachableError,
)
from hal.kinematics import TOOL_INTO_SHELF


def wait_for(cond: Callable[[], bool], timeout_s: float = 2.0, what: str = "condition") -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.005)


@pytest.fixture
def start() -> Iterator[Callable[..., EmulatedController]]:
    started: list[EmulatedController] = []

    def _start(**kw: Any) -> EmulatedController:
        ctl = EmulatedController(**kw).start()
        started.append(ctl)
        return ctl

    yield _start
    for c in started:
        c.halt()


@pytest.fixture
def arms() -> Iterator[list[DoosanArm]]:
    made: list[DoosanArm] = []
    yield made
    for a in made:
        a.shutdown()


def arm_on(ctl: EmulatedController, made: list[DoosanArm], **kw: Any) -> DoosanArm:
    arm = DoosanArm(DoosanArmConfig(host="127.0.0.1", port=ctl.port, **kw), RealClock())
    made.append(arm)
    arm.configure()
    arm.activate()
    return arm


class Raw:
    """A hand-driven client: send bytes, read replies line by line."""

    def __init__(self, port: int) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=2.0)
        self.buf = b""

    def send(self, data: bytes) -> None:
        self.sock.sendall(data)

    def reply(self) -> Reply:
        while b"\n" not in self.buf:
            data = self.sock.recv(4096)
            if not data:
                raise ConnectionError("closed")
            self.buf += data
        line, self.buf = self.buf.split(b"\n", 1)
        return decode(line)

    def closed_within(self, timeout_s: float) -> bool:
        self.sock.settimeout(timeout_s)
        try:
            while self.sock.recv(4096):
                pass
        except TimeoutError:
            return False
        except OSError:
            return True
        return True

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def raw(start: Callable[..., EmulatedController]) -> Iterator[tuple[Raw, EmulatedController]]:
    ctl = start(settings={"WATCHDOG_MS": 2000})
    client = Raw(ctl.port)
    yield client, ctl
    client.close()


# --- framing ---------------------------------------------------------------------
def test_a_message_split_over_reads_is_answered_once(raw: tuple[Raw, EmulatedController]) -> None:
    client, _ = raw
    line = encode(7, "hb")
    client.send(line[:5])
    time.sleep(0.03)  # the program's read returns the first half alone
    client.send(line[5:])
    assert client.reply() == Reply(7, "ack", ())


def test_two_messages_in_one_read_are_both_answered(raw: tuple[Raw, EmulatedController]) -> None:
    client, _ = raw
    client.send(encode(1, "hb") + encode(2, "state"))
    assert client.reply().seq == 1
    second = client.reply()
    assert (second.seq, second.kind) == (2, "state")


def test_bad_checksum_and_unknown_command_get_err_and_the_link_stays(
    raw: tuple[Raw, EmulatedController],
) -> None:
    client, _ = raw
    client.send(b"3 hb *0000\n")
    bad = client.reply()
    assert (bad.seq, bad.kind, bad.args[0]) == (3, "err", "checksum")
    client.send(encode(4, "juggle"))
    unknown = client.reply()
    assert (unknown.seq, unknown.kind, unknown.args[0]) == (4, "err", "unknown")
    client.send(encode(5, "movel", 1.0, 2.0))  # too few numbers
    assert client.reply().args[0] == "args"
    client.send(encode(6, "hb"))
    assert client.reply() == Reply(6, "ack", ())


def test_an_oversized_line_gets_err_and_is_skipped(raw: tuple[Raw, EmulatedController]) -> None:
    client, _ = raw
    client.send(b"9 hb " + b"x" * 600)
    oversized = client.reply()
    assert (oversized.kind, oversized.args[0]) == ("err", "oversized")
    client.send(b"yyy\n" + encode(10, "hb"))  # the rest of the long line is dropped
    assert client.reply() == Reply(10, "ack", ())


def test_moves_are_refused_until_armed(raw: tuple[Raw, EmulatedController]) -> None:
    client, ctl = raw
    client.send(encode(1, "movej", *([0.0] * 6), *([10.0] * 6)))
    refused = client.reply()
    assert (refused.kind, refused.args[0]) == ("err", "not_armed")
    assert ctl.robot.check_motion() == 0


# --- limits on the controller --------------------------------------------------------
def test_the_controller_caps_tcp_speed_whatever_the_pc_asks(
    raw: tuple[Raw, EmulatedController],
) -> None:
    client, ctl = raw
    client.send(encode(1, "arm"))
    assert client.reply().kind == "ack"
    start = ctl.robot.posx()
    target = [start[0], start[1] + 200.0, *start[2:]]
    t0 = time.monotonic()
    client.send(encode(2, "movel", *target, 5000.0))  # 5 m/s asked
    assert client.reply().kind == "ack"
    wait_for(lambda: ctl.robot.check_motion() == 0, 5.0, "the move to end")
    took_s = time.monotonic() - t0
    assert took_s >= 0.2 / 0.25  # 200 mm at no more than 250 mm/s


def test_a_target_outside_the_workspace_is_refused(
    start: Callable[..., EmulatedController], arms: list[DoosanArm]
) -> None:
    ctl = start()
    arm = arm_on(ctl, arms)
    with pytest.raises(UnreachableError, match="workspace"):
        arm.move_linear(Pose((0.5, -0.95, 3.0), TOOL_INTO_SHELF))
    assert ctl.robot.check_motion() == 0


# --- watchdog ------------------------------------------------------------------------
def test_no_message_for_the_watchdog_time_stops_the_arm_and_drops_the_client(
    start: Callable[..., EmulatedController],
) -> None:
    ctl = start()
    client = Raw(ctl.port)
    client.send(encode(1, "arm"))
    assert client.reply().kind == "ack"
    client.send(encode(2, "movej", *_posj_plus(ctl, 40.0), *([20.0] * 6)))
    assert client.reply().kind == "ack"
    t_last = time.monotonic()
    assert client.closed_within(1.0)
    stops = [t for t, _ in ctl.robot.stops if t / 1e9 > t_last]
    assert stops, "the program never called stop()"
    assert 0.19 <= stops[0] / 1e9 - t_last <= 0.25
    assert ctl.robot.check_motion() == 0
    client.close()
    assert ctl.wait_listening(1.0)
    again = Raw(ctl.port)  # a new client starts disarmed
    again.send(encode(1, "state"))
    assert again.reply().args[3] == "0"
    again.close()


def _posj_plus(ctl: EmulatedController, deg: float) -> list[float]:
    q = ctl.robot.posj_deg()
    return [q[0] + deg, *q[1:]]


def test_a_second_client_is_refused_while_one_is_served(
    start: Callable[..., EmulatedController], arms: list[DoosanArm]
) -> None:
    ctl = start()
    arm = arm_on(ctl, arms)
    with pytest.raises(ConnectionRefusedError):
        socket.create_connection(("127.0.0.1", ctl.port), timeout=0.5)
    arm.check()
    assert arm.state().fault is None


# --- client faults ------------------------------------------------------------------
def test_the_link_dropping_mid_motion_stops_the_arm_and_latches_comms_lost(
    start: Callable[..., EmulatedController], arms: list[DoosanArm]
) -> None:
    ctl = start(link_faults=LinkFaults(drop_link_after_move_s=0.1))
    arm = arm_on(ctl, arms)
    q = arm.state().q_rad
    arm.move_joint((q[0] + 1.0, *q[1:]))
    wait_for(lambda: arm.link is not None and arm.link.lost is not None, 1.0, "CommsLost")
    with pytest.raises(CommsLost):
        arm.check()
    wait_for(lambda: ctl.robot.check_motion() == 0, 1.0, "the program to stop the arm")
    with pytest.raises(CommsLost):
        arm.move_joint(q)


def test_a_stalled_controller_is_comms_lost_within_the_client_timeout(
    start: Callable[..., EmulatedController], arms: list[DoosanArm]
) -> None:
    ctl = start(link_faults=LinkFaults(stall_after_move_s=0.05, stall_s=1.0))
    arm = arm_on(ctl, arms)
    q = arm.state().q_rad
    arm.move_joint((q[0] + 0.5, *q[1:]))
    t0 = time.monotonic()
    wait_for(lambda: arm.link is not None and arm.link.lost is not None, 1.0, "CommsLost")
    assert time.monotonic() - t0 <= 0.05 + 0.25 + 0.05
    assert "no message from the controller" in str(arm.link and arm.link.lost)


def test_a_lost_reply_times_out_and_a_late_one_is_ignored(
    start: Callable[..., EmulatedController], arms: list[DoosanArm]
) -> None:
    ctl = start(link_faults=LinkFaults(lose_replies_every=100))
    arm = arm_on(ctl, arms, reply_timeout_ms=100.0)
    link = arm.link
    assert link is not None
    timeouts = 0
    for _ in range(200):  # replies and heartbeats share the count: some hb goes unanswered
        try:
            link.request("hb")
        except DeviceTimeout:
            timeouts += 1
    assert timeouts >= 1
    link.request("hb")  # the link carries on


def test_late_replies_beyond_the_reply_timeout_raise_device_timeout(
    start: Callable[..., EmulatedController], arms: list[DoosanArm]
) -> None:
    ctl = start(link_faults=LinkFaults(reply_delay_ms=60.0))
    arm = arm_on(ctl, arms, reply_timeout_ms=300.0, client_timeout_ms=400.0)
    assert arm.link is not None
    arm.link.request("hb")  # 60 ms late is within 300 ms
    with pytest.raises(DeviceTimeout):
        arm.link.request("hb", timeout_s=0.01)
    arm.link.request("hb")


def test_an_err_reply_is_raised_and_nothing_moves(
    start: Callable[..., EmulatedController], arms: list[DoosanArm]
) -> None:
    ctl = start(link_faults=LinkFaults(err_reply_to="movej"))
    arm = arm_on(ctl, arms)
    q = arm.state().q_rad
    with pytest.raises(ControllerRefused, match="injected"):
        arm.move_joint((q[0] + 0.5, *q[1:]))
    assert ctl.robot.check_motion() == 0
    arm.move_joint((q[0] + 0.05, *q[1:]))  # the next one is accepted


def test_an_emergency_stop_mid_motion_latches_until_released_and_reset(
    start: Callable[..., EmulatedController], arms: list[DoosanArm]
) -> None:
    ctl = start(robot_faults=RobotFaults(estop_after_motions=0))
    arm = arm_on(ctl, arms)
    q = arm.state().q_rad
    arm.move_joint((q[0] + 0.5, *q[1:]))
    wait_for(lambda: ctl.robot.robot_state() == EMERGENCY_STOP, 3.0, "the e-stop")
    wait_for(lambda: arm.state().fault == "EmergencyStop", 1.0, "the latch")
    with pytest.raises(EmergencyStop):
        arm.check()
    arm.reset_fault()  # refused: the button is still pressed
    with pytest.raises(ProtectiveStop, match="release the emergency stop"):
        arm.check()
    ctl.robot.release_estop()
    arm.reset_fault()
    arm.check()


def test_a_wrong_tcp_offset_on_the_controller_refuses_to_configure(
    start: Callable[..., EmulatedController],
) -> None:
    ctl = start(settings={"TCP_OFFSET_MM": [0.0, 0.0, 120.0]})
    arm = DoosanArm(DoosanArmConfig(host="127.0.0.1", port=ctl.port), RealClock())
    with pytest.raises(ConfigError, match=r"TCP offset .*tcp_offset_mm"):
        arm.configure()
    arm.shutdown()


def test_no_controller_is_a_clear_comms_lost(arms: list[DoosanArm]) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    arm = DoosanArm(
        DoosanArmConfig(host="127.0.0.1", port=port, connect_timeout_s=0.2), RealClock()
    )
    with pytest.raises(CommsLost, match="cannot reach the DRL program"):
        arm.configure()


# --- config --------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("settings", "names"),
    [
        ({"port": 12345}, "port"),
        ({"valve_do": 17}, "valve_do"),
        ({"heartbeat_ms": 200.0}, "heartbeat_ms"),
        ({"tcp_speed_cap_mps": 0.5}, "tcp_speed_cap_mps"),
        ({"host": ""}, "host"),
    ],
)
def test_bad_config_names_the_key(settings: dict[str, Any], names: str) -> None:
    with pytest.raises(ConfigError, match=names):
        DoosanArmConfig(**settings)


def test_the_program_settings_block_rejects_unknown_names() -> None:
    with pytest.raises(ConfigError, match="WATCHDOG_SECONDS"):
        with_settings("A = 1\n# ---- end of settings ----\n", {"WATCHDOG_SECONDS": 1})


# --- units ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "abc",
    [
        (0.0, 0.0, 0.0),
        (90.0, 90.0, -90.0),
        (30.0, 180.0, 0.0),  # b = 180: gimbal lock
        (180.0, 180.0, 180.0),
        (-180.0, 90.0, 180.0),
        (45.0, 0.0, 45.0),  # b = 0: gimbal lock
        (10.0, 179.999, -20.0),
    ],
)
def test_posx_round_trips_through_a_matrix(abc: tuple[float, float, float]) -> None:
    posx = [100.0, -250.0, 1200.0, *abc]
    T = posx_to_matrix(posx)
    back = matrix_to_posx(T)
    np.testing.assert_allclose(back[:3], posx[:3], atol=1e-9)
    np.testing.assert_allclose(posx_to_matrix(back), T, atol=1e-9)


def test_shelf_poses_round_trip_through_the_base_frame() -> None:
    T_shelf_base = np.eye(4)
    T_shelf_base[:3, 3] = (0.5, -0.95, 0.40)
    pose = Pose((0.8, 0.1, 1.2), TOOL_INTO_SHELF)
    posx = pose_to_posx(pose, T_shelf_base)
    assert posx[:3] == pytest.approx([300.0, 1050.0, 800.0])
    back = posx_to_pose(posx, T_shelf_base)
    assert back.position_m == pytest.approx(pose.position_m)
    assert abs(float(np.dot(back.quat_xyzw, pose.quat_xyzw))) == pytest.approx(1.0)


def test_a_stop_racing_a_move_leaves_the_arm_stopped(
    start: Callable[..., EmulatedController], arms: list[DoosanArm]
) -> None:
    import threading

    ctl = start()
    arm = arm_on(ctl, arms)
    q = arm.state().q_rad
    for i in range(10):
        target = (q[0] + (0.4 if i % 2 == 0 else -0.4), *q[1:])
        mover = threading.Thread(target=arm.move_joint, args=(target,))
        mover.start()
        arm.stop()  # the kiosk's STOP while the tree is inside move_joint
        mover.join()
        time.sleep(0.1)
        assert ctl.robot.check_motion() == 0, f"race {i}: the arm moved on after stop()"


def test_non_finite_numbers_are_refused_on_both_sides(
    raw: tuple[Raw, EmulatedController],
    start: Callable[..., EmulatedController],
    arms: list[DoosanArm],
) -> None:
    client, ctl = raw
    client.send(encode(1, "arm"))
    assert client.reply().kind == "ack"
    p = ctl.robot.posx()
    client.send(encode(2, "movel", *p, float("nan")))
    refused = client.reply()
    assert (refused.kind, refused.args[0]) == ("err", "args")
    assert ctl.robot.check_motion() == 0
    arm = arm_on(start(), arms)
    with pytest.raises(ValueError, match="finite"):
        arm.move_linear(Pose((float("nan"), 0.0, 1.0), TOOL_INTO_SHELF))


def test_a_frozen_link_process_is_comms_lost_on_the_next_read(
    start: Callable[..., EmulatedController], arms: list[DoosanArm]
) -> None:
    arm = arm_on(start(), arms)
    link = arm.link
    assert isinstance(link, ProcessLink)
    assert link.pid is not None
    os.kill(link.pid, signal.SIGSTOP)
    try:
        time.sleep(0.6)  # nothing comes from the link process: nothing waits in the pipe
        with pytest.raises(CommsLost, match="no state from the link process"):
            link.latest()
    finally:
        os.kill(link.pid, signal.SIGCONT)
