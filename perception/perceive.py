"""One RGB-D frame -> a physically consistent scene, and the pointing target.

Owns the pipeline: segment (YOLO or geometric), measure each box mask
(:mod:`perception.features`), turn the measurements into scene-format boxes
(inside the shelf, a hidden top face not trusted when a box stands on it), number
them left to right, bottom to top (rows by bottom height, then x), keep the ids of
a previous scene of the same shelf (Hungarian matching on centre distance), and
repair small inconsistencies with :func:`core.repair.repair_scene`, reporting every
correction and what :func:`sim.check.check_settled` still finds.
"""

from __future__ import annotations

import functools
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
from scipy.optimize import linear_sum_assignment

from core.contacts import Issue, check_settled
from core.frames import Frame
from core.repair import Repair, infer_hidden_supports, repair_scene
from core.scene import BOUNDS_TOL_M, Box, Scene, Shelf
from hal.kinematics import Capsule
from perception.coverage import unexplained_px
from perception.errors import ConfigError
from perception.features import FaceMeasurement, FeatureConfig, _depth, lab_image, measure_box
from perception.geometry import (
    FloatArray,
    capsule_mask,
    check_frame,
    mask_bbox,
    project,
    shelf_points,
)
from perception.pointing import PointingConfig, PointingMethod, PointingResult, point_target
from perception.segment import (
    Detection,
    GeometricSegmenter,
    Segmenter,
    SegmenterConfig,
    make_segmenter,
)

ROW_TOL_M = 0.03
MIN_BOX_SIDE_M = 0.04
#: A new box covering more than this fraction of a last-look box's front (or the
#: other way round) is that box, wherever its centre came out.
SAME_PLACE = 0.5


#: The depth segmenter's scene replaces a look's when it leaves less than this
#: fraction of what the look left unexplained.
OTHER_GAP_RATIO = 2


@dataclass(frozen=True, kw_only=True)
class PerceptionConfig:
    """Everything perception needs to know: the shelf, and each stage's settings."""

    shelf: Shelf = field(default_factory=Shelf)
    segmenter: SegmenterConfig = field(default_factory=SegmenterConfig)
    features: FeatureConfig = field(default_factory=FeatureConfig)
    pointing: PointingConfig = field(default_factory=PointingConfig)
    match_radius_m: float = 0.08
    repair: bool = True
    min_score: float = 0.4
    #: Where the arm mask comes from: "segmenter", "depth" (the geometric segmenter's
    #: blob in front of the shelf: nothing else stands between camera and shelf), or
    #: "auto" (the segmenter's, else depth).
    arm_source: str = "auto"
    #: A box of the previous scene that is not made out now is kept when at least this
    #: fraction of its front face is hidden by something in front of it (an arm), or
    #: when what shows of its face is still there.
    hidden_fraction: float = 0.6
    #: A box seen now whose face is hidden over at least this fraction (something nearer
    #: covers part of it) and whose visible part lies within where it was last time
    #: (``partial_tolerance_m``) keeps its last pose: the part seen is partial, and a
    #: partial face would put its centre off by half of what is hidden.
    partial_hidden_fraction: float = 0.05
    partial_tolerance_m: float = 0.02
    #: A face further than this in front of the shelf's front edge (y = 0) is not a box
    #: on the shelf: a box being carried away, or held up in front of the camera.
    max_overhang_m: float = 0.08
    #: A box that sinks up to this far into the box under it, or up to ``seam_fraction``
    #: of the thinner box's height: the faces' measured extents ran over the seam
    #: between them; the seam is put halfway (both get shorter). Lifting the upper box
    #: instead would move it and every box above it by the whole overlap.
    seam_m: float = 0.03
    seam_fraction: float = 0.5
    #: A scene that leaves a patch of the shelf this large (pixels) in no box
    #: (perception.coverage) is checked with the other (depth) segmenter, whose scene
    #: is used when it leaves less than half of that. 0: no check.
    unexplained_max_px: int = 6000

    def __post_init__(self) -> None:
        if not 0 <= self.seam_fraction < 1:
            raise ConfigError(
                f"PerceptionConfig.seam_fraction must be within [0, 1), got {self.seam_fraction}"
            )
        if self.arm_source not in ("auto", "segmenter", "depth"):
            raise ConfigError(
                f"PerceptionConfig.arm_source {self.arm_source!r} is unknown "
                "(allowed: auto, segmenter, depth)"
            )
        if not 0 <= self.min_score < 1:
            raise ConfigError(
                f"PerceptionConfig.min_score must be within [0, 1), got {self.min_score}"
            )
        if self.unexplained_max_px < 0:
            raise ConfigError(
                "PerceptionConfig.unexplained_max_px must be >= 0 (0: no check), "
                f"got {self.unexplained_max_px}"
            )
        if not self.match_radius_m > 0:
            raise ConfigError(
                f"PerceptionConfig.match_radius_m must be > 0, got {self.match_radius_m}"
            )


