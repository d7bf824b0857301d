"""Conversions between lidarnav objects and ROS 2 messages (the ``rosbags`` Humble type store), both ways.

One set of functions serves the bag writer and reader (:mod:`lidarnav.io.ros2bag`) and the ROS 2 node
(:mod:`lidarnav.ros2`): ``*_to_msg`` builds a message object of the type store, ``*_from_msg`` reads any object
with the message's attribute names (a ``rosbags`` message, or an ``rclpy`` one), so the node needs no second copy.
:func:`serialize` / :func:`deserialize` are CDR, the encoding of ROS 2 bags and of the DDS wire.

======================  ==================================  =============================================
lidarnav                ROS 2 message                       notes
======================  ==================================  =============================================
``LaserScan``           ``sensor_msgs/msg/LaserScan``       ranges float32 bit-identical; bearings
                                                            ``angle_min + i * angle_increment`` (float32)
``PointCloud``          ``sensor_msgs/msg/PointCloud2``     x, y, z float32 + every field (any numeric
                                                            dtype, ``(N, k)`` fields as ``count = k``)
RGB / depth array       ``sensor_msgs/msg/Image``           rgb8, mono8, 32FC1, 16UC1
``ImuReading``          ``sensor_msgs/msg/Imu``             no orientation (covariance[0] = -1, REP 145)
pose + twist            ``nav_msgs/msg/Odometry``           planar: (x, y, yaw), (v, omega)
``Costmap`` / grid      ``nav_msgs/msg/OccupancyGrid``      Nav2's cost translation (254 -> 100, 253 -> 99,
                                                            1..252 -> 1..98, 255 unknown -> -1)
path (K, 2 | 3)         ``nav_msgs/msg/Path``               yaw along the path when (K, 2)
``Command``             ``geometry_msgs/msg/Twist``         linear.x, angular.z
poses of frames         ``tf2_msgs/msg/TFMessage``          map -> odom -> base_link -> sensors
======================  ==================================  =============================================

Times are float seconds in lidarnav and ``builtin_interfaces/Time`` (sec, nanosec) in ROS: :func:`to_time` rounds
to the nearest nanosecond, so a time survives the round trip to within 0.5 ns (bit-identical for Unix times).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

# frame names of the TF tree the recorder writes (REP 105 / REP 103)
MAP, ODOM, BASE = "map", "odom", "base_link"
LASER, LIDAR3D, CAMERA, CAMERA_OPTICAL, IMU = "laser", "lidar3d", "camera_link", "camera_optical", "imu_link"

LASERSCAN = "sensor_msgs/msg/LaserScan"
POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
IMAGE = "sensor_msgs/msg/Image"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
IMU_T = "sensor_msgs/msg/Imu"
ODOMETRY = "nav_msgs/msg/Odometry"
OCCUPANCY_GRID = "nav_msgs/msg/OccupancyGrid"
PATH = "nav_msgs/msg/Path"
TWIST = "geometry_msgs/msg/Twist"
TF = "tf2_msgs/msg/TFMessage"

# camera_link (x forward, y left, z up) -> optical frame (z forward, x right, y down): quaternion x, y, z, w
OPTICAL_Q = (-0.5, 0.5, -0.5, 0.5)


@lru_cache(maxsize=1)
def typestore():
    """The ``rosbags`` type store of ROS 2 Humble (message classes, CDR (de)serialisation)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def _t(name: str):
    return typestore().types[name]


def serialize(msg) -> bytes:
    """CDR bytes of a type-store message."""
    return bytes(typestore().serialize_cdr(msg, msg.__msgtype__))


def deserialize(raw: bytes | memoryview, msgtype: str):
    return typestore().deserialize_cdr(raw, msgtype)


# -- basics --------------------------------------------------------------------------------------------
def time_ns(t: float) -> int:
    """``t`` (s) to the nearest nanosecond, exactly (integer arithmetic on the float's ratio)."""
    n, d = float(t).as_integer_ratio()
    return (2 * n * 1_000_000_000 + d) // (2 * d)


