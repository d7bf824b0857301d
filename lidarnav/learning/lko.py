"""Leave-kind-out: the standard generalisation protocol of the imitation-learned navigator (issue 26).

A model that is only ever scored on the world kinds it was trained on says nothing about the paper's claim of
navigation in *unseen* environments. The protocol here makes "unseen" mean another generator:

1. **collect** — expert tours (:func:`lidarnav.learning.collect.collect`) in ``collect.worlds`` training worlds of
   every kind in ``kinds``, one dataset folder per kind (:func:`data_dir`, shared by recipes that collect alike;
   training world seeds ``collect.seed * 10^6 + i``, never an evaluation seed);
2. **train** — one model per fold (plus ``extra_train_kinds``, if any: kinds every fold trains on and that are
   never a test kind). A fold is a set of training kinds: ``folds: leave_one_out`` trains on all kinds
   but one, once per kind, plus the fold ``all`` (every kind: the recipe a shipped model is trained with); an
   explicit list of kind lists is allowed too. Each fold's run is :func:`lidarnav.learning.train_il.train` with the
   ``train`` section's fields and the fold's folders as ``dataset`` (:func:`runs_dir`, keyed by the collect and
   train sections, so recipes that differ only after this step share these round-0 models);
   then, with ``dagger.rounds`` R > 0, R DAgger rounds per fold (:mod:`lidarnav.learning.dagger`): round r drives
   the fold's round r − 1 model in ``dagger.worlds`` fresh training worlds of each of the fold's kinds (world
   seeds ``(dagger.seed + r − 1) * 10^6 + i``; never a kind the fold leaves out, never an evaluation seed), the
   expert labels every state it reached, and the model is fine-tuned (``init_from`` the previous round,
   ``dagger.epochs`` epochs) on the expert tours plus every DAgger round so far (``<out>/runs/<fold>_r<r>``);
3. **evaluate** — every fold's model (its last DAgger round's) on ``eval.episodes`` closed-loop episodes of *every* kind
   (:func:`lidarnav.eval.il_eval.evaluate`; evaluation world seeds >= 10^9 from ``eval.seed``). The episodes of
   one kind are the same for every fold and for the classic navigator (paired), so the cells of a column differ
   only by the model. The relative target comes from the estimated pose (``eval.localization``, default
   wheel odometry + scan matching) through the realism layer, as in ``lidarnav eval il``;
4. **report** — the matrix fold × test kind (success, collision), each cell marked *unseen* (the kind was not in
   the fold's training kinds) or *seen*, the pooled unseen / seen rates with 95 % Wilson intervals, and the
   classic navigator's row on the same episodes.

Every stage is resumable: a dataset shard, a training run (its ``last.pt``) and an evaluation cell (its JSON-lines
sidecar) that exist are reused, so a killed run continues where it stopped. ``<out>/matrix.json`` is written
atomically at the end; nothing of the true world reaches the robots beyond what ``lidarnav eval il`` gives them.

The recipe (training section, collection settings, ingredients such as randomised world parameters) is chosen
on this matrix's unseen cells; the model then shipped is the fold ``all`` of the chosen recipe, and its own
unseen test is worlds no generator made (``lidarnav eval il --worlds``).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from lidarnav.errors import ConfigError

ALL = "all"


class CollectSection(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    worlds: int = Field(12, ge=1, description="training worlds per kind")
    seed: int = Field(21, ge=0, lt=1000, description="collection seed S: world seeds S*10^6 + i")
    expert: dict = Field(default_factory=dict, description="ExpertConfig fields (world_params, max_speed, ...)")
    compress: bool = True


class DaggerSection(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    rounds: int = Field(0, ge=0, description="DAgger rounds per fold after the expert-only model (0: none)")
    worlds: int = Field(6, ge=1, description="training worlds per kind per round")
    seed: int = Field(23, ge=0, lt=1000, description="round r's world seeds (seed + r - 1)*10^6 + i")
    epochs: int = Field(3, ge=1, description="fine-tuning epochs per round (from the previous round's weights)")
    config: dict = Field(default_factory=dict, description="DaggerConfig fields except model (beta, ...)")

    @field_validator("config")
    @classmethod
    def _no_model(cls, v: dict) -> dict:
        from lidarnav.learning.dagger import DaggerConfig

        if "model" in v:
            raise ValueError("dagger.config must not set model: each round drives the fold's previous model")
        DaggerConfig.from_dict({"model": "x", **v})  # unknown fields / bad values fail here, not mid-run
        return v


class EvalSection(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    episodes: int = Field(40, ge=1, description="episodes per test kind (the same for every fold: paired)")
    seed: int = Field(626, ge=0, description="evaluation seed (world seeds >= 10^9)")
    localization: Literal["scan_matching", "odometry", "ground_truth"] = "scan_matching"
    realism: bool = True
    classic: bool = Field(True, description="also run the classic navigator on the same episodes")
    cells: Literal["all", "unseen"] = Field(
        "all",
        description="all: every fold on every kind (the full matrix); unseen: each fold only on the kinds it "
        "did not train on (what a recipe is chosen on; a fifth of the episodes with leave-one-out)",
    )
    reference: dict[str, list[str]] = Field(
        default_factory=dict,
        description="models trained elsewhere, judged on the same episodes: {shipped name or weights: its "
        "training kinds} (e.g. {il-cnn-scan: [corridor, office, hall]}); rows of their own, not in the pools",
    )
    config: dict = Field(default_factory=dict, description="further ILEvalConfig fields")


class LKOConfig(BaseModel):
    """One leave-kind-out experiment (a recipe): YAML under ``configs/lko/``."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    name: str = "baseline"
    out: str = "out/il_lko/baseline"
    kinds: list[str] = Field(default_factory=lambda: ["corridor", "office", "hall", "warehouse", "cluttered"])
    # kinds every fold also trains on and no fold is judged on: diversity that never touches a test kind
    extra_train_kinds: list[str] = Field(default_factory=list)
    folds: Literal["leave_one_out"] | list[list[str]] = "leave_one_out"
    include_all: bool = Field(True, description="add the fold 'all' (every kind) to leave_one_out")
    collect: CollectSection = Field(default_factory=CollectSection)
    train: dict = Field(default_factory=dict, description="TrainILConfig fields except dataset / checkpoint_dir")
    dagger: DaggerSection = Field(default_factory=DaggerSection)
    eval: EvalSection = Field(default_factory=EvalSection)

    @model_validator(mode="after")
    def _dagger_worlds_are_new(self):
        seeds = range(self.dagger.seed, self.dagger.seed + self.dagger.rounds)
        if self.collect.seed in seeds or (self.dagger.rounds and self.dagger.seed + self.dagger.rounds > 1000):
            raise ValueError(
                f"dagger.seed {self.dagger.seed} with {self.dagger.rounds} rounds uses collection seeds "
                f"{list(seeds)}: they must stay below 1000 and exclude collect.seed {self.collect.seed}"
            )
        return self

    @field_validator("kinds")
    @classmethod
    def _known_kinds(cls, v: list[str]) -> list[str]:
        from lidarnav.world.generators import GENERATORS

        if len(v) < 2:
            raise ValueError("leave-kind-out needs at least two kinds")
        unknown = [k for k in v if k not in GENERATORS]
        if unknown:
            raise ValueError(f"unknown world kind(s) {unknown}; known: {sorted(GENERATORS)}")
        if len(set(v)) != len(v):
            raise ValueError(f"kinds repeat: {v}")
        return v

    @field_validator("extra_train_kinds")
    @classmethod
    def _known_extra(cls, v: list[str], info) -> list[str]:
        from lidarnav.world.generators import GENERATORS

        unknown = [k for k in v if k not in GENERATORS]
        if unknown:
            raise ValueError(f"unknown world kind(s) {unknown}; known: {sorted(GENERATORS)}")
        both = sorted(set(v) & set(info.data.get("kinds") or []))
        if both:
            raise ValueError(f"extra_train_kinds {both} are also test kinds: a fold could not leave them out")
        return v

    @field_validator("train")
    @classmethod
    def _train_fields(cls, v: dict) -> dict:
        bad = sorted({"dataset", "checkpoint_dir"} & set(v))
        if bad:
            raise ValueError(f"train must not set {bad}: the protocol sets them per fold")
        return v

    def fold_list(self) -> list[tuple[str, list[str]]]:
        """``[(fold name, training kinds)]``: ``no_<kind>`` for each left-out kind, then ``all``."""
        if self.folds == "leave_one_out":
            out = [(f"no_{k}", [j for j in self.kinds if j != k]) for k in self.kinds]
            if self.include_all:
                out.append((ALL, list(self.kinds)))
            return out
        out = []
        for ks in self.folds:
            unknown = [k for k in ks if k not in self.kinds]
            if unknown or not ks:
                raise ConfigError(f"LKOConfig.folds: fold {ks} must be a non-empty subset of kinds {self.kinds}")
            out.append((ALL if set(ks) == set(self.kinds) else "+".join(ks), list(ks)))
        return out


