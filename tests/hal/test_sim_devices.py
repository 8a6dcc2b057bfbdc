"""Behaviour of the simulated devices beyond the contract: timing, grips, the person."""

from __future__ import annotations

import numpy as np
import pytest

from core.frames import Frame, Pose
from hal.clock import SimClock
from hal.errors import FrameDropped, ProtectiveStop, TaskRefused, UnreachableError
from hal.kinematics import TOOL_INTO_SHELF
from hal.sim.arm import SimArm, SimArmConfig
from hal.sim.camera import ARM_SEGMENT, DepthNoiseConfig, SimCamera, SimCameraConfig
from hal.sim.operator import PersonScript, SimOperator, SimOperatorConfig
from hal.sim.runtime import SimRuntime
from hal.sim.suction import SimSuction, SimSuctionConfig


def _wait(arm: SimArm, clock: SimClock, timeout_s: float = 60.0) -> float:
    t0 = clock.now()
    while arm.state().moving:
        assert clock.now() - t0 < timeout_s
        clock.advance(0.02)
    return clock.now() - t0


def _max_tcp_speed(arm: SimArm, clock: SimClock, dt: float = 0.02) -> tuple[float, float]:
    """Run the current motion to its end: (seconds it took, highest TCP speed seen)."""
    t0, last, top = clock.now(), np.asarray(arm.state().tcp.position_m), 0.0
    while arm.state().moving:
        clock.advance(dt)
        p = np.asarray(arm.state().tcp.position_m)
        top, last = max(top, float(np.linalg.norm(p - last)) / dt), p
    return clock.now() - t0, top


def test_linear_moves_obey_the_tcp_speed_cap(runtime: SimRuntime, clock: SimClock) -> None:
    with SimArm(SimArmConfig(tcp_speed_cap_mps=0.25), runtime) as arm:
        start = arm.state().tcp.position_m
        goal = (start[0] + 0.5, start[1], start[2])
        arm.move_linear(Pose(goal, arm.state().tcp.quat_xyzw), speed_mps=1.0)
        took, top = _max_tcp_speed(arm, clock)
        assert took >= 0.5 / 0.25 + 0.25 - 0.02  # cruise at the cap plus the 1 m/s^2 ramps
        assert top <= 0.25 * 1.02
        assert np.allclose(arm.state().tcp.position_m, goal, atol=1e-3)


def test_joint_moves_obey_the_h2515_joint_speed_limits(
    runtime: SimRuntime, clock: SimClock
) -> None:
    with SimArm(SimArmConfig(tcp_speed_cap_mps=1.0), runtime) as arm:
        q = arm.state().q_rad
        arm.move_joint((q[0] + np.radians(80), *q[1:]))
        took, _ = _max_tcp_speed(arm, clock)
        assert took >= 0.8 + 0.3 - 0.02  # J1 is limited to 100 deg/s, 0.3 s to reach it
    with SimArm(SimArmConfig(tcp_speed_cap_mps=0.25), runtime) as arm:
        q = arm.state().q_rad
        arm.move_joint((q[0] - np.radians(80), *q[1:]))
        _, top = _max_tcp_speed(arm, clock)
        assert top <= 0.25 * 1.05  # in collaborative mode the TCP cap slows joint moves too


def test_unreachable_targets_are_refused(runtime: SimRuntime) -> None:
    with SimArm(SimArmConfig(), runtime) as arm, pytest.raises(UnreachableError):
        arm.move_linear(Pose((0.5, 2.5, 0.5), TOOL_INTO_SHELF))


def test_a_straight_line_that_leaves_the_reach_stops_the_arm_before_it_moves(
    runtime: SimRuntime, clock: SimClock
) -> None:
    # The end is reachable (an IK finds it), so the move is accepted at once; the line
    # from home to it passes too close to the base, found as the arm starts to move.
    cfg = SimArmConfig(calibration_error_m=0.0, calibration_error_deg=0.0, body=False)
    with SimArm(cfg, runtime) as arm:
        home = arm.state().q_rad
        arm.move_linear(Pose((0.29, -0.723, -0.196), TOOL_INTO_SHELF))
        clock.advance(0.05)
        with pytest.raises(ProtectiveStop, match="leaves the arm's reach"):
            arm.check()
        state = arm.state()
        assert state.q_rad == home
        assert not state.moving


