"""One forked child per item: same starting state for each, failures named, nothing hangs."""

from __future__ import annotations

import os
import signal
from pathlib import Path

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


def test_a_child_past_its_deadline_is_killed_and_named() -> None:
    def hang(x: int) -> int:
        signal.pause()  # waits for a signal that never comes
        return x

    before = _children()
    with pytest.raises(ForkedChildError, match=r"computing 4 ran past its 0\.2 s"):
        fork_map(hang, [4], workers=1, timeout_s=0.2)
    assert _children() == before


def test_the_callers_signal_handlers_do_not_run_in_a_child(tmp_path: Path) -> None:
    marker = tmp_path / "handler ran"
    old = signal.signal(signal.SIGTERM, lambda *_: marker.touch())
    try:

        def terminate_self(x: int) -> int:
            os.kill(os.getpid(), signal.SIGTERM)
            return x

        with pytest.raises(ForkedChildError, match="signal 15"):
            fork_map(terminate_self, [1], workers=1)
    finally:
        signal.signal(signal.SIGTERM, old)
    assert not marker.exists()


def test_after_a_failure_no_sibling_and_no_descriptor_is_left() -> None:
    fds_before, before = len(os.listdir("/proc/self/fd")), _children()

    def slow_or_fail(x: int) -> int:
        if x == 0:
            raise RuntimeError("boom")
        signal.pause()
        return x

    with pytest.raises(ForkedChildError, match="boom") as err:
        fork_map(slow_or_fail, [1, 0], workers=2)
    assert isinstance(err.value.__cause__, RuntimeError)  # the child's own exception
    assert _children() == before
    assert len(os.listdir("/proc/self/fd")) == fds_before


def _children() -> set[int]:
    """This process's children, zombies included (other tests may have left some)."""
    out = set()
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                stat = Path(f"/proc/{d}/stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == os.getpid():
                out.add(int(d))
    return out
