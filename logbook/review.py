"""After the shift: what happened, from the log alone (finished or truncated).

:func:`review` reads a log once and reports tasks requested and their outcomes (with the
time each took), boxes moved by the robot and by the person, collapses, clarifying
questions, faults and how each ended, tick statistics (count, gaps, p50 / p99 duration)
and LLM / STT latencies; :func:`logbook.report.write_html` turns a :class:`Review` into
a self-contained HTML report. Topics and payloads: :mod:`logbook.topics`.

Pairing rules:

- a task's outcome is its last state (``succeeded``, ``failed``, ``cancelled``; a task
  still ``requested`` or ``started`` when the log ends is ``open``); its duration runs
  from ``started`` (else ``requested``) to that last state;
- a fault raised is ended by the next ``cleared`` of the same kind; faults of one kind
  pair first in, first out; one still raised at the end of the log is ``open``;
- collapses: ``raised`` faults of kind ``collapse`` and ``/shift`` ``summary["collapses"]``
  are both reported; ``count`` is the larger of the two.
"""

from __future__ import annotations

from collections import Counter, deque
from collections.abc import Collection, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from logbook import topics
from logbook.reader import LogReader

#: Colour frames kept while waiting for the next plan (the camera at each decision).
FRAME_RING = 64

_REVIEW_TOPICS = (
    topics.TICK,
    topics.TASK,
    topics.WORK,
    topics.FAULTS,
    topics.DIALOGUE,
    topics.BRG,
    topics.SCHEDULE,
    topics.SCENE_JSON,
    topics.SHIFT,
    topics.CAMERA_COLOR,
)
_TERMINAL = ("succeeded", "failed", "cancelled")


@dataclass
class Review:
    """The review of one log: ``data`` (JSON-able) plus what the HTML report draws."""

    data: dict[str, Any]
    #: plan_id -> (frame t_s, JPEG bytes) of the colour frame nearest before the plan.
    decision_frames: dict[int, tuple[float, bytes]] = field(default_factory=dict)
    #: plan_id -> scene dict (scene format v1) perceived last before the plan.
    decision_scenes: dict[int, dict[str, Any]] = field(default_factory=dict)


def stats(values: Sequence[float]) -> dict[str, Any]:
    """count, mean, p50, p95, p99, max of the values (None when there are none)."""
    if not values:
        return {"count": 0, "mean": None, "p50": None, "p95": None, "p99": None, "max": None}
    a = np.asarray(values, dtype=np.float64)
    return {
        "count": len(values),
        "mean": round(float(a.mean()), 3),
        "p50": round(float(np.percentile(a, 50)), 3),
        "p95": round(float(np.percentile(a, 95)), 3),
        "p99": round(float(np.percentile(a, 99)), 3),
        "max": round(float(a.max()), 3),
    }


def tick_gaps(numbers: Sequence[int]) -> list[list[int]]:
    """Missing tick numbers as inclusive [first, last] ranges (ticks start at 1)."""
    gaps: list[list[int]] = []
    expected = 1
    for n in sorted(set(numbers)):
        if n > expected:
            gaps.append([expected, n - 1])
        expected = max(expected, n + 1)
    return gaps


