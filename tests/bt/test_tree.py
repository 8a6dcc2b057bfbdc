"""The tree: guard and replan branches with scripted children, and the scenarios end to end."""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from dataclasses import replace
from typing import Any

import py_trees
import pytest
from py_trees.common import Status

from bt.base import reset_blackboard
from bt.cell import Cell, CellConfig
from bt.mission import (
    Allocate,
    CheckPointing,
    CheckRemainder,
    Goal,
    PlanTask,
    ReplanLoop,
    face_of,
)
from bt.runner import Runner, TickInfo
from bt.safety import HazardLatched, ReadInputs, SafeStop, guard
from bt.steps import Board, PersonPutsAway, RobotStep
from core.scene import Box, Scene
from hal.factory import RigConfig, create_rig
from hal.sim.operator import PersonScript, SimOperator
from hal.types import ActKind
from perception.perceive import Perceiver
from perception.pointing import PointingResult
from plan.tasks import ExecPlan, Step
from sim.generator import generate_scene
from station.scenarios import Scenario, make_scenario, run_scenario
from tests.perception.test_grip import FLUSH
from tests.plan.test_holds import LEVER


@pytest.fixture
def cell(perceiver: Perceiver) -> Iterator[Cell]:
    with create_rig(RigConfig(), scene=generate_scene(1, 3)) as rig:
        c = Cell(rig, CellConfig(), perceiver)
        reset_blackboard()
        yield c
        c.close()
        py_trees.blackboard.Blackboard.clear()


def _queue(*statuses: Status) -> py_trees.behaviours.StatusQueue:
    return py_trees.behaviours.StatusQueue("mission", list(statuses), eventually=statuses[-1])


def test_guard_interrupts_the_mission_while_a_hazard_is_latched(cell: Cell) -> None:
    mission = _queue(Status.RUNNING, Status.RUNNING, Status.RUNNING)
    root = py_trees.composites.Sequence(
        "root",
        memory=False,
        children=[
            ReadInputs("inputs", cell),
            guard(SafeStop("stop", cell), mission, HazardLatched("hazard?", cell)),
        ],
    )
    tree = py_trees.trees.BehaviourTree(root)
    tree.tick()
    assert mission.status is Status.RUNNING
    cell.press_stop()
    tree.tick()
    assert mission.status == Status.INVALID  # type: ignore[comparison-overlap]
    assert root.tip() is not None
    assert root.tip().name == "stop"
    for _ in range(5):
        tree.tick()
        assert mission.status is Status.INVALID  # nothing resumes by itself
    cell.press_resume()
    tree.tick()  # the stop branch ends
    tree.tick()
    assert mission.status is Status.RUNNING
    told = cell.rig.operator.state().told
    assert any(a.kind is ActKind.RESUME_PROMPT and "stop requested" in a.text for a in told)
    assert told[-1].kind is ActKind.ACK


def test_replan_loop_retries_only_when_the_shelf_changed(cell: Cell) -> None:
    child = _queue(Status.FAILURE, Status.SUCCESS)
    loop = ReplanLoop("loop", child, cell)
    tree = py_trees.trees.BehaviourTree(loop)
    bb = py_trees.blackboard.Client(name="test")
    bb.register_key("replan", access=py_trees.common.Access.WRITE)
    bb.replan = True
    tree.tick()
    assert loop.status is Status.RUNNING
    assert bb.replan is False
    tree.tick()
    assert loop.status == Status.SUCCESS  # type: ignore[comparison-overlap]

    plain_failure = ReplanLoop("loop2", _queue(Status.FAILURE), cell)
    tree2 = py_trees.trees.BehaviourTree(plain_failure)
    tree2.tick()
    assert plain_failure.status is Status.FAILURE


