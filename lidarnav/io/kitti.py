"""KITTI odometry: calibration (``calib.txt``), ground-truth poses (``poses/XX.txt``), time stamps and frames.

Frames. KITTI's ground truth is the pose of the left grey camera ``cam0`` of frame ``i`` in the ``cam0`` frame
of frame 0, one row-major 3×4 ``[R | t]`` per line. ``Tr`` in ``calib.txt`` maps Velodyne points into ``cam0``
(``p_cam = Tr · p_velo``). LiDAR poses in the Velodyne frame of frame 0 are therefore::

    T_velo_i = Tr⁻¹ · T_cam_i · Tr

and relative motions between two frames are the same whichever of the two conventions one uses
(``T_velo_i⁻¹ T_velo_j = Tr⁻¹ T_cam_i⁻¹ T_cam_j Tr``).

Rings. The HDL-64E ``.bin`` files store each laser's revolution one after the other, so a new ring starts where
the azimuth wraps around; :func:`kitti_ring_index` recovers a per-point ring index from that order (row 0 the
lowest laser), which :func:`lidarnav.perception.features.ring_features` needs for curvature along the rings.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lidarnav.errors import LogFileError
from lidarnav.io.pointcloud_io import read_kitti_bin
from lidarnav.pointcloud import PointCloud

_FRAME_RE = re.compile(r"^(\d+)\.bin$")


def _read_lines(path) -> list[str]:
    path = Path(path)
    try:
        return path.read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        raise LogFileError(path, 0, "file not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise LogFileError(path, 0, f"cannot read: {e}") from None


def _floats(path, lineno: int, tokens: list[str], what: str) -> np.ndarray:
    try:
        v = np.array([float(t) for t in tokens], dtype=np.float64)
    except ValueError:
        raise LogFileError(path, lineno, f"{what}: expected numbers, got {' '.join(tokens)[:80]!r}") from None
    if not np.all(np.isfinite(v)):
        raise LogFileError(path, lineno, f"{what}: non-finite value")
    return v


def to_homogeneous(m34: np.ndarray) -> np.ndarray:
    """A 4×4 homogeneous matrix from a 3×4 ``[R | t]`` (or 12 row-major numbers)."""
    m = np.asarray(m34, dtype=np.float64).reshape(3, 4)
    out = np.eye(4)
    out[:3, :4] = m
    return out


def read_calib(path) -> dict[str, np.ndarray]:
    """``calib.txt`` as ``{key: 4×4 matrix}`` (``P0``…``P3``, ``Tr``; each 3×4 line padded with ``[0 0 0 1]``).

    Raises :class:`LogFileError` (file, line) for a line that is not ``KEY: 12 numbers`` and when ``Tr`` is missing.
    """
    out: dict[str, np.ndarray] = {}
    for i, line in enumerate(_read_lines(path), start=1):
        s = line.strip()
        if not s:
            continue
        key, sep, rest = s.partition(":")
        if not sep or not key or " " in key:
            raise LogFileError(path, i, f"expected 'KEY: v1 ... v12', got {s[:80]!r}")
        if key == "calib_time":
            continue
        vals = _floats(path, i, rest.split(), key)
        if vals.size != 12:
            raise LogFileError(path, i, f"{key}: expected 12 numbers (3x4 matrix), got {vals.size}")
        out[key] = to_homogeneous(vals)
    if "Tr" not in out:
        raise LogFileError(path, 0, "no 'Tr:' line (velodyne -> cam0 transform)")
    return out


def read_poses(path) -> np.ndarray:
    """Ground-truth poses ``(N, 4, 4)`` (camera frame) from a KITTI poses file, 12 numbers a line."""
    rows = []
    for i, line in enumerate(_read_lines(path), start=1):
        tok = line.split()
        if not tok:
            continue
        vals = _floats(path, i, tok, "pose")
        if vals.size != 12:
            raise LogFileError(path, i, f"pose: expected 12 numbers (row-major 3x4 [R|t]), got {vals.size}")
        rows.append(vals)
    if not rows:
        raise LogFileError(path, 0, "no poses")
    m = np.stack(rows).reshape(-1, 3, 4)
    out = np.tile(np.eye(4), (m.shape[0], 1, 1))
    out[:, :3, :4] = m
    return out


def read_times(path) -> np.ndarray:
    """Frame time stamps (s) from ``times.txt``, one a line."""
    vals = []
    for i, line in enumerate(_read_lines(path), start=1):
        s = line.strip()
        if s:
            vals.append(_floats(path, i, [s], "time")[0])
    return np.asarray(vals, dtype=np.float64)


def camera_to_velodyne(poses_cam: np.ndarray, Tr: np.ndarray) -> np.ndarray:
    """``Tr⁻¹ · T_cam · Tr`` for each pose: camera ground truth as Velodyne poses in the first Velodyne frame."""
    Tr = np.asarray(Tr, dtype=np.float64)
    if Tr.shape == (3, 4):
        Tr = to_homogeneous(Tr)
    return np.linalg.inv(Tr) @ np.asarray(poses_cam, dtype=np.float64) @ Tr


def kitti_ring_index(xyz: np.ndarray, n_rings: int = 64, min_ring_points: int = 100) -> np.ndarray:
    """Per-point laser (ring) index of a KITTI HDL-64E sweep in file order, 0 = lowest laser.

    The file holds the lasers one revolution after the other, top laser first; within a revolution the azimuth
    increases, so a ring boundary is a drop of the azimuth by more than π between consecutive points. Points
    jittering across ±π make spurious drops: a drop less than ``min_ring_points`` points after the previous
    boundary is ignored. Rings beyond ``n_rings - 1`` are clipped.
    """
    p = np.asarray(xyz, dtype=np.float64)
    n = p.shape[0]
    out = np.zeros(n, np.int16)
    if n == 0:
        return out
    az = np.arctan2(p[:, 1], p[:, 0])
    drops = np.flatnonzero(np.diff(az) < -np.pi) + 1
    last = -min_ring_points
    starts = []
    for d in drops.tolist():
        if d - last >= min_ring_points:
            starts.append(d)
            last = d
    from_top = np.zeros(n, np.int64)
    if starts:
        marks = np.zeros(n, np.int64)
        marks[np.asarray(starts)] = 1
        from_top = np.cumsum(marks)
    from_top = np.minimum(from_top, n_rings - 1)
    out[:] = n_rings - 1 - from_top
    return out


@dataclass(frozen=True)
class KittiSequence:
    """A KITTI odometry sequence folder: ``velodyne/*.bin``, ``calib.txt``, ``poses*.txt``, ``times.txt``.

    Looks for ``poses_XX.txt`` / ``XX.txt`` / ``poses.txt`` in the folder and ``../poses/XX.txt`` (the official
    layout). ``frames`` are the frame numbers of the ``.bin`` files present, ascending.
    """

    root: Path
    frames: tuple[int, ...]
    Tr: np.ndarray
    poses_cam: np.ndarray | None
    times: np.ndarray | None

    @classmethod
    def open(cls, root, sequence: str = "00") -> KittiSequence:
        root = Path(root)
        vdir = root / "velodyne"
        if not vdir.is_dir():
            raise LogFileError(vdir, 0, "no velodyne/ folder of .bin scans")
        frames = sorted(int(m.group(1)) for f in vdir.iterdir() if (m := _FRAME_RE.match(f.name)))
        if not frames:
            raise LogFileError(vdir, 0, "no NNNNNN.bin scans")
        calib = read_calib(root / "calib.txt")
        poses = None
        for cand in (root / f"poses_{sequence}.txt", root / f"{sequence}.txt", root / "poses.txt",
                     root.parent / "poses" / f"{sequence}.txt"):
            if cand.is_file():
                poses = read_poses(cand)
                break
        times = read_times(root / "times.txt") if (root / "times.txt").is_file() else None
        if poses is not None and poses.shape[0] <= frames[-1]:
            raise LogFileError(root, 0, f"poses file has {poses.shape[0]} poses but frame {frames[-1]} is present")
        return cls(root, tuple(frames), calib["Tr"], poses, times)

    def scan_path(self, frame: int) -> Path:
        return self.root / "velodyne" / f"{frame:06d}.bin"

    def cloud(self, frame: int, rings: bool = True) -> PointCloud:
        """The sweep of ``frame`` in the Velodyne frame (``intensity`` field, plus ``ring`` when asked)."""
        c = read_kitti_bin(self.scan_path(frame))
        if rings:
            c.fields["ring"] = kitti_ring_index(c.xyz)
        return c

    def gt_velodyne(self, frames=None) -> np.ndarray:
        """Ground-truth Velodyne poses ``(n, 4, 4)`` of ``frames`` (default: all present), in velo frame 0."""
        if self.poses_cam is None:
            raise LogFileError(self.root, 0, "no ground-truth poses file")
        idx = list(self.frames if frames is None else frames)
        return camera_to_velodyne(self.poses_cam[idx], self.Tr)
