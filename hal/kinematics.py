"""Kinematic model of the arm: forward kinematics, IK, motion timing, and the arm's spec.

:class:`ArmSpec` is what an arm backend supplies for planning: where its base stands
in the shelf frame, its joint-speed limits, the collaborative TCP cap and its home
pose. The simulated arm moves by this model; the planner times the robot with it.

The geometry approximates a Doosan H2515 (6 axes, 1.5 m reach) as a PUMA-style
arm with a spherical wrist: 0.80 m upper arm, 0.70 m forearm, plus a 0.28 m wrist
and suction tool. It is not the vendor's kinematic model; it exists so that robot
times obey the H2515's joint-speed limits and the collaborative TCP speed cap.

Moves follow a trapezoidal velocity profile: each joint (and the TCP) may
accelerate to its speed limit, cruise and decelerate; the slowest of them sets
the move's duration and every other axis is slowed to stay in sync.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

Vec = npt.NDArray[np.float64]

#: Doosan H2515 joint-speed limits (deg/s), J1..J6.
H2515_JOINT_SPEED_DEG_S = (100.0, 80.0, 100.0, 180.0, 180.0, 225.0)
#: Seconds for a joint to reach its speed limit (accel = limit / this).
JOINT_RAMP_S = 0.3
#: Collaborative TCP acceleration limit, m/s^2.
TCP_ACCEL_MPS2 = 1.0


@dataclass(frozen=True)
class Profile:
    """A normalised trapezoidal time scaling: s goes 0 -> 1 in ``duration_s``."""

    duration_s: float
    ramp_s: float

    def s_at(self, t: float) -> float:
        T, ta = self.duration_s, self.ramp_s
        if T <= 0 or t >= T:
            return 1.0
        if t <= 0:
            return 0.0
        v = 1.0 / (T - ta)  # peak rate, so that the area under the profile is 1
        if t < ta:
            return 0.5 * v * t * t / ta
        if t <= T - ta:
            return v * (t - ta / 2)
        return 1.0 - 0.5 * v * (T - t) ** 2 / ta


def trapezoid(length: float, v_max: float, a_max: float) -> Profile:
    """Fastest profile covering ``length`` with speed and acceleration limits."""
    length = abs(length)
    if length <= 0:
        return Profile(0.0, 0.0)
    if length >= v_max * v_max / a_max:
        ramp = v_max / a_max
        return Profile(length / v_max + ramp, ramp)
    ramp = math.sqrt(length / a_max)
    return Profile(2 * ramp, ramp)


def slowest(profiles: list[Profile]) -> Profile:
    return max(profiles, key=lambda p: p.duration_s, default=Profile(0.0, 0.0))


# Standard DH rows (a_m, alpha_rad, d_m, theta_offset_rad).
_DH = (
    (0.0, math.pi / 2, 0.20, 0.0),
    (0.80, 0.0, 0.0, 0.0),
    (0.0, math.pi / 2, 0.0, math.pi / 2),
    (0.0, -math.pi / 2, 0.70, 0.0),
    (0.0, math.pi / 2, 0.0, 0.0),
    (0.0, 0.0, 0.28, 0.0),
)


#: cos and sin of each DH row's twist: the same for every pose, so computed once.
_TWIST = tuple((math.cos(alpha), math.sin(alpha)) for _a, alpha, _d, _off in _DH)


def _dh_cs(a: float, ca: float, sa: float, d: float, theta: float) -> Vec:
    ct, st = math.cos(theta), math.sin(theta)
    return np.array(
        (
            (ct, -st * ca, st * sa, a * ct),
            (st, ct * ca, -ct * sa, a * st),
            (0.0, sa, ca, d),
            (0.0, 0.0, 0.0, 1.0),
        )
    )


def _jacobian(frames: list[Vec]) -> Vec:
    """Geometric Jacobian (6 x 6: linear rows, then angular) from the joint frames."""
    F = np.asarray(frames[:6])
    z, p = F[:, :3, 2], F[:, :3, 3]
    r = frames[-1][:3, 3] - p
    J = np.empty((6, 6))
    # z x r written out: numpy.cross's arithmetic, without its per-call overhead (it
    # dominated the IK, which runs inside a motion command, i.e. inside a tick).
    J[0] = z[:, 1] * r[:, 2] - z[:, 2] * r[:, 1]
    J[1] = z[:, 2] * r[:, 0] - z[:, 0] * r[:, 2]
    J[2] = z[:, 0] * r[:, 1] - z[:, 1] * r[:, 0]
    J[3:] = z.T
    return J


#: The IK's damping term (lambda = 0.05), built once.
_DAMPING = 0.05**2 * np.eye(6)


@dataclass(frozen=True)
class ArmModel:
    """Where the arm's base is (shelf frame) and its limits."""

    base_m: tuple[float, float, float] = (0.5, -0.95, 0.40)
    joint_speed_deg_s: tuple[float, ...] = H2515_JOINT_SPEED_DEG_S
    tcp_speed_cap_mps: float = 0.25

    def frames(self, q: Vec) -> list[Vec]:
        """4x4 transforms of the base and each joint frame, in the shelf frame."""
        T = np.eye(4)
        T[:3, 3] = self.base_m
        out = [T]
        for (a, _alpha, d, off), (ca, sa), qi in zip(_DH, _TWIST, q, strict=True):
            T = T @ _dh_cs(a, ca, sa, d, qi + off)
            out.append(T)
        return out

    def fk(self, q: Vec) -> Vec:
        """TCP transform (tool z axis = suction direction)."""
        return self.frames(q)[-1]

    def jacobian(self, q: Vec) -> Vec:
        return _jacobian(self.frames(q))

    def ik(self, T_target: Vec, q0: Vec, *, iters: int = 200, tol_m: float = 1e-4) -> Vec | None:
        """Damped least squares from ``q0``; None when the pose is out of reach."""
        q = np.array(q0, dtype=float)
        p_target, R_target = T_target[:3, 3], T_target[:3, :3]
        e = np.empty(6)
        for _ in range(iters):
            fr = self.frames(q)
            T = fr[-1]
            e_p = p_target - T[:3, 3]
            e_r = _rotvec(R_target @ T[:3, :3].T)
            if math.sqrt(e_p.dot(e_p)) < tol_m and math.sqrt(e_r.dot(e_r)) < 1e-3:
                return q
            e[:3], e[3:] = e_p, 0.3 * e_r
            J = _jacobian(fr)  # from this iteration's frames: one forward pass, not two
            J[3:] *= 0.3
            dq = J.T @ np.linalg.solve(J @ J.T + _DAMPING, e)
            q = q + np.minimum(np.maximum(dq, -0.3), 0.3)
        return None

    def joint_profile(self, dq: Vec, speed_frac: float = 1.0) -> Profile:
        """Profile of a synchronised joint move by ``dq`` (rad) within the joint limits."""
        v = np.radians(self.joint_speed_deg_s) * speed_frac
        return slowest(
            [
                trapezoid(float(d), float(vi), float(vi) / JOINT_RAMP_S)
                for d, vi in zip(dq, v, strict=True)
            ]
        )


