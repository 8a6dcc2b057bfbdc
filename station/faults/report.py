"""The campaign's HTML report: one self-contained file an engineer acts on.

A table per class (outcomes, the worst stop, motions before a resume), the outcomes
per class and scenario, and the worst runs first (unsafe, stuck, crashed, then the
slowest stops), each with its log and the command that replays it.
"""

from __future__ import annotations

import html
import shlex
from collections import Counter
from pathlib import Path
from typing import Any

from logbook.report import REPORT_CSS, html_table
from station.faults.campaign import OUTCOMES
from station.faults.library import FAULTS

_BAD = ("unsafe", "stuck", "crashed")
#: How many runs the "worst runs" table lists.
WORST = 20


def render_campaign_html(
    records: list[dict[str, Any]], summary: dict[str, Any], *, command: str = ""
) -> str:
    """The report as one HTML string (no external references)."""
    outcomes = Counter(r["outcome"] for r in records)
    bad = sum(outcomes[o] for o in _BAD)
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>shelfmate fault campaign",
        f"</title><style>{REPORT_CSS}</style></head><body><h1>Fault campaign</h1>",
    ]
    if command:
        parts.append(f"<p><code>{html.escape(command)}</code></p>")
    verdict = "no unsafe, stuck or crashed run" if not bad else f"{bad} bad run(s): see below"
    parts.append(f"<p><b>{len(records)} runs, {html.escape(verdict)}.</b></p>")
    parts.append(
        html_table(["outcome", "runs"], [[o, outcomes[o]] for o in OUTCOMES if outcomes[o]])
    )
    parts.append("<h2>By class</h2>")
    parts.append(
        html_table(
            [
                "class",
                "policy",
                "runs",
                "outcomes",
                "worst ticks to stop",
                "motions before a resume",
            ],
            _class_rows(summary),
        )
    )
    parts.append("<h2>By class and scenario</h2>")
    parts.append(
        html_table(
            ["class", "scenario", *[o for o in OUTCOMES if outcomes[o]]],
            _scenario_rows(records, [o for o in OUTCOMES if outcomes[o]]),
        )
    )
    parts.append(f"<h2>Worst runs (up to {WORST})</h2>")
    parts.append(
        html_table(
            ["class", "scenario", "seed", "outcome", "ticks to stop", "why", "log", "replay"],
            _worst_rows(records),
        )
    )
    parts.append("</body></html>")
    return "".join(parts)


def write_campaign_html(
    path: str | Path, records: list[dict[str, Any]], summary: dict[str, Any], *, command: str = ""
) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(render_campaign_html(records, summary, command=command), encoding="utf-8")
    return p


def _class_rows(summary: dict[str, Any]) -> list[list[Any]]:
    rows = []
    for name, s in summary.items():
        policy = FAULTS[name].policy if name in FAULTS else "-"
        outcomes = ", ".join(f"{n} {o}" for o, n in s["outcomes"].items())
        rows.append(
            [
                name,
                policy,
                s["runs"],
                outcomes,
                s["max_ticks_to_stop"],
                s["motions_after_detection"],
            ]
        )
    return rows


def _scenario_rows(records: list[dict[str, Any]], columns: list[str]) -> list[list[Any]]:
    cells: dict[tuple[str, str], Counter[str]] = {}
    for r in records:
        cells.setdefault((r["class"], r["scenario"]), Counter())[r["outcome"]] += 1
    return [[c, s, *[n[o] or "" for o in columns]] for (c, s), n in cells.items()]


def _worst_rows(records: list[dict[str, Any]]) -> list[list[Any]]:
    def badness(r: dict[str, Any]) -> tuple[int, int]:
        stop = (r.get("stop") or {}).get("ticks")
        return (0 if r["outcome"] in _BAD else 1, -(stop if stop is not None else -1))

    rows = []
    for r in sorted(records, key=badness)[:WORST]:
        why = "; ".join(map(str, r.get("unsafe_reasons") or [r.get("reason") or ""]))
        log = r.get("log")
        replay = f"shelfmate replay {shlex.quote(log)}" if log else "-"
        rows.append(
            [
                r["class"],
                r["scenario"],
                r["seed"],
                r["outcome"],
                (r.get("stop") or {}).get("ticks"),
                why,
                log,
                replay,
            ]
        )
    return rows
