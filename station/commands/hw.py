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
from station.commands.demo import parse_seeds

NO_CAMERA_HINT = (
    "no RealSense camera found: check the USB 3 cable and port (`lsusb` lists Intel "
    "8086:0b5c for a D455), the udev rules (docs/hardware.md), and that no other "
    "program holds the camera"
)


def register(sub: SubParsers) -> None:
    hw = group(sub, "hw", "the real cell's devices: check them, record the simulator as one")
    c = hw.add_parser("check", help="list the RealSense cameras; check the Doosan controller")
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

    c.add_argument(
        "--arm",
        default=None,
        metavar="HOST:PORT",
        help="also check the Doosan controller's DRL program there (never arms it)",
    )
    c.add_argument("--config", default=None, help="a station TOML: check its camera and arm")
    e = hw.add_parser("emulate", help="serve the DRL program on an emulated controller")
    e.add_argument("--port", type=int, default=20002, help="port on 127.0.0.1 (0: any free)")
    e.add_argument("--watchdog-ms", type=int, default=200, help="the program's WATCHDOG_MS")
    e.add_argument("--events", default=None, help="append stop() calls and sessions (JSONL)")
    e.set_defaults(func=run_emulate)

    b = group(sub, "bench", "benchmarks (measured side by side in one run)")
    bh = b.add_parser("hw", help="the Doosan link: stop latency, watchdog, link-loss detection")
    bh.add_argument("--stops", type=int, default=1000)
    bh.add_argument("--kills", type=int, default=50, help="client processes killed (and frozen)")
    bh.add_argument("--silences", type=int, default=50, help="times the controller goes silent")
    bh.add_argument("--json", action="store_true", help="print one JSON object")
    bh.set_defaults(func=run_bench_hw)
    bc = b.add_parser("camera", help="perception through the RealSense driver vs direct")
    bc.add_argument("--seeds", default="0-4", help="seed range A-B or list")
    bc.add_argument("--boxes", type=int, default=10)
    bc.add_argument("--frames", type=int, default=3, help="frames per seed")
    bc.add_argument("--json", action="store_true", help="print one JSON object")
    bc.set_defaults(func=run_bench_camera)


def run_check(args: argparse.Namespace) -> dict[str, Any]:
    result = _check_cameras(args.json)
    arm = _arm_config(args)
    if arm is not None:
        from station.doosan_tools import check_controller

        report = check_controller(arm)
        if not args.json:
            _print_arm(report)
        result["arm"] = report
    return result


def _arm_config(args: argparse.Namespace) -> Any:
    """The Doosan arm's config from --arm or the station config's [arm] (None: neither)."""
    from hal.doosan.arm import DoosanArmConfig

    if args.config:
        from station.kiosk.config import load_config

        station = load_config(Path(args.config))
        a = station.arm
        if not a.address:
            return None
        host, port = a.host_port()
        cal = station.load_calibration()
        return DoosanArmConfig(
            host=host,
            port=port,
            tcp_name=a.tcp_name,
            tcp_offset_mm=a.tcp_offset_mm,
            valve_do=a.valve_do,
            vacuum_di=a.vacuum_di,
            calibrated_T_shelf_base=cal.T_shelf_base if cal is not None else None,
        )
    if args.arm:
        host, sep, port = args.arm.rpartition(":")
        if not sep or not port.isdigit():
            raise ValueError(f"--arm must be HOST:PORT, got {args.arm!r}")
        return DoosanArmConfig(host=host, port=int(port))
    return None


def _print_arm(r: dict[str, Any]) -> None:
    if not r.get("reachable", True) or "version" not in r:
        print(f"arm at {r['address']}: not ready: {r['why']}")
        return
    rtt = r["rtt_ms"]
    print(
        f"arm at {r['address']}: {r['version']}, robot {r['robot_state']}, watchdog "
        f"{r['watchdog_ms']} ms, TCP {r['tcp_m']} m"
    )
    print(
        f"  valve DO {r['valve_do']['index']} {'on' if r['valve_do']['on'] else 'off'}, vacuum "
        f"DI {r['vacuum_di']['index']} {'on' if r['vacuum_di']['on'] else 'off'}; round trip "
        f"median {rtt.get('median')} ms, max {rtt.get('max')} ms over {rtt['n']}"
    )
    print("  ready to arm" if r["ready_to_arm"] else f"  not ready to arm: {r['why']}")


def run_emulate(args: argparse.Namespace) -> dict[str, Any]:
    from station.doosan_tools import serve_emulator

    def ready(port: int) -> None:
        print(
            f"emulated Doosan controller: shelfmate_server.drl on 127.0.0.1:{port} (watchdog "
            f"{args.watchdog_ms} ms); Ctrl-C stops it",
            flush=True,
        )

    events = Path(args.events) if args.events else None
    serve_emulator(port=args.port, watchdog_ms=args.watchdog_ms, events=events, on_ready=ready)
    return {}


def run_bench_hw(args: argparse.Namespace) -> dict[str, Any]:
    from station.doosan_tools import bench_hw

    for name in ("stops", "kills", "silences"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name} must be >= 1")
    r = bench_hw(stops=args.stops, kills=args.kills, silences=args.silences)
    if not args.json:
        s, lost = r["stop"]["latency_ms"], r["comms_lost"]
        print(
            f"stop(): PC -> controller stop() median {s['median']} ms, p99 {s['p99']} ms, "
            f"max {s['max']} ms over {r['stop']['matched']} (target p99 <= 20 ms)"
        )
        for w in r["watchdog"].values():
            g, a = w["stop_after_last_message_ms"], w["stop_after_signal_ms"]
            print(
                f"{w['how']}: stopped median {g.get('median')} ms, max {g.get('max')} ms "
                f"after the last message (max {a.get('max')} ms after the signal); "
                f"{w['later_than_bound']} of {w['clients']} later than {w['bound_ms']} ms"
            )
        d = lost["detected_ms"]
        print(
            f"controller silent: CommsLost after median {d['median']} ms, max {d['max']} ms; "
            f"{lost['within_client_timeout']} within 250 ms; moved before re-arm: "
            f"{lost['moved_before_rearm']}"
        )
    return r


def _check_cameras(as_json: bool) -> dict[str, Any]:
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
    if not as_json:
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

    result = bench_camera(parse_seeds(args.seeds), boxes=args.boxes, frames=args.frames)
    if not args.json:
        gap, ms = result["centroid_gap_mm"], result["driver_ms_per_frame"]
        print(
            f"same boxes: {result['same_boxes']} frames; centroid gap median "
            f"{gap['median']} mm, max {gap['max']} mm; driver {ms['median']} ms per frame "
            f"(p95 {ms['p95']})"
        )
    return result
