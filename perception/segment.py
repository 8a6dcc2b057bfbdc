"""Segmenters: one RGB-D frame -> instance masks of boxes and of the person's arm.

Owns the :class:`Segmenter` interface and its two implementations:

- :class:`YoloSegmenter` — YOLO11n-seg (ultralytics, imported lazily) trained on
  rendered data, weights loaded from the package (``perception/weights``), never
  from the network; a missing or corrupt file raises a :class:`WeightsError`.
- :class:`GeometricSegmenter` — depth alone, no model: shelf-frame points,
  front-face pixels cut by depth steps, connected components; the arm is the
  largest blob well in front of the shelf.

:func:`make_segmenter` picks one from :class:`SegmenterConfig` (``"auto"`` falls
back to the geometric one when the weights are missing).
"""

from __future__ import annotations

import pickle
import warnings
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Protocol

import cv2
import numpy as np
import numpy.typing as npt
from scipy import ndimage

from core.frames import Frame
from core.scene import Shelf
from perception.errors import ConfigError, WeightsCorruptError, WeightsMissingError
from perception.geometry import check_frame, shelf_points

#: The committed weights (see docs/models.md).
DEFAULT_WEIGHTS = Path(__file__).parent / "weights" / "yolo11n_seg_shelf.pt"
CLASSES: tuple[str, ...] = ("box", "arm")
SegmenterKind = Literal["auto", "yolo", "geometric"]


@dataclass(frozen=True)
class Detection:
    """One instance: a full-resolution boolean mask, its class (box or arm) and a score."""

    mask: npt.NDArray[np.bool_]
    cls: str
    score: float

    @property
    def area_px(self) -> int:
        return int(self.mask.sum())


class Segmenter(Protocol):
    """Anything that turns a frame into instance masks."""

    name: str

    def segment(self, frame: Frame) -> list[Detection]:
        """Instance masks of the frame's boxes and arm (class ``box`` or ``arm``)."""
        ...


@dataclass(frozen=True, kw_only=True)
class YoloConfig:
    """YOLO segmenter settings: weights file, inference size and thresholds."""

    weights: Path = DEFAULT_WEIGHTS
    imgsz: int = 320  # as trained; 416 gives finer masks but ~25 ms more (docs/perception.md)
    conf: float = 0.25  # mask AP sees these; the scene keeps those >= min_score
    iou: float = 0.6
    threads: int = 2

    def __post_init__(self) -> None:
        if self.imgsz < 32 or self.imgsz % 32:
            raise ConfigError(f"YoloConfig.imgsz must be a multiple of 32, got {self.imgsz}")
        if not (0 < self.conf < 1 and 0 < self.iou < 1):
            raise ConfigError("YoloConfig.conf and iou must be within (0, 1)")
        if self.threads < 1:
            raise ConfigError(f"YoloConfig.threads must be >= 1, got {self.threads}")


@dataclass(frozen=True, kw_only=True)
class GeometricConfig:
    """Geometric segmenter settings (metres, pixels)."""

    step_m: float = 0.0035
    min_area_px: int = 150
    fill_px: int = 3
    arm_min_area_px: int = 120
    arm_front_y_m: float = -0.05
    gap_m: float = 0.02
    split_step_m: float = 0.002
    split_min_rows: int = 12
    color_edges: bool = True

    def __post_init__(self) -> None:
        if not self.step_m > 0:
            raise ConfigError(f"GeometricConfig.step_m must be > 0, got {self.step_m}")
        if self.min_area_px < 1 or self.arm_min_area_px < 1 or self.fill_px < 0:
            raise ConfigError("GeometricConfig areas must be >= 1 and fill_px >= 0")
        if not self.arm_front_y_m < 0:
            raise ConfigError("GeometricConfig.arm_front_y_m must be < 0 (in front of the shelf)")


