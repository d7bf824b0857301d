"""Ground segmentation: incremental line fitting in angular sectors (paper 004, §3.2) and a RANSAC plane.

Both stages return the cloud with a bool field ``ground`` (or, with ``keep="ground"`` / ``"obstacle"``, only
those points). Heights are in the cloud's frame: the sensor sits ``sensor_height`` above a level ground,
so a flat ground reads ``z = -sensor_height``.

``ground_linefit`` works as follows (one numba kernel, linear in the number of points):

1. Polar partition. The xy plane is cut into ``N = 2π / Δα`` angular sectors (paper 004, eq. 1) and a
   point ``p_i`` falls into ``segment(p_i) = atan(y_i / x_i) / Δα`` (eq. 2, with the quadrant-aware
   ``atan2`` and an offset of π so that sectors are numbered 0..N-1 from the rear). Each sector is cut
   into ``n_bins`` range bins of equal width between ``r_min`` and ``r_max``.
2. Prototypes. In each (sector, bin) the lowest point is kept: a 2D point ``(r, z)``, ``r`` its horizontal
   range.
3. Prior. A plane is fitted (least squares, trimmed) to the prototypes within ``prior_range`` that lie
   within ``prior_tolerance`` of ``z = -sensor_height``: the expected ground where a sector has no line yet
   (it absorbs a tilted sensor or a sloping road; KITTI's ground is 0.2-0.3 m off the nominal 1.73 m a few
   metres out in places).
4. Incremental lines. Walking outwards through a sector's prototypes, a line ``z = k r + b`` is fitted by
   least squares (running sums, O(1) per point). A prototype joins the current line when the refitted
   line's RMS vertical error is at most ``max_fit_error`` and its slope ``|k|`` at most ``max_slope``;
   when it lies more than ``long_threshold`` beyond the line's last point it must moreover be within
   ``max_long_height`` of the line's extrapolation (a far point barely moves the RMS error but can tilt
   the line). A prototype more than ``max_start_height`` above the line is an obstacle and is skipped;
   any other misfit closes the line and starts a new one. A line may only start within
   ``max_start_height`` of the expected ground: the previous line of the sector, or the prior plane.
5. Classification. Each point is compared with the line of its range bin in its own sector and the
   ``neighbour_sectors`` sectors on either side (bins without a line borrow the nearest line of the sector
   up to ``max_extrapolation`` metres away; with none, the prior plane is used). It is
   ground when its vertical distance to the closest of those lines is at most ``max_dist_to_line``.

``ground_ransac`` fits one plane by seeded RANSAC on a random subset (optionally constrained to tilt at
most ``max_tilt_deg`` from level and, with ``sensor_height``, to pass within ``height_tolerance`` of the
expected ground under the sensor), refines it by least squares on its inliers, and labels every point
within ``distance_threshold`` of it as ground.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.perception.base import Stage, positive, register_stage
from lidarnav.perception.projection import fast_atan2
from lidarnav.pointcloud import PointCloud

KEEP_CHOICES = ("all", "ground", "obstacle")


def _count(stage: str, name: str, value, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or int(value) < minimum:
        raise ConfigError(f"{stage}: {name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _keep(stage: str, value) -> str:
    if value not in KEEP_CHOICES:
        raise ConfigError(f"{stage}: keep must be one of {KEEP_CHOICES}, got {value!r}")
    return str(value)


def _finite(stage: str, name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{stage}: {name} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ConfigError(f"{stage}: {name} must be finite, got {value!r}")
    return v


def _labelled(cloud: PointCloud, ground: np.ndarray, keep: str) -> PointCloud:
    """The cloud with the ``ground`` field added (a new cloud; the input is untouched), filtered by ``keep``."""
    out = PointCloud(cloud.xyz, {**cloud.fields, "ground": ground}, cloud.frame, cloud.stamp)
    if keep == "ground":
        return out[ground]
    if keep == "obstacle":
        return out[~ground]
    return out


# ---------------------------------------------------------------------------------------------------------
# line fit kernels
# ---------------------------------------------------------------------------------------------------------
@nb.njit(cache=True)
def _line_from_sums(n, sr, sz, srr, srz):
    """Least-squares z = k r + b from running sums; a vertical spread of ranges gives a flat line."""
    den = n * srr - sr * sr
    if den <= 1e-12 * max(1.0, n * srr):
        return 0.0, sz / n
    k = (n * srz - sr * sz) / den
    return k, (sz - k * sr) / n


@nb.njit(cache=True)
def _rms(n, sr, sz, srr, srz, szz, k, b):
    sse = szz - 2.0 * k * srz - 2.0 * b * sz + k * k * srr + 2.0 * k * b * sr + n * b * b
    return math.sqrt(max(sse, 0.0) / n)


@nb.njit(cache=True)
def _fit_sector(pr, pz, m, k0, b0, max_slope, max_err, max_start, long_thr, max_long, lk, lb, l0, l1):
    """Incremental line fitting over one sector's prototypes (r ascending); returns the number of lines.
    ``z = k0 r + b0`` is the expected ground before the sector's first line."""
    nl = 0
    pk, pb = k0, b0  # the expected ground: the sector's previous line, else the prior
    n = 0
    sr = sz = srr = srz = szz = 0.0
    r_first = r_last = z_last = 0.0
    for j in range(m):
        r = pr[j]
        z = pz[j]
        if n == 0:
            if abs(z - (pk * r + pb)) <= max_start:
                n, sr, sz, srr, srz, szz = 1, r, z, r * r, r * z, z * z
                r_first, r_last, z_last = r, r, z
            continue
        if n == 1:
            dr = r - r_last
            dz = z - z_last
            ok = dr > 1e-9 and abs(dz) <= max_slope * dr and not (dr > long_thr and abs(dz) > max_long)
            if ok:
                n, sr, sz, srr, srz, szz = 2, sr + r, sz + z, srr + r * r, srz + r * z, szz + z * z
                r_last, z_last = r, z
            else:
                # two points that do not make a line: keep the one nearer the expected ground
                e_new = abs(z - (pk * r + pb))
                if e_new <= max_start and e_new < abs(z_last - (pk * r_last + pb)):
                    n, sr, sz, srr, srz, szz = 1, r, z, r * r, r * z, z * z
                    r_first, r_last, z_last = r, r, z
            continue
        k, b = _line_from_sums(n, sr, sz, srr, srz)
        d = z - (k * r + b)
        n2 = n + 1
        sr2, sz2, srr2, srz2, szz2 = sr + r, sz + z, srr + r * r, srz + r * z, szz + z * z
        k2, b2 = _line_from_sums(n2, sr2, sz2, srr2, srz2)
        ok = abs(k2) <= max_slope and _rms(n2, sr2, sz2, srr2, srz2, szz2, k2, b2) <= max_err
        if ok and r - r_last > long_thr and abs(d) > max_long:
            ok = False
        if ok:
            n, sr, sz, srr, srz, szz = n2, sr2, sz2, srr2, srz2, szz2
            r_last, z_last = r, z
            continue
        if d > max_start:  # well above the line: an obstacle, the line goes on
            continue
        # the terrain changes: close this line and start the next one
        lk[nl], lb[nl], l0[nl], l1[nl] = k, b, r_first, r_last
        nl += 1
        pk, pb = k, b
        dr = r - r_last
        dz = z - z_last
        if dr > 1e-9 and abs(dz) <= max_slope * dr and not (dr > long_thr and abs(dz) > max_long):
            n = 2
            sr, sz = r_last + r, z_last + z
            srr, srz, szz = r_last * r_last + r * r, r_last * z_last + r * z, z_last * z_last + z * z
            r_first, r_last, z_last = r_last, r, z
        elif abs(z - (pk * r + pb)) <= max_start:
            n, sr, sz, srr, srz, szz = 1, r, z, r * r, r * z, z * z
            r_first, r_last, z_last = r, r, z
        else:
            n = 0
    if n >= 2:
        k, b = _line_from_sums(n, sr, sz, srr, srz)
        lk[nl], lb[nl], l0[nl], l1[nl] = k, b, r_first, r_last
        nl += 1
    elif n == 1:  # a lone prototype: a short line through it with the previous slope
        lk[nl], lb[nl], l0[nl], l1[nl] = pk, z_last - pk * r_last, r_last, r_last
        nl += 1
    return nl


