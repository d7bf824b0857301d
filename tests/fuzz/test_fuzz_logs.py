"""Fuzz targets: recorded logs and SLAM files (CARMEN, relations, g2o, KITTI text files, ROS1 bags)."""

from __future__ import annotations

import bz2
import gzip
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from lidarnav.io.carmen import read_carmen
from lidarnav.io.g2o import G2OGraph2D, G2OGraph3D, read_g2o
from lidarnav.io.kitti import read_calib, read_poses, read_times
from lidarnav.io.laserlog import LaserLog
from lidarnav.io.rosbag import read_rosbag
from lidarnav.slam.relations import Relations, read_relations

from .harness import fuzz_settings, inputs, run_reader

# ---------------------------------------------------------------------------------------------------------------------
# seeds


def _flaser(n, t):
    r = " ".join(f"{1.0 + 0.01 * i:.2f}" for i in range(n))
    return f"FLASER {n} {r} 0.1 0.2 0.3 0.0 0.1 0.3 {t:.6f} host {t + 0.01:.6f}\n"


def _robotlaser(n, t):
    r = " ".join(f"{2.0 + 0.01 * i:.2f}" for i in range(n))
    return (f"ROBOTLASER1 0 -1.57 3.14 {3.14 / max(n - 1, 1):.4f} 20.0 0.01 0 {n} {r} 2 0.5 0.5 "
            f"0.1 0.2 0.3 0.0 0.1 0.3 0.2 0.0 0.5 0.5 0.2 {t:.6f} host {t + 0.01:.6f}\n")


CARMEN_TEXT = (
    "# CARMEN log\nPARAM robot_front_laser_max 50.0\nPARAM laser_front_laser_resolution 1.0\n"
    + _flaser(5, 1.0) + "ODOM 0.0 0.1 0.3 0.2 0.0 0.0 1.05 host 1.06\n" + _flaser(4, 1.1) + _robotlaser(3, 1.2)
    + "UNKNOWN_TAG 1 2 3\n"
).encode()
CARMEN_TOKENS = (b"FLASER", b"ROBOTLASER1", b"ODOM", b"PARAM", b"RLASER", b"robot_front_laser_max",
                 b"laser_front_laser_resolution", b"100001", b"180", b"181")

RELATIONS_TEXT = b"# t1 t2 x y z roll pitch yaw\n1.0 1.1 0.5 0.0 0.0 0.0 0.0 0.1\n1.1 1.2 0.4 0.1 0 0 0 -0.2\n"
RELATION_TIMES = np.array([1.0, 1.1, 1.2])

G2O_2D = (b"VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0.1\nVERTEX_SE2 2 2 0.1 0.2\n"
          b"EDGE_SE2 0 1 1 0 0.1 500 0 0 500 0 5000\nEDGE_SE2 1 2 1 0.1 0.1 500 0 0 500 0 5000\nFIX 0\n")
G2O_EDGES = b"EDGE_SE2 0 1 1 0 0.1 500 0 0 500 0 5000\nEDGE_SE2 1 2 1 0 0 1 0 0 1 0 1\n"
_INFO6 = " ".join(("100 " + "0 " * (5 - i)) for i in range(6)).strip()
G2O_3D = (f"VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\nVERTEX_SE3:QUAT 1 1 0 0 0 0 0 1\n"
          f"EDGE_SE3:QUAT 0 1 1 0 0 0 0 0 1 {_INFO6}\n").encode()
G2O_TOKENS = (b"VERTEX_SE2", b"EDGE_SE2", b"FIX", b"VERTEX_SE3:QUAT", b"EDGE_SE3:QUAT", b"-500")

_ROW = " ".join(["1 0 0 0.5", "0 1 0 0", "0 0 1 0.25"])
CALIB_TEXT = (f"P0: {_ROW}\nP1: {_ROW}\nTr: {_ROW}\ncalib_time: 2011-09-26\n").encode()
POSES_TEXT = (f"{_ROW}\n{_ROW}\n").encode()
TIMES_TEXT = b"0.000000e+00\n1.036e-01\n2.07e-01\n"
KITTI_TOKENS = (b"P0:", b"Tr:", b"calib_time:", b":", b"Tr")


def _well_formed_log(log) -> None:
    assert isinstance(log, LaserLog) and len(log) > 0
    for s in log.scans:
        assert s.ranges.ndim == 1 and s.ranges.shape == s.angles.shape and s.odom.shape == (3,)


def _well_formed_relations(r) -> None:
    assert isinstance(r, Relations) and r.rel.shape == (len(r), 3)


def _well_formed_graph(g) -> None:
    assert isinstance(g, G2OGraph2D | G2OGraph3D)
    assert g.poses.shape[0] == g.ids.shape[0] and g.measurements.shape[0] == g.edge_i.shape[0]


