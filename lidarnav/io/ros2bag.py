"""ROS 2 bags: write a run as MCAP (or sqlite3) with standard messages, and read ROS 2 bags back.

Writing (``rosbags.rosbag2.Writer``, metadata version 8, CDR, the Humble message definitions):

- :class:`BagWriter` ``(path, storage="mcap" | "sqlite3")``; ``write(topic, msg, t)`` adds the topic on first use.
  ``path`` ending in ``.mcap`` / ``.db3`` gives that single file (what Foxglove and ``ros2 bag play`` open);
  any other path gives a rosbag2 directory (``metadata.yaml`` + the storage file). The file appears only when the
  bag is closed complete (written beside it, then renamed); an existing path is not overwritten.
- :class:`RunRecorder` turns a run's steps (time, scan, 3D sweep, camera image, IMU, wheel odometry, pose estimate,
  true pose, command, costmap, path) into messages on fixed topics (:data:`TOPICS`) and the TF tree
  ``map -> odom -> base_link -> laser | lidar3d | camera_link -> camera_optical | imu_link``.

Reading (``rosbags.rosbag2.Reader``: a rosbag2 directory, a bare ``.mcap`` or ``.db3``):

- :func:`messages` yields (topic, msgtype, t, message) for chosen topics;
- :func:`read_ros2bag` gives a :class:`~lidarnav.io.laserlog.LaserLog` (LaserScan + Odometry + /tf_static laser
  offset), the same object :func:`lidarnav.io.rosbag.read_rosbag` gives for ROS1 bags, so ``lidarnav slam run`` /
  ``eval`` take either (:func:`lidarnav.io.laserlog.read_laser_log` dispatches on the suffix / directory);
- :func:`read_ros2_clouds` gives the PointCloud2 messages as :class:`~lidarnav.pointcloud.PointCloud` for the 3D
  perception pipeline and 3D SLAM.
"""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from lidarnav.errors import LogFileError
from lidarnav.io import ros2_msgs as M

STORAGES = ("mcap", "sqlite3")
SUFFIX = {"mcap": ".mcap", "sqlite3": ".db3"}

TOPICS = {
    "scan": ("/scan", M.LASERSCAN),
    "cloud": ("/points", M.POINTCLOUD2),
    "image": ("/camera/image_raw", M.IMAGE),
    "camera_info": ("/camera/camera_info", M.CAMERA_INFO),
    "imu": ("/imu", M.IMU_T),
    "odom": ("/odom", M.ODOMETRY),
    "ground_truth": ("/ground_truth/odom", M.ODOMETRY),
    "map": ("/map", M.OCCUPANCY_GRID),
    "plan": ("/plan", M.PATH),
    "cmd_vel": ("/cmd_vel", M.TWIST),
    "tf": ("/tf", M.TF),
    "tf_static": ("/tf_static", M.TF),
}
LATCHED = ("/tf_static", "/map")  # transient-local durability, as a latched publisher offers


def _qos(latched: bool):
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    inf = QosTime(2147483647, 4294967295)
    return [Qos(QosHistory.KEEP_LAST, 1 if latched else 10, QosReliability.RELIABLE,
                QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE, inf, inf,
                QosLiveliness.AUTOMATIC, inf, False)]