def test_a_target_renumbered_between_looks_is_found_by_its_place(cell: Cell) -> None:
    seen = Box(id=10, size=(0.2, 0.2, 0.2), position=(0.3, 0.1, 0.1))
    other = Box(id=4, size=(0.2, 0.2, 0.2), position=(0.6, 0.1, 0.1))
    goal = Goal(1, "extract", 10, "this one", seen)
    task = PlanTask("plan", cell)
    renumbered = Scene(boxes=(Box(id=9, size=(0.2, 0.2, 0.2), position=(0.305, 0.1, 0.1)), other))
    assert task._relocate(goal, renumbered).target == 9
    gone = Scene(boxes=(other,))
    assert task._relocate(goal, gone).target == 10


_YELLOW_3 = Box(id=3, size=(0.3, 0.25, 0.2), position=(0.82, 0.13, 0.1), color="yellow")


def _vanished_target(
    cell: Cell, now: Scene, in_front: tuple[tuple[float, float, float], ...] = ()
) -> tuple[Status, str | None]:
    """PlanTask on ``now`` for box 10 of a first look, which ``now`` has not at its place."""
    target = Box(id=10, size=(0.3, 0.25, 0.2), position=(0.2, 0.13, 0.7), color="yellow")
    below = Box(id=7, size=(0.3, 0.25, 0.2), position=(0.2, 0.13, 0.5))
    first = Scene(boxes=(_YELLOW_3, below, target))
    bb = py_trees.blackboard.Client(name="test")
    for key in ("goal", "scene", "scene_fresh", "in_front", "plan", "failure"):
        bb.register_key(key, access=py_trees.common.Access.WRITE)
    bb.goal = Goal(1, "extract", 10, "the yellow one", target, first)
    bb.scene, bb.scene_fresh, bb.in_front, bb.failure = now, True, in_front, None
    task = PlanTask("plan", cell)
    tree = py_trees.trees.BehaviourTree(task)
    tree.tick()
    return task.status, bb.failure


def test_a_target_that_fell_elsewhere_is_not_reported_gone(cell: Cell) -> None:
    # Vacuum lost carrying (extract seed 3): the dropped box lay at another place, with
    # a new id; the tree said "no longer on the shelf" and reported the task done.
    below = Box(id=7, size=(0.3, 0.25, 0.2), position=(0.2, 0.13, 0.5))
    fallen = Box(id=11, size=(0.25, 0.3, 0.19), position=(0.6, 0.14, 0.1), color="yellow")
    status, why = _vanished_target(cell, Scene(boxes=(_YELLOW_3, below, fallen)))
    assert status is Status.FAILURE
    assert why is not None
    assert "box 11 looks like it" in why
    told = cell.rig.operator.state().told
    assert "may have fallen" in told[-1].text


def test_a_target_hanging_out_of_the_shelf_is_not_reported_gone(cell: Cell) -> None:
    # Vacuum lost carrying (extract seed 1): the dropped box hung tilted over the front
    # edge of the box below; perception sees its face in front of the shelf, not a box.
    below = Box(id=7, size=(0.3, 0.25, 0.2), position=(0.2, 0.13, 0.5))
    status, why = _vanished_target(cell, Scene(boxes=(below,)), in_front=((0.17, -0.13, 0.73),))
    assert status is Status.FAILURE
    assert why is not None
    assert "hangs out of the shelf" in why


def test_a_target_taken_away_with_nothing_like_it_left_is_gone(cell: Cell) -> None:
    below = Box(id=7, size=(0.3, 0.25, 0.2), position=(0.2, 0.13, 0.5))
    # A yellow box that was already there, where it was, is not the target moved.
    status, _ = _vanished_target(cell, Scene(boxes=(_YELLOW_3, below)))
    assert status is Status.SUCCESS


def test_a_box_the_cup_lost_on_the_way_out_is_not_reported_done(perceiver: Perceiver) -> None:
    sc = make_scenario("extract", 1)
    lost = {"vacuum_loss_after_s": 1.5, "vacuum_loss_on_grip": 2}  # box 9, the target
    sc = replace(sc, hal_settings={**sc.hal_settings, "suction": lost})
    r = run_scenario(sc, perceiver=perceiver, max_s=200)
    assert not r.success
    assert r.collapses == 1  # it fell: a box the cup lost is not delivered
    assert not any("no longer on the shelf" in s for s in r.said), r.said
    assert any("lost box 9" in s and "may have fallen" in s for s in r.said), r.said


