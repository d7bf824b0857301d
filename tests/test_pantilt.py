"""The pan-tilt camera (issue 20): rate-limited joints, range errors, extrinsics that agree with what it renders,
aiming from a pose, and the robot's pose back from a DLT camera pose through the joints."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lidarnav.errors import SensorError
from lidarnav.robot import RobotState
from lidarnav.sensors import Camera, CameraConfig, Mount, packed_for
from lidarnav.sensors.pantilt import PanTiltCamera, PanTiltConfig, base_pose_from_camera
from lidarnav.world.scene import Scene, Solid

CFG = CameraConfig(width=161, height=121, mount=Mount(0.1, 0.05, 0.5, 0.2))


def _pillar_scene(x: float, y: float, r: float = 0.05) -> Scene:
    sc = Scene(bounds=(-20.0, -20.0, 20.0, 20.0))
    sc.add(Solid.circle(x, y, r, z_min=0.0, z_max=3.0, material="door"))
    return sc


def _project(cam: PanTiltCamera, state: RobotState, X: np.ndarray) -> tuple[np.ndarray, float]:
    """Pixel (u, v) and optical depth of world point X through K and the extrinsics."""
    c, s = math.cos(state.theta), math.sin(state.theta)
    T_wb = np.array([[c, -s, 0, state.x], [s, c, 0, state.y], [0, 0, 1, 0], [0, 0, 0, 1.0]])
    x = np.linalg.inv(T_wb @ cam.extrinsics()) @ np.append(X, 1.0)
    uv = cam.intrinsics() @ (x[:3] / x[2])
    return uv[:2], float(x[2])


def test_level_joints_render_exactly_the_plain_camera():
    sc = _pillar_scene(3.0, 0.4)
    st0 = RobotState(0.2, -0.1, 0.05, t=1.0)
    a = Camera(CFG).read(packed_for(sc), 0, st0)
    b = PanTiltCamera(CFG).read(packed_for(sc), 0, st0)
    np.testing.assert_array_equal(a, b)


def test_joints_move_at_their_rate_limits_and_stop_on_target():
    cam = PanTiltCamera(CFG, PanTiltConfig(pan_rate_deg=90.0, tilt_rate_deg=30.0))
    cam.advance(0.0)
    cam.command(math.radians(45.0), math.radians(-20.0))
    assert cam.settle_time() == pytest.approx(max(45 / 90, 20 / 30))
    cam.advance(0.25)
    assert math.degrees(cam.pan) == pytest.approx(22.5) and math.degrees(cam.tilt) == pytest.approx(-7.5)
    cam.advance(0.25)  # a stale time stamp moves nothing
    assert math.degrees(cam.pan) == pytest.approx(22.5)
    cam.advance(1.0)
    assert math.degrees(cam.pan) == pytest.approx(45.0) and math.degrees(cam.tilt) == pytest.approx(-20.0)
    cam.reset()
    assert cam.pan == 0.0 and cam.tilt == 0.0


@pytest.mark.parametrize(
    "pan, tilt, what",
    [(math.radians(175), 0.0, "pan target 175"), (0.0, math.radians(40), "tilt target 40"),
     (float("nan"), 0.0, "finite"), (0.0, float("inf"), "finite")],
)  # fmt: skip
def test_out_of_range_or_non_finite_targets_are_refused_naming_the_value(pan, tilt, what):
    cam = PanTiltCamera(CFG)
    with pytest.raises(SensorError, match=what):
        cam.command(pan, tilt)
    if math.isfinite(pan) and math.isfinite(tilt):
        p, t = cam.command(pan, tilt, clip=True)
        assert math.degrees(p) <= 170.0 + 1e-9 and math.degrees(t) <= 30.0 + 1e-9


@pytest.mark.parametrize("kw", [{"pan_min_deg": 10.0}, {"tilt_max_deg": 95.0}, {"pan_rate_deg": 0.0},
                                {"tilt0_deg": float("nan")}])  # fmt: skip
def test_bad_unit_configs_are_refused(kw):
    with pytest.raises(SensorError):
        PanTiltConfig(**kw)


@pytest.mark.parametrize("pan_deg, tilt_deg", [(0.0, 0.0), (30.0, 10.0), (-50.0, -5.0), (120.0, 25.0)])
def test_extrinsics_agree_with_the_rendered_image(pan_deg, tilt_deg):
    """A thin pillar where K and the extrinsics put a pixel: the rendered depth there is the pillar's."""
    state = RobotState(1.0, -0.5, 0.3)
    cam = PanTiltCamera(CFG)
    cam.command(math.radians(pan_deg), math.radians(tilt_deg))
    cam.advance(0.0)
    cam.advance(10.0)
    # a point 4 m along the optical axis rotated a little inside the image
    R = cam.body_rotation()
    c, s = math.cos(state.theta), math.sin(state.theta)
    origin = np.array([state.x + c * CFG.mount.x - s * CFG.mount.y, state.y + s * CFG.mount.x + c * CFG.mount.y,
                       CFG.mount.z])  # fmt: skip
    Rw = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]) @ R
    X = origin + 4.0 * (Rw @ np.array([1.0, 0.15, 0.05]) / np.linalg.norm([1.0, 0.15, 0.05]))
    (u, v), _ = _project(cam, state, X)
    assert 5 < u < CFG.width - 5 and 5 < v < CFG.height - 5
    sc = _pillar_scene(float(X[0]), float(X[1]))
    _, depth = cam.render_at(packed_for(sc), 0, state)
    d = depth[int(v), int(u)]
    horiz = math.hypot(X[0] - origin[0], X[1] - origin[1])
    ray = math.dist(X, origin)
    assert d == pytest.approx((horiz - 0.05) * ray / horiz, abs=0.03)
    # and 10 pixels to the side the ray misses the pillar
    assert not depth[int(v), int(u) + 10] == pytest.approx(d, abs=0.5)