class BagWriter:
    """A ROS 2 bag being written; use as a context manager (an exception aborts it: no partial file is left)."""

    def __init__(self, path, storage: str | None = None) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer

        self.path = Path(path)
        name = self.path.name.lower()
        if storage is None:
            storage = "sqlite3" if name.endswith(".db3") else "mcap"
        if storage not in STORAGES:
            raise ValueError(f"storage must be one of {STORAGES}, got {storage!r}")
        self.storage = storage
        self.single_file = name.endswith((".mcap", ".db3"))
        if self.single_file and not name.endswith(SUFFIX[storage]):
            raise ValueError(f"{self.path}: a {storage} bag file ends in {SUFFIX[storage]}")
        if self.path.exists():
            raise FileExistsError(f"{self.path} exists already, not overwriting")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = self.path.parent / f".{self.path.name}.part"
        if self._tmp.exists():
            shutil.rmtree(self._tmp)
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        self._w = Writer(self._tmp, version=8, storage_plugin=plugin)
        self._conns: dict[str, object] = {}
        self.counts: dict[str, int] = {}
        self.types: dict[str, str] = {}
        self._open = False

    def open(self) -> BagWriter:
        self._w.open()
        self._open = True
        return self

    def __enter__(self) -> BagWriter:
        return self.open()

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    def write(self, topic: str, msg, t: float) -> None:
        """Write a type-store message at bag time ``t`` (s)."""
        c = self._conns.get(topic)
        if c is None:
            c = self._w.add_connection(topic, msg.__msgtype__, typestore=M.typestore(),
                                       offered_qos_profiles=_qos(topic in LATCHED))
            self._conns[topic] = c
            self.counts[topic] = 0
            self.types[topic] = msg.__msgtype__
        self._w.write(c, M.time_ns(max(t, 0.0)), M.serialize(msg))
        self.counts[topic] += 1

    @property
    def messages(self) -> int:
        return sum(self.counts.values())

    def close(self) -> Path:
        if not self._open:
            return self.path
        self._w.close()
        self._open = False
        if self.single_file:
            f = self._tmp / f"{self._tmp.name}{SUFFIX[self.storage]}"
            f.replace(self.path)
            shutil.rmtree(self._tmp)
        else:
            f = self._tmp / f"{self._tmp.name}{SUFFIX[self.storage]}"
            f.rename(self._tmp / f"{self.path.name}{SUFFIX[self.storage]}")
            meta = self._tmp / "metadata.yaml"
            meta.write_text(meta.read_text().replace(self._tmp.name, self.path.name))
            self._tmp.replace(self.path)
        return self.path

    def abort(self) -> None:
        if self._open:
            self._w.abort()
            self._open = False
        shutil.rmtree(self._tmp, ignore_errors=True)


class RunRecorder:
    """Messages of a run on :data:`TOPICS`. Feed it with :meth:`step` (any subset of the readings per call);
    ``mounts`` (frame -> Mount) gives the static transforms, written once before the first step.

    Frames: the scan in ``laser``, the sweep in ``lidar3d``, the image in ``camera_optical``, the IMU in ``imu_link``;
    ``/odom`` is the wheel odometry (odom -> base_link), ``/ground_truth/odom`` the simulator's true pose in ``map``;
    ``/tf`` carries map -> odom (the localisation estimate against the odometry) and odom -> base_link."""

    def __init__(self, writer: BagWriter, mounts: dict | None = None, camera_k: np.ndarray | None = None) -> None:
        self.w = writer
        self.mounts = dict(mounts or {})
        self.camera_k = camera_k
        self._static_done = False
        self._last_odom: np.ndarray | None = None

    def _static(self, t: float) -> None:
        if not self._static_done:
            self.w.write("/tf_static", M.static_tf(t, self.mounts), t)
            self._static_done = True

    def step(self, t: float, *, scan=None, cloud=None, image=None, imu=None, odom=None, pose=None, true_pose=None,
             command=None, costmap=None, path=None) -> None:
        """One instant of the run. ``odom``: an OdometryReading (or (pose, twist)); ``pose``: the localisation's
        (x, y, yaw) in ``map``; ``true_pose``: (x, y, yaw[, v, omega]); ``command``: a Command issued at ``t``;
        ``costmap``: a Costmap / OccupancyGrid; ``path``: (K, 2|3) in ``map``."""
        self._static(t)
        if odom is not None:
            op, tw = (odom.pose, odom.twist) if hasattr(odom, "pose") else odom
            self._last_odom = np.asarray(op, float)
            self.w.write("/odom", M.odometry_to_msg(t, op, tw), t)
        if true_pose is not None:
            tp = [float(v) for v in true_pose]
            tw = tp[3:5] if len(tp) >= 5 else (0.0, 0.0)
            self.w.write("/ground_truth/odom", M.odometry_to_msg(t, tp[:3], tw, frame=M.MAP, child="base_link_true"), t)
        if pose is not None or odom is not None:
            po = self._last_odom if self._last_odom is not None else np.asarray(pose, float)
            pm = np.asarray(pose, float) if pose is not None else po
            self.w.write("/tf", M.dynamic_tf(t, pm, po), t)
        if scan is not None:
            self.w.write("/scan", M.laserscan_to_msg(scan, M.LASER, max(float(getattr(scan, "t", t)), 0.0)), t)
        if cloud is not None:
            self.w.write("/points", M.cloud_to_msg(cloud, M.LIDAR3D, max(float(getattr(cloud, "stamp", t)), 0.0)), t)
        if image is not None:
            img = np.asarray(image)
            self.w.write("/camera/image_raw", M.image_to_msg(img, M.CAMERA_OPTICAL, t), t)
            if self.camera_k is not None:
                self.w.write("/camera/camera_info", M.camera_info_msg(self.camera_k, img.shape[1], img.shape[0],
                                                                      M.CAMERA_OPTICAL, t), t)
        if imu is not None:
            self.w.write("/imu", M.imu_to_msg(imu, M.IMU), t)
        if command is not None:
            self.w.write("/cmd_vel", M.twist_to_msg(command), t)
        if costmap is not None:
            self.w.write("/map", M.grid_to_msg(costmap, t, M.MAP), t)
        if path is not None and len(path):
            self.w.write("/plan", M.path_to_msg(path, t, M.MAP), t)