class _Collector:
    def __init__(self) -> None:
        self.ticks: list[tuple[int, float, float, str]] = []
        self.tasks: dict[int, dict[str, Any]] = {}
        self.work: list[dict[str, Any]] = []
        self.faults: list[dict[str, Any]] = []
        self.dialogue: list[dict[str, Any]] = []
        self.plans: dict[int, dict[str, Any]] = {}
        self.schedules: dict[int, dict[str, Any]] = {}
        self.shift: dict[str, Any] | None = None
        self.frames: deque[tuple[float, bytes]] = deque(maxlen=FRAME_RING)
        self.decision_frames: dict[int, tuple[float, bytes]] = {}
        self.scenes: deque[tuple[float, dict[str, Any]]] = deque(maxlen=FRAME_RING)
        self.decision_scenes: dict[int, tuple[float, dict[str, Any]]] = {}

    def add(self, topic: str, t_s: float, p: dict[str, Any]) -> None:
        if topic == topics.TICK:
            self.ticks.append(
                (int(p["tick"]), float(p["t_s"]), float(p["duration_ms"]), str(p["status"]))
            )
        elif topic == topics.TASK:
            self._task(p)
        elif topic == topics.WORK:
            self.work.append(p)
        elif topic == topics.FAULTS:
            self.faults.append(p)
        elif topic == topics.DIALOGUE:
            self.dialogue.append(p)
        elif topic == topics.BRG:
            pid = int(p["plan_id"])
            self.plans[pid] = p
            self._decision(pid, float(p["t_s"]))
        elif topic == topics.SCHEDULE:
            self.schedules[int(p["plan_id"])] = p
        elif topic == topics.SHIFT:
            self.shift = p
        elif topic == topics.SCENE_JSON:
            self.scenes.append((float(p["t_s"]), p["scene"]))
            for pid, plan in self.plans.items():
                self._better_scene(pid, float(plan["t_s"]), float(p["t_s"]), p["scene"])
        elif topic == topics.CAMERA_COLOR and p.get("format") == "jpeg":
            self.frames.append((t_s, p["data"]))
            for pid, plan in self.plans.items():
                self._better_frame(pid, float(plan["t_s"]), t_s, p["data"])

    def _decision(self, pid: int, t_plan: float) -> None:
        for t, jpg in self.frames:
            self._better_frame(pid, t_plan, t, jpg)
        for t, scene in self.scenes:
            self._better_scene(pid, t_plan, t, scene)

    def _better_frame(self, pid: int, t_plan: float, t: float, jpg: bytes) -> None:
        best = self.decision_frames.get(pid)
        if t <= t_plan and (best is None or t > best[0]):
            self.decision_frames[pid] = (t, jpg)

    def _better_scene(self, pid: int, t_plan: float, t: float, scene: dict[str, Any]) -> None:
        best = self.decision_scenes.get(pid)
        if t <= t_plan and (best is None or t > best[0]):
            self.decision_scenes[pid] = (t, scene)

    def _task(self, p: dict[str, Any]) -> None:
        tid = int(p["task_id"])
        task = self.tasks.setdefault(
            tid,
            {
                "task_id": tid,
                "kind": p.get("kind"),
                "target": p.get("target"),
                "requested_s": None,
                "started_s": None,
                "ended_s": None,
                "outcome": "open",
                "reason": None,
                "states": [],
            },
        )
        state, t = str(p["state"]), float(p["t_s"])
        task["states"].append([state, t])
        if state == "requested" and task["requested_s"] is None:
            task["requested_s"] = t
        elif state == "started" and task["started_s"] is None:
            task["started_s"] = t
        elif state in _TERMINAL:
            task["ended_s"], task["outcome"], task["reason"] = t, state, p.get("reason")


def review(path: str | Path | Sequence[str | Path]) -> Review:
    """Read the log once and compute the review.

    Raises:
        logbook.errors.LogReadError: no log there.
    """
    reader = LogReader(path, topics=_REVIEW_TOPICS)
    c = _Collector()
    for topic, t_s, payload in reader:
        try:
            c.add(topic, t_s, payload)
        except (KeyError, TypeError, ValueError):
            continue  # a payload off its schema: reviewed as far as it goes
    info = reader.info
    data: dict[str, Any] = {
        "log": {
            "paths": [str(p) for p in info.paths],
            "complete": info.complete,
            "truncated": info.truncated,
            "messages": info.messages,
            "message_counts": dict(sorted(info.message_counts.items())),
            "first_t_s": info.first_t_s,
            "last_t_s": info.last_t_s,
            "errors": [f"{s.path.name}: {s.error}" for s in info.segments if s.error],
            "undecodable": info.undecodable,
        },
        "shift": c.shift,
        "tasks": _tasks(c),
        "boxes": _boxes(c.work),
        "collapses": _collapses(c),
        "questions": [
            {"t_s": d.get("t_s"), "text": d.get("text")}
            for d in c.dialogue
            if d.get("kind") == "asked"
        ],
        "faults": _faults(c.faults),
        "ticks": _ticks(c.ticks),
        "latency_ms": {
            "llm": stats(_numbers(c.dialogue, "llm_ms")),
            "stt": stats(_numbers(c.dialogue, "stt_ms")),
            "response": stats(_numbers(c.dialogue, "latency_ms")),
        },
        "plans": [_plan(c, pid) for pid in sorted(c.plans)],
        "work": sorted(c.work, key=lambda w: (float(w.get("start_s", 0.0)), str(w.get("agent")))),
        "dialogue": c.dialogue,
    }
    return Review(
        data=data,
        decision_frames=dict(c.decision_frames),
        decision_scenes={pid: s for pid, (_, s) in c.decision_scenes.items()},
    )


