"""Training of the paper-002 fusion networks: Huber loss (δ = 1, PWM % units), Adagrad (lr 0.01), no biases.

:func:`train_fusion` trains one network on a ``lidarnav dataset fusion`` directory: the normalisation statistics
are fitted on that training set (per channel, zero mean / unit std, §5.2) and saved with the weights; each epoch
visits every sample once in a seeded random order, in mini-batches (``batch``, 32).

§5.2's **two-stage retraining** of NetGated: stage one is an ordinary run (clean data); stage two continues from
its weights and its Adagrad state (``init``; ``optim.pt`` beside it; the statistics kept) with
``corrupt_fraction`` = 0.6 of every epoch's samples corrupted,
half of them with the camera off and half with the LiDAR off (:mod:`.corrupt`'s ``camera_off`` /
``lidar_off``, applied to the raw frames exactly as in evaluation). NetGatedDropout needs no second stage.

Threads: ``threads`` (1) calls ``torch.set_num_threads``. Everything is seeded (``seed``): order, corruption picks,
initial weights; bit-identical reruns need the same torch build and thread count.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from lidarnav.errors import ConfigError

__all__ = ["FusionTrainConfig", "train_fusion"]


@dataclass(frozen=True)
class FusionTrainConfig:
    data: str = "out/fusion/train"
    arch: str = "gated_dropout"
    size: str = "paper"
    epochs: int = 5
    batch: int = 32
    lr: float = 0.01
    huber_delta: float = 1.0
    seed: int = 0
    threads: int = 1
    init: str | None = None  # weights to continue from (stage two of §5.2)
    corrupt_fraction: float = 0.0  # of each epoch's samples: half camera_off, half lidar_off
    limit: int | None = None  # use only the first N samples (smoke runs)

    def __post_init__(self) -> None:
        if self.epochs < 1 or self.batch < 1 or not self.lr > 0 or not self.huber_delta > 0:
            raise ConfigError(f"FusionTrainConfig: epochs, batch >= 1 and lr, huber_delta > 0 needed: {self}")
        if not 0.0 <= self.corrupt_fraction <= 1.0:
            raise ConfigError(f"FusionTrainConfig.corrupt_fraction must be in [0, 1], got {self.corrupt_fraction}")


def batch_tensors(stats, camera: np.ndarray, lidar: np.ndarray, idx: np.ndarray, corrupt_names=None, rngs=None):
    """Normalised float tensors of samples ``idx`` (raw arrays), each corrupted first by its condition (or None)."""
    import torch

    from lidarnav.learning.fusion import corrupt

    cam = camera[idx].astype(np.float32)
    lid = lidar[idx].astype(np.float32)
    if corrupt_names is not None:
        for k, name in enumerate(corrupt_names):
            if name is not None and name != "clean":
                cam[k], lid[k] = corrupt.apply(name, cam[k], lid[k], rngs[k])
    c, l_ = stats.apply(cam, lid)
    return torch.from_numpy(c), torch.from_numpy(l_)


def _load_optim(path: Path):
    """(epoch or None, Adagrad state dict, torch RNG state or None) of an ``optim.pt`` (tagged since resume)."""
    import torch

    obj = torch.load(path, map_location="cpu", weights_only=True)
    if isinstance(obj, dict) and {"epoch", "state"} <= set(obj):
        return int(obj["epoch"]), obj["state"], obj.get("torch_rng")
    return None, obj, None


def _resume_point(cfg: FusionTrainConfig, out: Path):
    """(model, stats, meta, optimiser state, torch RNG state) of the run in ``out`` to continue, checked against
    ``cfg``."""
    from lidarnav.errors import CheckpointError
    from lidarnav.learning.fusion.models import load_fusion
    from lidarnav.learning.train_il import _torch_load

    mp, op = out / "model.pt", out / "optim.pt"
    if not mp.is_file() or not op.is_file():
        raise CheckpointError(f"{out}: nothing to resume (model.pt and optim.pt of a run are needed)")
    model, stats, meta = load_fusion(mp)
    was = dict(meta.get("train_config") or {})
    now = asdict(cfg)
    diff = sorted(k for k in set(was) | set(now) if k != "epochs" and was.get(k) != now.get(k))
    if diff:
        raise CheckpointError(f"{out}: the run there was trained with other settings ({', '.join(diff)}: "
                              f"{[was.get(k) for k in diff]} there, {[now.get(k) for k in diff]} now)")
    e_pt = _torch_load(mp).get("epochs_total")
    e_opt, state, torch_rng = _load_optim(op)
    e_json = int(meta.get("epochs_total", -1))
    if not (e_pt == e_json == e_opt) or "rng_state" not in meta:
        raise CheckpointError(f"{out}: weights of epoch {e_pt}, metadata of epoch {e_json}, optimiser state of epoch "
                              f"{e_opt}: the run was cut between its writes (or predates resume); continue it with "
                              f"--init {mp} instead")
    return model, stats, meta, state, torch_rng


def train_fusion(config: FusionTrainConfig, out, log=print, resume: bool = False) -> dict:
    """Train, write ``out/model.pt`` + ``model.json`` (config, stats, per-epoch metrics, provenance); the summary.
    ``resume``: continue the run in ``out`` (same settings; ``epochs`` may grow) from its last finished epoch — its
    weights, Adagrad state and random stream — so the result equals an uninterrupted run's."""
    import torch

    from lidarnav.learning.fusion.data import load_fusion_data
    from lidarnav.learning.fusion.models import FusionConfig, FusionNet, Normalizer, load_fusion

    cfg = config
    out = Path(out)
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    data = load_fusion_data(cfg.data, cfg.limit)
    cam, lid, y = data["camera"], data["lidar"], data["pwm"].astype(np.float32)
    n = int(y.shape[0])
    if n == 0:
        raise ConfigError(f"{cfg.data}: no samples")
    resumed = None
    if resume and (out / "model.pt").is_file():
        resumed = _resume_point(cfg, out)
    if resumed is not None:
        model, stats, meta0, _, _ = resumed
        epochs_before = int(meta0["epochs_total"]) - len(meta0["history"])
    elif cfg.init:
        model, stats, init_meta = load_fusion(cfg.init)
        if (model.config.arch, model.config.size) != (cfg.arch, cfg.size):
            raise ConfigError(
                f"init {cfg.init} holds {model.config.arch}/{model.config.size}, not {cfg.arch}/{cfg.size}"
            )
        epochs_before = int(init_meta.get("epochs_total", 0))
    else:
        model = FusionNet(FusionConfig(arch=cfg.arch, size=cfg.size))
        stats = Normalizer.fit(cam, lid)
        epochs_before = 0
    model.train()
    opt = torch.optim.Adagrad(model.parameters(), lr=cfg.lr)
    optim_state = "fresh"
    rng = np.random.default_rng(cfg.seed)
    history: list = []
    done = 0
    if resumed is not None:
        opt.load_state_dict(resumed[3])
        optim_state = resumed[2].get("optimizer_state", "fresh")
        rng.bit_generator.state = resumed[2]["rng_state"]
        if resumed[4] is not None:  # the gate dropout's draws continue too
            torch.set_rng_state(resumed[4])
        history = list(resumed[2]["history"])
        done = len(history)
        log(f"resuming {out} after epoch {epochs_before + done}")
    elif cfg.init:
        # continue the optimiser too: a fresh Adagrad restarts at the full lr 0.01 with empty squared-gradient
        # sums and wrecks the weights it continues from (measured: docs/BENCHMARKS.md, paper 002)
        op = Path(cfg.init).with_name("optim.pt")
        if op.is_file():
            opt.load_state_dict(_load_optim(op)[1])
            optim_state = str(op)
        else:
            log(f"warning: {op} not found: Adagrad restarts from empty accumulators")
    loss_fn = torch.nn.HuberLoss(delta=cfg.huber_delta)
    t_all = time.perf_counter()
    for ep in range(done, cfg.epochs):
        t0 = time.perf_counter()
        order = rng.permutation(n)
        names: list[str | None] = [None] * n
        if cfg.corrupt_fraction > 0:
            k = int(round(cfg.corrupt_fraction * n))
            pick = rng.permutation(n)[:k]
            for j, i in enumerate(pick):
                names[i] = "camera_off" if j < k // 2 else "lidar_off"
        tot, seen = 0.0, 0
        for b in range(0, n, cfg.batch):
            idx = order[b : b + cfg.batch]
            c, l_ = batch_tensors(stats, cam, lid, idx, [names[i] for i in idx], [rng] * len(idx))
            pred = model(c, l_)
            loss = loss_fn(pred, torch.from_numpy(y[idx]))
            opt.zero_grad()
            loss.backward()
            opt.step()
            lv = float(loss.detach())
            if not math.isfinite(lv):
                raise ConfigError(f"training diverged at epoch {ep}, batch {b // cfg.batch} (loss {lv})")
            tot += lv * len(idx)
            seen += len(idx)
        dt = time.perf_counter() - t0
        history.append(
            {
                "epoch": epochs_before + ep + 1,
                "loss": tot / seen,
                "wall_s": round(dt, 1),
                "samples_per_s": round(seen / dt, 1),
            }
        )
        log(f"epoch {epochs_before + ep + 1}: huber {tot / seen:.3f}  {seen / dt:.1f} samples/s")
        # the weights after every epoch: a run cut short leaves its last finished epoch ("finished": false)
        model.eval()
        # the optimiser first, the weights and their metadata (with the random stream) after: each tagged with
        # the epoch, so a run cut between the writes is seen as such by resume
        _save_optim(opt, out, epochs_before + ep + 1)
        _save(
            model, stats, cfg, data, n, epochs_before + ep + 1, history, t_all, out, ep + 1 == cfg.epochs, optim_state,
            rng.bit_generator.state,
        )
        model.train()
    model.eval()
    if not history:
        raise ConfigError(f"{out}: nothing trained (epochs {cfg.epochs})")
    return {
        "resumed_after": (epochs_before + done) if resumed is not None else None,
        "out": str(Path(out) / "model.pt"),
        "dataset_samples": n,
        "epochs_total": epochs_before + cfg.epochs,
        "wall_s": round(time.perf_counter() - t_all, 1),
        "final_loss": history[-1]["loss"],
        "samples_per_s": history[-1]["samples_per_s"],
    }


