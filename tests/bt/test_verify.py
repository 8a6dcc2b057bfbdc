"""What a step's check after a removal counts as a change of the shelf."""

from __future__ import annotations

from bt.services import MotionMonitor
from bt.steps import compare
from core.scene import Box, Scene
from hal.factory import RigConfig, create_rig
from perception.perceive import _stable_ids

A = Box(id=1, size=(0.2, 0.25, 0.2), position=(0.2, 0.125, 0.1))
B = Box(id=2, size=(0.2, 0.25, 0.2), position=(0.5, 0.125, 0.1))
C = Box(id=3, size=(0.2, 0.25, 0.15), position=(0.5, 0.125, 0.275))


def _moved(box: Box, dx: float) -> Box:
    x, y, z = box.position
    return Box(id=box.id, size=box.size, position=(x + dx, y, z), color=box.color)


def test_a_box_that_moved_is_a_change() -> None:
    planned = Scene(boxes=(A, B, C))
    seen = Scene(boxes=(A, _moved(B, 0.09), C))
    assert compare(planned, seen, removed=set(), busy=set(), tolerance_m=0.05) == "box 2 moved 9 cm"


def test_an_inferred_box_seen_a_few_cm_from_the_guess_is_not_a_change() -> None:
    planned = Scene(boxes=(A, B, C))
    seen = Scene(boxes=(A, _moved(B, 0.09), C))
    problem = compare(planned, seen, removed=set(), busy=set(), tolerance_m=0.05, guessed={2})
    assert problem is None
    gone = Scene(boxes=(A, C))
    assert compare(planned, gone, removed=set(), busy=set(), tolerance_m=0.05, guessed={2})


def test_a_box_seen_off_centre_keeps_the_id_of_the_box_whose_front_it_covers() -> None:
    last = Scene(boxes=(A, B))
    wide = Box(id=9, size=(0.4, 0.25, 0.2), position=(0.6, 0.125, 0.1))  # 10 cm off, wider
    assert _stable_ids([A, wide], last, radius_m=0.08) == [1, 2]
    elsewhere = Box(id=9, size=(0.2, 0.25, 0.2), position=(0.8, 0.125, 0.1))
    assert _stable_ids([A, elsewhere], last, radius_m=0.08) == [1, 3]


def test_a_face_hidden_by_a_carried_box_is_not_watched_for_motion() -> None:
    brown = Box(id=1, size=(0.23, 0.31, 0.25), position=(0.2, 0.155, 0.125), color="brown")
    red = Box(id=2, size=(0.2, 0.2, 0.2), position=(0.82, 0.1, 0.1), color="red")
    scene = Scene(boxes=(brown, red))
    monitor = MotionMonitor()
    with create_rig(RigConfig(), scene=scene) as rig:
        assert rig.runtime is not None
        assert set(monitor.regions(rig.camera.read(), scene)) == {1, 2}
        world = rig.runtime.world
        body = world.body_of(2)  # carried across the front of the brown box
        _, quat = world.client.getBasePositionAndOrientation(body)
        world.client.resetBasePositionAndOrientation(body, (0.2, -0.06, 0.2), quat)
        watched = monitor.regions(rig.camera.read(), scene)
    # Its reference would be the carried box's depth, and flag it once that passed.
    assert 1 not in watched
