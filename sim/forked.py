"""One forked child per item, a few at a time: what-if simulations from one saved state.

Every child starts from the parent's memory as it is at the fork (a settled PyBullet
twin in DIRECT mode lives there), computes one item, sends the pickled result back on
a pipe and exits. So each item starts from the very same state, whatever ran before
or beside it (Bullet's ``restoreState`` does not restore contact caches, so reusing
one world makes an outcome depend on the removals simulated before it).

This replaced ``multiprocessing.Pool(maxtasksperchild=1)``, which forks every
replacement worker from one handler thread of the parent and passes tasks through
queues (in an ad hoc check on a busy machine, 20 trivial tasks on two workers took
240 ms with it; a plain fork and exit took about 5 ms). A child that raises, dies or
runs past its deadline is an error naming its item, and no child outlives the call.

Call it from a process that has no other threads holding locks (the planner's
spawned process, a CLI command): a child inherits a copy of every lock as it was at
the fork, and a lock held by another thread stays held in the child for ever (the
deadline then ends it).

Errors::

    RuntimeError
    └── ForkedChildError   a child raised, died or ran past its deadline
"""

from __future__ import annotations

import os
import pickle
import selectors
import signal
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

T = TypeVar("T")
R = TypeVar("R")

#: Signals a terminal sends to the whole process group; blocked across each fork so
#: that neither the caller's handlers nor a KeyboardInterrupt run in a child.
_GROUP_SIGNALS = {signal.SIGINT, signal.SIGTERM}


class ForkedChildError(RuntimeError):
    """A forked child raised, died or ran past its deadline; the message names the item."""


@dataclass
class _Child(Generic[T]):
    pid: int
    fd: int
    item: T
    deadline: float
    data: bytearray = field(default_factory=bytearray)


def fork_map(
    fn: Callable[[T], R], items: Sequence[T], workers: int, *, timeout_s: float = 120.0
) -> list[tuple[T, R]]:
    """``(item, fn(item))`` for every item, each in its own forked child, in order of finishing.

    Items are started in the order given, at most ``workers`` at a time; each child
    has ``timeout_s`` of wall time.

    Raises:
        ForkedChildError: a child raised, died or timed out; the others are killed.
    """
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if not timeout_s > 0:
        raise ValueError(f"timeout_s must be > 0, got {timeout_s}")
    pending = list(reversed(items))  # pop() takes them in the given order
    running: dict[int, _Child[T]] = {}  # read fd -> child
    done: list[tuple[T, R]] = []
    with selectors.DefaultSelector() as sel:
        try:
            while pending or running:
                while pending and len(running) < workers:
                    child = _launch(fn, pending.pop(), timeout_s, running)
                    sel.register(child.fd, selectors.EVENT_READ)
                wait_s = max(0.0, min(c.deadline for c in running.values()) - time.monotonic())
                for key, _ in sel.select(wait_s):
                    child = running[key.fd]
                    chunk = os.read(key.fd, 1 << 16)
                    if chunk:
                        child.data.extend(chunk)
                        continue
                    sel.unregister(key.fd)  # end of file: the child has finished
                    del running[key.fd]
                    os.close(key.fd)
                    _, status = os.waitpid(child.pid, 0)
                    done.append((child.item, _result(child, status)))
                late = [c for c in running.values() if time.monotonic() > c.deadline]
                if late:
                    raise ForkedChildError(
                        f"the child computing {late[0].item!r} ran past its {timeout_s} s"
                    )
        finally:
            for child in running.values():  # an error or an interrupt: no orphans
                os.kill(child.pid, signal.SIGKILL)
                os.waitpid(child.pid, 0)
                os.close(child.fd)
    return done


def _launch(
    fn: Callable[[T], R], item: T, timeout_s: float, running: dict[int, _Child[T]]
) -> _Child[T]:
    """Fork a child for ``item`` and record it in ``running`` before anything can interrupt."""
    r, w = os.pipe()
    old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, _GROUP_SIGNALS)
    try:
        pid = os.fork()
    except OSError:
        os.close(r)
        os.close(w)
        signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
        raise
    if pid == 0:  # the child: runs one item and never returns into the caller's code
        _child_main(fn, item, r, w, old_mask)
    child = _Child(pid, r, item, time.monotonic() + timeout_s)
    running[r] = child
    os.close(w)
    signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
    return child


def _child_main(fn: Callable[[T], R], item: T, r: int, w: int, old_mask: Any) -> None:
    code = 1
    try:
        for s in _GROUP_SIGNALS:  # not the caller's handlers; Ctrl-C ends the child quietly
            signal.signal(s, signal.SIG_DFL)
        signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
        os.close(r)
        try:
            payload = pickle.dumps((True, fn(item)))
        except Exception as e:  # noqa: BLE001 - sent to the parent, which raises it
            payload = _pickled_error(e)
        with os.fdopen(w, "wb") as f:
            f.write(payload)
        code = 0
    finally:
        os._exit(code)


def _pickled_error(e: Exception) -> bytes:
    text = f"{type(e).__name__}: {e}"
    try:
        return pickle.dumps((False, (text, e)))
    except Exception:  # noqa: BLE001 - an exception that does not pickle travels as text
        return pickle.dumps((False, (text, None)))


def _result(child: _Child[Any], status: int) -> Any:
    code = os.waitstatus_to_exitcode(status)
    if not child.data or code != 0:
        how = f"signal {-code}" if code < 0 else f"exit code {code}"
        raise ForkedChildError(
            f"the child computing {child.item!r} died ({how}) before it answered"
        )
    ok, value = pickle.loads(bytes(child.data))
    if not ok:
        text, cause = value
        raise ForkedChildError(f"the child computing {child.item!r} failed: {text}") from cause
    return value
