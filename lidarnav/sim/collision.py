"""Swept-footprint collision checking along the unicycle arc of one simulation step.

Checking the footprint only at the end pose of a step lets a fast robot jump over a thin post or
clip a corner between two checked poses (2 m/s for 0.1 s is 0.2 m, ten times the diameter of a 1 cm
post). :func:`swept_contact` instead certifies the *whole* arc.

Method. For constant (v, ω) the robot centre moves at speed |v| and the body turns at |ω| about it,
so every footprint point (at most R from the centre, R the footprint's bounding radius) moves at
most ``S = |v| + |ω|·R`` m/s, and over a sub-interval of duration h no point moves more than
``d = h·S``. Every pose of the interval is within h/2 of its midpoint in time, so every footprint of
the interval lies inside the footprint at the midpoint grown by d/2: one :func:`footprint_hit` at
the midpoint with ``margin = d/2`` clears the whole interval (rectangles are grown by the margin on
both axes, a superset of the round growth, so this stays conservative). The arc is cut into
intervals with d <= ``SWEEP_COARSE`` and scanned in time order; an interval whose test fires is
halved (d and the margin halve) and its halves scanned in order, down to d <= ``tol``. A fired test
at that finest level is a contact: the scan stops and returns the start of that interval. An
interval that turns out free at a finer level lets the scan continue past it.

Guarantees (exact arithmetic; margins carry a 1e-9 m allowance for rounding):

* **no miss** — the returned fraction f is such that no pose of the sub-arc [0, f·dt] overlaps a
  primitive in the band (everything before f was certified free); in particular if any pose of the
  arc overlaps a primitive, a contact is reported, at or before the first overlapping pose.
* **bounded false alarm** — a contact is reported only when ``footprint_hit`` with
  ``margin <= tol/2`` (hence also with ``margin = tol``) fires for the returned primitive at a pose
  of [f·dt, f·dt + tol/(2S)]: the footprint there is within tol/2 of it (tol/√2 for a rectangle
  against a polygon, whose margin grows a square), and the rest pose f·dt is at most tol/2 m of
  footprint motion before that pose. (It may be a near miss within that distance, not a touch.)

So the rest pose is free and within about tol of the primitive. Met head on (the gap closing at the
full speed S) it is also within tol of motion before the first overlapping pose; in a grazing
contact the gap closes slower than S, so the footprint comes within tol of the primitive, and the
robot stops, somewhat earlier along the arc than the first overlap.

The start pose is assumed free (it was the end pose of the previous, checked, step); it is never
tested on its own, so a robot resting against a wall can drive away from it.

Cost: the first scan uses the fewest intervals, a power of two, with motion <= SWEEP_COARSE each, so a
step of 0.2 m (2 m/s for 0.1 s) in open space is one footprint test (with a 0.1 m margin). Near
obstacles the fired intervals are halved until the margin fits in the clearance (about 2 tests per
halving of the part of the arc near the obstacle); a contact costs ~2·log2(SWEEP_COARSE / tol) tests
(~24 with the defaults). Coarse intervals of 0.2–1 m measured fastest in cluttered worlds (a smaller
SWEEP_COARSE, e.g. 0.05 m, was ~2x slower there and ~2.5x slower in open space).
"""

from __future__ import annotations

import math

import numba as nb

from lidarnav.sensors.raycast import footprint_hit

SWEEP_TOL = 1e-4  # m: how close the footprint must come to a primitive (at the finest level) to count as contact
SWEEP_COARSE = 0.25  # m: largest footprint motion per interval of the first scan (margin = half of it)
_EPS = 1e-9  # m added to every margin: rounding in the arc and in the tests
_MAX_LEVEL = 32  # halvings below the coarse level at most (0.25 m / 2^32 < 1e-10 m: unreached for tol >= 1e-9)


@nb.njit(cache=True, _nrt=False)
def arc_pose(x, y, th, v, w, t):
    """Pose after t seconds of constant (v, ω) from (x, y, θ): the exact unicycle arc (a straight line
    for |ω| < 1e-9), θ wrapped to [-π, π) — the numba twin of :func:`lidarnav.robot.integrate_arc`."""
    if abs(w) < 1e-9:
        return x + v * t * math.cos(th), y + v * t * math.sin(th), th
    th2 = th + w * t
    r = v / w
    return (
        x + r * (math.sin(th2) - math.sin(th)),
        y - r * (math.cos(th2) - math.cos(th)),
        (th2 + math.pi) % (2 * math.pi) - math.pi,
    )