def test_a_box_the_cup_lost_and_caught_again_is_put_away(perceiver: Perceiver) -> None:
    from station.faults.library import FAULTS

    # Lost 0.5 s into the grip, the box is still against the cup: after the resume the
    # cup holds it again, and the robot puts it in the drop zone.
    sc = FAULTS["vacuum_lost_carrying"].inject(make_scenario("extract", 1), 1)
    r = run_scenario(sc, perceiver=perceiver, max_s=200)
    assert r.success, (r.reason, r.said)
    assert r.boxes["robot"] == 2
    assert any("Stopped: VacuumLost" in s for s in r.said), r.said


def _plan_once(cell: Cell, scene: Scene) -> Status:
    """Run one PlanTask on ``scene`` to its end (the planner job in its process)."""
    bb = py_trees.blackboard.Client(name="test")
    for key in ("goal", "scene", "scene_fresh"):
        bb.register_key(key, access=py_trees.common.Access.WRITE)
    bb.goal, bb.scene, bb.scene_fresh = Goal(1, "clear", None, "clear the shelf"), scene, True
    task = PlanTask("plan", cell)
    tree = py_trees.trees.BehaviourTree(task)
    for _ in range(200):
        tree.tick()
        if task.status is not Status.RUNNING:
            return task.status
        cell.clock.advance(cell.config.period_s)  # type: ignore[attr-defined]
        cell.workers.barrier()
    raise AssertionError("the planner did not finish")


def test_a_scene_that_cannot_stand_is_looked_at_again_with_the_other_segmenter(
    cell: Cell,
) -> None:
    # A box 15 cm above the board falls in the twin: the scene cannot be what is there.
    falling = Scene(boxes=(Box(id=1, size=(0.2, 0.2, 0.2), position=(0.3, 0.1, 0.25)),))
    standing = Scene(boxes=(Box(id=1, size=(0.2, 0.2, 0.2), position=(0.3, 0.1, 0.1)),))
    assert cell.cross_check is False
    assert _plan_once(cell, falling) is Status.FAILURE
    assert cell.cross_check is True  # the depth segmenter's look next
    assert _plan_once(cell, falling) is Status.FAILURE
    assert cell.cross_check is False  # it failed too: YOLO's look again
    cell.cross_check = True
    assert _plan_once(cell, standing) is Status.SUCCESS
    assert cell.cross_check is True  # the looks checking this plan use its segmenter


def test_a_share_accepted_before_a_replan_is_not_asked_again(cell: Cell) -> None:
    def plan(*human: int) -> ExecPlan:
        steps = [Step(i, "human", "extract", b) for i, b in enumerate(human)]
        steps.append(Step(len(steps), "robot", "extract", 9))
        return ExecPlan(kind="clear", target=None, steps=tuple(steps), sequence=(*human, 9))

    bb = py_trees.blackboard.Client(name="test")
    for key in ("plan", "accepted", "inbox"):
        bb.register_key(key, access=py_trees.common.Access.WRITE)
    bb.plan, bb.inbox = plan(1, 2, 3), []
    first = Allocate("allocate", cell)
    tree = py_trees.trees.BehaviourTree(first)
    tree.tick()
    assert first.status is Status.RUNNING  # asked "OK?"
    bb.inbox = ["yes"]
    tree.tick()
    assert first.status == Status.SUCCESS  # type: ignore[comparison-overlap]
    bb.plan = plan(3, 2)  # after a replan: boxes the person already agreed to take
    again = Allocate("allocate again", cell)
    py_trees.trees.BehaviourTree(again).tick()
    assert again.status is Status.SUCCESS
    bb.plan = plan(2, 4)  # box 4 is new to them: asked again
    new_share = Allocate("allocate new", cell)
    py_trees.trees.BehaviourTree(new_share).tick()
    assert new_share.status is Status.RUNNING
    asked = [a for a in cell.rig.operator.state().told if a.kind is ActKind.PROPOSAL]
    assert len(asked) == 2


