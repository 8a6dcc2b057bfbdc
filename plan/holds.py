"""Holds for boxes that hold each other up: the way out of a cycle in the BRG.

Two boxes can depend on each other: a lever balanced by the box standing on its
far end (take either away and the other falls), boxes leaning on each other, a
beam with a load at each end. No removal order is collapse-free then, but a
robot working beside a person has the answer at hand: one of them is held (the
robot's cup pressed on its front face, or the person's hand) while the other
agent takes the rest of the group off, and then the holder takes the held box
away.

For each group of boxes in a cycle (a strongly connected component of the
graph, restricted to the boxes to be removed) a box to hold is tried in the
twin: with it pinned, every other box of the group is removed in turn and what
moves is recorded (the group's dependencies *while it is held*). A hold works
when those dependencies have no cycle and executing the whole order in a fresh
twin, the hold in place from the group's first removal until the held box comes
off, moves nothing. The first hold that works is kept; candidates go the box
most others in its group rest on first.

Errors: :class:`~plan.graph.CycleError` when no single hold per group works, or
when two groups would need holding at once (one agent holds, the other works).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace

import networkx as nx

from core.scene import Scene
from plan.graph import CycleError, SortKey, kahn_order
from sim.brg import BrgConfig
from sim.twin import Twin

#: Hold combinations tried in the twin before giving up (each costs a twin execution).
MAX_TRIALS = 8


@dataclass(frozen=True)
class Hold:
    """One box held while the rest of its group comes off, then taken away by the holder."""

    box: int
    #: The boxes that hold each other up with it (the held box included).
    group: tuple[int, ...]
    #: Largest displacement of any other box, executing the order with the hold (m).
    moved_m: float

    def to_json(self) -> dict[str, object]:
        return {"box": self.box, "group": list(self.group), "moved_m": round(self.moved_m, 4)}


@dataclass(frozen=True)
class HeldOrder:
    """A removal order, the holds it needs, and the graph it is an order of (acyclic)."""

    order: tuple[int, ...]
    holds: tuple[Hold, ...]
    graph: nx.DiGraph


def window(hold: Hold, order: Sequence[int]) -> tuple[int, ...]:
    """The boxes removed, in ``order``, while ``hold`` is in place: from its group's
    first removal to the box before the held one."""
    members = set(hold.group) - {hold.box}
    first = min(order.index(b) for b in members)
    return tuple(order[first : order.index(hold.box)])


def held_during(order: Sequence[int], holds: Sequence[Hold]) -> dict[int, int]:
    """Box -> the box held while it comes off, for every box of a hold's window."""
    return {b: h.box for h in holds for b in window(h, order)}


def assign_holders(
    order: Sequence[int],
    owner: dict[int, str],
    holds: Sequence[Hold],
    seconds: dict[str, dict[int, float]],
    prefer: str,
) -> tuple[dict[int, str], dict[int, str]]:
    """Who holds each held box, and the owners with every box of its window given to
    the other agent (the holder's hands are busy). ``seconds``: agent -> box -> time
    (inf: that agent cannot do it). ``prefer``: the holder to try first.

    Raises:
        CycleError: neither way round can both agents do their part.
    """
    owner = dict(owner)
    holder_of: dict[int, str] = {}
    for hold in holds:
        span = window(hold, order)
        for holder in (prefer, _other(prefer)):
            taker = _other(holder)
            if math.isfinite(seconds[holder][hold.box]) and all(
                math.isfinite(seconds[taker][b]) for b in span
            ):
                break
        else:
            raise CycleError(
                f"box {hold.box} must be held while {_names(span)} come off, and neither "
                "the robot nor the person can do both parts"
            )
        holder_of[hold.box] = holder
        owner[hold.box] = holder
        owner.update(dict.fromkeys(span, taker))
    return owner, holder_of


def _other(agent: str) -> str:
    return "human" if agent == "robot" else "robot"


def cycle_groups(g: nx.DiGraph, nodes: Iterable[int]) -> list[tuple[int, ...]]:
    """The groups of ``nodes`` that hold each other up (cycles), each sorted, in id order."""
    sub = g.subgraph(nodes)
    groups = [tuple(sorted(c)) for c in nx.strongly_connected_components(sub) if len(c) > 1]
    return sorted(groups)