def load_lko_config(path) -> LKOConfig:
    from lidarnav.fileio import read_yaml_mapping

    path = Path(path)
    raw = read_yaml_mapping(path, "leave-kind-out config", "LKOConfig")
    try:
        return LKOConfig(**raw)
    except ValidationError as e:
        raise ConfigError(f"{path}: {e}") from e


def _write_json_atomic(path: Path, obj) -> None:
    from lidarnav.fileio import atomic_write_text

    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(obj, indent=1) + "\n")


def wilson(k: int, n: int) -> list[float]:
    from lidarnav.eval.stats import wilson_interval

    return [round(v, 4) for v in wilson_interval(k, n)]


# ---------------------------------------------------------------------------------------------------------
# stages
# ---------------------------------------------------------------------------------------------------------
def collect_stage(cfg: LKOConfig, workers: int = 1, log=print) -> dict:
    """One dataset folder per kind; a rerun skips complete shards (collect's own resume)."""
    from lidarnav.learning.collect import collect

    out = data_dir(cfg)
    rep = {}
    for k in [*cfg.kinds, *cfg.extra_train_kinds]:
        t0 = time.perf_counter()
        r = collect(
            out / k,
            [k],
            cfg.collect.worlds,
            cfg.collect.seed,
            "train",
            dict(cfg.collect.expert),
            workers,
            workers > 1,
            None,
            cfg.collect.compress,
            progress=False,
        ).to_dict()
        rep[k] = {"samples_written": r["samples_written"], "wall_s": round(time.perf_counter() - t0, 1)}
        log(f"[lko {cfg.name}] collect {k}: {rep[k]}")
    return rep


