"""Which box the person points at, from the arm's mask and the depth image.

Owns two methods over the same arm point cloud (arm mask back-projected, then
DBSCAN from scikit-learn keeps the largest cluster, dropping segmentation noise):

- ``"fingertip"`` (the paper's): the 2% of arm points nearest the shelf (largest
  y) are the fingertip end; their median is the pointed point; the box whose
  surface is nearest to it is the target; the margin is the second-nearest
  surface's distance minus the nearest's.
- ``"ray"`` (ours): the arm's axis by PCA, moved from the visible surface to the
  arm's centre line by the arm's radius, cast as a ray from the fingertip end;
  the first box face it hits is the target (the nearest box to the ray when it
  hits none); the margin is how close the ray passes to any other box before the
  hit.

"Not pointing" when no arm is seen, too few arm points, or the arm is not
extended toward the shelf (its tip far in front, or its axis not heading into
the shelf). ``ambiguous`` is set when the margin is below the configured one, so
the dialogue can ask.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
from scipy.optimize import least_squares
from sklearn.cluster import DBSCAN

from core.scene import Box, Scene
from perception.errors import ConfigError
from perception.geometry import FloatArray

PointingMethod = Literal["fingertip", "ray"]


@dataclass(frozen=True, kw_only=True)
class PointingConfig:
    """Pointing settings (metres)."""

    method: PointingMethod = "ray"
    min_arm_points: int = 80
    max_points: int = 3000
    dbscan_eps_m: float = 0.02
    dbscan_min_samples: int = 8
    tip_fraction: float = 0.02
    max_tip_gap_m: float = 0.45
    min_axis_y: float = 0.2
    min_arm_length_m: float = 0.08
    ambiguity_margin_m: float = 0.02
    tip_length_m: float = 0.25
    seed: int = 0

    def __post_init__(self) -> None:
        if self.method not in ("fingertip", "ray"):
            raise ConfigError(
                f"PointingConfig.method {self.method!r} is unknown (allowed: fingertip, ray)"
            )
        if not 0 < self.tip_fraction <= 0.5:
            raise ConfigError("PointingConfig.tip_fraction must be within (0, 0.5]")
        if self.min_arm_points < 3 or self.max_points < self.min_arm_points:
            raise ConfigError("PointingConfig needs 3 <= min_arm_points <= max_points")
        if not (self.dbscan_eps_m > 0 and self.ambiguity_margin_m >= 0):
            raise ConfigError("PointingConfig.dbscan_eps_m > 0 and ambiguity_margin_m >= 0")


@dataclass(frozen=True)
class PointingResult:
    """The outcome; ``box_id`` is None when not pointing."""

    pointing: bool
    method: str
    box_id: int | None
    point_m: tuple[float, float, float] | None
    margin_m: float | None
    ambiguous: bool
    runner_up: int | None
    reason: str
    arm_points: int
    #: The ray cast (ray method): origin and unit direction, shelf frame. It can be cast
    #: again on a later look (:func:`cast_ray`), taken with the arm lowered.
    ray_m: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None

    def to_json(self) -> dict[str, Any]:
        return {
            "pointing": self.pointing,
            "method": self.method,
            "box_id": self.box_id,
            "point_m": list(self.point_m) if self.point_m else None,
            "margin_m": self.margin_m,
            "ambiguous": self.ambiguous,
            "runner_up": self.runner_up,
            "reason": self.reason,
            "arm_points": self.arm_points,
            "ray_m": [list(v) for v in self.ray_m] if self.ray_m else None,
        }


def _not(method: str, reason: str, n: int = 0) -> PointingResult:
    return PointingResult(False, method, None, None, None, False, None, reason, n)


def box_surface_distance(p: FloatArray, box: Box) -> FloatArray:
    """Distance (m) from points (N, 3) to a yawed box's surface (positive outside)."""
    th = math.radians(box.yaw_deg)
    c, s = math.cos(th), math.sin(th)
    rel = np.atleast_2d(p) - np.asarray(box.position)[None, :]
    local = np.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1], rel[:, 2]], 1)
    q = np.abs(local) - np.asarray(box.size)[None, :] / 2
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    inside = np.minimum(q.max(axis=1), 0.0)
    return np.asarray(outside + inside, dtype=np.float64)