def order_with_holds(
    scene: Scene, g: nx.DiGraph, nodes: Iterable[int], key: SortKey, config: BrgConfig
) -> HeldOrder:
    """A collapse-free order of ``nodes``, with a hold for each group in a cycle.

    Raises:
        CycleError: a group no single hold resolves in the twin.
    """
    chosen = sorted(set(nodes))
    groups = cycle_groups(g, chosen)
    if not groups:
        return HeldOrder(tuple(kahn_order(g, chosen, key)), (), g)
    options = [_candidates(g, group, key) for group in groups]
    failures: list[str] = []
    with Twin(scene, config.twin) as twin:
        for combo in itertools.islice(itertools.product(*options), MAX_TRIALS):
            graph = g.copy()
            for group, held in zip(groups, combo, strict=True):
                _apply_hold(graph, twin, group, held, config)
            try:
                order = _windowed_order(graph, chosen, key, dict(zip(combo, groups, strict=True)))
            except CycleError as e:
                failures.append(f"holding {_names(combo)}: {e}")
                continue
            trial = tuple(Hold(h, group, 0.0) for group, h in zip(groups, combo, strict=True))
            moved = _execute(scene, order, trial, config)
            if moved is None:
                failures.append(f"holding {_names(combo)}: a box still moves")
                continue
            holds = tuple(replace(h, moved_m=moved[h.box]) for h in trial)
            return HeldOrder(tuple(order), holds, graph)
    stuck = ", ".join(f"boxes {', '.join(map(str, grp))}" for grp in groups)
    raise CycleError(
        f"{stuck} hold each other up and no single hold keeps them still in the twin"
        + (f" ({failures[0]})" if failures else "")
    )


def _names(boxes: Sequence[int]) -> str:
    return ", ".join(f"box {b}" for b in boxes)


def _candidates(g: nx.DiGraph, group: tuple[int, ...], key: SortKey) -> list[int]:
    """Boxes of the group to try holding: the one most of the group depends on first."""
    inside = set(group)

    def score(b: int) -> tuple[object, ...]:
        held_up = sum(1 for s in g.successors(b) if s in inside)
        return (-held_up, *key(b))

    return sorted(group, key=score)


def _apply_hold(
    graph: nx.DiGraph, twin: Twin, group: tuple[int, ...], held: int, config: BrgConfig
) -> None:
    """Replace the group's edges by what the twin says while ``held`` is held.

    Every other box of the group comes off before the held one (the holder lets go
    only by taking it away); a box that moves when a group member is removed with the
    hold in place must come off before that member.
    """
    inside = set(group)
    graph.remove_edges_from([(u, v) for u, v in graph.edges if u in inside and v in inside])
    for m in group:
        if m == held:
            continue
        graph.add_edge(held, m)
        out = twin.remove(m, max_s=config.max_s, threshold_m=config.move_threshold_m, hold=held)
        graph.add_edges_from((m, x) for x in out.moved(config.move_threshold_m) if x != held)


def _windowed_order(
    g: nx.DiGraph, nodes: list[int], key: SortKey, holds: dict[int, tuple[int, ...]]
) -> list[int]:
    """Kahn's order (see :func:`~plan.graph.kahn_order`) that, once a held group's first
    box is taken, finishes that group before anything else it can: a hold is short.

    Raises:
        CycleError: the graph still has a cycle, or two holds would be needed at once.
    """
    chosen = set(nodes)
    member_of = {b: h for h, group in holds.items() for b in group}
    waiting = {n: sum(1 for s in g.successors(n) if s in chosen) for n in chosen}
    open_hold: int | None = None

    def prio(n: int) -> tuple[object, ...]:
        return (0 if open_hold is not None and member_of.get(n) == open_hold else 1, *key(n))

    free = [n for n, k in waiting.items() if k == 0]
    order: list[int] = []
    while free:
        n = min(free, key=prio)
        free.remove(n)
        h = member_of.get(n)
        if h is not None and open_hold is None:
            open_hold = h
        elif h is not None and h != open_hold:
            raise CycleError(f"holding box {open_hold} and box {h} would be needed at once")
        if n == open_hold:
            open_hold = None
        order.append(n)
        for p in g.predecessors(n):
            if p in chosen:
                waiting[p] -= 1
                if waiting[p] == 0:
                    free.append(p)
    if len(order) < len(chosen):
        stuck = sorted(chosen - set(order))
        raise CycleError(f"boxes {', '.join(map(str, stuck))} still hold each other up")
    return order


def _execute(
    scene: Scene, order: list[int], holds: tuple[Hold, ...], config: BrgConfig
) -> dict[int, float] | None:
    """Execute the order in a fresh twin with the holds; per held box, the largest
    displacement of any other box during its hold, or None when anything moved."""
    hold_of = held_during(order, holds)
    worst = {h.box: 0.0 for h in holds}
    with Twin(scene, config.twin) as twin:
        for box in order:
            held = hold_of.get(box)
            out = twin.execute(
                box,
                extract=False,
                max_s=config.max_s,
                threshold_m=config.move_threshold_m,
                hold=held,
            )
            if out.moved(config.move_threshold_m):
                return None
            if held is not None:
                worst[held] = max(worst[held], max(out.displacement_m.values(), default=0.0))
    return worst
