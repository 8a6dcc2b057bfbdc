"""Simulated arm: kinematic, timed by the H2515's joint-speed limits and a TCP speed cap.

Motions are trajectories in time on the runtime's clock: ``move_*`` returns at
once and the arm's state follows the trajectory as the clock advances. A long
straight move is accepted when its end is reachable and its waypoints are solved
as it starts to move (a line that leaves the reach on the way stops the arm before
it moves, as a controller's path error would), so a tick that commands it does not
wait for the simulator's IK. Faults:
generic ones from :mod:`hal.faults`, plus a protective stop halfway through the
motion after ``protective_stop_after_motions`` motions.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np

from core.calibration import perturbed
from core.frames import Pose
from hal.errors import ConfigError, EmergencyStop, ProtectiveStop, UnreachableError
from hal.faults import FaultConfig
from hal.interfaces import Arm, FaultLatch
from hal.kinematics import (
    H2515_HOME_Q_DEG,
    H2515_JOINT_SPEED_DEG_S,
    TOOL_INTO_SHELF,
    ArmModel,
    ArmSpec,
    Capsule,
    Profile,
    Vec,
    interp_pose,
    joint_move_path,
    line_joints,
    line_poses,
    link_capsules,
    matrix_to_quat,
    quat_to_matrix,
)
from hal.lifecycle import State
from hal.sim.arm_body import ArmBody
from hal.sim.runtime import SimRuntime
from hal.types import ArmState
from sim.world import FLOOR_Z_M


@dataclass(frozen=True, kw_only=True)
class SimArmConfig:
    """Simulated arm. Speeds in the names' units; the cap is the collaborative TCP limit."""

    base_m: tuple[float, float, float] = (0.5, -0.95, 0.40)
    joint_speed_deg_s: tuple[float, ...] = H2515_JOINT_SPEED_DEG_S
    tcp_speed_cap_mps: float = 0.25
    home_q_deg: tuple[float, ...] = H2515_HOME_Q_DEG
    #: How far the true base is from ``base_m`` (the calibrated base the arm moves by):
    #: this far in a direction and turned this much about an axis through the base, both
    #: drawn from ``seed``. The cup goes where the true base puts it. Zero: exact.
    calibration_error_m: float = 0.002
    calibration_error_deg: float = 0.1
    seed: int = 0
    #: A calibration's T_shelf_base (rows): the arm moves by its translation instead of
    #: ``base_m`` (the simulated truth stays ``base_m``; the error settings then do not
    #: apply). Its rotation must be within 1 degree of none (the model has no base tilt).
    calibrated_T_shelf_base: tuple[tuple[float, ...], ...] | None = None
    #: The arm has a body in the world: its links are drawn for the camera and a link
    #: that runs into a box, the shelf or the floor stops the arm (ProtectiveStop), as
    #: a real controller's collision detection does. Checked every this many steps.
    body: bool = True
    collision_check_every_steps: int = 12
    #: Injected stops: motions after this many stop halfway (ProtectiveStop) ...
    protective_stop_after_motions: int | None = None
    #: ... this many of them (None: every one; 1: a single stop, then motion is normal).
    protective_stops: int | None = None
    #: ... reported as the cell's emergency stop (EmergencyStop) instead.
    stop_is_estop: bool = False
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
        if not (0 <= self.calibration_error_m <= 0.1 and 0 <= self.calibration_error_deg <= 5):
            raise ConfigError(
                "calibration_error_m must be within [0, 0.1] and calibration_error_deg within "
                f"[0, 5], got {self.calibration_error_m}, {self.calibration_error_deg}"
            )
        T = self.calibrated_T_shelf_base
        if T is not None:
            R = np.asarray(T, dtype=np.float64)[:3, :3]
            if np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))) > 1.0:
                raise ConfigError(
                    "calibrated_T_shelf_base turns the base by more than 1 degree: the "
                    "simulated arm's model has no base rotation"
                )
        if self.collision_check_every_steps < 1:
            raise ConfigError("collision_check_every_steps must be >= 1")
        n = self.protective_stop_after_motions
        if n is not None and n < 0:
            raise ConfigError("protective_stop_after_motions must be >= 0")
        if self.protective_stops is not None and self.protective_stops < 1:
            raise ConfigError("protective_stops must be >= 1 (or unset: every motion)")


