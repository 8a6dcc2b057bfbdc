"""The BRG by simulation on hand-built shelves whose answers are known."""

from __future__ import annotations

import math

import pybullet
import pytest

from core.scene import Box, Scene
from sim.brg import BrgConfig, _map, brg_of_twin, compute_brg
from sim.generator import generate_scene
from sim.twin import Twin, UnstableSceneError
from sim.world import ShelfWorld


def cube(i: int, x: float, z_bottom: float, s: float = 0.2) -> Box:
    return Box(id=i, size=(s, s, s), position=(x, s / 2, z_bottom + s / 2))


def deps(scene: Scene, mode: str = "fast") -> dict[int, tuple[int, ...]]:
    return compute_brg(scene, BrgConfig(mode=mode)).dependencies


SINGLE_COLUMN = Scene(boxes=(cube(1, 0.3, 0.0), cube(2, 0.3, 0.2), cube(3, 0.3, 0.4)))
BRIDGE = Scene(
    boxes=(
        cube(1, 0.25, 0.0),
        cube(2, 0.65, 0.0),
        Box(id=3, size=(0.50, 0.17, 0.17), position=(0.45, 0.085, 0.285)),
    )
)
PYRAMID = Scene(
    boxes=(
        cube(1, 0.2, 0.0),
        cube(2, 0.5, 0.0),
        cube(3, 0.8, 0.0),
        cube(4, 0.35, 0.2),
        cube(5, 0.65, 0.2),
        cube(6, 0.5, 0.4),
    )
)
# Box 3 spans both lower boxes, but its centre of mass lies over box 1 (x 0.25-0.45).
OVERHANG = Scene(
    boxes=(
        cube(1, 0.35, 0.0),
        cube(2, 0.62, 0.0),
        Box(id=3, size=(0.40, 0.20, 0.15), position=(0.40, 0.10, 0.275)),
    )
)
SIDE_BY_SIDE = Scene(boxes=(cube(1, 0.2, 0.0), cube(2, 0.5, 0.0), cube(3, 0.8, 0.0)))
TWO_UP = Scene(boxes=(cube(1, 0.2, 0.0), cube(2, 0.5, 0.0), cube(3, 0.8, 0.0), cube(4, 0.35, 0.2)))
# Box 2 is a lever sticking out to the right of box 1: alone it would tip; box 3 on
# its left end is the counterweight that keeps it (and itself) up.
COUNTERWEIGHT = Scene(
    boxes=(
        cube(1, 0.3, 0.0),
        Box(id=2, size=(0.36, 0.2, 0.04), position=(0.46, 0.1, 0.22)),
        Box(id=3, size=(0.16, 0.2, 0.30), position=(0.34, 0.1, 0.39)),
    )
)
# Box 2 is a beam balanced on box 1 by the equal boxes 3 and 4 at its ends: take
# either load away and the beam tips, taking the other load with it.
SEESAW = Scene(
    boxes=(
        cube(1, 0.5, 0.0),
        Box(id=2, size=(0.6, 0.2, 0.05), position=(0.5, 0.1, 0.225)),
        cube(3, 0.25, 0.25),
        cube(4, 0.75, 0.25),
    )
)
#: What the naive mode (the paper's simulation) answers on each hand-built scene.
NAIVE_ANSWERS = {
    "column": (SINGLE_COLUMN, {1: (), 2: (1,), 3: (1, 2)}),
    "bridge": (BRIDGE, {1: (), 2: (), 3: (1, 2)}),
    "box_across_a_gap": (TWO_UP, {1: (), 2: (), 3: (), 4: (1, 2)}),
    "pyramid": (PYRAMID, {1: (), 2: (), 3: (), 4: (2,), 5: (2,), 6: (2, 4, 5)}),
    "overhang": (OVERHANG, {1: (), 2: (), 3: (1,)}),
    "side_by_side": (SIDE_BY_SIDE, {1: (), 2: (), 3: ()}),
    "counterweight": (COUNTERWEIGHT, {1: (), 2: (1, 3), 3: (1, 2)}),
    "seesaw": (SEESAW, {1: (), 2: (1, 3, 4), 3: (1, 2, 4), 4: (1, 2, 3)}),
}


def test_single_column_each_box_depends_on_all_below() -> None:
    assert deps(SINGLE_COLUMN) == {1: (), 2: (1,), 3: (1, 2)}


def test_a_bridge_depends_on_both_stacks() -> None:
    assert deps(BRIDGE) == {1: (), 2: (), 3: (1, 2)}