def write_laser_log(log, out, storage: str | None = None) -> dict:
    """A :class:`~lidarnav.io.laserlog.LaserLog` (a log replay: CARMEN, ROS1 bag) as a ROS 2 bag: /scan, /odom,
    /tf (odom -> base_link; map -> odom from the recorded pose when the log has one) and /tf_static (the laser
    offset of the first scan). Returns ``{"messages", "topics"}``."""
    from lidarnav.sensors.base import Mount
    from lidarnav.sensors.lidar import LaserScan

    with BagWriter(out, storage) as w:
        off = log.scans[0].laser_offset if len(log) else np.zeros(3)
        rec = RunRecorder(w, {M.LASER: Mount(float(off[0]), float(off[1]), 0.0, float(off[2]))})
        for s in log.scans:
            # float64 bearings: angle_min / angle_increment are then the log's own float32 values again
            scan = LaserScan(np.asarray(s.ranges, np.float32), np.asarray(s.angles, np.float64), s.range_min,
                             s.range_max, s.t)
            pose = s.recorded_pose if s.recorded_pose is not None else None
            rec.step(s.t, scan=scan, odom=(s.odom, (0.0, 0.0)), pose=pose)
        counts = dict(w.counts)
    return {"messages": sum(counts.values()), "topics": counts}


# -- reading ---------------------------------------------------------------------------------------------
def is_ros2_bag(path) -> bool:
    p = Path(path)
    if p.is_dir():
        return (p / "metadata.yaml").is_file()
    return p.name.lower().endswith((".mcap", ".db3"))


def _reader(path: Path):
    from rosbags.rosbag2 import Reader

    if not path.exists():
        raise LogFileError(path, 0, "file not found")
    try:
        r = Reader(path)
        r.open()
    except Exception as e:  # noqa: BLE001 - ReaderError, bad files: say which bag
        raise LogFileError(path, 0, f"cannot open as a ROS 2 bag: {e}") from e
    return r


def topics(path) -> dict[str, str]:
    """topic -> message type of a ROS 2 bag."""
    r = _reader(Path(path))
    try:
        return {c.topic: c.msgtype for c in r.connections}
    finally:
        r.close()


