"""One forked child per item: same starting state for each, failures named, nothing hangs."""

from __future__ import annotations

import os
import signal

import pytest

from sim.forked import ForkedChildError, fork_map

_SEEN: list[int] = []


def _remember(x: int) -> int:
    _SEEN.append(x)  # a child's memory: the parent and the next child never see it
    return len(_SEEN)


def test_every_item_starts_from_the_parents_state_not_the_last_items() -> None:
    out = fork_map(_remember, [3, 1, 2, 5], workers=2)
    assert sorted(x for x, _ in out) == [1, 2, 3, 5]
    assert all(n == 1 for _, n in out)
    assert _SEEN == []


def test_results_come_back_whatever_their_size() -> None:
    out = dict(fork_map(bytes, [10, 300_000], workers=2))  # > one pipe buffer
    assert len(out[300_000]) == 300_000


def test_an_exception_in_a_child_names_the_item() -> None:
    def fail_on_two(x: int) -> int:
        if x == 2:
            raise ValueError("no vacuum")
        return x

    with pytest.raises(ForkedChildError, match=r"computing 2 failed: ValueError: no vacuum"):
        fork_map(fail_on_two, [1, 2, 3], workers=1)


def test_a_child_killed_by_a_signal_is_an_error_not_a_hang() -> None:
    def die(x: int) -> int:
        os.kill(os.getpid(), signal.SIGKILL)
        return x

    with pytest.raises(ForkedChildError, match="signal 9"):
        fork_map(die, [7], workers=1)


def test_no_workers_is_refused() -> None:
    with pytest.raises(ValueError, match="workers"):
        fork_map(_remember, [1], workers=0)