# ---------------------------------------------------------------------------------------------------------------------
# CARMEN


@pytest.fixture(scope="module")
def carmen_seeds(tmp_path_factory):
    p = tmp_path_factory.mktemp("carmen") / "seed.clf"
    p.write_bytes(CARMEN_TEXT)
    log = read_carmen(p)
    assert len(log) == 3 and log.meta["odom"].shape == (1, 4)
    return [CARMEN_TEXT, _flaser(181, 5.0).encode(), _robotlaser(1, 2.0).encode()]


@fuzz_settings(80)
@given(data=st.data())
def test_fuzz_carmen(tmp_path, carmen_seeds, data):
    blob = data.draw(inputs(carmen_seeds, CARMEN_TOKENS), label="file bytes")
    run_reader("carmen", read_carmen, tmp_path / "fuzz.clf", blob, _well_formed_log)


@fuzz_settings(40)
@given(data=st.data(), compress=st.sampled_from(["bz2", "gz"]), corrupt=st.booleans())
def test_fuzz_carmen_compressed(tmp_path, carmen_seeds, data, compress, corrupt):
    """Compressed logs: a mutated log compressed, or a compressed log with its compressed bytes mutated."""
    pack = bz2.compress if compress == "bz2" else gzip.compress
    if corrupt:
        blob = data.draw(inputs([pack(s) for s in carmen_seeds]), label="compressed bytes")
    else:
        blob = pack(data.draw(inputs(carmen_seeds, CARMEN_TOKENS), label="file bytes"))
    run_reader("carmen_compressed", read_carmen, tmp_path / f"fuzz.clf.{compress}", blob, _well_formed_log)


# ---------------------------------------------------------------------------------------------------------------------
# relations


@pytest.fixture(scope="module")
def relations_seeds(tmp_path_factory):
    p = tmp_path_factory.mktemp("rel") / "seed.relations"
    p.write_bytes(RELATIONS_TEXT)
    r = read_relations(p, RELATION_TIMES)
    assert len(r) == 2 and list(r.i) == [0, 1]
    return [RELATIONS_TEXT]


@fuzz_settings(80)
@given(data=st.data(), strict=st.booleans(), with_times=st.booleans())
def test_fuzz_relations(tmp_path, relations_seeds, data, strict, with_times):
    blob = data.draw(inputs(relations_seeds), label="file bytes")
    times = RELATION_TIMES if with_times else None
    run_reader("relations", lambda p: read_relations(p, times, strict=strict), tmp_path / "fuzz.relations", blob,
               _well_formed_relations)


# ---------------------------------------------------------------------------------------------------------------------
# g2o


@pytest.fixture(scope="module")
def g2o_seeds(tmp_path_factory):
    d = tmp_path_factory.mktemp("g2o")
    for k, text in enumerate((G2O_2D, G2O_EDGES, G2O_3D)):
        (d / f"{k}.g2o").write_bytes(text)
        g = read_g2o(d / f"{k}.g2o")
        assert g.num_edges in (1, 2) and g.num_vertices in (2, 3)
    return [G2O_2D, G2O_EDGES, G2O_3D]


@fuzz_settings(80)
@given(data=st.data())
def test_fuzz_g2o(tmp_path, g2o_seeds, data):
    blob = data.draw(inputs(g2o_seeds, G2O_TOKENS), label="file bytes")
    run_reader("g2o", read_g2o, tmp_path / "fuzz.g2o", blob, _well_formed_graph)


# ---------------------------------------------------------------------------------------------------------------------
# KITTI calib / poses / times


@pytest.fixture(scope="module")
def kitti_text_seeds(tmp_path_factory):
    d = tmp_path_factory.mktemp("kitti")
    for name, text, reader in (("calib.txt", CALIB_TEXT, read_calib), ("poses.txt", POSES_TEXT, read_poses),
                               ("times.txt", TIMES_TEXT, read_times)):
        (d / name).write_bytes(text)
        reader(d / name)
    return [CALIB_TEXT, POSES_TEXT, TIMES_TEXT]


def _kitti_check(kind):
    def check(out):
        if kind == "calib":
            assert "Tr" in out and all(m.shape == (4, 4) for m in out.values())
        elif kind == "poses":
            assert out.ndim == 3 and out.shape[1:] == (4, 4) and np.isfinite(out).all()
        else:
            assert out.ndim == 1 and np.isfinite(out).all()

    return check


@fuzz_settings(90)
@given(data=st.data(), kind=st.sampled_from(["calib", "poses", "times"]))
def test_fuzz_kitti_text(tmp_path, kitti_text_seeds, data, kind):
    reader = {"calib": read_calib, "poses": read_poses, "times": read_times}[kind]
    blob = data.draw(inputs(kitti_text_seeds, KITTI_TOKENS), label="file bytes")
    run_reader("kitti_text", reader, tmp_path / f"{kind}.txt", blob, _kitti_check(kind))


