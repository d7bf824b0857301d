"""SE(2) poses, angle wrapping and the relative target of paper 000 (eq. 2).

Frames are named in docstrings: a ``Pose2`` is always "pose of frame B expressed in frame A".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def wrap_angle(a):
    """Wrap an angle (scalar or array) to [-pi, pi)."""
    return (
        (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi
        if isinstance(a, np.ndarray)
        else ((a + math.pi) % (2.0 * math.pi) - math.pi)
    )


def se2_compose(a, b) -> np.ndarray:
    """a ⊕ b for (…, 3) arrays of (x, y, theta): pose b, given in frame a, expressed in a's parent frame."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    out = np.empty(np.broadcast(a, b).shape)
    out[..., 0] = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    out[..., 1] = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    out[..., 2] = wrap_angle(a[..., 2] + b[..., 2])
    return out


def se2_inverse(a) -> np.ndarray:
    """a⁻¹ for (…, 3) arrays of (x, y, theta)."""
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    out = np.empty_like(a)
    out[..., 0] = -c * a[..., 0] - s * a[..., 1]
    out[..., 1] = s * a[..., 0] - c * a[..., 1]
    out[..., 2] = wrap_angle(-a[..., 2])
    return out


def se2_between(a, b) -> np.ndarray:
    """a⁻¹ ⊕ b for (…, 3) arrays: pose b expressed in the frame of pose a."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    dx, dy = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]
    out = np.empty(np.broadcast(a, b).shape)
    out[..., 0] = c * dx + s * dy
    out[..., 1] = -s * dx + c * dy
    out[..., 2] = wrap_angle(b[..., 2] - a[..., 2])
    return out


def se2_log(d: np.ndarray) -> np.ndarray:
    """SE(2) logarithm (…, 3) → (…, 3) tangent (vx, vy, w), GTSAM's Pose2.Logmap ordering."""
    d = np.asarray(d, dtype=float)
    w = d[..., 2]
    half = 0.5 * w
    # h cot(h), h = w/2, does not cancel for small w (cos → 1, sin(h) → h at full relative precision); below
    # |h| = 1e-8 it is 1 - h²/3 = 1.0 in double, which also covers h = 0 and the subnormal w whose half underflows
    tiny = np.abs(half) < 1e-8
    hs = np.where(tiny, 1.0, half)
    hc = np.where(tiny, 1.0, hs * np.cos(hs) / np.sin(hs))
    out = np.empty_like(d)
    out[..., 0] = hc * d[..., 0] + half * d[..., 1]
    out[..., 1] = -half * d[..., 0] + hc * d[..., 1]
    out[..., 2] = w
    return out


def se2_exp(xi) -> np.ndarray:
    """SE(2) exponential of (…, 3) tangents (vx, vy, w) → (…, 3) poses (x, y, theta); the inverse of se2_log."""
    xi = np.asarray(xi, dtype=float)
    w = xi[..., 2]
    # a = sin(w)/w, b = (1 - cos w)/w written as 2 sin²(w/2)/w (1 - cos w cancels to 0 for |w| below ~1e-8); their
    # series below |w| = 1e-8, which also covers w = 0 and the subnormal w whose half underflows
    tiny = np.abs(w) < 1e-8
    ws = np.where(tiny, 1.0, w)
    sh = np.sin(0.5 * ws)
    a = np.where(tiny, 1.0, np.sin(ws) / ws)
    b = np.where(tiny, 0.5 * w, 2.0 * sh * sh / ws)
    out = np.empty_like(xi)
    out[..., 0] = a * xi[..., 0] - b * xi[..., 1]
    out[..., 1] = b * xi[..., 0] + a * xi[..., 1]
    out[..., 2] = w
    return out


def se2_transform_points(points, pose) -> np.ndarray:
    """(K, 2) points given in the frame of ``pose`` (x, y, theta), expressed in the pose's parent frame."""
    p = np.asarray(points, dtype=float)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.stack([c * p[:, 0] - s * p[:, 1] + pose[0], s * p[:, 0] + c * p[:, 1] + pose[1]], axis=1)


@dataclass(frozen=True)
class Pose2:
    """A planar pose (x, y, theta): metres and radians."""

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0

    def __post_init__(self) -> None:
        for name in ("x", "y", "theta"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise ValueError(f"Pose2.{name} must be finite, got {v!r}")

    @classmethod
    def from_array(cls, a) -> Pose2:
        a = np.asarray(a, dtype=float).reshape(-1)
        if a.shape[0] != 3:
            raise ValueError(f"Pose2.from_array expects 3 values, got shape {a.shape}")
        return cls(float(a[0]), float(a[1]), float(a[2]))

    def as_array(self) -> np.ndarray:
        return np.array([self.x, self.y, self.theta])

    def compose(self, other: Pose2) -> Pose2:
        """self ⊕ other: ``other`` expressed in this pose's frame, returned in the parent frame."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        return Pose2(
            self.x + c * other.x - s * other.y,
            self.y + s * other.x + c * other.y,
            wrap_angle(self.theta + other.theta),
        )

    def inverse(self) -> Pose2:
        c, s = math.cos(self.theta), math.sin(self.theta)
        return Pose2(-c * self.x - s * self.y, s * self.x - c * self.y, wrap_angle(-self.theta))

    def between(self, other: Pose2) -> Pose2:
        """The pose of ``other`` expressed in this pose's frame (self⁻¹ ⊕ other)."""
        return self.inverse().compose(other)

    def transform_points(self, pts: np.ndarray) -> np.ndarray:
        """Map (N, 2) points from this pose's frame to the parent frame."""
        pts = np.asarray(pts, dtype=float)
        c, s = math.cos(self.theta), math.sin(self.theta)
        out = np.empty_like(pts)
        out[:, 0] = self.x + c * pts[:, 0] - s * pts[:, 1]
        out[:, 1] = self.y + s * pts[:, 0] + c * pts[:, 1]
        return out

    def matrix(self) -> np.ndarray:
        c, s = math.cos(self.theta), math.sin(self.theta)
        return np.array([[c, -s, self.x], [s, c, self.y], [0.0, 0.0, 1.0]])


def relative_target(robot: Pose2, target: Pose2) -> tuple[float, float, float]:
    """Paper 000, eq. 2: the target C_d = (X_d, Y_d, theta_d) in the robot (base) frame."""
    rel = robot.between(target)
    return rel.x, rel.y, rel.theta


def rot_z(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
