"""``lidarnav export``: a learned controller's network as ONNX or TorchScript, checked against eager PyTorch.

Examples::

    lidarnav export --model il-cnn-compact --format onnx -o il-cnn-compact.onnx
    lidarnav export --model il-pfeiffer-compact --format torchscript -o pfeiffer.ts --json
    lidarnav eval il --model il-cnn-compact.onnx --episodes 5        # the controller run by onnxruntime

What is written.
- ``onnx``: ``torch.onnx.export(..., dynamo=True)`` (torch 2.13's exporter, which needs ``onnxscript``), a
  dynamic batch axis, inputs ``cloud`` (``(B, P, 3)``, NavCNN) or ``scan`` (``(B, 720)``, PfeifferNet) and
  ``target`` (``(B, 3)``), output ``command`` (``(B, 2)`` = v, ω). The model config and provenance go into the
  file's metadata (:mod:`lidarnav.learning.onnx_net`), so ``ILController(model="FILE.onnx")`` runs it with
  onnxruntime alone (no torch import).
- ``torchscript``: ``torch.jit.script`` of the eval-mode model (``train_il.export_torchscript``, as training
  writes ``model.ts``).

The check. The shipped controller drives one short simulated episode (a held-out world, seed ``>= 10^9``, the
evaluation harness's sensors and realism layer, ``steps`` control steps); the network inputs it built at each
step (the 1080-point cloud with its memory and scan points, or the 720-bin scan, and the relative target) are
recorded. Each recorded input goes through eager PyTorch and through the exported file (onnxruntime on one
thread, or ``torch.jit.load``) at batch 1, as the controller runs; ``max_abs_diff`` is the largest difference
over all outputs. Above ``tolerance`` (default 1e-5) the command fails (exit 1) after printing its JSON.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import logging
import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lidarnav.errors import ConfigError

__all__ = [
    "FORMATS",
    "Recording",
    "compare_exported",
    "export_model",
    "export_onnx",
    "load_recording",
    "record_episode",
    "run_cli",
]

FORMATS = ("onnx", "torchscript")


# ---------------------------------------------------------------------------------------------------------
# recorded inputs
# ---------------------------------------------------------------------------------------------------------
@dataclass
class Recording:
    """One short episode as the controller saw it: the observations (raw VLP-16 clouds copied) and goal, and
    the network inputs / targets / raw outputs of each step that ran the network."""

    episode: dict
    goal: tuple[float, float, float, float]  # x, y, yaw, xy_tolerance
    observations: list = field(default_factory=list)
    inputs: np.ndarray | None = None  # (n, P, 3) or (n, 720) float32
    targets: np.ndarray | None = None  # (n, 3) float32
    raw: np.ndarray | None = None  # (n, 2): the recording controller's (v, ω)

    @property
    def samples(self) -> int:
        return 0 if self.inputs is None else len(self.inputs)

    def goal_object(self):
        from lidarnav.planning.base import Goal

        x, y, yaw, tol = self.goal
        return Goal(x, y, None if math.isnan(yaw) else yaw, xy_tolerance=tol)

    def save(self, path) -> Path:
        """An ``.npz`` with the inputs, targets, raw outputs and the observations (clouds concatenated)."""
        from lidarnav.fileio import atomic_write_bytes

        obs = self.observations
        clouds = [np.asarray(o.extra["cloud"], np.float32) for o in obs]
        arrays = {
            "inputs": self.inputs,
            "targets": self.targets,
            "raw": self.raw,
            "goal": np.asarray(self.goal, np.float64),
            "obs_t": np.asarray([o.t for o in obs], np.float64),
            "obs_pose": np.asarray([o.pose for o in obs], np.float64).reshape(-1, 3),
            "obs_twist": np.asarray([o.twist for o in obs], np.float64).reshape(-1, 2),
            "obs_mount": np.asarray([o.lidar_mount for o in obs], np.float64).reshape(-1, 3),
            "obs_scan_age": np.asarray([o.scan_age for o in obs], np.float64),
            "obs_cloud_len": np.asarray([len(c) for c in clouds], np.int64),
            "obs_clouds": np.concatenate(clouds) if clouds else np.zeros((0, 3), np.float32),
            "episode": np.asarray(json.dumps(self.episode)),
        }
        buf = io.BytesIO()
        np.savez_compressed(buf, **arrays)
        return atomic_write_bytes(path, buf.getvalue())


def load_recording(path) -> Recording:
    """A :meth:`Recording.save` file back (needs numpy only)."""
    from lidarnav.planning.base import Observation

    with np.load(path, allow_pickle=False) as z:
        d = {k: z[k] for k in z.files}
    ends = np.cumsum(d["obs_cloud_len"])
    clouds = np.split(d["obs_clouds"], ends[:-1]) if len(ends) else []
    obs = [
        Observation(
            t=float(d["obs_t"][i]),
            pose=tuple(float(v) for v in d["obs_pose"][i]),
            twist=tuple(float(v) for v in d["obs_twist"][i]),
            lidar_mount=tuple(float(v) for v in d["obs_mount"][i]),
            scan_age=float(d["obs_scan_age"][i]),
            extra={"cloud": clouds[i]},
        )
        for i in range(len(clouds))
    ]
    return Recording(json.loads(str(d["episode"])), tuple(float(v) for v in d["goal"]), obs, d["inputs"],
                     d["targets"], d["raw"])


class _Recorder:
    """A controller wrapper: passes every call to ``inner`` and keeps what it saw and computed."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.rec: Recording | None = None
        self._x: list[np.ndarray] = []
        self._t: list[np.ndarray] = []
        self._raw: list[tuple[float, float]] = []
        forward = inner._forward

        def spy(x, target):
            out = forward(x, target)
            self._x.append(np.array(x, np.float32, copy=True))
            self._t.append(np.asarray(target, np.float32))
            self._raw.append(out)
            return out

        inner._forward = spy

    def reset(self) -> None:
        self.inner.reset()

    def act(self, observation, goal):
        from lidarnav.planning.base import Observation

        cloud = observation.extra.get("cloud")
        xyz = np.array(getattr(cloud, "xyz", cloud), np.float32, copy=True)
        self.rec.observations.append(
            Observation(t=observation.t, pose=tuple(observation.pose), twist=tuple(observation.twist),
                        lidar_mount=tuple(observation.lidar_mount), scan_age=observation.scan_age,
                        extra={"cloud": xyz})
        )
        if not self.rec.goal:
            yaw = float("nan") if goal.yaw is None else float(goal.yaw)
            self.rec.goal = (float(goal.x), float(goal.y), yaw, float(goal.xy_tolerance))
        return self.inner.act(observation, goal)

    def finish(self) -> Recording:
        r = self.rec
        r.inputs = np.stack(self._x) if self._x else None
        r.targets = np.stack(self._t) if self._t else None
        r.raw = np.asarray(self._raw, np.float64).reshape(-1, 2)
        return r


