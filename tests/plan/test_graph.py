"""Sequences, clearing orders and support candidates on known graphs."""

from __future__ import annotations

import networkx as nx
import pytest

from plan.graph import (
    CycleError,
    PlanError,
    break_knock_on_cycles,
    build_graph,
    clearing_order,
    paper_allocation,
    paper_support_candidates,
    removal_set,
    safe_sequence,
)

# A column 1 < 2 < 3 (3 on top) and a bridge 5 over 1 and 4.
DEPS = {1: (), 2: (1,), 3: (1, 2), 4: (), 5: (1, 4)}


def key(i: int) -> tuple[float, ...]:
    return (float(i),)


def test_edges_point_from_supporter_to_dependant() -> None:
    g = build_graph(DEPS)
    assert set(g.edges) == {(1, 2), (1, 3), (2, 3), (1, 5), (4, 5)}


def test_the_removal_set_is_what_depends_on_the_target_not_what_it_rests_on() -> None:
    g = build_graph(DEPS)
    # The paper's Algorithm 2 as printed explores D[target], the supporters: for box 2
    # that is {1}, which must NOT come off first. The boxes that depend on 2 must.
    assert removal_set(g, 2) == {3}
    assert removal_set(g, 1) == {2, 3, 5}
    assert removal_set(g, 3) == set()


def test_safe_sequence_never_removes_a_box_that_still_carries_one() -> None:
    g = build_graph(DEPS)
    seq = safe_sequence(g, 1, key)
    assert seq[-1] == 1
    assert set(seq) == {1, 2, 3, 5}
    for i, b in enumerate(seq):
        for dependant in g.successors(b):
            if dependant in seq:
                assert seq.index(dependant) < i, f"{dependant} must come off before {b}"


def test_clearing_order_removes_everything_top_down() -> None:
    order = clearing_order(build_graph(DEPS), key)
    assert sorted(order) == [1, 2, 3, 4, 5]
    assert order.index(3) < order.index(2) < order.index(1)
    assert order.index(5) < order.index(4)


def test_unknown_target_is_a_plan_error() -> None:
    with pytest.raises(PlanError, match="box 9 is not on the shelf"):
        safe_sequence(build_graph(DEPS), 9, key)


def test_boxes_that_hold_each_other_up_are_a_cycle_error() -> None:
    g = build_graph({1: (2,), 2: (1,), 3: ()})
    with pytest.raises(CycleError, match="boxes 1, 2 hold each other up"):
        clearing_order(g, key)


def test_knock_on_edges_that_close_a_cycle_are_cut_direct_ones_are_kept() -> None:
    g = build_graph({1: (), 2: (1, 3), 3: (), 4: (3, 2)})  # 2 -> 4 and 4 ... no cycle yet
    g.add_edge(4, 2)  # a falling stack of 4 knocked 2 over: a cycle 2 -> 4 -> 2
    onset = {(2, 4): 0.05, (4, 2): 0.6}
    h, cut = break_knock_on_cycles(g, onset)
    assert cut == [(4, 2)]
    assert nx.is_directed_acyclic_graph(h)
    leaning = build_graph({1: (2,), 2: (1,)})
    h2, cut2 = break_knock_on_cycles(leaning, {(1, 2): 0.05, (2, 1): 0.05})
    assert cut2 == []
    assert not nx.is_directed_acyclic_graph(h2)


def test_paper_support_candidates_rank_by_support_count_in_the_related_set() -> None:
    # Target 1 carries 2; 2 carries 3 and 4; 5 rests on 1 alone.
    g = build_graph({1: (), 2: (1,), 3: (1, 2), 4: (1, 2), 5: (1,)})
    assert paper_support_candidates(g, 1, k=2) == [2, 3]


def test_paper_allocation_gives_boxes_without_dependencies_to_the_robot() -> None:
    alloc = paper_allocation(build_graph(DEPS), [3, 2, 5, 1, 4])
    assert alloc == {1: "robot", 4: "robot", 2: "human", 3: "human", 5: "human"}


def test_a_counterweight_cycle_is_kept_a_box_above_can_hold_a_box_below() -> None:
    # 2 rests on 1, and 1 only stays balanced under 2's weight: both move at once.
    g = build_graph({1: (2,), 2: (1,)})
    h, cut = break_knock_on_cycles(g, {(1, 2): 0.03, (2, 1): 0.05})
    assert cut == []
    with pytest.raises(CycleError):
        clearing_order(h, key)