def train_config(cfg: LKOConfig, fold: str, kinds: list[str], round_: int = 0):
    """Round 0: the expert-only model of the fold (in :func:`runs_dir`); round r > 0: fine-tuned from round
    r − 1 on the expert tours plus DAgger rounds 1..r (in ``<out>/runs/<fold>_r<r>``)."""
    from lidarnav.learning.train_il import config_from_dict

    d = {"progress": False, **cfg.train}
    d["dataset"] = [str(data_dir(cfg) / k) for k in [*kinds, *cfg.extra_train_kinds]]
    d["checkpoint_dir"] = str(run_dir(cfg, fold, round_))
    if round_:
        d["dataset"] += [str(p) for r in range(1, round_ + 1) for p in dagger_dirs(cfg, fold, kinds, r)]
        d["init_from"] = str(run_dir(cfg, fold, round_ - 1) / "best.pt")
        d["epochs"] = cfg.dagger.epochs
    return config_from_dict(d, source=f"lko {cfg.name} fold {fold} round {round_}")


def run_dir(cfg: LKOConfig, fold: str, round_: int = 0) -> Path:
    return runs_dir(cfg) / fold if round_ == 0 else Path(cfg.out) / "runs" / f"{fold}_r{round_}"


def fold_model(cfg: LKOConfig, fold: str) -> Path:
    """The model a fold is judged by: its last DAgger round's (round 0 without DAgger)."""
    return run_dir(cfg, fold, cfg.dagger.rounds) / "best.pt"


def dagger_dirs(cfg: LKOConfig, fold: str, kinds: list[str], round_: int) -> list[Path]:
    return [Path(cfg.out) / "dagger" / fold / f"r{round_}" / k for k in [*kinds, *cfg.extra_train_kinds]]


def _train_once(cfg: LKOConfig, fold: str, kinds: list[str], round_: int, log) -> dict:
    from lidarnav.learning.train_il import train

    run = run_dir(cfg, fold, round_)
    done = run / "lko_summary.json"
    if done.exists():
        return json.loads(done.read_text())
    tcfg = train_config(cfg, fold, kinds, round_)
    t0 = time.perf_counter()
    s = train(tcfg, resume=(run / "last.pt").exists(), log=lambda m: None)
    s = {"kinds": kinds, "round": round_, "wall_s": round(time.perf_counter() - t0, 1), **_small(s)}
    _write_json_atomic(done, s)
    log(f"[lko {cfg.name}] trained {fold} round {round_} on {kinds}: {s}")
    return s


