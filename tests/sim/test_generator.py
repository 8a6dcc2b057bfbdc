"""The seeded stack generator: settled, checked, varied, deterministic to the byte."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest

from core.catalogue import PAPER_SIZES
from core.contacts import check_settled, supports_of
from sim.check import check_stable
from sim.generator import generate_scene
from sim.world import ShelfWorld


@pytest.mark.parametrize(
    ("seed", "n"), [(0, 1), (1, 2), (2, 5), (3, 12), (4, 20), (5, 27), (6, 33), (7, 40)]
)
def test_generated_stack_is_settled_and_stable(seed: int, n: int) -> None:
    scene = generate_scene(seed, n)
    assert len(scene.boxes) == n
    assert check_settled(scene) == []
    assert check_stable(scene) == []


def test_same_seed_same_bytes_across_processes() -> None:
    code = "from sim.generator import generate_scene; print(generate_scene(11, 15).dumps(), end='')"
    runs = [
        subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=True
        ).stdout
        for _ in range(2)
    ]
    assert runs[0] == runs[1] == generate_scene(11, 15).dumps()


def test_different_seeds_give_different_stacks() -> None:
    assert len({generate_scene(seed, 10).dumps() for seed in range(6)}) == 6


def test_stacks_contain_columns_bridges_and_paper_sizes() -> None:
    stacked = bridged = yawed = 0
    sizes = set()
    for seed in range(12):
        scene = generate_scene(seed, 14)
        for box in scene.boxes:
            sizes.add(box.size)
            sup = supports_of(box, scene)
            stacked += sup != [0]
            bridged += len(sup) >= 2
            yawed += box.yaw_deg != 0.0
    assert stacked > 20
    assert bridged >= 3
    assert yawed >= 3
    assert sizes & set(PAPER_SIZES)


@pytest.mark.parametrize(("seed", "n"), [(0, 0), (0, 41), (-1, 5)])
def test_bad_arguments_raise_value_error(seed: int, n: int) -> None:
    with pytest.raises(ValueError, match="must be"):
        generate_scene(seed, n)


def test_boxes_are_single_bodies_and_their_face_plates_are_visual_only() -> None:
    # The rim and label are visual shapes of the box's own body: no links, so no
    # masses that change the physics (as links of 0.1 g they made tall stacks rock).
    scene = generate_scene(2, 20)
    with ShelfWorld.from_scene(scene) as world:
        for box in scene.boxes:
            body = world.body_of(box.id)
            assert world.client.getNumJoints(body) == 0
            mass = world.client.getDynamicsInfo(body, -1)[0]
            assert mass == pytest.approx(150.0 * math.prod(box.size))


def test_a_tall_stack_settles_once_it_stops_moving() -> None:
    # Seed 2's 20-box stack has a tall column whose contacts keep jittering at a few
    # mm/s; judged on displacement it is settled well before the 2 s limit.
    scene = generate_scene(2, 20)
    with ShelfWorld.from_scene(scene) as world:
        assert world.settle(max_s=2.0) < 2.0
