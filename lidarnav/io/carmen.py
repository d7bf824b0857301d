"""CARMEN ``.clf`` laser logs (plain or ``.bz2``) into a :class:`~lidarnav.io.laserlog.LaserLog`.

Messages read (space separated; every line ends with ``ipc_timestamp ipc_hostname logger_timestamp``):

- ``FLASER n r_1..r_n x y theta odom_x odom_y odom_theta`` - ``n`` beams over 180 deg, the first at -90 deg;
  ``x y theta`` is the laser pose, ``odom_*`` the robot's wheel odometry, so the laser offset in the base frame is
  ``odom^-1 (+) laser``. The beam spacing is ``laser_front_laser_resolution`` when a PARAM line gives it, otherwise
  ``pi / (n - 1)`` for an odd ``n`` (181, 361 beams) and ``pi / n`` for an even one (180 beams at 1 deg, 360 at 0.5).
- ``ROBOTLASER1 type start_angle fov ang_res max_range accuracy remission_mode n r_1..r_n n_rem rem_1..
  laser_x laser_y laser_theta robot_x robot_y robot_theta tv rv ...`` - bearings ``start_angle + i * ang_res``.
- ``ODOM x y theta tv rv accel`` - kept in ``log.meta["odom"]`` as ``(K, 4)`` rows ``t x y theta``.
- ``PARAM name value``: ``robot_front_laser_max`` sets the range limit, ``laser_front_laser_resolution`` (deg) the
  FLASER beam spacing.

The scan timestamp is the ``ipc_timestamp`` (3rd field from the end): the ground-truth ``.relations`` files use it.
Scans keep the file order, which is the order of recording: intel's ipc timestamps jump backwards 631 times
(by up to 0.9 s) while its odometry is continuous in file order, so sorting by time would scramble the trajectory.
Comments (``#``), blank lines and unknown tags are skipped; a known message that does not parse raises
:class:`~lidarnav.errors.LogFileError` with the file and line number.
"""

from __future__ import annotations

import bz2
import gzip
import math
import zlib
from pathlib import Path

import numpy as np

from lidarnav.errors import LogFileError
from lidarnav.io.laserlog import LaserLog, ScanRecord

DEFAULT_RANGE_MAX = 80.0
MAX_LINE_CHARS = 1 << 24  # 100 000 beams (the most a message may declare) of "nnn.nnnnnnnnnn " fit easily


def _open_text(path: Path):
    name = path.name.lower()
    if name.endswith(".bz2"):
        return bz2.open(path, "rt", encoding="ascii", errors="replace")
    if name.endswith(".gz"):
        return gzip.open(path, "rt", encoding="ascii", errors="replace")
    return open(path, encoding="ascii", errors="replace")  # noqa: SIM115 - closed by the caller's with


def _offset(laser: np.ndarray, robot: np.ndarray) -> np.ndarray:
    """Laser pose in the robot frame: robot^-1 (+) laser."""
    c, s = math.cos(robot[2]), math.sin(robot[2])
    dx, dy = laser[0] - robot[0], laser[1] - robot[1]
    th = (laser[2] - robot[2] + math.pi) % (2 * math.pi) - math.pi
    return np.array([c * dx + s * dy, -s * dx + c * dy, th])


