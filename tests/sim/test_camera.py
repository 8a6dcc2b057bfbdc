"""The camera model: intrinsics and PyBullet's render agree, depth is metres."""

from __future__ import annotations

import numpy as np

from core.camera import CameraPose, Intrinsics
from core.scene import Box, Scene
from sim.camera import render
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


def test_a_distorted_lens_draws_a_box_where_the_lens_model_projects_it() -> None:
    lens = Intrinsics(model="brown_conrady", coeffs=(-0.25, 0.08, 0.0, 0.0, 0.0))
    box = Box(id=1, size=(0.2, 0.2, 0.2), position=(0.1, 0.1, 1.2), color="red")
    with ShelfWorld.from_scene(Scene(boxes=(box,))) as world:
        r = render(world, lens, CameraPose(), far_m=1.2)
        rows, cols = np.nonzero(r.segmentation == world.body_of(1))
        plain = render(world, Intrinsics(), CameraPose(), far_m=1.2)
        _, plain_cols = np.nonzero(plain.segmentation == world.body_of(1))
    # The front face's outline, projected through the lens model.
    t = np.linspace(0.0, 1.0, 200)
    xs = np.concatenate([t * 0.2, t * 0.2, np.zeros_like(t), np.full_like(t, 0.2)])
    zs = np.concatenate([np.full_like(t, 1.1), np.full_like(t, 1.3), 1.1 + t * 0.2, 1.1 + t * 0.2])
    outline = np.stack([xs, np.zeros_like(xs), zs, np.ones_like(xs)], axis=-1)
    p_cam = (np.linalg.inv(CameraPose().T_shelf_cam()) @ outline.T).T[:, :3]
    uv = lens.project_points(p_cam)
    # The camera sees the box's right side and bottom too: compare the left and top edges.
    assert abs(cols.min() - uv[:, 0].min()) <= 1.5
    assert abs(rows.min() - uv[:, 1].min()) <= 1.5
    assert cols.min() - plain_cols.min() > 5  # barrel distortion pulls the edge inwards