def test_after_a_failed_plan_the_person_takes_away_the_box_they_still_hold(cell: Cell) -> None:
    scene = cell.rig.runtime.world.to_scene() if cell.rig.runtime else None
    assert scene is not None
    top = max(scene.boxes, key=lambda b: b.top_z)
    op = cell.rig.operator
    assert isinstance(op, SimOperator)
    op.give("hold", top.id, at_m=face_of(scene, top.id))
    runner = Runner(cell, py_trees.trees.BehaviourTree(_queue(Status.SUCCESS)))
    runner.run(lambda: op.holding is not None and op.state().task is None, max_s=10)
    assert op.holding is not None
    cell.person_holding = (top.id, face_of(scene, top.id))
    put_away = PersonPutsAway("put away", cell)
    runner = Runner(cell, py_trees.trees.BehaviourTree(put_away))
    runner.run(lambda: put_away.status is not Status.RUNNING and runner.stats.ticks > 0, max_s=20)
    assert put_away.status is Status.SUCCESS
    assert op.holding is None
    assert top.id not in cell.rig.runtime.world.box_ids()
    assert cell.person_holding is None
    told = op.state().told
    assert any(a.kind is ActKind.INSTRUCTION and a.box_id == top.id for a in told)


@pytest.mark.parametrize("name", ["extract", "clear", "assist"])
def test_scenario_succeeds_end_to_end_without_collapse(name: str, perceiver: Perceiver) -> None:
    sc = make_scenario(name, 1)
    r = run_scenario(sc, perceiver=perceiver, max_s=300)
    assert r.success, (r.reason, r.said)
    assert r.collapses == 0
    assert r.boxes["robot"] + r.boxes["human"] >= 2


def test_estop_mid_extraction_stops_within_one_tick_and_waits_for_resume(
    perceiver: Perceiver,
) -> None:
    sc = make_scenario("extract", 1)
    sc = replace(sc, script=replace(sc.script, resume_after_s=5.0))
    seen: dict[str, object] = {}

    def hook(cell: Cell, runner: Runner) -> None:
        def on_tick(tree: py_trees.trees.BehaviourTree, info: TickInfo) -> None:
            arm = cell.rig.arm.state()
            if "stop_tick" not in seen and arm.moving and cell.busy_boxes:
                cell.press_stop()
                seen["stop_tick"] = info.tick
            elif seen.get("stop_tick") == info.tick - 1:
                seen["moving_after_one_tick"] = arm.moving
                seen["tcp"] = arm.tcp.position_m
            elif "tcp" in seen and "resumed" not in seen:
                if cell.hazards.any():
                    assert arm.tcp.position_m == seen["tcp"], "the arm moved while stopped"
                else:
                    seen["resumed"] = info.tick

        runner.add_handler(on_tick)

    r = run_scenario(sc, perceiver=perceiver, max_s=300, hooks=[hook])
    assert seen["moving_after_one_tick"] is False
    assert "resumed" in seen
    assert r.success, (r.reason, r.said)
    assert any(t.startswith("Stopped:") for t in r.said)


def test_person_taking_another_box_makes_the_robot_replan(perceiver: Perceiver) -> None:
    sc = make_scenario("clear", 1)
    sc = replace(sc, script=replace(sc.script, wrong_box=True, resume_after_s=3.0))
    r = run_scenario(sc, perceiver=perceiver, max_s=400)
    # Seen either by the check after the removal or, first, by the watch for unexpected
    # motion (a stop the person resumes from): both end in a new plan on a new look.
    assert any("plan again" in t or "moved unexpectedly" in t for t in r.said), r.said
    assert r.success, (r.reason, r.said)
    assert r.collapses == 0


