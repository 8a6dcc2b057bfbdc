"""Plans the robot can execute: steps for each agent, with their prerequisites.

A task (extract a box, clear the shelf, extract with a hold) becomes an
:class:`ExecPlan`: an ordered list of :class:`Step`\\ s, each done by the robot or
the person, each listing the steps that must be finished before it may start
(the BRG's precedence: a box comes off only after every box it holds up; in a
shared clearing also the schedule's order of two tasks too close to run side by
side, see :func:`_schedule_order`). :func:`make_plan` is a plain function of
plain values, so it runs in a worker process and its result is logged as JSON.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import networkx as nx

from core.scene import Scene
from plan.graph import CycleError, PlanError, removal_set, safe_sequence, top_first
from plan.pipeline import Brg, PlanConfig, measure, plan_clearing
from plan.schedule import Schedule, ScheduleError, side_by_side
from plan.timing import robot_times
from sim.twin import Twin

KINDS = ("extract", "clear", "assist")
ROLES = ("shared", "robot", "human")


@dataclass(frozen=True)
class Step:
    """One thing one agent does: ``extract``, ``hold`` or ``release`` a box."""

    step_id: int
    agent: str  # "robot" | "human"
    action: str  # "extract" | "hold" | "release"
    box: int
    after: tuple[int, ...] = ()

    def to_json(self) -> dict[str, Any]:
        return {
            "step": self.step_id,
            "agent": self.agent,
            "action": self.action,
            "box": self.box,
            "after": list(self.after),
        }


@dataclass(frozen=True, kw_only=True)
class PlanRequest:
    """What to plan. ``roles``: who may work (shared, robot only, person only)."""

    scene: Scene
    kind: str
    target: int | None = None
    roles: str = "shared"
    #: For assist: who holds the support box ("robot" or "human").
    holder: str = "robot"
    config: PlanConfig = field(default_factory=PlanConfig)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise PlanError(f"plan kind {self.kind!r} is unknown (allowed: {', '.join(KINDS)})")
        if self.roles not in ROLES:
            raise PlanError(f"roles {self.roles!r} is unknown (allowed: {', '.join(ROLES)})")
        if self.kind != "clear" and self.target is None:
            raise PlanError(f"a {self.kind} plan needs a target box")


@dataclass(frozen=True, kw_only=True)
class ExecPlan:
    """Steps to execute and what the robot can say about them."""

    kind: str
    target: int | None
    steps: tuple[Step, ...]
    sequence: tuple[int, ...]
    support: tuple[int, ...] = ()
    edges: tuple[tuple[int, int], ...] = ()
    schedule: tuple[dict[str, Any], ...] = ()
    makespan_s: float = 0.0
    robot_only_s: float = 0.0
    human_only_s: float = 0.0
    why: str = ""
    seconds: float = 0.0

    def boxes_of(self, agent: str, action: str = "extract") -> list[int]:
        return [s.box for s in self.steps if s.agent == agent and s.action == action]

    def to_json(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "target": self.target,
            "steps": [s.to_json() for s in self.steps],
            "sequence": list(self.sequence),
            "support": list(self.support),
            "edges": [list(e) for e in self.edges],
            "schedule": list(self.schedule),
            "makespan_s": round(self.makespan_s, 2),
            "robot_only_s": round(self.robot_only_s, 2),
            "human_only_s": round(self.human_only_s, 2),
            "why": self.why,
        }


def _extract_steps(
    g: nx.DiGraph,
    order: list[int],
    owner: dict[int, str],
    first_id: int = 0,
    *,
    also_after: dict[int, set[int]] | None = None,
) -> list[Step]:
    """Extraction steps in ``order``; each waits for the boxes it holds up (and for the
    boxes in ``also_after``, by box)."""
    ids = {b: first_id + i for i, b in enumerate(order)}
    extra = also_after or {}
    return [
        Step(
            ids[b],
            owner[b],
            "extract",
            b,
            tuple(sorted(ids[s] for s in set(g.successors(b)) | extra.get(b, set()) if s in ids)),
        )
        for b in order
    ]


def _schedule_order(scene: Scene, schedule: Schedule, min_gap_m: float) -> dict[int, set[int]]:
    """For each box, the other agent's box just before it that is too close to share time with.

    The schedule decided who goes first where the separation rule keeps the two
    apart (the person clears a column while the robot waits for it). Executed
    greedily, the agent that happens to be free first would take its next box
    and make the other wait, which the schedule avoided; keeping these pairs in
    the schedule's order executes its plan, whatever the real durations.
    """
    tasks = sorted(schedule.tasks, key=lambda t: (t.start_s, t.box))
    after: dict[int, set[int]] = {}
    for i, t in enumerate(tasks):
        box = scene.box(t.box)
        for o in reversed(tasks[:i]):
            if o.agent != t.agent and side_by_side(box, scene.box(o.box), min_gap_m):
                after[t.box] = {o.box}  # the other's lane runs in order: the last one is enough
                break
    return after


def _owner(boxes: list[int], robot_s: dict[int, float], person_only: bool) -> dict[int, str]:
    """The robot takes each box it can reach, unless the person works alone."""
    if person_only:
        return dict.fromkeys(boxes, "human")
    return {b: "human" if math.isinf(robot_s[b]) else "robot" for b in boxes}


def _why(g: nx.DiGraph, order: list[int]) -> str:
    reasons = []
    for b in order:
        holds = sorted(s for s in g.successors(b) if s in order)
        if holds:
            reasons.append(
                f"box {b} holds up box{'es' if len(holds) > 1 else ''} {', '.join(map(str, holds))}"
            )
    if not reasons:
        return "no box rests on another here, so any order is safe"
    more = len(reasons) - 3
    said = "; ".join(reasons[:3]) + (f"; and {more} more like that" if more > 0 else "")
    return said + ", so those come off first"


def _edges(brg: Brg) -> tuple[tuple[int, int], ...]:
    return tuple(sorted((int(a), int(b)) for a, b in brg.graph.edges))


def plan_extract(req: PlanRequest, brg: Brg) -> ExecPlan:
    assert req.target is not None
    order = safe_sequence(brg.graph, req.target, top_first(req.scene))
    # The robot takes the sequence, the person only what the arm cannot reach.
    robot_s = robot_times(req.scene, req.config.timing)
    owner = _owner(order, robot_s, person_only=req.roles == "human")
    return ExecPlan(
        kind="extract",
        target=req.target,
        steps=tuple(_extract_steps(brg.graph, order, owner)),
        sequence=tuple(order),
        edges=_edges(brg),
        why=_why(brg.graph, order),
    )


def plan_clear(req: PlanRequest, brg: Brg) -> ExecPlan:
    clearing = plan_clearing(req.scene, req.config, brg)
    chosen: Schedule = {
        "shared": clearing.schedule,
        "robot": clearing.robot_only,
        "human": clearing.human_only,
    }[req.roles]
    tasks = sorted(chosen.tasks, key=lambda t: (t.start_s, t.box))
    order = [t.box for t in tasks]
    owner = {t.box: t.agent for t in tasks}
    crossing = _schedule_order(req.scene, chosen, req.config.schedule.min_gap_m)
    return ExecPlan(
        kind="clear",
        target=None,
        steps=tuple(_extract_steps(brg.graph, order, owner, also_after=crossing)),
        sequence=tuple(clearing.sequence),
        edges=_edges(brg),
        schedule=tuple(t.to_json() for t in tasks),
        makespan_s=chosen.makespan_s,
        robot_only_s=clearing.robot_only.makespan_s,
        human_only_s=clearing.human_only.makespan_s,
        why=_why(brg.graph, clearing.sequence),
    )


def hold_outcome(scene: Scene, target: int, support: int, config: PlanConfig) -> float:
    """Largest displacement (m) of any box, the held one included, while ``support`` is
    held and ``target`` is pulled out from under or beside it."""
    with Twin(scene, config.brg.twin) as twin:
        during, _ = twin.extract_holding(
            target, support, max_s=config.brg.max_s, speed_mps=config.brg.extract_speed_mps
        )
    return max(during.displacement_m.values(), default=0.0)


def assist_support(g: nx.DiGraph, target: int) -> int | None:
    """The box to hold while ``target`` comes out: the one box that depends on it, when
    nothing depends on that box in turn; None when one hold is not enough."""
    related = removal_set(g, target)
    if len(related) != 1:
        return None
    (support,) = related
    return support if not removal_set(g, support) else None


def plan_assist(req: PlanRequest, brg: Brg) -> ExecPlan:
    """Hold the box resting on the target while it comes out, then take the held box away.

    Falls back to the safe sequence when no single hold keeps the shelf still in the twin.
    """
    assert req.target is not None
    support = assist_support(brg.graph, req.target)
    if support is not None:
        moved = hold_outcome(req.scene, req.target, support, req.config)
        if moved <= req.config.brg.move_threshold_m:
            return _assist_steps(req, brg, support, moved)
    plan = plan_extract(req, brg)
    why = "no single hold keeps the shelf still, so I take the boxes above it off first"
    return replace(plan, kind="assist", why=why)


def _assist_steps(req: PlanRequest, brg: Brg, support: int, moved_m: float) -> ExecPlan:
    assert req.target is not None
    holder = req.holder
    taker = "human" if holder == "robot" else "robot"
    steps = (
        Step(0, holder, "hold", support),
        Step(1, taker, "extract", req.target, (0,)),
        Step(2, holder, "extract", support, (1,)),
    )
    who = "I hold" if holder == "robot" else "you hold"
    return ExecPlan(
        kind="assist",
        target=req.target,
        steps=steps,
        sequence=(req.target, support),
        support=(support,),
        edges=_edges(brg),
        why=(
            f"box {support} rests on box {req.target}; while {who} box {support}, "
            f"box {req.target} comes out and nothing moves more than "
            f"{max(moved_m, 0.001) * 1000:.0f} mm in the simulation; then box {support} "
            "comes off"
        ),
    )


def make_plan(req: PlanRequest) -> ExecPlan:
    """Measure the BRG of the scene and plan the request (runs in a worker process)."""
    t0 = time.perf_counter()
    if not req.scene.boxes:
        return ExecPlan(kind=req.kind, target=req.target, steps=(), sequence=())
    brg = measure(req.scene, req.config.brg)
    try:
        if req.kind == "clear":
            plan = plan_clear(req, brg)
        elif req.kind == "extract":
            plan = plan_extract(req, brg)
        else:
            plan = plan_assist(req, brg)
    except CycleError as e:
        raise PlanError(f"no collapse-free order: {e}") from e
    except ScheduleError as e:  # an agent cannot reach a box (robot-only comparison too)
        raise PlanError(str(e)) from e
    return replace(plan, seconds=time.perf_counter() - t0)
