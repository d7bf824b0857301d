"""PL-ICP / point-to-point scan matching (lidarnav.slam.icp2d) on ray-cast synthetic scans and real intel scans."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lidarnav.errors import ConfigError, MatchError
from lidarnav.geometry import Pose2
from lidarnav.slam.icp2d import IcpConfig, ReferenceScan, _solve_pl, match_scans

# A room with an L-shaped outline, a box and a triangle: every direction is constrained.
ROOM = [
    [(-5, -4), (6, -4), (6, 3), (2, 3), (2, 5), (-5, 5)],
    [(1, 0), (2, 0), (2, 1), (1, 1)],
    [(-3, 1), (-2.5, 1.5), (-3, 2)],
]
CORRIDOR = [[(-40, -1), (40, -1)], [(-40, 1), (40, 1)]]


def _segments(polys, closed=True) -> np.ndarray:
    segs = []
    for poly in polys:
        p = np.asarray(poly, float)
        m = len(p) if closed and len(p) > 2 else len(p) - 1
        for i in range(m):
            segs.append(np.r_[p[i], p[(i + 1) % len(p)]])
    return np.array(segs)


def cast(segs, pose, n=360, fov=2 * math.pi, rmax=30.0, noise=0.0, seed=0):
    """Ray-cast a planar scan against segments from ``pose``; points in the sensor frame, in beam order."""
    x, y, th = pose
    step = fov / n if fov >= 2 * math.pi - 1e-9 else fov / (n - 1)
    ang = -fov / 2 + step * np.arange(n)
    d = np.stack([np.cos(ang + th), np.sin(ang + th)], 1)
    a, e = segs[:, :2], segs[:, 2:] - segs[:, :2]
    den = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]
    den = np.where(np.abs(den) < 1e-12, np.nan, den)
    w = a[None] - np.array([x, y])[None, None]
    t = (w[..., 0] * e[None, :, 1] - w[..., 1] * e[None, :, 0]) / den
    u = (w[..., 0] * d[:, None, 1] - w[..., 1] * d[:, None, 0]) / den
    with np.errstate(invalid="ignore"):
        t = np.where((t > 1e-9) & (u >= 0) & (u <= 1), t, np.inf).min(1)
    t[t > rmax] = np.inf
    if noise:
        t = t + np.random.default_rng(seed).normal(0.0, noise, t.shape)
    ok = np.isfinite(t)
    return np.stack([t[ok] * np.cos(ang[ok]), t[ok] * np.sin(ang[ok])], 1)


def rel(a, b) -> np.ndarray:
    return Pose2(*a).between(Pose2(*b)).as_array()


def err(est, gt) -> tuple[float, float]:
    d = Pose2(*gt).between(Pose2(*est))
    return math.hypot(d.x, d.y), abs(math.degrees(d.theta))


SEGS = _segments(ROOM)


@pytest.mark.parametrize("p2l", [True, False])
@pytest.mark.parametrize(
    "p0,p1",
    [((0, 0, 0), (0.3, -0.15, 0.25)), ((-1, 2, 1.0), (-0.8, 2.2, 0.8)), ((3, -2, -2.5), (3.1, -2.3, -2.3))],
)
def test_recovers_relative_pose(p2l, p0, p1):
    ref = cast(SEGS, p0, noise=0.003, seed=1)
    cur = cast(SEGS, p1, noise=0.003, seed=2)
    r = match_scans(ref, cur, np.zeros(3), IcpConfig(use_point_to_line_distance=p2l, max_iterations=80))
    assert r.valid, r.reason
    assert r.reason == ""
    et, er = err(r.pose, rel(p0, p1))
    tol_t, tol_r = (0.01, 0.2) if p2l else (0.02, 0.5)  # point-to-point is biased by the beam sampling
    assert et < tol_t and er < tol_r, (et, er)
    assert r.converged and r.iterations >= 1
    assert r.inlier_ratio > 0.5 and r.mean_error < (0.02 if p2l else 0.05)
    assert np.all(np.isfinite(r.cov)) and np.all(np.linalg.eigvalsh(r.cov) > 0)


def test_pose_convention_is_cur_in_ref():
    """A point of cur mapped by the pose lands on the same world point seen from ref."""
    p0, p1 = (0.5, 0.5, 0.3), (0.9, 0.2, 0.6)
    r = match_scans(cast(SEGS, p0), cast(SEGS, p1), np.zeros(3))
    assert np.allclose(r.pose, rel(p0, p1), atol=2e-3)
    # swapping the scans gives the inverse
    r2 = match_scans(cast(SEGS, p1), cast(SEGS, p0), np.zeros(3))
    assert np.allclose(r2.pose, Pose2(*r.pose).inverse().as_array(), atol=2e-3)


@settings(max_examples=25, deadline=None)
@given(
    dx=st.floats(-0.3, 0.3),
    dy=st.floats(-0.3, 0.3),
    dth=st.floats(-0.25, 0.25),
    ex=st.floats(-0.1, 0.1),
    eth=st.floats(-0.08, 0.08),
)
def test_random_offsets_within_basin(dx, dy, dth, ex, eth):
    p0 = (0.0, 0.0, 0.2)
    p1 = tuple(Pose2(*p0).compose(Pose2(dx, dy, dth)).as_array())
    gt = rel(p0, p1)
    init = gt + np.array([ex, -ex, eth])  # initial guess off by up to 14 cm / 4.6 deg
    r = match_scans(cast(SEGS, p0, noise=0.002, seed=3), cast(SEGS, p1, noise=0.002, seed=4), init)
    assert r.valid, r.reason
    et, er = err(r.pose, gt)
    assert et < 0.01 and er < 0.2


def test_closed_form_step_is_exact_for_large_rotation():
    """With exact correspondences one step of the constrained solve recovers any rotation (not linearised)."""
    rng = np.random.default_rng(0)
    p = rng.uniform(-5, 5, (50, 2))
    n = rng.normal(size=(50, 2))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    for th in (-2.8, -1.0, 0.5, 2.0, 3.1):
        q = Pose2(0.7, -1.2, th).transform_points(p)
        sol = _solve_pl(p, q, n, True)
        assert sol[3] == 1.0
        assert abs(sol[0] - 0.7) < 1e-6 and abs(sol[1] + 1.2) < 1e-6
        assert abs(math.remainder(sol[2] - th, 2 * math.pi)) < 1e-8
        sol2 = _solve_pl(p, q, n, False)
        assert abs(math.remainder(sol2[2] - th, 2 * math.pi)) < 1e-8


def test_point_to_line_costs_fewer_iterations_than_point_to_point():
    ref, cur = cast(SEGS, (0, 0, 0)), cast(SEGS, (0.2, 0.1, 0.15))
    a = match_scans(ref, cur, np.zeros(3), IcpConfig(max_iterations=100))
    b = match_scans(ref, cur, np.zeros(3), IcpConfig(use_point_to_line_distance=False, max_iterations=100))
    assert a.valid and b.valid
    assert a.iterations < b.iterations


@pytest.mark.parametrize(
    "ref,cur,needle",
    [
        (np.zeros((5, 2)), np.zeros((5, 2)), "too few points"),
        (np.empty((0, 2)), np.ones((50, 2)), "too few points"),
        (np.full((100, 2), np.nan), cast(SEGS, (0, 0, 0)), "too few points"),
    ],
)
def test_too_few_points_is_invalid(ref, cur, needle):
    r = match_scans(ref, cur)
    assert not r.valid and needle in r.reason
    assert np.allclose(r.pose, 0.0)


def test_corridor_is_degenerate():
    segs = _segments(CORRIDOR, closed=False)
    ref = cast(segs, (0, 0, 0), rmax=10, noise=0.003, seed=1)
    cur = cast(segs, (0.3, 0.02, 0.01), rmax=10, noise=0.003, seed=2)
    r = match_scans(ref, cur, np.zeros(3))
    assert not r.valid
    assert "degenerate" in r.reason
    assert r.degeneracy < IcpConfig().degeneracy_ratio
    # the same scans in the room are fine
    assert match_scans(cast(SEGS, (0, 0, 0)), cast(SEGS, (0.3, 0.02, 0.01))).degeneracy > 0.05


def test_nan_points_are_dropped():
    ref, cur = cast(SEGS, (0, 0, 0)), cast(SEGS, (0.1, 0.05, 0.05))
    bad = cur.copy()
    bad[::7] = np.nan
    r = match_scans(ref, bad, np.zeros(3))
    assert r.valid
    assert err(r.pose, rel((0, 0, 0), (0.1, 0.05, 0.05)))[0] < 0.01


def test_far_off_initial_guess_is_rejected_not_wild():
    ref, cur = cast(SEGS, (0, 0, 0)), cast(SEGS, (0.1, 0.0, 0.0))
    r = match_scans(ref, cur, np.array([0.0, 0.0, 0.0]), IcpConfig(max_linear_correction=0.05))
    assert not r.valid and "correction too large" in r.reason


def test_bad_arguments_raise():
    with pytest.raises(MatchError):
        match_scans(np.zeros((20, 3)), np.zeros((20, 2)))
    with pytest.raises(MatchError):
        match_scans(np.zeros((20, 2)), np.zeros((20, 2)), init=[np.nan, 0, 0])
    with pytest.raises(ConfigError):
        IcpConfig(outliers_maxPerc=0.0)
    with pytest.raises(ConfigError):
        IcpConfig(max_correspondence_dist=-1)


def test_prepared_reference_gives_same_answer():
    ref, cur = cast(SEGS, (0, 0, 0)), cast(SEGS, (0.2, -0.1, 0.1))
    a = match_scans(ref, cur)
    b = match_scans(ReferenceScan(ref), cur)
    assert np.allclose(a.pose, b.pose)


def _intel(n):
    from lidarnav.data import data_path

    path = data_path("radish", "intel.clf.bz2")
    if not path.is_file():
        pytest.skip(f"intel log {path} not found")
    from lidarnav.io.carmen import read_carmen

    return read_carmen(path, max_scans=n)


def test_real_consecutive_scans_agree_with_odometry():
    log = _intel(1200)
    diffs, ok = [], 0
    pairs = range(200, 1190, 10)
    for i in pairs:
        a, b = log.scans[i], log.scans[i + 2]
        odo = rel(a.odom, b.odom)
        r = match_scans(a.points(), b.points(), odo)
        if r.valid:
            ok += 1
            diffs.append(err(r.pose, odo))
    assert ok >= 0.9 * len(pairs)
    d = np.array(diffs)
    # short gaps: wheel odometry is good, so the matcher agrees with it within a few cm / deg
    assert np.median(d[:, 0]) < 0.03 and np.median(d[:, 1]) < 1.5
    assert np.percentile(d[:, 0], 95) < 0.15


def test_real_scan_matching_beats_odometry_on_relations():
    """On intel's ground-truth relations between nearby scans the matched relation has lower error."""
    from lidarnav.slam.relations import read_relations

    log = _intel(3000)
    from lidarnav.data import data_path

    rels = read_relations(data_path("radish", "intel.relations"), log.times)
    rows = [(i, j, g) for i, j, g in zip(rels.i, rels.j, rels.rel, strict=True) if i < j and j - i < 40]
    assert len(rows) > 20
    e_odo, e_icp = [], []
    for i, j, g in rows:
        a, b = log.scans[i], log.scans[j]
        odo = rel(a.odom, b.odom)
        r = match_scans(a.points(), b.points(), odo)
        est = r.pose if r.valid else odo
        e_odo.append(err(odo, g))
        e_icp.append(err(est, g))
    e_odo, e_icp = np.array(e_odo), np.array(e_icp)
    assert e_icp[:, 1].mean() < e_odo[:, 1].mean()
    assert e_icp[:, 0].mean() < 0.05