def test_suction_grips_only_a_touched_face_and_pulls_the_box_out(
    runtime: SimRuntime, clock: SimClock
) -> None:
    with (
        SimArm(SimArmConfig(), runtime) as arm,
        SimSuction(SimSuctionConfig(), runtime, arm) as cup,
    ):
        box = runtime.world.pose(2).position_m
        face_y = box[1] - 0.155
        arm.move_linear(Pose((box[0], face_y - 0.05, box[2]), TOOL_INTO_SHELF))
        _wait(arm, clock)
        cup.on()
        assert not cup.state().holding  # 5 cm away from the face: nothing to grip
        arm.move_linear(Pose((box[0], face_y + 0.002, box[2]), TOOL_INTO_SHELF))
        _wait(arm, clock)
        assert cup.state().held_box == 2
        arm.move_linear(Pose((box[0], face_y - 0.35, box[2] + 0.02), TOOL_INTO_SHELF))
        _wait(arm, clock)
        assert cup.state().holding
        assert runtime.world.pose(2).position_m[1] < box[1] - 0.3  # the box came out with the cup
        cup.release()
        clock.advance(1.0)
        assert not cup.state().holding


def test_the_person_extracts_after_their_task_time(runtime: SimRuntime, clock: SimClock) -> None:
    with SimOperator(SimOperatorConfig(extract_s=4.0), runtime) as person:
        task = person.give("extract", 2)
        with pytest.raises(TaskRefused, match="busy"):
            person.give("hold", 1)
        clock.advance(3.9)
        assert 2 in runtime.world.box_ids()
        assert person.state().answer_to(task.task_id) is None
        clock.advance(0.2)
        st = person.state()
        assert 2 not in runtime.world.box_ids()
        assert st.task is None
        answer = st.answer_to(task.task_id)
        assert answer is not None
        assert (answer.kind, answer.box_id, answer.outcome) == ("extract", 2, "done")


def test_a_held_box_stays_when_its_support_goes(runtime: SimRuntime, clock: SimClock) -> None:
    with SimOperator(SimOperatorConfig(), runtime) as person:
        person.give("hold", 3)
        clock.advance(2.1)
        person.state()
        assert person.holding == 3
        z = runtime.world.pose(3).position_m[2]
        runtime.world.remove_box(1)  # pull the box below out from under it
        clock.advance(1.0)
        person.state()
        assert runtime.world.pose(3).position_m[2] == pytest.approx(z, abs=0.01)
        person.release_hold()
        clock.advance(1.0)
        person.state()
        assert runtime.world.pose(3).position_m[2] < z - 0.1  # let go: it falls


def test_pointing_puts_an_arm_in_the_camera_image(runtime: SimRuntime) -> None:
    with (
        SimOperator(SimOperatorConfig(), runtime) as person,
        SimCamera(SimCameraConfig(), runtime) as cam,
    ):
        cam.read()
        assert not (cam.truth() == ARM_SEGMENT).any()
        person.point_at(2)
        cam.read()
        arm_pixels = int((cam.truth() == ARM_SEGMENT).sum())
        assert arm_pixels > 500
        assert person.pointing_at == 2
        person.point_at(None)
        cam.read()
        assert not (cam.truth() == ARM_SEGMENT).any()


def test_pointing_at_a_box_at_either_side_keeps_the_arm_in_view_near_its_face(
    runtime: SimRuntime,
) -> None:
    world = runtime.world
    side_boxes = sorted(world.box_ids(), key=lambda b: world.pose(b).position_m[0])
    with (
        SimOperator(SimOperatorConfig(seed=3), runtime) as person,
        SimCamera(SimCameraConfig(), runtime) as cam,
    ):
        for box in (side_boxes[0], side_boxes[-1]):
            person.point_at(box)
            cam.read()
            assert int((cam.truth() == ARM_SEGMENT).sum()) > 1500
            assert person.gesture_m is not None
            tip, shoulder = person.gesture_m
            face_y = world.pose(box).position_m[1] - world.box_spec(box).size[1] / 2
            assert 0.04 < face_y - tip[1] < 0.21  # the hand stops short of the face
            middle = world.shelf.width / 2
            assert (shoulder[0] - tip[0]) * (middle - tip[0]) > 0  # from the middle's side
        person.point_at(None)
        assert person.gesture_m is None


