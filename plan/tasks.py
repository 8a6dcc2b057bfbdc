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
from plan.graph import CycleError, PlanError, removal_set, top_first
from plan.holds import HeldOrder, Hold, assign_holders, order_with_holds, window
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
    *,
    also_after: dict[int, set[int]] | None = None,
    holds: tuple[Hold, ...] = (),
) -> list[Step]:
    """Extraction steps in ``order``; each waits for the boxes it holds up (and for the
    boxes in ``also_after``, by box). A held box gets a hold step by its owner just
    before the first removal of its window; every box of the window, and the held box's
    own removal (by the holder), wait for it."""
    opens = {window(h, order)[0]: h for h in holds}
    needs = {b: h.box for h in holds for b in (*window(h, order), h.box)}
    seq: list[tuple[str, int]] = []
    for b in order:
        if b in opens:
            seq.append(("hold", opens[b].box))
        seq.append(("extract", b))
    ids = {x: i for i, x in enumerate(seq)}
    extra = also_after or {}
    steps = []
    for (action, b), i in ids.items():
        if action == "hold":
            steps.append(Step(i, owner[b], "hold", b))
            continue
        boxes = set(g.successors(b)) | extra.get(b, set())
        after = {ids[("extract", x)] for x in boxes if ("extract", x) in ids}
        if b in needs:
            after.add(ids[("hold", needs[b])])
        steps.append(Step(i, owner[b], "extract", b, tuple(sorted(after))))
    return steps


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


_NOTHING_RESTS = "no box rests on another here, so any order is safe"


def _why(g: nx.DiGraph, order: list[int], held: tuple[Hold, ...] = ()) -> str:
    """Which boxes hold up which (the boxes of a held group hold each other up: said
    apart, by :func:`_hold_why`)."""
    group = {b: h.box for h in held for b in h.group}
    reasons = []
    for b in order:
        holds = sorted(
            s
            for s in g.successors(b)
            if s in order and (b not in group or group[b] != group.get(s))
        )
        if holds:
            reasons.append(
                f"box {b} holds up box{'es' if len(holds) > 1 else ''} {', '.join(map(str, holds))}"
            )
    if not reasons:
        return _NOTHING_RESTS
    more = len(reasons) - 3
    said = "; ".join(reasons[:3]) + (f"; and {more} more like that" if more > 0 else "")
    return said + ", so those come off first"


def _edges(brg: Brg) -> tuple[tuple[int, int], ...]:
    return tuple(sorted((int(a), int(b)) for a, b in brg.graph.edges))


def target_order(req: PlanRequest, brg: Brg) -> HeldOrder:
    """The target's safe sequence, with the holds any boxes in it that hold each other
    up need (see :mod:`plan.holds`)."""
    assert req.target is not None
    nodes = removal_set(brg.graph, req.target) | {req.target}
    return order_with_holds(req.scene, brg.graph, nodes, top_first(req.scene), req.config.brg)


def _need_both(held: HeldOrder, roles: str) -> None:
    if held.holds and roles != "shared":
        who = "robot" if roles == "robot" else "person"
        raise CycleError(
            f"{_hold_why(held.holds)}, and only the {who} works now: one hand holds while "
            "another takes the boxes off"
        )


def plan_extract(req: PlanRequest, brg: Brg) -> ExecPlan:
    assert req.target is not None
    held = target_order(req, brg)
    _need_both(held, req.roles)
    order = list(held.order)
    # The robot takes the sequence, the person only what the arm cannot reach.
    robot_s = robot_times(req.scene, req.config.timing)
    owner = _owner(order, robot_s, person_only=req.roles == "human")
    if held.holds:
        human_s = dict.fromkeys(order, req.config.timing.human_extract_s)
        seconds = {"robot": dict(robot_s), "human": human_s}
        owner, _ = assign_holders(order, owner, held.holds, seconds, req.holder)
    why = _why(held.graph, order, held.holds)
    return ExecPlan(
        kind="extract",
        target=req.target,
        steps=tuple(_extract_steps(held.graph, order, owner, holds=held.holds)),
        sequence=tuple(order),
        support=tuple(h.box for h in held.holds),
        edges=_edges(brg),
        why=_with_holds(why, held.holds, owner),
    )


def _with_holds(why: str, holds: tuple[Hold, ...], owner: dict[int, str]) -> str:
    if not holds:
        return why
    said = _hold_why(holds, owner)
    return said if why == _NOTHING_RESTS else f"{said}; {why}"


def _hold_why(holds: tuple[Hold, ...], owner: dict[int, str] | None = None) -> str:
    """Why the plan holds boxes (and who holds them, when ``owner`` is known)."""
    parts = []
    for h in holds:
        group = ", ".join(map(str, h.group))
        said = f"boxes {group} hold each other up"
        if owner is not None:
            who = "I hold" if owner[h.box] == "robot" else "you hold"
            said += f", so {who} box {h.box} while the others come off"
        parts.append(said)
    return "; ".join(parts)


def plan_clear(req: PlanRequest, brg: Brg) -> ExecPlan:
    clearing = plan_clearing(req.scene, req.config, brg, holder=req.holder)
    _need_both(clearing.held, req.roles)
    chosen: Schedule = {
        "shared": clearing.schedule,
        "robot": clearing.robot_only,
        "human": clearing.human_only,
    }[req.roles]
    tasks = sorted(chosen.tasks, key=lambda t: (t.start_s, t.box))
    order = [t.box for t in tasks]
    owner = {t.box: t.agent for t in tasks}
    crossing = _schedule_order(req.scene, chosen, req.config.schedule.min_gap_m)
    graph, holds = clearing.held.graph, clearing.held.holds
    steps = _extract_steps(graph, order, owner, also_after=crossing, holds=holds)
    why = _why(graph, clearing.sequence, holds)
    return ExecPlan(
        kind="clear",
        target=None,
        steps=tuple(steps),
        sequence=tuple(clearing.sequence),
        support=tuple(h.box for h in holds),
        edges=_edges(brg),
        schedule=tuple(t.to_json() for t in tasks),
        makespan_s=chosen.makespan_s,
        robot_only_s=clearing.robot_only.makespan_s,
        human_only_s=clearing.human_only.makespan_s,
        why=_with_holds(why, holds, owner),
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
    if plan.support:  # boxes that hold each other up: the extraction has its own holds
        return replace(plan, kind="assist")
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
