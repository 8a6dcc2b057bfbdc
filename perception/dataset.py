"""Domain-randomised training data from the simulator, with exact instance masks.

Owns the renderer of the segmenter's training set: seeded stacks from
:func:`sim.generator.generate_scene`, built in a :class:`sim.world.ShelfWorld`
(through :class:`hal.sim.runtime.SimRuntime`, so the person's pointing arm is the
real :class:`hal.sim.operator.SimOperator` arm), rendered by :func:`sim.camera.render`.
Randomised per image: box colours (palette and free colours), printed labels and
tape strips, procedural textures, the light direction and shadows, the camera pose
(a few cm and degrees), depth noise, a pointing arm (its size and colours) in part
of the frames, and clutter behind, beside and in front of the shelf. Masks come
from PyBullet's segmentation buffer; they are written as YOLO segmentation labels
(``class x1 y1 x2 y2 ...``, normalised), class 0 ``box`` and class 1 ``arm``.

Training seeds start at :data:`TRAIN_FIRST_SEED`; evaluation uses seeds below it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt
import pybullet

from core.camera import CameraPose, Intrinsics
from core.scene import PALETTE_RGB, Scene
from hal.clock import SimClock
from hal.sim.camera import ARM_SEGMENT
from hal.sim.operator import SimOperator, SimOperatorConfig
from hal.sim.runtime import SimRuntime
from sim.camera import render
from sim.generator import generate_scene
from sim.world import ShelfWorld

#: Seeds used for training data start here; evaluation uses seeds 0 .. N-1 below it.
TRAIN_FIRST_SEED = 100_000
CLASS_NAMES: tuple[str, ...] = ("box", "arm")
MIN_INSTANCE_PX = 30


@dataclass(frozen=True, kw_only=True)
class DatasetConfig:
    """What to render and how much to randomise (probabilities per image or per box)."""

    images: int = 400
    first_seed: int = TRAIN_FIRST_SEED
    val_fraction: float = 0.1
    max_boxes: int = 40
    p_arm: float = 0.45
    p_texture: float = 0.25
    p_free_color: float = 0.15
    p_extra_label: float = 0.25
    p_tape: float = 0.2
    p_shadow: float = 0.5
    clutter_max: int = 6
    pose_jitter_m: float = 0.03
    pose_jitter_deg: float = 3.0

    def __post_init__(self) -> None:
        if self.images < 2:
            raise ValueError(f"DatasetConfig.images must be >= 2, got {self.images}")
        if self.first_seed < 0:
            raise ValueError(f"DatasetConfig.first_seed must be >= 0, got {self.first_seed}")
        if not 0 < self.val_fraction < 1:
            raise ValueError(
                f"DatasetConfig.val_fraction must be in (0, 1), got {self.val_fraction}"
            )
        if not 1 <= self.max_boxes <= 40:
            raise ValueError(f"DatasetConfig.max_boxes must be within 1-40, got {self.max_boxes}")
        for name in (
            "p_arm",
            "p_texture",
            "p_free_color",
            "p_extra_label",
            "p_tape",
            "p_shadow",
        ):
            v = getattr(self, name)
            if not 0 <= v <= 1:
                raise ValueError(f"DatasetConfig.{name} must be within [0, 1], got {v}")
        if self.clutter_max < 0 or self.pose_jitter_m < 0 or self.pose_jitter_deg < 0:
            raise ValueError("DatasetConfig clutter_max and pose jitters must be >= 0")


@dataclass(frozen=True)
class Sample:
    """One rendered training image: RGB, noisy depth, instance ids (box ids, ARM_SEGMENT)."""

    rgb: npt.NDArray[np.uint8]
    depth_m: npt.NDArray[np.float32]
    instances: npt.NDArray[np.int32]
    scene: Scene
    T_shelf_cam: npt.NDArray[np.float64]


def jittered_pose(rng: np.random.Generator, jitter_m: float, jitter_deg: float) -> CameraPose:
    """The default camera pose moved by up to ``jitter_m`` and turned by up to ``jitter_deg``."""
    base = CameraPose()
    eye = np.asarray(base.eye_m) + rng.uniform(-jitter_m, jitter_m, 3)
    yaw, pitch, roll = np.radians(rng.uniform(-jitter_deg, jitter_deg, 3))
    forward = np.array([math.sin(yaw), math.cos(yaw) * math.cos(pitch), math.sin(pitch)])
    target = eye + forward * 1.04
    up = (math.sin(roll), 0.0, math.cos(roll))
    return CameraPose(
        eye_m=tuple(float(v) for v in eye),  # type: ignore[arg-type]
        target_m=tuple(float(v) for v in target),  # type: ignore[arg-type]
        up=up,
    )


def _texture(rng: np.random.Generator, path: Path) -> Path:
    """A procedural cardboard-like texture (grain, stripes or print), saved as PNG."""
    size = 64
    kind = int(rng.integers(3))
    base = rng.uniform(0.75, 1.0)
    img = np.full((size, size), base)
    if kind == 0:  # grain
        img += rng.normal(0, 0.06, (size, size))
    elif kind == 1:  # corrugation stripes
        xs = np.arange(size)
        img += 0.08 * np.sin(xs / rng.uniform(1.5, 4.0))[None, :]
    else:  # printed blocks
        for _ in range(int(rng.integers(2, 6))):
            x0, y0 = rng.integers(0, size - 8, 2)
            w, h = rng.integers(4, 20, 2)
            img[y0 : y0 + h, x0 : x0 + w] *= rng.uniform(0.3, 0.8)
    rgb = np.clip(np.stack([img] * 3, axis=-1) * 255, 0, 255).astype(np.uint8)
    cv2.imwrite(str(path), rgb)
    return path


def _box_color(rng: np.random.Generator, name: str, p_free: float) -> tuple[float, ...]:
    if rng.random() < p_free:
        rgb = rng.uniform(0.05, 0.95, 3)
    else:
        rgb = np.clip(np.asarray(PALETTE_RGB[name]) + rng.normal(0, 0.03, 3), 0, 1)
    return (*(float(v) for v in rgb), 1.0)


def _plate(
    world: ShelfWorld,
    box_id: int,
    offset: tuple[float, float],
    half_wh: tuple[float, float],
    rgb: tuple[float, ...],
) -> int:
    """A thin visual-only plate on a box's front face (label or tape); returns its body."""
    box = world.box_spec(box_id)
    pose = world.pose(box_id)
    R = np.asarray(pybullet.getMatrixFromQuaternion(pose.quat_xyzw)).reshape(3, 3)
    local = np.array([offset[0], -box.size[1] / 2 - 0.0008, offset[1]])
    centre = np.asarray(pose.position_m) + R @ local
    vis = world.client.createVisualShape(
        pybullet.GEOM_BOX, halfExtents=(half_wh[0], 0.0005, half_wh[1]), rgbaColor=(*rgb[:3], 1)
    )
    return int(
        world.client.createMultiBody(
            0, -1, vis, basePosition=centre.tolist(), baseOrientation=pose.quat_xyzw
        )
    )


