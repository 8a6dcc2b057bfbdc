"""`shelfmate bench recorder` and `shelfmate bench kill` run end to end on tiny inputs.

Their numbers come from real runs (docs/logbook.md); these tests check the plumbing only.
"""

from __future__ import annotations

import json
import subprocess
import sys


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "station.cli", *args], capture_output=True, text=True, check=False
    )


def test_bench_recorder_compares_recording_with_not_recording_in_one_run() -> None:
    r = _run("bench", "recorder", "--ticks", "10", "--rate-hz", "0", "--json")
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert data["off_ms"]["count"] == data["on_ms"]["count"] == 10
    assert data["ticks_in_log"] == 10
    assert data["tick_gaps"] == []
    assert data["log_complete"] is True


def test_bench_kill_reports_loss_readability_and_repairability() -> None:
    r = _run("bench", "kill", "--kills", "1", "--min-s", "0.3", "--max-s", "0.3", "--json")
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    (run,) = data["runs"]
    assert run["readable"] is True
    assert run["repairable"] is True
    assert run["truncated"] is True
    assert run["gaps"] == []
    assert data["lost_ms"]["count"] == 1


def test_bench_kill_bad_input_is_one_line_and_status_2() -> None:
    r = _run("bench", "kill", "--kills", "0")
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1