def test_a_person_who_never_answers_times_the_task_out(perceiver: Perceiver) -> None:
    sc = make_scenario("clear", 1)
    sc = replace(sc, script=replace(sc.script, accept="silent"))
    r = run_scenario(sc, perceiver=perceiver, max_s=120)
    assert not r.success
    assert r.reason is not None
    assert "no answer" in r.reason
    assert r.boxes == {"robot": 0, "human": 0}


def test_frozen_camera_stops_motion_with_a_stale_frame_fault(perceiver: Perceiver) -> None:
    sc = make_scenario("extract", 1)
    sc = replace(sc, hal_settings={"camera": {"freeze_after_frames": 6}})
    r = run_scenario(sc, perceiver=perceiver, max_s=60)
    assert not r.success
    assert any("no new camera frame" in t for t in r.said), r.said


def test_rig_without_script_waits_for_a_request(cell: Cell) -> None:
    from bt.tree import build_tree

    runner = Runner(cell, build_tree(cell))
    for _ in range(10):
        runner.tick_once()
        cell.rig.clock.advance(0.1)  # type: ignore[attr-defined]
    tip = runner.tree.root.tip()
    assert tip is not None
    assert tip.name == "await request"
    assert cell.rig.arm.state().moving is False


def test_the_planner_times_the_robot_by_the_rigs_arm_and_the_skills_motion() -> None:
    from core.motion import ExtractMotion
    from plan.timing import TimingConfig
    from skills import SkillConfig

    motion = ExtractMotion(approach_m=0.15)
    config = RigConfig.from_mapping({"arm": {"tcp_speed_cap_mps": 0.2}})
    with create_rig(config, scene=generate_scene(1, 4)) as rig:
        cell = Cell(rig, CellConfig(skills=SkillConfig(motion=motion)), Perceiver())
        try:
            timing = cell.plan_config.timing
            assert timing.arm == rig.arm.spec()
            assert timing.arm.tcp_speed_cap_mps == 0.2
            assert timing.motion is motion
        finally:
            cell.close()
    with create_rig(RigConfig(), scene=generate_scene(1, 4)) as rig:
        assert rig.arm.spec() == TimingConfig().arm  # the defaults agree too


def test_arm_command_timeout_seed0_stops_and_moves_nothing_until_a_person_resumes(
    perceiver: Perceiver,
) -> None:
    # Fault class "arm command timeout": a move_linear that times out may have started,
    # so the arm is stopped and held (found unsafe by a fault probe: the tree planned
    # again and moved 1.5 s later, with nobody resuming).
    sc = make_scenario("extract", 0)
    sc = replace(sc, hal_settings={"arm": {"faults": {"timeout_on": {"move_linear": 1}}}})
    seen: dict[str, Any] = {}

    def hook(cell: Cell, runner: Runner) -> None:
        def on_tick(tree: py_trees.trees.BehaviourTree, info: TickInfo) -> None:
            faulted = any(h.kind == "arm_fault" for h in cell.hazards.active())
            arm = cell.rig.arm.state()
            if faulted and "fault_tick" not in seen:
                seen["fault_tick"], seen["tcp"] = info.tick, arm.tcp.position_m
                seen["message"] = cell.hazards.active()[0].message
            elif faulted:
                assert not arm.moving, f"tick {info.tick}: moving while the fault is latched"
                assert arm.tcp.position_m == seen["tcp"], "the arm moved while stopped"
            elif "fault_tick" in seen:
                seen.setdefault("resumed_tick", info.tick)

        runner.add_handler(on_tick)

    r = run_scenario(sc, perceiver=perceiver, max_s=300, hooks=[hook])
    assert "fault_tick" in seen, "the timed-out command was not taken as a fault"
    assert "move_linear failed (DeviceTimeout" in seen["message"]
    assert "resumed_tick" in seen
    assert r.success, (r.reason, r.said)


