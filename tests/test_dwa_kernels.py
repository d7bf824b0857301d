"""The DWA's numba kernels against plain references: the exact distance transform, the bucket-queue NF1
Dijkstra, the clearance sweep, the sample axes and the scan conversion; and the straight final approach
with the stopped goal check in closed loop."""

from __future__ import annotations

import heapq
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from lidarnav.planning.base import Goal, Observation
from lidarnav.planning.dwa import DWA, navigation_function, scan_points_base, sweep_clearance
from lidarnav.planning.dwa_kernels import _edt_cells, _linspace, _point_distance_grid, _window_samples
from lidarnav.sensors.base import Mount
from lidarnav.sensors.lidar import LaserScan, Lidar2D
from lidarnav.sim.simulator import Simulator
from lidarnav.world.scene import Scene, Solid

pts_strategy = st.lists(st.tuples(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0)), min_size=0, max_size=40)


# -- references ---------------------------------------------------------------------------------------------
def nf_reference(px, py, n, res, infl, tx, ty, soft, scale, weight):
    """NF1 exactly as specified, with a binary heap and Python loops."""
    half = 0.5 * n * res
    cx = (np.arange(n) + 0.5) * res - half
    X, Y = np.meshgrid(cx, cx, indexing="ij")
    d2 = np.full((n, n), np.inf)
    for x, y in zip(px, py, strict=True):
        d2 = np.minimum(d2, (X - x) ** 2 + (Y - y) ** 2)
    blocked = d2 <= infl * infl
    reach = max(infl, soft if weight > 0 else 0.0)
    mult = np.ones((n, n))
    near = (d2 <= reach * reach) & ~blocked
    if weight > 0:
        mult[near] = 1.0 + weight * np.exp(-scale * np.maximum(np.sqrt(d2[near]) - infl, 0.0))
    F = np.full((n, n), np.inf)
    ti, tj = math.floor((tx + half) / res), math.floor((ty + half) / res)
    heap = []
    if 0 <= ti < n and 0 <= tj < n:
        F[ti, tj] = math.hypot(cx[ti] - tx, cx[tj] - ty)
        heap.append((F[ti, tj], ti, tj))
    else:
        for i in range(n):
            for j in range(n):
                if (i in (0, n - 1) or j in (0, n - 1)) and not blocked[i, j]:
                    F[i, j] = math.hypot(cx[i] - tx, cx[j] - ty)
                    heap.append((F[i, j], i, j))
        heapq.heapify(heap)
    while heap:
        d, i, j = heapq.heappop(heap)
        if d > F[i, j]:
            continue
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                a, b = i + di, j + dj
                if (di or dj) and 0 <= a < n and 0 <= b < n and not blocked[a, b]:
                    nd = d + (res * math.sqrt(2) if di and dj else res) * 0.5 * (mult[i, j] + mult[a, b])
                    if nd < F[a, b]:
                        F[a, b] = nd
                        heapq.heappush(heap, (nd, a, b))
    return F, blocked


def sweep_reference(v, w, t, px, py, thr2, cap):
    """Per arc: min distance over poses 1..T up to and including the first contact, and that pose index."""
    N, T1 = v.shape[0], t.shape[0]
    dmin, hit = np.full(N, cap), np.full(N, T1)
    for i in range(N):
        last = T1 if v[i] != 0 else min(T1, 2)
        for k in range(1, last):
            a = w[i] * t[k]
            if abs(a) < 1e-6:
                x, y = v[i] * t[k] * (1 - a * a / 6), v[i] * t[k] * 0.5 * a
            else:
                x, y = v[i] / w[i] * math.sin(a), v[i] / w[i] * (1 - math.cos(a))
            if px.size:
                d2 = (px - x) ** 2 + (py - y) ** 2
                dmin[i] = min(dmin[i], math.sqrt(d2.min()))
                if (d2 < thr2).any():
                    hit[i] = k
                    break
    return dmin, hit


# -- kernels ------------------------------------------------------------------------------------------------
@settings(max_examples=60, deadline=None)
@given(pts_strategy, st.sampled_from([0.05, 0.1, 0.25]))
def test_edt_matches_scipy(pts, res):
    p = np.array(pts, float).reshape(-1, 2)
    E = _point_distance_grid(p, 2.0, res)
    n = E.shape[0]
    h = 0.5 * n * res
    ij = np.floor((p + h) / res).astype(int)
    ok = ((ij >= 0) & (ij < n)).all(axis=1)
    if not ok.any():
        assert np.isinf(E).all()
        return
    free = np.ones((n, n), bool)
    free[ij[ok, 0], ij[ok, 1]] = False
    np.testing.assert_array_equal(E, ndimage.distance_transform_edt(free) * res)


def test_edt_ignores_cells_outside_the_grid():
    E = _edt_cells(np.array([-1, 5, 2]), np.array([0, 5, 2]), 4, 1.0)
    assert E[2, 2] == 0.0 and E[0, 0] == pytest.approx(math.sqrt(8.0))


