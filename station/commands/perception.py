"""`shelfmate perceive`, `shelfmate train-segmenter` and `shelfmate eval perception`."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from station.commands import SubParsers, group


def register(sub: SubParsers) -> None:
    t = sub.add_parser("train-segmenter", help="render a randomised dataset and train YOLO11n-seg")
    t.add_argument("--images", type=int, default=400, help="rendered images (default 400)")
    t.add_argument("--epochs", type=int, default=25, help="training epochs (default 25)")
    t.add_argument("--imgsz", type=int, default=320, help="training image size (default 320)")
    t.add_argument("--batch", type=int, default=16)
    t.add_argument("--workers", type=int, default=2)
    t.add_argument("--init-weights", default=None, help="second stage: start from these weights")
    t.add_argument("--lr0", type=float, default=0.01, help="initial learning rate")
    t.add_argument("--warmup-epochs", type=float, default=3.0)
    t.add_argument("--run-name", default="seg", help="ultralytics run name under the work dir")
    t.add_argument("--work-dir", default="out/train-segmenter", help="dataset and runs go here")
    t.add_argument("--out", default=None, help="weights file (default: the package's weights)")
    t.add_argument("--json", action="store_true", help="print one JSON object")
    t.set_defaults(func=run_train)

    p = sub.add_parser(
        "perceive", help="perceive a simulated frame (or a recording) and print the scene"
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--seed", type=int, help="seed of the simulated shelf")
    src.add_argument(
        "--file", help="a RealSense recording (.db3/.bag), played through the camera driver"
    )
    p.add_argument("--calibration", help="with --file: its calibration (default: beside it)")
    p.add_argument("--boxes", type=int, default=12, help="boxes on the simulated shelf")
    p.add_argument("--point-at", type=int, default=None, help="the person points at this box")
    p.add_argument(
        "--segmenter", choices=("auto", "yolo", "geometric"), default="auto", help="segmenter"
    )
    p.add_argument("--method", choices=("fingertip", "ray"), default="ray", help="pointing method")
    p.add_argument("--png", default=None, help="draw masks, ids and the pointed point here")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_perceive)

    targets = group(sub, "eval", "measure a component (grounding, speech, perception ...)")
    e = targets.add_parser(
        "perception", help="segmentation, features and pointing on held-out worlds"
    )
    e.add_argument("--worlds", type=int, default=50, help="seeded worlds 0..N-1 (default 50)")
    e.add_argument("--first-seed", type=int, default=0)
    e.add_argument("--trials", type=int, default=3, help="pointing trials per world")
    e.add_argument(
        "--segmenters", default="yolo,geometric", help="comma-separated (default yolo,geometric)"
    )
    e.add_argument("--json", action="store_true", help="print one JSON object")
    e.set_defaults(func=run_eval)


def run_train(args: argparse.Namespace) -> dict[str, Any]:
    from perception.dataset import DatasetConfig
    from perception.segment import DEFAULT_WEIGHTS
    from perception.training import TrainConfig, train_segmenter

    data = DatasetConfig(images=args.images)
    train = TrainConfig(
        epochs=args.epochs,
        imgsz=args.imgsz,
        batch=args.batch,
        workers=args.workers,
        lr0=args.lr0,
        warmup_epochs=args.warmup_epochs,
        init_weights=Path(args.init_weights) if args.init_weights else None,
        run_name=args.run_name,
    )
    out = Path(args.out) if args.out else DEFAULT_WEIGHTS
    bar = _Bar(args.images, "rendering") if sys.stderr.isatty() else None
    try:
        meta = train_segmenter(
            Path(args.work_dir), out, data, train, bar.update_to if bar else None
        )
    finally:
        if bar:
            bar.close()
    if not args.json:
        print(f"weights: {out} ({meta['size_bytes'] / 1e6:.1f} MB)")
        print(f"validation: {meta['val_metrics']}")
    return meta


def run_perceive(args: argparse.Namespace) -> dict[str, Any]:
    from hal.factory import RigConfig, create_rig
    from hal.sim.operator import SimOperator
    from perception.perceive import Perceiver, PerceptionConfig
    from perception.pointing import PointingConfig
    from perception.segment import SegmenterConfig
    from sim.generator import generate_scene

    cfg = PerceptionConfig(
        segmenter=SegmenterConfig(kind=args.segmenter),
        pointing=PointingConfig(method=args.method),
    )
    perceiver = Perceiver(cfg)
    if args.file:
        frame, result = _perceive_recording(perceiver, Path(args.file), args.calibration)
        pointing = perceiver.point(frame, result)
        return _report(args, frame, result, pointing, 0.0)
    scene = generate_scene(args.seed, args.boxes)
    with create_rig(RigConfig(), scene=scene) as rig:
        previous = None
        if args.point_at is not None:
            if args.point_at not in scene.ids():
                raise ValueError(f"there is no box {args.point_at} (boxes: {scene.ids()})")
            # As the cell does: a look at the shelf first, then at the person pointing,
            # so that boxes the arm hides are kept from the first look.
            previous = perceiver.perceive(rig.camera.read()).scene
            person = rig.operator
            assert isinstance(person, SimOperator)  # the simulated person points
            person.point_at(args.point_at)
        frame = rig.camera.read()
        result = perceiver.perceive(frame, previous)
        t0 = time.perf_counter()
        pointing = perceiver.point(frame, result)
        point_ms = (time.perf_counter() - t0) * 1e3
    return _report(args, frame, result, pointing, point_ms)


def _perceive_recording(perceiver: Any, path: Path, calibration: str | None) -> tuple[Any, Any]:
    """Every frame of a recording through the RealSense driver, perceived in order as the
    cell does (ids kept from look to look); the last frame and its perception."""
    from station.camera_bench import play

    frames, _ = play(path, Path(calibration) if calibration else None)
    result = None
    for frame in frames:
        result = perceiver.perceive(frame, result.scene if result is not None else None)
    if result is None:
        raise ValueError(f"{path}: the recording holds no frame")
    return frames[-1], result


def _report(
    args: argparse.Namespace, frame: Any, result: Any, pointing: Any, point_ms: float
) -> dict[str, Any]:
    out: dict[str, Any] = result.to_json()
    out["pointing"] = pointing.to_json()
    out["timings_ms"]["pointing"] = round(point_ms, 1)
    if args.png:
        from perception.draw import draw_perception

        draw_perception(frame, result, pointing, Path(args.png))
        out["png"] = args.png
    if not args.json:
        print(f"segmenter: {result.segmenter}, {len(result.scene.boxes)} boxes")
        for b in result.scene.boxes:
            print(
                f"  box {b.id:2d}: {b.color:6s} size {tuple(round(v, 3) for v in b.size)} m "
                f"at {tuple(round(v, 3) for v in b.position)} yaw {b.yaw_deg:.1f} deg"
                f"{' label' if b.label else ''}"
            )
        for c in out["corrections"]:
            print(f"  corrected: {c}")
        for i in out["issues"]:
            print(f"  still: {i}")
        if pointing.pointing:
            amb = f" (ambiguous with box {pointing.runner_up})" if pointing.ambiguous else ""
            print(f"pointing ({pointing.method}): box {pointing.box_id}{amb}")
        else:
            print(f"not pointing: {pointing.reason}")
        print(f"timings (ms): {out['timings_ms']}")
    return out


def run_eval(args: argparse.Namespace) -> dict[str, Any]:
    from perception.evaluate import default_perceivers, evaluate

    names = [n.strip() for n in args.segmenters.split(",") if n.strip()]
    bad = [n for n in names if n not in ("yolo", "geometric")]
    if bad or not names:
        raise ValueError(f"unknown segmenters {bad} (allowed: yolo, geometric)")
    perceivers = default_perceivers(names)
    bar = _Bar(args.worlds, "eval perception")
    try:
        result = evaluate(
            perceivers,
            args.worlds,
            first_seed=args.first_seed,
            pointing_trials=args.trials,
            progress=bar.update_to,
        )
    finally:
        bar.close()
    if not args.json:
        for name, r in result["segmenters"].items():
            print(f"{name}:")
            for key, value in r.items():
                print(f"  {key}: {value}")
    return result


class _Bar:
    def __init__(self, total: int, desc: str) -> None:
        from tqdm import tqdm  # type: ignore[import-untyped, unused-ignore]

        self._bar = tqdm(total=total, desc=desc, file=sys.stderr, leave=False)

    def update_to(self, n: int, total: int | None = None) -> None:
        self._bar.update(n - self._bar.n)

    def close(self) -> None:
        self._bar.close()