@dataclass(frozen=True)
class PerceivedBox:
    """A scene box and what was measured for it."""

    box: Box
    distance_m: float
    depth_source: str
    face_centre_m: tuple[float, float, float]
    score: float
    measurement: FaceMeasurement = field(repr=False, compare=False)


@dataclass(frozen=True)
class Perception:
    """The outcome of perceiving one frame."""

    scene: Scene
    boxes: tuple[PerceivedBox, ...]
    detections: tuple[Detection, ...] = field(repr=False)
    arm: Detection | None = field(repr=False)
    repairs: tuple[Repair, ...]
    issues: tuple[Issue, ...]
    segmenter: str
    timings_ms: dict[str, float]
    points: np.ndarray = field(repr=False, compare=False)
    #: Centres (shelf frame, m) of box faces seen in front of the shelf: a box carried,
    #: or one hanging out of the shelf. They are not in the scene.
    in_front: tuple[tuple[float, float, float], ...] = ()
    #: What perception decided about the whole look (e.g. which segmenter's scene).
    notes: tuple[str, ...] = ()

    def to_json(self) -> dict[str, Any]:
        return {
            "scene": self.scene.to_dict(),
            "boxes": [
                {
                    "id": p.box.id,
                    "distance_m": round(p.distance_m, 4),
                    "depth_source": p.depth_source,
                    "face_centre_m": [round(v, 4) for v in p.face_centre_m],
                    "score": round(p.score, 3),
                }
                for p in self.boxes
            ],
            "corrections": [*self.notes, *(str(r) for r in self.repairs)],
            "issues": [str(i) for i in self.issues],
            "segmenter": self.segmenter,
            "arm_seen": self.arm is not None,
            "in_front_m": [[round(v, 4) for v in c] for c in self.in_front],
            "timings_ms": {k: round(v, 1) for k, v in self.timings_ms.items()},
        }