# ---------------------------------------------------------------------------------------------------------------------
# ROS1 bags


def _write_bag(path, compression=None):
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    T = ts.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    w = Writer(path)
    if compression:
        w.set_compression(compression)
    with w:
        cs = w.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=ts)
        co = w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts)
        for k in range(3):
            t = 10.0 + 0.1 * k
            stamp = Time(sec=int(t), nanosec=int(round((t - int(t)) * 1e9)))
            m = T["sensor_msgs/msg/LaserScan"](
                header=Header(seq=k, stamp=stamp, frame_id="laser"), angle_min=-1.0, angle_max=1.0,
                angle_increment=1.0, time_increment=0.0, scan_time=0.1, range_min=0.1, range_max=10.0,
                ranges=np.full(3, 2.0, dtype=np.float32), intensities=np.zeros(0, dtype=np.float32))
            w.write(cs, int(t * 1e9), ts.serialize_ros1(m, "sensor_msgs/msg/LaserScan"))
            P = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=0.1 * k, y=0.0, z=0.0),
                                            orientation=T["geometry_msgs/msg/Quaternion"](
                                                x=0.0, y=0.0, z=math.sin(0.05 * k), w=math.cos(0.05 * k)))
            V = T["geometry_msgs/msg/Vector3"]
            tw = T["geometry_msgs/msg/Twist"](linear=V(x=0.0, y=0.0, z=0.0), angular=V(x=0.0, y=0.0, z=0.0))
            o = T["nav_msgs/msg/Odometry"](
                header=Header(seq=k, stamp=stamp, frame_id="odom"), child_frame_id="base_link",
                pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=P, covariance=np.zeros(36)),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=tw, covariance=np.zeros(36)))
            w.write(co, int(t * 1e9), ts.serialize_ros1(o, "nav_msgs/msg/Odometry"))


@pytest.fixture(scope="module")
def bag_seeds(tmp_path_factory):
    d = tmp_path_factory.mktemp("bags")
    out = []
    for k, comp in enumerate((None, "bz2")):
        p = d / f"s{k}.bag"
        kw = {}
        if comp:
            from rosbags.rosbag1 import Writer

            kw["compression"] = Writer.CompressionFormat.BZ2
        _write_bag(p, **kw)
        log = read_rosbag(p)
        assert len(log) == 3 and log.meta["has_odometry"]
        out.append(p.read_bytes())
    return out


BAG_TOKENS = (b"op=\x02", b"op=\x05", b"op=\x07", b"op=\x04", b"conn=", b"compression=bz2", b"compression=lz4",
              b"compression=none", b"\xff\xff\xff\x7f", b"\x00\x00\x00\x00", b"#ROSBAG V2.0\n")


@fuzz_settings(60)
@given(data=st.data())
def test_fuzz_rosbag(tmp_path, bag_seeds, data):
    blob = data.draw(inputs(bag_seeds, BAG_TOKENS), label="file bytes")
    run_reader("rosbag", read_rosbag, tmp_path / "fuzz.bag", blob, _well_formed_log)


def _record(fields: dict[str, bytes], data: bytes) -> bytes:
    import struct

    head = b"".join(struct.pack("<I", len(k) + 1 + len(v)) + k.encode() + b"=" + v for k, v in fields.items())
    return struct.pack("<I", len(head)) + head + struct.pack("<I", len(data)) + data


@pytest.mark.parametrize("declared", [20_000_000, None])
def test_bag_chunk_bomb_refused_before_expanding(tmp_path, bag_seeds, declared):
    """A bz2 chunk of 20 MB of zeros (a few dozen bytes compressed): expanded at most to its declared size and to
    1000 x its compressed size, so it is refused without the 20 MB."""
    import struct
    import tracemalloc

    from lidarnav.errors import LogFileError

    from .harness import TIME_LIMIT_S, time_limit

    comp = bz2.compress(b"\0" * 20_000_000)
    fields = {"op": b"\x05", "compression": b"bz2"}
    if declared is not None:
        fields["size"] = struct.pack("<I", declared)
    p = tmp_path / "bomb.bag"
    p.write_bytes(b"#ROSBAG V2.0\n" + _record(fields, comp))
    tracemalloc.start()
    try:
        with pytest.raises(LogFileError) as ei, time_limit(TIME_LIMIT_S, "bag chunk bomb"):
            read_rosbag(p)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert str(p) in str(ei.value)
    assert peak < 8 * 2**20, f"{peak / 2**20:.0f} MB allocated before refusing"