@nb.njit(cache=True, _nrt=False)
def footprint_speed(v, w, kind, radius, hl, hw):
    """Bound on the speed of any footprint point (m/s): |v| + |ω|·R, R the footprint's bounding radius."""
    r = radius if kind == 0 else math.hypot(hl, hw)
    return abs(v) + abs(w) * r


@nb.njit(cache=True, _nrt=False)
def swept_contact(A, s, x, y, th, v, w, dt, kind, radius, hl, hw, zlo, zhi, tol):
    """First contact of the footprint swept from (x, y, θ) by constant (v, ω) over dt, in scene s.

    Footprint and band as in :func:`footprint_hit` (kind 0: circle of ``radius``; kind 1: rectangle
    of half length hl along θ, half width hw; primitives overlapping the height band [zlo, zhi]).
    Returns ``(1.0, -1)`` when the swept region is free, else ``(f, p)``: f in [0, 1) is a fraction
    of dt such that every pose of [0, f·dt] is free, and p (a primitive index of ``A``) is the one
    the footprint comes within tol/2 of (tol/√2 for a rectangle against a polygon) at a pose at most
    tol/2 m of footprint motion after f·dt. No overlap on the arc is ever missed; a contact is
    reported only when the footprint comes that close (see the module docstring). The start pose is
    assumed free and is not tested."""
    speed = footprint_speed(v, w, kind, radius, hl, hw)
    total = speed * dt
    if not total > 0.0:  # no motion (or dt <= 0): the start pose, free by assumption
        return 1.0, -1
    tol = max(tol, 1e-9)
    # coarse level: n0 = 2^k0 intervals of motion <= SWEEP_COARSE
    k0 = 0
    while total / (1 << k0) > SWEEP_COARSE and k0 < 30:
        k0 += 1
    level = k0
    idx = 0  # current interval [idx, idx + 1] · dt / 2^level
    n0 = 1 << k0
    while True:
        scale = math.ldexp(1.0, -level)  # interval length as a fraction of dt
        d = total * scale
        xm, ym, thm = arc_pose(x, y, th, v, w, (idx + 0.5) * scale * dt)
        p = footprint_hit(A, s, xm, ym, thm, kind, radius, hl, hw, zlo, zhi, 0.5 * d + _EPS)
        if p < 0:  # the interval is free: next one, climbing back while this was a right half
            idx += 1
            while level > k0 and idx % 2 == 0:
                idx //= 2
                level -= 1
            if level == k0 and idx == n0:
                return 1.0, -1
        elif d <= tol or level - k0 >= _MAX_LEVEL:
            return idx * scale, p
        else:  # halve it, left half first
            level += 1
            idx *= 2


def first_contact(packed_arrays, scene_id, x, y, th, v, w, dt, footprint, band, tol=SWEEP_TOL):
    """Plain-Python entry to :func:`swept_contact`, for the single-robot ``Simulator``.

    ``packed_arrays``: a ``raycast.Packed`` (``PackedScenes.arrays``; a ``PackedScenes`` is accepted too);
    ``scene_id``: the scene within it; (x, y, th): the start pose (assumed free); (v, w) held for dt;
    ``footprint = (kind, radius, hl, hw)`` as in ``footprint_hit``; ``band = (zlo, zhi)``.
    Returns ``(frac, prim)``: ``(1.0, -1)`` when the whole arc is free, else the rest fraction of dt
    (the pose ``arc_pose(x, y, th, v, w, frac * dt)`` is free) and the primitive touched (map it to a
    solid with ``packed_arrays.p_solid[prim]``)."""
    A = getattr(packed_arrays, "arrays", packed_arrays)
    kind, radius, hl, hw = footprint
    zlo, zhi = band
    if not tol > 0:
        raise ValueError(f"tol must be > 0, got {tol!r}")
    vals = (x, y, th, v, w, dt)
    if not all(math.isfinite(float(a)) for a in vals):
        raise ValueError(f"pose, twist and dt must be finite, got {vals!r}")
    f, p = swept_contact(
        A,
        int(scene_id),
        float(x),
        float(y),
        float(th),
        float(v),
        float(w),
        float(dt),
        int(kind),
        float(radius),
        float(hl),
        float(hw),
        float(zlo),
        float(zhi),
        float(tol),
    )
    return float(f), int(p)