def _clutter(world: ShelfWorld, rng: np.random.Generator, n: int) -> None:
    """Small objects that are not boxes: behind the shelf, beside it, on top and on the floor."""
    s = world.shelf
    for _ in range(n):
        where = int(rng.integers(4))
        if where == 0:  # between the shelf and the wall, seen through gaps
            pos = (rng.uniform(0, s.width), s.depth + rng.uniform(0.05, 0.35), rng.uniform(0, 1.5))
        elif where == 1:  # beside the shelf
            x = rng.uniform(-0.35, -0.05) if rng.random() < 0.5 else rng.uniform(1.05, 1.35)
            pos = (x, rng.uniform(-0.2, 0.3), rng.uniform(-0.1, 1.5))
        elif where == 2:  # on the top panel
            pos = (rng.uniform(0.05, s.width - 0.05), rng.uniform(0.0, s.depth), s.height + 0.08)
        else:  # on the floor in front
            pos = (rng.uniform(-0.2, 1.2), rng.uniform(-0.35, -0.05), -0.07)
        rgba = (*(float(v) for v in rng.uniform(0.05, 0.95, 3)), 1.0)
        shape = int(rng.integers(3))
        if shape == 0:
            vis = world.client.createVisualShape(
                pybullet.GEOM_CYLINDER,
                radius=float(rng.uniform(0.02, 0.05)),
                length=float(rng.uniform(0.05, 0.2)),
                rgbaColor=rgba,
            )
        elif shape == 1:
            vis = world.client.createVisualShape(
                pybullet.GEOM_SPHERE, radius=float(rng.uniform(0.02, 0.06)), rgbaColor=rgba
            )
        else:  # a sheet of paper or a sign
            vis = world.client.createVisualShape(
                pybullet.GEOM_BOX,
                halfExtents=(float(rng.uniform(0.03, 0.12)), 0.002, float(rng.uniform(0.03, 0.1))),
                rgbaColor=rgba,
            )
        world.client.createMultiBody(0, -1, vis, basePosition=[float(v) for v in pos])


