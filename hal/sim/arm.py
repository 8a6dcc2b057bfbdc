"""Simulated arm: kinematic, timed by the H2515's joint-speed limits and a TCP speed cap.

Motions are trajectories in time on the runtime's clock: ``move_*`` returns at
once and the arm's state follows the trajectory as the clock advances. Faults:
generic ones from :mod:`hal.faults`, plus a protective stop halfway through the
motion after ``protective_stop_after_motions`` motions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hal.errors import ConfigError, ProtectiveStop, UnreachableError
from hal.faults import FaultConfig
from hal.interfaces import Arm, FaultLatch
from hal.lifecycle import State
from hal.sim.kinematics import (
    H2515_JOINT_SPEED_DEG_S,
    PEAK_OVER_MEAN,
    TOOL_INTO_SHELF,
    ArmModel,
    Vec,
    matrix_to_quat,
    quat_to_matrix,
    smoothstep,
)
from hal.sim.runtime import SimRuntime
from hal.types import ArmState, Pose

#: Home: folded in front of the shelf, tool pointing into it.
HOME_Q_DEG = (90.0, -31.1, 174.9, 0.0, -143.8, 90.0)


@dataclass(frozen=True, kw_only=True)
class SimArmConfig:
    """Simulated arm. Speeds in the names' units; the cap is the collaborative TCP limit."""

    base_m: tuple[float, float, float] = (0.5, -0.85, 0.40)
    joint_speed_deg_s: tuple[float, ...] = H2515_JOINT_SPEED_DEG_S
    tcp_speed_cap_mps: float = 0.25
    home_q_deg: tuple[float, ...] = HOME_Q_DEG
    protective_stop_after_motions: int | None = None
    faults: FaultConfig = field(default_factory=FaultConfig)

    def __post_init__(self) -> None:
        if len(self.joint_speed_deg_s) != 6 or min(self.joint_speed_deg_s) <= 0:
            raise ConfigError("joint_speed_deg_s must be 6 speeds > 0")
        if not 0 < self.tcp_speed_cap_mps <= 1.0:
            raise ConfigError(
                f"tcp_speed_cap_mps must be within (0, 1], got {self.tcp_speed_cap_mps}"
            )
        if len(self.home_q_deg) != 6:
            raise ConfigError("home_q_deg must have 6 angles")
        n = self.protective_stop_after_motions
        if n is not None and n < 0:
            raise ConfigError("protective_stop_after_motions must be >= 0")


@dataclass(frozen=True)
class _Motion:
    motion_id: int
    t0: float
    duration_s: float
    qs: list[Vec]  # waypoints, evenly spaced in path parameter
    poses: list[Vec] | None  # TCP transforms for linear moves
    stop_at_s: float | None = None  # injected protective stop time

    def s_at(self, t: float) -> float:
        if self.duration_s <= 0:
            return 1.0
        return smoothstep((t - self.t0) / self.duration_s)

    def q_at(self, t: float) -> Vec:
        s = self.s_at(t) * (len(self.qs) - 1)
        i = min(int(s), len(self.qs) - 2)
        f = s - i
        return np.asarray((1 - f) * self.qs[i] + f * self.qs[i + 1])


