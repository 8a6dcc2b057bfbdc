"""Evaluation of perception on seeded worlds that training never saw.

Owns ``shelfmate eval perception``'s measurements, for each segmenter: COCO-style
mask AP of the box class (IoU 0.50:0.05:0.95, 101-point interpolation, computed
here against the exact masks of the segmentation buffer; ground-truth boxes with
fewer than :data:`MIN_GT_PX` visible pixels are "ignore" regions), centre, front
-face centre, size and yaw errors of boxes matched to the ground truth (Hungarian
on centre distance), colour and label accuracy, pointing accuracy of both
methods over randomised pointing trials, and latency per frame.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.optimize import linear_sum_assignment

from core.frames import Pose
from core.motion import ExtractMotion
from core.scene import Scene
from hal.clock import SimClock
from hal.errors import HalError
from hal.factory import DeviceSpec, Rig, RigConfig, create_rig
from hal.kinematics import TOOL_INTO_SHELF, link_capsules
from hal.sim.camera import ARM_SEGMENT, SimCamera
from hal.sim.operator import SimOperator
from perception.dataset import TRAIN_FIRST_SEED
from perception.perceive import Perceiver, Perception, PerceptionConfig
from perception.segment import Detection
from sim.generator import generate_scene

MIN_GT_PX = 100
MATCH_RADIUS_M = 0.15
IOU_THRESHOLDS = np.round(np.arange(0.5, 0.96, 0.05), 2)


@dataclass
class _Acc:
    """What one segmenter accumulates over the worlds."""

    ap_records: list[tuple[float, npt.NDArray[np.bool_], npt.NDArray[np.bool_]]] = field(
        default_factory=list
    )
    n_gt: int = 0
    centre_mm: list[float] = field(default_factory=list)
    face_mm: list[float] = field(default_factory=list)
    size_wh_mm: list[float] = field(default_factory=list)
    size_d_mm: list[float] = field(default_factory=list)
    yaw_deg: list[float] = field(default_factory=list)
    color_ok: list[bool] = field(default_factory=list)
    label_ok: list[bool] = field(default_factory=list)
    matched: int = 0
    truth_boxes: int = 0
    perceived: int = 0
    latency_ms: list[float] = field(default_factory=list)
    pointing: dict[str, list[str]] = field(default_factory=lambda: {"fingertip": [], "ray": []})
    pointing_ms: list[float] = field(default_factory=list)
    false_pointing: int = 0
    still_frames: int = 0
    repairs: int = 0
    issues: int = 0
    #: Frames with the robot arm reaching toward a box, perceived after a clear look.
    robot_frames: int = 0
    robot_truth_boxes: int = 0
    robot_matched: int = 0
    robot_centre_mm: list[float] = field(default_factory=list)
    robot_false_pointing: int = 0


def _match_det(
    dets: Sequence[Detection], truth: npt.NDArray[np.int32], gt_ids: list[int]
) -> tuple[list[float], npt.NDArray[np.float64], npt.NDArray[np.bool_]]:
    """Scores, IoU matrix (dets x gts) and the gts' ignore flags."""
    areas = np.array([(truth == g).sum() for g in gt_ids], dtype=np.float64)
    index = {g: i for i, g in enumerate(gt_ids)}
    iou = np.zeros((len(dets), len(gt_ids)))
    for i, d in enumerate(dets):
        ids, counts = np.unique(truth[d.mask], return_counts=True)
        for g, n in zip(ids, counts, strict=True):
            j = index.get(int(g))
            if j is not None:
                iou[i, j] = n / (d.area_px + areas[j] - n)
    return [d.score for d in dets], iou, areas < MIN_GT_PX


def ap_records(
    dets: Sequence[Detection], truth: npt.NDArray[np.int32], gt_ids: list[int]
) -> tuple[list[tuple[float, npt.NDArray[np.bool_], npt.NDArray[np.bool_]]], int]:
    """Per detection: score, TP flag per IoU threshold, ignore flag per threshold; and #GT."""
    scores, iou, ignore = _match_det(dets, truth, gt_ids)
    order = np.argsort(-np.asarray(scores), kind="stable")
    out = []
    tps = np.zeros((len(dets), len(IOU_THRESHOLDS)), dtype=bool)
    ign = np.zeros_like(tps)
    for k, t in enumerate(IOU_THRESHOLDS):
        used = np.zeros(len(gt_ids), dtype=bool)
        for i in order:
            cand = np.where(~used & (iou[i] >= t))[0]
            if cand.size == 0:
                continue
            # Prefer real ground truth over ignore regions (COCO).
            real = cand[~ignore[cand]]
            j = (
                int(real[np.argmax(iou[i, real])])
                if real.size
                else int(cand[np.argmax(iou[i, cand])])
            )
            used[j] = True
            if ignore[j]:
                ign[i, k] = True
            else:
                tps[i, k] = True
    for i in range(len(dets)):
        out.append((scores[i], tps[i], ign[i]))
    return out, int((~ignore).sum())


