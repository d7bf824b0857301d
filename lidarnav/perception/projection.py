"""Projections of a point cloud: organised range images and planar scans.

``range_image`` bins points by ring (the ``ring`` field, or elevation when there is none) and azimuth into a
``(rings, azimuths)`` float32 image holding the nearest return of each cell (``inf``: empty). The layout is
lidarnav's :class:`~lidarnav.sensors.lidar.Lidar3D` one: row 0 the lowest ring, column 0 at azimuth -π
(behind), azimuth increasing counter-clockwise; column ``j`` is centred on ``-π + j · 2π / n_azimuth``.
``front_range_image`` is paper 002's ``1 × 900 × 16`` input: the front 180° of a VLP-16 sweep, as
``(1, width, rings)`` (channel, azimuth column from the right (-fov/2) to the left, ring).

``scan_from_cloud`` turns a 3D cloud into a planar scan: the minimum horizontal range per angular bin of the
points inside a height band (paper 003: 21 bins over the front 180° as the policy's laser input), returned as
a :class:`~lidarnav.sensors.lidar.LaserScan`. ``bin_ranges`` reduces an existing scan the same way.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.pointcloud import PointCloud
from lidarnav.sensors.lidar import LaserScan

VLP16_FOV = (math.radians(-15.0), math.radians(15.0))


# atan(q) on [0, 1] by an odd polynomial of degree 13 (weighted least-squares fit, max error 2.5e-7 rad)
_A1, _A3, _A5, _A7 = 0.999996112500984, -0.33317371208307517, 0.19807844626255602, -0.13233454624521468
_A9, _A11, _A13 = 0.07962575906106467, -0.033606056359886824, 0.006812408676963311
FAST_ATAN_ERR = 3e-7
"""Bound (rad) on the error of :func:`fast_atan2`."""


FAST = {"nsz", "arcp", "contract", "afn", "reassoc"}
"""numba fastmath flags that keep NaN / inf semantics (the kernels test for them)."""


@nb.njit(cache=True, inline="always", fastmath=FAST)
def fast_atan2(y, x):
    """atan2(y, x) within :data:`FAST_ATAN_ERR` rad (branch-free; several times faster than libm's)."""
    ax = abs(x)
    ay = abs(y)
    q = min(ax, ay) / max(ax, ay, 1e-300)
    s = q * q
    a = q * (_A1 + s * (_A3 + s * (_A5 + s * (_A7 + s * (_A9 + s * (_A11 + s * _A13))))))
    a = 0.5 * math.pi - a if ay > ax else a
    a = math.pi - a if x < 0.0 else a
    return math.copysign(a, y)


@nb.njit(cache=True, inline="always")
def _cell(a, a0, inv_step, tol, y, x):
    """Index of the cell centred on a0 + k·step holding angle ``a`` = fast_atan2(y, x); within ``tol`` of a
    cell boundary the exact atan2 decides, so the result equals floor((atan2(y, x) - a0) / step + 0.5)."""
    f = (a - a0) * inv_step + 0.5
    k = math.floor(f)
    d = f - k
    if d < tol or d > 1.0 - tol:
        k = math.floor((math.atan2(y, x) - a0) * inv_step + 0.5)
    return int(k)


CHUNK = 2048


@nb.njit(cache=True, fastmath=FAST)
def _polar(xs, ys, zs, az, el, rr, m):
    """Azimuth, elevation and range of the first m SoA coordinates (a loop the compiler vectorises)."""
    for i in range(m):
        x = xs[i]
        y = ys[i]
        z = zs[i]
        rh2 = x * x + y * y
        az[i] = fast_atan2(y, x)
        el[i] = fast_atan2(z, math.sqrt(rh2))
        rr[i] = math.sqrt(rh2 + z * z)


@nb.njit(cache=True)
def _project(xyz, ring, use_ring, n_rings, el_lo, el_hi, n_az, az0, step, wrap, img, idx):
    """Nearest return per (ring, column) cell; ``idx`` receives the winning point's index (-1: empty).
    Points go through in chunks: a gather into small SoA buffers, a vectorised polar pass, the scatter."""
    n = xyz.shape[0]
    xs = np.empty(CHUNK)
    ys = np.empty(CHUNK)
    zs = np.empty(CHUNK)
    az = np.empty(CHUNK)
    el = np.empty(CHUNK)
    rr = np.empty(CHUNK)
    el_scale = (n_rings - 1) / (el_hi - el_lo) if n_rings > 1 else 0.0
    el_tol = 4.0 * FAST_ATAN_ERR * el_scale
    inv_step = 1.0 / step
    az_tol = 4.0 * FAST_ATAN_ERR * inv_step
    for c0 in range(0, n, CHUNK):
        m = min(CHUNK, n - c0)
        for j in range(m):
            xs[j] = xyz[c0 + j, 0]
            ys[j] = xyz[c0 + j, 1]
            zs[j] = xyz[c0 + j, 2]
        _polar(xs, ys, zs, az, el, rr, m)
        for j in range(m):
            r = rr[j]
            if not (r > 0.0 and r < np.inf):  # NaN, inf and the origin are skipped
                continue
            i = c0 + j
            if use_ring:
                row = int(ring[i])
            elif n_rings == 1:
                row = 0
            else:
                row = _cell(el[j], el_lo, el_scale, el_tol, zs[j], math.sqrt(xs[j] * xs[j] + ys[j] * ys[j]))
            if row < 0 or row >= n_rings:
                continue
            c = _cell(az[j], az0, inv_step, az_tol, ys[j], xs[j])
            if wrap:  # atan2 is within [-π, π]: at most one turn off
                if c >= n_az:
                    c -= n_az
                elif c < 0:
                    c += n_az
            elif c < 0 or c >= n_az:
                continue
            if r < img[row, c]:
                img[row, c] = r
                idx[row, c] = i


def _rows_setup(cloud: PointCloud, n_rings: int, fov, ring_field: str | None):
    if isinstance(n_rings, bool) or not isinstance(n_rings, int | np.integer) or n_rings < 1:
        raise ConfigError(f"range_image: n_rings must be an integer >= 1, got {n_rings!r}")
    use_ring = ring_field is not None and ring_field in cloud.fields
    ring = np.asarray(cloud.fields[ring_field]) if use_ring else np.zeros(0, np.int64)
    if fov is None:
        if use_ring or n_rings == 16:
            lo, hi = VLP16_FOV
        else:
            lo, hi = _elevation_extent(cloud.xyz)
    else:
        lo, hi = (float(v) for v in fov)
        if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
            raise ConfigError(f"range_image: fov must be (low, high) radians with high > low, got {fov!r}")
    return use_ring, ring, lo, hi


@nb.njit(cache=True)
def _slope_extent(xyz):
    """Smallest and largest z / sqrt(x² + y²) of the finite points (elevation is monotonic in it)."""
    lo = np.inf
    hi = -np.inf
    for i in range(xyz.shape[0]):
        x = float(xyz[i, 0])
        y = float(xyz[i, 1])
        z = float(xyz[i, 2])
        rh = math.sqrt(x * x + y * y)
        if not (rh > 0.0 and rh < np.inf and abs(z) < np.inf):
            continue
        t = z / rh
        lo = min(lo, t)
        hi = max(hi, t)
    return lo, hi


def _elevation_extent(xyz: np.ndarray) -> tuple[float, float]:
    """The cloud's (lowest, highest) elevation, for elevation binning without a given fov."""
    tlo, thi = _slope_extent(xyz)
    if not tlo <= thi:
        return VLP16_FOV
    lo, hi = math.atan(tlo), math.atan(thi)
    return (lo, hi) if hi > lo else (lo - 1e-3, hi + 1e-3)


def range_image(
    cloud: PointCloud,
    n_rings: int = 16,
    n_azimuth: int = 1800,
    fov: tuple[float, float] | None = None,
    azimuth_range: tuple[float, float] | None = None,
    ring_field: str | None = "ring",
    return_index: bool = False,
):
    """Organised ``(n_rings, n_azimuth)`` float32 range image (metres, ``inf``: no return; nearest return kept).

    cloud: points in the sensor frame. Rows come from ``cloud.fields[ring_field]`` when present (row 0 the lowest
      ring), else from elevation binning: ``n_rings`` rows evenly spaced over ``fov`` = (lowest, highest) ring
      elevation in radians (None: VLP-16's ±15° with 16 rings or a ring field, else the cloud's elevation extent;
      KITTI's HDL-64E is about (-24.9°, +2°)).
    n_azimuth: columns; over the full circle column ``j`` is centred on ``-π + j · 2π / n_azimuth``.
    azimuth_range: (start, stop) radians of a partial image: ``n_azimuth`` columns of width
      ``(stop - start) / n_azimuth``, column ``j`` centred on ``start + j · width`` (None: the full circle).
    return_index: also return an int64 image of the index of the point in each cell (-1: empty).
    """
    if isinstance(n_azimuth, bool) or not isinstance(n_azimuth, int | np.integer) or n_azimuth < 1:
        raise ConfigError(f"range_image: n_azimuth must be an integer >= 1, got {n_azimuth!r}")
    use_ring, ring, lo, hi = _rows_setup(cloud, n_rings, fov, ring_field)
    if azimuth_range is None:
        az0, step, wrap = -math.pi, 2.0 * math.pi / n_azimuth, True
    else:
        a0, a1 = (float(v) for v in azimuth_range)
        if not (math.isfinite(a0) and math.isfinite(a1) and 0 < a1 - a0 <= 2.0 * math.pi + 1e-9):
            raise ConfigError(
                f"range_image: azimuth_range must be (start, stop) with 0 < stop - start <= 2π, got {azimuth_range!r}"
            )
        az0, step = a0, (a1 - a0) / n_azimuth
        wrap = a1 - a0 >= 2.0 * math.pi - 1e-9
    img = np.full((n_rings, n_azimuth), np.inf, np.float32)
    idx = np.full((n_rings, n_azimuth), -1, np.int64)
    if len(cloud):
        _project(cloud.xyz, ring, use_ring, n_rings, lo, hi, n_azimuth, az0, step, wrap, img, idx)
        if azimuth_range is not None and not wrap:
            _project_wrapped(cloud.xyz, ring, use_ring, n_rings, lo, hi, n_azimuth, az0, step, img, idx)
    return (img, idx) if return_index else img


def _project_wrapped(xyz, ring, use_ring, n_rings, lo, hi, n_az, az0, step, img, idx):
    """A partial image whose start lies below -π (or stop above π): cover the azimuths shifted by ±2π."""
    stop = az0 + n_az * step
    if az0 - 0.5 * step < -math.pi:
        _project(xyz, ring, use_ring, n_rings, lo, hi, n_az, az0 + 2.0 * math.pi, step, False, img, idx)
    if stop + 0.5 * step > math.pi:
        _project(xyz, ring, use_ring, n_rings, lo, hi, n_az, az0 - 2.0 * math.pi, step, False, img, idx)


def front_range_image(
    cloud: PointCloud,
    width: int = 900,
    fov: float = math.pi,
    n_rings: int = 16,
    elevation_fov: tuple[float, float] | None = None,
    ring_field: str | None = "ring",
    fill: float = np.inf,
) -> np.ndarray:
    """Paper 002's LiDAR input: the front ``fov`` (default 180°) as a ``(1, width, n_rings)`` float32 image.

    Axis 1 runs over azimuth from -fov/2 (right) to +fov/2 (left), column ``i`` centred on
    ``-fov/2 + i · fov / width`` (with the defaults these are exactly columns 450..1349 of the full
    1800-column VLP-16 image); axis 2 is the ring, 0 the lowest. Empty cells hold ``fill``.
    """
    if not (isinstance(fov, int | float) and 0 < fov <= 2 * math.pi):
        raise ConfigError(f"front_range_image: fov must be in (0, 2π], got {fov!r}")
    img = range_image(cloud, n_rings, width, elevation_fov, (-0.5 * fov, 0.5 * fov), ring_field)
    out = np.ascontiguousarray(img.T)[None]
    if fill != np.inf:
        out[np.isinf(out)] = fill
    return out


# ---------------------------------------------------------------------------------------------------------
# planar scans
# ---------------------------------------------------------------------------------------------------------
def _bin_edges(n_bins: int, fov: float, center: float) -> tuple[float, float]:
    if isinstance(n_bins, bool) or not isinstance(n_bins, int | np.integer) or n_bins < 1:
        raise ConfigError(f"n_bins must be an integer >= 1, got {n_bins!r}")
    if not (isinstance(fov, int | float) and 0 < fov <= 2 * math.pi):
        raise ConfigError(f"fov must be in (0, 2π], got {fov!r}")
    return center - 0.5 * fov, fov / n_bins


@nb.njit(cache=True, fastmath=FAST)
def _scan_kernel(xyz, z_lo, z_hi, start, width, n_bins, full, r_min, r_max, out):
    for i in range(xyz.shape[0]):
        x = float(xyz[i, 0])
        y = float(xyz[i, 1])
        z = float(xyz[i, 2])
        if not (z >= z_lo and z <= z_hi):
            continue
        r = math.sqrt(x * x + y * y)
        if not (r >= r_min and r <= r_max):
            continue
        a = fast_atan2(y, x) - start
        if full:
            a %= 2.0 * math.pi
        b = int(math.floor(a / width))
        if full and b >= n_bins:
            b = n_bins - 1
        if b < 0 or b >= n_bins:
            continue
        if r < out[b]:
            out[b] = r


def bin_centers(n_bins: int = 21, fov: float = math.pi, center: float = 0.0) -> np.ndarray:
    """Angles (rad) of the bin centres; bin ``i`` covers ``[start + i w, start + (i + 1) w)``, start = center - fov/2,
    w = fov / n_bins."""
    start, w = _bin_edges(n_bins, fov, center)
    return start + (np.arange(n_bins) + 0.5) * w


def scan_from_cloud(
    cloud: PointCloud,
    z_band: tuple[float, float] = (-0.1, 0.1),
    n_bins: int = 21,
    fov: float = math.pi,
    max_range: float = 100.0,
    min_range: float = 0.0,
    center: float = 0.0,
) -> LaserScan:
    """A planar scan from a 3D cloud: per angular bin, the smallest horizontal range of the points with
    ``z_band[0] <= z <= z_band[1]`` (sensor frame) and ``min_range <= range <= max_range``.

    Bins are ``fov / n_bins`` wide, half-open, from ``center - fov/2`` counter-clockwise (paper 003: 21 bins over
    the front 180°); ``angles`` of the result are their centres; an empty bin reads ``inf``.
    """
    start, w = _bin_edges(n_bins, fov, center)
    lo, hi = (float(v) for v in z_band)
    if not hi >= lo:
        raise ConfigError(f"scan_from_cloud: z_band must be (low, high) with high >= low, got {z_band!r}")
    if not (max_range > min_range >= 0):
        raise ConfigError(f"scan_from_cloud: need max_range > min_range >= 0, got {max_range!r}, {min_range!r}")
    out = np.full(n_bins, np.inf)
    full = fov >= 2 * math.pi - 1e-9
    if len(cloud):
        _scan_kernel(cloud.xyz, lo, hi, start, w, n_bins, full, float(min_range), float(max_range), out)
    angles = bin_centers(n_bins, fov, center).astype(np.float32)
    return LaserScan(out.astype(np.float32), angles, float(min_range), float(max_range), float(cloud.stamp))


def bin_ranges(
    ranges: np.ndarray, angles: np.ndarray, n_bins: int = 21, fov: float = math.pi, center: float = 0.0
) -> np.ndarray:
    """Reduce a scan to ``n_bins`` minima (the bins of :func:`scan_from_cloud`); ``inf`` for an empty bin."""
    start, w = _bin_edges(n_bins, fov, center)
    r = np.asarray(ranges, dtype=np.float64).ravel()
    a = np.asarray(angles, dtype=np.float64).ravel() - start
    if r.shape != a.shape:
        raise ValueError(f"bin_ranges: ranges {r.shape} and angles {a.shape} differ")
    full = fov >= 2 * math.pi - 1e-9
    if full:
        a = np.mod(a, 2 * math.pi)
    b = np.floor(a / w).astype(np.int64)
    if full:
        b = np.minimum(b, n_bins - 1)
    ok = (b >= 0) & (b < n_bins) & ~np.isnan(r)
    out = np.full(n_bins, np.inf)
    np.minimum.at(out, b[ok], r[ok])
    return out