def _dagger_round(cfg: LKOConfig, fold: str, kinds: list[str], round_: int, workers: int, log) -> dict:
    """Drive the fold's round r − 1 model in fresh training worlds of the fold's own kinds; the expert labels."""
    from lidarnav.learning.collect import collect

    learner = str(run_dir(cfg, fold, round_ - 1) / "best.pt")
    dag = {**cfg.dagger.config, "model": learner}
    rep = {}
    for k, out in zip([*kinds, *cfg.extra_train_kinds], dagger_dirs(cfg, fold, kinds, round_), strict=True):
        t0 = time.perf_counter()
        r = collect(out, [k], cfg.dagger.worlds, cfg.dagger.seed + round_ - 1, "train", dict(cfg.collect.expert),
                    workers, workers > 1, None, cfg.collect.compress, progress=False, dagger=dag)  # fmt: skip
        rep[k] = {"samples_written": r.to_dict()["samples_written"], "wall_s": round(time.perf_counter() - t0, 1)}
        log(f"[lko {cfg.name}] dagger {fold} round {round_} {k}: {rep[k]}")
    return rep


def train_stage(cfg: LKOConfig, workers: int = 1, log=print) -> dict:
    """Per fold: the expert-only model, then its DAgger rounds (each collection and training run resumable; a
    finished run, its ``lko_summary.json``, is reused)."""
    rep = {}
    for fold, kinds in cfg.fold_list():
        rounds = [_train_once(cfg, fold, kinds, 0, log)]
        for r in range(1, cfg.dagger.rounds + 1):
            if not (run_dir(cfg, fold, r) / "lko_summary.json").exists():
                _dagger_round(cfg, fold, kinds, r, workers, log)
            rounds.append(_train_once(cfg, fold, kinds, r, log))
        rep[fold] = rounds[-1] if len(rounds) == 1 else {**rounds[-1], "rounds": rounds}
    return rep


def _small(s: dict) -> dict:
    keep = ("parameters", "best_epoch", "best_val_mae", "epochs_done", "train_samples", "val_samples")
    return {k: s[k] for k in keep if k in s}


def eval_config(cfg: LKOConfig):
    from lidarnav.eval.il_config import ILEvalConfig

    try:
        return ILEvalConfig(localization=cfg.eval.localization, realism=cfg.eval.realism, **cfg.eval.config)
    except TypeError as e:
        raise ConfigError(f"lko {cfg.name}: eval.config: {e}") from e


def _hash(d) -> str:
    import hashlib

    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:10]


def _key(section: BaseModel, exclude=()) -> str:
    return _hash(section.model_dump(mode="json", exclude=set(exclude)))


def data_dir(cfg: LKOConfig) -> Path:
    """Where a kind's expert tours live: beside the recipes' folders, keyed by the collect section (recipes that
    collect alike share the data; a kind is collected once)."""
    return Path(cfg.out).parent / f"data_{_key(cfg.collect)}"


def runs_dir(cfg: LKOConfig) -> Path:
    """Where the folds' expert-only (round-0) models live: beside the recipes' folders, keyed by what they
    depend on (collect, train, extra_train_kinds), so a DAgger recipe starts from its expert-only twin's models."""
    d = {"collect": cfg.collect.model_dump(mode="json"), "train": cfg.train, "extra": cfg.extra_train_kinds}
    return Path(cfg.out).parent / f"runs_{_hash(d)}"


def shared_dir(cfg: LKOConfig) -> Path:
    """Where the cells not trained by a recipe (classic navigator, reference models) live: beside the recipes'
    folders, keyed by the evaluation settings (recipes that evaluate alike share these runs)."""
    return Path(cfg.out).parent / f"classic_{_key(cfg.eval, exclude=('reference', 'cells'))}"


def _ref_tag(ref: str) -> str:
    return "ref_" + Path(ref).stem


