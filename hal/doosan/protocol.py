"""The wire protocol between the PC and the DRL program (hal/doosan/drl/shelfmate_server.drl).

One ASCII line per message, both ways::

    <seq> <word> [args...] *<checksum>\\n

``checksum`` is four lower-case hex digits: the sum of the bytes before `` *``,
mod 65536. Replies carry the command's seq: ``ack``, ``done`` (a move ended),
``err <code> <text>``, ``state ...``, ``hello ...``. This module encodes commands
and decodes replies; the program has its own copy of the framing (DRL imports
nothing of ours), and the tests run the two against each other.
"""

from __future__ import annotations

from dataclasses import dataclass

MAX_LINE = 512
#: Robot states that mean the arm has stopped itself (DRFL's ROBOT_STATE).
STOP_STATES = frozenset({3, 5, 6, 9, 10})
EMERGENCY_STOP = 6
STATE_NAMES = {
    0: "INITIAL",
    1: "STANDBY",
    2: "MOVING",
    3: "SAFE_OFF",
    4: "TEACHING",
    5: "SAFE_STOP",
    6: "EMERGENCY_STOP",
    7: "HOMMING",
    8: "RECOVERY",
    9: "SAFE_STOP2",
    10: "SAFE_OFF2",
}


class ProtocolError(ValueError):
    """A line that is not a valid message."""


def checksum(body: str) -> str:
    return f"{sum(body.encode('ascii')) % 65536:04x}"


def encode(seq: int, word: str, *args: float | int | str) -> bytes:
    """One framed command line."""
    parts = [str(seq), word]
    parts += [f"{a:.4f}" if isinstance(a, float) else str(a) for a in args]
    body = " ".join(parts)
    return f"{body} *{checksum(body)}\n".encode("ascii")


@dataclass(frozen=True)
class Reply:
    seq: int
    kind: str
    args: tuple[str, ...]

    @property
    def text(self) -> str:
        return " ".join(self.args)


def decode(line: bytes) -> Reply:
    """Parse one line (without its newline).

    Raises:
        ProtocolError: no checksum, a bad checksum, or no ``<seq> <kind>``.
    """
    text = line.decode("ascii", "replace").strip()
    star = text.rfind(" *")
    if star < 0:
        raise ProtocolError(f"no checksum in {text[:60]!r}")
    body = text[:star]
    if checksum(body) != text[star + 2 :]:
        raise ProtocolError(f"bad checksum in {text[:60]!r}")
    words = body.split()
    if len(words) < 2 or not words[0].isdigit():
        raise ProtocolError(f"expected '<seq> <kind>' in {text[:60]!r}")
    return Reply(int(words[0]), words[1], tuple(words[2:]))


@dataclass(frozen=True)
class ControllerState:
    """One ``state`` reply, as received (the controller's units)."""

    received_s: float  # time.monotonic() when it arrived
    robot_state: int
    motion: int  # check_motion(): 0 idle, 1 init, 2 busy
    move_seq: int  # seq of the last move the program started
    armed: bool
    fault: int  # the stop state the program latched (0: none)
    posx: tuple[float, ...]  # mm, ZYZ degrees, base frame
    posj_deg: tuple[float, ...]
    di: int  # bit i-1: input i
    do: int
    #: When the request this state answers was sent (time.monotonic()): a state asked
    #: for after a command was sent shows that command's effect (one ordered stream).
    requested_s: float = 0.0

    def input_on(self, index: int) -> bool:
        return bool(self.di >> (index - 1) & 1)

    def output_on(self, index: int) -> bool:
        return bool(self.do >> (index - 1) & 1)

    @property
    def state_name(self) -> str:
        return STATE_NAMES.get(self.robot_state, f"state {self.robot_state}")


def parse_state(reply: Reply, received_s: float) -> ControllerState:
    a = reply.args
    if reply.kind != "state" or len(a) != 19:
        raise ProtocolError(f"not a state reply: {reply.kind} with {len(a)} fields")
    try:
        return ControllerState(
            received_s=received_s,
            robot_state=int(a[0]),
            motion=int(a[1]),
            move_seq=int(a[2]),
            armed=a[3] == "1",
            fault=int(a[4]),
            posx=tuple(float(v) for v in a[5:11]),
            posj_deg=tuple(float(v) for v in a[11:17]),
            di=int(a[17]),
            do=int(a[18]),
        )
    except ValueError as e:
        raise ProtocolError(f"bad state field: {e}") from e


@dataclass(frozen=True)
class Hello:
    """What the program says about itself on ``hello``."""

    version: str
    watchdog_ms: int
    max_tcp_mm_s: int
    valve_do: int
    vacuum_di: int
    tcp_name: str
    tcp_offset_mm: tuple[float, float, float]


def parse_hello(reply: Reply) -> Hello:
    a = reply.args
    if reply.kind != "hello" or len(a) != 9:
        raise ProtocolError(f"not a hello reply: {reply.kind} {reply.text[:60]!r}")
    try:
        return Hello(
            version=a[0].replace("/", " "),
            watchdog_ms=int(a[1]),
            max_tcp_mm_s=int(a[2]),
            valve_do=int(a[3]),
            vacuum_di=int(a[4]),
            tcp_name=a[5],
            tcp_offset_mm=(float(a[6]), float(a[7]), float(a[8])),
        )
    except ValueError as e:
        raise ProtocolError(f"bad hello field: {e}") from e