def record_episode(model: str = "il-cnn-compact", steps: int = 30, seed: int = 0, world: str = "office",
                   controller=None) -> Recording:
    """Drive ``steps`` control steps (0.1 s each) of held-out episode 0 of ``world`` (``eval_world_seed(seed, 0)``)
    with the torch controller of ``model`` (or ``controller``), recording its observations and network inputs."""
    from lidarnav.eval.il_eval import ILEvalConfig, build_controller, make_episodes, run_episode
    from lidarnav.learning.train_il import load_weights

    if steps < 1:
        raise ConfigError(f"record_episode: steps must be >= 1, got {steps}")
    if controller is None:
        from lidarnav.learning.il_controller import resolve_weights

        net, _ = load_weights(resolve_weights(model))
        name = "il-cnn" if net.config.kind == "navcnn" else "il-pfeiffer"
        controller = build_controller(name, model, jit=False, stop_at_goal=False)
    cfg = ILEvalConfig(time_base=steps * 0.1 - 0.05, time_per_m=0.0)
    ep = make_episodes([world], 1, seed, cfg)[0]
    rec = _Recorder(controller)
    rec.rec = Recording(
        {"world": world, "world_seed": int(ep.world_seed), "start": list(ep.start), "goal": list(ep.goal),
         "steps": int(steps), "seed": int(seed)},
        (),
    )
    try:
        result = run_episode(ep, rec, cfg)
    finally:
        vars(controller).pop("_forward", None)  # the class's method again
    out = rec.finish()
    out.episode["outcome"] = result["outcome"]
    if out.samples == 0:
        raise ConfigError(f"record_episode: the controller never ran its network in {steps} steps ({result['reason']})")
    return out