class Perceiver:
    """Frames in, scenes out. Holds the segmenter (its model loads once)."""

    def __init__(self, config: PerceptionConfig | None = None, segmenter: Segmenter | None = None):
        self.config = config or PerceptionConfig()
        self.segmenter = segmenter or make_segmenter(self.config.segmenter, self.config.shelf)
        # ultralytics' predictor keeps per-call state: one frame at a time through it.
        self._lock = threading.Lock()
        self._depth_arm = GeometricSegmenter(self.config.segmenter.geometric, self.config.shelf)

    def perceive(
        self,
        frame: Frame,
        previous: Scene | None = None,
        held: frozenset[int] = frozenset(),
        *,
        cross_check: bool = False,
        robot: Sequence[Capsule] = (),
    ) -> Perception:
        """The scene in this frame; ids follow ``previous`` where boxes match by position.

        ``held``: ids (of ``previous``) of boxes a cup or a hand holds, which need no
        support under them. ``cross_check``: segment with the geometric (depth)
        segmenter instead of the configured one, for when the configured one's scene
        proved wrong (it could not stand in the twin). ``robot``: the arm's links
        (shelf frame) as its joint state puts them: what is seen there is the robot
        itself, not a box or a person's arm (boxes it hides are kept from
        ``previous`` as behind any other occluder).
        """
        check_frame(frame)
        t0 = time.perf_counter()
        robot_mask = capsule_mask(frame, robot) if robot else None
        look = functools.partial(
            self._look, frame, previous=previous, held=held, robot_mask=robot_mask
        )
        result = look(self._depth_arm if cross_check else self.segmenter)
        if not cross_check and self.config.unexplained_max_px and not self._segments_by_depth():
            result = self._check_coverage(result, look, robot_mask)
        result.timings_ms["total"] = (time.perf_counter() - t0) * 1e3
        return result

    def _segments_by_depth(self) -> bool:
        return getattr(self.segmenter, "name", None) == self._depth_arm.name

    def _look(
        self,
        frame: Frame,
        segmenter: Segmenter,
        *,
        previous: Scene | None,
        held: frozenset[int],
        robot_mask: npt.NDArray[np.bool_] | None,
    ) -> Perception:
        """The scene of ``frame`` from ``segmenter``'s masks (the robot's left out)."""
        t0 = time.perf_counter()
        with self._lock:
            dets = segmenter.segment(frame)
        if robot_mask is not None:
            dets = _not_the_robot(dets, robot_mask)
        t1 = time.perf_counter()
        result = self.from_detections(frame, dets, previous, held, robot_mask=robot_mask)
        result.timings_ms.update(segment=(t1 - t0) * 1e3, features=(time.perf_counter() - t1) * 1e3)
        return replace(result, segmenter=getattr(segmenter, "name", type(segmenter).__name__))

    def _check_coverage(
        self,
        result: Perception,
        look: Callable[[Segmenter], Perception],
        robot_mask: npt.NDArray[np.bool_] | None,
    ) -> Perception:
        """``result``, or the depth segmenter's scene of the same frame (``look``) when
        ``result`` leaves a large patch of the shelf in no box and that scene explains it."""
        gap = _unexplained(result, robot_mask)
        if gap <= self.config.unexplained_max_px:
            return result
        other = look(self._depth_arm)
        other_gap = _unexplained(other, robot_mask)
        if other_gap * OTHER_GAP_RATIO >= gap:
            return result
        note = (
            f"the {result.segmenter} segmenter left {gap} px of the shelf in no box; "
            f"the {other.segmenter} segmenter's scene ({other_gap} px) used"
        )
        return replace(other, notes=(*other.notes, note))

    def from_detections(
        self,
        frame: Frame,
        dets: list[Detection],
        previous: Scene | None = None,
        held: frozenset[int] = frozenset(),
        *,
        robot_mask: npt.NDArray[np.bool_] | None = None,
    ) -> Perception:
        """The scene from given instance masks (any segmenter, or ground truth in tests).

        ``robot_mask``: the robot's own silhouette; an arm found there is not a person's.
        """
        cfg = self.config
        shelf = cfg.shelf
        points = shelf_points(frame)
        lab = lab_image(frame.color)
        kept = [d for d in dets if d.score >= cfg.min_score]
        box_dets = sorted((d for d in kept if d.cls == "box"), key=lambda d: -d.score)
        arms = [d for d in kept if d.cls == "arm"]
        arm = max(arms, key=lambda d: d.area_px) if arms else None
        if cfg.arm_source == "depth" or (arm is None and cfg.arm_source == "auto"):
            arm = self._depth_arm.detect_arm(frame, points)
        if arm is not None and robot_mask is not None:
            arm = _without_the_robot(arm, robot_mask)
        measured, in_front = self._measure_faces(frame, points, lab, _mask_nms(box_dets, lab), arm)
        boxes = [_to_box(i + 1, m, shelf) for i, (m, _) in enumerate(measured)]
        order = _reading_order(boxes)
        ids = _stable_ids([boxes[i] for i in order], previous, cfg.match_radius_m)
        perceived = []
        final_boxes = []
        for new_id, i in zip(ids, order, strict=True):
            b = replace(boxes[i], id=new_id)
            m, score = measured[i]
            final_boxes.append(b)
            perceived.append(
                PerceivedBox(b, m.distance_m, m.depth_source, m.face_centre_m, score, m)
            )
        final_boxes, repairs = _partly_hidden(
            points, frame, previous, seen=final_boxes, held=held, cfg=cfg
        )
        perceived = [replace(p, box=b) for p, b in zip(perceived, final_boxes, strict=True)]
        kept_boxes, hidden_notes = _hidden_boxes(
            points, frame, previous, seen=final_boxes, held=held, cfg=cfg
        )
        repairs += hidden_notes
        scene = Scene(
            shelf=shelf, boxes=tuple(sorted(final_boxes + kept_boxes, key=lambda b: b.id))
        )
        if cfg.repair and scene.boxes:
            scene, seams = _split_seams(scene, cfg.seam_m, cfg.seam_fraction)
            repairs += seams
            scene, snapped = repair_scene(scene)
            repairs += snapped
            scene, inferred = infer_hidden_supports(
                scene, held=held, previous=previous, match_m=cfg.match_radius_m
            )
            repairs += inferred
            by_id = {b.id: b for b in scene.boxes}
            perceived = [replace(p, box=by_id[p.box.id]) for p in perceived]
        issues = check_settled(scene) if scene.boxes else []
        return Perception(
            scene=scene,
            boxes=tuple(perceived),
            detections=tuple(dets),
            arm=arm,
            repairs=tuple(repairs),
            issues=tuple(issues),
            segmenter=getattr(self.segmenter, "name", type(self.segmenter).__name__),
            timings_ms={},
            points=points,
            in_front=tuple(in_front),
        )

    def _measure_faces(
        self,
        frame: Frame,
        points: FloatArray,
        lab: FloatArray,
        box_dets: list[Detection],
        arm: Detection | None,
    ) -> tuple[list[tuple[FaceMeasurement, float]], list[tuple[float, float, float]]]:
        """Each box detection's front face (with its score), without duplicates, hidden
        top faces distrusted; and the centres of the faces seen in front of the shelf
        (carried, or hanging out of it), which are not boxes on the shelf."""
        cfg = self.config
        masks = exclusive_masks([d.mask for d in box_dets], lab)
        claimed = np.zeros(frame.depth_m.shape, dtype=np.int32)
        for mk in masks:
            claimed += mk
        if arm is not None:
            claimed += arm.mask.astype(np.int32) * 1000
        measured: list[tuple[FaceMeasurement, float]] = []
        in_front: list[tuple[float, float, float]] = []
        for d, mk in zip(box_dets, masks, strict=True):
            m = measure_box(
                frame,
                points=points,
                lab=lab,
                mask=mk,
                claimed=claimed,
                shelf=cfg.shelf,
                config=cfg.features,
            )
            if m is None or min(m.width_m, m.height_m) < MIN_BOX_SIDE_M:
                continue
            if m.width_m > cfg.shelf.width or m.height_m > cfg.shelf.height:
                continue  # larger than the shelf: a person or the background, not a box
            if m.face_centre_m[1] < -cfg.max_overhang_m:
                in_front.append(m.face_centre_m)  # carried, or hanging out of the shelf
                continue
            if any(_same_face(m, k) for k, _ in measured):
                continue  # a duplicate detection of a box already measured
            measured.append((m, d.score))
        return _distrust_hidden_faces(measured, cfg.shelf, cfg.features), in_front

    def point(
        self, frame: Frame, perception: Perception, method: PointingMethod | None = None
    ) -> PointingResult:
        """Which box of ``perception.scene`` the person points at in ``frame``.

        The arm comes from ``perception`` (the same frame) when it saw one.
        """
        arm = perception.arm.mask if perception.arm is not None else None
        cam = np.asarray(frame.T_shelf_cam, dtype=np.float64)[:3, 3]
        return point_target(
            perception.points,
            arm,
            scene=perception.scene,
            camera_m=cam,
            config=self.config.pointing,
            method=method,
        )


