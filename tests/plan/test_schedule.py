"""Schedules obey precedence and separation, and sharing beats working alone."""

from __future__ import annotations

import itertools
import math

import networkx as nx
import pytest

from core.frames import Pose
from core.scene import Box, Scene
from hal.clock import SimClock
from hal.kinematics import TOOL_INTO_SHELF
from hal.sim.arm import SimArm
from plan.graph import build_graph
from plan.pipeline import PlanConfig, measure
from plan.schedule import (
    Schedule,
    ScheduleConfig,
    ScheduleError,
    ideal_parallel_bound_s,
    rule_violations,
    schedule_clearing,
    schedule_fixed,
    x_gap_m,
)
from plan.tasks import PlanRequest, make_plan
from plan.timing import TimingConfig, robot_extract_s, robot_times
from sim.generator import generate_scene


def columns_scene(
    n_cols: int, height: int, gap_m: float = 0.01
) -> tuple[Scene, dict[int, tuple[int, ...]]]:
    """``n_cols`` stacks of ``height`` 0.15 m cubes; returns the scene and its true BRG."""
    boxes, deps, i = [], {}, 0
    for c in range(n_cols):
        x = 0.08 + c * (0.15 + gap_m)
        below: list[int] = []
        for level in range(height):
            i += 1
            boxes.append(
                Box(id=i, size=(0.15, 0.15, 0.15), position=(x, 0.075, 0.075 + 0.15 * level))
            )
            deps[i] = tuple(below)
            below.append(i)
    return Scene(boxes=tuple(boxes)), deps


def check_rules(
    s: Schedule, deps: dict[int, tuple[int, ...]], scene: Scene, min_gap_m: float
) -> None:
    """Precedence, separation and one box at a time per agent (``rule_violations``)."""
    assert rule_violations(s, build_graph(deps), scene, min_gap_m) == []


def test_schedules_respect_precedence_and_separation() -> None:
    scene, deps = columns_scene(5, 3)
    g = build_graph(deps)
    robot = dict.fromkeys(deps, 9.0)
    human = dict.fromkeys(deps, 4.0)
    cfg = ScheduleConfig(min_gap_m=0.15)
    s = schedule_clearing(g, scene, robot, human, cfg)
    check_rules(s, deps, scene, 0.15)
    assert {t.box for t in s.tasks} == set(deps)
    assert s.boxes_of("robot")  # the robot does share the work


def test_sharing_beats_the_person_alone_and_nears_the_ideal_bound() -> None:
    scene, deps = columns_scene(5, 3)
    g = build_graph(deps)
    robot, human = dict.fromkeys(deps, 9.0), dict.fromkeys(deps, 4.0)
    s = schedule_clearing(g, scene, robot, human)
    alone = sum(human.values())
    ideal = ideal_parallel_bound_s(robot, human)
    assert ideal == pytest.approx(alone * 0.692, rel=0.01)  # T* = 0.69 x person alone
    assert s.makespan_s < alone
    assert s.makespan_s <= 1.15 * ideal


def test_one_column_leaves_no_room_to_share() -> None:
    scene, deps = columns_scene(1, 4)
    g = build_graph(deps)
    s = schedule_clearing(g, scene, dict.fromkeys(deps, 9.0), dict.fromkeys(deps, 4.0))
    assert s.makespan_s == pytest.approx(16.0)  # the person alone, top to bottom
    assert s.boxes_of("robot") == []


def test_adjacent_columns_are_never_worked_together() -> None:
    scene, deps = columns_scene(2, 3)  # two stacks 1 cm apart
    g = build_graph(deps)
    s = schedule_clearing(g, scene, dict.fromkeys(deps, 5.0), dict.fromkeys(deps, 5.0))
    check_rules(s, deps, scene, 0.15)
    assert s.makespan_s == pytest.approx(30.0)  # strictly one at a time
    relaxed = schedule_clearing(
        g, scene, dict.fromkeys(deps, 5.0), dict.fromkeys(deps, 5.0), ScheduleConfig(min_gap_m=-1)
    )
    assert relaxed.makespan_s == pytest.approx(15.0)


def test_fixed_allocation_follows_its_owner() -> None:
    scene, deps = columns_scene(3, 2)
    g = build_graph(deps)
    owner = {b: ("robot" if b <= 2 else "human") for b in deps}
    order = [2, 4, 6, 1, 3, 5]
    s = schedule_fixed(
        g,
        scene,
        owner=owner,
        order=order,
        robot_s=dict.fromkeys(deps, 9.0),
        human_s=dict.fromkeys(deps, 4.0),
    )
    assert s.boxes_of("robot") == [2, 1]
    check_rules(s, deps, scene, 0.15)