class _Parser:
    def __init__(self, path: Path) -> None:
        self.path = path
        self.range_max = DEFAULT_RANGE_MAX
        self.resolution: float | None = None  # rad, FLASER beam spacing from PARAM
        self.angle_cache: dict[tuple, np.ndarray] = {}
        self.scans: list[ScanRecord] = []
        self.odom: list[tuple[float, float, float, float]] = []
        self.tags: dict[str, int] = {}

    def fail(self, lineno: int, msg: str) -> None:
        raise LogFileError(self.path, lineno, msg)

    def floats(self, tok: list[str], lineno: int, what: str) -> np.ndarray:
        try:
            return np.array(tok, dtype=np.float64)
        except ValueError:
            bad = next((t for t in tok if not _is_float(t)), "?")
            self.fail(lineno, f"{what}: {bad!r} is not a number")
        raise AssertionError  # unreachable

    def count(self, tok: list[str], i: int, lineno: int, what: str) -> int:
        if i >= len(tok):
            self.fail(lineno, f"{what}: line ends before the beam count (field {i + 1})")
        try:
            n = int(tok[i])
        except ValueError:
            self.fail(lineno, f"{what}: beam count {tok[i]!r} is not an integer")
        if n < 0 or n > 100_000:
            self.fail(lineno, f"{what}: beam count {n} out of range")
        return n

    def param(self, tok: list[str], lineno: int) -> None:
        if len(tok) < 3:
            self.fail(lineno, "PARAM: expected 'PARAM name value ...'")
        name, value = tok[1], tok[2]
        try:
            if name == "robot_front_laser_max":
                self.range_max = float(value)
            elif name == "laser_front_laser_resolution":
                self.resolution = math.radians(float(value))
        except ValueError:
            self.fail(lineno, f"PARAM {name}: value {value!r} is not a number")

    def flaser(self, tok: list[str], lineno: int) -> None:
        tag = tok[0]
        n = self.count(tok, 1, lineno, tag)
        need = 2 + n + 6 + 3
        if len(tok) < need:
            self.fail(lineno, f"{tag}: {n} beams need at least {need} fields (ranges, 6 pose values, 3 trailing), "
                      f"got {len(tok)}")
        ranges = self.floats(tok[2 : 2 + n], lineno, f"{tag} range")
        vals = self.floats(tok[2 + n : 2 + n + 6], lineno, f"{tag} pose")
        t = self.floats([tok[-3]], lineno, f"{tag} ipc_timestamp")[0]
        if not (np.isfinite(vals).all() and math.isfinite(t)):
            self.fail(lineno, f"{tag}: pose or timestamp is not finite")
        if self.resolution is not None:
            res = self.resolution
        else:  # (a single beam or none: any spacing will do)
            res = math.pi / (n - 1) if n % 2 == 1 and n > 1 else math.pi / max(n, 1)
        key = ("F", n, res)
        ang = self.angle_cache.get(key)
        if ang is None:
            ang = -math.pi / 2 + res * np.arange(n)
            ang.setflags(write=False)
            self.angle_cache[key] = ang
        laser, odom = vals[:3], vals[3:6]
        self.scans.append(ScanRecord(t=float(t), ranges=ranges, angles=ang, odom=odom.copy(),
                                     range_max=self.range_max, laser_offset=_offset(laser, odom)))

    def robotlaser(self, tok: list[str], lineno: int) -> None:
        tag = tok[0]
        if len(tok) < 9:
            self.fail(lineno, f"{tag}: too few fields ({len(tok)})")
        head = self.floats(tok[1:7], lineno, f"{tag} header")
        start, _fov, res, rmax = head[1], head[2], head[3], head[4]
        n = self.count(tok, 8, lineno, tag)
        i = 9 + n
        ranges = self.floats(tok[9:i], lineno, f"{tag} range")
        nrem = self.count(tok, i, lineno, f"{tag} remission")
        i += 1 + nrem
        need = i + 6 + 5 + 3
        if len(tok) < need:
            self.fail(lineno, f"{tag}: expected at least {need} fields after {n} ranges and {nrem} remissions, "
                      f"got {len(tok)}")
        vals = self.floats(tok[i : i + 6], lineno, f"{tag} pose")
        t = self.floats([tok[-3]], lineno, f"{tag} ipc_timestamp")[0]
        if not (np.isfinite(vals).all() and math.isfinite(t) and math.isfinite(start) and math.isfinite(res)):
            self.fail(lineno, f"{tag}: pose, angles or timestamp not finite")
        key = ("R", n, float(start), float(res))
        ang = self.angle_cache.get(key)
        if ang is None:
            ang = start + res * np.arange(n)
            ang.setflags(write=False)
            self.angle_cache[key] = ang
        laser, robot = vals[:3], vals[3:6]
        rm = float(rmax) if math.isfinite(rmax) and rmax > 0 else self.range_max
        self.scans.append(ScanRecord(t=float(t), ranges=ranges, angles=ang, odom=robot.copy(), range_max=rm,
                                     laser_offset=_offset(laser, robot)))

    def odom_line(self, tok: list[str], lineno: int) -> None:
        if len(tok) < 10:
            self.fail(lineno, f"ODOM: expected 'ODOM x y theta tv rv accel ipc_ts host logger_ts', got {len(tok)} "
                      "fields")
        v = self.floats(tok[1:4] + [tok[-3]], lineno, "ODOM")
        self.odom.append((v[3], v[0], v[1], v[2]))


def _is_float(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def read_carmen(path, max_scans: int | None = None) -> LaserLog:
    """Read a CARMEN log (``.clf``, ``.clf.bz2``, ``.clf.gz``); scans in file order (see the module doc)."""
    path = Path(path)
    if not path.is_file():
        raise LogFileError(path, 0, "file not found")
    p = _Parser(path)
    handlers = {"FLASER": p.flaser, "RLASER": None, "ROBOTLASER1": p.robotlaser, "ODOM": p.odom_line,
                "PARAM": p.param}
    lineno = 0
    try:
        with _open_text(path) as f:
            while True:
                line = f.readline(MAX_LINE_CHARS + 1)
                if not line:
                    break
                lineno += 1
                if len(line) > MAX_LINE_CHARS:
                    raise LogFileError(path, lineno, f"line longer than {MAX_LINE_CHARS} characters")
                if line[0] == "#":
                    continue
                tok = line.split()
                if not tok:
                    continue
                h = handlers.get(tok[0])
                p.tags[tok[0]] = p.tags.get(tok[0], 0) + 1
                if h is None:
                    continue
                h(tok, lineno)
                if max_scans is not None and len(p.scans) >= max_scans:
                    break
    except (OSError, EOFError, zlib.error) as e:  # bz2 and gzip raise these for corrupt or truncated streams
        raise LogFileError(path, lineno, f"cannot read the file ({e}); truncated or not a CARMEN log?") from e
    if not p.scans:
        raise LogFileError(path, 0, "no FLASER or ROBOTLASER1 messages (not a CARMEN laser log?)")
    meta = {"format": "carmen", "tags": p.tags, "range_max": p.range_max}
    meta["odom"] = np.array(p.odom, dtype=float).reshape(-1, 4)
    return LaserLog(scans=p.scans, source=str(path), meta=meta)
