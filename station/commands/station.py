"""`shelfmate station` (the kiosk operator station) and `shelfmate bench stop`."""

from __future__ import annotations

import argparse
import contextlib
from typing import Any

from station.commands import SubParsers, group


def register(sub: SubParsers) -> None:
    s = sub.add_parser("station", help="serve the kiosk operator station (web UI on the cell)")
    s.add_argument("--config", default=None, help="station TOML file (default: built-in sim)")
    s.add_argument("--host", default=None, help="bind address (default 127.0.0.1)")
    s.add_argument("--port", type=int, default=None, help="port (default 8080)")
    s.add_argument("--seed", type=int, default=None, help="seed of the simulated shelf")
    s.set_defaults(func=run_station)

    b = group(sub, "bench", "benchmarks (measured side by side in one run)")
    bs = b.add_parser("stop", help="kiosk STOP latency (HTTP -> arm.stop()) under load")
    bs.add_argument("--presses", type=int, default=100)
    bs.add_argument("--seed", type=int, default=0)
    bs.add_argument("--boxes", type=int, default=6)
    bs.add_argument("--no-llm", action="store_true", help="no LLM load")
    bs.add_argument("--no-tts", action="store_true", help="no speech load (TTS and STT)")
    bs.add_argument(
        "--arm",
        choices=("sim", "doosan"),
        default="sim",
        help="doosan: the real backend against `hw emulate` in its own process",
    )
    bs.add_argument("--json", action="store_true", help="print one JSON object")
    bs.set_defaults(func=run_bench_stop)


def run_station(args: argparse.Namespace) -> dict[str, Any]:
    from station.kiosk.config import load_config
    from station.kiosk.server import KioskServer

    config = load_config(args.config, host=args.host, port=args.port, seed=args.seed)
    server = KioskServer(config)
    print(f"shelfmate station: starting the cell (seed {config.seed}, {config.boxes} boxes)")
    print(f"open {server.url} (Ctrl-C to stop). STOP here is a software stop, not a safety one.")
    with contextlib.suppress(KeyboardInterrupt):
        server.serve_forever()
    return {"url": server.url}


def run_bench_stop(args: argparse.Namespace) -> dict[str, Any]:
    from station.kiosk.bench import bench_stop

    if args.presses < 1:
        raise ValueError("--presses must be >= 1")
    r = bench_stop(
        args.presses,
        seed=args.seed,
        boxes=args.boxes,
        llm=not args.no_llm,
        tts=not args.no_tts,
        progress=not args.json,
        arm=args.arm,
    )
    if not args.json:
        s, rt, load = r["stop_called_ms"], r["round_trip_ms"], r["load"]
        print(
            f"STOP -> arm.stop(): p50 {s['p50']} ms, p99 {s['p99']} ms, max {s['max']} ms "
            f"over {r['measured']} presses (target p99 <= {r['target_p99_ms']} ms: "
            f"{'met' if r['meets_target'] else 'MISSED'})"
        )
        if "controller_stop_ms" in r:
            c = r["controller_stop_ms"]
            print(
                f"STOP -> the controller's stop(): p50 {c['p50']} ms, p99 {c['p99']} ms, max "
                f"{c['max']} ms over {c['measured']} (target p99 <= {c['target_p99_ms']} ms: "
                f"{'met' if c['meets_target'] else 'MISSED'})"
            )
        print(f"HTTP round trip: p50 {rt['p50']} ms, p99 {rt['p99']} ms")
        print(
            f"load: {load['llm_calls']} LLM calls ({load['llm_call_s']} s each), "
            f"{load['tts_syntheses']} TTS syntheses ({load['tts_s']} s each), "
            f"{load['stt_decodes']} STT decodes ({load['stt_s']} s each); during the "
            f"presses: {load['calls_during_presses']}"
            + ("" if load["warm_before_presses"] else " (the load was not warm when they began)")
            + (f"; errors: {load['errors']}" if load["errors"] else "")
        )
    return r
