"""`shelfmate world`: generate a settled, seeded stack, check it, render it."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import cv2

from hal.factory import RigConfig, create_rig
from sim.check import check_settled
from sim.generator import generate_scene


def write_world(*, seed: int, n_boxes: int, out: Path, png: Path | None) -> dict[str, Any]:
    """Write the scene (and the camera's colour image); returns what was written."""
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
        "seconds": 0.0,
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
