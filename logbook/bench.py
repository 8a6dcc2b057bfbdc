"""Benchmarks of the logbook (behind ``shelfmate bench recorder`` and ``shelfmate bench kill``).

- :func:`bench_recorder`: per-tick cost of recording, measured side by side in one run:
  ticks alternate in blocks between "off" (tick the tree, build the payloads, write
  nothing) and "on" (the same, plus TickRecorder and the recorder writes: arm state,
  suction, and a colour + depth frame every ``frame_every`` ticks), paced at ``rate_hz``.
- :func:`bench_kill`: starts :mod:`logbook.soak` (ticks at 100 Hz, frames at 15 Hz),
  SIGKILLs it at seeded random moments, and reports per kill the ticks lost (kill time
  minus the last tick in the file), whether the file reads without its footer, and
  whether the repaired copy is a valid indexed MCAP file.
"""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import py_trees
from mcap.reader import make_reader
from tqdm import tqdm

from logbook import topics
from logbook.reader import LogReader
from logbook.recorder import Recorder, RecorderConfig
from logbook.repair import repair
from logbook.review import stats, tick_gaps
from logbook.ticks import TickRecorder

LOSS_TARGET_MS = 250.0
COST_TARGET_P99_MS = 2.0


class _Step(py_trees.behaviour.Behaviour):
    """RUNNING for ``n`` ticks, then SUCCESS; writes its progress to the blackboard."""

    def __init__(self, name: str, n: int) -> None:
        super().__init__(name)
        self.n = n
        self.k = 0
        self.bb = self.attach_blackboard_client(name=name, namespace="bench")
        self.bb.register_key(key=name, access=py_trees.common.Access.WRITE)

    def initialise(self) -> None:
        self.k = 0

    def update(self) -> py_trees.common.Status:
        self.k += 1
        self.bb.set(self.name, {"k": self.k, "of": self.n})
        self.feedback_message = f"{self.k}/{self.n}"
        if self.k >= self.n:
            return py_trees.common.Status.SUCCESS
        return py_trees.common.Status.RUNNING


class _Check(py_trees.behaviour.Behaviour):
    def update(self) -> py_trees.common.Status:
        self.feedback_message = "ok"
        return py_trees.common.Status.SUCCESS


def bench_tree() -> py_trees.trees.BehaviourTree:
    """A 24-node tree shaped like a shift: safety checks in parallel with a mission."""
    safety = py_trees.composites.Sequence(
        "safety",
        memory=False,
        children=[
            _Check(n) for n in ("estop", "arm_fault", "vacuum", "fresh_frame", "person_clear")
        ],
    )
    extract = py_trees.composites.Sequence(
        "extract",
        memory=True,
        children=[
            _Step(n, k)
            for n, k in (
                ("perceive", 3),
                ("plan", 4),
                ("explain", 2),
                ("approach", 8),
                ("grip", 3),
                ("pull", 10),
                ("place", 6),
                ("retreat", 5),
            )
        ],
    )
    assist = py_trees.composites.Sequence(
        "assist",
        memory=True,
        children=[_Step(f"assist_{n}", 4) for n in ("ask", "wait", "confirm")],
    )
    idle = py_trees.behaviours.Running("idle")
    mission = py_trees.composites.Selector(
        "mission", memory=False, children=[extract, assist, idle]
    )
    decorators = [py_trees.decorators.Inverter("never", py_trees.behaviours.Failure("f"))]
    root = py_trees.composites.Parallel(
        "shift",
        policy=py_trees.common.ParallelPolicy.SuccessOnAll(synchronise=False),
        children=[safety, mission, *decorators],
    )
    return py_trees.trees.BehaviourTree(root)