def to_time(t: float):
    ns = time_ns(t)
    return _t("builtin_interfaces/msg/Time")(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def from_time(stamp) -> float:
    """The float nearest to the stamp (one correctly rounded division), so a float time whose spacing is coarser than
    1 ns (any time > 2**23 s, e.g. Unix times) comes back bit-identical."""
    return (int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)) / 1_000_000_000


def header(t: float, frame: str):
    return _t("std_msgs/msg/Header")(stamp=to_time(t), frame_id=frame)


def yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation about z."""
    return (0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))


def quat_yaw(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _quat(q):
    return _t("geometry_msgs/msg/Quaternion")(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))


def _vec3(x, y, z):
    return _t("geometry_msgs/msg/Vector3")(x=float(x), y=float(y), z=float(z))


def _pose(x: float, y: float, z: float, yaw: float):
    T = _t
    return T("geometry_msgs/msg/Pose")(
        position=T("geometry_msgs/msg/Point")(x=float(x), y=float(y), z=float(z)), orientation=_quat(yaw_quat(yaw))
    )


# -- LaserScan -----------------------------------------------------------------------------------------
def laserscan_to_msg(scan, frame: str = LASER, t: float | None = None, scan_time: float = 0.0):
    """``sensor_msgs/LaserScan`` of a :class:`~lidarnav.sensors.lidar.LaserScan` (evenly spaced bearings)."""
    ang = np.asarray(scan.angles, dtype=np.float64)
    n = ang.shape[0]
    inc = float((ang[-1] - ang[0]) / (n - 1)) if n > 1 else 0.0
    return _t(LASERSCAN)(
        header=header(scan.t if t is None else t, frame),
        angle_min=float(ang[0]) if n else 0.0,
        angle_max=float(ang[-1]) if n else 0.0,
        angle_increment=inc,
        time_increment=0.0,
        scan_time=float(scan_time),
        range_min=float(scan.range_min),
        range_max=float(scan.range_max),
        ranges=np.ascontiguousarray(scan.ranges, dtype=np.float32),
        intensities=np.zeros(0, np.float32),
    )


def scan_angles(msg) -> np.ndarray:
    """(n,) float32 bearings of a LaserScan message, computed in float64 from its float32 fields."""
    n = len(msg.ranges)
    a0, inc = np.float64(np.float32(msg.angle_min)), np.float64(np.float32(msg.angle_increment))
    return (a0 + inc * np.arange(n)).astype(np.float32)


def laserscan_from_msg(msg):
    from lidarnav.sensors.lidar import LaserScan

    return LaserScan(
        ranges=np.asarray(msg.ranges, dtype=np.float32).copy(),
        angles=scan_angles(msg),
        range_min=float(np.float32(msg.range_min)),
        range_max=float(np.float32(msg.range_max)),
        t=from_time(msg.header.stamp),
    )


# -- PointCloud2 ---------------------------------------------------------------------------------------
_PF = {np.dtype(np.int8): 1, np.dtype(np.uint8): 2, np.dtype(np.int16): 3, np.dtype(np.uint16): 4,
       np.dtype(np.int32): 5, np.dtype(np.uint32): 6, np.dtype(np.float32): 7, np.dtype(np.float64): 8}
_PF_INV = {v: k for k, v in _PF.items()}


def cloud_to_msg(cloud, frame: str = LIDAR3D, t: float | None = None):
    """An unorganised ``sensor_msgs/PointCloud2`` (height 1) of a :class:`~lidarnav.pointcloud.PointCloud`:
    x, y, z then every field in order, packed without padding, little-endian."""
    n = len(cloud)
    names, formats, counts = ["x", "y", "z"], ["<f4", "<f4", "<f4"], [1, 1, 1]
    cols = [cloud.xyz[:, 0], cloud.xyz[:, 1], cloud.xyz[:, 2]]
    for k, v in cloud.fields.items():
        v = np.asarray(v)
        dt = np.dtype(v.dtype).newbyteorder("=")
        if dt == np.dtype(bool):
            v, dt = v.astype(np.uint8), np.dtype(np.uint8)
        if dt not in _PF:
            v, dt = v.astype(np.float64), np.dtype(np.float64)
        c = 1 if v.ndim == 1 else int(np.prod(v.shape[1:]))
        names.append(k)
        formats.append((dt.newbyteorder("<"), (c,)) if c > 1 else dt.newbyteorder("<"))
        counts.append(c)
        cols.append(v.reshape(n, c) if c > 1 else v)
    rec = np.empty(n, dtype=np.dtype({"names": names, "formats": formats}))
    for name, col in zip(names, cols, strict=True):
        rec[name] = col
    PF = _t("sensor_msgs/msg/PointField")
    fields = []
    for name, c in zip(names, counts, strict=True):
        base = rec.dtype.fields[name][0]
        base = base.base if base.subdtype else base
        fields.append(PF(name=name, offset=int(rec.dtype.fields[name][1]),
                         datatype=_PF[np.dtype(base).newbyteorder("=")], count=c))
    step = rec.dtype.itemsize
    return _t(POINTCLOUD2)(
        header=header(cloud.stamp if t is None else t, frame),
        height=1,
        width=n,
        fields=fields,
        is_bigendian=False,
        point_step=step,
        row_step=step * n,
        data=np.frombuffer(rec.tobytes(), dtype=np.uint8),
        is_dense=bool(np.isfinite(cloud.xyz).all()),
    )


def cloud_from_msg(msg):
    """:class:`~lidarnav.pointcloud.PointCloud` of a PointCloud2 (any field layout, either byte order; organised
    clouds are read row by row). ``frame`` and ``stamp`` come from the header."""
    from lidarnav.pointcloud import PointCloud

    order = ">" if msg.is_bigendian else "<"
    names, formats, offsets = [], [], []
    for f in msg.fields:
        base = _PF_INV[int(f.datatype)].newbyteorder(order)
        names.append(f.name)
        formats.append((base, (int(f.count),)) if int(f.count) > 1 else base)
        offsets.append(int(f.offset))
    dt = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": int(msg.point_step)})
    n = int(msg.width) * int(msg.height)
    raw = np.asarray(msg.data, dtype=np.uint8)
    if int(msg.height) > 1 and int(msg.row_step) != int(msg.point_step) * int(msg.width):
        rows = raw.reshape(int(msg.height), int(msg.row_step))[:, : int(msg.point_step) * int(msg.width)]
        raw = np.ascontiguousarray(rows).reshape(-1)
    rec = np.frombuffer(raw.tobytes(), dtype=dt, count=n)
    missing = {"x", "y", "z"} - set(names)
    if missing:
        raise ValueError(f"PointCloud2 without the fields {sorted(missing)}")
    xyz = np.stack([rec["x"], rec["y"], rec["z"]], axis=1).astype(np.float32)
    fields = {}
    for name in names:
        if name in ("x", "y", "z"):
            continue
        v = rec[name]
        fields[name] = np.ascontiguousarray(v).astype(v.dtype.newbyteorder("="))
    return PointCloud(xyz, fields, frame=msg.header.frame_id, stamp=from_time(msg.header.stamp))


# -- Image / CameraInfo --------------------------------------------------------------------------------
_ENC = {"rgb8": (np.uint8, 3), "bgr8": (np.uint8, 3), "mono8": (np.uint8, 1), "32FC1": (np.float32, 1),
        "16UC1": (np.uint16, 1), "rgba8": (np.uint8, 4)}


def image_to_msg(img: np.ndarray, frame: str = CAMERA_OPTICAL, t: float = 0.0, encoding: str | None = None):
    """``sensor_msgs/Image``: (H, W, 3) uint8 -> rgb8, (H, W) uint8 -> mono8, float32 -> 32FC1 (metres),
    uint16 -> 16UC1."""
    a = np.ascontiguousarray(img)
    if encoding is None:
        if a.dtype == np.uint8:
            encoding = "rgb8" if a.ndim == 3 and a.shape[2] == 3 else "rgba8" if a.ndim == 3 else "mono8"
        elif a.dtype == np.float32:
            encoding = "32FC1"
        elif a.dtype == np.uint16:
            encoding = "16UC1"
        else:
            raise ValueError(f"no image encoding for dtype {a.dtype} and shape {a.shape}")
    dt, ch = _ENC[encoding]
    a = np.ascontiguousarray(a.astype(np.dtype(dt).newbyteorder("<"), copy=False))
    h, w = a.shape[:2]
    return _t(IMAGE)(
        header=header(t, frame), height=h, width=w, encoding=encoding, is_bigendian=0,
        step=w * ch * np.dtype(dt).itemsize, data=np.frombuffer(a.tobytes(), dtype=np.uint8),
    )


def image_from_msg(msg) -> np.ndarray:
    if msg.encoding not in _ENC:
        raise ValueError(f"unsupported image encoding {msg.encoding!r}")
    dt, ch = _ENC[msg.encoding]
    dt = np.dtype(dt).newbyteorder(">" if msg.is_bigendian else "<")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    raw = np.asarray(msg.data, dtype=np.uint8).reshape(h, step)[:, : w * ch * dt.itemsize]
    a = np.ascontiguousarray(raw).view(dt).reshape((h, w, ch) if ch > 1 else (h, w))
    return a.astype(dt.newbyteorder("="))


def camera_info_msg(K: np.ndarray, width: int, height: int, frame: str = CAMERA_OPTICAL, t: float = 0.0):
    """``sensor_msgs/CameraInfo`` of a pinhole camera without distortion."""
    K = np.asarray(K, dtype=np.float64).reshape(3, 3)
    P = np.zeros((3, 4))
    P[:, :3] = K
    return _t(CAMERA_INFO)(
        header=header(t, frame), height=int(height), width=int(width), distortion_model="plumb_bob",
        d=np.zeros(5), k=K.reshape(-1).copy(), r=np.eye(3).reshape(-1), p=P.reshape(-1), binning_x=0, binning_y=0,
        roi=_t("sensor_msgs/msg/RegionOfInterest")(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False),
    )


# -- Imu -----------------------------------------------------------------------------------------------
def imu_to_msg(reading, frame: str = IMU, gyro_std: float = 0.005, accel_std: float = 0.05):
    """``sensor_msgs/Imu`` of an :class:`~lidarnav.sensors.proprio.ImuReading` (no orientation estimate)."""
    g, a = np.asarray(reading.gyro, float), np.asarray(reading.accel, float)
    oc = np.zeros(9)
    oc[0] = -1.0
    return _t(IMU_T)(
        header=header(reading.t, frame),
        orientation=_quat((0.0, 0.0, 0.0, 1.0)),
        orientation_covariance=oc,
        angular_velocity=_vec3(*g),
        angular_velocity_covariance=np.diag(np.full(3, gyro_std**2)).reshape(-1),
        linear_acceleration=_vec3(*a),
        linear_acceleration_covariance=np.diag(np.full(3, accel_std**2)).reshape(-1),
    )


def imu_from_msg(msg):
    from lidarnav.sensors.proprio import ImuReading

    w, a = msg.angular_velocity, msg.linear_acceleration
    return ImuReading(np.array([w.x, w.y, w.z], float), np.array([a.x, a.y, a.z], float), from_time(msg.header.stamp))


# -- Odometry ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Odom:
    """A planar odometry message: ``pose`` (x, y, yaw) of ``child`` in ``frame``, ``twist`` (v, omega) in ``child``."""

    t: float
    pose: np.ndarray
    twist: np.ndarray
    frame: str = ODOM
    child: str = BASE


def odometry_to_msg(t: float, pose, twist=(0.0, 0.0), frame: str = ODOM, child: str = BASE,
                    pose_std: float = 0.0, twist_std: float = 0.0):
    T = _t
    x, y, yaw = (float(v) for v in pose)
    v, w = (float(u) for u in twist)
    pc = np.diag([pose_std**2, pose_std**2, 0.0, 0.0, 0.0, pose_std**2]).reshape(-1)
    tc = np.diag([twist_std**2, 0.0, 0.0, 0.0, 0.0, twist_std**2]).reshape(-1)
    return T(ODOMETRY)(
        header=header(t, frame),
        child_frame_id=child,
        pose=T("geometry_msgs/msg/PoseWithCovariance")(pose=_pose(x, y, 0.0, yaw), covariance=pc),
        twist=T("geometry_msgs/msg/TwistWithCovariance")(
            twist=T(TWIST)(linear=_vec3(v, 0, 0), angular=_vec3(0, 0, w)), covariance=tc
        ),
    )


def odometry_from_msg(msg) -> Odom:
    p = msg.pose.pose
    tw = msg.twist.twist
    return Odom(
        from_time(msg.header.stamp),
        np.array([p.position.x, p.position.y, quat_yaw(p.orientation)]),
        np.array([tw.linear.x, tw.angular.z]),
        msg.header.frame_id,
        msg.child_frame_id,
    )


# -- OccupancyGrid -------------------------------------------------------------------------------------
def nav2_cost_table() -> np.ndarray:
    """(256,) int8: Nav2's costmap_2d_publisher translation of a cost to an occupancy value."""
    tab = np.zeros(256, np.int8)
    i = np.arange(1, 253)
    tab[1:253] = 1 + (97 * (i - 1)) // 251
    tab[253], tab[254], tab[255] = 99, 100, -1
    return tab