def joint_move_path(
    model: ArmModel, q_a: Vec, q_b: Vec, n: int = 10, speed_frac: float = 1.0
) -> tuple[list[Vec], Profile]:
    """Waypoints of a joint-interpolated move and its profile (joint limits and TCP cap)."""
    q_a, q_b = np.asarray(q_a, dtype=float), np.asarray(q_b, dtype=float)
    qs = [q_a + (q_b - q_a) * k / n for k in range(n + 1)]
    path_m = sum(
        float(np.linalg.norm(model.fk(qs[k + 1])[:3, 3] - model.fk(qs[k])[:3, 3])) for k in range(n)
    )
    tcp = trapezoid(path_m, model.tcp_speed_cap_mps * speed_frac, TCP_ACCEL_MPS2)
    return qs, slowest([model.joint_profile(q_b - q_a, speed_frac), tcp])


def linear_move_path(
    model: ArmModel, q_a: Vec, T_b: Vec, speed_mps: float
) -> tuple[list[Vec], list[Vec], Profile] | None:
    """Joint waypoints, TCP poses and profile of a straight-line move; None if unreachable."""
    poses = line_poses(model, q_a, T_b)
    joints = line_joints(model, q_a, poses, speed_mps)
    return None if joints is None else (joints[0], poses, joints[1])


def line_poses(model: ArmModel, q_a: Vec, T_b: Vec) -> list[Vec]:
    """TCP poses every 2 cm (at least 3) along the straight line from ``fk(q_a)`` to ``T_b``."""
    T_a = model.fk(q_a)
    dist = float(np.linalg.norm(T_b[:3, 3] - T_a[:3, 3]))
    n = max(2, math.ceil(dist / 0.02))
    return [interp_pose([T_a, T_b], k / n) for k in range(n + 1)]


def line_joints(
    model: ArmModel, q_a: Vec, poses: list[Vec], speed_mps: float
) -> tuple[list[Vec], Profile] | None:
    """Joint waypoints through ``poses`` (each IK from the last) and the move's profile;
    None when a pose is out of reach."""
    qs = [np.asarray(q_a, dtype=float)]
    for T in poses[1:]:
        q = model.ik(T, qs[-1])
        if q is None:
            return None
        qs.append(q)
    n = len(poses) - 1
    dist = float(np.linalg.norm(poses[-1][:3, 3] - poses[0][:3, 3]))
    # Each joint's rate along the line, per unit of path parameter, at its worst segment.
    rates = np.max(np.abs(np.diff(np.asarray(qs), axis=0)), axis=0) * n
    speed = min(speed_mps, model.tcp_speed_cap_mps)
    return qs, slowest([model.joint_profile(rates), trapezoid(dist, speed, TCP_ACCEL_MPS2)])