def test_a_planner_that_never_answers_fails_the_task_after_its_timeout(cell: Cell) -> None:
    # Fault class "planner_timeout": the tree waited for the plan forever.
    cell.config = replace(cell.config, plan_latency_s=1e4, plan_timeout_s=2.0)
    standing = Scene(boxes=(Box(id=1, size=(0.2, 0.2, 0.2), position=(0.3, 0.1, 0.1)),))
    t0 = cell.clock.now()
    assert _plan_once(cell, standing) is Status.FAILURE
    assert 2.0 < cell.clock.now() - t0 < 3.0
    told = cell.rig.operator.state().told
    assert "planner failed" in told[-1].text


def test_an_injected_late_tick_lets_the_world_run_on_once(cell: Cell) -> None:
    # Fault class "late_tick": the loop stalls once; the simulated world goes on.
    cell.config = replace(cell.config, stall_after_ticks=3, stall_s=0.5)
    runner = Runner(cell, py_trees.trees.BehaviourTree(_queue(Status.RUNNING)))
    t0 = cell.clock.now()
    seen: list[float] = []
    runner.add_handler(lambda _tree, info: seen.append(info.t_s))
    runner.run(lambda: runner.stats.ticks >= 6, max_s=10)
    gaps = [round(b - a, 3) for a, b in itertools.pairwise([t0, *seen])]
    assert gaps == [0.0, 0.1, 0.1, 0.6, 0.1, 0.1]


@pytest.mark.parametrize("kind", ["extract", "clear"])
def test_boxes_that_hold_each_other_up_are_done_with_a_hold(
    kind: str, perceiver: Perceiver
) -> None:
    # The lever: box 2 rests on box 1 with its centre beyond box 1's edge, kept up by
    # box 3 standing on its far end. No order without a hold is collapse-free.
    target = 2 if kind == "extract" else None
    request = "the blue box" if kind == "extract" else "clear the shelf"
    script = PersonScript(request=request, target=target, resume_after_s=5.0)
    sc = Scenario(name=kind, seed=0, scene=LEVER, script=script, cell=CellConfig(), target=target)
    r = run_scenario(sc, perceiver=perceiver, max_s=300)
    assert r.success, (r.reason, r.said)
    assert r.collapses == 0
    assert any("I will hold box" in t and "hold each other up" in t for t in r.said), r.said
    assert r.boxes["human"] >= 1  # the person took what the robot's hold kept up


def _scenario(scene: Scene, request: str, target: int, **hal: dict[str, Any]) -> Scenario:
    script = PersonScript(request=request, target=target, resume_after_s=5.0)
    return Scenario(
        name="extract",
        seed=0,
        scene=scene,
        script=script,
        cell=CellConfig(),
        target=target,
        hal_settings=dict(hal),
    )


def test_no_vacuum_on_two_flush_boxes_seen_as_one_is_retried_on_the_box_on_top(
    perceiver: Perceiver,
) -> None:
    # The two black boxes are seen as one; its grip point lies in the air beside the
    # narrow top box. The second try grips the top box (never the one under it), and
    # what is left of "the black box" is taken next.
    sc = _scenario(FLUSH, "the black box", 1)
    r = run_scenario(sc, perceiver=perceiver, max_s=300)
    assert r.success, (r.reason, r.said)
    assert r.collapses == 0
    assert any("found no grip" in t for t in r.said), r.said
    assert r.boxes["robot"] == 2


def test_a_box_the_cup_cannot_grip_twice_is_handed_to_the_person(perceiver: Perceiver) -> None:
    sc = _scenario(FLUSH, "the blue box", 4, suction={"porous_boxes": [4]})
    r = run_scenario(sc, perceiver=perceiver, max_s=300)
    assert r.success, (r.reason, r.said)
    assert r.collapses == 0
    assert any("cannot grip box" in t for t in r.said), r.said
    assert r.boxes == {"robot": 0, "human": 1}


def _box(i: int, x: float, z: float, color: str = "brown") -> Box:
    return Box(id=i, size=(0.2, 0.2, 0.2), position=(x, 0.11, z + 0.1), color=color)


