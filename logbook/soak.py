"""A recording process to kill: ticks a tree at ~100 Hz into a Recorder until killed.

Used by ``shelfmate bench kill`` and the crash tests::

    python -m logbook.soak --dir DIR [--rate-hz 100] [--frame-hz 15] [--max-s 60]

Each tick's ``t_s`` is the wall clock (Unix seconds), so whoever kills the process can
compare the last tick in the file with the moment of the kill. It prints ``ready`` on
stdout once the first tick is in the file, and stops by itself after ``--max-s``.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence

from logbook import topics
from logbook.bench import bench_tree, synthetic_frame
from logbook.recorder import Recorder, RecorderConfig
from logbook.ticks import TickRecorder


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m logbook.soak")
    p.add_argument("--dir", required=True)
    p.add_argument("--rate-hz", type=float, default=100.0)
    p.add_argument("--frame-hz", type=float, default=15.0)
    p.add_argument("--max-s", type=float, default=60.0)
    p.add_argument("--flush-interval-s", type=float, default=0.1)
    args = p.parse_args(argv)
    tree = bench_tree()
    color, depth = synthetic_frame()
    rec = Recorder(RecorderConfig(path=args.dir, flush_interval_s=args.flush_interval_s))
    ticks = TickRecorder(rec, clock=time.time)
    ticks.attach(tree)
    period = 1.0 / args.rate_hz
    frame_period = 1.0 / args.frame_hz if args.frame_hz > 0 else None
    start = time.monotonic()
    next_tick, next_frame = start, start
    ready = False
    while time.monotonic() - start < args.max_s:
        tree.tick()
        now = time.monotonic()
        if frame_period is not None and now >= next_frame:
            t = time.time()
            rec.write_image(topics.CAMERA_COLOR, color, t)
            rec.write_image(topics.CAMERA_DEPTH, depth, t)
            next_frame += frame_period
        if not ready:
            rec.flush()
            print("ready", flush=True)
            ready = True
        next_tick += period
        delay = next_tick - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        else:
            next_tick = time.monotonic()
    rec.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
