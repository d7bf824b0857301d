"""Learned controllers of paper 000: ``il-cnn`` (``NavCNN`` on the 3D cloud) and ``il-pfeiffer`` (ref. [17]'s
``PfeifferNet`` on a 360° scan), both behind the one ``Controller`` protocol.

``make_controller("il-cnn", model="il-cnn-compact")`` (after ``import lidarnav.learning.il_controller``) or
``ILController(model=PATH)``. ``model`` is a weights file (``best.pt`` with its ``best.json`` beside it, or a
``last.pt`` checkpoint) or the name of a shipped model, a file under ``lidarnav/learning/weights/``.

Backends. ``backend="torch"`` (the default for weights) runs the network in PyTorch; ``backend="onnx"`` (the
default for a ``.onnx`` model file, made by ``lidarnav export --format onnx``) runs the exported graph in
onnxruntime and never imports torch (:mod:`lidarnav.learning.onnx_net`): the same preprocessing, memory and
safety rules, the architecture read from the file's metadata. This module imports torch only when a torch
controller is built.

Inputs. ``Observation`` has no 3D point cloud field, so the cloud travels in ``observation.extra``:

- ``extra["cloud"]``: the raw VLP-16 sweep in the LiDAR frame — a ``PointCloud``, a ``Lidar3DScan`` or an
  ``(N, 3)`` array — exactly what the demonstrations were recorded from (``lidarnav.learning.expert``).
  ``il-cnn`` runs the ``paper000`` perception preset on it (crop box, random sample to 1080 points);
  ``extra["cloud_preprocessed"] = True`` says it is already the 1080 x 3 model input.
  ``il-pfeiffer`` bins it into the dataset's 720-bin scan (``scan_from_cloud`` with the dataset's z band and
  range limit); without a cloud it uses ``observation.scan`` (a 2D ``LaserScan``, rotated by the mount yaw and
  reduced to the same 720 bins, no return = the dataset's maximum range).
- A model with memory (``memory_points`` > 0, :mod:`lidarnav.learning.memory`) appends to the 1080 points the
  remembered points of its last inputs, moved by the change of ``observation.pose`` (composed with
  ``observation.lidar_mount``); call ``reset()`` between episodes (a time stamp going back also clears it).
- A model with scan points (``scan_points`` > 0, :mod:`lidarnav.learning.scan_points`) appends, after the memory,
  the planar scan of the whole sweep as points; with a preprocessed cloud the caller passes that scan as
  ``extra["scan_bins"]`` (the dataset's 720 bins, what DAgger collection does), else the robot stops and says so.
  ``il-pfeiffer`` uses ``extra["scan_bins"]`` too when given.
- ``extra["cloud_age"]`` (s, default 0) — like ``scan_age``, too old (> ``max_input_age``) stops the robot.

Each step: C_d by eq. 2 (``relative_target``) from the pose estimate to the goal (a goal without a yaw gets the
bearing from the robot to the goal, as the expert's stops carry the bearing of the leg that reaches them),
one batch-1 forward pass under ``torch.inference_mode()``, the output clamped to the robot's limits.
Safety: a missing or stale input, a non-finite pose or a non-finite network output gives ``Command(0, 0)``,
with the reason in ``last_info["stopped"]``; NaN / inf inside the cloud or scan are cleaned by the model itself.
Within ``goal.xy_tolerance`` of the goal the controller stops (``stop_at_goal``).

``threads`` (default 1) calls ``torch.set_num_threads`` once, when the controller is built: torch's thread count
is process-wide (onnx backend: the session's ``intra_op_num_threads``). Measured: one step (preprocessing +
inference) on a raw VLP-16 sweep is a few ms (see
``tests/test_il_controller.py`` and the report of issue 6).
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lidarnav.errors import CheckpointError, ConfigError
from lidarnav.geometry import Pose2, relative_target
from lidarnav.learning.dataset import SCAN_BINS
from lidarnav.planning.base import Goal, Observation, register_controller
from lidarnav.robot import Command, RobotConfig
from lidarnav.robot import preset as robot_preset

__all__ = ["SHIPPED_MODELS", "WEIGHTS_DIR", "ILController", "ILControllerConfig", "resolve_weights"]

WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"
# shipped model name -> weights file in WEIGHTS_DIR (each with its .json beside it)
SHIPPED_MODELS: dict[str, str] = {
    "il-cnn-compact": "il-cnn-compact.pt",
    "il-cnn-memory": "il-cnn-memory.pt",  # compact + short-term memory (lidarnav.learning.memory)
    "il-cnn-scan": "il-cnn-scan.pt",  # paper size + memory + the planar scan as points (lidarnav.learning.scan_points)
    "il-cnn-paper": "il-cnn-paper.pt",
    "il-pfeiffer-compact": "il-pfeiffer-compact.pt",
    "il-pfeiffer-paper": "il-pfeiffer-paper.pt",
}


def resolve_weights(name_or_path) -> Path:
    """A weights path from a path or a shipped model name; ``CheckpointError`` saying what is missing."""
    s = str(name_or_path)
    if s in SHIPPED_MODELS:
        p = WEIGHTS_DIR / SHIPPED_MODELS[s]
        if not p.is_file():
            raise CheckpointError(
                f"shipped model {s!r} is not installed: {p} does not exist. Train one "
                f"(lidarnav train il --config configs/il/compact.yaml) and copy its best.pt and best.json to "
                f"{p.with_suffix('')}.pt / .json, or pass the path of a best.pt"
            )
        return p
    p = Path(s)
    if p.is_dir():
        p = p / "best.pt"
    if not p.is_file():
        raise CheckpointError(f"model {s!r}: neither a weights file nor a shipped model {sorted(SHIPPED_MODELS)}")
    return p


@dataclass(frozen=True)
class ILControllerConfig:
    """``model``: path or shipped name; ``kind`` the architecture it must hold (None = whatever it holds)."""

    model: str = "il-cnn-compact"
    kind: str | None = "navcnn"
    robot: str | RobotConfig = "p3dx"
    threads: int | None = 1
    max_input_age: float = 0.5  # s: an older cloud / scan stops the robot
    stop_at_goal: bool = True
    pipeline: str = "paper000"  # perception preset (or YAML) that makes the 1080 x 3 input from a raw sweep
    jit: bool = True  # run a frozen TorchScript copy of the network (~25 % faster at batch 1)
    backend: str | None = None  # "torch" | "onnx"; None: "onnx" for a .onnx model file, else "torch"

    def __post_init__(self) -> None:
        if self.backend not in (None, "torch", "onnx"):
            raise ConfigError(f"ILControllerConfig.backend must be 'torch', 'onnx' or None, got {self.backend!r}")
        if self.kind not in (None, "navcnn", "pfeiffer"):
            raise ConfigError(f"ILControllerConfig.kind must be 'navcnn', 'pfeiffer' or None, got {self.kind!r}")
        if self.threads is not None and self.threads < 1:
            raise ConfigError(f"ILControllerConfig.threads must be >= 1 or None, got {self.threads}")
        if not self.max_input_age > 0:
            raise ConfigError(f"ILControllerConfig.max_input_age must be > 0, got {self.max_input_age}")


class ILController:
    """A trained ``NavCNN`` or ``PfeifferNet`` as a ``Controller`` (see the module docstring)."""

    def __init__(self, config: ILControllerConfig | None = None, model_object=None, **kw):
        if config is not None and kw:
            raise ConfigError("ILController: pass either a config or keyword fields, not both")
        self.config = c = config or ILControllerConfig(**kw)
        self.robot = robot_preset(c.robot) if isinstance(c.robot, str) else c.robot
        self.weights_path: Path | None = None
        onnx_file = model_object is None and str(c.model).lower().endswith(".onnx")
        self.backend = c.backend or ("onnx" if onnx_file else "torch")
        self._torch = None
        if self.backend == "onnx":
            if model_object is not None:
                raise ConfigError("ILController: backend 'onnx' runs an exported .onnx file, not a model object")
            from lidarnav.learning.onnx_net import OnnxNet

            self.weights_path = Path(str(c.model))
            self._net = OnnxNet(self.weights_path, threads=c.threads)
            self.model, self.meta = self._net, self._net.meta
        else:
            import torch

            self._torch = torch
            if c.threads:
                torch.set_num_threads(c.threads)
            if model_object is not None:
                self.model, self.meta = model_object.eval(), {"model_kind": model_object.config.kind}
            else:
                from lidarnav.learning.train_il import load_weights

                self.weights_path = resolve_weights(c.model)
                self.model, self.meta = load_weights(self.weights_path, expect_kind=c.kind)
            self._net = self.model
            if c.jit:
                from lidarnav.learning.train_il import script_model

                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", DeprecationWarning)
                    self._net = torch.jit.freeze(script_model(self.model))
        self.kind = self.model.config.kind
        if c.kind is not None and self.kind != c.kind:
            raise CheckpointError(f"ILController: model holds a {self.kind!r} network, expected {c.kind!r}")
        self._pipeline = None
        self._memory = None
        if self.kind == "navcnn":
            from lidarnav.learning.memory import MemoryBuffer, MemoryConfig
            from lidarnav.perception.pipeline import Pipeline

            self._pipeline = Pipeline.resolve(c.pipeline)
            mem = MemoryConfig.from_model(self.model.config)
            self._memory = MemoryBuffer(mem) if mem is not None else None
        self.last_info: dict = {}

    # -- protocol -----------------------------------------------------------------------------------------
    def reset(self) -> None:
        self.last_info = {}
        if self._memory is not None:
            self._memory.reset()

    def act(self, observation: Observation, goal: Goal) -> Command:
        t0 = time.perf_counter()
        pose = tuple(float(p) for p in observation.pose)
        if len(pose) != 3 or not all(math.isfinite(p) for p in pose):
            return self._stop(f"non-finite pose {pose!r}", t0)
        x, problem = self._input(observation)
        if problem:
            return self._stop(problem, t0)
        yaw = goal.yaw if goal.yaw is not None else math.atan2(goal.y - pose[1], goal.x - pose[0])
        target = relative_target(Pose2(*pose), Pose2(goal.x, goal.y, yaw))
        if self.config.stop_at_goal and math.hypot(target[0], target[1]) <= goal.xy_tolerance:
            return self._stop("goal reached", t0)
        v, w = self._forward(x, target)
        if not (math.isfinite(v) and math.isfinite(w)):
            return self._stop(f"non-finite network output ({v}, {w})", t0)
        r = self.robot
        cmd = Command(min(max(v, r.min_v), r.max_v), min(max(w, -r.max_omega), r.max_omega))
        self.last_info = {"raw": (v, w), "target": target, "ms": (time.perf_counter() - t0) * 1e3}
        return cmd

    def _forward(self, x: np.ndarray, target) -> tuple[float, float]:
        """One batch-1 pass of the network on the model input ``x`` and the relative target: raw (v, ω)."""
        t = np.asarray([target], dtype=np.float32)
        torch = self._torch
        if torch is None:  # onnx backend
            out = self._net(x[None], t)[0]
        else:
            with torch.inference_mode():
                out = self._net(torch.from_numpy(x)[None], torch.from_numpy(t))[0]
        return float(out[0]), float(out[1])

    # -- inputs ---------------------------------------------------------------------------------------------
    def _input(self, obs: Observation) -> tuple[np.ndarray | None, str | None]:
        extra = obs.extra or {}
        cloud = extra.get("cloud")
        if cloud is not None:
            age = extra.get("cloud_age", 0.0)
            if not (isinstance(age, int | float) and math.isfinite(age) and age <= self.config.max_input_age):
                return None, f"stale or bad cloud age {age!r} (max_input_age {self.config.max_input_age})"
            xyz = _cloud_xyz(cloud)
            if xyz is None:
                return None, f"observation.extra['cloud'] of type {type(cloud).__name__} is not a point cloud"
            preprocessed = bool(extra.get("cloud_preprocessed", False))
            scan = extra.get("scan_bins")
            if scan is not None:
                scan = np.asarray(scan, np.float32)
                if scan.shape != (SCAN_BINS,):
                    return None, f"observation.extra['scan_bins'] has shape {scan.shape}, expected ({SCAN_BINS},)"
            if self.kind == "navcnn":
                x, problem = self._cloud_input(xyz, preprocessed)
                if x is None:
                    return x, problem
                if self._memory is not None:
                    x = self._with_memory(x, obs)
                n_scan = self.model.config.scan_points
                if n_scan:
                    if scan is None and preprocessed:
                        return None, ("this il-cnn reads the scan of the whole sweep: pass the raw sweep or "
                                      "observation.extra['scan_bins'] with a preprocessed cloud")
                    from lidarnav.learning.scan_points import scan_points

                    scan = scan if scan is not None else self._scan_from_cloud(xyz, SCAN_BINS)
                    c = self.model.config
                    x = np.concatenate([x, scan_points(scan, n_scan, c.scan_range, c.scan_z)], axis=0)
                return x, None
            if scan is not None and self.model.config.n_beams == SCAN_BINS:
                return scan, None
            return self._scan_from_cloud(xyz), None
        if self.kind == "navcnn":
            return None, "no 3D cloud: il-cnn needs observation.extra['cloud']"
        return self._scan_from_laserscan(obs)

    def _cloud_input(self, xyz: np.ndarray, preprocessed: bool) -> tuple[np.ndarray | None, str | None]:
        n = self.model.config.n_points
        if not preprocessed:
            from lidarnav.pointcloud import PointCloud

            xyz = self._pipeline(PointCloud(xyz)).xyz
        if xyz.shape != (n, 3):
            return None, f"cloud has {xyz.shape[0]} points after preprocessing, the model needs {n} (empty crop box?)"
        return np.ascontiguousarray(xyz, dtype=np.float32), None

    def _with_memory(self, x: np.ndarray, obs: Observation) -> np.ndarray:
        """The current input followed by the memory points (``lidarnav.learning.memory``), then remember it."""
        from lidarnav.learning.memory import lidar_poses

        lp = lidar_poses(np.asarray(obs.pose, np.float64), obs.lidar_mount)[0]
        mem = self._memory.step(float(obs.t), x, lp)
        return np.ascontiguousarray(np.concatenate([x, mem], axis=0), dtype=np.float32)

    def _scan_from_cloud(self, xyz: np.ndarray, n_beams: int | None = None) -> np.ndarray:
        """The dataset's planar scan (``dataset.planar_scan``, as the expert records it) of the sweep ``xyz``."""
        from lidarnav.learning.dataset import planar_scan
        from lidarnav.pointcloud import PointCloud

        ok = np.isfinite(xyz).all(axis=1)
        return planar_scan(PointCloud(xyz[ok]), n_bins=n_beams or self.model.config.n_beams)

    def _scan_from_laserscan(self, obs: Observation) -> tuple[np.ndarray | None, str | None]:
        from lidarnav.learning.dataset import SCAN_RANGE_MAX
        from lidarnav.perception.projection import bin_ranges

        scan = obs.scan
        if scan is None or not (hasattr(scan, "ranges") and hasattr(scan, "angles")):
            return None, "no scan and no cloud: il-pfeiffer needs observation.scan or observation.extra['cloud']"
        age = obs.scan_age
        if not (isinstance(age, int | float) and math.isfinite(age) and age <= self.config.max_input_age):
            return None, f"stale or bad scan age {age!r} (max_input_age {self.config.max_input_age})"
        r = np.asarray(scan.ranges, np.float64).ravel()
        a = np.asarray(scan.angles, np.float64).ravel() + float(obs.lidar_mount[2])
        if r.shape != a.shape:
            return None, f"scan has {r.size} ranges but {a.size} angles"
        r = np.where(np.isnan(r), np.inf, r)  # NaN beams read as no return
        out = bin_ranges(r, a, self.model.config.n_beams, 2 * math.pi, 0.0)
        return np.minimum(np.where(np.isfinite(out), out, SCAN_RANGE_MAX), SCAN_RANGE_MAX).astype(np.float32), None

    def _stop(self, reason: str, t0: float) -> Command:
        self.last_info = {"stopped": reason, "ms": (time.perf_counter() - t0) * 1e3}
        return Command(0.0, 0.0)


def _cloud_xyz(cloud) -> np.ndarray | None:
    if hasattr(cloud, "cloud") and hasattr(cloud.cloud, "xyz"):  # Lidar3DScan
        cloud = cloud.cloud
    xyz = getattr(cloud, "xyz", cloud)
    try:
        xyz = np.asarray(xyz, dtype=np.float32)
    except (TypeError, ValueError):
        return None
    return xyz if xyz.ndim == 2 and xyz.shape[1] == 3 else None


@register_controller("il-cnn")
def make_il_cnn(**config) -> ILController:
    """``il-cnn``: paper 000's NavCNN; ``model`` defaults to the shipped ``il-cnn-compact``."""
    return ILController(ILControllerConfig(**{"model": "il-cnn-compact", "kind": "navcnn", **config}))


@register_controller("il-pfeiffer")
def make_il_pfeiffer(**config) -> ILController:
    """``il-pfeiffer``: ref. [17]'s scan CNN; ``model`` defaults to the shipped ``il-pfeiffer-compact``."""
    return ILController(ILControllerConfig(**{"model": "il-pfeiffer-compact", "kind": "pfeiffer", **config}))