def _without_the_robot(arm: Detection, robot: npt.NDArray[np.bool_]) -> Detection | None:
    """A person's arm, with what the robot's silhouette covers taken out: None when it
    was mostly the robot (what is left is too small to be an arm)."""
    rest = arm.mask & ~robot
    if rest.sum() < 0.5 * arm.area_px:
        return None
    return replace(arm, mask=rest)


def _not_the_robot(dets: list[Detection], robot: npt.NDArray[np.bool_]) -> list[Detection]:
    """Detections that are not mostly the robot's own silhouette."""
    if not robot.any():
        return dets
    return [d for d in dets if (d.mask & robot).sum() <= 0.5 * max(1, d.area_px)]


#: A shared pixel goes by colour when it is this much nearer (CIE76) to one mask's
#: median colour than to the other's.
COLOUR_MARGIN = 10.0


def _unexplained(result: Perception, robot_mask: npt.NDArray[np.bool_] | None) -> int:
    """Pixels of the largest patch of shelf that ``result``'s boxes leave unexplained
    (the arms, a person's and the robot's, are not boxes)."""
    ignore = None if result.arm is None else result.arm.mask
    if robot_mask is not None:
        ignore = robot_mask if ignore is None else ignore | robot_mask
    return unexplained_px(result.points, result.scene, ignore)


