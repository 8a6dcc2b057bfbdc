"""`shelfmate hw check|record-sim` and `shelfmate bench camera`: the real camera's side.

- ``hw check``: the RealSense cameras connected (serial, firmware, USB type, modes),
  or that none is found and what to check.
- ``hw record-sim --seed N --frames K --out FILE.db3``: the simulated shelf recorded as
  a D455 streams it (and its calibration beside it), for the driver to play back.
- ``bench camera --seeds A-B``: perception on recordings played through the driver
  against the same simulated frames taken directly (station.camera_bench).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from station.commands import SubParsers, group
from station.commands.demo import _seeds

NO_CAMERA_HINT = (
    "no RealSense camera found: check the USB 3 cable and port (`lsusb` lists Intel "
    "8086:0b5c for a D455), the udev rules (docs/hardware.md), and that no other "
    "program holds the camera"
)


def register(sub: SubParsers) -> None:
    hw = group(sub, "hw", "the real cell's devices: check them, record the simulator as one")
    c = hw.add_parser("check", help="list the RealSense cameras connected")
    c.add_argument("--json", action="store_true", help="print one JSON object")
    c.set_defaults(func=run_check)
    r = hw.add_parser("record-sim", help="record the simulated shelf as a D455 streams it")
    r.add_argument("--seed", type=int, required=True, help="seed of the simulated shelf")
    r.add_argument("--boxes", type=int, default=10)
    r.add_argument("--frames", type=int, default=10, help="frames, 0.2 s apart")
    r.add_argument("--point-at", type=int, default=None, help="the person points at this box")
    r.add_argument("--out", required=True, help="the recording (.db3)")
    r.add_argument("--json", action="store_true", help="print one JSON object")
    r.set_defaults(func=run_record_sim)

    b = group(sub, "bench", "benchmarks (measured side by side in one run)")
    bc = b.add_parser("camera", help="perception through the RealSense driver vs direct")
    bc.add_argument("--seeds", default="0-4", help="seed range A-B or list")
    bc.add_argument("--boxes", type=int, default=10)
    bc.add_argument("--frames", type=int, default=3, help="frames per seed")
    bc.add_argument("--json", action="store_true", help="print one JSON object")
    bc.set_defaults(func=run_bench_camera)


def run_check(args: argparse.Namespace) -> dict[str, Any]:
    from hal.realsense.camera import import_rs

    rs = import_rs()
    cameras = []
    for dev in rs.context().query_devices():
        info = {
            key: str(dev.get_info(getattr(rs.camera_info, key)))
            for key in ("name", "serial_number", "firmware_version", "usb_type_descriptor")
            if dev.supports(getattr(rs.camera_info, key))
        }
        modes = set()
        for sensor in dev.query_sensors():
            for p in sensor.get_stream_profiles():
                if p.is_video_stream_profile():
                    v = p.as_video_stream_profile()
                    modes.add(f"{p.stream_name()} {v.width()}x{v.height()}@{p.fps()} {p.format()}")
        cameras.append({**info, "modes": sorted(modes)})
    if not args.json:
        if not cameras:
            print(NO_CAMERA_HINT)
        for cam in cameras:
            usb = str(cam.get("usb_type_descriptor", "?"))
            print(
                f"{cam.get('name')} serial {cam.get('serial_number')} firmware "
                f"{cam.get('firmware_version')} USB {usb}: {len(cam['modes'])} modes"
            )
            if usb.startswith("2"):
                print("  on USB 2: depth and colour at 640x480 are not both available")
    return {"cameras": cameras, **({} if cameras else {"hint": NO_CAMERA_HINT})}


def run_record_sim(args: argparse.Namespace) -> dict[str, Any]:
    from station.camera_bench import record_sim

    if args.frames < 1:
        raise ValueError(f"--frames must be >= 1, got {args.frames}")
    out = record_sim(
        Path(args.out), seed=args.seed, boxes=args.boxes, frames=args.frames, point_at=args.point_at
    )
    if not args.json:
        print(
            f"recorded {out['frames']} frames to {out['recording']} ({out['bytes']} bytes); "
            f"calibration {out['calibration']}"
        )
    return out


def run_bench_camera(args: argparse.Namespace) -> dict[str, Any]:
    from station.camera_bench import bench_camera

    result = bench_camera(_seeds(args.seeds), boxes=args.boxes, frames=args.frames)
    if not args.json:
        gap, ms = result["centroid_gap_mm"], result["driver_ms_per_frame"]
        print(
            f"same boxes: {result['same_boxes']} frames; centroid gap median "
            f"{gap['median']} mm, max {gap['max']} mm; driver {ms['median']} ms per frame "
            f"(p95 {ms['p95']})"
        )
    return result
