"""Review and HTML report on complete, truncated and gappy logs."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import py_trees
import pytest

from logbook import topics
from logbook.recorder import Recorder, RecorderConfig
from logbook.report import render_html, write_html
from logbook.review import review, tick_gaps
from tests.logbook.shift import write_shift


@pytest.fixture(autouse=True)
def _fresh_blackboard() -> None:
    py_trees.blackboard.Blackboard.clear()


def test_review_of_a_complete_shift_reports_what_happened(tmp_path: Path) -> None:
    write_shift(tmp_path, ticks=60)
    d = review(tmp_path / "shift").data
    assert d["log"]["complete"]
    assert not d["log"]["truncated"]
    assert d["shift"]["scenario"] == "synthetic"
    assert d["tasks"]["count"] == 1
    (task,) = d["tasks"]["items"]
    assert (task["outcome"], task["requested_s"], task["started_s"]) == ("succeeded", 0.2, 0.6)
    assert task["duration_s"] == pytest.approx(3.4)
    assert d["boxes"]["robot"]["extracted"] == [1]
    assert d["boxes"]["human"]["extracted"] == [3]
    assert d["collapses"] == {"count": 0, "from_faults": 0, "from_summary": 0}
    assert [q["text"] for q in d["questions"]] == ["Do you mean box 1 or box 3?"]
    faults = {f["kind"]: f for f in d["faults"]["items"]}
    assert faults["stale_frame"]["ended"] == "cleared"
    assert faults["stale_frame"]["duration_s"] == pytest.approx(0.2)
    assert faults["estop"]["ended"] == "open"
    ticks = d["ticks"]
    assert (ticks["count"], ticks["first"], ticks["last"], ticks["gaps"]) == (60, 1, 60, [])
    assert ticks["duration_ms"]["p99"] >= ticks["duration_ms"]["p50"] > 0
    assert ticks["rate_hz"] == pytest.approx(10.0)
    assert d["latency_ms"]["llm"]["p50"] == 2900.0
    assert d["latency_ms"]["stt"]["p50"] == 310.0
    (plan,) = d["plans"]
    assert plan["frame_t_s"] == 0.5  # the colour frame nearest before the plan at 0.6 s
    assert plan["scene_t_s"] == 0.2
    assert plan["schedule"]["makespan_s"] == 3.3


def test_html_report_is_self_contained(tmp_path: Path) -> None:
    write_shift(tmp_path, ticks=60)
    out = write_html(review(tmp_path), tmp_path / "report.html")
    text = out.read_text()
    assert "http" not in text  # no asset, font or script from the network
    assert not re.search(r"""(src|href)\s*=\s*["'](?!data:)""", text)
    assert len(re.findall(r'src="data:image/png;base64,', text)) == 2  # timeline, BRG
    assert 'src="data:image/jpeg;base64,' in text  # the camera at the decision
    assert "Do you mean box 1 or box 3?" in text
    assert "This log is truncated" not in text


def test_review_of_a_truncated_log_says_so(tmp_path: Path) -> None:
    shift = write_shift(tmp_path / "full", ticks=60, chunk_size_bytes=4096)
    data = shift.recorder.segments[0].read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    r = review(cut)
    assert r.data["log"]["truncated"]
    assert 0 < r.data["ticks"]["count"] < 60
    assert r.data["ticks"]["gaps"] == []
    text = render_html(r)
    assert "id='truncated'" in text
    assert "This log is truncated" in text
    assert "http" not in text


def test_tick_gaps_are_found() -> None:
    assert tick_gaps([1, 2, 3]) == []
    assert tick_gaps([2, 3, 7, 8, 10]) == [[1, 1], [4, 6], [9, 9]]


def test_review_reports_gaps_in_recorded_tick_numbers(tmp_path: Path) -> None:
    with Recorder(RecorderConfig(path=tmp_path, stem="s")) as rec:
        for n in (1, 2, 5, 6):
            payload: topics.TickPayload = {
                "tick": n,
                "t_s": n / 10,
                "duration_ms": 1.0,
                "status": "RUNNING",
                "nodes": [],
            }
            rec.write(topics.TICK, payload, n / 10)
    ticks = review(rec.stem_path).data["ticks"]
    assert ticks["gaps"] == [[3, 4]]
    assert ticks["missing"] == 2


def test_review_cli_prints_one_json_object_and_writes_the_report(tmp_path: Path) -> None:
    write_shift(tmp_path, ticks=20)
    html = tmp_path / "r.html"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "station.cli",
            "review",
            str(tmp_path / "shift"),
            "--json",
            "--html",
            str(html),
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert data["ticks"]["count"] == 20
    assert data["html"] == str(html)
    assert html.exists()


def test_review_cli_bad_path_is_one_line_and_status_2(tmp_path: Path) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "station.cli", "review", str(tmp_path / "nothing.mcap")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1
    assert "nothing" in r.stderr