def messages(path, topics: list[str] | None = None) -> Iterator[tuple[str, str, float, object]]:
    """(topic, msgtype, bag time s, message) in bag-time order for ``topics`` (all when None). Types the Humble
    store lacks are registered from the bag's own definitions."""
    path = Path(path)
    r = _reader(path)
    ts = M.typestore()
    try:
        conns = [c for c in r.connections if topics is None or c.topic in topics]
        _register(ts, conns)
        for c, tns, raw in r.messages(connections=conns):
            try:
                msg = ts.deserialize_cdr(raw, c.msgtype)
            except Exception as e:  # noqa: BLE001 - report the message that failed
                raise LogFileError(path, 0, f"cannot decode a {c.msgtype} message on {c.topic} at {tns} ns: {e}") from e
            yield c.topic, c.msgtype, tns / 1_000_000_000, msg
    finally:
        r.close()


def _register(ts, conns) -> None:
    from rosbags.typesys import get_types_from_idl, get_types_from_msg

    add: dict = {}
    for c in conns:
        if c.msgtype in ts.types or not c.msgdef or not c.msgdef.data:
            continue
        try:
            if c.msgdef.format.name == "IDL":
                add.update(get_types_from_idl(c.msgdef.data))
            else:
                add.update(_msgdef_types(c.msgdef.data, c.msgtype, get_types_from_msg))
        except Exception:  # noqa: BLE001 - only a problem if the type is needed
            continue
    if add:
        try:
            ts.register(add)
        except Exception:  # noqa: BLE001
            pass


def _msgdef_types(text: str, msgtype: str, parse) -> dict:
    """Types of a concatenated ros2msg definition (the main type, then ``MSG: pkg/Name`` sections)."""
    sep = "=" * 80 + "\n"
    parts = text.split(sep)
    out = dict(parse(parts[0], msgtype))
    for sec in parts[1:]:
        head, _, body = sec.partition("\n")
        if head.startswith("MSG: "):
            name = head[5:].strip()
            name = name if "/msg/" in name else name.replace("/", "/msg/")
            out.update(parse(body, name))
    return out


def _pick(tops: dict[str, str], want: str, given: str | None, default: str, path: Path, required: bool):
    if given:
        if given not in tops:
            raise LogFileError(path, 0, f"topic {given!r} not in the bag (topics: {sorted(tops)})")
        if tops[given] != want:
            raise LogFileError(path, 0, f"topic {given!r} is {tops[given]}, expected {want}")
        return given
    cands = sorted(t for t, ty in tops.items() if ty == want)
    if not cands:
        if required:
            raise LogFileError(path, 0, f"no {want} topic in the bag (topics: {sorted(tops)})")
        return None
    return default if default in cands else cands[0]


