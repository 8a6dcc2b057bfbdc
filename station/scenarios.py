"""The paper's three scenarios on the simulated cell, and what is measured in each.

A scenario is a seeded shelf, a scripted person (what they ask, where they
point, how they answer) and a cell configuration. :func:`run_scenario` runs the
tree until the task ends and measures, from the simulator's ground truth (which
the tree never reads): success, collapses, who moved which box, the questions
asked, the makespan (request to done), and the tick durations.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import py_trees

from bt.cell import Cell, CellConfig
from bt.recording import ShiftLog
from bt.runner import Runner
from bt.tree import build_tree
from core.scene import Scene
from hal.factory import DeviceSpec, RigConfig, create_rig
from hal.sim.operator import PersonScript
from logbook.live import LiveView
from logbook.recorder import Recorder, RecorderConfig
from perception.perceive import Perceiver
from plan.graph import removal_set
from plan.pipeline import PlanConfig, measure
from plan.tasks import assist_support, hold_outcome
from plan.timing import robot_times
from sim.generator import generate_scene

SCENARIOS = ("extract", "clear", "assist")
#: A box still on the shelf this far (m) from where it started has collapsed.
COLLAPSE_M = 0.05
#: The scripted person looks at the shelf and says "resume" this long after a stop.
RESUME_AFTER_S = 5.0


@dataclass(frozen=True, kw_only=True)
class Scenario:
    name: str
    seed: int
    scene: Scene
    script: PersonScript
    cell: CellConfig
    #: The ground-truth box the task is about (None: clear the shelf).
    target: int | None
    describe: str = ""
    hal_settings: dict[str, dict[str, Any]] = field(default_factory=dict)


def _rng(seed: int, name: str) -> np.random.Generator:
    return np.random.default_rng([seed, SCENARIOS.index(name)])


def make_scenario(name: str, seed: int, *, boxes: int = 10) -> Scenario:
    """The seeded scenario ``name`` (``extract``, ``clear`` or ``assist``)."""
    if name not in SCENARIOS:
        raise ValueError(f"scenario {name!r} is unknown (allowed: {', '.join(SCENARIOS)})")
    rng = _rng(seed, name)
    if name == "clear":
        scene = generate_scene(seed, boxes)
        script = PersonScript(request="clear the shelf", resume_after_s=RESUME_AFTER_S)
        return Scenario(
            name=name,
            seed=seed,
            scene=scene,
            script=script,
            cell=CellConfig(),
            target=None,
            describe="the person asks to clear the shelf; robot and person share the work",
        )
    for attempt in range(20):
        scene = generate_scene(seed * 100 + attempt if attempt else seed, boxes)
        target = _pick_target(name, scene, rng)
        if target is not None:
            break
    else:
        raise ValueError(f"no {name} target found for seed {seed}")
    if name == "extract":
        by_words = seed % 3 == 0
        colour = scene.box(target).color
        script = PersonScript(
            request=f"the {colour} box" if by_words else "take this one",
            point_at_request=not by_words,
            target=target,
            resume_after_s=RESUME_AFTER_S,
        )
        how = f'says "{script.request}"' + ("" if by_words else " and points")
        return Scenario(
            name=name,
            seed=seed,
            scene=scene,
            script=script,
            cell=CellConfig(),
            target=target,
            describe=f"the person {how} at box {target} (ground truth), which has boxes on it",
        )
    holder = "robot" if seed % 2 == 0 else "human"
    script = PersonScript(
        request="I need this one",
        point_at_request=True,
        target=target,
        resume_after_s=RESUME_AFTER_S,
    )
    return Scenario(
        name=name,
        seed=seed,
        scene=scene,
        script=script,
        cell=CellConfig(extract_kind="assist", holder=holder),
        target=target,
        describe=(
            f"the person points at box {target} (ground truth) with one box on it; "
            f"the {'robot' if holder == 'robot' else 'person'} holds that box while the "
            f"{'person' if holder == 'robot' else 'robot'} takes the target"
        ),
    )


def _pick_target(name: str, scene: Scene, rng: np.random.Generator) -> int | None:
    """A box worth asking for: one that holds others up (extract) or one box (assist)."""
    cfg = PlanConfig()
    brg = measure(scene, cfg.brg)
    reach = robot_times(scene, cfg.timing)
    ids = [b for b in scene.ids() if not math.isinf(reach[b])]
    rng.shuffle(ids)
    for b in ids:
        if name == "extract" and removal_set(brg.graph, b):
            return b
        if name == "assist":
            s = assist_support(brg.graph, b)
            usable = s is not None and not math.isinf(reach[s])
            if usable and hold_outcome(scene, b, s, cfg) <= cfg.brg.move_threshold_m:  # type: ignore[arg-type]
                return b
    return None


@dataclass
class Result:
    """What one run of a scenario measured (ground truth), in the JSON of the demo."""

    scenario: str
    seed: int
    success: bool
    collapses: int
    boxes: dict[str, int]
    questions_asked: int
    makespan_s: float
    ticks: int
    tick_p50_ms: float
    tick_p99_ms: float
    reason: str | None = None
    said: list[str] = field(default_factory=list)
    heard: list[str] = field(default_factory=list)
    work: list[dict[str, Any]] = field(default_factory=list)
    robot_only_s: float | None = None
    human_only_s: float | None = None
    #: Why a comparison run (robot alone, person alone) has no time: it did not succeed.
    comparison_failed: dict[str, str] = field(default_factory=dict)
    log: str | None = None
    #: The boxes counted as collapses: fallen, or still on the shelf but moved.
    collapsed: list[int] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        return {
            "scenario": self.scenario,
            "seed": self.seed,
            "success": self.success,
            "collapses": self.collapses,
            "boxes": self.boxes,
            "questions_asked": self.questions_asked,
            "makespan_s": round(self.makespan_s, 2),
            "robot_only_s": None if self.robot_only_s is None else round(self.robot_only_s, 2),
            "human_only_s": None if self.human_only_s is None else round(self.human_only_s, 2),
            "comparison_failed": self.comparison_failed,
            "ticks": self.ticks,
            "tick_p99_ms": round(self.tick_p99_ms, 2),
            "tick_p50_ms": round(self.tick_p50_ms, 2),
            "reason": self.reason,
            "said": self.said,
            "heard": self.heard,
            "work": self.work,
            "log": self.log,
        }


Hook = Callable[[Cell, Runner], None]


def run_scenario(
    sc: Scenario,
    *,
    perceiver: Perceiver | None = None,
    max_s: float = 600.0,
    hooks: list[Hook] | None = None,
    roles: str | None = None,
    log: Path | None = None,
    live: LiveView | None = None,
    arm: str = "sim",
) -> Result:
    """Run the tree on a fresh simulated cell until the task ends (or ``max_s``).

    With ``log``, every tick, frame and event goes to that MCAP recording; with
    ``live``, to that Foxglove live view too (and the run keeps to the wall clock).
    With ``arm="doosan"`` the arm and cup are the Doosan driver, talking to the shipped
    DRL program on an emulated controller that moves the simulated arm (wall clock).
    """
    cell_cfg = sc.cell if roles is None else replace(sc.cell, roles=roles)
    settings = {k: dict(v) for k, v in sc.hal_settings.items()}
    op = settings.setdefault("operator", {})
    # The camera's noise and calibration error and the arm's calibration error are
    # drawn from the scenario's seed (unless its settings say otherwise).
    rig_cfg = RigConfig(
        operator=DeviceSpec(settings={**op, "script": sc.script}),
        arm=DeviceSpec(settings={"seed": sc.seed, **settings.get("arm", {})}),
        camera=DeviceSpec(settings={"seed": sc.seed, **settings.get("camera", {})}),
        suction=DeviceSpec(settings=settings.get("suction", {})),
    )
    if arm == "doosan":
        rig_cfg = replace(
            rig_cfg,
            arm=DeviceSpec(backend="doosan-emulated", settings={"seed": sc.seed}),
            suction=DeviceSpec(backend="doosan"),
        )
    elif arm != "sim":
        raise ValueError(f"arm must be sim or doosan, got {arm!r}")
    start = {b.id: np.asarray(b.position) for b in sc.scene.boxes}
    with create_rig(rig_cfg, scene=sc.scene) as rig:
        cell = Cell(rig, cell_cfg, perceiver)
        tree = build_tree(cell)
        runner = Runner(cell, tree, paced=live is not None)
        recorder = None
        if log is not None:
            meta = {"scenario": sc.name, "seed": str(sc.seed), "roles": cell_cfg.roles}
            recorder = Recorder(
                RecorderConfig(path=log, overwrite=True, metadata=meta, color_format="png")
            )
        shift_log = ShiftLog(cell, recorder, live)
        runner.add_handler(shift_log)
        try:
            for hook in hooks or []:
                hook(cell, runner)
            stats = runner.run(lambda: cell.outcome is not None, max_s=max_s)
            runtime = rig.runtime
            assert runtime is not None
            departures = list(runtime.departures)
            remaining = {
                b: np.asarray(runtime.world.pose(b).position_m) for b in runtime.world.box_ids()
            }
            op_state = rig.operator.state()
            events = shift_log.events
        except BaseException:
            shift_log.close()
            raise
        finally:
            cell.close()
            py_trees.blackboard.Blackboard.clear()
    collapsed = _collapsed(departures, remaining, start)
    collapses = len(collapsed)
    outcome = cell.outcome or {"state": "timeout", "reason": f"no end within {max_s:.0f} s"}
    gone = {d.box_id for d in departures if d.by in ("robot", "person")}
    done = not remaining if sc.target is None else sc.target in gone
    t_request = sc.script.request_at_s
    t_end = float(outcome.get("t_s", max_s))
    said = [u.text for u in op_state.told]
    heard = [e[1]["text"] for e in events if e[0] == "/dialogue" and e[1]["kind"] == "heard"]
    work = [e[1] for e in events if e[0] == "/work"]
    result = Result(
        scenario=sc.name,
        seed=sc.seed,
        success=bool(outcome["state"] == "succeeded" and done and collapses == 0),
        collapses=collapses,
        boxes={
            "robot": sum(1 for d in departures if d.by == "robot"),
            "human": sum(1 for d in departures if d.by == "person"),
        },
        questions_asked=cell.questions_asked,
        makespan_s=t_end - t_request,
        ticks=stats.ticks,
        tick_p50_ms=stats.p(50),
        tick_p99_ms=stats.p(99),
        reason=outcome.get("reason") or _shortfall(sc, done, remaining, collapses),
        said=said,
        heard=heard,
        work=work,
        log=str(recorder.segments[0]) if recorder is not None and recorder.segments else None,
        collapsed=collapsed,
    )
    summary = {k: v for k, v in result.to_json().items() if k not in ("said", "heard", "work")}
    shift_log.close({"t_s": t_end, "scenario": sc.name, "seed": sc.seed, "summary": summary})
    return result


def _collapsed(
    departures: list[Any], remaining: dict[int, Any], start: dict[int, Any]
) -> list[int]:
    """Boxes that fell, and boxes still on the shelf that moved more than COLLAPSE_M."""
    fell = {d.box_id for d in departures if d.by == "fell"}
    moved = {b for b, p in remaining.items() if float(np.linalg.norm(p - start[b])) > COLLAPSE_M}
    return sorted(fell | moved)


def _shortfall(sc: Scenario, done: bool, remaining: dict[int, Any], collapses: int) -> str | None:
    """Why a run the tree ended as succeeded is not a success (None when it is one)."""
    if not done:
        if sc.target is None:
            return f"the tree finished, but {len(remaining)} boxes are still on the shelf"
        return f"the tree finished, but box {sc.target} (the one meant) is still on the shelf"
    return f"{collapses} collapses" if collapses else None


def run_demo(
    name: str,
    seed: int,
    *,
    perceiver: Perceiver | None = None,
    compare: bool = True,
    boxes: int = 10,
    log: Path | None = None,
    live: LiveView | None = None,
    arm: str = "sim",
) -> Result:
    """A scenario; for ``clear``, also the same seed robot-only and human-only."""
    perceiver = perceiver or Perceiver()
    sc = make_scenario(name, seed, boxes=boxes)
    result = run_scenario(sc, perceiver=perceiver, log=log, live=live, arm=arm)
    if name == "clear" and compare:
        # A comparison run that failed ended early: its time is not the time to clear
        # the shelf alone (the person alone cannot hold a box while taking another).
        alone_s: dict[str, float] = {}
        for roles in ("robot", "human"):
            alone = run_scenario(sc, perceiver=perceiver, roles=roles, arm=arm)
            if alone.success:
                alone_s[roles] = alone.makespan_s
            else:
                result.comparison_failed[roles] = alone.reason or "did not succeed"
        result.robot_only_s, result.human_only_s = alone_s.get("robot"), alone_s.get("human")
    return result