def ray_box_hit(origin: FloatArray, direction: FloatArray, box: Box) -> float | None:
    """Distance along the ray to its entry into a yawed box (slab test), or None."""
    th = math.radians(box.yaw_deg)
    c, s = math.cos(th), math.sin(th)
    rot = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    o = rot @ (origin - np.asarray(box.position))
    d = rot @ direction
    half = np.asarray(box.size) / 2
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-half - o) / d
        t2 = (half - o) / d
    t1 = np.where(np.isfinite(t1), t1, -np.inf * np.sign(half - o))
    t2 = np.where(np.isfinite(t2), t2, np.inf)
    t_near = float(np.max(np.minimum(t1, t2)))
    t_far = float(np.min(np.maximum(t1, t2)))
    if t_near > t_far or t_far < 0:
        return None
    return max(t_near, 0.0)


def arm_cloud(
    points: FloatArray, mask: npt.NDArray[np.bool_], config: PointingConfig
) -> FloatArray:
    """Arm points (N, 3): the mask's valid points, subsampled, largest DBSCAN cluster."""
    pts = points[mask]
    pts = pts[np.isfinite(pts).all(axis=1)]
    if len(pts) > config.max_points:
        rng = np.random.default_rng(config.seed)
        pts = pts[rng.choice(len(pts), config.max_points, replace=False)]
    if len(pts) < config.min_arm_points:
        return pts
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        labels = (
            DBSCAN(eps=config.dbscan_eps_m, min_samples=config.dbscan_min_samples).fit(pts).labels_
        )
    good = labels >= 0
    if not good.any():
        return pts[:0]
    biggest = np.bincount(labels[good]).argmax()
    return np.asarray(pts[labels == biggest], dtype=np.float64)


def point_target(
    points: FloatArray,
    arm_mask: npt.NDArray[np.bool_] | None,
    *,
    scene: Scene,
    camera_m: FloatArray,
    config: PointingConfig,
    method: PointingMethod | None = None,
) -> PointingResult:
    """The pointed box by ``method`` (default: the configured one)."""
    how: PointingMethod = method or config.method
    if arm_mask is None or not arm_mask.any():
        return _not(how, "no arm in view")
    cloud = arm_cloud(points, arm_mask, config)
    n = len(cloud)
    if n < config.min_arm_points:
        return _not(how, f"too few arm points ({n})", n)
    if not scene.boxes:
        return _not(how, "no boxes on the shelf", n)
    centroid = cloud.mean(axis=0)
    _, _, vt = np.linalg.svd(cloud - centroid, full_matrices=False)
    axis = vt[0] if vt[0][1] >= 0 else -vt[0]
    proj = (cloud - centroid) @ axis
    length = float(proj.max() - proj.min())
    k = max(3, math.ceil(config.tip_fraction * n))
    tip_pts = cloud[np.argsort(cloud[:, 1])[-k:]]
    tip = np.median(tip_pts, axis=0)
    if tip[1] < -config.max_tip_gap_m:
        return _not(how, f"arm not extended: its tip is {-tip[1]:.2f} m in front of the shelf", n)
    if length < config.min_arm_length_m or axis[1] < config.min_axis_y:
        return _not(how, "arm not extended toward the shelf", n)
    if how == "fingertip":
        d = np.array([float(box_surface_distance(tip[None, :], b)[0]) for b in scene.boxes])
        order = np.argsort(d)
        best = scene.boxes[int(order[0])]
        margin = float(d[order[1]] - d[order[0]]) if len(order) > 1 else math.inf
        runner = scene.boxes[int(order[1])].id if len(order) > 1 else None
        point = tip
        ray = None
    else:
        centre, axis = fit_arm_axis(cloud, centroid, axis, camera_m, config.tip_length_m)
        tip_along = float(((cloud - centre) @ axis).max())
        origin = centre + axis * tip_along
        best, margin, runner, point = _cast(origin, axis, scene)
        ray = (_triple(origin), _triple(axis))
    margin_m = None if math.isinf(margin) else round(margin, 4)
    ambiguous = margin_m is not None and margin_m < config.ambiguity_margin_m
    return PointingResult(
        True,
        how,
        best.id,
        (float(point[0]), float(point[1]), float(point[2])),
        margin_m,
        ambiguous,
        runner,
        "pointing",
        n,
        ray,
    )