def interp_pose(poses: list[Vec], s: float) -> Vec:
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


def _rotvec(R: Vec) -> Vec:
    """Rotation vector (axis * angle) of a rotation matrix."""
    c = max(-1.0, min(1.0, (float(R[0, 0] + R[1, 1] + R[2, 2]) - 1) / 2))
    angle = math.acos(c)
    if angle < 1e-9:
        return np.zeros(3)
    if math.pi - angle < 1e-6:
        w, V = np.linalg.eigh((R + R.T) / 2)
        axis: Vec = V[:, int(np.argmax(w))]
        return axis * angle
    skew: Vec = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return skew * (angle / (2 * math.sin(angle)))


def quat_to_matrix(q: tuple[float, float, float, float]) -> Vec:
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat(R: Vec) -> tuple[float, float, float, float]:
    w = math.sqrt(max(0.0, 1 + R[0, 0] + R[1, 1] + R[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1 + R[0, 0] - R[1, 1] - R[2, 2])) / 2, R[2, 1] - R[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1 - R[0, 0] + R[1, 1] - R[2, 2])) / 2, R[0, 2] - R[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1 - R[0, 0] - R[1, 1] + R[2, 2])) / 2, R[1, 0] - R[0, 1])
    n = math.sqrt(w * w + x * x + y * y + z * z)
    return (x / n, y / n, z / n, w / n)


#: Tool pointing into the shelf (+y): the orientation for suction on a front face.
TOOL_INTO_SHELF = matrix_to_quat(np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]]))

#: Home of the H2515 here: parked at the drop zone (the cup at (1.15, -0.40, 0.45), tool
#: pointing into the shelf), to the right of the shelf and below the camera's view, so
#: that the camera sees the whole shelf while the arm waits. (Folded in front of the
#: shelf, as before, the arm hid the middle of the lowest boards from the camera.) The
#: base stands 9 cm in front of the camera, below it: the shoulder is out of its view.
H2515_HOME_Q_DEG = (22.6, -66.6, 123.1, 70.9, -77.8, 58.6)


@dataclass(frozen=True, kw_only=True)
class ArmSpec:
    """An arm as the planner needs it. Units in the names; ``base_m`` in the shelf frame."""

    base_m: tuple[float, float, float] = (0.5, -0.95, 0.40)
    joint_speed_deg_s: tuple[float, ...] = H2515_JOINT_SPEED_DEG_S
    tcp_speed_cap_mps: float = 0.25
    home_q_deg: tuple[float, ...] = H2515_HOME_Q_DEG

    @property
    def home_q_rad(self) -> tuple[float, ...]:
        return tuple(math.radians(v) for v in self.home_q_deg)

    def model(self) -> ArmModel:
        return ArmModel(
            base_m=self.base_m,
            joint_speed_deg_s=self.joint_speed_deg_s,
            tcp_speed_cap_mps=self.tcp_speed_cap_mps,
        )


@dataclass(frozen=True)
class Capsule:
    """One link of the arm as a capsule: its axis from ``p0_m`` to ``p1_m``, its radius."""

    name: str
    p0_m: Vec
    p1_m: Vec
    radius_m: float


#: The suction cup's length at the end of the tool (the part that may touch a face).
CUP_LENGTH_M = 0.04
#: The H2515's links as capsules between joint frames of the model (index into
#: ArmModel.frames): roughly its housing's dimensions.
_LINKS = (
    ("column", 0, 1, 0.090),
    ("upper arm", 1, 2, 0.075),
    ("forearm", 3, 4, 0.060),
    ("wrist", 5, 6, 0.045),
)


def link_capsules(frames: list[Vec]) -> list[Capsule]:
    """The arm's links (and the cup) as capsules, for frames from :meth:`ArmModel.frames`
    (or those frames moved by a calibration error): what the camera sees of the arm and
    what may collide."""
    out = []
    tcp = frames[-1]
    cup_start = tcp[:3, 3] - tcp[:3, 2] * CUP_LENGTH_M
    for name, i, j, r in _LINKS:
        p0, p1 = frames[i][:3, 3], frames[j][:3, 3]
        if name == "wrist":  # its rounded end stops where the cup begins
            p1 = cup_start - tcp[:3, 2] * r
        out.append(Capsule(name, p0.copy(), p1.copy(), r))
    out.append(Capsule("cup", cup_start, tcp[:3, 3].copy(), 0.025))
    return out
