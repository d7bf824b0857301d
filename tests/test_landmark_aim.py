"""The pan-tilt camera aimed from its own landmark pose (lidarnav.navigation.landmark_aim, issue 20)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lidarnav.errors import ConfigError, MatchError
from lidarnav.navigation.landmark_aim import (
    AimConfig,
    LandmarkAimer,
    camera_base_pose,
    detect_landmarks,
    refine_planar,
    scene_landmarks,
)
from lidarnav.robot import RobotState
from lidarnav.sensors import PanTiltCamera, packed_for
from lidarnav.world.scene import Scene, Solid


def _street():
    sc = Scene(bounds=(-2.0, -6.0, 30.0, 6.0))
    for i, x in enumerate(np.arange(3.0, 28.0, 3.0)):
        for side in (-1, 1):
            sc.add(Solid.circle(float(x) + 0.4 * side, side * (3.0 + 0.3 * (i % 3)), 0.1, 0.0, 3.0 + 0.5 * (i % 2),
                                "metal", f"pole{i}_{side}"))
    sc.add(Solid.rect(9.5, -1.0, 10.0, 1.0, 0.0, 2.5, "wall", "hoarding"))  # hides what is behind it, ahead
    return sc


def test_landmarks_are_the_pole_axes_and_hidden_ones_are_not_detected():
    sc = _street()
    lm = scene_landmarks(sc)
    assert lm.shape == (36, 3) and np.allclose(lm[0], [2.6, -3.0, 1.0])
    cam = PanTiltCamera()
    st = RobotState(0.0, 0.0, 0.0)
    X, uv = detect_landmarks(cam, packed_for(sc), st, lm, AimConfig(pixel_noise=0.0), np.random.default_rng(0))
    assert 6 <= len(X) < len(lm)
    # nothing straight behind the hoarding (|y| < 1 m, x > 10 m) — there are no landmarks there; those seen are
    # in front of the camera and within the frame
    assert (X[:, 0] > 0).all() and (uv >= 0).all() and (uv[:, 0] < 160).all() and (uv[:, 1] < 120).all()
    # a landmark right behind the hoarding is hidden by it
    behind = np.array([[12.0, 0.0, 1.0]])
    X2, _ = detect_landmarks(cam, packed_for(sc), st, behind, AimConfig(), np.random.default_rng(0))
    assert len(X2) == 0
    X3, _ = detect_landmarks(cam, packed_for(sc), st, behind, AimConfig(depth_tol=100.0), np.random.default_rng(0))
    assert len(X3) == 1  # without the depth check it would be "seen" through the hoarding


@pytest.mark.parametrize("known_k", [True, False])
def test_the_camera_pose_from_landmarks_gives_the_base_pose(known_k):
    sc = _street()
    cam = PanTiltCamera()
    cam.command(math.radians(20.0), math.radians(5.0))
    cam.advance(10.0)
    st = RobotState(1.0, 0.3, 0.1)
    cfg = AimConfig(pixel_noise=0.3, known_k=known_k)
    X, uv = detect_landmarks(cam, packed_for(sc), st, scene_landmarks(sc), cfg, np.random.default_rng(1))
    pose, rmse = camera_base_pose(cam, X, uv, cfg)
    assert pose is not None, rmse
    assert math.hypot(pose[0] - 1.0, pose[1] - 0.3) < (0.05 if known_k else 0.3)
    assert abs(pose[2] - 0.1) < math.radians(1.0 if known_k else 3.0)
    none, why = camera_base_pose(cam, X[:4], uv[:4], cfg)
    assert none is None and "landmarks seen" in why


def test_the_aimer_points_the_camera_at_the_goal_from_its_landmark_pose():
    sc = _street()
    cam = PanTiltCamera()
    aimer = LandmarkAimer(cam, scene_landmarks(sc), AimConfig(pixel_noise=0.5), seed=2)
    st = RobotState(1.0, 0.0, 0.0, t=0.0)
    goal = (6.0, 4.0)  # 39° to the left
    wrong = (1.5, -0.5, 0.3)  # the robot's own estimate, 0.5 m and 17° off: not used while landmarks are seen
    rows = []
    for k in range(8):
        st = RobotState(1.0, 0.0, 0.0, t=0.5 * k)
        rows.append(aimer.step(st.t, packed_for(sc), st, wrong, goal))
    assert all(r is not None for r in rows) and rows[-1]["source"] == "landmarks"
    assert rows[0]["aim_error_deg"] > 20.0 > 1.5 > rows[-1]["aim_error_deg"]  # the joints turned (rate-limited)
    assert aimer.step(3.6, packed_for(sc), st, wrong, goal) is None  # before the next period
    with pytest.raises(ConfigError):
        AimConfig(min_landmarks=4)


def test_the_planar_refinement_converges_and_its_covariance_predicts_its_error():
    sc = _street()
    cam = PanTiltCamera()
    cam.command(math.radians(10.0), math.radians(5.0))
    cam.advance(10.0)
    st = RobotState(1.0, 0.3, 0.1)
    lm = scene_landmarks(sc)
    X, uv = detect_landmarks(cam, packed_for(sc), st, lm, AimConfig(pixel_noise=0.0), np.random.default_rng(0))
    pose, cov, sigma = refine_planar(cam, X, uv, (1.3, 0.0, 0.2))  # 0.42 m and 5.7 deg off
    assert math.hypot(pose[0] - 1.0, pose[1] - 0.3) < 1e-4 and abs(pose[2] - 0.1) < 1e-5 and sigma < 1e-3
    # with 0.5 px noise: the predicted position sd is the size of the actual error (RMS over 40 draws within x2)
    errs, sds = [], []
    for k in range(40):
        Xn, uvn = detect_landmarks(cam, packed_for(sc), st, lm, AimConfig(pixel_noise=0.5), np.random.default_rng(k))
        p, c, _ = refine_planar(cam, Xn, uvn, (1.3, 0.0, 0.2))
        errs.append(math.hypot(p[0] - 1.0, p[1] - 0.3))
        sds.append(math.sqrt(c[0, 0] + c[1, 1]))
    rms, sd = math.sqrt(np.mean(np.square(errs))), float(np.median(sds))
    assert 0.5 * sd < rms < 2.0 * sd
    with pytest.raises(MatchError, match=">= 2 landmarks"):
        refine_planar(cam, X[:1], uv[:1], (1.0, 0.3, 0.1))


def test_a_fix_on_distant_landmarks_is_not_trusted_over_the_robots_estimate():
    sc = Scene(bounds=(-2.0, -30.0, 60.0, 30.0))
    for i in range(8):  # eight poles 25-31 m ahead: seen, fitted within the pixel limit, but a poor position fix
        sc.add(Solid.circle(25.0 + 3.0 * (i % 3), -7.0 + 2.0 * i, 0.1, 0.0, 3.0 + 0.5 * (i % 2), "metal", f"pole{i}"))
    st = RobotState(0.0, 0.0, 0.0, t=0.0)
    own = (0.05, -0.05, 0.01)
    rows = {}
    for refine in (True, False):
        aimer = LandmarkAimer(PanTiltCamera(), scene_landmarks(sc), AimConfig(planar_refine=refine), seed=3)
        rows[refine] = aimer.step(0.0, packed_for(sc), st, own, (45.0, 0.0))
    assert rows[False]["source"] == "landmarks" and rows[False]["landmarks"] >= 6
    assert rows[False]["pose_error_m"] > 0.2  # the fix it would have used (measured 0.40 m)
    assert rows[True]["source"] == "robot estimate" and rows[True]["landmarks"] == rows[False]["landmarks"]
    assert rows[True]["position_sd_m"] > 0.2  # predicted 0.50 m: the reason it was not used
