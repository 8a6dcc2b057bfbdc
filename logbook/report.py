"""The HTML shift report: one self-contained file (images inlined as base64, no network).

Sections: a truncation notice when the log was cut off, the summary, a timeline of the
robot's and the person's work (matplotlib, Agg canvas, no pyplot state), tasks, faults,
ticks, latencies, each plan (the camera frame nearest before it, its Box Relations
Graph drawn with networkx at the boxes' positions on the shelf when a perceived scene
is known, its order, holds and schedule), and the dialogue transcript.
"""

from __future__ import annotations

import base64
import html
import io
from pathlib import Path
from typing import Any

from logbook.review import Review

_AGENT_ROWS = {"robot": 1, "human": 0}
_ACTION_COLOURS = {"extract": "#3b6fb6", "hold": "#e39b2d"}


def _png(fig: Any) -> bytes:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, bbox_inches="tight")
    return buf.getvalue()


def _img(data: bytes, mime: str, alt: str) -> str:
    b64 = base64.b64encode(data).decode("ascii")
    return f'<img alt="{html.escape(alt)}" src="data:{mime};base64,{b64}">'


def timeline_png(r: Review) -> bytes | None:
    """Robot and person work as bars over shift time; plans as dashed lines, faults as dots."""
    work = r.data["work"]
    if not work:
        return None
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    fig = Figure(figsize=(10, 2.6))
    ax = fig.add_subplot()
    for w in work:
        row = _AGENT_ROWS.get(str(w.get("agent")), 0)
        start, end = float(w["start_s"]), float(w["end_s"])
        colour = _ACTION_COLOURS.get(str(w.get("action")), "#888888")
        outcome = w.get("outcome")
        ax.broken_barh(
            [(start, max(end - start, 1e-3))],
            (row - 0.35, 0.7),
            facecolors=colour if outcome == "done" else "white",
            edgecolors="#b22222" if outcome != "done" else "black",
            hatch="//" if outcome != "done" else None,
            linewidth=0.8,
        )
        ax.text((start + end) / 2, row, str(w.get("box")), ha="center", va="center", fontsize=8)
    for p in r.data["plans"]:
        if p.get("t_s") is not None:
            ax.axvline(float(p["t_s"]), color="#555555", linestyle="--", linewidth=0.8)
    for f in r.data["faults"]["items"]:
        if f.get("raised_s") is not None:
            ax.plot([float(f["raised_s"])], [1.5], marker="v", color="#b22222")
    ax.set_yticks([0, 1], ["person", "robot"])
    ax.set_ylim(-0.6, 1.7)
    ax.set_xlabel("shift time (s)")
    ax.legend(
        handles=[
            Patch(facecolor=_ACTION_COLOURS["extract"], label="extract"),
            Patch(facecolor=_ACTION_COLOURS["hold"], label="hold"),
            Patch(facecolor="white", edgecolor="#b22222", hatch="//", label="failed / cancelled"),
        ],
        loc="lower center",
        bbox_to_anchor=(0.5, 1.0),
        fontsize=8,
        ncols=3,
        frameon=False,
    )
    log = r.data["log"]
    ends = [float(w["end_s"]) for w in work]
    if log.get("last_t_s") is not None:
        ends.append(float(log["last_t_s"]))
    ax.set_xlim(left=min(0.0, *(float(w["start_s"]) for w in work)), right=max(ends) * 1.02)
    ax.grid(axis="x", alpha=0.3)
    return _png(fig)


def brg_png(plan: dict[str, Any], scene: dict[str, Any] | None) -> bytes:
    """The plan's BRG: edge d -> b when d holds b up; target red, holds orange."""
    import networkx as nx
    from matplotlib.figure import Figure

    g = nx.DiGraph()
    g.add_nodes_from(int(n) for n in plan.get("nodes", []))
    g.add_edges_from((int(d), int(b)) for d, b in plan.get("edges", []))
    positions: dict[int, tuple[float, float]] = {}
    if scene is not None:
        for box in scene.get("boxes", []):
            x, _, z = box["position"]
            positions[int(box["id"])] = (float(x), float(z))
    if not g.nodes or not all(n in positions for n in g.nodes):
        positions = _layered(g)
    order = {b: i + 1 for i, b in enumerate(plan.get("sequence", []))}
    target, support = plan.get("target"), set(plan.get("support", []))
    colours = [
        "#d9534f"
        if n == target
        else "#f0ad4e"
        if n in support
        else "#5b9bd5"
        if n in order
        else "#cccccc"
        for n in g.nodes
    ]
    labels = {n: f"{n}\n#{order[n]}" if n in order else str(n) for n in g.nodes}
    fig = Figure(figsize=(5.5, 4.5))
    ax = fig.add_subplot()
    if g.nodes:
        nx.draw_networkx_nodes(g, positions, ax=ax, node_color=colours, node_size=700)
        nx.draw_networkx_edges(
            g, positions, ax=ax, arrows=True, arrowsize=14, node_size=700, edge_color="#444444"
        )
        nx.draw_networkx_labels(g, positions, labels, ax=ax, font_size=8)
    else:
        ax.text(0.5, 0.5, "empty graph", ha="center", va="center")
    ax.set_title(
        "BRG (arrow d -> b: d holds b up; #k = removal order)\n"
        "red target, orange hold, blue in the sequence",
        fontsize=8,
    )
    if scene is not None and positions and all(n in positions for n in g.nodes):
        ax.set_xlabel("x on the shelf (m)")
        ax.set_ylabel("height (m)")
        ax.tick_params(left=True, bottom=True, labelleft=True, labelbottom=True)
        ax.margins(0.15)
    else:
        ax.axis("off")
    return _png(fig)