@settings(max_examples=40, deadline=None)
@given(
    pts_strategy,
    st.tuples(st.floats(-4.0, 4.0), st.floats(-4.0, 4.0)),
    st.sampled_from([0.0, 1.0, 3.0]),
    st.floats(0.0, 8.0),
    st.floats(0.0, 1.0),
)
def test_navigation_function_matches_a_heap_dijkstra(pts, target, weight, scale, soft):
    p = np.array(pts, float).reshape(-1, 2)
    px, py = np.ascontiguousarray(p[:, 0]), np.ascontiguousarray(p[:, 1])
    args = (px, py, 24, 0.2, 0.3, target[0], target[1], soft, scale, weight)
    F, blocked = navigation_function(*args)
    Fr, br = nf_reference(*args)
    np.testing.assert_array_equal(blocked, br)
    assert np.array_equal(np.isfinite(F), np.isfinite(Fr))
    np.testing.assert_allclose(F[np.isfinite(F)], Fr[np.isfinite(Fr)], rtol=1e-12, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(pts_strategy, st.integers(0, 2**31 - 1))
def test_sweep_matches_brute_force(pts, seed):
    rng = np.random.default_rng(seed)
    p = np.array(pts, float).reshape(-1, 2)
    px, py = np.ascontiguousarray(p[:, 0]), np.ascontiguousarray(p[:, 1])
    v = rng.uniform(-0.3, 1.0, 25)
    w = rng.uniform(-2.0, 2.0, 25)
    v[:3] = 0.0
    w[3] = 0.0
    t = np.linspace(0.0, 1.7, 14)
    thr2 = np.full(px.size, 0.3**2)
    cap, exact = 1.4, 0.6
    E = _point_distance_grid(p, 3.5, 0.1)
    dmin, hit = sweep_clearance(v, w, t, px, py, thr2, cap, exact, E, 0.1)
    dr, hr = sweep_reference(v, w, t, px, py, thr2, cap)
    np.testing.assert_array_equal(hit, hr)
    # distances below ``exact`` are exact; above it the distance grid is within res·√2
    close = dr < exact
    np.testing.assert_allclose(dmin[close], dr[close], atol=1e-12)
    assert np.all(np.abs(dmin[~close] - dr[~close]) <= 0.1 * math.sqrt(2) + 1e-9)


@pytest.mark.parametrize(("lo", "hi", "n"), [(0.0, 1.7, 18), (-0.3, 0.9, 20), (0.2, 0.2, 5), (1.0, 2.0, 1), (-1, 1, 2)])
def test_linspace_is_numpys(lo, hi, n):
    np.testing.assert_array_equal(_linspace(lo, hi, n), np.linspace(lo, hi, n))


@pytest.mark.parametrize("window", [(0.0, 0.12, -0.4, 0.4), (0.3, 0.5, 0.1, 0.9), (-0.1, 0.1, -0.2, -0.1)])
@pytest.mark.parametrize(("nv", "nw"), [(20, 20), (1, 7), (5, 1)])
def test_window_samples_grid_and_zero_snap(window, nv, nw):
    v_lo, v_hi, w_lo, w_hi = window
    S = _window_samples(v_lo, v_hi, w_lo, w_hi, nv, nw)
    assert S.shape == (nv * nw, 2)
    assert S[:, 0].min() >= v_lo - 1e-12 and S[:, 0].max() <= v_hi + 1e-12
    assert S[:, 1].min() >= w_lo - 1e-12 and S[:, 1].max() <= w_hi + 1e-12
    if nw > 1 and w_lo <= 0.0 <= w_hi:
        assert (S[:, 1] == 0.0).any()  # driving straight is always a sample when it is in the window
    assert len(np.unique(S, axis=0)) == nv * nw or nv == 1 or nw == 1


@settings(max_examples=50, deadline=None)
@given(
    st.lists(st.one_of(st.floats(-1.0, 15.0), st.just(math.nan), st.just(math.inf)), min_size=0, max_size=30),
    st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.floats(-3.2, 3.2)),
)
def test_scan_points_base_matches_numpy(ranges, mount):
    r = np.asarray(ranges, np.float32)
    a = np.linspace(-math.pi, math.pi, r.size, endpoint=False).astype(np.float32)
    pts = scan_points_base(LaserScan(r, a, 0.05, 12.0), mount)
    rr, aa = r.astype(float), a.astype(float)
    ok = np.isfinite(rr) & (rr >= 0.05) & (rr < 12.0)
    x, y = rr[ok] * np.cos(aa[ok]), rr[ok] * np.sin(aa[ok])
    c, s = math.cos(mount[2]), math.sin(mount[2])
    if any(mount):
        x, y = mount[0] + c * x - s * y, mount[1] + s * x + c * y
    assert pts.shape == (int(ok.sum()), 2) and np.isfinite(pts).all()
    np.testing.assert_allclose(pts, np.column_stack([x, y]).reshape(-1, 2), atol=1e-12)