def render_sample(  # noqa: PLR0915 - one randomisation recipe, read top to bottom
    seed: int, config: DatasetConfig, texture_dir: Path | None = None
) -> Sample:
    """Render one domain-randomised frame of a seeded stack, with its instance masks."""
    rng = np.random.default_rng(seed)
    n_boxes = int(min(config.max_boxes, max(1, round(rng.triangular(1, 12, 40)))))
    scene = generate_scene(seed, n_boxes)
    runtime = SimRuntime(scene, SimClock())
    try:
        world = runtime.world
        extra: dict[int, int] = {}  # plate body -> box id
        textures: list[int] = []
        if texture_dir is not None and config.p_texture > 0:
            for i in range(3):
                path = _texture(rng, texture_dir / f"tex_{seed}_{i}.png")
                textures.append(int(world.client.loadTexture(str(path))))
        for box in scene.boxes:
            body = world.body_of(box.id)
            rgba = _box_color(rng, box.color, config.p_free_color)
            if textures and rng.random() < config.p_texture:
                tex = textures[int(rng.integers(len(textures)))]
                world.client.changeVisualShape(
                    body, -1, shapeIndex=0, textureUniqueId=tex, rgbaColor=rgba
                )
            else:  # shape 0 is the box itself; its rim and label are shapes 1...
                world.client.changeVisualShape(body, -1, shapeIndex=0, rgbaColor=rgba)
            w, h = box.size[0], box.size[2]
            if rng.random() < config.p_extra_label:
                hw, hh = (
                    rng.uniform(0.02, min(0.07, w * 0.3)),
                    rng.uniform(0.015, min(0.05, h * 0.3)),
                )
                off = (rng.uniform(-w / 2 + hw, w / 2 - hw), rng.uniform(-h / 2 + hh, h / 2 - hh))
                shade = float(rng.uniform(0.8, 1.0))
                extra[_plate(world, box.id, off, (hw, hh), (shade, shade, shade))] = box.id
            if rng.random() < config.p_tape:
                tape = (*(np.asarray(PALETTE_RGB["brown"]) * rng.uniform(0.9, 1.3)).clip(0, 1),)
                hh = float(rng.uniform(0.008, 0.02))
                off = (0.0, h / 2 - hh - 0.001) if rng.random() < 0.5 else (0.0, 0.0)
                half = (w / 2 - 0.001, hh) if rng.random() < 0.7 else (hh, h / 2 - 0.001)
                if half[0] < hh:  # a vertical strip: centred, full height
                    off = (0.0, 0.0)
                extra[_plate(world, box.id, off, half, tuple(float(v) for v in tape))] = box.id
        _clutter(world, rng, int(rng.integers(0, config.clutter_max + 1)))
        if rng.random() < config.p_arm:
            op_cfg = SimOperatorConfig(
                point_gap_m=(0.03, 0.30),
                shoulder_offset_m=(
                    float(rng.uniform(0.15, 0.45)),
                    float(rng.uniform(-0.55, -0.25)),
                    float(rng.uniform(0.0, 0.40)),
                ),
                point_jitter_m=0.10,
                seed=int(rng.integers(2**31)),
            )
            op = SimOperator(op_cfg, runtime)
            op.configure()
            op.activate()
            op.point_at(int(rng.choice(scene.ids())))
            for body in runtime.overlay_bodies:
                tone = rng.uniform(0.3, 1.0, 3) if rng.random() < 0.5 else None
                if tone is not None:
                    world.client.changeVisualShape(
                        body, -1, rgbaColor=(*(float(v) for v in tone), 1.0)
                    )
        pose = jittered_pose(rng, config.pose_jitter_m, config.pose_jitter_deg)
        light = (
            float(rng.uniform(-1.0, 1.0)),
            float(rng.uniform(-1.5, -0.3)),
            float(rng.uniform(0.3, 1.5)),
        )
        r = render(
            world,
            Intrinsics(),
            pose,
            light_direction=light,
            shadow=bool(rng.random() < config.p_shadow),
        )
        inst = np.zeros_like(r.segmentation)
        for body, box_id in world.box_of_body().items():
            inst[r.segmentation == body] = box_id
        for body, box_id in extra.items():
            inst[r.segmentation == body] = box_id
        for body in runtime.overlay_bodies:
            inst[r.segmentation == body] = ARM_SEGMENT
        depth = r.depth_m.astype(np.float64)
        sigma = depth**2 * 0.08 / (390.0 * 0.095)
        depth = np.round((depth + rng.standard_normal(depth.shape) * np.nan_to_num(sigma)), 3)
        return Sample(
            rgb=r.rgb,
            depth_m=depth.astype(np.float32),
            instances=inst,
            scene=scene,
            T_shelf_cam=pose.T_shelf_cam(),
        )
    finally:
        runtime.close()