def _mm(position_m: Iterable[float]) -> tuple[float, ...]:
    """A position for a message, to the millimetre."""
    return tuple(round(float(v), 3) for v in position_m)


def true_base(config: SimArmConfig) -> Vec:
    """Where the simulated arm's base truly is: ``base_m`` with the calibration error
    drawn from the seed, or exactly ``base_m`` when a calibration is given."""
    T_base = np.eye(4)
    T_base[:3, 3] = config.base_m
    if config.calibrated_T_shelf_base is not None:
        return T_base
    rng = np.random.default_rng([config.seed, 11])
    return perturbed(T_base, config.calibration_error_m, config.calibration_error_deg, rng)


def believed_base_m(config: SimArmConfig) -> tuple[float, float, float]:
    """The base the arm moves by: its calibration's, else ``base_m``."""
    T = config.calibrated_T_shelf_base
    if T is None:
        return config.base_m
    return (float(T[0][3]), float(T[1][3]), float(T[2][3]))


#: Straight moves longer than this are solved as they start moving (see _Motion).
LAZY_LINE_MIN_M = 0.08

_Joints = tuple[list[Vec], Profile]


class _Motion:
    """A motion on the clock: joint waypoints (evenly spaced in path parameter), TCP
    poses for straight moves, the time profile, and an injected stop time.

    A long straight move is accepted once its end is known to be reachable, and its
    joint waypoints are solved when the motion first needs them after its start (the
    physics step that moves it), as a controller interpolates a line while it moves:
    a tick that commands a move does not wait for the simulator's IK of every
    waypoint. Until its start the arm is where it was, whether solved or not.
    """

    def __init__(
        self,
        motion_id: int,
        t0: float,
        q_a: Vec,
        poses: list[Vec] | None,
        joints: _Joints | Callable[[], _Joints | None],
        *,
        stop_midway: bool = False,
    ) -> None:
        self.motion_id, self.t0, self.q_a, self.poses = motion_id, t0, q_a, poses
        self._joints: _Joints | None = None if callable(joints) else joints
        self._solve = joints if callable(joints) else None
        self._stop_midway = stop_midway

    @property
    def solved(self) -> bool:
        return self._joints is not None

    def solve(self) -> bool:
        """Solve the waypoints now (once); False when the line leaves the arm's reach."""
        if self._joints is None and self._solve is not None:
            self._joints, self._solve = self._solve(), None
        return self._joints is not None

    def _j(self) -> _Joints:
        if self._joints is None:
            raise RuntimeError("motion not solved")  # SimArm._current solves first
        return self._joints

    @property
    def qs(self) -> list[Vec]:
        return self._j()[0]

    @property
    def duration_s(self) -> float:
        return self._j()[1].duration_s

    @property
    def stop_at_s(self) -> float | None:
        """Injected protective stop time: halfway through the motion."""
        return self.t0 + self.duration_s / 2 if self._stop_midway else None

    def until_stop(self, t: float) -> float:
        """``t``, or the injected stop's time when that came first."""
        stop = self.stop_at_s if self.solved else None  # not solved: not started
        return t if stop is None else min(t, stop)

    # Not solved means not started (SimArm._current solves a motion once it starts):
    # the path parameter is 0 and the arm is where it was.
    def s_at(self, t: float) -> float:
        return 0.0 if self._joints is None else self._joints[1].s_at(t - self.t0)

    def q_at(self, t: float) -> Vec:
        if self._joints is None:
            return self.q_a  # qs[0]
        qs = self.qs
        s = self.s_at(t) * (len(qs) - 1)
        i = min(int(s), len(qs) - 2)
        f = s - i
        return np.asarray((1 - f) * qs[i] + f * qs[i + 1])