@dataclass(frozen=True)
class Grid:
    """An occupancy grid message read back: ``data`` (H, W) int8 (-1 unknown, 0 free .. 100 occupied), row 0 at
    the smallest y, ``origin`` the world (x, y, yaw) of the outer corner of cell (0, 0)."""

    t: float
    data: np.ndarray
    resolution: float
    origin: tuple[float, float, float]
    frame: str = MAP

    def occupancy(self, threshold: int = 65):
        """The occupied cells (value >= threshold) as a :class:`~lidarnav.world.grid.OccupancyGrid`."""
        from lidarnav.world.grid import OccupancyGrid

        return OccupancyGrid(self.data >= threshold, self.resolution, (self.origin[0], self.origin[1]))


def grid_to_msg(grid, t: float = 0.0, frame: str = MAP):
    """``nav_msgs/OccupancyGrid`` of a :class:`~lidarnav.planning.costmap.Costmap` (Nav2 cost translation), a
    :class:`~lidarnav.world.grid.OccupancyGrid` (100 occupied / 0 free) or a :class:`Grid` (values as they are)."""
    if isinstance(grid, Grid):
        data = np.asarray(grid.data, np.int8)
    elif hasattr(grid, "cost"):
        data = nav2_cost_table()[np.asarray(grid.cost, np.uint8)]
    else:
        data = np.where(np.asarray(grid.data, bool), np.int8(100), np.int8(0)).astype(np.int8)
    h, w = data.shape
    org = tuple(grid.origin) + (0.0,) * (3 - len(tuple(grid.origin)))
    T = _t
    info = T("nav_msgs/msg/MapMetaData")(
        map_load_time=to_time(t), resolution=float(grid.resolution), width=w, height=h,
        origin=_pose(org[0], org[1], 0.0, org[2]),
    )
    return T(OCCUPANCY_GRID)(header=header(t, frame), info=info, data=np.ascontiguousarray(data).reshape(-1))


