"""Planning on the Box Relations Graph: safe sequences, clearing order, support candidates.

The graph is a networkx DiGraph with an edge d -> b when b depends on d (d holds
b up: removing d makes b fall or slide). So a box's successors are the boxes
resting on it, and a box may only be removed once all its successors are gone.

Safe sequence for a target (docs/planning.md explains why this differs from the
paper's Algorithm 2 as printed): the boxes that must come off first are the
target's descendants, the boxes that depend on it transitively. Kahn's algorithm
orders them so that no box is removed while something still rests on it, and
the target comes last.

Errors::

    ValueError
    └── PlanError
        └── CycleError      boxes that hold each other up: no order exists without a hold
"""

from __future__ import annotations

import heapq
from collections.abc import Callable, Iterable, Mapping, Sequence

import networkx as nx

from core.scene import Scene

SortKey = Callable[[int], tuple[float, ...]]


class PlanError(ValueError):
    """No plan can be made; the message says why."""


class CycleError(PlanError):
    """Boxes depend on each other in a cycle (they lean on each other)."""


def build_graph(dependencies: Mapping[int, Sequence[int]]) -> nx.DiGraph:
    """The BRG from ``D[b]`` (the boxes that support b): an edge d -> b for each d in D[b]."""
    g = nx.DiGraph()
    g.add_nodes_from(dependencies)
    for b, supporters in dependencies.items():
        for d in supporters:
            if d not in dependencies:
                raise PlanError(f"box {b} depends on box {d}, which is not in the graph")
            g.add_edge(d, b)
    return g


def top_first(scene: Scene) -> SortKey:
    """Tie-break for removal orders: the highest box first, then left to right, then id."""
    tops = {b.id: b.top_z for b in scene.boxes}
    xs = {b.id: b.position[0] for b in scene.boxes}
    return lambda i: (-round(tops[i], 3), xs[i], float(i))


def kahn_order(g: nx.DiGraph, nodes: Iterable[int], key: SortKey) -> list[int]:
    """Order ``nodes`` so that every box comes after all boxes (among them) that depend on it.

    Kahn's algorithm on the reversed graph; among the boxes that are free at a
    step, ``key`` picks (smallest first).

    Raises:
        CycleError: some of the boxes depend on each other in a cycle.
    """
    chosen = set(nodes)
    waiting = {n: sum(1 for s in g.successors(n) if s in chosen) for n in chosen}
    free = [(key(n), n) for n, k in waiting.items() if k == 0]
    heapq.heapify(free)
    order: list[int] = []
    while free:
        _, n = heapq.heappop(free)
        order.append(n)
        for p in g.predecessors(n):
            if p in chosen:
                waiting[p] -= 1
                if waiting[p] == 0:
                    heapq.heappush(free, (key(p), p))
    if len(order) < len(chosen):
        stuck = sorted(chosen - set(order))
        raise CycleError(
            f"boxes {', '.join(map(str, stuck))} hold each other up: "
            "no collapse-free order exists without someone holding one of them"
        )
    return order


def removal_set(g: nx.DiGraph, target: int) -> set[int]:
    """The boxes that must come off before ``target``: all that depend on it, transitively."""
    if target not in g:
        raise PlanError(f"box {target} is not on the shelf (boxes: {sorted(g.nodes)})")
    return set(nx.descendants(g, target))


def safe_sequence(g: nx.DiGraph, target: int, key: SortKey) -> list[int]:
    """A collapse-free removal order that ends with ``target``."""
    order = kahn_order(g, removal_set(g, target) | {target}, key)
    assert order[-1] == target
    return order


def clearing_order(g: nx.DiGraph, key: SortKey) -> list[int]:
    """A collapse-free order that removes every box."""
    return kahn_order(g, g.nodes, key)


def paper_support_candidates(g: nx.DiGraph, target: int, k: int = 2) -> list[int]:
    """The paper's Algorithm 4: the related boxes that support the most related boxes.

    Related set: the boxes that depend on the target. Each one's support count is
    how many related boxes rest on it; the top ``k`` are the candidates (boxes
    resting directly on the target first on ties, then by id).
    """
    related = removal_set(g, target)
    direct = set(g.successors(target))

    def score(c: int) -> tuple[int, int, int]:
        count = sum(1 for s in g.successors(c) if s in related)
        return (-count, 0 if c in direct else 1, c)

    return sorted(related, key=score)[:k]


def paper_allocation(g: nx.DiGraph, boxes: Iterable[int]) -> dict[int, str]:
    """The paper's Algorithm 3: a box with no dependencies (D[b] empty) goes to the robot.

    Boxes that depend on others (they rest on boxes) go to the person.
    """
    return {b: "robot" if g.in_degree(b) == 0 else "human" for b in boxes}


#: A box that starts to move this soon after its supporter vanished lost its support
#: (a box that falls starts at once; one hit by a box falling 10 cm takes 0.14 s);
#: later, it was knocked by something else that fell.
DIRECT_ONSET_S = 0.10


def break_knock_on_cycles(
    g: nx.DiGraph, onset_s: Mapping[tuple[int, int], float], direct_s: float = DIRECT_ONSET_S
) -> tuple[nx.DiGraph, list[tuple[int, int]]]:
    """Remove knock-on edges that close a cycle; returns the planning graph and what was cut.

    A removal simulation with every box in place also records boxes knocked over
    by the collapse it causes (a falling stack hitting the next one), and two such
    knock-ons can make two stacks "depend" on each other. In a safe sequence no
    collapse happens (a box's dependants go first), so a knock-on edge carries no
    support. In each cycle the edge whose dependant started moving latest is cut,
    if that was later than ``direct_s`` (it was hit, it did not lose its support).
    A cycle of direct dependencies is kept and :func:`kahn_order` reports it: boxes
    leaning on each other, or a top box that is the counterweight keeping the stack
    under it in balance. Height is no guide: a box above can hold a box below.
    """
    h = g.copy()
    cut: list[tuple[int, int]] = []
    while True:
        try:
            cycle = nx.find_cycle(h)
        except nx.NetworkXNoCycle:
            return h, cut
        d, b = max(((u, v) for u, v, *_ in cycle), key=lambda e: (onset_s.get(e, 0.0), e))
        if onset_s.get((d, b), 0.0) <= direct_s:
            return h, cut
        h.remove_edge(d, b)
        cut.append((d, b))