@nb.njit(cache=True)
def _det3(a00, a01, a02, a10, a11, a12, a20, a21, a22):
    return a00 * (a11 * a22 - a12 * a21) - a01 * (a10 * a22 - a12 * a20) + a02 * (a10 * a21 - a11 * a20)


@nb.njit(cache=True)
def _prior_plane(xyz, low, rr, n_sectors, n_bins, prior_range, h0, tol, max_slope):
    """The expected ground z = c + a x + b y: a plane fitted to the bins' lowest points within ``prior_range``
    that lie within ``tol`` of z = -h0, trimmed twice (tol/2, tol/4). Falls back to the flat z = -h0."""
    a, b, c = 0.0, 0.0, -h0
    if prior_range <= 0.0:
        return a, b, c
    for it in range(3):
        thr = tol / (2.0**it)
        n = sx = sy = sxx = sxy = syy = sz = sxz = syz = 0.0
        for s in range(n_sectors):
            for k in range(n_bins):
                i = low[s, k]
                if i < 0:
                    continue
                if rr[i] > prior_range:
                    break
                x = float(xyz[i, 0])
                y = float(xyz[i, 1])
                z = float(xyz[i, 2])
                if abs(z - (c + a * x + b * y)) > thr:
                    continue
                n += 1.0
                sx += x
                sy += y
                sxx += x * x
                sxy += x * y
                syy += y * y
                sz += z
                sxz += x * z
                syz += y * z
        if n < 10:
            break
        # normal equations [[n, sx, sy], [sx, sxx, sxy], [sy, sxy, syy]] (c, a, b) = (sz, sxz, syz), Cramer's rule
        det = _det3(n, sx, sy, sx, sxx, sxy, sy, sxy, syy)
        if not abs(det) > 1e-9 * n * max(sxx * syy, 1e-300):
            break
        c2 = _det3(sz, sx, sy, sxz, sxx, sxy, syz, sxy, syy) / det
        a2 = _det3(n, sz, sy, sx, sxz, sxy, sy, syz, syy) / det
        b2 = _det3(n, sx, sz, sx, sxx, sxz, sy, sxy, syz) / det
        if math.sqrt(a2 * a2 + b2 * b2) > max_slope:
            break
        a, b, c = a2, b2, c2
    return a, b, c