def _triple(v: FloatArray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


@dataclass(frozen=True)
class RayHit:
    """A ray cast on a scene: the box it meets, the next-closest one, and the margin."""

    box_id: int
    runner_up: int | None
    margin_m: float


def cast_ray(
    ray_m: tuple[tuple[float, float, float], tuple[float, float, float]], scene: Scene
) -> RayHit:
    """Cast a pointing ray on ``scene`` (another look than the one it came from)."""
    if not scene.boxes:
        raise ValueError("no boxes to cast the ray on")
    origin, axis = np.asarray(ray_m[0]), np.asarray(ray_m[1])
    best, margin, runner, _ = _cast(origin, axis, scene)
    return RayHit(best.id, runner, margin)


def ray_distance_m(
    ray_m: tuple[tuple[float, float, float], tuple[float, float, float]],
    box: Box,
    *,
    length_m: float = 2.0,
) -> float:
    """How close (m) the ray passes to ``box``'s surface within ``length_m`` of its origin."""
    origin, axis = np.asarray(ray_m[0]), np.asarray(ray_m[1])
    ts = np.linspace(0.0, length_m, 201)
    samples = origin[None, :] + ts[:, None] * axis[None, :]
    return float(box_surface_distance(samples, box).min())


def fit_arm_axis(
    cloud: FloatArray,
    centroid: FloatArray,
    axis: FloatArray,
    camera_m: FloatArray,
    tip_length_m: float,
) -> tuple[FloatArray, FloatArray]:
    """The arm's centre line: a cylinder fitted to its fingertip end's visible surface.

    The camera sees one side of the arm, so the points' centroid lies a radius in
    front of the axis, and a short piece cut by the image border has a PCA axis
    that follows the cut. A least-squares cylinder (axis point, direction, radius)
    started from PCA fixes both.

    Returns:
        A point on the axis and the unit direction (pointing into the shelf).
    """
    along = (cloud - centroid) @ axis
    pts = cloud[along >= along.max() - tip_length_m]
    if len(pts) < 30:
        pts = cloud
    c0 = pts.mean(axis=0)
    view = c0 - camera_m
    view -= axis * float(view @ axis)
    view /= max(float(np.linalg.norm(view)), 1e-9)
    e1 = view
    e2 = np.cross(axis, e1)
    # The radius from the silhouette's width across (the visible half-cylinder spans
    # two radii sideways); fitting it too lets a short piece take a wide, tilted cylinder.
    across = (pts - c0) @ e2
    r0 = float(np.clip(0.5 * (np.percentile(across, 97) - np.percentile(across, 3)), 0.02, 0.07))
    start = c0 + view * r0

    def model(q: FloatArray) -> tuple[FloatArray, FloatArray]:
        d = axis + q[2] * e1 + q[3] * e2
        return start + q[0] * e1 + q[1] * e2, d / np.linalg.norm(d)

    def residual(q: FloatArray) -> FloatArray:
        c, d = model(q)
        rel = pts - c
        perp = rel - (rel @ d)[:, None] * d[None, :]
        return np.asarray(np.linalg.norm(perp, axis=1) - r0, dtype=np.float64)

    sol = least_squares(
        residual,
        np.zeros(4),
        bounds=([-0.05, -0.05, -0.5, -0.5], [0.05, 0.05, 0.5, 0.5]),
        method="trf",
    )
    c, d = model(sol.x)
    if d @ axis < 0.8:
        return start, axis  # the fit wandered off: keep PCA moved by a typical radius
    return c, d if d[1] >= 0 else -d


def _cast(
    origin: FloatArray, axis: FloatArray, scene: Scene
) -> tuple[Box, float, int | None, FloatArray]:
    hits = [(t, b) for b in scene.boxes if (t := ray_box_hit(origin, axis, b)) is not None]
    ts = np.linspace(0.0, 2.0, 201)
    samples = origin[None, :] + ts[:, None] * axis[None, :]
    if hits:
        t_hit, best = min(hits, key=lambda h: h[0])
        seg = samples[ts <= t_hit + 0.02]
        if len(seg) == 0:
            seg = origin[None, :]
        others = [
            (float(box_surface_distance(seg, b).min()), b.id)
            for b in scene.boxes
            if b.id != best.id
        ]
        point = origin + axis * t_hit
    else:
        dists = [(float(box_surface_distance(samples, b).min()), b) for b in scene.boxes]
        dists.sort(key=lambda x: x[0])
        best = dists[0][1]
        others = [(d - dists[0][0], b.id) for d, b in dists[1:]]
        i = int(np.argmin(box_surface_distance(samples, best)))
        point = samples[i]
    if not others:
        return best, math.inf, None, point
    margin, runner = min(others)
    return best, max(margin, 0.0), runner, point
