"""The controller link in its own process, so no lock of the station's process can starve it.

A :class:`~hal.doosan.link.DrlLink` keeps the controller's watchdog fed from a
heartbeat thread. In the station's process that thread competes for Python's GIL
with everything else there: importing torch or loading a model holds it for half a
second at a time (measured), longer than the program's 200 ms watchdog. So
:class:`ProcessLink` runs the link in a small child process (it imports only the
protocol) and talks to it over a pipe:

- the child forwards every state, reply and loss; the parent keeps the newest, as
  the in-process link does;
- ``send_nowait`` (the stop path) is one pipe write; the child sends it at once from
  its pipe thread, never behind a request waiting for its reply;
- the parent pings the child every ``ping_s``; when the parent stops answering for
  ``host_timeout_s`` (hung, not merely busy) the child closes the link, and the
  controller stops the arm at once. A parent that dies closes the pipe: the same.

The interface is :class:`DrlLink`'s (``open``, ``close``, ``check``, ``latest``,
``wait_state_after``, ``request``, ``send_nowait``, ``lost``, ``hello``, ``rtts_s``).
"""

from __future__ import annotations

import contextlib
import itertools
import multiprocessing
import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from multiprocessing.connection import Connection
from typing import Any

from hal.doosan.link import ControllerRefused, DrlLink, LinkConfig, LinkReads
from hal.doosan.protocol import ControllerState, Hello, Reply
from hal.errors import CommsLost, DeviceError, DeviceTimeout, HalError

_ERRORS: dict[str, type[HalError]] = {
    "CommsLost": CommsLost,
    "DeviceTimeout": DeviceTimeout,
    "DeviceError": DeviceError,
}


def _serve(config: LinkConfig, conn: Connection, name: str, host_timeout_s: float) -> None:
    """The child: one DrlLink, driven by the parent's messages."""
    send_lock = threading.Lock()
    closing = threading.Event()
    last_host = [time.monotonic()]

    def send(msg: tuple[Any, ...]) -> None:
        with send_lock, contextlib.suppress(OSError, EOFError, ValueError):
            conn.send(msg)

    def host_alive() -> bool:
        return time.monotonic() - last_host[0] < host_timeout_s

    link = DrlLink(
        config,
        name=name,
        on_state=lambda st: send(("state", st, link.rtts_s[-1] if link.rtts_s else None)),
        on_lost=lambda e: send(("lost", str(e))),
        gate=host_alive,
    )
    try:
        hello = link.open()
    except HalError as e:
        send(("error", type(e).__name__, str(e)))
        return
    send(("hello", hello))
    work: queue.Queue[tuple[Any, ...] | None] = queue.Queue()

    def requests() -> None:
        while (item := work.get()) is not None:
            req_id, word, args, timeout_s = item
            try:
                send(("reply", req_id, link.request(word, *args, timeout_s=timeout_s), None))
            except ControllerRefused as e:
                send(("reply", req_id, None, ("refused", word, e.reply)))
            except HalError as e:
                send(("reply", req_id, None, (type(e).__name__, str(e), None)))

    def watch_host() -> None:
        while not closing.wait(0.01):
            if not host_alive():
                silent_ms = (time.monotonic() - last_host[0]) * 1000
                link.lose(f"{name}: the station's process stopped answering for {silent_ms:.0f} ms")
                return

    for target in (requests, watch_host):
        threading.Thread(target=target, daemon=True).start()
    try:
        _pump(conn, link, work, send, last_host)
    finally:
        closing.set()
        work.put(None)
        link.close()


def _pump(
    conn: Connection,
    link: DrlLink,
    work: queue.Queue[tuple[Any, ...] | None],
    send: Callable[[tuple[Any, ...]], None],
    last_host: list[float],
) -> None:
    """The child's pipe loop: a nowait command goes out at once, requests queue."""
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return  # the station's process is gone: close, the controller stops
        last_host[0] = time.monotonic()
        if msg[0] == "nowait":
            sent_s = None
            with contextlib.suppress(CommsLost):
                sent_s = link.send_nowait(msg[2], *msg[3])
            send(("sent", msg[1], sent_s))  # None: not sent (the link is down)
        elif msg[0] == "req":
            work.put(msg[1:])
        elif msg[0] == "close":
            return


