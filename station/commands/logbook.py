"""`shelfmate logs repair|info`, `shelfmate review`, `shelfmate bench recorder|kill`."""

from __future__ import annotations

import argparse
from typing import Any

from station.commands import SubParsers, group


def register(sub: SubParsers) -> None:
    logs = group(sub, "logs", "MCAP shift logs: repair, info")
    rp = logs.add_parser("repair", help="write a valid indexed copy of everything readable")
    rp.add_argument("bad", help="log to repair (a file, or a stem / directory of segments)")
    rp.add_argument("fixed", help="output .mcap file")
    rp.add_argument("--force", action="store_true", help="replace the output if it exists")
    rp.add_argument("--json", action="store_true", help="print one JSON object")
    rp.set_defaults(func=run_repair)

    ip = logs.add_parser("info", help="complete or truncated, messages per topic, segments")
    ip.add_argument("log", help="a .mcap file, or a stem / directory of segments")
    ip.add_argument("--json", action="store_true", help="print one JSON object")
    ip.set_defaults(func=run_info)

    rv = sub.add_parser("review", help="review a shift log (tasks, boxes, faults, ticks, ...)")
    rv.add_argument("log", help="a .mcap file, or a stem / directory of segments")
    rv.add_argument("--html", metavar="REPORT.html", help="also write a self-contained report")
    rv.add_argument("--json", action="store_true", help="print one JSON object")
    rv.set_defaults(func=run_review)

    b = group(sub, "bench", "benchmarks (measured side by side in one run)")
    br = b.add_parser("recorder", help="per-tick cost of recording vs not recording")
    br.add_argument("--ticks", type=int, default=200, help="ticks of each kind (default 200)")
    br.add_argument("--rate-hz", type=float, default=10.0, help="tick rate (0: back to back)")
    br.add_argument("--frame-every", type=int, default=1, help="a colour+depth frame every N")
    br.add_argument("--json", action="store_true", help="print one JSON object")
    br.set_defaults(func=run_bench_recorder)

    bk = b.add_parser("kill", help="SIGKILL a recording process; ticks lost, repairability")
    bk.add_argument("--kills", type=int, default=20, help="number of kills (default 20)")
    bk.add_argument("--seed", type=int, default=0, help="seed of the kill moments")
    bk.add_argument("--min-s", type=float, default=0.3, help="earliest kill after start")
    bk.add_argument("--max-s", type=float, default=2.0, help="latest kill after start")
    bk.add_argument("--rate-hz", type=float, default=100.0, help="tick rate of the recorder")
    bk.add_argument("--frame-hz", type=float, default=15.0, help="camera frames (0: none)")
    bk.add_argument("--json", action="store_true", help="print one JSON object")
    bk.set_defaults(func=run_bench_kill)


def run_repair(args: argparse.Namespace) -> dict[str, Any]:
    from logbook.repair import repair

    result = repair(args.bad, args.fixed, overwrite=args.force).to_json()
    if not args.json:
        state = "truncated" if result["truncated"] else "complete"
        print(f"kept {result['kept']} messages; the input was {state}")
        for e in result["errors"]:
            print(f"  reading stopped at: {e}")
        print(f"wrote {result['output']}")
    return result


def run_info(args: argparse.Namespace) -> dict[str, Any]:
    from logbook.reader import log_info

    info = log_info(args.log).to_json()
    if not args.json:
        state = "complete" if info["complete"] else "TRUNCATED"
        print(
            f"{state}: {info['messages']} messages, t = {info['first_t_s']} .. {info['last_t_s']} s"
        )
        for topic, n in info["message_counts"].items():
            print(f"  {topic}: {n}")
        for s in info["segments"]:
            flag = "finished" if s["finished"] else f"unfinished ({s['error']})"
            print(f"  segment {s['path']}: {s['messages']} messages, {flag}")
    return info


def run_review(args: argparse.Namespace) -> dict[str, Any]:
    from logbook.review import review, summary_lines

    r = review(args.log)
    out = dict(r.data)
    if args.html:
        from logbook.report import write_html

        out["html"] = str(write_html(r, args.html))
    if not args.json:
        for line in summary_lines(r):
            print(line)
        if args.html:
            print(f"report: {out['html']}")
    return out


def run_bench_recorder(args: argparse.Namespace) -> dict[str, Any]:
    from logbook.bench import bench_recorder

    if args.ticks < 1 or args.frame_every < 1:
        raise ValueError("--ticks and --frame-every must be >= 1")
    r = bench_recorder(args.ticks, rate_hz=args.rate_hz, frame_every=args.frame_every)
    if not args.json:
        off, on = r["off_ms"], r["on_ms"]
        print(
            f"{r['ticks_each']} ticks each at {r['rate_hz']} Hz, {r['nodes']} nodes, "
            f"a frame every {r['frame_every']} tick(s)"
        )
        print(f"  not recording: p50 {off['p50']} ms, p99 {off['p99']} ms, max {off['max']} ms")
        print(f"  recording:     p50 {on['p50']} ms, p99 {on['p99']} ms, max {on['max']} ms")
        print(
            f"  added: p50 {r['added_p50_ms']} ms, p99 {r['added_p99_ms']} ms "
            f"(target <= {r['target_added_p99_ms']} ms: {'met' if r['meets_target'] else 'MISSED'})"
        )
        print(f"  ticks in the log: {r['ticks_in_log']}, gaps: {r['tick_gaps'] or 'none'}")
    return r


def run_bench_kill(args: argparse.Namespace) -> dict[str, Any]:
    from logbook.bench import bench_kill

    if args.kills < 1 or not 0 < args.min_s <= args.max_s:
        raise ValueError("--kills must be >= 1 and 0 < --min-s <= --max-s")
    if args.rate_hz <= 0 or args.frame_hz < 0:
        raise ValueError("--rate-hz must be > 0 and --frame-hz >= 0")
    r = bench_kill(
        args.kills,
        seed=args.seed,
        min_s=args.min_s,
        max_s=args.max_s,
        rate_hz=args.rate_hz,
        frame_hz=args.frame_hz,
    )
    if not args.json:
        for row in r["runs"]:
            print(
                f"kill {row['kill']:>2} after {row['after_s']:.2f} s: {row['ticks']} ticks, "
                f"lost {row['lost_ms']} ms, gaps {row['gaps'] or 'none'}, "
                f"readable {row['readable']}, repairable {row['repairable']}"
            )
        lost = r["lost_ms"]
        print(
            f"lost ms: p50 {lost['p50']}, max {lost['max']} over {r['kills']} kills "
            f"(target <= {r['target_lost_ms']}: {'met' if r['meets_target'] else 'MISSED'}); "
            f"all readable {r['all_readable']}, all repairable {r['all_repairable']}"
        )
    return r