@nb.njit(cache=True)
def _linefit_kernel(
    xyz,
    n_sectors,
    n_bins,
    r_min,
    r_max,
    h0,
    max_slope,
    max_err,
    max_start,
    long_thr,
    max_long,
    max_dist,
    max_extrap,
    n_neigh,
    prior_range,
    prior_tol,
    ground,
    plane,
    sec,
    rr,
    low,
    lowz,
    tk,
    tb,
    tok,
):
    """Linefit segmentation of ``xyz`` into ``ground``; ``plane`` receives the prior plane. The other arrays are
    work space: sec, rr (N,), low (S, B) int64 filled with -1, lowz (S, B) filled with inf, tk, tb, tok (S, B)."""
    n = xyz.shape[0]
    dalpha = 2.0 * math.pi / n_sectors  # paper 004, eq. 1: N = 2π / Δα
    bw = (r_max - r_min) / n_bins
    for i in range(n):
        x = float(xyz[i, 0])
        y = float(xyz[i, 1])
        z = float(xyz[i, 2])
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            sec[i] = -1
            continue
        r = math.sqrt(x * x + y * y)
        s = int((fast_atan2(y, x) + math.pi) / dalpha)  # eq. 2: segment(p_i) = atan(y_i / x_i) / Δα
        if s >= n_sectors:
            s = n_sectors - 1
        sec[i] = s
        rr[i] = r
        if r_min <= r < r_max:
            b = min(int((r - r_min) / bw), n_bins - 1)
            if z < lowz[s, b]:
                lowz[s, b] = z
                low[s, b] = i
    pa, pb, pc = _prior_plane(xyz, low, rr, n_sectors, n_bins, prior_range, h0, prior_tol, max_slope)
    plane[0], plane[1], plane[2] = pa, pb, pc
    # per sector: lines, then a per-bin table of the line to compare with
    pr = np.empty(n_bins)
    pz = np.empty(n_bins)
    lk = np.empty(n_bins + 1)
    lb = np.empty(n_bins + 1)
    l0 = np.empty(n_bins + 1)
    l1 = np.empty(n_bins + 1)
    own = np.empty(n_bins, np.int64)
    left = np.empty(n_bins, np.int64)
    right = np.empty(n_bins, np.int64)
    n_lines = 0
    for s in range(n_sectors):
        m = 0
        for b in range(n_bins):
            i = low[s, b]
            if i >= 0:
                pr[m] = rr[i]
                pz[m] = lowz[s, b]
                m += 1
        th = -math.pi + (s + 0.5) * dalpha
        k0 = pa * math.cos(th) + pb * math.sin(th)
        nl = _fit_sector(pr, pz, m, k0, pc, max_slope, max_err, max_start, long_thr, max_long, lk, lb, l0, l1)
        n_lines += nl
        own[:] = -1
        for li in range(nl):
            b0 = min(max(int((l0[li] - r_min) / bw), 0), n_bins - 1)
            b1 = min(max(int((l1[li] - r_min) / bw), 0), n_bins - 1)
            for b in range(b0, b1 + 1):
                own[b] = li
        last = -1
        for b in range(n_bins):
            if own[b] >= 0:
                last = b
            left[b] = last
        last = -1
        for b in range(n_bins - 1, -1, -1):
            if own[b] >= 0:
                last = b
            right[b] = last
        for b in range(n_bins):
            src = -1
            if own[b] >= 0:
                src = b
            else:
                dl = (b - left[b]) * bw if left[b] >= 0 else np.inf
                dr = (right[b] - b) * bw if right[b] >= 0 else np.inf
                if dl <= dr and dl <= max_extrap:
                    src = left[b]
                elif dr < dl and dr <= max_extrap:
                    src = right[b]
            if src >= 0:
                li = own[src]
                tk[s, b] = lk[li]
                tb[s, b] = lb[li]
                tok[s, b] = True
    n_ground = 0
    for i in range(n):
        s = sec[i]
        if s < 0:
            ground[i] = False
            continue
        r = rr[i]
        z = float(xyz[i, 2])
        b = min(max(int((r - r_min) / bw), 0), n_bins - 1)
        best = np.inf
        for ds in range(-n_neigh, n_neigh + 1):
            ss = s + ds
            if ss < 0:
                ss += n_sectors
            elif ss >= n_sectors:
                ss -= n_sectors
            if tok[ss, b]:
                d = abs(z - (tk[ss, b] * r + tb[ss, b]))
                if d < best:
                    best = d
        if best == np.inf:  # no line near: the prior plane
            best = abs(z - (pc + pa * float(xyz[i, 0]) + pb * float(xyz[i, 1])))
        g = best <= max_dist
        ground[i] = g
        n_ground += g
    return n_ground, n_lines


