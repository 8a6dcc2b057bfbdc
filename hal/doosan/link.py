"""The PC's TCP link to the DRL program: a reader thread, a heartbeat thread, requests.

- The **reader** parses every reply, keeps the newest ``state`` and wakes the caller
  waiting for a seq. Bad lines are counted and dropped.
- The **heartbeat** asks for ``state`` every ``heartbeat_s`` (each message feeds the
  program's watchdog) and declares the link lost when nothing arrived for
  ``silence_timeout_s``; from then on every call raises CommsLost until the link is
  opened again (a person decides: reconfigure, then re-arm).
- :meth:`DrlLink.request` sends one command and waits for its ack or err.
  :meth:`DrlLink.send_nowait` (the stop path) only takes the send lock, which
  guards one ``sendall`` of one short line and nothing else, so a stop never waits
  behind a request waiting for its reply.
"""

from __future__ import annotations

import contextlib
import socket
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, replace

from hal.doosan.protocol import (
    MAX_LINE,
    ControllerState,
    Hello,
    ProtocolError,
    Reply,
    decode,
    encode,
    parse_hello,
    parse_state,
)
from hal.errors import CommsLost, DeviceError, DeviceTimeout


class ControllerRefused(DeviceError):
    """The program answered ``err``: the message carries its code and text."""

    def __init__(self, word: str, reply: Reply) -> None:
        self.word, self.reply = word, reply
        self.code = reply.args[0] if reply.args else "?"
        super().__init__(f"controller refused {word}: {reply.text}")


@dataclass(frozen=True, kw_only=True)
class LinkConfig:
    host: str
    port: int
    connect_timeout_s: float = 2.0
    reply_timeout_s: float = 0.3
    silence_timeout_s: float = 0.25
    heartbeat_s: float = 0.02


class _Waiter:
    __slots__ = ("event", "reply", "sent_ns")

    def __init__(self) -> None:
        self.event = threading.Event()
        self.reply: Reply | None = None
        self.sent_ns = 0


class LinkReads:
    """What both links (in this process, or in a child) share on the read side: the
    latched loss, the newest state, and waiting for a state that shows a command."""

    name: str
    _lost: CommsLost | None
    _state: ControllerState | None

    @property
    def lost(self) -> CommsLost | None:
        return self._lost

    def _connected(self) -> bool:
        raise NotImplementedError

    def check(self) -> None:
        if self._lost is not None:
            raise self._lost
        if not self._connected():
            raise CommsLost(f"{self.name}: not connected; configure() first")

    def _poll_state_after(self, t_s: float, timeout_s: float) -> ControllerState:
        """The first state asked for after monotonic time ``t_s`` (it shows every
        command sent before ``t_s``)."""
        deadline = time.monotonic() + timeout_s
        while True:
            self.check()
            st = self._state
            if st is not None and st.requested_s > t_s:
                return st
            if time.monotonic() > deadline:
                raise DeviceTimeout(f"{self.name}: no fresh state in {timeout_s:.2f} s")
            time.sleep(0.002)


