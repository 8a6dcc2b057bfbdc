"""The benchmark commands run end to end on tiny inputs (their numbers come from real runs)."""

from __future__ import annotations

import json
import subprocess
import sys


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "station.cli", *args], capture_output=True, text=True, check=False
    )


def test_bench_plan_compares_naive_and_fast_and_the_makespans() -> None:
    r = _run("bench", "plan", "--sizes", "5", "--seeds", "1", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    row = out["stacks"][0]
    assert row["boxes"] == 5
    assert row["identical_edges"] is True
    assert row["naive_sim_s"] > row["fast_sim_s"]  # simulated seconds, not wall time
    assert row["makespan_s"] <= row["human_only_s"] <= row["robot_only_s"]
    assert out["summary"]["all_edges_identical"] is True
    assert row["optimal_proven"] is True  # 5 boxes: HiGHS proves it at once
    # not T*: with robot times that differ per box the optimum can beat it
    assert row["optimal_lower_bound_s"] <= row["optimal_s"] <= row["makespan_s"]
    assert row["makespan_over_optimal"] >= 1.0


def test_bench_plan_refuses_a_negative_time_limit() -> None:
    r = _run("bench", "plan", "--sizes", "5", "--seeds", "1", "--optimal-time-limit", "-1")
    assert r.returncode == 2
    assert "--optimal-time-limit" in r.stderr


def test_bench_collapses_executes_plans_in_the_ground_truth() -> None:
    r = _run("bench", "collapses", "--stacks", "2", "--workers", "1", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["stacks"] == 2
    assert out["removals"] == 15  # seeds 1000 and 1001: 5 and 10 boxes
    assert out["collapses"] == 0


def test_bench_rejects_a_bad_count() -> None:
    r = _run("bench", "collapses", "--stacks", "0")
    assert r.returncode == 2
    assert "--stacks must be >= 1" in r.stderr


def test_bench_plan_compares_each_mode_with_naive_and_classifies_the_edges() -> None:
    r = _run(
        "bench", "plan", "--sizes", "5,10", "--stacks", "2", "--first-seed", "2000",
        "--modes", "naive,static,hybrid", "--optimal-time-limit", "0", "--json",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert [(s["seed"], s["boxes"]) for s in out["stacks"]] == [(2000, 5), (2001, 10)]
    for row in out["stacks"]:
        assert row["reference"] == "naive"
        static = row["modes"]["static"]
        assert static["simulations"] == 0
        assert static["missed_support"] == []
        assert {"only_reference", "only_mode", "falls_disagree", "seconds"} <= static.keys()
    summary = out["summary"]["modes"]["static"]
    assert summary["missed_support"] == 0
    assert summary["boxes_10"]["speedup_on_naive"] > 1


def test_bench_plan_refuses_an_unknown_mode() -> None:
    r = _run("bench", "plan", "--sizes", "5", "--modes", "fast,statics")
    assert r.returncode == 2
    assert "statics" in r.stderr


def test_bench_collapses_executes_static_plans_in_the_ground_truth() -> None:
    r = _run("bench", "collapses", "--stacks", "2", "--workers", "1", "--mode", "static", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["mode"] == "static"
    assert out["removals"] == 15
    assert out["collapses"] == 0


def test_the_cli_offers_every_brg_mode() -> None:
    from sim.brg import MODES
    from station.commands.plan import BRG_MODES

    assert sorted(BRG_MODES) == sorted(MODES)