@register_stage("ground_linefit")
class GroundLineFit(Stage):
    """Linefit ground segmentation by angular sectors and incremental line fitting (paper 004, §3.2).

    Parameters (metres unless noted):
      sensor_height: height of the sensor above the ground (KITTI HDL-64E: 1.73; lidarnav's VLP-16: 0.6).
      n_sectors: number of angular sectors N = 2π / Δα (360: 1° sectors).
      n_bins, r_min, r_max: range bins per sector, equal width over [r_min, r_max).
      max_slope: largest |dz/dr| of a ground line (0.15 ≈ 8.5°).
      max_fit_error: largest RMS vertical residual of a line's prototypes.
      max_start_height: how far from the expected ground a new line may start; prototypes that far above
        the current line are skipped as obstacles.
      long_threshold, max_long_height: a prototype more than ``long_threshold`` beyond the line's last
        point joins only within ``max_long_height`` of the line's extrapolation.
      max_dist_to_line: a point is ground within this vertical distance of its line.
      max_extrapolation: bins without a line use the nearest line of the sector up to this far away.
      neighbour_sectors: sectors on either side whose lines are also tried (0: own sector only).
      prior_range, prior_tolerance: before the lines, a plane is fitted (least squares, trimmed) to the
        bins' lowest points within ``prior_range`` of the sensor that lie within ``prior_tolerance`` of
        z = -sensor_height; it is the expected ground of each sector's first line and the fallback where
        no line is near (absorbs a tilted sensor or a sloping road). 0: the flat z = -sensor_height.
      keep: "all" (label only), "ground" or "obstacle".
    """

    def __init__(
        self,
        sensor_height: float = 0.6,
        n_sectors: int = 360,
        n_bins: int = 120,
        r_min: float = 0.3,
        r_max: float = 80.0,
        max_slope: float = 0.15,
        max_fit_error: float = 0.05,
        max_start_height: float = 0.2,
        long_threshold: float = 2.0,
        max_long_height: float = 0.15,
        max_dist_to_line: float = 0.2,
        max_extrapolation: float = 5.0,
        neighbour_sectors: int = 1,
        prior_range: float = 15.0,
        prior_tolerance: float = 0.5,
        keep: str = "all",
    ) -> None:
        super().__init__()
        name = "ground_linefit"
        self.sensor_height = _finite(name, "sensor_height", sensor_height)
        self.n_sectors = _count(name, "n_sectors", n_sectors)
        self.n_bins = _count(name, "n_bins", n_bins)
        self.r_min = positive(name, "r_min", r_min, allow_zero=True)
        self.r_max = positive(name, "r_max", r_max)
        if self.r_max <= self.r_min:
            raise ConfigError(f"{name}: r_max must be > r_min, got r_min={r_min!r}, r_max={r_max!r}")
        self.max_slope = positive(name, "max_slope", max_slope, allow_zero=True)
        self.max_fit_error = positive(name, "max_fit_error", max_fit_error, allow_zero=True)
        self.max_start_height = positive(name, "max_start_height", max_start_height, allow_zero=True)
        self.long_threshold = positive(name, "long_threshold", long_threshold)
        self.max_long_height = positive(name, "max_long_height", max_long_height, allow_zero=True)
        self.max_dist_to_line = positive(name, "max_dist_to_line", max_dist_to_line, allow_zero=True)
        self.max_extrapolation = positive(name, "max_extrapolation", max_extrapolation, allow_zero=True)
        self.neighbour_sectors = _count(name, "neighbour_sectors", neighbour_sectors, minimum=0)
        if 2 * self.neighbour_sectors + 1 > self.n_sectors:
            raise ConfigError(f"{name}: neighbour_sectors={neighbour_sectors} spans more than n_sectors")
        self.prior_range = positive(name, "prior_range", prior_range, allow_zero=True)
        self.prior_tolerance = positive(name, "prior_tolerance", prior_tolerance)
        self.keep = _keep(name, keep)

    def segment(self, xyz: np.ndarray) -> tuple[np.ndarray, int, np.ndarray]:
        """Ground mask of (N, 3) points, the number of lines fitted and the prior plane (a, b, c):
        z = a x + b y + c."""
        n, shape = xyz.shape[0], (self.n_sectors, self.n_bins)
        ground = np.empty(n, np.bool_)
        plane = np.zeros(3)
        work = (
            np.empty(n, np.int32),
            np.empty(n),
            np.full(shape, -1, np.int64),
            np.full(shape, np.inf),
            np.zeros(shape),
            np.zeros(shape),
            np.zeros(shape, np.bool_),
        )
        _, n_lines = _linefit_kernel(
            xyz,
            self.n_sectors,
            self.n_bins,
            self.r_min,
            self.r_max,
            self.sensor_height,
            self.max_slope,
            self.max_fit_error,
            self.max_start_height,
            self.long_threshold,
            self.max_long_height,
            self.max_dist_to_line,
            self.max_extrapolation,
            self.neighbour_sectors,
            self.prior_range,
            self.prior_tolerance,
            ground,
            plane,
            *work,
        )
        return ground, int(n_lines), plane

    def __call__(self, cloud: PointCloud) -> PointCloud:
        if len(cloud) == 0:
            self.last_info = {"ground": 0, "obstacle": 0, "lines": 0}
            return _labelled(cloud, np.zeros(0, np.bool_), self.keep)
        return super().__call__(cloud)

    def apply(self, cloud: PointCloud) -> PointCloud:
        ground, n_lines, plane = self.segment(cloud.xyz)
        n_ground = int(np.count_nonzero(ground))
        self.last_info = {
            "ground": n_ground,
            "obstacle": len(cloud) - n_ground,
            "lines": n_lines,
            "prior_plane": [round(float(v), 5) for v in plane],
        }
        return _labelled(cloud, ground, self.keep)


