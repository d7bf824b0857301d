"""The ``fusion-*`` controllers: a paper-002 network drives from the camera frame and the VLP-16 sweep alone.

``make_controller("fusion-gated-dropout")`` (after importing this module; the CLI imports it) or
``FusionController(model=NAME|PATH)``. Names: ``fusion-emb``, ``fusion-conemb``, ``fusion-gated``,
``fusion-gated-retrained`` and ``fusion-gated-dropout``, each with the shipped weights of that name under
``lidarnav/learning/weights/`` as its default model (``model=`` any ``model.pt`` of ``lidarnav train fusion``).

Inputs, in ``observation.extra``: ``camera`` — the RGB frame ((120, 160, 3) uint8 as ``Camera.read`` gives it,
or (3, 120, 160)); ``lidar`` — the VLP-16 sweep (a ``Lidar3DScan``: its front 180° is taken as the 1 x 900 x 16
range image) or the range image itself (1, 900, 16) in metres, 0 = no return. Nothing else is used: no pose, no
map, no goal (the paper's network follows the corridor it is in).

Output: the network's differential PWM % (``last_info["pwm"]``, the paper's sign: + = right turn) as
``Command(v, pwm_to_omega(pwm))`` — the steady-state yaw rate it asks for (:mod:`lidarnav.sim.pwm`; the
``PwmActuator`` on the simulator adds the lag), v = 0.5 m/s constant.

Sensor drop-out (the defined fallback, never a crash): a missing or wrong-shaped frame, or one with more than
half of its values non-finite, is fed to the network as that modality *off* (all zeros, as :mod:`.corrupt`'s
``camera_off`` / ``lidar_off``, which NetGatedDropout was trained to survive), ``last_info["fallback"]`` names
it; isolated NaN / inf values become 0 (no return / black pixel). Both modalities gone: ``Command(0, 0)`` and
``last_info["stopped"]``. torch is imported only when a controller is built.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lidarnav.errors import CheckpointError
from lidarnav.planning.base import Goal, Observation, register_controller
from lidarnav.robot import Command

__all__ = ["FUSION_MODELS", "FusionController", "resolve_fusion_weights"]

WEIGHTS_DIR = Path(__file__).resolve().parent.parent / "weights"
FUSION_MODELS = {
    "fusion-emb": "emb",
    "fusion-conemb": "conemb",
    "fusion-gated": "gated",
    "fusion-gated-retrained": "gated",
    "fusion-gated-dropout": "gated_dropout",
}


def resolve_fusion_weights(name_or_path) -> Path:
    s = str(name_or_path)
    if s in FUSION_MODELS:
        p = WEIGHTS_DIR / f"{s}.pt"
        if not p.is_file():
            raise CheckpointError(
                f"shipped model {s!r} is not installed: {p} does not exist; train one with `lidarnav train fusion` "
                "(docs/BENCHMARKS.md, 'Paper 002 fusion') or pass the path of a model.pt"
            )
        return p
    p = Path(s)
    if p.is_dir():
        p = p / "model.pt"
    if not p.is_file():
        raise CheckpointError(f"model {s!r}: neither a fusion weights file nor a shipped model {sorted(FUSION_MODELS)}")
    return p


def _modality(x, shape: tuple[int, ...], alt: tuple[int, ...] | None = None) -> tuple[np.ndarray | None, str]:
    """(raw float32 array in ``shape`` or None, why not)."""
    if x is None:
        return None, "missing"
    if hasattr(x, "range_image") and alt is None:  # a Lidar3DScan
        from lidarnav.learning.fusion.data import front_image

        ri = np.asarray(x.range_image, np.float32)
        if ri.ndim != 2 or ri.shape[0] != shape[2]:
            return None, f"range image of shape {ri.shape}"
        x = front_image(np.where(np.isnan(ri), 0.0, ri))
    try:
        a = np.asarray(x, dtype=np.float32)
    except (TypeError, ValueError):
        return None, f"not an array ({type(x).__name__})"
    if alt is not None and a.shape == alt:
        a = a.transpose(2, 0, 1)
    if a.shape != shape:
        return None, f"shape {a.shape}, expected {shape}"
    bad = ~np.isfinite(a)
    if bad.mean() > 0.5:
        return None, f"{bad.mean():.0%} non-finite"
    if bad.any():
        a = np.where(bad, 0.0, a).astype(np.float32)
    return a, ""


@dataclass(frozen=True)
class FusionControllerConfig:
    model: str = "fusion-gated-dropout"
    arch: str | None = None  # the architecture the weights must hold (None: any)
    v: float = 0.5
    robot: str = "p3dx"
    threads: int | None = 1


class FusionController:
    def __init__(self, config: FusionControllerConfig | None = None, **kw) -> None:
        import torch

        from lidarnav.learning.fusion.models import CAMERA_SHAPE, LIDAR_SHAPE, load_fusion
        from lidarnav.robot import preset

        self.config = c = config or FusionControllerConfig(**kw)
        if c.threads is not None:
            torch.set_num_threads(int(c.threads))
        self.weights = resolve_fusion_weights(c.model)
        self.net, self.stats, self.meta = load_fusion(self.weights, c.arch)
        self._torch = torch
        self._shapes = (CAMERA_SHAPE, LIDAR_SHAPE)
        self.omega_max = preset(c.robot).max_omega
        self.last_info: dict = {}

    def reset(self) -> None:
        self.last_info = {}

    def predict(self, camera: np.ndarray, lidar: np.ndarray) -> float:
        """PWM % for one raw sample (camera (3, 120, 160) 0..255, lidar (1, 900, 16) m)."""
        c, l_ = self.stats.apply(camera[None], lidar[None])
        with self._torch.inference_mode():
            return float(self.net(self._torch.from_numpy(c), self._torch.from_numpy(l_))[0])

    def act(self, observation: Observation, goal: Goal | None = None) -> Command:
        from lidarnav.sim.pwm import pwm_to_omega

        t0 = time.perf_counter()
        ex = observation.extra or {}
        cam_shape, lid_shape = self._shapes
        cam, why_c = _modality(ex.get("camera"), cam_shape, (cam_shape[1], cam_shape[2], 3))
        lid, why_l = _modality(ex.get("lidar"), lid_shape)
        info: dict = {}
        if cam is None and lid is None:
            self.last_info = {"stopped": f"camera {why_c} and lidar {why_l}"}
            return Command(0.0, 0.0)
        if cam is None:
            cam = np.zeros(cam_shape, np.float32)
            info["fallback"] = f"camera off ({why_c})"
        if lid is None:
            lid = np.zeros(lid_shape, np.float32)
            info["fallback"] = f"lidar off ({why_l})"
        pwm = float(np.clip(self.predict(cam, lid), -100.0, 100.0))
        if not np.isfinite(pwm):
            self.last_info = {"stopped": "non-finite network output"}
            return Command(0.0, 0.0)
        info.update(pwm=pwm, control_ms=(time.perf_counter() - t0) * 1e3)
        g = getattr(self.net, "last_gates", None)
        if g is not None:
            info["gates"] = [float(v) for v in g[0]]
        self.last_info = info
        return Command(self.config.v, pwm_to_omega(pwm, self.omega_max))


def _factory(name: str):
    def make(**config) -> FusionController:
        return FusionController(FusionControllerConfig(**{"model": name, **config}))

    make.__doc__ = f"``{name}``: paper 002's {FUSION_MODELS[name]} network (shipped weights {name}.pt by default)."
    return make


for _name in FUSION_MODELS:
    register_controller(_name)(_factory(_name))