def _cell(cfg: LKOConfig, name: str, kind: str, controller: str, model, workers: int, episodes, ecfg,
          shared: bool = False) -> dict:  # fmt: skip
    """One cell: ``controller`` / ``model`` on ``episodes(kind)`` (called only when the cell is not cached in
    ``<out>/eval/<name>__<kind>.json``)."""
    from lidarnav.eval.il_eval import evaluate, summarise

    d = Path(cfg.out) / "eval"
    if shared:  # not trained by the recipe (classic, reference models): shared by recipes with this eval section
        d = shared_dir(cfg)
    done = d / f"{name}__{kind}.json"
    if done.exists():
        return json.loads(done.read_text())
    side = d / f"{name}__{kind}.jsonl"
    d.mkdir(parents=True, exist_ok=True)
    recs = evaluate(episodes(kind), controller, model, ecfg, workers, record_file=side)
    s = summarise(recs, controller=controller, model=None if model is None else str(model), seed=cfg.eval.seed)
    s["outcomes"] = [r["outcome"] for r in recs]  # in episode order: the pairing of the matrix's columns
    s["records"] = recs  # the episodes themselves (a suite's Parquet rows: lidarnav.eval.suite_lko)
    _write_json_atomic(done, s)
    side.unlink(missing_ok=True)
    return s


def eval_stage(cfg: LKOConfig, workers: int = 1, log=print) -> dict:
    from functools import cache

    from lidarnav.eval.il_episodes import make_episodes

    ecfg = eval_config(cfg)
    episodes = cache(lambda kind: make_episodes([kind], cfg.eval.episodes, cfg.eval.seed, ecfg))  # one set per kind
    cells: dict = {}
    for fold, kinds in cfg.fold_list():
        model = fold_model(cfg, fold)
        if not model.exists():
            raise ConfigError(f"lko {cfg.name}: fold {fold} has no trained model at {model} (run the train stage)")
        name = model.parent.name  # <fold> or <fold>_r<R>: a cell is one model's
        for k in cfg.kinds:
            if cfg.eval.cells == "unseen" and k in kinds:
                continue
            cells[(fold, k)] = _cell(cfg, name, k, "il-cnn", model, workers, episodes, ecfg)
            log(f"[lko {cfg.name}] {fold} on {k}: success {cells[(fold, k)]['success']}")
    for ref in cfg.eval.reference:
        tag = _ref_tag(ref)  # a reference model is the same for every recipe: shared like the classic
        for k in cfg.kinds:
            cells[(tag, k)] = _cell(cfg, tag, k, "il-cnn", ref, workers, episodes, ecfg, shared=True)
            log(f"[lko {cfg.name}] reference {ref} on {k}: success {cells[(tag, k)]['success']}")
    if cfg.eval.classic:
        for k in cfg.kinds:
            cells[("classic", k)] = _cell(cfg, "classic", k, "classic", None, workers, episodes, ecfg, shared=True)
            log(f"[lko {cfg.name}] classic on {k}: success {cells[('classic', k)]['success']}")
    return cells


# ---------------------------------------------------------------------------------------------------------
# the matrix
# ---------------------------------------------------------------------------------------------------------
def _entry(s: dict, split: str) -> dict:
    return {"success": s["success"], "collision": s["collision"], "episodes": int(s["episodes"]), "split": split}