def mask_polygon(mask: npt.NDArray[np.bool_]) -> npt.NDArray[np.float64] | None:
    """One polygon (N, 2) in pixels for a mask; several parts are joined at their closest points."""
    contours, _ = cv2.findContours(
        mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE
    )
    parts = [c.reshape(-1, 2).astype(np.float64) for c in contours if len(c) >= 3]
    if not parts:
        return None
    if len(parts) == 1:
        return parts[0]
    parts.sort(key=lambda p: -cv2.contourArea(p.astype(np.float32)))
    out = parts[0]
    for p in parts[1:]:
        d = ((out[:, None, :] - p[None, :, :]) ** 2).sum(-1)
        i, j = np.unravel_index(int(np.argmin(d)), d.shape)
        rolled = np.roll(p, -int(j), axis=0)
        out = np.concatenate([out[: i + 1], rolled, rolled[:1], out[i:]])
    return out


def yolo_label_lines(instances: npt.NDArray[np.int32]) -> list[str]:
    """YOLO segmentation label lines (``class x1 y1 ...`` normalised) for an instance image."""
    h, w = instances.shape
    lines = []
    for value in np.unique(instances):
        if value == 0:
            continue
        mask = instances == value
        if int(mask.sum()) < MIN_INSTANCE_PX:
            continue
        poly = mask_polygon(mask)
        if poly is None:
            continue
        cls = 1 if value == ARM_SEGMENT else 0
        coords = " ".join(f"{x / w:.5f} {y / h:.5f}" for x, y in poly)
        lines.append(f"{cls} {coords}")
    return lines


def write_dataset(
    out_dir: Path,
    config: DatasetConfig,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Render ``config.images`` frames into a YOLO dataset; returns the data YAML path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    tex_dir = out_dir / "textures"
    tex_dir.mkdir(exist_ok=True)
    n_val = max(1, round(config.images * config.val_fraction))
    for split in ("train", "val"):
        (out_dir / "images" / split).mkdir(parents=True, exist_ok=True)
        (out_dir / "labels" / split).mkdir(parents=True, exist_ok=True)
    for i in range(config.images):
        seed = config.first_seed + i
        split = "val" if i < n_val else "train"
        sample = render_sample(seed, config, tex_dir)
        name = f"s{seed}"
        cv2.imwrite(str(out_dir / "images" / split / f"{name}.png"), sample.rgb[:, :, ::-1])
        lines = yolo_label_lines(sample.instances)
        (out_dir / "labels" / split / f"{name}.txt").write_text("\n".join(lines) + "\n")
        if progress is not None:
            progress(i + 1, config.images)
    yaml_path = out_dir / "data.yaml"
    names = "\n".join(f"  {i}: {n}" for i, n in enumerate(CLASS_NAMES))
    yaml_path.write_text(
        f"path: {out_dir.resolve()}\ntrain: images/train\nval: images/val\nnames:\n{names}\n"
    )
    (out_dir / "dataset.json").write_text(
        json.dumps({"images": config.images, "first_seed": config.first_seed, "val": n_val})
    )
    return yaml_path
