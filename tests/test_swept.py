"""Swept-footprint collision (lidarnav.sim.collision): thin posts between checked poses, straight,
turning and in-place arcs, near misses, a property test against dense brute-force sampling, and
VecSim reporting a post that the end-pose check alone would step over."""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from lidarnav.robot import RobotConfig, integrate_arc
from lidarnav.sensors.raycast import PackedScenes, footprint_hit
from lidarnav.sim.collision import SWEEP_TOL, arc_pose, first_contact, footprint_speed, swept_contact
from lidarnav.sim.vecsim import VecSim, _step_all
from lidarnav.world.scene import Scene, Solid

HL, HW = 0.254, 0.215  # Jackal-like 0.508 x 0.430 m rectangle
CIRCLE = (0, 0.25, 0.0, 0.0)
RECT = (1, 0.0, HL, HW)
BAND = (0.02, 0.5)
DT = 0.1
POST_R = 0.01
RC = math.hypot(HL, HW)  # corner radius of the rectangle
ALPHA = math.atan2(HW, HL)  # corner angle of the rectangle


def post_scene(cx: float, cy: float, r: float = POST_R, square_yaw: float | None = None) -> Scene:
    """One thin post: a cylinder of radius r, or (square_yaw given) a square of side 2r turned by square_yaw."""
    sc = Scene(bounds=(-5.0, -5.0, 5.0, 5.0), name="post")
    if square_yaw is None:
        sc.add(Solid.circle(cx, cy, r, name="post"))
    else:
        sc.add(Solid.box(cx, cy, 2 * r, 2 * r, square_yaw, name="post"))
    return sc


@nb.njit(cache=True)
def _first_hit(A, x, y, th, v, w, t0, t1, n, kind, rad, hl, hw, zlo, zhi, margin):
    """Index of the first of n poses evenly spaced over [t0, t1] on the arc whose footprint hits, or -1."""
    for k in range(n):
        t = t0 + (t1 - t0) * k / (n - 1)
        px, py, pth = arc_pose(x, y, th, v, w, t)
        if footprint_hit(A, 0, px, py, pth, kind, rad, hl, hw, zlo, zhi, margin) >= 0:
            return k
    return -1


def hits(A, pose, fp, margin=0.0) -> int:
    kind, rad, hl, hw = fp
    return footprint_hit(A, 0, *pose, kind, rad, hl, hw, *BAND, margin)


def sweep(A, start, v, w, fp, dt=DT, tol=SWEEP_TOL):
    kind, rad, hl, hw = fp
    return swept_contact(A, 0, *start, v, w, dt, kind, rad, hl, hw, *BAND, tol)


def touches_after(A, start, v, w, fp, f, dt=DT, tol=SWEEP_TOL, n=64) -> bool:
    """Some pose of [f·dt, f·dt + tol/S] has the footprint within tol (footprint_hit with margin tol)."""
    S = footprint_speed(v, w, *fp)
    t0 = f * dt
    return _first_hit(A, *start, v, w, t0, t0 + tol / S, n, *fp, *BAND, tol) >= 0


def check_contact_against_brute_force(A, start, v, w, fp, head_on=False, n=10_000):
    """The shared assertions of a contact case: swept_contact rests no later than the first contact
    that dense sampling finds, at a free pose within ~tol of the post, with a pose within tol of the
    post at most tol of motion after it. Head on (the gap closes at the full footprint speed S) the
    rest pose is also within tol of motion before the first overlapping sample; in a grazing contact
    the gap closes slower than S, so the footprint comes within tol earlier than that."""
    ti = _first_hit(A, *start, v, w, 0.0, DT, n, *fp, *BAND, 0.0)
    assert ti > 0, "the arc must overlap the post (and the start be free)"
    t_hit = DT * ti / (n - 1)
    t_prev = DT * (ti - 1) / (n - 1)
    f, p = sweep(A, start, v, w, fp)
    assert p == 0
    assert 0.0 <= f < 1.0
    assert f * DT <= t_hit + 1e-12  # no later than the first overlapping sample
    rest = arc_pose(*start, v, w, f * DT)
    assert hits(A, rest, fp) == -1  # the rest pose is free ...
    assert hits(A, rest, fp, 2 * SWEEP_TOL) == 0  # ... and touching
    assert touches_after(A, start, v, w, fp, f)
    if head_on:
        assert f * DT >= t_prev - SWEEP_TOL / footprint_speed(v, w, *fp)
    assert first_contact(A, 0, *start, v, w, DT, fp, BAND) == (f, p)
    return f