def _mask_nms(
    dets: list[Detection], lab: FloatArray | None = None, max_covered: float = 0.5
) -> list[Detection]:
    """Drop a detection (highest score first) whose mask lies mostly inside kept masks.

    With ``lab`` (the frame in CIE Lab), a shared pixel does not count as covered when
    its colour is clearly (``COLOUR_MARGIN``) nearer this mask's median colour than the
    kept mask's: a mask that bled over a box of another colour (a wide box's mask
    reaching up onto a small box on it) does not hide that box. Masks of one colour
    (a duplicate of the same box) fall back to plain cover. Medians are taken over
    the pixels a mask does not share.
    """
    if len(dets) < 2:
        return dets
    owner = np.full(dets[0].mask.shape, -1, dtype=np.int32)
    medians: list[FloatArray] = []
    kept: list[Detection] = []
    for d in dets:
        area = d.area_px
        shared = d.mask & (owner >= 0)
        own = None if lab is None or not area else _median_colour(lab, d.mask, shared)
        if area and shared.any():
            covered = int(shared.sum())
            if own is not None and lab is not None:
                px = lab[shared]
                theirs = np.asarray(medians)[owner[shared]]
                near_them = np.linalg.norm(px - theirs, axis=1)
                near_me = np.linalg.norm(px - own, axis=1)
                covered = int((near_me + COLOUR_MARGIN >= near_them).sum())
            if covered > max_covered * area:
                continue
        owner[d.mask & (owner < 0)] = len(kept)
        medians.append(own if own is not None else np.zeros(3))
        kept.append(d)
    return kept


def _median_colour(
    lab: FloatArray, mask: npt.NDArray[np.bool_], shared: npt.NDArray[np.bool_]
) -> FloatArray:
    """Median Lab of a mask over the pixels it does not share (all, if it shares all)."""
    alone = mask & ~shared
    return np.asarray(np.median(lab[alone if alone.any() else mask], axis=0), dtype=np.float64)


def exclusive_masks(masks: list[np.ndarray], lab: FloatArray | None = None) -> list[np.ndarray]:
    """Masks without overlaps: a pixel several masks hold goes to the one it lies deepest in.

    YOLO masks of stacked boxes overlap by a few pixels, and both boxes' faces lie in one
    plane there, so without this each box would grow by the overlap. With ``lab`` (the
    frame in CIE Lab), a contested pixel whose colour is clearly that of another
    claimant (a wide box's mask reaching over a small box of another colour) goes to it.
    """
    if len(masks) < 2:
        return list(masks)
    shape = masks[0].shape
    best = np.zeros(shape, dtype=np.float32)
    owner = np.full(shape, -1, dtype=np.int32)
    claims = np.zeros(shape, dtype=np.int32)
    for i, m in enumerate(masks):
        bb = mask_bbox(m)
        if bb is None:
            continue
        claims += m
        sl = (slice(bb[0], bb[1]), slice(bb[2], bb[3]))
        crop = np.pad(m[sl].astype(np.uint8), 1)
        dist = cv2.distanceTransform(crop, cv2.DIST_L2, 3)[1:-1, 1:-1]
        win = dist > best[sl]
        best[sl] = np.where(win, dist, best[sl])
        owner[sl] = np.where(win, i, owner[sl])
    if lab is not None and (claims > 1).any():
        _recolour_contested(masks, lab, owner, claims > 1)
    return [m & (owner == i) for i, m in enumerate(masks)]


def _recolour_contested(
    masks: list[np.ndarray],
    lab: FloatArray,
    owner: npt.NDArray[np.int32],
    contested: npt.NDArray[np.bool_],
) -> None:
    """Give each contested pixel to the claimant of clearly the nearest colour (in place)."""
    px = lab[contested]
    far = np.full((len(masks), len(px)), np.inf)
    for i, m in enumerate(masks):
        if m.any():
            near = np.linalg.norm(px - _median_colour(lab, m, contested), axis=1)
            far[i] = np.where(m[contested], near, np.inf)
    now = owner[contested]
    at_owner = far[np.maximum(now, 0), np.arange(len(px))]
    nearest = np.argmin(far, axis=0)
    better = far[nearest, np.arange(len(px))] + COLOUR_MARGIN < at_owner
    owner[contested] = np.where(better, nearest, now)