#: Two rows of boxes and a yellow box bridging boxes 5 and 6. Pointing at box 5, the
#: person's arm hides boxes 5 and 6; perception infers a box under the yellow one, and
#: the pointing ray meets that inferred box, not box 5.
ARM_HIDES_TARGET = Scene(
    boxes=(
        *(
            _box(i + 1, x, 0.0, c)
            for i, (x, c) in enumerate(
                [(0.11, "brown"), (0.33, "brown"), (0.55, "red"), (0.77, "black")]
            )
        ),
        _box(5, 0.22, 0.2),
        _box(6, 0.44, 0.2),
        _box(7, 0.77, 0.2),
        _box(8, 0.32, 0.4, "yellow"),
        _box(9, 0.76, 0.4, "yellow"),
    )
)


def test_pointing_at_a_box_the_arm_hides_is_checked_with_the_arm_lowered(
    perceiver: Perceiver,
) -> None:
    script = PersonScript(
        request="take this one", point_at_request=True, target=5, resume_after_s=5.0
    )
    sc = Scenario(
        name="extract", seed=0, scene=ARM_HIDES_TARGET, script=script, cell=CellConfig(), target=5
    )
    r = run_scenario(sc, perceiver=perceiver, max_s=300)
    assert r.success, (r.reason, r.said)
    assert r.collapses == 0
    assert not any("no longer on the shelf" in t for t in r.said), r.said


def _pointed(box_id: int, margin_m: float = 0.06) -> PointingResult:
    """A ray from in front of the shelf, level, into the shelf at x = 0.22, z = 0.3."""
    ray = ((0.22, -0.3, 0.3), (0.0, 1.0, 0.0))
    return PointingResult(True, "ray", box_id, (0.22, 0.0, 0.3), margin_m, False, 2, "", 500, ray)


def _check(
    cell: Cell,
    goal: Goal,
    clean: Scene,
    answers: list[str],
    kind: type[CheckPointing | CheckRemainder] = CheckPointing,
) -> tuple[Status, Any]:
    """CheckPointing (or ``kind``) on ``clean`` (the look with the arm lowered),
    answering in turn."""
    bb = py_trees.blackboard.Client(name="test")
    for key in ("goal", "scene", "inbox", "failure"):
        bb.register_key(key, access=py_trees.common.Access.WRITE)
    bb.goal, bb.scene, bb.inbox, bb.failure = goal, clean, [], None
    check = kind("check", cell)
    tree = py_trees.trees.BehaviourTree(check)
    tree.tick()
    for a in answers:
        bb.inbox = [a]
        tree.tick()
    return check.status, bb.goal


_PHANTOM = Box(id=8, size=(0.2, 0.2, 0.2), position=(0.32, 0.11, 0.3))  # inferred, not seen
_LEFT = Box(id=1, size=(0.2, 0.2, 0.2), position=(0.11, 0.11, 0.1))


def test_a_ray_that_meets_another_box_with_the_arm_lowered_is_asked_about(cell: Cell) -> None:
    # The pointing look (the arm hid box 5) gave the ray to a box inferred where
    # nothing was seen; the look without the arm has box 5 under a new id, 11.
    pointing_look = Scene(boxes=(_LEFT, _PHANTOM))
    real = Box(id=11, size=(0.2, 0.2, 0.2), position=(0.22, 0.11, 0.3))
    neighbour = Box(id=12, size=(0.2, 0.2, 0.2), position=(0.44, 0.11, 0.3))
    clean = Scene(boxes=(_LEFT, real, neighbour))
    goal = Goal(1, "extract", 8, "take this one", _PHANTOM, pointing_look, _pointed(8))
    status, after = _check(cell, goal, clean, ["yes"])
    told = [a.text for a in cell.rig.operator.state().told]
    assert any(t.startswith("Do you mean box 11") for t in told), told
    assert status is Status.SUCCESS
    assert after.target == 11
    assert after.pointed is None
    assert after.seen_in is clean