# ---------------------------------------------------------------------------------------------------------
# RANSAC plane
# ---------------------------------------------------------------------------------------------------------
@nb.njit(cache=True)
def _ransac_kernel(pts, triples, thr, min_nz, h0, h_tol, use_h):
    """Best plane (nx, ny, nz, d) with n·p + d = 0, nz >= 0, over the candidate triples; returns (plane, count)."""
    best = np.zeros(4)
    best_count = -1
    m = pts.shape[0]
    for t in range(triples.shape[0]):
        a = triples[t, 0]
        b = triples[t, 1]
        c = triples[t, 2]
        ux = pts[b, 0] - pts[a, 0]
        uy = pts[b, 1] - pts[a, 1]
        uz = pts[b, 2] - pts[a, 2]
        vx = pts[c, 0] - pts[a, 0]
        vy = pts[c, 1] - pts[a, 1]
        vz = pts[c, 2] - pts[a, 2]
        nx = uy * vz - uz * vy
        ny = uz * vx - ux * vz
        nz = ux * vy - uy * vx
        norm = math.sqrt(nx * nx + ny * ny + nz * nz)
        if norm < 1e-9:
            continue
        nx /= norm
        ny /= norm
        nz /= norm
        if nz < 0:
            nx, ny, nz = -nx, -ny, -nz
        if nz < min_nz:
            continue
        d = -(nx * pts[a, 0] + ny * pts[a, 1] + nz * pts[a, 2])
        if use_h and abs(-d / nz + h0) > h_tol:  # plane height under the sensor vs. the expected ground
            continue
        count = 0
        for i in range(m):
            if abs(nx * pts[i, 0] + ny * pts[i, 1] + nz * pts[i, 2] + d) <= thr:
                count += 1
        if count > best_count:
            best_count = count
            best[0], best[1], best[2], best[3] = nx, ny, nz, d
    return best, best_count