@dataclass(frozen=True, kw_only=True)
class SegmenterConfig:
    """Which segmenter (``auto``: YOLO, or geometric when its weights are missing)."""

    kind: SegmenterKind = "auto"
    yolo: YoloConfig = field(default_factory=YoloConfig)
    geometric: GeometricConfig = field(default_factory=GeometricConfig)

    def __post_init__(self) -> None:
        if self.kind not in ("auto", "yolo", "geometric"):
            raise ConfigError(
                f"SegmenterConfig.kind {self.kind!r} is unknown (allowed: auto, yolo, geometric)"
            )


# --- YOLO ---------------------------------------------------------------------


def load_yolo(path: Path) -> Any:
    """Load a YOLO segmentation checkpoint offline; raises a WeightsError on any problem."""
    path = Path(path)
    if not path.is_file():
        raise WeightsMissingError(
            f"segmenter weights not found: {path} (run `shelfmate train-segmenter`, "
            "or use the geometric segmenter)"
        )
    if not zipfile.is_zipfile(path):
        raise WeightsCorruptError(f"segmenter weights {path} are not a PyTorch checkpoint")
    from perception.training import offline_ultralytics

    ul = offline_ultralytics()
    try:
        model = ul.YOLO(str(path.resolve()), task="segment")
    except (
        RuntimeError,
        ValueError,
        TypeError,
        KeyError,
        AttributeError,
        EOFError,
        OSError,
        pickle.UnpicklingError,
        zipfile.BadZipFile,
    ) as e:
        raise WeightsCorruptError(f"segmenter weights {path} cannot be loaded: {e}") from e
    names = dict(getattr(model, "names", {}) or {})
    if [names.get(i) for i in range(len(CLASSES))] != list(CLASSES):
        raise WeightsCorruptError(
            f"segmenter weights {path} have classes {names}, expected {list(CLASSES)}"
        )
    return model


class YoloSegmenter:
    """YOLO11n-seg on the colour image (class 0 box, class 1 arm)."""

    name = "yolo"

    def __init__(self, config: YoloConfig | None = None) -> None:
        self.config = config or YoloConfig()
        import torch

        torch.set_num_threads(self.config.threads)
        self._model = load_yolo(self.config.weights)
        # The first call builds the graph and takes seconds: do it now, not on a live frame.
        self._predict(np.zeros((640, 480, 3), dtype=np.uint8))

    def _predict(self, bgr: npt.NDArray[np.uint8]) -> Any:
        c = self.config
        return self._model.predict(
            bgr,
            imgsz=c.imgsz,
            conf=c.conf,
            iou=c.iou,
            retina_masks=True,
            verbose=False,
            device="cpu",
            max_det=120,
        )[0]

    def segment(self, frame: Frame) -> list[Detection]:
        check_frame(frame)
        result = self._predict(np.ascontiguousarray(frame.color[:, :, ::-1]))
        if result.masks is None:
            return []
        masks = result.masks.data.cpu().numpy() > 0.5
        classes = result.boxes.cls.cpu().numpy().astype(int)
        scores = result.boxes.conf.cpu().numpy()
        h, w = frame.depth_m.shape
        out = []
        for raw, k, s in zip(masks, classes, scores, strict=True):
            m = raw
            if m.shape != (h, w):
                m = cv2.resize(m.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST) > 0
            if m.any():
                out.append(Detection(mask=m, cls=CLASSES[int(k)], score=float(s)))
        return out


# --- geometric ----------------------------------------------------------------


