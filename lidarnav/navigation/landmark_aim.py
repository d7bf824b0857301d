"""The pan-tilt camera aimed from its own pose estimate on known landmarks (paper 001 §3.5–3.7, eqs. 10–16; issue 20).

Paper 001's robot recovers its camera's pose from known landmarks by the normalised DLT and the RQ decomposition
(:mod:`lidarnav.slam.camera_pose`) and points its pan-tilt camera at the frontier or goal it heads for. Here:

- **landmarks**: a surveyed list of world points the robot is given (as a real robot is given a landmark map) —
  :func:`scene_landmarks` takes two points on the axis of every solid whose name starts with one of ``prefixes``
  (the street's poles: at 1 m and just under the top, so the set is not coplanar);
- **detection** (:func:`detect_landmarks`): a landmark is seen when it projects inside the frame, in front of the
  camera, and the frame's own depth at that pixel reaches it (within ``depth_tol``: not hidden behind something);
  its pixel is the true projection plus Gaussian noise of ``pixel_noise`` px — what a fiducial detector outputs;
- **pose** (:func:`camera_base_pose`): ``pose_from_known_k`` (the intrinsics calibrated) or ``dlt_calibrate``
  (unknown K: eqs. 10–16 in full) on ≥ ``min_landmarks`` detections, then :func:`base_pose_from_camera` with the
  extrinsics at the frame's pan and tilt; a fit worse than ``max_rmse_px`` is refused;
- **expected error** (:func:`refine_planar`, with ``planar_refine``): the robot is planar and its camera's height,
  pan and tilt are known, so the base pose has three unknowns, not six — Gauss–Newton on the reprojection error over
  (x, y, yaw) from the DLT pose, and its covariance σ̂² (JᵀJ)⁻¹ (σ̂ the fit's own residual); the landmark pose is
  used only when its predicted position standard deviation is under ``max_position_sd`` m, since on a street of
  distant poles most fixes are worse than the robot's own estimate (session 21: median predicted 0.28 m, the
  prediction within ~10 % of the actual error; ``out/diag/lm3dof.py``);
- **aim** (:class:`LandmarkAimer`): every ``period`` s the camera's pose estimate (or, with too few landmarks or an
  uncertain fit, the robot's own estimate) turns the joints towards the target with :meth:`PanTiltCamera.aim`; the
  judge's view ``aim_error`` is the angle between the true optical axis and the true direction to the target.

The true state enters only where the simulator renders the frame and where the judge measures the errors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lidarnav.errors import ConfigError, MatchError

__all__ = ["AimConfig", "LandmarkAimer", "camera_base_pose", "detect_landmarks", "refine_planar", "scene_landmarks"]


@dataclass(frozen=True)
class AimConfig:
    period: float = 0.5  # s between aims
    pixel_noise: float = 0.5  # px (std of a detection)
    depth_tol: float = 0.2  # m: a landmark farther than the frame's depth there by more is hidden
    min_landmarks: int = 6
    max_rmse_px: float = 3.0
    known_k: bool = True  # the camera calibrated (pose_from_known_k); False: dlt_calibrate (K unknown)
    target_height: float = 0.5  # m above the floor: where on the target the camera points
    planar_refine: bool = True  # refine over (x, y, yaw) and use the fix only when its predicted error is small
    max_position_sd: float = 0.1  # m: the largest predicted position standard deviation of a fix that is used

    def __post_init__(self) -> None:
        if not (self.period > 0 and self.pixel_noise >= 0 and self.depth_tol >= 0 and self.min_landmarks >= 6
                and self.max_rmse_px > 0 and math.isfinite(self.target_height) and self.max_position_sd > 0):
            raise ConfigError("AimConfig needs period > 0, pixel_noise >= 0, depth_tol >= 0, min_landmarks >= 6 "
                              "(the DLT's minimum), max_rmse_px > 0 and max_position_sd > 0")


def scene_landmarks(scene, prefixes=("pole",), low: float = 1.0, below_top: float = 0.05) -> np.ndarray:
    """(N, 3) landmark points: on the vertical axis of each solid named ``prefix...``, ``low`` m above its base
    and ``below_top`` m under its top (the axis of a circle solid, the centre of a polygon's vertices)."""
    pts = []
    for s in scene.solids:
        if not any(str(s.name).startswith(p) for p in prefixes):
            continue
        x0, y0, x1, y1 = s.aabb()
        cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
        if s.z_max - s.z_min > low + below_top:
            pts.append((cx, cy, s.z_min + low))
        pts.append((cx, cy, s.z_max - below_top))
    return np.asarray(pts, dtype=float).reshape(-1, 3)


def _world_to_optical(cam, base_pose) -> np.ndarray:
    x, y, th = (float(v) for v in base_pose)
    T = np.eye(4)
    c, s = math.cos(th), math.sin(th)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:2, 3] = (x, y)
    return np.linalg.inv(T @ cam.extrinsics())