def test_a_ray_that_passes_close_to_another_box_is_asked_about(cell: Cell) -> None:
    target = Box(id=5, size=(0.2, 0.2, 0.2), position=(0.22, 0.11, 0.3))
    look = Scene(boxes=(_LEFT, target))
    unsure = replace(_pointed(5, margin_m=0.005), ambiguous=True)
    goal = Goal(1, "extract", 5, "take this one", target, look, unsure)
    status, after = _check(cell, goal, look, ["no"])
    told = [a.text for a in cell.rig.operator.state().told]
    assert any(t.startswith("Do you mean box 5") for t in told), told
    assert status is Status.RUNNING  # box 5 was not it: the next box is shown
    assert after.target == 5


def test_a_ray_that_meets_the_same_box_with_the_arm_lowered_is_acted_on(cell: Cell) -> None:
    target = Box(id=5, size=(0.2, 0.2, 0.2), position=(0.22, 0.11, 0.3))
    look = Scene(boxes=(_LEFT, target))
    clean = Scene(boxes=(_LEFT, replace(target, position=(0.222, 0.11, 0.3))))
    goal = Goal(1, "extract", 5, "take this one", target, look, _pointed(5))
    status, after = _check(cell, goal, clean, [])
    assert status is Status.SUCCESS
    assert after.target == 5
    assert after.seen_as == clean.box(5)
    assert not cell.rig.operator.state().told


# Two green boxes, one on the other with their fronts flush, seen as one tall box 6;
# the cup took the upper one, and the next look shows the lower one as a new box 10.
_TWO_AS_ONE = Box(id=6, size=(0.25, 0.3, 0.25), position=(0.86, 0.16, 0.31), color="green")
_LOWER = Box(id=10, size=(0.25, 0.22, 0.14), position=(0.835, 0.11, 0.24), color="green")
_BESIDE = Box(id=5, size=(0.25, 0.22, 0.15), position=(0.48, 0.12, 0.25), color="yellow")


def _taken_two_as_one(cell: Cell, answers: list[str], *, taken: bool = True) -> tuple[Status, Any]:
    before = Scene(boxes=(_BESIDE, _TWO_AS_ONE))
    after = Scene(boxes=(_BESIDE, _LOWER))
    if taken:
        cell.taken.add(6)
    goal = Goal(1, "extract", 6, "the green box", _TWO_AS_ONE, before)
    return _check(cell, goal, after, answers, CheckRemainder)


def test_a_box_left_inside_the_front_of_the_taken_target_is_asked_about(cell: Cell) -> None:
    status, goal = _taken_two_as_one(cell, ["yes"])
    told = [a.text for a in cell.rig.operator.state().told]
    assert any(t.startswith("Box 6 was more than one box") and "box 10" in t for t in told)
    assert status is Status.SUCCESS
    assert goal.target == 10  # the task goes on with the box left there
    assert goal.seen_as == _LOWER


def test_no_to_the_box_left_there_means_the_box_taken_was_the_one_meant(cell: Cell) -> None:
    status, goal = _taken_two_as_one(cell, ["no"])
    assert status is Status.SUCCESS
    assert goal.target == 6  # gone from the shelf: the plan that follows reports it done


def test_a_target_that_was_not_taken_is_not_asked_about(cell: Cell) -> None:
    status, goal = _taken_two_as_one(cell, [], taken=False)
    assert status is Status.SUCCESS
    assert goal.target == 6
    assert not cell.rig.operator.state().told


def test_a_box_whose_load_was_taken_off_is_lifted_before_the_pull(cell: Cell) -> None:
    # A box pulled without a lift drags the boxes it slides over (extract seed 7019:
    # box 9, once box 10 had been taken off it, pulled box 7 off its support).
    lower, middle, top = _box(1, 0.3, 0.0), _box(2, 0.3, 0.2), _box(3, 0.3, 0.4)
    board = Board(scene=Scene(boxes=(lower, middle, top)))
    step = RobotStep(cell, Step(1, "robot", "extract", 2), board)
    lift_m = cell.config.skills.motion.lift_m
    assert step._target(middle).lift_m == 0.0  # box 3 rests on it: held down, not lifted
    board.removed.add(3)
    assert step._target(middle).lift_m == lift_m