class GeometricSegmenter:
    """Boxes from depth alone: front-face pixels inside the shelf, cut at depth steps."""

    name = "geometric"

    def __init__(self, config: GeometricConfig | None = None, shelf: Shelf | None = None) -> None:
        self.config = config or GeometricConfig()
        self.shelf = shelf or Shelf()

    def segment(self, frame: Frame) -> list[Detection]:
        check_frame(frame)
        c, s = self.config, self.shelf
        depth = np.nan_to_num(frame.depth_m.astype(np.float32), nan=0.0)
        smooth = cv2.medianBlur(depth, 5)
        smooth = np.where(depth > 0, smooth, 0.0).astype(np.float32)
        # Points from the smoothed depth (noise 2-3 mm per pixel, ~1 mm after the median).
        P = shelf_points(
            Frame(
                color=frame.color,
                depth_m=np.where(smooth > 0, smooth, np.nan).astype(np.float32),
                intrinsics=frame.intrinsics,
                T_shelf_cam=frame.T_shelf_cam,
                t_s=frame.t_s,
                seq=frame.seq,
            )
        )
        x, y, z = P[..., 0], P[..., 1], P[..., 2]
        valid = np.isfinite(y)
        with np.errstate(invalid="ignore"):
            inside = (
                valid
                & (x > 0.002)
                & (x < s.width - 0.002)
                & (z > 0.004)
                & (z < s.height - 0.002)
                & (y > -0.04)
                & (y < s.depth + 0.03)
            )
            for b in s.boards[1:]:
                inside &= ~((z > b - 0.022) & (z < b + 0.004))
        edge = self._edges(frame, y, valid)
        core = inside & ~edge
        n, labels_cv, stats, _ = cv2.connectedComponentsWithStats(
            core.astype(np.uint8), connectivity=4
        )
        labels = np.asarray(labels_cv, dtype=np.int32)
        keep = np.zeros(n, dtype=bool)
        keep[1:] = stats[1:, cv2.CC_STAT_AREA] >= c.min_area_px
        labels = np.where(keep[labels], labels, 0)
        if c.fill_px > 0 and keep.any():
            dist, (iy, ix) = ndimage.distance_transform_edt(labels == 0, return_indices=True)
            fill = inside & (labels == 0) & (dist <= c.fill_px)
            labels = np.where(fill, labels[iy, ix], labels)
        out: list[Detection] = []
        taken = np.zeros_like(inside)
        order = sorted(np.flatnonzero(keep), key=lambda i: -int(stats[i, cv2.CC_STAT_AREA]))
        for i in order:
            bx, by, bw, bh = (int(v) for v in stats[i, :4])
            sl = (slice(max(0, by - 1), by + bh + 1), slice(max(0, bx - 1), bx + bw + 1))
            # Labels and prints make components inside a face: fill holes, drop what is inside.
            crop = ndimage.binary_fill_holes(labels[sl] == i)
            if (crop & taken[sl]).sum() > 0.8 * crop.sum():
                continue
            crop &= ~taken[sl]
            taken[sl] |= crop
            for part in self._split_rows(crop, x[sl], y[sl], core[sl]):
                m = np.zeros_like(inside)
                m[sl] = part
                ys = y[m & core]
                spread = float(np.mean(np.abs(ys - np.median(ys)) < 0.005)) if ys.size else 0.0
                score = 0.5 * spread + 0.5 * min(1.0, float(part.sum()) / 3000.0)
                out.append(Detection(mask=m, cls="box", score=score))
        arm = self._arm(x, y, z, valid)
        if arm is not None:
            out.append(arm)
        return out

    def _edges(
        self, frame: Frame, y: npt.NDArray[np.float64], valid: npt.NDArray[np.bool_]
    ) -> npt.NDArray[np.bool_]:
        """Pixels at a depth step (smoothed), a gap (raw depth) or a colour edge."""
        c = self.config
        yy = np.where(valid, y, 1e3)
        edge = np.zeros(y.shape, dtype=bool)
        dh = np.abs(np.diff(yy, axis=1)) > c.step_m
        dv = np.abs(np.diff(yy, axis=0)) > c.step_m
        # Gaps between boxes are 2-3 px wide: the median filter closes them, raw depth not.
        raw = np.where(np.isfinite(frame.depth_m), frame.depth_m, 1e3)
        dh |= np.abs(np.diff(raw, axis=1)) > c.gap_m
        dv |= np.abs(np.diff(raw, axis=0)) > c.gap_m
        edge[:, 1:] |= dh
        edge[:, :-1] |= dh
        edge[1:, :] |= dv
        edge[:-1, :] |= dv
        if c.color_edges:
            gray = cv2.cvtColor(frame.color, cv2.COLOR_RGB2GRAY)
            edge |= cv2.Canny(gray, 12, 30) > 0
        return edge

    def _split_rows(
        self,
        m: npt.NDArray[np.bool_],
        x: npt.NDArray[np.float64],
        y: npt.NDArray[np.float64],
        core: npt.NDArray[np.bool_],
    ) -> list[npt.NDArray[np.bool_]]:
        """Cut a face where its depth steps between rows (stacked boxes of one colour).

        Fronts of stacked boxes differ by a few mm, below the per-pixel step threshold
        but clear in the row medians of the depth residual to the face's plane.
        """
        c = self.config
        sel = m & core & np.isfinite(y)
        if sel.sum() < 2 * c.min_area_px:
            return [m]
        A = np.stack([x[sel], np.ones(int(sel.sum()))], axis=1)
        sol, *_ = np.linalg.lstsq(A, y[sel], rcond=None)
        with np.errstate(invalid="ignore"):
            resid = np.where(sel, y - (sol[0] * x + sol[1]), np.nan)
        rows = np.flatnonzero(sel.sum(axis=1) >= 8)
        if rows.size < 2 * c.split_min_rows:
            return [m]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            prof = np.nanmedian(resid[rows], axis=1)
        k = c.split_min_rows
        cs = np.concatenate([[0.0], np.cumsum(prof)])
        j = np.arange(k, rows.size - k + 1)
        steps = np.abs((cs[j + k] - cs[j]) - (cs[j] - cs[j - k])) / k
        if steps.size == 0 or float(steps.max()) < c.split_step_m:
            return [m]
        cut = int(rows[int(j[int(np.argmax(steps))])])
        top, bottom = m.copy(), m.copy()
        top[cut:] = False
        bottom[:cut] = False
        return [
            *self._split_rows(top, x, y, core),
            *self._split_rows(bottom, x, y, core),
        ]

    def detect_arm(
        self, frame: Frame, points: npt.NDArray[np.float64] | None = None
    ) -> Detection | None:
        """The arm from depth alone: the largest blob well in front of the shelf, or None."""
        P = shelf_points(frame) if points is None else points
        return self._arm(P[..., 0], P[..., 1], P[..., 2], np.isfinite(P[..., 1]))

    def _arm(
        self,
        x: npt.NDArray[np.float64],
        y: npt.NDArray[np.float64],
        z: npt.NDArray[np.float64],
        valid: npt.NDArray[np.bool_],
    ) -> Detection | None:
        c, s = self.config, self.shelf
        with np.errstate(invalid="ignore"):
            front = (
                valid
                & (y < c.arm_front_y_m)
                & (y > -1.0)
                & (z > 0.0)
                & (z < s.height + 0.5)
                & (x > -0.8)
                & (x < s.width + 0.8)
            )
        n, labels, stats, _ = cv2.connectedComponentsWithStats(
            front.astype(np.uint8), connectivity=8
        )
        if n <= 1:
            return None
        i = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        if stats[i, cv2.CC_STAT_AREA] < c.arm_min_area_px:
            return None
        return Detection(mask=labels == i, cls="arm", score=0.9)


def make_segmenter(config: SegmenterConfig, shelf: Shelf | None = None) -> Segmenter:
    """The configured segmenter; ``auto`` falls back to geometric when weights are missing."""
    if config.kind == "geometric":
        return GeometricSegmenter(config.geometric, shelf)
    if config.kind == "yolo":
        return YoloSegmenter(config.yolo)
    try:
        return YoloSegmenter(config.yolo)
    except WeightsMissingError:
        return GeometricSegmenter(config.geometric, shelf)