def _numbers(items: Collection[dict[str, Any]], key: str) -> list[float]:
    return [float(d[key]) for d in items if isinstance(d.get(key), int | float)]


def _tasks(c: _Collector) -> dict[str, Any]:
    items = []
    for tid in sorted(c.tasks):
        t = dict(c.tasks[tid])
        start = t["started_s"] if t["started_s"] is not None else t["requested_s"]
        t["duration_s"] = (
            round(t["ended_s"] - start, 3)
            if t["ended_s"] is not None and start is not None
            else None
        )
        items.append(t)
    outcomes = Counter(t["outcome"] for t in items)
    return {"count": len(items), "outcomes": dict(sorted(outcomes.items())), "items": items}


def _boxes(work: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for agent in ("robot", "human"):
        mine = [w for w in work if w.get("agent") == agent]
        done = [w for w in mine if w.get("outcome") == "done"]
        out[agent] = {
            "extracted": [w["box"] for w in done if w.get("action") == "extract"],
            "held": [w["box"] for w in done if w.get("action") == "hold"],
            "failed": [w["box"] for w in mine if w.get("outcome") == "failed"],
            "cancelled": [w["box"] for w in mine if w.get("outcome") == "cancelled"],
            "busy_s": round(
                sum(float(w["end_s"]) - float(w["start_s"]) for w in mine if "end_s" in w), 3
            ),
        }
    return out


def _collapses(c: _Collector) -> dict[str, Any]:
    from_faults = sum(
        1 for f in c.faults if f.get("kind") == "collapse" and f.get("state") == "raised"
    )
    summary = (c.shift or {}).get("summary") or {}
    from_summary = summary.get("collapses") if isinstance(summary, dict) else None
    if not isinstance(from_summary, int):
        from_summary = None
    return {
        "count": max(from_faults, from_summary or 0),
        "from_faults": from_faults,
        "from_summary": from_summary,
    }


def _faults(faults: list[dict[str, Any]]) -> dict[str, Any]:
    items: list[dict[str, Any]] = []
    open_by_kind: dict[str, deque[dict[str, Any]]] = {}
    unmatched: list[dict[str, Any]] = []
    for f in sorted(faults, key=lambda f: float(f.get("t_s", 0.0))):
        kind, state = str(f.get("kind")), f.get("state")
        if state == "raised":
            item = {
                "kind": kind,
                "message": f.get("message"),
                "raised_s": f.get("t_s"),
                "cleared_s": None,
                "duration_s": None,
                "ended": "open",
                "cleared_message": None,
            }
            items.append(item)
            open_by_kind.setdefault(kind, deque()).append(item)
        elif state == "cleared":
            pending = open_by_kind.get(kind)
            if pending:
                item = pending.popleft()
                item["cleared_s"] = f.get("t_s")
                item["duration_s"] = round(float(f["t_s"]) - float(item["raised_s"]), 3)
                item["ended"] = "cleared"
                item["cleared_message"] = f.get("message")
            else:
                unmatched.append(f)
    kinds = Counter(i["kind"] for i in items)
    return {
        "count": len(items),
        "open": sum(1 for i in items if i["ended"] == "open"),
        "by_kind": dict(sorted(kinds.items())),
        "items": items,
        "clears_without_raise": unmatched,
    }


def _ticks(ticks: list[tuple[int, float, float, str]]) -> dict[str, Any]:
    numbers = [n for n, *_ in ticks]
    durations = [d for _, _, d, _ in ticks]
    times = [t for _, t, _, _ in ticks]
    gaps = tick_gaps(numbers)
    span = (max(times) - min(times)) if len(times) > 1 else 0.0
    return {
        "count": len(ticks),
        "first": min(numbers) if numbers else None,
        "last": max(numbers) if numbers else None,
        "gaps": gaps,
        "missing": sum(b - a + 1 for a, b in gaps),
        "duplicates": len(numbers) - len(set(numbers)),
        "duration_ms": stats(durations),
        "rate_hz": round((len(ticks) - 1) / span, 3) if span > 0 else None,
        "statuses": dict(sorted(Counter(s for *_, s in ticks).items())),
    }


def _plan(c: _Collector, pid: int) -> dict[str, Any]:
    p = c.plans[pid]
    frame = c.decision_frames.get(pid)
    scene = c.decision_scenes.get(pid)
    return {
        "plan_id": pid,
        "t_s": p.get("t_s"),
        "kind": p.get("kind"),
        "target": p.get("target"),
        "nodes": p.get("nodes", []),
        "edges": p.get("edges", []),
        "sequence": p.get("sequence", []),
        "support": p.get("support", []),
        "schedule": c.schedules.get(pid),
        "frame_t_s": frame[0] if frame else None,
        "scene_t_s": scene[0] if scene else None,
    }


def summary_lines(r: Review) -> list[str]:
    """The review as a few lines of text (the CLI's human output)."""
    d = r.data
    log, ticks, tasks = d["log"], d["ticks"], d["tasks"]
    lines = []
    if log["truncated"]:
        upto = (
            f"reviewed up to t = {log['last_t_s']} s"
            if log["last_t_s"] is not None
            else "no message is readable"
        )
        lines.append(
            "TRUNCATED LOG: it ends without a footer or with a damaged record; "
            f"{upto} ({'; '.join(log['errors'])})"
        )
    if d["shift"]:
        lines.append(f"shift: {d['shift'].get('scenario')} seed {d['shift'].get('seed')}")
    dur = ticks["duration_ms"]
    lines.append(
        f"ticks: {ticks['count']} (gaps {ticks['gaps'] or 'none'}), "
        f"duration p50 {dur['p50']} ms, p99 {dur['p99']} ms"
    )
    lines.append(f"tasks: {tasks['count']} requested, outcomes {tasks['outcomes']}")
    for t in tasks["items"]:
        lines.append(
            f"  task {t['task_id']} {t['kind']} target {t['target']}: {t['outcome']}"
            + (f" in {t['duration_s']} s" if t["duration_s"] is not None else "")
            + (f" ({t['reason']})" if t["reason"] else "")
        )
    for agent, who in (("robot", "robot"), ("human", "person")):
        b = d["boxes"][agent]
        lines.append(f"{who}: extracted {b['extracted']}, held {b['held']}, failed {b['failed']}")
    col = d["collapses"]
    lines.append(
        f"collapses: {col['count']} (faults {col['from_faults']}, summary {col['from_summary']})"
    )
    lines.append(f"clarifying questions: {len(d['questions'])}")
    for q in d["questions"]:
        lines.append(f"  t={q['t_s']}: {q['text']}")
    f = d["faults"]
    lines.append(f"faults: {f['count']} ({f['open']} open at the end)")
    for i in f["items"]:
        end = f"cleared after {i['duration_s']} s" if i["ended"] == "cleared" else "still open"
        lines.append(f"  {i['kind']} at t={i['raised_s']}: {i['message']} -> {end}")
    lat = d["latency_ms"]
    lines.append(
        f"LLM ms: p50 {lat['llm']['p50']} max {lat['llm']['max']} (n={lat['llm']['count']}); "
        f"STT ms: p50 {lat['stt']['p50']} max {lat['stt']['max']} (n={lat['stt']['count']})"
    )
    lines.append(f"plans: {len(d['plans'])}")
    return lines