# ---------------------------------------------------------------------------------------------------------
# export
# ---------------------------------------------------------------------------------------------------------
def _sha256(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _example(net, batch: int = 2):
    import torch

    c = net.config
    x = torch.zeros(batch, c.input_points, 3) if c.kind == "navcnn" else torch.full((batch, c.n_beams), 5.0)
    return x, torch.zeros(batch, 3)


def export_onnx(net, path, meta: dict) -> dict:
    """Write ``net`` (eval mode) as ONNX with ``meta`` under the ``lidarnav`` metadata key; returns file facts."""
    import onnx
    import torch

    from lidarnav.fileio import atomic_write_bytes
    from lidarnav.learning.onnx_net import META_KEY

    net.eval()
    batch = torch.export.Dim("batch", min=1, max=4096)
    log = logging.getLogger("torch.onnx")  # its registry warns about every absent torchvision operator
    level = log.level
    log.setLevel(logging.ERROR)
    try:
        with contextlib.redirect_stdout(io.StringIO()), warnings.catch_warnings():  # the exporter's progress lines
            warnings.simplefilter("ignore")
            prog = torch.onnx.export(
                net,
                _example(net),
                input_names=[net.input_field, "target"],
                output_names=["command"],
                dynamic_shapes=({0: batch}, {0: batch}),
                dynamo=True,
                external_data=False,
                verbose=False,
            )
    finally:
        log.setLevel(level)
    proto = prog.model_proto
    onnx.helper.set_model_props(proto, {META_KEY: json.dumps(meta, sort_keys=True)})
    onnx.checker.check_model(proto)
    atomic_write_bytes(path, proto.SerializeToString())
    opset = next((o.version for o in proto.opset_import if o.domain in ("", "ai.onnx")), None)
    return {"opset": opset, "exporter": "torch.onnx.export(dynamo=True)"}


def _onnx_meta(name: str, weights: Path, net, meta: dict) -> dict:
    import torch

    from lidarnav.learning.onnx_net import ONNX_FORMAT

    return {
        "format": ONNX_FORMAT,
        "model": name,
        "model_config": net.config.model_dump(mode="json"),
        "input": net.input_field,
        "weights": weights.name,
        "weights_sha256": _sha256(weights),
        "parameters": int(sum(p.numel() for p in net.parameters())),
        "val_mae": meta.get("val_mae"),
        "torch": torch.__version__,
    }


def compare_exported(net, fmt: str, path, inputs: np.ndarray, targets: np.ndarray) -> dict:
    """Eager ``net`` vs the exported file on each recorded input (batch 1): max abs differences."""
    import torch

    eager = np.zeros((len(inputs), 2), np.float64)
    got = np.zeros_like(eager)
    with torch.inference_mode():
        for i in range(len(inputs)):
            eager[i] = net(torch.from_numpy(inputs[i : i + 1]), torch.from_numpy(targets[i : i + 1]))[0].numpy()
    if fmt == "onnx":
        from lidarnav.learning.onnx_net import OnnxNet

        onet = OnnxNet(path, threads=1)
        for i in range(len(inputs)):
            got[i] = onet(inputs[i : i + 1], targets[i : i + 1])[0]
    else:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            ts = torch.jit.load(str(path))
        with torch.inference_mode():
            for i in range(len(inputs)):
                got[i] = ts(torch.from_numpy(inputs[i : i + 1]), torch.from_numpy(targets[i : i + 1]))[0].numpy()
    d = np.abs(eager - got)
    finite = bool(np.isfinite(eager).all() and np.isfinite(got).all())
    return {
        "max_abs_diff": float(d.max()) if finite else float("inf"),
        "max_abs_diff_v": float(d[:, 0].max()) if finite else float("inf"),
        "max_abs_diff_w": float(d[:, 1].max()) if finite else float("inf"),
        "max_abs_output": float(np.abs(eager).max()),
    }


def export_model(model: str, fmt: str, out, steps: int = 30, seed: int = 0, world: str = "office",
                 tolerance: float = 1e-5, recording: Recording | None = None, save_inputs=None) -> dict:
    """Export ``model`` (a shipped name or weights path) to ``out`` and compare it with eager PyTorch on inputs
    recorded from a short simulated episode (or ``recording``). Returns the JSON record (``ok``: within
    ``tolerance``)."""
    import torch

    from lidarnav.learning.il_controller import resolve_weights
    from lidarnav.learning.train_il import export_torchscript, load_weights

    if fmt not in FORMATS:
        raise ConfigError(f"export: format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    if not (tolerance > 0 and math.isfinite(tolerance)):
        raise ConfigError(f"export: tolerance must be finite and > 0, got {tolerance}")
    weights = resolve_weights(model)
    net, meta = load_weights(weights)
    torch.set_num_threads(1)
    if recording is None:
        recording = record_episode(str(model), steps, seed, world)
    if save_inputs is not None:
        recording.save(save_inputs)
    out = Path(out)
    t0 = time.perf_counter()
    info: dict = {}
    if fmt == "onnx":
        info = export_onnx(net, out, _onnx_meta(Path(str(model)).name, weights, net, meta))
    else:
        export_torchscript(net, out)
        info = {"exporter": "torch.jit.script"}
    export_s = time.perf_counter() - t0
    diff = compare_exported(net, fmt, out, recording.inputs, recording.targets)
    rec = {
        "model": str(model),
        "format": fmt,
        "file": str(out),
        "bytes": out.stat().st_size,
        "kind": net.config.kind,
        "weights_sha256": _sha256(weights),
        "inputs": {
            "source": "simulated episode (held-out world), the controller's network inputs at each step",
            **{k: recording.episode[k] for k in ("world", "world_seed", "steps", "seed") if k in recording.episode},
            "samples": recording.samples,
            "shape": list(recording.inputs.shape[1:]),
            "batch": 1,
            **({"saved": str(save_inputs)} if save_inputs is not None else {}),
        },
        **diff,
        "tolerance": tolerance,
        "ok": bool(diff["max_abs_diff"] <= tolerance),
        "export_s": round(export_s, 3),
        **info,
        "torch": torch.__version__,
    }
    if fmt == "onnx":
        import onnxruntime

        rec["onnxruntime"] = onnxruntime.__version__
    return rec


def run_cli(model: str, fmt: str, out, steps: int = 30, seed: int = 0, world: str = "office",
            tolerance: float = 1e-5, save_inputs=None) -> tuple[str, dict]:
    """The text line and the JSON record of ``lidarnav export``."""
    rec = export_model(model, fmt, out, steps, seed, world, tolerance, save_inputs=save_inputs)
    text = (
        f"{rec['file']}: {rec['model']} as {fmt} ({rec['bytes']:,} bytes); vs eager PyTorch on "
        f"{rec['inputs']['samples']} recorded inputs ({rec['inputs']['world']} {rec['inputs']['world_seed']}): "
        f"max |diff| {rec['max_abs_diff']:.3g} (v {rec['max_abs_diff_v']:.3g}, w {rec['max_abs_diff_w']:.3g}) "
        f"{'<=' if rec['ok'] else '>'} {tolerance:g}"
    )
    return text, rec
