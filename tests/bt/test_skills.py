"""Skills on the simulated HAL: each verifies its effect and fails with a reason."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from core.frames import Pose
from core.scene import Box, Scene
from hal.factory import DeviceSpec, Rig, RigConfig, create_rig
from hal.kinematics import TOOL_INTO_SHELF
from sim.generator import generate_scene
from skills import (
    BoxTarget,
    Progress,
    Skill,
    Status,
    extract_skill,
    stabilise_skill,
    stow_skill,
)
from skills.base import Effectors


def _run(rig: Rig, skill: Skill, max_ticks: int = 600) -> Progress:
    skill.start()
    for _ in range(max_ticks):
        p = skill.poll()
        if p.status is not Status.RUNNING:
            return p
        rig.clock.advance(0.1)  # type: ignore[attr-defined]
    raise AssertionError("skill did not end")


@pytest.fixture
def scene() -> Scene:
    return generate_scene(3, 4)


@pytest.fixture
def rig(scene: Scene) -> Iterator[Rig]:
    with create_rig(RigConfig(), scene=scene) as r:
        yield r


def _top(scene: Scene) -> int:
    return max(scene.boxes, key=lambda b: b.top_z).id


def test_extract_skill_takes_the_box_to_the_drop_zone(rig: Rig, scene: Scene) -> None:
    box = _top(scene)
    p = _run(rig, extract_skill(Effectors(rig.arm, rig.suction), BoxTarget.of(scene.box(box))))
    assert p.status is Status.SUCCESS, p.reason
    rig.clock.advance(0.5)  # type: ignore[attr-defined]
    rig.arm.state()
    assert rig.runtime is not None
    assert [(d.box_id, d.by) for d in rig.runtime.departures] == [(box, "robot")]


def test_an_empty_cup_at_the_drop_zone_stows_without_going_home(rig: Rig, scene: Scene) -> None:
    fx = Effectors(rig.arm, rig.suction)
    # Home is at the drop zone: at home (a fresh cell) an empty cup's stow is nothing.
    assert stow_skill(fx).phases == []
    taken = _run(rig, extract_skill(fx, BoxTarget.of(scene.box(_top(scene)))))
    assert taken.status is Status.SUCCESS, taken.reason
    at_drop = rig.arm.state().tcp.position_m
    stow = stow_skill(fx)
    assert stow.phases == []  # every extraction ends at the drop zone
    assert _run(rig, stow).status is Status.SUCCESS
    assert rig.arm.state().tcp.position_m == pytest.approx(at_drop, abs=1e-3)
    # Anywhere else an empty cup leaves the shelf straight, then goes home.
    rig.arm.move_linear(Pose((0.5, -0.5, 0.8), TOOL_INTO_SHELF))
    while rig.arm.state().moving:
        rig.clock.advance(0.1)  # type: ignore[attr-defined]
    away = stow_skill(fx)
    assert [p.name for p in away.phases] == ["back off", "to the drop zone", "home"]
    assert _run(rig, away).status is Status.SUCCESS
    assert stow_skill(fx).phases == []


def test_extract_skill_fails_with_a_reason_when_no_box_is_at_the_face(
    rig: Rig, scene: Scene
) -> None:
    b = scene.box(_top(scene))
    ghost = BoxTarget(99, (b.position[0], b.extent_y()[0] - 0.15, b.position[2]), 0.2)
    p = _run(rig, extract_skill(Effectors(rig.arm, rig.suction), ghost))
    assert p.status is Status.FAILURE
    assert p.reason is not None
    assert "no vacuum at the face of box 99" in p.reason
    assert not rig.arm.state().moving


def test_protective_stop_mid_extraction_fails_the_skill_and_stops_the_arm(scene: Scene) -> None:
    cfg = RigConfig(arm=DeviceSpec(settings={"protective_stop_after_motions": 1}))
    with create_rig(cfg, scene=scene) as rig:
        skill = extract_skill(Effectors(rig.arm, rig.suction), BoxTarget.of(scene.box(_top(scene))))
        p = _run(rig, skill)
        assert p.status is Status.FAILURE
        assert p.reason is not None
        assert "ProtectiveStop" in p.reason
        assert not rig.arm.state().moving


def test_stabilise_skill_ends_holding_the_box(rig: Rig, scene: Scene) -> None:
    box = _top(scene)
    p = _run(rig, stabilise_skill(Effectors(rig.arm, rig.suction), BoxTarget.of(scene.box(box))))
    assert p.status is Status.SUCCESS, p.reason
    st = rig.suction.state()
    assert st.holding
    assert st.held_box == box


def test_cancel_stops_the_arm_at_once_and_keeps_the_vacuum(rig: Rig, scene: Scene) -> None:
    skill = extract_skill(Effectors(rig.arm, rig.suction), BoxTarget.of(scene.box(_top(scene))))
    skill.start()
    for _ in range(400):  # into the pull-out, the arm moving
        if skill.poll().phase == "pull out" and rig.arm.state().moving:
            break
        rig.clock.advance(0.1)  # type: ignore[attr-defined]
    assert rig.arm.state().moving
    skill.cancel()
    before = rig.arm.state().tcp.position_m
    rig.clock.advance(1.0)  # type: ignore[attr-defined]
    assert rig.arm.state().tcp.position_m == before
    assert skill.poll().status is Status.FAILURE
    assert rig.suction.state().vacuum_on


def _pull_deep_box_off(seed: int, lift_m: float) -> float:
    """Extract a deep box standing on another (on a third) with the arm's calibration
    error of ``seed``; how far (m) the box under it moved."""
    from core.motion import ExtractMotion

    bottom = Box(id=3, size=(0.5, 0.17, 0.17), position=(0.581, 0.098, 0.085))
    under = Box(id=1, size=(0.304, 0.249, 0.2), position=(0.609, 0.131, 0.27))
    top = Box(id=2, size=(0.354, 0.285, 0.22), position=(0.557, 0.147, 0.48))
    config = RigConfig(arm=DeviceSpec(settings={"seed": seed}))
    with create_rig(config, scene=Scene(boxes=(bottom, under, top))) as rig:
        target = BoxTarget.of(top, ExtractMotion(lift_m=lift_m))
        p = _run(rig, extract_skill(Effectors(rig.arm, rig.suction), target))
        assert p.status is Status.SUCCESS, p.reason
        assert rig.runtime is not None
        now = rig.runtime.world.pose(1).position_m
    return float(np.linalg.norm(np.subtract(now, under.position)))


@pytest.mark.parametrize("seed", [39, 1])
def test_the_box_is_lifted_off_its_support_so_a_low_pull_does_not_drag_it_out(
    seed: int,
) -> None:
    # With these seeds' calibration error the true pull runs a fraction of a mm low:
    # without the lift the box presses into the one under it and drags it off.
    assert _pull_deep_box_off(seed, lift_m=0.0) > 0.05
    assert _pull_deep_box_off(seed, lift_m=0.005) < 0.005


def test_a_box_with_another_on_it_is_not_lifted() -> None:
    scene = Scene(
        boxes=(
            Box(id=1, size=(0.2, 0.2, 0.2), position=(0.3, 0.1, 0.1)),
            Box(id=2, size=(0.2, 0.2, 0.2), position=(0.3, 0.1, 0.3)),
        )
    )
    assert BoxTarget.of(scene.box(1), loaded=True).lift_m == 0.0
    assert BoxTarget.of(scene.box(2)).lift_m > 0.0


def test_an_approach_cut_short_stows_without_sweeping_the_cup_through_the_shelf(
    rig: Rig, scene: Scene
) -> None:
    # Clear 15: a replan stopped the guarded approach with the vacuum on; the stow's
    # joint move home swept the sucking cup through the shelf, took a box along and
    # brought the stack down. Now the vacuum goes off and the cup backs straight out.
    fx = Effectors(rig.arm, rig.suction)
    low = min(scene.boxes, key=lambda b: (b.bottom_z, b.position[0]))
    skill = extract_skill(fx, BoxTarget.of(low))
    skill.start()
    for _ in range(600):
        if skill.poll().phase == "contact":
            break
        rig.clock.advance(0.1)  # type: ignore[attr-defined]
    skill.cancel()
    assert rig.suction.state().vacuum_on
    assert not rig.suction.state().holding
    assert rig.runtime is not None
    before = {b: rig.runtime.world.pose(b).position_m for b in rig.runtime.world.box_ids()}
    stow = stow_skill(fx)
    assert [p.name for p in stow.phases][:2] == ["release", "back off"]
    assert _run(rig, stow).status is Status.SUCCESS
    assert not rig.suction.state().vacuum_on
    for b, p in before.items():
        assert np.linalg.norm(np.subtract(rig.runtime.world.pose(b).position_m, p)) < 0.005