def test_depth_noise_grows_with_distance_and_is_seeded(runtime: SimRuntime) -> None:
    with SimCamera(SimCameraConfig(seed=7), runtime) as a:
        fa = a.read()
        box = a.truth() == 2
    with SimCamera(SimCameraConfig(seed=7), runtime) as b:
        fb = b.read()
    exact = DepthNoiseConfig(subpixel_px=0.0, quantum_m=0.0)
    with SimCamera(SimCameraConfig(noise=exact), runtime) as c:
        clean = c.read().depth_m
    assert np.array_equal(fa.depth_m, fb.depth_m, equal_nan=True)
    err = (fa.depth_m - clean)[box]
    # D455 stereo model at 1.0-1.4 m: sigma 2.2-4.3 mm
    assert 0.0015 < float(np.std(err)) < 0.005
    near, far = clean[box] < 1.1, clean[box] > 1.25
    assert np.std(err[far]) > np.std(err[near])


def test_the_simulated_camera_drops_every_nth_frame_when_told(runtime: SimRuntime) -> None:
    with SimCamera(SimCameraConfig(drop_every_n=2), runtime) as cam:
        cam.read()
        with pytest.raises(FrameDropped):
            cam.read()
        cam.read()


def test_the_simulated_person_refuses_a_task_on_a_box_that_is_not_there(
    runtime: SimRuntime,
) -> None:
    with SimOperator(SimOperatorConfig(), runtime) as person:
        with pytest.raises(TaskRefused, match="no box 999"):
            person.give("extract", 999)
        with pytest.raises(TaskRefused, match="cannot see which box"):
            person.give("hold", 2, at_m=(0.9, -0.5, 1.5))


def test_the_scripted_person_reacts_to_the_act_kind_not_the_words(
    runtime: SimRuntime, clock: SimClock
) -> None:
    from hal.types import ActKind, RobotAct

    script = PersonScript(target=2, reaction_s=0.5, resume_after_s=1.0)
    with SimOperator(SimOperatorConfig(script=script), runtime) as person:
        person.tell(RobotAct(ActKind.POINT_REQUEST, "Zeig mir die Kiste."))
        clock.advance(0.6)
        person.state()
        assert person.pointing_at == 2
        assert [u.text for u in person.heard()] == [script.pointing_reply]
        person.tell(RobotAct(ActKind.ACK, "Please point at it, which one, do you mean, OK?"))
        clock.advance(0.6)
        person.state()
        assert person.pointing_at is None  # an acknowledgement: the arm comes down
        assert person.heard() == []
        person.tell(RobotAct(ActKind.RESUME_PROMPT, "..."))
        clock.advance(1.1)
        person.state()
        assert [u.text for u in person.heard()] == ["resume"]


def test_the_simulated_camera_reports_its_calibrated_pose_not_the_true_one(
    runtime: SimRuntime,
) -> None:
    import math

    for seed in (0, 1):
        cfg = SimCameraConfig(seed=seed, calibration_error_m=0.003, calibration_error_deg=0.2)
        with SimCamera(cfg, runtime) as cam:
            T = cam.read().T_shelf_cam
            R = T[:3, :3] @ cam.T_true[:3, :3].T
            angle = math.degrees(math.acos(min(1.0, (float(np.trace(R)) - 1) / 2)))
            assert np.linalg.norm(T[:3, 3] - cam.T_true[:3, 3]) == pytest.approx(0.003)
            assert angle == pytest.approx(0.2, abs=1e-6)
    exact = SimCameraConfig(calibration_error_m=0.0, calibration_error_deg=0.0)
    with SimCamera(exact, runtime) as cam:
        assert np.array_equal(cam.read().T_shelf_cam, cam.T_true)


def test_the_simulated_cup_goes_where_the_true_base_puts_it(runtime: SimRuntime) -> None:
    with SimArm(SimArmConfig(seed=5), runtime) as arm:
        reported = np.asarray(arm.state().tcp.position_m)
        true = arm.tcp_at(runtime.clock.now())[:3, 3]
        assert 0.0005 < np.linalg.norm(true - reported) < 0.01
    exact = SimArmConfig(calibration_error_m=0.0, calibration_error_deg=0.0)
    with SimArm(exact, runtime) as arm:
        reported = np.asarray(arm.state().tcp.position_m)
        assert np.allclose(arm.tcp_at(runtime.clock.now())[:3, 3], reported)