def detect_landmarks(cam, packed, state, landmarks: np.ndarray, config: AimConfig,
                     rng, depth=None) -> tuple[np.ndarray, np.ndarray]:
    """(world points (M, 3), pixels (M, 2)) of the landmarks the frame at the true ``state`` shows (the module
    docstring); the camera's joints are where they are now. ``depth``: that frame's ray depths when it was rendered
    already (the pan-tilt mapper's frame), else it is rendered here."""
    X = np.asarray(landmarks, float).reshape(-1, 3)
    if not len(X):
        return X, np.empty((0, 2))
    if depth is None:
        _, depth = cam.render_at(packed, 0, state)
    T = _world_to_optical(cam, (state.x, state.y, state.theta))
    pc = X @ T[:3, :3].T + T[:3, 3]
    front = pc[:, 2] > 0.1
    K = cam.intrinsics()
    uv = np.full((len(X), 2), np.nan)
    uv[front] = (pc[front, :2] / pc[front, 2:3]) @ K[:2, :2].T + K[:2, 2]
    h, w = depth.shape
    inside = front & (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
    seen = np.zeros(len(X), bool)
    idx = np.flatnonzero(inside)
    if len(idx):
        d = depth[uv[idx, 1].astype(int), uv[idx, 0].astype(int)]
        seen[idx] = d >= np.linalg.norm(pc[idx], axis=1) - config.depth_tol
    noisy = uv[seen] + rng.normal(0.0, config.pixel_noise, (int(seen.sum()), 2))
    return X[seen], noisy


def camera_base_pose(cam, X: np.ndarray, uv: np.ndarray, config: AimConfig):
    """(x, y, yaw) of the base from the camera's pose on the detections, and the fit's RMS px; None, reason when
    there are too few or the fit is refused."""
    from lidarnav.sensors.pantilt import base_pose_from_camera
    from lidarnav.slam.camera_pose import dlt_calibrate, pose_from_known_k

    if len(X) < config.min_landmarks:
        return None, f"{len(X)} landmarks seen (< {config.min_landmarks})"
    try:
        cp = pose_from_known_k(X, uv, cam.intrinsics()) if config.known_k else dlt_calibrate(X, uv)
    except MatchError as e:
        return None, str(e)
    if not (cp.rmse_px <= config.max_rmse_px):
        return None, f"reprojection RMS {cp.rmse_px:.2f} px > {config.max_rmse_px}"
    return base_pose_from_camera(cp.R, cp.t, cam.extrinsics()), cp.rmse_px


def _project(cam, pose, X: np.ndarray) -> np.ndarray:
    T = _world_to_optical(cam, pose)
    pc = X @ T[:3, :3].T + T[:3, 3]
    K = cam.intrinsics()
    return (pc[:, :2] / pc[:, 2:3]) @ K[:2, :2].T + K[:2, 2]


def refine_planar(cam, X: np.ndarray, uv: np.ndarray, pose0, iterations: int = 10):
    """Gauss–Newton on the reprojection error over the base pose (x, y, yaw) alone (the camera's height, pan and
    tilt known), from ``pose0``; returns (pose, 3 × 3 covariance σ̂² (JᵀJ)⁻¹, σ̂ px) — σ̂ the fit's residual with
    2N − 3 degrees of freedom. ``MatchError`` for fewer than 2 landmarks or a singular geometry."""
    X = np.asarray(X, float).reshape(-1, 3)
    uv = np.asarray(uv, float).reshape(-1, 2)
    if len(X) < 2 or len(uv) != len(X):
        raise MatchError(f"refine_planar needs >= 2 landmarks with a pixel each, got {len(X)} and {len(uv)}")
    p = np.asarray(pose0, float).copy()
    steps = (1e-5, 1e-5, 1e-6)
    J = np.empty((2 * len(X), 3))
    for _ in range(iterations):
        r = (uv - _project(cam, p, X)).ravel()
        for k, h in enumerate(steps):
            q = p.copy()
            q[k] += h
            J[:, k] = (_project(cam, q, X).ravel() - (uv.ravel() - r)) / h
        if not np.isfinite(J).all():
            raise MatchError("refine_planar: a landmark projects behind the camera")
        dp = np.linalg.lstsq(J, r, rcond=None)[0]
        p += dp
        if np.abs(dp).max() < 1e-8:
            break
    r = (uv - _project(cam, p, X)).ravel()
    s2 = float(r @ r) / max(len(r) - 3, 1)
    JtJ = J.T @ J
    if not np.isfinite(JtJ).all() or np.linalg.cond(JtJ) > 1e12:
        raise MatchError("refine_planar: the landmarks do not fix the pose (singular geometry)")
    return (float(p[0]), float(p[1]), math.atan2(math.sin(p[2]), math.cos(p[2]))), s2 * np.linalg.inv(JtJ), \
        math.sqrt(s2)


class LandmarkAimer:
    """Points ``cam`` (a :class:`~lidarnav.sensors.pantilt.PanTiltCamera`) at a target every ``period`` s from the
    camera's landmark pose (or the robot's estimate when that fails); ``log`` rows for the judge."""

    def __init__(self, cam, landmarks, config: AimConfig | None = None, seed: int = 0) -> None:
        self.cam, self.landmarks = cam, np.asarray(landmarks, float).reshape(-1, 3)
        self.config = config or AimConfig()
        self.rng = np.random.default_rng(seed)
        self.log: list[dict] = []
        self._next = 0.0

    def reset(self) -> None:
        """A new mission: the log emptied, the next aim at once."""
        self.log.clear()
        self._next = 0.0

    def step(self, t: float, packed, true_state, est_pose, target_xy, depth=None) -> dict | None:
        c = self.config
        if t < self._next - 1e-9 or target_xy is None:
            return None
        self._next = t + c.period
        self.cam.advance(t)
        X, uv = detect_landmarks(self.cam, packed, true_state, self.landmarks, c, self.rng, depth)
        pose, info = camera_base_pose(self.cam, X, uv, c)
        sd = None
        if pose is not None and c.planar_refine:
            try:
                pose, cov, _ = refine_planar(self.cam, X, uv, pose)
                sd = math.sqrt(max(cov[0, 0] + cov[1, 1], 0.0))
            except MatchError:
                pose = None
            if pose is not None and not sd <= c.max_position_sd:
                pose = None
        source = "landmarks" if pose is not None else "robot estimate"
        use = pose if pose is not None else tuple(float(v) for v in est_pose)
        target = (float(target_xy[0]), float(target_xy[1]), c.target_height)
        self.cam.aim(target, use, clip=True)
        row = {"t": round(float(t), 2), "landmarks": int(len(X)), "source": source,
               "pose_error_m": (round(math.hypot(pose[0] - true_state.x, pose[1] - true_state.y), 4)
                                if pose is not None else None),
               "rmse_px": round(float(info), 3) if pose is not None else None,
               "position_sd_m": round(sd, 4) if sd is not None else None,
               "aim_error_deg": round(self.aim_error(true_state, target), 3)}  # fmt: skip
        self.log.append(row)
        return row

    def aim_error(self, true_state, target) -> float:
        """Degrees between the true optical axis (at the joints' angles now) and the true direction to ``target``."""
        T = np.linalg.inv(_world_to_optical(self.cam, (true_state.x, true_state.y, true_state.theta)))
        axis, centre = T[:3, 2], T[:3, 3]
        d = np.asarray(target, float) - centre
        cosang = float(axis @ d / max(np.linalg.norm(d), 1e-12))
        return math.degrees(math.acos(max(-1.0, min(1.0, cosang))))
