"""An emulated Doosan controller that runs the shipped DRL program itself.

:class:`EmulatedController` reads ``hal/doosan/drl/shelfmate_server.drl`` (the very
file that goes on the controller), sets its settings block the way a person does
on the teach pendant, and executes it on CPython against a small DRL runtime:
``server_socket_*`` on real loopback sockets, the motion, state and I/O calls on an
:class:`~hal.doosan.emulator.robot.EmulatedRobot`, ``wait``, ``tp_log``.

Link faults (:class:`LinkFaults`) act where a real link or controller would
misbehave: the link drops mid-motion, replies come late or not at all, an ack turns
into an err reply, the controller's loop stalls. A second client that connects
while one is served is refused (the program serves one client at a time).
"""

from __future__ import annotations

import contextlib
import queue
import re
import select
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from typing import Any

from hal.doosan.emulator.robot import EmulatedRobot, Robot, RobotFaults
from hal.errors import ConfigError

PROGRAM = "shelfmate_server.drl"
_SETTING = re.compile(r"^([A-Z_]+) = (.+)$")


def program_source() -> str:
    """The DRL program as shipped."""
    return resources.files("hal.doosan.drl").joinpath(PROGRAM).read_text()


def with_settings(source: str, settings: dict[str, Any]) -> str:
    """The program with its settings block edited (as on the pendant).

    Raises:
        ConfigError: a name that is not one of the program's settings.
    """
    head, sep, tail = source.partition("# ---- end of settings ----")
    if not sep:
        raise ConfigError("the DRL program has no settings block")
    known = {m.group(1) for line in head.splitlines() if (m := _SETTING.match(line))}
    unknown = sorted(set(settings) - known)
    if unknown:
        raise ConfigError(
            f"not a setting of the DRL program: {', '.join(unknown)} "
            f"(settings: {', '.join(sorted(known))})"
        )
    lines = []
    for line in head.splitlines():
        m = _SETTING.match(line)
        edited = m is not None and m.group(1) in settings
        lines.append(f"{m.group(1)} = {settings[m.group(1)]!r}" if m and edited else line)
    return "\n".join(lines) + "\n" + sep + tail


@dataclass(frozen=True, kw_only=True)
class LinkFaults:
    """What goes wrong between the PC and the program (times from the first move)."""

    drop_link_after_move_s: float | None = None  # the cable is pulled mid-motion
    reply_delay_ms: float = 0.0  # every reply leaves this late
    lose_replies_every: int | None = None  # every n-th reply is lost
    err_reply_to: str | None = None  # the first ack to this command becomes an err
    stall_after_move_s: float | None = None  # the program's loop stalls ...
    stall_s: float = 1.0  # ... this long, once
    refuse_connections: int = 0  # the first n clients are hung up on at once

    def __post_init__(self) -> None:
        if self.reply_delay_ms < 0 or self.stall_s < 0:
            raise ConfigError("reply_delay_ms and stall_s must be >= 0")
        if self.lose_replies_every is not None and self.lose_replies_every < 1:
            raise ConfigError("lose_replies_every must be >= 1")


class ControllerHalted(BaseException):
    """Raised inside the program's thread to end it (the pendant's stop button)."""