def _same_face(a: FaceMeasurement, b: FaceMeasurement) -> bool:
    if math.dist(a.face_centre_m, b.face_centre_m) > 0.5 * max(a.width_m, a.height_m):
        return False
    overlap = np.logical_and(a.face_mask, b.face_mask).sum()
    return bool(overlap > 0.5 * min(a.face_px, b.face_px))


def _distrust_hidden_faces(
    measured: list[tuple[FaceMeasurement, float]], shelf: Shelf, features: FeatureConfig
) -> list[tuple[FaceMeasurement, float]]:
    """A top face under another box, or a side face beside one, shows only part of its depth."""
    out = []
    for i, (meas, score) in enumerate(measured):
        m = meas
        top, side = m.top_depth_m, m.side_depth_m
        mx0, mx1 = m.face_centre_m[0] - m.width_m / 2, m.face_centre_m[0] + m.width_m / 2
        mz0, mz1 = m.face_centre_m[2] - m.height_m / 2, m.face_centre_m[2] + m.height_m / 2
        for j, (o, _) in enumerate(measured):
            if i == j:
                continue
            ox0, ox1 = o.face_centre_m[0] - o.width_m / 2, o.face_centre_m[0] + o.width_m / 2
            oz0, oz1 = o.face_centre_m[2] - o.height_m / 2, o.face_centre_m[2] + o.height_m / 2
            x_overlap = min(mx1, ox1) - max(mx0, ox0)
            z_overlap = min(mz1, oz1) - max(mz0, oz0)
            if x_overlap > 0.01 and abs(oz0 - mz1) < 0.03:
                top = None
            if z_overlap > 0.01 and (abs(ox0 - mx1) < 0.04 or abs(mx0 - ox1) < 0.04):
                side = None
        if (top, side) != (m.top_depth_m, m.side_depth_m):
            depth, source = _depth(
                width=m.width_m,
                height=m.height_m,
                top_d=top,
                side_d=side,
                shelf=shelf,
                c=features,
            )
            shift = (depth - m.depth_m) / 2
            th = math.radians(m.yaw_deg)
            cx, cy, cz = m.centre_m
            m = replace(
                m,
                depth_m=depth,
                depth_source=source,
                centre_m=(cx - math.sin(th) * shift, cy + math.cos(th) * shift, cz),
            )
        out.append((m, score))
    return out


def _to_box(box_id: int, m: FaceMeasurement, shelf: Shelf) -> Box:
    """A scene box from a measurement, moved inside the shelf where it pokes out."""
    w, d, h = m.width_m, m.depth_m, m.height_m
    yaw = max(-180.0, min(180.0, m.yaw_deg))
    x, y, z = m.centre_m
    h = min(h, shelf.height)
    z = min(max(z, h / 2), shelf.height - h / 2)
    y = min(max(y, 0.0), shelf.depth)
    box = Box(
        id=box_id, size=(w, d, h), position=(x, y, z), yaw_deg=yaw, color=m.color, label=m.label
    )
    x0, x1 = box.extent_x()
    if x1 - x0 > shelf.width:
        # The footprint's x extent is w |cos yaw| + d |sin yaw|: narrow w until it fits.
        c = max(abs(math.cos(math.radians(yaw))), 0.05)
        w = max(MIN_BOX_SIDE_M, w - (x1 - x0 - shelf.width + BOUNDS_TOL_M) / c)
        box = replace(box, size=(w, d, h))
        x0, x1 = box.extent_x()
    if x0 < 0:
        x -= x0
    elif x1 > shelf.width:
        x -= x1 - shelf.width
    return replace(box, position=(round(x, 4), round(y, 4), round(z, 4)))


def _reading_order(boxes: list[Box]) -> list[int]:
    """Indices in reading order for ids: rows by bottom height (bottom first), then x."""
    idx = sorted(range(len(boxes)), key=lambda i: boxes[i].bottom_z)
    rows: list[list[int]] = []
    for i in idx:
        if rows and boxes[i].bottom_z - boxes[rows[-1][0]].bottom_z <= ROW_TOL_M:
            rows[-1].append(i)
        else:
            rows.append([i])
    return [i for row in rows for i in sorted(row, key=lambda j: boxes[j].position[0])]