def synthetic_frame(
    height: int = 640, width: int = 480, seed: int = 0
) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.float32]]:
    """A camera-like colour image (boxes on a shelf, sensor noise) and depth in metres."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:height, 0:width]
    color = np.stack([90 + 60 * yy / height, 85 + 40 * xx / width, 80 + 0 * xx], axis=-1)
    depth = np.full((height, width), 1.34, dtype=np.float32)
    for _ in range(14):
        h = rng.integers(height // 10, height // 4 + 1)
        w = rng.integers(width // 8, width // 2 + 1)
        y, x = rng.integers(0, height - h), rng.integers(0, width - w)
        color[y : y + h, x : x + w] = rng.integers(40, 230, size=3)
        depth[y : y + h, x : x + w] = rng.uniform(1.0, 1.3)
    color += rng.normal(0, 4, size=color.shape)
    depth += rng.normal(0, 0.002, size=depth.shape).astype(np.float32)
    depth[rng.random(depth.shape) < 0.01] = np.nan
    return np.clip(color, 0, 255).astype(np.uint8), depth


def _arm_payload(t_s: float, i: int) -> dict[str, Any]:
    q = [0.1 * i % 3.0, -0.5, 1.2, 0.0, 0.3, -0.1]
    return {
        "t_s": t_s,
        "q_rad": q,
        "tcp_m": [0.5, 0.1 + 0.001 * (i % 100), 0.8],
        "moving": i % 7 != 0,
        "motion_id": i // 20,
        "fault": None,
    }


def _suction_payload(t_s: float, i: int) -> dict[str, Any]:
    return {"t_s": t_s, "vacuum_on": i % 40 > 20, "holding": i % 40 > 25, "fault": None}


@contextmanager
def _workdir(out_dir: str | Path | None) -> Iterator[Path]:
    if out_dir is not None:
        p = Path(out_dir)
        p.mkdir(parents=True, exist_ok=True)
        yield p
        return
    with tempfile.TemporaryDirectory(prefix="shelfmate-bench-") as d:
        yield Path(d)


def bench_recorder(
    ticks: int = 200,
    *,
    rate_hz: float = 10.0,
    frame_every: int = 1,
    block: int = 10,
    out_dir: str | Path | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Per-tick wall time with and without recording (``ticks`` of each), side by side."""
    tree = bench_tree()
    color, depth = synthetic_frame()
    durations: dict[str, list[float]] = {"off": [], "on": []}
    with _workdir(out_dir) as d:
        rec = Recorder(RecorderConfig(path=d, stem="bench-recorder", overwrite=True))
        t_sim = 0.0
        tick_rec = TickRecorder(rec, clock=lambda: t_sim)
        period = 1.0 / rate_hz if rate_hz > 0 else 0.0
        next_slot = time.perf_counter()
        total = 2 * ticks
        for i in tqdm(range(total), desc="bench recorder", disable=not progress or None):
            on = (i // block) % 2 == 1
            t_sim = i * (period or 0.1)
            frame = i % frame_every == 0
            t0 = time.perf_counter()
            if on:
                tree.tick(pre_tick_handler=tick_rec.pre_tick, post_tick_handler=tick_rec)
            else:
                tree.tick()
            arm, suction = _arm_payload(t_sim, i), _suction_payload(t_sim, i)
            if on:
                rec.write(topics.ARM_STATE, arm, t_sim)
                rec.write(topics.SUCTION, suction, t_sim)
                if frame:
                    rec.write_image(topics.CAMERA_COLOR, color, t_sim)
                    rec.write_image(topics.CAMERA_DEPTH, depth, t_sim)
            durations["on" if on else "off"].append((time.perf_counter() - t0) * 1e3)
            if period:
                next_slot += period
                delay = next_slot - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
                else:
                    next_slot = time.perf_counter()
        rec.close()
        recorder_stats = rec.stats().to_json()
        reader = LogReader(rec.stem_path, topics=[topics.TICK])
        numbers = [int(m.payload["tick"]) for m in reader]
        info = reader.info
    off, on = stats(durations["off"]), stats(durations["on"])
    added_p99 = round(on["p99"] - off["p99"], 3)
    return {
        "ticks_each": ticks,
        "rate_hz": rate_hz,
        "frame_every": frame_every,
        "nodes": sum(1 for _ in tree.root.iterate()),
        "off_ms": off,
        "on_ms": on,
        "added_p50_ms": round(on["p50"] - off["p50"], 3),
        "added_p99_ms": added_p99,
        "target_added_p99_ms": COST_TARGET_P99_MS,
        "meets_target": added_p99 <= COST_TARGET_P99_MS,
        "ticks_in_log": len(numbers),
        "tick_gaps": tick_gaps(numbers),
        "log_complete": info.complete,
        "log_bytes": sum(s.size_bytes for s in info.segments),
        "recorder": recorder_stats,
    }


def _wait_ready(proc: subprocess.Popen[bytes], timeout_s: float) -> None:
    """Wait for the soak process to print ``ready`` (polling with a deadline)."""
    assert proc.stdout is not None
    fd = proc.stdout.fileno()
    deadline = time.monotonic() + timeout_s
    buf = b""
    while time.monotonic() < deadline:
        readable, _, _ = select.select([fd], [], [], 0.05)
        if readable:
            chunk = os.read(fd, 4096)
            buf += chunk
            if b"ready" in buf:
                return
            if not chunk and proc.poll() is not None:
                break
        elif proc.poll() is not None:
            break
    if proc.poll() is not None:
        raise RuntimeError(f"the recording process exited early ({proc.returncode})")
    raise TimeoutError(f"the recording process was not ready within {timeout_s} s")


def soak_command(directory: Path, *, rate_hz: float = 100.0, frame_hz: float = 15.0) -> list[str]:
    return [
        sys.executable,
        "-m",
        "logbook.soak",
        "--dir",
        str(directory),
        "--rate-hz",
        str(rate_hz),
        "--frame-hz",
        str(frame_hz),
        "--max-s",
        "120",
    ]


def kill_once(
    directory: Path, after_s: float, *, rate_hz: float = 100.0, frame_hz: float = 15.0
) -> dict[str, Any]:
    """Start a soak recorder, SIGKILL it ``after_s`` after it is ready, check the file."""
    proc = subprocess.Popen(
        soak_command(directory, rate_hz=rate_hz, frame_hz=frame_hz),
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
    )
    try:
        _wait_ready(proc, 60.0)
        time.sleep(after_s)  # a benchmark waits for a random moment on purpose
        killed_at = time.time()
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
    return check_killed_log(directory, killed_at)


def check_killed_log(directory: Path, killed_at: float) -> dict[str, Any]:
    """Read the log a killed soak process left in ``directory``; repair it and verify."""
    row: dict[str, Any] = {"readable": False, "repairable": False}
    reader = LogReader(directory, topics=[topics.TICK])
    ticks = [(int(m.payload["tick"]), m.t_s) for m in reader]
    info = reader.info
    row["readable"] = bool(ticks)
    row["truncated"] = info.truncated
    row["ticks"] = len(ticks)
    row["gaps"] = tick_gaps([n for n, _ in ticks])
    last = max((t for _, t in ticks), default=None)
    row["lost_ms"] = round((killed_at - last) * 1e3, 1) if last is not None else None
    fixed = directory / "repaired.mcap.out"
    result = repair(info.paths, fixed, overwrite=True)
    with fixed.open("rb") as f:
        r = make_reader(f)
        summary = r.get_summary()
        count = sum(1 for _ in r.iter_messages())
    row["kept"] = result.kept
    row["repairable"] = (
        summary is not None
        and summary.statistics is not None
        and summary.statistics.message_count == count == result.kept
        and bool(summary.chunk_indexes)
    )
    return row


def bench_kill(
    kills: int = 20,
    *,
    seed: int = 0,
    min_s: float = 0.3,
    max_s: float = 2.0,
    rate_hz: float = 100.0,
    frame_hz: float = 15.0,
    out_dir: str | Path | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """SIGKILL a recording process ``kills`` times at seeded random moments."""
    rng = np.random.default_rng(seed)
    rows = []
    with _workdir(out_dir) as d:
        for i in tqdm(range(kills), desc="bench kill", disable=not progress or None):
            after = float(rng.uniform(min_s, max_s))
            kd = d / f"kill-{i:03d}"
            kd.mkdir(parents=True, exist_ok=True)
            row = {
                "kill": i,
                "after_s": round(after, 3),
                **kill_once(kd, after, rate_hz=rate_hz, frame_hz=frame_hz),
            }
            rows.append(row)
    lost = [float(r["lost_ms"]) for r in rows if r["lost_ms"] is not None]
    return {
        "kills": kills,
        "seed": seed,
        "rate_hz": rate_hz,
        "frame_hz": frame_hz,
        "lost_ms": stats(lost),
        "target_lost_ms": LOSS_TARGET_MS,
        "meets_target": bool(lost) and max(lost) <= LOSS_TARGET_MS and len(lost) == kills,
        "all_readable": all(r["readable"] for r in rows),
        "all_repairable": all(r["repairable"] for r in rows),
        "no_tick_gaps": all(not r["gaps"] for r in rows),
        "runs": rows,
    }