# -- the thin post between two checked poses ------------------------------------------------------
def _side_clip_circle(side: float = 0.0):
    """Circle r=0.25 at 2 m/s along the 45° diagonal, post 0.25 m (+ side) beside the middle of the
    0.2 m arc: the ends are 0.269 m from the post centre (> 0.26, free), the middle 0.25 (< 0.26)."""
    th = math.pi / 4
    start = (1.0, -0.5, th)
    mx, my, _ = integrate_arc(*start, 2.0, 0.0, 0.5 * DT)
    d = 0.25 + side
    return start, 2.0, 0.0, CIRCLE, (mx - d * math.sin(th), my + d * math.cos(th))


def _inner_clip_rect(rho: float = 0.278):
    """Rectangle at 2 m/s turning at 4 rad/s (turning radius 0.5 m, 0.4 rad per step) along the
    diagonal; the post sits rho from the turning centre on the line to the middle pose, so the inner
    side (0.285 m from the centre) bulges over it in the middle (0.285 - 0.01 < rho) while at both
    ends (±0.2 rad) the side is farther than rho·cos(0.2) + 0.01 < 0.285 from it."""
    th = math.pi / 4
    start = (0.5, 0.2, th)
    v, w = 2.0, 4.0
    cx, cy = start[0] - (v / w) * math.sin(th), start[1] + (v / w) * math.cos(th)  # turning centre
    mx, my, _ = integrate_arc(*start, v, w, 0.5 * DT)
    u = math.hypot(mx - cx, my - cy)
    return start, v, w, RECT, (cx + rho * (mx - cx) / u, cy + rho * (my - cy) / u)


def _through(fp):
    """6 m/s straight along the diagonal: 0.6 m per step, more than the footprint's length plus the post,
    so the post (on the centre line, 0.3 m ahead) passes right through the footprint between the two poses."""
    th = math.pi / 4
    start = (-1.0, -1.0, th)
    return start, 6.0, 0.0, fp, (start[0] + 0.3 * math.cos(th), start[1] + 0.3 * math.sin(th))


def _rotation_corner(w: float = 4.0, out: float = 0.005):
    """In-place rotation by w·dt = ±0.4 rad: the front corner (radius RC) sweeps over a post placed at
    the corner's middle position, RC + out from the centre; at both ends the post is ~4 cm off the sides."""
    start = (0.3, -0.7, 0.4)
    a = start[2] + 0.5 * w * DT + math.copysign(ALPHA, w)
    rho = RC + out
    return start, 0.0, w, RECT, (start[0] + rho * math.cos(a), start[1] + rho * math.sin(a))


CONTACT_CASES = {
    "circle-side-clip-2mps": _side_clip_circle(),
    "rect-inner-side-clip-2mps-turning": _inner_clip_rect(),
    "circle-through-6mps": _through(CIRCLE),
    "rect-through-6mps": _through(RECT),
    "rect-rotation-ccw": _rotation_corner(4.0),
    "rect-rotation-cw": _rotation_corner(-4.0),
}


@pytest.mark.parametrize("case", list(CONTACT_CASES))
def test_thin_post_between_end_poses_is_found(case):
    start, v, w, fp, (px, py) = CONTACT_CASES[case]
    A = PackedScenes([post_scene(px, py)]).arrays
    end = arc_pose(*start, v, w, DT)
    # the end-pose check sees nothing: both poses of the step are free
    assert hits(A, start, fp) == -1 and hits(A, end, fp) == -1
    f = check_contact_against_brute_force(A, start, v, w, fp, head_on="through" in case)
    assert 0.05 < f < 0.95  # the contact is in the middle of the arc


def test_reverse_motion_finds_the_same_post():
    start, v, w, fp, (px, py) = CONTACT_CASES["circle-side-clip-2mps"]
    A = PackedScenes([post_scene(px, py)]).arrays
    back_start = arc_pose(*start, v, w, DT)
    assert hits(A, back_start, fp) == -1
    check_contact_against_brute_force(A, back_start, -v, -w, fp)


NEAR_MISS_CASES = {  # the same geometry moved out so that the footprint passes 1 mm (10 tol) from the post
    "circle-side-1mm": _side_clip_circle(side=0.011),
    "rect-inner-side-1mm": _inner_clip_rect(rho=0.274),
    "rect-rotation-1mm": _rotation_corner(4.0, out=0.011),
}


@pytest.mark.parametrize("case", list(NEAR_MISS_CASES))
def test_near_miss_is_free(case):
    start, v, w, fp, (px, py) = NEAR_MISS_CASES[case]
    A = PackedScenes([post_scene(px, py)]).arrays
    # dense sampling: free at margin 0 and at margin 0.5 mm, touching at 1.5 mm (it is a 1 mm near miss)
    assert _first_hit(A, *start, v, w, 0.0, DT, 10_000, *fp, *BAND, 0.0) == -1
    assert _first_hit(A, *start, v, w, 0.0, DT, 10_000, *fp, *BAND, 5e-4) == -1
    assert _first_hit(A, *start, v, w, 0.0, DT, 10_000, *fp, *BAND, 1.5e-3) >= 0
    assert sweep(A, start, v, w, fp) == (1.0, -1)
    # with a tolerance coarser than the gap, a near miss may be (and here is) reported as a touch
    f, p = sweep(A, start, v, w, fp, tol=0.01)
    assert p == 0 and touches_after(A, start, v, w, fp, f, tol=0.01)


