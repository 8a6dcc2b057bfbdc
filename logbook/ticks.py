"""Record a py_trees behaviour tree, tick by tick: structure, statuses, blackboard activity.

The tree's logging happens outside the behaviours, in a post-tick handler. Per tick:

- ``/bt/tree`` when the structure changed (first tick, and after any subtree was
  inserted, replaced or pruned): every node's id (``str(behaviour.id)``), name, class
  and parent id, depth first;
- ``/bt/tick``: tick number (1, 2, 3, ... one per tick recorded, no gaps), ``t_s``,
  ``duration_ms``, root status, and every node's status and feedback message;
- ``/bt/blackboard``: the py_trees activity stream of that tick (then cleared), when it
  holds anything. Values are made JSON-safe (repr as the last resort); they are
  recorded for the activities that change a value (INITIALISED, WRITE), not for reads.

Where ``t_s`` and ``duration_ms`` come from (the runner decides):

1. As handlers: ``rec.attach(tree)`` adds a pre-tick handler (starts a stopwatch) and the
   post-tick handler; ``duration_ms`` is the wall time between them (the tree's own
   work); ``t_s`` is ``clock()`` if a clock was given, else the wall-clock seconds since
   the TickRecorder was made. Call ``rec.set_tick_info(t_s=...)`` before
   ``tree.tick()`` to stamp the next tick with the shift clock instead.
2. Explicitly: after ``tree.tick()``, call ``rec.record(tree, t_s=..., duration_ms=...)``
   (do not attach the handlers then).

Example::

    rec = TickRecorder(recorder, clock=sim_clock.now)
    rec.attach(tree)
    for _ in range(n):
        tree.tick()          # each tick lands in the log
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import py_trees

from logbook import topics
from logbook.jsonsafe import to_jsonable
from logbook.recorder import Recorder

#: Activities whose values are recorded (the others record key, client and activity only).
VALUE_ACTIVITIES = frozenset({"INITIALISED", "WRITE"})
ACTIVITY_STREAM_SIZE = 10_000


class TickRecorder:
    """A py_trees post-tick handler writing /bt/tree, /bt/tick and /bt/blackboard.

    Args:
        recorder: where to write.
        clock: shift clock for ``t_s`` (e.g. ``SimClock.now``); see the module docstring.
        blackboard: record the blackboard activity stream (enables it if needed).
        read_values: also record values for READ / ACCESSED activities (costly).
    """

    def __init__(
        self,
        recorder: Recorder,
        *,
        clock: Callable[[], float] | None = None,
        blackboard: bool = True,
        read_values: bool = False,
    ) -> None:
        self.recorder = recorder
        self.clock = clock
        self.blackboard = blackboard
        self.read_values = read_values
        #: Ticks recorded so far (the last tick's number).
        self.ticks = 0
        #: How often /bt/tree was written.
        self.structures = 0
        self._structure: tuple[tuple[str, str | None], ...] | None = None
        self._t0 = time.monotonic()
        self._tick_started: float | None = None
        self._next_t_s: float | None = None
        self._next_duration_ms: float | None = None
        self._enabled_stream = False
        if blackboard:
            self._enabled_stream = _enable_activity_stream()

    # --- wiring --------------------------------------------------------------------
    def attach(self, tree: py_trees.trees.BehaviourTree) -> None:
        """Add the pre-tick stopwatch and the post-tick recorder to the tree."""
        tree.add_pre_tick_handler(self.pre_tick)
        tree.add_post_tick_handler(self)

    def detach(self, tree: py_trees.trees.BehaviourTree) -> None:
        """Remove the handlers; disable the activity stream if this recorder enabled it."""
        if self.pre_tick in tree.pre_tick_handlers:
            tree.pre_tick_handlers.remove(self.pre_tick)
        if self in tree.post_tick_handlers:
            tree.post_tick_handlers.remove(self)
        if self._enabled_stream:
            py_trees.blackboard.Blackboard.disable_activity_stream()
            self._enabled_stream = False

    def set_tick_info(self, t_s: float | None = None, duration_ms: float | None = None) -> None:
        """Stamp the next recorded tick (call before ``tree.tick()``).

        Args:
            t_s: its shift-clock time (else ``clock()`` or seconds since start).
            duration_ms: its duration (else the pre-/post-tick stopwatch).
        """
        self._next_t_s = t_s
        self._next_duration_ms = duration_ms

    def pre_tick(self, tree: py_trees.trees.BehaviourTree) -> None:
        """Pre-tick handler: start the stopwatch."""
        self._tick_started = time.perf_counter()

    def __call__(self, tree: py_trees.trees.BehaviourTree) -> None:
        """Post-tick handler."""
        duration = self._next_duration_ms
        if duration is None:
            started = self._tick_started
            duration = 0.0 if started is None else (time.perf_counter() - started) * 1e3
        self.record(tree, t_s=self._next_t_s, duration_ms=duration)

    # --- recording -----------------------------------------------------------------
    def record(
        self,
        tree: py_trees.trees.BehaviourTree,
        *,
        t_s: float | None = None,
        duration_ms: float = 0.0,
    ) -> int:
        """Record one tick of ``tree`` (its current statuses); returns the tick number."""
        self._next_t_s = self._next_duration_ms = None
        self._tick_started = None
        if t_s is None:
            t_s = self.clock() if self.clock is not None else time.monotonic() - self._t0
        self.ticks += 1
        n = self.ticks
        nodes = _preorder(tree.root)
        structure = tuple(
            (str(b.id), str(b.parent.id) if b.parent is not None and b is not tree.root else None)
            for b in nodes
        )
        if structure != self._structure:
            self._structure = structure
            self.structures += 1
            self.recorder.write(
                topics.TREE,
                {
                    "t_s": t_s,
                    "tick": n,
                    "nodes": [
                        {"id": i, "name": b.name, "class": type(b).__name__, "parent": p}
                        for b, (i, p) in zip(nodes, structure, strict=True)
                    ],
                },
                t_s,
            )
        self.recorder.write(
            topics.TICK,
            {
                "tick": n,
                "t_s": t_s,
                "duration_ms": round(duration_ms, 4),
                "status": tree.root.status.value,
                "nodes": [
                    {
                        "id": i,
                        "name": b.name,
                        "status": b.status.value,
                        "message": b.feedback_message,
                    }
                    for b, (i, _) in zip(nodes, structure, strict=True)
                ],
            },
            t_s,
        )
        if self.blackboard:
            self._record_blackboard(n, t_s)
        return n

    def _record_blackboard(self, n: int, t_s: float) -> None:
        stream = py_trees.blackboard.Blackboard.activity_stream
        if stream is None:  # Blackboard.clear() deletes the stream; bring it back
            self._enabled_stream = _enable_activity_stream() or self._enabled_stream
            return
        items = stream.data
        if not items:
            return
        stream.clear()
        # py_trees drops entries silently once the stream is full; it does not count them.
        overflow = len(items) > stream.maximum_size
        entries: list[dict[str, Any]] = []
        for item in items:
            activity = str(getattr(item.activity_type, "value", item.activity_type))
            entry: dict[str, Any] = {
                "key": item.key,
                "client": item.client_name,
                "activity": activity,
            }
            if activity in VALUE_ACTIVITIES or self.read_values:
                entry["previous"] = to_jsonable(item.previous_value)
                entry["current"] = to_jsonable(item.current_value)
            entries.append(entry)
        self.recorder.write(
            topics.BLACKBOARD,
            {"tick": n, "t_s": t_s, "entries": entries, "overflow": overflow},
            t_s,
        )


def _preorder(root: py_trees.behaviour.Behaviour) -> list[py_trees.behaviour.Behaviour]:
    """Parents before children, children in order (py_trees' iterate() is post-order)."""
    out: list[py_trees.behaviour.Behaviour] = []
    stack = [root]
    while stack:
        b = stack.pop()
        out.append(b)
        stack.extend(reversed(b.children))
    return out


def _enable_activity_stream() -> bool:
    """Enable the stream if it is off; True when this call enabled it."""
    if py_trees.blackboard.Blackboard.activity_stream is not None:
        return False
    py_trees.blackboard.Blackboard.enable_activity_stream(maximum_size=ACTIVITY_STREAM_SIZE)
    return True