def _save_optim(opt, out, epoch: int) -> None:
    import io

    import torch

    from lidarnav.fileio import atomic_write_bytes

    Path(out).mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    torch.save({"epoch": int(epoch), "state": opt.state_dict(), "torch_rng": torch.get_rng_state()}, buf)
    atomic_write_bytes(Path(out) / "optim.pt", buf.getvalue())


def _save(
    model,
    stats,
    cfg: FusionTrainConfig,
    data,
    n: int,
    epochs_total: int,
    history: list,
    t_all: float,
    out,
    finished: bool,
    optim_state: str = "fresh",
    rng_state: dict | None = None,
) -> None:
    import torch

    from lidarnav.learning.fusion.models import save_fusion

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    meta = {
        "train_config": asdict(cfg),
        "command": " ".join(["lidarnav", *sys.argv[1:]]) if Path(sys.argv[0]).name == "lidarnav" else None,
        "dataset_samples": n,
        "dataset_manifest_sha256": str(data["manifest_sha256"]),
        "epochs_total": epochs_total,
        "finished": finished,
        "history": list(history),
        "parameters": sum(p.numel() for p in model.parameters()),
        "wall_s": round(time.perf_counter() - t_all, 1),
        "torch": torch.__version__,
        "optimizer_state": optim_state,
        "rng_state": rng_state,
    }
    if cfg.init:
        meta["init"] = str(cfg.init)
    save_fusion(out / "model.pt", model, stats, meta)
