"""A ROS 2 node that drives a robot with any registered lidarnav controller (for users who have ROS 2).

It subscribes to ``sensor_msgs/LaserScan`` (``/scan``), optionally ``sensor_msgs/PointCloud2`` (``/points``, the
learned ``il-*`` controllers read it), ``nav_msgs/Odometry`` (``/odom``: pose and measured twist) and optionally
``nav_msgs/Path`` (``/plan``: a global path, otherwise the straight line to the goal) and
``geometry_msgs/PoseStamped`` (``/goal_pose``), and publishes ``geometry_msgs/Twist`` (``/cmd_vel``) at ``--rate``.

``rclpy`` is imported only inside :func:`main`. Subscriptions take the raw CDR bytes and publish raw bytes, so the
messages go through exactly the conversion code of the bag writer and reader (:mod:`lidarnav.io.ros2_msgs`);
:class:`Bridge` holds the whole callback logic (message -> :class:`~lidarnav.planning.base.Observation` ->
``controller.act`` -> Twist) and is tested without ROS.

Run::

    python -m lidarnav.ros2 --controller dwa --goal 5.0,2.0
    python -m lidarnav.ros2 --controller il-cnn --model il-cnn-compact --goal 5.0,2.0 --cloud-topic /points

The goal (and the path) are in the odometry frame of ``/odom``.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from lidarnav.io import ros2_msgs as M


class Bridge:
    """Messages in, Twist out. ``controller``: a built controller (or a registered name, built with ``params``);
    ``goal``: a :class:`~lidarnav.planning.base.Goal` or (x, y[, yaw]) in the odometry frame;
    ``lidar_mount``: (x, y, yaw) of the scan frame on the base. ``max_age``: s after which a scan, cloud or odometry
    message counts as stale and the robot is stopped (zero Twist)."""

    KINDS = {"scan": M.LASERSCAN, "cloud": M.POINTCLOUD2, "odom": M.ODOMETRY, "path": M.PATH,
             "goal": "geometry_msgs/msg/PoseStamped"}

    def __init__(self, controller, goal=None, lidar_mount=(0.0, 0.0, 0.0), max_age: float = 0.5, robot: str = "p3dx",
                 **params) -> None:
        from lidarnav.planning.base import make_controller

        if isinstance(controller, str):
            if controller.startswith("il-"):
                import lidarnav.learning.il_controller  # noqa: F401  (registers il-cnn, il-pfeiffer)

                params.setdefault("threads", 1)
            controller = make_controller(controller, robot=robot, **params)
        self.controller = controller
        self.controller.reset()
        self.goal = None
        if goal is not None:
            self.set_goal(goal)
        self.lidar_mount = tuple(float(v) for v in lidar_mount)
        self.max_age = float(max_age)
        self.scan = self.cloud = self.odom = None
        self.path: np.ndarray | None = None
        self.last_reason = "no data yet"

    def set_goal(self, goal) -> None:
        from lidarnav.planning.base import Goal

        if not isinstance(goal, Goal):
            g = [float(v) for v in goal]
            goal = Goal(g[0], g[1], g[2] if len(g) > 2 else None)
        self.goal = goal
        self.path = None
        self.controller.reset()

    # -- callbacks -------------------------------------------------------------------------------------
    def on_scan(self, msg) -> None:
        self.scan = M.laserscan_from_msg(msg)

    def on_cloud(self, msg) -> None:
        self.cloud = M.cloud_from_msg(msg)

    def on_odom(self, msg) -> None:
        self.odom = M.odometry_from_msg(msg)

    def on_path(self, msg) -> None:
        p = M.path_from_msg(msg)
        self.path = p[:, :2] if len(p) else None

    def on_goal(self, msg) -> None:
        p = msg.pose
        self.set_goal((p.position.x, p.position.y, M.quat_yaw(p.orientation)))

    def on_raw(self, kind: str, raw: bytes) -> None:
        """A serialised (CDR) message of ``kind`` (scan | cloud | odom | path | goal), as rclpy hands it over with
        ``raw=True`` and as a bag stores it."""
        getattr(self, f"on_{kind}")(M.deserialize(raw, self.KINDS[kind]))

    # -- control ---------------------------------------------------------------------------------------
    def observation(self, t: float):
        """The controller's Observation at ``t`` (s), or None (with :attr:`last_reason`) when something is
        missing or stale."""
        from lidarnav.planning.base import Observation

        if self.goal is None:
            self.last_reason = "no goal"
            return None
        if self.odom is None:
            self.last_reason = "no odometry"
            return None
        if t - self.odom.t > self.max_age:
            self.last_reason = f"odometry {t - self.odom.t:.2f} s old"
            return None
        extra = {}
        if self.cloud is not None:
            age = t - self.cloud.stamp
            if age <= self.max_age:
                extra = {"cloud": self.cloud, "cloud_age": max(age, 0.0)}
        scan = self.scan if self.scan is not None and t - self.scan.t <= self.max_age else None
        if scan is None and not extra:
            self.last_reason = "no recent scan or cloud"
            return None
        pose = tuple(float(v) for v in self.odom.pose)
        path = self.path
        if path is None:
            path = np.array([pose[:2], (self.goal.x, self.goal.y)])
        return Observation(t=float(t), pose=pose, twist=(float(self.odom.twist[0]), float(self.odom.twist[1])),
                           scan=scan, scan_age=max(0.0, t - scan.t) if scan is not None else 0.0,
                           lidar_mount=self.lidar_mount, path=path, extra=extra)

    def step(self, t: float):
        """The Twist message to publish at ``t``: the controller's command, or zero when there is no valid input."""
        from lidarnav.robot import Command

        obs = self.observation(t)
        if obs is None:
            return M.twist_to_msg(Command(0.0, 0.0))
        cmd = self.controller.act(obs, self.goal)
        self.last_reason = "ok"
        if not (math.isfinite(cmd.v) and math.isfinite(cmd.omega)):
            self.last_reason = "controller returned a non-finite command"
            return M.twist_to_msg(Command(0.0, 0.0))
        return M.twist_to_msg(cmd)

    def step_raw(self, t: float) -> bytes:
        """:meth:`step` serialised (CDR), ready for a raw publish."""
        return M.serialize(self.step(t))