@pytest.mark.parametrize("fp", [CIRCLE, RECT], ids=["circle", "rect"])
def test_resting_against_the_post_can_drive_away(fp):
    """The start pose is not tested: a robot at rest touching the post (within tol) backs off freely,
    but driving on into it is a contact at once."""
    start, v, w, _, (px, py) = _through(fp)
    A = PackedScenes([post_scene(px, py)]).arrays
    f, p = sweep(A, start, v, w, fp)
    rest = arc_pose(*start, v, w, f * DT)
    assert p == 0 and hits(A, rest, fp) == -1 and hits(A, rest, fp, 2 * SWEEP_TOL) == 0
    assert sweep(A, rest, -1.0, 0.0, fp) == (1.0, -1)
    f2, p2 = sweep(A, rest, 1.0, 0.0, fp)
    assert p2 == 0 and f2 * DT * 1.0 <= 2 * SWEEP_TOL


def test_no_motion_and_open_space():
    A = PackedScenes([post_scene(4.0, 4.0)]).arrays
    for fp in (CIRCLE, RECT):
        assert sweep(A, (0.0, 0.0, 0.3), 0.0, 0.0, fp) == (1.0, -1)
        assert sweep(A, (0.0, 0.0, 0.3), 2.0, 4.0, fp) == (1.0, -1)
        assert sweep(A, (0.0, 0.0, 0.3), -2.0, 0.0, fp) == (1.0, -1)
    # an arc that ends inside the post: contact, resting before it
    f, p = sweep(A, (3.0, 3.0, math.pi / 4), 2.0 / DT, 0.0, CIRCLE)  # 2 m step ending 0.83 m past the post
    assert p == 0 and 0.0 < f < 1.0
    assert hits(A, arc_pose(3.0, 3.0, math.pi / 4, 2.0 / DT, 0.0, f * DT), CIRCLE) == -1


def test_arc_pose_matches_integrate_arc():
    rng = np.random.default_rng(0)
    for _ in range(200):
        x, y, th = rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-math.pi, math.pi)
        v, w, t = rng.uniform(-2, 2), rng.choice([0.0, 1e-10, rng.uniform(-4, 4)]), rng.uniform(0, 0.5)
        a = arc_pose(x, y, th, v, w, t)
        b = integrate_arc(x, y, th, v, w, t)
        assert np.allclose(a[:2], b[:2], atol=1e-12)
        assert math.cos(a[2] - b[2]) == pytest.approx(1.0, abs=1e-12)


def test_first_contact_validates_and_accepts_packed_scenes():
    start, v, w, fp, (px, py) = CONTACT_CASES["circle-side-clip-2mps"]
    ps = PackedScenes([post_scene(px, py)])
    f, p = first_contact(ps, 0, *start, v, w, DT, fp, BAND)
    assert (f, p) == first_contact(ps.arrays, 0, *start, v, w, DT, fp, BAND) and p == 0
    assert isinstance(f, float) and isinstance(p, int)
    with pytest.raises(ValueError):
        first_contact(ps, 0, *start, v, w, DT, fp, BAND, tol=0.0)
    with pytest.raises(ValueError):
        first_contact(ps, 0, *start, math.nan, w, DT, fp, BAND)


# -- property: dense brute-force sampling -----------------------------------------------------
@settings(max_examples=100, deadline=None)
@given(
    rect=st.booleans(),
    square=st.booleans(),
    r=st.floats(0.005, 0.2),
    v=st.floats(-2.5, 2.5),
    w=st.floats(-4.0, 4.0),
    th=st.floats(-math.pi, math.pi),
    t_post=st.floats(0.0, 1.0),
    off_a=st.floats(-math.pi, math.pi),
    off_d=st.floats(0.0, 0.6),
    yaw=st.floats(0.0, math.pi / 2),
)
def test_property_against_dense_sampling(rect, square, r, v, w, th, t_post, off_a, off_d, yaw):
    fp = RECT if rect else CIRCLE
    start = (0.2, -0.1, th)
    # a post near the arc: offset from the centre of a random pose along it
    mx, my, _ = arc_pose(*start, v, w, t_post * DT)
    px, py = mx + off_d * math.cos(off_a), my + off_d * math.sin(off_a)
    A = PackedScenes([post_scene(px, py, r, yaw if square else None)]).arrays
    assume(hits(A, start, fp) == -1)
    n = 2000
    ti = _first_hit(A, *start, v, w, 0.0, DT, n, *fp, *BAND, 0.0)
    f, p = sweep(A, start, v, w, fp)
    if ti >= 0:  # no miss, and no later than the first overlapping sample
        assert p == 0
        assert f * DT <= DT * ti / (n - 1) + 1e-12
    if p >= 0:  # bounded false alarm; the rest pose is free
        assert p == 0 and 0.0 <= f < 1.0
        assert hits(A, arc_pose(*start, v, w, f * DT), fp) == -1
        assert touches_after(A, start, v, w, fp, f)
    else:
        assert f == 1.0