def test_a_box_across_a_gap_depends_on_both_boxes_below() -> None:
    assert deps(TWO_UP) == {1: (), 2: (), 3: (), 4: (1, 2)}


def test_a_pyramid_top_depends_on_the_row_below_and_the_row_couples_the_pyramid() -> None:
    d = deps(PYRAMID)
    assert {4, 5} <= set(d[6])  # take either middle box and the top falls
    assert d[1] == d[2] == d[3] == ()
    # With the top box bridging them, the middle row props itself: box 4 keeps its
    # balance on box 2 when box 1 goes (the physics, not a rule, decides this).
    assert 2 in d[4]
    assert 2 in d[5]


def test_an_overhang_depends_only_on_the_support_under_its_centre_of_mass() -> None:
    assert deps(OVERHANG) == {1: (), 2: (), 3: (1,)}


def test_side_by_side_boxes_are_independent() -> None:
    assert deps(SIDE_BY_SIDE) == {1: (), 2: (), 3: ()}


def leaning_world() -> ShelfWorld:
    world = ShelfWorld(Scene().shelf)
    world.add_box(cube(1, 0.5, 0.0))
    tall = Box(id=2, size=(0.06, 0.2, 0.40), position=(0.35, 0.1, 0.2))
    world.add_box(tall)
    # Tilt it 10 degrees toward box 1 so its top edge rests on box 1's left face (x = 0.4).
    theta = math.radians(10)
    hx, hz = 0.03, 0.20
    cx = 0.4 - (hx * math.cos(theta) + hz * math.sin(theta)) - 0.001
    cz = hz * math.cos(theta) + hx * math.sin(theta) + 0.001
    quat = pybullet.getQuaternionFromEuler((0, theta, 0))
    world.client.resetBasePositionAndOrientation(world.body_of(2), (cx, 0.1, cz), quat)
    return world


def test_a_leaning_box_depends_on_what_it_leans_on() -> None:
    with Twin.from_world(leaning_world()) as twin:
        assert twin.world.pose(2).tilt_deg > 5  # it still leans after settling
        d = brg_of_twin(twin, BrgConfig()).dependencies
    assert d == {1: (), 2: (1,)}


def test_static_mode_takes_a_leaning_box_to_fall_with_what_it_leans_on() -> None:
    with Twin.from_world(leaning_world()) as twin:
        result = brg_of_twin(twin, BrgConfig(mode="static"))
    assert result.dependencies == {1: (), 2: (1,)}
    assert result.simulations == 0


def test_hybrid_mode_simulates_the_removal_next_to_a_leaning_box() -> None:
    with Twin.from_world(leaning_world()) as twin:
        result = brg_of_twin(twin, BrgConfig(mode="hybrid"))
    assert result.dependencies == {1: (), 2: (1,)}
    assert set(result.simulated) == {1}  # box 2's own removal is left to the statics
    assert result.simulations == 1


@pytest.mark.parametrize("name", sorted(NAIVE_ANSWERS))
def test_static_mode_gives_the_naive_answer_on_hand_built_scenes(name: str) -> None:
    scene, naive = NAIVE_ANSWERS[name]
    result = compute_brg(scene, BrgConfig(mode="static"))
    assert result.dependencies == naive
    assert result.simulations == 0


@pytest.mark.parametrize("name", sorted(NAIVE_ANSWERS))
def test_hybrid_mode_gives_the_naive_answer_on_hand_built_scenes(name: str) -> None:
    scene, naive = NAIVE_ANSWERS[name]
    assert deps(scene, "hybrid") == naive


@pytest.mark.parametrize("name", ["counterweight", "seesaw"])
def test_the_new_hand_built_scenes_are_what_the_naive_mode_says(name: str) -> None:
    scene, answer = NAIVE_ANSWERS[name]
    assert deps(scene, "naive") == answer


def test_static_mode_reports_how_far_inside_its_support_each_box_stands() -> None:
    result = compute_brg(COUNTERWEIGHT, BrgConfig(mode="static"))
    assert result.margins_mm[1] > 0
    assert 0 < result.margins_mm[2] < 40  # the lever stands on the weight's account
    assert result.friction_use == {1: 0.0, 2: 0.0, 3: 0.0}


def test_robust_static_mode_gives_edge_probabilities_from_many_samples() -> None:
    result = compute_brg(BRIDGE, BrgConfig(mode="robust-static", robust_static_samples=16))
    assert result.probabilities[(1, 3)] == 1.0
    assert result.probabilities[(2, 3)] == 1.0
    assert result.dependencies == {1: (), 2: (), 3: (1, 2)}
    assert result.simulations == 0


