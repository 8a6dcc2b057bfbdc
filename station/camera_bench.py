"""The RealSense driver measured against the simulator it was recorded from.

:func:`record_sim` renders a seeded shelf (and the pointing person) with the simulated
camera and records the frames as a D455 would stream them. :func:`bench_camera` does
that for several seeds, plays each recording back through the driver and compares
perception on the played-back frames with perception on the same frames taken
directly: the same boxes (count and ids), how far their centres are apart, and the
driver's time per frame (frameset to Frame: align, convert, turn).
"""

from __future__ import annotations

import statistics
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment

from core.frames import Frame
from core.scene import Scene
from hal.clock import RealClock
from hal.factory import DeviceSpec, RigConfig, create_rig
from hal.realsense.camera import RealSenseCamera, RealSenseCameraConfig
from hal.realsense.record import calibration_path, record_frames
from hal.sim.operator import SimOperator
from perception.perceive import Perceiver
from sim.generator import generate_scene


def sim_frames(seed: int, boxes: int, frames: int, point_at: int | None = None) -> list[Frame]:
    """``frames`` frames of the simulated camera, 0.2 s apart (the person pointing at
    ``point_at`` from the second frame on)."""
    scene = generate_scene(seed, boxes)
    if point_at is not None and point_at not in scene.ids():
        raise ValueError(f"there is no box {point_at} (boxes: {scene.ids()})")
    out = []
    with create_rig(RigConfig(camera=DeviceSpec(settings={"seed": seed})), scene=scene) as rig:
        for i in range(frames):
            if i == 1 and point_at is not None:
                person = rig.operator
                assert isinstance(person, SimOperator)
                person.point_at(point_at)
            out.append(rig.camera.read())
            rig.clock.advance(0.2)  # type: ignore[attr-defined]
    return out


def record_sim(
    path: Path, *, seed: int, boxes: int, frames: int, point_at: int | None = None
) -> dict[str, Any]:
    """Record the simulated shelf of ``seed`` to ``path`` (.db3); what was written."""
    if path.suffix != ".db3":
        raise ValueError(f"{path}: pyrealsense2 2.59 records .db3 files only")
    n = record_frames(path, sim_frames(seed, boxes, frames, point_at))
    return {
        "recording": str(path),
        "calibration": str(calibration_path(path)),
        "frames": n,
        "bytes": path.stat().st_size,
    }


def play(path: Path, calibration: Path | None = None) -> tuple[list[Frame], list[float]]:
    """Every frame of a recording through the driver, and its time per frame (ms)."""
    config = RealSenseCameraConfig(
        file=str(path), calibration=str(calibration or calibration_path(path))
    )
    frames: list[Frame] = []
    from hal.errors import NoFrameError

    with RealSenseCamera(config, RealClock()) as cam:
        while True:
            try:
                frames.append(cam.read())
            except NoFrameError:
                break
        return frames, list(cam.convert_ms)


def _centroid_gaps(a: Scene, b: Scene) -> tuple[list[float], int]:
    """Distances (m) between matched box centres, and how many boxes found no match."""
    pa = np.array([x.position for x in a.boxes]).reshape(-1, 3)
    pb = np.array([x.position for x in b.boxes]).reshape(-1, 3)
    if not len(pa) or not len(pb):
        return [], max(len(pa), len(pb))
    cost = np.linalg.norm(pa[:, None] - pb[None], axis=2)
    rows, cols = linear_sum_assignment(cost)
    return [float(cost[r, c]) for r, c in zip(rows, cols, strict=True)], abs(len(pa) - len(pb))


def bench_camera(
    seeds: Sequence[int], *, boxes: int = 10, frames: int = 3, perceiver: Perceiver | None = None
) -> dict[str, Any]:
    """Perception on played-back frames against the same frames taken directly."""
    perceiver = perceiver or Perceiver()
    rows = []
    convert: list[float] = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in seeds:
            direct = sim_frames(seed, boxes, frames)
            path = Path(tmp) / f"seed{seed}.db3"
            record_frames(path, direct)
            played, ms = play(path)
            convert += ms
            rows.append(_compare(seed, direct, played, perceiver))
    gaps = [g for r in rows for g in r["centroid_gaps_mm"]]
    return {
        "seeds": list(seeds),
        "frames_per_seed": frames,
        "same_boxes": f"{sum(r['same_boxes'] for r in rows)}/{len(rows) * frames}",
        "centroid_gap_mm": {
            "median": round(statistics.median(gaps), 2) if gaps else None,
            "max": round(max(gaps), 2) if gaps else None,
        },
        "driver_ms_per_frame": {
            "median": round(statistics.median(convert), 2) if convert else None,
            "p95": round(float(np.percentile(convert, 95)), 2) if convert else None,
        },
        "runs": rows,
    }


def _compare(
    seed: int, direct: list[Frame], played: list[Frame], perceiver: Perceiver
) -> dict[str, Any]:
    if len(played) != len(direct):
        raise RuntimeError(f"seed {seed}: {len(direct)} frames recorded, {len(played)} played")
    same, gaps, unmatched = 0, [], 0
    prev_a = prev_b = None
    for a, b in zip(direct, played, strict=True):
        sa = perceiver.perceive(a, prev_a).scene
        sb = perceiver.perceive(b, prev_b).scene
        prev_a, prev_b = sa, sb
        same += int(sa.ids() == sb.ids())
        g, u = _centroid_gaps(sa, sb)
        gaps += [round(x * 1e3, 2) for x in g]
        unmatched += u
    return {"seed": seed, "same_boxes": same, "unmatched": unmatched, "centroid_gaps_mm": gaps}
