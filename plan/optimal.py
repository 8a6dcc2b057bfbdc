"""The best schedule the rules allow, by mixed-integer programming: a yardstick for the heuristic.

:func:`plan.schedule.schedule_clearing` is a heuristic. T* (the ideal parallel bound)
ignores precedence and separation, so on a shelf where separation keeps the two
agents apart the heuristic can be far from T* and still be the best possible. This
module finds the true optimum of the same time model, so a benchmark can say
which of the two it is.

The model (a disjunctive MILP, solved by HiGHS through :func:`scipy.optimize.milp`):

- ``s_b`` start of box ``b``; ``x_b`` = 1 when the robot removes it, 0 when the person
  does; its duration is ``h_b + (r_b - h_b) x_b``; ``C`` the makespan, minimised.
- Precedence: for an edge ``d -> b`` (``b`` rests on ``d``), ``b`` ends before ``d`` starts.
- For each pair not already ordered by a path of the graph, an order binary ``y``:
  boxes that are side by side (the separation rule) never overlap in time, whoever
  works them; other pairs may overlap only when the two agents differ (a binary
  ``e`` that may be 1 only when ``x_i != x_j`` relaxes their ordering).

Exact for the heuristic's rules (one task at a time per agent, separation judged on
x extents, sequence-independent durations). Small shelves solve in well under a
second; at 20 boxes HiGHS may need its time limit, and the result then carries the
proven lower bound instead of claiming optimality.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import networkx as nx
import numpy as np
import numpy.typing as npt

from core.scene import Scene
from plan.schedule import (
    AGENTS,
    Schedule,
    ScheduleConfig,
    ScheduleError,
    check_inputs,
    rule_violations,
    schedule_fixed,
    side_by_side,
)


@dataclass(frozen=True)
class Optimum:
    """The MILP's answer.

    Attributes:
        schedule: the best schedule found (optimal when ``proven``).
        proven: HiGHS proved optimality within its gap tolerance.
        lower_bound_s: no schedule obeying the rules finishes sooner than this.
    """

    schedule: Schedule
    proven: bool
    lower_bound_s: float


def optimal_schedule(
    g: nx.DiGraph,
    scene: Scene,
    robot_s: Mapping[int, float],
    human_s: Mapping[int, float],
    *,
    min_gap_m: float,
    time_limit_s: float = 30.0,
    incumbent: Schedule | None = None,
) -> Optimum:
    """The shortest schedule obeying precedence and separation (see the module docstring).

    Args:
        incumbent: a schedule known to obey the rules (e.g. the heuristic's). Its
            makespan bounds the search, and it is the answer when HiGHS finds nothing
            better within ``time_limit_s``.

    Raises:
        ScheduleError: a box nobody can remove, a dependency cycle, or no schedule
            within ``time_limit_s`` and no incumbent.
    """
    check_inputs(g, robot_s, human_s)
    if g.number_of_nodes() == 0:
        return Optimum(Schedule(()), True, 0.0)
    if incumbent is not None:
        seconds = {"robot": robot_s, "human": human_s}
        broken = rule_violations(incumbent, g, scene, min_gap_m, seconds=seconds)
        if broken:
            raise ScheduleError(f"the incumbent schedule is not one of the model's: {broken[0]}")
    model = _Model(g, scene, robot_s, human_s, min_gap_m)
    upper = incumbent.makespan_s if incumbent is not None else None
    res = model.solve(time_limit_s, upper)
    bound = getattr(res, "mip_dual_bound", None)
    # Work shared as well as fractions allow is a lower bound too (T* is not one when
    # robot times differ per box), and the better one when HiGHS stops early.
    lower = _load_bound_s(model.h, model.dr, model.x_lo, model.x_hi)
    if bound is not None and math.isfinite(bound):
        lower = max(lower, float(bound))
    if res.status == 2:  # the incumbent itself is feasible: the model is wrong
        raise ScheduleError("the MILP found no schedule, not even the incumbent: a model error")
    if res.x is None:
        if incumbent is None:
            raise ScheduleError(f"no schedule found within {time_limit_s} s ({res.message})")
        return Optimum(incumbent, False, lower)  # nothing better found in time
    # Re-timed exactly from the MILP's owners and order (its starts carry solver tolerances).
    owner, order = model.owners_and_order(res.x, g)
    schedule = schedule_fixed(
        g,
        scene,
        owner=owner,
        order=order,
        robot_s=robot_s,
        human_s=human_s,
        config=ScheduleConfig(min_gap_m=min_gap_m),
    )
    broken = rule_violations(schedule, g, scene, min_gap_m)
    if broken:  # schedule_fixed obeys the rules by construction
        raise ScheduleError(f"the MILP's schedule breaks the rules: {broken[0]}")
    if incumbent is not None and incumbent.makespan_s < schedule.makespan_s:
        schedule = incumbent
    proven = res.status == 0
    return Optimum(
        schedule, proven, schedule.makespan_s if proven else min(lower, schedule.makespan_s)
    )


class _Model:
    """The MILP's rows. Columns: ``s`` (n), ``x`` (n), ``C``, then ``y`` per pair, ``e`` per
    pair that is not side by side."""

    def __init__(
        self,
        g: nx.DiGraph,
        scene: Scene,
        robot_s: Mapping[int, float],
        human_s: Mapping[int, float],
        min_gap_m: float,
    ) -> None:
        self.boxes = sorted(g.nodes)
        n = self.n = len(self.boxes)
        self.h, self.dr, self.x_lo, self.x_hi = _durations(self.boxes, robot_s, human_s)
        self.big_m = float(sum(max(h, h + d) for h, d in zip(self.h, self.dr, strict=True)))
        box = {b.id: b for b in scene.boxes}
        sep = nx.Graph()  # pairs of boxes side by side (indices into self.boxes)
        sep.add_nodes_from(range(n))
        sep.add_edges_from(
            (i, j)
            for i, a in enumerate(self.boxes)
            for j, b in enumerate(self.boxes)
            if i < j and side_by_side(box[a], box[b], min_gap_m)
        )
        closure = nx.transitive_closure_dag(g)
        self.pairs = [  # pairs a path of the graph does not already order
            (i, j, sep.has_edge(i, j))
            for i, a in enumerate(self.boxes)
            for j, b in enumerate(self.boxes)
            if i < j and not closure.has_edge(a, b) and not closure.has_edge(b, a)
        ]
        self.c = 2 * n
        free = [k for k, (_, _, sep) in enumerate(self.pairs) if not sep]
        self.e_of = {k: 2 * n + 1 + len(self.pairs) + m for m, k in enumerate(free)}
        self.n_var = 2 * n + 1 + len(self.pairs) + len(free)
        self.rows: list[tuple[dict[int, float], float, float]] = []  # coefficients, lo, hi
        idx = {b: i for i, b in enumerate(self.boxes)}
        for i in range(n):  # C >= s_i + d_i
            self.rows.append(({self.c: 1.0, i: -1.0, **self._d(i)}, self.h[i], math.inf))
        for d, b in g.edges:  # b rests on d: s_d >= s_b + d_b
            i, j = idx[b], idx[d]
            self.rows.append(({j: 1.0, i: -1.0, **self._d(i)}, self.h[i], math.inf))
        self._add_pairs()
        self._add_bounds(_cliques(sep))

    def _d(self, i: int) -> dict[int, float]:
        """The coefficient of ``-d_i`` on ``x_i`` (its constant part ``h_i`` goes to the bound)."""
        return {self.n + i: -self.dr[i]} if self.dr[i] else {}

    def _add_pairs(self) -> None:
        n, m = self.n, self.big_m
        for k, (i, j, _) in enumerate(self.pairs):
            y = 2 * n + 1 + k  # 1: i before j; 0: j before i; e = 1 lifts both
            relax = {self.e_of[k]: m} if k in self.e_of else {}
            self.rows.append(
                ({j: 1.0, i: -1.0, **self._d(i), y: -m, **relax}, self.h[i] - m, math.inf)
            )
            self.rows.append(({i: 1.0, j: -1.0, **self._d(j), y: m, **relax}, self.h[j], math.inf))
            if k in self.e_of:  # e may be 1 only when the agents differ
                e = self.e_of[k]
                self.rows.append(({e: 1.0, n + i: -1.0, n + j: -1.0}, -math.inf, 0.0))
                self.rows.append(({e: 1.0, n + i: 1.0, n + j: 1.0}, -math.inf, 2.0))

    def _add_bounds(self, cliques: list[list[int]]) -> None:
        """Valid inequalities that tighten the LP bound (the big-M rows alone give
        little): each agent's load, and each set of boxes pairwise side by side (none
        of them may overlap another, so their durations add up)."""
        n, h = self.n, self.h
        free = [i for i in range(n) if self.x_hi[i] > self.x_lo[i]]
        person = sum(h[i] for i in range(n) if self.x_lo[i] == 0.0)
        robot = sum(h[i] for i in range(n) if self.x_lo[i] == 1.0)
        self.rows.append(({self.c: 1.0, **{n + i: h[i] for i in free}}, person, math.inf))
        self.rows.append(
            ({self.c: 1.0, **{n + i: -(h[i] + self.dr[i]) for i in free}}, robot, math.inf)
        )
        for clique in cliques:
            coef = {self.c: 1.0}
            for i in clique:
                coef.update(self._d(i))
            self.rows.append((coef, sum(h[i] for i in clique), math.inf))

    def solve(self, time_limit_s: float, upper_bound_s: float | None) -> Any:
        from scipy.optimize import Bounds, LinearConstraint, milp
        from scipy.sparse import coo_array

        rows, cols, vals = [], [], []
        for r, (coef, _, _) in enumerate(self.rows):
            for col, v in coef.items():
                rows.append(r)
                cols.append(col)
                vals.append(v)
        a = coo_array((vals, (rows, cols)), shape=(len(self.rows), self.n_var)).tocsr()
        n = self.n
        cost = np.zeros(self.n_var)
        cost[self.c] = 1.0
        lb, ub = np.zeros(self.n_var), np.full(self.n_var, np.inf)
        lb[n : 2 * n], ub[n : 2 * n] = self.x_lo, self.x_hi
        ub[self.c + 1 :] = 1.0
        if upper_bound_s is not None:  # a little above: the incumbent itself is feasible
            ub[self.c] = upper_bound_s + 1e-6
        integrality = np.ones(self.n_var)
        integrality[:n] = integrality[self.c] = 0
        return milp(
            cost,
            constraints=LinearConstraint(a, [r[1] for r in self.rows], [r[2] for r in self.rows]),
            integrality=integrality,
            bounds=Bounds(lb, ub),
            options={"time_limit": time_limit_s, "mip_rel_gap": 1e-6},
        )

    def owners_and_order(
        self, x: npt.NDArray[np.float64], g: nx.DiGraph
    ) -> tuple[dict[int, str], list[int]]:
        """Who removes each box, and the boxes by start (ties: a dependant first)."""
        owner = {
            b: AGENTS[0] if x[self.n + i] > 0.5 else AGENTS[1] for i, b in enumerate(self.boxes)
        }
        dependants_first = {b: k for k, b in enumerate(reversed(list(nx.topological_sort(g))))}
        start = {b: float(x[i]) for i, b in enumerate(self.boxes)}
        order = sorted(self.boxes, key=lambda b: (round(start[b], 6), dependants_first[b]))
        return owner, order


def _cliques(sep: nx.Graph, limit: int = 200) -> list[list[int]]:
    """The largest maximal sets of boxes that are pairwise side by side."""
    cliques = [sorted(c) for c in nx.find_cliques(sep) if len(c) > 1]
    return sorted(cliques, key=len, reverse=True)[:limit]


def _load_bound_s(h: list[float], dr: list[float], x_lo: list[float], x_hi: list[float]) -> float:
    """No schedule is shorter than the two agents' loads balanced with fractions of boxes:
    the robot takes the boxes it is relatively fastest at (robot / person time) first."""
    robot = sum(hi for hi, lo in zip(h, x_lo, strict=True) if lo == 1.0)
    person = sum(hi for hi, lo in zip(h, x_lo, strict=True) if lo == 0.0)
    free = sorted(
        (i for i in range(len(h)) if x_hi[i] > x_lo[i]),
        key=lambda i: (h[i] + dr[i]) / h[i] if h[i] > 0 else math.inf,
    )
    for i in free:
        tr, th = h[i] + dr[i], h[i]
        if robot + tr > person - th:  # a fraction of this box evens the loads
            if person <= robot:
                return robot
            return robot + tr * (person - robot) / (tr + th)
        robot, person = robot + tr, person - th
    return max(robot, person)


def _durations(
    boxes: list[int], robot_s: Mapping[int, float], human_s: Mapping[int, float]
) -> tuple[list[float], list[float], list[float], list[float]]:
    """Per box: the person's time, robot minus person, and the bounds of ``x``.

    Where only one agent can do a box, ``x`` is fixed and that agent's time sits in the
    first list (``check_inputs`` has made sure one of them can).
    """
    h: list[float] = []
    dr: list[float] = []
    x_lo: list[float] = []
    x_hi: list[float] = []
    for b in boxes:
        tr, th = robot_s[b], human_s[b]
        if math.isinf(tr):
            row = (th, 0.0, 0.0, 0.0)
        elif math.isinf(th):
            row = (tr, 0.0, 1.0, 1.0)
        else:
            row = (th, tr - th, 0.0, 1.0)
        for column, v in zip((h, dr, x_lo, x_hi), row, strict=True):
            column.append(v)
    return h, dr, x_lo, x_hi