def _hidden_boxes(
    points: FloatArray,
    frame: Frame,
    previous: Scene | None,
    *,
    seen: list[Box],
    held: frozenset[int],
    cfg: PerceptionConfig,
) -> tuple[list[Box], list[Repair]]:
    """Boxes of ``previous`` not seen now, although the depth image says they are there.

    A box is kept when most of its front face is hidden by something in front of it
    (at least ``hidden_fraction``, nearer by 3 cm or more), or when what shows of its
    face is still at the face's depth (70 % of it): an arm held out hides boxes and
    confuses the segmenter, it does not remove them. A box whose face is gone where
    it can be seen is not kept, nor one whose place a box seen now takes (more than
    a fifth of its front), nor a held one (it moves with the hand or the cup).
    """
    if previous is None:
        return [], []
    kept: list[Box] = []
    notes: list[Repair] = []
    skip = {b.id for b in seen} | held
    for b in previous.boxes:
        if b.id in skip or any(b.front_overlap(o) > 0.2 for o in seen):
            continue
        cover = _face_cover(points, frame, b, inset=0.8)
        if cover is None:
            continue
        hidden, shows, on_face = cover
        if hidden >= cfg.hidden_fraction or (shows >= 20 and on_face >= 0.7 * shows):
            kept.append(b)
            notes.append(
                Repair(
                    b.id,
                    "kept",
                    (0.0, 0.0, 0.0),
                    f"not made out in this frame ({hidden:.0%} of its face hidden), "
                    "but its face is still there: kept from the last look",
                )
            )
    return kept, notes


def _face_cover(
    points: FloatArray, frame: Frame, box: Box, *, inset: float
) -> tuple[float, int, int] | None:
    """How the depth image sees ``box``'s front face (its central ``inset`` part).

    Returns (fraction hidden by something 3 cm or more in front of the face, points
    not hidden, points on the face within 2 cm), or None when the face is out of view.
    """
    h, w = points.shape[:2]
    face_y = box.position[1] - box.size[1] / 2
    hx, hz = inset / 2 * box.size[0], inset / 2 * box.size[2]
    x, z = box.position[0], box.position[2]
    corners = np.array([[x + sx * hx, face_y, z + sz * hz] for sx in (-1, 1) for sz in (-1, 1)])
    uv = project(frame, corners)
    u0, v0 = np.floor(uv.min(axis=0)).astype(int)
    u1, v1 = np.ceil(uv.max(axis=0)).astype(int)
    u0, u1, v0, v1 = max(u0, 0), min(u1, w), max(v0, 0), min(v1, h)
    if u1 - u0 < 2 or v1 - v0 < 2:
        return None
    y = points[v0:v1:2, u0:u1:2, 1]
    y = y[np.isfinite(y)]
    if y.size < 20:
        return None
    front = y < face_y - 0.03
    return float(front.mean()), int((~front).sum()), int((np.abs(y - face_y) < 0.02).sum())


def _partly_hidden(
    points: FloatArray,
    frame: Frame,
    previous: Scene | None,
    *,
    seen: list[Box],
    held: frozenset[int],
    cfg: PerceptionConfig,
) -> tuple[list[Box], list[Repair]]:
    """Seen boxes, each partly hidden one at its last pose when what shows fits in it.

    Something in front of a face (an arm, a carried box) leaves a partial mask,
    whose centre is off by half of what is hidden: a box would seem to move when
    an arm passes. A box that really moved shows outside where it was, has lost
    both edges along an axis, or is at another depth; it keeps its new measurement.
    """
    if previous is None:
        return seen, []
    last = {b.id: b for b in previous.boxes}
    # A partial face can be off by more than the match radius and get a new id: it
    # may still be the partial view of a box of the last look that nothing matched.
    unmatched = [p for p in previous.boxes if p.id not in {b.id for b in seen} | held]
    out: list[Box] = []
    notes: list[Repair] = []
    for b in seen:
        p = last.get(b.id)
        if p is None:
            p = next((q for q in unmatched if _fits_in(b, q, cfg.partial_tolerance_m)), None)
        cover = None if p is None or p.id in held else _face_cover(points, frame, p, inset=0.96)
        if p is None or cover is None or cover[0] < cfg.partial_hidden_fraction:
            out.append(b)
            continue
        if not _fits_in(b, p, cfg.partial_tolerance_m):
            out.append(b)
            continue
        if p in unmatched:
            unmatched.remove(p)
        out.append(p)
        notes.append(
            Repair(
                p.id,
                "kept",
                (0.0, 0.0, 0.0),
                f"{cover[0]:.0%} of its face hidden; what shows fits where it was: "
                "kept from the last look",
            )
        )
    return out, notes