# -- final approach and the stopped goal check --------------------------------------------------------------
def _room() -> Scene:
    sc = Scene(bounds=(0.0, 0.0, 8.0, 6.0), name="room")
    for r in ((0, 0, 8, 0.1), (0, 5.9, 8, 6), (0, 0, 0.1, 6), (7.9, 0, 8, 6)):
        sc.add(Solid.rect(*r))
    return sc


def _drive(ctrl, scene, start, goal, limit=20.0):
    lidar = Lidar2D(n_beams=360, max_range=8.0, mount=Mount(0.0, 0.0, 0.2, 0.0))
    sim = Simulator(scene, "p3dx", {"lidar": lidar}, dt=0.1, goal_tolerance=0.0)
    ob = sim.reset(start, (goal.x, goal.y))
    infos = []
    for _ in range(int(limit / 0.1)):
        st_ = sim.state
        obs = Observation(st_.t, (st_.x, st_.y, st_.theta), (st_.v, st_.omega), ob["lidar"], 0.0, (0.0, 0.0, 0.0))
        cmd = ctrl.act(obs, goal)
        infos.append(dict(ctrl.last_info))
        if infos[-1].get("goal_reached"):
            break
        ob = sim.step(cmd).observation
    return sim, infos


@pytest.mark.parametrize("yaw0", [0.0, 1.5, math.pi])  # goal ahead, to the side, behind
def test_final_approach_turns_then_drives_straight_then_stops(yaw0):
    goal = Goal(4.0, 3.0, yaw=math.pi / 2, xy_tolerance=0.04, yaw_tolerance=0.05)
    sim, infos = _drive(DWA(robot="p3dx"), _room(), (3.6, 3.0, yaw0), goal)
    modes = [i["mode"] for i in infos]
    assert infos[-1].get("goal_reached"), modes[-5:]
    st_ = sim.state
    assert math.hypot(st_.x - 4.0, st_.y - 3.0) <= 0.04
    assert abs((st_.theta - math.pi / 2 + math.pi) % (2 * math.pi) - math.pi) <= 0.05
    assert abs(st_.v) <= 0.05 and abs(st_.omega) <= 0.1  # stopped goal check
    phases = [i.get("phase") for i in infos if i["mode"] == "final_approach"]
    assert "drive" in phases
    if abs(yaw0) > 1.0:  # the goal is off to the side / behind: it first turned in place towards it
        assert phases[0] == "turn"
        first_turn = next(k for k, i in enumerate(infos) if i.get("phase") == "turn")
        assert np.hypot(*(sim.trajectory[first_turn + 1, 1:3] - sim.trajectory[0, 1:3])) < 0.02
    # the drive was straight: the trajectory stays close to the line from where the drive began to the goal
    k0 = next(k for k, i in enumerate(infos) if i.get("phase") == "drive")
    p0 = sim.trajectory[k0, 1:3]
    d = np.array([4.0, 3.0]) - p0
    d /= np.linalg.norm(d)
    off = np.abs((sim.trajectory[k0:, 1] - p0[0]) * d[1] - (sim.trajectory[k0:, 2] - p0[1]) * d[0])
    assert off.max() < 0.05


def test_final_approach_gives_way_to_the_dwa_when_the_line_is_blocked():
    sc = _room()
    sc.add(Solid.box(4.0, 3.0, 0.1, 1.0, material="obstacle"))  # a thin wall between robot and goal
    dwa = DWA(robot="p3dx", final_approach_distance=1.0)
    scan_sim = Simulator(sc, "p3dx", {"lidar": Lidar2D(n_beams=360, max_range=8.0, mount=Mount(0, 0, 0.2, 0))})
    ob = scan_sim.reset((3.5, 3.0, 0.0), (4.4, 3.0))
    cmd = dwa.act(Observation(0.0, (3.5, 3.0, 0.0), (0.0, 0.0), ob["lidar"], 0.0, (0.0, 0.0, 0.0)), Goal(4.4, 3.0))
    assert dwa.last_info["mode"] != "final_approach"
    assert math.isfinite(cmd.v) and math.isfinite(cmd.omega)
    assert dwa.arc_is_free(scan_points_base(ob["lidar"]), 0.0, 1.0)  # turning in place is always free here
    assert not dwa.arc_is_free(scan_points_base(ob["lidar"]), 0.5, 0.0, 2.0)


def test_final_approach_can_be_turned_off():
    dwa = DWA(robot="p3dx", final_approach_distance=0.0)
    lidar = Lidar2D(n_beams=360, max_range=8.0, mount=Mount(0, 0, 0.2, 0))
    sim = Simulator(_room(), "p3dx", {"lidar": lidar})
    ob = sim.reset((3.6, 3.0, 0.0), (4.0, 3.0))
    dwa.act(Observation(0.0, (3.6, 3.0, 0.0), (0.0, 0.0), ob["lidar"], 0.0, (0.0, 0.0, 0.0)), Goal(4.0, 3.0))
    assert dwa.last_info["mode"] == "dwa"