class SimArm(Arm):
    """A kinematic arm on the simulated cell (not rendered, does not collide)."""

    def __init__(self, config: SimArmConfig, runtime: SimRuntime) -> None:
        super().__init__(config.faults)
        self.config = config
        self.runtime = runtime
        self.model = ArmModel(
            base_m=config.base_m,
            joint_speed_deg_s=config.joint_speed_deg_s,
            tcp_speed_cap_mps=config.tcp_speed_cap_mps,
        )
        self._q = np.radians(config.home_q_deg)
        self._motion: _Motion | None = None
        self._next_id = 1
        self._motions_done = 0
        self._latch = FaultLatch()

    # --- lifecycle -----------------------------------------------------
    def _on_deactivate(self) -> None:
        self._halt(self.runtime.clock.now())

    # --- reads -----------------------------------------------------------
    def state(self) -> ArmState:
        with self._lock:
            self._require_configured("state")
            t = self._advance()
            T = self.model.fk(self._q)
            return ArmState(
                t_s=t,
                q_rad=tuple(float(v) for v in self._q),
                tcp=Pose(tuple(float(v) for v in T[:3, 3]), matrix_to_quat(T[:3, :3])),  # type: ignore[arg-type]
                moving=self._motion is not None,
                motion_id=self._next_id - 1,
                fault=self._latch.name,
            )

    def tcp_at(self, t: float) -> Vec:
        """TCP transform at clock time ``t`` (used by the suction cup each physics step)."""
        with self._lock:
            m = self._motion
            if m is None:
                return self.model.fk(self._q)
            if m.stop_at_s is not None:
                t = min(t, m.stop_at_s)
            if m.poses is not None:
                return _interp_pose(m.poses, m.s_at(t))
            return self.model.fk(m.q_at(t))

    def check(self) -> None:
        with self._lock:
            self._require_configured("check")
            self._advance()
            self._latch.check()

    def reset_fault(self) -> None:
        with self._lock:
            self._latch.clear()

    # --- commands ----------------------------------------------------------
    def move_joint(self, q_rad: tuple[float, ...], *, speed_frac: float = 1.0) -> int:
        with self._lock:
            self._begin_command("move_joint")
            if len(q_rad) != 6 or not 0 < speed_frac <= 1:
                raise ValueError("move_joint needs 6 angles and 0 < speed_frac <= 1")
            q0, q1 = self._q.copy(), np.asarray(q_rad, dtype=float)
            qs = [q0 + (q1 - q0) * k / 10 for k in range(11)]
            path_m = sum(
                float(np.linalg.norm(self.model.fk(qs[k + 1])[:3, 3] - self.model.fk(qs[k])[:3, 3]))
                for k in range(10)
            )
            duration = max(
                self.model.joint_time_s(q0, q1, speed_frac),
                PEAK_OVER_MEAN * path_m / (self.config.tcp_speed_cap_mps * speed_frac),
            )
            return self._start(qs, None, duration)

    def move_linear(self, target: Pose, *, speed_mps: float | None = None) -> int:
        with self._lock:
            self._begin_command("move_linear")
            speed = min(speed_mps or self.config.tcp_speed_cap_mps, self.config.tcp_speed_cap_mps)
            if speed <= 0:
                raise ValueError(f"speed_mps must be > 0, got {speed_mps}")
            T0 = self.model.fk(self._q)
            T1 = np.eye(4)
            T1[:3, :3] = quat_to_matrix(target.quat_xyzw)
            T1[:3, 3] = target.position_m
            dist = float(np.linalg.norm(T1[:3, 3] - T0[:3, 3]))
            n = max(2, math.ceil(dist / 0.02))
            poses = [_interp_pose([T0, T1], k / n) for k in range(n + 1)]
            qs = [self._q.copy()]
            for T in poses[1:]:
                q = self.model.ik(T, qs[-1])
                if q is None:
                    p = tuple(round(float(v), 3) for v in target.position_m)
                    raise UnreachableError(f"arm: cannot reach {p} on a straight line")
                qs.append(q)
            seg_s = (
                max(self.model.joint_time_s(qs[k], qs[k + 1]) / PEAK_OVER_MEAN for k in range(n))
                * n
            )
            duration = PEAK_OVER_MEAN * max(dist / speed, seg_s)
            return self._start(qs, poses, duration)

    def stop(self) -> None:
        with self._lock:
            if self.lifecycle in (State.UNCONFIGURED, State.FINALIZED):
                return
            self._halt(self.runtime.clock.now())

    def home_pose(self) -> Pose:
        T = self.model.fk(np.radians(self.config.home_q_deg))
        return Pose(tuple(float(v) for v in T[:3, 3]), TOOL_INTO_SHELF)  # type: ignore[arg-type]

    # --- internals -------------------------------------------------------------
    def _begin_command(self, method: str) -> None:
        self._require_active(method)
        self._advance()
        self._latch.check()

    def _start(self, qs: list[Vec], poses: list[Vec] | None, duration: float) -> int:
        now = self.runtime.clock.now()
        self._halt(now)
        limit = self.config.protective_stop_after_motions
        stop_at = now + duration / 2 if limit is not None and self._motions_done >= limit else None
        m = _Motion(self._next_id, now, duration, qs, poses, stop_at)
        self._next_id += 1
        self._motions_done += 1
        self._motion = m
        return m.motion_id

    def _advance(self) -> float:
        """Bring the arm to the clock's time; returns that time."""
        self.runtime.sync()
        t = self.runtime.clock.now()
        m = self._motion
        if m is None:
            return t
        if m.stop_at_s is not None and t >= m.stop_at_s:
            self._halt(m.stop_at_s)
            self._latch.set(
                ProtectiveStop(f"arm: protective stop during motion {m.motion_id} (injected)")
            )
        elif t >= m.t0 + m.duration_s:
            self._q = m.qs[-1].copy()
            self._motion = None
        return t

    def _halt(self, t: float) -> None:
        m = self._motion
        if m is not None:
            self._q = m.q_at(t)
            self._motion = None


def _interp_pose(poses: list[Vec], s: float) -> Vec:
    """Pose at path parameter ``s`` along a piecewise path (position lerp, rotation slerp)."""
    k = s * (len(poses) - 1)
    i = min(int(k), len(poses) - 2)
    f = k - i
    A, B = poses[i], poses[i + 1]
    T = np.eye(4)
    T[:3, 3] = (1 - f) * A[:3, 3] + f * B[:3, 3]
    T[:3, :3] = _slerp(A[:3, :3], B[:3, :3], f)
    return T


def _slerp(Ra: Vec, Rb: Vec, f: float) -> Vec:
    qa, qb = np.array(matrix_to_quat(Ra)), np.array(matrix_to_quat(Rb))
    d = float(np.dot(qa, qb))
    if d < 0:
        qb, d = -qb, -d
    if d > 0.9995:
        q = qa + f * (qb - qa)
    else:
        th = math.acos(d)
        q = (math.sin((1 - f) * th) * qa + math.sin(f * th) * qb) / math.sin(th)
    q /= np.linalg.norm(q)
    return quat_to_matrix((float(q[0]), float(q[1]), float(q[2]), float(q[3])))