def mask_ap(
    records: list[tuple[float, npt.NDArray[np.bool_], npt.NDArray[np.bool_]]], n_gt: int
) -> tuple[float, float]:
    """(AP50, AP50-95) from accumulated detection records, 101-point interpolation."""
    if n_gt == 0:
        return (math.nan, math.nan)
    if not records:
        return (0.0, 0.0)
    scores = np.array([r[0] for r in records])
    tp = np.stack([r[1] for r in records])
    ig = np.stack([r[2] for r in records])
    order = np.argsort(-scores, kind="stable")
    aps = []
    for k in range(len(IOU_THRESHOLDS)):
        keep = ~ig[order, k]
        t = tp[order, k][keep].astype(np.float64)
        ctp, cfp = np.cumsum(t), np.cumsum(1 - t)
        recall = ctp / n_gt
        precision = ctp / np.maximum(ctp + cfp, 1e-9)
        precision = np.maximum.accumulate(precision[::-1])[::-1]
        grid = np.linspace(0, 1, 101)
        idx = np.searchsorted(recall, grid, side="left")
        p = np.array([precision[i] if i < len(precision) else 0.0 for i in idx])
        aps.append(float(p.mean()))
    return aps[0], float(np.mean(aps))


def _match_boxes(perceived: Scene, truth: Scene) -> list[tuple[int, int]]:
    if not perceived.boxes or not truth.boxes:
        return []
    cost = np.array(
        [[math.dist(p.position, t.position) for t in truth.boxes] for p in perceived.boxes]
    )
    rows, cols = linear_sum_assignment(cost)
    return [
        (perceived.boxes[r].id, truth.boxes[c].id)
        for r, c in zip(rows, cols, strict=True)
        if cost[r, c] <= MATCH_RADIUS_M
    ]


def _pct(v: list[float], q: float) -> float | None:
    return round(float(np.percentile(v, q)), 2) if v else None