def grid_from_msg(msg) -> Grid:
    i = msg.info
    data = np.asarray(msg.data, np.int8).reshape(int(i.height), int(i.width)).copy()
    o = i.origin
    return Grid(from_time(msg.header.stamp), data, float(np.float32(i.resolution)),
                (float(o.position.x), float(o.position.y), quat_yaw(o.orientation)), msg.header.frame_id)


# -- Path ----------------------------------------------------------------------------------------------
def path_to_msg(path, t: float = 0.0, frame: str = MAP):
    """``nav_msgs/Path`` of (K, 2) points (yaw along the path, the last repeating) or (K, 3) poses."""
    p = np.asarray(path, float).reshape(-1, np.asarray(path).shape[-1] if np.asarray(path).ndim == 2 else 2)
    if p.shape[1] == 2:
        yaw = np.zeros(len(p))
        if len(p) > 1:
            d = np.diff(p, axis=0)
            yaw[:-1] = np.arctan2(d[:, 1], d[:, 0])
            yaw[-1] = yaw[-2]
        p = np.column_stack([p, yaw])
    PS = _t("geometry_msgs/msg/PoseStamped")
    poses = [PS(header=header(t, frame), pose=_pose(x, y, 0.0, th)) for x, y, th in p[:, :3]]
    return _t(PATH)(header=header(t, frame), poses=poses)


