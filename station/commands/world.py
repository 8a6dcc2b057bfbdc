"""`shelfmate world`: generate a settled, seeded stack, check it, render it."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from sim.generator import MAX_BOXES


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    w = sub.add_parser("world", help="generate a settled, seeded stack and render it")
    w.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    w.add_argument(
        "--boxes", type=int, default=12, help=f"number of boxes, 1-{MAX_BOXES} (default 12)"
    )
    w.add_argument("--out", default="out/scene.json", help="scene file to write")
    w.add_argument("--png", default=None, help="also write the simulated camera's colour image")
    w.add_argument("--json", action="store_true", help="print one JSON object")
    w.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict[str, Any]:
    result = write_world(
        seed=args.seed,
        n_boxes=args.boxes,
        out=Path(args.out),
        png=Path(args.png) if args.png else None,
    )
    if not args.json:
        print(f"scene: {result['scene']}")
        if result.get("png"):
            print(f"image: {result['png']}")
        print(
            f"{result['boxes']} boxes, seed {result['seed']}, settled and checked "
            f"(no floating, no interpenetration) in {result['seconds']:.2f} s"
        )
    return result


def write_world(*, seed: int, n_boxes: int, out: Path, png: Path | None) -> dict[str, Any]:
    """Write the scene (and the camera's colour image); returns what was written."""
    import cv2

    from core.contacts import check_settled
    from hal.factory import RigConfig, create_rig
    from sim.generator import generate_scene

    t0 = time.perf_counter()
    scene = generate_scene(seed, n_boxes)
    issues = check_settled(scene)
    if issues:  # the generator guarantees this; a failure here is a bug worth a loud error
        raise RuntimeError(f"generated scene failed the settled check: {issues[0]}")
    scene.save(out)
    result: dict[str, Any] = {
        "scene": str(out),
        "png": None,
        "seed": seed,
        "boxes": len(scene.boxes),
    }
    if png is not None:
        with create_rig(RigConfig(), scene=scene) as rig:
            frame = rig.camera.read()
        png.parent.mkdir(parents=True, exist_ok=True)
        if not cv2.imwrite(str(png), cv2.cvtColor(frame.color, cv2.COLOR_RGB2BGR)):
            raise OSError(f"cannot write {png}")
        result["png"] = str(png)
    result["seconds"] = round(time.perf_counter() - t0, 3)
    return result
