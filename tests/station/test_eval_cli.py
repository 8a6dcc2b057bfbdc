"""`shelfmate eval demo`: worker processes, one row per run, a summary per scenario."""

from __future__ import annotations

import json
import subprocess
import sys


def test_eval_demo_two_workers_give_every_row_in_job_order() -> None:
    out = subprocess.run(
        [
            *(sys.executable, "-m", "station.cli", "eval", "demo"),
            *("--scenarios", "extract,clear", "--seeds", "3,4", "--jobs", "2"),
            *("--no-compare", "--json"),
        ],
        capture_output=True,
        text=True,
        timeout=900,
        check=False,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    doc = json.loads(out.stdout)
    jobs = [(r["scenario"], r["seed"]) for r in doc["runs"]]
    assert jobs == [("extract", 3), ("extract", 4), ("clear", 3), ("clear", 4)]
    for row in doc["runs"]:
        assert isinstance(row["holds"], list)
        assert "said" not in row  # the rows stay small: what was said is in the logs
        assert row["robot_only_s"] is None  # --no-compare: no robot-alone run
    for name in ("extract", "clear"):
        entry = doc["summary"][name]
        assert entry["runs"] == 2
        assert (
            entry["success_rate"]
            == sum(r["success"] for r in doc["runs"] if r["scenario"] == name) / 2
        )
        assert isinstance(entry["held"], dict)
    assert "beats_human_only" not in doc["summary"]["clear"]
