"""The MILP optimum: exact on shelves with known answers, never worse than the heuristic."""

from __future__ import annotations

import math

import pytest

from plan.graph import build_graph
from plan.optimal import optimal_schedule
from plan.pipeline import PlanConfig, measure
from plan.schedule import (
    Schedule,
    ScheduleConfig,
    ScheduleError,
    Task,
    ideal_parallel_bound_s,
    rule_violations,
    schedule_clearing,
)
from plan.timing import TimingConfig, robot_times
from sim.generator import generate_scene
from tests.plan.test_schedule import columns_scene


def test_adjacent_columns_are_worked_one_box_at_a_time_even_at_best() -> None:
    scene, deps = columns_scene(2, 3)  # two stacks 1 cm apart: always side by side
    g = build_graph(deps)
    five = dict.fromkeys(deps, 5.0)
    best = optimal_schedule(g, scene, five, five, min_gap_m=0.15)
    assert best.proven
    assert best.schedule.makespan_s == pytest.approx(30.0)
    relaxed = optimal_schedule(g, scene, five, five, min_gap_m=-1.0)
    assert relaxed.schedule.makespan_s == pytest.approx(15.0)


def test_two_far_stacks_best_split_gives_the_robot_both_tops() -> None:
    """Worked by hand: the robot takes the top of one stack, then the bottom of the other
    that the person has cleared down to it; the person does the rest (18 s). One robot box
    leaves the person 20 s of work; three take the robot 27 s."""
    scene, deps = columns_scene(2, 3, gap_m=0.4)
    g = build_graph(deps)
    robot, human = dict.fromkeys(deps, 9.0), dict.fromkeys(deps, 4.0)
    best = optimal_schedule(g, scene, robot, human, min_gap_m=0.15)
    assert best.proven
    assert best.schedule.makespan_s == pytest.approx(18.0)
    assert len(best.schedule.boxes_of("robot")) == 2
    assert rule_violations(best.schedule, g, scene, 0.15) == []
    assert best.lower_bound_s >= ideal_parallel_bound_s(robot, human) - 1e-6


@pytest.mark.parametrize("seed", [0, 2, 3])
def test_optimum_obeys_the_rules_and_never_loses_to_the_heuristic(seed: int) -> None:
    scene = generate_scene(seed, 10)
    g = measure(scene, PlanConfig().brg).graph
    robot_s = robot_times(scene, TimingConfig())
    human_s = dict.fromkeys(robot_s, 4.0)
    heuristic = schedule_clearing(g, scene, robot_s, human_s, ScheduleConfig())
    best = optimal_schedule(g, scene, robot_s, human_s, min_gap_m=0.15)
    assert best.proven
    assert rule_violations(best.schedule, g, scene, 0.15) == []
    assert best.schedule.makespan_s <= heuristic.makespan_s + 1e-6
    assert best.schedule.makespan_s >= best.lower_bound_s - 1e-6


def test_a_box_only_the_person_can_reach_stays_with_the_person() -> None:
    scene, deps = columns_scene(2, 2, gap_m=0.4)
    g = build_graph(deps)
    robot = {**dict.fromkeys(deps, 1.0), 1: math.inf}
    best = optimal_schedule(g, scene, robot, dict.fromkeys(deps, 4.0), min_gap_m=0.15)
    assert 1 in best.schedule.boxes_of("human")
    assert rule_violations(best.schedule, g, scene, 0.15) == []


def test_rule_violations_name_what_is_broken() -> None:
    scene, deps = columns_scene(2, 2)
    g = build_graph(deps)
    five = dict.fromkeys(deps, 5.0)
    s = schedule_clearing(g, scene, five, five, ScheduleConfig(min_gap_m=-1))
    broken = rule_violations(s, g, scene, 0.15)
    assert broken
    assert all("side by side" in b for b in broken)


def test_a_dependency_cycle_has_no_optimum() -> None:
    scene, deps = columns_scene(1, 2)
    g = build_graph(deps)
    g.add_edge(2, 1)
    with pytest.raises(ScheduleError, match="cycle"):
        optimal_schedule(g, scene, {1: 9.0, 2: 9.0}, {1: 4.0, 2: 4.0}, min_gap_m=0.15)


def test_out_of_time_the_incumbent_stands_with_a_lower_bound() -> None:
    scene = generate_scene(1, 20)
    g = measure(scene, PlanConfig().brg).graph
    robot_s = robot_times(scene, TimingConfig())
    human_s = dict.fromkeys(robot_s, 4.0)
    heuristic = schedule_clearing(g, scene, robot_s, human_s, ScheduleConfig())
    best = optimal_schedule(
        g, scene, robot_s, human_s, min_gap_m=0.15, time_limit_s=0.05, incumbent=heuristic
    )
    assert not best.proven
    assert best.schedule.makespan_s <= heuristic.makespan_s
    # At least the loads balanced with fractions of boxes: more than half the person alone.
    assert sum(human_s.values()) / 2 < best.lower_bound_s <= best.schedule.makespan_s


def test_with_unequal_robot_times_the_optimum_can_beat_t_star() -> None:
    """T* shares every box; the robot taking the box it is quick at whole is better."""
    scene, deps = columns_scene(2, 1, gap_m=0.4)
    g = build_graph(deps)
    robot, human = {1: 2.0, 2: 12.0}, {1: 4.0, 2: 4.0}
    best = optimal_schedule(g, scene, robot, human, min_gap_m=0.15)
    assert best.proven
    assert best.schedule.makespan_s == pytest.approx(4.0)  # robot box 1, person box 2
    assert best.schedule.makespan_s < ideal_parallel_bound_s(robot, human)  # 4.33 s


def test_an_incumbent_that_breaks_the_rules_is_refused() -> None:
    """Found in review: every box at once in 1 s came back "proven optimal"."""
    scene, deps = columns_scene(2, 2)
    g = build_graph(deps)
    five = dict.fromkeys(deps, 5.0)
    cheat = Schedule(tuple(Task(b, "robot", 0.0, 1.0) for b in deps))
    with pytest.raises(ScheduleError, match="incumbent"):
        optimal_schedule(g, scene, five, five, min_gap_m=0.15, incumbent=cheat)


def test_the_load_bound_survives_a_person_who_takes_no_time() -> None:
    scene, deps = columns_scene(2, 1, gap_m=0.4)
    g = build_graph(deps)
    best = optimal_schedule(g, scene, {1: 9.0, 2: 9.0}, {1: 0.0, 2: 0.0}, min_gap_m=0.15)
    assert best.schedule.makespan_s == pytest.approx(0.0)
