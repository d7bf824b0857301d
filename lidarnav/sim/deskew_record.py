"""Record what a robot's sensors give while it drives and turns — VLP-16 sweeps, an uncalibrated gyro, wheel
odometry — for the deskew parameter selection of paper 001 §3.4 (:mod:`lidarnav.perception.deskew_fit`).

The robot drives at constant speed with a sinusoidal yaw rate (so the yaw rate changes within a few sweeps and a
clock offset between the gyro and the LiDAR shows), integrated at the IMU rate with the robot's limits. The gyro
reads ``(1 + k) (ω + b) + noise`` (``b`` its z bias, ``k`` a scale error: :class:`lidarnav.sensors.Faults`'
``scale``) with its stamps ``δ`` ahead of the LiDAR clock; the wheel odometry reads the speed with its slip
noise. A sweep is cast every ``1 / rate_hz`` with the simulator's column-by-column motion distortion. The truth
(the parameters, the twists the sweeps were cast with, the poses) comes back separately, for evaluation only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.perception.deskew_fit import DeskewSequence
from lidarnav.robot import Command, DiffDrive, RobotState
from lidarnav.sensors import Faults, Imu, ImuConfig, Lidar3D, Lidar3DConfig, Mount, WheelOdometry, packed_for
from lidarnav.world.generators import generate


@dataclass(frozen=True)
class DeskewTruth:
    params: np.ndarray  # (3,) true gyro bias, scale error, time offset
    twists: np.ndarray  # (S, 2) the (v, ω) each sweep was cast with
    poses: np.ndarray  # (S, 3) true base poses at the stamps


def true_params(seed: int) -> np.ndarray:
    """The scenario's gyro bias (0.02–0.06 rad/s), scale error (±1–4 %) and clock offset (10–30 ms), signs drawn."""
    r = np.random.default_rng([seed, 2001])
    sign = np.where(r.random(3) < 0.5, -1.0, 1.0)
    return sign * np.array([r.uniform(0.02, 0.06), r.uniform(0.01, 0.04), r.uniform(0.01, 0.03)])


def record_sequence(
    kind: str = "warehouse",
    seed: int = 0,
    n_sweeps: int = 5,
    robot: str = "p3dx",
    speed: float = 0.9,
    yaw_rate: tuple[float, float, float] = (0.3, 0.6, 1.6),
    imu_rate: float = 200.0,
    lidar_noise: float = 0.01,
    params=None,
    scene=None,
) -> tuple[DeskewSequence, DeskewTruth]:
    """``yaw_rate`` = (mean, amplitude rad/s, period s) of ω(t); ``params`` the true (b, k, δ) (default
    :func:`true_params` of ``seed``); ``scene`` overrides the generated ``kind``."""
    if n_sweeps < 2 or not (imu_rate > 0 and math.isfinite(imu_rate)):
        raise ConfigError(f"record_sequence needs n_sweeps >= 2 and imu_rate > 0, got {n_sweeps}, {imu_rate}")
    scene = scene if scene is not None else generate(kind, seed)
    packed = packed_for(scene)
    drive = DiffDrive(robot)
    p = true_params(seed) if params is None else np.asarray(params, dtype=float)
    b, k, delta = (float(v) for v in p)
    mx, my, mz = drive.config.lidar_mount
    lidar = Lidar3D(Lidar3DConfig(noise_std=lidar_noise, mount=Mount(mx, my, mz, 0.0), seed=seed))
    imu = Imu(ImuConfig(gyro_bias=0.0, gyro_bias_walk=0.0, seed=seed), faults=Faults(scale=1.0 + k))
    imu.bias_gyro[2] = b
    odo = WheelOdometry(robot=drive.config, seed=seed)
    w0, wa, wp = yaw_rate
    dt = 1.0 / imu_rate
    per_sweep = round(imu_rate / lidar.config.rate_hz)
    if abs(per_sweep * dt * lidar.config.rate_hz - 1.0) > 1e-9:
        raise ConfigError(f"imu_rate must be a multiple of the LiDAR rate {lidar.config.rate_hz} Hz, got {imu_rate}")
    x0, y0 = scene.start.center if scene.start is not None else (0.0, 0.0)
    th0 = scene.start_yaw or 0.0
    st = RobotState(x0, y0, th0, v=speed, omega=w0, t=0.0)
    stamps, gz, ot, ov, clouds, tw, poses = [], [], [], [], [], [], []
    for i in range(1, per_sweep * n_sweeps + per_sweep // 2 + 1):
        t = i * dt
        st = drive.step(st, Command(speed, w0 + wa * math.sin(2 * math.pi * t / wp)), dt)
        g = imu.read(packed, 0, st)
        stamps.append(st.t + delta)
        gz.append(float(g.gyro[2]))
        o = odo.read(packed, 0, st)
        ot.append(st.t)
        ov.append(float(o.twist[0]))
        if i % per_sweep == 0 and len(clouds) < n_sweeps:
            clouds.append(lidar.read(packed, 0, st).cloud)
            tw.append((st.v, st.omega))
            poses.append(st.pose())
    seq = DeskewSequence(
        tuple(clouds),
        np.array(stamps),
        np.array(gz),
        np.array(ot),
        np.array(ov),
        (mx, my, mz, 0.0),
        lidar.elevations.copy(),
        lidar.config.n_azimuth,
        1.0 / lidar.config.rate_hz,
    )
    return seq, DeskewTruth(p.copy(), np.array(tw), np.array(poses))