class SimArm(Arm):
    """A kinematic arm on the simulated cell, drawn for the camera and stopped by collisions."""

    needs = ("runtime",)
    simulated = True

    def __init__(self, config: SimArmConfig, runtime: SimRuntime) -> None:
        super().__init__(config.faults)
        self.config = config
        self.runtime = runtime
        believed = believed_base_m(config)
        self.model = ArmModel(
            base_m=believed,
            joint_speed_deg_s=config.joint_speed_deg_s,
            tcp_speed_cap_mps=config.tcp_speed_cap_mps,
        )
        T_base = np.eye(4)
        T_base[:3, 3] = believed
        #: True pose = T_error @ the pose the arm believes (its calibrated base).
        self.T_error: Vec = true_base(config) @ np.linalg.inv(T_base)
        self._q = np.radians(config.home_q_deg)
        self._motion: _Motion | None = None
        self._next_id = 1
        self._motions_done = 0
        self._stops_injected = 0
        #: Every motion the arm accepted: (clock time, motion id). The ground truth of
        #: what moved and when, for fault campaigns and tests (the tree never reads it).
        self.started: list[tuple[float, int]] = []
        self._latch = FaultLatch()
        self._body: ArmBody | None = None
        self._steps = 0
        #: Guards the motion and the joint state only; taken last (see _on_step).
        self._motion_lock = threading.RLock()
        self._placed_q: Vec = np.full(6, np.nan)

    # --- lifecycle -----------------------------------------------------
    def _on_configure(self) -> None:
        if not self.config.body:
            return
        with self.runtime.lock:
            capsules = self.capsules_at(self.runtime.time_s)
            self._body = ArmBody(self.runtime.world, capsules, FLOOR_Z_M)
            self.runtime.robot_bodies.update(self._body.all_bodies)
            self.runtime.add_hook(self._on_step)

    def _on_cleanup(self) -> None:
        with self.runtime.lock:
            self.runtime.remove_hook(self._on_step)
            if self._body is not None:
                self.runtime.robot_bodies.difference_update(self._body.all_bodies)
                self._body.remove()
                self._body = None

    def _on_deactivate(self) -> None:
        self._halt(self.runtime.clock.now())

    # --- reads -----------------------------------------------------------
    def spec(self) -> ArmSpec:
        c = self.config
        return ArmSpec(
            base_m=believed_base_m(c),
            joint_speed_deg_s=c.joint_speed_deg_s,
            tcp_speed_cap_mps=c.tcp_speed_cap_mps,
            home_q_deg=c.home_q_deg,
        )

    def state(self) -> ArmState:
        with self._lock:
            self._require_configured("state")
            t = self._advance()
            m = self._current(t)
            q = self._q if m is None else m.q_at(t)
            T = self._believed_tcp_at(t)
            return ArmState(
                t_s=t,
                q_rad=tuple(float(v) for v in q),
                tcp=Pose(tuple(float(v) for v in T[:3, 3]), matrix_to_quat(T[:3, :3])),  # type: ignore[arg-type]
                moving=self._motion is not None,
                motion_id=self._next_id - 1,
                fault=self._latch.name,
            )

    def truly_moving(self) -> bool:
        """Ground truth for evaluations: whether the arm moves now, read without its
        link (which a fault may have cut). The world is first brought to the clock."""
        self.runtime.sync()
        t = self.runtime.clock.now()
        with self._motion_lock:
            m = self._current(t)
            if m is not None:
                m.solve()  # solved or not, its duration says whether it still moves
        if m is None or not m.solved:
            return False
        return t < m.t0 + m.duration_s and (m.stop_at_s is None or t < m.stop_at_s)

    def capsules_at(self, t: float) -> list[Capsule]:
        """The arm's links where they truly are at clock time ``t``."""
        return link_capsules([self.T_error @ F for F in self.model.frames(self._q_at(t))])

    def _q_at(self, t: float) -> Vec:
        with self._motion_lock:
            m = self._current(t)
            return self._q if m is None else m.q_at(m.until_stop(t))

    def tcp_at(self, t: float) -> Vec:
        """Where the TCP truly is at clock time ``t`` (the suction cup, each physics step)."""
        out: Vec = self.T_error @ self._believed_tcp_at(t)
        return out

    def _believed_tcp_at(self, t: float) -> Vec:
        """The TCP transform by the arm's own (calibrated) model: what it reports."""
        with self._motion_lock:
            m = self._current(t)
            if m is None:
                return self.model.fk(self._q)
            t = m.until_stop(t)
            if m.poses is not None:
                return interp_pose(m.poses, m.s_at(t))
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
            q_a = self._q.copy()
            qs, profile = joint_move_path(
                self.model, q_a, np.asarray(q_rad, dtype=float), speed_frac=speed_frac
            )
            return self._start(q_a, None, (qs, profile))

    def move_linear(self, target: Pose, *, speed_mps: float | None = None) -> int:
        with self._lock:
            self._begin_command("move_linear")
            speed = min(speed_mps or self.config.tcp_speed_cap_mps, self.config.tcp_speed_cap_mps)
            if speed <= 0:
                raise ValueError(f"speed_mps must be > 0, got {speed_mps}")
            T1 = np.eye(4)
            T1[:3, :3] = quat_to_matrix(target.quat_xyzw)
            T1[:3, 3] = target.position_m
            q_a = self._q.copy()
            poses = line_poses(self.model, q_a, T1)
            long = float(np.linalg.norm(T1[:3, 3] - poses[0][:3, 3])) > LAZY_LINE_MIN_M
            if long and self.model.ik(T1, q_a) is not None:
                # The end is reachable: accepted now, the waypoints solved as it starts.
                return self._start(q_a, poses, lambda: line_joints(self.model, q_a, poses, speed))
            joints = line_joints(self.model, q_a, poses, speed)
            if joints is None:
                raise UnreachableError(
                    f"arm: cannot reach {_mm(target.position_m)} on a straight line"
                )
            return self._start(q_a, poses, joints)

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

    def _start(
        self, q_a: Vec, poses: list[Vec] | None, joints: _Joints | Callable[[], _Joints | None]
    ) -> int:
        now = self.runtime.clock.now()
        self._halt(now)
        m = _Motion(self._next_id, now, q_a, poses, joints, stop_midway=self._stop_this_motion())
        self._next_id += 1
        self._motions_done += 1
        self.started.append((now, m.motion_id))
        with self._motion_lock:
            self._motion = m
        return m.motion_id

    def _stop_this_motion(self) -> bool:
        """An injected stop for the motion about to start."""
        cfg = self.config
        limit = cfg.protective_stop_after_motions
        if limit is None or self._motions_done < limit:
            return False
        # Counted when a stop fires: a motion replaced before its halfway point is not one.
        return cfg.protective_stops is None or self._stops_injected < cfg.protective_stops

    def _advance(self) -> float:
        """Bring the arm to the clock's time; returns that time."""
        self.runtime.sync()
        t = self.runtime.clock.now()
        m = self._current(t)
        if m is None or not m.solved:  # not solved: not started, nothing to bring up to date
            return t
        if m.stop_at_s is not None and t >= m.stop_at_s:
            self._halt(m.stop_at_s)
            self._stops_injected += 1
            error = EmergencyStop if self.config.stop_is_estop else ProtectiveStop
            what = "emergency" if self.config.stop_is_estop else "protective"
            self._latch.set(error(f"arm: {what} stop during motion {m.motion_id} (injected)"))
        elif t >= m.t0 + m.duration_s:
            with self._motion_lock:
                if self._motion is m:
                    self._q, self._motion = m.qs[-1].copy(), None
        return t

    def _on_step(self, t: float) -> None:
        """Each physics step (the world's thread, under its lock): the links follow the
        arm when it moved; every few steps of a motion, collisions.

        Only the motion lock is taken here, never the device's: the device's methods
        hold their lock while they step the world, so taking it here would deadlock.
        """
        if self._faults.comms_down and self._motion is not None:
            self._halt(t)  # the controller's watchdog: the station went quiet, so it stops
        body = self._body
        if body is None:
            return
        q = self._q_at(t)
        moving = self._motion is not None
        if not moving and np.array_equal(q, self._placed_q):
            return
        body.place(link_capsules([self.T_error @ F for F in self.model.frames(q)]))
        self._placed_q = q
        self._steps += 1
        if not moving or self._steps % self.config.collision_check_every_steps:
            return
        contacts = body.new_contacts()
        if contacts:
            self._halt(t)
            link, what = contacts[0]
            self._latch.set(ProtectiveStop(f"arm: collision: the {link} ran into {what}"))

    def _current(self, t: float) -> _Motion | None:
        """The motion, solved if it has started by ``t``. A straight line that turns out
        to leave the arm's reach stops the arm before it moves (ProtectiveStop)."""
        with self._motion_lock:
            m = self._motion
            if m is None or m.solved or t <= m.t0 or m.solve():
                return m
            self._q, self._motion = m.q_a, None
            assert m.poses is not None  # only straight moves are solved late
            where = _mm(m.poses[-1][:3, 3])
            self._latch.set(
                ProtectiveStop(f"arm: the straight line to {where} leaves the arm's reach")
            )
            return None

    def _halt(self, t: float) -> None:
        with self._motion_lock:
            m = self._current(t)
            if m is not None:
                self._q = m.q_at(t)
                self._motion = None