def test_knn_normals_on_a_shuffled_submap():
    """A reference that is not in beam order (a merged submap) needs kNN normals; they give the same answer."""
    p0, p1 = (0.0, 0.0, 0.0), (0.25, -0.1, 0.12)
    ref = np.concatenate([cast(SEGS, p0, noise=0.002, seed=5), Pose2(*rel(p0, (0.3, 0.3, 0.2))).transform_points(
        cast(SEGS, (0.3, 0.3, 0.2), noise=0.002, seed=6))])
    ref = ref[np.random.default_rng(0).permutation(len(ref))]
    cur = cast(SEGS, p1, noise=0.002, seed=7)
    r = match_scans(ref, cur, np.zeros(3), IcpConfig(normal_method="knn"))
    assert r.valid, r.reason
    et, er = err(r.pose, rel(p0, p1))
    assert et < 0.01 and er < 0.2
    # index neighbours of a shuffled cloud are meaningless: hardly any normal survives the gap test
    assert ReferenceScan(ref).tree_points.shape[0] < 0.5 * ReferenceScan(ref, IcpConfig(normal_method="knn")).\
        tree_points.shape[0]
    with pytest.raises(ConfigError):
        IcpConfig(normal_method="pca")


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 10_000), st.floats(0.05, 1.0))
def test_grid_nearest_matches_brute_force(seed, dmax):
    from lidarnav.slam.icp2d import _grid_build, _grid_nearest

    rng = np.random.default_rng(seed)
    p = rng.uniform(-5, 5, (200, 2))
    q = rng.uniform(-6, 6, (100, 2))
    start, order, gx, gy, nx, ny = _grid_build(p, dmax)
    j, d = _grid_nearest(p, q, start, order, gx, gy, nx, ny, dmax, dmax)
    dd = np.linalg.norm(q[:, None] - p[None], axis=2)
    best = dd.min(1)
    hit = best <= dmax
    assert np.array_equal(j >= 0, hit)
    assert np.allclose(d[hit], best[hit])


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 100_000), st.sampled_from([3, 5, 40]), st.booleans())
def test_constrained_solve_is_the_global_minimum(seed, n, p2l):
    """The closed-form step equals a brute-force search over theta (translation optimal for each theta)."""
    rng = np.random.default_rng(seed)
    p = rng.uniform(-4, 4, (n, 2))
    q = rng.uniform(-4, 4, (n, 2))  # arbitrary, noisy "correspondences"
    nrm = rng.normal(size=(n, 2))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    sol = _solve_pl(p, q, nrm, p2l)
    assert sol[3] == 1.0

    def cost(x, y, th):
        c, s = math.cos(th), math.sin(th)
        d = np.stack([c * p[:, 0] - s * p[:, 1] + x - q[:, 0], s * p[:, 0] + c * p[:, 1] + y - q[:, 1]], 1)
        return float(np.sum(np.einsum("ij,ij->i", d, nrm) ** 2)) if p2l else float(np.sum(d**2))

    th = np.linspace(-math.pi, math.pi, 4001)[:, None]
    rp = np.stack([np.cos(th) * p[:, 0] - np.sin(th) * p[:, 1], np.sin(th) * p[:, 0] + np.cos(th) * p[:, 1]], -1)
    if p2l:  # optimal translation for each theta: least squares on n . t = n . (q - R p)
        A = nrm.T @ nrm + 1e-12 * np.eye(2)
        b = np.einsum("ij,tij->ti", nrm, q - rp) @ nrm
        t = np.linalg.solve(A, b.T).T
        d = rp + t[:, None, :] - q
        costs = np.sum(np.einsum("tij,ij->ti", d, nrm) ** 2, axis=1)
    else:
        t = (q - rp).mean(axis=1)
        costs = np.sum((rp + t[:, None, :] - q) ** 2, axis=(1, 2))
    best = float(costs.min())
    assert cost(*sol[:3]) <= best + 1e-6 * (1 + best)
