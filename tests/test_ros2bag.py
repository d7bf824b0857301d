"""ROS 2 bags and messages: conversions round-trip, MCAP / sqlite3 bags write -> read identical data, `lidarnav record`
gives every topic and a connected TF tree, the recorded scans feed the 2D SLAM front end, the ROS 2 node's callback
logic without ROS."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from lidarnav.io import ros2_msgs as M
from lidarnav.io import ros2bag as B
from lidarnav.pointcloud import PointCloud
from lidarnav.robot import Command
from lidarnav.sensors.lidar import LaserScan
from lidarnav.sensors.proprio import ImuReading


def _rt(msg):
    """Through CDR bytes and back, as a bag or the DDS wire carries it."""
    return M.deserialize(M.serialize(msg), msg.__msgtype__)


ranges32 = hnp.arrays(np.float32, st.integers(1, 400),
                      elements=st.floats(0, 100, width=32) | st.just(np.inf) | st.just(np.nan))


@settings(max_examples=60, deadline=None)
@given(ranges32, st.floats(-math.pi, 0.0), st.floats(1e-3, 0.05), st.floats(0, 1e6), st.floats(0, 0.5))
def test_laserscan_round_trip(r, a0, inc, t, rmin):
    ang = (a0 + inc * np.arange(len(r))).astype(np.float32)
    s = LaserScan(r, ang, rmin, 30.0, t)
    s2 = M.laserscan_from_msg(_rt(M.laserscan_to_msg(s)))
    assert s2.ranges.dtype == np.float32 and s2.ranges.tobytes() == s.ranges.tobytes()  # bit-identical, NaN too
    assert np.allclose(s2.angles, s.angles, atol=1e-5)
    assert abs(s2.t - t) <= 1e-9 * max(1.0, t) and s2.range_max == 30.0
    assert s2.range_min == pytest.approx(rmin, rel=1e-6, abs=1e-7)


def test_laserscan_angles_of_the_sensor():
    from lidarnav.sensors.lidar import beam_angles

    for fov, n in ((2 * math.pi, 360), (math.radians(270), 1081), (math.pi, 181)):
        ang = beam_angles(fov, n).astype(np.float32)
        s2 = M.laserscan_from_msg(_rt(M.laserscan_to_msg(LaserScan(np.ones(n, np.float32), ang, 0.1, 10.0))))
        assert np.abs(s2.angles - ang).max() < 1e-6


_DT = st.sampled_from([np.float32, np.float64, np.uint8, np.int8, np.uint16, np.int16, np.uint32, np.int32])


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 300), st.lists(st.tuples(_DT, st.sampled_from([1, 1, 3])), max_size=4), st.integers(0, 2**31))
def test_pointcloud2_round_trip(n, spec, seed):
    rng = np.random.default_rng(seed)
    xyz = rng.normal(0, 20, (n, 3)).astype(np.float32)
    fields = {}
    for i, (dt, c) in enumerate(spec):
        shape = (n,) if c == 1 else (n, c)
        v = rng.normal(0, 100, shape) if np.dtype(dt).kind == "f" else rng.integers(0, 100, shape)
        fields[f"f{i}"] = v.astype(dt)
    cl = PointCloud(xyz, fields, stamp=12.5)
    msg = _rt(M.cloud_to_msg(cl, "lidar3d"))
    assert msg.point_step == 12 + sum(np.dtype(dt).itemsize * c for dt, c in spec)
    c2 = M.cloud_from_msg(msg)
    assert np.array_equal(c2.xyz, xyz) and c2.frame == "lidar3d" and c2.stamp == 12.5
    assert set(c2.fields) == set(fields)
    for k, v in fields.items():
        assert c2.fields[k].dtype == v.dtype and np.array_equal(c2.fields[k], v)


def test_pointcloud2_of_the_vlp16_and_big_endian():
    from lidarnav.robot import RobotState
    from lidarnav.sensors.lidar import Lidar3D
    from lidarnav.sensors.raycast import packed_for
    from lidarnav.world.generators import generate

    sc = generate("corridor", 1)
    sw = Lidar3D().read(packed_for(sc), 0, RobotState(*sc.start.center, 0.0))
    c2 = M.cloud_from_msg(_rt(M.cloud_to_msg(sw.cloud)))
    assert np.array_equal(c2.xyz, sw.cloud.xyz)
    assert all(np.array_equal(c2.fields[k], v) for k, v in sw.cloud.fields.items())
    # a big-endian writer's cloud reads the same
    m = M.cloud_to_msg(PointCloud(np.arange(6, dtype=np.float32).reshape(2, 3), {"i": np.array([1, 2], np.uint16)}))
    le = np.dtype({"names": ["x", "y", "z", "i"], "formats": ["<f4", "<f4", "<f4", "<u2"]})
    rec = np.frombuffer(np.asarray(m.data).tobytes(), le)
    m.data, m.is_bigendian = np.frombuffer(rec.astype(le.newbyteorder(">")).tobytes(), np.uint8), True
    c3 = M.cloud_from_msg(m)
    assert np.array_equal(c3.xyz, np.arange(6, dtype=np.float32).reshape(2, 3)) and list(c3.fields["i"]) == [1, 2]


@pytest.mark.parametrize("dtype,shape,enc", [(np.uint8, (12, 16, 3), "rgb8"), (np.uint8, (7, 5), "mono8"),
                                             (np.float32, (6, 9), "32FC1"), (np.uint16, (4, 3), "16UC1")])
def test_image_round_trip(dtype, shape, enc):
    rng = np.random.default_rng(0)
    img = (rng.random(shape) * 200).astype(dtype)
    m = _rt(M.image_to_msg(img, t=3.25))
    assert m.encoding == enc and m.height == shape[0] and m.width == shape[1]
    out = M.image_from_msg(m)
    assert out.dtype == img.dtype and np.array_equal(out, img)


def test_imu_odometry_twist_path_round_trip():
    r = ImuReading(np.array([0.01, -0.02, 0.5]), np.array([0.3, -0.1, 9.81]), 4.5)
    r2 = M.imu_from_msg(_rt(M.imu_to_msg(r)))
    assert np.array_equal(r2.gyro, r.gyro) and np.array_equal(r2.accel, r.accel) and r2.t == 4.5
    o = M.odometry_from_msg(_rt(M.odometry_to_msg(7.0, (1.5, -2.0, 2.5), (0.4, -0.3))))
    assert np.allclose(o.pose, [1.5, -2.0, 2.5], atol=1e-12) and np.array_equal(o.twist, [0.4, -0.3])
    assert (o.frame, o.child, o.t) == ("odom", "base_link", 7.0)
    c = M.twist_from_msg(_rt(M.twist_to_msg(Command(0.35, -0.7))))
    assert (c.v, c.omega) == (0.35, -0.7)
    p = np.array([[0.0, 0.0, 0.1], [1.0, 0.5, -0.2], [2.0, 3.0, 3.0]])
    assert np.allclose(M.path_from_msg(_rt(M.path_to_msg(p, 2.0))), p, atol=1e-12)
    xy = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    got = M.path_from_msg(_rt(M.path_to_msg(xy)))
    assert np.array_equal(got[:, :2], xy) and np.allclose(got[:, 2], [0.0, math.pi / 2, math.pi / 2])


def test_occupancy_grid_round_trip():
    from lidarnav.planning.costmap import Costmap
    from lidarnav.world.grid import OccupancyGrid

    rng = np.random.default_rng(1)
    g = OccupancyGrid(rng.random((30, 40)) > 0.8, 0.05, (1.25, -2.5))
    back = M.grid_from_msg(_rt(M.grid_to_msg(g, 5.0)))
    assert back.data.shape == (30, 40) and set(np.unique(back.data)) <= {0, 100}
    assert np.array_equal(back.occupancy().data, g.data) and back.origin == (1.25, -2.5, 0.0)
    assert back.resolution == pytest.approx(0.05, rel=1e-7)
    unknown = rng.random((30, 40)) > 0.9
    cm = Costmap(g, inscribed_radius=0.2, inflation_radius=0.5, unknown=unknown)
    data = M.grid_from_msg(_rt(M.grid_to_msg(cm))).data
    assert np.array_equal(data, M.nav2_cost_table()[np.asarray(cm.cost)])
    assert np.all(data[np.asarray(cm.cost) == 254] == 100) and np.all(data[np.asarray(cm.cost) == 255] == -1)
    # a Grid read back writes back unchanged
    again = M.grid_from_msg(_rt(M.grid_to_msg(M.grid_from_msg(_rt(M.grid_to_msg(cm))))))
    assert np.array_equal(again.data, data)


@settings(max_examples=40, deadline=None)
@given(st.tuples(*[st.floats(-50, 50)] * 2, st.floats(-3.1, 3.1)), st.tuples(*[st.floats(-50, 50)] * 2,
                                                                             st.floats(-3.1, 3.1)))
def test_map_odom_transform_composes_to_the_map_pose(pm, po):
    mo = M.map_to_odom(pm, po)
    got = M.compose(mo, po)
    assert np.allclose(got[:2], pm[:2], atol=1e-9)
    assert abs((got[2] - pm[2] + math.pi) % (2 * math.pi) - math.pi) < 1e-9


def _all_messages():
    rng = np.random.default_rng(3)
    scan = LaserScan(rng.random(90).astype(np.float32), (-1.5 + 0.03 * np.arange(90)).astype(np.float32), 0.1, 8.0,
                     0.5)
    cloud = PointCloud(rng.random((50, 3)).astype(np.float32), {"ring": np.arange(50, dtype=np.uint16)}, stamp=0.5)
    img = (rng.random((8, 10, 3)) * 255).astype(np.uint8)
    from lidarnav.world.grid import OccupancyGrid

    grid = OccupancyGrid(rng.random((6, 7)) > 0.5, 0.1, (0.0, 0.0))
    return scan, cloud, img, grid


@pytest.mark.parametrize("name,storage", [("run.mcap", None), ("run.db3", None), ("rundir", "mcap"),
                                          ("rundir", "sqlite3")])
def test_bag_write_read_identical(tmp_path, name, storage):
    from lidarnav.sensors.base import Mount

    scan, cloud, img, grid = _all_messages()
    out = tmp_path / name
    with B.BagWriter(out, storage) as w:
        rec = B.RunRecorder(w, {M.LASER: Mount(0.1, 0.0, 0.3, 0.0), M.CAMERA: Mount(0.2, 0, 0.5, 0)},
                            camera_k=np.eye(3))
        for k in range(3):
            t = 0.5 + 0.1 * k
            rec.step(t, scan=dataclasses.replace(scan, t=t), cloud=cloud, image=img,
                     odom=(np.array([k, 0.0, 0.1]), (0.2, 0.0)),
                     pose=(k + 0.05, 0.01, 0.12), true_pose=(k, 0.0, 0.1, 0.2, 0.0),
                     imu=ImuReading(np.zeros(3), np.array([0, 0, 9.8]), t), command=Command(0.2, 0.1 * k),
                     costmap=grid, path=np.array([[0.0, 0.0], [1.0, 1.0]]))
    assert out.exists() and not (tmp_path / f".{name}.part").exists()
    assert out.is_dir() == (name == "rundir")
    assert B.is_ros2_bag(out)
    tops = B.topics(out)
    assert set(tops) == {t for t, _ in B.TOPICS.values()}
    got: dict = {}
    for topic, mt, t, m in B.messages(out):
        assert mt == tops[topic]
        got.setdefault(topic, []).append((t, m))
    assert len(got["/tf_static"]) == 1 and all(len(got[t]) == 3 for t in got if t != "/tf_static")
    s2 = M.laserscan_from_msg(got["/scan"][0][1])
    assert s2.ranges.tobytes() == scan.ranges.tobytes()
    c2 = M.cloud_from_msg(got["/points"][1][1])
    assert np.array_equal(c2.xyz, cloud.xyz) and np.array_equal(c2.fields["ring"], cloud.fields["ring"])
    assert np.array_equal(M.image_from_msg(got["/camera/image_raw"][2][1]), img)
    assert np.array_equal(M.grid_from_msg(got["/map"][0][1]).occupancy().data, grid.data)
    assert [M.twist_from_msg(m).omega for _, m in got["/cmd_vel"]] == [0.0, 0.1, 0.2]
    assert [round(t, 9) for t, _ in got["/odom"]] == [0.5, 0.6, 0.7]
    tree = B.tf_tree(out)
    assert B.tf_chain(tree, "laser") == ["laser", "base_link", "odom", "map"]
    assert B.tf_chain(tree, "camera_optical")[-1] == "map"
    log = B.read_ros2bag(out)
    assert len(log) == 3 and np.allclose(log.scans[0].laser_offset, [0.1, 0.0, 0.0])
    assert np.allclose(log.odometry[:, 0], [0, 1, 2])


def test_bag_writer_refuses_existing_and_aborts_clean(tmp_path):
    out = tmp_path / "a.mcap"
    out.write_bytes(b"x")
    with pytest.raises(FileExistsError):
        B.BagWriter(out)
    out2 = tmp_path / "b.mcap"
    with pytest.raises(RuntimeError), B.BagWriter(out2) as w:
        w.write("/cmd_vel", M.twist_to_msg(Command(0.1, 0.0)), 0.0)
        raise RuntimeError("boom")
    assert not out2.exists() and list(tmp_path.iterdir()) == [out]
    with pytest.raises(ValueError):
        B.BagWriter(tmp_path / "c.mcap", "sqlite3")


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    from typer.testing import CliRunner

    from lidarnav.cli import app

    out = tmp_path_factory.mktemp("rec") / "run.mcap"
    res = CliRunner().invoke(app, ["record", "--world", "corridor", "--seed", "1", "--controller", "dwa",
                                   "--time-limit", "4", "--out", str(out), "--json"])
    assert res.exit_code == 0, res.output
    return out, json.loads(res.output.strip().splitlines()[-1])


def test_record_cli_topics_and_tf(recorded):
    out, rec = recorded
    assert out.is_file() and rec["messages"] == sum(v["count"] for v in rec["topics"].values())
    assert set(rec["topics"]) == {t for t, _ in B.TOPICS.values()}
    for t, mt in B.TOPICS.values():
        assert rec["topics"][t]["type"] == mt and rec["topics"][t]["count"] >= 1
    assert rec["topics"]["/scan"]["count"] == 41  # reset + 40 steps of 0.1 s
    tree = B.tf_tree(out)
    assert B.tf_chain(tree, "laser") == ["laser", "base_link", "odom", "map"]
    for f in ("lidar3d", "camera_optical", "imu_link"):
        assert B.tf_chain(tree, f)[-3:] == ["base_link", "odom", "map"]


def test_record_leaves_the_mission_unchanged_and_feeds_slam(recorded):
    from lidarnav.io.laserlog import read_laser_log
    from lidarnav.navigation.navigator import Navigator, NavigatorConfig
    from lidarnav.planning.base import Goal
    from lidarnav.slam.odometry import run_odometry
    from lidarnav.world.generators import generate

    out, rec = recorded
    sc = generate("corridor", 1)
    nav = Navigator(sc, "p3dx", NavigatorConfig(realism=True, time_limit=4.0, lidar3d=True), 1)
    res = nav.run(tuple(rec["start"]), Goal(*rec["goal"][:2]))
    gt = np.array([M.odometry_from_msg(m).pose for _, _, _, m in B.messages(out, ["/ground_truth/odom"])])
    assert np.array_equal(gt[:, :2], res.trajectory[:, 1:3])
    log = read_laser_log(out)
    assert log.meta["format"] == "rosbag2" and log.meta["has_odometry"] and len(log) == 41
    assert np.allclose(log.scans[0].laser_offset, [nav.lidar.mount.x, nav.lidar.mount.y, nav.lidar.mount.yaw])
    est = run_odometry(log).poses
    start = gt[0]
    # the scan matcher's path, put at the true start, follows the true one
    c, s = math.cos(start[2] - est[0, 2]), math.sin(start[2] - est[0, 2])
    rel = est[:, :2] - est[0, :2]
    aligned = start[:2] + rel @ np.array([[c, s], [-s, c]])
    assert np.abs(aligned - gt[:, :2]).max() < 0.15
    clouds = B.read_ros2_clouds(out)
    assert len(clouds) == rec["topics"]["/points"]["count"] and clouds[0].frame == "lidar3d" and len(clouds[0]) > 1000


def test_replay_round_trip(recorded, tmp_path):
    out, _ = recorded
    log = B.read_ros2bag(out)
    again = tmp_path / "replay.db3"
    r = B.write_laser_log(log, again)
    assert r["topics"]["/scan"] == len(log)
    log2 = B.read_ros2bag(again)
    assert len(log2) == len(log)
    for a, b in zip(log.scans, log2.scans, strict=True):
        assert a.t == b.t and np.array_equal(a.ranges, b.ranges) and np.allclose(a.odom, b.odom, atol=1e-12)
        assert np.array_equal(a.angles, b.angles)


def test_ros2_node_bridge_without_ros():
    """The node's callback logic on CDR bytes (what rclpy hands over with raw=True): a DWA drives the simulated
    robot towards the goal in closed loop through messages only."""
    from lidarnav.ros2 import Bridge
    from lidarnav.sensors import Lidar2D, Mount
    from lidarnav.sim.simulator import Simulator
    from lidarnav.world.generators import generate

    sc = generate("corridor", 1)
    lidar = Lidar2D(n_beams=360, max_range=10.0, mount=Mount(0.0, 0.0, 0.2, 0.0))
    sim = Simulator(sc, "p3dx", {"scan": lidar}, dt=0.1, goal_tolerance=0.0)
    x0, y0 = sc.start.center
    obs = sim.reset((x0, y0, sc.start_yaw or 0.0))
    goal = sc.goal.center
    br = Bridge("dwa", goal)
    assert M.twist_from_msg(M.deserialize(br.step_raw(0.0), M.TWIST)) == Command(0.0, 0.0)
    assert br.last_reason == "no odometry"
    d0 = math.hypot(goal[0] - x0, goal[1] - y0)
    moved = 0
    for _ in range(30):
        s = sim.state
        t = s.t
        br.on_raw("odom", M.serialize(M.odometry_to_msg(t, (s.x, s.y, s.theta), (s.v, s.omega))))
        br.on_raw("scan", M.serialize(M.laserscan_to_msg(obs["scan"], t=t)))
        cmd = M.twist_from_msg(M.deserialize(br.step_raw(t), M.TWIST))
        assert br.last_reason == "ok"
        moved += abs(cmd.v) > 0.01
        obs = sim.step(cmd).observation
    assert moved > 10 and not sim.collided
    assert math.hypot(goal[0] - sim.state.x, goal[1] - sim.state.y) < d0 - 0.5
    # stale input stops the robot
    assert M.twist_from_msg(br.step(sim.state.t + 5.0)) == Command(0.0, 0.0) and "old" in br.last_reason


def test_recorded_mcap_opens_in_the_foxglove_mcap_reader(recorded):
    """The Foxglove team's own MCAP reader and ROS 2 decoder (what the Foxglove app uses) read every message."""
    mcap_reader = pytest.importorskip("mcap.reader")
    decoder = pytest.importorskip("mcap_ros2.decoder")
    out, rec = recorded
    counts: dict = {}
    with open(out, "rb") as f:
        r = mcap_reader.make_reader(f, decoder_factories=[decoder.DecoderFactory()])
        assert r.get_header().profile == "ros2"
        for schema, channel, _, msg in r.iter_decoded_messages():
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/scan" and counts["/scan"] == 1:
                assert len(msg.ranges) == 360 and msg.header.frame_id == "laser"
    assert counts == {k: v["count"] for k, v in rec["topics"].items()}