def _fits_in(seen: Box, last: Box, tol_m: float) -> bool:
    """Whether ``seen``'s face is ``last``'s with a part hidden.

    Along x and along z the seen extent lies within the last one and keeps at
    least one of its edges (something in front cuts a face from a side; a box
    that moved shifts both edges), and the face is at the same depth.
    """
    for (s0, s1), (l0, l1) in (
        (seen.extent_x(), last.extent_x()),
        ((seen.bottom_z, seen.top_z), (last.bottom_z, last.top_z)),
    ):
        inside = s0 >= l0 - tol_m and s1 <= l1 + tol_m
        if not inside or min(abs(s0 - l0), abs(s1 - l1)) > tol_m:
            return False
    return abs(seen.extent_y()[0] - last.extent_y()[0]) <= tol_m


def _split_seams(scene: Scene, seam_m: float, seam_fraction: float) -> tuple[Scene, list[Repair]]:
    """Put the seam between a box and the box it sinks into halfway, bottom-up.

    A face's measured extent runs over its edges by about a pixel and a rim; two
    stacked boxes then overlap by a few millimetres. Lifting the upper box onto the
    lower one (the generic repair) adds the overlap to every box above; splitting
    it keeps each box's outer edges where they were measured.
    """
    boxes = {b.id: b for b in scene.boxes}
    notes: list[Repair] = []
    for box_id in sorted(boxes, key=lambda i: (boxes[i].bottom_z, i)):
        top = boxes[box_id]
        (x0, x1), (y0, y1) = top.extent_x(), top.extent_y()
        under = [
            b
            for b in boxes.values()
            if b.id != box_id
            and 0
            < b.top_z - top.bottom_z
            <= max(seam_m, seam_fraction * min(top.size[2], b.size[2]))
            and b.bottom_z < top.bottom_z
            and min(x1, b.extent_x()[1]) - max(x0, b.extent_x()[0]) > 0.3 * (x1 - x0)
            and min(y1, b.extent_y()[1]) - max(y0, b.extent_y()[0]) > 0
        ]
        if not under:
            continue
        sink = max(b.top_z for b in under) - top.bottom_z
        seam = top.bottom_z + sink / 2
        boxes[box_id] = _with_z_extent(top, seam, top.top_z)
        for b in under:
            if b.top_z > seam:
                boxes[b.id] = _with_z_extent(b, b.bottom_z, seam)
        notes.append(
            Repair(
                box_id,
                "seam",
                (0.0, 0.0, sink / 2),
                f"sank {sink * 1000:.1f} mm into the box under it: the seam put halfway",
            )
        )
    return scene.replace_boxes([boxes[b.id] for b in scene.boxes]), notes


def _with_z_extent(box: Box, bottom: float, top: float) -> Box:
    w, d, _ = box.size
    x, y, _ = box.position
    return replace(
        box, size=(w, d, round(top - bottom, 6)), position=(x, y, round((top + bottom) / 2, 6))
    )


def _shared_front(a: Box, b: Box) -> float:
    return max(a.front_overlap(b), b.front_overlap(a))


def _stable_ids(boxes: list[Box], previous: Scene | None, radius_m: float) -> list[int]:
    """1..n in order, or the ids of ``previous`` for boxes that match by centre distance
    or, failing that, by the front they share."""
    if previous is None or not previous.boxes or not boxes:
        return list(range(1, len(boxes) + 1))
    cost = np.array([[math.dist(b.position, p.position) for p in previous.boxes] for b in boxes])
    rows, cols = linear_sum_assignment(cost)
    ids: list[int | None] = [None] * len(boxes)
    for r, c in zip(rows, cols, strict=True):
        if cost[r, c] <= radius_m:
            ids[r] = previous.boxes[c].id
    # A box whose centre is off (seen better now, seen partly, or inferred last time)
    # is still the box of the last look whose front it covers for the most part.
    free = [p for p in previous.boxes if p.id not in ids]
    for r, b in enumerate(boxes):
        if ids[r] is not None or not free:
            continue
        p = max(free, key=lambda q: _shared_front(b, q))
        if _shared_front(b, p) > SAME_PLACE:
            ids[r] = p.id
            free.remove(p)
    nxt = max(previous.ids()) + 1
    out = []
    for i in ids:
        if i is None:
            out.append(nxt)
            nxt += 1
        else:
            out.append(i)
    return out