def _layered(g: Any) -> dict[int, tuple[float, float]]:
    import networkx as nx

    if g.nodes and nx.is_directed_acyclic_graph(g):
        pos: dict[int, tuple[float, float]] = {}
        for level, nodes in enumerate(nx.topological_generations(g)):
            for i, n in enumerate(sorted(nodes)):
                pos[n] = (float(i), float(level))
        return pos
    return {n: (float(x), float(y)) for n, (x, y) in nx.spring_layout(g, seed=0).items()}


def html_table(headers: list[str], rows: list[list[Any]]) -> str:
    if not rows:
        return "<p class=muted>none</p>"
    head = "".join(f"<th>{html.escape(h)}</th>" for h in headers)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(_fmt(c))}</td>" for c in row) + "</tr>" for row in rows
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.3f}".rstrip("0").rstrip(".")
    return str(v)


REPORT_CSS = """
body{font-family:sans-serif;margin:2em;max-width:1100px;color:#222}
h1{font-size:1.5em}h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:1.6em}
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;padding:.2em .6em;
font-size:.9em;text-align:left}th{background:#f3f3f3}.muted{color:#888}
#truncated{background:#fde2e1;border:2px solid #b22222;padding:.8em;font-weight:bold}
.plan{display:flex;gap:1em;flex-wrap:wrap;align-items:flex-start}
.plan img{max-height:420px;border:1px solid #ccc}
"""


def render_html(r: Review) -> str:
    """The report as one HTML string (no external references)."""
    d = r.data
    log = d["log"]
    parts = ["<!DOCTYPE html><html><head><meta charset='utf-8'><title>shelfmate shift review"]
    parts.append(f"</title><style>{REPORT_CSS}</style></head><body>")
    shift = d["shift"] or {}
    title = "Shift review"
    if shift:
        title += f": {shift.get('scenario')} (seed {shift.get('seed')})"
    parts.append(f"<h1>{html.escape(title)}</h1>")
    if log["truncated"]:
        errors = "; ".join(log["errors"]) or "no footer"
        parts.append(
            "<div id='truncated'>This log is truncated: the recording was cut off (or damaged) "
            "before it was finished. "
            + (
                f"Everything readable up to t = {_fmt(log['last_t_s'])} s is reviewed below; "
                "what came after is lost. "
                if log["last_t_s"] is not None
                else "No message in it is readable. "
            )
            + f"({html.escape(errors)})</div>"
        )
    parts.append(f"<p>{len(log['paths'])} segment(s): {html.escape(', '.join(log['paths']))}</p>")

    ticks, tasks, col = d["ticks"], d["tasks"], d["collapses"]
    robot, human = d["boxes"]["robot"], d["boxes"]["human"]
    parts.append("<h2>Summary</h2>")
    parts.append(
        html_table(
            ["", ""],
            [
                ["shift time (s)", f"{_fmt(log['first_t_s'])} - {_fmt(log['last_t_s'])}"],
                ["ticks", ticks["count"]],
                ["tasks requested", tasks["count"]],
                ["task outcomes", ", ".join(f"{k}: {v}" for k, v in tasks["outcomes"].items())],
                ["boxes extracted by the robot", robot["extracted"]],
                ["boxes extracted by the person", human["extracted"]],
                ["boxes held by the person", human["held"]],
                [
                    "collapses",
                    f"{col['count']} (faults {col['from_faults']}, "
                    f"shift summary {_fmt(col['from_summary'])})",
                ],
                ["clarifying questions", len(d["questions"])],
                ["faults", f"{d['faults']['count']} ({d['faults']['open']} still open at the end)"],
            ],
        )
    )
    if shift.get("summary"):
        parts.append("<h3>Shift summary (as recorded)</h3>")
        parts.append(html_table(["key", "value"], [[k, v] for k, v in shift["summary"].items()]))

    parts.append("<h2>Timeline of the work</h2>")
    png = timeline_png(r)
    parts.append(_img(png, "image/png", "timeline") if png else "<p class=muted>no /work</p>")

    parts.append("<h2>Tasks</h2>")
    parts.append(
        html_table(
            [
                "task",
                "kind",
                "target",
                "requested s",
                "started s",
                "ended s",
                "outcome",
                "duration s",
                "reason",
            ],
            [
                [
                    t["task_id"],
                    t["kind"],
                    t["target"],
                    t["requested_s"],
                    t["started_s"],
                    t["ended_s"],
                    t["outcome"],
                    t["duration_s"],
                    t["reason"],
                ]
                for t in tasks["items"]
            ],
        )
    )

    parts.append("<h2>Faults</h2>")
    parts.append(
        html_table(
            ["kind", "raised s", "message", "ended", "cleared s", "after s"],
            [
                [
                    f["kind"],
                    f["raised_s"],
                    f["message"],
                    f["ended"],
                    f["cleared_s"],
                    f["duration_s"],
                ]
                for f in d["faults"]["items"]
            ],
        )
    )

    parts.append("<h2>Ticks</h2>")
    dur = ticks["duration_ms"]
    parts.append(
        html_table(
            ["count", "first", "last", "gaps", "missing", "rate Hz", "p50 ms", "p99 ms", "max ms"],
            [
                [
                    ticks["count"],
                    ticks["first"],
                    ticks["last"],
                    ticks["gaps"] or "none",
                    ticks["missing"],
                    ticks["rate_hz"],
                    dur["p50"],
                    dur["p99"],
                    dur["max"],
                ]
            ],
        )
    )

    parts.append("<h2>Latencies (ms)</h2>")
    lat = d["latency_ms"]
    parts.append(
        html_table(
            ["", "n", "p50", "p95", "max"],
            [
                [name, lat[k]["count"], lat[k]["p50"], lat[k]["p95"], lat[k]["max"]]
                for k, name in (
                    ("stt", "speech to text"),
                    ("llm", "LLM"),
                    ("response", "request to answer"),
                )
            ],
        )
    )

    parts.extend(_plans(r))
    parts.extend(_dialogue(d))
    parts.append("</body></html>")
    return "".join(parts)


