"""SE(2) array operations against the scalar Pose2 and against each other."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from lidarnav.geometry import (
    Pose2,
    se2_between,
    se2_compose,
    se2_exp,
    se2_inverse,
    se2_log,
    se2_transform_points,
    wrap_angle,
)
from lidarnav.robot import integrate_arc

coord = st.floats(-50, 50, allow_nan=False)
angle = st.floats(-3.1, 3.1, allow_nan=False)
pose = st.tuples(coord, coord, angle)


@given(pose, pose)
def test_compose_between_inverse_agree_with_pose2(a, b):
    pa, pb = Pose2(*a), Pose2(*b)
    c = se2_compose(a, b)
    ref = pa.compose(pb)
    np.testing.assert_allclose(c[:2], [ref.x, ref.y], atol=1e-9)
    assert abs(wrap_angle(c[2] - ref.theta)) < 1e-12
    d = se2_between(a, se2_compose(a, b))  # a⁻¹ ⊕ (a ⊕ b) = b
    np.testing.assert_allclose(d[:2], b[:2], atol=1e-9)
    assert abs(wrap_angle(d[2] - b[2])) < 1e-12
    np.testing.assert_allclose(se2_compose(a, se2_inverse(a)), 0.0, atol=1e-9)


def test_array_forms_match_row_by_row_and_points():
    rng = np.random.default_rng(0)
    a = rng.uniform(-5, 5, (20, 3))
    b = rng.uniform(-5, 5, (20, 3))
    rows = np.array([se2_between(x, y) for x, y in zip(a, b, strict=True)])
    np.testing.assert_allclose(se2_between(a, b), rows, atol=1e-12)
    pts = rng.uniform(-3, 3, (7, 2))
    world = se2_transform_points(pts, a[0])
    back = se2_transform_points(world, se2_inverse(a[0]))
    np.testing.assert_allclose(back, pts, atol=1e-12)
    # a point at the pose's own origin lands at the pose's position
    np.testing.assert_allclose(se2_transform_points(np.zeros((1, 2)), a[0])[0], a[0, :2])


speed = st.floats(-3, 3, allow_nan=False)
twist = st.tuples(speed, speed, angle)


@given(twist)
def test_exp_is_the_constant_twist_arc_and_log_inverts_it(xi):
    vx, vy, w = xi
    got = se2_exp(xi)
    # a unicycle at constant (v, ω) for unit time sweeps the same arc (no lateral velocity: vy = 0)
    ref = integrate_arc(0.0, 0.0, 0.0, vx, w, 1.0)
    if vy == 0.0:
        np.testing.assert_allclose(got[:2], ref[:2], atol=1e-8)
    np.testing.assert_allclose(se2_log(got), xi, atol=1e-8)
    # the lateral part is the forward part rotated by 90°: exp is linear in (vx, vy) at fixed w
    side = se2_exp((-vy, vx, w)) - se2_exp((0.0, 0.0, w))
    np.testing.assert_allclose(side[:2], [-got[1], got[0]], atol=1e-8)


@given(pose)
def test_log_then_exp_returns_the_pose(p):
    np.testing.assert_allclose(se2_exp(se2_log(p)), p, atol=1e-8)


def test_exp_is_continuous_across_its_small_angle_branch():
    ws = np.array([-1e-6, -1e-8, -1e-9, 0.0, 5e-324, 1e-9, 1e-8, 1e-6])
    xi = np.column_stack([np.full_like(ws, 2.0), np.full_like(ws, -1.0), ws])
    out = se2_exp(xi)
    assert np.all(np.isfinite(out))
    # first order: x = vx - vy w/2, y = vy + vx w/2
    np.testing.assert_allclose(out[:, 0], 2.0 + 0.5 * ws, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out[:, 1], -1.0 + ws, rtol=0, atol=1e-12)
