"""One forked child per item, a few at a time: what-if simulations from one saved state.

Every child starts from the parent's memory as it is at the fork (a settled PyBullet
twin in DIRECT mode lives there), computes one item, sends the pickled result back on
a pipe and exits. So each item starts from the very same state, whatever ran before
or beside it (Bullet's ``restoreState`` does not restore contact caches, so reusing
one world makes an outcome depend on the removals simulated before it).

This replaced ``multiprocessing.Pool(maxtasksperchild=1)``, which forks every
replacement worker from one handler thread of the parent and passes tasks through
queues: 20 trivial tasks on two workers took 240 ms with it and a plain fork and exit
about 5 ms each (measured on a busy machine). A child that dies (a signal, a crash
in C) is reported as an error naming its item; a pool waits for it forever.

Errors::

    RuntimeError
    └── ForkedChildError   a child raised, or died before it answered
"""

from __future__ import annotations

import os
import pickle
import select
import signal
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

T = TypeVar("T")
R = TypeVar("R")


class ForkedChildError(RuntimeError):
    """A forked child raised or died; the message names the item."""


def fork_map(fn: Callable[[T], R], items: Sequence[T], workers: int) -> list[tuple[T, R]]:
    """``(item, fn(item))`` for every item, each in its own forked child, in order of finishing.

    Items are started in the order given, at most ``workers`` at a time.

    Raises:
        ForkedChildError: a child raised or died; the others are killed.
    """
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    pending = list(reversed(items))  # pop() takes them in the given order
    running: dict[int, tuple[int, T, bytearray]] = {}  # read fd -> (pid, item, bytes so far)
    done: list[tuple[T, R]] = []
    try:
        while pending or running:
            while pending and len(running) < workers:
                item = pending.pop()
                fd, pid = _launch(fn, item)
                running[fd] = (pid, item, bytearray())
            ready, _, _ = select.select(list(running), [], [])
            for fd in ready:
                chunk = os.read(fd, 1 << 16)
                if chunk:
                    running[fd][2].extend(chunk)
                    continue
                pid, item, data = running.pop(fd)  # end of file: the child has finished
                os.close(fd)
                _, status = os.waitpid(pid, 0)
                done.append((item, _result(item, bytes(data), status)))
    finally:
        for fd, (pid, _, _) in running.items():  # an error or an interrupt: no orphans
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            os.close(fd)
    return done


def _launch(fn: Callable[[T], R], item: T) -> tuple[int, int]:
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: runs one item and never returns into the caller's code
        code = 1
        try:
            os.close(r)
            try:
                payload = pickle.dumps((True, fn(item)))
            except Exception as e:  # noqa: BLE001 - sent to the parent, which raises it
                payload = pickle.dumps((False, f"{type(e).__name__}: {e}"))
            with os.fdopen(w, "wb") as f:
                f.write(payload)
            code = 0
        finally:
            os._exit(code)
    os.close(w)
    return r, pid


def _result(item: object, data: bytes, status: int) -> Any:
    if not data or os.waitstatus_to_exitcode(status) != 0:
        how = (
            f"signal {os.WTERMSIG(status)}"
            if os.WIFSIGNALED(status)
            else f"exit code {os.waitstatus_to_exitcode(status)}"
        )
        raise ForkedChildError(f"the child computing {item!r} died ({how}) before it answered")
    ok, value = pickle.loads(data)
    if not ok:
        raise ForkedChildError(f"the child computing {item!r} failed: {value}")
    return value