def _plans(r: Review) -> list[str]:
    d = r.data
    parts = ["<h2>Plans (the camera at each decision, and the BRG)</h2>"]
    if not d["plans"]:
        parts.append("<p class=muted>no /plan/brg</p>")
    for p in d["plans"]:
        pid = p["plan_id"]
        parts.append(
            f"<h3>Plan {pid}: {html.escape(str(p['kind']))}"
            + (f" box {p['target']}" if p["target"] is not None else "")
            + f" at t = {_fmt(p['t_s'])} s</h3><div class=plan>"
        )
        frame = r.decision_frames.get(pid)
        if frame is not None:
            parts.append(f"<figure>{_img(frame[1], 'image/jpeg', f'camera before plan {pid}')}")
            parts.append(
                f"<figcaption>camera frame at t = {_fmt(frame[0])} s</figcaption></figure>"
            )
        else:
            parts.append("<p class=muted>no camera frame before this plan</p>")
        scene = r.decision_scenes.get(pid)
        parts.append(_img(brg_png(p, scene), "image/png", f"BRG of plan {pid}"))
        parts.append("</div>")
        parts.append(
            f"<p>removal order: {html.escape(str(p['sequence']))}; "
            f"boxes to hold: {html.escape(str(p['support']))}</p>"
        )
        sched = p.get("schedule")
        if sched:
            parts.append(
                f"<p>schedule: makespan {_fmt(sched.get('makespan_s'))} s "
                f"(robot alone {_fmt(sched.get('robot_only_s'))} s, "
                f"person alone {_fmt(sched.get('human_only_s'))} s)</p>"
            )
            parts.append(
                html_table(
                    ["box", "agent", "action", "start s", "end s"],
                    [
                        [
                            t.get("box"),
                            t.get("agent"),
                            t.get("action"),
                            t.get("start_s"),
                            t.get("end_s"),
                        ]
                        for t in sched.get("tasks", [])
                    ],
                )
            )

    return parts


def _dialogue(d: dict[str, Any]) -> list[str]:
    parts = ["<h2>Dialogue</h2>"]
    parts.append(
        html_table(
            ["t s", "kind", "source", "text", "latency ms", "STT ms", "LLM ms"],
            [
                [
                    x.get("t_s"),
                    x.get("kind"),
                    x.get("source"),
                    x.get("text"),
                    x.get("latency_ms"),
                    x.get("stt_ms"),
                    x.get("llm_ms"),
                ]
                for x in d["dialogue"]
            ],
        )
    )
    return parts


def write_html(r: Review, path: str | Path) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(render_html(r), encoding="utf-8")
    return p
