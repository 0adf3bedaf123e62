"""UR arm kinematics (published DH parameters) and the trapezoidal motion profiles of moveJ/moveL."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

# d1, a2, a3, d4, d5, d6 (metres), Universal Robots' published DH parameters.
DH = {
    "UR5e": (0.1625, -0.425, -0.3922, 0.1333, 0.0997, 0.0996),
    "UR10e": (0.1807, -0.6127, -0.57155, 0.17415, 0.11985, 0.11655),
    "UR16e": (0.1807, -0.4784, -0.36, 0.17415, 0.11985, 0.11655),
    "UR20": (0.2363, -0.862, -0.7287, 0.201, 0.1593, 0.1543),
    "UR30": (0.2363, -0.637, -0.5037, 0.201, 0.1593, 0.1543),
}
ALPHA = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)
HOME_Q = (0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0)


class IKError(ValueError):
    """No joint solution reaches the pose."""


def pose_to_matrix(pose: np.ndarray | list[float]) -> np.ndarray:
    """A UR pose [x, y, z, rx, ry, rz] (rotation vector) as a 4x4 transform."""
    t = np.eye(4)
    t[:3, :3] = Rotation.from_rotvec(np.asarray(pose[3:6], float)).as_matrix()
    t[:3, 3] = pose[:3]
    return t


def matrix_to_pose(t: np.ndarray) -> list[float]:
    """A 4x4 transform as a UR pose [x, y, z, rx, ry, rz]."""
    rv = Rotation.from_matrix(t[:3, :3]).as_rotvec()
    return [float(v) for v in (*t[:3, 3], *rv)]


class Arm:
    """Forward and inverse kinematics of one UR model with a TCP offset."""

    def __init__(self, model: str = "UR10e") -> None:
        if model not in DH:
            raise ValueError(f"unknown UR model {model!r}; known: {sorted(DH)}")
        self.model = model
        d1, a2, a3, d4, d5, d6 = DH[model]
        self.d = (d1, 0.0, 0.0, d4, d5, d6)
        self.a = (0.0, a2, a3, 0.0, 0.0, 0.0)
        self.tcp = np.eye(4)
        self.reach = abs(a2) + abs(a3) + d5 + d6

    def frames(self, q: np.ndarray) -> list[np.ndarray]:
        """Base-to-joint-i transforms, i = 0..6 (the last is the flange)."""
        out = [np.eye(4)]
        t = np.eye(4)
        for i in range(6):
            ct, st = math.cos(q[i]), math.sin(q[i])
            ca, sa = math.cos(ALPHA[i]), math.sin(ALPHA[i])
            t = t @ np.array(
                [
                    [ct, -st * ca, st * sa, self.a[i] * ct],
                    [st, ct * ca, -ct * sa, self.a[i] * st],
                    [0.0, sa, ca, self.d[i]],
                    [0.0, 0.0, 0.0, 1.0],
                ]
            )
            out.append(t)
        return out

    def fk(self, q: np.ndarray | list[float]) -> list[float]:
        """The TCP pose of joint positions q."""
        return matrix_to_pose(self.frames(np.asarray(q, float))[-1] @ self.tcp)

    def ik(self, pose: list[float], q_near: np.ndarray | list[float], tol: float = 1e-6) -> np.ndarray:
        """Joint positions near q_near that reach pose (damped least squares; IKError if none)."""
        goal = pose_to_matrix(pose)
        q = np.asarray(q_near, float).copy()
        for _ in range(60):
            fr = self.frames(q)
            tip = fr[-1] @ self.tcp
            err = np.concatenate(
                [goal[:3, 3] - tip[:3, 3], Rotation.from_matrix(goal[:3, :3] @ tip[:3, :3].T).as_rotvec()]
            )
            if np.linalg.norm(err) < tol:
                return q
            jac = np.zeros((6, 6))
            for i in range(6):
                z, o = fr[i][:3, 2], fr[i][:3, 3]
                jac[:3, i] = np.cross(z, tip[:3, 3] - o)
                jac[3:, i] = z
            lam = 1e-3
            step = jac.T @ np.linalg.solve(jac @ jac.T + lam * np.eye(6), err)
            q = q + np.clip(step, -0.5, 0.5)
        raise IKError(f"no joint solution for pose {[round(v, 4) for v in pose]} ({self.model})")


@dataclass
class Profile:
    """Trapezoidal (or triangular) speed profile over a path of `length`, stoppable."""

    length: float
    v: float
    a: float
    t0: float

    def __post_init__(self) -> None:
        self.v = max(self.v, 1e-6)
        self.a = max(self.a, 1e-6)
        if self.length * self.a >= self.v**2:
            self.t_acc = self.v / self.a
            self.peak = self.v
        else:
            self.t_acc = math.sqrt(self.length / self.a)
            self.peak = self.a * self.t_acc
        cruise = max(0.0, (self.length - self.peak * self.t_acc) / self.peak) if self.peak else 0.0
        self.duration = 2 * self.t_acc + cruise
        self.stop_at: tuple[float, float, float, float] | None = None  # t, s, speed, decel

    def _nominal(self, t: float) -> tuple[float, float]:
        tau = min(max(t - self.t0, 0.0), self.duration)
        ta, d = self.t_acc, self.duration
        if tau < ta:
            return 0.5 * self.a * tau**2, self.a * tau
        if tau <= d - ta:
            return 0.5 * self.a * ta**2 + self.peak * (tau - ta), self.peak
        rest = d - tau
        return self.length - 0.5 * self.a * rest**2, self.a * rest

    def at(self, t: float) -> tuple[float, float]:
        """Distance travelled and speed at time t."""
        if self.stop_at is None or t < self.stop_at[0]:
            return self._nominal(t)
        ts, s, speed, dec = self.stop_at
        dt = min(t - ts, speed / dec)
        return min(self.length, s + speed * dt - 0.5 * dec * dt**2), max(0.0, speed - dec * dt)

    def stop(self, t: float, decel: float) -> None:
        """Decelerate from time t at `decel` (path units/s^2) until standing still."""
        if self.stop_at is None:
            s, speed = self._nominal(t)
            self.stop_at = (t, s, speed, max(decel, 1e-6))

    def end(self) -> float:
        """The time the motion stands still."""
        if self.stop_at is None:
            return self.t0 + self.duration
        ts, _, speed, dec = self.stop_at
        return ts + speed / dec

    def done(self, t: float) -> bool:
        """True once the motion stands still."""
        return t >= self.end()


class Move:
    """A moveJ (joint interpolation) or moveL (straight TCP line) with its profile."""

    def __init__(
        self,
        arm: Arm,
        kind: str,
        q0: np.ndarray,
        target: list[float],
        v: float,
        a: float,
        t0: float,
        speed_fraction: float = 1.0,
        p0: list[float] | None = None,
        free: bool = False,
    ) -> None:
        self.arm, self.kind, self.free = arm, kind, free
        self.q0 = np.asarray(q0, float)
        frac = min(max(speed_fraction, 0.01), 1.0)
        if kind == "movej":
            self.q1 = np.asarray(target, float)
            length = float(np.max(np.abs(self.q1 - self.q0)))
        else:
            self.p0 = np.array(p0 if p0 is not None else arm.fk(self.q0))
            self.p1 = np.array(target, float)
            rots = Rotation.from_rotvec([self.p0[3:], self.p1[3:]])
            self.slerp = Slerp([0.0, 1.0], rots)
            angle = float((rots[1] * rots[0].inv()).magnitude())
            # Rotation-only moves use the commanded speed as rad/s, as the controller does.
            length = max(float(np.linalg.norm(self.p1[:3] - self.p0[:3])), angle * 0.1)
            self.q1 = self.q0 if free else arm.ik(list(self.p1), self.q0)
        self.profile = Profile(length, v * frac, a * frac**2, t0)
        self._q_last = self.q0.copy()

    def tcp_at(self, t: float) -> list[float]:
        """The TCP pose along a moveL's straight line at time t."""
        s, _ = self.profile.at(t)
        u = s / self.profile.length if self.profile.length > 0 else 1.0
        pos = self.p0[:3] + u * (self.p1[:3] - self.p0[:3])
        return [*map(float, pos), *map(float, self.slerp([u]).as_rotvec()[0])]

    def q_at(self, t: float) -> np.ndarray:
        """Joint positions at time t (a free move keeps them: the twin ignores reach)."""
        s, _ = self.profile.at(t)
        u = s / self.profile.length if self.profile.length > 0 else 1.0
        if self.kind == "movej":
            return self.q0 + u * (self.q1 - self.q0)
        if self.free:
            return self.q0
        pos = self.p0[:3] + u * (self.p1[:3] - self.p0[:3])
        rv = self.slerp([u]).as_rotvec()[0]
        try:
            self._q_last = self.arm.ik([*pos, *rv], self._q_last)
        except IKError:
            pass
        return self._q_last

    def speed(self, t: float) -> float:
        """Path speed at time t (m/s for moveL, rad/s for moveJ)."""
        return self.profile.at(t)[1]
