"""Boxes that hold each other up: the plan holds one while the rest of the group comes off."""

from __future__ import annotations

import pytest

from core.scene import Box, Scene
from plan.graph import PlanError
from plan.holds import window
from plan.pipeline import PlanConfig, plan_clearing, plan_target
from plan.tasks import ExecPlan, PlanRequest, make_plan
from sim.twin import Twin
from tests.plan.test_brg import COUNTERWEIGHT, SEESAW, SIDE_BY_SIDE

#: A beam resting on box 1 with its centre beyond box 1's right edge, kept up by the
#: tall box 3 standing on its left end: take either away and the other falls. Sizes
#: like the generator's, so that perception sees it too (the tree's test uses it).
LEVER = Scene(
    boxes=(
        Box(id=1, size=(0.2, 0.25, 0.2), position=(0.30, 0.125, 0.1)),
        Box(id=2, size=(0.3, 0.25, 0.2), position=(0.42, 0.125, 0.3), color="blue"),
        Box(id=3, size=(0.2, 0.25, 0.5), position=(0.36, 0.125, 0.65), color="red"),
        Box(id=4, size=(0.2, 0.25, 0.2), position=(0.85, 0.125, 0.1), color="green"),
    )
)
SCENES = {"counterweight": COUNTERWEIGHT, "seesaw": SEESAW, "lever": LEVER}


def _executes_without_collapse(scene: Scene, plan: ExecPlan) -> None:
    """Run the plan's removals in a fresh twin, each held box pinned from its hold step
    until its holder takes it away: nothing else may move."""
    cfg = PlanConfig().brg
    held: int | None = None
    with Twin(scene, cfg.twin) as twin:
        for step in plan.steps:
            if step.action == "hold":
                held = step.box
                continue
            hold = None if step.box == held else held
            out = twin.execute(
                step.box,
                extract=False,
                max_s=cfg.max_s,
                threshold_m=cfg.move_threshold_m,
                hold=hold,
            )
            assert not out.moved(cfg.move_threshold_m), (step, out.displacement_m)
            if step.box == held:
                held = None


def _check_steps(plan: ExecPlan) -> None:
    """One hold per held box, before the boxes that need it; the holder does nothing else
    while it holds, and takes the held box away itself."""
    by_id = {s.step_id: s for s in plan.steps}
    for hold in (s for s in plan.steps if s.action == "hold"):
        takes = [s for s in plan.steps if s.action == "extract" and s.box == hold.box]
        assert len(takes) == 1
        assert takes[0].agent == hold.agent
        assert hold.step_id in takes[0].after
        mine = [s.step_id for s in plan.steps if s.agent == hold.agent]
        between = mine[mine.index(hold.step_id) + 1 : mine.index(takes[0].step_id)]
        assert between == [], f"the holder works while it holds: {[by_id[i] for i in between]}"


@pytest.mark.parametrize("name", sorted(SCENES))
@pytest.mark.parametrize("kind", ["extract", "clear", "assist"])
def test_boxes_that_hold_each_other_up_are_planned_with_a_hold(name: str, kind: str) -> None:
    scene = SCENES[name]
    target = None if kind == "clear" else 1
    plan = make_plan(PlanRequest(scene=scene, kind=kind, target=target))
    assert plan.support, plan.why
    assert "hold each other up" in plan.why
    assert sorted(s.box for s in plan.steps if s.action == "extract") == sorted(set(plan.sequence))
    _check_steps(plan)
    _executes_without_collapse(scene, plan)


def test_the_person_holds_when_asked_to_and_the_robot_takes_the_rest() -> None:
    plan = make_plan(PlanRequest(scene=LEVER, kind="extract", target=2, holder="human"))
    (hold,) = [s for s in plan.steps if s.action == "hold"]
    assert hold.agent == "human"
    others = {s.box for s in plan.steps if s.agent == "robot"}
    assert others == set(plan.sequence) - {hold.box}


@pytest.mark.parametrize("roles", ["robot", "human"])
def test_one_agent_alone_cannot_hold_and_take_and_says_so(roles: str) -> None:
    with pytest.raises(
        PlanError,
        match=f"hold each other up.*only the {'robot' if roles == 'robot' else 'person'} works",
    ):
        make_plan(PlanRequest(scene=LEVER, kind="extract", target=2, roles=roles))


def test_a_shelf_without_cycles_gets_no_hold() -> None:
    plan = make_plan(PlanRequest(scene=SIDE_BY_SIDE, kind="clear"))
    assert plan.support == ()
    assert all(s.action == "extract" for s in plan.steps)


def test_the_target_and_clearing_answers_name_the_hold() -> None:
    target = plan_target(COUNTERWEIGHT, 2)
    (hold,) = target["holds"]
    assert set(hold["group"]) == {2, 3}
    assert hold["box"] in (2, 3)
    clearing = plan_clearing(LEVER)
    (held,) = clearing.held.holds
    assert clearing.to_json()["holds"][0]["holder"] == "robot"
    order = [t.box for t in clearing.schedule.tasks]
    assert all(
        clearing.holders[held.box] != t.agent
        for t in clearing.schedule.tasks
        if t.box in window(held, order)
    )
