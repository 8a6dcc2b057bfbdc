"""Training of the YOLO11n-seg segmenter on rendered data, on the CPU, offline.

Owns the recipe: render the dataset (:mod:`perception.dataset`), train from the
model yaml (no pretrained weights exist here), copy the best weights and a JSON
metadata file (data, seeds, epochs, validation metrics) next to each other.
Ultralytics is imported here, lazily, with downloads disabled: ``YOLO_OFFLINE``,
``amp=False`` (its AMP check downloads yolo11n.pt), ``plots=False`` and no font
check (its dataset check downloads Arial.ttf).
"""

from __future__ import annotations

import json
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from perception.dataset import DatasetConfig, write_dataset
from perception.errors import TrainingError


@dataclass(frozen=True, kw_only=True)
class TrainConfig:
    """Training recipe; the defaults are the committed model's."""

    epochs: int = 25
    imgsz: int = 320
    batch: int = 16
    workers: int = 2
    seed: int = 0
    patience: int = 100
    close_mosaic: int = 5
    lr0: float = 0.01
    warmup_epochs: float = 3.0
    #: Start from these weights (a second stage) instead of the model yaml.
    init_weights: Path | None = None
    run_name: str = "seg"

    def __post_init__(self) -> None:
        if self.epochs < 1:
            raise ValueError(f"TrainConfig.epochs must be >= 1, got {self.epochs}")
        if self.imgsz < 32 or self.imgsz % 32:
            raise ValueError(f"TrainConfig.imgsz must be a multiple of 32 >= 32, got {self.imgsz}")
        if self.batch < 1 or self.workers < 0:
            raise ValueError("TrainConfig.batch must be >= 1 and workers >= 0")
        if not (self.lr0 > 0 and self.warmup_epochs >= 0):
            raise ValueError("TrainConfig.lr0 must be > 0 and warmup_epochs >= 0")
        if self.init_weights is not None and not Path(self.init_weights).is_file():
            raise ValueError(f"TrainConfig.init_weights {self.init_weights} does not exist")


def offline_ultralytics() -> Any:
    """Import ultralytics with every network path closed; returns the module."""
    os.environ.setdefault("YOLO_OFFLINE", "1")
    os.environ.setdefault("YOLO_VERBOSE", "False")
    import ultralytics
    import ultralytics.data.utils as data_utils

    # check_det_dataset ends with check_font("Arial.ttf"), which downloads the font for
    # plots; we never plot, and nothing may be downloaded.
    data_utils.check_font = lambda *a, **k: None  # type: ignore[attr-defined]
    return ultralytics


def train_segmenter(
    work_dir: Path,
    weights_out: Path,
    data: DatasetConfig,
    train: TrainConfig,
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, Any]:
    """Render the dataset, train YOLO11n-seg, write ``weights_out`` and its ``.json``.

    Returns:
        The metadata written next to the weights.
    """
    t0 = time.monotonic()
    yaml_path = work_dir / "data" / "data.yaml"
    if not yaml_path.exists():
        yaml_path = write_dataset(work_dir / "data", data, progress)
    t_data = time.monotonic() - t0
    ul = offline_ultralytics()
    init = train.init_weights
    model = ul.YOLO(str(Path(init).resolve()) if init else "yolo11n-seg.yaml")
    results = model.train(
        data=str(yaml_path),
        epochs=train.epochs,
        imgsz=train.imgsz,
        batch=train.batch,
        workers=train.workers,
        device="cpu",
        amp=False,
        plots=False,
        pretrained=init is not None,
        lr0=train.lr0,
        warmup_epochs=train.warmup_epochs,
        seed=train.seed,
        deterministic=True,
        patience=train.patience,
        close_mosaic=train.close_mosaic,
        project=str((work_dir / "runs").resolve()),
        name=train.run_name,
        exist_ok=True,
        verbose=False,
    )
    best = work_dir / "runs" / train.run_name / "weights" / "best.pt"
    if not best.exists():
        raise TrainingError(f"training finished without {best}")
    weights_out.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(best, weights_out)
    metrics = {k: float(v) for k, v in getattr(results, "results_dict", {}).items()}
    meta: dict[str, Any] = {
        "model": "yolo11n-seg (from yolo11n-seg.yaml, no pretrained weights)",
        "init_weights": str(init) if init else None,
        "classes": ["box", "arm"],
        "dataset": asdict(data),
        "train": {k: str(v) if isinstance(v, Path) else v for k, v in asdict(train).items()},
        "val_metrics": metrics,
        "render_s": round(t_data, 1),
        "total_s": round(time.monotonic() - t0, 1),
        "size_bytes": weights_out.stat().st_size,
    }
    weights_out.with_suffix(".json").write_text(json.dumps(meta, indent=2) + "\n")
    return meta