def read_ros2bag(path, scan_topic: str | None = None, odom_topic: str | None = None,
                 max_scans: int | None = None):
    """LaserScan (+ Odometry, /tf_static) of a ROS 2 bag into a :class:`~lidarnav.io.laserlog.LaserLog`, with the
    rules of :func:`lidarnav.io.rosbag.read_rosbag` (header stamps, odometry interpolated to the scan times, the
    laser offset from the static transform base -> scan frame)."""
    from lidarnav.io.laserlog import LaserLog, ScanRecord
    from lidarnav.io.rosbag import interpolate_poses

    path = Path(path)
    tops = topics(path)
    st = _pick(tops, M.LASERSCAN, scan_topic, "/scan", path, True)
    ot = _pick(tops, M.ODOMETRY, odom_topic, "/odom", path, False)
    want = [st] + ([ot] if ot else []) + (["/tf_static"] if tops.get("/tf_static") == M.TF else [])
    scans_raw, odom_rows, static_tf = [], [], {}
    for topic, _, tbag, m in messages(path, want):
        if topic == st:
            stamp = M.from_time(m.header.stamp)
            scans_raw.append((stamp if stamp > 0 or tbag == 0 else tbag, m))
        elif topic == ot:
            o = M.odometry_from_msg(m)
            odom_rows.append((o.t if o.t > 0 or tbag == 0 else tbag, *o.pose))
        else:
            for parent, child, v in M.tf_edges(m):
                static_tf[child] = (parent, v)
    if not scans_raw:
        raise LogFileError(path, 0, f"no messages on {st}")
    scans_raw.sort(key=lambda x: x[0])
    if max_scans is not None:
        scans_raw = scans_raw[:max_scans]
    times = np.array([s[0] for s in scans_raw])
    if odom_rows:
        o = np.array(odom_rows)
        odom = interpolate_poses(o[:, 0], o[:, 1:], times)
    else:
        odom = np.zeros((len(times), 3))
    cache: dict[tuple, np.ndarray] = {}
    scans = []
    for (t, m), od in zip(scans_raw, odom, strict=True):
        r = np.asarray(m.ranges, dtype=np.float64)
        key = (r.shape[0], float(m.angle_min), float(m.angle_increment))
        ang = cache.get(key)
        if ang is None:
            ang = float(m.angle_min) + float(m.angle_increment) * np.arange(r.shape[0])  # as the ROS1 reader
            ang.setflags(write=False)
            cache[key] = ang
        off = _offset(static_tf, m.header.frame_id.lstrip("/"))
        scans.append(ScanRecord(t=float(t), ranges=r, angles=ang, odom=od.copy(), range_max=float(m.range_max),
                                range_min=float(m.range_min), laser_offset=off))
    meta = {"format": "rosbag2", "reader": "rosbags", "scan_topic": st, "odom_topic": ot,
            "has_odometry": bool(odom_rows), "topics": tops}
    return LaserLog(scans=scans, source=str(path), meta=meta)


def _offset(static_tf: dict, frame: str) -> np.ndarray:
    """(x, y, yaw) of ``frame`` in base_link through the static transforms (zero when unknown)."""
    acc = np.zeros(3)
    seen = set()
    while frame in static_tf and frame not in seen and frame not in (M.BASE, "base_footprint"):
        seen.add(frame)
        parent, v = static_tf[frame]
        acc = M.compose(np.array([v[0], v[1], v[3]]), acc)
        frame = parent
    return acc


def read_ros2_clouds(path, topic: str | None = None, max_clouds: int | None = None) -> list:
    """The PointCloud2 messages of ``topic`` (the only / ``/points`` one when None) as
    :class:`~lidarnav.pointcloud.PointCloud` (frame and stamp from the header), in bag order."""
    path = Path(path)
    tops = topics(path)
    ct = _pick(tops, M.POINTCLOUD2, topic, "/points", path, True)
    out = []
    for _, _, _, m in messages(path, [ct]):
        out.append(M.cloud_from_msg(m))
        if max_clouds is not None and len(out) >= max_clouds:
            break
    return out


def tf_tree(path) -> dict[str, str]:
    """child -> parent of every transform on /tf and /tf_static of a bag."""
    tree: dict[str, str] = {}
    tops = topics(path)
    for _, _, _, m in messages(path, [t for t in ("/tf", "/tf_static") if tops.get(t) == M.TF]):
        for parent, child, _ in M.tf_edges(m):
            tree[child] = parent
    return tree


def tf_chain(tree: dict[str, str], frame: str) -> list[str]:
    """``frame`` and its ancestors up to the root."""
    chain = [frame]
    while chain[-1] in tree and len(chain) <= len(tree) + 1:
        chain.append(tree[chain[-1]])
    return chain


__all__ = ["BagWriter", "RunRecorder", "STORAGES", "TOPICS", "is_ros2_bag", "messages", "read_ros2_clouds",
           "read_ros2bag", "tf_chain", "tf_tree", "topics", "write_laser_log"]
