"""A learned controller's network from an ONNX file, run by onnxruntime alone (no torch import).

``lidarnav export --model NAME --format onnx -o FILE`` (:mod:`lidarnav.learning.export`) writes the network with
its architecture in the file's metadata (key ``lidarnav``: the model's full ``model_config``, its kind, the source
weights and their sha256, the torch version that exported it). :class:`OnnxNet` reads that back, so the controller
(``ILController(model="FILE.onnx")``, backend ``onnx``) does the same preprocessing, memory and scan points as the
torch one; the graph itself cleans NaN / inf and scales its inputs exactly as ``NavCNN`` / ``PfeifferNet`` do.

Needs only ``onnxruntime`` (``pip install 'lidarnav[onnx]'``).
"""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from lidarnav.errors import CheckpointError, ConfigError

__all__ = ["META_KEY", "ONNX_FORMAT", "OnnxNet", "read_meta"]

META_KEY = "lidarnav"
ONNX_FORMAT = "lidarnav-il-onnx/1"
# fields the controller reads from the model config, per kind
_NEEDED = {
    "navcnn": ("n_points", "memory_points", "memory_steps", "memory_radius", "memory_slope", "memory_margin",
               "scan_points", "scan_range", "scan_z"),
    "pfeiffer": ("n_beams",),
}


def _session(path: Path, threads: int | None):
    try:
        import onnxruntime as ort
    except ModuleNotFoundError as e:  # pragma: no cover - an install without the extra
        raise ConfigError(f"{path}: running an ONNX controller needs onnxruntime: pip install 'lidarnav[onnx]'") from e
    so = ort.SessionOptions()
    if threads:
        so.intra_op_num_threads = int(threads)
        so.inter_op_num_threads = 1
    try:
        return ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
    except Exception as e:  # onnxruntime raises its own exception types for unreadable / invalid files
        raise CheckpointError(f"{path}: onnxruntime cannot load it: {e}") from e


def read_meta(session, path) -> dict:
    """The ``lidarnav`` metadata of an exported file (checked: format, kind, the fields the controller needs)."""
    props = session.get_modelmeta().custom_metadata_map
    if META_KEY not in props:
        raise CheckpointError(f"{path}: no {META_KEY!r} metadata: not written by `lidarnav export --format onnx`")
    try:
        meta = json.loads(props[META_KEY])
    except json.JSONDecodeError as e:
        raise CheckpointError(f"{path}: unreadable {META_KEY!r} metadata: {e}") from e
    if meta.get("format") != ONNX_FORMAT:
        raise CheckpointError(f"{path}: metadata format {meta.get('format')!r}, expected {ONNX_FORMAT!r}")
    cfg = meta.get("model_config") or {}
    kind = cfg.get("kind")
    if kind not in _NEEDED:
        raise CheckpointError(f"{path}: model kind {kind!r}, expected one of {sorted(_NEEDED)}")
    missing = [k for k in _NEEDED[kind] if k not in cfg]
    if missing:
        raise CheckpointError(f"{path}: model_config lacks {', '.join(missing)}")
    return meta


class OnnxNet:
    """``net(x (B, ...) float32, target (B, 3) float32) -> (B, 2)`` numpy, through onnxruntime.

    ``config`` is the exported model config as attributes (what ``ILController`` reads: ``kind``, ``n_points``,
    ``memory_*``, ``scan_*``, ``n_beams``); ``meta`` the whole metadata dict; ``input_points`` as
    ``NavCNNConfig.input_points``."""

    def __init__(self, path, threads: int | None = 1) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise CheckpointError(f"ONNX model {str(path)!r} does not exist")
        self.session = _session(self.path, threads)
        self.meta = read_meta(self.session, self.path)
        self.meta["model_kind"] = self.meta["model_config"]["kind"]
        self.config = SimpleNamespace(**self.meta["model_config"])
        if self.config.kind == "navcnn":
            self.config.input_points = self.config.n_points + self.config.memory_points + self.config.scan_points
        ins = self.session.get_inputs()
        if len(ins) != 2:
            raise CheckpointError(f"{self.path}: the graph has {len(ins)} inputs, expected 2 (input, target)")
        self._inputs = (ins[0].name, ins[1].name)
        self._output = self.session.get_outputs()[0].name

    def __call__(self, x: np.ndarray, target: np.ndarray) -> np.ndarray:
        feed = {
            self._inputs[0]: np.ascontiguousarray(x, dtype=np.float32),
            self._inputs[1]: np.ascontiguousarray(target, dtype=np.float32),
        }
        return self.session.run([self._output], feed)[0]