def test_static_mode_refuses_a_scene_that_falls_by_itself() -> None:
    tipping = Scene(
        boxes=(cube(1, 0.3, 0.0), Box(id=2, size=(0.2, 0.2, 0.2), position=(0.46, 0.1, 0.3)))
    )
    with pytest.raises(UnstableSceneError, match="box 2 cannot be balanced"):
        compute_brg(tipping, BrgConfig(mode="static"))


def test_a_bad_static_setting_names_the_field() -> None:
    with pytest.raises(ValueError, match=r"BrgConfig\.hybrid_margin_m"):
        BrgConfig(hybrid_margin_m=0.0)
    with pytest.raises(ValueError, match="robust_static_samples"):
        BrgConfig(robust_static_samples=0)
    with pytest.raises(ValueError, match="mode 'statics' is not one of"):
        BrgConfig(mode="statics")


@pytest.mark.parametrize(
    "scene",
    [SINGLE_COLUMN, BRIDGE, PYRAMID, OVERHANG],
    ids=["column", "bridge", "pyramid", "overhang"],
)
def test_naive_and_fast_modes_agree(scene: Scene) -> None:
    assert deps(scene, "naive") == deps(scene, "fast")


def test_naive_and_fast_agree_on_a_generated_stack() -> None:
    scene = generate_scene(4, 12)
    fast = compute_brg(scene, BrgConfig(mode="fast"))
    naive = compute_brg(scene, BrgConfig(mode="naive"))
    assert fast.edges() == naive.edges()
    # Early ends and no re-settling: far fewer simulated seconds (deterministic, not wall time).
    assert fast.sim_seconds < naive.sim_seconds / 3


def test_extraction_mode_finds_the_support_edges_too() -> None:
    assert deps(SINGLE_COLUMN, "extract") == {1: (), 2: (1,), 3: (1, 2)}


def test_robust_mode_gives_edge_probabilities() -> None:
    result = compute_brg(BRIDGE, BrgConfig(mode="robust", robust_samples=3))
    assert result.probabilities[(1, 3)] == 1.0
    assert result.probabilities[(2, 3)] == 1.0
    assert result.dependencies[3] == (1, 2)


def test_a_scene_that_falls_by_itself_is_refused() -> None:
    tipping = Scene(
        boxes=(cube(1, 0.3, 0.0), Box(id=2, size=(0.2, 0.2, 0.2), position=(0.46, 0.1, 0.3)))
    )
    with pytest.raises(UnstableSceneError, match="box 2 moved"):
        compute_brg(tipping)


def test_twin_repairs_small_floating_and_overlap_and_says_so() -> None:
    sloppy = Scene(
        boxes=(
            cube(1, 0.3, 0.0),
            Box(id=2, size=(0.2, 0.2, 0.2), position=(0.3, 0.1, 0.312)),  # floats 12 mm
            Box(id=3, size=(0.2, 0.2, 0.2), position=(0.495, 0.1, 0.1)),  # 5 mm into box 1
        )
    )
    with Twin(sloppy) as twin:
        kinds = {(r.box_id, r.kind) for r in twin.repairs}
        assert (2, "snap") in kinds
        assert (3, "separate") in kinds or (1, "separate") in kinds
        assert twin.world.pose(2).position_m[2] == pytest.approx(0.3, abs=0.003)


def test_a_removal_that_moves_nothing_is_decided_within_the_quiet_window() -> None:
    # Nothing rests on the right-hand box: once the others are quiet for 0.1 s the
    # outcome is decided, well before the 0.25 s calm window.
    with Twin(SIDE_BY_SIDE) as twin:
        out = twin.remove(3, max_s=2.0)
    assert out.moved(0.01) == []
    assert out.sim_s < twin.config.calm_s


def test_parallel_removals_do_not_depend_on_which_ran_before() -> None:
    # Each removal runs in a child forked from the settled twin, so its outcome is
    # the one a removal run first would give (Bullet's restoreState keeps contact
    # caches, so a what-if run after another one can differ in the last digits).
    scene = generate_scene(1, 12)
    with Twin(scene) as twin:
        pooled = dict(_map(twin, BrgConfig(), False, twin.world.box_ids()))
        for box_id, outcome in pooled.items():  # most ran after others in their worker
            with Twin(scene) as fresh:
                first = fresh.remove(box_id, max_s=2.0)
            assert outcome.displacement_m == first.displacement_m