def evaluate(  # noqa: PLR0915 - one measurement loop, read top to bottom
    perceivers: dict[str, Perceiver],
    worlds: int,
    *,
    first_seed: int = 0,
    pointing_trials: int = 3,
    max_boxes: int = 30,
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, Any]:
    """Measure every perceiver on ``worlds`` seeded worlds (seeds below the training seeds)."""
    if worlds < 1:
        raise ValueError(f"--worlds must be >= 1, got {worlds}")
    if first_seed + worlds > TRAIN_FIRST_SEED:
        raise ValueError(
            f"evaluation seeds must stay below the training seeds ({TRAIN_FIRST_SEED})"
        )
    accs = {name: _Acc() for name in perceivers}
    trials_total = trials_visible = 0
    for w in range(worlds):
        seed = first_seed + w
        rng = np.random.default_rng(seed)
        scene = generate_scene(seed, int(rng.integers(1, max_boxes + 1)))
        cam = DeviceSpec(settings={"seed": seed})
        with create_rig(RigConfig(camera=cam), scene=scene) as rig:
            assert rig.runtime is not None  # simulated devices always have one
            truth_scene = rig.runtime.world.to_scene()
            camera, person = rig.camera, rig.operator
            assert isinstance(camera, SimCamera)
            assert isinstance(person, SimOperator)
            frame = rig.camera.read()
            truth = camera.truth().copy()
            gt_ids = [int(i) for i in np.unique(truth) if i > 0]
            results = {}
            for name, perceiver in perceivers.items():
                acc = accs[name]
                t0 = time.perf_counter()
                res = perceiver.perceive(frame)
                acc.latency_ms.append((time.perf_counter() - t0) * 1e3)
                results[name] = res
                recs, n_gt = ap_records(
                    [d for d in res.detections if d.cls == "box"], truth, gt_ids
                )
                acc.ap_records.extend(recs)
                acc.n_gt += n_gt
                acc.repairs += len(res.repairs)
                acc.issues += len(res.issues)
                acc.truth_boxes += len(truth_scene.boxes)
                acc.perceived += len(res.scene.boxes)
                pairs = _match_boxes(res.scene, truth_scene)
                acc.matched += len(pairs)
                fronts = {p.box.id: p.face_centre_m for p in res.boxes}
                for pid, tid in pairs:
                    pb, tb = res.scene.box(pid), truth_scene.box(tid)
                    acc.centre_mm.append(math.dist(pb.position, tb.position) * 1e3)
                    th = math.radians(tb.yaw_deg)
                    tf = (
                        tb.position[0] + math.sin(th) * tb.size[1] / 2,
                        tb.position[1] - math.cos(th) * tb.size[1] / 2,
                        tb.position[2],
                    )
                    if pid in fronts:  # boxes inferred (not seen) have no measured face
                        acc.face_mm.append(math.dist(fronts[pid], tf) * 1e3)
                    acc.size_wh_mm += [
                        abs(pb.size[0] - tb.size[0]) * 1e3,
                        abs(pb.size[2] - tb.size[2]) * 1e3,
                    ]
                    acc.size_d_mm.append(abs(pb.size[1] - tb.size[1]) * 1e3)
                    acc.yaw_deg.append(abs(pb.yaw_deg - tb.yaw_deg))
                    acc.color_ok.append(pb.color == tb.color)
                    acc.label_ok.append(pb.label == tb.label)
                # No arm in this frame: anything but "not pointing" is a false alarm.
                acc.still_frames += 1
                if perceiver.point(frame, res).pointing:
                    acc.false_pointing += 1
            ids = truth_scene.ids()
            targets = rng.choice(ids, size=min(pointing_trials, len(ids)), replace=False)
            for target in targets:
                person.point_at(int(target))
                frame2 = rig.camera.read()
                visible = int((camera.truth() == ARM_SEGMENT).sum()) >= 200
                trials_total += 1
                trials_visible += visible
                for name, perceiver in perceivers.items():
                    acc = accs[name]
                    res = results[name]
                    matched = dict(_match_boxes(res.scene, truth_scene))
                    res2 = perceiver.perceive(frame2, previous=res.scene)
                    # The boxes come from the frame before the person pointed (the arm
                    # hides some); the arm from this one. Timed: the pointing step only.
                    pointed = replace(res2, scene=res.scene)
                    for method in ("fingertip", "ray"):
                        t0 = time.perf_counter()
                        r = perceiver.point(frame2, pointed, method)
                        if method == "ray":
                            acc.pointing_ms.append((time.perf_counter() - t0) * 1e3)
                        if not r.pointing:
                            outcome = "not_pointing"
                        elif r.box_id is not None and matched.get(r.box_id) == int(target):
                            outcome = "correct_ambiguous" if r.ambiguous else "correct"
                        else:
                            outcome = "wrong_ambiguous" if r.ambiguous else "wrong"
                        acc.pointing[method].append(outcome)
                person.point_at(None)
            _with_the_robot_in_view(
                rig, truth_scene, perceivers=perceivers, results=results, accs=accs, rng=rng
            )
        if progress is not None:
            progress(w + 1, worlds)
    out: dict[str, Any] = {
        "worlds": worlds,
        "seeds": [first_seed, first_seed + worlds - 1],
        "pointing_trials": trials_total,
        "pointing_trials_arm_visible": trials_visible,
        "segmenters": {},
    }
    for name, acc in accs.items():
        ap50, ap = mask_ap(acc.ap_records, acc.n_gt)
        point: dict[str, Any] = {}
        for method, outcomes in acc.pointing.items():
            n = len(outcomes)
            ok = sum(o.startswith("correct") for o in outcomes)
            point[method] = {
                "trials": n,
                "accuracy": round(ok / n, 4) if n else None,
                "ambiguous": sum(o.endswith("ambiguous") for o in outcomes),
                "wrong": sum(o.startswith("wrong") for o in outcomes),
                "not_pointing": outcomes.count("not_pointing"),
            }
        out["segmenters"][name] = {
            "mask_map50": round(ap50, 4),
            "mask_map50_95": round(ap, 4),
            "truth_boxes": acc.truth_boxes,
            "perceived_boxes": acc.perceived,
            "matched_boxes": acc.matched,
            "centroid_err_mm": {"median": _pct(acc.centre_mm, 50), "p95": _pct(acc.centre_mm, 95)},
            "front_face_centre_err_mm": {
                "median": _pct(acc.face_mm, 50),
                "p95": _pct(acc.face_mm, 95),
            },
            "size_err_mm": {
                "median": _pct(acc.size_wh_mm, 50),
                "p95": _pct(acc.size_wh_mm, 95),
                "depth_median": _pct(acc.size_d_mm, 50),
                "depth_p95": _pct(acc.size_d_mm, 95),
            },
            "yaw_err_deg": {"median": _pct(acc.yaw_deg, 50), "p95": _pct(acc.yaw_deg, 95)},
            "color_accuracy": round(float(np.mean(acc.color_ok)), 4) if acc.color_ok else None,
            "label_accuracy": round(float(np.mean(acc.label_ok)), 4) if acc.label_ok else None,
            "latency_ms": {"median": _pct(acc.latency_ms, 50), "p95": _pct(acc.latency_ms, 95)},
            "pointing": point,
            "pointing_latency_ms": {
                "median": _pct(acc.pointing_ms, 50),
                "p95": _pct(acc.pointing_ms, 95),
            },
            "false_pointing_without_arm": acc.false_pointing,
            "frames_without_arm": acc.still_frames,
            "robot_in_view": {
                "frames": acc.robot_frames,
                "truth_boxes": acc.robot_truth_boxes,
                "matched_boxes": acc.robot_matched,
                "centroid_err_mm": {
                    "median": _pct(acc.robot_centre_mm, 50),
                    "p95": _pct(acc.robot_centre_mm, 95),
                },
                "false_pointing": acc.robot_false_pointing,
            },
            "repairs": acc.repairs,
            "issues_after_repair": acc.issues,
        }
    return out


