"""Column casting (lidarnav.sensors.raycast_columns): the same hits as the per-ray kernel, bit for bit."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from lidarnav.robot import RobotState
from lidarnav.sensors.lidar import Lidar3D
from lidarnav.sensors.raycast import RayFan, cast_fan, packed_for
from lidarnav.world.generators import generate
from lidarnav.world.scene import Scene, Solid


def _same(a, b) -> bool:
    return all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31), ceiling=st.booleans(), n_rings=st.integers(2, 20), partial=st.booleans())
def test_random_scenes_and_fans_give_the_per_ray_kernels_hits(seed, ceiling, n_rings, partial):
    rng = np.random.default_rng(seed)
    sc = Scene(bounds=(0.0, 0.0, 12.0, 9.0), ceiling_z=2.6 if ceiling else None)
    for k in range(int(rng.integers(1, 14))):
        x, y = rng.uniform(0.5, 11.5), rng.uniform(0.5, 8.5)
        z0, z1 = sorted(rng.uniform(0.0, 2.5, 2))
        z1 = max(z1, z0 + 0.05)
        mat = "glass" if partial and k % 3 == 0 else "wall"
        if rng.random() < 0.4:
            sc.add(Solid.circle(x, y, rng.uniform(0.05, 0.8), z0, z1, mat))
        elif rng.random() < 0.5:
            sc.add(Solid.rect(x, y, x + rng.uniform(0.1, 2.0), y + rng.uniform(0.1, 2.0), z0, z1, mat))
        else:
            a = np.sort(rng.uniform(0, 2 * math.pi, 5))
            r = rng.uniform(0.2, 1.0)
            sc.add(Solid.polygon([(x + r * math.cos(t), y + r * math.sin(t)) for t in a], z0, z1, mat))
    pk = packed_for(sc)
    el = np.sort(rng.uniform(-0.6, 0.6, n_rings))
    el[0] = 0.0 if rng.random() < 0.3 else el[0]  # a level ring (tz == 0) now and then
    fan = RayFan(np.full(n_rings, rng.uniform(-math.pi, math.pi)), np.tan(el), rng.uniform(1.0, 30.0, n_rings))
    assert fan.shared_direction
    S = int(rng.integers(1, 60))
    origins = np.column_stack([rng.uniform(-2.0, 14.0, S), rng.uniform(-2.0, 11.0, S), rng.uniform(0.05, 2.8, S),
                               rng.uniform(-math.pi, math.pi, S)])
    # axis-aligned directions (ux or uy exactly 0) too
    origins[: S // 4, 3] = rng.choice([0.0, math.pi / 2, -math.pi / 2, math.pi], S // 4) - math.atan2(fan.saz[0],
                                                                                                     fan.caz[0])
    u = rng.random((S, n_rings)) if partial else None
    assert _same(cast_fan(pk, 0, origins, fan, u, columns=False), cast_fan(pk, 0, origins, fan, u, columns=True))


def test_a_vlp16_sweep_in_generated_worlds_is_the_same_and_takes_the_column_path():
    L = Lidar3D()
    assert L.fan.shared_direction
    rng = np.random.default_rng(4)
    for kind, ws in (("street", 1001000000), ("office", 1000000001), ("cluttered", 1000000003)):
        sc = generate(kind, ws)
        pk = packed_for(sc)
        x0, y0, x1, y1 = sc.bounds
        for _ in range(3):
            st_ = RobotState(rng.uniform(x0, x1), rng.uniform(y0, y1), rng.uniform(-3, 3), v=0.6, omega=1.0)
            o = L.origins(st_)
            u = rng.random((o.shape[0], len(L.fan)))
            assert _same(cast_fan(pk, 0, o, L.fan, u, columns=False), cast_fan(pk, 0, o, L.fan, u))


def test_fans_of_several_directions_keep_the_per_ray_kernel():
    assert not RayFan(np.array([0.0, 0.1]), 0.0, 10.0).shared_direction
    assert not RayFan(np.array([0.3]), 0.0, 10.0).shared_direction  # one ray: nothing to share
