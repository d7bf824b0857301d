"""``lidarnav dataset collect``: expert tours over many worlds, one task per (world kind, world seed).

Tasks run on Ray (a local ``ray.init(num_cpus=workers)`` by default, ``ray_address`` for a cluster) or, with
``use_ray=False``, one after another in this process. Workers return the shard bytes; the driver writes each shard
atomically (temporary file + rename) and then rewrites ``manifest.json`` atomically, so a kill at any moment
leaves only complete shards, at most one shard the manifest does not list yet, and temporary files. A rerun with
the same arguments skips every shard whose file matches the sha256 in the manifest and redoes the rest (missing,
unlisted, truncated or modified shards); leftover temporary files are removed. One collector per directory at a
time (a lock file enforces it). Rerunning with a different expert configuration is refused (it would mix data).

World seeds (disjoint by construction):

- ``split="train"``: ``seed · 10⁶ + i`` for collection seed ``0 ≤ seed < 1000`` and world index ``0 ≤ i < 10⁶``,
  so every training world seed is below 10⁹;
- ``split="test"``: ``10⁹ + seed · 10⁶ + i``. **World seeds ≥ 10⁹ are reserved for evaluation**: a training
  collection can never produce one, so worlds judged with :func:`eval_world_seed` are never seen in training.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from lidarnav.errors import CheckpointError, ConfigError
from lidarnav.learning.dataset import (
    SCHEMA_VERSION,
    Manifest,
    ShardEntry,
    file_sha256,
    shard_bytes,
)

SEED_STRIDE = 1_000_000
MAX_COLLECTION_SEED = 1000
EVAL_SEED_BASE = 1_000_000_000
KINDS = ("corridor", "office", "hall")


def world_seed(seed: int, index: int, split: str = "train") -> int:
    """The world seed of world ``index`` of collection ``seed`` in ``split`` ("train" < 10⁹ ≤ "test")."""
    if split not in ("train", "test"):
        raise ConfigError(f"split must be 'train' or 'test', got {split!r}")
    if not (0 <= int(seed) < MAX_COLLECTION_SEED):
        raise ConfigError(f"collection seed must be in [0, {MAX_COLLECTION_SEED}), got {seed}")
    if not (0 <= int(index) < SEED_STRIDE):
        raise ConfigError(f"world index must be in [0, {SEED_STRIDE}), got {index}")
    return (EVAL_SEED_BASE if split == "test" else 0) + int(seed) * SEED_STRIDE + int(index)


def eval_world_seed(seed: int, index: int) -> int:
    """A world seed for evaluation: never produced by a training collection."""
    return world_seed(seed, index, "test")


def is_training_seed(ws: int) -> bool:
    return 0 <= int(ws) < EVAL_SEED_BASE


@dataclass(frozen=True)
class Task:
    episode: int
    kind: str
    seed: int  # world seed
    split: str

    @property
    def file(self) -> str:
        return f"{self.split}_{self.kind}_{self.seed:010d}.npz"


def plan_tasks(kinds, worlds: int, seed: int, split: str = "train") -> list[Task]:
    """``worlds`` worlds of every kind, interleaved (world 0 of each kind, then world 1, ...)."""
    kinds = list(kinds)
    if not kinds:
        raise ConfigError("kinds must name at least one world generator")
    from lidarnav.world.generators import GENERATORS

    bad = [k for k in kinds if k not in GENERATORS]
    if bad:
        raise ConfigError(f"unknown world kind(s) {', '.join(bad)}; known: {', '.join(GENERATORS)}")
    if worlds < 1:
        raise ConfigError(f"worlds must be >= 1, got {worlds}")
    out = []
    for i in range(worlds):
        for j, k in enumerate(kinds):
            out.append(Task(i * len(kinds) + j, k, world_seed(seed, i, split), split))
    return out


def collect_one(task: Task, expert: dict, compress: bool = False, dagger: dict | None = None) -> tuple[bytes, dict]:
    """Record one tour (a DAgger tour when ``dagger`` is given); returns the shard bytes and a summary (runs in a
    Ray worker or in-process)."""
    from lidarnav.errors import SpawnError
    from lidarnav.learning.expert import ExpertConfig, record_tour

    t0 = time.perf_counter()
    try:
        if dagger is not None:
            from lidarnav.learning.dagger import DaggerConfig, record_dagger_tour

            tour = record_dagger_tour(
                task.kind, task.seed, ExpertConfig.from_dict(expert), DaggerConfig.from_dict(dagger), task.episode
            )
        else:
            tour = record_tour(task.kind, task.seed, ExpertConfig.from_dict(expert), episode=task.episode)
    except SpawnError as e:  # no room for the waypoints in this world: deterministic, recorded and not retried
        return b"", {"samples": 0, "error": str(e)}
    tour.meta.update(split=task.split, schema_version=SCHEMA_VERSION)
    data = shard_bytes(tour.arrays, tour.meta, compress)
    info = {
        "legs_ok": tour.meta["legs_ok"],
        "closed": tour.meta["closed"],
        "failure": tour.meta["failure"],
        "wall_s": round(time.perf_counter() - t0, 3),
        "sim_s": round(float(tour.arrays["t"][-1]) + 0.1, 1) if tour.samples else 0.0,
    }
    if dagger is not None:
        info["learner_steps"] = tour.meta["learner_steps"]
    return data, {"samples": tour.samples, **info}


@dataclass
class CollectReport:
    out: Path
    planned: int
    written: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)  # complete already (sha256 verified)
    redone: list[str] = field(default_factory=list)  # present but incomplete / unlisted / modified
    failed: list[str] = field(default_factory=list)  # worlds without room for a tour (SpawnError), not retried
    samples_written: int = 0
    wall_s: float = 0.0

    def to_dict(self) -> dict:
        return {
            "out": str(self.out),
            "planned": self.planned,
            "written": len(self.written),
            "skipped_complete": len(self.skipped),
            "redone": self.redone,
            "failed": self.failed,
            "samples_written": self.samples_written,
            "wall_s": round(self.wall_s, 2),
            "samples_per_s": round(self.samples_written / self.wall_s, 2) if self.wall_s > 0 else 0.0,
        }


@contextlib.contextmanager
def _dir_lock(out: Path):
    out.mkdir(parents=True, exist_ok=True)
    fd = os.open(out / ".collect.lock", os.O_CREAT | os.O_RDWR, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError as e:
            raise ConfigError(f"{out}: another collection is writing to this directory") from e
        yield
    finally:
        os.close(fd)


def _config_diff(a: dict, b: dict) -> list[str]:
    return sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))


def collect(
    out,
    kinds=KINDS,
    worlds: int = 1,
    seed: int = 0,
    split: str = "train",
    expert=None,
    workers: int = 1,
    use_ray: bool = True,
    ray_address: str | None = None,
    compress: bool = False,
    progress: bool = True,
    dagger=None,
) -> CollectReport:
    """Collect (or resume) a dataset in ``out``; see the module docstring. ``dagger`` (a ``DaggerConfig`` or
    its dict) records DAgger tours instead of expert tours (:mod:`lidarnav.learning.dagger`)."""
    from lidarnav.learning.expert import ExpertConfig

    out = Path(out)
    exp = expert if isinstance(expert, ExpertConfig) else ExpertConfig.from_dict(expert or {})
    exp_d = exp.to_dict()
    dag_d = None
    if dagger is not None:
        from lidarnav.learning.dagger import DaggerConfig

        dag_d = (dagger if isinstance(dagger, DaggerConfig) else DaggerConfig.from_dict(dict(dagger))).to_dict()
        if split != "train":
            raise ConfigError("DAgger tours are training data: split must be 'train'")
    tasks = plan_tasks(kinds, worlds, seed, split)
    rep = CollectReport(out, len(tasks))
    t_start = time.perf_counter()
    with _dir_lock(out):
        for p in out.glob(".*.tmp"):  # temporary files of a killed run
            p.unlink(missing_ok=True)
        try:
            man = Manifest.load(out)
        except CheckpointError:  # absent or unreadable: start a new one (shards are re-verified below)
            if (out / "manifest.json").exists():
                (out / "manifest.json").rename(out / f"manifest.json.broken-{int(time.time())}")
            man = Manifest(kind="demonstrations" if dag_d is None else "dagger", config={"expert": exp_d})
        old = man.config.get("expert")
        if old is not None and old != exp_d:
            raise ConfigError(
                f"{out}: collected with another expert config (fields {', '.join(_config_diff(old, exp_d))} "
                "differ); use a new directory"
            )
        old_d = man.config.get("dagger")
        if (man.shards or old_d is not None) and old_d != dag_d:
            if old_d and dag_d:
                why = f"DAgger tours of another DAgger config (fields {', '.join(_config_diff(old_d, dag_d))} differ)"
            else:
                why = "DAgger tours, not expert tours" if old_d else "expert tours, not DAgger tours"
            raise ConfigError(f"{out}: holds {why}; use a new directory")
        if dag_d is not None:
            man.config["dagger"] = dag_d
        man.config.update(
            expert=exp_d,
            compress=bool(compress),
            seeds={
                "rule": "train: seed*10^6 + i; test: 10^9 + seed*10^6 + i (world seeds >= 10^9 reserved for evaluation)"
            },
        )
        have = {(w["kind"], w["seed"]) for w in man.worlds}
        for t in tasks:
            if (t.kind, t.seed) not in have:
                man.worlds.append({"kind": t.kind, "seed": t.seed, "split": t.split, "episode": t.episode})
        todo = []
        for t in tasks:
            e = man.entry(t.file)
            path = out / t.file
            if e is not None and path.is_file() and file_sha256(path) == e.sha256:
                rep.skipped.append(t.file)
                continue
            if any(w.get("error") for w in man.worlds if (w["kind"], w["seed"]) == (t.kind, t.seed)):
                rep.failed.append(t.file)  # the world has no room for a tour (recorded earlier): not retried
                continue
            if path.exists() or e is not None:
                rep.redone.append(t.file)
            todo.append(t)
        man.save(out)

        def finish(t: Task, data: bytes, info: dict) -> None:
            import hashlib

            from lidarnav.fileio import atomic_write_bytes

            if info.get("error"):
                for w in man.worlds:
                    if (w["kind"], w["seed"]) == (t.kind, t.seed):
                        w["error"] = info["error"]
                man.save(out)
                rep.failed.append(t.file)
                return
            atomic_write_bytes(out / t.file, data)
            man.upsert(
                ShardEntry(
                    file=t.file,
                    kind=t.kind,
                    seed=t.seed,
                    split=t.split,
                    episode=t.episode,
                    samples=info["samples"],
                    bytes=len(data),
                    sha256=hashlib.sha256(data).hexdigest(),
                    info={k: v for k, v in info.items() if k != "samples"},
                )
            )
            man.save(out)
            rep.written.append(t.file)
            rep.samples_written += info["samples"]

        with _progress(progress, len(todo)) as advance:
            if not todo:
                pass
            elif use_ray:
                _run_ray(todo, exp_d, compress, workers, ray_address, finish, advance, dag_d)
            else:
                for t in todo:
                    data, info = collect_one(t, exp_d, compress, dag_d)
                    finish(t, data, info)
                    advance(t, info)
    rep.wall_s = time.perf_counter() - t_start
    return rep


@contextlib.contextmanager
def _progress(enabled: bool, total: int):
    if not enabled:
        yield lambda t, info: None
        return
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    with Progress(
        TextColumn("collect"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[samples]} samples"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        transient=False,
    ) as bar:
        tid = bar.add_task("collect", total=total, samples=0)
        n = [0]

        def advance(t: Task, info: dict) -> None:
            n[0] += info["samples"]
            bar.update(tid, advance=1, samples=n[0])

        yield advance


def _run_ray(todo, exp_d, compress, workers, address, finish, advance, dag_d=None) -> None:
    from lidarnav._procs import ray_session

    env = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    with ray_session(workers, address, env) as ray:
        remote = ray.remote(num_cpus=1, max_retries=1)(collect_one)
        refs = {remote.remote(t, exp_d, compress, dag_d): t for t in todo}
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            t = refs[done[0]]
            data, info = ray.get(done[0])
            finish(t, data, info)
            advance(t, info)