@nb.njit(cache=True)
def _plane_classify(xyz, plane, thr, ground, sums):
    """Label points within ``thr`` of the plane; accumulate first and second moments of the inliers."""
    nx, ny, nz, d = plane[0], plane[1], plane[2], plane[3]
    for k in range(10):
        sums[k] = 0.0
    cnt = 0
    for i in range(xyz.shape[0]):
        x = float(xyz[i, 0])
        y = float(xyz[i, 1])
        z = float(xyz[i, 2])
        dist = nx * x + ny * y + nz * z + d
        g = abs(dist) <= thr  # NaN compares False
        ground[i] = g
        if g:
            cnt += 1
            sums[0] += x
            sums[1] += y
            sums[2] += z
            sums[3] += x * x
            sums[4] += x * y
            sums[5] += x * z
            sums[6] += y * y
            sums[7] += y * z
            sums[8] += z * z
    sums[9] = cnt
    return cnt


def _plane_from_moments(sums: np.ndarray) -> np.ndarray | None:
    n = sums[9]
    if n < 3:
        return None
    mean = sums[:3] / n
    sxx, sxy, sxz, syy, syz, szz = sums[3:9] / n
    cov = np.array([[sxx, sxy, sxz], [sxy, syy, syz], [sxz, syz, szz]]) - np.outer(mean, mean)
    w, v = np.linalg.eigh(cov)
    normal = v[:, 0]
    if normal[2] < 0:
        normal = -normal
    return np.array([normal[0], normal[1], normal[2], -float(normal @ mean)])