def path_from_msg(msg) -> np.ndarray:
    """(K, 3) poses x, y, yaw."""
    rows = [(ps.pose.position.x, ps.pose.position.y, quat_yaw(ps.pose.orientation)) for ps in msg.poses]
    return np.array(rows, float).reshape(-1, 3)


# -- Twist ---------------------------------------------------------------------------------------------
def twist_to_msg(cmd):
    """``geometry_msgs/Twist`` of a :class:`~lidarnav.robot.Command` (or a (v, omega) pair)."""
    v, w = (cmd.v, cmd.omega) if hasattr(cmd, "v") else cmd
    return _t(TWIST)(linear=_vec3(v, 0, 0), angular=_vec3(0, 0, w))


def twist_from_msg(msg):
    from lidarnav.robot import Command

    return Command(float(msg.linear.x), float(msg.angular.z))


# -- TF ------------------------------------------------------------------------------------------------
def transform_msg(t: float, parent: str, child: str, x: float = 0.0, y: float = 0.0, z: float = 0.0,
                  yaw: float = 0.0, quat: tuple | None = None):
    T = _t
    tr = T("geometry_msgs/msg/Transform")(translation=_vec3(x, y, z), rotation=_quat(quat or yaw_quat(yaw)))
    return T("geometry_msgs/msg/TransformStamped")(header=header(t, parent), child_frame_id=child, transform=tr)