def test_aim_from_a_pose_puts_the_target_in_the_image_centre():
    state = RobotState(2.0, 1.0, -0.4, t=0.0)
    target = np.array([4.0, 5.0, 1.2])  # up and to the left of the robot
    cam = PanTiltCamera(CFG)
    sc = _pillar_scene(float(target[0]), float(target[1]))
    cx, cy = CFG.width // 2, CFG.height // 2
    _, before = cam.render_at(packed_for(sc), 0, state)
    assert not np.isfinite(before[cy, cx]) or before[cy, cx] > 10  # sky or far ground: not the pillar
    pan, tilt = cam.aim(target, (state.x, state.y, state.theta))
    assert 0 < pan < math.radians(170) and tilt > 0
    cam.advance(0.0)
    cam.advance(cam.settle_time() + 1e-6)
    (u, v), z = _project(cam, state, target)
    assert u == pytest.approx(CFG.width / 2, abs=1e-6) and v == pytest.approx(CFG.height / 2, abs=1e-6) and z > 0
    _, after = cam.render_at(packed_for(sc), 0, state)
    assert after[cy, cx] < math.dist(target, [state.x, state.y, CFG.mount.z]) + 0.3
    with pytest.raises(SensorError, match="outside"):
        back = state.theta + CFG.mount.yaw + math.pi  # straight behind the camera: beyond ±170° of pan
        cam.aim((state.x + 5.0 * math.cos(back), state.y + 5.0 * math.sin(back), 0.5), (state.x, state.y, state.theta))


def test_robot_pose_from_a_dlt_camera_pose_through_the_joints():
    from lidarnav.slam.camera_pose import pose_from_known_k

    rng = np.random.default_rng(4)
    state = RobotState(-1.5, 2.0, 2.1)
    cam = PanTiltCamera(CFG)
    cam.command(math.radians(-35.0), math.radians(12.0))
    cam.advance(0.0)
    cam.advance(5.0)
    # landmarks in front of the camera
    c, s = math.cos(state.theta), math.sin(state.theta)
    T_wb = np.array([[c, -s, 0, state.x], [s, c, 0, state.y], [0, 0, 1, 0], [0, 0, 0, 1.0]])
    T_wo = T_wb @ cam.extrinsics()
    pts_o = np.column_stack([rng.uniform(-1, 1, 12), rng.uniform(-0.7, 0.7, 12), rng.uniform(3, 8, 12)])
    X = (T_wo[:3, :3] @ pts_o.T).T + T_wo[:3, 3]
    uv = np.array([_project(cam, state, p)[0] for p in X])
    pose = pose_from_known_k(X, uv, cam.intrinsics())
    x, y, yaw = base_pose_from_camera(pose.R, pose.t, cam.extrinsics())
    assert (x, y) == pytest.approx((state.x, state.y), abs=1e-6)
    assert yaw == pytest.approx(state.theta, abs=1e-6)
    # with the wrong (level) extrinsics the recovered pose is off: the joints matter
    lvl = PanTiltCamera(CFG).extrinsics()
    assert abs(base_pose_from_camera(pose.R, pose.t, lvl)[2] - state.theta) > 0.3


@settings(max_examples=60, deadline=None)
@given(st.floats(-170, 170), st.floats(-60, 30), st.floats(-3.1, 3.1))
def test_extrinsics_are_a_rotation_whose_optical_axis_is_pan_then_tilt(pan_deg, tilt_deg, mount_yaw):
    cam = PanTiltCamera(CameraConfig(mount=Mount(0.0, 0.0, 0.4, mount_yaw)))
    cam.command(math.radians(pan_deg), math.radians(tilt_deg))
    cam.advance(0.0)
    cam.advance(100.0)
    R = cam.extrinsics()[:3, :3]
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    a, t = mount_yaw + math.radians(pan_deg), math.radians(tilt_deg)
    np.testing.assert_allclose(R[:, 2], [math.cos(t) * math.cos(a), math.cos(t) * math.sin(a), math.sin(t)],
                               atol=1e-12)  # fmt: skip
