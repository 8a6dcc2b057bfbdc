"""The camera model: intrinsics and PyBullet's render agree, depth is metres."""

from __future__ import annotations

import numpy as np

from sim.camera import CameraPose, Intrinsics, render
from sim.world import ShelfWorld
from tests.conftest import column_scene


def test_a_box_face_centre_projects_to_its_own_pixels_at_the_right_depth() -> None:
    scene = column_scene()
    k, pose = Intrinsics(), CameraPose()
    with ShelfWorld.from_scene(scene) as world:
        r = render(world, k, pose)
        T_cam_shelf = np.linalg.inv(pose.T_shelf_cam())
        for box in scene.boxes:
            face = np.array(
                [box.position[0], box.position[1] - box.size[1] / 2, box.position[2], 1.0]
            )
            p = T_cam_shelf @ face
            u, v = k.project(p[:3])
            assert r.segmentation[round(v), round(u)] == world.body_of(box.id)
            assert abs(float(r.depth_m[round(v), round(u)]) - p[2]) < 0.003


def test_the_whole_shelf_is_in_view_of_the_default_camera() -> None:
    k, pose = Intrinsics(), CameraPose()
    T_cam_shelf = np.linalg.inv(pose.T_shelf_cam())
    for corner in [(0, 0, 0), (1.0, 0, 0), (0, 0, 1.6), (1.0, 0, 1.6)]:
        u, v = k.project((T_cam_shelf @ np.array([*corner, 1.0]))[:3])
        assert 0 <= u < k.width
        assert 0 <= v < k.height


def test_nothing_in_range_means_no_depth() -> None:
    with ShelfWorld.from_scene(column_scene()) as world:
        r = render(world, Intrinsics(), CameraPose(), far_m=1.2)
    assert np.isnan(r.depth_m).any()
    assert np.nanmax(r.depth_m) < 1.2