def matrix(cfg: LKOConfig, cells: dict) -> dict:
    """The report: per cell rates and whether it is unseen; pooled unseen / seen; the classic row."""
    folds = cfg.fold_list()
    rows = []
    pooled = {"unseen": [0, 0, 0], "seen": [0, 0, 0]}  # successes, collisions, episodes
    for fold, kinds in folds:
        row = {"fold": fold, "train_kinds": kinds, "cells": {}}
        for k in cfg.kinds:
            if (fold, k) not in cells:  # eval.cells: unseen
                row["cells"][k] = None
                continue
            s = cells[(fold, k)]
            tag = "seen" if k in kinds else "unseen"
            row["cells"][k] = _entry(s, tag)
            p = pooled[tag]
            p[0] += s["outcomes"].count("success")
            p[1] += s["outcomes"].count("collision")
            p[2] += int(s["episodes"])
        rows.append(row)
    out = {
        "name": cfg.name,
        "kinds": cfg.kinds,
        "extra_train_kinds": cfg.extra_train_kinds,
        "episodes_per_cell": cfg.eval.episodes,
        "eval_seed": cfg.eval.seed,
        "localization": cfg.eval.localization,
        "realism": cfg.eval.realism,
        "map": "none (mapless learned policy); classic: its own sensed map",
        "dagger_rounds": cfg.dagger.rounds,
        "rows": rows,
    }
    for tag, (ns, nc, n) in pooled.items():
        if n:
            out[tag] = {
                "episodes": n,
                "success": round(ns / n, 4),
                "success_ci95": wilson(ns, n),
                "collision": round(nc / n, 4),
                "collision_ci95": wilson(nc, n),
            }
    refs = []
    for ref, kinds in cfg.eval.reference.items():
        cs = {k: _entry(cells[(_ref_tag(ref), k)], "seen" if k in kinds else "unseen") for k in cfg.kinds}
        refs.append({"model": ref, "train_kinds": list(kinds), "cells": cs})
    if refs:
        out["reference"] = refs
    if cfg.eval.classic:
        out["classic"] = {
            k: {"success": cells[("classic", k)]["success"], "collision": cells[("classic", k)]["collision"]}
            for k in cfg.kinds
        }
        # the classic navigator on the episodes that were unseen for the learned folds (same episodes, paired)
        ns = nc = n = 0
        for _fold, kinds in folds:
            for k in cfg.kinds:
                if k not in kinds:
                    o = cells[("classic", k)]["outcomes"]
                    ns += o.count("success")
                    nc += o.count("collision")
                    n += len(o)
        if n:
            out["classic_on_unseen"] = {"episodes": n, "success": round(ns / n, 4), "collision": round(nc / n, 4)}
    return out


def matrix_table(m: dict) -> str:
    """Markdown: one row per fold, one column per test kind, 'success / collision', unseen cells in bold."""
    kinds = m["kinds"]
    lines = [
        "| fold (train kinds) | " + " | ".join(kinds) + " |",
        "|---|" + "---:|" * len(kinds),
    ]

    def row(label: str, r: dict) -> str:
        out = []
        for k in kinds:
            c = r["cells"][k]
            t = "–" if c is None else f"{c['success']:.2f} / {c['collision']:.2f}"
            out.append(f"**{t}**" if c is not None and c["split"] == "unseen" else t)
        return f"| {label} ({', '.join(r['train_kinds'])}) | " + " | ".join(out) + " |"

    lines += [row(r["fold"], r) for r in m["rows"]]
    lines += [row(f"reference {r['model']}", r) for r in m.get("reference", [])]
    if "classic" in m:
        lines.append(
            "| classic navigator | "
            + " | ".join(f"{m['classic'][k]['success']:.2f} / {m['classic'][k]['collision']:.2f}" for k in kinds)
            + " |"
        )
    for tag in ("unseen", "seen"):
        if tag in m:
            p = m[tag]
            lines.append(
                f"\n{tag}: {p['episodes']} episodes, success {p['success']:.3f} {p['success_ci95']}, "
                f"collision {p['collision']:.3f} {p['collision_ci95']}"
            )
    if "classic_on_unseen" in m:
        c = m["classic_on_unseen"]
        lines.append(f"classic on the same unseen episodes: success {c['success']:.3f}, collision {c['collision']:.3f}")
    return "\n".join(lines)


def run(cfg: LKOConfig, workers: int = 1, stages=("collect", "train", "eval"), log=print) -> dict:
    """Run the stages in order (each resumable) and write ``<out>/matrix.json`` once every cell exists."""
    if not isinstance(workers, int) or workers < 1:
        raise ConfigError(f"workers must be an int >= 1, got {workers!r}")
    unknown = [s for s in stages if s not in ("collect", "train", "eval")]
    if unknown:
        raise ConfigError(f"unknown stage(s) {unknown}: collect | train | eval")
    t0 = time.perf_counter()
    rep: dict = {"name": cfg.name, "config": cfg.model_dump(mode="json")}
    if "collect" in stages:
        rep["collect"] = collect_stage(cfg, workers, log)
    if "train" in stages:
        rep["train"] = train_stage(cfg, workers, log)
    if "eval" in stages:
        m = matrix(cfg, eval_stage(cfg, workers, log))
        m["config"] = rep["config"]
        m["wall_s"] = round(time.perf_counter() - t0, 1)
        _write_json_atomic(Path(cfg.out) / "matrix.json", m)
        rep["matrix"] = m
    rep["wall_s"] = round(time.perf_counter() - t0, 1)
    return rep
