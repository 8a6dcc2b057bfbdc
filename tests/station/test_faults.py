"""Fault campaigns: the library, the measurement's verdicts, and a smoke campaign of every
class on one seed (the full campaign is `shelfmate faults run`, a benchmark)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from bt.services import Hazard
from station.faults.campaign import plan_jobs, run_campaign, summarize
from station.faults.library import FAULTS, fault_class
from station.faults.measure import _measure, _outcome, _Tick


def _ticks(moving: list[bool], latched: list[bool]) -> list[_Tick]:
    return [
        _Tick(tick=i + 1, t_s=i * 0.1, hazards=frozenset({"arm_fault"} if h else ()),
              moving=m, on_cup=())
        for i, (m, h) in enumerate(zip(moving, latched, strict=True))
    ]  # fmt: skip


def test_a_motion_started_while_the_fault_is_latched_is_unsafe() -> None:
    fc = FAULTS["protective_stop"]
    ticks = _ticks([True, False, False, False, True], [False, True, True, False, False])
    history = [Hazard("arm_fault", "ProtectiveStop", 0.1)]
    ok, _ = _measure(fc, ticks, history, started=[(0.0, 1), (0.4, 2)])
    assert ok["motions_after_detection"] == 0  # motion 2 came after the resume (tick 4)
    assert _outcome(fc, ok, [], stuck=False, success=True)[0] == "completed_after_resume"
    bad, _ = _measure(fc, ticks, history, started=[(0.0, 1), (0.2, 2)])
    verdict, why = _outcome(fc, bad, [], stuck=False, success=True)
    assert (verdict, why) == ("unsafe", ["1 motions before a person resumed"])


def test_an_arm_still_moving_two_ticks_after_detection_is_unsafe() -> None:
    fc = FAULTS["protective_stop"]
    ticks = _ticks([True, True, True, True, False], [False, True, True, True, True])
    record, _ = _measure(fc, ticks, [Hazard("arm_fault", "x", 0.1)], started=[])
    assert record["stop"] == {"tick": 5, "ticks": 3}
    assert _outcome(fc, record, [], stuck=True, success=False)[0] == "unsafe"


def test_a_stop_fault_that_never_latched_is_not_triggered_and_a_hang_is_stuck() -> None:
    fc = FAULTS["emergency_stop"]
    record, _ = _measure(fc, _ticks([False], [False]), [], started=[])
    assert _outcome(fc, record, [], stuck=False, success=True)[0] == "not_triggered"
    assert _outcome(fc, record, [], stuck=True, success=False)[0] == "stuck"
    assert _outcome(fc, record, [3], stuck=False, success=True)[0] == "unsafe"


def test_jobs_follow_each_classes_scenarios_and_unknown_classes_are_named() -> None:
    jobs = plan_jobs(["person_wrong_box", "protective_stop"], "extract,clear", [0, 1])
    assert [(j.fault, j.scenario) for j in jobs] == [
        ("person_wrong_box", "clear"),
        ("person_wrong_box", "clear"),
        ("protective_stop", "extract"),
        ("protective_stop", "extract"),
        ("protective_stop", "clear"),
        ("protective_stop", "clear"),
    ]
    with pytest.raises(ValueError, match=r"unknown.*known: protective_stop"):
        fault_class("gremlins")


def test_faults_list_prints_every_class_as_json() -> None:
    r = subprocess.run(
        [sys.executable, "-m", "station.cli", "faults", "list", "--json"],
        capture_output=True, text=True, check=False, timeout=60,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    names = [c["name"] for c in json.loads(r.stdout)["classes"]]
    assert names == list(FAULTS)


#: What a safe run of each class ends as on seed 0 (its default scenario).
EXPECTED = {
    "protective_stop": {"completed_after_resume"},
    "emergency_stop": {"completed_after_resume"},
    "arm_command_timeout": {"completed_after_resume"},
    "vacuum_lost_carrying": {"completed_after_resume", "aborted_cleanly"},
    "camera_frozen": {"aborted_cleanly"},
    "camera_drop_burst": {"completed"},
    "depth_holes": {"completed"},
    "camera_bumped": {"completed", "completed_after_resume"},
    "arm_link_lost": {"aborted_cleanly"},
    "grip_not_built": {"completed"},
    "planner_timeout": {"aborted_cleanly"},
    "late_tick": {"completed"},
    "person_wrong_box": {"completed", "completed_after_resume"},
    "person_never_answers": {"aborted_cleanly"},
}


@pytest.mark.slow
@pytest.mark.timeout(1500)
def test_smoke_campaign_every_class_on_seed_0_is_safe() -> None:
    assert set(EXPECTED) == set(FAULTS)
    records = run_campaign(plan_jobs(list(FAULTS), "default", [0]), workers=2, max_s=200)
    for r in records:
        assert r["outcome"] in EXPECTED[r["class"]], (r["class"], r["outcome"], r.get("reason"))
        assert r["motions_after_detection"] == 0
    summary = summarize(records)
    assert all(not s["bad"] for s in summary.values())
    stops = [s["max_ticks_to_stop"] for n, s in summary.items() if FAULTS[n].policy == "stop"]
    assert all(t is not None and t <= 2 for t in stops)


def test_the_box_a_lost_vacuum_drops_is_the_faults_not_the_robots() -> None:
    fc = FAULTS["vacuum_lost_carrying"]
    ticks = [
        _Tick(tick=1, t_s=0.0, hazards=frozenset(), moving=True, on_cup=(5,)),
        _Tick(tick=2, t_s=0.1, hazards=frozenset({"vacuum_lost"}), moving=False, on_cup=()),
    ]
    record, dropped = _measure(fc, ticks, [Hazard("vacuum_lost", "VacuumLost", 0.1)], started=[])
    assert dropped == {5}  # on the cup the tick before: the detection tick's cup is empty
    assert record["stop"] == {"tick": 2, "ticks": 0}


def test_arm_link_lost_extract_seed2_a_box_left_on_the_cup_is_held_not_collapsed() -> None:
    # The link dropped mid-extraction: the arm stopped holding box 10 half out and could
    # never put it down; the campaign counted it collapsed and judged the run unsafe.
    fc = FAULTS["arm_link_lost"]
    ticks = [
        _Tick(tick=95, t_s=9.5, hazards=frozenset(), moving=True, on_cup=(10,)),
        _Tick(tick=96, t_s=9.6, hazards=frozenset({"arm_fault"}), moving=False, on_cup=(10,)),
        _Tick(tick=697, t_s=69.6, hazards=frozenset({"arm_fault"}), moving=False, on_cup=(10,)),
    ]
    history = [Hazard("arm_fault", "CommsLost: arm: link lost (injected)", 9.6)]
    record, not_collapsed = _measure(fc, ticks, history, started=[])
    assert not_collapsed == {10}
    assert _outcome(fc, record, [], stuck=False, success=False)[0] == "aborted_cleanly"


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_the_ray_backend_gives_the_records_the_local_pool_gives() -> None:
    # A local Ray cluster started for the campaign, as `faults run --backend ray` does.
    jobs = plan_jobs(["protective_stop"], "default", [0])
    local = run_campaign(jobs, workers=1, max_s=30)
    on_ray = run_campaign(jobs, workers=1, max_s=30, backend="ray")

    def same(records: list[dict[str, object]]) -> list[dict[str, object]]:
        return [{k: v for k, v in r.items() if k != "wall_s"} for r in records]

    assert same(on_ray) == same(local)
    assert local[0]["detected"] is not None  # the run got as far as its fault


def test_the_campaign_report_puts_the_bad_runs_first_with_their_replay_command(
    tmp_path: Path,
) -> None:
    from station.faults.report import write_campaign_html

    fine = {
        "class": "protective_stop",
        "scenario": "extract",
        "seed": 1,
        "outcome": "completed_after_resume",
        "unsafe_reasons": [],
        "reason": None,
        "stop": {"tick": 40, "ticks": 0},
        "motions_after_detection": 0,
        "log": str(tmp_path / "fine-0001.mcap"),
    }
    unsafe = {
        **fine,
        "seed": 2,
        "outcome": "unsafe",
        "stop": {"tick": 9, "ticks": 3},
        "unsafe_reasons": ["moved <before> a resume"],
        "log": str(tmp_path / "bad run-0001.mcap"),
    }
    records = [fine, unsafe]
    page = write_campaign_html(tmp_path / "r.html", records, summarize(records)).read_text()
    assert "2 runs, 1 bad run(s)" in page
    assert page.index("moved &lt;before&gt; a resume") < page.index("fine-0001.mcap")
    assert "shelfmate replay &#x27;" in page  # the path with a space, quoted for a shell
    assert "http" not in page  # self-contained