@register_stage("ground_ransac")
class GroundRansac(Stage):
    """Ground as the dominant (near-level) plane found by seeded RANSAC.

    Parameters:
      distance_threshold: inlier / ground distance to the plane (m).
      max_iterations: number of random 3-point hypotheses.
      seed: the random generator's seed (same seed, same cloud: same plane).
      sample_size: hypotheses are scored on a random subset of this many candidate points.
      max_tilt_deg: the plane's normal may tilt at most this far from +z (None: any orientation).
      sensor_height: when given, the plane must pass within ``height_tolerance`` of z = -sensor_height
        under the sensor, and only points below ``-sensor_height + height_tolerance`` are candidates
        (so a ceiling or a table top cannot win).
      refine_iterations: least-squares refits of the plane on its inliers.
      keep: "all" (label only), "ground" or "obstacle".
    """

    def __init__(
        self,
        distance_threshold: float = 0.15,
        max_iterations: int = 100,
        seed: int = 0,
        sample_size: int = 4000,
        max_tilt_deg: float | None = 15.0,
        sensor_height: float | None = None,
        height_tolerance: float = 0.5,
        refine_iterations: int = 2,
        keep: str = "all",
    ) -> None:
        super().__init__()
        name = "ground_ransac"
        self.distance_threshold = positive(name, "distance_threshold", distance_threshold)
        self.max_iterations = _count(name, "max_iterations", max_iterations)
        self.seed = _count(name, "seed", seed, minimum=0)
        self.sample_size = _count(name, "sample_size", sample_size, minimum=3)
        if max_tilt_deg is not None:
            max_tilt_deg = positive(name, "max_tilt_deg", max_tilt_deg)
            if max_tilt_deg > 90:
                raise ConfigError(f"{name}: max_tilt_deg must be <= 90, got {max_tilt_deg!r}")
        self.max_tilt_deg = max_tilt_deg
        self.sensor_height = None if sensor_height is None else _finite(name, "sensor_height", sensor_height)
        self.height_tolerance = positive(name, "height_tolerance", height_tolerance)
        self.refine_iterations = _count(name, "refine_iterations", refine_iterations, minimum=0)
        self.keep = _keep(name, keep)
        self._plane: np.ndarray | None = None

    @property
    def plane(self) -> np.ndarray | None:
        """The plane (nx, ny, nz, d) of the last run, None when none was found."""
        return self._plane

    def fit(self, xyz: np.ndarray) -> tuple[np.ndarray | None, np.ndarray]:
        """The plane (nx, ny, nz, d), n·p + d = 0 with nz >= 0 (None when none was found), and the ground mask."""
        rng = np.random.default_rng(self.seed)
        ground = np.zeros(xyz.shape[0], np.bool_)
        finite = np.isfinite(xyz).all(axis=1)
        if self.sensor_height is not None:
            finite &= xyz[:, 2] <= -self.sensor_height + self.height_tolerance
        cand = np.flatnonzero(finite)
        if cand.size < 3:
            return None, ground
        if cand.size > self.sample_size:
            cand = rng.choice(cand, self.sample_size, replace=False)
        pts = np.ascontiguousarray(xyz[cand], dtype=np.float64)
        m = pts.shape[0]
        triples = rng.integers(0, m, size=(self.max_iterations, 3))
        min_nz = -1.0 if self.max_tilt_deg is None else math.cos(math.radians(self.max_tilt_deg))
        h0 = 0.0 if self.sensor_height is None else self.sensor_height
        plane, count = _ransac_kernel(
            pts, triples, self.distance_threshold, min_nz, h0, self.height_tolerance, self.sensor_height is not None
        )
        if count < 3:
            return None, ground
        sums = np.zeros(10)
        _plane_classify(xyz, plane, self.distance_threshold, ground, sums)
        for _ in range(self.refine_iterations):
            refined = _plane_from_moments(sums)
            if refined is None or refined[2] < min_nz:
                break
            plane = refined
            _plane_classify(xyz, plane, self.distance_threshold, ground, sums)
        return plane, ground

    def __call__(self, cloud: PointCloud) -> PointCloud:
        if len(cloud) == 0:
            self.last_info = {"ground": 0, "obstacle": 0}
            self._plane = None
            return _labelled(cloud, np.zeros(0, np.bool_), self.keep)
        return super().__call__(cloud)

    def apply(self, cloud: PointCloud) -> PointCloud:
        plane, ground = self.fit(cloud.xyz)
        self._plane = plane
        n_ground = int(np.count_nonzero(ground))
        self.last_info = {"ground": n_ground, "obstacle": len(cloud) - n_ground}
        if plane is not None:
            self.last_info["plane"] = [round(float(v), 6) for v in plane]
        return _labelled(cloud, ground, self.keep)