def tf_msg(transforms: list):
    return _t(TF)(transforms=list(transforms))


def compose(a, b) -> np.ndarray:
    """Planar a ∘ b of (x, y, yaw) poses."""
    c, s = math.cos(a[2]), math.sin(a[2])
    th = (a[2] + b[2] + math.pi) % (2 * math.pi) - math.pi
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], th])


def inverse(a) -> np.ndarray:
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([-c * a[0] - s * a[1], s * a[0] - c * a[1], -a[2]])


def map_to_odom(pose_map, pose_odom) -> np.ndarray:
    """The map -> odom transform that puts the odometry pose of the base on its map pose (the localisation
    correction): T_map_odom = T_map_base ∘ T_odom_base⁻¹."""
    return compose(pose_map, inverse(pose_odom))


def dynamic_tf(t: float, pose_map, pose_odom) -> object:
    """TFMessage of map -> odom and odom -> base_link at ``t``."""
    mo = map_to_odom(pose_map, pose_odom)
    return tf_msg([transform_msg(t, MAP, ODOM, mo[0], mo[1], 0.0, mo[2]),
                   transform_msg(t, ODOM, BASE, pose_odom[0], pose_odom[1], 0.0, pose_odom[2])])


def static_tf(t: float = 0.0, mounts: dict | None = None) -> object:
    """TFMessage of base_link -> each sensor frame; ``mounts`` maps frame -> object with x, y, z, yaw (a
    :class:`~lidarnav.sensors.base.Mount`). A ``camera_link`` also gets its ``camera_optical`` child."""
    trs = []
    for frame, m in (mounts or {}).items():
        trs.append(transform_msg(t, BASE, frame, m.x, m.y, m.z, m.yaw))
        if frame == CAMERA:
            trs.append(transform_msg(t, CAMERA, CAMERA_OPTICAL, quat=OPTICAL_Q))
    return tf_msg(trs)


def tf_edges(msg) -> list[tuple[str, str, np.ndarray]]:
    """(parent, child, [x, y, z, yaw]) of each transform of a TFMessage."""
    out = []
    for tr in msg.transforms:
        v, q = tr.transform.translation, tr.transform.rotation
        out.append((tr.header.frame_id.lstrip("/"), tr.child_frame_id.lstrip("/"),
                    np.array([v.x, v.y, v.z, quat_yaw(q)])))
    return out
