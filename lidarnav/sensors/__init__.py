"""Sensors: ray-casting kernels, Lidar2D, Lidar3D (VLP-16 profile), Camera, PanTiltCamera, DepthCamera (D435i-like),
Imu, WheelOdometry, faults."""

from lidarnav.sensors.base import Faults, Mount, Sensor
from lidarnav.sensors.camera import Camera, CameraConfig
from lidarnav.sensors.depth import DepthCamera, DepthCameraConfig, DepthFrame
from lidarnav.sensors.lidar import (
    VLP16,
    LaserScan,
    Lidar2D,
    Lidar2DConfig,
    Lidar3D,
    Lidar3DConfig,
    Lidar3DScan,
)
from lidarnav.sensors.pantilt import PanTiltCamera, PanTiltConfig
from lidarnav.sensors.proprio import (
    Imu,
    ImuConfig,
    ImuReading,
    OdometryReading,
    WheelOdometry,
    WheelOdometryConfig,
)
from lidarnav.sensors.raycast import PackedScenes, cast_rays, packed_for

__all__ = [
    "VLP16",
    "Camera",
    "CameraConfig",
    "DepthCamera",
    "DepthCameraConfig",
    "DepthFrame",
    "Faults",
    "Imu",
    "ImuConfig",
    "ImuReading",
    "LaserScan",
    "Lidar2D",
    "Lidar2DConfig",
    "Lidar3D",
    "PanTiltCamera",
    "PanTiltConfig",
    "Lidar3DConfig",
    "Lidar3DScan",
    "Mount",
    "OdometryReading",
    "PackedScenes",
    "Sensor",
    "WheelOdometry",
    "WheelOdometryConfig",
    "cast_rays",
    "packed_for",
]