def test_the_arm_is_drawn_for_the_camera(runtime: SimRuntime, clock: SimClock) -> None:
    from hal.sim.camera import ROBOT_SEGMENT

    with (
        SimArm(SimArmConfig(), runtime) as arm,
        SimCamera(SimCameraConfig(), runtime) as cam,
    ):
        cam.read()
        parked = int((cam.truth() == ROBOT_SEGMENT).sum())
        box = runtime.world.pose(3).position_m  # the box on top of box 1
        arm.move_linear(Pose((box[0], box[1] - 0.3, box[2]), TOOL_INTO_SHELF))
        _wait(arm, clock)
        cam.read()
        reaching = int((cam.truth() == ROBOT_SEGMENT).sum())
    assert parked == 0  # home is out of the camera's view
    assert reaching > 2000


def test_a_link_that_runs_into_a_box_stops_the_arm_with_a_protective_stop(
    runtime: SimRuntime, clock: SimClock
) -> None:
    with SimArm(SimArmConfig(), runtime) as arm:
        box = runtime.world.pose(2).position_m
        arm.move_linear(Pose((box[0], box[1] - 0.3, box[2]), TOOL_INTO_SHELF))
        _wait(arm, clock)
        assert arm.state().fault is None
        # Straight on through the box: the wrist runs into it.
        arm.move_linear(Pose((box[0], box[1] + 0.12, box[2]), TOOL_INTO_SHELF))
        _wait(arm, clock)
        st = arm.state()
        assert st.fault == "ProtectiveStop"
        with pytest.raises(ProtectiveStop, match="collision: the wrist ran into box 2"):
            arm.check()
        assert st.tcp.position_m[1] < box[1] + 0.05  # stopped on the way in
        arm.reset_fault()
        home = arm.home_pose()
        arm.move_linear(Pose((box[0], box[1] - 0.4, box[2]), TOOL_INTO_SHELF))
        _wait(arm, clock)
        assert arm.state().fault is None  # backing out of a known contact is no new one
        assert home is not None


def test_an_arm_without_a_body_is_neither_drawn_nor_stopped(
    runtime: SimRuntime, clock: SimClock
) -> None:
    with SimArm(SimArmConfig(body=False), runtime) as arm:
        assert not runtime.robot_bodies
        box = runtime.world.pose(2).position_m
        arm.move_linear(Pose((box[0], box[1] + 0.12, box[2]), TOOL_INTO_SHELF))
        _wait(arm, clock)
        assert arm.state().fault is None


def test_a_bumped_camera_sees_the_shelf_shifted_but_reports_the_old_pose(
    runtime: SimRuntime,
) -> None:
    bumped = SimCameraConfig(bump_after_frames=1, bump_m=(0.05, 0.0, 0.0))
    with SimCamera(bumped, runtime) as cam:
        before, after = cam.read(), cam.read()
    assert np.array_equal(before.T_shelf_cam, after.T_shelf_cam)  # the calibration is kept

    def middle_col(f: Frame) -> float:  # of the near things: the shelf and its boxes
        return float(np.median(np.nonzero(np.isfinite(f.depth_m) & (f.depth_m < 1.3))[1]))

    # Moved 5 cm right, the camera sees the shelf move left in its image.
    assert middle_col(after) < middle_col(before) - 10


def test_a_cup_that_builds_no_seal_grips_nothing_that_time_only(
    runtime: SimRuntime, clock: SimClock
) -> None:
    with (
        SimArm(SimArmConfig(), runtime) as arm,
        SimSuction(SimSuctionConfig(no_seal_on=1), runtime, arm) as cup,
    ):
        box = runtime.world.pose(2).position_m
        arm.move_linear(Pose((box[0], box[1] - 0.155 + 0.002, box[2]), TOOL_INTO_SHELF))
        _wait(arm, clock)
        cup.on()
        clock.advance(0.5)
        assert not cup.state().holding  # on the face, and no seal
        cup.release()
        cup.on()
        clock.advance(0.5)
        assert cup.state().held_box == 2  # the second time it seals


def test_an_arm_whose_link_drops_stops_as_its_watchdog_would(
    runtime: SimRuntime, clock: SimClock
) -> None:
    from hal.errors import CommsLost
    from hal.faults import FaultConfig

    with SimArm(SimArmConfig(faults=FaultConfig(comms_lost_after_calls=1)), runtime) as arm:
        box = runtime.world.pose(2).position_m
        arm.move_linear(Pose((box[0], box[1] - 0.5, box[2]), TOOL_INTO_SHELF))
        assert arm.truly_moving()
        with pytest.raises(CommsLost):
            arm.state()  # the call after the move: the link drops
        clock.advance(0.2)
        assert not arm.truly_moving()