def test_foxglove_live_view_on_localhost(tmp_path):
    pytest.importorskip("foxglove")
    pytest.importorskip("websockets")
    import asyncio
    import socket
    import struct

    import websockets

    from lidarnav.io.foxglove_live import LiveView, Tee

    scan = LaserScan(np.linspace(1, 2, 90, dtype=np.float32), (-1.5 + 0.03 * np.arange(90)).astype(np.float32),
                     0.1, 8.0, 0.25)
    lv = LiveView(0, realtime=False)
    try:
        lv.advertise(dict(B.TOPICS.values()))
        port = lv.port
        assert port > 0

        async def client():
            async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"]) as ws:
                info = json.loads(await asyncio.wait_for(ws.recv(), 5))
                assert info["op"] == "serverInfo"
                adv = json.loads(await asyncio.wait_for(ws.recv(), 5))
                assert adv["op"] == "advertise"
                chans = {c["topic"]: c for c in adv["channels"]}
                assert set(chans) == {t for t, _ in B.TOPICS.values()}
                assert chans["/scan"]["schemaName"] == M.LASERSCAN and chans["/scan"]["encoding"] == "cdr"
                assert chans["/scan"]["schemaEncoding"] == "ros2msg"
                await ws.send(json.dumps({"op": "subscribe",
                                          "subscriptions": [{"id": 7, "channelId": chans["/scan"]["id"]}]}))
                for _ in range(50):  # the server takes the subscription asynchronously
                    await asyncio.sleep(0.05)
                    if lv._ch["/scan"].has_sinks():
                        break
                with B.BagWriter(tmp_path / "tee.mcap") as bag:
                    B.RunRecorder(Tee(bag, lv)).step(0.25, scan=scan)
                while True:
                    data = await asyncio.wait_for(ws.recv(), 5)
                    if isinstance(data, bytes) and data[0] == 1:
                        break
                sub, log_time = struct.unpack_from("<IQ", data, 1)
                assert sub == 7 and log_time == 250_000_000
                got = M.laserscan_from_msg(M.deserialize(data[13:], M.LASERSCAN))
                assert got.ranges.tobytes() == scan.ranges.tobytes()

        asyncio.run(client())
        assert B.topics(tmp_path / "tee.mcap")["/scan"] == M.LASERSCAN
        # bound to the loopback interface only: the listening socket's address (Linux: /proc/net/tcp{,6}) ...
        import pathlib

        listen = []
        for f in ("/proc/net/tcp", "/proc/net/tcp6"):
            if pathlib.Path(f).exists():
                for line in pathlib.Path(f).read_text().splitlines()[1:]:
                    local, state = line.split()[1], line.split()[3]
                    addr, p = local.rsplit(":", 1)
                    if state == "0A" and int(p, 16) == port:
                        listen.append(addr)
        if pathlib.Path("/proc/net/tcp").exists():
            assert listen == ["0100007F"], listen
        # ... and another address of this host does not answer
        others = {a[4][0] for a in socket.getaddrinfo(socket.gethostname(), None, socket.AF_INET)}
        for ip in sorted(o for o in others if not o.startswith("127.")):
            with socket.socket() as s, pytest.raises(OSError):
                s.settimeout(1.0)
                s.connect((ip, port))
    finally:
        lv.close()