def test_a_box_nobody_can_reach_is_an_error() -> None:
    scene, deps = columns_scene(1, 1)
    with pytest.raises(ScheduleError, match="neither"):
        schedule_clearing(build_graph(deps), scene, {1: math.inf}, {1: math.inf})


def test_robot_times_are_what_the_extract_skill_takes() -> None:
    """The planner's robot time is the extract skill's, run tick by tick on the sim arm."""
    from hal.factory import RigConfig, create_rig
    from skills import BoxTarget, Status, extract_skill
    from skills.base import Effectors

    box = Box(id=1, size=(0.2, 0.2, 0.2), position=(0.3, 0.1, 0.5 - 0.4))
    cfg = TimingConfig()
    planned = robot_extract_s(box, cfg)
    assert planned is not None
    with create_rig(RigConfig(), scene=Scene(boxes=(box,))) as rig:
        clock = rig.clock
        assert isinstance(clock, SimClock)
        # Where the last box (as deep as this one) was released.
        rig.arm.move_linear(Pose(cfg.motion.drop_point(box.size[1]), TOOL_INTO_SHELF))
        while rig.arm.state().moving:
            clock.advance(cfg.tick_s)
        # The target is where the skill grips (near the face's top), as the time model.
        skill = extract_skill(Effectors(rig.arm, rig.suction), BoxTarget.of(box))
        t0 = clock.now()
        skill.start()
        for _ in range(1000):
            p = skill.poll()
            if p.status is not Status.RUNNING:
                break
            clock.advance(cfg.tick_s)
        assert p.status is Status.SUCCESS, p.reason
        measured = clock.now() - t0 + cfg.grip_s + cfg.release_s  # the sim cup grips at once
    # The model is ~0.5 s long: the sim cup grips within contact_tol_m (10 mm) of the
    # face, where the model's guarded approach goes all the way to it.
    assert measured == pytest.approx(planned, abs=0.7)
    assert 5.0 < planned < 20.0


def _wait(arm: SimArm, clock: SimClock) -> None:
    for _ in range(5000):
        if not arm.state().moving:
            return
        clock.advance(0.01)
    raise AssertionError("arm never stopped")


@pytest.mark.parametrize("seed", [8, 44])
def test_steps_too_close_to_share_time_run_in_the_schedules_order(seed: int) -> None:
    """Executed at any speed, a shared clearing never puts robot and person side by side,
    and where the schedule let one agent go first, that one goes first."""
    scene = generate_scene(seed, 10)
    plan = make_plan(PlanRequest(scene=scene, kind="clear"))
    g = nx.DiGraph()
    for s in plan.steps:
        g.add_node(s.step_id)
        g.add_edges_from((a, s.step_id) for a in s.after)
    for lane in ("robot", "human"):  # each agent's steps run one after another
        ids = [s.step_id for s in plan.steps if s.agent == lane]
        g.add_edges_from(itertools.pairwise(ids))
    start = {t["box"]: t["start_s"] for t in plan.schedule}
    gap = ScheduleConfig().min_gap_m
    for r in (s for s in plan.steps if s.agent == "robot"):
        for h in (s for s in plan.steps if s.agent == "human"):
            if x_gap_m(scene.box(r.box).extent_x(), scene.box(h.box).extent_x()) >= gap:
                continue
            first, then = (r, h) if start[r.box] < start[h.box] else (h, r)
            assert nx.has_path(g, first.step_id, then.step_id), (first, then)


def test_the_one_box_the_robot_can_take_while_the_person_works_elsewhere_is_found() -> None:
    """Seed 19's shelf: one stack the person must clear first; only then can the robot
    take one box beside it while the person clears the far column. Giving each box to
    whoever finishes it first never finds that (the person is always faster)."""
    scene = generate_scene(19, 10)
    g = measure(scene, PlanConfig().brg).graph
    robot_s = robot_times(scene, TimingConfig())
    human_s = dict.fromkeys(robot_s, 4.0)
    greedy = schedule_clearing(g, scene, robot_s, human_s, ScheduleConfig(forced_passes=0))
    ours = schedule_clearing(g, scene, robot_s, human_s)
    assert greedy.makespan_s == pytest.approx(40.0)
    assert ours.makespan_s < 38.0
    assert ours.boxes_of("robot")
    check_rules(ours, {b: tuple(g.predecessors(b)) for b in g.nodes}, scene, 0.15)
