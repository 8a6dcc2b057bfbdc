"""Kinematic model of the simulated arm: forward kinematics, IK and motion timing.

The geometry approximates a Doosan H2515 (6 axes, 1.5 m reach) as a PUMA-style
arm with a spherical wrist: 0.80 m upper arm, 0.70 m forearm, plus a 0.28 m wrist
and suction tool. It is not the vendor's kinematic model; it exists so that robot
times obey the H2515's joint-speed limits and the collaborative TCP speed cap.

Moves use a smoothstep time scaling (peak speed 1.5 x mean), so a move's
duration is 1.5 x the slowest joint's (or the TCP's) distance over its limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

Vec = npt.NDArray[np.float64]

#: Doosan H2515 joint-speed limits (deg/s), J1..J6.
H2515_JOINT_SPEED_DEG_S = (100.0, 80.0, 100.0, 180.0, 180.0, 225.0)
PEAK_OVER_MEAN = 1.5

# Standard DH rows (a_m, alpha_rad, d_m, theta_offset_rad).
_DH = (
    (0.0, math.pi / 2, 0.20, 0.0),
    (0.80, 0.0, 0.0, 0.0),
    (0.0, math.pi / 2, 0.0, math.pi / 2),
    (0.0, -math.pi / 2, 0.70, 0.0),
    (0.0, math.pi / 2, 0.0, 0.0),
    (0.0, 0.0, 0.28, 0.0),
)


def _dh(a: float, alpha: float, d: float, theta: float) -> Vec:
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0, sa, ca, d],
            [0, 0, 0, 1.0],
        ]
    )


@dataclass(frozen=True)
class ArmModel:
    """Where the arm's base is (shelf frame) and its limits."""

    base_m: tuple[float, float, float] = (0.5, -0.85, 0.40)
    joint_speed_deg_s: tuple[float, ...] = H2515_JOINT_SPEED_DEG_S
    tcp_speed_cap_mps: float = 0.25

    def frames(self, q: Vec) -> list[Vec]:
        """4x4 transforms of the base and each joint frame, in the shelf frame."""
        T = np.eye(4)
        T[:3, 3] = self.base_m
        out = [T]
        for (a, alpha, d, off), qi in zip(_DH, q, strict=True):
            T = T @ _dh(a, alpha, d, qi + off)
            out.append(T)
        return out

    def fk(self, q: Vec) -> Vec:
        """TCP transform (tool z axis = suction direction)."""
        return self.frames(q)[-1]

    def jacobian(self, q: Vec) -> Vec:
        fr = self.frames(q)
        p_e = fr[-1][:3, 3]
        J = np.zeros((6, 6))
        for i in range(6):
            z, p = fr[i][:3, 2], fr[i][:3, 3]
            J[:3, i] = np.cross(z, p_e - p)
            J[3:, i] = z
        return J

    def ik(self, T_target: Vec, q0: Vec, *, iters: int = 200, tol_m: float = 1e-4) -> Vec | None:
        """Damped least squares from ``q0``; None when the pose is out of reach."""
        q = np.array(q0, dtype=float)
        lam = 0.05
        for _ in range(iters):
            T = self.fk(q)
            e_p = T_target[:3, 3] - T[:3, 3]
            e_r = _rotvec(T_target[:3, :3] @ T[:3, :3].T)
            if np.linalg.norm(e_p) < tol_m and np.linalg.norm(e_r) < 1e-3:
                return q
            e = np.concatenate([e_p, 0.3 * e_r])
            J = self.jacobian(q)
            J[3:] *= 0.3
            dq = J.T @ np.linalg.solve(J @ J.T + lam**2 * np.eye(6), e)
            q = q + np.clip(dq, -0.3, 0.3)
        return None

    def joint_time_s(self, q_a: Vec, q_b: Vec, speed_frac: float = 1.0) -> float:
        """Time of a synchronised joint move limited by the joint speeds (smoothstep)."""
        v = np.radians(self.joint_speed_deg_s) * speed_frac
        return PEAK_OVER_MEAN * float(np.max(np.abs(np.asarray(q_b) - np.asarray(q_a)) / v))


def _rotvec(R: Vec) -> Vec:
    """Rotation vector (axis * angle) of a rotation matrix."""
    c = max(-1.0, min(1.0, (np.trace(R) - 1) / 2))
    angle = math.acos(c)
    if angle < 1e-9:
        return np.zeros(3)
    if math.pi - angle < 1e-6:
        w, V = np.linalg.eigh((R + R.T) / 2)
        axis = V[:, int(np.argmax(w))]
        return axis * angle
    axis = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / (
        2 * math.sin(angle)
    )
    return axis * angle


def smoothstep(s: float) -> float:
    s = min(1.0, max(0.0, s))
    return s * s * (3 - 2 * s)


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