def _parse(argv):
    ap = argparse.ArgumentParser(prog="python -m lidarnav.ros2", description=__doc__.split("\n\n")[0])
    ap.add_argument("--controller", default="dwa")
    ap.add_argument("--model", default=None, help="weights of a learned controller")
    ap.add_argument("--robot", default="p3dx")
    ap.add_argument("--goal", default=None, help="X,Y[,YAW] in the odometry frame (or send /goal_pose)")
    ap.add_argument("--lidar-mount", default="0,0,0", help="X,Y,YAW of the scan frame on the base")
    ap.add_argument("--rate", type=float, default=10.0, help="Hz")
    ap.add_argument("--max-age", type=float, default=0.5)
    ap.add_argument("--scan-topic", default="/scan")
    ap.add_argument("--cloud-topic", default="", help="PointCloud2 topic (learned controllers), '' = none")
    ap.add_argument("--odom-topic", default="/odom")
    ap.add_argument("--path-topic", default="/plan")
    ap.add_argument("--goal-topic", default="/goal_pose")
    ap.add_argument("--cmd-topic", default="/cmd_vel")
    return ap.parse_args(argv)


def main(argv=None) -> None:
    """Run the node (needs a ROS 2 installation: ``rclpy`` and the standard message packages)."""
    a = _parse(argv)
    try:
        import rclpy
        from geometry_msgs.msg import PoseStamped, Twist
        from nav_msgs.msg import Odometry, Path
        from rclpy.qos import qos_profile_sensor_data
        from sensor_msgs.msg import LaserScan, PointCloud2
    except ImportError as e:  # pragma: no cover - needs ROS 2
        raise SystemExit(f"lidarnav.ros2 needs ROS 2 (rclpy and the message packages): {e}") from e

    params = {"model": a.model} if a.model else {}
    goal = [float(v) for v in a.goal.split(",")] if a.goal else None
    bridge = Bridge(a.controller, goal, [float(v) for v in a.lidar_mount.split(",")], a.max_age, a.robot, **params)
    rclpy.init()
    node = rclpy.create_node("lidarnav_controller")

    def sub(kind, typ, topic, qos=10):
        if topic:
            node.create_subscription(typ, topic, lambda raw: bridge.on_raw(kind, raw), qos, raw=True)

    sub("scan", LaserScan, a.scan_topic, qos_profile_sensor_data)
    sub("cloud", PointCloud2, a.cloud_topic, qos_profile_sensor_data)
    sub("odom", Odometry, a.odom_topic)
    sub("path", Path, a.path_topic)
    sub("goal", PoseStamped, a.goal_topic)
    pub = node.create_publisher(Twist, a.cmd_topic, 10)
    last = [""]

    def tick():
        ns = node.get_clock().now().nanoseconds
        pub.publish(bridge.step_raw(ns * 1e-9))
        if bridge.last_reason != last[0]:
            node.get_logger().info(f"controller {a.controller}: {bridge.last_reason}")
            last[0] = bridge.last_reason

    node.create_timer(1.0 / a.rate, tick)
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:  # pragma: no cover
        pass
    finally:
        from lidarnav.robot import Command

        pub.publish(M.serialize(M.twist_to_msg(Command(0.0, 0.0))))
        node.destroy_node()
        rclpy.shutdown()


__all__ = ["Bridge", "main"]