@settings(max_examples=200, deadline=None)
@given(st.floats(2.0**23, 4e9) | st.floats(0, 1e4))
def test_stamps_to_the_nanosecond(t):
    back = M.from_time(M.to_time(t))
    assert abs(back - t) <= 0.5e-9 + 1e-16 * t
    if t >= 2.0**23:  # float spacing above 1 ns there: bit-identical (Unix times of real bags)
        assert back == t


def test_ros1_bag_to_ros2_reads_the_same(tmp_path):
    """A ROS1 bag (log replay) written as a ROS 2 bag reads back into the same LaserLog (yaw within 1e-12 rad: it
    goes through a quaternion)."""
    from lidarnav.data import data_path
    from lidarnav.io.laserlog import read_laser_log

    src = data_path("rosbags", "mit-csail.sort.bag")
    if not src.is_file():
        pytest.skip(f"dataset file {src} not found")
    a = read_laser_log(src)
    B.write_laser_log(a, tmp_path / "mit.mcap")
    b = read_laser_log(tmp_path / "mit.mcap")
    assert len(a) == len(b) > 100
    for x, y in zip(a.scans, b.scans, strict=True):
        assert x.t == y.t and np.array_equal(x.ranges, y.ranges, equal_nan=True)
        assert np.array_equal(x.angles, y.angles) and np.array_equal(x.laser_offset, y.laser_offset)
        assert (x.range_min, x.range_max) == (y.range_min, y.range_max)
        assert np.array_equal(x.odom[:2], y.odom[:2]) and abs(x.odom[2] - y.odom[2]) < 1e-12