class _Pending:
    __slots__ = ("event", "value")

    def __init__(self) -> None:
        self.event = threading.Event()
        self.value: Any = None


class ProcessLink(LinkReads):
    """:class:`DrlLink`'s interface, with the link itself in a child process."""

    def __init__(
        self,
        config: LinkConfig,
        *,
        name: str = "arm",
        host_timeout_s: float = 1.0,
        ping_s: float = 0.05,
    ) -> None:
        self.config = config
        self.name = name
        self.host_timeout_s = host_timeout_s
        self.ping_s = ping_s
        self.hello: Hello | None = None
        self.rtts_s: deque[float] = deque(maxlen=500)
        self._conn: Connection | None = None
        self._proc: Any = None
        self._send_lock = threading.Lock()
        self._ids = itertools.count(1)
        self._pending: dict[int, _Pending] = {}
        self._state: ControllerState | None = None
        self._lost: CommsLost | None = None
        self._closing = threading.Event()
        self._threads: list[threading.Thread] = []
        self._last_stop: tuple[float, _Pending] | None = None

    # --- open / close ---------------------------------------------------------------
    def open(self) -> Hello:
        ctx = multiprocessing.get_context("spawn")
        parent, child = ctx.Pipe()
        proc = ctx.Process(
            target=_serve,
            args=(self.config, child, self.name, self.host_timeout_s),
            name=f"{self.name}-link",
            daemon=True,
        )
        proc.start()
        child.close()
        self._conn, self._proc, self._lost = parent, proc, None
        self._closing.clear()
        first = self._first_answer(parent)
        if first[0] != "hello":
            self.close()
            raise _ERRORS.get(first[1], CommsLost)(first[2])
        hello: Hello = first[1]
        self.hello = hello
        for target, label in ((self._read, "reader"), (self._ping, "ping")):
            t = threading.Thread(target=target, name=f"{self.name}-link-{label}", daemon=True)
            t.start()
            self._threads.append(t)
        return hello

    def _first_answer(self, conn: Connection) -> tuple[Any, ...]:
        """The child's hello or error (a state or a loss may come first)."""
        deadline = time.monotonic() + self.config.connect_timeout_s + 10.0
        while conn.poll(max(0.0, deadline - time.monotonic())):
            try:
                msg: tuple[Any, ...] = conn.recv()
            except (EOFError, OSError):
                break
            if msg[0] in ("hello", "error"):
                return msg
        return ("error", "CommsLost", f"{self.name}: the link process did not start")

    def close(self) -> None:
        """Tell the child to close the link, let it exit (its end of the pipe closing
        wakes the reader), then close the pipe: never under a thread still reading."""
        self._closing.set()
        conn, self._conn = self._conn, None
        if conn is not None:
            with contextlib.suppress(OSError, ValueError):
                self._send(conn, ("close",))
        proc, self._proc = self._proc, None
        if proc is not None:
            proc.join(timeout=2.0)
            if proc.is_alive():
                proc.kill()
                proc.join()
            proc.close()
        for t in self._threads:
            if t is not threading.current_thread():
                t.join(timeout=1.0)
        self._threads = []
        if conn is not None:
            conn.close()
        for p in list(self._pending.values()):
            p.event.set()

    @property
    def pid(self) -> int | None:
        """The link process's id while it runs."""
        proc = self._proc
        return None if proc is None else int(proc.pid)

    # --- reads ------------------------------------------------------------------------
    def _connected(self) -> bool:
        return self._conn is not None

    def latest(self) -> ControllerState:
        """The newest state; CommsLost when none came for twice the silence timeout
        (the link process itself is stuck: it could not say so)."""
        self.check()
        st = self._state
        if st is None:
            raise DeviceTimeout(f"{self.name}: no state from the controller yet")
        if time.monotonic() - st.received_s > 2 * self.config.silence_timeout_s:
            st = self._catch_up(st)
        return st

    def _catch_up(self, old: ControllerState) -> ControllerState:
        """An old state: either the link process is stuck, or this process was (a GIL
        or CPU stall delays the reader and this caller alike, and the caller can run
        first): states waiting in the pipe say which. Wait for the reader while they
        do (at most the silence timeout), then decide."""
        conn = self._conn
        deadline = time.monotonic() + self.config.silence_timeout_s
        waiting = True
        while time.monotonic() < deadline:
            st = self._state
            if st is not None and st.received_s > old.received_s:
                return st
            if not waiting:
                break
            with contextlib.suppress(OSError, ValueError):
                waiting = conn is not None and conn.poll(0)
            time.sleep(0.005)  # lets the reader run; one more look after the pipe empties
        age_s = time.monotonic() - old.received_s
        self._lost = self._lost or CommsLost(
            f"{self.name}: no state from the link process for {age_s * 1000:.0f} ms; "
            "cleanup() and configure() again"
        )
        raise self._lost

    def wait_state_after(self, t_s: float, timeout_s: float) -> ControllerState:
        """The first state asked for after ``t_s``, and after a stop sent before it
        went out (the child's send time, which may be a little later)."""
        stop = self._last_stop
        if stop is not None and t_s >= stop[0] and stop[1].event.wait(timeout_s):
            t_s = max(t_s, float(stop[1].value or 0.0))
        return self._poll_state_after(t_s, timeout_s)

    # --- sends --------------------------------------------------------------------------
    def _send(self, conn: Connection, msg: tuple[Any, ...]) -> None:
        with self._send_lock:
            conn.send(msg)

    def _post(self, msg: tuple[Any, ...]) -> None:
        conn = self._conn
        if conn is None:
            raise CommsLost(f"{self.name}: not connected")
        try:
            self._send(conn, msg)
        except (OSError, ValueError) as e:
            self._lost = self._lost or CommsLost(f"{self.name}: the link process is gone ({e})")
            raise self._lost from e

    def send_nowait(self, word: str, *args: float | int | str) -> float:
        """Hand a command to the link process for sending at once; when it was handed."""
        pending = _Pending()
        msg_id = next(self._ids)
        self._pending[msg_id] = pending
        t = time.monotonic()
        self._last_stop = (t, pending)
        self._post(("nowait", msg_id, word, args))
        return t

    def request(self, word: str, *args: float | int | str, timeout_s: float | None = None) -> Reply:
        self.check()
        timeout = self.config.reply_timeout_s if timeout_s is None else timeout_s
        pending = _Pending()
        req_id = next(self._ids)
        self._pending[req_id] = pending
        try:
            self._post(("req", req_id, word, args, timeout))
            # The child times the reply out itself; this only covers a lost child.
            if not pending.event.wait(timeout + 2.0):
                raise DeviceTimeout(f"{self.name}: no reply to {word} from the link process")
        finally:
            self._pending.pop(req_id, None)
        if pending.value is None:
            self.check()
            raise CommsLost(f"{self.name}: link closed while waiting for {word}")
        reply, error = pending.value
        if error is None:
            assert isinstance(reply, Reply)
            return reply
        if error[0] == "refused":
            raise ControllerRefused(error[1], error[2])
        raise _ERRORS.get(error[0], DeviceError)(error[1])

    # --- threads ----------------------------------------------------------------------------
    def _read(self) -> None:
        conn = self._conn
        while conn is not None and not self._closing.is_set():
            try:
                msg = conn.recv()
            except (EOFError, OSError, TypeError):  # TypeError: the pipe closed under us
                if not self._closing.is_set():
                    self._lost = self._lost or CommsLost(f"{self.name}: the link process ended")
                break
            kind = msg[0]
            if kind == "state":
                self._state = msg[1]
                if msg[2] is not None:
                    self.rtts_s.append(msg[2])
            elif kind == "lost":
                self._lost = self._lost or CommsLost(msg[1])
            elif kind in ("reply", "sent"):
                p = self._pending.get(msg[1])
                if p is not None:
                    p.value = (msg[2], msg[3]) if kind == "reply" else msg[2]
                    p.event.set()
                    if kind == "sent":
                        self._pending.pop(msg[1], None)
        for p in list(self._pending.values()):
            p.event.set()

    def _ping(self) -> None:
        while not self._closing.wait(self.ping_s):
            conn = self._conn
            if conn is None:
                return
            try:
                self._send(conn, ("alive",))
            except (OSError, ValueError):
                return
