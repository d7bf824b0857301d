"""SE(2) array operations against the scalar Pose2 and against each other."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from lidarnav.geometry import Pose2, se2_between, se2_compose, se2_inverse, se2_transform_points, wrap_angle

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
