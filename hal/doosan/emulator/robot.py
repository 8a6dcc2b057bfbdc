"""The emulated Doosan robot: what DRL's motion, state and I/O calls act on.

Kinematic, on the wall clock: ``amovel``/``amovej`` start a trajectory timed by the
arm model's joint-speed limits and the TCP cap (the same timing as the simulated
arm), ``check_motion`` is 2 while it runs, ``stop`` freezes the arm where it is.
Positions are the controller's: base frame, millimetres, ZYZ Euler degrees (posx)
and joint degrees (posj).

Faults a test or a fault campaign sets (:class:`RobotFaults`): a protective stop or
an emergency stop halfway through a motion, vacuum lost while carrying, no part
under the cup. Every ``stop`` call is recorded with its monotonic time, so a
benchmark can measure the PC-to-controller stop latency.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from hal.doosan.units import matrix_to_posx, posx_to_matrix
from hal.errors import ConfigError
from hal.kinematics import (
    H2515_HOME_Q_DEG,
    H2515_JOINT_SPEED_DEG_S,
    ArmModel,
    Profile,
    Vec,
    joint_move_path,
    linear_move_path,
)

#: Doosan robot states (DRFL's ROBOT_STATE).
STANDBY, MOVING, SAFE_OFF, SAFE_STOP, EMERGENCY_STOP, SAFE_STOP2 = 1, 2, 3, 5, 6, 9
#: check_motion() values.
IDLE, BUSY = 0, 2


@dataclass(frozen=True, kw_only=True)
class RobotFaults:
    """What goes wrong on the emulated robot. Motion counts start at 0."""

    #: A protective stop (SAFE_STOP) halfway through every motion after this many.
    protective_stop_after_motions: int | None = None
    #: An emergency stop (someone pressed the button) halfway through a motion after
    #: this many; it lasts until :meth:`EmulatedRobot.release_estop`.
    estop_after_motions: int | None = None
    #: The vacuum switch drops this long after the valve opened on a part.
    vacuum_loss_after_s: float | None = None
    #: Whether a part is under the cup when the valve opens (the vacuum switch closes).
    part_present: bool = True

    def __post_init__(self) -> None:
        for name in ("protective_stop_after_motions", "estop_after_motions"):
            v = getattr(self, name)
            if v is not None and v < 0:
                raise ConfigError(f"{name} must be >= 0, got {v}")
        if self.vacuum_loss_after_s is not None and self.vacuum_loss_after_s < 0:
            raise ConfigError("vacuum_loss_after_s must be >= 0")


@dataclass(frozen=True)
class _Move:
    t0: float
    profile: Profile
    qs: list[Vec]
    halt_at_s: float | None  # an injected stop: the arm halts here
    halt_state: int

    def q_at(self, t: float) -> Vec:
        if self.halt_at_s is not None:
            t = min(t, self.halt_at_s)
        s = self.profile.s_at(t - self.t0) * (len(self.qs) - 1)
        i = min(int(s), len(self.qs) - 2)
        f = s - i
        return np.asarray((1 - f) * self.qs[i] + f * self.qs[i + 1])

    def over(self, t: float) -> bool:
        end = self.t0 + self.profile.duration_s
        return t >= (end if self.halt_at_s is None else min(end, self.halt_at_s))


class Robot(Protocol):
    """What the DRL runtime calls on a robot (this module's, or one on the simulated cell)."""

    tcp_name: str
    stops: list[tuple[int, int]]

    def amovel(self, posx: list[float], vel_mm_s: float) -> None: ...
    def amovej(self, posj_deg: list[float], vel_deg_s: list[float]) -> None: ...
    def stop(self, mode: int) -> None: ...
    def check_motion(self) -> int: ...
    def posx(self) -> list[float]: ...
    def posj_deg(self) -> list[float]: ...
    def robot_state(self) -> int: ...
    def reset_safe_stop(self) -> None: ...
    def press_estop(self) -> None: ...
    def release_estop(self) -> None: ...
    def set_digital_output(self, index: int, on: bool, *, valve: int) -> None: ...
    def digital_output(self, index: int) -> bool: ...
    def digital_input(self, index: int, *, vacuum: int) -> bool: ...


class EmulatedRobot:
    """A kinematic H2515 behind the DRL calls. Thread-safe; wall clock."""

    #: How long the vacuum switch takes to close after the valve opens on a part.
    VACUUM_RISE_S = 0.05

    def __init__(
        self,
        faults: RobotFaults | None = None,
        *,
        home_q_deg: tuple[float, ...] = H2515_HOME_Q_DEG,
        joint_speed_deg_s: tuple[float, ...] = H2515_JOINT_SPEED_DEG_S,
    ) -> None:
        self.faults = faults or RobotFaults()
        self.model = ArmModel(base_m=(0.0, 0.0, 0.0), joint_speed_deg_s=joint_speed_deg_s)
        self._lock = threading.Lock()
        self._q: Vec = np.radians(home_q_deg)
        self._move: _Move | None = None
        self._moves = 0
        self._state = STANDBY
        self._do = [False] * 17  # index 1..16
        self._valve_since: float | None = None
        self._vacuum_lost = False
        self.tcp_name = ""
        #: (time.monotonic_ns(), mode) of every stop() call: the benchmark reads these.
        self.stops: list[tuple[int, int]] = []

    # --- motion -----------------------------------------------------------------
    def amovel(self, posx: list[float], vel_mm_s: float) -> None:
        with self._lock:
            now = self._advance()
            T = posx_to_matrix(posx)
            path = linear_move_path(self.model, self._q.copy(), T, min(vel_mm_s, 250.0) / 1000)
            if path is None:  # the controller refuses a pose it cannot reach: a safe stop
                self._state = SAFE_STOP
                return
            qs, _, profile = path
            self._start(now, qs, profile)

    def amovej(self, posj_deg: list[float], vel_deg_s: list[float]) -> None:
        with self._lock:
            now = self._advance()
            limits = self.model.joint_speed_deg_s
            frac = min(1.0, *(v / lim for v, lim in zip(vel_deg_s, limits, strict=True)))
            qs, profile = joint_move_path(
                self.model, self._q.copy(), np.radians(posj_deg), speed_frac=max(frac, 1e-3)
            )
            self._start(now, qs, profile)

    def _start(self, now: float, qs: list[Vec], profile: Profile) -> None:
        if self._state not in (STANDBY, MOVING):
            return  # a stopped robot does not move (the controller raises; the program checks)
        f = self.faults
        halt_at, halt_state = None, STANDBY
        halfway = now + profile.duration_s / 2
        if f.estop_after_motions is not None and self._moves >= f.estop_after_motions:
            halt_at, halt_state = halfway, EMERGENCY_STOP
        elif f.protective_stop_after_motions is not None and (
            self._moves >= f.protective_stop_after_motions
        ):
            halt_at, halt_state = halfway, SAFE_STOP
        self._moves += 1
        self._move = _Move(now, profile, qs, halt_at, halt_state)
        self._state = MOVING

    def stop(self, mode: int) -> None:
        t_ns = time.monotonic_ns()
        with self._lock:
            self.stops.append((t_ns, mode))
            now = self._advance()
            if self._move is not None:
                self._q = self._move.q_at(now)
                self._move = None
            if self._state == MOVING:
                self._state = STANDBY

    def check_motion(self) -> int:
        with self._lock:
            self._advance()
            return BUSY if self._move is not None else IDLE

    def _advance(self) -> float:
        now = time.monotonic()
        m = self._move
        if m is not None and m.over(now):
            self._q = m.q_at(now)
            self._move = None
            self._state = m.halt_state
        return now

    # --- state ----------------------------------------------------------------------
    def posj_deg(self) -> list[float]:
        with self._lock:
            now = self._advance()
            q = self._q if self._move is None else self._move.q_at(now)
            return [math.degrees(float(v)) for v in q]

    def posx(self) -> list[float]:
        with self._lock:
            now = self._advance()
            q = self._q if self._move is None else self._move.q_at(now)
            return matrix_to_posx(self.model.fk(q))

    def robot_state(self) -> int:
        with self._lock:
            self._advance()
            return self._state

    def reset_safe_stop(self) -> None:
        """The controller's reset of a protective stop (not of an emergency stop)."""
        with self._lock:
            self._advance()
            if self._state in (SAFE_STOP, SAFE_STOP2):
                self._state = STANDBY

    def press_estop(self) -> None:
        """Someone presses the emergency stop: the arm halts where it is."""
        with self._lock:
            now = self._advance()
            if self._move is not None:
                self._q = self._move.q_at(now)
                self._move = None
            self._state = EMERGENCY_STOP

    def release_estop(self) -> None:
        """The button is twisted out: the robot waits in SAFE_STOP for a reset."""
        with self._lock:
            if self._state == EMERGENCY_STOP:
                self._state = SAFE_STOP

    # --- I/O ---------------------------------------------------------------------------
    def set_digital_output(self, index: int, on: bool, *, valve: int) -> None:
        with self._lock:
            self._do[index] = on
            if index == valve:
                self._valve_since = time.monotonic() if on else None
                self._vacuum_lost = False

    def digital_output(self, index: int) -> bool:
        with self._lock:
            return self._do[index]

    def digital_input(self, index: int, *, vacuum: int) -> bool:
        """The vacuum switch reads closed while the valve holds a part (and no loss)."""
        if index != vacuum:
            return False
        with self._lock:
            since = self._valve_since
            if since is None or not self.faults.part_present or self._vacuum_lost:
                return False
            held_s = time.monotonic() - since
            lost = self.faults.vacuum_loss_after_s
            if lost is not None and held_s >= self.VACUUM_RISE_S + lost:
                self._vacuum_lost = True
                return False
            return held_s >= self.VACUUM_RISE_S