class _Runtime:
    """The DRL built-ins the program calls, bound to one robot and one port."""

    DR_BASE = 0
    ON, OFF = 1, 0

    def __init__(self, robot: Robot, faults: LinkFaults, halted: threading.Event) -> None:
        self.robot = robot
        self.faults = faults
        self.halted = halted
        self.port = 0
        self.settings: dict[str, Any] = {}
        self.client: socket.socket | None = None
        self.sessions = 0
        self.log: list[str] = []
        self._first_move_t: float | None = None
        self._stalled = False
        self._dropped = False
        self._replies = 0
        self._err_done = False
        self._refused = 0
        self._late: queue.Queue[tuple[float, socket.socket, bytes]] = queue.Queue()
        self._late_thread: threading.Thread | None = None
        self._words: dict[int, str] = {}  # seq -> command word (for err injection)
        self.last_rx_ns = 0
        #: Called with each event (a stop() call, a session's end), from the program's thread.
        self.on_event: Callable[[dict[str, Any]], None] | None = None
        #: Set while the program waits for a client in server_socket_open.
        self.listening = threading.Event()

    def namespace(self) -> dict[str, Any]:
        r = self
        ns: dict[str, Any] = {
            "__name__": "__drl__",
            "DR_BASE": 0,
            "DR_QSTOP_STO": 0,
            "DR_QSTOP": 1,
            "DR_SSTOP": 2,
            "DR_HOLD": 3,
            "ON": 1,
            "OFF": 0,
            "CONTROL_RESET_SAFET_STOP": 2,
            "server_socket_open": r.server_socket_open,
            "server_socket_read": r.server_socket_read,
            "server_socket_write": r.server_socket_write,
            "server_socket_close": r.server_socket_close,
            "posx": list,
            "posj": list,
            "amovel": r.amovel,
            "amovej": r.amovej,
            "check_motion": r.robot.check_motion,
            "stop": r.stop,
            "get_current_posx": lambda ref=0: (r.robot.posx(), 2),
            "get_current_posj": r.robot.posj_deg,
            "get_robot_state": r.robot.robot_state,
            "set_robot_control": r.set_robot_control,
            "set_digital_output": r.set_digital_output,
            "get_digital_output": lambda i: int(r.robot.digital_output(i)),
            "get_digital_input": r.get_digital_input,
            "set_tcp": r.set_tcp,
            "wait": r.wait,
            "tp_log": r.log.append,
        }
        return ns

    # --- sockets -----------------------------------------------------------------
    def server_socket_open(self, port: int) -> socket.socket:
        """Block until a client connects (then stop listening: one client at a time)."""
        listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            listener.bind(("127.0.0.1", self.port or port))
            listener.listen(1)
            self.port = listener.getsockname()[1]
            self.listening.set()
            while True:
                self._check_halt()
                ready, _, _ = select.select([listener], [], [], 0.02)
                if ready:
                    conn, _ = listener.accept()
                    if self._refused < self.faults.refuse_connections:
                        self._refused += 1
                        conn.close()
                        continue
                    break
        finally:
            self.listening.clear()
            listener.close()
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.client = conn
        self.sessions += 1
        self.last_rx_ns = time.monotonic_ns()
        self.emit({"kind": "session_start", "t_ns": self.last_rx_ns})
        self._dropped = False
        return conn

    def server_socket_read(
        self, sock: socket.socket, length: int = -1, timeout: float = -1
    ) -> tuple[int, bytes | None]:
        self._check_halt()
        self._maybe_stall_or_drop()
        try:
            ready, _, _ = select.select([sock], [], [], None if timeout < 0 else timeout)
            if not ready:
                return -3, None
            data = sock.recv(4096 if length < 0 else length)
        except OSError:
            return -2, None
        if not data:
            return -1, None
        self.last_rx_ns = time.monotonic_ns()
        for line in data.split(b"\n"):
            words = line.split()
            if len(words) >= 2 and words[0].isdigit():
                self._words[int(words[0])] = words[1].decode("ascii", "replace")
        return len(data), data

    def server_socket_write(self, sock: socket.socket, data: bytes) -> int:
        self._check_halt()
        if not isinstance(data, bytes):
            raise TypeError("server_socket_write needs bytes")  # as DRL does
        f = self.faults
        self._replies += 1
        if f.lose_replies_every is not None and self._replies % f.lose_replies_every == 0:
            return 0
        data = self._maybe_err(data)
        if f.reply_delay_ms:  # latency on the wire: the program's loop goes on meanwhile
            self._late.put((time.monotonic() + f.reply_delay_ms / 1000, sock, data))
            if self._late_thread is None:
                self._late_thread = threading.Thread(target=self._send_late, daemon=True)
                self._late_thread.start()
            return 0
        try:
            sock.sendall(data)
        except OSError:
            return -1
        return 0

    def _send_late(self) -> None:
        """Deliver delayed replies in order, each at its time."""
        while not self.halted.is_set():
            try:
                due_s, sock, data = self._late.get(timeout=0.1)
            except queue.Empty:
                continue
            time.sleep(max(0.0, due_s - time.monotonic()))
            with contextlib.suppress(OSError):
                sock.sendall(data)

    def server_socket_close(self, sock: socket.socket) -> None:
        with contextlib.suppress(OSError):
            sock.close()
        if self.client is sock:
            self.emit({"kind": "session_end", "last_rx_ns": self.last_rx_ns})
        self.client = None

    def stop(self, mode: int) -> None:
        """DRL's stop(): the robot halts; the event says when the program called it."""
        t_ns = time.monotonic_ns()
        self.robot.stop(mode)
        self.emit({"kind": "stop", "t_ns": t_ns, "mode": mode})

    def emit(self, event: dict[str, Any]) -> None:
        if self.on_event is not None:
            self.on_event(event)

    # --- faults -------------------------------------------------------------------
    def _check_halt(self) -> None:
        if self.halted.is_set():
            raise ControllerHalted

    def _since_move(self) -> float | None:
        t = self._first_move_t
        return None if t is None else time.monotonic() - t

    def _maybe_stall_or_drop(self) -> None:
        f, since = self.faults, self._since_move()
        if since is None:
            return
        if f.stall_after_move_s is not None and not self._stalled and since >= f.stall_after_move_s:
            self._stalled = True
            self.halted.wait(f.stall_s)
        drop_s = f.drop_link_after_move_s
        if drop_s is not None and not self._dropped and since >= drop_s and self.client:
            self._dropped = True
            with contextlib.suppress(OSError):
                self.client.shutdown(socket.SHUT_RDWR)

    def _maybe_err(self, data: bytes) -> bytes:
        word = self.faults.err_reply_to
        words = data.split()
        if word is None or self._err_done or len(words) < 2 or words[1] != b"ack":
            return data
        seq = int(words[0])
        if self._words.get(seq) != word:
            return data
        self._err_done = True
        self.robot.stop(1)  # the controller refused it: nothing moves
        body = f"{seq} err injected the controller refused {word}"
        total = sum(body.encode()) % 65536
        return f"{body} *{total:04x}\n".encode()

    # --- motion and I/O -----------------------------------------------------------------
    def amovel(self, pos: list[float], vel: Any = None, acc: Any = None) -> None:
        self._note_move()
        speed = vel[0] if isinstance(vel, list | tuple) else (vel or 250.0)
        self.robot.amovel(pos, float(speed))

    def amovej(self, pos: list[float], vel: Any = None, acc: Any = None) -> None:
        self._note_move()
        v = list(vel) if isinstance(vel, list | tuple) else [float(vel or 30.0)] * 6
        self.robot.amovej(pos, v)

    def _note_move(self) -> None:
        if self._first_move_t is None:
            self._first_move_t = time.monotonic()

    def set_robot_control(self, control: int) -> None:
        if control == 2:
            self.robot.reset_safe_stop()

    def set_digital_output(self, index: int, value: int) -> None:
        self.robot.set_digital_output(index, bool(value), valve=int(self.settings["VALVE_DO"]))

    def get_digital_input(self, index: int) -> int:
        return int(self.robot.digital_input(index, vacuum=int(self.settings["VACUUM_DI"])))

    def set_tcp(self, name: str) -> None:
        self.robot.tcp_name = name

    def wait(self, seconds: float) -> None:
        if self.halted.wait(seconds):
            raise ControllerHalted