class DrlLink(LinkReads):
    """One connection to the program. ``open()`` connects and says hello."""

    def __init__(
        self,
        config: LinkConfig,
        *,
        name: str = "arm",
        on_state: Callable[[ControllerState], None] | None = None,
        on_lost: Callable[[CommsLost], None] | None = None,
        gate: Callable[[], bool] | None = None,
    ) -> None:
        """``on_state`` / ``on_lost``: called (reader / heartbeat thread) with each new
        state and the loss; ``gate``: heartbeats go out only while it is true (a host
        process that stopped answering must not keep the controller's watchdog fed)."""
        self.config = config
        self.name = name
        self._on_state = on_state
        self._on_lost = on_lost
        self._gate = gate
        self._sock: socket.socket | None = None
        self._send_lock = threading.Lock()  # one sendall at a time; nothing else under it
        self._seq_lock = threading.Lock()
        self._seq = 0
        self._waiters: dict[int, _Waiter] = {}
        self._state: ControllerState | None = None
        self._last_rx = 0.0
        self._lost: CommsLost | None = None
        self._closing = threading.Event()
        self._threads: list[threading.Thread] = []
        self.hello: Hello | None = None
        self.bad_lines = 0
        self.errors: deque[Reply] = deque(maxlen=32)  # unsolicited err replies
        #: Heartbeat round-trip times (s), newest last.
        self.rtts_s: deque[float] = deque(maxlen=500)
        self.done_seq = 0
        #: The longest the controller has been silent on this link (s).
        self.max_silence_s = 0.0

    # --- open / close ------------------------------------------------------------
    def open(self) -> Hello:
        c = self.config
        sock = self._connect()
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.settimeout(0.05)
        self._sock, self._lost = sock, None
        self._closing.clear()
        self._last_rx = time.monotonic()
        reader = threading.Thread(target=self._read_loop, name=f"{self.name}-reader", daemon=True)
        reader.start()
        self._threads = [reader]
        try:
            self.hello = parse_hello(self.request("hello", timeout_s=c.connect_timeout_s))
        except (ProtocolError, DeviceError) as e:
            self.close()
            raise CommsLost(
                f"{self.name}: the program at {c.host}:{c.port} said no hello: {e}"
            ) from e
        beat = threading.Thread(target=self._beat_loop, name=f"{self.name}-heartbeat", daemon=True)
        beat.start()
        self._threads.append(beat)
        return self.hello

    def _connect(self) -> socket.socket:
        """Connect, retrying a refusal until connect_timeout_s: the program reopens its
        server socket a loop period after the last client left."""
        c = self.config
        deadline = time.monotonic() + c.connect_timeout_s
        while True:
            left_s = deadline - time.monotonic()
            try:
                return socket.create_connection((c.host, c.port), timeout=max(left_s, 0.01))
            except ConnectionRefusedError as e:
                if left_s <= 0.05:
                    raise self._unreachable(e) from e
                time.sleep(0.05)
            except OSError as e:
                raise self._unreachable(e) from e

    def _unreachable(self, e: OSError) -> CommsLost:
        c = self.config
        return CommsLost(
            f"{self.name}: cannot reach the DRL program at {c.host}:{c.port} ({e}); is "
            "shelfmate_server running on the controller (docs/hardware.md)?"
        )

    def close(self) -> None:
        self._closing.set()
        sock, self._sock = self._sock, None
        if sock is not None:
            with contextlib.suppress(OSError):
                sock.shutdown(socket.SHUT_RDWR)
            sock.close()
        for t in self._threads:
            if t is not threading.current_thread():
                t.join(timeout=1.0)
        self._threads = []
        self._wake_all()

    # --- reads ---------------------------------------------------------------------
    def _connected(self) -> bool:
        return self._sock is not None

    def latest(self) -> ControllerState:
        """The newest state the program sent (CommsLost when the link is down)."""
        self.check()
        st = self._state
        if st is None:
            raise DeviceTimeout(f"{self.name}: no state from the controller yet")
        return st

    def wait_state_after(self, t_s: float, timeout_s: float) -> ControllerState:
        """The first state asked for after monotonic time ``t_s``."""
        return self._poll_state_after(t_s, timeout_s)

    # --- sends ------------------------------------------------------------------------
    def _next_seq(self) -> int:
        with self._seq_lock:
            self._seq += 1
            return self._seq

    def _send(self, line: bytes) -> None:
        sock = self._sock
        if sock is None:
            raise CommsLost(f"{self.name}: not connected")
        try:
            with self._send_lock:
                sock.sendall(line)
        except OSError as e:
            self._lose(f"{self.name}: send failed ({e})")
            raise self._lost or CommsLost(str(e)) from e

    def send_nowait(self, word: str, *args: float | int | str) -> float:
        """Send a command without waiting for its reply (the stop path).

        Returns:
            When it was sent (time.monotonic()).
        """
        line = encode(self._next_seq(), word, *args)
        sent_s = time.monotonic()
        self._send(line)
        return sent_s

    def request(self, word: str, *args: float | int | str, timeout_s: float | None = None) -> Reply:
        """Send a command and wait for its reply.

        Raises:
            ControllerRefused: the program answered err.
            DeviceTimeout: no reply within ``timeout_s`` (default reply_timeout_s).
            CommsLost: the link is down.
        """
        self.check()
        seq = self._next_seq()
        w = _Waiter()
        self._waiters[seq] = w
        try:
            w.sent_ns = time.monotonic_ns()
            self._send(encode(seq, word, *args))
            if not w.event.wait(self.config.reply_timeout_s if timeout_s is None else timeout_s):
                raise DeviceTimeout(f"{self.name}: no reply to {word} (seq {seq})")
        finally:
            self._waiters.pop(seq, None)
        if w.reply is None:
            self.check()
            raise CommsLost(f"{self.name}: link closed while waiting for {word}")
        if w.reply.kind == "err":
            raise ControllerRefused(word, w.reply)
        return w.reply

    # --- threads --------------------------------------------------------------------------
    def _read_loop(self) -> None:
        buf = b""
        while not self._closing.is_set():
            sock = self._sock
            if sock is None:
                return
            try:
                data = sock.recv(65536)
            except TimeoutError:
                continue
            except OSError as e:
                self._lose(f"{self.name}: link error ({e})")
                return
            if not data:
                self._lose(f"{self.name}: the controller closed the link")
                return
            now = time.monotonic()
            self.max_silence_s = max(self.max_silence_s, now - self._last_rx)
            self._last_rx = now
            buf += data
            *lines, buf = buf.split(b"\n")
            if len(buf) > MAX_LINE:
                self.bad_lines += 1
                buf = b""
            for line in lines:
                self._dispatch(line, now)

    def _dispatch(self, line: bytes, now: float) -> None:
        w = None
        try:
            reply = decode(line)
            w = self._waiters.get(reply.seq)
            if reply.kind == "state":
                asked_s = w.sent_ns / 1e9 if w is not None else 0.0
                self._state = replace(parse_state(reply, now), requested_s=asked_s)
                if self._on_state is not None:
                    self._on_state(self._state)
        except ProtocolError:
            self.bad_lines += 1
            return
        if reply.kind == "done":
            self.done_seq = max(self.done_seq, reply.seq)
        if w is not None and reply.kind != "done":
            if w.sent_ns and reply.kind == "state":
                self.rtts_s.append((time.monotonic_ns() - w.sent_ns) / 1e9)
            w.reply = reply
            w.event.set()
        elif reply.kind == "err":
            self.errors.append(reply)

    def _beat_loop(self) -> None:
        """Heartbeats every heartbeat_s; between them, wake exactly when the silence
        would exceed silence_timeout_s (so the loss is seen on time, not a beat late)."""
        c = self.config
        next_beat = time.monotonic() + c.heartbeat_s
        while True:
            now = time.monotonic()
            deadline = self._last_rx + c.silence_timeout_s
            if self._closing.wait(max(0.0, min(next_beat, deadline) - now)):
                return
            now = time.monotonic()
            silent_s = now - self._last_rx
            if silent_s >= c.silence_timeout_s:
                self._lose(
                    f"{self.name}: no message from the controller for {silent_s * 1000:.0f} ms"
                )
                return
            if now < next_beat:
                continue
            next_beat = now + c.heartbeat_s
            if self._gate is not None and not self._gate():
                continue  # the host is not answering: let the controller's watchdog act
            seq = self._next_seq()
            w = _Waiter()
            w.sent_ns = time.monotonic_ns()
            self._waiters[seq] = w
            self._prune(seq)
            try:
                self._send(encode(seq, "state"))
            except CommsLost:
                return

    def _prune(self, newest: int) -> None:
        """Forget heartbeat waiters nobody waits on (their reply came or never will)."""
        for seq, w in list(self._waiters.items()):  # a copy: other threads add and remove
            if w.event.is_set() or seq < newest - 50:
                self._waiters.pop(seq, None)

    def lose(self, why: str) -> None:
        """Declare the link lost (and close it): the controller stops the arm."""
        self._lose(why)

    def _lose(self, why: str) -> None:
        if self._lost is None and not self._closing.is_set():
            self._lost = CommsLost(f"{why}; cleanup() and configure() again")
            if self._on_lost is not None:
                self._on_lost(self._lost)
        sock = self._sock
        if sock is not None:
            with contextlib.suppress(OSError):
                sock.shutdown(socket.SHUT_RDWR)
        self._wake_all()

    def _wake_all(self) -> None:
        for w in list(self._waiters.values()):
            w.event.set()