# -- VecSim -----------------------------------------------------------------------------------
FAST_CIRCLE = RobotConfig("fast-circle", max_v=2.0, max_omega=4.0, footprint="circle", radius=0.25)


@pytest.mark.parametrize(
    "robot, case", [(FAST_CIRCLE, "circle-side-clip-2mps"), ("jackal", "rect-inner-side-clip-2mps-turning")]
)
def test_vecsim_reports_post_that_end_pose_check_misses(robot, case):
    start, v, w, fp, (px, py) = CONTACT_CASES[case]
    vs = VecSim(1, seed=0, scenes=[post_scene(px, py)], robot=robot, v_max=2.0, omega_max=4.0)
    assert vs._fp == fp
    A = vs.packed.arrays
    zlo, zhi = vs._band
    # what the end-pose check alone would see: a free start and a free end pose
    end = arc_pose(*start, v, w, DT)
    for pose in (start, end):
        assert footprint_hit(A, 0, *pose, *fp, zlo, zhi, 0.0) == -1
    state = np.array([[*start, v, w]])  # already at full speed
    active, collided = np.ones(1, bool), np.zeros(1, bool)
    _step_all(A, vs.scene_ids, state, np.array([[v, w]]), vs._lim, DT, *fp, zlo, zhi, active, collided)
    assert collided[0]
    assert state[0, 3] == 0.0 and state[0, 4] == 0.0
    rest = tuple(state[0, :3])
    assert footprint_hit(A, 0, *rest, *fp, zlo, zhi, 0.0) == -1  # resting free, touching
    assert footprint_hit(A, 0, *rest, *fp, zlo, zhi, 1e-3) == 0
    f, p = first_contact(A, 0, *start, v, w, DT, fp, (zlo, zhi))
    assert p == 0 and np.allclose(rest[:2], arc_pose(*start, v, w, f * DT)[:2], atol=1e-12)
    # through the env API: full-speed action, the step is reported as a collision
    vs.state[0] = (*start, v, w)
    vs.goal[0] = (4.0, 4.0)
    _, rew, term, _, info = vs.step(np.array([[1.0, w / 4.0]]))
    assert info["collision"][0] and term[0] and rew[0] == vs.config.r_collision


@pytest.mark.parametrize("realistic", [False, True])
def test_simulator_catches_a_thin_post_crossed_diagonally_at_speed(realistic):
    """The Simulator (ideal and with the realism layer) stops at a 1 cm post that an end-pose check would step
    over: a 0.2 m circle at 2 m/s on a 45° diagonal, the post off the centre line so it meets the rim."""
    from lidarnav.robot import Command, RobotConfig
    from lidarnav.sim.realism import RealismConfig
    from lidarnav.sim.simulator import Simulator
    from lidarnav.world.scene import Scene, Solid

    r = RobotConfig("fast", radius=0.05, max_v=2.0, max_acc=1e6, max_alpha=1e6)
    sc = Scene(bounds=(-1.0, -1.0, 5.0, 5.0))
    a = 1.5 / math.sqrt(2)  # 1.5 m along the diagonal: midway between the end poses at 1.4 and 1.6 m
    px, py = a + 0.04 / math.sqrt(2), a - 0.04 / math.sqrt(2)  # 4 cm to the right of the diagonal
    sc.add(Solid.circle(px, py, 0.01))
    real = RealismConfig(command_latency=0.0, command_jitter=0.0, motor_tau=0.0, slip_v_std=0.0,
                         yaw_slip_std=0.0, slip_noise=0.0) if realistic else None
    sim = Simulator(sc, r, dt=0.1, realism=real)
    sim.reset((0.0, 0.0, math.pi / 4))
    # the end poses of the steps lie 0.2 m apart on the diagonal: none of them overlaps the post
    for k in range(1, 12):
        d = 0.2 * k
        assert sim.collides(d / math.sqrt(2), d / math.sqrt(2), math.pi / 4) < 0
    hit = False
    for _ in range(12):
        if sim.step(Command(2.0, 0.0)).collided:
            hit = True
            break
    assert hit
    st = sim.state
    gap = math.hypot(st.x - px, st.y - py) - 0.01 - 0.05
    assert -1e-6 <= gap <= 2e-3  # resting at the post, not inside it
