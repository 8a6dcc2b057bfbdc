"""A demo's MCAP log: every tick, the channels, a review, and a replay that reproduces it."""

from __future__ import annotations

from pathlib import Path

import pytest

from logbook.reader import LogReader
from logbook.replay import Recording
from logbook.review import review
from perception.perceive import Perceiver
from station.replay import replay
from station.scenarios import Result, make_scenario, run_scenario

CHANNELS = {
    "/bt/tree",
    "/bt/tick",
    "/bt/blackboard",
    "/hal/camera/color",
    "/hal/camera/depth",
    "/hal/camera/info",
    "/hal/arm/command",
    "/hal/arm/state",
    "/hal/suction",
    "/hal/operator",
    "/perception/scene",
    "/perception/scene_json",
    "/plan/brg",
    "/plan/schedule",
    "/dialogue",
    "/task",
    "/work",
    "/shift",
    "/cell/config",
}


@pytest.fixture(scope="module")
def demo_log(tmp_path_factory: pytest.TempPathFactory, perceiver: Perceiver) -> tuple[Path, Result]:
    path = tmp_path_factory.mktemp("logs") / "assist.mcap"
    result = run_scenario(make_scenario("assist", 1), perceiver=perceiver, log=path)
    assert result.log is not None
    return Path(result.log), result


def test_demo_log_has_every_tick_and_the_channels(demo_log: tuple[Path, Result]) -> None:
    path, result = demo_log
    ticks = [m.payload["tick"] for m in LogReader(path, topics=["/bt/tick"])]
    assert ticks == list(range(1, result.ticks + 1))  # ticks in the log = ticks run, no gap
    topics = {m.topic for m in LogReader(path)}
    assert topics >= CHANNELS


def test_review_of_a_demo_log_counts_its_work(demo_log: tuple[Path, Result]) -> None:
    path, result = demo_log
    r = review(path).data
    assert r["ticks"]["count"] == result.ticks
    assert r["ticks"]["gaps"] == []
    assert r["collapses"]["count"] == 0
    assert r["log"]["complete"] is True


def test_replay_reproduces_every_decision(
    demo_log: tuple[Path, Result], perceiver: Perceiver
) -> None:
    path, _ = demo_log
    out = replay(path, perceiver=perceiver)
    assert out["diverged"] is False, out["first_divergence"]
    assert out["reproduced"] == 1.0
    assert out["decisions_recorded"] >= 5


def test_replay_reports_a_divergence_when_an_answer_is_altered(
    demo_log: tuple[Path, Result], perceiver: Perceiver
) -> None:
    path, _ = demo_log

    def say_no(rec: Recording) -> None:
        rec.heard = [(t, "no" if text == "yes" else text) for t, text in rec.heard]

    out = replay(path, perceiver=perceiver, alter=say_no)
    assert out["diverged"] is True
    assert out["first_divergence"]["recorded"] != out["first_divergence"]["replayed"]