def _with_the_robot_in_view(
    rig: Rig,
    truth_scene: Scene,
    *,
    perceivers: dict[str, Perceiver],
    results: dict[str, Perception],
    accs: dict[str, _Acc],
    rng: np.random.Generator,
) -> None:
    """The arm reaches to 10 cm in front of a random box; each perceiver looks again with
    its clear look as the previous scene and the robot's silhouette from its joint
    state, as the cell does. Boxes found, their centroids, and the robot taken for a
    pointing person."""
    box = truth_scene.box(int(rng.choice(truth_scene.ids())))
    grip = ExtractMotion().grip_point(box)
    try:
        rig.arm.move_linear(Pose((grip[0], grip[1] - 0.10, grip[2]), TOOL_INTO_SHELF))
    except HalError:
        return  # out of reach: the robot would not go there
    clock = rig.clock
    assert isinstance(clock, SimClock)
    while rig.arm.state().moving:
        clock.advance(0.1)
    if rig.arm.state().fault is not None:
        rig.arm.reset_fault()
        return
    frame = rig.camera.read()
    q = np.asarray(rig.arm.state().q_rad, dtype=np.float64)
    robot = link_capsules(rig.arm.spec().model().frames(q))
    for name, perceiver in perceivers.items():
        acc = accs[name]
        res = perceiver.perceive(frame, previous=results[name].scene, robot=robot)
        acc.robot_frames += 1
        acc.robot_truth_boxes += len(truth_scene.boxes)
        pairs = _match_boxes(res.scene, truth_scene)
        acc.robot_matched += len(pairs)
        for pid, tid in pairs:
            acc.robot_centre_mm.append(
                math.dist(res.scene.box(pid).position, truth_scene.box(tid).position) * 1e3
            )
        acc.robot_false_pointing += int(perceiver.point(frame, res).pointing)
    rig.arm.move_joint(rig.arm.spec().home_q_rad)
    while rig.arm.state().moving:
        clock.advance(0.1)


def default_perceivers(names: Sequence[str]) -> dict[str, Perceiver]:
    """Perceivers for segmenter names (``yolo``, ``geometric``)."""
    from perception.segment import SegmenterConfig, SegmenterKind

    out = {}
    for n in names:
        kind: SegmenterKind = "yolo" if n == "yolo" else "geometric"
        out[n] = Perceiver(PerceptionConfig(segmenter=SegmenterConfig(kind=kind)))
    return out