class EmulatedController:
    """The DRL program running on the emulated robot, on 127.0.0.1, in a thread.

    Args:
        settings: the program's settings to edit (``{"WATCHDOG_MS": 200}``); ``PORT``
            0 (the default here) takes a free port, then keeps it.
        robot: what the program moves (default: a standalone :class:`EmulatedRobot`
            with ``robot_faults``; or the simulated cell's arm, ``SimCellRobot``).
    """

    def __init__(
        self,
        *,
        settings: dict[str, Any] | None = None,
        robot_faults: RobotFaults | None = None,
        robot: Robot | None = None,
        link_faults: LinkFaults | None = None,
        on_exit: Callable[[BaseException | None], None] | None = None,
        on_event: Callable[[dict[str, Any]], None] | None = None,
    ) -> None:
        self.settings = {"PORT": 0, **(settings or {})}
        self.robot: Robot = robot or EmulatedRobot(robot_faults)
        self._halted = threading.Event()
        self.runtime = _Runtime(self.robot, link_faults or LinkFaults(), self._halted)
        self.runtime.on_event = on_event
        self.source = with_settings(program_source(), self.settings)
        self.error: BaseException | None = None
        self._on_exit = on_exit
        self._thread: threading.Thread | None = None

    @property
    def port(self) -> int:
        return self.runtime.port

    def start(self, timeout_s: float = 5.0) -> EmulatedController:
        """Run the program; returns once it listens for a client."""
        ns = self.runtime.namespace()
        settings_ns: dict[str, Any] = {}
        exec(
            compile(self.source.split("# ---- end of settings ----")[0], PROGRAM, "exec"),
            settings_ns,
        )
        self.runtime.settings = {k: v for k, v in settings_ns.items() if k.isupper()}
        code = compile(self.source, PROGRAM, "exec")
        self._thread = threading.Thread(
            target=self._run, args=(code, ns), name="drl-program", daemon=True
        )
        self._thread.start()
        if not self.runtime.listening.wait(timeout_s):
            raise RuntimeError(f"the DRL program did not start listening: {self.error!r}")
        return self

    def _run(self, code: Any, ns: dict[str, Any]) -> None:
        try:
            exec(code, ns)
        except ControllerHalted:
            pass
        except BaseException as e:  # noqa: BLE001 - a program error ends it, as on the pendant
            self.error = e
        finally:
            if self.runtime.client is not None:
                self.runtime.server_socket_close(self.runtime.client)
            if self._on_exit is not None:
                self._on_exit(self.error)

    def wait_listening(self, timeout_s: float) -> bool:
        """Wait until the program waits for a (new) client."""
        return self.runtime.listening.wait(timeout_s)

    def halt(self) -> None:
        """Stop the program (the pendant's stop button) and the arm."""
        self._halted.set()
        self.robot.stop(1)
        if self._thread is not None:
            self._thread.join(timeout=5)

    def __enter__(self) -> EmulatedController:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.halt()
